//! Calibration reports as Nodus stores and serves them: recon's report with camera indices
//! replaced by camera ids and non-finite values as null (JSON has no NaN). Stored as JSON in
//! `calibration.report_json` when a calibration is made (by the API or a bundle import) and
//! returned unchanged by the API, so this type is both a storage format and part of the wire
//! format; it lives outside `http` because the importer writes it too.

use nodus_recon as recon;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// How to compute DLT coefficients from a rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum SolverDto {
    /// Hartley-normalized homogeneous DLT refined by Levenberg–Marquardt (the default).
    #[default]
    Normalized,
    /// DLTdv's unnormalized linear least squares, for exact reproduction of DLTdv.
    Dltdv,
}

impl From<SolverDto> for recon::calibrate::Solver {
    fn from(s: SolverDto) -> Self {
        match s {
            SolverDto::Normalized => Self::Normalized,
            SolverDto::Dltdv => Self::Dltdv,
        }
    }
}

impl SolverDto {
    /// The stored name.
    pub fn as_str(self) -> &'static str {
        match self {
            SolverDto::Normalized => "normalized",
            SolverDto::Dltdv => "dltdv",
        }
    }
}

/// One click's reprojection residual.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct PointResidualDto {
    /// Reprojection − click, px.
    pub du_px: f64,
    pub dv_px: f64,
    /// |reprojection − click|, px.
    pub error_px: f64,
}

/// A camera's intrinsics and extrinsics, by RQ decomposition of its DLT.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct DecompositionDto {
    /// Camera centre, mm, world frame.
    pub centre_mm: [f64; 3],
    /// Principal distance along u, px.
    pub focal_u_px: f64,
    /// Principal distance along v, px (negative for a lower-left image convention).
    pub focal_v_px: f64,
    /// (|f_u| + |f_v|)/2, px, as DLTdv reports it.
    pub principal_distance_px: f64,
    /// Principal point, px, in the trial's image convention.
    pub principal_point_px: [f64; 2],
    pub skew_px: f64,
    /// |f_v|/f_u.
    pub aspect_ratio: f64,
    /// World → camera rotation, row-major.
    pub rotation: [[f64; 3]; 3],
}

/// One camera's part of a calibration report.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct CameraReportDto {
    pub camera_id: i64,
    /// Rig points this camera saw.
    pub points_used: usize,
    /// DLTdv's residual sqrt(Σ(Δu²+Δv²)/(2N)), px.
    pub dltdv_residual_px: f64,
    /// Mean Euclidean reprojection error, px.
    pub mean_reprojection_px: f64,
    /// Per rig point, null where not seen.
    pub points: Vec<Option<PointResidualDto>>,
    /// Per rig point, the reprojection error against a calibration made without it, px.
    pub leave_one_out_px: Vec<Option<f64>>,
    /// Condition number of the design matrix solved (null if not finite).
    pub condition_number: Option<f64>,
    pub decomposition: Option<DecompositionDto>,
}

/// How well the calibrated cameras reconstruct the rig itself.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct RigReportDto {
    /// Rig points seen by at least two cameras.
    pub points_used: usize,
    /// Mean |X̂ − X|, mm (the paper: 0.1382 mm).
    pub mean_mm: Option<f64>,
    /// Sample s.d. of |X̂ − X|, mm (the paper: 0.0684 mm); null with fewer than 2 points.
    pub sd_mm: Option<f64>,
    pub max_mm: Option<f64>,
    /// Per rig point, null where seen by fewer than 2 cameras.
    pub per_point_mm: Vec<Option<f64>>,
}

/// The calibration report, computed when the calibration was made from a rig.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct CalibrationReportDto {
    pub solver: SolverDto,
    pub cameras: Vec<CameraReportDto>,
    pub rig: RigReportDto,
}

/// A finite value, or None (JSON has no NaN or infinity).
fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

impl CalibrationReportDto {
    /// The report of recon's calibration, with camera indices replaced by camera ids.
    pub fn new(r: &recon::calibrate::CalibrationReport, camera_ids: &[i64]) -> Self {
        let solver = match r.solver {
            recon::calibrate::Solver::Normalized => SolverDto::Normalized,
            recon::calibrate::Solver::Dltdv => SolverDto::Dltdv,
        };
        Self {
            solver,
            cameras: r
                .cameras
                .iter()
                .map(|c| CameraReportDto {
                    camera_id: camera_ids[c.camera],
                    points_used: c.points_used,
                    dltdv_residual_px: c.dltdv_residual_px,
                    mean_reprojection_px: c.mean_reprojection_px,
                    points: c
                        .points
                        .iter()
                        .map(|p| {
                            p.map(|p| PointResidualDto {
                                du_px: p.du_px,
                                dv_px: p.dv_px,
                                error_px: p.error_px,
                            })
                        })
                        .collect(),
                    leave_one_out_px: c
                        .leave_one_out_px
                        .iter()
                        .map(|v| v.and_then(finite))
                        .collect(),
                    condition_number: finite(c.condition_number),
                    decomposition: c.decomposition.map(|d| DecompositionDto {
                        centre_mm: d.centre_mm,
                        focal_u_px: d.focal_u_px,
                        focal_v_px: d.focal_v_px,
                        principal_distance_px: d.principal_distance_px,
                        principal_point_px: d.principal_point_px,
                        skew_px: d.skew_px,
                        aspect_ratio: d.aspect_ratio,
                        rotation: d.rotation,
                    }),
                })
                .collect(),
            rig: RigReportDto {
                points_used: r.rig.points_used,
                mean_mm: finite(r.rig.mean_mm),
                sd_mm: finite(r.rig.sd_mm),
                max_mm: finite(r.rig.max_mm),
                per_point_mm: r
                    .rig
                    .per_point_mm
                    .iter()
                    .map(|v| v.and_then(finite))
                    .collect(),
            },
        }
    }
}
