//! `POST /bundles`: import a synthetic trial bundle (a zip of what `nodus synth` writes), the
//! same import as `nodus import-bundle DIR`.

use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, State};
use axum::http::{HeaderMap, header};
use axum::response::Response;
use serde::Deserialize;
use utoipa::IntoParams;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::dto::{Binary, TrialDto};
use super::error::{ApiError, ApiResult};
use super::extract::{AdminRole, AppQuery, Auth};
use super::{AppState, created};
use crate::{bundle, store};

/// Largest bundle archive accepted (the default 48-frame bundle zips to about 10 MB).
pub const BUNDLE_LIMIT_BYTES: usize = 512 * 1024 * 1024;

/// The routes of this module.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(bundles_import))
        .layer(DefaultBodyLimit::max(BUNDLE_LIMIT_BYTES))
}

/// Names for the imported trial.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
struct BundleQuery {
    /// The study to add the trial to (created if missing); default `Synthetic trials`.
    study: Option<String>,
    /// The trial's name; default from the bundle's seed and frame count.
    trial: Option<String>,
}

/// Imports a bundle archive (admins): creates the trial with its cameras, a calibration from
/// the bundle's rig, wing templates, markers, frames, expert masks, and one digitization per
/// simulated operator (users `op1`, … are created as operators if missing).
#[utoipa::path(post, path = "/bundles", tag = "trials", params(BundleQuery),
    request_body(
        description = "A zip of a `nodus synth` bundle directory",
        content(
            (Binary = "application/zip"),
            (Binary = "application/octet-stream"),
        )
    ),
    responses(
        (status = 201, description = "Imported; the new trial", body = TrialDto,
         headers(("Location" = String, description = "The new trial's URL"),
                 ("ETag" = String, description = "The trial's version"))),
        (status = 409, description = "The study already has a trial of that name",
         body = super::error::Problem),
    ))]
async fn bundles_import(
    State(state): State<AppState>,
    auth: Auth<AdminRole>,
    AppQuery(q): AppQuery<BundleQuery>,
    headers: HeaderMap,
    body: Bytes,
) -> ApiResult<Response> {
    let is_zip = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| {
            v.starts_with("application/zip") || v.starts_with("application/octet-stream")
        });
    if !is_zip {
        return Err(ApiError::UnsupportedMediaType(
            "send the bundle as Content-Type: application/zip".into(),
        ));
    }
    let naming = bundle::Naming {
        study: q.study.unwrap_or_else(|| "Synthetic trials".into()),
        trial: q.trial,
    };
    let (blobs, n) = (state.blobs.clone(), naming.clone());
    let prepared = tokio::task::spawn_blocking(move || {
        let src = bundle::ZipSource::new(body.to_vec())?;
        bundle::prepare(&src, &blobs, &n)
    })
    .await
    .map_err(anyhow::Error::from)?
    .map_err(|e| ApiError::invalid("body", format!("{e:#}")))?;
    let done = bundle::store(&state.db, &prepared, &naming, auth.user.user_id)
        .await
        .map_err(|e| match e.downcast::<sqlx::Error>() {
            Ok(db) => ApiError::from(db),
            Err(e) => ApiError::Internal(e),
        })?;
    let trial = store::trials::get(state.db.read(), done.trial_id)
        .await?
        .ok_or_else(|| ApiError::not_found("trial", done.trial_id))?;
    let version = trial.version;
    Ok(created(
        format!("/api/v1/trials/{}", done.trial_id),
        Some(version),
        TrialDto::try_from(trial)?,
    ))
}
