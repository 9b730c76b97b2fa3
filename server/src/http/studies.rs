//! Studies: groups of trials. Everyone reads; admins create, change and delete.

use axum::Json;
use axum::extract::{OriginalUri, State};
use axum::http::StatusCode;
use axum::response::Response;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::dto::{Checks, PageQuery, Paginated, StudyCreate, StudyDto, StudyPatch};
use super::error::{ApiError, ApiResult};
use super::extract::{AdminRole, AppJson, AppPath, AppQuery, Auth, IfMatch};
use super::{AppState, created, with_etag};
use crate::store;

/// The routes of this module.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(studies_list, studies_create))
        .routes(routes!(studies_get, studies_update, studies_delete))
}

/// Lists studies.
#[utoipa::path(get, path = "/studies", tag = "studies", params(PageQuery),
    responses((status = 200, description = "A page of studies", body = Paginated<StudyDto>)))]
async fn studies_list(
    State(state): State<AppState>,
    _auth: Auth,
    AppQuery(page): AppQuery<PageQuery>,
    OriginalUri(uri): OriginalUri,
) -> ApiResult<Json<Paginated<StudyDto>>> {
    let (rows, count) = store::studies::list(state.db.read(), page.window()?).await?;
    let results = rows.into_iter().map(StudyDto::from).collect();
    Ok(Json(Paginated::new(results, count, &page, &uri)?))
}

/// Creates a study (admins).
#[utoipa::path(post, path = "/studies", tag = "studies", request_body = StudyCreate,
    responses(
        (status = 201, description = "Created", body = StudyDto,
         headers(("Location" = String, description = "The new study's URL"),
                 ("ETag" = String, description = "The study's version"))),
        (status = 409, description = "The name is taken", body = super::error::Problem),
    ))]
async fn studies_create(
    State(state): State<AppState>,
    auth: Auth<AdminRole>,
    AppJson(req): AppJson<StudyCreate>,
) -> ApiResult<Response> {
    Checks::default()
        .name("name", &req.name, 200)
        .require(
            req.description.chars().count() <= 10_000,
            "description",
            "at most 10000 characters",
        )
        .finish()?;
    let mut tx = state.db.begin_write().await?;
    let id =
        store::studies::insert(&mut tx, &req.name, &req.description, auth.user.user_id).await?;
    let study = store::studies::get(&mut *tx, id)
        .await?
        .ok_or_else(|| ApiError::not_found("study", id))?;
    tx.commit().await?;
    let version = study.version;
    Ok(created(
        format!("/api/v1/studies/{id}"),
        Some(version),
        StudyDto::from(study),
    ))
}

/// One study.
#[utoipa::path(get, path = "/studies/{study_id}", tag = "studies",
    params(("study_id" = i64, Path, description = "The study's id")),
    responses(
        (status = 200, description = "The study", body = StudyDto,
         headers(("ETag" = String, description = "The study's version"))),
        (status = 404, description = "No such study", body = super::error::Problem),
    ))]
async fn studies_get(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(study_id): AppPath<i64>,
) -> ApiResult<Response> {
    let study = store::studies::get(state.db.read(), study_id)
        .await?
        .ok_or_else(|| ApiError::not_found("study", study_id))?;
    Ok(with_etag(study.version, StudyDto::from(study)))
}

/// Changes a study (admins).
#[utoipa::path(patch, path = "/studies/{study_id}", tag = "studies",
    params(("study_id" = i64, Path, description = "The study's id"),
           ("If-Match" = Option<String>, Header, description = "The ETag last read; 412 if stale")),
    request_body = StudyPatch,
    responses(
        (status = 200, description = "Changed", body = StudyDto,
         headers(("ETag" = String, description = "The study's new version"))),
        (status = 404, description = "No such study", body = super::error::Problem),
        (status = 409, description = "The name is taken", body = super::error::Problem),
        (status = 412, description = "If-Match is stale", body = super::error::Problem),
    ))]
async fn studies_update(
    State(state): State<AppState>,
    _auth: Auth<AdminRole>,
    AppPath(study_id): AppPath<i64>,
    if_match: IfMatch,
    AppJson(req): AppJson<StudyPatch>,
) -> ApiResult<Response> {
    let mut checks = Checks::default();
    if let Some(name) = &req.name {
        checks.name("name", name, 200);
    }
    if let Some(d) = &req.description {
        checks.require(
            d.chars().count() <= 10_000,
            "description",
            "at most 10000 characters",
        );
    }
    checks.finish()?;
    let mut tx = state.db.begin_write().await?;
    let mut study = store::studies::get(&mut *tx, study_id)
        .await?
        .ok_or_else(|| ApiError::not_found("study", study_id))?;
    if_match.check(study.version)?;
    study.name = req.name.unwrap_or(study.name);
    study.description = req.description.unwrap_or(study.description);
    store::studies::update(&mut tx, &study).await?;
    let study = store::studies::get(&mut *tx, study_id)
        .await?
        .ok_or_else(|| ApiError::not_found("study", study_id))?;
    tx.commit().await?;
    Ok(with_etag(study.version, StudyDto::from(study)))
}

/// Deletes a study that has no trials (admins); 409 while it has any.
#[utoipa::path(delete, path = "/studies/{study_id}", tag = "studies",
    params(("study_id" = i64, Path, description = "The study's id"),
           ("If-Match" = Option<String>, Header, description = "The ETag last read; 412 if stale")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such study", body = super::error::Problem),
        (status = 409, description = "The study still has trials", body = super::error::Problem),
        (status = 412, description = "If-Match is stale", body = super::error::Problem),
    ))]
async fn studies_delete(
    State(state): State<AppState>,
    _auth: Auth<AdminRole>,
    AppPath(study_id): AppPath<i64>,
    if_match: IfMatch,
) -> ApiResult<StatusCode> {
    let mut tx = state.db.begin_write().await?;
    let study = store::studies::get(&mut *tx, study_id)
        .await?
        .ok_or_else(|| ApiError::not_found("study", study_id))?;
    if_match.check(study.version)?;
    let trials = store::trials::count_in_study(&mut tx, study_id).await?;
    if trials > 0 {
        return Err(ApiError::Conflict(format!(
            "study {study_id} still has {trials} trial(s); delete them first"
        )));
    }
    store::studies::delete(&mut tx, study_id).await?;
    tx.commit().await?;
    Ok(StatusCode::NO_CONTENT)
}
