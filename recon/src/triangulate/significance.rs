//! Whether a point's outlier camera is an outlier: a χ² test on the drop in the reprojection
//! error when that camera is left out, at the trial's click noise.
//!
//! # Why
//! [`super::triangulate_point`] names the camera whose removal lowers the DLTdv residual most.
//! Some camera always does: with three cameras and 0.5 px of clean noise, 99.9 % of points had
//! one (issue 21 item 6), so the flag said nothing. A camera is an outlier only when leaving it
//! out lowers the error by more than noise would.
//!
//! # Model
//! Clicks carry independent Gaussian noise of σ px per coordinate. With n cameras the squared
//! reprojection error of the least-squares point, S_n = Σ_j |Δ_j|² = r²·(2n − 3) (r the DLTdv
//! residual), is σ²·χ²(2n − 3) to first order (a linearized model with 2n observations and 3
//! unknowns). Leaving camera k out gives S_{n−1} = r_k²·(2n − 5). The drop
//! D = S_n − S_{n−1} has 2 degrees of freedom (camera k's two observations), so under the null
//! hypothesis "camera k is clean", D/σ² ~ χ²(2), whose tail is P(χ²(2) > x) = e^{−x/2}.
//! The candidate is the camera with the largest drop, the largest of n such statistics, so the
//! test is at level α/n (Bonferroni): camera k is flagged when
//!
//! ```text
//! D / σ² > −2 ln(α / n)
//! ```
//!
//! With α = [`DEFAULT_ALPHA`] = 10⁻³ and three cameras the threshold is 16.0: at most 0.1 % of
//! clean points are flagged. A 5 px error in one camera, against 0.5 px of noise, drops S by
//! several px² (the part of the error the other cameras' geometry cannot absorb), far above
//! 16 · 0.25 = 4 px².
//!
//! # Noise
//! σ is the trial's, estimated from its own points by [`estimate_noise_px`]: for each point
//! S_i/σ² ~ χ²(d_i), d_i = 2n_i − 3, so σ̂² = median_i(S_i / m(d_i)), with m(d) the median of
//! χ²(d). The median keeps the estimate where it is when a few percent of the points carry
//! gross errors. m(1) = 0.4549 and m(2) = 2 ln 2 are exact; for d ≥ 3, Wilson and Hilferty's
//! m(d) ≈ d·(1 − 2/(9d))³ is within 0.7 %.
//!
//! # Units
//! px throughout.
//!
//! # References
//! - Hartley & Zisserman (2003), *Multiple View Geometry*, 2nd ed., §4.2.5 and appendix A2
//!   (the χ² distribution of a least-squares residual); docs/method.md, "Triangulation".
//! - Wilson & Hilferty (1931), *The distribution of chi-square*, PNAS 17:684–688.

use super::Triangulation;

/// The family-wise false-alarm rate of the test per point.
pub const DEFAULT_ALPHA: f64 = 1e-3;

/// The test at click noise `sigma_px` and level `alpha`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutlierTest {
    /// Click noise, px per coordinate (> 0).
    pub sigma_px: f64,
    /// The probability that a clean point is flagged.
    pub alpha: f64,
}

impl OutlierTest {
    /// The test at noise `sigma_px` and [`DEFAULT_ALPHA`].
    pub fn at_noise(sigma_px: f64) -> Self {
        Self {
            sigma_px,
            alpha: DEFAULT_ALPHA,
        }
    }

    /// The threshold on D/σ² for a point seen by `n` cameras: −2 ln(α/n).
    pub fn threshold(&self, n: usize) -> f64 {
        -2.0 * (self.alpha / n as f64).ln()
    }

    /// Whether `t`'s outlier camera lowers the reprojection error significantly (module docs).
    /// False when `t` names none, and when the noise is not a positive number.
    pub fn is_significant(&self, t: &Triangulation) -> bool {
        let sigma2 = self.sigma_px * self.sigma_px;
        match drop_px2(t) {
            Some(d) if sigma2 > 0.0 && sigma2.is_finite() => {
                d / sigma2 > self.threshold(t.camera_count)
            }
            _ => false,
        }
    }

    /// Clears `t`'s outlier camera unless it is significant.
    pub fn apply(&self, t: &mut Triangulation) {
        if !self.is_significant(t) {
            t.outlier = None;
        }
    }
}

/// D = S_n − S_{n−1}, px²: how much the squared reprojection error drops when `t`'s outlier
/// camera is left out; `None` when it names none.
pub fn drop_px2(t: &Triangulation) -> Option<f64> {
    let o = t.outlier?;
    let n = t.camera_count as f64;
    let with = t.residual_px.powi(2) * (2.0 * n - 3.0);
    let without = o.residual_without_px.powi(2) * (2.0 * n - 5.0);
    Some(with - without)
}

/// σ̂, px: the click noise of a set of points, from their residuals (module docs); `None`
/// without a point of ≥ 2 cameras and a finite residual, or when every residual is 0.
pub fn estimate_noise_px<'a>(points: impl IntoIterator<Item = &'a Triangulation>) -> Option<f64> {
    let mut ratios: Vec<f64> = points
        .into_iter()
        .filter(|t| t.camera_count >= 2 && t.residual_px.is_finite())
        .map(|t| {
            let d = 2 * t.camera_count - 3;
            t.residual_px.powi(2) * d as f64 / chi2_median(d)
        })
        .collect();
    if ratios.is_empty() {
        return None;
    }
    let s2 = crate::stats::median(&mut ratios);
    (s2 > 0.0).then(|| s2.sqrt())
}

/// The median of χ²(d) (module docs).
fn chi2_median(d: usize) -> f64 {
    match d {
        1 => 0.454_936_423_119_572_8,
        2 => 2.0 * std::f64::consts::LN_2,
        _ => {
            let d = d as f64;
            d * (1.0 - 2.0 / (9.0 * d)).powi(3)
        }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{Vector2, Vector3};
    use rand::{Rng, SeedableRng};
    use rand_distr::{Distribution, Normal};

    use super::super::{Mode, triangulate_point};
    use super::*;
    use crate::camera::Dlt;
    use crate::testutil;

    /// Three cameras (even seeds) or four (odd seeds: a fourth above the others).
    fn cameras(seed: u64) -> Vec<Dlt> {
        let mut cams = testutil::three_cameras();
        if seed % 2 == 1 {
            cams.push(testutil::look_at(2.4, 1.1, 0.3, 7600.0, 1400.0));
        }
        cams.iter().map(|c| c.dlt()).collect()
    }

    /// Random points in the cameras' common view, clicked with noise σ and, on a share
    /// `gross` of them, a `error_px` error in one random camera: (triangulations, which
    /// point has which bad camera).
    fn trial(
        seed: u64,
        count: usize,
        sigma: f64,
        gross: f64,
        error_px: f64,
    ) -> (Vec<Triangulation>, Vec<Option<usize>>) {
        let dlts = cameras(seed);
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let noise = Normal::new(0.0, sigma).unwrap();
        let (mut out, mut bad) = (Vec::new(), Vec::new());
        while out.len() < count {
            // A point in the cameras' common view, the cube [−75, 75]³ mm.
            let x = Vector3::from_fn(|_, _| rng.random_range(-75.0..75.0));
            let wrong = (rng.random::<f64>() < gross).then(|| rng.random_range(0..dlts.len()));
            let views: Vec<Option<Vector2<f64>>> = dlts
                .iter()
                .enumerate()
                .map(|(j, d)| {
                    let mut uv = d.project(&x)?;
                    uv += Vector2::new(noise.sample(&mut rng), noise.sample(&mut rng));
                    if wrong == Some(j) {
                        let angle = rng.random::<f64>() * std::f64::consts::TAU;
                        uv += error_px * Vector2::new(angle.cos(), angle.sin());
                    }
                    Some(uv)
                })
                .collect();
            if let Ok(t) = triangulate_point(&dlts, &views, Mode::Optimal) {
                out.push(t);
                bad.push(wrong);
            }
        }
        (out, bad)
    }

    /// The noise estimate recovers σ within a few percent, with and without 5 % gross errors.
    #[test]
    fn noise_is_estimated_from_the_points() {
        for (seed, sigma, gross) in [(1, 0.5, 0.0), (2, 0.3, 0.05), (3, 1.2, 0.05)] {
            let (ts, _) = trial(seed, 4000, sigma, gross, 5.0);
            let s = estimate_noise_px(&ts).unwrap();
            assert!((s / sigma - 1.0).abs() < 0.08, "σ {sigma}: estimated {s}");
        }
    }

    /// Clean points: at most 1 % flagged (the test's level is 0.1 %). One camera 5 px off on
    /// 5 % of the points: ≥ 90 % of those flagged, ≥ 75 % with the right camera; ≤ 1 % of the
    /// clean ones flagged. Three and four cameras, two noise levels.
    #[test]
    fn flags_only_real_outliers() {
        for (seed, sigma) in [(4, 0.5), (5, 0.3), (6, 0.3), (7, 0.5)] {
            let (mut clean, _) = trial(seed, 10_000, sigma, 0.0, 0.0);
            let raw = clean.iter().filter(|t| t.outlier.is_some()).count();
            let test = OutlierTest::at_noise(estimate_noise_px(&clean).unwrap());
            clean.iter_mut().for_each(|t| test.apply(t));
            let flagged = clean.iter().filter(|t| t.outlier.is_some()).count();
            assert!(
                flagged as f64 <= 0.01 * clean.len() as f64,
                "clean, σ {sigma}: {flagged} of {} flagged ({raw} candidates)",
                clean.len()
            );

            let (mut dirty, bad) = trial(seed + 10, 10_000, sigma, 0.05, 5.0);
            let test = OutlierTest::at_noise(estimate_noise_px(&dirty).unwrap());
            dirty.iter_mut().for_each(|t| test.apply(t));
            let injected = bad.iter().filter(|b| b.is_some()).count();
            let flagged = dirty
                .iter()
                .zip(&bad)
                .filter(|(t, b)| b.is_some() && t.outlier.is_some())
                .count();
            let right = dirty
                .iter()
                .zip(&bad)
                .filter(|(t, b)| b.is_some() && t.outlier.map(|o| o.camera) == **b)
                .count();
            eprintln!(
                "{} cameras, σ {sigma}: {flagged} of {injected} bad points flagged, {right} with \
                 the bad camera",
                cameras(seed + 10).len()
            );
            assert!(
                flagged as f64 >= 0.9 * injected as f64,
                "σ {sigma}: {flagged} of {injected} flagged"
            );
            // Which camera is wrong is not always identifiable with three: an error along the
            // direction the other two cannot check moves the point instead (85 % named right
            // at 0.5 px, seed 14).
            assert!(
                right as f64 >= 0.75 * injected as f64,
                "σ {sigma}: {right} of {injected} with the right camera"
            );
            let false_alarms = dirty
                .iter()
                .zip(&bad)
                .filter(|(t, b)| b.is_none() && t.outlier.is_some())
                .count();
            assert!(
                false_alarms as f64 <= 0.01 * dirty.len() as f64,
                "{false_alarms}"
            );
        }
    }

    /// The threshold is −2 ln(α/n); no candidate or no noise is never significant.
    #[test]
    fn threshold_and_degenerate_cases() {
        let test = OutlierTest::at_noise(0.5);
        assert!(
            (test.threshold(3) - 16.0).abs() < 0.05,
            "{}",
            test.threshold(3)
        );
        let (ts, _) = trial(6, 50, 0.5, 0.0, 0.0);
        let none = ts.iter().find(|t| t.outlier.is_none());
        if let Some(t) = none {
            assert!(!test.is_significant(t));
        }
        let with = ts.iter().find(|t| t.outlier.is_some()).unwrap();
        assert!(!OutlierTest::at_noise(0.0).is_significant(with));
        assert!(!OutlierTest::at_noise(f64::NAN).is_significant(with));
        assert!(
            drop_px2(with).unwrap() >= -1e-9,
            "leaving a camera out never raises S"
        );
    }
}
