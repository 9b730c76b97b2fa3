//! Catmull-Clark subdivision surfaces exactly as OpenSubdiv 3.x defines them ("Catmark"),
//! in f64, with every refined and limit point available as a sparse linear combination of
//! the control vertices.
//!
//! # Model
//! A control mesh (quads, triangles and n-gons, wound counter-clockwise seen from the side
//! the normal points to) is refined uniformly: every m-gon becomes m quads around a new face
//! point, every edge gets an edge point and every vertex moves. After one level every face
//! is a quad. The weights (see [`rules`] for the full table and the semi-sharp blending):
//!
//! | New point | Weights |
//! |---|---|
//! | face point of an m-gon | `(1/m) Σ vᵢ` |
//! | smooth edge point | `¼ v₀ + ¼ v₁ + ¼ F₀ + ¼ F₁` |
//! | crease or boundary edge point | `½ v₀ + ½ v₁` |
//! | smooth / dart vertex, valence n | `((n−2)/n) v + (1/n²) Σ eⱼ + (1/n²) Σ Fⱼ` |
//! | crease vertex (2 sharp edges a, b) | `¾ v + ⅛ e_a + ⅛ e_b` |
//! | corner vertex | `v` |
//!
//! Boundary edges are always infinitely sharp, so a boundary is a cubic B-spline of its
//! boundary vertices; [`BoundaryMode`] decides whether topological corners are pinned
//! (`edge-and-corner`, the default) or rounded (`edge-only`). Edges and vertices can carry
//! explicit sharpness ([`Tags`]): infinite (≥ 10) or semi-sharp (decaying by 1 per level,
//! OpenSubdiv's uniform creasing).
//!
//! Limit positions and tangents of vertices come from masks over a vertex's one-ring on a
//! quad level ([`limit`]): e.g. `(n² v + 4 Σ eᵢ + Σ dᵢ)/(n(n+5))` at a smooth vertex and
//! `⅔ v + ⅙ e_a + ⅙ e_b` on a crease or boundary. Tessellation at level k pushes every
//! level-k vertex to its limit ([`tessellate`]).
//!
//! # Linear in the control points
//! Each refinement step is a fixed sparse matrix and a limit mask is one more row, so
//! [`Refiner`] keeps [`StencilTable`]s from the control vertices to every level and
//! [`Refiner::limit_stencils`] / [`Refiner::control_limit_stencils`] give limit points,
//! tangents and normals' tangents the same way. A marker that is the limit point of control
//! vertex v is row v of `control_limit_stencils().position`: a sparse design-matrix row
//! (≤ 9 non-zeros on a regular quad cage) for a least-squares fit, computed once per template.
//!
//! # Numbering
//! Refined levels list vertex children first (so control vertex v is vertex v at every
//! level), then face points, then edge points, with OpenSubdiv's face, edge and ring orders
//! ([`refine`], [`topology`]), so results can be compared with `Far::TopologyRefiner` 1:1.
//!
//! # Units
//! Whatever the control points are in (mm for wing templates); weights are dimensionless.
//!
//! # Not implemented
//! Chaikin creasing, `VTX_BOUNDARY_NONE` holes, `TRI_SUB_SMOOTH` triangle weights,
//! face-varying data, non-manifold meshes (rejected by validation), and evaluation at
//! arbitrary (face, u, v) parameters.
//!
//! Hand-written because no maintained crate does this in f64 with OpenSubdiv's rules:
//! `subdiv-kernels` is new and uses f32 weights, `opensubdiv-petite` wraps the C++ library
//! (f32, cmake + libclang to build) and serves here as a reference only.
//!
//! # References
//! - Catmull & Clark (1978), *Recursively generated B-spline surfaces on arbitrary
//!   topological meshes*, Computer-Aided Design 10(6):350–355.
//! - Halstead, Kass & DeRose (1993), *Efficient, fair interpolation using Catmull-Clark
//!   surfaces*, SIGGRAPH 93: limit position and tangent masks.
//! - Biermann, Levin & Zorin (2000), *Piecewise smooth subdivision surfaces with normal
//!   control*, SIGGRAPH 2000: crease and boundary tangents.
//! - DeRose, Kass & Truong (1998), *Subdivision surfaces in character animation*,
//!   SIGGRAPH 98: semi-sharp creases.
//! - OpenSubdiv 3.x documentation, "Subdivision Surfaces" (boundary interpolation, creases)
//!   and source `sdc/catmarkScheme.h`, `sdc/scheme.h`, `sdc/crease.cpp`,
//!   `far/primvarRefiner.h`, `far/topologyRefinerFactory.cpp`, `vtr/quadRefinement.cpp`.

pub mod error;
pub mod level;
pub mod limit;
pub mod obj;
pub mod refine;
pub mod rules;
pub mod stencil;
pub mod tags;
pub mod tessellate;
pub mod topology;

pub use error::TopologyError;
pub use level::Level;
pub use limit::{LimitStencils, limit_masks, subdominant_eigenvalue};
pub use obj::{ObjError, ObjMesh, parse_obj, write_obj};
pub use refine::Refiner;
pub use rules::Rule;
pub use stencil::{Stencil, StencilTable};
pub use tags::{BoundaryMode, Corner, Crease, SHARPNESS_INFINITE, Tags, UnknownBoundaryMode};
pub use tessellate::{Tessellation, Tessellator, tessellate};
pub use topology::Topology;

#[cfg(test)]
mod tests;
