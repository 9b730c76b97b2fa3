//! Tidy CSV of the fitted control points: header `wing,frame,vertex,x_mm,y_mm,z_mm`, one row
//! per wing, frame and control vertex, sorted in that order (wings in
//! [`Reconstruction::wings`] order, frames ascending, vertices in template order).
//!
//! `frame` is the trial frame number (`first_frame + i`); `vertex` the 0-based control-vertex
//! index of the template; coordinates in mm in the world frame. Wing-frames that were not
//! fitted have no rows (so a row count is Σ over fitted wing-frames of the control-vertex
//! count). Names are quoted by the CSV rules when they need it.

use super::{ExportError, Reconstruction, num};

/// The control-point table of the whole reconstruction.
///
/// # Units
/// mm, world frame.
///
/// # Errors
/// [`ExportError`] from [`Reconstruction::validate`].
pub fn control_points_csv(rec: &Reconstruction) -> Result<String, ExportError> {
    rec.validate()?;
    let mut w = csv::Writer::from_writer(Vec::new());
    // Writing to a Vec cannot fail, and every record has the header's six fields.
    let row = |w: &mut csv::Writer<Vec<u8>>, fields: [&str; 6]| {
        w.write_record(fields).expect("csv into memory");
    };
    row(&mut w, ["wing", "frame", "vertex", "x_mm", "y_mm", "z_mm"]);
    for wing in &rec.wings {
        for (i, frame) in wing.frames.iter().enumerate() {
            let Some(frame) = frame else { continue };
            let trial_frame = (rec.first_frame + i).to_string();
            for (v, p) in frame.control.iter().enumerate() {
                let [x, y, z] = p.map(|c| format!("{:?}", num(c)));
                row(
                    &mut w,
                    [&wing.name, &trial_frame, &v.to_string(), &x, &y, &z],
                );
            }
        }
    }
    let bytes = w.into_inner().expect("csv into memory");
    Ok(String::from_utf8(bytes).expect("csv of UTF-8 fields is UTF-8"))
}
