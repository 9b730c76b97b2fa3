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

use std::collections::HashSet;
use std::sync::{Mutex, OnceLock};

use axum::Json;
use axum::body::Body;
use axum::extract::State;
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use futures_util::StreamExt;
use serde::Deserialize;
use tokio::io::AsyncWriteExt;
use utoipa::IntoParams;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::dto::{Binary, RecordingDto, RecordingUploadDto, TrialRecordingsDto, timestamp};
use super::error::{ApiError, ApiResult};
use super::extract::{AdminRole, AppPath, AppQuery, Auth};
use super::frames::{camera, spool};
use crate::domain::recording::{self, Staged};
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

/// `Content-Range: bytes {first}-{last}/{total}` of a chunk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct ChunkRange {
    first: u64,
    last: u64,
    total: u64,
}

/// Parses a chunk's `Content-Range`; `None` without one.
fn chunk_range(headers: &HeaderMap) -> ApiResult<Option<ChunkRange>> {
    let Some(v) = headers.get(header::CONTENT_RANGE) else {
        return Ok(None);
    };
    let bad = || {
        ApiError::invalid(
            "Content-Range",
            "must be `bytes {first}-{last}/{total}` with first ≤ last < total",
        )
    };
    let text = v.to_str().map_err(|_| bad())?.trim();
    let rest = text.strip_prefix("bytes ").ok_or_else(bad)?;
    let (span, total) = rest.split_once('/').ok_or_else(bad)?;
    let (first, last) = span.split_once('-').ok_or_else(bad)?;
    let parse = |s: &str| s.trim().parse::<u64>().map_err(|_| bad());
    let r = ChunkRange {
        first: parse(first)?,
        last: parse(last)?,
        total: parse(total)?,
    };
    if r.first > r.last || r.last >= r.total {
        return Err(bad());
    }
    Ok(Some(r))
}

/// Cameras with a recording upload being written right now: one writer per camera.
struct Writing(i64);

impl Writing {
    fn claim(camera_id: i64) -> ApiResult<Writing> {
        if busy().lock().expect("not poisoned").insert(camera_id) {
            Ok(Writing(camera_id))
        } else {
            Err(ApiError::Conflict(format!(
                "another upload to camera {camera_id}'s recording is being received; wait for it"
            )))
        }
    }
}

impl Drop for Writing {
    fn drop(&mut self) {
        busy().lock().expect("not poisoned").remove(&self.0);
    }
}

fn busy() -> &'static Mutex<HashSet<i64>> {
    static BUSY: OnceLock<Mutex<HashSet<i64>>> = OnceLock::new();
    BUSY.get_or_init(Default::default)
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
    let limit = state.config.recording_limit;
    let file_name = q.file_name.unwrap_or_default();
    let user = auth.user.user_id;
    let staged = match chunk_range(&headers)? {
        None => {
            let _writing = Writing::claim(camera_id)?;
            let up = spool(body, &state.blobs, limit).await?;
            let size_bytes = up
                .file
                .as_file()
                .metadata()
                .map_err(anyhow::Error::from)?
                .len();
            Staged {
                file: up.file,
                sha256: up.sha256,
                size_bytes,
            }
        }
        Some(range) => match receive_chunk(&state, camera_id, user, range, body).await? {
            Some(staged) => staged,
            None => {
                let dto = upload_dto(&state, camera_id).await?;
                return Ok((StatusCode::ACCEPTED, Json(dto)).into_response());
            }
        },
    };
    let blobs = state.blobs.clone();
    let prepared =
        tokio::task::spawn_blocking(move || recording::prepare(staged, &file_name, &blobs, limit))
            .await
            .map_err(anyhow::Error::from)?;
    let prepared = match prepared {
        Ok(p) => p,
        Err(e) => {
            // A file that fails its checks is not kept for another try.
            end_upload(&state, camera_id).await?;
            return Err(e.into());
        }
    };
    let row = recording::store(&state.db, &state.blobs, camera_id, prepared, user).await?;
    let warnings = warnings(&state, &cam, &row).await?;
    let url = format!("/api/v1/cameras/{camera_id}/recording");
    Ok(super::created(url, None, RecordingDto::new(row, warnings)))
}

/// Appends one chunk to the camera's staged upload; the whole file once the last chunk is in.
async fn receive_chunk(
    state: &AppState,
    camera_id: i64,
    user: i64,
    range: ChunkRange,
    body: Body,
) -> ApiResult<Option<Staged>> {
    let limit = state.config.recording_limit;
    if range.total > limit {
        return Err(ApiError::PayloadTooLarge(format!(
            "recordings are limited to {limit} bytes (--recording-limit)"
        )));
    }
    let _writing = Writing::claim(camera_id)?;
    let part = state
        .blobs
        .upload_part(camera_id)
        .map_err(anyhow::Error::from)?;
    let mut out = if range.first == 0 {
        let mut tx = state.db.begin_write().await?;
        store::recordings::start_upload(&mut tx, camera_id, range.total as i64, user).await?;
        tx.commit().await?;
        tokio::fs::File::create(&part)
            .await
            .map_err(anyhow::Error::from)?
    } else {
        let up = store::recordings::upload(state.db.read(), camera_id)
            .await?
            .ok_or_else(|| {
                ApiError::Conflict(format!(
                    "camera {camera_id} has no upload under way; start at byte 0"
                ))
            })?;
        let received = staged_len(&part).await?;
        if up.total_bytes as u64 != range.total || received != range.first {
            return Err(ApiError::Conflict(format!(
                "the upload stands at byte {received} of {}; send Content-Range: bytes \
                 {received}-…/{}",
                up.total_bytes, up.total_bytes
            )));
        }
        tokio::fs::OpenOptions::new()
            .append(true)
            .open(&part)
            .await
            .map_err(anyhow::Error::from)?
    };
    let want = range.last - range.first + 1;
    let mut got = 0u64;
    let mut stream = body.into_data_stream();
    while let Some(chunk) = stream.next().await {
        let chunk = chunk.map_err(|e| ApiError::BadRequest(format!("reading the body: {e}")))?;
        got += chunk.len() as u64;
        if got > want {
            return Err(ApiError::invalid(
                "body",
                format!("longer than its Content-Range ({want} bytes)"),
            ));
        }
        out.write_all(&chunk).await.map_err(anyhow::Error::from)?;
    }
    out.flush().await.map_err(anyhow::Error::from)?;
    out.sync_all().await.map_err(anyhow::Error::from)?;
    if got < want {
        return Err(ApiError::invalid(
            "body",
            format!(
                "{got} bytes, shorter than its Content-Range ({want}); resume from byte {}",
                range.first + got
            ),
        ));
    }
    let mut tx = state.db.begin_write().await?;
    store::recordings::touch_upload(&mut tx, camera_id).await?;
    tx.commit().await?;
    if range.last + 1 < range.total {
        return Ok(None);
    }
    // The whole file: moved out of the staging name while this request still holds the
    // camera (a new upload may start there at once), hashed once, and handed on as a
    // temporary file (deleted if dropped).
    let tmp = state
        .blobs
        .temp_file()
        .map_err(anyhow::Error::from)?
        .into_temp_path();
    tokio::fs::rename(&part, &tmp)
        .await
        .map_err(anyhow::Error::from)?;
    let staged = tokio::task::spawn_blocking(move || -> std::io::Result<Staged> {
        let file = std::fs::File::open(&tmp)?;
        let size_bytes = file.metadata()?.len();
        let mut hashing = crate::blobs::HashingWriter::new(std::io::sink());
        std::io::copy(&mut std::io::BufReader::new(&file), &mut hashing)?;
        let (_, sha256) = hashing.finish();
        Ok(Staged {
            file: tempfile::NamedTempFile::from_parts(file, tmp),
            sha256,
            size_bytes,
        })
    })
    .await
    .map_err(anyhow::Error::from)?
    .map_err(anyhow::Error::from)?;
    Ok(Some(staged))
}

/// The length of a staged upload file (0 if missing).
async fn staged_len(part: &std::path::Path) -> ApiResult<u64> {
    match tokio::fs::metadata(part).await {
        Ok(m) => Ok(m.len()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(0),
        Err(e) => Err(anyhow::Error::from(e).into()),
    }
}

/// Ends a camera's upload under way, if any, and deletes its staged bytes.
async fn end_upload(state: &AppState, camera_id: i64) -> ApiResult<bool> {
    let mut tx = state.db.begin_write().await?;
    let had = store::recordings::end_upload(&mut tx, camera_id).await?;
    tx.commit().await?;
    let part = state
        .blobs
        .upload_part(camera_id)
        .map_err(anyhow::Error::from)?;
    match tokio::fs::remove_file(&part).await {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            tracing::warn!(path = %part.display(), error = %e, "could not remove a staged upload");
        }
        _ => {}
    }
    Ok(had)
}

async fn upload_dto(state: &AppState, camera_id: i64) -> ApiResult<RecordingUploadDto> {
    let up = store::recordings::upload(state.db.read(), camera_id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("camera {camera_id} has no upload under way")))?;
    upload_progress(state, up).await
}

/// An upload under way with the bytes staged so far.
async fn upload_progress(
    state: &AppState,
    up: store::recordings::Upload,
) -> ApiResult<RecordingUploadDto> {
    let part = state
        .blobs
        .upload_part(up.camera_id)
        .map_err(anyhow::Error::from)?;
    Ok(RecordingUploadDto {
        camera_id: up.camera_id,
        received_bytes: staged_len(&part).await? as i64,
        total_bytes: up.total_bytes,
        started_at: timestamp(up.started_at),
        updated_at: timestamp(up.updated_at),
    })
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
        uploads.push(upload_progress(&state, up).await?);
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
    Ok(Json(upload_dto(&state, camera_id).await?))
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
    let _writing = Writing::claim(camera_id)?;
    if !end_upload(&state, camera_id).await? {
        return Err(ApiError::NotFound(format!(
            "camera {camera_id} has no upload under way"
        )));
    }
    Ok(StatusCode::NO_CONTENT)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn range(v: &str) -> ApiResult<Option<ChunkRange>> {
        let mut h = HeaderMap::new();
        h.insert(header::CONTENT_RANGE, v.parse().unwrap());
        chunk_range(&h)
    }

    #[test]
    fn content_ranges_are_parsed_and_checked() {
        assert_eq!(
            range("bytes 0-99/1000").unwrap(),
            Some(ChunkRange {
                first: 0,
                last: 99,
                total: 1000
            })
        );
        assert!(range("bytes 100-99/1000").is_err());
        assert!(range("bytes 0-1000/1000").is_err());
        assert!(range("bytes 0-9/*").is_err());
        assert!(range("items 0-9/10").is_err());
        assert_eq!(chunk_range(&HeaderMap::new()).unwrap(), None);
    }
}
