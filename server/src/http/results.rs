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
use nodus_recon::accuracy::{self, FrameScore, FrameSurface, Method, SegmentedView, SummaryRow};
use nodus_recon::export::{GlbOptions, glb};
use nodus_recon::fit::FitModel;
use nodus_recon::pipeline::RigidOutcome;
use nodus_recon::pipeline::{self, Reconstruction, Surfaces, WingInput};
use nodus_recon::raster::Mask;
use serde::Deserialize;
use sha2::{Digest, Sha256};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::error::{ApiError, ApiResult};
use super::extract::{AppPath, AppQuery, Auth};
use crate::figures;
use crate::jobs::reconstruct::TemplateRef;
use crate::store;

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
    /// The `paper` rigid baseline (METHOD.md).
    Paper,
    /// The `best-fit` rigid baseline.
    BestFit,
}

/// Options of the glTF export.
#[derive(Debug, Deserialize, IntoParams)]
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
            (String = "image/svg+xml"), (Vec<u8> = "image/png")),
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
    let (name, ext) = file
        .rsplit_once('.')
        .filter(|(n, e)| {
            ["fig6", "fig7", "fig8", "fig9", "fig10e"].contains(n) && ["svg", "png"].contains(e)
        })
        .ok_or_else(|| {
            ApiError::NotFound(format!(
                "no figure {file:?}: the figures are fig6 … fig9 and fig10e, as .svg or .png"
            ))
        })?;
    if name == "fig10e" {
        return super::mesosurface::fig10e(&state, reconstruction_id, ext, q.wing, &headers).await;
    }
    let media = if ext == "svg" {
        "image/svg+xml"
    } else {
        "image/png"
    };
    let recipe = format!("figure:{name}.{ext}:{}", q.wing);
    let (name, ext, wing) = (name.to_owned(), ext.to_owned(), q.wing.clone());
    derived(
        &state,
        reconstruction_id,
        &recipe,
        media,
        &headers,
        move |rec, wings| {
            if !rec.wings.iter().any(|w| w.name == wing) {
                return Err(ApiError::NotFound(format!(
                    "reconstruction {reconstruction_id} has no wing {wing:?}"
                )));
            }
            let made = figures::adapt::from_reconstruction(rec, wings)
                .map_err(|e| ApiError::Internal(anyhow::anyhow!(e)))?;
            let Some(w) = made.wings.iter().find(|w| w.wing == wing) else {
                let reason = made
                    .skipped
                    .iter()
                    .find(|(n, _)| *n == wing)
                    .map_or("no stroke analysis", |(_, r)| r.as_str());
                return Err(ApiError::Conflict(format!(
                    "wing {wing:?} has no figures: {reason}"
                )));
            };
            let fig = w
                .render()
                .map_err(|e| ApiError::Internal(anyhow::anyhow!(e)))?
                .into_iter()
                .find(|f| f.name == name)
                .ok_or_else(|| ApiError::Internal(anyhow::anyhow!("figure {name} not rendered")))?;
            Ok(if ext == "svg" {
                fig.svg.into_bytes()
            } else {
                fig.png
            })
        },
    )
    .await
}

/// The reconstruction's wings as binary glTF 2.0: one mesh per wing, one morph target per
/// fitted frame, an animation `trial` playing them at the trial's frame rate (metres, +Y up,
/// limit normals; see `nodus_recon::export::glb`). `?baseline=paper` or `best-fit` gives the
/// rigid baselines' surfaces instead of the deformable fit.
#[utoipa::path(get, path = "/reconstructions/{reconstruction_id}/wings.glb", tag = "jobs",
    params(("reconstruction_id" = i64, Path, description = "The reconstruction's id"), GlbQuery),
    responses(
        (status = 200, description = "The surfaces", content((Vec<u8> = "model/gltf-binary")),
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
    let baseline = q.baseline.unwrap_or_default();
    let surfaces = match baseline {
        BaselineDto::Deformable => Surfaces::Deformable,
        BaselineDto::Paper => Surfaces::Paper,
        BaselineDto::BestFit => Surfaces::BestFit,
    };
    let recipe = format!("glb:{surfaces:?}");
    let trial_rate = {
        let r = super::jobs::get_row(&state, reconstruction_id).await?;
        store::trials::get(state.db.read(), r.trial_id)
            .await?
            .map(|t| t.frame_rate_hz)
    };
    derived(
        &state,
        reconstruction_id,
        &recipe,
        "model/gltf-binary",
        &headers,
        move |rec, wings| {
            let rate = trial_rate
                .or(rec.options.frame_rate_hz)
                .filter(|r| *r > 0.0)
                .unwrap_or(1.0);
            let view = pipeline::export_view_of(rec, wings, rate, surfaces)
                .map_err(|e| ApiError::Internal(anyhow::anyhow!(e)))?;
            glb(&view, &GlbOptions::default())
                .map_err(|e| ApiError::Conflict(format!("no surfaces to export: {e}")))
        },
    )
    .await
}

/// Serves the derived blob of `recipe` for a reconstruction, making it first with `make`
/// (on a blocking thread, from the stored result and the templates it was made with).
pub(super) async fn derived<F>(
    state: &AppState,
    reconstruction_id: i64,
    recipe: &str,
    media: &'static str,
    headers: &HeaderMap,
    make: F,
) -> ApiResult<Response>
where
    F: FnOnce(&Reconstruction, &[WingInput]) -> ApiResult<Vec<u8>> + Send + 'static,
{
    let r = super::jobs::get_row(state, reconstruction_id).await?;
    if let Some(sha) = store::frames::derived(state.db.read(), &r.result_sha256, recipe).await? {
        return super::frames::blob_response(state, &sha, media, "no-cache", headers).await;
    }
    let wings = templates_used(state, &r).await?;
    let (blobs, result) = (state.blobs.clone(), r.result_sha256.clone());
    let (sha, len, fresh) = tokio::task::spawn_blocking(move || -> ApiResult<_> {
        let bytes = blobs.get(&result).map_err(anyhow::Error::from)?;
        let rec: Reconstruction = serde_json::from_slice(&bytes).map_err(anyhow::Error::from)?;
        let out = make(&rec, &wings)?;
        let digest = Sha256::digest(&out);
        let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
        let fresh = !blobs.contains(&hex);
        let sha = blobs.put(&out).map_err(anyhow::Error::from)?;
        Ok((sha, out.len() as i64, fresh))
    })
    .await
    .map_err(anyhow::Error::from)??;
    let stored = async {
        let mut tx = state.db.begin_write().await?;
        store::images::insert_blob(&mut tx, &sha, len, media).await?;
        store::frames::insert_derived(&mut tx, &r.result_sha256, recipe, &sha).await?;
        tx.commit().await
    }
    .await;
    if let Err(e) = stored {
        if fresh {
            let _ = std::fs::remove_file(state.blobs.path(&sha));
        }
        return Err(e.into());
    }
    super::frames::blob_response(state, &sha, media, "no-cache", headers).await
}

/// The wing templates a reconstruction was made with, as pipeline inputs; 409 if one has
/// changed (or gone) since, because its surfaces could then not be reproduced.
pub(super) async fn templates_used(
    state: &AppState,
    r: &store::reconstructions::Reconstruction,
) -> ApiResult<Vec<WingInput>> {
    templates_of(&state.db, r).await
}

/// [`templates_used`] from the database alone (for jobs).
pub(crate) async fn templates_of(
    db: &store::Db,
    r: &store::reconstructions::Reconstruction,
) -> ApiResult<Vec<WingInput>> {
    let refs: Vec<TemplateRef> =
        serde_json::from_str(&r.templates_json).map_err(anyhow::Error::from)?;
    let mut wings = Vec::with_capacity(refs.len());
    for t in refs {
        let row = store::templates::get(db.read(), t.id).await?;
        let row = match row {
            Some(row) if row.version == t.version => row,
            Some(row) => {
                return Err(ApiError::Conflict(format!(
                    "wing template {:?} is at version {} but this reconstruction used version {}; \
                     reconstruct again",
                    t.name, row.version, t.version
                )));
            }
            None => {
                return Err(ApiError::Conflict(format!(
                    "wing template {:?} (id {}) has been deleted since this reconstruction",
                    t.name, t.id
                )));
            }
        };
        let template = serde_json::from_str(&row.template_json).map_err(anyhow::Error::from)?;
        wings.push(WingInput {
            name: row.name,
            template,
        });
    }
    Ok(wings)
}

// ---------------------------------------------------------------------------------------------
// Accuracy against expert masks

/// One scored view: a wing's surface by one method against the expert mask of one camera
/// and frame.
#[derive(Debug, serde::Serialize, ToSchema)]
pub struct ViewScoreDto {
    pub wing: String,
    pub camera_id: i64,
    /// The trial frame (0-based): the mask's camera frame minus the camera's whole-frame
    /// offset (as the reconstruction recorded it), the frame whose clicks were made on the
    /// image the expert traced.
    pub frame: i64,
    /// The camera frame the mask was traced on.
    pub camera_frame: i64,
    /// The trial time the mask shows, frames: camera frame − offset. Off `frame` by up to ½
    /// with a sub-frame offset, when the surface is interpolated between `frame` and its
    /// neighbour on that side.
    pub time_frames: f64,
    /// `deformable`, `rigid-paper` or `rigid-best-fit`.
    pub method: String,
    pub true_positive: u64,
    pub false_positive: u64,
    pub false_negative: u64,
    /// a_t = TP / (TP + FP + FN); null when neither mask has a pixel.
    pub accuracy: Option<f64>,
    /// Projected area / face-on area of the surface in this camera.
    pub area_ratio: f64,
    /// Below 30 % of face-on: reported, not counted in Table 2.
    pub edge_on: bool,
}

/// One row of Table 2: a wing and method, over the segmented frames.
#[derive(Debug, serde::Serialize, ToSchema)]
pub struct Table2RowDto {
    pub wing: String,
    pub method: String,
    /// Segmented frames with at least one counted view.
    pub frames: usize,
    /// Mean and sample s.d. of the per-frame a_t (eq. 3 summed over the frame's counted views).
    pub mean: Option<f64>,
    pub sd: Option<f64>,
    /// Mean a_t over the counted views.
    pub view_mean: Option<f64>,
    pub views_counted: usize,
    pub views_flagged: usize,
    pub frames_flagged: usize,
}

/// A reconstruction's accuracy against the trial's expert masks.
#[derive(Debug, serde::Serialize, ToSchema)]
pub struct AccuracyDto {
    pub reconstruction_id: i64,
    /// Masks the trial has (each scored for every method that has a surface in its frame).
    pub masks: usize,
    pub table2: Vec<Table2RowDto>,
    pub views: Vec<ViewScoreDto>,
}

/// The view to draw as a Fig 4-style classification image.
#[derive(Debug, Deserialize, IntoParams)]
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
    Ok(([(header::CONTENT_TYPE, "text/csv")], accuracy_csv_text(&a)).into_response())
}

/// The per-view scores as CSV (`accuracy.csv`).
pub(crate) fn accuracy_csv_text(a: &AccuracyDto) -> String {
    let mut out = String::from(
        "wing,camera_id,frame,method,true_positive_px,false_positive_px,false_negative_px,accuracy,area_ratio,edge_on,camera_frame,time_frames\n",
    );
    for v in &a.views {
        out.push_str(&format!(
            "{},{},{},{},{},{},{},{},{:.6},{},{},{}\n",
            v.wing,
            v.camera_id,
            v.frame,
            v.method,
            v.true_positive,
            v.false_positive,
            v.false_negative,
            v.accuracy.map_or("NaN".into(), |x| format!("{x:.6}")),
            v.area_ratio,
            v.edge_on,
            v.camera_frame,
            v.time_frames
        ));
    }
    out
}

/// A Fig 4-style classification image of one view: true positives light grey, false
/// positives black, false negatives dark grey, the rest white (PNG at the camera's size).
#[utoipa::path(get, path = "/reconstructions/{reconstruction_id}/classification.png", tag = "jobs",
    params(("reconstruction_id" = i64, Path, description = "The reconstruction's id"), ClassificationQuery),
    responses(
        (status = 200, description = "The image", content((Vec<u8> = "image/png"))),
        (status = 404, description = "No such reconstruction, mask or surface", body = super::error::Problem),
        (status = 409, description = "A wing template changed since", body = super::error::Problem),
    ))]
async fn classification_png(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(reconstruction_id): AppPath<i64>,
    AppQuery(q): AppQuery<ClassificationQuery>,
) -> ApiResult<Response> {
    let inputs = accuracy_inputs(&state.db, &state.blobs, reconstruction_id).await?;
    let png = tokio::task::spawn_blocking(move || -> ApiResult<Vec<u8>> {
        let k = inputs
            .cameras
            .iter()
            .position(|&c| c == q.camera_id)
            .ok_or_else(|| {
                ApiError::NotFound(format!(
                    "camera {} is not in this reconstruction's calibration",
                    q.camera_id
                ))
            })?;
        let (_, view, mask) = inputs
            .masks
            .iter()
            .find(|(w, v, _)| *w == q.wing && v.camera == k && v.frame as i64 == q.frame)
            .ok_or_else(|| {
                ApiError::NotFound(format!(
                    "no expert mask of {} in camera {} at trial frame {}",
                    q.wing, q.camera_id, q.frame
                ))
            })?;
        let method = match q.baseline.unwrap_or_default() {
            BaselineDto::Deformable => Method::Deformable,
            BaselineDto::Paper => Method::RigidPaper,
            BaselineDto::BestFit => Method::RigidBestFit,
        };
        let control = inputs.control_for(&q.wing, view, method).ok_or_else(|| {
            ApiError::NotFound(format!(
                "{} has no {} surface at frame {}",
                q.wing,
                method.as_str(),
                q.frame
            ))
        })?;
        let tess = inputs.tessellator(&q.wing)?;
        let (vertices, triangles) = accuracy::tessellate(&tess, &control);
        let projected = accuracy::project_mask(
            &inputs.views[k],
            &vertices,
            &triangles,
            mask.width(),
            mask.height(),
        );
        let rgb = accuracy::classification_image(&projected, mask);
        encode_rgb(mask.width(), mask.height(), &rgb)
    })
    .await
    .map_err(anyhow::Error::from)??;
    Ok(([(header::CONTENT_TYPE, "image/png")], png).into_response())
}

/// What scoring needs: the reconstruction, its templates, the calibration's cameras (DLTs in
/// the upper-left, 0-based convention) and the trial's masks.
struct AccuracyInputs {
    rec: Reconstruction,
    wings: Vec<WingInput>,
    cameras: Vec<i64>,
    /// Per camera: its DLT and lens profile, upper-left 0-based px.
    views: Vec<accuracy::ViewCamera>,
    /// (wing, view, pixels) of the masks that fall on a reconstructed frame.
    masks: Vec<(String, SegmentedViewOwned, Mask)>,
    /// Every mask of the trial.
    masks_total: usize,
}

/// A mask's place: camera index into [`AccuracyInputs::cameras`], the trial frame it belongs
/// to (its camera frame minus the camera's whole-frame offset), the camera frame it was traced
/// on, and the trial time it shows (camera frame − offset; `recon::sync`).
#[derive(Clone, Copy)]
struct SegmentedViewOwned {
    camera: usize,
    frame: usize,
    camera_frame: i64,
    time: f64,
}

impl AccuracyInputs {
    /// The control points of `wing`'s surface by `method` at trial frame `frame`.
    fn control_at(
        &self,
        wing: &str,
        frame: usize,
        method: Method,
    ) -> Option<Vec<nalgebra::Vector3<f64>>> {
        let f = self.rec.wing(wing)?.frames.get(frame)?;
        let control = match method {
            Method::Deformable => f.fit.fitted().map(|d| d.control.clone()),
            Method::RigidPaper => rigid(&f.paper),
            Method::RigidBestFit => rigid(&f.best_fit),
        }?;
        Some(
            control
                .iter()
                .map(|p| nalgebra::Vector3::from(*p))
                .collect(),
        )
    }

    /// The control points of `wing`'s surface by `method` at the time of the mask `view`: its
    /// trial frame, or with a sub-frame offset between that frame and its neighbour on the
    /// mask's side (`recon::sync::surface_at`); `None` where a needed frame has no such
    /// surface.
    fn control_for(
        &self,
        wing: &str,
        view: &SegmentedViewOwned,
        method: Method,
    ) -> Option<Vec<nalgebra::Vector3<f64>>> {
        let at = self.control_at(wing, view.frame, method)?;
        let s = view.frame as f64 - view.time;
        if s == 0.0 {
            return Some(at);
        }
        let other = if s > 0.0 {
            view.frame.checked_sub(1)?
        } else {
            view.frame + 1
        };
        let neighbour = self.control_at(wing, other, method)?;
        Some(nodus_recon::sync::surface_at(&neighbour, &at, s))
    }

    fn tessellator(&self, wing: &str) -> ApiResult<nodus_recon::subdiv::Tessellator> {
        let input = self
            .wings
            .iter()
            .find(|w| w.name == wing)
            .ok_or_else(|| ApiError::Conflict(format!("no template for wing {wing:?}")))?;
        let model = FitModel::new(&input.template, self.rec.options.fit.to_fit_options())
            .map_err(|e| ApiError::Internal(anyhow::anyhow!(e)))?;
        model
            .tessellator(self.rec.options.level)
            .map_err(|e| ApiError::Internal(anyhow::anyhow!(e)))
    }
}

fn rigid(r: &RigidOutcome) -> Option<Vec<[f64; 3]>> {
    match r {
        RigidOutcome::Fitted { control, .. } => Some(control.clone()),
        RigidOutcome::NotFitted { .. } => None,
    }
}

async fn accuracy_inputs(
    db: &store::Db,
    blobs: &crate::blobs::Blobs,
    reconstruction_id: i64,
) -> ApiResult<AccuracyInputs> {
    let r = store::reconstructions::get(db.read(), reconstruction_id)
        .await?
        .ok_or_else(|| ApiError::not_found("reconstruction", reconstruction_id))?;
    let wings = templates_of(db, &r).await?;
    let cal = super::calibrations::load_from(db, r.calibration_id).await?;
    let cameras: Vec<i64> = cal.cams.iter().map(|c| c.camera_id).collect();
    let views = (0..cameras.len()).map(|k| cal.view_camera(k)).collect();
    let (rows, _) = {
        let mut conn = db.read().acquire().await?;
        store::frames::list_masks(&mut conn, r.trial_id, store::Window::all()).await?
    };
    let masks_total = rows.len();
    let (blobs, result) = (blobs.clone(), r.result_sha256.clone());
    let cams = cameras.clone();
    tokio::task::spawn_blocking(move || -> ApiResult<AccuracyInputs> {
        let bytes = blobs.get(&result).map_err(anyhow::Error::from)?;
        let rec: Reconstruction = serde_json::from_slice(&bytes).map_err(anyhow::Error::from)?;
        let mut masks = Vec::new();
        for m in rows {
            let Some(camera) = cams.iter().position(|&c| c == m.camera_id) else {
                continue;
            };
            // The frame offsets the reconstruction was made with (none recorded: all 0), so
            // that its accuracy depends on its own inputs only. Masks on camera frames outside
            // the reconstructed trial frames have no surface.
            let offset = rec
                .options
                .frame_offsets
                .get(camera)
                .copied()
                .unwrap_or(0.0);
            let (frame, time) = nodus_recon::sync::trial_frame_of(m.frame, offset);
            let Ok(frame) = usize::try_from(frame) else {
                continue;
            };
            if frame >= rec.frames {
                continue;
            }
            let png = blobs.get(&m.sha256).map_err(anyhow::Error::from)?;
            let mask = decode_mask(&png)?;
            masks.push((
                m.wing,
                SegmentedViewOwned {
                    camera,
                    frame,
                    camera_frame: m.frame,
                    time,
                },
                mask,
            ));
        }
        Ok(AccuracyInputs {
            rec,
            wings,
            masks_total,
            cameras: cams,
            views,
            masks,
        })
    })
    .await
    .map_err(anyhow::Error::from)?
}

async fn score_all(state: &AppState, reconstruction_id: i64) -> ApiResult<AccuracyDto> {
    score(&state.db, &state.blobs, reconstruction_id).await
}

/// [`score_all`] from the database and blobs alone (for jobs).
pub(crate) async fn score(
    db: &store::Db,
    blobs: &crate::blobs::Blobs,
    reconstruction_id: i64,
) -> ApiResult<AccuracyDto> {
    let inputs = accuracy_inputs(db, blobs, reconstruction_id).await?;
    tokio::task::spawn_blocking(move || -> ApiResult<AccuracyDto> {
        let mut scores: Vec<FrameScore> = Vec::new();
        for w in &inputs.rec.wings {
            let mine = || inputs.masks.iter().filter(|(name, _, _)| *name == w.name);
            if mine().next().is_none() {
                continue;
            }
            let tess = inputs.tessellator(&w.name)?;
            // Masks at a trial frame's own time share that frame's surfaces.
            let views: Vec<SegmentedView> = mine()
                .filter(|(_, v, _)| v.time == v.frame as f64)
                .map(|(_, v, mask)| SegmentedView {
                    camera: v.camera,
                    frame: v.frame,
                    mask,
                })
                .collect();
            let methods = [Method::Deformable, Method::RigidPaper, Method::RigidBestFit];
            let inputs = &inputs;
            let controls: Vec<(usize, Method, Vec<nalgebra::Vector3<f64>>)> = (0..w.frames.len())
                .filter(|j| views.iter().any(|v| v.frame == *j))
                .flat_map(|j| {
                    methods
                        .into_iter()
                        .filter_map(move |m| Some((j, m, inputs.control_at(&w.name, j, m)?)))
                })
                .collect();
            let surfaces: Vec<FrameSurface> = controls
                .iter()
                .map(|(frame, method, control)| FrameSurface {
                    frame: *frame,
                    method: *method,
                    control,
                })
                .collect();
            let rec = accuracy::WingReconstruction {
                wing: &w.name,
                tessellator: &tess,
                surfaces,
            };
            scores.extend(accuracy::accuracy_for(&rec, &inputs.views, &views));
            // Masks of cameras with a sub-frame offset: the surface at their own time.
            for (_, v, mask) in mine().filter(|(_, v, _)| v.time != v.frame as f64) {
                for method in methods {
                    let Some(control) = inputs.control_for(&w.name, v, method) else {
                        continue;
                    };
                    let (vertices, triangles) = accuracy::tessellate(&tess, &control);
                    scores.push(FrameScore {
                        wing: w.name.clone(),
                        camera: v.camera,
                        frame: v.frame,
                        method,
                        score: accuracy::score_view(
                            &inputs.views[v.camera],
                            &vertices,
                            &triangles,
                            mask,
                        ),
                    });
                }
            }
        }
        let table2 = accuracy::table2(&scores)
            .into_iter()
            .map(table_row)
            .collect();
        let view_of = |s: &FrameScore| {
            inputs
                .masks
                .iter()
                .find(|(w, v, _)| *w == s.wing && v.camera == s.camera && v.frame == s.frame)
                .map(|(_, v, _)| *v)
                .expect("every score is of a mask")
        };
        let views = scores
            .iter()
            .map(|s| (s, view_of(s)))
            .map(|(s, v)| ViewScoreDto {
                wing: s.wing.clone(),
                camera_id: inputs.cameras[s.camera],
                frame: s.frame as i64,
                camera_frame: v.camera_frame,
                time_frames: v.time,
                method: s.method.as_str().into(),
                true_positive: s.score.counts.true_positive as u64,
                false_positive: s.score.counts.false_positive as u64,
                false_negative: s.score.counts.false_negative as u64,
                accuracy: s.score.accuracy,
                area_ratio: s.score.area_ratio,
                edge_on: s.score.edge_on,
            })
            .collect();
        Ok(AccuracyDto {
            reconstruction_id,
            masks: inputs.masks_total,
            table2,
            views,
        })
    })
    .await
    .map_err(anyhow::Error::from)?
}

fn table_row(r: SummaryRow) -> Table2RowDto {
    Table2RowDto {
        wing: r.wing,
        method: r.method.as_str().into(),
        frames: r.frames,
        mean: r.mean,
        sd: r.sd,
        view_mean: r.view_mean,
        views_counted: r.views_counted,
        views_flagged: r.views_flagged,
        frames_flagged: r.frames_flagged,
    }
}

/// A stored mask PNG (8-bit grey, 0 background, 255 wing) as pixels.
fn decode_mask(png_bytes: &[u8]) -> ApiResult<Mask> {
    let img = image::load_from_memory_with_format(png_bytes, image::ImageFormat::Png)
        .map_err(anyhow::Error::from)?
        .into_luma8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    Ok(Mask::from_bytes(w, h, img.as_raw()))
}

fn encode_rgb(width: usize, height: usize, rgb: &[u8]) -> ApiResult<Vec<u8>> {
    let img = image::RgbImage::from_raw(width as u32, height as u32, rgb.to_vec())
        .ok_or_else(|| anyhow::anyhow!("classification image of the wrong size"))?;
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .map_err(anyhow::Error::from)?;
    Ok(out.into_inner())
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
            (String = "image/svg+xml"), (Vec<u8> = "image/png"))),
        (status = 404, description = "No such aggregate, figure or wing", body = super::error::Problem),
        (status = 409, description = "The wing has no stroke analysis to time the figure", body = super::error::Problem),
    ))]
async fn aggregate_figure(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath((aggregate_id, file)): AppPath<(i64, String)>,
    AppQuery(q): AppQuery<FigureQuery>,
) -> ApiResult<Response> {
    let (name, ext) = file
        .rsplit_once('.')
        .filter(|(n, e)| ["fig7", "fig8"].contains(n) && ["svg", "png"].contains(e))
        .map(|(n, e)| (n.to_owned(), e.to_owned()))
        .ok_or_else(|| {
            ApiError::NotFound(format!(
                "no aggregate figure {file:?}: they are fig7 and fig8, as .svg or .png"
            ))
        })?;
    let a = store::aggregates::get(state.db.read(), aggregate_id)
        .await?
        .ok_or_else(|| ApiError::not_found("aggregate", aggregate_id))?;
    let first = store::aggregates::members(state.db.read(), aggregate_id)
        .await?
        .first()
        .copied()
        .ok_or_else(|| ApiError::Conflict(format!("aggregate {aggregate_id} has no members")))?;
    let timing = super::jobs::get_row(&state, first).await?;
    let (blobs, wing) = (state.blobs.clone(), q.wing);
    let (agg_sha, rec_sha) = (a.result_sha256.clone(), timing.result_sha256.clone());
    let bytes = tokio::task::spawn_blocking(move || -> ApiResult<Vec<u8>> {
        let agg: nodus_recon::aggregate::Aggregate =
            serde_json::from_slice(&blobs.get(&agg_sha).map_err(anyhow::Error::from)?)
                .map_err(anyhow::Error::from)?;
        if !agg.metrics.iter().any(|m| m.wing == wing) {
            return Err(ApiError::NotFound(format!(
                "aggregate {aggregate_id} has no wing {wing:?}"
            )));
        }
        let rec: Reconstruction =
            serde_json::from_slice(&blobs.get(&rec_sha).map_err(anyhow::Error::from)?)
                .map_err(anyhow::Error::from)?;
        let (camber, twist) = figures::adapt::aggregate_series(&agg, &rec, &wing)
            .map_err(|e| ApiError::Conflict(e.to_string()))?;
        let svg = if name == "fig7" {
            figures::fig7::svg(&camber)
        } else {
            figures::fig8::svg(&twist)
        }
        .map_err(|e| ApiError::Internal(anyhow::anyhow!(e)))?;
        if ext == "svg" {
            return Ok(svg.into_bytes());
        }
        let fig = figures::Figure::from_svg("aggregate", svg)
            .map_err(|e| ApiError::Internal(anyhow::anyhow!(e)))?;
        Ok(fig.png)
    })
    .await
    .map_err(anyhow::Error::from)??;
    let media = if file.ends_with(".svg") {
        "image/svg+xml"
    } else {
        "image/png"
    };
    Ok(([(header::CONTENT_TYPE, media)], bytes).into_response())
}
