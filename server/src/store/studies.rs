//! The `study` table.

use sqlx::{SqliteConnection, SqlitePool};

use super::{Window, now_ms};

/// A row of `study`.
#[derive(Debug, Clone)]
pub struct Study {
    pub study_id: i64,
    pub name: String,
    pub description: String,
    pub created_by: Option<i64>,
    pub version: i64,
    pub created_at: i64,
    pub updated_at: i64,
}

/// Inserts a study and returns its id.
pub async fn insert(
    tx: &mut SqliteConnection,
    name: &str,
    description: &str,
    created_by: i64,
) -> Result<i64, sqlx::Error> {
    let now = now_ms();
    sqlx::query_scalar!(
        r#"INSERT INTO study (name, description, created_by, created_at, updated_at)
           VALUES ($1, $2, $3, $4, $4) RETURNING study_id AS "id!: i64""#,
        name,
        description,
        created_by,
        now
    )
    .fetch_one(tx)
    .await
}

/// The study with this id, if any.
pub async fn get(
    conn: impl sqlx::SqliteExecutor<'_>,
    study_id: i64,
) -> Result<Option<Study>, sqlx::Error> {
    sqlx::query_as!(
        Study,
        r#"SELECT study_id AS "study_id!: i64", name, description, created_by, version,
                  created_at, updated_at
           FROM study WHERE study_id = $1"#,
        study_id
    )
    .fetch_optional(conn)
    .await
}

/// The id of the study called `name`, if any.
pub async fn by_name(
    conn: impl sqlx::SqliteExecutor<'_>,
    name: &str,
) -> Result<Option<i64>, sqlx::Error> {
    sqlx::query_scalar!(
        r#"SELECT study_id AS "id!: i64" FROM study WHERE name = $1"#,
        name
    )
    .fetch_optional(conn)
    .await
}

/// A page of studies ordered by id, and the total count.
pub async fn list(pool: &SqlitePool, w: Window) -> Result<(Vec<Study>, i64), sqlx::Error> {
    let rows = sqlx::query_as!(
        Study,
        r#"SELECT study_id AS "study_id!: i64", name, description, created_by, version,
                  created_at, updated_at
           FROM study ORDER BY study_id LIMIT $1 OFFSET $2"#,
        w.limit,
        w.offset
    )
    .fetch_all(pool)
    .await?;
    let count = sqlx::query_scalar!(r#"SELECT count(*) AS "n!: i64" FROM study"#)
        .fetch_one(pool)
        .await?;
    Ok((rows, count))
}

/// Writes the mutable fields of `study` and bumps its version.
pub async fn update(tx: &mut SqliteConnection, study: &Study) -> Result<(), sqlx::Error> {
    let now = now_ms();
    sqlx::query!(
        "UPDATE study SET name = $2, description = $3, version = version + 1, updated_at = $4
         WHERE study_id = $1",
        study.study_id,
        study.name,
        study.description,
        now
    )
    .execute(tx)
    .await?;
    Ok(())
}

/// Deletes a study (the foreign keys refuse it while trials refer to it).
pub async fn delete(tx: &mut SqliteConnection, study_id: i64) -> Result<(), sqlx::Error> {
    sqlx::query!("DELETE FROM study WHERE study_id = $1", study_id)
        .execute(tx)
        .await?;
    Ok(())
}
