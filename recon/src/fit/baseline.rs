//! The rigid baselines (docs/method.md, "Fit"): the template moved rigidly, no deformation.
//!
//! - **`paper`** (Koehler et al. 2012, "Reconstruction accuracy"): the template placed on the
//!   plane through three markers, the root marker, the leading-edge marker nearest 75 % span
//!   and the trailing-edge marker nearest 50 % span. Placement is the Kabsch fit of the
//!   template's three markers onto the measured three: it maps the template plane onto the
//!   plane of the three measured markers and places the triangle in it in least squares.
//! - **`best-fit`**: Kabsch over all visible markers.
//!
//! # Which markers are "leading-edge nearest 75 % span" and "trailing-edge nearest 50 % span"
//! Span fraction is `(x − x_min)/(x_max − x_min)` over the template's vertices (x runs root →
//! tip). The outline point at 75 % span is where the `leading`-tagged boundary edges cross
//! that x (the front-most crossing if several); the chosen marker is the marker nearest to
//! that outline point in the template plane, excluding the root marker. The same with the
//! `trailing` edges at 50 % (rear-most crossing). On the paper's grid this is the front-row
//! marker of the station nearest 75 % span and the rearmost marker of the station nearest
//! 50 %, whether or not the template has markers on the trailing boundary itself (the
//! synthetic hindwing has none). Without tagged edges at those spans the `paper` baseline is
//! unavailable ([`FitError::PaperUnavailable`]).
//!
//! # Units
//! mm.

use nalgebra::Vector3;

use super::model::FitModel;
use super::rigid::{RigidError, RigidTransform, kabsch};
use super::{Baseline, FitError, RigidFit};
use crate::template::Template;

/// Marker indices (template order) of the `paper` baseline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PaperMarkers {
    pub root: usize,
    pub leading_75: usize,
    pub trailing_50: usize,
}

/// The markers of the `paper` baseline (module docs), `None` if the template lacks them.
pub(crate) fn paper_markers(t: &Template) -> Option<PaperMarkers> {
    let root_name = &t.root_marker;
    let root = t.markers.iter().position(|m| &m.name == root_name)?;
    let (x_min, x_max) = t
        .vertices
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v[0]), b.max(v[0]))
        });
    let crossing = |edges: &[[usize; 2]], frac: f64, front: bool| -> Option<[f64; 2]> {
        let x = x_min + frac * (x_max - x_min);
        edges
            .iter()
            .filter_map(|&[a, b]| {
                let (p, q) = (t.vertices[a], t.vertices[b]);
                let (lo, hi) = (p[0].min(q[0]), p[0].max(q[0]));
                if hi <= lo || x < lo || x > hi {
                    return None;
                }
                let s = (x - p[0]) / (q[0] - p[0]);
                Some([x, p[1] + s * (q[1] - p[1])])
            })
            .min_by(|u, v| {
                let o = u[1].total_cmp(&v[1]);
                if front { o } else { o.reverse() }
            })
    };
    let nearest = |pt: [f64; 2]| -> Option<usize> {
        (0..t.markers.len())
            .filter(|&j| j != root)
            .min_by(|&i, &j| {
                let d = |k: usize| {
                    let v = t.vertices[t.markers[k].vertex];
                    (v[0] - pt[0]).hypot(v[1] - pt[1])
                };
                d(i).total_cmp(&d(j))
            })
    };
    let leading_75 = nearest(crossing(&t.edge_tags.leading, 0.75, true)?)?;
    let trailing_50 = nearest(crossing(&t.edge_tags.trailing, 0.5, false)?)?;
    Some(PaperMarkers {
        root,
        leading_75,
        trailing_50,
    })
}

impl FitModel {
    /// The markers the `paper` baseline uses, if the template has them.
    pub fn paper_markers(&self) -> Option<PaperMarkers> {
        self.paper
    }

    /// A rigid baseline for one frame (`markers` as for [`FitModel::fit`]).
    ///
    /// # Errors
    /// As [`FitModel::fit`] for the marker list; for [`Baseline::Paper`] also
    /// [`FitError::PaperUnavailable`] (template without those markers) and
    /// [`FitError::PaperMarkerMissing`] (one of the three not visible in this frame).
    pub fn rigid(
        &self,
        baseline: Baseline,
        markers: &[Option<Vector3<f64>>],
    ) -> Result<RigidFit, FitError> {
        let vis = self.visible(markers)?;
        let used: Vec<usize> = match baseline {
            Baseline::BestFit => vis.clone(),
            Baseline::Paper => {
                let p = self.paper.ok_or(FitError::PaperUnavailable)?;
                let used = vec![p.root, p.leading_75, p.trailing_50];
                if let Some(&j) = used.iter().find(|&&j| markers[j].is_none()) {
                    return Err(FitError::PaperMarkerMissing {
                        marker: self.template.markers[j].name.clone(),
                    });
                }
                used
            }
        };
        let src: Vec<Vector3<f64>> = used.iter().map(|&j| self.rest_markers[j]).collect();
        let dst: Vec<Vector3<f64>> = used.iter().map(|&j| markers[j].expect("seen")).collect();
        let transform: RigidTransform =
            kabsch(&src, &dst, &vec![1.0; used.len()]).map_err(|e| match e {
                RigidError::TooFewPoints { got } => FitError::TooFewMarkers {
                    visible: got,
                    required: self.options.min_markers,
                },
                RigidError::Collinear { spread_mm } => FitError::Collinear { spread_mm },
            })?;
        let control: Vec<Vector3<f64>> = self.rest.iter().map(|p| transform.apply(p)).collect();
        let predicted: Vec<Vector3<f64>> = self
            .rest_markers
            .iter()
            .map(|p| transform.apply(p))
            .collect();
        let residuals_mm = markers
            .iter()
            .zip(&predicted)
            .map(|(m, p)| m.map(|m| (m - p).norm()))
            .collect();
        Ok(RigidFit {
            baseline,
            control,
            transform,
            predicted,
            residuals_mm,
            visible: vis.len(),
        })
    }
}
