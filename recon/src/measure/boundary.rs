//! Leading / trailing / root / tip tags on the boundary edges of a tessellation, carried from
//! the template's control-mesh edge tags (docs/method.md, "Twist and camber").
//!
//! # Model
//! A tessellation at level k keeps control vertex v as vertex v (see `subdiv`'s numbering),
//! and a boundary is a cubic B-spline of its boundary control vertices, so the tessellated
//! boundary passes through every boundary control vertex in the same cyclic order as the
//! control boundary. Walking a tessellated boundary loop, the run of boundary edges between
//! two consecutive control vertices a and b (indices below the control-vertex count) is the
//! refinement of the control boundary edge {a, b} and lies on its limit curve; every edge of
//! that run takes {a, b}'s tag. This uses topology only: no coordinates, no tolerances, and it
//! works at any level (at level 0 each run is the single control edge).
//!
//! A caller with another mesh (a test, an imported surface) can instead give the tags of the
//! mesh's own boundary edges with [`BoundaryTags::from_edges`].

use std::collections::{HashMap, HashSet};

use crate::template::EdgeTags;

/// The role of a boundary edge.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    Leading,
    Trailing,
    Root,
    Tip,
}

impl Side {
    /// `leading`, `trailing`, `root` or `tip`.
    pub fn as_str(self) -> &'static str {
        match self {
            Side::Leading => "leading",
            Side::Trailing => "trailing",
            Side::Root => "root",
            Side::Tip => "tip",
        }
    }
}

/// Tags of a mesh's boundary edges, keyed by the unordered vertex pair.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BoundaryTags {
    edges: HashMap<(usize, usize), Side>,
}

/// Why the tags could not be carried to a tessellation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BoundaryError {
    /// Two boundary edges leave the same vertex in winding order: the boundary is pinched
    /// (non-manifold), so loops are ambiguous.
    #[error("boundary vertex {vertex} starts two boundary edges")]
    PinchedBoundary { vertex: usize },
    /// A control edge carries two different tags.
    #[error("control edge {edge:?} is tagged both {first:?} and {second:?}")]
    ConflictingTags {
        edge: [usize; 2],
        first: Side,
        second: Side,
    },
}

fn key(a: usize, b: usize) -> (usize, usize) {
    (a.min(b), a.max(b))
}

impl BoundaryTags {
    /// Tags given directly for the mesh's own edges (vertex pairs, either order).
    pub fn from_edges(edges: impl IntoIterator<Item = ([usize; 2], Side)>) -> Self {
        Self {
            edges: edges
                .into_iter()
                .map(|([a, b], s)| (key(a, b), s))
                .collect(),
        }
    }

    /// The control mesh's `tags` carried onto the boundary of a tessellation with faces
    /// `faces` whose first `control_vertex_count` vertices are the control vertices (module
    /// docs). Boundary runs between control vertices whose control edge is untagged stay
    /// untagged.
    ///
    /// # Errors
    /// [`BoundaryError::PinchedBoundary`] for a non-manifold boundary;
    /// [`BoundaryError::ConflictingTags`] if a control edge has two roles.
    pub fn carry<F: AsRef<[usize]>>(
        faces: &[F],
        control_vertex_count: usize,
        tags: &EdgeTags,
    ) -> Result<Self, BoundaryError> {
        let mut control: HashMap<(usize, usize), Side> = HashMap::new();
        for (list, side) in [
            (&tags.leading, Side::Leading),
            (&tags.trailing, Side::Trailing),
            (&tags.root, Side::Root),
            (&tags.tip, Side::Tip),
        ] {
            for &[a, b] in list {
                if let Some(&first) = control.get(&key(a, b))
                    && first != side
                {
                    return Err(BoundaryError::ConflictingTags {
                        edge: [a, b],
                        first,
                        second: side,
                    });
                }
                control.insert(key(a, b), side);
            }
        }

        // Directed edges in winding order; an edge used once is a boundary edge.
        let mut uses: HashMap<(usize, usize), (usize, usize, usize)> = HashMap::new();
        for f in faces {
            let f = f.as_ref();
            for i in 0..f.len() {
                let (a, b) = (f[i], f[(i + 1) % f.len()]);
                uses.entry(key(a, b)).or_insert((a, b, 0)).2 += 1;
            }
        }
        let mut next: HashMap<usize, usize> = HashMap::new();
        for &(a, b, count) in uses.values() {
            if count == 1 && next.insert(a, b).is_some() {
                return Err(BoundaryError::PinchedBoundary { vertex: a });
            }
        }

        let mut edges = HashMap::new();
        let mut seen: HashSet<usize> = HashSet::new();
        let mut starts: Vec<usize> = next.keys().copied().collect();
        starts.sort_unstable();
        for start in starts {
            if seen.contains(&start) {
                continue;
            }
            // The loop through `start`, as a vertex list.
            let mut ring = vec![start];
            seen.insert(start);
            let mut cur = next[&start];
            while cur != start {
                seen.insert(cur);
                ring.push(cur);
                match next.get(&cur) {
                    Some(&n) => cur = n,
                    None => break,
                }
            }
            let Some(first_control) = ring.iter().position(|&v| v < control_vertex_count) else {
                continue;
            };
            // Rotate so the loop starts at a control vertex, then cut it into runs.
            ring.rotate_left(first_control);
            ring.push(ring[0]);
            let mut run_start = 0;
            for i in 1..ring.len() {
                if ring[i] < control_vertex_count {
                    if let Some(&side) = control.get(&key(ring[run_start], ring[i])) {
                        for j in run_start..i {
                            edges.insert(key(ring[j], ring[j + 1]), side);
                        }
                    }
                    run_start = i;
                }
            }
        }
        Ok(Self { edges })
    }

    /// The tag of mesh edge {a, b}, if it is a tagged boundary edge.
    pub fn get(&self, a: usize, b: usize) -> Option<Side> {
        self.edges.get(&key(a, b)).copied()
    }

    /// The number of tagged edges.
    pub fn len(&self) -> usize {
        self.edges.len()
    }

    /// Whether no edge is tagged.
    pub fn is_empty(&self) -> bool {
        self.edges.is_empty()
    }
}
