//! Studies, trials and cameras: create, read, update, delete, lists, ETags and conflicts.

use reqwest::Method;
use serde_json::json;

use crate::support::{TestApp, json, problem};

/// A trial round-trips every field, defaults what was omitted, and answers 201 with a
/// `Location` that reads it back with its `ETag`.
#[tokio::test]
async fn trials_round_trip() {
    let app = TestApp::spawn().await;
    let (study_id, _) = app.study_and_trial().await;
    let res = app
        .admin(Method::POST, "/api/v1/trials")
        .json(&json!({
            "study_id": study_id, "name": "flight 2", "species": "Erythemis simplicicollis",
            "frame_rate_hz": 1000.0, "frame_count": 1200, "image_convention": "lower-left-1",
            "up_axis": "+Y", "notes": "hind-wing markers re-inked"
        }))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);
    let location = res.headers()["location"].to_str().unwrap().to_string();
    assert_eq!(res.headers()["etag"], "\"v1\"");
    let created = json(res).await;
    assert_eq!(location, format!("/api/v1/trials/{}", created["id"]));

    let res = app.admin(Method::GET, &location).send().await.unwrap();
    assert_eq!(res.status(), 200);
    assert_eq!(res.headers()["etag"], "\"v1\"");
    let got = json(res).await;
    assert_eq!(got, created);
    assert_eq!(got["image_convention"], "lower-left-1");
    assert_eq!(got["up_axis"], "+Y");
    assert_eq!(got["frame_count"], 1200);
    assert_eq!(got["frame_rate_hz"], 1000.0);

    let res = app
        .admin(Method::POST, "/api/v1/trials")
        .json(&json!({"study_id": study_id, "name": "defaults", "frame_rate_hz": 500}))
        .send()
        .await
        .unwrap();
    let defaults = json(res).await;
    assert_eq!(defaults["image_convention"], "upper-left-0");
    assert_eq!(defaults["up_axis"], "+Z");
    assert_eq!(defaults["frame_count"], 0);
}

/// PATCH changes only the fields sent, bumps the version, and honours `If-Match`: the
/// current ETag passes, a stale one is 412 and changes nothing.
#[tokio::test]
async fn updates_honour_if_match() {
    let app = TestApp::spawn().await;
    let (_, trial_id) = app.study_and_trial().await;
    let path = format!("/api/v1/trials/{trial_id}");
    let res = app
        .admin(Method::PATCH, &path)
        .header("if-match", "\"v1\"")
        .json(&json!({"notes": "wind 0.2 m/s"}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    assert_eq!(res.headers()["etag"], "\"v2\"");
    let body = json(res).await;
    assert_eq!(body["notes"], "wind 0.2 m/s");
    assert_eq!(body["name"], "flight 1", "unsent fields stay");
    assert_eq!(body["version"], 2);

    let res = app
        .admin(Method::PATCH, &path)
        .header("if-match", "\"v1\"")
        .json(&json!({"notes": "lost update"}))
        .send()
        .await
        .unwrap();
    let p = problem(res, 412).await;
    assert!(p["detail"].as_str().unwrap().contains("\"v2\""), "{p}");
    let res = app
        .admin(Method::DELETE, &path)
        .header("if-match", "\"v7\"")
        .send()
        .await
        .unwrap();
    problem(res, 412).await;
    let now = json(app.admin(Method::GET, &path).send().await.unwrap()).await;
    assert_eq!(now["notes"], "wind 0.2 m/s");
    let res = app
        .admin(Method::PATCH, &path)
        .header("if-match", "*")
        .json(&json!({"frame_rate_hz": 2000}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
}

/// Deletes that would orphan data are refused with 409 naming what is attached; after the
/// children are gone the parent goes too.
#[tokio::test]
async fn deletes_refuse_to_orphan() {
    let app = TestApp::spawn().await;
    let (study_id, trial_id) = app.study_and_trial().await;
    let res = app
        .admin(Method::POST, &format!("/api/v1/trials/{trial_id}/cameras"))
        .json(&json!({"name": "cam1", "width_px": 1024, "height_px": 1024}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);
    let camera = res.headers()["location"].to_str().unwrap().to_string();

    let res = app
        .admin(Method::DELETE, &format!("/api/v1/studies/{study_id}"))
        .send()
        .await
        .unwrap();
    let p = problem(res, 409).await;
    assert!(p["detail"].as_str().unwrap().contains("1 trial"), "{p}");
    let res = app
        .admin(Method::DELETE, &format!("/api/v1/trials/{trial_id}"))
        .send()
        .await
        .unwrap();
    let p = problem(res, 409).await;
    assert!(p["detail"].as_str().unwrap().contains("camera"), "{p}");

    for path in [
        camera.clone(),
        format!("/api/v1/trials/{trial_id}"),
        format!("/api/v1/studies/{study_id}"),
    ] {
        let res = app.admin(Method::DELETE, &path).send().await.unwrap();
        assert_eq!(res.status(), 204, "DELETE {path}");
        let res = app.admin(Method::GET, &path).send().await.unwrap();
        problem(res, 404).await;
    }
}

/// Names are unique where the schema says so: 409, not 500.
#[tokio::test]
async fn duplicates_are_conflicts() {
    let app = TestApp::spawn().await;
    let (study_id, trial_id) = app.study_and_trial().await;
    let res = app
        .admin(Method::POST, "/api/v1/studies")
        .json(&json!({"name": "Erythemis 2026"}))
        .send()
        .await
        .unwrap();
    problem(res, 409).await;
    let res = app
        .admin(Method::POST, "/api/v1/trials")
        .json(&json!({"study_id": study_id, "name": "flight 1", "frame_rate_hz": 1000}))
        .send()
        .await
        .unwrap();
    problem(res, 409).await;
    let cam = json!({"name": "cam1", "width_px": 1024, "height_px": 1024});
    let path = format!("/api/v1/trials/{trial_id}/cameras");
    assert_eq!(
        app.admin(Method::POST, &path)
            .json(&cam)
            .send()
            .await
            .unwrap()
            .status(),
        201
    );
    let res = app
        .admin(Method::POST, &path)
        .json(&cam)
        .send()
        .await
        .unwrap();
    problem(res, 409).await;
}

/// Lists are paginated as `{count, next, previous, results}`, with links that keep filters.
#[tokio::test]
async fn lists_paginate() {
    let app = TestApp::spawn().await;
    let (study_id, trial_id) = app.study_and_trial().await;
    for i in 2..=7 {
        let res = app
            .admin(Method::POST, "/api/v1/trials")
            .json(&json!({"study_id": study_id, "name": format!("flight {i}"), "frame_rate_hz": 1000}))
            .send()
            .await
            .unwrap();
        assert_eq!(res.status(), 201);
    }
    let page = |q: String| {
        let app = &app;
        async move {
            let res = app
                .admin(Method::GET, &format!("/api/v1/trials?{q}"))
                .send()
                .await
                .unwrap();
            assert_eq!(res.status(), 200, "{q}");
            json(res).await
        }
    };
    let first = page(format!("study_id={study_id}&page_size=3")).await;
    assert_eq!(first["count"], 7);
    assert_eq!(first["results"].as_array().unwrap().len(), 3);
    assert_eq!(first["results"][0]["id"], trial_id);
    assert!(first["previous"].is_null());
    let next = first["next"].as_str().unwrap();
    assert_eq!(
        next,
        format!("/api/v1/trials?study_id={study_id}&page=2&page_size=3")
    );
    let third = page(format!("study_id={study_id}&page=3&page_size=3")).await;
    assert_eq!(third["results"].as_array().unwrap().len(), 1);
    assert!(third["next"].is_null());
    assert!(third["previous"].as_str().unwrap().contains("page=2"));
    let beyond = page("page=9&page_size=3".into()).await;
    assert_eq!(beyond["results"].as_array().unwrap().len(), 0);
    assert_eq!(beyond["count"], 7);
    let other = page("study_id=999".into()).await;
    assert_eq!(other["count"], 0);
    for bad in [
        "page=0",
        "page_size=0",
        "page_size=501",
        "page=-1",
        "page=abc",
        "study_id=x",
    ] {
        let res = app
            .admin(Method::GET, &format!("/api/v1/trials?{bad}"))
            .send()
            .await
            .unwrap();
        problem(res, 400).await;
    }
}
