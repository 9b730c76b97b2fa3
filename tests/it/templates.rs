//! Wing templates: create, read, replace with `If-Match`, validation, delete.

use reqwest::Method;
use serde_json::{Value, json};

use crate::support::{TestApp, json, problem};

/// A 2 × 1 quad strip in the wing plane: root edge 0–3, tip edge 2–5, leading 0–1–2,
/// trailing 3–4–5; markers on four corners.
fn strip(name: &str) -> Value {
    json!({
        "name": name, "units": "mm", "boundary": "edge-and-corner",
        "vertices": [[0,0,0],[5.3,0,0],[10.6,0,0],[0,3.6,0],[5.3,3.6,0],[10.6,3.6,0]],
        "faces": [[0,1,4,3],[1,2,5,4]],
        "edge_tags": {"leading": [[1,0],[2,1]], "trailing": [[3,4],[4,5]],
                      "root": [[0,3]], "tip": [[5,2]]},
        "markers": [{"name":"pt1","vertex":0},{"name":"pt2","vertex":3},
                    {"name":"pt3","vertex":2},{"name":"pt4","vertex":5}],
        "root_marker": "pt1", "tip_marker": "pt3"
    })
}

#[tokio::test]
async fn templates_round_trip_and_are_validated() {
    let app = TestApp::spawn().await;
    let (_, trial_id) = app.study_and_trial().await;
    let path = format!("/api/v1/trials/{trial_id}/templates");
    let res = app
        .admin(Method::POST, &path)
        .json(&json!({"template": strip("hindwing-right")}))
        .send()
        .await
        .unwrap();
    assert_eq!(
        res.status(),
        201,
        "{}",
        res.text().await.unwrap_or_default()
    );
    let res = app
        .admin(Method::POST, &path)
        .json(&json!({"template": strip("hindwing-left")}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);
    let location = res.headers()["location"].to_str().unwrap().to_string();
    let created = json(res).await;
    assert_eq!(created["template"]["markers"][2]["name"], "pt3");
    assert_eq!(created["version"], 1);

    // The trial cannot go while templates belong to it.
    let res = app
        .admin(Method::DELETE, &format!("/api/v1/trials/{trial_id}"))
        .send()
        .await
        .unwrap();
    let p = problem(res, 409).await;
    assert!(
        p["detail"].as_str().unwrap().contains("2 wing template(s)"),
        "{p}"
    );

    let list = json(app.admin(Method::GET, &path).send().await.unwrap()).await;
    assert_eq!(list["count"], 2);
    assert_eq!(
        list["results"][0]["name"], "hindwing-left",
        "ordered by name"
    );

    let mut moved = strip("hindwing-left");
    moved["vertices"][2] = json!([11.0, 0.2, 0.0]);
    let res = app
        .admin(Method::PUT, &location)
        .header("if-match", "\"v1\"")
        .json(&json!({"template": moved.clone()}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    assert_eq!(res.headers()["etag"], "\"v2\"");
    let res = app
        .admin(Method::PUT, &location)
        .header("if-match", "\"v1\"")
        .json(&json!({"template": moved}))
        .send()
        .await
        .unwrap();
    problem(res, 412).await;

    let mut bad = strip("forewing-left");
    bad["markers"][1] = json!({"name": "pt2", "vertex": 17});
    let mut unknown_tip = strip("forewing-right");
    unknown_tip["tip_marker"] = json!("pt9");
    let mut dup = strip("forewing-right");
    dup["markers"][1]["name"] = json!("pt1");
    for (t, says) in [(bad, "17"), (unknown_tip, "pt9"), (dup, "pt1")] {
        let res = app
            .admin(Method::POST, &path)
            .json(&json!({"template": t}))
            .send()
            .await
            .unwrap();
        let p = problem(res, 422).await;
        assert!(
            p["errors"][0]["reason"].as_str().unwrap().contains(says),
            "{p}"
        );
    }
    let res = app
        .admin(Method::POST, &path)
        .json(&json!({"template": strip("hindwing-right")}))
        .send()
        .await
        .unwrap();
    problem(res, 409).await;

    let res = app.admin(Method::DELETE, &location).send().await.unwrap();
    assert_eq!(res.status(), 204);
    let res = app.admin(Method::GET, &location).send().await.unwrap();
    problem(res, 404).await;
}

/// Templates can also be built from marker clicks (the cage's limit points pass through the
/// markers) or uploaded as OBJ plus JSON tags; a click set too small to span a wing is refused.
#[tokio::test]
async fn templates_from_clicks_and_from_obj() {
    let app = TestApp::spawn().await;
    let (_, trial_id) = app.study_and_trial().await;
    let path = format!("/api/v1/trials/{trial_id}/templates");
    // The paper's grid: 5.3 mm span-wise, 3.6 mm chord-wise; 4 stations × 3 rows.
    let mut markers = Vec::new();
    for i in 0..4 {
        for j in 0..3 {
            markers.push(json!({"name": format!("pt{}", i * 3 + j + 1),
                                "xy_mm": [5.3 * i as f64, 3.6 * j as f64]}));
        }
    }
    let res = app
        .admin(Method::POST, &path)
        .json(
            &json!({"from_markers": {"name": "forewing-left", "markers": markers,
                                       "root_marker": "pt2", "tip_marker": "pt11"}}),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(
        res.status(),
        201,
        "{}",
        res.text().await.unwrap_or_default()
    );
    let t = json(res).await;
    assert_eq!(t["template"]["markers"].as_array().unwrap().len(), 12);
    assert!(
        !t["template"]["edge_tags"]["leading"]
            .as_array()
            .unwrap()
            .is_empty()
    );

    let obj = "v 0 0 0\nv 5.3 0 0\nv 10.6 0 0\nv 0 3.6 0\nv 5.3 3.6 0\nv 10.6 3.6 0\nf 1 2 5 4\nf 2 3 6 5\n";
    let doc = strip("forewing-right");
    let tags = json!({"name": "forewing-right", "edge_tags": doc["edge_tags"], "markers": doc["markers"],
                      "root_marker": "pt1", "tip_marker": "pt3"});
    let res = app
        .admin(Method::POST, &path)
        .json(&json!({"obj": obj, "tags": tags}))
        .send()
        .await
        .unwrap();
    assert_eq!(
        res.status(),
        201,
        "{}",
        res.text().await.unwrap_or_default()
    );
    assert_eq!(
        json(res).await["template"]["vertices"][5],
        json!([10.6, 3.6, 0.0])
    );

    let res = app
        .admin(Method::POST, &path)
        .json(
            &json!({"from_markers": {"name": "x", "root_marker": "a", "tip_marker": "b",
            "markers": [{"name": "a", "xy_mm": [0, 0]}, {"name": "b", "xy_mm": [1, 0]}]}}),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(
        problem(res, 422).await["errors"][0]["field"],
        "from_markers"
    );
    let res = app
        .admin(Method::POST, &path)
        .json(&json!({"obj": obj}))
        .send()
        .await
        .unwrap();
    assert_eq!(problem(res, 422).await["errors"][0]["field"], "body");
}
