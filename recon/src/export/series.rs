//! Per-frame mesh files as an animated series: the file name of each frame and ParaView's
//! file-series index (`.series`, JSON, ParaView ≥ 5.5) that gives each file its time.
//!
//! # Files
//! Frame files are named `<stem>_<NNNNNN>.<ext>` with the 6-digit trial frame number
//! (`first_frame + i`), so they sort in time order and Blender's and ParaView's numbered-
//! sequence importers group them. The index `<stem>.<ext>.series` is
//! `{"file-series-version": "1.0", "files": [{"name": …, "time": t}, …]}` with `t = i /
//! frame_rate_hz` s from the first exported frame (the times the glTF animation uses);
//! opening it in ParaView loads the frames as one time-varying dataset, with the real time
//! axis, even when frames are missing.
//!
//! # References
//! ParaView User's Guide, "File series" (the `.series` JSON format).

use super::{ExportError, Reconstruction};

/// The file name of trial frame `trial_frame` in a series.
pub fn frame_file_name(stem: &str, trial_frame: usize, ext: &str) -> String {
    format!("{stem}_{trial_frame:06}.{ext}")
}

/// The `.series` index of the frames (indices into the frames, ascending) written as
/// [`frame_file_name`]`(stem, first_frame + i, ext)`, relative to the index's directory.
///
/// # Errors
/// [`ExportError`] from [`Reconstruction::validate`], or [`ExportError::FrameOutOfRange`].
pub fn series_json(
    rec: &Reconstruction,
    stem: &str,
    ext: &str,
    frames: &[usize],
) -> Result<String, ExportError> {
    rec.validate()?;
    let count = rec.frame_count();
    let mut files = Vec::with_capacity(frames.len());
    for &i in frames {
        if i >= count {
            return Err(ExportError::FrameOutOfRange { frame: i, count });
        }
        files.push(serde_json::json!({
            "name": frame_file_name(stem, rec.first_frame + i, ext),
            "time": i as f64 / rec.frame_rate_hz,
        }));
    }
    let doc = serde_json::json!({"file-series-version": "1.0", "files": files});
    Ok(serde_json::to_string_pretty(&doc).expect("JSON values serialize"))
}

impl Reconstruction {
    /// The same reconstruction with only the wing named `name` (for per-wing files), or
    /// `None` if there is no such wing.
    pub fn only_wing(&self, name: &str) -> Option<Reconstruction> {
        let wing = self.wings.iter().find(|w| w.name == name)?;
        Some(Reconstruction {
            wings: vec![wing.clone()],
            ..self.clone_without_wings()
        })
    }

    /// Indices of the frames in which at least one wing is fitted.
    pub fn fitted_frames(&self) -> Vec<usize> {
        (0..self.frame_count())
            .filter(|&i| self.wings.iter().any(|w| w.frames[i].is_some()))
            .collect()
    }

    fn clone_without_wings(&self) -> Reconstruction {
        Reconstruction {
            frame_rate_hz: self.frame_rate_hz,
            first_frame: self.first_frame,
            up: self.up,
            wings: Vec::new(),
        }
    }
}
