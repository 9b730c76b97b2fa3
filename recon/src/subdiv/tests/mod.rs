//! Tests of the Catmull-Clark core: numeric checks of OpenSubdiv's rules (exact rational
//! values to 1e-12; docs/method.md, "Subdivision surfaces"), invariants, validation errors and OBJ
//! text.

mod invariants;
mod obj;
mod section7;
mod validation;

use super::{BoundaryMode, Level, Refiner, Tags};

/// An `nx × ny`-vertex planar grid with unit spacing: vertex (i, j) is at (i, j, 0) with
/// index `j·nx + i`; quads are counter-clockwise seen from +z.
pub(super) fn grid(nx: usize, ny: usize) -> (Vec<[f64; 3]>, Vec<[usize; 4]>) {
    let mut points = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            points.push([i as f64, j as f64, 0.0]);
        }
    }
    let mut faces = Vec::new();
    for j in 0..ny - 1 {
        for i in 0..nx - 1 {
            let v = j * nx + i;
            faces.push([v, v + 1, v + nx + 1, v + nx]);
        }
    }
    (points, faces)
}

/// The cube with vertices at ±½, faces wound outwards.
pub(super) fn cube() -> (Vec<[f64; 3]>, Vec<[usize; 4]>) {
    let mut points = Vec::new();
    for &z in &[-0.5, 0.5] {
        for &y in &[-0.5, 0.5] {
            for &x in &[-0.5, 0.5] {
                points.push([x, y, z]);
            }
        }
    }
    // Index = 4·(z>0) + 2·(y>0) + (x>0).
    let faces = vec![
        [0, 2, 3, 1], // z = −½
        [4, 5, 7, 6], // z = +½
        [0, 1, 5, 4], // y = −½
        [2, 6, 7, 3], // y = +½
        [0, 4, 6, 2], // x = −½
        [1, 3, 7, 5], // x = +½
    ];
    (points, faces)
}

/// A disc of `n` quads around vertex 0 at the origin (valence n, interior), outer ring of
/// 2n vertices on two circles; counter-clockwise from +z.
pub(super) fn fan(n: usize) -> (Vec<[f64; 3]>, Vec<Vec<usize>>) {
    let mut points = vec![[0.0, 0.0, 0.0]];
    for i in 0..n {
        let a = 2.0 * std::f64::consts::PI * i as f64 / n as f64;
        let b = a + std::f64::consts::PI / n as f64;
        points.push([a.cos(), a.sin(), 0.0]); // spoke end, index 1 + 2i
        points.push([1.5 * b.cos(), 1.5 * b.sin(), 0.0]); // between spokes, index 2 + 2i
    }
    let spoke = |i: usize| 1 + 2 * (i % n);
    let faces = (0..n)
        .map(|i| vec![0, spoke(i), 2 + 2 * i, spoke(i + 1)])
        .collect();
    (points, faces)
}

/// A 4×4 "tent": the grid with two raised interior vertices, like OpenSubdiv's
/// `catmark_tent` in spirit (our own coordinates).
pub(super) fn tent() -> (Vec<[f64; 3]>, Vec<[usize; 4]>) {
    let (mut points, faces) = grid(4, 4);
    points[5][2] = 0.8;
    points[10][2] = 0.8;
    (points, faces)
}

/// A small open mesh mixing quads, a hexagon, a pentagon and two triangles (our own shape).
pub(super) fn nonquads() -> (Vec<[f64; 3]>, Vec<Vec<usize>>) {
    let points = vec![
        [0.0, 0.0, 0.0],  // 0
        [1.0, 0.0, 0.1],  // 1
        [2.0, 0.0, 0.0],  // 2
        [3.0, 0.2, -0.1], // 3
        [0.0, 1.0, 0.2],  // 4
        [1.0, 1.0, 0.3],  // 5
        [2.0, 1.1, 0.1],  // 6
        [3.0, 1.0, 0.0],  // 7
        [0.5, 2.0, 0.0],  // 8
        [1.5, 2.2, 0.2],  // 9
        [2.5, 2.0, 0.1],  // 10
        [1.5, 3.0, 0.0],  // 11
    ];
    let faces = vec![
        vec![0, 1, 5, 4],
        vec![1, 2, 3, 7, 6, 5], // hexagon
        vec![4, 5, 9, 11, 8],   // pentagon
        vec![5, 6, 10, 9],
        vec![6, 7, 10],  // triangle
        vec![9, 10, 11], // triangle
    ];
    (points, faces)
}

/// Builds the control level and refines it `levels` times.
pub(super) fn refiner<F: AsRef<[usize]>>(
    points: &[[f64; 3]],
    faces: &[F],
    tags: &Tags,
    levels: usize,
) -> Refiner {
    let level = Level::new(points.len(), faces, tags).expect("valid test mesh");
    Refiner::new(level, levels)
}

pub(super) fn tags(boundary: BoundaryMode) -> Tags {
    Tags::with_boundary(boundary)
}

/// z coordinates only, as 1-D points.
pub(super) fn heights(points: &[[f64; 3]]) -> Vec<[f64; 1]> {
    points.iter().map(|p| [p[2]]).collect()
}
