//! The `camera` table.

use sqlx::{SqliteConnection, SqlitePool};

use super::{Window, now_ms};

/// A row of `camera`.
#[derive(Debug, Clone)]
pub struct Camera {
    pub camera_id: i64,
    pub trial_id: i64,
    pub name: String,
    pub width_px: i64,
    pub height_px: i64,
    pub version: i64,
    pub created_at: i64,
    pub updated_at: i64,
}

/// Inserts a camera and returns its id.
pub async fn insert(
    tx: &mut SqliteConnection,
    trial_id: i64,
    name: &str,
    width_px: i64,
    height_px: i64,
) -> Result<i64, sqlx::Error> {
    let now = now_ms();
    sqlx::query_scalar!(
        r#"INSERT INTO camera (trial_id, name, width_px, height_px, created_at, updated_at)
           VALUES ($1, $2, $3, $4, $5, $5) RETURNING camera_id AS "id!: i64""#,
        trial_id,
        name,
        width_px,
        height_px,
        now
    )
    .fetch_one(tx)
    .await
}

/// The camera with this id, if any.
pub async fn get(
    conn: impl sqlx::SqliteExecutor<'_>,
    camera_id: i64,
) -> Result<Option<Camera>, sqlx::Error> {
    sqlx::query_as!(
        Camera,
        r#"SELECT camera_id AS "camera_id!: i64", trial_id, name, width_px, height_px, version,
                  created_at, updated_at
           FROM camera WHERE camera_id = $1"#,
        camera_id
    )
    .fetch_optional(conn)
    .await
}

/// A page of a trial's cameras ordered by id, and their count.
pub async fn list(
    pool: &SqlitePool,
    trial_id: i64,
    w: Window,
) -> Result<(Vec<Camera>, i64), sqlx::Error> {
    let rows = sqlx::query_as!(
        Camera,
        r#"SELECT camera_id AS "camera_id!: i64", trial_id, name, width_px, height_px, version,
                  created_at, updated_at
           FROM camera WHERE trial_id = $1 ORDER BY camera_id LIMIT $2 OFFSET $3"#,
        trial_id,
        w.limit,
        w.offset
    )
    .fetch_all(pool)
    .await?;
    let count = sqlx::query_scalar!(
        r#"SELECT count(*) AS "n!: i64" FROM camera WHERE trial_id = $1"#,
        trial_id
    )
    .fetch_one(pool)
    .await?;
    Ok((rows, count))
}

/// Writes the mutable fields of `c` and bumps its version.
pub async fn update(tx: &mut SqliteConnection, c: &Camera) -> Result<(), sqlx::Error> {
    let now = now_ms();
    sqlx::query!(
        "UPDATE camera SET name = $2, width_px = $3, height_px = $4, version = version + 1,
                updated_at = $5
         WHERE camera_id = $1",
        c.camera_id,
        c.name,
        c.width_px,
        c.height_px,
        now
    )
    .execute(tx)
    .await?;
    Ok(())
}

/// Deletes a camera.
pub async fn delete(tx: &mut SqliteConnection, camera_id: i64) -> Result<(), sqlx::Error> {
    sqlx::query!("DELETE FROM camera WHERE camera_id = $1", camera_id)
        .execute(tx)
        .await?;
    Ok(())
}
