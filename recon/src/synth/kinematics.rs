//! Flapping, deviation and pitch of each wing, and the body's motion.
//!
//! # Time warp (docs/method.md, "Synthetic trials")
//! The stroke phase Θ(t) = ωτ + ε·(1 − cos ωτ), τ = t − t_w, ω = 2πf, with
//! ε = (π − 2πD)/(1 − cos 2πD), reaches Θ = π (bottom of the stroke) at τ = D/f exactly, so
//! the downstroke (Θ from 0 to π) lasts the fraction D of the period. Monotone for ε < 1.
//!
//! # Angles (degrees in the parameters, radians in code)
//! - flapping φ = φ₀ + (Φ/2)·cos Θ (Θ = 0: top of the stroke, start of the downstroke);
//! - deviation θ = β + θ₁·sin 2Θ (β the coning angle; a figure-of-eight tip path);
//! - pitch (feathering) ψ = ψ₀ − ψ₁·tanh(K cos(Θ − δ))/tanh K (Berman & Wang 2007 waveform,
//!   amplitudes after Azuma 1985's first harmonics; δ = 49° makes the pitch reversal lead the
//!   flap reversal by ≈0.11 T, an advanced rotation).
//!
//! # Frames
//! Body frame B: x forward, y left, z up (mm, origin at the thorax). The world is the
//! calibration's frame with +Z up; the body is pitched nose-up by χ(t) about the world Y axis
//! and translates at constant velocity. The stroke plane makes the angle γ with the horizontal
//! at the mean body pitch χ₀, and moves with the body. In the stroke plane, u_p = (−cos γ, 0,
//! sin γ) is "up the stroke" and n_s = (sin γ, 0, cos γ) its normal (world-horizontal frame,
//! rotated into B by χ₀). For a wing on side σ (+1 left, −1 right) with lateral axis
//! l = (0, σ, 0):
//!
//! ```text
//! e_x = cos θ·(cos φ·l + sin φ·u_p) + sin θ·n_s          span, hinge → tip
//! t̂   = normalize(−sin φ·l + cos φ·u_p)                   direction of increasing φ
//! m̂   = σ·normalize(e_x × t̂)                              the cone normal on the dorsal side
//! e_y = −cos ψ·m̂ − sin ψ·t̂                                chord, leading → trailing edge
//! e_z = σ·(e_x × e_y)                                     dorsal normal
//! ```
//!
//! ψ = 0 puts the chord normal to the wing cone (the convention of the Azuma fits); ψ < 0 on
//! the downstroke puts the trailing edge behind (+t̂) the leading edge, so the leading edge
//! leads in both half-strokes. (e_x, e_y, e_z) is right-handed on the left wing and
//! left-handed on the right: the template frame is mirrored for right wings so that template
//! +z is dorsal on both.
//!
//! # References
//! - Azuma, Azuma, Watanabe & Furuta (1985), JEB 116:79: Φ 86° / 94°, φ₀ +3° / −2°, γ 37° / 40°,
//!   coning +8° / −2°, hindwing leads by 77°, pitch first harmonics 77° / 65° (docs/method.md,
//!   "Synthetic trials").
//! - Berman & Wang (2007), JFM 582:153 (tanh pitch waveform).

use std::f64::consts::PI;

use nalgebra::{Matrix3, Rotation3, Vector3};

/// One wing's stroke parameters (degrees, Hz).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StrokeParams {
    pub flap_hz: f64,
    /// Fraction D of the period spent in the downstroke.
    pub downstroke_fraction: f64,
    /// Peak-to-peak flapping amplitude Φ.
    pub flap_amplitude_deg: f64,
    pub flap_mean_deg: f64,
    /// Stroke-plane angle γ to the horizontal at the mean body pitch.
    pub stroke_plane_deg: f64,
    /// Coning β (mean deviation), positive toward n_s.
    pub coning_deg: f64,
    pub deviation_amplitude_deg: f64,
    pub pitch_mean_deg: f64,
    pub pitch_amplitude_deg: f64,
    /// Sharpness K of the tanh pitch waveform.
    pub pitch_sharpness: f64,
    /// δ in ψ's cos(Θ − δ).
    pub pitch_delay_deg: f64,
    /// How far this wing's stroke leads the forewing's, degrees of phase.
    pub phase_lead_deg: f64,
    /// Time of the forewing's first top of stroke (Θ = 0), s.
    pub t0_s: f64,
}

impl StrokeParams {
    /// Azuma 1985's forewing (module docs) at `flap_hz` with downstroke fraction `d`.
    pub fn forewing(flap_hz: f64, d: f64) -> Self {
        Self {
            flap_hz,
            downstroke_fraction: d,
            flap_amplitude_deg: 86.0,
            flap_mean_deg: 3.0,
            stroke_plane_deg: 37.0,
            coning_deg: 8.0,
            deviation_amplitude_deg: 3.0,
            pitch_mean_deg: 8.0,
            pitch_amplitude_deg: 77.0,
            pitch_sharpness: 2.0,
            pitch_delay_deg: 49.0,
            phase_lead_deg: 0.0,
            // Frame 0 falls 1.3 ms after a top of stroke, so reversals fall between frames.
            t0_s: -0.0013,
        }
    }

    /// Azuma 1985's hindwing, leading the forewing by `lead_deg`.
    pub fn hindwing(flap_hz: f64, d: f64, lead_deg: f64) -> Self {
        Self {
            flap_amplitude_deg: 94.0,
            flap_mean_deg: -2.0,
            stroke_plane_deg: 40.0,
            coning_deg: -2.0,
            pitch_mean_deg: 3.0,
            pitch_amplitude_deg: 65.0,
            phase_lead_deg: lead_deg,
            ..Self::forewing(flap_hz, d)
        }
    }

    /// ε of the time warp for this wing's downstroke fraction.
    pub fn warp_epsilon(&self) -> f64 {
        warp_epsilon(self.downstroke_fraction)
    }

    /// The stroke phase Θ(t) (rad, unwrapped; Θ ≡ 0 mod 2π at the top of each stroke).
    pub fn phase(&self, t_s: f64) -> f64 {
        let omega = 2.0 * PI * self.flap_hz;
        let lead_s = self.phase_lead_deg / 360.0 / self.flap_hz;
        let x = omega * (t_s - self.t0_s + lead_s);
        // Warp within each period so that Θ stays monotone over many beats.
        let k = (x / (2.0 * PI)).floor();
        let y = x - 2.0 * PI * k;
        2.0 * PI * k + y + self.warp_epsilon() * (1.0 - y.cos())
    }

    /// The wing's angles at time `t_s`.
    pub fn angles(&self, t_s: f64) -> WingAngles {
        let th = self.phase(t_s);
        let k = self.pitch_sharpness;
        WingAngles {
            phase: th,
            flap: (self.flap_mean_deg + 0.5 * self.flap_amplitude_deg * th.cos()).to_radians(),
            deviation: (self.coning_deg + self.deviation_amplitude_deg * (2.0 * th).sin())
                .to_radians(),
            pitch: (self.pitch_mean_deg
                - self.pitch_amplitude_deg
                    * (k * (th - self.pitch_delay_deg.to_radians()).cos()).tanh()
                    / k.tanh())
            .to_radians(),
        }
    }
}

/// ε = (π − 2πD)/(1 − cos 2πD) (module docs).
///
/// # Panics
/// If D is not in (0, 1).
pub fn warp_epsilon(d: f64) -> f64 {
    assert!(d > 0.0 && d < 1.0, "downstroke fraction must be in (0, 1)");
    (PI - 2.0 * PI * d) / (1.0 - (2.0 * PI * d).cos())
}

/// A wing's angles at one instant, radians; `phase` is Θ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WingAngles {
    pub phase: f64,
    pub flap: f64,
    pub deviation: f64,
    pub pitch: f64,
}

impl WingAngles {
    /// Whether Θ mod 2π is in [0, π): the downstroke.
    pub fn is_downstroke(&self) -> bool {
        self.phase.rem_euclid(2.0 * PI) < PI
    }
}

/// The wing frame (columns e_x span, e_y chord, e_z dorsal) in the body frame, for a wing on
/// side `sigma` (+1 left, −1 right), stroke-plane angle `gamma` and mean body pitch `chi0`
/// (rad). See the module docs.
pub fn wing_axes(sigma: f64, a: &WingAngles, gamma: f64, chi0: f64) -> Matrix3<f64> {
    let to_body = body_rotation(chi0).inverse();
    let up = to_body * Vector3::new(-gamma.cos(), 0.0, gamma.sin());
    let ns = to_body * Vector3::new(gamma.sin(), 0.0, gamma.cos());
    let l = Vector3::new(0.0, sigma, 0.0);
    let (sf, cf) = a.flap.sin_cos();
    let (st, ct) = a.deviation.sin_cos();
    let ex = (ct * (cf * l + sf * up) + st * ns).normalize();
    let t = (-sf * l + cf * up).normalize();
    let m = sigma * ex.cross(&t).normalize();
    let (sp, cp) = a.pitch.sin_cos();
    let ey = (-cp * m - sp * t).normalize();
    let ez = sigma * ex.cross(&ey);
    Matrix3::from_columns(&[ex, ey, ez])
}

/// Body-to-world rotation for nose-up pitch `chi` (rad) about the world Y axis.
pub fn body_rotation(chi: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::y_axis(), -chi)
}

/// The body's straight climbing flight with a small pitch oscillation at the flapping
/// frequency, an assumption (docs/method.md, "Synthetic trials").
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BodyMotion {
    /// Flight speed, mm/s (0.5 m/s ≈ Azuma's 0.54 m/s climb).
    pub speed_mm_s: f64,
    /// Climb angle of the flight path above the horizontal, degrees.
    pub climb_deg: f64,
    /// Mean nose-up body pitch χ₀, degrees.
    pub pitch_mean_deg: f64,
    /// Amplitude of the pitch oscillation at the flapping frequency, degrees.
    pub pitch_oscillation_deg: f64,
    pub flap_hz: f64,
    /// Body origin at t = 0, world mm.
    pub start_mm: [f64; 3],
}

/// The body's pose at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyPose {
    /// Body origin, world mm.
    pub position: Vector3<f64>,
    /// Nose-up pitch χ, rad.
    pub pitch: f64,
    /// Body-to-world rotation.
    pub rotation: Rotation3<f64>,
}

impl BodyMotion {
    /// The pose at `t_s`.
    pub fn pose(&self, t_s: f64) -> BodyPose {
        let climb = self.climb_deg.to_radians();
        let v = self.speed_mm_s * Vector3::new(climb.cos(), 0.0, climb.sin());
        let pitch = (self.pitch_mean_deg
            + self.pitch_oscillation_deg * (2.0 * PI * self.flap_hz * t_s).sin())
        .to_radians();
        BodyPose {
            position: Vector3::from(self.start_mm) + v * t_s,
            pitch,
            rotation: body_rotation(pitch),
        }
    }
}
