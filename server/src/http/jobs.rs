//! Jobs and what they make: submitting a reconstruction (202 + `Location` of its job),
//! following a job (`GET /jobs/{id}`, or its Server-Sent Events stream), cancelling it, and
//! reading reconstructions with their input versions and stale flag.

use std::convert::Infallible;
use std::time::Duration;

use axum::Json;
use axum::extract::{OriginalUri, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::dto::{PageQuery, Paginated, timestamp};
use super::error::FieldError;
use super::error::{ApiError, ApiResult};
use super::extract::{AppJson, AppPath, AppQuery, Auth, CurrentUser, OperatorRole};
use crate::auth::Role;
use crate::jobs::aggregate::{LeftOut, Member};
use crate::jobs::reconstruct::{Inputs, Judged, Settings};
use crate::store;
use nodus_recon::pipeline::FitSettings;
use nodus_recon::pipeline::UncertaintyOptions;
use nodus_recon::pipeline::sufficiency::Criteria;

/// The routes of this module.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(reconstructions_create))
        .routes(routes!(jobs_list))
        .routes(routes!(jobs_get))
        .routes(routes!(jobs_cancel))
        .routes(routes!(jobs_events))
        .routes(routes!(reconstructions_list))
        .routes(routes!(reconstructions_get))
        .routes(routes!(reconstructions_metrics))
        .routes(routes!(reconstructions_json))
        .routes(routes!(aggregates_create, aggregates_list))
        .routes(routes!(aggregates_get))
        .routes(routes!(aggregates_metrics))
        .routes(routes!(aggregates_markers))
        .routes(routes!(aggregates_json))
}

// ---------------------------------------------------------------------------------------------
// Wire types

/// A job's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum JobState {
    Queued,
    Running,
    Succeeded,
    Failed,
    Cancelled,
}

impl JobState {
    fn as_str(self) -> &'static str {
        match self {
            JobState::Queued => "queued",
            JobState::Running => "running",
            JobState::Succeeded => "succeeded",
            JobState::Failed => "failed",
            JobState::Cancelled => "cancelled",
        }
    }
}

/// A background job.
#[derive(Debug, Serialize, ToSchema)]
pub struct JobDto {
    pub id: i64,
    /// `reconstruct`, `aggregate` or `export`.
    pub kind: String,
    /// `queued`, `running`, `succeeded`, `failed` or `cancelled`.
    pub state: String,
    /// 0 to 1.
    pub progress: f64,
    /// What the job is doing (or did last).
    pub message: String,
    /// Attempts so far, and the most allowed.
    pub attempts: i64,
    pub max_attempts: i64,
    /// Whether a cancel was asked for (a running job stops at its next step).
    pub cancel_requested: bool,
    pub trial_id: Option<i64>,
    pub created_by: Option<i64>,
    /// What the job was given.
    #[schema(value_type = Object)]
    pub payload: serde_json::Value,
    /// What it made, once succeeded (`reconstruct`: `reconstruction_id`, `insufficient`,
    /// `insufficient_reasons` and `warnings`; `aggregate`: `aggregate_id`; `export`:
    /// `export_id` and the archive's `size_bytes`).
    #[schema(value_type = Option<Object>)]
    pub result: Option<serde_json::Value>,
    /// Why it failed (or why the last attempt failed, if it is being retried).
    pub error: Option<String>,
    /// The URL of what it made, once succeeded.
    pub result_url: Option<String>,
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
    pub updated_at: String,
}

impl TryFrom<store::jobs::Job> for JobDto {
    type Error = ApiError;

    fn try_from(j: store::jobs::Job) -> ApiResult<Self> {
        let parse = |s: &str| serde_json::from_str::<serde_json::Value>(s);
        let result = match &j.result_json {
            Some(r) => Some(parse(r).map_err(anyhow::Error::from)?),
            None => None,
        };
        let id_of = |k: &str| {
            result
                .as_ref()
                .and_then(|r| r.get(k))
                .and_then(|v| v.as_i64())
        };
        let result_url = id_of("reconstruction_id")
            .map(|id| format!("/api/v1/reconstructions/{id}"))
            .or_else(|| id_of("aggregate_id").map(|id| format!("/api/v1/aggregates/{id}")))
            .or_else(|| id_of("export_id").map(|id| format!("/api/v1/exports/{id}")));
        Ok(JobDto {
            id: j.job_id,
            kind: j.kind,
            state: j.state,
            progress: j.progress,
            message: j.message,
            attempts: j.attempts,
            max_attempts: j.max_attempts,
            cancel_requested: j.cancel_requested,
            trial_id: j.trial_id,
            created_by: j.created_by,
            payload: parse(&j.payload_json).map_err(anyhow::Error::from)?,
            result,
            error: j.error,
            result_url,
            created_at: timestamp(j.created_at),
            started_at: j.started_at.map(timestamp),
            finished_at: j.finished_at.map(timestamp),
            updated_at: timestamp(j.updated_at),
        })
    }
}

/// One Server-Sent Event of a job's progress stream, as a client's event parser yields it.
#[derive(Debug, Serialize, ToSchema)]
pub struct JobEvent {
    /// Always `job`.
    pub event: String,
    /// The job as JSON (a [`JobDto`]).
    pub data: String,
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

/// Filters of the job list.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct JobFilter {
    /// Only jobs of this trial.
    pub trial_id: Option<i64>,
    /// Only jobs in this state.
    pub state: Option<JobState>,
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
    /// The SHA-256 of the stored result JSON.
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
async fn reconstructions_create(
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
    let job_id = match store::jobs::by_key(&mut *tx, "reconstruct", &key).await? {
        Some(existing) => existing.job_id,
        None => {
            let payload = serde_json::to_string(&inputs).map_err(anyhow::Error::from)?;
            store::jobs::insert(
                &mut tx,
                &store::jobs::NewJob {
                    kind: "reconstruct",
                    payload_json: &payload,
                    trial_id: Some(inputs.trial_id),
                    priority: 0,
                    max_attempts: 3,
                    idempotency_key: Some(&key),
                    created_by: Some(auth.user.user_id),
                },
            )
            .await?
        }
    };
    let job = store::jobs::get(&mut *tx, job_id)
        .await?
        .ok_or_else(|| ApiError::not_found("job", job_id))?;
    tx.commit().await?;
    state.jobs.wake();
    accepted(JobDto::try_from(job)?)
}

/// `202 Accepted` with the job and its `Location`.
pub(super) fn accepted(job: JobDto) -> ApiResult<Response> {
    let location = format!("/api/v1/jobs/{}", job.id);
    let mut res = (StatusCode::ACCEPTED, Json(job)).into_response();
    let v = HeaderValue::from_str(&location).map_err(anyhow::Error::from)?;
    res.headers_mut().insert(header::LOCATION, v);
    Ok(res)
}

// ---------------------------------------------------------------------------------------------
// Jobs

/// Lists jobs, newest first, optionally of one trial and in one state.
#[utoipa::path(get, path = "/jobs", tag = "jobs",
    params(JobFilter, PageQuery),
    responses(
        (status = 200, description = "A page of jobs", body = Paginated<JobDto>),
    ))]
async fn jobs_list(
    State(state): State<AppState>,
    _auth: Auth,
    AppQuery(f): AppQuery<JobFilter>,
    AppQuery(page): AppQuery<PageQuery>,
    OriginalUri(uri): OriginalUri,
) -> ApiResult<Json<Paginated<JobDto>>> {
    let (rows, count) = store::jobs::list(
        state.db.read(),
        f.trial_id,
        f.state.map(JobState::as_str),
        page.window()?,
    )
    .await?;
    let results = rows
        .into_iter()
        .map(JobDto::try_from)
        .collect::<ApiResult<_>>()?;
    Ok(Json(Paginated::new(results, count, &page, &uri)?))
}

/// One job: state, progress, and, once succeeded, what it made.
#[utoipa::path(get, path = "/jobs/{job_id}", tag = "jobs",
    params(("job_id" = i64, Path, description = "The job's id")),
    responses(
        (status = 200, description = "The job", body = JobDto),
        (status = 404, description = "No such job", body = super::error::Problem),
    ))]
async fn jobs_get(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(job_id): AppPath<i64>,
) -> ApiResult<Json<JobDto>> {
    let job = store::jobs::get(state.db.read(), job_id)
        .await?
        .ok_or_else(|| ApiError::not_found("job", job_id))?;
    Ok(Json(JobDto::try_from(job)?))
}

/// Cancels a job: a queued job at once, a running one at its next step (the answer then
/// shows `cancel_requested`; follow the job until it is `cancelled`). The job's submitter and
/// admins may cancel it. A finished job cannot be cancelled (409).
#[utoipa::path(post, path = "/jobs/{job_id}/cancel", tag = "jobs",
    params(("job_id" = i64, Path, description = "The job's id")),
    responses(
        (status = 202, description = "Cancelled, or asked to stop", body = JobDto),
        (status = 404, description = "No such job", body = super::error::Problem),
        (status = 409, description = "The job has finished", body = super::error::Problem),
    ))]
async fn jobs_cancel(
    State(state): State<AppState>,
    auth: Auth<OperatorRole>,
    AppPath(job_id): AppPath<i64>,
) -> ApiResult<Response> {
    let mut tx = state.db.begin_write().await?;
    let job = store::jobs::get(&mut *tx, job_id)
        .await?
        .ok_or_else(|| ApiError::not_found("job", job_id))?;
    may_manage(&auth.user, &job)?;
    if !matches!(job.state.as_str(), "queued" | "running") {
        return Err(ApiError::Conflict(format!(
            "job {job_id} has finished ({}); only queued or running jobs can be cancelled",
            job.state
        )));
    }
    let job = store::jobs::request_cancel(&mut tx, job_id)
        .await?
        .ok_or_else(|| ApiError::not_found("job", job_id))?;
    tx.commit().await?;
    let mut res = (StatusCode::ACCEPTED, Json(JobDto::try_from(job)?)).into_response();
    let v =
        HeaderValue::from_str(&format!("/api/v1/jobs/{job_id}")).map_err(anyhow::Error::from)?;
    res.headers_mut().insert(header::LOCATION, v);
    Ok(res)
}

fn may_manage(user: &CurrentUser, job: &store::jobs::Job) -> ApiResult<()> {
    if user.role >= Role::Admin || job.created_by == Some(user.user_id) {
        Ok(())
    } else {
        Err(ApiError::Forbidden(format!(
            "job {} was submitted by another user; only they and admins may cancel it",
            job.job_id
        )))
    }
}

/// How often an event stream looks at its job.
const EVENTS_POLL: Duration = Duration::from_millis(200);

/// A job's progress as Server-Sent Events: an event `job` (data: the job as JSON, like
/// `GET /jobs/{id}`) now and whenever its state, progress or message changes. The stream ends
/// after the event that shows a final state (`succeeded`, `failed`, `cancelled`), or when the
/// server shuts down.
#[utoipa::path(get, path = "/jobs/{job_id}/events", tag = "jobs",
    params(("job_id" = i64, Path, description = "The job's id")),
    responses(
        (status = 200, description = "A stream of `job` events (text/event-stream), each \
          `data` a JSON JobDto", content_type = "text/event-stream", body = JobEvent),
        (status = 404, description = "No such job", body = super::error::Problem),
    ))]
async fn jobs_events(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(job_id): AppPath<i64>,
) -> ApiResult<Response> {
    if store::jobs::get(state.db.read(), job_id).await?.is_none() {
        return Err(ApiError::not_found("job", job_id));
    }
    struct S {
        state: AppState,
        last: Option<(String, f64, String, Option<String>)>,
        done: bool,
    }
    let start = S {
        state,
        last: None,
        done: false,
    };
    let stream = futures_util::stream::unfold(start, move |mut s| async move {
        loop {
            if s.done || s.state.jobs.is_stopping() {
                return None;
            }
            let job = match store::jobs::get(s.state.db.read(), job_id).await {
                Ok(Some(j)) => j,
                // Gone, or the database failed: end the stream; the client may reconnect.
                Ok(None) | Err(_) => return None,
            };
            let seen = (
                job.state.clone(),
                job.progress,
                job.message.clone(),
                job.error.clone(),
            );
            if s.last.as_ref() != Some(&seen) {
                s.done = matches!(job.state.as_str(), "succeeded" | "failed" | "cancelled");
                s.last = Some(seen);
                let event = match JobDto::try_from(job)
                    .ok()
                    .and_then(|dto| Event::default().event("job").json_data(dto).ok())
                {
                    Some(e) => e,
                    None => return None,
                };
                return Some((Ok::<_, Infallible>(event), s));
            }
            let jobs = s.state.jobs.clone();
            tokio::select! {
                _ = tokio::time::sleep(EVENTS_POLL) => {}
                _ = jobs.stopping() => return None,
            }
        }
    });
    Ok(Sse::new(stream)
        .keep_alive(KeepAlive::new().interval(Duration::from_secs(15)))
        .into_response())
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
    if store::trials::get(state.db.read(), trial_id)
        .await?
        .is_none()
    {
        return Err(ApiError::not_found("trial", trial_id));
    }
    let mut conn = state.db.read().acquire().await?;
    let (rows, count) =
        store::reconstructions::list_in(&mut conn, trial_id, page.window()?).await?;
    drop(conn);
    let mut results = Vec::with_capacity(rows.len());
    for r in rows {
        results.push(to_dto(&state, r).await?);
    }
    Ok(Json(Paginated::new(results, count, &page, &uri)?))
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

/// The reconstruction's metrics table (METHOD.md's metrics CSV: one row per wing, frame,
/// direction and cut).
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
    let bytes = result_bytes(&state, &r).await?;
    Ok(([(header::CONTENT_TYPE, "application/json")], bytes).into_response())
}

// ---------------------------------------------------------------------------------------------
// Aggregates

/// Which reconstructions to pool.
#[derive(Debug, Default, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct AggregateRequest {
    /// The members: reconstructions of the trial, one per operator, each current (not
    /// stale), sufficient and of a completed digitization. By default each operator's newest
    /// such reconstruction.
    pub reconstruction_ids: Option<Vec<i64>>,
}

/// A pooled reconstruction.
#[derive(Debug, Serialize, ToSchema)]
pub struct AggregateMemberDto {
    pub reconstruction_id: i64,
    pub digitization_id: i64,
    pub operator_id: i64,
    pub operator: String,
}

impl From<Member> for AggregateMemberDto {
    fn from(m: Member) -> Self {
        AggregateMemberDto {
            reconstruction_id: m.reconstruction_id,
            digitization_id: m.digitization_id,
            operator_id: m.operator_id,
            operator: m.operator,
        }
    }
}

/// A reconstruction of the trial that an aggregate does not pool, or a digitization without
/// a reconstruction, and why (as it was when the aggregate was planned).
#[derive(Debug, Serialize, ToSchema)]
pub struct AggregateLeftOutDto {
    /// `null` for a digitization without a reconstruction.
    pub reconstruction_id: Option<i64>,
    pub digitization_id: i64,
    pub operator_id: i64,
    pub operator: String,
    /// `not-listed` (the request named other members), `digitization-not-completed`,
    /// `stale`, `insufficient`, `superseded` (the operator has a newer poolable
    /// reconstruction) or `not-reconstructed`.
    pub reason: String,
    /// The reason in a sentence.
    pub detail: String,
}

impl From<LeftOut> for AggregateLeftOutDto {
    fn from(l: LeftOut) -> Self {
        AggregateLeftOutDto {
            reconstruction_id: l.reconstruction_id,
            digitization_id: l.digitization_id,
            operator_id: l.operator_id,
            operator: l.operator,
            reason: serde_json::to_value(l.reason)
                .ok()
                .and_then(|v| v.as_str().map(str::to_owned))
                .unwrap_or_default(),
            detail: l.detail,
        }
    }
}

/// Several operators' reconstructions of a trial, pooled into error bars.
#[derive(Debug, Serialize, ToSchema)]
pub struct AggregateDto {
    pub id: i64,
    pub trial_id: i64,
    /// The job that made it.
    pub job_id: i64,
    /// The reconstructions pooled, ascending.
    pub reconstruction_ids: Vec<i64>,
    /// The operators (usernames), in the order of `reconstruction_ids`.
    pub operators: Vec<String>,
    /// Who is in: one per reconstruction id, in the same order (empty for aggregates made
    /// before members were recorded).
    pub members: Vec<AggregateMemberDto>,
    /// Who was left out and why, when it was planned.
    pub left_out: Vec<AggregateLeftOutDto>,
    /// Per operator: the median |modified z-score| of its metric values and whether it is
    /// flagged as far from the others.
    #[schema(value_type = Vec<Object>)]
    pub operator_scores: serde_json::Value,
    /// Whether the 2D click spread is included (not when a digitization changed since its
    /// reconstruction).
    pub click_spread: bool,
    /// Rows of the metrics statistics (`metrics.csv`).
    pub metric_rows: usize,
    /// Whether the pooled reconstructions are no longer the trial's current ones: a member
    /// is stale (an input changed since it was made), was superseded by a newer
    /// reconstruction of its digitization, or was deleted. Pool again for current results.
    pub stale: bool,
    /// Why, when stale.
    pub stale_reasons: Vec<String>,
    pub result_sha256: String,
    pub created_at: String,
}

/// Pools several operators' reconstructions of a trial into error bars (METHOD.md,
/// "Operators and error bars"), in the background: answers 202 with the job. Pools one
/// reconstruction per operator: by default each operator's newest that is current, sufficient
/// and of a completed digitization, or the members the request lists (which must all be
/// such). The aggregate reports who is in and who was left out and why. The same set of
/// reconstructions submitted again returns the earlier job.
#[utoipa::path(post, path = "/trials/{trial_id}/aggregates", tag = "jobs",
    params(("trial_id" = i64, Path, description = "The trial's id")),
    request_body = AggregateRequest,
    responses(
        (status = 202, description = "Queued (or the earlier job for the same reconstructions)",
         body = JobDto,
         headers(("Location" = String, description = "The job's URL"))),
        (status = 404, description = "No such trial", body = super::error::Problem),
        (status = 422, description = "A listed reconstruction does not exist, is of another \
          trial, cannot be pooled or shares its operator with another; or fewer than two can \
          be pooled (the problem names `reconstruction_ids` and who was left out)",
         body = super::error::Problem),
    ))]
async fn aggregates_create(
    State(state): State<AppState>,
    auth: Auth<OperatorRole>,
    AppPath(trial_id): AppPath<i64>,
    AppJson(req): AppJson<AggregateRequest>,
) -> ApiResult<Response> {
    let mut tx = state.db.begin_write().await?;
    if store::trials::get(&mut *tx, trial_id).await?.is_none() {
        return Err(ApiError::not_found("trial", trial_id));
    }
    let payload = crate::jobs::aggregate::plan(&mut tx, trial_id, req.reconstruction_ids)
        .await?
        .map_err(|reason| ApiError::invalid("reconstruction_ids", reason))?;
    let key = payload.key();
    let job_id = match store::jobs::by_key(&mut *tx, "aggregate", &key).await? {
        Some(existing) => existing.job_id,
        None => {
            let json = serde_json::to_string(&payload).map_err(anyhow::Error::from)?;
            store::jobs::insert(
                &mut tx,
                &store::jobs::NewJob {
                    kind: "aggregate",
                    payload_json: &json,
                    trial_id: Some(trial_id),
                    priority: 0,
                    max_attempts: 3,
                    idempotency_key: Some(&key),
                    created_by: Some(auth.user.user_id),
                },
            )
            .await?
        }
    };
    let job = store::jobs::get(&mut *tx, job_id)
        .await?
        .ok_or_else(|| ApiError::not_found("job", job_id))?;
    tx.commit().await?;
    state.jobs.wake();
    accepted(JobDto::try_from(job)?)
}

async fn aggregate_row(state: &AppState, id: i64) -> ApiResult<store::aggregates::Aggregate> {
    store::aggregates::get(state.db.read(), id)
        .await?
        .ok_or_else(|| ApiError::not_found("aggregate", id))
}

/// The stored aggregate, parsed (on a blocking thread: it can be large).
async fn aggregate_result(
    state: &AppState,
    row: &store::aggregates::Aggregate,
) -> ApiResult<nodus_recon::aggregate::Aggregate> {
    let blobs = state.blobs.clone();
    let sha = row.result_sha256.clone();
    let agg = tokio::task::spawn_blocking(move || {
        let bytes = blobs.get(&sha)?;
        serde_json::from_slice(&bytes).map_err(std::io::Error::other)
    })
    .await
    .map_err(anyhow::Error::from)?
    .map_err(anyhow::Error::from)?;
    Ok(agg)
}

/// One aggregate: what it pooled, and the operators' outlier scores.
#[utoipa::path(get, path = "/aggregates/{aggregate_id}", tag = "jobs",
    params(("aggregate_id" = i64, Path, description = "The aggregate's id")),
    responses(
        (status = 200, description = "The aggregate", body = AggregateDto),
        (status = 404, description = "No such aggregate", body = super::error::Problem),
    ))]
async fn aggregates_get(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(aggregate_id): AppPath<i64>,
) -> ApiResult<Json<AggregateDto>> {
    let row = aggregate_row(&state, aggregate_id).await?;
    Ok(Json(aggregate_dto(&state, row).await?))
}

async fn aggregate_dto(
    state: &AppState,
    row: store::aggregates::Aggregate,
) -> ApiResult<AggregateDto> {
    let aggregate_id = row.aggregate_id;
    let members = store::aggregates::members(state.db.read(), aggregate_id).await?;
    let stale_reasons = {
        let mut conn = state.db.read().acquire().await?;
        crate::jobs::aggregate::stale_reasons(&mut conn, &row).await?
    };
    let agg = aggregate_result(state, &row).await?;
    // Who is in and who was left out travel in the job's payload (jobs::aggregate).
    let plan = store::jobs::get(state.db.read(), row.job_id)
        .await?
        .and_then(|j| {
            serde_json::from_str::<crate::jobs::aggregate::Payload>(&j.payload_json).ok()
        });
    let (in_, out) = plan.map_or((Vec::new(), Vec::new()), |p| (p.members, p.left_out));
    Ok(AggregateDto {
        id: row.aggregate_id,
        trial_id: row.trial_id,
        job_id: row.job_id,
        reconstruction_ids: members,
        operators: agg.operators.clone(),
        members: in_.into_iter().map(Into::into).collect(),
        left_out: out.into_iter().map(Into::into).collect(),
        operator_scores: serde_json::to_value(&agg.operator_scores).map_err(anyhow::Error::from)?,
        click_spread: !agg.clicks.is_empty(),
        metric_rows: agg.metrics.len(),
        stale: !stale_reasons.is_empty(),
        stale_reasons,
        result_sha256: row.result_sha256,
        created_at: timestamp(row.created_at),
    })
}

/// Lists a trial's aggregates, oldest first, each saying whether it is stale.
#[utoipa::path(get, path = "/trials/{trial_id}/aggregates", tag = "jobs",
    params(("trial_id" = i64, Path, description = "The trial's id"), PageQuery),
    responses(
        (status = 200, description = "A page of aggregates", body = Paginated<AggregateDto>),
        (status = 404, description = "No such trial", body = super::error::Problem),
    ))]
async fn aggregates_list(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(trial_id): AppPath<i64>,
    AppQuery(page): AppQuery<PageQuery>,
    OriginalUri(uri): OriginalUri,
) -> ApiResult<Json<Paginated<AggregateDto>>> {
    if store::trials::get(state.db.read(), trial_id)
        .await?
        .is_none()
    {
        return Err(ApiError::not_found("trial", trial_id));
    }
    let (rows, count) = {
        let mut conn = state.db.read().acquire().await?;
        store::aggregates::list_in(&mut conn, trial_id, page.window()?).await?
    };
    let mut results = Vec::with_capacity(rows.len());
    for r in rows {
        results.push(aggregate_dto(&state, r).await?);
    }
    Ok(Json(Paginated::new(results, count, &page, &uri)?))
}

/// The pooled metrics: one row per wing, frame, direction, cut and metric with n, mean,
/// s.d., min, max and the 95 % CI of the mean.
#[utoipa::path(get, path = "/aggregates/{aggregate_id}/metrics.csv", tag = "jobs",
    params(("aggregate_id" = i64, Path, description = "The aggregate's id")),
    responses(
        (status = 200, description = "The pooled metrics", body = String, content_type = "text/csv"),
        (status = 404, description = "No such aggregate", body = super::error::Problem),
    ))]
async fn aggregates_metrics(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(aggregate_id): AppPath<i64>,
) -> ApiResult<Response> {
    let row = aggregate_row(&state, aggregate_id).await?;
    let csv = aggregate_result(&state, &row).await?.metrics_csv();
    Ok(([(header::CONTENT_TYPE, "text/csv; charset=utf-8")], csv).into_response())
}

/// The markers' 3D spread across operators (mm), per point and frame.
#[utoipa::path(get, path = "/aggregates/{aggregate_id}/markers.csv", tag = "jobs",
    params(("aggregate_id" = i64, Path, description = "The aggregate's id")),
    responses(
        (status = 200, description = "The marker spread", body = String, content_type = "text/csv"),
        (status = 404, description = "No such aggregate", body = super::error::Problem),
    ))]
async fn aggregates_markers(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(aggregate_id): AppPath<i64>,
) -> ApiResult<Response> {
    let row = aggregate_row(&state, aggregate_id).await?;
    let csv = aggregate_result(&state, &row).await?.markers_csv();
    Ok(([(header::CONTENT_TYPE, "text/csv; charset=utf-8")], csv).into_response())
}

/// The whole aggregate as JSON (`nodus_recon::aggregate::Aggregate`).
#[utoipa::path(get, path = "/aggregates/{aggregate_id}/aggregate.json", tag = "jobs",
    params(("aggregate_id" = i64, Path, description = "The aggregate's id")),
    responses(
        (status = 200, description = "The aggregate", body = Object),
        (status = 404, description = "No such aggregate", body = super::error::Problem),
    ))]
async fn aggregates_json(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(aggregate_id): AppPath<i64>,
) -> ApiResult<Response> {
    let row = aggregate_row(&state, aggregate_id).await?;
    let blobs = state.blobs.clone();
    let sha = row.result_sha256.clone();
    let bytes = tokio::task::spawn_blocking(move || blobs.get(&sha))
        .await
        .map_err(anyhow::Error::from)?
        .map_err(anyhow::Error::from)?;
    Ok(([(header::CONTENT_TYPE, "application/json")], bytes).into_response())
}
