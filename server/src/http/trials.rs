//! Trials: filmed flights with their frame rate, frame count and image convention. Everyone
//! reads; admins create, change and delete.

use axum::Json;
use axum::extract::{OriginalUri, State};
use axum::http::StatusCode;
use axum::response::Response;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::dto::{
    Checks, ImageConvention, PageQuery, Paginated, TrialCreate, TrialDto, TrialFilter, TrialPatch,
    UpAxis,
};
use super::error::{ApiError, ApiResult};
use super::extract::{AdminRole, AppJson, AppPath, AppQuery, Auth, IfMatch};
use super::{AppState, created, with_etag};
use crate::bounds::MAX_FRAME_COUNT;
use crate::store;

/// The routes of this module.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(trials_list, trials_create))
        .routes(routes!(trials_get, trials_update, trials_delete))
}

/// Lists trials, optionally of one study.
#[utoipa::path(get, path = "/trials", tag = "trials", params(PageQuery, TrialFilter),
    responses((status = 200, description = "A page of trials", body = Paginated<TrialDto>)))]
async fn trials_list(
    State(state): State<AppState>,
    _auth: Auth,
    AppQuery(page): AppQuery<PageQuery>,
    AppQuery(filter): AppQuery<TrialFilter>,
    OriginalUri(uri): OriginalUri,
) -> ApiResult<Json<Paginated<TrialDto>>> {
    let (rows, count) =
        store::trials::list(state.db.read(), filter.study_id, page.window()?).await?;
    let results = rows
        .into_iter()
        .map(TrialDto::try_from)
        .collect::<ApiResult<_>>()?;
    Ok(Json(Paginated::new(results, count, &page, &uri)?))
}

/// Checks the fields a trial shares between create and update.
fn check_trial(checks: &mut Checks, t: &store::trials::Trial) {
    checks
        .name("name", &t.name, 200)
        .require(
            t.species.chars().count() <= 200,
            "species",
            "at most 200 characters",
        )
        .require(
            t.frame_rate_hz.is_finite() && t.frame_rate_hz > 0.0,
            "frame_rate_hz",
            "must be a finite number of frames per second above 0",
        )
        .require(
            (0..=MAX_FRAME_COUNT).contains(&t.frame_count),
            "frame_count",
            format!("must be 0 to {MAX_FRAME_COUNT}"),
        )
        .require(
            t.notes.chars().count() <= 10_000,
            "notes",
            "at most 10000 characters",
        );
}

/// Creates a trial in a study (admins).
#[utoipa::path(post, path = "/trials", tag = "trials", request_body = TrialCreate,
    responses(
        (status = 201, description = "Created", body = TrialDto,
         headers(("Location" = String, description = "The new trial's URL"),
                 ("ETag" = String, description = "The trial's version"))),
        (status = 409, description = "The study has a trial of that name", body = super::error::Problem),
    ))]
async fn trials_create(
    State(state): State<AppState>,
    auth: Auth<AdminRole>,
    AppJson(req): AppJson<TrialCreate>,
) -> ApiResult<Response> {
    let (image_origin, first_pixel) = req
        .image_convention
        .unwrap_or(ImageConvention::UpperLeft0)
        .columns();
    let trial = store::trials::Trial {
        trial_id: 0,
        study_id: req.study_id,
        name: req.name,
        species: req.species,
        frame_rate_hz: req.frame_rate_hz,
        frame_count: req.frame_count,
        image_origin: image_origin.into(),
        first_pixel,
        up_axis: req.up_axis.unwrap_or(UpAxis::PlusZ).as_str().into(),
        notes: req.notes,
        created_by: Some(auth.user.user_id),
        version: 1,
        created_at: 0,
        updated_at: 0,
    };
    let mut checks = Checks::default();
    check_trial(&mut checks, &trial);
    checks.finish()?;
    let mut tx = state.db.begin_write().await?;
    if store::studies::get(&mut *tx, trial.study_id)
        .await?
        .is_none()
    {
        return Err(ApiError::invalid(
            "study_id",
            format!("study {} does not exist", trial.study_id),
        ));
    }
    let id = store::trials::insert(&mut tx, &trial).await?;
    let trial = store::trials::get(&mut *tx, id)
        .await?
        .ok_or_else(|| ApiError::not_found("trial", id))?;
    tx.commit().await?;
    let version = trial.version;
    Ok(created(
        format!("/api/v1/trials/{id}"),
        Some(version),
        TrialDto::try_from(trial)?,
    ))
}

/// One trial.
#[utoipa::path(get, path = "/trials/{trial_id}", tag = "trials",
    params(("trial_id" = i64, Path, description = "The trial's id")),
    responses(
        (status = 200, description = "The trial", body = TrialDto,
         headers(("ETag" = String, description = "The trial's version"))),
        (status = 404, description = "No such trial", body = super::error::Problem),
    ))]
async fn trials_get(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(trial_id): AppPath<i64>,
) -> ApiResult<Response> {
    let trial = store::trials::get(state.db.read(), trial_id)
        .await?
        .ok_or_else(|| ApiError::not_found("trial", trial_id))?;
    let version = trial.version;
    Ok(with_etag(version, TrialDto::try_from(trial)?))
}

/// Changes a trial (admins).
#[utoipa::path(patch, path = "/trials/{trial_id}", tag = "trials",
    params(("trial_id" = i64, Path, description = "The trial's id"),
           ("If-Match" = Option<String>, Header, description = "The ETag last read; 412 if stale")),
    request_body = TrialPatch,
    responses(
        (status = 200, description = "Changed", body = TrialDto,
         headers(("ETag" = String, description = "The trial's new version"))),
        (status = 404, description = "No such trial", body = super::error::Problem),
        (status = 409, description = "The study has a trial of that name, or `frame_count` is \
         below a frame the trial's clicks, frames or masks use", body = super::error::Problem),
        (status = 412, description = "If-Match is stale", body = super::error::Problem),
    ))]
async fn trials_update(
    State(state): State<AppState>,
    _auth: Auth<AdminRole>,
    AppPath(trial_id): AppPath<i64>,
    if_match: IfMatch,
    AppJson(req): AppJson<TrialPatch>,
) -> ApiResult<Response> {
    let mut tx = state.db.begin_write().await?;
    let mut t = store::trials::get(&mut *tx, trial_id)
        .await?
        .ok_or_else(|| ApiError::not_found("trial", trial_id))?;
    if_match.check(t.version)?;
    t.name = req.name.unwrap_or(t.name);
    t.species = req.species.unwrap_or(t.species);
    t.frame_rate_hz = req.frame_rate_hz.unwrap_or(t.frame_rate_hz);
    t.frame_count = req.frame_count.unwrap_or(t.frame_count);
    t.notes = req.notes.unwrap_or(t.notes);
    if let Some(c) = req.image_convention {
        let (origin, first) = c.columns();
        t.image_origin = origin.into();
        t.first_pixel = first;
    }
    if let Some(up) = req.up_axis {
        t.up_axis = up.as_str().into();
    }
    let mut checks = Checks::default();
    check_trial(&mut checks, &t);
    checks.finish()?;
    // A declared count must cover every frame the trial's clicks, frames and masks use.
    if req.frame_count.is_some()
        && t.frame_count > 0
        && let Some(last) = store::trials::last_frame_used(&mut tx, trial_id).await?
        && last >= t.frame_count
    {
        return Err(ApiError::Conflict(format!(
            "frame_count {} would orphan data: the trial's clicks, frames or masks use frame \
             {last}; delete them first or declare at least {}",
            t.frame_count,
            last + 1
        )));
    }
    store::trials::update(&mut tx, &t).await?;
    let t = store::trials::get(&mut *tx, trial_id)
        .await?
        .ok_or_else(|| ApiError::not_found("trial", trial_id))?;
    tx.commit().await?;
    let version = t.version;
    Ok(with_etag(version, TrialDto::try_from(t)?))
}

/// Deletes a trial with nothing attached (admins); 409 names what is still attached
/// (cameras, calibrations, digitizations, wing templates).
#[utoipa::path(delete, path = "/trials/{trial_id}", tag = "trials",
    params(("trial_id" = i64, Path, description = "The trial's id"),
           ("If-Match" = Option<String>, Header, description = "The ETag last read; 412 if stale")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such trial", body = super::error::Problem),
        (status = 409, description = "The trial still has data attached", body = super::error::Problem),
        (status = 412, description = "If-Match is stale", body = super::error::Problem),
    ))]
async fn trials_delete(
    State(state): State<AppState>,
    _auth: Auth<AdminRole>,
    AppPath(trial_id): AppPath<i64>,
    if_match: IfMatch,
) -> ApiResult<StatusCode> {
    let mut tx = state.db.begin_write().await?;
    let trial = store::trials::get(&mut *tx, trial_id)
        .await?
        .ok_or_else(|| ApiError::not_found("trial", trial_id))?;
    if_match.check(trial.version)?;
    let attached = store::trials::dependents(&mut tx, trial_id).await?;
    if !attached.is_empty() {
        let what: Vec<String> = attached
            .iter()
            .map(|(k, n)| format!("{n} {k}(s)"))
            .collect();
        return Err(ApiError::Conflict(format!(
            "trial {trial_id} still has {}; delete them first",
            what.join(", ")
        )));
    }
    store::trials::delete(&mut tx, trial_id).await?;
    tx.commit().await?;
    Ok(StatusCode::NO_CONTENT)
}
