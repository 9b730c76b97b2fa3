use super::*;
use crate::testutil;
use approx::assert_relative_eq;

fn setup() -> (Vec<Dlt>, Vec<Vector3<f64>>) {
    let dlts: Vec<Dlt> = testutil::three_cameras().iter().map(|c| c.dlt()).collect();
    (dlts, testutil::cube_rig(40, 7))
}

/// Clicks of point `i` across cameras, from `clicks[cam][i]`.
fn views(clicks: &[Vec<Option<Vector2<f64>>>], i: usize) -> Vec<Option<Vector2<f64>>> {
    clicks.iter().map(|c| c[i]).collect()
}

mod triangulate_point {
    use super::*;

    #[test]
    fn noise_free_is_exact_in_both_modes() {
        let (dlts, pts) = setup();
        let clicks = testutil::clicks(&dlts, &pts, 0.0, 1);
        for mode in [Mode::Dltdv, Mode::Optimal] {
            for (i, x) in pts.iter().enumerate() {
                let t = triangulate_point(&dlts, &views(&clicks, i), mode).unwrap();
                // Normal equations of rows ~1e1 with cond ~1e3: ~1e-10 mm at 75 mm.
                assert_relative_eq!(t.xyz(), *x, epsilon = 1e-8);
                assert!(t.residual_px < 1e-9, "{}", t.residual_px);
                assert_eq!(t.camera_count, 3);
                assert_eq!(t.reprojections.len(), 3);
            }
        }
    }

    #[test]
    fn two_cameras_residual_has_one_dof() {
        let (dlts, pts) = setup();
        let clicks = testutil::clicks(&dlts, &pts, 0.5, 2);
        let mut v = views(&clicks, 3);
        v[1] = None;
        let t = triangulate_point(&dlts, &v, Mode::Dltdv).unwrap();
        let sum: f64 = t.reprojections.iter().map(|r| r.error_px.powi(2)).sum();
        // 2n − 3 = 1 for two cameras.
        assert_relative_eq!(t.residual_px, sum.sqrt(), epsilon = 1e-12);
        assert_eq!(t.camera_count, 2);
        assert!(t.outlier.is_none());
    }

    #[test]
    fn optimal_lowers_reprojection_error() {
        let (dlts, pts) = setup();
        let clicks = testutil::clicks(&dlts, &pts, 0.5, 3);
        for i in 0..pts.len() {
            let v = views(&clicks, i);
            let a = triangulate_point(&dlts, &v, Mode::Dltdv).unwrap();
            let b = triangulate_point(&dlts, &v, Mode::Optimal).unwrap();
            // LM from the linear start can only go down (it accepts no step that raises the cost).
            assert!(b.residual_px <= a.residual_px + 1e-12);
        }
    }

    #[test]
    fn flags_a_gross_misclick() {
        let (dlts, pts) = setup();
        let clicks = testutil::clicks(&dlts, &pts, 0.2, 4);
        let mut v = views(&clicks, 10);
        v[2] = v[2].map(|p| p + Vector2::new(25.0, -15.0));
        for mode in [Mode::Dltdv, Mode::Optimal] {
            let t = triangulate_point(&dlts, &v, mode).unwrap();
            let o = t.outlier.expect("an outlier camera");
            assert_eq!(o.camera, 2);
            assert!(o.residual_without_px < 1.0 && t.residual_px > 5.0);
        }
    }

    #[test]
    fn rejects_bad_input() {
        let (dlts, pts) = setup();
        let clicks = testutil::clicks(&dlts, &pts, 0.0, 1);
        let mut v = views(&clicks, 0);
        assert_eq!(
            triangulate_point(&dlts[..2], &v, Mode::Dltdv),
            Err(TriangulateError::MismatchedCounts {
                cameras: 2,
                clicks: 3
            })
        );
        v[0] = None;
        v[1] = None;
        assert_eq!(
            triangulate_point(&dlts, &v, Mode::Dltdv),
            Err(TriangulateError::TooFewViews { got: 1 })
        );
        let mut w = views(&clicks, 0);
        w[1] = Some(Vector2::new(f64::INFINITY, 3.0));
        let e = triangulate_point(&dlts, &w, Mode::Optimal).unwrap_err();
        assert!(matches!(e, TriangulateError::NonFinite { camera: 1, .. }));
        assert!(e.to_string().contains("cam2"));
        // The same camera twice: both rays coincide, no unique point.
        let same = [dlts[0], dlts[0]];
        let p = dlts[0].project(&pts[0]);
        assert_eq!(
            triangulate_point(&same, &[p, p], Mode::Dltdv),
            Err(TriangulateError::Degenerate { cameras: 2 })
        );
    }
}

mod epipolar_line {
    use super::*;

    #[test]
    fn passes_through_the_true_click() {
        let (dlts, pts) = setup();
        for x in &pts {
            for j in 0..3 {
                for k in 0..3 {
                    if j == k {
                        continue;
                    }
                    let uj = dlts[j].project(x).unwrap();
                    let uk = dlts[k].project(x).unwrap();
                    let line = epipolar_line(&dlts[j], &dlts[k], &uj).unwrap();
                    assert_relative_eq!(line.a.hypot(line.b), 1.0, epsilon = 1e-12);
                    // F is built from products of ~1e4 entries; 1e-6 px is far below a click.
                    assert!(
                        line.distance_px(&uk).abs() < 1e-6,
                        "{}",
                        line.distance_px(&uk)
                    );
                }
            }
        }
    }

    #[test]
    fn fundamental_is_rank_two() {
        let (dlts, _) = setup();
        let f = fundamental_matrix(&dlts[0], &dlts[1]).unwrap();
        let s = f.singular_values();
        assert!(s.min() / s.max() < 1e-12);
    }
}

/// DLTdv7's own output on the real cave-bats recording: our `dltdv` mode reproduces xyzpts and
/// xyzres to 1e-5 for every one of the 606 point-frames (the files print `%.6f`, so ≤ 5e-7 is
/// the floor), and `optimal` mode stays close while never raising the residual.
mod cave_bats {
    use super::*;
    use crate::formats::coefs::parse_coefs;
    use crate::formats::points::{parse_xypts, parse_xyzpts, parse_xyzres};
    use testutil::CAVE_BATS_PREFIX as P;

    #[test]
    fn reproduces_dltdv7_xyzpts_and_xyzres() {
        let (Some(c), Some(xy), Some(xyz), Some(res)) = (
            testutil::cave_bats("wand_dltCoefs_round4.csv"),
            testutil::cave_bats(&format!("{P}xypts.csv")),
            testutil::cave_bats(&format!("{P}xyzpts.csv")),
            testutil::cave_bats(&format!("{P}xyzres.csv")),
        ) else {
            return;
        };
        let dlts = parse_coefs(&c).unwrap();
        let (xy, _) = parse_xypts(&xy).unwrap();
        let (xyz, _) = parse_xyzpts(&xyz).unwrap();
        let (res, _) = parse_xyzres(&res).unwrap();
        let mut views = vec![None; dlts.len()];
        let (mut count, mut max_xyz, mut max_res, mut max_opt_shift) = (0, 0.0f64, 0.0f64, 0.0f64);
        for f in 0..xy.frames() {
            for p in 0..xy.names.len() {
                xy.views_into(f, p, &mut views);
                let expect = xyz.get(f, p);
                let seen = views.iter().flatten().count();
                if seen < 2 {
                    assert!(
                        expect.is_none(),
                        "frame {f} point {p}: DLTdv has xyz from {seen} camera"
                    );
                    continue;
                }
                let t = triangulate_point(&dlts, &views, Mode::Dltdv).unwrap();
                let e = expect.expect("DLTdv reconstructed every point seen twice");
                max_xyz = max_xyz.max((t.xyz() - e).amax());
                max_res = max_res.max((t.residual_px - res.table.get(f, p)).abs());
                let o = triangulate_point(&dlts, &views, Mode::Optimal).unwrap();
                assert!(o.residual_px <= t.residual_px + 1e-9);
                max_opt_shift = max_opt_shift.max((o.xyz() - t.xyz()).norm());
                count += 1;
            }
        }
        eprintln!(
            "cave bats: {count} point-frames, max |Δxyz| {max_xyz:.2e}, max |Δxyzres| {max_res:.2e}, optimal moves ≤ {max_opt_shift:.3e}"
        );
        assert_eq!(count, 606);
        assert!(max_xyz <= 1e-5, "{max_xyz}");
        assert!(max_res <= 1e-5, "{max_res}");
    }
}
