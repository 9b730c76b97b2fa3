//! The per-template precomputation: design matrix, thin-plate matrix, rest cage, and the
//! factorization of the all-markers-visible system.
//!
//! # What is fixed per template
//! - `A` (m × N, dense): row j is the limit stencil of marker j's control vertex
//!   (`Refiner::control_limit_stencils`, refined deep enough for exact limits: one level on a
//!   cage with triangles), so marker j's limit point is `a_jᵀ P`.
//! - `Q` (N × N): the thin-plate matrix of `prior`, scaled to `G = λ S Q + ε I` with S the flat
//!   limit-surface area (mm², so λ is dimensionless) and the ridge `ε = RIDGE · mean diag AᵀA`
//!   (docs/method.md, "Fit": a ridge of ~1e-6 of the data term keeps the system positive definite
//!   in directions neither the markers nor Q constrain, and biases the fit by ~1e-6 relative).
//!   ε is tied to the data term, not to λ: a ridge that grew with λ would shrink Q's affine null
//!   space (uniform stretch, shear, tilt: everything the markers fix without bending) as λ grows,
//!   so the fit would tend to the rigid template instead of the affine one and stop being a
//!   linear smoother of the markers (module `smoothing`); at λ = 0.1 the old `1e-6·λ S mean diag
//!   Q` was ~1 % of the data term.
//! - The **rest cage** P̄ is the template's cage as given, and the Kabsch source is the
//!   template's marker limit points `A P̄`. Templates made by `Template::into_interpolating`
//!   (marker clicks, the synthetic planforms) already have `A P̄` = the clicked markers
//!   (docs/method.md, "Templates"); for any other template `A P̄` is what the template
//!   says, and the fit deforms from there.
//! - The Cholesky factor of `AᵀA + G` (all markers visible, unit weights) and the gain
//!   `(AᵀA + G)⁻¹ Aᵀ` (N × m), so a frame with all markers visible and no Huber down-weighting
//!   is one N × m product per iteration; any other frame re-factors the N × N system from the
//!   sparse rows of A (N ≈ 25–40: microseconds).
//! - The hat matrix `A (AᵀA + G)⁻¹ Aᵀ` (m × m) for the Woodbury update of `solve`.
//! - A's rows as sparse lists (a limit stencil touches one vertex's 1-ring, ≤ ~10 of N).

use nalgebra::{Cholesky, DMatrix, Matrix3, Vector3};

use super::FitError;
use super::FitOptions;
use super::baseline::{PaperMarkers, paper_markers};
use super::prior::{PRIOR_LEVEL, thin_plate};
use crate::subdiv::{self, Level, Refiner, Tags, Tessellator};
use crate::template::{self, Template};

/// Relative ridge ε / mean diag AᵀA (module docs; docs/method.md, "Fit").
pub const RIDGE: f64 = 1e-6;

/// Everything about a template that does not change between frames.
#[derive(Debug, Clone)]
pub struct FitModel {
    pub(crate) options: FitOptions,
    pub(crate) template: Template,
    pub(crate) level: Level,
    /// m × N marker limit stencils.
    pub(crate) a: DMatrix<f64>,
    /// The unscaled thin-plate matrix Q.
    pub(crate) q: DMatrix<f64>,
    /// λ S Q + ε I.
    pub(crate) g: DMatrix<f64>,
    /// The rest cage P̄ (mm, template frame).
    pub(crate) rest: Vec<Vector3<f64>>,
    /// A P̄: the template's marker positions (mm, template frame), the Kabsch source.
    pub(crate) rest_markers: Vec<Vector3<f64>>,
    /// Row j of A as its non-zeros (control vertex, weight): at most a few dozen of N.
    pub(crate) rows: Vec<Vec<(usize, f64)>>,
    /// (AᵀA + G)⁻¹ Aᵀ (N × m): the all-visible, unit-weight solve as one matrix product.
    pub(crate) full_gain: DMatrix<f64>,
    /// A (AᵀA + G)⁻¹ Aᵀ (m × m), the hat matrix of the all-visible fit: with it, missing and
    /// down-weighted markers are a small Woodbury correction (module `solve`).
    pub(crate) hat: DMatrix<f64>,
    pub(crate) paper: Option<PaperMarkers>,
    pub(crate) area_mm2: f64,
    /// Q's bending subspace for prior draws (module `posterior`), computed on first use; it
    /// does not depend on λ, so [`FitModel::with_lambda`] shares it.
    pub(crate) prior_basis: std::sync::OnceLock<super::posterior::PriorBasis>,
    /// Q's smoothest eigenvectors for the temporal prior (module `temporal`), computed on
    /// first use and shared like `prior_basis`.
    pub(crate) temporal_basis: std::sync::OnceLock<nalgebra::DMatrix<f64>>,
}

impl FitModel {
    /// Precomputes the fit of `template` with `options`.
    ///
    /// # Errors
    /// [`FitError::Template`] if the template is invalid, [`FitError::Topology`] if its mesh is
    /// not a manifold Catmull–Clark cage, [`FitError::InvalidOption`] for out-of-range options,
    /// [`FitError::Singular`] if the normal equations cannot be factored.
    pub fn new(template: &Template, options: FitOptions) -> Result<FitModel, FitError> {
        options.validate()?;
        template.validate()?;
        let n = template.vertices.len();
        let level = cage(template)?;
        let depth = PRIOR_LEVEL.max(level.levels_for_exact_limit());
        let refiner = Refiner::new(level.clone(), depth);
        let marker_rows: Vec<usize> = template.markers.iter().map(|m| m.vertex).collect();
        let a = refiner
            .control_limit_stencils()?
            .position
            .select(&marker_rows)
            .to_dense();
        let tp = thin_plate(
            refiner.level(PRIOR_LEVEL).topology(),
            &refiner.limit_stencils(PRIOR_LEVEL)?,
            &template.vertices,
        );
        let rest: Vec<Vector3<f64>> = template.vertices.iter().map(|&v| v.into()).collect();
        let Factored { g, full_gain, hat } = factor(&a, &tp.q, tp.area_mm2, options.lambda)?;
        let rows = (0..a.nrows())
            .map(|j| {
                (0..n)
                    .filter(|&k| a[(j, k)] != 0.0)
                    .map(|k| (k, a[(j, k)]))
                    .collect()
            })
            .collect();
        let rest_markers = (0..a.nrows())
            .map(|j| rest.iter().enumerate().map(|(k, p)| a[(j, k)] * p).sum())
            .collect();
        Ok(FitModel {
            options,
            paper: paper_markers(template),
            template: template.clone(),
            level,
            a,
            q: tp.q,
            g,
            rest,
            rest_markers,
            rows,
            full_gain,
            hat,
            area_mm2: tp.area_mm2,
            prior_basis: std::sync::OnceLock::new(),
            temporal_basis: std::sync::OnceLock::new(),
        })
    }

    /// The same model with thin-plate weight `lambda`: only the λ-dependent parts (G, the
    /// all-visible factorization, gain and hat matrix) are recomputed; the stencils, the
    /// thin-plate matrix and the rest cage are shared with `self`.
    ///
    /// # Errors
    /// [`FitError::InvalidOption`] for an out-of-range λ, [`FitError::Singular`] if the normal
    /// equations cannot be factored.
    pub fn with_lambda(&self, lambda: f64) -> Result<FitModel, FitError> {
        let options = FitOptions {
            lambda,
            ..self.options
        };
        options.validate()?;
        let Factored { g, full_gain, hat } = factor(&self.a, &self.q, self.area_mm2, lambda)?;
        Ok(FitModel {
            options,
            g,
            full_gain,
            hat,
            ..self.clone()
        })
    }

    /// Sets the Huber threshold to `k_mm` (nothing is re-factored: k only enters the
    /// per-frame IRLS weights).
    ///
    /// # Errors
    /// [`FitError::InvalidOption`] for k ≤ 0 or NaN; the model is then unchanged.
    pub fn set_huber_k(&mut self, k_mm: f64) -> Result<(), FitError> {
        let options = FitOptions {
            huber_k_mm: k_mm,
            ..self.options
        };
        options.validate()?;
        self.options = options;
        Ok(())
    }

    /// The options the model was built with.
    pub fn options(&self) -> &FitOptions {
        &self.options
    }

    /// The template.
    pub fn template(&self) -> &Template {
        &self.template
    }

    /// Number of markers (the length [`FitModel::fit`] expects).
    pub fn marker_count(&self) -> usize {
        self.a.nrows()
    }

    /// Number of control vertices N.
    pub fn control_count(&self) -> usize {
        self.a.ncols()
    }

    /// The rest cage P̄ (mm, template frame): the template's control vertices.
    pub fn rest_control(&self) -> &[Vector3<f64>] {
        &self.rest
    }

    /// The template's marker positions `A P̄` (mm, template frame), in marker order.
    pub fn rest_markers(&self) -> &[Vector3<f64>] {
        &self.rest_markers
    }

    /// Flat limit-surface area S (mm²) that scales the prior.
    pub fn area_mm2(&self) -> f64 {
        self.area_mm2
    }

    /// The limit point of every marker for control points `control` (mm), in marker order.
    pub fn marker_limits(&self, control: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
        self.rows.iter().map(|r| limit_row(r, control)).collect()
    }

    /// The alignment noise gain of the visible markers `vis` (template marker indices): the
    /// RMS over the rest cage of the error that the rigid alignment alone puts on the surface
    /// per unit of independent, isotropic marker noise (per coordinate), to first order:
    ///
    /// ```text
    /// gain² = (tr(J_m⁻¹ J_s) + 3/n) / 3,   J_m = Σ_{j∈V} [p_j]ₓᵀ[p_j]ₓ,   J_s = mean_c [q_c]ₓᵀ[q_c]ₓ
    /// ```
    ///
    /// with p_j the rest markers and q_c the rest control vertices, both relative to the visible
    /// markers' centroid: a rotation error ω ~ N(0, σ² J_m⁻¹) moves q by ω × q, the translation
    /// error has covariance σ²/n · I. Dimensionless; ∞ when the markers are collinear.
    pub fn alignment_gain(&self, vis: &[usize]) -> f64 {
        let n = vis.len();
        if n < 3 {
            return f64::INFINITY;
        }
        let c: Vector3<f64> = vis
            .iter()
            .map(|&j| self.rest_markers[j])
            .sum::<Vector3<f64>>()
            / n as f64;
        let cross = |p: Vector3<f64>| Matrix3::identity() * p.norm_squared() - p * p.transpose();
        let jm: Matrix3<f64> = vis.iter().map(|&j| cross(self.rest_markers[j] - c)).sum();
        let js: Matrix3<f64> = self
            .rest
            .iter()
            .map(|&q| cross(q - c))
            .sum::<Matrix3<f64>>()
            / self.rest.len() as f64;
        let Some(ch) = jm.cholesky() else {
            return f64::INFINITY;
        };
        let tr = (ch.solve(&js)).trace();
        if !tr.is_finite() || tr < 0.0 {
            return f64::INFINITY;
        }
        ((tr + 3.0 / n as f64) / 3.0).sqrt()
    }

    /// A tessellator of the template's limit surface at `level` (build once, evaluate per
    /// frame with the fitted control points).
    ///
    /// # Errors
    /// [`FitError::Topology`] if the level cannot be tessellated.
    pub fn tessellator(&self, level: usize) -> Result<Tessellator, FitError> {
        tessellator_of_cage(&self.level, level)
    }
}

/// The template's control cage as a subdivision level (its boundary rule as tagged).
fn cage(template: &Template) -> Result<Level, FitError> {
    let boundary = match template.boundary {
        template::BoundaryMode::EdgeAndCorner => subdiv::BoundaryMode::EdgeAndCorner,
        template::BoundaryMode::EdgeOnly => subdiv::BoundaryMode::EdgeOnly,
    };
    let n = template.vertices.len();
    Ok(Level::new(
        n,
        &template.faces,
        &Tags::with_boundary(boundary),
    )?)
}

fn tessellator_of_cage(cage: &Level, level: usize) -> Result<Tessellator, FitError> {
    let depth = level.max(cage.levels_for_exact_limit());
    Ok(Tessellator::new(&Refiner::new(cage.clone(), depth), level)?)
}

/// A tessellator of `template`'s limit surface at `level`, the same as
/// [`FitModel::tessellator`] but without building the fit (whose thin-plate prior is most
/// of [`FitModel::new`]'s time): what exporters need to draw fitted control points.
///
/// # Errors
/// [`FitError::Template`] if the template is invalid, [`FitError::Topology`] if its mesh
/// cannot be tessellated.
pub fn tessellator(template: &Template, level: usize) -> Result<Tessellator, FitError> {
    template.validate()?;
    tessellator_of_cage(&cage(template)?, level)
}

/// The λ-dependent parts of a [`FitModel`].
struct Factored {
    g: DMatrix<f64>,
    full_gain: DMatrix<f64>,
    hat: DMatrix<f64>,
}

/// G = λ S Q + ε I, the Cholesky factor of AᵀA + G, the gain (AᵀA + G)⁻¹ Aᵀ and the hat
/// matrix A (AᵀA + G)⁻¹ Aᵀ (module docs).
fn factor(
    a: &DMatrix<f64>,
    q: &DMatrix<f64>,
    area_mm2: f64,
    lambda: f64,
) -> Result<Factored, FitError> {
    let n = q.nrows();
    let scale = lambda * area_mm2;
    let g = q * scale + DMatrix::identity(n, n) * ridge(a);
    let full = Cholesky::new(a.transpose() * a + &g).ok_or(FitError::Singular)?;
    let full_gain = full.solve(&a.transpose());
    let hat = a * &full_gain;
    Ok(Factored { g, full_gain, hat })
}

/// The ridge ε = [`RIDGE`] · mean diag AᵀA (module docs), from the marker stencils `a`.
pub(crate) fn ridge(a: &DMatrix<f64>) -> f64 {
    RIDGE * a.norm_squared() / a.ncols() as f64
}

/// `a_jᵀ P` from the sparse row `row` of A.
pub(crate) fn limit_row(row: &[(usize, f64)], control: &[Vector3<f64>]) -> Vector3<f64> {
    row.iter()
        .fold(Vector3::zeros(), |s, &(k, w)| s + w * control[k])
}
