//! The uncertainty of every metric of one wing-frame, by drawing surfaces from the fit's
//! posterior and prior and measuring each ([`crate::fit::posterior`],
//! [`crate::measure::spread`]; issue 18 items 3–4).
//!
//! # Method
//! With the per-coordinate marker noise σ̂ (mm): the trial's, from the triangulation
//! residuals ([`crate::fit::noise`]), raised to the frame's leave-one-out estimate where that
//! is larger ([`crate::fit::posterior::Posterior::loo_sigma_mm`]: the error of the surface
//! between markers that the noise alone does not explain):
//! 1. K posterior draws P_s = P̂ + δ_s, δ_s ~ N(0, σ̂² H⁻¹) per coordinate, H from the
//!    observed markers only (gap-filled ones are not evidence, [`FitModel::posterior`]);
//!    with the temporal prior, conditioned on the neighbouring frames
//!    ([`crate::fit::temporal::TemporalFrame::draw`]; the leave-one-out σ̃ keeps the frame's
//!    own leverages, which the coupling only lowers, so it errs large);
//! 2. for ρ, the same posterior draws and K prior draws δ_s ~ N(0, σ̂² (λSQ)⁺) on the bending
//!    subspace, all at the probe amplitude P̂ + β δ_s, β = min(1, [`PROBE_MM`] / r) with r the
//!    prior's RMS control-vertex displacement at σ̂, so that they stay in the range where the
//!    metrics respond linearly (at small λ the prior's own s.d. is millimetres, and a
//!    maximum's response to large draws is its own nonlinearity, not information);
//! 3. every drawn surface tessellated at level `min(level, options.level)` and measured like
//!    the fit (A, B the drawn limit points of the root and tip markers), and the fitted
//!    surface once more at that level;
//! 4. per cut, the s.d. and ρ of [`crate::measure::spread`].
//!
//! Measuring the draws at level 2 instead of 3 costs a quarter as much and leaves the spread
//! alone: both the draws and the reference q₀ carry the same tessellation bias. With σ̂ = 0
//! (exact markers) every s.d. is 0 and ρ comes from draws at σ = [`PROBE_MM`].
//!
//! # Reproducibility
//! Draws come from ChaCha8 seeded by `options.seed`, the wing's name and the frame index:
//! the same inputs give the same numbers on every machine.
//!
//! # Units
//! mm; the metrics' own units.

use nalgebra::{DMatrix, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::wing::MeasuredSurface;
use crate::fit::temporal::TemporalFrame;
use crate::fit::{FitModel, FrameFit};
use crate::measure::{Draws, MetricsSpread, Stations, WingMetrics, spread};

/// Largest RMS control-vertex displacement of a prior draw, mm (module docs): 0.02 mm is a
/// tenth of a typical wing's camber (0.1–0.3 mm on 5–8 mm chords).
pub const PROBE_MM: f64 = 0.02;

/// Default posterior (and prior) draws per wing-frame: the s.d. of an s.d. from K draws is
/// ≈ 1/sqrt(2K) relative, 25 % at K = 8; averaged over many rows that costs a nominal 68 %
/// coverage only ≈ 1.5 points (E[2Φ(1 + ε) − 1] with ε ~ N(0, 0.25²) is 0.668 to second
/// order). Each pair of draws costs about as much as measuring the frame twice.
pub const DEFAULT_DRAWS: usize = 8;

/// Largest number of draws a run may ask for (each costs a tessellation and a measurement).
pub const MAX_DRAWS: usize = 256;

/// Default tessellation level of the drawn surfaces (module docs).
pub const DEFAULT_LEVEL: usize = 2;

/// How the uncertainty is drawn (serde; every field has a default).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct UncertaintyOptions {
    /// Posterior draws per wing-frame, and as many prior draws (0: no uncertainty).
    pub draws: usize,
    /// Tessellation level of the drawn surfaces (at most the run's level is used).
    pub level: usize,
    /// Seed of the draws.
    pub seed: u64,
}

impl Default for UncertaintyOptions {
    fn default() -> Self {
        Self {
            draws: DEFAULT_DRAWS,
            level: DEFAULT_LEVEL,
            seed: 0,
        }
    }
}

/// What a wing needs to draw and measure surfaces, built once.
pub(super) struct Sampler {
    /// The surface the draws are measured on, at the uncertainty's level.
    surface: MeasuredSurface,
    /// FNV-1a of the wing's name, mixed into every frame's seed.
    salt: u64,
}

impl Sampler {
    pub(super) fn new(surface: MeasuredSurface, wing: &str) -> Self {
        let salt = wing.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        });
        Self { surface, salt }
    }

    /// The metrics of the surface with control points `control` (mm) at the sampler's level.
    fn measure(
        &self,
        control: &[[f64; 3]],
        root_tip: (usize, usize),
        model: &FitModel,
        stations: &Stations,
    ) -> Option<WingMetrics> {
        let cv: Vec<Vector3<f64>> = control.iter().map(|&p| p.into()).collect();
        let limits = model.marker_limits(&cv);
        let (r, t) = (limits[root_tip.0], limits[root_tip.1]);
        self.surface
            .measure(control, [r.x, r.y, r.z], [t.x, t.y, t.z], stations)
            .ok()
    }

    /// The spread of every metric of frame `frame`'s fit (module docs), with the posterior of
    /// the markers that are evidence (`observed[j]`: not gap-filled), conditioned on the
    /// neighbouring frames when the temporal prior coupled them (`temporal`,
    /// [`TemporalFrame::draw`]); `None` when the posterior cannot be factored or the fitted
    /// surface cannot be measured at this level.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn spread(
        &self,
        model: &FitModel,
        fit: &FrameFit,
        observed: &[bool],
        root_tip: (usize, usize),
        stations: &Stations,
        sigma_mm: f64,
        options: &UncertaintyOptions,
        frame: usize,
        temporal: Option<&TemporalFrame>,
    ) -> Option<MetricsSpread> {
        if options.draws == 0 {
            return None;
        }
        let weights: Vec<Option<f64>> = fit
            .weights
            .iter()
            .zip(observed)
            .map(|(w, &o)| w.filter(|_| o))
            .collect();
        let posterior = model.posterior(&weights).ok()?;
        // σ̂ from the triangulation, raised to what the fit's own leave-one-out residuals say.
        let loo = posterior
            .loo_sigma_mm(model, &weights, &fit.residuals_mm)
            .unwrap_or(0.0);
        let sigma_mm = sigma_mm.max(loo);
        let mut rng = ChaCha8Rng::seed_from_u64(
            options.seed ^ self.salt ^ (frame as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15),
        );
        let fitted: Vec<[f64; 3]> = fit.control.iter().map(|p| [p.x, p.y, p.z]).collect();
        let q0 = self.measure(&fitted, root_tip, model, stations)?;
        // Exact markers: draw at the probe noise, report zero spread.
        let (sigma, report) = if sigma_mm > 0.0 {
            (sigma_mm, 1.0)
        } else {
            (PROBE_MM, 0.0)
        };
        let moved = |d: &[Vector3<f64>], beta: f64| -> Vec<[f64; 3]> {
            fit.control
                .iter()
                .zip(d)
                .map(|(p, d)| {
                    let q = p + beta * d;
                    [q.x, q.y, q.z]
                })
                .collect()
        };
        let deltas: Vec<Vec<Vector3<f64>>> = (0..options.draws)
            .map(|_| {
                let z = posterior.draw(sigma, &mut rng);
                match temporal {
                    // The neighbouring frames' evidence on the smooth shape components.
                    Some(t) => {
                        let basis = model.temporal_basis();
                        let xi = DMatrix::from_fn(basis.ncols(), 3, |_, _| {
                            rng.sample::<f64, _>(StandardNormal)
                        });
                        t.draw(basis, &z, &xi, sigma)
                    }
                    None => z,
                }
            })
            .collect();
        let measured = |deltas: &[Vec<Vector3<f64>>], beta: f64| -> Vec<Option<WingMetrics>> {
            deltas
                .iter()
                .map(|d| self.measure(&moved(d, beta), root_tip, model, stations))
                .collect()
        };
        let post = measured(&deltas, 1.0);
        // ρ from posterior and prior draws at one probe amplitude (module docs).
        let beta = (PROBE_MM / model.prior_rms_mm(sigma)).min(1.0);
        let post_probe = if beta < 1.0 {
            measured(&deltas, beta)
        } else {
            post.clone()
        };
        let prior_deltas: Vec<Vec<Vector3<f64>>> = (0..options.draws)
            .map(|_| model.prior_draw(sigma, &mut rng))
            .collect();
        let prior = measured(&prior_deltas, beta);
        let probe = |metrics| Draws {
            metrics,
            scale: 1.0 / beta,
        };
        let mut s = spread(
            &q0,
            &Draws {
                metrics: &post,
                scale: 1.0,
            },
            Some((&probe(&post_probe), &probe(&prior))),
            sigma_mm,
        );
        if report == 0.0 {
            // ρ does not depend on σ; the s.d.s of exact markers are zero.
            for c in s.chordwise.iter_mut().chain(&mut s.spanwise).flatten() {
                c.twist_sd_deg = 0.0;
                c.camber_ratio_sd = 0.0;
                c.camber_position_sd = 0.0;
            }
        }
        Some(s)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::super::tests::{inputs, operator_trial, run_points};
    use super::super::*;
    use crate::measure::{Direction, MetricsSpread, WingMetrics};
    use crate::synth::{self, MarkerLayout};

    /// Per direction: the share of cuts with |error| ≤ 1 s.d. for twist and camber ratio,
    /// the share flagged identifiable (twist, camber), the RMS errors and the cut count.
    #[derive(Debug, Default, Clone, Copy)]
    pub(crate) struct Coverage {
        pub twist: f64,
        pub camber: f64,
        pub twist_identifiable: f64,
        pub camber_identifiable: f64,
        pub twist_rms_deg: f64,
        pub camber_rms: f64,
        pub twist_sd_rms_deg: f64,
        pub camber_sd_rms: f64,
        pub n: usize,
        /// Among the rows flagged identifiable (twist, camber): coverage, RMS error, count.
        pub twist_identified: (f64, f64, usize),
        pub camber_identified: (f64, f64, usize),
    }

    pub(crate) fn coverage(
        rec: &Reconstruction,
        truth: &[Vec<Result<WingMetrics, crate::measure::MeasureError>>],
        direction: Direction,
    ) -> Coverage {
        let mut c = Coverage::default();
        let (mut e2t, mut e2c, mut s2t, mut s2c) = (0.0, 0.0, 0.0, 0.0);
        for (w, tw) in rec.wings.iter().zip(truth) {
            for (f, tf) in w.frames.iter().zip(tw) {
                let (Some(m), Some(s), Ok(t)) = (&f.metrics, &f.spread, tf) else {
                    continue;
                };
                let pick = |m: &WingMetrics| match direction {
                    Direction::Chordwise => m.chordwise.clone(),
                    Direction::Spanwise => m.spanwise.clone(),
                };
                let spreads = |s: &MetricsSpread| match direction {
                    Direction::Chordwise => s.chordwise.clone(),
                    Direction::Spanwise => s.spanwise.clone(),
                };
                for ((cut, tcut), sp) in pick(m).iter().zip(&pick(t)).zip(spreads(s)) {
                    let (Ok(cut), Ok(tcut), Some(sp)) = (&cut.result, &tcut.result, sp) else {
                        continue;
                    };
                    let et = cut.twist_deg - tcut.twist_deg;
                    let ec = cut.camber_ratio - tcut.camber_ratio;
                    c.n += 1;
                    c.twist += f64::from(u8::from(et.abs() <= sp.twist_sd_deg));
                    c.camber += f64::from(u8::from(ec.abs() <= sp.camber_ratio_sd));
                    c.twist_identifiable += f64::from(u8::from(sp.twist_identifiable()));
                    c.camber_identifiable += f64::from(u8::from(sp.camber_identifiable()));
                    e2t += et * et;
                    e2c += ec * ec;
                    if sp.twist_identifiable() {
                        let t = &mut c.twist_identified;
                        t.0 += f64::from(u8::from(et.abs() <= sp.twist_sd_deg));
                        t.1 += et * et;
                        t.2 += 1;
                    }
                    if sp.camber_identifiable() {
                        let t = &mut c.camber_identified;
                        t.0 += f64::from(u8::from(ec.abs() <= sp.camber_ratio_sd));
                        t.1 += ec * ec;
                        t.2 += 1;
                    }
                    s2t += sp.twist_sd_deg.powi(2);
                    s2c += sp.camber_ratio_sd.powi(2);
                }
            }
        }
        let n = c.n.max(1) as f64;
        c.twist /= n;
        c.camber /= n;
        c.twist_identifiable /= n;
        c.camber_identifiable /= n;
        c.twist_rms_deg = (e2t / n).sqrt();
        c.camber_rms = (e2c / n).sqrt();
        c.twist_sd_rms_deg = (s2t / n).sqrt();
        c.camber_sd_rms = (s2c / n).sqrt();
        for t in [&mut c.twist_identified, &mut c.camber_identified] {
            let k = t.2.max(1) as f64;
            t.0 /= k;
            t.1 = (t.1 / k).sqrt();
        }
        c
    }

    /// One operator's clicks (σ px, no bias, no gross errors) on a 24-frame trial with
    /// `layout`, reconstructed with the defaults.
    pub(crate) fn layout_run(
        layout: MarkerLayout,
        sigma_px: f64,
        seed: u64,
    ) -> (
        Reconstruction,
        Vec<Vec<Result<WingMetrics, crate::measure::MeasureError>>>,
    ) {
        let (b, xy) = operator_trial(layout, sigma_px, seed, 1.0);
        let rec = run_points(&inputs(&b), &xy, &PipelineOptions::default()).unwrap();
        let truth = synth::truth::true_metrics(&b.trial, &rec.options.stations);
        (rec, truth)
    }

    /// Item 3's coverage target (58–78 % of rows within 1 s.d.), measured on one operator's
    /// clicks (seed 11, 24 frames, no bias or gross errors), per direction, twist / camber
    /// ratio coverage:
    ///
    /// | layout, σ | chord-wise | span-wise |
    /// |---|---|---|
    /// | default, 0.35 px | 0.51 / 0.18 | 0.53 / 0.47 |
    /// | default, 0.7 px | 0.42 / 0.06 | 0.44 / 0.45 |
    /// | sparse, 0.35 px | 0.53 / 0.19 | 0.53 / 0.63 |
    /// | sparse, 0.7 px | 0.37 / 0.08 | 0.44 / 0.64 |
    /// | dense, 0.35 px | 0.53 / 0.24 | 0.60 / 0.58 |
    /// | dense, 0.7 px | 0.44 / 0.08 | 0.45 / 0.56 |
    ///
    /// Not met for chord-wise camber (and short for twist): its error (RMS 0.024–0.029) is
    /// about the true camber's own RMS (0.030), equally at 0.35 and 0.7 px and at every fixed λ
    /// from 1e-5 to 3, and with noise-free operator clicks (0.032), while noise-free clicks of
    /// every marker give 0.003–0.013 per station: the error is systematic, from the frames where
    /// 5–17 of 18–22 markers are gap-filled or hidden (per-frame twist error 3–8° there, 0.4–1°
    /// where all are observed) and, even with every marker exact, a camber ≈ 40 % low where it
    /// peaks between a chord's three markers; no noise posterior sees either. The flag says so: ≤ 7 % of chord-wise camber
    /// rows are identifiable on every layout.
    #[test]
    #[ignore = "measurement (40 s): coverage and identifiability on 3 layouts × 2 noise levels; \
                figures in the doc comment"]
    fn coverage_on_every_layout() {
        for layout in [
            MarkerLayout::Default,
            MarkerLayout::Sparse,
            MarkerLayout::Dense,
        ] {
            for sigma in [0.35, 0.7] {
                let (rec, truth) = layout_run(layout, sigma, 11);
                for d in [Direction::Chordwise, Direction::Spanwise] {
                    let c = coverage(&rec, &truth, d);
                    eprintln!("{layout:?} σ {sigma} px {d:?}: {c:.3?}");
                }
            }
        }
    }

    /// On the sparse layout (two markers across most chords) the chord-wise camber is flagged
    /// not identifiable (measured 96 % of rows at 0.7 px, seed 11) while the span-wise camber,
    /// which every station's markers see, mostly is (55 %); every measured row has finite,
    /// positive s.d.s (≥ 95 % of the measured cuts have one), and the flagged rows' camber error is as large as the camber itself (the
    /// flag is not hiding good numbers).
    #[test]
    fn sparse_chordwise_camber_is_flagged_not_identifiable() {
        let (rec, truth) = layout_run(MarkerLayout::Sparse, 0.7, 11);
        let chord = coverage(&rec, &truth, Direction::Chordwise);
        let span = coverage(&rec, &truth, Direction::Spanwise);
        eprintln!("sparse, 0.7 px: chord-wise {chord:.3?}; span-wise {span:.3?}");
        assert!(
            chord.n > 500 && span.n > 500,
            "{} / {} cuts",
            chord.n,
            span.n
        );
        assert!(chord.camber_identifiable <= 0.15, "{chord:?}");
        assert!(span.camber_identifiable >= 0.35, "{span:?}");
        // A cut measured on the fit but missing in most draws (at a wing's edge) has none.
        let (mut measured, mut with_spread) = (0, 0);
        for w in &rec.wings {
            for f in &w.frames {
                let (Some(m), Some(s)) = (&f.metrics, &f.spread) else {
                    continue;
                };
                for (cut, sp) in m.chordwise.iter().zip(&s.chordwise) {
                    if cut.result.is_ok() {
                        measured += 1;
                        if let Some(sp) = sp {
                            with_spread += 1;
                            assert!(sp.twist_sd_deg > 0.0 && sp.twist_sd_deg.is_finite());
                            assert!(sp.camber_ratio_sd > 0.0 && sp.camber_ratio_sd.is_finite());
                        }
                    }
                }
            }
        }
        assert!(
            with_spread * 100 >= 95 * measured,
            "{with_spread} of {measured}"
        );
        // Without skill, the error is about the true camber's own RMS (0.030 here).
        assert!(chord.camber_rms > 0.02, "{chord:?}");
    }
}
