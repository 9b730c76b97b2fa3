//! Uniform refinement: each level splits every m-gon into m quads, and every new point is a
//! stencil (sparse weighted sum) of the control vertices.
//!
//! # Vertex order of a refined level (OpenSubdiv's default uniform order)
//! With V vertices, F faces and E edges at level k, level k + 1 lists
//! 1. the child of each vertex, in vertex order (`0 … V−1`, so a control vertex keeps its
//!    index at every level),
//! 2. the point of each face, in face order (`V … V+F−1`),
//! 3. the point of each edge, in edge order (`V+F … V+F+E−1`).
//!
//! Child face `j` of face f (index `Σ sizes of faces before f + j`) is the quad at f's corner
//! j: (corner child, next edge point, face point, previous edge point), rotated for a quad
//! parent so the corner child sits at position j, as OpenSubdiv does. Child edges list first
//! those inside faces (face point → edge point, per face and corner), then two per parent
//! edge (edge point → child of each end). Rings start where OpenSubdiv's quad refinement
//! puts them: a vertex child starts in the child of its parent's first ring face; a face point
//! in the face's child 0; an edge point in the child of the edge's first face at the corner
//! that follows the edge. So refined points, faces and tangent directions correspond 1:1 to
//! `Far::TopologyRefiner::RefineUniform` with default options.
//!
//! # References
//! - OpenSubdiv 3.x, `vtr/refinement.cpp` (`populateParentChildIndices`),
//!   `vtr/quadRefinement.cpp` (child topology), `far/primvarRefiner.h` (how masks are applied).

use super::error::TopologyError;
use super::level::Level;
use super::limit::{LimitStencils, limit_masks};
use super::rules::{Rule, edge_mask, vertex_mask};
use super::stencil::{StencilTable, TableBuilder};
use super::tags::decrement;
use super::topology::{OrderHints, Topology};

/// Refines `parent` once; returns the child level and the stencils of its vertices in terms
/// of the parent's vertices.
pub(crate) fn refine_once(parent: &Level) -> (Level, StencilTable) {
    let t = parent.topology();
    let (nv, nf, ne, nc) = (
        t.num_vertices(),
        t.num_faces(),
        t.num_edges(),
        t.num_corners(),
    );
    let face_point = |f: usize| nv + f;
    let edge_point = |e: usize| nv + nf + e;
    let edge_in_face = |e: usize, f: usize| {
        t.face_edges(f)
            .iter()
            .position(|&x| x == e)
            .expect("edge of face")
    };

    // Child faces, in parent face order.
    let mut face_offsets = Vec::with_capacity(nc + 1);
    let mut face_vertices = Vec::with_capacity(4 * nc);
    face_offsets.push(0);
    for f in 0..nf {
        let (fv, fe) = (t.face(f), t.face_edges(f));
        let n = fv.len();
        for j in 0..n {
            let quad = [
                fv[j],
                edge_point(fe[j]),
                face_point(f),
                edge_point(fe[(j + n - 1) % n]),
            ];
            // A quad parent's children are rotated so the corner child sits at position j.
            let rot = if n == 4 { j } else { 0 };
            let mut child = [0; 4];
            for (k, &c) in quad.iter().enumerate() {
                child[(k + rot) % 4] = c;
            }
            face_vertices.extend_from_slice(&child);
            face_offsets.push(face_vertices.len());
        }
    }

    // Child edges: inside faces first, then two per parent edge.
    let mut edges = Vec::with_capacity(nc + 2 * ne);
    let mut edge_first_face = Vec::with_capacity(nc + 2 * ne);
    for f in 0..nf {
        for (j, &e) in t.face_edges(f).iter().enumerate() {
            edges.push([face_point(f), edge_point(e)]);
            edge_first_face.push(t.face_offset(f) + j);
        }
    }
    for e in 0..ne {
        let f0 = t.edge_faces(e)[0];
        let i = edge_in_face(e, f0);
        let n = t.face(f0).len();
        for end in t.edge(e) {
            edges.push([edge_point(e), end]);
            let child_of_edge = usize::from(t.face(f0)[i] != end);
            edge_first_face.push(t.face_offset(f0) + (i + child_of_edge) % n);
        }
    }

    // Where each child ring starts (used for interior vertices only).
    let mut ring_start_face = Vec::with_capacity(nv + nf + ne);
    for v in 0..nv {
        let start = match (t.vertex_faces(v).first(), t.vertex_face_corners(v).first()) {
            (Some(&f), Some(&k)) => t.face_offset(f) + k,
            _ => 0,
        };
        ring_start_face.push(start);
    }
    for f in 0..nf {
        ring_start_face.push(t.face_offset(f));
    }
    for e in 0..ne {
        let f0 = t.edge_faces(e)[0];
        let n = t.face(f0).len();
        ring_start_face.push(t.face_offset(f0) + (edge_in_face(e, f0) + 1) % n);
    }
    let hints = OrderHints {
        ring_start_face,
        edge_first_face,
    };
    let child_topology = Topology::build(
        nv + nf + ne,
        face_offsets,
        face_vertices,
        Some(edges),
        Some(&hints),
    )
    .expect("the refinement of a valid mesh is valid");

    // Uniform creasing: parent edge children inherit decrement(s); face-interior edges smooth.
    let mut edge_sharpness = vec![0.0; nc];
    for e in 0..ne {
        let s = decrement(parent.edge_sharpness(e));
        edge_sharpness.extend_from_slice(&[s, s]);
    }
    let mut vertex_sharpness: Vec<f64> = (0..nv)
        .map(|v| decrement(parent.vertex_sharpness(v)))
        .collect();
    vertex_sharpness.resize(nv + nf + ne, 0.0);
    let child = Level::from_parts(child_topology, edge_sharpness, vertex_sharpness);

    (child, step_stencils(parent))
}

/// Child-vertex stencils of one refinement step, in the child vertex order.
fn step_stencils(parent: &Level) -> StencilTable {
    let t = parent.topology();
    let mut b = TableBuilder::new(t.num_vertices());
    let add_face_point = |b: &mut TableBuilder, f: usize, w: f64| {
        let fv = t.face(f);
        let share = w / fv.len() as f64;
        for &u in fv {
            b.row().add(u, share);
        }
    };

    for v in 0..t.num_vertices() {
        let ring = t.vertex_edges(v);
        if ring.is_empty() {
            b.row().add(v, 1.0);
        } else {
            let rule: Rule = parent.rule(v);
            let m = vertex_mask(
                t.vertex_faces(v).len(),
                rule,
                parent.vertex_sharpness(v),
                &parent.ring_sharpness(v),
            );
            for (i, &f) in t.vertex_faces(v).iter().enumerate() {
                add_face_point(&mut b, f, m.faces[i]);
            }
            for (i, &e) in ring.iter().enumerate() {
                b.row().add(t.other_end(e, v), m.edges[i]);
            }
            b.row().add(v, m.vertex);
        }
        b.end_row();
    }
    for f in 0..t.num_faces() {
        add_face_point(&mut b, f, 1.0);
        b.end_row();
    }
    for e in 0..t.num_edges() {
        let m = edge_mask(parent.edge_sharpness(e));
        if m.face != 0.0 {
            for &f in t.edge_faces(e) {
                add_face_point(&mut b, f, m.face);
            }
        }
        for end in t.edge(e) {
            b.row().add(end, m.vertex);
        }
        b.end_row();
    }
    b.finish()
}

/// A control level refined uniformly to `max_level`, with the stencils of every level in
/// terms of the control vertices.
///
/// Build it once per template; then each frame's refined or limit points are sparse
/// matrix–vector products ([`StencilTable::apply`]).
#[derive(Debug, Clone)]
pub struct Refiner {
    levels: Vec<Level>,
    steps: Vec<StencilTable>,
    composite: Vec<StencilTable>,
}

impl Refiner {
    /// Refines `control` uniformly `max_level` times.
    pub fn new(control: Level, max_level: usize) -> Self {
        let n = control.topology().num_vertices();
        let mut levels = vec![control];
        let mut steps = Vec::with_capacity(max_level);
        let mut composite = vec![StencilTable::identity(n)];
        for k in 0..max_level {
            let (child, step) = refine_once(&levels[k]);
            composite.push(step.compose(&composite[k]));
            levels.push(child);
            steps.push(step);
        }
        Self {
            levels,
            steps,
            composite,
        }
    }

    /// The deepest level available.
    pub fn max_level(&self) -> usize {
        self.levels.len() - 1
    }

    /// Level `k` (0 = the control level).
    ///
    /// # Panics
    /// If `k > max_level()`.
    pub fn level(&self, k: usize) -> &Level {
        &self.levels[k]
    }

    /// Stencils of level `k` in terms of level `k − 1` (`k ≥ 1`).
    ///
    /// # Panics
    /// If `k == 0` or `k > max_level()`.
    pub fn step(&self, k: usize) -> &StencilTable {
        &self.steps[k - 1]
    }

    /// Stencils of level `k` in terms of the control vertices (the identity for `k = 0`).
    ///
    /// # Panics
    /// If `k > max_level()`.
    pub fn stencils(&self, k: usize) -> &StencilTable {
        &self.composite[k]
    }

    /// The points of level `k` for the given control points.
    ///
    /// # Panics
    /// If `k > max_level()` or `control` has the wrong length.
    pub fn refine(&self, control: &[[f64; 3]], k: usize) -> Vec<[f64; 3]> {
        self.composite[k].apply(control)
    }

    /// Limit position and tangent stencils of every level-`k` vertex, in terms of the
    /// control vertices.
    ///
    /// # Errors
    /// [`TopologyError::LevelOutOfRange`] beyond `max_level()`; [`TopologyError::NotAQuad`]
    /// at level 0 if a face is not a quad (limit masks need quads).
    pub fn limit_stencils(&self, k: usize) -> Result<LimitStencils, TopologyError> {
        let level = self.levels.get(k).ok_or(TopologyError::LevelOutOfRange {
            level: k,
            max_level: self.max_level(),
        })?;
        Ok(limit_masks(level, k)?.compose(&self.composite[k]))
    }

    /// Limit stencils of the control vertices themselves (one row per control vertex),
    /// evaluated at `max_level()`.
    ///
    /// A control vertex keeps its index at every level, so these are the first rows of
    /// [`Refiner::limit_stencils`]`(max_level())`. They are exact once `max_level()` is at
    /// least [`Level::levels_for_exact_limit`] of the control level (0 for a quad cage with
    /// only infinitely sharp or no creases). Row `v` is the design-matrix row of a marker
    /// placed at the limit point of control vertex v.
    ///
    /// # Errors
    /// As [`Refiner::limit_stencils`].
    pub fn control_limit_stencils(&self) -> Result<LimitStencils, TopologyError> {
        let rows: Vec<usize> = (0..self.levels[0].topology().num_vertices()).collect();
        Ok(self.limit_stencils(self.max_level())?.select(&rows))
    }
}
