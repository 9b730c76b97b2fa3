//! DLT calibration from a calibration object: known 3D points and their clicks in each camera,
//! and the report that says how good it is.
//!
//! # Model
//! Each camera is an 11-parameter DLT ([`crate::camera`]). A rig point X_i (mm) clicked at
//! (u_i, v_i) px gives two equations, linear in L:
//!
//! ```text
//! [X Y Z 1 0 0 0 0 −uX −uY −uZ] · L = u
//! [0 0 0 0 X Y Z 1 −vX −vY −vZ] · L = v
//! ```
//!
//! Two solvers, both needing ≥ 6 non-coplanar points per camera:
//! - [`Solver::Dltdv`]: these 2N×11 rows by unnormalised linear least squares, as DLTcal8 and
//!   easyWand's `dlt_computeCoefficients` do; for exact reproduction of their coefficients.
//! - [`Solver::Normalized`] (default): Hartley normalisation (world points centred and scaled
//!   to mean distance √3, clicks to √2), the homogeneous 2N×12 system solved by SVD, then
//!   Levenberg–Marquardt on the reprojection error Σ|π(X_i) − x_i|² (px²) in the normalised
//!   frame, with P̃₃₄ = 1 (the rig centroid, which every camera sees in front of it, is the
//!   normalised origin, so P̃₃₄ ≠ 0). Denormalised as P = T₂⁻¹·P̃·T₃, rescaled to P₃₄ = 1.
//!
//! # Report
//! Per camera: DLTdv's residual sqrt(Σ(Δu² + Δv²)/(2N)) px; the mean Euclidean reprojection
//! error px (Argus's figure); per-point (Δu, Δv, |Δ|); the leave-one-out error of every point
//! (recalibrate without it, reproject it); the condition number of the design matrix; and the
//! RQ decomposition ([`Dlt::decompose`]). For the rig: every point seen by ≥ 2 cameras is
//! triangulated from all of them and |X̂ − X| (mm) summarised as mean ± sample s.d. (the paper:
//! 0.1382 ± 0.0684 mm).
//!
//! # Frames and units
//! Rig in mm (it defines the world frame); clicks in px in the trial's image convention.
//! Camera and point indices are 0-based; messages name cameras `cam1…` and points from 1, as
//! the files do.
//!
//! # References
//! - Abdel-Aziz & Karara (1971); Hatze (1988), *High-precision three-dimensional
//!   photogrammetric calibration and object space reconstruction using a modified DLT-approach*.
//! - Hartley & Zisserman (2003) §4.4 (normalisation), §7.1–7.2 (DLT and geometric error), A6.2 (LM).
//! - docs/method.md, "Cameras and calibration" (the solvers and the report's residuals).

use nalgebra::{DMatrix, DVector, Matrix3, Matrix3x4, Matrix4, SymmetricEigen, Vector2, Vector3};

use crate::camera::{Decomposition, Dlt};
use crate::triangulate::{self, Mode};

/// Minimum points per camera: 11 unknowns, two equations per point.
pub const MIN_POINTS: usize = 6;
/// The rig's thickness (smallest singular value of the centred points) must exceed this fraction
/// of its extent (largest): below it the points are treated as coplanar (or, for the second
/// value, collinear) and the 11 coefficients are not determined.
pub const MIN_SPREAD_RATIO: f64 = 1e-3;
/// Smallest accepted σ₁₁/σ₁ of the normalised design matrix (the twelfth is the solution).
pub const MIN_DESIGN_RCOND: f64 = 1e-10;
/// LM iteration cap; from the linear solution it converges in a handful of steps.
const LM_MAX_ITERATIONS: usize = 100;

/// Which algorithm computes the coefficients.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum Solver {
    /// Hartley-normalised homogeneous DLT refined by LM on reprojection error.
    #[default]
    Normalized,
    /// DLTdv / DLTcal8's unnormalised linear least squares.
    Dltdv,
}

impl std::str::FromStr for Solver {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "normalized" => Ok(Self::Normalized),
            "dltdv" => Ok(Self::Dltdv),
            _ => Err(format!(
                "unknown solver {s:?} (expected normalized or dltdv)"
            )),
        }
    }
}

/// Why a calibration was refused. Every variant names the camera (and point) at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrateError {
    /// No camera columns at all.
    #[error("no cameras to calibrate")]
    NoCameras,
    /// A camera's click list is not as long as the rig.
    #[error("cam{}: {clicks} clicks for {rig} rig points", .camera + 1)]
    MismatchedCounts {
        /// 0-based camera index.
        camera: usize,
        /// Rig points.
        rig: usize,
        /// Clicks given for this camera.
        clicks: usize,
    },
    /// A rig coordinate is NaN or infinite.
    #[error("rig point {}: coordinate {value} is not finite", .point + 1)]
    NonFiniteRig {
        /// 0-based rig point index.
        point: usize,
        /// The offending value.
        value: f64,
    },
    /// A click is infinite, or only one of its coordinates is NaN.
    #[error("cam{}, point {}: click ({u}, {v}) is not finite", .camera + 1, .point + 1)]
    NonFiniteClick {
        /// 0-based camera index.
        camera: usize,
        /// 0-based point index.
        point: usize,
        /// u, px.
        u: f64,
        /// v, px.
        v: f64,
    },
    /// Fewer than [`MIN_POINTS`] points seen.
    #[error("cam{}: {got} points seen, at least {MIN_POINTS} are needed", .camera + 1)]
    TooFewPoints {
        /// 0-based camera index.
        camera: usize,
        /// Points with a click.
        got: usize,
    },
    /// The points seen lie (nearly) on one line.
    #[error("cam{}: the points seen are collinear (spread ratio {ratio:.1e})", .camera + 1)]
    Collinear {
        /// 0-based camera index.
        camera: usize,
        /// Second over first singular value of the centred points.
        ratio: f64,
    },
    /// The points seen lie (nearly) in one plane.
    #[error("cam{}: the points seen are coplanar (thickness ratio {ratio:.1e}); the 11-parameter DLT needs a 3D rig", .camera + 1)]
    Coplanar {
        /// 0-based camera index.
        camera: usize,
        /// Third over first singular value of the centred points.
        ratio: f64,
    },
    /// The design matrix is numerically rank-deficient (e.g. all clicks identical), or the
    /// world origin lies in the camera's principal plane (P₃₄ = 0).
    #[error("cam{}: ill-conditioned (condition number {condition:.1e})", .camera + 1)]
    IllConditioned {
        /// 0-based camera index.
        camera: usize,
        /// Condition number found.
        condition: f64,
    },
}

/// A calibrated rig: one DLT per camera and the report.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Calibration {
    /// Coefficients, camera order.
    pub cameras: Vec<Dlt>,
    /// How good they are.
    pub report: CalibrationReport,
}

/// The calibration report (stored with the calibration, returned by the API).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CalibrationReport {
    /// Solver used.
    pub solver: Solver,
    /// One per camera, camera order.
    pub cameras: Vec<CameraReport>,
    /// The rig's 3D discrepancy.
    pub rig: RigReport,
}

/// One click's reprojection residual (reprojection − click).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PointResidual {
    /// Δu, px.
    pub du_px: f64,
    /// Δv, px.
    pub dv_px: f64,
    /// sqrt(Δu² + Δv²), px.
    pub error_px: f64,
}

/// One camera's part of the report.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CameraReport {
    /// 0-based camera index.
    pub camera: usize,
    /// N, points with a click.
    pub points_used: usize,
    /// DLTdv / easyWand residual sqrt(Σ(Δu² + Δv²)/(2N)), px.
    pub dltdv_residual_px: f64,
    /// Mean of sqrt(Δu² + Δv²) over the points, px (Argus's "DLT error").
    pub mean_reprojection_px: f64,
    /// Per rig point, `None` where not seen.
    pub points: Vec<Option<PointResidual>>,
    /// Per rig point, the error of its click against the calibration made without it, px;
    /// `None` where not seen or where N − 1 < [`MIN_POINTS`] (DLTcal8's "error analysis").
    pub leave_one_out_px: Vec<Option<f64>>,
    /// Condition number of the design matrix solved: σ_max/σ_min of the 2N×11 rows (dltdv) or
    /// σ₁/σ₁₁ of the normalised 2N×12 rows (normalized).
    pub condition_number: f64,
    /// K, R, C by RQ; `None` if the left 3×3 block is singular.
    pub decomposition: Option<Decomposition>,
}

/// The rig's 3D discrepancy: every point seen by ≥ 2 cameras, triangulated from all of them
/// (`optimal` mode for the normalized solver, `dltdv` mode for the dltdv solver).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RigReport {
    /// Points reconstructed.
    pub points_used: usize,
    /// Mean |X̂ − X|, mm.
    pub mean_mm: f64,
    /// Sample standard deviation of |X̂ − X|, mm (NaN/null with one point).
    pub sd_mm: f64,
    /// Largest |X̂ − X|, mm.
    pub max_mm: f64,
    /// Per rig point, `None` where seen by fewer than 2 cameras.
    pub per_point_mm: Vec<Option<f64>>,
}

/// Calibrates every camera from the rig and its clicks; `points[cam][i]` is camera `cam`'s click
/// of rig point i (`None` = not seen).
///
/// # Units
/// `rig` in mm, `points` in px; the report in px and mm.
///
/// # Errors
/// The first [`CalibrateError`] found, checking the rig, then camera by camera.
pub fn calibrate(
    rig: &[Vector3<f64>],
    points: &[Vec<Option<Vector2<f64>>>],
    solver: Solver,
) -> Result<Calibration, CalibrateError> {
    if points.is_empty() {
        return Err(CalibrateError::NoCameras);
    }
    for (point, x) in rig.iter().enumerate() {
        if let Some(&value) = x.iter().find(|v| !v.is_finite()) {
            return Err(CalibrateError::NonFiniteRig { point, value });
        }
    }
    let mut cameras = Vec::with_capacity(points.len());
    let mut reports = Vec::with_capacity(points.len());
    for (camera, clicks) in points.iter().enumerate() {
        if clicks.len() != rig.len() {
            return Err(CalibrateError::MismatchedCounts {
                camera,
                rig: rig.len(),
                clicks: clicks.len(),
            });
        }
        for (point, uv) in clicks.iter().enumerate() {
            if let Some(uv) = uv
                && !(uv.x.is_finite() && uv.y.is_finite())
            {
                return Err(CalibrateError::NonFiniteClick {
                    camera,
                    point,
                    u: uv.x,
                    v: uv.y,
                });
            }
        }
        let (dlt, condition_number) = calibrate_camera(camera, rig, clicks, solver)?;
        reports.push(camera_report(
            camera,
            rig,
            clicks,
            solver,
            &dlt,
            condition_number,
        ));
        cameras.push(dlt);
    }
    let rig_report = rig_report(rig, points, &cameras, solver);
    Ok(Calibration {
        cameras,
        report: CalibrationReport {
            solver,
            cameras: reports,
            rig: rig_report,
        },
    })
}

/// Calibrates one camera (0-based index `camera`, used in errors) from the points it saw.
/// Returns the coefficients and the design matrix's condition number.
///
/// # Errors
/// [`CalibrateError::TooFewPoints`], [`CalibrateError::Collinear`],
/// [`CalibrateError::Coplanar`], [`CalibrateError::IllConditioned`]. Clicks and rig must already
/// be finite (see [`calibrate`]).
pub fn calibrate_camera(
    camera: usize,
    rig: &[Vector3<f64>],
    clicks: &[Option<Vector2<f64>>],
    solver: Solver,
) -> Result<(Dlt, f64), CalibrateError> {
    let (xs, us): (Vec<Vector3<f64>>, Vec<Vector2<f64>>) = rig
        .iter()
        .zip(clicks)
        .filter_map(|(x, uv)| uv.map(|uv| (*x, uv)))
        .unzip();
    solve_camera(camera, &xs, &us, solver)
}

fn solve_camera(
    camera: usize,
    xs: &[Vector3<f64>],
    us: &[Vector2<f64>],
    solver: Solver,
) -> Result<(Dlt, f64), CalibrateError> {
    let n = xs.len();
    if n < MIN_POINTS {
        return Err(CalibrateError::TooFewPoints { camera, got: n });
    }
    check_spread(camera, xs)?;
    match solver {
        Solver::Dltdv => solve_dltdv(camera, xs, us),
        Solver::Normalized => solve_normalized(camera, xs, us),
    }
}

/// Refuses collinear and coplanar point sets from the singular values of the centred points.
fn check_spread(camera: usize, xs: &[Vector3<f64>]) -> Result<(), CalibrateError> {
    let c = xs.iter().sum::<Vector3<f64>>() / xs.len() as f64;
    let cov: Matrix3<f64> = xs.iter().map(|x| (x - c) * (x - c).transpose()).sum();
    let mut s: Vec<f64> = SymmetricEigen::new(cov)
        .eigenvalues
        .iter()
        .map(|l| l.max(0.0).sqrt())
        .collect();
    s.sort_by(|a, b| b.total_cmp(a));
    if s[0] == 0.0 || s[1] / s[0] < MIN_SPREAD_RATIO {
        let ratio = if s[0] == 0.0 { 0.0 } else { s[1] / s[0] };
        return Err(CalibrateError::Collinear { camera, ratio });
    }
    if s[2] / s[0] < MIN_SPREAD_RATIO {
        return Err(CalibrateError::Coplanar {
            camera,
            ratio: s[2] / s[0],
        });
    }
    Ok(())
}

/// DLTcal8's `dlt_computeCoefficients`: 2N×11 least squares, no normalisation.
fn solve_dltdv(
    camera: usize,
    xs: &[Vector3<f64>],
    us: &[Vector2<f64>],
) -> Result<(Dlt, f64), CalibrateError> {
    let n = xs.len();
    let mut m = DMatrix::zeros(2 * n, 11);
    let mut b = DVector::zeros(2 * n);
    for (i, (x, uv)) in xs.iter().zip(us).enumerate() {
        let (r, s) = (2 * i, 2 * i + 1);
        for k in 0..3 {
            m[(r, k)] = x[k];
            m[(s, 4 + k)] = x[k];
            m[(r, 8 + k)] = -uv.x * x[k];
            m[(s, 8 + k)] = -uv.y * x[k];
        }
        m[(r, 3)] = 1.0;
        m[(s, 7)] = 1.0;
        b[r] = uv.x;
        b[s] = uv.y;
    }
    if !m.iter().all(|v| v.is_finite()) {
        return Err(CalibrateError::IllConditioned {
            camera,
            condition: f64::INFINITY,
        });
    }
    let svd = m.svd(true, true);
    let (smax, smin) = (svd.singular_values.max(), svd.singular_values.min());
    let condition = smax / smin;
    // `is_gt` is false for NaN too: a NaN condition is refused.
    if !smin
        .partial_cmp(&(f64::EPSILON * smax))
        .is_some_and(|o| o.is_gt())
    {
        return Err(CalibrateError::IllConditioned { camera, condition });
    }
    let l = svd
        .solve(&b, 0.0)
        .map_err(|_| CalibrateError::IllConditioned { camera, condition })?;
    let mut c = [0.0; 11];
    c.copy_from_slice(l.as_slice());
    if !c.iter().all(|v| v.is_finite()) {
        return Err(CalibrateError::IllConditioned { camera, condition });
    }
    Ok((Dlt::from_coefficients(c), condition))
}

/// Hartley similarity for `d`-dimensional points: centroid to 0, mean distance to √d.
/// Returns (centroid, scale).
fn similarity<const D: usize>(
    pts: impl Iterator<Item = nalgebra::SVector<f64, D>> + Clone,
) -> (nalgebra::SVector<f64, D>, f64) {
    let n = pts.clone().count() as f64;
    let c = pts.clone().sum::<nalgebra::SVector<f64, D>>() / n;
    let mean = pts.map(|p| (p - c).norm()).sum::<f64>() / n;
    (c, (D as f64).sqrt() / mean)
}

/// Hartley-normalised homogeneous DLT + LM on reprojection error (H&Z alg. 7.1).
fn solve_normalized(
    camera: usize,
    xs: &[Vector3<f64>],
    us: &[Vector2<f64>],
) -> Result<(Dlt, f64), CalibrateError> {
    let n = xs.len();
    let (c3, s3) = similarity(xs.iter().copied());
    let (c2, s2) = similarity(us.iter().copied());
    // All clicks (or points) at one spot: the scale is infinite and SVD would see NaN.
    if !(s3.is_finite() && s2.is_finite()) {
        return Err(CalibrateError::IllConditioned {
            camera,
            condition: f64::INFINITY,
        });
    }
    let xn: Vec<Vector3<f64>> = xs.iter().map(|x| (x - c3) * s3).collect();
    let un: Vec<Vector2<f64>> = us.iter().map(|u| (u - c2) * s2).collect();
    let mut a = DMatrix::zeros(2 * n, 12);
    for (i, (x, u)) in xn.iter().zip(&un).enumerate() {
        let (r, s) = (2 * i, 2 * i + 1);
        for k in 0..3 {
            a[(r, k)] = x[k];
            a[(s, 4 + k)] = x[k];
            a[(r, 8 + k)] = -u.x * x[k];
            a[(s, 8 + k)] = -u.y * x[k];
        }
        a[(r, 3)] = 1.0;
        a[(s, 7)] = 1.0;
        a[(r, 11)] = -u.x;
        a[(s, 11)] = -u.y;
    }
    // Columns ≥ rows is impossible here (2N ≥ 12), so Vᵀ is the full 12×12.
    let svd = a.svd(false, true);
    let v_t = svd.v_t.expect("requested");
    let sv = &svd.singular_values;
    let mut order: Vec<usize> = (0..sv.len()).collect();
    order.sort_by(|&i, &j| sv[j].total_cmp(&sv[i]));
    let (s1, s11) = (sv[order[0]], sv[order[10]]);
    let condition = s1 / s11;
    if !s11
        .partial_cmp(&(MIN_DESIGN_RCOND * s1))
        .is_some_and(|o| o.is_gt())
    {
        return Err(CalibrateError::IllConditioned { camera, condition });
    }
    let p = v_t.row(order[11]);
    let ill = CalibrateError::IllConditioned { camera, condition };
    if p[11] == 0.0 {
        return Err(ill);
    }
    let mut l = [0.0; 11];
    for (k, v) in l.iter_mut().enumerate() {
        *v = p[k] / p[11];
    }
    let l = refine(&xn, &un, l, s2);
    let pn = Dlt::from_coefficients(l).matrix();
    // Denormalise: P = T₂⁻¹ · P̃ · T₃.
    let t2_inv = Matrix3::new(1.0 / s2, 0.0, c2.x, 0.0, 1.0 / s2, c2.y, 0.0, 0.0, 1.0);
    let mut t3 = Matrix4::identity() * s3;
    t3[(3, 3)] = 1.0;
    for k in 0..3 {
        t3[(k, 3)] = -s3 * c3[k];
    }
    let pm: Matrix3x4<f64> = t2_inv * pn * t3;
    if pm[(2, 3)] == 0.0 || !pm.iter().all(|v| v.is_finite()) {
        return Err(ill);
    }
    Ok((Dlt::from_matrix(&pm), condition))
}

/// LM over the 11 normalised coefficients (P̃₃₄ = 1), minimising the pixel reprojection error
/// (normalised residuals divided by the image scale `s2`; the factor does not move the optimum).
fn refine(xn: &[Vector3<f64>], un: &[Vector2<f64>], l0: [f64; 11], s2: f64) -> [f64; 11] {
    let cost = |l: &[f64; 11]| -> f64 {
        let d = Dlt::from_coefficients(*l);
        xn.iter()
            .zip(un)
            .map(|(x, u)| {
                d.project(x)
                    .map_or(f64::INFINITY, |p| (p - u).norm_squared())
            })
            .sum::<f64>()
            / (s2 * s2)
    };
    let mut l = l0;
    let mut c = cost(&l);
    let mut lambda = 1e-3;
    let n = xn.len();
    for _ in 0..LM_MAX_ITERATIONS {
        let mut j = DMatrix::zeros(2 * n, 11);
        let mut r = DVector::zeros(2 * n);
        for (i, (x, u)) in xn.iter().zip(un).enumerate() {
            let w = l[8] * x.x + l[9] * x.y + l[10] * x.z + 1.0;
            let pu = (l[0] * x.x + l[1] * x.y + l[2] * x.z + l[3]) / w;
            let pv = (l[4] * x.x + l[5] * x.y + l[6] * x.z + l[7]) / w;
            r[2 * i] = pu - u.x;
            r[2 * i + 1] = pv - u.y;
            for k in 0..3 {
                j[(2 * i, k)] = x[k] / w;
                j[(2 * i + 1, 4 + k)] = x[k] / w;
                j[(2 * i, 8 + k)] = -pu * x[k] / w;
                j[(2 * i + 1, 8 + k)] = -pv * x[k] / w;
            }
            j[(2 * i, 3)] = 1.0 / w;
            j[(2 * i + 1, 7)] = 1.0 / w;
        }
        let jtj = j.tr_mul(&j);
        let jtr = j.tr_mul(&r);
        let mut improved = false;
        for _ in 0..12 {
            let mut a = jtj.clone();
            for k in 0..11 {
                a[(k, k)] *= 1.0 + lambda;
            }
            let Some(ch) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let step = ch.solve(&(-&jtr));
            let mut trial = l;
            for k in 0..11 {
                trial[k] += step[k];
            }
            let ct = cost(&trial);
            if ct <= c {
                let rel = (c - ct) / c.max(f64::MIN_POSITIVE);
                l = trial;
                c = ct;
                lambda = (lambda * 0.1).max(1e-15);
                improved = rel > 1e-15 && step.norm() > 1e-15;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    l
}

fn camera_report(
    camera: usize,
    rig: &[Vector3<f64>],
    clicks: &[Option<Vector2<f64>>],
    solver: Solver,
    dlt: &Dlt,
    condition_number: f64,
) -> CameraReport {
    let points: Vec<Option<PointResidual>> = rig
        .iter()
        .zip(clicks)
        .map(|(x, uv)| {
            let uv = uv.as_ref()?;
            let p = dlt.project(x).unwrap_or(Vector2::repeat(f64::NAN));
            let d = p - uv;
            Some(PointResidual {
                du_px: d.x,
                dv_px: d.y,
                error_px: d.norm(),
            })
        })
        .collect();
    let seen: Vec<&PointResidual> = points.iter().flatten().collect();
    let n = seen.len() as f64;
    let sum_sq: f64 = seen.iter().map(|p| p.error_px * p.error_px).sum();
    let leave_one_out_px = (0..rig.len())
        .map(|i| {
            let uv = clicks[i]?;
            let mut rest: Vec<Option<Vector2<f64>>> = clicks.to_vec();
            rest[i] = None;
            let (d, _) = calibrate_camera(camera, rig, &rest, solver).ok()?;
            Some((d.project(&rig[i])? - uv).norm())
        })
        .collect();
    CameraReport {
        camera,
        points_used: seen.len(),
        dltdv_residual_px: (sum_sq / (2.0 * n)).sqrt(),
        mean_reprojection_px: seen.iter().map(|p| p.error_px).sum::<f64>() / n,
        points,
        leave_one_out_px,
        condition_number,
        decomposition: dlt.decompose(),
    }
}

fn rig_report(
    rig: &[Vector3<f64>],
    points: &[Vec<Option<Vector2<f64>>>],
    dlts: &[Dlt],
    solver: Solver,
) -> RigReport {
    let mode = match solver {
        Solver::Normalized => Mode::Optimal,
        Solver::Dltdv => Mode::Dltdv,
    };
    let mut views = vec![None; dlts.len()];
    let per_point_mm: Vec<Option<f64>> = rig
        .iter()
        .enumerate()
        .map(|(i, x)| {
            for (v, cam) in views.iter_mut().zip(points) {
                *v = cam[i];
            }
            let t = triangulate::triangulate_point(dlts, &views, mode).ok()?;
            Some((t.xyz() - x).norm())
        })
        .collect();
    let d: Vec<f64> = per_point_mm.iter().flatten().copied().collect();
    let n = d.len() as f64;
    let mean = d.iter().sum::<f64>() / n;
    let sd = (d.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    RigReport {
        points_used: d.len(),
        mean_mm: mean,
        sd_mm: sd,
        max_mm: d.iter().copied().fold(f64::NAN, f64::max),
        per_point_mm,
    }
}

#[cfg(test)]
mod tests;
