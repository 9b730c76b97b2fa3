//! Grayscale images for height maps: 16-bit PNGs decoded from bytes (no file I/O) and sampled
//! bilinearly in UV.
//!
//! # UV ↔ pixels
//! Column i covers u ∈ [i/W, (i+1)/W] and row j covers v ∈ [j/H, (j+1)/H]: the image shows the
//! wing with the root on the left, the tip on the right, the leading edge at the top (row 0)
//! and the trailing edge at the bottom, exactly as glTF lays a texture over `TEXCOORD_0`
//! (origin top-left). Pixel centres sit at u = (i + ½)/W, v = (j + ½)/H, so the continuous
//! pixel coordinate of (u, v) is (u·W − ½, v·H − ½); it is clamped to the outermost centres
//! (the border pixels extend to the image edges) and interpolated bilinearly between the four
//! surrounding centres.

use std::io::Cursor;

use super::MesoError;

/// A single-channel image of integer samples (0 … 65535), row-major, row 0 at the top.
#[derive(Debug, Clone, PartialEq)]
pub struct GrayImage16 {
    pub width: usize,
    pub height: usize,
    /// `width · height` samples, row by row.
    pub data: Vec<u16>,
}

impl GrayImage16 {
    /// Decodes a grayscale PNG (16-bit, or 8-bit and below taken as their integer values).
    ///
    /// # Errors
    /// [`MesoError::Png`] for bytes that are not a PNG or an image that is not grayscale.
    pub fn from_png(bytes: &[u8]) -> Result<Self, MesoError> {
        // Expand palettes and sub-byte depths to whole bytes; 16-bit samples stay 16-bit.
        let (buf, info) = decode_png(bytes, true)?;
        if info.color_type != png::ColorType::Grayscale {
            return Err(MesoError::Png(format!(
                "a height map must be a grayscale PNG, got {:?}",
                info.color_type
            )));
        }
        let (width, height) = (info.width as usize, info.height as usize);
        let data = match info.bit_depth {
            png::BitDepth::Sixteen => buf[..width * height * 2]
                .chunks_exact(2)
                .map(|b| u16::from_be_bytes([b[0], b[1]]))
                .collect(),
            _ => buf[..width * height]
                .iter()
                .map(|&b| u16::from(b))
                .collect(),
        };
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Encodes as a 16-bit grayscale PNG.
    pub fn to_png(&self) -> Vec<u8> {
        let bytes: Vec<u8> = self.data.iter().flat_map(|v| v.to_be_bytes()).collect();
        encode_png(
            self.width,
            self.height,
            png::ColorType::Grayscale,
            png::BitDepth::Sixteen,
            &bytes,
        )
    }

    /// The sample at (column, row).
    pub fn get(&self, col: usize, row: usize) -> f64 {
        f64::from(self.data[row * self.width + col])
    }

    /// The bilinearly interpolated sample value at (u, v) (module docs for the convention).
    pub fn sample_uv(&self, uv: [f64; 2]) -> f64 {
        bilinear(self.width, self.height, uv, |c, r| self.get(c, r))
    }
}

/// Bilinear interpolation in UV over a `w × h` grid of pixel-centred samples `at(col, row)`
/// (module docs for the convention).
pub(crate) fn bilinear(w: usize, h: usize, uv: [f64; 2], at: impl Fn(usize, usize) -> f64) -> f64 {
    let axis = |t: f64, n: usize| {
        let p = (t * n as f64 - 0.5).clamp(0.0, (n - 1) as f64);
        let i = (p.floor() as usize).min(n.saturating_sub(2));
        (i, p - i as f64)
    };
    let ((c, fc), (r, fr)) = (axis(uv[0], w), axis(uv[1], h));
    let (c1, r1) = ((c + 1).min(w - 1), (r + 1).min(h - 1));
    let top = at(c, r) * (1.0 - fc) + at(c1, r) * fc;
    let bottom = at(c, r1) * (1.0 - fc) + at(c1, r1) * fc;
    top * (1.0 - fr) + bottom * fr
}

/// Decodes PNG bytes into the first frame's samples and its info; with `expand`, palettes
/// and sub-byte depths are expanded to whole bytes (`png::Transformations::EXPAND`).
///
/// # Errors
/// [`MesoError::Png`] for bytes that are not a PNG, or too large an image.
pub(crate) fn decode_png(
    bytes: &[u8],
    expand: bool,
) -> Result<(Vec<u8>, png::OutputInfo), MesoError> {
    let mut decoder = png::Decoder::new(Cursor::new(bytes));
    if expand {
        decoder.set_transformations(png::Transformations::EXPAND);
    }
    let mut reader = decoder
        .read_info()
        .map_err(|e| MesoError::Png(e.to_string()))?;
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| MesoError::Png("image too large".into()))?;
    let mut buf = vec![0; size];
    let info = reader
        .next_frame(&mut buf)
        .map_err(|e| MesoError::Png(e.to_string()))?;
    Ok((buf, info))
}

/// PNG bytes of raw samples (the `png` crate writing to memory cannot fail for a valid size).
pub(crate) fn encode_png(
    width: usize,
    height: usize,
    color: png::ColorType,
    depth: png::BitDepth,
    data: &[u8],
) -> Vec<u8> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, width as u32, height as u32);
        enc.set_color(color);
        enc.set_depth(depth);
        let mut writer = enc.write_header().expect("PNG header of a valid size");
        writer
            .write_image_data(data)
            .expect("PNG data of the header's size");
    }
    out
}
