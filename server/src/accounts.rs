//! Account operations shared by the HTTP API and the `nodus user` / `nodus token` commands,
//! so that both make users and tokens the same way.

use crate::auth::{self, Role};
use crate::store::{self, Db, now_ms};

/// Rules for usernames: 1–64 of `A–Z a–z 0–9 . _ -`.
pub fn username_problem(username: &str) -> Option<&'static str> {
    let ok_chars = username
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'));
    if username.is_empty() || username.len() > 64 || !ok_chars {
        Some("must be 1 to 64 of the characters A-Z a-z 0-9 . _ -")
    } else {
        None
    }
}

/// Shortest password accepted. NIST SP 800-63B asks for at least 8; lab accounts guard
/// unpublished data, so Nodus asks a little more.
pub const MIN_PASSWORD_CHARS: usize = 10;

/// Rules for passwords: at least [`MIN_PASSWORD_CHARS`] characters, at most 1024.
pub fn password_problem(password: &str) -> Option<String> {
    let n = password.chars().count();
    if !(MIN_PASSWORD_CHARS..=1024).contains(&n) {
        Some(format!(
            "must be {MIN_PASSWORD_CHARS} to 1024 characters long"
        ))
    } else {
        None
    }
}

/// Creates a user (hashing the password, if any) and returns its id.
pub async fn create_user(
    db: &Db,
    username: &str,
    display_name: &str,
    role: Role,
    password: Option<&str>,
) -> anyhow::Result<i64> {
    let password_hash = match password {
        Some(p) => {
            let p = p.to_string();
            Some(tokio::task::spawn_blocking(move || auth::hash_password(&p)).await??)
        }
        None => None,
    };
    let mut tx = db.begin_write().await?;
    let id = store::users::insert(
        &mut tx,
        &store::users::NewUser {
            username,
            display_name,
            role: role.as_str(),
            password_hash: password_hash.as_deref(),
        },
    )
    .await?;
    tx.commit().await?;
    Ok(id)
}

/// Makes an API token for a user, expiring after `expires_in_days` if given. Returns the
/// stored row and the secret, which is never available again.
pub async fn create_token(
    db: &Db,
    user_id: i64,
    name: &str,
    expires_in_days: Option<u32>,
) -> Result<(store::tokens::Token, String), sqlx::Error> {
    let new = auth::new_api_token();
    let expires_at = expires_in_days.map(|d| now_ms() + i64::from(d) * 86_400_000);
    let mut tx = db.begin_write().await?;
    store::tokens::insert(
        &mut tx,
        &store::tokens::NewToken {
            user_id,
            name,
            prefix: &new.prefix,
            sha256: &new.sha256,
            expires_at,
        },
    )
    .await?;
    let row = store::tokens::by_prefix(&mut *tx, &new.prefix)
        .await?
        .ok_or(sqlx::Error::RowNotFound)?;
    tx.commit().await?;
    Ok((row, new.token))
}

/// On a database without users, creates the `admin` account and a token for it, and returns
/// the token (to print once). Returns `None` when users exist already.
pub async fn bootstrap_admin(db: &Db) -> anyhow::Result<Option<String>> {
    // One transaction checks and inserts, so two processes starting at once make one admin.
    let mut tx = db.begin_write().await?;
    if store::users::count(&mut *tx).await? > 0 {
        return Ok(None);
    }
    let user_id = store::users::insert(
        &mut tx,
        &store::users::NewUser {
            username: "admin",
            display_name: "Administrator",
            role: Role::Admin.as_str(),
            password_hash: None,
        },
    )
    .await?;
    tx.commit().await?;
    let (_, token) = create_token(db, user_id, "first-start admin token", None).await?;
    Ok(Some(token))
}
