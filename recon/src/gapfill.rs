//! Gap filling through time: per marker and coordinate, a natural cubic spline through the
//! observed samples, evaluated only inside interior gaps of at most `max_gap` frames; never
//! extrapolated past the first or last observation. Every sample carries its [`Provenance`].
//!
//! # Model
//! With observed frames t₀ < t₁ < … < t_m and values y_i, the natural cubic spline S is the C²
//! piecewise cubic with S(t_i) = y_i and S″(t₀) = S″(t_m) = 0. Its second derivatives M_i solve
//! the tridiagonal system
//!
//! ```text
//! h_{i−1}·M_{i−1} + 2(h_{i−1} + h_i)·M_i + h_i·M_{i+1} = 6·((y_{i+1} − y_i)/h_i − (y_i − y_{i−1})/h_{i−1})
//! ```
//!
//! (h_i = t_{i+1} − t_i), solved by the Thomas algorithm, and on [t_i, t_{i+1}] with a = t_{i+1} − t,
//! b = t − t_i: S(t) = (M_i·a³ + M_{i+1}·b³)/(6h_i) + (y_i/h_i − M_i·h_i/6)·a + (y_{i+1}/h_i − M_{i+1}·h_i/6)·b.
//! Two observations give the straight line.
//!
//! Hand-written rather than a crate: the `splines` crate (5.0) offers Catmull-Rom and Bézier
//! keys, which are only C¹ and need extra keys beyond the ends, not the natural C² spline
//! through all samples that docs/method.md describes; the solver is twenty lines.
//!
//! # Units
//! Time in frames (the sample index); values in whatever unit they come in (mm for xyz).
//!
//! # References
//! - de Boor (1978), *A Practical Guide to Splines*, ch. IV (cubic spline interpolation).
//! - docs/method.md, "Gap filling" (default `max_gap` 10).

use nalgebra::Vector3;

/// The default (docs/method.md, "Gap filling"): gaps of at most 10 frames are filled.
pub const DEFAULT_MAX_GAP: usize = 10;

/// Where a sample's value comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Provenance {
    /// Triangulated from clicks.
    Observed,
    /// Filled by the spline inside an interior gap ≤ `max_gap`.
    Interpolated,
    /// No value: outside the observed span, or in a gap longer than `max_gap`.
    Missing,
}

/// One marker's trajectory after gap filling.
#[derive(Debug, Clone, PartialEq)]
pub struct FilledTrack {
    /// Per frame, mm; `None` where [`Provenance::Missing`].
    pub points: Vec<Option<Vector3<f64>>>,
    /// Per frame.
    pub provenance: Vec<Provenance>,
}

impl FilledTrack {
    /// Interpolated marker-moments over all marker-moments with a value:
    /// interpolated / (observed + interpolated); 0 when there are none.
    pub fn interpolated_fraction(&self) -> f64 {
        interpolated_fraction(&self.provenance)
    }
}

/// interpolated / (observed + interpolated) over `provenance` (0 when both are 0): the fraction
/// of reported values that the spline supplied (the paper reports 4.8 %).
pub fn interpolated_fraction(provenance: &[Provenance]) -> f64 {
    let interp = provenance
        .iter()
        .filter(|p| **p == Provenance::Interpolated)
        .count();
    let observed = provenance
        .iter()
        .filter(|p| **p == Provenance::Observed)
        .count();
    if interp + observed == 0 {
        0.0
    } else {
        interp as f64 / (interp + observed) as f64
    }
}

/// Which samples are filled: Observed where `present`, Interpolated in interior gaps of at most
/// `max_gap` frames, Missing elsewhere.
fn provenance(present: impl Iterator<Item = bool>, max_gap: usize) -> Vec<Provenance> {
    let mut out: Vec<Provenance> = present
        .map(|p| {
            if p {
                Provenance::Observed
            } else {
                Provenance::Missing
            }
        })
        .collect();
    let mut last: Option<usize> = None;
    for i in 0..out.len() {
        if out[i] != Provenance::Observed {
            continue;
        }
        if let Some(l) = last {
            let gap = i - l - 1;
            if gap > 0 && gap <= max_gap {
                out[l + 1..i].fill(Provenance::Interpolated);
            }
        }
        last = Some(i);
    }
    out
}

/// Fills one coordinate's gaps. Returns (value, provenance) per sample; the value is NaN where
/// Missing.
///
/// # Units
/// Samples one frame apart; values in any unit.
pub fn fill_gaps(samples: &[Option<f64>], max_gap: usize) -> Vec<(f64, Provenance)> {
    let prov = provenance(
        samples.iter().map(|s| s.is_some_and(f64::is_finite)),
        max_gap,
    );
    let (t, y): (Vec<f64>, Vec<f64>) = samples
        .iter()
        .enumerate()
        .filter_map(|(i, s)| s.filter(|v| v.is_finite()).map(|v| (i as f64, v)))
        .unzip();
    let spline = NaturalSpline::new(&t, &y);
    prov.iter()
        .enumerate()
        .map(|(i, p)| match p {
            Provenance::Observed => (samples[i].unwrap_or(f64::NAN), *p),
            Provenance::Interpolated => {
                (spline.as_ref().map_or(f64::NAN, |s| s.eval(i as f64)), *p)
            }
            Provenance::Missing => (f64::NAN, *p),
        })
        .collect()
}

/// Fills one marker's 3D trajectory, a spline per coordinate over the frames where the marker
/// was reconstructed.
pub fn fill_track(track: &[Option<Vector3<f64>>], max_gap: usize) -> FilledTrack {
    let coord = |k: usize| -> Vec<(f64, Provenance)> {
        let s: Vec<Option<f64>> = track.iter().map(|p| p.map(|p| p[k])).collect();
        fill_gaps(&s, max_gap)
    };
    let (x, y, z) = (coord(0), coord(1), coord(2));
    let provenance: Vec<Provenance> = x.iter().map(|(_, p)| *p).collect();
    let points = (0..track.len())
        .map(|i| {
            (provenance[i] != Provenance::Missing).then(|| Vector3::new(x[i].0, y[i].0, z[i].0))
        })
        .collect();
    FilledTrack { points, provenance }
}

/// A natural cubic spline through (t_i, y_i), t strictly increasing.
struct NaturalSpline<'a> {
    t: &'a [f64],
    y: &'a [f64],
    /// Second derivatives at the knots.
    m: Vec<f64>,
}

impl<'a> NaturalSpline<'a> {
    /// `None` with fewer than 2 knots.
    fn new(t: &'a [f64], y: &'a [f64]) -> Option<Self> {
        let n = t.len();
        if n < 2 {
            return None;
        }
        let mut m = vec![0.0; n];
        if n > 2 {
            // Thomas algorithm on the n − 2 interior equations (M₀ = M_{n−1} = 0).
            let h: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
            let k = n - 2;
            let mut c = vec![0.0; k];
            let mut d = vec![0.0; k];
            for i in 0..k {
                let (h0, h1) = (h[i], h[i + 1]);
                let rhs = 6.0 * ((y[i + 2] - y[i + 1]) / h1 - (y[i + 1] - y[i]) / h0);
                let diag = 2.0 * (h0 + h1);
                if i == 0 {
                    c[i] = h1 / diag;
                    d[i] = rhs / diag;
                } else {
                    let denom = diag - h0 * c[i - 1];
                    c[i] = h1 / denom;
                    d[i] = (rhs - h0 * d[i - 1]) / denom;
                }
            }
            for i in (0..k).rev() {
                m[i + 1] = d[i] - if i + 1 < k { c[i] * m[i + 2] } else { 0.0 };
            }
        }
        Some(Self { t, y, m })
    }

    fn eval(&self, x: f64) -> f64 {
        let (t, y, m) = (self.t, self.y, &self.m);
        // The interval [t_i, t_{i+1}] holding x (x lies strictly inside the span here).
        let i = t.partition_point(|&ti| ti <= x).clamp(1, t.len() - 1) - 1;
        let h = t[i + 1] - t[i];
        let a = t[i + 1] - x;
        let b = x - t[i];
        (m[i] * a * a * a + m[i + 1] * b * b * b) / (6.0 * h)
            + (y[i] / h - m[i] * h / 6.0) * a
            + (y[i + 1] / h - m[i + 1] * h / 6.0) * b
    }
}

#[cfg(test)]
mod tests;
