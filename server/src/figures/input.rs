//! What the figures draw: small, explicit structs with constructors from the measure types
//! (`nodus_recon::measure`), so a reconstruction or an aggregate across operators feeds them
//! through a thin adapter.
//!
//! # Time
//! Figs 6–8 run over one wing-beat in t/Γ (`measure::stroke`: t/Γ = 0 at the top reversal
//! that starts the downstroke, 1 at the next). A [`Window`] picks the beat; when the sequence
//! holds no complete beat, t/Γ is undefined (stroke.rs never extrapolates Γ), so the window
//! falls back to the whole sequence in frames and the figures say so on their x axis.
//!
//! # Views
//! - Fig 6, per cut χ_k: viewed along χ_k's normal ĉ with Ω's normal n up. A point p of S_k
//!   is drawn at (x, y) = ((p − X₀)·ĥ, (p − X₀)·n) with ĥ = ±ĉ × n, the sign chosen so that
//!   the start end (leading edge, or root) is on the left: looking from the root toward the
//!   tip or back, whichever puts the leading edge left. ĉ ⊥ n (metrics.rs), so ĥ is a unit
//!   vector in χ_k and the view is undistorted.
//! - Fig 9: viewed along −n from the dorsal side: (x, y) = ((p − X₀)·e₁, (p − X₀)·e₂), with
//!   e₁ root → tip and (e₁, e₂, n) right-handed, so n points at the viewer.
//!
//! # Units
//! mm, degrees, t/Γ a fraction; camber ratio dimensionless.

use std::collections::BTreeMap;

use nalgebra::Vector3;
use nodus_recon::measure::{
    CutMetrics, CutSpread, Direction, MetricsSpread, Plane, ReversalKind, Stroke, WingMetrics,
};

/// The quantity of a time-series figure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// h_k/|C_k| (Fig 7).
    CamberRatio,
    /// α_k, degrees (Fig 8).
    Twist,
}

impl Metric {
    /// The metric's value in one cut.
    pub fn of(self, cut: &CutMetrics) -> f64 {
        match self {
            Metric::CamberRatio => cut.camber_ratio,
            Metric::Twist => cut.twist_deg,
        }
    }

    /// The metric's posterior s.d. in one cut's spread.
    pub fn sd_of(self, spread: &CutSpread) -> f64 {
        match self {
            Metric::CamberRatio => spread.camber_ratio_sd,
            Metric::Twist => spread.twist_sd_deg,
        }
    }

    /// Whether the markers see the metric in one cut ([`CutSpread`]'s flags).
    pub fn identifiable_in(self, spread: &CutSpread) -> bool {
        match self {
            Metric::CamberRatio => spread.camber_identifiable(),
            Metric::Twist => spread.twist_identifiable(),
        }
    }
}

/// What the time axis of a figure is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimeAxis {
    /// t/Γ within one wing-beat, 0 … 1.
    StrokeFraction,
    /// Frame numbers (no complete wing-beat in the sequence).
    Frame,
}

/// The stretch of a sequence a figure covers and how its frames map to the time axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Window {
    pub axis: TimeAxis,
    /// Time of each sequence index in the window (t/Γ or frame number), ascending.
    pub times: BTreeMap<usize, f64>,
    /// The stroke reversals inside the window, on the time axis (dashed in Figs 7–8). For a
    /// beat these are the bottom reversals strictly between 0 and 1 (the top ones are the
    /// axis' ends).
    pub reversals: Vec<f64>,
    /// The time range the axis spans.
    pub range: (f64, f64),
}

impl Window {
    /// The first complete wing-beat of `stroke`, or the whole sequence in frames when there
    /// is none. `first_frame` is the frame number of sequence index 0.
    pub fn from_stroke(stroke: &Stroke, first_frame: usize) -> Self {
        let beats = stroke.frames.iter().filter_map(|f| {
            f.t_over_period?;
            f.wingbeat
        });
        match beats.min() {
            Some(b) => Self::beat(stroke, b).expect("a beat with t/Γ is complete"),
            None => Self::frames(stroke, first_frame),
        }
    }

    /// Wing-beat `b` (counted from the first top reversal), if it is complete.
    pub fn beat(stroke: &Stroke, b: usize) -> Option<Self> {
        let tops: Vec<f64> = stroke
            .reversals
            .iter()
            .filter(|r| r.kind == ReversalKind::Top)
            .map(|r| r.time_frames)
            .collect();
        let (start, end) = (*tops.get(b)?, *tops.get(b + 1)?);
        let times: BTreeMap<usize, f64> = stroke
            .frames
            .iter()
            .enumerate()
            .filter(|(_, f)| f.wingbeat == Some(b))
            .filter_map(|(i, f)| Some((i, f.t_over_period?)))
            .collect();
        let reversals = stroke
            .reversals
            .iter()
            .filter(|r| r.time_frames > start && r.time_frames < end)
            .map(|r| (r.time_frames - start) / (end - start))
            .collect();
        Some(Self {
            axis: TimeAxis::StrokeFraction,
            times,
            reversals,
            range: (0.0, 1.0),
        })
    }

    /// The whole sequence, timed in frame numbers from `first_frame`.
    pub fn frames(stroke: &Stroke, first_frame: usize) -> Self {
        let n = stroke.frames.len();
        let at = |i: f64| first_frame as f64 + i;
        Self {
            axis: TimeAxis::Frame,
            times: (0..n).map(|i| (i, at(i as f64))).collect(),
            reversals: stroke.reversals.iter().map(|r| at(r.time_frames)).collect(),
            range: (at(0.0), at(n.saturating_sub(1).max(1) as f64)),
        }
    }

    /// The time of sequence index `index`, if it is in the window.
    pub fn time(&self, index: usize) -> Option<f64> {
        self.times.get(&index).copied()
    }

    /// Per target time, the sequence index in the window nearest to it (duplicates dropped,
    /// in target order). Targets are on the window's axis; with [`TimeAxis::Frame`] they are
    /// read as fractions of the window's range.
    pub fn nearest(&self, targets: &[f64]) -> Vec<usize> {
        let mut out: Vec<usize> = Vec::new();
        for &target in targets {
            let goal = match self.axis {
                TimeAxis::StrokeFraction => target,
                TimeAxis::Frame => self.range.0 + target * (self.range.1 - self.range.0),
            };
            let best = self
                .times
                .iter()
                .min_by(|a, b| (a.1 - goal).abs().total_cmp(&(b.1 - goal).abs()))
                .map(|(&i, _)| i);
            if let Some(i) = best.filter(|i| !out.contains(i)) {
                out.push(i);
            }
        }
        out
    }
}

/// The paper's Fig 6 instants: t/Γ = 0, 1/8, … 7/8.
pub const EIGHTHS: [f64; 8] = [0.0, 0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875];

/// One point of a time series: a value, and its s.d. (across operators for an aggregate,
/// the posterior's for one reconstruction).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeriesPoint {
    /// On the window's time axis (t/Γ or frame).
    pub t: f64,
    pub value: f64,
    pub sd: Option<f64>,
    /// False when the markers do not see the value (drawn hollow, never as a confident
    /// point).
    pub identifiable: bool,
}

/// One line of Fig 7 or 8: one cut station through time.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeSeries {
    /// k as a fraction.
    pub station: f64,
    /// The legend text, "10 %".
    pub label: String,
    /// Ascending in t; frames where the cut is missing are absent (a gap, not a zero).
    pub points: Vec<SeriesPoint>,
}

/// One value of one cut at one frame, the unit the constructors group into series.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub direction: Direction,
    /// k as a fraction.
    pub station: f64,
    /// Sequence index of the frame (the stroke's frame index).
    pub index: usize,
    pub value: f64,
    /// Sample s.d. across operators for an aggregate, the posterior s.d. for one
    /// reconstruction.
    pub sd: Option<f64>,
    /// False when the markers do not see the value.
    pub identifiable: bool,
}

/// The input of Fig 7 (camber ratio) or Fig 8 (twist): both directions of one wing.
#[derive(Debug, Clone, PartialEq)]
pub struct StrokeSeries {
    pub wing: String,
    pub metric: Metric,
    pub axis: TimeAxis,
    pub range: (f64, f64),
    /// Reversals to dash, on the time axis.
    pub reversals: Vec<f64>,
    /// Panel A, one series per station, ascending.
    pub chordwise: Vec<TimeSeries>,
    /// Panel B.
    pub spanwise: Vec<TimeSeries>,
    /// For an aggregate, how many operators it spans (the caption says "mean ± s.d., n = …").
    pub operators: Option<usize>,
    /// The s.d.s are one reconstruction's posterior, drawn as a band around each line (an
    /// aggregate's spread across operators is drawn as error bars).
    pub band: bool,
}

impl StrokeSeries {
    /// Groups `samples` into one series per direction and station, keeping those inside
    /// `window`. Stations equal to 0.1 % are the same station.
    pub fn from_samples(
        wing: &str,
        metric: Metric,
        window: &Window,
        samples: impl IntoIterator<Item = Sample>,
    ) -> Self {
        // Key stations in tenths of a percent so that 0.30000000000000004 and 0.3 agree.
        let mut groups: BTreeMap<(u8, i64), TimeSeries> = BTreeMap::new();
        for s in samples {
            let Some(t) = window.time(s.index) else {
                continue;
            };
            if !s.value.is_finite() {
                continue;
            }
            let dir = match s.direction {
                Direction::Chordwise => 0,
                Direction::Spanwise => 1,
            };
            let key = (dir, (s.station * 1000.0).round() as i64);
            groups
                .entry(key)
                .or_insert_with(|| TimeSeries {
                    station: s.station,
                    label: super::style::station_label(s.station),
                    points: Vec::new(),
                })
                .points
                .push(SeriesPoint {
                    t,
                    value: s.value,
                    sd: s.sd.filter(|v| v.is_finite()),
                    identifiable: s.identifiable,
                });
        }
        let mut chordwise = Vec::new();
        let mut spanwise = Vec::new();
        for ((dir, _), mut series) in groups {
            series.points.sort_by(|a, b| a.t.total_cmp(&b.t));
            if dir == 0 {
                chordwise.push(series);
            } else {
                spanwise.push(series);
            }
        }
        Self {
            wing: wing.to_owned(),
            metric,
            axis: window.axis,
            range: window.range,
            reversals: window.reversals.clone(),
            chordwise,
            spanwise,
            operators: None,
            band: false,
        }
    }

    /// One reconstruction's metrics: `frames` gives (sequence index, metrics, their posterior
    /// spread if drawn) for the frames that were measured; missing cuts are gaps. With a
    /// spread, the series carries each cut's posterior s.d. (drawn as a band) and its
    /// identifiability.
    pub fn from_metrics<'a>(
        wing: &str,
        metric: Metric,
        window: &Window,
        frames: impl IntoIterator<Item = (usize, &'a WingMetrics, Option<&'a MetricsSpread>)>,
    ) -> Self {
        let samples = frames.into_iter().flat_map(|(index, m, spread)| {
            let spreads: Vec<Option<&CutSpread>> =
                spread.map(|s| s.cuts().collect()).unwrap_or_default();
            m.chordwise
                .iter()
                .chain(&m.spanwise)
                .enumerate()
                .filter_map(move |(i, cut)| {
                    let r = cut.result.as_ref().ok()?;
                    let sp = spreads.get(i).copied().flatten();
                    Some(Sample {
                        direction: cut.direction,
                        station: cut.station,
                        index,
                        value: metric.of(r),
                        sd: sp.map(|s| metric.sd_of(s)),
                        identifiable: sp.is_none_or(|s| metric.identifiable_in(s)),
                    })
                })
        });
        let mut series = Self::from_samples(wing, metric, window, samples);
        series.band = series.has_error_bars();
        series
    }

    /// Whether any point is flagged not identifiable.
    pub fn has_unidentifiable(&self) -> bool {
        self.chordwise
            .iter()
            .chain(&self.spanwise)
            .any(|s| s.points.iter().any(|p| !p.identifiable))
    }

    /// Whether any point carries an s.d. (an aggregate's, or a reconstruction's posterior).
    pub fn has_error_bars(&self) -> bool {
        self.chordwise
            .iter()
            .chain(&self.spanwise)
            .any(|s| s.points.iter().any(|p| p.sd.is_some()))
    }
}

/// One camber line S_k in its own cut plane's view (module docs, Views).
#[derive(Debug, Clone, PartialEq)]
pub struct CamberLine {
    /// k as a fraction.
    pub station: f64,
    /// (across, height above Ω) in mm, from the start (leading or root) end.
    pub points: Vec<[f64; 2]>,
}

impl CamberLine {
    /// S_k of `cut`, seen along its cut normal with `plane`'s normal up.
    pub fn view(station: f64, plane: &Plane, cut: &CutMetrics) -> Self {
        let n = Vector3::from(plane.normal);
        let c = Vector3::from(cut.plane.normal);
        let x0 = Vector3::from(plane.centroid);
        let mut h = c.cross(&n);
        if h.norm() > 0.0 {
            h.normalize_mut();
        }
        let coords = |p: &[f64; 3]| {
            let d = Vector3::from(*p) - x0;
            [d.dot(&h), d.dot(&n)]
        };
        let mut points: Vec<[f64; 2]> = cut.camber_line.iter().map(coords).collect();
        if let (Some(a), Some(b)) = (points.first(), points.last())
            && a[0] > b[0]
        {
            for p in &mut points {
                p[0] = -p[0];
            }
        }
        Self { station, points }
    }
}

/// One panel of Fig 6: every measured cut of one direction at one instant.
#[derive(Debug, Clone, PartialEq)]
pub struct CamberPanel {
    /// On the window's time axis.
    pub t: f64,
    pub lines: Vec<CamberLine>,
}

/// The input of Fig 6: panels per instant, (A) chord-wise and (B) span-wise cuts.
#[derive(Debug, Clone, PartialEq)]
pub struct CamberLines {
    pub wing: String,
    pub axis: TimeAxis,
    pub chordwise: Vec<CamberPanel>,
    pub spanwise: Vec<CamberPanel>,
}

impl CamberLines {
    /// The frames of `window` nearest to `targets` (e.g. [`EIGHTHS`]), from one
    /// reconstruction's metrics; `frames` gives (sequence index, metrics).
    pub fn from_metrics<'a>(
        wing: &str,
        window: &Window,
        frames: impl IntoIterator<Item = (usize, &'a WingMetrics)>,
        targets: &[f64],
    ) -> Self {
        let by_index: BTreeMap<usize, &WingMetrics> = frames
            .into_iter()
            .filter(|(i, _)| window.time(*i).is_some())
            .collect();
        let measured = Window {
            times: window
                .times
                .iter()
                .filter(|(i, _)| by_index.contains_key(i))
                .map(|(&i, &t)| (i, t))
                .collect(),
            ..window.clone()
        };
        let mut chordwise = Vec::new();
        let mut spanwise = Vec::new();
        for index in measured.nearest(targets) {
            let m = by_index[&index];
            let t = measured.times[&index];
            let panel = |cuts: &[nodus_recon::measure::Cut]| CamberPanel {
                t,
                lines: cuts
                    .iter()
                    .filter_map(|c| {
                        Some(CamberLine::view(
                            c.station,
                            &m.plane,
                            c.result.as_ref().ok()?,
                        ))
                    })
                    .collect(),
            };
            chordwise.push(panel(&m.chordwise));
            spanwise.push(panel(&m.spanwise));
        }
        Self {
            wing: wing.to_owned(),
            axis: window.axis,
            chordwise,
            spanwise,
        }
    }
}

/// One panel of Fig 9: a triangulated wing flattened onto Ω with each vertex's signed
/// distance to Ω.
#[derive(Debug, Clone, PartialEq)]
pub struct DistancePanel {
    /// "minimum twist, t/Γ = 0.46".
    pub caption: String,
    /// (e₁, e₂) coordinates in Ω about X₀ (mm).
    pub points: Vec<[f64; 2]>,
    /// Signed distance to Ω per vertex (mm, + dorsal).
    pub distance_mm: Vec<f64>,
    pub triangles: Vec<[usize; 3]>,
}

impl DistancePanel {
    /// The surface `positions`/`triangles` seen along Ω's normal (module docs, Views).
    pub fn new(
        caption: &str,
        plane: &Plane,
        positions: &[[f64; 3]],
        triangles: &[[usize; 3]],
    ) -> Self {
        let x0 = Vector3::from(plane.centroid);
        let [e1, e2] = plane.axes.map(Vector3::from);
        let n = Vector3::from(plane.normal);
        let (points, distance_mm) = positions
            .iter()
            .map(|p| {
                let d = Vector3::from(*p) - x0;
                ([d.dot(&e1), d.dot(&e2)], d.dot(&n))
            })
            .unzip();
        Self {
            caption: caption.to_owned(),
            points,
            distance_mm,
            triangles: triangles.to_vec(),
        }
    }
}

/// The input of Fig 9: one or more instants of one wing on a shared colour scale.
#[derive(Debug, Clone, PartialEq)]
pub struct DistanceMap {
    pub wing: String,
    pub panels: Vec<DistancePanel>,
}

/// The colour scale's half-range when every distance is (numerically) zero, so that the scale
/// stays defined and a flat wing is drawn in the middle colour (mm).
pub const FLAT_LIMIT_MM: f64 = 1e-3;

impl DistanceMap {
    /// The colour bar's symmetric limit L: the colour scale is [−L, L] with L = max |d| over
    /// all panels' vertices (or [`FLAT_LIMIT_MM`] if that is smaller).
    pub fn limit_mm(&self) -> f64 {
        self.max_abs_mm().max(FLAT_LIMIT_MM)
    }

    /// max |d| over all panels' vertices (mm).
    pub fn max_abs_mm(&self) -> f64 {
        self.panels
            .iter()
            .flat_map(|p| &p.distance_mm)
            .filter(|d| d.is_finite())
            .fold(0.0f64, |m, d| m.max(d.abs()))
    }
}

/// The spread of chord-wise twist max α_k − min α_k of one wing-frame (degrees), the
/// "amount of twist" Fig 9 picks its instants by; `None` with fewer than two cuts.
pub fn twist_spread_deg(m: &WingMetrics) -> Option<f64> {
    let alphas: Vec<f64> = m
        .chordwise
        .iter()
        .filter_map(|c| c.result.as_ref().ok().map(|r| r.twist_deg))
        .collect();
    if alphas.len() < 2 {
        return None;
    }
    let lo = alphas.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = alphas.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    Some(hi - lo)
}

/// One measured wing-frame with the surface it was measured on (Fig 9 needs the mesh).
#[derive(Debug, Clone, Copy)]
pub struct FrameInput<'a> {
    /// Sequence index (the stroke's frame index).
    pub index: usize,
    pub metrics: &'a WingMetrics,
    /// The metrics' posterior s.d. and identifiability, when drawn.
    pub spread: Option<&'a MetricsSpread>,
    /// The smooth surface's vertices (mm) and triangles, as measured.
    pub positions: &'a [[f64; 3]],
    pub triangles: &'a [[usize; 3]],
}

impl DistanceMap {
    /// The paper's two instants (Fig 9 A/B): the frames of `window` with the least and the
    /// most chord-wise twist spread ([`twist_spread_deg`]); one panel if they coincide, none
    /// if no frame has two measured cuts.
    pub fn twist_extremes(wing: &str, window: &Window, frames: &[FrameInput]) -> Self {
        let scored: Vec<(&FrameInput, f64, f64)> = frames
            .iter()
            .filter_map(|f| Some((f, window.time(f.index)?, twist_spread_deg(f.metrics)?)))
            .collect();
        let pick = |better: fn(f64, f64) -> bool| {
            scored
                .iter()
                .copied()
                .reduce(|a, b| if better(b.2, a.2) { b } else { a })
        };
        let when = |t: f64| match window.axis {
            TimeAxis::StrokeFraction => format!("t/Γ = {t:.2}"),
            TimeAxis::Frame => format!("frame {t:.0}"),
        };
        let mut panels = Vec::new();
        let lo = pick(|b, a| b < a);
        let hi = pick(|b, a| b > a);
        if let Some((f, t, spread)) = lo {
            panels.push(DistancePanel::new(
                &format!(
                    "(A) least twist: {}, chord-wise twist spread {spread:.1}°",
                    when(t)
                ),
                &f.metrics.plane,
                f.positions,
                f.triangles,
            ));
        }
        if let (Some((f, t, spread)), Some(l)) = (hi, lo)
            && f.index != l.0.index
        {
            panels.push(DistancePanel::new(
                &format!(
                    "(B) most twist: {}, chord-wise twist spread {spread:.1}°",
                    when(t)
                ),
                &f.metrics.plane,
                f.positions,
                f.triangles,
            ));
        }
        Self {
            wing: wing.to_owned(),
            panels,
        }
    }
}
