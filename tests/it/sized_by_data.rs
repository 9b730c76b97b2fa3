//! Issue 19, defect 7: outputs are sized by the data present, not by the trial's declared
//! `frame_count` (up to 10⁶). `xypts.csv` of a digitization with a handful of clicks was a
//! 1.95 GB body after `frame_count` was set to 152 326; the flat file is now streamed in
//! bounded memory and refused past its cell budget, and the sparse `xypts.tsv` is sized by
//! the clicks.

use reqwest::Method;
use serde_json::{Value, json};

use crate::support::{TestApp, json, problem};

/// A trial with `cameras` 1024 × 1024 px cameras and one operator's digitization holding
/// `clicks` clicks of `markers` markers (frames 0, 10, 20, …, camera by camera); then
/// `frame_count` raised to `frames`. Returns the digitization's URL and an operator token.
async fn digitized(app: &TestApp, markers: usize, cameras: usize, frames: i64) -> (String, String) {
    let (_, trial) = app.study_and_trial().await;
    let mut cams = Vec::new();
    for i in 0..cameras {
        let res = app
            .admin(Method::POST, &format!("/api/v1/trials/{trial}/cameras"))
            .json(&json!({"name": format!("cam{i}"), "width_px": 1024, "height_px": 1024}))
            .send()
            .await
            .unwrap();
        assert_eq!(res.status(), 201);
        cams.push(json(res).await["id"].as_i64().unwrap());
    }
    let olga = app.user_with_token("olga", "operator").await;
    let d = app.new_digitization(trial, &olga).await;
    // Every marker once, in camera 0 of frame 0; the first marker in every camera of frames
    // 10 and 20.
    let mut upserts: Vec<Value> = (0..markers)
        .map(|m| json!({"marker": format!("pt{}", m + 1), "camera_id": cams[0], "frame": 0, "u": 100.5, "v": 200.25}))
        .collect();
    for frame in [10, 20] {
        for &c in &cams {
            upserts
                .push(json!({"marker": "pt1", "camera_id": c, "frame": frame, "u": 1.0, "v": 2.0}));
        }
    }
    let res = app
        .req(Method::PATCH, &format!("{d}/points"), &olga)
        .json(&json!({ "upserts": upserts }))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200, "{}", res.text().await.unwrap());
    let res = app
        .admin(Method::PATCH, &format!("/api/v1/trials/{trial}"))
        .json(&json!({ "frame_count": frames }))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    (d, olga)
}

/// `frame_count` 10⁶ with 5 markers in 3 cameras: the flat file is the 3·10⁷ cells DLTdv 8
/// needs (one row per video frame, ~120 MB), streamed while the server's resident memory
/// grows by less than 64 MiB, far below the body; the sparse file of the same table is a
/// few hundred bytes.
#[tokio::test]
async fn a_million_frame_flat_export_is_streamed_in_bounded_memory() {
    let app = TestApp::spawn().await;
    let (d, olga) = digitized(&app, 5, 3, 1_000_000).await;
    let before = app.rss_kib();
    let mut res = app
        .req(Method::GET, &format!("{d}/xypts.csv"), &olga)
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    let (mut bytes, mut lines, mut peak) = (0usize, 0usize, 0u64);
    let mut first_rows = String::new();
    while let Some(chunk) = res.chunk().await.unwrap() {
        bytes += chunk.len();
        lines += chunk.iter().filter(|&&b| b == b'\n').count();
        if first_rows.len() < 4096 {
            first_rows.push_str(&String::from_utf8_lossy(&chunk));
        }
        peak = peak.max(app.rss_kib().unwrap_or(0));
    }
    assert_eq!(lines, 1_000_001, "a header and one row per frame");
    assert!(bytes > 100_000_000, "{bytes} bytes");
    let mut rows = first_rows.lines();
    assert!(
        rows.next()
            .unwrap()
            .starts_with("pt1_cam1_X,pt1_cam1_Y,pt1_cam2_X")
    );
    assert!(
        rows.next()
            .unwrap()
            .starts_with("100.500000,200.250000,NaN,NaN")
    );
    if let Some(before) = before {
        assert!(
            peak < before + 64 * 1024,
            "resident memory grew from {before} KiB to {peak} KiB for a {bytes}-byte body"
        );
    }

    let res = app
        .req(Method::GET, &format!("{d}/xypts.tsv"), &olga)
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    assert!(
        res.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("text/tab-separated-values")
    );
    let text = res.text().await.unwrap();
    assert!(text.len() < 1024, "{} bytes", text.len());
    let lines: Vec<&str> = text.lines().collect();
    // 5 clicks of frame 0 and 2 × 3 of frames 10 and 20: 11 clicks, 22 coordinates.
    assert_eq!(lines[1], "1000000\t30\t22");
    assert_eq!(lines.len(), 2 + 22);
    assert_eq!(lines[2], "1\t1\t100.500000", "column-major, 1-based");
    assert_eq!(lines[3], "11\t1\t1.000000");
}

/// `frame_count` 10⁶ with 256 markers in 6 cameras: the flat file would be 3·10⁹ cells
/// (tens of GB of `NaN`); it is 413 naming the sizes and the sparse form, which is served
/// and small, and the server goes on.
#[tokio::test]
async fn a_flat_export_past_its_budget_points_to_the_sparse_form() {
    let app = TestApp::spawn().await;
    let (d, olga) = digitized(&app, 256, 6, 1_000_000).await;
    let res = app
        .req(Method::GET, &format!("{d}/xypts.csv"), &olga)
        .send()
        .await
        .unwrap();
    let p = problem(res, 413).await;
    let detail = p["detail"].as_str().unwrap();
    assert!(
        detail.contains("xypts.tsv") && detail.contains("1000000 rows"),
        "{detail}"
    );
    let res = app
        .req(Method::GET, &format!("{d}/xypts.tsv"), &olga)
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    let text = res.text().await.unwrap();
    assert_eq!(text.lines().nth(1), Some("1000000\t3072\t536"));
    assert!(text.len() < 16 * 1024, "{} bytes", text.len());
    let health = app.anon(Method::GET, "/healthz").send().await.unwrap();
    assert_eq!(health.status(), 200);
}

/// A reconstruction's clicks' table is dense (frames × markers × cameras × 2): after
/// `frame_count` is raised to 10⁶, a trial of a few frames asked for gigabytes. The job now
/// fails at once naming the sizes and what to do, and the server goes on.
#[tokio::test]
async fn a_reconstruction_past_its_table_budget_fails_with_the_reason() {
    let app = TestApp::spawn().await;
    let trial = crate::jobs::import_synth(&app, "long", 3, 1).await;
    let res = app
        .admin(Method::PATCH, &format!("/api/v1/trials/{trial}"))
        .json(&json!({ "frame_count": 1_000_000 }))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    let d = crate::jobs::digitizations(&app, trial).await[0]["id"]
        .as_i64()
        .unwrap();
    let job = crate::jobs::submit(&app, &app.admin_token, d).await["id"]
        .as_i64()
        .unwrap();
    let done = crate::jobs::wait_done(&app, job, std::time::Duration::from_secs(120)).await;
    assert_eq!(done["state"], "failed", "{done}");
    assert_eq!(done["attempts"], 1, "refused at once: {done}");
    let error = done["error"].as_str().unwrap();
    assert!(
        error.contains("1000000 frames") && error.contains("frame_count"),
        "{error}"
    );
    let health = app.anon(Method::GET, "/healthz").send().await.unwrap();
    assert_eq!(health.status(), 200);
}
