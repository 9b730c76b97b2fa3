//! Deformation metrics of reconstructed wings (Koehler et al. 2012, "Wing deformation
//! analysis", Figs 5–9; docs/method.md, "Twist and camber" and "Stroke").
//!
//! # Layout
//! - [`plane`]: the tessellation-invariant least-squares plane Ω (eqs 4–5 with A_l once).
//! - [`boundary`]: leading / trailing / root / tip tags carried from the template's control
//!   edges onto a tessellation's boundary.
//! - [`section`]: robust plane–mesh sections chained by topology into ordered polylines.
//! - [`metrics`]: chord-wise and span-wise cuts, twist α_k, signed camber h_k, its position
//!   and ratio.
//! - [`spread`]: the s.d. of each cut's metrics over drawn surfaces, and whether the markers
//!   see them (identifiability).
//! - [`stroke`]: flapping angle, sub-frame stroke reversals, half-strokes, wing-beats, t/Γ.
//! - [`table`]: the tidy metrics and stroke CSVs.
//!
//! # Units
//! mm and degrees; stations, ratios, positions and t/Γ are fractions (the CSV writes stations
//! in percent).
//!
//! # Typical use
//! ```text
//! tess  = Tessellator::new(&refiner, 3)?.evaluate(&control);
//! tags  = BoundaryTags::carry(&tess.quads, control.len(), &template.edge_tags)?;
//! tris  = tess.triangles();
//! wing  = measure_wing(&Surface { positions: &tess.positions, triangles: &tris, tags: &tags },
//!                      root_marker, tip_marker, &Stations::default())?;
//! ```
//!
//! # References
//! - Koehler, Liang, Gaston, Wan & Dong (2012), *3D reconstruction and analysis of wing
//!   deformation in free-flying dragonflies*, J. Exp. Biol. 215:3018–3027.
//! - docs/method.md, "Twist and camber" (the plane's weights, the sections, the signs).

pub mod boundary;
pub mod metrics;
pub mod plane;
pub mod section;
pub mod spread;
pub mod stroke;
pub mod table;

pub use boundary::{BoundaryError, BoundaryTags, Side};
pub use metrics::{
    Cut, CutMetrics, Direction, MeasureError, Missing, Stations, Surface, WingMetrics, measure_cut,
    measure_wing, measure_wing_with,
};
pub use plane::{Plane, PlaneError, least_squares_plane};
pub use section::{Curve, CutPlane, End, MeshTopology, Section, section};
pub use spread::{CutSpread, Draws, MAX_RHO, MetricsSpread, spread};
pub use stroke::{
    HalfStroke, Reversal, ReversalKind, Stroke, StrokeError, StrokeFrame, analyse_stroke,
    flapping_angles, reversals,
};
pub use table::{METRICS_HEADER, MetricsRow, STROKE_HEADER, metrics_csv, num32, stroke_csv};

#[cfg(test)]
mod tests;
