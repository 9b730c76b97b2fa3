//! Hostile but ordinary requests (issue 19): absurd frame indices, coordinates and numbers,
//! rows stored before the bounds existed, poison jobs and jobs that kill the server. Each is
//! answered with a 4xx problem naming the field, or fails one job with its reason; the server
//! stays up and the queue goes on.

use std::time::Duration;

use reqwest::Method;
use serde_json::{Value, json};

use crate::jobs::{digitizations, get_job, import_synth, submit, wait_done, wait_until};
use crate::support::{TestApp, json, problem};

/// The first field a 422 problem names.
async fn field_of(res: reqwest::Response) -> String {
    let p = problem(res, 422).await;
    p["errors"][0]["field"]
        .as_str()
        .unwrap_or_else(|| panic!("no field in {p}"))
        .to_string()
}

/// A 1024 × 1024 px camera of `trial`; its id.
async fn camera(app: &TestApp, trial: i64) -> i64 {
    let res = app
        .admin(Method::POST, &format!("/api/v1/trials/{trial}/cameras"))
        .json(&json!({"name": "cam1", "width_px": 1024, "height_px": 1024}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);
    json(res).await["id"].as_i64().unwrap()
}

/// Defect 1: a click at frame 10⁷ or 2⁶² on a 200-frame trial (which used to be stored, and
/// then aborted the process on export) is 422 naming `upserts[0].frame`; so are coordinates
/// no camera could see, and markers past the trial's maximum. `frame_count` is bounded by 10⁶
/// and cannot shrink below a stored click (409); a frame upload at index 2⁶² is 422. The
/// export of what was accepted is one row per frame.
#[tokio::test]
async fn absurd_frames_and_coordinates_are_refused_by_field() {
    let app = TestApp::spawn().await;
    let (_, trial) = app.study_and_trial().await;
    let cam = camera(&app, trial).await;
    let olga = app.user_with_token("olga", "operator").await;
    let d = app.new_digitization(trial, &olga).await;
    let patch = |click: Value| {
        app.req(Method::PATCH, &format!("{d}/points"), &olga)
            .json(&json!({ "upserts": [click] }))
            .send()
    };
    for frame in [
        json!(10_000_000),
        json!(4_611_686_018_427_387_904_i64),
        json!(200),
        json!(-1),
    ] {
        let click = json!({"marker": "pt1", "camera_id": cam, "frame": frame, "u": 500, "v": 500});
        assert_eq!(
            field_of(patch(click).await.unwrap()).await,
            "upserts[0].frame",
            "frame {frame}"
        );
    }
    for (u, v, field) in [
        (json!(1e308), json!(5), "upserts[0].u"),
        (json!(-1e6), json!(5), "upserts[0].u"),
        (json!(5), json!(5000), "upserts[0].v"),
    ] {
        let click = json!({"marker": "pt1", "camera_id": cam, "frame": 0, "u": u, "v": v});
        assert_eq!(field_of(patch(click).await.unwrap()).await, field);
    }
    let ok = json!({"marker": "pt1", "camera_id": cam, "frame": 199, "u": 500.5, "v": 20});
    assert_eq!(patch(ok).await.unwrap().status(), 200);
    // Markers are bounded per trial.
    let many: Vec<Value> = (0..300)
        .map(|i| json!({"marker": format!("m{i}"), "camera_id": cam, "frame": 0, "u": 1, "v": 1}))
        .collect();
    let res = app
        .req(Method::PATCH, &format!("{d}/points"), &olga)
        .json(&json!({ "upserts": many }))
        .send()
        .await
        .unwrap();
    assert_eq!(field_of(res).await, "upserts");

    let export = app
        .req(Method::GET, &format!("{d}/xypts.csv"), &olga)
        .send()
        .await
        .unwrap();
    assert_eq!(export.status(), 200);
    let text = export.text().await.unwrap();
    assert_eq!(text.lines().count(), 201, "a header and one row per frame");
    assert_eq!(text.lines().last().unwrap(), "500.500000,20.000000");

    // frame_count: at most 10⁶, and never below a frame in use.
    let trial_url = format!("/api/v1/trials/{trial}");
    let set = |n: i64| {
        app.admin(Method::PATCH, &trial_url)
            .json(&json!({ "frame_count": n }))
            .send()
    };
    assert_eq!(
        field_of(set(10_000_000).await.unwrap()).await,
        "frame_count"
    );
    problem(set(150).await.unwrap(), 409).await;
    assert_eq!(set(1_000_000).await.unwrap().status(), 200);

    // A frame upload at an absurd index is refused before its body is read.
    let res = app
        .admin(
            Method::PUT,
            &format!("/api/v1/cameras/{cam}/frames/4611686018427387904"),
        )
        .header("content-type", "image/png")
        .body(vec![0u8; 16])
        .send()
        .await
        .unwrap();
    assert_eq!(field_of(res).await, "frame");
    let health = app.anon(Method::GET, "/healthz").send().await.unwrap();
    assert_eq!(health.status(), 200);
}

/// Defect 5: `inf`, `1e309` and a 400-digit number in an xypts import were stored as NULL
/// and answered 500; now each is 422 naming the data row and column. Rows beyond the trial's
/// frames are refused the same way, and a viewer cannot be the operator of an import, as of a
/// new digitization (item 9). `NaN` stays DLTdv's "not clicked".
#[tokio::test]
async fn non_finite_numbers_in_an_import_are_422_naming_the_row() {
    let app = TestApp::spawn().await;
    let (_, trial) = app.study_and_trial().await;
    let cam = camera(&app, trial).await;
    let import = |body: String, query: String| {
        app.admin(
            Method::POST,
            &format!("/api/v1/trials/{trial}/digitizations/import?cameras={cam}{query}"),
        )
        .header("content-type", "text/csv")
        .body(body)
        .send()
    };
    let huge = "9".repeat(400);
    for (bad, row) in [
        ("inf", 2),
        ("1e309", 2),
        (huge.as_str(), 2),
        ("-Infinity", 2),
    ] {
        let body = format!("pt1_cam1_X,pt1_cam1_Y\n1,2\n{bad},5\n");
        let p = problem(import(body, String::new()).await.unwrap(), 422).await;
        assert_eq!(p["errors"][0]["field"], "body", "{p}");
        let reason = p["errors"][0]["reason"].as_str().unwrap();
        assert!(
            reason.contains(&format!("data row {row}")) && reason.contains("marker pt1"),
            "{bad}: {reason}"
        );
    }
    let far = format!("pt1_cam1_X,pt1_cam1_Y\n{}3,4\n", "NaN,NaN\n".repeat(200));
    let p = problem(import(far, String::new()).await.unwrap(), 422).await;
    assert!(
        p["errors"][0]["reason"]
            .as_str()
            .unwrap()
            .contains("data row 201"),
        "{p}"
    );

    let vera = json(
        app.admin(Method::POST, "/api/v1/users")
            .json(&json!({"username": "vera", "role": "viewer"}))
            .send()
            .await
            .unwrap(),
    )
    .await["id"]
        .as_i64()
        .unwrap();
    let body = "pt1_cam1_X,pt1_cam1_Y\n1,2\nNaN,NaN\n".to_string();
    let res = import(body.clone(), format!("&operator_id={vera}"))
        .await
        .unwrap();
    assert_eq!(field_of(res).await, "operator_id");
    let res = import(body, String::new()).await.unwrap();
    assert_eq!(res.status(), 201, "NaN is a missing click");
    assert_eq!(json(res).await["points"], 1);
}

/// Runs `sql` on the server's SQLite file with the `sqlite3` shell (the server must be
/// stopped): how a test stores a row that the API refuses today but once accepted.
fn sqlite(app: &TestApp, sql: &str) {
    let db = app.dir.path().join("data/nodus.db");
    let out = std::process::Command::new("sqlite3")
        .arg(&db)
        .arg(sql)
        .output()
        .expect("run sqlite3");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Defects 1 and 3, data already stored: a click at frame 2⁶² written before the bounds
/// existed made `xypts.csv` panic (index out of bounds) or abort, and its reconstruction
/// panic in the worker. Now the export leaves it out (one row per frame of the trial) and the
/// reconstruction fails at once, naming the click.
#[tokio::test]
async fn bad_rows_stored_earlier_neither_crash_export_nor_reconstruction() {
    let mut app = TestApp::spawn().await;
    let trial = import_synth(&app, "stored", 3, 1).await;
    let d = digitizations(&app, trial).await[0]["id"].as_i64().unwrap();
    app.kill();
    sqlite(
        &app,
        &format!(
            "INSERT INTO point2d (digitization_id, marker_id, camera_id, frame, u, v)
             SELECT {d}, m.marker_id, c.camera_id, 4611686018427387904, 1.0, 2.0
             FROM marker m, camera c WHERE m.trial_id = {trial} AND c.trial_id = {trial}
             LIMIT 1;"
        ),
    );
    app.restart(&[]).await;
    let res = app
        .admin(Method::GET, &format!("/api/v1/digitizations/{d}/xypts.csv"))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    assert_eq!(
        res.text().await.unwrap().lines().count(),
        4,
        "header + 3 frames"
    );

    let job = submit(&app, &app.admin_token, d).await["id"]
        .as_i64()
        .unwrap();
    let done = wait_done(&app, job, Duration::from_secs(120)).await;
    assert_eq!(done["state"], "failed", "{done}");
    assert!(
        done["error"]
            .as_str()
            .unwrap()
            .contains("frame 4611686018427387904"),
        "{done}"
    );
    assert_eq!(done["attempts"], 1, "refused at once: {done}");
    let health = app.anon(Method::GET, "/healthz").send().await.unwrap();
    assert_eq!(health.status(), 200);
}

/// Defect 3: a job whose computation panics (here through the debug-only
/// `--test-panic-job` knob) used to be retried as a transient error, or, panicking outside
/// the blocking task, stayed `running` forever and stopped the queue. It now fails at its
/// first attempt with the panic message, and the next job runs to success.
#[tokio::test]
async fn a_panicking_job_fails_at_once_and_the_queue_goes_on() {
    let app = TestApp::spawn_with(&["--test-panic-job", "1"]).await;
    let trial = import_synth(&app, "poison", 3, 2).await;
    let digs = digitizations(&app, trial).await;
    let poison = submit(&app, &app.admin_token, digs[0]["id"].as_i64().unwrap()).await;
    assert_eq!(poison["id"], 1, "the knob poisons job 1");
    let done = wait_done(&app, 1, Duration::from_secs(120)).await;
    assert_eq!(done["state"], "failed", "{done}");
    assert_eq!(done["attempts"], 1, "not retried: {done}");
    assert!(
        done["error"].as_str().unwrap().contains("panicked"),
        "{done}"
    );
    let next = submit(&app, &app.admin_token, digs[1]["id"].as_i64().unwrap()).await["id"]
        .as_i64()
        .unwrap();
    let done = wait_done(&app, next, Duration::from_secs(300)).await;
    assert_eq!(done["state"], "succeeded", "{done}");
}

/// Defect 3, the process itself dies: a job running when the server was killed is run again
/// once; killed again, the next start quarantines it (failed, with the reason) instead of
/// running it a third time, and the queue goes on with other work.
#[tokio::test]
async fn a_job_running_at_two_deaths_is_quarantined() {
    let slow = ["--job-step-delay-ms", "60"];
    let mut app = TestApp::spawn_with(&slow).await;
    let trial = import_synth(&app, "deadly", 6, 2).await;
    let digs = digitizations(&app, trial).await;
    let job = submit(&app, &app.admin_token, digs[0]["id"].as_i64().unwrap()).await["id"]
        .as_i64()
        .unwrap();
    for attempt in 1..=2 {
        wait_until(&app, job, Duration::from_secs(120), |j| {
            j["state"] == "running"
                && j["attempts"] == attempt
                && j["progress"].as_f64().unwrap() > 0.05
        })
        .await;
        app.restart(if attempt == 1 { &slow } else { &[] }).await;
    }
    let done = get_job(&app, job).await;
    assert_eq!(done["state"], "failed", "{done}");
    assert!(
        done["error"].as_str().unwrap().contains("quarantined"),
        "{done}"
    );
    let next = submit(&app, &app.admin_token, digs[1]["id"].as_i64().unwrap()).await["id"]
        .as_i64()
        .unwrap();
    let ran = wait_done(&app, next, Duration::from_secs(300)).await;
    assert_eq!(ran["state"], "succeeded", "{ran}");
}

/// A zip with one entry `name` of `len` zero bytes, deflated (about 1000:1).
fn bomb(name: &str, len: usize) -> Vec<u8> {
    use std::io::Write;
    let mut w = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    w.start_file(name, opts).unwrap();
    let chunk = vec![0u8; 1 << 20];
    for _ in 0..len >> 20 {
        w.write_all(&chunk).unwrap();
    }
    w.finish().unwrap().into_inner()
}

/// Defect 6: a frame zip whose one entry inflates to 128 MiB was inflated whole into memory
/// (up to the 2 GiB upload limit) before it was found not to be an image. Entries now inflate
/// as a stream, stopped at the largest file a frame of the camera can be (413); a bundle's
/// manifest is stopped the same way (422 naming the entry).
#[tokio::test]
async fn zip_bombs_stop_within_their_bounds() {
    let app = TestApp::spawn().await;
    let (_, trial) = app.study_and_trial().await;
    let res = app
        .admin(Method::POST, &format!("/api/v1/trials/{trial}/cameras"))
        .json(&json!({"name": "small", "width_px": 64, "height_px": 64}))
        .send()
        .await
        .unwrap();
    let cam = json(res).await["id"].as_i64().unwrap();
    let archive = bomb("frame000001.png", 128 << 20);
    assert!(archive.len() < 1 << 20, "{} bytes", archive.len());
    let res = app
        .admin(Method::POST, &format!("/api/v1/cameras/{cam}/frames"))
        .header("content-type", "application/zip")
        .body(archive)
        .send()
        .await
        .unwrap();
    let p = problem(res, 413).await;
    assert!(
        p["detail"]
            .as_str()
            .unwrap()
            .contains("unpacks to more than"),
        "{p}"
    );

    let res = app
        .admin(Method::POST, "/api/v1/bundles")
        .header("content-type", "application/zip")
        .body(bomb("manifest.json", 128 << 20))
        .send()
        .await
        .unwrap();
    let p = problem(res, 422).await;
    assert!(
        p["errors"][0]["reason"]
            .as_str()
            .unwrap()
            .contains("unpacks to more than"),
        "{p}"
    );
    let health = app.anon(Method::GET, "/healthz").send().await.unwrap();
    assert_eq!(health.status(), 200);
}

/// Item 6: a killed upload leaves its partial body in `<data dir>/tmp` (and `Blobs::put` its
/// `.tmp…` file in a blob directory); the next start deletes both.
#[tokio::test]
async fn a_restart_empties_the_upload_spool() {
    let mut app = TestApp::spawn().await;
    app.kill();
    let data = app.dir.path().join("data");
    std::fs::create_dir_all(data.join("tmp")).unwrap();
    std::fs::write(data.join("tmp/.tmpKILLED"), vec![7u8; 1 << 20]).unwrap();
    std::fs::create_dir_all(data.join("blobs/ab")).unwrap();
    std::fs::write(data.join("blobs/ab/.tmpHALF"), b"half a blob").unwrap();
    app.restart(&[]).await;
    assert_eq!(std::fs::read_dir(data.join("tmp")).unwrap().count(), 0);
    assert!(!data.join("blobs/ab/.tmpHALF").exists());
    let health = app.anon(Method::GET, "/healthz").send().await.unwrap();
    assert_eq!(health.status(), 200);
}

/// Item 9: text after the JSON value (`{"name":"x"} garbage`) was accepted (201); it is a
/// malformed body (400), and nothing is created.
#[tokio::test]
async fn trailing_garbage_after_json_is_malformed() {
    let app = TestApp::spawn().await;
    let res = app
        .admin(Method::POST, "/api/v1/studies")
        .header("content-type", "application/json")
        .body(r#"{"name":"x"} garbage"#)
        .send()
        .await
        .unwrap();
    problem(res, 400).await;
    let res = app
        .admin(Method::POST, "/api/v1/studies")
        .header("content-type", "application/json")
        .body("{\"name\":\"x\"} \n")
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201, "trailing whitespace is fine");
}

/// Item 9: all-zero, 1e308 or rank-deficient DLT coefficients were stored as a calibration;
/// each is 422 naming the camera, while a real camera's coefficients are accepted.
#[tokio::test]
async fn degenerate_dlt_coefficients_are_refused() {
    use nalgebra::Matrix3x4;
    use nodus_recon::camera::Dlt;
    let app = TestApp::spawn().await;
    let (_, trial) = app.study_and_trial().await;
    let cam = camera(&app, trial).await;
    let real = Dlt::from_matrix(&Matrix3x4::new(
        1000.0, 0.0, 512.0, 5.0e5, 0.0, 1000.0, 512.0, 5.0e5, 0.0, 0.0, 1.0, 1000.0,
    ))
    .l;
    let mut parallel = real;
    parallel[8..11].copy_from_slice(&[real[0], real[1], real[2]]);
    let post = |name: &str, dlt: Vec<f64>| {
        app.admin(
            Method::POST,
            &format!("/api/v1/trials/{trial}/calibrations"),
        )
        .json(&json!({"name": name, "coefficients": [{"camera_id": cam, "dlt": dlt}]}))
        .send()
    };
    for (name, dlt) in [
        ("zero", vec![0.0; 11]),
        ("huge", vec![1e308; 11]),
        ("parallel", parallel.to_vec()),
    ] {
        let p = problem(post(name, dlt).await.unwrap(), 422).await;
        assert_eq!(p["errors"][0]["field"], "coefficients", "{name}: {p}");
        let reason = p["errors"][0]["reason"].as_str().unwrap();
        assert!(
            reason.contains(&format!("camera {cam}")),
            "{name}: {reason}"
        );
    }
    assert_eq!(post("real", real.to_vec()).await.unwrap().status(), 201);
}
