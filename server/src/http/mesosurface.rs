//! The mesosurface (issue 10; METHOD.md "Mesosurface"; `nodus_recon::meso`): per wing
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

use axum::extract::State;
use axum::http::{HeaderMap, StatusCode};
use axum::response::Response;
use base64::Engine;
use nodus_recon::export::UpAxis;
use nodus_recon::fit::FitModel;
use nodus_recon::meso::{
    DisplacedMesh, HeightMap, HeightMapDescription, HeightSource, ImageToWing, MesoError,
    MesoWingTrack, ProceduralProfile, RestUv, RidgeFilter, RidgeImage, SpanProfiles, VenationStyle,
    animated_wings_glb, corrugation_sections, displace, mtl, obj_with_uv, venation_texture,
    vertex_heights,
};
use nodus_recon::pipeline::{Reconstruction, WingInput};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::dto::timestamp;
use super::error::{ApiError, ApiResult};
use super::extract::{AdminRole, AppJson, AppPath, AppQuery, Auth, IfMatch};
use super::{AppState, with_etag};
use crate::jobs::reconstruct::TemplateRef;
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

/// Deepest tessellation level of a mesosurface output (level 5 of a 16-marker cage is about
/// 25 000 quads per wing and frame).
const MAX_LEVEL: usize = 5;
/// Level of the rest surface the venation texture's UV map is computed on (fine enough that
/// the chord lines are within a fraction of a texel of the limit surface's).
const VENATION_LEVEL: usize = 4;
/// Largest texture side (texels).
const MAX_TEXTURE: usize = 4096;
/// Largest side (px) of an uploaded image (a PNG's header is checked before it is decoded, so
/// a small file cannot ask for gigabytes of pixels).
const MAX_IMAGE_SIDE: u32 = 8192;
/// The span fractions of Fig 10E.
const SECTION_SPANS: [f64; 3] = [0.3, 0.5, 0.7];

// ---------------------------------------------------------------------------------------------
// DTOs

/// Where a height map comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum HeightKind {
    /// A 16-bit grayscale PNG over UV (u root → tip across, v leading → trailing down).
    Png,
    /// Corrugation profiles z/c against x/c at span stations, as CSV `span,x_c,z_c`.
    Profiles,
    /// The built-in Kesel-like profile (`research/science.md` §2).
    Procedural,
}

impl HeightKind {
    fn as_str(self) -> &'static str {
        match self {
            Self::Png => "png",
            Self::Profiles => "profiles",
            Self::Procedural => "procedural",
        }
    }
}

/// A template's height map to store.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct HeightMapPut {
    pub kind: HeightKind,
    /// `png`: the PNG, base64.
    #[serde(default)]
    pub png_base64: Option<String>,
    /// `png`: mm per unit of sample value (e.g. 1/65535 for 1 mm over the full range).
    #[serde(default)]
    pub mm_per_unit: Option<f64>,
    /// `png`: height (mm) of sample value 0 (default 0).
    #[serde(default)]
    pub offset_mm: Option<f64>,
    /// `profiles`: the CSV text, header `span,x_c,z_c`.
    #[serde(default)]
    pub csv: Option<String>,
    /// `procedural`: parameters overriding the defaults (`veins`, `stations`,
    /// `peak_to_valley`, `aft_start`, `aft_fraction`, `fillet`).
    #[serde(default)]
    #[schema(value_type = Option<Object>)]
    pub procedural: Option<serde_json::Value>,
}

/// A template's stored height map.
#[derive(Debug, Serialize, ToSchema)]
pub struct HeightMapDto {
    pub template_id: i64,
    pub kind: HeightKind,
    /// The versioned description (`version` is its format; `kind` and its parameters).
    #[schema(value_type = Object)]
    pub description: serde_json::Value,
    /// Whether an uploaded file (PNG or CSV) is kept with it.
    pub has_file: bool,
    /// Uploads so far (1 on the first, +1 on every replacement).
    pub version: i64,
    pub updated_by: Option<i64>,
    pub updated_at: String,
}

/// A template's venation to compute and store.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct VenationPut {
    /// A top-down image of the wing (PNG, base64; veins darker than the membrane), root on
    /// the left and leading edge at the top, like the template.
    pub image_base64: String,
    /// Image scale (mm per px), > 0.
    pub mm_per_px: f64,
    /// Pixel (column, row) of the template's origin (x = y = 0).
    pub origin_px: [f64; 2],
    /// Ridge filter: `sato` (default) or `frangi`.
    #[serde(default)]
    pub filter: Option<RidgeFilterDto>,
    /// Ridge-filter scales (px, about vein half-widths); default 1, 2, 3.
    #[serde(default)]
    pub sigmas_px: Option<Vec<f64>>,
    /// Texture width (along u) × height (along v) in texels; default 1024 × 256.
    #[serde(default)]
    pub texture_size: Option<[usize; 2]>,
    /// Quantile of the ridge response that counts as a full vein (0, 1]; default 0.98.
    #[serde(default)]
    pub reference_quantile: Option<f64>,
    /// Opacity of bare membrane [0, 1]; default 0.2.
    #[serde(default)]
    pub membrane_alpha: Option<f64>,
}

/// The ridge filter that finds the veins.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum RidgeFilterDto {
    /// Sato tubeness.
    #[default]
    Sato,
    /// Frangi vesselness.
    Frangi,
}

/// What a venation texture was computed with.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct VenationParams {
    #[serde(default)]
    pub filter: RidgeFilterDto,
    pub mm_per_px: f64,
    pub origin_px: [f64; 2],
    pub sigmas_px: Vec<f64>,
    pub texture_size: [usize; 2],
    pub reference_quantile: f64,
    pub membrane_alpha: f64,
    /// Source image size (px).
    pub image_size: [usize; 2],
}

/// A template's stored venation.
#[derive(Debug, Serialize, ToSchema)]
pub struct VenationDto {
    pub template_id: i64,
    pub params: VenationParams,
    /// The template version the texture's UV map was computed on.
    pub template_version: i64,
    /// Uploads so far.
    pub version: i64,
    /// The texture (`GET` it for the RGBA PNG).
    pub texture_url: String,
    pub updated_by: Option<i64>,
    pub updated_at: String,
}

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
    let (desc, file) = checked_height(&req)?;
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
    super::frames::blob_response(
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

/// What the outputs of one reconstruction are made from, besides its result and templates:
/// per wing (in the reconstruction's template order) the height-map description and file
/// and the venation texture, as blob references; and the cache key naming them.
#[derive(Clone)]
pub(super) struct MesoInputs {
    wings: Vec<WingMeso>,
    /// Hex SHA-256 of every wing's height-map and venation versions (for derived recipes).
    key: String,
}

#[derive(Clone)]
struct WingMeso {
    name: String,
    height: Option<(HeightMapDescription, Option<String>)>,
    texture: Option<String>,
}

/// Loads a reconstruction's mesosurface inputs; 409 when no wing has a height map or
/// venation, or a venation texture was made on another template version.
pub(super) async fn meso_inputs(
    state: &AppState,
    r: &store::reconstructions::Reconstruction,
) -> ApiResult<MesoInputs> {
    let refs: Vec<TemplateRef> =
        serde_json::from_str(&r.templates_json).map_err(anyhow::Error::from)?;
    let mut wings = Vec::with_capacity(refs.len());
    let mut key = Sha256::new();
    for t in refs {
        let h = store::mesosurface::height_map(state.db.read(), t.id).await?;
        let v = store::mesosurface::venation(state.db.read(), t.id).await?;
        if let Some(v) = &v
            && v.template_version != t.version
        {
            return Err(ApiError::Conflict(format!(
                "the venation of wing {:?} was computed on template version {} but this \
                 reconstruction used version {}; upload the venation again",
                t.name, v.template_version, t.version
            )));
        }
        key.update(format!(
            "{}:h{}:v{};",
            t.id,
            h.as_ref().map_or(0, |h| h.version),
            v.as_ref().map_or(0, |v| v.version)
        ));
        let height = match h {
            Some(h) => Some((
                serde_json::from_str(&h.description_json).map_err(anyhow::Error::from)?,
                h.sha256,
            )),
            None => None,
        };
        wings.push(WingMeso {
            name: t.name,
            height,
            texture: v.map(|v| v.texture_sha256),
        });
    }
    if wings
        .iter()
        .all(|w| w.height.is_none() && w.texture.is_none())
    {
        return Err(ApiError::Conflict(
            "no wing template of this reconstruction has a height map or venation; PUT \
             /templates/{id}/height-map first"
                .into(),
        ));
    }
    Ok(MesoInputs {
        wings,
        key: crate::blobs::hex(&key.finalize()),
    })
}

/// One wing ready to displace: its UVs and heights on the level's tessellation, the
/// tessellator and the texture.
struct PreparedWing {
    name: String,
    template: nodus_recon::template::Template,
    uv: RestUv,
    heights: Vec<f64>,
    tessellator: nodus_recon::subdiv::Tessellator,
    texture_png: Option<Vec<u8>>,
}

impl PreparedWing {
    /// The displaced rest surface (the template as in Fig 10E), displaced along the rest's
    /// +z normal even for a mirrored template: then z = h itself, the corrugation height,
    /// dorsal-positive on every wing (flipping a mirrored one would only negate the axis).
    fn rest(&self) -> ApiResult<DisplacedMesh> {
        let rest = self.tessellator.evaluate(&self.template.vertices);
        displace(&rest, &self.uv, &self.heights).map_err(|e| ApiError::Internal(e.into()))
    }

    /// The displaced surface of frame `j` of `rec`, if the wing was fitted there.
    fn frame(&self, rec: &Reconstruction, j: usize) -> ApiResult<Option<DisplacedMesh>> {
        let Some(control) = rec
            .wing(&self.name)
            .and_then(|w| w.frames.get(j))
            .and_then(|f| f.fit.fitted())
            .map(|d| &d.control)
        else {
            return Ok(None);
        };
        // Dorsal normals on both sides: a mirrored (right-wing) template's +z is ventral, so
        // its tessellation is flipped before it is displaced (as the smooth surfaces are
        // before they are measured or exported).
        let t = self
            .tessellator
            .evaluate(control)
            .flipped_if(self.template.mirrored);
        displace(&t, &self.uv, &self.heights)
            .map(Some)
            .map_err(|e| ApiError::Internal(e.into()))
    }
}

/// The wings of `rec` prepared at `level` (blocking: reads blobs).
fn prepare(
    state_blobs: &crate::blobs::Blobs,
    rec: &Reconstruction,
    wings: &[WingInput],
    meso: &MesoInputs,
    level: usize,
) -> ApiResult<Vec<PreparedWing>> {
    let internal = |e: String| ApiError::Internal(anyhow::anyhow!(e));
    meso.wings
        .iter()
        .map(|m| {
            let input = wings
                .iter()
                .find(|w| w.name == m.name)
                .ok_or_else(|| internal(format!("no template for wing {:?}", m.name)))?;
            let model = FitModel::new(&input.template, rec.options.fit.to_fit_options())
                .map_err(|e| internal(e.to_string()))?;
            let tessellator = model
                .tessellator(level)
                .map_err(|e| internal(e.to_string()))?;
            let rest = tessellator.evaluate(&input.template.vertices);
            let uv = RestUv::from_rest(&rest).map_err(|e| {
                ApiError::Conflict(format!("wing {:?} has no usable rest surface: {e}", m.name))
            })?;
            let heights = match &m.height {
                None => vec![0.0; uv.uv.len()],
                Some((desc, sha)) => {
                    let file = match sha {
                        Some(sha) => Some(state_blobs.get(sha).map_err(anyhow::Error::from)?),
                        None => None,
                    };
                    let map = HeightMap::from_description(desc, file.as_deref())
                        .map_err(|e| internal(format!("stored height map of {:?}: {e}", m.name)))?;
                    vertex_heights(&uv, &map)
                }
            };
            let texture_png = match &m.texture {
                Some(sha) => Some(state_blobs.get(sha).map_err(anyhow::Error::from)?),
                None => None,
            };
            Ok(PreparedWing {
                name: m.name.clone(),
                template: input.template.clone(),
                uv,
                heights,
                tessellator,
                texture_png,
            })
        })
        .collect()
}

/// The tessellation level of a mesosurface output.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct MesoQuery {
    /// Tessellation level (1 … 5); the reconstruction's by default.
    pub level: Option<usize>,
}

/// The level to tessellate at: the one asked for, else the reconstruction's, within 1 … MAX.
fn level_of(rec: &Reconstruction, level: Option<usize>) -> usize {
    level.unwrap_or(rec.options.level).clamp(1, MAX_LEVEL)
}

/// 404 for a frame index beyond the reconstruction's frames.
fn check_frame(rec: &Reconstruction, frame: usize) -> ApiResult<()> {
    if frame >= rec.frames {
        return Err(ApiError::NotFound(format!(
            "frame {frame} is beyond the reconstruction's {} frames",
            rec.frames
        )));
    }
    Ok(())
}

/// The cache recipe of a per-frame mesosurface file: its kind, a hash of the wing asked for
/// (empty: all), the frame, the level asked for (0: the reconstruction's) and the inputs' key.
fn frame_recipe(kind: &str, wing: &str, frame: i64, level: Option<usize>, key: &str) -> String {
    format!(
        "{kind}:{}:f{frame}:L{}:{key}",
        crate::blobs::hex(&Sha256::digest(wing.as_bytes())),
        level.map_or(0, |l| l),
    )
}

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
    let meso = meso_inputs(&state, &r).await?;
    let rate = store::trials::get(state.db.read(), r.trial_id)
        .await?
        .map(|t| t.frame_rate_hz);
    let recipe = format!("meso-glb:L{}:{}", level.map_or(0, |l| l), meso.key);
    let blobs = state.blobs.clone();
    super::results::derived(
        &state,
        reconstruction_id,
        &recipe,
        "model/gltf-binary",
        &headers,
        move |rec, wings| {
            let level = level_of(rec, level);
            let rate = rate
                .or(rec.options.frame_rate_hz)
                .filter(|r| *r > 0.0)
                .unwrap_or(1.0);
            let prepared = prepare(&blobs, rec, wings, &meso, level)?;
            let vertices = prepared.iter().map(|w| w.uv.uv.len()).sum();
            check_glb_cost(vertices, rec.frames, level)?;
            let tracks = prepared
                .iter()
                .map(|w| {
                    Ok(MesoWingTrack {
                        name: w.name.clone(),
                        frames: (0..rec.frames)
                            .map(|j| w.frame(rec, j))
                            .collect::<ApiResult<_>>()?,
                        texture_png: w.texture_png.clone(),
                    })
                })
                .collect::<ApiResult<Vec<_>>>()?;
            animated_wings_glb(&tracks, rate, rec.first_frame, up_axis(rec))
                .map_err(|e| ApiError::Conflict(format!("no surfaces to export: {e}")))
        },
    )
    .await
}

/// Most vertex-frames (tessellation vertices × frames, over all wings) an animated
/// mesosurface may hold: every one costs a displaced position and normal while the file is
/// built (~100 bytes with the mesh around it), so 4·10⁶ keeps one request near 400 MB. The
/// default demo (4 wings, level 3, 48 frames) is ~3·10⁵; level 5 of 1000 frames was 10⁸ and
/// took the server down at 9.4 GB (issue 19, defect 2).
const MAX_GLB_VERTEX_FRAMES: usize = 4_000_000;

/// 422 on `level` when an animated glTF of `vertices` (all wings' tessellations at `level`)
/// over `frames` frames would pass [`MAX_GLB_VERTEX_FRAMES`]: checked once the tessellation
/// is known, before any frame is displaced.
fn check_glb_cost(vertices: usize, frames: usize, level: usize) -> ApiResult<()> {
    let cost = vertices.saturating_mul(frames);
    if cost > MAX_GLB_VERTEX_FRAMES {
        return Err(ApiError::invalid(
            "level",
            format!(
                "level {level} is {vertices} vertices × {frames} frames = {cost} vertex-frames, \
                 more than the {MAX_GLB_VERTEX_FRAMES} one glTF may hold; ask a lower level"
            ),
        ));
    }
    Ok(())
}

/// The trial's up axis as glTF needs it (as `wings.glb`).
fn up_axis(rec: &Reconstruction) -> UpAxis {
    nodus_recon::pipeline::meshes::nearest_axis(rec.options.up)
}

/// Which wing and frame the OBJ bundle or picture shows.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct FrameQuery {
    /// 0-based frame index.
    pub frame: i64,
    /// Tessellation level (1 … 5); the reconstruction's by default.
    pub level: Option<usize>,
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
    let meso = meso_inputs(&state, &r).await?;
    if !meso.wings.iter().any(|w| w.name == wing) {
        return Err(ApiError::NotFound(format!(
            "reconstruction {reconstruction_id} has no wing {wing:?}"
        )));
    }
    let recipe = frame_recipe("meso-zip", &wing, q.frame, level, &meso.key);
    let blobs = state.blobs.clone();
    let frame = q.frame as usize;
    super::results::derived(
        &state,
        reconstruction_id,
        &recipe,
        "application/zip",
        &headers,
        move |rec, wings| {
            check_frame(rec, frame)?;
            let level = level_of(rec, level);
            let mut only = meso.clone();
            only.wings.retain(|w| w.name == wing);
            let w = prepare(&blobs, rec, wings, &only, level)?
                .pop()
                .ok_or_else(|| ApiError::Internal(anyhow::anyhow!("wing vanished")))?;
            let mesh = w.frame(rec, frame)?.ok_or_else(|| {
                ApiError::Conflict(format!("wing {wing:?} was not fitted in frame {frame}"))
            })?;
            let stem = crate::figures::file_part(&wing);
            let (mtl_name, png_name) = (format!("{stem}.mtl"), format!("{stem}.png"));
            let obj = obj_with_uv(&mesh, &wing, Some((&mtl_name, "venation")));
            let texture_ref = w.texture_png.as_ref().map(|_| png_name.as_str());
            let mut files = vec![
                (format!("{stem}.obj"), obj.into_bytes()),
                (mtl_name.clone(), mtl("venation", texture_ref).into_bytes()),
            ];
            if let Some(png) = &w.texture_png {
                files.push((png_name, png.clone()));
            }
            Ok(crate::exports::zip_of(&files).map_err(anyhow::Error::from)?)
        },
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
    let meso = meso_inputs(state, &r).await?;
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
    super::results::derived(
        state,
        reconstruction_id,
        &recipe,
        media,
        headers,
        move |rec, wings| {
            let mut only = meso.clone();
            only.wings.retain(|w| w.name == wing);
            if only.wings.iter().all(|w| w.height.is_none()) {
                return Err(ApiError::Conflict(format!(
                    "wing {wing:?} has no height map: its sections would be flat"
                )));
            }
            // Sections need a fine mesh whatever the run's level: at level 5 the quads of a
            // 16-marker cage are ~0.1 mm across a 7 mm chord, finer than a pleat's fillet.
            let level = MAX_LEVEL;
            let w = prepare(&blobs, rec, wings, &only, level)?
                .pop()
                .ok_or_else(|| ApiError::Internal(anyhow::anyhow!("wing vanished")))?;
            let rest = w.rest()?;
            let sections = corrugation_sections(
                &rest,
                &w.uv.chord,
                w.template.vertices.len(),
                &w.template.edge_tags,
                &SECTION_SPANS,
            )
            .map_err(|e| ApiError::Internal(e.into()))?;
            let svg = crate::figures::fig10e::svg(&wing, &sections)
                .map_err(|e| ApiError::Internal(anyhow::anyhow!(e)))?;
            if svg_out {
                return Ok(svg.into_bytes());
            }
            Ok(crate::figures::Figure::from_svg("fig10e", svg)
                .map_err(|e| ApiError::Internal(anyhow::anyhow!(e)))?
                .png)
        },
    )
    .await
}

/// Which frame (and optionally wing) the picture shows.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct RenderQuery {
    /// 0-based frame index.
    pub frame: i64,
    /// One wing (a template name); all wings fitted in the frame by default.
    pub wing: Option<String>,
    /// Tessellation level (1 … 5); the reconstruction's by default.
    pub level: Option<usize>,
}

/// Picture size of `render.png` (px).
pub const RENDER_SIZE: [usize; 2] = [960, 720];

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
    let mut meso = meso_inputs(&state, &r).await?;
    if let Some(w) = &q.wing {
        if !meso.wings.iter().any(|m| &m.name == w) {
            return Err(ApiError::NotFound(format!(
                "reconstruction {reconstruction_id} has no wing {w:?}"
            )));
        }
        meso.wings.retain(|m| &m.name == w);
    }
    let recipe = frame_recipe(
        "meso-render",
        q.wing.as_deref().unwrap_or_default(),
        q.frame,
        level,
        &meso.key,
    );
    let blobs = state.blobs.clone();
    let frame = q.frame as usize;
    super::results::derived(
        &state,
        reconstruction_id,
        &recipe,
        "image/png",
        &headers,
        move |rec, wings| {
            check_frame(rec, frame)?;
            let level = level_of(rec, level);
            let prepared = prepare(&blobs, rec, wings, &meso, level)?;
            let mut meshes = Vec::new();
            for w in &prepared {
                if let Some(m) = w.frame(rec, frame)? {
                    let texture = match &w.texture_png {
                        Some(png) => Some(
                            nodus_recon::meso::RgbaTexture::from_png(png)
                                .map_err(|e| ApiError::Internal(e.into()))?,
                        ),
                        None => None,
                    };
                    meshes.push((m, texture));
                }
            }
            if meshes.is_empty() {
                return Err(ApiError::Conflict(format!(
                    "no wing was fitted in frame {frame}"
                )));
            }
            let scene: Vec<nodus_recon::meso::render::SceneMesh> = meshes
                .iter()
                .map(|(m, t)| nodus_recon::meso::render::SceneMesh {
                    mesh: m,
                    texture: t.as_ref(),
                })
                .collect();
            let image = nodus_recon::meso::render::render(
                &scene,
                &nodus_recon::meso::render::View::oblique(rec.options.up, RENDER_SIZE),
            );
            Ok(image.to_png())
        },
    )
    .await
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The demo's animated glTF passes; level 5 of 1000 frames (issue 19's 9.4 GB) does not.
    #[test]
    fn glb_cost_is_bounded_before_any_frame_is_displaced() {
        assert!(check_glb_cost(4 * 1_600, 48, 3).is_ok());
        let e = check_glb_cost(4 * 25_000, 1000, 5).unwrap_err();
        assert!(matches!(e, ApiError::Validation(ref f) if f[0].field == "level"));
        assert!(check_glb_cost(usize::MAX, 2, 5).is_err());
    }
}
