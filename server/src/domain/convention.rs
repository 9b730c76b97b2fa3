//! The image conventions a trial's clicks and coefficients are written in: which corner is the
//! origin, and whether the first pixel's centre is 0 or 1 (docs/method.md, "Cameras and
//! calibration"). Stored as the trial's `(image_origin, first_pixel)` columns; the same enum
//! is the wire form.

use nodus_recon as recon;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use super::{Error, Result};
use crate::store;

/// How a trial's image coordinates are written (docs/method.md, "Cameras and calibration"):
/// the corner of the origin, and the coordinate of the first pixel's centre. DLTdv 8 is
/// `upper-left-1`; DLTdv 7 and earlier and Argus are `lower-left-1`; OpenCV is `upper-left-0`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
pub enum ImageConvention {
    #[serde(rename = "upper-left-0")]
    UpperLeft0,
    #[serde(rename = "upper-left-1")]
    UpperLeft1,
    #[serde(rename = "lower-left-0")]
    LowerLeft0,
    #[serde(rename = "lower-left-1")]
    LowerLeft1,
}

impl ImageConvention {
    /// The stored `(image_origin, first_pixel)` pair.
    pub fn columns(self) -> (&'static str, i64) {
        match self {
            Self::UpperLeft0 => ("upper-left", 0),
            Self::UpperLeft1 => ("upper-left", 1),
            Self::LowerLeft0 => ("lower-left", 0),
            Self::LowerLeft1 => ("lower-left", 1),
        }
    }

    /// The convention of a stored pair.
    pub fn from_columns(origin: &str, first_pixel: i64) -> Option<Self> {
        match (origin, first_pixel) {
            ("upper-left", 0) => Some(Self::UpperLeft0),
            ("upper-left", 1) => Some(Self::UpperLeft1),
            ("lower-left", 0) => Some(Self::LowerLeft0),
            ("lower-left", 1) => Some(Self::LowerLeft1),
            _ => None,
        }
    }

    /// The convention a stored trial holds its points and coefficients in.
    pub fn of_trial(t: &store::trials::Trial) -> Result<Self> {
        Self::from_columns(&t.image_origin, t.first_pixel).ok_or_else(|| {
            Error::Internal(anyhow::anyhow!(
                "trial {} has a bad stored image convention",
                t.trial_id
            ))
        })
    }
}

impl From<ImageConvention> for recon::camera::ImageConvention {
    fn from(c: ImageConvention) -> Self {
        match c {
            ImageConvention::UpperLeft0 => Self::UpperLeft0,
            ImageConvention::UpperLeft1 => Self::UpperLeft1,
            ImageConvention::LowerLeft0 => Self::LowerLeft0,
            ImageConvention::LowerLeft1 => Self::LowerLeft1,
        }
    }
}
