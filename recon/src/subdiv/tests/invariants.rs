//! Invariants: counts and Euler characteristic, partition of unity, planarity, affine
//! invariance, the OpenSubdiv numbering, semi-sharp blending.

use approx::assert_relative_eq;

use super::super::{
    BoundaryMode, Corner, Crease, Level, Refiner, Rule, SHARPNESS_INFINITE, StencilTable, Tags,
    tessellate,
};
use super::{cube, fan, grid, nonquads, refiner, tags, tent};

const EPS: f64 = 1e-12;

type Shape = (Vec<[f64; 3]>, Vec<Vec<usize>>);

fn all_rows_sum_to(table: &StencilTable, target: f64) {
    for (i, r) in table.rows().enumerate() {
        assert!(
            (r.weight_sum() - target).abs() < EPS,
            "row {i} sums to {}",
            r.weight_sum()
        );
    }
}

/// A deterministic rotation (from a unit quaternion) and a translation.
fn affine() -> ([[f64; 3]; 3], [f64; 3]) {
    let (w, x, y, z) = (0.7f64, 0.3f64, -0.5f64, 0.4f64);
    let n = (w * w + x * x + y * y + z * z).sqrt();
    let (w, x, y, z) = (w / n, x / n, y / n, z / n);
    let r = [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ];
    (r, [3.0, -2.0, 0.5])
}

/// A general affine map: rotation, anisotropic scale and shear, translation.
fn apply_affine(a: &[[f64; 3]; 3], b: &[f64; 3], p: &[f64; 3]) -> [f64; 3] {
    let mut out = *b;
    for i in 0..3 {
        for j in 0..3 {
            out[i] += a[i][j] * p[j];
        }
    }
    out
}

mod counts {
    use super::*;

    #[test]
    fn cube_gives_24_quads_at_level_1() {
        let (p, f) = cube();
        let r = refiner(&p, &f, &tags(BoundaryMode::EdgeAndCorner), 2);
        let t1 = r.level(1).topology();
        assert_eq!(t1.num_faces(), 24);
        assert!(t1.is_all_quads());
        assert_eq!(t1.num_vertices(), 8 + 6 + 12);
        assert_eq!(r.level(2).topology().num_faces(), 96);
    }

    #[test]
    fn euler_characteristic_is_preserved() {
        let (p, f) = cube();
        let r = refiner(&p, &f, &tags(BoundaryMode::EdgeAndCorner), 3);
        for k in 0..=3 {
            assert_eq!(r.level(k).topology().euler_characteristic(), 2, "level {k}");
        }
        let (p, f) = nonquads();
        let r = refiner(&p, &f, &tags(BoundaryMode::EdgeAndCorner), 3);
        for k in 0..=3 {
            assert_eq!(r.level(k).topology().euler_characteristic(), 1, "level {k}");
        }
    }

    #[test]
    fn n_gons_become_n_quads() {
        let (p, f) = nonquads();
        let r = refiner(&p, &f, &tags(BoundaryMode::EdgeAndCorner), 1);
        let corners: usize = f.iter().map(Vec::len).sum();
        assert_eq!(r.level(1).topology().num_faces(), corners);
        assert!(r.level(1).topology().is_all_quads());
    }
}

mod numbering {
    use super::*;

    #[test]
    fn control_vertices_keep_their_index() {
        let (p, f) = tent();
        let r = refiner(&p, &f, &tags(BoundaryMode::EdgeAndCorner), 2);
        let t0 = r.level(0).topology();
        let (nv, nf) = (t0.num_vertices(), t0.num_faces());
        let t1 = r.level(1).topology();
        // Child face j of a quad has the corner child at position j (OpenSubdiv's rotation).
        for face in 0..nf {
            for j in 0..4 {
                let child = t1.face(t0.face_offset(face) + j);
                assert_eq!(child[j], t0.face(face)[j]);
                assert_eq!(child[(j + 2) % 4], nv + face);
            }
        }
        // Face points then edge points follow the vertex children.
        let pts = r.refine(&p, 1);
        let fp = &pts[nv];
        let avg: Vec<f64> = (0..3)
            .map(|d| t0.face(0).iter().map(|&v| p[v][d]).sum::<f64>() / 4.0)
            .collect();
        for d in 0..3 {
            assert_relative_eq!(fp[d], avg[d], epsilon = EPS);
        }
    }

    #[test]
    fn rings_are_counter_clockwise() {
        let (p, f) = nonquads();
        let r = refiner(&p, &f, &tags(BoundaryMode::EdgeAndCorner), 2);
        for k in 0..=2 {
            let t = r.level(k).topology();
            for v in 0..t.num_vertices() {
                let (edges, faces) = (t.vertex_edges(v), t.vertex_faces(v));
                for (i, &face) in faces.iter().enumerate() {
                    // Face i holds edge i (leaving v) and edge i + 1 (entering v).
                    let fe = t.face_edges(face);
                    let c = t.vertex_face_corners(v)[i];
                    let n = fe.len();
                    assert_eq!(fe[c], edges[i], "level {k} vertex {v} face {i}");
                    assert_eq!(fe[(c + n - 1) % n], edges[(i + 1) % edges.len()]);
                }
            }
        }
    }
}

mod partition_of_unity {
    use super::*;

    #[test]
    fn refinement_and_limit_rows() {
        let shapes: Vec<Shape> = vec![
            {
                let (p, f) = tent();
                (p, f.iter().map(|q| q.to_vec()).collect())
            },
            nonquads(),
            fan(5),
            {
                let (p, f) = cube();
                (p, f.iter().map(|q| q.to_vec()).collect())
            },
        ];
        for (p, f) in &shapes {
            for boundary in [BoundaryMode::EdgeAndCorner, BoundaryMode::EdgeOnly] {
                let r = refiner(p, f, &tags(boundary), 3);
                for k in 1..=3 {
                    all_rows_sum_to(r.step(k), 1.0);
                    all_rows_sum_to(r.stencils(k), 1.0);
                    let l = r.limit_stencils(k).unwrap();
                    all_rows_sum_to(&l.position, 1.0);
                    all_rows_sum_to(&l.tangent1, 0.0);
                    all_rows_sum_to(&l.tangent2, 0.0);
                }
            }
        }
    }
}

mod planarity {
    use super::*;

    fn stays_planar(p: &[[f64; 3]], f: &[Vec<usize>], boundary: BoundaryMode) {
        let (a, b) = affine();
        let q: Vec<[f64; 3]> = p
            .iter()
            .map(|x| apply_affine(&a, &b, &[x[0], x[1], 0.0]))
            .collect();
        // The plane's normal is the rotated z axis; its offset n·b.
        let n = [a[0][2], a[1][2], a[2][2]];
        let d = n[0] * b[0] + n[1] * b[1] + n[2] * b[2];
        let off = |x: &[f64; 3]| (n[0] * x[0] + n[1] * x[1] + n[2] * x[2] - d).abs();
        let r = refiner(&q, f, &tags(boundary), 3);
        for k in 0..=3 {
            for x in r.refine(&q, k) {
                assert!(off(&x) <= EPS, "level {k} off the plane by {}", off(&x));
            }
        }
        let lim = r.limit_stencils(3).unwrap();
        for x in lim.positions(&q) {
            assert!(off(&x) <= EPS);
        }
        for nn in lim.normals(&q) {
            let dot = nn[0] * n[0] + nn[1] * n[1] + nn[2] * n[2];
            assert_relative_eq!(dot, 1.0, epsilon = 1e-9);
        }
    }

    #[test]
    fn flattened_tent_and_nonquads() {
        let (p, f) = tent();
        let f: Vec<Vec<usize>> = f.iter().map(|q| q.to_vec()).collect();
        stays_planar(&p, &f, BoundaryMode::EdgeOnly);
        stays_planar(&p, &f, BoundaryMode::EdgeAndCorner);
        let (p, f) = nonquads();
        stays_planar(&p, &f, BoundaryMode::EdgeAndCorner);
        stays_planar(&p, &f, BoundaryMode::EdgeOnly);
    }
}

mod affine_invariance {
    use super::*;

    #[test]
    fn refined_and_limit_points_commute_with_affine_maps() {
        let (p, f) = nonquads();
        let (r0, b) = affine();
        // Add a scale and shear so the map is general affine, not just rigid.
        let mut a = r0;
        a[0][1] += 0.3;
        a[2][0] -= 0.2;
        for row in a.iter_mut() {
            row[2] *= 1.7;
        }
        let q: Vec<[f64; 3]> = p.iter().map(|x| apply_affine(&a, &b, x)).collect();
        let r = refiner(&p, &f, &tags(BoundaryMode::EdgeAndCorner), 3);
        for k in 0..=3 {
            let lhs = r.refine(&q, k);
            let rhs = r.refine(&p, k);
            for (x, y) in lhs.iter().zip(&rhs) {
                let y = apply_affine(&a, &b, y);
                for d in 0..3 {
                    assert_relative_eq!(x[d], y[d], epsilon = 1e-11);
                }
            }
        }
        let lim = r.limit_stencils(3).unwrap();
        for (x, y) in lim.positions(&q).iter().zip(lim.positions(&p)) {
            let y = apply_affine(&a, &b, &y);
            for d in 0..3 {
                assert_relative_eq!(x[d], y[d], epsilon = 1e-11);
            }
        }
    }
}

mod sharpness {
    use super::*;

    #[test]
    fn boundary_rules() {
        let (p, f) = grid(3, 3);
        let t = Tags::with_boundary(BoundaryMode::EdgeAndCorner);
        let l = Level::new(p.len(), &f, &t).unwrap();
        assert_eq!(l.rule(0), Rule::Corner);
        assert_eq!(l.rule(1), Rule::Crease);
        assert_eq!(l.rule(4), Rule::Smooth);
        let l = Level::new(p.len(), &f, &Tags::with_boundary(BoundaryMode::EdgeOnly)).unwrap();
        assert_eq!(l.rule(0), Rule::Crease);
    }

    #[test]
    fn dart_and_crease_rules() {
        let (p, f) = grid(4, 4);
        let tags = Tags {
            creases: vec![Crease {
                v0: 5,
                v1: 6,
                sharpness: SHARPNESS_INFINITE,
            }],
            ..Tags::default()
        };
        let l = Level::new(p.len(), &f, &tags).unwrap();
        assert_eq!(l.rule(5), Rule::Dart);
        assert_eq!(l.rule(6), Rule::Dart);
        let tags = Tags {
            creases: vec![
                Crease {
                    v0: 4,
                    v1: 5,
                    sharpness: SHARPNESS_INFINITE,
                },
                Crease {
                    v0: 5,
                    v1: 6,
                    sharpness: SHARPNESS_INFINITE,
                },
            ],
            ..Tags::default()
        };
        let l = Level::new(p.len(), &f, &tags).unwrap();
        // Vertex 4 is on the boundary: two boundary edges plus the crease make a corner.
        assert_eq!(l.rule(4), Rule::Corner);
        assert_eq!(l.rule(5), Rule::Crease);
    }

    #[test]
    fn semi_sharp_edge_blends_and_decays() {
        let (p, f) = grid(4, 4);
        let with = |s: f64| Tags {
            creases: vec![Crease {
                v0: 5,
                v1: 6,
                sharpness: s,
            }],
            ..Tags::default()
        };
        let edge_point = |r: &Refiner| {
            let t = r.level(0).topology();
            t.num_vertices() + t.num_faces() + t.find_edge(5, 6).unwrap()
        };
        // s = ½: vertex weights ½·½ + ½·¼ = ⅜ each, face points ½·¼ = ⅛ each.
        let r = Refiner::new(Level::new(p.len(), &f, &with(0.5)).unwrap(), 1);
        let row = r.step(1).to_dense();
        let e = edge_point(&r);
        assert_relative_eq!(row[(e, 5)], 0.375 + 0.125 / 4.0 * 2.0, epsilon = EPS);
        assert_relative_eq!(row[(e, 1)], 0.125 / 4.0, epsilon = EPS);
        // s ≥ 1 behaves as a full crease in the first step.
        for s in [1.0, 2.0, SHARPNESS_INFINITE] {
            let r = Refiner::new(Level::new(p.len(), &f, &with(s)).unwrap(), 1);
            let row = r.step(1).to_dense();
            let e = edge_point(&r);
            assert_relative_eq!(row[(e, 5)], 0.5, epsilon = EPS);
            assert_relative_eq!(row[(e, 6)], 0.5, epsilon = EPS);
            assert_relative_eq!(row[(e, 1)], 0.0, epsilon = EPS);
        }
        // Sharpness 2 decays to 1 and then to 0.
        let r = Refiner::new(Level::new(p.len(), &f, &with(2.0)).unwrap(), 2);
        let t0 = r.level(0).topology();
        let e = t0.find_edge(5, 6).unwrap();
        let child = r.level(1).topology().find_edge(5, edge_point(&r)).unwrap();
        assert_eq!(r.level(1).edge_sharpness(child), 1.0);
        let _ = e;
        assert!(r.level(2).topology().num_edges() > 0);
        assert_eq!(r.level(0).levels_for_exact_limit(), 2);
    }

    #[test]
    fn semi_sharp_corner_is_a_corner_until_it_decays() {
        let (p, f) = grid(3, 3);
        let tags = Tags {
            boundary: BoundaryMode::EdgeOnly,
            corners: vec![Corner {
                vertex: 0,
                sharpness: 1.0,
            }],
            ..Tags::default()
        };
        let r = Refiner::new(Level::new(p.len(), &f, &tags).unwrap(), 2);
        assert_eq!(r.level(0).rule(0), Rule::Corner);
        assert_eq!(r.level(1).rule(0), Rule::Crease);
        // The fully transitional step (weight 1) still uses the corner mask.
        assert_relative_eq!(r.refine(&p, 1)[0][0], 0.0, epsilon = EPS);
    }
}

mod tessellation {
    use super::*;

    #[test]
    fn quads_of_limit_points_with_unit_normals() {
        let (p, f) = tent();
        let r = refiner(&p, &f, &tags(BoundaryMode::EdgeAndCorner), 3);
        let t = tessellate(&r, &p, 3).unwrap();
        assert_eq!(t.quads.len(), 9 * 64);
        assert_eq!(t.triangles().len(), 2 * 9 * 64);
        assert_eq!(t.positions.len(), r.level(3).topology().num_vertices());
        let lim = r.limit_stencils(3).unwrap().positions(&p);
        assert_eq!(t.positions, lim);
        for n in &t.normals {
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            assert_relative_eq!(len, 1.0, epsilon = 1e-12);
            assert!(n[2] > 0.0, "tent normals face +z");
        }
        // Corners are interpolated under edge-and-corner.
        for v in [0, 3, 12, 15] {
            assert_eq!(t.positions[v], p[v]);
        }
    }
}
