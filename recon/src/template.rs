//! Wing templates: the control mesh a wing's surface is fitted from (METHOD.md, "Wing templates
//! and surfaces"), in the JSON interchange form of METHOD.md ("Template file").
//!
//! # Frame and units
//! The template lies in the wing's own plane, in mm: x from root toward tip, y from the leading
//! edge toward the trailing edge, z = 0. Faces are wound counter-clockwise seen from +z, so
//! +z is the dorsal side (x × y = z). Boundary edges carry one of the tags `leading`,
//! `trailing`, `root`, `tip`. Each marker names the control vertex whose Catmull–Clark **limit
//! point** is that marker; marker names are the point names of the DLTdv point files
//! (`pt1_cam1_X` → `pt1`).
//!
//! # Templates made from a marker grid
//! [`Template::from_columns`] builds a cage from span-wise columns of vertices, each ordered
//! from the leading to the trailing edge: consecutive columns are zipped into quads row by row,
//! and where one column has more vertices than the next the rest is closed with a fan of
//! triangles (METHOD.md allows triangles and n-gons). A column of one vertex (a pointed root
//! or apex) becomes a fan. The cage vertex of each marker is placed **at the marker** on the
//! flat wing. Its limit point then lies slightly inside the cage (Catmull–Clark smooths), so
//! the correspondence "marker = limit point of its vertex" is exact only once a fit has moved
//! the control vertices; this is the paper's way (a template from marker clicks on a top-down
//! image) and is what the fitter assumes.
//!
//! # References
//! - Koehler et al. (2012), J. Exp. Biol. 215:3018, "Template" section.
//! - DeRose, Kass & Truong (1998), *Subdivision surfaces in character animation* (boundary
//!   and crease rules used by OpenSubdiv).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// How the subdivision treats the boundary (OpenSubdiv's `VtxBoundaryInterpolation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum BoundaryMode {
    /// Boundary edges are sharp creases and valence-2 boundary vertices are corners (default).
    #[default]
    EdgeAndCorner,
    /// Boundary edges are sharp creases; corners are smoothed.
    EdgeOnly,
}

/// Boundary edges by role, each as a pair of vertex indices in face order.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct EdgeTags {
    pub leading: Vec<[usize; 2]>,
    pub trailing: Vec<[usize; 2]>,
    pub root: Vec<[usize; 2]>,
    pub tip: Vec<[usize; 2]>,
}

/// A named marker and the control vertex whose limit point it is.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TemplateMarker {
    pub name: String,
    pub vertex: usize,
}

/// A wing template (METHOD.md JSON form; field order is the file's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Template {
    pub name: String,
    /// Always `"mm"`.
    pub units: String,
    #[serde(default)]
    pub boundary: BoundaryMode,
    /// Control vertices (mm, wing frame).
    pub vertices: Vec<[f64; 3]>,
    /// Faces as vertex indices, counter-clockwise seen from the dorsal side (+z).
    pub faces: Vec<Vec<usize>>,
    pub edge_tags: EdgeTags,
    pub markers: Vec<TemplateMarker>,
    pub root_marker: String,
    pub tip_marker: String,
}

/// Why a template is not usable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TemplateError {
    #[error("units must be \"mm\", got {got:?}")]
    Units { got: String },
    #[error("face {face} has {len} vertices; at least 3 are needed")]
    FaceTooSmall { face: usize, len: usize },
    #[error("{what} refers to vertex {vertex}, but there are only {count} vertices")]
    VertexOutOfRange {
        what: String,
        vertex: usize,
        count: usize,
    },
    #[error("marker name {name:?} is used twice")]
    DuplicateMarker { name: String },
    #[error("{role} marker {name:?} is not among the markers")]
    UnknownMarker { role: &'static str, name: String },
    #[error("edge {edge:?} tagged {tag} is not a boundary edge of the mesh")]
    NotBoundary { tag: &'static str, edge: [usize; 2] },
    #[error("column {column} is empty")]
    EmptyColumn { column: usize },
    #[error("a template needs at least two columns, got {got}")]
    TooFewColumns { got: usize },
}

/// One cage vertex of a column handed to [`Template::from_columns`].
#[derive(Debug, Clone, PartialEq)]
pub struct CageVertex {
    /// (x, y) in the wing plane, mm.
    pub xy: [f64; 2],
    /// The marker placed at this vertex, if any.
    pub marker: Option<String>,
}

impl Template {
    /// Builds a template from span-wise columns (root → tip), each a list of vertices ordered
    /// leading → trailing edge (see the module docs for the construction and tagging).
    ///
    /// Boundary edges are tagged by position: an edge within the first column is `root`,
    /// within the last column `tip`; an edge between columns joining their first (leading)
    /// vertices is `leading`; an edge reaching a one-vertex first or last column from a
    /// non-leading vertex is `root` or `tip`; every other boundary edge is `trailing`.
    ///
    /// # Errors
    /// Fewer than two columns, an empty column, duplicate or unknown marker names.
    pub fn from_columns(
        name: &str,
        columns: &[Vec<CageVertex>],
        root_marker: &str,
        tip_marker: &str,
    ) -> Result<Self, TemplateError> {
        if columns.len() < 2 {
            return Err(TemplateError::TooFewColumns { got: columns.len() });
        }
        let mut vertices = Vec::new();
        let mut markers = Vec::new();
        // (column, row) of every vertex, and the first index of every column.
        let mut place = Vec::new();
        let mut start = Vec::new();
        for (ci, col) in columns.iter().enumerate() {
            if col.is_empty() {
                return Err(TemplateError::EmptyColumn { column: ci });
            }
            start.push(vertices.len());
            for (ri, v) in col.iter().enumerate() {
                if let Some(m) = &v.marker {
                    markers.push(TemplateMarker {
                        name: m.clone(),
                        vertex: vertices.len(),
                    });
                }
                place.push((ci, ri));
                vertices.push([v.xy[0], v.xy[1], 0.0]);
            }
        }
        let mut faces = Vec::new();
        for ci in 0..columns.len() - 1 {
            let (a0, m) = (start[ci], columns[ci].len());
            let (b0, n) = (start[ci + 1], columns[ci + 1].len());
            let (mut i, mut j) = (0, 0);
            while i + 1 < m || j + 1 < n {
                if i + 1 < m && j + 1 < n {
                    faces.push(vec![a0 + i, b0 + j, b0 + j + 1, a0 + i + 1]);
                    i += 1;
                    j += 1;
                } else if j + 1 < n {
                    faces.push(vec![a0 + i, b0 + j, b0 + j + 1]);
                    j += 1;
                } else {
                    faces.push(vec![a0 + i, b0 + j, a0 + i + 1]);
                    i += 1;
                }
            }
        }
        let last = columns.len() - 1;
        let mut edge_tags = EdgeTags::default();
        for e in boundary_edges(&faces) {
            let (ca, ra) = place[e[0]];
            let (cb, rb) = place[e[1]];
            let single = |c: usize| columns[c].len() == 1;
            let tag = if ca == cb && ca == 0 {
                &mut edge_tags.root
            } else if ca == cb && ca == last {
                &mut edge_tags.tip
            } else if ra == 0 && rb == 0 {
                &mut edge_tags.leading
            } else if (ca == 0 || cb == 0) && single(0) {
                &mut edge_tags.root
            } else if (ca == last || cb == last) && single(last) {
                &mut edge_tags.tip
            } else {
                &mut edge_tags.trailing
            };
            tag.push(e);
        }
        let t = Template {
            name: name.to_owned(),
            units: "mm".to_owned(),
            boundary: BoundaryMode::EdgeAndCorner,
            vertices,
            faces,
            edge_tags,
            markers,
            root_marker: root_marker.to_owned(),
            tip_marker: tip_marker.to_owned(),
        };
        t.validate()?;
        Ok(t)
    }

    /// Checks the template's internal consistency: units, face sizes, vertex indices, unique
    /// marker names, root and tip markers present, and tagged edges on the boundary.
    ///
    /// # Errors
    /// The first problem found, as a [`TemplateError`].
    pub fn validate(&self) -> Result<(), TemplateError> {
        if self.units != "mm" {
            return Err(TemplateError::Units {
                got: self.units.clone(),
            });
        }
        let count = self.vertices.len();
        let check = |what: String, v: usize| {
            if v >= count {
                Err(TemplateError::VertexOutOfRange {
                    what,
                    vertex: v,
                    count,
                })
            } else {
                Ok(())
            }
        };
        for (fi, f) in self.faces.iter().enumerate() {
            if f.len() < 3 {
                return Err(TemplateError::FaceTooSmall {
                    face: fi,
                    len: f.len(),
                });
            }
            for &v in f {
                check(format!("face {fi}"), v)?;
            }
        }
        let mut names = BTreeMap::new();
        for m in &self.markers {
            check(format!("marker {}", m.name), m.vertex)?;
            if names.insert(m.name.as_str(), m.vertex).is_some() {
                return Err(TemplateError::DuplicateMarker {
                    name: m.name.clone(),
                });
            }
        }
        for (role, name) in [("root", &self.root_marker), ("tip", &self.tip_marker)] {
            if !names.contains_key(name.as_str()) {
                return Err(TemplateError::UnknownMarker {
                    role,
                    name: name.clone(),
                });
            }
        }
        let boundary: BTreeMap<[usize; 2], ()> = boundary_edges(&self.faces)
            .into_iter()
            .map(|[a, b]| ([a.min(b), a.max(b)], ()))
            .collect();
        let tags = &self.edge_tags;
        for (tag, edges) in [
            ("leading", &tags.leading),
            ("trailing", &tags.trailing),
            ("root", &tags.root),
            ("tip", &tags.tip),
        ] {
            for &[a, b] in edges {
                if !boundary.contains_key(&[a.min(b), a.max(b)]) {
                    return Err(TemplateError::NotBoundary { tag, edge: [a, b] });
                }
            }
        }
        Ok(())
    }

    /// The vertex index of the marker called `name`.
    pub fn marker_vertex(&self, name: &str) -> Option<usize> {
        self.markers
            .iter()
            .find(|m| m.name == name)
            .map(|m| m.vertex)
    }
}

/// Edges used by exactly one face, in that face's order, sorted by their sorted index pair.
fn boundary_edges(faces: &[Vec<usize>]) -> Vec<[usize; 2]> {
    let mut uses: BTreeMap<[usize; 2], (usize, [usize; 2])> = BTreeMap::new();
    for f in faces {
        for k in 0..f.len() {
            let (a, b) = (f[k], f[(k + 1) % f.len()]);
            uses.entry([a.min(b), a.max(b)]).or_insert((0, [a, b])).0 += 1;
        }
    }
    uses.into_values()
        .filter(|(n, _)| *n == 1)
        .map(|(_, e)| e)
        .collect()
}

#[cfg(test)]
mod tests;
