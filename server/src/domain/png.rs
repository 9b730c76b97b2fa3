//! The PNGs the domain layer makes and reads: synthetic frames (8-bit grey, pinned encoder
//! settings, so the same seed gives the same bytes), classification images (8-bit RGB) and
//! expert masks (8-bit grey, 0 background, 255 wing).

use nodus_recon::raster::Mask;
use nodus_recon::synth::GrayImage;

use super::Result;

/// Encodes an 8-bit grayscale PNG in memory with pinned settings (fast compression, `Up`
/// filter, no ancillary chunks): deterministic bytes.
pub fn encode_grey(img: &GrayImage) -> anyhow::Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, img.width as u32, img.height as u32);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Fast);
        enc.set_filter(png::Filter::Up);
        let mut w = enc.write_header()?;
        w.write_image_data(&img.pixels)?;
        w.finish()?;
    }
    Ok(out)
}

/// Encodes `width × height` 8-bit RGB pixels (row-major) as a PNG.
pub fn encode_rgb(width: usize, height: usize, rgb: &[u8]) -> Result<Vec<u8>> {
    let img = image::RgbImage::from_raw(width as u32, height as u32, rgb.to_vec())
        .ok_or_else(|| anyhow::anyhow!("classification image of the wrong size"))?;
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .map_err(anyhow::Error::from)?;
    Ok(out.into_inner())
}

/// A stored mask PNG (8-bit grey, 0 background, 255 wing) as pixels.
pub fn decode_mask(png_bytes: &[u8]) -> Result<Mask> {
    let img = image::load_from_memory_with_format(png_bytes, image::ImageFormat::Png)
        .map_err(anyhow::Error::from)?
        .into_luma8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    Ok(Mask::from_bytes(w, h, img.as_raw()))
}
