//! Step 1b of the pipeline: the interpolated samples of a wing's markers, re-filled in the
//! wing's own frame.
//!
//! # Why
//! Step 1 ([`super::markers`]) splines each point's world coordinates through time
//! (docs/method.md, "Gap filling"). A flapping wing's markers move fast and on curved paths (the
//! forewing tip ≈ 8 mm per frame at 1000 fps in mid-downstroke), so a world spline across a gap of
//! a few frames cuts the corner. The wing's *shape* changes far more slowly than its pose. On the
//! synthetic trial (`pipeline::tests::wing_frame_gap_filling_beats_the_world_spline`, op1's
//! visibility pattern with exact clicks) the world spline misses the true marker by 1.54 mm
//! RMS on the samples this step re-fills, and the wing-frame spline by 0.38 mm.
//!
//! # Model
//! For wing w with template marker positions p̄_j (the Kabsch source of the fit,
//! [`FitModel::rest_markers`]) and, per frame i, the set O_i of its markers **observed** at i:
//! 1. The frame's pose (R_i, t_i): Kabsch of p̄_j onto the observed m_j(i), j ∈ O_i
//!    ([`crate::fit::kabsch`], unit weights), only where the fit itself would accept that
//!    marker set: |O_i| ≥ the fit's minimum and alignment noise gain ≤
//!    [`crate::fit::MAX_ALIGNMENT_GAIN`]. Other frames have no pose.
//! 2. Per marker j, its wing-frame track ℓ_j(i) = R_iᵀ(m_j(i) − t_i) at the frames where it
//!    is observed and a pose exists, gap-filled exactly like step 1
//!    ([`crate::gapfill::fill_track`]: natural cubic spline per coordinate, interior gaps ≤
//!    `max_gap`, never extrapolated).
//! 3. Every sample of j that step 1 marked `interpolated` and whose frame has a pose and a
//!    filled ℓ_j(i) becomes m_j(i) = R_i ℓ_j(i) + t_i, flagged
//!    [`PointSample::wing_frame`]. The others keep the world spline.
//!
//! Observed and missing samples are never touched, and provenance stays `interpolated`:
//! this changes how a gap is bridged, not which samples are measured. A point used by two
//! wings (not expected) is re-filled by the first.
//!
//! # Units
//! mm; frames.

use nalgebra::Vector3;

use super::markers::{PointSample, PointTrack};
use crate::fit::{FitModel, MAX_ALIGNMENT_GAIN, RigidTransform, kabsch};
use crate::gapfill::{Provenance, fill_track};

/// Re-fills the interpolated samples of the markers `point_index[j]` (template marker j →
/// point) in the wing frame of `model` (module docs); `claimed[p]` marks points already
/// re-filled by an earlier wing and is updated. Returns how many samples were re-filled.
pub(super) fn refill(
    model: &FitModel,
    point_index: &[usize],
    points: &mut [PointTrack],
    claimed: &mut [bool],
    max_gap: usize,
) -> usize {
    let frames = points.first().map_or(0, |p| p.samples.len());
    let observed = |s: &PointSample| s.provenance == Provenance::Observed;
    let rest = model.rest_markers();
    let min_markers = model.options().min_markers;
    let poses: Vec<Option<RigidTransform>> = (0..frames)
        .map(|i| {
            let vis: Vec<usize> = (0..point_index.len())
                .filter(|&j| observed(&points[point_index[j]].samples[i]))
                .collect();
            if vis.len() < min_markers.max(3) || model.alignment_gain(&vis) > MAX_ALIGNMENT_GAIN {
                return None;
            }
            let src: Vec<Vector3<f64>> = vis.iter().map(|&j| rest[j]).collect();
            let dst: Vec<Vector3<f64>> = vis
                .iter()
                .map(|&j| points[point_index[j]].position(i).expect("observed"))
                .collect();
            kabsch(&src, &dst, &vec![1.0; vis.len()]).ok()
        })
        .collect();
    let mut count = 0;
    for &p in point_index {
        if std::mem::replace(&mut claimed[p], true) {
            continue;
        }
        let track = &mut points[p];
        let local: Vec<Option<Vector3<f64>>> = (0..frames)
            .map(|i| {
                let pose = poses[i].as_ref()?;
                let s = &track.samples[i];
                observed(s).then(|| {
                    pose.rotation.transpose()
                        * (track.position(i).expect("observed") - pose.translation)
                })
            })
            .collect();
        let filled = fill_track(&local, max_gap);
        for (i, s) in track.samples.iter_mut().enumerate() {
            if s.provenance != Provenance::Interpolated {
                continue;
            }
            if let (Some(pose), Some(l)) = (&poses[i], filled.points[i]) {
                s.xyz_mm = Some(pose.apply(&l).into());
                s.wing_frame = true;
                count += 1;
            }
        }
    }
    count
}
