//! Simulated human digitization: click noise, per-operator bias and gross errors.
//!
//! # Model (docs/method.md, "Synthetic trials"; an assumption)
//! For operator k, camera c and a marker visible in that view:
//!
//! ```text
//! click = true projection + b_k,c + e,   e ~ N(0, σ² I),   b_k,c ~ N(0, σ_b² I) (fixed per trial)
//! ```
//!
//! with σ = 0.7 px and σ_b = 0.3 px by default. With probability p_gross (default 1.5 %) a click
//! is a gross error instead: half of them are off by 3–10 px in a uniformly random direction,
//! half land on the nearest other visible marker of the same wing in that image (a swap; if
//! there is none, an offset). Hidden markers (edge-on, occluded, outside the image) get no
//! click (NaN in the DLTdv file). Coordinates are px in the DLTdv 8 convention (1-based).

use nalgebra::Vector2;
use rand::Rng;
use rand_distr::{Distribution, Normal};

/// The noise model's parameters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ClickModel {
    pub sigma_px: f64,
    pub bias_sigma_px: f64,
    pub gross_rate: f64,
}

/// What kind of gross error a click is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum GrossError {
    /// Off by 3–10 px.
    Offset,
    /// On the nearest other marker.
    Swap,
}

/// One click: where it landed and whether it is a gross error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Click {
    /// px, DLTdv 8 convention.
    pub uv: Vector2<f64>,
    pub gross: Option<GrossError>,
}

/// One operator's digitization of one wing: `clicks[(frame·markers + marker)·cameras + camera]`.
#[derive(Debug, Clone, PartialEq)]
pub struct WingDigitization {
    pub frames: usize,
    pub markers: usize,
    pub cameras: usize,
    pub clicks: Vec<Option<Click>>,
}

impl WingDigitization {
    pub fn get(&self, frame: usize, marker: usize, camera: usize) -> Option<&Click> {
        self.clicks[(frame * self.markers + marker) * self.cameras + camera].as_ref()
    }
}

/// One operator's work: a bias per camera and a digitization per wing.
#[derive(Debug, Clone, PartialEq)]
pub struct OperatorDigitization {
    /// `op1`, `op2`, …
    pub name: String,
    /// b_k,c per camera, px.
    pub bias_px: Vec<Vector2<f64>>,
    pub wings: Vec<WingDigitization>,
}

/// The true projections an operator clicks at: `truth[(frame·markers + marker)·cameras +
/// camera]`, `None` where hidden.
pub struct WingTruth2d<'a> {
    pub frames: usize,
    pub markers: usize,
    pub cameras: usize,
    pub uv: &'a [Option<Vector2<f64>>],
}

/// Simulates one operator over all wings.
pub fn digitize(
    name: String,
    model: &ClickModel,
    cameras: usize,
    wings: &[WingTruth2d<'_>],
    rng: &mut impl Rng,
) -> OperatorDigitization {
    let bias = Normal::new(0.0, model.bias_sigma_px.max(0.0)).expect("finite sigma");
    let noise = Normal::new(0.0, model.sigma_px.max(0.0)).expect("finite sigma");
    let bias_px: Vec<Vector2<f64>> = (0..cameras)
        .map(|_| Vector2::new(bias.sample(rng), bias.sample(rng)))
        .collect();
    let wings = wings
        .iter()
        .map(|w| {
            let mut clicks = Vec::with_capacity(w.uv.len());
            for f in 0..w.frames {
                for m in 0..w.markers {
                    for (c, bias_c) in bias_px.iter().enumerate().take(w.cameras) {
                        let idx = (f * w.markers + m) * w.cameras + c;
                        let Some(truth) = w.uv[idx] else {
                            clicks.push(None);
                            continue;
                        };
                        // Draw every random number in a fixed order, whatever the branch, so
                        // that one option does not shift the others' streams.
                        let e = Vector2::new(noise.sample(rng), noise.sample(rng));
                        let u: f64 = rng.random();
                        let kind: f64 = rng.random();
                        let mag = rng.random_range(3.0..10.0);
                        let ang = rng.random_range(0.0..std::f64::consts::TAU);
                        let offset = mag * Vector2::new(ang.cos(), ang.sin());
                        let base = truth + bias_c + e;
                        let click = if u >= model.gross_rate {
                            Click {
                                uv: base,
                                gross: None,
                            }
                        } else if kind < 0.5 {
                            match nearest_other(w, f, m, c, &truth) {
                                Some(other) => Click {
                                    uv: other + bias_c + e,
                                    gross: Some(GrossError::Swap),
                                },
                                None => Click {
                                    uv: base + offset,
                                    gross: Some(GrossError::Offset),
                                },
                            }
                        } else {
                            Click {
                                uv: base + offset,
                                gross: Some(GrossError::Offset),
                            }
                        };
                        clicks.push(Some(click));
                    }
                }
            }
            WingDigitization {
                frames: w.frames,
                markers: w.markers,
                cameras: w.cameras,
                clicks,
            }
        })
        .collect();
    OperatorDigitization {
        name,
        bias_px,
        wings,
    }
}

/// The true projection of the visible marker nearest to `at` (other than `m`) in the image.
fn nearest_other(
    w: &WingTruth2d<'_>,
    f: usize,
    m: usize,
    c: usize,
    at: &Vector2<f64>,
) -> Option<Vector2<f64>> {
    (0..w.markers)
        .filter(|&o| o != m)
        .filter_map(|o| w.uv[(f * w.markers + o) * w.cameras + c])
        .min_by(|a, b| (a - at).norm().total_cmp(&(b - at).norm()))
}
