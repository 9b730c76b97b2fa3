use super::*;
use approx::assert_relative_eq;

fn v(x: f64, y: f64) -> Vector2<f64> {
    Vector2::new(x, y)
}

mod rasterize_triangles {
    use super::*;

    /// A right triangle with legs of 10 px on pixel centres covers the 66 centres of the
    /// closed triangle (boundary included), whatever its winding.
    #[test]
    fn counts_closed_triangle_centres_either_winding() {
        let ccw = rasterize_triangles(32, 32, &[[v(0.0, 0.0), v(10.0, 0.0), v(0.0, 10.0)]]);
        let cw = rasterize_triangles(32, 32, &[[v(0.0, 0.0), v(0.0, 10.0), v(10.0, 0.0)]]);
        assert_eq!(ccw.count(), 66);
        assert_eq!(ccw, cw);
    }

    /// Two triangles splitting a square leave no crack along the shared diagonal.
    #[test]
    fn shared_edge_has_no_crack() {
        let m = rasterize_triangles(
            16,
            16,
            &[
                [v(1.5, 1.5), v(9.5, 1.5), v(9.5, 9.5)],
                [v(1.5, 1.5), v(9.5, 9.5), v(1.5, 9.5)],
            ],
        );
        assert_eq!(m.count(), 64);
    }

    /// Coverage of a large triangle approximates its area to within its perimeter in px.
    #[test]
    fn area_matches_geometry() {
        let t = [v(100.3, 50.7), v(400.1, 120.2), v(180.9, 390.4)];
        let m = rasterize_triangles(512, 512, &[t]);
        let area = 0.5 * cross(t[1] - t[0], t[2] - t[0]).abs();
        let perimeter = (t[1] - t[0]).norm() + (t[2] - t[1]).norm() + (t[0] - t[2]).norm();
        assert!((m.count() as f64 - area).abs() < perimeter);
    }

    /// Triangles partly or wholly outside the image are clipped, degenerate ones ignored.
    #[test]
    fn clips_and_ignores_degenerate() {
        let m = rasterize_triangles(
            8,
            8,
            &[
                [v(-20.0, -20.0), v(40.0, -20.0), v(-20.0, 40.0)],
                [v(1.0, 1.0), v(2.0, 2.0), v(3.0, 3.0)],
            ],
        );
        assert_eq!(m.count(), 64);
        let empty = rasterize_triangles(8, 8, &[[v(1.0, 1.0), v(2.0, 2.0), v(3.0, 3.0)]]);
        assert_eq!(empty.count(), 0);
    }
}

mod mask {
    use super::*;

    #[test]
    fn jaccard_of_overlapping_squares() {
        let a = rasterize_triangles(
            20,
            20,
            &[
                [v(0.0, 0.0), v(9.0, 0.0), v(9.0, 9.0)],
                [v(0.0, 0.0), v(9.0, 9.0), v(0.0, 9.0)],
            ],
        );
        let b = rasterize_triangles(
            20,
            20,
            &[
                [v(5.0, 0.0), v(14.0, 0.0), v(14.0, 9.0)],
                [v(5.0, 0.0), v(14.0, 9.0), v(5.0, 9.0)],
            ],
        );
        // 10×10 squares overlapping in 5×10: J = 50/150.
        assert_relative_eq!(a.jaccard(&b), 1.0 / 3.0, epsilon = 1e-12);
        assert_relative_eq!(a.jaccard(&a), 1.0, epsilon = 1e-12);
    }

    #[test]
    fn bytes_round_trip_bits() {
        let mut m = Mask::new(5, 3);
        m.set(4, 2);
        m.set(0, 1);
        let b = m.to_bytes(255);
        assert_eq!(b.iter().filter(|&&x| x == 255).count(), 2);
        assert_eq!(b[14], 255);
        assert_eq!(b[5], 255);
    }
}

mod project_triangles {
    use super::*;
    use nalgebra::Matrix3;

    /// A mesh projected with a pinhole DLT lands where K·R·(X − C) says.
    #[test]
    fn follows_the_dlt() {
        let k = Matrix3::new(1000.0, 0.0, 50.0, 0.0, 1000.0, 60.0, 0.0, 0.0, 1.0);
        let dlt = Dlt::from_pinhole(&k, &Matrix3::identity(), &Vector3::new(0.0, 0.0, -100.0));
        let verts = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 2.0, 0.0),
        ];
        let tris = project_triangles(&dlt, &verts, &[[0, 1, 2]]);
        assert_eq!(tris.len(), 1);
        assert_relative_eq!(tris[0][1].x, 60.0, epsilon = 1e-9);
        assert_relative_eq!(tris[0][2].y, 80.0, epsilon = 1e-9);
    }
}

mod canvas {
    use super::*;

    /// Transmittance compositing is order-independent and opaque layers paint black.
    #[test]
    fn attenuation_multiplies() {
        let mut m = Mask::new(2, 1);
        m.set(0, 0);
        let mut c = Canvas::new(2, 1, 0.8);
        c.attenuate_mask(&m, 0.5);
        c.attenuate_pixel(0, 0, 0.25, 1.0);
        assert_relative_eq!(c.get(0, 0), 0.8 * 0.5 * 0.75, epsilon = 1e-6);
        assert_relative_eq!(c.get(1, 0), 0.8, epsilon = 1e-6);
        c.attenuate_pixel(1, 0, 1.0, 1.0);
        let g = c.to_gray8();
        assert_eq!(g[1], 0);
        assert!((g[0] as f32 - 0.3 * 255.0).abs() <= 0.5 + 1e-3);
    }
}
