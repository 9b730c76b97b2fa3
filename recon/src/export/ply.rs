//! ASCII PLY 1.0 of one frame, for ParaView, MeshLab and CloudCompare: every wing fitted in
//! the frame, concatenated in [`Reconstruction::wings`] order (see the vertex order in
//! [`super`]), with per-vertex `nx ny nz` unit limit normals and a per-face `wing` index.
//!
//! `wing` is the index into [`Reconstruction::wings`] (stable across frames even when a wing
//! is missing from one); `comment wing <index> <name>` lines in the header name them.
//! Coordinates are `double` mm in the world frame. ASCII rather than binary: exact f64 text,
//! diffable, and small at tessellation sizes (about 10⁴ vertices a frame).
//!
//! # References
//! Turk (1994), *The PLY polygon file format* (the header grammar and `list` properties).

use std::fmt::Write as _;

use super::{ExportError, Reconstruction, num};

/// PLY text of frame index `frame`.
///
/// # Units
/// mm, world frame.
///
/// # Errors
/// [`ExportError`] from [`Reconstruction::validate`], or [`ExportError::FrameOutOfRange`].
pub fn ply_frame(rec: &Reconstruction, frame: usize) -> Result<String, ExportError> {
    rec.validate_frame(frame)?;
    let fitted: Vec<_> = rec
        .wings
        .iter()
        .enumerate()
        .filter_map(|(w, wing)| wing.frames[frame].as_ref().map(|f| (w, wing, f)))
        .collect();
    let vertices: usize = fitted.iter().map(|(_, _, f)| f.positions.len()).sum();
    let faces: usize = fitted.iter().map(|(_, wing, _)| wing.faces.len()).sum();

    let mut out = String::new();
    out.push_str("ply\nformat ascii 1.0\n");
    let _ = writeln!(out, "comment nodus-recon PLY export, units mm");
    let _ = writeln!(out, "comment trial frame {}", rec.first_frame + frame);
    for (w, wing, _) in &fitted {
        // A header line ends at the newline, so a name cannot carry one.
        let _ = writeln!(out, "comment wing {w} {}", one_line(&wing.name));
    }
    let _ = writeln!(out, "element vertex {vertices}");
    for p in ["x", "y", "z", "nx", "ny", "nz"] {
        let _ = writeln!(out, "property double {p}");
    }
    let _ = writeln!(out, "element face {faces}");
    out.push_str("property list uchar int vertex_indices\nproperty int wing\nend_header\n");
    for (_, _, f) in &fitted {
        for (p, n) in f.positions.iter().zip(&f.normals) {
            let _ = writeln!(
                out,
                "{:?} {:?} {:?} {:?} {:?} {:?}",
                num(p[0]),
                num(p[1]),
                num(p[2]),
                num(n[0]),
                num(n[1]),
                num(n[2])
            );
        }
    }
    let mut offset = 0;
    for (w, wing, f) in &fitted {
        for face in 0..wing.faces.len() {
            let vs = wing.faces.face(face);
            let _ = write!(out, "{}", vs.len());
            for &v in vs {
                let _ = write!(out, " {}", offset + v);
            }
            let _ = writeln!(out, " {w}");
        }
        offset += f.positions.len();
    }
    Ok(out)
}

pub(crate) fn one_line(s: &str) -> String {
    s.replace(['\n', '\r'], " ")
}
