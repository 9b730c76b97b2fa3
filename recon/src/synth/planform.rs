//! Wing planforms from a beta chord distribution, the marker grid on them and their templates.
//!
//! # Model (science.md §3.2, §4.3 item 5)
//! With r̂ = ξ/R (ξ along the span from the hinge, mm), the chord is a beta density matched to
//! the first two span-wise moments r̂₁, r̂₂ of the wing area (Ellington 1984):
//!
//! ```text
//! k = r̂₁(1 − r̂₁)/(r̂₂² − r̂₁²) − 1,  p = r̂₁·k,  q = (1 − r̂₁)·k
//! c(r̂) = c_mid · r̂^(p−1)(1 − r̂)^(q−1) / 0.5^(p+q−2)          (so c(0.5) = c_mid)
//! ```
//!
//! plus, as design choices [A]: a short root chord c_root·(1 − r̂/0.1)² over r̂ < 0.1 (the
//! hinge has a width), and on the hindwing the anal lobe Δc = 0.35·c_mid·exp(−((r̂−0.12)/0.08)²)
//! on the trailing edge (not renormalised, so its r̂₁ ends slightly below 0.45). The leading
//! edge bows forward: y_LE(ξ) = −0.03·c̄·sin(πr̂), c̄ the mean chord; the trailing edge is
//! y_TE = y_LE + c. Template frame: x = ξ root → tip, y toward the trailing edge, z dorsal (mm).
//! The beta tip (1 − r̂)^(q−1) with q − 1 ≈ 0.3 is already blunt, so no extra tip rounding.
//!
//! Markers sit on the paper's grid: stations ξ_i = ξ₀ + 5.3·i mm, rows η_j = η₀ + 3.6·j mm
//! from the leading edge, kept while η_j ≤ c(ξ_i) − margin; optionally a few trailing-edge
//! markers (η = c − 0.2 mm) at the stations with the widest gap behind the last row. The
//! defaults give 16 markers per wing (paper: 15–16).
//!
//! The template ([`Planform::template`]) is a cage whose boundary is the outline itself
//! (leading and trailing edge, hinge, a short tip edge), with outline columns between the
//! marker stations; its flat limit surface covers the planform to 0.9 % (forewing) and
//! 1.5 % (hindwing, at the anal lobe's root) of its area, where the marker-only cage
//! left 6–7 % uncovered (a 0.2 mm strip along the whole leading edge, the trailing edge
//! between stations, the root and the tip).
//!
//! # References
//! - Koehler et al. (2012): R_fore 35.03 mm, R_hind 33.21 mm, mid-span chords 7.39 / 9.21 mm,
//!   5.3 × 3.6 mm marker grid [P].
//! - Wakeling (1997), Odonatologica 26:35, *L. quadrimaculata* r̂₁, r̂₂ (fore 0.508, 0.572;
//!   hind 0.452, 0.525) [V, science.md §3.1].
//! - Ellington (1984), Phil. Trans. R. Soc. B 305:17 (beta-function planforms) [R].

use crate::template::{CageVertex, Template, TemplateError};

/// Span-wise grid spacing of the ink markers, mm (Koehler et al. 2012).
pub const MARKER_SPAN_STEP_MM: f64 = 5.3;
/// Chord-wise grid spacing of the ink markers, mm (Koehler et al. 2012).
pub const MARKER_CHORD_STEP_MM: f64 = 3.6;
/// Largest span-wise distance between two template columns, mm ([`Planform::template`]):
/// two outline columns between marker stations 5.3 mm apart, so that the cage's cubic
/// boundary curves follow the curved root, anal lobe and tip of the outline between them.
/// (With one, 2.7 mm apart, the interpolating solve folds faces along the thin edge strips.)
pub const OUTLINE_STEP_MM: f64 = 1.8;
/// The tip column sits this far inside the span, mm ([`Planform::template`]): the beta
/// chord there is still ≈ 1.7 mm (forewing), so the tip edge is short.
pub const TIP_INSET_MM: f64 = 0.5;
/// A marker this close to the leading or trailing edge stands for it: no outline point is
/// added beside it, mm ([`Planform::template`]).
pub const EDGE_EPS_MM: f64 = 0.05;
/// A marker nearer than this to an edge point gets a helper vertex on its other side, mm
/// (`Planform::station_column`).
pub const HELPER_TRIGGER_MM: f64 = 0.5;
/// The largest distance from a marker to its helper vertex, mm (`Planform::station_column`).
pub const HELPER_MAX_OFFSET_MM: f64 = 1.0;
/// Ink marker diameter, mm (Dong, Tecplot article; science.md §1.1).
pub const MARKER_DIAMETER_MM: f64 = 0.5;

/// A wing outline and its marker layout.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Planform {
    /// R, hinge to tip, mm.
    pub span_mm: f64,
    /// c(0.5), mm.
    pub chord_mid_mm: f64,
    /// First and second moments of area r̂₁, r̂₂ the beta chord is matched to.
    pub r1: f64,
    pub r2: f64,
    /// Chord at the hinge, mm [A].
    pub root_chord_mm: f64,
    /// Whether the hindwing anal lobe is added.
    pub anal_lobe: bool,
    /// First marker station ξ₀ and first row η₀, mm.
    pub marker_xi0_mm: f64,
    pub marker_eta0_mm: f64,
    /// A grid row is kept while η ≤ c − margin, mm.
    pub marker_margin_mm: f64,
    /// Number of extra trailing-edge markers.
    pub trailing_markers: usize,
}

/// A marker's place on the flat wing: span-wise ξ and chord-wise η from the leading edge, mm.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MarkerSpot {
    pub name: String,
    pub xi_mm: f64,
    pub eta_mm: f64,
    /// Station (column) index along the span.
    pub station: usize,
}

impl Planform {
    /// The forewing of the paper's *E. simplicicollis* with *L. quadrimaculata* moments.
    pub fn forewing() -> Self {
        Self {
            span_mm: 35.03,
            chord_mid_mm: 7.39,
            r1: 0.508,
            r2: 0.572,
            root_chord_mm: 1.0,
            anal_lobe: false,
            marker_xi0_mm: 2.0,
            marker_eta0_mm: 0.2,
            marker_margin_mm: 0.2,
            trailing_markers: 2,
        }
    }

    /// The hindwing (broad base from the anal lobe).
    pub fn hindwing() -> Self {
        Self {
            span_mm: 33.21,
            chord_mid_mm: 9.21,
            r1: 0.452,
            r2: 0.525,
            root_chord_mm: 1.0,
            anal_lobe: true,
            marker_xi0_mm: 2.0,
            marker_eta0_mm: 0.2,
            marker_margin_mm: 0.8,
            trailing_markers: 0,
        }
    }

    /// Beta exponents (p, q) from r̂₁, r̂₂ (module docs).
    pub fn beta_pq(&self) -> (f64, f64) {
        let k = self.r1 * (1.0 - self.r1) / (self.r2 * self.r2 - self.r1 * self.r1) - 1.0;
        (self.r1 * k, (1.0 - self.r1) * k)
    }

    /// The chord c(ξ), mm; 0 outside [0, R].
    pub fn chord(&self, xi_mm: f64) -> f64 {
        let r = xi_mm / self.span_mm;
        if !(0.0..=1.0).contains(&r) {
            return 0.0;
        }
        let (p, q) = self.beta_pq();
        let mut c = if r > 0.0 && r < 1.0 {
            self.chord_mid_mm * r.powf(p - 1.0) * (1.0 - r).powf(q - 1.0) / 0.5f64.powf(p + q - 2.0)
        } else {
            0.0
        };
        if r < 0.1 {
            c += self.root_chord_mm * (1.0 - r / 0.1).powi(2);
        }
        if self.anal_lobe {
            c += 0.35 * self.chord_mid_mm * (-((r - 0.12) / 0.08).powi(2)).exp();
        }
        c
    }

    /// Mean chord c̄ = (1/R)∫c dξ, mm (midpoint rule, 2000 intervals: the integrand is smooth
    /// except for integrable r̂^0.1…0.3 cusps at the ends, where the rule still converges).
    pub fn mean_chord_mm(&self) -> f64 {
        let n = 2000;
        (0..n)
            .map(|i| self.chord((i as f64 + 0.5) / n as f64 * self.span_mm))
            .sum::<f64>()
            / n as f64
    }

    /// Area ∫c dξ, mm².
    pub fn area_mm2(&self) -> f64 {
        self.mean_chord_mm() * self.span_mm
    }

    /// Leading-edge y (mm, template frame): a slight forward bow −0.03·c̄·sin(πξ/R).
    pub fn leading_edge_y(&self, xi_mm: f64) -> f64 {
        self.leading_edge_y_with_mean_chord(xi_mm, self.mean_chord_mm())
    }

    /// [`Planform::leading_edge_y`] with c̄ = [`Planform::mean_chord_mm`] given (computed once).
    pub fn leading_edge_y_with_mean_chord(&self, xi_mm: f64, mean_chord_mm: f64) -> f64 {
        -0.03 * mean_chord_mm * (std::f64::consts::PI * xi_mm / self.span_mm).sin()
    }

    /// The markers, station by station from the root, leading edge first; marker `k`
    /// (0-based, in that order) is called `name(k)`.
    pub fn markers(&self, name: impl Fn(usize) -> String) -> Vec<MarkerSpot> {
        let mut stations: Vec<Vec<f64>> = Vec::new();
        let mut xis = Vec::new();
        let mut xi = self.marker_xi0_mm;
        while xi <= self.span_mm - 0.5 {
            let c = self.chord(xi);
            let mut rows = Vec::new();
            let mut eta = self.marker_eta0_mm;
            while eta <= c - self.marker_margin_mm {
                rows.push(eta);
                eta += MARKER_CHORD_STEP_MM;
            }
            if !rows.is_empty() {
                stations.push(rows);
                xis.push(xi);
            }
            xi += MARKER_SPAN_STEP_MM;
        }
        // Trailing-edge markers where the gap behind the last grid row is widest (ties: the
        // station nearer the root).
        let te = |i: usize| self.chord(xis[i]) - 0.2;
        let mut gaps: Vec<(usize, f64)> = (0..stations.len())
            .map(|i| (i, te(i) - stations[i].last().copied().unwrap_or(0.0)))
            .collect();
        gaps.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        for &(i, gap) in gaps.iter().take(self.trailing_markers) {
            if gap > 0.5 * MARKER_CHORD_STEP_MM {
                stations[i].push(te(i));
            }
        }
        let mut out = Vec::new();
        for (s, rows) in stations.iter().enumerate() {
            for &eta in rows {
                out.push(MarkerSpot {
                    name: name(out.len()),
                    xi_mm: xis[s],
                    eta_mm: eta,
                    station: s,
                });
            }
        }
        out
    }

    /// The root marker (leading-edge marker of the first station) and the tip marker
    /// (leading-edge marker of the last station).
    pub fn root_and_tip(markers: &[MarkerSpot]) -> (String, String) {
        let root = markers.first().map(|m| m.name.clone()).unwrap_or_default();
        let last_station = markers.last().map(|m| m.station).unwrap_or(0);
        let tip = markers
            .iter()
            .find(|m| m.station == last_station)
            .map(|m| m.name.clone())
            .unwrap_or_default();
        (root, tip)
    }

    /// The wing's template on `markers` (as made by [`Planform::markers`], whose names it
    /// keeps): columns of cage vertices from root to tip, zipped by
    /// [`Template::from_columns`] and solved by [`Template::into_interpolating`] so that each
    /// marker is the **limit point** of its control vertex on the flat wing and each other
    /// vertex's limit point is its given point. The cage's boundary is the wing's outline
    /// (geometry.md §2.3: "extra control vertices only where the outline needs them"):
    /// - one column per marker station ([`Planform::station_column`]): its markers between
    ///   the leading-edge point (η = 0) and the trailing-edge point (η = c), with a helper
    ///   vertex beside a marker that sits close to an edge;
    /// - the hinge column (ξ = 0) at the first station's chord fractions;
    /// - outline columns wherever two columns would be more than [`OUTLINE_STEP_MM`] apart,
    ///   evenly spaced, at the neighbours' chord fractions (blended where both have as many
    ///   points, else the longer one's), so that the boundary curves follow the root, the
    ///   anal lobe and the tip between marker stations;
    /// - the tip column at ξ = R − [`TIP_INSET_MM`], the last column's fractions again: its
    ///   edges are the `tip` boundary (the beta tip is blunt, so a short tip edge follows it
    ///   better than a fan to one apex point).
    ///
    /// # Errors
    /// Only if `markers` is empty or repeats a name (see [`Template::from_columns`]), or the
    /// solve folds a face ([`Template::into_interpolating`]); the built-in planforms do neither.
    pub fn template(&self, name: &str, markers: &[MarkerSpot]) -> Result<Template, TemplateError> {
        let (root, tip) = Self::root_and_tip(markers);
        let c_bar = self.mean_chord_mm();
        let point = |xi: f64, eta: f64, marker: Option<String>| CageVertex {
            xy: [xi, self.leading_edge_y_with_mean_chord(xi, c_bar) + eta],
            marker,
        };
        let outline = |xi: f64, fractions: &[f64]| Column {
            xi,
            fractions: fractions.to_vec(),
            vertices: fractions
                .iter()
                .map(|&f| point(xi, f * self.chord(xi), None))
                .collect(),
        };
        let mut columns: Vec<Column> = Vec::new();
        // Appends `next` after outline columns that keep neighbours ≤ OUTLINE_STEP_MM apart.
        let push = |columns: &mut Vec<Column>, next: Column| {
            if let Some(prev) = columns.last().cloned() {
                let extra = ((next.xi - prev.xi) / OUTLINE_STEP_MM).ceil() as usize;
                for k in 1..extra {
                    let t = k as f64 / extra as f64;
                    let fractions = blend(&prev.fractions, &next.fractions, t);
                    columns.push(outline(prev.xi + t * (next.xi - prev.xi), &fractions));
                }
            }
            columns.push(next);
        };
        let n_stations = markers.last().map_or(0, |m| m.station + 1);
        for s in 0..n_stations {
            let at: Vec<&MarkerSpot> = markers.iter().filter(|m| m.station == s).collect();
            let (xi, etas) = self.station_column(&at);
            let c = self.chord(xi);
            let next = Column {
                xi,
                fractions: etas.iter().map(|e| e.0 / c).collect(),
                vertices: etas.into_iter().map(|(eta, m)| point(xi, eta, m)).collect(),
            };
            if columns.is_empty() {
                columns.push(outline(0.0, &next.fractions));
            }
            push(&mut columns, next);
        }
        if let Some(last) = columns.last().cloned() {
            push(
                &mut columns,
                outline(self.span_mm - TIP_INSET_MM, &last.fractions),
            );
        }
        let columns: Vec<Vec<CageVertex>> = columns.into_iter().map(|c| c.vertices).collect();
        Template::from_columns(name, &columns, &root, &tip)?.into_interpolating()
    }

    /// The chord-wise points (η mm, marker name) of one station's column, leading edge
    /// first: the leading-edge point (η = 0) and trailing-edge point (η = c) unless a marker
    /// lies within [`EDGE_EPS_MM`] of them, the station's markers, and a helper vertex next
    /// to each marker that sits a distance d < [`HELPER_TRIGGER_MM`] from an edge point,
    /// h = min(5d, [`HELPER_MAX_OFFSET_MM`]) from it on its other side (when the neighbour
    /// there is farther than 6d).
    ///
    /// Why the helper: a regular interior vertex's limit point is
    /// (16v + 4Σ edge neighbours + Σ face neighbours)/36 (geometry.md §1.5). For a marker at
    /// distance d from the edge whose other chord-wise neighbour is h away, making its limit
    /// point the marker puts its control vertex at (36d − 6h)/24 from the edge: outside the
    /// wing, and the cage folded, once h > 6d (1.2 mm for the 0.2 mm leading-edge row, where
    /// the next marker row is 3.6 mm away). At h = 5d the control vertex sits d/4 inside; the
    /// cap keeps a helper beside a marker that is farther from its edge (the forewing's last
    /// station: d = 0.46 mm, where h = 2.3 mm folds the irregular tip faces and 1 mm does
    /// not).
    fn station_column(&self, at: &[&MarkerSpot]) -> (f64, Vec<(f64, Option<String>)>) {
        let xi = at[0].xi_mm;
        let c = self.chord(xi);
        let helper = |d: f64| (5.0 * d).min(HELPER_MAX_OFFSET_MM);
        let mut etas: Vec<(f64, Option<String>)> = Vec::new();
        let first = at[0].eta_mm;
        let last = at[at.len() - 1].eta_mm;
        if first > EDGE_EPS_MM {
            etas.push((0.0, None));
        }
        for (k, m) in at.iter().enumerate() {
            let prev = if k == 0 { 0.0 } else { at[k - 1].eta_mm };
            let next = at.get(k + 1).map_or(c, |n| n.eta_mm);
            // Close to the trailing edge: a helper before the marker.
            let d = c - m.eta_mm;
            if k + 1 == at.len()
                && d > EDGE_EPS_MM
                && d < HELPER_TRIGGER_MM
                && m.eta_mm - prev > 6.0 * d
            {
                etas.push((m.eta_mm - helper(d), None));
            }
            etas.push((m.eta_mm, Some(m.name.clone())));
            // Close to the leading edge: a helper after the marker.
            let d = m.eta_mm;
            if k == 0 && d > EDGE_EPS_MM && d < HELPER_TRIGGER_MM && next - m.eta_mm > 6.0 * d {
                etas.push((m.eta_mm + helper(d), None));
            }
        }
        if c - last > EDGE_EPS_MM {
            etas.push((c, None));
        }
        (xi, etas)
    }
}

/// One template column under construction: its span station ξ (mm), the chord fractions
/// η/c of its points and the points themselves.
#[derive(Clone)]
struct Column {
    xi: f64,
    fractions: Vec<f64>,
    vertices: Vec<CageVertex>,
}

/// Chord fractions of an outline column `t` of the way from a column with fractions `a` to
/// one with `b`: blended where both have as many points, else the longer one's, so that a
/// thin strip along an edge stays as thin.
fn blend(a: &[f64], b: &[f64], t: f64) -> Vec<f64> {
    if a.len() == b.len() {
        a.iter()
            .zip(b)
            .map(|(x, y)| (1.0 - t) * x + t * y)
            .collect()
    } else if a.len() > b.len() {
        a.to_vec()
    } else {
        b.to_vec()
    }
}
