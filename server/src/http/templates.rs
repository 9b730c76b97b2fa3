//! Wing templates of a trial (JSON form: docs/method.md, "Templates"), one per wing,
//! versioned. Everyone reads; admins create, replace and delete. Every template is validated by
//! `nodus_recon::template::Template::validate` before it is stored.

use axum::Json;
use axum::extract::{OriginalUri, State};
use axum::http::StatusCode;
use axum::response::Response;
use nodus_recon as recon;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::dto::{
    FitRequest, FitResponse, MarkerPosition, MarkerResidual, PageQuery, Paginated, SurfaceDto,
    SurfaceFit, TemplateDoc, TemplatePut, WingTemplateDto, timestamp,
};
use super::error::{ApiError, ApiResult};
use super::extract::{AdminRole, AppJson, AppPath, AppQuery, Auth, IfMatch};
use super::{AppState, created, with_etag};
use crate::store;

/// The routes of this module.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(templates_list, templates_create))
        .routes(routes!(templates_get, templates_replace, templates_delete))
        .routes(routes!(templates_fit))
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
        )
        .map(|t| t.with_mirrored(m.mirrored));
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

/// Adds a wing template to a trial (admins): as template JSON, as OBJ plus JSON tags, or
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

/// Most subdivision levels a preview surface may ask for (level 4 of a 16-marker cage is
/// about 6 000 quads).
const MAX_PREVIEW_LEVEL: usize = 4;

/// Fits the template to one frame's 3D markers (a preview; whole trials are fitted as jobs):
/// the deformable fit (rigid alignment, then least squares with the thin-plate prior and Huber
/// weights, iterated to convergence) and the two rigid baselines, each with per-marker
/// residuals and its tessellated limit surface. Markers are given, or triangulated from a
/// digitization's clicks at one frame. Frames with too few visible markers are refused (422).
#[utoipa::path(post, path = "/templates/{template_id}/fit", tag = "templates",
    params(("template_id" = i64, Path, description = "The template's id")),
    request_body = FitRequest,
    responses(
        (status = 200, description = "The fitted surfaces", body = FitResponse),
        (status = 404, description = "No such template", body = super::error::Problem),
    ))]
async fn templates_fit(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(template_id): AppPath<i64>,
    AppJson(req): AppJson<FitRequest>,
) -> ApiResult<Json<FitResponse>> {
    let row = store::templates::get(state.db.read(), template_id)
        .await?
        .ok_or_else(|| ApiError::not_found("template", template_id))?;
    let template: recon::template::Template =
        serde_json::from_str(&row.template_json).map_err(anyhow::Error::from)?;
    let level = req.level.unwrap_or(2);
    if level > MAX_PREVIEW_LEVEL {
        return Err(ApiError::invalid(
            "level",
            format!("must be 0 to {MAX_PREVIEW_LEVEL}"),
        ));
    }
    let markers = fit_markers(&state, &template, row.trial_id, &req).await?;
    // The fit is CPU work of a few milliseconds: keep it off the async workers all the same.
    let names: Vec<String> = template.markers.iter().map(|m| m.name.clone()).collect();
    let given = markers.clone();
    tokio::task::spawn_blocking(move || fit_frame(&template, &given, level))
        .await
        .map_err(anyhow::Error::from)?
        .map(|(deformable, best_fit, paper, baseline_errors)| {
            Json(FitResponse {
                deformable,
                best_fit,
                paper,
                baseline_errors,
                markers: names
                    .iter()
                    .zip(&markers)
                    .filter_map(|(n, m)| {
                        m.map(|x| MarkerPosition {
                            name: n.clone(),
                            xyz_mm: x.into(),
                        })
                    })
                    .collect(),
            })
        })
}

/// The template's markers in its order, from the request (given, or triangulated).
async fn fit_markers(
    state: &AppState,
    template: &recon::template::Template,
    trial_id: i64,
    req: &FitRequest,
) -> ApiResult<Vec<Option<nalgebra::Vector3<f64>>>> {
    let mut out = vec![None; template.markers.len()];
    let index = |name: &str| template.markers.iter().position(|m| m.name == name);
    match (
        &req.markers,
        req.digitization_id,
        req.calibration_id,
        req.frame,
    ) {
        (Some(given), None, None, None) => {
            for (i, m) in given.iter().enumerate() {
                let k = index(&m.name).ok_or_else(|| {
                    ApiError::invalid(
                        format!("markers[{i}].name"),
                        format!("{:?} is not a marker of this template", m.name),
                    )
                })?;
                if !m.xyz_mm.iter().all(|v| v.is_finite()) {
                    return Err(ApiError::invalid(
                        format!("markers[{i}].xyz_mm"),
                        "must be finite",
                    ));
                }
                out[k] = Some(nalgebra::Vector3::from(m.xyz_mm));
            }
        }
        (None, Some(digitization_id), Some(calibration_id), Some(frame)) => {
            let db = state.db.read();
            let d = store::digitizations::get(db, digitization_id)
                .await?
                .filter(|d| d.trial_id == trial_id)
                .ok_or_else(|| {
                    ApiError::invalid(
                        "digitization_id",
                        "not a digitization of this template's trial",
                    )
                })?;
            // The same loading as the calibration routes, lens profiles included.
            let cal = match super::calibrations::load(state, calibration_id).await {
                Ok(c) if c.row.trial_id == trial_id => c,
                Ok(_) | Err(ApiError::NotFound(_)) => {
                    return Err(ApiError::invalid(
                        "calibration_id",
                        "not a calibration of this template's trial",
                    ));
                }
                Err(e) => return Err(e),
            };
            let clicks =
                store::digitizations::points_in(db, d.digitization_id, frame, frame, None).await?;
            for (k, m) in template.markers.iter().enumerate() {
                let mut uvs = vec![None; cal.cams.len()];
                for p in clicks.iter().filter(|p| p.marker == m.name) {
                    if let Some(j) = cal.cams.iter().position(|c| c.camera_id == p.camera_id) {
                        uvs[j] = Some(cal.undistorted(j, nalgebra::Vector2::new(p.u, p.v)));
                    }
                }
                if let Ok(t) = recon::triangulate::triangulate_point(
                    &cal.dlts,
                    &uvs,
                    recon::triangulate::Mode::Optimal,
                ) {
                    out[k] = Some(t.xyz());
                }
            }
        }
        _ => {
            return Err(ApiError::invalid(
                "body",
                "give either markers, or digitization_id, calibration_id and frame",
            ));
        }
    }
    Ok(out)
}

type Fitted = (
    SurfaceFit,
    Option<SurfaceFit>,
    Option<SurfaceFit>,
    Vec<String>,
);

/// The deformable fit and both baselines of one frame, tessellated at `level`.
fn fit_frame(
    template: &recon::template::Template,
    markers: &[Option<nalgebra::Vector3<f64>>],
    level: usize,
) -> ApiResult<Fitted> {
    use recon::fit::{Baseline, FitModel, FitOptions};
    let invalid = |e: recon::fit::FitError| ApiError::invalid("markers", e.to_string());
    let model = FitModel::new(template, FitOptions::default()).map_err(invalid)?;
    let tess = model.tessellator(level).map_err(invalid)?;
    let names: Vec<&str> = template.markers.iter().map(|m| m.name.as_str()).collect();
    let surface = |control: &[nalgebra::Vector3<f64>]| {
        let pts: Vec<[f64; 3]> = control.iter().map(|p| [p.x, p.y, p.z]).collect();
        let t = tess.evaluate(&pts).flipped_if(template.mirrored);
        SurfaceDto {
            positions: t.positions,
            normals: t.normals,
            quads: t.quads,
        }
    };
    let rms = |r: &[Option<f64>]| {
        let v: Vec<f64> = r.iter().flatten().copied().collect();
        (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
    };
    let f = model.fit(markers).map_err(invalid)?;
    let deformable = SurfaceFit {
        control_mm: f.control.iter().map(|p| [p.x, p.y, p.z]).collect(),
        residuals: names
            .iter()
            .zip(f.residuals_mm.iter().zip(&f.weights))
            .map(|(n, (r, w))| MarkerResidual {
                marker: n.to_string(),
                residual_mm: *r,
                weight: *w,
            })
            .collect(),
        rms_residual_mm: f.rms_residual_mm,
        visible: f.visible,
        iterations: Some(f.iterations),
        converged: Some(f.converged),
        surface: surface(&f.control),
    };
    let mut errors = Vec::new();
    let mut rigid = |b: Baseline| match model.rigid(b, markers) {
        Ok(r) => Some(SurfaceFit {
            control_mm: r.control.iter().map(|p| [p.x, p.y, p.z]).collect(),
            residuals: names
                .iter()
                .zip(&r.residuals_mm)
                .map(|(n, res)| MarkerResidual {
                    marker: n.to_string(),
                    residual_mm: *res,
                    weight: None,
                })
                .collect(),
            rms_residual_mm: rms(&r.residuals_mm),
            visible: r.visible,
            iterations: None,
            converged: None,
            surface: surface(&r.control),
        }),
        Err(e) => {
            errors.push(format!("{b:?}: {e}"));
            None
        }
    };
    let best_fit = rigid(Baseline::BestFit);
    let paper = rigid(Baseline::Paper);
    Ok((deformable, best_fit, paper, errors))
}
