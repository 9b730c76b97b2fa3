//! The mesosurface (issue 10): displacing one frame of the synthetic forewing (levels 3 and
//! 4), the ridge filters on a 512 × 256 px top-down image (σ = 1, 2, 3 px), the venation
//! texture (1024 × 256 texels) and the 960 × 720 px picture of one displaced, textured wing.
//!
//! Run with `cargo bench -p nodus-recon --bench meso`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use nodus_recon::meso::render::{SceneMesh, View, render};
use nodus_recon::meso::{
    FrangiParams, HeightMap, ImageToWing, ProceduralProfile, RestUv, RidgeImage, VenationStyle,
    displace, frangi, sato, venation_texture, vertex_heights,
};
use nodus_recon::synth::planform::Planform;

fn bench(c: &mut Criterion) {
    let p = Planform::forewing();
    let t = p
        .template("fw", &p.markers(|k| format!("pt{}", k + 1)))
        .expect("the synthetic forewing");
    let map = HeightMap::Procedural(ProceduralProfile::default());
    let mut g = c.benchmark_group("meso");
    g.warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .sample_size(20);
    for level in [3, 4] {
        let (uv, tess) = RestUv::new(&t, level).expect("rest UVs");
        let heights = vertex_heights(&uv, &map);
        // A bent frame: z += 0.01 x².
        let control: Vec<[f64; 3]> = t
            .vertices
            .iter()
            .map(|v| [v[0], v[1], 0.01 * v[0] * v[0]])
            .collect();
        g.bench_function(
            format!(
                "displace one frame, level {level} ({} vertices)",
                uv.uv.len()
            ),
            |b| b.iter(|| displace(&tess.evaluate(black_box(&control)), &uv, &heights)),
        );
    }
    // A top-down image: bright membrane, dark span-wise veins every 40 rows.
    let (w, h) = (512usize, 256usize);
    let data: Vec<f64> = (0..w * h)
        .map(|i| {
            let r = (i / w) as f64;
            let d = (r % 40.0) - 20.0;
            0.9 - 0.6 * (-(d * d) / 8.0).exp()
        })
        .collect();
    let image = RidgeImage::new(w, h, data).expect("an image");
    let sigmas = [1.0, 2.0, 3.0];
    g.bench_function("sato 512×256, σ = 1, 2, 3", |b| {
        b.iter(|| sato(black_box(&image), &sigmas))
    });
    g.bench_function("frangi 512×256, σ = 1, 2, 3", |b| {
        b.iter(|| frangi(black_box(&image), &sigmas, &FrangiParams::default()))
    });
    let (uv, tess) = RestUv::new(&t, 4).expect("rest UVs");
    let place = ImageToWing {
        mm_per_px: 36.0 / 500.0,
        origin_px: [6.0, 6.0],
    };
    let style = VenationStyle::default();
    g.bench_function("venation texture 1024×256 from 512×256", |b| {
        b.iter(|| venation_texture(black_box(&image), &place, &uv.chord, [1024, 256], &style))
    });
    let texture =
        venation_texture(&image, &place, &uv.chord, [1024, 256], &style).expect("a texture");
    let mesh =
        displace(&tess.evaluate(&t.vertices), &uv, &vertex_heights(&uv, &map)).expect("displaced");
    let view = View::oblique([0.0, 0.0, 1.0], [960, 720]);
    g.bench_function("render 960×720, level-4 forewing, textured", |b| {
        b.iter(|| {
            render(
                &[SceneMesh {
                    mesh: black_box(&mesh),
                    texture: Some(&texture),
                }],
                &view,
            )
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
