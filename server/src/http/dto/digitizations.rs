//! Digitizations: import and export queries, states, click batches and the event log.

use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

use super::{ImageConvention, timestamp};
use crate::store;
pub use crate::store::digitizations::DigitizationState;

/// One operator's clicks on a trial.
#[derive(Debug, Serialize, ToSchema)]
pub struct DigitizationDto {
    pub id: i64,
    pub trial_id: i64,
    pub operator_id: i64,
    /// The operator as people know them: display name, or user name if none.
    pub operator_name: String,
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
            operator_name: d.operator_name,
            state: d.state.as_str().to_owned(),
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

impl From<PointsPatch> for crate::domain::digitizing::Batch {
    fn from(p: PointsPatch) -> Self {
        use crate::domain::digitizing::{Click, ClickKey};
        Self {
            upserts: (p.upserts.into_iter())
                .map(|c| Click {
                    marker: c.marker,
                    camera_id: c.camera_id,
                    frame: c.frame,
                    u: c.u,
                    v: c.v,
                })
                .collect(),
            deletes: (p.deletes.into_iter())
                .map(|k| ClickKey {
                    marker: k.marker,
                    camera_id: k.camera_id,
                    frame: k.frame,
                })
                .collect(),
        }
    }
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
