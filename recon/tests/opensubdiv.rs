//! Compares `nodus_recon::subdiv` with OpenSubdiv itself.
//!
//! The C++ harness in `tests/opensubdiv/` is compiled here with `c++ … -losdCPU` against the
//! system OpenSubdiv (Debian/Ubuntu package `libosd-dev`, which pulls `libosdcpu3.5.0` and
//! `libosdgpu3.5.0`; a C++14 compiler such as `g++` is also needed). Each shape is written
//! out as OBJ with `t` tags, refined by both to level 3, and compared:
//! - the face-vertex lists of levels 0–3 must be identical (same numbering),
//! - refined points at levels 1–3, limit positions and both limit tangents of the level-3
//!   vertices must agree to 1e-6.
//!
//! Shapes: our own analogues of OpenSubdiv's regression shapes (`regression/shapes/catmark_*`:
//! tent, edge-and-corner grids, corner tags, extraordinary
//! boundary vertices, non-quads, semi-sharp darts), plus a cube with creases and a wing cage.
//! Set `NODUS_OSD_SHAPES` to an OpenSubdiv checkout's `regression/shapes` directory to also
//! run the original `catmark_*.h` shapes (read at test time, never copied into this repo).
//!
//! Without the OpenSubdiv header the test prints why and passes; set `NODUS_REQUIRE_OSD=1`
//! (as CI should) to make that a failure instead.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use nodus_recon::subdiv::{Level, Refiner, parse_obj, write_obj};

const LEVELS: usize = 3;
const TOLERANCE: f64 = 1e-6;
const HEADER: &str = "/usr/include/opensubdiv/far/topologyRefiner.h";

/// Points and faces (0-based vertex lists).
type Mesh = (Vec<[f64; 3]>, Vec<Vec<usize>>);

/// The compiled harness, or why there is none.
fn harness() -> &'static Result<PathBuf, String> {
    static HARNESS: OnceLock<Result<PathBuf, String>> = OnceLock::new();
    HARNESS.get_or_init(|| {
        if !Path::new(HEADER).exists() {
            return Err(format!(
                "{HEADER} not found (install the Debian package libosd-dev)"
            ));
        }
        let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/opensubdiv/osd_harness.cpp");
        let exe = Path::new(env!("CARGO_TARGET_TMPDIR")).join("osd_harness");
        let cxx = std::env::var("CXX").unwrap_or_else(|_| "c++".to_owned());
        let out = Command::new(&cxx)
            .args(["-std=c++14", "-O1", "-o"])
            .arg(&exe)
            .arg(&source)
            .arg("-losdCPU")
            .output()
            .map_err(|e| format!("cannot run {cxx}: {e}"))?;
        if !out.status.success() {
            return Err(format!(
                "compiling the harness failed:\n{}",
                String::from_utf8_lossy(&out.stderr)
            ));
        }
        Ok(exe)
    })
}

/// Skips (or, with `NODUS_REQUIRE_OSD=1`, fails) when OpenSubdiv is unavailable.
fn harness_or_skip() -> Option<&'static Path> {
    match harness() {
        Ok(p) => Some(p),
        Err(why) => {
            if std::env::var("NODUS_REQUIRE_OSD").is_ok_and(|v| v == "1") {
                panic!("OpenSubdiv comparison required but unavailable: {why}");
            }
            eprintln!("SKIPPED OpenSubdiv comparison: {why}");
            None
        }
    }
}

/// What the harness printed.
struct OsdOutput {
    levels: Vec<Mesh>,
    limit: Vec<[[f64; 3]; 3]>,
}

fn parse_output(text: &str) -> OsdOutput {
    let mut levels: Vec<Mesh> = Vec::new();
    let mut limit = Vec::new();
    let nums = |w: &[&str]| -> Vec<f64> { w.iter().map(|x| x.parse().unwrap()).collect() };
    for line in text.lines() {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.first().copied() {
            Some("level") => levels.push((Vec::new(), Vec::new())),
            Some("v") => {
                let n = nums(&words[1..]);
                levels.last_mut().unwrap().0.push([n[0], n[1], n[2]]);
            }
            Some("f") => {
                let f = words[2..].iter().map(|x| x.parse().unwrap()).collect();
                levels.last_mut().unwrap().1.push(f);
            }
            Some("l") => {
                let n = nums(&words[1..]);
                limit.push([[n[0], n[1], n[2]], [n[3], n[4], n[5]], [n[6], n[7], n[8]]]);
            }
            _ => {}
        }
    }
    OsdOutput { levels, limit }
}

fn max_diff(a: &[[f64; 3]], b: &[[f64; 3]]) -> f64 {
    assert_eq!(a.len(), b.len(), "point counts differ");
    a.iter()
        .zip(b)
        .flat_map(|(p, q)| (0..3).map(move |d| (p[d] - q[d]).abs()))
        .fold(0.0, f64::max)
}

/// Runs both implementations on one OBJ text and checks them; returns a report line.
fn compare(exe: &Path, name: &str, obj: &str) -> String {
    let mesh = parse_obj(obj).unwrap_or_else(|e| panic!("{name}: {e}"));
    let path = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("osd_{name}.obj"));
    std::fs::write(&path, obj).unwrap();
    let out = Command::new(exe)
        .arg(&path)
        .arg(LEVELS.to_string())
        .arg(mesh.tags.boundary.as_str())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{name}: harness failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let osd = parse_output(&String::from_utf8(out.stdout).unwrap());
    assert_eq!(osd.levels.len(), LEVELS + 1, "{name}: harness output");

    let level = Level::new(mesh.positions.len(), &mesh.faces, &mesh.tags)
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    let refiner = Refiner::new(level, LEVELS);
    let mut report = format!("{name:<28} {:<16}", mesh.tags.boundary.as_str());
    for k in 0..=LEVELS {
        let t = refiner.level(k).topology();
        let faces: Vec<Vec<usize>> = (0..t.num_faces()).map(|f| t.face(f).to_vec()).collect();
        assert_eq!(faces, osd.levels[k].1, "{name}: level {k} faces differ");
        let err = max_diff(&refiner.refine(&mesh.positions, k), &osd.levels[k].0);
        assert!(
            err <= TOLERANCE,
            "{name}: level {k} points differ by {err:e}"
        );
        if k > 0 {
            report += &format!(" L{k} {err:.1e}");
        }
    }
    let lim = refiner.limit_stencils(LEVELS).unwrap();
    let pos = lim.positions(&mesh.positions);
    let t1 = lim.tangent1.apply(&mesh.positions);
    let t2 = lim.tangent2.apply(&mesh.positions);
    let osd_pos: Vec<[f64; 3]> = osd.limit.iter().map(|l| l[0]).collect();
    let osd_t1: Vec<[f64; 3]> = osd.limit.iter().map(|l| l[1]).collect();
    let osd_t2: Vec<[f64; 3]> = osd.limit.iter().map(|l| l[2]).collect();
    let e_pos = max_diff(&pos, &osd_pos);
    let e_tan = max_diff(&t1, &osd_t1).max(max_diff(&t2, &osd_t2));
    assert!(
        e_pos <= TOLERANCE,
        "{name}: limit positions differ by {e_pos:e}"
    );
    assert!(
        e_tan <= TOLERANCE,
        "{name}: limit tangents differ by {e_tan:e}"
    );
    report += &format!(" limit {e_pos:.1e} tangents {e_tan:.1e}");
    report
}

// ---- Our own shapes (analogues of the OpenSubdiv regression shapes) --------------------

fn grid(nx: usize, ny: usize, z: impl Fn(usize, usize) -> f64) -> Mesh {
    let mut p = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            p.push([i as f64, j as f64, z(i, j)]);
        }
    }
    let mut f = Vec::new();
    for j in 0..ny - 1 {
        for i in 0..nx - 1 {
            let v = j * nx + i;
            f.push(vec![v, v + 1, v + nx + 1, v + nx]);
        }
    }
    (p, f)
}

/// Appends mesh `b` to `a` (as a separate component), shifted by `dx`.
fn append(a: &mut Mesh, b: Mesh, dx: f64) {
    let n = a.0.len();
    a.0.extend(b.0.into_iter().map(|p| [p[0] + dx, p[1], p[2]]));
    a.1.extend(
        b.1.into_iter()
            .map(|f| f.into_iter().map(|v| v + n).collect()),
    );
}

/// Half a disc of `k` quads around boundary vertex 0 (valence k + 1 edges).
fn half_fan(k: usize) -> Mesh {
    let mut p = vec![[0.0, 0.0, 0.0]];
    let pi = std::f64::consts::PI;
    for i in 0..=k {
        let a = pi * i as f64 / k as f64;
        p.push([a.cos(), a.sin(), 0.1 * i as f64]);
    }
    for i in 0..k {
        let a = pi * (i as f64 + 0.5) / k as f64;
        p.push([1.6 * a.cos(), 1.6 * a.sin(), -0.1]);
    }
    let f = (0..k).map(|i| vec![0, 1 + i, 2 + k + i, 2 + i]).collect();
    (p, f)
}

fn obj(mesh: &Mesh, tags: &[&str]) -> String {
    let mut text = write_obj(&[], &mesh.0, None, &mesh.1);
    for t in tags {
        text += "t ";
        text += t;
        text += "\n";
    }
    text
}

fn own_shapes() -> Vec<(String, String)> {
    let mut shapes = Vec::new();
    let eo = "interpolateboundary 1/0/0 2";
    let ec = "interpolateboundary 1/0/0 1";

    let tent = grid(4, 4, |i, j| {
        if (i, j) == (1, 1) || (i, j) == (2, 2) {
            0.8
        } else {
            0.0
        }
    });
    shapes.push(("tent".into(), obj(&tent, &[eo])));
    shapes.push(("tent_edgecorner".into(), obj(&tent, &[ec])));

    let mut edgecorner = grid(4, 4, |_, _| 0.0);
    append(
        &mut edgecorner,
        grid(4, 4, |i, _| 0.3 * (i as f64 - 1.5).powi(2)),
        4.0,
    );
    append(
        &mut edgecorner,
        grid(4, 4, |i, j| 0.2 * (i * j) as f64),
        8.0,
    );
    append(
        &mut edgecorner,
        grid(2, 2, |i, j| 0.1 * (i + j) as f64),
        12.0,
    );
    shapes.push(("edgecorner".into(), obj(&edgecorner, &[ec])));

    let corners = grid(5, 4, |i, j| 0.1 * ((i + 2 * j) % 3) as f64);
    shapes.push((
        "edgeonly_corners".into(),
        obj(
            &corners,
            &[eo, "corner 2/1/0 0 4 10.0", "corner 2/1/0 15 19 2.0"],
        ),
    ));

    let mut xord = half_fan(3);
    append(&mut xord, half_fan(4), 4.0);
    append(&mut xord, half_fan(5), 8.0);
    append(&mut xord, half_fan(6), 12.0);
    shapes.push(("xord_boundary".into(), obj(&xord, &[ec])));
    shapes.push(("xord_boundary_edgeonly".into(), obj(&xord, &[eo])));

    let nonquads = (
        vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.1],
            [2.0, 0.0, 0.0],
            [3.0, 0.2, -0.1],
            [0.0, 1.0, 0.2],
            [1.0, 1.0, 0.3],
            [2.0, 1.1, 0.1],
            [3.0, 1.0, 0.0],
            [0.5, 2.0, 0.0],
            [1.5, 2.2, 0.2],
            [2.5, 2.0, 0.1],
            [1.5, 3.0, 0.0],
        ],
        vec![
            vec![0, 1, 5, 4],
            vec![1, 2, 3, 7, 6, 5],
            vec![4, 5, 9, 11, 8],
            vec![5, 6, 10, 9],
            vec![6, 7, 10],
            vec![9, 10, 11],
        ],
    );
    shapes.push(("nonquads".into(), obj(&nonquads, &[ec])));
    shapes.push(("nonquads_edgeonly".into(), obj(&nonquads, &[eo])));

    // Semi-sharp crease chain ending inside the grid: darts at its ends.
    let dart = grid(5, 5, |i, j| 0.2 * ((i * 3 + j * 5) % 4) as f64);
    shapes.push((
        "dart_edgeonly".into(),
        obj(
            &dart,
            &[eo, "crease 2/1/0 11 12 2.0", "crease 2/1/0 12 13 2.0"],
        ),
    ));
    // An infinitely sharp interior crease across the grid, and a fractional one.
    shapes.push((
        "creases_mixed".into(),
        obj(
            &dart,
            &[
                ec,
                "crease 8/1/0 5 6 6 7 7 8 8 9 10.0",
                "crease 2/1/0 16 17 0.5",
            ],
        ),
    ));

    let cube = (
        vec![
            [-0.5, -0.5, -0.5],
            [0.5, -0.5, -0.5],
            [-0.5, 0.5, -0.5],
            [0.5, 0.5, -0.5],
            [-0.5, -0.5, 0.5],
            [0.5, -0.5, 0.5],
            [-0.5, 0.5, 0.5],
            [0.5, 0.5, 0.5],
        ],
        vec![
            vec![0, 2, 3, 1],
            vec![4, 5, 7, 6],
            vec![0, 1, 5, 4],
            vec![2, 6, 7, 3],
            vec![0, 4, 6, 2],
            vec![1, 3, 7, 5],
        ],
    );
    shapes.push(("cube".into(), obj(&cube, &[ec])));
    shapes.push((
        "cube_creases".into(),
        obj(
            &cube,
            &[ec, "crease 4/2/0 4 5 5 7 10.0 1.5", "corner 1/1/0 3 2.5"],
        ),
    ));

    // A 16-marker wing-like cage: 4 chordwise × 4 spanwise, tapered and cambered.
    let wing = grid(4, 4, |i, j| {
        0.15 * (j as f64) * (3.0 - j as f64) + 0.05 * i as f64
    });
    let wing = (
        wing.0
            .into_iter()
            .map(|p| [p[0] * 10.0, p[1] * (3.0 - 0.15 * p[0]), p[2]])
            .collect(),
        wing.1,
    );
    shapes.push(("wing_cage".into(), obj(&wing, &[ec])));
    shapes
}

/// OpenSubdiv's regression shapes (`regression/shapes/catmark_*.h`), read from an OpenSubdiv
/// checkout if given.
fn osd_shapes() -> Vec<(String, String)> {
    let Ok(dir) = std::env::var("NODUS_OSD_SHAPES") else {
        return Vec::new();
    };
    let names = [
        "catmark_tent",
        "catmark_edgecorner",
        "catmark_edgeonly",
        "catmark_xord_boundary",
        "catmark_nonquads",
        "catmark_dart_edgeonly",
    ];
    names
        .iter()
        .map(|name| {
            let path = Path::new(&dir).join(format!("{name}.h"));
            let source = std::fs::read_to_string(&path)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            // Each line of the shape is a C string literal "…\n".
            let text: String = source
                .lines()
                .filter_map(|l| {
                    let l = l.trim();
                    let inner = l.strip_prefix('"')?;
                    let end = inner.rfind('"')?;
                    Some(inner[..end].replace("\\n", "\n"))
                })
                .collect();
            (name.to_string(), text)
        })
        .collect()
}

#[test]
fn matches_opensubdiv_on_regression_shapes() {
    let Some(exe) = harness_or_skip() else {
        return;
    };
    let mut shapes = own_shapes();
    let external = osd_shapes();
    if external.is_empty() {
        eprintln!("(set NODUS_OSD_SHAPES=<OpenSubdiv>/regression/shapes to add the originals)");
    }
    shapes.extend(external);
    eprintln!("max |ours − OpenSubdiv| (refined points per level, level-{LEVELS} limits):");
    for (name, text) in &shapes {
        eprintln!("{}", compare(exe, name, text));
    }
}
