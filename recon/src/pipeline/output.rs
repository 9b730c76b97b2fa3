//! The result of one run, [`Reconstruction`] (serde, JSON schema [`SCHEMA`]), and its tables.
//!
//! # Tables (CSV, numbers in Rust's shortest round-trip form of their stored precision,
//! [`super::stored`]: f32 for the per-frame numbers, f64 for the stroke; missing values empty)
//! - [`Reconstruction::metrics_csv`]: the metrics table (docs/method.md, "File formats")
//!   (`wing,frame,direction,cut,twist_deg,camber_ratio,camber_position,length_mm,camber_mm`,
//!   [`crate::measure::METRICS_HEADER`]), one row per wing, measured frame, direction and cut.
//! - [`Reconstruction::stroke_csv`]: `wing,frame,wingbeat,t_over_T,half_stroke,flap_deg`, one
//!   row per wing and analysed frame.
//! - [`Reconstruction::planes_csv`]: Ω per wing and measured frame ([`PLANES_HEADER`]):
//!   centroid X₀ (mm), dorsal normal n, in-plane axes e₁ (root → tip) and e₂, the eigenvalues
//!   λ₁ ≥ λ₂ ≥ λ₃ of M/A (mm²), flatness λ₃/λ₂ and area (mm²).
//! - [`Reconstruction::markers_csv`]: every point's track ([`MARKERS_HEADER`]), one row per
//!   point and frame: position (mm, empty when missing), provenance (`observed`,
//!   `interpolated`, `missing`), DLTdv residual (px, observed samples only), the number of
//!   cameras that clicked it, with ≥ 3 cameras the 0-based camera whose removal lowers the
//!   residual most, and for interpolated samples how the gap was bridged (`wing-frame`: in
//!   the wing's own frame, [`super::wingfill`]; `world`: the world-coordinate spline).
//!
//! Frame numbers are 1-based: frame = index + `first_frame`.

use super::PipelineOptions;
use super::markers::PointTrack;
use super::wing::{StrokeOutcome, WingReconstruction};
use crate::fit::noise::NoiseEstimate;
use crate::gapfill::{Provenance, interpolated_fraction};
use crate::measure::{MetricsRow, metrics_csv, num32, stroke_csv};

/// The schema string of [`Reconstruction`]'s JSON.
pub const SCHEMA: &str = "nodus-reconstruction/1";

/// The planes CSV header (module docs).
pub const PLANES_HEADER: [&str; 19] = [
    "wing",
    "frame",
    "centroid_x_mm",
    "centroid_y_mm",
    "centroid_z_mm",
    "normal_x",
    "normal_y",
    "normal_z",
    "e1_x",
    "e1_y",
    "e1_z",
    "e2_x",
    "e2_y",
    "e2_z",
    "lambda1_mm2",
    "lambda2_mm2",
    "lambda3_mm2",
    "flatness",
    "area_mm2",
];

/// The markers CSV header (module docs).
pub const MARKERS_HEADER: [&str; 10] = [
    "point",
    "frame",
    "x_mm",
    "y_mm",
    "z_mm",
    "provenance",
    "residual_px",
    "cameras",
    "outlier_camera",
    "interpolated_in",
];

/// One operator's reconstruction of a trial.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Reconstruction {
    /// [`SCHEMA`].
    pub schema: String,
    pub options: PipelineOptions,
    /// The frame number of index 0 (1: DLTdv's first row).
    pub first_frame: usize,
    /// Number of frames.
    pub frames: usize,
    /// Every point of the digitization, in its column order.
    pub points: Vec<PointTrack>,
    /// interpolated / (observed + interpolated) over every point and frame (paper: 4.8 %).
    pub interpolated_fraction: f64,
    /// What the fit was run with, beyond `options`.
    #[serde(default)]
    pub fitted: Fitted,
    pub wings: Vec<WingReconstruction>,
}

/// The settings the fit derived from the trial itself.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Fitted {
    /// The marker noise estimated from the triangulation residuals
    /// ([`crate::fit::noise::estimate`]); `None` without observed samples.
    pub noise: Option<NoiseEstimate>,
    /// The thin-plate λ of the trial's λ rule ([`super::FitSettings::effective_options`]):
    /// every frame's λ under the rules `noise-scaled` and `fixed`; under `reml` and `gcv` the
    /// starting point of each wing's choice, whose result is [`WingReconstruction::lambda`]
    /// ([`Reconstruction::wing_lambda`]). 0 in reconstructions stored before it was recorded,
    /// which were fitted with `options.fit.lambda`.
    pub lambda: f64,
    /// Huber's k every frame was fitted with, mm
    /// ([`super::FitSettings::effective_options`]); 0 in reconstructions stored before it
    /// was recorded, which were fitted with `options.fit.huber_k_mm`.
    #[serde(default)]
    pub huber_k_mm: f64,
}

impl Reconstruction {
    pub(super) fn new(
        options: PipelineOptions,
        fitted: Fitted,
        frames: usize,
        points: Vec<PointTrack>,
        wings: Vec<WingReconstruction>,
    ) -> Self {
        let prov: Vec<Provenance> = points
            .iter()
            .flat_map(|p| p.samples.iter().map(|s| s.provenance))
            .collect();
        Self {
            schema: SCHEMA.to_owned(),
            options,
            first_frame: 1,
            frames,
            interpolated_fraction: interpolated_fraction(&prov),
            fitted,
            points,
            wings,
        }
    }

    /// The fit options every frame was fitted with: `options.fit` with the effective λ and k.
    pub fn fit_options(&self) -> crate::fit::FitOptions {
        let configured = self.options.fit.to_fit_options();
        let or = |derived: f64, configured: f64| if derived > 0.0 { derived } else { configured };
        crate::fit::FitOptions {
            lambda: or(self.fitted.lambda, configured.lambda),
            huber_k_mm: or(self.fitted.huber_k_mm, configured.huber_k_mm),
            ..configured
        }
    }

    /// The λ wing `w` was fitted with ([`WingReconstruction::lambda`], or the trial-wide
    /// [`Fitted::lambda`] for reconstructions stored before λ was chosen per wing).
    pub fn wing_lambda(&self, w: &WingReconstruction) -> f64 {
        if w.lambda > 0.0 {
            w.lambda
        } else {
            self.fit_options().lambda
        }
    }

    /// One line saying how wing `w`'s λ was set, for reports: the value and rule, and for a
    /// criterion the frames pooled, the effective parameters, the residual noise and the
    /// leave-one-marker-out RMS.
    pub fn lambda_line(&self, w: &WingReconstruction) -> String {
        let lambda = self.wing_lambda(w);
        match &w.smoothing {
            Some(s) => format!(
                "{}: thin-plate λ = {lambda:.3e} by {} over {} frames ({} observations; {:.1} effective parameters per frame and coordinate; residual σ̂ {:.4} mm; leave-one-marker-out RMS {:.4} mm)",
                w.name,
                match s.criterion {
                    crate::fit::Criterion::Reml => "REML",
                    crate::fit::Criterion::Gcv => "GCV",
                    crate::fit::Criterion::Cp => "C_p",
                },
                s.frames,
                s.observations,
                s.edf,
                s.residual_sigma_mm,
                s.loo_rms_mm
            ),
            None => format!(
                "{}: thin-plate λ = {lambda:.3e} (rule {})",
                w.name,
                match self.options.fit.lambda_rule {
                    crate::fit::LambdaRule::Fixed => "fixed",
                    crate::fit::LambdaRule::NoiseScaled => "noise-scaled",
                    _ => "reml/gcv, but no frame could be fitted",
                }
            ),
        }
    }

    /// The wing named `name`.
    pub fn wing(&self, name: &str) -> Option<&WingReconstruction> {
        self.wings.iter().find(|w| w.name == name)
    }

    /// The metrics table (module docs; docs/method.md, "File formats").
    pub fn metrics_csv(&self) -> String {
        metrics_csv(self.wings.iter().flat_map(|w| {
            w.frames.iter().enumerate().filter_map(|(i, f)| {
                f.metrics.as_ref().map(|metrics| MetricsRow {
                    wing: &w.name,
                    frame: i + self.first_frame,
                    metrics,
                    spread: f.spread.as_ref(),
                })
            })
        }))
    }

    /// The per-frame stroke table of every analysed wing (module docs).
    pub fn stroke_csv(&self) -> String {
        let mut out = String::new();
        for w in &self.wings {
            if let StrokeOutcome::Analysed { start, stroke } = &w.stroke {
                let t = stroke_csv(&w.name, start + self.first_frame, stroke);
                // Keep one header.
                let body = if out.is_empty() {
                    t.as_str()
                } else {
                    t.split_once('\n').map_or("", |(_, b)| b)
                };
                out.push_str(body);
            }
        }
        if out.is_empty() {
            let empty = crate::measure::Stroke {
                frames: Vec::new(),
                reversals: Vec::new(),
            };
            out = stroke_csv("", self.first_frame, &empty);
        }
        out
    }

    /// Ω per wing and measured frame (module docs).
    pub fn planes_csv(&self) -> String {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record(PLANES_HEADER).expect("in memory");
        for wing in &self.wings {
            for (i, f) in wing.frames.iter().enumerate() {
                let Some(m) = &f.metrics else { continue };
                let p = &m.plane;
                let mut rec = vec![wing.name.clone(), (i + self.first_frame).to_string()];
                let nums = p
                    .centroid
                    .iter()
                    .chain(&p.normal)
                    .chain(&p.axes[0])
                    .chain(&p.axes[1])
                    .chain(&p.eigenvalues)
                    .copied()
                    .chain([p.flatness(), p.area_mm2]);
                rec.extend(nums.map(|x| num32(Some(x))));
                w.write_record(&rec).expect("in memory");
            }
        }
        String::from_utf8(w.into_inner().expect("in memory")).expect("UTF-8")
    }

    /// Every point's triangulated track (module docs): one row per point (column order) and
    /// frame (ascending).
    pub fn markers_csv(&self) -> String {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record(MARKERS_HEADER).expect("in memory");
        for p in &self.points {
            for (i, s) in p.samples.iter().enumerate() {
                let xyz = s.xyz_mm.map(|v| v.map(|c| num32(Some(c))));
                let [x, y, z] = xyz.unwrap_or_default();
                let provenance = match s.provenance {
                    Provenance::Observed => "observed",
                    Provenance::Interpolated => "interpolated",
                    Provenance::Missing => "missing",
                };
                w.write_record([
                    p.name.clone(),
                    (i + self.first_frame).to_string(),
                    x,
                    y,
                    z,
                    provenance.to_owned(),
                    num32(s.residual_px),
                    s.cameras.to_string(),
                    s.outlier_camera.map_or(String::new(), |c| c.to_string()),
                    match (s.provenance, s.wing_frame) {
                        (Provenance::Interpolated, true) => "wing-frame",
                        (Provenance::Interpolated, false) => "world",
                        _ => "",
                    }
                    .to_owned(),
                ])
                .expect("in memory");
            }
        }
        String::from_utf8(w.into_inner().expect("in memory")).expect("UTF-8")
    }
}
