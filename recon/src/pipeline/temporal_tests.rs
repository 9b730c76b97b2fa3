//! The temporal prior measured against the synthetic truth ([`crate::fit::temporal`]): layouts
//! × click noise × seeds, each reconstructed with the frames independent and coupled.

use super::tests::{inputs, operator_trial as trial, run_points};
use super::uncertainty::tests::coverage;
use super::*;
use crate::measure::{Direction, MeasureError, WingMetrics};
use crate::synth::{self, MarkerLayout};

type Truth = Vec<Vec<Result<WingMetrics, MeasureError>>>;

/// RMS error of chord-wise twist (°), chord-wise camber ratio and span-wise camber ratio over
/// the frames `keep` admits.
fn errors(rec: &Reconstruction, truth: &Truth, keep: &dyn Fn(usize, usize) -> bool) -> [f64; 3] {
    let mut s = [(0.0, 0usize); 3];
    for (wi, (w, tw)) in rec.wings.iter().zip(truth).enumerate() {
        for (fi, (f, tf)) in w.frames.iter().zip(tw).enumerate() {
            let (Some(m), Ok(t)) = (&f.metrics, tf) else {
                continue;
            };
            if !keep(wi, fi) {
                continue;
            }
            for (c, tc) in m.chordwise.iter().zip(&t.chordwise) {
                if let (Ok(c), Ok(tc)) = (&c.result, &tc.result) {
                    s[0].0 += (c.twist_deg - tc.twist_deg).powi(2);
                    s[0].1 += 1;
                    s[1].0 += (c.camber_ratio - tc.camber_ratio).powi(2);
                    s[1].1 += 1;
                }
            }
            for (c, tc) in m.spanwise.iter().zip(&t.spanwise) {
                if let (Ok(c), Ok(tc)) = (&c.result, &tc.result) {
                    s[2].0 += (c.camber_ratio - tc.camber_ratio).powi(2);
                    s[2].1 += 1;
                }
            }
        }
    }
    s.map(|(e, n)| (e / n.max(1) as f64).sqrt())
}

/// Frames within one frame of a reversal of the wing's analysed stroke.
fn near_reversal(w: &WingReconstruction, f: usize) -> bool {
    match &w.stroke {
        StrokeOutcome::Analysed { start, stroke } => stroke
            .reversals
            .iter()
            .any(|r| (r.time_frames + *start as f64 - f as f64).abs() <= 1.0),
        StrokeOutcome::NotAnalysed { .. } => false,
    }
}

/// The measurement behind the temporal prior's default (off): per layout, noise and seed
/// (2 wing-beats, 48 frames, one operator, no bias or gross errors), the RMS errors with
/// independent and coupled frames, at all frames and within one frame of a reversal, the
/// chord-wise coverage of ±1 s.d., and the chosen μ. Recorded (off → on):
///
/// | layout, σ, seed | chord twist ° | chord camber | span camber | twist at reversals ° | twist / camber coverage |
/// |---|---|---|---|---|---|
/// | default 0.35 11 | 2.18 → 1.66 | 0.0258 → 0.0274 | 0.0121 → 0.0115 | 2.24 → 1.12 | 0.49/0.16 → 0.35/0.09 |
/// | default 0.35 12 | 2.07 → 1.70 | 0.0259 → 0.0270 | 0.0109 → 0.0112 | 1.57 → 1.31 | 0.46/0.15 → 0.36/0.11 |
/// | default 0.7 11 | 2.35 → 2.20 | 0.0289 → 0.0295 | 0.0115 → 0.0103 | 2.12 → 1.56 | 0.40/0.07 → 0.20/0.05 |
/// | default 0.7 12 | 2.28 → 2.25 | 0.0291 → 0.0295 | 0.0103 → 0.0100 | 1.73 → 1.81 | 0.41/0.09 → 0.22/0.07 |
/// | sparse 0.35 11 | 2.02 → 1.87 | 0.0271 → 0.0285 | 0.0153 → 0.0114 | 2.33 → 1.25 | 0.47/0.14 → 0.35/0.09 |
/// | sparse 0.35 12 | 2.05 → 2.24 | 0.0266 → 0.0284 | 0.0117 → 0.0116 | 2.00 → 2.61 | 0.46/0.20 → 0.33/0.15 |
/// | sparse 0.7 11 | 2.40 → 2.56 | 0.0297 → 0.0301 | 0.0131 → 0.0099 | 2.05 → 1.90 | 0.36/0.07 → 0.20/0.05 |
/// | sparse 0.7 12 | 2.59 → 2.72 | 0.0297 → 0.0301 | 0.0106 → 0.0103 | 2.13 → 2.27 | 0.29/0.06 → 0.16/0.04 |
/// | dense 0.35 11 | 2.06 → 1.58 | 0.0241 → 0.0251 | 0.0127 → 0.0113 | 1.89 → 1.01 | 0.52/0.22 → 0.36/0.13 |
/// | dense 0.35 12 | 2.03 → 1.38 | 0.0233 → 0.0244 | 0.0116 → 0.0114 | 1.43 → 1.22 | 0.52/0.22 → 0.36/0.12 |
/// | dense 0.7 11 | 2.13 → 2.04 | 0.0286 → 0.0290 | 0.0123 → 0.0103 | 1.92 → 1.44 | 0.45/0.08 → 0.26/0.07 |
/// | dense 0.7 12 | 2.19 → 2.11 | 0.0285 → 0.0290 | 0.0113 → 0.0103 | 1.63 → 1.81 | 0.37/0.07 → 0.19/0.06 |
///
/// Twist improves in 9 of 12 (by 18–32 % at 0.35 px on the default and dense layouts), the
/// span-wise camber in 11, the chord-wise camber is 1–7 % worse in all 12, the twist at
/// reversals is worse in 4, and the coverage falls in every case: the coupled posterior is
/// narrower while the dominant errors (chord-wise camber low where it peaks between markers;
/// frames with many hidden markers) are systematic, which no noise model sees. Hence off by
/// default. `errors_by_observed_markers` shows where the twist gain comes from: frames with
/// fewer than 12 observed markers (3.5° → 2.6–2.9°); with 16+ observed, 1.10° → 0.95°.
#[test]
#[ignore = "measurement (minutes): temporal prior off / on on 3 layouts × 2 noise levels × 2 seeds"]
fn temporal_prior_on_every_layout() {
    for layout in [
        MarkerLayout::Default,
        MarkerLayout::Sparse,
        MarkerLayout::Dense,
    ] {
        for sigma in [0.35, 0.7] {
            for seed in [11, 12] {
                let (b, xy) = trial(layout, sigma, seed, 2.0);
                let inp = inputs(&b);
                for temporal in [false, true] {
                    let mut options = PipelineOptions::default();
                    options.fit.temporal = temporal;
                    let t0 = std::time::Instant::now();
                    let rec = run_points(&inp, &xy, &options).unwrap();
                    let secs = t0.elapsed().as_secs_f64();
                    let truth = synth::truth::true_metrics(&b.trial, &rec.options.stations);
                    let all = errors(&rec, &truth, &|_, _| true);
                    let rev = errors(&rec, &truth, &|w, f| near_reversal(&rec.wings[w], f));
                    let chord = coverage(&rec, &truth, Direction::Chordwise);
                    let mus: Vec<String> = rec
                        .wings
                        .iter()
                        .map(|w| {
                            w.temporal
                                .as_ref()
                                .map_or("-".into(), |t| format!("{:.3}", t.mu))
                        })
                        .collect();
                    eprintln!(
                        "{layout:?} σ {sigma} seed {seed} temporal {temporal}: twist {:.2}° camber {:.4} span {:.4} | reversal {:.2}° {:.4} {:.4} | cover t {:.2} c {:.2} | μ {mus:?} | {secs:.1} s",
                        all[0], all[1], all[2], rev[0], rev[1], rev[2], chord.twist, chord.camber
                    );
                }
            }
        }
    }
}

/// Diagnostic: chord-wise camber and twist RMS error by the number of observed markers of the
/// frame, with the frames independent and coupled.
#[test]
#[ignore = "diagnostic"]
fn errors_by_observed_markers() {
    let (b, xy) = trial(MarkerLayout::Default, 0.35, 11, 2.0);
    let inp = inputs(&b);
    for temporal in [false, true] {
        let mut options = PipelineOptions::default();
        options.fit.temporal = temporal;
        let rec = run_points(&inp, &xy, &options).unwrap();
        let truth = synth::truth::true_metrics(&b.trial, &rec.options.stations);
        let observed = |w: &WingReconstruction, f: usize| -> usize {
            w.point_index
                .iter()
                .filter(|&&p| {
                    rec.points[p].samples[f].provenance == crate::gapfill::Provenance::Observed
                })
                .count()
        };
        for (lo, hi) in [(0, 8), (8, 12), (12, 16), (16, 19), (19, 30)] {
            let e = errors(&rec, &truth, &|wi, f| {
                let o = observed(&rec.wings[wi], f);
                o >= lo && o < hi
            });
            let n: usize = rec
                .wings
                .iter()
                .map(|w| {
                    (0..w.frames.len())
                        .filter(|&f| {
                            let o = observed(w, f);
                            o >= lo && o < hi && w.frames[f].metrics.is_some()
                        })
                        .count()
                })
                .sum();
            eprintln!(
                "temporal {temporal} observed {lo}..{hi}: {n} frames, twist {:.2}° camber {:.4} span {:.4}",
                e[0], e[1], e[2]
            );
        }
    }
}

/// With the prior on, every wing records its choice (μ on its own C_p curve, the coupled
/// frames), the fitted frames keep their metrics and s.d.s, and the record survives JSON.
#[test]
fn the_temporal_choice_is_recorded_with_the_reconstruction() {
    let (b, xy) = trial(MarkerLayout::Default, 0.7, 3, 1.0);
    let mut options = PipelineOptions::default();
    options.fit.temporal = true;
    options.uncertainty.draws = 4;
    let rec = run_points(&inputs(&b), &xy, &options).unwrap();
    for w in &rec.wings {
        let t = w.temporal.as_ref().expect("a run of fitted frames");
        assert!(t.coupled_frames >= 3 && t.coupled_frames <= w.fitted_count());
        assert!(t.mu >= 0.0 && t.noise_mm > 0.0);
        let best = t
            .curve
            .iter()
            .map(|s| s.cp_mm2)
            .fold(f64::INFINITY, f64::min);
        assert!(t.curve.iter().any(|s| s.mu == t.mu && s.cp_mm2 == best));
        let measured = w.frames.iter().filter(|f| f.metrics.is_some()).count();
        let with_spread = w.frames.iter().filter(|f| f.spread.is_some()).count();
        assert!(
            measured * 10 >= w.fitted_count() * 9,
            "{measured} of {}",
            w.fitted_count()
        );
        assert_eq!(with_spread, measured);
    }
    let back: Reconstruction = serde_json::from_str(&serde_json::to_string(&rec).unwrap()).unwrap();
    assert_eq!(back.wings[0].temporal, rec.wings[0].temporal);
}
