//! Venation texture and transparency map in the template's UV space (paper Fig. 10D).
//!
//! # Model
//! 1. Ridge map: V(col, row) = Sato tubeness ([`super::ridge::sato`], the default) or Frangi
//!    vesselness ([`super::ridge::frangi`], β = 0.5, γ automatic; `style.filter`) of the dark
//!    veins of the top-down image at `style.sigmas_px`, normalised to w = min(V / V_ref, 1)
//!    with V_ref the `style.reference_quantile` quantile of V over the image (a high quantile
//!    rather than the maximum, so a single dark blob does not wash out every vein).
//! 2. Image → wing plane ([`ImageToWing`]): pixel centre (col, row) shows the wing-plane point
//!    x = (col − origin_col)·s, y = (row − origin_row)·s (mm, s = mm per px; the image taken
//!    with the root on the left and the leading edge at the top, like the template).
//! 3. Texel (i, j) of a W × H texture has UV ((i + ½)/W, (j + ½)/H) (row 0 = leading edge, the
//!    glTF texture convention, see [`super::image`]); its wing-plane point is the rest
//!    surface's inverse UV map ([`super::uv::Chord::wing_point`]); w is sampled there
//!    bilinearly (clamped at the image border).
//! 4. Colour and alpha: RGB = lerp(membrane_rgb, vein_rgb, w), α = membrane_alpha +
//!    (vein_alpha − membrane_alpha)·w: opaque veins, a see-through membrane (RGBA8, straight
//!    alpha).

use serde::{Deserialize, Serialize};

use super::MesoError;
use super::image::{bilinear, decode_png, encode_png};
use super::ridge::{FrangiParams, RidgeImage, frangi, sato};
use super::uv::Chord;

/// Where the top-down image lies in the wing plane (module docs, step 2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ImageToWing {
    /// Image scale (mm per px), > 0.
    pub mm_per_px: f64,
    /// The pixel coordinates (col, row) of the wing-plane origin (x = y = 0).
    pub origin_px: [f64; 2],
}

impl ImageToWing {
    /// The (col, row) pixel coordinates of wing-plane point (x, y) mm.
    pub fn pixel(&self, xy: [f64; 2]) -> [f64; 2] {
        [
            self.origin_px[0] + xy[0] / self.mm_per_px,
            self.origin_px[1] + xy[1] / self.mm_per_px,
        ]
    }
}

/// Which ridge filter finds the veins.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RidgeFilter {
    /// Sato tubeness (scale-normalised second derivative across the vein).
    #[default]
    Sato,
    /// Frangi vesselness (line-likeness × structureness, in [0, 1)).
    Frangi,
}

/// How veins become colour and transparency.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct VenationStyle {
    /// The ridge filter.
    pub filter: RidgeFilter,
    /// Ridge-filter scales (px): about vein half-widths.
    pub sigmas_px: Vec<f64>,
    /// Quantile of the ridge response that maps to a full vein.
    pub reference_quantile: f64,
    pub vein_rgb: [u8; 3],
    pub membrane_rgb: [u8; 3],
    /// Opacity of a vein (0 … 1).
    pub vein_alpha: f64,
    /// Opacity of bare membrane (0 … 1).
    pub membrane_alpha: f64,
}

impl Default for VenationStyle {
    fn default() -> Self {
        Self {
            filter: RidgeFilter::Sato,
            sigmas_px: vec![1.0, 2.0, 3.0],
            reference_quantile: 0.98,
            vein_rgb: [45, 30, 20],
            membrane_rgb: [200, 210, 215],
            vein_alpha: 1.0,
            membrane_alpha: 0.2,
        }
    }
}

/// An RGBA8 texture, row-major, row 0 at the top (v = 0).
#[derive(Debug, Clone, PartialEq)]
pub struct RgbaTexture {
    pub width: usize,
    pub height: usize,
    /// `4 · width · height` bytes, straight (not premultiplied) alpha.
    pub rgba: Vec<u8>,
}

impl RgbaTexture {
    /// Decodes an RGBA8 PNG (as [`Self::to_png`] writes).
    ///
    /// # Errors
    /// [`MesoError::Png`] for bytes that are not an 8-bit RGBA PNG.
    pub fn from_png(bytes: &[u8]) -> Result<Self, MesoError> {
        let (mut buf, info) = decode_png(bytes, false)?;
        if info.color_type != png::ColorType::Rgba || info.bit_depth != png::BitDepth::Eight {
            return Err(MesoError::Png(format!(
                "a texture is an 8-bit RGBA PNG, got {:?} at {:?}",
                info.color_type, info.bit_depth
            )));
        }
        let (width, height) = (info.width as usize, info.height as usize);
        buf.truncate(4 * width * height);
        Ok(Self {
            width,
            height,
            rgba: buf,
        })
    }

    /// The texture as an RGBA8 PNG.
    pub fn to_png(&self) -> Vec<u8> {
        encode_png(
            self.width,
            self.height,
            png::ColorType::Rgba,
            png::BitDepth::Eight,
            &self.rgba,
        )
    }
}

/// The venation texture of a top-down `image` over the rest surface `chord` (module docs).
///
/// # Errors
/// [`MesoError::Invalid`] for a zero-sized texture, a non-positive scale, alphas outside
/// [0, 1] or a quantile outside (0, 1]; ridge-filter errors as [`sato`] and [`frangi`].
pub fn venation_texture(
    image: &RidgeImage,
    map: &ImageToWing,
    chord: &Chord,
    size: [usize; 2],
    style: &VenationStyle,
) -> Result<RgbaTexture, MesoError> {
    let invalid = |field, reason: &str| MesoError::Invalid {
        field,
        reason: reason.into(),
    };
    if size[0] == 0 || size[1] == 0 {
        return Err(invalid("size", "texture must be at least 1 × 1"));
    }
    if !(map.mm_per_px > 0.0 && map.mm_per_px.is_finite()) {
        return Err(invalid("mm_per_px", "must be positive"));
    }
    if ![style.vein_alpha, style.membrane_alpha]
        .iter()
        .all(|a| (0.0..=1.0).contains(a))
    {
        return Err(invalid("alpha", "must be in [0, 1]"));
    }
    if !(style.reference_quantile > 0.0 && style.reference_quantile <= 1.0) {
        return Err(invalid("reference_quantile", "must be in (0, 1]"));
    }
    let v = match style.filter {
        RidgeFilter::Sato => sato(image, &style.sigmas_px)?,
        RidgeFilter::Frangi => frangi(image, &style.sigmas_px, &FrangiParams::default())?,
    };
    let mut sorted = v.clone();
    sorted.sort_by(f64::total_cmp);
    let q = ((sorted.len() - 1) as f64 * style.reference_quantile).round() as usize;
    let v_ref = sorted[q].max(f64::MIN_POSITIVE);
    let (iw, ih) = (image.width, image.height);
    let [w, h] = size;
    // A texel column shares one u, so one chord: found once per column.
    let columns: Vec<Option<(f64, [f64; 2])>> = (0..w)
        .map(|i| {
            let x = chord.x_root + (i as f64 + 0.5) / w as f64 * (chord.x_tip - chord.x_root);
            chord.at(x).map(|c| (x, c))
        })
        .collect();
    let mut rgba = Vec::with_capacity(4 * w * h);
    for j in 0..h {
        let tv = (j as f64 + 0.5) / h as f64;
        for column in &columns {
            let weight = column.map_or(0.0, |(x, [lo, hi])| {
                let [c, r] = map.pixel([x, lo + tv * (hi - lo)]);
                // Pixel (c, r) in the centred UV convention of `bilinear`.
                let puv = [(c + 0.5) / iw as f64, (r + 0.5) / ih as f64];
                (bilinear(iw, ih, puv, |cc, rr| v[rr * iw + cc]) / v_ref).clamp(0.0, 1.0)
            });
            let mix = |a: u8, b: u8| {
                (f64::from(a) + (f64::from(b) - f64::from(a)) * weight).round() as u8
            };
            for k in 0..3 {
                rgba.push(mix(style.membrane_rgb[k], style.vein_rgb[k]));
            }
            let alpha = style.membrane_alpha + (style.vein_alpha - style.membrane_alpha) * weight;
            rgba.push((alpha * 255.0).round() as u8);
        }
    }
    Ok(RgbaTexture {
        width: w,
        height: h,
        rgba,
    })
}
