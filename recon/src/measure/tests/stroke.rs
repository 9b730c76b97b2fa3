use std::f64::consts::PI;

use super::super::{HalfStroke, ReversalKind, analyse_stroke};
use crate::synth::kinematics::warp_epsilon;

const FPS: f64 = 1000.0;
const HZ: f64 = 42.0;
const D: f64 = 0.45;
/// Phase offset of the first top reversal (s), so that reversals fall between frames.
const T0: f64 = 0.00037;

/// φ(t) = (Φ/2)·cos Θ(t) with the synth's warp Θ = ωτ + ε(1 − cos ωτ) per period (top at
/// τ = 0, bottom at τ = D/f exactly).
fn flap_deg(t: f64) -> f64 {
    let x = 2.0 * PI * HZ * (t - T0);
    let k = (x / (2.0 * PI)).floor();
    let y = x - 2.0 * PI * k;
    let th = y + warp_epsilon(D) * (1.0 - y.cos());
    45.0 * th.cos()
}

/// A 42 Hz flap with a 45 % downstroke sampled at 1000 fps for 0.2 s (8.4 beats): every
/// reversal within 0.05 frame of its analytic time, downstroke fractions 0.45 ± 0.01, labels
/// consistent with the analytic phase, t/Γ in [0, 1).
#[test]
fn warped_sinusoid() {
    let n = 200;
    let root = vec![[10.0, -3.0, 5.0]; n];
    // Tip 40 mm from the root, raised by φ above the horizontal, in a fixed azimuth.
    let tip: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let p = flap_deg(i as f64 / FPS).to_radians();
            let (hx, hy) = (0.6, -0.8);
            [
                10.0 + 40.0 * p.cos() * hx,
                -3.0 + 40.0 * p.cos() * hy,
                5.0 + 40.0 * p.sin(),
            ]
        })
        .collect();
    let s = analyse_stroke(&root, &tip, &[[0.0, 0.0, 2.0]], 5.0).unwrap();
    assert!(s.reversals.len() >= 16, "{}", s.reversals.len());
    let mut worst: f64 = 0.0;
    for r in &s.reversals {
        let period = FPS / HZ;
        let offset = match r.kind {
            ReversalKind::Top => T0 * FPS,
            ReversalKind::Bottom => T0 * FPS + D * period,
        };
        let m = ((r.time_frames - offset) / period).round();
        let err = (r.time_frames - offset - m * period).abs();
        worst = worst.max(err);
    }
    assert!(worst < 0.05, "worst reversal error {worst} frames");
    let fr = s.downstroke_fractions();
    assert!(fr.len() >= 7);
    for f in fr {
        assert!((f - D).abs() < 0.01, "{f}");
    }
    for (i, f) in s.frames.iter().enumerate() {
        let t = i as f64 / FPS;
        let phase = ((t - T0) * HZ).rem_euclid(1.0);
        // Frame 0 precedes a top reversal 0.37 frame later that no sample can resolve; it
        // gets the half-stroke the first detected reversal ends, as documented.
        if i == 0 {
            continue;
        }
        // Away from the reversals (where sub-frame rounding may differ), the label matches.
        if (phase - 0.0).abs() > 0.01 && (phase - D).abs() > 0.01 && (phase - 1.0).abs() > 0.01 {
            let expect = if phase < D {
                HalfStroke::Downstroke
            } else {
                HalfStroke::Upstroke
            };
            assert_eq!(f.half_stroke, Some(expect), "frame {i}");
        }
        if let Some(x) = f.t_over_period {
            assert!((0.0..1.0).contains(&x));
            assert!(
                (x - phase).abs() < 0.005 || (x - phase).abs() > 0.995,
                "frame {i}: {x} vs {phase}"
            );
        }
    }
    // Frames before the first top reversal have no beat; the last partial beat has no t/Γ.
    assert_eq!(s.frames[0].wingbeat, None);
    assert!(s.frames[n - 1].wingbeat.is_some() && s.frames[n - 1].t_over_period.is_none());
}

/// Noise smaller than the amplitude threshold makes no reversals.
#[test]
fn small_wiggles_are_not_reversals() {
    let n = 60;
    let root = vec![[0.0; 3]; n];
    let tip: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let p = (30.0 - i as f64 + 0.3 * ((i % 2) as f64)).to_radians();
            [p.cos(), 0.0, p.sin()]
        })
        .collect();
    let s = analyse_stroke(&root, &tip, &[[0.0, 0.0, 1.0]], 2.0).unwrap();
    assert!(s.reversals.is_empty(), "{:?}", s.reversals);
    assert!(s.frames.iter().all(|f| f.half_stroke.is_none()));
}
