//! Catmull-Clark refinement masks with OpenSubdiv's crease rules ("Catmark").
//!
//! A mask gives a new point as a weighted sum of parent points: the vertex itself, the vertex
//! at the far end of each incident edge, and the centre (face point) of each incident face.
//!
//! | New point | Weights |
//! |---|---|
//! | face point of an m-gon | `F = (1/m) Σ vᵢ` |
//! | smooth edge point | `E = ¼ v₀ + ¼ v₁ + ¼ F₀ + ¼ F₁` |
//! | crease (sharp or boundary) edge point | `E = ½ v₀ + ½ v₁` |
//! | smooth or dart vertex of valence n | `V' = ((n−2)/n) v + (1/n²) Σ eⱼ + (1/n²) Σ Fⱼ` |
//! | crease vertex (exactly two sharp edges a, b) | `V' = ¾ v + ⅛ e_a + ⅛ e_b` |
//! | corner vertex | `V' = v` |
//!
//! The vertex rule comes from the sharpness around the vertex (OSD
//! `Crease::DetermineVertexVertexRule`): a sharp vertex is a corner; otherwise 0, 1, 2 or more
//! sharp incident edges give smooth, dart (smooth mask), crease or corner. The two crease
//! edges are the first and last sharp edges in the counter-clockwise ring.
//!
//! Semi-sharp features blend the parent's rule with the child's when the sharpness runs out
//! during this step:
//! - an edge of sharpness s ≤ 1 whose children are smooth gets
//!   `s · crease + (1 − s) · smooth` (vertex weights `s/2 + (1−s)/4`, face weights `(1−s)/4`);
//! - a vertex whose rule changes gets `w · parent + (1 − w) · child`, with w the mean of the
//!   sharpnesses that decay to zero in this step (the vertex's own if it does, and each
//!   incident edge with 0 < s ≤ 1), clamped to 1 (OSD `ComputeFractionalWeightAtVertex`).
//!
//! The smooth vertex rule is the textbook `(Q + 2R + (n − 3) v)/n` of Catmull & Clark, with Q
//! the mean of the face points and R the mean of the edge midpoints. OpenSubdiv's optional
//! "smooth triangle" weights (`TRI_SUB_SMOOTH`) are not implemented; triangles use the
//! standard rules above (OSD's default `TRI_SUB_CATMARK`).
//!
//! # References
//! - Catmull & Clark (1978), *Recursively generated B-spline surfaces on arbitrary
//!   topological meshes*, Computer-Aided Design 10(6):350–355.
//! - OpenSubdiv 3.x, `sdc/catmarkScheme.h` (the masks), `sdc/scheme.h`
//!   (`ComputeEdgeVertexMask`, `ComputeVertexVertexMask`), `sdc/crease.cpp` (rules and
//!   fractional weights).

use super::tags::{decrement, is_sharp};

/// Which refinement (and limit) rule a vertex follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Rule {
    /// No sharp incident edges.
    Smooth,
    /// One sharp incident edge: the end of a crease inside the surface; smooth masks.
    Dart,
    /// Exactly two sharp incident edges (every regular boundary vertex).
    Crease,
    /// A sharp vertex, or more than two sharp incident edges.
    Corner,
}

/// The rule for a vertex with the given sharpness and incident edge sharpnesses.
pub(crate) fn determine_rule(vertex_sharpness: f64, edge_sharpness: &[f64]) -> Rule {
    if is_sharp(vertex_sharpness) {
        return Rule::Corner;
    }
    match edge_sharpness.iter().filter(|&&s| is_sharp(s)).count() {
        0 => Rule::Smooth,
        1 => Rule::Dart,
        2 => Rule::Crease,
        _ => Rule::Corner,
    }
}

/// Ring positions of the first and the last sharp edge (OSD `GetSharpEdgePairOfCrease`).
pub(crate) fn crease_ends(edge_sharpness: &[f64]) -> [usize; 2] {
    let first = edge_sharpness
        .iter()
        .position(|&s| is_sharp(s))
        .expect("a crease vertex has sharp edges");
    let last = edge_sharpness
        .iter()
        .rposition(|&s| is_sharp(s))
        .expect("a crease vertex has sharp edges");
    [first, last]
}

/// Edge-point weights: `vertex` for each end, `face` for each incident face point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct EdgeMask {
    pub vertex: f64,
    pub face: f64,
}

/// The edge-point mask of an edge with `sharpness` (its child edges decay uniformly).
pub(crate) fn edge_mask(sharpness: f64) -> EdgeMask {
    const SMOOTH: EdgeMask = EdgeMask {
        vertex: 0.25,
        face: 0.25,
    };
    if !is_sharp(sharpness) {
        return SMOOTH;
    }
    // Uniform creasing: both child edges get decrement(s); sharp children ⇒ crease child rule.
    if is_sharp(decrement(sharpness)) {
        return EdgeMask {
            vertex: 0.5,
            face: 0.0,
        };
    }
    // Crease-to-smooth transition, weighted by the parent sharpness (here 0 < s ≤ 1).
    let p = sharpness;
    EdgeMask {
        vertex: p * 0.5 + (1.0 - p) * SMOOTH.vertex,
        face: (1.0 - p) * SMOOTH.face,
    }
}

/// Vertex-point weights: the vertex, each ring edge's far vertex, each ring face's point.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct VertexMask {
    pub vertex: f64,
    pub edges: Vec<f64>,
    pub faces: Vec<f64>,
}

impl VertexMask {
    fn zero(num_edges: usize, num_faces: usize) -> Self {
        Self {
            vertex: 0.0,
            edges: vec![0.0; num_edges],
            faces: vec![0.0; num_faces],
        }
    }

    fn for_rule(rule: Rule, num_edges: usize, num_faces: usize, edge_sharpness: &[f64]) -> Self {
        let mut m = Self::zero(num_edges, num_faces);
        match rule {
            Rule::Smooth | Rule::Dart => {
                // A smooth vertex is interior, so n = #faces = #edges.
                let n = num_faces as f64;
                m.vertex = (n - 2.0) / n;
                m.edges.fill(1.0 / (n * n));
                m.faces.fill(1.0 / (n * n));
            }
            Rule::Crease => {
                let [a, b] = crease_ends(edge_sharpness);
                m.vertex = 0.75;
                m.edges[a] = 0.125;
                m.edges[b] = 0.125;
            }
            Rule::Corner => m.vertex = 1.0,
        }
        m
    }
}

/// The vertex-point mask of a vertex.
///
/// `parent_rule`, `vertex_sharpness` and `edge_sharpness` (ring order) describe the vertex at
/// this level; the child values are computed here by uniform decay, and the child rule is the
/// rule of the child vertex at the next level.
pub(crate) fn vertex_mask(
    num_faces: usize,
    parent_rule: Rule,
    vertex_sharpness: f64,
    edge_sharpness: &[f64],
) -> VertexMask {
    let num_edges = edge_sharpness.len();
    if matches!(parent_rule, Rule::Smooth | Rule::Dart) {
        return VertexMask::for_rule(parent_rule, num_edges, num_faces, edge_sharpness);
    }
    let parent = VertexMask::for_rule(parent_rule, num_edges, num_faces, edge_sharpness);

    let child_vertex_sharpness = decrement(vertex_sharpness);
    let child_edge_sharpness: Vec<f64> = edge_sharpness.iter().map(|&s| decrement(s)).collect();
    let child_rule = determine_rule(child_vertex_sharpness, &child_edge_sharpness);
    if child_rule == parent_rule {
        return parent;
    }
    let child = VertexMask::for_rule(child_rule, num_edges, num_faces, &child_edge_sharpness);

    // OSD ComputeFractionalWeightAtVertex, uniform creasing.
    let mut sum = 0.0;
    let mut count = 0usize;
    if is_sharp(vertex_sharpness) && !is_sharp(child_vertex_sharpness) {
        sum += vertex_sharpness;
        count += 1;
    }
    for &s in edge_sharpness {
        if is_sharp(s) && s <= 1.0 {
            sum += s;
            count += 1;
        }
    }
    let w = if count == 0 {
        0.0
    } else {
        (sum / count as f64).min(1.0)
    };
    let mut m = VertexMask::zero(num_edges, num_faces);
    m.vertex = w * parent.vertex + (1.0 - w) * child.vertex;
    for i in 0..num_edges {
        m.edges[i] = w * parent.edges[i] + (1.0 - w) * child.edges[i];
    }
    for i in 0..num_faces {
        m.faces[i] = w * parent.faces[i] + (1.0 - w) * child.faces[i];
    }
    m
}
