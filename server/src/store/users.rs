//! The `user` table.

use sqlx::{SqliteConnection, SqlitePool};

use super::{Window, now_ms};

/// A row of `user`.
#[derive(Debug, Clone)]
pub struct User {
    pub user_id: i64,
    pub username: String,
    pub display_name: String,
    pub role: String,
    pub password_hash: Option<String>,
    pub disabled: bool,
    pub version: i64,
    pub created_at: i64,
    pub updated_at: i64,
}

/// What `insert` needs.
#[derive(Debug)]
pub struct NewUser<'a> {
    pub username: &'a str,
    pub display_name: &'a str,
    pub role: &'a str,
    pub password_hash: Option<&'a str>,
}

/// Inserts a user and returns its id.
pub async fn insert(tx: &mut SqliteConnection, new: &NewUser<'_>) -> Result<i64, sqlx::Error> {
    let now = now_ms();
    let id = sqlx::query_scalar!(
        r#"INSERT INTO user (username, display_name, role, password_hash, created_at, updated_at)
           VALUES ($1, $2, $3, $4, $5, $5) RETURNING user_id AS "user_id!: i64""#,
        new.username,
        new.display_name,
        new.role,
        new.password_hash,
        now
    )
    .fetch_one(tx)
    .await?;
    Ok(id)
}

/// The user with this id, if any.
pub async fn get(
    conn: impl sqlx::SqliteExecutor<'_>,
    user_id: i64,
) -> Result<Option<User>, sqlx::Error> {
    sqlx::query_as!(
        User,
        r#"SELECT user_id AS "user_id!: i64", username, display_name, role, password_hash,
                  disabled AS "disabled: bool", version, created_at, updated_at
           FROM user WHERE user_id = $1"#,
        user_id
    )
    .fetch_optional(conn)
    .await
}

/// The user with this username (case-insensitive), if any.
pub async fn by_username(
    conn: impl sqlx::SqliteExecutor<'_>,
    username: &str,
) -> Result<Option<User>, sqlx::Error> {
    sqlx::query_as!(
        User,
        r#"SELECT user_id AS "user_id!: i64", username, display_name, role, password_hash,
                  disabled AS "disabled: bool", version, created_at, updated_at
           FROM user WHERE username = $1"#,
        username
    )
    .fetch_optional(conn)
    .await
}

/// A page of users ordered by id, and the total count.
pub async fn list(pool: &SqlitePool, w: Window) -> Result<(Vec<User>, i64), sqlx::Error> {
    let rows = sqlx::query_as!(
        User,
        r#"SELECT user_id AS "user_id!: i64", username, display_name, role, password_hash,
                  disabled AS "disabled: bool", version, created_at, updated_at
           FROM user ORDER BY user_id LIMIT $1 OFFSET $2"#,
        w.limit,
        w.offset
    )
    .fetch_all(pool)
    .await?;
    let count = sqlx::query_scalar!(r#"SELECT count(*) AS "n!: i64" FROM user"#)
        .fetch_one(pool)
        .await?;
    Ok((rows, count))
}

/// The number of users (zero on a fresh database).
pub async fn count(conn: impl sqlx::SqliteExecutor<'_>) -> Result<i64, sqlx::Error> {
    sqlx::query_scalar!(r#"SELECT count(*) AS "n!: i64" FROM user"#)
        .fetch_one(conn)
        .await
}

/// The number of enabled admins other than `except_user_id`.
pub async fn other_active_admins(
    tx: &mut SqliteConnection,
    except_user_id: i64,
) -> Result<i64, sqlx::Error> {
    sqlx::query_scalar!(
        r#"SELECT count(*) AS "n!: i64" FROM user
           WHERE role = 'admin' AND disabled = 0 AND user_id <> $1"#,
        except_user_id
    )
    .fetch_one(tx)
    .await
}

/// Writes every mutable field of `user` and bumps its version.
pub async fn update(tx: &mut SqliteConnection, user: &User) -> Result<(), sqlx::Error> {
    let now = now_ms();
    sqlx::query!(
        r#"UPDATE user SET display_name = $2, role = $3, password_hash = $4, disabled = $5,
                  version = version + 1, updated_at = $6
           WHERE user_id = $1"#,
        user.user_id,
        user.display_name,
        user.role,
        user.password_hash,
        user.disabled,
        now
    )
    .execute(tx)
    .await?;
    Ok(())
}
