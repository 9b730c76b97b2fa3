//! Leave-one-marker-out prediction and the cross-validated choice of λ.
//!
//! For every frame and every visible marker j, the frame is fitted without j and j's
//! predicted limit point `a_jᵀ P₋ⱼ` is compared with the measured m_j. The RMS of those
//! distances is the LOO error; it directly simulates a missing marker (docs/method.md,
//! "Smoothing"). Frames that cannot be fitted without j (too few markers left) are skipped and
//! counted.
//!
//! # The default λ (recorded numbers)
//! From `fit::tests::quality::lambda_default_is_near_the_cv_optimum` (synthetic trial seed 7,
//! 6 frames over one wing-beat, 4 wings, 16 markers each; LOO RMS against the measured held-out
//! marker, pooled over wings):
//!
//! | λ | LOO RMS, 0.7 px clicks triangulated (mm) | LOO RMS, noise-free (mm) |
//! |---|---|---|
//! | 1e-3 | 0.350 | 0.176 |
//! | 1e-2 | 0.315 | 0.174 |
//! | 1e-1 | 0.296 | 0.204 |
//! | 3e-1 | 0.291 | 0.215 |
//! | 1    | 0.289 | 0.218 |
//!
//! (Held-out fits refused as poorly constrained are skipped.) The noisy curve is flat beyond
//! λ ≈ 0.1 (within 2.3 % of the grid's best at λ = 1) while
//! the noise-free one rises with λ, so [`super::DEFAULT_LAMBDA`] = 0.1 is the knee: the least
//! smoothing that is within a few per cent of the CV optimum on realistic data. That is λ at
//! 0.7 px clicks; the pipeline scales it to each trial's own noise ([`super::noise`]).
//!
//! # Units
//! mm.

use nalgebra::Vector3;

use super::{FitError, FitModel, FitOptions};
use crate::template::Template;

/// Leave-one-marker-out errors over a set of frames.
#[derive(Debug, Clone, PartialEq)]
pub struct LooReport {
    /// RMS over all held-out markers, mm.
    pub rms_mm: f64,
    /// Largest single error, mm.
    pub max_mm: f64,
    /// Held-out markers predicted.
    pub count: usize,
    /// Held-out markers whose frame could not be fitted without them.
    pub skipped: usize,
}

/// One λ's cross-validation score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LambdaScore {
    pub lambda: f64,
    /// LOO RMS, mm.
    pub rms_mm: f64,
}

/// Leave-one-marker-out over `frames` (each one entry per template marker). If `truth` is
/// given (same shape, all `Some`), errors are against it instead of the measured marker.
///
/// # Errors
/// Any [`FitModel::fit`] error other than too few, collinear or poorly constraining markers.
pub fn leave_one_out(
    model: &FitModel,
    frames: &[Vec<Option<Vector3<f64>>>],
    truth: Option<&[Vec<Vector3<f64>>]>,
) -> Result<LooReport, FitError> {
    let (mut sum2, mut max, mut count, mut skipped) = (0.0, 0.0f64, 0, 0);
    for (f, markers) in frames.iter().enumerate() {
        let mut held = markers.clone();
        for j in 0..markers.len() {
            let Some(m) = markers[j] else { continue };
            held[j] = None;
            match model.fit(&held) {
                Ok(fit) => {
                    let target = truth.map_or(m, |t| t[f][j]);
                    let e = (fit.predicted[j] - target).norm();
                    sum2 += e * e;
                    max = max.max(e);
                    count += 1;
                }
                Err(
                    FitError::TooFewMarkers { .. }
                    | FitError::Collinear { .. }
                    | FitError::PoorlyConstrained { .. },
                ) => skipped += 1,
                Err(e) => return Err(e),
            }
            held[j] = markers[j];
        }
    }
    Ok(LooReport {
        rms_mm: if count > 0 {
            (sum2 / count as f64).sqrt()
        } else {
            f64::NAN
        },
        max_mm: max,
        count,
        skipped,
    })
}

/// The LOO RMS (against the measured markers) of each λ in `lambdas`, for one template and
/// its frames; the other options come from `base`.
///
/// # Errors
/// As [`FitModel::new`] and [`leave_one_out`].
pub fn cross_validate_lambda(
    template: &Template,
    base: FitOptions,
    frames: &[Vec<Option<Vector3<f64>>>],
    lambdas: &[f64],
) -> Result<Vec<LambdaScore>, FitError> {
    // The stencils and thin-plate matrix are λ-independent: build them once.
    let Some(&first) = lambdas.first() else {
        return Ok(Vec::new());
    };
    let model0 = FitModel::new(
        template,
        FitOptions {
            lambda: first,
            ..base
        },
    )?;
    lambdas
        .iter()
        .map(|&lambda| {
            let model = model0.with_lambda(lambda)?;
            let r = leave_one_out(&model, frames, None)?;
            Ok(LambdaScore {
                lambda,
                rms_mm: r.rms_mm,
            })
        })
        .collect()
}
