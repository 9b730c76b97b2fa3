//! Work spread over the machine's cores in scoped threads, results kept in input order.
//!
//! Hand-written rather than a thread-pool crate: the crate's two parallel loops (a wing's
//! frames in the pipeline, a wing's surfaces in the accuracy scoring) are plain maps over an
//! index range, which `std::thread::scope` does in a dozen lines without a dependency.

/// The most threads a map here runs on.
pub const MAX_THREADS: usize = 8;

/// The threads a map of `n` items runs on: the machine's cores, at most [`MAX_THREADS`] and
/// at most `n`, at least 1.
pub fn threads_for(n: usize) -> usize {
    std::thread::available_parallelism()
        .map_or(1, std::num::NonZeroUsize::get)
        .clamp(1, MAX_THREADS)
        .min(n.max(1))
}

/// `[work(i) for i in range]` on `threads` scoped threads, thread t taking every
/// `threads`-th index from `range.start + t`; the results in index order. A panic in `work`
/// is resumed on the caller's thread.
pub fn map_in_order<T: Send>(
    range: std::ops::Range<usize>,
    threads: usize,
    work: impl Fn(usize) -> T + Sync,
) -> Vec<T> {
    let threads = threads.clamp(1, range.len().max(1));
    if threads == 1 {
        return range.map(work).collect();
    }
    let work = &work;
    let mut done: Vec<(usize, T)> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let range = range.clone();
                s.spawn(move || {
                    (range.start + t..range.end)
                        .step_by(threads)
                        .map(|i| (i, work(i)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap_or_else(|e| std::panic::resume_unwind(e)))
            .collect()
    });
    done.sort_by_key(|(i, _)| *i);
    done.into_iter().map(|(_, v)| v).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_come_back_in_order_on_any_number_of_threads() {
        for threads in [1, 2, 3, 8] {
            let got = map_in_order(5..17, threads, |i| i * i);
            let want: Vec<usize> = (5..17).map(|i| i * i).collect();
            assert_eq!(got, want, "{threads} threads");
        }
        assert!(map_in_order(3..3, 4, |i| i).is_empty());
    }
}
