//! Projection of triangle meshes through a DLT and triangle rasterization at pixel centres.
//!
//! Used to draw expert masks of synthetic trials and, later, to score a reconstruction against
//! them (docs/method.md, "Scoring against expert masks"): every triangle of the tessellated
//! surface is projected with the camera's DLT and rasterized **without culling** (a wing seen
//! from either side covers the same pixels).
//!
//! # Conventions
//! - Image coordinates in px, upper-left origin, x to the right, y down; the centre of pixel
//!   (column i, row j) is at (i, j), i.e. the first pixel centre is at 0 (Nodus's default).
//!   Coordinates in a 1-based convention must be shifted by −1 before rasterizing.
//! - A pixel belongs to a triangle when its centre lies inside the triangle **or on its
//!   boundary** (all three edge functions ≥ 0 for either winding). Shared edges are therefore
//!   covered twice rather than missed: a mask is a union, so no cracks appear between triangles.
//!   Degenerate (zero-area) triangles cover nothing.
//!
//! Rasterizers in crates (tiny-skia, raqote, …) anti-alias paths with their own coverage rules;
//! accuracy scoring needs the exact pixel-centre rule above, so the ~40 lines are written here.
//!
//! # References
//! - Pineda (1988), *A parallel algorithm for polygon rasterization*, SIGGRAPH (edge functions).

use nalgebra::{Vector2, Vector3};

use crate::camera::Dlt;

/// A binary image: one bit per pixel, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Mask {
    width: usize,
    height: usize,
    /// `width·height` bits, pixel (x, y) at bit `y·width + x`.
    bits: Vec<u64>,
}

impl Mask {
    /// An empty (all-false) mask.
    pub fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            bits: vec![0; (width * height).div_ceil(64)],
        }
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    /// Whether pixel (x, y) is set.
    ///
    /// # Panics
    /// If (x, y) is outside the image.
    pub fn get(&self, x: usize, y: usize) -> bool {
        assert!(x < self.width && y < self.height, "pixel outside the mask");
        let i = y * self.width + x;
        self.bits[i / 64] >> (i % 64) & 1 == 1
    }

    /// Sets pixel (x, y).
    ///
    /// # Panics
    /// If (x, y) is outside the image.
    pub fn set(&mut self, x: usize, y: usize) {
        assert!(x < self.width && y < self.height, "pixel outside the mask");
        let i = y * self.width + x;
        self.bits[i / 64] |= 1 << (i % 64);
    }

    /// Number of set pixels.
    pub fn count(&self) -> usize {
        self.bits.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// Number of pixels set in both masks.
    ///
    /// # Panics
    /// If the sizes differ.
    pub fn intersection_count(&self, other: &Mask) -> usize {
        self.assert_same_size(other);
        self.bits
            .iter()
            .zip(&other.bits)
            .map(|(a, b)| (a & b).count_ones() as usize)
            .sum()
    }

    /// Jaccard index TP/(TP+FP+FN) = |A∩B|/|A∪B|; 1 for two empty masks.
    ///
    /// # Panics
    /// If the sizes differ.
    pub fn jaccard(&self, other: &Mask) -> f64 {
        let inter = self.intersection_count(other);
        let union = self.count() + other.count() - inter;
        if union == 0 {
            1.0
        } else {
            inter as f64 / union as f64
        }
    }

    /// Sets every pixel set in `other`.
    ///
    /// # Panics
    /// If the sizes differ.
    pub fn union_with(&mut self, other: &Mask) {
        self.assert_same_size(other);
        for (a, b) in self.bits.iter_mut().zip(&other.bits) {
            *a |= b;
        }
    }

    /// The mask as bytes, one per pixel, row-major: `on` where set, 0 elsewhere.
    pub fn to_bytes(&self, on: u8) -> Vec<u8> {
        let mut out = vec![0u8; self.width * self.height];
        for (i, px) in out.iter_mut().enumerate() {
            if self.bits[i / 64] >> (i % 64) & 1 == 1 {
                *px = on;
            }
        }
        out
    }

    /// A mask from one byte per pixel, row-major: set where the byte is nonzero (docs/method.md,
    /// "Scoring against expert masks": nonzero = wing).
    ///
    /// # Panics
    /// If `bytes` does not hold `width·height` values.
    pub fn from_bytes(width: usize, height: usize, bytes: &[u8]) -> Self {
        assert_eq!(bytes.len(), width * height, "one byte per pixel");
        let mut m = Mask::new(width, height);
        for (i, &b) in bytes.iter().enumerate() {
            if b != 0 {
                m.bits[i / 64] |= 1 << (i % 64);
            }
        }
        m
    }

    /// The 64-pixel words, row-major, pixel i at bit i % 64 of word i / 64 (bits past
    /// `width·height` are zero). For bulk per-pixel work (classification images).
    pub fn words(&self) -> &[u64] {
        &self.bits
    }

    fn assert_same_size(&self, other: &Mask) {
        assert!(
            self.width == other.width && self.height == other.height,
            "masks of different sizes"
        );
    }
}

/// Projects every triangle `faces[k]` of `vertices` (world, mm) with `dlt` (0-based px).
///
/// Triangles with a vertex in the camera's principal plane (no finite projection) are dropped.
pub fn project_triangles(
    dlt: &Dlt,
    vertices: &[Vector3<f64>],
    faces: &[[usize; 3]],
) -> Vec<[Vector2<f64>; 3]> {
    project_triangles_with(|v| dlt.project(v), vertices, faces)
}

/// [`project_triangles`] through any projection (`None`: no finite image; such triangles
/// are dropped).
pub fn project_triangles_with(
    project: impl Fn(&Vector3<f64>) -> Option<Vector2<f64>>,
    vertices: &[Vector3<f64>],
    faces: &[[usize; 3]],
) -> Vec<[Vector2<f64>; 3]> {
    let projected: Vec<Option<Vector2<f64>>> = vertices.iter().map(project).collect();
    faces
        .iter()
        .filter_map(|f| Some([projected[f[0]]?, projected[f[1]]?, projected[f[2]]?]))
        .collect()
}

/// Rasterizes triangles (px, 0-based pixel centres) into a `width × height` mask, sampling
/// pixel centres, with no culling (see the module docs for the boundary rule).
pub fn rasterize_triangles(width: usize, height: usize, triangles: &[[Vector2<f64>; 3]]) -> Mask {
    let mut mask = Mask::new(width, height);
    for t in triangles {
        fill_triangle(&mut mask, t);
    }
    mask
}

/// Sets every pixel whose centre lies in the closed triangle `t`.
pub fn fill_triangle(mask: &mut Mask, t: &[Vector2<f64>; 3]) {
    let [a, b, c] = *t;
    let area2 = cross(b - a, c - a);
    if area2 == 0.0 || !area2.is_finite() || mask.width == 0 || mask.height == 0 {
        return;
    }
    // Orient counter-clockwise (in the y-down image this is any fixed winding) so that the
    // inside is where all edge functions are ≥ 0; this is what "no culling" means here.
    let (b, c) = if area2 > 0.0 { (b, c) } else { (c, b) };
    let min_x = a.x.min(b.x).min(c.x).ceil().max(0.0);
    let max_x = a.x.max(b.x).max(c.x).floor().min((mask.width - 1) as f64);
    let min_y = a.y.min(b.y).min(c.y).ceil().max(0.0);
    let max_y = a.y.max(b.y).max(c.y).floor().min((mask.height - 1) as f64);
    if min_x > max_x || min_y > max_y {
        return;
    }
    for y in min_y as usize..=max_y as usize {
        for x in min_x as usize..=max_x as usize {
            let p = Vector2::new(x as f64, y as f64);
            if cross(b - a, p - a) >= 0.0
                && cross(c - b, p - b) >= 0.0
                && cross(a - c, p - c) >= 0.0
            {
                mask.set(x, y);
            }
        }
    }
}

/// Rasterizes a closed polygon (px, 0-based pixel centres; the last vertex joins the first)
/// with the **even-odd** rule, sampling pixel centres.
///
/// Row j is sampled at y = j: an edge crosses it when y lies in the half-open span
/// [min(y₀, y₁), max(y₀, y₁)) of the edge (so a vertex on the row is counted once, and
/// horizontal edges never), the crossings are sorted, and the centres x = i with
/// x_{2k} ≤ i < x_{2k+1} are set. Self-intersecting polygons and holes follow the even-odd
/// rule; fewer than 3 vertices cover nothing.
pub fn rasterize_polygon(width: usize, height: usize, vertices: &[Vector2<f64>]) -> Mask {
    let mut mask = Mask::new(width, height);
    let n = vertices.len();
    if n < 3
        || width == 0
        || vertices
            .iter()
            .any(|p| !p.x.is_finite() || !p.y.is_finite())
    {
        return mask;
    }
    let mut xs: Vec<f64> = Vec::new();
    for j in 0..height {
        let y = j as f64;
        xs.clear();
        for k in 0..n {
            let (a, b) = (vertices[k], vertices[(k + 1) % n]);
            let (lo, hi) = if a.y <= b.y { (a, b) } else { (b, a) };
            if lo.y <= y && y < hi.y {
                xs.push(lo.x + (y - lo.y) * (hi.x - lo.x) / (hi.y - lo.y));
            }
        }
        xs.sort_by(f64::total_cmp);
        for pair in xs.chunks_exact(2) {
            let start = pair[0].ceil().max(0.0);
            // Centres strictly left of the right crossing.
            let end = (pair[1].ceil() - 1.0).min((width - 1) as f64);
            if start > end {
                continue;
            }
            for i in start as usize..=end as usize {
                mask.set(i, j);
            }
        }
    }
    mask
}

/// z-component of the 2D cross product.
fn cross(u: Vector2<f64>, v: Vector2<f64>) -> f64 {
    u.x * v.y - u.y * v.x
}

/// A grayscale canvas with intensities in [0, 1], for compositing rendered layers.
///
/// Layers are composited by **transmittance** (Beer–Lambert): a layer of opacity α over a
/// pixel multiplies its intensity by (1 − α). The product is order-independent, so
/// translucent wings, body and ink dots need no depth sorting; a fully opaque layer (α = 1)
/// paints black.
#[derive(Debug, Clone, PartialEq)]
pub struct Canvas {
    width: usize,
    height: usize,
    /// Row-major intensities.
    data: Vec<f32>,
}

impl Canvas {
    /// A canvas filled with `background` (0 = black, 1 = white).
    pub fn new(width: usize, height: usize, background: f32) -> Self {
        Self {
            width,
            height,
            data: vec![background; width * height],
        }
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    /// Intensity of pixel (x, y).
    pub fn get(&self, x: usize, y: usize) -> f32 {
        self.data[y * self.width + x]
    }

    /// Multiplies every pixel set in `mask` by (1 − `alpha`).
    ///
    /// # Panics
    /// If the sizes differ.
    pub fn attenuate_mask(&mut self, mask: &Mask, alpha: f32) {
        assert!(mask.width == self.width && mask.height == self.height);
        let keep = 1.0 - alpha;
        for (i, px) in self.data.iter_mut().enumerate() {
            if mask.bits[i / 64] >> (i % 64) & 1 == 1 {
                *px *= keep;
            }
        }
    }

    /// Multiplies pixel (x, y) by (1 − `alpha`·`coverage`), `coverage` ∈ [0, 1] being the
    /// fraction of the pixel covered by the layer (anti-aliased edges). Out-of-image pixels are
    /// ignored.
    pub fn attenuate_pixel(&mut self, x: i64, y: i64, alpha: f32, coverage: f32) {
        if x < 0 || y < 0 || x as usize >= self.width || y as usize >= self.height {
            return;
        }
        self.data[y as usize * self.width + x as usize] *= 1.0 - alpha * coverage;
    }

    /// Replaces every pixel's intensity v at (x, y) by `f(x, y, v)`, row by row.
    pub fn map_pixels(&mut self, mut f: impl FnMut(usize, usize, f32) -> f32) {
        for (i, px) in self.data.iter_mut().enumerate() {
            *px = f(i % self.width, i / self.width, *px);
        }
    }

    /// Quantizes to 8 bits: round(255·clamp(I, 0, 1)), row-major.
    pub fn to_gray8(&self) -> Vec<u8> {
        self.data
            .iter()
            .map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
            .collect()
    }
}

#[cfg(test)]
mod tests;
