//! Thin adapters from the pipeline's output to the figures' input.
//!
//! A [`Reconstruction`] holds per wing and frame the metrics (measured on the fitted surface
//! at the run's tessellation level) and per wing the stroke over its longest run of fitted
//! frames (row 0 = frame index `start`). The surfaces themselves are re-tessellated from the
//! fitted control points by [`pipeline::export_view`], the same surfaces the metrics were
//! measured on, and the camber lines of the stroke's frames measured again on them
//! ([`pipeline::camber::with_camber_lines`]: the stored form does not keep them).

use nodus_recon::export::Faces;
use nodus_recon::measure::WingMetrics;
use nodus_recon::pipeline::{self, Reconstruction, StrokeOutcome, WingInput};

use super::input::{FrameInput, Metric, Sample, StrokeSeries, Window};
use super::{FigureError, WingFigures};

/// What [`from_reconstruction`] gives.
#[derive(Debug, Clone, PartialEq)]
pub struct ReconstructionFigures {
    /// One set per wing with a stroke analysis, in the reconstruction's order.
    pub wings: Vec<WingFigures>,
    /// (wing, the pipeline's reason) for each wing left out.
    pub skipped: Vec<(String, String)>,
}

/// Figs 6–9 of every wing of `rec` that has a stroke analysis; `wings` are the run's inputs
/// (templates, to re-tessellate the fitted surfaces). A wing without one (too few fitted
/// frames) is left out and named in the second list with the pipeline's reason.
///
/// # Errors
/// [`FigureError::Input`] if the surfaces cannot be re-tessellated (a wing of `rec` with no
/// input, or a template that does not tessellate).
pub fn from_reconstruction(
    rec: &Reconstruction,
    wings: &[WingInput],
) -> Result<ReconstructionFigures, FigureError> {
    // The frame rate only labels the exporters' time axis, which the figures do not use.
    let view = pipeline::export_view(rec, wings, rec.options.frame_rate_hz.unwrap_or(1.0))
        .map_err(|e| FigureError::Input(e.to_string()))?;
    let mut figures = Vec::new();
    let mut skipped = Vec::new();
    for (wi, (w, track)) in rec.wings.iter().zip(&view.wings).enumerate() {
        let (start, stroke) = match &w.stroke {
            StrokeOutcome::Analysed { start, stroke } => (*start, stroke),
            StrokeOutcome::NotAnalysed { reason } => {
                skipped.push((w.name.clone(), reason.clone()));
                continue;
            }
        };
        let triangles: Vec<[usize; 3]> = match &track.faces {
            Faces::Quads(q) => q
                .iter()
                .flat_map(|&[a, b, c, d]| [[a, b, c], [a, c, d]])
                .collect(),
            Faces::Triangles(t) => t.clone(),
        };
        // The stroke's frames with their camber lines (Fig 6), which the stored form leaves
        // to be measured again from the control points.
        let measured: std::collections::BTreeMap<usize, WingMetrics> =
            pipeline::camber::with_camber_lines(rec, wings, wi, start..start + stroke.frames.len())
                .map_err(|e| FigureError::Input(e.to_string()))?
                .into_iter()
                .collect();
        let frames: Vec<FrameInput> = measured
            .iter()
            .filter_map(|(&j, metrics)| {
                Some(FrameInput {
                    index: j - start,
                    metrics,
                    spread: w.frames[j].spread.as_ref(),
                    positions: &track.frames.get(j)?.as_ref()?.positions,
                    triangles: &triangles,
                })
            })
            .collect();
        figures.push(WingFigures::from_measure(
            &w.name,
            stroke,
            rec.first_frame + start,
            &frames,
        ));
    }
    Ok(ReconstructionFigures {
        wings: figures,
        skipped,
    })
}

/// Figs 7–8 of one wing of an aggregate across operators: the mean per frame and cut with
/// ± s.d. error bars, on the time axis of `timing`'s stroke (a member reconstruction's: the
/// operators filmed the same flight, so their strokes share one timing to within clicking).
/// `Aggregate` frames are 1-based frame numbers; `timing.first_frame` is that of row 0.
///
/// # Errors
/// [`FigureError::Input`] if `timing` has no stroke analysis of `wing`.
pub fn aggregate_series(
    agg: &nodus_recon::aggregate::Aggregate,
    timing: &Reconstruction,
    wing: &str,
) -> Result<(StrokeSeries, StrokeSeries), FigureError> {
    let w = timing.wing(wing).ok_or_else(|| {
        FigureError::Input(format!("no wing {wing:?} in the timing reconstruction"))
    })?;
    let (start, stroke) = match &w.stroke {
        StrokeOutcome::Analysed { start, stroke } => (*start, stroke),
        StrokeOutcome::NotAnalysed { reason } => {
            return Err(FigureError::Input(format!(
                "wing {wing:?} has no stroke analysis: {reason}"
            )));
        }
    };
    let window = Window::from_stroke(stroke, timing.first_frame + start);
    let samples = |name: &'static str| {
        agg.metrics
            .iter()
            .filter(move |m| m.wing == wing && m.metric == name)
            .filter_map(move |m| {
                let row = m
                    .frame
                    .checked_sub(timing.first_frame)?
                    .checked_sub(start)?;
                Some(Sample {
                    direction: m.direction,
                    station: m.cut,
                    index: row,
                    value: m.stats.mean,
                    sd: m.stats.sd,
                    identifiable: true,
                })
            })
    };
    let n = Some(agg.operators.len());
    let mut camber =
        StrokeSeries::from_samples(wing, Metric::CamberRatio, &window, samples("camber_ratio"));
    let mut twist = StrokeSeries::from_samples(wing, Metric::Twist, &window, samples("twist_deg"));
    camber.operators = n;
    twist.operators = n;
    Ok((camber, twist))
}
