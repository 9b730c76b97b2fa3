//! Bad input of every kind gets a 4xx problem with a useful message, never a 500.

use reqwest::Method;
use serde_json::json;

use crate::support::{TestApp, json, problem};

/// Malformed JSON is 400; wrong types, missing and unknown fields are 422 naming the field.
#[tokio::test]
async fn bodies_are_checked_field_by_field() {
    let app = TestApp::spawn().await;
    let (study_id, _) = app.study_and_trial().await;
    let res = app
        .admin(Method::POST, "/api/v1/trials")
        .header("content-type", "application/json")
        .body("{not json")
        .send()
        .await
        .unwrap();
    let p = problem(res, 400).await;
    assert!(p["detail"].as_str().unwrap().contains("malformed JSON"));

    let cases = [
        (
            json!({"study_id": study_id, "name": "x", "frame_rate_hz": "fast"}),
            "frame_rate_hz",
        ),
        (json!({"study_id": study_id, "name": "x"}), "frame_rate_hz"),
        (
            json!({"study_id": study_id, "name": "x", "frame_rate_hz": 1, "colour": "red"}),
            "colour",
        ),
        (
            json!({"study_id": study_id, "name": "x", "frame_rate_hz": 1, "up_axis": "up"}),
            "up_axis",
        ),
        (
            json!({"study_id": study_id, "name": " ", "frame_rate_hz": 1}),
            "name",
        ),
        (
            json!({"study_id": study_id, "name": "x", "frame_rate_hz": -5}),
            "frame_rate_hz",
        ),
        (
            json!({"study_id": study_id, "name": "x", "frame_rate_hz": 1, "frame_count": -1}),
            "frame_count",
        ),
        (
            json!({"study_id": 424242, "name": "x", "frame_rate_hz": 1}),
            "study_id",
        ),
    ];
    for (body, field) in cases {
        let res = app
            .admin(Method::POST, "/api/v1/trials")
            .json(&body)
            .send()
            .await
            .unwrap();
        let p = problem(res, 422).await;
        let errors = p["errors"]
            .as_array()
            .unwrap_or_else(|| panic!("no errors in {p}"));
        assert_eq!(errors[0]["field"], field, "{body} → {p}");
        assert!(!errors[0]["reason"].as_str().unwrap().is_empty());
    }
    let res = app
        .admin(Method::POST, "/api/v1/trials")
        .json(&json!("a string"))
        .send()
        .await
        .unwrap();
    assert_eq!(problem(res, 422).await["errors"][0]["field"], "body");
    // Several invalid fields are reported together.
    let res = app
        .admin(Method::POST, &format!("/api/v1/trials/{study_id}/cameras"))
        .json(&json!({"name": "", "width_px": 0, "height_px": 70000}))
        .send()
        .await
        .unwrap();
    let p = problem(res, 422).await;
    let fields: Vec<&str> = p["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["field"].as_str().unwrap())
        .collect();
    assert_eq!(fields, ["name", "width_px", "height_px"]);
}

/// Wrong content type is 415; a body over the limit is 413.
#[tokio::test]
async fn content_type_and_size_are_enforced() {
    let app = TestApp::spawn_with(&["--body-limit", "4096"]).await;
    let res = app
        .admin(Method::POST, "/api/v1/studies")
        .header("content-type", "text/plain")
        .body(r#"{"name":"x"}"#)
        .send()
        .await
        .unwrap();
    problem(res, 415).await;
    let res = app
        .admin(Method::POST, "/api/v1/studies")
        .body(r#"{"name":"x"}"#)
        .send()
        .await
        .unwrap();
    problem(res, 415).await;
    let big = json!({"name": "big", "description": "x".repeat(10_000)});
    let res = app
        .admin(Method::POST, "/api/v1/studies")
        .json(&big)
        .send()
        .await
        .unwrap();
    problem(res, 413).await;
}

/// Bad ids, unknown routes and wrong methods are problems too.
#[tokio::test]
async fn paths_and_methods_are_checked() {
    let app = TestApp::spawn().await;
    let res = app
        .admin(Method::GET, "/api/v1/trials/abc")
        .send()
        .await
        .unwrap();
    let p = problem(res, 400).await;
    assert!(p["detail"].as_str().unwrap().contains("path"), "{p}");
    let res = app
        .admin(Method::GET, "/api/v1/trials/99999999999999999999999")
        .send()
        .await
        .unwrap();
    problem(res, 400).await;
    let res = app
        .admin(Method::GET, "/api/v1/trials/999999999")
        .send()
        .await
        .unwrap();
    let p = problem(res, 404).await;
    assert!(p["detail"].as_str().unwrap().contains("999999999"));
    let res = app
        .admin(Method::GET, "/api/v1/no-such-thing")
        .send()
        .await
        .unwrap();
    problem(res, 404).await;
    let res = app
        .admin(Method::PUT, "/api/v1/trials")
        .send()
        .await
        .unwrap();
    problem(res, 405).await;
}

/// A client's own `x-request-id` is kept and echoed in the problem.
#[tokio::test]
async fn request_ids_propagate() {
    let app = TestApp::spawn().await;
    let res = app
        .anon(Method::GET, "/api/v1/trials")
        .header("x-request-id", "lab-script-42")
        .send()
        .await
        .unwrap();
    assert_eq!(res.headers()["x-request-id"], "lab-script-42");
    let body = json(res).await;
    assert_eq!(body["request_id"], "lab-script-42");
}
