//! Following every marker of a wing through the frames in every camera (issue 22, item 2).
//!
//! # Model
//! Frames are visited in order (forward, then backward, from whatever views exist: seeds,
//! clicks, earlier passes). At frame f, for each wing:
//! 1. **Known markers**: every marker with views in ≥ 2 cameras at f is triangulated
//!    (DLTdv linear least squares, [`crate::triangulate`]) from the dot centres refined near
//!    those views ([`super::dot`]; the views themselves are kept as they are).
//! 2. **Prediction** of every other marker m, best first:
//!    - *rigid*: when ≥ 3 markers of the wing are known at f and were known at m's last
//!      frame g, the weighted rigid motion T (Kabsch, [`crate::fit::kabsch`]) taking them
//!      from g to f, weights wᵢ = exp(−|Xᵢ(g) − X_m(g)|²/(2ℓ²)), ℓ =
//!      [`TrackOptions::neighbourhood_mm`] (the wing's markers move together; near ones
//!      most alike), gives X̂ = T·X_m(g); search radius [`TrackOptions::radius_rigid_px`];
//!    - *constant acceleration* X̂ = 3X(f−1) − 3X(f−2) + X(f−3) (error ≈ X‴·Δt³: ~2 px at the
//!      wing tip at 1000 fps), radius [`TrackOptions::radius_kinematic_px`];
//!    - *constant velocity* X̂ = 2X(f−1) − X(f−2), *translation* (the mean displacement of
//!      the 1–2 known markers) or *standing still* (no motion known yet: it finds only the
//!      slow markers near the hinge, which then give the rigid motion for the others),
//!      radius [`TrackOptions::radius_loose_px`] (standing still: the rigid radius, so that
//!      a neighbour dot that took the marker's place is not taken for it).
//!
//!    The marker with the best prediction is searched first; every acceptance re-fits the
//!    rigid motion, and a marker is searched again when a better prediction appears.
//! 3. **Search**: in each camera, the dots ([`super::dot_candidates`]) within the radius of
//!    X̂'s projection whose patch matches the marker's last accepted patch in that camera
//!    (normalized cross-correlation of 9 × 9 px patches, bilinear at the centres, ≥
//!    [`TrackOptions::ncc_min`]).
//! 4. **Cameras agree**: every choice of one dot (or none) per camera with ≥ 2 views is
//!    triangulated; a choice passes when its DLTdv residual ([`crate::triangulate::dltdv_residual`])
//!    is ≤ [`TrackOptions::residual_max_px`]. Passing choices within 0.5 mm are one 3D dot
//!    (kept by its choice with the most views, then the least residual); the dot nearest
//!    X̂ is accepted if it is nearer than [`RATIO_TEST`] × the next one's distance, else the
//!    marker is left empty at f (ambiguous). A prediction not confirmed is searched once
//!    more, [`WIDEN`] × wider (not the standing-still one), under the same tests.
//! 5. **Confidence** of each accepted view: min(1, SNR/(3·SNR_min)) ·
//!    (1 − ½·residual/residual_max) · max(NCC, 0) (NCC = 1 without a reference patch) · ¾
//!    when only two cameras agree. Views under [`TrackOptions::low_confidence`] are for review.
//!
//! **Start.** Right after a seed nothing is known of the motion, and no marker stands still:
//! the body flies at 0.5 m/s and the wing turns at up to ~200 rad/s, so even the root dots
//! move ~4 px per frame and the tip ~35 px. When fewer markers of a wing are found than lost
//! (≥ 4 known at one of the last [`BOOT_MAX_BACK`] frames), three spread-out lost markers (the farthest from the centroid, the
//! farthest from it, the farthest from their line) are looked for among every 3D dot the
//! cameras agree on within [`BOOT_RADIUS_PX`] of their last projections. Each triple of
//! such dots whose mutual distances changed by ≤ [`BOOT_DISTANCE_MM`] gives a rigid motion
//! (Kabsch), scored by how many other lost markers then land within [`BOOT_MATCH_PX`] of a
//! dot in ≥ 2 cameras. The best is accepted only if it explains ≥ 2 markers and no triple
//! 0.5 mm away comes within one marker of it; the others then follow from the rigid motion.
//!
//! Known markers also get their missing cameras searched (X̂ = their triangulated point).
//! A marker not found at f is predicted again at f + 1 (from the wing, or from its last
//! position): the tracker resumes after an occlusion through the same checks.
//!
//! # Measured (`track/tests.rs`, `mod follow`), far below issue 22's targets
//! One seed per marker (every camera that sees it in its first frame seen by two, 0.5 px
//! click noise), tracked both ways, 12 frames of seed 21 (1728 visible views, 179 seeds):
//! - with σ = 0.02 noise, a 0.1 ms shutter, 20 % vignetting: 15 % of the visible views
//!   tracked, 9.2 % within 0.5 px (target ≥ 90 %), 21 views (1.2 %, target ≤ 0.5 %) more
//!   than 2 px off, 16 of them flagged low-confidence (76 %, target ≥ 90 %); clicks still
//!   needed 1510 against 1728 (1.1× fewer; target ≥ 5×);
//! - noise-free: 14 % within 0.5 px: the images are not what limits it;
//! - whole 48-frame trials (seeds 31–33, same noisy recipe, `whole_trials`, ignored: 264 s
//!   in the dev profile): 3.9–4.4 % of the visible views tracked, 1.7–2.3 % within 0.5 px,
//!   0.24–0.40 % more than 2 px off (54–75 % of those flagged), clicks 1.0× fewer.
//!
//! A whole-wing constant-acceleration predictor (Δ₁∘Δ₂⁻¹∘Δ₁ of the wing's last two rigid
//! steps) was tried in place of the per-marker one and did not help (16.0 % tracked,
//! 9.2 % within 0.5 px, 1.8 % > 2 px on the 12 frames), so it is not kept.
//!
//! Why (measured by logging predictions against the truth): the tracker follows each wing
//! for 3–5 frames after the start and then loses it. The constant-acceleration
//! predictions that fail are 1.4 mm (≈ 7 px) off on average, beyond the search radius
//! and its widening, because the triangulated history is noisy (3X₁ − 3X₂ + X₃ multiplies
//! a position error by √19 ≈ 4.4); once most of a wing is lost the rigid prediction has too
//! few markers and the start (which looks back only [`BOOT_MAX_BACK`] frames) cannot
//! restart it (in the 48-frame trials almost nothing is tracked after the first ~6
//! frames). [`TrackStats`] says how the searches ended: on the noisy 12 frames 528 found
//! no dot near the prediction, 156 no dot matching the patch, 289 no choice the cameras
//! agree on, 22 were refused as ambiguous, 196 accepted; and the whole-wing start was
//! accepted **0** times (once on the clean frames, 0–2 times per 48-frame trial): the
//! start, not the dot finder, is what fails first. Next: restart the start from any frame a wing is mostly lost (searching wider
//! with the gap), try several triples, and measure per stage where the true dot is lost
//! (not found by `dot`, filtered by NCC, failing the residual, or refused by the ratio test).
//!
//! # Units
//! Image coordinates px, 0-based pixel centres, in the DLTs' convention; world mm.
//!
//! # References
//! - Hedrick (2008), DLTdv (the residual; its auto-tracking predicts in 2D, per point).
//! - Lewis (1995), *Fast normalized cross-correlation*, Vision Interface (NCC).
//! - Kabsch (1976); Umeyama (1991).
//! - Lowe (2004), *Distinctive image features from scale-invariant keypoints*, IJCV 60:91,
//!   §7.1 (the ratio test).
//! - docs/method.md, "Marker tracking".

use nalgebra::{Vector2, Vector3};

use super::dot::{Candidate, DotOptions, dot_candidates, find_dot};
use super::image::GrayPixels;
use crate::camera::Dlt;
use crate::fit::kabsch;
use crate::triangulate::{Mode, dltdv_residual, triangulate_point};

/// Half-width of the appearance patches, px (9 × 9 patches).
pub const PATCH_HALF_PX: usize = 4;
/// Two passing choices farther apart than this (mm) are different markers: ambiguous.
pub const AMBIGUITY_MM: f64 = 0.5;
/// The ratio test: the nearest agreed 3D dot is taken only when it is nearer the
/// prediction than this fraction of the next one's distance (Lowe 2004, §7.1, used 0.8 on
/// descriptors; dots are alike, so only geometry decides and the margin is wider).
pub const RATIO_TEST: f64 = 0.5;
/// A prediction not confirmed within its radius is searched again this much wider.
pub const WIDEN: f64 = 2.0;
/// Markers found at the frame needed for the rigid prediction to come before the
/// constant-acceleration one (fewer, often along one chord near the hinge, leave the
/// rotation about that chord, the flapping, poorly determined).
pub const RIGID_MIN_MARKERS: usize = 5;
/// Frames back a marker's last position is looked for when predicting it from the wing.
pub const MAX_GAP_FRAMES: usize = 12;
/// Search radius of the whole-wing start, px: a wing-tip dot's largest travel per frame at
/// 1000 fps (~35 px, issue 22) with a margin.
pub const BOOT_RADIUS_PX: f64 = 40.0;
/// A lost marker is explained by a start hypothesis when a dot lies this close (px) to its
/// moved projection in ≥ 2 cameras.
pub const BOOT_MATCH_PX: f64 = 1.5;
/// Largest change of a distance between two markers of a wing from one frame to the next in
/// a start hypothesis, mm (the membrane barely stretches; bending changes chords by less).
pub const BOOT_DISTANCE_MM: f64 = 0.3;
/// Frames back the whole-wing start looks for its reference (radius and distance
/// tolerance scale with it).
pub const BOOT_MAX_BACK: usize = 2;

/// How the tracker searches and accepts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackOptions {
    pub dot: DotOptions,
    /// Largest DLTdv residual of an accepted choice, px.
    pub residual_max_px: f64,
    /// Smallest NCC with the marker's last accepted patch.
    pub ncc_min: f64,
    /// Search radius around a rigid-motion prediction, px.
    pub radius_rigid_px: f64,
    /// Search radius around a constant-acceleration prediction, px.
    pub radius_kinematic_px: f64,
    /// Search radius around the weaker predictions, px.
    pub radius_loose_px: f64,
    /// Length scale ℓ of the rigid-motion weights, mm.
    pub neighbourhood_mm: f64,
    /// Views of lower confidence are flagged for review.
    pub low_confidence: f64,
}

impl Default for TrackOptions {
    fn default() -> Self {
        Self {
            dot: DotOptions::default(),
            residual_max_px: 1.0,
            ncc_min: 0.6,
            radius_rigid_px: 4.0,
            radius_kinematic_px: 5.0,
            radius_loose_px: 6.0,
            neighbourhood_mm: 8.0,
            low_confidence: 0.5,
        }
    }
}

/// Where a view comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Provenance {
    /// Given to the tracker (a click or a seed).
    Seeded,
    /// Found by the tracker.
    Tracked,
}

/// One marker in one camera at one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// px, 0-based pixel centres.
    pub uv_px: Vector2<f64>,
    pub provenance: Provenance,
    /// In [0, 1]; 1 for seeds.
    pub confidence: f64,
}

/// Views of every marker, camera and frame, index (frame·markers + marker)·cameras + camera.
#[derive(Debug, Clone, PartialEq)]
pub struct PointTable {
    pub frames: usize,
    pub markers: usize,
    pub cameras: usize,
    pub views: Vec<Option<View>>,
}

impl PointTable {
    /// An empty table.
    pub fn new(frames: usize, markers: usize, cameras: usize) -> Self {
        Self {
            frames,
            markers,
            cameras,
            views: vec![None; frames * markers * cameras],
        }
    }

    fn index(&self, frame: usize, marker: usize, camera: usize) -> usize {
        (frame * self.markers + marker) * self.cameras + camera
    }

    pub fn get(&self, frame: usize, marker: usize, camera: usize) -> Option<View> {
        self.views[self.index(frame, marker, camera)]
    }

    pub fn set(&mut self, frame: usize, marker: usize, camera: usize, view: Option<View>) {
        let i = self.index(frame, marker, camera);
        self.views[i] = view;
    }
}

/// The images the tracker reads, one per camera and frame (0-based).
pub trait FrameSource {
    type Image: GrayPixels;
    /// Frame `frame` of camera `camera`; `None` if missing.
    fn image(&mut self, camera: usize, frame: usize) -> Option<Self::Image>;
}

/// Which way to track.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Direction {
    Forward,
    Backward,
    /// Forward, then backward.
    Both,
}

/// How a marker's position at a frame was predicted, best first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Source {
    Rigid,
    Acceleration,
    RigidFew,
    Velocity,
    Translation,
    Still,
}

/// Tracks every marker of `wings` (lists of marker indices moving together) through
/// `points` (the seeds, kept as they are), reading frames from `source`.
///
/// # Units
/// `dlts` in the images' 0-based pixel convention; views px.
///
/// # Panics
/// If `points` does not have one camera per DLT.
pub fn track(
    dlts: &[Dlt],
    wings: &[Vec<usize>],
    points: &PointTable,
    source: &mut impl FrameSource,
    direction: Direction,
    opts: &TrackOptions,
) -> PointTable {
    track_with_stats(dlts, wings, points, source, direction, opts).0
}

/// How the searches of a tracking run ended (each search of a marker at a frame, the
/// widened retries included).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TrackStats {
    /// No dot near the prediction in any camera that lacked a view.
    pub no_dot: usize,
    /// Dots, but none matching the marker's last patch (NCC).
    pub no_patch_match: usize,
    /// No choice of dots the cameras agree on (DLTdv residual).
    pub cameras_disagree: usize,
    /// Refused by the ratio test.
    pub ambiguous: usize,
    /// Accepted.
    pub accepted: usize,
    /// Whole-wing starts accepted.
    pub starts: usize,
}

/// [`track`], with how its searches ended.
///
/// # Panics
/// As [`track`].
pub fn track_with_stats(
    dlts: &[Dlt],
    wings: &[Vec<usize>],
    points: &PointTable,
    source: &mut impl FrameSource,
    direction: Direction,
    opts: &TrackOptions,
) -> (PointTable, TrackStats) {
    assert_eq!(points.cameras, dlts.len(), "one DLT per camera");
    let mut out = points.clone();
    let mut stats = TrackStats::default();
    let n = points.frames;
    if matches!(direction, Direction::Forward | Direction::Both) {
        let mut pass = Pass::new(dlts, wings, &out, opts);
        pass.run(&mut out, source, (0..n).collect());
        stats = pass.stats;
    }
    if matches!(direction, Direction::Backward | Direction::Both) {
        let mut pass = Pass::new(dlts, wings, &out, opts);
        pass.stats = stats;
        pass.run(&mut out, source, (0..n).rev().collect());
        stats = pass.stats;
    }
    (out, stats)
}

/// One pass in one direction.
struct Pass<'a> {
    dlts: &'a [Dlt],
    wings: &'a [Vec<usize>],
    opts: &'a TrackOptions,
    /// Triangulated marker positions per visited frame (in visiting order), mm.
    xyz: Vec<Vec<Option<Vector3<f64>>>>,
    /// Last accepted patch per marker and camera.
    patches: Vec<Vec<Option<Vec<f32>>>>,
    stats: TrackStats,
}

impl<'a> Pass<'a> {
    fn new(
        dlts: &'a [Dlt],
        wings: &'a [Vec<usize>],
        points: &PointTable,
        opts: &'a TrackOptions,
    ) -> Self {
        Self {
            dlts,
            wings,
            opts,
            xyz: Vec::new(),
            patches: vec![vec![None; dlts.len()]; points.markers],
            stats: TrackStats::default(),
        }
    }

    fn run(&mut self, out: &mut PointTable, source: &mut impl FrameSource, order: Vec<usize>) {
        let nc = self.dlts.len();
        for &f in &order {
            let images: Vec<_> = (0..nc).map(|c| source.image(c, f)).collect();
            self.xyz.push(vec![None; out.markers]);
            for wing in self.wings {
                self.frame_wing(out, &images, f, wing);
            }
        }
    }

    /// Position of marker m `back` visited frames before the current one (1 = previous).
    fn past(&self, back: usize, m: usize) -> Option<Vector3<f64>> {
        let k = self.xyz.len().checked_sub(1 + back)?;
        self.xyz[k][m]
    }

    fn frame_wing<I: GrayPixels>(
        &mut self,
        out: &mut PointTable,
        images: &[Option<I>],
        f: usize,
        wing: &[usize],
    ) {
        let nc = self.dlts.len();
        let cur = self.xyz.len() - 1;
        // 1. Known markers.
        for &m in wing {
            let fixed: Vec<Option<Vector2<f64>>> =
                (0..nc).map(|c| out.get(f, m, c).map(|v| v.uv_px)).collect();
            if fixed.iter().flatten().count() < 2 {
                continue;
            }
            let refined: Vec<Option<Vector2<f64>>> = fixed
                .iter()
                .enumerate()
                .map(|(c, uv)| {
                    let uv = (*uv)?;
                    let img = images[c].as_ref()?;
                    Some(find_dot(img, uv, 2.0, &self.opts.dot).map_or(uv, |d| d.centre_px))
                })
                .collect();
            let uvs: Vec<Option<Vector2<f64>>> =
                refined.iter().zip(&fixed).map(|(r, f)| r.or(*f)).collect();
            let Ok(t) = triangulate_point(self.dlts, &uvs, Mode::Dltdv) else {
                continue;
            };
            let x = t.xyz();
            self.xyz[cur][m] = Some(x);
            for (c, uv) in refined.iter().enumerate() {
                if let (Some(uv), Some(img)) = (uv, images[c].as_ref()) {
                    self.patches[m][c] = Some(patch(img, *uv));
                }
            }
            // Fill the known marker's missing cameras.
            if fixed.iter().any(Option::is_none) {
                self.attempt(out, images, f, m, x, self.opts.radius_rigid_px, &fixed);
            }
        }
        // 2–4. The others, best prediction first.
        self.follow_wing(out, images, f, wing);
        if self.bootstrap(out, images, f, wing) {
            self.follow_wing(out, images, f, wing);
        }
    }

    /// Steps 2–4 for every marker of `wing` not yet found at f.
    fn follow_wing<I: GrayPixels>(
        &mut self,
        out: &mut PointTable,
        images: &[Option<I>],
        f: usize,
        wing: &[usize],
    ) {
        let nc = self.dlts.len();
        let cur = self.xyz.len() - 1;
        let mut tried: Vec<Option<Source>> = vec![None; wing.len()];
        loop {
            let mut best: Option<(Source, f64, usize, Vector3<f64>)> = None;
            for (k, &m) in wing.iter().enumerate() {
                if self.xyz[cur][m].is_some() {
                    continue;
                }
                let Some((src, x, travel)) = self.predict(wing, m) else {
                    continue;
                };
                if tried[k].is_some_and(|t| t <= src) {
                    continue;
                }
                if best.is_none_or(|b| (src, travel) < (b.0, b.1)) {
                    best = Some((src, travel, k, x));
                }
            }
            let Some((src, _, k, x)) = best else { break };
            tried[k] = Some(src);
            let m = wing[k];
            let radius = match src {
                Source::Rigid | Source::Still => self.opts.radius_rigid_px,
                Source::Acceleration => self.opts.radius_kinematic_px,
                Source::RigidFew | Source::Velocity | Source::Translation => {
                    self.opts.radius_loose_px
                }
            };
            let fixed: Vec<Option<Vector2<f64>>> =
                (0..nc).map(|c| out.get(f, m, c).map(|v| v.uv_px)).collect();
            if !self.attempt(out, images, f, m, x, radius, &fixed) && src != Source::Still {
                self.attempt(out, images, f, m, x, WIDEN * radius, &fixed);
            }
        }
    }

    /// The best prediction of marker m at the current frame: (source, X̂, |X̂ − last| mm).
    fn predict(&self, wing: &[usize], m: usize) -> Option<(Source, Vector3<f64>, f64)> {
        let cur = self.xyz.len() - 1;
        let last = (1..=MAX_GAP_FRAMES).find_map(|b| self.past(b, m).map(|x| (b, x)))?;
        let (g, xg) = last;
        // Rigid motion of the wing's markers known now and at g.
        let (mut src, mut dst, mut w) = (Vec::new(), Vec::new(), Vec::new());
        for &j in wing {
            if let (Some(a), Some(b)) = (self.past(g, j), self.xyz[cur][j]) {
                let d2 = (a - xg).norm_squared();
                src.push(a);
                dst.push(b);
                w.push((-d2 / (2.0 * self.opts.neighbourhood_mm.powi(2))).exp());
            }
        }
        let rigid = if src.len() >= 3 {
            kabsch(&src, &dst, &w).ok().map(|t| t.apply(&xg))
        } else {
            None
        };
        if src.len() >= RIGID_MIN_MARKERS
            && let Some(x) = rigid
        {
            return Some((Source::Rigid, x, (x - xg).norm()));
        }
        if g == 1
            && let (Some(x2), Some(x3)) = (self.past(2, m), self.past(3, m))
        {
            let x = 3.0 * xg - 3.0 * x2 + x3;
            return Some((Source::Acceleration, x, (x - xg).norm()));
        }
        if let Some(x) = rigid {
            return Some((Source::RigidFew, x, (x - xg).norm()));
        }
        if g == 1
            && let Some(x2) = self.past(2, m)
        {
            let x = 2.0 * xg - x2;
            return Some((Source::Velocity, x, (x - xg).norm()));
        }
        if !src.is_empty() {
            let wsum: f64 = w.iter().sum();
            let shift = src
                .iter()
                .zip(&dst)
                .zip(&w)
                .fold(Vector3::zeros(), |a, ((s, d), &wi)| a + wi * (d - s))
                / wsum;
            return Some((Source::Translation, xg + shift, shift.norm()));
        }
        Some((Source::Still, xg, 0.0))
    }

    /// Searches marker m around X̂ and accepts the views the cameras agree on (module docs,
    /// steps 3–5); `fixed` views are kept and must agree.
    #[allow(clippy::too_many_arguments)]
    fn attempt<I: GrayPixels>(
        &mut self,
        out: &mut PointTable,
        images: &[Option<I>],
        f: usize,
        m: usize,
        x_hat: Vector3<f64>,
        radius: f64,
        fixed: &[Option<Vector2<f64>>],
    ) -> bool {
        let (options, passing, had_dots) = self.choices(images, m, x_hat, radius, fixed);
        if passing.is_empty() {
            let any_dot = (0..options.len()).any(|c| fixed[c].is_none() && had_dots[c]);
            let any_match = (0..options.len()).any(|c| fixed[c].is_none() && options[c].len() > 1);
            if any_match {
                self.stats.cameras_disagree += 1;
            } else if any_dot {
                self.stats.no_patch_match += 1;
            } else {
                self.stats.no_dot += 1;
            }
            return false;
        }
        // Distinct 3D points (choices within AMBIGUITY_MM are one point), each by its best
        // choice: most views, then least residual.
        let better = |a: &Choice, b: &Choice| {
            a.views > b.views || (a.views == b.views && a.residual_px < b.residual_px)
        };
        let mut points: Vec<Choice> = Vec::new();
        for p in passing {
            match points
                .iter_mut()
                .find(|q| (q.x - p.x).norm() <= AMBIGUITY_MM)
            {
                Some(q) if better(&p, q) => *q = p,
                Some(_) => {}
                None => points.push(p),
            }
        }
        points.sort_by(|a, b| (a.x - x_hat).norm().total_cmp(&(b.x - x_hat).norm()));
        let Some(best) = points.first() else {
            return false;
        };
        // The ratio test: the nearest point must be clearly nearer than the next.
        if let Some(next) = points.get(1)
            && (best.x - x_hat).norm() > RATIO_TEST * (next.x - x_hat).norm()
        {
            self.stats.ambiguous += 1;
            return false;
        }
        self.accept(out, images, f, m, &options, best, fixed);
        self.stats.accepted += 1;
        true
    }

    /// The options of each camera (none, or a dot near X̂'s projection that matches the
    /// marker's patch) and every choice of them the cameras agree on (module docs, steps
    /// 3–4).
    fn choices<I: GrayPixels>(
        &self,
        images: &[Option<I>],
        m: usize,
        x_hat: Vector3<f64>,
        radius: f64,
        fixed: &[Option<Vector2<f64>>],
    ) -> (Options, Vec<Choice>, Vec<bool>) {
        let nc = self.dlts.len();
        let mut options: Options = Vec::with_capacity(nc);
        let mut had_dots = vec![false; nc];
        for c in 0..nc {
            if let Some(uv) = fixed[c] {
                let cand = Candidate {
                    centre_px: uv,
                    contrast: 1.0,
                    snr: f64::INFINITY,
                    diameter_px: 0.0,
                };
                options.push(vec![Some((cand, 1.0))]);
                continue;
            }
            let mut opts_c = vec![None];
            if let (Some(img), Some(p)) = (images[c].as_ref(), self.dlts[c].project(&x_hat))
                && let Ok(cands) = dot_candidates(img, p, radius, &self.opts.dot)
            {
                had_dots[c] = !cands.is_empty();
                for cand in cands {
                    let ncc = match &self.patches[m][c] {
                        Some(reference) => ncc(reference, &patch(img, cand.centre_px)),
                        None => 1.0,
                    };
                    if ncc >= self.opts.ncc_min {
                        opts_c.push(Some((cand, ncc)));
                    }
                }
            }
            options.push(opts_c);
        }
        let mut passing = Vec::new();
        if (0..nc).all(|c| fixed[c].is_some() || options[c].len() == 1) {
            return (options, passing, had_dots);
        }
        // Every choice (mixed radix over the cameras' options).
        let total: usize = options.iter().map(Vec::len).product();
        let mut choice = vec![0usize; nc];
        for code in 0..total {
            let mut rem = code;
            for c in 0..nc {
                choice[c] = rem % options[c].len();
                rem /= options[c].len();
            }
            let uvs: Vec<Option<Vector2<f64>>> = (0..nc)
                .map(|c| options[c][choice[c]].map(|(k, _)| k.centre_px))
                .collect();
            let views = uvs.iter().flatten().count();
            let new = (0..nc)
                .filter(|&c| fixed[c].is_none() && uvs[c].is_some())
                .count();
            if views < 2 || new == 0 {
                continue;
            }
            let Ok(t) = triangulate_point(self.dlts, &uvs, Mode::Dltdv) else {
                continue;
            };
            let x = t.xyz();
            let r = dltdv_residual(self.dlts, &uvs, &x, None);
            if r <= self.opts.residual_max_px {
                passing.push(Choice {
                    views,
                    residual_px: r,
                    x,
                    choice: choice.clone(),
                });
            }
        }
        (options, passing, had_dots)
    }

    /// Writes the new views of `best` and records marker m at the current frame.
    #[allow(clippy::too_many_arguments)]
    fn accept<I: GrayPixels>(
        &mut self,
        out: &mut PointTable,
        images: &[Option<I>],
        f: usize,
        m: usize,
        options: &Options,
        best: &Choice,
        fixed: &[Option<Vector2<f64>>],
    ) {
        let cur = self.xyz.len() - 1;
        self.xyz[cur][m] = Some(best.x);
        for c in 0..self.dlts.len() {
            let Some((cand, ncc)) = options[c][best.choice[c]] else {
                continue;
            };
            if fixed[c].is_some() {
                continue;
            }
            let snr_term = (cand.snr / (3.0 * self.opts.dot.min_snr)).min(1.0);
            let geo = 1.0 - 0.5 * best.residual_px / self.opts.residual_max_px;
            let pair = if best.views == 2 { 0.75 } else { 1.0 };
            out.set(
                f,
                m,
                c,
                Some(View {
                    uv_px: cand.centre_px,
                    provenance: Provenance::Tracked,
                    confidence: snr_term * geo * ncc.max(0.0) * pair,
                }),
            );
            if let Some(img) = images[c].as_ref() {
                self.patches[m][c] = Some(patch(img, cand.centre_px));
            }
        }
    }

    /// Whole-wing start (module docs, "Start"): when fewer markers of the wing are found at
    /// f than are lost (≥ 4 known at one of the last two frames), looks for three spread-out
    /// lost markers among the 3D dots within [`BOOT_RADIUS_PX`] of their last projections
    /// whose mutual distances are kept, and accepts the triple whose rigid motion explains
    /// most of the other lost markers, if no other comes close. Returns whether it did.
    fn bootstrap<I: GrayPixels>(
        &mut self,
        out: &mut PointTable,
        images: &[Option<I>],
        f: usize,
        wing: &[usize],
    ) -> bool {
        let nc = self.dlts.len();
        let cur = self.xyz.len() - 1;
        let found = wing.iter().filter(|&&m| self.xyz[cur][m].is_some()).count();
        // The reference frame: the latest of the last two with ≥ 4 lost markers known.
        let Some((back, lost)) = (1..=BOOT_MAX_BACK).find_map(|back| {
            let lost: Vec<usize> = wing
                .iter()
                .copied()
                .filter(|&m| self.xyz[cur][m].is_none() && self.past(back, m).is_some())
                .collect();
            (lost.len() >= 4).then_some((back, lost))
        }) else {
            return false;
        };
        if found >= lost.len() {
            return false;
        }
        let radius = BOOT_RADIUS_PX * back as f64;
        let last: Vec<Vector3<f64>> = lost
            .iter()
            .map(|&m| self.past(back, m).expect("lost"))
            .collect();
        // Three spread-out markers: the farthest from the centroid, the farthest from it, the
        // farthest from their line.
        let centroid = last.iter().sum::<Vector3<f64>>() / last.len() as f64;
        let argmax = |key: &dyn Fn(&Vector3<f64>) -> f64| {
            (0..last.len())
                .max_by(|&a, &b| key(&last[a]).total_cmp(&key(&last[b])))
                .expect("non-empty")
        };
        let a = argmax(&|x| (x - centroid).norm());
        let b = argmax(&|x| (x - last[a]).norm());
        let ab = (last[b] - last[a]).normalize();
        let c = argmax(&|x| {
            let d = x - last[a];
            (d - ab * d.dot(&ab)).norm()
        });
        if a == b || b == c || a == c {
            return false;
        }
        let trio = [a, b, c];
        let none = vec![None; nc];
        let searched: Vec<(Options, Vec<Choice>)> = trio
            .iter()
            .map(|&k| {
                let (o, p, _) = self.choices(images, lost[k], last[k], radius, &none);
                (o, p)
            })
            .collect();
        // Every dot near each lost marker's last projection, per camera.
        let near: Vec<Vec<Vec<Vector2<f64>>>> = last
            .iter()
            .map(|x| {
                (0..nc)
                    .map(|c| {
                        let (Some(img), Some(p)) = (images[c].as_ref(), self.dlts[c].project(x))
                        else {
                            return Vec::new();
                        };
                        dot_candidates(img, p, radius, &self.opts.dot)
                            .map(|v| v.into_iter().map(|c| c.centre_px).collect())
                            .unwrap_or_default()
                    })
                    .collect()
            })
            .collect();
        let keeps = |i: usize, j: usize, xi: &Vector3<f64>, xj: &Vector3<f64>| {
            let d0 = (last[trio[i]] - last[trio[j]]).norm();
            ((xi - xj).norm() - d0).abs() <= BOOT_DISTANCE_MM * back as f64
        };
        let src = [last[a], last[b], last[c]];
        // (score, choice index per trio member)
        let mut scored: Vec<(usize, [usize; 3])> = Vec::new();
        for (ia, ha) in searched[0].1.iter().enumerate() {
            for (ib, hb) in searched[1].1.iter().enumerate() {
                if !keeps(0, 1, &ha.x, &hb.x) {
                    continue;
                }
                for (ic, hc) in searched[2].1.iter().enumerate() {
                    if !keeps(0, 2, &ha.x, &hc.x) || !keeps(1, 2, &hb.x, &hc.x) {
                        continue;
                    }
                    let Ok(t) = kabsch(&src, &[ha.x, hb.x, hc.x], &[1.0; 3]) else {
                        continue;
                    };
                    let score = (0..lost.len())
                        .filter(|&li| {
                            !trio.contains(&li) && {
                                let y = t.apply(&last[li]);
                                (0..nc)
                                    .filter(|&cam| {
                                        self.dlts[cam].project(&y).is_some_and(|p| {
                                            near[li][cam]
                                                .iter()
                                                .any(|q| (q - p).norm() < BOOT_MATCH_PX)
                                        })
                                    })
                                    .count()
                                    >= 2
                            }
                        })
                        .count();
                    scored.push((score, [ia, ib, ic]));
                }
            }
        }
        scored.sort_by_key(|x| std::cmp::Reverse(x.0));
        let Some(&(best_score, best)) = scored.first() else {
            return false;
        };
        let point = |k: usize, idx: &[usize; 3]| searched[k].1[idx[k]].x;
        let differs = |idx: &[usize; 3]| {
            (0..3).any(|k| (point(k, idx) - point(k, &best)).norm() > AMBIGUITY_MM)
        };
        let rival = scored.iter().skip(1).find(|(_, idx)| differs(idx));
        if best_score < 2 || rival.is_some_and(|r| r.0 + 1 >= best_score) {
            return false;
        }
        for k in 0..3 {
            let (options, passing) = &searched[k];
            let choice = passing[best[k]].clone();
            self.accept(out, images, f, lost[trio[k]], options, &choice, &none);
        }
        self.stats.starts += 1;
        true
    }
}

/// Per camera, the options of a search: none, or a dot with its NCC.
type Options = Vec<Vec<Option<(Candidate, f64)>>>;

/// One choice of dots the cameras agree on.
#[derive(Debug, Clone)]
struct Choice {
    /// Cameras with a view.
    views: usize,
    residual_px: f64,
    /// The triangulated point, mm.
    x: Vector3<f64>,
    /// Per camera, the index of the option chosen.
    choice: Vec<usize>,
}

/// The (2·[`PATCH_HALF_PX`] + 1)² patch of `img` centred at `c`, bilinear (edge-clamped).
fn patch(img: &impl GrayPixels, c: Vector2<f64>) -> Vec<f32> {
    let h = PATCH_HALF_PX as i64;
    let (w, ht) = (img.width() as f64, img.height() as f64);
    let at = |x: f64, y: f64| -> f32 {
        let x = x.clamp(0.0, w - 1.0);
        let y = y.clamp(0.0, ht - 1.0);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
        let (x0, y0) = (x0 as usize, y0 as usize);
        let (x1, y1) = (
            (x0 + 1).min(img.width() - 1),
            (y0 + 1).min(img.height() - 1),
        );
        let top = img.value(x0, y0) * (1.0 - fx) + img.value(x1, y0) * fx;
        let bot = img.value(x0, y1) * (1.0 - fx) + img.value(x1, y1) * fx;
        top * (1.0 - fy) + bot * fy
    };
    let mut out = Vec::with_capacity(((2 * h + 1) * (2 * h + 1)) as usize);
    for dy in -h..=h {
        for dx in -h..=h {
            out.push(at(c.x + dx as f64, c.y + dy as f64));
        }
    }
    out
}

/// Normalized cross-correlation Σ(a − ā)(b − b̄)/√(Σ(a − ā)²·Σ(b − b̄)²) ∈ [−1, 1]; 0 for a
/// flat patch.
fn ncc(a: &[f32], b: &[f32]) -> f64 {
    let n = a.len() as f64;
    let ma = a.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
    let mb = b.iter().map(|&v| f64::from(v)).sum::<f64>() / n;
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (&x, &y) in a.iter().zip(b) {
        let (x, y) = (f64::from(x) - ma, f64::from(y) - mb);
        sab += x * y;
        saa += x * x;
        sbb += y * y;
    }
    if saa <= 0.0 || sbb <= 0.0 {
        0.0
    } else {
        sab / (saa * sbb).sqrt()
    }
}
