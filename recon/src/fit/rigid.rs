//! Weighted Kabsch/Umeyama alignment: the rotation R and translation t minimizing
//! `Σ wᵢ ‖R sᵢ + t − dᵢ‖²` (no scale).
//!
//! # Formula
//! With weighted centroids s̄ = Σwᵢsᵢ/Σwᵢ, d̄ likewise, and the cross-covariance
//! `H = Σ wᵢ (sᵢ − s̄)(dᵢ − d̄)ᵀ = U Σ Vᵀ`, the optimum is `R = V diag(1, 1, det(V Uᵀ)) Uᵀ`
//! (the sign fix keeps R a proper rotation when the best orthogonal map is a reflection) and
//! `t = d̄ − R s̄`.
//!
//! # Degeneracy
//! R is unique only when the centred sources are not collinear: the second singular value of
//! H's source side must be positive. [`kabsch`] checks the spread of the centred source and
//! destination clouds (second largest singular value of the weighted, centred point matrix)
//! against [`COLLINEAR_TOLERANCE_MM`] and reports [`RigidError::Collinear`] otherwise.
//!
//! # Units
//! Points in mm; R dimensionless, t in mm.
//!
//! # References
//! - Kabsch (1976), Acta Cryst. A32:922; Kabsch (1978), Acta Cryst. A34:827 (the sign fix).
//! - Umeyama (1991), IEEE TPAMI 13(4):376, eqs 38–42 (the SVD form used here, without scale).

use nalgebra::{Matrix3, Vector3};

/// Below this (mm, the RMS distance of the points from their best-fit line) a point set is
/// treated as collinear: a rotation about that line is then undetermined. 1 µm is far below
/// the 3.6 × 5.3 mm marker grid and far above rounding on wing-sized coordinates.
pub const COLLINEAR_TOLERANCE_MM: f64 = 1e-3;

/// A proper rigid motion `x ↦ R x + t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidTransform {
    pub rotation: Matrix3<f64>,
    /// mm.
    pub translation: Vector3<f64>,
}

impl RigidTransform {
    /// The identity motion.
    pub fn identity() -> Self {
        Self {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// `R x + t`.
    pub fn apply(&self, x: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * x + self.translation
    }
}

/// Why no rigid alignment exists.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RigidError {
    /// Fewer than 3 points with positive weight.
    #[error("rigid alignment needs at least 3 weighted points, got {got}")]
    TooFewPoints { got: usize },
    /// The points lie on a line (to within [`COLLINEAR_TOLERANCE_MM`]).
    #[error("the points are collinear (spread {spread_mm:.2e} mm off their line)")]
    Collinear { spread_mm: f64 },
}

/// The RMS distance (mm) of weighted points from their best-fit line: the second singular value
/// of the weighted centred point matrix over √Σw.
pub(crate) fn line_spread_mm(points: &[Vector3<f64>], weights: &[f64]) -> f64 {
    let wsum: f64 = weights.iter().sum();
    if wsum <= 0.0 {
        return 0.0;
    }
    let c = points
        .iter()
        .zip(weights)
        .fold(Vector3::zeros(), |a, (p, &w)| a + w * p)
        / wsum;
    let mut m = Matrix3::zeros();
    for (p, &w) in points.iter().zip(weights) {
        let d = p - c;
        m += w * d * d.transpose();
    }
    // Eigenvalues of the scatter matrix are the squared singular values; sorted descending.
    let mut ev: Vec<f64> = m.symmetric_eigenvalues().iter().copied().collect();
    ev.sort_by(|a, b| b.total_cmp(a));
    (ev[1].max(0.0) / wsum).sqrt()
}

/// Weighted Kabsch: the proper rigid motion taking `source` onto `dest` in least squares.
///
/// # Units
/// mm in, mm out.
///
/// # Errors
/// [`RigidError::TooFewPoints`] with fewer than 3 points of positive weight;
/// [`RigidError::Collinear`] when the source or destination points are collinear.
///
/// # Panics
/// If the three slices differ in length.
pub fn kabsch(
    source: &[Vector3<f64>],
    dest: &[Vector3<f64>],
    weights: &[f64],
) -> Result<RigidTransform, RigidError> {
    assert!(source.len() == dest.len() && dest.len() == weights.len());
    let got = weights.iter().filter(|&&w| w > 0.0).count();
    if got < 3 {
        return Err(RigidError::TooFewPoints { got });
    }
    let spread_mm = line_spread_mm(source, weights).min(line_spread_mm(dest, weights));
    if spread_mm < COLLINEAR_TOLERANCE_MM {
        return Err(RigidError::Collinear { spread_mm });
    }
    let wsum: f64 = weights.iter().sum();
    let centroid = |pts: &[Vector3<f64>]| {
        pts.iter()
            .zip(weights)
            .fold(Vector3::zeros(), |a, (p, &w)| a + w * p)
            / wsum
    };
    let (sc, dc) = (centroid(source), centroid(dest));
    let mut h = Matrix3::zeros();
    for ((s, d), &w) in source.iter().zip(dest).zip(weights) {
        h += w * (s - sc) * (d - dc).transpose();
    }
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u.expect("requested"), svd.v_t.expect("requested"));
    let v = v_t.transpose();
    // Umeyama eq. 39: flip the axis of the smallest singular value if V Uᵀ is a reflection.
    // nalgebra's SVD does not sort singular values, so find the smallest one.
    let s = svd.singular_values;
    let k = (0..3)
        .min_by(|&a, &b| s[a].total_cmp(&s[b]))
        .expect("3 values");
    let mut d = Matrix3::identity();
    if (v * u.transpose()).determinant() < 0.0 {
        d[(k, k)] = -1.0;
    }
    let rotation = v * d * u.transpose();
    Ok(RigidTransform {
        rotation,
        translation: dc - rotation * sc,
    })
}
