//! `nodus`: the Nodus service and command-line tool.
//!
//! The science lives in `nodus-recon`; this crate wires it to files, HTTP and storage.
//!
//! # Layout
//! - `cli`: the `nodus` command line (`serve` by default), one module per larger subcommand.
//! - `config`: flags and `NODUS_*` environment variables of `nodus serve`.
//! - `http`: the axum application: routers (one module per resource), extractors, DTOs,
//!   problem details, the OpenAPI description.
//! - `domain`: the domain layer: what the service does with its data (calibrations,
//!   scoring, derived files), called by `http` and `jobs` alike; its own error type.
//! - `store`: the SQLite database; all SQL, one module per table.
//! - `jobs`: the persistent job queue and its workers (reconstructions).
//! - `accounts`: user and token operations shared by the API and the CLI.
//! - `blobs`: content-addressed image files under the data directory.
//! - `imaging`: decoding uploaded frames and masks, PNGs for browsers, display adjustments.
//! - `exports`: export archives (one zip of a reconstruction's tables, meshes and figures).
//! - `bundle`: importing synthetic trial bundles (CLI, API, and the first-start demo).
//! - `figures`: the paper's Figs 6–9 (camber lines, camber ratio, twist, distance to Ω) as
//!   SVG and PNG.
//! - `report`: the stored and served form of calibration reports.
//! - `auth`: roles, token and session secrets, password hashing.
//! - `unzip`: inflating zip entries from outside as a stream, bounded in size and ratio.
//! - `bounds`: the maximum frame count and marker count, and the valid range of frame
//!   indices and click coordinates, shared by the API, the jobs and the exports.

pub mod accounts;
pub mod auth;
pub mod blobs;
pub mod bounds;
pub mod bundle;
pub mod cli;
pub mod config;
pub mod domain;
pub mod exports;
pub mod figures;
pub mod http;
pub mod imaging;
pub mod jobs;
#[cfg(test)]
mod layering;
pub mod report;
pub mod store;
pub mod unzip;

use std::future::Future;

use tokio::net::TcpListener;

/// Serves the application on `listener` until `shutdown` completes, then finishes the
/// requests in flight.
pub async fn run(
    listener: TcpListener,
    state: http::AppState,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    axum::serve(listener, http::app(state))
        .with_graceful_shutdown(shutdown)
        .await
}
