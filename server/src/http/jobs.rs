//! Following background jobs: the job list, one job, cancelling it, and its progress as
//! Server-Sent Events; the job's wire form ([`JobDto`]) and the `202 Accepted` that every
//! submission (reconstructions, aggregates, exports) answers with.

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
use super::error::{ApiError, ApiResult};
use super::extract::{AppPath, AppQuery, Auth, CurrentUser, OperatorRole};
use crate::auth::Role;
use crate::store;

/// The routes of this module, with those of the resources jobs make (reconstructions and
/// aggregates), in the order the committed spec lists them: submitting a reconstruction,
/// the jobs, then the reconstructions and aggregates.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(super::reconstructions::reconstructions_create))
        .routes(routes!(jobs_list))
        .routes(routes!(jobs_get))
        .routes(routes!(jobs_cancel))
        .routes(routes!(jobs_events))
        .merge(super::reconstructions::router())
        .merge(super::aggregates::router())
}

pub use crate::store::jobs::JobState;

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
            state: j.state.as_str().to_owned(),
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

/// Filters of the job list.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct JobFilter {
    /// Only jobs of this trial.
    pub trial_id: Option<i64>,
    /// Only jobs in this state.
    pub state: Option<JobState>,
}

/// `202 Accepted` with the job and its `Location`.
pub(super) fn accepted(job: JobDto) -> ApiResult<Response> {
    let location = format!("/api/v1/jobs/{}", job.id);
    let mut res = (StatusCode::ACCEPTED, Json(job)).into_response();
    let v = HeaderValue::from_str(&location).map_err(anyhow::Error::from)?;
    res.headers_mut().insert(header::LOCATION, v);
    Ok(res)
}

/// Submits a job in the write transaction `tx` ([`crate::jobs::submit`]: or finds the one with
/// its key), commits, wakes the workers and answers `202 Accepted` with it.
pub(super) async fn submit<P: serde::Serialize>(
    state: &AppState,
    mut tx: store::WriteTx,
    s: crate::jobs::Submission<'_, P>,
) -> ApiResult<Response> {
    let job = crate::jobs::submit(&mut tx, s).await?;
    tx.commit().await?;
    state.jobs.wake();
    accepted(JobDto::try_from(job)?)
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
    let (rows, count) =
        store::jobs::list(state.db.read(), f.trial_id, f.state, page.window()?).await?;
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
    if job.state.is_final() {
        return Err(ApiError::Conflict(format!(
            "job {job_id} has finished ({}); only queued or running jobs can be cancelled",
            job.state.as_str()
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
        last: Option<(JobState, f64, String, Option<String>)>,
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
                job.state,
                job.progress,
                job.message.clone(),
                job.error.clone(),
            );
            if s.last.as_ref() != Some(&seen) {
                s.done = job.state.is_final();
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
