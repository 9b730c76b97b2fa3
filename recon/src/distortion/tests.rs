use super::*;
use crate::formats::profile::{parse_profiles, write_profiles};
use approx::assert_relative_eq;

/// A strongly distorted 640×512 thermal-camera-like lens (barrel, with tangential terms).
fn profile() -> CameraProfile {
    CameraProfile {
        camera: 1,
        focal_px: 520.0,
        width_px: 640.0,
        height_px: 512.0,
        cx_px: 319.5,
        cy_px: 255.5,
        aspect_ratio: 1.002,
        k1: -0.31,
        k2: 0.12,
        p1: 0.0012,
        p2: -0.0008,
        k3: -0.02,
    }
}

mod undistort {
    use super::*;

    #[test]
    fn inverts_distort_over_the_image() {
        let p = profile();
        for i in 0..=16 {
            for j in 0..=16 {
                let obs = Vector2::new(i as f64 * 40.0, j as f64 * 32.0);
                let ideal = p.undistort(&obs).unwrap();
                // The convergence check itself guarantees 1e-10 px; a few ulps of re-evaluation.
                assert_relative_eq!(p.distort(&ideal), obs, epsilon = 2e-10);
            }
        }
    }

    #[test]
    fn identity_profile_changes_nothing() {
        let mut p = profile();
        (p.k1, p.k2, p.k3, p.p1, p.p2) = (0.0, 0.0, 0.0, 0.0, 0.0);
        let uv = Vector2::new(12.25, 400.5);
        assert_eq!(p.undistort(&uv).unwrap(), uv);
        assert_relative_eq!(p.distort(&uv), uv, epsilon = 1e-12);
    }

    #[test]
    fn beyond_the_fold_is_an_error() {
        // k1 = −1 folds back at r² = 1/3; x_d peaks at 2/(3√3) ≈ 0.385, so x_d = 0.6 has no preimage.
        let mut p = profile();
        (p.k1, p.k2, p.k3, p.p1, p.p2) = (-1.0, 0.0, 0.0, 0.0, 0.0);
        let obs = Vector2::new(p.cx_px + 0.6 * p.focal_px, p.cy_px);
        let e = p.undistort(&obs).unwrap_err();
        // Newton either wanders or lands on the non-physical root x < −1: both are refused.
        assert!(
            matches!(
                e,
                DistortionError::NoConvergence { .. } | DistortionError::BeyondFold { .. }
            ),
            "{e}"
        );
    }
}

mod profiles {
    use super::*;

    #[test]
    fn parses_argus_dummy_and_round_trips() {
        let text = "1 1000 1920 1080 959.5 539.5 1 0 0 0 0 0\n2 520 640 512 319.5 255.5 1.002 -0.31 0.12 0.0012 -0.0008 -0.02\n";
        let ps = parse_profiles(text).unwrap();
        assert_eq!(ps.len(), 2);
        assert_eq!(ps[0].focal_px, 1000.0);
        assert_eq!(ps[0].cx_px, 959.5);
        let mut two = profile();
        two.camera = 2;
        assert_eq!(ps[1], two);
        assert_eq!(parse_profiles(&write_profiles(&ps)).unwrap(), ps);
    }

    #[test]
    fn rejects_short_and_bad_rows() {
        let e = parse_profiles("1 1000 1920 1080 959.5 539.5 1 0 0 0 0\n").unwrap_err();
        assert_eq!((e.line, e.column), (1, 12));
        let e = parse_profiles("\n1 1000 1920 1080 959.5 x 1 0 0 0 0 0\n").unwrap_err();
        assert_eq!((e.line, e.column), (2, 6));
        let e = parse_profiles("1 0 1920 1080 959.5 539.5 1 0 0 0 0 0\n").unwrap_err();
        assert_eq!((e.line, e.column), (1, 2));
    }
}
