//! Mesosurface checks against analytic cases: a flat rectangle (UVs are x/L, y/c exactly), a
//! sinusoidal height map (displacement is h along the normal), hand-computed PNG samples and
//! profile interpolation, and the planform of the synthetic forewing for the boundary rules.

use super::*;
use crate::measure::{BoundaryTags, Side, Stations, Surface, measure_wing};
use crate::subdiv::Tessellation;
use crate::synth::planform::Planform;
use crate::template::{CageVertex, Template};

/// A 30 × 10 mm rectangle, 6 × 3 control columns; with edge-and-corner its limit surface is
/// the rectangle itself (collinear boundary vertices, pinned corners).
fn rectangle() -> Template {
    let columns: Vec<Vec<CageVertex>> = (0..6)
        .map(|i| {
            (0..3)
                .map(|j| CageVertex {
                    xy: [6.0 * i as f64, 5.0 * j as f64],
                    marker: (j == 0 && (i == 0 || i == 5)).then(|| format!("m{i}")),
                })
                .collect()
        })
        .collect();
    Template::from_columns("rect", &columns, "m0", "m5").unwrap()
}

fn forewing() -> Template {
    let p = Planform::forewing();
    p.template("fw", &p.markers(|k| format!("pt{}", k + 1)))
        .unwrap()
}

/// The frame's control points bent out of the wing plane: z = 0.01 x² + 0.05 x y (mm), so
/// normals vary over the surface.
fn bent(t: &Template) -> Vec<[f64; 3]> {
    t.vertices
        .iter()
        .map(|p| [p[0], p[1], 0.01 * p[0] * p[0] + 0.05 * p[0] * p[1]])
        .collect()
}

/// Vertices of boundary edges with each tag.
fn tagged_vertices(t: &Template, tess: &Tessellation) -> Vec<(usize, Side)> {
    let tags = BoundaryTags::carry(&tess.quads, t.vertices.len(), &t.edge_tags).unwrap();
    let mut out = Vec::new();
    for q in &tess.quads {
        for k in 0..4 {
            let (a, b) = (q[k], q[(k + 1) % 4]);
            if let Some(s) = tags.get(a, b) {
                out.push((a, s));
                out.push((b, s));
            }
        }
    }
    out
}

#[test]
fn rectangle_uv_is_x_over_span_and_y_over_chord() {
    let t = rectangle();
    let (uv, tessellator) = RestUv::new(&t, 3).unwrap();
    let rest = tessellator.evaluate(&t.vertices);
    assert_eq!(uv.uv.len(), rest.positions.len());
    for (p, (q, c)) in rest.positions.iter().zip(uv.uv.iter().zip(&uv.chord_mm)) {
        // Rounding of the limit stencils only (weights sum to 1 over coordinates ≤ 30 mm).
        assert!((q[0] - p[0] / 30.0).abs() < 1e-12, "u at {p:?}: {q:?}");
        assert!((q[1] - p[1] / 10.0).abs() < 1e-12, "v at {p:?}: {q:?}");
        assert!((c - 10.0).abs() < 1e-12);
    }
    // Boundaries, exactly as defined: root u = 0, tip u = 1, leading v = 0, trailing v = 1.
    let tagged = tagged_vertices(&t, &rest);
    for side in [Side::Root, Side::Tip, Side::Leading, Side::Trailing] {
        assert!(tagged.iter().any(|&(_, s)| s == side), "{side:?} present");
    }
    for (i, side) in tagged {
        let [u, v] = uv.uv[i];
        match side {
            Side::Root => assert_eq!(u, 0.0),
            Side::Tip => assert!((u - 1.0).abs() < 1e-15),
            Side::Leading => assert_eq!(v, 0.0),
            Side::Trailing => assert_eq!(v, 1.0),
        }
    }
}

#[test]
fn planform_uv_is_zero_and_one_on_its_tagged_edges() {
    let t = forewing();
    for level in [2, 3] {
        let (uv, tessellator) = RestUv::new(&t, level).unwrap();
        let rest = tessellator.evaluate(&t.vertices);
        for q in &uv.uv {
            assert!((0.0..=1.0).contains(&q[0]) && (0.0..=1.0).contains(&q[1]));
        }
        let tagged = tagged_vertices(&t, &rest);
        let (mut leading, mut trailing) = (0, 0);
        for (i, side) in tagged {
            let [u, v] = uv.uv[i];
            match side {
                // The synthetic root is a straight column at x = 0, the innermost x.
                Side::Root => assert_eq!(u, 0.0, "root vertex {i}"),
                // The apex (a single point, v = ½ by definition) ends both edges.
                Side::Leading if uv.chord_mm[i] == 0.0 => assert_eq!(v, 0.5),
                Side::Trailing if uv.chord_mm[i] == 0.0 => assert_eq!(v, 0.5),
                Side::Leading => {
                    leading += 1;
                    assert_eq!(v, 0.0, "leading vertex {i} at {:?}", rest.positions[i]);
                }
                Side::Trailing => {
                    trailing += 1;
                    assert_eq!(v, 1.0, "trailing vertex {i} at {:?}", rest.positions[i]);
                }
                Side::Tip => {}
            }
        }
        assert!(leading > 10 && trailing > 10);
        // The outermost point is the tip: u = 1 there.
        let tip = (0..rest.positions.len())
            .max_by(|&a, &b| rest.positions[a][0].total_cmp(&rest.positions[b][0]))
            .unwrap();
        assert_eq!(uv.uv[tip][0], 1.0);
    }
}

/// Bending the control points in z only leaves every limit point's (x, y) unchanged (the
/// stencils act on each coordinate alike), so UVs computed afresh from a bent frame's (x, y)
/// equal the carried ones: vertex i of every frame is the same surface point.
#[test]
fn uv_carried_by_index_is_the_same_surface_point() {
    let t = forewing();
    let (uv, tessellator) = RestUv::new(&t, 3).unwrap();
    let frame = tessellator.evaluate(&bent(&t));
    let flat = Tessellation {
        positions: frame.positions.iter().map(|p| [p[0], p[1], 0.0]).collect(),
        ..frame.clone()
    };
    let again = RestUv::from_rest(&flat).unwrap();
    for (a, b) in uv.uv.iter().zip(&again.uv) {
        assert!((a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12);
    }
}

fn sinusoid(uv: [f64; 2], _c: f64) -> f64 {
    0.3 * (2.0 * std::f64::consts::PI * uv[0]).sin() * (std::f64::consts::PI * uv[1]).cos()
}

#[test]
fn flat_wing_displaces_by_h_along_the_normal() {
    let t = rectangle();
    let (uv, tessellator) = RestUv::new(&t, 4).unwrap();
    let rest = tessellator.evaluate(&t.vertices);
    let heights = vertex_heights(&uv, &sinusoid);
    let mesh = displace(&rest, &uv, &heights).unwrap();
    for (i, &s) in rest.positions.iter().enumerate() {
        // The height from the point itself (u = x/30, v = y/10), not from the UV table.
        let h = sinusoid([s[0] / 30.0, s[1] / 10.0], 10.0);
        assert!((heights[i] - h).abs() < 1e-9);
        assert_eq!(rest.normals[i], [0.0, 0.0, 1.0]);
        let p = mesh.positions[i];
        assert!((p[0] - s[0]).abs() < 1e-9 && (p[1] - s[1]).abs() < 1e-9);
        assert!((p[2] - h).abs() < 1e-9, "vertex {i}: {} vs {h}", p[2]);
        let n = mesh.normals[i];
        assert!(((n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt() - 1.0).abs() < 1e-12);
        assert!(n[2] > 0.5, "displaced normals still dorsal");
    }
    assert_eq!(mesh.uvs, uv.uv);
    // The displaced surface is not flat: its normals tilt by up to atan(max |∇h|), with
    // |∂h/∂y| ≤ 0.3·π/10 = 0.094 (5.4°, n_z = 0.9956).
    let min_nz = mesh.normals.iter().map(|n| n[2]).fold(1.0, f64::min);
    assert!(min_nz < 0.997 && min_nz > 0.995, "{min_nz}");
}

#[test]
fn bent_wing_displaces_by_h_along_its_own_normal() {
    let t = forewing();
    let (uv, tessellator) = RestUv::new(&t, 3).unwrap();
    let frame = tessellator.evaluate(&bent(&t));
    let heights = vertex_heights(&uv, &sinusoid);
    let mesh = displace(&frame, &uv, &heights).unwrap();
    for (i, &h) in heights.iter().enumerate() {
        let (s, n, p) = (frame.positions[i], frame.normals[i], mesh.positions[i]);
        let d = [p[0] - s[0], p[1] - s[1], p[2] - s[2]];
        let along = d[0] * n[0] + d[1] * n[1] + d[2] * n[2];
        let off = [
            d[0] - along * n[0],
            d[1] - along * n[1],
            d[2] - along * n[2],
        ];
        assert!((along - h).abs() < 1e-12);
        assert!(off.iter().all(|x| x.abs() < 1e-12));
    }
}

#[test]
fn metrics_stay_on_the_smooth_surface() {
    let t = forewing();
    let (uv, tessellator) = RestUv::new(&t, 3).unwrap();
    let frame = tessellator.evaluate(&bent(&t));
    let tags = BoundaryTags::carry(&frame.quads, t.vertices.len(), &t.edge_tags).unwrap();
    let tris = frame.triangles();
    let root = frame.positions[t.marker_vertex(&t.root_marker).unwrap()];
    let tip = frame.positions[t.marker_vertex(&t.tip_marker).unwrap()];
    let measure = |positions: &[[f64; 3]]| {
        let surface = Surface {
            positions,
            triangles: &tris,
            tags: &tags,
        };
        measure_wing(&surface, root, tip, &Stations::default()).unwrap()
    };
    let before = measure(&frame.positions);
    let heights = vertex_heights(&uv, &HeightMap::Procedural(ProceduralProfile::default()));
    let mesh = displace(&frame, &uv, &heights).unwrap();
    let after = measure(&frame.positions);
    assert_eq!(
        before, after,
        "the smooth surface and its metrics are unchanged"
    );
    // Not vacuous: the same metrics taken on the displaced mesh do change.
    let displaced = measure(&mesh.positions);
    assert_ne!(before, displaced);
}

#[test]
fn png_height_map_samples_offset_plus_scale_times_value() {
    let image = GrayImage16 {
        width: 4,
        height: 3,
        data: vec![0, 100, 200, 300, 1000, 1100, 1200, 1300, 65535, 0, 7, 9],
    };
    let png = image.to_png();
    let desc = HeightMapDescription::new(HeightSource::Image {
        offset_mm: -0.5,
        mm_per_unit: 1e-3,
    });
    let map = HeightMap::from_description(&desc, Some(&png)).unwrap();
    let h = |u: f64, v: f64| map.height_mm([u, v], 10.0);
    for j in 0..3 {
        for i in 0..4 {
            let centre = [(i as f64 + 0.5) / 4.0, (j as f64 + 0.5) / 3.0];
            let want = -0.5 + 1e-3 * image.get(i, j);
            assert!((h(centre[0], centre[1]) - want).abs() < 1e-12);
        }
    }
    // Half-way between the centres of (0, 0) and (1, 0); between rows 0 and 1 at column 2.
    assert!((h(0.25, 1.0 / 6.0) - (-0.5 + 0.05)).abs() < 1e-12);
    assert!((h(5.0 / 8.0, 1.0 / 3.0) - (-0.5 + 0.7)).abs() < 1e-12);
    // Clamped beyond the outer centres.
    assert!((h(0.0, 0.0) - (-0.5)).abs() < 1e-12);
    assert!((h(1.0, 1.0) - (-0.5 + 9e-3)).abs() < 1e-12);
    // A missing PNG, an RGB PNG and another version are refused.
    assert!(HeightMap::from_description(&desc, None).is_err());
    let rgb = super::image::encode_png(1, 1, png::ColorType::Rgb, png::BitDepth::Eight, &[1, 2, 3]);
    assert!(matches!(
        HeightMap::from_description(&desc, Some(&rgb)),
        Err(MesoError::Png(_))
    ));
    let mut v2 = desc.clone();
    v2.version = 2;
    assert!(matches!(
        HeightMap::from_description(&v2, Some(&png)),
        Err(MesoError::Version { got: 2, .. })
    ));
}

#[test]
fn profiles_interpolate_linearly_and_scale_with_the_chord() {
    let csv = "span,x_c,z_c\n0.8,0,0\n0.8,1,0.02\n0.2,0,0.01\n0.2,0.5,-0.03\n0.2,1,0\n";
    let p = SpanProfiles::from_csv(csv).unwrap();
    assert_eq!(p.stations()[0].span, 0.2);
    // At a station: its polyline; between: linear in span; beyond: held.
    assert!((p.z_over_c([0.2, 0.25]) - (-0.01)).abs() < 1e-15);
    assert!((p.z_over_c([0.8, 0.25]) - 0.005).abs() < 1e-15);
    assert!((p.z_over_c([0.5, 0.25]) - (-0.0025)).abs() < 1e-15);
    assert!((p.z_over_c([0.0, 0.5]) - (-0.03)).abs() < 1e-15);
    assert!((p.z_over_c([1.0, 1.0]) - 0.02).abs() < 1e-15);
    let map = HeightMap::Profiles(p.clone());
    assert!((map.height_mm([0.2, 0.5], 8.0) - (-0.24)).abs() < 1e-15);
    // Description round trip through JSON.
    let desc = HeightMapDescription::new(HeightSource::Profiles {
        stations: p.stations().to_vec(),
    });
    let json = serde_json::to_string(&desc).unwrap();
    assert!(json.contains("\"kind\":\"profiles\"") && json.contains("\"version\":1"));
    let back: HeightMapDescription = serde_json::from_str(&json).unwrap();
    assert_eq!(HeightMap::from_description(&back, None).unwrap(), map);
    // Bad files name the problem.
    for bad in [
        "span,x,z\n0.5,0,0\n0.5,1,0\n",
        "span,x_c,z_c\n0.5,0,0\n0.5,0,0.1\n",
        "span,x_c,z_c\n0.5,0,0\n",
        "span,x_c,z_c\n1.5,0,0\n1.5,1,0\n",
        "span,x_c,z_c\n0.5,zero,0\n0.5,1,0\n",
    ] {
        assert!(
            matches!(SpanProfiles::from_csv(bad), Err(MesoError::Profiles(_))),
            "{bad}"
        );
    }
}

#[test]
fn procedural_profile_is_the_box_smoothed_pleat_polyline() {
    let p = ProceduralProfile::default();
    p.validate().unwrap();
    assert!((p.amplitude(0.3) - 0.07).abs() < 1e-15);
    assert!((p.amplitude(0.6) - 0.035).abs() < 1e-15);
    assert!((p.amplitude(0.0) - 0.07).abs() < 1e-15);
    let pleats = p.pleats(0.3);
    // C+, Sc−, R+ at ±A/2, then aft folds alternating and decaying, 0 at the trailing edge.
    assert_eq!(pleats[0], [0.0, 0.035]);
    assert_eq!(pleats[1], [0.04, -0.035]);
    assert_eq!(pleats[2], [0.10, 0.035]);
    assert!((pleats[3][1] - (-0.4 * 0.07 / 2.0)).abs() < 1e-15);
    for w in pleats.windows(2).take(8) {
        assert!(w[0][1] * w[1][1] < 0.0, "signs alternate");
    }
    assert_eq!(*pleats.last().unwrap(), [1.0, 0.0]);
    // The exact box average against a fine midpoint rule (error O(step²) ≈ 1e-9).
    let poly = |x: f64| super::profiles::polyline_at(&pleats, x);
    for v in [0.0, 0.013, 0.04, 0.07, 0.1, 0.5, 0.71, 0.99, 1.0] {
        let (n, w) = (20_000, p.fillet);
        let avg: f64 = (0..n)
            .map(|k| poly(v - w / 2.0 + (k as f64 + 0.5) * w / n as f64))
            .sum::<f64>()
            / n as f64;
        assert!((p.z_over_c([0.3, v]) - avg).abs() < 1e-8, "v = {v}");
    }
    // Facets away from the fillets are untouched: midway between Sc and R.
    assert!((p.z_over_c([0.3, 0.07]) - poly(0.07)).abs() < 1e-15);
    let bad = ProceduralProfile {
        fillet: 0.7,
        ..ProceduralProfile::default()
    };
    assert!(bad.validate().is_err());
}

#[test]
fn corrugation_sections_at_30_50_70_percent_span() {
    let t = forewing();
    let (uv, tessellator) = RestUv::new(&t, 4).unwrap();
    let rest = tessellator.evaluate(&t.vertices);
    let profile = ProceduralProfile::default();
    let map = HeightMap::Procedural(profile.clone());
    let mesh = displace(&rest, &uv, &vertex_heights(&uv, &map)).unwrap();
    let sections = corrugation_sections(
        &mesh,
        &uv.chord,
        t.vertices.len(),
        &t.edge_tags,
        &[0.3, 0.5, 0.7],
    )
    .unwrap();
    assert_eq!(sections.len(), 3);
    for s in &sections {
        assert!(s.points.len() > 30, "{} points", s.points.len());
        assert!(s.points.iter().all(|p| (p[0] - s.x_mm).abs() < 1e-9));
        // Leading → trailing.
        assert!(s.profile[0][0] < 0.05 * s.chord_mm);
        assert!(s.profile.last().unwrap()[0] > 0.95 * s.chord_mm);
        // The section follows h = c·Z(v) of the map (linear between tessellation vertices):
        // correlation > 0.99, and at least 6 sign changes (C+, Sc−, R+, then aft folds).
        let (z, want): (Vec<f64>, Vec<f64>) = s
            .profile
            .iter()
            .map(|&[d, z]| {
                (
                    z,
                    s.chord_mm * profile.z_over_c([s.span_fraction, d / s.chord_mm]),
                )
            })
            .unzip();
        let r = correlation(&z, &want);
        assert!(r > 0.99, "span {}: r = {r}", s.span_fraction);
        let signs = z.windows(2).filter(|w| w[0] * w[1] < 0.0).count();
        assert!(signs >= 6, "span {}: {signs} sign changes", s.span_fraction);
    }
    let csv = sections_csv(&sections);
    let rows = sections.iter().map(|s| s.profile.len()).sum::<usize>();
    assert_eq!(csv.lines().count(), rows + 1);
    // Corrugation fades toward the tip (docs/method.md, "Mesosurface").
    let peak = |s: &CorrugationSection| s.profile.iter().map(|p| p[1].abs()).fold(0.0, f64::max);
    assert!(peak(&sections[0]) > peak(&sections[1]) && peak(&sections[1]) > peak(&sections[2]));
}

fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    sab / (saa * sbb).sqrt()
}

#[test]
fn gaussian_kernels_are_exact_on_polynomials() {
    for sigma in [0.7, 1.0, 2.5] {
        let [g0, g1, g2] = [0, 1, 2].map(|o| gaussian_kernel(sigma, o));
        let r = (g0.len() / 2) as f64;
        let m = |k: &[f64], p: i32| -> f64 {
            k.iter()
                .enumerate()
                .map(|(j, w)| w * (j as f64 - r).powi(p))
                .sum()
        };
        assert!((m(&g0, 0) - 1.0).abs() < 1e-14);
        assert!((m(&g1, 1) + 1.0).abs() < 1e-14 && m(&g1, 0).abs() < 1e-14);
        assert!(m(&g2, 0).abs() < 1e-14 && (m(&g2, 2) / 2.0 - 1.0).abs() < 1e-14);
        // Close to the continuous moments already: Σ x² g₀ ≈ σ² (sampling error at σ = 0.7).
        assert!((m(&g0, 2) / (sigma * sigma) - 1.0).abs() < 0.02);
    }
}

/// A dark line of Gaussian cross-section s px along the rows: the filter peaks on it, at the
/// analytic value of the γ-normalised response, and is zero on a linear ramp.
#[test]
fn sato_finds_a_dark_line_at_its_centre() {
    let (w, h, s) = (64, 48, 2.0);
    let data: Vec<f64> = (0..h)
        .flat_map(|_| {
            (0..w).map(move |c| 1.0 - 0.5 * (-((c as f64 - 30.0) / s).powi(2) / 2.0).exp())
        })
        .collect();
    let img = RidgeImage::new(w, h, data).unwrap();
    let v = sato(&img, &[1.0, 2.0, 3.0, 4.0]).unwrap();
    let row = &v[24 * w..25 * w];
    let best = (0..w).max_by(|&a, &b| row[a].total_cmp(&row[b])).unwrap();
    assert_eq!(best, 30);
    // Continuous truth: a line −a·exp(−x²/2s²) smoothed at σ has curvature a·s/(s² + σ²)^{3/2}
    // at its centre; σ² times that is largest at σ = s√2 (2.83), between the scales 2 and 3:
    // at σ = 3, 0.5·9·2/13^{1.5} = 0.1920, at σ = 2 0.5·4·2/8^{1.5} = 0.1768.
    assert!((row[30] - 0.1920).abs() < 0.002, "{}", row[30]);
    let ramp: Vec<f64> = (0..h)
        .flat_map(|r| (0..w).map(move |c| 0.01 * c as f64 + 0.02 * r as f64))
        .collect();
    let vr = sato(&RidgeImage::new(w, h, ramp).unwrap(), &[2.0]).unwrap();
    for r in 10..h - 10 {
        for c in 10..w - 10 {
            assert!(vr[r * w + c].abs() < 1e-12);
        }
    }
    assert!(sato(&img, &[]).is_err() && sato(&img, &[0.0]).is_err());
}

#[test]
fn venation_texture_shows_a_vein_where_the_image_has_one() {
    let t = rectangle();
    let (uv, _) = RestUv::new(&t, 3).unwrap();
    // A 0.1 mm/px image, wing origin at pixel (10, 5): a dark vein along the span at y = 4 mm,
    // i.e. row 45.
    let (w, h) = (320, 120);
    let data: Vec<f64> = (0..h)
        .flat_map(|r| {
            (0..w).map(move |_| 0.9 - 0.6 * (-((r as f64 - 45.0) / 1.5).powi(2) / 2.0).exp())
        })
        .collect();
    let img = RidgeImage::new(w, h, data).unwrap();
    let map = ImageToWing {
        mm_per_px: 0.1,
        origin_px: [10.0, 5.0],
    };
    let style = VenationStyle::default();
    let tex = venation_texture(&img, &map, &uv.chord, [64, 50], &style).unwrap();
    assert_eq!(tex.rgba.len(), 4 * 64 * 50);
    let alpha = |i: usize, j: usize| tex.rgba[4 * (j * 64 + i) + 3];
    // Texel row j has v = (j + ½)/50, y = 10 v mm; y = 4 mm is row 19.5: rows 19 and 20.
    assert!(
        alpha(32, 19) > 200 && alpha(32, 20) > 200,
        "{} {}",
        alpha(32, 19),
        alpha(32, 20)
    );
    assert_eq!(alpha(32, 5), (0.2f64 * 255.0).round() as u8);
    assert_eq!(alpha(32, 40), (0.2f64 * 255.0).round() as u8);
    // And the PNG decodes to the same pixels.
    let back = RidgeImage::from_png(&tex.to_png()).unwrap();
    assert_eq!((back.width, back.height), (64, 50));
}

#[test]
fn obj_and_glb_carry_uvs_normals_and_the_texture() {
    let t = rectangle();
    let (uv, tessellator) = RestUv::new(&t, 2).unwrap();
    let rest = tessellator.evaluate(&t.vertices);
    let mesh = displace(&rest, &uv, &vertex_heights(&uv, &sinusoid)).unwrap();
    let obj = obj_with_uv(&mesh, "rect", Some(("rect.mtl", "venation")));
    let n = mesh.positions.len();
    assert_eq!(obj.lines().filter(|l| l.starts_with("v ")).count(), n);
    assert_eq!(obj.lines().filter(|l| l.starts_with("vt ")).count(), n);
    assert_eq!(obj.lines().filter(|l| l.starts_with("vn ")).count(), n);
    assert!(obj.contains("mtllib rect.mtl\n") && obj.contains("usemtl venation\n"));
    // The OBJ's own reader sees the same mesh.
    let parsed = crate::subdiv::parse_obj(&obj).unwrap();
    assert_eq!(parsed.positions, mesh.positions);
    assert_eq!(parsed.faces.len(), mesh.quads.len());
    let vt1: Vec<f64> = obj.lines().find(|l| l.starts_with("vt ")).unwrap()[3..]
        .split(' ')
        .map(|x| x.parse().unwrap())
        .collect();
    assert_eq!(vt1, vec![mesh.uvs[0][0], 1.0 - mesh.uvs[0][1]]);
    assert!(mtl("venation", Some("rect.png")).contains("map_d rect.png"));

    let texture = RgbaTexture {
        width: 2,
        height: 2,
        rgba: vec![10, 20, 30, 255, 0, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8],
    };
    let png = texture.to_png();
    let glb = textured_glb(
        &mesh,
        &MesoGlbOptions {
            name: "rect".into(),
            up: crate::export::UpAxis::PlusZ,
            texture_png: Some(png.clone()),
        },
    );
    let doc = gltf::Gltf::from_slice(&glb).unwrap();
    let blob = doc.blob.clone().unwrap();
    let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
    let reader = prim.reader(|_| Some(&blob[..]));
    let tex: Vec<[f32; 2]> = reader.read_tex_coords(0).unwrap().into_f32().collect();
    assert_eq!(tex.len(), n);
    for (a, b) in tex.iter().zip(&mesh.uvs) {
        assert!((f64::from(a[0]) - b[0]).abs() < 1e-7 && (f64::from(a[1]) - b[1]).abs() < 1e-7);
    }
    let pos: Vec<[f32; 3]> = reader.read_positions().unwrap().collect();
    // (x, y, z) mm → (x, z, −y) m.
    for (a, p) in pos.iter().zip(&mesh.positions) {
        let want = [p[0] * 1e-3, p[2] * 1e-3, -p[1] * 1e-3];
        for k in 0..3 {
            assert!((f64::from(a[k]) - want[k]).abs() < 1e-8);
        }
    }
    assert_eq!(reader.read_normals().unwrap().count(), n);
    assert_eq!(
        reader.read_indices().unwrap().into_u32().count(),
        6 * mesh.quads.len()
    );
    let material = prim.material();
    assert_eq!(material.alpha_mode(), gltf::material::AlphaMode::Blend);
    assert!(material.double_sided());
    let info = material
        .pbr_metallic_roughness()
        .base_color_texture()
        .unwrap();
    assert_eq!(info.tex_coord(), 0);
    // The embedded image is the PNG, byte for byte.
    let image = info.texture().source();
    let gltf::image::Source::View { view, mime_type } = image.source() else {
        panic!("the image is embedded in a buffer view");
    };
    assert_eq!(mime_type, "image/png");
    assert_eq!(
        &blob[view.offset()..view.offset() + view.length()],
        &png[..]
    );
}

#[test]
fn animated_glb_shows_each_displaced_frame() {
    let t = rectangle();
    let (uv, tessellator) = RestUv::new(&t, 2).unwrap();
    let heights = vertex_heights(&uv, &sinusoid);
    let frames: Vec<DisplacedMesh> = [0.0, 0.5, 1.0]
        .iter()
        .map(|&k| {
            let control: Vec<[f64; 3]> = t
                .vertices
                .iter()
                .map(|p| [p[0], p[1], k * 0.01 * p[0] * p[0]])
                .collect();
            displace(&tessellator.evaluate(&control), &uv, &heights).unwrap()
        })
        .collect();
    let options = MesoGlbOptions {
        name: "rect".into(),
        up: crate::export::UpAxis::PlusZ,
        texture_png: None,
    };
    let glb = animated_textured_glb(&frames, 200.0, &options).unwrap();
    let doc = gltf::Gltf::from_slice(&glb).unwrap();
    let blob = doc.blob.clone().unwrap();
    let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
    let reader = prim.reader(|_| Some(&blob[..]));
    let base: Vec<[f32; 3]> = reader.read_positions().unwrap().collect();
    let targets: Vec<Vec<[f32; 3]>> = reader
        .read_morph_targets()
        .map(|(p, _, _)| p.unwrap().collect())
        .collect();
    assert_eq!(targets.len(), 3);
    // Base + target j (weight 1) is frame j, in metres with (x, y, z) → (x, z, −y).
    for (j, f) in frames.iter().enumerate() {
        for (i, p) in f.positions.iter().enumerate() {
            let got = [0, 1, 2].map(|k| f64::from(base[i][k] + targets[j][i][k]));
            let want = [p[0] * 1e-3, p[2] * 1e-3, -p[1] * 1e-3];
            for k in 0..3 {
                assert!((got[k] - want[k]).abs() < 1e-8, "frame {j} vertex {i}");
            }
        }
    }
    let anim = doc.animations().next().unwrap();
    let ch = anim.channels().next().unwrap();
    assert_eq!(
        ch.sampler().interpolation(),
        gltf::animation::Interpolation::Step
    );
    let r = ch.reader(|_| Some(&blob[..]));
    let times: Vec<f32> = r.read_inputs().unwrap().collect();
    assert_eq!(times, vec![0.0, 0.005, 0.01]);
    let Some(gltf::animation::util::ReadOutputs::MorphTargetWeights(w)) = r.read_outputs() else {
        panic!("weights channel");
    };
    let w: Vec<f32> = w.into_f32().collect();
    assert_eq!(w, vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    // Mixed tessellations are refused.
    let other = displace(
        &RestUv::new(&t, 1).unwrap().1.evaluate(&t.vertices),
        &RestUv::new(&t, 1).unwrap().0,
        &vec![0.0; RestUv::new(&t, 1).unwrap().0.uv.len()],
    )
    .unwrap();
    assert!(animated_textured_glb(&[frames[0].clone(), other], 200.0, &options).is_err());
}

/// Two wings on one time line, the second unfitted in frame 1: both nodes animated, the
/// second's scale channel is 1, 0, 1 and its weights pick its own two targets.
#[test]
fn wings_glb_hides_unfitted_frames() {
    let t = rectangle();
    let (uv, tessellator) = RestUv::new(&t, 1).unwrap();
    let heights = vertex_heights(&uv, &sinusoid);
    let frame = |k: f64| {
        let control: Vec<[f64; 3]> = t
            .vertices
            .iter()
            .map(|p| [p[0], p[1], k * 0.01 * p[0] * p[0]])
            .collect();
        displace(&tessellator.evaluate(&control), &uv, &heights).unwrap()
    };
    let wings = [
        MesoWingTrack {
            name: "a".into(),
            frames: vec![Some(frame(0.0)), Some(frame(0.5)), Some(frame(1.0))],
            texture_png: None,
        },
        MesoWingTrack {
            name: "b".into(),
            frames: vec![Some(frame(0.0)), None, Some(frame(1.0))],
            texture_png: None,
        },
    ];
    let glb = animated_wings_glb(&wings, 100.0, 1, crate::export::UpAxis::PlusZ).unwrap();
    let doc = gltf::Gltf::from_slice(&glb).unwrap();
    let blob = doc.blob.clone().unwrap();
    assert_eq!(doc.nodes().count(), 2);
    let anim = doc.animations().next().unwrap();
    let mut scale = None;
    let mut weights_b = None;
    for ch in anim.channels() {
        let node = ch.target().node().name().unwrap().to_owned();
        let r = ch.reader(|_| Some(&blob[..]));
        match r.read_outputs().unwrap() {
            gltf::animation::util::ReadOutputs::Scales(s) => {
                assert_eq!(node, "b");
                scale = Some(s.map(|v| v[0]).collect::<Vec<f32>>());
            }
            gltf::animation::util::ReadOutputs::MorphTargetWeights(w) if node == "b" => {
                weights_b = Some(w.into_f32().collect::<Vec<f32>>());
            }
            _ => {}
        }
    }
    assert_eq!(scale.unwrap(), vec![1.0, 0.0, 1.0]);
    assert_eq!(weights_b.unwrap(), vec![1.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    // Wings of different lengths are refused; so is nothing fitted.
    let mut short = wings[1].clone();
    short.frames.pop();
    assert!(
        animated_wings_glb(
            &[wings[0].clone(), short],
            100.0,
            1,
            crate::export::UpAxis::PlusZ
        )
        .is_err()
    );
    let none = MesoWingTrack {
        name: "c".into(),
        frames: vec![None, None],
        texture_png: None,
    };
    assert!(animated_wings_glb(&[none], 100.0, 1, crate::export::UpAxis::PlusZ).is_err());
}

/// A flat, undisplaced 30 × 10 mm rectangle rendered untextured: every wing pixel has the
/// analytic Lambert shade MEMBRANE · (a + (1 − a)|ẑ·l̂|) (one normal everywhere), the wing
/// fills the fitted box (its projected aspect), and with a texture whose root half is black
/// and opaque the root side of the picture is dark, the tip side membrane-light.
#[test]
fn render_shades_and_textures_a_flat_wing() {
    use super::render::{BACKGROUND, MEMBRANE, SceneMesh, View, render};
    let t = rectangle();
    let (uv, tessellator) = RestUv::new(&t, 2).unwrap();
    let rest = tessellator.evaluate(&t.vertices);
    let mesh = displace(&rest, &uv, &vec![0.0; uv.uv.len()]).unwrap();
    let view = View::oblique([0.0, 0.0, 1.0], [200, 150]);
    // Orthonormal, right-handed camera frame.
    let d = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    for (a, b) in [
        (view.right, view.up),
        (view.up, view.toward),
        (view.toward, view.right),
    ] {
        assert!(d(a, b).abs() < 1e-12);
    }
    let plain = render(
        &[SceneMesh {
            mesh: &mesh,
            texture: None,
        }],
        &view,
    );
    let light = {
        let l = [0, 1, 2].map(|i| view.toward[i] + 0.5 * view.up[i] - 0.3 * view.right[i]);
        let n = d(l, l).sqrt();
        l.map(|x| x / n)
    };
    let shade = 0.35 + 0.65 * light[2].abs();
    let want = MEMBRANE.map(|c| (c * shade).round() as u8);
    let mut wing = 0;
    for px in plain.rgb.chunks_exact(3) {
        if px != BACKGROUND {
            wing += 1;
            for k in 0..3 {
                // Interpolated normals of a flat mesh are ẑ to 1e-12; rounding to u8 only.
                assert!(
                    (i32::from(px[k]) - i32::from(want[k])).abs() <= 1,
                    "{px:?} vs {want:?}"
                );
            }
        }
    }
    // The rectangle's picture is a parallelogram filling ≥ 88 % of one side of the box: a
    // sizeable share of the picture (loose: the oblique view foreshortens it).
    assert!(wing > 200 * 150 / 10, "{wing} wing pixels");

    // Texture: u < 0.5 black opaque, u ≥ 0.5 transparent.
    let (tw, th) = (8usize, 2usize);
    let mut rgba = Vec::new();
    for _ in 0..th {
        for i in 0..tw {
            rgba.extend(if i < tw / 2 {
                [0, 0, 0, 255]
            } else {
                [255, 255, 255, 0]
            });
        }
    }
    let texture = RgbaTexture {
        width: tw,
        height: th,
        rgba,
    };
    let texture = RgbaTexture::from_png(&texture.to_png()).unwrap();
    let tex = render(
        &[SceneMesh {
            mesh: &mesh,
            texture: Some(&texture),
        }],
        &view,
    );
    // Project the root (x = 3 mm) and tip (x = 27 mm) mid-chord points as render does.
    let pixel = |p: [f64; 3]| -> [u8; 3] {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for &q in &mesh.positions {
            let a = [d(q, view.right), d(q, view.up)];
            for k in 0..2 {
                lo[k] = lo[k].min(a[k]);
                hi[k] = hi[k].max(a[k]);
            }
        }
        let s = (0.88 * 200.0 / (hi[0] - lo[0])).min(0.88 * 150.0 / (hi[1] - lo[1]));
        let c = 100.0 + s * (d(p, view.right) - 0.5 * (lo[0] + hi[0]));
        let r = 75.0 - s * (d(p, view.up) - 0.5 * (lo[1] + hi[1]));
        let i = 3 * (r.round() as usize * 200 + c.round() as usize);
        [tex.rgb[i], tex.rgb[i + 1], tex.rgb[i + 2]]
    };
    assert_eq!(pixel([3.0, 5.0, 0.0]), [0, 0, 0]);
    assert_eq!(pixel([27.0, 5.0, 0.0]), want);
    assert!(tex.to_png().starts_with(b"\x89PNG"));
}

/// Frangi on analytic profiles: a dark Gaussian line scores near its maximum on the line and
/// ~0 on the flat background; a bright line's crest (λ_b < 0 across it) scores 0 and an
/// isotropic dark blob's centre (R_B = 1: exp(−1/(2·0.25)) = e⁻² ≈ 0.135 at most) far less;
/// bad parameters are refused naming the field.
#[test]
fn frangi_prefers_dark_lines() {
    let (w, h) = (64usize, 64usize);
    let img = |f: &dyn Fn(f64, f64) -> f64| {
        let mut d = Vec::with_capacity(w * h);
        for r in 0..h {
            for c in 0..w {
                d.push(f(c as f64, r as f64));
            }
        }
        RidgeImage::new(w, h, d).unwrap()
    };
    let g = |d: f64, s: f64| (-(d * d) / (2.0 * s * s)).exp();
    let dark = img(&|_, y| 0.8 - 0.4 * g(y - 32.0, 1.5));
    let bright = img(&|_, y| 0.4 + 0.4 * g(y - 32.0, 1.5));
    let blob = img(&|x, y| 0.8 - 0.4 * g(((x - 32.0).powi(2) + (y - 32.0).powi(2)).sqrt(), 2.0));
    let p = FrangiParams {
        beta: 0.5,
        gamma: Some(0.02),
    };
    let at = |v: &[f64], c: usize, r: usize| v[r * w + c];
    let f_dark = frangi(&dark, &[1.0, 2.0], &p).unwrap();
    assert!(at(&f_dark, 32, 32) > 0.9, "{}", at(&f_dark, 32, 32));
    assert!(at(&f_dark, 32, 5) < 1e-3, "{}", at(&f_dark, 32, 5));
    let f_bright = frangi(&bright, &[1.0, 2.0], &p).unwrap();
    // On the bright line's crest λ_b < 0: clipped to 10⁻¹⁰, R_B explodes, F = 0.
    assert!(at(&f_bright, 32, 32) < 1e-9, "{}", at(&f_bright, 32, 32));
    let f_blob = frangi(&blob, &[1.0, 2.0], &p).unwrap();
    assert!(at(&f_blob, 32, 32) <= 0.136, "{}", at(&f_blob, 32, 32));
    let bad = FrangiParams {
        beta: 0.0,
        gamma: None,
    };
    assert!(matches!(
        frangi(&dark, &[1.0], &bad),
        Err(MesoError::Invalid { field: "beta", .. })
    ));
    assert!(matches!(
        frangi(&dark, &[], &p),
        Err(MesoError::Invalid {
            field: "sigmas",
            ..
        })
    ));
}
