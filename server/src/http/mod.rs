//! The HTTP API: routers, the layers every request passes, and small response helpers.
//!
//! # Layers (outermost first)
//! 1. sensitive headers: `Authorization`, `Cookie` and `Set-Cookie` never reach the logs;
//! 2. request id: a UUID in `x-request-id` (kept if the client sent one), echoed in the
//!    response, recorded in the request's tracing span and in every problem body;
//! 3. tracing: one span per request with method, path and request id;
//! 4. compression (gzip) of responses;
//! 5. problem bodies ([`error::finish_problems`]): every error response leaves as
//!    `application/problem+json`;
//! 6. time limits (408; [`timeout`]: longer on upload routes) and panic catching (500),
//!    inside 5 so that they get problem bodies too;
//! 7. the body limit, small by default (`--body-limit`) and raised only on upload routes.

pub mod aggregates;
pub mod bundles;
pub mod calibrations;
pub mod cameras;
pub mod digitizations;
pub mod downloads;
pub mod dto;
pub mod error;
pub mod exports;
pub mod extract;
pub mod frame_offsets;
pub mod frames;
pub mod health;
pub mod jobs;
pub mod masks;
pub mod mesosurface;
pub mod openapi;
pub mod reconstructions;
pub mod recordings;
pub mod results;
pub mod session;
pub mod studies;
pub mod templates;
pub mod timeout;
pub mod tokens;
pub mod trials;
pub mod users;
pub mod webapp;

use std::sync::Arc;

use axum::Router;
use axum::extract::{DefaultBodyLimit, Request};
use axum::http::{HeaderName, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Serialize;
use tower::ServiceBuilder;
use tower_http::catch_panic::CatchPanicLayer;
use tower_http::compression::CompressionLayer;
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::sensitive_headers::SetSensitiveHeadersLayer;
use tower_http::trace::TraceLayer;
use utoipa_swagger_ui::{Config as SwaggerConfig, SwaggerUi};

use crate::config::Config;
use crate::store::Db;

/// What every handler can reach.
#[derive(Clone)]
pub struct AppState {
    pub db: Db,
    pub blobs: crate::blobs::Blobs,
    pub config: Arc<Config>,
    pub jobs: crate::jobs::Handle,
}

/// The complete application: API, spec, docs and layers, ready to serve.
pub fn app(state: AppState) -> Router {
    let (api, spec) = openapi::api_router();
    let x_request_id = HeaderName::from_static("x-request-id");
    let layers = ServiceBuilder::new()
        .layer(SetSensitiveHeadersLayer::new([
            header::AUTHORIZATION,
            header::COOKIE,
            header::SET_COOKIE,
        ]))
        .layer(SetRequestIdLayer::new(x_request_id.clone(), MakeRequestUuid))
        .layer(TraceLayer::new_for_http().make_span_with(|req: &Request| {
            let id = req
                .headers()
                .get("x-request-id")
                .and_then(|v| v.to_str().ok())
                .unwrap_or_default();
            tracing::info_span!("request", method = %req.method(), path = %req.uri().path(), request_id = %id)
        }))
        .layer(PropagateRequestIdLayer::new(x_request_id))
        .layer(CompressionLayer::new())
        .layer(axum::middleware::from_fn(error::finish_problems))
        .layer(axum::middleware::from_fn_with_state(
            state.config.clone(),
            timeout::limit,
        ))
        .layer(CatchPanicLayer::new())
        .layer(DefaultBodyLimit::max(state.config.body_limit));
    let docs = SwaggerUi::new("/docs")
        .url("/api/openapi.json", spec)
        .config(SwaggerConfig::default().validator_url("none"));
    api.merge(docs)
        .merge(webapp::router())
        .fallback(|| async { StatusCode::NOT_FOUND })
        .layer(layers)
        .with_state(state)
}

/// A `201 Created` with `Location`, and `ETag` for versioned resources.
pub(crate) fn created<T: Serialize>(location: String, version: Option<i64>, body: T) -> Response {
    let mut res = (StatusCode::CREATED, axum::Json(body)).into_response();
    if let Ok(v) = HeaderValue::from_str(&location) {
        res.headers_mut().insert(header::LOCATION, v);
    }
    if let Some(version) = version {
        set_etag(&mut res, version);
    }
    res
}

/// A `200 OK` JSON body with the resource's `ETag`.
pub(crate) fn with_etag<T: Serialize>(version: i64, body: T) -> Response {
    let mut res = axum::Json(body).into_response();
    set_etag(&mut res, version);
    res
}

fn set_etag(res: &mut Response, version: i64) {
    if let Ok(v) = HeaderValue::from_str(&extract::etag(version)) {
        res.headers_mut().insert(header::ETAG, v);
    }
}

/// A page of one trial's rows as DTOs, the shape of every per-trial list: 404 without the
/// trial, then the page's rows and their count (`rows`, given the page's window), each made a
/// DTO by `dto`, with the page's links.
pub(crate) async fn trial_page<R, T, Rows, Dto>(
    state: &AppState,
    trial_id: i64,
    page: &dto::PageQuery,
    uri: &axum::http::Uri,
    rows: impl FnOnce(crate::store::Window) -> Rows,
    dto: impl Fn(R) -> Dto,
) -> error::ApiResult<axum::Json<dto::Paginated<T>>>
where
    T: utoipa::ToSchema,
    Rows: Future<Output = error::ApiResult<(Vec<R>, i64)>>,
    Dto: Future<Output = error::ApiResult<T>>,
{
    if crate::store::trials::get(state.db.read(), trial_id)
        .await?
        .is_none()
    {
        return Err(error::ApiError::not_found("trial", trial_id));
    }
    let (rows, count) = rows(page.window()?).await?;
    let mut results = Vec::with_capacity(rows.len());
    for r in rows {
        results.push(dto(r).await?);
    }
    Ok(axum::Json(dto::Paginated::new(results, count, page, uri)?))
}
