//! Tests of the exporters at their boundary: each writer's output is parsed back (by the
//! subdiv OBJ parser, the csv crate, small PLY/VTK readers here and the `gltf` crate) and
//! compared with the reconstruction it came from.

use approx::assert_relative_eq;

use super::*;
use crate::subdiv::{Level, Refiner, Tags, Tessellator};

/// A 4 × 3 control grid, 30 mm span and 10 mm chord, in the wing plane (x span, y chord).
fn cage() -> (Vec<[f64; 3]>, Vec<[usize; 4]>) {
    let (nx, ny) = (4, 3);
    let mut points = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            points.push([10.0 * i as f64, 5.0 * j as f64, 0.0]);
        }
    }
    let mut faces = Vec::new();
    for j in 0..ny - 1 {
        for i in 0..nx - 1 {
            let v = j * nx + i;
            faces.push([v, v + 1, v + nx + 1, v + nx]);
        }
    }
    (points, faces)
}

/// Two wings over 4 frames (trial frames 100–103 at 1000 Hz, +Z up), tessellated at level 2;
/// the hind wing bends more each frame and is not fitted in frame index 1.
fn fixture() -> Reconstruction {
    let (cage, faces) = cage();
    let refiner = Refiner::new(Level::new(cage.len(), &faces, &Tags::default()).unwrap(), 2);
    let tess = Tessellator::new(&refiner, 2).unwrap();
    let quads = tess.evaluate(&cage).quads;
    let track = |name: &str, dy: f64, bend: f64, gap: Option<usize>| WingTrack {
        name: name.into(),
        faces: Faces::Quads(quads.clone()),
        frames: (0..4)
            .map(|f| {
                (Some(f) != gap).then(|| {
                    let control: Vec<[f64; 3]> = cage
                        .iter()
                        .map(|&[x, y, _]| {
                            let s = x / 30.0;
                            [x + 1.5, y + dy, bend * (f as f64 + 1.0) * s * s - 0.25 * y]
                        })
                        .collect();
                    WingFrame::from_tessellation(&tess.evaluate(&control), control)
                })
            })
            .collect(),
    };
    Reconstruction {
        frame_rate_hz: 1000.0,
        first_frame: 100,
        up: UpAxis::PlusZ,
        wings: vec![
            track("forewing-left", 0.0, 0.5, None),
            track("hindwing-left", 20.0, 1.25, Some(1)),
        ],
    }
}

fn frame(rec: &Reconstruction, wing: usize, i: usize) -> &WingFrame {
    rec.wings[wing].frames[i].as_ref().unwrap()
}

mod validate {
    use super::*;

    #[test]
    fn fixture_is_valid() {
        let rec = fixture();
        rec.validate().unwrap();
        // Level 2 of a 3 × 2-quad cage: 12 × 8 quads on a 13 × 9 vertex grid.
        assert_eq!(rec.wings[0].faces.len(), 96);
        assert_eq!(rec.wings[0].vertex_count(), 117);
        assert_eq!(rec.wings[0].faces.triangles().len(), 192);
    }

    #[test]
    fn errors_name_the_offender() {
        let mut rec = fixture();
        rec.wings[1].frames.pop();
        assert!(matches!(
            rec.validate(),
            Err(ExportError::FrameCount {
                expected: 4,
                found: 3,
                ..
            })
        ));

        let mut rec = fixture();
        rec.wings[1].name = rec.wings[0].name.clone();
        assert!(matches!(
            rec.validate(),
            Err(ExportError::DuplicateName { .. })
        ));

        let mut rec = fixture();
        rec.wings[0].frames[2].as_mut().unwrap().normals.pop();
        let e = rec.validate().unwrap_err();
        assert!(matches!(
            e,
            ExportError::VertexCount {
                frame: 2,
                what: "normals",
                expected: 117,
                found: 116,
                ..
            }
        ));

        let mut rec = fixture();
        rec.wings[0].faces = Faces::Triangles(vec![[0, 1, 117]]);
        assert!(matches!(
            rec.validate(),
            Err(ExportError::FaceIndex {
                index: 117,
                count: 117,
                ..
            })
        ));

        let mut rec = fixture();
        rec.wings[1].frames[3].as_mut().unwrap().control[4][1] = f64::NAN;
        assert!(matches!(
            rec.validate(),
            Err(ExportError::NonFinite {
                frame: 3,
                what: "control points",
                index: 4,
                ..
            })
        ));

        let mut rec = fixture();
        rec.frame_rate_hz = 0.0;
        assert!(matches!(rec.validate(), Err(ExportError::FrameRate { .. })));

        assert!(matches!(
            obj_frame(&fixture(), 4),
            Err(ExportError::FrameOutOfRange { frame: 4, count: 4 })
        ));
    }
}

mod up_axis {
    use super::*;

    /// Every conversion is a proper rotation taking the trial's up axis to glTF's +Y.
    #[test]
    fn rotations_take_up_to_plus_y() {
        let cases = [
            (UpAxis::PlusX, [1.0, 0.0, 0.0]),
            (UpAxis::MinusX, [-1.0, 0.0, 0.0]),
            (UpAxis::PlusY, [0.0, 1.0, 0.0]),
            (UpAxis::MinusY, [0.0, -1.0, 0.0]),
            (UpAxis::PlusZ, [0.0, 0.0, 1.0]),
            (UpAxis::MinusZ, [0.0, 0.0, -1.0]),
        ];
        for (axis, up) in cases {
            let r = nalgebra::Matrix3::from_row_slice(&axis.to_gltf().concat());
            assert_relative_eq!(r * r.transpose(), nalgebra::Matrix3::identity());
            assert_relative_eq!(r.determinant(), 1.0);
            let y = r * nalgebra::Vector3::from(up);
            assert_relative_eq!(y, nalgebra::Vector3::y(), epsilon = 0.0);
        }
    }
}

mod obj {
    use super::*;
    use crate::subdiv::parse_obj;

    #[test]
    fn round_trips_through_the_obj_parser() {
        let rec = fixture();
        let text = obj_frame(&rec, 2).unwrap();
        let mesh = parse_obj(&text).unwrap();
        let (a, b) = (frame(&rec, 0, 2), frame(&rec, 1, 2));
        assert_eq!(mesh.positions.len(), 2 * 117);
        // Exact: shortest round-trip text.
        assert_eq!(mesh.positions[..117], a.positions[..]);
        assert_eq!(mesh.positions[117 + 40], b.positions[40]);
        assert_eq!(mesh.faces.len(), 2 * 96);
        let Faces::Quads(q) = &rec.wings[1].faces else {
            unreachable!()
        };
        assert_eq!(mesh.faces[96 + 7], q[7].map(|v| v + 117).to_vec());
        assert_eq!(
            text.lines().filter(|l| l.starts_with("vn ")).count(),
            2 * 117
        );
        assert!(text.contains("\no hindwing-left\ng hindwing-left\n"));
        let [a0, a1, a2, a3] = q[0].map(|v| v + 1);
        assert!(text.contains(&format!(
            "\nf {a0}//{a0} {a1}//{a1} {a2}//{a2} {a3}//{a3}\n"
        )));
    }

    /// A wing not fitted in the frame is left out, so the next wing's indices start at 1.
    #[test]
    fn unfitted_wing_is_left_out() {
        let rec = fixture();
        let text = obj_frame(&rec, 1).unwrap();
        assert!(text.contains("# wing hindwing-left not fitted in this frame"));
        assert!(!text.contains("o hindwing-left"));
        assert!(text.contains("# trial frame 101 (t = 0.001 s)"));
        assert_eq!(parse_obj(&text).unwrap().positions.len(), 117);
    }
}

mod control {
    use super::*;

    #[test]
    fn header_rows_and_a_known_value() {
        let rec = fixture();
        let text = control_points_csv(&rec).unwrap();
        let mut r = csv::Reader::from_reader(text.as_bytes());
        assert_eq!(
            r.headers().unwrap(),
            vec!["wing", "frame", "vertex", "x_mm", "y_mm", "z_mm"]
        );
        let rows: Vec<csv::StringRecord> = r.records().map(Result::unwrap).collect();
        // 12 control vertices × (4 + 3 fitted frames).
        assert_eq!(rows.len(), 12 * 7);
        let row = rows
            .iter()
            .find(|r| &r[0] == "hindwing-left" && &r[1] == "102" && &r[2] == "5")
            .unwrap();
        let p = frame(&rec, 1, 2).control[5];
        for k in 0..3 {
            assert_eq!(row[3 + k].parse::<f64>().unwrap(), p[k]);
        }
        assert!(
            !rows
                .iter()
                .any(|r| &r[0] == "hindwing-left" && &r[1] == "101")
        );
        // Sorted by wing, frame, vertex.
        assert_eq!(
            rows[12].iter().take(3).collect::<Vec<_>>(),
            ["forewing-left", "101", "0"]
        );
    }

    #[test]
    fn names_are_quoted() {
        let mut rec = fixture();
        rec.wings[0].name = "fore, left".into();
        let text = control_points_csv(&rec).unwrap();
        assert!(text.contains("\n\"fore, left\",100,0,"));
        let mut r = csv::Reader::from_reader(text.as_bytes());
        assert_eq!(&r.records().next().unwrap().unwrap()[0], "fore, left");
    }
}

/// A minimal ASCII PLY reader for the tests: element counts, vertex rows and face rows.
fn read_ply(text: &str) -> (Vec<Vec<f64>>, Vec<Vec<usize>>) {
    let (header, body) = text.split_once("end_header\n").unwrap();
    let count = |name: &str| -> usize {
        header
            .lines()
            .find_map(|l| l.strip_prefix(&format!("element {name} ")))
            .unwrap()
            .parse()
            .unwrap()
    };
    let (nv, nf) = (count("vertex"), count("face"));
    let lines: Vec<&str> = body.lines().collect();
    assert_eq!(lines.len(), nv + nf);
    let vertices = lines[..nv]
        .iter()
        .map(|l| l.split(' ').map(|w| w.parse().unwrap()).collect())
        .collect();
    let faces = lines[nv..]
        .iter()
        .map(|l| l.split(' ').map(|w| w.parse().unwrap()).collect())
        .collect();
    (vertices, faces)
}

mod ply {
    use super::*;

    #[test]
    fn round_trip() {
        let rec = fixture();
        let text = ply_frame(&rec, 3).unwrap();
        assert!(text.starts_with("ply\nformat ascii 1.0\n"));
        assert!(text.contains("comment wing 1 hindwing-left\n"));
        let (v, f) = read_ply(&text);
        assert_eq!((v.len(), f.len()), (234, 192));
        let b = frame(&rec, 1, 3);
        assert_eq!(v[117 + 60][..3], b.positions[60]);
        assert_eq!(v[117 + 60][3..], b.normals[60]);
        let Faces::Quads(q) = &rec.wings[1].faces else {
            unreachable!()
        };
        // count, 4 indices, wing index.
        let mut expected = vec![4];
        expected.extend(q[11].map(|i| i + 117));
        expected.push(1);
        assert_eq!(f[96 + 11], expected);
    }

    /// The wing index is the index into the reconstruction's wings, not the written order.
    #[test]
    fn wing_index_is_stable() {
        let mut rec = fixture();
        rec.wings.swap(0, 1);
        let (v, f) = read_ply(&ply_frame(&rec, 1).unwrap());
        assert_eq!(v.len(), 117);
        assert!(f.iter().all(|f| f[5] == 1));
    }
}

mod vtk {
    use super::*;

    #[test]
    fn sections_and_a_known_vertex() {
        let rec = fixture();
        let text = vtk_frame(&rec, 0).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "# vtk DataFile Version 3.0");
        assert_eq!(
            lines[1],
            "nodus-recon trial frame 100, units mm; wing: 0=forewing-left 1=hindwing-left"
        );
        assert_eq!(lines[2..4], ["ASCII", "DATASET POLYDATA"]);
        assert_eq!(lines[4], "POINTS 234 double");
        let p: Vec<f64> = lines[5 + 117 + 9]
            .split(' ')
            .map(|w| w.parse().unwrap())
            .collect();
        assert_eq!(p, frame(&rec, 1, 0).positions[9]);
        let polys = 5 + 234;
        assert_eq!(lines[polys], format!("POLYGONS 192 {}", 192 * 5));
        let Faces::Quads(q) = &rec.wings[0].faces else {
            unreachable!()
        };
        let [a0, a1, a2, a3] = q[0];
        assert_eq!(lines[polys + 1], format!("4 {a0} {a1} {a2} {a3}"));
        let cells = polys + 1 + 192;
        assert_eq!(
            lines[cells..cells + 3],
            [
                "CELL_DATA 192",
                "SCALARS wing int 1",
                "LOOKUP_TABLE default"
            ]
        );
        assert_eq!(lines[cells + 3 + 100], "1");
        let points = cells + 3 + 192;
        assert_eq!(
            lines[points..points + 2],
            ["POINT_DATA 234", "NORMALS normals double"]
        );
        assert_eq!(lines.len(), points + 2 + 234);
        let n: Vec<f64> = lines[points + 2 + 5]
            .split(' ')
            .map(|w| w.parse().unwrap())
            .collect();
        assert_eq!(n, frame(&rec, 0, 0).normals[5]);
    }
}

mod glb {
    use super::*;
    use serde_json::Value;

    /// The GLB container, checked by hand against glTF 2.0 §4.4: returns (JSON, BIN).
    fn chunks(bytes: &[u8]) -> (Value, &[u8]) {
        let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().unwrap()) as usize;
        assert_eq!(&bytes[..4], b"glTF");
        assert_eq!(u32_at(4), 2);
        assert_eq!(u32_at(8), bytes.len());
        let json_len = u32_at(12);
        assert_eq!(&bytes[16..20], b"JSON");
        assert_eq!(json_len % 4, 0);
        let json = &bytes[20..20 + json_len];
        let bin_at = 20 + json_len;
        let bin_len = u32_at(bin_at);
        assert_eq!(&bytes[bin_at + 4..bin_at + 8], b"BIN\0");
        assert_eq!(bin_len % 4, 0);
        assert_eq!(bin_at + 8 + bin_len, bytes.len());
        let json: Value = serde_json::from_slice(json).unwrap();
        (json, &bytes[bin_at + 8..])
    }

    fn components(t: &str) -> usize {
        match t {
            "SCALAR" => 1,
            "VEC3" => 3,
            other => panic!("unexpected accessor type {other}"),
        }
    }

    /// Buffer views inside the buffer and 4-byte aligned; accessors inside their views;
    /// `min`/`max` equal to the stored f32 data where present.
    #[test]
    fn structure_by_hand() {
        let rec = fixture();
        let bytes = glb(&rec, &GlbOptions::default()).unwrap();
        let (json, bin) = chunks(&bytes);
        assert_eq!(json["asset"]["version"], "2.0");
        let byte_length = json["buffers"][0]["byteLength"].as_u64().unwrap() as usize;
        assert!(byte_length <= bin.len() && bin.len() - byte_length < 4);
        let views = json["bufferViews"].as_array().unwrap();
        for v in views {
            let (o, l) = (
                v["byteOffset"].as_u64().unwrap(),
                v["byteLength"].as_u64().unwrap(),
            );
            assert_eq!(o % 4, 0);
            assert!(o + l <= byte_length as u64);
        }
        for a in json["accessors"].as_array().unwrap() {
            let view = &views[a["bufferView"].as_u64().unwrap() as usize];
            let n = components(a["type"].as_str().unwrap());
            let count = a["count"].as_u64().unwrap() as usize;
            assert!(count > 0);
            assert_eq!(view["byteLength"].as_u64().unwrap() as usize, count * n * 4);
            if let Some(min) = a.get("min") {
                assert_eq!(a["componentType"], 5126);
                let o = view["byteOffset"].as_u64().unwrap() as usize;
                let data: Vec<f32> = bin[o..o + count * n * 4]
                    .chunks(4)
                    .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
                    .collect();
                for k in 0..n {
                    let column = data.iter().skip(k).step_by(n).copied();
                    let lo = column.clone().fold(f32::INFINITY, f32::min);
                    let hi = column.fold(f32::NEG_INFINITY, f32::max);
                    assert_eq!(min[k].as_f64().unwrap(), f64::from(lo));
                    assert_eq!(a["max"][k].as_f64().unwrap(), f64::from(hi));
                }
            }
        }
        // Every POSITION (base and morph targets) has bounds, as §3.6.2.5 requires.
        for mesh in json["meshes"].as_array().unwrap() {
            let p = &mesh["primitives"][0];
            let mut positions = vec![&p["attributes"]["POSITION"]];
            positions.extend(
                p["targets"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|t| &t["POSITION"]),
            );
            for i in positions {
                assert!(
                    json["accessors"][i.as_u64().unwrap() as usize]
                        .get("min")
                        .is_some()
                );
            }
        }
        assert_eq!(json["meshes"][1]["extras"]["targetNames"][1], "frame 102");
        assert_eq!(json["materials"][0]["doubleSided"], true);
    }

    /// Read back with the `gltf` crate (which validates the document): per wing, base plus
    /// target j is frame j in metres with +Z → +Y, and the weights are one-hot STEP keys.
    #[test]
    fn read_back_with_gltf_crate() {
        let rec = fixture();
        let bytes = glb(&rec, &GlbOptions::default()).unwrap();
        let file = gltf::Gltf::from_slice(&bytes).unwrap();
        let blob = file.blob.as_deref().unwrap();
        let buffers = |b: gltf::Buffer<'_>| (b.index() == 0).then_some(blob);
        let doc = &file.document;
        assert_eq!(doc.meshes().count(), 2);
        assert_eq!(doc.nodes().count(), 2);
        let fitted = [vec![0, 1, 2, 3], vec![0, 2, 3]];
        for (w, mesh) in doc.meshes().enumerate() {
            assert_eq!(mesh.name(), Some(rec.wings[w].name.as_str()));
            let prim = mesh.primitives().next().unwrap();
            assert_eq!(prim.mode(), gltf::mesh::Mode::Triangles);
            assert!(prim.material().double_sided());
            let reader = prim.reader(buffers);
            let base: Vec<[f32; 3]> = reader.read_positions().unwrap().collect();
            let base_n: Vec<[f32; 3]> = reader.read_normals().unwrap().collect();
            assert_eq!(base.len(), 117);
            let indices: Vec<u32> = reader.read_indices().unwrap().into_u32().collect();
            assert_eq!(indices.len(), 192 * 3);
            let Faces::Quads(q) = &rec.wings[w].faces else {
                unreachable!()
            };
            assert_eq!(
                indices[6..12],
                [q[1][0], q[1][1], q[1][2], q[1][0], q[1][2], q[1][3]].map(|i| i as u32)
            );
            let targets: Vec<_> = reader.read_morph_targets().collect();
            assert_eq!(targets.len(), fitted[w].len());
            for (j, (dp, dn, _)) in targets.into_iter().enumerate() {
                let f = frame(&rec, w, fitted[w][j]);
                let dp: Vec<[f32; 3]> = dp.unwrap().collect();
                let dn: Vec<[f32; 3]> = dn.unwrap().collect();
                for i in [0, 58, 116] {
                    let [x, y, z] = f.positions[i];
                    let expected = [x * 1e-3, z * 1e-3, -y * 1e-3];
                    for k in 0..3 {
                        let got = f64::from(base[i][k]) + f64::from(dp[i][k]);
                        assert_relative_eq!(got, expected[k], epsilon = 1e-8);
                    }
                    let [nx, ny, nz] = f.normals[i];
                    let n = [nx, nz, -ny];
                    for k in 0..3 {
                        let got = f64::from(base_n[i][k]) + f64::from(dn[i][k]);
                        assert_relative_eq!(got, n[k], epsilon = 1e-6);
                    }
                }
            }
        }

        let anim = doc.animations().next().unwrap();
        assert_eq!(anim.name(), Some("trial"));
        // Fore wing: weights only; hind wing: weights and scale (it has a gap).
        let channels: Vec<_> = anim.channels().collect();
        assert_eq!(channels.len(), 3);
        for ch in &channels {
            assert_eq!(
                ch.sampler().interpolation(),
                gltf::animation::Interpolation::Step
            );
            let times: Vec<f32> = ch.reader(buffers).read_inputs().unwrap().collect();
            assert_eq!(times, [0.0, 0.001, 0.002, 0.003]);
        }
        let weights = |ch: &gltf::animation::Channel<'_>| -> Vec<f32> {
            match ch.reader(buffers).read_outputs().unwrap() {
                gltf::animation::util::ReadOutputs::MorphTargetWeights(w) => w.into_f32().collect(),
                _ => panic!("expected weights"),
            }
        };
        assert_eq!(channels[1].target().node().index(), 1);
        #[rustfmt::skip]
        assert_eq!(weights(&channels[1]), [
            1.0, 0.0, 0.0,
            0.0, 0.0, 0.0,
            0.0, 1.0, 0.0,
            0.0, 0.0, 1.0,
        ]);
        assert_eq!(weights(&channels[0]).iter().sum::<f32>(), 4.0);
        match channels[2].reader(buffers).read_outputs().unwrap() {
            gltf::animation::util::ReadOutputs::Scales(s) => {
                let s: Vec<[f32; 3]> = s.collect();
                assert_eq!(s, [[1.0; 3], [0.0; 3], [1.0; 3], [1.0; 3]]);
            }
            _ => panic!("expected scales"),
        }
    }

    /// A range restarts the clock at its first frame and keeps the trial's numbering.
    #[test]
    fn frame_range() {
        let rec = fixture();
        let options = GlbOptions { frames: Some(1..3) };
        let bytes = glb(&rec, &options).unwrap();
        let (json, _) = chunks(&bytes);
        assert_eq!(json["asset"]["extras"]["first_trial_frame"], 101);
        assert_eq!(
            json["meshes"][1]["extras"]["targetNames"],
            serde_json::json!(["frame 102"])
        );
        let file = gltf::Gltf::from_slice(&bytes).unwrap();
        let input = file
            .document
            .animations()
            .next()
            .unwrap()
            .samplers()
            .next()
            .unwrap()
            .input();
        assert_eq!(input.count(), 2);
        assert_eq!(
            input.max().unwrap(),
            serde_json::json!([f64::from(0.001f32)])
        );

        for bad in [3..3, 2..5] {
            assert!(matches!(
                glb(&rec, &GlbOptions { frames: Some(bad) }),
                Err(ExportError::FrameRange { count: 4, .. })
            ));
        }
    }

    /// A zero (undefined) limit normal becomes the adjacent triangles' normal; the fixture
    /// is a flat-chord wing bent along the span, so compare with the limit normal itself.
    #[test]
    fn zero_normal_is_replaced() {
        let mut rec = fixture();
        let f = rec.wings[0].frames[0].as_mut().unwrap();
        let n = std::mem::replace(&mut f.normals[0], [0.0; 3]);
        let bytes = glb(&rec, &GlbOptions::default()).unwrap();
        let file = gltf::Gltf::from_slice(&bytes).unwrap();
        let blob = file.blob.as_deref().unwrap();
        let mesh = file.document.meshes().next().unwrap();
        let prim = mesh.primitives().next().unwrap();
        let reader = prim.reader(|_| Some(blob));
        let got = reader.read_normals().unwrap().next().unwrap();
        let len = got
            .iter()
            .map(|c| f64::from(*c).powi(2))
            .sum::<f64>()
            .sqrt();
        assert_relative_eq!(len, 1.0, epsilon = 1e-6);
        // Within a few degrees of the true limit normal at the root corner.
        let dot = f64::from(got[0]) * n[0] + f64::from(got[1]) * n[2] - f64::from(got[2]) * n[1];
        assert!(dot > 0.99, "dot = {dot}");
    }

    /// With no fitted wing the file is still a valid, empty glTF.
    #[test]
    fn nothing_fitted() {
        let mut rec = fixture();
        for wing in &mut rec.wings {
            wing.frames.iter_mut().for_each(|f| *f = None);
        }
        let bytes = glb(&rec, &GlbOptions::default()).unwrap();
        let file = gltf::Gltf::from_slice(&bytes).unwrap();
        assert_eq!(file.document.meshes().count(), 0);
        assert!(file.blob.is_none());
    }
}

/// Same input, same bytes, for every writer.
#[test]
fn deterministic() {
    let (a, b) = (fixture(), fixture());
    assert_eq!(
        glb(&a, &GlbOptions::default()),
        glb(&b, &GlbOptions::default())
    );
    assert_eq!(control_points_csv(&a), control_points_csv(&b));
    for f in 0..4 {
        assert_eq!(obj_frame(&a, f), obj_frame(&b, f));
        assert_eq!(ply_frame(&a, f), ply_frame(&b, f));
        assert_eq!(vtk_frame(&a, f), vtk_frame(&b, f));
    }
}

/// A per-wing series: the index lists exactly the frames the wing is fitted in, named by
/// trial frame number, at t = i / rate; the one-wing view keeps everything but the other
/// wings, so its OBJ equals the wing's group in the full OBJ.
#[test]
fn a_wing_series_names_its_fitted_frames_with_their_times() {
    let rec = fixture();
    let hind = rec.only_wing("hindwing-left").unwrap();
    assert!(rec.only_wing("nope").is_none());
    assert_eq!(hind.wings.len(), 1);
    assert_eq!((hind.first_frame, hind.frame_rate_hz), (100, 1000.0));
    // Not fitted at frame index 1 (fixture).
    assert_eq!(hind.fitted_frames(), vec![0, 2, 3]);
    assert_eq!(rec.fitted_frames(), vec![0, 1, 2, 3]);
    assert_eq!(frame_file_name("hw", 102, "vtk"), "hw_000102.vtk");
    let text = series_json(&hind, "hw", "vtk", &hind.fitted_frames()).unwrap();
    let doc: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(doc["file-series-version"], "1.0");
    let files = doc["files"].as_array().unwrap();
    let names: Vec<&str> = files.iter().map(|f| f["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["hw_000100.vtk", "hw_000102.vtk", "hw_000103.vtk"]);
    let times: Vec<f64> = files.iter().map(|f| f["time"].as_f64().unwrap()).collect();
    assert_eq!(times, [0.0, 0.002, 0.003]);
    assert_eq!(
        series_json(&hind, "hw", "vtk", &[4]),
        Err(ExportError::FrameOutOfRange { frame: 4, count: 4 })
    );
    // The one-wing OBJ is the hind wing's group of the full OBJ, renumbered from 1.
    let one = obj_frame(&hind, 2).unwrap();
    let full = obj_frame(&rec, 2).unwrap();
    let vertex_lines = |t: &str| t.lines().filter(|l| l.starts_with("v ")).count();
    let hind_vertices = hind.wings[0].vertex_count();
    assert_eq!(vertex_lines(&one), hind_vertices);
    assert_eq!(
        vertex_lines(&full),
        hind_vertices + rec.wings[0].vertex_count()
    );
    let group = full.split("o hindwing-left\n").nth(1).unwrap();
    let one_group = one.split("o hindwing-left\n").nth(1).unwrap();
    let vs = |t: &str| {
        t.lines()
            .filter(|l| l.starts_with("v "))
            .map(String::from)
            .collect::<Vec<_>>()
    };
    assert_eq!(vs(group), vs(one_group));
}
