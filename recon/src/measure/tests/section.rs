use super::super::{BoundaryTags, CutPlane, Side, section};
use super::grid;

fn plate(u: f64, v: f64) -> [f64; 3] {
    [30.0 * u, 8.0 * (0.5 - v), 0.0]
}

/// A cut across a plate between grid lines gives one open curve from the leading to the
/// trailing edge, straight along the cut.
#[test]
fn one_open_curve_leading_to_trailing() {
    let m = grid(7, 5, false, plate);
    let cut = CutPlane::new([11.0, 0.0, 0.0], [1.0, 0.0, 0.0]);
    let s = section(&m.positions, &m.triangles, &cut, &m.tags);
    assert_eq!(s.curves.len(), 1);
    let c = s.between(Side::Leading, Side::Trailing).unwrap();
    assert_eq!(c.points[0], [11.0, 4.0, 0.0]);
    assert_eq!(*c.points.last().unwrap(), [11.0, -4.0, 0.0]);
    assert!(c.points.iter().all(|p| (p[0] - 11.0).abs() < 1e-12));
    assert!(c.points.windows(2).all(|w| w[1][1] < w[0][1]), "ordered");
    assert!((c.length_mm() - 8.0).abs() < 1e-12);
    // Reversed request gives the reversed curve.
    let r = s.between(Side::Trailing, Side::Leading).unwrap();
    assert_eq!(r.points[0], [11.0, -4.0, 0.0]);
    assert!(s.between(Side::Root, Side::Tip).is_none());
}

/// A cut exactly through a grid line of vertices: vertices on the plane count as +, the
/// curve passes through them exactly, with no duplicate points.
#[test]
fn cut_through_vertices() {
    let m = grid(7, 5, false, plate);
    let cut = CutPlane::new([10.0, 0.0, 0.0], [1.0, 0.0, 0.0]);
    let s = section(&m.positions, &m.triangles, &cut, &m.tags);
    assert_eq!(s.curves.len(), 1);
    let c = s.between(Side::Leading, Side::Trailing).unwrap();
    assert_eq!(c.points.len(), 5, "{:?}", c.points);
    for (j, p) in c.points.iter().enumerate() {
        assert_eq!(*p, [10.0, 4.0 - 2.0 * j as f64, 0.0]);
    }
}

/// A cut along the span between grid lines runs root → tip.
#[test]
fn spanwise_cut_root_to_tip() {
    let m = grid(7, 5, false, plate);
    let cut = CutPlane::new([0.0, 1.3, 0.0], [0.0, -1.0, 0.0]);
    let s = section(&m.positions, &m.triangles, &cut, &m.tags);
    let c = s.between(Side::Root, Side::Tip).unwrap();
    assert_eq!(c.points[0], [0.0, 1.3, 0.0]);
    assert!((c.length_mm() - 30.0).abs() < 1e-12);
}

/// A plane that misses the surface, or only touches a corner vertex, gives nothing.
#[test]
fn miss_gives_nothing() {
    let m = grid(7, 5, false, plate);
    for x in [-1.0, 0.0, 31.0] {
        let cut = CutPlane::new([x, 0.0, 0.0], [1.0, 0.0, 0.0]);
        assert!(
            section(&m.positions, &m.triangles, &cut, &m.tags)
                .curves
                .is_empty()
        );
    }
}

/// A closed surface (an octahedron) is cut in a closed loop with no ends.
#[test]
fn closed_loop() {
    let p = [
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ];
    let t = [
        [0, 1, 4],
        [1, 2, 4],
        [2, 3, 4],
        [3, 0, 4],
        [1, 0, 5],
        [2, 1, 5],
        [3, 2, 5],
        [0, 3, 5],
    ];
    let cut = CutPlane::new([0.0, 0.0, 0.5], [0.0, 0.0, 2.0]);
    let s = section(&p, &t, &cut, &BoundaryTags::default());
    assert_eq!(s.curves.len(), 1);
    assert!(s.curves[0].ends.is_none());
    assert_eq!(s.curves[0].points.len(), 4);
    assert!((s.curves[0].length_mm() - 4.0 * 0.5f64.sqrt()).abs() < 1e-12);
}

/// A U-shaped planform cut across both arms gives two open curves; `between` picks the
/// longer.
#[test]
fn two_pieces_longest_wins() {
    // Grid over x ∈ [0, 30], y ∈ [−4, 4]; drop the triangles of a notch x ∈ [10, 20], y > −1
    // so that the cut y = 2 crosses two separate arms of different width.
    let m = grid(13, 9, false, plate);
    let keep: Vec<[usize; 3]> = m
        .triangles
        .iter()
        .copied()
        .filter(|t| {
            let c: Vec<[f64; 3]> = t.iter().map(|&i| m.positions[i]).collect();
            let cx = (c[0][0] + c[1][0] + c[2][0]) / 3.0;
            let cy = (c[0][1] + c[1][1] + c[2][1]) / 3.0;
            !(cx > 7.5 && cx < 22.5 && cy > -1.0)
        })
        .collect();
    let cut = CutPlane::new([0.0, 2.0, 0.0], [0.0, 1.0, 0.0]);
    let s = section(&m.positions, &keep, &cut, &m.tags);
    assert_eq!(s.curves.len(), 2);
    // Neither piece runs root → tip: both end on untagged notch edges.
    assert!(s.between(Side::Root, Side::Tip).is_none());
}

/// A [`super::super::MeshTopology`] walk gives exactly [`section`]'s open curves (same
/// points, bit for bit, same ends, same order) for cuts across and along a bent, twisted
/// grid, through vertices, at its very edges and beyond it, and [`section`] itself when
/// there is no open curve.
#[test]
fn walk_equals_section() {
    use super::super::MeshTopology;
    let m = grid(41, 9, false, |u, v| {
        let (x, y) = (30.0 * u, 8.0 * (0.5 - v));
        [x, y * (0.3 * u).cos(), y * (0.3 * u).sin() + 0.002 * x * x]
    });
    let topology = MeshTopology::new(&m.triangles);
    for normal in [[1.0, 0.0, 0.0], [0.9, 0.3, -0.1], [0.0, -1.0, 0.2]] {
        let n = nalgebra::Vector3::from(normal).normalize();
        let extent: Vec<f64> = m
            .positions
            .iter()
            .map(|p| n.dot(&nalgebra::Vector3::from(*p)))
            .collect();
        let (lo, hi) = extent
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        let mut offsets: Vec<f64> = (0..=60)
            .map(|k| lo - 1.0 + (hi - lo + 2.0) * k as f64 / 60.0)
            .collect();
        offsets.extend([lo, hi, extent[100], extent[7]]);
        let mut nonempty = 0;
        for o in offsets {
            let plane = CutPlane::new((n * o).into(), normal);
            let want = section(&m.positions, &m.triangles, &plane, &m.tags);
            let got = topology.section(&m.positions, &m.triangles, &plane, &m.tags);
            let open: Vec<_> = want.curves.iter().filter(|c| c.ends.is_some()).collect();
            if open.is_empty() {
                assert_eq!(got, want, "offset {o}");
            } else {
                assert_eq!(got.curves.iter().collect::<Vec<_>>(), open, "offset {o}");
            }
            nonempty += usize::from(!want.curves.is_empty());
        }
        assert!(nonempty > 50, "{nonempty} cuts met the surface");
    }
}

/// A closed surface has no boundary: the walk falls back to [`section`]'s loop; the U-shaped
/// planform's two pieces are walked as [`section`] lists them.
#[test]
fn walk_loops_and_pieces() {
    use super::super::MeshTopology;
    let (p, t) = octahedron();
    let cut = CutPlane::new([0.0, 0.0, 0.5], [0.0, 0.0, 2.0]);
    let none = BoundaryTags::default();
    assert_eq!(
        MeshTopology::new(&t).section(&p, &t, &cut, &none),
        section(&p, &t, &cut, &none)
    );
    let (m, keep) = notched();
    let cut = CutPlane::new([0.0, 2.0, 0.0], [0.0, 1.0, 0.0]);
    let want = section(&m.positions, &keep, &cut, &m.tags);
    assert_eq!(want.curves.len(), 2);
    assert_eq!(
        MeshTopology::new(&keep).section(&m.positions, &keep, &cut, &m.tags),
        want
    );
}

/// The octahedron of [`closed_loop`].
fn octahedron() -> (Vec<[f64; 3]>, Vec<[usize; 3]>) {
    let p = vec![
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ];
    let t = vec![
        [0, 1, 4],
        [1, 2, 4],
        [2, 3, 4],
        [3, 0, 4],
        [1, 0, 5],
        [2, 1, 5],
        [3, 2, 5],
        [0, 3, 5],
    ];
    (p, t)
}

/// The notched planform of [`two_pieces_longest_wins`].
fn notched() -> (super::Mesh, Vec<[usize; 3]>) {
    let m = grid(13, 9, false, plate);
    let keep: Vec<[usize; 3]> = m
        .triangles
        .iter()
        .copied()
        .filter(|t| {
            let c: Vec<[f64; 3]> = t.iter().map(|&i| m.positions[i]).collect();
            let cx = (c[0][0] + c[1][0] + c[2][0]) / 3.0;
            let cy = (c[0][1] + c[1][1] + c[2][1]) / 3.0;
            !(cx > 7.5 && cx < 22.5 && cy > -1.0)
        })
        .collect();
    (m, keep)
}

/// Three triangles on one edge (non-manifold): the walk falls back to [`section`].
#[test]
fn walk_falls_back_on_non_manifold_edges() {
    use super::super::MeshTopology;
    let p = [
        [0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 0.5, 0.0],
        [-1.0, 0.5, 0.0],
        [0.0, 0.5, 1.0],
    ];
    let t = [[0, 1, 2], [1, 0, 3], [0, 1, 4]];
    let cut = CutPlane::new([0.0, 0.5, 0.0], [0.0, 1.0, 0.0]);
    let none = BoundaryTags::default();
    let want = section(&p, &t, &cut, &none);
    assert!(!want.curves.is_empty());
    assert_eq!(MeshTopology::new(&t).section(&p, &t, &cut, &none), want);
}
