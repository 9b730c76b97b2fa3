//! Cameras of a trial. Everyone reads; admins create, change and delete.

use axum::Json;
use axum::extract::{OriginalUri, State};
use axum::http::StatusCode;
use axum::response::Response;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::dto::{
    CameraCreate, CameraDto, CameraPatch, Checks, MAX_IMAGE_SIDE, PageQuery, Paginated,
};
use super::error::{ApiError, ApiResult};
use super::extract::{AdminRole, AppJson, AppPath, AppQuery, Auth, IfMatch};
use super::{AppState, created, with_etag};
use crate::store;

/// The routes of this module.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(cameras_list, cameras_create))
        .routes(routes!(cameras_get, cameras_update, cameras_delete))
}

/// Checks a camera's fields.
fn check_camera(c: &store::cameras::Camera) -> ApiResult<()> {
    let side = format!("must be 1 to {MAX_IMAGE_SIDE} px");
    Checks::default()
        .name("name", &c.name, 100)
        .require(
            (1..=MAX_IMAGE_SIDE).contains(&c.width_px),
            "width_px",
            side.clone(),
        )
        .require(
            (1..=MAX_IMAGE_SIDE).contains(&c.height_px),
            "height_px",
            side,
        )
        .finish()
}

/// Lists the cameras of a trial.
#[utoipa::path(get, path = "/trials/{trial_id}/cameras", tag = "cameras",
    params(("trial_id" = i64, Path, description = "The trial's id"), PageQuery),
    responses(
        (status = 200, description = "A page of cameras", body = Paginated<CameraDto>),
        (status = 404, description = "No such trial", body = super::error::Problem),
    ))]
async fn cameras_list(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(trial_id): AppPath<i64>,
    AppQuery(page): AppQuery<PageQuery>,
    OriginalUri(uri): OriginalUri,
) -> ApiResult<Json<Paginated<CameraDto>>> {
    if store::trials::get(state.db.read(), trial_id)
        .await?
        .is_none()
    {
        return Err(ApiError::not_found("trial", trial_id));
    }
    let (rows, count) = store::cameras::list(state.db.read(), trial_id, page.window()?).await?;
    let results = rows.into_iter().map(CameraDto::from).collect();
    Ok(Json(Paginated::new(results, count, &page, &uri)?))
}

/// Adds a camera to a trial (admins).
#[utoipa::path(post, path = "/trials/{trial_id}/cameras", tag = "cameras",
    params(("trial_id" = i64, Path, description = "The trial's id")),
    request_body = CameraCreate,
    responses(
        (status = 201, description = "Created", body = CameraDto,
         headers(("Location" = String, description = "The new camera's URL"),
                 ("ETag" = String, description = "The camera's version"))),
        (status = 404, description = "No such trial", body = super::error::Problem),
        (status = 409, description = "The trial has a camera of that name", body = super::error::Problem),
    ))]
async fn cameras_create(
    State(state): State<AppState>,
    _auth: Auth<AdminRole>,
    AppPath(trial_id): AppPath<i64>,
    AppJson(req): AppJson<CameraCreate>,
) -> ApiResult<Response> {
    check_camera(&store::cameras::Camera {
        camera_id: 0,
        trial_id,
        name: req.name.clone(),
        width_px: req.width_px,
        height_px: req.height_px,
        version: 1,
        created_at: 0,
        updated_at: 0,
    })?;
    let mut tx = state.db.begin_write().await?;
    if store::trials::get(&mut *tx, trial_id).await?.is_none() {
        return Err(ApiError::not_found("trial", trial_id));
    }
    let id =
        store::cameras::insert(&mut tx, trial_id, &req.name, req.width_px, req.height_px).await?;
    let camera = store::cameras::get(&mut *tx, id)
        .await?
        .ok_or_else(|| ApiError::not_found("camera", id))?;
    tx.commit().await?;
    let version = camera.version;
    Ok(created(
        format!("/api/v1/cameras/{id}"),
        Some(version),
        CameraDto::from(camera),
    ))
}

/// One camera.
#[utoipa::path(get, path = "/cameras/{camera_id}", tag = "cameras",
    params(("camera_id" = i64, Path, description = "The camera's id")),
    responses(
        (status = 200, description = "The camera", body = CameraDto,
         headers(("ETag" = String, description = "The camera's version"))),
        (status = 404, description = "No such camera", body = super::error::Problem),
    ))]
async fn cameras_get(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(camera_id): AppPath<i64>,
) -> ApiResult<Response> {
    let camera = store::cameras::get(state.db.read(), camera_id)
        .await?
        .ok_or_else(|| ApiError::not_found("camera", camera_id))?;
    Ok(with_etag(camera.version, CameraDto::from(camera)))
}

/// Changes a camera (admins).
#[utoipa::path(patch, path = "/cameras/{camera_id}", tag = "cameras",
    params(("camera_id" = i64, Path, description = "The camera's id"),
           ("If-Match" = Option<String>, Header, description = "The ETag last read; 412 if stale")),
    request_body = CameraPatch,
    responses(
        (status = 200, description = "Changed", body = CameraDto,
         headers(("ETag" = String, description = "The camera's new version"))),
        (status = 404, description = "No such camera", body = super::error::Problem),
        (status = 409, description = "The trial has a camera of that name", body = super::error::Problem),
        (status = 412, description = "If-Match is stale", body = super::error::Problem),
    ))]
async fn cameras_update(
    State(state): State<AppState>,
    _auth: Auth<AdminRole>,
    AppPath(camera_id): AppPath<i64>,
    if_match: IfMatch,
    AppJson(req): AppJson<CameraPatch>,
) -> ApiResult<Response> {
    let mut tx = state.db.begin_write().await?;
    let mut c = store::cameras::get(&mut *tx, camera_id)
        .await?
        .ok_or_else(|| ApiError::not_found("camera", camera_id))?;
    if_match.check(c.version)?;
    c.name = req.name.unwrap_or(c.name);
    c.width_px = req.width_px.unwrap_or(c.width_px);
    c.height_px = req.height_px.unwrap_or(c.height_px);
    check_camera(&c)?;
    store::cameras::update(&mut tx, &c).await?;
    let c = store::cameras::get(&mut *tx, camera_id)
        .await?
        .ok_or_else(|| ApiError::not_found("camera", camera_id))?;
    tx.commit().await?;
    Ok(with_etag(c.version, CameraDto::from(c)))
}

/// Deletes a camera (admins).
#[utoipa::path(delete, path = "/cameras/{camera_id}", tag = "cameras",
    params(("camera_id" = i64, Path, description = "The camera's id"),
           ("If-Match" = Option<String>, Header, description = "The ETag last read; 412 if stale")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such camera", body = super::error::Problem),
        (status = 409, description = "Other data refers to the camera", body = super::error::Problem),
        (status = 412, description = "If-Match is stale", body = super::error::Problem),
    ))]
async fn cameras_delete(
    State(state): State<AppState>,
    _auth: Auth<AdminRole>,
    AppPath(camera_id): AppPath<i64>,
    if_match: IfMatch,
) -> ApiResult<StatusCode> {
    let mut tx = state.db.begin_write().await?;
    let camera = store::cameras::get(&mut *tx, camera_id)
        .await?
        .ok_or_else(|| ApiError::not_found("camera", camera_id))?;
    if_match.check(camera.version)?;
    let calibrations = store::calibrations::count_for_camera(&mut tx, camera_id).await?;
    let frames = store::images::frame_count(&mut *tx, camera_id).await?;
    let masks = store::images::mask_count(&mut *tx, camera_id).await?;
    let recording = i64::from(store::recordings::get(&mut *tx, camera_id).await?.is_some());
    if calibrations + frames + masks + recording > 0 {
        return Err(ApiError::Conflict(format!(
            "camera {camera_id} is used by {calibrations} calibration(s), {frames} frame(s), \
             {masks} mask(s) and {recording} recording(s); delete those first"
        )));
    }
    store::cameras::delete(&mut tx, camera_id).await?;
    tx.commit().await?;
    Ok(StatusCode::NO_CONTENT)
}
