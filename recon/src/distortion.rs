//! Lens distortion: the Brown–Conrady / Bouguet model of easyWand, Argus, DLTdv and OpenCV,
//! and its inverse.
//!
//! # Model
//! With fx = f, fy = f·AR, normalised coordinates x = (u − cx)/fx, y = (v − cy)/fy and
//! r² = x² + y², an ideal (undistorted) point maps to the observed (distorted) one by
//!
//! ```text
//! x_d = x·(1 + k1·r² + k2·r⁴ + k3·r⁶) + 2·p1·x·y + p2·(r² + 2x²)
//! y_d = y·(1 + k1·r² + k2·r⁴ + k3·r⁶) + p1·(r² + 2y²) + 2·p2·x·y
//! ```
//!
//! and u_d = cx + fx·x_d, v_d = cy + fy·y_d. DLT coefficients from easyWand and Argus are only
//! valid for points undistorted with the same profile.
//!
//! Undistortion inverts this by Newton's method with the analytic 2×2 Jacobian, to
//! [`UNDISTORT_TOLERANCE_PX`] in the observed image, and fails loudly when it does not get
//! there (DLTdv runs 3 fixed-point iterations and never checks).
//!
//! # Units
//! u, v, cx, cy, f in px (the profile's image convention); k1, k2, k3, p1, p2 unitless
//! (normalised coordinates).
//!
//! # References
//! - Brown (1966), *Decentering distortion of lenses*, Photogramm. Eng. 32:444–462.
//! - Bouguet, *Camera Calibration Toolbox for Matlab* (the [k1 k2 p1 p2 k3] ordering).
//! - docs/method.md, "Cameras and calibration" (lens distortion).

use nalgebra::{Matrix2, Vector2};

/// The undistortion's target: |distort(undistort(p)) − p| below this, px.
pub const UNDISTORT_TOLERANCE_PX: f64 = 1e-10;
/// Newton iterations before giving up; from the observed point as a start, real lenses need 3–6.
pub const UNDISTORT_MAX_ITERATIONS: usize = 50;

/// One camera's intrinsics and distortion, as a 12-column profile row holds them.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CameraProfile {
    /// Camera number, 1-based, as written.
    pub camera: u32,
    /// Focal length f, px.
    pub focal_px: f64,
    /// Image width, px.
    pub width_px: f64,
    /// Image height, px.
    pub height_px: f64,
    /// Principal point u, px.
    pub cx_px: f64,
    /// Principal point v, px.
    pub cy_px: f64,
    /// Pixel aspect ratio AR: fy = f·AR.
    pub aspect_ratio: f64,
    /// Radial r² coefficient.
    pub k1: f64,
    /// Radial r⁴ coefficient.
    pub k2: f64,
    /// Tangential coefficient p1 (t1).
    pub p1: f64,
    /// Tangential coefficient p2 (t2).
    pub p2: f64,
    /// Radial r⁶ coefficient.
    pub k3: f64,
}

/// Undistortion did not converge.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DistortionError {
    /// Newton's method stopped short of [`UNDISTORT_TOLERANCE_PX`] (the point lies beyond the
    /// fold of the distortion polynomial, or the profile is implausible).
    #[error(
        "undistortion of ({u}, {v}) px did not converge: residual {residual_px:e} px after {iterations} iterations"
    )]
    NoConvergence {
        /// Observed u, px.
        u: f64,
        /// Observed v, px.
        v: f64,
        /// Remaining |distort(x) − observed|, px.
        residual_px: f64,
        /// Iterations run.
        iterations: usize,
    },
    /// The only preimage found lies beyond the fold of the distortion polynomial, where the
    /// model no longer describes the lens (the observed point is outside its valid field).
    #[error("({u}, {v}) px lies beyond the fold of the distortion model")]
    BeyondFold {
        /// Observed u, px.
        u: f64,
        /// Observed v, px.
        v: f64,
    },
}

impl CameraProfile {
    /// fy = f·AR, px.
    fn fy(&self) -> f64 {
        self.focal_px * self.aspect_ratio
    }

    /// Whether every distortion coefficient is zero (undistortion is then the identity).
    pub fn is_identity(&self) -> bool {
        [self.k1, self.k2, self.k3, self.p1, self.p2]
            .iter()
            .all(|&k| k == 0.0)
    }

    /// The distortion in normalised coordinates and its Jacobian ∂(x_d, y_d)/∂(x, y).
    fn model(&self, x: f64, y: f64) -> (Vector2<f64>, Matrix2<f64>) {
        let (k1, k2, k3, p1, p2) = (self.k1, self.k2, self.k3, self.p1, self.p2);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        // g = ∂radial/∂(r²)·2, so ∂radial/∂x = g·x.
        let g = 2.0 * k1 + r2 * (4.0 * k2 + 6.0 * k3 * r2);
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        let j = Matrix2::new(
            radial + g * x * x + 2.0 * p1 * y + 6.0 * p2 * x,
            g * x * y + 2.0 * p1 * x + 2.0 * p2 * y,
            g * x * y + 2.0 * p1 * x + 2.0 * p2 * y,
            radial + g * y * y + 6.0 * p1 * y + 2.0 * p2 * x,
        );
        (Vector2::new(xd, yd), j)
    }

    /// Whether normalised (x, y) lies inside the fold of the radial polynomial.
    fn within_fold(&self, x: f64, y: f64) -> bool {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let g = 2.0 * self.k1 + r2 * (4.0 * self.k2 + 6.0 * self.k3 * r2);
        radial > 0.0 && radial + g * r2 > 0.0
    }

    /// Applies the distortion: ideal px → observed px.
    ///
    /// # Units
    /// px in, px out.
    pub fn distort(&self, uv: &Vector2<f64>) -> Vector2<f64> {
        let (fx, fy) = (self.focal_px, self.fy());
        let (d, _) = self.model((uv.x - self.cx_px) / fx, (uv.y - self.cy_px) / fy);
        Vector2::new(self.cx_px + fx * d.x, self.cy_px + fy * d.y)
    }

    /// [`CameraProfile::distort`] and its Jacobian ∂(u_d, v_d)/∂(u, v) (dimensionless):
    /// diag(fx, fy) · ∂(x_d, y_d)/∂(x, y) · diag(1/fx, 1/fy).
    pub fn distort_with_jacobian(&self, uv: &Vector2<f64>) -> (Vector2<f64>, Matrix2<f64>) {
        let (fx, fy) = (self.focal_px, self.fy());
        let (d, j) = self.model((uv.x - self.cx_px) / fx, (uv.y - self.cy_px) / fy);
        let jac = Matrix2::new(
            j[(0, 0)],
            j[(0, 1)] * fx / fy,
            j[(1, 0)] * fy / fx,
            j[(1, 1)],
        );
        (
            Vector2::new(self.cx_px + fx * d.x, self.cy_px + fy * d.y),
            jac,
        )
    }

    /// Removes the distortion: observed px → ideal px, to [`UNDISTORT_TOLERANCE_PX`].
    ///
    /// # Units
    /// px in, px out.
    ///
    /// # Errors
    /// [`DistortionError::NoConvergence`] if Newton's method does not reach the tolerance in
    /// [`UNDISTORT_MAX_ITERATIONS`] steps.
    pub fn undistort(&self, uv: &Vector2<f64>) -> Result<Vector2<f64>, DistortionError> {
        if self.is_identity() {
            return Ok(*uv);
        }
        let (fx, fy) = (self.focal_px, self.fy());
        let target = Vector2::new((uv.x - self.cx_px) / fx, (uv.y - self.cy_px) / fy);
        let scale = Vector2::new(fx, fy);
        let mut x = target;
        let mut residual_px = f64::INFINITY;
        for it in 0..UNDISTORT_MAX_ITERATIONS {
            let (d, j) = self.model(x.x, x.y);
            let r = d - target;
            residual_px = r.component_mul(&scale).norm();
            if residual_px < UNDISTORT_TOLERANCE_PX {
                // Between the centre and the fold the radial map r ↦ r·radial(r) rises
                // (radial > 0 and d(r·radial)/dr = radial + r²·g > 0); a root past it is not
                // the physical preimage even when it solves the equations.
                if !self.within_fold(x.x, x.y) {
                    return Err(DistortionError::BeyondFold { u: uv.x, v: uv.y });
                }
                return Ok(Vector2::new(self.cx_px + fx * x.x, self.cy_px + fy * x.y));
            }
            let Some(step) = j.lu().solve(&r) else {
                return Err(DistortionError::NoConvergence {
                    u: uv.x,
                    v: uv.y,
                    residual_px,
                    iterations: it,
                });
            };
            x -= step;
            if !x.iter().all(|v| v.is_finite()) {
                break;
            }
        }
        Err(DistortionError::NoConvergence {
            u: uv.x,
            v: uv.y,
            residual_px,
            iterations: UNDISTORT_MAX_ITERATIONS,
        })
    }
}

#[cfg(test)]
mod tests;
