//! Downloads of a reconstruction: export archives (one zip of everything, made by an `export`
//! job, [`crate::exports`]; aggregates have them too) and single mesh files of one wing (OBJ, PLY, VTK of one frame,
//! the control points as CSV), made on request and cached as derived blobs.

use axum::Json;
use axum::body::Bytes;
use axum::extract::State;
use axum::http::{HeaderMap, HeaderValue, header};
use axum::response::Response;
use nodus_recon::pipeline;
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::dto::timestamp;
use super::error::{ApiError, ApiResult};
use super::extract::{AppPath, AppQuery, Auth, OperatorRole, parse_json};
use super::jobs::JobDto;
use super::results::BaselineDto;
use crate::domain::meshes::{self, MeshFile, MeshRequest};
use crate::exports::{Entry, ExportOptions, MeshFormat, SurfaceKind};
use crate::jobs::{JobError, Submission};
use crate::store;

/// The routes of this module.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(exports_create))
        .routes(routes!(aggregate_exports_create))
        .routes(routes!(exports_get))
        .routes(routes!(exports_download))
        .routes(routes!(mesh_get))
}

/// Which surfaces an export holds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "kebab-case")]
pub enum SurfacesChoice {
    Deformable,
    Paper,
    BestFit,
    /// The deformable fit and both rigid baselines (the default).
    #[default]
    All,
}

/// What an export holds; every field is optional. The default is the tables, every surface
/// kind's control points and animated glTF, and the figures.
#[derive(Debug, Default, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ExportRequest {
    /// `deformable`, `paper`, `best-fit` or `all` (default).
    pub surfaces: Option<SurfacesChoice>,
    /// Mesh formats: any of `obj`, `ply`, `vtk` (one file per wing, frame and surface kind)
    /// and `glb` (the whole trial, animated); default `["glb"]`. An empty list leaves meshes
    /// out (control points stay).
    pub formats: Option<Vec<MeshFormat>>,
    /// Figs 6–9 per wing as SVG (default true).
    pub figures: Option<bool>,
}

impl ExportRequest {
    fn options(self) -> ExportOptions {
        let all = ExportOptions::default();
        let surfaces = match self.surfaces.unwrap_or_default() {
            SurfacesChoice::Deformable => vec![SurfaceKind::Deformable],
            SurfacesChoice::Paper => vec![SurfaceKind::Paper],
            SurfacesChoice::BestFit => vec![SurfaceKind::BestFit],
            SurfacesChoice::All => all.surfaces,
        };
        ExportOptions {
            surfaces,
            formats: self.formats.unwrap_or(all.formats),
            figures: self.figures.unwrap_or(all.figures),
        }
        .canonical()
    }
}

/// The options an export was made with.
#[derive(Debug, Serialize, ToSchema)]
pub struct ExportOptionsDto {
    pub surfaces: Vec<SurfaceKind>,
    pub formats: Vec<MeshFormat>,
    pub figures: bool,
}

/// A stored export archive.
#[derive(Debug, Serialize, ToSchema)]
pub struct ExportDto {
    pub id: i64,
    /// What was exported: a reconstruction, or an aggregate.
    pub reconstruction_id: Option<i64>,
    pub aggregate_id: Option<i64>,
    /// The job that made it.
    pub job_id: i64,
    pub options: ExportOptionsDto,
    /// Whether the reconstruction (aggregate) was stale when exported (its README says so).
    pub stale: bool,
    /// Why, when stale.
    pub stale_reasons: Vec<String>,
    /// The archive's size and SHA-256 (its download's ETag).
    pub size_bytes: i64,
    pub sha256: String,
    /// The archive's files, in order.
    pub files: Vec<Entry>,
    /// Where to download the zip.
    pub download_url: String,
    pub created_at: String,
}

/// Exports a reconstruction as one zip in the background: README (contents, units, input
/// versions), `reconstruction.json`, the metrics, stroke, planes and markers tables, per wing
/// the control points and the surfaces of every frame (OBJ, PLY, VTK with ParaView `.series`
/// indices), an animated glTF per surface kind, Figs 6–9 (SVG) and the accuracy against the
/// trial's expert masks when it has some. The body is optional (default: everything).
/// Answers 202 with the job; once it succeeds, its `result_url` is the export. Asking again
/// with the same options while nothing changed (the reconstruction's staleness, the trial's
/// masks) returns the earlier job and its stored archive. Stale reconstructions can be
/// exported: the README says why they are stale.
#[utoipa::path(post, path = "/reconstructions/{reconstruction_id}/exports", tag = "jobs",
    params(("reconstruction_id" = i64, Path, description = "The reconstruction's id")),
    request_body = Option<ExportRequest>,
    responses(
        (status = 202, description = "Queued (or the earlier job with the same options and inputs)",
         body = JobDto,
         headers(("Location" = String, description = "The job's URL"))),
        (status = 404, description = "No such reconstruction", body = super::error::Problem),
        (status = 422, description = "An option is not valid", body = super::error::Problem),
    ))]
async fn exports_create(
    State(state): State<AppState>,
    auth: Auth<OperatorRole>,
    AppPath(reconstruction_id): AppPath<i64>,
    headers: HeaderMap,
    body: Bytes,
) -> ApiResult<Response> {
    let req: ExportRequest = optional_json(&headers, &body)?;
    let r = super::reconstructions::get_row(&state, reconstruction_id).await?;
    let payload = crate::jobs::export::plan(&state.db, &r, req.options())
        .await
        .map_err(|e| match e {
            JobError::Invalid(m) => ApiError::Internal(anyhow::anyhow!(m)),
            other => ApiError::Internal(anyhow::anyhow!(other.to_string())),
        })?;
    enqueue(&state, &auth, r.trial_id, &payload.key, &payload).await
}

/// A body that may be absent (or `null`): the defaults; otherwise JSON.
fn optional_json<T: serde::de::DeserializeOwned + Default>(
    headers: &HeaderMap,
    body: &Bytes,
) -> ApiResult<T> {
    if body.iter().all(u8::is_ascii_whitespace) {
        return Ok(T::default());
    }
    let is_json = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split(';').next())
        .is_some_and(|m| {
            let m = m.trim().to_ascii_lowercase();
            m == "application/json" || m.ends_with("+json")
        });
    if !is_json {
        return Err(ApiError::UnsupportedMediaType(
            "expected no body, or one with Content-Type: application/json".into(),
        ));
    }
    Ok(parse_json::<Option<T>>(body)?.unwrap_or_default())
}

/// Enqueues an export job (or finds the one with the same key) and answers 202.
async fn enqueue<P: Serialize>(
    state: &AppState,
    auth: &Auth<OperatorRole>,
    trial_id: i64,
    key: &str,
    payload: &P,
) -> ApiResult<Response> {
    let tx = state.db.begin_write().await?;
    let job = Submission {
        kind: "export",
        key,
        payload,
        trial_id,
        created_by: auth.user.user_id,
    };
    super::jobs::submit(state, tx, job).await
}

/// What an aggregate's export holds.
#[derive(Debug, Default, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AggregateExportRequest {
    /// Figs 7–8 per wing with error bars (default true).
    pub figures: Option<bool>,
}

/// Exports an aggregate as one zip in the background: README (members, operators,
/// staleness), `aggregate.json`, the pooled metrics and marker spread tables, and per wing
/// Figs 7–8 with error bars (SVG). Body optional. Answers 202 with the job; the same request
/// while nothing changed returns the earlier job and its stored archive.
#[utoipa::path(post, path = "/aggregates/{aggregate_id}/exports", tag = "jobs",
    params(("aggregate_id" = i64, Path, description = "The aggregate's id")),
    request_body = Option<AggregateExportRequest>,
    responses(
        (status = 202, description = "Queued (or the earlier job with the same options)",
         body = JobDto,
         headers(("Location" = String, description = "The job's URL"))),
        (status = 404, description = "No such aggregate", body = super::error::Problem),
        (status = 422, description = "An option is not valid", body = super::error::Problem),
    ))]
async fn aggregate_exports_create(
    State(state): State<AppState>,
    auth: Auth<OperatorRole>,
    AppPath(aggregate_id): AppPath<i64>,
    headers: HeaderMap,
    body: Bytes,
) -> ApiResult<Response> {
    let req: AggregateExportRequest = optional_json(&headers, &body)?;
    let a = store::aggregates::get(state.db.read(), aggregate_id)
        .await?
        .ok_or_else(|| ApiError::not_found("aggregate", aggregate_id))?;
    let payload = crate::jobs::export::plan_aggregate(&state.db, &a, req.figures.unwrap_or(true))
        .await
        .map_err(|e| ApiError::Internal(anyhow::anyhow!(e.to_string())))?;
    enqueue(&state, &auth, a.trial_id, &payload.key, &payload).await
}

async fn export_row(state: &AppState, export_id: i64) -> ApiResult<store::exports::Export> {
    store::exports::get(state.db.read(), export_id)
        .await?
        .ok_or_else(|| ApiError::not_found("export", export_id))
}

/// One export archive: what it holds, whether its reconstruction was stale, and where to
/// download it.
#[utoipa::path(get, path = "/exports/{export_id}", tag = "jobs",
    params(("export_id" = i64, Path, description = "The export's id")),
    responses(
        (status = 200, description = "The export", body = ExportDto),
        (status = 404, description = "No such export", body = super::error::Problem),
    ))]
async fn exports_get(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(export_id): AppPath<i64>,
) -> ApiResult<Json<ExportDto>> {
    let e = export_row(&state, export_id).await?;
    let options: ExportOptions =
        serde_json::from_str(&e.options_json).map_err(anyhow::Error::from)?;
    let stale_reasons: Vec<String> =
        serde_json::from_str(&e.stale_reasons_json).map_err(anyhow::Error::from)?;
    Ok(Json(ExportDto {
        id: e.export_id,
        reconstruction_id: e.reconstruction_id,
        aggregate_id: e.aggregate_id,
        job_id: e.job_id,
        options: ExportOptionsDto {
            surfaces: options.surfaces,
            formats: options.formats,
            figures: options.figures,
        },
        stale: !stale_reasons.is_empty(),
        stale_reasons,
        size_bytes: e.size_bytes,
        sha256: e.zip_sha256,
        files: serde_json::from_str(&e.files_json).map_err(anyhow::Error::from)?,
        download_url: format!("/api/v1/exports/{}/download", e.export_id),
        created_at: timestamp(e.created_at),
    }))
}

/// The export's zip, with a strong ETag (its SHA-256; 304 on `If-None-Match`).
#[utoipa::path(get, path = "/exports/{export_id}/download", tag = "jobs",
    params(("export_id" = i64, Path, description = "The export's id"),
           ("If-None-Match" = Option<String>, Header, description = "An ETag the client has")),
    responses(
        (status = 200, description = "The archive", content((super::dto::Binary = "application/zip")),
         headers(("ETag" = String, description = "The archive's SHA-256"),
                 ("Content-Disposition" = String, description = "attachment; its file name"))),
        (status = 304, description = "The client's copy is current"),
        (status = 404, description = "No such export", body = super::error::Problem),
    ))]
async fn exports_download(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(export_id): AppPath<i64>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let e = export_row(&state, export_id).await?;
    let mut res = super::downloads::blob_response(
        &state,
        &e.zip_sha256,
        "application/zip",
        "no-cache",
        &headers,
    )
    .await?;
    let of = match (e.reconstruction_id, e.aggregate_id) {
        (Some(r), _) => format!("reconstruction-{r}"),
        (None, Some(a)) => format!("aggregate-{a}"),
        (None, None) => "export".to_owned(),
    };
    let name = format!(
        "attachment; filename=\"nodus-{of}-export-{}.zip\"",
        e.export_id
    );
    res.headers_mut().insert(
        header::CONTENT_DISPOSITION,
        HeaderValue::from_str(&name).map_err(anyhow::Error::from)?,
    );
    Ok(res)
}

/// Which frame and surfaces a mesh file holds.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct MeshQuery {
    /// The trial frame number (1-based, as in the tables). Required for OBJ, PLY and VTK;
    /// for the control-point CSV it keeps only that frame (default: every frame).
    pub frame: Option<i64>,
    /// `deformable` (default), `paper` or `best-fit`.
    #[param(inline)]
    pub surfaces: Option<BaselineDto>,
}

/// One wing's surface in one frame as `{wing}.obj` (model/obj), `{wing}.ply`
/// (application/x-ply) or `{wing}.vtk` (application/x-vtk, legacy polydata), in mm in the
/// world frame with unit limit normals; or `{wing}-control.csv`, its control points
/// (`wing,frame,vertex,x_mm,y_mm,z_mm`). `?surfaces=paper` or `best-fit` gives a rigid
/// baseline. Strong ETag; 304 on `If-None-Match`.
#[utoipa::path(get, path = "/reconstructions/{reconstruction_id}/meshes/{file}", tag = "jobs",
    params(("reconstruction_id" = i64, Path, description = "The reconstruction's id"),
           ("file" = String, Path, description = "`{wing}.obj`, `{wing}.ply`, `{wing}.vtk` or `{wing}-control.csv`"),
           ("If-None-Match" = Option<String>, Header, description = "An ETag the client has"),
           MeshQuery),
    responses(
        (status = 200, description = "The file", content(
            (String = "model/obj"), (String = "application/x-ply"),
            (String = "application/x-vtk"), (String = "text/csv")),
         headers(("ETag" = String, description = "The file's SHA-256"))),
        (status = 304, description = "The client's copy is current"),
        (status = 404, description = "No such reconstruction, wing or format, or no surface at that frame", body = super::error::Problem),
        (status = 409, description = "A wing template changed since; reconstruct again", body = super::error::Problem),
        (status = 422, description = "The frame is missing or out of range", body = super::error::Problem),
    ))]
async fn mesh_get(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath((reconstruction_id, file)): AppPath<(i64, String)>,
    AppQuery(q): AppQuery<MeshQuery>,
    headers: HeaderMap,
) -> ApiResult<Response> {
    let mesh = MeshFile::parse(&file)?;
    if mesh.format.is_some() && q.frame.is_none() {
        return Err(ApiError::invalid(
            "frame",
            "a single-frame mesh needs ?frame= (the trial frame number, 1-based)",
        ));
    }
    let surfaces: pipeline::Surfaces = q.surfaces.unwrap_or_default().into();
    let r = super::reconstructions::get_row(&state, reconstruction_id).await?;
    let recipe = format!("mesh:{surfaces:?}:{file}:{:?}", q.frame);
    let media = mesh.media();
    let req = MeshRequest {
        reconstruction_id,
        file: mesh,
        frame: q.frame,
        surfaces,
        trial_rate: meshes::trial_rate(&state.db, &r).await?,
    };
    super::downloads::derived(
        &state,
        reconstruction_id,
        &recipe,
        media,
        &headers,
        move |rec, wings| meshes::mesh(rec, wings, &req),
    )
    .await
}
