//! The thin-plate weight λ chosen per wing from the trial's own evidence: Mallows' C_p (SURE)
//! with the marker noise of the trial's DLTdv residuals (the default), restricted maximum
//! likelihood (REML) or generalized cross-validation (GCV), pooled over the wing's frames, with
//! the closed-form leave-one-marker-out error as a diagnostic (docs/method.md, "Smoothing").
//!
//! # The smoother
//! Per frame f, with the visible markers V_f, their final Huber weights W_f and the aligned
//! template's marker residuals y_f = M_f − A_f P̂_f (m_f × 3, mm), the fit of module `solve` is
//! the penalized least squares
//!
//! ```text
//! D_f(μ) = (A_fᵀ W_f A_f + ε I + μ Q)⁻¹ A_fᵀ W_f y_f,    μ = λ S
//! ```
//!
//! (Q the thin-plate matrix of `prior`, S the flat area, ε the ridge of `model`, ~1e-6 of the
//! data term). Q annihilates affine displacements and every rigid re-alignment of the flat
//! template is affine, so for fixed weights the fit is a **linear smoother** of the markers:
//! the alignment only moves data within Q's null space, which the smoother reproduces.
//!
//! # One decomposition per frame (Demmler–Reinsch basis)
//! Q's null space is known: the control displacements N₀ = [1, x, y] of the flat rest cage
//! (their limit fields are affine; module `prior`). Split D = N₀ α + T γ with T = P₁ L⁻ᵀ, P₁
//! an orthonormal basis of N₀'s complement and P₁ᵀ Q P₁ = L Lᵀ, so the penalty is μ‖γ‖² and α
//! is free. Let F (m × (m − 3)) be an orthonormal basis of the complement of the columns of
//! W^½ A_f N₀ (what α can fit), y_r = Fᵀ W^½ y_f, and F ᵀ W^½ A_f T = U diag(√s) Vᵀ (thin SVD,
//! r = min(m − 3, N − 3) components). With z = Uᵀ y_r (r × 3) and |z_i|² summed over the three
//! coordinates (they share the matrix), every quantity is a sum over r components (Wahba 1990
//! §4; Wood 2017 §6.2), exactly:
//!
//! ```text
//! tr H(μ) = 3 + Σ_i s_i / (s_i + μ)                       (effective parameters per coordinate)
//! RSS(μ)  = p + Σ_i |z_i|² (μ / (s_i + μ))²,   p = ‖y_r − U z‖²  (what no displacement reaches)
//! ```
//!
//! So trying any μ costs O(r) per frame. (The fit's ridge ε, 1e-6 of the data term, is left
//! out: it moves these by ~1e-6.)
//!
//! # The criteria, pooled over the frames of one wing
//! With n = Σ_f 3 m_f observations:
//!
//! ```text
//! GCV(λ)  = n · Σ_f RSS_f / (n − 3 Σ_f tr H_f)²                            (Craven & Wahba 1979)
//! REML(λ) = 3 Σ_f Σ_i log(1 + s_i/μ) + n_R log σ̂²(λ)                      (Wahba 1985; Wood 2011)
//! σ̂²(λ)   = Σ_f (p_f + Σ_i |z_i|² μ/(s_i + μ)) / n_R,      n_R = Σ_f 3 (m_f − 3)
//! C_p(λ)  = (Σ_f RSS_f + 2 σ̂_m² · 3 Σ_f tr H_f) / n − σ̂_m²                 (Mallows 1973; Stein 1981)
//! ```
//!
//! C_p (SURE) is an unbiased estimate of the mean squared error of the fitted markers when the
//! marker noise σ̂_m is known; here it is the trial's own per-coordinate noise from the DLTdv
//! residuals (module `noise`), independent of the fit. With exact clicks (σ̂_m = 0) it is the
//! RSS, and λ goes to the bottom of the grid: the markers are interpolated.
//!
//! REML is −2 log of the restricted likelihood of the Gaussian model the penalty implies
//! (marker errors N(0, σ² W⁻¹) per coordinate, the bending components N(0, σ²/μ)), with σ²
//! profiled out and the affine null space α treated as fixed effects. REML and GCV need no
//! noise estimate.
//!
//! # Why C_p is the default (recorded numbers)
//! From `fit::tests::smoothing::chosen_lambda_is_near_the_best_on_a_grid` (3 layouts × 3 click
//! noise levels, 6 frames over one wing-beat, each wing's λ chosen from its own frames; surface
//! RMS against the exact truth, relative to the best single λ of a grid): C_p is within 10 %
//! of the grid's best in 8 of 9 cases (dense layout at 0.35 px: 13 %) and interpolates exact
//! markers (best or better than the grid in all three layouts). REML and GCV, which must learn
//! the noise from the same residuals they smooth, cannot tell exact markers from the cage's own
//! misfit (noise-free, they chose λ ≈ 1e-2 where 1e-4 or less is best: 0.101 vs 0.057 mm on the
//! default layout), and on the sparse layout at 0.7 px they drove some wings to the top of the
//! grid (15 % and 10 % above the best). The literature's preference for REML over GCV (Reiss &
//! Ogden 2009, JRSS B 71:505; Wood 2011, JRSS B 73:3) holds where σ is unknown; here it is
//! measured independently, by the cameras' disagreement.
//!
//! The minimum is searched on a log grid of λ ([`LAMBDA_GRID`]) and refined by golden-section
//! search between the grid neighbours of the best grid point. λ is not clamped beyond the grid.
//!
//! # Leave-one-marker-out (diagnostic)
//! For a linear smoother the held-out prediction error of marker j is e_j / (1 − H_jj)
//! (Allen's PRESS), with e_j its residual and H_jj = (P₀)_jj + Σ_i (FU)_ji² s_i/(s_i + μ) its
//! leverage (P₀ the projection onto the columns of W^½ A_f N₀). [`SmoothingChoice::loo_rms_mm`] is its RMS over all
//! visible markers at the chosen λ (3D distance, mm), reported beside every grid point.
//!
//! # Units
//! y, residuals and the LOO error mm; λ dimensionless (μ = λ S, S in mm²); σ̂ mm per coordinate.
//!
//! # References
//! - Craven & Wahba (1979), Numer. Math. 31:377 (GCV).
//! - Wahba (1985), Ann. Stat. 13:1378; Wahba (1990), *Spline Models for Observational Data*,
//!   SIAM, ch. 4 (GCV and generalized maximum likelihood, the eigen form).
//! - Wood (2011), JRSS B 73:3; Wood (2017), *Generalized Additive Models*, 2nd ed., §6.2.
//! - Reiss & Ogden (2009), JRSS B 71:505 (REML vs GCV for smoothing-parameter choice).
//! - Mallows (1973), Technometrics 15:661 (C_p); Stein (1981), Ann. Stat. 9:1135 (SURE).
//! - Allen (1974), Technometrics 16:125 (PRESS).

use nalgebra::{Cholesky, DMatrix, Vector3};

use super::model::FitModel;
use super::{FitError, FrameFit};

/// How λ is set for a wing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LambdaRule {
    /// Restricted maximum likelihood over the wing's frames (module docs).
    Reml,
    /// Generalized cross-validation over the wing's frames (module docs).
    Gcv,
    /// Mallows' C_p (SURE) over the wing's frames, with the marker noise σ̂ of the trial's
    /// DLTdv residuals (module docs; the default).
    #[default]
    Cp,
    /// λ_ref·(σ̂/σ_ref)² from the trial's DLTdv residuals, clamped (module `noise`).
    NoiseScaled,
    /// As configured.
    Fixed,
}

impl LambdaRule {
    /// The criterion this rule minimizes, if it is one.
    pub fn criterion(self) -> Option<Criterion> {
        match self {
            LambdaRule::Reml => Some(Criterion::Reml),
            LambdaRule::Gcv => Some(Criterion::Gcv),
            LambdaRule::Cp => Some(Criterion::Cp),
            LambdaRule::NoiseScaled | LambdaRule::Fixed => None,
        }
    }
}

/// A data-driven criterion for λ (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Criterion {
    Reml,
    Gcv,
    Cp,
}

/// The λ grid: 1e-5 … 1e2, 6 points per decade (the golden-section refinement takes the
/// minimum between grid points). Below 1e-5 the fit interpolates the markers; above 1e2 it is
/// the rigid template.
pub const LAMBDA_GRID: (f64, f64, usize) = (1e-5, 1e2, 43);

/// At most this many frames of a wing enter the criterion (evenly spaced over the trial):
/// enough for the pooled criterion to be flat in its noise (thousands of observations), few
/// enough that a 1000-frame trial chooses λ in milliseconds.
pub const MAX_SELECTION_FRAMES: usize = 300;

/// One frame's spectral summary (module docs): everything the criteria need.
#[derive(Debug, Clone)]
pub struct FrameSpectrum {
    /// s_i (r).
    s: Vec<f64>,
    /// |z_i|² summed over the three coordinates (r).
    z2: Vec<f64>,
    /// p = ‖y_r − U z‖².
    perp: f64,
    /// For the leave-one-out residuals: FU (m × r), z (r × 3), F(y_r − Uz) (m × 3), diag P₀
    /// (m) and W^-½ (m).
    fu: DMatrix<f64>,
    z: DMatrix<f64>,
    e_perp: DMatrix<f64>,
    p0: Vec<f64>,
    inv_sqrt_w: Vec<f64>,
}

impl FrameSpectrum {
    /// Visible markers m_f.
    pub fn markers(&self) -> usize {
        self.fu.nrows()
    }

    /// (RSS, tr H per coordinate, REML numerator, REML log term) at μ (module docs).
    pub(crate) fn terms(&self, mu: f64) -> (f64, f64, f64, f64) {
        let (mut rss, mut tr, mut num, mut logdet) = (self.perp, 3.0, self.perp, 0.0);
        for (&s, &z2) in self.s.iter().zip(&self.z2) {
            let shrink = mu / (s + mu);
            rss += z2 * shrink * shrink;
            tr += s / (s + mu);
            num += z2 * shrink;
            logdet += (1.0 + s / mu).ln();
        }
        (rss, tr, num, logdet)
    }

    /// Σ_j |e_j/(1 − H_jj)|² over the visible markers, mm² (module docs).
    pub(crate) fn press(&self, mu: f64) -> f64 {
        let r = self.s.len();
        let mut sum = 0.0;
        for j in 0..self.fu.nrows() {
            let mut e = Vector3::new(
                self.e_perp[(j, 0)],
                self.e_perp[(j, 1)],
                self.e_perp[(j, 2)],
            );
            let mut h = self.p0[j];
            for i in 0..r {
                let f = self.fu[(j, i)];
                let shrink = mu / (self.s[i] + mu);
                e += f * shrink * Vector3::new(self.z[(i, 0)], self.z[(i, 1)], self.z[(i, 2)]);
                h += f * f * self.s[i] / (self.s[i] + mu);
            }
            sum += (e * self.inv_sqrt_w[j] / (1.0 - h).max(1e-9)).norm_squared();
        }
        sum
    }
}

/// What [`FitModel::spectrum`] needs of the template, built once ([`FitModel::smoothing_basis`]).
#[derive(Debug, Clone)]
pub struct SmoothingBasis {
    /// N₀ (N × 3): the flat rest cage's [1, x, y], Q's null space.
    null: DMatrix<f64>,
    /// T = P₁ L⁻ᵀ (N × (N − 3)).
    t: DMatrix<f64>,
}

/// One grid point of the criterion curve.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CurvePoint {
    pub lambda: f64,
    /// GCV score, mm² (module docs).
    pub gcv: f64,
    /// REML score (−2 log restricted likelihood up to a constant; only differences matter).
    pub reml: f64,
    /// C_p score, mm² (module docs); `None` without a noise estimate.
    pub cp: Option<f64>,
    /// Closed-form leave-one-marker-out RMS, mm.
    pub loo_rms_mm: f64,
    /// Effective parameters per frame and coordinate, mean over frames (tr H).
    pub edf: f64,
}

/// The λ chosen for one wing, with the evidence.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SmoothingChoice {
    pub criterion: Criterion,
    /// The chosen λ (dimensionless).
    pub lambda: f64,
    /// Frames and marker observations (3 per visible marker) pooled.
    pub frames: usize,
    pub observations: usize,
    /// Effective parameters per frame and coordinate at λ (mean over frames).
    pub edf: f64,
    /// Per-coordinate marker noise the fit implies at λ, σ̂² = RSS/(n − 3 Σ tr H), mm.
    pub residual_sigma_mm: f64,
    /// Closed-form leave-one-marker-out RMS at λ, mm (diagnostic).
    pub loo_rms_mm: f64,
    /// The trial's per-coordinate marker noise from its DLTdv residuals, mm (C_p's σ̂).
    pub noise_mm: Option<f64>,
    /// The criteria on [`LAMBDA_GRID`].
    pub curve: Vec<CurvePoint>,
}

impl FitModel {
    /// Q's null space and the whitening of its complement (module docs).
    ///
    /// # Errors
    /// [`FitError::Singular`] if the flat cage is degenerate (collinear) or Q is not positive
    /// definite on the complement of its affine null space.
    pub fn smoothing_basis(&self) -> Result<SmoothingBasis, FitError> {
        let n = self.control_count();
        let null = DMatrix::from_fn(n, 3, |k, c| match c {
            0 => 1.0,
            1 => self.rest[k].x,
            _ => self.rest[k].y,
        });
        let full_q = null.clone().qr();
        // The complete orthogonal factor: its last N − 3 columns span N₀'s complement.
        let qfull = householder_complete(&full_q, n);
        let p1 = qfull.columns(3, n - 3).into_owned();
        let q1 = p1.transpose() * &self.q * &p1;
        let l = Cholesky::new(q1).ok_or(FitError::Singular)?.l();
        let linv = l
            .solve_lower_triangular(&DMatrix::identity(n - 3, n - 3))
            .ok_or(FitError::Singular)?;
        Ok(SmoothingBasis {
            null,
            t: p1 * linv.transpose(),
        })
    }

    /// The spectral summary of one fitted frame (module docs): its visible markers, their
    /// final Huber weights and the residuals of the final alignment. `None` with fewer than 4
    /// visible markers or when they fix no affine map (never for a frame the fit accepted).
    pub fn spectrum(
        &self,
        markers: &[Option<Vector3<f64>>],
        fit: &FrameFit,
        basis: &SmoothingBasis,
    ) -> Option<FrameSpectrum> {
        let vis: Vec<usize> = (0..self.marker_count())
            .filter(|&j| markers[j].is_some() && fit.weights[j].is_some())
            .collect();
        let m = vis.len();
        if m < 4 {
            return None;
        }
        let r = basis.t.ncols();
        // W^½ A_V N₀ and W^½ A_V T from A's sparse rows (a limit stencil touches a few dozen
        // of the N control vertices): m·nnz·N instead of m·N² for the dense product.
        let mut g0: DMatrix<f64> = DMatrix::zeros(m, 3);
        let mut wat: DMatrix<f64> = DMatrix::zeros(m, r);
        let mut wy = DMatrix::zeros(m, 3);
        let mut inv_sqrt_w = Vec::with_capacity(m);
        for (k, &j) in vis.iter().enumerate() {
            let sw = fit.weights[j]?.sqrt();
            for &(c, a) in &self.rows[j] {
                let w = sw * a;
                for i in 0..3 {
                    g0[(k, i)] += w * basis.null[(c, i)];
                }
                for i in 0..r {
                    wat[(k, i)] += w * basis.t[(c, i)];
                }
            }
            let y = markers[j]? - fit.alignment.apply(&self.rest_markers[j]);
            for d in 0..3 {
                wy[(k, d)] = sw * y[d];
            }
            inv_sqrt_w.push(1.0 / sw);
        }
        let qr = g0.clone().qr();
        if qr
            .r()
            .diagonal()
            .iter()
            .any(|&d| d.abs() < 1e-9 * g0.norm())
        {
            return None;
        }
        let qfull = householder_complete(&qr, m);
        let q0 = qfull.columns(0, 3);
        let p0: Vec<f64> = (0..m).map(|j| q0.row(j).norm_squared()).collect();
        let f = qfull.columns(3, m - 3).into_owned(); // m × (m − 3)
        let x = f.transpose() * &wat; // (m − 3) × (N − 3)
        let svd = x.svd(true, false);
        let u = svd.u?;
        let s: Vec<f64> = svd.singular_values.iter().map(|v| v * v).collect();
        let y_r = f.transpose() * &wy;
        let z = u.transpose() * &y_r; // r × 3
        let resid = &y_r - &u * &z;
        let fu = &f * &u;
        let e_perp = &f * &resid;
        let z2: Vec<f64> = (0..z.nrows()).map(|i| z.row(i).norm_squared()).collect();
        if !s.iter().chain(&z2).all(|v| v.is_finite()) {
            return None;
        }
        Some(FrameSpectrum {
            s,
            z2,
            perp: resid.norm_squared(),
            fu,
            z,
            e_perp,
            p0,
            inv_sqrt_w,
        })
    }
}

/// The complete (square) orthogonal factor of a Householder QR of an `n`-row matrix:
/// nalgebra's `QR::q()` is the thin factor, so the complement is built by applying the
/// factor to the identity (Golub & Van Loan §5.2.1).
fn householder_complete(
    qr: &nalgebra::linalg::QR<f64, nalgebra::Dyn, nalgebra::Dyn>,
    n: usize,
) -> DMatrix<f64> {
    let mut q = DMatrix::identity(n, n);
    qr.q_tr_mul(&mut q);
    q.transpose()
}

/// The pooled scores at λ (module docs).
struct Scores {
    gcv: f64,
    reml: f64,
    cp: Option<f64>,
    loo_rms_mm: f64,
    /// Mean tr H per frame and coordinate.
    edf: f64,
    /// RSS/(n − 3 Σ tr H), mm.
    sigma_mm: f64,
}

impl Scores {
    fn of(&self, criterion: Criterion) -> f64 {
        match criterion {
            Criterion::Gcv => self.gcv,
            Criterion::Reml => self.reml,
            Criterion::Cp => self.cp.unwrap_or(f64::NAN),
        }
    }
}

fn score(frames: &[FrameSpectrum], area_mm2: f64, lambda: f64, noise_mm: Option<f64>) -> Scores {
    let mu = lambda * area_mm2;
    let (mut rss, mut tr, mut pen, mut logdet, mut press) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let (mut n, mut n_r, mut markers) = (0.0, 0.0, 0usize);
    for f in frames {
        let (r, t, p, l) = f.terms(mu);
        rss += r;
        tr += t;
        pen += p;
        logdet += l;
        press += f.press(mu);
        n += 3.0 * f.markers() as f64;
        n_r += 3.0 * (f.markers() - 3) as f64;
        markers += f.markers();
    }
    let dof = (n - 3.0 * tr).max(1e-12);
    Scores {
        gcv: n * rss / (dof * dof),
        reml: 3.0 * logdet + n_r * (pen / n_r.max(1.0)).max(1e-300).ln(),
        cp: noise_mm.map(|s| (rss + 2.0 * s * s * 3.0 * tr) / n - s * s),
        loo_rms_mm: (press / markers.max(1) as f64).sqrt(),
        edf: tr / frames.len().max(1) as f64,
        sigma_mm: (rss / dof).sqrt(),
    }
}

/// Chooses λ for one wing by `criterion` from its frames' spectra (module docs), with the
/// trial's per-coordinate marker noise `noise_mm` (needed by C_p only); `None` without any
/// frame, or for C_p without a noise estimate.
pub fn choose_lambda(
    frames: &[FrameSpectrum],
    area_mm2: f64,
    criterion: Criterion,
    noise_mm: Option<f64>,
) -> Option<SmoothingChoice> {
    if frames.is_empty() || (criterion == Criterion::Cp && noise_mm.is_none()) {
        return None;
    }
    let (lo, hi, count) = LAMBDA_GRID;
    let grid: Vec<f64> = (0..count)
        .map(|k| lo * (hi / lo).powf(k as f64 / (count - 1) as f64))
        .collect();
    let value = |lambda: f64| score(frames, area_mm2, lambda, noise_mm).of(criterion);
    let curve: Vec<CurvePoint> = grid
        .iter()
        .map(|&lambda| {
            let s = score(frames, area_mm2, lambda, noise_mm);
            CurvePoint {
                lambda,
                gcv: s.gcv,
                reml: s.reml,
                cp: s.cp,
                loo_rms_mm: s.loo_rms_mm,
                edf: s.edf,
            }
        })
        .collect();
    let at = |p: &CurvePoint| match criterion {
        Criterion::Gcv => p.gcv,
        Criterion::Reml => p.reml,
        Criterion::Cp => p.cp.unwrap_or(f64::NAN),
    };
    let best = (0..curve.len())
        .min_by(|&a, &b| at(&curve[a]).total_cmp(&at(&curve[b])))
        .expect("non-empty grid");
    // Golden-section search on log λ between the neighbours of the best grid point.
    let (mut a, mut b) = (
        grid[best.saturating_sub(1)].ln(),
        grid[(best + 1).min(count - 1)].ln(),
    );
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut fc, mut fd) = (value(c.exp()), value(d.exp()));
    for _ in 0..40 {
        if fc < fd {
            (b, d, fd) = (d, c, fc);
            c = b - g * (b - a);
            fc = value(c.exp());
        } else {
            (a, c, fc) = (c, d, fd);
            d = a + g * (b - a);
            fd = value(d.exp());
        }
    }
    let refined = ((a + b) / 2.0).exp();
    let lambda = if value(refined) <= at(&curve[best]) {
        refined
    } else {
        grid[best]
    };
    let s = score(frames, area_mm2, lambda, noise_mm);
    Some(SmoothingChoice {
        criterion,
        lambda,
        frames: frames.len(),
        observations: frames.iter().map(|f| 3 * f.markers()).sum(),
        edf: s.edf,
        residual_sigma_mm: s.sigma_mm,
        loo_rms_mm: s.loo_rms_mm,
        noise_mm,
        curve,
    })
}

/// Indices of at most `max` of `n` frames, evenly spaced (all of them when n ≤ max).
pub fn selection_frames(n: usize, max: usize) -> Vec<usize> {
    if n <= max {
        return (0..n).collect();
    }
    (0..max).map(|k| k * (n - 1) / (max - 1).max(1)).collect()
}

/// Chooses λ for one wing from its frames (one entry per template marker each): every
/// selected frame ([`selection_frames`]) is fitted at the model's λ, its final weights and
/// alignment give its spectrum, and the criterion's minimum is taken; because the Huber
/// weights depend on λ, the frames are fitted once more at that λ and the choice is made
/// again from their spectra (a second pass moved λ by under 1 % on the synthetic trials).
/// Frames the fit refuses (too few or poorly placed markers) take no part. `None` when no
/// frame can be fitted.
///
/// # Errors
/// [`FitError::Singular`] from [`FitModel::smoothing_basis`] or a re-factored model, or any
/// [`FitModel::fit`] error other than a refused frame.
pub fn choose_for_frames(
    model: &FitModel,
    frames: &[Vec<Option<Vector3<f64>>>],
    criterion: Criterion,
    noise_mm: Option<f64>,
) -> Result<Option<SmoothingChoice>, FitError> {
    let basis = model.smoothing_basis()?;
    let picked = selection_frames(frames.len(), MAX_SELECTION_FRAMES);
    let mut current = model.clone();
    let mut choice = None;
    for _pass in 0..2 {
        let mut spectra = Vec::with_capacity(picked.len());
        for &f in &picked {
            let markers = &frames[f];
            match current.fit(markers) {
                Ok(fit) => spectra.extend(current.spectrum(markers, &fit, &basis)),
                Err(
                    FitError::TooFewMarkers { .. }
                    | FitError::Collinear { .. }
                    | FitError::PoorlyConstrained { .. },
                ) => {}
                Err(e) => return Err(e),
            }
        }
        let Some(c) = choose_lambda(&spectra, model.area_mm2(), criterion, noise_mm) else {
            return Ok(None);
        };
        current = current.with_lambda(c.lambda)?;
        choice = Some(c);
    }
    Ok(choice)
}
