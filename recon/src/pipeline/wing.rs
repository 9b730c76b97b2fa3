//! Steps 2–3 of the pipeline for one wing: marker mapping, per-frame fits, metrics, stroke.
//!
//! # Per frame
//! m_j = the gap-filled track of the point named like template marker j (absent when
//! missing). The deformable fit P̂ minimises Σ w_j‖a_jᵀP − m_j‖² + λ·S·E_tp(P − P̂₀) (module
//! `fit`); the baselines move the rest cage rigidly (`paper`: onto root, leading 75 %,
//! trailing 50 %; `best-fit`: Kabsch over all visible markers). The deformable surface is
//! tessellated at `level` and measured ([`crate::measure::measure_wing`]) with A = the
//! fitted limit point of the root marker, B = that of the tip marker.
//!
//! # Stroke
//! Over the longest run of consecutive fitted frames (the first such run on ties), from the
//! fitted root and tip limit points: φ = asin((tip − root)·û/|tip − root|), reversals at
//! φ's extrema (sub-frame by parabola), t/Γ between downstroke starts
//! ([`crate::measure::analyse_stroke`]).
//!
//! # Units
//! mm, degrees.

use std::ops::ControlFlow;

use nalgebra::Vector3;

use super::markers::PointTrack;
use super::uncertainty::Sampler;
use super::{PipelineError, PipelineOptions, WingInput};
use crate::fit::smoothing::{LambdaRule, choose_for_frames};
use crate::fit::temporal::{FrameTerm, TemporalChoice, TemporalFrame, smooth_in_time};
use crate::fit::{Baseline, FitModel, FrameFit, RigidFit, SmoothingChoice};
use crate::gapfill::Provenance;
use crate::measure::{
    BoundaryTags, MeshTopology, MetricsSpread, Stroke, Surface, WingMetrics, analyse_stroke,
    measure_wing_with,
};
use crate::subdiv::Tessellator;

/// The deformable fit of one frame.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DeformableFit {
    /// Fitted control points, mm, world.
    pub control: Vec<[f64; 3]>,
    /// Fitted limit point of every template marker, mm.
    pub predicted: Vec<[f64; 3]>,
    /// Per template marker, mm; `None` where the marker is missing.
    pub residuals_mm: Vec<Option<f64>>,
    /// Final Huber weight per marker; `None` where missing.
    pub weights: Vec<Option<f64>>,
    pub rms_residual_mm: f64,
    pub visible: usize,
    pub iterations: usize,
    pub converged: bool,
}

/// The deformable fit of one frame, or why the frame was not fitted.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "status", rename_all = "kebab-case")]
pub enum FrameFitOutcome {
    Fitted(DeformableFit),
    NotFitted {
        /// Template markers with a position in this frame.
        visible: usize,
        reason: String,
    },
}

impl FrameFitOutcome {
    /// The fit, if the frame was fitted.
    pub fn fitted(&self) -> Option<&DeformableFit> {
        match self {
            FrameFitOutcome::Fitted(f) => Some(f),
            FrameFitOutcome::NotFitted { .. } => None,
        }
    }
}

/// A rigid motion of the template, x ↦ R x + t (x and t in mm, world).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Pose {
    /// R, by rows.
    pub rotation: [[f64; 3]; 3],
    pub translation: [f64; 3],
}

impl Pose {
    fn of(t: &crate::fit::RigidTransform) -> Self {
        let r = &t.rotation;
        Self {
            rotation: [0, 1, 2].map(|i| [r[(i, 0)], r[(i, 1)], r[(i, 2)]]),
            translation: t.translation.into(),
        }
    }

    /// R x + t for every x of `rest` (the same arithmetic as the fit's, so the same bits).
    pub fn apply(&self, rest: &[[f64; 3]]) -> Vec<[f64; 3]> {
        let r = nalgebra::Matrix3::from_fn(|i, j| self.rotation[i][j]);
        let t = nalgebra::Vector3::from(self.translation);
        rest.iter()
            .map(|&x| (r * nalgebra::Vector3::from(x) + t).into())
            .collect()
    }
}

/// A rigid baseline of one frame: the motion of the rest cage and per-marker residuals, or
/// why not.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "status", rename_all = "kebab-case")]
pub enum RigidOutcome {
    Fitted {
        /// The rigid motion of the rest cage; `None` in reconstructions stored before it
        /// was recorded, which kept `control` instead.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pose: Option<Pose>,
        /// The moved rest cage, mm, in reconstructions stored before `pose` (empty since:
        /// it is `pose` applied to the template, [`RigidOutcome::control`]).
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        control: Vec<[f64; 3]>,
        residuals_mm: Vec<Option<f64>>,
    },
    NotFitted {
        reason: String,
    },
}

impl RigidOutcome {
    /// The moved rest cage (mm, world) of a fitted baseline, given the template's rest
    /// cage `rest` (its `vertices`).
    pub fn control(&self, rest: &[[f64; 3]]) -> Option<Vec<[f64; 3]>> {
        match self {
            RigidOutcome::Fitted {
                pose: Some(pose), ..
            } => Some(pose.apply(rest)),
            RigidOutcome::Fitted { control, .. } => Some(control.clone()),
            RigidOutcome::NotFitted { .. } => None,
        }
    }
}

/// One wing at one frame.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WingFrameResult {
    pub fit: FrameFitOutcome,
    /// The `paper` rigid baseline.
    pub paper: RigidOutcome,
    /// The `best-fit` rigid baseline.
    pub best_fit: RigidOutcome,
    /// Ω and the cuts of the deformable surface (`None` when not fitted or not measurable).
    pub metrics: Option<WingMetrics>,
    /// Why a fitted frame has no metrics.
    pub metrics_error: Option<String>,
    /// The posterior s.d. of every cut's metrics and whether the markers see them
    /// ([`super::uncertainty`]), parallel to `metrics`; `None` without metrics, without a
    /// noise estimate, with `uncertainty.draws` = 0, and in reconstructions stored before.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spread: Option<MetricsSpread>,
}

/// The stroke analysis of one wing, or why there is none.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "status", rename_all = "kebab-case")]
pub enum StrokeOutcome {
    Analysed {
        /// Index of the first frame of the analysed run (its row 0).
        start: usize,
        stroke: Stroke,
    },
    NotAnalysed {
        reason: String,
    },
}

/// One wing's reconstruction.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WingReconstruction {
    pub name: String,
    /// The template's own name.
    pub template: String,
    /// Template marker names, in template order (the order of every per-marker list).
    pub markers: Vec<String>,
    /// Per template marker, the index of its point in [`super::Reconstruction::points`].
    pub point_index: Vec<usize>,
    pub root_marker: String,
    pub tip_marker: String,
    /// One per frame.
    pub frames: Vec<WingFrameResult>,
    pub stroke: StrokeOutcome,
    /// The thin-plate λ this wing's frames were fitted with; 0 in reconstructions stored
    /// before λ was chosen per wing (they used [`super::Fitted::lambda`]).
    #[serde(default)]
    pub lambda: f64,
    /// How λ was chosen from this wing's own frames (rules `reml` and `gcv`,
    /// [`crate::fit::smoothing`]): the criterion, its curve over λ and the leave-one-marker-out
    /// diagnostic; `None` for the rules `noise-scaled` and `fixed`, or when no frame could be
    /// fitted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub smoothing: Option<SmoothingChoice>,
    /// How the temporal prior's weight μ was chosen ([`crate::fit::temporal`]); `None`
    /// without the prior, without a noise estimate or without a run of 3 fitted frames.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub temporal: Option<TemporalChoice>,
}

impl WingReconstruction {
    /// Frames with a deformable fit.
    pub fn fitted_count(&self) -> usize {
        self.frames
            .iter()
            .filter(|f| f.fit.fitted().is_some())
            .count()
    }
}

/// Everything fixed per wing (built before the long work starts).
pub(super) struct Prepared<'a> {
    input: &'a WingInput,
    model: FitModel,
    /// The surface the metrics are measured on, at the run's level.
    surface: MeasuredSurface,
    point_index: Vec<usize>,
    root: usize,
    tip: usize,
    smoothing: Option<SmoothingChoice>,
    /// The trial's per-coordinate marker noise σ̂ (mm), for the metrics' uncertainty.
    noise_mm: Option<f64>,
    /// Draws and measures surfaces for the uncertainty (`None` when it is off).
    sampler: Option<Sampler>,
}

fn to_arrays(v: &[Vector3<f64>]) -> Vec<[f64; 3]> {
    v.iter().map(|p| [p.x, p.y, p.z]).collect()
}

/// What a wing's surfaces are measured on at one level, built once per wing: the tessellator
/// of the model's limit surface, its triangles wound dorsal on both sides (a mirrored
/// template's +z is ventral), its boundary tags and the triangles' adjacency. The run's
/// metrics, the uncertainty's draws and the camber lines measured again from stored frames
/// ([`super::camber`]) all go through [`MeasuredSurface::measure`].
#[derive(Clone)]
pub(super) struct MeasuredSurface {
    tessellator: Tessellator,
    triangles: Vec<[usize; 3]>,
    tags: BoundaryTags,
    topology: MeshTopology,
}

impl MeasuredSurface {
    /// # Errors
    /// [`PipelineError::Template`], [`PipelineError::Boundary`].
    pub(super) fn new(input: &WingInput, level: usize) -> Result<Self, PipelineError> {
        let (tessellator, triangles, tags) = measured_surface(input, level)?;
        Ok(Self {
            topology: MeshTopology::new(&triangles),
            tessellator,
            triangles,
            tags,
        })
    }

    /// The metrics of the surface with control points `control` (mm), with `root` and `tip`
    /// the limit points of the root and tip markers ([`measure_wing_with`]).
    ///
    /// # Errors
    /// As [`measure_wing_with`].
    pub(super) fn measure(
        &self,
        control: &[[f64; 3]],
        root: [f64; 3],
        tip: [f64; 3],
        stations: &crate::measure::Stations,
    ) -> Result<WingMetrics, crate::measure::MeasureError> {
        let positions = self.tessellator.stencils().positions(control);
        let surface = Surface {
            positions: &positions,
            triangles: &self.triangles,
            tags: &self.tags,
        };
        measure_wing_with(&surface, &self.topology, root, tip, stations)
    }
}

/// The tessellator, dorsal triangles and boundary tags of [`MeasuredSurface`].
///
/// # Errors
/// [`PipelineError::Template`], [`PipelineError::Boundary`].
/// The template's tessellator at `level` (`fit::model::tessellator`, the fit's own, without
/// building the fit), its dorsal triangles and boundary tags.
fn measured_surface(
    input: &WingInput,
    level: usize,
) -> Result<(Tessellator, Vec<[usize; 3]>, BoundaryTags), PipelineError> {
    let t = &input.template;
    let tessellator =
        crate::fit::model::tessellator(t, level).map_err(|source| PipelineError::Template {
            wing: input.name.clone(),
            source,
        })?;
    let rest = tessellator.evaluate(&t.vertices).flipped_if(t.mirrored);
    let tags =
        BoundaryTags::carry(&rest.quads, t.vertices.len(), &t.edge_tags).map_err(|source| {
            PipelineError::Boundary {
                wing: input.name.clone(),
                source,
            }
        })?;
    Ok((tessellator, rest.triangles(), tags))
}

fn rigid_outcome(r: Result<RigidFit, crate::fit::FitError>) -> RigidOutcome {
    match r {
        Ok(r) => RigidOutcome::Fitted {
            pose: Some(Pose::of(&r.transform)),
            control: Vec::new(),
            residuals_mm: r.residuals_mm,
        },
        Err(e) => RigidOutcome::NotFitted {
            reason: e.to_string(),
        },
    }
}

fn deformable(f: FrameFit) -> DeformableFit {
    DeformableFit {
        control: to_arrays(&f.control),
        predicted: to_arrays(&f.predicted),
        residuals_mm: f.residuals_mm,
        weights: f.weights,
        rms_residual_mm: f.rms_residual_mm,
        visible: f.visible,
        iterations: f.iterations,
        converged: f.converged,
    }
}

impl<'a> Prepared<'a> {
    /// Maps markers to points and prepares the fit model, tessellator and boundary tags.
    ///
    /// # Errors
    /// [`PipelineError::MissingPoint`], [`PipelineError::Template`],
    /// [`PipelineError::Boundary`].
    pub(super) fn new(
        input: &'a WingInput,
        point_names: &[String],
        options: &PipelineOptions,
    ) -> Result<Self, PipelineError> {
        let t = &input.template;
        let template_error = |source| PipelineError::Template {
            wing: input.name.clone(),
            source,
        };
        let point_index = t
            .markers
            .iter()
            .map(|m| {
                point_names
                    .iter()
                    .position(|n| *n == m.name)
                    .ok_or_else(|| PipelineError::MissingPoint {
                        wing: input.name.clone(),
                        marker: m.name.clone(),
                    })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let model = FitModel::new(t, options.fit.to_fit_options()).map_err(template_error)?;
        let marker = |name: &str| {
            t.markers
                .iter()
                .position(|m| m.name == name)
                .ok_or_else(|| {
                    template_error(crate::fit::FitError::InvalidOption {
                        name: "root_marker/tip_marker",
                        reason: "names no template marker",
                    })
                })
        };
        let (root, tip) = (marker(&t.root_marker)?, marker(&t.tip_marker)?);
        let surface = MeasuredSurface::new(input, options.level)?;
        let u = &options.uncertainty;
        let sampler = if u.draws == 0 {
            None
        } else {
            let drawn = if u.level >= options.level {
                surface.clone()
            } else {
                MeasuredSurface::new(input, u.level)?
            };
            Some(Sampler::new(drawn, &input.name))
        };
        Ok(Self {
            input,
            surface,
            model,
            point_index,
            root,
            tip,
            smoothing: None,
            noise_mm: None,
            sampler,
        })
    }

    /// Re-fills this wing's interpolated marker samples in its own frame
    /// ([`super::wingfill::refill`]); returns how many.
    pub(super) fn refill_gaps(
        &self,
        points: &mut [PointTrack],
        claimed: &mut [bool],
        max_gap: usize,
    ) -> usize {
        super::wingfill::refill(&self.model, &self.point_index, points, claimed, max_gap)
    }

    /// Records the trial's per-coordinate marker noise σ̂ (mm; `None`: no observed sample),
    /// the scale of the metrics' uncertainty.
    pub(super) fn set_noise_mm(&mut self, noise_mm: Option<f64>) {
        self.noise_mm = noise_mm;
    }

    pub(super) fn name(&self) -> &str {
        &self.input.name
    }

    /// Sets the fit model's thin-plate weight and Huber threshold to those of `fit` (the
    /// trial's effective values, known only after triangulation); re-factors only when λ
    /// changes.
    ///
    /// # Errors
    /// [`crate::fit::FitError`] from [`FitModel::with_lambda`] or [`FitModel::set_huber_k`]
    /// (an invalid value).
    pub(super) fn set_noise_settings(
        &mut self,
        fit: &crate::fit::FitOptions,
    ) -> Result<(), crate::fit::FitError> {
        if self.model.options().lambda != fit.lambda {
            self.model = self.model.with_lambda(fit.lambda)?;
        }
        self.model.set_huber_k(fit.huber_k_mm)
    }

    /// Chooses this wing's λ by `rule`'s criterion from its observed markers (interpolated
    /// samples are a spline of the others, not evidence), with the trial's per-coordinate
    /// marker noise `noise_mm` (C_p's σ̂), and re-factors the model with it
    /// ([`choose_for_frames`]); nothing for the rules without a criterion, or when no frame can
    /// be fitted (the λ set before stays).
    ///
    /// # Errors
    /// [`crate::fit::FitError`] from the choice or the re-factored model.
    pub(super) fn choose_smoothing(
        &mut self,
        points: &[PointTrack],
        rule: LambdaRule,
        noise_mm: Option<f64>,
    ) -> Result<(), crate::fit::FitError> {
        let Some(criterion) = rule.criterion() else {
            return Ok(());
        };
        let n = points.first().map_or(0, |p| p.samples.len());
        let frames: Vec<Vec<Option<Vector3<f64>>>> = (0..n)
            .map(|i| {
                self.point_index
                    .iter()
                    .map(|&p| {
                        let s = &points[p].samples[i];
                        (s.provenance == Provenance::Observed)
                            .then(|| points[p].position(i))
                            .flatten()
                    })
                    .collect()
            })
            .collect();
        if let Some(choice) = choose_for_frames(&self.model, &frames, criterion, noise_mm)? {
            self.model = self.model.with_lambda(choice.lambda)?;
            self.smoothing = Some(choice);
        }
        Ok(())
    }

    /// Frame `i`'s markers (`None`: missing) and which of them were observed (not
    /// gap-filled).
    fn markers_at(
        &self,
        points: &[PointTrack],
        i: usize,
    ) -> (Vec<Option<Vector3<f64>>>, Vec<bool>) {
        let markers = self
            .point_index
            .iter()
            .map(|&p| points[p].position(i))
            .collect();
        let observed = self
            .point_index
            .iter()
            .map(|&p| points[p].samples[i].provenance == Provenance::Observed)
            .collect();
        (markers, observed)
    }

    /// Fits frame `i` of `points` (the baselines and the deformable fit) and, with the
    /// temporal prior, prepares its term ([`crate::fit::temporal`]).
    fn fit_at(&self, points: &[PointTrack], i: usize, temporal: bool) -> Fitting {
        let (markers, observed) = self.markers_at(points, i);
        let paper = rigid_outcome(self.model.rigid(Baseline::Paper, &markers));
        let best_fit = rigid_outcome(self.model.rigid(Baseline::BestFit, &markers));
        let fit = self.model.fit(&markers).map_err(|e| e.to_string());
        let term = match (&fit, temporal) {
            (Ok(f), true) => self.model.temporal_term(f, &markers, &observed).ok(),
            _ => None,
        };
        Fitting {
            visible: markers.iter().filter(|m| m.is_some()).count(),
            markers,
            observed,
            paper,
            best_fit,
            fit,
            term,
        }
    }

    /// Measures a fitted frame `index` (after the temporal prior, when `temporal` is given:
    /// its control points replace the frame's own, and its posterior the frame's).
    fn measure_at(
        &self,
        index: usize,
        f: Fitting,
        temporal: Option<&TemporalFrame>,
        options: &PipelineOptions,
    ) -> WingFrameResult {
        let Fitting {
            markers,
            observed,
            paper,
            best_fit,
            fit,
            visible,
            ..
        } = f;
        let mut fit = match fit {
            Ok(f) => f,
            Err(reason) => {
                return WingFrameResult {
                    fit: FrameFitOutcome::NotFitted { visible, reason },
                    paper,
                    best_fit,
                    metrics: None,
                    metrics_error: None,
                    spread: None,
                };
            }
        };
        if let Some(t) = temporal {
            retarget(&self.model, &mut fit, &t.control, &markers);
        }
        let control = to_arrays(&fit.control);
        let (r, t) = (fit.predicted[self.root], fit.predicted[self.tip]);
        let (metrics, metrics_error) = match self.surface.measure(
            &control,
            [r.x, r.y, r.z],
            [t.x, t.y, t.z],
            &options.stations,
        ) {
            Ok(m) => (Some(m), None),
            Err(e) => (None, Some(e.to_string())),
        };
        let spread = match (&metrics, &self.sampler, self.noise_mm) {
            (Some(_), Some(sampler), Some(sigma)) => sampler.spread(
                &self.model,
                &fit,
                &observed,
                (self.root, self.tip),
                &options.stations,
                sigma,
                &options.uncertainty,
                index,
                temporal,
            ),
            _ => None,
        };
        WingFrameResult {
            fit: FrameFitOutcome::Fitted(deformable(fit)),
            paper,
            best_fit,
            metrics,
            metrics_error,
            spread,
        }
    }

    /// Fits and measures every frame; `progress(i)` is called before frame index `i` (twice
    /// through the frames with the temporal prior: fits, then measurements).
    ///
    /// # Errors
    /// [`PipelineError::Cancelled`].
    pub(super) fn reconstruct(
        &self,
        points: &[PointTrack],
        options: &PipelineOptions,
        progress: &mut dyn FnMut(usize) -> ControlFlow<()>,
    ) -> Result<WingReconstruction, PipelineError> {
        let n = points.first().map_or(0, |p| p.samples.len());
        // The temporal prior needs the trial's noise for its C_p.
        let temporal = options.fit.temporal && self.noise_mm.is_some();
        let (frames, temporal_choice) = if temporal {
            let mut fitted = par_frames(n, &mut |i| progress(i / 2), |i| {
                self.fit_at(points, i, true)
            })?;
            let terms: Vec<_> = fitted.iter_mut().map(|f| f.term.take()).collect();
            let smoothed =
                smooth_in_time(&self.model, &terms, self.noise_mm.expect("checked above"));
            drop(terms);
            let (choice, per_frame) = match smoothed {
                Some((c, p)) => (Some(c), p),
                None => (None, vec![None; n]),
            };
            let mut slots: Vec<Option<Fitting>> = fitted.into_iter().map(Some).collect();
            let slots = std::sync::Mutex::new(&mut slots);
            let frames = par_frames(n, &mut |i| progress((n + i) / 2), |i| {
                let f = slots.lock().expect("no panic while held")[i]
                    .take()
                    .expect("each frame measured once");
                self.measure_at(i, f, per_frame[i].as_ref(), options)
            })?;
            (frames, choice)
        } else {
            let frames = par_frames(n, progress, |i| {
                let f = self.fit_at(points, i, false);
                self.measure_at(i, f, None, options)
            })?;
            (frames, None)
        };
        let stroke = self.stroke(&frames, options);
        let t = &self.input.template;
        Ok(WingReconstruction {
            name: self.input.name.clone(),
            template: t.name.clone(),
            markers: t.markers.iter().map(|m| m.name.clone()).collect(),
            point_index: self.point_index.clone(),
            root_marker: t.root_marker.clone(),
            tip_marker: t.tip_marker.clone(),
            frames,
            stroke,
            lambda: self.model.options().lambda,
            smoothing: self.smoothing.clone(),
            temporal: temporal_choice,
        })
    }

    fn stroke(&self, frames: &[WingFrameResult], options: &PipelineOptions) -> StrokeOutcome {
        // Longest run of consecutive fitted frames.
        let (mut best, mut start) = ((0usize, 0usize), 0usize);
        for (i, f) in frames.iter().enumerate() {
            if f.fit.fitted().is_none() {
                start = i + 1;
            } else if i + 1 - start > best.1 - best.0 {
                best = (start, i + 1);
            }
        }
        if best.1 - best.0 < 3 {
            return StrokeOutcome::NotAnalysed {
                reason: format!(
                    "fewer than 3 consecutive fitted frames (longest run {})",
                    best.1 - best.0
                ),
            };
        }
        let run = &frames[best.0..best.1];
        let ends = |j: usize| -> Vec<[f64; 3]> {
            run.iter()
                .map(|f| f.fit.fitted().expect("run of fitted frames").predicted[j])
                .collect()
        };
        match analyse_stroke(
            &ends(self.root),
            &ends(self.tip),
            &[options.up],
            options.min_stroke_amplitude_deg,
        ) {
            Ok(stroke) => StrokeOutcome::Analysed {
                start: best.0,
                stroke,
            },
            Err(e) => StrokeOutcome::NotAnalysed {
                reason: e.to_string(),
            },
        }
    }
}

/// One frame after fitting, before measuring.
struct Fitting {
    markers: Vec<Option<Vector3<f64>>>,
    observed: Vec<bool>,
    visible: usize,
    paper: RigidOutcome,
    best_fit: RigidOutcome,
    fit: Result<FrameFit, String>,
    /// Its term of the temporal prior (with the prior on and the frame fitted).
    term: Option<FrameTerm>,
}

/// Replaces `fit`'s control points by `control` and recomputes what follows from them: the
/// markers' limit points, residuals and their RMS (weights and alignment stay the frame's).
fn retarget(
    model: &FitModel,
    fit: &mut FrameFit,
    control: &[Vector3<f64>],
    markers: &[Option<Vector3<f64>>],
) {
    fit.control = control.to_vec();
    fit.predicted = model.marker_limits(control);
    fit.residuals_mm = markers
        .iter()
        .zip(&fit.predicted)
        .map(|(m, p)| m.map(|m| (m - p).norm()))
        .collect();
    let r: Vec<f64> = fit.residuals_mm.iter().flatten().copied().collect();
    fit.rms_residual_mm = if r.is_empty() {
        0.0
    } else {
        (r.iter().map(|x| x * x).sum::<f64>() / r.len() as f64).sqrt()
    };
}

/// `work(i)` for every frame index in 0..n on every core, in order: blocks of frames run on
/// scoped threads ([`crate::parallel::map_in_order`]), with `progress` and cancellation
/// checked between blocks.
///
/// # Errors
/// [`PipelineError::Cancelled`].
fn par_frames<T: Send>(
    n: usize,
    progress: &mut dyn FnMut(usize) -> ControlFlow<()>,
    work: impl Fn(usize) -> T + Sync,
) -> Result<Vec<T>, PipelineError> {
    let threads = crate::parallel::threads_for(usize::MAX);
    let block = 2 * threads;
    let mut out = Vec::with_capacity(n);
    for start in (0..n).step_by(block) {
        if progress(start).is_break() {
            return Err(PipelineError::Cancelled);
        }
        let end = (start + block).min(n);
        out.extend(crate::parallel::map_in_order(start..end, threads, &work));
    }
    Ok(out)
}
