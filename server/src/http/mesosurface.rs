//! The mesosurface (issue 10; docs/method.md, "Mesosurface"; `nodus_recon::meso`): per wing
//! template a height map (corrugation) and a venation texture, both versioned, and what a
//! reconstruction shows with them: its wings displaced along their limit normals
//! (P′ = S + h·N̂) with template UVs and the venation texture, as animated binary glTF or as
//! OBJ + MTL + PNG of one frame, the corrugation sections of Fig 10E, and a shaded picture of
//! one frame (Figs 10F–G).
//!
//! # Inputs (per template; admins write, everyone reads, as for templates)
//! - Height map: `png` (a 16-bit grayscale PNG over UV, base64, h = `offset_mm` +
//!   `mm_per_unit` · value), `profiles` (CSV `span,x_c,z_c`, h = c · z/c) or `procedural`
//!   (the Kesel-like profile, optional parameters). The uploaded file is kept as a blob, the
//!   description as recon's versioned `HeightMapDescription`; the row's `version` counts
//!   uploads.
//! - Venation: a top-down image (base64 PNG, veins dark) placed in the wing plane by
//!   `mm_per_px` and `origin_px`; the texture (RGBA in UV, alpha = transparency) is computed
//!   on upload with the chosen ridge-filter scales and kept as a blob.
//!
//! Both are JSON bodies, so they are bounded by the JSON body limit (`--body-limit`).
//!
//! # Outputs
//! Deterministic functions of (result, templates, height maps, venation, request), kept as
//! derived blobs like the other figures; the recipe names the level and the versions of every
//! wing's height map and venation, so a new upload makes new files. A wing without a height
//! map is drawn undisplaced (h = 0), one without venation untextured; a reconstruction none of
//! whose wings has either answers 409. The metrics never change: they are measured on the
//! smooth surfaces when the reconstruction is made, and nothing here touches the stored
//! result.
//!
//! Making one is a derived work (`domain::work`): it waits for a slot of the server's budget
//! (503 with `Retry-After` when the queue is full, or when the animated glTF's vertices ×
//! frames do not fit the free memory) and stops at the next frame or wing when its request
//! times out (408) or its client leaves.

use axum::extract::State;
use axum::http::{HeaderMap, StatusCode};
use axum::response::Response;
use base64::Engine;
use nodus_recon::meso::{
    HeightMap, HeightMapDescription, HeightSource, ImageToWing, MesoError, ProceduralProfile,
    RestUv, RidgeFilter, RidgeImage, SpanProfiles, VenationStyle, venation_texture,
};
use sha2::{Digest, Sha256};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::dto::{
    FrameQuery, HeightKind, HeightMapDto, HeightMapPut, MesoQuery, RenderQuery, RidgeFilterDto,
    VenationDto, VenationParams, VenationPut, timestamp,
};
use super::error::{ApiError, ApiResult};
use super::extract::{AdminRole, AppJson, AppPath, AppQuery, Auth, IfMatch};
use super::{AppState, with_etag};
use crate::domain::mesosurface::{self, MAX_LEVEL};
use crate::store;

/// The routes of this module.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(height_map_get, height_map_put, height_map_delete))
        .routes(routes!(venation_get, venation_put))
        .routes(routes!(venation_png))
        .routes(routes!(mesosurface_glb))
        .routes(routes!(mesosurface_zip))
        .routes(routes!(render_png))
}

/// Level of the rest surface the venation texture's UV map is computed on (fine enough that
/// the chord lines are within a fraction of a texel of the limit surface's).
const VENATION_LEVEL: usize = 4;
/// Largest texture side (texels).
const MAX_TEXTURE: usize = 4096;
/// Largest side (px) of an uploaded image (a PNG's header is checked before it is decoded, so
/// a small file cannot ask for gigabytes of pixels).
const MAX_IMAGE_SIDE: u32 = 8192;

// ---------------------------------------------------------------------------------------------
// Height maps

fn height_dto(row: store::mesosurface::HeightMapRow) -> ApiResult<HeightMapDto> {
    let kind = match row.kind.as_str() {
        "png" => HeightKind::Png,
        "profiles" => HeightKind::Profiles,
        _ => HeightKind::Procedural,
    };
    Ok(HeightMapDto {
        template_id: row.wing_template_id,
        kind,
        description: serde_json::from_str(&row.description_json).map_err(anyhow::Error::from)?,
        has_file: row.sha256.is_some(),
        version: row.version,
        updated_by: row.updated_by,
        updated_at: timestamp(row.updated_at),
    })
}

fn meso_invalid(e: MesoError, fallback: &'static str) -> ApiError {
    match e {
        MesoError::Invalid { field, reason } => ApiError::invalid(field, reason),
        other => ApiError::invalid(fallback, other.to_string()),
    }
}

fn base64_field(field: &'static str, text: &str) -> ApiResult<Vec<u8>> {
    base64::engine::general_purpose::STANDARD
        .decode(text.trim())
        .map_err(|e| ApiError::invalid(field, format!("not base64: {e}")))
}

/// The description and the file to keep of a height-map request, checked by building the
/// height map from them.
fn checked_height(req: &HeightMapPut) -> ApiResult<(HeightMapDescription, Option<Vec<u8>>)> {
    let unexpected = |field: &'static str, given: bool| {
        if given {
            Err(ApiError::invalid(
                field,
                format!("not used by kind {}", req.kind.as_str()),
            ))
        } else {
            Ok(())
        }
    };
    let (desc, file) = match req.kind {
        HeightKind::Png => {
            unexpected("csv", req.csv.is_some())?;
            unexpected("procedural", req.procedural.is_some())?;
            let png = base64_field(
                "png_base64",
                req.png_base64
                    .as_deref()
                    .ok_or_else(|| ApiError::invalid("png_base64", "kind png needs the PNG"))?,
            )?;
            let mm_per_unit = req.mm_per_unit.ok_or_else(|| {
                ApiError::invalid("mm_per_unit", "kind png needs the scale (mm per unit)")
            })?;
            let offset_mm = req.offset_mm.unwrap_or(0.0);
            if !(mm_per_unit.is_finite() && offset_mm.is_finite()) {
                return Err(ApiError::invalid(
                    "mm_per_unit",
                    "mm_per_unit and offset_mm must be finite",
                ));
            }
            let desc = HeightMapDescription::new(HeightSource::Image {
                offset_mm,
                mm_per_unit,
            });
            (desc, Some(png))
        }
        HeightKind::Profiles => {
            unexpected("png_base64", req.png_base64.is_some())?;
            unexpected("procedural", req.procedural.is_some())?;
            let csv = req
                .csv
                .as_deref()
                .ok_or_else(|| ApiError::invalid("csv", "kind profiles needs the CSV"))?;
            let profiles =
                SpanProfiles::from_csv(csv).map_err(|e| ApiError::invalid("csv", e.to_string()))?;
            let desc = HeightMapDescription::new(HeightSource::Profiles {
                stations: profiles.stations().to_vec(),
            });
            (desc, Some(csv.as_bytes().to_vec()))
        }
        HeightKind::Procedural => {
            unexpected("png_base64", req.png_base64.is_some())?;
            unexpected("csv", req.csv.is_some())?;
            let p: ProceduralProfile = match &req.procedural {
                None => ProceduralProfile::default(),
                Some(v) => serde_json::from_value(v.clone())
                    .map_err(|e| ApiError::invalid("procedural", e.to_string()))?,
            };
            (HeightMapDescription::new(HeightSource::Procedural(p)), None)
        }
    };
    if req.kind != HeightKind::Png && (req.mm_per_unit.is_some() || req.offset_mm.is_some()) {
        return Err(ApiError::invalid(
            "mm_per_unit",
            format!("not used by kind {}", req.kind.as_str()),
        ));
    }
    let png = (req.kind == HeightKind::Png)
        .then_some(file.as_deref())
        .flatten();
    if let Some(bytes) = png {
        check_png_size(bytes, "png_base64", MAX_IMAGE_SIDE)?;
    }
    HeightMap::from_description(&desc, png).map_err(|e| match e {
        MesoError::Png(r) => ApiError::invalid("png_base64", r),
        other => meso_invalid(other, "procedural"),
    })?;
    Ok((desc, file))
}

/// 422 on `field` unless `bytes` is a PNG of at most `max` × `max` px (read from its header).
fn check_png_size(bytes: &[u8], field: &'static str, max: u32) -> ApiResult<()> {
    let reader =
        image::ImageReader::with_format(std::io::Cursor::new(bytes), image::ImageFormat::Png);
    let (w, h) = reader
        .into_dimensions()
        .map_err(|e| ApiError::invalid(field, format!("not a PNG: {e}")))?;
    if w > max || h > max {
        return Err(ApiError::invalid(
            field,
            format!("{w} × {h} px is larger than {max} × {max}"),
        ));
    }
    Ok(())
}

/// `If-Match` against a resource that may not exist yet: a sent tag other than `*` cannot
/// match a missing resource (RFC 9110 §13.1.1), so that is a 412 as well.
fn check_if_match(if_match: &IfMatch, current: Option<i64>) -> ApiResult<()> {
    match (current, &if_match.0) {
        (Some(v), _) => if_match.check(v),
        (None, Some(tag)) if tag != "*" => Err(ApiError::PreconditionFailed(format!(
            "If-Match {tag} given, but there is no current version"
        ))),
        (None, _) => Ok(()),
    }
}

async fn template_row(
    state: &AppState,
    template_id: i64,
) -> ApiResult<store::templates::WingTemplate> {
    store::templates::get(state.db.read(), template_id)
        .await?
        .ok_or_else(|| ApiError::not_found("template", template_id))
}

/// Stores `bytes` as a blob of `media` inside `tx`, returning its SHA-256 and whether the
/// file is new (to remove again if the transaction fails).
async fn put_blob(
    state: &AppState,
    tx: &mut sqlx::SqliteConnection,
    bytes: &[u8],
    media: &str,
) -> ApiResult<(String, bool)> {
    let hex = crate::blobs::hex(&Sha256::digest(bytes));
    let fresh = !state.blobs.contains(&hex);
    let sha = state.blobs.put(bytes).map_err(anyhow::Error::from)?;
    store::images::insert_blob(tx, &sha, bytes.len() as i64, media).await?;
    Ok((sha, fresh))
}

/// A template's height map.
#[utoipa::path(get, path = "/templates/{template_id}/height-map", tag = "templates",
    params(("template_id" = i64, Path, description = "The template's id")),
    responses(
        (status = 200, description = "The height map", body = HeightMapDto,
         headers(("ETag" = String, description = "The height map's version"))),
        (status = 404, description = "No such template, or it has no height map", body = super::error::Problem),
    ))]
async fn height_map_get(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(template_id): AppPath<i64>,
) -> ApiResult<Response> {
    template_row(&state, template_id).await?;
    let row = store::mesosurface::height_map(state.db.read(), template_id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("template {template_id} has no height map")))?;
    Ok(with_etag(row.version, height_dto(row)?))
}

/// Sets a template's height map (admins): a 16-bit PNG with its mm scale, corrugation profiles
/// or the procedural profile; 422 names the field that is unusable. Bumps the version.
#[utoipa::path(put, path = "/templates/{template_id}/height-map", tag = "templates",
    params(("template_id" = i64, Path, description = "The template's id"),
           ("If-Match" = Option<String>, Header, description = "The ETag last read; 412 if stale")),
    request_body = HeightMapPut,
    responses(
        (status = 200, description = "Stored", body = HeightMapDto,
         headers(("ETag" = String, description = "The height map's new version"))),
        (status = 404, description = "No such template", body = super::error::Problem),
        (status = 412, description = "If-Match is stale", body = super::error::Problem),
        (status = 422, description = "Unusable height map", body = super::error::Problem),
    ))]
async fn height_map_put(
    State(state): State<AppState>,
    auth: Auth<AdminRole>,
    AppPath(template_id): AppPath<i64>,
    if_match: IfMatch,
    AppJson(req): AppJson<HeightMapPut>,
) -> ApiResult<Response> {
    template_row(&state, template_id).await?;
    // Decoding a height-map PNG (up to 8192² 16-bit px) is CPU work: on a blocking thread.
    let (desc, file, req) =
        tokio::task::spawn_blocking(move || checked_height(&req).map(|(d, f)| (d, f, req)))
            .await
            .map_err(anyhow::Error::from)??;
    let json = serde_json::to_string(&desc).map_err(anyhow::Error::from)?;
    let media = if req.kind == HeightKind::Png {
        "image/png"
    } else {
        "text/csv"
    };
    let mut fresh_blob = None;
    let result = async {
        let mut tx = state.db.begin_write().await?;
        if store::templates::get(&mut *tx, template_id)
            .await?
            .is_none()
        {
            return Err(ApiError::not_found("template", template_id));
        }
        let current = store::mesosurface::height_map(&mut *tx, template_id).await?;
        check_if_match(&if_match, current.map(|r| r.version))?;
        let sha = match &file {
            Some(bytes) => {
                let (sha, fresh) = put_blob(&state, &mut tx, bytes, media).await?;
                fresh_blob = fresh.then(|| sha.clone());
                Some(sha)
            }
            None => None,
        };
        store::mesosurface::put_height_map(
            &mut tx,
            template_id,
            req.kind.as_str(),
            &json,
            sha.as_deref(),
            Some(auth.user.user_id),
        )
        .await?;
        let row = store::mesosurface::height_map(&mut *tx, template_id)
            .await?
            .ok_or_else(|| anyhow::anyhow!("height map just stored is missing"))?;
        tx.commit().await?;
        Ok(row)
    }
    .await;
    match result {
        Ok(row) => Ok(with_etag(row.version, height_dto(row)?)),
        Err(e) => {
            if let Some(sha) = fresh_blob {
                let _ = state.blobs.remove(&sha);
            }
            Err(e)
        }
    }
}

/// Removes a template's height map (admins); its version count is kept, so a later upload
/// continues it.
#[utoipa::path(delete, path = "/templates/{template_id}/height-map", tag = "templates",
    params(("template_id" = i64, Path, description = "The template's id"),
           ("If-Match" = Option<String>, Header, description = "The ETag last read; 412 if stale")),
    responses(
        (status = 204, description = "Removed"),
        (status = 404, description = "No such template, or it has no height map", body = super::error::Problem),
        (status = 412, description = "If-Match is stale", body = super::error::Problem),
    ))]
async fn height_map_delete(
    State(state): State<AppState>,
    auth: Auth<AdminRole>,
    AppPath(template_id): AppPath<i64>,
    if_match: IfMatch,
) -> ApiResult<StatusCode> {
    let mut tx = state.db.begin_write().await?;
    if store::templates::get(&mut *tx, template_id)
        .await?
        .is_none()
    {
        return Err(ApiError::not_found("template", template_id));
    }
    if let Some(row) = store::mesosurface::height_map(&mut *tx, template_id).await? {
        if_match.check(row.version)?;
    }
    if !store::mesosurface::delete_height_map(&mut tx, template_id, Some(auth.user.user_id)).await?
    {
        return Err(ApiError::NotFound(format!(
            "template {template_id} has no height map"
        )));
    }
    tx.commit().await?;
    Ok(StatusCode::NO_CONTENT)
}

// ---------------------------------------------------------------------------------------------
// Venation

fn venation_dto(row: store::mesosurface::VenationRow) -> ApiResult<VenationDto> {
    Ok(VenationDto {
        template_id: row.wing_template_id,
        params: serde_json::from_str(&row.params_json).map_err(anyhow::Error::from)?,
        template_version: row.template_version,
        version: row.version,
        texture_url: format!("/api/v1/templates/{}/venation.png", row.wing_template_id),
        updated_by: row.updated_by,
        updated_at: timestamp(row.updated_at),
    })
}

/// The venation texture of `req` over template `template`'s rest surface.
fn compute_venation(
    req: &VenationPut,
    bytes: &[u8],
    template: &nodus_recon::template::Template,
) -> ApiResult<(VenationParams, Vec<u8>)> {
    check_png_size(bytes, "image_base64", MAX_IMAGE_SIDE)?;
    let image = RidgeImage::from_png(bytes)
        .map_err(|e| ApiError::invalid("image_base64", e.to_string()))?;
    let defaults = VenationStyle::default();
    let params = VenationParams {
        filter: req.filter.unwrap_or_default(),
        mm_per_px: req.mm_per_px,
        origin_px: req.origin_px,
        sigmas_px: req.sigmas_px.clone().unwrap_or(defaults.sigmas_px.clone()),
        texture_size: req.texture_size.unwrap_or([1024, 256]),
        reference_quantile: req
            .reference_quantile
            .unwrap_or(defaults.reference_quantile),
        membrane_alpha: req.membrane_alpha.unwrap_or(defaults.membrane_alpha),
        image_size: [image.width, image.height],
    };
    if params.origin_px.iter().any(|v| !v.is_finite()) {
        return Err(ApiError::invalid("origin_px", "must be finite"));
    }
    if params.sigmas_px.len() > 8 || params.sigmas_px.iter().any(|s| *s > 50.0) {
        return Err(ApiError::invalid(
            "sigmas_px",
            "at most 8 scales, each at most 50 px",
        ));
    }
    if params
        .texture_size
        .iter()
        .any(|&n| n == 0 || n > MAX_TEXTURE)
    {
        return Err(ApiError::invalid(
            "texture_size",
            format!("each side must be 1 … {MAX_TEXTURE} texels"),
        ));
    }
    let style = VenationStyle {
        filter: match params.filter {
            RidgeFilterDto::Sato => RidgeFilter::Sato,
            RidgeFilterDto::Frangi => RidgeFilter::Frangi,
        },
        sigmas_px: params.sigmas_px.clone(),
        reference_quantile: params.reference_quantile,
        membrane_alpha: params.membrane_alpha,
        ..defaults
    };
    let (uv, _) = RestUv::new(template, VENATION_LEVEL)
        .map_err(|e| ApiError::Conflict(format!("the template has no usable rest surface: {e}")))?;
    let map = ImageToWing {
        mm_per_px: params.mm_per_px,
        origin_px: params.origin_px,
    };
    let texture = venation_texture(&image, &map, &uv.chord, params.texture_size, &style).map_err(
        |e| match e {
            MesoError::Invalid {
                field: "sigmas",
                reason,
            } => ApiError::invalid("sigmas_px", reason),
            MesoError::Invalid {
                field: "size",
                reason,
            } => ApiError::invalid("texture_size", reason),
            MesoError::Invalid {
                field: "alpha",
                reason,
            } => ApiError::invalid("membrane_alpha", reason),
            other => meso_invalid(other, "image_base64"),
        },
    )?;
    Ok((params, texture.to_png()))
}

/// A template's venation: the parameters its texture was computed with.
#[utoipa::path(get, path = "/templates/{template_id}/venation", tag = "templates",
    params(("template_id" = i64, Path, description = "The template's id")),
    responses(
        (status = 200, description = "The venation", body = VenationDto,
         headers(("ETag" = String, description = "The venation's version"))),
        (status = 404, description = "No such template, or it has no venation", body = super::error::Problem),
    ))]
async fn venation_get(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(template_id): AppPath<i64>,
) -> ApiResult<Response> {
    template_row(&state, template_id).await?;
    let row = store::mesosurface::venation(state.db.read(), template_id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("template {template_id} has no venation")))?;
    Ok(with_etag(row.version, venation_dto(row)?))
}

/// Sets a template's venation (admins) from a top-down image of the wing: dark veins found by
/// the multi-scale ridge filter (Sato, or Frangi with `filter`) at `sigmas_px`, resampled into an RGBA texture over the
/// template's UV space whose alpha is the transparency map (`nodus_recon::meso::venation`).
#[utoipa::path(put, path = "/templates/{template_id}/venation", tag = "templates",
    params(("template_id" = i64, Path, description = "The template's id"),
           ("If-Match" = Option<String>, Header, description = "The ETag last read; 412 if stale")),
    request_body = VenationPut,
    responses(
        (status = 200, description = "Stored", body = VenationDto,
         headers(("ETag" = String, description = "The venation's new version"))),
        (status = 404, description = "No such template", body = super::error::Problem),
        (status = 409, description = "The template changed while the texture was computed", body = super::error::Problem),
        (status = 412, description = "If-Match is stale", body = super::error::Problem),
        (status = 422, description = "Unusable image or parameters", body = super::error::Problem),
    ))]
async fn venation_put(
    State(state): State<AppState>,
    auth: Auth<AdminRole>,
    AppPath(template_id): AppPath<i64>,
    if_match: IfMatch,
    AppJson(req): AppJson<VenationPut>,
) -> ApiResult<Response> {
    let row = template_row(&state, template_id).await?;
    let template: nodus_recon::template::Template =
        serde_json::from_str(&row.template_json).map_err(anyhow::Error::from)?;
    let source = base64_field("image_base64", &req.image_base64)?;
    let (params, texture, source) = tokio::task::spawn_blocking(move || {
        compute_venation(&req, &source, &template).map(|(p, t)| (p, t, source))
    })
    .await
    .map_err(anyhow::Error::from)??;
    let params_json = serde_json::to_string(&params).map_err(anyhow::Error::from)?;
    let mut fresh = Vec::new();
    let result = async {
        let mut tx = state.db.begin_write().await?;
        let now = store::templates::get(&mut *tx, template_id)
            .await?
            .ok_or_else(|| ApiError::not_found("template", template_id))?;
        if now.version != row.version {
            return Err(ApiError::Conflict(format!(
                "template {template_id} changed while its venation was computed; upload again"
            )));
        }
        let current = store::mesosurface::venation(&mut *tx, template_id).await?;
        check_if_match(&if_match, current.map(|r| r.version))?;
        let (src, f1) = put_blob(&state, &mut tx, &source, "image/png").await?;
        let (tex, f2) = put_blob(&state, &mut tx, &texture, "image/png").await?;
        fresh.extend(f1.then(|| src.clone()));
        fresh.extend(f2.then(|| tex.clone()));
        store::mesosurface::put_venation(
            &mut tx,
            template_id,
            &src,
            &tex,
            &params_json,
            row.version,
            Some(auth.user.user_id),
        )
        .await?;
        let v = store::mesosurface::venation(&mut *tx, template_id)
            .await?
            .ok_or_else(|| anyhow::anyhow!("venation just stored is missing"))?;
        tx.commit().await?;
        Ok(v)
    }
    .await;
    match result {
        Ok(v) => Ok(with_etag(v.version, venation_dto(v)?)),
        Err(e) => {
            for sha in fresh {
                let _ = state.blobs.remove(&sha);
            }
            Err(e)
        }
    }
}

/// A template's venation texture: RGBA PNG over UV (column = u root → tip, row = v leading →
/// trailing; alpha = opacity: veins opaque, membrane see-through).
#[utoipa::path(get, path = "/templates/{template_id}/venation.png", tag = "templates",
    params(("template_id" = i64, Path, description = "The template's id")),
    responses(
        (status = 200, description = "The texture", content((super::dto::Binary = "image/png")),
         headers(("ETag" = String, description = "The texture's SHA-256"))),
        (status = 304, description = "The client's copy is current"),
        (status = 404, description = "No such template, or it has no venation", body = super::error::Problem),
    ))]
async fn venation_png(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(template_id): AppPath<i64>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    template_row(&state, template_id).await?;
    let row = store::mesosurface::venation(state.db.read(), template_id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("template {template_id} has no venation")))?;
    super::downloads::blob_response(
        &state,
        &row.texture_sha256,
        "image/png",
        "no-cache",
        &headers,
    )
    .await
}

// ---------------------------------------------------------------------------------------------
// Outputs of a reconstruction

fn check_level(level: Option<usize>) -> ApiResult<Option<usize>> {
    match level {
        Some(l) if l == 0 || l > MAX_LEVEL => Err(ApiError::invalid(
            "level",
            format!("must be 1 … {MAX_LEVEL}"),
        )),
        l => Ok(l),
    }
}

/// The reconstruction's wings with their mesosurface as binary glTF 2.0: one node, mesh and
/// material per wing, positions P′ = S + h·N̂ of every fitted frame as morph targets played by
/// the animation `trial` at the trial's frame rate (hidden where a wing was not fitted), new
/// vertex normals of the displaced surface, `TEXCOORD_0` = template (u, v) and the venation
/// texture embedded (alpha blended, double-sided). Metres, +Y up, as `wings.glb`.
#[utoipa::path(get, path = "/reconstructions/{reconstruction_id}/mesosurface.glb", tag = "jobs",
    params(("reconstruction_id" = i64, Path, description = "The reconstruction's id"), MesoQuery),
    responses(
        (status = 200, description = "The displaced, textured wings", content((super::dto::Binary = "model/gltf-binary")),
         headers(("ETag" = String, description = "The file's SHA-256"))),
        (status = 304, description = "The client's copy is current"),
        (status = 404, description = "No such reconstruction", body = super::error::Problem),
        (status = 409, description = "No wing has a height map or venation, a template changed since, or nothing was fitted", body = super::error::Problem),
        (status = 422, description = "Bad level, or one over the budget of vertices × frames (`MAX_GLB_VERTEX_FRAMES`)", body = super::error::Problem),
        (status = 503, description = "The budget for derived files is full; try again after `Retry-After` s", body = super::error::Problem),
    ))]
async fn mesosurface_glb(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(reconstruction_id): AppPath<i64>,
    AppQuery(q): AppQuery<MesoQuery>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let level = check_level(q.level)?;
    let r = super::reconstructions::get_row(&state, reconstruction_id).await?;
    let meso = mesosurface::inputs(&state.db, &r).await?;
    let rate = store::trials::get(state.db.read(), r.trial_id)
        .await?
        .map(|t| t.frame_rate_hz);
    let recipe = format!("meso-glb:L{}:{}", level.map_or(0, |l| l), meso.key);
    let blobs = state.blobs.clone();
    super::downloads::derived(
        &state,
        reconstruction_id,
        &recipe,
        "model/gltf-binary",
        &headers,
        move |rec, wings| mesosurface::animated_glb(&blobs, rec, wings, &meso, level, rate),
    )
    .await
}

/// One wing of one frame with its mesosurface as a ZIP of Wavefront OBJ (`v` mm in the
/// trial's frame, `vt` = (u, 1 − v), `vn` of the displaced surface), its MTL and the venation
/// texture PNG (`map_Kd` and `map_d`, when the template has one).
#[utoipa::path(get, path = "/reconstructions/{reconstruction_id}/mesosurface/{file}", tag = "jobs",
    params(("reconstruction_id" = i64, Path, description = "The reconstruction's id"),
           ("file" = String, Path, description = "`<wing>.zip`"), FrameQuery),
    responses(
        (status = 200, description = "OBJ + MTL + PNG", content((super::dto::Binary = "application/zip"))),
        (status = 404, description = "No such reconstruction, wing or frame", body = super::error::Problem),
        (status = 409, description = "The wing was not fitted in that frame, no height map or venation, or a template changed since", body = super::error::Problem),
        (status = 422, description = "Bad frame or level", body = super::error::Problem),
        (status = 503, description = "The budget for derived files is full; try again after `Retry-After` s", body = super::error::Problem),
    ))]
async fn mesosurface_zip(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath((reconstruction_id, file)): AppPath<(i64, String)>,
    AppQuery(q): AppQuery<FrameQuery>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let level = check_level(q.level)?;
    if q.frame < 0 {
        return Err(ApiError::invalid("frame", "must be ≥ 0"));
    }
    let wing = file
        .strip_suffix(".zip")
        .ok_or_else(|| ApiError::NotFound(format!("no file {file:?}: ask for <wing>.zip")))?
        .to_owned();
    let r = super::reconstructions::get_row(&state, reconstruction_id).await?;
    let meso = mesosurface::inputs(&state.db, &r).await?;
    if !meso.wings.iter().any(|w| w.name == wing) {
        return Err(ApiError::NotFound(format!(
            "reconstruction {reconstruction_id} has no wing {wing:?}"
        )));
    }
    let recipe = mesosurface::frame_recipe("meso-zip", &wing, q.frame, level, &meso.key);
    let blobs = state.blobs.clone();
    let frame = q.frame as usize;
    super::downloads::derived(
        &state,
        reconstruction_id,
        &recipe,
        "application/zip",
        &headers,
        move |rec, wings| mesosurface::frame_zip(&blobs, rec, wings, &meso, &wing, frame, level),
    )
    .await
}

/// Fig 10E of one wing (called from the figures route): the corrugation sections at 30, 50
/// and 70 % span of the displaced rest template.
pub(super) async fn fig10e(
    state: &AppState,
    reconstruction_id: i64,
    ext: &str,
    wing: String,
    headers: &HeaderMap,
) -> ApiResult<Response> {
    let r = super::reconstructions::get_row(state, reconstruction_id).await?;
    let meso = mesosurface::inputs(&state.db, &r).await?;
    if !meso.wings.iter().any(|w| w.name == wing) {
        return Err(ApiError::NotFound(format!(
            "reconstruction {reconstruction_id} has no wing {wing:?}"
        )));
    }
    let media = if ext == "svg" {
        "image/svg+xml"
    } else {
        "image/png"
    };
    let recipe = format!(
        "fig10e.{ext}:{}:{}",
        crate::blobs::hex(&Sha256::digest(wing.as_bytes())),
        meso.key
    );
    let (blobs, svg_out) = (state.blobs.clone(), ext == "svg");
    super::downloads::derived(
        state,
        reconstruction_id,
        &recipe,
        media,
        headers,
        move |rec, wings| mesosurface::fig10e(&blobs, rec, wings, &meso, &wing, svg_out),
    )
    .await
}

/// One frame of the reconstruction rendered like the paper's Figs 10F–G: the displaced wings
/// with their venation texture, Lambert-shaded, seen obliquely from above (orthographic, the
/// trial's up axis up on the picture), on a white background; 960 × 720 px
/// (`nodus_recon::meso::render`).
#[utoipa::path(get, path = "/reconstructions/{reconstruction_id}/render.png", tag = "jobs",
    params(("reconstruction_id" = i64, Path, description = "The reconstruction's id"), RenderQuery),
    responses(
        (status = 200, description = "The picture", content((super::dto::Binary = "image/png")),
         headers(("ETag" = String, description = "The picture's SHA-256"))),
        (status = 304, description = "The client's copy is current"),
        (status = 404, description = "No such reconstruction, wing or frame", body = super::error::Problem),
        (status = 409, description = "Nothing fitted in that frame, no height map or venation, or a template changed since", body = super::error::Problem),
        (status = 422, description = "Bad frame or level", body = super::error::Problem),
        (status = 503, description = "The budget for derived files is full; try again after `Retry-After` s", body = super::error::Problem),
    ))]
async fn render_png(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(reconstruction_id): AppPath<i64>,
    AppQuery(q): AppQuery<RenderQuery>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let level = check_level(q.level)?;
    if q.frame < 0 {
        return Err(ApiError::invalid("frame", "must be ≥ 0"));
    }
    let r = super::reconstructions::get_row(&state, reconstruction_id).await?;
    let mut meso = mesosurface::inputs(&state.db, &r).await?;
    if let Some(w) = &q.wing {
        if !meso.wings.iter().any(|m| &m.name == w) {
            return Err(ApiError::NotFound(format!(
                "reconstruction {reconstruction_id} has no wing {w:?}"
            )));
        }
        meso.wings.retain(|m| &m.name == w);
    }
    let recipe = mesosurface::frame_recipe(
        "meso-render",
        q.wing.as_deref().unwrap_or_default(),
        q.frame,
        level,
        &meso.key,
    );
    let blobs = state.blobs.clone();
    let frame = q.frame as usize;
    super::downloads::derived(
        &state,
        reconstruction_id,
        &recipe,
        "image/png",
        &headers,
        move |rec, wings| mesosurface::render(&blobs, rec, wings, &meso, frame, level),
    )
    .await
}
