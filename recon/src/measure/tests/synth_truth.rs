//! The synthetic truth check: measure the synth's dense true surfaces and compare with the
//! deformation parameters it was built from (twist gradient g, section camber ratio κ(ξ)).

use super::super::{BoundaryTags, Side, Stations, Surface, measure_wing};
use crate::synth::{SURFACE_NU, SURFACE_NV, SynthOptions, generate, surface_faces};

/// Every wing and frame of the demo trial, the synth's 31 × 9 dense true surface, the
/// template's root and tip markers; the true κ is taken at ξ = ξ_root + k(ξ_tip − ξ_root)
/// (AB ≈ the span axis) and the slope of α_k against that ξ is compared with g.
#[test]
fn dense_truth_against_parameters() {
    let trial = generate(&SynthOptions::demo()).unwrap();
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
    let tags = BoundaryTags::from_edges(edges);
    let stations = Stations::default();
    let (mut n, mut sq_ratio, mut worst_ratio, mut sq_grad, mut worst_grad, mut missing) =
        (0usize, 0.0f64, 0.0f64, 0.0f64, 0.0f64, 0usize);
    let mut n_grad = 0usize;
    for (wi, w) in trial.wings.iter().enumerate() {
        let mut faces = surface_faces();
        if w.id.side() < 0.0 {
            // Right wings are mirrored into the world: flip so the winding stays dorsal.
            for f in &mut faces {
                f.swap(1, 2);
            }
        }
        let mi = |name: &str| w.markers.iter().position(|m| m.name == name).unwrap();
        let (ri, ti) = (mi(&w.template.root_marker), mi(&w.template.tip_marker));
        let (xr, xt) = (w.markers[ri].xi_mm, w.markers[ti].xi_mm);
        for fr in &trial.frames {
            let wf = &fr.wings[wi];
            let pos: Vec<[f64; 3]> = wf.surface.iter().map(|p| (*p).into()).collect();
            let s = Surface {
                positions: &pos,
                triangles: &faces,
                tags: &tags,
            };
            let m =
                measure_wing(&s, wf.markers[ri].into(), wf.markers[ti].into(), &stations).unwrap();
            let mut xs = Vec::new();
            let mut ts = Vec::new();
            for cut in &m.chordwise {
                let Ok(r) = &cut.result else {
                    missing += 1;
                    continue;
                };
                let xi = xr + cut.station * (xt - xr);
                let truth = w.deform.camber_ratio_at(&wf.deform, xi, w.planform.span_mm);
                let e = r.camber_ratio - truth;
                sq_ratio += e * e;
                worst_ratio = worst_ratio.max(e.abs());
                n += 1;
                xs.push(xi);
                ts.push(r.twist_deg);
            }
            // Least-squares slope of α against ξ.
            let k = xs.len() as f64;
            let (mx, mt) = (xs.iter().sum::<f64>() / k, ts.iter().sum::<f64>() / k);
            let sxx: f64 = xs.iter().map(|x| (x - mx).powi(2)).sum();
            let sxt: f64 = xs.iter().zip(&ts).map(|(x, t)| (x - mx) * (t - mt)).sum();
            let e = sxt / sxx - wf.deform.twist_deg_per_mm;
            sq_grad += e * e;
            worst_grad = worst_grad.max(e.abs());
            n_grad += 1;
        }
    }
    let rms_ratio = (sq_ratio / n as f64).sqrt();
    let rms_grad = (sq_grad / n_grad as f64).sqrt();
    eprintln!(
        "synth truth: {n} cuts ({missing} missing), camber ratio error RMS {rms_ratio:.5} max \
         {worst_ratio:.5}; twist gradient error over {n_grad} wing-frames RMS {rms_grad:.5} \
         max {worst_grad:.5} deg/mm"
    );
    // The tolerances for the analytic plates (camber ratio 0.002, twist gradient
    // 0.05 °/mm); measured here: RMS 0.00035 / max 0.0008 and RMS 0.0012 / max 0.0024 °/mm.
    assert_eq!(missing, 0);
    assert!(worst_ratio < 0.002, "{worst_ratio}");
    assert!(worst_grad < 0.05, "{worst_grad}");
}
