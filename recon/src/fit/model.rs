//! The per-template precomputation: design matrix, thin-plate matrix, rest cage, and the
//! factorization of the all-markers-visible system.
//!
//! # What is fixed per template
//! - `A` (m × N, dense): row j is the limit stencil of marker j's control vertex
//!   (`Refiner::control_limit_stencils`, refined deep enough for exact limits: one level on a
//!   cage with triangles), so marker j's limit point is `a_jᵀ P`.
//! - `Q` (N × N): the thin-plate matrix of `prior`, scaled to `G = λ S Q + ε I` with S the flat
//!   limit-surface area (mm², so λ is dimensionless) and the ridge `ε = RIDGE · λ S · mean diag Q`
//!   (geometry.md §2.3: ε ≈ 1e-6 α removes the affine null space of Q when < 3 independent
//!   markers constrain it; it biases the fit by ~1e-6 relative).
//! - The **rest cage** P̄: the control vertices whose marker limit points are exactly the
//!   template's marker positions (the cage vertex positions of the marker vertices, i.e. the
//!   flat-wing markers), changing the template least in thin-plate energy:
//!   `min (P̄ − P₀)ᵀ(Q + ε₀I)(P̄ − P₀)` s.t. `A P̄ = M₀`, a small KKT solve. (`Template` puts
//!   each marker vertex *at* its marker, so the raw cage's limit points lie slightly inside the
//!   markers; geometry.md §2.3 "rest template".) Kabsch aligns `A P̄ = M₀` to the markers.
//! - The Cholesky factor of `AᵀA + G` (all markers visible, unit weights), reused by every
//!   frame with all markers visible and no Huber down-weighting; any other frame re-factors the
//!   N × N system (N ≈ 25–40: microseconds).

use nalgebra::{Cholesky, DMatrix, Dyn, Vector3};

use super::FitError;
use super::FitOptions;
use super::baseline::{PaperMarkers, paper_markers};
use super::prior::{PRIOR_LEVEL, thin_plate};
use crate::subdiv::{self, Level, Refiner, Tags, Tessellator};
use crate::template::{self, Template};

/// Relative ridge ε / (λ S mean diag Q) (geometry.md §2.3).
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
    #[cfg_attr(not(test), allow(dead_code))]
    pub(crate) q: DMatrix<f64>,
    /// λ S Q + ε I.
    pub(crate) g: DMatrix<f64>,
    /// The rest cage P̄ (mm, template frame).
    pub(crate) rest: Vec<Vector3<f64>>,
    /// A P̄: the template's marker positions (mm, template frame), the Kabsch source.
    pub(crate) rest_markers: Vec<Vector3<f64>>,
    /// Cholesky of AᵀA + G.
    pub(crate) full: Cholesky<f64, Dyn>,
    pub(crate) paper: Option<PaperMarkers>,
    pub(crate) area_mm2: f64,
}

impl FitModel {
    /// Precomputes the fit of `template` with `options`.
    ///
    /// # Errors
    /// [`FitError::Template`] if the template is invalid, [`FitError::Topology`] if its mesh is
    /// not a manifold Catmull–Clark cage, [`FitError::InvalidOption`] for out-of-range options,
    /// [`FitError::Singular`] if the markers do not determine the rest cage (e.g. collinear).
    pub fn new(template: &Template, options: FitOptions) -> Result<FitModel, FitError> {
        options.validate()?;
        template.validate()?;
        let n = template.vertices.len();
        let boundary = match template.boundary {
            template::BoundaryMode::EdgeAndCorner => subdiv::BoundaryMode::EdgeAndCorner,
            template::BoundaryMode::EdgeOnly => subdiv::BoundaryMode::EdgeOnly,
        };
        let level = Level::new(n, &template.faces, &Tags::with_boundary(boundary))?;
        let depth = PRIOR_LEVEL.max(level.levels_for_exact_limit());
        let refiner = Refiner::new(level.clone(), depth);
        let marker_rows: Vec<usize> = template.markers.iter().map(|m| m.vertex).collect();
        let a = refiner
            .control_limit_stencils()?
            .position
            .select(&marker_rows)
            .to_dense();
        let topo = refiner.level(PRIOR_LEVEL).topology();
        let lim = refiner.limit_stencils(PRIOR_LEVEL)?;
        // Q measured on the raw template gives the rest cage; Q is then re-measured on the
        // rest cage so that its null space is exactly the affine maps of P̄ (the rigid
        // re-alignments of the rest cage, module `prior`).
        let q0 = thin_plate(topo, &lim, &template.vertices);
        let m0: Vec<Vector3<f64>> = marker_rows
            .iter()
            .map(|&v| Vector3::from(template.vertices[v]))
            .collect();
        let rest = rest_cage(&a, &q0.q, q0.q.diagonal().mean(), &template.vertices, &m0)?;
        let rest_flat: Vec<[f64; 3]> = rest.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tp = thin_plate(topo, &lim, &rest_flat);
        let mean_diag = tp.q.diagonal().mean();
        let scale = options.lambda * tp.area_mm2;
        let g = &tp.q * scale + DMatrix::identity(n, n) * (RIDGE * scale * mean_diag);
        let full = Cholesky::new(a.transpose() * &a + &g).ok_or(FitError::Singular)?;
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
            full,
            area_mm2: tp.area_mm2,
        })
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

    /// The rest cage P̄ (mm, template frame): its marker limit points are the template's markers.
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
        (0..self.a.nrows())
            .map(|j| limit_row(&self.a, j, control))
            .collect()
    }

    /// A tessellator of the template's limit surface at `level` (build once, evaluate per
    /// frame with the fitted control points).
    ///
    /// # Errors
    /// [`FitError::Topology`] if the level cannot be tessellated.
    pub fn tessellator(&self, level: usize) -> Result<Tessellator, FitError> {
        let depth = level.max(self.level.levels_for_exact_limit());
        Ok(Tessellator::new(
            &Refiner::new(self.level.clone(), depth),
            level,
        )?)
    }
}

/// `a_jᵀ P`.
pub(crate) fn limit_row(a: &DMatrix<f64>, j: usize, control: &[Vector3<f64>]) -> Vector3<f64> {
    let mut s = Vector3::zeros();
    for (k, p) in control.iter().enumerate() {
        let w = a[(j, k)];
        if w != 0.0 {
            s += w * p;
        }
    }
    s
}

/// The rest cage of the module docs, by the KKT system
/// `[[Q + ε₀I, Aᵀ], [A, 0]] [D; μ] = [0; M₀ − A P₀]`, P̄ = P₀ + D.
fn rest_cage(
    a: &DMatrix<f64>,
    q: &DMatrix<f64>,
    mean_diag: f64,
    p0: &[[f64; 3]],
    m0: &[Vector3<f64>],
) -> Result<Vec<Vector3<f64>>, FitError> {
    let (m, n) = (a.nrows(), a.ncols());
    let mut k = DMatrix::zeros(n + m, n + m);
    k.view_mut((0, 0), (n, n))
        .copy_from(&(q + DMatrix::identity(n, n) * (RIDGE * mean_diag)));
    k.view_mut((0, n), (n, m)).copy_from(&a.transpose());
    k.view_mut((n, 0), (m, n)).copy_from(a);
    let mut rhs = DMatrix::zeros(n + m, 3);
    for j in 0..m {
        let p: Vector3<f64> = (0..n).map(|c| a[(j, c)] * Vector3::from(p0[c])).sum();
        let r = m0[j] - p;
        for d in 0..3 {
            rhs[(n + j, d)] = r[d];
        }
    }
    let sol = k.lu().solve(&rhs).ok_or(FitError::Singular)?;
    if sol.iter().any(|x| !x.is_finite()) {
        return Err(FitError::Singular);
    }
    Ok((0..n)
        .map(|c| Vector3::from(p0[c]) + Vector3::new(sol[(c, 0)], sol[(c, 1)], sol[(c, 2)]))
        .collect())
}
