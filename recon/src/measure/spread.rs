//! The spread of each cut's metrics over draws of the surface, and whether the markers see
//! them (issue 18 items 3–4; docs/method.md, "Uncertainty").
//!
//! # Standard deviations
//! Given the metrics q₀ of the fitted surface and those of K surfaces drawn from the fit's
//! posterior (q_s, measured the same way at the same tessellation level), per cut and
//! quantity
//!
//! ```text
//! sd(q) = sqrt( Σ_s (q_s − q₀)² / K' )      (K' the draws in which the cut exists)
//! ```
//!
//! the root-mean-square spread about the fit (not about the draws' mean: for a quantity that
//! is not linear in the surface, such as the position of the largest camber, the spread about
//! the estimate is the error scale that matters). Measuring q₀ at the draws' level cancels
//! the tessellation's own bias. A cut present in fewer than half of the draws has no s.d.
//! (the draws disagree whether it exists: [`None`]).
//!
//! # Identifiability
//! With K draws from the prior alone (bending only, `fit::posterior`), sd_prior likewise, and
//! ρ = sd / sd_prior per quantity, both from draws at one small common amplitude (where the
//! metrics respond linearly, so that ρ measures information, not the nonlinearity of a
//! maximum): ρ² is the prior's share of
//! the posterior precision of a quantity linear in the surface, so a quantity is identifiable
//! when ρ ≤ [`MAX_RHO`] = 0.5, i.e. when the markers carry at least three quarters of what is
//! known about it. Camber along a chord that only two markers cross stays at ρ ≈ 1 whatever
//! λ is: the data add nothing to the prior there. Twist and camber ratio are judged
//! separately (two markers per chord see the twist but not the camber); the camber's
//! position shares the camber's flag.
//!
//! # Units
//! Twist degrees; camber ratio and position fractions; ρ dimensionless.

use super::metrics::{Cut, CutMetrics, WingMetrics};

/// Largest posterior-to-prior s.d. ratio of an identifiable quantity (module docs).
pub const MAX_RHO: f64 = 0.5;

/// The spread of one cut's metrics (module docs).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CutSpread {
    /// Posterior s.d. of α_k, degrees.
    pub twist_sd_deg: f64,
    /// Posterior s.d. of h_k/|C_k|.
    pub camber_ratio_sd: f64,
    /// Posterior s.d. of the camber's position (fraction of the chord or span).
    pub camber_position_sd: f64,
    /// ρ of the twist (module docs); `None` without prior draws.
    pub twist_rho: Option<f64>,
    /// ρ of the camber ratio; `None` without prior draws.
    pub camber_rho: Option<f64>,
}

impl CutSpread {
    /// Whether the markers see the twist (ρ ≤ [`MAX_RHO`]; true without prior draws).
    pub fn twist_identifiable(&self) -> bool {
        self.twist_rho.is_none_or(|r| r <= MAX_RHO)
    }

    /// Whether the markers see the camber (ratio and position).
    pub fn camber_identifiable(&self) -> bool {
        self.camber_rho.is_none_or(|r| r <= MAX_RHO)
    }

    /// Both.
    pub fn identifiable(&self) -> bool {
        self.twist_identifiable() && self.camber_identifiable()
    }
}

/// The spread of every cut of one wing-frame, parallel to [`WingMetrics::chordwise`] and
/// [`WingMetrics::spanwise`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MetricsSpread {
    /// The per-coordinate marker noise σ the draws were scaled to, mm.
    pub sigma_mm: f64,
    /// Posterior draws K.
    pub draws: usize,
    pub chordwise: Vec<Option<CutSpread>>,
    pub spanwise: Vec<Option<CutSpread>>,
}

impl MetricsSpread {
    /// Every cut's spread, chord-wise then span-wise: the order of
    /// `metrics.chordwise.iter().chain(&metrics.spanwise)` and of the metrics table's rows.
    pub fn cuts(&self) -> impl Iterator<Item = Option<&CutSpread>> {
        self.chordwise
            .iter()
            .chain(&self.spanwise)
            .map(Option::as_ref)
    }
}

/// One set of draws: the metrics of each drawn surface (`None`: not measurable) and the
/// factor that brings their spread to the reported noise (1 when drawn at it; module
/// `pipeline::uncertainty` draws the prior at a smaller probe amplitude and scales up).
#[derive(Debug, Clone, Copy)]
pub struct Draws<'a> {
    pub metrics: &'a [Option<WingMetrics>],
    pub scale: f64,
}

/// The quantities of a cut whose spread is reported.
fn values(c: &CutMetrics) -> [f64; 3] {
    [c.twist_deg, c.camber_ratio, c.camber_position]
}

/// RMS of (q_s − q₀) for the three quantities of cut `i` over `draws`, times their scale;
/// `None` when the cut exists in fewer than half of them.
fn rms_about(
    fit: &CutMetrics,
    draws: &Draws,
    pick: impl Fn(&WingMetrics) -> &[Cut],
    i: usize,
) -> Option<[f64; 3]> {
    let q0 = values(fit);
    let mut sum = [0.0; 3];
    let mut n = 0usize;
    for m in draws.metrics.iter().flatten() {
        if let Some(Ok(c)) = pick(m).get(i).map(|c| &c.result) {
            for (s, (q, q0)) in sum.iter_mut().zip(values(c).iter().zip(&q0)) {
                *s += (q - q0).powi(2);
            }
            n += 1;
        }
    }
    (n > 0 && 2 * n >= draws.metrics.len())
        .then(|| sum.map(|s| draws.scale * (s / n as f64).sqrt()))
}

/// The spread of every cut of `fit` (the fitted surface measured at the draws' level) over
/// the posterior draws, with ρ when `identify` gives posterior and prior draws at one common
/// amplitude (module docs). `sigma_mm` is recorded.
pub fn spread(
    fit: &WingMetrics,
    posterior: &Draws,
    identify: Option<(&Draws, &Draws)>,
    sigma_mm: f64,
) -> MetricsSpread {
    let per = |pick: &dyn Fn(&WingMetrics) -> &[Cut]| -> Vec<Option<CutSpread>> {
        pick(fit)
            .iter()
            .enumerate()
            .map(|(i, cut)| {
                let c = cut.result.as_ref().ok()?;
                let post = rms_about(c, posterior, pick, i)?;
                let ratio = identify.and_then(|(post, prior)| {
                    Some((rms_about(c, post, pick, i)?, rms_about(c, prior, pick, i)?))
                });
                let rho = |k: usize| {
                    ratio.map(|(a, b)| {
                        if b[k] > 0.0 {
                            (a[k] / b[k]).min(1.0)
                        } else {
                            1.0
                        }
                    })
                };
                Some(CutSpread {
                    twist_sd_deg: post[0],
                    camber_ratio_sd: post[1],
                    camber_position_sd: post[2],
                    twist_rho: rho(0),
                    camber_rho: rho(1),
                })
            })
            .collect()
    };
    MetricsSpread {
        sigma_mm,
        draws: posterior.metrics.len(),
        chordwise: per(&|m: &WingMetrics| m.chordwise.as_slice()),
        spanwise: per(&|m: &WingMetrics| m.spanwise.as_slice()),
    }
}
