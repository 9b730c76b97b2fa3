use approx::assert_relative_eq;
use nalgebra::{Rotation3, Vector3};

use super::super::{PlaneError, least_squares_plane};
use super::{angle_deg, grid};

/// A twisted, cambered strip (35 × 7.4 mm, 0.6 °/mm, 4 % camber; docs/method.md, "Twist and
/// camber").
fn strip(u: f64, v: f64) -> [f64; 3] {
    let (r, c) = (35.0, 7.4);
    let x = u * r;
    let eta = c * (0.5 - v);
    let z_c = 0.04 * c * 4.0 * v * (1.0 - v);
    let th = (0.6 * x).to_radians();
    [
        x,
        eta * th.cos() - z_c * th.sin(),
        eta * th.sin() + z_c * th.cos(),
    ]
}

/// A plane through a known point with a known normal, meshed irregularly, is its own Ω.
#[test]
fn planar_mesh_is_its_own_plane() {
    let n = Vector3::new(0.3, -0.5, 0.8).normalize();
    let e1 = n.cross(&Vector3::x()).normalize();
    let e2 = n.cross(&e1);
    let p0 = Vector3::new(120.0, -40.0, 310.0);
    let m = grid(9, 5, false, |u, v| {
        // Uneven spacing so the triangles differ in size.
        let (a, b) = (30.0 * u * u, 8.0 * v.sqrt());
        (p0 + e1 * a + e2 * b).into()
    });
    let p = least_squares_plane(&m.positions, &m.triangles).unwrap();
    assert!(angle_deg(p.normal, n.into()).min(angle_deg(p.normal, (-n).into())) < 1e-9);
    assert!(p.signed_distance(p0.into()).abs() < 1e-9);
    assert!(p.flatness() < 1e-12);
    for q in &m.positions {
        assert!(p.signed_distance(*q).abs() < 1e-9);
    }
}

/// Splitting some triangles (here the root 40 % into four by edge midpoints, a non-uniform
/// refinement of the same piecewise-flat surface) leaves Ω unchanged to rounding; with A_l²
/// weights it would tilt (docs/method.md, "Twist and camber").
#[test]
fn invariant_under_non_uniform_refinement() {
    let m = grid(15, 5, false, strip);
    let before = least_squares_plane(&m.positions, &m.triangles).unwrap();
    let mut pos = m.positions.clone();
    let mut tris = Vec::new();
    for &[a, b, c] in &m.triangles {
        if pos[a][0] < 14.0 {
            let mut mid = |i: usize, j: usize| {
                let p: [f64; 3] = ((Vector3::from(pos[i]) + Vector3::from(pos[j])) / 2.0).into();
                pos.push(p);
                pos.len() - 1
            };
            let (ab, bc, ca) = (mid(a, b), mid(b, c), mid(c, a));
            tris.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
        } else {
            tris.push([a, b, c]);
        }
    }
    assert!(tris.len() > m.triangles.len() + 100);
    let after = least_squares_plane(&pos, &tris).unwrap();
    assert!(angle_deg(before.normal, after.normal) < 1e-9);
    for k in 0..3 {
        assert_relative_eq!(before.centroid[k], after.centroid[k], epsilon = 1e-9);
        assert_relative_eq!(before.eigenvalues[k], after.eigenvalues[k], epsilon = 1e-9);
    }
}

/// A re-triangulated plane (centre-split quads vs a diagonal split) gives the same normal.
#[test]
fn retriangulated_plane_same_normal() {
    let f = |u: f64, v: f64| [30.0 * u, 7.0 * v, 2.0 + 0.1 * 30.0 * u - 0.3 * 7.0 * v];
    let a = grid(7, 4, false, f);
    let b = {
        let (nu, nv) = (7, 4);
        let mut pos = Vec::new();
        for j in 0..nv {
            for i in 0..nu {
                pos.push(f(i as f64 / 6.0, j as f64 / 3.0));
            }
        }
        let mut tris = Vec::new();
        for j in 0..nv - 1 {
            for i in 0..nu - 1 {
                let q = [
                    j * nu + i,
                    (j + 1) * nu + i,
                    (j + 1) * nu + i + 1,
                    j * nu + i + 1,
                ];
                tris.extend([[q[0], q[1], q[2]], [q[0], q[2], q[3]]]);
            }
        }
        least_squares_plane(&pos, &tris).unwrap()
    };
    let a = least_squares_plane(&a.positions, &a.triangles).unwrap();
    assert!(angle_deg(a.normal, b.normal) < 1e-9);
}

/// A curved surface at two grid resolutions (8 × 3 and 64 × 17 quads) gives nearly the same
/// plane: the difference is the O(h²) of the flat-triangle approximation.
#[test]
fn curved_surface_two_resolutions_close() {
    let coarse = grid(9, 4, false, strip);
    let fine = grid(65, 17, false, strip);
    let a = least_squares_plane(&coarse.positions, &coarse.triangles).unwrap();
    let b = least_squares_plane(&fine.positions, &fine.triangles).unwrap();
    let d = angle_deg(a.normal, b.normal);
    assert!(d < 0.05, "normals differ by {d}°");
    // The strip's flatness is in the expected range (≈ 0.011–0.013 at 21° twist).
    assert!((0.005..0.02).contains(&b.flatness()), "{}", b.flatness());
}

/// Reversing the winding flips the normal (dorsal follows the winding) and nothing else.
#[test]
fn orientation_follows_winding() {
    let a = grid(9, 4, false, strip);
    let b = grid(9, 4, true, strip);
    let pa = least_squares_plane(&a.positions, &a.triangles).unwrap();
    let pb = least_squares_plane(&b.positions, &b.triangles).unwrap();
    assert!(pa.normal[2] > 0.0);
    for k in 0..3 {
        assert_relative_eq!(pa.normal[k], -pb.normal[k], epsilon = 1e-12);
    }
}

/// A rigid motion moves the plane with the surface and keeps its eigenvalues.
#[test]
fn rigid_motion_moves_plane() {
    let m = grid(9, 4, false, strip);
    let r = Rotation3::from_euler_angles(0.4, -1.1, 2.3);
    let t = Vector3::new(-250.0, 80.0, 1400.0);
    let moved: Vec<[f64; 3]> = m
        .positions
        .iter()
        .map(|&p| (r * Vector3::from(p) + t).into())
        .collect();
    let a = least_squares_plane(&m.positions, &m.triangles).unwrap();
    let b = least_squares_plane(&moved, &m.triangles).unwrap();
    assert!(angle_deg((r * Vector3::from(a.normal)).into(), b.normal) < 1e-9);
    for k in 0..3 {
        assert_relative_eq!(a.eigenvalues[k], b.eigenvalues[k], epsilon = 1e-9);
    }
}

#[test]
fn errors() {
    assert_eq!(
        least_squares_plane(&[[0.0; 3]; 3], &[[0, 1, 2]]),
        Err(PlaneError::NoArea)
    );
    assert!(matches!(
        least_squares_plane(&[[0.0; 3]; 3], &[[0, 1, 5]]),
        Err(PlaneError::BadIndex { vertex: 5, .. })
    ));
}

/// The same Catmull-Clark surface (a curved 5 × 3 cage, ≈ 5 mm out of plane over 32 × 8 mm)
/// tessellated at levels 1 … 4: the planes converge as O(h²) and level 2 is within 0.05° of
/// level 4 (the bound for refinement changes).
#[test]
fn subdivision_levels_agree() {
    use crate::subdiv::{Level, Refiner, Tags, tessellate::tessellate};
    let (nx, ny) = (5, 3);
    let mut control = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let (x, y) = (8.0 * i as f64, 4.0 * j as f64);
            control.push([x, y, 0.02 * x * y - 0.1 * (y - 4.0).powi(2) + 0.01 * x * x]);
        }
    }
    let mut faces = Vec::new();
    for j in 0..ny - 1 {
        for i in 0..nx - 1 {
            let v = j * nx + i;
            faces.push([v, v + 1, v + nx + 1, v + nx]);
        }
    }
    let r = Refiner::new(
        Level::new(control.len(), &faces, &Tags::default()).unwrap(),
        4,
    );
    let plane = |level| {
        let t = tessellate(&r, &control, level).unwrap();
        least_squares_plane(&t.positions, &t.triangles()).unwrap()
    };
    let p4 = plane(4);
    let d: Vec<f64> = (1..4)
        .map(|l| angle_deg(plane(l).normal, p4.normal))
        .collect();
    eprintln!("plane normal, level l vs 4, l = 1, 2, 3: {d:?} deg");
    // Measured 8.1e-2, 2.1e-2, 4.2e-3°: a ≈ 4× drop per level, the O(h²) of flat triangles
    // on a curved limit surface (the weighting itself is exact, see the refinement test).
    assert!(d[1] < 0.05, "{d:?}");
    assert!(d[1] < d[0] / 3.0 && d[2] < d[1] / 3.0, "{d:?}");
}
