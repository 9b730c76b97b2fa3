//! Why a control mesh, its tags or an evaluation request was rejected, naming the offending
//! element so that a caller (the HTTP layer answers 422) can point at it.

/// A topology, tag or evaluation error. Vertex and face numbers are 0-based indices into the
/// caller's lists; an edge is named by its two end vertices.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TopologyError {
    /// The mesh has no faces, so there is no surface.
    #[error("the mesh has no faces")]
    NoFaces,
    /// A face with fewer than three corners.
    #[error("face {face} has {len} vertices; a face needs at least 3")]
    DegenerateFace { face: usize, len: usize },
    /// A face that visits the same vertex twice (a zero-length or folded edge).
    #[error("face {face} uses vertex {vertex} more than once")]
    RepeatedVertex { face: usize, vertex: usize },
    /// A face refers to a vertex that does not exist.
    #[error("face {face} refers to vertex {vertex}, but the mesh has {num_vertices} vertices")]
    VertexOutOfRange {
        face: usize,
        vertex: usize,
        num_vertices: usize,
    },
    /// An edge shared by more than two faces.
    #[error("edge ({v0}, {v1}) is shared by faces {faces:?}; an edge may bound at most 2 faces")]
    NonManifoldEdge {
        v0: usize,
        v1: usize,
        faces: Vec<usize>,
    },
    /// Two faces traverse their shared edge in the same direction, so one of them is wound
    /// the other way round.
    #[error(
        "faces {face0} and {face1} both traverse edge ({v0}, {v1}) from {v0} to {v1}: inconsistent winding"
    )]
    InconsistentWinding {
        v0: usize,
        v1: usize,
        face0: usize,
        face1: usize,
    },
    /// A vertex whose incident faces do not form one fan (e.g. two cones touching at a tip,
    /// or a boundary vertex with more than two boundary edges).
    #[error("vertex {vertex} is non-manifold: its incident faces do not form a single fan")]
    NonManifoldVertex { vertex: usize },
    /// A crease tag names two vertices that share no edge.
    #[error("crease ({v0}, {v1}) is not an edge of the mesh")]
    UnknownCreaseEdge { v0: usize, v1: usize },
    /// A corner tag names a vertex that does not exist.
    #[error("corner tag on vertex {vertex}, but the mesh has {num_vertices} vertices")]
    CornerOutOfRange { vertex: usize, num_vertices: usize },
    /// A sharpness that is negative or not a number.
    #[error("sharpness {value} on {element} must be a finite or infinite value >= 0")]
    BadSharpness { element: String, value: f64 },
    /// Limit masks read the vertex diagonally opposite in each incident quad, so they need
    /// quads; refine at least once first.
    #[error(
        "face {face} at level {level} has {len} vertices; limit masks and tessellation need quads (refine at least one level)"
    )]
    NotAQuad {
        level: usize,
        face: usize,
        len: usize,
    },
    /// A level beyond the refiner's maximum.
    #[error("level {level} was requested but the refiner stops at level {max_level}")]
    LevelOutOfRange { level: usize, max_level: usize },
}
