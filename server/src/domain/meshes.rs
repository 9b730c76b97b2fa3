//! A reconstruction's surfaces as files, made from its stored result and the wing templates it
//! was made with (the `make` of [`super::derived::of_reconstruction`]; blocking, CPU-bound):
//! one wing's surface in one frame as OBJ, PLY or VTK, its control points as CSV, and every
//! wing through the trial as binary glTF. Meshes are in mm in the world frame, with the
//! deformable fit or a rigid baseline as the surfaces ([`Surfaces`]).

use nodus_recon::export as rexport;
use nodus_recon::export::{GlbOptions, glb};
use nodus_recon::pipeline::{self, Reconstruction, Surfaces, WingInput};

use super::{Error, Result};
use crate::exports::MeshFormat;
use crate::store::{self, Db};

/// A single mesh file of one wing: `{wing}.obj`, `{wing}.ply`, `{wing}.vtk` (one frame) or
/// `{wing}-control.csv` (its control points).
#[derive(Debug, Clone)]
pub struct MeshFile {
    pub wing: String,
    /// The mesh format; `None` for the control points.
    pub format: Option<MeshFormat>,
}

impl MeshFile {
    /// The file named `file`; not found for any other name.
    pub fn parse(file: &str) -> Result<Self> {
        if let Some(w) = file.strip_suffix("-control.csv") {
            return Ok(Self {
                wing: w.to_owned(),
                format: None,
            });
        }
        let (w, ext) = file.rsplit_once('.').unwrap_or((file, ""));
        let format = match ext {
            "obj" => MeshFormat::Obj,
            "ply" => MeshFormat::Ply,
            "vtk" => MeshFormat::Vtk,
            _ => {
                return Err(Error::NotFound(format!(
                    "no mesh file {file:?}: the files are {{wing}}.obj, {{wing}}.ply, \
                     {{wing}}.vtk and {{wing}}-control.csv"
                )));
            }
        };
        Ok(Self {
            wing: w.to_owned(),
            format: Some(format),
        })
    }

    /// The file's media type.
    pub fn media(&self) -> &'static str {
        match self.format {
            Some(MeshFormat::Obj) => "model/obj",
            Some(MeshFormat::Ply) => "application/x-ply",
            Some(MeshFormat::Vtk) => "application/x-vtk",
            _ => "text/csv; charset=utf-8",
        }
    }
}

/// The frame rate (Hz) of reconstruction `r`'s trial, if the trial is still there.
pub async fn trial_rate(
    db: &Db,
    r: &store::reconstructions::Reconstruction,
) -> Result<Option<f64>> {
    Ok(store::trials::get(db.read(), r.trial_id)
        .await?
        .map(|t| t.frame_rate_hz))
}

/// The frame rate the surfaces are timed by: the trial's, else the one the pipeline ran with,
/// else 1 Hz.
fn rate(trial_rate: Option<f64>, rec: &Reconstruction) -> f64 {
    trial_rate
        .or(rec.options.frame_rate_hz)
        .filter(|r| *r > 0.0)
        .unwrap_or(1.0)
}

/// What a mesh file holds.
#[derive(Debug, Clone)]
pub struct MeshRequest {
    pub reconstruction_id: i64,
    pub file: MeshFile,
    /// The trial frame number (1-based); required for OBJ, PLY and VTK, for the control points
    /// it keeps only that frame.
    pub frame: Option<i64>,
    pub surfaces: Surfaces,
    /// The trial's frame rate ([`trial_rate`]).
    pub trial_rate: Option<f64>,
}

/// The mesh file `req` asks for.
///
/// # Errors
/// Not found without the wing, or without its surface at the frame; invalid `frame` outside
/// the reconstruction's frames.
pub fn mesh(rec: &Reconstruction, wings: &[WingInput], req: &MeshRequest) -> Result<Vec<u8>> {
    let wing = &req.file.wing;
    if !rec.wings.iter().any(|w| w.name == *wing) {
        return Err(Error::NotFound(format!(
            "reconstruction {} has no wing {wing:?}",
            req.reconstruction_id
        )));
    }
    let index = req.frame.map(|f| frame_index(rec, f)).transpose()?;
    let rate = rate(req.trial_rate, rec);
    // Only what the file holds: that wing, that frame (or all of them for the control
    // points, whose tessellation is not written, so level 0 does).
    let selection = pipeline::Selection {
        wing: Some(wing),
        frames: index.map_or(0..rec.frames, |i| i..i + 1),
        level: match req.file.format {
            Some(_) => rec.options.level,
            None => 0,
        },
    };
    let view = pipeline::export_selection(rec, wings, rate, req.surfaces, &selection)
        .map_err(Error::internal)?;
    let mut one = view
        .only_wing(wing)
        .ok_or_else(|| Error::NotFound(format!("no wing {wing:?}")))?;
    if let Some(i) = index
        && one.wings[0].frames[i].is_none()
    {
        return Err(Error::NotFound(format!(
            "wing {wing:?} has no {:?} surface at frame {}",
            req.surfaces,
            rec.first_frame + i
        )));
    }
    let text = match (req.file.format, index) {
        (Some(MeshFormat::Obj), Some(i)) => rexport::obj_frame(&one, i),
        (Some(MeshFormat::Ply), Some(i)) => rexport::ply_frame(&one, i),
        (Some(MeshFormat::Vtk), Some(i)) => rexport::vtk_frame(&one, i),
        (_, Some(i)) => {
            // Only that frame, keeping its trial number.
            let track = &mut one.wings[0];
            track.frames = vec![track.frames[i].take()];
            one.first_frame += i;
            rexport::control_points_csv(&one)
        }
        (_, None) => rexport::control_points_csv(&one),
    }
    .map_err(Error::internal)?;
    Ok(text.into_bytes())
}

/// The index into the reconstruction's frames of trial frame `f`; invalid `frame` outside them.
fn frame_index(rec: &Reconstruction, f: i64) -> Result<usize> {
    let first = rec.first_frame as i64;
    let last = first + rec.frames as i64 - 1;
    if f < first || f > last {
        return Err(Error::invalid(
            "frame",
            format!("frame {f} is outside this reconstruction's frames {first}–{last}"),
        ));
    }
    Ok((f - first) as usize)
}

/// Every wing's `surfaces` through the trial as binary glTF (one morph target per fitted
/// frame, animated at the trial's rate; `nodus_recon::export::glb`).
///
/// # Errors
/// A conflict if there are no surfaces to export.
pub fn wings_glb(
    rec: &Reconstruction,
    wings: &[WingInput],
    surfaces: Surfaces,
    trial_rate: Option<f64>,
) -> Result<Vec<u8>> {
    let rate = rate(trial_rate, rec);
    let view = pipeline::export_view_of(rec, wings, rate, surfaces).map_err(Error::internal)?;
    glb(&view, &GlbOptions::default())
        .map_err(|e| Error::Conflict(format!("no surfaces to export: {e}")))
}
