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

/// How a trial's image coordinates are written (METHOD.md, "Units and frames"): the corner of
/// the origin, and the coordinate of the first pixel's centre. DLTdv 8 is `upper-left-1`;
/// DLTdv 7 and earlier and Argus are `lower-left-1`; OpenCV is `upper-left-0`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub enum ImageConvention {
    #[serde(rename = "upper-left-0")]
    UpperLeft0,
    #[serde(rename = "upper-left-1")]
    UpperLeft1,
    #[serde(rename = "lower-left-0")]
    LowerLeft0,
    #[serde(rename = "lower-left-1")]
    LowerLeft1,
}

impl ImageConvention {
    /// The stored `(image_origin, first_pixel)` pair.
    pub fn columns(self) -> (&'static str, i64) {
        match self {
            Self::UpperLeft0 => ("upper-left", 0),
            Self::UpperLeft1 => ("upper-left", 1),
            Self::LowerLeft0 => ("lower-left", 0),
            Self::LowerLeft1 => ("lower-left", 1),
        }
    }

    /// The convention of a stored pair.
    pub fn from_columns(origin: &str, first_pixel: i64) -> Option<Self> {
        match (origin, first_pixel) {
            ("upper-left", 0) => Some(Self::UpperLeft0),
            ("upper-left", 1) => Some(Self::UpperLeft1),
            ("lower-left", 0) => Some(Self::LowerLeft0),
            ("lower-left", 1) => Some(Self::LowerLeft1),
            _ => None,
        }
    }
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
            image_convention: ImageConvention::from_columns(&t.image_origin, t.first_pixel)
                .ok_or_else(|| bad("image convention"))?,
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
    /// Frames per camera, ≥ 0.
    #[schema(minimum = 0, maximum = 10_000_000)]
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
    #[schema(minimum = 0, maximum = 10_000_000)]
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
