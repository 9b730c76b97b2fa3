//! Wing templates: control meshes, boundary and crease tags, marker correspondences, cages
//! from marker clicks.

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Boundary interpolation of the subdivision surface (OpenSubdiv's names).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "kebab-case")]
pub enum BoundaryDto {
    /// Boundary edges sharp, valence-2 boundary vertices corners (the default).
    #[default]
    EdgeAndCorner,
    /// Boundary edges sharp, corners smoothed.
    EdgeOnly,
}

/// Boundary edges by role, as vertex-index pairs.
#[derive(Debug, Clone, Default, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct EdgeTagsDto {
    #[serde(default)]
    pub leading: Vec<[usize; 2]>,
    #[serde(default)]
    pub trailing: Vec<[usize; 2]>,
    #[serde(default)]
    pub root: Vec<[usize; 2]>,
    #[serde(default)]
    pub tip: Vec<[usize; 2]>,
}

/// A marker and the control vertex whose limit point it is.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TemplateMarkerDto {
    /// The DLTdv point name (`pt1_cam1_X` → `pt1`).
    pub name: String,
    pub vertex: usize,
}

/// A wing template in its JSON form (docs/method.md, "Templates"): a control mesh in the
/// wing's plane (x root → tip, y leading → trailing edge, z = 0, mm), faces wound so +z is
/// dorsal, tagged boundary edges, and the marker ↔ control-vertex correspondence.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TemplateDoc {
    /// The wing, e.g. `hindwing-left`; unique within the trial.
    #[schema(min_length = 1, max_length = 100)]
    pub name: String,
    /// Always `mm`.
    pub units: String,
    #[serde(default)]
    pub boundary: BoundaryDto,
    /// Control vertices, mm.
    pub vertices: Vec<[f64; 3]>,
    /// Faces as vertex indices (quads; triangles and n-gons allowed).
    pub faces: Vec<Vec<usize>>,
    pub edge_tags: EdgeTagsDto,
    pub markers: Vec<TemplateMarkerDto>,
    pub root_marker: String,
    pub tip_marker: String,
    /// The wing in the world is the mirror image of this template (its dorsal side is −z):
    /// a right wing drawn in the left wing's frame. Its surfaces are flipped before they are
    /// measured, exported or displaced, so that signs stay dorsal-positive. Default false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mirrored: bool,
}

/// A stored wing template.
#[derive(Debug, Serialize, ToSchema)]
pub struct WingTemplateDto {
    pub id: i64,
    pub trial_id: i64,
    pub name: String,
    pub template: TemplateDoc,
    pub version: i64,
    pub created_at: String,
    pub updated_at: String,
}

/// A new template, or a template's new content. Give exactly one of `template` (the JSON
/// form of docs/method.md, "Templates"), `obj` with `tags` (a control mesh as OBJ text, and
/// the rest as JSON), or `from_markers` (marker clicks on a top-down image: Nodus builds a
/// cage whose limit points pass through them, the paper's way).
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TemplatePut {
    pub template: Option<TemplateDoc>,
    /// OBJ text: `v x y z` (mm, wing plane) and `f` lines; OpenSubdiv `t` tags allowed.
    pub obj: Option<String>,
    /// With `obj`: name, boundary, edge tags, markers, root and tip marker.
    pub tags: Option<TemplateTagsDoc>,
    pub from_markers: Option<FromMarkers>,
}

/// The parts of a template an OBJ upload does not hold.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TemplateTagsDoc {
    #[schema(min_length = 1, max_length = 100)]
    pub name: String,
    pub units: Option<String>,
    pub boundary: Option<BoundaryDto>,
    pub edge_tags: EdgeTagsDto,
    pub markers: Vec<TemplateMarkerDto>,
    pub root_marker: String,
    pub tip_marker: String,
    /// The wing in the world is the mirror image of this template (its dorsal side is −z):
    /// a right wing drawn in the left wing's frame. Its surfaces are flipped before they are
    /// measured, exported or displaced, so that signs stay dorsal-positive. Default false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mirrored: bool,
}

/// A marker clicked on a top-down image, in the wing frame (x root → tip, y leading →
/// trailing edge, mm).
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct MarkerClick {
    pub name: String,
    pub xy_mm: [f64; 2],
}

/// A template to build from marker clicks.
#[derive(Debug, Clone, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct FromMarkers {
    #[schema(min_length = 1, max_length = 100)]
    pub name: String,
    #[schema(min_items = 3)]
    pub markers: Vec<MarkerClick>,
    pub root_marker: String,
    pub tip_marker: String,
    /// The wing's outline (mm), where it reaches beyond the markers; extra cage vertices are
    /// added only where needed to follow it.
    pub outline: Option<Vec<[f64; 2]>>,
    #[serde(default)]
    pub boundary: BoundaryDto,
    /// The wing in the world is the mirror image of this template (its dorsal side is −z):
    /// a right wing drawn in the left wing's frame. Its surfaces are flipped before they are
    /// measured, exported or displaced, so that signs stay dorsal-positive. Default false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mirrored: bool,
}
