//! Extractors: where requests become typed values, or problems.
//!
//! Every bad input is turned into an [`ApiError`] here, so handlers only see valid types:
//! [`AppJson`] for bodies, [`AppPath`] and [`AppQuery`] for the URL, [`IfMatch`] for
//! optimistic concurrency and [`Auth`] for who is asking. Role checks happen in [`Auth`] and
//! nowhere else.

use std::marker::PhantomData;

use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{FromRequest, FromRequestParts, Path, Query, Request};
use axum::http::request::Parts;
use axum::http::{Method, header};
use serde::de::DeserializeOwned;
use subtle::ConstantTimeEq;

use super::AppState;
use super::error::{ApiError, FieldError};
use crate::auth::{self, Role};
use crate::store::{self, now_ms};

/// A JSON request body. Add this parameter to accept a body of type `T`.
///
/// Refuses a missing or non-JSON `Content-Type` (415), a body over the route's limit (413),
/// malformed JSON (400), and wrong types, missing or unknown fields (422, naming the field).
pub struct AppJson<T>(pub T);

impl<T: DeserializeOwned, S: Send + Sync> FromRequest<S> for AppJson<T> {
    type Rejection = ApiError;

    async fn from_request(req: Request, state: &S) -> Result<Self, Self::Rejection> {
        let is_json = req
            .headers()
            .get(header::CONTENT_TYPE)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.split(';').next())
            .map(|mime| {
                let mime = mime.trim().to_ascii_lowercase();
                mime == "application/json" || mime.ends_with("+json")
            })
            .unwrap_or(false);
        if !is_json {
            return Err(ApiError::UnsupportedMediaType(
                "expected a body with Content-Type: application/json".into(),
            ));
        }
        let bytes = Bytes::from_request(req, state).await.map_err(|e| match e {
            BytesRejection::FailedToBufferBody(_) => ApiError::PayloadTooLarge(
                "the request body is larger than this route accepts".into(),
            ),
            other => ApiError::BadRequest(other.body_text()),
        })?;
        parse_json(&bytes).map(AppJson)
    }
}

/// Deserializes JSON, telling syntax errors (400) from data errors (422 with the field path).
pub fn parse_json<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    let de = &mut serde_json::Deserializer::from_slice(bytes);
    match serde_path_to_error::deserialize::<_, T>(&mut *de) {
        // One JSON value and only whitespace after it (RFC 8259 §2): `{"name":"x"} garbage`
        // is not a JSON text, whatever a lenient reader would make of its start.
        Ok(v) => de
            .end()
            .map(|()| v)
            .map_err(|e| ApiError::BadRequest(format!("malformed JSON: {e}"))),
        Err(e) => {
            let path = e.path().to_string();
            let inner = e.into_inner();
            match inner.classify() {
                serde_json::error::Category::Data => {
                    let reason = strip_position(&inner.to_string());
                    Err(ApiError::Validation(vec![FieldError {
                        field: field_of(&path, &reason),
                        reason,
                    }]))
                }
                _ => Err(ApiError::BadRequest(format!("malformed JSON: {inner}"))),
            }
        }
    }
}

/// The offending field: the path serde reached, plus the field a "missing field `x`" error
/// names (serde reports those at the enclosing object).
fn field_of(path: &str, reason: &str) -> String {
    let missing = reason
        .strip_prefix("missing field `")
        .and_then(|rest| rest.split('`').next());
    match (path, missing) {
        (".", Some(f)) => f.to_string(),
        (".", None) => "body".to_string(),
        (p, Some(f)) => format!("{p}.{f}"),
        (p, None) => p.to_string(),
    }
}

/// serde_json appends " at line 1 column 17" to data errors; the field path says more.
fn strip_position(msg: &str) -> String {
    match msg.rfind(" at line ") {
        Some(i) => msg[..i].to_string(),
        None => msg.to_string(),
    }
}

/// Path parameters. Add this parameter instead of `Path<T>` so that a bad id is a 400 problem.
pub struct AppPath<T>(pub T);

impl<T: DeserializeOwned + Send, S: Send + Sync> FromRequestParts<S> for AppPath<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        Path::<T>::from_request_parts(parts, state)
            .await
            .map(|Path(v)| AppPath(v))
            .map_err(|e| ApiError::BadRequest(format!("bad path: {}", e.body_text())))
    }
}

/// Query parameters. Add this parameter instead of `Query<T>` so that bad values are a 400
/// problem.
pub struct AppQuery<T>(pub T);

impl<T: DeserializeOwned, S: Send + Sync> FromRequestParts<S> for AppQuery<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, state: &S) -> Result<Self, Self::Rejection> {
        Query::<T>::from_request_parts(parts, state)
            .await
            .map(|Query(v)| AppQuery(v))
            .map_err(|e| ApiError::BadRequest(format!("bad query: {}", e.body_text())))
    }
}

/// The `If-Match` header, if sent. Add this parameter to a handler that updates or deletes a
/// versioned resource, and call [`IfMatch::check`] with the stored version.
pub struct IfMatch(pub Option<String>);

impl<S: Send + Sync> FromRequestParts<S> for IfMatch {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Self::Rejection> {
        match parts.headers.get(header::IF_MATCH) {
            None => Ok(IfMatch(None)),
            Some(v) => v
                .to_str()
                .map(|s| IfMatch(Some(s.trim().to_string())))
                .map_err(|_| ApiError::BadRequest("If-Match is not visible ASCII".into())),
        }
    }
}

impl IfMatch {
    /// Passes when no `If-Match` was sent, when it is `*`, or when one of its entity tags is
    /// the current one (RFC 9110 §13.1.1, strong comparison); otherwise 412.
    pub fn check(&self, current_version: i64) -> Result<(), ApiError> {
        self.mismatch(current_version)
            .map_or(Ok(()), |m| Err(ApiError::PreconditionFailed(m)))
    }

    /// Why the header does not match `current_version`, if it does not.
    fn mismatch(&self, current_version: i64) -> Option<String> {
        let value = self.0.as_ref()?;
        let current = etag(current_version);
        if value == "*" || value.split(',').any(|t| t.trim() == current) {
            None
        } else {
            Some(format!(
                "If-Match {value} does not match the current version {current}; fetch the \
                 resource again and reapply your change"
            ))
        }
    }
}

/// The domain layer checks `If-Match` inside its write transactions, as [`IfMatch::check`].
impl crate::domain::Precondition for IfMatch {
    fn check_version(&self, version: i64) -> crate::domain::Result<()> {
        self.mismatch(version)
            .map_or(Ok(()), |m| Err(crate::domain::Error::PreconditionFailed(m)))
    }
}

/// The entity tag of a resource version.
pub fn etag(version: i64) -> String {
    format!("\"v{version}\"")
}

/// Who is asking, and how they proved it.
#[derive(Debug, Clone)]
pub struct CurrentUser {
    pub user_id: i64,
    pub username: String,
    pub role: Role,
    pub via: Via,
}

/// The credential a request was authenticated with.
#[derive(Debug, Clone)]
pub enum Via {
    /// A bearer token, by its public prefix.
    Token { prefix: String },
    /// A browser session cookie.
    Session { session_id: i64 },
}

/// The least role a route needs; the type parameter of [`Auth`].
pub trait Requirement: Send + Sync {
    /// The least role allowed.
    const ROLE: Role;
}

/// Any signed-in user (viewers included).
pub struct AnyRole;
/// Operators and admins.
pub struct OperatorRole;
/// Admins only.
pub struct AdminRole;

impl Requirement for AnyRole {
    const ROLE: Role = Role::Viewer;
}
impl Requirement for OperatorRole {
    const ROLE: Role = Role::Operator;
}
impl Requirement for AdminRole {
    const ROLE: Role = Role::Admin;
}

/// Authentication and role. Add `Auth` (any user), `Auth<OperatorRole>` or `Auth<AdminRole>`
/// to a handler to require it.
///
/// Credentials: `Authorization: Bearer <token>` (scripts), or the `nodus_session` cookie
/// (browsers). Cookie-authenticated requests with unsafe methods must also carry the
/// session's CSRF token in `X-CSRF-Token`; bearer requests need not, since a browser never
/// attaches an `Authorization` header on its own.
///
/// # Errors
/// 401 without credentials or with unknown, revoked or expired ones or a disabled account;
/// 403 when the role is below `R::ROLE` or the CSRF token is missing or wrong.
pub struct Auth<R: Requirement = AnyRole> {
    pub user: CurrentUser,
    _role: PhantomData<R>,
}

/// The session cookie's name.
pub const SESSION_COOKIE: &str = "nodus_session";

/// The header carrying the CSRF token on cookie-authenticated writes.
pub const CSRF_HEADER: &str = "x-csrf-token";

/// Token use is recorded at most this often (ms), so that reads stay reads.
const TOUCH_INTERVAL_MS: i64 = 60_000;

impl<R: Requirement> FromRequestParts<AppState> for Auth<R> {
    type Rejection = ApiError;

    async fn from_request_parts(
        parts: &mut Parts,
        state: &AppState,
    ) -> Result<Self, Self::Rejection> {
        let user = authenticate(parts, state).await?;
        if user.role < R::ROLE {
            return Err(ApiError::Forbidden(format!(
                "this needs the {} role; {} is {}",
                R::ROLE.as_str(),
                user.username,
                user.role.as_str()
            )));
        }
        Ok(Auth {
            user,
            _role: PhantomData,
        })
    }
}

async fn authenticate(parts: &Parts, state: &AppState) -> Result<CurrentUser, ApiError> {
    if let Some(value) = parts.headers.get(header::AUTHORIZATION) {
        let value = value
            .to_str()
            .map_err(|_| ApiError::Unauthorized("the Authorization header is not ASCII".into()))?;
        let token = value
            .strip_prefix("Bearer ")
            .or_else(|| value.strip_prefix("bearer "))
            .ok_or_else(|| {
                ApiError::Unauthorized("use the Authorization scheme `Bearer <token>`".into())
            })?;
        return by_token(token.trim(), state).await;
    }
    if let Some(secret) = session_cookie(parts) {
        return by_session(&secret, parts, state).await;
    }
    Err(ApiError::Unauthorized(
        "authentication required: send `Authorization: Bearer <token>` or log in".into(),
    ))
}

async fn by_token(token: &str, state: &AppState) -> Result<CurrentUser, ApiError> {
    let row = store::tokens::by_hash(state.db.read(), &auth::sha256(token))
        .await?
        .ok_or_else(|| ApiError::Unauthorized("unknown API token".into()))?;
    let now = now_ms();
    if row.revoked_at.is_some() {
        return Err(ApiError::Unauthorized(format!(
            "API token {} was revoked",
            row.prefix
        )));
    }
    if row.expires_at.is_some_and(|t| t <= now) {
        return Err(ApiError::Unauthorized(format!(
            "API token {} has expired",
            row.prefix
        )));
    }
    let user = active_user(state, row.user_id, Via::Token { prefix: row.prefix }).await?;
    if row.last_used_at.is_none_or(|t| now - t > TOUCH_INTERVAL_MS) {
        let mut tx = state.db.begin_write().await?;
        store::tokens::touch(&mut tx, row.api_token_id, now).await?;
        tx.commit().await?;
    }
    Ok(user)
}

async fn by_session(
    secret: &str,
    parts: &Parts,
    state: &AppState,
) -> Result<CurrentUser, ApiError> {
    let session = store::sessions::by_hash(state.db.read(), &auth::sha256(secret))
        .await?
        .ok_or_else(|| ApiError::Unauthorized("the session has ended; log in again".into()))?;
    let safe = matches!(parts.method, Method::GET | Method::HEAD | Method::OPTIONS);
    if !safe {
        let sent = parts
            .headers
            .get(CSRF_HEADER)
            .map(|v| v.as_bytes())
            .unwrap_or_default();
        if !bool::from(sent.ct_eq(session.csrf_token.as_bytes())) {
            return Err(ApiError::Forbidden(
                "cookie-authenticated writes must send the session's CSRF token in X-CSRF-Token"
                    .into(),
            ));
        }
    }
    let via = Via::Session {
        session_id: session.session_id,
    };
    active_user(state, session.user_id, via).await
}

async fn active_user(state: &AppState, user_id: i64, via: Via) -> Result<CurrentUser, ApiError> {
    let user = store::users::get(state.db.read(), user_id)
        .await?
        .ok_or_else(|| ApiError::Unauthorized("the account no longer exists".into()))?;
    if user.disabled {
        return Err(ApiError::Unauthorized(format!(
            "the account {} is disabled",
            user.username
        )));
    }
    let role = Role::parse(&user.role)
        .ok_or_else(|| anyhow::anyhow!("user {} has unknown role {:?}", user_id, user.role))?;
    Ok(CurrentUser {
        user_id,
        username: user.username,
        role,
        via,
    })
}

/// The value of the session cookie, if the request carries one.
fn session_cookie(parts: &Parts) -> Option<String> {
    parts
        .headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|kv| kv.trim().split_once('='))
        .find(|(k, _)| *k == SESSION_COOKIE)
        .map(|(_, v)| v.to_string())
}
