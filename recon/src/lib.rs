//! `nodus-recon`: the science core of Nodus.
//!
//! Everything here is a pure, synchronous function of its arguments: no file system, no
//! network, no clock, no async runtime, no database. The server (`nodus`) reads files and
//! requests, calls these functions and stores what they return; a scientist can call them
//! the same way from a script or a notebook binding.
//!
//! The method is Koehler et al. (2012), *3D reconstruction and analysis of wing deformation
//! in free-flying dragonflies*, J. Exp. Biol. 215:3018–3027, with the conventions Nodus fixes
//! where the paper leaves them open, all written down in `docs/method.md`.
//!
//! # Units
//! World coordinates are millimetres in the calibration's frame; image coordinates are
//! pixels in the trial's image convention; angles are reported in degrees.
//!
//! # Layout
//! Modules arrive with the issues that need them; each opens with the model, formula, frames
//! and units it uses.
//! - `accuracy`: scoring reconstructions against expert masks (TP/FP/FN, a_t, Table 2, Fig. 4).
//! - `aggregate`: error bars across operators (mean, s.d., 95 % CI, marker spread, outliers).
//! - `camera`: the 11-parameter DLT, its centre, RQ decomposition and image conventions.
//! - `calibrate`: DLT calibration from a rig (normalized + LM, or DLTdv's) and its report.
//! - `triangulate`: DLTdv-exact and optimal triangulation, xyzres, outlier camera, epipolar lines.
//! - `distortion`: Brown–Conrady camera profiles and undistortion.
//! - `gapfill`: natural-cubic-spline gap filling with per-sample provenance.
//! - `export`: OBJ, binary glTF, control-point CSV, PLY and VTK writers of a reconstruction.
//! - `fit`: per-frame deformable fit of a template to 3D markers (thin-plate, Huber) and rigid baselines.
//! - `formats`: DLTdv / easyWand / Argus files, parsed from `&str` and written to `String`.
//! - `raster`: projection of triangle meshes through a DLT and rasterization.
//! - `subdiv`: Catmull-Clark subdivision surfaces as OpenSubdiv 3.x defines them.
//! - `measure`: least-squares plane, plane–mesh sections, twist, camber and stroke timing.
//! - `meso`: the mesosurface: template UV, height maps, displacement, venation textures.
//! - `pipeline`: the whole reconstruction of one digitization (triangulate → fill → fit → measure).
//! - `stats`: order statistics (the median) shared by the pooling modules.
//! - `synth`: synthetic dragonfly trials with known ground truth.
//! - `sync`: per-camera frame offsets (clicks and masks at the trial's times).
//! - `template`: wing templates, the control meshes surfaces are fitted from.
//! - `track`: sub-pixel dot centres and multi-camera marker tracking.

pub mod accuracy;
pub mod aggregate;
pub mod calibrate;
pub mod camera;
pub mod distortion;
pub mod export;
pub mod fit;
pub mod formats;
pub mod gapfill;
pub mod measure;
pub mod meso;
mod parallel;
pub mod pipeline;
pub mod raster;
mod stats;
pub mod subdiv;
pub mod sync;
pub mod synth;
pub mod template;
pub mod track;
pub mod triangulate;

#[cfg(test)]
mod testutil;
