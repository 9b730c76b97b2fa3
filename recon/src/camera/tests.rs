use super::*;
use approx::assert_relative_eq;

/// A camera 1500 mm down the −Z axis looking at the origin, f = 7700 px, centre (512, 512).
fn camera() -> (Matrix3<f64>, Matrix3<f64>, Vector3<f64>) {
    let k = Matrix3::new(7700.0, 0.0, 512.0, 0.0, 7700.0, 512.0, 0.0, 0.0, 1.0);
    (k, Matrix3::identity(), Vector3::new(0.0, 0.0, -1500.0))
}

/// A general camera: skewed, non-square pixels, rotated about all three axes.
fn oblique() -> (Matrix3<f64>, Matrix3<f64>, Vector3<f64>) {
    let k = Matrix3::new(7650.0, 3.5, 640.2, 0.0, 7720.0, 497.9, 0.0, 0.0, 1.0);
    let r = nalgebra::Rotation3::from_euler_angles(0.3, -0.5, 1.1).into_inner();
    // Centre 1500 mm from the origin along the camera's −z axis, so the origin is in front.
    let c = -1500.0 * r.row(2).transpose();
    (k, r, c)
}

mod pinhole {
    use super::*;

    #[test]
    fn projects_like_k_r_c() {
        let (k, r, c) = camera();
        let dlt = Dlt::from_pinhole(&k, &r, &c);
        let x = Vector3::new(10.0, -5.0, 20.0);
        let uv = dlt.project(&x).unwrap();
        let z = x.z - c.z;
        // Relative error of a few f64 operations on values ~500 px: 1e-9 px is generous.
        assert_relative_eq!(uv.x, 512.0 + 7700.0 * x.x / z, epsilon = 1e-9);
        assert_relative_eq!(uv.y, 512.0 + 7700.0 * x.y / z, epsilon = 1e-9);
    }

    #[test]
    fn matrix_round_trips() {
        let (k, r, c) = camera();
        let dlt = Dlt::from_pinhole(&k, &r, &c);
        assert_eq!(Dlt::from_matrix(&dlt.matrix()), dlt);
    }
}

mod jacobian {
    use super::*;

    #[test]
    fn matches_central_differences() {
        let (k, r, c) = oblique();
        let dlt = Dlt::from_pinhole(&k, &r, &c);
        let x = Vector3::new(12.0, -30.0, 45.0);
        let (uv, j) = dlt.project_with_jacobian(&x).unwrap();
        assert_relative_eq!(uv, dlt.project(&x).unwrap(), epsilon = 1e-12);
        let h = 1e-4;
        for i in 0..3 {
            let mut dx = Vector3::zeros();
            dx[i] = h;
            let d = (dlt.project(&(x + dx)).unwrap() - dlt.project(&(x - dx)).unwrap()) / (2.0 * h);
            // Central differences: truncation O(h²·u''') ≈ 1e-8·5 px/mm, rounding ≈ 1e-16·500/1e-4.
            assert_relative_eq!(d, j.column(i).into_owned(), epsilon = 1e-6);
        }
    }
}

mod decompose {
    use super::*;

    #[test]
    fn recovers_k_r_c() {
        let (k, r, c) = oblique();
        let d = Dlt::from_pinhole(&k, &r, &c).decompose().unwrap();
        // The RQ and the centre solve lose a few ulps times the condition of M (~1e4).
        for i in 0..3 {
            assert_relative_eq!(d.centre_mm[i], c[i], epsilon = 1e-8);
            for j in 0..3 {
                assert_relative_eq!(d.rotation[i][j], r[(i, j)], epsilon = 1e-10);
            }
        }
        assert_relative_eq!(d.focal_u_px, 7650.0, epsilon = 1e-7);
        assert_relative_eq!(d.focal_v_px, 7720.0, epsilon = 1e-7);
        assert_relative_eq!(d.skew_px, 3.5, epsilon = 1e-7);
        assert_relative_eq!(d.principal_point_px[0], 640.2, epsilon = 1e-7);
        assert_relative_eq!(d.principal_point_px[1], 497.9, epsilon = 1e-7);
        assert_relative_eq!(d.aspect_ratio, 7720.0 / 7650.0, epsilon = 1e-12);
        assert_relative_eq!(d.principal_distance_px, 7685.0, epsilon = 1e-7);
    }

    #[test]
    fn lower_left_has_negative_focal_v() {
        let (k, r, c) = oblique();
        let dlt = Dlt::from_pinhole(&k, &r, &c).converted(
            ImageConvention::UpperLeft0,
            ImageConvention::LowerLeft1,
            1024.0,
        );
        let d = dlt.decompose().unwrap();
        assert!(d.focal_v_px < 0.0);
        assert_relative_eq!(d.focal_u_px, 7650.0, epsilon = 1e-7);
        assert_relative_eq!(d.focal_v_px, -7720.0, epsilon = 1e-7);
        // v₀ of a lower-left-1 image is H − v_upper-left-0.
        assert_relative_eq!(d.principal_point_px[1], 1024.0 - 497.9, epsilon = 1e-7);
    }

    #[test]
    fn singular_block_is_none() {
        // L1..L3 = L5..L7 = L9..L11 = 0: every point maps to (L4, L8), no centre.
        let dlt = Dlt::from_coefficients([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0]);
        assert!(dlt.decompose().is_none());
        assert!(dlt.centre().is_none());
    }
}

mod convention {
    use super::*;
    use ImageConvention::*;

    const ALL: [ImageConvention; 4] = [UpperLeft0, UpperLeft1, LowerLeft0, LowerLeft1];

    #[test]
    fn known_pixel_centres() {
        // The top-left pixel centre of a 512-row image in each convention.
        let h = 512.0;
        let p = Vector2::new(0.0, 0.0);
        assert_eq!(
            UpperLeft0.convert_point(UpperLeft1, h, &p),
            Vector2::new(1.0, 1.0)
        );
        assert_eq!(
            UpperLeft0.convert_point(LowerLeft1, h, &p),
            Vector2::new(1.0, 512.0)
        );
        assert_eq!(
            UpperLeft0.convert_point(LowerLeft0, h, &p),
            Vector2::new(0.0, 511.0)
        );
        // docs/method.md, "Cameras and calibration": y7 = H + 1 − y8 between DLTdv 7 and 8.
        let y8 = 100.25;
        let y7 = UpperLeft1
            .convert_point(LowerLeft1, h, &Vector2::new(3.0, y8))
            .y;
        assert_eq!(y7, h + 1.0 - y8);
    }

    #[test]
    fn round_trips_and_composes() {
        let h = 480.0;
        let p = Vector2::new(123.456, 78.9);
        for a in ALL {
            for b in ALL {
                let q = a.convert_point(b, h, &p);
                // Additions of values < 1e3: exact to a few ulps.
                assert_relative_eq!(b.convert_point(a, h, &q), p, epsilon = 1e-12);
                for c in ALL {
                    let direct = a.convert_point(c, h, &p);
                    assert_relative_eq!(b.convert_point(c, h, &q), direct, epsilon = 1e-12);
                }
            }
        }
    }

    #[test]
    fn coefficients_follow_points() {
        let (k, r, c) = oblique();
        let dlt = Dlt::from_pinhole(&k, &r, &c);
        let x = Vector3::new(20.0, 10.0, -35.0);
        for to in ALL {
            let conv = dlt.converted(UpperLeft0, to, 1024.0);
            let expect = UpperLeft0.convert_point(to, 1024.0, &dlt.project(&x).unwrap());
            assert_relative_eq!(conv.project(&x).unwrap(), expect, epsilon = 1e-9);
        }
    }

    #[test]
    fn parses_names() {
        assert_eq!("lower-left-1".parse::<ImageConvention>(), Ok(LowerLeft1));
        assert!("lower-left".parse::<ImageConvention>().is_err());
        assert!(UpperLeft1.needs_height(LowerLeft1));
        assert!(!UpperLeft0.needs_height(UpperLeft1));
    }
}
