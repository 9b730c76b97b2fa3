//! User accounts: admins list, create and change them; everyone reads and edits themselves.

use axum::Json;
use axum::extract::{OriginalUri, State};
use axum::response::Response;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::dto::{Checks, PageQuery, Paginated, UserCreate, UserDto, UserPatch};
use super::error::{ApiError, ApiResult};
use super::extract::{AdminRole, AppJson, AppPath, AppQuery, Auth, IfMatch};
use super::{AppState, created, with_etag};
use crate::accounts;
use crate::auth::{self, Role};
use crate::store;

/// The routes of this module.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(users_list, users_create))
        .routes(routes!(users_get, users_update))
}

/// Lists every account (admins).
#[utoipa::path(get, path = "/users", tag = "users", params(PageQuery),
    responses((status = 200, description = "A page of users", body = Paginated<UserDto>)))]
async fn users_list(
    State(state): State<AppState>,
    _auth: Auth<AdminRole>,
    AppQuery(page): AppQuery<PageQuery>,
    OriginalUri(uri): OriginalUri,
) -> ApiResult<Json<Paginated<UserDto>>> {
    let (rows, count) = store::users::list(state.db.read(), page.window()?).await?;
    let results = rows
        .into_iter()
        .map(UserDto::try_from)
        .collect::<ApiResult<_>>()?;
    Ok(Json(Paginated::new(results, count, &page, &uri)?))
}

/// Creates an account (admins).
#[utoipa::path(post, path = "/users", tag = "users", request_body = UserCreate,
    responses(
        (status = 201, description = "Created", body = UserDto,
         headers(("Location" = String, description = "The new user's URL"),
                 ("ETag" = String, description = "The user's version"))),
        (status = 409, description = "The username is taken", body = super::error::Problem),
    ))]
async fn users_create(
    State(state): State<AppState>,
    _auth: Auth<AdminRole>,
    AppJson(req): AppJson<UserCreate>,
) -> ApiResult<Response> {
    let mut checks = Checks::default();
    if let Some(reason) = accounts::username_problem(&req.username) {
        checks.require(false, "username", reason);
    }
    if let Some(reason) = req.password.as_deref().and_then(accounts::password_problem) {
        checks.require(false, "password", reason);
    }
    checks
        .require(
            req.display_name.chars().count() <= 200,
            "display_name",
            "at most 200 characters",
        )
        .finish()?;
    if store::users::by_username(state.db.read(), &req.username)
        .await?
        .is_some()
    {
        return Err(ApiError::Conflict(format!(
            "the username {} is taken",
            req.username
        )));
    }
    let id = accounts::create_user(
        &state.db,
        &req.username,
        &req.display_name,
        req.role.into(),
        req.password.as_deref(),
    )
    .await?;
    let user = store::users::get(state.db.read(), id)
        .await?
        .ok_or_else(|| ApiError::not_found("user", id))?;
    let version = user.version;
    Ok(created(
        format!("/api/v1/users/{id}"),
        Some(version),
        UserDto::try_from(user)?,
    ))
}

/// One account: your own, or anyone's for admins.
#[utoipa::path(get, path = "/users/{user_id}", tag = "users",
    params(("user_id" = i64, Path, description = "The user's id")),
    responses(
        (status = 200, description = "The user", body = UserDto,
         headers(("ETag" = String, description = "The user's version"))),
        (status = 404, description = "No such user", body = super::error::Problem),
    ))]
async fn users_get(
    State(state): State<AppState>,
    auth: Auth,
    AppPath(user_id): AppPath<i64>,
) -> ApiResult<Response> {
    if user_id != auth.user.user_id && auth.user.role < Role::Admin {
        return Err(ApiError::Forbidden(
            "only admins read other accounts".into(),
        ));
    }
    let user = store::users::get(state.db.read(), user_id)
        .await?
        .ok_or_else(|| ApiError::not_found("user", user_id))?;
    let version = user.version;
    Ok(with_etag(version, UserDto::try_from(user)?))
}

/// Changes an account. Everyone may change their own display name and password; only admins
/// change roles, disable accounts, or touch other accounts. The last enabled admin can be
/// neither demoted nor disabled (409).
#[utoipa::path(patch, path = "/users/{user_id}", tag = "users",
    params(("user_id" = i64, Path, description = "The user's id"),
           ("If-Match" = Option<String>, Header, description = "The ETag last read; 412 if stale")),
    request_body = UserPatch,
    responses(
        (status = 200, description = "Changed", body = UserDto,
         headers(("ETag" = String, description = "The user's new version"))),
        (status = 404, description = "No such user", body = super::error::Problem),
        (status = 409, description = "Would leave no admin", body = super::error::Problem),
        (status = 412, description = "If-Match is stale", body = super::error::Problem),
    ))]
async fn users_update(
    State(state): State<AppState>,
    auth: Auth,
    AppPath(user_id): AppPath<i64>,
    if_match: IfMatch,
    AppJson(req): AppJson<UserPatch>,
) -> ApiResult<Response> {
    let is_admin = auth.user.role == Role::Admin;
    if user_id != auth.user.user_id && !is_admin {
        return Err(ApiError::Forbidden(
            "only admins change other accounts".into(),
        ));
    }
    if (req.role.is_some() || req.disabled.is_some()) && !is_admin {
        return Err(ApiError::Forbidden(
            "only admins change roles or disable accounts".into(),
        ));
    }
    let mut checks = Checks::default();
    if let Some(reason) = req.password.as_deref().and_then(accounts::password_problem) {
        checks.require(false, "password", reason);
    }
    if let Some(d) = &req.display_name {
        checks.require(
            d.chars().count() <= 200,
            "display_name",
            "at most 200 characters",
        );
    }
    checks.finish()?;
    let password_hash = match req.password {
        Some(p) => Some(
            tokio::task::spawn_blocking(move || auth::hash_password(&p))
                .await
                .map_err(anyhow::Error::from)??,
        ),
        None => None,
    };
    let mut tx = state.db.begin_write().await?;
    let mut user = store::users::get(&mut *tx, user_id)
        .await?
        .ok_or_else(|| ApiError::not_found("user", user_id))?;
    if_match.check(user.version)?;
    let was_admin = user.role == Role::Admin.as_str() && !user.disabled;
    if let Some(d) = req.display_name {
        user.display_name = d;
    }
    if let Some(r) = req.role {
        user.role = Role::from(r).as_str().to_string();
    }
    if let Some(d) = req.disabled {
        user.disabled = d;
    }
    if password_hash.is_some() {
        user.password_hash = password_hash;
    }
    let still_admin = user.role == Role::Admin.as_str() && !user.disabled;
    if was_admin && !still_admin && store::users::other_active_admins(&mut tx, user_id).await? == 0
    {
        return Err(ApiError::Conflict(
            "this is the last enabled admin; make another admin first".into(),
        ));
    }
    store::users::update(&mut tx, &user).await?;
    let user = store::users::get(&mut *tx, user_id)
        .await?
        .ok_or_else(|| ApiError::not_found("user", user_id))?;
    tx.commit().await?;
    let version = user.version;
    Ok(with_etag(version, UserDto::try_from(user)?))
}
