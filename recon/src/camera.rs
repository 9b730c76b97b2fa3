//! The 11-parameter direct linear transformation (DLT) camera model.
//!
//! A world point X = (X, Y, Z) in mm maps to image coordinates (u, v) in px by
//!
//! ```text
//! u = (L1·X + L2·Y + L3·Z + L4) / (L9·X + L10·Y + L11·Z + 1)
//! v = (L5·X + L6·Y + L7·Z + L8) / (L9·X + L10·Y + L11·Z + 1)
//! ```
//!
//! which is the 3×4 projection matrix P = [[L1 L2 L3 L4], [L5 L6 L7 L8], [L9 L10 L11 1]]
//! normalised so that P₃₄ = 1. The coefficients are in the trial's image convention
//! (METHOD.md, "Units and frames").
//!
//! # References
//! - Abdel-Aziz & Karara (1971), *Direct linear transformation from comparator coordinates
//!   into object space coordinates in close-range photogrammetry*.
//! - Hartley & Zisserman (2003), *Multiple View Geometry*, 2nd ed., §6.1 (finite cameras).

use nalgebra::{Matrix3, Matrix3x4, Vector2, Vector3};

/// One camera's 11 DLT coefficients L1…L11, as DLTdv, easyWand and Argus write them.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Dlt {
    /// L1…L11, in order.
    pub l: [f64; 11],
}

impl Dlt {
    /// Wraps coefficients read from a file, exactly as written.
    pub fn from_coefficients(l: [f64; 11]) -> Self {
        Self { l }
    }

    /// The DLT of a pinhole camera with intrinsics `k` (px), world-to-camera rotation `r` and
    /// centre `c` (mm): P = K·R·[I | −C], rescaled so that P₃₄ = 1.
    ///
    /// # Panics
    /// If P₃₄ is zero, i.e. the world origin lies in the camera's principal plane, where the
    /// 11-parameter form cannot represent the camera.
    pub fn from_pinhole(k: &Matrix3<f64>, r: &Matrix3<f64>, c: &Vector3<f64>) -> Self {
        let kr = k * r;
        let t = -(kr * c);
        let mut p = Matrix3x4::zeros();
        p.fixed_view_mut::<3, 3>(0, 0).copy_from(&kr);
        p.set_column(3, &t);
        Self::from_matrix(&p)
    }

    /// The DLT of a 3×4 projection matrix, rescaled so that P₃₄ = 1.
    ///
    /// # Panics
    /// If P₃₄ is zero (see [`Dlt::from_pinhole`]).
    pub fn from_matrix(p: &Matrix3x4<f64>) -> Self {
        let s = p[(2, 3)];
        assert!(
            s != 0.0,
            "P34 = 0: the 11-parameter DLT cannot represent this camera"
        );
        let p = p / s;
        Self {
            l: [
                p[(0, 0)],
                p[(0, 1)],
                p[(0, 2)],
                p[(0, 3)],
                p[(1, 0)],
                p[(1, 1)],
                p[(1, 2)],
                p[(1, 3)],
                p[(2, 0)],
                p[(2, 1)],
                p[(2, 2)],
            ],
        }
    }

    /// The 3×4 projection matrix P with P₃₄ = 1.
    pub fn matrix(&self) -> Matrix3x4<f64> {
        let l = &self.l;
        Matrix3x4::new(
            l[0], l[1], l[2], l[3], l[4], l[5], l[6], l[7], l[8], l[9], l[10], 1.0,
        )
    }

    /// Projects a world point (mm) to image coordinates (px).
    ///
    /// Returns `None` when the denominator L9·X + L10·Y + L11·Z + 1 is zero (the point lies in
    /// the camera's principal plane). Points behind the camera still project; use
    /// [`Dlt::depth_sign`] to tell.
    pub fn project(&self, x: &Vector3<f64>) -> Option<Vector2<f64>> {
        let l = &self.l;
        let w = l[8] * x.x + l[9] * x.y + l[10] * x.z + 1.0;
        if w == 0.0 {
            return None;
        }
        Some(Vector2::new(
            (l[0] * x.x + l[1] * x.y + l[2] * x.z + l[3]) / w,
            (l[4] * x.x + l[5] * x.y + l[6] * x.z + l[7]) / w,
        ))
    }

    /// The denominator w = L9·X + L10·Y + L11·Z + 1, whose sign tells which side of the
    /// camera's principal plane `x` is on (the same sign as for every point the camera sees).
    pub fn depth_sign(&self, x: &Vector3<f64>) -> f64 {
        let l = &self.l;
        l[8] * x.x + l[9] * x.y + l[10] * x.z + 1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// A camera 1500 mm down the −Z axis looking at the origin, f = 7700 px, centre (512, 512).
    fn camera() -> (Matrix3<f64>, Matrix3<f64>, Vector3<f64>) {
        let k = Matrix3::new(7700.0, 0.0, 512.0, 0.0, 7700.0, 512.0, 0.0, 0.0, 1.0);
        (k, Matrix3::identity(), Vector3::new(0.0, 0.0, -1500.0))
    }

    #[test]
    fn pinhole_projects_like_k_r_c() {
        let (k, r, c) = camera();
        let dlt = Dlt::from_pinhole(&k, &r, &c);
        let x = Vector3::new(10.0, -5.0, 20.0);
        let uv = dlt.project(&x).unwrap();
        let z = x.z - c.z;
        assert_relative_eq!(uv.x, 512.0 + 7700.0 * x.x / z, epsilon = 1e-9);
        assert_relative_eq!(uv.y, 512.0 + 7700.0 * x.y / z, epsilon = 1e-9);
    }

    #[test]
    fn matrix_round_trips() {
        let (k, r, c) = camera();
        let dlt = Dlt::from_pinhole(&k, &r, &c);
        assert_eq!(Dlt::from_matrix(&dlt.matrix()), dlt);
    }
}
