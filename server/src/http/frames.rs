//! Camera frames (image sequences) (issue 8); their offsets are in `frame_offsets`, the
//! expert masks drawn on them in `masks`.
//!
//! - Frames are uploaded one per request (`PUT …/frames/{index}`, the image as the body) or
//!   as a zip (`POST …/frames`, index = the last run of digits in each file name). Bodies
//!   stream to a temporary file (never whole in memory) and are limited to `--upload-limit`
//!   bytes (413). A non-image, an undecodable image, or an image whose size differs from the
//!   camera's (declared and stored) frames is 422 naming the reason; a failed upload leaves no
//!   row and no blob file.
//! - A stored index is immutable: re-sending the same bytes is a no-op (200), other bytes are
//!   409 until the frame is deleted. So frames are served with their content hash as strong
//!   ETag and `Cache-Control: public, max-age=31536000, immutable`, 304 on `If-None-Match`.
//!   TIFF and 16-bit uploads are served as the 8-bit PNG made at upload; `?contrast=`,
//!   `?gamma=`, `?brightness=` serve a derived PNG, cached as a blob.
//! - Masks (`PUT …/frames/{index}/masks/{wing}`) are a binary PNG (nonzero = wing) or a JSON
//!   polygon in the trial's image convention, rasterized at pixel centres (even-odd). They can
//!   be replaced, so they are served with a strong ETag and `no-cache`.

use std::io::BufReader;

use axum::Json;
use axum::body::Body;
use axum::extract::{OriginalUri, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use futures_util::StreamExt;
use serde::Deserialize;
use sha2::{Digest, Sha256};
use tokio::io::AsyncWriteExt;
use utoipa::IntoParams;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::downloads::blob_response;
use super::dto::{Binary, FrameDto, FramesImported, PageQuery, Paginated};
use super::error::{ApiError, ApiResult};
use super::extract::{AdminRole, AppPath, AppQuery, Auth};
use crate::blobs::{Blobs, HashingWriter, hex};
use crate::bounds;
use crate::domain::{self, derived};
use crate::imaging::{self, Adjust, Decoded};
use crate::store;
use crate::unzip::{Bounded, Budget, Refused};

/// The routes of this module (`frame_offsets` and `masks` follow in the spec).
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(frames_list, frames_import))
        .routes(routes!(frames_get, frames_put, frames_delete))
}

/// `Cache-Control` of frames (immutable by index; module docs).
const IMMUTABLE: &str = "public, max-age=31536000, immutable";

// ---------------------------------------------------------------------------------------------
// Uploads

/// A request body spooled to a temporary file.
pub(super) struct Spooled {
    pub(super) file: tempfile::NamedTempFile,
    pub(super) sha256: String,
}

/// Streams `body` into a temporary file on the blobs' file system, hashing it on the way.
///
/// # Errors
/// 413 past `limit` bytes (the file is deleted), 400 if the client's stream fails.
pub(super) async fn spool(body: Body, blobs: &Blobs, limit: u64) -> ApiResult<Spooled> {
    let file = blobs.temp_file().map_err(anyhow::Error::from)?;
    let mut out = tokio::fs::File::from_std(file.reopen().map_err(anyhow::Error::from)?);
    let mut stream = body.into_data_stream();
    let (mut hasher, mut size) = (Sha256::new(), 0u64);
    while let Some(chunk) = stream.next().await {
        let chunk = chunk.map_err(|e| ApiError::BadRequest(format!("reading the body: {e}")))?;
        size += chunk.len() as u64;
        if size > limit {
            return Err(ApiError::PayloadTooLarge(format!(
                "uploads are limited to {limit} bytes (--upload-limit)"
            )));
        }
        hasher.update(&chunk);
        out.write_all(&chunk).await.map_err(anyhow::Error::from)?;
    }
    out.flush().await.map_err(anyhow::Error::from)?;
    if size == 0 {
        return Err(ApiError::invalid(
            "body",
            "empty; send the image as the body",
        ));
    }
    Ok(Spooled {
        file,
        sha256: hex(&hasher.finalize()),
    })
}

/// The media type of a request, lower-case, without parameters.
pub(super) fn content_type(headers: &HeaderMap) -> String {
    headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split(';').next())
        .unwrap_or_default()
        .trim()
        .to_ascii_lowercase()
}

/// Blobs written by one request, removed again if the request fails before it commits.
#[derive(Default)]
pub(super) struct NewBlobs(pub(super) Vec<String>);

impl NewBlobs {
    pub(super) fn undo(&self, blobs: &Blobs) {
        for sha in &self.0 {
            if let Err(e) = blobs.remove(sha) {
                tracing::warn!(sha, error = %e, "could not remove the blob of a failed upload");
            }
        }
    }
}

/// A checked image ready to be stored.
struct Checked {
    frame: i64,
    sha256: String,
    size_bytes: i64,
    media_type: &'static str,
    width: i64,
    height: i64,
    bit_depth: i64,
    /// The converted PNG for browsers, if needed.
    display: Option<Display>,
}

/// A converted PNG waiting in a temporary file.
struct Display {
    sha256: String,
    size_bytes: i64,
    pub(super) file: tempfile::NamedTempFile,
}

/// Checks a decoded frame against its camera's size (`field` names the upload in errors).
fn check_size(d: &Decoded, expect: (i64, i64), camera: &str, field: &str) -> ApiResult<()> {
    let got = (i64::from(d.width()), i64::from(d.height()));
    if got != expect {
        return Err(ApiError::invalid(
            field,
            format!(
                "the image is {}×{} px; camera {camera}'s frames are {}×{} px",
                got.0, got.1, expect.0, expect.1
            ),
        ));
    }
    Ok(())
}

/// A checked frame; a converted PNG, if needed, goes to a temporary file (so a zip's frames
/// are never all in memory).
fn checked(
    frame: i64,
    sha256: String,
    size_bytes: i64,
    d: &Decoded,
    blobs: &Blobs,
) -> std::io::Result<Checked> {
    let display = if d.browser_ready() {
        None
    } else {
        let png = d.display_png();
        let mut file = blobs.temp_file()?;
        std::io::Write::write_all(&mut file, &png)?;
        Some(Display {
            sha256: hex(&Sha256::digest(&png)),
            size_bytes: png.len() as i64,
            file,
        })
    };
    Ok(Checked {
        frame,
        sha256,
        size_bytes,
        media_type: d.media_type(),
        width: i64::from(d.width()),
        height: i64::from(d.height()),
        bit_depth: d.bit_depth(),
        display,
    })
}

/// The size every frame of `camera` must have: its declared size (and that of its stored
/// frames, which were checked against it).
async fn frame_size(state: &AppState, camera: &store::cameras::Camera) -> ApiResult<(i64, i64)> {
    let declared = (camera.width_px, camera.height_px);
    match store::frames::any_size(state.db.read(), camera.camera_id).await? {
        Some(stored) if stored != declared => Err(ApiError::Conflict(format!(
            "camera {} declares {}×{} px but its stored frames are {}×{} px; fix the camera",
            camera.name, declared.0, declared.1, stored.0, stored.1
        ))),
        _ => Ok(declared),
    }
}

/// The exclusive bound of the frame indices of `camera`'s trial ([`bounds::frame_limit`]).
pub(super) async fn frame_limit(
    state: &AppState,
    camera: &store::cameras::Camera,
) -> ApiResult<i64> {
    let trial = store::trials::get(state.db.read(), camera.trial_id)
        .await?
        .ok_or_else(|| ApiError::not_found("trial", camera.trial_id))?;
    Ok(bounds::frame_limit(&trial))
}

/// 422 on `field` unless `frame` is an index of a trial with `limit` frames.
pub(super) fn check_index(frame: i64, limit: i64, field: &str) -> ApiResult<()> {
    if bounds::frame_ok(frame, limit) {
        Ok(())
    } else {
        Err(ApiError::invalid(
            field,
            format!(
                "must be 0 to {} (the trial's frame_count, or 10⁶ when it is 0)",
                limit - 1
            ),
        ))
    }
}

pub(super) async fn camera(state: &AppState, camera_id: i64) -> ApiResult<store::cameras::Camera> {
    store::cameras::get(state.db.read(), camera_id)
        .await?
        .ok_or_else(|| ApiError::not_found("camera", camera_id))
}

/// Stores checked frames: blob files first (remembering the new ones), then one transaction.
/// Frames already stored with the same bytes are counted as unchanged; other bytes are 409.
async fn store_frames(
    state: &AppState,
    camera_id: i64,
    user_id: i64,
    frames: Vec<(Checked, tempfile::NamedTempFile)>,
) -> ApiResult<(usize, usize)> {
    let mut new = NewBlobs::default();
    let result = async {
        let mut tx = state.db.begin_write().await?;
        if store::recordings::get(&mut *tx, camera_id).await?.is_some() {
            return Err(ApiError::Conflict(format!(
                "camera {camera_id}'s frames come from its recording; a camera's frames come \
                 from a recording or from images, not both (DELETE the recording first)"
            )));
        }
        let (mut added, mut unchanged) = (0, 0);
        let mut pending = Vec::new();
        for (c, file) in frames {
            if let Some(old) = store::frames::get(&mut *tx, camera_id, c.frame).await? {
                if old.sha256 == c.sha256 {
                    unchanged += 1;
                    continue;
                }
                return Err(ApiError::Conflict(format!(
                    "frame {} of camera {camera_id} is stored with other content; DELETE it first",
                    c.frame
                )));
            }
            pending.push((c, file));
        }
        for (mut c, file) in pending {
            let (blobs, sha) = (state.blobs.clone(), c.sha256.clone());
            let display = c.display.take();
            let display_row = display.as_ref().map(|d| (d.sha256.clone(), d.size_bytes));
            let created = tokio::task::spawn_blocking(move || -> std::io::Result<Vec<String>> {
                let mut created = Vec::new();
                if blobs.persist(file, &sha)? {
                    created.push(sha);
                }
                if let Some(d) = display
                    && blobs.persist(d.file, &d.sha256)?
                {
                    created.push(d.sha256);
                }
                Ok(created)
            })
            .await
            .map_err(anyhow::Error::from)?
            .map_err(anyhow::Error::from)?;
            new.0.extend(created);
            store::images::insert_blob(&mut tx, &c.sha256, c.size_bytes, c.media_type).await?;
            if let Some((dsha, len)) = &display_row {
                store::images::insert_blob(&mut tx, dsha, *len, "image/png").await?;
            }
            store::frames::insert(
                &mut tx,
                &store::frames::NewFrame {
                    camera_id,
                    frame: c.frame,
                    sha256: c.sha256.clone(),
                    width_px: c.width,
                    height_px: c.height,
                    bit_depth: c.bit_depth,
                    display_sha256: display_row.map(|d| d.0),
                    created_by: Some(user_id),
                },
            )
            .await?;
            added += 1;
        }
        tx.commit().await?;
        Ok((added, unchanged))
    }
    .await;
    if result.is_err() {
        new.undo(&state.blobs);
    }
    result
}

/// Uploads one frame (admins): the image (PNG, JPEG, 8/16-bit TIFF) is the body.
#[utoipa::path(put, path = "/cameras/{camera_id}/frames/{frame}", tag = "frames",
    params(("camera_id" = i64, Path, description = "The camera's id"),
           ("frame" = i64, Path, description = "0-based frame index")),
    request_body(description = "The image", content(
        (Binary = "image/png"), (Binary = "image/jpeg"), (Binary = "image/tiff"),
        (Binary = "application/octet-stream"))),
    responses(
        (status = 201, description = "Stored", body = FrameDto,
         headers(("Location" = String, description = "The frame's URL"))),
        (status = 200, description = "Already stored with the same bytes", body = FrameDto),
        (status = 404, description = "No such camera", body = super::error::Problem),
        (status = 409, description = "The index holds another image", body = super::error::Problem),
        (status = 413, description = "Larger than --upload-limit", body = super::error::Problem),
        (status = 422, description = "Not an image, or the wrong size", body = super::error::Problem),
    ))]
async fn frames_put(
    State(state): State<AppState>,
    auth: Auth<AdminRole>,
    AppPath((camera_id, frame)): AppPath<(i64, i64)>,
    body: Body,
) -> ApiResult<Response> {
    let cam = camera(&state, camera_id).await?;
    let limit = frame_limit(&state, &cam).await?;
    check_index(frame, limit, "frame")?;
    let expect = frame_size(&state, &cam).await?;
    let up = spool(body, &state.blobs, state.config.upload_limit).await?;
    let (file, sha, name) = (up.file, up.sha256, cam.name.clone());
    let blobs = state.blobs.clone();
    let (file, c) = tokio::task::spawn_blocking(move || -> ApiResult<_> {
        let size = file
            .as_file()
            .metadata()
            .map_err(anyhow::Error::from)?
            .len() as i64;
        let reader = BufReader::new(file.reopen().map_err(anyhow::Error::from)?);
        let d = imaging::decode(reader).map_err(|r| ApiError::invalid("body", r))?;
        check_size(&d, expect, &name, "body")?;
        let c = checked(frame, sha, size, &d, &blobs).map_err(anyhow::Error::from)?;
        Ok((file, c))
    })
    .await
    .map_err(anyhow::Error::from)??;
    let (added, _) = store_frames(&state, camera_id, auth.user.user_id, vec![(c, file)]).await?;
    let row = store::frames::get(state.db.read(), camera_id, frame)
        .await?
        .ok_or_else(|| ApiError::not_found("frame", frame))?;
    let dto = FrameDto::from(row);
    Ok(if added == 1 {
        super::created(dto.url.clone(), None, dto)
    } else {
        Json(dto).into_response()
    })
}

/// How many times `--upload-limit` a frame zip may inflate to in all: images barely deflate,
/// so a genuine archive of frames inflates to about its own size.
const ZIP_INFLATE_FACTOR: u64 = 4;

/// The largest file one frame of a `width` × `height` px camera can be: an uncompressed
/// 16-bit RGBA TIFF (8 bytes a pixel) and 1 MiB of headers and metadata. A zip entry
/// inflating past it cannot be a frame, and is stopped there.
fn frame_file_cap((width, height): (i64, i64)) -> u64 {
    (width.max(1) as u64)
        .saturating_mul(height.max(1) as u64)
        .saturating_mul(8)
        .saturating_add(1 << 20)
}

/// The frame index a zip entry names: the last run of digits in its file name.
fn entry_index(name: &str) -> Option<i64> {
    let file = name.rsplit('/').next()?;
    let stem = file.rsplit_once('.').map_or(file, |(s, _)| s);
    let end = stem.rfind(|c: char| c.is_ascii_digit())? + 1;
    let start = stem[..end]
        .rfind(|c: char| !c.is_ascii_digit())
        .map_or(0, |i| i + 1);
    stem[start..end].parse().ok()
}

/// Uploads frames as a zip (admins): each file is one frame, its index the last run of digits
/// in its name (`frame000012.png` → 12). Directories and `__MACOSX/` entries are skipped.
/// All entries are checked before anything is stored; one bad entry refuses the whole upload.
#[utoipa::path(post, path = "/cameras/{camera_id}/frames", tag = "frames",
    params(("camera_id" = i64, Path, description = "The camera's id")),
    request_body(description = "A zip of images", content(
        (Binary = "application/zip"), (Binary = "application/octet-stream"))),
    responses(
        (status = 200, description = "Stored", body = FramesImported),
        (status = 404, description = "No such camera", body = super::error::Problem),
        (status = 409, description = "An index holds another image", body = super::error::Problem),
        (status = 413, description = "Larger than --upload-limit", body = super::error::Problem),
        (status = 422, description = "A bad entry (named)", body = super::error::Problem),
    ))]
async fn frames_import(
    State(state): State<AppState>,
    auth: Auth<AdminRole>,
    AppPath(camera_id): AppPath<i64>,
    headers: HeaderMap,
    body: Body,
) -> ApiResult<Json<FramesImported>> {
    let ct = content_type(&headers);
    if ![
        "application/zip",
        "application/x-zip-compressed",
        "application/octet-stream",
    ]
    .contains(&ct.as_str())
    {
        return Err(ApiError::UnsupportedMediaType(
            "send a zip of frames as Content-Type: application/zip, or PUT one frame".into(),
        ));
    }
    let cam = camera(&state, camera_id).await?;
    let expect = frame_size(&state, &cam).await?;
    let frames_limit = frame_limit(&state, &cam).await?;
    let limit = state.config.upload_limit;
    let up = spool(body, &state.blobs, limit).await?;
    let (name, blobs) = (cam.name.clone(), state.blobs.clone());
    // Each entry is unpacked (one at a time in memory), decoded to check it, and written to
    // its own temporary file until stored.
    let frames = tokio::task::spawn_blocking(move || -> ApiResult<Vec<_>> {
        let file = up.file.reopen().map_err(anyhow::Error::from)?;
        let mut zip = zip::ZipArchive::new(BufReader::new(file))
            .map_err(|e| ApiError::invalid("body", format!("not a zip archive: {e}")))?;
        let mut out: Vec<(Checked, tempfile::NamedTempFile)> = Vec::new();
        let mut seen = std::collections::BTreeMap::new();
        let mut budget = Budget::new(limit.saturating_mul(ZIP_INFLATE_FACTOR));
        let entry_cap = frame_file_cap(expect).min(limit);
        for i in 0..zip.len() {
            let mut entry = zip
                .by_index(i)
                .map_err(|e| ApiError::invalid("body", format!("zip entry {i}: {e}")))?;
            let path = entry
                .name()
                .map_err(|e| ApiError::invalid("body", format!("zip entry {i}: {e}")))?
                .to_string();
            if entry.is_dir() || path.starts_with("__MACOSX/") || path.contains("/.") {
                continue;
            }
            let field = format!("body[{path}]");
            let index = entry_index(&path)
                .ok_or_else(|| ApiError::invalid(&field, "the file name has no frame number"))?;
            check_index(index, frames_limit, &field)?;
            if let Some(other) = seen.insert(index, path.clone()) {
                return Err(ApiError::invalid(
                    &field,
                    format!("frame {index} is also {other}"),
                ));
            }
            // Inflated as a stream into its own temporary file, hashed on the way, and
            // stopped as soon as it passes the bounds (crate::unzip): never whole in memory.
            let compressed = entry.compressed_size();
            let file = blobs.temp_file().map_err(anyhow::Error::from)?;
            let mut hashing = HashingWriter::new(std::io::BufWriter::new(
                file.reopen().map_err(anyhow::Error::from)?,
            ));
            let mut reader = Bounded::new(&mut entry, &path, compressed, entry_cap, &mut budget);
            let size =
                std::io::copy(&mut reader, &mut hashing).map_err(|e| match Refused::of(&e) {
                    Some(r) => ApiError::PayloadTooLarge(r.to_string()),
                    None => ApiError::invalid(&field, format!("cannot unpack: {e}")),
                })?;
            let (written, sha) = hashing.finish();
            written
                .into_inner()
                .map_err(|e| anyhow::Error::from(e.into_error()))?;
            let reader = BufReader::new(file.reopen().map_err(anyhow::Error::from)?);
            let d = imaging::decode(reader).map_err(|r| ApiError::invalid(&field, r))?;
            check_size(&d, expect, &name, &field)?;
            let c = checked(index, sha, size as i64, &d, &blobs).map_err(anyhow::Error::from)?;
            out.push((c, file));
        }
        if out.is_empty() {
            return Err(ApiError::invalid("body", "the archive holds no frames"));
        }
        out.sort_by_key(|f| f.0.frame);
        Ok(out)
    })
    .await
    .map_err(anyhow::Error::from)??;
    let indices: Vec<i64> = frames.iter().map(|f| f.0.frame).collect();
    let (added, unchanged) = store_frames(&state, camera_id, auth.user.user_id, frames).await?;
    Ok(Json(FramesImported {
        camera_id,
        added,
        unchanged,
        frames: indices,
    }))
}

/// Lists a camera's frames by index.
#[utoipa::path(get, path = "/cameras/{camera_id}/frames", tag = "frames",
    params(("camera_id" = i64, Path, description = "The camera's id"), PageQuery),
    responses(
        (status = 200, description = "A page of frames", body = Paginated<FrameDto>),
        (status = 404, description = "No such camera", body = super::error::Problem),
    ))]
async fn frames_list(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(camera_id): AppPath<i64>,
    AppQuery(page): AppQuery<PageQuery>,
    OriginalUri(uri): OriginalUri,
) -> ApiResult<Json<Paginated<FrameDto>>> {
    camera(&state, camera_id).await?;
    let mut conn = state.db.read().acquire().await?;
    let (rows, count) = store::frames::list(&mut conn, camera_id, page.window()?).await?;
    let results = rows.into_iter().map(FrameDto::from).collect();
    Ok(Json(Paginated::new(results, count, &page, &uri)?))
}

// ---------------------------------------------------------------------------------------------
// Serving

/// Display adjustments of a served frame (all optional; none serves the stored image).
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
struct AdjustQuery {
    /// Contrast about mid-grey, 0.01–100 (1 = unchanged).
    contrast: Option<f64>,
    /// Gamma, 0.05–20 (> 1 brightens mid-tones).
    gamma: Option<f64>,
    /// Added brightness, −1…1.
    brightness: Option<f64>,
}

impl AdjustQuery {
    fn adjust(&self) -> ApiResult<Option<Adjust>> {
        if self.contrast.is_none() && self.gamma.is_none() && self.brightness.is_none() {
            return Ok(None);
        }
        let a = Adjust {
            contrast: self.contrast.unwrap_or(1.0),
            gamma: self.gamma.unwrap_or(1.0),
            brightness: self.brightness.unwrap_or(0.0),
        };
        let mut errors = Vec::new();
        for (field, v, (lo, hi)) in [
            ("contrast", a.contrast, Adjust::CONTRAST),
            ("gamma", a.gamma, Adjust::GAMMA),
            ("brightness", a.brightness, Adjust::BRIGHTNESS),
        ] {
            if !(lo..=hi).contains(&v) {
                errors.push(super::error::FieldError {
                    field: field.into(),
                    reason: format!("must be {lo} to {hi}"),
                });
            }
        }
        if !errors.is_empty() {
            return Err(ApiError::Validation(errors));
        }
        Ok((!a.is_identity()).then_some(a))
    }
}

/// One frame's image: PNG or JPEG as uploaded, TIFF and 16-bit as 8-bit PNG, or a derived PNG
/// with `contrast`/`gamma`/`brightness`. Strong ETag (the served bytes' SHA-256), immutable
/// caching, 304 on `If-None-Match`.
#[utoipa::path(get, path = "/cameras/{camera_id}/frames/{frame}", tag = "frames",
    params(("camera_id" = i64, Path, description = "The camera's id"),
           ("frame" = i64, Path, description = "0-based frame index"),
           ("If-None-Match" = Option<String>, Header, description = "An ETag the client has"),
           AdjustQuery),
    responses(
        (status = 200, description = "The image", content(
            (Binary = "image/png"), (Binary = "image/jpeg")),
         headers(("ETag" = String, description = "The served bytes' SHA-256"),
                 ("Cache-Control" = String, description = "public, max-age=31536000, immutable"))),
        (status = 304, description = "The client's copy is current"),
        (status = 404, description = "No such camera or frame", body = super::error::Problem),
        (status = 422, description = "An adjustment is out of range", body = super::error::Problem),
    ))]
async fn frames_get(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath((camera_id, frame)): AppPath<(i64, i64)>,
    AppQuery(q): AppQuery<AdjustQuery>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let adjust = q.adjust()?;
    let Some(f) = store::frames::get(state.db.read(), camera_id, frame).await? else {
        return match store::recordings::get(state.db.read(), camera_id).await? {
            Some(rec) => recording_frame(&state, rec, frame, adjust, &headers).await,
            None => Err(ApiError::NotFound(format!(
                "camera {camera_id} has no frame {frame}"
            ))),
        };
    };
    let Some(adjust) = adjust else {
        return match &f.display_sha256 {
            Some(d) => blob_response(&state, d, "image/png", IMMUTABLE, &headers).await,
            None => blob_response(&state, &f.sha256, &f.media_type, IMMUTABLE, &headers).await,
        };
    };
    let recipe = adjust.recipe();
    let src = f.sha256.clone();
    let dsha = derived::cached_or_make(
        &state.db,
        &state.blobs,
        &f.sha256,
        &recipe,
        "image/png",
        move |blobs| {
            let d = imaging::decode_bytes(&blobs.get(&src)?).map_err(anyhow::Error::msg)?;
            Ok(adjust.apply(&d.image))
        },
    )
    .await?;
    blob_response(&state, &dsha, "image/png", IMMUTABLE, &headers).await
}

/// Camera frame `frame` of a camera's recording, decoded now or from the cache
/// (`domain::recording`), with the same caching headers as uploaded frames.
async fn recording_frame(
    state: &AppState,
    rec: store::recordings::Recording,
    frame: i64,
    adjust: Option<Adjust>,
    headers: &HeaderMap,
) -> ApiResult<Response> {
    let recipe = adjust.map(|a| a.recipe()).unwrap_or_default();
    let etag = domain::recording::frame_etag(&rec, frame, &recipe);
    if super::downloads::client_has(headers, &etag) {
        return super::downloads::tagged(
            StatusCode::NOT_MODIFIED.into_response(),
            &etag,
            IMMUTABLE,
        );
    }
    let blobs = state.blobs.clone();
    let png = domain::work::run(move || domain::recording::frame_png(&blobs, &rec, frame, adjust))
        .await?;
    let mut res = png.as_ref().clone().into_response();
    res.headers_mut().insert(
        header::CONTENT_TYPE,
        axum::http::HeaderValue::from_static("image/png"),
    );
    super::downloads::tagged(res, &etag, IMMUTABLE)
}

/// Deletes a frame (admins). Its blob file stays (content-addressed, possibly shared) until
/// `nodus gc`, run with the server stopped, finds that nothing refers to it.
#[utoipa::path(delete, path = "/cameras/{camera_id}/frames/{frame}", tag = "frames",
    params(("camera_id" = i64, Path, description = "The camera's id"),
           ("frame" = i64, Path, description = "0-based frame index")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such frame", body = super::error::Problem),
    ))]
async fn frames_delete(
    State(state): State<AppState>,
    _auth: Auth<AdminRole>,
    AppPath((camera_id, frame)): AppPath<(i64, i64)>,
) -> ApiResult<StatusCode> {
    let mut tx = state.db.begin_write().await?;
    if !store::frames::delete(&mut tx, camera_id, frame).await? {
        return Err(ApiError::NotFound(format!(
            "camera {camera_id} has no frame {frame}"
        )));
    }
    tx.commit().await?;
    Ok(StatusCode::NO_CONTENT)
}

#[cfg(test)]
mod tests {
    use super::entry_index;

    #[test]
    fn zip_entry_names_give_frame_indices() {
        assert_eq!(entry_index("cam1/frame000012.png"), Some(12));
        assert_eq!(entry_index("img_2_0007.tif"), Some(7));
        assert_eq!(entry_index("42.jpg"), Some(42));
        assert_eq!(entry_index("cover.png"), None);
    }
}
