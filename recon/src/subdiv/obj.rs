//! Wavefront OBJ text for control meshes, with RenderMan-style `t` tag lines: a pure parser
//! from `&str` and a writer to `String` (the server does the file I/O).
//!
//! Read: `v x y z [w]` (w ignored), `f a b c …` with 1-based or negative (relative) indices
//! and optional `/vt/vn` parts, and the tags OpenSubdiv's regression shapes use:
//! - `t interpolateboundary 1/0/0 m`: m = 1 edge-and-corner, 2 edge-only (0, "none", is
//!   rejected);
//! - `t crease 2k/1/0 a₀ b₀ … s` or `2k/k/0` with one sharpness per pair: consecutive vertex
//!   *pairs* are crease edges (as OpenSubdiv's regression harness reads them);
//! - `t corner k/1/0 v₀ … s` or `k/k/0`: sharp vertices.
//!
//! Other tags that change the surface (`hole`, `smoothtriangles`, `creasemethod`) are
//! rejected rather than silently ignored; `vt`, `vn`, `g`, `o`, `s`, `usemtl`, `mtllib` and
//! comments are ignored. Vertex order is kept exactly as in the file.
//!
//! Why not `tobj`: it renumbers vertices in order of first use by a face (so a vertex's
//! index would no longer be its line order, which marker correspondences depend on) and it
//! drops `t` tag lines.

use std::fmt::Write as _;

use super::tags::{BoundaryMode, Corner, Crease, Tags};

/// A control mesh read from OBJ text.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ObjMesh {
    /// Vertex positions in file order.
    pub positions: Vec<[f64; 3]>,
    /// Faces as 0-based vertex indices, in file order.
    pub faces: Vec<Vec<usize>>,
    /// Creases and corners from `t` lines; `boundary` from `interpolateboundary` or the default.
    pub tags: Tags,
    /// Whether an `interpolateboundary` tag was present.
    pub boundary_tagged: bool,
}

/// Why OBJ text could not be read; `line` is 1-based.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ObjError {
    #[error("line {line}: {message}")]
    Syntax { line: usize, message: String },
    #[error("line {line}: face index {index} does not name a vertex (there are {count} so far)")]
    BadIndex {
        line: usize,
        index: i64,
        count: usize,
    },
    #[error("line {line}: tag {name:?} is not supported")]
    UnsupportedTag { line: usize, name: String },
}

/// Parses OBJ text (see the module docs for what is read).
///
/// # Errors
/// [`ObjError`] naming the line of the first malformed statement, out-of-range face index or
/// unsupported tag.
pub fn parse_obj(text: &str) -> Result<ObjMesh, ObjError> {
    let mut mesh = ObjMesh::default();
    for (n, raw) in text.lines().enumerate() {
        let line = n + 1;
        let content = raw.split('#').next().unwrap_or("").trim();
        let mut words = content.split_whitespace();
        let Some(keyword) = words.next() else {
            continue;
        };
        let syntax = |message: &str| ObjError::Syntax {
            line,
            message: message.to_owned(),
        };
        match keyword {
            "v" => {
                let coords: Vec<f64> = words
                    .map(str::parse)
                    .collect::<Result<_, _>>()
                    .map_err(|_| syntax("a vertex needs numbers"))?;
                if coords.len() < 3 {
                    return Err(syntax("a vertex needs x, y and z"));
                }
                mesh.positions.push([coords[0], coords[1], coords[2]]);
            }
            "f" => {
                let count = mesh.positions.len();
                let face = words
                    .map(|w| {
                        let first = w.split('/').next().unwrap_or("");
                        let index: i64 = first
                            .parse()
                            .map_err(|_| syntax("a face index must be an integer"))?;
                        let resolved = if index > 0 {
                            index - 1
                        } else {
                            count as i64 + index
                        };
                        if index == 0 || resolved < 0 || resolved >= count as i64 {
                            return Err(ObjError::BadIndex { line, index, count });
                        }
                        Ok(resolved as usize)
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                mesh.faces.push(face);
            }
            "t" => parse_tag(&mut mesh, line, words.collect())?,
            _ => {}
        }
    }
    Ok(mesh)
}

fn parse_tag(mesh: &mut ObjMesh, line: usize, words: Vec<&str>) -> Result<(), ObjError> {
    let syntax = |message: &str| ObjError::Syntax {
        line,
        message: message.to_owned(),
    };
    let (name, counts) = match words.as_slice() {
        [name, counts, ..] => (*name, *counts),
        _ => return Err(syntax("a tag needs a name and int/float/string counts")),
    };
    let counts: Vec<usize> = counts
        .split('/')
        .map(str::parse)
        .collect::<Result<_, _>>()
        .map_err(|_| syntax("tag counts look like 2/1/0"))?;
    let [ni, nf, _ns] = counts[..] else {
        return Err(syntax("tag counts look like 2/1/0"));
    };
    let args = &words[2..];
    if args.len() < ni + nf {
        return Err(syntax("fewer tag arguments than the counts say"));
    }
    let ints: Vec<usize> = args[..ni]
        .iter()
        .map(|w| w.parse())
        .collect::<Result<_, _>>()
        .map_err(|_| syntax("tag integer arguments must be vertex indices"))?;
    let floats: Vec<f64> = args[ni..ni + nf]
        .iter()
        .map(|w| w.parse())
        .collect::<Result<_, _>>()
        .map_err(|_| syntax("tag float arguments must be numbers"))?;
    // One value for all, or one per element.
    let value = |i: usize| -> Result<f64, ObjError> {
        match floats.len() {
            1 => Ok(floats[0]),
            n if n > i => Ok(floats[i]),
            _ => Err(syntax("a tag needs one sharpness or one per element")),
        }
    };
    match name {
        "interpolateboundary" => match ints.first() {
            Some(1) => {
                mesh.tags.boundary = BoundaryMode::EdgeAndCorner;
                mesh.boundary_tagged = true;
            }
            Some(2) => {
                mesh.tags.boundary = BoundaryMode::EdgeOnly;
                mesh.boundary_tagged = true;
            }
            _ => {
                return Err(ObjError::UnsupportedTag {
                    line,
                    name: format!("interpolateboundary {:?}", ints.first()),
                });
            }
        },
        "crease" => {
            if !ints.len().is_multiple_of(2) {
                return Err(syntax("a crease tag lists vertex pairs"));
            }
            for (i, pair) in ints.chunks(2).enumerate() {
                mesh.tags.creases.push(Crease {
                    v0: pair[0],
                    v1: pair[1],
                    sharpness: value(i)?,
                });
            }
        }
        "corner" => {
            for (i, &v) in ints.iter().enumerate() {
                mesh.tags.corners.push(Corner {
                    vertex: v,
                    sharpness: value(i)?,
                });
            }
        }
        "facevaryinginterpolateboundary" | "facevaryingpropagatecorners" => {}
        other => {
            return Err(ObjError::UnsupportedTag {
                line,
                name: other.to_owned(),
            });
        }
    }
    Ok(())
}

/// Writes positions, optional per-vertex normals and faces as OBJ text (1-based indices,
/// `f a//a …` when normals are given). `header` lines are written as `#` comments first.
///
/// # Panics
/// If `normals` is given with a different length than `positions`.
pub fn write_obj<F: AsRef<[usize]>>(
    header: &[&str],
    positions: &[[f64; 3]],
    normals: Option<&[[f64; 3]]>,
    faces: &[F],
) -> String {
    let mut out = String::new();
    for h in header {
        let _ = writeln!(out, "# {h}");
    }
    // `{:?}` on f64 prints the shortest text that reads back to the same value; adding 0.0
    // turns −0.0 into 0.0.
    for p in positions {
        let _ = writeln!(out, "v {:?} {:?} {:?}", p[0] + 0.0, p[1] + 0.0, p[2] + 0.0);
    }
    if let Some(normals) = normals {
        assert_eq!(normals.len(), positions.len(), "one normal per vertex");
        for n in normals {
            let _ = writeln!(out, "vn {:?} {:?} {:?}", n[0] + 0.0, n[1] + 0.0, n[2] + 0.0);
        }
    }
    for f in faces {
        out.push('f');
        for &v in f.as_ref() {
            match normals {
                Some(_) => {
                    let _ = write!(out, " {}//{}", v + 1, v + 1);
                }
                None => {
                    let _ = write!(out, " {}", v + 1);
                }
            }
        }
        out.push('\n');
    }
    out
}
