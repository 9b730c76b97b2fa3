//! The fit's posterior and prior as Gaussian distributions of the control points, and draws
//! from them (issue 18 items 3–4; docs/method.md, "Uncertainty").
//!
//! # Model
//! The penalized least squares of `solve` is the posterior mode of the linear Gaussian model
//! behind it (Wahba 1978; Silverman 1985 §6): with the final alignment P̂ and Huber weights
//! w_j held fixed, per coordinate of the displacement D = P − P̂,
//!
//! ```text
//! m_j = a_jᵀ(P̂ + D) + e_j,   e_j ~ N(0, σ²/w_j)            (the markers, j ∈ V)
//! D ~ N(0, σ² G⁻¹),          G = λ S Q + ε I               (the thin-plate prior)
//! D | m ~ N(D̂, σ² H⁻¹),     H = Σ_{j∈V} w_j a_j a_jᵀ + G    (the posterior)
//! ```
//!
//! σ the per-coordinate marker noise (mm). The three coordinates share H and are independent.
//! The posterior covariance includes the smoothing's bias as well as its variance, which is
//! why Bayesian intervals of a penalized fit hold close to their nominal coverage on average
//! over the surface (Wahba 1983; Nychka 1988), where the frequentist `σ² H⁻¹AᵀWAH⁻¹` would
//! be too narrow wherever the prior pulls.
//!
//! # Draws
//! - Posterior: δ = σ L⁻ᵀ z, z ~ N(0, I) (N × 3), with H = L Lᵀ; Cov(δ) = σ² H⁻¹.
//! - Prior, on the bending subspace only: Q = V Λ Vᵀ, δ = Σ_{Λ_i > 0} z_i σ (λ S Λ_i)^(−1/2) v_i.
//!   Q's null space (affine maps of the flat template) carries only the ridge ε in G, an
//!   improper prior; twist and camber are zero on every affine image of a flat wing, so to
//!   first order they depend only on the bending part, and the prior draws leave the affine
//!   part where the fit put it.
//!
//! # Identifiability
//! For a quantity g linear in D, its posterior-to-prior s.d. ratio is
//! `ρ = sqrt(gᵀH⁻¹g / gᵀ(λSQ)⁺g)` ∈ (0, 1], independent of σ: ρ ≈ 1 when the markers have
//! added nothing to what the prior says (camber along a chord that only two markers cross),
//! ρ → 0 when they determine it (the pipeline's `uncertainty` module).
//!
//! # Units
//! mm; σ per coordinate, mm.
//!
//! # References
//! - Wahba (1978), *Improper priors, spline smoothing and the problem of guarding against
//!   model errors in regression*, J. R. Stat. Soc. B 40:364–372.
//! - Wahba (1983), *Bayesian "confidence intervals" for the cross-validated smoothing spline*,
//!   J. R. Stat. Soc. B 45:133–150; Nychka (1988), JASA 83:1134–1143.
//! - Silverman (1985), *Some aspects of the spline smoothing approach to non-parametric
//!   regression curve fitting*, J. R. Stat. Soc. B 47:1–52.

use nalgebra::{Cholesky, DMatrix, DVector, Dyn, SymmetricEigen, Vector3};
use rand::Rng;
use rand_distr::StandardNormal;

use super::FitError;
use super::model::FitModel;

/// Eigenvalues of Q below this fraction of the largest are its null space (the affine maps:
/// exactly zero up to round-off, ~1e-13 relative).
const NULL_EIGENVALUE: f64 = 1e-9;

/// The posterior of one frame's fit (module docs): the Cholesky factor of H.
#[derive(Debug, Clone)]
pub struct Posterior {
    factor: Cholesky<f64, Dyn>,
}

/// The thin-plate prior's bending subspace: Q's eigenvectors with positive eigenvalues.
#[derive(Debug, Clone)]
pub struct PriorBasis {
    /// N × r, orthonormal columns v_i.
    vectors: DMatrix<f64>,
    /// Λ_i, the matching eigenvalues of the unscaled Q.
    values: DVector<f64>,
}

impl PriorBasis {
    /// Q's bending subspace (module docs).
    pub(crate) fn new(q: &DMatrix<f64>) -> Self {
        let eig = SymmetricEigen::new(q.clone());
        let max = eig.eigenvalues.iter().copied().fold(0.0, f64::max);
        let keep: Vec<usize> = (0..eig.eigenvalues.len())
            .filter(|&i| eig.eigenvalues[i] > NULL_EIGENVALUE * max)
            .collect();
        PriorBasis {
            vectors: eig.eigenvectors.select_columns(&keep),
            values: DVector::from_iterator(keep.len(), keep.iter().map(|&i| eig.eigenvalues[i])),
        }
    }

    /// Dimension of the bending subspace (N minus Q's null space).
    pub fn rank(&self) -> usize {
        self.values.len()
    }

    /// The `k` smoothest bending vectors (smallest Λ_i; all of them when there are fewer),
    /// N × k, orthonormal: the temporal prior's basis (module `temporal`).
    pub(crate) fn smoothest(&self, k: usize) -> DMatrix<f64> {
        let mut order: Vec<usize> = (0..self.values.len()).collect();
        order.sort_by(|&a, &b| self.values[a].total_cmp(&self.values[b]));
        order.truncate(k);
        self.vectors.select_columns(&order)
    }
}

impl FitModel {
    /// The posterior of a fit whose markers carry `weights` (module docs; a fit's final Huber
    /// weights, [`FrameFit::weights`], `None` for a marker that is not evidence): H assembled
    /// from those markers' sparse rows, and factored.
    ///
    /// The pipeline passes `None` for gap-filled markers as well as missing ones: an
    /// interpolated position is a spline of the other frames, not a measurement with the
    /// click noise, and counting it as one would make the frames with the most gaps look the
    /// most certain.
    ///
    /// # Errors
    /// [`FitError::MarkerCount`] if `weights` does not have one entry per template marker,
    /// [`FitError::Singular`] if H cannot be factored.
    pub fn posterior(&self, weights: &[Option<f64>]) -> Result<Posterior, FitError> {
        if weights.len() != self.marker_count() {
            return Err(FitError::MarkerCount {
                expected: self.marker_count(),
                got: weights.len(),
            });
        }
        let h = self.precision(
            weights
                .iter()
                .enumerate()
                .filter_map(|(j, w)| w.map(|w| (j, w))),
        );
        Ok(Posterior {
            factor: Cholesky::new(h).ok_or(FitError::Singular)?,
        })
    }

    /// H = Σ_j w_j a_j a_jᵀ + G over the markers `(j, w_j)` (module docs), assembled from
    /// their sparse rows: the posterior precision of one coordinate of the displacement.
    pub(crate) fn precision(
        &self,
        markers: impl IntoIterator<Item = (usize, f64)>,
    ) -> DMatrix<f64> {
        let mut h = self.g.clone();
        for (j, w) in markers {
            let row = &self.rows[j];
            for &(c1, a1) in row {
                for &(c2, a2) in row {
                    h[(c1, c2)] += w * a1 * a2;
                }
            }
        }
        h
    }

    /// The prior's bending subspace (module docs), computed on first use and shared by every
    /// model with the same template (it does not depend on λ).
    pub fn prior_basis(&self) -> &PriorBasis {
        self.prior_basis.get_or_init(|| PriorBasis::new(&self.q))
    }

    /// The prior's RMS control-vertex displacement at marker noise `sigma_mm`,
    /// sqrt(3 σ² Σ_i (λ S Λ_i)⁻¹ / N) (mm; the bending subspace, module docs).
    pub fn prior_rms_mm(&self, sigma_mm: f64) -> f64 {
        let basis = self.prior_basis();
        let scale = self.options.lambda * self.area_mm2;
        let s: f64 = basis.values.iter().map(|v| 1.0 / (scale * v)).sum();
        sigma_mm * (3.0 * s / self.control_count() as f64).sqrt()
    }

    /// One draw of the prior's bending displacement with marker noise `sigma_mm` (module
    /// docs), mm per control vertex.
    pub fn prior_draw<R: Rng + ?Sized>(&self, sigma_mm: f64, rng: &mut R) -> Vec<Vector3<f64>> {
        let basis = self.prior_basis();
        let scale = self.options.lambda * self.area_mm2;
        let z = DMatrix::from_fn(basis.rank(), 3, |i, _| {
            let s: f64 = rng.sample(StandardNormal);
            s * sigma_mm / (scale * basis.values[i]).sqrt()
        });
        to_points(&(&basis.vectors * z))
    }
}

impl Posterior {
    /// One draw δ ~ N(0, σ² H⁻¹) per coordinate (module docs), mm per control vertex.
    pub fn draw<R: Rng + ?Sized>(&self, sigma_mm: f64, rng: &mut R) -> Vec<Vector3<f64>> {
        let n = self.factor.l_dirty().nrows();
        let z = DMatrix::from_fn(n, 3, |_, _| {
            let s: f64 = rng.sample(StandardNormal);
            s * sigma_mm
        });
        // Lᵀ δ = z reads only L's lower triangle, so the factor's storage serves as it is.
        let d = self
            .factor
            .l_dirty()
            .tr_solve_lower_triangular(&z)
            .expect("a Cholesky factor has a positive diagonal");
        to_points(&d)
    }

    /// The per-coordinate noise that the markers' leave-one-out residuals imply (mm), robustly
    /// over the markers with a weight and a residual:
    ///
    /// ```text
    /// σ̃² = median_j ( w_j ‖r_j‖² / (1 − h_jj) ) / 2.366,   h_jj = w_j a_jᵀ H⁻¹ a_j
    /// ```
    ///
    /// r_j/(1 − h_jj) is marker j's leave-one-out residual (Sherman–Morrison), so under the
    /// model ‖r_j‖²/(1 − h_jj) ~ σ² χ²₃, whose median is 2.366 σ²: σ̃ estimates σ when the
    /// model holds and exceeds it by the surface's own error between markers when it does not
    /// (a wing bending in a way the thin-plate prior does not expect, a wrong gap-filled
    /// marker pulling the fit). The median keeps one lone marker (h_jj ≈ 1, whose removal
    /// leaves its corner of the wing to the prior) from deciding the frame. `None` without
    /// such a marker.
    pub fn loo_sigma_mm(
        &self,
        model: &FitModel,
        weights: &[Option<f64>],
        residuals_mm: &[Option<f64>],
    ) -> Option<f64> {
        /// Median of χ² with 3 degrees of freedom.
        const CHI2_3_MEDIAN: f64 = 2.366;
        let n = model.control_count();
        let mut z: Vec<f64> = Vec::new();
        for ((row, w), r) in model.rows.iter().zip(weights).zip(residuals_mm) {
            let (Some(w), Some(r)) = (*w, *r) else {
                continue;
            };
            let mut a = DVector::zeros(n);
            for &(c, v) in row {
                a[c] = v;
            }
            let h = w * self.variance(&a, 1.0);
            if h < 1.0 - 1e-9 {
                z.push(w * r * r / (1.0 - h));
            }
        }
        if z.is_empty() {
            return None;
        }
        z.sort_by(f64::total_cmp);
        let m = z.len();
        let median = if m % 2 == 1 {
            z[m / 2]
        } else {
            0.5 * (z[m / 2 - 1] + z[m / 2])
        };
        Some((median / CHI2_3_MEDIAN).sqrt())
    }

    /// The posterior variance of the linear functional `g` of one coordinate of the control
    /// points, σ² gᵀ H⁻¹ g (mm²).
    pub fn variance(&self, g: &DVector<f64>, sigma_mm: f64) -> f64 {
        sigma_mm * sigma_mm * g.dot(&self.factor.solve(g))
    }
}

fn to_points(m: &DMatrix<f64>) -> Vec<Vector3<f64>> {
    (0..m.nrows())
        .map(|c| Vector3::new(m[(c, 0)], m[(c, 1)], m[(c, 2)]))
        .collect()
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::fit::FitOptions;
    use crate::synth::{self, SynthOptions};

    fn model_and_fit() -> (FitModel, crate::fit::FrameFit) {
        let t = synth::generate(&SynthOptions {
            wing_beats: 0.1,
            ..SynthOptions::default()
        })
        .unwrap();
        let w = &t.wings[1];
        let model = FitModel::new(
            &w.template,
            FitOptions {
                lambda: 0.01,
                ..FitOptions::default()
            },
        )
        .unwrap();
        let mut markers: Vec<Option<Vector3<f64>>> = t.frames[0].wings[1]
            .markers
            .iter()
            .map(|&m| Some(m))
            .collect();
        markers[3] = None;
        let fit = model.fit(&markers).unwrap();
        (model, fit)
    }

    /// The sample covariance of 4 000 posterior draws matches σ² H⁻¹ on a few functionals
    /// (within 4.5 standard errors of a variance estimate, sqrt(2/n) ≈ 2.2 % relative each).
    #[test]
    fn posterior_draws_have_the_posterior_covariance() {
        let (model, fit) = model_and_fit();
        let post = model.posterior(&fit.weights).unwrap();
        let n = model.control_count();
        let sigma = 0.05;
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let gs: Vec<DVector<f64>> = [0, n / 3, n - 1]
            .iter()
            .map(|&c| DVector::from_fn(n, |i, _| if i == c { 1.0 } else { 0.0 }))
            .chain([DVector::from_fn(n, |i, _| (i as f64 * 0.37).sin())])
            .collect();
        let draws: Vec<Vec<Vector3<f64>>> = (0..4000).map(|_| post.draw(sigma, &mut rng)).collect();
        for g in &gs {
            let want = post.variance(g, sigma);
            for d in 0..3 {
                let got = draws
                    .iter()
                    .map(|x| (0..n).map(|c| g[c] * x[c][d]).sum::<f64>().powi(2))
                    .sum::<f64>()
                    / draws.len() as f64;
                assert!(
                    (got / want - 1.0).abs() < 4.5 * (2.0f64 / 4000.0).sqrt(),
                    "coordinate {d}: sample variance {got:.3e}, σ²gᵀH⁻¹g {want:.3e}"
                );
            }
        }
    }

    /// Prior draws are pure bending: they cost λ S Σ_c δ_cᵀ Q δ_c = σ² r on average (r the
    /// bending rank, per coordinate: E zᵀz = r), and are orthogonal to Q's null space (an affine
    /// map of the flat template has zero thin-plate energy, so Q P̄ = 0 column by column).
    #[test]
    fn prior_draws_bend_and_never_stretch() {
        let (model, _) = model_and_fit();
        let basis = model.prior_basis();
        let n = model.control_count();
        assert_eq!(
            basis.rank(),
            n - 3,
            "Q's null space is the affine maps (1, u, v)"
        );
        let sigma = 0.05;
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let k = 400;
        let mut energy = 0.0;
        let rest = model.rest_control();
        for _ in 0..k {
            let d = model.prior_draw(sigma, &mut rng);
            for dim in 0..3 {
                let v = DVector::from_iterator(n, d.iter().map(|p| p[dim]));
                energy += model.options.lambda * model.area_mm2 * v.dot(&(&model.q * &v));
                // Orthogonal to the affine functions 1, u, v of the flat rest cage.
                for f in [
                    DVector::from_element(n, 1.0),
                    DVector::from_fn(n, |c, _| rest[c].x),
                    DVector::from_fn(n, |c, _| rest[c].y),
                ] {
                    assert!(v.dot(&f).abs() < 1e-9 * v.norm() * f.norm() * n as f64);
                }
            }
        }
        let mean = energy / k as f64 / 3.0;
        let want = sigma * sigma * basis.rank() as f64;
        assert!(
            (mean / want - 1.0).abs() < 0.05,
            "mean energy {mean:.4e}, σ² r {want:.4e}"
        );
    }
}
