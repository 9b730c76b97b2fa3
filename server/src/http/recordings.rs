//! A camera's recording as filmed (issue 23; `domain::recording` checks, stores and decodes
//! it). Its frames are served by the frames routes (`GET /cameras/{camera_id}/frames/{n}`).
//!
//! `PUT /cameras/{camera_id}/recording` takes the file as the body: a Phantom `.cine`, a
//! multi-page TIFF, a zip of a Photron `.cih`/`.cihx` with its `.mraw`, or (in a build with
//! video) an AVI, MP4, MOV…. A multi-GB file may be sent in chunks, each a `PUT` with
//! `Content-Range: bytes {first}-{last}/{total}`, in order from byte 0: the server appends
//! each to a staged file under the data directory (kept across restarts) and answers 202
//! with what it has; a broken chunk is resumed from `GET …/recording/upload`'s
//! `received_bytes`; the last chunk stores the recording (201). Nothing is stored from a file
//! that fails its checks (422 naming what is wrong; the staged bytes are dropped).

use axum::Json;
use axum::body::Body;
use axum::extract::State;
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use utoipa::IntoParams;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::dto::{Binary, RecordingDto, RecordingUploadDto, TrialRecordingsDto, timestamp};
use super::error::{ApiError, ApiResult};
use super::extract::{AdminRole, AppPath, AppQuery, Auth};
use super::frames::{camera, spool};
use crate::domain::recording::{self, Staged};
use crate::domain::recording_upload::{self, ChunkRange};
use crate::store;

/// The routes of this module.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(recording_get, recording_put, recording_delete))
        .routes(routes!(upload_get, upload_delete))
        .routes(routes!(trial_recordings))
}

/// Optional facts about an upload.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
struct PutQuery {
    /// The file's name, kept with the recording (at most 255 characters are kept).
    file_name: Option<String>,
}

/// The chunk's `Content-Range`, if the request has one.
fn chunk_range(headers: &HeaderMap) -> ApiResult<Option<ChunkRange>> {
    headers
        .get(header::CONTENT_RANGE)
        .map(|v| {
            let text = v.to_str().unwrap_or_default();
            ChunkRange::parse(text).map_err(ApiError::from)
        })
        .transpose()
}

/// Uploads a camera's recording (admins): the whole file as the body, or one chunk of it
/// with `Content-Range` (module docs). 201 with the recording's description once stored;
/// 202 with the upload's progress after a chunk that is not the last.
#[utoipa::path(put, path = "/cameras/{camera_id}/recording", tag = "frames",
    params(("camera_id" = i64, Path, description = "The camera's id"),
           ("Content-Range" = Option<String>, Header,
            description = "For a chunk: `bytes {first}-{last}/{total}`, in order from byte 0"),
           PutQuery),
    request_body(description = "The recording, or a chunk of it", content(
        (Binary = "application/octet-stream"), (Binary = "application/zip"))),
    responses(
        (status = 201, description = "Stored", body = RecordingDto,
         headers(("Location" = String, description = "The recording's URL"))),
        (status = 202, description = "A chunk received; send the next", body = RecordingUploadDto),
        (status = 404, description = "No such camera", body = super::error::Problem),
        (status = 409, description = "The camera has a recording or frame images, a chunk does not start where the upload stands, or another chunk is being received", body = super::error::Problem),
        (status = 413, description = "Larger than --recording-limit", body = super::error::Problem),
        (status = 422, description = "Not a recording this server reads, a corrupt or truncated one, or the wrong frame size", body = super::error::Problem),
    ))]
async fn recording_put(
    State(state): State<AppState>,
    auth: Auth<AdminRole>,
    AppPath(camera_id): AppPath<i64>,
    AppQuery(q): AppQuery<PutQuery>,
    headers: HeaderMap,
    body: Body,
) -> ApiResult<Response> {
    let cam = camera(&state, camera_id).await?;
    if store::recordings::get(state.db.read(), camera_id)
        .await?
        .is_some()
    {
        return Err(ApiError::Conflict(format!(
            "camera {} has a recording already; DELETE it first",
            cam.name
        )));
    }
    let (limit, user) = (state.config.recording_limit, auth.user.user_id);
    let range = chunk_range(&headers)?;
    let staged = match range {
        None => whole(&state, camera_id, body).await?,
        Some(range) => match chunk(&state, camera_id, user, range, body).await? {
            Ok(staged) => staged,
            Err(progress) => return Ok((StatusCode::ACCEPTED, Json(progress)).into_response()),
        },
    };
    let received = recording::Received {
        staged,
        from_chunks: range.is_some(),
        file_name: q.file_name.unwrap_or_default(),
    };
    let row = recording::check_and_store(&state.db, &state.blobs, camera_id, received, user, limit)
        .await?;
    let warnings = warnings(&state, &cam, &row).await?;
    let url = format!("/api/v1/cameras/{camera_id}/recording");
    Ok(super::created(url, None, RecordingDto::new(row, warnings)))
}

/// One chunk of a recording: the whole file once the last is in, else where the upload
/// stands.
async fn chunk(
    state: &AppState,
    camera_id: i64,
    user: i64,
    range: ChunkRange,
    body: Body,
) -> ApiResult<Result<Staged, RecordingUploadDto>> {
    let (db, blobs, limit) = (&state.db, &state.blobs, state.config.recording_limit);
    let stream = body.into_data_stream();
    Ok(
        match recording_upload::receive(db, blobs, camera_id, user, range, limit, stream).await? {
            Some(staged) => Ok(staged),
            None => Err(upload_dto(
                recording_upload::progress(db, blobs, camera_id).await?,
            )),
        },
    )
}

/// A whole recording sent as the body, spooled to a temporary file.
async fn whole(state: &AppState, camera_id: i64, body: Body) -> ApiResult<Staged> {
    let _writing = recording_upload::Writing::claim(camera_id)?;
    let up = spool(body, &state.blobs, state.config.recording_limit).await?;
    let size_bytes = up
        .file
        .as_file()
        .metadata()
        .map_err(anyhow::Error::from)?
        .len();
    Ok(Staged {
        file: up.file,
        sha256: up.sha256,
        size_bytes,
    })
}

fn upload_dto(p: recording_upload::Progress) -> RecordingUploadDto {
    RecordingUploadDto {
        camera_id: p.upload.camera_id,
        received_bytes: p.received_bytes as i64,
        total_bytes: p.upload.total_bytes,
        started_at: timestamp(p.upload.started_at),
        updated_at: timestamp(p.upload.updated_at),
    }
}

/// What the stored recording and its camera's trial disagree on.
async fn warnings(
    state: &AppState,
    cam: &store::cameras::Camera,
    r: &store::recordings::Recording,
) -> ApiResult<Vec<String>> {
    let trial = store::trials::get(state.db.read(), cam.trial_id)
        .await?
        .ok_or_else(|| ApiError::not_found("trial", cam.trial_id))?;
    Ok(disagreements(&trial, r))
}

/// What a recording and its trial disagree on: the frame rate (beyond rounding: the trial's
/// rate converts frames to time) and a declared frame count.
fn disagreements(trial: &store::trials::Trial, r: &store::recordings::Recording) -> Vec<String> {
    let mut out = Vec::new();
    if let Some(rate) = r.frame_rate_hz
        && (rate - trial.frame_rate_hz).abs() > 1e-6 * trial.frame_rate_hz
    {
        out.push(format!(
            "the recording was made at {rate} frames/s; the trial declares {} frames/s",
            trial.frame_rate_hz
        ));
    }
    if trial.frame_count > 0 && r.frames != trial.frame_count {
        out.push(format!(
            "the recording has {} frames; the trial declares {}",
            r.frames, trial.frame_count
        ));
    }
    out
}

/// The recordings of a trial's cameras, and the chunked uploads under way to them (admins
/// see where to resume).
#[utoipa::path(get, path = "/trials/{trial_id}/recordings", tag = "frames",
    params(("trial_id" = i64, Path, description = "The trial's id")),
    responses(
        (status = 200, description = "The trial's recordings and uploads", body = TrialRecordingsDto),
        (status = 404, description = "No such trial", body = super::error::Problem),
    ))]
async fn trial_recordings(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(trial_id): AppPath<i64>,
) -> ApiResult<Json<TrialRecordingsDto>> {
    let trial = store::trials::get(state.db.read(), trial_id)
        .await?
        .ok_or_else(|| ApiError::not_found("trial", trial_id))?;
    let rows = store::recordings::of_trial(state.db.read(), trial_id).await?;
    let recordings = rows
        .into_iter()
        .map(|r| {
            let w = disagreements(&trial, &r);
            RecordingDto::new(r, w)
        })
        .collect();
    let mut uploads = Vec::new();
    for up in store::recordings::uploads_of_trial(state.db.read(), trial_id).await? {
        uploads.push(upload_dto(
            recording_upload::progress_of(&state.blobs, up).await?,
        ));
    }
    Ok(Json(TrialRecordingsDto {
        trial_id,
        recordings,
        uploads,
    }))
}

/// A camera's recording: what its header says.
#[utoipa::path(get, path = "/cameras/{camera_id}/recording", tag = "frames",
    params(("camera_id" = i64, Path, description = "The camera's id")),
    responses(
        (status = 200, description = "The recording", body = RecordingDto),
        (status = 404, description = "No such camera, or it has no recording", body = super::error::Problem),
    ))]
async fn recording_get(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(camera_id): AppPath<i64>,
) -> ApiResult<Json<RecordingDto>> {
    let cam = camera(&state, camera_id).await?;
    let row = store::recordings::get(state.db.read(), camera_id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("camera {} has no recording", cam.name)))?;
    let warnings = warnings(&state, &cam, &row).await?;
    Ok(Json(RecordingDto::new(row, warnings)))
}

/// Deletes a camera's recording (admins). Its files stay until `nodus gc`, run with the
/// server stopped, finds that nothing refers to them.
#[utoipa::path(delete, path = "/cameras/{camera_id}/recording", tag = "frames",
    params(("camera_id" = i64, Path, description = "The camera's id")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such camera, or it has no recording", body = super::error::Problem),
    ))]
async fn recording_delete(
    State(state): State<AppState>,
    _auth: Auth<AdminRole>,
    AppPath(camera_id): AppPath<i64>,
) -> ApiResult<StatusCode> {
    let mut tx = state.db.begin_write().await?;
    if !store::recordings::delete(&mut tx, camera_id).await? {
        return Err(ApiError::NotFound(format!(
            "camera {camera_id} has no recording"
        )));
    }
    tx.commit().await?;
    Ok(StatusCode::NO_CONTENT)
}

/// A resumable recording upload under way to a camera: where to resume.
#[utoipa::path(get, path = "/cameras/{camera_id}/recording/upload", tag = "frames",
    params(("camera_id" = i64, Path, description = "The camera's id")),
    responses(
        (status = 200, description = "The upload's progress", body = RecordingUploadDto),
        (status = 404, description = "No such camera, or no upload under way", body = super::error::Problem),
    ))]
async fn upload_get(
    State(state): State<AppState>,
    _auth: Auth<AdminRole>,
    AppPath(camera_id): AppPath<i64>,
) -> ApiResult<Json<RecordingUploadDto>> {
    camera(&state, camera_id).await?;
    let p = recording_upload::progress(&state.db, &state.blobs, camera_id).await?;
    Ok(Json(upload_dto(p)))
}

/// Abandons a resumable recording upload (admins): its staged bytes are deleted.
#[utoipa::path(delete, path = "/cameras/{camera_id}/recording/upload", tag = "frames",
    params(("camera_id" = i64, Path, description = "The camera's id")),
    responses(
        (status = 204, description = "Abandoned"),
        (status = 404, description = "No such camera, or no upload under way", body = super::error::Problem),
        (status = 409, description = "A chunk is being received", body = super::error::Problem),
    ))]
async fn upload_delete(
    State(state): State<AppState>,
    _auth: Auth<AdminRole>,
    AppPath(camera_id): AppPath<i64>,
) -> ApiResult<StatusCode> {
    camera(&state, camera_id).await?;
    let _writing = recording_upload::Writing::claim(camera_id)?;
    if !recording_upload::end(&state.db, &state.blobs, camera_id).await? {
        return Err(ApiError::NotFound(format!(
            "camera {camera_id} has no upload under way"
        )));
    }
    Ok(StatusCode::NO_CONTENT)
}
