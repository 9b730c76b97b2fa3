//! What `/readyz` asks of the database.

use sqlx::SqlitePool;

/// The versions of the migrations applied successfully, in order.
pub async fn applied_migrations(pool: &SqlitePool) -> Result<Vec<i64>, sqlx::Error> {
    let rows = sqlx::query_scalar!(
        r#"SELECT version AS "version!: i64" FROM _sqlx_migrations WHERE success = 1 ORDER BY version"#
    )
    .fetch_all(pool)
    .await?;
    Ok(rows)
}
