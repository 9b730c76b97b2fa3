use super::super::{BoundaryTags, Side};
use crate::subdiv::{Level, Refiner, Tags, tessellate::tessellate};
use crate::template::EdgeTags;

/// A flat 4 × 3-vertex control grid (x root → tip, y leading at 0 → trailing at 2), tagged
/// by side and tessellated at level 2: every tessellated boundary edge gets the tag of the
/// control side whose limit curve it lies on (y = 0 leading, y = 2 trailing, x = 0 root,
/// x = 3 tip; corners are pinned in edge-and-corner mode).
#[test]
fn carried_through_refinement() {
    let (nx, ny) = (4, 3);
    let mut control = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            control.push([i as f64, j as f64, 0.0]);
        }
    }
    let mut faces = Vec::new();
    for j in 0..ny - 1 {
        for i in 0..nx - 1 {
            let v = j * nx + i;
            faces.push([v, v + 1, v + nx + 1, v + nx]);
        }
    }
    let mut tags = EdgeTags::default();
    for i in 0..nx - 1 {
        tags.leading.push([i, i + 1]);
        tags.trailing
            .push([(ny - 1) * nx + i + 1, (ny - 1) * nx + i]);
    }
    for j in 0..ny - 1 {
        tags.root.push([(j + 1) * nx, j * nx]);
        tags.tip.push([j * nx + nx - 1, (j + 1) * nx + nx - 1]);
    }
    let refiner = Refiner::new(
        Level::new(control.len(), &faces, &Tags::default()).unwrap(),
        2,
    );
    let t = tessellate(&refiner, &control, 2).unwrap();
    let carried = BoundaryTags::carry(&t.quads, control.len(), &tags).unwrap();
    // 4·3·2 boundary edges per long side and 4·2 per short side at level 2.
    assert_eq!(carried.len(), 2 * 12 + 2 * 8);
    for q in &t.quads {
        for k in 0..4 {
            let (a, b) = (q[k], q[(k + 1) % 4]);
            let (pa, pb) = (t.positions[a], t.positions[b]);
            let on = |c: usize, x: f64| (pa[c] - x).abs() < 1e-12 && (pb[c] - x).abs() < 1e-12;
            let expect = if on(1, 0.0) {
                Some(Side::Leading)
            } else if on(1, 2.0) {
                Some(Side::Trailing)
            } else if on(0, 0.0) {
                Some(Side::Root)
            } else if on(0, 3.0) {
                Some(Side::Tip)
            } else {
                None
            };
            assert_eq!(carried.get(a, b), expect, "edge {a}-{b}");
        }
    }
}

/// An untagged control side leaves its tessellated edges untagged.
#[test]
fn untagged_side_stays_untagged() {
    let control = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.0],
        [0.0, 1.0, 0.0],
    ];
    let faces = vec![[0, 1, 2, 3]];
    let tags = EdgeTags {
        leading: vec![[0, 1]],
        ..EdgeTags::default()
    };
    let refiner = Refiner::new(Level::new(4, &faces, &Tags::default()).unwrap(), 1);
    let t = tessellate(&refiner, &control, 1).unwrap();
    let carried = BoundaryTags::carry(&t.quads, 4, &tags).unwrap();
    assert_eq!(carried.len(), 2);
}
