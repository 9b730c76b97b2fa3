//! Request time limits.
//!
//! Ordinary requests get `--request-timeout-s` (default 30 s). The streaming upload routes
//! ([`UPLOAD_ROUTES`]: frames one by one or as a zip, masks, bundles, digitization imports)
//! get `--upload-timeout-s` (default 1 h) instead: their bodies may be gigabytes (a 1000-frame
//! zip of 1-megapixel PNGs is about 1 GB, 80 s at 100 Mbit/s before it is even decoded), and
//! a request is abandoned as a whole, so the limit has to cover the transfer. A request over
//! its limit is answered 408 (with a problem body, from the layer outside this one) and its
//! handler is dropped, which removes whatever it had spooled and cancels the derived work it
//! was waiting for (`domain::work`: the blocking loop stops at its next check, per frame or
//! wing, and gives back its slot), as a client that leaves does.
//!
//! The route is known here because the layer runs after routing ([`MatchedPath`]); paths are
//! matched on their suffix, so the API prefix does not matter.

use std::sync::Arc;
use std::time::Duration;

use axum::extract::{MatchedPath, Request, State};
use axum::http::{Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};

use crate::config::Config;

/// Method and route pattern of every upload route.
pub const UPLOAD_ROUTES: [(Method, &str); 6] = [
    (Method::PUT, "/cameras/{camera_id}/frames/{frame}"),
    (Method::PUT, "/cameras/{camera_id}/recording"),
    (Method::POST, "/cameras/{camera_id}/frames"),
    (
        Method::PUT,
        "/cameras/{camera_id}/frames/{frame}/masks/{wing}",
    ),
    (Method::POST, "/bundles"),
    (Method::POST, "/trials/{trial_id}/digitizations/import"),
];

/// Whether `method` on the route `pattern` is an upload.
pub fn is_upload(method: &Method, pattern: &str) -> bool {
    UPLOAD_ROUTES
        .iter()
        .any(|(m, p)| m == method && pattern.ends_with(p))
}

/// The time limit of a request (module docs).
pub fn limit_for(config: &Config, method: &Method, pattern: Option<&str>) -> Duration {
    match pattern {
        Some(p) if is_upload(method, p) => config.upload_timeout(),
        _ => config.request_timeout(),
    }
}

/// Middleware: runs the request under its time limit, 408 when it runs over.
pub async fn limit(State(config): State<Arc<Config>>, req: Request, next: Next) -> Response {
    let pattern = req
        .extensions()
        .get::<MatchedPath>()
        .map(|p| p.as_str().to_owned());
    let limit = limit_for(&config, req.method(), pattern.as_deref());
    match tokio::time::timeout(limit, next.run(req)).await {
        Ok(res) => res,
        Err(_) => StatusCode::REQUEST_TIMEOUT.into_response(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uploads_are_recognised_by_method_and_route() {
        assert!(is_upload(
            &Method::POST,
            "/api/v1/cameras/{camera_id}/frames"
        ));
        assert!(is_upload(
            &Method::PUT,
            "/api/v1/cameras/{camera_id}/frames/{frame}/masks/{wing}"
        ));
        assert!(!is_upload(
            &Method::GET,
            "/api/v1/cameras/{camera_id}/frames"
        ));
        assert!(!is_upload(
            &Method::PUT,
            "/api/v1/cameras/{camera_id}/frame-offset"
        ));
        assert!(!is_upload(&Method::POST, "/api/v1/trials"));
    }
}
