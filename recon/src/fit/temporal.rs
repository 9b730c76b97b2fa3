//! The temporal prior: a wing's shape changes smoothly from frame to frame at 1000 fps, so the
//! fits of neighbouring frames inform each other (issue 18 item 2).
//!
//! # Model
//! Per fitted frame t, with its rigid alignment `P̂_t = R_t P̄ + c_t` and Huber weights held
//! fixed, the fit of `solve` is the posterior mode of a Gaussian model of the displacement in
//! the wing's own frame, `δ_t = R_tᵀ (P_t − P̂_t)` (N × 3, mm; the three columns share every
//! matrix and rotations act on columns, so they are independent):
//!
//! ```text
//! y_tj = a_jᵀ δ_t + e_tj,   y_tj = R_tᵀ (m_tj − P̂_t(a_j)),  e_tj ~ N(0, σ²/w_tj)   (markers)
//! H_t  = Σ_j w_tj a_j a_jᵀ + λ S Q + ε I,   δ̂_t = H_t⁻¹ Σ_j w_tj a_j y_tjᵀ               (the fit)
//! ```
//!
//! The temporal prior penalizes the second time difference of the wing's smooth shape
//! components `α_t = Bᵀ δ_t`, with B (N × r) the r = [`TEMPORAL_MODES`] eigenvectors of the
//! thin-plate matrix Q with the smallest positive eigenvalues (the smoothest bendings: twist,
//! camber and the polynomial shapes up to fifth order). Q's affine null space is left out: it
//! absorbs each frame's alignment error, and smoothing it in time made camber worse:
//!
//! ```text
//! min_δ  Σ_t (δ_t − δ̂_t)ᵀ H_t (δ_t − δ̂_t)  +  μ Σ_t ‖α_{t−1} − 2 α_t + α_{t+1}‖²
//! ```
//!
//! over each run of consecutive fitted frames (a frame that could not be fitted ends a run).
//! Eliminating each frame's other components exactly (they are free given α_t) leaves
//!
//! ```text
//! Σ_t (α_t − α̂_t)ᵀ S_t (α_t − α̂_t) + μ ‖Δ² α‖²,   S_t = (Bᵀ H_t⁻¹ B)⁻¹,  α̂_t = Bᵀ δ̂_t
//! K α = (S_t α̂_t)_t,   K = blockdiag(S_t) + μ (D₂ᵀ D₂ ⊗ I_r)       (block bandwidth 2, `banded`)
//! δ_t = δ̂_t + H_t⁻¹ B S_t (α_t − α̂_t)                              (the rest follows α_t)
//! ```
//!
//! With μ = 0 every frame is its own fit; as μ → ∞ the smooth components move linearly in
//! time through each run. The penalty does not touch the rigid motion (each frame keeps its
//! own alignment) and only r of the N·3 shape components, so a reversal, where the wing's pose
//! turns fastest, is not rounded off by it; the shape's own change at reversal (the camber
//! flipping sign) is, if μ is too large, which is what μ's choice weighs.
//!
//! # Evidence
//! The pipeline passes only the observed markers: with the temporal prior, a gap-filled
//! marker (a spline of the same marker in other frames) is replaced by what the neighbouring
//! frames' surfaces say about that part of the wing.
//!
//! # μ by Mallows' C_p (as λ in `smoothing`)
//! For fixed weights the whole run is a linear smoother of the markers. With n = 3 Σ_t m_t
//! observations and σ̂ the trial's per-coordinate marker noise:
//!
//! ```text
//! C_p(μ) = (RSS(μ) + 2 σ̂² · 3 df(μ)) / n − σ̂²,    RSS = Σ_t Σ_j w_tj ‖a_jᵀ δ_t − y_tj‖²
//! df(μ)  = Σ_t [ tr(H_t⁻¹ M_t) + tr((Z_tt S_t − I) E_t S_t) ]
//! ```
//!
//! with `M_t = Σ_j w_tj a_j a_jᵀ`, `E_t = Bᵀ H_t⁻¹ M_t H_t⁻¹ B` and `Z_tt = (K⁻¹)_tt` (the
//! trace of the hat matrix from the markers to their fitted positions; at μ = 0, Z_tt = S_t⁻¹
//! and df is the frames' own). μ = 0 and a log grid ([`MU_GRID`]) are scored, the best grid
//! point refined by golden-section search in log μ between its neighbours.
//!
//! # Posterior
//! Per frame, α_t | markers ~ N(α_t, σ² Z_tt) and, given α_t, the rest as in the frame's own
//! posterior: a draw is `δ = (I − U_t S_t Bᵀ) z + U_t S_t η`, z ~ N(0, σ² H_t⁻¹),
//! η ~ N(0, σ² Z_tt), U_t = H_t⁻¹ B (module `posterior` for z).
//!
//! # Units
//! mm; μ and λ dimensionless (the weights w are), σ̂ per coordinate in mm.
//!
//! # References
//! - Koehler et al. (2012), J. Exp. Biol. 215:3018 (1000 fps; a fit per frame).
//! - Whittaker (1923), Proc. Edinburgh Math. Soc. 41:63; Eilers (2003), Anal. Chem. 75:3631
//!   (the second-difference penalty).
//! - Rauch, Tung & Striebel (1965), AIAA J. 3:1445 (the same posterior as a smoother).
//! - Mallows (1973), Technometrics 15:661 (C_p).

use nalgebra::{Cholesky, DMatrix, RowDVector, Vector3};

use super::banded::BlockBanded;
use super::model::FitModel;
use super::rigid::RigidTransform;
use super::{FitError, FrameFit};

/// Smooth shape components the prior acts on (module docs): Q's 18 smoothest bendings (as
/// many as the polynomials of degree 2–5 on a plane).
pub const TEMPORAL_MODES: usize = 18;

/// The μ grid: 1e-2 … 1e6, 2 points per decade (then golden-section refinement).
pub const MU_GRID: (f64, f64, usize) = (1e-2, 1e6, 17);

/// Golden-section iterations after the grid (the bracket shrinks to 0.618^8 ≈ 2 % of two grid
/// steps in log μ).
const GOLDEN_STEPS: usize = 8;

/// One observed marker's row in the temporal model.
#[derive(Debug, Clone)]
struct MarkerRow {
    weight: f64,
    /// a_jᵀ δ̂ − y_j: the frame's own residual (template frame, mm).
    residual: Vector3<f64>,
    /// a_jᵀ U S (1 × r): how the residual moves with α − α̂.
    gain: RowDVector<f64>,
}

/// One fitted frame's part in the temporal model (module docs).
#[derive(Debug, Clone)]
pub struct FrameTerm {
    alignment: RigidTransform,
    /// δ̂ (N × 3, template frame, mm).
    delta: DMatrix<f64>,
    /// U S = H⁻¹ B (Bᵀ H⁻¹ B)⁻¹ (N × r).
    gain: DMatrix<f64>,
    /// S (r × r).
    precision: DMatrix<f64>,
    /// α̂ = Bᵀ δ̂ (r × 3).
    alpha: DMatrix<f64>,
    /// tr(H⁻¹ M).
    own_df: f64,
    /// E = Bᵀ H⁻¹ M H⁻¹ B (r × r).
    e: DMatrix<f64>,
    rows: Vec<MarkerRow>,
}

impl FrameTerm {
    /// Observed markers in the frame (3 observations each).
    fn observations(&self) -> usize {
        3 * self.rows.len()
    }
}

/// One score of μ's choice.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TemporalScore {
    pub mu: f64,
    /// C_p, mm² per coordinate (module docs).
    pub cp_mm2: f64,
    /// Effective parameters of the whole wing (per coordinate).
    pub df: f64,
}

/// How the temporal prior's weight was chosen for one wing.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TemporalChoice {
    /// The chosen μ (0: the frames are best left independent).
    pub mu: f64,
    /// Smooth shape components the prior acts on.
    pub modes: usize,
    /// Frames coupled in runs of ≥ 3 consecutive fitted frames.
    pub coupled_frames: usize,
    /// The marker noise C_p was computed with, mm per coordinate.
    pub noise_mm: f64,
    /// C_p at μ = 0, then the grid, then the refinement.
    pub curve: Vec<TemporalScore>,
}

/// One frame after the temporal prior.
#[derive(Debug, Clone)]
pub struct TemporalFrame {
    /// Control points, mm, world.
    pub control: Vec<Vector3<f64>>,
    /// U S (N × r), for posterior draws ([`TemporalFrame::draw`]).
    gain: DMatrix<f64>,
    /// Lower Cholesky factor of Z_tt (r × r).
    cov_factor: DMatrix<f64>,
}

impl FitModel {
    /// The frame's term of the temporal model from its fit (alignment and weights), using the
    /// markers with `evidence[j]` (module docs).
    ///
    /// # Errors
    /// [`FitError::MarkerCount`] for slices of the wrong length, [`FitError::Singular`] if H
    /// cannot be factored.
    pub fn temporal_term(
        &self,
        fit: &FrameFit,
        markers: &[Option<Vector3<f64>>],
        evidence: &[bool],
    ) -> Result<FrameTerm, FitError> {
        let m = self.marker_count();
        for got in [markers.len(), evidence.len(), fit.weights.len()] {
            if got != m {
                return Err(FitError::MarkerCount { expected: m, got });
            }
        }
        let rot_t = fit.alignment.rotation.transpose();
        let data: Vec<(usize, f64, Vector3<f64>)> = (0..m)
            .filter_map(|j| match (fit.weights[j], markers[j], evidence[j]) {
                (Some(w), Some(p), true) => Some((
                    j,
                    w,
                    rot_t * (p - fit.alignment.apply(&self.rest_markers[j])),
                )),
                _ => None,
            })
            .collect();
        self.term_of(fit.alignment, data)
    }

    /// The term of a frame with alignment `alignment` and data `(marker j, weight w_j, y_j)`
    /// (module docs; y_j in the template frame, mm).
    fn term_of(
        &self,
        alignment: RigidTransform,
        used: Vec<(usize, f64, Vector3<f64>)>,
    ) -> Result<FrameTerm, FitError> {
        let n = self.control_count();
        let b = self.temporal_basis();
        let h = self.precision(used.iter().map(|&(j, w, _)| (j, w)));
        let mut rhs = DMatrix::zeros(n, 3);
        for &(j, w, y) in &used {
            for &(c, a) in &self.rows[j] {
                for k in 0..3 {
                    rhs[(c, k)] += w * a * y[k];
                }
            }
        }
        let h = Cholesky::new(h).ok_or(FitError::Singular)?;
        let delta = h.solve(&rhs);
        let u = h.solve(b);
        let s_inv = b.transpose() * &u;
        let precision = Cholesky::new(s_inv).ok_or(FitError::Singular)?.inverse();
        let gain = &u * &precision;
        let alpha = b.transpose() * &delta;
        let mut own_df = 0.0;
        let mut e = DMatrix::zeros(b.ncols(), b.ncols());
        let mut rows = Vec::with_capacity(used.len());
        for (j, w, y) in used {
            let mut a = nalgebra::DVector::zeros(n);
            for &(c, v) in &self.rows[j] {
                a[c] = v;
            }
            own_df += w * a.dot(&h.solve(&a));
            let ua = u.transpose() * &a;
            e += w * &ua * ua.transpose();
            let fitted = delta.transpose() * &a;
            rows.push(MarkerRow {
                weight: w,
                residual: Vector3::new(fitted[0], fitted[1], fitted[2]) - y,
                gain: a.transpose() * &gain,
            });
        }
        Ok(FrameTerm {
            alignment,
            delta,
            gain,
            precision,
            alpha,
            own_df,
            e,
            rows,
        })
    }

    /// Q's smooth basis B (module docs): the [`TEMPORAL_MODES`] smoothest vectors of the
    /// prior's bending subspace ([`FitModel::prior_basis`], whose eigen-decomposition it
    /// shares), selected on first use.
    pub fn temporal_basis(&self) -> &DMatrix<f64> {
        self.temporal_basis
            .get_or_init(|| self.prior_basis().smoothest(TEMPORAL_MODES))
    }
}

/// The runs of consecutive `Some` terms with at least 3 frames: (start, end) index ranges.
fn runs(terms: &[Option<FrameTerm>]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for i in 0..=terms.len() {
        match (terms.get(i).is_some_and(Option::is_some), start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                if i - s >= 3 {
                    out.push((s, i));
                }
                start = None;
            }
            _ => {}
        }
    }
    out
}

/// The banded K of one run at μ (module docs).
fn system(run: &[&FrameTerm], mu: f64) -> BlockBanded {
    let len = run.len();
    let r = run[0].precision.nrows();
    // C = D₂ᵀ D₂ of the run: rows (1, −2, 1) at k, k+1, k+2.
    let mut c0 = vec![0.0; len];
    let mut c1 = vec![0.0; len.saturating_sub(1)];
    let mut c2 = vec![0.0; len.saturating_sub(2)];
    for k in 0..len.saturating_sub(2) {
        let d = [1.0, -2.0, 1.0];
        for i in 0..3 {
            c0[k + i] += d[i] * d[i];
        }
        c1[k] += d[0] * d[1];
        c1[k + 1] += d[1] * d[2];
        c2[k] += d[0] * d[2];
    }
    let eye = DMatrix::<f64>::identity(r, r);
    BlockBanded {
        diag: run
            .iter()
            .zip(&c0)
            .map(|(f, &c)| &f.precision + &eye * (mu * c))
            .collect(),
        sub1: c1.iter().map(|&c| &eye * (mu * c)).collect(),
        sub2: c2.iter().map(|&c| &eye * (mu * c)).collect(),
    }
}

/// One run solved at μ: α per frame and Z_tt.
struct Solved {
    alpha: Vec<DMatrix<f64>>,
    cov: Vec<DMatrix<f64>>,
}

fn solve_run(run: &[&FrameTerm], mu: f64) -> Option<Solved> {
    if mu == 0.0 {
        return Some(Solved {
            alpha: run.iter().map(|f| f.alpha.clone()).collect(),
            cov: run
                .iter()
                .map(|f| Cholesky::new(f.precision.clone()).map(|c| c.inverse()))
                .collect::<Option<_>>()?,
        });
    }
    let l = system(run, mu).cholesky()?;
    let rhs: Vec<DMatrix<f64>> = run.iter().map(|f| &f.precision * &f.alpha).collect();
    Some(Solved {
        alpha: l.solve(&rhs),
        cov: l.inverse_diagonal(),
    })
}

/// RSS and df of one run's solution (module docs).
fn score_run(run: &[&FrameTerm], solved: &Solved) -> (f64, f64) {
    let (mut rss, mut df) = (0.0, 0.0);
    for ((f, a), z) in run.iter().zip(&solved.alpha).zip(&solved.cov) {
        let da = a - &f.alpha;
        for row in &f.rows {
            let shift = &row.gain * &da;
            let r = row.residual + Vector3::new(shift[0], shift[1], shift[2]);
            rss += row.weight * r.norm_squared();
        }
        let r = z.nrows();
        let zs = z * &f.precision - DMatrix::<f64>::identity(r, r);
        df += f.own_df + (zs * &f.e * &f.precision).trace();
    }
    (rss, df)
}

/// C_p of every run at μ (module docs); `None` if a system cannot be factored.
fn cp(runs: &[Vec<&FrameTerm>], mu: f64, sigma: f64, n: f64) -> Option<TemporalScore> {
    let (mut rss, mut df) = (0.0, 0.0);
    for run in runs {
        let s = solve_run(run, mu)?;
        let (r, d) = score_run(run, &s);
        rss += r;
        df += d;
    }
    Some(TemporalScore {
        mu,
        cp_mm2: (rss + 2.0 * sigma * sigma * 3.0 * df) / n - sigma * sigma,
        df,
    })
}

/// Chooses μ by C_p with the per-coordinate marker noise `sigma_mm` and applies it to every
/// run of ≥ 3 consecutive terms (module docs); frames outside such runs are `None`. `None`
/// overall when there is no such run or no observed marker.
pub fn smooth_in_time(
    model: &FitModel,
    terms: &[Option<FrameTerm>],
    sigma_mm: f64,
) -> Option<(TemporalChoice, Vec<Option<TemporalFrame>>)> {
    let spans = runs(terms);
    let groups: Vec<Vec<&FrameTerm>> = spans
        .iter()
        .map(|&(s, e)| terms[s..e].iter().flatten().collect())
        .collect();
    let n: usize = groups.iter().flatten().map(|f| f.observations()).sum();
    if groups.is_empty() || n == 0 {
        return None;
    }
    let n = n as f64;
    let (lo, hi, k) = MU_GRID;
    let step = (hi / lo).ln() / (k - 1) as f64;
    let grid: Vec<f64> = (0..k).map(|i| lo * (step * i as f64).exp()).collect();
    let mut curve: Vec<TemporalScore> = Vec::new();
    let zero = cp(&groups, 0.0, sigma_mm, n)?;
    curve.push(zero);
    for &mu in &grid {
        if let Some(s) = cp(&groups, mu, sigma_mm, n) {
            curve.push(s);
        }
    }
    let (best_i, best) = curve[1..]
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.cp_mm2.total_cmp(&b.1.cp_mm2))
        .map(|(i, s)| (i, *s))?;
    let mut chosen = best;
    if best_i > 0 && best_i + 1 < grid.len() {
        // Golden-section search in log μ between the grid neighbours.
        let (mut a, mut b) = (grid[best_i - 1].ln(), grid[best_i + 1].ln());
        let g = 0.5 * (5f64.sqrt() - 1.0);
        let eval = |x: f64, curve: &mut Vec<TemporalScore>| {
            let s = cp(&groups, x.exp(), sigma_mm, n);
            if let Some(s) = s {
                curve.push(s);
            }
            s.map_or(f64::INFINITY, |s| s.cp_mm2)
        };
        let (mut x1, mut x2) = (b - g * (b - a), a + g * (b - a));
        let (mut f1, mut f2) = (eval(x1, &mut curve), eval(x2, &mut curve));
        for _ in 0..GOLDEN_STEPS {
            if f1 < f2 {
                b = x2;
                (x2, f2) = (x1, f1);
                x1 = b - g * (b - a);
                f1 = eval(x1, &mut curve);
            } else {
                a = x1;
                (x1, f1) = (x2, f2);
                x2 = a + g * (b - a);
                f2 = eval(x2, &mut curve);
            }
        }
        for s in &curve {
            if s.cp_mm2 < chosen.cp_mm2 {
                chosen = *s;
            }
        }
    }
    if zero.cp_mm2 <= chosen.cp_mm2 {
        chosen = zero;
    }
    let out = apply(model, terms, &spans, &groups, chosen.mu)?;
    let b = model.temporal_basis();
    Some((
        TemporalChoice {
            mu: chosen.mu,
            modes: b.ncols(),
            coupled_frames: groups.iter().map(Vec::len).sum(),
            noise_mm: sigma_mm,
            curve,
        },
        out,
    ))
}

/// Every run solved at `mu`, as frames (`None` outside the runs).
fn apply(
    model: &FitModel,
    terms: &[Option<FrameTerm>],
    spans: &[(usize, usize)],
    groups: &[Vec<&FrameTerm>],
    mu: f64,
) -> Option<Vec<Option<TemporalFrame>>> {
    let mut out: Vec<Option<TemporalFrame>> = vec![None; terms.len()];
    for (&(s, _), run) in spans.iter().zip(groups) {
        let solved = solve_run(run, mu)?;
        for (i, ((f, a), z)) in run.iter().zip(&solved.alpha).zip(&solved.cov).enumerate() {
            let delta = &f.delta + &f.gain * (a - &f.alpha);
            let control = model
                .rest
                .iter()
                .enumerate()
                .map(|(c, p)| {
                    let d = Vector3::new(delta[(c, 0)], delta[(c, 1)], delta[(c, 2)]);
                    f.alignment.apply(p) + f.alignment.rotation * d
                })
                .collect();
            out[s + i] = Some(TemporalFrame {
                control,
                gain: f.gain.clone(),
                cov_factor: Cholesky::new(z.clone())?.unpack(),
            });
        }
    }
    Some(out)
}

impl TemporalFrame {
    /// A posterior draw's deviation from [`TemporalFrame::control`] (module docs), given a
    /// draw `z` of the frame's own posterior ([`crate::fit::posterior::Posterior::draw`]) and
    /// a standard normal r × 3 matrix `xi`, at noise `sigma_mm`; world frame (the model is
    /// isotropic, so draws may be taken in any frame).
    pub fn draw(
        &self,
        basis: &DMatrix<f64>,
        z: &[Vector3<f64>],
        xi: &DMatrix<f64>,
        sigma_mm: f64,
    ) -> Vec<Vector3<f64>> {
        let n = z.len();
        let zm = DMatrix::from_fn(n, 3, |c, k| z[c][k]);
        let eta = &self.cov_factor * xi * sigma_mm;
        let d = &zm - &self.gain * (basis.transpose() * &zm) + &self.gain * eta;
        (0..n)
            .map(|c| Vector3::new(d[(c, 0)], d[(c, 1)], d[(c, 2)]))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::StandardNormal;

    use super::*;
    use crate::fit::FitOptions;
    use crate::synth::{self, SynthOptions};

    /// A synthetic wing's model and `frames` consecutive frames of its true markers with
    /// `sigma` mm of noise, marker 3 hidden in frame 1 (its terms use every visible marker).
    fn setup(frames: usize, sigma: f64) -> (FitModel, Vec<Option<FrameTerm>>) {
        let t = synth::generate(&SynthOptions {
            frames: Some(frames),
            ..SynthOptions::default()
        })
        .unwrap();
        let model = FitModel::new(
            &t.wings[1].template,
            FitOptions {
                lambda: 0.01,
                ..FitOptions::default()
            },
        )
        .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let terms = (0..frames)
            .map(|f| {
                let mut markers: Vec<Option<Vector3<f64>>> = t.frames[f].wings[1]
                    .markers
                    .iter()
                    .map(|&m| {
                        Some(
                            m + Vector3::from_fn(|_, _| {
                                sigma * rng.sample::<f64, _>(StandardNormal)
                            }),
                        )
                    })
                    .collect();
                if f == 1 {
                    markers[3] = None;
                }
                let fit = model.fit(&markers).unwrap();
                let all = vec![true; markers.len()];
                Some(model.temporal_term(&fit, &markers, &all).unwrap())
            })
            .collect();
        (model, terms)
    }

    /// H_t of a term's frame: G + Σ w a aᵀ over its data rows.
    fn hessian(model: &FitModel, t: &FrameTerm, markers: &[usize]) -> DMatrix<f64> {
        model.precision(t.rows.iter().zip(markers).map(|(r, &j)| (j, r.weight)))
    }

    /// The reduced solve (α by the banded system, the rest by each frame's conditional) is
    /// the minimum of the joint objective: its gradient
    /// 2 H_t (δ_t − δ̂_t) + 2 μ B (D₂ᵀ D₂ α)_t vanishes in every frame.
    #[test]
    fn the_reduced_solve_is_the_joint_minimum() {
        let (model, terms) = setup(5, 0.05);
        let b = model.temporal_basis().clone();
        let mu = 3.0;
        let spans = runs(&terms);
        assert_eq!(spans, vec![(0, 5)]);
        let groups: Vec<Vec<&FrameTerm>> = vec![terms.iter().flatten().collect()];
        let out = apply(&model, &terms, &spans, &groups, mu).unwrap();
        let m = model.marker_count();
        let deltas: Vec<DMatrix<f64>> = terms
            .iter()
            .zip(&out)
            .map(|(t, o)| {
                let t = t.as_ref().unwrap();
                let o = o.as_ref().unwrap();
                let rt = t.alignment.rotation.transpose();
                DMatrix::from_fn(model.control_count(), 3, |c, k| {
                    (rt * (o.control[c] - t.alignment.apply(&model.rest[c])))[k]
                })
            })
            .collect();
        let alphas: Vec<DMatrix<f64>> = deltas.iter().map(|d| b.transpose() * d).collect();
        for (i, (t, d)) in terms.iter().zip(&deltas).enumerate() {
            let t = t.as_ref().unwrap();
            let used: Vec<usize> = (0..m).filter(|&j| i != 1 || j != 3).collect();
            let h = hessian(&model, t, &used);
            let mut temporal = DMatrix::zeros(b.ncols(), 3);
            // (D₂ᵀ D₂ α)_i = Σ_k D_ki (α_k − 2 α_{k+1} + α_{k+2}).
            for k in 0..3 {
                let second = &alphas[k] - 2.0 * &alphas[k + 1] + &alphas[k + 2];
                for (off, c) in [(0, 1.0), (1, -2.0), (2, 1.0)] {
                    if k + off == i {
                        temporal += c * &second;
                    }
                }
            }
            let grad = &h * (d - &t.delta) + mu * &b * temporal;
            let scale = (&h * &t.delta).amax();
            assert!(
                grad.amax() < 1e-8 * scale,
                "frame {i}: {} vs {scale}",
                grad.amax()
            );
        }
    }

    /// df(μ) is the trace of the hat matrix: the summed derivative of every fitted marker
    /// coordinate by its own observation (finite differences of the linear smoother).
    #[test]
    fn df_is_the_trace_of_the_hat_matrix() {
        let (model, terms) = setup(4, 0.05);
        let mu = 2.0;
        let score = |terms: &[Option<FrameTerm>]| {
            let groups: Vec<Vec<&FrameTerm>> = vec![terms.iter().flatten().collect()];
            let s = solve_run(&groups[0], mu).unwrap();
            groups[0]
                .iter()
                .zip(&s.alpha)
                .map(|(f, a)| {
                    let da = a - &f.alpha;
                    f.rows
                        .iter()
                        .map(|r| {
                            let sh = &r.gain * &da;
                            r.residual + Vector3::new(sh[0], sh[1], sh[2])
                        })
                        .collect::<Vec<_>>()
                })
                .collect::<Vec<_>>()
        };
        let groups: Vec<Vec<&FrameTerm>> = vec![terms.iter().flatten().collect()];
        let n: usize = groups[0].iter().map(|f| f.observations()).sum();
        let df = cp(&groups, mu, 0.1, n as f64).unwrap().df;
        let m = model.marker_count();
        // Rebuild each frame from its data with one observation moved by h (linear: exact).
        let data = |i: usize, t: &FrameTerm| -> Vec<(usize, f64, Vector3<f64>)> {
            let used: Vec<usize> = (0..m).filter(|&j| i != 1 || j != 3).collect();
            t.rows
                .iter()
                .zip(used)
                .map(|(r, j)| {
                    let a = DMatrix::from_fn(1, model.control_count(), |_, c| model.a[(j, c)]);
                    let fitted = &a * &t.delta;
                    (
                        j,
                        r.weight,
                        Vector3::new(fitted[0], fitted[1], fitted[2]) - r.residual,
                    )
                })
                .collect()
        };
        let base = score(&terms);
        let h = 1e-3;
        let mut trace = 0.0;
        for i in 0..terms.len() {
            let t = terms[i].as_ref().unwrap();
            let d = data(i, t);
            for r in 0..d.len() {
                for k in 0..3 {
                    let mut moved = d.clone();
                    moved[r].2[k] += h;
                    let mut ts = terms.clone();
                    ts[i] = Some(model.term_of(t.alignment, moved.clone()).unwrap());
                    let s = score(&ts);
                    // fitted = residual + y: d fitted / d y = d residual / d y + 1.
                    trace += (s[i][r][k] - base[i][r][k]) / h + 1.0;
                }
            }
        }
        let trace = trace / 3.0;
        assert!((trace - df).abs() < 1e-6 * df.max(1.0), "{trace} vs {df}");
        let own: f64 = groups[0].iter().map(|f| f.own_df).sum();
        assert!(
            df < own,
            "coupling the frames removes parameters: {df} vs {own}"
        );
    }

    /// μ = 0 leaves every frame its own fit, and with large μ the smooth components move
    /// linearly through the run; C_p's choice lies on the curve it reports.
    #[test]
    fn mu_spans_independent_to_linear_and_cp_is_reported() {
        let (model, terms) = setup(6, 0.05);
        let spans = runs(&terms);
        let groups: Vec<Vec<&FrameTerm>> = vec![terms.iter().flatten().collect()];
        let zero = apply(&model, &terms, &spans, &groups, 0.0).unwrap();
        for (t, o) in terms.iter().zip(&zero) {
            let (t, o) = (t.as_ref().unwrap(), o.as_ref().unwrap());
            let c = t.alignment.apply(&model.rest[0])
                + t.alignment.rotation
                    * Vector3::new(t.delta[(0, 0)], t.delta[(0, 1)], t.delta[(0, 2)]);
            assert!((o.control[0] - c).norm() < 1e-12);
        }
        let s = solve_run(&groups[0], 1e9).unwrap();
        for k in 0..4 {
            let second = &s.alpha[k] - 2.0 * &s.alpha[k + 1] + &s.alpha[k + 2];
            assert!(
                second.amax() < 1e-6 * s.alpha[k].amax().max(1e-3),
                "{}",
                second.amax()
            );
        }
        let (choice, frames) = smooth_in_time(&model, &terms, 0.05).unwrap();
        assert_eq!(choice.coupled_frames, 6);
        assert_eq!(choice.modes, TEMPORAL_MODES);
        assert!(frames.iter().all(Option::is_some));
        let best = choice
            .curve
            .iter()
            .map(|s| s.cp_mm2)
            .fold(f64::INFINITY, f64::min);
        let at = choice.curve.iter().find(|s| s.mu == choice.mu).unwrap();
        assert_eq!(at.cp_mm2, best);
    }

    #[test]
    fn a_frame_that_was_not_fitted_ends_a_run() {
        let (_, mut terms) = setup(8, 0.05);
        terms[2] = None;
        terms[6] = None;
        assert_eq!(runs(&terms), vec![(3, 6)]);
    }
}
