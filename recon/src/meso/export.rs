//! Files of a displaced, textured wing: Wavefront OBJ + MTL and binary glTF 2.0 with
//! `TEXCOORD_0` and an embedded PNG texture.
//!
//! # Conventions
//! - Positions are written as given (mm; OBJ) or as `1e-3 · R · p` (glTF metres, +Y up, with R
//!   = [`UpAxis::to_gltf`] of the mesh's up axis, as [`crate::export::glb`] does).
//! - UV: the template's (u, v), u root → tip, v leading → trailing. glTF puts the texture's
//!   origin at the top-left (`TEXCOORD_0` = (u, v) as is, row 0 = v = 0); OBJ's `vt` has its
//!   origin at the bottom-left, so it is written (u, 1 − v). Both then show texture row 0 at the
//!   leading edge ([`super::venation`]).
//! - The texture's alpha is the transparency map: the MTL names the PNG as `map_Kd` and
//!   `map_d`; the glTF material uses it as `baseColorTexture` with `alphaMode` `BLEND`,
//!   double-sided (a wing is an open surface); without a texture the material is a plain
//!   membrane grey.
//! - [`textured_glb`] writes one static mesh (the template's rest configuration as in
//!   Fig. 10E, or one fitted frame); [`animated_textured_glb`] the displaced frames of a trial,
//!   animated as [`crate::export::glb`] animates the smooth surfaces: the first frame is the
//!   base, frame j is morph target j (`p_j − p_0`, `n_j − n_0`, named `frame j`), and an
//!   animation `trial` sets one-hot `STEP` weights at t = j / frame rate, so every frame shows
//!   exactly its own displaced surface; UVs and the texture are shared by all frames. The
//!   layout follows [`crate::export::glb`]: hand-written JSON, 4-byte aligned buffer views,
//!   `POSITION` (and morph-target positions) with min/max, u32 indices.
//! - [`animated_wings_glb`] writes several wings on one time line, each with its own material
//!   and texture; a frame a wing was not fitted in hides it (its node's `scale` animated to 0).

use serde_json::{Value, json};

use super::MesoError;
use super::displace::DisplacedMesh;
use crate::export::UpAxis;
use crate::export::glb::container;

/// OBJ of a displaced mesh with `vt` and `vn` (one per vertex, same index as `v`), `mtllib`
/// and `usemtl` when `material` (MTL file name, material name) is given; quads as `f a/a/a`.
pub fn obj_with_uv(mesh: &DisplacedMesh, name: &str, material: Option<(&str, &str)>) -> String {
    use std::fmt::Write;
    let n = crate::export::num;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# nodus mesosurface: displaced limit surface, mm; vt = (u, 1 - v)"
    );
    if let Some((lib, _)) = material {
        let _ = writeln!(s, "mtllib {lib}");
    }
    let _ = writeln!(s, "o {name}");
    for p in &mesh.positions {
        let _ = writeln!(s, "v {:?} {:?} {:?}", n(p[0]), n(p[1]), n(p[2]));
    }
    for t in &mesh.uvs {
        let _ = writeln!(s, "vt {:?} {:?}", n(t[0]), n(1.0 - t[1]));
    }
    for v in &mesh.normals {
        let _ = writeln!(s, "vn {:?} {:?} {:?}", n(v[0]), n(v[1]), n(v[2]));
    }
    if let Some((_, m)) = material {
        let _ = writeln!(s, "usemtl {m}");
    }
    for q in &mesh.quads {
        let _ = write!(s, "f");
        for &i in q {
            let _ = write!(s, " {0}/{0}/{0}", i + 1);
        }
        s.push('\n');
    }
    s
}

/// An MTL with one material using `texture` (a PNG file name) as colour and transparency.
pub fn mtl(material: &str, texture: Option<&str>) -> String {
    let mut s = format!(
        "# nodus mesosurface material\nnewmtl {material}\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nd 1\nillum 1\n"
    );
    if let Some(t) = texture {
        s.push_str(&format!("map_Kd {t}\nmap_d {t}\n"));
    }
    s
}

/// Options of [`textured_glb`].
#[derive(Debug, Clone, Default)]
pub struct MesoGlbOptions {
    /// Node and mesh name.
    pub name: String,
    /// The mesh's up axis (a template's is +z, dorsal).
    pub up: UpAxis,
    /// A PNG texture (RGBA) to embed; without it the material is plain.
    pub texture_png: Option<Vec<u8>>,
}

/// One wing of [`animated_wings_glb`]: its displaced surface in every frame of the trial
/// (`None` where the wing was not fitted) and its venation texture.
#[derive(Debug, Clone, Default)]
pub struct MesoWingTrack {
    /// Node and mesh name (the wing).
    pub name: String,
    /// One entry per frame of the trial, all of one tessellation.
    pub frames: Vec<Option<DisplacedMesh>>,
    /// An RGBA PNG texture to embed; without it the material is plain.
    pub texture_png: Option<Vec<u8>>,
}

/// Binary glTF of one displaced mesh (module docs).
pub fn textured_glb(mesh: &DisplacedMesh, options: &MesoGlbOptions) -> Vec<u8> {
    let track = MesoWingTrack {
        name: options.name.clone(),
        frames: vec![Some(mesh.clone())],
        texture_png: options.texture_png.clone(),
    };
    build(std::slice::from_ref(&track), 1.0, 0, options.up)
}

/// Binary glTF of a trial's displaced frames (same tessellation in every frame), animated at
/// `frame_rate_hz` (module docs).
///
/// # Errors
/// [`MesoError::Invalid`] for no frames, frames of different tessellations, or a frame rate
/// that is not positive.
pub fn animated_textured_glb(
    frames: &[DisplacedMesh],
    frame_rate_hz: f64,
    options: &MesoGlbOptions,
) -> Result<Vec<u8>, MesoError> {
    let track = MesoWingTrack {
        name: options.name.clone(),
        frames: frames.iter().cloned().map(Some).collect(),
        texture_png: options.texture_png.clone(),
    };
    animated_wings_glb(std::slice::from_ref(&track), frame_rate_hz, 0, options.up)
}

/// Binary glTF of several wings through a trial: one node, mesh and material (with its own
/// texture) per wing, each animated as [`animated_textured_glb`] on one shared time line
/// t = j / frame rate. A frame where a wing is `None` has all its weights 0 and the node's
/// `scale` animated (`STEP`) to 0, hiding the wing (as [`crate::export::glb`] does); wings
/// never fitted are left out. With one frame the file is static (no morph targets). Targets
/// are named `frame <first_frame + j>` (as [`crate::export::glb`] names them with the trial's
/// frame number).
///
/// # Errors
/// [`MesoError::Invalid`] for no fitted surface at all, wings with different frame counts,
/// frames of one wing with different tessellations, or a frame rate that is not positive.
pub fn animated_wings_glb(
    wings: &[MesoWingTrack],
    frame_rate_hz: f64,
    first_frame: usize,
    up: UpAxis,
) -> Result<Vec<u8>, MesoError> {
    let invalid = |reason: String| MesoError::Invalid {
        field: "frames",
        reason,
    };
    if !wings.iter().any(|w| w.frames.iter().any(Option::is_some)) {
        return Err(invalid("no frames to write".into()));
    }
    let k = wings[0].frames.len();
    for w in wings {
        if w.frames.len() != k {
            return Err(invalid(format!(
                "wing {:?} has {} frames, wing {:?} {k}",
                w.name,
                w.frames.len(),
                wings[0].name
            )));
        }
        let mut fitted = w
            .frames
            .iter()
            .enumerate()
            .filter_map(|(j, f)| Some((j, f.as_ref()?)));
        if let Some((_, first)) = fitted.next()
            && let Some((j, _)) = fitted
                .find(|(_, f)| f.quads != first.quads || f.positions.len() != first.positions.len())
        {
            return Err(invalid(format!(
                "frame {j} of {:?} has another tessellation than its first",
                w.name
            )));
        }
    }
    if !(frame_rate_hz > 0.0 && frame_rate_hz.is_finite()) {
        return Err(MesoError::Invalid {
            field: "frame_rate_hz",
            reason: "must be positive".into(),
        });
    }
    Ok(build(wings, frame_rate_hz, first_frame, up))
}

fn bounds(v: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for p in v {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// The GLB's binary chunk under construction: buffer views (4-byte aligned) and accessors.
#[derive(Default)]
struct Bin {
    bytes: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
const FLOAT: u32 = 5126;
const UNSIGNED_INT: u32 = 5125;

impl Bin {
    fn view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        while !self.bytes.len().is_multiple_of(4) {
            self.bytes.push(0);
        }
        let mut v = json!({"buffer": 0, "byteOffset": self.bytes.len(), "byteLength": bytes.len()});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        self.bytes.extend_from_slice(bytes);
        self.views.push(v);
        self.views.len() - 1
    }

    fn accessor(&mut self, a: Value) -> usize {
        self.accessors.push(a);
        self.accessors.len() - 1
    }

    fn vec3(&mut self, v: &[[f32; 3]], min_max: bool, target: Option<u32>) -> usize {
        let view = self.view(&f32s(v.as_flattened()), target);
        let mut a = json!({"bufferView": view, "componentType": FLOAT, "count": v.len(),
                           "type": "VEC3"});
        if min_max {
            let (lo, hi) = bounds(v);
            a["min"] = json!(lo);
            a["max"] = json!(hi);
        }
        self.accessor(a)
    }

    fn scalars(&mut self, v: &[f32], min_max: bool) -> usize {
        let view = self.view(&f32s(v), None);
        let mut a = json!({"bufferView": view, "componentType": FLOAT, "count": v.len(),
                           "type": "SCALAR"});
        if min_max {
            let lo = v.iter().copied().fold(f32::INFINITY, f32::min);
            let hi = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            a["min"] = json!([lo]);
            a["max"] = json!([hi]);
        }
        self.accessor(a)
    }
}

fn f32s(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn build(wings: &[MesoWingTrack], frame_rate_hz: f64, first_frame: usize, up: UpAxis) -> Vec<u8> {
    let r = up.to_gltf();
    let rot = |p: &[f64; 3], s: f64| -> [f32; 3] {
        [0, 1, 2].map(|i| (s * (r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2])) as f32)
    };
    let mut bin = Bin::default();
    let (mut nodes, mut meshes, mut materials) = (Vec::new(), Vec::new(), Vec::new());
    let (mut images, mut textures) = (Vec::new(), Vec::new());
    let (mut samplers, mut channels) = (Vec::new(), Vec::new());
    let k = wings.first().map_or(0, |w| w.frames.len());
    let animated = k > 1;
    let time = animated.then(|| {
        let times: Vec<f32> = (0..k).map(|j| (j as f64 / frame_rate_hz) as f32).collect();
        bin.scalars(&times, true)
    });
    for w in wings {
        let fitted: Vec<(usize, &DisplacedMesh)> = w
            .frames
            .iter()
            .enumerate()
            .filter_map(|(j, f)| Some((j, f.as_ref()?)))
            .collect();
        let Some(&(_, mesh)) = fitted.first() else {
            continue;
        };
        let pos: Vec<[f32; 3]> = mesh.positions.iter().map(|p| rot(p, 1e-3)).collect();
        let nor: Vec<[f32; 3]> = mesh.normals.iter().map(|p| rot(p, 1.0)).collect();
        let uv: Vec<f32> = mesh
            .uvs
            .iter()
            .flat_map(|t| [t[0] as f32, t[1] as f32])
            .collect();
        let idx: Vec<u8> = mesh
            .triangles()
            .iter()
            .flatten()
            .flat_map(|&i| {
                u32::try_from(i)
                    .expect("fewer than 2³² vertices")
                    .to_le_bytes()
            })
            .collect();
        let ap = bin.vec3(&pos, true, Some(ARRAY_BUFFER));
        let an = bin.vec3(&nor, false, Some(ARRAY_BUFFER));
        let vt = bin.view(&f32s(&uv), Some(ARRAY_BUFFER));
        let at = bin.accessor(
            json!({"bufferView": vt, "componentType": FLOAT, "count": mesh.uvs.len(), "type": "VEC2"}),
        );
        let vi = bin.view(&idx, Some(ELEMENT_ARRAY_BUFFER));
        let ai = bin.accessor(json!({"bufferView": vi, "componentType": UNSIGNED_INT,
                                     "count": idx.len() / 4, "type": "SCALAR"}));
        let mut pbr = json!({"metallicFactor": 0.0, "roughnessFactor": 0.7});
        let mut material = json!({"name": format!("venation {}", w.name), "doubleSided": true});
        if let Some(png) = &w.texture_png {
            let v = bin.view(png, None);
            images.push(json!({"bufferView": v, "mimeType": "image/png"}));
            textures.push(json!({"sampler": 0, "source": images.len() - 1}));
            pbr["baseColorTexture"] = json!({"index": textures.len() - 1, "texCoord": 0});
            material["alphaMode"] = json!("BLEND");
        } else {
            // Plain membrane grey (linear RGB), so viewers' lights shade the corrugation
            // instead of saturating a white surface.
            pbr["baseColorFactor"] = json!([0.62, 0.66, 0.7, 1.0]);
        }
        material["pbrMetallicRoughness"] = pbr;
        materials.push(material);
        let mut primitive = json!({
            "attributes": {"POSITION": ap, "NORMAL": an, "TEXCOORD_0": at},
            "indices": ai, "material": materials.len() - 1, "mode": 4});
        let mut m = json!({"name": w.name});
        let node = nodes.len();
        if let Some(time) = time {
            // One morph target per fitted frame (p_j − p_base, n_j − n_base).
            let mut targets = Vec::new();
            for (_, f) in &fitted {
                let dp: Vec<[f32; 3]> = f
                    .positions
                    .iter()
                    .zip(&pos)
                    .map(|(p, b)| {
                        let q = rot(p, 1e-3);
                        [q[0] - b[0], q[1] - b[1], q[2] - b[2]]
                    })
                    .collect();
                let dn: Vec<[f32; 3]> = f
                    .normals
                    .iter()
                    .zip(&nor)
                    .map(|(p, b)| {
                        let q = rot(p, 1.0);
                        [q[0] - b[0], q[1] - b[1], q[2] - b[2]]
                    })
                    .collect();
                let a = bin.vec3(&dp, true, Some(ARRAY_BUFFER));
                let b = bin.vec3(&dn, false, Some(ARRAY_BUFFER));
                targets.push(json!({"POSITION": a, "NORMAL": b}));
            }
            let t = fitted.len();
            let mut weights = vec![0.0f32; k * t];
            for (slot, (j, _)) in fitted.iter().enumerate() {
                weights[j * t + slot] = 1.0;
            }
            let wi = bin.scalars(&weights, false);
            samplers.push(json!({"input": time, "output": wi, "interpolation": "STEP"}));
            channels.push(json!({"sampler": samplers.len() - 1,
                                 "target": {"node": node, "path": "weights"}}));
            if fitted.len() < k {
                let scale: Vec<[f32; 3]> = w
                    .frames
                    .iter()
                    .map(|f| if f.is_some() { [1.0; 3] } else { [0.0; 3] })
                    .collect();
                let si = bin.vec3(&scale, false, None);
                samplers.push(json!({"input": time, "output": si, "interpolation": "STEP"}));
                channels.push(json!({"sampler": samplers.len() - 1,
                                     "target": {"node": node, "path": "scale"}}));
            }
            let names: Vec<String> = fitted
                .iter()
                .map(|(j, _)| format!("frame {}", first_frame + j))
                .collect();
            primitive["targets"] = Value::Array(targets);
            m["weights"] = json!(vec![0.0; t]);
            m["extras"] = json!({"targetNames": names});
        }
        m["primitives"] = json!([primitive]);
        meshes.push(m);
        nodes.push(json!({"mesh": meshes.len() - 1, "name": w.name}));
    }
    let mut root = json!({
        "asset": {"version": "2.0", "generator": "nodus mesosurface",
                  "extras": {"source_units": "mm", "scale": 1e-3, "up": up.as_str()}},
        "scene": 0,
        "scenes": [{"nodes": (0..nodes.len()).collect::<Vec<_>>()}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": materials,
    });
    if !images.is_empty() {
        // Linear filtering, mipmaps, clamped at the wing's edges (glTF sampler enums).
        root["samplers"] = json!([{"magFilter": 9729, "minFilter": 9987,
                                    "wrapS": 33071, "wrapT": 33071}]);
        root["images"] = Value::Array(images);
        root["textures"] = Value::Array(textures);
    }
    if !channels.is_empty() {
        root["animations"] = json!([{"name": "trial", "samplers": samplers, "channels": channels}]);
    }
    while !bin.bytes.len().is_multiple_of(4) {
        bin.bytes.push(0);
    }
    root["accessors"] = Value::Array(bin.accessors);
    root["bufferViews"] = Value::Array(bin.views);
    root["buffers"] = json!([{"byteLength": bin.bytes.len()}]);
    let json = serde_json::to_vec(&root).expect("JSON of plain values");
    container(json, bin.bytes)
}
