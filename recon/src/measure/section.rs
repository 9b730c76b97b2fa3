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
//! # Walking the open curves
//! [`MeshTopology`] holds a triangulation's edge adjacency (the triangle across each edge)
//! and its boundary edges in the order of step 5. It is built once per tessellation, since a
//! wing's triangles stay the same from frame to frame. A cut then computes signed distances
//! only where it goes: it tests the boundary edges for a sign change, and from each crossing
//! boundary edge (in step 5's order, skipping those already reached) walks triangle to
//! triangle through the other crossing edge until it reaches the boundary again. With the
//! same signed distances and the same point formula this gives exactly step 5's open curves,
//! in the same order.
//!
//! # Cost
//! [`section`] computes every vertex's distance and visits every triangle; a walked section
//! costs the boundary's length plus the triangles it crosses (for a wing at level 3, a few
//! hundred of its 23 552 triangles). Closed loops, which touch no boundary edge, are not
//! searched for when an open curve exists (no measurement uses them); when none exists the
//! walk falls back to [`section`], whose result then tells "misses the wing" from "only
//! loops". Meshes with an edge of three or more triangles, or a triangle that repeats a
//! vertex, always fall back.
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

/// No triangle: the edge is on the mesh boundary.
const NONE: u32 = u32::MAX;

/// The edge adjacency of a triangulation, built once per tessellation (its triangles stay
/// the same from frame to frame; only the positions move) and reused by every cut of every
/// frame (module docs, "Walking the open curves").
#[derive(Debug, Clone)]
pub struct MeshTopology {
    /// The number of triangles it was built from (a cheap check that it fits the surface).
    triangle_count: usize,
    /// For triangle t and its edge m = {t[m], t[m + 1 mod 3]}: the triangle on the other side
    /// and that edge's index there, or [`NONE`] on the boundary.
    across: Vec<[(u32, u8); 3]>,
    /// The boundary edges (vertex i, vertex j, triangle, edge index) with (i, j) the edge's
    /// vertices in the triangle's order, in increasing order of the vertex pair (smaller
    /// index first), the order in which [`section`] starts its open curves.
    boundary: Vec<(usize, usize, u32, u8)>,
    /// The largest vertex index + 1.
    vertex_count: usize,
    /// Whether every edge has one or two triangles and no triangle repeats a vertex; if not,
    /// cuts fall back to [`section`].
    walkable: bool,
}

impl MeshTopology {
    /// The adjacency of `triangles`.
    ///
    /// # Cost
    /// O(triangles), no hashing: the triangles' edges are bucketed by their smaller vertex
    /// (a counting sort), and the few edges of one bucket are matched by their larger vertex.
    pub fn new(triangles: &[[usize; 3]]) -> Self {
        let vertex_count = triangles.iter().flatten().max().map_or(0, |&m| m + 1);
        let walkable_indices = triangles.len() < NONE as usize
            && triangles
                .iter()
                .all(|&[a, b, c]| a != b && b != c && c != a);
        let mut topology = Self {
            triangle_count: triangles.len(),
            across: vec![[(NONE, 0); 3]; triangles.len()],
            boundary: Vec::new(),
            vertex_count,
            walkable: walkable_indices,
        };
        if !walkable_indices {
            return topology;
        }
        // Half-edges (larger vertex, triangle, edge index) bucketed by the smaller vertex.
        let edge = |t: usize, m: usize| {
            let (i, j) = (triangles[t][m], triangles[t][(m + 1) % 3]);
            (i.min(j), i.max(j))
        };
        let mut start = vec![0usize; vertex_count + 1];
        for t in 0..triangles.len() {
            for m in 0..3 {
                start[edge(t, m).0 + 1] += 1;
            }
        }
        for i in 0..vertex_count {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut half = vec![(0usize, 0u32, 0u8); start[vertex_count]];
        for t in 0..triangles.len() {
            for m in 0..3 {
                let (i, j) = edge(t, m);
                half[fill[i]] = (j, t as u32, m as u8);
                fill[i] += 1;
            }
        }
        // Within a bucket, order by the larger vertex; equal runs are one edge.
        for i in 0..vertex_count {
            let bucket = &mut half[start[i]..start[i + 1]];
            bucket.sort_unstable();
            for run in bucket.chunk_by(|x, y| x.0 == y.0) {
                match *run {
                    [(_, t, m)] => {
                        let tri = triangles[t as usize];
                        let (a, b) = (tri[m as usize], tri[(m as usize + 1) % 3]);
                        topology.boundary.push((a, b, t, m));
                    }
                    [(_, t0, m0), (_, t1, m1)] => {
                        topology.across[t0 as usize][m0 as usize] = (t1, m1);
                        topology.across[t1 as usize][m1 as usize] = (t0, m0);
                    }
                    _ => topology.walkable = false,
                }
            }
        }
        topology
    }

    /// The largest vertex index of the triangulation + 1 (0 without triangles).
    pub(crate) fn vertex_count(&self) -> usize {
        self.vertex_count
    }

    /// The open curves of χ ∩ Π: exactly [`section`]'s open curves (same points bit for bit,
    /// same ends, same order). Closed loops are left out when there is an open curve; when
    /// there is none, the result is [`section`]'s (loops or nothing).
    ///
    /// # Panics
    /// If `triangles` is not the triangulation the topology was built from (by count), or a
    /// triangle refers to a vertex beyond `positions`.
    pub fn section(
        &self,
        positions: &[[f64; 3]],
        triangles: &[[usize; 3]],
        plane: &CutPlane,
        tags: &BoundaryTags,
    ) -> Section {
        assert_eq!(
            triangles.len(),
            self.triangle_count,
            "the topology belongs to another triangulation"
        );
        assert!(
            positions.len() >= self.vertex_count,
            "a triangle refers to a vertex beyond the positions"
        );
        if !self.walkable {
            return section(positions, triangles, plane, tags);
        }
        let s = |i: usize| plane.signed_distance(positions[i]);
        // The crossing point of edge {i, j} with signed distances si, sj, computed from the
        // smaller index as [`section`] does, so the points agree bit for bit.
        let point = |(i, si): (usize, f64), (j, sj): (usize, f64)| -> [f64; 3] {
            let ((i, si), (j, sj)) = if i < j {
                ((i, si), (j, sj))
            } else {
                ((j, sj), (i, si))
            };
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
        let end = |i: usize, j: usize| End {
            edge: [i.min(j), i.max(j)],
            side: tags.get(i, j),
        };
        const NEXT: [usize; 3] = [1, 2, 0];
        const PREV: [usize; 3] = [2, 0, 1];

        let mut ended: Vec<(u32, u8)> = Vec::new();
        let mut curves = Vec::new();
        for &(i, j, t0, m0) in &self.boundary {
            let (si, sj) = (s(i), s(j));
            if (si >= 0.0) == (sj >= 0.0) || ended.contains(&(t0, m0)) {
                continue;
            }
            let mut points = vec![point((i, si), (j, sj))];
            // The walk enters triangle t through its edge m = (u, w) and leaves through the
            // other edge with mixed signs, (w, o) or (o, u), into the triangle across it. A
            // manifold chain from the boundary visits a triangle at most once and ends on the
            // boundary.
            let (mut t, mut m) = (t0 as usize, m0 as usize);
            let (mut u, mut w) = ((i, si), (j, sj));
            for _ in 0..triangles.len() {
                let o = triangles[t][PREV[m]];
                let o = (o, s(o));
                let (exit, a, b) = if (w.1 >= 0.0) != (o.1 >= 0.0) {
                    (NEXT[m], w, o)
                } else {
                    (PREV[m], o, u)
                };
                let p = point(a, b);
                if points.last() != Some(&p) {
                    points.push(p);
                }
                (t, m, u, w) = (t, exit, a, b);
                let (next, entry) = self.across[t][exit];
                if next == NONE {
                    break;
                }
                // The neighbour lists the edge's vertices in its own order.
                (t, m) = (next as usize, entry as usize);
                if triangles[t][m] != u.0 {
                    (u, w) = (w, u);
                }
            }
            ended.push((t as u32, m as u8));
            curves.push(Curve {
                points,
                ends: Some([end(i, j), end(u.0, w.0)]),
            });
        }
        if curves.is_empty() {
            return section(positions, triangles, plane, tags);
        }
        Section { curves }
    }
}
