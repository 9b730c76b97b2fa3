//! The `reconstruction` table (see `migrations/0006_jobs.sql`).

use sqlx::SqliteConnection;

use super::{Window, now_ms};

/// A row of `reconstruction`.
#[derive(Debug, Clone)]
pub struct Reconstruction {
    pub reconstruction_id: i64,
    pub trial_id: i64,
    pub digitization_id: i64,
    pub operator_id: i64,
    pub digitization_version: i64,
    pub calibration_id: i64,
    pub calibration_version: i64,
    pub templates_json: String,
    pub options_json: String,
    /// The sufficiency criteria (JSON); `None` for reconstructions made before they existed
    /// (`migrations/0010_reconstruction_sufficiency.sql`).
    pub sufficiency_json: Option<String>,
    pub inputs_key: String,
    pub job_id: i64,
    pub result_sha256: String,
    pub summary_json: String,
    pub created_at: i64,
}

/// What [`insert`] needs.
#[derive(Debug)]
pub struct NewReconstruction<'a> {
    pub trial_id: i64,
    pub digitization_id: i64,
    pub operator_id: i64,
    pub digitization_version: i64,
    pub calibration_id: i64,
    pub calibration_version: i64,
    pub templates_json: &'a str,
    pub options_json: &'a str,
    pub sufficiency_json: &'a str,
    pub inputs_key: &'a str,
    pub job_id: i64,
    pub result_sha256: &'a str,
    pub summary_json: &'a str,
}

/// Inserts a reconstruction; returns its id.
pub async fn insert(
    tx: &mut SqliteConnection,
    r: &NewReconstruction<'_>,
) -> Result<i64, sqlx::Error> {
    let now = now_ms();
    sqlx::query_scalar!(
        r#"INSERT INTO reconstruction (trial_id, digitization_id, operator_id,
                   digitization_version, calibration_id, calibration_version, templates_json,
                   options_json, sufficiency_json, inputs_key, job_id, result_sha256,
                   summary_json, created_at)
           VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14)
           RETURNING reconstruction_id AS "id!: i64""#,
        r.trial_id,
        r.digitization_id,
        r.operator_id,
        r.digitization_version,
        r.calibration_id,
        r.calibration_version,
        r.templates_json,
        r.options_json,
        r.sufficiency_json,
        r.inputs_key,
        r.job_id,
        r.result_sha256,
        r.summary_json,
        now
    )
    .fetch_one(tx)
    .await
}

/// The reconstruction with this id, if any.
pub async fn get(
    conn: impl sqlx::SqliteExecutor<'_>,
    reconstruction_id: i64,
) -> Result<Option<Reconstruction>, sqlx::Error> {
    sqlx::query_as!(
        Reconstruction,
        r#"SELECT reconstruction_id AS "reconstruction_id!: i64", trial_id, digitization_id,
                  operator_id, digitization_version, calibration_id, calibration_version,
                  templates_json, options_json, sufficiency_json, inputs_key, job_id,
                  result_sha256,
                  summary_json, created_at
           FROM reconstruction WHERE reconstruction_id = $1"#,
        reconstruction_id
    )
    .fetch_optional(conn)
    .await
}

/// The reconstruction a job made, if any.
pub async fn of_job(
    conn: impl sqlx::SqliteExecutor<'_>,
    job_id: i64,
) -> Result<Option<Reconstruction>, sqlx::Error> {
    sqlx::query_as!(
        Reconstruction,
        r#"SELECT reconstruction_id AS "reconstruction_id!: i64", trial_id, digitization_id,
                  operator_id, digitization_version, calibration_id, calibration_version,
                  templates_json, options_json, sufficiency_json, inputs_key, job_id,
                  result_sha256,
                  summary_json, created_at
           FROM reconstruction WHERE job_id = $1"#,
        job_id
    )
    .fetch_optional(conn)
    .await
}

/// The reconstruction of a digitization made from exactly these inputs, if any.
pub async fn by_inputs(
    conn: impl sqlx::SqliteExecutor<'_>,
    digitization_id: i64,
    inputs_key: &str,
) -> Result<Option<Reconstruction>, sqlx::Error> {
    sqlx::query_as!(
        Reconstruction,
        r#"SELECT reconstruction_id AS "reconstruction_id!: i64", trial_id, digitization_id,
                  operator_id, digitization_version, calibration_id, calibration_version,
                  templates_json, options_json, sufficiency_json, inputs_key, job_id,
                  result_sha256,
                  summary_json, created_at
           FROM reconstruction WHERE digitization_id = $1 AND inputs_key = $2"#,
        digitization_id,
        inputs_key
    )
    .fetch_optional(conn)
    .await
}

/// A page of a trial's reconstructions by id, and their count.
pub async fn list_in(
    conn: &mut SqliteConnection,
    trial_id: i64,
    w: Window,
) -> Result<(Vec<Reconstruction>, i64), sqlx::Error> {
    let rows = sqlx::query_as!(
        Reconstruction,
        r#"SELECT reconstruction_id AS "reconstruction_id!: i64", trial_id, digitization_id,
                  operator_id, digitization_version, calibration_id, calibration_version,
                  templates_json, options_json, sufficiency_json, inputs_key, job_id,
                  result_sha256,
                  summary_json, created_at
           FROM reconstruction WHERE trial_id = $1
           ORDER BY reconstruction_id LIMIT $2 OFFSET $3"#,
        trial_id,
        w.limit,
        w.offset
    )
    .fetch_all(&mut *conn)
    .await?;
    let count = sqlx::query_scalar!(
        r#"SELECT count(*) AS "n!: i64" FROM reconstruction WHERE trial_id = $1"#,
        trial_id
    )
    .fetch_one(&mut *conn)
    .await?;
    Ok((rows, count))
}
