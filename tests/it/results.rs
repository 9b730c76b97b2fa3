//! What a finished reconstruction shows over HTTP: its figures (SVG and PNG, cached with
//! strong ETags), its surfaces as binary glTF (deformable or a rigid baseline), and its
//! accuracy against the trial's expert masks (per view, Table 2, Fig 4 images).

use std::time::Duration;

use reqwest::Method;
use serde_json::{Value, json};

use crate::jobs::{digitizations, import_synth, reconstruction_of, submit, wait_done};
use crate::support::{TestApp, json as body_json, problem};

async fn get(app: &TestApp, path: &str) -> reqwest::Response {
    app.admin(Method::GET, path).send().await.unwrap()
}

/// `(width, height)` from a PNG's IHDR chunk.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "a PNG");
    let be = |i: usize| u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap());
    (be(16), be(20))
}

/// A reconstruction of a synthetic trial (24 frames: one wing-beat at the synthetic
/// 1000 fps) serves Figs 6–9 for each wing, glTF of each surface kind, and its accuracy.
#[tokio::test]
async fn a_reconstruction_serves_figures_surfaces_and_accuracy() {
    let app = TestApp::spawn().await;
    let trial = import_synth(&app, "results", 24, 2).await;
    let mut jobs = Vec::new();
    for d in digitizations(&app, trial).await {
        jobs.push(submit(&app, &app.admin_token, d["id"].as_i64().unwrap()).await);
    }
    let mut recs = Vec::new();
    for job in &jobs {
        let done = wait_done(&app, job["id"].as_i64().unwrap(), Duration::from_secs(600)).await;
        recs.push(reconstruction_of(&app, &done).await);
    }
    let rec = recs[0].clone();
    let base = format!("/api/v1/reconstructions/{}", rec["id"]);
    let wing = rec["inputs"]["templates"][0]["name"]
        .as_str()
        .unwrap()
        .to_string();

    // Figures: SVG and PNG of each, the same ETag again answers 304.
    for fig in ["fig6", "fig7", "fig8", "fig9"] {
        let res = get(&app, &format!("{base}/figures/{fig}.svg?wing={wing}")).await;
        assert_eq!(res.status(), 200, "{fig}.svg");
        assert_eq!(res.headers()["content-type"], "image/svg+xml");
        let etag = res.headers()["etag"].to_str().unwrap().to_string();
        let svg = res.text().await.unwrap();
        assert!(svg.contains("<svg"), "{fig} is SVG");
        assert!(svg.contains(&wing), "{fig} names the wing");
        let again = app
            .admin(
                Method::GET,
                &format!("{base}/figures/{fig}.svg?wing={wing}"),
            )
            .header("if-none-match", &etag)
            .send()
            .await
            .unwrap();
        assert_eq!(again.status(), 304, "{fig}.svg revalidated");
        let png = get(&app, &format!("{base}/figures/{fig}.png?wing={wing}")).await;
        assert_eq!(png.status(), 200, "{fig}.png");
        let (w, h) = png_size(&png.bytes().await.unwrap());
        assert!(w >= 1000 && h >= 600, "{fig}.png is {w}×{h}");
    }
    problem(
        get(&app, &format!("{base}/figures/fig5.svg?wing={wing}")).await,
        404,
    )
    .await;
    problem(
        get(&app, &format!("{base}/figures/fig7.svg?wing=nope")).await,
        404,
    )
    .await;
    problem(get(&app, &format!("{base}/figures/fig7.svg")).await, 400).await;

    // Surfaces: glTF 2.0 binaries; a rigid baseline is a different surface.
    let mut files = Vec::new();
    for baseline in ["deformable", "paper", "best-fit"] {
        let res = get(&app, &format!("{base}/wings.glb?baseline={baseline}")).await;
        assert_eq!(res.status(), 200, "{baseline}");
        assert_eq!(res.headers()["content-type"], "model/gltf-binary");
        let bytes = res.bytes().await.unwrap();
        assert_eq!(&bytes[..4], b"glTF");
        assert_eq!(u32::from_le_bytes(bytes[4..8].try_into().unwrap()), 2);
        assert_eq!(
            u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize,
            bytes.len(),
            "GLB length header"
        );
        files.push(bytes);
    }
    assert_ne!(files[0], files[1]);
    assert_ne!(files[0], files[2]);
    problem(
        get(&app, &format!("{base}/wings.glb?baseline=soft")).await,
        400,
    )
    .await;

    // Accuracy against the bundle's masks (drawn from the true surfaces).
    let res = get(&app, &format!("{base}/accuracy")).await;
    assert_eq!(res.status(), 200);
    let acc: Value = body_json(res).await;
    let masks = acc["masks"].as_u64().unwrap();
    assert!(masks > 0, "the bundle has masks");
    let views = acc["views"].as_array().unwrap();
    assert!(
        views.len() as u64 >= masks,
        "every mask scored at least once"
    );
    for v in views {
        let (tp, fp, fneg) = (
            v["true_positive"].as_f64().unwrap(),
            v["false_positive"].as_f64().unwrap(),
            v["false_negative"].as_f64().unwrap(),
        );
        if let Some(a) = v["accuracy"].as_f64() {
            assert!(
                (a - tp / (tp + fp + fneg)).abs() < 1e-12,
                "a_t = TP/(TP+FP+FN)"
            );
        }
    }
    let table = acc["table2"].as_array().unwrap();
    let mean_of = |w: &str, m: &str| {
        table
            .iter()
            .find(|r| r["wing"] == w && r["method"] == m)
            .and_then(|r| r["mean"].as_f64())
    };
    for r in table {
        eprintln!(
            "Table 2: {} {}: {:.4} ± {:.4} over {} frames ({} views counted, {} edge-on)",
            r["wing"],
            r["method"],
            r["mean"].as_f64().unwrap_or(f64::NAN),
            r["sd"].as_f64().unwrap_or(f64::NAN),
            r["frames"],
            r["views_counted"],
            r["views_flagged"]
        );
    }
    let deformable = mean_of(&wing, "deformable").expect("deformable row");
    // The synthetic template covers ≈ 93 % of the true outline (recon's accuracy tests), and
    // this operator's clicks carry noise, bias and gross errors: a sound fit scores well above
    // 0.8; a misplaced projection (wrong convention or frame) would score far below.
    assert!(
        deformable > 0.8,
        "deformable a_t {deformable}; table {table:?}"
    );
    let csv = get(&app, &format!("{base}/accuracy.csv"))
        .await
        .text()
        .await
        .unwrap();
    assert!(csv.starts_with("wing,camera_id,frame,method,true_positive_px"));
    assert_eq!(csv.lines().count(), views.len() + 1);

    // A Fig 4 image of one scored view, at the camera's size.
    let v = &views[0];
    let res = get(
        &app,
        &format!(
            "{base}/classification.png?wing={}&camera_id={}&frame={}",
            v["wing"].as_str().unwrap(),
            v["camera_id"],
            v["frame"]
        ),
    )
    .await;
    assert_eq!(res.status(), 200);
    assert_eq!(png_size(&res.bytes().await.unwrap()), (1024, 1024));

    // A camera with a frame offset: trial frame G shows its camera frame G + 3, so in a
    // reconstruction made with that offset a mask traced on camera frame n + 3 belongs to
    // trial frame n and scores exactly what the same mask on camera frame n scored without
    // it; with 3.25 (camera frame G + 3 shows time G − 0.25, DLTdv rounding) it is scored
    // against the surface interpolated between frames n − 1 and n.
    let v0 = views
        .iter()
        .find(|x| x["frame"].as_i64().unwrap() > 0 && x["method"] == "deformable")
        .expect("a mask after the first frame");
    let (w0, c0, n0) = (
        v0["wing"].as_str().unwrap().to_owned(),
        v0["camera_id"].as_i64().unwrap(),
        v0["frame"].as_i64().unwrap(),
    );
    let same = |a: &Value, b: &Value| {
        [
            "method",
            "true_positive",
            "false_positive",
            "false_negative",
        ]
        .iter()
        .all(|k| a[k] == b[k])
    };
    let mask_png = get(
        &app,
        &format!("/api/v1/cameras/{c0}/frames/{n0}/masks/{w0}"),
    )
    .await
    .bytes()
    .await
    .unwrap();
    let res = app
        .admin(
            Method::PUT,
            &format!("/api/v1/cameras/{c0}/frames/{}/masks/{w0}", n0 + 3),
        )
        .header("content-type", "image/png")
        .body(mask_png.to_vec())
        .send()
        .await
        .unwrap();
    assert!(res.status().is_success(), "mask copied: {}", res.status());
    let set_offset = |o: f64| {
        app.admin(Method::PUT, &format!("/api/v1/cameras/{c0}/frame-offset"))
            .json(&json!({"offset_frames": o}))
            .send()
    };
    // A reconstruction keeps the offsets it was made with: the offset makes it stale, and a
    // new one uses it.
    let digitization = rec["inputs"]["digitization_id"].as_i64().unwrap();
    let redo = |o: f64| {
        let app = &app;
        let set_offset = &set_offset;
        async move {
            assert_eq!(set_offset(o).await.unwrap().status(), 200);
            let job = submit(app, &app.admin_token, digitization).await;
            let done = wait_done(app, job["id"].as_i64().unwrap(), Duration::from_secs(600)).await;
            let r = reconstruction_of(app, &done).await;
            format!("/api/v1/reconstructions/{}", r["id"])
        }
    };
    let base3 = redo(3.0).await;
    let old = body_json(get(&app, &base).await).await;
    assert_eq!(old["stale"], true, "{old}");
    assert!(
        old["stale_reasons"]
            .to_string()
            .contains("frame offsets are [")
            && old["stale_reasons"].to_string().contains("were none"),
        "{}",
        old["stale_reasons"]
    );
    let shifted: Value = body_json(get(&app, &format!("{base3}/accuracy")).await).await;
    let originals: Vec<&Value> = views
        .iter()
        .filter(|x| x["wing"] == w0.as_str() && x["camera_id"] == c0 && x["frame"] == n0)
        .collect();
    let moved: Vec<&Value> = shifted["views"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|x| x["wing"] == w0.as_str() && x["camera_id"] == c0 && x["frame"] == n0)
        .collect();
    assert_eq!(moved.len(), originals.len(), "{moved:?}");
    for m in &moved {
        assert_eq!(m["camera_frame"], n0 + 3);
        assert_eq!(m["time_frames"].as_f64(), Some(n0 as f64));
        assert!(originals.iter().any(|o| same(o, m)), "{m} vs {originals:?}");
    }
    let base325 = redo(3.25).await;
    let half: Value = body_json(get(&app, &format!("{base325}/accuracy")).await).await;
    let between: Vec<&Value> = half["views"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|x| x["wing"] == w0.as_str() && x["camera_id"] == c0 && x["frame"] == n0)
        .collect();
    assert!(!between.is_empty(), "scored at time {}", n0 as f64 - 0.25);
    eprintln!(
        "mask of {w0}, camera {c0}, frame {n0}: {} at its own time, {} a quarter frame earlier",
        moved[0]["accuracy"], between[0]["accuracy"]
    );
    for b in &between {
        assert_eq!(b["camera_frame"], n0 + 3);
        assert_eq!(b["time_frames"].as_f64(), Some(n0 as f64 - 0.25));
        assert!(b["accuracy"].as_f64().unwrap() > 0.5, "{b}");
    }
    assert_eq!(set_offset(0.0).await.unwrap().status(), 200);

    // The two operators' aggregate: Fig 8 with ± s.d. error bars (the single reconstruction's
    // Fig 8 has none), and its PNG.
    let res = app
        .admin(Method::POST, &format!("/api/v1/trials/{trial}/aggregates"))
        .json(&json!({}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 202);
    let job = body_json(res).await;
    let done = wait_done(&app, job["id"].as_i64().unwrap(), Duration::from_secs(300)).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    let aid = done["result"]["aggregate_id"]
        .as_i64()
        .expect("aggregate id");
    let agg_svg = get(
        &app,
        &format!("/api/v1/aggregates/{aid}/figures/fig8.svg?wing={wing}"),
    )
    .await;
    assert_eq!(agg_svg.status(), 200);
    let agg_svg = agg_svg.text().await.unwrap();
    let single = get(&app, &format!("{base}/figures/fig8.svg?wing={wing}"))
        .await
        .text()
        .await
        .unwrap();
    assert!(
        agg_svg.contains("across 2 operators"),
        "the caption names the operators"
    );
    assert!(
        agg_svg.matches("<line").count() > single.matches("<line").count(),
        "error bars add lines"
    );
    let png = get(
        &app,
        &format!("/api/v1/aggregates/{aid}/figures/fig7.png?wing={wing}"),
    )
    .await;
    assert_eq!(png.status(), 200);
    png_size(&png.bytes().await.unwrap());
    problem(
        get(
            &app,
            &format!("/api/v1/aggregates/{aid}/figures/fig9.svg?wing={wing}"),
        )
        .await,
        404,
    )
    .await;

    // Once its template changes, a figure not made yet cannot be reproduced: 409.
    let t = &rec["inputs"]["templates"][1];
    let tid = t["id"].as_i64().unwrap();
    let current = body_json(get(&app, &format!("/api/v1/templates/{tid}")).await).await;
    let res = app
        .admin(Method::PUT, &format!("/api/v1/templates/{tid}"))
        .header("if-match", format!("\"v{}\"", current["version"]))
        .json(&json!({"template": current["template"]}))
        .send()
        .await
        .unwrap();
    assert!(
        res.status().is_success(),
        "template updated: {}",
        res.status()
    );
    let res = get(
        &app,
        &format!(
            "{base}/figures/fig8.svg?wing={}",
            t["name"].as_str().unwrap()
        ),
    )
    .await;
    let p = problem(res, 409).await;
    assert!(
        p["detail"].as_str().unwrap().contains("reconstruct again"),
        "{p}"
    );
}
