//! The trial's marker noise, estimated from its own triangulation residuals, and the two fit
//! settings scaled to it: the thin-plate weight λ and Huber's threshold k.
//!
//! # Why λ follows the noise
//! The fit trades the markers against the thin-plate prior. In the Bayesian reading of the
//! least squares (Gaussian marker errors of variance σ², Gaussian prior on the displacement),
//! the MAP weight of the prior is proportional to σ². [`super::DEFAULT_LAMBDA`] was chosen by
//! leave-one-marker-out cross-validation on 0.7 px clicks ([`super::cv`]); at that noise it is
//! the knee of the CV curve. With exact markers the same λ only flattens the wing (the
//! noise-free CV curve rises with λ), and with worse clicks it under-smooths. So the default
//! rule is
//!
//! ```text
//! λ = λ_ref · (σ̂ / σ_ref)²,  clamped to [min(MIN_LAMBDA, λ_ref), max(MAX_LAMBDA, λ_ref)]
//! ```
//!
//! with λ_ref the configured λ (0.1), σ_ref = [`REFERENCE_MARKER_NOISE_MM`] the marker noise
//! λ_ref was cross-validated at, and σ̂ the trial's own per-coordinate marker noise.
//!
//! # Why Huber's k follows the noise
//! The IRLS weights of [`super::solve`] compare each marker's **3D** residual norm with k. For
//! clean markers with per-coordinate noise σ, that norm is σ·χ₃, and P(χ₃ > 2) = 26 %: a k of
//! 2σ treats a quarter of good markers as outliers and smooths the surface more than λ says.
//! The configured [`super::DEFAULT_HUBER_K_MM`] = 0.25 mm is 2.0σ at the reference noise: on
//! 0.7 px clicks it down-weighted 28 of 218 clean markers, against 9 at the scaled k (test
//! `noise_estimate::huber_k_spares_clean_markers_and_catches_gross_ones`), and the surface
//! RMS fell from 0.186 to 0.178 mm when k was scaled (`quality::noisy_surface_within_0_15_mm`).
//! So the default rule raises k to the 95 % point of the clean norm,
//!
//! ```text
//! k = max(k_ref, HUBER_SIGMAS · σ̂),   HUBER_SIGMAS = sqrt(χ²₃(0.95)) = 2.795
//! ```
//!
//! with k_ref the configured k, which stays the floor: exact markers (σ̂ = 0) still leave
//! residuals of up to 0.19 mm where the prior resists the deformation, and gross mis-clicks
//! (3–10 px, ≥ 0.5 mm) are far above either bound. Fit residuals are smaller than the marker
//! noise (the fit absorbs part of it), so fewer than 5 % of clean markers cross k.
//!
//! # The estimate σ̂
//! Each observed sample i, clicked in n_i ≥ 2 cameras, has the DLTdv residual
//! r_i = sqrt(Σ(Δu² + Δv²)/(2n_i − 3)) px, an estimate of the click noise σ_px with
//! k_i = 2n_i − 3 degrees of freedom: r_i² ~ σ_px²·χ²_k/k for Gaussian clicks. Gross
//! mis-clicks (1–2 % of clicks) would dominate a mean, so the pooled estimate is the median
//!
//! ```text
//! σ̂_px² = median_i( r_i² / q(k_i) ),   q(k) = median(χ²_k)/k
//! ```
//!
//! (q(1) = 0.4549, q(3) = 0.7887; the Wilson–Hilferty form (1 − 2/(9k))³ beyond). Clicks are
//! turned into millimetres per sample by first-order propagation through the cameras that saw
//! it: with J_c the 2×3 Jacobian of camera c's DLT at the point (px/mm),
//! g_i = sqrt(tr((Σ_c J_cᵀJ_c)⁻¹)/3) mm/px is the per-coordinate 3D error per px of
//! isotropic click noise, and σ̂ = σ̂_px · median_i g_i. A per-camera click bias (an operator's
//! habit) only shows in the residuals through its inconsistency between cameras; it is still
//! part of what the fit has to smooth.
//!
//! # Units
//! Residuals and σ̂_px in px; gains in mm/px; σ̂ and σ_ref in mm; λ dimensionless.
//!
//! # References
//! - docs/method.md, "Smoothing" (the marker noise and the prior's weight).
//! - Hartley & Zisserman (2004), *Multiple View Geometry*, §5.2 (first-order covariance
//!   propagation); Wilson & Hilferty (1931), PNAS 17:684 (χ² quantiles).

use nalgebra::{Matrix3, Vector2, Vector3};

use crate::camera::Dlt;
use crate::stats::median;
use crate::triangulate::Triangulation;

/// Per-coordinate marker noise (mm) at which [`super::DEFAULT_LAMBDA`] was cross-validated:
/// 0.7 px clicks on the synthetic rig (3 cameras at 1.5 m, f = 7680 px), whose median
/// triangulation gain is 0.1778 mm/px (test `noise_estimate::reference_is_the_cv_rig`).
pub const REFERENCE_MARKER_NOISE_MM: f64 = 0.7 * 0.1778;
/// Smallest λ the rule gives. Exact markers would otherwise make the fit a pure
/// interpolation whose missing-marker fill depends on a vanishing prior; at 1e-3 the prior
/// still fills hidden markers (noise-free LOO 0.175 mm, [`super::cv`]) while fitting exact
/// markers to 0.04 mm.
pub const MIN_LAMBDA: f64 = 1e-3;
/// Largest λ the rule gives: the noisy CV curve is flat from 0.1 to 1 ([`super::cv`]), and
/// beyond it the fit tends to the rigid template.
pub const MAX_LAMBDA: f64 = 1.0;

/// sqrt(χ²₃(0.95)): Huber's k in units of the per-coordinate marker noise, the 95 % point of
/// a clean marker's 3D error norm (module docs).
pub const HUBER_SIGMAS: f64 = 2.795_483;

/// How a noise-dependent fit setting (λ, Huber's k) is set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NoiseRule {
    /// Scaled to the trial's noise: λ = λ_ref·(σ̂/σ_ref)², clamped; k = max(k_ref, 2.795 σ̂)
    /// (module docs).
    #[default]
    NoiseScaled,
    /// As configured, whatever the noise.
    Fixed,
}

/// One observed marker sample as the estimator needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// DLTdv residual, px.
    pub residual_px: f64,
    /// Cameras whose clicks were triangulated (≥ 2).
    pub cameras: usize,
    /// Per-coordinate 3D error per px of click noise, mm/px ([`triangulation_gain`]).
    pub gain_mm_per_px: f64,
}

impl Observation {
    /// The observation of one triangulated point: its residual and camera count, and the
    /// gain through the cameras with a click in `uvs`; `None` where the gain is undefined
    /// ([`triangulation_gain`]).
    pub fn of(dlts: &[Dlt], uvs: &[Option<Vector2<f64>>], t: &Triangulation) -> Option<Self> {
        Some(Self {
            residual_px: t.residual_px,
            cameras: t.camera_count,
            gain_mm_per_px: triangulation_gain(dlts, uvs, &t.xyz())?,
        })
    }
}

/// The trial's marker noise.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NoiseEstimate {
    /// σ̂_px, the click noise, px.
    pub click_px: f64,
    /// Median triangulation gain, mm/px.
    pub gain_mm_per_px: f64,
    /// σ̂ = σ̂_px · gain, per coordinate, mm.
    pub marker_mm: f64,
    /// Observed samples the estimate pools.
    pub samples: usize,
}

/// g = sqrt(tr((Σ_c J_cᵀJ_c)⁻¹)/3), mm/px, over the cameras with a click in `uvs` (module
/// docs); `None` with fewer than 2 such cameras, at a camera's vanishing plane, or when the
/// rays are parallel.
pub fn triangulation_gain(
    dlts: &[Dlt],
    uvs: &[Option<Vector2<f64>>],
    x: &Vector3<f64>,
) -> Option<f64> {
    let mut h = Matrix3::zeros();
    let mut n = 0;
    for (dlt, uv) in dlts.iter().zip(uvs) {
        if uv.is_some() {
            let (_, j) = dlt.project_with_jacobian(x)?;
            h += j.transpose() * j;
            n += 1;
        }
    }
    if n < 2 {
        return None;
    }
    let g = (h.try_inverse()?.trace() / 3.0).sqrt();
    g.is_finite().then_some(g)
}

/// q(k) = median(χ²_k)/k (module docs).
fn chi2_median_over_k(k: usize) -> f64 {
    match k {
        1 => 0.454_936,
        3 => 2.365_974 / 3.0,
        _ => (1.0 - 2.0 / (9.0 * k as f64)).powi(3),
    }
}

/// σ̂ from the observed samples (module docs); `None` without any usable sample (finite
/// residual and gain, ≥ 2 cameras).
pub fn estimate(observations: &[Observation]) -> Option<NoiseEstimate> {
    let usable: Vec<&Observation> = observations
        .iter()
        .filter(|o| {
            o.cameras >= 2
                && o.residual_px.is_finite()
                && o.residual_px >= 0.0
                && o.gain_mm_per_px.is_finite()
        })
        .collect();
    if usable.is_empty() {
        return None;
    }
    let mut scaled: Vec<f64> = usable
        .iter()
        .map(|o| o.residual_px.powi(2) / chi2_median_over_k(2 * o.cameras - 3))
        .collect();
    let mut gains: Vec<f64> = usable.iter().map(|o| o.gain_mm_per_px).collect();
    let click_px = median(&mut scaled).sqrt();
    let gain_mm_per_px = median(&mut gains);
    Some(NoiseEstimate {
        click_px,
        gain_mm_per_px,
        marker_mm: click_px * gain_mm_per_px,
        samples: usable.len(),
    })
}

/// λ = λ_ref·(σ̂/σ_ref)² clamped to [[`MIN_LAMBDA`], [`MAX_LAMBDA`]] (module docs), the
/// bounds widened to include λ_ref itself, so that a configured λ outside them is what the
/// reference noise gets.
pub fn scaled_lambda(lambda_ref: f64, marker_noise_mm: f64) -> f64 {
    (lambda_ref * (marker_noise_mm / REFERENCE_MARKER_NOISE_MM).powi(2))
        .clamp(MIN_LAMBDA.min(lambda_ref), MAX_LAMBDA.max(lambda_ref))
}

/// Huber's k = max(k_ref, [`HUBER_SIGMAS`]·σ̂) for per-coordinate marker noise σ̂ (mm): the
/// configured k, raised where the trial's noise would make it flag clean markers (module docs).
pub fn scaled_huber_k(k_ref_mm: f64, marker_noise_mm: f64) -> f64 {
    k_ref_mm.max(HUBER_SIGMAS * marker_noise_mm)
}

/// `base` with both noise-scaled settings for per-coordinate marker noise σ̂ (mm): λ from
/// [`scaled_lambda`] with `base.lambda` as λ_ref, k from [`scaled_huber_k`] with
/// `base.huber_k_mm` as k_ref (what the pipeline's default rules give).
pub fn scaled_options(base: super::FitOptions, marker_noise_mm: f64) -> super::FitOptions {
    super::FitOptions {
        lambda: scaled_lambda(base.lambda, marker_noise_mm),
        huber_k_mm: scaled_huber_k(base.huber_k_mm, marker_noise_mm),
        ..base
    }
}
