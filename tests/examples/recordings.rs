//! Recording figures for the README (issue 23 item 7), against the real binary:
//!
//! ```text
//! cargo run --release -p nodus-tests --example recordings -- [frames per camera, default 100]
//! ```
//!
//! 1. Three cameras, each with a 1-megapixel 12-bit packed Phantom `.cine` of the given frames
//!    (1.5 MB a frame, written by the footage crate's test writer), uploaded as the browser
//!    does: `PUT …/recording` in 8 MiB `Content-Range` chunks. Prints MB/s and the server's
//!    peak RSS while uploading (sampled every 50 ms): flat memory means it does not grow with
//!    the file.
//! 2. Digitizer frame steps: for each trial frame, the three cameras' frames fetched at once
//!    (as the digitizer's three views do), timed from the first request to the last body:
//!    p50 and p99 over the frames, cold (decoded and encoded on demand) and warm (the
//!    server's PNG cache). The browser's own cache is not involved (no `If-None-Match`).
//!
//! A measuring tool, not a test: it asserts only that every request succeeded.

#[allow(dead_code)]
#[path = "../it/support.rs"]
mod support;

#[path = "../../footage/tests/support/mod.rs"]
mod files;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use reqwest::Method;
use serde_json::json;
use support::{TestApp, json};

const SIDE: u32 = 1024;
const CHUNK: usize = 8 << 20;

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// Uploads `file` as camera `cam`'s recording in `CHUNK`-byte chunks.
async fn upload(app: &TestApp, cam: i64, file: &[u8]) {
    let total = file.len();
    let mut start = 0;
    while start < total {
        let end = (start + CHUNK).min(total);
        let res = app
            .admin(Method::PUT, &format!("/api/v1/cameras/{cam}/recording"))
            .header("content-type", "application/octet-stream")
            .header(
                "content-range",
                format!("bytes {start}-{}/{total}", end - 1),
            )
            .body(file[start..end].to_vec())
            .send()
            .await
            .unwrap();
        let want = if end == total { 201 } else { 202 };
        assert_eq!(res.status(), want, "{}", res.text().await.unwrap());
        start = end;
    }
}

/// Each frame step's time: the three cameras' frame `f` fetched at once.
async fn steps(app: &Arc<TestApp>, cams: &[i64], frames: i64) -> Vec<Duration> {
    let mut out = Vec::new();
    for f in 0..frames {
        let t = Instant::now();
        let gets = cams.iter().map(|&c| {
            let app = app.clone();
            tokio::spawn(async move {
                let res = app
                    .admin(Method::GET, &format!("/api/v1/cameras/{c}/frames/{f}"))
                    .send()
                    .await
                    .unwrap();
                assert_eq!(res.status(), 200);
                res.bytes().await.unwrap().len()
            })
        });
        for g in gets.collect::<Vec<_>>() {
            assert!(g.await.unwrap() > 0);
        }
        out.push(t.elapsed());
    }
    out.sort();
    out
}

#[tokio::main]
async fn main() {
    let frames: u32 = std::env::args()
        .nth(1)
        .map(|a| a.parse().expect("frames per camera"))
        .unwrap_or(100);
    let app = Arc::new(TestApp::spawn().await);
    let study = app
        .admin(Method::POST, "/api/v1/studies")
        .json(&json!({"name": "recordings bench"}))
        .send()
        .await
        .unwrap();
    let study = json(study).await["id"].as_i64().unwrap();
    let trial = app
        .admin(Method::POST, "/api/v1/trials")
        .json(
            &json!({"study_id": study, "name": "bench", "frame_rate_hz": 2999.5,
                      "frame_count": 0}),
        )
        .send()
        .await
        .unwrap();
    let trial = json(trial).await["id"].as_i64().unwrap();
    let spec = files::CineSpec::new(SIDE, SIDE, files::CineLayout::Packed12);
    let pictures: Vec<Vec<u16>> = (0..frames)
        .map(|i| files::pattern(SIDE, SIDE, i, 4095))
        .collect();
    let cine = spec.file(&pictures);
    drop(pictures);

    let peak = Arc::new(AtomicU64::new(0));
    let sampling = Arc::new(AtomicBool::new(true));
    let sampler = {
        let (app, peak, sampling) = (app.clone(), peak.clone(), sampling.clone());
        tokio::spawn(async move {
            while sampling.load(Ordering::Relaxed) {
                peak.fetch_max(app.rss_kib().unwrap_or(0), Ordering::Relaxed);
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        })
    };
    let idle_rss = app.rss_kib().unwrap_or(0);
    let mut cams = Vec::new();
    let t = Instant::now();
    for name in ["cam1", "cam2", "cam3"] {
        let res = app
            .admin(Method::POST, &format!("/api/v1/trials/{trial}/cameras"))
            .json(&json!({"name": name, "width_px": SIDE, "height_px": SIDE}))
            .send()
            .await
            .unwrap();
        let cam = json(res).await["id"].as_i64().unwrap();
        upload(&app, cam, &cine).await;
        cams.push(cam);
    }
    let upload_s = t.elapsed().as_secs_f64();
    sampling.store(false, Ordering::Relaxed);
    sampler.await.unwrap();
    let mb = 3.0 * cine.len() as f64 / 1e6;
    println!(
        "| Upload 3 × {frames}-frame 1-megapixel 12-bit .cine ({mb:.0} MB) in 8 MiB chunks | \
         {:.0} MB/s; server RSS {} MiB idle, peak {} MiB while uploading |",
        mb / upload_s,
        idle_rss / 1024,
        peak.load(Ordering::Relaxed) / 1024
    );
    let steps_n = i64::from(frames);
    for pass in ["cold", "warm"] {
        let s = steps(&app, &cams, steps_n).await;
        println!(
            "| Digitizer frame step, 3 cameras, {pass} ({steps_n} steps) | p50 {:.1} ms, p99 {:.1} ms |",
            percentile(&s, 0.5).as_secs_f64() * 1e3,
            percentile(&s, 0.99).as_secs_f64() * 1e3
        );
    }
}
