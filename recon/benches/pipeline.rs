//! Deformation metrics and the whole reconstruction pipeline (issue 6 item 7, issue 7 item 7).
//!
//! - `metrics: one wing-frame`: [`measure_wing_with`] (least-squares plane + 9 chord-wise + 9
//!   span-wise cuts) on a fitted hindwing at tessellation level 3, its [`MeshTopology`] built
//!   once as the pipeline does per wing (target ≥ 5,000 per second on one core); and
//!   [`measure_wing`], which builds the topology on every call.
//! - `pipeline: 4 wings × 200 frames`: [`pipeline::reconstruct`] of one operator's 0.7 px
//!   clicks (triangulate 64 points × 200 frames, gap-fill, fit + both baselines + tessellate +
//!   measure 800 wing-frames, stroke).
//!
//! Run with `cargo bench -p nodus-recon --bench pipeline`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::Vector3;
use nodus_recon::fit::{FitModel, FitOptions};
use nodus_recon::formats::{coefs, points};
use nodus_recon::measure::{
    BoundaryTags, MeshTopology, Stations, Surface, measure_wing, measure_wing_with,
};
use nodus_recon::pipeline::{self, NoProgress, PipelineInput, PipelineOptions, WingInput};
use nodus_recon::synth::bundle::digitization_path;
use nodus_recon::synth::{self, SynthOptions};

fn bench(c: &mut Criterion) {
    let bundle = synth::generate_bundle(&SynthOptions {
        seed: 1,
        frames: Some(200),
        operators: 1,
        ..SynthOptions::default()
    })
    .expect("valid options");
    let trial = &bundle.trial;

    // One wing-frame: the hindwing fitted to its true markers at frame 10.
    let hind = &trial.wings[2];
    let model = FitModel::new(&hind.template, FitOptions::default()).expect("valid template");
    let markers: Vec<Option<Vector3<f64>>> = trial.frames[10].wings[2]
        .markers
        .iter()
        .map(|&m| Some(m))
        .collect();
    let fit = model.fit(&markers).expect("fits");
    let control: Vec<[f64; 3]> = fit.control.iter().map(|p| [p.x, p.y, p.z]).collect();
    let tess = model
        .tessellator(3)
        .expect("tessellates")
        .evaluate(&control);
    let tags = BoundaryTags::carry(&tess.quads, control.len(), &hind.template.edge_tags)
        .expect("tags carry");
    let triangles = tess.triangles();
    let surface = Surface {
        positions: &tess.positions,
        triangles: &triangles,
        tags: &tags,
    };
    let marker = |name: &str| {
        let j = hind
            .template
            .markers
            .iter()
            .position(|m| m.name == name)
            .expect("marker");
        [fit.predicted[j].x, fit.predicted[j].y, fit.predicted[j].z]
    };
    let (root, tip) = (
        marker(&hind.template.root_marker),
        marker(&hind.template.tip_marker),
    );
    let stations = Stations::default();
    let topology = MeshTopology::new(&triangles);

    let mut g = c.benchmark_group("metrics");
    g.warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    g.throughput(Throughput::Elements(1));
    g.bench_function(
        format!(
            "one wing-frame: plane + 18 cuts, level 3 ({} triangles)",
            triangles.len()
        ),
        |b| {
            b.iter(|| {
                measure_wing_with(black_box(&surface), &topology, root, tip, &stations)
                    .expect("measures")
            })
        },
    );
    g.bench_function("one wing-frame, topology built per call", |b| {
        b.iter(|| measure_wing(black_box(&surface), root, tip, &stations).expect("measures"))
    });
    g.finish();

    // The whole pipeline on one operator's clicks.
    let dlts = coefs::parse_coefs(
        bundle
            .text("calibration/dlt_coefficients.csv")
            .expect("file"),
    )
    .expect("coefficients");
    let (xy, _) =
        points::parse_xypts(bundle.text(&digitization_path("op1")).expect("file")).expect("xypts");
    let wings: Vec<WingInput> = trial
        .wings
        .iter()
        .map(|w| WingInput {
            name: w.id.name().to_owned(),
            template: w.template.clone(),
        })
        .collect();
    let options = PipelineOptions::default();
    let input = PipelineInput {
        dlts: &dlts,
        profiles: None,
        points: &xy,
        wings: &wings,
        options: &options,
    };
    let mut g = c.benchmark_group("pipeline");
    g.warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(20))
        .sample_size(10);
    g.throughput(Throughput::Elements(800));
    g.bench_function("reconstruct: 4 wings × 200 frames, one operator", |b| {
        b.iter(|| pipeline::reconstruct(black_box(&input), &mut NoProgress).expect("runs"))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
