//! `/healthz` and `/readyz`: for load balancers, container runtimes and humans.

use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::IntoResponse;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::dto::{Health, Readiness};
use crate::store;

/// The routes of this module.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(healthz))
        .routes(routes!(readyz))
}

/// Liveness: answers while the process runs, whatever the database does, with the derived
/// work in flight.
#[utoipa::path(get, path = "/healthz", tag = "health", security(()),
    responses((status = 200, description = "The process is alive", body = Health)))]
async fn healthz() -> Json<Health> {
    Json(Health {
        status: "ok".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        derived_running: crate::domain::work::running(),
        derived_slots: crate::domain::work::slots(),
    })
}

/// Readiness: the database answers and every migration this binary knows has been applied.
#[utoipa::path(get, path = "/readyz", tag = "health", security(()),
    responses(
        (status = 200, description = "Ready to serve", body = Readiness),
        (status = 503, description = "Not ready; the body says why", body = Readiness),
    ))]
async fn readyz(State(state): State<AppState>) -> impl IntoResponse {
    let expected = store::MIGRATOR.iter().map(|m| m.version).max();
    let (database, applied) = match store::health::applied_migrations(state.db.read()).await {
        Ok(versions) => (true, versions),
        Err(e) => {
            tracing::warn!(error = %e, "readiness check: database did not answer");
            (false, Vec::new())
        }
    };
    let current = store::MIGRATOR.iter().all(|m| applied.contains(&m.version));
    let ready = database && current;
    let body = Readiness {
        status: if ready { "ready" } else { "not-ready" }.into(),
        database,
        schema_version: applied.last().copied(),
        expected_schema_version: expected,
    };
    let status = if ready {
        StatusCode::OK
    } else {
        StatusCode::SERVICE_UNAVAILABLE
    };
    (status, Json(body))
}
