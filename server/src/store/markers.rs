//! The `marker` table.

use sqlx::SqliteConnection;

/// A row of `marker`.
#[derive(Debug, Clone)]
pub struct Marker {
    pub marker_id: i64,
    pub name: String,
    pub ordinal: i64,
}

/// A trial's markers in their order.
pub async fn list(
    conn: impl sqlx::SqliteExecutor<'_>,
    trial_id: i64,
) -> Result<Vec<Marker>, sqlx::Error> {
    sqlx::query_as!(
        Marker,
        r#"SELECT marker_id AS "marker_id!: i64", name, ordinal FROM marker
           WHERE trial_id = $1 ORDER BY ordinal, marker_id"#,
        trial_id
    )
    .fetch_all(conn)
    .await
}

/// The id of the trial's marker called `name`, creating it (after the last one) if needed.
pub async fn ensure(
    tx: &mut SqliteConnection,
    trial_id: i64,
    name: &str,
) -> Result<i64, sqlx::Error> {
    if let Some(id) = sqlx::query_scalar!(
        r#"SELECT marker_id AS "id!: i64" FROM marker WHERE trial_id = $1 AND name = $2"#,
        trial_id,
        name
    )
    .fetch_optional(&mut *tx)
    .await?
    {
        return Ok(id);
    }
    sqlx::query_scalar!(
        r#"INSERT INTO marker (trial_id, name, ordinal)
           VALUES ($1, $2, (SELECT coalesce(max(ordinal), 0) + 1 FROM marker WHERE trial_id = $1))
           RETURNING marker_id AS "id!: i64""#,
        trial_id,
        name
    )
    .fetch_one(&mut *tx)
    .await
}
