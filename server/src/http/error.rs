//! Errors as RFC 9457 problem details (`application/problem+json`).
//!
//! Handlers return [`ApiError`]. Its `IntoResponse` puts a [`Problem`] into the response's
//! extensions; the [`finish_problems`] middleware, which every route passes through, writes it
//! as the body with the request's id. Responses that fail outside a handler (an unknown route,
//! a wrong method, a timeout, a panic, an oversized body) reach the same middleware without a
//! `Problem` and get a generic one for their status, so no error leaves the server without a
//! problem body.

use axum::body::Body;
use axum::extract::Request;
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// An RFC 9457 problem detail, the body of every error response.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct Problem {
    /// A URI naming the kind of problem (`about:blank` when the status says it all).
    #[serde(rename = "type")]
    pub type_: String,
    /// A short summary of the kind of problem.
    pub title: String,
    /// The HTTP status code.
    pub status: u16,
    /// What went wrong with this request, for a person to read.
    pub detail: String,
    /// The request's id (also in the `x-request-id` header and the server's log).
    pub request_id: String,
    /// For validation problems: each offending field and why.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub errors: Vec<FieldError>,
}

/// One offending field of a request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FieldError {
    /// The field, as a path into the request (`name`, `cameras[1].width_px`, `page_size`).
    pub field: String,
    /// Why its value was refused.
    pub reason: String,
}

/// The service's error type.
#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// Return `400 Bad Request`: the request cannot be parsed (malformed JSON, bad path or
    /// query parameter).
    #[error("{0}")]
    BadRequest(String),
    /// Return `401 Unauthorized`: no credentials, or credentials that are unknown, revoked or
    /// expired.
    #[error("{0}")]
    Unauthorized(String),
    /// Return `403 Forbidden`: authenticated, but the role or CSRF token does not allow this.
    #[error("{0}")]
    Forbidden(String),
    /// Return `404 Not Found`.
    #[error("{0}")]
    NotFound(String),
    /// Return `409 Conflict`: the request clashes with existing data (a duplicate name, a
    /// delete that would orphan data).
    #[error("{0}")]
    Conflict(String),
    /// Return `412 Precondition Failed`: `If-Match` names a version that is no longer current.
    #[error("{0}")]
    PreconditionFailed(String),
    /// Return `413 Content Too Large`.
    #[error("{0}")]
    PayloadTooLarge(String),
    /// Return `415 Unsupported Media Type`.
    #[error("{0}")]
    UnsupportedMediaType(String),
    /// Return `422 Unprocessable Content`: well-formed but invalid, naming each field.
    #[error("invalid request")]
    Validation(Vec<FieldError>),
    /// Return `503 Service Unavailable` with `Retry-After`: the server is busy (its budget
    /// for derived work is full); the same request may succeed later.
    #[error("{reason}")]
    Unavailable { reason: String, retry_after_s: u64 },
    /// Return `500 Internal Server Error`. The cause is logged; the client gets a generic text.
    #[error(transparent)]
    Internal(#[from] anyhow::Error),
}

/// `Result` with [`ApiError`].
pub type ApiResult<T, E = ApiError> = std::result::Result<T, E>;

impl ApiError {
    /// A 422 for one field.
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        ApiError::Validation(vec![FieldError {
            field: field.into(),
            reason: reason.into(),
        }])
    }

    /// A 404 for a resource kind and id: "trial 7 does not exist".
    pub fn not_found(kind: &str, id: impl std::fmt::Display) -> Self {
        ApiError::NotFound(format!("{kind} {id} does not exist"))
    }

    fn status(&self) -> StatusCode {
        match self {
            ApiError::BadRequest(_) => StatusCode::BAD_REQUEST,
            ApiError::Unauthorized(_) => StatusCode::UNAUTHORIZED,
            ApiError::Forbidden(_) => StatusCode::FORBIDDEN,
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::Conflict(_) => StatusCode::CONFLICT,
            ApiError::PreconditionFailed(_) => StatusCode::PRECONDITION_FAILED,
            ApiError::PayloadTooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::UnsupportedMediaType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::Validation(_) => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::Unavailable { .. } => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    /// The problem type URI: specific for validation, conflict and precondition problems,
    /// `about:blank` where the status code says everything (RFC 9457 §4.2.1).
    fn type_uri(&self) -> &'static str {
        match self {
            ApiError::Validation(_) => "urn:nodus:problem:validation",
            ApiError::Conflict(_) => "urn:nodus:problem:conflict",
            ApiError::PreconditionFailed(_) => "urn:nodus:problem:stale-version",
            _ => "about:blank",
        }
    }
}

impl From<sqlx::Error> for ApiError {
    /// Constraint violations that validation did not catch first become 409 (a duplicate, or a
    /// reference that a delete would break); anything else is internal.
    fn from(e: sqlx::Error) -> Self {
        if let sqlx::Error::Database(db) = &e {
            if db.is_unique_violation() {
                return ApiError::Conflict(format!(
                    "a resource with the same unique fields already exists ({})",
                    db.message()
                ));
            }
            // SQLite reports an ON DELETE RESTRICT refusal as SQLITE_CONSTRAINT_TRIGGER (1811)
            // with the foreign-key message, not as SQLITE_CONSTRAINT_FOREIGNKEY (787).
            if db.is_foreign_key_violation() || db.message().contains("FOREIGN KEY constraint") {
                return ApiError::Conflict(
                    "other data still refers to this resource, or a referenced resource is gone"
                        .into(),
                );
            }
        }
        ApiError::Internal(e.into())
    }
}

impl From<crate::domain::Error> for ApiError {
    /// The HTTP edge of the domain layer: an invalid field is a 422 naming it, a missing thing
    /// 404, a clash 409, a body past a limit 413, a broken body 400, a stale version 412; database errors map as [`ApiError::from`] a `sqlx::Error` does.
    fn from(e: crate::domain::Error) -> Self {
        use crate::domain::Error;
        match e {
            Error::Invalid { field, reason } => ApiError::invalid(field, reason),
            Error::NotFound(m) => ApiError::NotFound(m),
            Error::Conflict(m) => ApiError::Conflict(m),
            Error::TooLarge(m) => ApiError::PayloadTooLarge(m),
            Error::BadRequest(m) => ApiError::BadRequest(m),
            Error::Busy {
                reason,
                retry_after_s,
            } => ApiError::Unavailable {
                reason,
                retry_after_s,
            },
            // Seen only if the request is still there, which a cancelled work outlives.
            Error::Cancelled => ApiError::Unavailable {
                reason: Error::Cancelled.to_string(),
                retry_after_s: crate::domain::work::RETRY_AFTER_S,
            },
            Error::PreconditionFailed(m) => ApiError::PreconditionFailed(m),
            Error::Database(e) => e.into(),
            Error::Internal(e) => ApiError::Internal(e),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let status = self.status();
        let retry_after = match &self {
            ApiError::Unavailable { retry_after_s, .. } => Some(*retry_after_s),
            _ => None,
        };
        let detail = match &self {
            ApiError::Internal(e) => {
                tracing::error!(error = ?e, "internal error");
                "the server failed to handle this request; the request id locates the cause in \
                 the server's log"
                    .to_string()
            }
            ApiError::Validation(errors) => {
                let fields: Vec<String> = errors
                    .iter()
                    .map(|e| format!("{}: {}", e.field, e.reason))
                    .collect();
                format!("invalid request: {}", fields.join("; "))
            }
            other => other.to_string(),
        };
        let problem = Problem {
            type_: self.type_uri().to_string(),
            title: title(status),
            status: status.as_u16(),
            detail,
            request_id: String::new(),
            errors: match self {
                ApiError::Validation(errors) => errors,
                _ => Vec::new(),
            },
        };
        let mut res = status.into_response();
        if let Some(s) = retry_after {
            res.headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(s));
        }
        if status == StatusCode::UNAUTHORIZED {
            res.headers_mut().insert(
                header::WWW_AUTHENTICATE,
                HeaderValue::from_static(r#"Bearer realm="nodus""#),
            );
            // The refusal comes before the body is read, and hyper then closes the connection
            // rather than drain an upload nobody may send: say so, so that the client does not
            // send its next request into a closed socket (issue 19, item 9).
            res.headers_mut()
                .insert(header::CONNECTION, HeaderValue::from_static("close"));
        }
        res.extensions_mut().insert(problem);
        res
    }
}

fn title(status: StatusCode) -> String {
    status.canonical_reason().unwrap_or("Error").to_string()
}

/// The `application/problem+json` content type.
pub const PROBLEM_JSON: &str = "application/problem+json";

/// Middleware: writes the body of every error response as a problem with the request id.
/// See the module docs.
pub async fn finish_problems(req: Request, next: Next) -> Response {
    let request_id = req
        .headers()
        .get("x-request-id")
        .and_then(|v| v.to_str().ok())
        .unwrap_or_default()
        .to_string();
    let mut res = next.run(req).await;
    let status = res.status();
    if !(status.is_client_error() || status.is_server_error()) {
        return res;
    }
    let mut problem = match res.extensions_mut().remove::<Problem>() {
        Some(p) => p,
        None => generic_problem(status),
    };
    problem.request_id = request_id;
    let body = serde_json::to_vec(&problem).expect("a problem serializes");
    let (mut parts, _) = res.into_parts();
    parts.headers.remove(header::CONTENT_LENGTH);
    parts.headers.remove(header::CONTENT_ENCODING);
    parts
        .headers
        .insert(header::CONTENT_TYPE, HeaderValue::from_static(PROBLEM_JSON));
    Response::from_parts(parts, Body::from(body))
}

/// The problem for an error response that no handler described.
fn generic_problem(status: StatusCode) -> Problem {
    let detail = match status {
        StatusCode::NOT_FOUND => "no such route; the API is described at /api/openapi.json",
        StatusCode::METHOD_NOT_ALLOWED => "this route does not accept that method",
        StatusCode::PAYLOAD_TOO_LARGE => "the request body is larger than this route accepts",
        StatusCode::REQUEST_TIMEOUT => "the request took too long and was abandoned",
        StatusCode::INTERNAL_SERVER_ERROR => {
            "the server failed to handle this request; the request id locates the cause in the \
             server's log"
        }
        _ => "the request failed",
    };
    Problem {
        type_: "about:blank".into(),
        title: title(status),
        status: status.as_u16(),
        detail: detail.into(),
        request_id: String::new(),
        errors: Vec::new(),
    }
}
