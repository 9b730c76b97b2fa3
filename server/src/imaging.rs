//! Decoding uploaded frames and masks, and the 8-bit PNGs served to browsers.
//!
//! Frames may be PNG, JPEG or TIFF with 8- or 16-bit integer samples (grey or colour), decoded
//! by the `image` crate with only those three formats compiled in. Browsers show PNG and JPEG
//! but not TIFF, and no browser shows 16 bits, so those are served as an 8-bit PNG made at
//! upload: 16-bit samples v become round(v/257) (the full range maps onto 0–255). Dark footage
//! (e.g. 12-bit sensors in 16-bit files) is made visible by [`Adjust`] on request.
//!
//! Masks are binary: a pixel is wing when any colour sample is nonzero (docs/method.md); they are
//! stored normalized as 8-bit grey PNGs, 0 background and 255 wing, so equal masks are equal
//! blobs.

use std::io::{BufRead, Cursor, Seek};

use image::{DynamicImage, ImageFormat, ImageReader};
use nodus_recon::raster::Mask;

/// A decoded upload.
pub struct Decoded {
    pub image: DynamicImage,
    pub format: ImageFormat,
}

impl Decoded {
    pub fn width(&self) -> u32 {
        self.image.width()
    }

    pub fn height(&self) -> u32 {
        self.image.height()
    }

    /// Bits per sample: 8 or 16 ([`decode`] refuses anything else).
    pub fn bit_depth(&self) -> i64 {
        if is_16_bit(&self.image) { 16 } else { 8 }
    }

    /// The media type of the uploaded bytes.
    pub fn media_type(&self) -> &'static str {
        match self.format {
            ImageFormat::Png => "image/png",
            ImageFormat::Jpeg => "image/jpeg",
            _ => "image/tiff",
        }
    }

    /// Whether browsers can show the upload as it is (8-bit PNG or JPEG).
    pub fn browser_ready(&self) -> bool {
        matches!(self.format, ImageFormat::Png | ImageFormat::Jpeg) && self.bit_depth() == 8
    }

    /// The 8-bit PNG served in place of the upload (module docs).
    pub fn display_png(&self) -> Vec<u8> {
        let img = if self.image.color().has_color() {
            DynamicImage::ImageRgb8(self.image.to_rgb8())
        } else {
            DynamicImage::ImageLuma8(self.image.to_luma8())
        };
        encode_png(&img)
    }
}

fn is_16_bit(img: &DynamicImage) -> bool {
    matches!(
        img,
        DynamicImage::ImageLuma16(_)
            | DynamicImage::ImageLumaA16(_)
            | DynamicImage::ImageRgb16(_)
            | DynamicImage::ImageRgba16(_)
    )
}

/// Decodes a PNG, JPEG or TIFF image, recognized by its content.
///
/// # Errors
/// A text for the client: not one of the three formats, undecodable (truncated, corrupt), or
/// floating-point samples.
pub fn decode(reader: impl BufRead + Seek) -> Result<Decoded, String> {
    let reader = ImageReader::new(reader)
        .with_guessed_format()
        .map_err(|e| format!("cannot read the image: {e}"))?;
    let format = match reader.format() {
        Some(f @ (ImageFormat::Png | ImageFormat::Jpeg | ImageFormat::Tiff)) => f,
        _ => return Err("not a PNG, JPEG or TIFF image".into()),
    };
    let image = reader
        .decode()
        .map_err(|e| format!("not a valid {format:?} image: {e}"))?;
    if matches!(
        image,
        DynamicImage::ImageRgb32F(_) | DynamicImage::ImageRgba32F(_)
    ) {
        return Err("floating-point samples are not supported; use 8- or 16-bit integers".into());
    }
    Ok(Decoded { image, format })
}

/// Decodes an in-memory image (see [`decode`]).
pub fn decode_bytes(bytes: &[u8]) -> Result<Decoded, String> {
    decode(Cursor::new(bytes))
}

/// PNG bytes of an image.
pub fn encode_png(img: &DynamicImage) -> Vec<u8> {
    let mut out = Cursor::new(Vec::new());
    img.write_to(&mut out, ImageFormat::Png)
        .expect("encoding 8-bit PNG into memory cannot fail");
    out.into_inner()
}

/// Display adjustments for dark footage, applied per sample to v ∈ [0, 1] (the full range of
/// the upload's samples, 16-bit precision kept):
///
/// ```text
/// v' = clamp(contrast·(v − ½) + ½ + brightness, 0, 1)^(1/gamma)
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Adjust {
    /// > 0; 1 leaves contrast as it is.
    pub contrast: f64,
    /// > 0; above 1 brightens mid-tones.
    pub gamma: f64,
    /// −1 … 1, added after contrast.
    pub brightness: f64,
}

impl Adjust {
    /// Bounds of the parameters (names, for validation messages).
    pub const CONTRAST: (f64, f64) = (0.01, 100.0);
    pub const GAMMA: (f64, f64) = (0.05, 20.0);
    pub const BRIGHTNESS: (f64, f64) = (-1.0, 1.0);

    /// Whether this changes nothing.
    pub fn is_identity(&self) -> bool {
        self.contrast == 1.0 && self.gamma == 1.0 && self.brightness == 0.0
    }

    /// The canonical text naming this adjustment (the cache key of derived images).
    pub fn recipe(&self) -> String {
        // `{:?}` is the shortest round-trip form and switches to an exponent for tiny or huge
        // values (`1e-308`, where `{}` writes 300-odd zeros and overflows the stored key).
        format!(
            "contrast={:?};gamma={:?};brightness={:?}",
            self.contrast, self.gamma, self.brightness
        )
    }

    /// The adjusted image as an 8-bit PNG.
    pub fn apply(&self, img: &DynamicImage) -> Vec<u8> {
        let f = |v: f32| -> f32 {
            let v = self.contrast * (f64::from(v) - 0.5) + 0.5 + self.brightness;
            v.clamp(0.0, 1.0).powf(1.0 / self.gamma) as f32
        };
        let q = |v: f32| (f(v) * 255.0).round() as u8;
        let (w, h) = (img.width(), img.height());
        let out = if img.color().has_color() {
            let data = img.to_rgb32f().into_raw().into_iter().map(q).collect();
            DynamicImage::ImageRgb8(image::RgbImage::from_raw(w, h, data).expect("3 per pixel"))
        } else {
            let data = img.to_luma32f().into_raw().into_iter().map(q).collect();
            DynamicImage::ImageLuma8(image::GrayImage::from_raw(w, h, data).expect("1 per pixel"))
        };
        encode_png(&out)
    }
}

/// The mask of a decoded image: wing where any colour sample is nonzero (alpha ignored).
pub fn mask_of(img: &DynamicImage) -> Mask {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let bytes: Vec<u8> = if img.color().has_color() {
        img.to_rgb16()
            .pixels()
            .map(|p| u8::from(p.0.iter().any(|&c| c != 0)))
            .collect()
    } else {
        img.to_luma16()
            .pixels()
            .map(|p| u8::from(p.0[0] != 0))
            .collect()
    };
    Mask::from_bytes(w, h, &bytes)
}

/// A mask as the stored 8-bit grey PNG: 0 background, 255 wing.
pub fn mask_png(mask: &Mask) -> Vec<u8> {
    let buf = image::GrayImage::from_raw(
        mask.width() as u32,
        mask.height() as u32,
        mask.to_bytes(255),
    )
    .expect("one byte per pixel");
    encode_png(&DynamicImage::ImageLuma8(buf))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grey16(w: u32, h: u32, f: impl Fn(u32, u32) -> u16) -> DynamicImage {
        DynamicImage::ImageLuma16(image::ImageBuffer::from_fn(w, h, |x, y| {
            image::Luma([f(x, y)])
        }))
    }

    /// Recipes stay short (the derived-image key holds ≤ 200 characters) for every value the
    /// validation admits, however tiny, and tell close values apart (schemathesis found
    /// `brightness=1e-308` written out as 300-odd digits, a 500).
    #[test]
    fn recipes_are_short_and_distinct() {
        let a = |brightness: f64| Adjust {
            contrast: Adjust::CONTRAST.1,
            gamma: Adjust::GAMMA.0,
            brightness,
        };
        for b in [1e-308, -f64::MIN_POSITIVE, 5e-324, 0.1 + 0.2, -1.0, 1.0] {
            let r = a(b).recipe();
            assert!(r.len() <= 80, "{r}");
        }
        assert_ne!(a(0.3).recipe(), a(0.1 + 0.2).recipe());
        assert_eq!(
            a(1e-308).recipe(),
            "contrast=100.0;gamma=0.05;brightness=1e-308"
        );
    }

    /// A 16-bit TIFF decodes as 16-bit, is not browser-ready, and its display PNG maps
    /// 0 → 0, 65535 → 255 and 32896 → 128 (= round(32896/257)).
    #[test]
    fn tiff_16_bit_becomes_8_bit_png() {
        let img = grey16(3, 1, |x, _| [0, 32896, 65535][x as usize]);
        let mut tiff = Cursor::new(Vec::new());
        img.write_to(&mut tiff, ImageFormat::Tiff).unwrap();
        let d = decode_bytes(tiff.get_ref()).unwrap();
        assert_eq!(
            (d.bit_depth(), d.media_type(), d.browser_ready()),
            (16, "image/tiff", false)
        );
        let png = decode_bytes(&d.display_png()).unwrap();
        assert_eq!(png.bit_depth(), 8);
        assert_eq!(png.image.to_luma8().into_raw(), vec![0, 128, 255]);
    }

    /// Text is not an image.
    #[test]
    fn refuses_non_images() {
        assert!(decode_bytes(b"wing,frame\n1,2\n").is_err());
        let mut png = encode_png(&grey16(4, 4, |_, _| 7));
        png.truncate(png.len() / 2);
        assert!(decode_bytes(&png).is_err(), "a truncated PNG");
    }

    /// Gamma 2 maps ¼ to ½; contrast 2 about ½ maps ¼ to 0 and ¾ to 1.
    #[test]
    fn adjust_follows_its_formula() {
        let img = grey16(2, 1, |x, _| [16384, 49151][x as usize]);
        let g = Adjust {
            contrast: 1.0,
            gamma: 2.0,
            brightness: 0.0,
        };
        let out = decode_bytes(&g.apply(&img)).unwrap().image.to_luma8();
        assert_eq!(out.as_raw()[0], 128);
        let c = Adjust {
            contrast: 2.0,
            gamma: 1.0,
            brightness: 0.0,
        };
        let out = decode_bytes(&c.apply(&img)).unwrap().image.to_luma8();
        assert_eq!(out.as_raw(), &vec![0, 255]);
    }

    /// Masks: nonzero in any channel is wing; the stored PNG round-trips.
    #[test]
    fn mask_round_trip() {
        let rgb = DynamicImage::ImageRgb8(image::ImageBuffer::from_fn(3, 2, |x, y| {
            image::Rgb(if (x + y) % 2 == 0 {
                [0, 0, 1]
            } else {
                [0, 0, 0]
            })
        }));
        let m = mask_of(&rgb);
        assert_eq!(m.count(), 3);
        let back = mask_of(&decode_bytes(&mask_png(&m)).unwrap().image);
        assert_eq!(back, m);
    }
}
