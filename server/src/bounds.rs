//! The bounds every stored index and coordinate obeys, shared by the API (which refuses what
//! breaks them with 422), the jobs and the exports (which meet rows stored before the bounds
//! existed and must neither allocate by them nor panic on them).
//!
//! Why bounds at all: dense tables (an `xypts` file, the pipeline's frames × markers × cameras
//! table) are sized by the largest frame index they hold, so one click at frame 2⁶² asked for
//! an allocation of exabytes (issue 19). Every size a request can choose is therefore capped
//! by the data it indexes, and that data by a maximum a lab could film.
//!
//! # Units
//! Frames are 0-based indices of a camera's image sequence; coordinates are px in the trial's
//! image convention.

use crate::store;

/// Most frames a trial may declare per camera: 10⁶, about 17 min at 1000 fps or 100 s at
/// 10 000 fps, above any high-speed recording of a flight (camera memory holds seconds).
pub const MAX_FRAME_COUNT: i64 = 1_000_000;

/// Most markers (named points) a trial may have: DLTdv projects use tens, the wing templates
/// at most ~60 per wing; 256 leaves room for four wings and body points.
pub const MAX_MARKERS: usize = 256;

/// Most cells (rows × columns) of a dense table Nodus writes for a request: a flat point file
/// has one row per frame of the trial (`frame_count` up to [`MAX_FRAME_COUNT`]) and two
/// columns per marker and camera, so 10⁶ frames of 256 markers in 6 cameras would be 3·10⁹
/// cells, tens of GB of `NaN` for a digitization with a handful of clicks (issue 19, defect 7).
/// The bound is recon's [`MAX_TABLE_CELLS`](nodus_recon::formats::MAX_TABLE_CELLS), 2²⁵, the
/// most a point file may declare on import, so every file Nodus writes reads back; past it a
/// sparse form, sized by the data, is offered instead.
pub const MAX_DENSE_CELLS: usize = nodus_recon::formats::MAX_TABLE_CELLS;

/// The cells of a `rows` × `cols` dense table, if within [`MAX_DENSE_CELLS`].
pub fn dense_cells(rows: usize, cols: usize) -> Option<usize> {
    rows.checked_mul(cols).filter(|&n| n <= MAX_DENSE_CELLS)
}

/// The exclusive upper bound of a trial's frame indices: its `frame_count` when declared
/// (> 0), else [`MAX_FRAME_COUNT`] (0 means "not declared yet").
pub fn frame_limit(trial: &store::trials::Trial) -> i64 {
    if trial.frame_count > 0 {
        trial.frame_count.min(MAX_FRAME_COUNT)
    } else {
        MAX_FRAME_COUNT
    }
}

/// Whether `frame` is a valid index of a trial with `limit` (from [`frame_limit`]).
pub fn frame_ok(frame: i64, limit: i64) -> bool {
    (0..limit).contains(&frame)
}

/// The range a click's coordinate may take in an image `size_px` wide (or high): the image
/// extended by its own size on both sides, `[-size, 2·size]` px. Clicks are made on the image;
/// the margin keeps conventions (0- or 1-based, flipped) and slightly off-image estimates
/// (gap filling, a marker at the edge) valid while refusing values no camera could see.
pub fn coord_range(size_px: i64) -> std::ops::RangeInclusive<f64> {
    let s = size_px.max(1) as f64;
    -s..=2.0 * s
}

/// Whether (u, v) px is finite and within [`coord_range`] of a `width_px` × `height_px`
/// image.
pub fn click_ok(u: f64, v: f64, width_px: i64, height_px: i64) -> bool {
    u.is_finite()
        && v.is_finite()
        && coord_range(width_px).contains(&u)
        && coord_range(height_px).contains(&v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_bounded_by_the_declared_count_or_the_maximum() {
        assert!(frame_ok(23, 24));
        assert!(!frame_ok(24, 24));
        assert!(!frame_ok(-1, 24));
        assert!(!frame_ok(4_611_686_018_427_387_904, MAX_FRAME_COUNT));
    }

    #[test]
    fn dense_tables_are_bounded_by_their_cells() {
        assert_eq!(dense_cells(10_000, 384), Some(3_840_000));
        assert_eq!(dense_cells(1_000_000, 3072), None);
        assert_eq!(dense_cells(usize::MAX, 2), None);
    }

    #[test]
    fn clicks_must_be_finite_and_near_the_image() {
        assert!(click_ok(0.5, 1023.0, 1024, 1024));
        assert!(click_ok(-10.0, 1100.0, 1024, 1024));
        assert!(!click_ok(f64::INFINITY, 0.0, 1024, 1024));
        assert!(!click_ok(f64::NAN, 0.0, 1024, 1024));
        assert!(!click_ok(1e308, 0.0, 1024, 1024));
        assert!(!click_ok(0.0, -2000.0, 1024, 1024));
    }
}
