//! Template UV (docs/method.md, "Mesosurface"): every tessellated point of every frame gets the
//! (u, v) of the same point on the flat rest surface of the template.
//!
//! # Definition, on the rest limit surface
//! The rest surface is the template's own control mesh (wing plane, z = 0, mm) tessellated at
//! level L and pushed to the limit ([`crate::subdiv::Tessellator`]). With x_root and x_tip the
//! smallest and largest x of its limit points,
//!
//! ```text
//! u = (x − x_root) / (x_tip − x_root)            (= x / x_tip when the root is at x = 0)
//! v = (y − y_L(x)) / (y_T(x) − y_L(x))           c(x) = y_T(x) − y_L(x)  (local chord, mm)
//! ```
//!
//! **The chord at x** is the segment of the line x = const between its outermost crossings
//! with the boundary of the rest tessellation: the boundary is the closed polyline of the
//! tessellation's boundary edges (edges of one quad only), whose vertices are exact limit points
//! of the boundary curves (leading, trailing, root, tip tags of the template, see
//! [`crate::measure::BoundaryTags`]); y_L(x) is the smallest y of the crossings (the leading
//! edge, since y grows leading → trailing) and y_T(x) the largest (the trailing edge). On a
//! wing whose outline every line x = const crosses twice (a dragonfly planform), the two
//! crossings lie on the leading- and trailing-tagged curves, or on the two halves of the root
//! and tip curves where these round off. A boundary vertex is a crossing of its own line, so
//! leading-edge vertices get v = 0 and trailing-edge vertices v = 1 exactly; the root's
//! innermost and the tip's outermost points get u = 0 and 1. Where the chord degenerates to a
//! point (a pointed apex) v is ½. Between boundary vertices the polyline is a chord of the
//! limit curve, so v of interior points carries the tessellation's O(h²) boundary error,
//! below 0.1 % of the chord at level 3 on a 10-column cage.
//!
//! # Carried to every frame
//! A frame's tessellation is the same [`crate::subdiv::Tessellator`] (the same limit
//! stencils) evaluated at that frame's control points, so its vertex i is the limit point of
//! the same level-L vertex as rest vertex i: it simply takes UV i. Nothing is recomputed per
//! frame and nothing depends on the frame's shape.

use super::MesoError;
use crate::subdiv::{Refiner, Tessellation, Tessellator};
use crate::template::Template;

/// The chord lines of a flat rest surface: x_root, x_tip and the boundary polyline.
#[derive(Debug, Clone, PartialEq)]
pub struct Chord {
    /// Smallest x of the rest limit points (mm).
    pub x_root: f64,
    /// Largest x of the rest limit points (mm).
    pub x_tip: f64,
    /// Boundary edges of the rest tessellation, as (x, y) end points (mm).
    segments: Vec<[[f64; 2]; 2]>,
}

impl Chord {
    /// The chord lines of a flat rest tessellation (z is ignored).
    ///
    /// # Errors
    /// [`MesoError::NoSpan`] if all points share one x.
    pub fn from_tessellation(rest: &Tessellation) -> Result<Self, MesoError> {
        let (mut x_root, mut x_tip) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in &rest.positions {
            x_root = x_root.min(p[0]);
            x_tip = x_tip.max(p[0]);
        }
        let span_mm = x_tip - x_root;
        if !(span_mm > 0.0 && span_mm.is_finite()) {
            return Err(MesoError::NoSpan { span_mm });
        }
        // An edge used by one quad is a boundary edge.
        let mut uses: std::collections::HashMap<(usize, usize), u32> = Default::default();
        for q in &rest.quads {
            for i in 0..4 {
                let (a, b) = (q[i], q[(i + 1) % 4]);
                *uses.entry((a.min(b), a.max(b))).or_insert(0) += 1;
            }
        }
        let mut edges: Vec<(usize, usize)> = uses
            .into_iter()
            .filter(|&(_, n)| n == 1)
            .map(|(e, _)| e)
            .collect();
        edges.sort_unstable();
        let xy = |i: usize| [rest.positions[i][0], rest.positions[i][1]];
        let segments = edges.into_iter().map(|(a, b)| [xy(a), xy(b)]).collect();
        Ok(Self {
            x_root,
            x_tip,
            segments,
        })
    }

    /// (y_L, y_T) at `x` (mm): the outermost crossings of the line x = const with the
    /// boundary; `None` outside [x_root, x_tip].
    pub fn at(&self, x: f64) -> Option<[f64; 2]> {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let mut add = |y: f64| {
            lo = lo.min(y);
            hi = hi.max(y);
        };
        for &[a, b] in &self.segments {
            // End points are taken as they are (no interpolation), so a boundary vertex is
            // its own crossing exactly.
            if a[0] == x {
                add(a[1]);
            }
            if b[0] == x {
                add(b[1]);
            }
            let (x0, x1) = (a[0].min(b[0]), a[0].max(b[0]));
            if x0 < x && x < x1 {
                let t = (x - a[0]) / (b[0] - a[0]);
                add(a[1] + t * (b[1] - a[1]));
            }
        }
        (lo <= hi).then_some([lo, hi])
    }

    /// u of a wing-plane x (not clamped).
    pub fn u(&self, x: f64) -> f64 {
        (x - self.x_root) / (self.x_tip - self.x_root)
    }

    /// ((u, v), c): the UV of wing-plane point (x, y) and the local chord c (mm); v is clamped
    /// to [0, 1] (points of a flat rest surface lie within the chord up to rounding), u to
    /// [0, 1]. `None` if x is outside the span.
    pub fn uv(&self, xy: [f64; 2]) -> Option<([f64; 2], f64)> {
        let [lo, hi] = self.at(xy[0])?;
        let c = hi - lo;
        let v = if c > 1e-12 * (self.x_tip - self.x_root) {
            ((xy[1] - lo) / c).clamp(0.0, 1.0)
        } else {
            0.5
        };
        Some(([self.u(xy[0]).clamp(0.0, 1.0), v], c))
    }

    /// The inverse map: the wing-plane point (x, y) (mm) of (u, v) ∈ [0, 1]².
    pub fn wing_point(&self, uv: [f64; 2]) -> Option<[f64; 2]> {
        let x = self.x_root + uv[0] * (self.x_tip - self.x_root);
        let [lo, hi] = self.at(x)?;
        Some([x, lo + uv[1] * (hi - lo)])
    }
}

/// UVs and local chords of the vertices of a level-L tessellation.
#[derive(Debug, Clone, PartialEq)]
pub struct RestUv {
    /// (u, v) of tessellation vertex i (dimensionless, in [0, 1]).
    pub uv: Vec<[f64; 2]>,
    /// The local chord c(x) (mm) at vertex i's rest x.
    pub chord_mm: Vec<f64>,
    /// The chord lines the UVs came from (for the inverse map).
    pub chord: Chord,
}

impl RestUv {
    /// The template's rest surface at `level`, its UVs, and the tessellator that evaluates
    /// every frame's control points at the same level (so vertex i keeps UV i).
    ///
    /// # Errors
    /// An invalid cage, `level` 0 on a cage that is not all quads, or [`MesoError::NoSpan`].
    pub fn new(template: &Template, level: usize) -> Result<(Self, Tessellator), MesoError> {
        let refiner = Refiner::new(template.level()?, level);
        let tessellator = Tessellator::new(&refiner, level)?;
        let rest = tessellator.evaluate(&template.vertices);
        Ok((Self::from_rest(&rest)?, tessellator))
    }

    /// UVs of every vertex of a flat rest tessellation.
    ///
    /// # Errors
    /// [`MesoError::NoSpan`].
    pub fn from_rest(rest: &Tessellation) -> Result<Self, MesoError> {
        let chord = Chord::from_tessellation(rest)?;
        let (uv, chord_mm) = rest
            .positions
            .iter()
            .map(|p| {
                // Every rest point's x lies in [x_root, x_tip] by construction.
                chord
                    .uv([p[0], p[1]])
                    .unwrap_or(([chord.u(p[0]), 0.5], 0.0))
            })
            .unzip();
        Ok(Self {
            uv,
            chord_mm,
            chord,
        })
    }
}
