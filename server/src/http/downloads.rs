//! Stored blobs as HTTP responses: the bytes with their SHA-256 as strong ETag, `304` when
//! the client's `If-None-Match` has it; and the derived files of a reconstruction (figures,
//! meshes, glTF), made once through the domain's cache and then served the same way.

use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use nodus_recon::pipeline::{Reconstruction, WingInput};

use super::AppState;
use super::error::ApiResult;
use crate::domain;

/// A blob as an HTTP response with its hash as strong ETag, or 304 if the client has it.
pub(super) async fn blob_response(
    state: &AppState,
    sha256: &str,
    media_type: &str,
    cache_control: &'static str,
    headers: &HeaderMap,
) -> ApiResult<Response> {
    let etag = format!("\"{sha256}\"");
    let res = if client_has(headers, &etag) {
        StatusCode::NOT_MODIFIED.into_response()
    } else {
        let bytes = tokio::fs::read(state.blobs.path(sha256))
            .await
            .map_err(anyhow::Error::from)?;
        let mut r = bytes.into_response();
        r.headers_mut().insert(
            header::CONTENT_TYPE,
            HeaderValue::from_str(media_type).map_err(anyhow::Error::from)?,
        );
        r
    };
    tagged(res, &etag, cache_control)
}

/// Whether the request's `If-None-Match` names `etag` (or `*`).
pub(super) fn client_has(headers: &HeaderMap, etag: &str) -> bool {
    headers
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.split(',').any(|t| t.trim() == etag || t.trim() == "*"))
}

/// `res` with its strong `ETag` and `Cache-Control`.
pub(super) fn tagged(
    mut res: Response,
    etag: &str,
    cache_control: &'static str,
) -> ApiResult<Response> {
    let h = res.headers_mut();
    h.insert(
        header::ETAG,
        HeaderValue::from_str(etag).map_err(anyhow::Error::from)?,
    );
    h.insert(
        header::CACHE_CONTROL,
        HeaderValue::from_static(cache_control),
    );
    Ok(res)
}

/// Serves the derived blob of `recipe` for a reconstruction, making it first with `make`
/// (on a blocking thread, from the stored result and the templates it was made with;
/// [`domain::derived::of_reconstruction`]).
pub(super) async fn derived<F>(
    state: &AppState,
    reconstruction_id: i64,
    recipe: &str,
    media: &'static str,
    headers: &HeaderMap,
    make: F,
) -> ApiResult<Response>
where
    F: FnOnce(&Reconstruction, &[WingInput]) -> domain::Result<Vec<u8>> + Send + 'static,
{
    let r = super::reconstructions::get_row(state, reconstruction_id).await?;
    let sha = domain::derived::of_reconstruction(&state.db, &state.blobs, &r, recipe, media, make)
        .await?;
    blob_response(state, &sha, media, "no-cache", headers).await
}
