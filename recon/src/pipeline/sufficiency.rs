//! Whether a reconstruction fitted enough of its wing-frames to be reported and pooled
//! (docs/method.md, "Fit": a reconstruction that fits too few wing-frames is flagged
//! `insufficient` and never pooled into an aggregate).
//!
//! # Rule
//! For each wing, the **eligible** frames are those where the wing has at least
//! [`Criteria::min_markers`] template markers with a position (observed or gap-filled): the
//! frames a fit could be asked to explain. With E eligible frames of which F were fitted,
//! the wing is sufficient when
//!
//! ```text
//! F ≥ 1  and  F ≥ min_fitted_fraction · E      (E ≥ 1)
//! ```
//!
//! A wing with no eligible frame is insufficient (there is nothing to report). The
//! reconstruction is [`Verdict::NothingFitted`] when no wing has a fitted frame at all,
//! [`Verdict::Insufficient`] when any wing is insufficient, and [`Verdict::Sufficient`]
//! otherwise. Frames fitted without converging count as fitted (the fit reports them).
//!
//! # Warnings
//! The trial's click noise σ̂_px ([`crate::fit::noise::NoiseEstimate::click_px`]) above
//! [`Criteria::max_click_noise_px`] is a warning, not a verdict: the surfaces may still be
//! usable, but clicks that scatter by more than 3 px (DLTdv residuals of well-calibrated rigs
//! are ≈ 1 px) point at a calibration or digitizing problem. No noise estimate at all (no
//! point clicked in ≥ 2 cameras with a defined gain) is a warning too.
//!
//! # Defaults
//! - [`DEFAULT_MIN_FITTED_FRACTION`] = 0.5 (issue 18, item 5): half of the frames a wing
//!   could be fitted in.
//! - [`DEFAULT_MIN_MARKERS`] = [`crate::fit::DEFAULT_MIN_MARKERS`] = 4: the fit's own
//!   default threshold, so that with default fit settings a frame is eligible exactly when
//!   the fit would try it.
//! - [`DEFAULT_MAX_CLICK_NOISE_PX`] = 3 px.
//!
//! # Units
//! Fractions in [0, 1]; click noise in px.

use super::Reconstruction;

/// Default smallest share of a wing's eligible frames that must be fitted (module docs).
pub const DEFAULT_MIN_FITTED_FRACTION: f64 = 0.5;
/// Default marker count that makes a frame eligible (module docs).
pub const DEFAULT_MIN_MARKERS: usize = crate::fit::DEFAULT_MIN_MARKERS;
/// Default click noise above which the result carries a warning, px (module docs).
pub const DEFAULT_MAX_CLICK_NOISE_PX: f64 = 3.0;

/// What makes a reconstruction sufficient (serde; every field has a default).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Criteria {
    /// Smallest fitted share of each wing's eligible frames, in [0, 1].
    pub min_fitted_fraction: f64,
    /// A frame is eligible when the wing has at least this many markers with a position (≥ 1).
    pub min_markers: usize,
    /// Click noise σ̂ above this is a warning, px (> 0).
    pub max_click_noise_px: f64,
}

impl Default for Criteria {
    fn default() -> Self {
        Self {
            min_fitted_fraction: DEFAULT_MIN_FITTED_FRACTION,
            min_markers: DEFAULT_MIN_MARKERS,
            max_click_noise_px: DEFAULT_MAX_CLICK_NOISE_PX,
        }
    }
}

/// An out-of-range criterion: its field name and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct CriteriaError {
    pub field: &'static str,
    pub reason: &'static str,
}

impl Criteria {
    /// Checks the ranges given in the field docs.
    ///
    /// # Errors
    /// [`CriteriaError`] naming the first out-of-range field.
    pub fn validate(&self) -> Result<(), CriteriaError> {
        let bad = |field, reason| Err(CriteriaError { field, reason });
        if !(0.0..=1.0).contains(&self.min_fitted_fraction) {
            return bad("min_fitted_fraction", "must be a fraction in [0, 1]");
        }
        if self.min_markers == 0 {
            return bad("min_markers", "must be at least 1");
        }
        if !(self.max_click_noise_px > 0.0 && self.max_click_noise_px.is_finite()) {
            return bad("max_click_noise_px", "must be a finite number > 0");
        }
        Ok(())
    }
}

/// The verdict on a whole reconstruction (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    Sufficient,
    /// At least one wing fitted too few of its eligible frames.
    Insufficient,
    /// No wing has a single fitted frame.
    NothingFitted,
}

/// One wing's counts.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WingCounts {
    pub name: String,
    /// Frames of the reconstruction.
    pub frames: usize,
    /// Frames where the wing has ≥ `min_markers` markers with a position.
    pub eligible_frames: usize,
    /// Frames with a deformable fit (eligible or not).
    pub fitted_frames: usize,
    /// Eligible frames with a deformable fit.
    pub fitted_eligible_frames: usize,
    /// `fitted_eligible_frames / eligible_frames`; `None` without eligible frames.
    pub fitted_fraction: Option<f64>,
    pub sufficient: bool,
}

/// The assessment of one reconstruction.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Assessment {
    pub verdict: Verdict,
    pub criteria: Criteria,
    /// One per wing, in the reconstruction's order.
    pub wings: Vec<WingCounts>,
    /// σ̂_px, the trial's click noise; `None` without an estimate.
    pub click_noise_px: Option<f64>,
    /// Why the verdict is not [`Verdict::Sufficient`] (one sentence per wing at fault).
    pub reasons: Vec<String>,
    /// Things a reader should know that do not change the verdict.
    pub warnings: Vec<String>,
}

impl Assessment {
    /// One paragraph: the verdict's reasons, the per-wing counts and the click noise, for a
    /// job's error or a log.
    pub fn explain(&self) -> String {
        let counts: Vec<String> = self
            .wings
            .iter()
            .map(|w| {
                format!(
                    "{}: {} of {} frames with ≥ {} markers fitted",
                    w.name, w.fitted_eligible_frames, w.eligible_frames, self.criteria.min_markers
                )
            })
            .collect();
        let noise = match self.click_noise_px {
            Some(px) => format!("click noise σ̂ = {px:.2} px"),
            None => "no click noise estimate".to_owned(),
        };
        format!(
            "{} ({}; {noise})",
            self.reasons.join("; "),
            counts.join(", ")
        )
    }
}

/// Assesses `rec` against `criteria` (module docs).
pub fn assess(rec: &Reconstruction, criteria: &Criteria) -> Assessment {
    let mut reasons = Vec::new();
    let wings: Vec<WingCounts> = rec
        .wings
        .iter()
        .map(|w| {
            let (mut eligible, mut fitted, mut fitted_eligible) = (0, 0, 0);
            for f in &w.frames {
                let (visible, is_fitted) = match &f.fit {
                    super::FrameFitOutcome::Fitted(d) => (d.visible, true),
                    super::FrameFitOutcome::NotFitted { visible, .. } => (*visible, false),
                };
                let is_eligible = visible >= criteria.min_markers;
                eligible += usize::from(is_eligible);
                fitted += usize::from(is_fitted);
                fitted_eligible += usize::from(is_eligible && is_fitted);
            }
            let fraction = (eligible > 0).then(|| fitted_eligible as f64 / eligible as f64);
            let sufficient = match fraction {
                Some(x) => fitted_eligible >= 1 && x >= criteria.min_fitted_fraction,
                None => false,
            };
            if !sufficient {
                reasons.push(match fraction {
                    None => format!(
                        "wing {}: no frame has ≥ {} markers",
                        w.name, criteria.min_markers
                    ),
                    Some(_) if fitted_eligible == 0 => format!(
                        "wing {}: none of its {eligible} frames with ≥ {} markers was fitted",
                        w.name, criteria.min_markers
                    ),
                    Some(x) => format!(
                        "wing {}: {fitted_eligible} of {eligible} frames with ≥ {} markers \
                         fitted ({:.0} %), fewer than {:.0} %",
                        w.name,
                        criteria.min_markers,
                        100.0 * x,
                        100.0 * criteria.min_fitted_fraction
                    ),
                });
            }
            WingCounts {
                name: w.name.clone(),
                frames: w.frames.len(),
                eligible_frames: eligible,
                fitted_frames: fitted,
                fitted_eligible_frames: fitted_eligible,
                fitted_fraction: fraction,
                sufficient,
            }
        })
        .collect();
    let verdict = if wings.iter().all(|w| w.fitted_frames == 0) {
        if reasons.is_empty() {
            reasons.push("no wing has a fitted frame".to_owned());
        }
        Verdict::NothingFitted
    } else if wings.iter().any(|w| !w.sufficient) {
        Verdict::Insufficient
    } else {
        Verdict::Sufficient
    };
    let click_noise_px = rec.fitted.noise.map(|n| n.click_px);
    let mut warnings = Vec::new();
    match click_noise_px {
        Some(px) if px > criteria.max_click_noise_px => warnings.push(format!(
            "click noise σ̂ = {px:.2} px is above {} px: check the calibration and the clicks",
            criteria.max_click_noise_px
        )),
        Some(_) => {}
        None => warnings.push(
            "no click noise estimate (no point was clicked in two or more cameras)".to_owned(),
        ),
    }
    Assessment {
        verdict,
        criteria: *criteria,
        wings,
        click_noise_px,
        reasons,
        warnings,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::noise::NoiseEstimate;
    use crate::pipeline::{
        DeformableFit, Fitted, FrameFitOutcome, PipelineOptions, RigidOutcome, StrokeOutcome,
        WingFrameResult, WingReconstruction,
    };

    fn fitted(visible: usize) -> FrameFitOutcome {
        FrameFitOutcome::Fitted(DeformableFit {
            control: vec![],
            predicted: vec![],
            residuals_mm: vec![],
            weights: vec![],
            rms_residual_mm: 0.0,
            visible,
            iterations: 1,
            converged: true,
        })
    }

    fn not_fitted(visible: usize) -> FrameFitOutcome {
        FrameFitOutcome::NotFitted {
            visible,
            reason: "test".into(),
        }
    }

    fn wing(name: &str, fits: Vec<FrameFitOutcome>) -> WingReconstruction {
        let none = || RigidOutcome::NotFitted {
            reason: "test".into(),
        };
        WingReconstruction {
            name: name.into(),
            template: name.into(),
            markers: vec![],
            point_index: vec![],
            root_marker: "pt1".into(),
            tip_marker: "pt2".into(),
            frames: fits
                .into_iter()
                .map(|fit| WingFrameResult {
                    fit,
                    paper: none(),
                    best_fit: none(),
                    metrics: None,
                    metrics_error: None,
                    spread: None,
                })
                .collect(),
            stroke: StrokeOutcome::NotAnalysed {
                reason: "test".into(),
            },
            lambda: 0.1,
            smoothing: None,
            temporal: None,
        }
    }

    fn rec(click_px: Option<f64>, wings: Vec<WingReconstruction>) -> Reconstruction {
        Reconstruction {
            schema: crate::pipeline::SCHEMA.into(),
            options: PipelineOptions::default(),
            first_frame: 1,
            frames: wings.first().map_or(0, |w| w.frames.len()),
            points: vec![],
            interpolated_fraction: 0.0,
            fitted: Fitted {
                noise: click_px.map(|click_px| NoiseEstimate {
                    click_px,
                    gain_mm_per_px: 0.2,
                    marker_mm: 0.2 * click_px,
                    samples: 10,
                }),
                lambda: 0.1,
                huber_k_mm: 0.25,
            },
            wings,
        }
    }

    /// Half the eligible frames fitted is enough; frames with too few markers do not count
    /// against the wing.
    #[test]
    fn half_of_the_eligible_frames_is_sufficient() {
        let r = rec(
            Some(0.7),
            vec![wing(
                "fw",
                vec![
                    fitted(6),
                    not_fitted(5),
                    fitted(4),
                    not_fitted(6),
                    not_fitted(2),
                ],
            )],
        );
        let a = assess(&r, &Criteria::default());
        assert_eq!(a.verdict, Verdict::Sufficient, "{a:?}");
        // 2 of 4 eligible is 50 %: the fraction must reach it, and 2/4 = 0.5 does.
        let w = &a.wings[0];
        assert_eq!((w.eligible_frames, w.fitted_eligible_frames), (4, 2));
        assert_eq!(w.fitted_fraction, Some(0.5));
        assert!(w.sufficient);
        assert_eq!(a.reasons, Vec::<String>::new());
        let strict = Criteria {
            min_fitted_fraction: 0.75,
            ..Criteria::default()
        };
        assert_eq!(assess(&r, &strict).verdict, Verdict::Insufficient);
    }

    /// One wing below the fraction makes the whole reconstruction insufficient, and the
    /// reason names it with its counts.
    #[test]
    fn one_poor_wing_is_insufficient() {
        let r = rec(
            Some(0.7),
            vec![
                wing("fw", vec![fitted(6), fitted(6), fitted(6)]),
                wing("hw", vec![fitted(6), not_fitted(6), not_fitted(6)]),
            ],
        );
        let a = assess(&r, &Criteria::default());
        assert_eq!(a.verdict, Verdict::Insufficient);
        assert!(a.wings[0].sufficient && !a.wings[1].sufficient);
        assert_eq!(a.reasons.len(), 1);
        assert!(a.reasons[0].contains("wing hw: 1 of 3"), "{:?}", a.reasons);
        assert!(a.explain().contains("fw: 3 of 3"), "{}", a.explain());
        assert!(a.warnings.is_empty(), "{:?}", a.warnings);
    }

    /// No fitted frame anywhere is its own verdict; a wing without eligible frames is
    /// insufficient.
    #[test]
    fn nothing_fitted_and_nothing_eligible() {
        let r = rec(
            Some(0.7),
            vec![wing("fw", vec![not_fitted(6), not_fitted(3)])],
        );
        let a = assess(&r, &Criteria::default());
        assert_eq!(a.verdict, Verdict::NothingFitted);
        assert!(
            a.reasons[0].contains("none of its 1 frames"),
            "{:?}",
            a.reasons
        );
        let r = rec(
            Some(0.7),
            vec![wing("fw", vec![fitted(6)]), wing("hw", vec![not_fitted(2)])],
        );
        let a = assess(&r, &Criteria::default());
        assert_eq!(a.verdict, Verdict::Insufficient);
        assert_eq!(a.wings[1].fitted_fraction, None);
        assert!(
            a.reasons[0].contains("no frame has ≥ 4 markers"),
            "{:?}",
            a.reasons
        );
    }

    /// Click noise above the threshold warns without changing the verdict; a missing estimate
    /// warns too.
    #[test]
    fn noisy_clicks_warn() {
        let wings = || vec![wing("fw", vec![fitted(6)])];
        let a = assess(&rec(Some(3.5), wings()), &Criteria::default());
        assert_eq!(a.verdict, Verdict::Sufficient);
        assert_eq!(a.click_noise_px, Some(3.5));
        assert!(
            a.warnings[0].contains("3.50 px is above 3 px"),
            "{:?}",
            a.warnings
        );
        assert!(
            assess(&rec(Some(2.9), wings()), &Criteria::default())
                .warnings
                .is_empty()
        );
        assert_eq!(
            assess(&rec(None, wings()), &Criteria::default())
                .warnings
                .len(),
            1
        );
    }

    #[test]
    fn criteria_validate_and_parse() {
        assert!(Criteria::default().validate().is_ok());
        let c: Criteria = serde_json::from_str(r#"{"min_fitted_fraction": 0.8}"#).unwrap();
        assert_eq!(c.min_fitted_fraction, 0.8);
        assert_eq!(c.min_markers, DEFAULT_MIN_MARKERS);
        let bad = Criteria {
            min_fitted_fraction: 1.5,
            ..Criteria::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "min_fitted_fraction");
        let bad = Criteria {
            max_click_noise_px: 0.0,
            ..Criteria::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "max_click_noise_px");
        assert!(serde_json::from_str::<Criteria>(r#"{"min_fraction": 0.8}"#).is_err());
    }
}
