//! Grey images as the tracker reads them: intensities in [0, 1], 0-based pixel centres.
//!
//! # Conventions
//! Pixel (column i, row j) has its centre at (i, j) px (upper-left origin, x right, y down;
//! the raster convention, [`crate::raster`]). Intensity 0 is black, 1 white; an 8-bit
//! value g reads as g/255.

use crate::raster::Canvas;
use crate::synth::GrayImage;

/// Read access to a grey image (the tracker never writes one).
pub trait GrayPixels {
    /// Width, px.
    fn width(&self) -> usize;
    /// Height, px.
    fn height(&self) -> usize;
    /// Intensity of pixel (x, y) in [0, 1].
    ///
    /// # Panics
    /// May panic if (x, y) is outside the image.
    fn value(&self, x: usize, y: usize) -> f32;
}

impl GrayPixels for GrayImage {
    fn width(&self) -> usize {
        self.width
    }
    fn height(&self) -> usize {
        self.height
    }
    fn value(&self, x: usize, y: usize) -> f32 {
        f32::from(self.pixels[y * self.width + x]) / 255.0
    }
}

impl GrayPixels for Canvas {
    fn width(&self) -> usize {
        Canvas::width(self)
    }
    fn height(&self) -> usize {
        Canvas::height(self)
    }
    fn value(&self, x: usize, y: usize) -> f32 {
        self.get(x, y)
    }
}
