//! The tidy tables (docs/method.md, "File formats"), written to `String`.
//!
//! # Metrics table
//! One row per wing, frame, direction and cut, columns in this order:
//!
//! | column | meaning | units |
//! |---|---|---|
//! | `wing` | wing name | |
//! | `frame` | frame number | |
//! | `direction` | `chordwise` or `spanwise` | |
//! | `cut` | k in percent (10 … 90) | % |
//! | `twist_deg` | α_k | degrees |
//! | `camber_ratio` | h_k/\|C_k\| (or h^s_k/\|P_k\|) | fraction |
//! | `camber_position` | position of h_k along the chord (or span), 0 at the leading (root) end | fraction |
//! | `length_mm` | \|C_k\| (or \|P_k\|) | mm |
//! | `camber_mm` | h_k, signed, positive toward Ω's normal | mm |
//! | `twist_sd_deg` | posterior s.d. of α_k ([`super::spread`]) | degrees |
//! | `camber_ratio_sd` | posterior s.d. of the camber ratio | fraction |
//! | `camber_position_sd` | posterior s.d. of the camber position | fraction |
//! | `identifiable` | `true` when the markers see both twist and camber of this cut, else `false` | |
//! | `twist_identifiable` | the twist's posterior-to-prior s.d. ratio ρ ≤ 0.5 | |
//! | `camber_identifiable` | the camber ratio's ρ ≤ 0.5 (its position shares the flag) | |
//!
//! The first eight are the specified columns ("more may follow"); `camber_mm` and the uncertainty
//! columns follow (issue 18 items 3–4); the last six are empty where no uncertainty was drawn. Units are in the
//! column names (`_deg`, `_mm`; the rest are fractions) rather than in a second header line,
//! which tidy-CSV readers would take for data. Missing values (a cut that misses the wing)
//! are empty fields.
//!
//! # Stroke table
//! One row per wing and frame: `wing,frame,wingbeat,t_over_T,half_stroke,flap_deg` (wing-beat
//! index from 0, t/Γ as a fraction, `downstroke`/`upstroke`, φ in degrees); missing values
//! empty.
//!
//! Numbers are written in Rust's shortest round-trip form: the metrics and their s.d.s in
//! f32's (their stored precision, `pipeline::stored`: 7–9 significant digits, a millionth of
//! a degree of twist), the stroke in f64's, so a reader recovers the stored numbers.

use super::metrics::{Cut, WingMetrics};
use super::spread::{CutSpread, MetricsSpread};
use super::stroke::Stroke;

/// The metrics CSV header (module docs).
pub const METRICS_HEADER: [&str; 15] = [
    "wing",
    "frame",
    "direction",
    "cut",
    "twist_deg",
    "camber_ratio",
    "camber_position",
    "length_mm",
    "camber_mm",
    "twist_sd_deg",
    "camber_ratio_sd",
    "camber_position_sd",
    "identifiable",
    "twist_identifiable",
    "camber_identifiable",
];

/// The stroke CSV header (module docs).
pub const STROKE_HEADER: [&str; 6] = [
    "wing",
    "frame",
    "wingbeat",
    "t_over_T",
    "half_stroke",
    "flap_deg",
];

/// One wing at one frame, for [`metrics_csv`].
#[derive(Debug, Clone, Copy)]
pub struct MetricsRow<'a> {
    pub wing: &'a str,
    pub frame: usize,
    pub metrics: &'a WingMetrics,
    /// The metrics' posterior s.d. and identifiability, parallel to `metrics`.
    pub spread: Option<&'a MetricsSpread>,
}

/// k (a fraction) in percent, without float noise: 0.3 → "30", 0.125 → "12.5".
fn percent(k: f64) -> String {
    let p = k * 100.0;
    let r = (p * 1e9).round() / 1e9;
    if r.fract() == 0.0 {
        format!("{}", r as i64)
    } else {
        format!("{r}")
    }
}

fn num(x: Option<f64>) -> String {
    // `+ 0.0` turns −0 (e.g. atan2(−0, c) on a flat plate) into 0.
    x.map(|x| format!("{}", x + 0.0)).unwrap_or_default()
}

/// A number of the stored precision (f32, `pipeline::stored`) in f32's shortest round-trip
/// form: 7–9 significant digits, which an f32 reader recovers exactly.
pub fn num32(x: Option<f64>) -> String {
    x.map(|x| format!("{}", x as f32 + 0.0)).unwrap_or_default()
}

fn write(records: impl IntoIterator<Item = Vec<String>>) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in records {
        w.write_record(&r).expect("writing to memory cannot fail");
    }
    String::from_utf8(w.into_inner().expect("writing to memory cannot fail"))
        .expect("the fields are UTF-8")
}

/// The metrics table (module docs): chord-wise cuts then span-wise, per row of `rows`.
pub fn metrics_csv<'a>(rows: impl IntoIterator<Item = MetricsRow<'a>>) -> String {
    let header = METRICS_HEADER.iter().map(|s| s.to_string()).collect();
    let body = rows.into_iter().flat_map(|row| {
        let spreads: Vec<Option<&CutSpread>> =
            row.spread.map(|s| s.cuts().collect()).unwrap_or_default();
        row.metrics
            .chordwise
            .iter()
            .chain(&row.metrics.spanwise)
            .enumerate()
            .map(move |(i, cut): (usize, &Cut)| {
                let m = cut.result.as_ref().ok();
                let s = spreads.get(i).copied().flatten();
                let flag =
                    |f: fn(&CutSpread) -> bool| s.map(|s| f(s).to_string()).unwrap_or_default();
                vec![
                    row.wing.to_string(),
                    row.frame.to_string(),
                    cut.direction.as_str().to_string(),
                    percent(cut.station),
                    num32(m.map(|m| m.twist_deg)),
                    num32(m.map(|m| m.camber_ratio)),
                    num32(m.map(|m| m.camber_position)),
                    num32(m.map(|m| m.length_mm)),
                    num32(m.map(|m| m.camber_mm)),
                    num32(s.map(|s| s.twist_sd_deg)),
                    num32(s.map(|s| s.camber_ratio_sd)),
                    num32(s.map(|s| s.camber_position_sd)),
                    flag(CutSpread::identifiable),
                    flag(CutSpread::twist_identifiable),
                    flag(CutSpread::camber_identifiable),
                ]
            })
    });
    write(std::iter::once(header).chain(body))
}

/// The stroke table (module docs) for one wing; frame number = `first_frame` + index.
pub fn stroke_csv(wing: &str, first_frame: usize, stroke: &Stroke) -> String {
    let header = STROKE_HEADER.iter().map(|s| s.to_string()).collect();
    let body = stroke.frames.iter().enumerate().map(|(i, f)| {
        vec![
            wing.to_string(),
            (first_frame + i).to_string(),
            f.wingbeat.map(|b| b.to_string()).unwrap_or_default(),
            num(f.t_over_period),
            f.half_stroke
                .map(|h| h.as_str().to_string())
                .unwrap_or_default(),
            num(Some(f.flap_deg)),
        ]
    });
    write(std::iter::once(header).chain(body))
}
