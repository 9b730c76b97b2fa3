//! The `wing_template` table.

use sqlx::SqliteConnection;

use super::now_ms;

/// A row of `wing_template`.
#[derive(Debug, Clone)]
pub struct WingTemplate {
    pub wing_template_id: i64,
    pub trial_id: i64,
    pub name: String,
    pub template_json: String,
    pub version: i64,
    pub created_at: i64,
    pub updated_at: i64,
}

/// Inserts a template and returns its id.
pub async fn insert(
    tx: &mut SqliteConnection,
    trial_id: i64,
    name: &str,
    template_json: &str,
) -> Result<i64, sqlx::Error> {
    let now = now_ms();
    sqlx::query_scalar!(
        r#"INSERT INTO wing_template (trial_id, name, template_json, created_at, updated_at)
           VALUES ($1, $2, $3, $4, $4) RETURNING wing_template_id AS "id!: i64""#,
        trial_id,
        name,
        template_json,
        now
    )
    .fetch_one(tx)
    .await
}

/// A trial's templates ordered by name.
pub async fn list(
    conn: impl sqlx::SqliteExecutor<'_>,
    trial_id: i64,
) -> Result<Vec<WingTemplate>, sqlx::Error> {
    sqlx::query_as!(
        WingTemplate,
        r#"SELECT wing_template_id AS "wing_template_id!: i64", trial_id, name, template_json,
                  version, created_at, updated_at
           FROM wing_template WHERE trial_id = $1 ORDER BY name"#,
        trial_id
    )
    .fetch_all(conn)
    .await
}

/// The template with this id, if any.
pub async fn get(
    conn: impl sqlx::SqliteExecutor<'_>,
    wing_template_id: i64,
) -> Result<Option<WingTemplate>, sqlx::Error> {
    sqlx::query_as!(
        WingTemplate,
        r#"SELECT wing_template_id AS "wing_template_id!: i64", trial_id, name, template_json,
                  version, created_at, updated_at
           FROM wing_template WHERE wing_template_id = $1"#,
        wing_template_id
    )
    .fetch_optional(conn)
    .await
}

/// Replaces a template's name and content and bumps its version.
pub async fn update(
    tx: &mut SqliteConnection,
    wing_template_id: i64,
    name: &str,
    template_json: &str,
) -> Result<(), sqlx::Error> {
    let now = now_ms();
    sqlx::query!(
        "UPDATE wing_template SET name = $2, template_json = $3, version = version + 1,
                updated_at = $4
         WHERE wing_template_id = $1",
        wing_template_id,
        name,
        template_json,
        now
    )
    .execute(tx)
    .await?;
    Ok(())
}

/// Deletes a template.
pub async fn delete(tx: &mut SqliteConnection, wing_template_id: i64) -> Result<(), sqlx::Error> {
    sqlx::query!(
        "DELETE FROM wing_template WHERE wing_template_id = $1",
        wing_template_id
    )
    .execute(tx)
    .await?;
    Ok(())
}
