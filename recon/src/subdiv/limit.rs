//! Exact limit positions and tangents of vertices, from the one-ring on a quad level.
//!
//! Masks weigh the vertex v, the far end eᵢ of each ring edge and the vertex dᵢ diagonally
//! opposite v in each ring quad (so the level's faces around v must be quads: any level ≥ 1,
//! or level 0 of an all-quad cage).
//!
//! **Positions**
//! - smooth or dart vertex of valence n: `L = (n² v + 4 Σ eᵢ + Σ dᵢ) / (n (n + 5))`
//!   (4/9, 1/9, 1/36 for n = 4; valence 2 takes the corner mask);
//! - crease (and every regular boundary) vertex: `L = ⅔ v + ⅙ e_a + ⅙ e_b`;
//! - corner: `L = v`.
//!
//! **Tangents** (T1 along ring edge 0, T2 "inward"; the normal is T1 × T2, and tangent
//! magnitudes differ between rules, so normalize before use)
//! - smooth, valence 4: T1 edges (4, 0, −4, 0), faces (1, −1, −1, 1); T2 edges (0, 4, 0, −4),
//!   faces (1, 1, −1, −1), i.e. 12 ∂P/∂u and 12 ∂P/∂v of the bicubic B-spline;
//! - smooth, valence n ≠ 4, θ = 2π/n and λ = 5/16 + (cos θ + cos(θ/2)·√(2(9 + cos θ)))/16:
//!   T1 edge i `4 cos(iθ)`, face i `(cos(iθ) + cos((i+1)θ)) / (4λ − 1)`; T2 is T1 rotated by one
//!   ring position; valence 2 takes the corner masks;
//! - crease with ends a < b in the ring: `T1 = ½ e_a − ½ e_b`; T2 across the faces between a
//!   and b: one interior edge (regular) `−⅔ v − ⅙ e_a + ⅔ e_mid − ⅙ e_b + ⅙ d₀ + ⅙ d₁`; more
//!   (Biermann et al.), with k = interior edges + 1, θ = π/k, c = 1/(k(3 + cos θ)),
//!   R = (1 + cos θ)/sin θ: v `4R(cos θ − 1) c`, each crease end `−R(1 + 2 cos θ) c`, interior
//!   edge i `4 sin(iθ) c`, face i `(sin(iθ) + sin((i+1)θ)) c`; none (a single face)
//!   `−6 v + 3 e_a + 3 e_b`;
//! - corner: `T1 = e₀ − v`, `T2 = e₁ − v`.
//!
//! A vertex used by no face keeps its position and has zero tangents.
//!
//! # References
//! - Halstead, Kass & DeRose (1993), *Efficient, fair interpolation using Catmull-Clark
//!   surfaces*, SIGGRAPH: the smooth limit position and tangent masks.
//! - Biermann, Levin & Zorin (2000), *Piecewise smooth subdivision surfaces with normal
//!   control*, SIGGRAPH: the irregular crease tangent.
//! - OpenSubdiv 3.x, `sdc/catmarkScheme.h` (`assign*LimitMask`, `assign*LimitTangentMasks`),
//!   `far/primvarRefiner.h` (`limit`: the opposite vertex is corner + 2 of each ring face).

use std::f64::consts::PI;

use super::error::TopologyError;
use super::level::Level;
use super::rules::{Rule, crease_ends};
use super::stencil::{StencilTable, TableBuilder};

/// Limit stencils of a set of points: position and the two tangents.
#[derive(Debug, Clone, PartialEq)]
pub struct LimitStencils {
    pub position: StencilTable,
    pub tangent1: StencilTable,
    pub tangent2: StencilTable,
}

impl LimitStencils {
    /// Limit positions for the given source points.
    pub fn positions(&self, src: &[[f64; 3]]) -> Vec<[f64; 3]> {
        self.position.apply(src)
    }

    /// Unit limit normals `T1 × T2 / |T1 × T2|` (zero where the tangents are parallel).
    pub fn normals(&self, src: &[[f64; 3]]) -> Vec<[f64; 3]> {
        let t1 = self.tangent1.apply(src);
        let t2 = self.tangent2.apply(src);
        t1.iter().zip(&t2).map(|(a, b)| unit_cross(a, b)).collect()
    }

    /// The same limits in terms of the sources of `inner` (see [`StencilTable::compose`]).
    pub fn compose(&self, inner: &StencilTable) -> LimitStencils {
        LimitStencils {
            position: self.position.compose(inner),
            tangent1: self.tangent1.compose(inner),
            tangent2: self.tangent2.compose(inner),
        }
    }

    /// The given rows only.
    pub fn select(&self, rows: &[usize]) -> LimitStencils {
        LimitStencils {
            position: self.position.select(rows),
            tangent1: self.tangent1.select(rows),
            tangent2: self.tangent2.select(rows),
        }
    }
}

pub(crate) fn unit_cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    let c = [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ];
    let len = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
    if len > 0.0 {
        [c[0] / len, c[1] / len, c[2] / len]
    } else {
        [0.0; 3]
    }
}

/// One mask over the ring of a vertex: v, ring edge ends, ring face opposite vertices.
struct RingMask {
    vertex: f64,
    edges: Vec<f64>,
    faces: Vec<f64>,
}

impl RingMask {
    fn zero(num_edges: usize, num_faces: usize) -> Self {
        Self {
            vertex: 0.0,
            edges: vec![0.0; num_edges],
            faces: vec![0.0; num_faces],
        }
    }
}

/// The subdominant eigenvalue of Catmull-Clark at an interior vertex of valence n
/// (λ(4) = ½), used to scale the face weights of the smooth tangent masks.
pub fn subdominant_eigenvalue(n: usize) -> f64 {
    let theta = 2.0 * PI / n as f64;
    5.0 / 16.0 + (theta.cos() + (theta / 2.0).cos() * (2.0 * (9.0 + theta.cos())).sqrt()) / 16.0
}

fn corner_masks(ne: usize, nf: usize) -> [RingMask; 3] {
    let mut p = RingMask::zero(ne, nf);
    p.vertex = 1.0;
    let mut t1 = RingMask::zero(ne, nf);
    let mut t2 = RingMask::zero(ne, nf);
    if ne >= 2 {
        t1.vertex = -1.0;
        t1.edges[0] = 1.0;
        t2.vertex = -1.0;
        t2.edges[1] = 1.0;
    }
    [p, t1, t2]
}

fn smooth_masks(n: usize) -> [RingMask; 3] {
    if n == 2 {
        return corner_masks(2, 2);
    }
    let mut p = RingMask::zero(n, n);
    let mut t1 = RingMask::zero(n, n);
    let mut t2 = RingMask::zero(n, n);
    let nf = n as f64;
    if n == 4 {
        // Exact regular weights (OSD special-cases valence 4 the same way).
        p.vertex = 4.0 / 9.0;
        p.edges.fill(1.0 / 9.0);
        p.faces.fill(1.0 / 36.0);
        t1.edges.copy_from_slice(&[4.0, 0.0, -4.0, 0.0]);
        t1.faces.copy_from_slice(&[1.0, -1.0, -1.0, 1.0]);
        t2.edges.copy_from_slice(&[0.0, 4.0, 0.0, -4.0]);
        t2.faces.copy_from_slice(&[1.0, 1.0, -1.0, -1.0]);
        return [p, t1, t2];
    }
    let f = 1.0 / (nf * (nf + 5.0));
    p.vertex = 1.0 - nf * 5.0 * f;
    p.edges.fill(4.0 * f);
    p.faces.fill(f);
    let theta = 2.0 * PI / nf;
    let face_scale = 1.0 / (4.0 * subdominant_eigenvalue(n) - 1.0);
    for i in 0..n {
        let (ci, cj) = ((i as f64 * theta).cos(), ((i + 1) as f64 * theta).cos());
        t1.edges[i] = 4.0 * ci;
        t1.faces[i] = face_scale * (ci + cj);
    }
    for i in 0..n {
        t2.edges[i] = t1.edges[(i + n - 1) % n];
        t2.faces[i] = t1.faces[(i + n - 1) % n];
    }
    [p, t1, t2]
}

fn crease_masks(ne: usize, nf: usize, ends: [usize; 2]) -> [RingMask; 3] {
    let [a, b] = ends;
    let mut p = RingMask::zero(ne, nf);
    p.vertex = 2.0 / 3.0;
    p.edges[a] = 1.0 / 6.0;
    p.edges[b] = 1.0 / 6.0;

    let mut t1 = RingMask::zero(ne, nf);
    t1.edges[a] = 0.5;
    t1.edges[b] = -0.5;

    let mut t2 = RingMask::zero(ne, nf);
    let interior = b - a - 1;
    match interior {
        0 => {
            t2.vertex = -6.0;
            t2.edges[a] = 3.0;
            t2.edges[b] = 3.0;
        }
        1 => {
            t2.vertex = -4.0 / 6.0;
            t2.edges[a] = -1.0 / 6.0;
            t2.edges[a + 1] = 4.0 / 6.0;
            t2.edges[b] = -1.0 / 6.0;
            t2.faces[a] = 1.0 / 6.0;
            t2.faces[a + 1] = 1.0 / 6.0;
        }
        _ => {
            let k = (interior + 1) as f64;
            let theta = PI / k;
            let (cos, sin) = (theta.cos(), theta.sin());
            let c = 1.0 / (k * (3.0 + cos));
            let r = (cos + 1.0) / sin;
            t2.vertex = 4.0 * r * (cos - 1.0) * c;
            t2.edges[a] = -r * (1.0 + 2.0 * cos) * c;
            t2.edges[b] = -r * (1.0 + 2.0 * cos) * c;
            t2.faces[a] = sin * c;
            for i in 1..=interior {
                let (si, sj) = ((i as f64 * theta).sin(), ((i + 1) as f64 * theta).sin());
                t2.edges[a + i] = 4.0 * si * c;
                t2.faces[a + i] = (si + sj) * c;
            }
        }
    }
    [p, t1, t2]
}

/// Limit stencils of every vertex of `level` (numbered `level_index` for error messages), in
/// terms of that level's vertices.
///
/// # Errors
/// [`TopologyError::NotAQuad`] if a face that a mask needs is not a quad.
pub fn limit_masks(level: &Level, level_index: usize) -> Result<LimitStencils, TopologyError> {
    let t = level.topology();
    let n = t.num_vertices();
    let mut builders = [
        TableBuilder::new(n),
        TableBuilder::new(n),
        TableBuilder::new(n),
    ];
    for v in 0..n {
        let (ring, faces) = (t.vertex_edges(v), t.vertex_faces(v));
        if ring.is_empty() {
            builders[0].row().add(v, 1.0);
            for b in &mut builders {
                b.end_row();
            }
            continue;
        }
        let masks = match level.rule(v) {
            Rule::Smooth | Rule::Dart => smooth_masks(faces.len()),
            Rule::Crease => crease_masks(
                ring.len(),
                faces.len(),
                crease_ends(&level.ring_sharpness(v)),
            ),
            Rule::Corner => corner_masks(ring.len(), faces.len()),
        };
        let uses_faces = masks.iter().any(|m| m.faces.iter().any(|&w| w != 0.0));
        let mut opposite = Vec::with_capacity(faces.len());
        if uses_faces {
            for (&f, &k) in faces.iter().zip(t.vertex_face_corners(v)) {
                let fv = t.face(f);
                if fv.len() != 4 {
                    return Err(TopologyError::NotAQuad {
                        level: level_index,
                        face: f,
                        len: fv.len(),
                    });
                }
                opposite.push(fv[(k + 2) % 4]);
            }
        }
        for (b, m) in builders.iter_mut().zip(&masks) {
            let row = b.row();
            for (i, &w) in m.faces.iter().enumerate() {
                if w != 0.0 {
                    row.add(opposite[i], w);
                }
            }
            for (i, &e) in ring.iter().enumerate() {
                row.add(t.other_end(e, v), m.edges[i]);
            }
            row.add(v, m.vertex);
            b.end_row();
        }
    }
    let [position, tangent1, tangent2] = builders.map(TableBuilder::finish);
    Ok(LimitStencils {
        position,
        tangent1,
        tangent2,
    })
}
