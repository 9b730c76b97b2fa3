use super::coefs::{parse_coefs, write_coefs};
use super::points::*;
use super::rig::*;
use super::*;
use crate::testutil::{self, CAVE_BATS_PREFIX};
use nalgebra::{Vector2, Vector3};

/// A small xypts set: 3 points (one named with an underscore), 2 cameras, 4 frames, some missing.
fn sample_xy(names: &[&str]) -> XyPoints {
    let mut xy = XyPoints::new(names.iter().map(|s| s.to_string()).collect(), 2, 4);
    for f in 0..4 {
        for p in 0..names.len() {
            for c in 0..2 {
                if (f + p + c) % 3 != 0 {
                    let uv =
                        Vector2::new(100.0 + f as f64 * 1.25 + p as f64, 200.5 - c as f64 * 0.125);
                    xy.set(f, p, c, Some(uv));
                }
            }
        }
    }
    xy
}

mod read_csv {
    use super::*;

    #[test]
    fn truncated_row_names_line_and_column() {
        let e = read_csv("a,b,c\n1,2,3\n4,5\n", true).unwrap_err();
        assert_eq!((e.line, e.column), (3, 3));
        assert_eq!(
            e.kind,
            FormatErrorKind::FieldCount {
                expected: 3,
                found: 2
            }
        );
        assert!(e.to_string().starts_with("line 3, column 3:"));
    }

    #[test]
    fn bad_number_names_line_and_column() {
        let e = read_csv("a,b\n1,2\n3,x4\n", true).unwrap_err();
        assert_eq!((e.line, e.column), (3, 2));
        assert!(matches!(e.kind, FormatErrorKind::NotANumber { .. }));
    }

    #[test]
    fn nan_and_empty_are_missing() {
        let (_, t) = read_csv("a,b,c\nNaN,,nan\n", true).unwrap();
        assert!(t.data.iter().all(|v| v.is_nan()));
    }

    #[test]
    fn empty_file_has_no_header() {
        assert!(matches!(
            read_csv("", true).unwrap_err().kind,
            FormatErrorKind::Missing { .. }
        ));
    }
}

mod fixed6 {
    use super::*;

    #[test]
    fn matches_printf() {
        let mut s = String::new();
        for x in [
            0.0,
            -0.0,
            1.0 / 3.0,
            268.804926,
            2.5e-7,
            -1e-9,
            1234567.0000005,
            f64::NAN,
            f64::INFINITY,
        ] {
            push_fixed6(&mut s, x);
            s.push(' ');
        }
        // As C's printf("%.6f") prints them (glibc rounds the exact binary value).
        assert_eq!(
            s,
            "0.000000 -0.000000 0.333333 268.804926 0.000000 -0.000000 1234567.000000 NaN Inf "
        );
    }
}

mod coefs {
    use super::*;

    #[test]
    fn reads_cave_bats_exactly_as_written() {
        let Some(text) = testutil::cave_bats("wand_dltCoefs_round4.csv") else {
            return;
        };
        let dlts = parse_coefs(&text).unwrap();
        assert_eq!(dlts.len(), 3);
        assert_eq!(dlts[0].l[0], -21.149);
        assert_eq!(dlts[2].l[10], 0.097728);
        assert_eq!(parse_coefs(&write_coefs(&dlts)).unwrap(), dlts);
    }

    #[test]
    fn round_trips_full_precision() {
        let dlts: Vec<_> = testutil::three_cameras().iter().map(|c| c.dlt()).collect();
        assert_eq!(parse_coefs(&write_coefs(&dlts)).unwrap(), dlts);
    }

    #[test]
    fn rejects_wrong_shapes() {
        let eight = "1,2\n".repeat(8);
        let e = parse_coefs(&eight).unwrap_err();
        assert_eq!(
            e.kind,
            FormatErrorKind::RowCount {
                expected: 11,
                found: 8
            }
        );
        let ragged = format!("1,2\n1,2\n1\n{}", "1,2\n".repeat(8));
        let e = parse_coefs(&ragged).unwrap_err();
        assert_eq!((e.line, e.column), (3, 2));
        let e = parse_coefs(&format!("{}NaN,1\n", "1,2\n".repeat(10))).unwrap_err();
        assert_eq!((e.line, e.column), (11, 1));
    }
}

mod rig {
    use super::*;

    #[test]
    fn round_trips() {
        let pts = vec![
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(150.0, -2.5, 75.125),
        ];
        assert_eq!(parse_rig(&write_rig(&pts)).unwrap(), pts);
        let clicks = vec![
            vec![Some(Vector2::new(1.5, 2.0)), None],
            vec![None, Some(Vector2::new(640.0, 0.25))],
        ];
        assert_eq!(
            parse_calibration_points(&write_calibration_points(&clicks)).unwrap(),
            clicks
        );
    }

    #[test]
    fn rejects_bad_headers() {
        assert!(matches!(
            parse_rig("X,Y\n1,2\n").unwrap_err().kind,
            FormatErrorKind::Header { .. }
        ));
        assert!(matches!(
            parse_rig("X,Y,Z\n").unwrap_err().kind,
            FormatErrorKind::Missing { .. }
        ));
        let e = parse_calibration_points("cam1_X,cam1_Y,cam3_X,cam3_Y\n1,2,3,4\n").unwrap_err();
        assert_eq!((e.line, e.column), (1, 3));
        assert!(parse_calibration_points("cam1_X\n1\n").is_err());
    }
}

mod points {
    use super::*;

    #[test]
    fn every_dialect_round_trips() {
        let xy = sample_xy(&["pt1", "pt2", "pt3"]);
        for d in [Dialect::Dltdv83, Dialect::Dltdv84, Dialect::Argus] {
            let text = write_xypts(&xy, d);
            let (back, dialect) = parse_xypts(&text).unwrap();
            assert_eq!(dialect, d, "{text}");
            assert_eq!(back.names, xy.names);
            assert_eq!(back.n_cameras, 2);
            for f in 0..4 {
                for p in 0..3 {
                    for c in 0..2 {
                        assert_eq!(back.get(f, p, c), xy.get(f, p, c));
                    }
                }
            }
        }
    }

    #[test]
    fn dltdv84_names_may_hold_underscores() {
        let xy = sample_xy(&["wing_tip", "root"]);
        let text = write_xypts(&xy, Dialect::Dltdv84);
        assert!(text.starts_with("wing_tip_cam1_U,wing_tip_cam1_V,wing_tip_cam2_U"));
        let (back, _) = parse_xypts(&text).unwrap();
        assert_eq!(back, xy);
    }

    #[test]
    fn argus_sorted_headers_come_back_in_natural_order() {
        let names: Vec<String> = (1..=11).map(|i| format!("Track {i}")).collect();
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        let xy = sample_xy(&refs);
        let text = write_xypts(&xy, Dialect::Argus);
        // Lexicographic, as Argus writes: Track 10 and 11 before Track 2.
        assert!(text.starts_with("Track 10_cam_1_x,Track 10_cam_1_y,Track 10_cam_2_x"));
        let (back, d) = parse_xypts(&text).unwrap();
        assert_eq!(d, Dialect::Argus);
        assert_eq!(back.names, names);
        assert_eq!(back, xy);
    }

    #[test]
    fn xyz_res_offsets_round_trip_in_every_dialect() {
        let names: Vec<String> = vec!["pt1".into(), "pt2".into()];
        let mut xyz = XyzPoints::new(names.clone(), 3);
        xyz.set(0, 0, Some(Vector3::new(1.5, -2.25, 3.0)));
        xyz.set(2, 1, Some(Vector3::new(-0.000001, 100.0, 7.125)));
        let mut res = Residuals {
            names: names.clone(),
            table: Table::nan(3, 2),
        };
        res.table.set(0, 0, 2.124977);
        let mut off = Offsets {
            table: Table::nan(3, 2),
        };
        off.table.data.iter_mut().for_each(|v| *v = 0.0);
        off.table.set(1, 1, -3.0);
        for d in [Dialect::Dltdv83, Dialect::Argus] {
            let (b, bd) = parse_xyzpts(&write_xyzpts(&xyz, d)).unwrap();
            assert_eq!((b.names.clone(), bd), (names.clone(), d));
            assert_eq!(b.get(0, 0), xyz.get(0, 0));
            assert_eq!(b.get(2, 1), xyz.get(2, 1));
            assert_eq!(b.get(1, 0), None);
            let (r, rd) = parse_xyzres(&write_xyzres(&res, d)).unwrap();
            assert_eq!(rd, d);
            assert_eq!(r.table.get(0, 0), 2.124977);
            assert!(r.table.get(1, 1).is_nan());
            let (o, od) = parse_offsets(&write_offsets(&off, d)).unwrap();
            assert_eq!((o, od), (off.clone(), d));
        }
    }

    #[test]
    fn rejects_bad_headers() {
        let e = parse_xypts("pt1_cam1_X,pt1_cam1_Y,pt1_cam2_X,pt1_cam2_Q\n1,2,3,4\n").unwrap_err();
        assert_eq!((e.line, e.column), (1, 4));
        let e = parse_xypts("pt1_cam1_X,pt1_cam1_Y,pt1_cam1_X,pt1_cam1_Y\n1,2,3,4\n").unwrap_err();
        assert_eq!((e.line, e.column), (1, 3));
        // Camera 2 of pt2 missing.
        let e = parse_xypts(
            "pt1_cam1_X,pt1_cam1_Y,pt1_cam2_X,pt1_cam2_Y,pt2_cam1_X,pt2_cam1_Y\n1,2,3,4,5,6\n",
        )
        .unwrap_err();
        assert!(matches!(e.kind, FormatErrorKind::Header { .. }), "{e}");
        assert!(parse_xyzpts("pt1_X,pt1_Y,pt1_W\n1,2,3\n").is_err());
        assert!(parse_offsets("cam1_offset,camX_offset\n0,0\n").is_err());
    }

    #[test]
    fn sparse_round_trips_and_reads_argus() {
        let xy = sample_xy(&["pt1", "pt2"]);
        let text = write_sparse(&xy.table);
        assert!(text.starts_with(&format!("{SPARSE_TITLE}\n4\t8\t")));
        let t = parse_sparse(&text).unwrap();
        assert_eq!(t.rows, 4);
        for (a, b) in t.data.iter().zip(&xy.table.data) {
            assert!(a == b || (a.is_nan() && b.is_nan()));
        }
        let argus = "Row\tColumn\tEntry\n2.0\t3.0\t2.0\n1\t1\t268.804926\n2\t3\t94.5\n";
        let t = parse_sparse(argus).unwrap();
        assert_eq!((t.rows, t.cols), (2, 3));
        assert_eq!(t.get(0, 0), 268.804926);
        assert_eq!(t.get(1, 2), 94.5);
        assert!(t.get(0, 1).is_nan());
    }

    #[test]
    fn sparse_rejects_bad_input() {
        assert!(parse_sparse("").is_err());
        assert!(parse_sparse("title\n").is_err());
        let e = parse_sparse("title\n2\t2\t1\n1\t3\t1.0\n").unwrap_err();
        assert_eq!((e.line, e.column), (3, 2));
        let e = parse_sparse("title\n2\t2\t2\n1\t1\t1.0\n").unwrap_err();
        assert!(matches!(
            e.kind,
            FormatErrorKind::RowCount {
                expected: 2,
                found: 1
            }
        ));
        let e = parse_sparse("title\n2\t2\t1\n1\t1\n").unwrap_err();
        assert_eq!((e.line, e.column), (3, 3));
    }

    /// A size line asking for more than MAX_TABLE_CELLS (or an overflowing product) is
    /// refused before anything is allocated.
    #[test]
    fn sparse_refuses_tables_too_large_to_allocate() {
        for size in ["999999999999\t999999999999\t1", "4000000\t384\t1"] {
            let e = parse_sparse(&format!("title\n{size}\n1\t1\t1.0\n")).unwrap_err();
            assert_eq!(e.line, 2, "{size}");
            assert!(matches!(e.kind, FormatErrorKind::TooLarge { .. }), "{e}");
        }
    }

    /// Blocks written one after another, the first with the header, make the whole file.
    #[test]
    fn xypts_written_in_blocks_equals_the_whole() {
        let xy = sample_xy(&["pt1", "pt2"]);
        for d in [Dialect::Dltdv83, Dialect::Dltdv84, Dialect::Argus] {
            let mut blocks = String::new();
            for f in 0..xy.frames() {
                let mut one = XyPoints::new(xy.names.clone(), xy.n_cameras, 1);
                for p in 0..2 {
                    for c in 0..xy.n_cameras {
                        one.set(0, p, c, xy.get(f, p, c));
                    }
                }
                blocks.push_str(&write_xypts_block(&one, d, f == 0));
            }
            assert_eq!(blocks, write_xypts(&xy, d), "{d:?}");
        }
    }

    /// The header of `xypts_columns` and one `push_flat_row` per frame make the whole file;
    /// the sparse head and one entry per value, column-major, make `write_sparse`'s file.
    #[test]
    fn rows_and_entries_written_one_by_one_equal_the_whole() {
        let xy = sample_xy(&["pt1", "pt2"]);
        for d in [Dialect::Dltdv83, Dialect::Dltdv84] {
            let mut text = xypts_columns(&xy.names, xy.n_cameras, d).join(",");
            text.push('\n');
            for f in 0..xy.frames() {
                let row: Vec<f64> = (0..xy.table.cols).map(|c| xy.table.get(f, c)).collect();
                push_flat_row(&mut text, &row);
            }
            assert_eq!(text, write_xypts(&xy, d), "{d:?}");
        }
        let t = &xy.table;
        let mut values = Vec::new();
        for c in 0..t.cols {
            for r in 0..t.rows {
                if !t.get(r, c).is_nan() {
                    values.push((r, c, t.get(r, c)));
                }
            }
        }
        let mut text = sparse_head(t.rows, t.cols, values.len());
        for (r, c, v) in values {
            push_sparse_entry(&mut text, r, c, v);
        }
        assert_eq!(text, write_sparse(t));
    }

    /// The DLTdv7 export of the cave-bats recording reads and writes back byte for byte.
    #[test]
    fn cave_bats_files_round_trip_byte_for_byte() {
        let p = CAVE_BATS_PREFIX;
        let Some(xy_text) = testutil::cave_bats(&format!("{p}xypts.csv")) else {
            return;
        };
        let (xy, d) = parse_xypts(&xy_text).unwrap();
        assert_eq!(d, Dialect::Dltdv83);
        assert_eq!((xy.names.len(), xy.n_cameras, xy.frames()), (15, 3, 376));
        assert_eq!(write_xypts(&xy, d), xy_text);
        let Some(t) = testutil::cave_bats(&format!("{p}xyzpts.csv")) else {
            return;
        };
        let (xyz, d) = parse_xyzpts(&t).unwrap();
        assert_eq!(write_xyzpts(&xyz, d), t);
        let Some(t) = testutil::cave_bats(&format!("{p}xyzres.csv")) else {
            return;
        };
        let (res, d) = parse_xyzres(&t).unwrap();
        assert_eq!(write_xyzres(&res, d), t);
        let Some(t) = testutil::cave_bats(&format!("{p}offsets.csv")) else {
            return;
        };
        let (off, d) = parse_offsets(&t).unwrap();
        assert_eq!(write_offsets(&off, d), t);
        // And through the sparse TSV.
        let back = parse_sparse(&write_sparse(&xy.table)).unwrap();
        assert_eq!(
            write_csv(&[], &back, push_fixed6),
            write_csv(&[], &xy.table, push_fixed6)
        );
    }

    #[test]
    fn cave_bats_truncated_row_is_refused() {
        let Some(text) = testutil::cave_bats(&format!("{CAVE_BATS_PREFIX}xypts.csv")) else {
            return;
        };
        let mut lines: Vec<&str> = text.lines().collect();
        let cut = &lines[5][..40];
        lines[5] = cut;
        let e = parse_xypts(&lines.join("\n")).unwrap_err();
        assert_eq!(e.line, 6);
        assert!(
            matches!(e.kind, FormatErrorKind::FieldCount { expected: 90, .. }),
            "{e}"
        );
    }
}
