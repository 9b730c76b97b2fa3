//! Error bars across operators (docs/method.md, "Operators and error bars"; issue 7 item 4).
//!
//! Several operators digitize the same trial; each digitization is reconstructed on its own
//! ([`crate::pipeline`]). [`aggregate`] pools them.
//!
//! # Metric statistics
//! Per wing, frame, direction, cut and metric (`twist_deg`, `camber_ratio`,
//! `camber_position`, `length_mm`, `camber_mm`), over the n operators whose cut exists:
//! mean x̄, sample s.d. s = sqrt(Σ(x − x̄)²/(n − 1)), min, max, and the two-sided 95 %
//! confidence interval of the mean from Student's t distribution with n − 1 degrees of
//! freedom: x̄ ± t₀.₉₇₅,ₙ₋₁ · s/√n (none for n < 2).
//!
//! # Marker spread
//! Per point and frame, over the operators whose point was *observed* (triangulated from
//! their own clicks; interpolated samples are excluded so the spread is that of clicking):
//! the mean position, the per-axis sample s.d. (mm) and the 3D spread
//! s₃ = sqrt(Σ|x − x̄|²/(n − 1)) (mm), the square root of the trace of the sample covariance.
//!
//! # Click spread
//! [`click_spread`]: per point, frame and camera, over the operators who clicked it, the
//! per-axis sample s.d. of (u, v) and s₂ = sqrt(Σ|u − ū|²/(n − 1)) (px).
//!
//! # Outlier operators
//! For every metric value with at least [`OUTLIER_MIN_OPERATORS`] operators, the modified
//! z-score of operator o is z = 0.6745·(x_o − median)/MAD (Iglewicz & Hoaglin 1993; MAD the
//! median absolute deviation; for normal data |z| has median 0.6745). An operator's score is
//! the median of its |z| over all its values (twist and camber ratio, every wing, frame and
//! cut); it is flagged when the score exceeds [`OUTLIER_SCORE`] = 1, i.e. when its typical
//! deviation from the consensus is about 1.5 times that of a typical operator (whose score is
//! ≈ 0.67). Values whose MAD is 0 are skipped. On the synthetic 8-operator trial (tests) the
//! 8 operators score 0.57–0.67 and a ninth clicking with σ = 3 px instead of 0.7 px 1.38.
//!
//! # Units
//! As the metrics (degrees, fractions, mm); markers mm; clicks px. Frame numbers 1-based.
//!
//! # References
//! - Student (1908), *The probable error of a mean*, Biometrika 6:1–25.
//! - Iglewicz & Hoaglin (1993), *How to detect and handle outliers*, ASQC.

use std::collections::BTreeMap;

use crate::formats::points::XyPoints;
use crate::gapfill::Provenance;
use crate::measure::{CutMetrics, Direction};
use crate::pipeline::Reconstruction;
use crate::stats::median;

/// The schema string of [`Aggregate`]'s JSON.
pub const SCHEMA: &str = "nodus-aggregate/1";

/// The first bytes of an aggregate's stored form: `NODUSAG` and the format version.
pub const STORED_MAGIC: &[u8; 8] = b"NODUSAG\x01";

/// The stored form of `agg`: [`STORED_MAGIC`], then its serde form in CBOR, DEFLATE-compressed
/// (as a reconstruction's, [`crate::pipeline::stored`]; every number kept at f64).
pub fn encode(agg: &Aggregate) -> Vec<u8> {
    crate::pipeline::stored::encode_with(STORED_MAGIC, agg)
}

/// The aggregate stored as `bytes`: [`encode`]'s form or its JSON (stored before).
///
/// # Errors
/// [`crate::pipeline::stored::StoredError`] when the bytes are neither, or are damaged.
pub fn decode(bytes: &[u8]) -> Result<Aggregate, crate::pipeline::stored::StoredError> {
    crate::pipeline::stored::decode_with(STORED_MAGIC, bytes)
}
/// Metric values need this many operators to take part in outlier scoring.
pub const OUTLIER_MIN_OPERATORS: usize = 4;
/// Flag an operator whose median |modified z| exceeds this.
pub const OUTLIER_SCORE: f64 = 1.0;

/// The metrics pooled, in the CSV's order.
pub const METRICS: [&str; 5] = [
    "twist_deg",
    "camber_ratio",
    "camber_position",
    "length_mm",
    "camber_mm",
];

fn metric_value(m: &CutMetrics, k: usize) -> f64 {
    match k {
        0 => m.twist_deg,
        1 => m.camber_ratio,
        2 => m.camber_position,
        3 => m.length_mm,
        _ => m.camber_mm,
    }
}

/// Summary statistics of one sample (module docs).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Stats {
    pub n: usize,
    pub mean: f64,
    /// Sample s.d. (n − 1); `None` for n < 2.
    pub sd: Option<f64>,
    pub min: f64,
    pub max: f64,
    /// 95 % CI of the mean (Student t, n − 1 dof); `None` for n < 2.
    pub ci95: Option<[f64; 2]>,
}

impl Stats {
    /// The statistics of `x` (`None` when empty).
    pub fn of(x: &[f64]) -> Option<Stats> {
        let n = x.len();
        if n == 0 {
            return None;
        }
        let mean = x.iter().sum::<f64>() / n as f64;
        let (min, max) = x
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            });
        let sd = (n >= 2)
            .then(|| (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt());
        let ci95 = sd.map(|s| {
            let h = t975(n - 1) * s / (n as f64).sqrt();
            [mean - h, mean + h]
        });
        Some(Stats {
            n,
            mean,
            sd,
            min,
            max,
            ci95,
        })
    }
}

/// Student's t quantile t₀.₉₇₅ for `dof` ≥ 1 degrees of freedom.
///
/// Tabulated for 1–30 (to 4 decimals, standard tables); beyond, the Cornish–Fisher expansion
/// t ≈ z + (z³ + z)/(4ν) + (5z⁵ + 16z³ + 3z)/(96ν²) + (3z⁷ + 19z⁵ + 17z³ − 15z)/(384ν³),
/// z = 1.959964, whose error at ν = 30 is below 1e-4 and falls as ν⁻⁴. Hand-written: a
/// statistics crate for one quantile is not worth the dependency.
pub fn t975(dof: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.7062, 4.3027, 3.1824, 2.7764, 2.5706, 2.4469, 2.3646, 2.3060, 2.2622, 2.2281, 2.2010,
        2.1788, 2.1604, 2.1448, 2.1314, 2.1199, 2.1098, 2.1009, 2.0930, 2.0860, 2.0796, 2.0739,
        2.0687, 2.0639, 2.0595, 2.0555, 2.0518, 2.0484, 2.0452, 2.0423,
    ];
    assert!(dof >= 1, "t quantile needs at least one degree of freedom");
    if dof <= 30 {
        return TABLE[dof - 1];
    }
    let (z, v): (f64, f64) = (1.959_963_985, dof as f64);
    z + (z.powi(3) + z) / (4.0 * v)
        + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * v * v)
        + (3.0 * z.powi(7) + 19.0 * z.powi(5) + 17.0 * z.powi(3) - 15.0 * z) / (384.0 * v.powi(3))
}

/// One metric of one cut of one wing-frame, pooled over operators.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MetricStats {
    pub wing: String,
    /// 1-based frame number.
    pub frame: usize,
    pub direction: Direction,
    /// Station k (fraction).
    pub cut: f64,
    /// One of [`METRICS`].
    pub metric: String,
    pub stats: Stats,
}

/// One point at one frame, pooled over the operators who observed it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MarkerSpread {
    pub point: String,
    /// 1-based frame number.
    pub frame: usize,
    pub n: usize,
    /// Mean position, mm.
    pub mean_mm: [f64; 3],
    /// Per-axis sample s.d., mm (`None` for n < 2).
    pub sd_mm: Option<[f64; 3]>,
    /// sqrt(Σ|x − x̄|²/(n − 1)), mm (`None` for n < 2).
    pub spread_mm: Option<f64>,
}

/// One point, frame and camera, pooled over the operators who clicked it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ClickSpread {
    pub point: String,
    /// 1-based frame number.
    pub frame: usize,
    /// 1-based camera number.
    pub camera: usize,
    pub n: usize,
    /// Per-axis sample s.d. (u, v), px (`None` for n < 2).
    pub sd_px: Option<[f64; 2]>,
    /// sqrt(Σ|u − ū|²/(n − 1)), px (`None` for n < 2).
    pub spread_px: Option<f64>,
}

/// An operator's outlier score (module docs).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OperatorScore {
    pub operator: String,
    /// Median |modified z| over the operator's scored values (`None` if none were scored).
    pub score: Option<f64>,
    /// Values scored.
    pub values: usize,
    pub flagged: bool,
}

/// Several operators' reconstructions pooled (module docs).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Aggregate {
    /// [`SCHEMA`].
    pub schema: String,
    pub operators: Vec<String>,
    pub metrics: Vec<MetricStats>,
    pub markers: Vec<MarkerSpread>,
    /// Filled by [`Aggregate::with_clicks`].
    pub clicks: Vec<ClickSpread>,
    pub operator_scores: Vec<OperatorScore>,
}

/// Key of one cut: (wing, frame index, direction, station index).
type CutKey = (String, usize, u8, usize);

/// Pools `recs` (operator name, reconstruction) (module docs). Reconstructions should be of
/// the same trial (same wings, points and frames); what one lacks simply has fewer values.
pub fn aggregate(recs: &[(&str, &Reconstruction)]) -> Aggregate {
    // values[(cut, metric)] = [(operator index, value)]
    let mut values: BTreeMap<(CutKey, usize), Vec<(usize, f64)>> = BTreeMap::new();
    let mut stations: BTreeMap<CutKey, f64> = BTreeMap::new();
    let first_frame = recs.first().map_or(1, |r| r.1.first_frame);
    for (o, (_, rec)) in recs.iter().enumerate() {
        for w in &rec.wings {
            for (f, fr) in w.frames.iter().enumerate() {
                let Some(m) = &fr.metrics else { continue };
                for (d, cuts) in [(0u8, &m.chordwise), (1u8, &m.spanwise)] {
                    for (k, cut) in cuts.iter().enumerate() {
                        let Ok(c) = &cut.result else { continue };
                        let key = (w.name.clone(), f, d, k);
                        stations.insert(key.clone(), cut.station);
                        for mi in 0..METRICS.len() {
                            values
                                .entry((key.clone(), mi))
                                .or_default()
                                .push((o, metric_value(c, mi)));
                        }
                    }
                }
            }
        }
    }
    let metrics = values
        .iter()
        .filter_map(|((key, mi), v)| {
            let x: Vec<f64> = v.iter().map(|p| p.1).collect();
            Some(MetricStats {
                wing: key.0.clone(),
                frame: key.1 + first_frame,
                direction: if key.2 == 0 {
                    Direction::Chordwise
                } else {
                    Direction::Spanwise
                },
                cut: stations[key],
                metric: METRICS[*mi].to_owned(),
                stats: Stats::of(&x)?,
            })
        })
        .collect();

    // Outlier scores over twist (0) and camber ratio (1).
    let mut z: Vec<Vec<f64>> = vec![Vec::new(); recs.len()];
    for ((_, mi), v) in &values {
        if *mi > 1 || v.len() < OUTLIER_MIN_OPERATORS {
            continue;
        }
        let mut x: Vec<f64> = v.iter().map(|p| p.1).collect();
        let med = median(&mut x);
        let mut dev: Vec<f64> = x.iter().map(|x| (x - med).abs()).collect();
        let mad = median(&mut dev);
        if mad == 0.0 {
            continue;
        }
        for &(o, x) in v {
            z[o].push((0.6745 * (x - med) / mad).abs());
        }
    }
    let operator_scores = recs
        .iter()
        .zip(&mut z)
        .map(|((name, _), z)| {
            let values = z.len();
            let score = (!z.is_empty()).then(|| median(z));
            OperatorScore {
                operator: (*name).to_owned(),
                score,
                values,
                flagged: score.is_some_and(|s| s > OUTLIER_SCORE),
            }
        })
        .collect();

    Aggregate {
        schema: SCHEMA.to_owned(),
        operators: recs.iter().map(|r| r.0.to_owned()).collect(),
        metrics,
        markers: marker_spread(recs),
        clicks: Vec::new(),
        operator_scores,
    }
}

fn marker_spread(recs: &[(&str, &Reconstruction)]) -> Vec<MarkerSpread> {
    let Some((_, first)) = recs.first() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for track in &first.points {
        for f in 0..track.samples.len() {
            let xs: Vec<[f64; 3]> = recs
                .iter()
                .filter_map(|(_, r)| {
                    let t = r.points.iter().find(|t| t.name == track.name)?;
                    let s = t.samples.get(f)?;
                    (s.provenance == Provenance::Observed)
                        .then_some(s.xyz_mm)
                        .flatten()
                })
                .collect();
            if xs.is_empty() {
                continue;
            }
            let n = xs.len();
            let mean: [f64; 3] =
                std::array::from_fn(|a| xs.iter().map(|x| x[a]).sum::<f64>() / n as f64);
            let var: Option<[f64; 3]> = (n >= 2).then(|| {
                std::array::from_fn(|a| {
                    xs.iter().map(|x| (x[a] - mean[a]).powi(2)).sum::<f64>() / (n - 1) as f64
                })
            });
            out.push(MarkerSpread {
                point: track.name.clone(),
                frame: f + first.first_frame,
                n,
                mean_mm: mean,
                sd_mm: var.map(|v| v.map(f64::sqrt)),
                spread_mm: var.map(|v| v.iter().sum::<f64>().sqrt()),
            });
        }
    }
    out
}

/// Per point, frame and camera, the spread of the operators' clicks (module docs). Points are
/// matched by name; `first_frame` numbers the rows (1 for DLTdv files).
pub fn click_spread(clicks: &[(&str, &XyPoints)], first_frame: usize) -> Vec<ClickSpread> {
    let Some((_, first)) = clicks.first() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for name in &first.names {
        for f in 0..first.frames() {
            for c in 0..first.n_cameras {
                let uv: Vec<[f64; 2]> = clicks
                    .iter()
                    .filter_map(|(_, xy)| {
                        let p = xy.names.iter().position(|n| n == name)?;
                        (f < xy.frames() && c < xy.n_cameras)
                            .then(|| xy.get(f, p, c))
                            .flatten()
                            .map(|v| [v.x, v.y])
                    })
                    .collect();
                if uv.is_empty() {
                    continue;
                }
                let n = uv.len();
                let mean: [f64; 2] =
                    std::array::from_fn(|a| uv.iter().map(|x| x[a]).sum::<f64>() / n as f64);
                let var: Option<[f64; 2]> = (n >= 2).then(|| {
                    std::array::from_fn(|a| {
                        uv.iter().map(|x| (x[a] - mean[a]).powi(2)).sum::<f64>() / (n - 1) as f64
                    })
                });
                out.push(ClickSpread {
                    point: name.clone(),
                    frame: f + first_frame,
                    camera: c + 1,
                    n,
                    sd_px: var.map(|v| v.map(f64::sqrt)),
                    spread_px: var.map(|v| (v[0] + v[1]).sqrt()),
                });
            }
        }
    }
    out
}

fn num(x: Option<f64>) -> String {
    x.map(|x| format!("{}", x + 0.0)).unwrap_or_default()
}

impl Aggregate {
    /// The same aggregate with the operators' click spread ([`click_spread`]).
    pub fn with_clicks(mut self, clicks: &[(&str, &XyPoints)], first_frame: usize) -> Self {
        self.clicks = click_spread(clicks, first_frame);
        self
    }

    /// The pooled metrics as a tidy CSV:
    /// `wing,frame,direction,cut,metric,n,mean,sd,min,max,ci95_low,ci95_high`, one row per
    /// wing, frame, direction, cut and metric (cut in percent, units those of the metric
    /// named; empty where undefined).
    pub fn metrics_csv(&self) -> String {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record([
            "wing",
            "frame",
            "direction",
            "cut",
            "metric",
            "n",
            "mean",
            "sd",
            "min",
            "max",
            "ci95_low",
            "ci95_high",
        ])
        .expect("in memory");
        for m in &self.metrics {
            let s = &m.stats;
            let cut = (m.cut * 100.0 * 1e9).round() / 1e9;
            w.write_record([
                m.wing.clone(),
                m.frame.to_string(),
                m.direction.as_str().to_owned(),
                format!("{cut}"),
                m.metric.clone(),
                s.n.to_string(),
                num(Some(s.mean)),
                num(s.sd),
                num(Some(s.min)),
                num(Some(s.max)),
                num(s.ci95.map(|c| c[0])),
                num(s.ci95.map(|c| c[1])),
            ])
            .expect("in memory");
        }
        String::from_utf8(w.into_inner().expect("in memory")).expect("UTF-8")
    }

    /// The marker spread as CSV: `point,frame,n,mean_x_mm,mean_y_mm,mean_z_mm,sd_x_mm,
    /// sd_y_mm,sd_z_mm,spread_mm`.
    pub fn markers_csv(&self) -> String {
        let mut w = csv::Writer::from_writer(Vec::new());
        w.write_record([
            "point",
            "frame",
            "n",
            "mean_x_mm",
            "mean_y_mm",
            "mean_z_mm",
            "sd_x_mm",
            "sd_y_mm",
            "sd_z_mm",
            "spread_mm",
        ])
        .expect("in memory");
        for m in &self.markers {
            let sd = |a: usize| num(m.sd_mm.map(|s| s[a]));
            w.write_record([
                m.point.clone(),
                m.frame.to_string(),
                m.n.to_string(),
                num(Some(m.mean_mm[0])),
                num(Some(m.mean_mm[1])),
                num(Some(m.mean_mm[2])),
                sd(0),
                sd(1),
                sd(2),
                num(m.spread_mm),
            ])
            .expect("in memory");
        }
        String::from_utf8(w.into_inner().expect("in memory")).expect("UTF-8")
    }

    /// The statistics of `metric` at one wing, frame, direction and station, if any.
    pub fn stats(
        &self,
        wing: &str,
        frame: usize,
        direction: Direction,
        cut: f64,
        metric: &str,
    ) -> Option<&Stats> {
        self.metrics
            .iter()
            .find(|m| {
                m.wing == wing
                    && m.frame == frame
                    && m.direction == direction
                    && m.cut == cut
                    && m.metric == metric
            })
            .map(|m| &m.stats)
    }
}

#[cfg(test)]
mod tests;
