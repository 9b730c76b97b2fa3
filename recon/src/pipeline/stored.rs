//! The stored form of a [`Reconstruction`]: what a reconstruction is, at the precision its
//! numbers carry, in a compact binary encoding (issue 21 item 1; docs/method.md, "File
//! formats").
//!
//! # What is stored
//! Everything in [`Reconstruction`] except the camber lines S_k of the cuts
//! ([`crate::measure::CutMetrics::camber_line`]): those are polylines of the tessellated
//! surface (≈ 100 points per cut, 18 cuts per wing-frame, ≈ 98 % of the JSON), and they follow
//! from the stored control points, template and level by measuring again
//! ([`super::camber::with_camber_lines`]). Every table ([`Reconstruction::metrics_csv`],
//! stroke, planes, markers) is a function of what is stored.
//!
//! # Precision
//! [`round_to_stored`] rounds, once, at the end of every run, the per-frame arrays to the
//! nearest f32 (24-bit significand, relative error ≤ 2⁻²⁴ ≈ 6·10⁻⁸):
//! - control points and predicted marker positions (mm): ≤ 3 nm at 50 mm from the
//!   calibration's origin, against a marker noise of ~0.1 mm;
//! - marker residuals and Huber weights, triangulated marker positions and DLTdv residuals;
//! - Ω (centroid, normal, axes, eigenvalues, area), A, B, L′, T′;
//! - each cut's plane, length, twist, camber, camber ratio, position and apex; each cut's
//!   posterior s.d. and ρ: twist to ~10⁻⁶° where its s.d. is ~1°, camber ratio to ~10⁻⁹
//!   where its s.d. is ~10⁻³.
//!
//! The stroke, the λ choice, options and noise estimate keep f64 (a few hundred numbers per
//! wing). Because the rounding happens in the run, the tables a run writes directly (CLI) and
//! those derived from its stored form (server) are the same to the last printed digit, and
//! [`decode`]∘[`encode`] is the identity on a run's result.
//!
//! # Encoding
//! `MAGIC` (8 bytes, `NODUSRC` + format version 1), then the [`Reconstruction`]'s serde
//! form in CBOR (RFC 8949; [`ciborium`] writes each float in the shortest of f16, f32, f64
//! that holds it exactly, so a rounded number costs 5 bytes), compressed by DEFLATE
//! (RFC 1951, [`flate2`]). [`decode`] also reads the JSON form (`nodus-reconstruction/1`,
//! what Nodus stored before): a leading `{`.
//!
//! # Size
//! A 4-wing × 1000-frame synthetic trial (`nodus synth --seed 4 --frames 1000`, one
//! operator): 9.7 MB stored, 60 MB as JSON, 438 MB as the JSON with camber lines that was
//! stored before (test `stored_size_of_a_long_trial`; the README's performance table).

use std::io::{Read, Write};

use super::output::Reconstruction;
use super::wing::{FrameFitOutcome, RigidOutcome};
use crate::measure::{Cut, CutSpread, WingMetrics};

/// The first bytes of the encoding: `NODUSRC` and the format version.
pub const MAGIC: &[u8; 8] = b"NODUSRC\x01";

/// The media type recorded for stored reconstructions.
pub const MEDIA_TYPE: &str = "application/vnd.nodus.reconstruction";

/// Why stored bytes could not be read.
#[derive(Debug, thiserror::Error)]
pub enum StoredError {
    #[error("not a stored reconstruction (neither the binary form nor JSON)")]
    UnknownFormat,
    #[error("the stored reconstruction does not decompress: {0}")]
    Inflate(#[source] std::io::Error),
    #[error("the stored reconstruction does not parse: {0}")]
    Cbor(String),
    #[error("the stored reconstruction JSON does not parse: {0}")]
    Json(#[from] serde_json::Error),
}

/// The nearest f32 of `x`, as f64 (the stored precision).
pub fn f32r(x: f64) -> f64 {
    x as f32 as f64
}

fn r3(p: &mut [f64; 3]) {
    for x in p {
        *x = f32r(*x);
    }
}

fn ropt(x: &mut Option<f64>) {
    if let Some(x) = x {
        *x = f32r(*x);
    }
}

fn round_metrics(m: &mut WingMetrics) {
    let p = &mut m.plane;
    r3(&mut p.centroid);
    r3(&mut p.normal);
    p.axes.iter_mut().for_each(r3);
    r3(&mut p.eigenvalues);
    p.area_mm2 = f32r(p.area_mm2);
    r3(&mut m.root_on_plane);
    r3(&mut m.tip_on_plane);
    if let Some(mid) = &mut m.mid_chord_on_plane {
        mid.iter_mut().for_each(r3);
    }
    for cut in m.chordwise.iter_mut().chain(&mut m.spanwise) {
        round_cut(cut);
    }
}

fn round_cut(cut: &mut Cut) {
    if let Ok(c) = &mut cut.result {
        r3(&mut c.plane.point);
        r3(&mut c.plane.normal);
        c.camber_line = Vec::new();
        for x in [
            &mut c.length_mm,
            &mut c.twist_deg,
            &mut c.camber_mm,
            &mut c.camber_ratio,
            &mut c.camber_position,
        ] {
            *x = f32r(*x);
        }
        r3(&mut c.camber_point);
    }
}

fn round_spread(s: &mut CutSpread) {
    s.twist_sd_deg = f32r(s.twist_sd_deg);
    s.camber_ratio_sd = f32r(s.camber_ratio_sd);
    s.camber_position_sd = f32r(s.camber_position_sd);
    ropt(&mut s.twist_rho);
    ropt(&mut s.camber_rho);
}

/// Rounds `rec`'s per-frame arrays to the stored precision and drops the camber lines
/// (module docs). Idempotent.
pub fn round_to_stored(rec: &mut Reconstruction) {
    for p in &mut rec.points {
        for s in &mut p.samples {
            if let Some(x) = &mut s.xyz_mm {
                r3(x);
            }
            ropt(&mut s.residual_px);
        }
    }
    for w in &mut rec.wings {
        for f in &mut w.frames {
            if let FrameFitOutcome::Fitted(fit) = &mut f.fit {
                fit.control.iter_mut().for_each(r3);
                fit.predicted.iter_mut().for_each(r3);
                fit.residuals_mm.iter_mut().for_each(ropt);
                fit.weights.iter_mut().for_each(ropt);
                fit.rms_residual_mm = f32r(fit.rms_residual_mm);
            }
            for rigid in [&mut f.paper, &mut f.best_fit] {
                if let RigidOutcome::Fitted {
                    control,
                    residuals_mm,
                    ..
                } = rigid
                {
                    // The pose stays f64: 12 numbers, from which the cage follows exactly.
                    control.iter_mut().for_each(r3);
                    residuals_mm.iter_mut().for_each(ropt);
                }
            }
            if let Some(m) = &mut f.metrics {
                round_metrics(m);
            }
            if let Some(s) = &mut f.spread {
                s.sigma_mm = f32r(s.sigma_mm);
                s.chordwise
                    .iter_mut()
                    .chain(&mut s.spanwise)
                    .flatten()
                    .for_each(round_spread);
            }
        }
    }
}

/// The stored bytes of `rec` (module docs). `rec` should be a run's result (already
/// [`round_to_stored`]); anything else is stored as it is, at up to f64 per number.
pub fn encode(rec: &Reconstruction) -> Vec<u8> {
    encode_with(MAGIC, rec)
}

/// The reconstruction stored as `bytes`: this module's encoding or the JSON form.
///
/// # Errors
/// [`StoredError`] when the bytes are neither, or are damaged.
pub fn decode(bytes: &[u8]) -> Result<Reconstruction, StoredError> {
    decode_with(MAGIC, bytes)
}

/// `magic`, then `value` as CBOR, DEFLATE-compressed (module docs, Encoding).
pub(crate) fn encode_with<T: serde::Serialize>(magic: &[u8; 8], value: &T) -> Vec<u8> {
    let mut out = magic.to_vec();
    let mut z = flate2::write::DeflateEncoder::new(&mut out, flate2::Compression::new(6));
    ciborium::into_writer(value, &mut z).expect("writing CBOR to memory cannot fail");
    z.finish().expect("deflating to memory cannot fail");
    out
}

/// The value [`encode_with`] stored with `magic`, or its JSON form (a leading `{`).
pub(crate) fn decode_with<T: serde::de::DeserializeOwned>(
    magic: &[u8; 8],
    bytes: &[u8],
) -> Result<T, StoredError> {
    if let Some(body) = bytes.strip_prefix(magic.as_slice()) {
        let mut cbor = Vec::new();
        flate2::read::DeflateDecoder::new(body)
            .read_to_end(&mut cbor)
            .map_err(StoredError::Inflate)?;
        return ciborium::from_reader(cbor.as_slice())
            .map_err(|e| StoredError::Cbor(e.to_string()));
    }
    match bytes.iter().find(|b| !b.is_ascii_whitespace()) {
        Some(b'{') => Ok(serde_json::from_slice(bytes)?),
        _ => Err(StoredError::UnknownFormat),
    }
}

/// Writes `rec`'s JSON form (`nodus-reconstruction/1`) to `out` without building it in
/// memory first.
///
/// # Errors
/// Those of `out`.
pub fn write_json(rec: &Reconstruction, out: impl Write) -> std::io::Result<()> {
    serde_json::to_writer(out, rec).map_err(std::io::Error::other)
}

#[cfg(test)]
mod tests {
    use super::super::camber::with_camber_lines;
    use super::super::tests::{inputs, run, trial_bundle};
    use super::*;
    use crate::synth::bundle::digitization_path;

    fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
        (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt()
    }

    /// A run's result is at its stored precision; its bytes decode to it exactly, so every
    /// table agrees to the last digit; the JSON form still reads; the camber lines measured
    /// again from the stored control points end where the stored chords end and pass
    /// through the stored apex.
    #[test]
    fn a_run_is_stored_compactly_and_its_camber_lines_come_back() {
        let b = trial_bundle();
        let rec = run(&b, &digitization_path("op1"));
        let mut again = rec.clone();
        round_to_stored(&mut again);
        assert_eq!(again, rec, "the run's result is already rounded");

        let bytes = encode(&rec);
        let back = decode(&bytes).unwrap();
        assert_eq!(back, rec);
        assert_eq!(back.metrics_csv(), rec.metrics_csv());
        assert_eq!(back.markers_csv(), rec.markers_csv());
        let json = serde_json::to_vec(&rec).unwrap();
        assert_eq!(decode(&json).unwrap(), rec);
        assert!(
            bytes.len() * 5 < json.len(),
            "{} bytes stored, {} as JSON",
            bytes.len(),
            json.len()
        );
        assert!(matches!(
            decode(b"garbage"),
            Err(StoredError::UnknownFormat)
        ));
        let mut damaged = bytes.clone();
        damaged.truncate(bytes.len() / 2);
        assert!(decode(&damaged).is_err());

        let wings = inputs(&b).wings;
        let mut checked = 0;
        for (wi, w) in rec.wings.iter().enumerate() {
            let frames = (0..w.frames.len()).step_by(5);
            let restored = with_camber_lines(&rec, &wings, wi, frames).unwrap();
            assert!(
                restored.len() > 2,
                "{} frames of {}",
                restored.len(),
                w.name
            );
            for (i, ml) in &restored {
                let m = w.frames[*i].metrics.as_ref().unwrap();
                for (c, cl) in m
                    .chordwise
                    .iter()
                    .chain(&m.spanwise)
                    .zip(ml.chordwise.iter().chain(&ml.spanwise))
                {
                    let (Ok(c), Ok(cl)) = (&c.result, &cl.result) else {
                        continue;
                    };
                    assert!(c.camber_line.is_empty());
                    assert_eq!((cl.length_mm, cl.twist_deg), (c.length_mm, c.twist_deg));
                    // The stored numbers are the f32 of the run's; the lines come from the
                    // f32 control points: both within micrometres of the run's surface.
                    let line = &cl.camber_line;
                    let chord = dist(line[0], line[line.len() - 1]);
                    assert!(
                        (chord - c.length_mm).abs() < 1e-4,
                        "{chord} vs {}",
                        c.length_mm
                    );
                    let apex = line
                        .iter()
                        .map(|&p| dist(p, c.camber_point))
                        .fold(f64::INFINITY, f64::min);
                    assert!(apex < 1e-4, "apex {apex} mm from the line");
                    checked += 1;
                }
            }
        }
        assert!(checked > 100, "{checked} cuts checked");
    }

    /// The stored size of a 4-wing × 1000-frame trial (one operator of `nodus synth --seed 4
    /// --frames 1000`), for the README's table:
    /// `cargo test -p nodus-recon --lib --release stored_size -- --ignored --nocapture`.
    #[test]
    #[ignore = "measurement: ~1 min in release"]
    fn stored_size_of_a_long_trial() {
        use crate::formats::points;
        use crate::synth::{self, SynthOptions};
        let b = synth::generate_bundle(&SynthOptions {
            seed: 4,
            frames: Some(1000),
            operators: 1,
            ..SynthOptions::default()
        })
        .unwrap();
        let (xy, _) = points::parse_xypts(b.text(&digitization_path("op1")).unwrap()).unwrap();
        let t = std::time::Instant::now();
        let rec = super::super::tests::run_points(&inputs(&b), &xy, &Default::default()).unwrap();
        let run = t.elapsed();
        let t = std::time::Instant::now();
        let bytes = encode(&rec);
        let enc = t.elapsed();
        let t = std::time::Instant::now();
        let back = decode(&bytes).unwrap();
        let dec = t.elapsed();
        assert_eq!(back, rec);
        let json = serde_json::to_vec(&rec).unwrap();
        let part = |f: &dyn Fn(&mut Reconstruction)| {
            let mut r = rec.clone();
            f(&mut r);
            bytes.len() - encode(&r).len()
        };
        println!(
            "without points −{}; without rigid −{}; without deformable control −{}; without metrics −{}; without spread −{}",
            part(&|r| r.points.clear()),
            part(&|r| r
                .wings
                .iter_mut()
                .flat_map(|w| &mut w.frames)
                .for_each(|f| {
                    f.paper = RigidOutcome::NotFitted {
                        reason: String::new(),
                    };
                    f.best_fit = RigidOutcome::NotFitted {
                        reason: String::new(),
                    };
                })),
            part(&|r| r
                .wings
                .iter_mut()
                .flat_map(|w| &mut w.frames)
                .for_each(|f| {
                    if let FrameFitOutcome::Fitted(d) = &mut f.fit {
                        d.control.clear()
                    }
                })),
            part(&|r| r
                .wings
                .iter_mut()
                .flat_map(|w| &mut w.frames)
                .for_each(|f| f.metrics = None)),
            part(&|r| r
                .wings
                .iter_mut()
                .flat_map(|w| &mut w.frames)
                .for_each(|f| f.spread = None)),
        );
        println!(
            "run {run:.1?}; stored {} bytes (encode {enc:.1?}, decode {dec:.1?}); JSON without camber lines {} bytes",
            bytes.len(),
            json.len()
        );
    }
}
