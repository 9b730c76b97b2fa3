//! Whether an operator can see a marker in a view.
//!
//! # Model (docs/method.md, "Synthetic trials"; an assumption)
//! A marker at X with unit surface normal n is hidden from a camera with centre C when
//! 1. the wing is within 15° of edge-on: |n · (X − C)/|X − C|| < sin 15°;
//! 2. the segment C → X passes through another wing (a triangle of its dense true surface,
//!    Möller–Trumbore) or through the body (its ellipsoids) before reaching X;
//! 3. its projection falls outside the image.
//!
//! Wings are translucent in the rendered frames, but an operator cannot tell a marker seen
//! through another wing from one on it, so such markers count as hidden.
//!
//! # References
//! - Möller & Trumbore (1997), *Fast, minimum storage ray-triangle intersection*, J. Graphics
//!   Tools 2(1):21.

use nalgebra::{Matrix3, Vector3};

/// Edge-on threshold: a wing within this angle of edge-on hides its markers, degrees.
pub const EDGE_ON_DEG: f64 = 15.0;

/// Whether the view direction `ray` (unit) meets the surface normal `normal` (unit) too
/// obliquely to see the marker.
pub fn is_edge_on(ray: &Vector3<f64>, normal: &Vector3<f64>) -> bool {
    ray.dot(normal).abs() < EDGE_ON_DEG.to_radians().sin()
}

/// Ray parameter t ∈ (0, 1) at which the segment `from + t·(to − from)` crosses triangle
/// `tri`, if it does (Möller–Trumbore; no culling).
pub fn segment_hits_triangle(
    from: &Vector3<f64>,
    to: &Vector3<f64>,
    tri: &[Vector3<f64>; 3],
) -> Option<f64> {
    let d = to - from;
    let e1 = tri[1] - tri[0];
    let e2 = tri[2] - tri[0];
    let p = d.cross(&e2);
    let det = e1.dot(&p);
    if det.abs() < 1e-12 {
        return None;
    }
    let inv = 1.0 / det;
    let s = from - tri[0];
    let u = s.dot(&p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(&e1);
    let v = d.dot(&q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(&q) * inv;
    (t > 0.0 && t < 1.0).then_some(t)
}

/// An ellipsoid {x : |A⁻¹(x − centre)| ≤ 1}, A = rotation · diag(radii).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ellipsoid {
    pub centre: Vector3<f64>,
    /// Columns: the semi-axes (world mm).
    pub axes: Matrix3<f64>,
}

impl Ellipsoid {
    /// Whether the segment `from → to` enters the ellipsoid for some t ∈ (0, 1 − `margin`).
    pub fn blocks_segment(&self, from: &Vector3<f64>, to: &Vector3<f64>, margin: f64) -> bool {
        let Some(inv) = self.axes.try_inverse() else {
            return false;
        };
        let o = inv * (from - self.centre);
        let d = inv * (to - from);
        // |o + t·d|² = 1.
        let a = d.norm_squared();
        let b = 2.0 * o.dot(&d);
        let c = o.norm_squared() - 1.0;
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 || a == 0.0 {
            return false;
        }
        let sq = disc.sqrt();
        let t0 = (-b - sq) / (2.0 * a);
        let t1 = (-b + sq) / (2.0 * a);
        t1 > 0.0 && t0 < 1.0 - margin
    }
}
