//! The `aggregate` and `aggregate_member` tables (see `migrations/0006_jobs.sql`).

use sqlx::SqliteConnection;

use super::{Window, now_ms};

/// A row of `aggregate`.
#[derive(Debug, Clone)]
pub struct Aggregate {
    pub aggregate_id: i64,
    pub trial_id: i64,
    pub inputs_key: String,
    pub job_id: i64,
    pub result_sha256: String,
    pub created_at: i64,
}

/// Inserts an aggregate and its members; returns its id.
pub async fn insert(
    tx: &mut SqliteConnection,
    trial_id: i64,
    inputs_key: &str,
    job_id: i64,
    result_sha256: &str,
    members: &[i64],
) -> Result<i64, sqlx::Error> {
    let now = now_ms();
    let id = sqlx::query_scalar!(
        r#"INSERT INTO aggregate (trial_id, inputs_key, job_id, result_sha256, created_at)
           VALUES ($1, $2, $3, $4, $5) RETURNING aggregate_id AS "id!: i64""#,
        trial_id,
        inputs_key,
        job_id,
        result_sha256,
        now
    )
    .fetch_one(&mut *tx)
    .await?;
    for m in members {
        sqlx::query!(
            "INSERT INTO aggregate_member (aggregate_id, reconstruction_id) VALUES ($1, $2)",
            id,
            m
        )
        .execute(&mut *tx)
        .await?;
    }
    Ok(id)
}

/// The aggregate with this id, if any.
pub async fn get(
    conn: impl sqlx::SqliteExecutor<'_>,
    aggregate_id: i64,
) -> Result<Option<Aggregate>, sqlx::Error> {
    sqlx::query_as!(
        Aggregate,
        r#"SELECT aggregate_id AS "aggregate_id!: i64", trial_id, inputs_key, job_id,
                  result_sha256, created_at
           FROM aggregate WHERE aggregate_id = $1"#,
        aggregate_id
    )
    .fetch_optional(conn)
    .await
}

/// The reconstructions an aggregate combined, ascending.
pub async fn members(
    conn: impl sqlx::SqliteExecutor<'_>,
    aggregate_id: i64,
) -> Result<Vec<i64>, sqlx::Error> {
    sqlx::query_scalar!(
        r#"SELECT reconstruction_id AS "id!: i64" FROM aggregate_member
           WHERE aggregate_id = $1 ORDER BY reconstruction_id"#,
        aggregate_id
    )
    .fetch_all(conn)
    .await
}

/// A page of a trial's aggregates by id, and their count.
pub async fn list_in(
    conn: &mut SqliteConnection,
    trial_id: i64,
    w: Window,
) -> Result<(Vec<Aggregate>, i64), sqlx::Error> {
    let rows = sqlx::query_as!(
        Aggregate,
        r#"SELECT aggregate_id AS "aggregate_id!: i64", trial_id, inputs_key, job_id,
                  result_sha256, created_at
           FROM aggregate WHERE trial_id = $1
           ORDER BY aggregate_id LIMIT $2 OFFSET $3"#,
        trial_id,
        w.limit,
        w.offset
    )
    .fetch_all(&mut *conn)
    .await?;
    let count = sqlx::query_scalar!(
        r#"SELECT count(*) AS "n!: i64" FROM aggregate WHERE trial_id = $1"#,
        trial_id
    )
    .fetch_one(&mut *conn)
    .await?;
    Ok((rows, count))
}
