//! Calibrations (rigs, imported coefficients, lens profiles), triangulation and epipolar lines.

use nodus_recon as recon;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::{CalibrationReportDto, ImageConvention, SolverDto};

/// A calibration rig: known 3D points and each camera's clicks of them.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RigInput {
    /// The rig's points, mm, in the world frame the calibration defines.
    pub points_mm: Vec<[f64; 3]>,
    /// Per camera, its click of every rig point (null where not seen), px.
    pub views: Vec<RigView>,
    /// Default `normalized`.
    pub solver: Option<SolverDto>,
}

/// One camera's clicks of the rig.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RigView {
    pub camera_id: i64,
    /// One entry per rig point, `[u, v]` px or null.
    pub points_px: Vec<Option<[f64; 2]>>,
}

/// A rig given as the CSV files DLTcal and easyWand use.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RigCsvInput {
    /// Header row, then `X,Y,Z` in mm per rig point.
    pub rig_csv: String,
    /// DLTcal-style clicks: header `cam1_X,cam1_Y,cam2_X,…`, one row per rig point, NaN = not
    /// seen.
    pub points_csv: String,
    /// The trial's camera for each camera column pair, in order.
    pub camera_ids: Vec<i64>,
    /// Default `normalized`.
    pub solver: Option<SolverDto>,
}

/// One camera's 11 DLT coefficients, as given.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CameraDlt {
    pub camera_id: i64,
    /// L1…L11, exactly as given.
    pub dlt: [f64; 11],
}

/// One camera of a stored calibration.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct CalibrationCameraDto {
    pub camera_id: i64,
    /// L1…L11 in the trial's image convention.
    pub dlt: [f64; 11],
    /// The camera's lens profile, when imported with one.
    pub profile: Option<ProfileDto>,
}

/// A camera's intrinsics and Brown–Conrady distortion, as a 12-column profile row holds them.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct ProfileDto {
    /// Focal length, px.
    pub focal_px: f64,
    pub width_px: f64,
    pub height_px: f64,
    /// Principal point, px, upper-left-0.
    pub cx_px: f64,
    pub cy_px: f64,
    pub aspect_ratio: f64,
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
    pub k3: f64,
}

impl From<&recon::distortion::CameraProfile> for ProfileDto {
    fn from(p: &recon::distortion::CameraProfile) -> Self {
        Self {
            focal_px: p.focal_px,
            width_px: p.width_px,
            height_px: p.height_px,
            cx_px: p.cx_px,
            cy_px: p.cy_px,
            aspect_ratio: p.aspect_ratio,
            k1: p.k1,
            k2: p.k2,
            p1: p.p1,
            p2: p.p2,
            k3: p.k3,
        }
    }
}

/// DLT coefficients as DLTdv, easyWand and Argus write them.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CoefficientsCsvInput {
    /// 11 rows, one column per camera, no header.
    pub csv: String,
    /// The trial's camera for each column, in order.
    pub camera_ids: Vec<i64>,
}

/// A new calibration. Give exactly one of `rig`, `rig_csv`, `coefficients` and
/// `coefficients_csv`.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CalibrationCreate {
    /// 1–200 characters, unique within the trial.
    #[schema(min_length = 1, max_length = 200)]
    pub name: String,
    /// The image convention of the clicks or coefficients given; they are converted to the
    /// trial's. Default: the trial's own.
    pub convention: Option<ImageConvention>,
    pub rig: Option<RigInput>,
    pub rig_csv: Option<RigCsvInput>,
    pub coefficients: Option<Vec<CameraDlt>>,
    pub coefficients_csv: Option<CoefficientsCsvInput>,
    /// With imported coefficients: the easyWand/Argus `profile.txt` of the same cameras, one
    /// 12-column row per camera in the same order (`camNum f width height cx cy AR k1 k2 p1
    /// p2 k3`, principal point in upper-left-0 px). Clicks are then undistorted before
    /// triangulation, as those coefficients require.
    pub profiles_txt: Option<String>,
}

/// A calibration: DLT coefficients per camera in the trial's image convention, and (for rig
/// calibrations) the report.
#[derive(Debug, Serialize, ToSchema)]
pub struct CalibrationDto {
    pub id: i64,
    pub trial_id: i64,
    pub name: String,
    /// `rig` or `import`.
    pub source: String,
    pub solver: Option<SolverDto>,
    /// The convention of the coefficients: the trial's.
    pub image_convention: ImageConvention,
    pub cameras: Vec<CalibrationCameraDto>,
    pub report: Option<CalibrationReportDto>,
    pub created_by: Option<i64>,
    pub version: i64,
    pub created_at: String,
}

/// How to triangulate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum ModeDto {
    /// DLTdv's linear least squares (reproduces DLTdv's xyzpts).
    Dltdv,
    /// Linear start refined on reprojection error (the default).
    #[default]
    Optimal,
}

impl From<ModeDto> for recon::triangulate::Mode {
    fn from(m: ModeDto) -> Self {
        match m {
            ModeDto::Dltdv => Self::Dltdv,
            ModeDto::Optimal => Self::Optimal,
        }
    }
}

/// A click in one camera, px in the trial's image convention.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Click {
    pub camera_id: i64,
    pub u: f64,
    pub v: f64,
}

/// Points to triangulate: each a set of clicks of the same marker in different cameras.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TriangulateRequest {
    /// Default `optimal`.
    pub mode: Option<ModeDto>,
    /// 1 to 1000 points.
    #[schema(min_items = 1, max_items = 1000)]
    pub points: Vec<Vec<Click>>,
}

/// A camera's reprojection of a triangulated point.
#[derive(Debug, Serialize, ToSchema)]
pub struct ReprojectionDto {
    pub camera_id: i64,
    /// The point projected into this camera, px.
    pub u: f64,
    pub v: f64,
    /// Distance to the click, px.
    pub error_px: f64,
}

/// One triangulated point, or why it could not be.
#[derive(Debug, Serialize, ToSchema)]
pub struct TriangulatedPoint {
    /// mm, world frame; null when `error` says why not.
    pub xyz_mm: Option<[f64; 3]>,
    /// DLTdv's residual sqrt(Σ(Δu²+Δv²)/(2n−3)), px; null when there is no position.
    pub residual_px: Option<f64>,
    /// Cameras used.
    pub camera_count: usize,
    pub reprojections: Vec<ReprojectionDto>,
    /// With ≥ 3 cameras: the camera whose removal lowers the residual most, when it lowers
    /// it significantly (a χ² test at α = 10⁻³ on the drop in squared reprojection error, at
    /// the request's click noise: estimated from its points when it has 20 or more, else
    /// 1 px), a likely mis-click; and the residual without it.
    pub outlier_camera_id: Option<i64>,
    pub residual_without_outlier_px: Option<f64>,
    /// Why this point has no position (e.g. fewer than 2 cameras).
    pub error: Option<String>,
}

impl TriangulatedPoint {
    /// A point of [`crate::domain::calibration::Triangulated`], whose camera indices index
    /// `camera_ids`.
    pub fn new(
        p: Result<
            nodus_recon::triangulate::Triangulation,
            crate::domain::calibration::Untriangulated,
        >,
        camera_ids: &[i64],
    ) -> Self {
        match p {
            Ok(t) => Self {
                xyz_mm: Some(t.xyz_mm),
                residual_px: t.residual_px.is_finite().then_some(t.residual_px),
                camera_count: t.camera_count,
                reprojections: (t.reprojections.iter())
                    .map(|r| ReprojectionDto {
                        camera_id: camera_ids[r.camera],
                        u: r.uv_px[0],
                        v: r.uv_px[1],
                        error_px: r.error_px,
                    })
                    .collect(),
                outlier_camera_id: t.outlier.map(|o| camera_ids[o.camera]),
                residual_without_outlier_px: t.outlier.map(|o| o.residual_without_px),
                error: None,
            },
            Err(e) => Self {
                xyz_mm: None,
                residual_px: None,
                camera_count: e.camera_count,
                reprojections: Vec::new(),
                outlier_camera_id: None,
                residual_without_outlier_px: None,
                error: Some(e.reason),
            },
        }
    }
}

/// The triangulated points, in request order.
#[derive(Debug, Serialize, ToSchema)]
pub struct TriangulateResponse {
    pub results: Vec<TriangulatedPoint>,
}

/// A click whose epipolar lines are wanted.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct EpipolarRequest {
    pub camera_id: i64,
    pub u: f64,
    pub v: f64,
}

/// The epipolar line of a click in one other camera: a·u + b·v + c = 0 with a² + b² = 1, px.
#[derive(Debug, Serialize, ToSchema)]
pub struct EpipolarLineDto {
    pub camera_id: i64,
    pub a: f64,
    pub b: f64,
    pub c: f64,
    /// The part inside the image, `[[u0, v0], [u1, v1]]` px; null if the line misses it.
    pub segment: Option<[[f64; 2]; 2]>,
}

/// The lines in every other camera of the calibration.
#[derive(Debug, Serialize, ToSchema)]
pub struct EpipolarResponse {
    pub lines: Vec<EpipolarLineDto>,
}
