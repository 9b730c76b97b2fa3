//! The wire format: request and response bodies of the HTTP API, with their OpenAPI schemas.
//!
//! These types are the API boundary. Store rows and recon types convert into them here, so
//! the JSON can stay stable while storage and science change. Request types reject unknown
//! fields, so a typo in a field name is a 422 rather than a silently ignored value.

use serde::{Deserialize, Serialize};
use time::OffsetDateTime;
use time::format_description::well_known::Rfc3339;
use utoipa::{IntoParams, ToSchema};

use super::error::{ApiError, FieldError};
use crate::auth::Role;
use crate::store;
use nodus_recon as recon;

pub use crate::domain::convention::ImageConvention;
pub use crate::report::{
    CalibrationReportDto, CameraReportDto, DecompositionDto, PointResidualDto, RigReportDto,
    SolverDto,
};

/// RFC 3339 UTC text of a millisecond timestamp.
pub fn timestamp(ms: i64) -> String {
    OffsetDateTime::from_unix_timestamp_nanos(i128::from(ms) * 1_000_000)
        .ok()
        .and_then(|t| t.format(&Rfc3339).ok())
        .unwrap_or_default()
}

/// A user's role.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum RoleDto {
    Viewer,
    Operator,
    Admin,
}

impl From<RoleDto> for Role {
    fn from(r: RoleDto) -> Role {
        match r {
            RoleDto::Viewer => Role::Viewer,
            RoleDto::Operator => Role::Operator,
            RoleDto::Admin => Role::Admin,
        }
    }
}

impl From<Role> for RoleDto {
    fn from(r: Role) -> RoleDto {
        match r {
            Role::Viewer => RoleDto::Viewer,
            Role::Operator => RoleDto::Operator,
            Role::Admin => RoleDto::Admin,
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Lists

/// Page selection for list endpoints.
#[derive(Debug, Clone, Copy, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct PageQuery {
    /// The page to return, from 1.
    #[param(minimum = 1, default = 1)]
    pub page: Option<u32>,
    /// Items per page, 1 to 500.
    #[param(minimum = 1, maximum = 500, default = 50)]
    pub page_size: Option<u32>,
}

/// The largest page a list returns.
pub const MAX_PAGE_SIZE: u32 = 500;

/// The page size when none is asked for.
pub const DEFAULT_PAGE_SIZE: u32 = 50;

impl PageQuery {
    /// The page and page size, validated (400 when out of range, like any bad query).
    pub fn resolve(&self) -> Result<(u32, u32), ApiError> {
        let page = self.page.unwrap_or(1);
        let size = self.page_size.unwrap_or(DEFAULT_PAGE_SIZE);
        if page == 0 {
            return Err(ApiError::BadRequest("bad query: page starts at 1".into()));
        }
        if size == 0 || size > MAX_PAGE_SIZE {
            return Err(ApiError::BadRequest(format!(
                "bad query: page_size must be 1 to {MAX_PAGE_SIZE}"
            )));
        }
        Ok((page, size))
    }

    /// The SQL window of the page.
    pub fn window(&self) -> Result<store::Window, ApiError> {
        let (page, size) = self.resolve()?;
        Ok(store::Window {
            limit: i64::from(size),
            offset: (i64::from(page) - 1) * i64::from(size),
        })
    }
}

/// One page of a list.
#[derive(Debug, Serialize, ToSchema)]
pub struct Paginated<T: ToSchema> {
    /// The number of items in the whole list.
    pub count: i64,
    /// The URL (path and query) of the next page, or null on the last page.
    pub next: Option<String>,
    /// The URL (path and query) of the previous page, or null on the first page.
    pub previous: Option<String>,
    /// The items of this page.
    pub results: Vec<T>,
}

impl<T: ToSchema> Paginated<T> {
    /// A page of `results` out of `count`, with links built from the request's own URI so
    /// that filters carry over.
    pub fn new(
        results: Vec<T>,
        count: i64,
        q: &PageQuery,
        uri: &axum::http::Uri,
    ) -> Result<Self, ApiError> {
        let (page, size) = q.resolve()?;
        let kept: Vec<&str> = uri
            .query()
            .unwrap_or("")
            .split('&')
            .filter(|kv| {
                !kv.is_empty() && !kv.starts_with("page=") && !kv.starts_with("page_size=")
            })
            .collect();
        let link = |p: u32| {
            let mut q = kept.join("&");
            if !q.is_empty() {
                q.push('&');
            }
            format!("{}?{q}page={p}&page_size={size}", uri.path())
        };
        let shown = i64::from(page) * i64::from(size);
        Ok(Self {
            count,
            next: (shown < count).then(|| link(page + 1)),
            previous: (page > 1).then(|| link(page - 1)),
            results,
        })
    }
}

/// Raw bytes: a file uploaded or downloaded, not JSON.
#[derive(ToSchema)]
#[schema(value_type = String, format = Binary)]
pub struct Binary(pub Vec<u8>);

// ---------------------------------------------------------------------------------------------
// Health

/// Liveness: the process answers.
#[derive(Debug, Serialize, ToSchema)]
pub struct Health {
    /// Always `ok`.
    pub status: String,
    /// The running version of Nodus.
    pub version: String,
}

/// Readiness: the database answers and its schema is current.
#[derive(Debug, Serialize, ToSchema)]
pub struct Readiness {
    /// `ready` or `not-ready`.
    pub status: String,
    /// Whether the database answered a query.
    pub database: bool,
    /// The newest migration applied to the database.
    pub schema_version: Option<i64>,
    /// The newest migration this binary knows.
    pub expected_schema_version: Option<i64>,
}

// ---------------------------------------------------------------------------------------------
// Users, tokens and login

/// A user account.
#[derive(Debug, Serialize, ToSchema)]
pub struct UserDto {
    pub id: i64,
    pub username: String,
    pub display_name: String,
    pub role: RoleDto,
    /// Whether the account can log in with a password.
    pub has_password: bool,
    /// Disabled accounts cannot authenticate; their work keeps their name.
    pub disabled: bool,
    pub version: i64,
    pub created_at: String,
    pub updated_at: String,
}

impl TryFrom<store::users::User> for UserDto {
    type Error = ApiError;
    fn try_from(u: store::users::User) -> Result<Self, ApiError> {
        let role = Role::parse(&u.role)
            .ok_or_else(|| anyhow::anyhow!("user {} has unknown role {:?}", u.user_id, u.role))?;
        Ok(Self {
            id: u.user_id,
            username: u.username,
            display_name: u.display_name,
            role: role.into(),
            has_password: u.password_hash.is_some(),
            disabled: u.disabled,
            version: u.version,
            created_at: timestamp(u.created_at),
            updated_at: timestamp(u.updated_at),
        })
    }
}

/// A new user.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UserCreate {
    /// 1–64 characters of letters, digits, `.`, `_` and `-`; unique ignoring case.
    #[schema(pattern = "^[A-Za-z0-9._-]{1,64}$")]
    pub username: String,
    #[serde(default)]
    #[schema(max_length = 200)]
    pub display_name: String,
    pub role: RoleDto,
    /// At least 10 characters; omit for a token-only account.
    #[serde(default)]
    #[schema(min_length = 10, max_length = 1024)]
    pub password: Option<String>,
}

/// Changes to a user; absent or null fields stay as they are.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct UserPatch {
    #[schema(max_length = 200)]
    pub display_name: Option<String>,
    /// Admins only.
    pub role: Option<RoleDto>,
    /// Admins only.
    pub disabled: Option<bool>,
    /// At least 10 characters.
    #[schema(min_length = 10, max_length = 1024)]
    pub password: Option<String>,
}

/// An API token as listed (never with its secret).
#[derive(Debug, Serialize, ToSchema)]
pub struct TokenDto {
    /// The token's public prefix, also the start of the token after `nodus_`.
    pub id: String,
    pub name: String,
    pub user_id: i64,
    pub created_at: String,
    pub expires_at: Option<String>,
    pub last_used_at: Option<String>,
    pub revoked_at: Option<String>,
}

impl From<store::tokens::Token> for TokenDto {
    fn from(t: store::tokens::Token) -> Self {
        Self {
            id: t.prefix,
            name: t.name,
            user_id: t.user_id,
            created_at: timestamp(t.created_at),
            expires_at: t.expires_at.map(timestamp),
            last_used_at: t.last_used_at.map(timestamp),
            revoked_at: t.revoked_at.map(timestamp),
        }
    }
}

/// A new API token.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TokenCreate {
    /// What the token is for, e.g. `analysis laptop`.
    #[schema(min_length = 1, max_length = 100)]
    pub name: String,
    /// Days until it expires (1–3650); omit for a token that does not expire.
    #[schema(minimum = 1, maximum = 3650)]
    pub expires_in_days: Option<u32>,
    /// Admins may make a token for another user.
    pub user_id: Option<i64>,
}

/// A token just made: the only time its secret is shown.
#[derive(Debug, Serialize, ToSchema)]
pub struct TokenCreated {
    #[serde(flatten)]
    pub info: TokenDto,
    /// The secret. Store it now: Nodus keeps only its hash.
    pub token: String,
}

/// Username and password for a browser login.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LoginRequest {
    pub username: String,
    pub password: String,
}

/// A started browser session.
#[derive(Debug, Serialize, ToSchema)]
pub struct LoginResponse {
    pub user: UserDto,
    /// Send this in `X-CSRF-Token` with every write made with the session cookie.
    pub csrf_token: String,
    pub expires_at: String,
}

/// The signed-in user and how they authenticated.
#[derive(Debug, Serialize, ToSchema)]
pub struct MeResponse {
    pub user: UserDto,
    /// `token` or `session`.
    pub via: String,
}

// ---------------------------------------------------------------------------------------------
// Studies, trials, cameras

/// A study: trials that belong together.
#[derive(Debug, Serialize, ToSchema)]
pub struct StudyDto {
    pub id: i64,
    pub name: String,
    pub description: String,
    pub created_by: Option<i64>,
    pub version: i64,
    pub created_at: String,
    pub updated_at: String,
}

impl From<store::studies::Study> for StudyDto {
    fn from(s: store::studies::Study) -> Self {
        Self {
            id: s.study_id,
            name: s.name,
            description: s.description,
            created_by: s.created_by,
            version: s.version,
            created_at: timestamp(s.created_at),
            updated_at: timestamp(s.updated_at),
        }
    }
}

/// A new study.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StudyCreate {
    /// 1–200 characters, unique.
    #[schema(min_length = 1, max_length = 200)]
    pub name: String,
    #[serde(default)]
    #[schema(max_length = 10000)]
    pub description: String,
}

/// Changes to a study; absent or null fields stay as they are.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StudyPatch {
    #[schema(min_length = 1, max_length = 200)]
    pub name: Option<String>,
    #[schema(max_length = 10000)]
    pub description: Option<String>,
}

/// The world axis pointing up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub enum UpAxis {
    #[serde(rename = "+X")]
    PlusX,
    #[serde(rename = "-X")]
    MinusX,
    #[serde(rename = "+Y")]
    PlusY,
    #[serde(rename = "-Y")]
    MinusY,
    #[serde(rename = "+Z")]
    PlusZ,
    #[serde(rename = "-Z")]
    MinusZ,
}

impl UpAxis {
    /// The stored text.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::PlusX => "+X",
            Self::MinusX => "-X",
            Self::PlusY => "+Y",
            Self::MinusY => "-Y",
            Self::PlusZ => "+Z",
            Self::MinusZ => "-Z",
        }
    }

    /// Parses the stored text.
    pub fn parse(s: &str) -> Option<Self> {
        [
            Self::PlusX,
            Self::MinusX,
            Self::PlusY,
            Self::MinusY,
            Self::PlusZ,
            Self::MinusZ,
        ]
        .into_iter()
        .find(|a| a.as_str() == s)
    }
}

/// A filmed flight.
#[derive(Debug, Serialize, ToSchema)]
pub struct TrialDto {
    pub id: i64,
    pub study_id: i64,
    pub name: String,
    pub species: String,
    /// Camera frame rate, frames per second.
    pub frame_rate_hz: f64,
    /// Frames per camera.
    pub frame_count: i64,
    pub image_convention: ImageConvention,
    pub up_axis: UpAxis,
    pub notes: String,
    pub created_by: Option<i64>,
    pub version: i64,
    pub created_at: String,
    pub updated_at: String,
}

impl TryFrom<store::trials::Trial> for TrialDto {
    type Error = ApiError;
    fn try_from(t: store::trials::Trial) -> Result<Self, ApiError> {
        let bad = |what: &str| anyhow::anyhow!("trial {} has a bad stored {what}", t.trial_id);
        Ok(Self {
            id: t.trial_id,
            study_id: t.study_id,
            image_convention: ImageConvention::of_trial(&t)?,
            up_axis: UpAxis::parse(&t.up_axis).ok_or_else(|| bad("up axis"))?,
            name: t.name,
            species: t.species,
            frame_rate_hz: t.frame_rate_hz,
            frame_count: t.frame_count,
            notes: t.notes,
            created_by: t.created_by,
            version: t.version,
            created_at: timestamp(t.created_at),
            updated_at: timestamp(t.updated_at),
        })
    }
}

/// A new trial.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TrialCreate {
    pub study_id: i64,
    /// 1–200 characters, unique within the study.
    #[schema(min_length = 1, max_length = 200)]
    pub name: String,
    #[serde(default)]
    #[schema(max_length = 200)]
    pub species: String,
    /// Frames per second, > 0.
    #[schema(exclusive_minimum = 0.0)]
    pub frame_rate_hz: f64,
    /// Frames per camera, 0 to 10⁶ (`bounds::MAX_FRAME_COUNT`); 0 = not declared, when frame
    /// indices are bounded by 10⁶ alone.
    #[schema(minimum = 0, maximum = 1_000_000)]
    #[serde(default)]
    pub frame_count: i64,
    /// Default `upper-left-0`.
    pub image_convention: Option<ImageConvention>,
    /// Default `+Z`.
    pub up_axis: Option<UpAxis>,
    #[serde(default)]
    #[schema(max_length = 10000)]
    pub notes: String,
}

/// Changes to a trial; absent or null fields stay as they are.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TrialPatch {
    #[schema(min_length = 1, max_length = 200)]
    pub name: Option<String>,
    #[schema(max_length = 200)]
    pub species: Option<String>,
    #[schema(exclusive_minimum = 0.0)]
    pub frame_rate_hz: Option<f64>,
    /// As in [`TrialCreate`]; refused (409) below a frame the trial's data uses.
    #[schema(minimum = 0, maximum = 1_000_000)]
    pub frame_count: Option<i64>,
    pub image_convention: Option<ImageConvention>,
    pub up_axis: Option<UpAxis>,
    #[schema(max_length = 10000)]
    pub notes: Option<String>,
}

/// Filters of the trial list.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct TrialFilter {
    /// Only trials of this study.
    pub study_id: Option<i64>,
}

/// A camera of a trial.
#[derive(Debug, Serialize, ToSchema)]
pub struct CameraDto {
    pub id: i64,
    pub trial_id: i64,
    pub name: String,
    /// Image width, px.
    pub width_px: i64,
    /// Image height, px.
    pub height_px: i64,
    pub version: i64,
    pub created_at: String,
    pub updated_at: String,
}

impl From<store::cameras::Camera> for CameraDto {
    fn from(c: store::cameras::Camera) -> Self {
        Self {
            id: c.camera_id,
            trial_id: c.trial_id,
            name: c.name,
            width_px: c.width_px,
            height_px: c.height_px,
            version: c.version,
            created_at: timestamp(c.created_at),
            updated_at: timestamp(c.updated_at),
        }
    }
}

/// The largest image side Nodus accepts, px.
pub const MAX_IMAGE_SIDE: i64 = 65_535;

/// A new camera.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CameraCreate {
    /// 1–100 characters, unique within the trial.
    #[schema(min_length = 1, max_length = 100)]
    pub name: String,
    #[schema(minimum = 1, maximum = 65535)]
    pub width_px: i64,
    #[schema(minimum = 1, maximum = 65535)]
    pub height_px: i64,
}

/// Changes to a camera; absent or null fields stay as they are.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CameraPatch {
    #[schema(min_length = 1, max_length = 100)]
    pub name: Option<String>,
    #[schema(minimum = 1, maximum = 65535)]
    pub width_px: Option<i64>,
    #[schema(minimum = 1, maximum = 65535)]
    pub height_px: Option<i64>,
}

// ---------------------------------------------------------------------------------------------
// Validation helpers

/// Collects field errors, then fails with all of them at once.
#[derive(Default)]
pub struct Checks(Vec<FieldError>);

impl Checks {
    /// Records `reason` against `field` unless `ok`.
    pub fn require(&mut self, ok: bool, field: &str, reason: impl Into<String>) -> &mut Self {
        if !ok {
            self.0.push(FieldError {
                field: field.into(),
                reason: reason.into(),
            });
        }
        self
    }

    /// A name: trimmed non-empty, at most `max` characters, no control characters.
    pub fn name(&mut self, field: &str, value: &str, max: usize) -> &mut Self {
        let n = value.chars().count();
        self.require(
            !value.trim().is_empty() && n <= max && !value.chars().any(char::is_control),
            field,
            format!("must be 1 to {max} printable characters, not blank"),
        )
    }

    /// Fails with every recorded error, if any.
    pub fn finish(&mut self) -> Result<(), ApiError> {
        if self.0.is_empty() {
            Ok(())
        } else {
            Err(ApiError::Validation(std::mem::take(&mut self.0)))
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Calibrations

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
    /// With ≥ 3 cameras: the camera whose removal lowers the residual most (a likely
    /// mis-click), and the residual without it.
    pub outlier_camera_id: Option<i64>,
    pub residual_without_outlier_px: Option<f64>,
    /// Why this point has no position (e.g. fewer than 2 cameras).
    pub error: Option<String>,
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

// ---------------------------------------------------------------------------------------------
// Digitizations

/// One operator's clicks on a trial.
#[derive(Debug, Serialize, ToSchema)]
pub struct DigitizationDto {
    pub id: i64,
    pub trial_id: i64,
    pub operator_id: i64,
    /// `new`, `in_progress` or `completed`.
    pub state: String,
    pub blind: bool,
    /// `manual` or `import`.
    pub source: String,
    /// Number of clicks stored.
    pub points: i64,
    pub version: i64,
    pub created_at: String,
    pub updated_at: String,
}

impl From<store::digitizations::Digitization> for DigitizationDto {
    fn from(d: store::digitizations::Digitization) -> Self {
        Self {
            id: d.digitization_id,
            trial_id: d.trial_id,
            operator_id: d.operator_id,
            state: d.state,
            blind: d.blind,
            source: d.source,
            points: d.points,
            version: d.version,
            created_at: timestamp(d.created_at),
            updated_at: timestamp(d.updated_at),
        }
    }
}

/// Where an imported point file came from.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct DigitizationImportQuery {
    /// The trial's cameras for the file's cameras 1, 2, …, comma-separated ids.
    pub cameras: String,
    /// The file's image convention; default `upper-left-1` (DLTdv 8). DLTdv ≤ 7 and Argus
    /// files are `lower-left-1`.
    pub convention: Option<ImageConvention>,
    /// Whose digitization this is; default yourself (admins may import for others).
    pub operator_id: Option<i64>,
}

/// The image convention of an export.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ExportQuery {
    /// Default: the trial's own.
    pub convention: Option<ImageConvention>,
}

// ---------------------------------------------------------------------------------------------
// Wing templates

/// Boundary interpolation of the subdivision surface (OpenSubdiv's names).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "kebab-case")]
pub enum BoundaryDto {
    /// Boundary edges sharp, valence-2 boundary vertices corners (the default).
    #[default]
    EdgeAndCorner,
    /// Boundary edges sharp, corners smoothed.
    EdgeOnly,
}

/// Boundary edges by role, as vertex-index pairs.
#[derive(Debug, Clone, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct EdgeTagsDto {
    #[serde(default)]
    pub leading: Vec<[usize; 2]>,
    #[serde(default)]
    pub trailing: Vec<[usize; 2]>,
    #[serde(default)]
    pub root: Vec<[usize; 2]>,
    #[serde(default)]
    pub tip: Vec<[usize; 2]>,
}

/// A marker and the control vertex whose limit point it is.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TemplateMarkerDto {
    /// The DLTdv point name (`pt1_cam1_X` → `pt1`).
    pub name: String,
    pub vertex: usize,
}

/// A wing template in METHOD.md's JSON form: a control mesh in the wing's plane (x root → tip,
/// y leading → trailing edge, z = 0, mm), faces wound so +z is dorsal, tagged boundary edges,
/// and the marker ↔ control-vertex correspondence.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TemplateDoc {
    /// The wing, e.g. `hindwing-left`; unique within the trial.
    #[schema(min_length = 1, max_length = 100)]
    pub name: String,
    /// Always `mm`.
    pub units: String,
    #[serde(default)]
    pub boundary: BoundaryDto,
    /// Control vertices, mm.
    pub vertices: Vec<[f64; 3]>,
    /// Faces as vertex indices (quads; triangles and n-gons allowed).
    pub faces: Vec<Vec<usize>>,
    pub edge_tags: EdgeTagsDto,
    pub markers: Vec<TemplateMarkerDto>,
    pub root_marker: String,
    pub tip_marker: String,
    /// The wing in the world is the mirror image of this template (its dorsal side is −z):
    /// a right wing drawn in the left wing's frame. Its surfaces are flipped before they are
    /// measured, exported or displaced, so that signs stay dorsal-positive. Default false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mirrored: bool,
}

/// A stored wing template.
#[derive(Debug, Serialize, ToSchema)]
pub struct WingTemplateDto {
    pub id: i64,
    pub trial_id: i64,
    pub name: String,
    pub template: TemplateDoc,
    pub version: i64,
    pub created_at: String,
    pub updated_at: String,
}

/// A new template, or a template's new content. Give exactly one of `template` (METHOD.md's
/// JSON), `obj` with `tags` (a control mesh as OBJ text, and the rest as JSON), or
/// `from_markers` (marker clicks on a top-down image: Nodus builds a cage whose limit points
/// pass through them, the paper's way).
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TemplatePut {
    pub template: Option<TemplateDoc>,
    /// OBJ text: `v x y z` (mm, wing plane) and `f` lines; OpenSubdiv `t` tags allowed.
    pub obj: Option<String>,
    /// With `obj`: name, boundary, edge tags, markers, root and tip marker.
    pub tags: Option<TemplateTagsDoc>,
    pub from_markers: Option<FromMarkers>,
}

/// The parts of a template an OBJ upload does not hold.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TemplateTagsDoc {
    #[schema(min_length = 1, max_length = 100)]
    pub name: String,
    pub units: Option<String>,
    pub boundary: Option<BoundaryDto>,
    pub edge_tags: EdgeTagsDto,
    pub markers: Vec<TemplateMarkerDto>,
    pub root_marker: String,
    pub tip_marker: String,
    /// The wing in the world is the mirror image of this template (its dorsal side is −z):
    /// a right wing drawn in the left wing's frame. Its surfaces are flipped before they are
    /// measured, exported or displaced, so that signs stay dorsal-positive. Default false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mirrored: bool,
}

/// A marker clicked on a top-down image, in the wing frame (x root → tip, y leading →
/// trailing edge, mm).
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MarkerClick {
    pub name: String,
    pub xy_mm: [f64; 2],
}

/// A template to build from marker clicks.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FromMarkers {
    #[schema(min_length = 1, max_length = 100)]
    pub name: String,
    #[schema(min_items = 3)]
    pub markers: Vec<MarkerClick>,
    pub root_marker: String,
    pub tip_marker: String,
    /// The wing's outline (mm), where it reaches beyond the markers; extra cage vertices are
    /// added only where needed to follow it.
    pub outline: Option<Vec<[f64; 2]>>,
    #[serde(default)]
    pub boundary: BoundaryDto,
    /// The wing in the world is the mirror image of this template (its dorsal side is −z):
    /// a right wing drawn in the left wing's frame. Its surfaces are flipped before they are
    /// measured, exported or displaced, so that signs stay dorsal-positive. Default false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mirrored: bool,
}

/// Where a digitization stands. Operators move their own forward (`new` → `in_progress` →
/// `completed`); admins may also reopen a completed one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum DigitizationState {
    New,
    InProgress,
    Completed,
}

impl DigitizationState {
    /// The stored name.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::New => "new",
            Self::InProgress => "in_progress",
            Self::Completed => "completed",
        }
    }

    /// Parses the stored name.
    pub fn parse(s: &str) -> Option<Self> {
        [Self::New, Self::InProgress, Self::Completed]
            .into_iter()
            .find(|x| x.as_str() == s)
    }
}

/// A new, empty digitization: an assignment (admins, for any operator) or an operator's own.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct DigitizationCreate {
    /// Whose it is; default yourself.
    pub operator_id: Option<i64>,
    /// Blind mode (admins only): the operator is shown no epipolar lines, predictions or
    /// residuals, so that the aids do not shrink the spread being measured.
    #[serde(default)]
    pub blind: bool,
}

/// Changes to a digitization's state or blind flag.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct DigitizationPatch {
    pub state: Option<DigitizationState>,
    /// Admins only.
    pub blind: Option<bool>,
}

/// One click to store: marker `marker` seen by `camera_id` in frame `frame` at (u, v) px in
/// the trial's image convention.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PointDto {
    /// The marker's name (created in the trial if new).
    #[schema(min_length = 1, max_length = 100)]
    pub marker: String,
    pub camera_id: i64,
    /// 0-based, below the trial's `frame_count` (or 10⁶ when it is 0).
    #[schema(minimum = 0, maximum = 999_999)]
    pub frame: i64,
    /// px, finite, within the camera's image extended by its width on both sides.
    pub u: f64,
    /// px, finite, within the camera's image extended by its height on both sides.
    pub v: f64,
}

/// A click to remove.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PointKey {
    pub marker: String,
    pub camera_id: i64,
    #[schema(minimum = 0)]
    pub frame: i64,
}

/// A batch of clicks to write, applied in one transaction (deletes first, then upserts).
#[derive(Debug, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PointsPatch {
    #[serde(default)]
    #[schema(max_items = 10000)]
    pub upserts: Vec<PointDto>,
    #[serde(default)]
    #[schema(max_items = 10000)]
    pub deletes: Vec<PointKey>,
}

/// What a batch did.
#[derive(Debug, Serialize, ToSchema)]
pub struct PointsPatched {
    /// The digitization's version after the batch (its new ETag is `"v<version>"`).
    pub version: i64,
    pub upserted: usize,
    pub deleted: usize,
}

/// A page of clicks.
#[derive(Debug, Serialize, ToSchema)]
pub struct PointsPage {
    pub points: Vec<PointDto>,
}

/// Which clicks to read.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct PointsQuery {
    /// First frame (default 0).
    pub frame_from: Option<i64>,
    /// Last frame, inclusive (default: all).
    pub frame_to: Option<i64>,
    /// Only this camera.
    pub camera_id: Option<i64>,
}

/// Which log entries to read.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct EventsQuery {
    /// Only entries that made a version above this one (default 0: all).
    pub since_version: Option<i64>,
}

/// An entry of a digitization's append-only log.
#[derive(Debug, Serialize, ToSchema)]
pub struct EventDto {
    pub id: i64,
    pub actor_id: Option<i64>,
    pub at: String,
    /// The version this change made.
    pub version: i64,
    /// `points`, `state` or `import`.
    pub kind: String,
    /// The change as sent (a points batch, or the new state).
    #[schema(value_type = Object)]
    pub payload: serde_json::Value,
}

// ---------------------------------------------------------------------------------------------
// Fitting one frame (previews)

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

// ---------------------------------------------------------------------------------------------
// Frames and expert masks

/// One stored frame of a camera.
#[derive(Debug, Serialize, ToSchema)]
pub struct FrameDto {
    pub camera_id: i64,
    /// 0-based frame index in the camera's own numbering.
    pub frame: i64,
    /// SHA-256 of the uploaded bytes.
    pub sha256: String,
    /// The uploaded format: `image/png`, `image/jpeg` or `image/tiff`.
    pub media_type: String,
    pub width_px: i64,
    pub height_px: i64,
    /// 8 or 16.
    pub bit_depth: i64,
    /// Whether the image is served as a converted 8-bit PNG (TIFF or 16-bit uploads).
    pub converted: bool,
    /// Where to fetch the image.
    pub url: String,
    pub created_by: Option<i64>,
    pub created_at: String,
}

impl From<store::frames::Frame> for FrameDto {
    fn from(f: store::frames::Frame) -> Self {
        Self {
            url: format!("/api/v1/cameras/{}/frames/{}", f.camera_id, f.frame),
            camera_id: f.camera_id,
            frame: f.frame,
            sha256: f.sha256,
            media_type: f.media_type,
            width_px: f.width_px,
            height_px: f.height_px,
            bit_depth: f.bit_depth,
            converted: f.display_sha256.is_some(),
            created_by: f.created_by,
            created_at: timestamp(f.created_at),
        }
    }
}

/// The result of a zip upload of frames.
#[derive(Debug, Serialize, ToSchema)]
pub struct FramesImported {
    pub camera_id: i64,
    /// Frames newly stored.
    pub added: usize,
    /// Frames already stored with the same bytes.
    pub unchanged: usize,
    /// The indices in the archive, ascending.
    pub frames: Vec<i64>,
}

/// A camera's frame offset (DLTdv semantics): the trial's frame G is this camera's frame
/// G + `offset_frames`.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FrameOffset {
    /// Frames, may be fractional (sub-frame synchronisation) and negative; |offset| ≤ 10⁶.
    pub offset_frames: f64,
}

/// A camera's frame offset split into the frame it picks and the sub-frame remainder.
#[derive(Debug, Serialize, ToSchema)]
pub struct FrameOffsetDto {
    pub camera_id: i64,
    pub offset_frames: f64,
    /// round(offset) (halves away from zero, as DLTdv 8's `round(G + offset)`): trial frame G
    /// shows camera frame G + `whole_frames` …
    pub whole_frames: i64,
    /// … exposed `subframe` = offset − round(offset) ∈ [−½, ½] frames before trial time G (2D
    /// points are interpolated linearly in time, `nodus_recon::sync`).
    pub subframe: f64,
}

impl FrameOffsetDto {
    pub fn new(camera_id: i64, offset_frames: f64) -> Self {
        let (whole, subframe) = nodus_recon::sync::split_offset(offset_frames);
        Self {
            camera_id,
            offset_frames,
            whole_frames: whole,
            subframe,
        }
    }
}

/// One camera's frames in the trial summary.
#[derive(Debug, Serialize, ToSchema)]
pub struct CameraFramesDto {
    pub camera_id: i64,
    pub name: String,
    pub width_px: i64,
    pub height_px: i64,
    /// Stored frames.
    pub frames: i64,
    pub first_frame: Option<i64>,
    pub last_frame: Option<i64>,
    /// Indices missing between the first and the last frame.
    pub missing: i64,
    pub offset: FrameOffsetDto,
}

/// The frame-count check of a trial's cameras.
#[derive(Debug, Serialize, ToSchema)]
pub struct TrialFramesDto {
    pub trial_id: i64,
    /// The frame count the trial declares (0: not declared).
    pub declared_frame_count: i64,
    pub cameras: Vec<CameraFramesDto>,
    /// Every camera has the same number of frames, without gaps, and (if declared) the
    /// trial's frame count.
    pub counts_agree: bool,
    /// What disagrees, for a person to read.
    pub problems: Vec<String>,
}

/// An expert mask traced as a polygon.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PolygonMask {
    /// Vertices [x, y] in px, in the trial's image convention; the last joins the first.
    /// Pixels whose centres are inside by the even-odd rule are wing.
    pub polygon: Vec<[f64; 2]>,
}

/// One expert segmentation: a wing in one camera and frame.
#[derive(Debug, Serialize, ToSchema)]
pub struct MaskDto {
    pub camera_id: i64,
    pub camera: String,
    pub wing: String,
    pub frame: i64,
    /// SHA-256 of the stored PNG (0 background, 255 wing).
    pub sha256: String,
    /// `png` or `polygon`: how it was uploaded.
    pub source: String,
    /// The polygon, if traced as one (trial's image convention).
    pub polygon: Option<Vec<[f64; 2]>>,
    /// Who made it, and when.
    pub created_by: Option<i64>,
    pub created_at: String,
    /// Where to fetch the PNG.
    pub url: String,
}

impl From<store::frames::MaskRow> for MaskDto {
    fn from(m: store::frames::MaskRow) -> Self {
        let polygon = m
            .polygon_json
            .as_deref()
            .and_then(|j| serde_json::from_str(j).ok());
        Self {
            url: format!(
                "/api/v1/cameras/{}/frames/{}/masks/{}",
                m.camera_id, m.frame, m.wing
            ),
            source: if m.polygon_json.is_some() {
                "polygon"
            } else {
                "png"
            }
            .into(),
            polygon,
            camera_id: m.camera_id,
            camera: m.camera,
            wing: m.wing,
            frame: m.frame,
            sha256: m.sha256,
            created_by: m.created_by,
            created_at: timestamp(m.created_at),
        }
    }
}
