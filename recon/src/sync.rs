//! Cameras that are not frame-synchronous: per-camera frame offsets (DLTdv semantics).
//!
//! # Model
//! Camera c has an offset o_c (frames, any real number): trial frame G is camera c's frame
//! G + o_c, i.e. camera frame n was exposed at trial time n − o_c. Split o_c = w_c + s_c with
//! w_c = ⌊o_c⌋ and s_c ∈ [0, 1):
//! - at trial frame G the operator clicks camera c on its frame G + w_c, exposed at trial time
//!   G − s_c;
//! - [`clicks_at_trial_times`] moves every click to trial time G by linear interpolation in
//!   time between rows G and G + 1 (DLTdv's treatment of sub-frame offsets):
//!   `uv_c(G) = (1 − s_c)·click_c(G) + s_c·click_c(G + 1)`, and leaves no click where either is
//!   missing (no extrapolation);
//! - an expert mask traced on camera frame n belongs to trial frame G = n − w_c and shows the
//!   wing at trial time n − o_c = G − s_c; [`surface_at`] interpolates the fitted control points
//!   linearly between frames G − 1 and G to that time.
//!
//! Linear interpolation of a flapping wing cuts the corner of its path: at the synthetic
//! trial's peak tip speed (8 mm per frame along an arc of radius 35 mm) the error at s = ½ is
//! about r·θ²/8 ≈ 0.2 mm at the tip, zero for s = 0. Integer offsets are exact.
//!
//! # Units
//! Frames; px for clicks; mm for control points.

use nalgebra::Vector3;

use crate::formats::points::XyPoints;

/// Splits an offset o into (⌊o⌋, o − ⌊o⌋); the remainder is in [0, 1).
pub fn split_offset(offset_frames: f64) -> (i64, f64) {
    let whole = offset_frames.floor();
    (whole as i64, offset_frames - whole)
}

/// Camera frame → (trial frame G, trial time of the exposure) for offset `offset_frames`
/// (module docs).
pub fn trial_frame_of(camera_frame: i64, offset_frames: f64) -> (i64, f64) {
    let (whole, _) = split_offset(offset_frames);
    (camera_frame - whole, camera_frame as f64 - offset_frames)
}

/// The clicks moved to the trial's times (module docs): camera c's clicks interpolated with
/// its sub-frame remainder `subframe[c]` ∈ [0, 1); cameras with 0 are unchanged.
///
/// # Panics
/// If `subframe` does not have one entry per camera of `xy`, or an entry is outside [0, 1).
pub fn clicks_at_trial_times(xy: &XyPoints, subframe: &[f64]) -> XyPoints {
    assert_eq!(
        subframe.len(),
        xy.n_cameras,
        "one sub-frame offset per camera"
    );
    assert!(
        subframe.iter().all(|s| (0.0..1.0).contains(s)),
        "sub-frame offsets lie in [0, 1)"
    );
    let mut out = xy.clone();
    let frames = xy.frames();
    for (c, &s) in subframe.iter().enumerate() {
        if s == 0.0 {
            continue;
        }
        for p in 0..xy.names.len() {
            for g in 0..frames {
                let next = (g + 1 < frames).then(|| xy.get(g + 1, p, c)).flatten();
                let moved = match (xy.get(g, p, c), next) {
                    (Some(a), Some(b)) => Some(a * (1.0 - s) + b * s),
                    _ => None,
                };
                out.set(g, p, c, moved);
            }
        }
    }
    out
}

/// Control points at trial time `frame as f64 − s` between two fitted frames (module docs):
/// `s·before + (1 − s)·at`, with `before` the fit of frame G − 1 and `at` that of frame G.
///
/// # Panics
/// If the two have different lengths.
pub fn surface_at(before: &[Vector3<f64>], at: &[Vector3<f64>], s: f64) -> Vec<Vector3<f64>> {
    assert_eq!(before.len(), at.len(), "the same template");
    before
        .iter()
        .zip(at)
        .map(|(b, a)| b * s + a * (1.0 - s))
        .collect()
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector2;

    use super::*;

    #[test]
    fn offsets_split_into_a_frame_and_a_remainder() {
        assert_eq!(split_offset(3.0), (3, 0.0));
        assert_eq!(split_offset(2.25), (2, 0.25));
        assert_eq!(split_offset(-0.75), (-1, 0.25));
        assert_eq!(trial_frame_of(10, 2.25), (8, 7.75));
        assert_eq!(trial_frame_of(10, -1.0), (11, 11.0));
    }

    /// A point moving uniformly: clicked on camera frames exposed s frames early, the moved
    /// clicks equal its true position at the trial's times exactly; the last row has no
    /// successor and loses its click; other cameras are untouched.
    #[test]
    fn uniform_motion_is_moved_to_the_trial_times_exactly() {
        let s = 0.3;
        let truth = |t: f64| Vector2::new(100.0 + 7.0 * t, 50.0 - 2.0 * t);
        let mut xy = XyPoints::new(vec!["pt1".into()], 2, 5);
        for g in 0..5 {
            xy.set(g, 0, 0, Some(truth(g as f64)));
            xy.set(g, 0, 1, Some(truth(g as f64 - s)));
        }
        let moved = clicks_at_trial_times(&xy, &[0.0, s]);
        for g in 0..4 {
            assert_eq!(moved.get(g, 0, 0), xy.get(g, 0, 0));
            let e = (moved.get(g, 0, 1).unwrap() - truth(g as f64)).norm();
            assert!(e < 1e-12, "frame {g}: {e}");
        }
        assert_eq!(moved.get(4, 0, 1), None);
    }

    #[test]
    fn surfaces_are_interpolated_linearly_in_time() {
        let before = [Vector3::new(0.0, 0.0, 0.0), Vector3::new(1.0, 1.0, 1.0)];
        let at = [Vector3::new(4.0, 0.0, 0.0), Vector3::new(1.0, 5.0, 1.0)];
        let mid = surface_at(&before, &at, 0.25);
        assert_eq!(mid[0], Vector3::new(3.0, 0.0, 0.0));
        assert_eq!(mid[1], Vector3::new(1.0, 4.0, 1.0));
        assert_eq!(surface_at(&before, &at, 0.0), at.to_vec());
    }
}
