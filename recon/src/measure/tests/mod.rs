//! Tests of the deformation metrics against analytic surfaces with known planes, twist and
//! camber, and of the stroke timing against an analytic warped flap.

mod boundary;
mod metrics;
mod plane;
mod section;
mod stroke;
mod synth_truth;
mod table;

use super::{BoundaryTags, Side};

/// A gridded surface: vertex (i, j) at `f(u_i, v_j)`, u = i/(nu−1) root → tip, v = j/(nv−1)
/// leading → trailing, plus one centre vertex per quad (the mean of its corners) and four
/// triangles around it, so the mesh keeps every symmetry of the grid. With `flip` false the
/// triangles are wound counter-clockwise seen from the side of ∂f/∂u × (−∂f/∂v); for the
/// plates below (x = uR, y = c(½ − v)) that is +z. Boundary edges are tagged by grid side.
pub(super) struct Mesh {
    pub positions: Vec<[f64; 3]>,
    pub triangles: Vec<[usize; 3]>,
    pub tags: BoundaryTags,
}

pub(super) fn grid(nu: usize, nv: usize, flip: bool, f: impl Fn(f64, f64) -> [f64; 3]) -> Mesh {
    let id = |i: usize, j: usize| j * nu + i;
    let mut positions = Vec::new();
    for j in 0..nv {
        for i in 0..nu {
            positions.push(f(i as f64 / (nu - 1) as f64, j as f64 / (nv - 1) as f64));
        }
    }
    let mut triangles = Vec::new();
    for j in 0..nv - 1 {
        for i in 0..nu - 1 {
            let q = [id(i, j), id(i, j + 1), id(i + 1, j + 1), id(i + 1, j)];
            let mut m = [0.0; 3];
            for &k in &q {
                for (a, p) in m.iter_mut().zip(positions[k]) {
                    *a += p / 4.0;
                }
            }
            let c = positions.len();
            positions.push(m);
            for k in 0..4 {
                let (a, b) = (q[k], q[(k + 1) % 4]);
                triangles.push(if flip { [b, a, c] } else { [a, b, c] });
            }
        }
    }
    let mut edges = Vec::new();
    for i in 0..nu - 1 {
        edges.push(([id(i, 0), id(i + 1, 0)], Side::Leading));
        edges.push(([id(i, nv - 1), id(i + 1, nv - 1)], Side::Trailing));
    }
    for j in 0..nv - 1 {
        edges.push(([id(0, j), id(0, j + 1)], Side::Root));
        edges.push(([id(nu - 1, j), id(nu - 1, j + 1)], Side::Tip));
    }
    Mesh {
        positions,
        triangles,
        tags: BoundaryTags::from_edges(edges),
    }
}

pub(super) fn angle_deg(a: [f64; 3], b: [f64; 3]) -> f64 {
    let (a, b) = (nalgebra::Vector3::from(a), nalgebra::Vector3::from(b));
    a.normalize()
        .dot(&b.normalize())
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}
