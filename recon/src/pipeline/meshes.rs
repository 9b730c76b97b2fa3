//! The fitted surfaces of a [`Reconstruction`] as the exporters' input
//! ([`crate::export::Reconstruction`]): each wing's fitted control points re-tessellated at
//! the run's level (the surface the metrics were measured on); frames not fitted are `None`.
//!
//! # Units
//! mm, world; the frame rate in Hz.

use super::{PipelineError, Reconstruction, WingInput};
use crate::export::{self, Faces, UpAxis, WingFrame, WingTrack};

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
    export_view_at(rec, wings, frame_rate_hz, surfaces, rec.options.level)
}

/// As [`export_view_of`], tessellated at subdivision `level` instead of the run's: a lighter
/// copy for viewing (each level has about 4× the vertices of the one before). The control
/// points are the same at every level.
///
/// # Errors
/// As [`export_view`].
pub fn export_view_at(
    rec: &Reconstruction,
    wings: &[WingInput],
    frame_rate_hz: f64,
    surfaces: Surfaces,
    level: usize,
) -> Result<export::Reconstruction, PipelineError> {
    let all = Selection {
        wing: None,
        frames: 0..rec.frames,
        level,
    };
    export_selection(rec, wings, frame_rate_hz, surfaces, &all)
}

/// Which part of a reconstruction [`export_selection`] tessellates.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Selection<'a> {
    /// One wing by name, or every wing.
    pub wing: Option<&'a str>,
    /// Indices into the reconstruction's frames; the others are `None` in the view (their
    /// indices keep their meaning).
    pub frames: std::ops::Range<usize>,
    /// The subdivision level.
    pub level: usize,
}

/// As [`export_view_at`], for a selection only: serving one wing's frame tessellates that
/// frame, not the whole trial (4 000 tessellations and about 1 GB for 4 wings × 1000
/// frames at level 3).
///
/// # Errors
/// As [`export_view`].
pub fn export_selection(
    rec: &Reconstruction,
    wings: &[WingInput],
    frame_rate_hz: f64,
    surfaces: Surfaces,
    selection: &Selection,
) -> Result<export::Reconstruction, PipelineError> {
    let level = selection.level;
    let tracks =
        rec.wings
            .iter()
            .filter(|w| selection.wing.is_none_or(|name| name == w.name))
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
                let tess = crate::fit::model::tessellator(&input.template, level)
                    .map_err(template_error)?;
                let mut quads = None;
                let frames = w
                    .frames
                    .iter()
                    .enumerate()
                    .map(|(i, f)| {
                        if !selection.frames.contains(&i) {
                            return None;
                        }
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
                    tess.evaluate(&input.template.vertices)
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

#[cfg(test)]
mod tests {
    use super::super::tests::{inputs, operator_trial, run_points};
    use super::super::{PipelineOptions, UncertaintyOptions};
    use super::*;
    use crate::synth::MarkerLayout;

    /// A selection tessellates its wing and frames exactly as the whole view does and leaves
    /// the other frames out; a lower level has the same control points and about a quarter of
    /// the vertices.
    #[test]
    fn a_selection_is_part_of_the_whole_view() {
        let (b, xy) = operator_trial(MarkerLayout::Default, 0.5, 11, 0.25);
        let inp = inputs(&b);
        let options = PipelineOptions {
            uncertainty: UncertaintyOptions {
                draws: 0,
                ..UncertaintyOptions::default()
            },
            ..PipelineOptions::default()
        };
        let rec = run_points(&inp, &xy, &options).unwrap();
        let whole = export_view(&rec, &inp.wings, 1000.0).unwrap();
        let w = &rec.wings[1];
        let i = w
            .frames
            .iter()
            .position(|f| f.fit.fitted().is_some())
            .expect("a fitted frame");
        let level = rec.options.level;
        let selection = Selection {
            wing: Some(&w.name),
            frames: i..i + 1,
            level,
        };
        let part =
            export_selection(&rec, &inp.wings, 1000.0, Surfaces::Deformable, &selection).unwrap();
        assert_eq!(part.wings.len(), 1);
        let (track, full) = (&part.wings[0], &whole.wings[1]);
        assert_eq!((&track.name, &full.name), (&w.name, &w.name));
        assert_eq!(track.frames.len(), full.frames.len());
        for (j, f) in track.frames.iter().enumerate() {
            if j == i {
                assert_eq!(f, &full.frames[j], "frame {j}: as in the whole view");
            } else {
                assert!(f.is_none(), "frame {j} is not selected");
            }
        }

        let light =
            export_view_at(&rec, &inp.wings, 1000.0, Surfaces::Deformable, level - 1).unwrap();
        let (a, b) = (
            light.wings[1].frames[i].as_ref().unwrap(),
            full.frames[i].as_ref().unwrap(),
        );
        assert_eq!(a.control, b.control);
        let ratio = b.positions.len() as f64 / a.positions.len() as f64;
        assert!((3.0..4.5).contains(&ratio), "{ratio}");
    }
}
