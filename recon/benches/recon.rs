//! Throughput of the calls the digitizer makes on every click, and of a 40-point calibration.
//!
//! Scene: the rig — three cameras 1500 mm from the origin, principal distance 7700 px,
//! clicks of points in a 150 mm cube with 0.3 px Gaussian noise (seeded).
//! Run: `cargo bench -p nodus-recon --bench recon`.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::{Matrix3, Vector2, Vector3};
use nodus_recon::calibrate::{Solver, calibrate};
use nodus_recon::camera::Dlt;
use nodus_recon::triangulate::{Mode, triangulate_point};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

fn cameras() -> Vec<Dlt> {
    [(0.1f64, 0.35f64), (1.7, 0.25), (3.3, 0.55)]
        .iter()
        .map(|&(az, el)| {
            let dir = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            let z = -dir;
            let x = Vector3::z().cross(&z).normalize();
            let y = z.cross(&x);
            let r = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
            let k = Matrix3::new(7700.0, 0.0, 512.0, 0.0, 7700.0, 384.0, 0.0, 0.0, 1.0);
            Dlt::from_pinhole(&k, &r, &(dir * 1500.0))
        })
        .collect()
}

/// Cameras, points and clicks[cam][point].
type Scene = (Vec<Dlt>, Vec<Vector3<f64>>, Vec<Vec<Option<Vector2<f64>>>>);

fn scene(n: usize) -> Scene {
    let dlts = cameras();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let noise = Normal::new(0.0, 0.3).unwrap();
    let pts: Vec<Vector3<f64>> = (0..n)
        .map(|_| Vector3::from_fn(|_, _| rng.random_range(-75.0..75.0)))
        .collect();
    let clicks = dlts
        .iter()
        .map(|d| {
            pts.iter()
                .map(|x| {
                    Some(d.project(x).unwrap() + Vector2::from_fn(|_, _| noise.sample(&mut rng)))
                })
                .collect()
        })
        .collect();
    (dlts, pts, clicks)
}

fn bench_triangulate(c: &mut Criterion) {
    let (dlts, _, clicks) = scene(1000);
    let views: Vec<Vec<Option<Vector2<f64>>>> = (0..1000)
        .map(|i| clicks.iter().map(|cam| cam[i]).collect())
        .collect();
    let mut g = c.benchmark_group("triangulate_3_cameras");
    g.throughput(Throughput::Elements(views.len() as u64));
    for (name, mode) in [("dltdv", Mode::Dltdv), ("optimal", Mode::Optimal)] {
        g.bench_function(name, |b| {
            b.iter(|| {
                for v in &views {
                    black_box(triangulate_point(&dlts, v, mode).unwrap());
                }
            })
        });
    }
    g.finish();
}

fn bench_calibrate(c: &mut Criterion) {
    let (_, rig, clicks) = scene(40);
    let mut g = c.benchmark_group("calibrate_40_points_3_cameras");
    g.sample_size(20);
    for (name, solver) in [("normalized", Solver::Normalized), ("dltdv", Solver::Dltdv)] {
        g.bench_function(name, |b| {
            b.iter(|| black_box(calibrate(&rig, &clicks, solver).unwrap()))
        });
    }
    g.finish();
}

criterion_group!(benches, bench_triangulate, bench_calibrate);
criterion_main!(benches);
