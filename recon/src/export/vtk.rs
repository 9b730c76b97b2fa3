//! Legacy VTK polydata (ASCII, `# vtk DataFile Version 3.0`) of one frame, which ParaView and
//! VisIt open directly: the wings fitted in the frame concatenated in
//! [`Reconstruction::wings`] order (see the vertex order in [`super`]), `POINTS` in mm
//! (world frame), `POLYGONS` (quads stay quads), `CELL_DATA` scalar `wing` (index into
//! [`Reconstruction::wings`]) and `POINT_DATA` `NORMALS` (unit limit normals).
//!
//! Version 3.0 rather than 5.1's offsets/connectivity layout because every VTK reader since
//! the 1990s reads it. The title line (at most 255 characters) names the frame and the wings.
//!
//! # References
//! VTK User's Guide, "VTK File Formats", simple legacy formats (dataset `POLYDATA`,
//! dataset attributes `SCALARS`, `NORMALS`).

use std::fmt::Write as _;

use super::ply::one_line;
use super::{ExportError, Reconstruction, num};

/// The legacy format's limit on the title line.
const VTK_TITLE_MAX: usize = 255;

/// VTK legacy text of frame index `frame`.
///
/// # Units
/// mm, world frame.
///
/// # Errors
/// [`ExportError`] from [`Reconstruction::validate`], or [`ExportError::FrameOutOfRange`].
pub fn vtk_frame(rec: &Reconstruction, frame: usize) -> Result<String, ExportError> {
    rec.validate_frame(frame)?;
    let fitted: Vec<_> = rec
        .wings
        .iter()
        .enumerate()
        .filter_map(|(w, wing)| wing.frames[frame].as_ref().map(|f| (w, wing, f)))
        .collect();
    let vertices: usize = fitted.iter().map(|(_, _, f)| f.positions.len()).sum();
    let faces: usize = fitted.iter().map(|(_, wing, _)| wing.faces.len()).sum();
    let sizes: usize = fitted
        .iter()
        .flat_map(|(_, wing, _)| (0..wing.faces.len()).map(|f| 1 + wing.faces.face(f).len()))
        .sum();

    let mut title = format!(
        "nodus-recon trial frame {}, units mm; wing:",
        rec.first_frame + frame
    );
    for (w, wing, _) in &fitted {
        let _ = write!(title, " {w}={}", one_line(&wing.name));
    }
    let title: String = title.chars().take(VTK_TITLE_MAX).collect();

    let mut out = String::new();
    let _ = writeln!(
        out,
        "# vtk DataFile Version 3.0\n{title}\nASCII\nDATASET POLYDATA"
    );
    let _ = writeln!(out, "POINTS {vertices} double");
    for (_, _, f) in &fitted {
        for p in &f.positions {
            let _ = writeln!(out, "{:?} {:?} {:?}", num(p[0]), num(p[1]), num(p[2]));
        }
    }
    let _ = writeln!(out, "POLYGONS {faces} {sizes}");
    let mut offset = 0;
    for (_, wing, f) in &fitted {
        for face in 0..wing.faces.len() {
            let vs = wing.faces.face(face);
            let _ = write!(out, "{}", vs.len());
            for &v in vs {
                let _ = write!(out, " {}", offset + v);
            }
            out.push('\n');
        }
        offset += f.positions.len();
    }
    let _ = writeln!(
        out,
        "CELL_DATA {faces}\nSCALARS wing int 1\nLOOKUP_TABLE default"
    );
    for (w, wing, _) in &fitted {
        for _ in 0..wing.faces.len() {
            let _ = writeln!(out, "{w}");
        }
    }
    let _ = writeln!(out, "POINT_DATA {vertices}\nNORMALS normals double");
    for (_, _, f) in &fitted {
        for n in &f.normals {
            let _ = writeln!(out, "{:?} {:?} {:?}", num(n[0]), num(n[1]), num(n[2]));
        }
    }
    Ok(out)
}
