//! The mesosurface of a reconstruction (docs/method.md, "Mesosurface"; `nodus_recon::meso`):
//! its wings displaced along their limit normals by their templates' height maps
//! (P′ = S + h·N̂), with template UVs and the venation texture, made as an animated binary
//! glTF, as OBJ + MTL + PNG of one wing and frame, as Fig 10E's corrugation sections, or as a
//! shaded picture of one frame (Figs 10F–G). [`inputs`] reads what the files are made from;
//! the makers run on a blocking thread from the stored result (`super::derived`), checking
//! for cancellation per wing and frame (`super::work::check`).

use nodus_recon::export::UpAxis;
use nodus_recon::fit::FitModel;
use nodus_recon::meso::{
    DisplacedMesh, HeightMap, HeightMapDescription, MesoWingTrack, RestUv, animated_wings_glb,
    corrugation_sections, displace, mtl, obj_with_uv, vertex_heights,
};
use nodus_recon::pipeline::{Reconstruction, WingInput};
use sha2::{Digest, Sha256};

use super::{Error, Result};
use crate::store;

/// Deepest tessellation level of a mesosurface output (level 5 of a 16-marker cage is about
/// 25 000 quads per wing and frame).
pub const MAX_LEVEL: usize = 5;
/// The span fractions of Fig 10E.
const SECTION_SPANS: [f64; 3] = [0.3, 0.5, 0.7];
/// Picture size of `render.png` (px).
pub const RENDER_SIZE: [usize; 2] = [960, 720];

/// What the outputs of one reconstruction are made from, besides its result and templates:
/// per wing (in the reconstruction's template order) the height-map description and file
/// and the venation texture, as blob references; and the cache key naming them.
#[derive(Clone)]
pub struct MesoInputs {
    pub wings: Vec<WingMeso>,
    /// Hex SHA-256 of every wing's height-map and venation versions (for derived recipes).
    pub key: String,
}

/// One wing's mesosurface inputs: its name, height-map description with the uploaded file's
/// blob (if any), and the venation texture's blob.
#[derive(Clone)]
pub struct WingMeso {
    pub name: String,
    pub height: Option<(HeightMapDescription, Option<String>)>,
    pub texture: Option<String>,
}

/// Loads a reconstruction's mesosurface inputs; 409 when no wing has a height map or
/// venation, or a venation texture was made on another template version.
pub async fn inputs(
    db: &store::Db,
    r: &store::reconstructions::Reconstruction,
) -> Result<MesoInputs> {
    let refs = super::reconstruction::template_refs(r)?;
    let mut wings = Vec::with_capacity(refs.len());
    let mut key = Sha256::new();
    for t in refs {
        let h = store::mesosurface::height_map(db.read(), t.id).await?;
        let v = store::mesosurface::venation(db.read(), t.id).await?;
        if let Some(v) = &v
            && v.template_version != t.version
        {
            return Err(Error::Conflict(format!(
                "the venation of wing {:?} was computed on template version {} but this \
                 reconstruction used version {}; upload the venation again",
                t.name, v.template_version, t.version
            )));
        }
        key.update(format!(
            "{}:h{}:v{};",
            t.id,
            h.as_ref().map_or(0, |h| h.version),
            v.as_ref().map_or(0, |v| v.version)
        ));
        let height = match h {
            Some(h) => Some((serde_json::from_str(&h.description_json)?, h.sha256)),
            None => None,
        };
        wings.push(WingMeso {
            name: t.name,
            height,
            texture: v.map(|v| v.texture_sha256),
        });
    }
    if wings
        .iter()
        .all(|w| w.height.is_none() && w.texture.is_none())
    {
        return Err(Error::Conflict(
            "no wing template of this reconstruction has a height map or venation; PUT \
             /templates/{id}/height-map first"
                .into(),
        ));
    }
    Ok(MesoInputs {
        wings,
        key: crate::blobs::hex(&key.finalize()),
    })
}

/// One wing ready to displace: its UVs and heights on the level's tessellation, the
/// tessellator and the texture.
struct PreparedWing {
    name: String,
    template: nodus_recon::template::Template,
    uv: RestUv,
    heights: Vec<f64>,
    tessellator: nodus_recon::subdiv::Tessellator,
    texture_png: Option<Vec<u8>>,
}

impl PreparedWing {
    /// The displaced rest surface (the template as in Fig 10E), displaced along the rest's
    /// +z normal even for a mirrored template: then z = h itself, the corrugation height,
    /// dorsal-positive on every wing (flipping a mirrored one would only negate the axis).
    fn rest(&self) -> Result<DisplacedMesh> {
        let rest = self.tessellator.evaluate(&self.template.vertices);
        displace(&rest, &self.uv, &self.heights).map_err(Error::internal)
    }

    /// The displaced surface of frame `j` of `rec`, if the wing was fitted there.
    fn frame(&self, rec: &Reconstruction, j: usize) -> Result<Option<DisplacedMesh>> {
        let Some(control) = rec
            .wing(&self.name)
            .and_then(|w| w.frames.get(j))
            .and_then(|f| f.fit.fitted())
            .map(|d| &d.control)
        else {
            return Ok(None);
        };
        // Dorsal normals on both sides: a mirrored (right-wing) template's +z is ventral, so
        // its tessellation is flipped before it is displaced (as the smooth surfaces are
        // before they are measured or exported).
        let t = self
            .tessellator
            .evaluate(control)
            .flipped_if(self.template.mirrored);
        displace(&t, &self.uv, &self.heights)
            .map(Some)
            .map_err(Error::internal)
    }
}

/// The wings of `rec` prepared at `level` (blocking: reads blobs).
fn prepare(
    blobs: &crate::blobs::Blobs,
    rec: &Reconstruction,
    wings: &[WingInput],
    meso: &MesoInputs,
    level: usize,
) -> Result<Vec<PreparedWing>> {
    let internal = Error::internal;
    meso.wings
        .iter()
        .map(|m| {
            super::work::check()?;
            let input = wings
                .iter()
                .find(|w| w.name == m.name)
                .ok_or_else(|| internal(format!("no template for wing {:?}", m.name)))?;
            let model = FitModel::new(&input.template, rec.options.fit.to_fit_options())
                .map_err(|e| internal(e.to_string()))?;
            let tessellator = model
                .tessellator(level)
                .map_err(|e| internal(e.to_string()))?;
            let rest = tessellator.evaluate(&input.template.vertices);
            let uv = RestUv::from_rest(&rest).map_err(|e| {
                Error::Conflict(format!("wing {:?} has no usable rest surface: {e}", m.name))
            })?;
            let heights = match &m.height {
                None => vec![0.0; uv.uv.len()],
                Some((desc, sha)) => {
                    let file = match sha {
                        Some(sha) => Some(blobs.get(sha)?),
                        None => None,
                    };
                    let map = HeightMap::from_description(desc, file.as_deref())
                        .map_err(|e| internal(format!("stored height map of {:?}: {e}", m.name)))?;
                    vertex_heights(&uv, &map)
                }
            };
            let texture_png = match &m.texture {
                Some(sha) => Some(blobs.get(sha)?),
                None => None,
            };
            Ok(PreparedWing {
                name: m.name.clone(),
                template: input.template.clone(),
                uv,
                heights,
                tessellator,
                texture_png,
            })
        })
        .collect()
}

/// The level to tessellate at: the one asked for, else the reconstruction's, within 1 … MAX.
fn level_of(rec: &Reconstruction, level: Option<usize>) -> usize {
    level.unwrap_or(rec.options.level).clamp(1, MAX_LEVEL)
}

/// 404 for a frame index beyond the reconstruction's frames.
fn check_frame(rec: &Reconstruction, frame: usize) -> Result<()> {
    if frame >= rec.frames {
        return Err(Error::NotFound(format!(
            "frame {frame} is beyond the reconstruction's {} frames",
            rec.frames
        )));
    }
    Ok(())
}

/// The cache recipe of a per-frame mesosurface file: its kind, a hash of the wing asked for
/// (empty: all), the frame, the level asked for (0: the reconstruction's) and the inputs' key.
pub fn frame_recipe(kind: &str, wing: &str, frame: i64, level: Option<usize>, key: &str) -> String {
    format!(
        "{kind}:{}:f{frame}:L{}:{key}",
        crate::blobs::hex(&Sha256::digest(wing.as_bytes())),
        level.map_or(0, |l| l),
    )
}

/// Most vertex-frames (tessellation vertices × frames, over all wings) an animated
/// mesosurface may hold: every one costs a displaced position and normal while the file is
/// built (~100 bytes with the mesh around it), so 4·10⁶ keeps one request near 400 MB. The
/// default demo (4 wings, level 3, 48 frames) is ~3·10⁵; level 5 of 1000 frames was 10⁸ and
/// took the server down at 9.4 GB (issue 19, defect 2).
const MAX_GLB_VERTEX_FRAMES: usize = 4_000_000;
/// Bytes one vertex-frame of an animated mesosurface costs while it is built (the displaced
/// position and normal with the mesh around them; [`MAX_GLB_VERTEX_FRAMES`]), reserved from the
/// derived-work budget (`super::work::reserve`).
const GLB_BYTES_PER_VERTEX_FRAME: u64 = 100;

/// 422 on `level` when an animated glTF of `vertices` (all wings' tessellations at `level`)
/// over `frames` frames would pass [`MAX_GLB_VERTEX_FRAMES`]: checked once the tessellation
/// is known, before any frame is displaced.
fn check_glb_cost(vertices: usize, frames: usize, level: usize) -> Result<()> {
    let cost = vertices.saturating_mul(frames);
    if cost > MAX_GLB_VERTEX_FRAMES {
        return Err(Error::invalid(
            "level",
            format!(
                "level {level} is {vertices} vertices × {frames} frames = {cost} vertex-frames, \
                 more than the {MAX_GLB_VERTEX_FRAMES} one glTF may hold; ask a lower level"
            ),
        ));
    }
    Ok(())
}

/// The trial's up axis as glTF needs it (as `wings.glb`).
fn up_axis(rec: &Reconstruction) -> UpAxis {
    nodus_recon::pipeline::meshes::nearest_axis(rec.options.up)
}

/// The wings with their mesosurface as an animated binary glTF 2.0 (module docs) at `level`
/// (the reconstruction's if `None`) and `rate` frames per second (the options' if `None`).
pub fn animated_glb(
    blobs: &crate::blobs::Blobs,
    rec: &Reconstruction,
    wings: &[WingInput],
    meso: &MesoInputs,
    level: Option<usize>,
    rate: Option<f64>,
) -> Result<Vec<u8>> {
    let level = level_of(rec, level);
    let rate = rate
        .or(rec.options.frame_rate_hz)
        .filter(|r| *r > 0.0)
        .unwrap_or(1.0);
    let prepared = prepare(blobs, rec, wings, meso, level)?;
    let vertices = prepared.iter().map(|w| w.uv.uv.len()).sum();
    check_glb_cost(vertices, rec.frames, level)?;
    // What the displaced frames and the file will hold, reserved before they are made.
    super::work::reserve((vertices * rec.frames) as u64 * GLB_BYTES_PER_VERTEX_FRAME)?;
    let tracks = prepared
        .iter()
        .map(|w| {
            Ok(MesoWingTrack {
                name: w.name.clone(),
                frames: (0..rec.frames)
                    .map(|j| {
                        super::work::check()?;
                        w.frame(rec, j)
                    })
                    .collect::<Result<_>>()?,
                texture_png: w.texture_png.clone(),
            })
        })
        .collect::<Result<Vec<_>>>()?;
    animated_wings_glb(&tracks, rate, rec.first_frame, up_axis(rec))
        .map_err(|e| Error::Conflict(format!("no surfaces to export: {e}")))
}

/// One wing of frame index `frame` as a ZIP of OBJ (with UVs), MTL and the venation PNG.
pub fn frame_zip(
    blobs: &crate::blobs::Blobs,
    rec: &Reconstruction,
    wings: &[WingInput],
    meso: &MesoInputs,
    wing: &str,
    frame: usize,
    level: Option<usize>,
) -> Result<Vec<u8>> {
    check_frame(rec, frame)?;
    let level = level_of(rec, level);
    let mut only = meso.clone();
    only.wings.retain(|w| w.name == wing);
    let w = prepare(blobs, rec, wings, &only, level)?
        .pop()
        .ok_or_else(|| Error::internal("wing vanished"))?;
    let mesh = w
        .frame(rec, frame)?
        .ok_or_else(|| Error::Conflict(format!("wing {wing:?} was not fitted in frame {frame}")))?;
    let stem = crate::figures::file_part(wing);
    let (mtl_name, png_name) = (format!("{stem}.mtl"), format!("{stem}.png"));
    let obj = obj_with_uv(&mesh, wing, Some((&mtl_name, "venation")));
    let texture_ref = w.texture_png.as_ref().map(|_| png_name.as_str());
    let mut files = vec![
        (format!("{stem}.obj"), obj.into_bytes()),
        (mtl_name.clone(), mtl("venation", texture_ref).into_bytes()),
    ];
    if let Some(png) = &w.texture_png {
        files.push((png_name, png.clone()));
    }
    Ok(crate::exports::zip_of(&files).map_err(anyhow::Error::from)?)
}

/// Fig 10E of one wing: the corrugation sections at 30, 50 and 70 % span of the displaced rest
/// template, as SVG (`svg_out`) or PNG.
pub fn fig10e(
    blobs: &crate::blobs::Blobs,
    rec: &Reconstruction,
    wings: &[WingInput],
    meso: &MesoInputs,
    wing: &str,
    svg_out: bool,
) -> Result<Vec<u8>> {
    let mut only = meso.clone();
    only.wings.retain(|w| w.name == wing);
    if only.wings.iter().all(|w| w.height.is_none()) {
        return Err(Error::Conflict(format!(
            "wing {wing:?} has no height map: its sections would be flat"
        )));
    }
    // Sections need a fine mesh whatever the run's level: at level 5 the quads of a
    // 16-marker cage are ~0.1 mm across a 7 mm chord, finer than a pleat's fillet.
    let level = MAX_LEVEL;
    let w = prepare(blobs, rec, wings, &only, level)?
        .pop()
        .ok_or_else(|| Error::internal("wing vanished"))?;
    let rest = w.rest()?;
    let sections = corrugation_sections(
        &rest,
        &w.uv.chord,
        w.template.vertices.len(),
        &w.template.edge_tags,
        &SECTION_SPANS,
    )
    .map_err(Error::internal)?;
    let svg = crate::figures::fig10e::svg(wing, &sections).map_err(Error::internal)?;
    if svg_out {
        return Ok(svg.into_bytes());
    }
    Ok(crate::figures::Figure::from_svg("fig10e", svg)
        .map_err(Error::internal)?
        .png)
}

/// Frame index `frame` rendered like the paper's Figs 10F–G (the wings of `meso`, textured,
/// Lambert-shaded, oblique from above; [`RENDER_SIZE`]) as PNG.
pub fn render(
    blobs: &crate::blobs::Blobs,
    rec: &Reconstruction,
    wings: &[WingInput],
    meso: &MesoInputs,
    frame: usize,
    level: Option<usize>,
) -> Result<Vec<u8>> {
    check_frame(rec, frame)?;
    let level = level_of(rec, level);
    let prepared = prepare(blobs, rec, wings, meso, level)?;
    let mut meshes = Vec::new();
    for w in &prepared {
        super::work::check()?;
        if let Some(m) = w.frame(rec, frame)? {
            let texture = match &w.texture_png {
                Some(png) => {
                    Some(nodus_recon::meso::RgbaTexture::from_png(png).map_err(Error::internal)?)
                }
                None => None,
            };
            meshes.push((m, texture));
        }
    }
    if meshes.is_empty() {
        return Err(Error::Conflict(format!(
            "no wing was fitted in frame {frame}"
        )));
    }
    let scene: Vec<nodus_recon::meso::render::SceneMesh> = meshes
        .iter()
        .map(|(m, t)| nodus_recon::meso::render::SceneMesh {
            mesh: m,
            texture: t.as_ref(),
        })
        .collect();
    let image = nodus_recon::meso::render::render(
        &scene,
        &nodus_recon::meso::render::View::oblique(rec.options.up, RENDER_SIZE),
    );
    Ok(image.to_png())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The demo's animated glTF passes; level 5 of 1000 frames (issue 19's 9.4 GB) does not.
    #[test]
    fn glb_cost_is_bounded_before_any_frame_is_displaced() {
        assert!(check_glb_cost(4 * 1_600, 48, 3).is_ok());
        let e = check_glb_cost(4 * 25_000, 1000, 5).unwrap_err();
        assert!(matches!(e, Error::Invalid { ref field, .. } if field == "level"));
        assert!(check_glb_cost(usize::MAX, 2, 5).is_err());
    }
}
