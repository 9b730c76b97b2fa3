//! The mesosurface's wire types: a template's height map and venation (uploads and their
//! stored descriptions), and the queries of a reconstruction's mesosurface outputs.

use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

/// Where a height map comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum HeightKind {
    /// A 16-bit grayscale PNG over UV (u root → tip across, v leading → trailing down).
    Png,
    /// Corrugation profiles z/c against x/c at span stations, as CSV `span,x_c,z_c`.
    Profiles,
    /// The built-in Kesel-like profile (docs/method.md, "Mesosurface").
    Procedural,
}

impl HeightKind {
    pub(crate) fn as_str(self) -> &'static str {
        match self {
            Self::Png => "png",
            Self::Profiles => "profiles",
            Self::Procedural => "procedural",
        }
    }
}

/// A template's height map to store.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct HeightMapPut {
    pub kind: HeightKind,
    /// `png`: the PNG, base64.
    #[serde(default)]
    pub png_base64: Option<String>,
    /// `png`: mm per unit of sample value (e.g. 1/65535 for 1 mm over the full range).
    #[serde(default)]
    pub mm_per_unit: Option<f64>,
    /// `png`: height (mm) of sample value 0 (default 0).
    #[serde(default)]
    pub offset_mm: Option<f64>,
    /// `profiles`: the CSV text, header `span,x_c,z_c`.
    #[serde(default)]
    pub csv: Option<String>,
    /// `procedural`: parameters overriding the defaults (`veins`, `stations`,
    /// `peak_to_valley`, `aft_start`, `aft_fraction`, `fillet`).
    #[serde(default)]
    #[schema(value_type = Option<Object>)]
    pub procedural: Option<serde_json::Value>,
}

/// A template's stored height map.
#[derive(Debug, Serialize, ToSchema)]
pub struct HeightMapDto {
    pub template_id: i64,
    pub kind: HeightKind,
    /// The versioned description (`version` is its format; `kind` and its parameters).
    #[schema(value_type = Object)]
    pub description: serde_json::Value,
    /// Whether an uploaded file (PNG or CSV) is kept with it.
    pub has_file: bool,
    /// Uploads so far (1 on the first, +1 on every replacement).
    pub version: i64,
    pub updated_by: Option<i64>,
    pub updated_at: String,
}

/// A template's venation to compute and store.
#[derive(Debug, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct VenationPut {
    /// A top-down image of the wing (PNG, base64; veins darker than the membrane), root on
    /// the left and leading edge at the top, like the template.
    pub image_base64: String,
    /// Image scale (mm per px), > 0.
    pub mm_per_px: f64,
    /// Pixel (column, row) of the template's origin (x = y = 0).
    pub origin_px: [f64; 2],
    /// Ridge filter: `sato` (default) or `frangi`.
    #[serde(default)]
    pub filter: Option<RidgeFilterDto>,
    /// Ridge-filter scales (px, about vein half-widths); default 1, 2, 3.
    #[serde(default)]
    pub sigmas_px: Option<Vec<f64>>,
    /// Texture width (along u) × height (along v) in texels; default 1024 × 256.
    #[serde(default)]
    pub texture_size: Option<[usize; 2]>,
    /// Quantile of the ridge response that counts as a full vein (0, 1]; default 0.98.
    #[serde(default)]
    pub reference_quantile: Option<f64>,
    /// Opacity of bare membrane [0, 1]; default 0.2.
    #[serde(default)]
    pub membrane_alpha: Option<f64>,
}

/// The ridge filter that finds the veins.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum RidgeFilterDto {
    /// Sato tubeness.
    #[default]
    Sato,
    /// Frangi vesselness.
    Frangi,
}

/// What a venation texture was computed with.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct VenationParams {
    #[serde(default)]
    pub filter: RidgeFilterDto,
    pub mm_per_px: f64,
    pub origin_px: [f64; 2],
    pub sigmas_px: Vec<f64>,
    pub texture_size: [usize; 2],
    pub reference_quantile: f64,
    pub membrane_alpha: f64,
    /// Source image size (px).
    pub image_size: [usize; 2],
}

/// A template's stored venation.
#[derive(Debug, Serialize, ToSchema)]
pub struct VenationDto {
    pub template_id: i64,
    pub params: VenationParams,
    /// The template version the texture's UV map was computed on.
    pub template_version: i64,
    /// Uploads so far.
    pub version: i64,
    /// The texture (`GET` it for the RGBA PNG).
    pub texture_url: String,
    pub updated_by: Option<i64>,
    pub updated_at: String,
}

/// The tessellation level of a mesosurface output.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct MesoQuery {
    /// Tessellation level (1 … 5); the reconstruction's by default.
    pub level: Option<usize>,
}

/// Which wing and frame the OBJ bundle or picture shows.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct FrameQuery {
    /// 0-based frame index.
    pub frame: i64,
    /// Tessellation level (1 … 5); the reconstruction's by default.
    pub level: Option<usize>,
}

/// Which frame (and optionally wing) the picture shows.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct RenderQuery {
    /// 0-based frame index.
    pub frame: i64,
    /// One wing (a template name); all wings fitted in the frame by default.
    pub wing: Option<String>,
    /// Tessellation level (1 … 5); the reconstruction's by default.
    pub level: Option<usize>,
}
