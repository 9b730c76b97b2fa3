//! Cameras that are not frame-synchronous: per-camera frame offsets (DLTdv semantics).
//!
//! # Model
//! Camera c has an offset o_c (frames, any real number): trial frame G is camera c's frame
//! G + o_c, i.e. camera frame n was exposed at trial time n − o_c. As DLTdv 8 reads frame
//! `round(G + o)`, split o_c = w_c + s_c with w_c = round(o_c) (halves away from zero, as
//! MATLAB's `round`) and s_c ∈ [−½, ½]:
//! - at trial frame G the operator clicks camera c on its frame G + w_c, exposed at trial time
//!   G − s_c;
//! - [`clicks_at_trial_times`] moves every click to trial time G by linear interpolation in
//!   time with the neighbouring row on the other side of G (DLTdv's sub-frame interpolation
//!   from frames G − 1, G, G + 1): `uv_c(G) = (1 − |s_c|)·click_c(G) + |s_c|·click_c(G ± 1)`,
//!   `+` for s_c > 0, and leaves no click where either is missing (no extrapolation);
//! - an expert mask traced on camera frame n belongs to trial frame G = n − w_c and shows the
//!   wing at trial time n − o_c = G − s_c; [`surface_at`] interpolates the fitted control points
//!   linearly to that time from frame G and its neighbour G − 1 (s_c > 0) or G + 1 (s_c < 0).
//!
//! Linear interpolation of a flapping wing cuts the corner of its path: at the synthetic
//! trial's peak tip speed (8 mm per frame along an arc of radius 35 mm) the error at |s| = ½
//! is about r·θ²/8 ≈ 0.2 mm at the tip, zero for s = 0. Integer offsets are exact.
//!
//! # Units
//! Frames; px for clicks; mm for control points.

use nalgebra::Vector3;

use crate::formats::points::XyPoints;

/// Splits an offset o into (w, s) = (round(o), o − round(o)); s ∈ [−½, ½] (module docs).
pub fn split_offset(offset_frames: f64) -> (i64, f64) {
    let whole = offset_frames.round();
    (whole as i64, offset_frames - whole)
}

/// Camera frame → (trial frame G, trial time of the exposure) for offset `offset_frames`
/// (module docs).
pub fn trial_frame_of(camera_frame: i64, offset_frames: f64) -> (i64, f64) {
    let (whole, _) = split_offset(offset_frames);
    (camera_frame - whole, camera_frame as f64 - offset_frames)
}

/// The clicks moved to the trial's times (module docs): camera c's clicks interpolated with
/// its sub-frame remainder `subframe[c]` ∈ [−½, ½]; cameras with 0 are unchanged.
///
/// # Panics
/// If `subframe` does not have one entry per camera of `xy`, or an entry is outside [−½, ½].
pub fn clicks_at_trial_times(xy: &XyPoints, subframe: &[f64]) -> XyPoints {
    assert_eq!(
        subframe.len(),
        xy.n_cameras,
        "one sub-frame offset per camera"
    );
    assert!(
        subframe.iter().all(|s| (-0.5..=0.5).contains(s)),
        "sub-frame offsets lie in [−½, ½]"
    );
    let mut out = xy.clone();
    let frames = xy.frames();
    for (c, &s) in subframe.iter().enumerate() {
        if s == 0.0 {
            continue;
        }
        for p in 0..xy.names.len() {
            for g in 0..frames {
                let other = if s > 0.0 {
                    (g + 1 < frames).then(|| g + 1)
                } else {
                    g.checked_sub(1)
                };
                let moved = match (xy.get(g, p, c), other.and_then(|o| xy.get(o, p, c))) {
                    (Some(a), Some(b)) => Some(a * (1.0 - s.abs()) + b * s.abs()),
                    _ => None,
                };
                out.set(g, p, c, moved);
            }
        }
    }
    out
}

/// Control points at trial time G − s from frame G's fit `at` and its neighbour's
/// `neighbour` (frame G − 1 for s > 0, G + 1 for s < 0; module docs):
/// `|s|·neighbour + (1 − |s|)·at`.
///
/// # Panics
/// If the two have different lengths.
pub fn surface_at(neighbour: &[Vector3<f64>], at: &[Vector3<f64>], s: f64) -> Vec<Vector3<f64>> {
    assert_eq!(neighbour.len(), at.len(), "the same template");
    let w = s.abs();
    neighbour
        .iter()
        .zip(at)
        .map(|(b, a)| b * w + a * (1.0 - w))
        .collect()
}

/// When a camera's recorded frames were exposed, from its recording's header: the camera's
/// own number of its first stored frame (Phantom's first image number, Photron's start frame;
/// 0 is the trigger frame), its frame rate, and when it was triggered, if the header says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecordingClock {
    pub first_frame: i64,
    pub frame_rate_hz: f64,
    /// The trigger (camera frame number 0) as Unix seconds and nanoseconds.
    pub trigger: Option<(i64, u32)>,
}

/// What a suggested offset assumed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OffsetBasis {
    /// Both headers give trigger times.
    TriggerTimes,
    /// One trigger signal started both cameras (a header lacks its trigger time).
    CommonTrigger,
}

/// The frame offset (module docs) that makes camera `camera` agree with `reference`, whose
/// offset is 0, from their recordings' clocks; `None` when their frame rates differ (no
/// constant offset exists).
///
/// Camera c's stored frame p carries its number f_c + p and was exposed at
/// t = T_c + (f_c + p)/r. The reference's stored frame G is trial frame G; camera c saw the
/// same instant at p_c = G + (T_r − T_c)·r + f_r − f_c, so
///
/// ```text
/// o_c = (T_r − T_c)·r + (f_r − f_c)
/// ```
///
/// with T_r − T_c = 0 when a trigger time is missing ([`OffsetBasis::CommonTrigger`]).
/// DLTdv applies offsets the same way (trial frame G is camera frame G + o_c).
pub fn suggested_offset(
    reference: &RecordingClock,
    camera: &RecordingClock,
) -> Option<(f64, OffsetBasis)> {
    let rate = reference.frame_rate_hz;
    if rate.is_nan() || rate <= 0.0 || (camera.frame_rate_hz - rate).abs() > 1e-9 * rate {
        return None;
    }
    let frames = (reference.first_frame - camera.first_frame) as f64;
    Some(match (reference.trigger, camera.trigger) {
        (Some((rs, rn)), Some((cs, cn))) => {
            // Seconds and nanoseconds apart, so that today's Unix time keeps its nanoseconds.
            let dt = (rs - cs) as f64 + (f64::from(rn) - f64::from(cn)) * 1e-9;
            (dt * rate + frames, OffsetBasis::TriggerTimes)
        }
        _ => (frames, OffsetBasis::CommonTrigger),
    })
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector2;

    use super::*;

    #[test]
    fn offsets_split_into_a_frame_and_a_remainder() {
        assert_eq!(split_offset(3.0), (3, 0.0));
        assert_eq!(split_offset(2.25), (2, 0.25));
        assert_eq!(split_offset(2.75), (3, -0.25));
        assert_eq!(split_offset(-0.75), (-1, 0.25));
        assert_eq!(split_offset(3.5), (4, -0.5));
        assert_eq!(trial_frame_of(10, 2.25), (8, 7.75));
        assert_eq!(trial_frame_of(10, 2.75), (7, 7.25));
        assert_eq!(trial_frame_of(10, -1.0), (11, 11.0));
    }

    /// A point moving uniformly: clicked on camera frames exposed s frames early (or late,
    /// s < 0), the moved clicks equal its true position at the trial's times exactly; the row
    /// without a neighbour on the needed side loses its click; other cameras are untouched.
    #[test]
    fn uniform_motion_is_moved_to_the_trial_times_exactly() {
        let truth = |t: f64| Vector2::new(100.0 + 7.0 * t, 50.0 - 2.0 * t);
        for s in [0.3, -0.4] {
            let mut xy = XyPoints::new(vec!["pt1".into()], 2, 5);
            for g in 0..5 {
                xy.set(g, 0, 0, Some(truth(g as f64)));
                xy.set(g, 0, 1, Some(truth(g as f64 - s)));
            }
            let moved = clicks_at_trial_times(&xy, &[0.0, s]);
            let lost = if s > 0.0 { 4 } else { 0 };
            for g in 0..5 {
                assert_eq!(moved.get(g, 0, 0), xy.get(g, 0, 0));
                if g == lost {
                    assert_eq!(moved.get(g, 0, 1), None, "s {s}");
                    continue;
                }
                let e = (moved.get(g, 0, 1).unwrap() - truth(g as f64)).norm();
                assert!(e < 1e-12, "s {s}, frame {g}: {e}");
            }
        }
    }

    #[test]
    fn surfaces_are_interpolated_linearly_in_time() {
        let before = [Vector3::new(0.0, 0.0, 0.0), Vector3::new(1.0, 1.0, 1.0)];
        let at = [Vector3::new(4.0, 0.0, 0.0), Vector3::new(1.0, 5.0, 1.0)];
        let mid = surface_at(&before, &at, 0.25);
        assert_eq!(mid[0], Vector3::new(3.0, 0.0, 0.0));
        assert_eq!(mid[1], Vector3::new(1.0, 4.0, 1.0));
        assert_eq!(surface_at(&before, &at, -0.25), mid);
        assert_eq!(surface_at(&before, &at, 0.0), at.to_vec());
    }

    #[test]
    fn offsets_from_recording_clocks() {
        let clock = |first_frame, trigger| RecordingClock {
            first_frame,
            frame_rate_hz: 1000.0,
            trigger,
        };
        // Same trigger, camera c kept 2 more frames before it: its frame G + 2 is the
        // reference's G.
        assert_eq!(
            suggested_offset(&clock(-100, None), &clock(-102, None)),
            Some((2.0, OffsetBasis::CommonTrigger))
        );
        // Camera c triggered 1.5 ms later: the same instant has a number 1.5 lower there.
        let t = 1_766_620_800;
        let (o, basis) = suggested_offset(
            &clock(-100, Some((t, 999_500_000))),
            &clock(-100, Some((t + 1, 1_000_000))),
        )
        .unwrap();
        assert_eq!(basis, OffsetBasis::TriggerTimes);
        assert!((o + 1.5).abs() < 1e-6, "{o}");
        // The offset maps the reference's frame onto the camera's frame of the same instant.
        let exposed = |c: &RecordingClock, p: f64| {
            let (s, n) = c.trigger.unwrap();
            (s - t) as f64 + f64::from(n) * 1e-9 + (c.first_frame as f64 + p) / c.frame_rate_hz
        };
        let (r, c) = (
            clock(-7, Some((t, 250_000))),
            clock(-3, Some((t, 2_250_000))),
        );
        let (o, _) = suggested_offset(&r, &c).unwrap();
        assert!((exposed(&r, 40.0) - exposed(&c, 40.0 + o)).abs() < 1e-9);
        let mut other = clock(0, None);
        other.frame_rate_hz = 500.0;
        assert_eq!(suggested_offset(&clock(0, None), &other), None);
    }
}
