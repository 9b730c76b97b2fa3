//! API tokens: list, create (the secret is shown once), get, revoke.

use axum::Json;
use axum::extract::{OriginalUri, State};
use axum::http::StatusCode;
use axum::response::Response;
use serde::Deserialize;
use utoipa::IntoParams;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::dto::{Checks, PageQuery, Paginated, TokenCreate, TokenCreated, TokenDto};
use super::error::{ApiError, ApiResult};
use super::extract::{AppJson, AppPath, AppQuery, Auth, CurrentUser};
use super::{AppState, created};
use crate::accounts;
use crate::auth::Role;
use crate::store;

/// The routes of this module.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(tokens_list, tokens_create))
        .routes(routes!(tokens_get, tokens_revoke))
}

/// Filters of the token list.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
struct TokenFilter {
    /// Only this user's tokens (admins; others always see their own).
    user_id: Option<i64>,
}

/// Lists your tokens; admins list everyone's, or one user's with `user_id`.
#[utoipa::path(get, path = "/tokens", tag = "auth", params(PageQuery, TokenFilter),
    responses((status = 200, description = "A page of tokens", body = Paginated<TokenDto>)))]
async fn tokens_list(
    State(state): State<AppState>,
    auth: Auth,
    AppQuery(page): AppQuery<PageQuery>,
    AppQuery(filter): AppQuery<TokenFilter>,
    OriginalUri(uri): OriginalUri,
) -> ApiResult<Json<Paginated<TokenDto>>> {
    let user_id = match (auth.user.role, filter.user_id) {
        (Role::Admin, wanted) => wanted,
        (_, Some(id)) if id != auth.user.user_id => {
            return Err(ApiError::Forbidden(
                "only admins list other users' tokens".into(),
            ));
        }
        _ => Some(auth.user.user_id),
    };
    let (rows, count) = store::tokens::list(state.db.read(), user_id, page.window()?).await?;
    let results = rows.into_iter().map(TokenDto::from).collect();
    Ok(Json(Paginated::new(results, count, &page, &uri)?))
}

/// Creates a token for yourself, or (admins) for another user. The response is the only
/// time the secret is shown.
#[utoipa::path(post, path = "/tokens", tag = "auth", request_body = TokenCreate,
    responses((status = 201, description = "Created; `token` is the secret", body = TokenCreated,
               headers(("Location" = String, description = "The new token's URL")))))]
async fn tokens_create(
    State(state): State<AppState>,
    auth: Auth,
    AppJson(req): AppJson<TokenCreate>,
) -> ApiResult<Response> {
    let user_id = req.user_id.unwrap_or(auth.user.user_id);
    if user_id != auth.user.user_id && auth.user.role < Role::Admin {
        return Err(ApiError::Forbidden(
            "only admins make tokens for other users".into(),
        ));
    }
    Checks::default()
        .name("name", &req.name, 100)
        .require(
            req.expires_in_days.is_none_or(|d| (1..=3650).contains(&d)),
            "expires_in_days",
            "must be 1 to 3650",
        )
        .finish()?;
    if store::users::get(state.db.read(), user_id).await?.is_none() {
        return Err(ApiError::invalid(
            "user_id",
            format!("user {user_id} does not exist"),
        ));
    }
    let (row, token) =
        accounts::create_token(&state.db, user_id, &req.name, req.expires_in_days).await?;
    let location = format!("/api/v1/tokens/{}", row.prefix);
    let body = TokenCreated {
        info: TokenDto::from(row),
        token,
    };
    Ok(created(location, None, body))
}

/// The path of one token: its public prefix.
#[derive(Debug, Deserialize)]
struct TokenPath {
    token_id: String,
}

/// One token (yours, or anyone's for admins).
#[utoipa::path(get, path = "/tokens/{token_id}", tag = "auth",
    params(("token_id" = String, Path, description = "The token's public prefix",
            pattern = "^[A-Za-z0-9]{8}$")),
    responses(
        (status = 200, description = "The token", body = TokenDto),
        (status = 404, description = "No such token of yours", body = super::error::Problem),
    ))]
async fn tokens_get(
    State(state): State<AppState>,
    auth: Auth,
    AppPath(path): AppPath<TokenPath>,
) -> ApiResult<Json<TokenDto>> {
    let row = visible_token(&state, &auth.user, &path.token_id).await?;
    Ok(Json(TokenDto::from(row)))
}

/// Revokes a token: it stops working at once. Revoking twice is harmless.
#[utoipa::path(delete, path = "/tokens/{token_id}", tag = "auth",
    params(("token_id" = String, Path, description = "The token's public prefix",
            pattern = "^[A-Za-z0-9]{8}$")),
    responses(
        (status = 204, description = "Revoked"),
        (status = 404, description = "No such token of yours", body = super::error::Problem),
    ))]
async fn tokens_revoke(
    State(state): State<AppState>,
    auth: Auth,
    AppPath(path): AppPath<TokenPath>,
) -> ApiResult<StatusCode> {
    let row = visible_token(&state, &auth.user, &path.token_id).await?;
    let mut tx = state.db.begin_write().await?;
    store::tokens::revoke(&mut tx, row.api_token_id).await?;
    tx.commit().await?;
    Ok(StatusCode::NO_CONTENT)
}

/// The token if it exists and the caller may see it; 404 otherwise, so that other users'
/// token ids cannot be probed.
async fn visible_token(
    state: &AppState,
    user: &CurrentUser,
    prefix: &str,
) -> ApiResult<store::tokens::Token> {
    match store::tokens::by_prefix(state.db.read(), prefix).await? {
        Some(t) if t.user_id == user.user_id || user.role == Role::Admin => Ok(t),
        _ => Err(ApiError::not_found("token", prefix)),
    }
}
