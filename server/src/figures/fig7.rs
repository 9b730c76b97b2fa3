//! Fig 7: camber ratio h_k/|C_k| (chord-wise) and h_k/|P_k| (span-wise) against t/Γ over one
//! wing-beat, one line per cut, the stroke reversal dashed; ± s.d. error bars for an
//! aggregate across operators, a ± 1 posterior s.d. band and hollow rings where the markers do
//! not see the value for one reconstruction (Koehler et al. 2012, Fig. 7).

use super::FigureError;
use super::axes::{StrokeFigure, stroke_figure};
use super::input::StrokeSeries;

/// The SVG of Fig 7 for `input` (its metric should be camber ratio).
///
/// # Errors
/// [`FigureError::Draw`] if plotting fails.
pub fn svg(input: &StrokeSeries) -> Result<String, FigureError> {
    stroke_figure(
        input,
        &StrokeFigure {
            title: "Camber ratio",
            y_desc: [
                "camber-to-chord ratio h/C (dimensionless)",
                "camber-to-span ratio h/P (dimensionless)",
            ],
            include_zero: true,
            y_decimals: 3,
        },
    )
}
