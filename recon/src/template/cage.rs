//! Planar cage construction for [`super::Template::from_markers`]: Delaunay triangulation of
//! the cage points, peeling of boundary slivers, and greedy pairing of triangles into quads.
//!
//! All of it works on points in the wing plane (mm) and returns faces counter-clockwise seen
//! from +z. Deterministic: every choice is made in a fixed order with index tie-breaks.
//!
//! # References
//! - Bowyer (1981) and Watson (1981), *Computing Dirichlet tessellations*, Comput. J. 24(2):
//!   incremental Delaunay insertion.
//! - Shewchuk (1997), *Adaptive precision floating-point arithmetic and fast robust geometric
//!   predicates*: the `incircle` and `orient2d` determinants (here in plain f64 on
//!   coordinates normalised to the unit box, enough for the ≤ a few hundred points of a cage).

use std::collections::BTreeMap;
use std::f64::consts::PI;

/// A boundary triangle is peeled off when its angle opposite the boundary edge exceeds this
/// (a sliver along an almost straight run of edge markers, which would fold once the cage is
/// solved for its limit points).
pub(crate) const SLIVER_ANGLE_RAD: f64 = 150.0 * PI / 180.0;

/// Two triangles are merged into a quad only if every corner angle of the quad lies within
/// this of 90° (so the quad is strictly convex and not a kite-shaped sliver).
pub(crate) const QUAD_MAX_ANGLE_DEVIATION_RAD: f64 = 60.0 * PI / 180.0;

/// Twice the signed area of triangle (a, b, c): > 0 when counter-clockwise.
pub(crate) fn orient(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
}

/// Positive when `p` lies strictly inside the circumcircle of the counter-clockwise
/// triangle (a, b, c) (Shewchuk's `incircle`).
fn incircle(a: [f64; 2], b: [f64; 2], c: [f64; 2], p: [f64; 2]) -> f64 {
    let row = |q: [f64; 2]| {
        let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
        [dx, dy, dx * dx + dy * dy]
    };
    let (r0, r1, r2) = (row(a), row(b), row(c));
    r0[0] * (r1[1] * r2[2] - r2[1] * r1[2]) - r0[1] * (r1[0] * r2[2] - r2[0] * r1[2])
        + r0[2] * (r1[0] * r2[1] - r2[0] * r1[1])
}

/// Delaunay triangles of `points` (Bowyer–Watson with a super-triangle), counter-clockwise.
///
/// Points are first mapped to the unit box so the predicates see numbers of order 1. A point
/// exactly on a circumcircle does not break its triangle (strict test), so cocircular grids
/// are triangulated in insertion order. Triangles touching the super-triangle are dropped;
/// the rest is a triangulation of (nearly) the convex hull.
pub(crate) fn delaunay(points: &[[f64; 2]]) -> Vec<[usize; 3]> {
    let n = points.len();
    if n < 3 {
        return Vec::new();
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in points {
        for d in 0..2 {
            lo[d] = lo[d].min(p[d]);
            hi[d] = hi[d].max(p[d]);
        }
    }
    let scale = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(f64::MIN_POSITIVE);
    let mut pts: Vec<[f64; 2]> = points
        .iter()
        .map(|p| [(p[0] - lo[0]) / scale, (p[1] - lo[1]) / scale])
        .collect();
    // A super-triangle far enough out (100 box widths) that its circumcircles hardly bend the
    // hull, near enough that the lifted coordinates stay well inside f64's precision.
    pts.extend([[-100.0, -100.0], [100.0, -100.0], [0.5, 100.0]]);
    let mut tris: Vec<[usize; 3]> = vec![[n, n + 1, n + 2]];
    for p in 0..n {
        let q = pts[p];
        let (bad, keep): (Vec<[usize; 3]>, Vec<[usize; 3]>) = tris
            .into_iter()
            .partition(|t| incircle(pts[t[0]], pts[t[1]], pts[t[2]], q) > 0.0);
        // The cavity's boundary: directed edges of bad triangles whose reverse is not in one.
        let mut edges: BTreeMap<(usize, usize), bool> = BTreeMap::new();
        for t in &bad {
            for k in 0..3 {
                edges.insert((t[k], t[(k + 1) % 3]), true);
            }
        }
        tris = keep;
        for &(a, b) in edges.keys() {
            if !edges.contains_key(&(b, a)) {
                tris.push([a, b, p]);
            }
        }
    }
    tris.retain(|t| t.iter().all(|&v| v < n) && orient(pts[t[0]], pts[t[1]], pts[t[2]]) > 0.0);
    tris.sort_unstable();
    tris
}

/// Interior angle at `b` of the corner a–b–c, radians in [0, π].
fn angle(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    let u = [a[0] - b[0], a[1] - b[1]];
    let v = [c[0] - b[0], c[1] - b[1]];
    let cross = u[0] * v[1] - u[1] * v[0];
    let dot = u[0] * v[0] + u[1] * v[1];
    cross.abs().atan2(dot)
}

/// Directed edge → index of the face that traverses it.
fn directed_edges<F: AsRef<[usize]>>(faces: &[F]) -> BTreeMap<(usize, usize), usize> {
    let mut out = BTreeMap::new();
    for (fi, f) in faces.iter().enumerate() {
        let f = f.as_ref();
        for k in 0..f.len() {
            out.insert((f[k], f[(k + 1) % f.len()]), fi);
        }
    }
    out
}

/// Repeatedly removes boundary triangles whose angle opposite their one boundary edge exceeds
/// [`SLIVER_ANGLE_RAD`], provided that opposite vertex is interior (so it becomes a boundary
/// vertex and the mesh stays manifold).
pub(crate) fn peel_slivers(points: &[[f64; 2]], tris: &mut Vec<[usize; 3]>) {
    loop {
        let edges = directed_edges(tris);
        let boundary_vertices: Vec<bool> = {
            let mut b = vec![false; points.len()];
            for &(x, y) in edges.keys() {
                if !edges.contains_key(&(y, x)) {
                    b[x] = true;
                    b[y] = true;
                }
            }
            b
        };
        let peel = tris.iter().position(|t| {
            let open: Vec<usize> = (0..3)
                .filter(|&k| !edges.contains_key(&(t[(k + 1) % 3], t[k])))
                .collect();
            if open.len() != 1 {
                return false;
            }
            let k = open[0];
            let (a, b, c) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            !boundary_vertices[c] && angle(points[a], points[c], points[b]) > SLIVER_ANGLE_RAD
        });
        match peel {
            Some(i) => {
                tris.remove(i);
            }
            None => return,
        }
    }
}

/// Pairs triangles across interior edges into quads, best-shaped first, where the quad's
/// corner angles all lie within [`QUAD_MAX_ANGLE_DEVIATION_RAD`] of 90°; the rest stay
/// triangles. Faces keep counter-clockwise order. Greedy, not a maximum matching: a few
/// triangles may remain that another pairing would have absorbed.
pub(crate) fn merge_quads(points: &[[f64; 2]], tris: &[[usize; 3]]) -> Vec<Vec<usize>> {
    let edges = directed_edges(tris);
    // (score, t1, t2, quad) for each interior edge, seen once from its lower-numbered face.
    let mut candidates: Vec<(f64, usize, usize, [usize; 4])> = Vec::new();
    for (&(a, b), &t1) in &edges {
        let Some(&t2) = edges.get(&(b, a)) else {
            continue;
        };
        if t1 > t2 {
            continue;
        }
        let c = opposite(tris[t1], a, b);
        let d = opposite(tris[t2], b, a);
        // t1 = (a, b, c), t2 = (b, a, d): the quad a → d → b → c is counter-clockwise.
        let quad = [a, d, b, c];
        let mut worst: f64 = 0.0;
        let mut convex = true;
        for k in 0..4 {
            let (p, q, r) = (
                points[quad[(k + 3) % 4]],
                points[quad[k]],
                points[quad[(k + 1) % 4]],
            );
            convex &= orient(p, q, r) > 0.0;
            worst = worst.max((angle(p, q, r) - PI / 2.0).abs());
        }
        if convex && worst <= QUAD_MAX_ANGLE_DEVIATION_RAD {
            candidates.push((worst, t1, t2, quad));
        }
    }
    candidates.sort_by(|x, y| x.0.total_cmp(&y.0).then((x.1, x.2).cmp(&(y.1, y.2))));
    let mut used = vec![false; tris.len()];
    let mut faces: Vec<Vec<usize>> = Vec::new();
    for (_, t1, t2, quad) in candidates {
        if !used[t1] && !used[t2] {
            used[t1] = true;
            used[t2] = true;
            faces.push(quad.to_vec());
        }
    }
    faces.extend(
        tris.iter()
            .zip(&used)
            .filter(|(_, u)| !**u)
            .map(|(t, _)| t.to_vec()),
    );
    faces
}

/// The vertex of triangle `t` that is neither `a` nor `b`.
fn opposite(t: [usize; 3], a: usize, b: usize) -> usize {
    t.into_iter().find(|&v| v != a && v != b).unwrap_or(a)
}

/// Convex hull (Andrew's monotone chain), counter-clockwise, without collinear points.
pub(crate) fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p: Vec<[f64; 2]> = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while hull.len() >= start + 2
                && orient(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// Distance (mm) from `p` to the convex polygon `hull` (counter-clockwise) when `p` is
/// outside it; 0 inside or on it.
pub(crate) fn distance_outside(hull: &[[f64; 2]], p: [f64; 2]) -> f64 {
    let n = hull.len();
    if n == 0 {
        return f64::INFINITY;
    }
    let outside = (0..n).any(|k| orient(hull[k], hull[(k + 1) % n], p) < 0.0);
    if n >= 3 && !outside {
        return 0.0;
    }
    (0..n)
        .map(|k| segment_distance(hull[k], hull[(k + 1) % n], p))
        .fold(f64::INFINITY, f64::min)
}

/// Distance from `p` to the segment a–b.
fn segment_distance(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    let d = [b[0] - a[0], b[1] - a[1]];
    let len2 = d[0] * d[0] + d[1] * d[1];
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    dist(p, [a[0] + t * d[0], a[1] + t * d[1]])
}

/// Euclidean distance.
pub(crate) fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}
