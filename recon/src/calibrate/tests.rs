use super::*;
use crate::testutil::{self, TrueCamera};
use approx::assert_relative_eq;

/// Cameras, rig and clicks[cam][point].
type Scene = (
    Vec<TrueCamera>,
    Vec<Vector3<f64>>,
    Vec<Vec<Option<Vector2<f64>>>>,
);

fn setup(noise_px: f64, seed: u64) -> Scene {
    let cams = testutil::three_cameras();
    let dlts: Vec<Dlt> = cams.iter().map(|c| c.dlt()).collect();
    let rig = testutil::cube_rig(40, 11);
    let clicks = testutil::clicks(&dlts, &rig, noise_px, seed);
    (cams, rig, clicks)
}

mod calibrate {
    use super::*;

    #[test]
    fn noise_free_recovers_k_r_c() {
        let (cams, rig, clicks) = setup(0.0, 0);
        for solver in [Solver::Normalized, Solver::Dltdv] {
            let cal = super::super::calibrate(&rig, &clicks, solver).unwrap();
            // Exact data: the residual is rounding alone. Normalised rows (cond ~3) keep it at
            // ~1e-12 px; DLTdv's unnormalised rows (cond ~1e8 here) lose ~8 digits more.
            let tol = if solver == Solver::Normalized {
                1e-9
            } else {
                1e-7
            };
            for (truth, rep) in cams.iter().zip(&cal.report.cameras) {
                assert!(
                    rep.dltdv_residual_px < tol,
                    "{solver:?} {}",
                    rep.dltdv_residual_px
                );
                assert!(
                    rep.mean_reprojection_px < tol,
                    "{solver:?} {}",
                    rep.mean_reprojection_px
                );
                let d = rep.decomposition.unwrap();
                // Centre and rotation from an RQ of coefficients solved in double precision
                // with cond ~1e4–1e8: ~1e-7 relative.
                for i in 0..3 {
                    assert_relative_eq!(d.centre_mm[i], truth.c[i], epsilon = 1e-5);
                    for j in 0..3 {
                        assert_relative_eq!(d.rotation[i][j], truth.r[(i, j)], epsilon = 1e-8);
                    }
                }
                assert_relative_eq!(d.focal_u_px, truth.k[(0, 0)], epsilon = 1e-5);
                assert_relative_eq!(d.focal_v_px, truth.k[(1, 1)], epsilon = 1e-5);
                assert_relative_eq!(d.skew_px, truth.k[(0, 1)], epsilon = 1e-5);
                assert_relative_eq!(d.principal_point_px[0], truth.k[(0, 2)], epsilon = 1e-5);
                assert_relative_eq!(d.principal_point_px[1], truth.k[(1, 2)], epsilon = 1e-5);
            }
            assert!(cal.report.rig.max_mm < 1e-8, "{:?}", cal.report.rig);
        }
    }

    /// The accuracy scenario: 0.3 px click noise on the three-camera 7700 px rig
    /// must leave the rig's 3D discrepancy below 0.1 mm (the paper reports 0.14 mm).
    #[test]
    fn noisy_rig_discrepancy_below_a_tenth_mm() {
        let (_, rig, clicks) = setup(0.3, 2026);
        for solver in [Solver::Normalized, Solver::Dltdv] {
            let cal = super::super::calibrate(&rig, &clicks, solver).unwrap();
            let r = &cal.report.rig;
            eprintln!(
                "{solver:?}: rig discrepancy {:.4} ± {:.4} mm (max {:.4}), DLTdv residuals {:?} px",
                r.mean_mm,
                r.sd_mm,
                r.max_mm,
                cal.report
                    .cameras
                    .iter()
                    .map(|c| (c.dltdv_residual_px * 1e3).round() / 1e3)
                    .collect::<Vec<_>>()
            );
            assert_eq!(r.points_used, 40);
            assert!(r.mean_mm < 0.1, "{solver:?}: {r:?}");
            for c in &cal.report.cameras {
                // With 2N − 11 = 69 dof the residual is ≈ 0.3·sqrt(69/80) ≈ 0.28 px.
                assert!(
                    c.dltdv_residual_px > 0.2 && c.dltdv_residual_px < 0.4,
                    "{}",
                    c.dltdv_residual_px
                );
                // Leave-one-out errors exceed in-sample ones on average.
                let loo: Vec<f64> = c.leave_one_out_px.iter().flatten().copied().collect();
                assert_eq!(loo.len(), 40);
                assert!(loo.iter().sum::<f64>() / 40.0 > c.mean_reprojection_px);
            }
        }
    }

    #[test]
    fn normalized_is_no_worse_than_dltdv_in_reprojection() {
        let (_, rig, clicks) = setup(0.3, 99);
        let a = super::super::calibrate(&rig, &clicks, Solver::Normalized).unwrap();
        let b = super::super::calibrate(&rig, &clicks, Solver::Dltdv).unwrap();
        for (x, y) in a.report.cameras.iter().zip(&b.report.cameras) {
            // LM minimises exactly this sum; the linear solve minimises an algebraic one.
            assert!(x.dltdv_residual_px <= y.dltdv_residual_px + 1e-12);
        }
    }

    #[test]
    fn report_round_trips_through_json() {
        let (_, rig, mut clicks) = setup(0.3, 5);
        clicks[1][3] = None;
        let cal = super::super::calibrate(&rig, &clicks, Solver::Normalized).unwrap();
        assert!(cal.report.cameras[1].points[3].is_none());
        assert!(cal.report.cameras[1].leave_one_out_px[3].is_none());
        assert_eq!(cal.report.cameras[1].points_used, 39);
        let json = serde_json::to_string(&cal).unwrap();
        let back: Calibration = serde_json::from_str(&json).unwrap();
        assert_eq!(back, cal);
    }
}

mod rejections {
    use super::super::calibrate as cal;
    use super::*;

    #[test]
    fn too_few_points_names_the_camera() {
        let (_, rig, mut clicks) = setup(0.0, 0);
        for p in clicks[2].iter_mut().skip(5) {
            *p = None;
        }
        let e = cal(&rig, &clicks, Solver::Normalized).unwrap_err();
        assert_eq!(e, CalibrateError::TooFewPoints { camera: 2, got: 5 });
        assert_eq!(e.to_string(), "cam3: 5 points seen, at least 6 are needed");
    }

    #[test]
    fn coplanar_and_collinear() {
        let dlts: Vec<Dlt> = testutil::three_cameras().iter().map(|c| c.dlt()).collect();
        let plane: Vec<Vector3<f64>> = (0..12)
            .map(|i| Vector3::new((i % 4) as f64 * 30.0, (i / 4) as f64 * 40.0, 0.0))
            .collect();
        let clicks = testutil::clicks(&dlts, &plane, 0.0, 0);
        for solver in [Solver::Normalized, Solver::Dltdv] {
            assert!(matches!(
                cal(&plane, &clicks, solver),
                Err(CalibrateError::Coplanar { camera: 0, .. })
            ));
        }
        let line: Vec<Vector3<f64>> = (0..8)
            .map(|i| Vector3::new(1.0, 2.0, 3.0) * i as f64)
            .collect();
        let clicks = testutil::clicks(&dlts, &line, 0.0, 0);
        assert!(matches!(
            cal(&line, &clicks, Solver::Normalized),
            Err(CalibrateError::Collinear { camera: 0, .. })
        ));
    }

    #[test]
    fn non_finite_and_mismatched() {
        let (_, mut rig, mut clicks) = setup(0.0, 0);
        clicks[1][4] = Some(Vector2::new(f64::INFINITY, 1.0));
        let e = cal(&rig, &clicks, Solver::Normalized).unwrap_err();
        assert!(matches!(
            e,
            CalibrateError::NonFiniteClick {
                camera: 1,
                point: 4,
                ..
            }
        ));
        clicks[1][4] = Some(Vector2::new(f64::NAN, 1.0));
        assert!(matches!(
            cal(&rig, &clicks, Solver::Normalized),
            Err(CalibrateError::NonFiniteClick {
                camera: 1,
                point: 4,
                ..
            })
        ));
        clicks[1][4] = None;
        rig[7].y = f64::NAN;
        let e = cal(&rig, &clicks, Solver::Dltdv).unwrap_err();
        assert!(matches!(e, CalibrateError::NonFiniteRig { point: 7, .. }));
        assert!(e.to_string().starts_with("rig point 8"));
        rig[7].y = 0.0;
        clicks[2].pop();
        assert_eq!(
            cal(&rig, &clicks, Solver::Dltdv),
            Err(CalibrateError::MismatchedCounts {
                camera: 2,
                rig: 40,
                clicks: 39
            })
        );
        assert_eq!(
            cal(&rig, &[], Solver::Dltdv),
            Err(CalibrateError::NoCameras)
        );
    }

    #[test]
    fn identical_clicks_are_ill_conditioned() {
        let (_, rig, mut clicks) = setup(0.0, 0);
        for p in clicks[0].iter_mut() {
            *p = Some(Vector2::new(300.0, 200.0));
        }
        assert!(matches!(
            cal(&rig, &clicks, Solver::Normalized),
            Err(CalibrateError::IllConditioned { camera: 0, .. })
        ));
    }
}
