use approx::assert_relative_eq;

use super::super::{
    BoundaryTags, Direction, Missing, Stations, Surface, WingMetrics, measure_wing,
};
use super::{Mesh, grid};

const SPAN: f64 = 30.0;
const CHORD: f64 = 8.0;

fn measure(m: &Mesh, root: [f64; 3], tip: [f64; 3], st: &Stations) -> WingMetrics {
    let s = Surface {
        positions: &m.positions,
        triangles: &m.triangles,
        tags: &m.tags,
    };
    measure_wing(&s, root, tip, st).unwrap()
}

/// θ(x) = g(x − R/2), twisted about the mid-chord line y = 0: antisymmetric about mid-span,
/// so Ω is z = 0 by symmetry and the twist relative to Ω is θ itself.
fn twisted(g_deg_per_mm: f64, sign_z: f64) -> impl Fn(f64, f64) -> [f64; 3] {
    move |u, v| {
        let x = u * SPAN;
        let eta = CHORD * (0.5 - v);
        let th = (g_deg_per_mm * (x - SPAN / 2.0)).to_radians();
        [x, eta * th.cos(), sign_z * eta * th.sin()]
    }
}

/// A plate twisted linearly along the span (0.6 °/mm, ±9° at the ends; 40 × 8 quads, cuts
/// on grid lines so the sections are exact rulings): α_k = g(x_k − R/2) to 1e-9°, straight
/// sections (zero camber) of length c, and the gradient 0.6 °/mm.
#[test]
fn linear_twist_chordwise() {
    let g = 0.6;
    let m = grid(41, 9, false, twisted(g, 1.0));
    let w = measure(&m, [0.0; 3], [SPAN, 0.0, 0.0], &Stations::default());
    assert_relative_eq!(w.plane.normal[2], 1.0, epsilon = 1e-12);
    for cut in &w.chordwise {
        let r = cut.result.as_ref().unwrap();
        let expect = g * (cut.station * SPAN - SPAN / 2.0);
        assert!(
            (r.twist_deg - expect).abs() < 1e-9,
            "{} vs {expect}",
            r.twist_deg
        );
        assert!(r.camber_ratio.abs() < 1e-12);
        assert_relative_eq!(r.length_mm, CHORD, epsilon = 1e-12);
    }
    let a = w.chordwise[0].result.as_ref().unwrap().twist_deg;
    let b = w.chordwise[8].result.as_ref().unwrap().twist_deg;
    assert!(((b - a) / (0.8 * SPAN) - g).abs() < 1e-9);
}

/// The same plate's span-wise cuts: y = c/2 − k·c, the span runs root → tip with ends on the
/// straight root and tip rulings, z = y·tan θ, so α^s_k = atan2(−2y·tan θ_tip, R).
#[test]
fn linear_twist_spanwise() {
    let g = 0.6;
    let m = grid(41, 9, false, twisted(g, 1.0));
    let w = measure(&m, [0.0; 3], [SPAN, 0.0, 0.0], &Stations::default());
    let th = (g * SPAN / 2.0).to_radians();
    for cut in &w.spanwise {
        assert_eq!(cut.direction, Direction::Spanwise);
        let r = cut.result.as_ref().unwrap();
        let y = CHORD / 2.0 - cut.station * CHORD;
        let expect = (-2.0 * y * th.tan()).atan2(SPAN).to_degrees();
        assert!(
            (r.twist_deg - expect).abs() < 1e-9,
            "{} vs {expect}",
            r.twist_deg
        );
        assert_relative_eq!(
            r.length_mm,
            (SPAN * SPAN + 4.0 * y * y * th.tan().powi(2)).sqrt(),
            epsilon = 1e-9
        );
    }
}

/// Mirroring the surface (z → −z, same winding, so Ω's normal stays +z) or reversing the
/// winding (normal −z) flips the sign of every twist and camber.
#[test]
fn signs_flip_when_mirrored_or_inverted() {
    let st = Stations::default();
    let base = measure(
        &grid(41, 9, false, cambered_twisted(1.0)),
        [0.0; 3],
        [SPAN, 0.0, 0.0],
        &st,
    );
    let mirrored = measure(
        &grid(41, 9, false, cambered_twisted(-1.0)),
        [0.0; 3],
        [SPAN, 0.0, 0.0],
        &st,
    );
    let inverted = measure(
        &grid(41, 9, true, cambered_twisted(1.0)),
        [0.0; 3],
        [SPAN, 0.0, 0.0],
        &st,
    );
    assert!(mirrored.plane.normal[2] > 0.0 && inverted.plane.normal[2] < 0.0);
    let size: f64 = base
        .chordwise
        .iter()
        .chain(&base.spanwise)
        .map(|c| {
            let r = c.result.as_ref().unwrap();
            r.twist_deg.abs() + r.camber_ratio.abs()
        })
        .sum();
    assert!(size > 10.0, "{size}");
    for other in [&mirrored, &inverted] {
        for (a, b) in base
            .chordwise
            .iter()
            .zip(&other.chordwise)
            .chain(base.spanwise.iter().zip(&other.spanwise))
        {
            let (a, b) = (a.result.as_ref().unwrap(), b.result.as_ref().unwrap());
            assert!((a.twist_deg + b.twist_deg).abs() < 1e-9);
            assert!((a.camber_ratio + b.camber_ratio).abs() < 1e-9);
            assert!((a.camber_position - b.camber_position).abs() < 1e-9);
        }
    }
}

/// Twisted (0.6 °/mm) with a dorsal 5 % parabolic camber; `sign_z` mirrors it.
fn cambered_twisted(sign_z: f64) -> impl Fn(f64, f64) -> [f64; 3] {
    move |u, v| {
        let x = u * SPAN;
        let eta = CHORD * (0.5 - v);
        let z_c = 0.05 * CHORD * 4.0 * v * (1.0 - v);
        let th = (0.6 * (x - SPAN / 2.0)).to_radians();
        [
            x,
            eta * th.cos() - z_c * th.sin(),
            sign_z * (eta * th.sin() + z_c * th.cos()),
        ]
    }
}

/// A circular-arc section of chord c and sagitta h (h/c = 0.05), extruded along the span,
/// with cuts between grid lines. The camber line's vertices on the x-edges are exact arc
/// samples every δ = c/n; with n even the apex is a vertex (ratio and position 0.5 exact),
/// with n odd the nearest vertex is δ/2 away, so the ratio is low by at most
/// (ρ − √(ρ² − (δ/2)²))/c ≈ (δ/2)²/(2ρ)/c (ρ the arc radius) and the position within δ/(2c) = 1/(2n) of 0.5.
/// Twist is 0 (both ends at z = 0).
#[test]
fn circular_arc_camber() {
    let (c, h) = (CHORD, 0.05 * CHORD);
    let rho = (c * c / 4.0 + h * h) / (2.0 * h);
    let arc = move |u: f64, v: f64| {
        let y = c * (0.5 - v);
        [u * SPAN, y, (rho * rho - y * y).sqrt() - (rho - h)]
    };
    let st = Stations {
        chordwise: vec![0.13, 0.37, 0.5, 0.71, 0.9],
        spanwise: vec![],
    };
    for n in [16usize, 15] {
        let m = grid(13, n + 1, false, arc);
        let w = measure(&m, [0.0; 3], [SPAN, 0.0, 0.0], &st);
        let delta = c / n as f64;
        let (tol_ratio, tol_pos) = if n % 2 == 0 {
            (1e-12, 1e-12)
        } else {
            {
                // The exact sagitta deficit of the arc δ/2 from its apex.
                let s = delta / 2.0;
                (
                    (rho - (rho * rho - s * s).sqrt()) / c + 1e-12,
                    0.5 / n as f64 + 1e-12,
                )
            }
        };
        for cut in &w.chordwise {
            let r = cut.result.as_ref().unwrap();
            assert!(r.camber_ratio > 0.0);
            assert!(
                (r.camber_ratio - h / c).abs() <= tol_ratio,
                "n {n}: {}",
                r.camber_ratio
            );
            assert!(
                (r.camber_position - 0.5).abs() <= tol_pos,
                "n {n}: {}",
                r.camber_position
            );
            assert!(r.twist_deg.abs() < 1e-9);
            assert_relative_eq!(r.length_mm, c, epsilon = 1e-12);
        }
    }
}

/// Issue 6's section z = κc(27/4)ξ(1−ξ)² (κ = 0.04, maximum κc at ξ = 1/3) on 25 chord-wise
/// intervals: ratio within 0.002 and position within 0.02 (the issue's tolerances; the
/// sampling bound is 13.5κ/8/n² ≈ 1.1e-4 on the ratio and 1/(2n) = 0.02 on the position).
#[test]
fn issue_camber_profile() {
    let kappa = 0.04;
    let m = grid(13, 26, false, move |u, v| {
        [
            u * SPAN,
            CHORD * (0.5 - v),
            kappa * CHORD * 6.75 * v * (1.0 - v).powi(2),
        ]
    });
    let w = measure(&m, [0.0; 3], [SPAN, 0.0, 0.0], &Stations::default());
    for cut in &w.chordwise {
        let r = cut.result.as_ref().unwrap();
        assert!(
            (r.camber_ratio - kappa).abs() < 1.1e-4,
            "{}",
            r.camber_ratio
        );
        assert!(
            (r.camber_position - 1.0 / 3.0).abs() <= 0.02,
            "{}",
            r.camber_position
        );
    }
}

/// A flat plate: every metric zero.
#[test]
fn flat_plate_all_zero() {
    let m = grid(11, 5, false, |u, v| [u * SPAN, CHORD * (0.5 - v), 0.0]);
    let w = measure(&m, [0.0, 0.0, 0.0], [SPAN, 0.0, 0.0], &Stations::default());
    for cut in w.chordwise.iter().chain(&w.spanwise) {
        let r = cut.result.as_ref().unwrap();
        assert!(r.twist_deg.abs() < 1e-12 && r.camber_ratio.abs() < 1e-12);
    }
}

/// Cuts beyond the wing are missing; so is every cut when the boundary is untagged, and the
/// span-wise cuts then report the missing mid chord.
#[test]
fn missing_cuts() {
    let m = grid(11, 5, false, |u, v| [u * SPAN, CHORD * (0.5 - v), 0.0]);
    let st = Stations {
        chordwise: vec![-0.1, 0.5, 1.2],
        spanwise: vec![1.5],
    };
    let w = measure(&m, [0.0; 3], [SPAN, 0.0, 0.0], &st);
    assert_eq!(w.chordwise[0].result, Err(Missing::NoSection));
    assert!(w.chordwise[1].result.is_ok());
    assert_eq!(w.chordwise[2].result, Err(Missing::NoSection));
    assert_eq!(w.spanwise[0].result, Err(Missing::NoSection));

    let untagged = BoundaryTags::default();
    let s = Surface {
        positions: &m.positions,
        triangles: &m.triangles,
        tags: &untagged,
    };
    let w = measure_wing(&s, [0.0; 3], [SPAN, 0.0, 0.0], &Stations::default()).unwrap();
    assert!(w.chordwise.iter().all(|c| c.result == Err(Missing::NoEnds)));
    assert!(
        w.spanwise
            .iter()
            .all(|c| c.result == Err(Missing::NoMidChord))
    );
    assert!(w.mid_chord_on_plane.is_none());
}

/// Rigid motions and uniform scaling leave every metric unchanged (issue 6 item 6): the
/// twisted, cambered plate, bent span-wise by z += 0.003·x² (so that no section has two
/// equally high camber points, whose order rounding could swap), rotated by 50° about a skew axis, translated and scaled by 2.5
/// (root and tip markers moved with it), gives the same twist, camber ratio and position at
/// every cut, lengths and camber heights times 2.5, and Ω moved with the surface.
#[test]
fn rigid_motion_and_scaling_leave_the_metrics_unchanged() {
    use nalgebra::{Rotation3, Unit, Vector3};
    let ct = cambered_twisted(1.0);
    let f = |u: f64, v: f64| {
        let p = ct(u, v);
        [p[0], p[1], p[2] + 0.003 * (u * SPAN).powi(2)]
    };
    let rot = Rotation3::from_axis_angle(
        &Unit::new_normalize(Vector3::new(0.3, -0.5, 0.8)),
        50f64.to_radians(),
    );
    let (t, s) = (Vector3::new(12.0, -40.0, 7.5), 2.5);
    let moved = |p: [f64; 3]| -> [f64; 3] { (rot * Vector3::from(p) * s + t).into() };
    let a = grid(41, 9, false, f);
    let b = grid(41, 9, false, |u, v| moved(f(u, v)));
    let (root, tip) = ([0.0; 3], [SPAN, 0.0, 0.0]);
    let wa = measure(&a, root, tip, &Stations::default());
    let wb = measure(&b, moved(root), moved(tip), &Stations::default());
    let n = rot * Vector3::from(wa.plane.normal);
    assert!((n - Vector3::from(wb.plane.normal)).norm() < 1e-9);
    let mut compared = 0;
    for (ca, cb) in wa
        .chordwise
        .iter()
        .zip(&wb.chordwise)
        .chain(wa.spanwise.iter().zip(&wb.spanwise))
    {
        let (Ok(x), Ok(y)) = (&ca.result, &cb.result) else {
            assert_eq!(ca.result.is_ok(), cb.result.is_ok(), "{:?}", ca.station);
            continue;
        };
        assert!((x.twist_deg - y.twist_deg).abs() < 1e-8, "{x:?} {y:?}");
        assert!((x.camber_ratio - y.camber_ratio).abs() < 1e-10);
        assert!(
            (x.camber_position - y.camber_position).abs() < 1e-10,
            "{:?} {}: {} vs {}",
            ca.direction,
            ca.station,
            x.camber_position,
            y.camber_position
        );
        assert!((x.length_mm * s - y.length_mm).abs() < 1e-9);
        assert!((x.camber_mm * s - y.camber_mm).abs() < 1e-9);
        compared += 1;
    }
    assert!(compared >= 9, "{compared} cuts compared");
}

/// A tapered flat plate, chord c(u) = C·(0.2 + 3.2u(1 − u)) behind a straight leading edge:
/// span-wise cuts behind the root chord (k ≥ 0.3) enter and leave through the trailing edge,
/// and are still measured, root side first, with zero twist and camber and the span of the
/// trailing-edge crossings: c(u) ≥ kC ⇔ u(1 − u) ≥ (k − 0.2)/3.2, so |P_k| = R·√(1 − 4(k −
/// 0.2)/3.2). The trailing edge is piecewise linear between the 81 columns, which moves each
/// crossing by less than a column (R/80 ≈ 0.4 mm, ≈ 0.1 mm where the edge is steep): 0.5 mm.
#[test]
fn tapered_plate_spanwise_cuts_leave_through_the_trailing_edge() {
    let chord = |u: f64| CHORD * (0.2 + 3.2 * u * (1.0 - u));
    let m = grid(81, 9, false, |u, v| [u * SPAN, -chord(u) * v, 0.0]);
    let w = measure(&m, [0.0; 3], [SPAN, 0.0, 0.0], &Stations::default());
    for cut in &w.spanwise {
        let r = cut
            .result
            .as_ref()
            .unwrap_or_else(|e| panic!("k {}: {e}", cut.station));
        assert!(r.twist_deg.abs() < 1e-9 && r.camber_ratio.abs() < 1e-9);
        assert!(r.start()[0] < r.end()[0], "root side first");
        let k = cut.station;
        let expect = if k <= 0.2 {
            SPAN
        } else {
            SPAN * (1.0 - 4.0 * (k - 0.2) / 3.2).sqrt()
        };
        assert!(
            (r.length_mm - expect).abs() < 0.5,
            "k {k}: {} vs {expect}",
            r.length_mm
        );
    }
}

/// [`measure_wing_with`] takes Ω without its index check when the topology vouches for the
/// indices; on randomly bent, shifted plates (several seeds) that Ω is bit for bit
/// [`least_squares_plane`]'s, and the whole result is [`measure_wing`]'s.
#[test]
fn plane_through_the_topology_equals_the_direct_plane() {
    use rand::Rng;

    use super::super::{MeshTopology, least_squares_plane, measure_wing_with};
    for seed in 0..5 {
        let mut rng = crate::testutil::rng(seed);
        let (a, b, c): (f64, f64, f64) = (
            rng.random_range(-0.3..0.3),
            rng.random_range(-0.5..0.5),
            rng.random_range(-100.0..100.0),
        );
        let mut m = grid(13, 7, seed % 2 == 1, move |u, v| {
            [
                SPAN * u + c,
                CHORD * (0.5 - v) - c,
                a * SPAN * u * (v - 0.5) + b * CHORD * v * v + 0.5 * c,
            ]
        });
        for p in &mut m.positions {
            for x in p.iter_mut() {
                *x += rng.random_range(-0.05..0.05);
            }
        }
        let s = Surface {
            positions: &m.positions,
            triangles: &m.triangles,
            tags: &m.tags,
        };
        let (root, tip) = ([c, -c, 0.5 * c], [SPAN + c, -c, 0.5 * c]);
        let topology = MeshTopology::new(&m.triangles);
        let st = Stations::default();
        let w = measure_wing_with(&s, &topology, root, tip, &st).unwrap();
        let direct = least_squares_plane(&m.positions, &m.triangles)
            .unwrap()
            .with_span_direction([SPAN, 0.0, 0.0]);
        assert_eq!(w.plane, direct, "seed {seed}");
        assert_eq!(w, measure_wing(&s, root, tip, &st).unwrap(), "seed {seed}");
    }
}
