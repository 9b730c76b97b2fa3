//! Wing templates of a trial (METHOD.md's JSON form), one per wing, versioned. Everyone
//! reads; admins create, replace and delete. Every template is validated by
//! `nodus_recon::template::Template::validate` before it is stored.

use axum::Json;
use axum::extract::{OriginalUri, State};
use axum::http::StatusCode;
use axum::response::Response;
use nodus_recon as recon;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::dto::{PageQuery, Paginated, TemplateDoc, TemplatePut, WingTemplateDto, timestamp};
use super::error::{ApiError, ApiResult};
use super::extract::{AdminRole, AppJson, AppPath, AppQuery, Auth, IfMatch};
use super::{AppState, created, with_etag};
use crate::store;

/// The routes of this module.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(templates_list, templates_create))
        .routes(routes!(templates_get, templates_replace, templates_delete))
}

/// The template a request describes, built and validated by recon, and its stored JSON.
fn checked(req: &TemplatePut) -> ApiResult<(String, String)> {
    use recon::template::Template;
    let given = [
        req.template.is_some(),
        req.obj.is_some(),
        req.from_markers.is_some(),
    ];
    if given.iter().filter(|g| **g).count() != 1 || req.obj.is_some() != req.tags.is_some() {
        return Err(ApiError::invalid(
            "body",
            "give exactly one of template, obj with tags, and from_markers",
        ));
    }
    let (t, field) = if let Some(doc) = &req.template {
        let value = serde_json::to_value(doc).map_err(anyhow::Error::from)?;
        let t: Template = serde_json::from_value(value)
            .map_err(|e| ApiError::invalid("template", e.to_string()))?;
        (t.validate().map(|()| t), "template")
    } else if let (Some(obj), Some(tags)) = (&req.obj, &req.tags) {
        let tags = serde_json::to_string(tags).map_err(anyhow::Error::from)?;
        (Template::from_obj(obj, &tags), "obj")
    } else {
        let m = req.from_markers.as_ref().expect("one form is given");
        let clicks: Vec<(String, [f64; 2])> = m
            .markers
            .iter()
            .map(|c| (c.name.clone(), c.xy_mm))
            .collect();
        let boundary =
            serde_json::from_value(serde_json::to_value(m.boundary).map_err(anyhow::Error::from)?)
                .map_err(anyhow::Error::from)?;
        let built = Template::from_markers(
            &m.name,
            &clicks,
            &m.root_marker,
            &m.tip_marker,
            m.outline.as_deref(),
            boundary,
        );
        (built, "from_markers")
    };
    let t = t.map_err(|e| ApiError::invalid(field, e.to_string()))?;
    if t.name.trim().is_empty() || t.name.chars().count() > 100 {
        return Err(ApiError::invalid(
            field,
            "the name must be 1 to 100 characters",
        ));
    }
    let json = serde_json::to_string(&t).map_err(anyhow::Error::from)?;
    Ok((t.name, json))
}

fn to_dto(row: store::templates::WingTemplate) -> ApiResult<WingTemplateDto> {
    let template: TemplateDoc =
        serde_json::from_str(&row.template_json).map_err(anyhow::Error::from)?;
    Ok(WingTemplateDto {
        id: row.wing_template_id,
        trial_id: row.trial_id,
        name: row.name,
        template,
        version: row.version,
        created_at: timestamp(row.created_at),
        updated_at: timestamp(row.updated_at),
    })
}

/// Lists a trial's wing templates by name.
#[utoipa::path(get, path = "/trials/{trial_id}/templates", tag = "templates",
    params(("trial_id" = i64, Path, description = "The trial's id"), PageQuery),
    responses(
        (status = 200, description = "A page of templates", body = Paginated<WingTemplateDto>),
        (status = 404, description = "No such trial", body = super::error::Problem),
    ))]
async fn templates_list(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(trial_id): AppPath<i64>,
    AppQuery(page): AppQuery<PageQuery>,
    OriginalUri(uri): OriginalUri,
) -> ApiResult<Json<Paginated<WingTemplateDto>>> {
    if store::trials::get(state.db.read(), trial_id)
        .await?
        .is_none()
    {
        return Err(ApiError::not_found("trial", trial_id));
    }
    // A trial has a handful of wings: page in memory.
    let rows = store::templates::list(state.db.read(), trial_id).await?;
    let w = page.window()?;
    let count = rows.len() as i64;
    let results = rows
        .into_iter()
        .skip(w.offset as usize)
        .take(w.limit as usize)
        .map(to_dto)
        .collect::<ApiResult<_>>()?;
    Ok(Json(Paginated::new(results, count, &page, &uri)?))
}

/// Adds a wing template to a trial (admins): as METHOD.md JSON, as OBJ plus JSON tags, or
/// built from marker clicks; 422 names what makes it invalid.
#[utoipa::path(post, path = "/trials/{trial_id}/templates", tag = "templates",
    params(("trial_id" = i64, Path, description = "The trial's id")),
    request_body = TemplatePut,
    responses(
        (status = 201, description = "Created", body = WingTemplateDto,
         headers(("Location" = String, description = "The new template's URL"),
                 ("ETag" = String, description = "The template's version"))),
        (status = 404, description = "No such trial", body = super::error::Problem),
        (status = 409, description = "The trial has a template of that name", body = super::error::Problem),
    ))]
async fn templates_create(
    State(state): State<AppState>,
    _auth: Auth<AdminRole>,
    AppPath(trial_id): AppPath<i64>,
    AppJson(req): AppJson<TemplatePut>,
) -> ApiResult<Response> {
    let (name, json) = checked(&req)?;
    let mut tx = state.db.begin_write().await?;
    if store::trials::get(&mut *tx, trial_id).await?.is_none() {
        return Err(ApiError::not_found("trial", trial_id));
    }
    let id = store::templates::insert(&mut tx, trial_id, &name, &json).await?;
    let row = store::templates::get(&mut *tx, id)
        .await?
        .ok_or_else(|| ApiError::not_found("template", id))?;
    tx.commit().await?;
    let version = row.version;
    Ok(created(
        format!("/api/v1/templates/{id}"),
        Some(version),
        to_dto(row)?,
    ))
}

/// One wing template.
#[utoipa::path(get, path = "/templates/{template_id}", tag = "templates",
    params(("template_id" = i64, Path, description = "The template's id")),
    responses(
        (status = 200, description = "The template", body = WingTemplateDto,
         headers(("ETag" = String, description = "The template's version"))),
        (status = 404, description = "No such template", body = super::error::Problem),
    ))]
async fn templates_get(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(template_id): AppPath<i64>,
) -> ApiResult<Response> {
    let row = store::templates::get(state.db.read(), template_id)
        .await?
        .ok_or_else(|| ApiError::not_found("template", template_id))?;
    Ok(with_etag(row.version, to_dto(row)?))
}

/// Replaces a wing template (admins), bumping its version.
#[utoipa::path(put, path = "/templates/{template_id}", tag = "templates",
    params(("template_id" = i64, Path, description = "The template's id"),
           ("If-Match" = Option<String>, Header, description = "The ETag last read; 412 if stale")),
    request_body = TemplatePut,
    responses(
        (status = 200, description = "Replaced", body = WingTemplateDto,
         headers(("ETag" = String, description = "The template's new version"))),
        (status = 404, description = "No such template", body = super::error::Problem),
        (status = 409, description = "The trial has a template of that name", body = super::error::Problem),
        (status = 412, description = "If-Match is stale", body = super::error::Problem),
    ))]
async fn templates_replace(
    State(state): State<AppState>,
    _auth: Auth<AdminRole>,
    AppPath(template_id): AppPath<i64>,
    if_match: IfMatch,
    AppJson(req): AppJson<TemplatePut>,
) -> ApiResult<Response> {
    let (name, json) = checked(&req)?;
    let mut tx = state.db.begin_write().await?;
    let row = store::templates::get(&mut *tx, template_id)
        .await?
        .ok_or_else(|| ApiError::not_found("template", template_id))?;
    if_match.check(row.version)?;
    store::templates::update(&mut tx, template_id, &name, &json).await?;
    let row = store::templates::get(&mut *tx, template_id)
        .await?
        .ok_or_else(|| ApiError::not_found("template", template_id))?;
    tx.commit().await?;
    Ok(with_etag(row.version, to_dto(row)?))
}

/// Deletes a wing template (admins).
#[utoipa::path(delete, path = "/templates/{template_id}", tag = "templates",
    params(("template_id" = i64, Path, description = "The template's id"),
           ("If-Match" = Option<String>, Header, description = "The ETag last read; 412 if stale")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such template", body = super::error::Problem),
        (status = 412, description = "If-Match is stale", body = super::error::Problem),
    ))]
async fn templates_delete(
    State(state): State<AppState>,
    _auth: Auth<AdminRole>,
    AppPath(template_id): AppPath<i64>,
    if_match: IfMatch,
) -> ApiResult<StatusCode> {
    let mut tx = state.db.begin_write().await?;
    let row = store::templates::get(&mut *tx, template_id)
        .await?
        .ok_or_else(|| ApiError::not_found("template", template_id))?;
    if_match.check(row.version)?;
    store::templates::delete(&mut tx, template_id).await?;
    tx.commit().await?;
    Ok(StatusCode::NO_CONTENT)
}
