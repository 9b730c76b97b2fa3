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
//! # Image options ([`RenderOptions`], issue 22 item 7)
//! The defaults draw exactly the frames above (byte-identical). Otherwise, in this order:
//! - **Dot size and contrast**: disc diameter `dot_diameter_mm`, opacity `dot_alpha`.
//! - **Motion blur**: with a shutter time T > 0 each dot's coverage is the mean of its
//!   coverage at K instants t + T·((k + ½)/K − ½), k = 0 … K − 1, spread evenly over an
//!   exposure centred on the frame time t (the true marker pose at those instants, so a
//!   dot smears along its own path); K = clamp(⌈Δ/0.25 px⌉, 1, 64), Δ the largest dot
//!   displacement over the exposure in this camera. Wings, body and masks are not blurred
//!   (their edges move as fast, but the tracker measures dots).
//! - **Uneven illumination**: the back-light's gain
//!   g(x, y) = (1 − a·ρ²)·(1 + b·(x/W − ½)), ρ = |(x, y) − centre| / |corner − centre|
//!   (a: `vignetting`, b: `illumination_gradient`), multiplying every pixel.
//! - **Sensor noise**: additive N(0, σ²) per pixel (`noise_sigma`, fraction of white), from a
//!   ChaCha8 stream seeded by `noise_seed` with stream 2³²·camera + frame (one per image,
//!   so frames are independent and reproducible), before the 8-bit quantization.
//!
//! Masks (docs/method.md, "Scoring against expert masks"): per wing, camera and frame, the
//! pixel-centre rasterization (`raster::rasterize_triangles`, no culling) of the projected dense
//! true surface.

use nalgebra::{Matrix2, Matrix2x3, Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::planform::MARKER_DIAMETER_MM;
use super::rig::Camera;
use super::{FrameTruth, Trial, WingFrame, frame_truth, surface_faces};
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

/// Image options of a render (module docs, "Image options"); the default is the plain
/// render.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct RenderOptions {
    /// Sensor noise σ, fraction of white (8-bit: 0.01 ≈ 2.6 grey levels); 0: none.
    pub noise_sigma: f32,
    /// Seed of the noise streams.
    pub noise_seed: u64,
    /// Exposure time for motion blur, s; 0: none.
    pub shutter_s: f64,
    /// Ink dot diameter, mm.
    pub dot_diameter_mm: f64,
    /// Ink dot opacity, in (0, 1].
    pub dot_alpha: f32,
    /// Fall-off of the back-light at the image corners, in [0, 1).
    pub vignetting: f32,
    /// Left-to-right tilt of the back-light, in (−2, 2).
    pub illumination_gradient: f32,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            noise_sigma: 0.0,
            noise_seed: 0,
            shutter_s: 0.0,
            dot_diameter_mm: MARKER_DIAMETER_MM,
            dot_alpha: DOT_ALPHA,
            vignetting: 0.0,
            illumination_gradient: 0.0,
        }
    }
}

/// Largest motion-blur sample count per dot.
const MAX_BLUR_SAMPLES: usize = 64;
/// Dot displacement between blur samples, px.
const BLUR_STEP_PX: f64 = 0.25;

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
    render_frame_with(trial, camera, frame, layers, &RenderOptions::default())
}

/// Renders frame `frame` of `trial` as seen by camera `camera` with image options (module
/// docs); [`render_frame`] is this with the default options.
pub fn render_frame_with(
    trial: &Trial,
    camera: usize,
    frame: usize,
    layers: Layers,
    opts: &RenderOptions,
) -> Canvas {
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
    let radius_mm = 0.5 * opts.dot_diameter_mm;
    if layers.dots && opts.shutter_s > 0.0 {
        draw_blurred_dots(&mut canvas, trial, cam, fr.time_s, opts);
    } else if layers.dots {
        for w in &fr.wings {
            for m in 0..w.markers.len() {
                draw_dot_with(
                    &mut canvas,
                    &cam.dlt,
                    &w.markers[m],
                    &w.marker_tangents[m],
                    radius_mm,
                    opts.dot_alpha,
                );
            }
        }
    }
    if opts.vignetting != 0.0 || opts.illumination_gradient != 0.0 {
        let (cx, cy) = (
            0.5 * (cam.width as f32 - 1.0),
            0.5 * (cam.height as f32 - 1.0),
        );
        let r2 = cx * cx + cy * cy;
        let (a, b, w) = (
            opts.vignetting,
            opts.illumination_gradient,
            cam.width as f32,
        );
        canvas.map_pixels(|x, y, v| {
            let (dx, dy) = (x as f32 - cx, y as f32 - cy);
            v * (1.0 - a * (dx * dx + dy * dy) / r2) * (1.0 + b * (x as f32 / w - 0.5))
        });
    }
    if opts.noise_sigma > 0.0 {
        let mut rng = ChaCha8Rng::seed_from_u64(opts.noise_seed);
        rng.set_stream(((camera as u64) << 32) | frame as u64);
        let normal = Normal::new(0.0f32, opts.noise_sigma).expect("σ > 0 and finite");
        canvas.map_pixels(|_, _, v| v + normal.sample(&mut rng));
    }
    canvas
}

/// Draws every dot of the trial at time `t_s` in `cam`, motion-blurred over the shutter
/// (module docs, "Image options").
fn draw_blurred_dots(
    canvas: &mut Canvas,
    trial: &Trial,
    cam: &Camera,
    t_s: f64,
    opts: &RenderOptions,
) {
    let at = |t: f64| frame_truth(&trial.wings, &trial.body_motion, t);
    let half = 0.5 * opts.shutter_s;
    let (a, b) = (at(t_s - half), at(t_s + half));
    let mut travel_px: f64 = 0.0;
    for (wa, wb) in a.wings.iter().zip(&b.wings) {
        for (xa, xb) in wa.markers.iter().zip(&wb.markers) {
            if let (Some(pa), Some(pb)) = (cam.dlt.project(xa), cam.dlt.project(xb)) {
                travel_px = travel_px.max((pb - pa).norm());
            }
        }
    }
    let k = ((travel_px / BLUR_STEP_PX).ceil() as usize).clamp(1, MAX_BLUR_SAMPLES);
    let samples: Vec<FrameTruth> = (0..k)
        .map(|i| at(t_s + opts.shutter_s * ((i as f64 + 0.5) / k as f64 - 0.5)))
        .collect();
    let radius_mm = 0.5 * opts.dot_diameter_mm;
    for wi in 0..samples[0].wings.len() {
        for m in 0..samples[0].wings[wi].markers.len() {
            let mut cov = Coverage::default();
            for s in &samples {
                let w = &s.wings[wi];
                dot_coverage(
                    &mut cov,
                    &cam.dlt,
                    &w.markers[m],
                    &w.marker_tangents[m],
                    radius_mm,
                    1.0 / k as f32,
                );
            }
            for ((px, py), c) in cov.0 {
                canvas.attenuate_pixel(px, py, opts.dot_alpha, c.min(1.0));
            }
        }
    }
}

/// Per-pixel coverage accumulated over blur samples.
#[derive(Default)]
struct Coverage(std::collections::BTreeMap<(i64, i64), f32>);

/// Adds `weight` × the anti-aliased coverage of one disc (as [`draw_dot`] draws it) to `cov`.
fn dot_coverage(
    cov: &mut Coverage,
    dlt: &Dlt,
    x: &Vector3<f64>,
    tangents: &[Vector3<f64>; 2],
    radius_mm: f64,
    weight: f32,
) {
    for_dot_pixels(dlt, x, tangents, radius_mm, |px, py, c| {
        *cov.0.entry((px, py)).or_insert(0.0) += weight * c;
    });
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
/// (module docs), anti-aliased, of opacity [`DOT_ALPHA`]. Nearly edge-on discs (projected
/// minor axis < 0.01 px) are skipped.
pub fn draw_dot(
    canvas: &mut Canvas,
    dlt: &Dlt,
    x: &Vector3<f64>,
    tangents: &[Vector3<f64>; 2],
    radius_mm: f64,
) {
    draw_dot_with(canvas, dlt, x, tangents, radius_mm, DOT_ALPHA);
}

/// [`draw_dot`] with opacity `alpha`.
pub fn draw_dot_with(
    canvas: &mut Canvas,
    dlt: &Dlt,
    x: &Vector3<f64>,
    tangents: &[Vector3<f64>; 2],
    radius_mm: f64,
    alpha: f32,
) {
    for_dot_pixels(dlt, x, tangents, radius_mm, |px, py, c| {
        canvas.attenuate_pixel(px, py, alpha, c);
    });
}

/// Calls `f(px, py, coverage)` for every pixel a disc covers (coverage in (0, 1], by 8 × 8
/// supersampling).
fn for_dot_pixels(
    dlt: &Dlt,
    x: &Vector3<f64>,
    tangents: &[Vector3<f64>; 2],
    radius_mm: f64,
    mut f: impl FnMut(i64, i64, f32),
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
                f(px, py, inside as f32 / (n * n) as f32);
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
