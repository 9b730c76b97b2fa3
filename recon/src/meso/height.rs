//! Height maps h(u, v) in mm, the displacement of the mesosurface along the limit normal, and
//! their versioned, serialisable description (stored per template by the server).
//!
//! # Sources
//! - [`HeightSource::Image`]: a 16-bit grayscale PNG over UV ([`super::image`] for the pixel
//!   convention), h = `offset_mm + mm_per_unit · value`, bilinear in UV.
//! - [`HeightSource::Profiles`]: corrugation profiles z/c against x/c at span stations,
//!   h = c(u) · Z(v; u) ([`super::profiles`]), c the local chord of the rest surface in mm.
//! - [`HeightSource::Procedural`]: the Kesel-like anatomical profile of docs/method.md,
//!   "Mesosurface" ([`super::procedural`]), h = c(u) · Z(v; u) as well.
//!
//! The description is JSON such as `{"version": 1, "kind": "image", "offset_mm": -0.2,
//! "mm_per_unit": 6.1e-6}`; an image's PNG bytes are kept beside it (a file), not inside.

use serde::{Deserialize, Serialize};

use super::MesoError;
use super::image::GrayImage16;
use super::procedural::ProceduralProfile;
use super::profiles::{ProfileStation, SpanProfiles};

/// The description format this code writes and reads.
pub const HEIGHT_MAP_VERSION: u32 = 1;

/// Anything that gives a height (mm) at a UV point with local chord `chord_mm`.
pub trait HeightField {
    /// h(u, v) in mm, positive along the unit limit normal (dorsal on a +z-dorsal template).
    fn height_mm(&self, uv: [f64; 2], chord_mm: f64) -> f64;
}

impl<F: Fn([f64; 2], f64) -> f64> HeightField for F {
    fn height_mm(&self, uv: [f64; 2], chord_mm: f64) -> f64 {
        self(uv, chord_mm)
    }
}

/// A versioned height-map description.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeightMapDescription {
    /// [`HEIGHT_MAP_VERSION`].
    pub version: u32,
    #[serde(flatten)]
    pub source: HeightSource,
}

/// Where the heights come from (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum HeightSource {
    /// A 16-bit grayscale PNG (kept beside the description): h = offset + scale · value.
    Image {
        /// Height (mm) of sample value 0.
        offset_mm: f64,
        /// mm per unit of sample value (e.g. 1 mm over 65535 units: 1/65535).
        mm_per_unit: f64,
    },
    /// Corrugation profiles at span stations.
    Profiles { stations: Vec<ProfileStation> },
    /// The built-in Kesel-like profile.
    Procedural(ProceduralProfile),
}

/// A height map ready to sample.
#[derive(Debug, Clone, PartialEq)]
pub enum HeightMap {
    Image {
        image: GrayImage16,
        offset_mm: f64,
        mm_per_unit: f64,
    },
    Profiles(SpanProfiles),
    Procedural(ProceduralProfile),
}

impl HeightMapDescription {
    /// A current-version description of `source`.
    pub fn new(source: HeightSource) -> Self {
        Self {
            version: HEIGHT_MAP_VERSION,
            source,
        }
    }
}

impl HeightMap {
    /// The height map of a description; `png` is the image's bytes for
    /// [`HeightSource::Image`] (ignored otherwise).
    ///
    /// # Errors
    /// [`MesoError::Version`] for another version; [`MesoError::Invalid`] for a missing PNG or
    /// a non-finite scale; PNG, profile and procedural-parameter errors as their constructors.
    pub fn from_description(
        desc: &HeightMapDescription,
        png: Option<&[u8]>,
    ) -> Result<Self, MesoError> {
        if desc.version != HEIGHT_MAP_VERSION {
            return Err(MesoError::Version {
                got: desc.version,
                supported: HEIGHT_MAP_VERSION,
            });
        }
        match &desc.source {
            HeightSource::Image {
                offset_mm,
                mm_per_unit,
            } => {
                if !(offset_mm.is_finite() && mm_per_unit.is_finite()) {
                    return Err(MesoError::Invalid {
                        field: "mm_per_unit",
                        reason: "offset and scale must be finite".into(),
                    });
                }
                let bytes = png.ok_or(MesoError::Invalid {
                    field: "png",
                    reason: "an image height map needs its PNG".into(),
                })?;
                Ok(Self::Image {
                    image: GrayImage16::from_png(bytes)?,
                    offset_mm: *offset_mm,
                    mm_per_unit: *mm_per_unit,
                })
            }
            HeightSource::Profiles { stations } => {
                Ok(Self::Profiles(SpanProfiles::new(stations.clone())?))
            }
            HeightSource::Procedural(p) => {
                p.validate()?;
                Ok(Self::Procedural(p.clone()))
            }
        }
    }
}

impl HeightField for HeightMap {
    fn height_mm(&self, uv: [f64; 2], chord_mm: f64) -> f64 {
        match self {
            Self::Image {
                image,
                offset_mm,
                mm_per_unit,
            } => offset_mm + mm_per_unit * image.sample_uv(uv),
            Self::Profiles(p) => chord_mm * p.z_over_c(uv),
            Self::Procedural(p) => chord_mm * p.z_over_c(uv),
        }
    }
}
