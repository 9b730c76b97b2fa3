//! The built-in "Kesel-like" corrugation profile (docs/method.md, "Mesosurface"; an engineering
//! assumption [A], not Kesel's data): longitudinal veins alternating ridge (+) and valley (−)
//! from the leading edge, strongest in the leading-edge complex and near the root.
//!
//! # Model
//! At span fraction u (= r̂) the peak-to-valley height of the leading-edge complex (C, Sc, R)
//! is A(u) (fraction of chord), linear between `stations` / `peak_to_valley` and held beyond
//! them. Vein k at chord position x_k (fraction of chord, from `veins`) gets the height
//!
//! ```text
//! z_k = s_k · a_k / 2,    s_k = +1, −1, +1, … (k = 0, 1, 2, …: C+, Sc−, R+, …)
//! a_k = A(u)                                              for x_k < aft_start
//! a_k = A(u) · aft_fraction · (1 − x_k)/(1 − aft_start)   for x_k ≥ aft_start
//! ```
//!
//! (aft folds a fraction of the leading-edge amplitude, decaying linearly to zero at the
//! trailing edge), and the pleat polyline P through (x_k, z_k) and (1, 0) (its first value held
//! ahead of the leading edge) is smoothed by a centred box of width w = `fillet` (fraction of
//! chord), which replaces every corner by a parabolic fillet of width w and leaves the straight
//! facets straight:
//!
//! ```text
//! Z(v; u) = (1/w) ∫_{v−w/2}^{v+w/2} P(t) dt,     h = c(u) · Z(v; u)  (mm)
//! ```
//!
//! computed exactly from the polyline's piecewise-quadratic antiderivative. The mean camber is
//! zero: camber comes from the flapping deformation, never from the map.

use serde::{Deserialize, Serialize};

use super::MesoError;

/// Parameters of the Kesel-like profile (defaults: docs/method.md, "Mesosurface").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ProceduralProfile {
    /// Vein positions x_k/c, increasing, in [0, 1).
    pub veins: Vec<f64>,
    /// Span fractions of the amplitude stations, increasing.
    pub stations: Vec<f64>,
    /// Peak-to-valley height of the leading-edge complex (fraction of chord) per station.
    pub peak_to_valley: Vec<f64>,
    /// Veins at or behind this chord fraction are aft folds.
    pub aft_start: f64,
    /// Aft-fold amplitude as a fraction of the leading-edge amplitude at `aft_start`.
    pub aft_fraction: f64,
    /// Fillet (box-smoothing) width, fraction of chord.
    pub fillet: f64,
}

impl Default for ProceduralProfile {
    fn default() -> Self {
        Self {
            veins: vec![0.00, 0.04, 0.10, 0.20, 0.30, 0.42, 0.56, 0.72, 0.86],
            stations: vec![0.3, 0.5, 0.7, 0.9],
            peak_to_valley: vec![0.07, 0.045, 0.025, 0.01],
            aft_start: 0.2,
            aft_fraction: 0.4,
            fillet: 0.025,
        }
    }
}

impl ProceduralProfile {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`MesoError::Invalid`] naming the field.
    pub fn validate(&self) -> Result<(), MesoError> {
        let invalid = |field, reason: &str| {
            Err(MesoError::Invalid {
                field,
                reason: reason.into(),
            })
        };
        let increasing = |v: &[f64]| v.windows(2).all(|w| w[0] < w[1]);
        if self.veins.is_empty()
            || !increasing(&self.veins)
            || self.veins.iter().any(|&x| !(0.0..1.0).contains(&x))
        {
            return invalid("veins", "must be increasing fractions of chord in [0, 1)");
        }
        if self.stations.is_empty()
            || self.stations.len() != self.peak_to_valley.len()
            || !increasing(&self.stations)
        {
            return invalid(
                "stations",
                "must be increasing, one per peak_to_valley value",
            );
        }
        if self.peak_to_valley.iter().any(|a| !a.is_finite()) {
            return invalid("peak_to_valley", "must be finite");
        }
        if !(0.0..1.0).contains(&self.aft_start) || !self.aft_fraction.is_finite() {
            return invalid("aft_start", "aft_start in [0, 1) and a finite aft_fraction");
        }
        if !(self.fillet >= 0.0 && self.fillet < 0.5) {
            return invalid("fillet", "must be in [0, 0.5)");
        }
        Ok(())
    }

    /// A(u): the leading-edge peak-to-valley height (fraction of chord) at span fraction u.
    pub fn amplitude(&self, u: f64) -> f64 {
        let pts: Vec<[f64; 2]> = self
            .stations
            .iter()
            .zip(&self.peak_to_valley)
            .map(|(&s, &a)| [s, a])
            .collect();
        super::profiles::polyline_at(&pts, u)
    }

    /// The unsmoothed pleat polyline P at span fraction u: (x/c, z/c) points.
    pub fn pleats(&self, u: f64) -> Vec<[f64; 2]> {
        let a = self.amplitude(u);
        let mut pts: Vec<[f64; 2]> = self
            .veins
            .iter()
            .enumerate()
            .map(|(k, &x)| {
                let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
                let ak = if x < self.aft_start {
                    a
                } else {
                    a * self.aft_fraction * (1.0 - x) / (1.0 - self.aft_start)
                };
                [x, sign * ak / 2.0]
            })
            .collect();
        pts.push([1.0, 0.0]);
        pts
    }

    /// Z(v; u) = z/c, the smoothed profile (module docs).
    pub fn z_over_c(&self, uv: [f64; 2]) -> f64 {
        let p = self.pleats(uv[0]);
        let v = uv[1];
        if self.fillet == 0.0 {
            return super::profiles::polyline_at(&p, v);
        }
        let h = self.fillet / 2.0;
        (antiderivative(&p, v + h) - antiderivative(&p, v - h)) / self.fillet
    }
}

/// ∫_{x₀}^{x} P(t) dt of the polyline P (end values held outside it), x₀ its first point.
fn antiderivative(p: &[[f64; 2]], x: f64) -> f64 {
    let first = p[0];
    if x <= first[0] {
        return (x - first[0]) * first[1];
    }
    let mut sum = 0.0;
    for w in p.windows(2) {
        let (a, b) = (w[0], w[1]);
        if x <= a[0] {
            return sum;
        }
        let end = x.min(b[0]);
        let z_end = a[1] + (end - a[0]) / (b[0] - a[0]) * (b[1] - a[1]);
        sum += (end - a[0]) * (a[1] + z_end) / 2.0; // trapezoid: exact for a linear piece
    }
    let last = p[p.len() - 1];
    if x > last[0] {
        sum += (x - last[0]) * last[1];
    }
    sum
}
