//! Issue 19, defect 2: expensive GETs answered 408 at their timeout, but the blocking work
//! went on to its end, and concurrent ones piled up. Derived work now stops at its next check
//! once its request is gone, and runs within a budget of slots: past it a request is 503 with
//! `Retry-After`. `/healthz` shows the derived work in flight.

use std::time::{Duration, Instant};

use reqwest::Method;
use serde_json::json;

use crate::jobs::{digitizations, import_synth, reconstruction_of, submit, wait_done};
use crate::support::{TestApp, json, problem};

/// `derived_running` of `/healthz`.
async fn running(app: &TestApp) -> i64 {
    let res = app.anon(Method::GET, "/healthz").send().await.unwrap();
    assert_eq!(res.status(), 200);
    json(res).await["derived_running"].as_i64().unwrap()
}

/// Polls `/healthz` until `derived_running` is `want`; the time that took.
async fn until_running(app: &TestApp, want: i64, limit: Duration) -> Duration {
    let start = Instant::now();
    loop {
        let now = running(app).await;
        if now == want {
            return start.elapsed();
        }
        assert!(
            start.elapsed() < limit,
            "derived_running is {now}, not {want}, after {limit:?}"
        );
        tokio::time::sleep(Duration::from_millis(25)).await;
    }
}

/// With a 1 s request timeout, one derived slot, no queue and every cancellation check of a derived
/// work slowed to 400 ms (a test knob), the animated mesosurface of a 6-frame reconstruction
/// takes seconds: a second derived request meanwhile finds the slot taken and no room to wait
/// (`--derived-queue 0`) and is 503 with `Retry-After`; the first is 408 at 1 s, and its work stops within one check (without
/// cancellation it would run on for seconds, wings × frames × 400 ms). The server is then
/// idle and serves a cheap request at once.
#[tokio::test]
async fn a_timed_out_derived_file_stops_its_work_and_frees_its_slot() {
    let app = TestApp::spawn_with(&[
        "--request-timeout-s",
        "1",
        "--derived-slots",
        "1",
        "--derived-queue",
        "0",
        "--derived-step-delay-ms",
        "400",
    ])
    .await;
    let trial = import_synth(&app, "cancel", 6, 1).await;
    let did = digitizations(&app, trial).await[0]["id"].as_i64().unwrap();
    let job = submit(&app, &app.admin_token, did).await;
    let done = wait_done(&app, job["id"].as_i64().unwrap(), Duration::from_secs(300)).await;
    let rid = reconstruction_of(&app, &done).await["id"].as_i64().unwrap();
    let templates = json(
        app.admin(Method::GET, &format!("/api/v1/trials/{trial}/templates"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    let tid = templates["results"][0]["id"].as_i64().unwrap();
    let res = app
        .admin(Method::PUT, &format!("/api/v1/templates/{tid}/height-map"))
        .json(&json!({"kind": "procedural"}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    assert_eq!(running(&app).await, 0);

    let glb = format!("/api/v1/reconstructions/{rid}/mesosurface.glb");
    let slow = tokio::spawn(app.admin(Method::GET, &glb).send());
    until_running(&app, 1, Duration::from_secs(1)).await;
    let res = app
        .admin(
            Method::GET,
            &format!("/api/v1/reconstructions/{rid}/render.png?frame=0"),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 503);
    let retry = res.headers()["retry-after"].to_str().unwrap().to_string();
    assert!(retry.parse::<u64>().unwrap() > 0, "{retry}");
    problem(res, 503).await;

    let res = slow.await.unwrap().unwrap();
    problem(res, 408).await;
    // One check is 400 ms; 2 s leaves room for a loaded 2-core machine (the suite runs
    // CPU-heavy tests beside this one) and is still far below the ~10 s the work would run on
    // uncancelled (4 wings × 6 frames × 400 ms).
    let idle = until_running(&app, 0, Duration::from_secs(4)).await;
    assert!(
        idle < Duration::from_millis(2000),
        "the cancelled work ran {idle:?} past its 408"
    );
    let start = Instant::now();
    let res = app
        .admin(Method::GET, &format!("/api/v1/reconstructions/{rid}"))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    assert!(start.elapsed() < Duration::from_millis(500));
}
