//! Per-frame fitting of a wing template's Catmull–Clark surface to its 3D markers, and the
//! rigid baselines (docs/method.md, "Fit").
//!
//! # Model
//! Control points P (N × 3, mm, world). Marker j is the limit point of control vertex c(j):
//! `x_j = a_jᵀ P` with a fixed limit-stencil row, so the fit is linear in P (docs/method.md,
//! "Subdivision surfaces"). Per frame, with visible markers V:
//!
//! ```text
//! P̂ = R P̄ + t                       (weighted Kabsch of the template markers A P̄ onto m_V)
//! min_P Σ_{j∈V} w_j ‖a_jᵀP − m_j‖² + λ S ∫‖∇²(P − P̂)‖²_F dA + ε ‖P − P̂‖²
//! ```
//!
//! with P̄ the template's cage (its marker limit points `A P̄` are the template's markers), the thin-plate energy
//! of the displacement measured on the flat limit surface (module `prior`), S the wing's flat
//! area (mm², making λ dimensionless), ε a ridge of 1e-6 of the data term, and w_j Huber IRLS weights;
//! alignment, solve and re-weighting repeat until no control vertex moves by ≥ 1e-6 mm.
//!
//! # Layout
//! - `rigid`: weighted Kabsch/Umeyama.
//! - `prior`: the thin-plate matrix Q on control-vertex displacements.
//! - `model`: [`FitModel::new`], everything fixed per template (A, Q, Cholesky).
//! - `solve`: [`FitModel::fit`], the per-frame IRLS.
//! - `baseline`: the rigid `paper` and `best-fit` baselines ([`FitModel::rigid`]).
//! - `cv`: leave-one-marker-out prediction and the choice of λ.
//! - `noise`: the trial's marker noise from its residuals, and λ scaled to it.
//! - `smoothing`: λ per wing from the trial's own evidence (REML or GCV over its frames).
//! - `posterior`: the fit's posterior and prior as distributions of the control points, and
//!   draws from them (the uncertainty of every metric).
//! - `temporal`: the temporal prior coupling neighbouring frames (second differences of the
//!   smooth shape components, μ by C_p); `banded`: the block-banded Cholesky it solves with.
//!
//! # The default λ
//! [`FitModel`] takes λ and k as given. The pipeline chooses λ per wing from the wing's own
//! frames (`smoothing`: Mallows' C_p with the trial's marker noise σ̂ from the triangulation
//! residuals by default; REML and GCV as options), starting from the noise-scaled value
//! λ = 0.1·(σ̂/σ_ref)², clamped to [1e-3, 1] (`noise`, the rule before; [`DEFAULT_LAMBDA`] was
//! chosen by leave-one-marker-out cross-validation on one synthetic recipe, `cv`). Huber's k
//! follows the noise: k = max(0.25 mm, 2.795 σ̂), the 95 % point of a clean marker's 3D error
//! norm.
//!
//! # Minimum marker count
//! [`DEFAULT_MIN_MARKERS`] = 4. Three non-collinear markers fix the rigid alignment but leave
//! nothing to check it with, and the thin-plate prior is blind to affine maps of the template
//! (its null space), so with 3 markers the surface is an arbitrary shear/stretch of the template
//! through them with identically zero residuals. A fourth marker is the first redundancy that
//! makes a residual (and so a bad frame) visible. Frames below the minimum are refused with
//! [`FitError::TooFewMarkers`], never fitted.
//!
//! # Poorly constrained frames
//! A count is not enough: four visible markers in one span-wise row (the rest hidden behind
//! the other wing) leave the wing's roll about that row to the noise, and both the deformable
//! fit and the best-fit baseline then swing the whole surface by millimetres. The fit refuses
//! a frame with [`FitError::PoorlyConstrained`] when its **alignment noise gain**
//! ([`FitModel::alignment_gain`]: the first-order RMS surface error of the rigid alignment alone
//! per unit of isotropic marker noise) exceeds [`MAX_ALIGNMENT_GAIN`] = 2, i.e. when the
//! alignment would spread marker noise onto the surface at more than twice its size. On the
//! synthetic trials a full set of 16 markers has a gain of ≈ 0.4, frames missing up to half of
//! them (spread over the wing) 0.4–0.8, and frames left with one row of markers 3–100+: the
//! threshold sits in that gap, and the gain depends only on which markers are visible.
//!
//! # Units
//! mm throughout (world frame of the markers); λ dimensionless; residuals mm.
//!
//! # References
//! - Koehler et al. (2012), J. Exp. Biol. 215:3018 (template-based subdivision surfaces).
//! - docs/method.md, "Fit" (formulation); Halstead, Kass & DeRose (1993) (limit masks).
//! - Huber (1964), *Robust estimation of a location parameter*; Holland & Welsch (1977) (IRLS).

pub mod banded;
pub mod baseline;
pub mod cv;
pub mod model;
pub mod noise;
pub mod posterior;
pub mod prior;
pub mod rigid;
pub mod smoothing;
pub mod solve;
pub mod temporal;

use nalgebra::Vector3;

pub use baseline::PaperMarkers;
pub use cv::{LambdaScore, LooReport, cross_validate_lambda, leave_one_out};
pub use model::FitModel;
pub use rigid::{RigidError, RigidTransform, kabsch};
pub use smoothing::{Criterion, LambdaRule, SmoothingChoice};

use crate::subdiv::TopologyError;
use crate::template::TemplateError;

/// The default thin-plate weight λ (dimensionless; see the module docs and `cv`).
pub const DEFAULT_LAMBDA: f64 = 0.1;
/// Default Huber threshold k, mm: 2.5 σ for σ ≈ 0.1 mm, the per-coordinate triangulation
/// error of 0.7 px clicks at 0.195 mm/px seen by 2–3 cameras (docs/method.md, "Smoothing").
/// k compares a 3D residual norm, so the pipeline raises it to 2.795 σ̂ of the trial's own
/// noise where that is larger (`noise`); 0.25 mm is then its floor.
pub const DEFAULT_HUBER_K_MM: f64 = 0.25;
/// Frames whose visible markers have an alignment noise gain above this are refused with
/// [`FitError::PoorlyConstrained`] (module docs, [`FitModel::alignment_gain`]).
pub const MAX_ALIGNMENT_GAIN: f64 = 2.0;
/// Default minimum number of visible markers (module docs).
pub const DEFAULT_MIN_MARKERS: usize = 4;
/// Default convergence tolerance: largest control-vertex move between iterations, mm
/// (docs/method.md, "Fit").
pub const DEFAULT_TOLERANCE_MM: f64 = 1e-6;
/// Default iteration cap. A clean frame converges in 2 iterations; IRLS for Huber converges
/// linearly, and a gross outlier on a high-leverage marker (its weight sets most of its own
/// residual) contracts by only ~0.8 per iteration, so 1e-6 mm from a 3 mm outlier takes ~70.
pub const DEFAULT_MAX_ITERATIONS: usize = 100;

/// Fit settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// Thin-plate weight λ (> 0, dimensionless).
    pub lambda: f64,
    /// Huber threshold k, mm (> 0; `f64::INFINITY` for plain least squares).
    pub huber_k_mm: f64,
    /// Frames with fewer visible markers are refused (≥ 3).
    pub min_markers: usize,
    /// Convergence: largest control-vertex move, mm.
    pub tolerance_mm: f64,
    /// Iteration cap (≥ 1).
    pub max_iterations: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            lambda: DEFAULT_LAMBDA,
            huber_k_mm: DEFAULT_HUBER_K_MM,
            min_markers: DEFAULT_MIN_MARKERS,
            tolerance_mm: DEFAULT_TOLERANCE_MM,
            max_iterations: DEFAULT_MAX_ITERATIONS,
        }
    }
}

impl FitOptions {
    fn validate(&self) -> Result<(), FitError> {
        let bad = |name: &'static str, reason: &'static str| {
            Err(FitError::InvalidOption { name, reason })
        };
        if !(self.lambda > 0.0 && self.lambda.is_finite()) {
            return bad("lambda", "must be a finite number > 0");
        }
        if self.huber_k_mm.is_nan() || self.huber_k_mm <= 0.0 {
            return bad("huber_k_mm", "must be > 0 (infinity disables Huber)");
        }
        if self.min_markers < 3 {
            return bad("min_markers", "must be at least 3 (rigid alignment)");
        }
        if self.tolerance_mm.is_nan() || self.tolerance_mm <= 0.0 {
            return bad("tolerance_mm", "must be > 0");
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", "must be at least 1");
        }
        Ok(())
    }
}

/// Why a template cannot be prepared or a frame cannot be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("invalid template: {0}")]
    Template(#[from] TemplateError),
    #[error("template mesh: {0}")]
    Topology(#[from] TopologyError),
    #[error("option {name}: {reason}")]
    InvalidOption {
        name: &'static str,
        reason: &'static str,
    },
    /// The frame has one entry per marker of a different template.
    #[error("expected {expected} marker entries (one per template marker), got {got}")]
    MarkerCount { expected: usize, got: usize },
    #[error("marker {marker} has a non-finite coordinate")]
    NonFinite { marker: usize },
    /// Too few visible markers: the frame is flagged, not fitted.
    #[error("{visible} visible markers, at least {required} are needed")]
    TooFewMarkers { visible: usize, required: usize },
    #[error("the visible markers are collinear ({spread_mm:.2e} mm off their line)")]
    Collinear { spread_mm: f64 },
    /// The visible markers fix the wing's rigid placement too poorly (nearly collinear, or
    /// bunched on one part of the wing): the frame is flagged, not fitted (module docs).
    #[error(
        "the visible markers constrain the wing's placement poorly: alignment noise gain {gain:.2} > {max}"
    )]
    PoorlyConstrained { gain: f64, max: f64 },
    #[error("the normal equations are singular")]
    Singular,
    #[error("the template has no leading/trailing-edge markers for the paper baseline")]
    PaperUnavailable,
    #[error("marker {marker} of the paper baseline is not visible in this frame")]
    PaperMarkerMissing { marker: String },
}

/// One frame's deformable fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameFit {
    /// Fitted control points, mm, world (tessellate with [`FitModel::tessellator`]).
    pub control: Vec<Vector3<f64>>,
    /// The final rigid alignment of the rest cage (template frame → world).
    pub alignment: RigidTransform,
    /// The fitted limit point of every marker (visible or not), mm, world.
    pub predicted: Vec<Vector3<f64>>,
    /// ‖a_jᵀP − m_j‖ per marker, mm; `None` for missing markers.
    pub residuals_mm: Vec<Option<f64>>,
    /// Final Huber weight per marker (1 = full weight); `None` for missing markers.
    pub weights: Vec<Option<f64>>,
    /// RMS of the visible residuals, mm.
    pub rms_residual_mm: f64,
    /// Number of visible markers used.
    pub visible: usize,
    /// Alignment + solve iterations performed.
    pub iterations: usize,
    /// Whether the surface moved by less than the tolerance in the last iteration.
    pub converged: bool,
}

/// Which rigid baseline (docs/method.md, "Fit").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Baseline {
    /// Plane through root, leading-edge 75 % and trailing-edge 50 % markers.
    Paper,
    /// Kabsch over all visible markers.
    BestFit,
}

/// One frame's rigid baseline.
#[derive(Debug, Clone, PartialEq)]
pub struct RigidFit {
    pub baseline: Baseline,
    /// The rigidly moved rest cage, mm, world.
    pub control: Vec<Vector3<f64>>,
    pub transform: RigidTransform,
    /// The moved template's marker positions, mm, world.
    pub predicted: Vec<Vector3<f64>>,
    /// Per marker, mm; `None` for missing markers.
    pub residuals_mm: Vec<Option<f64>>,
    pub visible: usize,
}

#[cfg(test)]
mod tests;
