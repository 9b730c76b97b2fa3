//! Synthetic free-flight dragonfly trials with known ground truth (issue 4).
//!
//! A trial is a pure function of [`SynthOptions`] (the seed included): four wings (fore/hind ×
//! left/right) on a body in climbing flight, seen by three calibrated cameras, digitized by
//! simulated operators. [`generate`] returns the typed [`Trial`]; [`Trial::bundle`] lays it
//! out as files ([`Bundle`]), which the server writes (`nodus synth`) or imports.
//!
//! # Layout
//! - `planform`: beta chord distribution, marker grid, templates.
//! - `kinematics`: time warp for the downstroke fraction, flapping/deviation/pitch, body motion.
//! - `deformation`: span-wise twist, chord-wise camber, span-wise bending.
//! - `rig`: cameras and the calibration rig.
//! - `operators`: click noise, per-operator bias, gross errors.
//! - `visibility`: edge-on and occlusion tests.
//! - `render`: frames (translucent wings, 0.5 mm ink dots, body silhouette) and masks.
//! - `truth`: the true deformation metrics, measured on the dense true surface.
//! - `bundle`: the files (CSV, JSON) and the manifest.
//!
//! # Frames and units
//! World: mm, +Z up, origin at the centre of the camera volume. Wing-local (template) frame:
//! x span, y chord toward the trailing edge, z dorsal, mm. Time: frame n is at t = n/fps.
//! Internal image coordinates are 0-based px (upper-left origin); every 2D number in the
//! bundle's files is in the DLTdv 8 convention (upper-left, 1-based).
//!
//! # Determinism
//! Every random draw comes from a ChaCha8 stream seeded by the seed, one stream per purpose
//! (cameras, rig, each operator), so e.g. the number of operators does not change the cameras.
//! Files use sorted maps and fixed float formatting.
//!
//! # References
//! docs/method.md, "Synthetic trials" (the recipe), Koehler et al. (2012) for the setup.

pub mod bundle;
pub mod deformation;
pub mod kinematics;
pub mod operators;
pub mod planform;
pub mod render;
pub mod rig;
pub mod truth;
pub mod visibility;

use nalgebra::{Matrix3, Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

pub use bundle::{Bundle, BundleFile, GrayImage};
pub use rig::CameraLayout;

use crate::template::Template;
use deformation::{DeformParams, DeformState, deformed_point_with_mean_chord};
use kinematics::{BodyMotion, BodyPose, StrokeParams, WingAngles, wing_axes};
use operators::{ClickModel, OperatorDigitization, WingTruth2d};
pub use planform::{MarkerLayout, MarkerSpacing};
use planform::{MarkerSpot, Planform};
use rig::{CalibrationRig, Camera};
use visibility::{Ellipsoid, is_edge_on, segment_hits_triangle};

/// Span-wise samples of the dense true surface (u = ξ/R from 0 to 1).
pub const SURFACE_NU: usize = 31;
/// Chord-wise samples of the dense true surface (v = η/c from 0 to 1).
pub const SURFACE_NV: usize = 9;

/// Which header the DLTdv point files use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PointHeader {
    /// DLTdv 8 ≤ 8.3 (and 5–7): `pt1_cam1_X,pt1_cam1_Y,…`.
    #[default]
    Dltdv83,
    /// DLTdv 8 ≥ 8.4: `<name>_cam1_U,<name>_cam1_V,…`.
    Dltdv84,
}

impl PointHeader {
    /// The trial-unique name of marker `k` (0-based) of `wing`, whose first marker is the
    /// trial's marker `first` (0-based, wings numbered in [`WingId::ALL`] order).
    ///
    /// A lab digitizes every marker of the four wings in one DLTdv project, so names are
    /// unique across the trial. DLTdv ≤ 8.3 can only number its points: `pt{first + k + 1}`
    /// (default layout: `pt1`–`pt18` on the left forewing, `pt19`… on the right one). DLTdv
    /// ≥ 8.4 names them: the wing's [`WingId::code`] and a two-digit 1-based index,
    /// `FL01`…`HR22` (no
    /// underscores, so that a column `<name>_cam1_U` splits at `_` unambiguously).
    pub fn marker_name(self, wing: WingId, first: usize, k: usize) -> String {
        match self {
            PointHeader::Dltdv83 => format!("pt{}", first + k + 1),
            PointHeader::Dltdv84 => format!("{}{:02}", wing.code(), k + 1),
        }
    }
}

/// Everything a synthetic trial depends on.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SynthOptions {
    pub seed: u64,
    /// Number of frames; `None`: round(wing_beats·frame_rate/flap).
    pub frames: Option<usize>,
    pub wing_beats: f64,
    pub frame_rate_hz: f64,
    pub flap_hz: f64,
    pub downstroke_fraction: f64,
    pub fore_amplitude_deg: f64,
    pub hind_amplitude_deg: f64,
    /// How far the hindwing leads the forewing, degrees of phase (Azuma 1985: 77°).
    pub hind_phase_lead_deg: f64,
    pub operators: usize,
    pub click_sigma_px: f64,
    pub bias_sigma_px: f64,
    pub gross_error_rate: f64,
    pub camera_layout: CameraLayout,
    pub point_header: PointHeader,
    /// Which markers the wings carry (module `planform`, "Markers").
    pub marker_layout: MarkerLayout,
    /// Span-wise marker station spacing, mm; `None`: the layout's
    /// ([`MarkerLayout::default_span_spacing_mm`]: 5.9 mm, `sparse` 5.3 mm).
    pub marker_span_spacing_mm: Option<f64>,
    /// Largest chord-wise marker spacing (`sparse`: the row spacing; `dense` does not use
    /// it), mm; `None`: the layout's ([`MarkerLayout::default_chord_spacing_mm`]: 3.6 mm).
    pub marker_chord_spacing_mm: Option<f64>,
}

impl Default for SynthOptions {
    /// The baseline trial: 2 wing-beats at 42 Hz filmed at 1000 fps (48 frames), 8 operators,
    /// σ = 0.7 px, bias 0.3 px, 1.5 % gross errors, orthogonal cameras (docs/method.md, "Synthetic
    /// trials").
    fn default() -> Self {
        Self {
            seed: 0,
            frames: None,
            wing_beats: 2.0,
            frame_rate_hz: 1000.0,
            flap_hz: 42.0,
            downstroke_fraction: 0.45,
            fore_amplitude_deg: 86.0,
            hind_amplitude_deg: 94.0,
            hind_phase_lead_deg: 77.0,
            operators: 8,
            click_sigma_px: 0.7,
            bias_sigma_px: 0.3,
            gross_error_rate: 0.015,
            camera_layout: CameraLayout::Orthogonal,
            point_header: PointHeader::Dltdv83,
            marker_layout: MarkerLayout::Default,
            marker_span_spacing_mm: None,
            marker_chord_spacing_mm: None,
        }
    }
}

impl SynthOptions {
    /// The small built-in demo trial the server seeds on first start: one wing-beat (24
    /// frames), 8 operators.
    pub fn demo() -> Self {
        Self {
            seed: 2012,
            wing_beats: 1.0,
            ..Self::default()
        }
    }

    /// The marker layout with its spacings resolved (the layout's defaults where unset).
    pub fn marker_spacing(&self) -> MarkerSpacing {
        let layout = self.marker_layout;
        MarkerSpacing {
            layout,
            span_spacing_mm: self
                .marker_span_spacing_mm
                .unwrap_or_else(|| layout.default_span_spacing_mm()),
            chord_spacing_mm: self
                .marker_chord_spacing_mm
                .unwrap_or_else(|| layout.default_chord_spacing_mm()),
        }
    }

    /// The number of frames this trial has.
    pub fn frame_count(&self) -> usize {
        self.frames.unwrap_or_else(|| {
            (self.wing_beats * self.frame_rate_hz / self.flap_hz).round() as usize
        })
    }

    fn validate(&self) -> Result<(), SynthError> {
        let bad = |name: &'static str, reason: &str| {
            Err(SynthError::InvalidOption {
                name,
                reason: reason.to_owned(),
            })
        };
        let n = self.frame_count();
        if n == 0 || n > 100_000 {
            return bad("frames", "must be between 1 and 100000");
        }
        if !(self.frame_rate_hz > 0.0 && self.frame_rate_hz.is_finite()) {
            return bad("frame_rate_hz", "must be positive");
        }
        if !(self.flap_hz > 0.0 && self.flap_hz.is_finite()) {
            return bad("flap_hz", "must be positive");
        }
        if !(self.downstroke_fraction > 0.2 && self.downstroke_fraction < 0.8) {
            return bad("downstroke_fraction", "must be in (0.2, 0.8)");
        }
        for (name, v) in [
            ("click_sigma_px", self.click_sigma_px),
            ("bias_sigma_px", self.bias_sigma_px),
            ("fore_amplitude_deg", self.fore_amplitude_deg),
            ("hind_amplitude_deg", self.hind_amplitude_deg),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return bad(name, "must be a finite number ≥ 0");
            }
        }
        if !(0.0..=1.0).contains(&self.gross_error_rate) {
            return bad("gross_error_rate", "must be in [0, 1]");
        }
        if self.operators > 1000 {
            return bad("operators", "at most 1000");
        }
        if !self.hind_phase_lead_deg.is_finite() {
            return bad("hind_phase_lead_deg", "must be finite");
        }
        let spacing = self.marker_spacing();
        // Below 2 mm a span-wise station would crowd its neighbours' dots and the template's
        // outline columns (1.8 mm apart); above 15 mm a wing keeps at most 3 stations.
        if !(2.0..=15.0).contains(&spacing.span_spacing_mm) {
            return bad("marker_span_spacing_mm", "must be in [2, 15] mm");
        }
        if !(planform::MIN_MARKER_GAP_MM..=15.0).contains(&spacing.chord_spacing_mm) {
            return bad("marker_chord_spacing_mm", "must be in [0.75, 15] mm");
        }
        Ok(())
    }
}

/// Why a trial cannot be generated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SynthError {
    #[error("option {name}: {reason}")]
    InvalidOption { name: &'static str, reason: String },
    /// The marker layout gives a wing no valid template (the built-in layouts at their
    /// default spacings never do; tested for several spacings).
    #[error("{wing}: no template on this marker layout: {source}")]
    Template {
        wing: &'static str,
        source: crate::template::TemplateError,
    },
}

/// The four wings, in bundle order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
pub enum WingId {
    ForeLeft,
    ForeRight,
    HindLeft,
    HindRight,
}

impl WingId {
    pub const ALL: [WingId; 4] = [
        WingId::ForeLeft,
        WingId::ForeRight,
        WingId::HindLeft,
        WingId::HindRight,
    ];

    /// `forewing-left`, … (template and file names).
    pub fn name(self) -> &'static str {
        match self {
            WingId::ForeLeft => "forewing-left",
            WingId::ForeRight => "forewing-right",
            WingId::HindLeft => "hindwing-left",
            WingId::HindRight => "hindwing-right",
        }
    }

    /// `FL`, `FR`, `HL`, `HR` (prefix of the DLTdv 8.4 marker names).
    pub fn code(self) -> &'static str {
        match self {
            WingId::ForeLeft => "FL",
            WingId::ForeRight => "FR",
            WingId::HindLeft => "HL",
            WingId::HindRight => "HR",
        }
    }

    /// +1 for left wings, −1 for right wings.
    pub fn side(self) -> f64 {
        match self {
            WingId::ForeLeft | WingId::HindLeft => 1.0,
            _ => -1.0,
        }
    }

    pub fn is_fore(self) -> bool {
        matches!(self, WingId::ForeLeft | WingId::ForeRight)
    }
}

/// One wing's fixed description.
#[derive(Debug, Clone, PartialEq)]
pub struct WingModel {
    pub id: WingId,
    pub planform: Planform,
    pub stroke: StrokeParams,
    pub deform: DeformParams,
    /// The wing's markers with their trial-unique names ([`PointHeader::marker_name`]).
    pub markers: Vec<MarkerSpot>,
    pub template: Template,
    /// Hinge in the body frame, mm.
    pub hinge_body_mm: Vector3<f64>,
}

/// Where the body is and what it is made of (ellipsoids in the body frame).
pub const BODY_PARTS: [(&str, [f64; 3], [f64; 3]); 3] = [
    // (name, centre mm, semi-axes mm) in the body frame; a libellulid of ≈45 mm [A].
    ("head", [13.0, 0.0, 0.5], [3.0, 3.8, 3.2]),
    ("thorax", [3.0, 0.0, 0.0], [6.5, 3.6, 4.2]),
    ("abdomen", [-21.0, 0.0, -0.5], [18.0, 1.8, 1.8]),
];

/// One wing at one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct WingFrame {
    pub angles: WingAngles,
    pub deform: DeformState,
    /// Template frame → world: world = hinge + axes·local.
    pub hinge_world: Vector3<f64>,
    pub axes_world: Matrix3<f64>,
    /// True marker centres, world mm (template order).
    pub markers: Vec<Vector3<f64>>,
    /// Unit surface normal at each marker (dorsal), world.
    pub marker_normals: Vec<Vector3<f64>>,
    /// Orthonormal tangents at each marker (span-wise first), world.
    pub marker_tangents: Vec<[Vector3<f64>; 2]>,
    /// Dense true surface, `SURFACE_NU × SURFACE_NV` vertices, index i·NV + j, world mm.
    pub surface: Vec<Vector3<f64>>,
}

/// Ground truth of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameTruth {
    pub time_s: f64,
    pub body: BodyPose,
    pub wings: Vec<WingFrame>,
    /// The body's ellipsoids in the world.
    pub body_parts: Vec<Ellipsoid>,
}

/// A generated trial with its ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct Trial {
    pub options: SynthOptions,
    pub cameras: Vec<Camera>,
    pub rig: CalibrationRig,
    pub body_motion: BodyMotion,
    pub wings: Vec<WingModel>,
    pub frames: Vec<FrameTruth>,
    /// Per wing, true marker projections in the DLTdv 8 convention (1-based px), index
    /// (frame·markers + marker)·cameras + camera; `None` only when not projectable.
    pub projections: Vec<Vec<Option<Vector2<f64>>>>,
    /// Per wing, same index: whether an operator can see the marker.
    pub visible: Vec<Vec<bool>>,
    pub operators: Vec<OperatorDigitization>,
}

/// The triangles of the dense surface grid, indices into [`WingFrame::surface`], wound like
/// the template (+z dorsal).
pub fn surface_faces() -> Vec<[usize; 3]> {
    let mut f = Vec::with_capacity(2 * (SURFACE_NU - 1) * (SURFACE_NV - 1));
    for i in 0..SURFACE_NU - 1 {
        for j in 0..SURFACE_NV - 1 {
            let a = i * SURFACE_NV + j;
            let b = (i + 1) * SURFACE_NV + j;
            f.push([a, b, b + 1]);
            f.push([a, b + 1, a + 1]);
        }
    }
    f
}

/// RNG streams, one per purpose.
const STREAM_CAMERAS: u64 = 1;
const STREAM_RIG: u64 = 2;
const STREAM_OPERATORS: u64 = 100;

fn rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// Generates the trial of `opts`.
///
/// # Errors
/// [`SynthError::InvalidOption`] for out-of-range options, [`SynthError::Template`] when the
/// marker layout gives a wing no valid template.
pub fn generate(opts: &SynthOptions) -> Result<Trial, SynthError> {
    opts.validate()?;
    let n_frames = opts.frame_count();
    let cameras = rig::cameras(opts.camera_layout, &mut rng(opts.seed, STREAM_CAMERAS));
    let rig = rig::calibration_rig(&cameras, &mut rng(opts.seed, STREAM_RIG));
    let duration_s = n_frames as f64 / opts.frame_rate_hz;
    let speed = 500.0;
    let climb: f64 = 20.0;
    let half = 0.5 * speed * duration_s;
    let body_motion = BodyMotion {
        speed_mm_s: speed,
        climb_deg: climb,
        pitch_mean_deg: 20.0,
        pitch_oscillation_deg: 2.0,
        flap_hz: opts.flap_hz,
        // Centre the flight path on the volume.
        start_mm: [
            -half * climb.to_radians().cos(),
            0.0,
            -half * climb.to_radians().sin(),
        ],
    };
    // Markers are numbered across the trial in wing order (PointHeader::marker_name).
    let spacing = opts.marker_spacing();
    let mut first_marker = 0;
    let wings: Vec<WingModel> = WingId::ALL
        .iter()
        .map(|&id| {
            let (planform, mut stroke, deform, hinge) = if id.is_fore() {
                (
                    Planform::forewing(),
                    StrokeParams::forewing(opts.flap_hz, opts.downstroke_fraction),
                    DeformParams::forewing(),
                    Vector3::new(4.5, 3.0 * id.side(), 3.0),
                )
            } else {
                (
                    Planform::hindwing(),
                    StrokeParams::hindwing(
                        opts.flap_hz,
                        opts.downstroke_fraction,
                        opts.hind_phase_lead_deg,
                    ),
                    DeformParams::hindwing(),
                    Vector3::new(-1.0, 3.0 * id.side(), 2.8),
                )
            };
            stroke.flap_amplitude_deg = if id.is_fore() {
                opts.fore_amplitude_deg
            } else {
                opts.hind_amplitude_deg
            };
            let markers = planform.markers_with(&spacing, |k| {
                opts.point_header.marker_name(id, first_marker, k)
            });
            first_marker += markers.len();
            let template = planform
                .template(id.name(), &markers)
                .map_err(|source| SynthError::Template {
                    wing: id.name(),
                    source,
                })?
                // The right wings live in the left wing's template frame mirrored into the
                // world (module `kinematics`), so their templates' +z is ventral.
                .with_mirrored(id.side() < 0.0);
            Ok(WingModel {
                id,
                planform,
                stroke,
                deform,
                markers,
                template,
                hinge_body_mm: hinge,
            })
        })
        .collect::<Result<_, SynthError>>()?;
    let frames: Vec<FrameTruth> = (0..n_frames)
        .map(|n| frame_truth(&wings, &body_motion, n as f64 / opts.frame_rate_hz))
        .collect();

    let n_cams = cameras.len();
    let file_dlts: Vec<_> = cameras.iter().map(Camera::dlt_dltdv).collect();
    let mut projections = Vec::new();
    let mut visible = Vec::new();
    for (wi, w) in wings.iter().enumerate() {
        let nm = w.markers.len();
        let mut proj = Vec::with_capacity(n_frames * nm * n_cams);
        let mut vis = Vec::with_capacity(n_frames * nm * n_cams);
        for fr in &frames {
            for m in 0..nm {
                for (ci, cam) in cameras.iter().enumerate() {
                    let x = fr.wings[wi].markers[m];
                    let uv = file_dlts[ci].project(&x);
                    proj.push(uv);
                    vis.push(uv.is_some_and(|uv| in_image(cam, &uv)) && sees(cam, fr, wi, m));
                }
            }
        }
        projections.push(proj);
        visible.push(vis);
    }

    let model = ClickModel {
        sigma_px: opts.click_sigma_px,
        bias_sigma_px: opts.bias_sigma_px,
        gross_rate: opts.gross_error_rate,
    };
    let hidden_masked: Vec<Vec<Option<Vector2<f64>>>> = projections
        .iter()
        .zip(&visible)
        .map(|(p, v)| {
            p.iter()
                .zip(v)
                .map(|(p, &v)| if v { *p } else { None })
                .collect()
        })
        .collect();
    let truth2d: Vec<WingTruth2d<'_>> = wings
        .iter()
        .zip(&hidden_masked)
        .map(|(w, uv)| WingTruth2d {
            frames: n_frames,
            markers: w.markers.len(),
            cameras: n_cams,
            uv,
        })
        .collect();
    let operators = (0..opts.operators)
        .map(|k| {
            operators::digitize(
                format!("op{}", k + 1),
                &model,
                n_cams,
                &truth2d,
                &mut rng(opts.seed, STREAM_OPERATORS + k as u64),
            )
        })
        .collect();
    drop(truth2d);

    Ok(Trial {
        options: opts.clone(),
        cameras,
        rig,
        body_motion,
        wings,
        frames,
        projections,
        visible,
        operators,
    })
}

/// Whether a 1-based image point lies on the image (pixel centres 1 … width).
fn in_image(cam: &Camera, uv: &Vector2<f64>) -> bool {
    uv.x >= 0.5 && uv.y >= 0.5 && uv.x <= cam.width as f64 + 0.5 && uv.y <= cam.height as f64 + 0.5
}

/// Whether camera `cam` sees marker `m` of wing `wi` (edge-on and occlusion, module
/// `visibility`).
fn sees(cam: &Camera, fr: &FrameTruth, wi: usize, m: usize) -> bool {
    let w = &fr.wings[wi];
    let x = w.markers[m];
    if is_edge_on(&cam.ray_to(&x), &w.marker_normals[m]) {
        return false;
    }
    if fr
        .body_parts
        .iter()
        .any(|e| e.blocks_segment(&cam.centre, &x, 1e-9))
    {
        return false;
    }
    let faces = surface_faces();
    for (oi, other) in fr.wings.iter().enumerate() {
        // Bounding sphere about the hinge (radius: the farthest surface vertex) first; most
        // rays miss most wings.
        let radius = other
            .surface
            .iter()
            .map(|p| (p - other.hinge_world).norm())
            .fold(0.0, f64::max);
        if oi == wi || segment_point_distance(&cam.centre, &x, &other.hinge_world) > radius {
            continue;
        }
        for f in &faces {
            let tri = [
                other.surface[f[0]],
                other.surface[f[1]],
                other.surface[f[2]],
            ];
            if segment_hits_triangle(&cam.centre, &x, &tri).is_some_and(|t| t < 1.0 - 1e-9) {
                return false;
            }
        }
    }
    true
}

/// Distance from `p` to the segment `a → b`.
fn segment_point_distance(a: &Vector3<f64>, b: &Vector3<f64>, p: &Vector3<f64>) -> f64 {
    let d = b - a;
    let t = ((p - a).dot(&d) / d.norm_squared()).clamp(0.0, 1.0);
    (a + t * d - p).norm()
}

/// The truth of every wing and the body at time `t`.
pub(crate) fn frame_truth(wings: &[WingModel], body: &BodyMotion, t: f64) -> FrameTruth {
    let pose = body.pose(t);
    let rb = pose.rotation.matrix();
    let chi0 = body.pitch_mean_deg.to_radians();
    let wing_frames = wings
        .iter()
        .map(|w| {
            let angles = w.stroke.angles(t);
            let deform = w.deform.state(angles.phase, w.planform.span_mm);
            let axes = rb
                * wing_axes(
                    w.id.side(),
                    &angles,
                    w.stroke.stroke_plane_deg.to_radians(),
                    chi0,
                );
            let hinge = pose.position + rb * w.hinge_body_mm;
            let mean_chord = w.planform.mean_chord_mm();
            let world = |xi: f64, eta: f64| {
                hinge
                    + axes
                        * deformed_point_with_mean_chord(
                            &w.planform,
                            &w.deform,
                            &deform,
                            xi,
                            eta,
                            mean_chord,
                        )
            };
            let mut markers = Vec::new();
            let mut normals = Vec::new();
            let mut tangents = Vec::new();
            for m in &w.markers {
                let h = 1e-4;
                let p = world(m.xi_mm, m.eta_mm);
                let dxi = (world(m.xi_mm + h, m.eta_mm) - world(m.xi_mm - h, m.eta_mm)) / (2.0 * h);
                let deta =
                    (world(m.xi_mm, m.eta_mm + h) - world(m.xi_mm, m.eta_mm - h)) / (2.0 * h);
                // Dorsal normal: the template's x × y maps through the (possibly mirrored) axes.
                let n = (dxi.cross(&deta) * w.id.side()).normalize();
                let t1 = dxi.normalize();
                let t2 = n.cross(&t1).normalize();
                markers.push(p);
                normals.push(n);
                tangents.push([t1, t2]);
            }
            let mut surface = Vec::with_capacity(SURFACE_NU * SURFACE_NV);
            for i in 0..SURFACE_NU {
                let xi = w.planform.span_mm * i as f64 / (SURFACE_NU - 1) as f64;
                let c = w.planform.chord(xi);
                for j in 0..SURFACE_NV {
                    surface.push(world(xi, c * j as f64 / (SURFACE_NV - 1) as f64));
                }
            }
            WingFrame {
                angles,
                deform,
                hinge_world: hinge,
                axes_world: axes,
                markers,
                marker_normals: normals,
                marker_tangents: tangents,
                surface,
            }
        })
        .collect();
    let body_parts = BODY_PARTS
        .iter()
        .map(|(_, c, r)| Ellipsoid {
            centre: pose.position + rb * Vector3::from(*c),
            axes: rb * Matrix3::from_diagonal(&Vector3::from(*r)),
        })
        .collect();
    FrameTruth {
        time_s: t,
        body: pose,
        wings: wing_frames,
        body_parts,
    }
}

/// Generates the trial of `opts` and lays it out as files.
///
/// # Errors
/// As [`generate`].
pub fn generate_bundle(opts: &SynthOptions) -> Result<Bundle, SynthError> {
    Ok(generate(opts)?.bundle())
}

/// The built-in demo trial ([`SynthOptions::demo`]) as a bundle: small (24 frames), quick to
/// generate, for seeding a fresh server.
pub fn demo_bundle() -> Bundle {
    generate_bundle(&SynthOptions::demo()).expect("the demo options are valid")
}

#[cfg(test)]
mod tests;
