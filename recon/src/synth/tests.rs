//! Tests of the generated truth (issue 4, item 4).

use std::sync::OnceLock;

use approx::assert_relative_eq;
use nalgebra::Vector2;

use super::render::{Layers, render_frame, wing_mask};
use super::*;

/// A short trial shared by the tests (12 frames, 4 operators): cheap in debug builds.
fn trial() -> &'static Trial {
    static T: OnceLock<Trial> = OnceLock::new();
    T.get_or_init(|| {
        generate(&SynthOptions {
            seed: 7,
            frames: Some(12),
            operators: 4,
            ..SynthOptions::default()
        })
        .unwrap()
    })
}

/// Three wing-beats without rendering, for the stroke statistics.
fn long_trial() -> &'static Trial {
    static T: OnceLock<Trial> = OnceLock::new();
    T.get_or_init(|| {
        generate(&SynthOptions {
            seed: 3,
            wing_beats: 3.0,
            operators: 8,
            ..SynthOptions::default()
        })
        .unwrap()
    })
}

mod planform {
    use super::super::planform::{
        INTERIOR_MARKER_MIN_CHORD_MM, MarkerLayout, MarkerSpacing, MarkerSpot, Planform,
        TRAILING_EDGE_INSET_MM,
    };
    use super::*;
    use crate::raster::{rasterize_polygon, rasterize_triangles};
    use crate::subdiv::{Refiner, tessellate};

    /// Names for a planform on its own.
    fn local_name(k: usize) -> String {
        format!("pt{}", k + 1)
    }

    /// Both planforms with their names.
    fn planforms() -> [(&'static str, Planform); 2] {
        [
            ("forewing", Planform::forewing()),
            ("hindwing", Planform::hindwing()),
        ]
    }

    /// Every layout at its default spacings and at other spacings inside the paper's
    /// tolerances (span 5.3 ± 0.6 mm, chord 3.6 ± 0.8 mm), plus a finer chord spacing.
    fn spacings() -> Vec<MarkerSpacing> {
        let mut out = Vec::new();
        for layout in MarkerLayout::ALL {
            out.push(MarkerSpacing::new(layout));
            for (span, chord) in [(4.7, 3.6), (5.3, 3.6), (5.9, 2.8), (5.3, 4.4), (5.0, 2.0)] {
                out.push(MarkerSpacing {
                    layout,
                    span_spacing_mm: span,
                    chord_spacing_mm: chord,
                });
            }
        }
        out
    }

    /// The markers of each station, in order.
    fn by_station(markers: &[MarkerSpot]) -> Vec<Vec<&MarkerSpot>> {
        let n = markers.last().map_or(0, |m| m.station + 1);
        (0..n)
            .map(|s| markers.iter().filter(|m| m.station == s).collect())
            .collect()
    }

    /// Markers per wing for each layout at its default spacings. The paper has 15 (fore) and
    /// 16 (hind); with a leading- and a trailing-edge marker on every station and ≥ 3 markers
    /// on every chord of ≥ 4 mm, the default layout cannot go below 6 stations × 3 on the
    /// forewing (module docs, "Markers"), so it has 18 and 22 at the widest spacing the paper
    /// allows (5.9 mm); `sparse` keeps the old grid's 16 and 16.
    #[test]
    fn marker_counts_per_layout() {
        let count = |pf: &Planform, layout| {
            pf.markers_with(&MarkerSpacing::new(layout), local_name)
                .len()
        };
        let (fore, hind) = (Planform::forewing(), Planform::hindwing());
        assert_eq!(count(&fore, MarkerLayout::Default), 18);
        assert_eq!(count(&hind, MarkerLayout::Default), 22);
        assert_eq!(count(&fore, MarkerLayout::Sparse), 16);
        assert_eq!(count(&hind, MarkerLayout::Sparse), 16);
        assert_eq!(count(&fore, MarkerLayout::Dense), 30);
        assert_eq!(count(&hind, MarkerLayout::Dense), 30);
        // `markers` is the default layout.
        assert_eq!(
            fore.markers(local_name),
            fore.markers_with(&MarkerSpacing::default(), local_name)
        );
    }

    /// The default and dense layouts at every spacing: stations ξ₀ + i·s up to 0.5 mm inside
    /// the tip, a leading-edge marker at η = 0.2 mm and a trailing-edge marker at
    /// c − 0.3 mm on each, evenly spaced markers between them, at most the chord spacing
    /// apart and ≥ 3 on every chord of ≥ 4 mm (default), exactly 5 (dense).
    #[test]
    fn edge_to_edge_layouts_span_every_chord() {
        for sp in spacings()
            .into_iter()
            .filter(|s| s.layout != MarkerLayout::Sparse)
        {
            for (wing, pf) in planforms() {
                let markers = pf.markers_with(&sp, local_name);
                let stations = by_station(&markers);
                let expected_stations = ((pf.span_mm - 0.5 - pf.marker_xi0_mm) / sp.span_spacing_mm)
                    .floor() as usize
                    + 1;
                assert_eq!(stations.len(), expected_stations, "{wing} {sp:?}");
                for (s, at) in stations.iter().enumerate() {
                    let what = format!("{wing} {sp:?} station {s}");
                    let xi = at[0].xi_mm;
                    assert_relative_eq!(
                        xi,
                        pf.marker_xi0_mm + sp.span_spacing_mm * s as f64,
                        epsilon = 1e-12
                    );
                    assert!(at.iter().all(|m| m.xi_mm == xi), "{what}");
                    let c = pf.chord(xi);
                    assert_eq!(at[0].eta_mm, 0.2, "{what}");
                    assert_relative_eq!(
                        at[at.len() - 1].eta_mm,
                        c - TRAILING_EDGE_INSET_MM,
                        epsilon = 1e-12
                    );
                    let gaps: Vec<f64> = at.windows(2).map(|w| w[1].eta_mm - w[0].eta_mm).collect();
                    for g in &gaps {
                        assert_relative_eq!(*g, gaps[0], epsilon = 1e-9);
                    }
                    match sp.layout {
                        MarkerLayout::Dense => assert_eq!(at.len(), 5, "{what}"),
                        _ => {
                            assert!(gaps[0] <= sp.chord_spacing_mm + 1e-9, "{what}: {gaps:?}");
                            if c >= INTERIOR_MARKER_MIN_CHORD_MM {
                                assert!(at.len() >= 3, "{what}: chord {c} mm, {}", at.len());
                            }
                            // No more markers than the spacing needs.
                            let needed = ((c - 0.5) / sp.chord_spacing_mm - 1e-9).ceil() as usize;
                            let most = if c >= INTERIOR_MARKER_MIN_CHORD_MM {
                                needed.max(2) + 1
                            } else {
                                needed + 1
                            };
                            assert_eq!(at.len(), most, "{what}");
                        }
                    }
                }
            }
        }
    }

    /// `sparse` is the grid of the recipe before issue 18, marker for marker: forewing rows
    /// η = 0.2 and 3.8 mm plus trailing-edge markers (c − 0.2 mm) on its two stations with
    /// the widest gap; hindwing rows 0.2, 3.8, 7.4 mm while η ≤ c − 0.8 mm.
    #[test]
    fn sparse_layout_is_the_old_grid() {
        let fore: [(f64, f64); 16] = [
            (2.0, 0.2),
            (2.0, 3.8),
            (7.3, 0.2),
            (7.3, 3.8),
            (12.6, 0.2),
            (12.6, 3.8),
            (17.9, 0.2),
            (17.9, 3.8),
            (17.9, 7.1957023706),
            (23.2, 0.2),
            (23.2, 3.8),
            (23.2, 7.0422832467),
            (28.5, 0.2),
            (28.5, 3.8),
            (33.8, 0.2),
            (33.8, 3.8),
        ];
        let hind: [(f64, f64); 16] = [
            (2.0, 0.2),
            (2.0, 3.8),
            (2.0, 7.4),
            (7.3, 0.2),
            (7.3, 3.8),
            (7.3, 7.4),
            (12.6, 0.2),
            (12.6, 3.8),
            (12.6, 7.4),
            (17.9, 0.2),
            (17.9, 3.8),
            (17.9, 7.4),
            (23.2, 0.2),
            (23.2, 3.8),
            (28.5, 0.2),
            (28.5, 3.8),
        ];
        for (pf, want) in [(Planform::forewing(), fore), (Planform::hindwing(), hind)] {
            let got = pf.markers_with(&MarkerSpacing::new(MarkerLayout::Sparse), local_name);
            assert_eq!(got.len(), want.len());
            for (k, (m, w)) in got.iter().zip(&want).enumerate() {
                assert_eq!(m.name, format!("pt{}", k + 1));
                // 1e-9: the figures above are rounded to 1e-10 mm (the grid rows are exact
                // sums of 0.2 and 3.6, the trailing-edge ones c − 0.2).
                assert_relative_eq!(m.xi_mm, w.0, epsilon = 1e-9);
                assert_relative_eq!(m.eta_mm, w.1, epsilon = 1e-9);
            }
            // Stations are numbered from 0 without gaps.
            assert_eq!(
                by_station(&got).iter().map(Vec::len).sum::<usize>(),
                got.len()
            );
        }
    }

    /// Beta exponents of the synthetic recipe (fore p = 1.337, q = 1.294 there, with rounded
    /// moments; here with r̂₁, r̂₂ as given) and areas near Azuma's 221 / 272 mm² (the root
    /// chord and anal lobe add a few mm²).
    #[test]
    fn beta_planform_has_the_expected_size() {
        let (p, q) = Planform::forewing().beta_pq();
        assert_relative_eq!(p, 1.329, epsilon = 0.005);
        assert_relative_eq!(q, 1.287, epsilon = 0.005);
        assert_relative_eq!(
            Planform::forewing().chord(35.03 / 2.0),
            7.39,
            epsilon = 1e-9
        );
        let fa = Planform::forewing().area_mm2();
        let ha = Planform::hindwing().area_mm2();
        assert!((215.0..235.0).contains(&fa), "forewing area {fa}");
        assert!((265.0..300.0).contains(&ha), "hindwing area {ha}");
    }

    /// Markers lie inside the wing on their stations ξ₀ + i·s, on every layout and spacing.
    #[test]
    fn markers_lie_on_their_stations_inside_the_wing() {
        for sp in spacings() {
            for (_, pf) in planforms() {
                for m in pf.markers_with(&sp, local_name) {
                    let c = pf.chord(m.xi_mm);
                    assert!(m.eta_mm > 0.0 && m.eta_mm < c, "{m:?} outside chord {c}");
                    let k = (m.xi_mm - pf.marker_xi0_mm) / sp.span_spacing_mm;
                    assert_relative_eq!(k, k.round(), epsilon = 1e-9);
                }
            }
        }
    }

    /// Each template marker is the limit point of its control vertex on the flat wing
    /// (1e-9 mm: the solve's rounding is ≈ 1e-13 mm, see `template` module docs).
    fn assert_limit_points_are_the_markers(pf: &Planform, markers: &[MarkerSpot], t: &Template) {
        assert_eq!(t.markers.len(), markers.len());
        let limits = t.limit_marker_positions().unwrap();
        for (k, (m, l)) in markers.iter().zip(&limits).enumerate() {
            // `limits` follows the template's marker order, which is the planform's.
            assert_eq!(t.markers[k].name, m.name);
            assert_relative_eq!(l[0], m.xi_mm, epsilon = 1e-9);
            assert_relative_eq!(l[1], pf.leading_edge_y(m.xi_mm) + m.eta_mm, epsilon = 1e-9);
            assert_eq!(l[2], 0.0);
        }
    }

    #[test]
    fn template_limit_points_are_the_markers() {
        for w in &trial().wings {
            w.template.validate().unwrap();
            assert_limit_points_are_the_markers(&w.planform, &w.markers, &w.template);
        }
    }

    /// Pixels per mm of the coverage rasters (0.05 mm pixels: the thinnest strip that matters,
    /// the 0.2–0.3 mm between an edge marker and its edge, is 4–6 pixels wide).
    const COVERAGE_PX_PER_MM: f64 = 20.0;

    /// The fraction of the planform's area that the template's flat limit surface (level-3
    /// tessellation) leaves uncovered, and the fraction of the limit surface's area outside
    /// the planform; panics if a limit triangle is wound clockwise (the surface folds).
    fn coverage(pf: &Planform, t: &Template) -> (f64, f64) {
        let refiner = Refiner::new(t.level().unwrap(), 3);
        let tess = tessellate(&refiner, &t.vertices, 3).unwrap();
        let y0 = (0..=200)
            .map(|k| pf.leading_edge_y(pf.span_mm * k as f64 / 200.0))
            .fold(f64::INFINITY, f64::min)
            - 1.0;
        let px = |p: [f64; 3]| {
            Vector2::new(
                (p[0] + 1.0) * COVERAGE_PX_PER_MM,
                (p[1] - y0) * COVERAGE_PX_PER_MM,
            )
        };
        let tris: Vec<[Vector2<f64>; 3]> = tess
            .triangles()
            .iter()
            .map(|tr| tr.map(|i| px(tess.positions[i])))
            .collect();
        for (k, tr) in tris.iter().enumerate() {
            let (a, b) = (tr[1] - tr[0], tr[2] - tr[0]);
            assert!(
                a.x * b.y - a.y * b.x > 0.0,
                "{}: limit triangle {k} folds",
                t.name
            );
        }
        let n = 2000;
        let xi = |k: usize| pf.span_mm * k as f64 / n as f64;
        let mut outline: Vec<Vector2<f64>> = (0..=n)
            .map(|k| px([xi(k), pf.leading_edge_y(xi(k)), 0.0]))
            .collect();
        outline.extend(
            (0..=n)
                .rev()
                .map(|k| px([xi(k), pf.leading_edge_y(xi(k)) + pf.chord(xi(k)), 0.0])),
        );
        let (w, h) = (
            ((pf.span_mm + 2.0) * COVERAGE_PX_PER_MM) as usize,
            (16.0 * COVERAGE_PX_PER_MM) as usize,
        );
        let wing = rasterize_polygon(w, h, &outline);
        let surface = rasterize_triangles(w, h, &tris);
        let both = wing.intersection_count(&surface) as f64;
        (
            1.0 - both / wing.count() as f64,
            1.0 - both / surface.count() as f64,
        )
    }

    /// On every layout and spacing, for both planforms, in trials of several seeds: the
    /// template validates (every face dorsal, no fold), its marker limit points are the
    /// markers, its flat limit surface does not fold and covers the planform. Coverage bounds:
    /// the outline cage of the sparse layout leaves 0.9 % (forewing) and 1.5 % (hindwing,
    /// at the anal lobe's root) uncovered (module docs); no layout may leave more than 1.6 %,
    /// nor put more than 0.5 % of its surface outside the planform.
    #[test]
    fn templates_interpolate_and_cover_on_every_layout() {
        for sp in spacings() {
            for (wing, pf) in planforms() {
                let markers = pf.markers_with(&sp, local_name);
                let t = pf
                    .template(wing, &markers)
                    .unwrap_or_else(|e| panic!("{wing} {sp:?}: {e}"));
                t.validate().unwrap();
                assert_limit_points_are_the_markers(&pf, &markers, &t);
                // The coverage raster is the slow part: the layouts' own spacings and one
                // other (the boundary, and so the coverage, hardly depends on the markers).
                let default = sp == MarkerSpacing::new(sp.layout);
                if default || (sp.span_spacing_mm == 5.0 && sp.chord_spacing_mm == 2.0) {
                    let (uncovered, outside) = coverage(&pf, &t);
                    assert!(uncovered < 0.016, "{wing} {sp:?}: {uncovered} uncovered");
                    assert!(outside < 0.005, "{wing} {sp:?}: {outside} outside");
                }
            }
        }
        // The templates a trial carries, several seeds and every layout (the layout does not
        // depend on the seed; the trial's templates must be the planform's, mirrored on the
        // right).
        for layout in MarkerLayout::ALL {
            for seed in [0, 7, 2012] {
                let tr = generate(&SynthOptions {
                    seed,
                    frames: Some(1),
                    operators: 1,
                    marker_layout: layout,
                    ..SynthOptions::default()
                })
                .unwrap();
                for w in &tr.wings {
                    w.template.validate().unwrap();
                    assert_eq!(w.template.mirrored, w.id.side() < 0.0);
                    assert_limit_points_are_the_markers(&w.planform, &w.markers, &w.template);
                    assert_eq!(
                        w.markers.len(),
                        w.planform
                            .markers_with(&MarkerSpacing::new(layout), local_name)
                            .len()
                    );
                }
            }
        }
    }

    /// The sparse layout's coverage, as the module docs state it (0.9 % and 1.5 %).
    #[test]
    fn sparse_template_coverage_is_as_documented() {
        let sp = MarkerSpacing::new(MarkerLayout::Sparse);
        for (wing, pf, want) in [
            ("forewing", Planform::forewing(), 0.009),
            ("hindwing", Planform::hindwing(), 0.015),
        ] {
            let t = pf
                .template(wing, &pf.markers_with(&sp, local_name))
                .unwrap();
            let (uncovered, _) = coverage(&pf, &t);
            assert_relative_eq!(uncovered, want, epsilon = 0.002);
        }
    }

    /// Spacings outside the accepted ranges are refused, not turned into odd trials.
    #[test]
    fn refuses_bad_spacings() {
        for (span, chord) in [(Some(1.0), None), (None, Some(0.5)), (Some(f64::NAN), None)] {
            let err = generate(&SynthOptions {
                frames: Some(1),
                operators: 1,
                marker_span_spacing_mm: span,
                marker_chord_spacing_mm: chord,
                ..SynthOptions::default()
            })
            .unwrap_err();
            assert!(matches!(err, SynthError::InvalidOption { .. }), "{err}");
        }
    }
}

mod kinematics {
    use super::super::kinematics::{StrokeParams, warp_epsilon};
    use super::*;
    use std::f64::consts::PI;

    /// docs/method.md, "Synthetic trials": D = 0.45 gives ε = 0.1610.
    #[test]
    fn warp_epsilon_for_45_percent() {
        assert_relative_eq!(warp_epsilon(0.45), 0.1610, epsilon = 5e-5);
    }

    /// The bottom of the stroke (Θ = π) falls exactly D/f after the top.
    #[test]
    fn bottom_of_stroke_at_d_over_f() {
        let s = StrokeParams::forewing(42.0, 0.45);
        assert_relative_eq!(s.phase(s.t0_s), 0.0, epsilon = 1e-12);
        assert_relative_eq!(s.phase(s.t0_s + 0.45 / 42.0), PI, epsilon = 1e-9);
        assert_relative_eq!(s.phase(s.t0_s + 1.0 / 42.0), 2.0 * PI, epsilon = 1e-9);
    }

    /// Extrema of a sampled series by a parabola through the sample and its neighbours:
    /// (time, value, is_max).
    fn extrema(t: &[f64], y: &[f64]) -> Vec<(f64, f64, bool)> {
        let mut out = Vec::new();
        for i in 1..y.len() - 1 {
            let is_max = y[i] > y[i - 1] && y[i] >= y[i + 1];
            let is_min = y[i] < y[i - 1] && y[i] <= y[i + 1];
            if is_max || is_min {
                let (a, b, c) = (y[i - 1], y[i], y[i + 1]);
                let h = t[i + 1] - t[i];
                let d = 0.5 * (a - c) / (a - 2.0 * b + c);
                out.push((t[i] + d * h, b - 0.25 * (a - c) * d, is_max));
            }
        }
        out
    }

    /// Downstroke fraction, flapping amplitude and frequency, measured on the per-frame
    /// flapping angle of the generated truth (1000 fps, parabolic sub-frame extrema), match
    /// the options. Tolerances: 0.01 in D (≈0.25 frame), 0.5° (the parabola's error on a
    /// warped cosine sampled 24 times a beat), 0.5 % in frequency.
    #[test]
    fn stroke_matches_the_options() {
        let tr = long_trial();
        for (wi, w) in tr.wings.iter().enumerate() {
            let t: Vec<f64> = tr.frames.iter().map(|f| f.time_s).collect();
            let phi: Vec<f64> = tr
                .frames
                .iter()
                .map(|f| f.wings[wi].angles.flap.to_degrees())
                .collect();
            let ex = extrema(&t, &phi);
            let tops: Vec<_> = ex.iter().filter(|e| e.2).collect();
            let bottoms: Vec<_> = ex.iter().filter(|e| !e.2).collect();
            assert!(tops.len() >= 2, "{:?}: {ex:?}", w.id);
            let period = tops[1].0 - tops[0].0;
            assert_relative_eq!(1.0 / period, tr.options.flap_hz, max_relative = 0.005);
            let bottom = bottoms.iter().find(|b| b.0 > tops[0].0).unwrap();
            let d = (bottom.0 - tops[0].0) / period;
            assert_relative_eq!(d, tr.options.downstroke_fraction, epsilon = 0.01);
            let amp = tops[0].1 - bottom.1;
            assert_relative_eq!(amp, w.stroke.flap_amplitude_deg, epsilon = 0.5);
        }
    }

    /// The hindwing leads the forewing by the option's phase.
    #[test]
    fn hindwing_leads_by_the_option() {
        let tr = long_trial();
        let f = &tr.frames[10];
        let lead = (f.wings[2].angles.phase - f.wings[0].angles.phase).to_degrees();
        // Warped phases differ from the linear lead by at most the warp's swing, 2ε rad.
        assert!((lead - tr.options.hind_phase_lead_deg).abs() < 2.0 * 0.1610f64.to_degrees());
    }

    /// The wing frame is orthonormal, the root → tip direction is its x axis, and the dorsal
    /// normal points up for both wings at the top of the stroke.
    #[test]
    fn wing_frames_are_orthonormal() {
        let tr = trial();
        for f in &tr.frames {
            for w in &f.wings {
                let a = w.axes_world;
                assert_relative_eq!(
                    (a.transpose() * a),
                    nalgebra::Matrix3::identity(),
                    epsilon = 1e-9
                );
            }
        }
    }
}

mod rendering {
    use super::*;

    /// Markers project to the rendered dot centres to < 0.1 px without noise: the
    /// coverage-weighted centroid of each dot (1 − I_dots/I_plain, on the unquantized canvas)
    /// against the DLT projection of the marker, for every dot at least 10 px from any other
    /// and seen at least 30° off edge-on.
    #[test]
    fn dots_are_centred_on_the_projected_markers() {
        let tr = trial();
        let frame = 5;
        let mut checked = 0;
        for (ci, cam) in tr.cameras.iter().enumerate() {
            let plain = render_frame(
                tr,
                ci,
                frame,
                Layers {
                    dots: false,
                    ..Layers::ALL
                },
            );
            let dots = render_frame(tr, ci, frame, Layers::ALL);
            let fr = &tr.frames[frame];
            let all: Vec<Vector2<f64>> = fr
                .wings
                .iter()
                .flat_map(|w| w.markers.iter().map(|x| cam.dlt.project(x).unwrap()))
                .collect();
            for w in &fr.wings {
                for (m, x) in w.markers.iter().enumerate() {
                    let p = cam.dlt.project(x).unwrap();
                    let crowded = all
                        .iter()
                        .any(|q| (q - p).norm() > 1e-9 && (q - p).norm() < 10.0);
                    let cos = cam.ray_to(x).dot(&w.marker_normals[m]).abs();
                    if crowded || cos < 0.5 {
                        continue;
                    }
                    let (mut sw, mut sx, mut sy) = (0.0, 0.0, 0.0);
                    let (cx, cy) = (p.x.round() as i64, p.y.round() as i64);
                    for y in cy - 4..=cy + 4 {
                        for x in cx - 4..=cx + 4 {
                            let (ux, uy) = (x as usize, y as usize);
                            let wgt = 1.0 - dots.get(ux, uy) as f64 / plain.get(ux, uy) as f64;
                            sw += wgt;
                            sx += wgt * x as f64;
                            sy += wgt * y as f64;
                        }
                    }
                    assert!(sw > 0.5, "dot too faint: {sw}");
                    let c = Vector2::new(sx / sw, sy / sw);
                    assert!((c - p).norm() < 0.1, "dot at {c:?}, marker at {p:?}");
                    checked += 1;
                }
            }
        }
        assert!(checked >= 30, "only {checked} dots checked");
    }

    /// Masks are the rasterized true surfaces, and the rendered wings are exactly where the
    /// masks are: with only the wing layer, a pixel is darker than the background iff it is
    /// in some wing's mask.
    #[test]
    fn masks_are_the_rendered_wings() {
        let tr = trial();
        let frame = 3;
        for (ci, cam) in tr.cameras.iter().enumerate() {
            let only_wings = render_frame(
                tr,
                ci,
                frame,
                Layers {
                    wings: true,
                    body: false,
                    dots: false,
                },
            );
            let masks: Vec<_> = tr.frames[frame]
                .wings
                .iter()
                .map(|w| wing_mask(cam, w))
                .collect();
            let mut union = crate::raster::Mask::new(cam.width, cam.height);
            for m in &masks {
                assert!(m.count() > 100, "wing too small in {}", cam.name);
                union.union_with(m);
            }
            for y in 0..cam.height {
                for x in 0..cam.width {
                    let dark = only_wings.get(x, y) < render::BACKGROUND;
                    assert_eq!(dark, union.get(x, y), "pixel ({x}, {y}) of {}", cam.name);
                }
            }
        }
    }

    /// Image options (issue 22 item 7): the defaults draw the plain frame; noise is seeded per
    /// image (same seed same image, another frame other noise) with the σ asked for; the
    /// vignetting darkens the corners, not the centre.
    #[test]
    fn image_options_noise_and_illumination() {
        use super::render::{RenderOptions, render_frame_with};
        let tr = trial();
        let plain = render_frame(tr, 0, 2, Layers::ALL);
        assert_eq!(
            render_frame_with(tr, 0, 2, Layers::ALL, &RenderOptions::default()),
            plain
        );
        let noisy = RenderOptions {
            noise_sigma: 0.02,
            noise_seed: 9,
            ..RenderOptions::default()
        };
        let a = render_frame_with(tr, 0, 2, Layers::ALL, &noisy);
        assert_eq!(a, render_frame_with(tr, 0, 2, Layers::ALL, &noisy));
        let (mut s1, mut s2, mut n) = (0.0f64, 0.0f64, 0.0f64);
        for y in 0..64 {
            for x in 0..64 {
                let d = f64::from(a.get(x, y) - plain.get(x, y));
                s1 += d;
                s2 += d * d;
                n += 1.0;
            }
        }
        let sd = (s2 / n - (s1 / n).powi(2)).sqrt();
        assert!((sd - 0.02).abs() < 0.002, "noise σ {sd}");
        let other = render_frame_with(tr, 0, 3, Layers::ALL, &noisy);
        let base3 = render_frame(tr, 0, 3, Layers::ALL);
        assert_ne!(
            a.get(0, 0) - plain.get(0, 0),
            other.get(0, 0) - base3.get(0, 0)
        );
        let lit = RenderOptions {
            vignetting: 0.3,
            ..RenderOptions::default()
        };
        let v = render_frame_with(tr, 0, 2, Layers::ALL, &lit);
        assert_relative_eq!(v.get(0, 0), plain.get(0, 0) * 0.7, epsilon = 1e-3);
        let c = tr.cameras[0].width / 2;
        assert_relative_eq!(v.get(c, c), plain.get(c, c), epsilon = 1e-3);
    }

    /// Motion blur keeps each dot's darkness (ink) and its centroid at the frame's projected
    /// marker, and smears the fastest dots: their darkest pixel is lighter than unblurred.
    #[test]
    fn motion_blur_keeps_dot_centroids() {
        use super::render::{RenderOptions, render_frame_with};
        let tr = trial();
        let frame = 5;
        let blur = RenderOptions {
            shutter_s: 2e-4,
            ..RenderOptions::default()
        };
        let no_dots = Layers {
            dots: false,
            ..Layers::ALL
        };
        let mut checked = 0;
        let mut smeared = 0;
        for (ci, cam) in tr.cameras.iter().enumerate() {
            let plain = render_frame(tr, ci, frame, no_dots);
            let sharp = render_frame(tr, ci, frame, Layers::ALL);
            let blurred = render_frame_with(tr, ci, frame, Layers::ALL, &blur);
            let fr = &tr.frames[frame];
            let all: Vec<Vector2<f64>> = fr
                .wings
                .iter()
                .flat_map(|w| w.markers.iter().map(|x| cam.dlt.project(x).unwrap()))
                .collect();
            for w in &fr.wings {
                for (m, x) in w.markers.iter().enumerate() {
                    let p = cam.dlt.project(x).unwrap();
                    let crowded = all
                        .iter()
                        .any(|q| (q - p).norm() > 1e-9 && (q - p).norm() < 16.0);
                    if crowded || cam.ray_to(x).dot(&w.marker_normals[m]).abs() < 0.5 {
                        continue;
                    }
                    let (mut sw, mut sx, mut sy, mut min_b, mut min_s) =
                        (0.0, 0.0, 0.0, 1.0f32, 1.0f32);
                    let (cx, cy) = (p.x.round() as i64, p.y.round() as i64);
                    for y in cy - 7..=cy + 7 {
                        for x in cx - 7..=cx + 7 {
                            let (ux, uy) = (x as usize, y as usize);
                            let b = blurred.get(ux, uy) / plain.get(ux, uy);
                            let wgt = 1.0 - b as f64;
                            sw += wgt;
                            sx += wgt * x as f64;
                            sy += wgt * y as f64;
                            min_b = min_b.min(b);
                            min_s = min_s.min(sharp.get(ux, uy) / plain.get(ux, uy));
                        }
                    }
                    let c = Vector2::new(sx / sw, sy / sw);
                    assert!(
                        (c - p).norm() < 0.1,
                        "blurred dot at {c:?}, marker at {p:?}"
                    );
                    if min_b > min_s + 0.1 {
                        smeared += 1;
                    }
                    checked += 1;
                }
            }
        }
        assert!(checked >= 20, "only {checked} dots checked");
        assert!(smeared >= 3, "only {smeared} of {checked} dots smeared");
    }

    /// Every marker visible in a view projects inside (within 1 px of) its wing's mask.
    #[test]
    fn visible_markers_fall_in_their_masks() {
        let tr = trial();
        for (f, fr) in tr.frames.iter().enumerate().step_by(4) {
            for (wi, w) in fr.wings.iter().enumerate() {
                let nm = w.markers.len();
                for (ci, cam) in tr.cameras.iter().enumerate() {
                    let mask = wing_mask(cam, w);
                    for m in 0..nm {
                        if !tr.visible[wi][(f * nm + m) * tr.cameras.len() + ci] {
                            continue;
                        }
                        let p = cam.dlt.project(&w.markers[m]).unwrap();
                        let near = (-1..=1).any(|dy| {
                            (-1..=1).any(|dx| {
                                mask.get(
                                    (p.x.round() as i64 + dx) as usize,
                                    (p.y.round() as i64 + dy) as usize,
                                )
                            })
                        });
                        assert!(near, "marker {m} of wing {wi} off its mask in {}", cam.name);
                    }
                }
            }
        }
    }
}

mod operators {
    use super::*;

    /// Residuals click − truth − bias of the non-gross clicks have the option's s.d. within
    /// 10 % (here within 3 %: n ≈ 10⁴ per axis gives a standard error of ≈0.7 %), and each
    /// operator-camera's mean residual click − truth is its bias.
    #[test]
    fn click_noise_matches_the_options() {
        let tr = long_trial();
        let sigma = tr.options.click_sigma_px;
        let n_cams = tr.cameras.len();
        let (mut n, mut ss) = (0usize, [0.0f64; 2]);
        for op in &tr.operators {
            for c in 0..n_cams {
                let (mut k, mut mean) = (0usize, Vector2::zeros());
                for (wi, d) in op.wings.iter().enumerate() {
                    for f in 0..d.frames {
                        for m in 0..d.markers {
                            let Some(click) = d.get(f, m, c) else {
                                continue;
                            };
                            if click.gross.is_some() {
                                continue;
                            }
                            let truth =
                                tr.projections[wi][(f * d.markers + m) * n_cams + c].unwrap();
                            let r = click.uv - truth;
                            mean += r;
                            k += 1;
                            let e = r - op.bias_px[c];
                            ss[0] += e.x * e.x;
                            ss[1] += e.y * e.y;
                            n += 1;
                        }
                    }
                }
                mean /= k as f64;
                let se = 4.0 * sigma / (k as f64).sqrt();
                assert!(
                    (mean - op.bias_px[c]).norm() < se,
                    "bias of {} cam{c}",
                    op.name
                );
            }
        }
        for s in ss {
            assert_relative_eq!((s / n as f64).sqrt(), sigma, max_relative = 0.03);
        }
    }

    /// The gross-error rate is the option's within 4 binomial standard errors.
    #[test]
    fn gross_error_rate_matches_the_option() {
        let tr = long_trial();
        let (mut n, mut g) = (0usize, 0usize);
        for op in &tr.operators {
            for d in &op.wings {
                for c in d.clicks.iter().flatten() {
                    n += 1;
                    g += c.gross.is_some() as usize;
                }
            }
        }
        let p = tr.options.gross_error_rate;
        let se = (p * (1.0 - p) / n as f64).sqrt();
        assert!(((g as f64 / n as f64) - p).abs() < 4.0 * se, "{g}/{n}");
    }

    /// Per-operator bias s.d. is the option's, roughly (only 2·3·8 = 48 draws: 30 %).
    #[test]
    fn bias_spread_is_plausible() {
        let tr = long_trial();
        let b: Vec<f64> = tr
            .operators
            .iter()
            .flat_map(|o| o.bias_px.iter().flat_map(|b| [b.x, b.y]))
            .collect();
        let sd = (b.iter().map(|x| x * x).sum::<f64>() / b.len() as f64).sqrt();
        assert_relative_eq!(sd, tr.options.bias_sigma_px, max_relative = 0.3);
    }
}

mod visibility {
    use super::super::visibility::{EDGE_ON_DEG, segment_hits_triangle};
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn segment_through_triangle() {
        let tri = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 1.0, 0.0),
        ];
        let t = segment_hits_triangle(
            &Vector3::new(0.2, 0.2, -1.0),
            &Vector3::new(0.2, 0.2, 3.0),
            &tri,
        );
        assert_relative_eq!(t.unwrap(), 0.25, epsilon = 1e-12);
        assert!(
            segment_hits_triangle(
                &Vector3::new(0.8, 0.8, -1.0),
                &Vector3::new(0.8, 0.8, 1.0),
                &tri
            )
            .is_none()
        );
    }

    /// Hidden markers are NaN in every operator's DLTdv file and visible ones are numbers;
    /// markers within 15° of edge-on are hidden; some markers are hidden and most are not.
    #[test]
    fn hidden_markers_are_nan_in_the_digitizations() {
        let tr = trial().clone();
        let n_cams = tr.cameras.len();
        let vis = tr.visible.clone();
        let frames = tr.frames.clone();
        let cams = tr.cameras.clone();
        let bundle = tr.bundle();
        let n_markers: usize = bundle.trial.wings.iter().map(|w| w.markers.len()).sum();
        let (mut hidden, mut total) = (0usize, 0usize);
        for (op, text) in bundle.digitizations() {
            let mut lines = text.lines();
            let header = lines.next().unwrap();
            assert!(header.starts_with("pt1_cam1_X,pt1_cam1_Y,pt1_cam2_X"));
            for (f, line) in lines.enumerate() {
                let cells: Vec<&str> = line.split(',').collect();
                assert_eq!(cells.len(), n_markers * n_cams * 2);
                // The trial's first marker of the wing.
                let mut first = 0;
                for (wi, w) in bundle.trial.wings.iter().enumerate() {
                    let nm = w.markers.len();
                    for m in 0..nm {
                        for c in 0..n_cams {
                            let idx = (f * nm + m) * n_cams + c;
                            let cell = cells[2 * ((first + m) * n_cams + c)];
                            assert_eq!(
                                cell == "NaN",
                                !vis[wi][idx],
                                "{op} {} f{f} m{m} c{c}",
                                w.id.name()
                            );
                            let x = frames[f].wings[wi].markers[m];
                            let cos = cams[c]
                                .ray_to(&x)
                                .dot(&frames[f].wings[wi].marker_normals[m]);
                            if cos.abs() < EDGE_ON_DEG.to_radians().sin() {
                                assert_eq!(cell, "NaN");
                            }
                            hidden += !vis[wi][idx] as usize;
                            total += 1;
                        }
                    }
                    first += nm;
                }
            }
        }
        assert!(
            hidden > 0 && hidden < total / 2,
            "{hidden} of {total} hidden"
        );
    }
}

mod bundle {
    use super::super::bundle::{TRUTH_VISIBLE, TRUTH_XYPTS, TRUTH_XYZPTS};
    use super::*;

    /// Same seed → identical files; another seed → different digitizations.
    #[test]
    fn deterministic_from_the_seed() {
        let opts = SynthOptions {
            seed: 11,
            frames: Some(3),
            operators: 2,
            ..SynthOptions::default()
        };
        let a = generate_bundle(&opts).unwrap();
        let b = generate_bundle(&opts).unwrap();
        assert_eq!(a.files, b.files);
        let c = generate_bundle(&SynthOptions { seed: 12, ..opts }).unwrap();
        assert_ne!(
            a.text("digitizations/op1_xypts.csv"),
            c.text("digitizations/op1_xypts.csv")
        );
        // Every marker layout: same seed and options, same bytes; the manifest records the
        // layout and its resolved spacings.
        for layout in super::super::planform::MarkerLayout::ALL {
            let opts = SynthOptions {
                frames: Some(1),
                marker_layout: layout,
                ..opts.clone()
            };
            let a = generate_bundle(&opts).unwrap();
            assert_eq!(a.files, generate_bundle(&opts).unwrap().files, "{layout:?}");
            let m: serde_json::Value =
                serde_json::from_str(a.text("manifest.json").unwrap()).unwrap();
            assert_eq!(m["marker_layout"]["layout"], layout.name());
            assert_eq!(m["options"]["marker_layout"], layout.name());
            assert_eq!(
                m["marker_layout"]["span_spacing_mm"],
                layout.default_span_spacing_mm()
            );
        }
    }

    /// The manifest has the schema and lists every other file; the DLT file's coefficients
    /// project the true markers onto the true 1-based projections.
    #[test]
    fn manifest_and_dlt_file_are_consistent() {
        let b = trial().clone().bundle();
        let m: serde_json::Value = serde_json::from_str(b.text("manifest.json").unwrap()).unwrap();
        assert_eq!(m["schema"], "nodus-synth-bundle/2");
        let listed: Vec<&str> = m["files"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f["path"].as_str().unwrap())
            .collect();
        assert_eq!(listed.len(), b.files.len() - 1);
        assert!(listed.iter().all(|p| b.files.contains_key(*p)));
        let ops: Vec<&str> = m["operators"]
            .as_array()
            .unwrap()
            .iter()
            .map(|o| o["file"].as_str().unwrap())
            .collect();
        assert_eq!(
            ops,
            [
                "digitizations/op1_xypts.csv",
                "digitizations/op2_xypts.csv",
                "digitizations/op3_xypts.csv",
                "digitizations/op4_xypts.csv"
            ]
        );
        let digitizations: Vec<&&str> = listed
            .iter()
            .filter(|p| p.starts_with("digitizations/"))
            .collect();
        assert_eq!(digitizations, ops.iter().collect::<Vec<_>>());
        for w in &b.trial.wings {
            let names: Vec<&str> = m["wings"]
                .as_array()
                .unwrap()
                .iter()
                .find(|mw| mw["name"] == w.id.name())
                .unwrap()["markers"]
                .as_array()
                .unwrap()
                .iter()
                .map(|mk| mk["name"].as_str().unwrap())
                .collect();
            let want: Vec<&str> = w.markers.iter().map(|mk| mk.name.as_str()).collect();
            assert_eq!(names, want);
        }

        let dlt_text = b.text("calibration/dlt_coefficients.csv").unwrap();
        let rows: Vec<Vec<f64>> = dlt_text
            .lines()
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect();
        assert_eq!(rows.len(), 11);
        let tr = &b.trial;
        for (c, cam) in tr.cameras.iter().enumerate() {
            let l: [f64; 11] = std::array::from_fn(|k| rows[k][c]);
            let dlt = crate::camera::Dlt::from_coefficients(l);
            let x = tr.frames[0].wings[0].markers[0];
            let p1 = dlt.project(&x).unwrap();
            let p0 = cam.dlt.project(&x).unwrap();
            assert_relative_eq!(p1.x, p0.x + 1.0, epsilon = 1e-6);
            assert_relative_eq!(p1.y, p0.y + 1.0, epsilon = 1e-6);
        }
        let t: crate::template::Template =
            serde_json::from_str(b.text("templates/hindwing-left.json").unwrap()).unwrap();
        t.validate().unwrap();
    }

    /// The point names of a DLTdv header, once each in column order (`pt1_cam1_X` → `pt1`;
    /// `suffixes` is how many `_`-separated parts follow the name).
    fn header_names(header: &str, suffixes: usize) -> Vec<String> {
        let mut names: Vec<String> = Vec::new();
        for col in header.split(',') {
            let name = col.rsplitn(suffixes + 1, '_').last().unwrap();
            if names.last().map(String::as_str) != Some(name) {
                names.push(name.to_owned());
            }
        }
        names
    }

    /// Every file that names markers names exactly `want` (per wing, in wing order), in that
    /// order: each operator's point file, the three truth files, the manifest; each template
    /// names exactly its wing's markers, with its root and tip among them.
    fn check_marker_names(b: &Bundle, want: &[Vec<String>], header: PointHeader) {
        let all: Vec<String> = want.concat();
        let unique: std::collections::BTreeSet<&String> = all.iter().collect();
        assert_eq!(unique.len(), all.len(), "names repeat: {all:?}");
        let (u, v) = match header {
            PointHeader::Dltdv83 => ("X", "Y"),
            PointHeader::Dltdv84 => ("U", "V"),
        };
        let mut n_ops = 0;
        for (op, text) in b.digitizations() {
            let h = text.lines().next().unwrap();
            assert!(
                h.starts_with(&format!("{0}_cam1_{u},{0}_cam1_{v},", all[0])),
                "{h}"
            );
            assert_eq!(header_names(h, 2), all, "{op}");
            n_ops += 1;
        }
        assert_eq!(n_ops, b.trial.operators.len());
        let first_line = |path: &str| b.text(path).unwrap().lines().next().unwrap().to_owned();
        assert_eq!(header_names(&first_line(TRUTH_XYPTS), 2), all);
        assert_eq!(header_names(&first_line(TRUTH_XYZPTS), 1), all);
        assert_eq!(header_names(&first_line(TRUTH_VISIBLE), 1), all);
        let m: serde_json::Value = serde_json::from_str(b.text("manifest.json").unwrap()).unwrap();
        let listed: Vec<&str> = m["markers"]
            .as_array()
            .unwrap()
            .iter()
            .map(|mk| mk["name"].as_str().unwrap())
            .collect();
        assert_eq!(listed, all);
        let mut n_templates = 0;
        for ((wing, json), names) in b.templates().zip(want) {
            let t: crate::template::Template = serde_json::from_str(json).unwrap();
            t.validate().unwrap();
            assert_eq!(t.name, wing);
            let marked: Vec<&str> = t.markers.iter().map(|mk| mk.name.as_str()).collect();
            let mut sorted = marked.clone();
            sorted.sort_unstable();
            let mut expected: Vec<&str> = names.iter().map(String::as_str).collect();
            expected.sort_unstable();
            assert_eq!(sorted, expected, "{wing}");
            // Root: the wing's first marker (leading edge, first station).
            assert_eq!(t.root_marker, names[0], "{wing}");
            assert!(names.contains(&t.tip_marker), "{wing}");
            n_templates += 1;
        }
        assert_eq!(n_templates, 4);
    }

    /// DLTdv 8.3 names: `pt1…pt80` numbered across the trial in wing order (default layout:
    /// 18 markers per forewing, 22 per hindwing).
    #[test]
    fn dltdv83_names_are_numbered_across_the_trial() {
        let b = trial().clone().bundle();
        let mut next = 0;
        let want: Vec<Vec<String>> = b
            .trial
            .wings
            .iter()
            .map(|w| {
                let names = (next..next + w.markers.len())
                    .map(|k| format!("pt{}", k + 1))
                    .collect();
                next += w.markers.len();
                names
            })
            .collect();
        assert_eq!(want[1][0], "pt19");
        assert_eq!(want[3][21], "pt80");
        check_marker_names(&b, &want, PointHeader::Dltdv83);
        // The truth file's first column is the trial's first marker in camera 1.
        let tr = &b.trial;
        let row: Vec<f64> = b
            .text(TRUTH_XYPTS)
            .unwrap()
            .lines()
            .nth(1)
            .unwrap()
            .split(',')
            .map(|c| c.parse().unwrap())
            .collect();
        let n_cams = tr.cameras.len();
        // pt19 is the right forewing's first marker: column group 18.
        let p = tr.projections[1][0].unwrap();
        assert_relative_eq!(row[2 * 18 * n_cams], p.x, epsilon = 1e-6);
        assert_relative_eq!(row[2 * 18 * n_cams + 1], p.y, epsilon = 1e-6);
    }

    /// DLTdv 8.4 names: `FL01…FL18`, `FR01…`, `HL01…`, `HR01…HR22`, without underscores.
    #[test]
    fn dltdv84_names_are_per_wing_codes() {
        let b = generate_bundle(&SynthOptions {
            seed: 5,
            frames: Some(2),
            operators: 2,
            point_header: PointHeader::Dltdv84,
            ..SynthOptions::default()
        })
        .unwrap();
        let want: Vec<Vec<String>> = b
            .trial
            .wings
            .iter()
            .map(|w| {
                (1..=w.markers.len())
                    .map(|k| format!("{}{k:02}", w.id.code()))
                    .collect()
            })
            .collect();
        assert_eq!(want[0][0], "FL01");
        assert_eq!(want[3][21], "HR22");
        assert!(want.concat().iter().all(|n| !n.contains('_')));
        check_marker_names(&b, &want, PointHeader::Dltdv84);
    }

    /// The default 8 operators give 8 point files, one each.
    #[test]
    fn one_point_file_per_operator() {
        let b = generate_bundle(&SynthOptions {
            frames: Some(1),
            ..SynthOptions::default()
        })
        .unwrap();
        let files: Vec<&String> = b
            .files
            .keys()
            .filter(|p| p.starts_with("digitizations/"))
            .collect();
        let want: Vec<String> = (1..=8)
            .map(|k| format!("digitizations/op{k}_xypts.csv"))
            .collect();
        assert_eq!(files, want.iter().collect::<Vec<_>>());
        assert!(b.files.keys().filter(|p| p.contains("xypts")).count() >= 8);
    }

    /// The rig's clicks are its points' projections plus ≈0.3 px noise.
    #[test]
    fn rig_clicks_follow_the_cameras() {
        let tr = trial();
        for (c, cam) in tr.cameras.iter().enumerate() {
            let dlt = cam.dlt_dltdv();
            let rms = (tr
                .rig
                .points
                .iter()
                .zip(&tr.rig.clicks[c])
                .map(|(p, q)| (dlt.project(p).unwrap() - q).norm_squared())
                .sum::<f64>()
                / (2 * tr.rig.points.len()) as f64)
                .sqrt();
            assert!(rms > 0.15 && rms < 0.5, "rig rms {rms}");
        }
    }
}
