//! The per-frame fit (issue 5, item 9): one wing-frame (all markers of the synthetic
//! hindwing on the default layout, 22; 16 on `sparse`), the limit tessellation at levels 2/3/4, and a whole 4-wing × 1000-frame trial
//! (true synthetic markers, all visible; frames whose misfit exceeds the Huber threshold take
//! more than the 2 iterations of a clean frame).
//!
//! Run with `cargo bench -p nodus-recon --bench fit`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::Vector3;
use nodus_recon::fit::{Baseline, FitModel, FitOptions};
use nodus_recon::synth::{self, SynthOptions};

fn bench(c: &mut Criterion) {
    let trial = synth::generate(&SynthOptions {
        seed: 1,
        frames: Some(1000),
        operators: 0,
        ..SynthOptions::default()
    })
    .expect("valid options");
    let models: Vec<FitModel> = trial
        .wings
        .iter()
        .map(|w| FitModel::new(&w.template, FitOptions::default()).expect("valid template"))
        .collect();
    // markers[wing][frame]
    let markers: Vec<Vec<Vec<Option<Vector3<f64>>>>> = (0..4)
        .map(|wi| {
            trial
                .frames
                .iter()
                .map(|f| f.wings[wi].markers.iter().map(|&m| Some(m)).collect())
                .collect()
        })
        .collect();
    let (hind, frame) = (2, 10);
    let one = &markers[hind][frame];
    let mut missing = one.clone();
    missing[5] = None;
    missing[11] = None;
    let fit = models[hind].fit(one).expect("fits");
    let control: Vec<[f64; 3]> = fit.control.iter().map(|p| [p.x, p.y, p.z]).collect();

    let mut g = c.benchmark_group("fit");
    g.warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .sample_size(30);
    g.throughput(Throughput::Elements(1));
    g.bench_function("template: FitModel::new (hindwing)", |b| {
        b.iter(|| {
            FitModel::new(
                black_box(&trial.wings[hind].template),
                FitOptions::default(),
            )
        })
    });
    g.bench_function("frame: deformable fit, all markers", |b| {
        b.iter(|| models[hind].fit(black_box(one)).expect("fits"))
    });
    g.bench_function("frame: deformable fit, all but 2 markers", |b| {
        b.iter(|| models[hind].fit(black_box(&missing)).expect("fits"))
    });
    g.bench_function("frame: best-fit baseline", |b| {
        b.iter(|| models[hind].rigid(Baseline::BestFit, black_box(one)))
    });
    for level in [2, 3, 4] {
        let t = models[hind].tessellator(level).expect("tessellates");
        g.bench_function(format!("frame: tessellate level {level}"), |b| {
            b.iter(|| t.evaluate(black_box(&control)))
        });
    }
    g.throughput(Throughput::Elements(4000));
    g.bench_function("trial: 4 wings × 1000 frames", |b| {
        b.iter(|| {
            for (m, frames) in models.iter().zip(&markers) {
                for mk in frames {
                    black_box(m.fit(mk).expect("fits"));
                }
            }
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
