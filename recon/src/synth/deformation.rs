//! Span-wise twist, chord-wise camber and span-wise bending with known values.
//!
//! # Model (docs/method.md, "Synthetic trials"; template frame x = ξ span, y chord, z dorsal; mm)
//! Stroke sign s(Θ) = tanh(K sin Θ)/tanh K, K = 2 (+1 mid-downstroke, −1 mid-upstroke).
//!
//! 1. **Twist.** Each section ξ is rotated about the leading-edge point of that section, about
//!    the span axis, by Δψ(ξ) = g·ξ with g = ½(g_DS + g_US) + ½(g_DS − g_US)·s. Positive Δψ
//!    raises the leading edge toward +z relative to the trailing edge, which is positive
//!    twist (docs/method.md, "Twist and camber"); g_DS = −0.5 °/mm and g_US = +0.4 °/mm are both a
//!    wash-out (nose toward the flow distally).
//! 2. **Camber.** Before twisting, a section point at η (from the leading edge, chord c(ξ),
//!    η′ = η/c) is lifted by z_c = κ·c·(27/4)·η′(1 − η′)², whose maximum is κ·c at η′ = 1/3;
//!    leading and trailing edges stay on the chord line, so the section's camber ratio is κ
//!    exactly. κ(ξ) = κ₁·w(ξ)·(s if s ≥ 0 else f_US·s), w(ξ) = w₀ − w₁·ξ/R: positive (dorsal
//!    bulge) on the downstroke, reversed and weaker (f_US = 0.4) on the upstroke. Hindwing
//!    w = 1.3 − 0.6ξ/R puts more camber at the root (Koehler 2012's root camber [V]).
//! 3. **Bending.** After twisting the whole section is lifted by ζ_b = δ·(ξ/R)²,
//!    δ = δ₁·cos(Θ − π/2 − λ), δ₁ = 0.03R, λ = 20°; the leading-edge line's span-wise camber
//!    ratio is then δ/(4R).
//!
//! Corrugation (docs/method.md, "Mesosurface") is not part of the truth.

use std::f64::consts::PI;

use nalgebra::Vector3;

use super::planform::Planform;

/// Deformation parameters of one wing.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DeformParams {
    pub twist_downstroke_deg_per_mm: f64,
    pub twist_upstroke_deg_per_mm: f64,
    /// κ₁: camber ratio at full downstroke where w = 1.
    pub camber_ratio: f64,
    /// w(ξ) = w₀ − w₁·ξ/R.
    pub camber_weight_root: f64,
    pub camber_weight_slope: f64,
    /// f_US: upstroke camber relative to the downstroke's (applied to s < 0).
    pub camber_upstroke_factor: f64,
    /// δ₁/R.
    pub bend_amplitude_per_span: f64,
    pub bend_lag_deg: f64,
    /// K of s(Θ).
    pub sign_sharpness: f64,
}

impl DeformParams {
    /// Forewing baseline (docs/method.md, "Synthetic trials"): κ₁ = 0.04, w ≡ 1.
    pub fn forewing() -> Self {
        Self {
            twist_downstroke_deg_per_mm: -0.5,
            twist_upstroke_deg_per_mm: 0.4,
            camber_ratio: 0.04,
            camber_weight_root: 1.0,
            camber_weight_slope: 0.0,
            camber_upstroke_factor: 0.4,
            bend_amplitude_per_span: 0.03,
            bend_lag_deg: 20.0,
            sign_sharpness: 2.0,
        }
    }

    /// Hindwing baseline: κ₁ = 0.06, w = 1.3 − 0.6ξ/R.
    pub fn hindwing() -> Self {
        Self {
            camber_ratio: 0.06,
            camber_weight_root: 1.3,
            camber_weight_slope: 0.6,
            ..Self::forewing()
        }
    }

    /// The deformation state at stroke phase Θ for a wing of span `span_mm`.
    pub fn state(&self, phase: f64, span_mm: f64) -> DeformState {
        let k = self.sign_sharpness;
        let s = (k * phase.sin()).tanh() / k.tanh();
        let g = 0.5 * (self.twist_downstroke_deg_per_mm + self.twist_upstroke_deg_per_mm)
            + 0.5 * (self.twist_downstroke_deg_per_mm - self.twist_upstroke_deg_per_mm) * s;
        let camber_sign = if s >= 0.0 {
            s
        } else {
            self.camber_upstroke_factor * s
        };
        DeformState {
            stroke_sign: s,
            twist_deg_per_mm: g,
            camber_scale: self.camber_ratio * camber_sign,
            bend_mm: self.bend_amplitude_per_span
                * span_mm
                * (phase - PI / 2.0 - self.bend_lag_deg.to_radians()).cos(),
        }
    }

    /// The true section camber ratio κ(ξ) in state `st`.
    pub fn camber_ratio_at(&self, st: &DeformState, xi_mm: f64, span_mm: f64) -> f64 {
        st.camber_scale * (self.camber_weight_root - self.camber_weight_slope * xi_mm / span_mm)
    }
}

/// The deformation at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeformState {
    /// s(Θ) ∈ [−1, 1].
    pub stroke_sign: f64,
    /// g, °/mm.
    pub twist_deg_per_mm: f64,
    /// κ₁ times the stroke factor; κ(ξ) = camber_scale·w(ξ).
    pub camber_scale: f64,
    /// δ, mm.
    pub bend_mm: f64,
}

/// The deformed position (template frame, mm) of the flat-wing point (ξ, η), η measured from
/// the leading edge.
pub fn deformed_point(
    pf: &Planform,
    params: &DeformParams,
    st: &DeformState,
    xi: f64,
    eta: f64,
) -> Vector3<f64> {
    deformed_point_with_mean_chord(pf, params, st, xi, eta, pf.mean_chord_mm())
}

/// [`deformed_point`] with the planform's mean chord c̄ (mm, [`Planform::mean_chord_mm`], which
/// sets the leading-edge bow) computed once by the caller: the same numbers, bit for bit,
/// without the 2000-point quadrature per call (for dense evaluations of the truth).
pub fn deformed_point_with_mean_chord(
    pf: &Planform,
    params: &DeformParams,
    st: &DeformState,
    xi: f64,
    eta: f64,
    mean_chord_mm: f64,
) -> Vector3<f64> {
    let c = pf.chord(xi);
    let kappa = params.camber_ratio_at(st, xi, pf.span_mm);
    let z_c = if c > 0.0 {
        let e = (eta / c).clamp(0.0, 1.0);
        kappa * c * 6.75 * e * (1.0 - e) * (1.0 - e)
    } else {
        0.0
    };
    let (s, co) = (st.twist_deg_per_mm * xi).to_radians().sin_cos();
    // Positive Δψ lifts the leading edge relative to the trailing edge: (η, z) → (η·cos +
    // z·sin, −η·sin + z·cos).
    let y = eta * co + z_c * s;
    let z = -eta * s + z_c * co;
    let r = xi / pf.span_mm;
    Vector3::new(
        xi,
        pf.leading_edge_y_with_mean_chord(xi, mean_chord_mm) + y,
        z + st.bend_mm * r * r,
    )
}
