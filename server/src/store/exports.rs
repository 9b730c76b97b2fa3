//! The `export` table (see `migrations/0009_exports.sql`).

use sqlx::SqliteConnection;

use super::now_ms;

/// A row of `export`.
#[derive(Debug, Clone)]
pub struct Export {
    pub export_id: i64,
    /// What was exported: a reconstruction or an aggregate.
    pub reconstruction_id: Option<i64>,
    pub aggregate_id: Option<i64>,
    pub options_json: String,
    pub inputs_key: String,
    pub stale_reasons_json: String,
    pub job_id: i64,
    pub zip_sha256: String,
    pub size_bytes: i64,
    pub files_json: String,
    pub created_at: i64,
}

/// What [`insert`] needs.
#[derive(Debug)]
pub struct NewExport<'a> {
    pub reconstruction_id: Option<i64>,
    pub aggregate_id: Option<i64>,
    pub options_json: &'a str,
    pub inputs_key: &'a str,
    pub stale_reasons_json: &'a str,
    pub job_id: i64,
    pub zip_sha256: &'a str,
    pub size_bytes: i64,
    pub files_json: &'a str,
}

/// Inserts an export; returns its id.
pub async fn insert(tx: &mut SqliteConnection, e: &NewExport<'_>) -> Result<i64, sqlx::Error> {
    let now = now_ms();
    sqlx::query_scalar!(
        r#"INSERT INTO export (reconstruction_id, aggregate_id, options_json, inputs_key,
                   stale_reasons_json, job_id, zip_sha256, size_bytes, files_json, created_at)
           VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10)
           RETURNING export_id AS "id!: i64""#,
        e.reconstruction_id,
        e.aggregate_id,
        e.options_json,
        e.inputs_key,
        e.stale_reasons_json,
        e.job_id,
        e.zip_sha256,
        e.size_bytes,
        e.files_json,
        now
    )
    .fetch_one(tx)
    .await
}

/// The export with this id, if any.
pub async fn get(
    conn: impl sqlx::SqliteExecutor<'_>,
    export_id: i64,
) -> Result<Option<Export>, sqlx::Error> {
    sqlx::query_as!(
        Export,
        r#"SELECT export_id AS "export_id!: i64", reconstruction_id, aggregate_id, options_json,
                  inputs_key,
                  stale_reasons_json, job_id, zip_sha256, size_bytes, files_json, created_at
           FROM export WHERE export_id = $1"#,
        export_id
    )
    .fetch_optional(conn)
    .await
}
