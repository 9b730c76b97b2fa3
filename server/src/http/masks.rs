//! Expert masks (issue 8): one wing in one camera and frame, a binary PNG (nonzero = wing) or a
//! JSON polygon in the trial's image convention, rasterized at pixel centres (even-odd). They
//! can be replaced, so they are served with a strong ETag and `no-cache`.

use std::io::{BufReader, Read};

use axum::Json;
use axum::body::Body;
use axum::extract::{OriginalUri, State};
use axum::http::HeaderMap;
use axum::response::{IntoResponse, Response};
use nalgebra::Vector2;
use nodus_recon::camera::ImageConvention as ReconConvention;
use nodus_recon::raster::rasterize_polygon;
use sha2::{Digest, Sha256};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::downloads::blob_response;
use super::dto::{Binary, ImageConvention, MaskDto, PageQuery, Paginated, PolygonMask};
use super::error::{ApiError, ApiResult};
use super::extract::{AppPath, AppQuery, Auth, OperatorRole, parse_json};
use super::frames::{NewBlobs, camera, check_index, content_type, frame_limit, spool};
use crate::blobs::hex;
use crate::imaging;
use crate::store;

/// The routes of this module.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(masks_get, masks_put))
        .routes(routes!(masks_list))
}

/// Uploads the expert mask of one wing in one camera and frame (operators and admins): a
/// binary PNG at the camera's size (nonzero = wing; any media type but JSON, e.g. `image/png`
/// or `application/octet-stream`), or JSON `{"polygon": [[x, y], …]}` in the trial's image
/// convention (rasterized at pixel centres, even-odd). Replaces any earlier mask; records who
/// made it and when.
#[utoipa::path(put, path = "/cameras/{camera_id}/frames/{frame}/masks/{wing}", tag = "frames",
    params(("camera_id" = i64, Path, description = "The camera's id"),
           ("frame" = i64, Path, description = "0-based frame index"),
           ("wing" = String, Path, description = "A wing template's name")),
    request_body(description = "A PNG or a polygon", content(
        (Binary = "image/png"), (Binary = "application/octet-stream"),
        (PolygonMask = "application/json"))),
    responses(
        (status = 201, description = "Stored", body = MaskDto),
        (status = 200, description = "Replaced", body = MaskDto),
        (status = 404, description = "No such camera", body = super::error::Problem),
        (status = 413, description = "Too large", body = super::error::Problem),
        (status = 422, description = "Not a PNG, wrong size, bad polygon or unknown wing",
         body = super::error::Problem),
    ))]
async fn masks_put(
    State(state): State<AppState>,
    auth: Auth<OperatorRole>,
    AppPath((camera_id, frame, wing)): AppPath<(i64, i64, String)>,
    headers: HeaderMap,
    body: Body,
) -> ApiResult<Response> {
    let cam = camera(&state, camera_id).await?;
    check_index(frame, frame_limit(&state, &cam).await?, "frame")?;
    let templates = store::templates::list(state.db.read(), cam.trial_id).await?;
    if !templates.iter().any(|t| t.name == wing) {
        return Err(ApiError::invalid(
            "wing",
            format!("trial {} has no wing template named {wing:?}", cam.trial_id),
        ));
    }
    let trial = store::trials::get(state.db.read(), cam.trial_id)
        .await?
        .ok_or_else(|| ApiError::not_found("trial", cam.trial_id))?;
    let convention: ReconConvention = ImageConvention::of_trial(&trial)?.into();
    let json = content_type(&headers).ends_with("json");
    let limit = if json {
        state.config.body_limit as u64
    } else {
        state.config.upload_limit
    };
    let up = spool(body, &state.blobs, limit).await?;
    let (w, h) = (cam.width_px as usize, cam.height_px as usize);
    let (png, polygon_json) = tokio::task::spawn_blocking(move || -> ApiResult<_> {
        if json {
            let mut bytes = Vec::new();
            up.file
                .reopen()
                .and_then(|mut f| f.read_to_end(&mut bytes))
                .map_err(anyhow::Error::from)?;
            let p: PolygonMask = parse_json(&bytes)?;
            if p.polygon.len() < 3 || p.polygon.iter().flatten().any(|v| !v.is_finite()) {
                return Err(ApiError::invalid(
                    "polygon",
                    "needs at least 3 vertices with finite coordinates",
                ));
            }
            let px: Vec<Vector2<f64>> = p
                .polygon
                .iter()
                .map(|&[x, y]| {
                    convention.convert_point(
                        ReconConvention::UpperLeft0,
                        h as f64,
                        &Vector2::new(x, y),
                    )
                })
                .collect();
            let mask = rasterize_polygon(w, h, &px);
            let text = serde_json::to_string(&p.polygon).map_err(anyhow::Error::from)?;
            Ok((imaging::mask_png(&mask), Some(text)))
        } else {
            let reader = BufReader::new(up.file.reopen().map_err(anyhow::Error::from)?);
            let d = imaging::decode(reader).map_err(|r| ApiError::invalid("body", r))?;
            if d.format != image::ImageFormat::Png {
                return Err(ApiError::invalid("body", "masks are PNG images"));
            }
            let got = (d.width() as usize, d.height() as usize);
            if got != (w, h) {
                return Err(ApiError::invalid(
                    "body",
                    format!(
                        "the mask is {}×{} px; the camera's frames are {w}×{h} px",
                        got.0, got.1
                    ),
                ));
            }
            Ok((imaging::mask_png(&imaging::mask_of(&d.image)), None))
        }
    })
    .await
    .map_err(anyhow::Error::from)??;
    let sha = hex(&Sha256::digest(&png));
    let fresh = !state.blobs.contains(&sha);
    let (blobs, bytes) = (state.blobs.clone(), png.clone());
    tokio::task::spawn_blocking(move || blobs.put(&bytes))
        .await
        .map_err(anyhow::Error::from)?
        .map_err(anyhow::Error::from)?;
    let stored = async {
        let mut tx = state.db.begin_write().await?;
        store::images::insert_blob(&mut tx, &sha, png.len() as i64, "image/png").await?;
        let replaced = store::frames::upsert_mask(
            &mut tx,
            camera_id,
            &wing,
            frame,
            &sha,
            auth.user.user_id,
            polygon_json.as_deref(),
        )
        .await?;
        tx.commit().await?;
        Ok::<_, sqlx::Error>(replaced)
    }
    .await;
    let replaced = match stored {
        Ok(r) => r,
        Err(e) => {
            if fresh {
                NewBlobs(vec![sha]).undo(&state.blobs);
            }
            return Err(e.into());
        }
    };
    let row = store::frames::get_mask(state.db.read(), camera_id, frame, &wing)
        .await?
        .ok_or_else(|| ApiError::NotFound("mask".into()))?;
    let dto = MaskDto::from(row);
    Ok(if replaced {
        Json(dto).into_response()
    } else {
        super::created(dto.url.clone(), None, dto)
    })
}

/// One expert mask as a PNG (0 background, 255 wing), with a strong ETag; revalidate
/// (`no-cache`), since a mask can be replaced.
#[utoipa::path(get, path = "/cameras/{camera_id}/frames/{frame}/masks/{wing}", tag = "frames",
    params(("camera_id" = i64, Path, description = "The camera's id"),
           ("frame" = i64, Path, description = "0-based frame index"),
           ("wing" = String, Path, description = "A wing template's name"),
           ("If-None-Match" = Option<String>, Header, description = "An ETag the client has")),
    responses(
        (status = 200, description = "The mask", content((Binary = "image/png")),
         headers(("ETag" = String, description = "The PNG's SHA-256"))),
        (status = 304, description = "The client's copy is current"),
        (status = 404, description = "No such mask", body = super::error::Problem),
    ))]
async fn masks_get(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath((camera_id, frame, wing)): AppPath<(i64, i64, String)>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let m = store::frames::get_mask(state.db.read(), camera_id, frame, &wing)
        .await?
        .ok_or_else(|| {
            ApiError::NotFound(format!(
                "camera {camera_id} has no mask of {wing} at frame {frame}"
            ))
        })?;
    blob_response(&state, &m.sha256, "image/png", "no-cache", &headers).await
}

/// Lists a trial's expert masks (by wing, camera, frame).
#[utoipa::path(get, path = "/trials/{trial_id}/masks", tag = "frames",
    params(("trial_id" = i64, Path, description = "The trial's id"), PageQuery),
    responses(
        (status = 200, description = "A page of masks", body = Paginated<MaskDto>),
        (status = 404, description = "No such trial", body = super::error::Problem),
    ))]
async fn masks_list(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(trial_id): AppPath<i64>,
    AppQuery(page): AppQuery<PageQuery>,
    OriginalUri(uri): OriginalUri,
) -> ApiResult<Json<Paginated<MaskDto>>> {
    if store::trials::get(state.db.read(), trial_id)
        .await?
        .is_none()
    {
        return Err(ApiError::not_found("trial", trial_id));
    }
    let mut conn = state.db.read().acquire().await?;
    let (rows, count) = store::frames::list_masks(&mut conn, trial_id, page.window()?).await?;
    let results = rows.into_iter().map(MaskDto::from).collect();
    Ok(Json(Paginated::new(results, count, &page, &uri)?))
}
