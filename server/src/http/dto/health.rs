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
