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
//! (docs/method.md, "Cameras and calibration").
//!
//! Besides projection this module holds the camera centre C (the null vector of P), the RQ
//! decomposition P ∝ K·R·[I | −C] into intrinsics and rotation, and the image conventions with
//! the affine maps between them (docs/method.md, "Cameras and calibration").
//!
//! # References
//! - Abdel-Aziz & Karara (1971), *Direct linear transformation from comparator coordinates
//!   into object space coordinates in close-range photogrammetry*.
//! - Hartley & Zisserman (2003), *Multiple View Geometry*, 2nd ed., §6.1 (finite cameras).

use nalgebra::{Matrix2x3, Matrix3, Matrix3x4, Vector2, Vector3};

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

    /// The 2×3 Jacobian ∂(u, v)/∂(X, Y, Z) of [`Dlt::project`] at `x`, in px/mm, together with
    /// the projection itself.
    ///
    /// ∂u/∂X_i = (L_i − u·L_{8+i})/w and ∂v/∂X_i = (L_{4+i} − v·L_{8+i})/w, w the denominator.
    /// Returns `None` where w = 0.
    pub fn project_with_jacobian(
        &self,
        x: &Vector3<f64>,
    ) -> Option<(Vector2<f64>, Matrix2x3<f64>)> {
        let l = &self.l;
        let w = self.depth_sign(x);
        if w == 0.0 {
            return None;
        }
        let u = (l[0] * x.x + l[1] * x.y + l[2] * x.z + l[3]) / w;
        let v = (l[4] * x.x + l[5] * x.y + l[6] * x.z + l[7]) / w;
        let j = Matrix2x3::new(
            (l[0] - u * l[8]) / w,
            (l[1] - u * l[9]) / w,
            (l[2] - u * l[10]) / w,
            (l[4] - v * l[8]) / w,
            (l[5] - v * l[9]) / w,
            (l[6] - v * l[10]) / w,
        );
        Some((Vector2::new(u, v), j))
    }

    /// The camera centre C in mm: the solution of [L1 L2 L3; L5 L6 L7; L9 L10 L11]·C =
    /// −[L4; L8; 1], i.e. the right null vector of P.
    ///
    /// Returns `None` when the left 3×3 block is singular (a camera at infinity, which no
    /// calibrated DLT of a real camera is).
    ///
    /// # References
    /// Hartley & Zisserman (2003) §6.2.4, "camera centre"; DLTdv's `DLTcameraPosition.m`
    /// solves the same system.
    pub fn centre(&self) -> Option<Vector3<f64>> {
        let p = self.matrix();
        let m: Matrix3<f64> = p.fixed_view::<3, 3>(0, 0).into_owned();
        m.lu()
            .solve(&(-p.column(3)))
            .filter(|c| c.iter().all(|v| v.is_finite()))
    }

    /// Decomposes the camera into intrinsics K, a proper rotation R (world → camera) and centre
    /// C with P ∝ K·R·[I | −C], by an RQ decomposition of the left 3×3 block of P.
    ///
    /// Sign convention: K₁₁ > 0, K₃₃ = 1 and det R = +1, which leaves the sign of K₂₂ free.
    /// Because P₃₄ = 1 > 0, the world origin has positive depth; points on the origin's side of
    /// the principal plane are in front of the camera. K₂₂ > 0 for a y-down image (origin
    /// upper-left) and K₂₂ < 0 for a y-up image (origin lower-left, DLTdv ≤ 7, Argus).
    ///
    /// Returns `None` for a singular left block (see [`Dlt::centre`]).
    ///
    /// # Units
    /// Focal lengths, principal point and skew in px; centre in mm; rotation unitless.
    ///
    /// # References
    /// Hartley & Zisserman (2003) §6.2.4 and appendix A4.1.1 (RQ by Givens rotations; here by a
    /// QR of the row-reversed transpose, which is equivalent).
    pub fn decompose(&self) -> Option<Decomposition> {
        let p = self.matrix();
        let m: Matrix3<f64> = p.fixed_view::<3, 3>(0, 0).into_owned();
        let centre = self.centre()?;
        // RQ of M from QR of (J·M)ᵀ, J the row-reversal permutation: (J M)ᵀ = Q₀R₀ gives
        // M = (J R₀ᵀ J)(J Q₀ᵀ), an upper-triangular times an orthogonal matrix.
        let j = Matrix3::new(0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0);
        let qr = (j * m).transpose().qr();
        let mut k = j * qr.r().transpose() * j;
        let mut r = j * qr.q().transpose();
        // Fix signs: D = diag(s1, s2, s3) with D² = I, K ← K·D, R ← D·R.
        let s1 = k[(0, 0)].signum();
        let s3 = k[(2, 2)].signum();
        let s2 = r.determinant().signum() * s1 * s3;
        let d = Matrix3::from_diagonal(&Vector3::new(s1, s2, s3));
        k *= d;
        r = d * r;
        if k[(2, 2)] == 0.0 || !k.iter().all(|v| v.is_finite()) {
            return None;
        }
        k /= k[(2, 2)];
        let fu = k[(0, 0)];
        let fv = k[(1, 1)];
        Some(Decomposition {
            centre_mm: centre.into(),
            focal_u_px: fu,
            focal_v_px: fv,
            principal_distance_px: 0.5 * (fu.abs() + fv.abs()),
            principal_point_px: [k[(0, 2)], k[(1, 2)]],
            skew_px: k[(0, 1)],
            aspect_ratio: fv.abs() / fu,
            rotation: [
                [r[(0, 0)], r[(0, 1)], r[(0, 2)]],
                [r[(1, 0)], r[(1, 1)], r[(1, 2)]],
                [r[(2, 0)], r[(2, 1)], r[(2, 2)]],
            ],
        })
    }

    /// The same camera in another image convention: P' = T·P rescaled so that P'₃₄ = 1, T the
    /// affine map of [`ImageConvention::transform`].
    ///
    /// # Units
    /// `height_px`: the image height in px, needed when the origin moves between top and bottom.
    pub fn converted(&self, from: ImageConvention, to: ImageConvention, height_px: f64) -> Self {
        let t = from.transform(to, height_px);
        Self::from_matrix(&(t * self.matrix()))
    }
}

/// The intrinsics and extrinsics of a DLT camera, from [`Dlt::decompose`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Decomposition {
    /// Camera centre C, mm, world frame.
    pub centre_mm: [f64; 3],
    /// K₁₁: principal distance along u, px (> 0).
    pub focal_u_px: f64,
    /// K₂₂: principal distance along v, px; negative for a y-up image convention.
    pub focal_v_px: f64,
    /// (|K₁₁| + |K₂₂|)/2, px: DLTdv's "principal distance" (`DLTcameraPosition.m`).
    pub principal_distance_px: f64,
    /// (K₁₃, K₂₃), px, in the coefficients' image convention.
    pub principal_point_px: [f64; 2],
    /// K₁₂, px; zero for a camera with orthogonal pixel axes.
    pub skew_px: f64,
    /// |K₂₂|/K₁₁, unitless; 1 for square pixels.
    pub aspect_ratio: f64,
    /// R, row-major, world → camera; rows are the camera's x, y and viewing axes in the world.
    pub rotation: [[f64; 3]; 3],
}

/// Where the image origin sits and where the first pixel's centre is (docs/method.md, "Cameras
/// and calibration"). u always points right; v points down for upper-left origins and up for
/// lower-left.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum ImageConvention {
    /// Upper-left origin, first pixel centre (0, 0): OpenCV, DeepLabCut. Nodus's default.
    #[serde(rename = "upper-left-0")]
    UpperLeft0,
    /// Upper-left origin, first pixel centre (1, 1): DLTdv 8 (MATLAB `image()`).
    #[serde(rename = "upper-left-1")]
    UpperLeft1,
    /// Lower-left origin, v up, first pixel centre at 0.
    #[serde(rename = "lower-left-0")]
    LowerLeft0,
    /// Lower-left origin, v up, first pixel centre at 1: DLTdv ≤ 7 and Argus.
    #[serde(rename = "lower-left-1")]
    LowerLeft1,
}

impl ImageConvention {
    /// The 3×3 affine map T (homogeneous px) taking points in `self` to points in `to`.
    ///
    /// Each convention maps to upper-left-0 by u₀ = u − b and v₀ = v − b (upper-left) or
    /// v₀ = H − 1 + b − v (lower-left), b the first pixel centre; T = A_to⁻¹·A_self.
    ///
    /// # Units
    /// `height_px`: image height H in px (only used when exactly one side is lower-left).
    pub fn transform(self, to: ImageConvention, height_px: f64) -> Matrix3<f64> {
        let to_canon = |c: ImageConvention| -> Matrix3<f64> {
            match c {
                Self::UpperLeft0 => Matrix3::identity(),
                Self::UpperLeft1 => Matrix3::new(1.0, 0.0, -1.0, 0.0, 1.0, -1.0, 0.0, 0.0, 1.0),
                Self::LowerLeft0 => {
                    Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, height_px - 1.0, 0.0, 0.0, 1.0)
                }
                Self::LowerLeft1 => {
                    Matrix3::new(1.0, 0.0, -1.0, 0.0, -1.0, height_px, 0.0, 0.0, 1.0)
                }
            }
        };
        // Each A is [[1, 0, tx], [0, ±1, ty], [0, 0, 1]]; invert it in closed form, exactly.
        let inv = |a: Matrix3<f64>| -> Matrix3<f64> {
            let s = a[(1, 1)];
            Matrix3::new(1.0, 0.0, -a[(0, 2)], 0.0, s, -s * a[(1, 2)], 0.0, 0.0, 1.0)
        };
        inv(to_canon(to)) * to_canon(self)
    }

    /// Converts one point from `self` to `to` (see [`ImageConvention::transform`]).
    ///
    /// # Units
    /// `uv` and `height_px` in px.
    pub fn convert_point(
        self,
        to: ImageConvention,
        height_px: f64,
        uv: &Vector2<f64>,
    ) -> Vector2<f64> {
        let t = self.transform(to, height_px);
        let p = t * Vector3::new(uv.x, uv.y, 1.0);
        Vector2::new(p.x, p.y)
    }

    /// Whether converting between `self` and `to` needs the image height.
    pub fn needs_height(self, to: ImageConvention) -> bool {
        self.is_lower_left() != to.is_lower_left()
    }

    fn is_lower_left(self) -> bool {
        matches!(self, Self::LowerLeft0 | Self::LowerLeft1)
    }
}

impl std::str::FromStr for ImageConvention {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "upper-left-0" => Ok(Self::UpperLeft0),
            "upper-left-1" => Ok(Self::UpperLeft1),
            "lower-left-0" => Ok(Self::LowerLeft0),
            "lower-left-1" => Ok(Self::LowerLeft1),
            _ => Err(format!(
                "unknown image convention {s:?} (expected upper-left-0, upper-left-1, lower-left-0 or lower-left-1)"
            )),
        }
    }
}

#[cfg(test)]
mod tests;
