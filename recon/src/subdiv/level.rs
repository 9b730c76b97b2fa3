//! One level of a subdivision hierarchy: topology plus edge and vertex sharpness and the rule
//! each vertex follows.
//!
//! At the control level the sharpness comes from the [`Tags`]: creases and corners as given,
//! every boundary edge infinitely sharp, and under [`BoundaryMode::EdgeAndCorner`] every
//! topological corner (one face, two edges) infinitely sharp. A vertex used by no face is
//! treated as an infinitely sharp corner (it is carried along unchanged).
//!
//! # References
//! - OpenSubdiv 3.x, `far/topologyRefinerFactory.cpp` (`prepareComponentTagsAndSharpness`).

use super::error::TopologyError;
use super::rules::{Rule, determine_rule};
use super::tags::{BoundaryMode, SHARPNESS_INFINITE, Tags};
use super::topology::Topology;

/// Topology, sharpness and vertex rules of one level.
#[derive(Debug, Clone, PartialEq)]
pub struct Level {
    topology: Topology,
    edge_sharpness: Vec<f64>,
    vertex_sharpness: Vec<f64>,
    rules: Vec<Rule>,
}

impl Level {
    /// The control level of a mesh with `num_vertices` vertices, `faces` (counter-clockwise
    /// vertex lists) and `tags`.
    ///
    /// # Errors
    /// Any [`Topology::new`] error, a crease between vertices that share no edge, a corner on a
    /// vertex that does not exist, or a negative or NaN sharpness.
    pub fn new<F: AsRef<[usize]>>(
        num_vertices: usize,
        faces: &[F],
        tags: &Tags,
    ) -> Result<Self, TopologyError> {
        let topology = Topology::new(num_vertices, faces)?;
        let mut edge_sharpness = vec![0.0; topology.num_edges()];
        let mut vertex_sharpness = vec![0.0; num_vertices];
        for c in &tags.creases {
            check_sharpness(c.sharpness, || format!("crease ({}, {})", c.v0, c.v1))?;
            let e = (c.v0 < num_vertices && c.v1 < num_vertices)
                .then(|| topology.find_edge(c.v0, c.v1))
                .flatten()
                .ok_or(TopologyError::UnknownCreaseEdge { v0: c.v0, v1: c.v1 })?;
            edge_sharpness[e] = c.sharpness;
        }
        for c in &tags.corners {
            check_sharpness(c.sharpness, || format!("corner {}", c.vertex))?;
            if c.vertex >= num_vertices {
                return Err(TopologyError::CornerOutOfRange {
                    vertex: c.vertex,
                    num_vertices,
                });
            }
            vertex_sharpness[c.vertex] = c.sharpness;
        }
        for (e, s) in edge_sharpness.iter_mut().enumerate() {
            if topology.is_boundary_edge(e) {
                *s = SHARPNESS_INFINITE;
            }
        }
        for (v, s) in vertex_sharpness.iter_mut().enumerate() {
            let faces = topology.vertex_faces(v).len();
            let edges = topology.vertex_edges(v).len();
            let corner = faces == 1 && edges == 2;
            if faces == 0 || (corner && tags.boundary == BoundaryMode::EdgeAndCorner) {
                *s = SHARPNESS_INFINITE;
            }
        }
        Ok(Self::from_parts(topology, edge_sharpness, vertex_sharpness))
    }

    /// Assembles a level and derives each vertex's rule from the sharpness around it.
    pub(crate) fn from_parts(
        topology: Topology,
        edge_sharpness: Vec<f64>,
        vertex_sharpness: Vec<f64>,
    ) -> Self {
        let mut ring = Vec::new();
        let rules = (0..topology.num_vertices())
            .map(|v| {
                ring.clear();
                ring.extend(topology.vertex_edges(v).iter().map(|&e| edge_sharpness[e]));
                determine_rule(vertex_sharpness[v], &ring)
            })
            .collect();
        Self {
            topology,
            edge_sharpness,
            vertex_sharpness,
            rules,
        }
    }

    /// The mesh connectivity of this level.
    pub fn topology(&self) -> &Topology {
        &self.topology
    }

    /// Sharpness of edge `e` (boundary edges are [`SHARPNESS_INFINITE`]).
    pub fn edge_sharpness(&self, e: usize) -> f64 {
        self.edge_sharpness[e]
    }

    /// Sharpness of vertex `v`.
    pub fn vertex_sharpness(&self, v: usize) -> f64 {
        self.vertex_sharpness[v]
    }

    /// The rule vertex `v` follows at this level.
    pub fn rule(&self, v: usize) -> Rule {
        self.rules[v]
    }

    /// Sharpness of the edges around `v`, in ring order.
    pub(crate) fn ring_sharpness(&self, v: usize) -> Vec<f64> {
        self.topology
            .vertex_edges(v)
            .iter()
            .map(|&e| self.edge_sharpness[e])
            .collect()
    }

    /// How many uniform levels make vertex limit masks exact: one if any face is not a quad
    /// (limit masks need quads), and at least ⌈s⌉ for the largest semi-sharp sharpness s,
    /// since a semi-sharp feature that has not decayed is "neither sharp nor smooth" (OSD
    /// `sdc/scheme.h`).
    pub fn levels_for_exact_limit(&self) -> usize {
        let semi = self
            .edge_sharpness
            .iter()
            .chain(&self.vertex_sharpness)
            .filter(|&&s| s > 0.0 && s < SHARPNESS_INFINITE)
            .fold(0.0f64, |m, &s| m.max(s));
        let quads = usize::from(!self.topology.is_all_quads());
        quads.max(semi.ceil() as usize)
    }
}

fn check_sharpness(s: f64, element: impl FnOnce() -> String) -> Result<(), TopologyError> {
    if s.is_nan() || s < 0.0 {
        return Err(TopologyError::BadSharpness {
            element: element(),
            value: s,
        });
    }
    Ok(())
}
