//! Wing planforms from a beta chord distribution, the marker layouts on them and their
//! templates.
//!
//! # Model (docs/method.md, "Synthetic trials"; the marker layouts as revised by issue 18)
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
//! # Markers
//! The paper's wings carry 15 (fore) and 16 (hind) ink dots of ≈ 0.5 mm "in a grid pattern",
//! 5.3 ± 0.6 mm apart span-wise and 3.6 ± 0.8 mm chord-wise, "on both the interior of the
//! wing and the edges" (Koehler et al. 2012). Stations lie at ξ_i = ξ₀ + s·i (ξ₀ = 2 mm)
//! while ξ_i ≤ R − 0.5 mm; [`MarkerLayout`] says what each station carries (η from the
//! leading edge, mm; h the chord spacing, 3.6 mm by default):
//! - `default`: a leading-edge marker at η₀ = 0.2 mm, a trailing-edge marker at
//!   c(ξ) − 0.3 mm, and n − 1 interior markers evenly between them,
//!   n = max(⌈(c − 0.5)/h⌉, 2 if c ≥ 4 mm else 1) gaps: every gap ≤ h, and every chord of
//!   ≥ 4 mm carries ≥ 3 markers, so that a fit can see chord-wise camber.
//! - `dense`: the same edges and 5 markers per chord, evenly spaced.
//! - `sparse` (the recipe before issue 18): rows η₀ + h·j while η ≤ c − margin (0.2 mm fore,
//!   0.8 mm hind), plus trailing-edge markers at c − 0.2 mm on the forewing's two stations
//!   with the widest gap behind the last row; s = 5.3 mm. Most forewing chords carry 2
//!   markers and no trailing-edge one, which leaves camber unidentifiable there.
//!
//! No two markers of a station are closer than [`MIN_MARKER_GAP_MM`]; a station whose
//! chord cannot hold two is left out (never at the default spacings).
//!
//! Station spacing of `default` and `dense`: s = 5.9 mm, the widest the paper's 5.3 ± 0.6 mm
//! allows, chosen because it gives the fewest markers. The paper's 15–16 cannot be reached
//! with edge markers on every station: the forewing's stations from ξ₀ = 2 mm to R − 0.5 =
//! 34.5 mm need ⌈32.5/5.9⌉ + 1 = 6 stations, each on a chord of 4.5–7.4 mm (≥ 4 mm, so ≥ 3
//! markers), hence ≥ 18 markers (the recipe's earlier estimate, 14–17 for this rule, is below
//! that floor). Markers per wing (fore / hind) at the default spacings:
//! `default` 18 / 22 (3 on every forewing chord; 4, 4, 4, 4, 3, 3 on the hindwing's),
//! `sparse` 16 / 16, `dense` 30 / 30. At s = 5.3 mm `default` has 21 / 23.
//!
//! # Template
//! The template ([`Planform::template`]) is a cage whose boundary is the outline itself
//! (leading and trailing edge, hinge, a short tip edge), with outline columns between the
//! marker stations and helper points that grade the chord-wise gaps next to the edge
//! markers (ratio of neighbouring gaps ≤ [`GRADE_RATIO`]), so that markers 0.2–0.3 mm from an
//! edge get their control vertices inside the wing and no face folds. Its flat limit surface
//! covers the planform to 1.0 % (forewing) and 1.4 % (hindwing, at the anal lobe's root) of
//! its area on every layout (the boundary is the outline's, whatever the markers), and puts
//! ≤ 0.15 % of its area outside it; the marker-only cage left 6–7 % uncovered (a 0.2 mm strip
//! along the whole leading edge, the trailing edge between stations, the root and the tip).
//!
//! # References
//! - Koehler et al. (2012): R_fore 35.03 mm, R_hind 33.21 mm, mid-span chords 7.39 / 9.21 mm,
//!   5.3 × 3.6 mm marker grid [P].
//! - Wakeling (1997), Odonatologica 26:35, *L. quadrimaculata* r̂₁, r̂₂ (fore 0.508, 0.572;
//!   hind 0.452, 0.525).
//! - Ellington (1984), Phil. Trans. R. Soc. B 305:17 (beta-function planforms) [R].

use crate::template::{CageVertex, Template, TemplateError};

/// Span-wise grid spacing of the ink markers, mm (Koehler et al. 2012: 5.3 ± 0.6 mm); the
/// [`MarkerLayout::Sparse`] default.
pub const MARKER_SPAN_STEP_MM: f64 = 5.3;
/// Chord-wise grid spacing of the ink markers, mm (Koehler et al. 2012: 3.6 ± 0.8 mm); the
/// largest chord-wise gap of every layout by default.
pub const MARKER_CHORD_STEP_MM: f64 = 3.6;
/// Span-wise station spacing of the [`MarkerLayout::Default`] and [`MarkerLayout::Dense`]
/// layouts, mm: the paper's 5.3 mm plus its 0.6 mm tolerance, the widest spacing it allows,
/// which gives the fewest markers (18 fore, 22 hind; module docs, "Markers").
pub const EDGE_LAYOUT_SPAN_STEP_MM: f64 = 5.9;
/// The trailing-edge marker of the [`MarkerLayout::Default`] and [`MarkerLayout::Dense`]
/// layouts sits this far inside the trailing edge, mm (docs/method.md, "Synthetic trials").
pub const TRAILING_EDGE_INSET_MM: f64 = 0.3;
/// A chord at least this long carries at least one interior marker in the
/// [`MarkerLayout::Default`] layout (so ≥ 3 markers), mm (docs/method.md, "Synthetic trials").
pub const INTERIOR_MARKER_MIN_CHORD_MM: f64 = 4.0;
/// Markers per chord in the [`MarkerLayout::Dense`] layout.
pub const DENSE_MARKERS_PER_CHORD: usize = 5;
/// Two markers of one station are at least this far apart, mm: 1.5 marker diameters, so that
/// the 0.5 mm dots stay half a diameter apart in the images. A station whose chord cannot
/// hold two markers this far apart carries none (only with span spacings that put a station
/// on the last millimetres of the tip; not at the default spacings).
pub const MIN_MARKER_GAP_MM: f64 = 0.75;
/// The last marker station lies at least this far inside the tip, mm.
pub const TIP_MARGIN_MM: f64 = 0.5;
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
/// The largest ratio of two neighbouring chord-wise gaps in a template column, so that no
/// control vertex near an edge is solved outside the wing (`Planform::station_column`).
pub const GRADE_RATIO: f64 = 3.0;
/// Ink marker diameter, mm (Dong, Tecplot article; docs/method.md, "Synthetic trials").
pub const MARKER_DIAMETER_MM: f64 = 0.5;

/// Which markers a synthetic wing carries (module docs, "Markers").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MarkerLayout {
    /// At every station a leading-edge marker, a trailing-edge marker and interior markers
    /// at most the chord spacing apart: ≥ 3 markers on every chord of ≥ 4 mm.
    #[default]
    Default,
    /// The grid of the recipe before issue 18: rows from the leading edge, two markers on
    /// most chords and a trailing-edge marker on only a few (camber mostly not identifiable).
    Sparse,
    /// [`DENSE_MARKERS_PER_CHORD`] markers on every chord, evenly spaced from the
    /// leading-edge to the trailing-edge marker.
    Dense,
}

impl MarkerLayout {
    /// Every layout, in declaration order.
    pub const ALL: [MarkerLayout; 3] = [
        MarkerLayout::Default,
        MarkerLayout::Sparse,
        MarkerLayout::Dense,
    ];

    /// `default`, `sparse`, `dense` (the serde and CLI name).
    pub fn name(self) -> &'static str {
        match self {
            MarkerLayout::Default => "default",
            MarkerLayout::Sparse => "sparse",
            MarkerLayout::Dense => "dense",
        }
    }

    /// The layout's span-wise station spacing when none is given, mm.
    pub fn default_span_spacing_mm(self) -> f64 {
        match self {
            MarkerLayout::Sparse => MARKER_SPAN_STEP_MM,
            MarkerLayout::Default | MarkerLayout::Dense => EDGE_LAYOUT_SPAN_STEP_MM,
        }
    }

    /// The layout's largest chord-wise marker spacing when none is given, mm (the dense
    /// layout does not use it).
    pub fn default_chord_spacing_mm(self) -> f64 {
        MARKER_CHORD_STEP_MM
    }
}

/// A marker layout with its spacings resolved (mm).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct MarkerSpacing {
    pub layout: MarkerLayout,
    /// Distance between span-wise stations, mm.
    pub span_spacing_mm: f64,
    /// [`MarkerLayout::Default`]: the largest chord-wise gap between markers;
    /// [`MarkerLayout::Sparse`]: the row spacing; [`MarkerLayout::Dense`]: unused. mm.
    pub chord_spacing_mm: f64,
}

impl MarkerSpacing {
    /// `layout` at its default spacings.
    pub fn new(layout: MarkerLayout) -> Self {
        Self {
            layout,
            span_spacing_mm: layout.default_span_spacing_mm(),
            chord_spacing_mm: layout.default_chord_spacing_mm(),
        }
    }
}

impl Default for MarkerSpacing {
    /// [`MarkerLayout::Default`] at 5.9 × 3.6 mm.
    fn default() -> Self {
        Self::new(MarkerLayout::Default)
    }
}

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

    /// The markers of the [`MarkerLayout::Default`] layout at its default spacings
    /// ([`Planform::markers_with`] with [`MarkerSpacing::default`]).
    pub fn markers(&self, name: impl Fn(usize) -> String) -> Vec<MarkerSpot> {
        self.markers_with(&MarkerSpacing::default(), name)
    }

    /// The markers of `spacing`'s layout (module docs, "Markers"), station by station from
    /// the root, leading edge first; marker `k` (0-based, in that order) is called `name(k)`.
    pub fn markers_with(
        &self,
        spacing: &MarkerSpacing,
        name: impl Fn(usize) -> String,
    ) -> Vec<MarkerSpot> {
        let (xis, stations) = match spacing.layout {
            MarkerLayout::Sparse => self.sparse_stations(spacing),
            MarkerLayout::Default | MarkerLayout::Dense => self.edge_to_edge_stations(spacing),
        };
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

    /// The span-wise stations ξ₀ + i·s (mm) up to [`TIP_MARGIN_MM`] inside the tip.
    fn station_xis(&self, span_spacing_mm: f64) -> Vec<f64> {
        let mut xis = Vec::new();
        let mut i = 0;
        loop {
            // ξ₀ + i·s rather than repeated addition, so that the stations do not drift.
            let xi = self.marker_xi0_mm + span_spacing_mm * i as f64;
            if xi > self.span_mm - TIP_MARGIN_MM {
                return xis;
            }
            xis.push(xi);
            i += 1;
        }
    }

    /// The [`MarkerLayout::Sparse`] grid (the recipe before issue 18): rows η₀ + j·h from the
    /// leading edge while η ≤ c − margin, plus [`Planform::trailing_markers`] markers at
    /// η = c − 0.2 mm on the stations with the widest gap behind their last row.
    fn sparse_stations(&self, spacing: &MarkerSpacing) -> (Vec<f64>, Vec<Vec<f64>>) {
        let mut stations: Vec<Vec<f64>> = Vec::new();
        let mut xis = Vec::new();
        // Repeated addition, exactly as the grid was laid out before (bit-identical positions).
        let mut xi = self.marker_xi0_mm;
        while xi <= self.span_mm - TIP_MARGIN_MM {
            let c = self.chord(xi);
            let mut rows = Vec::new();
            let mut eta = self.marker_eta0_mm;
            while eta <= c - self.marker_margin_mm {
                rows.push(eta);
                eta += spacing.chord_spacing_mm;
            }
            if !rows.is_empty() {
                stations.push(rows);
                xis.push(xi);
            }
            xi += spacing.span_spacing_mm;
        }
        // Trailing-edge markers where the gap behind the last grid row is widest (ties: the
        // station nearer the root).
        let te = |i: usize| self.chord(xis[i]) - 0.2;
        let mut gaps: Vec<(usize, f64)> = (0..stations.len())
            .map(|i| (i, te(i) - stations[i].last().copied().unwrap_or(0.0)))
            .collect();
        gaps.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        for &(i, gap) in gaps.iter().take(self.trailing_markers) {
            if gap > 0.5 * spacing.chord_spacing_mm {
                stations[i].push(te(i));
            }
        }
        (xis, stations)
    }

    /// The [`MarkerLayout::Default`] and [`MarkerLayout::Dense`] stations: a leading-edge
    /// marker at η₀, a trailing-edge marker at c − [`TRAILING_EDGE_INSET_MM`] and evenly
    /// spaced markers between them (module docs, "Markers"). A station whose chord cannot
    /// hold two markers [`MIN_MARKER_GAP_MM`] apart carries none.
    fn edge_to_edge_stations(&self, spacing: &MarkerSpacing) -> (Vec<f64>, Vec<Vec<f64>>) {
        let mut xis = Vec::new();
        let mut stations = Vec::new();
        for xi in self.station_xis(spacing.span_spacing_mm) {
            let c = self.chord(xi);
            let (le, te) = (self.marker_eta0_mm, c - TRAILING_EDGE_INSET_MM);
            let length = te - le;
            if length < MIN_MARKER_GAP_MM {
                continue;
            }
            let wanted = match spacing.layout {
                MarkerLayout::Dense => DENSE_MARKERS_PER_CHORD - 1,
                _ => {
                    // ⌈L/h⌉ gaps (the 1e-9 keeps an exact multiple from gaining one), and at
                    // least two (one interior marker) on a chord of ≥ 4 mm.
                    let gaps = (length / spacing.chord_spacing_mm - 1e-9).ceil().max(1.0) as usize;
                    if c >= INTERIOR_MARKER_MIN_CHORD_MM {
                        gaps.max(2)
                    } else {
                        gaps
                    }
                }
            };
            let most = (length / MIN_MARKER_GAP_MM).floor() as usize;
            let gaps = wanted.min(most).max(1);
            let rows = (0..=gaps)
                .map(|k| {
                    if k == gaps {
                        te
                    } else {
                        le + length * k as f64 / gaps as f64
                    }
                })
                .collect();
            xis.push(xi);
            stations.push(rows);
        }
        (xis, stations)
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
    /// (extra control vertices only where the outline needs them; docs/method.md, "Templates"):
    /// - one column per marker station ([`Planform::station_column`]): its markers between
    ///   the leading-edge point (η = 0) and the trailing-edge point (η = c), with helper
    ///   points that grade the gaps beside a marker close to an edge; every station column
    ///   padded to as many points as the longest (its largest gap halved), so that the
    ///   columns zip into quads only;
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
        let columns = self.cage_columns(markers);
        Template::from_columns(name, &columns, &root, &tip)?.into_interpolating()
    }

    /// The cage columns of [`Planform::template`], root to tip, before the solve.
    fn cage_columns(&self, markers: &[MarkerSpot]) -> Vec<Vec<CageVertex>> {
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
        let mut stations: Vec<(f64, Vec<ColumnPoint>)> = (0..n_stations)
            .map(|s| {
                let at: Vec<&MarkerSpot> = markers.iter().filter(|m| m.station == s).collect();
                self.station_column(&at)
            })
            .collect();
        // Every station column gets as many points as the longest, so that consecutive
        // columns zip into quads only: its largest gap is halved until they match. (The
        // neighbours of the largest gap G are ≥ G/GRADE_RATIO, so the halves keep every
        // ratio of neighbouring gaps ≤ GRADE_RATIO.)
        let most = stations.iter().map(|s| s.1.len()).max().unwrap_or(0);
        for (_, etas) in &mut stations {
            while etas.len() < most {
                let k = (0..etas.len() - 1)
                    .max_by(|&a, &b| {
                        (etas[a + 1].0 - etas[a].0)
                            .total_cmp(&(etas[b + 1].0 - etas[b].0))
                            .then(b.cmp(&a))
                    })
                    .unwrap_or(0);
                let mid = 0.5 * (etas[k].0 + etas[k + 1].0);
                etas.insert(k + 1, (mid, None));
            }
        }
        for (xi, etas) in stations {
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
        columns.into_iter().map(|c| c.vertices).collect()
    }

    /// The chord-wise points (η mm, marker name) of one station's column, leading edge
    /// first: the leading-edge point (η = 0) and trailing-edge point (η = c) unless a marker
    /// lies within [`EDGE_EPS_MM`] of them, the station's markers, and helper points so that
    /// no gap is more than [`GRADE_RATIO`] times a neighbouring one.
    ///
    /// Why the helpers: along a column the limit stencil is the cubic B-spline's
    /// (P_{k−1} + 4P_k + P_{k+1})/6 (docs/method.md, "Subdivision surfaces": the chord-wise factor
    /// of a regular vertex's (16v + 4Σ edge neighbours + Σ face neighbours)/36; the same along a
    /// boundary column). For a point at distance d from an edge whose next gap is r·d, making its
    /// limit point the point puts its control vertex d(5 − r)/4 inside the edge (the neighbours'
    /// control vertices near their points): on the edge at r = 5, outside it, and a face
    /// folded, beyond. The 0.2 mm leading-edge and 0.3 mm trailing-edge markers have gaps of
    /// 1–5 mm beside them, so the gaps are graded: helper points make every ratio of
    /// neighbouring gaps ≤ 3, leaving each such control vertex ≥ d/2 inside. (Measured: a
    /// ratio of 4 still folds the sparse forewing at some spacings, where the compressed hinge
    /// and tip columns add their own pull; 3 folds none of the layouts and spacings tested.)
    fn station_column(&self, at: &[&MarkerSpot]) -> (f64, Vec<ColumnPoint>) {
        let ratio = GRADE_RATIO;
        let xi = at[0].xi_mm;
        let c = self.chord(xi);
        let mut etas: Vec<ColumnPoint> = Vec::new();
        if at[0].eta_mm > EDGE_EPS_MM {
            etas.push((0.0, None));
        }
        etas.extend(at.iter().map(|m| (m.eta_mm, Some(m.name.clone()))));
        if c - at[at.len() - 1].eta_mm > EDGE_EPS_MM {
            etas.push((c, None));
        }
        // Each pass splits one gap next to a gap more than `ratio` times smaller: `ratio`
        // times the small one from their shared point, or in half if that leaves less. The
        // gaps beside a small one grow geometrically, so the passes end (the cap is a guard).
        for _ in 0..256 {
            let gap = |k: usize, e: &[ColumnPoint]| e[k + 1].0 - e[k].0;
            let split = (0..etas.len().saturating_sub(2)).find_map(|k| {
                let (a, b) = (gap(k, &etas), gap(k + 1, &etas));
                if b > ratio * a {
                    // Split gap k + 1 from its start.
                    let cut = (ratio * a).min(0.5 * b);
                    Some((k + 2, etas[k + 1].0 + cut))
                } else if a > ratio * b {
                    // Split gap k from its end.
                    let cut = (ratio * b).min(0.5 * a);
                    Some((k + 1, etas[k + 1].0 - cut))
                } else {
                    None
                }
            });
            match split {
                Some((at, eta)) => etas.insert(at, (eta, None)),
                None => break,
            }
        }
        (xi, etas)
    }
}

/// A point of a station column: η from the leading edge (mm) and its marker's name, if any.
type ColumnPoint = (f64, Option<String>);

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
