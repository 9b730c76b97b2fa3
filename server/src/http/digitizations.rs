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
    DigitizationCreate, DigitizationDto, DigitizationImportQuery, DigitizationPatch,
    DigitizationState, EventDto, EventsQuery, ImageConvention, PageQuery, Paginated, PointDto,
    PointsPage, PointsPatch, PointsPatched, PointsQuery, timestamp,
};
use super::error::{ApiError, ApiResult};
use super::extract::{
    AdminRole, AppJson, AppPath, AppQuery, Auth, CurrentUser, IfMatch, OperatorRole,
};
use super::{AppState, created, with_etag};
use crate::auth::Role;
use crate::{bounds, store};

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
    if store::trials::get(state.db.read(), trial_id)
        .await?
        .is_none()
    {
        return Err(ApiError::not_found("trial", trial_id));
    }
    let (rows, count) =
        store::digitizations::list(state.db.read(), trial_id, page.window()?).await?;
    let results = rows.into_iter().map(DigitizationDto::from).collect();
    Ok(Json(Paginated::new(results, count, &page, &uri)?))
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
    let is_text = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("text/"));
    if !is_text {
        return Err(ApiError::UnsupportedMediaType(
            "send the point file with Content-Type: text/csv".into(),
        ));
    }
    let text = std::str::from_utf8(&body)
        .map_err(|e| ApiError::invalid("body", format!("not UTF-8 text: {e}")))?;
    let operator_id = q.operator_id.unwrap_or(auth.user.user_id);
    if operator_id != auth.user.user_id && auth.user.role < Role::Admin {
        return Err(ApiError::Forbidden(
            "only admins import for other operators".into(),
        ));
    }
    let camera_ids = parse_ids(&q.cameras)?;
    let trial = store::trials::get(state.db.read(), trial_id)
        .await?
        .ok_or_else(|| ApiError::not_found("trial", trial_id))?;
    let trial_convention = ImageConvention::of_trial(&trial)?;
    let mut sizes = Vec::with_capacity(camera_ids.len());
    for id in &camera_ids {
        match store::cameras::get(state.db.read(), *id).await? {
            Some(c) if c.trial_id == trial_id => sizes.push((c.width_px, c.height_px)),
            _ => {
                return Err(ApiError::invalid(
                    "cameras",
                    format!("camera {id} is not a camera of trial {trial_id}"),
                ));
            }
        }
    }
    let points = parse_points(text, camera_ids.len())?;
    check_operator(&state, operator_id).await?;
    let from: recon::camera::ImageConvention =
        q.convention.unwrap_or(ImageConvention::UpperLeft1).into();
    let to: recon::camera::ImageConvention = trial_convention.into();
    let heights: Vec<f64> = sizes.iter().map(|s| s.1 as f64).collect();
    check_imported(&points, &trial, &sizes, |k, uv| {
        from.convert_point(to, heights[k], &uv)
    })?;
    let known = store::markers::list(state.db.read(), trial_id).await?;
    let added = points
        .names
        .iter()
        .filter(|n| !known.iter().any(|m| &m.name == *n))
        .count();
    if known.len() + added > bounds::MAX_MARKERS {
        return Err(ApiError::invalid(
            "body",
            format!(
                "the trial would have {} markers; at most {}",
                known.len() + added,
                bounds::MAX_MARKERS
            ),
        ));
    }

    let mut tx = state.db.begin_write().await?;
    if store::digitizations::of_operator(&mut *tx, trial_id, operator_id)
        .await?
        .is_some()
    {
        return Err(ApiError::Conflict(format!(
            "user {operator_id} already has a digitization of trial {trial_id}; delete it first"
        )));
    }
    let id =
        store::digitizations::insert(&mut tx, trial_id, operator_id, "completed", "import").await?;
    store::digitizations::insert_xypoints(&mut tx, trial_id, id, &points, &camera_ids, |k, uv| {
        from.convert_point(to, heights[k], &uv)
    })
    .await?;
    let payload = serde_json::json!({
        "file_frames": points.frames(), "markers": points.names, "cameras": camera_ids,
        "convention": q.convention.unwrap_or(ImageConvention::UpperLeft1),
    });
    store::digitizations::append_event(
        &mut tx,
        id,
        auth.user.user_id,
        1,
        "import",
        &payload.to_string(),
    )
    .await?;
    let row = store::digitizations::get(&mut *tx, id)
        .await?
        .ok_or_else(|| ApiError::not_found("digitization", id))?;
    tx.commit().await?;
    let version = row.version;
    Ok(created(
        format!("/api/v1/digitizations/{id}"),
        Some(version),
        DigitizationDto::from(row),
    ))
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

/// Most clicks one batch may upsert or delete.
const MAX_BATCH: usize = 10_000;

/// The digitization's operator `operator_id` exists and may digitize (not a viewer); 422 on
/// `operator_id` otherwise. Creation and import check the same way.
async fn check_operator(state: &AppState, operator_id: i64) -> ApiResult<()> {
    match store::users::get(state.db.read(), operator_id).await? {
        Some(u) if u.role != Role::Viewer.as_str() => Ok(()),
        Some(_) => Err(ApiError::invalid("operator_id", "viewers cannot digitize")),
        None => Err(ApiError::invalid(
            "operator_id",
            format!("user {operator_id} does not exist"),
        )),
    }
}

/// The digitization, if the caller may write to it: its operator, or an admin.
async fn writable(
    state: &AppState,
    user: &CurrentUser,
    digitization_id: i64,
) -> ApiResult<store::digitizations::Digitization> {
    let d = store::digitizations::get(state.db.read(), digitization_id)
        .await?
        .ok_or_else(|| ApiError::not_found("digitization", digitization_id))?;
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
    check_operator(&state, operator_id).await?;
    let mut tx = state.db.begin_write().await?;
    if store::trials::get(&mut *tx, trial_id).await?.is_none() {
        return Err(ApiError::not_found("trial", trial_id));
    }
    if store::digitizations::of_operator(&mut *tx, trial_id, operator_id)
        .await?
        .is_some()
    {
        return Err(ApiError::Conflict(format!(
            "user {operator_id} already has a digitization of trial {trial_id}"
        )));
    }
    let id = store::digitizations::insert(&mut tx, trial_id, operator_id, "new", "manual").await?;
    let mut d = store::digitizations::get(&mut *tx, id)
        .await?
        .ok_or_else(|| ApiError::not_found("digitization", id))?;
    if req.blind {
        d.version = store::digitizations::update(&mut tx, id, "new", true).await?;
        d.blind = true;
    }
    tx.commit().await?;
    let version = d.version;
    Ok(created(
        format!("/api/v1/digitizations/{id}"),
        Some(version),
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
    let mut tx = state.db.begin_write().await?;
    let d = store::digitizations::get(&mut *tx, digitization_id)
        .await?
        .ok_or_else(|| ApiError::not_found("digitization", digitization_id))?;
    if_match.check(d.version)?;
    let from = DigitizationState::parse(&d.state)
        .ok_or_else(|| anyhow::anyhow!("digitization {digitization_id} has state {:?}", d.state))?;
    let to = req.state.unwrap_or(from);
    let forward = (to as u8) >= (from as u8);
    if !forward && !is_admin {
        return Err(ApiError::Conflict(format!(
            "{} → {}: only admins reopen a digitization",
            from.as_str(),
            to.as_str()
        )));
    }
    let blind = req.blind.unwrap_or(d.blind);
    let version =
        store::digitizations::update(&mut tx, digitization_id, to.as_str(), blind).await?;
    let payload = serde_json::json!({"state": to.as_str(), "blind": blind});
    store::digitizations::append_event(
        &mut tx,
        digitization_id,
        auth.user.user_id,
        version,
        "state",
        &payload.to_string(),
    )
    .await?;
    let d = store::digitizations::get(&mut *tx, digitization_id)
        .await?
        .ok_or_else(|| ApiError::not_found("digitization", digitization_id))?;
    tx.commit().await?;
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
    if req.upserts.len() > MAX_BATCH || req.deletes.len() > MAX_BATCH {
        return Err(ApiError::invalid(
            "upserts",
            format!("at most {MAX_BATCH} clicks a batch"),
        ));
    }
    let cameras = store::cameras::list(state.db.read(), d.trial_id, store::Window::all())
        .await?
        .0;
    let trial = store::trials::get(state.db.read(), d.trial_id)
        .await?
        .ok_or_else(|| ApiError::not_found("trial", d.trial_id))?;
    let limit = bounds::frame_limit(&trial);
    for (i, p) in req.upserts.iter().enumerate() {
        let Some(cam) = cameras.iter().find(|c| c.camera_id == p.camera_id) else {
            return Err(ApiError::invalid(
                format!("upserts[{i}].camera_id"),
                format!(
                    "camera {} is not a camera of trial {}",
                    p.camera_id, d.trial_id
                ),
            ));
        };
        if !bounds::frame_ok(p.frame, limit) {
            return Err(ApiError::invalid(
                format!("upserts[{i}].frame"),
                format!(
                    "must be 0 to {} (trial {} has {limit} frames)",
                    limit - 1,
                    d.trial_id
                ),
            ));
        }
        for (field, x, size) in [("u", p.u, cam.width_px), ("v", p.v, cam.height_px)] {
            let range = bounds::coord_range(size);
            if !(x.is_finite() && range.contains(&x)) {
                return Err(ApiError::invalid(
                    format!("upserts[{i}].{field}"),
                    format!(
                        "must be a finite number of px from {} to {} (camera {} is {}×{} px)",
                        range.start(),
                        range.end(),
                        cam.name,
                        cam.width_px,
                        cam.height_px
                    ),
                ));
            }
        }
        if p.marker.trim().is_empty() || p.marker.chars().count() > 100 {
            return Err(ApiError::invalid(
                format!("upserts[{i}].marker"),
                "1 to 100 characters",
            ));
        }
    }
    let mut tx = state.db.begin_write().await?;
    let now = store::digitizations::get(&mut *tx, digitization_id)
        .await?
        .ok_or_else(|| ApiError::not_found("digitization", digitization_id))?;
    if_match.check(now.version)?;
    if now.state == DigitizationState::Completed.as_str() {
        return Err(ApiError::Conflict(format!(
            "digitization {digitization_id} is completed; an admin must reopen it first"
        )));
    }
    let markers = store::markers::list(&mut *tx, d.trial_id).await?;
    let mut new_names: Vec<&str> = req
        .upserts
        .iter()
        .map(|p| p.marker.as_str())
        .filter(|n| !markers.iter().any(|m| m.name == *n))
        .collect();
    new_names.sort_unstable();
    new_names.dedup();
    if markers.len() + new_names.len() > bounds::MAX_MARKERS {
        return Err(ApiError::invalid(
            "upserts",
            format!(
                "trial {} would have {} markers; at most {}",
                d.trial_id,
                markers.len() + new_names.len(),
                bounds::MAX_MARKERS
            ),
        ));
    }
    let mut deleted = 0;
    for k in &req.deletes {
        if let Some(m) = markers.iter().find(|m| m.name == k.marker) {
            store::digitizations::delete_point(
                &mut tx,
                digitization_id,
                m.marker_id,
                k.camera_id,
                k.frame,
            )
            .await?;
            deleted += 1;
        }
    }
    for p in &req.upserts {
        let marker_id = store::markers::ensure(&mut tx, d.trial_id, &p.marker).await?;
        store::digitizations::upsert_point(
            &mut tx,
            digitization_id,
            marker_id,
            p.camera_id,
            p.frame,
            p.u,
            p.v,
        )
        .await?;
    }
    let version = if now.state == DigitizationState::New.as_str() {
        store::digitizations::update(&mut tx, digitization_id, "in_progress", now.blind).await?
    } else {
        store::digitizations::touch(&mut tx, digitization_id).await?
    };
    let payload = serde_json::to_string(&req).map_err(anyhow::Error::from)?;
    store::digitizations::append_event(
        &mut tx,
        digitization_id,
        auth.user.user_id,
        version,
        "points",
        &payload,
    )
    .await?;
    tx.commit().await?;
    let body = PointsPatched {
        version,
        upserted: req.upserts.len(),
        deleted,
    };
    Ok(with_etag(version, body))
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
