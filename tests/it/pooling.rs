//! Which reconstructions an aggregate pools (one current, sufficient reconstruction per
//! operator of a completed digitization, or the members a request lists) and how it reports
//! who was left out and why, against the real binary.

use std::time::Duration;

use reqwest::Method;
use serde_json::{Value, json};

use crate::fitting::{full_json, run, starving_min_markers};
use crate::jobs::{digitizations, import_synth, reconstruction_of, wait_done};
use crate::support::{TestApp, json, problem};

/// POSTs an aggregate request for `trial`.
async fn aggregate(app: &TestApp, trial: i64, body: Value) -> reqwest::Response {
    app.admin(Method::POST, &format!("/api/v1/trials/{trial}/aggregates"))
        .json(&body)
        .send()
        .await
        .unwrap()
}

/// Submits an aggregate, waits for it and returns the aggregate.
async fn pooled(app: &TestApp, trial: i64, body: Value) -> Value {
    let res = aggregate(app, trial, body.clone()).await;
    assert_eq!(res.status(), 202, "aggregate {body}");
    let job = json(res).await;
    let done = wait_done(app, job["id"].as_i64().unwrap(), Duration::from_secs(300)).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    json(
        app.admin(Method::GET, done["result_url"].as_str().unwrap())
            .send()
            .await
            .unwrap(),
    )
    .await
}

/// The 422's `reconstruction_ids` reason.
async fn refused(app: &TestApp, trial: i64, body: Value) -> String {
    let p = problem(aggregate(app, trial, body.clone()).await, 422).await;
    assert_eq!(p["errors"][0]["field"], "reconstruction_ids", "{body}: {p}");
    p["errors"][0]["reason"].as_str().unwrap().to_string()
}

/// The left-out entry of reconstruction `id`.
fn left_out(agg: &Value, id: i64) -> Value {
    agg["left_out"]
        .as_array()
        .unwrap()
        .iter()
        .find(|l| l["reconstruction_id"] == id)
        .cloned()
        .unwrap_or_else(|| panic!("reconstruction {id} is not reported as left out: {agg}"))
}

/// Three operators. A has two sufficient reconstructions (defaults, then a fixed λ): only the
/// newer is pooled, the older is `superseded`. B has one. C has a sufficient one and a newer
/// insufficient one: the insufficient one is never pooled (`insufficient`), so C's older one
/// is. A digitization without any reconstruction is `not-reconstructed`. Listing members
/// pools exactly those and reports the rest as `not-listed`; listing an insufficient one, two
/// of one operator, an unknown id or another trial's is a 422 naming `reconstruction_ids`.
/// A reopened digitization leaves its operator out (`digitization-not-completed`) and makes
/// the aggregate that pooled it stale.
#[tokio::test]
async fn aggregates_pool_one_sufficient_current_reconstruction_per_operator() {
    let app = TestApp::spawn_with(&["--workers", "2"]).await;
    let trial = import_synth(&app, "members", 6, 4).await;
    let other = import_synth(&app, "elsewhere", 2, 1).await;
    let digs = digitizations(&app, trial).await;
    let did = |i: usize| digs[i]["id"].as_i64().unwrap();
    let (a, b, c, none) = (did(0), did(1), did(2), did(3));
    let id = |rec: &Value| rec["id"].as_i64().unwrap();

    let a_old = reconstruction_of(&app, &run(&app, a, json!({})).await).await;
    let fixed = json!({"fit": {"lambda_rule": "fixed", "lambda": 0.01}});
    let a_new = reconstruction_of(&app, &run(&app, a, fixed).await).await;
    let b_rec = reconstruction_of(&app, &run(&app, b, json!({})).await).await;
    let c_ok = reconstruction_of(&app, &run(&app, c, json!({})).await).await;
    let (m, _) = starving_min_markers(&full_json(&app, &c_ok).await)
        .expect("the synthetic trial's wings differ in how many markers they show");
    let c_poor = reconstruction_of(
        &app,
        &run(&app, c, json!({"fit": {"min_markers": m}})).await,
    )
    .await;
    assert_eq!(c_poor["insufficient"], true, "{c_poor}");
    for r in [&a_old, &a_new, &b_rec, &c_ok] {
        assert_eq!(r["insufficient"], false, "{r}");
        assert_eq!(r["stale"], false, "{r}");
    }

    // By default: A's newest, B's, C's sufficient one.
    let agg = pooled(&app, trial, json!({})).await;
    assert_eq!(
        agg["reconstruction_ids"],
        json!([id(&a_new), id(&b_rec), id(&c_ok)]),
        "{agg}"
    );
    let members: Vec<i64> = agg["members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["reconstruction_id"].as_i64().unwrap())
        .collect();
    assert_eq!(json!(members), agg["reconstruction_ids"]);
    assert_eq!(agg["members"][0]["digitization_id"], a);
    let old = left_out(&agg, id(&a_old));
    assert_eq!(old["reason"], "superseded", "{old}");
    assert!(
        old["detail"]
            .as_str()
            .unwrap()
            .contains(&id(&a_new).to_string()),
        "{old}"
    );
    let poor = left_out(&agg, id(&c_poor));
    assert_eq!(poor["reason"], "insufficient", "{poor}");
    assert!(poor["detail"].as_str().unwrap().contains("wing "), "{poor}");
    let missing = agg["left_out"]
        .as_array()
        .unwrap()
        .iter()
        .find(|l| l["reconstruction_id"].is_null())
        .expect("the digitization without a reconstruction is reported");
    assert_eq!(missing["digitization_id"], none);
    assert_eq!(missing["reason"], "not-reconstructed");
    assert_eq!(agg["left_out"].as_array().unwrap().len(), 3, "{agg}");
    assert_eq!(agg["stale"], false, "{agg}");

    // Explicit members: exactly those, the rest not listed.
    let listed = pooled(
        &app,
        trial,
        json!({"reconstruction_ids": [id(&b_rec), id(&a_old)]}),
    )
    .await;
    assert_eq!(
        listed["reconstruction_ids"],
        json!([id(&a_old), id(&b_rec)])
    );
    for r in [&a_new, &c_ok, &c_poor] {
        assert_eq!(left_out(&listed, id(r))["reason"], "not-listed", "{listed}");
    }
    assert!(
        left_out(&listed, id(&c_poor))["detail"]
            .as_str()
            .unwrap()
            .contains("insufficient"),
        "{listed}"
    );
    // The older of A's is current, but A now has a newer poolable one: the listed aggregate
    // says so.
    assert_eq!(listed["stale"], true, "{listed}");
    assert!(
        listed["stale_reasons"].to_string().contains("superseded"),
        "{listed}"
    );

    // Refused lists.
    let why = refused(
        &app,
        trial,
        json!({"reconstruction_ids": [id(&a_new), id(&c_poor)]}),
    )
    .await;
    assert!(why.contains("insufficient"), "{why}");
    let why = refused(
        &app,
        trial,
        json!({"reconstruction_ids": [id(&a_new), id(&a_old)]}),
    )
    .await;
    assert!(why.contains("one per operator"), "{why}");
    let why = refused(
        &app,
        trial,
        json!({"reconstruction_ids": [id(&a_new), 999_999]}),
    )
    .await;
    assert!(why.contains("does not exist"), "{why}");
    let elsewhere = {
        let d = digitizations(&app, other).await[0]["id"].as_i64().unwrap();
        reconstruction_of(&app, &run(&app, d, json!({})).await).await
    };
    let why = refused(
        &app,
        trial,
        json!({"reconstruction_ids": [id(&a_new), id(&elsewhere)]}),
    )
    .await;
    assert!(why.contains(&format!("not of trial {trial}")), "{why}");
    let why = refused(&app, trial, json!({"reconstruction_ids": [id(&a_new)]})).await;
    assert!(why.contains("at least 2"), "{why}");

    // B reopens its digitization: B is left out, and the aggregate that pooled it is stale.
    let res = app
        .admin(Method::PATCH, &format!("/api/v1/digitizations/{b}"))
        .json(&json!({"state": "in_progress"}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200, "reopen");
    let why = refused(
        &app,
        trial,
        json!({"reconstruction_ids": [id(&a_new), id(&b_rec)]}),
    )
    .await;
    assert!(why.contains("in_progress"), "{why}");
    let again = pooled(&app, trial, json!({})).await;
    assert_eq!(again["reconstruction_ids"], json!([id(&a_new), id(&c_ok)]));
    let out = left_out(&again, id(&b_rec));
    assert_eq!(out["reason"], "digitization-not-completed", "{out}");
    assert!(out["detail"].as_str().unwrap().contains("stale"), "{out}");
    let first = json(
        app.admin(Method::GET, &format!("/api/v1/aggregates/{}", agg["id"]))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(first["stale"], true, "{first}");
    assert!(
        first["stale_reasons"]
            .to_string()
            .contains(&format!("reconstruction {} is stale", id(&b_rec))),
        "{first}"
    );
}
