//! Chord-wise and span-wise twist and camber of one wing surface relative to its
//! least-squares plane Ω (Koehler et al. 2012, Fig. 5; docs/method.md, "Twist and camber").
//!
//! # Cuts
//! - Chord-wise: A, B = the root and tip markers projected onto Ω. χ_k is the plane normal to
//!   AB through A + k·(B − A) (k a fraction, 0.1 … 0.9 by default). Its section S_k runs from
//!   the leading to the trailing boundary (edge tags); the chord C_k = trailing end − leading
//!   end (oriented leading → trailing).
//! - Span-wise: L′, T′ = the projections onto Ω of C₅₀'s leading and trailing ends (C₅₀ is
//!   always computed, whether or not 0.5 is a chord-wise station). χ^s_k is normal to L′T′
//!   through L′ + k·(T′ − L′) (k = 0.1 near the leading edge); S^s_k is the longest piece of
//!   the section whose ends both lie on tagged boundary edges, ordered along AB, and the span
//!   P_k = tip-side end − root-side end. On a rectangular plate the ends are the root and tip
//!   edges; on a tapered wing (a root chord narrower than C₅₀, as every insect wing has) a
//!   cut behind the root chord enters through the trailing edge near the root, and one near
//!   the leading edge may leave through the tip's leading edge, so any tagged side is taken
//!   (untagged ends still give [`Missing::NoEnds`]).
//!
//! Because A, B (or L′, T′) lie in Ω, the cut normal lies in Ω, so Ω's normal n lies in every
//! χ_k, and l_k = Ω ∩ χ_k has direction n × (cut normal).
//!
//! # Per cut (C the chord or span vector, start = leading or root end)
//! - length |C| (mm).
//! - twist α = the signed angle from the line l_k to C, in (−90°, 90°]:
//!   α = atan2(−C·n, |C − (C·n) n|), positive when the start (leading, or root) end lies on the
//!   +n side of the other end. l_k is a line, not a direction, so α needs no in-plane sign.
//! - camber: ŷ = the unit vector in χ_k perpendicular to C with ŷ·n > 0; each point p of
//!   S_k has height h(p) = (p − start)·ŷ and position ξ(p) = (p − start)·Ĉ/|C|. The maximum
//!   camber h_k is h at the point with the largest |h| (the first such point on ties), signed
//!   (positive toward +n: a dorsal bulge); its position is that point's ξ (0 at the start, 1
//!   at the other end) and the ratio is h_k/|C|. On a polyline the extremum of a linear
//!   functional is at a vertex, so this is exact for the tessellation; the surface between
//!   tessellation vertices is flat, so the error against the limit surface shrinks as the
//!   level rises (a circular arc of chord c and camber h sampled every δ: ≤ h·δ²/c² when a
//!   vertex sits within δ/2 of the apex).
//!
//! A cut that misses the wing, or whose section does not run between the required sides,
//! is [`Missing`], never a fabricated value.
//!
//! # Units
//! mm, degrees; stations, ratios and positions are fractions.

use nalgebra::Vector3;

use super::boundary::{BoundaryTags, Side};
use super::plane::{Plane, PlaneError, least_squares_plane, least_squares_plane_of_valid};
use super::section::{Curve, CutPlane, MeshTopology, Section, section};

/// A triangulated wing surface with tagged boundary edges (the smooth surface, never the
/// corrugated one).
#[derive(Debug, Clone, Copy)]
pub struct Surface<'a> {
    /// Vertex positions (mm).
    pub positions: &'a [[f64; 3]],
    /// Triangles, wound so that their normals point dorsal.
    pub triangles: &'a [[usize; 3]],
    /// Leading / trailing / root / tip tags of the boundary edges.
    pub tags: &'a BoundaryTags,
}

/// Cut stations as fractions: chord-wise of AB, span-wise of L′T′.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Stations {
    pub chordwise: Vec<f64>,
    pub spanwise: Vec<f64>,
}

impl Default for Stations {
    /// k = 0.1, 0.2, … 0.9 in both directions (the paper's 10 % increments).
    fn default() -> Self {
        let k: Vec<f64> = (1..=9).map(|i| i as f64 / 10.0).collect();
        Self {
            chordwise: k.clone(),
            spanwise: k,
        }
    }
}

/// The direction of a cut.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Direction {
    Chordwise,
    Spanwise,
}

impl Direction {
    /// `chordwise` or `spanwise` (the CSV's `direction`).
    pub fn as_str(self) -> &'static str {
        match self {
            Direction::Chordwise => "chordwise",
            Direction::Spanwise => "spanwise",
        }
    }
}

/// Why a cut has no metrics.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, thiserror::Error, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum Missing {
    /// χ_k does not meet the surface.
    #[error("the cut misses the wing")]
    NoSection,
    /// χ_k meets the surface, but no piece runs between the required sides (e.g. a
    /// chord-wise cut leaving through the tip).
    #[error("the section does not run between the required boundary sides")]
    NoEnds,
    /// The section's two ends coincide.
    #[error("the chord has zero length")]
    DegenerateChord,
    /// Span-wise only: C₅₀ is missing, so the span-wise cuts are undefined.
    #[error("the 50 % chord is missing")]
    NoMidChord,
}

/// The metrics of one cut.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CutMetrics {
    /// χ_k.
    pub plane: CutPlane,
    /// S_k, ordered from the start (leading or root) end to the other (mm).
    pub camber_line: Vec<[f64; 3]>,
    /// |C_k| or |P_k| (mm).
    pub length_mm: f64,
    /// α_k (degrees, module docs).
    pub twist_deg: f64,
    /// Signed maximum camber h_k (mm, positive toward +n).
    pub camber_mm: f64,
    /// h_k/|C_k|.
    pub camber_ratio: f64,
    /// ξ of the maximum, 0 at the start end, 1 at the other.
    pub camber_position: f64,
    /// The point of S_k where the maximum is (mm).
    pub camber_point: [f64; 3],
}

impl CutMetrics {
    /// The start (leading or root) end of S_k (mm).
    pub fn start(&self) -> [f64; 3] {
        self.camber_line[0]
    }

    /// The other (trailing or tip) end of S_k (mm).
    pub fn end(&self) -> [f64; 3] {
        self.camber_line[self.camber_line.len() - 1]
    }
}

/// One cut: where it is and what it gave.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Cut {
    pub direction: Direction,
    /// k as a fraction.
    pub station: f64,
    pub result: Result<CutMetrics, Missing>,
}

/// All metrics of one wing surface at one instant.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WingMetrics {
    /// Ω, with e₁ oriented root → tip.
    pub plane: Plane,
    /// A, the root marker projected onto Ω (mm).
    pub root_on_plane: [f64; 3],
    /// B, the tip marker projected onto Ω (mm).
    pub tip_on_plane: [f64; 3],
    /// [L′, T′], C₅₀'s leading and trailing ends projected onto Ω (mm), if C₅₀ exists.
    pub mid_chord_on_plane: Option<[[f64; 3]; 2]>,
    pub chordwise: Vec<Cut>,
    pub spanwise: Vec<Cut>,
}

/// Why a wing could not be measured at all.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeasureError {
    #[error(transparent)]
    Plane(#[from] PlaneError),
    /// The root and tip markers project onto the same point of Ω.
    #[error("root and tip project onto the same point of the least-squares plane")]
    RootTipCoincide,
}

fn v(p: [f64; 3]) -> Vector3<f64> {
    Vector3::from(p)
}

/// Measures one wing surface (module docs).
///
/// Builds the surface's [`MeshTopology`] and calls [`measure_wing_with`]; a caller measuring
/// many frames of one tessellation builds the topology once and calls that instead.
///
/// # Units
/// `root`, `tip`: the root and tip marker positions (mm); results in mm and degrees.
///
/// # Errors
/// [`MeasureError::Plane`] if Ω cannot be fitted; [`MeasureError::RootTipCoincide`] if AB has
/// zero length. Individual cuts that fail are [`Missing`] inside the result.
pub fn measure_wing(
    surface: &Surface,
    root: [f64; 3],
    tip: [f64; 3],
    stations: &Stations,
) -> Result<WingMetrics, MeasureError> {
    let topology = MeshTopology::new(surface.triangles);
    measure_wing_with(surface, &topology, root, tip, stations)
}

/// [`measure_wing`] with the surface's topology built beforehand (`topology` =
/// [`MeshTopology::new`] of `surface.triangles`): the same result, bit for bit.
///
/// # Cost
/// One pass over the triangles for Ω; each cut then walks the triangles its section crosses
/// (≈ √ of them) from the boundary edges it crosses, so the 18 cuts together touch a small
/// fraction of the mesh.
///
/// # Errors
/// As [`measure_wing`].
///
/// # Panics
/// If `topology` was built from a triangulation with another number of triangles, or from
/// other triangles while a triangle of `surface` refers to a vertex beyond its positions.
pub fn measure_wing_with(
    surface: &Surface,
    topology: &MeshTopology,
    root: [f64; 3],
    tip: [f64; 3],
    stations: &Stations,
) -> Result<WingMetrics, MeasureError> {
    let plane = plane_with(surface, topology)?.with_span_direction((v(tip) - v(root)).into());
    let (a, b) = (v(plane.project(root)), v(plane.project(tip)));
    let ab = b - a;
    if ab.norm() == 0.0 {
        return Err(MeasureError::RootTipCoincide);
    }
    let cut_section =
        |cut: &CutPlane| topology.section(surface.positions, surface.triangles, cut, surface.tags);
    let chord_cut = |k: f64| {
        let cut = CutPlane::new((a + ab * k).into(), ab.into());
        section_metrics(&cut_section(&cut), &plane, cut, |s| {
            s.between(Side::Leading, Side::Trailing)
        })
    };
    let chordwise: Vec<Cut> = stations
        .chordwise
        .iter()
        .map(|&k| Cut {
            direction: Direction::Chordwise,
            station: k,
            result: chord_cut(k),
        })
        .collect();

    // C₅₀: the chord-wise cut at 0.5 if it is a station, else its own cut (the same value).
    let mid_chord = match chordwise.iter().find(|c| c.station == 0.5) {
        Some(c) => c.result.clone(),
        None => chord_cut(0.5),
    };
    let mid = mid_chord
        .ok()
        .map(|c| [plane.project(c.start()), plane.project(c.end())])
        .filter(|[l, t]| l != t);
    let spanwise = stations
        .spanwise
        .iter()
        .map(|&k| Cut {
            direction: Direction::Spanwise,
            station: k,
            result: match mid {
                None => Err(Missing::NoMidChord),
                Some([l, t]) => {
                    let lt = v(t) - v(l);
                    let cut = CutPlane::new((v(l) + lt * k).into(), lt.into());
                    section_metrics(&cut_section(&cut), &plane, cut, |s| s.across(ab.into()))
                }
            },
        })
        .collect();

    Ok(WingMetrics {
        plane,
        root_on_plane: a.into(),
        tip_on_plane: b.into(),
        mid_chord_on_plane: mid,
        chordwise,
        spanwise,
    })
}

/// Ω of `surface` ([`least_squares_plane`]), skipping its check of every triangle's vertex
/// indices when `topology` (built from the same triangles) shows them all in range.
fn plane_with(surface: &Surface, topology: &MeshTopology) -> Result<Plane, PlaneError> {
    if surface.positions.len() >= topology.vertex_count() {
        least_squares_plane_of_valid(surface.positions, surface.triangles)
    } else {
        least_squares_plane(surface.positions, surface.triangles)
    }
}

/// The metrics of the section of `surface` by `cut` running `from` → `to`, relative to Ω
/// (module docs). `cut`'s normal must lie in Ω for the twist to be the paper's.
///
/// # Errors
/// [`Missing::NoSection`], [`Missing::NoEnds`] or [`Missing::DegenerateChord`].
pub fn measure_cut(
    surface: &Surface,
    plane: &Plane,
    cut: CutPlane,
    from: Side,
    to: Side,
) -> Result<CutMetrics, Missing> {
    let sec = section(surface.positions, surface.triangles, &cut, surface.tags);
    section_metrics(&sec, plane, cut, |s| s.between(from, to))
}

/// The metrics of the piece `pick` chooses from the section `sec` of `cut`.
///
/// # Errors
/// [`Missing::NoSection`] if `sec` is empty, [`Missing::NoEnds`] if `pick` finds no piece,
/// [`Missing::DegenerateChord`].
fn section_metrics(
    sec: &Section,
    plane: &Plane,
    cut: CutPlane,
    pick: impl FnOnce(&Section) -> Option<Curve>,
) -> Result<CutMetrics, Missing> {
    if sec.curves.is_empty() {
        return Err(Missing::NoSection);
    }
    let curve = pick(sec).ok_or(Missing::NoEnds)?;
    cut_metrics(plane, cut, curve.points)
}

/// Length, twist and camber (module docs) of the section `pts` of `cut`, ordered from its
/// start end, relative to Ω.
///
/// # Errors
/// [`Missing::DegenerateChord`] if the ends coincide.
fn cut_metrics(plane: &Plane, cut: CutPlane, pts: Vec<[f64; 3]>) -> Result<CutMetrics, Missing> {
    let (start, end) = (v(pts[0]), v(pts[pts.len() - 1]));
    let chord = end - start;
    let length = chord.norm();
    if length == 0.0 {
        return Err(Missing::DegenerateChord);
    }
    let n = v(plane.normal);
    let c_hat = chord / length;

    let along_n = chord.dot(&n);
    let in_plane = (chord - n * along_n).norm();
    let twist_deg = (-along_n).atan2(in_plane).to_degrees();

    let mut y = v(cut.normal).cross(&c_hat).normalize();
    if y.dot(&n) < 0.0 {
        y = -y;
    }
    let mut best = (0.0f64, 0.0f64, pts[0]);
    for &p in &pts {
        let d = v(p) - start;
        let h = d.dot(&y);
        if h.abs() > best.0.abs() {
            best = (h, d.dot(&c_hat) / length, p);
        }
    }
    let (camber_mm, camber_position, camber_point) = best;
    Ok(CutMetrics {
        plane: cut,
        camber_line: pts,
        length_mm: length,
        twist_deg,
        camber_mm,
        camber_ratio: camber_mm / length,
        camber_position,
        camber_point,
    })
}
