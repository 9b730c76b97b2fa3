//! Synthetic bundles: `nodus synth` → `POST /bundles` (zip) and `nodus import-bundle`, and the
//! demo trial seeded on first start.

use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

use reqwest::Method;

use crate::support::{TestApp, json, nodus_bin, problem};

/// A small bundle (3 frames, 2 operators) written by the real `nodus synth`.
fn synth(dir: &Path) {
    let out = std::process::Command::new(nodus_bin())
        .args([
            "synth",
            "--seed",
            "11",
            "--frames",
            "3",
            "--operators",
            "2",
            "--out",
        ])
        .arg(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

pub(crate) fn zip_dir(dir: &Path) -> Vec<u8> {
    let mut w = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let opts = zip::write::SimpleFileOptions::default();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let name = format!("bundle/{}", p.strip_prefix(dir).unwrap().display());
                w.start_file(name, opts).unwrap();
                w.write_all(&std::fs::read(&p).unwrap()).unwrap();
            }
        }
    }
    w.finish().unwrap().into_inner()
}

/// A zipped bundle imports as a trial with 3 cameras, a rig calibration within 0.1 mm, 4
/// templates, 80 markers' clicks (default layout: 18 per forewing, 22 per hindwing) for each
/// of 2 operators, 9 frames and 36 masks; importing the same trial name again is a conflict,
/// and a non-zip body is refused.
#[tokio::test]
async fn bundles_import_over_the_api() {
    let work = tempfile::tempdir().unwrap();
    synth(&work.path().join("b"));
    let archive = zip_dir(&work.path().join("b"));
    let app = TestApp::spawn().await;
    let res = app
        .admin(Method::POST, "/api/v1/bundles?trial=seed%2011")
        .header("content-type", "application/zip")
        .body(archive.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);
    let trial = json(res).await;
    assert_eq!(trial["name"], "seed 11");
    assert_eq!(trial["frame_count"], 3);
    assert_eq!(trial["image_convention"], "upper-left-1");
    let id = trial["id"].as_i64().unwrap();
    let cams = json(
        app.admin(Method::GET, &format!("/api/v1/trials/{id}/cameras"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(cams["count"], 3);
    assert_eq!(cams["results"][0]["width_px"], 1024);
    let cals = json(
        app.admin(Method::GET, &format!("/api/v1/trials/{id}/calibrations"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(cals["count"], 1);
    let rig = &cals["results"][0]["report"]["rig"];
    assert!(rig["mean_mm"].as_f64().unwrap() < 0.1, "{rig}");
    let digs = json(
        app.admin(Method::GET, &format!("/api/v1/trials/{id}/digitizations"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(digs["count"], 2);
    let export = app
        .admin(
            Method::GET,
            &format!(
                "/api/v1/digitizations/{}/xypts.csv",
                digs["results"][0]["id"]
            ),
        )
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let original =
        std::fs::read_to_string(work.path().join("b/digitizations/op1_xypts.csv")).unwrap();
    assert_eq!(
        export, original,
        "an operator's clicks export as the bundle wrote them"
    );

    // Preview-fit a wing to frame 0, its markers triangulated from operator 1's clicks.
    let templates = json(
        app.admin(Method::GET, &format!("/api/v1/trials/{id}/templates"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(templates["count"], 4);
    let tid = templates["results"][0]["id"].as_i64().unwrap();
    let res = app
        .admin(Method::POST, &format!("/api/v1/templates/{tid}/fit"))
        .json(
            &serde_json::json!({"digitization_id": digs["results"][0]["id"],
                                  "calibration_id": cals["results"][0]["id"], "frame": 0}),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(
        res.status(),
        200,
        "{}",
        res.text().await.unwrap_or_default()
    );
    let fit = json(res).await;
    let d = &fit["deformable"];
    assert!(d["visible"].as_u64().unwrap() >= 4, "{d}");
    // The clicks carry 0.7 px noise (≈ 0.1–0.15 mm in 3D at 0.195 mm/px) and occasional gross
    // errors, which the Huber weights discount: the median residual stays within twice the
    // noise, and the deformable fit explains the markers at least as well as the rigid one.
    let mut res_mm: Vec<f64> = d["residuals"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|r| r["residual_mm"].as_f64())
        .collect();
    res_mm.sort_by(f64::total_cmp);
    let median = res_mm[res_mm.len() / 2];
    assert!(median < 0.3, "median marker residual {median} mm");
    let (rms, best_rms) = (
        d["rms_residual_mm"].as_f64().unwrap(),
        fit["best_fit"]["rms_residual_mm"].as_f64().unwrap(),
    );
    assert!(
        rms <= best_rms,
        "deformable {rms} mm vs best-fit {best_rms} mm"
    );
    assert!(d["converged"].as_bool().unwrap());
    assert!(!d["surface"]["quads"].as_array().unwrap().is_empty());
    // Too few markers: refused, not fitted.
    let few: Vec<_> = fit["markers"]
        .as_array()
        .unwrap()
        .iter()
        .take(3)
        .cloned()
        .collect();
    let res = app
        .admin(Method::POST, &format!("/api/v1/templates/{tid}/fit"))
        .json(&serde_json::json!({"markers": few}))
        .send()
        .await
        .unwrap();
    let p = problem(res, 422).await;
    assert!(
        p["errors"][0]["reason"].as_str().unwrap().contains("3"),
        "{p}"
    );

    let res = app
        .admin(Method::POST, "/api/v1/bundles?trial=seed%2011")
        .header("content-type", "application/zip")
        .body(archive)
        .send()
        .await
        .unwrap();
    problem(res, 409).await;
    let res = app
        .admin(Method::POST, "/api/v1/bundles")
        .header("content-type", "application/zip")
        .body("not a zip")
        .send()
        .await
        .unwrap();
    let p = problem(res, 422).await;
    assert!(
        p["errors"][0]["reason"].as_str().unwrap().contains("zip"),
        "{p}"
    );
}

/// `nodus import-bundle DIR` imports into the data directory a running server uses.
#[tokio::test]
async fn import_bundle_command() {
    let app = TestApp::spawn().await;
    let bundle = app.dir.path().join("bundle");
    synth(&bundle);
    let out = std::process::Command::new(nodus_bin())
        .arg("import-bundle")
        .arg(&bundle)
        .arg("--data-dir")
        .arg(app.dir.path().join("data"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        said.contains("2 digitizations, 9 frames, 36 masks"),
        "{said}"
    );
    let trials = json(
        app.admin(Method::GET, "/api/v1/trials")
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(trials["count"], 1);
}

/// On first start, without `--no-demo`, the demo trial appears (seeded in the background).
#[tokio::test]
async fn first_start_seeds_the_demo_trial() {
    let app = TestApp::spawn_seeded().await;
    let deadline = Instant::now() + Duration::from_secs(240);
    loop {
        let trials = json(
            app.admin(Method::GET, "/api/v1/trials")
                .send()
                .await
                .unwrap(),
        )
        .await;
        if trials["count"] == 1 {
            let t = &trials["results"][0];
            assert_eq!(t["frame_count"], 24);
            let digs = json(
                app.admin(
                    Method::GET,
                    &format!("/api/v1/trials/{}/digitizations", t["id"]),
                )
                .send()
                .await
                .unwrap(),
            )
            .await;
            assert_eq!(digs["count"], 8, "one digitization per operator");
            break;
        }
        assert!(Instant::now() < deadline, "no demo trial after 240 s");
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
}
