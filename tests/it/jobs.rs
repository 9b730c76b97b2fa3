//! The job queue, reconstructions as jobs, their progress stream, crash safety and
//! concurrent autosaves, against the real binary.

use std::collections::HashMap;
use std::path::Path;
use std::time::{Duration, Instant};

use reqwest::Method;
use serde_json::{Value, json};

use crate::support::{TestApp, json, nodus_bin, problem};

/// A synthetic bundle written by the real `nodus synth`, imported over the API as trial
/// `name`; returns the trial id.
pub(crate) async fn import_synth(
    app: &TestApp,
    name: &str,
    frames: usize,
    operators: usize,
) -> i64 {
    let work = tempfile::tempdir().unwrap();
    let dir = work.path().join("b");
    synth(&dir, frames, operators);
    let archive = crate::bundles::zip_dir(&dir);
    let res = app
        .admin(Method::POST, &format!("/api/v1/bundles?trial={name}"))
        .header("content-type", "application/zip")
        .body(archive)
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201, "import the bundle");
    json(res).await["id"].as_i64().unwrap()
}

fn synth(dir: &Path, frames: usize, operators: usize) {
    let out = std::process::Command::new(nodus_bin())
        .args(["synth", "--seed", "5", "--frames"])
        .arg(frames.to_string())
        .arg("--operators")
        .arg(operators.to_string())
        .arg("--out")
        .arg(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The trial's digitizations, by id.
pub(crate) async fn digitizations(app: &TestApp, trial: i64) -> Vec<Value> {
    let page = json(
        app.admin(
            Method::GET,
            &format!("/api/v1/trials/{trial}/digitizations"),
        )
        .send()
        .await
        .unwrap(),
    )
    .await;
    page["results"].as_array().unwrap().clone()
}

/// A fresh API token for an existing user.
async fn token_for(app: &TestApp, user_id: i64) -> String {
    let res = app
        .admin(Method::POST, "/api/v1/tokens")
        .json(&json!({"name": "jobs test", "user_id": user_id}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);
    json(res).await["token"].as_str().unwrap().to_string()
}

/// Submits a reconstruction of `digitization` and returns the 202's job and Location.
pub(crate) async fn submit(app: &TestApp, token: &str, digitization: i64) -> Value {
    let res = app
        .req(
            Method::POST,
            &format!("/api/v1/digitizations/{digitization}/reconstructions"),
            token,
        )
        .json(&json!({}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 202, "submit a reconstruction");
    let location = res.headers()["location"].to_str().unwrap().to_string();
    let job = json(res).await;
    assert_eq!(location, format!("/api/v1/jobs/{}", job["id"]));
    job
}

pub(crate) async fn get_job(app: &TestApp, id: i64) -> Value {
    json(
        app.admin(Method::GET, &format!("/api/v1/jobs/{id}"))
            .send()
            .await
            .unwrap(),
    )
    .await
}

/// Polls a job until it reaches a final state (or `limit` passes: a failure).
pub(crate) async fn wait_done(app: &TestApp, id: i64, limit: Duration) -> Value {
    let deadline = Instant::now() + limit;
    loop {
        let job = get_job(app, id).await;
        if ["succeeded", "failed", "cancelled"].contains(&job["state"].as_str().unwrap()) {
            return job;
        }
        assert!(Instant::now() < deadline, "job {id} did not finish: {job}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// Polls a job until `pred` holds.
pub(crate) async fn wait_until(
    app: &TestApp,
    id: i64,
    limit: Duration,
    pred: impl Fn(&Value) -> bool,
) {
    let deadline = Instant::now() + limit;
    loop {
        let job = get_job(app, id).await;
        if pred(&job) {
            return;
        }
        assert!(Instant::now() < deadline, "job {id} never got there: {job}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Reads a job's event stream to its end; returns the `data` of each `job` event.
async fn sse(app: &TestApp, id: i64) -> Vec<Value> {
    let mut res = app
        .admin(Method::GET, &format!("/api/v1/jobs/{id}/events"))
        .timeout(Duration::from_secs(600))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    assert_eq!(res.headers()["content-type"], "text/event-stream");
    let mut text = String::new();
    while let Some(chunk) = res.chunk().await.unwrap() {
        text.push_str(std::str::from_utf8(&chunk).unwrap());
    }
    let mut out = Vec::new();
    for block in text.split("\n\n").filter(|b| !b.trim().is_empty()) {
        let mut event = None;
        let mut data = String::new();
        for line in block.lines() {
            if let Some(e) = line.strip_prefix("event:") {
                event = Some(e.trim().to_string());
            } else if let Some(d) = line.strip_prefix("data:") {
                data.push_str(d.trim_start());
            }
        }
        if event.as_deref() == Some("job") {
            out.push(serde_json::from_str(&data).unwrap());
        }
    }
    out
}

/// Reopens a digitization (admin), which bumps its version.
async fn reopen(app: &TestApp, digitization: i64) {
    let res = app
        .admin(
            Method::PATCH,
            &format!("/api/v1/digitizations/{digitization}"),
        )
        .json(&json!({"state": "in_progress"}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200, "reopen");
}

/// With no workers, jobs wait in the queue, across a restart too; submitting unchanged
/// inputs again returns the same job; a queued job cancels at once and a finished one
/// cannot be cancelled; roles and bad input are refused with problems. A job whose inputs
/// changed between submission and its run fails, saying what changed, instead of computing
/// something its stored versions would misdescribe.
#[tokio::test]
async fn jobs_queue_persist_and_refuse_changed_inputs() {
    let mut app = TestApp::spawn_with(&["--workers", "0"]).await;
    let trial = import_synth(&app, "queue", 2, 2).await;
    let digs = digitizations(&app, trial).await;
    let (d1, d2) = (
        digs[0]["id"].as_i64().unwrap(),
        digs[1]["id"].as_i64().unwrap(),
    );
    let op1 = token_for(&app, digs[0]["operator_id"].as_i64().unwrap()).await;
    let op2 = token_for(&app, digs[1]["operator_id"].as_i64().unwrap()).await;

    let a = submit(&app, &op1, d1).await;
    assert_eq!(a["state"], "queued");
    assert_eq!(a["kind"], "reconstruct");
    assert_eq!(a["payload"]["digitization_id"], d1);
    let again = submit(&app, &op1, d1).await;
    assert_eq!(again["id"], a["id"], "unchanged inputs: the same job");

    // Operators reconstruct only their own; viewers not at all; bad ids are named.
    let path = format!("/api/v1/digitizations/{d1}/reconstructions");
    let res = app
        .req(Method::POST, &path, &op2)
        .json(&json!({}))
        .send()
        .await
        .unwrap();
    problem(res, 403).await;
    let viewer = app.user_with_token("vic", "viewer").await;
    let res = app
        .req(Method::POST, &path, &viewer)
        .json(&json!({}))
        .send()
        .await
        .unwrap();
    problem(res, 403).await;
    let res = app
        .admin(Method::POST, "/api/v1/digitizations/99999/reconstructions")
        .json(&json!({}))
        .send()
        .await
        .unwrap();
    problem(res, 404).await;
    let res = app
        .admin(Method::POST, &path)
        .json(&json!({"calibration_id": 99999}))
        .send()
        .await
        .unwrap();
    let body = problem(res, 422).await;
    assert_eq!(body["errors"][0]["field"], "calibration_id", "{body}");
    problem(
        app.admin(Method::GET, "/api/v1/jobs/99999")
            .send()
            .await
            .unwrap(),
        404,
    )
    .await;

    // Cancel a queued job: at once. Then it has finished: 409. Others may not cancel.
    let b = submit(&app, &op2, d2).await;
    let cancel = format!("/api/v1/jobs/{}/cancel", b["id"]);
    problem(
        app.req(Method::POST, &cancel, &op1).send().await.unwrap(),
        403,
    )
    .await;
    let res = app.req(Method::POST, &cancel, &op2).send().await.unwrap();
    assert_eq!(res.status(), 202);
    assert_eq!(json(res).await["state"], "cancelled");
    problem(
        app.req(Method::POST, &cancel, &op2).send().await.unwrap(),
        409,
    )
    .await;
    // A cancelled job does not block a new submission of the same inputs.
    let b2 = submit(&app, &op2, d2).await;
    assert_ne!(b2["id"], b["id"]);
    let res = app.req(
        Method::POST,
        &format!("/api/v1/jobs/{}/cancel", b2["id"]),
        &op2,
    );
    assert_eq!(res.send().await.unwrap().status(), 202);

    // Lists filter by trial and state, newest first.
    let queued = json(
        app.admin(
            Method::GET,
            &format!("/api/v1/jobs?trial_id={trial}&state=queued"),
        )
        .send()
        .await
        .unwrap(),
    )
    .await;
    assert_eq!(queued["count"], 1, "{queued}");
    assert_eq!(queued["results"][0]["id"], a["id"]);
    let all = json(
        app.admin(Method::GET, "/api/v1/jobs?page_size=2")
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(all["count"], 3);
    assert_eq!(all["results"][0]["id"], b2["id"]);
    assert!(all["next"].as_str().unwrap().contains("page=2"));
    let res = app
        .admin(Method::GET, "/api/v1/jobs?state=sleeping")
        .send()
        .await
        .unwrap();
    problem(res, 400).await;

    // The queue survives a restart; the digitization changes while the job waits.
    reopen(&app, d1).await;
    app.restart(&["--workers", "1"]).await;
    let done = wait_done(&app, a["id"].as_i64().unwrap(), Duration::from_secs(60)).await;
    assert_eq!(done["state"], "failed", "{done}");
    let error = done["error"].as_str().unwrap();
    assert!(
        error.contains("inputs changed") && error.contains(&format!("digitization {d1}")),
        "{error}"
    );
    assert_eq!(done["attempts"], 1, "an input error is not retried");
    assert!(done["result"].is_null());
}

/// Twenty operators autosave 50-click batches to their own digitizations at once for
/// a minute (issue 7 item 5; `NODUS_TEST_LOAD_SECONDS` shortens it for local runs): no
/// answer is a 5xx, and every acknowledged click is in the database afterwards with the value
/// last acknowledged.
#[tokio::test]
async fn twenty_operators_autosaving_lose_nothing() {
    let seconds: u64 = std::env::var("NODUS_TEST_LOAD_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(60);
    let app = std::sync::Arc::new(TestApp::spawn().await);
    let (_, trial) = app.study_and_trial().await;
    // Each batch clicks 40 new frames: declare the most frames a trial may have, since clicks
    // beyond the declared count are refused (issue 19).
    let res = app
        .admin(Method::PATCH, &format!("/api/v1/trials/{trial}"))
        .json(&json!({"frame_count": 1_000_000}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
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
    let mut clients = Vec::new();
    for i in 0..20 {
        let token = app.user_with_token(&format!("op{i}"), "operator").await;
        let res = app
            .req(
                Method::POST,
                &format!("/api/v1/trials/{trial}/digitizations"),
                &token,
            )
            .json(&json!({}))
            .send()
            .await
            .unwrap();
        assert_eq!(res.status(), 201);
        let d = json(res).await["id"].as_i64().unwrap();
        clients.push((token, d));
    }
    let until = Instant::now() + Duration::from_secs(seconds);
    let mut tasks = Vec::new();
    for (i, (token, d)) in clients.into_iter().enumerate() {
        let app = app.clone();
        tasks.push(tokio::spawn(async move {
            let mut acked: HashMap<(String, i64), (f64, f64)> = HashMap::new();
            let mut version = 1;
            let mut batch = 0i64;
            while Instant::now() < until {
                // 50 clicks: 40 new, 10 that overwrite earlier ones (like a user correcting).
                let mut ups = Vec::new();
                for k in 0..50i64 {
                    let (marker, frame) = if k < 40 || batch == 0 {
                        (format!("m{}", k % 8), batch * 50 + k)
                    } else {
                        (format!("m{}", k % 8), (batch - 1) * 50 + (k - 40))
                    };
                    let (u, v) = (i as f64 + 0.25 * k as f64, batch as f64 + 0.5);
                    ups.push(((marker, frame), (u, v)));
                }
                let body = json!({"upserts": ups.iter().map(|((m, f), (u, v))| json!({
                    "marker": m, "camera_id": cam, "frame": f, "u": u, "v": v
                })).collect::<Vec<_>>()});
                let res = app
                    .req(
                        Method::PATCH,
                        &format!("/api/v1/digitizations/{d}/points"),
                        &token,
                    )
                    .header("if-match", format!("\"v{version}\""))
                    .json(&body)
                    .send()
                    .await
                    .unwrap();
                let status = res.status().as_u16();
                assert!(
                    status < 500,
                    "client {i}: {status} {}",
                    res.text().await.unwrap()
                );
                assert_eq!(status, 200, "client {i}: {}", res.text().await.unwrap());
                version = json(res).await["version"].as_i64().unwrap();
                for (k, uv) in ups {
                    acked.insert(k, uv);
                }
                batch += 1;
            }
            (d, acked)
        }));
    }
    let mut total = 0;
    for t in tasks {
        let (d, acked) = t.await.unwrap();
        let got = json(
            app.admin(Method::GET, &format!("/api/v1/digitizations/{d}/points"))
                .send()
                .await
                .unwrap(),
        )
        .await;
        let stored: HashMap<(String, i64), (f64, f64)> = got["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| {
                (
                    (
                        p["marker"].as_str().unwrap().to_string(),
                        p["frame"].as_i64().unwrap(),
                    ),
                    (p["u"].as_f64().unwrap(), p["v"].as_f64().unwrap()),
                )
            })
            .collect();
        assert_eq!(
            stored.len(),
            acked.len(),
            "digitization {d}: no extra, none lost"
        );
        for (k, uv) in &acked {
            assert_eq!(stored.get(k), Some(uv), "digitization {d}: {k:?}");
        }
        total += acked.len();
    }
    assert!(
        total > 20 * 40,
        "every client wrote more than one batch ({total} clicks)"
    );
}

/// The reconstruction a succeeded job made.
pub(crate) async fn reconstruction_of(app: &TestApp, job: &Value) -> Value {
    assert_eq!(job["state"], "succeeded", "{job}");
    let url = job["result_url"].as_str().unwrap();
    let res = app.admin(Method::GET, url).send().await.unwrap();
    assert_eq!(res.status(), 200);
    json(res).await
}

/// A reconstruction runs to its result: the event stream shows progress rising to 1 and ends
/// at `succeeded`; the reconstruction names its input versions, has fitted every wing, and
/// serves its metrics table and JSON. Submitting the unchanged inputs again returns the same
/// job; once the digitization changes, the reconstruction says it is stale and why, and a new
/// submission makes a new job.
#[tokio::test]
async fn a_reconstruction_runs_with_progress_and_goes_stale() {
    let app = TestApp::spawn().await;
    let trial = import_synth(&app, "recon", 6, 1).await;
    let d = digitizations(&app, trial).await[0].clone();
    let did = d["id"].as_i64().unwrap();
    let job = submit(&app, &app.admin_token, did).await;
    let id = job["id"].as_i64().unwrap();
    let events = sse(&app, id).await;
    assert!(events.len() >= 2, "{events:?}");
    let last = events.last().unwrap();
    assert_eq!(last["state"], "succeeded", "{last}");
    assert_eq!(last["progress"], 1.0);
    let progress: Vec<f64> = events
        .iter()
        .map(|e| e["progress"].as_f64().unwrap())
        .collect();
    assert!(
        progress.windows(2).all(|w| w[0] <= w[1]),
        "progress only rises: {progress:?}"
    );
    assert!(events.iter().any(|e| e["state"] == "running"), "{events:?}");

    let job = get_job(&app, id).await;
    let rec = reconstruction_of(&app, &job).await;
    assert_eq!(rec["job_id"], id);
    assert_eq!(rec["digitization_id"], did);
    assert_eq!(rec["stale"], false, "{rec}");
    assert_eq!(rec["inputs"]["digitization_version"], d["version"]);
    assert_eq!(rec["inputs"]["templates"].as_array().unwrap().len(), 4);
    assert_eq!(rec["inputs"]["options"]["frame_rate_hz"], 1000.0);
    let wings = rec["summary"]["wings"].as_array().unwrap();
    assert_eq!(wings.len(), 4, "{rec}");
    assert_eq!(rec["summary"]["frames"], 6);
    // The fit's λ and Huber k follow the digitization's own marker noise (README, "How the
    // fit sets λ and Huber's k").
    let noise = rec["summary"]["marker_noise_mm"].as_f64().unwrap();
    let lambda = (0.1 * (noise / (0.7 * 0.1778)).powi(2)).clamp(1e-3, 1.0);
    let fit_lambda = rec["summary"]["fit_lambda"].as_f64().unwrap();
    assert!((fit_lambda - lambda).abs() < 1e-12, "{rec}");
    let k = rec["summary"]["fit_huber_k_mm"].as_f64().unwrap();
    assert!((k - (2.795_483 * noise).max(0.25)).abs() < 1e-12, "{rec}");
    for w in wings {
        assert!(w["frames_fitted"].as_u64().unwrap() >= 1, "{w}");
    }
    let rid = rec["id"].as_i64().unwrap();
    let csv = app
        .admin(
            Method::GET,
            &format!("/api/v1/reconstructions/{rid}/metrics.csv"),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(csv.status(), 200);
    let csv = csv.text().await.unwrap();
    let measured: u64 = wings
        .iter()
        .map(|w| w["frames_measured"].as_u64().unwrap())
        .sum();
    assert!(
        measured >= 1 && csv.lines().count() as u64 > measured,
        "{csv}"
    );
    let full = json(
        app.admin(
            Method::GET,
            &format!("/api/v1/reconstructions/{rid}/reconstruction.json"),
        )
        .send()
        .await
        .unwrap(),
    )
    .await;
    assert_eq!(full["schema"], "nodus-reconstruction/1");
    assert_eq!(full["wings"].as_array().unwrap().len(), 4);

    // Unchanged inputs: the same job, and no second reconstruction.
    assert_eq!(submit(&app, &app.admin_token, did).await["id"], id);
    // A changed digitization makes the result stale, and a new submission a new job.
    reopen(&app, did).await;
    let rec = json(
        app.admin(Method::GET, &format!("/api/v1/reconstructions/{rid}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(rec["stale"], true, "{rec}");
    let reasons = rec["stale_reasons"].to_string();
    assert!(
        reasons.contains(&format!("digitization {did}")),
        "{reasons}"
    );
    let again = submit(&app, &app.admin_token, did).await;
    assert_ne!(again["id"], id);
    let done = wait_done(
        &app,
        again["id"].as_i64().unwrap(),
        Duration::from_secs(300),
    )
    .await;
    let newer = reconstruction_of(&app, &done).await;
    assert_eq!(newer["stale"], false);
    let list = json(
        app.admin(
            Method::GET,
            &format!("/api/v1/trials/{trial}/reconstructions"),
        )
        .send()
        .await
        .unwrap(),
    )
    .await;
    assert_eq!(list["count"], 2);
}

/// Crash safety: the server is killed (SIGKILL) while a reconstruction runs. No result row
/// exists afterwards; the restarted server runs the job again from the start, and it
/// completes exactly once, with a result byte-identical to an uninterrupted run of the same
/// inputs (the same bundle imported as a second trial). A running job is cancelled at its
/// next step and leaves no result.
///
/// Jobs are slowed with the test-only `--job-step-delay-ms` so that the kill lands mid-run.
#[tokio::test]
async fn a_killed_server_completes_its_job_exactly_once() {
    let slow = ["--job-step-delay-ms", "60"];
    let mut app = TestApp::spawn_with(&slow).await;
    let crash = import_synth(&app, "crash", 6, 2).await;
    let calm = import_synth(&app, "calm", 6, 1).await;
    let digs = digitizations(&app, crash).await;
    let (d1, d2) = (
        digs[0]["id"].as_i64().unwrap(),
        digs[1]["id"].as_i64().unwrap(),
    );
    let job = submit(&app, &app.admin_token, d1).await["id"]
        .as_i64()
        .unwrap();
    wait_until(&app, job, Duration::from_secs(120), |j| {
        j["state"] == "running" && j["progress"].as_f64().unwrap() > 0.3
    })
    .await;
    app.restart(&slow).await;
    let list = |trial: i64| {
        let app = &app;
        async move {
            json(
                app.admin(
                    Method::GET,
                    &format!("/api/v1/trials/{trial}/reconstructions"),
                )
                .send()
                .await
                .unwrap(),
            )
            .await
        }
    };
    let before = get_job(&app, job).await;
    assert_ne!(
        before["state"], "succeeded",
        "the kill landed after the end: {before}"
    );
    assert_eq!(list(crash).await["count"], 0, "no partial result");
    let calm_d = digitizations(&app, calm).await[0]["id"].as_i64().unwrap();
    let calm_job = submit(&app, &app.admin_token, calm_d).await["id"]
        .as_i64()
        .unwrap();

    let done = wait_done(&app, job, Duration::from_secs(300)).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    assert_eq!(
        done["attempts"], 2,
        "one lost attempt, one complete: {done}"
    );
    let recs = list(crash).await;
    assert_eq!(recs["count"], 1, "exactly one result: {recs}");
    assert_eq!(recs["results"][0]["job_id"], job);
    let calm_done = wait_done(&app, calm_job, Duration::from_secs(300)).await;
    assert_eq!(calm_done["attempts"], 1);
    let calm_rec = reconstruction_of(&app, &calm_done).await;
    assert_eq!(
        recs["results"][0]["result_sha256"], calm_rec["result_sha256"],
        "the recovered run computed the same result"
    );

    // Cancel a running job.
    let c = submit(&app, &app.admin_token, d2).await["id"]
        .as_i64()
        .unwrap();
    wait_until(&app, c, Duration::from_secs(120), |j| {
        j["state"] == "running" && j["progress"].as_f64().unwrap() > 0.1
    })
    .await;
    let res = app
        .admin(Method::POST, &format!("/api/v1/jobs/{c}/cancel"))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 202);
    let asked = json(res).await;
    assert!(
        asked["cancel_requested"] == true || asked["state"] == "cancelled",
        "{asked}"
    );
    let events = sse(&app, c).await;
    assert_eq!(events.last().unwrap()["state"], "cancelled", "{events:?}");
    assert!(get_job(&app, c).await["result"].is_null());
    assert_eq!(
        list(crash).await["count"],
        1,
        "a cancelled job leaves no result"
    );
}

/// Rows of a CSV with a header, as maps from column name to text.
fn csv_rows(text: &str) -> Vec<HashMap<String, String>> {
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(String::from))
                .collect()
        })
        .collect()
}

async fn text(app: &TestApp, path: &str) -> String {
    let res = app.admin(Method::GET, path).send().await.unwrap();
    assert_eq!(res.status(), 200, "{path}");
    res.text().await.unwrap()
}

/// Three operators' reconstructions pool into an aggregate whose every twist mean is the
/// mean of the three reconstructions' own twist values for that cut (the aggregate pools
/// exactly the reconstructions it names); resubmitting returns the same job; too few
/// reconstructions is a 422 naming `reconstruction_ids`.
#[tokio::test]
async fn operators_reconstructions_pool_into_an_aggregate() {
    let app = TestApp::spawn_with(&["--workers", "2"]).await;
    let trial = import_synth(&app, "pool", 3, 3).await;
    let path = format!("/api/v1/trials/{trial}/aggregates");
    let res = app
        .admin(Method::POST, &path)
        .json(&json!({}))
        .send()
        .await
        .unwrap();
    let body = problem(res, 422).await;
    assert_eq!(body["errors"][0]["field"], "reconstruction_ids");
    let mut recs = Vec::new();
    for d in digitizations(&app, trial).await {
        let job = submit(&app, &app.admin_token, d["id"].as_i64().unwrap()).await;
        recs.push(job["id"].as_i64().unwrap());
    }
    let mut rec_ids = Vec::new();
    for job in recs {
        let done = wait_done(&app, job, Duration::from_secs(300)).await;
        rec_ids.push(reconstruction_of(&app, &done).await["id"].as_i64().unwrap());
    }
    // With two workers the reconstructions finish, and get their ids, in either order.
    rec_ids.sort_unstable();
    let res = app
        .admin(Method::POST, &path)
        .json(&json!({}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 202);
    let job = json(res).await;
    assert_eq!(job["kind"], "aggregate");
    let again = app
        .admin(Method::POST, &path)
        .json(&json!({}))
        .send()
        .await
        .unwrap();
    assert_eq!(json(again).await["id"], job["id"]);
    let done = wait_done(&app, job["id"].as_i64().unwrap(), Duration::from_secs(300)).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    let agg = json(
        app.admin(Method::GET, done["result_url"].as_str().unwrap())
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(agg["reconstruction_ids"], json!(rec_ids));
    assert_eq!(agg["operators"].as_array().unwrap().len(), 3);
    assert_eq!(agg["click_spread"], true);
    let aid = agg["id"].as_i64().unwrap();

    let pooled = csv_rows(&text(&app, &format!("/api/v1/aggregates/{aid}/metrics.csv")).await);
    let own: Vec<Vec<HashMap<String, String>>> = {
        let mut v = Vec::new();
        for r in &rec_ids {
            v.push(csv_rows(
                &text(&app, &format!("/api/v1/reconstructions/{r}/metrics.csv")).await,
            ));
        }
        v
    };
    let same = |a: &HashMap<String, String>, b: &HashMap<String, String>| {
        ["wing", "frame", "direction"]
            .iter()
            .all(|k| a[*k] == b[*k])
            && (a["cut"].parse::<f64>().unwrap() - b["cut"].parse::<f64>().unwrap()).abs() < 1e-6
    };
    let mut checked = 0;
    for row in pooled
        .iter()
        .filter(|r| r["metric"] == "twist_deg" && r["n"] == "3")
    {
        let values: Vec<f64> = own
            .iter()
            .map(|rows| {
                let r = rows
                    .iter()
                    .find(|r| same(r, row))
                    .expect("each operator has the cut");
                r["twist_deg"].parse::<f64>().unwrap()
            })
            .collect();
        let mean = values.iter().sum::<f64>() / 3.0;
        // Both tables print their numbers with at least 6 significant decimals, so the mean
        // recomputed from printed values agrees to better than 1e-5°.
        let got: f64 = row["mean"].parse().unwrap();
        assert!(
            (got - mean).abs() < 1e-5,
            "{row:?}: {got} vs {mean} from {values:?}"
        );
        checked += 1;
    }
    assert!(checked > 10, "{checked} pooled twist values checked");
    let markers = text(&app, &format!("/api/v1/aggregates/{aid}/markers.csv")).await;
    assert!(markers.lines().count() > 1);
}
