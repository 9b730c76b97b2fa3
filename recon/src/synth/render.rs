//! Rendering of synthetic camera frames and expert masks.
//!
//! # Model [A]
//! A back-lit scene on a plain background of intensity 0.86, composited by transmittance
//! (`raster::Canvas`): each wing is a translucent membrane of opacity 0.35 over the pixels
//! whose centres its projected dense surface covers (so a frame's wing silhouette is exactly
//! its mask); the body (head, thorax, abdomen ellipsoids, tessellated) is a near-opaque
//! silhouette of opacity 0.85; each marker is a 0.5 mm ink disc of opacity 0.9 lying in the
//! wing's tangent plane.
//!
//! A disc of radius r centred at X with orthonormal tangents t₁, t₂ projects, to first order,
//! to the ellipse {p + J·s : |s| ≤ r}, J = ∂(u, v)/∂X · [t₁ t₂] (2 × 2) the DLT's Jacobian
//! at X; the first-order error over 0.25 mm at 1.5 m is ~10⁻⁴ px. Dots are anti-aliased by
//! 8 × 8 supersampling of each pixel, so a dot's coverage-weighted centroid is its projected
//! centre to a few hundredths of a pixel.
//!
//! Masks (docs/method.md, "Scoring against expert masks"): per wing, camera and frame, the
//! pixel-centre rasterization (`raster::rasterize_triangles`, no culling) of the projected dense
//! true surface.

use nalgebra::{Matrix2, Matrix2x3, Vector2, Vector3};

use super::planform::MARKER_DIAMETER_MM;
use super::rig::Camera;
use super::{FrameTruth, Trial, WingFrame, surface_faces};
use crate::camera::Dlt;
use crate::raster::{Canvas, Mask, project_triangles, rasterize_triangles};

/// Background intensity (0 black … 1 white).
pub const BACKGROUND: f32 = 0.86;
/// Opacity of a wing membrane.
pub const WING_ALPHA: f32 = 0.35;
/// Opacity of the body silhouette.
pub const BODY_ALPHA: f32 = 0.85;
/// Opacity of an ink dot.
pub const DOT_ALPHA: f32 = 0.9;
/// Supersampling per pixel axis for dots.
const DOT_SUPERSAMPLING: usize = 8;

/// Which layers to draw (tests draw a frame with and without dots).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layers {
    pub wings: bool,
    pub body: bool,
    pub dots: bool,
}

impl Layers {
    pub const ALL: Layers = Layers {
        wings: true,
        body: true,
        dots: true,
    };
}

/// The mask of one wing in one camera (0-based pixel centres).
pub fn wing_mask(cam: &Camera, wing: &WingFrame) -> Mask {
    let tris = project_triangles(&cam.dlt, &wing.surface, &surface_faces());
    rasterize_triangles(cam.width, cam.height, &tris)
}

/// The body silhouette in one camera.
pub fn body_mask(cam: &Camera, frame: &FrameTruth) -> Mask {
    let (unit, faces) = unit_sphere(24, 12);
    let mut tris = Vec::new();
    for e in &frame.body_parts {
        let verts: Vec<Vector3<f64>> = unit.iter().map(|p| e.centre + e.axes * p).collect();
        tris.extend(project_triangles(&cam.dlt, &verts, &faces));
    }
    rasterize_triangles(cam.width, cam.height, &tris)
}

/// Renders frame `frame` of `trial` as seen by camera `camera`.
pub fn render_frame(trial: &Trial, camera: usize, frame: usize, layers: Layers) -> Canvas {
    let cam = &trial.cameras[camera];
    let fr = &trial.frames[frame];
    let mut canvas = Canvas::new(cam.width, cam.height, BACKGROUND);
    if layers.wings {
        for w in &fr.wings {
            canvas.attenuate_mask(&wing_mask(cam, w), WING_ALPHA);
        }
    }
    if layers.body {
        canvas.attenuate_mask(&body_mask(cam, fr), BODY_ALPHA);
    }
    if layers.dots {
        for w in &fr.wings {
            for m in 0..w.markers.len() {
                draw_dot(
                    &mut canvas,
                    &cam.dlt,
                    &w.markers[m],
                    &w.marker_tangents[m],
                    0.5 * MARKER_DIAMETER_MM,
                );
            }
        }
    }
    canvas
}

/// ∂(u, v)/∂X of `dlt` at `x` (px/mm).
pub fn dlt_jacobian(dlt: &Dlt, x: &Vector3<f64>) -> Option<Matrix2x3<f64>> {
    let l = &dlt.l;
    let w = dlt.depth_sign(x);
    let uv = dlt.project(x)?;
    Some(Matrix2x3::new(
        (l[0] - uv.x * l[8]) / w,
        (l[1] - uv.x * l[9]) / w,
        (l[2] - uv.x * l[10]) / w,
        (l[4] - uv.y * l[8]) / w,
        (l[5] - uv.y * l[9]) / w,
        (l[6] - uv.y * l[10]) / w,
    ))
}

/// Draws an ink disc of radius `radius_mm` centred at `x` in the plane of `tangents`
/// (module docs), anti-aliased. Nearly edge-on discs (projected minor axis < 0.01 px) are
/// skipped.
pub fn draw_dot(
    canvas: &mut Canvas,
    dlt: &Dlt,
    x: &Vector3<f64>,
    tangents: &[Vector3<f64>; 2],
    radius_mm: f64,
) {
    let (Some(p), Some(jac)) = (dlt.project(x), dlt_jacobian(dlt, x)) else {
        return;
    };
    let a: Matrix2<f64> = jac * nalgebra::Matrix3x2::from_columns(&[tangents[0], tangents[1]]);
    let Some(inv) = a.try_inverse() else {
        return;
    };
    // Half-extent of the ellipse along u and v: r·|row of A|.
    let ext_u = radius_mm * a.row(0).norm();
    let ext_v = radius_mm * a.row(1).norm();
    if a.determinant().abs() * radius_mm < 0.01 * ext_u.max(ext_v) {
        return;
    }
    let n = DOT_SUPERSAMPLING;
    let r2 = radius_mm * radius_mm;
    let x0 = (p.x - ext_u).floor() as i64 - 1;
    let x1 = (p.x + ext_u).ceil() as i64 + 1;
    let y0 = (p.y - ext_v).floor() as i64 - 1;
    let y1 = (p.y + ext_v).ceil() as i64 + 1;
    for py in y0..=y1 {
        for px in x0..=x1 {
            let mut inside = 0usize;
            for sy in 0..n {
                for sx in 0..n {
                    let q = Vector2::new(
                        px as f64 - 0.5 + (sx as f64 + 0.5) / n as f64,
                        py as f64 - 0.5 + (sy as f64 + 0.5) / n as f64,
                    );
                    if (inv * (q - p)).norm_squared() <= r2 {
                        inside += 1;
                    }
                }
            }
            if inside > 0 {
                canvas.attenuate_pixel(px, py, DOT_ALPHA, inside as f32 / (n * n) as f32);
            }
        }
    }
}

/// A UV sphere of unit radius: `n_lon × (n_lat − 1)` vertices plus the poles, triangles.
fn unit_sphere(n_lon: usize, n_lat: usize) -> (Vec<Vector3<f64>>, Vec<[usize; 3]>) {
    use std::f64::consts::{PI, TAU};
    let mut v = vec![Vector3::new(0.0, 0.0, 1.0)];
    for i in 1..n_lat {
        let th = PI * i as f64 / n_lat as f64;
        for j in 0..n_lon {
            let ph = TAU * j as f64 / n_lon as f64;
            v.push(Vector3::new(
                th.sin() * ph.cos(),
                th.sin() * ph.sin(),
                th.cos(),
            ));
        }
    }
    v.push(Vector3::new(0.0, 0.0, -1.0));
    let south = v.len() - 1;
    let ring = |i: usize, j: usize| 1 + (i - 1) * n_lon + j % n_lon;
    let mut f = Vec::new();
    for j in 0..n_lon {
        f.push([0, ring(1, j), ring(1, j + 1)]);
        f.push([south, ring(n_lat - 1, j + 1), ring(n_lat - 1, j)]);
    }
    for i in 1..n_lat - 1 {
        for j in 0..n_lon {
            f.push([ring(i, j), ring(i + 1, j), ring(i + 1, j + 1)]);
            f.push([ring(i, j), ring(i + 1, j + 1), ring(i, j + 1)]);
        }
    }
    (v, f)
}
