//! Fig 8: local twist α_k (degrees) against t/Γ over one wing-beat, chord-wise and span-wise,
//! one line per cut, the stroke reversal dashed; ± s.d. error bars for an aggregate across
//! operators, a ± 1 posterior s.d. band and hollow rings where the markers do not see the value
//! for one reconstruction (Koehler et al. 2012, Fig. 8).

use super::FigureError;
use super::axes::{StrokeFigure, stroke_figure};
use super::input::StrokeSeries;

/// The SVG of Fig 8 for `input` (its metric should be twist).
///
/// # Errors
/// [`FigureError::Draw`] if plotting fails.
pub fn svg(input: &StrokeSeries) -> Result<String, FigureError> {
    stroke_figure(
        input,
        &StrokeFigure {
            title: "Local twist",
            y_desc: [
                "chord-wise twist α (degrees)",
                "span-wise twist α (degrees)",
            ],
            include_zero: true,
            y_decimals: 1,
        },
    )
}
