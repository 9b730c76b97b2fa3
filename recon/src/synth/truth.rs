//! The true deformation metrics of a synthetic trial: [`crate::measure::measure_wing`] on the
//! dense true surface of every wing and frame (issue 6 item 6).
//!
//! The surface is the `SURFACE_NU × SURFACE_NV` grid of [`super::WingFrame::surface`]
//! (u = ξ/R, v = η/c(ξ)), triangulated by [`super::surface_faces`] (flipped on right wings,
//! whose template frame is mirrored into the world, so that triangle normals stay dorsal),
//! with its grid boundary tagged: v = 0 leading, v = 1 trailing, u = 0 root, u = 1 tip. A and
//! B are the true centres of the template's root and tip markers. These are exactly the
//! definitions the pipeline applies to a fitted surface, so the two tables compare like for
//! like; on this grid the measured values agree with the analytic deformation parameters to
//! camber ratio 0.0008 and twist gradient 0.0024 °/mm at worst (`measure` tests,
//! `synth_truth`).
//!
//! # Units
//! mm, degrees; frame numbers 1-based in the CSV.

use super::{SURFACE_NU, SURFACE_NV, Trial, surface_faces};
use crate::measure::{
    BoundaryTags, MeasureError, MeshTopology, MetricsRow, Side, Stations, Surface, WingMetrics,
    measure_wing_with,
};

/// The boundary tags of the dense surface grid (module docs).
pub fn surface_tags() -> BoundaryTags {
    let id = |i: usize, j: usize| i * SURFACE_NV + j;
    let mut edges = Vec::new();
    for i in 0..SURFACE_NU - 1 {
        edges.push(([id(i, 0), id(i + 1, 0)], Side::Leading));
        edges.push((
            [id(i, SURFACE_NV - 1), id(i + 1, SURFACE_NV - 1)],
            Side::Trailing,
        ));
    }
    for j in 0..SURFACE_NV - 1 {
        edges.push(([id(0, j), id(0, j + 1)], Side::Root));
        edges.push((
            [id(SURFACE_NU - 1, j), id(SURFACE_NU - 1, j + 1)],
            Side::Tip,
        ));
    }
    BoundaryTags::from_edges(edges)
}

/// The true metrics of every wing (trial wing order) and frame.
pub fn true_metrics(
    trial: &Trial,
    stations: &Stations,
) -> Vec<Vec<Result<WingMetrics, MeasureError>>> {
    let tags = surface_tags();
    trial
        .wings
        .iter()
        .enumerate()
        .map(|(wi, w)| {
            let mut faces = surface_faces();
            if w.id.side() < 0.0 {
                for f in &mut faces {
                    f.swap(1, 2);
                }
            }
            let topology = MeshTopology::new(&faces);
            let mi = |name: &str| {
                w.markers
                    .iter()
                    .position(|m| m.name == name)
                    .expect("the template names its own markers")
            };
            let (ri, ti) = (mi(&w.template.root_marker), mi(&w.template.tip_marker));
            trial
                .frames
                .iter()
                .map(|fr| {
                    let wf = &fr.wings[wi];
                    let pos: Vec<[f64; 3]> = wf.surface.iter().map(|p| (*p).into()).collect();
                    let s = Surface {
                        positions: &pos,
                        triangles: &faces,
                        tags: &tags,
                    };
                    let (root, tip) = (wf.markers[ri].into(), wf.markers[ti].into());
                    measure_wing_with(&s, &topology, root, tip, stations)
                })
                .collect()
        })
        .collect()
}

/// The true metrics as the metrics table (docs/method.md, "File formats"; wing names as in the
/// templates' files, frames from 1), the default stations. Wing-frames that cannot be measured
/// have no rows.
pub fn true_metrics_csv(trial: &Trial) -> String {
    let all = true_metrics(trial, &Stations::default());
    crate::measure::metrics_csv(trial.wings.iter().zip(&all).flat_map(|(w, frames)| {
        frames.iter().enumerate().filter_map(move |(f, m)| {
            m.as_ref().ok().map(|metrics| MetricsRow {
                wing: w.id.name(),
                frame: f + 1,
                metrics,
                spread: None,
            })
        })
    }))
}
