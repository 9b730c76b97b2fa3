//! The `job` table: the persistent queue (see `migrations/0006_jobs.sql` and `crate::jobs`).
//!
//! Every state change that a lease guards names the lease owner in its `WHERE`, so a worker
//! that lost its lease (its job was reaped and claimed again) cannot overwrite the new
//! attempt's state: its update matches no row and it learns that it must stop.

use serde::{Deserialize, Serialize};
use sqlx::{SqliteConnection, SqlitePool};
use utoipa::ToSchema;

use super::{Window, now_ms};

/// A job's state.
// Stored by its lower-case name (`sqlx::Type`); the same enum is the wire form.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema, sqlx::Type)]
#[serde(rename_all = "lowercase")]
#[sqlx(rename_all = "lowercase")]
pub enum JobState {
    Queued,
    Running,
    Succeeded,
    Failed,
    Cancelled,
}

impl JobState {
    /// The name, as stored and sent.
    pub fn as_str(self) -> &'static str {
        match self {
            JobState::Queued => "queued",
            JobState::Running => "running",
            JobState::Succeeded => "succeeded",
            JobState::Failed => "failed",
            JobState::Cancelled => "cancelled",
        }
    }

    /// Whether the job has finished (succeeded, failed or was cancelled): it changes no more.
    pub fn is_final(self) -> bool {
        matches!(
            self,
            JobState::Succeeded | JobState::Failed | JobState::Cancelled
        )
    }
}

/// A row of `job`.
#[derive(Debug, Clone)]
pub struct Job {
    pub job_id: i64,
    pub kind: String,
    pub payload_json: String,
    pub trial_id: Option<i64>,
    pub state: JobState,
    pub priority: i64,
    pub attempts: i64,
    pub max_attempts: i64,
    pub run_after: i64,
    pub lease_owner: Option<String>,
    pub lease_expires_at: Option<i64>,
    pub heartbeat_at: Option<i64>,
    pub progress: f64,
    pub message: String,
    pub result_json: Option<String>,
    pub error: Option<String>,
    pub idempotency_key: Option<String>,
    pub cancel_requested: bool,
    pub created_by: Option<i64>,
    pub created_at: i64,
    pub started_at: Option<i64>,
    pub finished_at: Option<i64>,
    pub updated_at: i64,
}

/// What [`insert`] needs.
#[derive(Debug)]
pub struct NewJob<'a> {
    pub kind: &'a str,
    pub payload_json: &'a str,
    pub trial_id: Option<i64>,
    pub priority: i64,
    pub max_attempts: i64,
    pub idempotency_key: Option<&'a str>,
    pub created_by: Option<i64>,
}

/// Inserts a queued job; returns its id.
pub async fn insert(tx: &mut SqliteConnection, new: &NewJob<'_>) -> Result<i64, sqlx::Error> {
    let now = now_ms();
    sqlx::query_scalar!(
        r#"INSERT INTO job (kind, payload_json, trial_id, priority, max_attempts, run_after,
                            idempotency_key, created_by, created_at, updated_at)
           VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $6, $6)
           RETURNING job_id AS "id!: i64""#,
        new.kind,
        new.payload_json,
        new.trial_id,
        new.priority,
        new.max_attempts,
        now,
        new.idempotency_key,
        new.created_by,
    )
    .fetch_one(tx)
    .await
}

/// The job with this id, if any.
pub async fn get(
    conn: impl sqlx::SqliteExecutor<'_>,
    job_id: i64,
) -> Result<Option<Job>, sqlx::Error> {
    sqlx::query_as!(
        Job,
        r#"SELECT job_id AS "job_id!: i64", kind, payload_json, trial_id,
                  state AS "state: JobState", priority,
                  attempts, max_attempts, run_after, lease_owner, lease_expires_at, heartbeat_at,
                  progress, message, result_json, error, idempotency_key,
                  cancel_requested AS "cancel_requested: bool", created_by, created_at,
                  started_at, finished_at, updated_at
           FROM job WHERE job_id = $1"#,
        job_id
    )
    .fetch_optional(conn)
    .await
}

/// The live (queued, running or succeeded) job of this kind and idempotency key, if any.
pub async fn by_key(
    conn: impl sqlx::SqliteExecutor<'_>,
    kind: &str,
    key: &str,
) -> Result<Option<Job>, sqlx::Error> {
    sqlx::query_as!(
        Job,
        r#"SELECT job_id AS "job_id!: i64", kind, payload_json, trial_id,
                  state AS "state: JobState", priority,
                  attempts, max_attempts, run_after, lease_owner, lease_expires_at, heartbeat_at,
                  progress, message, result_json, error, idempotency_key,
                  cancel_requested AS "cancel_requested: bool", created_by, created_at,
                  started_at, finished_at, updated_at
           FROM job WHERE kind = $1 AND idempotency_key = $2
             AND state IN ('queued', 'running', 'succeeded')"#,
        kind,
        key
    )
    .fetch_optional(conn)
    .await
}

/// A page of jobs, newest first, optionally of one trial and in one state; and their count.
pub async fn list(
    pool: &SqlitePool,
    trial_id: Option<i64>,
    state: Option<JobState>,
    w: Window,
) -> Result<(Vec<Job>, i64), sqlx::Error> {
    let rows = sqlx::query_as!(
        Job,
        r#"SELECT job_id AS "job_id!: i64", kind, payload_json, trial_id,
                  state AS "state: JobState", priority,
                  attempts, max_attempts, run_after, lease_owner, lease_expires_at, heartbeat_at,
                  progress, message, result_json, error, idempotency_key,
                  cancel_requested AS "cancel_requested: bool", created_by, created_at,
                  started_at, finished_at, updated_at
           FROM job WHERE ($1 IS NULL OR trial_id = $1) AND ($2 IS NULL OR state = $2)
           ORDER BY job_id DESC LIMIT $3 OFFSET $4"#,
        trial_id,
        state,
        w.limit,
        w.offset
    )
    .fetch_all(pool)
    .await?;
    let count = sqlx::query_scalar!(
        r#"SELECT count(*) AS "n!: i64" FROM job
           WHERE ($1 IS NULL OR trial_id = $1) AND ($2 IS NULL OR state = $2)"#,
        trial_id,
        state
    )
    .fetch_one(pool)
    .await?;
    Ok((rows, count))
}

/// Claims the next runnable job for `owner`: the queued job with the highest priority, then
/// the oldest, whose back-off has passed. One statement, inside the caller's `BEGIN
/// IMMEDIATE` transaction, so two claims can never return the same job.
pub async fn claim(
    tx: &mut SqliteConnection,
    owner: &str,
    lease_ms: i64,
) -> Result<Option<Job>, sqlx::Error> {
    let now = now_ms();
    sqlx::query_as!(
        Job,
        r#"UPDATE job SET state = 'running', lease_owner = $1, lease_expires_at = $2 + $3,
                          heartbeat_at = $2, attempts = attempts + 1,
                          started_at = coalesce(started_at, $2), updated_at = $2
           WHERE job_id = (SELECT job_id FROM job
                           WHERE state = 'queued' AND run_after <= $2
                           ORDER BY priority DESC, run_after, job_id LIMIT 1)
           RETURNING job_id AS "job_id!: i64", kind, payload_json, trial_id,
                  state AS "state: JobState", priority,
                  attempts, max_attempts, run_after, lease_owner, lease_expires_at, heartbeat_at,
                  progress, message, result_json, error, idempotency_key,
                  cancel_requested AS "cancel_requested: bool", created_by, created_at,
                  started_at, finished_at, updated_at"#,
        owner,
        now,
        lease_ms
    )
    .fetch_optional(tx)
    .await
}

/// Extends `owner`'s lease and records progress. Returns whether cancellation was requested,
/// or `None` if `owner` no longer holds the job (it must stop).
pub async fn heartbeat(
    tx: &mut SqliteConnection,
    job_id: i64,
    owner: &str,
    lease_ms: i64,
    progress: f64,
    message: &str,
) -> Result<Option<bool>, sqlx::Error> {
    let now = now_ms();
    let progress = progress.clamp(0.0, 1.0);
    sqlx::query_scalar!(
        r#"UPDATE job SET lease_expires_at = $3 + $4, heartbeat_at = $3, progress = $5,
                          message = $6, updated_at = $3
           WHERE job_id = $1 AND lease_owner = $2 AND state = 'running'
           RETURNING cancel_requested AS "cancel_requested!: bool""#,
        job_id,
        owner,
        now,
        lease_ms,
        progress,
        message
    )
    .fetch_optional(tx)
    .await
}

/// Marks `owner`'s job succeeded with its result. False if `owner` no longer holds it (then
/// the caller must roll back whatever else it wrote in the transaction).
pub async fn succeed(
    tx: &mut SqliteConnection,
    job_id: i64,
    owner: &str,
    result_json: &str,
) -> Result<bool, sqlx::Error> {
    let now = now_ms();
    let done = sqlx::query!(
        "UPDATE job SET state = 'succeeded', lease_owner = NULL, lease_expires_at = NULL,
                        progress = 1, message = 'done', result_json = $3, error = NULL,
                        finished_at = $4, updated_at = $4
         WHERE job_id = $1 AND lease_owner = $2 AND state = 'running'",
        job_id,
        owner,
        result_json,
        now
    )
    .execute(tx)
    .await?;
    Ok(done.rows_affected() == 1)
}

/// Ends `owner`'s attempt in a final state (`failed` or `cancelled`) with an error text.
pub async fn finish(
    tx: &mut SqliteConnection,
    job_id: i64,
    owner: &str,
    state: JobState,
    error: &str,
) -> Result<bool, sqlx::Error> {
    let now = now_ms();
    let done = sqlx::query!(
        "UPDATE job SET state = $3, lease_owner = NULL, lease_expires_at = NULL, error = $4,
                        message = $4, finished_at = $5, updated_at = $5
         WHERE job_id = $1 AND lease_owner = $2 AND state = 'running'",
        job_id,
        owner,
        state,
        error,
        now
    )
    .execute(tx)
    .await?;
    Ok(done.rows_affected() == 1)
}

/// Puts `owner`'s job back in the queue, not before `run_after` (ms), keeping `error` as the
/// reason. With `uncount`, the attempt is not counted (a shutdown, not a failure).
pub async fn requeue(
    tx: &mut SqliteConnection,
    job_id: i64,
    owner: &str,
    run_after: i64,
    error: Option<&str>,
    uncount: bool,
) -> Result<bool, sqlx::Error> {
    let now = now_ms();
    let done = sqlx::query!(
        "UPDATE job SET state = 'queued', lease_owner = NULL, lease_expires_at = NULL,
                        run_after = $3, error = coalesce($4, error), progress = 0,
                        message = CASE WHEN $4 IS NULL THEN 'queued again' ELSE 'retrying' END,
                        attempts = attempts - $5, updated_at = $6
         WHERE job_id = $1 AND lease_owner = $2 AND state = 'running'",
        job_id,
        owner,
        run_after,
        error,
        uncount,
        now
    )
    .execute(tx)
    .await?;
    Ok(done.rows_affected() == 1)
}

/// Re-queues running jobs whose lease has expired, or whose lease belongs to a process of
/// this node (`owner_prefix%`) other than `live_prefix` (a previous run that died). A job
/// whose attempts are used up fails instead. Returns how many jobs were released.
pub async fn reap(
    tx: &mut SqliteConnection,
    owner_prefix: &str,
    live_prefix: &str,
) -> Result<u64, sqlx::Error> {
    let now = now_ms();
    let node = format!("{owner_prefix}%");
    let live = format!("{live_prefix}%");
    let failed = sqlx::query!(
        "UPDATE job SET state = 'failed', lease_owner = NULL, lease_expires_at = NULL,
                        error = 'the server stopped during the last allowed attempt',
                        message = 'failed', finished_at = $1, updated_at = $1
         WHERE state = 'running' AND attempts >= max_attempts
           AND (lease_expires_at < $1 OR (lease_owner LIKE $2 AND lease_owner NOT LIKE $3))",
        now,
        node,
        live
    )
    .execute(&mut *tx)
    .await?;
    let queued = sqlx::query!(
        "UPDATE job SET state = 'queued', lease_owner = NULL, lease_expires_at = NULL,
                        progress = 0, message = 'queued again: the previous attempt was lost',
                        updated_at = $1
         WHERE state = 'running'
           AND (lease_expires_at < $1 OR (lease_owner LIKE $2 AND lease_owner NOT LIKE $3))",
        now,
        node,
        live
    )
    .execute(&mut *tx)
    .await?;
    Ok(failed.rows_affected() + queued.rows_affected())
}

/// At start, before [`reap`]: counts a crash against every job still `running` under a dead
/// process of this node (`owner_prefix%` but not `live_prefix%`), and quarantines (fails,
/// with the reason) those that had crashed a process before, so a job that kills the server
/// runs at most twice. Returns how many jobs were quarantined.
pub async fn quarantine_crashed(
    tx: &mut SqliteConnection,
    owner_prefix: &str,
    live_prefix: &str,
) -> Result<u64, sqlx::Error> {
    let now = now_ms();
    let node = format!("{owner_prefix}%");
    let live = format!("{live_prefix}%");
    let failed = sqlx::query!(
        "UPDATE job SET state = 'failed', lease_owner = NULL, lease_expires_at = NULL,
                        crashes = crashes + 1,
                        error = 'quarantined: the server process died twice while running this job',
                        message = 'failed', finished_at = $1, updated_at = $1
         WHERE state = 'running' AND crashes >= 1
           AND lease_owner LIKE $2 AND lease_owner NOT LIKE $3",
        now,
        node,
        live
    )
    .execute(&mut *tx)
    .await?;
    sqlx::query!(
        "UPDATE job SET crashes = crashes + 1, updated_at = $1
         WHERE state = 'running' AND lease_owner LIKE $2 AND lease_owner NOT LIKE $3",
        now,
        node,
        live
    )
    .execute(&mut *tx)
    .await?;
    Ok(failed.rows_affected())
}

/// Asks a job to stop: a queued job is cancelled at once, a running one is flagged for its
/// worker to honour between steps. Finished jobs are left as they are. Returns the job.
pub async fn request_cancel(
    tx: &mut SqliteConnection,
    job_id: i64,
) -> Result<Option<Job>, sqlx::Error> {
    let now = now_ms();
    sqlx::query!(
        "UPDATE job SET state = 'cancelled', message = 'cancelled', finished_at = $2,
                        updated_at = $2
         WHERE job_id = $1 AND state = 'queued'",
        job_id,
        now
    )
    .execute(&mut *tx)
    .await?;
    sqlx::query!(
        "UPDATE job SET cancel_requested = 1, message = 'cancelling', updated_at = $2
         WHERE job_id = $1 AND state = 'running'",
        job_id,
        now
    )
    .execute(&mut *tx)
    .await?;
    get(&mut *tx, job_id).await
}
