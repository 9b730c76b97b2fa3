//! Liveness and readiness.

use serde::Serialize;
use utoipa::ToSchema;

/// Liveness: the process answers.
#[derive(Debug, Serialize, ToSchema)]
pub struct Health {
    /// Always `ok`.
    pub status: String,
    /// The running version of Nodus.
    pub version: String,
    /// Derived files (figures, meshes, glTF, pictures, accuracy) being made now, cancelled
    /// ones included until they stop.
    pub derived_running: usize,
    /// How many may be made at once (`--derived-slots`).
    pub derived_slots: usize,
}

/// Readiness: the database answers and its schema is current.
#[derive(Debug, Serialize, ToSchema)]
pub struct Readiness {
    /// `ready` or `not-ready`.
    pub status: String,
    /// Whether the database answered a query.
    pub database: bool,
    /// The newest migration applied to the database.
    pub schema_version: Option<i64>,
    /// The newest migration this binary knows.
    pub expected_schema_version: Option<i64>,
}
