//! Face-vertex mesh topology with an edge map and counter-clockwise vertex rings.
//!
//! Faces are lists of vertex indices wound counter-clockwise seen from the side the surface
//! normal points to. Edge `k` of a face joins its corners `k` and `k + 1` (cyclically).
//!
//! # Ordering (the OpenSubdiv `Vtr` conventions, so refined vertices can be compared 1:1)
//! - Edges of a control mesh are numbered in order of first appearance while walking the faces
//!   in order and each face's corners in order; an edge keeps the direction in which it was
//!   first seen.
//! - An edge's faces are listed in face order (the first face is the one that created it).
//! - The ring of a vertex lists its edges and faces counter-clockwise with face `i` between
//!   edge `i` and edge `i + 1`. An interior vertex starts at its lowest-numbered face, with
//!   edge 0 the edge *leaving* the vertex in that face. A boundary vertex starts at the boundary
//!   edge leaving it (its "leading" edge) and ends at the other boundary edge, so it has one
//!   more edge than faces.
//! - Refined levels are built by [`crate::subdiv::refine`], which chooses the starting face of
//!   each ring the way OpenSubdiv's quad refinement inherits it from the parent; see there.
//!
//! A vertex used by no face is kept (it has an empty ring) and is carried through refinement
//! unchanged, as OpenSubdiv does with such vertices.
//!
//! # References
//! - OpenSubdiv 3.x, `vtr/level.cpp` (`completeTopologyFromFaceVertices`,
//!   `orderVertexFacesAndEdges`): the orderings above.

use super::error::TopologyError;

/// Marks an absent face (the missing second face of a boundary edge).
pub(crate) const NONE: usize = usize::MAX;

/// A validated manifold mesh: faces, edges, and the ordered one-ring of each vertex.
#[derive(Debug, Clone, PartialEq)]
pub struct Topology {
    num_vertices: usize,
    face_offsets: Vec<usize>,
    face_vertices: Vec<usize>,
    /// Parallel to `face_vertices`: edge `k` of a face joins corner `k` and `k + 1`.
    face_edges: Vec<usize>,
    edge_vertices: Vec<[usize; 2]>,
    /// First and (if interior) second face; [`NONE`] for a boundary edge's missing face.
    edge_faces: Vec<[usize; 2]>,
    ring_edge_offsets: Vec<usize>,
    ring_edges: Vec<usize>,
    ring_face_offsets: Vec<usize>,
    ring_faces: Vec<usize>,
    /// Parallel to `ring_faces`: the vertex's corner index within that face.
    ring_corners: Vec<usize>,
}

/// Optional overrides used when building a refined level: which face each ring starts at and
/// which face is listed first for each edge (see [`crate::subdiv::refine`]).
#[derive(Debug, Default)]
pub(crate) struct OrderHints {
    pub ring_start_face: Vec<usize>,
    pub edge_first_face: Vec<usize>,
}

impl Topology {
    /// Builds and validates the topology of a control mesh with `num_vertices` vertices.
    ///
    /// # Errors
    /// [`TopologyError`] naming the first offending face, edge or vertex: no faces, fewer than
    /// 3 corners, a repeated or out-of-range vertex, an edge with more than two faces, two faces
    /// traversing an edge the same way, or a vertex whose faces do not form one fan.
    pub fn new<F: AsRef<[usize]>>(num_vertices: usize, faces: &[F]) -> Result<Self, TopologyError> {
        let mut face_offsets = Vec::with_capacity(faces.len() + 1);
        let mut face_vertices = Vec::new();
        face_offsets.push(0);
        for f in faces {
            face_vertices.extend_from_slice(f.as_ref());
            face_offsets.push(face_vertices.len());
        }
        Self::build(num_vertices, face_offsets, face_vertices, None, None)
    }

    /// The general constructor: `edges`, when given, fixes the edge numbering and direction
    /// (every face side must be one of them); `hints` fixes ring starts and edge-face order.
    pub(crate) fn build(
        num_vertices: usize,
        face_offsets: Vec<usize>,
        face_vertices: Vec<usize>,
        edges: Option<Vec<[usize; 2]>>,
        hints: Option<&OrderHints>,
    ) -> Result<Self, TopologyError> {
        let num_faces = face_offsets.len() - 1;
        if num_faces == 0 {
            return Err(TopologyError::NoFaces);
        }
        for f in 0..num_faces {
            let fv = &face_vertices[face_offsets[f]..face_offsets[f + 1]];
            if fv.len() < 3 {
                return Err(TopologyError::DegenerateFace {
                    face: f,
                    len: fv.len(),
                });
            }
            for (k, &v) in fv.iter().enumerate() {
                if v >= num_vertices {
                    return Err(TopologyError::VertexOutOfRange {
                        face: f,
                        vertex: v,
                        num_vertices,
                    });
                }
                if fv[..k].contains(&v) {
                    return Err(TopologyError::RepeatedVertex { face: f, vertex: v });
                }
            }
        }

        // Vertex → incident edges, for the edge look-up (as OSD does, by scanning the few
        // edges already incident to the first vertex).
        let mut vert_edges: Vec<Vec<usize>> = vec![Vec::new(); num_vertices];
        let mut edge_vertices = edges.unwrap_or_default();
        let predefined = !edge_vertices.is_empty();
        for (e, &[a, b]) in edge_vertices.iter().enumerate() {
            vert_edges[a].push(e);
            vert_edges[b].push(e);
        }
        let mut edge_faces: Vec<[usize; 2]> = vec![[NONE, NONE]; edge_vertices.len()];
        // Whether the first face traverses the edge from its v0 to its v1.
        let mut edge_forward: Vec<bool> = vec![false; edge_vertices.len()];
        let mut face_edges = vec![NONE; face_vertices.len()];

        for f in 0..num_faces {
            let (start, end) = (face_offsets[f], face_offsets[f + 1]);
            let n = end - start;
            for k in 0..n {
                let a = face_vertices[start + k];
                let b = face_vertices[start + (k + 1) % n];
                let found = vert_edges[a].iter().copied().find(|&e| {
                    let [p, q] = edge_vertices[e];
                    (p == a && q == b) || (p == b && q == a)
                });
                let e = match found {
                    Some(e) => e,
                    None => {
                        assert!(
                            !predefined,
                            "refined topology: face side ({a}, {b}) is not a listed edge"
                        );
                        let e = edge_vertices.len();
                        edge_vertices.push([a, b]);
                        edge_faces.push([NONE, NONE]);
                        edge_forward.push(true);
                        vert_edges[a].push(e);
                        vert_edges[b].push(e);
                        e
                    }
                };
                let forward = edge_vertices[e][0] == a;
                let [f0, f1] = edge_faces[e];
                if f0 == NONE {
                    edge_faces[e][0] = f;
                    edge_forward[e] = forward;
                } else if f1 == NONE {
                    if edge_forward[e] == forward {
                        return Err(TopologyError::InconsistentWinding {
                            v0: a,
                            v1: b,
                            face0: f0,
                            face1: f,
                        });
                    }
                    edge_faces[e][1] = f;
                } else {
                    let [v0, v1] = edge_vertices[e];
                    return Err(TopologyError::NonManifoldEdge {
                        v0,
                        v1,
                        faces: vec![f0, f1, f],
                    });
                }
                face_edges[start + k] = e;
            }
        }
        if let Some(h) = hints {
            for (e, faces) in edge_faces.iter_mut().enumerate() {
                if faces[1] != NONE && faces[1] == h.edge_first_face[e] {
                    faces.swap(0, 1);
                }
            }
        }

        // Vertex → (face, corner) in face order.
        let mut vert_faces: Vec<Vec<(usize, usize)>> = vec![Vec::new(); num_vertices];
        for f in 0..num_faces {
            for (k, &v) in face_vertices[face_offsets[f]..face_offsets[f + 1]]
                .iter()
                .enumerate()
            {
                vert_faces[v].push((f, k));
            }
        }

        let mut topo = Topology {
            num_vertices,
            face_offsets,
            face_vertices,
            face_edges,
            edge_vertices,
            edge_faces,
            ring_edge_offsets: Vec::with_capacity(num_vertices + 1),
            ring_edges: Vec::new(),
            ring_face_offsets: Vec::with_capacity(num_vertices + 1),
            ring_faces: Vec::new(),
            ring_corners: Vec::new(),
        };
        topo.ring_edge_offsets.push(0);
        topo.ring_face_offsets.push(0);
        for v in 0..num_vertices {
            topo.push_ring(v, &vert_faces[v], &vert_edges[v], hints)?;
        }
        Ok(topo)
    }

    /// Walks the ring of `v` counter-clockwise and appends it.
    fn push_ring(
        &mut self,
        v: usize,
        faces: &[(usize, usize)],
        edges: &[usize],
        hints: Option<&OrderHints>,
    ) -> Result<(), TopologyError> {
        let nonmanifold = TopologyError::NonManifoldVertex { vertex: v };
        if faces.is_empty() {
            self.ring_edge_offsets.push(self.ring_edges.len());
            self.ring_face_offsets.push(self.ring_faces.len());
            return Ok(());
        }
        let boundary_edges = edges.iter().filter(|&&e| self.is_boundary_edge(e)).count();
        let start = match boundary_edges {
            0 => match hints {
                Some(h) => *faces
                    .iter()
                    .find(|(f, _)| *f == h.ring_start_face[v])
                    .expect("ring start hint names an incident face"),
                None => faces[0],
            },
            2 => *faces
                .iter()
                .find(|&&(f, k)| self.is_boundary_edge(self.face_edges(f)[k]))
                .ok_or(nonmanifold.clone())?,
            _ => return Err(nonmanifold),
        };
        let (first_edges, first_faces) = (self.ring_edges.len(), self.ring_faces.len());
        let (mut f, mut k) = start;
        self.ring_edges.push(self.face_edges(f)[k]);
        loop {
            self.ring_faces.push(f);
            self.ring_corners.push(k);
            if self.ring_faces.len() - first_faces > faces.len() {
                return Err(nonmanifold);
            }
            let n = self.face(f).len();
            let trailing = self.face_edges(f)[(k + n - 1) % n];
            let [g0, g1] = self.edge_faces[trailing];
            let next = if g0 == f { g1 } else { g0 };
            if next == NONE {
                self.ring_edges.push(trailing);
                break;
            }
            if next == start.0 {
                break;
            }
            self.ring_edges.push(trailing);
            f = next;
            k = self
                .face(f)
                .iter()
                .position(|&u| u == v)
                .expect("face across an edge of v contains v");
        }
        if self.ring_faces.len() - first_faces != faces.len()
            || self.ring_edges.len() - first_edges != edges.len()
        {
            return Err(nonmanifold);
        }
        self.ring_edge_offsets.push(self.ring_edges.len());
        self.ring_face_offsets.push(self.ring_faces.len());
        Ok(())
    }

    /// Number of vertices (including any used by no face).
    pub fn num_vertices(&self) -> usize {
        self.num_vertices
    }

    /// Number of faces.
    pub fn num_faces(&self) -> usize {
        self.face_offsets.len() - 1
    }

    /// Number of edges.
    pub fn num_edges(&self) -> usize {
        self.edge_vertices.len()
    }

    /// The vertices of face `f`, counter-clockwise.
    pub fn face(&self, f: usize) -> &[usize] {
        &self.face_vertices[self.face_offsets[f]..self.face_offsets[f + 1]]
    }

    /// The edges of face `f`; edge `k` joins corners `k` and `k + 1`.
    pub fn face_edges(&self, f: usize) -> &[usize] {
        &self.face_edges[self.face_offsets[f]..self.face_offsets[f + 1]]
    }

    /// Index of the first corner of face `f` in the flattened corner list (the sum of the sizes
    /// of the faces before it). Child face `j` of face `f` has this index plus `j`.
    pub fn face_offset(&self, f: usize) -> usize {
        self.face_offsets[f]
    }

    /// Total number of face corners (the number of faces after one refinement).
    pub fn num_corners(&self) -> usize {
        self.face_vertices.len()
    }

    /// The two end vertices of edge `e`, in the direction it was first seen.
    pub fn edge(&self, e: usize) -> [usize; 2] {
        self.edge_vertices[e]
    }

    /// The faces of edge `e`: one (boundary) or two.
    pub fn edge_faces(&self, e: usize) -> &[usize] {
        let faces = &self.edge_faces[e];
        if faces[1] == NONE {
            &faces[..1]
        } else {
            &faces[..]
        }
    }

    /// Whether edge `e` has a single face.
    pub fn is_boundary_edge(&self, e: usize) -> bool {
        self.edge_faces[e][1] == NONE
    }

    /// The edges around vertex `v`, counter-clockwise (see the module docs for the start).
    pub fn vertex_edges(&self, v: usize) -> &[usize] {
        &self.ring_edges[self.ring_edge_offsets[v]..self.ring_edge_offsets[v + 1]]
    }

    /// The faces around vertex `v`; face `i` lies between edge `i` and edge `i + 1`.
    pub fn vertex_faces(&self, v: usize) -> &[usize] {
        &self.ring_faces[self.ring_face_offsets[v]..self.ring_face_offsets[v + 1]]
    }

    /// Parallel to [`Topology::vertex_faces`]: the corner index of `v` within each face.
    pub fn vertex_face_corners(&self, v: usize) -> &[usize] {
        &self.ring_corners[self.ring_face_offsets[v]..self.ring_face_offsets[v + 1]]
    }

    /// Whether vertex `v` lies on the boundary (has fewer faces than edges).
    pub fn is_boundary_vertex(&self, v: usize) -> bool {
        self.vertex_edges(v).len() != self.vertex_faces(v).len()
    }

    /// The vertex at the other end of edge `e` from `v`.
    pub fn other_end(&self, e: usize, v: usize) -> usize {
        let [a, b] = self.edge_vertices[e];
        if a == v { b } else { a }
    }

    /// The edge joining `a` and `b`, if any.
    pub fn find_edge(&self, a: usize, b: usize) -> Option<usize> {
        self.vertex_edges(a)
            .iter()
            .copied()
            .find(|&e| self.other_end(e, a) == b)
    }

    /// Whether every face is a quad.
    pub fn is_all_quads(&self) -> bool {
        (0..self.num_faces()).all(|f| self.face(f).len() == 4)
    }

    /// V − E + F (2 for a closed sphere-like mesh, 1 for a disc).
    pub fn euler_characteristic(&self) -> i64 {
        self.num_vertices as i64 - self.num_edges() as i64 + self.num_faces() as i64
    }
}
