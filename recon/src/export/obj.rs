//! Wavefront OBJ of one frame: every wing fitted in that frame as its own `o`/`g` group, with
//! `v` positions (mm, world frame), `vn` unit limit normals and faces `f a//a b//b …` (1-based,
//! quads stay quads, counter-clockwise seen from the normals' side).
//!
//! # Vertex order
//! Wings are written in [`Reconstruction::wings`] order; wing `w`'s tessellation vertex `i` is
//! OBJ vertex `1 + Σ n_u + i` over the fitted wings `u` written before it (and the same `vn`
//! index). Wings not fitted in the frame are left out and named in a `#` comment. Which
//! tessellation vertex is which is [`crate::subdiv::tessellate`]'s order: the first
//! control-vertex-count vertices are the limit points of the control vertices.

use std::fmt::Write as _;

use super::{ExportError, Reconstruction, num};

/// OBJ text of frame index `frame` (0-based into the frames; trial frame `first_frame + frame`).
///
/// # Units
/// Positions in mm, in the trial's world frame (no axis change).
///
/// # Errors
/// [`ExportError`] from [`Reconstruction::validate`], or [`ExportError::FrameOutOfRange`].
pub fn obj_frame(rec: &Reconstruction, frame: usize) -> Result<String, ExportError> {
    rec.validate_frame(frame)?;
    let mut out = String::new();
    let _ = writeln!(out, "# nodus-recon OBJ export");
    let _ = writeln!(
        out,
        "# trial frame {} (t = {:?} s), units mm, world up {}",
        rec.first_frame + frame,
        frame as f64 / rec.frame_rate_hz,
        rec.up.as_str()
    );
    let mut offset = 0;
    for wing in &rec.wings {
        let Some(f) = &wing.frames[frame] else {
            let _ = writeln!(out, "# wing {} not fitted in this frame", wing.name);
            continue;
        };
        let _ = writeln!(out, "o {}", wing.name);
        let _ = writeln!(out, "g {}", wing.name);
        for p in &f.positions {
            let _ = writeln!(out, "v {:?} {:?} {:?}", num(p[0]), num(p[1]), num(p[2]));
        }
        for n in &f.normals {
            let _ = writeln!(out, "vn {:?} {:?} {:?}", num(n[0]), num(n[1]), num(n[2]));
        }
        for face in 0..wing.faces.len() {
            out.push('f');
            for &v in wing.faces.face(face) {
                let k = offset + v + 1;
                let _ = write!(out, " {k}//{k}");
            }
            out.push('\n');
        }
        offset += f.positions.len();
    }
    Ok(out)
}
