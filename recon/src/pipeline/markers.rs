//! Step 1 of the pipeline: every point's 3D track with provenance.
//!
//! Per point and frame, the clicks of the cameras that saw it are (optionally) undistorted —
//! convention → upper-left-0 with the profile's image height H, Brown–Conrady inverse,
//! and back — and triangulated when ≥ 2 cameras saw it; the DLTdv residual
//! sqrt(Σ(Δu²+Δv²)/(2n−3)) px is kept. Rays that do not determine a point (parallel) count
//! as missing. Each point's track is then gap-filled ([`crate::gapfill::fill_track`],
//! interior gaps ≤ `max_gap` frames, never extrapolated). Every observed sample also yields
//! an observation for the trial's noise estimate ([`crate::fit::noise`]): its residual,
//! camera count and triangulation gain.
//!
//! # Units
//! mm (world), px (residuals).

use std::ops::ControlFlow;

use nalgebra::{Vector2, Vector3};

use super::{PipelineError, PipelineInput};
use crate::camera::ImageConvention;
use crate::fit::noise::Observation;
use crate::gapfill::{self, Provenance};
use crate::triangulate::{self, TriangulateError};

/// One point at one frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PointSample {
    /// Triangulated or interpolated position, mm; `None` when missing.
    pub xyz_mm: Option<[f64; 3]>,
    pub provenance: Provenance,
    /// DLTdv residual, px (observed samples only).
    pub residual_px: Option<f64>,
    /// Cameras that clicked the point (0 when none).
    pub cameras: usize,
    /// With ≥ 3 cameras: the 0-based camera whose removal lowers the residual most, when
    /// it lowers it significantly at the trial's click noise
    /// ([`crate::triangulate::significance`]).
    pub outlier_camera: Option<usize>,
    /// An interpolated sample bridged in its wing's frame ([`super::wingfill`]) rather than
    /// by the world-coordinate spline.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub wing_frame: bool,
}

/// One point's whole track.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PointTrack {
    /// The point name (DLTdv `pt1`, …).
    pub name: String,
    /// One per frame.
    pub samples: Vec<PointSample>,
}

impl PointTrack {
    /// The position at frame index `i` (observed or interpolated), mm.
    pub fn position(&self, i: usize) -> Option<Vector3<f64>> {
        self.samples[i].xyz_mm.map(Vector3::from)
    }
}

/// Undistorts one click (module docs).
fn undistort(
    profile: &crate::distortion::CameraProfile,
    convention: ImageConvention,
    uv: &Vector2<f64>,
) -> Result<Vector2<f64>, String> {
    let ul0 = ImageConvention::UpperLeft0;
    let h = profile.height_px;
    let ideal = profile
        .undistort(&convention.convert_point(ul0, h, uv))
        .map_err(|e| e.to_string())?;
    Ok(ul0.convert_point(convention, h, &ideal))
}

/// Triangulates and gap-fills every point (module docs), with one noise observation per
/// observed sample; `progress(fraction, message)` is called between frames.
///
/// # Errors
/// [`PipelineError::Click`] for a click that is not finite or cannot be undistorted;
/// [`PipelineError::Cancelled`].
pub(super) fn triangulate_all(
    input: &PipelineInput,
    progress: &mut dyn FnMut(f64, &str) -> ControlFlow<()>,
) -> Result<(Vec<PointTrack>, Vec<Observation>), PipelineError> {
    let subframe: Vec<f64> = input
        .options
        .frame_offsets
        .iter()
        .map(|&o| crate::sync::split_offset(o).1)
        .collect();
    let moved = subframe
        .iter()
        .any(|&s| s != 0.0)
        .then(|| crate::sync::clicks_at_trial_times(input.points, &subframe));
    let xy = moved.as_ref().unwrap_or(input.points);
    let (frames, n_points, n_cams) = (xy.frames(), xy.names.len(), input.dlts.len());
    let mut raw: Vec<Vec<PointSample>> = vec![Vec::with_capacity(frames); n_points];
    let mut views = vec![None; n_cams];
    let mut observations = Vec::new();
    // (point, frame, triangulation) of the samples with an outlier candidate, and every
    // triangulation's residual, for the outlier test once the trial's noise is known.
    let mut candidates: Vec<(usize, usize, triangulate::Triangulation)> = Vec::new();
    let mut residuals: Vec<triangulate::Triangulation> = Vec::new();
    let click_error = |f: usize, p: usize, c: usize, reason: String| PipelineError::Click {
        frame: f + 1,
        point: xy.names[p].clone(),
        camera: c + 1,
        reason,
    };
    for f in 0..frames {
        if progress(f as f64 / frames.max(1) as f64, "triangulating").is_break() {
            return Err(PipelineError::Cancelled);
        }
        for (p, samples) in raw.iter_mut().enumerate() {
            xy.views_into(f, p, &mut views);
            if let Some(profiles) = input.profiles {
                for (c, (v, prof)) in views.iter_mut().zip(profiles).enumerate() {
                    if let Some(uv) = v {
                        *uv = undistort(prof, input.options.convention, uv)
                            .map_err(|r| click_error(f, p, c, r))?;
                    }
                }
            }
            let cameras = views.iter().filter(|v| v.is_some()).count();
            let missing = PointSample {
                xyz_mm: None,
                provenance: Provenance::Missing,
                residual_px: None,
                cameras,
                outlier_camera: None,
                wing_frame: false,
            };
            let sample =
                match triangulate::triangulate_point(input.dlts, &views, input.options.mode) {
                    Ok(t) => {
                        observations.extend(Observation::of(input.dlts, &views, &t));
                        let compact = triangulate::Triangulation {
                            reprojections: Vec::new(),
                            ..t.clone()
                        };
                        if t.outlier.is_some() {
                            candidates.push((p, f, compact.clone()));
                        }
                        residuals.push(compact);
                        PointSample {
                            xyz_mm: Some(t.xyz_mm),
                            provenance: Provenance::Observed,
                            residual_px: Some(t.residual_px),
                            cameras,
                            outlier_camera: t.outlier.map(|o| o.camera),
                            wing_frame: false,
                        }
                    }
                    Err(
                        TriangulateError::TooFewViews { .. } | TriangulateError::Degenerate { .. },
                    ) => missing,
                    Err(TriangulateError::NonFinite { camera, .. }) => {
                        return Err(click_error(f, p, camera, "the click is not finite".into()));
                    }
                    Err(e @ TriangulateError::MismatchedCounts { .. }) => {
                        return Err(click_error(f, p, 0, e.to_string()));
                    }
                };
            samples.push(sample);
        }
    }
    // A candidate stays an outlier camera only if leaving it out lowers the error
    // significantly at the trial's click noise (triangulate::significance).
    let test = triangulate::significance::estimate_noise_px(&residuals)
        .map(triangulate::OutlierTest::at_noise);
    drop(residuals);
    for (p, f, t) in &candidates {
        if !test.is_some_and(|test| test.is_significant(t)) {
            raw[*p][*f].outlier_camera = None;
        }
    }
    let tracks = raw
        .into_iter()
        .zip(&xy.names)
        .map(|(mut samples, name)| {
            let track: Vec<Option<Vector3<f64>>> = samples
                .iter()
                .map(|s| s.xyz_mm.map(Vector3::from))
                .collect();
            let filled = gapfill::fill_track(&track, input.options.max_gap);
            for (s, (x, prov)) in samples
                .iter_mut()
                .zip(filled.points.iter().zip(&filled.provenance))
            {
                if *prov == Provenance::Interpolated {
                    s.xyz_mm = x.map(Into::into);
                    s.provenance = Provenance::Interpolated;
                }
            }
            PointTrack {
                name: name.clone(),
                samples,
            }
        })
        .collect();
    Ok((tracks, observations))
}
