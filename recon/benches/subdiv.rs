//! Catmull-Clark on a 16-marker wing cage (4 × 4 control vertices, 9 quads, edge-and-corner):
//! the per-template work (refinement to level 3 with stencils, limit stencils) and the
//! per-frame work (applying them to new control points).
//!
//! Run with `cargo bench -p nodus-recon --bench subdiv`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use nodus_recon::subdiv::{BoundaryMode, Level, Refiner, Tags, Tessellator};

/// A tapered, cambered 4 × 4 cage in mm: x root → tip (40 mm), y leading → trailing edge.
fn wing_cage() -> (Vec<[f64; 3]>, Vec<[usize; 4]>) {
    let mut points = Vec::new();
    for j in 0..4 {
        for i in 0..4 {
            let x = 40.0 * i as f64 / 3.0;
            let chord = 12.0 - 0.1 * x;
            let y = chord * j as f64 / 3.0;
            let z = 0.4 * (j as f64) * (3.0 - j as f64) + 0.02 * x;
            points.push([x, y, z]);
        }
    }
    let mut faces = Vec::new();
    for j in 0..3 {
        for i in 0..3 {
            let v = 4 * j + i;
            faces.push([v, v + 1, v + 5, v + 4]);
        }
    }
    (points, faces)
}

fn bench(c: &mut Criterion) {
    let (points, faces) = wing_cage();
    let tags = Tags::with_boundary(BoundaryMode::EdgeAndCorner);
    let control = Level::new(points.len(), &faces, &tags).unwrap();
    let refiner = Refiner::new(control.clone(), 3);
    let markers = refiner.control_limit_stencils().unwrap();
    let tessellator = Tessellator::new(&refiner, 3).unwrap();

    let mut g = c.benchmark_group("wing16");
    g.warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .sample_size(30);
    g.bench_function("template: refine to level 3 (topology + stencils)", |b| {
        b.iter(|| Refiner::new(black_box(control.clone()), 3))
    });
    g.bench_function("template: limit stencils of level 3", |b| {
        b.iter(|| black_box(&refiner).limit_stencils(3).unwrap())
    });
    g.bench_function("frame: level-3 points from control points", |b| {
        b.iter(|| black_box(&refiner).refine(black_box(&points), 3))
    });
    g.bench_function("frame: limit points of the 16 control vertices", |b| {
        b.iter(|| black_box(&markers).positions(black_box(&points)))
    });
    g.bench_function("frame: level-3 limit tessellation with normals", |b| {
        b.iter(|| black_box(&tessellator).evaluate(black_box(&points)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
