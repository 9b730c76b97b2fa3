//! `nodus-recon`: the science core of Nodus.
//!
//! Everything here is a pure, synchronous function of its arguments: no file system, no
//! network, no clock, no async runtime, no database. The server (`nodus`) reads files and
//! requests, calls these functions and stores what they return; a scientist can call them
//! the same way from a script or a notebook binding.
//!
//! The method is Koehler et al. (2012), *3D reconstruction and analysis of wing deformation
//! in free-flying dragonflies*, J. Exp. Biol. 215:3018–3027, with the conventions fixed in
//! the project's `METHOD.md`.
//!
//! # Units
//! World coordinates are millimetres in the calibration's frame; image coordinates are
//! pixels in the trial's image convention; angles are reported in degrees.
//!
//! # Layout
//! Modules arrive with the issues that need them (calibration and triangulation, templates
//! and subdivision, metrics); each opens with the model, formula, frames and units it uses.

pub mod calibrate;
pub mod camera;
pub mod distortion;
pub mod formats;
pub mod gapfill;
pub mod raster;
pub mod subdiv;
pub mod synth;
pub mod template;
pub mod triangulate;

#[cfg(test)]
mod testutil;
