//! The synthetic cameras and the calibration rig.
//!
//! # Cameras (docs/method.md, "Synthetic trials")
//! Three pinhole cameras 1.5 m from the volume centre (the world origin), 1024 × 1024 px,
//! principal distance f_px = 1024·1500/200 = 7680 px (a 200 mm field of view, 5.1 px/mm), so
//! a 0.5 mm marker is ≈2.6 px wide. `Orthogonal` layout: cameras on +Z (top), +Y (side) and +X
//! (front), each position tilted by a random 2–4° about the volume centre (so the views are
//! near-orthogonal, not degenerate), rolled by up to ±3° about its optical axis, principal
//! point offset by up to ±5 px. `Oblique` layout: three cameras at 35° elevation, 120° apart
//! in azimuth, with the same perturbations.
//!
//! Camera frame: x right, y down in the image, z along the optical axis; R is world → camera.
//! Images are 0-based internally (pixel centre (i, j) at (i, j)); what the bundle writes is in
//! the DLTdv 8 convention (upper-left origin, **1-based**), i.e. K with the principal point
//! shifted by +1 px: [`Camera::dlt_dltdv`].
//!
//! # Calibration rig
//! A 5 × 4 × 3 lattice of points spanning 150 × 150 × 100 mm (60 points, the recipe's
//! 30–60 points of a 150 mm 3-D frame; docs/method.md, "Synthetic trials"), lifted off the lattice
//! by up to ±2 mm so it is not a perfect grid, projected into every camera with N(0, σ²) click
//! noise per axis (σ = 0.3 px, inside the recipe's 0.2–0.5 px).

use nalgebra::{Matrix3, Rotation3, Unit, Vector2, Vector3};
use rand::Rng;
use rand_distr::{Distribution, Normal};

use crate::camera::Dlt;

/// Image size of every synthetic camera, px (Koehler et al. 2012: 1024 × 1024).
pub const IMAGE_SIZE_PX: usize = 1024;
/// Camera distance from the volume centre, mm (Koehler et al. 2012).
pub const CAMERA_DISTANCE_MM: f64 = 1500.0;
/// Field of view at the volume centre, mm (the recipe's baseline; docs/method.md, "Synthetic
/// trials").
pub const FIELD_OF_VIEW_MM: f64 = 200.0;
/// Click noise on calibration points, px.
pub const RIG_CLICK_SIGMA_PX: f64 = 0.3;

/// How the three cameras are placed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum CameraLayout {
    /// Top (+Z), side (+Y), front (+X): the paper's three orthogonal views.
    #[default]
    Orthogonal,
    /// Three cameras at 35° elevation, 120° apart in azimuth.
    Oblique,
}

/// One synthetic camera.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// `cam1`, `cam2`, …
    pub name: String,
    pub width: usize,
    pub height: usize,
    /// Intrinsics, 0-based px.
    pub k: Matrix3<f64>,
    /// World → camera rotation.
    pub r: Matrix3<f64>,
    /// Centre, world mm.
    pub centre: Vector3<f64>,
    /// The DLT in the internal 0-based convention (rendering, masks).
    pub dlt: Dlt,
}

impl Camera {
    /// A pinhole camera at `centre` looking at the origin, with image "down" along
    /// −`up` (projected), rolled by `roll` rad.
    fn looking_at_origin(
        name: String,
        centre: Vector3<f64>,
        up: Vector3<f64>,
        roll: f64,
        pp_offset: Vector2<f64>,
    ) -> Self {
        let z = (-centre).normalize();
        let y0 = -(up - z * up.dot(&z)).normalize();
        let x0 = y0.cross(&z);
        let roll = Rotation3::from_axis_angle(&Unit::new_normalize(z), roll);
        let (x, y) = (roll * x0, roll * y0);
        let r = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
        let f = IMAGE_SIZE_PX as f64 * CAMERA_DISTANCE_MM / FIELD_OF_VIEW_MM;
        let c0 = (IMAGE_SIZE_PX as f64 - 1.0) / 2.0;
        let k = Matrix3::new(
            f,
            0.0,
            c0 + pp_offset.x,
            0.0,
            f,
            c0 + pp_offset.y,
            0.0,
            0.0,
            1.0,
        );
        let dlt = Dlt::from_pinhole(&k, &r, &centre);
        Self {
            name,
            width: IMAGE_SIZE_PX,
            height: IMAGE_SIZE_PX,
            k,
            r,
            centre,
            dlt,
        }
    }

    /// The DLT in the DLTdv 8 convention (upper-left origin, first pixel centre at 1): the
    /// image shift T = [[1, 0, 1], [0, 1, 1], [0, 0, 1]] applied as P' = T·P.
    pub fn dlt_dltdv(&self) -> Dlt {
        let mut k = self.k;
        k[(0, 2)] += 1.0;
        k[(1, 2)] += 1.0;
        Dlt::from_pinhole(&k, &self.r, &self.centre)
    }

    /// Unit viewing direction from the camera centre toward `x`.
    pub fn ray_to(&self, x: &Vector3<f64>) -> Vector3<f64> {
        (x - self.centre).normalize()
    }
}

/// The three cameras of `layout`, perturbed with `rng` (module docs).
pub fn cameras(layout: CameraLayout, rng: &mut impl Rng) -> Vec<Camera> {
    let d = CAMERA_DISTANCE_MM;
    let nominal: Vec<(Vector3<f64>, Vector3<f64>)> = match layout {
        CameraLayout::Orthogonal => vec![
            // Top: image up = +X (the flight direction).
            (Vector3::new(0.0, 0.0, d), Vector3::x()),
            (Vector3::new(0.0, d, 0.0), Vector3::z()),
            (Vector3::new(d, 0.0, 0.0), Vector3::z()),
        ],
        CameraLayout::Oblique => (0..3)
            .map(|i| {
                let az = (30.0 + 120.0 * i as f64).to_radians();
                let el = 35f64.to_radians();
                (
                    d * Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin()),
                    Vector3::z(),
                )
            })
            .collect(),
    };
    nominal
        .into_iter()
        .enumerate()
        .map(|(i, (c, up))| {
            let axis = random_unit_perpendicular(&c, rng);
            let tilt = rng.random_range(2.0f64..4.0).to_radians();
            let centre = Rotation3::from_axis_angle(&axis, tilt) * c;
            let roll = rng.random_range(-3.0f64..3.0).to_radians();
            let pp = Vector2::new(rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0));
            Camera::looking_at_origin(format!("cam{}", i + 1), centre, up, roll, pp)
        })
        .collect()
}

/// A random unit vector perpendicular to `v`.
fn random_unit_perpendicular(v: &Vector3<f64>, rng: &mut impl Rng) -> Unit<Vector3<f64>> {
    let a = rng.random_range(0.0..std::f64::consts::TAU);
    let helper = if v.x.abs() < 0.9 * v.norm() {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = v.cross(&helper).normalize();
    let e2 = v.normalize().cross(&e1);
    Unit::new_normalize(a.cos() * e1 + a.sin() * e2)
}

/// Known 3D points and their clicked projections in every camera.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationRig {
    /// World mm.
    pub points: Vec<Vector3<f64>>,
    /// `clicks[camera][point]`, px in the DLTdv 8 convention (1-based).
    pub clicks: Vec<Vec<Vector2<f64>>>,
}

/// The rig of the module docs, seen by `cams`.
pub fn calibration_rig(cams: &[Camera], rng: &mut impl Rng) -> CalibrationRig {
    let mut points = Vec::new();
    for k in 0..3 {
        for j in 0..4 {
            for i in 0..5 {
                let jitter = Vector3::new(
                    rng.random_range(-2.0..2.0),
                    rng.random_range(-2.0..2.0),
                    rng.random_range(-2.0..2.0),
                );
                points.push(
                    Vector3::new(
                        -75.0 + 37.5 * i as f64,
                        -75.0 + 50.0 * j as f64,
                        -50.0 + 50.0 * k as f64,
                    ) + jitter,
                );
            }
        }
    }
    let noise = Normal::new(0.0, RIG_CLICK_SIGMA_PX).expect("positive sigma");
    let clicks = cams
        .iter()
        .map(|cam| {
            let dlt = cam.dlt_dltdv();
            points
                .iter()
                .map(|p| {
                    let uv = dlt.project(p).expect("rig point in front of the camera");
                    uv + Vector2::new(noise.sample(rng), noise.sample(rng))
                })
                .collect()
        })
        .collect();
    CalibrationRig { points, clicks }
}
