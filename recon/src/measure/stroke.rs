//! Stroke timing: the flapping angle per frame, stroke reversals, half-stroke labels,
//! wing-beat index and t/Γ (docs/method.md, "Stroke"; Koehler et al. 2012,
//! Figs 6–8 use t/Γ from the start of the downstroke).
//!
//! # Frames and model
//! - Input per frame i (i = 0, 1, …; the caller maps indices to frame numbers): the root and
//!   tip points R_i, T_i (mm, after gap filling) and the body's dorsal ("up") unit axis u_i in
//!   the same frame. With no tracked body, pass the trial's up axis once (a slice of length 1
//!   is used for every frame).
//! - Flapping angle φ_i = asin(d̂_i · û_i) with d̂_i = (T_i − R_i)/|T_i − R_i|: the elevation
//!   of the root → tip direction above the body's horizontal plane, degrees, positive with the
//!   tip above the root.
//! - Reversals are the extrema of φ. A sample i with φ_{i−1} < φ_i ≥ φ_{i+1} (or the mirror
//!   for a minimum) is refined by the parabola through the three samples:
//!   t* = i + (φ_{i−1} − φ_{i+1}) / (2(φ_{i−1} − 2φ_i + φ_{i+1})) (frames). Extrema closer
//!   than `min_amplitude_deg` to the previous accepted reversal of the other kind are noise
//!   and skipped (a zig-zag filter), so reversals alternate top/bottom.
//! - A top reversal (maximum of φ) starts a downstroke (the tip moves against "up"), a bottom
//!   one an upstroke. A frame at or after a reversal belongs to the half-stroke it starts;
//!   frames before the first reversal get the half-stroke that it ends.
//! - Wing-beat b runs from the b-th top reversal t_b to the next, Γ_b = t_{b+1} − t_b, and
//!   t/Γ = (i − t_b)/Γ_b ∈ [0, 1). Frames before the first top reversal or after the last
//!   complete beat have no wing-beat / t/Γ (missing, not extrapolated); frames after the last
//!   top reversal keep its index.
//!
//! # Units
//! Angles in degrees; times in frames (divide by the frame rate for seconds).

use nalgebra::Vector3;

/// Which extremum a reversal is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ReversalKind {
    /// Maximum of φ: the end of the upstroke and the start of a downstroke.
    Top,
    /// Minimum of φ: the end of the downstroke and the start of an upstroke.
    Bottom,
}

/// A stroke reversal.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Reversal {
    pub kind: ReversalKind,
    /// Sub-frame time (frames from index 0).
    pub time_frames: f64,
    /// φ at the parabola's vertex (degrees).
    pub flap_deg: f64,
}

/// A half-stroke.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HalfStroke {
    Downstroke,
    Upstroke,
}

impl HalfStroke {
    /// `downstroke` or `upstroke` (the CSV's `half_stroke`).
    pub fn as_str(self) -> &'static str {
        match self {
            HalfStroke::Downstroke => "downstroke",
            HalfStroke::Upstroke => "upstroke",
        }
    }
}

/// The stroke state of one frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StrokeFrame {
    /// φ (degrees).
    pub flap_deg: f64,
    /// `None` only when the sequence has no reversal.
    pub half_stroke: Option<HalfStroke>,
    /// b, counted from the first top reversal.
    pub wingbeat: Option<usize>,
    /// t/Γ within beat b.
    pub t_over_period: Option<f64>,
}

/// The stroke timing of one wing over a sequence.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Stroke {
    pub frames: Vec<StrokeFrame>,
    pub reversals: Vec<Reversal>,
}

impl Stroke {
    /// Per complete beat (top → bottom → top), the downstroke's share of the period.
    pub fn downstroke_fractions(&self) -> Vec<f64> {
        self.reversals
            .windows(3)
            .filter(|w| w[0].kind == ReversalKind::Top)
            .map(|w| (w[1].time_frames - w[0].time_frames) / (w[2].time_frames - w[0].time_frames))
            .collect()
    }
}

/// Why the stroke could not be analysed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StrokeError {
    #[error("root has {root} frames, tip {tip}, up {up} (up must have 1 or as many)")]
    LengthMismatch { root: usize, tip: usize, up: usize },
    /// Root and tip coincide, or the up axis is zero, at this frame.
    #[error("frame {frame}: root and tip coincide or the up axis is zero")]
    Degenerate { frame: usize },
}

/// φ_i per frame (module docs).
///
/// # Errors
/// [`StrokeError::LengthMismatch`], [`StrokeError::Degenerate`].
pub fn flapping_angles(
    root: &[[f64; 3]],
    tip: &[[f64; 3]],
    up: &[[f64; 3]],
) -> Result<Vec<f64>, StrokeError> {
    if root.len() != tip.len() || !(up.len() == 1 || up.len() == root.len()) {
        return Err(StrokeError::LengthMismatch {
            root: root.len(),
            tip: tip.len(),
            up: up.len(),
        });
    }
    (0..root.len())
        .map(|i| {
            let d = Vector3::from(tip[i]) - Vector3::from(root[i]);
            let u = Vector3::from(up[if up.len() == 1 { 0 } else { i }]);
            let (dn, un) = (d.norm(), u.norm());
            if dn == 0.0 || un == 0.0 {
                return Err(StrokeError::Degenerate { frame: i });
            }
            Ok((d.dot(&u) / (dn * un)).clamp(-1.0, 1.0).asin().to_degrees())
        })
        .collect()
}

/// The reversals of the angle series `flap_deg` (module docs).
pub fn reversals(flap_deg: &[f64], min_amplitude_deg: f64) -> Vec<Reversal> {
    let f = flap_deg;
    let mut out: Vec<Reversal> = Vec::new();
    for i in 1..f.len().saturating_sub(1) {
        let kind = if f[i - 1] < f[i] && f[i] >= f[i + 1] {
            ReversalKind::Top
        } else if f[i - 1] > f[i] && f[i] <= f[i + 1] {
            ReversalKind::Bottom
        } else {
            continue;
        };
        let curvature = f[i - 1] - 2.0 * f[i] + f[i + 1];
        let (dt, value) = if curvature != 0.0 {
            let dt = ((f[i - 1] - f[i + 1]) / (2.0 * curvature)).clamp(-0.5, 0.5);
            // φ at the vertex of the parabola through the three samples.
            let value = f[i] + 0.25 * (f[i + 1] - f[i - 1]) * dt;
            (dt, value)
        } else {
            (0.0, f[i])
        };
        let r = Reversal {
            kind,
            time_frames: i as f64 + dt,
            flap_deg: value,
        };
        match out.last_mut() {
            Some(last) if last.kind == kind => {
                // Same kind again: keep the more extreme one.
                let better = match kind {
                    ReversalKind::Top => r.flap_deg > last.flap_deg,
                    ReversalKind::Bottom => r.flap_deg < last.flap_deg,
                };
                if better {
                    *last = r;
                }
            }
            Some(last) if (r.flap_deg - last.flap_deg).abs() < min_amplitude_deg => {}
            _ => out.push(r),
        }
    }
    out
}

/// The stroke timing of one wing (module docs).
///
/// # Units
/// Points in mm; `min_amplitude_deg` (degrees) is the smallest excursion between a top and a
/// bottom reversal that counts (e.g. a few times the angle noise).
///
/// # Errors
/// As [`flapping_angles`].
pub fn analyse_stroke(
    root: &[[f64; 3]],
    tip: &[[f64; 3]],
    up: &[[f64; 3]],
    min_amplitude_deg: f64,
) -> Result<Stroke, StrokeError> {
    let flap = flapping_angles(root, tip, up)?;
    let revs = reversals(&flap, min_amplitude_deg);
    let tops: Vec<f64> = revs
        .iter()
        .filter(|r| r.kind == ReversalKind::Top)
        .map(|r| r.time_frames)
        .collect();
    let frames = flap
        .iter()
        .enumerate()
        .map(|(i, &flap_deg)| {
            let t = i as f64;
            let started = revs.iter().rev().find(|r| r.time_frames <= t);
            let half_stroke = match (started, revs.first()) {
                (Some(r), _) => Some(r.kind),
                // Before the first reversal: the half-stroke it ends.
                (None, Some(r)) => Some(match r.kind {
                    ReversalKind::Top => ReversalKind::Bottom,
                    ReversalKind::Bottom => ReversalKind::Top,
                }),
                (None, None) => None,
            }
            .map(|k| match k {
                ReversalKind::Top => HalfStroke::Downstroke,
                ReversalKind::Bottom => HalfStroke::Upstroke,
            });
            let beat = tops.iter().rposition(|&tb| tb <= t);
            let t_over_period = beat.and_then(|b| {
                let next = tops.get(b + 1)?;
                Some((t - tops[b]) / (next - tops[b]))
            });
            StrokeFrame {
                flap_deg,
                half_stroke,
                wingbeat: beat,
                t_over_period,
            }
        })
        .collect();
    Ok(Stroke {
        frames,
        reversals: revs,
    })
}
