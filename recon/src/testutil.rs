//! Synthetic ground truth shared by the tests: the rig (three cameras 1.5 m away,
//! principal distance ≈ 7700 px, 40 points filling a 150 mm cube) and seeded click noise.

use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::camera::Dlt;

/// A seeded RNG, so every test run draws the same noise.
pub(crate) fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// One synthetic camera: intrinsics, world → camera rotation, centre (mm).
pub(crate) struct TrueCamera {
    pub k: Matrix3<f64>,
    pub r: Matrix3<f64>,
    pub c: Vector3<f64>,
}

impl TrueCamera {
    pub fn dlt(&self) -> Dlt {
        Dlt::from_pinhole(&self.k, &self.r, &self.c)
    }
}

/// A camera at `distance` mm from the origin along direction (azimuth, elevation) (rad),
/// looking at the origin, with a small roll and slightly different focal lengths per axis.
pub(crate) fn look_at(
    azimuth: f64,
    elevation: f64,
    roll: f64,
    f: f64,
    distance: f64,
) -> TrueCamera {
    let dir = Vector3::new(
        elevation.cos() * azimuth.cos(),
        elevation.cos() * azimuth.sin(),
        elevation.sin(),
    );
    let c = dir * distance;
    // Camera z axis points from the centre to the origin.
    let z = -dir;
    let x = Vector3::z().cross(&z).normalize();
    let y = z.cross(&x);
    let r0 = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
    let r = Rotation3::from_axis_angle(&Vector3::z_axis(), roll).into_inner() * r0;
    let k = Matrix3::new(f, 0.8, 512.3, 0.0, f * 1.003, 384.7, 0.0, 0.0, 1.0);
    TrueCamera { k, r, c }
}

/// Three cameras 1500 mm from the origin, about 60–90° apart, principal distance ≈ 7700 px.
pub(crate) fn three_cameras() -> Vec<TrueCamera> {
    vec![
        look_at(0.1, 0.35, 0.05, 7700.0, 1500.0),
        look_at(1.7, 0.25, -0.1, 7650.0, 1500.0),
        look_at(3.3, 0.55, 0.2, 7750.0, 1500.0),
    ]
}

/// `n` points spread through the cube [−75, 75]³ mm: the 8 corners first, then uniform draws.
pub(crate) fn cube_rig(n: usize, seed: u64) -> Vec<Vector3<f64>> {
    let mut rng = rng(seed);
    let mut pts = Vec::with_capacity(n);
    for i in 0..8.min(n) {
        let s = |b: usize| if i & b != 0 { 75.0 } else { -75.0 };
        pts.push(Vector3::new(s(1), s(2), s(4)));
    }
    while pts.len() < n {
        pts.push(Vector3::new(
            rng.random_range(-75.0..75.0),
            rng.random_range(-75.0..75.0),
            rng.random_range(-75.0..75.0),
        ));
    }
    pts
}

/// Projects every point into every camera, adding N(0, σ²) px to each coordinate; `pts[cam][i]`.
pub(crate) fn clicks(
    dlts: &[Dlt],
    pts: &[Vector3<f64>],
    sigma_px: f64,
    seed: u64,
) -> Vec<Vec<Option<Vector2<f64>>>> {
    let mut rng = rng(seed);
    let noise = Normal::new(0.0, sigma_px.max(f64::MIN_POSITIVE)).unwrap();
    dlts.iter()
        .map(|d| {
            pts.iter()
                .map(|x| {
                    let p = d.project(x).unwrap();
                    if sigma_px == 0.0 {
                        Some(p)
                    } else {
                        Some(p + Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng)))
                    }
                })
                .collect()
        })
        .collect()
}

/// The real DLTdv7 recording in `../shared/data/dltdv7-cave-bats/` (beside the workspace; never
/// copied into the repository: it carries no licence).
pub(crate) const CAVE_BATS_DIR: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../shared/data/dltdv7-cave-bats"
);
/// File prefix of the cave-bats export.
pub(crate) const CAVE_BATS_PREFIX: &str = "DLTdv7_data_20180817-P000-15000";

/// The clicks of marker `m` of wing `wi` at frame `f` of a synthetic trial: its true
/// projection plus N(0, σ²) px per image coordinate in every camera that sees it
/// (`Trial::visible`), `None` in the others; the noise is drawn camera by camera, u then v.
pub(crate) fn noisy_marker_clicks(
    t: &crate::synth::Trial,
    (wi, f, m): (usize, usize, usize),
    noise: &Normal<f64>,
    rng: &mut ChaCha8Rng,
) -> Vec<Option<Vector2<f64>>> {
    let (nm, nc) = (t.wings[wi].markers.len(), t.cameras.len());
    (0..nc)
        .map(|c| {
            let k = (f * nm + m) * nc + c;
            let uv = t.projections[wi][k]?;
            t.visible[wi][k]
                .then(|| uv + Vector2::new(noise.sample(&mut *rng), noise.sample(&mut *rng)))
        })
        .collect()
}

/// Reads one cave-bats file, or says loudly why the test is skipped and returns `None`.
pub(crate) fn cave_bats(file: &str) -> Option<String> {
    let path = format!("{CAVE_BATS_DIR}/{file}");
    match std::fs::read_to_string(&path) {
        Ok(s) => Some(s),
        Err(e) => {
            eprintln!("SKIPPED: real-data test needs {path} ({e})");
            None
        }
    }
}
