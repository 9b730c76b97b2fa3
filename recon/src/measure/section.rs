//! Plane–mesh sections: the curve χ ∩ Π of a cut plane χ and a triangulated surface Π, as
//! ordered polylines whose open ends are identified by boundary tags (docs/method.md, "Twist
//! and camber").
//!
//! # Algorithm
//! 1. Signed distance once per vertex, s_i = n̂·(x_i − p₀) (mm), so neighbouring triangles
//!    agree bit for bit.
//! 2. Sign by symbolic perturbation: σ_i = + if s_i ≥ 0, else −. A vertex exactly on χ counts
//!    as +, so crossings happen only on edges with σ_i ≠ σ_j and the vertex-, edge- and
//!    face-in-plane cases need no special code; a vertex on χ yields crossing points at the
//!    vertex itself (t = 0), whose zero-length segments are dropped when the points are
//!    listed.
//! 3. One point per crossing edge {i, j}, computed in the canonical order i < j:
//!    t = s_i/(s_i − s_j), p = x_i + t(x_j − x_i).
//! 4. Each triangle with mixed signs has exactly two crossing edges and gives one segment
//!    between them.
//! 5. Segments are chained through their shared edges (topology, never coordinate welding):
//!    an edge with one incident triangle is on the mesh boundary, so chains start there and
//!    end on another boundary edge (an open curve), and what is left are closed loops.
//!
//! # Ends
//! The ends of an open curve are the boundary edges it starts and ends on, with their tags
//! from [`BoundaryTags`]. [`Section::between`] picks the curve running from one role to
//! another (e.g. leading → trailing) and orients it.
//!
//! # Many parallel cuts
//! [`Slicer`] cuts one surface by many planes that share a normal (the chord-wise cuts of a
//! wing, or its span-wise ones). It projects every vertex on the normal once, puts every
//! triangle into the buckets its projected extent overlaps, and per cut runs the algorithm
//! above on the triangles of the cut's bucket only (≈ 1/[`SLICER_BUCKETS`] of them), with the
//! same signed distances: its sections equal [`section`]'s bit for bit.
//!
//! # Units
//! mm throughout.

use std::collections::HashMap;

use foldhash::fast::FixedState;
use nalgebra::Vector3;

use super::boundary::{BoundaryTags, Side};

/// A cut plane χ: the points x with n̂·(x − point) = 0.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CutPlane {
    /// A point of χ (mm).
    pub point: [f64; 3],
    /// The unit normal n̂ (normalised by [`CutPlane::new`]).
    pub normal: [f64; 3],
}

impl CutPlane {
    /// The plane through `point` with normal direction `normal` (any non-zero length).
    ///
    /// # Panics
    /// If `normal` is zero.
    pub fn new(point: [f64; 3], normal: [f64; 3]) -> Self {
        let n = Vector3::from(normal);
        let len = n.norm();
        assert!(len > 0.0, "a cut plane needs a non-zero normal");
        Self {
            point,
            normal: (n / len).into(),
        }
    }

    fn signed_distance(&self, p: [f64; 3]) -> f64 {
        (Vector3::from(p) - Vector3::from(self.point)).dot(&Vector3::from(self.normal))
    }
}

/// An open end of a section curve: the boundary edge it lies on and that edge's tag.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct End {
    /// The mesh edge (vertex pair, smaller index first).
    pub edge: [usize; 2],
    /// Its tag, if the edge is tagged.
    pub side: Option<Side>,
}

/// One connected piece of χ ∩ Π.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// The polyline's points in order (mm), without consecutive duplicates. A closed curve
    /// does not repeat its first point.
    pub points: Vec<[f64; 3]>,
    /// The first and last point's boundary edges; `None` for a closed loop.
    pub ends: Option<[End; 2]>,
}

impl Curve {
    /// The polyline's length (mm), closing segment included for a loop.
    pub fn length_mm(&self) -> f64 {
        let p = &self.points;
        let mut len: f64 = p
            .windows(2)
            .map(|w| (Vector3::from(w[1]) - Vector3::from(w[0])).norm())
            .sum();
        if self.ends.is_none() && p.len() > 1 {
            len += (Vector3::from(p[0]) - Vector3::from(p[p.len() - 1])).norm();
        }
        len
    }

    fn reversed(mut self) -> Self {
        self.points.reverse();
        if let Some([a, b]) = self.ends {
            self.ends = Some([b, a]);
        }
        self
    }
}

/// All pieces of χ ∩ Π.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Section {
    pub curves: Vec<Curve>,
}

impl Section {
    /// The longest open curve with one end tagged `from` and the other `to`, oriented from
    /// → to; `None` if there is none (the cut misses the wing or leaves through other sides).
    pub fn between(&self, from: Side, to: Side) -> Option<Curve> {
        self.curves
            .iter()
            .filter_map(|c| {
                let [a, b] = c.ends?;
                match (a.side, b.side) {
                    (Some(x), Some(y)) if x == from && y == to => Some(c.clone()),
                    (Some(x), Some(y)) if x == to && y == from => Some(c.clone().reversed()),
                    _ => None,
                }
            })
            .max_by(|a, b| a.length_mm().total_cmp(&b.length_mm()))
    }

    /// The longest open curve whose two ends both lie on tagged boundary edges, whatever
    /// their sides, oriented so that it runs along `direction` (its last point minus its first
    /// has a non-negative component along `direction`); `None` if there is none. Span-wise
    /// cuts use it: on a tapered wing a cut behind the narrow root chord enters and leaves
    /// through the trailing edge, and its root-side end is the start.
    pub fn across(&self, direction: [f64; 3]) -> Option<Curve> {
        let d = Vector3::from(direction);
        self.curves
            .iter()
            .filter(|c| matches!(c.ends, Some([a, b]) if a.side.is_some() && b.side.is_some()))
            .max_by(|a, b| a.length_mm().total_cmp(&b.length_mm()))
            .map(|c| {
                let (first, last) = (c.points[0], c.points[c.points.len() - 1]);
                if (Vector3::from(last) - Vector3::from(first)).dot(&d) < 0.0 {
                    c.clone().reversed()
                } else {
                    c.clone()
                }
            })
    }
}

fn key(a: usize, b: usize) -> (usize, usize) {
    (a.min(b), a.max(b))
}

/// χ ∩ Π for the surface `triangles` over `positions` (module docs), with ends tagged from
/// `tags`. Non-manifold edges (more than two triangles) end chains rather than branching.
///
/// # Panics
/// If a triangle refers to a vertex beyond `positions`.
pub fn section(
    positions: &[[f64; 3]],
    triangles: &[[usize; 3]],
    plane: &CutPlane,
    tags: &BoundaryTags,
) -> Section {
    let s: Vec<f64> = positions
        .iter()
        .map(|&p| plane.signed_distance(p))
        .collect();
    section_of(positions, triangles, 0..triangles.len(), &|i| s[i], tags)
}

/// Number of buckets a [`Slicer`] sorts triangles into along its normal.
pub const SLICER_BUCKETS: usize = 64;

/// Many cuts of one surface by planes with a common normal (module docs, "Many parallel
/// cuts").
#[derive(Debug, Clone)]
pub struct Slicer<'a> {
    positions: &'a [[f64; 3]],
    triangles: &'a [[usize; 3]],
    normal: Vector3<f64>,
    /// Smallest projection n̂·x over the vertices, the bucket width (mm) and its inverse.
    low: f64,
    width: f64,
    inv_width: f64,
    /// How far a cut's rounding may move a vertex across a bucket boundary (mm).
    slack: f64,
    /// Triangle indices of bucket k, increasing: `members[start[k]..start[k + 1]]`.
    start: Vec<usize>,
    members: Vec<u32>,
}

impl<'a> Slicer<'a> {
    /// Prepares cuts normal to `normal` (any non-zero length).
    ///
    /// # Panics
    /// If `normal` is zero or a triangle refers to a vertex beyond `positions`.
    pub fn new(positions: &'a [[f64; 3]], triangles: &'a [[usize; 3]], normal: [f64; 3]) -> Self {
        let normal = Vector3::from(CutPlane::new([0.0; 3], normal).normal);
        let d: Vec<f64> = positions
            .iter()
            .map(|&p| normal.dot(&Vector3::from(p)))
            .collect();
        let (mut low, mut high) = (f64::INFINITY, f64::NEG_INFINITY);
        for &x in &d {
            low = low.min(x);
            high = high.max(x);
        }
        let finite = low.is_finite() && high.is_finite();
        let width = if finite {
            ((high - low) / SLICER_BUCKETS as f64).max(f64::MIN_POSITIVE)
        } else {
            1.0
        };
        let inv_width = 1.0 / width;
        // Each vertex in the bucket of its projection; a triangle in every bucket from its
        // vertices' lowest to their highest (its projected extent).
        let vertex_bucket: Vec<u8> = d
            .iter()
            .map(|&x| (((x - low) * inv_width) as usize).min(SLICER_BUCKETS - 1) as u8)
            .collect();
        let ranges: Vec<(u8, u8)> = if finite {
            triangles
                .iter()
                .map(|t| {
                    let (a, b, c) = (
                        vertex_bucket[t[0]],
                        vertex_bucket[t[1]],
                        vertex_bucket[t[2]],
                    );
                    (a.min(b).min(c), a.max(b).max(c))
                })
                .collect()
        } else {
            Vec::new()
        };
        // Two passes (count, then fill) into one flat list.
        let mut start = vec![0usize; SLICER_BUCKETS + 1];
        for &(lo, hi) in &ranges {
            for k in lo..=hi {
                start[k as usize + 1] += 1;
            }
        }
        for k in 0..SLICER_BUCKETS {
            start[k + 1] += start[k];
        }
        let mut fill = start.clone();
        let mut members = vec![0u32; start[SLICER_BUCKETS]];
        for (t, &(lo, hi)) in ranges.iter().enumerate() {
            for slot in &mut fill[lo as usize..=hi as usize] {
                members[*slot] = t as u32;
                *slot += 1;
            }
        }
        // A cut's signed distances n̂·(x − p₀) and the projections n̂·x − n̂·p₀ differ by
        // rounding only, far below 1e-9 of the surface's extent plus 1e-9 mm.
        let slack = 1e-9 * (high - low).abs().max(1.0) + 1e-9;
        Self {
            positions,
            triangles,
            normal,
            low,
            width,
            inv_width,
            slack,
            start,
            members,
        }
    }

    /// The section by the plane through `point` normal to the slicer's normal; equal to
    /// [`section`] with that plane.
    pub fn section(&self, point: [f64; 3], tags: &BoundaryTags) -> Section {
        let plane = CutPlane {
            point,
            normal: self.normal.into(),
        };
        let o = self.normal.dot(&Vector3::from(point)) - self.low;
        let f = o * self.inv_width;
        if !(f.is_finite() && self.low.is_finite()) {
            return section(self.positions, self.triangles, &plane, tags);
        }
        let k = f.floor();
        let within = k >= 0.0
            && k < SLICER_BUCKETS as f64
            && o - k * self.width > self.slack
            && (k + 1.0) * self.width - o > self.slack;
        if !within {
            // Beyond the surface by more than the slack: nothing to cut.
            if o < -self.slack || o > SLICER_BUCKETS as f64 * self.width + self.slack {
                return Section::default();
            }
            // Within rounding of a bucket boundary (rare): every triangle.
            return section(self.positions, self.triangles, &plane, tags);
        }
        // Every triangle the cut crosses has vertices on both sides of o (to rounding), so
        // its bucket range contains k: the bucket's triangles are all the candidates.
        let k = k as usize;
        let list = &self.members[self.start[k]..self.start[k + 1]];
        let positions = self.positions;
        section_of(
            positions,
            self.triangles,
            list.iter().map(|&t| t as usize),
            &|i| plane.signed_distance(positions[i]),
            tags,
        )
    }
}

/// [`section`]'s steps 2–5 over the triangles `candidates` (in increasing order; every
/// triangle with mixed signs must be among them), with signed distances `s`.
fn section_of(
    positions: &[[f64; 3]],
    triangles: &[[usize; 3]],
    candidates: impl Iterator<Item = usize>,
    s: &dyn Fn(usize) -> f64,
    tags: &BoundaryTags,
) -> Section {
    let plus = |i: usize| s(i) >= 0.0;

    // Every crossing edge gets a slot (one hash lookup per edge and triangle); the slots
    // hold its key, how many triangles share it and its first two segments (a manifold
    // edge has at most two; a non-manifold one ends chains). Segments are pairs of slots,
    // and chaining then needs no hashing at all.
    let mut slot_of: HashMap<(usize, usize), usize, FixedState> =
        HashMap::with_capacity_and_hasher(256, FixedState::default());
    let mut keys: Vec<(usize, usize)> = Vec::new();
    let mut triangle_count: Vec<u32> = Vec::new();
    let mut incident: Vec<([usize; 2], usize)> = Vec::new();
    let mut segments: Vec<[usize; 2]> = Vec::new();
    for t in candidates {
        let [a, b, c] = triangles[t];
        // Only crossing edges are ever asked whether they are on the boundary, and every
        // triangle holding a crossing edge sees it crossing, so counting triangles per
        // crossing edge alone gives the same counts as counting every edge.
        let (mut crossing, mut n) = ([0usize; 3], 0);
        for (i, j) in [(a, b), (b, c), (c, a)] {
            if plus(i) != plus(j) {
                let k = key(i, j);
                let slot = *slot_of.entry(k).or_insert_with(|| {
                    keys.push(k);
                    triangle_count.push(0);
                    incident.push(([usize::MAX; 2], 0));
                    keys.len() - 1
                });
                triangle_count[slot] += 1;
                crossing[n] = slot;
                n += 1;
            }
        }
        if let [e0, e1] = crossing[..n] {
            let id = segments.len();
            segments.push([e0, e1]);
            for e in [e0, e1] {
                let (list, count) = &mut incident[e];
                if *count < 2 {
                    list[*count] = id;
                }
                *count += 1;
            }
        }
    }

    let point = |slot: usize| -> [f64; 3] {
        let (i, j) = keys[slot];
        // A vertex on χ is its own crossing point, bit for bit, whichever end it is.
        let (si, sj) = (s(i), s(j));
        if si == 0.0 {
            return positions[i];
        }
        if sj == 0.0 {
            return positions[j];
        }
        let t = si / (si - sj);
        let (xi, xj) = (Vector3::from(positions[i]), Vector3::from(positions[j]));
        (xi + (xj - xi) * t).into()
    };
    // The unused segments at slot `e` (of its first two), and whether it has exactly two.
    let unused = |e: usize, used: &[bool]| {
        let (list, count) = incident[e];
        let next = list[..count.min(2)].iter().copied().find(|&t| !used[t]);
        (next, count == 2)
    };

    let mut used = vec![false; segments.len()];
    let mut curves = Vec::new();
    // Walk from slot `e` along unused segment `seg`; returns the slots visited in order.
    let walk = |mut e: usize, mut seg: usize, used: &mut Vec<bool>| {
        let mut visited = vec![e];
        loop {
            used[seg] = true;
            let [e0, e1] = segments[seg];
            e = if e0 == e { e1 } else { e0 };
            visited.push(e);
            match unused(e, used) {
                (Some(t), true) => seg = t,
                _ => break,
            }
        }
        visited
    };

    // Open curves first, from boundary edges in a deterministic order (by edge).
    let mut starts: Vec<usize> = (0..keys.len())
        .filter(|&e| triangle_count[e] == 1)
        .collect();
    starts.sort_unstable_by_key(|&e| keys[e]);
    for e in starts {
        let (Some(seg), _) = unused(e, &used) else {
            continue;
        };
        let visited = walk(e, seg, &mut used);
        let last = *visited.last().expect("a walk visits at least two edges");
        let end = |slot: usize| {
            let k = keys[slot];
            End {
                edge: [k.0, k.1],
                side: tags.get(k.0, k.1),
            }
        };
        curves.push(Curve {
            points: dedup(visited.iter().map(|&k| point(k))),
            ends: Some([end(e), end(last)]),
        });
    }
    // Closed loops.
    for seg in 0..segments.len() {
        if used[seg] {
            continue;
        }
        let mut visited = walk(segments[seg][0], seg, &mut used);
        visited.pop(); // back at the start
        let mut points = dedup(visited.iter().map(|&k| point(k)));
        if points.len() > 1 && points.first() == points.last() {
            points.pop();
        }
        curves.push(Curve { points, ends: None });
    }
    Section { curves }
}

fn dedup(points: impl Iterator<Item = [f64; 3]>) -> Vec<[f64; 3]> {
    let mut out: Vec<[f64; 3]> = Vec::new();
    for p in points {
        if out.last() != Some(&p) {
            out.push(p);
        }
    }
    out
}
