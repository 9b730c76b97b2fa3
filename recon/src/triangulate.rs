//! Triangulation of one marker from its clicks in two or more DLT cameras, the DLTdv residual,
//! the outlier camera (the candidate here; [`significance`] tests it against the trial's
//! noise), and epipolar lines.
//!
//! # Model
//! Camera j (11-parameter DLT, [`crate::camera`]) sees world point X (mm) at (u_j, v_j) px.
//! Multiplying out the DLT equations gives two rows per camera, linear in X:
//!
//! ```text
//! [u·L9−L1  u·L10−L2  u·L11−L3] · X = L4 − u
//! [v·L9−L5  v·L10−L6  v·L11−L7] · X = L8 − v
//! ```
//!
//! - [`Mode::Dltdv`] solves these 2n×3 rows by unweighted least squares, exactly as DLTdv's
//!   `dlt_reconstruct_v2.m` does. Row j's residual is w_j times camera j's pixel residual
//!   (w_j = L9X+L10Y+L11Z+1), so this is an algebraic, not a geometric, optimum.
//! - [`Mode::Optimal`] starts there and minimises the reprojection error
//!   Σ_j |π_j(X) − (u_j, v_j)|² (px²) by Levenberg–Marquardt: the maximum-likelihood point under
//!   isotropic Gaussian click noise.
//!
//! The residual reported is DLTdv's `xyzres`: sqrt(Σ_j (Δu_j² + Δv_j²)/(2n − 3)) px, with
//! Δ = reprojection − click and 2n − 3 the degrees of freedom (1 for two cameras).
//!
//! The epipolar line in camera k of a click x in camera j is l = F·x̃ with the fundamental
//! matrix F = [e_k]ₓ·P_k·P_j⁺ (e_k = P_k·C̃_j, the epipole; P_j⁺ the pseudo-inverse).
//!
//! # Frames and units
//! World in mm (the calibration's frame); clicks, reprojections, residuals and lines in px, in
//! whatever image convention the coefficients use (all of one call must share it). Camera
//! indices are 0-based positions in the slices passed in.
//!
//! # References
//! - Hedrick (2008), *Software techniques for two- and three-dimensional kinematic
//!   measurements of biological and biomimetic systems*, Bioinsp. Biomim. 3:034001 (DLTdv).
//! - Hartley & Zisserman (2003), *Multiple View Geometry*, 2nd ed.: §12.2 (linear
//!   triangulation), §12.3 (geometric error), eq. 9.1 (F from two cameras), appendix A6.2 (LM).

use nalgebra::{Matrix3, Vector2, Vector3};

use crate::camera::Dlt;

pub mod significance;
pub use significance::OutlierTest;

/// How a point is triangulated.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// DLTdv's linear least squares; reproduces DLTdv's `xyzpts`.
    Dltdv,
    /// Linear start, then Levenberg–Marquardt on the reprojection error (the default).
    #[default]
    Optimal,
}

impl std::str::FromStr for Mode {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "dltdv" => Ok(Self::Dltdv),
            "optimal" => Ok(Self::Optimal),
            _ => Err(format!(
                "unknown triangulation mode {s:?} (expected dltdv or optimal)"
            )),
        }
    }
}

/// Why a point could not be triangulated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TriangulateError {
    /// Fewer than two cameras saw the point.
    #[error("a point needs clicks in at least 2 cameras, got {got}")]
    TooFewViews {
        /// Cameras with a click.
        got: usize,
    },
    /// The slices of coefficients and clicks differ in length.
    #[error("{cameras} cameras but {clicks} click slots")]
    MismatchedCounts {
        /// Length of the coefficient slice.
        cameras: usize,
        /// Length of the click slice.
        clicks: usize,
    },
    /// A click holds an infinite value, or only one of u, v is NaN.
    #[error("click in cam{} is not finite: ({u}, {v})", .camera + 1)]
    NonFinite {
        /// 0-based camera index.
        camera: usize,
        /// u, px.
        u: f64,
        /// v, px.
        v: f64,
    },
    /// The rays are parallel (or the normal matrix otherwise singular): no unique point.
    #[error("the rays of the {cameras} cameras do not determine a point (parallel or degenerate)")]
    Degenerate {
        /// Cameras used.
        cameras: usize,
    },
}

/// One camera's reprojection of a triangulated point.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Reprojection {
    /// 0-based camera index.
    pub camera: usize,
    /// The point projected into this camera, px.
    pub uv_px: [f64; 2],
    /// |reprojection − click|, px.
    pub error_px: f64,
}

/// The camera whose removal lowers the residual most (only with ≥ 3 cameras): a candidate,
/// an outlier only if [`OutlierTest`] finds the drop significant.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OutlierCamera {
    /// 0-based camera index.
    pub camera: usize,
    /// The DLTdv residual without it, px.
    pub residual_without_px: f64,
}

/// A triangulated point.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Triangulation {
    /// The point, mm, world frame.
    pub xyz_mm: [f64; 3],
    /// DLTdv's `xyzres`: sqrt(Σ(Δu² + Δv²)/(2n − 3)), px.
    pub residual_px: f64,
    /// Per camera that saw the point, in camera order.
    pub reprojections: Vec<Reprojection>,
    /// n, the number of cameras used.
    pub camera_count: usize,
    /// With ≥ 3 cameras, the camera whose removal lowers the residual most, if any does.
    pub outlier: Option<OutlierCamera>,
}

impl Triangulation {
    /// The point as a vector, mm.
    pub fn xyz(&self) -> Vector3<f64> {
        Vector3::from(self.xyz_mm)
    }
}

/// Triangulates one point from its clicks; `uvs[j]` is camera j's click, `None` where camera j
/// did not see the point.
///
/// With ≥ 3 cameras it also re-triangulates without each camera in turn (same mode) and flags
/// the one whose removal lowers the residual most, for the caller to drop if it wishes.
///
/// One allocation per call (the reprojection list), so a request for one frame stays in the
/// microseconds.
///
/// # Units
/// `uvs`: px, in the coefficients' image convention. Returns mm and px.
///
/// # Errors
/// [`TriangulateError::MismatchedCounts`], [`TriangulateError::NonFinite`] (inf anywhere, or a
/// half-NaN click), [`TriangulateError::TooFewViews`], [`TriangulateError::Degenerate`].
pub fn triangulate_point(
    dlts: &[Dlt],
    uvs: &[Option<Vector2<f64>>],
    mode: Mode,
) -> Result<Triangulation, TriangulateError> {
    if dlts.len() != uvs.len() {
        return Err(TriangulateError::MismatchedCounts {
            cameras: dlts.len(),
            clicks: uvs.len(),
        });
    }
    let mut n = 0;
    for (camera, uv) in uvs.iter().enumerate() {
        if let Some(uv) = uv {
            if !(uv.x.is_finite() && uv.y.is_finite()) {
                return Err(TriangulateError::NonFinite {
                    camera,
                    u: uv.x,
                    v: uv.y,
                });
            }
            n += 1;
        }
    }
    if n < 2 {
        return Err(TriangulateError::TooFewViews { got: n });
    }
    let x = solve(dlts, uvs, mode, None).ok_or(TriangulateError::Degenerate { cameras: n })?;
    let reprojections: Vec<Reprojection> = uvs
        .iter()
        .enumerate()
        .filter_map(|(camera, uv)| {
            let uv = uv.as_ref()?;
            let p = dlts[camera]
                .project(&x)
                .unwrap_or(Vector2::repeat(f64::NAN));
            Some(Reprojection {
                camera,
                uv_px: [p.x, p.y],
                error_px: (p - uv).norm(),
            })
        })
        .collect();
    let residual_px = dltdv_residual(dlts, uvs, &x, None);
    let mut outlier: Option<OutlierCamera> = None;
    if n >= 3 {
        for (camera, uv) in uvs.iter().enumerate() {
            if uv.is_none() {
                continue;
            }
            let Some(y) = solve(dlts, uvs, mode, Some(camera)) else {
                continue;
            };
            let r = dltdv_residual(dlts, uvs, &y, Some(camera));
            let best = outlier.map_or(residual_px, |o| o.residual_without_px);
            if r < best {
                outlier = Some(OutlierCamera {
                    camera,
                    residual_without_px: r,
                });
            }
        }
    }
    Ok(Triangulation {
        xyz_mm: x.into(),
        residual_px,
        reprojections,
        camera_count: n,
        outlier,
    })
}

/// DLTdv's `xyzres` of point `x` against the clicks: sqrt(Σ_j(Δu_j² + Δv_j²)/(2n − 3)), over the
/// cameras with a click except `skip`. NaN when fewer than 2 cameras remain.
///
/// # Units
/// `x` in mm, clicks in px; returns px.
///
/// # References
/// DLTdv's `rrmse.m` (checked against DLTdv7 output; docs/method.md, "Triangulation").
pub fn dltdv_residual(
    dlts: &[Dlt],
    uvs: &[Option<Vector2<f64>>],
    x: &Vector3<f64>,
    skip: Option<usize>,
) -> f64 {
    let mut sum = 0.0;
    let mut n = 0usize;
    for (j, (dlt, uv)) in dlts.iter().zip(uvs).enumerate() {
        let Some(uv) = uv else { continue };
        if Some(j) == skip {
            continue;
        }
        let p = dlt.project(x).unwrap_or(Vector2::repeat(f64::NAN));
        sum += (p - uv).norm_squared();
        n += 1;
    }
    if n < 2 {
        return f64::NAN;
    }
    (sum / (2 * n - 3) as f64).sqrt()
}

/// Smallest accepted reciprocal condition number of the 3×3 normal matrix.
const MIN_RCOND: f64 = 1e-13;
/// Iteration cap of the LM refinement; from a linear start it converges in 3–5 steps.
const LM_MAX_ITERATIONS: usize = 50;
/// Stop when a step moves the point by less than this fraction of its distance scale.
const LM_STEP_TOLERANCE: f64 = 1e-12;

/// The point from the cameras with a click except `skip`, allocation-free.
fn solve(
    dlts: &[Dlt],
    uvs: &[Option<Vector2<f64>>],
    mode: Mode,
    skip: Option<usize>,
) -> Option<Vector3<f64>> {
    let x = linear(dlts, uvs, skip)?;
    match mode {
        Mode::Dltdv => Some(x),
        Mode::Optimal => Some(refine(dlts, uvs, skip, x)),
    }
}

/// DLTdv's 2n×3 linear least squares, solved through its 3×3 normal equations. With n ≤ a few
/// dozen cameras and rows of similar scale the normal matrix's condition (cond(A)², typically
/// < 1e8 for DLT rows) leaves ≥ 8 significant digits, enough to match DLTdv's `%.6f` output;
/// the normal equations keep the solve on the stack.
fn linear(dlts: &[Dlt], uvs: &[Option<Vector2<f64>>], skip: Option<usize>) -> Option<Vector3<f64>> {
    let mut ata = Matrix3::zeros();
    let mut atb = Vector3::zeros();
    let mut n = 0;
    for (j, (dlt, uv)) in dlts.iter().zip(uvs).enumerate() {
        let Some(uv) = uv else { continue };
        if Some(j) == skip {
            continue;
        }
        let l = &dlt.l;
        let ru = Vector3::new(uv.x * l[8] - l[0], uv.x * l[9] - l[1], uv.x * l[10] - l[2]);
        let rv = Vector3::new(uv.y * l[8] - l[4], uv.y * l[9] - l[5], uv.y * l[10] - l[6]);
        ata += ru * ru.transpose() + rv * rv.transpose();
        atb += ru * (l[3] - uv.x) + rv * (l[7] - uv.y);
        n += 1;
    }
    if n < 2 {
        return None;
    }
    // Refuse near-parallel rays: cond(AᵀA) > 1/MIN_RCOND means cond(A) > ~3e6, where the point
    // would move by metres for a sub-pixel change of click.
    let eig = ata.symmetric_eigenvalues();
    // `is_gt` is false for NaN too, so NaN normal matrices are refused here as well.
    if !eig
        .min()
        .partial_cmp(&(MIN_RCOND * eig.max()))
        .is_some_and(|o| o.is_gt())
    {
        return None;
    }
    let x = ata.cholesky()?.solve(&atb);
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// Levenberg–Marquardt on Σ|π_j(X) − uv_j|² from `x0` (H&Z A6.2; damping λ·diag(JᵀJ)).
fn refine(
    dlts: &[Dlt],
    uvs: &[Option<Vector2<f64>>],
    skip: Option<usize>,
    x0: Vector3<f64>,
) -> Vector3<f64> {
    let cost = |x: &Vector3<f64>| -> f64 {
        let mut c = 0.0;
        for (j, (dlt, uv)) in dlts.iter().zip(uvs).enumerate() {
            let Some(uv) = uv else { continue };
            if Some(j) == skip {
                continue;
            }
            c += dlt
                .project(x)
                .map_or(f64::INFINITY, |p| (p - uv).norm_squared());
        }
        c
    };
    let mut x = x0;
    let mut c = cost(&x);
    let mut lambda = 1e-3;
    let scale = x.norm().max(1.0);
    for _ in 0..LM_MAX_ITERATIONS {
        let mut jtj = Matrix3::zeros();
        let mut jtr = Vector3::zeros();
        for (j, (dlt, uv)) in dlts.iter().zip(uvs).enumerate() {
            let Some(uv) = uv else { continue };
            if Some(j) == skip {
                continue;
            }
            let Some((p, jac)) = dlt.project_with_jacobian(&x) else {
                return x;
            };
            jtj += jac.transpose() * jac;
            jtr += jac.transpose() * (p - uv);
        }
        let mut improved = false;
        // Raise the damping until a step lowers the cost (at most ~10 tries from λ = 1e-3).
        for _ in 0..12 {
            let mut a = jtj;
            for i in 0..3 {
                a[(i, i)] *= 1.0 + lambda;
            }
            let Some(step) = a.cholesky().map(|ch| ch.solve(&(-jtr))) else {
                lambda *= 10.0;
                continue;
            };
            let y = x + step;
            let cy = cost(&y);
            if cy <= c {
                let small = step.norm() < LM_STEP_TOLERANCE * scale;
                x = y;
                c = cy;
                lambda = (lambda * 0.1).max(1e-12);
                improved = true;
                if small {
                    return x;
                }
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    x
}

/// The fundamental matrix F with x_toᵀ·F·x_from = 0 for every world point's images, from two
/// DLTs: F = [e]ₓ·M_to·M_from⁻¹, e = P_to·C̃_from, M the left 3×3 blocks (the finite-camera form
/// of F = [e]ₓ·P_to·P_from⁺; it avoids P·Pᵀ, whose entries span ~1e-8…1e8 for a DLT).
///
/// Returns `None` if camera `from` has no finite centre (M_from singular).
///
/// # Units
/// F maps homogeneous px of `from` to line coefficients in px of `to`.
///
/// # References
/// Hartley & Zisserman (2003) §9.2.2, eq. 9.1 and the remark on finite cameras after it.
pub fn fundamental_matrix(from: &Dlt, to: &Dlt) -> Option<Matrix3<f64>> {
    let p = from.matrix();
    let q = to.matrix();
    let c = from.centre()?;
    let e = q * c.push(1.0);
    let m_from: Matrix3<f64> = p.fixed_view::<3, 3>(0, 0).into_owned();
    let m_to: Matrix3<f64> = q.fixed_view::<3, 3>(0, 0).into_owned();
    let f = e.cross_matrix() * m_to * m_from.try_inverse()?;
    f.iter().all(|v| v.is_finite()).then_some(f)
}

/// An image line a·u + b·v + c = 0 with a² + b² = 1, so that [`EpipolarLine::distance_px`] is a
/// signed distance in px.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpipolarLine {
    /// Coefficient of u.
    pub a: f64,
    /// Coefficient of v.
    pub b: f64,
    /// Constant term, px.
    pub c: f64,
}

impl EpipolarLine {
    /// Signed distance of `uv` from the line, px.
    pub fn distance_px(&self, uv: &Vector2<f64>) -> f64 {
        self.a * uv.x + self.b * uv.y + self.c
    }
}

/// The epipolar line in camera `to` of a click `uv` in camera `from`: l = F·(u, v, 1),
/// scaled to a unit normal. No Z = ±500 back-projection as in DLTdv's `partialdlt.m`, so
/// vertical lines and any scene depth work.
///
/// Returns `None` when F does not exist (see [`fundamental_matrix`]) or the click is the
/// epipole itself (every line passes through it).
///
/// # Units
/// `uv` in px of `from`; the line in px of `to`.
pub fn epipolar_line(from: &Dlt, to: &Dlt, uv: &Vector2<f64>) -> Option<EpipolarLine> {
    let f = fundamental_matrix(from, to)?;
    let l = f * Vector3::new(uv.x, uv.y, 1.0);
    let norm = (l.x * l.x + l.y * l.y).sqrt();
    if norm == 0.0 || !norm.is_finite() {
        return None;
    }
    Some(EpipolarLine {
        a: l.x / norm,
        b: l.y / norm,
        c: l.z / norm,
    })
}

#[cfg(test)]
mod tests;
