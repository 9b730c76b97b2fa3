//! Fitting one frame (the template editor's preview).

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Where the fitted frame's 3D markers come from: given directly, or triangulated from a
/// digitization's clicks at one frame with a calibration.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FitRequest {
    /// Marker positions, mm, world; template markers not listed are missing in this frame.
    pub markers: Option<Vec<MarkerPosition>>,
    /// Or: triangulate the template's markers from this digitization's clicks…
    pub digitization_id: Option<i64>,
    /// …with this calibration…
    pub calibration_id: Option<i64>,
    /// …at this frame.
    #[schema(minimum = 0)]
    pub frame: Option<i64>,
    /// Tessellation level of the returned surfaces, 0 to 4 (default 2).
    #[schema(minimum = 0, maximum = 4)]
    pub level: Option<usize>,
}

/// A marker's 3D position.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MarkerPosition {
    pub name: String,
    pub xyz_mm: [f64; 3],
}

/// A tessellated limit surface: positions (mm), unit normals and quads of vertex indices.
#[derive(Debug, Serialize, ToSchema)]
pub struct SurfaceDto {
    pub positions: Vec<[f64; 3]>,
    pub normals: Vec<[f64; 3]>,
    pub quads: Vec<[usize; 4]>,
}

/// One marker's residual in a fit.
#[derive(Debug, Serialize, ToSchema)]
pub struct MarkerResidual {
    pub marker: String,
    /// |fitted limit point − marker|, mm; null where the marker is missing.
    pub residual_mm: Option<f64>,
    /// Final Huber weight (1 = full); null where missing or for rigid fits.
    pub weight: Option<f64>,
}

/// A fitted surface (deformable, or a rigid baseline).
#[derive(Debug, Serialize, ToSchema)]
pub struct SurfaceFit {
    /// Fitted control points, mm, world.
    pub control_mm: Vec<[f64; 3]>,
    pub residuals: Vec<MarkerResidual>,
    /// RMS of the visible markers' residuals, mm.
    pub rms_residual_mm: f64,
    /// Markers used.
    pub visible: usize,
    /// Alignment + solve iterations (deformable fit only).
    pub iterations: Option<usize>,
    pub converged: Option<bool>,
    pub surface: SurfaceDto,
}

/// The deformable fit of one frame and both rigid baselines (each null with its reason when
/// it cannot be made).
#[derive(Debug, Serialize, ToSchema)]
pub struct FitResponse {
    pub deformable: SurfaceFit,
    pub best_fit: Option<SurfaceFit>,
    pub paper: Option<SurfaceFit>,
    /// Why a baseline is missing, e.g. a paper marker not visible in this frame.
    pub baseline_errors: Vec<String>,
    /// The 3D markers fitted (given, or triangulated).
    pub markers: Vec<MarkerPosition>,
}
