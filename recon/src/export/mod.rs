//! Exports of an animated multi-wing reconstruction: pure writers from a [`Reconstruction`]
//! in memory to bytes or text (the server does the file I/O).
//!
//! # Model
//! A [`Reconstruction`] is one operator's fit of a trial: a frame rate, the trial's world "up"
//! axis and a list of [`WingTrack`]s. A wing has a name, a fixed tessellation topology
//! ([`Faces`]: the quads of a limit tessellation, or triangles) and, per exported frame, either
//! a [`WingFrame`] (tessellation vertex positions, unit limit normals and the fitted control
//! points) or `None` where the wing was not fitted. Frame `i` of every wing is trial frame
//! `first_frame + i`, at time `i / frame_rate_hz` s from the first exported frame.
//!
//! # Units and conventions
//! - Input: world millimetres in the calibration's frame (docs/method.md), normals unit length,
//!   faces counter-clockwise seen from the side the normals point to (the dorsal side for a
//!   template wound +z dorsal).
//! - OBJ, PLY, VTK, CSV: millimetres in the world frame, unchanged; f64 written as the
//!   shortest text that reads back to the same value.
//! - glTF: metres (`× 1e-3`, glTF 2.0 §3.4 "units for all linear distances are meters") and
//!   +Y up, right-handed (§3.4), by the proper rotation [`UpAxis::to_gltf`]; stored as f32.
//! - Vertex order: tessellation vertex `i` of a wing is written as that wing's vertex `i`; in
//!   files holding several wings, the wings follow one another in [`Reconstruction::wings`]
//!   order, so wing `w`'s vertex `i` has index `Σ_{u<w} n_u + i` (0-based).
//!
//! # Layout
//! - [`obj`]: Wavefront OBJ of one frame, one `o`/`g` group per wing.
//! - [`glb`]: binary glTF 2.0 of the whole trial, one mesh per wing animated by morph targets.
//! - [`control`]: tidy CSV of the control points, one row per wing, frame and control vertex.
//! - [`ply`]: ASCII PLY of one frame with normals and a per-face wing index.
//! - [`vtk`]: legacy VTK polydata (ASCII) of one frame, for ParaView.
//! - [`series`]: per-frame file names and ParaView's `.series` index of an animated series.

pub mod control;
pub mod glb;
pub mod obj;
pub mod ply;
pub mod series;
pub mod vtk;

pub use control::control_points_csv;
pub use glb::{GlbOptions, glb};
pub use obj::obj_frame;
pub use ply::ply_frame;
pub use series::{frame_file_name, series_json};
pub use vtk::vtk_frame;

/// An animated multi-wing reconstruction of one trial, as the exporters read it.
#[derive(Debug, Clone, PartialEq)]
pub struct Reconstruction {
    /// Camera frame rate (Hz); gives the glTF animation's time axis.
    pub frame_rate_hz: f64,
    /// Trial frame number of frame 0 of every wing (written in the CSV's `frame` column and
    /// in file comments), so an exported range keeps the trial's numbering.
    pub first_frame: usize,
    /// The trial's world up axis; only glTF, which fixes +Y up, uses it.
    pub up: UpAxis,
    /// The wings, in the order they are written.
    pub wings: Vec<WingTrack>,
}

/// One wing across the trial.
#[derive(Debug, Clone, PartialEq)]
pub struct WingTrack {
    /// Wing name (e.g. `hindwing-left`); becomes the OBJ group, glTF mesh and CSV `wing`.
    pub name: String,
    /// The tessellation's faces, the same in every frame.
    pub faces: Faces,
    /// One entry per frame; `None` where the wing was not fitted.
    pub frames: Vec<Option<WingFrame>>,
}

/// A fitted wing in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct WingFrame {
    /// Tessellation vertex positions (mm), one per topology vertex.
    pub positions: Vec<[f64; 3]>,
    /// Unit limit normals, parallel to `positions`.
    pub normals: Vec<[f64; 3]>,
    /// The fitted control points (mm), in template vertex order.
    pub control: Vec<[f64; 3]>,
}

impl WingFrame {
    /// A frame from a limit tessellation and the control points it was evaluated from.
    pub fn from_tessellation(t: &crate::subdiv::Tessellation, control: Vec<[f64; 3]>) -> Self {
        Self {
            positions: t.positions.clone(),
            normals: t.normals.clone(),
            control,
        }
    }
}

/// A fixed face list: quads (as [`crate::subdiv::Tessellation::quads`]) or triangles.
#[derive(Debug, Clone, PartialEq)]
pub enum Faces {
    /// Counter-clockwise quads.
    Quads(Vec<[usize; 4]>),
    /// Counter-clockwise triangles.
    Triangles(Vec<[usize; 3]>),
}

impl Faces {
    /// Number of faces (quads count once).
    pub fn len(&self) -> usize {
        match self {
            Faces::Quads(q) => q.len(),
            Faces::Triangles(t) => t.len(),
        }
    }

    /// Whether there are no faces.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Face `f`'s vertex indices.
    pub(crate) fn face(&self, f: usize) -> &[usize] {
        match self {
            Faces::Quads(q) => &q[f],
            Faces::Triangles(t) => &t[f],
        }
    }

    /// The faces as triangles; a quad is split along its 0–2 diagonal into `[a, b, c]` and
    /// `[a, c, d]`, as [`crate::subdiv::Tessellation::triangles`] does.
    pub fn triangles(&self) -> Vec<[usize; 3]> {
        match self {
            Faces::Quads(q) => q
                .iter()
                .flat_map(|&[a, b, c, d]| [[a, b, c], [a, c, d]])
                .collect(),
            Faces::Triangles(t) => t.clone(),
        }
    }

    fn max_index(&self) -> Option<usize> {
        (0..self.len())
            .flat_map(|f| self.face(f).iter().copied())
            .max()
    }
}

/// The trial's world axis that points up (docs/method.md, "Stroke": default +Z).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum UpAxis {
    PlusX,
    MinusX,
    PlusY,
    MinusY,
    #[default]
    PlusZ,
    MinusZ,
}

impl UpAxis {
    /// The rotation (det +1, rows) taking world coordinates to glTF's +Y-up frame: the up axis
    /// goes to +Y. For +Z up it is `(x, y, z) → (x, z, −y)`, as Blender's glTF exporter does;
    /// +Y up is the identity; the others are a quarter or half turn about one axis.
    pub fn to_gltf(self) -> [[f64; 3]; 3] {
        match self {
            UpAxis::PlusZ => [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]],
            UpAxis::MinusZ => [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],
            UpAxis::PlusY => [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            UpAxis::MinusY => [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]],
            UpAxis::PlusX => [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
            UpAxis::MinusX => [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
        }
    }

    /// The axis as docs/method.md and the trial record write it: `+X`, `-X`, …, `+Z`, `-Z`.
    pub fn as_str(self) -> &'static str {
        match self {
            UpAxis::PlusX => "+X",
            UpAxis::MinusX => "-X",
            UpAxis::PlusY => "+Y",
            UpAxis::MinusY => "-Y",
            UpAxis::PlusZ => "+Z",
            UpAxis::MinusZ => "-Z",
        }
    }
}

/// Why a reconstruction cannot be exported.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExportError {
    /// The frame rate is not a positive finite number.
    #[error("frame rate {hz} Hz is not a positive finite number")]
    FrameRate { hz: f64 },
    /// Two wings have different numbers of frames.
    #[error("wing {wing:?} has {found} frames, the first wing has {expected}")]
    FrameCount {
        wing: String,
        expected: usize,
        found: usize,
    },
    /// A requested frame (index into the frames, not trial number) does not exist.
    #[error("frame index {frame} is out of range (there are {count} frames)")]
    FrameOutOfRange { frame: usize, count: usize },
    /// A requested frame range (indices into the frames) is empty or reaches past the end.
    #[error("frame range {start}..{end} is empty or beyond the {count} frames")]
    FrameRange {
        start: usize,
        end: usize,
        count: usize,
    },
    /// Two wings share a name (the name is the group, mesh and CSV key).
    #[error("two wings are named {wing:?}")]
    DuplicateName { wing: String },
    /// A wing's frame has a different number of positions, normals or control points from
    /// the wing's first fitted frame (or, for positions, from what the faces reference).
    #[error("wing {wing:?}, frame index {frame}: {what} has {found} entries, expected {expected}")]
    VertexCount {
        wing: String,
        frame: usize,
        what: &'static str,
        expected: usize,
        found: usize,
    },
    /// A face refers to a vertex beyond the wing's positions.
    #[error("wing {wing:?}: a face refers to vertex {index}, but there are {count} vertices")]
    FaceIndex {
        wing: String,
        index: usize,
        count: usize,
    },
    /// A position, normal or control point is NaN or infinite.
    #[error("wing {wing:?}, frame index {frame}: {what} {index} is not finite")]
    NonFinite {
        wing: String,
        frame: usize,
        what: &'static str,
        index: usize,
    },
}

impl Reconstruction {
    /// Number of frames (of every wing; 0 without wings).
    pub fn frame_count(&self) -> usize {
        self.wings.first().map_or(0, |w| w.frames.len())
    }

    /// Checks what every writer relies on: a positive frame rate, the same frame count for
    /// every wing, unique names, per wing the same vertex and control-point counts in every
    /// fitted frame, faces within the vertices, and finite numbers.
    ///
    /// # Errors
    /// The first [`ExportError`] found.
    pub fn validate(&self) -> Result<(), ExportError> {
        if !(self.frame_rate_hz > 0.0 && self.frame_rate_hz.is_finite()) {
            return Err(ExportError::FrameRate {
                hz: self.frame_rate_hz,
            });
        }
        let frames = self.frame_count();
        for (w, wing) in self.wings.iter().enumerate() {
            if wing.frames.len() != frames {
                return Err(ExportError::FrameCount {
                    wing: wing.name.clone(),
                    expected: frames,
                    found: wing.frames.len(),
                });
            }
            if self.wings[..w].iter().any(|o| o.name == wing.name) {
                return Err(ExportError::DuplicateName {
                    wing: wing.name.clone(),
                });
            }
            wing.validate()?;
        }
        Ok(())
    }

    /// [`Self::validate`], then that `frame` is an index into the frames.
    pub(crate) fn validate_frame(&self, frame: usize) -> Result<(), ExportError> {
        self.validate()?;
        let count = self.frame_count();
        if frame >= count {
            return Err(ExportError::FrameOutOfRange { frame, count });
        }
        Ok(())
    }
}

impl WingTrack {
    /// Vertex count of the tessellation: that of the first fitted frame, or one more than
    /// the largest face index when the wing is never fitted.
    pub fn vertex_count(&self) -> usize {
        self.frames
            .iter()
            .flatten()
            .next()
            .map(|f| f.positions.len())
            .unwrap_or_else(|| self.faces.max_index().map_or(0, |m| m + 1))
    }

    fn validate(&self) -> Result<(), ExportError> {
        let Some(first) = self.frames.iter().flatten().next() else {
            return Ok(());
        };
        let n = first.positions.len();
        let nc = first.control.len();
        if let Some(index) = self.faces.max_index().filter(|&m| m >= n) {
            return Err(ExportError::FaceIndex {
                wing: self.name.clone(),
                index,
                count: n,
            });
        }
        for (i, frame) in self.frames.iter().enumerate() {
            let Some(frame) = frame else { continue };
            let lists = [
                ("positions", &frame.positions, n),
                ("normals", &frame.normals, n),
                ("control points", &frame.control, nc),
            ];
            for (what, list, expected) in lists {
                if list.len() != expected {
                    return Err(ExportError::VertexCount {
                        wing: self.name.clone(),
                        frame: i,
                        what,
                        expected,
                        found: list.len(),
                    });
                }
                if let Some(index) = list.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
                    return Err(ExportError::NonFinite {
                        wing: self.name.clone(),
                        frame: i,
                        what,
                        index,
                    });
                }
            }
        }
        Ok(())
    }
}

/// `{:?}` on f64 prints the shortest text that reads back to the same value; adding 0.0 turns
/// −0.0 into 0.0 so that equal meshes give equal text.
pub(crate) fn num(x: f64) -> impl std::fmt::Debug {
    x + 0.0
}

#[cfg(test)]
mod tests;
