//! Wing templates: the control mesh a wing's surface is fitted from (docs/method.md,
//! "Templates"), in the JSON interchange form of docs/method.md, "File formats".
//!
//! # Frame and units
//! The template lies in the wing's own plane, in mm: x from root toward tip, y from the leading
//! edge toward the trailing edge, z = 0. Faces are wound counter-clockwise seen from +z, so
//! +z is the dorsal side (x × y = z). Boundary edges carry one of the tags `leading`,
//! `trailing`, `root`, `tip`. Each marker names the control vertex whose Catmull–Clark **limit
//! point** is that marker; marker names are the point names of the DLTdv point files
//! (`pt1_cam1_X` → `pt1`).
//!
//! # Three ways to make one
//! - [`Template::from_markers`]: marker positions clicked on a top-down image (the paper's
//!   way). A cage is meshed over the markers (and outline points where the markers do not
//!   reach the outline), then solved so that every vertex's limit point is its clicked point.
//! - [`Template::from_obj`]: an uploaded OBJ control mesh plus JSON tags ([`TemplateTags`]).
//! - [`Template::from_columns`]: span-wise columns of cage vertices, leading → trailing edge
//!   (the synthetic generator's planforms). Consecutive columns are zipped into quads row by
//!   row; where one column has more vertices than the next the rest is closed with a fan of
//!   triangles; a column of one vertex (a pointed root or apex) becomes a fan. Its vertices
//!   sit *at* the given points; [`Template::into_interpolating`] then moves them so that the
//!   limit points are there instead.
//!
//! # The interpolating solve
//! With `A` the N × N matrix of control-vertex limit stencils (row v: the limit point of
//! vertex v as a combination of the control vertices, OpenSubdiv's rules, exact; see
//! [`crate::subdiv::Refiner::control_limit_stencils`]) and `Q` the N × 3 wanted limit points
//! (markers, and outline points for the extra vertices), the cage `P` solves
//!
//! ```text
//! A P = Q        (x and y columns; z stays 0)
//! ```
//!
//! Every vertex, marker or extra, interpolates its point, so the system is square: the extra
//! vertices are neither free nor regularised, they pin the limit surface to the outline where
//! the markers do not reach it. On a regular quad cage with `edge-and-corner`, A is the
//! cubic-B-spline collocation matrix `T_u ⊗ T_v` (interior rows (1/6, 4/6, 1/6), boundary
//! vertices ⅔ v + ⅙ + ⅙ along the edge, corners 1), diagonally dominant and well
//! conditioned: 2-norm condition numbers 4.5 (4 × 4) to 8.5 (10 × 10) (docs/method.md,
//! "Templates"). Irregular vertices and triangles (which take one refinement level first) change
//! the weights, not the picture. The solve is a dense LU (N ≲ 100); the condition number is
//! computed from the singular values and the template is refused above [`MAX_CONDITION`].
//! Rounding then leaves limit-point errors of about cond · 1e-16 · |Q| (≈ 1e-13 mm on a 35 mm
//! wing).
//!
//! # Validation
//! [`Template::validate`] builds the subdivision topology (non-manifold edges and vertices,
//! adjacent faces traversing an edge the same way, repeated or out-of-range face vertices are
//! [`TemplateError::Mesh`] with the subdivision error naming the element), then checks the
//! template's own rules, each error naming the offending marker, face or edge.
//!
//! # References
//! - Koehler et al. (2012), J. Exp. Biol. 215:3018, "Template" section: templates aligned to
//!   the markers of a top-down image.
//! - Halstead, Kass & DeRose (1993), *Efficient, fair interpolation using Catmull-Clark
//!   surfaces*, SIGGRAPH 93: interpolating limit positions by solving with the limit masks.
//! - DeRose, Kass & Truong (1998), *Subdivision surfaces in character animation* (boundary
//!   and crease rules used by OpenSubdiv).

mod cage;

use std::collections::{BTreeMap, BTreeSet};

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

pub use crate::subdiv::BoundaryMode;
use crate::subdiv::{Level, LimitStencils, ObjError, Refiner, Tags, TopologyError, parse_obj};

/// Largest 2-norm condition number of the limit-stencil matrix accepted by
/// [`Template::into_interpolating`]. Well-shaped cages are below 10; at 1e6 rounding still
/// leaves limit points within ≈ 1e-8 mm of a 35 mm wing's markers, so beyond it the cage is
/// refused as nearly singular rather than returned with large, wild control vertices.
pub const MAX_CONDITION: f64 = 1e6;

/// Two clicked markers closer than this (mm) are taken for one point clicked twice.
pub const COINCIDENT_MM: f64 = 1e-6;

/// A face whose area in the wing plane is at most this fraction of the squared diagonal of
/// the template's bounding box is degenerate (far below any real cage face, far above
/// rounding on coordinates of a few tens of mm).
pub const ZERO_AREA_FRACTION: f64 = 1e-12;

/// An outline point becomes an extra cage vertex only if it lies farther than this fraction
/// of the marker spacing h outside the markers' convex hull …
pub const OUTLINE_OFFSET_FRACTION: f64 = 0.25;

/// … and at least this fraction of h from every marker and extra vertex kept before it.
pub const OUTLINE_SPACING_FRACTION: f64 = 1.0;

/// Boundary edges by role, each as a pair of vertex indices in face order.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct EdgeTags {
    pub leading: Vec<[usize; 2]>,
    pub trailing: Vec<[usize; 2]>,
    pub root: Vec<[usize; 2]>,
    pub tip: Vec<[usize; 2]>,
}

impl EdgeTags {
    /// The four tag lists with their names, in the order leading, trailing, root, tip.
    pub fn by_name(&self) -> [(&'static str, &Vec<[usize; 2]>); 4] {
        [
            ("leading", &self.leading),
            ("trailing", &self.trailing),
            ("root", &self.root),
            ("tip", &self.tip),
        ]
    }
}

/// A named marker and the control vertex whose limit point it is.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TemplateMarker {
    pub name: String,
    pub vertex: usize,
}

/// A wing template (the JSON form of docs/method.md, "File formats"; field order is the file's).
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
    /// Whether the wing in the world is the **mirror image** of this template, i.e. its dorsal
    /// side is −z. The template frame (x root → tip, y leading → trailing, faces
    /// counter-clockwise from +z) is right-handed with +z dorsal for a left wing, but for a
    /// right wing drawn in the same frame x × y points ventral: the fit only rotates, so that
    /// template's +z ends up on the ventral side. A mirrored template's tessellations are
    /// flipped ([`crate::subdiv::Tessellation::flipped`]) before they are measured, exported
    /// or displaced, so that Ω's normal, twist and camber signs, mesh normals and corrugation
    /// heights are dorsal-positive on both sides. The synthetic generator marks its right
    /// wings mirrored. Absent in JSON = `false`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mirrored: bool,
}

impl Template {
    /// +1 when the template's +z is dorsal in the world, −1 when it is [`Template::mirrored`].
    pub fn dorsal_sign(&self) -> f64 {
        if self.mirrored { -1.0 } else { 1.0 }
    }

    /// This template marked [`Template::mirrored`] (builder form).
    pub fn with_mirrored(mut self, mirrored: bool) -> Self {
        self.mirrored = mirrored;
        self
    }
}

/// The JSON that accompanies an uploaded OBJ control mesh ([`Template::from_obj`]): the
/// template JSON form without `vertices` and `faces` (other keys are ignored).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TemplateTags {
    pub name: String,
    /// `"mm"` if given; the only unit accepted.
    #[serde(default)]
    pub units: Option<String>,
    /// Overrides (and must agree with) an OBJ `t interpolateboundary` tag.
    #[serde(default)]
    pub boundary: Option<BoundaryMode>,
    pub edge_tags: EdgeTags,
    pub markers: Vec<TemplateMarker>,
    pub root_marker: String,
    pub tip_marker: String,
    /// See [`Template::mirrored`].
    #[serde(default)]
    pub mirrored: bool,
}

/// Why a template is not usable. Every variant names the offending element (vertex, face and
/// edge numbers are 0-based indices into the template's lists; an edge is its two vertices),
/// so the server can answer `422 Unprocessable Entity` pointing at it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TemplateError {
    #[error("units must be \"mm\", got {got:?}")]
    Units { got: String },
    /// A coordinate is NaN or infinite.
    #[error("{what} has a coordinate that is not finite")]
    NotFinite { what: String },
    /// The control mesh is not a valid subdivision cage: no faces, a face with < 3 corners or
    /// a repeated or out-of-range vertex, a non-manifold edge or vertex, or two adjacent faces
    /// traversing their shared edge the same way (inconsistent winding).
    #[error("control mesh: {0}")]
    Mesh(#[from] TopologyError),
    /// A marker names a vertex that does not exist.
    #[error("marker {name:?} refers to vertex {vertex}, but there are only {count} vertices")]
    MarkerVertexOutOfRange {
        name: String,
        vertex: usize,
        count: usize,
    },
    #[error("marker name {name:?} is used twice")]
    DuplicateMarker { name: String },
    /// Two markers name the same control vertex (one limit point cannot be two markers).
    #[error("markers {first:?} and {second:?} both name vertex {vertex}")]
    SharedVertex {
        vertex: usize,
        first: String,
        second: String,
    },
    #[error("{role} marker {name:?} is not among the markers")]
    UnknownMarker { role: &'static str, name: String },
    /// A face with (near-)zero area in the wing plane.
    #[error("face {face} has zero area in the wing plane ({area_mm2} mm²)")]
    ZeroArea { face: usize, area_mm2: f64 },
    /// A face wound clockwise seen from +z: its normal points ventral.
    #[error(
        "face {face} is wound clockwise seen from +z (signed area {area_mm2} mm²); +z must be dorsal"
    )]
    NotDorsal { face: usize, area_mm2: f64 },
    #[error("edge {edge:?} tagged {tag} is not a boundary edge of the mesh")]
    NotBoundary { tag: &'static str, edge: [usize; 2] },
    #[error("boundary edge {edge:?} is tagged both {first} and {second}")]
    TaggedTwice {
        edge: [usize; 2],
        first: &'static str,
        second: &'static str,
    },
    #[error("boundary edge {edge:?} has no tag (leading, trailing, root or tip)")]
    UntaggedBoundary { edge: [usize; 2] },
    #[error("column {column} is empty")]
    EmptyColumn { column: usize },
    #[error("a template needs at least two columns, got {got}")]
    TooFewColumns { got: usize },
    #[error("a template needs at least 3 markers, got {got}")]
    TooFewMarkers { got: usize },
    #[error("markers {first:?} and {second:?} are closer than {COINCIDENT_MM} mm")]
    CoincidentMarkers { first: String, second: String },
    /// The markers (and outline points) do not span an area: all on one line.
    #[error("the markers are collinear; they span no wing surface")]
    Collinear,
    /// A cage point no face uses after meshing (it lies on a boundary sliver that was peeled).
    #[error("cage point {vertex} ({name}) ended up in no face")]
    UnusedPoint { vertex: usize, name: String },
    /// The limit-stencil matrix is (nearly) singular, so no cage has the wanted limit points.
    #[error("the limit-point system has condition number {cond:e} (> {MAX_CONDITION:e})")]
    IllConditioned { cond: f64 },
    #[error("OBJ: {0}")]
    Obj(#[from] ObjError),
    /// Templates carry no creases or corners besides the boundary.
    #[error("OBJ has {creases} crease and {corners} corner tags; templates support neither")]
    UnsupportedObjTags { creases: usize, corners: usize },
    #[error("OBJ says boundary {obj}, tags JSON says {json}")]
    BoundaryConflict {
        obj: BoundaryMode,
        json: BoundaryMode,
    },
    #[error("tags JSON: {message}")]
    TagsJson { message: String },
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
    /// The vertices are placed at the given points; the limit points then lie slightly inside
    /// the cage, so follow with [`Template::into_interpolating`] to put them there instead.
    ///
    /// # Errors
    /// Fewer than two columns, an empty column, and any [`Template::validate`] error
    /// (duplicate or unknown marker names, degenerate faces, …).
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
            mirrored: false,
        };
        t.validate()?;
        Ok(t)
    }

    /// Builds a template from marker positions clicked on a top-down image (the paper's way),
    /// so that the limit point of each marker's control vertex **is** the clicked position.
    ///
    /// `markers` are (name, [x, y]) in the wing frame (mm, x root → tip, y leading →
    /// trailing), already scaled from the image. Construction:
    /// 1. Cage points: the markers, in the given order (vertex i = marker i), then extra points
    ///    from `outline` (a closed polygon of the wing's edge, wing frame, mm), in outline
    ///    order, only where the outline needs them: an outline point is kept when it lies more
    ///    than [`OUTLINE_OFFSET_FRACTION`]·h outside the markers' convex hull and at least
    ///    [`OUTLINE_SPACING_FRACTION`]·h from every point kept so far, h being the median
    ///    nearest-neighbour distance of the markers.
    /// 2. Delaunay triangulation of the points; boundary slivers (angle opposite the boundary
    ///    edge > 150°, as along an almost straight run of edge markers) are peeled off; then
    ///    pairs of triangles are merged into quads, best-shaped first (every corner within 60°
    ///    of a right angle). Triangles remain only where no such pairing exists. Faces are
    ///    counter-clockwise seen from +z (dorsal).
    /// 3. Boundary edges are tagged by their outward normal n in the frame scaled to the
    ///    bounding box (x / width, y / height): `leading` where n points mostly to −y,
    ///    `trailing` to +y, `root` to −x, `tip` to +x.
    /// 4. [`Template::into_interpolating`]: the cage is solved so that every vertex's limit
    ///    point is its point (markers and outline points alike).
    ///
    /// # Units
    /// mm in, mm out.
    ///
    /// # Errors
    /// [`TemplateError::TooFewMarkers`], [`TemplateError::NotFinite`],
    /// [`TemplateError::DuplicateMarker`], [`TemplateError::UnknownMarker`] (root or tip not
    /// among the markers), [`TemplateError::CoincidentMarkers`], [`TemplateError::Collinear`],
    /// [`TemplateError::UnusedPoint`], [`TemplateError::IllConditioned`], and any
    /// [`Template::validate`] error of the solved cage (e.g. a face folded by the solve).
    pub fn from_markers(
        name: &str,
        markers: &[(String, [f64; 2])],
        root_marker: &str,
        tip_marker: &str,
        outline: Option<&[[f64; 2]]>,
        boundary: BoundaryMode,
    ) -> Result<Self, TemplateError> {
        if markers.len() < 3 {
            return Err(TemplateError::TooFewMarkers { got: markers.len() });
        }
        let mut names = BTreeSet::new();
        for (n, p) in markers {
            if !p.iter().all(|c| c.is_finite()) {
                return Err(TemplateError::NotFinite {
                    what: format!("marker {n}"),
                });
            }
            if !names.insert(n.as_str()) {
                return Err(TemplateError::DuplicateMarker { name: n.clone() });
            }
        }
        for (role, n) in [("root", root_marker), ("tip", tip_marker)] {
            if !names.contains(n) {
                return Err(TemplateError::UnknownMarker {
                    role,
                    name: n.to_owned(),
                });
            }
        }
        let mut points: Vec<[f64; 2]> = markers.iter().map(|m| m.1).collect();
        let mut nearest = vec![f64::INFINITY; points.len()];
        for i in 0..points.len() {
            for j in i + 1..points.len() {
                let d = cage::dist(points[i], points[j]);
                if d < COINCIDENT_MM {
                    return Err(TemplateError::CoincidentMarkers {
                        first: markers[i].0.clone(),
                        second: markers[j].0.clone(),
                    });
                }
                nearest[i] = nearest[i].min(d);
                nearest[j] = nearest[j].min(d);
            }
        }
        nearest.sort_by(f64::total_cmp);
        let h = nearest[nearest.len() / 2];
        if let Some(outline) = outline {
            let hull = cage::convex_hull(&points);
            for (k, &p) in outline.iter().enumerate() {
                if !p.iter().all(|c| c.is_finite()) {
                    return Err(TemplateError::NotFinite {
                        what: format!("outline point {k}"),
                    });
                }
                let far_out = cage::distance_outside(&hull, p) > OUTLINE_OFFSET_FRACTION * h;
                if far_out
                    && points
                        .iter()
                        .all(|&q| cage::dist(p, q) >= OUTLINE_SPACING_FRACTION * h)
                {
                    points.push(p);
                }
            }
        }
        let mut tris = cage::delaunay(&points);
        if tris.is_empty() {
            return Err(TemplateError::Collinear);
        }
        cage::peel_slivers(&points, &mut tris);
        let faces = cage::merge_quads(&points, &tris);
        let mut used = vec![false; points.len()];
        for f in &faces {
            for &v in f {
                used[v] = true;
            }
        }
        if let Some(v) = used.iter().position(|u| !u) {
            let name = markers
                .get(v)
                .map_or_else(|| "an outline point".to_owned(), |m| m.0.clone());
            return Err(TemplateError::UnusedPoint { vertex: v, name });
        }
        let edge_tags = tag_by_direction(&points, &faces);
        let template = Template {
            name: name.to_owned(),
            units: "mm".to_owned(),
            boundary,
            vertices: points.iter().map(|p| [p[0], p[1], 0.0]).collect(),
            faces,
            edge_tags,
            markers: markers
                .iter()
                .enumerate()
                .map(|(i, m)| TemplateMarker {
                    name: m.0.clone(),
                    vertex: i,
                })
                .collect(),
            root_marker: root_marker.to_owned(),
            tip_marker: tip_marker.to_owned(),
            mirrored: false,
        };
        template.validate()?;
        template.into_interpolating()
    }

    /// A template from an uploaded OBJ control mesh (vertex order kept: vertex i is the i-th
    /// `v` line) and its JSON tags ([`TemplateTags`]: name, boundary, edge_tags, markers,
    /// root_marker, tip_marker). The OBJ's vertices are the control vertices as they are; no
    /// interpolating solve is made (call [`Template::into_interpolating`] if the OBJ holds the
    /// wanted limit points instead).
    ///
    /// The boundary mode is the JSON's, else the OBJ's `t interpolateboundary`, else
    /// `edge-and-corner`.
    ///
    /// # Errors
    /// [`TemplateError::Obj`] for malformed OBJ text, [`TemplateError::TagsJson`] for malformed
    /// JSON, [`TemplateError::UnsupportedObjTags`] for crease or corner tags,
    /// [`TemplateError::BoundaryConflict`] when OBJ and JSON name different boundary modes,
    /// and every [`Template::validate`] error.
    pub fn from_obj(obj_text: &str, tags_json: &str) -> Result<Self, TemplateError> {
        let mesh = parse_obj(obj_text)?;
        let tags: TemplateTags =
            serde_json::from_str(tags_json).map_err(|e| TemplateError::TagsJson {
                message: e.to_string(),
            })?;
        if !mesh.tags.creases.is_empty() || !mesh.tags.corners.is_empty() {
            return Err(TemplateError::UnsupportedObjTags {
                creases: mesh.tags.creases.len(),
                corners: mesh.tags.corners.len(),
            });
        }
        let boundary = match (mesh.boundary_tagged, tags.boundary) {
            (true, Some(json)) if json != mesh.tags.boundary => {
                return Err(TemplateError::BoundaryConflict {
                    obj: mesh.tags.boundary,
                    json,
                });
            }
            (_, Some(json)) => json,
            (true, None) => mesh.tags.boundary,
            (false, None) => BoundaryMode::default(),
        };
        let t = Template {
            name: tags.name,
            units: tags.units.unwrap_or_else(|| "mm".to_owned()),
            boundary,
            vertices: mesh.positions,
            faces: mesh.faces,
            edge_tags: tags.edge_tags,
            markers: tags.markers,
            root_marker: tags.root_marker,
            tip_marker: tags.tip_marker,
            mirrored: tags.mirrored,
        };
        t.validate()?;
        Ok(t)
    }

    /// Moves the control vertices so that the limit point of every vertex lies where the
    /// vertex is now: solves `A P = Q` with Q the current vertices (module docs, "The
    /// interpolating solve"). Topology, tags and markers are kept; z stays as given (0).
    ///
    /// # Units
    /// mm.
    ///
    /// # Errors
    /// Any [`Template::validate`] error before or after the solve (after: a face the solve
    /// folded over is [`TemplateError::NotDorsal`]), and [`TemplateError::IllConditioned`]
    /// when the condition number of A exceeds [`MAX_CONDITION`].
    pub fn into_interpolating(mut self) -> Result<Self, TemplateError> {
        self.validate()?;
        let a = self
            .refiner()?
            .control_limit_stencils()?
            .position
            .to_dense();
        let singular = a.singular_values();
        let (smax, smin) = (singular.max(), singular.min());
        let cond = if smin > 0.0 {
            smax / smin
        } else {
            f64::INFINITY
        };
        // Written so that a NaN condition number is refused too.
        if cond.is_nan() || cond > MAX_CONDITION {
            return Err(TemplateError::IllConditioned { cond });
        }
        let n = self.vertices.len();
        let q = DMatrix::from_fn(n, 3, |i, d| self.vertices[i][d]);
        let p = a
            .lu()
            .solve(&q)
            .ok_or(TemplateError::IllConditioned { cond })?;
        for (i, v) in self.vertices.iter_mut().enumerate() {
            *v = [p[(i, 0)], p[(i, 1)], p[(i, 2)]];
        }
        self.validate()?;
        Ok(self)
    }

    /// The subdivision control level of the template: its faces with every boundary edge
    /// infinitely sharp and the template's boundary mode.
    ///
    /// # Errors
    /// [`TemplateError::Mesh`] if the faces are not a valid cage.
    pub fn level(&self) -> Result<Level, TemplateError> {
        Ok(Level::new(
            self.vertices.len(),
            &self.faces,
            &Tags::with_boundary(self.boundary),
        )?)
    }

    /// A refiner over the template, refined as deep as exact vertex limits need (0 levels for
    /// an all-quad cage, 1 with triangles or n-gons).
    ///
    /// # Errors
    /// As [`Template::level`].
    pub fn refiner(&self) -> Result<Refiner, TemplateError> {
        let level = self.level()?;
        let depth = level.levels_for_exact_limit();
        Ok(Refiner::new(level, depth))
    }

    /// Limit stencils of the markers, one row per entry of `self.markers` in that order, in
    /// terms of the control vertices: row j is the design-matrix row of marker j (positions)
    /// and its two limit tangents.
    ///
    /// # Errors
    /// [`TemplateError::Mesh`] for an invalid cage; markers are assumed in range (run
    /// [`Template::validate`] first), [`TemplateError::MarkerVertexOutOfRange`] otherwise.
    pub fn marker_limit_stencils(&self) -> Result<LimitStencils, TemplateError> {
        let count = self.vertices.len();
        if let Some(m) = self.markers.iter().find(|m| m.vertex >= count) {
            return Err(TemplateError::MarkerVertexOutOfRange {
                name: m.name.clone(),
                vertex: m.vertex,
                count,
            });
        }
        let rows: Vec<usize> = self.markers.iter().map(|m| m.vertex).collect();
        Ok(self.refiner()?.control_limit_stencils()?.select(&rows))
    }

    /// The limit points of the marker vertices for the template's own control vertices (mm,
    /// wing frame), in the order of `self.markers`: where the template puts each marker.
    ///
    /// # Errors
    /// As [`Template::marker_limit_stencils`].
    pub fn limit_marker_positions(&self) -> Result<Vec<[f64; 3]>, TemplateError> {
        Ok(self.marker_limit_stencils()?.positions(&self.vertices))
    }

    /// Checks everything a fitter and the metrics rely on, returning the first problem:
    /// 1. units `"mm"`, finite coordinates;
    /// 2. the subdivision topology ([`TemplateError::Mesh`]): faces of ≥ 3 distinct in-range
    ///    vertices, manifold edges and vertices, adjacent faces wound consistently;
    /// 3. markers: vertex in range, names unique, at most one marker per vertex; root and tip
    ///    markers among them;
    /// 4. every face has non-zero, positive signed area in the wing plane (counter-clockwise
    ///    seen from +z, so +z is dorsal);
    /// 5. edge tags: every tagged edge is a boundary edge, no edge carries two tags, and every
    ///    boundary edge carries one.
    ///
    /// # Errors
    /// The first problem found, as a [`TemplateError`] naming the element.
    pub fn validate(&self) -> Result<(), TemplateError> {
        if self.units != "mm" {
            return Err(TemplateError::Units {
                got: self.units.clone(),
            });
        }
        if let Some(i) = self
            .vertices
            .iter()
            .position(|v| !v.iter().all(|c| c.is_finite()))
        {
            return Err(TemplateError::NotFinite {
                what: format!("vertex {i}"),
            });
        }
        let count = self.vertices.len();
        self.level()?;
        let mut names = BTreeMap::new();
        let mut owner: BTreeMap<usize, &str> = BTreeMap::new();
        for m in &self.markers {
            if m.vertex >= count {
                return Err(TemplateError::MarkerVertexOutOfRange {
                    name: m.name.clone(),
                    vertex: m.vertex,
                    count,
                });
            }
            if names.insert(m.name.as_str(), m.vertex).is_some() {
                return Err(TemplateError::DuplicateMarker {
                    name: m.name.clone(),
                });
            }
            if let Some(first) = owner.insert(m.vertex, m.name.as_str()) {
                return Err(TemplateError::SharedVertex {
                    vertex: m.vertex,
                    first: first.to_owned(),
                    second: m.name.clone(),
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
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for v in &self.vertices {
            for d in 0..2 {
                lo[d] = lo[d].min(v[d]);
                hi[d] = hi[d].max(v[d]);
            }
        }
        let diag2 = (hi[0] - lo[0]).powi(2) + (hi[1] - lo[1]).powi(2);
        for (fi, f) in self.faces.iter().enumerate() {
            let area_mm2 = signed_area(&self.vertices, f);
            if area_mm2.abs() <= ZERO_AREA_FRACTION * diag2 {
                return Err(TemplateError::ZeroArea { face: fi, area_mm2 });
            }
            if area_mm2 < 0.0 {
                return Err(TemplateError::NotDorsal { face: fi, area_mm2 });
            }
        }
        let boundary: BTreeSet<[usize; 2]> = boundary_edges(&self.faces)
            .into_iter()
            .map(|[a, b]| [a.min(b), a.max(b)])
            .collect();
        let mut tagged: BTreeMap<[usize; 2], &'static str> = BTreeMap::new();
        for (tag, edges) in self.edge_tags.by_name() {
            for &[a, b] in edges {
                let key = [a.min(b), a.max(b)];
                if !boundary.contains(&key) {
                    return Err(TemplateError::NotBoundary { tag, edge: [a, b] });
                }
                if let Some(first) = tagged.insert(key, tag) {
                    return Err(TemplateError::TaggedTwice {
                        edge: [a, b],
                        first,
                        second: tag,
                    });
                }
            }
        }
        if let Some(&edge) = boundary.iter().find(|e| !tagged.contains_key(*e)) {
            return Err(TemplateError::UntaggedBoundary { edge });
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

/// Signed area of face `f` projected on the wing plane (shoelace formula, shifted by the
/// first corner to cut rounding), mm²: > 0 when counter-clockwise seen from +z.
fn signed_area(vertices: &[[f64; 3]], f: &[usize]) -> f64 {
    let o = vertices[f[0]];
    let mut a2 = 0.0;
    for k in 1..f.len().saturating_sub(1) {
        let p = vertices[f[k]];
        let q = vertices[f[k + 1]];
        a2 += (p[0] - o[0]) * (q[1] - o[1]) - (q[0] - o[0]) * (p[1] - o[1]);
    }
    0.5 * a2
}

/// Tags every boundary edge by its outward normal in the box-scaled frame (see
/// [`Template::from_markers`], step 3).
fn tag_by_direction(points: &[[f64; 2]], faces: &[Vec<usize>]) -> EdgeTags {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in points {
        for d in 0..2 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    let size = [
        (hi[0] - lo[0]).max(f64::MIN_POSITIVE),
        (hi[1] - lo[1]).max(f64::MIN_POSITIVE),
    ];
    let mut tags = EdgeTags::default();
    for [a, b] in boundary_edges(faces) {
        // Faces are counter-clockwise, so the outside is to the right of a → b.
        let d = [
            (points[b][0] - points[a][0]) / size[0],
            (points[b][1] - points[a][1]) / size[1],
        ];
        let n = [d[1], -d[0]];
        let list = if n[1].abs() >= n[0].abs() {
            if n[1] < 0.0 {
                &mut tags.leading
            } else {
                &mut tags.trailing
            }
        } else if n[0] < 0.0 {
            &mut tags.root
        } else {
            &mut tags.tip
        };
        list.push([a, b]);
    }
    tags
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
