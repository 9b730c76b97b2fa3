//! What a reconstruction shows, made on request from its stored result and the wing templates
//! it was made with: the paper's Figs 6–9 per wing (SVG or PNG, [`crate::figures`]) and the
//! surfaces of the whole trial as binary glTF (the deformable fit or a rigid baseline,
//! [`nodus_recon::export::glb`]); and their accuracy against the trial's expert masks (the
//! paper's Table 2 and Fig 4, [`nodus_recon::accuracy`]).
//!
//! Both are deterministic functions of (result, templates, request), so each is rendered once
//! and kept as a derived blob (`derived_image`, keyed by the result's SHA-256 and a recipe
//! naming the request); later requests are served from the blob with a strong ETag. A
//! template edited since the reconstruction was made can no longer reproduce its surfaces:
//! that answers 409 (reconstruct again), never a picture of the wrong surface.

use axum::extract::State;
use axum::http::{HeaderMap, header};
use axum::response::{IntoResponse, Response};
use nodus_recon::accuracy::Method;
use nodus_recon::pipeline::Surfaces;
use serde::Deserialize;
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::downloads::derived;
use super::error::{ApiError, ApiResult};
use super::extract::{AppPath, AppQuery, Auth};
use crate::domain::figures::{self, FigureFile};
pub use crate::domain::scoring::{AccuracyDto, Table2RowDto, ViewScoreDto};
use crate::domain::{meshes, scoring};

/// The routes of this module.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(figure_get))
        .routes(routes!(wings_glb))
        .routes(routes!(accuracy_json))
        .routes(routes!(accuracy_csv))
        .routes(routes!(classification_png))
        .routes(routes!(aggregate_figure))
}

/// Which wing a figure shows.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct FigureQuery {
    /// The wing (a template name of the reconstruction).
    pub wing: String,
}

/// Which surfaces the glTF holds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "kebab-case")]
pub enum BaselineDto {
    /// The per-frame deformable fit (the default).
    #[default]
    Deformable,
    /// The `paper` rigid baseline (docs/method.md, "Fit").
    Paper,
    /// The `best-fit` rigid baseline.
    BestFit,
}

/// Options of the glTF export.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct GlbQuery {
    /// `deformable` (default), `paper` or `best-fit`.
    #[param(inline)]
    pub baseline: Option<BaselineDto>,
}

/// One of the paper's figures of one wing of a reconstruction: `fig6` camber lines per cut,
/// `fig7` camber ratio and `fig8` twist through the stroke (reversal dashed), `fig9` the wing
/// coloured by signed distance to its least-squares plane (colour bar in mm), `fig10e` the
/// corrugation sections at 30/50/70 % span of the template's mesosurface (its height map);
/// as `.svg` or `.png` (the same picture).
#[utoipa::path(get, path = "/reconstructions/{reconstruction_id}/figures/{file}", tag = "jobs",
    params(("reconstruction_id" = i64, Path, description = "The reconstruction's id"),
           ("file" = String, Path, description = "`fig6`…`fig9` or `fig10e` with `.svg` or `.png`"),
           FigureQuery),
    responses(
        (status = 200, description = "The figure", content(
            (String = "image/svg+xml"), (super::dto::Binary = "image/png")),
         headers(("ETag" = String, description = "The figure's SHA-256"))),
        (status = 304, description = "The client's copy is current"),
        (status = 404, description = "No such reconstruction, figure or wing", body = super::error::Problem),
        (status = 409, description = "A wing template changed since; reconstruct again, or the wing has no stroke analysis to plot (fig6–9) or no height map (fig10e)", body = super::error::Problem),
    ))]
async fn figure_get(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath((reconstruction_id, file)): AppPath<(i64, String)>,
    AppQuery(q): AppQuery<FigureQuery>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let fig =
        FigureFile::parse(&file, &["fig6", "fig7", "fig8", "fig9", "fig10e"]).ok_or_else(|| {
            ApiError::NotFound(format!(
                "no figure {file:?}: the figures are fig6 … fig9 and fig10e, as .svg or .png"
            ))
        })?;
    if fig.name == "fig10e" {
        let ext = &fig.ext;
        return super::mesosurface::fig10e(&state, reconstruction_id, ext, q.wing, &headers).await;
    }
    let recipe = format!("figure:{}.{}:{}", fig.name, fig.ext, q.wing);
    let media = fig.media();
    derived(
        &state,
        reconstruction_id,
        &recipe,
        media,
        &headers,
        move |rec, wings| figures::of_reconstruction(rec, wings, reconstruction_id, &q.wing, &fig),
    )
    .await
}

impl From<BaselineDto> for Surfaces {
    fn from(b: BaselineDto) -> Self {
        match b {
            BaselineDto::Deformable => Surfaces::Deformable,
            BaselineDto::Paper => Surfaces::Paper,
            BaselineDto::BestFit => Surfaces::BestFit,
        }
    }
}

/// The reconstruction's wings as binary glTF 2.0: one mesh per wing, one morph target per
/// fitted frame, an animation `trial` playing them at the trial's frame rate (metres, +Y up,
/// limit normals; see `nodus_recon::export::glb`). `?baseline=paper` or `best-fit` gives the
/// rigid baselines' surfaces instead of the deformable fit.
#[utoipa::path(get, path = "/reconstructions/{reconstruction_id}/wings.glb", tag = "jobs",
    params(("reconstruction_id" = i64, Path, description = "The reconstruction's id"), GlbQuery),
    responses(
        (status = 200, description = "The surfaces", content((super::dto::Binary = "model/gltf-binary")),
         headers(("ETag" = String, description = "The file's SHA-256"))),
        (status = 304, description = "The client's copy is current"),
        (status = 404, description = "No such reconstruction", body = super::error::Problem),
        (status = 409, description = "A wing template changed since, or nothing was fitted", body = super::error::Problem),
    ))]
async fn wings_glb(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(reconstruction_id): AppPath<i64>,
    AppQuery(q): AppQuery<GlbQuery>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let surfaces: Surfaces = q.baseline.unwrap_or_default().into();
    let recipe = format!("glb:{surfaces:?}");
    let r = super::reconstructions::get_row(&state, reconstruction_id).await?;
    let rate = meshes::trial_rate(&state.db, &r).await?;
    let media = "model/gltf-binary";
    derived(
        &state,
        reconstruction_id,
        &recipe,
        media,
        &headers,
        move |rec, wings| meshes::wings_glb(rec, wings, surfaces, rate),
    )
    .await
}

// ---------------------------------------------------------------------------------------------
// Accuracy against expert masks

/// The view to draw as a Fig 4-style classification image.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct ClassificationQuery {
    pub wing: String,
    pub camera_id: i64,
    /// 0-based frame index.
    pub frame: i64,
    /// `deformable` (default), `paper` or `best-fit`.
    #[param(inline)]
    pub baseline: Option<BaselineDto>,
}

/// Accuracy of the reconstruction against every expert mask of its trial, for the deformable
/// fit and both rigid baselines: per view TP, FP, FN and a_t = TP/(TP+FP+FN), the limit surface
/// (the run's tessellation level) projected with the camera's DLT and rasterized at pixel
/// centres; and the paper's Table 2 per wing (mean ± s.d. over the segmented frames; views
/// below 30 % of their face-on area are reported but not counted).
#[utoipa::path(get, path = "/reconstructions/{reconstruction_id}/accuracy", tag = "jobs",
    params(("reconstruction_id" = i64, Path, description = "The reconstruction's id")),
    responses(
        (status = 200, description = "Per-view scores and Table 2", body = AccuracyDto),
        (status = 404, description = "No such reconstruction", body = super::error::Problem),
        (status = 409, description = "A wing template changed since", body = super::error::Problem),
    ))]
async fn accuracy_json(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(reconstruction_id): AppPath<i64>,
) -> ApiResult<Response> {
    let scored = score_all(&state, reconstruction_id).await?;
    let body = serde_json::to_vec(&scored).map_err(anyhow::Error::from)?;
    Ok(([(header::CONTENT_TYPE, "application/json")], body).into_response())
}

/// [`accuracy_json`]'s per-view scores as a tidy CSV, one row per wing, camera, frame and
/// method.
#[utoipa::path(get, path = "/reconstructions/{reconstruction_id}/accuracy.csv", tag = "jobs",
    params(("reconstruction_id" = i64, Path, description = "The reconstruction's id")),
    responses(
        (status = 200, description = "Per-view scores", body = String, content_type = "text/csv"),
        (status = 404, description = "No such reconstruction", body = super::error::Problem),
        (status = 409, description = "A wing template changed since", body = super::error::Problem),
    ))]
async fn accuracy_csv(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(reconstruction_id): AppPath<i64>,
) -> ApiResult<Response> {
    let a = score_all(&state, reconstruction_id).await?;
    Ok((
        [(header::CONTENT_TYPE, "text/csv")],
        scoring::accuracy_csv_text(&a),
    )
        .into_response())
}

/// A Fig 4-style classification image of one view: true positives light grey, false
/// positives black, false negatives dark grey, the rest white (PNG at the camera's size).
#[utoipa::path(get, path = "/reconstructions/{reconstruction_id}/classification.png", tag = "jobs",
    params(("reconstruction_id" = i64, Path, description = "The reconstruction's id"), ClassificationQuery),
    responses(
        (status = 200, description = "The image", content((super::dto::Binary = "image/png"))),
        (status = 404, description = "No such reconstruction, mask or surface", body = super::error::Problem),
        (status = 409, description = "A wing template changed since", body = super::error::Problem),
    ))]
async fn classification_png(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(reconstruction_id): AppPath<i64>,
    AppQuery(q): AppQuery<ClassificationQuery>,
) -> ApiResult<Response> {
    let inputs = scoring::inputs(&state.db, &state.blobs, reconstruction_id).await?;
    let method = match q.baseline.unwrap_or_default() {
        BaselineDto::Deformable => Method::Deformable,
        BaselineDto::Paper => Method::RigidPaper,
        BaselineDto::BestFit => Method::RigidBestFit,
    };
    let png = tokio::task::spawn_blocking(move || {
        scoring::classification(&inputs, &q.wing, q.camera_id, q.frame, method)
    })
    .await
    .map_err(anyhow::Error::from)??;
    Ok(([(header::CONTENT_TYPE, "image/png")], png).into_response())
}

async fn score_all(state: &AppState, reconstruction_id: i64) -> ApiResult<AccuracyDto> {
    Ok(scoring::accuracy(&state.db, &state.blobs, reconstruction_id).await?)
}

// ---------------------------------------------------------------------------------------------
// Aggregates

/// Fig 7 (camber ratio) or Fig 8 (twist) of one wing of an aggregate across operators: the
/// mean per frame and cut with ± s.d. error bars, on the stroke timing of the aggregate's first
/// member reconstruction; `.svg` or `.png`.
#[utoipa::path(get, path = "/aggregates/{aggregate_id}/figures/{file}", tag = "jobs",
    params(("aggregate_id" = i64, Path, description = "The aggregate's id"),
           ("file" = String, Path, description = "`fig7` or `fig8` with `.svg` or `.png`"),
           FigureQuery),
    responses(
        (status = 200, description = "The figure", content(
            (String = "image/svg+xml"), (super::dto::Binary = "image/png"))),
        (status = 404, description = "No such aggregate, figure or wing", body = super::error::Problem),
        (status = 409, description = "The wing has no stroke analysis to time the figure", body = super::error::Problem),
    ))]
async fn aggregate_figure(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath((aggregate_id, file)): AppPath<(i64, String)>,
    AppQuery(q): AppQuery<FigureQuery>,
) -> ApiResult<Response> {
    let fig = FigureFile::parse(&file, &["fig7", "fig8"]).ok_or_else(|| {
        ApiError::NotFound(format!(
            "no aggregate figure {file:?}: they are fig7 and fig8, as .svg or .png"
        ))
    })?;
    let media = fig.media();
    let bytes =
        figures::aggregate_figure(&state.db, &state.blobs, aggregate_id, q.wing, fig).await?;
    Ok(([(header::CONTENT_TYPE, media)], bytes).into_response())
}
