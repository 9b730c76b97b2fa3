//! The thin-plate (bending) prior on control-vertex displacements.
//!
//! # Model
//! For a displacement field D (mm, one 3-vector per control vertex) the prior is the discrete
//! thin-plate energy of the displacement of the **limit surface**, measured in the flat template:
//!
//! ```text
//! E(D) = Σ_i A_i (D_xx(i)² + 2 D_xy(i)² + D_yy(i)²)  ≈  ∫ ‖∇²D‖²_F dA        (per coordinate)
//! ```
//!
//! over the vertices i of the level-[`PRIOR_LEVEL`] tessellation, whose limit displacements are
//! `Lim₂ D` (limit stencils). The second derivatives at i come from a least-squares quadratic
//! `d(u, v) = c₀ + c₁u + c₂v + ½c₃u² + c₄uv + ½c₅v²` fitted to the limit displacements of i's
//! neighbourhood (the vertices of its faces, widened by one ring when that gives fewer than 9
//! points), with (u, v) the flat template's (x, y) limit positions relative to i; A_i is a
//! quarter of the area of i's quads. So `E(D) = Σ_c D_cᵀ Q D_c` with the N × N matrix
//! `Q = Lim₂ᵀ (Σ_i A_i Hᵢᵀ W Hᵢ) Lim₂`, W = diag(1, 2, 1), built once per template.
//!
//! # Why this and not the control-mesh umbrella Laplacian
//! One common choice is the umbrella Laplacian L of the control net, `‖L D‖²`. On the
//! wing templates (fans of triangles at the apex, columns of unequal length) the uniform
//! umbrella does not vanish on affine fields, so it would penalize a plain shear or a tilt of
//! the wing, and on boundary vertices it pulls toward the interior. The fitted quadratic
//! reproduces affine fields exactly and limit stencils preserve them (rows sum to 1), so:
//!
//! **Invariant:** `Q` annihilates every displacement that is an affine function of the flat
//! template position, in particular every change of rigid alignment of the (planar) template.
//! The fit is therefore independent of the rigid alignment up to the tiny ridge term (see
//! `solve`), and the prior only resists bending, never rigid motion or uniform stretch.
//!
//! # Units
//! `E` is dimensionless for D in mm (curvature² × area); the fit multiplies it by the wing
//! area `S` (mm²) so that the penalty weight λ is dimensionless.
//!
//! # References
//! - docs/method.md, "Fit" (thin-plate prior on the displacement from the aligned template).
//! - Friedel, Mullen & Schröder, *Data-dependent fairing of subdivision surfaces* (thin-plate
//!   energies on Catmull–Clark limit surfaces; the exact version of this discretization).
//! - Duchon (1977), *Splines minimizing rotation-invariant semi-norms* (the thin-plate
//!   functional ∫ f_xx² + 2f_xy² + f_yy²).

use nalgebra::{DMatrix, DVector, Matrix6, Vector6};

use crate::subdiv::{LimitStencils, Topology};

/// The tessellation level whose limit points carry the bending energy: 16 samples per control
/// quad, enough to resolve the bicubic patches' curvature, and a few hundred vertices per wing.
pub const PRIOR_LEVEL: usize = 2;

/// The thin-plate matrix Q (N × N over the control vertices) and the flat limit-surface area.
pub(crate) struct ThinPlate {
    pub q: DMatrix<f64>,
    /// Area of the flat level-[`PRIOR_LEVEL`] tessellation, mm².
    pub area_mm2: f64,
}

/// Builds Q from the level-[`PRIOR_LEVEL`] topology `topo`, its limit stencils `lim` (in terms
/// of the N control vertices) and the flat control positions `flat` (mm, z ignored).
pub(crate) fn thin_plate(topo: &Topology, lim: &LimitStencils, flat: &[[f64; 3]]) -> ThinPlate {
    let n_ctrl = flat.len();
    let xy = lim.positions(flat);
    let nv = topo.num_vertices();
    // Per-vertex area: a quarter of each incident quad (split along a diagonal).
    let mut area = vec![0.0; nv];
    for f in 0..topo.num_faces() {
        let fv = topo.face(f);
        let a = polygon_area(fv.iter().map(|&v| xy[v]));
        for &v in fv {
            area[v] += a / fv.len() as f64;
        }
    }
    let area_mm2: f64 = area.iter().sum();
    let face_ring = |v: usize| -> Vec<usize> {
        let mut r: Vec<usize> = topo
            .vertex_faces(v)
            .iter()
            .flat_map(|&f| topo.face(f).iter().copied())
            .collect();
        r.sort_unstable();
        r.dedup();
        r
    };
    // Dense rows of Lim₂ for reuse.
    let lim_rows: Vec<_> = lim.position.rows().collect();
    let mut q = DMatrix::zeros(n_ctrl, n_ctrl);
    let mut g = DVector::zeros(n_ctrl);
    #[allow(clippy::needless_range_loop)] // i indexes area, the topology and xy alike
    for i in 0..nv {
        if area[i] <= 0.0 {
            continue;
        }
        let mut nb = face_ring(i);
        if nb.len() < 9 {
            let mut wide: Vec<usize> = nb.iter().flat_map(|&j| face_ring(j)).collect();
            wide.sort_unstable();
            wide.dedup();
            nb = wide;
        }
        let Some(h) = hessian_rows(i, &nb, &xy) else {
            continue;
        };
        for (row, weight) in h.iter().zip([1.0, 2.0, 1.0]) {
            g.fill(0.0);
            for (&j, &c) in nb.iter().zip(row) {
                let s = lim_rows[j];
                for (&k, &w) in s.indices.iter().zip(s.weights) {
                    g[k] += c * w;
                }
            }
            q.ger(weight * area[i], &g, &g, 1.0);
        }
    }
    ThinPlate { q, area_mm2 }
}

/// Rows (over `nb`) giving d_xx, d_xy, d_yy at vertex `i` from the values at `nb`, by the
/// least-squares quadratic of the module docs; `None` if the neighbourhood does not determine
/// a quadratic (fewer than 6 points, or collinear/conic-degenerate ones).
fn hessian_rows(i: usize, nb: &[usize], xy: &[[f64; 3]]) -> Option<[Vec<f64>; 3]> {
    if nb.len() < 6 {
        return None;
    }
    // Scale the local coordinates by the neighbourhood size for a well-conditioned 6 × 6.
    let h = nb
        .iter()
        .map(|&j| (xy[j][0] - xy[i][0]).hypot(xy[j][1] - xy[i][1]))
        .fold(0.0, f64::max);
    if h <= 0.0 {
        return None;
    }
    let basis = |j: usize| {
        let (u, v) = ((xy[j][0] - xy[i][0]) / h, (xy[j][1] - xy[i][1]) / h);
        Vector6::new(1.0, u, v, 0.5 * u * u, u * v, 0.5 * v * v)
    };
    let mut btb = Matrix6::zeros();
    for &j in nb {
        let b = basis(j);
        btb += b * b.transpose();
    }
    // Reject neighbourhoods that barely determine the quadratic (points on a conic).
    let ev = btb.symmetric_eigenvalues();
    let (lo, hi) = (ev.min(), ev.max());
    if lo.is_nan() || lo <= 1e-10 * hi {
        return None;
    }
    let inv = btb.try_inverse()?;
    // Coefficient k = Σ_j (inv · b_j)_k · d_j; rows 3, 4, 5 are the second derivatives in the
    // scaled coordinates, divided by h² for mm.
    let mut rows = [
        vec![0.0; nb.len()],
        vec![0.0; nb.len()],
        vec![0.0; nb.len()],
    ];
    for (col, &j) in nb.iter().enumerate() {
        let c = inv * basis(j);
        for (r, k) in rows.iter_mut().zip(3..6) {
            r[col] = c[k] / (h * h);
        }
    }
    Some(rows)
}

/// |area| of a planar polygon from its (x, y), mm² (shoelace formula).
fn polygon_area(points: impl Iterator<Item = [f64; 3]>) -> f64 {
    let p: Vec<[f64; 3]> = points.collect();
    let mut a = 0.0;
    for k in 0..p.len() {
        let (q, r) = (p[k], p[(k + 1) % p.len()]);
        a += q[0] * r[1] - r[0] * q[1];
    }
    0.5 * a.abs()
}
