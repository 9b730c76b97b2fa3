use super::*;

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

    /// The JSON form has METHOD.md's keys and round-trips.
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

    /// METHOD.md's example parses (without `boundary` it defaults to edge-and-corner).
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
