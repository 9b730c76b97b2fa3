//! Reconstruction accuracy against expert segmentations (Koehler et al. 2012, "Reconstruction
//! accuracy evaluation", eq. 3, Table 2, Fig. 4; docs/method.md, "Scoring against expert
//! masks").
//!
//! # Model
//! A reconstructed wing surface (the limit tessellation, level ≥ 3, world mm) is projected with
//! a camera's DLT ([`ViewCamera`]; for coefficients that describe undistorted pixels, as
//! easyWand's and Argus's do, each projected vertex is then distorted with the camera's lens
//! profile into the observed image the expert traced) and every triangle is rasterized at pixel
//! centres without culling
//! (`raster::rasterize_triangles`). Each pixel is then a true positive (projected and
//! segmented), false positive (projected, not segmented), false negative (segmented, not
//! projected) or true negative, and
//!
//! ```text
//! a_t = TP / (TP + FP + FN)        (the Jaccard index; true negatives are ignored)
//! ```
//!
//! # Edge-on views
//! A wing seen nearly edge-on covers few pixels, and a sub-pixel error of its outline then
//! changes a_t a lot; the issue counts a view only when the wing's projected area is at least
//! [`EDGE_ON_RATIO`] (30 %) of its face-on area. Projected area is Σ_l |area of projected
//! triangle l| (px²). Face-on area is Σ_l A_l·m_l, A_l the 3D area (mm²) of triangle l and
//! m_l = |det(J·[t₁ t₂])| (px²/mm²) the area magnification at its centroid g_l of a surface
//! element facing the camera: J = ∂(u, v)/∂X the projection's Jacobian at g_l (the DLT's,
//! times the distortion's when there is a lens profile), t₁, t₂ an orthonormal
//! basis of the plane ⟂ (g_l − C), C the camera centre. For a flat element the ratio is
//! |cos θ| (θ between its normal and the viewing ray), to first order in its size. Views below
//! the ratio are still scored, but flagged.
//!
//! # Table 2
//! [`table2`] summarizes per wing and method (deformable, rigid `paper`, rigid `best-fit`):
//! per segmented frame, eq. 3 with its sums over the pixels of every counted (not edge-on)
//! camera view of that frame, then mean ± sample s.d. over those frames; frames with no
//! counted view are left out and counted. The mean of a_t over the counted views is given too.
//!
//! # Frames and units
//! World mm; image px in the **upper-left, 0-based** convention of `raster` (mask pixel (i, j)
//! has its centre at (i, j)): convert a DLT from the trial's convention with
//! `Dlt::converted(trial, ImageConvention::UpperLeft0, height)` first, and give the lens
//! profile in the same convention.
//!
//! # References
//! - Koehler, Liang, Gaston, Wan & Dong (2012), J. Exp. Biol. 215:3018, eq. 3, Fig. 4, Table 2.
//! - Jaccard (1912), *The distribution of the flora in the alpine zone*, New Phytol. 11:37.

use nalgebra::{Matrix2, Matrix2x3, Vector2, Vector3};

use crate::camera::Dlt;
use crate::distortion::CameraProfile;
use crate::raster::{Mask, rasterize_triangles};
use crate::subdiv::Tessellator;

/// A camera as scoring sees it: its DLT (upper-left, 0-based px) and, when the DLT describes
/// undistorted pixels, the lens profile (same convention) from ideal to observed pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewCamera {
    pub dlt: Dlt,
    pub profile: Option<CameraProfile>,
}

impl From<Dlt> for ViewCamera {
    /// A camera without lens distortion.
    fn from(dlt: Dlt) -> Self {
        Self { dlt, profile: None }
    }
}

impl ViewCamera {
    /// The observed pixel of world point `x` (mm): DLT, then the lens distortion if any;
    /// `None` in the principal plane.
    pub fn project(&self, x: &Vector3<f64>) -> Option<Vector2<f64>> {
        let uv = self.dlt.project(x)?;
        Some(self.profile.map_or(uv, |p| p.distort(&uv)))
    }

    /// [`ViewCamera::project`] and its Jacobian ∂(u, v)/∂X (px/mm).
    pub fn project_with_jacobian(
        &self,
        x: &Vector3<f64>,
    ) -> Option<(Vector2<f64>, Matrix2x3<f64>)> {
        let (uv, j) = self.dlt.project_with_jacobian(x)?;
        Some(match &self.profile {
            None => (uv, j),
            Some(p) => {
                let (d, jd) = p.distort_with_jacobian(&uv);
                (d, jd * j)
            }
        })
    }

    /// Every triangle `faces[k]` of `vertices` (world mm) in observed pixels; triangles with a
    /// vertex in the principal plane are dropped.
    pub fn project_triangles(
        &self,
        vertices: &[Vector3<f64>],
        faces: &[[usize; 3]],
    ) -> Vec<[Vector2<f64>; 3]> {
        crate::raster::project_triangles_with(|v| self.project(v), vertices, faces)
    }
}

/// Views whose projected area is below this fraction of the face-on area are flagged as
/// edge-on (issue 8).
pub const EDGE_ON_RATIO: f64 = 0.30;

/// Fig. 4's colours (8-bit RGB): true positives light grey, false negatives dark grey, false
/// positives black, true negatives white.
pub const COLOUR_TRUE_POSITIVE: [u8; 3] = [192, 192, 192];
pub const COLOUR_FALSE_NEGATIVE: [u8; 3] = [96, 96, 96];
pub const COLOUR_FALSE_POSITIVE: [u8; 3] = [0, 0, 0];
pub const COLOUR_TRUE_NEGATIVE: [u8; 3] = [255, 255, 255];

/// Pixel counts of one comparison.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Counts {
    /// Projected and segmented.
    pub true_positive: usize,
    /// Projected, not segmented.
    pub false_positive: usize,
    /// Segmented, not projected.
    pub false_negative: usize,
}

impl Counts {
    /// a_t = TP/(TP+FP+FN); `None` when both masks are empty.
    pub fn accuracy(&self) -> Option<f64> {
        let union = self.true_positive + self.false_positive + self.false_negative;
        (union > 0).then(|| self.true_positive as f64 / union as f64)
    }
}

impl std::ops::Add for Counts {
    type Output = Counts;

    /// The sums of two comparisons (eq. 3 over several views).
    fn add(self, o: Counts) -> Counts {
        Counts {
            true_positive: self.true_positive + o.true_positive,
            false_positive: self.false_positive + o.false_positive,
            false_negative: self.false_negative + o.false_negative,
        }
    }
}

/// TP, FP and FN of a projected mask against the expert's.
///
/// # Panics
/// If the masks differ in size.
pub fn classify(projected: &Mask, expert: &Mask) -> Counts {
    let tp = projected.intersection_count(expert);
    Counts {
        true_positive: tp,
        false_positive: projected.count() - tp,
        false_negative: expert.count() - tp,
    }
}

/// Projected and face-on area of a surface in one camera (module docs).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ProjectedArea {
    /// Σ |projected triangle area|, px².
    pub projected_px2: f64,
    /// Σ 3D area × face-on magnification, px².
    pub face_on_px2: f64,
}

impl ProjectedArea {
    /// projected / face-on; 0 for a surface that projects to nothing.
    pub fn ratio(&self) -> f64 {
        if self.face_on_px2 > 0.0 {
            self.projected_px2 / self.face_on_px2
        } else {
            0.0
        }
    }
}

/// Projected and face-on area of `triangles` of `vertices` (world mm) in camera `dlt`.
/// Triangles that do not project (a vertex in the principal plane) count in neither.
pub fn projected_area(
    camera: &ViewCamera,
    vertices: &[Vector3<f64>],
    triangles: &[[usize; 3]],
) -> ProjectedArea {
    let projected: Vec<Option<Vector2<f64>>> = vertices.iter().map(|v| camera.project(v)).collect();
    area_of(camera, vertices, triangles, &projected)
}

/// [`projected_area`] with each vertex's projection given (`projected[i]`:
/// `camera.project(&vertices[i])`), so that a vertex shared by several triangles is projected
/// once.
fn area_of(
    camera: &ViewCamera,
    vertices: &[Vector3<f64>],
    triangles: &[[usize; 3]],
    projected: &[Option<Vector2<f64>>],
) -> ProjectedArea {
    let dlt = &camera.dlt;
    let mut out = ProjectedArea {
        projected_px2: 0.0,
        face_on_px2: 0.0,
    };
    let Some(centre) = dlt.centre() else {
        return out;
    };
    for t in triangles {
        let [a, b, c] = t.map(|i| vertices[i]);
        let (Some(pa), Some(pb), Some(pc)) = (projected[t[0]], projected[t[1]], projected[t[2]])
        else {
            continue;
        };
        let g = (a + b + c) / 3.0;
        let Some((_, j)) = camera.project_with_jacobian(&g) else {
            continue;
        };
        let ray = g - centre;
        if ray.norm() == 0.0 {
            continue;
        }
        let r = ray.normalize();
        // Any unit vector not parallel to r seeds the orthonormal basis of the plane ⟂ r.
        let seed = if r.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let t1 = r.cross(&seed).normalize();
        let t2 = r.cross(&t1);
        let m = Matrix2::from_columns(&[j * t1, j * t2]).determinant().abs();
        out.face_on_px2 += 0.5 * (b - a).cross(&(c - a)).norm() * m;
        out.projected_px2 += 0.5 * cross2(pb - pa, pc - pa).abs();
    }
    out
}

/// One view's score.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ViewScore {
    pub counts: Counts,
    /// a_t of this view; `None` when neither mask has a pixel.
    pub accuracy: Option<f64>,
    pub area: ProjectedArea,
    /// projected / face-on area.
    pub area_ratio: f64,
    /// `area_ratio` < [`EDGE_ON_RATIO`]: reported, not counted in means.
    pub edge_on: bool,
}

/// Scores a surface (world mm) against an expert mask in camera `dlt` (upper-left 0-based;
/// module docs): project, rasterize at the mask's size, classify, and measure the area ratio.
pub fn score_view(
    camera: &ViewCamera,
    vertices: &[Vector3<f64>],
    triangles: &[[usize; 3]],
    expert: &Mask,
) -> ViewScore {
    // Each vertex projected once, for the mask and the areas alike.
    let at: Vec<Option<Vector2<f64>>> = vertices.iter().map(|v| camera.project(v)).collect();
    let faces: Vec<[Vector2<f64>; 3]> = triangles
        .iter()
        .filter_map(|f| Some([at[f[0]]?, at[f[1]]?, at[f[2]]?]))
        .collect();
    let projected = rasterize_triangles(expert.width(), expert.height(), &faces);
    let counts = classify(&projected, expert);
    let area = area_of(camera, vertices, triangles, &at);
    let area_ratio = area.ratio();
    ViewScore {
        counts,
        accuracy: counts.accuracy(),
        area,
        area_ratio,
        edge_on: area_ratio < EDGE_ON_RATIO,
    }
}

/// The pixel-centre mask of a projected surface.
pub fn project_mask(
    camera: &ViewCamera,
    vertices: &[Vector3<f64>],
    triangles: &[[usize; 3]],
    width: usize,
    height: usize,
) -> Mask {
    rasterize_triangles(
        width,
        height,
        &camera.project_triangles(vertices, triangles),
    )
}

/// A Fig. 4-style classification image: 8-bit RGB, row-major, 3 bytes per pixel, in the
/// [`COLOUR_TRUE_POSITIVE`] … [`COLOUR_TRUE_NEGATIVE`] colours.
///
/// # Panics
/// If the masks differ in size.
pub fn classification_image(projected: &Mask, expert: &Mask) -> Vec<u8> {
    assert!(
        projected.width() == expert.width() && projected.height() == expert.height(),
        "masks of different sizes"
    );
    let n = projected.width() * projected.height();
    let mut out = Vec::with_capacity(3 * n);
    for (k, (&p, &e)) in projected.words().iter().zip(expert.words()).enumerate() {
        for bit in 0..64 {
            if k * 64 + bit >= n {
                break;
            }
            let colour = match (p >> bit & 1 == 1, e >> bit & 1 == 1) {
                (true, true) => COLOUR_TRUE_POSITIVE,
                (true, false) => COLOUR_FALSE_POSITIVE,
                (false, true) => COLOUR_FALSE_NEGATIVE,
                (false, false) => COLOUR_TRUE_NEGATIVE,
            };
            out.extend_from_slice(&colour);
        }
    }
    out
}

/// How a surface was reconstructed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// The deformable template fit (`fit::FitModel::fit`).
    Deformable,
    /// The rigid `paper` baseline (root, leading-edge 75 %, trailing-edge 50 % markers).
    RigidPaper,
    /// The rigid `best-fit` baseline (Kabsch over all visible markers).
    RigidBestFit,
}

impl Method {
    pub const ALL: [Method; 3] = [Method::Deformable, Method::RigidPaper, Method::RigidBestFit];

    /// `deformable`, `rigid-paper`, `rigid-best-fit`.
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Deformable => "deformable",
            Method::RigidPaper => "rigid-paper",
            Method::RigidBestFit => "rigid-best-fit",
        }
    }
}

/// The score of one wing's surface in one camera and frame.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FrameScore {
    pub wing: String,
    /// Index into the camera list given to [`accuracy_for`].
    pub camera: usize,
    pub frame: usize,
    pub method: Method,
    pub score: ViewScore,
}

/// One row of Table 2 (module docs).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SummaryRow {
    pub wing: String,
    pub method: Method,
    /// Segmented frames with at least one counted view.
    pub frames: usize,
    /// Mean of the per-frame a_t.
    pub mean: Option<f64>,
    /// Sample standard deviation (n − 1) of the per-frame a_t; `None` below 2 frames.
    pub sd: Option<f64>,
    /// Mean of a_t over the counted views.
    pub view_mean: Option<f64>,
    /// Counted views (not edge-on, with a defined a_t).
    pub views_counted: usize,
    /// Edge-on views, reported but not counted.
    pub views_flagged: usize,
    /// Frames whose every view is edge-on.
    pub frames_flagged: usize,
}

/// Table 2: one row per wing and method, in wing-name then [`Method`] order (module docs).
pub fn table2(scores: &[FrameScore]) -> Vec<SummaryRow> {
    use std::collections::BTreeMap;
    // (wing, method) → frame → (pooled counts of counted views, counted views, flagged views)
    type PerFrame = BTreeMap<usize, (Counts, usize, usize)>;
    let mut groups: BTreeMap<(&str, Method), PerFrame> = BTreeMap::new();
    let mut view_sums: BTreeMap<(&str, Method), (f64, usize)> = BTreeMap::new();
    for s in scores {
        let key = (s.wing.as_str(), s.method);
        let e = groups
            .entry(key)
            .or_default()
            .entry(s.frame)
            .or_insert((Counts::default(), 0, 0));
        let vs = view_sums.entry(key).or_insert((0.0, 0));
        match (s.score.edge_on, s.score.accuracy) {
            (false, Some(a)) => {
                e.0 = e.0 + s.score.counts;
                e.1 += 1;
                vs.0 += a;
                vs.1 += 1;
            }
            _ => e.2 += 1,
        }
    }
    groups
        .into_iter()
        .map(|((wing, method), frames)| {
            let per_frame: Vec<f64> = frames
                .values()
                .filter(|f| f.1 > 0)
                .filter_map(|f| f.0.accuracy())
                .collect();
            let (mean, sd) = mean_sd(&per_frame);
            let (sum, n) = view_sums[&(wing, method)];
            SummaryRow {
                wing: wing.to_string(),
                method,
                frames: per_frame.len(),
                mean,
                sd,
                view_mean: (n > 0).then(|| sum / n as f64),
                views_counted: n,
                views_flagged: frames.values().map(|f| f.2).sum(),
                frames_flagged: frames.values().filter(|f| f.1 == 0).count(),
            }
        })
        .collect()
}

/// Mean and sample standard deviation.
fn mean_sd(v: &[f64]) -> (Option<f64>, Option<f64>) {
    if v.is_empty() {
        return (None, None);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let sd = (v.len() > 1)
        .then(|| (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt());
    (Some(mean), sd)
}

/// One reconstructed surface of a wing: its control points at a frame by one method.
#[derive(Debug, Clone, Copy)]
pub struct FrameSurface<'a> {
    pub frame: usize,
    pub method: Method,
    /// Control points, world mm (`FrameFit::control` or `RigidFit::control`).
    pub control: &'a [Vector3<f64>],
}

/// A wing's reconstruction: the tessellator of its template (level ≥ 3,
/// `FitModel::tessellator`) and its surfaces.
#[derive(Debug, Clone)]
pub struct WingReconstruction<'a> {
    pub wing: &'a str,
    pub tessellator: &'a Tessellator,
    pub surfaces: Vec<FrameSurface<'a>>,
}

/// One expert mask of the wing: camera index, frame, pixels.
#[derive(Debug, Clone, Copy)]
pub struct SegmentedView<'a> {
    pub camera: usize,
    pub frame: usize,
    pub mask: &'a Mask,
}

/// The scores of a wing's reconstruction against its expert masks: every mask × every
/// surface of the same frame. The entry point for the server's reconstruct job; feed the result
/// to [`table2`].
///
/// # Frames and units
/// `cameras[k]`: camera k's DLT (and lens profile) in the upper-left, 0-based convention
/// (module docs).
///
/// # Panics
/// If a mask names a camera index outside `cameras`, or a surface's control points do not
/// match the tessellator.
pub fn accuracy_for(
    reconstruction: &WingReconstruction<'_>,
    cameras: &[ViewCamera],
    masks: &[SegmentedView<'_>],
) -> Vec<FrameScore> {
    let surface = |s: &FrameSurface<'_>| -> Vec<FrameScore> {
        let views: Vec<&SegmentedView> = masks.iter().filter(|m| m.frame == s.frame).collect();
        if views.is_empty() {
            return Vec::new();
        }
        let (vertices, triangles) = tessellate(reconstruction.tessellator, s.control);
        views
            .into_iter()
            .map(|v| FrameScore {
                wing: reconstruction.wing.to_string(),
                camera: v.camera,
                frame: v.frame,
                method: s.method,
                score: score_view(&cameras[v.camera], &vertices, &triangles, v.mask),
            })
            .collect()
    };
    // The surfaces on every core, their scores put back in the surfaces' order.
    let surfaces = &reconstruction.surfaces;
    let threads = crate::parallel::threads_for(surfaces.len());
    crate::parallel::map_in_order(0..surfaces.len(), threads, |i| surface(&surfaces[i]))
        .into_iter()
        .flatten()
        .collect()
}

/// The limit tessellation of `control` as world points and triangles.
pub fn tessellate(
    tessellator: &Tessellator,
    control: &[Vector3<f64>],
) -> (Vec<Vector3<f64>>, Vec<[usize; 3]>) {
    let pts: Vec<[f64; 3]> = control.iter().map(|p| [p.x, p.y, p.z]).collect();
    let t = tessellator.evaluate(&pts);
    let vertices = t.positions.iter().map(|&p| Vector3::from(p)).collect();
    (vertices, t.triangles())
}

/// z-component of the 2D cross product.
fn cross2(u: Vector2<f64>, v: Vector2<f64>) -> f64 {
    u.x * v.y - u.y * v.x
}

#[cfg(test)]
mod tests;
