//! Load figures for the README (issues 7 and 21): autosave batch throughput and latency,
//! and the end-to-end time of a reconstruction job, against the real binary.
//!
//! ```text
//! cargo run --release -p nodus-tests --example load -- [seconds per phase, default 10]
//! ```
//!
//! 1. Saturation: one operator, then twenty at once, PATCH 50-click batches (`If-Match` on
//!    the version last acknowledged) to their own digitizations as fast as the server answers,
//!    for the given time: batches per second and the p50/p99 latency of a batch. With twenty
//!    clients in a closed loop the latency is mostly the queue for SQLite's one writer.
//! 2. A 4-wing × 200-frame synthetic trial (`nodus synth --frames 200`) is imported and one
//!    operator's digitization reconstructed: time from the POST to the job's success.
//! 3. Autosave as the digitizer does it, while that reconstruction runs: twenty operators,
//!    each saving a 50-click batch every 1.5 s (the digitizer's `SAVE_EVERY_MS`, with a
//!    random phase), for the given time or until the job ends, whichever is later: the p50
//!    and p99 latency of a batch (issue 21 item 5's condition).
//!
//! This is a measuring tool, not a test: it asserts only that every request succeeded and
//! that every acknowledged click is stored.

#[allow(dead_code)]
#[path = "../it/support.rs"]
mod support;

use std::time::{Duration, Instant};

use reqwest::Method;
use serde_json::json;
use support::{TestApp, json};

/// One operator's autosaves to digitization `d` until `until`: a 50-click batch with
/// `If-Match` on the version last acknowledged, as fast as answered (`every` None) or one
/// every `every`, starting after `phase`. Returns each batch's latency and the number of
/// distinct clicks it stored.
async fn autosave(
    app: std::sync::Arc<TestApp>,
    token: String,
    d: i64,
    cam: i64,
    until: Instant,
    every: Option<Duration>,
    phase: Duration,
) -> (Vec<Duration>, i64) {
    tokio::time::sleep(phase).await;
    let mut lat = Vec::new();
    let mut version = 1;
    let mut batch = 0i64;
    let mut next = Instant::now();
    while Instant::now() < until {
        if let Some(e) = every {
            tokio::time::sleep_until(next.into()).await;
            next += e;
        }
        // Click n of this operator goes to a (marker, frame) of its own, cycling after
        // KEYS clicks through the trial's FRAMES frames and 64 marker names.
        let ups: Vec<_> = (0..50i64)
            .map(|k| {
                let n = (batch * 50 + k) % KEYS;
                json!({"marker": format!("m{}", n / FRAMES), "camera_id": cam,
                            "frame": n % FRAMES, "u": k as f64, "v": 1.5})
            })
            .collect();
        let t = Instant::now();
        let res = app
            .req(
                Method::PATCH,
                &format!("/api/v1/digitizations/{d}/points"),
                &token,
            )
            .header("if-match", format!("\"v{version}\""))
            .json(&json!({"upserts": ups}))
            .send()
            .await
            .unwrap();
        assert_eq!(res.status(), 200);
        version = json(res).await["version"].as_i64().unwrap();
        lat.push(t.elapsed());
        batch += 1;
    }
    (lat, (batch * 50).min(KEYS))
}

/// The frames of the test trial (`TestApp::study_and_trial`).
const FRAMES: i64 = 200;
/// The distinct (marker, frame) keys one operator writes before it overwrites its own.
const KEYS: i64 = 64 * FRAMES;

/// New operators, each with a digitization of `trial`: (token, digitization id).
async fn operators(app: &TestApp, trial: i64, n: usize, tag: &str) -> Vec<(String, i64)> {
    let mut who = Vec::new();
    for i in 0..n {
        let token = app.user_with_token(&format!("{tag}{i}"), "operator").await;
        let location = app.new_digitization(trial, &token).await;
        let id = location.rsplit('/').next().unwrap().parse().unwrap();
        who.push((token, id));
    }
    who
}

/// Runs `who`'s autosaves concurrently and prints their figures under `label`; checks that
/// every acknowledged click is stored.
async fn run_clients(
    app: &std::sync::Arc<TestApp>,
    label: &str,
    who: Vec<(String, i64)>,
    cam: i64,
    until: Instant,
    every: Option<Duration>,
) {
    let started = Instant::now();
    let mut tasks = Vec::new();
    let n = who.len().max(1) as u32;
    for (i, (token, d)) in who.iter().cloned().enumerate() {
        let phase = every.map_or(Duration::ZERO, |e| e * i as u32 / n);
        tasks.push(tokio::spawn(autosave(
            app.clone(),
            token,
            d,
            cam,
            until,
            every,
            phase,
        )));
    }
    let mut lat = Vec::new();
    for (t, (token, d)) in tasks.into_iter().zip(&who) {
        let (l, clicks) = t.await.unwrap();
        lat.extend(l);
        let pts = json(
            app.req(
                Method::GET,
                &format!("/api/v1/digitizations/{d}/points"),
                token,
            )
            .send()
            .await
            .unwrap(),
        )
        .await;
        let stored = pts["points"].as_array().map_or(-1, |p| p.len() as i64);
        assert_eq!(
            stored, clicks,
            "every acknowledged click of digitization {d} is stored"
        );
    }
    let wall = started.elapsed().as_secs_f64();
    lat.sort();
    let q = |p: f64| lat[((lat.len() - 1) as f64 * p).round() as usize].as_secs_f64() * 1e3;
    println!(
        "{label}: {} batches of 50 clicks in {wall:.1} s = {:.0} batches/s ({:.0} clicks/s); \
         latency p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms",
        lat.len(),
        lat.len() as f64 / wall,
        50.0 * lat.len() as f64 / wall,
        q(0.5),
        q(0.99),
        q(1.0)
    );
}

#[tokio::main]
async fn main() {
    let seconds: u64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(10);
    let app = std::sync::Arc::new(TestApp::spawn().await);
    let (_, trial) = app.study_and_trial().await;
    let cam = json(
        app.admin(Method::POST, &format!("/api/v1/trials/{trial}/cameras"))
            .json(&json!({"name": "cam1", "width_px": 1024, "height_px": 1024}))
            .send()
            .await
            .unwrap(),
    )
    .await["id"]
        .as_i64()
        .unwrap();
    for clients in [1usize, 20] {
        let who = operators(&app, trial, clients, &format!("load{clients}-")).await;
        let until = Instant::now() + Duration::from_secs(seconds);
        let label = format!("{clients:>2} client(s), closed loop");
        run_clients(&app, &label, who, cam, until, None).await;
    }

    // A 4-wing × 200-frame reconstruction.
    let work = tempfile::tempdir().unwrap();
    let dir = work.path().join("b");
    let out = std::process::Command::new(support::nodus_bin())
        .args([
            "synth",
            "--seed",
            "3",
            "--frames",
            "200",
            "--operators",
            "1",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = std::process::Command::new(support::nodus_bin())
        .args(["import-bundle", "--trial", "load200", "--data-dir"])
        .arg(app.dir.path().join("data"))
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let trials = json(
        app.admin(Method::GET, "/api/v1/trials?page_size=500")
            .send()
            .await
            .unwrap(),
    )
    .await;
    let t = trials["results"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["name"] == "load200")
        .expect("the imported trial")["id"]
        .as_i64()
        .unwrap();
    let digs = json(
        app.admin(Method::GET, &format!("/api/v1/trials/{t}/digitizations"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    let d = digs["results"][0]["id"].as_i64().unwrap();
    let who = operators(&app, trial, 20, "cadence").await;
    let started = Instant::now();
    let res = app
        .admin(
            Method::POST,
            &format!("/api/v1/digitizations/{d}/reconstructions"),
        )
        .json(&json!({}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 202);
    let job = json(res).await["id"].as_i64().unwrap();
    let clients = {
        let app = app.clone();
        let until = Instant::now() + Duration::from_secs(seconds);
        tokio::spawn(async move {
            let every = Some(Duration::from_millis(1500));
            let label = "20 clients, a batch every 1.5 s each, during the reconstruction";
            run_clients(&app, label, who, cam, until, every).await;
        })
    };
    loop {
        let j = json(
            app.admin(Method::GET, &format!("/api/v1/jobs/{job}"))
                .send()
                .await
                .unwrap(),
        )
        .await;
        match j["state"].as_str().unwrap() {
            "succeeded" => break,
            "failed" | "cancelled" => panic!("{j}"),
            _ => tokio::time::sleep(Duration::from_millis(20)).await,
        }
    }
    let took = started.elapsed().as_secs_f64();
    clients.await.unwrap();
    println!("4 wings × 200 frames: submitted → succeeded in {took:.2} s");
}
