use super::*;
use approx::assert_relative_eq;

fn vtx(x: f64, y: f64, marker: Option<&str>) -> CageVertex {
    CageVertex {
        xy: [x, y],
        marker: marker.map(str::to_owned),
    }
}

/// Hinge (one vertex), two columns of three and two, apex (one vertex).
fn columns() -> Vec<Vec<CageVertex>> {
    vec![
        vec![vtx(0.0, 0.0, None)],
        vec![
            vtx(2.0, 0.3, Some("pt1")),
            vtx(2.0, 3.9, Some("pt2")),
            vtx(2.0, 5.0, None),
        ],
        vec![vtx(7.3, 0.3, Some("pt3")), vtx(7.3, 3.9, Some("pt4"))],
        vec![vtx(9.0, 0.0, None)],
    ]
}

mod from_columns {
    use super::*;

    #[test]
    fn zips_columns_into_quads_and_fans() {
        let t = Template::from_columns("fw", &columns(), "pt1", "pt3").unwrap();
        assert_eq!(t.vertices.len(), 7);
        // hinge fan: 2 triangles; middle strip: 1 quad + 1 triangle; apex fan: 1 triangle.
        let sizes: Vec<usize> = t.faces.iter().map(Vec::len).collect();
        assert_eq!(sizes, vec![3, 3, 4, 3, 3]);
        assert_eq!(t.marker_vertex("pt4"), Some(5));
    }

    /// Every face is counter-clockwise seen from +z (dorsal), so its signed area is positive.
    #[test]
    fn faces_wind_dorsal_up() {
        let t = Template::from_columns("fw", &columns(), "pt1", "pt3").unwrap();
        for f in &t.faces {
            let mut area2 = 0.0;
            for k in 0..f.len() {
                let a = t.vertices[f[k]];
                let b = t.vertices[f[(k + 1) % f.len()]];
                area2 += a[0] * b[1] - b[0] * a[1];
            }
            assert!(area2 > 0.0, "face {f:?} winds clockwise");
        }
    }

    /// Boundary tags cover the whole boundary, leading along the first rows.
    #[test]
    fn tags_the_boundary() {
        let t = Template::from_columns("fw", &columns(), "pt1", "pt3").unwrap();
        let tags = &t.edge_tags;
        assert_eq!(tags.leading, vec![[0, 1], [1, 4], [4, 6]]);
        assert_eq!(tags.root, vec![[3, 0]]);
        assert_eq!(tags.tip, vec![[6, 5]]);
        assert_eq!(tags.trailing, vec![[5, 3]]);
    }

    #[test]
    fn refuses_unknown_root_marker() {
        let err = Template::from_columns("fw", &columns(), "pt9", "pt3").unwrap_err();
        assert!(matches!(
            err,
            TemplateError::UnknownMarker { role: "root", .. }
        ));
    }
}

mod serde_form {
    use super::*;

    /// The JSON form has the keys of docs/method.md, "File formats", and round-trips.
    #[test]
    fn round_trips_method_json() {
        let t = Template::from_columns("fw", &columns(), "pt1", "pt3").unwrap();
        let json = serde_json::to_string(&t).unwrap();
        for key in [
            "\"name\"",
            "\"units\":\"mm\"",
            "\"boundary\":\"edge-and-corner\"",
            "\"edge_tags\"",
            "\"root_marker\"",
            "\"tip_marker\"",
        ] {
            assert!(json.contains(key), "{key} missing from {json}");
        }
        let back: Template = serde_json::from_str(&json).unwrap();
        assert_eq!(back, t);
    }

    /// The specified example parses (without `boundary` it defaults to edge-and-corner).
    #[test]
    fn parses_method_example() {
        let json = r#"{ "name": "hindwing-left", "units": "mm",
          "vertices": [[0,0,0],[5.3,0.1,0],[5.3,3.6,0],[0,3.6,0]],
          "faces": [[0,1,2,3]],
          "edge_tags": { "leading": [[0,1]], "trailing": [[2,3]], "root": [[3,0]], "tip": [[1,2]] },
          "markers": [ { "name": "pt1", "vertex": 0 }, { "name": "pt5", "vertex": 1 } ],
          "root_marker": "pt1", "tip_marker": "pt5" }"#;
        let t: Template = serde_json::from_str(json).unwrap();
        assert_eq!(t.boundary, BoundaryMode::EdgeAndCorner);
        t.validate().unwrap();
    }

    #[test]
    fn validate_rejects_interior_tag() {
        let mut t = Template::from_columns("fw", &columns(), "pt1", "pt3").unwrap();
        t.edge_tags.trailing.push([1, 4 + 1]);
        assert!(matches!(
            t.validate(),
            Err(TemplateError::NotBoundary { .. })
        ));
    }
}

/// Limit points must reproduce their targets to this (mm): the brief's 1e-9 mm, far above
/// the rounding of the solve (cond ≲ 10 times 2e-16 times ≈ 35 mm ≈ 1e-13 mm) and far below
/// any click precision (≈ 0.01 mm).
const LIMIT_TOL_MM: f64 = 1e-9;

/// A 4-station × 3-row marker grid on a slightly bowed wing (5.3 × 3.6 mm, the paper's
/// spacing), rows shifted by the bow like the synthetic planforms.
fn grid_markers() -> Vec<(String, [f64; 2])> {
    let mut out = Vec::new();
    for i in 0..4 {
        let x = 2.0 + 5.3 * f64::from(i);
        let bow = -0.2 * (std::f64::consts::PI * x / 20.0).sin();
        for j in 0..3 {
            out.push((
                format!("pt{}", out.len() + 1),
                [x, bow + 0.2 + 3.6 * f64::from(j)],
            ));
        }
    }
    out
}

/// Marker names and clicked positions (mm, wing frame).
type Clicks = Vec<(String, [f64; 2])>;

/// The forewing planform's markers (synthetic generator) and its outline, sampled along the
/// leading edge root → tip and back along the trailing edge.
fn forewing() -> (Clicks, Vec<[f64; 2]>, String, String) {
    use crate::synth::planform::Planform;
    let pf = Planform::forewing();
    let spots = pf.markers(|k| format!("pt{}", k + 1));
    let (root, tip) = Planform::root_and_tip(&spots);
    let markers = spots
        .iter()
        .map(|m| {
            (
                m.name.clone(),
                [m.xi_mm, pf.leading_edge_y(m.xi_mm) + m.eta_mm],
            )
        })
        .collect();
    let n = 60;
    let xi = |k: usize| pf.span_mm * k as f64 / n as f64;
    let mut outline: Vec<[f64; 2]> = (0..=n).map(|k| [xi(k), pf.leading_edge_y(xi(k))]).collect();
    outline.extend(
        (1..n)
            .rev()
            .map(|k| [xi(k), pf.leading_edge_y(xi(k)) + pf.chord(xi(k))]),
    );
    (markers, outline, root, tip)
}

/// Each marker's limit point equals its click.
fn assert_limits_at_markers(t: &Template, markers: &[(String, [f64; 2])]) {
    let limits = t.limit_marker_positions().unwrap();
    assert_eq!(limits.len(), markers.len());
    for (m, (tm, l)) in markers.iter().zip(t.markers.iter().zip(&limits)) {
        assert_eq!(tm.name, m.0);
        assert_relative_eq!(l[0], m.1[0], epsilon = LIMIT_TOL_MM);
        assert_relative_eq!(l[1], m.1[1], epsilon = LIMIT_TOL_MM);
        assert_eq!(l[2], 0.0);
    }
}

/// Every boundary edge carries exactly one tag (validate checks it; this states it directly).
fn assert_boundary_covered(t: &Template) {
    let boundary: BTreeSet<[usize; 2]> = boundary_edges(&t.faces)
        .into_iter()
        .map(|[a, b]| [a.min(b), a.max(b)])
        .collect();
    let mut tagged = BTreeSet::new();
    for (_, edges) in t.edge_tags.by_name() {
        for &[a, b] in edges {
            assert!(tagged.insert([a.min(b), a.max(b)]), "{a}-{b} tagged twice");
        }
    }
    assert_eq!(tagged, boundary);
}

mod from_markers {
    use super::*;

    /// Grid markers: the limit points pass through the clicks, the cage is valid and all
    /// quads (a grid pairs perfectly), and the boundary is fully tagged by side.
    #[test]
    fn grid_limits_pass_through_clicks() {
        let m = grid_markers();
        let t = Template::from_markers("fw", &m, "pt1", "pt10", None, BoundaryMode::EdgeAndCorner)
            .unwrap();
        t.validate().unwrap();
        assert_eq!(t.vertices.len(), 12, "no extra vertices without an outline");
        assert!(t.faces.iter().all(|f| f.len() == 4), "{:?}", t.faces);
        assert_eq!(t.faces.len(), 6);
        assert_limits_at_markers(&t, &m);
        assert_boundary_covered(&t);
        // Leading edge: the first row (pt1, pt4, pt7, pt10 → vertices 0, 3, 6, 9).
        let mut lead: Vec<[usize; 2]> = t.edge_tags.leading.clone();
        lead.sort_unstable();
        assert_eq!(lead, vec![[0, 3], [3, 6], [6, 9]]);
        assert_eq!(t.edge_tags.root.len(), 2);
        assert_eq!(t.edge_tags.tip.len(), 2);
        assert_eq!(t.edge_tags.trailing.len(), 3);
    }

    /// The solve moved the cage: on a curved planform the control vertices are not the clicks
    /// (on a uniform grid they nearly are: collocation reproduces linear functions exactly).
    #[test]
    fn cage_differs_from_clicks() {
        let (m, outline, root, tip) = forewing();
        let t = Template::from_markers(
            "fw",
            &m,
            &root,
            &tip,
            Some(&outline),
            BoundaryMode::EdgeAndCorner,
        )
        .unwrap();
        let moved = m
            .iter()
            .zip(&t.vertices)
            .map(|(m, v)| (m.1[0] - v[0]).hypot(m.1[1] - v[1]))
            .fold(0.0, f64::max);
        assert!(moved > 1e-2, "largest move {moved} mm");
    }

    /// edge-only: corners are smoothed, the solve still interpolates.
    #[test]
    fn edge_only_interpolates() {
        let m = grid_markers();
        let t =
            Template::from_markers("fw", &m, "pt1", "pt10", None, BoundaryMode::EdgeOnly).unwrap();
        assert_eq!(t.boundary, BoundaryMode::EdgeOnly);
        assert_limits_at_markers(&t, &m);
    }

    /// The synthetic forewing's markers with its outline: extra vertices only outside the
    /// markers' hull (root, tip, trailing edge), limits still through the clicks, every
    /// boundary edge tagged, the extra vertices' limits on the outline points they came from.
    #[test]
    fn forewing_with_outline() {
        let (m, outline, root, tip) = forewing();
        let t = Template::from_markers(
            "fw",
            &m,
            &root,
            &tip,
            Some(&outline),
            BoundaryMode::EdgeAndCorner,
        )
        .unwrap();
        t.validate().unwrap();
        assert!(t.vertices.len() > m.len(), "the outline adds vertices");
        assert!(
            t.vertices.len() < m.len() + outline.len() / 2,
            "but only a few"
        );
        assert_limits_at_markers(&t, &m);
        assert_boundary_covered(&t);
        let all: Vec<usize> = (0..t.vertices.len()).collect();
        let limits = t
            .refiner()
            .unwrap()
            .control_limit_stencils()
            .unwrap()
            .select(&all)
            .positions(&t.vertices);
        for l in &limits[m.len()..] {
            let on_outline = outline
                .iter()
                .any(|o| (o[0] - l[0]).abs() < LIMIT_TOL_MM && (o[1] - l[1]).abs() < LIMIT_TOL_MM);
            assert!(
                on_outline,
                "extra vertex limit {l:?} is not an outline point"
            );
        }
        let quads = t.faces.iter().filter(|f| f.len() == 4).count();
        assert!(quads * 2 >= t.faces.len(), "mostly quads: {:?}", t.faces);
    }

    /// Same inputs, same template (no hash-order or float-order dependence).
    #[test]
    fn deterministic() {
        let (m, outline, root, tip) = forewing();
        let make = || {
            Template::from_markers(
                "fw",
                &m,
                &root,
                &tip,
                Some(&outline),
                BoundaryMode::default(),
            )
            .unwrap()
        };
        assert_eq!(make(), make());
    }

    #[test]
    fn refuses_too_few_markers() {
        let m = &grid_markers()[..2];
        let err = Template::from_markers("fw", m, "pt1", "pt2", None, BoundaryMode::default())
            .unwrap_err();
        assert_eq!(err, TemplateError::TooFewMarkers { got: 2 });
    }

    #[test]
    fn refuses_duplicate_name() {
        let mut m = grid_markers();
        m[3].0 = "pt1".into();
        let err = Template::from_markers("fw", &m, "pt1", "pt10", None, BoundaryMode::default())
            .unwrap_err();
        assert_eq!(err, TemplateError::DuplicateMarker { name: "pt1".into() });
    }

    #[test]
    fn refuses_coincident_clicks() {
        let mut m = grid_markers();
        m[5].1 = m[4].1;
        let err = Template::from_markers("fw", &m, "pt1", "pt10", None, BoundaryMode::default())
            .unwrap_err();
        assert_eq!(
            err,
            TemplateError::CoincidentMarkers {
                first: "pt5".into(),
                second: "pt6".into()
            }
        );
    }

    #[test]
    fn refuses_collinear_markers() {
        let m: Vec<(String, [f64; 2])> = (0..4)
            .map(|i| (format!("pt{i}"), [f64::from(i), 0.5 * f64::from(i)]))
            .collect();
        let err = Template::from_markers("fw", &m, "pt0", "pt3", None, BoundaryMode::default())
            .unwrap_err();
        assert_eq!(err, TemplateError::Collinear);
    }

    #[test]
    fn refuses_unknown_tip() {
        let err = Template::from_markers(
            "fw",
            &grid_markers(),
            "pt1",
            "pt99",
            None,
            BoundaryMode::default(),
        )
        .unwrap_err();
        assert!(matches!(
            err,
            TemplateError::UnknownMarker { role: "tip", .. }
        ));
    }

    #[test]
    fn refuses_nan_click() {
        let mut m = grid_markers();
        m[2].1[1] = f64::NAN;
        let err = Template::from_markers("fw", &m, "pt1", "pt10", None, BoundaryMode::default())
            .unwrap_err();
        assert_eq!(
            err,
            TemplateError::NotFinite {
                what: "marker pt3".into()
            }
        );
    }
}

mod into_interpolating {
    use super::*;

    /// A column template solved so its vertices' limit points are where its vertices were.
    #[test]
    fn columns_become_limit_points() {
        let t = Template::from_columns("fw", &columns(), "pt1", "pt3").unwrap();
        let before = t.vertices.clone();
        let s = t.clone().into_interpolating().unwrap();
        assert_eq!(s.faces, t.faces);
        assert_eq!(s.edge_tags, t.edge_tags);
        let all: Vec<usize> = (0..before.len()).collect();
        let limits = s
            .refiner()
            .unwrap()
            .control_limit_stencils()
            .unwrap()
            .select(&all)
            .positions(&s.vertices);
        for (l, b) in limits.iter().zip(&before) {
            for d in 0..3 {
                assert_relative_eq!(l[d], b[d], epsilon = LIMIT_TOL_MM);
            }
        }
    }

    /// Before the solve, the limit points of marker vertices are not the markers.
    #[test]
    fn unsolved_limits_are_inside() {
        let t = Template::from_columns("fw", &columns(), "pt1", "pt3").unwrap();
        let l = t.limit_marker_positions().unwrap();
        let v = t.vertices[t.markers[1].vertex];
        assert!((l[1][1] - v[1]).abs() > 1e-3);
    }
}

mod from_obj {
    use super::*;
    use crate::subdiv::write_obj;

    fn tags_json(t: &Template) -> String {
        serde_json::json!({
            "name": t.name,
            "boundary": t.boundary,
            "edge_tags": t.edge_tags,
            "markers": t.markers,
            "root_marker": t.root_marker,
            "tip_marker": t.tip_marker,
        })
        .to_string()
    }

    /// OBJ (vertex order kept) + tags round-trips a template exactly.
    #[test]
    fn round_trips() {
        let t = Template::from_markers(
            "hw",
            &grid_markers(),
            "pt1",
            "pt10",
            None,
            BoundaryMode::EdgeOnly,
        )
        .unwrap();
        let obj = write_obj(&["hw"], &t.vertices, None, &t.faces);
        let back = Template::from_obj(&obj, &tags_json(&t)).unwrap();
        assert_eq!(back, t);
    }

    fn square_obj(extra: &str) -> String {
        format!("v 0 0 0\nv 5 0 0\nv 5 3 0\nv 0 3 0\nf 1 2 3 4\n{extra}")
    }

    const SQUARE_TAGS: &str = r#"{ "name": "sq",
      "edge_tags": { "leading": [[0,1]], "trailing": [[2,3]], "root": [[3,0]], "tip": [[1,2]] },
      "markers": [ { "name": "pt1", "vertex": 0 }, { "name": "pt2", "vertex": 1 } ],
      "root_marker": "pt1", "tip_marker": "pt2" }"#;

    #[test]
    fn boundary_from_obj_tag() {
        let t = Template::from_obj(&square_obj("t interpolateboundary 1/0/0 2\n"), SQUARE_TAGS)
            .unwrap();
        assert_eq!(t.boundary, BoundaryMode::EdgeOnly);
        assert_eq!(t.units, "mm");
    }

    #[test]
    fn refuses_boundary_conflict() {
        let tags = SQUARE_TAGS.replace(
            "\"name\": \"sq\"",
            "\"name\": \"sq\", \"boundary\": \"edge-and-corner\"",
        );
        let err =
            Template::from_obj(&square_obj("t interpolateboundary 1/0/0 2\n"), &tags).unwrap_err();
        assert_eq!(
            err,
            TemplateError::BoundaryConflict {
                obj: BoundaryMode::EdgeOnly,
                json: BoundaryMode::EdgeAndCorner
            }
        );
    }

    #[test]
    fn refuses_creases() {
        let err = Template::from_obj(&square_obj("t crease 2/1/0 0 2 10\n"), SQUARE_TAGS);
        assert!(
            matches!(
                err,
                Err(TemplateError::UnsupportedObjTags { .. }) | Err(TemplateError::Obj(_))
            ),
            "{err:?}"
        );
    }

    #[test]
    fn refuses_bad_json() {
        let err = Template::from_obj(&square_obj(""), "{ \"name\": 3 }").unwrap_err();
        assert!(matches!(err, TemplateError::TagsJson { .. }));
    }

    #[test]
    fn refuses_bad_obj() {
        let err = Template::from_obj("v 0 0\nf 1 2 3\n", SQUARE_TAGS).unwrap_err();
        assert!(matches!(err, TemplateError::Obj(_)));
    }

    /// Validation runs on upload: an untagged boundary edge is named.
    #[test]
    fn validates() {
        let tags = SQUARE_TAGS.replace("\"tip\": [[1,2]]", "\"tip\": []");
        let err = Template::from_obj(&square_obj(""), &tags).unwrap_err();
        assert_eq!(err, TemplateError::UntaggedBoundary { edge: [1, 2] });
    }
}

/// One test per rejection of [`Template::validate`], each checking the element is named.
mod validate {
    use super::*;

    /// Two unit quads side by side: 0-1-4-3 and 1-2-5-4 (vertices 0,1,2 along y = 0).
    fn two_quads() -> Template {
        Template {
            name: "t".into(),
            units: "mm".into(),
            boundary: BoundaryMode::EdgeAndCorner,
            vertices: vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [2.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [1.0, 1.0, 0.0],
                [2.0, 1.0, 0.0],
            ],
            faces: vec![vec![0, 1, 4, 3], vec![1, 2, 5, 4]],
            edge_tags: EdgeTags {
                leading: vec![[0, 1], [1, 2]],
                trailing: vec![[5, 4], [4, 3]],
                root: vec![[3, 0]],
                tip: vec![[2, 5]],
            },
            markers: vec![
                TemplateMarker {
                    name: "pt1".into(),
                    vertex: 0,
                },
                TemplateMarker {
                    name: "pt2".into(),
                    vertex: 2,
                },
            ],
            root_marker: "pt1".into(),
            tip_marker: "pt2".into(),
            mirrored: false,
        }
    }

    #[test]
    fn accepts_the_fixture() {
        two_quads().validate().unwrap();
    }

    #[test]
    fn units() {
        let mut t = two_quads();
        t.units = "cm".into();
        assert_eq!(t.validate(), Err(TemplateError::Units { got: "cm".into() }));
    }

    #[test]
    fn non_finite_vertex() {
        let mut t = two_quads();
        t.vertices[4][0] = f64::INFINITY;
        assert_eq!(
            t.validate(),
            Err(TemplateError::NotFinite {
                what: "vertex 4".into()
            })
        );
    }

    #[test]
    fn face_vertex_out_of_range() {
        let mut t = two_quads();
        t.faces[1][2] = 9;
        assert_eq!(
            t.validate(),
            Err(TemplateError::Mesh(TopologyError::VertexOutOfRange {
                face: 1,
                vertex: 9,
                num_vertices: 6
            }))
        );
    }

    #[test]
    fn marker_vertex_out_of_range() {
        let mut t = two_quads();
        t.markers[1].vertex = 6;
        assert_eq!(
            t.validate(),
            Err(TemplateError::MarkerVertexOutOfRange {
                name: "pt2".into(),
                vertex: 6,
                count: 6
            })
        );
    }

    #[test]
    fn duplicate_marker_name() {
        let mut t = two_quads();
        t.markers[1].name = "pt1".into();
        assert_eq!(
            t.validate(),
            Err(TemplateError::DuplicateMarker { name: "pt1".into() })
        );
    }

    #[test]
    fn two_markers_on_one_vertex() {
        let mut t = two_quads();
        t.markers[1].vertex = 0;
        assert_eq!(
            t.validate(),
            Err(TemplateError::SharedVertex {
                vertex: 0,
                first: "pt1".into(),
                second: "pt2".into()
            })
        );
    }

    #[test]
    fn root_marker_missing() {
        let mut t = two_quads();
        t.root_marker = "pt7".into();
        assert_eq!(
            t.validate(),
            Err(TemplateError::UnknownMarker {
                role: "root",
                name: "pt7".into()
            })
        );
    }

    #[test]
    fn tip_marker_missing() {
        let mut t = two_quads();
        t.tip_marker = String::new();
        assert!(matches!(
            t.validate(),
            Err(TemplateError::UnknownMarker { role: "tip", .. })
        ));
    }

    /// Face 0 collapsed onto the line y = 0 (its corners stay distinct).
    #[test]
    fn zero_area_face() {
        let mut t = two_quads();
        t.vertices[3] = [0.0, 0.0, 0.0];
        t.vertices[4] = [1.0, 0.0, 0.0];
        t.vertices[0] = [-1.0, 0.0, 0.0];
        assert!(matches!(
            t.validate(),
            Err(TemplateError::ZeroArea { face: 0, .. })
        ));
    }

    /// Both faces reversed: consistent with each other, but the normal points to −z.
    #[test]
    fn ventral_winding() {
        let mut t = two_quads();
        for f in &mut t.faces {
            f.reverse();
        }
        assert!(matches!(
            t.validate(),
            Err(TemplateError::NotDorsal { face: 0, .. })
        ));
    }

    /// One face reversed: the two faces traverse edge 1–4 the same way.
    #[test]
    fn adjacent_faces_disagree() {
        let mut t = two_quads();
        t.faces[1].reverse();
        assert!(matches!(
            t.validate(),
            Err(TemplateError::Mesh(
                TopologyError::InconsistentWinding { .. }
            ))
        ));
    }

    /// A third face on edge 1–4 (a fin standing up from the wing).
    #[test]
    fn non_manifold_edge() {
        let mut t = two_quads();
        t.vertices.push([1.0, 0.5, 1.0]);
        t.faces.push(vec![1, 4, 6]);
        assert_eq!(
            t.validate(),
            Err(TemplateError::Mesh(TopologyError::NonManifoldEdge {
                v0: 1,
                v1: 4,
                faces: vec![0, 1, 2]
            }))
        );
    }

    #[test]
    fn face_with_two_corners() {
        let mut t = two_quads();
        t.faces.push(vec![0, 1]);
        assert_eq!(
            t.validate(),
            Err(TemplateError::Mesh(TopologyError::DegenerateFace {
                face: 2,
                len: 2
            }))
        );
    }

    #[test]
    fn tag_on_interior_edge() {
        let mut t = two_quads();
        t.edge_tags.root.push([1, 4]);
        assert_eq!(
            t.validate(),
            Err(TemplateError::NotBoundary {
                tag: "root",
                edge: [1, 4]
            })
        );
    }

    #[test]
    fn untagged_boundary_edge() {
        let mut t = two_quads();
        t.edge_tags.tip.clear();
        assert_eq!(
            t.validate(),
            Err(TemplateError::UntaggedBoundary { edge: [2, 5] })
        );
    }

    #[test]
    fn edge_tagged_twice() {
        let mut t = two_quads();
        t.edge_tags.tip.push([1, 2]);
        assert_eq!(
            t.validate(),
            Err(TemplateError::TaggedTwice {
                edge: [1, 2],
                first: "leading",
                second: "tip"
            })
        );
    }
}

mod mirrored_and_zip {
    use super::super::*;

    fn column(x: f64, ys: &[f64]) -> Vec<CageVertex> {
        ys.iter()
            .enumerate()
            .map(|(k, &y)| CageVertex {
                xy: [x, y],
                marker: (k == 0).then(|| format!("m{x}")),
            })
            .collect()
    }

    /// `mirrored` survives JSON (and is left out when false), and a mirrored template's
    /// tessellation flipped for measuring has the opposite normals and winding.
    #[test]
    fn mirrored_round_trips_and_flips_the_surface() {
        let cols = [column(0.0, &[0.0, 2.0, 4.0]), column(3.0, &[0.0, 2.0, 4.0])];
        let t = Template::from_columns("z", &cols, "m0", "m3").unwrap();
        assert!(!serde_json::to_string(&t).unwrap().contains("mirrored"));
        let m = t.clone().with_mirrored(true);
        let json = serde_json::to_string(&m).unwrap();
        assert!(json.contains("\"mirrored\":true"));
        let back: Template = serde_json::from_str(&json).unwrap();
        assert_eq!(back, m);
        assert_eq!(m.dorsal_sign(), -1.0);
        let refiner = crate::subdiv::Refiner::new(m.level().unwrap(), 1);
        let tess = crate::subdiv::Tessellator::new(&refiner, 1).unwrap();
        let rest = tess.evaluate(&m.vertices);
        let flipped = rest.clone().flipped_if(m.mirrored);
        for (a, b) in rest.normals.iter().zip(&flipped.normals) {
            assert!(a[2] > 0.99 && b[2] < -0.99);
        }
        assert_eq!(
            flipped.quads[0],
            [
                rest.quads[0][0],
                rest.quads[0][3],
                rest.quads[0][2],
                rest.quads[0][1]
            ]
        );
    }
}
