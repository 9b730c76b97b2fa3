//! Tests of the tracking module: dot centres against the renderer's truth, tracking of a
//! rendered synthetic trial.

use nalgebra::{Matrix3, Vector2, Vector3};
use rand::Rng;
use rand_distr::{Distribution, Normal};

use crate::camera::Dlt;
use crate::raster::Canvas;
use crate::synth::GrayImage;
use crate::synth::render::{BACKGROUND, WING_ALPHA, draw_dot_with};
use crate::testutil::rng;

/// Pixels per mm of the dot tests' camera (the synthetic rig's 5.12 px/mm).
const PX_PER_MM: f64 = 5.12;

/// A camera 1.5 m above the z = 0 plane looking down, 5.12 px/mm, principal point at
/// (`c`, `c`) px.
fn plane_camera(c: f64) -> Dlt {
    let f = PX_PER_MM * 1500.0;
    let k = Matrix3::new(f, 0.0, c, 0.0, f, c, 0.0, 0.0, 1.0);
    Dlt::from_pinhole(&k, &Matrix3::identity(), &Vector3::new(0.0, 0.0, -1500.0))
}

/// The 8-bit quantization of a canvas, as frames are stored.
fn gray8(c: &Canvas) -> GrayImage {
    GrayImage {
        width: c.width(),
        height: c.height(),
        pixels: c.to_gray8(),
    }
}

/// Adds N(0, σ²) to every pixel.
fn add_noise(c: &mut Canvas, sigma: f32, r: &mut impl Rng) {
    let n = Normal::new(0.0f32, sigma).unwrap();
    c.map_pixels(|_, _, v| v + n.sample(r));
}

fn rms(errors: &[f64]) -> f64 {
    (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt()
}

/// "median m, 95th p, max x" of errors, px.
fn quantiles(errors: &[f64]) -> String {
    let mut e = errors.to_vec();
    e.sort_by(f64::total_cmp);
    let q = |f: f64| e[((e.len() - 1) as f64 * f) as usize];
    format!(
        "median {:.3}, 95th {:.3}, max {:.3} px",
        q(0.5),
        q(0.95),
        q(1.0)
    )
}

mod dot {
    use super::*;
    use crate::track::{DotError, DotOptions, find_dot};

    /// Where the membrane lies in a dot scene.
    #[derive(Clone, Copy, Debug)]
    enum Ground {
        /// Plain background.
        Plain,
        /// All membrane.
        Membrane,
        /// A membrane edge (x < edge) `offset` px from the dot.
        Edge { offset: f64 },
    }

    /// A 48 × 48 scene with one dot of `diameter_px` and opacity `alpha` at `p` px, on
    /// `ground`; returns the canvas.
    fn scene(p: Vector2<f64>, diameter_px: f64, alpha: f32, ground: Ground) -> Canvas {
        let dlt = plane_camera(0.0);
        let mut c = Canvas::new(48, 48, BACKGROUND);
        let edge = match ground {
            Ground::Plain => -1.0,
            Ground::Membrane => 1e9,
            Ground::Edge { offset } => p.x + offset,
        };
        for y in 0..48 {
            for x in 0..48 {
                if (x as f64) < edge {
                    c.attenuate_pixel(x, y, WING_ALPHA, 1.0);
                }
            }
        }
        let x = Vector3::new(p.x / PX_PER_MM, p.y / PX_PER_MM, 0.0);
        let tangents = [Vector3::x(), Vector3::y()];
        draw_dot_with(
            &mut c,
            &dlt,
            &x,
            &tangents,
            0.5 * diameter_px / PX_PER_MM,
            alpha,
        );
        c
    }

    /// The errors (px) of `find_dot` from a guess 1.5 px off over a sweep of dot sizes
    /// (1.2–5 px), opacities (0.3–0.9), grounds and random sub-pixel positions; `noise`: σ
    /// added before quantization. Returns (errors, refusals).
    fn sweep(noise: f32, seed: u64, opts: &DotOptions) -> (Vec<f64>, usize) {
        let mut r = rng(seed);
        let mut errors = Vec::new();
        let mut refused = 0;
        for &d in &[1.2, 2.0, 2.6, 3.5, 5.0] {
            for &alpha in &[0.3f32, 0.6, 0.9] {
                for ground in [
                    Ground::Plain,
                    Ground::Membrane,
                    Ground::Edge { offset: 5.0 },
                    Ground::Edge { offset: -6.0 },
                ] {
                    for _ in 0..6 {
                        let p =
                            Vector2::new(r.random_range(20.0..28.0), r.random_range(20.0..28.0));
                        let mut c = scene(p, d, alpha, ground);
                        if noise > 0.0 {
                            add_noise(&mut c, noise, &mut r);
                        }
                        let a = r.random_range(0.0..std::f64::consts::TAU);
                        let guess = p + 1.5 * Vector2::new(a.cos(), a.sin());
                        match find_dot(&gray8(&c), guess, 3.0, opts) {
                            Ok(dot) => errors.push((dot.centre_px - p).norm()),
                            Err(e) => {
                                refused += 1;
                                assert!(
                                    noise > 0.0,
                                    "refused a clean dot {d} px α {alpha} {ground:?}: {e}"
                                );
                            }
                        }
                    }
                }
            }
        }
        (errors, refused)
    }

    /// Noise-free dots: every one found, RMS ≤ 0.15 px (issue 22's target), for two seeds.
    #[test]
    fn noise_free_dots_are_centred_to_a_tenth_of_a_pixel() {
        for seed in [1, 2] {
            let (e, refused) = sweep(0.0, seed, &DotOptions::default());
            assert_eq!(refused, 0);
            let rms = rms(&e);
            eprintln!("noise-free dots, seed {seed}: RMS {rms:.3} px");
            assert!(rms < 0.15, "seed {seed}: RMS {rms:.3} px");
        }
    }

    /// The Gaussian fit is no worse than the centroid on noise-free dots.
    #[test]
    fn gaussian_fit_keeps_noise_free_accuracy() {
        let opts = DotOptions {
            gaussian_fit: true,
            ..DotOptions::default()
        };
        let (e, refused) = sweep(0.0, 3, &opts);
        assert_eq!(refused, 0);
        let rms = rms(&e);
        eprintln!("noise-free dots, Gaussian fit: RMS {rms:.3} px");
        assert!(rms < 0.15, "RMS {rms:.3} px");
    }

    /// With σ = 0.02 sensor noise (5 grey levels): RMS ≤ 0.3 px over the dots found, and
    /// only faint dots refused.
    #[test]
    fn noisy_dots_are_centred_to_a_third_of_a_pixel() {
        for seed in [4, 5] {
            let (e, refused) = sweep(0.02, seed, &DotOptions::default());
            let rms = rms(&e);
            eprintln!("noisy dots, seed {seed}: RMS {rms:.3} px, {refused} refused");
            assert!(rms < 0.3, "seed {seed}: RMS {rms:.3} px");
            assert!(refused * 10 < e.len(), "seed {seed}: {refused} refused");
        }
    }

    /// Nothing but background and a membrane edge: no dot.
    #[test]
    fn an_edge_alone_is_no_dot() {
        let mut c = scene(
            Vector2::new(24.0, 24.0),
            3.0,
            0.0,
            Ground::Edge { offset: 2.0 },
        );
        add_noise(&mut c, 0.02, &mut rng(7));
        assert_eq!(
            find_dot(
                &gray8(&c),
                Vector2::new(24.0, 24.0),
                5.0,
                &DotOptions::default()
            ),
            Err(DotError::NoDot)
        );
    }

    /// Two like dots 7 px apart in the search disc: refused as ambiguous; one of them
    /// searched with a small radius: found, not pulled toward the other.
    #[test]
    fn two_dots_compete() {
        let dlt = plane_camera(0.0);
        let mut c = Canvas::new(48, 48, BACKGROUND);
        for x in [21.0, 28.0] {
            let p = Vector3::new(x / PX_PER_MM, 24.0 / PX_PER_MM, 0.0);
            draw_dot_with(&mut c, &dlt, &p, &[Vector3::x(), Vector3::y()], 0.25, 0.9);
        }
        let img = gray8(&c);
        let opts = DotOptions::default();
        assert!(matches!(
            find_dot(&img, Vector2::new(24.5, 24.0), 6.0, &opts),
            Err(DotError::Ambiguous { .. })
        ));
        let one = find_dot(&img, Vector2::new(21.5, 24.0), 2.0, &opts).unwrap();
        assert!(
            (one.centre_px - Vector2::new(21.0, 24.0)).norm() < 0.15,
            "{one:?}"
        );
    }

    /// A guess off the image is refused; one at its border is searched.
    #[test]
    fn outside_the_image() {
        let c = scene(Vector2::new(2.0, 24.0), 3.0, 0.9, Ground::Plain);
        let opts = DotOptions::default();
        assert_eq!(
            find_dot(&gray8(&c), Vector2::new(-20.0, 24.0), 5.0, &opts),
            Err(DotError::OutsideImage)
        );
        let d = find_dot(&gray8(&c), Vector2::new(1.0, 24.0), 3.0, &opts).unwrap();
        assert!((d.centre_px - Vector2::new(2.0, 24.0)).norm() < 0.2);
    }
}

/// Dot centres on rendered synthetic frames against the renderer's truth (issue 22 item 8).
mod rendered_dots {
    use super::*;
    use crate::synth::render::{Layers, RenderOptions, render_frame_with};
    use crate::synth::{SynthOptions, Trial, generate};
    use crate::track::{DotOptions, find_dot};

    /// A 6-frame trial without operators.
    fn trial(seed: u64) -> Trial {
        generate(&SynthOptions {
            seed,
            frames: Some(6),
            operators: 0,
            ..SynthOptions::default()
        })
        .unwrap()
    }

    /// `find_dot` from the true projection plus N(0, 0.5²) px click noise, radius 2.5 px, on
    /// every view an operator sees whose dot has no other dot within 8 px, frames 1 and 4 of
    /// each camera. Returns (errors px, refused).
    fn measure(tr: &Trial, opts: &RenderOptions, seed: u64) -> (Vec<f64>, usize) {
        let mut r = rng(seed);
        let click = Normal::new(0.0, 0.5).unwrap();
        let (mut errors, mut refused) = (Vec::new(), 0);
        for f in [1, 4] {
            for (ci, cam) in tr.cameras.iter().enumerate() {
                let c = render_frame_with(tr, ci, f, Layers::ALL, opts);
                let img = gray8(&c);
                let fr = &tr.frames[f];
                let all: Vec<Vector2<f64>> = fr
                    .wings
                    .iter()
                    .flat_map(|w| w.markers.iter().filter_map(|x| cam.dlt.project(x)))
                    .collect();
                for (wi, w) in fr.wings.iter().enumerate() {
                    let nm = w.markers.len();
                    for (m, x) in w.markers.iter().enumerate() {
                        if !tr.visible[wi][(f * nm + m) * tr.cameras.len() + ci] {
                            continue;
                        }
                        let p = cam.dlt.project(x).unwrap();
                        if all
                            .iter()
                            .any(|q| (q - p).norm() > 1e-9 && (q - p).norm() < 8.0)
                        {
                            continue;
                        }
                        let guess = p + Vector2::new(click.sample(&mut r), click.sample(&mut r));
                        match find_dot(&img, guess, 2.5, &DotOptions::default()) {
                            Ok(d) => errors.push((d.centre_px - p).norm()),
                            Err(_) => refused += 1,
                        }
                    }
                }
            }
        }
        (errors, refused)
    }

    /// Splits errors into the dot's own (< 1 px) and blunders (another dark structure, a
    /// body or wing outline crossing the dot, taken for it); prints and returns
    /// (RMS of the dot's own px, blunder fraction).
    fn split(what: &str, e: &[f64], refused: usize) -> (f64, f64) {
        let own: Vec<f64> = e.iter().copied().filter(|&x| x < 1.0).collect();
        let blunders = (e.len() - own.len()) as f64 / e.len() as f64;
        let r = rms(&own);
        eprintln!(
            "{what}: {} found, {refused} refused; RMS {:.3} px over all, {r:.3} px over the {} \
             within 1 px ({}); {:.1} % blunders",
            e.len(),
            rms(e),
            own.len(),
            quantiles(e),
            100.0 * blunders
        );
        (r, blunders)
    }

    /// Noise-free renders (default image options): RMS ≤ 0.15 px on the dots found, ≤ 8 %
    /// blunders, ≤ 2 % refused.
    #[test]
    fn noise_free_frames() {
        let tr = trial(11);
        let (e, refused) = measure(&tr, &RenderOptions::default(), 1);
        assert!(e.len() > 100);
        let (r, blunders) = split("noise-free rendered dots", &e, refused);
        assert!(r < 0.15, "RMS {r:.3} px");
        assert!(blunders < 0.08, "{blunders:.3} blunders");
        assert!(refused * 50 < e.len(), "{refused} refused");
    }

    /// With noise, motion blur, uneven light and other dot sizes and contrasts (two recipes,
    /// two trials). Issue 22's target, 0.3 px RMS, is **not met** on the first recipe
    /// (measured 0.46 px over the dots found within 1 px, 9.5 % blunders; module docs of
    /// `dot`), so this guards the measured level: RMS < 0.6 px, < 12 % blunders, ≤ 10 %
    /// refused.
    #[test]
    fn noisy_blurred_frames() {
        let recipes = [
            (
                12,
                RenderOptions {
                    noise_sigma: 0.02,
                    noise_seed: 3,
                    shutter_s: 1e-4,
                    vignetting: 0.3,
                    ..RenderOptions::default()
                },
            ),
            (
                13,
                RenderOptions {
                    noise_sigma: 0.015,
                    noise_seed: 4,
                    shutter_s: 1.5e-4,
                    dot_diameter_mm: 0.8,
                    dot_alpha: 0.6,
                    illumination_gradient: 0.4,
                    ..RenderOptions::default()
                },
            ),
        ];
        for (seed, opts) in recipes {
            let tr = trial(seed);
            let (e, refused) = measure(&tr, &opts, seed);
            let (r, blunders) = split(&format!("trial {seed}, noisy blurred dots"), &e, refused);
            assert!(r < 0.6, "trial {seed}: RMS {r:.3} px");
            assert!(blunders < 0.12, "trial {seed}: {blunders:.3} blunders");
            assert!(refused * 10 < e.len(), "trial {seed}: {refused} refused");
        }
    }
}

/// Tracking a rendered trial from one seed per marker (issue 22 items 2, 7, 8).
mod follow {
    use std::collections::HashMap;

    use super::*;
    use crate::synth::render::{Layers, RenderOptions, render_frame_with};
    use crate::synth::{SynthOptions, Trial, generate};
    use crate::track::{
        Direction, FrameSource, PointTable, Provenance, TrackOptions, View, track_with_stats,
    };

    /// Renders (once) and serves a trial's frames with image options.
    struct Renders<'a> {
        trial: &'a Trial,
        opts: RenderOptions,
        cache: HashMap<(usize, usize), GrayImage>,
    }

    impl FrameSource for Renders<'_> {
        type Image = GrayImage;
        fn image(&mut self, camera: usize, frame: usize) -> Option<GrayImage> {
            let (t, o) = (self.trial, self.opts);
            Some(
                self.cache
                    .entry((camera, frame))
                    .or_insert_with(|| gray8(&render_frame_with(t, camera, frame, Layers::ALL, &o)))
                    .clone(),
            )
        }
    }

    /// The figures of one tracked trial.
    #[derive(Debug, Default)]
    struct Report {
        /// Views an operator can see (truth `visible`).
        visible: usize,
        /// Seed clicks.
        seeds: usize,
        /// Tracked views on visible views.
        tracked: usize,
        within_half_px: usize,
        beyond_2px: usize,
        beyond_2px_flagged: usize,
        low_confidence: usize,
        /// Tracked views the truth calls hidden (behind a wing: the dot shows through).
        tracked_hidden: usize,
        tracked_hidden_beyond_2px: usize,
        /// Visible views neither seeded nor tracked.
        empty: usize,
    }

    impl Report {
        fn clicks_needed(&self) -> usize {
            self.seeds + self.empty + self.beyond_2px + self.tracked_hidden_beyond_2px
        }
        fn print(&self, what: &str) {
            let v = self.visible as f64;
            eprintln!(
                "{what}: {} visible views, {} seeds; tracked {} ({:.1} %); within 0.5 px {:.1} % of \
                 visible; > 2 px {} ({:.2} %, {} flagged); low-confidence {}; tracked hidden {} \
                 ({} > 2 px); empty {}; clicks {} vs {} ({:.1}× fewer)",
                self.visible,
                self.seeds,
                self.tracked,
                100.0 * self.tracked as f64 / v,
                100.0 * self.within_half_px as f64 / v,
                self.beyond_2px,
                100.0 * self.beyond_2px as f64 / v,
                self.beyond_2px_flagged,
                self.low_confidence,
                self.tracked_hidden,
                self.tracked_hidden_beyond_2px,
                self.empty,
                self.clicks_needed(),
                self.visible,
                v / self.clicks_needed() as f64
            );
        }
    }

    /// Seeds each marker once, in the first frame where ≥ 2 cameras see it (each visible
    /// camera clicked, N(0, 0.5²) px per axis), tracks both ways and scores every view
    /// against the true projection.
    fn run(seed: u64, frames: usize, render: RenderOptions) -> Report {
        let trial = generate(&SynthOptions {
            seed,
            frames: Some(frames),
            operators: 0,
            ..SynthOptions::default()
        })
        .unwrap();
        let nc = trial.cameras.len();
        let dlts: Vec<Dlt> = trial.cameras.iter().map(|c| c.dlt).collect();
        let mut wings = Vec::new();
        let mut owner = Vec::new();
        for (wi, w) in trial.wings.iter().enumerate() {
            let first = owner.len();
            wings.push((first..first + w.markers.len()).collect::<Vec<_>>());
            owner.extend((0..w.markers.len()).map(|k| (wi, k)));
        }
        let nm = owner.len();
        let visible = |f: usize, m: usize, c: usize| {
            let (wi, k) = owner[m];
            trial.visible[wi][(f * trial.wings[wi].markers.len() + k) * nc + c]
        };
        let truth = |f: usize, m: usize, c: usize| {
            let (wi, k) = owner[m];
            trial.cameras[c]
                .dlt
                .project(&trial.frames[f].wings[wi].markers[k])
                .unwrap()
        };
        let mut r = rng(seed + 1000);
        let click = Normal::new(0.0, 0.5).unwrap();
        let mut seeds = PointTable::new(frames, nm, nc);
        let mut report = Report::default();
        for m in 0..nm {
            let Some(f) = (0..frames).find(|&f| (0..nc).filter(|&c| visible(f, m, c)).count() >= 2)
            else {
                continue;
            };
            for c in (0..nc).filter(|&c| visible(f, m, c)) {
                let uv = truth(f, m, c) + Vector2::new(click.sample(&mut r), click.sample(&mut r));
                seeds.set(
                    f,
                    m,
                    c,
                    Some(View {
                        uv_px: uv,
                        provenance: Provenance::Seeded,
                        confidence: 1.0,
                    }),
                );
                report.seeds += 1;
            }
        }
        let mut source = Renders {
            trial: &trial,
            opts: render,
            cache: HashMap::new(),
        };
        let opts = TrackOptions::default();
        let (out, stats) =
            track_with_stats(&dlts, &wings, &seeds, &mut source, Direction::Both, &opts);
        eprintln!("seed {seed}, {frames} frames: searches {stats:?}");
        for f in 0..frames {
            for m in 0..nm {
                for c in 0..nc {
                    let vis = visible(f, m, c);
                    report.visible += usize::from(vis);
                    match out.get(f, m, c) {
                        Some(v) if v.provenance == Provenance::Tracked => {
                            let e = (v.uv_px - truth(f, m, c)).norm();
                            let low = v.confidence < opts.low_confidence;
                            if vis {
                                report.tracked += 1;
                                report.within_half_px += usize::from(e <= 0.5);
                                report.beyond_2px += usize::from(e > 2.0);
                                report.beyond_2px_flagged += usize::from(e > 2.0 && low);
                                report.low_confidence += usize::from(low);
                            } else {
                                report.tracked_hidden += 1;
                                report.tracked_hidden_beyond_2px += usize::from(e > 2.0);
                            }
                        }
                        Some(_) => {}
                        None => report.empty += usize::from(vis),
                    }
                }
            }
        }
        report
    }

    /// The tracking recipe: σ = 0.02 sensor noise, a 0.1 ms shutter (the tip dots smear by
    /// up to ~3.5 px), 20 % vignetting.
    fn recipe(seed: u64) -> RenderOptions {
        RenderOptions {
            noise_sigma: 0.02,
            noise_seed: seed,
            shutter_s: 1e-4,
            vignetting: 0.2,
            ..RenderOptions::default()
        }
    }

    /// 12 frames of one trial (cheap enough for CI). A regression guard, far below issue 22's
    /// targets (module docs of `follow`: the tracker loses the wings after a few frames):
    /// ≥ 5 % of the visible views tracked within 0.5 px, ≤ 2 % placed > 2 px off.
    #[test]
    fn short_trial() {
        let rep = run(21, 12, recipe(21));
        rep.print("seed 21, 12 frames");
        assert!(
            rep.within_half_px as f64 >= 0.05 * rep.visible as f64,
            "{rep:?}"
        );
        assert!(
            rep.beyond_2px as f64 <= 0.02 * rep.visible as f64,
            "{rep:?}"
        );
    }

    /// The same 12 frames rendered without noise, blur or uneven light (for comparison:
    /// `cargo test -p nodus-recon --lib track::tests::follow::short_trial_clean -- --ignored
    /// --nocapture`).
    #[test]
    #[ignore]
    fn short_trial_clean() {
        let rep = run(21, 12, RenderOptions::default());
        rep.print("seed 21, 12 frames, clean");
    }

    /// The measurement: whole 48-frame trials, three seeds (264 s in the dev profile;
    /// figures in the module docs of `follow`): `cargo test -p nodus-recon --release --lib track::tests::follow::whole_trials --
    /// --ignored --nocapture`.
    #[test]
    #[ignore]
    fn whole_trials() {
        for seed in [31, 32, 33] {
            let rep = run(seed, 48, recipe(seed));
            rep.print(&format!("seed {seed}, 48 frames"));
        }
    }
}
