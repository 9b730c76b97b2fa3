//! The wire format: request and response bodies of the HTTP API, with their OpenAPI schemas.
//!
//! These types are the API boundary. Store rows and recon types convert into them here, so
//! the JSON can stay stable while storage and science change. Request types reject unknown
//! fields, so a typo in a field name is a 422 rather than a silently ignored value.

mod accounts;
mod calibrations;
mod checks;
mod digitizations;
mod fitting;
mod frames;
mod health;
mod lists;
mod mesosurface;
mod templates;
mod trials;

pub use accounts::*;
pub use calibrations::*;
pub use checks::*;
pub use digitizations::*;
pub use fitting::*;
pub use frames::*;
pub use health::*;
pub use lists::*;
pub use mesosurface::*;
pub use templates::*;
pub use trials::*;

use time::OffsetDateTime;
use time::format_description::well_known::Rfc3339;

pub use crate::domain::convention::ImageConvention;
pub use crate::report::{
    CalibrationReportDto, CameraReportDto, DecompositionDto, PointResidualDto, RigReportDto,
    SolverDto,
};

/// RFC 3339 UTC text of a millisecond timestamp.
pub fn timestamp(ms: i64) -> String {
    OffsetDateTime::from_unix_timestamp_nanos(i128::from(ms) * 1_000_000)
        .ok()
        .and_then(|t| t.format(&Rfc3339).ok())
        .unwrap_or_default()
}
