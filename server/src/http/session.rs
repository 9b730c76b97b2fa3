//! Browser login: `POST /auth/login` sets an HttpOnly session cookie and returns the CSRF
//! token; `POST /auth/logout` ends it; `GET /auth/me` says who is signed in.

use std::sync::OnceLock;

use axum::Json;
use axum::extract::State;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::dto::{LoginRequest, LoginResponse, MeResponse, UserDto, timestamp};
use super::error::{ApiError, ApiResult};
use super::extract::{AppJson, Auth, SESSION_COOKIE, Via};
use crate::auth;
use crate::store::{self, now_ms};

/// The routes of this module.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(auth_login))
        .routes(routes!(auth_logout))
        .routes(routes!(auth_me))
}

/// Logs in with username and password; sets the `nodus_session` cookie.
#[utoipa::path(post, path = "/auth/login", tag = "auth", security(()),
    request_body = LoginRequest,
    responses(
        (status = 200, description = "Logged in; the cookie is set", body = LoginResponse,
         headers(("Set-Cookie" = String, description = "The HttpOnly session cookie"))),
        (status = 401, description = "Unknown user or wrong password", body = super::error::Problem),
    ))]
async fn auth_login(
    State(state): State<AppState>,
    AppJson(req): AppJson<LoginRequest>,
) -> ApiResult<Response> {
    let user = store::users::by_username(state.db.read(), &req.username).await?;
    let hash = user
        .as_ref()
        .and_then(|u| u.password_hash.clone())
        .unwrap_or_else(|| dummy_hash().to_string());
    // Verify even for unknown users, so that response time does not reveal which exist.
    let ok = tokio::task::spawn_blocking(move || auth::verify_password(&req.password, &hash))
        .await
        .map_err(anyhow::Error::from)?;
    let user = match user {
        Some(u) if ok && !u.disabled && u.password_hash.is_some() => u,
        _ => {
            return Err(ApiError::Unauthorized(
                "unknown username or wrong password".into(),
            ));
        }
    };
    let session = auth::new_session();
    let lifetime_ms = (state.config.session_hours * 3_600_000) as i64;
    let expires_at = now_ms() + lifetime_ms;
    let mut tx = state.db.begin_write().await?;
    store::sessions::insert(
        &mut tx,
        user.user_id,
        &session.sha256,
        &session.csrf_token,
        expires_at,
    )
    .await?;
    tx.commit().await?;
    let cookie = format!(
        "{SESSION_COOKIE}={}; Path=/; HttpOnly; SameSite=Lax; Max-Age={}{}",
        session.secret,
        lifetime_ms / 1000,
        if state.config.secure_cookies {
            "; Secure"
        } else {
            ""
        }
    );
    let body = LoginResponse {
        user: UserDto::try_from(user)?,
        csrf_token: session.csrf_token,
        expires_at: timestamp(expires_at),
    };
    let mut res = Json(body).into_response();
    res.headers_mut().insert(
        header::SET_COOKIE,
        HeaderValue::from_str(&cookie).map_err(anyhow::Error::from)?,
    );
    Ok(res)
}

/// Ends the current browser session and clears its cookie. With a bearer token it only
/// clears the cookie: tokens are revoked with `DELETE /tokens/{token_id}`.
#[utoipa::path(post, path = "/auth/logout", tag = "auth",
    responses((status = 204, description = "Logged out")))]
async fn auth_logout(State(state): State<AppState>, auth: Auth) -> ApiResult<Response> {
    if let Via::Session { session_id } = auth.user.via {
        let mut tx = state.db.begin_write().await?;
        store::sessions::delete(&mut tx, session_id).await?;
        tx.commit().await?;
    }
    let clear = format!("{SESSION_COOKIE}=; Path=/; HttpOnly; SameSite=Lax; Max-Age=0");
    let mut res = StatusCode::NO_CONTENT.into_response();
    res.headers_mut().insert(
        header::SET_COOKIE,
        HeaderValue::from_str(&clear).map_err(anyhow::Error::from)?,
    );
    Ok(res)
}

/// The signed-in user.
#[utoipa::path(get, path = "/auth/me", tag = "auth",
    responses((status = 200, description = "Who you are", body = MeResponse)))]
async fn auth_me(State(state): State<AppState>, auth: Auth) -> ApiResult<Json<MeResponse>> {
    let user = store::users::get(state.db.read(), auth.user.user_id)
        .await?
        .ok_or_else(|| ApiError::Unauthorized("the account no longer exists".into()))?;
    let via = match auth.user.via {
        Via::Token { .. } => "token",
        Via::Session { .. } => "session",
    };
    Ok(Json(MeResponse {
        user: UserDto::try_from(user)?,
        via: via.into(),
    }))
}

/// A valid argon2id hash of a random password, to verify against when the user is unknown.
fn dummy_hash() -> &'static str {
    static HASH: OnceLock<String> = OnceLock::new();
    HASH.get_or_init(|| {
        auth::hash_password(&auth::new_session().secret).expect("argon2 hashes a password")
    })
}
