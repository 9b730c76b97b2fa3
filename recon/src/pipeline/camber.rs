//! The camber lines S_k of stored frames, measured again from their control points
//! ([`super::stored`] does not keep them).
//!
//! # Method
//! For a frame whose deformable fit and metrics are stored: its control points are
//! tessellated at the run's level (`options.level`) with the same stencils, triangles and
//! boundary tags as the run, and [`crate::measure::measure_wing_with`] is applied with the
//! stored limit points of the root and tip markers as A and B. Only the polylines are taken
//! from that measurement: every stored number stays as it was. The control points are the
//! stored (f32) ones, so the lines lie within nanometres of the run's.
//!
//! # Cost
//! One tessellation and one measurement per frame (≈ 0.5 ms at level 3 for the default
//! synthetic wings), so callers ask only for the frames they draw.

use super::output::Reconstruction;
use super::wing::{DeformableFit, MeasuredSurface};
use super::{PipelineError, WingInput};
use crate::measure::WingMetrics;

/// The stored metrics of wing `wing` (an index into `rec.wings`) at each of `frames`
/// (indices) that has a fit and metrics, with their camber lines: measured again where the
/// stored form left them out (module docs), as stored otherwise. `wings` are the run's inputs
/// (by name).
///
/// # Errors
/// [`PipelineError::InvalidOption`] if the wing has no input of its name or `wing` is out of
/// range; [`PipelineError::Template`] or [`PipelineError::Boundary`] if its template does not
/// tessellate as it did in the run.
pub fn with_camber_lines(
    rec: &Reconstruction,
    wings: &[WingInput],
    wing: usize,
    frames: impl IntoIterator<Item = usize>,
) -> Result<Vec<(usize, WingMetrics)>, PipelineError> {
    let invalid = |reason| PipelineError::InvalidOption {
        name: "wings",
        reason,
    };
    let w = rec.wings.get(wing).ok_or(invalid("no such wing"))?;
    let lacks_lines = |m: &WingMetrics| {
        m.chordwise
            .iter()
            .chain(&m.spanwise)
            .any(|c| c.result.as_ref().is_ok_and(|c| c.camber_line.is_empty()))
    };
    let stored: Vec<(usize, &DeformableFit, &WingMetrics)> = frames
        .into_iter()
        .filter_map(|i| {
            let f = w.frames.get(i)?;
            Some((i, f.fit.fitted()?, f.metrics.as_ref()?))
        })
        .collect();
    if !stored.iter().any(|(_, _, m)| lacks_lines(m)) {
        return Ok(stored.into_iter().map(|(i, _, m)| (i, m.clone())).collect());
    }
    let input = wings
        .iter()
        .find(|i| i.name == w.name)
        .ok_or(invalid("a reconstructed wing has no input of that name"))?;
    let surface = MeasuredSurface::new(input, rec.options.level)?;
    let marker = |name: &str| w.markers.iter().position(|m| m == name);
    let ends = marker(&w.root_marker).zip(marker(&w.tip_marker));
    Ok(stored
        .into_iter()
        .map(|(i, fit, m)| {
            let mut m = m.clone();
            if let (true, Some((root, tip))) = (lacks_lines(&m), ends) {
                let (a, b) = (fit.predicted[root], fit.predicted[tip]);
                if let Ok(again) = surface.measure(&fit.control, a, b, &rec.options.stations) {
                    let cuts = m.chordwise.iter_mut().chain(&mut m.spanwise);
                    for (cut, new) in cuts.zip(again.chordwise.into_iter().chain(again.spanwise)) {
                        if let (Ok(c), Ok(n)) = (&mut cut.result, new.result) {
                            c.camber_line = n.camber_line;
                        }
                    }
                }
            }
            (i, m)
        })
        .collect())
}
