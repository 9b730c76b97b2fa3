//! The `template_height_map` and `template_venation` tables: a wing template's mesosurface
//! inputs (issue 10), one height map and one venation texture per template, each versioned
//! by upload count. The blobs they name are recorded with `images::insert_blob` first.

use sqlx::SqliteConnection;

use super::now_ms;

/// A row of `template_height_map` that is present (not deleted).
#[derive(Debug, Clone)]
pub struct HeightMapRow {
    pub wing_template_id: i64,
    /// `png`, `profiles` or `procedural`.
    pub kind: String,
    /// recon's `HeightMapDescription` as JSON.
    pub description_json: String,
    /// The uploaded PNG or CSV, if the kind has one.
    pub sha256: Option<String>,
    pub version: i64,
    pub updated_by: Option<i64>,
    pub updated_at: i64,
}

/// A row of `template_venation`.
#[derive(Debug, Clone)]
pub struct VenationRow {
    pub wing_template_id: i64,
    pub source_sha256: String,
    pub texture_sha256: String,
    pub params_json: String,
    /// The template version the texture's UV map was computed on.
    pub template_version: i64,
    pub version: i64,
    pub updated_by: Option<i64>,
    pub updated_at: i64,
}

/// The template's height map, if it has one.
pub async fn height_map(
    conn: impl sqlx::SqliteExecutor<'_>,
    wing_template_id: i64,
) -> Result<Option<HeightMapRow>, sqlx::Error> {
    sqlx::query_as!(
        HeightMapRow,
        r#"SELECT wing_template_id AS "wing_template_id!: i64", kind, description_json, sha256,
                  version, updated_by, updated_at
           FROM template_height_map WHERE wing_template_id = $1 AND present = 1"#,
        wing_template_id
    )
    .fetch_optional(conn)
    .await
}

/// Sets the template's height map, bumping its version (1 on the first upload; a deleted
/// map's version carries on). Returns the new version.
pub async fn put_height_map(
    tx: &mut SqliteConnection,
    wing_template_id: i64,
    kind: &str,
    description_json: &str,
    sha256: Option<&str>,
    user_id: Option<i64>,
) -> Result<i64, sqlx::Error> {
    let now = now_ms();
    sqlx::query_scalar!(
        r#"INSERT INTO template_height_map
               (wing_template_id, kind, description_json, sha256, version, present, updated_by,
                updated_at)
           VALUES ($1, $2, $3, $4, 1, 1, $5, $6)
           ON CONFLICT (wing_template_id) DO UPDATE SET
               kind = excluded.kind, description_json = excluded.description_json,
               sha256 = excluded.sha256, version = template_height_map.version + 1,
               present = 1, updated_by = excluded.updated_by, updated_at = excluded.updated_at
           RETURNING version AS "version!: i64""#,
        wing_template_id,
        kind,
        description_json,
        sha256,
        user_id,
        now
    )
    .fetch_one(tx)
    .await
}

/// Removes the template's height map (keeping its version count). False if it had none.
pub async fn delete_height_map(
    tx: &mut SqliteConnection,
    wing_template_id: i64,
    user_id: Option<i64>,
) -> Result<bool, sqlx::Error> {
    let now = now_ms();
    let done = sqlx::query!(
        "UPDATE template_height_map SET present = 0, updated_by = $2, updated_at = $3
         WHERE wing_template_id = $1 AND present = 1",
        wing_template_id,
        user_id,
        now
    )
    .execute(tx)
    .await?;
    Ok(done.rows_affected() > 0)
}

/// The template's venation, if it has one.
pub async fn venation(
    conn: impl sqlx::SqliteExecutor<'_>,
    wing_template_id: i64,
) -> Result<Option<VenationRow>, sqlx::Error> {
    sqlx::query_as!(
        VenationRow,
        r#"SELECT wing_template_id AS "wing_template_id!: i64", source_sha256, texture_sha256,
                  params_json, template_version, version, updated_by, updated_at
           FROM template_venation WHERE wing_template_id = $1"#,
        wing_template_id
    )
    .fetch_optional(conn)
    .await
}

/// Sets the template's venation, bumping its version. Returns the new version.
#[allow(clippy::too_many_arguments)]
pub async fn put_venation(
    tx: &mut SqliteConnection,
    wing_template_id: i64,
    source_sha256: &str,
    texture_sha256: &str,
    params_json: &str,
    template_version: i64,
    user_id: Option<i64>,
) -> Result<i64, sqlx::Error> {
    let now = now_ms();
    sqlx::query_scalar!(
        r#"INSERT INTO template_venation
               (wing_template_id, source_sha256, texture_sha256, params_json, template_version,
                version, updated_by, updated_at)
           VALUES ($1, $2, $3, $4, $5, 1, $6, $7)
           ON CONFLICT (wing_template_id) DO UPDATE SET
               source_sha256 = excluded.source_sha256, texture_sha256 = excluded.texture_sha256,
               params_json = excluded.params_json, template_version = excluded.template_version,
               version = template_venation.version + 1, updated_by = excluded.updated_by,
               updated_at = excluded.updated_at
           RETURNING version AS "version!: i64""#,
        wing_template_id,
        source_sha256,
        texture_sha256,
        params_json,
        template_version,
        user_id,
        now
    )
    .fetch_one(tx)
    .await
}
