//! Derived work: what a request computes on a blocking thread (figures, meshes, glTF, shaded
//! pictures, accuracy), cancelled when its request is, and run within one budget for the
//! whole process (issue 19, defect 2).
//!
//! # Cancellation
//! [`run`] runs the work on a blocking thread with a [`Cancel`] token that a guard sets when
//! the request's future is dropped: at the request timeout (the `Timeout` layer drops the
//! handler and answers 408) or when the client leaves before the answer (hyper drops it). The
//! work sees its token through [`check`], which its long loops call (per frame, per wing, per
//! mask); a cancelled work returns [`Error::Cancelled`] at its next check, gives back its slot
//! and stores nothing. The token is the blocking thread's for the work's duration (a
//! thread-local), so makers written as closures elsewhere need no new parameter, and a loop
//! run outside [`run`] (a CLI, a test) is never cancelled.
//!
//! # Budget
//! At most `slots` works run at once (default: the machine's cores; more would only share
//! them, each finishing later) and together they reserve at most `memory` (default: half the
//! machine's memory): each reserves [`BASE_BYTES`] to start and more once it knows its size
//! ([`reserve`]; the animated mesosurface reserves its vertices × frames). A request without a
//! free slot waits in a queue of at most `queue` requests (default 32; a page asks for several
//! figures at once) for as long as its time limit allows (then 408, and it leaves the queue);
//! past a full queue it is answered 503 with `Retry-After` at once, as is one whose
//! reservation does not fit. Heavy requests therefore queue or are turned away instead of
//! piling up threads and memory until the process dies.

use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::Duration;

use tokio::sync::{OwnedSemaphorePermit, Semaphore};

use super::{Error, Result};

/// Memory every derived work reserves to start (a figure, a picture, a result read back):
/// 64 MiB, the size of a large stored result parsed with its meshes.
pub const BASE_BYTES: u64 = 64 << 20;
/// Seconds a client is told to wait when the budget is full (`Retry-After`).
pub const RETRY_AFTER_S: u64 = 5;
const MIB: u64 = 1 << 20;

/// The budget's sizes (module docs).
#[derive(Debug, Clone, Copy)]
pub struct Settings {
    /// Works running at once.
    pub slots: usize,
    /// Bytes all running works may reserve together.
    pub memory_bytes: u64,
    /// Requests that may wait for a slot; past them a request is answered 503 at once.
    pub queue: usize,
    /// Testing only: a pause at every [`check`], so that a test can make a work outlast its
    /// request. Zero in service.
    pub step_delay: Duration,
}

impl Settings {
    /// The defaults of the machine: its cores, half its memory (`MemTotal` of
    /// `/proc/meminfo`; 4 GiB where that cannot be read), a queue of 32.
    pub fn of_machine() -> Self {
        let memory = std::fs::read_to_string("/proc/meminfo")
            .ok()
            .and_then(|m| {
                m.lines()
                    .find_map(|l| l.strip_prefix("MemTotal:"))
                    .and_then(|v| v.split_whitespace().next()?.parse::<u64>().ok())
            })
            .map_or(8 << 30, |kib| kib * 1024);
        Settings {
            slots: std::thread::available_parallelism().map_or(2, |n| n.get()),
            memory_bytes: memory / 2,
            queue: 32,
            step_delay: Duration::ZERO,
        }
    }
}

/// The process's budget: slots, memory (in MiB permits) and the works running.
struct Budget {
    settings: Settings,
    slots: Arc<Semaphore>,
    memory_mib: Arc<Semaphore>,
    running: AtomicUsize,
    waiting: AtomicUsize,
}

static BUDGET: OnceLock<Budget> = OnceLock::new();

fn mib(bytes: u64) -> u32 {
    u32::try_from(bytes.div_ceil(MIB)).unwrap_or(u32::MAX)
}

impl Budget {
    fn new(s: Settings) -> Self {
        let memory = (mib(s.memory_bytes) as usize).clamp(mib(BASE_BYTES) as usize, 1 << 28);
        Budget {
            settings: s,
            slots: Arc::new(Semaphore::new(s.slots.clamp(1, 4096))),
            memory_mib: Arc::new(Semaphore::new(memory)),
            running: AtomicUsize::new(0),
            waiting: AtomicUsize::new(0),
        }
    }
}

/// Sets the budget's sizes; only the first call (before any work) counts, and it returns
/// whether it did. `nodus serve` calls it from its flags; otherwise the machine's defaults
/// ([`Settings::of_machine`]) are taken at the first work.
pub fn configure(settings: Settings) -> bool {
    BUDGET.set(Budget::new(settings)).is_ok()
}

fn budget() -> &'static Budget {
    BUDGET.get_or_init(|| Budget::new(Settings::of_machine()))
}

/// Derived works running now (started and not yet returned, cancelled ones included until
/// they reach their next [`check`]).
pub fn running() -> usize {
    budget().running.load(Ordering::SeqCst)
}

/// Works that may run at once.
pub fn slots() -> usize {
    budget().settings.slots.max(1)
}

/// A cancellation flag shared by a request and its work.
#[derive(Debug, Clone, Default)]
pub struct Cancel(Arc<AtomicBool>);

impl Cancel {
    /// A token not cancelled yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Cancels the work.
    pub fn cancel(&self) {
        self.0.store(true, Ordering::SeqCst);
    }

    /// Whether the work was cancelled.
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
}

/// Cancels its token when dropped: held by the request's future.
struct CancelOnDrop(Cancel);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.cancel();
    }
}

/// What the blocking thread of a running work knows of it.
struct Context {
    cancel: Cancel,
    /// The slot and memory it holds, given back when the work returns.
    permits: Vec<OwnedSemaphorePermit>,
    step_delay: Duration,
}

thread_local! {
    static CURRENT: RefCell<Option<Context>> = const { RefCell::new(None) };
}

/// Runs `f` with `cancel` as the thread's token (for [`check`]), as [`run`] does on its
/// blocking thread; for tests and for callers that manage a token themselves.
pub fn with_token<T>(cancel: Cancel, f: impl FnOnce() -> T) -> T {
    enter(Context {
        cancel,
        permits: Vec::new(),
        step_delay: Duration::ZERO,
    });
    let _leave = Leave;
    f()
}

fn enter(ctx: Context) {
    CURRENT.with(|c| *c.borrow_mut() = Some(ctx));
}

/// Clears the thread's context (giving back its permits) when the work returns or panics.
struct Leave;

impl Drop for Leave {
    fn drop(&mut self) {
        CURRENT.with(|c| c.borrow_mut().take());
    }
}

/// `Err(Error::Cancelled)` once the running work's request is gone; call it in every loop
/// whose iterations are long or many (per frame, per wing, per mask). Outside a work: `Ok`.
pub fn check() -> Result<()> {
    CURRENT.with(|c| match &*c.borrow() {
        None => Ok(()),
        Some(ctx) => {
            if !ctx.step_delay.is_zero() {
                std::thread::sleep(ctx.step_delay);
            }
            if ctx.cancel.is_cancelled() {
                Err(Error::Cancelled)
            } else {
                Ok(())
            }
        }
    })
}

fn busy(what: &str) -> Error {
    Error::Busy {
        reason: format!("the server's budget for derived files is full ({what}); try again"),
        retry_after_s: RETRY_AFTER_S,
    }
}

/// Reserves `bytes` more of the budget's memory for the running work, until it returns: a
/// work calls it once it knows its size, before it allocates by it. Outside a work it only
/// checks that `bytes` could ever fit.
///
/// # Errors
/// [`Error::Busy`] when the reservation does not fit now (503, `Retry-After`).
pub fn reserve(bytes: u64) -> Result<()> {
    let b = budget();
    let n = mib(bytes);
    let permit = b
        .memory_mib
        .clone()
        .try_acquire_many_owned(n)
        .map_err(|_| {
            busy(&format!(
                "{n} MiB asked, {} MiB of {} MiB free",
                b.memory_mib.available_permits(),
                mib(b.settings.memory_bytes)
            ))
        })?;
    CURRENT.with(|c| {
        if let Some(ctx) = c.borrow_mut().as_mut() {
            ctx.permits.push(permit);
        }
    });
    Ok(())
}

/// Runs `f` on a blocking thread as a derived work of the current request (module docs):
/// within the budget, and cancelled when the future of this call is dropped.
///
/// # Errors
/// [`Error::Busy`] when no slot is free and the queue is full, or the base memory does not
/// fit; [`Error::Cancelled`] if `f` stopped at a [`check`]; and whatever `f` returns.
pub async fn run<T, F>(f: F) -> Result<T>
where
    F: FnOnce() -> Result<T> + Send + 'static,
    T: Send + 'static,
{
    let b = budget();
    let slot = match b.slots.clone().try_acquire_owned() {
        Ok(p) => p,
        Err(_) => {
            if b.waiting.fetch_add(1, Ordering::SeqCst) >= b.settings.queue {
                b.waiting.fetch_sub(1, Ordering::SeqCst);
                return Err(busy(&format!(
                    "{} running, {} waiting",
                    b.settings.slots, b.settings.queue
                )));
            }
            // Leaves the queue however the wait ends (a slot, or the request dropped).
            struct Waiting;
            impl Drop for Waiting {
                fn drop(&mut self) {
                    budget().waiting.fetch_sub(1, Ordering::SeqCst);
                }
            }
            let _waiting = Waiting;
            b.slots
                .clone()
                .acquire_owned()
                .await
                .map_err(|_| busy("closed"))?
        }
    };
    let memory = b
        .memory_mib
        .clone()
        .try_acquire_many_owned(mib(BASE_BYTES))
        .map_err(|_| busy("memory"))?;
    let cancel = Cancel::new();
    let _guard = CancelOnDrop(cancel.clone());
    let step_delay = b.settings.step_delay;
    tokio::task::spawn_blocking(move || {
        b.running.fetch_add(1, Ordering::SeqCst);
        struct Running;
        impl Drop for Running {
            fn drop(&mut self) {
                budget().running.fetch_sub(1, Ordering::SeqCst);
            }
        }
        let _running = Running;
        enter(Context {
            cancel,
            permits: vec![slot, memory],
            step_delay,
        });
        let _leave = Leave;
        f()
    })
    .await?
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A loop that checks its token stops at the first check after the token is cancelled.
    #[test]
    fn a_cancelled_token_stops_the_loop() {
        let cancel = Cancel::new();
        let mut done = 0;
        let result = with_token(cancel.clone(), || -> Result<()> {
            for i in 0..1_000_000 {
                check()?;
                done += 1;
                if i == 9 {
                    cancel.cancel();
                }
            }
            Ok(())
        });
        assert!(matches!(result, Err(Error::Cancelled)), "{result:?}");
        assert_eq!(done, 10);
        assert!(check().is_ok(), "no token outside a work");
    }

    /// Dropping the request's future cancels its work, which gives back its slot at its next
    /// check; a work whose request stays runs to its end.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn dropping_the_request_cancels_its_work() {
        let steps = Arc::new(AtomicUsize::new(0));
        let seen = steps.clone();
        let request = run(move || -> Result<()> {
            loop {
                check()?;
                seen.fetch_add(1, Ordering::SeqCst);
                std::thread::sleep(Duration::from_millis(1));
            }
        });
        // The Timeout layer's way: the future is dropped at the limit.
        assert!(
            tokio::time::timeout(Duration::from_millis(50), request)
                .await
                .is_err()
        );
        let deadline = std::time::Instant::now() + Duration::from_secs(5);
        while running() > 0 {
            assert!(std::time::Instant::now() < deadline, "still running");
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        let stopped = steps.load(Ordering::SeqCst);
        tokio::time::sleep(Duration::from_millis(50)).await;
        assert_eq!(steps.load(Ordering::SeqCst), stopped, "the loop went on");
        assert_eq!(run(|| Ok(7)).await.unwrap(), 7);
    }
}
