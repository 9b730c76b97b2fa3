//! The `api_token` table.

use sqlx::{SqliteConnection, SqlitePool};

use super::{Window, now_ms};

/// A row of `api_token` (without the hash, which never leaves this module).
#[derive(Debug, Clone)]
pub struct Token {
    pub api_token_id: i64,
    pub user_id: i64,
    pub name: String,
    pub prefix: String,
    pub created_at: i64,
    pub expires_at: Option<i64>,
    pub last_used_at: Option<i64>,
    pub revoked_at: Option<i64>,
}

/// What `insert` needs.
#[derive(Debug)]
pub struct NewToken<'a> {
    pub user_id: i64,
    pub name: &'a str,
    pub prefix: &'a str,
    pub sha256: &'a [u8],
    pub expires_at: Option<i64>,
}

/// Inserts a token and returns its row id.
pub async fn insert(tx: &mut SqliteConnection, new: &NewToken<'_>) -> Result<i64, sqlx::Error> {
    let now = now_ms();
    sqlx::query_scalar!(
        r#"INSERT INTO api_token (user_id, name, prefix, token_sha256, created_at, expires_at)
           VALUES ($1, $2, $3, $4, $5, $6) RETURNING api_token_id AS "id!: i64""#,
        new.user_id,
        new.name,
        new.prefix,
        new.sha256,
        now,
        new.expires_at
    )
    .fetch_one(tx)
    .await
}

/// The token whose secret hashes to `sha256`, with its owner's id, if it exists at all
/// (revoked and expired tokens included: the caller decides and says why).
pub async fn by_hash(pool: &SqlitePool, sha256: &[u8]) -> Result<Option<Token>, sqlx::Error> {
    sqlx::query_as!(
        Token,
        r#"SELECT api_token_id AS "api_token_id!: i64", user_id, name, prefix, created_at,
                  expires_at, last_used_at, revoked_at
           FROM api_token WHERE token_sha256 = $1"#,
        sha256
    )
    .fetch_optional(pool)
    .await
}

/// The token with this public prefix, if any.
pub async fn by_prefix(
    conn: impl sqlx::SqliteExecutor<'_>,
    prefix: &str,
) -> Result<Option<Token>, sqlx::Error> {
    sqlx::query_as!(
        Token,
        r#"SELECT api_token_id AS "api_token_id!: i64", user_id, name, prefix, created_at,
                  expires_at, last_used_at, revoked_at
           FROM api_token WHERE prefix = $1"#,
        prefix
    )
    .fetch_optional(conn)
    .await
}

/// A page of tokens, newest first, of one user or (with `None`) of everyone, and the count.
pub async fn list(
    pool: &SqlitePool,
    user_id: Option<i64>,
    w: Window,
) -> Result<(Vec<Token>, i64), sqlx::Error> {
    let rows = sqlx::query_as!(
        Token,
        r#"SELECT api_token_id AS "api_token_id!: i64", user_id, name, prefix, created_at,
                  expires_at, last_used_at, revoked_at
           FROM api_token WHERE ($1 IS NULL OR user_id = $1)
           ORDER BY api_token_id DESC LIMIT $2 OFFSET $3"#,
        user_id,
        w.limit,
        w.offset
    )
    .fetch_all(pool)
    .await?;
    let count = sqlx::query_scalar!(
        r#"SELECT count(*) AS "n!: i64" FROM api_token WHERE ($1 IS NULL OR user_id = $1)"#,
        user_id
    )
    .fetch_one(pool)
    .await?;
    Ok((rows, count))
}

/// Marks a token revoked (idempotent: a revoked token keeps its first revocation time).
pub async fn revoke(tx: &mut SqliteConnection, api_token_id: i64) -> Result<(), sqlx::Error> {
    let now = now_ms();
    sqlx::query!(
        "UPDATE api_token SET revoked_at = coalesce(revoked_at, $2) WHERE api_token_id = $1",
        api_token_id,
        now
    )
    .execute(tx)
    .await?;
    Ok(())
}

/// Records that a token was used at `at` (ms).
pub async fn touch(
    tx: &mut SqliteConnection,
    api_token_id: i64,
    at: i64,
) -> Result<(), sqlx::Error> {
    sqlx::query!(
        "UPDATE api_token SET last_used_at = $2 WHERE api_token_id = $1",
        api_token_id,
        at
    )
    .execute(tx)
    .await?;
    Ok(())
}
