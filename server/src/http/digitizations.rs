//! Digitizations: one operator's clicks on a trial. Imported from DLTdv / Argus point files
//! (here), written click by click by the browser digitizer (later), exported as DLTdv 8 CSV or
//! DLTdv's sparse TSV (`digitizations/xypts`).

use axum::Json;
use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, OriginalUri, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::Response;
use nodus_recon as recon;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::dto::{
    DigitizationCreate, DigitizationDto, DigitizationImportQuery, DigitizationPatch, EventDto,
    EventsQuery, ImageConvention, PageQuery, Paginated, PointDto, PointsPage, PointsPatch,
    PointsPatched, PointsQuery, timestamp,
};
use super::error::{ApiError, ApiResult};
use super::extract::{
    AdminRole, AppJson, AppPath, AppQuery, Auth, CurrentUser, IfMatch, OperatorRole,
};
use super::{AppState, created, trial_page, with_etag};
use crate::auth::Role;
use crate::domain::digitizing;
use crate::store;

mod xypts;
use xypts::{check_imported, parse_ids, parse_points};

/// Largest point file accepted by the import route: a 10 000-frame, 3-camera recording of
/// 64 markers in DLTdv's `%.6f` CSV is about 50 MB.
pub const IMPORT_LIMIT_BYTES: usize = 128 * 1024 * 1024;

/// The routes of this module.
pub fn router() -> OpenApiRouter<AppState> {
    // The import route alone takes large bodies: its own router carries the raised limit.
    let import = OpenApiRouter::new()
        .routes(routes!(digitizations_import))
        .layer(DefaultBodyLimit::max(IMPORT_LIMIT_BYTES));
    OpenApiRouter::new()
        .routes(routes!(digitizations_list, digitizations_create))
        .merge(import)
        .routes(routes!(
            digitizations_get,
            digitizations_update,
            digitizations_delete
        ))
        .routes(routes!(digitizations_points, digitizations_points_patch))
        .routes(routes!(digitizations_events))
        .routes(routes!(xypts::digitizations_xypts))
        .routes(routes!(xypts::digitizations_xypts_tsv))
}

/// Lists a trial's digitizations.
#[utoipa::path(get, path = "/trials/{trial_id}/digitizations", tag = "digitizations",
    params(("trial_id" = i64, Path, description = "The trial's id"), PageQuery),
    responses(
        (status = 200, description = "A page of digitizations", body = Paginated<DigitizationDto>),
        (status = 404, description = "No such trial", body = super::error::Problem),
    ))]
async fn digitizations_list(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(trial_id): AppPath<i64>,
    AppQuery(page): AppQuery<PageQuery>,
    OriginalUri(uri): OriginalUri,
) -> ApiResult<Json<Paginated<DigitizationDto>>> {
    let db = state.db.read();
    let rows = |w| async move { Ok(store::digitizations::list(db, trial_id, w).await?) };
    let dto = |r| std::future::ready(Ok(DigitizationDto::from(r)));
    trial_page(&state, trial_id, &page, &uri, rows, dto).await
}

/// Imports a DLTdv (≤ 8.3 or ≥ 8.4) or Argus `xypts` file, flat CSV or sparse TSV, as one
/// operator's digitization. The body is the file itself; `cameras` maps its camera columns
/// to the trial's cameras; clicks are converted from `convention` to the trial's.
#[utoipa::path(post, path = "/trials/{trial_id}/digitizations/import", tag = "digitizations",
    params(("trial_id" = i64, Path, description = "The trial's id"), DigitizationImportQuery),
    request_body(content = String, content_type = "text/csv",
                 description = "The xypts file (CSV, or DLTdv/Argus sparse TSV)"),
    responses(
        (status = 201, description = "Imported", body = DigitizationDto,
         headers(("Location" = String, description = "The new digitization's URL"),
                 ("ETag" = String, description = "The digitization's version"))),
        (status = 404, description = "No such trial", body = super::error::Problem),
        (status = 409, description = "The operator already has a digitization of this trial",
         body = super::error::Problem),
    ))]
async fn digitizations_import(
    State(state): State<AppState>,
    auth: Auth<OperatorRole>,
    AppPath(trial_id): AppPath<i64>,
    AppQuery(q): AppQuery<DigitizationImportQuery>,
    headers: HeaderMap,
    body: Bytes,
) -> ApiResult<Response> {
    let text = text_body(&headers, &body)?;
    let operator_id = acting_for(&auth.user, q.operator_id)?;
    let camera_ids = parse_ids(&q.cameras)?;
    let trial = store::trials::get(state.db.read(), trial_id)
        .await?
        .ok_or_else(|| ApiError::not_found("trial", trial_id))?;
    let trial_convention = ImageConvention::of_trial(&trial)?;
    let sizes = digitizing::camera_sizes(&state.db, trial_id, &camera_ids).await?;
    let points = parse_points(text, camera_ids.len())?;
    digitizing::check_operator(&state.db, operator_id).await?;
    let convention = q.convention.unwrap_or(ImageConvention::UpperLeft1);
    let from: recon::camera::ImageConvention = convention.into();
    let to: recon::camera::ImageConvention = trial_convention.into();
    let heights: Vec<f64> = sizes.iter().map(|s| s.1 as f64).collect();
    let convert = |k: usize, uv| from.convert_point(to, heights[k], &uv);
    check_imported(&points, &trial, &sizes, convert)?;
    let file = digitizing::Import {
        trial_id,
        operator_id,
        actor_id: auth.user.user_id,
        points: &points,
        camera_ids: &camera_ids,
        convention,
    };
    let row = digitizing::import(&state.db, file, convert).await?;
    Ok(created(
        format!("/api/v1/digitizations/{}", row.digitization_id),
        Some(row.version),
        DigitizationDto::from(row),
    ))
}

/// The body of an import as text: 415 unless its `Content-Type` is `text/…`, 422 on `body`
/// unless it is UTF-8.
fn text_body<'a>(headers: &HeaderMap, body: &'a Bytes) -> ApiResult<&'a str> {
    let is_text = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("text/"));
    if !is_text {
        return Err(ApiError::UnsupportedMediaType(
            "send the point file with Content-Type: text/csv".into(),
        ));
    }
    std::str::from_utf8(body).map_err(|e| ApiError::invalid("body", format!("not UTF-8 text: {e}")))
}

/// The operator an import is for: `requested`, or the caller; only admins import for others.
fn acting_for(user: &CurrentUser, requested: Option<i64>) -> ApiResult<i64> {
    let operator_id = requested.unwrap_or(user.user_id);
    if operator_id != user.user_id && user.role < Role::Admin {
        return Err(ApiError::Forbidden(
            "only admins import for other operators".into(),
        ));
    }
    Ok(operator_id)
}

/// One digitization.
#[utoipa::path(get, path = "/digitizations/{digitization_id}", tag = "digitizations",
    params(("digitization_id" = i64, Path, description = "The digitization's id")),
    responses(
        (status = 200, description = "The digitization", body = DigitizationDto,
         headers(("ETag" = String, description = "The digitization's version"))),
        (status = 404, description = "No such digitization", body = super::error::Problem),
    ))]
async fn digitizations_get(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(digitization_id): AppPath<i64>,
) -> ApiResult<Response> {
    let d = store::digitizations::get(state.db.read(), digitization_id)
        .await?
        .ok_or_else(|| ApiError::not_found("digitization", digitization_id))?;
    Ok(with_etag(d.version, DigitizationDto::from(d)))
}

/// Deletes a digitization and its clicks (admins).
#[utoipa::path(delete, path = "/digitizations/{digitization_id}", tag = "digitizations",
    params(("digitization_id" = i64, Path, description = "The digitization's id"),
           ("If-Match" = Option<String>, Header, description = "The ETag last read; 412 if stale")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such digitization", body = super::error::Problem),
        (status = 412, description = "If-Match is stale", body = super::error::Problem),
    ))]
async fn digitizations_delete(
    State(state): State<AppState>,
    _auth: Auth<AdminRole>,
    AppPath(digitization_id): AppPath<i64>,
    if_match: IfMatch,
) -> ApiResult<StatusCode> {
    let mut tx = state.db.begin_write().await?;
    let d = store::digitizations::get(&mut *tx, digitization_id)
        .await?
        .ok_or_else(|| ApiError::not_found("digitization", digitization_id))?;
    if_match.check(d.version)?;
    store::digitizations::delete(&mut tx, digitization_id).await?;
    tx.commit().await?;
    Ok(StatusCode::NO_CONTENT)
}

/// The digitization, if the caller may write to it: its operator, or an admin.
async fn writable(
    state: &AppState,
    user: &CurrentUser,
    digitization_id: i64,
) -> ApiResult<store::digitizations::Digitization> {
    let d = digitizing::get(state.db.read(), digitization_id).await?;
    if d.operator_id != user.user_id && user.role < Role::Admin {
        return Err(ApiError::Forbidden(format!(
            "digitization {digitization_id} belongs to user {}; operators write only their own",
            d.operator_id
        )));
    }
    Ok(d)
}

/// Starts a digitization: an operator's own, or (admins) an assignment for an operator.
#[utoipa::path(post, path = "/trials/{trial_id}/digitizations", tag = "digitizations",
    params(("trial_id" = i64, Path, description = "The trial's id")),
    request_body = DigitizationCreate,
    responses(
        (status = 201, description = "Created, empty", body = DigitizationDto,
         headers(("Location" = String, description = "The new digitization's URL"),
                 ("ETag" = String, description = "The digitization's version"))),
        (status = 404, description = "No such trial", body = super::error::Problem),
        (status = 409, description = "The operator already has a digitization of this trial",
         body = super::error::Problem),
    ))]
async fn digitizations_create(
    State(state): State<AppState>,
    auth: Auth<OperatorRole>,
    AppPath(trial_id): AppPath<i64>,
    AppJson(req): AppJson<DigitizationCreate>,
) -> ApiResult<Response> {
    let operator_id = req.operator_id.unwrap_or(auth.user.user_id);
    let is_admin = auth.user.role == Role::Admin;
    if (operator_id != auth.user.user_id || req.blind) && !is_admin {
        return Err(ApiError::Forbidden(
            "only admins assign digitizations to others or set blind mode".into(),
        ));
    }
    let d = digitizing::create(&state.db, trial_id, operator_id, req.blind).await?;
    Ok(created(
        format!("/api/v1/digitizations/{}", d.digitization_id),
        Some(d.version),
        DigitizationDto::from(d),
    ))
}

/// Changes a digitization's state (its operator, forward only; admins also reopen) or blind
/// flag (admins).
#[utoipa::path(patch, path = "/digitizations/{digitization_id}", tag = "digitizations",
    params(("digitization_id" = i64, Path, description = "The digitization's id"),
           ("If-Match" = Option<String>, Header, description = "The ETag last read; 412 if stale")),
    request_body = DigitizationPatch,
    responses(
        (status = 200, description = "Changed", body = DigitizationDto,
         headers(("ETag" = String, description = "The digitization's new version"))),
        (status = 404, description = "No such digitization", body = super::error::Problem),
        (status = 409, description = "Not a transition you may make", body = super::error::Problem),
        (status = 412, description = "If-Match is stale", body = super::error::Problem),
    ))]
async fn digitizations_update(
    State(state): State<AppState>,
    auth: Auth<OperatorRole>,
    AppPath(digitization_id): AppPath<i64>,
    if_match: IfMatch,
    AppJson(req): AppJson<DigitizationPatch>,
) -> ApiResult<Response> {
    writable(&state, &auth.user, digitization_id).await?;
    let is_admin = auth.user.role == Role::Admin;
    if req.blind.is_some() && !is_admin {
        return Err(ApiError::Forbidden("only admins set blind mode".into()));
    }
    let change = digitizing::Change {
        state: req.state,
        blind: req.blind,
        may_reopen: is_admin,
    };
    let d = digitizing::change(
        &state.db,
        digitization_id,
        &if_match,
        auth.user.user_id,
        change,
    )
    .await?;
    Ok(with_etag(d.version, DigitizationDto::from(d)))
}

/// Reads clicks, optionally of a frame range and one camera, ordered by frame, marker and
/// camera.
#[utoipa::path(get, path = "/digitizations/{digitization_id}/points", tag = "digitizations",
    params(("digitization_id" = i64, Path, description = "The digitization's id"), PointsQuery),
    responses(
        (status = 200, description = "The clicks", body = PointsPage,
         headers(("ETag" = String, description = "The digitization's version"))),
        (status = 404, description = "No such digitization", body = super::error::Problem),
    ))]
async fn digitizations_points(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(digitization_id): AppPath<i64>,
    AppQuery(q): AppQuery<PointsQuery>,
) -> ApiResult<Response> {
    let d = store::digitizations::get(state.db.read(), digitization_id)
        .await?
        .ok_or_else(|| ApiError::not_found("digitization", digitization_id))?;
    let points = store::digitizations::points_in(
        state.db.read(),
        digitization_id,
        q.frame_from.unwrap_or(0),
        q.frame_to.unwrap_or(i64::MAX),
        q.camera_id,
    )
    .await?
    .into_iter()
    .map(|p| PointDto {
        marker: p.marker,
        camera_id: p.camera_id,
        frame: p.frame,
        u: p.u,
        v: p.v,
    })
    .collect();
    Ok(with_etag(d.version, PointsPage { points }))
}

/// Writes a batch of clicks (the browser's autosave): deletes, then upserts, in one
/// transaction, logged as one event. Send `If-Match` with the version last read: a batch made
/// against a stale version is refused with 412 rather than overwriting newer work. A `new`
/// digitization becomes `in_progress`; a `completed` one must be reopened first.
#[utoipa::path(patch, path = "/digitizations/{digitization_id}/points", tag = "digitizations",
    params(("digitization_id" = i64, Path, description = "The digitization's id"),
           ("If-Match" = Option<String>, Header, description = "The ETag last read; 412 if stale")),
    request_body = PointsPatch,
    responses(
        (status = 200, description = "Written", body = PointsPatched,
         headers(("ETag" = String, description = "The digitization's new version"))),
        (status = 404, description = "No such digitization", body = super::error::Problem),
        (status = 409, description = "The digitization is completed", body = super::error::Problem),
        (status = 412, description = "If-Match is stale", body = super::error::Problem),
    ))]
async fn digitizations_points_patch(
    State(state): State<AppState>,
    auth: Auth<OperatorRole>,
    AppPath(digitization_id): AppPath<i64>,
    if_match: IfMatch,
    AppJson(req): AppJson<PointsPatch>,
) -> ApiResult<Response> {
    let d = writable(&state, &auth.user, digitization_id).await?;
    let batch = req.into();
    let w = digitizing::write_points(&state.db, &d, auth.user.user_id, &if_match, &batch).await?;
    let body = PointsPatched {
        version: w.version,
        upserted: w.upserted,
        deleted: w.deleted,
    };
    Ok(with_etag(w.version, body))
}

/// The digitization's append-only log of changes, oldest first.
#[utoipa::path(get, path = "/digitizations/{digitization_id}/events", tag = "digitizations",
    params(("digitization_id" = i64, Path, description = "The digitization's id"), EventsQuery, PageQuery),
    responses(
        (status = 200, description = "A page of log entries", body = Paginated<EventDto>),
        (status = 404, description = "No such digitization", body = super::error::Problem),
    ))]
async fn digitizations_events(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(digitization_id): AppPath<i64>,
    AppQuery(q): AppQuery<EventsQuery>,
    AppQuery(page): AppQuery<PageQuery>,
    OriginalUri(uri): OriginalUri,
) -> ApiResult<Json<Paginated<EventDto>>> {
    if store::digitizations::get(state.db.read(), digitization_id)
        .await?
        .is_none()
    {
        return Err(ApiError::not_found("digitization", digitization_id));
    }
    let (rows, count) = store::digitizations::events(
        state.db.read(),
        digitization_id,
        q.since_version.unwrap_or(0),
        page.window()?,
    )
    .await?;
    let results = rows
        .into_iter()
        .map(|e| {
            Ok(EventDto {
                id: e.digitization_event_id,
                actor_id: e.actor_id,
                at: timestamp(e.at),
                version: e.version,
                kind: e.kind,
                payload: serde_json::from_str(&e.payload_json).map_err(anyhow::Error::from)?,
            })
        })
        .collect::<ApiResult<_>>()?;
    Ok(Json(Paginated::new(results, count, &page, &uri)?))
}
