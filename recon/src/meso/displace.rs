//! Displacement mapping of a frame's limit surface (paper Fig. 10A–B; docs/method.md,
//! "Mesosurface"):
//!
//! ```text
//! P′_i = S_i + h_i · N̂_i,      h_i = h(u_i, v_i) (mm, from the rest surface, same every frame)
//! ```
//!
//! S_i and N̂_i are tessellation vertex i's limit point and unit limit normal in the frame
//! (mm, world or wing frame alike); (u_i, v_i) and the local chord c_i are rest vertex i's
//! ([`super::uv`]). The heights depend on the template only, so they are computed once
//! ([`vertex_heights`]) and applied to every frame. The displaced mesh keeps the
//! tessellation's quads and UVs and gets new vertex normals: the normalised sum of the vector
//! areas ½ (p₂ − p₀) × (p₃ − p₁) of the displaced quads around the vertex (area weighting;
//! the limit normal of the smooth surface is no longer the displaced surface's normal).
//!
//! The displaced mesh is a separate output: metrics (least-squares plane, twist, camber) are
//! always measured on the smooth tessellation, which this function does not change.
//!
//! Where the limit normal is undefined (a zero normal in the tessellation), the area-weighted
//! normal of the smooth quads around the vertex is used instead.

use super::MesoError;
use super::height::HeightField;
use super::uv::RestUv;
use crate::subdiv::Tessellation;

/// A displaced tessellation.
#[derive(Debug, Clone, PartialEq)]
pub struct DisplacedMesh {
    /// P′_i (mm).
    pub positions: Vec<[f64; 3]>,
    /// Unit vertex normals of the displaced quads.
    pub normals: Vec<[f64; 3]>,
    /// Template (u, v) of every vertex.
    pub uvs: Vec<[f64; 2]>,
    /// The tessellation's quads, counter-clockwise.
    pub quads: Vec<[usize; 4]>,
    /// h_i (mm) applied at every vertex.
    pub heights: Vec<f64>,
}

impl DisplacedMesh {
    /// Each quad split along its 0–2 diagonal (as [`Tessellation::triangles`]).
    pub fn triangles(&self) -> Vec<[usize; 3]> {
        self.quads
            .iter()
            .flat_map(|&[a, b, c, d]| [[a, b, c], [a, c, d]])
            .collect()
    }
}

/// h_i = h(u_i, v_i; c_i) for every rest vertex (mm).
pub fn vertex_heights(uv: &RestUv, field: &dyn HeightField) -> Vec<f64> {
    uv.uv
        .iter()
        .zip(&uv.chord_mm)
        .map(|(&p, &c)| field.height_mm(p, c))
        .collect()
}

/// Displaces `frame` by `heights` along its unit limit normals (module docs).
///
/// # Errors
/// [`MesoError::Invalid`] if `uv` or `heights` do not have one entry per vertex or a height is
/// not finite.
pub fn displace(
    frame: &Tessellation,
    uv: &RestUv,
    heights: &[f64],
) -> Result<DisplacedMesh, MesoError> {
    let n = frame.positions.len();
    if uv.uv.len() != n || heights.len() != n {
        return Err(MesoError::Invalid {
            field: "heights",
            reason: format!(
                "{n} vertices, but {} UVs and {} heights (another level?)",
                uv.uv.len(),
                heights.len()
            ),
        });
    }
    if let Some(i) = heights.iter().position(|h| !h.is_finite()) {
        return Err(MesoError::Invalid {
            field: "heights",
            reason: format!("height of vertex {i} is not finite"),
        });
    }
    let fallback = area_normals(&frame.positions, &frame.quads);
    let positions: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let nn = frame.normals[i];
            let nn = if norm(nn) > 0.0 { nn } else { fallback[i] };
            let (s, h) = (frame.positions[i], heights[i]);
            [s[0] + h * nn[0], s[1] + h * nn[1], s[2] + h * nn[2]]
        })
        .collect();
    let normals = area_normals(&positions, &frame.quads);
    Ok(DisplacedMesh {
        positions,
        normals,
        uvs: uv.uv.clone(),
        quads: frame.quads.clone(),
        heights: heights.to_vec(),
    })
}

/// Unit area-weighted vertex normals of a quad mesh (zero for a vertex in no quad or with
/// zero total vector area).
pub(crate) fn area_normals(p: &[[f64; 3]], quads: &[[usize; 4]]) -> Vec<[f64; 3]> {
    let mut acc = vec![[0.0; 3]; p.len()];
    for q in quads {
        let d1 = sub(p[q[2]], p[q[0]]);
        let d2 = sub(p[q[3]], p[q[1]]);
        let a = cross(d1, d2);
        for &v in q {
            for k in 0..3 {
                acc[v][k] += a[k];
            }
        }
    }
    acc.into_iter()
        .map(|a| {
            let l = norm(a);
            if l > 0.0 {
                [a[0] / l, a[1] / l, a[2] / l]
            } else {
                [0.0; 3]
            }
        })
        .collect()
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}
