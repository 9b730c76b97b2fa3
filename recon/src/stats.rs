//! Small order statistics shared by modules that pool samples.

/// The median of `v` (sorted in place by [`f64::total_cmp`]): the middle value, or the mean
/// of the two middle values for an even count.
///
/// # Panics
/// If `v` is empty.
pub(crate) fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}
