//! The per-frame deformable fit: rigid alignment, then Huber-weighted (IRLS) linear least
//! squares with the thin-plate prior, repeated until the surface stops moving.
//!
//! # Formulation (docs/method.md, "Fit")
//! With the visible markers V, marker limit rows a_j, the rest cage P̄ and its rigid alignment
//! `P̂ = R P̄ + t` (weighted Kabsch of the template markers `A P̄` onto the markers), solve for
//! the displacement D = P − P̂:
//!
//! ```text
//! min_D  Σ_{j∈V} w_j ‖a_jᵀ(P̂ + D) − m_j‖²  +  λ S Σ_c D_cᵀ Q D_c  +  ε ‖D‖²
//! (Aᵀ W A + G) D = Aᵀ W (M − A P̂),     G = λ S Q + ε I   (rows of V only; 3 right-hand sides)
//! ```
//!
//! The x, y, z columns share the matrix, so one Cholesky per iteration serves all three (the
//! precomputed one when every marker is visible with weight 1).
//!
//! # Iteration
//! 1. Kabsch with the current weights → P̂;
//! 2. solve → P;
//! 3. residuals r_j = ‖a_jᵀP − m_j‖;
//! 4. Huber weights `w_j = 1` if r_j ≤ k, else `k / r_j` (IRLS for ρ = Huber);
//!
//! repeated while the largest control-vertex move exceeds the tolerance (1e-6 mm), at most
//! `max_iterations`. Because Q annihilates changes of rigid alignment (module `prior`), steps
//! 1–2 only interact through ε, and the loop is in effect IRLS: a clean frame converges in 2
//! iterations.
//!
//! When step 4 leaves every weight unchanged, the next iteration would repeat the last one
//! exactly (same weights, so the same alignment, system and solution) and move nothing: it is
//! counted as the confirming iteration without being recomputed.
//!
//! # Cost
//! Per iteration: a 3 × 3 Kabsch, the marker residuals `M − A P̂ = M − (R A P̄ + t)` (rows of A
//! sum to 1), and either the precomputed gain (all markers visible, unit weights: one N × m
//! product) or, when markers are missing or down-weighted, a Woodbury correction of it through
//! the hat matrix (a Cholesky of size = number of such markers, once per distinct weight set);
//! only if that small system is too ill-conditioned, the N × N system assembled from the sparse
//! rows of A and factored.
//!
//! # Units
//! Markers and control points mm (world); residuals mm; λ dimensionless.

use nalgebra::{Cholesky, DMatrix, Vector3};

use super::model::{FitModel, limit_row};
use super::rigid::{RigidError, RigidTransform, kabsch};
use super::{FitError, FrameFit, MAX_ALIGNMENT_GAIN};

impl FitModel {
    /// Fits the template to one frame's markers (`markers[j]` is template marker j, `None`
    /// when not triangulated). Missing markers are simply absent rows.
    ///
    /// # Units
    /// Markers mm (world); the returned control points are mm (world), the residuals mm.
    ///
    /// # Errors
    /// [`FitError::MarkerCount`] if `markers` does not have one entry per template marker;
    /// [`FitError::NonFinite`] for a NaN or infinite coordinate;
    /// [`FitError::TooFewMarkers`] with fewer than `options.min_markers` visible;
    /// [`FitError::Collinear`] if the visible markers lie on a line;
    /// [`FitError::PoorlyConstrained`] if they fix the rigid placement too poorly (module docs
    /// of `fit`);
    /// [`FitError::Singular`] if the normal equations cannot be factored.
    pub fn fit(&self, markers: &[Option<Vector3<f64>>]) -> Result<FrameFit, FitError> {
        let vis = self.visible(markers)?;
        let gain = self.alignment_gain(&vis);
        if gain > MAX_ALIGNMENT_GAIN {
            return Err(FitError::PoorlyConstrained {
                gain,
                max: MAX_ALIGNMENT_GAIN,
            });
        }
        let n = self.control_count();
        let opts = &self.options;
        let src: Vec<Vector3<f64>> = vis.iter().map(|&j| self.rest_markers[j]).collect();
        let dst: Vec<Vector3<f64>> = vis.iter().map(|&j| markers[j].expect("visible")).collect();
        let all_visible = vis.len() == self.marker_count();
        let mut w = vec![1.0; vis.len()];
        let mut control: Vec<Vector3<f64>> = Vec::new();
        let mut next: Vec<Vector3<f64>> = vec![Vector3::zeros(); n];
        let mut alignment = RigidTransform::identity();
        let mut residuals = vec![0.0; vis.len()];
        let mut iterations = 0;
        let mut converged = false;
        let mut factor: Option<Cholesky<f64, nalgebra::Dyn>> = None;
        let mut factor_weights: Vec<f64> = Vec::new();
        let mut rhs = DMatrix::zeros(n, 3);
        let mut r = vec![Vector3::zeros(); vis.len()];
        let mut small = SmallFactor::default();
        while iterations < opts.max_iterations {
            iterations += 1;
            alignment = kabsch(&src, &dst, &w).map_err(|e| match e {
                RigidError::TooFewPoints { got } => FitError::TooFewMarkers {
                    visible: got,
                    required: opts.min_markers,
                },
                RigidError::Collinear { spread_mm } => FitError::Collinear { spread_mm },
            })?;
            // M − A P̂: the limit stencils' rows sum to 1, so A (R P̄ + t) = R (A P̄) + t.
            for (rk, (d, s)) in r.iter_mut().zip(dst.iter().zip(&src)) {
                *rk = d - alignment.apply(s);
            }
            if all_visible && w.iter().all(|&x| x == 1.0) {
                // D = (AᵀA + G)⁻¹ Aᵀ (M − A P̂), precomputed as one N × m gain.
                for (c, p) in next.iter_mut().enumerate() {
                    let mut d = Vector3::zeros();
                    for (k, rk) in r.iter().enumerate() {
                        d += self.full_gain[(c, vis[k])] * rk;
                    }
                    *p = alignment.apply(&self.rest[c]) + d;
                }
            } else if let Some(d) = self.woodbury(&vis, &w, &r, &mut small) {
                for (c, p) in next.iter_mut().enumerate() {
                    *p = alignment.apply(&self.rest[c]) + d[c];
                }
            } else {
                // Right-hand side Aᵀ W (M − A P̂), N × 3, from the sparse rows.
                rhs.fill(0.0);
                for (k, &j) in vis.iter().enumerate() {
                    for &(c, a) in &self.rows[j] {
                        for d in 0..3 {
                            rhs[(c, d)] += w[k] * a * r[k][d];
                        }
                    }
                }
                // Weights only change when a residual crosses k; reuse the factor otherwise.
                if factor.is_none() || factor_weights != w {
                    let mut m = self.g.clone();
                    for (k, &j) in vis.iter().enumerate() {
                        for &(c1, a1) in &self.rows[j] {
                            for &(c2, a2) in &self.rows[j] {
                                m[(c1, c2)] += w[k] * a1 * a2;
                            }
                        }
                    }
                    factor = Some(Cholesky::new(m).ok_or(FitError::Singular)?);
                    factor_weights.clone_from(&w);
                }
                factor.as_ref().expect("set above").solve_mut(&mut rhs);
                for (c, p) in next.iter_mut().enumerate() {
                    *p = alignment.apply(&self.rest[c])
                        + Vector3::new(rhs[(c, 0)], rhs[(c, 1)], rhs[(c, 2)]);
                }
            }
            let change = if control.is_empty() {
                f64::INFINITY
            } else {
                control
                    .iter()
                    .zip(&next)
                    .map(|(a, b)| (a - b).norm())
                    .fold(0.0, f64::max)
            };
            std::mem::swap(&mut control, &mut next);
            if next.is_empty() {
                next = vec![Vector3::zeros(); n];
            }
            for (k, &j) in vis.iter().enumerate() {
                residuals[k] = (limit_row(&self.rows[j], &control) - dst[k]).norm();
            }
            if change < opts.tolerance_mm {
                converged = true;
                break;
            }
            let same = w
                .iter()
                .zip(&residuals)
                .all(|(&wk, &rk)| huber_weight(rk, opts.huber_k_mm) == wk);
            if same && iterations < opts.max_iterations {
                // Unchanged weights: the next alignment and solve would repeat this one exactly
                // (same inputs, same arithmetic), moving nothing. It is counted, not recomputed.
                iterations += 1;
                converged = true;
                break;
            }
            for (wk, &r) in w.iter_mut().zip(&residuals) {
                *wk = huber_weight(r, opts.huber_k_mm);
            }
        }
        let mut residuals_mm = vec![None; self.marker_count()];
        let mut weights = vec![None; self.marker_count()];
        for (k, &j) in vis.iter().enumerate() {
            residuals_mm[j] = Some(residuals[k]);
            weights[j] = Some(w[k]);
        }
        let rms_residual_mm =
            (residuals.iter().map(|r| r * r).sum::<f64>() / residuals.len() as f64).sqrt();
        Ok(FrameFit {
            predicted: self.marker_limits(&control),
            control,
            alignment,
            residuals_mm,
            weights,
            rms_residual_mm,
            visible: vis.len(),
            iterations,
            converged,
        })
    }

    /// The displacement D for visible markers `vis` with weights `w` and residuals `r` of the
    /// aligned template, by Woodbury's identity on the all-visible system `H_f = AᵀA + G`:
    ///
    /// ```text
    /// H = H_f − A_Uᵀ C A_U,  c_j = 1 − w_j (w_j = 0 for a missing marker), U = {j : c_j > 0}
    /// D = H⁻¹ Aᵀ Y = Z (Y + E),  Y_j = w_j r_j,  E_U = (C⁻¹ − S_UU)⁻¹ S_U· Y,  E elsewhere 0
    /// ```
    ///
    /// with Z = H_f⁻¹ Aᵀ (`full_gain`) and S = A Z (`hat`): a |U| × |U| Cholesky (cached in
    /// `small` while the weights stay the same) instead of an N × N one. `C⁻¹ − S_UU` is positive
    /// definite exactly when H is; `None` (use the direct solve) if its factorization fails or a
    /// pivot is below 1e-8 of its diagonal, where the subtraction would lose too many digits.
    pub(crate) fn woodbury(
        &self,
        vis: &[usize],
        w: &[f64],
        r: &[Vector3<f64>],
        small: &mut SmallFactor,
    ) -> Option<Vec<Vector3<f64>>> {
        let m = self.marker_count();
        let mut weight = vec![0.0; m];
        let mut y = vec![Vector3::zeros(); m];
        for (k, &j) in vis.iter().enumerate() {
            weight[j] = w[k];
            y[j] = w[k] * r[k];
        }
        if small.weights != weight {
            small.weights.clone_from(&weight);
            small.u = (0..m).filter(|&j| weight[j] < 1.0).collect();
            let u = &small.u;
            let mut k = DMatrix::from_fn(u.len(), u.len(), |a, b| -self.hat[(u[a], u[b])]);
            for (a, &j) in u.iter().enumerate() {
                k[(a, a)] += 1.0 / (1.0 - weight[j]);
            }
            let diag: Vec<f64> = (0..u.len()).map(|a| k[(a, a)]).collect();
            small.factor = Cholesky::new(k).filter(|ch| {
                let l = ch.l_dirty();
                (0..diag.len()).all(|a| l[(a, a)] * l[(a, a)] > 1e-8 * diag[a])
            });
        }
        let ch = small.factor.as_ref()?;
        let u = &small.u;
        let mut e = DMatrix::zeros(u.len(), 3);
        for (a, &i) in u.iter().enumerate() {
            let s: Vector3<f64> = (0..m).map(|j| self.hat[(i, j)] * y[j]).sum();
            for d in 0..3 {
                e[(a, d)] = s[d];
            }
        }
        ch.solve_mut(&mut e);
        for (a, &i) in u.iter().enumerate() {
            y[i] += Vector3::new(e[(a, 0)], e[(a, 1)], e[(a, 2)]);
        }
        Some(
            (0..self.control_count())
                .map(|c| (0..m).map(|j| self.full_gain[(c, j)] * y[j]).sum())
                .collect(),
        )
    }

    /// Indices of the visible markers, after checking count, finiteness and the minimum.
    pub(crate) fn visible(&self, markers: &[Option<Vector3<f64>>]) -> Result<Vec<usize>, FitError> {
        if markers.len() != self.marker_count() {
            return Err(FitError::MarkerCount {
                expected: self.marker_count(),
                got: markers.len(),
            });
        }
        let mut vis = Vec::with_capacity(markers.len());
        for (j, m) in markers.iter().enumerate() {
            if let Some(m) = m {
                if !m.iter().all(|x| x.is_finite()) {
                    return Err(FitError::NonFinite { marker: j });
                }
                vis.push(j);
            }
        }
        if vis.len() < self.options.min_markers {
            return Err(FitError::TooFewMarkers {
                visible: vis.len(),
                required: self.options.min_markers,
            });
        }
        Ok(vis)
    }
}

/// The IRLS weight of Huber's ρ with threshold `k`: 1 inside, k/r outside (∞ disables it).
pub(crate) fn huber_weight(r: f64, k: f64) -> f64 {
    if r <= k { 1.0 } else { k / r }
}

/// The cached small factor of [`FitModel::woodbury`] for one weight set.
#[derive(Default)]
pub(crate) struct SmallFactor {
    /// Per template marker (0 = missing); empty before the first use.
    weights: Vec<f64>,
    /// Markers with weight < 1.
    u: Vec<usize>,
    factor: Option<Cholesky<f64, nalgebra::Dyn>>,
}
