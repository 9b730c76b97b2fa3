//! The `session` table (browser logins).

use sqlx::{SqliteConnection, SqlitePool};

use super::now_ms;

/// A live session: who, and the CSRF token the browser must echo on writes.
#[derive(Debug, Clone)]
pub struct Session {
    pub session_id: i64,
    pub user_id: i64,
    pub csrf_token: String,
    pub expires_at: i64,
}

/// Inserts a session.
pub async fn insert(
    tx: &mut SqliteConnection,
    user_id: i64,
    secret_sha256: &[u8],
    csrf_token: &str,
    expires_at: i64,
) -> Result<(), sqlx::Error> {
    let now = now_ms();
    sqlx::query!(
        "INSERT INTO session (user_id, secret_sha256, csrf_token, created_at, expires_at)
         VALUES ($1, $2, $3, $4, $5)",
        user_id,
        secret_sha256,
        csrf_token,
        now,
        expires_at
    )
    .execute(tx)
    .await?;
    Ok(())
}

/// The unexpired session whose cookie secret hashes to `secret_sha256`.
pub async fn by_hash(
    pool: &SqlitePool,
    secret_sha256: &[u8],
) -> Result<Option<Session>, sqlx::Error> {
    let now = now_ms();
    sqlx::query_as!(
        Session,
        r#"SELECT session_id AS "session_id!: i64", user_id, csrf_token, expires_at
           FROM session WHERE secret_sha256 = $1 AND expires_at > $2"#,
        secret_sha256,
        now
    )
    .fetch_optional(pool)
    .await
}

/// Ends a session, and every expired one while at it.
pub async fn delete(tx: &mut SqliteConnection, session_id: i64) -> Result<(), sqlx::Error> {
    let now = now_ms();
    sqlx::query!(
        "DELETE FROM session WHERE session_id = $1 OR expires_at <= $2",
        session_id,
        now
    )
    .execute(tx)
    .await?;
    Ok(())
}
