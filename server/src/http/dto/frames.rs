//! Camera frames, frame offsets and expert masks.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::timestamp;
use crate::store;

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
    /// The offset the cameras' recordings suggest (`recon::sync::suggested_offset`, relative
    /// to the first camera by name with a recording), when this camera has a recording of the
    /// same frame rate; not applied until set with `PUT …/frame-offset`.
    pub suggested_offset_frames: Option<f64>,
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
    /// What the suggested offsets assume: `trigger-times` (every recording's header gives
    /// its trigger time) or `common-trigger` (one trigger signal started every camera);
    /// absent without recordings.
    pub offset_basis: Option<String>,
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

/// A camera's recording as filmed (a Phantom `.cine`, a Photron `.mraw` with its header, a
/// multi-page TIFF or a video): what its header says. Its frames are served as camera frames
/// 0 to `frames` − 1 at `GET /cameras/{camera_id}/frames/{camera_frame}`.
#[derive(Debug, Serialize, ToSchema)]
pub struct RecordingDto {
    pub camera_id: i64,
    /// `photron-mraw`, `phantom-cine`, `tiff-stack` or `video`.
    pub format: String,
    /// The uploaded file's name (for Photron, its header's), if given.
    pub file_name: String,
    /// Frames stored in the file.
    pub frames: i64,
    pub width: i64,
    pub height: i64,
    /// Significant bits per sample (8–16); served PNGs map 0 … 2^bit_depth − 1 onto 0 … 255.
    pub bit_depth: i64,
    /// Recording rate from the header, frames per second, if it has one.
    pub frame_rate_hz: Option<f64>,
    /// The camera's own number of the first stored frame (Phantom's first image number,
    /// Photron's start frame, negative when the trigger ended the recording; 0 for videos).
    pub first_frame: i64,
    /// Exposure of one frame in seconds, if the header has it.
    pub exposure_s: Option<f64>,
    /// When the camera was triggered (UTC, RFC 3339 with nanoseconds), if the header has it.
    pub trigger_time: Option<String>,
    /// How the grey samples were obtained: `mono`, `bayer-green`, `rgb-green`, `luma` or
    /// `converted`.
    pub grey: String,
    /// Where camera frame 0 is served (replace the last number for others).
    pub first_frame_url: String,
    /// What the recording and the trial disagree on (e.g. frame rates), for the uploader.
    pub warnings: Vec<String>,
    pub created_by: Option<i64>,
    pub created_at: String,
}

impl RecordingDto {
    /// The DTO of a stored recording, with `warnings` about it.
    pub fn new(r: store::recordings::Recording, warnings: Vec<String>) -> Self {
        let trigger_time = r
            .trigger_unix_s
            .zip(r.trigger_nanos)
            .and_then(|(s, n)| {
                time::OffsetDateTime::from_unix_timestamp(s)
                    .ok()?
                    .replace_nanosecond(n as u32)
                    .ok()
            })
            .and_then(|t| {
                t.format(&time::format_description::well_known::Rfc3339)
                    .ok()
            });
        Self {
            first_frame_url: format!("/api/v1/cameras/{}/frames/0", r.camera_id),
            camera_id: r.camera_id,
            format: r.format,
            file_name: r.file_name,
            frames: r.frames,
            width: r.width_px,
            height: r.height_px,
            bit_depth: r.bit_depth,
            frame_rate_hz: r.frame_rate_hz,
            first_frame: r.first_frame,
            exposure_s: r.exposure_s,
            trigger_time,
            grey: r.grey,
            warnings,
            created_by: r.created_by,
            created_at: timestamp(r.created_at),
        }
    }
}

/// A resumable recording upload under way: send the rest from `received_bytes` with
/// `Content-Range: bytes {received_bytes}-{last}/{total_bytes}`.
#[derive(Debug, Serialize, ToSchema)]
pub struct RecordingUploadDto {
    pub camera_id: i64,
    /// Bytes received so far (the next chunk starts here).
    pub received_bytes: i64,
    /// The whole recording's size, as the first chunk's `Content-Range` declared.
    pub total_bytes: i64,
    pub started_at: String,
    pub updated_at: String,
}

/// The recordings of a trial's cameras and the uploads of recordings under way.
#[derive(Debug, Serialize, ToSchema)]
pub struct TrialRecordingsDto {
    pub trial_id: i64,
    /// One per camera that has a recording, by camera id.
    pub recordings: Vec<RecordingDto>,
    /// One per camera with a chunked upload under way, by camera id.
    pub uploads: Vec<RecordingUploadDto>,
}
