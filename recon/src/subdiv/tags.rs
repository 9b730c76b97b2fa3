//! Boundary interpolation modes and sharpness tags (creases and corners).
//!
//! Sharpness follows OpenSubdiv's `Sdc::Crease`: 0 is smooth, any value ≥
//! [`SHARPNESS_INFINITE`] (10) is infinitely sharp, values in between are *semi-sharp* and
//! decay by 1 per level (`CREASE_UNIFORM`, OpenSubdiv's default; Chaikin creasing is not
//! implemented).
//!
//! Whatever the mode, every boundary edge is made infinitely sharp (OpenSubdiv's
//! `prepareComponentTagsAndSharpness` does the same, "despite the presence of the
//! BOUNDARY_NONE option"). The modes differ only at topological corners, vertices with one
//! face and two edges:
//! - [`BoundaryMode::EdgeAndCorner`] (the default) makes them infinitely sharp corners, so
//!   the surface interpolates them;
//! - [`BoundaryMode::EdgeOnly`] leaves them as boundary creases, so the boundary curve rounds
//!   them off (a "smooth corner"); tag chosen vertices with a [`Corner`] to pin them.
//!
//! OpenSubdiv's `VTX_BOUNDARY_NONE` (boundary faces become holes) is not offered.
//!
//! # References
//! - OpenSubdiv 3.x documentation, "Subdivision Surfaces", *Boundary Interpolation Rules* and
//!   *Semi-Sharp Creases*; `sdc/options.h`, `sdc/crease.h`.
//! - DeRose, Kass & Truong (1998), *Subdivision surfaces in character animation*, SIGGRAPH
//!   (semi-sharp creases).

use std::fmt;
use std::str::FromStr;

/// Sharpness at or above which an edge or vertex is infinitely sharp (OSD `SHARPNESS_INFINITE`).
pub const SHARPNESS_INFINITE: f64 = 10.0;

/// How boundary corners are treated (OSD `Sdc::Options::VtxBoundaryInterpolation`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BoundaryMode {
    /// Boundary edges sharp, topological corners sharp (OSD `VTX_BOUNDARY_EDGE_AND_CORNER`).
    #[default]
    EdgeAndCorner,
    /// Boundary edges sharp, corners smooth (OSD `VTX_BOUNDARY_EDGE_ONLY`).
    EdgeOnly,
}

impl BoundaryMode {
    /// The name used in files and on the command line: `edge-and-corner` or `edge-only`.
    pub fn as_str(self) -> &'static str {
        match self {
            BoundaryMode::EdgeAndCorner => "edge-and-corner",
            BoundaryMode::EdgeOnly => "edge-only",
        }
    }
}

impl fmt::Display for BoundaryMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The text was not `edge-and-corner` or `edge-only`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown boundary mode {0:?}; expected \"edge-and-corner\" or \"edge-only\"")]
pub struct UnknownBoundaryMode(pub String);

impl FromStr for BoundaryMode {
    type Err = UnknownBoundaryMode;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "edge-and-corner" => Ok(BoundaryMode::EdgeAndCorner),
            "edge-only" => Ok(BoundaryMode::EdgeOnly),
            other => Err(UnknownBoundaryMode(other.to_owned())),
        }
    }
}

/// A sharp edge between two control vertices.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Crease {
    pub v0: usize,
    pub v1: usize,
    /// 0 smooth … [`SHARPNESS_INFINITE`] infinitely sharp.
    pub sharpness: f64,
}

/// A sharp control vertex.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Corner {
    pub vertex: usize,
    /// 0 smooth … [`SHARPNESS_INFINITE`] infinitely sharp.
    pub sharpness: f64,
}

/// Everything besides the faces that decides the surface.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Tags {
    pub boundary: BoundaryMode,
    pub creases: Vec<Crease>,
    pub corners: Vec<Corner>,
}

impl Tags {
    /// No creases or corners, the given boundary mode.
    pub fn with_boundary(boundary: BoundaryMode) -> Self {
        Self {
            boundary,
            ..Self::default()
        }
    }
}

/// Whether a sharpness is > 0 (OSD `IsSharp`).
pub(crate) fn is_sharp(s: f64) -> bool {
    s > 0.0
}

/// Whether a sharpness is ≥ 10 (OSD `IsInfinite`).
pub(crate) fn is_infinite(s: f64) -> bool {
    s >= SHARPNESS_INFINITE
}

/// Sharpness of a child edge or vertex under uniform creasing (OSD `decrementSharpness`):
/// infinite stays infinite, semi-sharp loses 1 and stops at 0.
pub(crate) fn decrement(s: f64) -> f64 {
    if is_infinite(s) {
        SHARPNESS_INFINITE
    } else if s > 1.0 {
        s - 1.0
    } else {
        0.0
    }
}
