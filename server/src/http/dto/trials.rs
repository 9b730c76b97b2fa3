//! Studies, trials (with their image convention and up axis) and cameras.

use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

use super::{ImageConvention, timestamp};
use crate::http::error::ApiError;
use crate::store;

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
