//! The fitted surfaces of a [`Reconstruction`] as the exporters' input
//! ([`crate::export::Reconstruction`]): each wing's fitted control points re-tessellated at
//! the run's level (the surface the metrics were measured on); frames not fitted are `None`.
//!
//! # Units
//! mm, world; the frame rate in Hz.

use super::{PipelineError, Reconstruction, WingInput};
use crate::export::{self, Faces, UpAxis, WingFrame, WingTrack};
use crate::fit::FitModel;

/// Which of a frame's surfaces to export.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Surfaces {
    /// The deformable fit (the surface the metrics were measured on).
    Deformable,
    /// The `paper` rigid baseline: the rest template placed on the plane of three markers.
    Paper,
    /// The `best-fit` rigid baseline: the rest template moved by Kabsch over all markers.
    BestFit,
}

/// The exporters' view of `rec`'s deformable fits; `wings` are the run's inputs (the same
/// names and templates). The up axis is the coordinate axis nearest `rec.options.up`.
///
/// # Errors
/// [`PipelineError::Template`] if a template cannot be tessellated;
/// [`PipelineError::InvalidOption`] if a wing of `rec` has no input of that name.
pub fn export_view(
    rec: &Reconstruction,
    wings: &[WingInput],
    frame_rate_hz: f64,
) -> Result<export::Reconstruction, PipelineError> {
    export_view_of(rec, wings, frame_rate_hz, Surfaces::Deformable)
}

/// As [`export_view`], for the chosen surfaces: each frame's control points (deformable fit
/// or rigid baseline) tessellated at the run's level; frames without that surface are `None`.
///
/// # Errors
/// As [`export_view`].
pub fn export_view_of(
    rec: &Reconstruction,
    wings: &[WingInput],
    frame_rate_hz: f64,
    surfaces: Surfaces,
) -> Result<export::Reconstruction, PipelineError> {
    let tracks =
        rec.wings
            .iter()
            .map(|w| {
                let input = wings.iter().find(|i| i.name == w.name).ok_or(
                    PipelineError::InvalidOption {
                        name: "wings",
                        reason: "a reconstructed wing has no input of that name",
                    },
                )?;
                let template_error = |source| PipelineError::Template {
                    wing: w.name.clone(),
                    source,
                };
                let model =
                    FitModel::new(&input.template, rec.fit_options()).map_err(template_error)?;
                let tess = model
                    .tessellator(rec.options.level)
                    .map_err(template_error)?;
                let mut quads = None;
                let frames = w
                    .frames
                    .iter()
                    .map(|f| {
                        let rest = &input.template.vertices;
                        let control = match surfaces {
                            Surfaces::Deformable => f.fit.fitted().map(|fit| fit.control.clone()),
                            Surfaces::Paper => f.paper.control(rest),
                            Surfaces::BestFit => f.best_fit.control(rest),
                        };
                        control.map(|control| {
                            let t = tess.evaluate(&control).flipped_if(input.template.mirrored);
                            quads.get_or_insert_with(|| t.quads.clone());
                            WingFrame::from_tessellation(&t, control)
                        })
                    })
                    .collect();
                let quads = quads.unwrap_or_else(|| {
                    let rest: Vec<[f64; 3]> = model
                        .rest_control()
                        .iter()
                        .map(|p| [p.x, p.y, p.z])
                        .collect();
                    tess.evaluate(&rest)
                        .flipped_if(input.template.mirrored)
                        .quads
                });
                Ok(WingTrack {
                    name: w.name.clone(),
                    faces: Faces::Quads(quads),
                    frames,
                })
            })
            .collect::<Result<Vec<_>, PipelineError>>()?;
    Ok(export::Reconstruction {
        frame_rate_hz,
        first_frame: rec.first_frame,
        up: nearest_axis(rec.options.up),
        wings: tracks,
    })
}

/// The signed coordinate axis with the largest component of `up`.
pub fn nearest_axis(up: [f64; 3]) -> UpAxis {
    let (i, &c) = up
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
        .expect("three components");
    match (i, c >= 0.0) {
        (0, true) => UpAxis::PlusX,
        (0, false) => UpAxis::MinusX,
        (1, true) => UpAxis::PlusY,
        (1, false) => UpAxis::MinusY,
        (_, true) => UpAxis::PlusZ,
        (_, false) => UpAxis::MinusZ,
    }
}
