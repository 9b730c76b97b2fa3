//! Reconstructions: submitting one (202 + `Location` of its job; the request's fit settings
//! and sufficiency criteria validated here), and reading them with their input versions,
//! stale flag, metrics CSV and result JSON.

use axum::Json;
use axum::extract::{OriginalUri, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use nodus_recon::pipeline::FitSettings;
use nodus_recon::pipeline::UncertaintyOptions;
use nodus_recon::pipeline::sufficiency::Criteria;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::dto::{PageQuery, Paginated, timestamp};
use super::error::{ApiError, ApiResult, FieldError};
use super::extract::{AppJson, AppPath, AppQuery, Auth, OperatorRole};
use super::jobs::{JobDto, submit};
use super::{AppState, trial_page};
use crate::auth::Role;
use crate::jobs::Submission;
use crate::jobs::reconstruct::{Inputs, Judged, Settings};
use crate::store;

/// The routes of this module but the submission, which [`super::jobs::router`] lists first.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(reconstructions_list))
        .routes(routes!(reconstructions_get))
        .routes(routes!(reconstructions_metrics))
        .routes(routes!(reconstructions_json))
}

/// What to reconstruct a digitization with. Every field is optional; `{}` reconstructs with
/// the trial's newest calibration and the defaults.
#[derive(Debug, Default, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ReconstructRequest {
    /// The calibration; by default the trial's newest.
    pub calibration_id: Option<i64>,
    /// The deformable fit's settings (`nodus reconstruct --lambda --lambda-rule --huber-k
    /// --huber-rule`); fields left out keep their defaults.
    #[schema(value_type = Option<FitSettingsDto>)]
    pub fit: Option<serde_json::Value>,
    /// When the result counts as sufficient; fields left out keep their defaults.
    #[schema(value_type = Option<SufficiencyDto>)]
    pub sufficiency: Option<Criteria>,
    /// Posterior (and as many prior) draws per wing-frame for the metrics' s.d. and
    /// identifiability columns (`nodus reconstruct --uncertainty-draws`; 0 to 256, default 8;
    /// 0 leaves them empty).
    #[schema(minimum = 0, maximum = 256, example = 8)]
    pub uncertainty_draws: Option<u32>,
}

/// The deformable fit's settings (`nodus_recon::pipeline::FitSettings`, README "How the fit
/// sets λ and Huber's k"), stored in the reconstruction's `inputs.options.fit`. They are
/// passed to the pipeline as they are: a field or rule value the pipeline does not know is a
/// 422 naming it (and listing what it knows).
#[derive(ToSchema)]
#[allow(dead_code)] // The wire description only: requests are parsed into `FitSettings`.
pub struct FitSettingsDto {
    /// Thin-plate weight λ (> 0, dimensionless; default 0.1); with the `noise-scaled` rule,
    /// its value at the reference marker noise; with `cp`, `reml` and `gcv`, where the
    /// per-wing choice starts.
    pub lambda: Option<f64>,
    /// How λ is set: `cp` (default: per wing, the minimum of Mallows' C_p over its frames with
    /// the trial's marker noise), `reml`, `gcv` (per wing, without the noise), `noise-scaled`
    /// (λ·(σ̂/σ_ref)², clamped) or `fixed`; any other rule the pipeline offers, by its name.
    #[schema(value_type = Option<String>, example = "fixed")]
    pub lambda_rule: Option<String>,
    /// Huber threshold k, mm (> 0; default 0.25); with the `noise-scaled` rule, the smallest
    /// k (raised to 2.795 σ̂). Use a large number to disable Huber.
    pub huber_k_mm: Option<f64>,
    /// How k is set: `noise-scaled` (default: max(k, 2.795 σ̂)) or `fixed`; any other rule
    /// the pipeline offers, by its name.
    #[schema(value_type = Option<String>, example = "noise-scaled")]
    pub huber_rule: Option<String>,
    /// Frames with fewer visible markers are not fitted (≥ 3; default 4).
    pub min_markers: Option<u32>,
    /// Convergence: largest control-vertex move, mm (> 0; default 1e-6).
    pub tolerance_mm: Option<f64>,
    /// Iteration cap (≥ 1; default 100).
    pub max_iterations: Option<u32>,
    /// Couple neighbouring frames by the temporal prior (`nodus reconstruct --temporal`;
    /// default false): the second time difference of each wing's smooth bending components
    /// is penalized, its weight chosen by C_p (docs/method.md, "Smoothing"; README "The
    /// temporal prior").
    pub temporal: Option<bool>,
}

/// When a reconstruction counts as sufficient
/// (`nodus_recon::pipeline::sufficiency::Criteria`): each wing must have fitted at least
/// `min_fitted_fraction` of its frames with ≥ `min_markers` markers, and at least one. A
/// reconstruction that fails this succeeds flagged `insufficient` and is never pooled; one
/// with no fitted wing-frame at all fails. Click noise above `max_click_noise_px` is a
/// warning.
#[derive(ToSchema)]
#[allow(dead_code)] // The wire description only: requests are parsed into `Criteria`.
pub struct SufficiencyDto {
    /// In [0, 1]; default 0.5.
    pub min_fitted_fraction: Option<f64>,
    /// A frame counts when the wing has at least this many markers with a position (≥ 1;
    /// default 4).
    pub min_markers: Option<u32>,
    /// Click noise σ̂ above this is a warning, px (> 0; default 3).
    pub max_click_noise_px: Option<f64>,
}

/// The fit settings of a request: the defaults with the given fields replaced, parsed by the
/// pipeline's own type (so its rules and fields are the ones accepted), then range-checked.
///
/// # Errors
/// 422 naming `fit.<field>`: an unknown field, a wrong type or unknown rule, or a value out
/// of range (λ, k, tolerance ≤ 0 or not finite; fewer than 3 markers; no iteration).
fn fit_settings(fit: Option<&serde_json::Value>) -> ApiResult<FitSettings> {
    let Some(fit) = fit.filter(|v| !v.is_null()) else {
        return Ok(FitSettings::default());
    };
    let Some(given) = fit.as_object() else {
        return Err(ApiError::invalid("fit", "must be an object"));
    };
    let defaults = serde_json::to_value(FitSettings::default()).map_err(anyhow::Error::from)?;
    let known: Vec<&String> = defaults
        .as_object()
        .map(|m| m.keys().collect())
        .unwrap_or_default();
    let unknown: Vec<FieldError> = given
        .keys()
        .filter(|k| !known.contains(k))
        .map(|k| FieldError {
            field: format!("fit.{k}"),
            reason: format!(
                "unknown field; the fit settings are {}",
                known
                    .iter()
                    .map(|k| format!("`{k}`"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        })
        .collect();
    if !unknown.is_empty() {
        return Err(ApiError::Validation(unknown));
    }
    let parsed: FitSettings = serde_path_to_error::deserialize(fit).map_err(|e| {
        let field = format!("fit.{}", e.path());
        ApiError::invalid(field, e.into_inner().to_string())
    })?;
    let mut bad = Vec::new();
    let mut check = |ok: bool, field: &str, reason: &str| {
        if !ok {
            bad.push(FieldError {
                field: format!("fit.{field}"),
                reason: reason.to_owned(),
            });
        }
    };
    let positive = |x: f64| x > 0.0 && x.is_finite();
    check(
        positive(parsed.lambda),
        "lambda",
        "must be a finite number > 0",
    );
    check(
        positive(parsed.huber_k_mm),
        "huber_k_mm",
        "must be a finite number > 0",
    );
    check(
        parsed.min_markers >= 3,
        "min_markers",
        "must be at least 3 (rigid alignment)",
    );
    check(
        positive(parsed.tolerance_mm),
        "tolerance_mm",
        "must be a finite number > 0",
    );
    check(
        parsed.max_iterations >= 1,
        "max_iterations",
        "must be at least 1",
    );
    if bad.is_empty() {
        Ok(parsed)
    } else {
        Err(ApiError::Validation(bad))
    }
}

/// The request's settings, validated (422 naming the field).
fn request_settings(req: &ReconstructRequest) -> ApiResult<Settings> {
    let fit = fit_settings(req.fit.as_ref())?;
    let sufficiency = req.sufficiency.unwrap_or_default();
    sufficiency
        .validate()
        .map_err(|e| ApiError::invalid(format!("sufficiency.{}", e.field), e.reason))?;
    let mut uncertainty = UncertaintyOptions::default();
    if let Some(k) = req.uncertainty_draws {
        if k as usize > nodus_recon::pipeline::uncertainty::MAX_DRAWS {
            return Err(ApiError::invalid(
                "uncertainty_draws",
                "must be between 0 and 256",
            ));
        }
        uncertainty.draws = k as usize;
    }
    Ok(Settings::new(&fit, sufficiency, uncertainty))
}

/// A wing template a reconstruction used.
#[derive(Debug, Serialize, ToSchema)]
pub struct TemplateVersionDto {
    pub id: i64,
    pub name: String,
    pub version: i64,
}

/// The input versions a reconstruction was made from.
#[derive(Debug, Serialize, ToSchema)]
pub struct ReconstructionInputs {
    pub digitization_id: i64,
    pub digitization_version: i64,
    pub calibration_id: i64,
    pub calibration_version: i64,
    pub templates: Vec<TemplateVersionDto>,
    /// The pipeline options, with the fit settings in `fit`.
    #[schema(value_type = Object)]
    pub options: serde_json::Value,
    /// The sufficiency criteria it was judged by; `null` for reconstructions made before
    /// they existed (never judged, and stale).
    #[schema(value_type = Option<SufficiencyDto>)]
    pub sufficiency: Option<Criteria>,
}

/// One operator's digitization, reconstructed.
#[derive(Debug, Serialize, ToSchema)]
pub struct ReconstructionDto {
    pub id: i64,
    pub trial_id: i64,
    pub digitization_id: i64,
    pub operator_id: i64,
    /// The job that made it.
    pub job_id: i64,
    pub inputs: ReconstructionInputs,
    /// Whether an input has changed since (a newer digitization, calibration or template):
    /// reconstruct again for current results.
    pub stale: bool,
    /// What changed, when stale.
    pub stale_reasons: Vec<String>,
    /// Whether a wing fitted too few of its frames (`inputs.sufficiency`): the result is
    /// kept for inspection but never pooled into an aggregate.
    pub insufficient: bool,
    /// Why, when insufficient (per wing: frames fitted of those with enough markers).
    pub insufficient_reasons: Vec<String>,
    /// What a reader should know that does not make it insufficient (click noise σ̂ above
    /// `inputs.sufficiency.max_click_noise_px`, or no noise estimate).
    pub warnings: Vec<String>,
    /// Counts from the result (wings, frames, fitted and eligible frames, click noise, the
    /// verdict, …).
    #[schema(value_type = Object)]
    pub summary: serde_json::Value,
    /// The SHA-256 of the stored result (its stored form, `nodus_recon::pipeline::stored`;
    /// JSON for results stored before it); `reconstruction.json` is made from it.
    pub result_sha256: String,
    pub created_at: String,
}

// ---------------------------------------------------------------------------------------------
// Reconstructing

/// Reconstructs one operator's digitization in the background: triangulation, gap filling,
/// surface fits of every wing and frame, rigid baselines and metrics. Answers 202 with the
/// job; follow it at `Location` (or its `/events` stream). Submitting again while the inputs
/// (digitization, calibration and template versions, fit settings and sufficiency criteria)
/// are unchanged returns the earlier job instead of starting another; other fit settings make
/// another reconstruction. A result that fits too few wing-frames succeeds flagged
/// `insufficient`; one that fits none fails, saying why. Operators reconstruct their own
/// digitizations, admins any.
#[utoipa::path(post, path = "/digitizations/{digitization_id}/reconstructions", tag = "jobs",
    params(("digitization_id" = i64, Path, description = "The digitization's id")),
    request_body = ReconstructRequest,
    responses(
        (status = 202, description = "Queued (or the earlier job with the same inputs)",
         body = JobDto,
         headers(("Location" = String, description = "The job's URL"))),
        (status = 404, description = "No such digitization", body = super::error::Problem),
        (status = 422, description = "A setting is unknown or out of range, or the \
          calibration cannot be used (the problem names the field)", body = super::error::Problem),
    ))]
pub(super) async fn reconstructions_create(
    State(state): State<AppState>,
    auth: Auth<OperatorRole>,
    AppPath(digitization_id): AppPath<i64>,
    AppJson(req): AppJson<ReconstructRequest>,
) -> ApiResult<Response> {
    let d = store::digitizations::get(state.db.read(), digitization_id)
        .await?
        .ok_or_else(|| ApiError::not_found("digitization", digitization_id))?;
    if d.operator_id != auth.user.user_id && auth.user.role < Role::Admin {
        return Err(ApiError::Forbidden(format!(
            "digitization {digitization_id} belongs to user {}; operators reconstruct only \
             their own",
            d.operator_id
        )));
    }
    let settings = request_settings(&req)?;
    let mut tx = state.db.begin_write().await?;
    let inputs = Inputs::current(&mut tx, digitization_id, req.calibration_id, &settings)
        .await?
        .map_err(|e| {
            if e.missing_digitization {
                ApiError::not_found("digitization", digitization_id)
            } else {
                ApiError::invalid(e.field, e.reason)
            }
        })?;
    let key = inputs.key();
    let job = Submission {
        kind: "reconstruct",
        key: &key,
        payload: &inputs,
        trial_id: inputs.trial_id,
        created_by: auth.user.user_id,
    };
    submit(&state, tx, job).await
}

// ---------------------------------------------------------------------------------------------
// Reconstructions

async fn to_dto(
    state: &AppState,
    r: store::reconstructions::Reconstruction,
) -> ApiResult<ReconstructionDto> {
    let made = Inputs::of_row(&r).map_err(anyhow::Error::from)?;
    let mut rx = state.db.read().acquire().await?;
    let stale_reasons = made.stale_reasons(&mut rx).await?;
    let judged = Judged::of_row(&r);
    Ok(ReconstructionDto {
        id: r.reconstruction_id,
        trial_id: r.trial_id,
        digitization_id: r.digitization_id,
        operator_id: r.operator_id,
        job_id: r.job_id,
        inputs: ReconstructionInputs {
            digitization_id: made.digitization_id,
            digitization_version: made.digitization_version,
            calibration_id: made.calibration_id,
            calibration_version: made.calibration_version,
            templates: made
                .templates
                .into_iter()
                .map(|t| TemplateVersionDto {
                    id: t.id,
                    name: t.name,
                    version: t.version,
                })
                .collect(),
            options: made.options,
            sufficiency: made.sufficiency,
        },
        stale: !stale_reasons.is_empty(),
        stale_reasons,
        insufficient: judged.insufficient,
        insufficient_reasons: judged.reasons,
        warnings: judged.warnings,
        summary: serde_json::from_str(&r.summary_json).map_err(anyhow::Error::from)?,
        result_sha256: r.result_sha256,
        created_at: timestamp(r.created_at),
    })
}

/// Lists a trial's reconstructions (every operator's), oldest first.
#[utoipa::path(get, path = "/trials/{trial_id}/reconstructions", tag = "jobs",
    params(("trial_id" = i64, Path, description = "The trial's id"), PageQuery),
    responses(
        (status = 200, description = "A page of reconstructions", body = Paginated<ReconstructionDto>),
        (status = 404, description = "No such trial", body = super::error::Problem),
    ))]
async fn reconstructions_list(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(trial_id): AppPath<i64>,
    AppQuery(page): AppQuery<PageQuery>,
    OriginalUri(uri): OriginalUri,
) -> ApiResult<Json<Paginated<ReconstructionDto>>> {
    let state = &state;
    let rows = |w| async move {
        let mut conn = state.db.read().acquire().await?;
        Ok(store::reconstructions::list_in(&mut conn, trial_id, w).await?)
    };
    let dto = |r| to_dto(state, r);
    trial_page(state, trial_id, &page, &uri, rows, dto).await
}

pub(super) async fn get_row(
    state: &AppState,
    reconstruction_id: i64,
) -> ApiResult<store::reconstructions::Reconstruction> {
    store::reconstructions::get(state.db.read(), reconstruction_id)
        .await?
        .ok_or_else(|| ApiError::not_found("reconstruction", reconstruction_id))
}

/// One reconstruction: what it was made from, whether that is still current, and a summary.
#[utoipa::path(get, path = "/reconstructions/{reconstruction_id}", tag = "jobs",
    params(("reconstruction_id" = i64, Path, description = "The reconstruction's id")),
    responses(
        (status = 200, description = "The reconstruction", body = ReconstructionDto),
        (status = 404, description = "No such reconstruction", body = super::error::Problem),
    ))]
async fn reconstructions_get(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(reconstruction_id): AppPath<i64>,
) -> ApiResult<Json<ReconstructionDto>> {
    let r = get_row(&state, reconstruction_id).await?;
    Ok(Json(to_dto(&state, r).await?))
}

async fn result_bytes(
    state: &AppState,
    r: &store::reconstructions::Reconstruction,
) -> ApiResult<Vec<u8>> {
    let blobs = state.blobs.clone();
    let sha = r.result_sha256.clone();
    let bytes = tokio::task::spawn_blocking(move || blobs.get(&sha))
        .await
        .map_err(anyhow::Error::from)?
        .map_err(anyhow::Error::from)?;
    Ok(bytes)
}

/// The reconstruction's metrics table (the metrics CSV of docs/method.md, "File formats":
/// one row per wing, frame, direction and cut).
#[utoipa::path(get, path = "/reconstructions/{reconstruction_id}/metrics.csv", tag = "jobs",
    params(("reconstruction_id" = i64, Path, description = "The reconstruction's id")),
    responses(
        (status = 200, description = "The metrics table", body = String, content_type = "text/csv"),
        (status = 404, description = "No such reconstruction", body = super::error::Problem),
    ))]
async fn reconstructions_metrics(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(reconstruction_id): AppPath<i64>,
) -> ApiResult<Response> {
    let r = get_row(&state, reconstruction_id).await?;
    let bytes = result_bytes(&state, &r).await?;
    let csv = tokio::task::spawn_blocking(move || crate::jobs::reconstruct::metrics_csv(&bytes))
        .await
        .map_err(anyhow::Error::from)?
        .map_err(anyhow::Error::msg)?;
    Ok(([(header::CONTENT_TYPE, "text/csv; charset=utf-8")], csv).into_response())
}

/// The whole reconstruction as JSON (`nodus_recon::pipeline::Reconstruction`): triangulated
/// markers with provenance and residuals, per wing and frame the surface fit, rigid
/// baselines, plane and metrics, and the stroke analysis.
#[utoipa::path(get, path = "/reconstructions/{reconstruction_id}/reconstruction.json", tag = "jobs",
    params(("reconstruction_id" = i64, Path, description = "The reconstruction's id")),
    responses(
        (status = 200, description = "The reconstruction", body = Object),
        (status = 404, description = "No such reconstruction", body = super::error::Problem),
    ))]
async fn reconstructions_json(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(reconstruction_id): AppPath<i64>,
) -> ApiResult<Response> {
    let r = get_row(&state, reconstruction_id).await?;
    let (blobs, sha) = (state.blobs.clone(), r.result_sha256.clone());
    // A stored result that cannot be read fails here, before the first byte.
    let rec =
        tokio::task::spawn_blocking(move || crate::domain::reconstruction::result(&blobs, &sha))
            .await
            .map_err(anyhow::Error::from)??;
    // The text is made as it is sent: a few chunks in flight, never the whole of it.
    let (tx, rx) = tokio::sync::mpsc::channel(4);
    tokio::task::spawn_blocking(move || crate::domain::reconstruction::stream_json(&rec, &tx));
    let body = futures_util::stream::unfold(rx, |mut rx| async move {
        rx.recv().await.map(|chunk| (chunk, rx))
    });
    Ok((
        [(header::CONTENT_TYPE, "application/json")],
        axum::body::Body::from_stream(body),
    )
        .into_response())
}
