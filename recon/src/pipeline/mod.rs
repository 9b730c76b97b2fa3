//! The whole reconstruction of one operator's digitization (issue 6 item 5; docs/method.md,
//! "Triangulation", "Gap filling", "Fit", "Twist and camber", "Stroke").
//!
//! # Steps
//! 1. [`markers`]: with `frame_offsets`, the clicks are first moved to the trial's times
//!    ([`crate::sync`]); every point and frame seen by ≥ 2 cameras is triangulated
//!    ([`crate::triangulate::triangulate_point`]; clicks undistorted first when camera profiles
//!    are given) with its DLTdv residual sqrt(Σ(Δu²+Δv²)/(2n−3)) px; then each point's track
//!    is gap-filled by a natural cubic spline over interior gaps ≤ `max_gap` frames
//!    ([`crate::gapfill`]), every sample `observed`, `interpolated` or `missing`. The
//!    interpolated samples of each wing's markers are then re-bridged in the wing's own
//!    frame where its pose is known ([`wingfill`]: the shape changes slowly, the pose fast).
//!    The observed samples' residuals give the trial's marker noise σ̂, and with it the fit's
//!    λ ([`crate::fit::noise`], rule `noise-scaled`; both recorded in
//!    [`Reconstruction::fitted`]).
//! 2. [`wing`]: each wing's template markers are mapped to point columns by name (a template
//!    marker with no point column is [`PipelineError::MissingPoint`]). Per frame: the deformable
//!    fit ([`crate::fit::FitModel::fit`]) and both rigid baselines (`paper`, `best-fit`); a
//!    frame with too few markers (or otherwise unfittable) is recorded as not fitted with its
//!    reason, never fitted. The fitted control points are tessellated at `level`, and the
//!    least-squares plane Ω and the cut metrics are measured on that smooth surface with the
//!    fitted limit points of the template's root and tip markers as A and B
//!    ([`crate::measure::measure_wing`]).
//! 3. Per wing, the stroke ([`crate::measure::analyse_stroke`]) from the fitted root and tip
//!    over the longest run of consecutive fitted frames: flapping angle
//!    φ = asin(d̂·û), d = tip − root, û the trial's up axis; reversals; t/Γ.
//!
//! [`export_view`] re-tessellates the fitted surfaces for the exporters ([`crate::export`]).
//!
//! The result is returned at its stored precision (f32 per-frame arrays, no camber lines;
//! [`stored`]), so what a run writes and what is derived from its stored bytes agree;
//! [`camber::with_camber_lines`] measures the lines again for the frames a figure draws.
//!
//! [`Progress::step`] is called between frames (fraction of the whole run in [0, 1]);
//! returning `ControlFlow::Break(())` stops the run with [`PipelineError::Cancelled`].
//!
//! # Frames and units
//! World mm (the calibration's frame), image px in `options.convention` (the convention of
//! the coefficients and clicks), angles in degrees. Frame numbers in the output tables are
//! 1-based (row 1 of a DLTdv point file is frame 1); indices inside [`Reconstruction`] are
//! 0-based positions (frame number = index + [`Reconstruction::first_frame`]).

pub mod camber;
pub mod markers;
pub mod meshes;
pub mod output;
pub mod stored;
pub mod sufficiency;
pub mod uncertainty;
pub mod wing;
mod wingfill;

use std::ops::ControlFlow;

use crate::camera::{Dlt, ImageConvention};
use crate::distortion::CameraProfile;
use crate::fit::noise::{NoiseEstimate, NoiseRule};
use crate::fit::smoothing::LambdaRule;
use crate::fit::{FitError, FitOptions};
use crate::formats::points::XyPoints;
use crate::measure::{BoundaryError, Stations};
use crate::template::Template;
use crate::triangulate::Mode;

pub use markers::{PointSample, PointTrack};
pub use meshes::{
    Selection, Surfaces, export_selection, export_view, export_view_at, export_view_of,
};
pub use output::{Fitted, MARKERS_HEADER, PLANES_HEADER, Reconstruction, SCHEMA};
pub use uncertainty::UncertaintyOptions;
pub use wing::{
    DeformableFit, FrameFitOutcome, Pose, RigidOutcome, StrokeOutcome, WingFrameResult,
    WingReconstruction,
};

/// One wing to reconstruct: its name (e.g. `forewing-left`) and template. The template's
/// marker names are the point names of the digitization.
#[derive(Debug, Clone, PartialEq)]
pub struct WingInput {
    pub name: String,
    pub template: Template,
}

/// The deformable fit's settings, serializable (mirrors [`FitOptions`]; see `fit` for
/// their meaning and defaults).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct FitSettings {
    /// Thin-plate weight λ (dimensionless); with the `noise-scaled` rule, its value at the
    /// reference marker noise ([`crate::fit::noise`]); with `reml` and `gcv`, the noise-scaled
    /// value is where the choice starts (its Huber weights).
    pub lambda: f64,
    /// How λ is set: `cp` (default), `reml` or `gcv`, chosen per wing from its own frames
    /// ([`crate::fit::smoothing`]); `noise-scaled` (λ·(σ̂/σ_ref)² from the trial's own
    /// residuals, clamped) or `fixed`.
    pub lambda_rule: LambdaRule,
    /// Huber threshold k, mm; with the `noise-scaled` rule, the smallest k (raised to
    /// 2.795 σ̂, [`crate::fit::noise`]). JSON cannot hold ∞: use a large number to disable Huber.
    pub huber_k_mm: f64,
    /// How k is set: `noise-scaled` (default: max(k, 2.795 σ̂)) or `fixed`.
    pub huber_rule: NoiseRule,
    /// Frames with fewer visible markers are not fitted.
    pub min_markers: usize,
    /// Convergence: largest control-vertex move, mm.
    pub tolerance_mm: f64,
    pub max_iterations: usize,
    /// Couple neighbouring frames by the temporal prior, its weight μ chosen by C_p
    /// ([`crate::fit::temporal`]); needs the trial's marker noise (without an observed sample
    /// the frames stay independent).
    pub temporal: bool,
}

impl Default for FitSettings {
    fn default() -> Self {
        let o = FitOptions::default();
        Self {
            lambda: o.lambda,
            lambda_rule: LambdaRule::default(),
            huber_k_mm: o.huber_k_mm,
            huber_rule: NoiseRule::default(),
            min_markers: o.min_markers,
            tolerance_mm: o.tolerance_mm,
            max_iterations: o.max_iterations,
            temporal: false,
        }
    }
}

impl FitSettings {
    /// The options every frame is fitted with, given the trial's noise estimate (`None`: no
    /// observed sample, so the configured values): λ and Huber's k each by its rule
    /// ([`crate::fit::noise::scaled_lambda`], [`crate::fit::noise::scaled_huber_k`]).
    pub fn effective_options(&self, noise: Option<&NoiseEstimate>) -> FitOptions {
        let mut o = self.to_fit_options();
        if let Some(n) = noise {
            if self.lambda_rule != LambdaRule::Fixed {
                o.lambda = crate::fit::noise::scaled_lambda(o.lambda, n.marker_mm);
            }
            if self.huber_rule == NoiseRule::NoiseScaled {
                o.huber_k_mm = crate::fit::noise::scaled_huber_k(o.huber_k_mm, n.marker_mm);
            }
        }
        o
    }

    /// The fit's own option type, with the configured λ and k.
    pub fn to_fit_options(self) -> FitOptions {
        FitOptions {
            lambda: self.lambda,
            huber_k_mm: self.huber_k_mm,
            min_markers: self.min_markers,
            tolerance_mm: self.tolerance_mm,
            max_iterations: self.max_iterations,
        }
    }
}

/// Default tessellation level of the measured surface (docs/method.md, "Subdivision surfaces").
pub const DEFAULT_LEVEL: usize = 3;
/// Default smallest flapping excursion between a top and a bottom reversal, degrees: well
/// above the angle noise of 0.1 mm marker noise on a ≥ 30 mm span (≈ 0.3°), well below any
/// wing-beat's amplitude (≥ 60°).
pub const DEFAULT_MIN_STROKE_AMPLITUDE_DEG: f64 = 10.0;

/// Everything that tunes a run (serde; every field has a default).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct PipelineOptions {
    /// Triangulation mode (`optimal` by default, `dltdv` to reproduce DLTdv).
    pub mode: Mode,
    /// Image convention of the coefficients and clicks (matters only with profiles).
    pub convention: ImageConvention,
    /// Gaps of at most this many frames are filled (0: none).
    pub max_gap: usize,
    pub fit: FitSettings,
    /// Tessellation level of the measured surface (≥ 1).
    pub level: usize,
    /// Cut stations (fractions).
    pub stations: Stations,
    /// World up axis (unit or not; only its direction is used).
    pub up: [f64; 3],
    /// Frame rate, Hz (recorded; times in the tables are frame numbers and t/Γ).
    pub frame_rate_hz: Option<f64>,
    /// Smallest φ excursion between reversals that counts, degrees.
    pub min_stroke_amplitude_deg: f64,
    /// Per camera (in the coefficients' order), its frame offset o_c (frames; trial frame G
    /// is camera frame G + o_c, [`crate::sync`]), or empty when the cameras are synchronous.
    /// The clicks are assumed made on camera frames G + round(o_c); the remainders move
    /// them to the trial's times before triangulation ([`crate::sync::clicks_at_trial_times`]).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub frame_offsets: Vec<f64>,
    /// How the metrics' posterior s.d. and identifiability are drawn ([`uncertainty`]).
    pub uncertainty: UncertaintyOptions,
}

impl Default for PipelineOptions {
    fn default() -> Self {
        Self {
            mode: Mode::Optimal,
            convention: ImageConvention::UpperLeft0,
            max_gap: crate::gapfill::DEFAULT_MAX_GAP,
            fit: FitSettings::default(),
            level: DEFAULT_LEVEL,
            stations: Stations::default(),
            up: [0.0, 0.0, 1.0],
            frame_rate_hz: None,
            min_stroke_amplitude_deg: DEFAULT_MIN_STROKE_AMPLITUDE_DEG,
            frame_offsets: Vec::new(),
            uncertainty: UncertaintyOptions::default(),
        }
    }
}

/// The inputs of one run.
#[derive(Debug, Clone, Copy)]
pub struct PipelineInput<'a> {
    /// One per camera, in the clicks' camera order.
    pub dlts: &'a [Dlt],
    /// Lens profiles, one per camera: clicks are undistorted first.
    pub profiles: Option<&'a [CameraProfile]>,
    /// One operator's clicks.
    pub points: &'a XyPoints,
    pub wings: &'a [WingInput],
    pub options: &'a PipelineOptions,
}

/// Called between steps; returning `ControlFlow::Break(())` cancels the run.
pub trait Progress {
    /// `fraction` of the run done so far (0–1) and what is being done.
    fn step(&mut self, fraction: f64, message: &str) -> ControlFlow<()>;
}

impl<F: FnMut(f64, &str) -> ControlFlow<()>> Progress for F {
    fn step(&mut self, fraction: f64, message: &str) -> ControlFlow<()> {
        self(fraction, message)
    }
}

/// A [`Progress`] that reports nowhere and never cancels.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;

impl Progress for NoProgress {
    fn step(&mut self, _: f64, _: &str) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }
}

/// Why a run failed as a whole (per-frame problems are recorded in the result instead).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PipelineError {
    #[error("cancelled")]
    Cancelled,
    #[error("the points have {points} cameras but there are {dlts} DLT coefficient sets")]
    CameraCount { dlts: usize, points: usize },
    #[error("{profiles} camera profiles for {cameras} cameras")]
    ProfileCount { profiles: usize, cameras: usize },
    #[error("no wings to reconstruct")]
    NoWings,
    #[error("two wings are named {0:?}")]
    DuplicateWing(String),
    /// A template marker has no point column in the digitization.
    #[error("wing {wing}: template marker {marker:?} has no point column in the digitization")]
    MissingPoint { wing: String, marker: String },
    #[error("wing {wing}: {source}")]
    Template {
        wing: String,
        #[source]
        source: FitError,
    },
    #[error("wing {wing}: boundary tags: {source}")]
    Boundary {
        wing: String,
        #[source]
        source: BoundaryError,
    },
    #[error("frame {frame}, point {point}, cam{camera}: {reason}")]
    Click {
        /// 1-based frame number.
        frame: usize,
        point: String,
        /// 1-based camera number.
        camera: usize,
        reason: String,
    },
    #[error("option {name}: {reason}")]
    InvalidOption {
        name: &'static str,
        reason: &'static str,
    },
}

fn validate(input: &PipelineInput) -> Result<(), PipelineError> {
    let o = input.options;
    let bad = |name, reason| Err(PipelineError::InvalidOption { name, reason });
    if input.points.n_cameras != input.dlts.len() {
        return Err(PipelineError::CameraCount {
            dlts: input.dlts.len(),
            points: input.points.n_cameras,
        });
    }
    if let Some(p) = input.profiles
        && p.len() != input.dlts.len()
    {
        return Err(PipelineError::ProfileCount {
            profiles: p.len(),
            cameras: input.dlts.len(),
        });
    }
    if input.wings.is_empty() {
        return Err(PipelineError::NoWings);
    }
    for (i, w) in input.wings.iter().enumerate() {
        if input.wings[..i].iter().any(|v| v.name == w.name) {
            return Err(PipelineError::DuplicateWing(w.name.clone()));
        }
    }
    if o.level == 0 || o.level > 6 {
        return bad("level", "must be between 1 and 6");
    }
    if o.stations
        .chordwise
        .iter()
        .chain(&o.stations.spanwise)
        .any(|k| !(0.0..=1.0).contains(k))
    {
        return bad("stations", "every station must be a fraction in [0, 1]");
    }
    let up = nalgebra::Vector3::from(o.up);
    if !(up.norm() > 0.0 && up.norm().is_finite()) {
        return bad("up", "must be a finite non-zero vector");
    }
    if o.frame_rate_hz.is_some_and(|f| !(f > 0.0 && f.is_finite())) {
        return bad("frame_rate_hz", "must be positive");
    }
    if !(o.min_stroke_amplitude_deg >= 0.0 && o.min_stroke_amplitude_deg.is_finite()) {
        return bad("min_stroke_amplitude_deg", "must be a finite number ≥ 0");
    }
    if !o.frame_offsets.is_empty() && o.frame_offsets.len() != input.dlts.len() {
        return bad(
            "frame_offsets",
            "must be empty or give one offset per camera",
        );
    }
    if o.frame_offsets.iter().any(|x| !x.is_finite()) {
        return bad("frame_offsets", "must be finite");
    }
    if o.uncertainty.draws > uncertainty::MAX_DRAWS {
        return bad("uncertainty.draws", "must be at most 256");
    }
    if o.uncertainty.level == 0 || o.uncertainty.level > 6 {
        return bad("uncertainty.level", "must be between 1 and 6");
    }
    Ok(())
}

/// Share of the progress bar given to triangulation (the rest is fitting and measuring).
const TRIANGULATION_SHARE: f64 = 0.1;

/// Runs the whole pipeline (module docs).
///
/// # Errors
/// [`PipelineError`]: inconsistent inputs (camera/profile counts, duplicate wings, a
/// template marker without a point column, a bad template or option, a click that cannot be
/// undistorted or is not finite), or [`PipelineError::Cancelled`].
pub fn reconstruct(
    input: &PipelineInput,
    progress: &mut dyn Progress,
) -> Result<Reconstruction, PipelineError> {
    validate(input)?;
    // Prepare every wing before the long work, so that bad templates fail fast.
    let mut prepared = input
        .wings
        .iter()
        .map(|w| wing::Prepared::new(w, &input.points.names, input.options))
        .collect::<Result<Vec<_>, _>>()?;
    let frames = input.points.frames();
    let (mut points, observations) = markers::triangulate_all(input, &mut |f, msg| {
        progress.step(TRIANGULATION_SHARE * f, msg)
    })?;
    let noise = crate::fit::noise::estimate(&observations);
    let fit = input.options.fit.effective_options(noise.as_ref());
    for p in &mut prepared {
        p.set_noise_mm(noise.map(|n| n.marker_mm));
        p.set_noise_settings(&fit)
            .map_err(|source| PipelineError::Template {
                wing: p.name().to_owned(),
                source,
            })?;
    }
    let mut claimed = vec![false; points.len()];
    for p in &prepared {
        p.refill_gaps(&mut points, &mut claimed, input.options.max_gap);
    }
    for p in &mut prepared {
        if progress
            .step(
                TRIANGULATION_SHARE,
                &format!("wing {}: choosing λ", p.name()),
            )
            .is_break()
        {
            return Err(PipelineError::Cancelled);
        }
        p.choose_smoothing(
            &points,
            input.options.fit.lambda_rule,
            noise.map(|n| n.marker_mm),
        )
        .map_err(|source| PipelineError::Template {
            wing: p.name().to_owned(),
            source,
        })?;
    }
    let total = (prepared.len() * frames).max(1) as f64;
    let mut wings = Vec::with_capacity(prepared.len());
    for (wi, p) in prepared.iter().enumerate() {
        let offset = wi * frames;
        let w = p.reconstruct(&points, input.options, &mut |i: usize| {
            let done = (offset + i) as f64 / total;
            progress.step(
                TRIANGULATION_SHARE + (1.0 - TRIANGULATION_SHARE) * done,
                &format!("wing {}: frame {} of {frames}", p.name(), i + 1),
            )
        })?;
        wings.push(w);
    }
    if progress.step(1.0, "done").is_break() {
        return Err(PipelineError::Cancelled);
    }
    let mut rec = Reconstruction::new(
        input.options.clone(),
        Fitted {
            noise,
            lambda: fit.lambda,
            huber_k_mm: fit.huber_k_mm,
        },
        frames,
        points,
        wings,
    );
    // The result is what is stored ([`stored`]): every table written from it, here or from
    // the stored bytes, is the same.
    stored::round_to_stored(&mut rec);
    Ok(rec)
}

#[cfg(test)]
mod temporal_tests;
#[cfg(test)]
mod tests;
