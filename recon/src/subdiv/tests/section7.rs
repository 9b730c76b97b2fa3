//! Numeric checks of OpenSubdiv's Catmull-Clark rules (docs/method.md, "Subdivision
//! surfaces"), exact rational values, each to 1e-12.

use approx::assert_relative_eq;

use super::super::{BoundaryMode, Level, limit_masks, subdominant_eigenvalue};
use super::{cube, fan, grid, heights, refiner, tags};

const EPS: f64 = 1e-12;

/// Check 1: regular interior limit mask and convergence on a 5×5 grid with a unit bump.
mod regular_interior {
    use super::*;

    fn bumped() -> (Vec<[f64; 3]>, Vec<[usize; 4]>) {
        let (mut p, f) = grid(5, 5);
        p[2 * 5 + 2][2] = 1.0;
        (p, f)
    }

    #[test]
    fn limit_is_the_tensor_b_spline_mask() {
        let (p, f) = bumped();
        let r = refiner(&p, &f, &tags(BoundaryMode::EdgeAndCorner), 0);
        let lim = r.limit_stencils(0).unwrap().positions(&p);
        assert_relative_eq!(lim[2 * 5 + 2][2], 4.0 / 9.0, epsilon = EPS);
        assert_relative_eq!(lim[5 + 2][2], 1.0 / 9.0, epsilon = EPS); // (2, 1)
        assert_relative_eq!(lim[2 * 5 + 1][2], 1.0 / 9.0, epsilon = EPS); // (1, 2)
        assert_relative_eq!(lim[5 + 1][2], 1.0 / 36.0, epsilon = EPS); // (1, 1)
    }

    #[test]
    fn centre_converges_at_rate_one_quarter() {
        let (p, f) = bumped();
        let r = refiner(&p, &f, &tags(BoundaryMode::EdgeAndCorner), 3);
        let expected = [1.0, 9.0 / 16.0, 121.0 / 256.0, 1849.0 / 4096.0];
        for (k, &z) in expected.iter().enumerate() {
            let zk = r.refine(&p, k)[12][2];
            assert_relative_eq!(zk, z, epsilon = EPS);
            let formula = 4.0 / 9.0
                + (4.0 / 9.0) * 4f64.powi(-(k as i32))
                + (1.0 / 9.0) * 16f64.powi(-(k as i32));
            assert_relative_eq!(zk, formula, epsilon = EPS);
        }
    }
}

/// Check 2: the boundary (crease) rule under edge-only.
mod boundary_crease {
    use super::*;

    fn bumped() -> (Vec<[f64; 3]>, Vec<[usize; 4]>) {
        let (mut p, f) = grid(5, 5);
        p[2][2] = 1.0; // (2, 0)
        (p, f)
    }

    #[test]
    fn limit_weights() {
        let (p, f) = bumped();
        let r = refiner(&p, &f, &tags(BoundaryMode::EdgeOnly), 0);
        let lim = r.limit_stencils(0).unwrap().positions(&p);
        assert_relative_eq!(lim[2][2], 2.0 / 3.0, epsilon = EPS);
        assert_relative_eq!(lim[1][2], 1.0 / 6.0, epsilon = EPS);
        assert_relative_eq!(lim[3][2], 1.0 / 6.0, epsilon = EPS);
        assert_relative_eq!(lim[5 + 2][2], 1.0 / 9.0, epsilon = EPS); // (2, 1)
    }

    #[test]
    fn boundary_vertex_converges() {
        let (p, f) = bumped();
        let r = refiner(&p, &f, &tags(BoundaryMode::EdgeOnly), 3);
        for (k, z) in [1.0, 0.75, 11.0 / 16.0, 43.0 / 64.0]
            .into_iter()
            .enumerate()
        {
            assert_relative_eq!(r.refine(&p, k)[2][2], z, epsilon = EPS);
        }
    }

    #[test]
    fn limit_at_level_two_is_invariant() {
        let (p, f) = bumped();
        let r = refiner(&p, &f, &tags(BoundaryMode::EdgeOnly), 2);
        let lim = r.limit_stencils(2).unwrap().positions(&p);
        assert_relative_eq!(lim[5 + 2][2], 1.0 / 9.0, epsilon = EPS);
        assert_relative_eq!(lim[2][2], 2.0 / 3.0, epsilon = EPS);
    }
}

/// Check 3: a single unit quad under both boundary modes.
mod single_quad {
    use super::*;

    fn quad() -> (Vec<[f64; 3]>, Vec<[usize; 4]>) {
        grid(2, 2)
    }

    /// The level-1 point of edge (0, 1), i.e. from (0,0) to (1,0).
    fn edge_point(r: &super::super::super::Refiner) -> usize {
        let t = r.level(0).topology();
        t.num_vertices() + t.num_faces() + t.find_edge(0, 1).unwrap()
    }

    #[test]
    fn edge_only_rounds_the_corners() {
        let (p, f) = quad();
        let r = refiner(&p, &f, &tags(BoundaryMode::EdgeOnly), 1);
        let lim0 = r.limit_stencils(0).unwrap().positions(&p);
        assert_relative_eq!(lim0[0][0], 1.0 / 6.0, epsilon = EPS);
        assert_relative_eq!(lim0[0][1], 1.0 / 6.0, epsilon = EPS);
        let lim1 = r.limit_stencils(1).unwrap().positions(&p);
        let m = lim1[edge_point(&r)];
        assert_relative_eq!(m[0], 0.5, epsilon = EPS);
        assert_relative_eq!(m[1], 1.0 / 24.0, epsilon = EPS);
        assert_relative_eq!(m[2], 0.0, epsilon = EPS);
    }

    #[test]
    fn edge_and_corner_pins_the_corners() {
        let (p, f) = quad();
        let r = refiner(&p, &f, &tags(BoundaryMode::EdgeAndCorner), 1);
        let lim0 = r.limit_stencils(0).unwrap().positions(&p);
        assert_relative_eq!(lim0[0][0], 0.0, epsilon = EPS);
        assert_relative_eq!(lim0[0][1], 0.0, epsilon = EPS);
        let lim1 = r.limit_stencils(1).unwrap().positions(&p);
        let m = lim1[edge_point(&r)];
        assert_relative_eq!(m[0], 0.5, epsilon = EPS);
        assert_relative_eq!(m[1], 0.0, epsilon = EPS);
    }
}

/// Check 4: extraordinary vertices (the cube, valence 3) and the general masks.
mod extraordinary {
    use super::*;

    #[test]
    fn cube_corner_limit_and_convergence() {
        let (p, f) = cube();
        let r = refiner(&p, &f, &tags(BoundaryMode::EdgeAndCorner), 4);
        let expected = [
            0.5,
            5.0 / 18.0,
            55.0 / 216.0,
            325.0 / 1296.0,
            1945.0 / 7776.0,
        ];
        // Vertex 7 is (+½, +½, +½).
        for (k, &x) in expected.iter().enumerate() {
            for c in r.refine(&p, k)[7] {
                assert_relative_eq!(c, x, epsilon = EPS);
            }
        }
        for k in 0..=4 {
            for c in r.limit_stencils(k).unwrap().positions(&p)[7] {
                assert_relative_eq!(c, 0.25, epsilon = EPS);
            }
        }
    }

    #[test]
    fn cube_face_centre_limit() {
        let (p, f) = cube();
        let r = refiner(&p, &f, &tags(BoundaryMode::EdgeAndCorner), 1);
        let lim = r.limit_stencils(1).unwrap().positions(&p);
        let top_face_point = 8 + 1; // face 1 is z = +½
        assert_relative_eq!(lim[top_face_point][2], 34.0 / 81.0, epsilon = EPS);
        assert_relative_eq!(lim[top_face_point][0], 0.0, epsilon = EPS);
        assert_relative_eq!(lim[top_face_point][1], 0.0, epsilon = EPS);
    }

    #[test]
    fn valence_three_mask() {
        let (p, f) = cube();
        let level = Level::new(p.len(), &f, &tags(BoundaryMode::EdgeAndCorner)).unwrap();
        let row = limit_masks(&level, 0).unwrap().position.to_dense();
        // Vertex 7: neighbours 3, 5, 6; opposite corners 1, 2, 4.
        assert_relative_eq!(row[(7, 7)], 3.0 / 8.0, epsilon = EPS);
        for e in [3, 5, 6] {
            assert_relative_eq!(row[(7, e)], 1.0 / 6.0, epsilon = EPS);
        }
        for d in [1, 2, 4] {
            assert_relative_eq!(row[(7, d)], 1.0 / 24.0, epsilon = EPS);
        }
    }

    #[test]
    fn valence_five_and_six_masks() {
        for (n, v, e, d) in [
            (3, 3.0 / 8.0, 1.0 / 6.0, 1.0 / 24.0),
            (5, 0.5, 2.0 / 25.0, 1.0 / 50.0),
            (6, 6.0 / 11.0, 2.0 / 33.0, 1.0 / 66.0),
        ] {
            let (p, f) = fan(n);
            let level = Level::new(p.len(), &f, &tags(BoundaryMode::EdgeAndCorner)).unwrap();
            let m = limit_masks(&level, 0).unwrap().position.to_dense();
            assert_relative_eq!(m[(0, 0)], v, epsilon = EPS);
            for i in 0..n {
                assert_relative_eq!(m[(0, 1 + 2 * i)], e, epsilon = EPS);
                assert_relative_eq!(m[(0, 2 + 2 * i)], d, epsilon = EPS);
            }
        }
    }

    #[test]
    fn subdominant_eigenvalues() {
        assert_relative_eq!(subdominant_eigenvalue(3), 0.410097, epsilon = 1e-6);
        assert_relative_eq!(subdominant_eigenvalue(4), 0.5, epsilon = EPS);
        assert_relative_eq!(subdominant_eigenvalue(5), 0.549988, epsilon = 1e-6);
    }
}

/// Check 6: tangent masks on a planar unit grid.
mod tangents {
    use super::*;

    #[test]
    fn regular_interior_is_twelve_times_the_derivative() {
        // 3×3 vertices centred on the origin; face 0 is the +x +y quadrant, so ring edge 0
        // points along +x and edge 1 along +y.
        let p: Vec<[f64; 3]> = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
            [-1.0, 1.0, 0.0],
            [-1.0, 0.0, 0.0],
            [-1.0, -1.0, 0.0],
            [0.0, -1.0, 0.0],
            [1.0, -1.0, 0.0],
        ];
        let f = vec![[0, 1, 2, 3], [0, 3, 4, 5], [0, 5, 6, 7], [0, 7, 8, 1]];
        let r = refiner(&p, &f, &tags(BoundaryMode::EdgeAndCorner), 0);
        let s = r.limit_stencils(0).unwrap();
        let t1 = s.tangent1.apply(&p)[0];
        let t2 = s.tangent2.apply(&p)[0];
        for d in 0..3 {
            assert_relative_eq!(t1[d], [12.0, 0.0, 0.0][d], epsilon = EPS);
            assert_relative_eq!(t2[d], [0.0, 12.0, 0.0][d], epsilon = EPS);
        }
        let n = s.normals(&p)[0];
        assert_relative_eq!(n[2], 1.0, epsilon = EPS);
    }

    #[test]
    fn regular_boundary() {
        // Vertex 0 at the origin on y = 0, interior at y > 0, leading edge toward +x.
        let p: Vec<[f64; 3]> = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
            [-1.0, 1.0, 0.0],
            [-1.0, 0.0, 0.0],
        ];
        let f = vec![[0, 1, 2, 3], [5, 0, 3, 4]];
        let r = refiner(&p, &f, &tags(BoundaryMode::EdgeAndCorner), 0);
        let s = r.limit_stencils(0).unwrap();
        let t1 = s.tangent1.apply(&p)[0];
        let t2 = s.tangent2.apply(&p)[0];
        for d in 0..3 {
            assert_relative_eq!(t1[d], [1.0, 0.0, 0.0][d], epsilon = EPS);
            assert_relative_eq!(t2[d], [0.0, 1.0, 0.0][d], epsilon = EPS);
        }
        assert_relative_eq!(s.normals(&p)[0][2], 1.0, epsilon = EPS);
    }
}

/// Check 7: the limit mask at level 0 equals the limit mask at level k of the refined points.
mod limit_level_consistency {
    use super::*;

    fn check(p: &[[f64; 3]], f: &[[usize; 4]], boundary: BoundaryMode) {
        let r = refiner(p, f, &tags(boundary), 3);
        let l0 = r.limit_stencils(0).unwrap();
        let pos0 = l0.positions(p);
        let nrm0 = l0.normals(p);
        for k in 1..=3 {
            let lk = r.limit_stencils(k).unwrap();
            let pos = lk.positions(p);
            let nrm = lk.normals(p);
            for v in 0..p.len() {
                for d in 0..3 {
                    assert_relative_eq!(pos[v][d], pos0[v][d], epsilon = EPS);
                    assert_relative_eq!(nrm[v][d], nrm0[v][d], epsilon = 1e-10);
                }
            }
        }
    }

    #[test]
    fn cube() {
        let (p, f) = super::cube();
        check(&p, &f, BoundaryMode::EdgeAndCorner);
    }

    #[test]
    fn tent_both_modes() {
        let (p, f) = super::super::tent();
        check(&p, &f, BoundaryMode::EdgeAndCorner);
        check(&p, &f, BoundaryMode::EdgeOnly);
    }

    #[test]
    fn heights_on_a_grid() {
        // Random-ish heights on a 5×4 grid.
        let (mut p, f) = grid(5, 4);
        for (i, q) in p.iter_mut().enumerate() {
            q[2] = ((i * 37 % 11) as f64 - 5.0) / 7.0;
        }
        check(&p, &f, BoundaryMode::EdgeOnly);
        let r = refiner(&p, &f, &tags(BoundaryMode::EdgeOnly), 2);
        let z0 = r.limit_stencils(0).unwrap().position.apply(&heights(&p));
        let z2 = r.limit_stencils(2).unwrap().position.apply(&heights(&p));
        for v in 0..p.len() {
            assert_relative_eq!(z0[v][0], z2[v][0], epsilon = EPS);
        }
    }
}
