//! Calibrations, triangulation, epipolar lines and DLTdv point files through the API, against
//! synthetic cameras with known truth and DLTdv7's own output on a real recording.

use std::path::PathBuf;

use nalgebra::{Matrix3, Rotation3, Vector3};
use nodus_recon::camera::Dlt;
use reqwest::Method;
use serde_json::{Value, json};

use crate::support::{TestApp, json, problem};

/// Three cameras 1.5 m from the origin along +X, +Y and +Z, looking at it, with a principal
/// distance of 7700 px and the principal point at the centre of a 1024 × 1024 image.
fn cameras() -> Vec<Dlt> {
    let k = Matrix3::new(7700.0, 0.0, 512.0, 0.0, 7700.0, 512.0, 0.0, 0.0, 1.0);
    let look = |eye: Vector3<f64>, up: Vector3<f64>| {
        // Rows: camera x, y (down in the image) and viewing axis, in world coordinates.
        let z = (-eye).normalize();
        let x = up.cross(&z).normalize();
        let y = z.cross(&x);
        let r = Rotation3::from_matrix_unchecked(Matrix3::from_rows(&[
            x.transpose(),
            y.transpose(),
            z.transpose(),
        ]));
        Dlt::from_pinhole(&k, r.matrix(), &eye)
    };
    vec![
        look(Vector3::new(1500.0, 0.0, 0.0), Vector3::z()),
        look(Vector3::new(0.0, 1500.0, 0.0), Vector3::z()),
        look(Vector3::new(0.0, 0.0, 1500.0), Vector3::y()),
    ]
}

/// 27 rig points on a 3 × 3 × 3 grid filling a 150 mm cube, jittered so no four are coplanar
/// by accident of the grid alone.
fn rig() -> Vec<Vector3<f64>> {
    let mut pts = Vec::new();
    for i in 0..3 {
        for j in 0..3 {
            for k in 0..3 {
                let jitter = ((i * 9 + j * 3 + k) as f64 * 0.37).sin() * 4.0;
                pts.push(Vector3::new(
                    -75.0 + 75.0 * i as f64 + jitter,
                    -75.0 + 75.0 * j as f64 - jitter,
                    -75.0 + 75.0 * k as f64 + 0.5 * jitter,
                ));
            }
        }
    }
    pts
}

/// A trial in the given convention with three 1024 × 1024 cameras; returns (trial, camera ids).
async fn trial_with_cameras(app: &TestApp, convention: &str) -> (i64, Vec<i64>) {
    let (study_id, _) = app.study_and_trial().await;
    let res = app
        .admin(Method::POST, "/api/v1/trials")
        .json(
            &json!({"study_id": study_id, "name": format!("rig {convention}"),
                      "frame_rate_hz": 1000, "image_convention": convention}),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);
    let trial_id = json(res).await["id"].as_i64().unwrap();
    let mut ids = Vec::new();
    for n in 1..=3 {
        let res = app
            .admin(Method::POST, &format!("/api/v1/trials/{trial_id}/cameras"))
            .json(&json!({"name": format!("cam{n}"), "width_px": 1024, "height_px": 1024}))
            .send()
            .await
            .unwrap();
        ids.push(json(res).await["id"].as_i64().unwrap());
    }
    (trial_id, ids)
}

fn rig_body(ids: &[i64], noise_free: bool) -> Value {
    let cams = cameras();
    let views: Vec<Value> = ids
        .iter()
        .zip(&cams)
        .map(|(id, dlt)| {
            let pts: Vec<Value> = rig()
                .iter()
                .enumerate()
                .map(|(i, x)| {
                    let uv = dlt.project(x).unwrap();
                    // A deterministic ±0.3 px pattern when noisy.
                    let e = if noise_free {
                        0.0
                    } else {
                        0.3 * ((i as f64) * 1.7).sin()
                    };
                    json!([uv.x + e, uv.y - e])
                })
                .collect();
            json!({"camera_id": id, "points_px": pts})
        })
        .collect();
    let points_mm: Vec<[f64; 3]> = rig().iter().map(|p| [p.x, p.y, p.z]).collect();
    json!({"points_mm": points_mm, "views": views})
}

/// A rig calibration recovers the cameras: noise-free clicks reproject to < 1e-6 px, the
/// decomposition finds the principal distance and centre, and the rig's 3D discrepancy is ~0.
/// Triangulating projections of a new point recovers it; its epipolar lines pass through its
/// projections in the other cameras.
#[tokio::test]
async fn rig_calibration_recovers_known_cameras() {
    let app = TestApp::spawn().await;
    let (trial_id, ids) = trial_with_cameras(&app, "upper-left-0").await;
    let res = app
        .admin(
            Method::POST,
            &format!("/api/v1/trials/{trial_id}/calibrations"),
        )
        .json(&json!({"name": "rig", "rig": rig_body(&ids, true)}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);
    let location = res.headers()["location"].to_str().unwrap().to_string();
    let cal = json(res).await;
    assert_eq!(cal["source"], "rig");
    assert_eq!(cal["solver"], "normalized");
    let report = &cal["report"];
    for (c, id) in report["cameras"].as_array().unwrap().iter().zip(&ids) {
        assert_eq!(c["camera_id"], *id);
        assert_eq!(c["points_used"], 27);
        assert!(c["dltdv_residual_px"].as_f64().unwrap() < 1e-6, "{c}");
        let d = &c["decomposition"];
        assert!(
            (d["principal_distance_px"].as_f64().unwrap() - 7700.0).abs() < 1e-3,
            "{d}"
        );
        assert_eq!(c["leave_one_out_px"].as_array().unwrap().len(), 27);
    }
    let centre = &report["cameras"][0]["decomposition"]["centre_mm"];
    assert!(
        (centre[0].as_f64().unwrap() - 1500.0).abs() < 1e-3,
        "{centre}"
    );
    assert!(report["rig"]["mean_mm"].as_f64().unwrap() < 1e-6);
    let got = json(app.admin(Method::GET, &location).send().await.unwrap()).await;
    assert_eq!(got, cal);

    // Triangulate a point that is not on the rig.
    let x = Vector3::new(12.5, -33.0, 41.0);
    let clicks: Vec<Value> = ids
        .iter()
        .zip(cameras())
        .map(|(id, d)| {
            let uv = d.project(&x).unwrap();
            json!({"camera_id": id, "u": uv.x, "v": uv.y})
        })
        .collect();
    for mode in ["dltdv", "optimal"] {
        let res = app
            .admin(Method::POST, &format!("{location}/triangulate"))
            .json(&json!({"mode": mode, "points": [clicks.clone(), [clicks[0].clone()]]}))
            .send()
            .await
            .unwrap();
        assert_eq!(res.status(), 200);
        let out = json(res).await;
        let p = &out["results"][0];
        for (k, truth) in [x.x, x.y, x.z].iter().enumerate() {
            assert!(
                (p["xyz_mm"][k].as_f64().unwrap() - truth).abs() < 1e-4,
                "{mode}: {p}"
            );
        }
        assert!(p["residual_px"].as_f64().unwrap() < 1e-4);
        assert_eq!(p["camera_count"], 3);
        assert_eq!(p["reprojections"].as_array().unwrap().len(), 3);
        let lone = &out["results"][1];
        assert!(lone["xyz_mm"].is_null());
        assert!(lone["error"].as_str().unwrap().contains("at least 2"));
    }

    let res = app
        .admin(Method::POST, &format!("{location}/epipolar"))
        .json(&clicks[0])
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    let lines = json(res).await;
    let lines = lines["lines"].as_array().unwrap();
    assert_eq!(lines.len(), 2);
    for line in lines {
        let k = ids.iter().position(|id| *id == line["camera_id"]).unwrap();
        let uv = cameras()[k].project(&x).unwrap();
        let (a, b, c) = (
            line["a"].as_f64().unwrap(),
            line["b"].as_f64().unwrap(),
            line["c"].as_f64().unwrap(),
        );
        assert!((a * uv.x + b * uv.y + c).abs() < 1e-6, "{line}");
        assert!(line["segment"].is_array(), "the line crosses the image");
    }

    // The coefficients export as DLTdv's CSV: 11 rows, 3 columns.
    let res = app
        .admin(Method::GET, &format!("{location}/coefficients.csv"))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    let csv = res.text().await.unwrap();
    assert_eq!(csv.lines().count(), 11);
    assert!(csv.lines().all(|l| l.split(',').count() == 3));
}

/// With 0.3 px of click noise the rig reconstructs to well under the paper's 0.14 mm.
#[tokio::test]
async fn noisy_rig_stays_within_the_papers_accuracy() {
    let app = TestApp::spawn().await;
    let (trial_id, ids) = trial_with_cameras(&app, "upper-left-0").await;
    let mut body = rig_body(&ids, false);
    body["solver"] = json!("dltdv");
    let res = app
        .admin(
            Method::POST,
            &format!("/api/v1/trials/{trial_id}/calibrations"),
        )
        .json(&json!({"name": "noisy", "rig": body}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);
    let cal = json(res).await;
    assert_eq!(cal["solver"], "dltdv");
    let rig = &cal["report"]["rig"];
    assert!(rig["mean_mm"].as_f64().unwrap() < 0.1, "{rig}");
    assert!(rig["sd_mm"].as_f64().is_some());
    let res = app
        .admin(
            Method::POST,
            &format!("/api/v1/trials/{trial_id}/calibrations"),
        )
        .json(&json!({"name": "noisy", "rig": rig_body(&ids, false)}))
        .send()
        .await
        .unwrap();
    problem(res, 409).await;
}

/// Bad calibration input is a 422 that names the camera and the reason.
#[tokio::test]
async fn bad_calibrations_are_refused_with_the_camera_named() {
    let app = TestApp::spawn().await;
    let (trial_id, ids) = trial_with_cameras(&app, "upper-left-0").await;
    let path = format!("/api/v1/trials/{trial_id}/calibrations");
    let mut few = rig_body(&ids, true);
    for p in few["views"][1]["points_px"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .skip(5)
    {
        *p = Value::Null;
    }
    let mut flat = rig_body(&ids, true);
    let flat_pts: Vec<Value> = rig().iter().map(|p| json!([p.x, p.y, 0.0])).collect();
    flat["points_mm"] = json!(flat_pts);
    let mut short = rig_body(&ids, true);
    short["views"][2]["points_px"].as_array_mut().unwrap().pop();
    let mut stranger = rig_body(&ids, true);
    stranger["views"][0]["camera_id"] = json!(999);
    let cases = [
        (
            json!({"name": "few", "rig": few}),
            format!("camera {}", ids[1]),
            "at least 6",
        ),
        (
            json!({"name": "flat", "rig": flat}),
            format!("camera {}", ids[0]),
            "coplanar",
        ),
        (
            json!({"name": "short", "rig": short}),
            format!("camera {}", ids[2]),
            "26 clicks",
        ),
        (
            json!({"name": "stranger", "rig": stranger}),
            "camera 999".to_string(),
            "not a camera",
        ),
        (
            json!({"name": "none"}),
            "exactly one".to_string(),
            "exactly one",
        ),
    ];
    for (body, who, why) in cases {
        let res = app
            .admin(Method::POST, &path)
            .json(&body)
            .send()
            .await
            .unwrap();
        let p = problem(res, 422).await;
        let reason = p["errors"][0]["reason"].as_str().unwrap();
        assert!(reason.contains(&who) && reason.contains(why), "{body}: {p}");
    }
    // 5-significant-digit coefficient CSVs are read exactly as written.
    let coefs = "1,2,3\n".repeat(11);
    let res = app
        .admin(Method::POST, &path)
        .json(&json!({"name": "csv", "coefficients_csv": {"csv": coefs, "camera_ids": ids[..2]}}))
        .send()
        .await
        .unwrap();
    let p = problem(res, 422).await;
    assert!(
        p["errors"][0]["reason"]
            .as_str()
            .unwrap()
            .contains("3 camera columns"),
        "{p}"
    );
}

/// Coefficients imported in another convention are converted to the trial's: a point projects
/// to v' = H + 1 − v (DLTdv 7 lower-left-1 → DLTdv 8 upper-left-1), u unchanged.
#[tokio::test]
async fn imported_coefficients_are_converted_to_the_trials_convention() {
    let app = TestApp::spawn().await;
    let (trial_id, ids) = trial_with_cameras(&app, "upper-left-1").await;
    // Cameras in lower-left-1: flip upper-left-0 projections.
    let h = 1024.0;
    let flip = Matrix3::new(1.0, 0.0, 1.0, 0.0, -1.0, h, 0.0, 0.0, 1.0);
    let lower: Vec<Dlt> = cameras()
        .iter()
        .map(|d| Dlt::from_matrix(&(flip * d.matrix())))
        .collect();
    let coefficients: Vec<Value> = ids
        .iter()
        .zip(&lower)
        .map(|(id, d)| json!({"camera_id": id, "dlt": d.l}))
        .collect();
    let res = app
        .admin(Method::POST, &format!("/api/v1/trials/{trial_id}/calibrations"))
        .json(&json!({"name": "from DLTdv7", "convention": "lower-left-1", "coefficients": coefficients}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);
    let cal = json(res).await;
    assert_eq!(cal["image_convention"], "upper-left-1");
    assert!(cal["report"].is_null());
    let x = Vector3::new(10.0, 20.0, -30.0);
    for (k, c) in cal["cameras"].as_array().unwrap().iter().enumerate() {
        let l: Vec<f64> = c["dlt"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let stored = Dlt::from_coefficients(l.try_into().unwrap());
        let uv = stored.project(&x).unwrap();
        let low = lower[k].project(&x).unwrap();
        assert!((uv.x - low.x).abs() < 1e-9 && (uv.y - (h + 1.0 - low.y)).abs() < 1e-9);
    }
}

fn cave_bats() -> Option<PathBuf> {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/dltdv7-cave-bats");
    if d.is_dir() {
        Some(d)
    } else {
        eprintln!(
            "SKIPPED: {} is absent (the DLTdv7 cave-bats recording)",
            d.display()
        );
        None
    }
}

fn csv_rows(text: &str) -> Vec<Vec<f64>> {
    text.lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect()
}

/// The real DLTdv7 recording through the API: import easyWand coefficients and the xypts file
/// as one operator's digitization, export it back byte for byte, and triangulate every
/// point-frame in `dltdv` mode: DLTdv's own xyzpts and xyzres within 1e-5.
#[tokio::test]
async fn dltdv7_recording_round_trips_and_triangulates_like_dltdv() {
    let Some(dir) = cave_bats() else { return };
    let read = |name: &str| std::fs::read_to_string(dir.join(name)).unwrap();
    let pre = "DLTdv7_data_20180817-P000-15000";
    let xypts = read(&format!("{pre}xypts.csv"));
    let frames = xypts.lines().count() - 1;

    let app = TestApp::spawn().await;
    let (study_id, _) = app.study_and_trial().await;
    let trial = app
        .admin(Method::POST, "/api/v1/trials")
        .json(
            &json!({"study_id": study_id, "name": "cave bats", "frame_rate_hz": 25,
                      "frame_count": frames, "image_convention": "lower-left-1"}),
        )
        .send()
        .await
        .unwrap();
    let trial_id = json(trial).await["id"].as_i64().unwrap();
    let mut ids = Vec::new();
    for n in 1..=3 {
        let res = app
            .admin(Method::POST, &format!("/api/v1/trials/{trial_id}/cameras"))
            .json(&json!({"name": format!("thermal{n}"), "width_px": 640, "height_px": 512}))
            .send()
            .await
            .unwrap();
        ids.push(json(res).await["id"].as_i64().unwrap());
    }
    let res = app
        .admin(Method::POST, &format!("/api/v1/trials/{trial_id}/calibrations"))
        .json(&json!({"name": "easyWand round 4",
                      "coefficients_csv": {"csv": read("wand_dltCoefs_round4.csv"), "camera_ids": ids}}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);
    let calibration = res.headers()["location"].to_str().unwrap().to_string();

    let cams = ids
        .iter()
        .map(|i| i.to_string())
        .collect::<Vec<_>>()
        .join(",");
    let res = app
        .admin(
            Method::POST,
            &format!("/api/v1/trials/{trial_id}/digitizations/import?cameras={cams}&convention=lower-left-1"),
        )
        .header("content-type", "text/csv")
        .body(xypts.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);
    let digitization = res.headers()["location"].to_str().unwrap().to_string();
    let d = json(res).await;
    assert_eq!(d["source"], "import");
    assert!(d["points"].as_i64().unwrap() > 1000);
    let exported = app
        .admin(Method::GET, &format!("{digitization}/xypts.csv"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(
        exported == xypts,
        "the export differs from the imported DLTdv file"
    );

    // Every point-frame, triangulated in DLTdv's mode, against DLTdv's own files.
    let clicks = csv_rows(&xypts);
    let ref_xyz = csv_rows(&read(&format!("{pre}xyzpts.csv")));
    let ref_res = csv_rows(&read(&format!("{pre}xyzres.csv")));
    let n_points = clicks[0].len() / 6;
    let mut requests = Vec::new();
    let mut which = Vec::new();
    for (f, row) in clicks.iter().enumerate() {
        for p in 0..n_points {
            let views: Vec<Value> = (0..3)
                .filter_map(|c| {
                    let (u, v) = (row[p * 6 + c * 2], row[p * 6 + c * 2 + 1]);
                    (!u.is_nan() && !v.is_nan())
                        .then(|| json!({"camera_id": ids[c], "u": u, "v": v}))
                })
                .collect();
            if views.len() >= 2 {
                requests.push(Value::Array(views));
                which.push((f, p));
            }
        }
    }
    assert_eq!(
        requests.len(),
        606,
        "the README's count of point-frames in 2+ cameras"
    );
    let (mut max_xyz, mut max_res) = (0.0f64, 0.0f64);
    for (chunk, at) in requests.chunks(500).zip(which.chunks(500)) {
        let res = app
            .admin(Method::POST, &format!("{calibration}/triangulate"))
            .json(&json!({"mode": "dltdv", "points": chunk}))
            .send()
            .await
            .unwrap();
        assert_eq!(res.status(), 200);
        let out = json(res).await;
        for (r, (f, p)) in out["results"].as_array().unwrap().iter().zip(at) {
            for k in 0..3 {
                let got = r["xyz_mm"][k].as_f64().unwrap();
                max_xyz = max_xyz.max((got - ref_xyz[*f][p * 3 + k]).abs());
            }
            max_res = max_res.max((r["residual_px"].as_f64().unwrap() - ref_res[*f][*p]).abs());
        }
    }
    assert!(max_xyz <= 1e-5, "xyz differs from DLTdv by {max_xyz:e} mm");
    assert!(
        max_res <= 1e-5,
        "xyzres differs from DLTdv by {max_res:e} px"
    );

    // The same operator cannot import twice; a file with the wrong camera count is refused.
    let res = app
        .admin(
            Method::POST,
            &format!("/api/v1/trials/{trial_id}/digitizations/import?cameras={cams}&convention=lower-left-1"),
        )
        .header("content-type", "text/csv")
        .body(xypts.clone())
        .send()
        .await
        .unwrap();
    problem(res, 409).await;
    let viewer = app.user_with_token("vic", "operator").await;
    let res = app
        .req(
            Method::POST,
            &format!(
                "/api/v1/trials/{trial_id}/digitizations/import?cameras={},{}",
                ids[0], ids[1]
            ),
            &viewer,
        )
        .header("content-type", "text/csv")
        .body(xypts.clone())
        .send()
        .await
        .unwrap();
    let p = problem(res, 422).await;
    assert!(
        p["errors"][0]["reason"]
            .as_str()
            .unwrap()
            .contains("3 cameras"),
        "{p}"
    );
    let truncated: String = xypts.lines().take(5).collect::<Vec<_>>().join("\n") + "\n1.0,2.0\n";
    let res = app
        .req(
            Method::POST,
            &format!("/api/v1/trials/{trial_id}/digitizations/import?cameras={cams}"),
            &viewer,
        )
        .header("content-type", "text/csv")
        .body(truncated)
        .send()
        .await
        .unwrap();
    let p = problem(res, 422).await;
    assert!(
        p["errors"][0]["reason"]
            .as_str()
            .unwrap()
            .contains("line 6"),
        "{p}"
    );
}

/// Coefficients imported with an easyWand/Argus lens profile expect undistorted clicks:
/// triangulating *distorted* projections recovers the point, because Nodus undistorts them.
#[tokio::test]
async fn lens_profiles_undistort_clicks_before_triangulating() {
    use nodus_recon::distortion::CameraProfile;
    let app = TestApp::spawn().await;
    let (trial_id, ids) = trial_with_cameras(&app, "upper-left-0").await;
    let profiles: Vec<CameraProfile> = (1..=3)
        .map(|n| CameraProfile {
            camera: n,
            focal_px: 7700.0,
            width_px: 1024.0,
            height_px: 1024.0,
            cx_px: 512.0,
            cy_px: 512.0,
            aspect_ratio: 1.0,
            k1: -8.0,
            k2: 40.0,
            p1: 0.002,
            p2: -0.001,
            k3: 0.0,
        })
        .collect();
    let text = nodus_recon::formats::profile::write_profiles(&profiles);
    let coefficients: Vec<Value> = ids
        .iter()
        .zip(cameras())
        .map(|(id, d)| json!({"camera_id": id, "dlt": d.l}))
        .collect();
    let res = app
        .admin(
            Method::POST,
            &format!("/api/v1/trials/{trial_id}/calibrations"),
        )
        .json(&json!({"name": "wand", "coefficients": coefficients, "profiles_txt": text}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);
    let location = res.headers()["location"].to_str().unwrap().to_string();
    let cal = json(res).await;
    assert_eq!(cal["cameras"][0]["profile"]["k1"], -8.0);
    let x = Vector3::new(40.0, -30.0, 25.0);
    let clicks: Vec<Value> = ids
        .iter()
        .zip(cameras())
        .zip(&profiles)
        .map(|((id, d), p)| {
            let uv = p.distort(&d.project(&x).unwrap());
            json!({"camera_id": id, "u": uv.x, "v": uv.y})
        })
        .collect();
    let out = json(
        app.admin(Method::POST, &format!("{location}/triangulate"))
            .json(&json!({"points": [clicks]}))
            .send()
            .await
            .unwrap(),
    )
    .await;
    let p = &out["results"][0];
    for (k, truth) in [x.x, x.y, x.z].iter().enumerate() {
        assert!(
            (p["xyz_mm"][k].as_f64().unwrap() - truth).abs() < 1e-6,
            "{p}"
        );
    }
    let res = app
        .admin(
            Method::POST,
            &format!("/api/v1/trials/{trial_id}/calibrations"),
        )
        .json(
            &json!({"name": "rig+profiles", "rig": rig_body(&ids, true), "profiles_txt": "1 2 3"}),
        )
        .send()
        .await
        .unwrap();
    let p = problem(res, 422).await;
    assert_eq!(p["errors"][0]["field"], "profiles_txt");
}
