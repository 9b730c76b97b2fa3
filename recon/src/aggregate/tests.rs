//! Aggregation: statistics against hand values, and the issue 7 item 6 check on a synthetic
//! trial with 8 simulated operators.

use std::sync::OnceLock;

use nalgebra::{Matrix3, Vector3};

use super::*;
use crate::formats::points::{XyPoints, parse_xypts};
use crate::measure::Stations;
use crate::pipeline::{
    NoProgress, PipelineInput, PipelineOptions, Reconstruction, WingInput, reconstruct,
};
use crate::synth::bundle::digitization_path;
use crate::synth::render::dlt_jacobian;
use crate::synth::{self, Bundle, SynthOptions};

#[test]
fn t_quantiles_match_the_tables() {
    // Standard two-sided 95 % values (e.g. NIST/SEMATECH e-Handbook, Table 1.3.6.7.2).
    for (dof, t) in [
        (1, 12.706),
        (7, 2.365),
        (30, 2.042),
        (40, 2.021),
        (60, 2.000),
        (120, 1.980),
    ] {
        assert!((t975(dof) - t).abs() < 1.5e-3, "dof {dof}: {}", t975(dof));
    }
    // The series joins the table smoothly and tends to z.
    assert!((t975(31) - 2.0395).abs() < 2e-4, "{}", t975(31));
    assert!((t975(100_000) - 1.95998).abs() < 1e-4);
}

#[test]
fn stats_of_a_small_sample() {
    let s = Stats::of(&[1.0, 2.0, 3.0, 4.0]).unwrap();
    assert_eq!((s.n, s.mean, s.min, s.max), (4, 2.5, 1.0, 4.0));
    let sd = (5.0f64 / 3.0).sqrt();
    assert!((s.sd.unwrap() - sd).abs() < 1e-12);
    let h = 3.1824 * sd / 2.0;
    let ci = s.ci95.unwrap();
    assert!((ci[0] - (2.5 - h)).abs() < 1e-12 && (ci[1] - (2.5 + h)).abs() < 1e-12);
    let one = Stats::of(&[7.0]).unwrap();
    assert_eq!((one.sd, one.ci95), (None, None));
    assert!(Stats::of(&[]).is_none());
}

/// σ of the simulated clicks and of the per-operator, per-camera bias (px).
const SIGMA: f64 = 0.7;
const BIAS: f64 = 0.3;

/// One wing-beat (24 frames), 8 operators with σ = 0.7 px and 0.3 px bias; no gross errors,
/// because the propagated spread below is that of Gaussian clicks (gross errors are a
/// separate, heavy-tailed model).
struct Study {
    bundle: Bundle,
    clicks: Vec<(String, XyPoints)>,
    recs: Vec<(String, Reconstruction)>,
}

/// One operator's reconstruction as the aggregates pool it today. The operators' λ follows the
/// noise-scaled rule, which depends on each operator's click noise alone: the default rule
/// chooses λ from each operator's own frames, so λ would differ between operators by more
/// than their noise and the spread would measure smoothing too, until an aggregate fits every
/// member with one trial-wide λ (issue 18 item 6, not done yet).
fn run(bundle: &Bundle, xy: &XyPoints, wings: &[WingInput]) -> Reconstruction {
    let mut options = PipelineOptions::default();
    options.fit.lambda_rule = crate::fit::LambdaRule::NoiseScaled;
    run_with(bundle, xy, wings, &options)
}

fn run_with(
    bundle: &Bundle,
    xy: &XyPoints,
    wings: &[WingInput],
    options: &PipelineOptions,
) -> Reconstruction {
    let dlts = crate::formats::coefs::parse_coefs(
        bundle.text("calibration/dlt_coefficients.csv").unwrap(),
    )
    .unwrap();
    reconstruct(
        &PipelineInput {
            dlts: &dlts,
            profiles: None,
            points: xy,
            wings,
            options,
        },
        &mut NoProgress,
    )
    .unwrap()
}

/// The left wings (two of four, to keep debug builds quick; the marker spread covers every
/// point of the trial either way).
fn wings(bundle: &Bundle) -> Vec<WingInput> {
    bundle
        .trial
        .wings
        .iter()
        .filter(|w| w.id.side() > 0.0)
        .map(|w| WingInput {
            name: w.id.name().to_owned(),
            template: w.template.clone(),
        })
        .collect()
}

fn study() -> &'static Study {
    static S: OnceLock<Study> = OnceLock::new();
    S.get_or_init(|| {
        let bundle = synth::generate_bundle(&SynthOptions {
            seed: 11,
            wing_beats: 1.0,
            operators: 8,
            click_sigma_px: SIGMA,
            bias_sigma_px: BIAS,
            gross_error_rate: 0.0,
            ..SynthOptions::default()
        })
        .unwrap();
        let wings = wings(&bundle);
        let clicks: Vec<(String, XyPoints)> = bundle
            .digitizations()
            .map(|(op, text)| (op.to_owned(), parse_xypts(text).unwrap().0))
            .collect();
        let recs = clicks
            .iter()
            .map(|(op, xy)| (op.clone(), run(&bundle, xy, &wings)))
            .collect();
        Study {
            bundle,
            clicks,
            recs,
        }
    })
}

fn pooled(s: &Study) -> Aggregate {
    let recs: Vec<(&str, &Reconstruction)> = s.recs.iter().map(|(o, r)| (o.as_str(), r)).collect();
    aggregate(&recs)
}

/// Per point, the pooled inter-operator 3D spread against the spread implied by the click
/// noise. Implied: the optimal (maximum-likelihood) triangulation of clicks with independent
/// per-coordinate noise of variance σ_eff² has, to first order, covariance
/// Σ = σ_eff²·(Σ_c J_cᵀJ_c)⁻¹ (J_c the 2×3 projection Jacobian of camera c at the true point;
/// Hartley & Zisserman 2003, §5.2.3 backward propagation), so E[Σ|x − x̄|²/(n − 1)] = tr Σ.
/// Across operators a click varies by the noise and by the operator's own bias for that
/// camera, so σ_eff² = σ² + σ_b². Each point's spread is pooled over the frames (variances
/// weighted by n − 1) so that its sampling error (~√(2/(3·7·24)) ≈ 6 %) is well inside 25 %.
/// The stored form holds the whole aggregate, every number at f64, and JSON still reads.
#[test]
fn an_aggregate_is_stored_compactly_and_exactly() {
    let agg = pooled(study());
    let bytes = encode(&agg);
    assert_eq!(decode(&bytes).unwrap(), agg);
    let json = serde_json::to_vec(&agg).unwrap();
    assert_eq!(decode(&json).unwrap(), agg);
    assert!(
        bytes.len() * 3 < json.len(),
        "{} vs {}",
        bytes.len(),
        json.len()
    );
    assert!(
        decode(b"NODUSRC\x01").is_err(),
        "a reconstruction's magic is not an aggregate"
    );
}

#[test]
fn inter_operator_marker_spread_matches_the_click_noise() {
    let s = study();
    let agg = pooled(s);
    let dlts = crate::formats::coefs::parse_coefs(
        s.bundle.text("calibration/dlt_coefficients.csv").unwrap(),
    )
    .unwrap();
    let truth = parse_xyz_truth(&s.bundle);
    let xy0 = &s.clicks[0].1;
    let var_eff = SIGMA * SIGMA + BIAS * BIAS;
    let mut worst: f64 = 0.0;
    let mut ratios = Vec::new();
    for (p, name) in xy0.names.iter().enumerate() {
        let (mut num, mut den, mut dof) = (0.0, 0.0, 0.0);
        for m in agg.markers.iter().filter(|m| m.point == *name && m.n >= 2) {
            let f = m.frame - 1;
            let mut views = vec![None; xy0.n_cameras];
            xy0.views_into(f, p, &mut views);
            let x = truth[f][p];
            let mut info = Matrix3::zeros();
            for (c, v) in views.iter().enumerate() {
                if v.is_some() {
                    let j = dlt_jacobian(&dlts[c], &x).unwrap();
                    info += j.transpose() * j;
                }
            }
            let Some(cov) = info.try_inverse() else {
                continue;
            };
            let k = (m.n - 1) as f64;
            num += k * m.spread_mm.unwrap().powi(2);
            den += k * var_eff * cov.trace();
            dof += k;
        }
        if dof < 50.0 {
            continue;
        }
        let r = (num / den).sqrt();
        worst = worst.max((r - 1.0).abs());
        ratios.push(r);
    }
    ratios.sort_by(f64::total_cmp);
    eprintln!(
        "marker spread / implied over {} points: min {:.3}, median {:.3}, max {:.3}",
        ratios.len(),
        ratios[0],
        ratios[ratios.len() / 2],
        ratios[ratios.len() - 1]
    );
    assert!(ratios.len() >= 48, "{} points compared", ratios.len());
    assert!(worst < 0.25, "worst ratio off by {worst}");
}

/// A cut's (twist °, camber ratio) by (wing, frame index, station index, station).
type CutValue<'a> = dyn Fn(&str, usize, usize, f64) -> Option<(f64, f64)> + 'a;

fn parse_xyz_truth(b: &Bundle) -> Vec<Vec<Vector3<f64>>> {
    let (xyz, _) =
        crate::formats::points::parse_xyzpts(b.text(synth::bundle::TRUTH_XYZPTS).unwrap()).unwrap();
    (0..xyz.table.rows)
        .map(|f| {
            (0..xyz.names.len())
                .map(|p| xyz.get(f, p).unwrap())
                .collect()
        })
        .collect()
}

/// RMS over chord-wise cuts of (twist error °, camber-ratio error) of `value(wing, frame, k)`
/// against the dense-surface truth, over the cuts where both exist.
fn rms_error(
    s: &Study,
    mut value: impl FnMut(&str, usize, usize, f64) -> Option<(f64, f64)>,
) -> (f64, f64, usize) {
    let truth = synth::truth::true_metrics(&s.bundle.trial, &Stations::default());
    let (mut st, mut sc, mut n) = (0.0, 0.0, 0);
    for (w, tw) in s.bundle.trial.wings.iter().zip(&truth) {
        for (f, tf) in tw.iter().enumerate() {
            let Ok(t) = tf else { continue };
            for (k, cut) in t.chordwise.iter().enumerate() {
                let Ok(tc) = &cut.result else { continue };
                if let Some((tw, cr)) = value(w.id.name(), f, k, cut.station) {
                    st += (tw - tc.twist_deg).powi(2);
                    sc += (cr - tc.camber_ratio).powi(2);
                    n += 1;
                }
            }
        }
    }
    ((st / n as f64).sqrt(), (sc / n as f64).sqrt(), n)
}

/// Against the dense-surface truth the error is dominated by the fit's own bias (the same
/// for every operator: ~2.7° twist, ~0.03 camber ratio here, the noise-free level), so the
/// mean of 8 is compared with the median operator; against the noise-free reconstruction
/// (the same pipeline on exact projections of the clicked markers) only click noise remains, independent between
/// operators (noise and each operator's bias), so the mean of 8 must beat every operator and
/// shrink the typical error well below it (1/√8 ≈ 0.35 for purely independent errors; bound
/// 0.6).
#[test]
fn the_mean_over_operators_is_closer_to_truth_than_a_single_operator() {
    let s = study();
    let agg = pooled(s);
    let every = |w: &str, f: usize, k: f64, metric: &str| {
        agg.stats(w, f + 1, Direction::Chordwise, k, metric)
            .filter(|t| t.n == s.recs.len())
            .map(|t| t.mean)
    };
    let (mt, mc, n) = rms_error(s, |w, f, _, k| {
        Some((
            every(w, f, k, "twist_deg")?,
            every(w, f, k, "camber_ratio")?,
        ))
    });
    eprintln!("truth: aggregate of 8 over {n} cuts: twist RMS {mt:.3}°, camber ratio RMS {mc:.4}");
    assert!(n > 300);
    // Exact projections with the operators' missing clicks (occluded markers) removed, so
    // that the two differ by click noise only.
    let (mut exact_xy, _) =
        parse_xypts(s.bundle.text(synth::bundle::TRUTH_XYPTS).unwrap()).unwrap();
    let op1 = &s.clicks[0].1;
    for f in 0..op1.frames() {
        for p in 0..op1.names.len() {
            for c in 0..op1.n_cameras {
                if op1.get(f, p, c).is_none() {
                    exact_xy.set(f, p, c, None);
                }
            }
        }
    }
    // The same λ as the operators' fits (the median of their noise-scaled λ), not the one
    // exact clicks would get, so that the fit's bias is the same in both and only the
    // noise differs.
    let mut lambdas: Vec<f64> = s.recs.iter().map(|(_, r)| r.fitted.lambda).collect();
    let mut options = PipelineOptions::default();
    options.fit.lambda = median(&mut lambdas);
    options.fit.lambda_rule = crate::fit::LambdaRule::Fixed;
    let exact = run_with(&s.bundle, &exact_xy, &wings(&s.bundle), &options);
    let cut_of = |rec: &Reconstruction, w: &str, f: usize, ki: usize| -> Option<(f64, f64)> {
        let c = rec.wing(w)?.frames[f].metrics.as_ref()?.chordwise[ki]
            .result
            .as_ref()
            .ok()?;
        Some((c.twist_deg, c.camber_ratio))
    };
    // RMS difference from the noise-free reconstruction over the cuts every operator has.
    let vs_exact = |value: &CutValue| {
        let (mut st, mut sc, mut n) = (0.0, 0.0, 0);
        for w in &exact.wings {
            for f in 0..exact.frames {
                for (ki, &k) in exact.options.stations.chordwise.iter().enumerate() {
                    let (Some(e), Some(_), Some(v)) = (
                        cut_of(&exact, &w.name, f, ki),
                        every(&w.name, f, k, "twist_deg"),
                        value(&w.name, f, ki, k),
                    ) else {
                        continue;
                    };
                    st += (v.0 - e.0).powi(2);
                    sc += (v.1 - e.1).powi(2);
                    n += 1;
                }
            }
        }
        ((st / n as f64).sqrt(), (sc / n as f64).sqrt())
    };
    let (at, ac) = vs_exact(&|w, f, _, k| {
        Some((
            every(w, f, k, "twist_deg")?,
            every(w, f, k, "camber_ratio")?,
        ))
    });
    eprintln!("noise-free reconstruction: aggregate twist RMS {at:.3}°, camber ratio RMS {ac:.5}");
    let (mut truth_t, mut truth_c, mut ex_t, mut ex_c) = (vec![], vec![], vec![], vec![]);
    for (op, rec) in &s.recs {
        let (ot, oc, _) = rms_error(s, |w, f, ki, k| {
            every(w, f, k, "twist_deg")?;
            cut_of(rec, w, f, ki)
        });
        let (et, ec) = vs_exact(&|w, f, ki, _| cut_of(rec, w, f, ki));
        eprintln!(
            "{op}: truth twist {ot:.3}° camber {oc:.4}; noise-free twist {et:.3}° camber {ec:.5}"
        );
        assert!(at < et && ac < ec, "{op}: the mean is not closer than {op}");
        truth_t.push(ot);
        truth_c.push(oc);
        ex_t.push(et);
        ex_c.push(ec);
    }
    let med = |v: &mut Vec<f64>| median(v);
    let (tt, tc) = (med(&mut truth_t), med(&mut truth_c));
    eprintln!(
        "median operator vs truth: twist {tt:.4}°, camber ratio {tc:.6}; mean {mt:.4}°, {mc:.6}"
    );
    // Against the truth both are almost all bias: the fit recovers almost no camber from 2
    // markers per chord (mean and median operator agree to 1e-5 here), and each operator's
    // noise-scaled λ and Huber k set its own twist bias, so the mean of 8 (2.724°) can even
    // trail the median operator (2.707°). What must hold is Minkowski's inequality over the
    // shared cuts: the RMS error of the mean is at most the mean of the operators' RMS errors,
    // with equality only if every operator erred identically, so strictly below it. The
    // comparisons with the noise-free reconstruction are what measure averaging.
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!(mt < mean(&truth_t) && mc < mean(&truth_c), "{mt} {mc}");
    assert!(at < 0.6 * med(&mut ex_t), "{at} vs {ex_t:?}");
    assert!(ac < 0.6 * med(&mut ex_c), "{ac} vs {ex_c:?}");
}

#[test]
fn a_much_noisier_operator_is_flagged_and_the_others_are_not() {
    let s = study();
    // The same trial (same seed: cameras and truth) clicked with σ = 3 px.
    let noisy = synth::generate_bundle(&SynthOptions {
        seed: 11,
        wing_beats: 1.0,
        operators: 1,
        click_sigma_px: 3.0,
        bias_sigma_px: BIAS,
        gross_error_rate: 0.0,
        ..SynthOptions::default()
    })
    .unwrap();
    let (xy, _) = parse_xypts(noisy.text(&digitization_path("op1")).unwrap()).unwrap();
    let noisy_rec = run(&s.bundle, &xy, &wings(&s.bundle));
    let mut recs: Vec<(&str, &Reconstruction)> =
        s.recs.iter().map(|(o, r)| (o.as_str(), r)).collect();
    recs.push(("noisy", &noisy_rec));
    let agg = aggregate(&recs);
    for sc in &agg.operator_scores {
        eprintln!(
            "{}: score {:?} over {} values",
            sc.operator, sc.score, sc.values
        );
    }
    let flagged: Vec<&str> = agg
        .operator_scores
        .iter()
        .filter(|s| s.flagged)
        .map(|s| s.operator.as_str())
        .collect();
    assert_eq!(flagged, ["noisy"]);
    // Tables: one row per pooled value, and the click spread with every operator.
    assert_eq!(agg.metrics_csv().lines().count(), agg.metrics.len() + 1);
    assert_eq!(agg.markers_csv().lines().count(), agg.markers.len() + 1);
    let clicks: Vec<(&str, &XyPoints)> = s.clicks.iter().map(|(o, x)| (o.as_str(), x)).collect();
    let agg = agg.with_clicks(&clicks, 1);
    let c = &agg.clicks[0];
    assert_eq!(c.n, 8);
    // Click spread: σ_eff·√2 in expectation for (u, v) together; loose bound for one sample.
    let mean: f64 =
        agg.clicks.iter().filter_map(|c| c.spread_px).sum::<f64>() / agg.clicks.len() as f64;
    let expected = ((SIGMA * SIGMA + BIAS * BIAS) * 2.0).sqrt();
    assert!((mean / expected - 1.0).abs() < 0.1, "{mean} vs {expected}");
}
