//! Aggregates: pooling one current, sufficient reconstruction per operator (or the listed
//! members) into the mean and s.d. of the metrics (docs/method.md, "Operators and error
//! bars"), submitted as a job; reading them, their tables and result JSON.

use axum::Json;
use axum::extract::{OriginalUri, State};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::dto::{PageQuery, Paginated, timestamp};
use super::error::{ApiError, ApiResult};
use super::extract::{AppJson, AppPath, AppQuery, Auth, OperatorRole};
use super::jobs::{JobDto, submit};
use super::{AppState, trial_page};
use crate::jobs::Submission;
use crate::jobs::aggregate::{LeftOut, Member};
use crate::store;

/// The routes of this module.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(aggregates_create, aggregates_list))
        .routes(routes!(aggregates_get))
        .routes(routes!(aggregates_metrics))
        .routes(routes!(aggregates_markers))
        .routes(routes!(aggregates_json))
}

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

/// Pools several operators' reconstructions of a trial into error bars (docs/method.md,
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
    let job = Submission {
        kind: "aggregate",
        key: &key,
        payload: &payload,
        trial_id,
        created_by: auth.user.user_id,
    };
    submit(&state, tx, job).await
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
        nodus_recon::aggregate::decode(&bytes).map_err(std::io::Error::other)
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
    let state = &state;
    let rows = |w| async move {
        let mut conn = state.db.read().acquire().await?;
        Ok(store::aggregates::list_in(&mut conn, trial_id, w).await?)
    };
    let dto = |r| aggregate_dto(state, r);
    trial_page(state, trial_id, &page, &uri, rows, dto).await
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
    let agg = aggregate_result(&state, &row).await?;
    let bytes = tokio::task::spawn_blocking(move || serde_json::to_vec(&agg))
        .await
        .map_err(anyhow::Error::from)?
        .map_err(anyhow::Error::from)?;
    Ok(([(header::CONTENT_TYPE, "application/json")], bytes).into_response())
}
