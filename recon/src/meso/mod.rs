//! The mesosurface (Koehler et al. 2012, "Mesosurface reconstruction", Fig. 10; docs/method.md,
//! "Mesosurface"): corrugation and venation measured once on a static wing and carried onto
//! every reconstructed frame, with nothing more tracked in the video.
//!
//! # Model
//! - Every tessellated vertex gets the template UV of the same vertex on the flat rest
//!   surface ([`uv`]): u = (x − x_root)/(x_tip − x_root) along the span, v = 0 on the leading
//!   edge → 1 on the trailing edge across the chord at that x.
//! - A height map h(u, v) in mm ([`height`]: a 16-bit PNG [`image`], corrugation profiles
//!   [`profiles`] or the built-in Kesel-like profile [`procedural`]) displaces the limit
//!   surface S of any frame along its unit limit normal: P′ = S + h·N̂ ([`displace`]). The
//!   displaced mesh is a separate output: twist, camber and the least-squares plane stay on
//!   the smooth surface (docs/method.md, "Mesosurface").
//! - Veins are dark, minimum-intensity ridges of a top-down image; a multi-scale Hessian
//!   ridge filter ([`ridge`], Sato's tubeness; Frangi's vesselness beside it) finds them and
//!   [`venation`] resamples them into an RGBA texture in UV space whose alpha is the
//!   transparency map.
//! - [`export`]: OBJ + MTL and binary glTF of a displaced, textured wing; [`sections`]: the
//!   corrugation sections of Fig. 10E; [`render`]: a shaded, textured picture (Figs 10F–G).
//!
//! # Units
//! mm in the wing frame (x root → tip, y leading → trailing, z dorsal); u, v, heights of
//! profiles (z/c) and image intensities are dimensionless; image coordinates in pixels.

pub mod displace;
pub mod export;
pub mod height;
pub mod image;
pub mod procedural;
pub mod profiles;
pub mod render;
pub mod ridge;
pub mod sections;
pub mod uv;
pub mod venation;

pub use displace::{DisplacedMesh, displace, vertex_heights};
pub use export::{
    MesoGlbOptions, MesoWingTrack, animated_textured_glb, animated_wings_glb, mtl, obj_with_uv,
    textured_glb,
};
pub use height::{HEIGHT_MAP_VERSION, HeightField, HeightMap, HeightMapDescription, HeightSource};
pub use image::GrayImage16;
pub use procedural::ProceduralProfile;
pub use profiles::{ProfileStation, SpanProfiles};
pub use ridge::{FrangiParams, RidgeImage, frangi, gaussian_kernel, sato};
pub use sections::{CorrugationSection, corrugation_sections, sections_csv};
pub use uv::{Chord, RestUv};
pub use venation::{ImageToWing, RgbaTexture, RidgeFilter, VenationStyle, venation_texture};

/// Why a mesosurface step could not be done; each names the offending input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MesoError {
    #[error("template: {0}")]
    Template(#[from] crate::template::TemplateError),
    #[error("subdivision: {0}")]
    Topology(#[from] crate::subdiv::TopologyError),
    /// The rest surface has no extent along x (all limit points at one x).
    #[error("the rest surface has no span: x_tip − x_root = {span_mm} mm")]
    NoSpan { span_mm: f64 },
    /// A PNG could not be decoded or is not what the step needs.
    #[error("png: {0}")]
    Png(String),
    /// A corrugation profile file or description is unusable.
    #[error("profiles: {0}")]
    Profiles(String),
    /// A parameter is out of its range (`field` names it).
    #[error("{field}: {reason}")]
    Invalid { field: &'static str, reason: String },
    /// The height-map description has a version this code does not read.
    #[error("height map version {got} is not supported (this build reads {supported})")]
    Version { got: u32, supported: u32 },
}

#[cfg(test)]
mod tests;
