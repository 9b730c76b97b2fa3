//! Accuracy scoring (issue 8, item 5): one wing view at 1024 × 1024 px, the synthetic
//! hindwing's deformable fit tessellated at level 3, scored against its true mask — the
//! whole `score_view` (project, rasterize, classify, projected/face-on area), classification
//! alone, and the Fig. 4 image.
//!
//! Run with `cargo bench -p nodus-recon --bench accuracy`; throughput is masks per second.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::Vector3;
use nodus_recon::accuracy::{self, classification_image, classify, project_mask, score_view};
use nodus_recon::fit::{FitModel, FitOptions};
use nodus_recon::synth::{self, SynthOptions, render::wing_mask};

fn bench(c: &mut Criterion) {
    let trial = synth::generate(&SynthOptions {
        seed: 1,
        frames: Some(12),
        operators: 0,
        ..SynthOptions::default()
    })
    .expect("valid options");
    let (wing, frame, camera) = (2, 6, 0);
    let model = FitModel::new(&trial.wings[wing].template, FitOptions::default()).expect("valid");
    let markers: Vec<Option<Vector3<f64>>> = trial.frames[frame].wings[wing]
        .markers
        .iter()
        .map(|&m| Some(m))
        .collect();
    let fit = model.fit(&markers).expect("fits");
    let tess = model.tessellator(3).expect("level 3");
    let (verts, tris) = accuracy::tessellate(&tess, &fit.control);
    let cam = &trial.cameras[camera];
    assert_eq!((cam.width, cam.height), (1024, 1024));
    let expert = wing_mask(cam, &trial.frames[frame].wings[wing]);
    let view: accuracy::ViewCamera = cam.dlt.into();
    let projected = project_mask(&view, &verts, &tris, cam.width, cam.height);

    let mut g = c.benchmark_group("accuracy");
    g.warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .sample_size(30)
        .throughput(Throughput::Elements(1));
    g.bench_function(
        format!(
            "score_view: 1024² mask, level-3 hindwing ({} triangles)",
            tris.len()
        ),
        |b| b.iter(|| score_view(black_box(&view), &verts, &tris, black_box(&expert))),
    );
    g.bench_function("classify: TP/FP/FN of two 1024² masks", |b| {
        b.iter(|| classify(black_box(&projected), black_box(&expert)))
    });
    g.bench_function("classification_image: 1024² RGB", |b| {
        b.iter(|| classification_image(black_box(&projected), black_box(&expert)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
