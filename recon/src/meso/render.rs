//! A picture of displaced, textured wings like the paper's Figs 10F–G: orthographic view,
//! z-buffer, Lambert shading, the venation texture sampled through the template UVs.
//!
//! # Model
//! - View ([`View`]): an orthonormal camera frame (right r̂, up û, toward the viewer ê, all in
//!   the mesh's frame, mm). A point p maps to picture coordinates (px, upper-left origin,
//!   y down)
//!   `col = c₀ + s·(p·r̂),  row = r₀ − s·(p·û)`, depth d = p·ê (larger = nearer); the scale s
//!   (px/mm) and the offsets fit the bounding box of every vertex into the picture with a 6 %
//!   margin, the same scale on both axes.
//! - Rasterization at pixel centres (as [`crate::raster`]: the centre inside or on the edge of
//!   the projected triangle, either winding) with barycentric interpolation of depth, UV and
//!   normal; the nearest surface wins (z-buffer).
//! - Colour: texture texel (bilinear, [`super::image`]'s UV convention) composited over a
//!   light membrane grey by its alpha (`rgb·α + membrane·(1 − α)`: veins dark and opaque, the
//!   see-through membrane light), or plain grey without a texture. The picture draws the
//!   nearest surface only: no transparency through the membrane (a wing seen through a wing
//!   would need sorting by depth and blending per pixel, more than a figure needs).
//! - Lambert shading, two-sided (a wing is an open surface seen from either side):
//!   `I = a + (1 − a)·|n̂·l̂|` with ambient a = 0.35 and the light l̂ from above the viewer's
//!   left shoulder, `l̂ ∝ ê + 0.5 û − 0.3 r̂`.
//!
//! Hand-written rather than with a crate: the crates that rasterize (tiny-skia, raqote)
//! draw 2-D paths and have neither depth buffers nor perspective-free UV interpolation, and a
//! 3-D renderer (wgpu, three-d) needs a GPU or a window; this is ~150 lines of arithmetic.

use super::displace::DisplacedMesh;
use super::image::{bilinear, encode_png};
use super::venation::RgbaTexture;

/// One mesh of the picture.
#[derive(Debug, Clone, Copy)]
pub struct SceneMesh<'a> {
    pub mesh: &'a DisplacedMesh,
    pub texture: Option<&'a RgbaTexture>,
}

/// Camera frame and picture size (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    pub right: [f64; 3],
    pub up: [f64; 3],
    /// Toward the viewer.
    pub toward: [f64; 3],
    /// Picture width × height (px).
    pub size: [usize; 2],
}

/// An RGB8 picture, row-major, row 0 at the top.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbImage {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

/// The picture's background.
pub const BACKGROUND: [u8; 3] = [255, 255, 255];
/// The membrane colour under a texture's transparency, and of an untextured surface.
pub const MEMBRANE: [f64; 3] = [215.0, 220.0, 225.0];
/// Ambient share of the shading.
const AMBIENT: f64 = 0.35;

impl RgbImage {
    /// As an RGB8 PNG.
    pub fn to_png(&self) -> Vec<u8> {
        encode_png(
            self.width,
            self.height,
            png::ColorType::Rgb,
            png::BitDepth::Eight,
            &self.rgb,
        )
    }
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn unit(a: [f64; 3]) -> [f64; 3] {
    let l = dot(a, a).sqrt();
    if l > 0.0 {
        [a[0] / l, a[1] / l, a[2] / l]
    } else {
        [0.0, 0.0, 1.0]
    }
}

impl View {
    /// Seen from 55° above the horizontal plane of `up` (the trial's up axis, any length),
    /// from an azimuth of 30° off the axis of the horizontal plane nearest world −y (so a
    /// template-frame wing, root at x = 0, is seen from its leading edge side, root on the
    /// left).
    pub fn oblique(up: [f64; 3], size: [usize; 2]) -> Self {
        let z = unit(up);
        // A horizontal reference: world −y without its `up` component (or x if up ∥ y).
        let mut h = [0.0, -1.0, 0.0];
        let k = dot(h, z);
        h = [h[0] - k * z[0], h[1] - k * z[1], h[2] - k * z[2]];
        if dot(h, h) < 1e-6 {
            h = [1.0, 0.0, 0.0];
            let k = dot(h, z);
            h = [h[0] - k * z[0], h[1] - k * z[1], h[2] - k * z[2]];
        }
        let h = unit(h);
        let side = cross(z, h);
        let (az, el) = (30f64.to_radians(), 55f64.to_radians());
        let horizontal = [0, 1, 2].map(|i| az.cos() * h[i] - az.sin() * side[i]);
        let toward = unit([0, 1, 2].map(|i| el.cos() * horizontal[i] + el.sin() * z[i]));
        let right = unit(cross(z, toward));
        let up = cross(toward, right);
        Self {
            right,
            up,
            toward,
            size,
        }
    }
}

/// Renders `scene` as seen by `view` (module docs). An empty scene is all background.
pub fn render(scene: &[SceneMesh<'_>], view: &View) -> RgbImage {
    let [w, h] = view.size;
    let mut rgb: Vec<u8> = BACKGROUND.iter().copied().cycle().take(3 * w * h).collect();
    let mut depth = vec![f64::NEG_INFINITY; w * h];
    // Fit the projected bounding box into the picture.
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for m in scene {
        for &p in &m.mesh.positions {
            let q = [dot(p, view.right), dot(p, view.up)];
            for k in 0..2 {
                lo[k] = lo[k].min(q[k]);
                hi[k] = hi[k].max(q[k]);
            }
        }
    }
    if !(lo[0].is_finite() && w > 0 && h > 0) {
        return RgbImage {
            width: w,
            height: h,
            rgb,
        };
    }
    let extent = [(hi[0] - lo[0]).max(1e-9), (hi[1] - lo[1]).max(1e-9)];
    let s = (0.88 * w as f64 / extent[0]).min(0.88 * h as f64 / extent[1]);
    let centre = [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])];
    let project = |p: [f64; 3]| -> [f64; 3] {
        [
            0.5 * w as f64 + s * (dot(p, view.right) - centre[0]),
            0.5 * h as f64 - s * (dot(p, view.up) - centre[1]),
            dot(p, view.toward),
        ]
    };
    let light = unit([0, 1, 2].map(|i| view.toward[i] + 0.5 * view.up[i] - 0.3 * view.right[i]));
    for m in scene {
        let mesh = m.mesh;
        let screen: Vec<[f64; 3]> = mesh.positions.iter().map(|&p| project(p)).collect();
        for [a, b, c] in mesh.triangles() {
            let (pa, pb, pc) = (screen[a], screen[b], screen[c]);
            let area = (pb[0] - pa[0]) * (pc[1] - pa[1]) - (pb[1] - pa[1]) * (pc[0] - pa[0]);
            if area.abs() < 1e-12 {
                continue;
            }
            let x0 = pa[0].min(pb[0]).min(pc[0]).ceil().max(0.0) as usize;
            let x1 = (pa[0].max(pb[0]).max(pc[0]).floor()).min(w as f64 - 1.0);
            let y0 = pa[1].min(pb[1]).min(pc[1]).ceil().max(0.0) as usize;
            let y1 = (pa[1].max(pb[1]).max(pc[1]).floor()).min(h as f64 - 1.0);
            if x1 < 0.0 || y1 < 0.0 {
                continue;
            }
            for y in y0..=(y1 as usize) {
                for x in x0..=(x1 as usize) {
                    let (px, py) = (x as f64, y as f64);
                    // Barycentric weights from the edge functions (either winding).
                    let wa = ((pb[0] - px) * (pc[1] - py) - (pb[1] - py) * (pc[0] - px)) / area;
                    let wb = ((pc[0] - px) * (pa[1] - py) - (pc[1] - py) * (pa[0] - px)) / area;
                    let wc = 1.0 - wa - wb;
                    if wa < -1e-12 || wb < -1e-12 || wc < -1e-12 {
                        continue;
                    }
                    let d = wa * pa[2] + wb * pb[2] + wc * pc[2];
                    let i = y * w + x;
                    if d <= depth[i] {
                        continue;
                    }
                    depth[i] = d;
                    let lerp3 = |v: &[[f64; 3]]| {
                        [0, 1, 2].map(|k| wa * v[a][k] + wb * v[b][k] + wc * v[c][k])
                    };
                    let n = unit(lerp3(&mesh.normals));
                    let uv = [0, 1]
                        .map(|k| wa * mesh.uvs[a][k] + wb * mesh.uvs[b][k] + wc * mesh.uvs[c][k]);
                    let base = m.texture.map_or(MEMBRANE, |t| texel(t, uv));
                    let shade = AMBIENT + (1.0 - AMBIENT) * dot(n, light).abs();
                    for k in 0..3 {
                        rgb[3 * i + k] = (base[k] * shade).round().clamp(0.0, 255.0) as u8;
                    }
                }
            }
        }
    }
    RgbImage {
        width: w,
        height: h,
        rgb,
    }
}

/// The texture's colour at `uv` composited over [`MEMBRANE`] by its alpha (bilinear).
fn texel(t: &RgbaTexture, uv: [f64; 2]) -> [f64; 3] {
    let at = |k: usize| move |c: usize, r: usize| f64::from(t.rgba[4 * (r * t.width + c) + k]);
    let alpha = bilinear(t.width, t.height, uv, at(3)) / 255.0;
    [0, 1, 2].map(|k| {
        let c = bilinear(t.width, t.height, uv, at(k));
        c * alpha + MEMBRANE[k] * (1.0 - alpha)
    })
}
