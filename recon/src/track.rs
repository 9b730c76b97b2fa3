//! Following the markers (issue 22): sub-pixel dot centres and multi-camera tracking.
//!
//! Digitizing is the whole cost of the method (Koehler et al. 2012 clicked every marker in
//! every camera and frame). This module finds the ink dot near a click or a prediction and
//! follows each wing's markers through the frames, accepting a view only when the cameras
//! agree; a wrong point is worse than a missing one, so it stops and leaves the view empty on
//! any doubt.
//!
//! # Layout
//! - `image`: the grey images the tracker reads ([`GrayPixels`]).
//! - `dot`: sub-pixel dot centres (top-hat background removal, weighted centroid).
//! - `follow`: multi-camera tracking of each wing's markers through the frames.
//!
//! # Units
//! Image coordinates in px, 0-based pixel centres (upper-left origin); world in mm.
//!
//! # References
//! docs/method.md, "Marker tracking".

pub mod dot;
pub mod follow;
pub mod image;

pub use dot::{Candidate, Dot, DotError, DotOptions, dot_candidates, find_dot};
pub use follow::{
    Direction, FrameSource, PointTable, Provenance, TrackOptions, TrackStats, View, track,
    track_with_stats,
};
pub use image::GrayPixels;

#[cfg(test)]
mod tests;
