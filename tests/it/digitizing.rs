//! Digitizing: an operator's own digitization, batches of clicks guarded by `If-Match`, the
//! event log, state transitions and who may write.

use reqwest::Method;
use serde_json::json;

use crate::support::{TestApp, json, problem};

#[tokio::test]
async fn operators_digitize_in_guarded_batches() {
    let app = TestApp::spawn().await;
    let (_, trial_id) = app.study_and_trial().await;
    let cam = json(
        app.admin(Method::POST, &format!("/api/v1/trials/{trial_id}/cameras"))
            .json(&json!({"name": "cam1", "width_px": 1024, "height_px": 1024}))
            .send()
            .await
            .unwrap(),
    )
    .await["id"]
        .as_i64()
        .unwrap();
    let olga = app.user_with_token("olga", "operator").await;
    let otto = app.user_with_token("otto", "operator").await;
    let vera = app.user_with_token("vera", "viewer").await;

    let res = app
        .req(
            Method::POST,
            &format!("/api/v1/trials/{trial_id}/digitizations"),
            &olga,
        )
        .json(&json!({}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);
    let d = res.headers()["location"].to_str().unwrap().to_string();
    let created = json(res).await;
    assert_eq!(created["state"], "new");
    // Operators do not assign work to others, nor set blind mode.
    let res = app
        .req(
            Method::POST,
            &format!("/api/v1/trials/{trial_id}/digitizations"),
            &otto,
        )
        .json(&json!({"blind": true}))
        .send()
        .await
        .unwrap();
    problem(res, 403).await;

    let batch = json!({"upserts": [
        {"marker": "pt1", "camera_id": cam, "frame": 0, "u": 100.5, "v": 200.25},
        {"marker": "pt2", "camera_id": cam, "frame": 0, "u": 110.0, "v": 210.0},
        {"marker": "pt1", "camera_id": cam, "frame": 1, "u": 101.0, "v": 201.0}
    ]});
    let res = app
        .req(Method::PATCH, &format!("{d}/points"), &olga)
        .header("if-match", "\"v1\"")
        .json(&batch)
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    assert_eq!(res.headers()["etag"], "\"v2\"");
    assert_eq!(json(res).await["upserted"], 3);
    // A second tab still holding v1 cannot overwrite.
    let res = app
        .req(Method::PATCH, &format!("{d}/points"), &olga)
        .header("if-match", "\"v1\"")
        .json(&json!({"deletes": [{"marker": "pt1", "camera_id": cam, "frame": 0}]}))
        .send()
        .await
        .unwrap();
    problem(res, 412).await;
    let res = app
        .req(Method::PATCH, &format!("{d}/points"), &olga)
        .header("if-match", "\"v2\"")
        .json(&json!({"deletes": [{"marker": "pt2", "camera_id": cam, "frame": 0}],
                      "upserts": [{"marker": "pt1", "camera_id": cam, "frame": 0, "u": 99.0, "v": 199.0}]}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    // Others may not write; viewers may not write at all; bad cameras are named.
    for token in [&otto, &vera] {
        let res = app
            .req(Method::PATCH, &format!("{d}/points"), token)
            .json(&batch)
            .send()
            .await
            .unwrap();
        problem(res, 403).await;
    }
    let res = app
        .req(Method::PATCH, &format!("{d}/points"), &olga)
        .json(
            &json!({"upserts": [{"marker": "pt1", "camera_id": 999, "frame": 0, "u": 1, "v": 1}]}),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(
        problem(res, 422).await["errors"][0]["field"],
        "upserts[0].camera_id"
    );

    let got = json(
        app.req(
            Method::GET,
            &format!("{d}/points?frame_from=0&frame_to=0"),
            &vera,
        )
        .send()
        .await
        .unwrap(),
    )
    .await;
    assert_eq!(
        got["points"],
        json!([{"marker": "pt1", "camera_id": cam, "frame": 0, "u": 99.0, "v": 199.0}])
    );
    let summary = json(app.req(Method::GET, &d, &vera).send().await.unwrap()).await;
    assert_eq!(summary["state"], "in_progress");
    assert_eq!(summary["points"], 2);
    let events = json(
        app.req(Method::GET, &format!("{d}/events"), &vera)
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(events["count"], 2, "{events}");
    assert_eq!(events["results"][0]["payload"]["upserts"][0]["u"], 100.5);
    let later = json(
        app.req(Method::GET, &format!("{d}/events?since_version=2"), &vera)
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(later["count"], 1);

    // Completing locks the work; only an admin reopens it.
    let res = app
        .req(Method::PATCH, &d, &olga)
        .json(&json!({"state": "completed"}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    let res = app
        .req(Method::PATCH, &format!("{d}/points"), &olga)
        .json(&batch)
        .send()
        .await
        .unwrap();
    problem(res, 409).await;
    let res = app
        .req(Method::PATCH, &d, &olga)
        .json(&json!({"state": "in_progress"}))
        .send()
        .await
        .unwrap();
    problem(res, 409).await;
    let res = app
        .admin(Method::PATCH, &d)
        .json(&json!({"state": "in_progress", "blind": true}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    assert_eq!(json(res).await["blind"], true);
    // One digitization per operator and trial.
    let res = app
        .req(
            Method::POST,
            &format!("/api/v1/trials/{trial_id}/digitizations"),
            &olga,
        )
        .json(&json!({}))
        .send()
        .await
        .unwrap();
    problem(res, 409).await;
}
