//! A reconstruction's fit settings over REST (λ and Huber rules and values, sufficiency
//! criteria: validated, stored in the inputs, part of the idempotency key, compared like with
//! like for staleness) and its verdict (insufficient, failed with the reason, click-noise
//! warnings), against the real binary.

use std::time::Duration;

use reqwest::Method;
use serde_json::{Value, json};

use crate::jobs::{digitizations, import_synth, reconstruction_of, wait_done};
use crate::support::{TestApp, json, nodus_bin, problem};

/// POSTs a reconstruction request with `body`.
pub(crate) async fn post(app: &TestApp, digitization: i64, body: Value) -> reqwest::Response {
    app.admin(
        Method::POST,
        &format!("/api/v1/digitizations/{digitization}/reconstructions"),
    )
    .json(&body)
    .send()
    .await
    .unwrap()
}

/// Submits `body` and returns the 202's job.
pub(crate) async fn submit_with(app: &TestApp, digitization: i64, body: Value) -> Value {
    let res = post(app, digitization, body.clone()).await;
    assert_eq!(res.status(), 202, "submit {body}");
    json(res).await
}

/// Submits `body`, waits for the job to end and returns it.
pub(crate) async fn run(app: &TestApp, digitization: i64, body: Value) -> Value {
    let job = submit_with(app, digitization, body).await;
    wait_done(app, job["id"].as_i64().unwrap(), Duration::from_secs(300)).await
}

/// The field the first error of a 422 names.
async fn field_of(res: reqwest::Response) -> (String, String) {
    let body = problem(res, 422).await;
    (
        body["errors"][0]["field"]
            .as_str()
            .unwrap_or_default()
            .to_string(),
        body["errors"][0]["reason"]
            .as_str()
            .unwrap_or_default()
            .to_string(),
    )
}

/// Out-of-range or unknown settings are 422s naming the field, before anything is queued;
/// the same resolved settings are the same job (in any spelling: `{}` and the defaults
/// written out), and other settings are another job, whose payload stores them.
#[tokio::test]
async fn settings_are_validated_and_part_of_the_key() {
    let app = TestApp::spawn_with(&["--workers", "0"]).await;
    let trial = import_synth(&app, "settings", 2, 1).await;
    let did = digitizations(&app, trial).await[0]["id"].as_i64().unwrap();

    for (body, field) in [
        (json!({"fit": {"lambda": 0}}), "fit.lambda"),
        (json!({"fit": {"lambda": -0.1}}), "fit.lambda"),
        (json!({"fit": {"lambda": "big"}}), "fit.lambda"),
        (json!({"fit": {"huber_k_mm": 0}}), "fit.huber_k_mm"),
        (json!({"fit": {"huber_k_mm": -1.0}}), "fit.huber_k_mm"),
        (json!({"fit": {"lambda_rule": "by-eye"}}), "fit.lambda_rule"),
        (json!({"fit": {"huber_rule": 3}}), "fit.huber_rule"),
        (json!({"fit": {"min_markers": 2}}), "fit.min_markers"),
        (json!({"fit": {"lamda": 0.1}}), "fit.lamda"),
        (json!({"fit": [0.1]}), "fit"),
        (
            json!({"sufficiency": {"min_fitted_fraction": 1.5}}),
            "sufficiency.min_fitted_fraction",
        ),
        (
            json!({"sufficiency": {"max_click_noise_px": 0}}),
            "sufficiency.max_click_noise_px",
        ),
        (json!({"temporal": true}), "temporal"),
        (json!({"fit": {"temporal": "yes"}}), "fit.temporal"),
        (json!({"uncertainty_draws": 1000}), "uncertainty_draws"),
        (json!({"uncertainty_draws": -1}), "uncertainty_draws"),
    ] {
        let (got, reason) = field_of(post(&app, did, body.clone()).await).await;
        assert_eq!(got, field, "{body}: {reason}");
    }
    // An unknown rule's problem lists the rules the pipeline knows (from its own type).
    let (_, reason) = field_of(post(&app, did, json!({"fit": {"lambda_rule": "x"}})).await).await;
    assert!(
        reason.contains("noise-scaled") && reason.contains("fixed"),
        "{reason}"
    );
    // An unknown criterion is refused too.
    let (got, _) = field_of(post(&app, did, json!({"sufficiency": {"fraction": 0.5}})).await).await;
    assert_eq!(got, "sufficiency.fraction");
    let jobs = json(app.admin(Method::GET, "/api/v1/jobs").send().await.unwrap()).await;
    assert_eq!(
        jobs["count"], 0,
        "nothing queued by a refused request: {jobs}"
    );

    let plain = submit_with(&app, did, json!({})).await;
    let defaults = json!({"fit": {"lambda": 0.1, "lambda_rule": "cp",
        "huber_k_mm": 0.25, "huber_rule": "noise-scaled"},
        "sufficiency": {"min_fitted_fraction": 0.5, "min_markers": 4, "max_click_noise_px": 3.0}});
    assert_eq!(submit_with(&app, did, defaults).await["id"], plain["id"]);
    assert_eq!(
        plain["payload"]["options"]["fit"]["lambda_rule"], "cp",
        "{plain}"
    );
    assert_eq!(plain["payload"]["sufficiency"]["min_fitted_fraction"], 0.5);

    let fixed = json!({"fit": {"lambda_rule": "fixed", "lambda": 0.001}});
    let other = submit_with(&app, did, fixed.clone()).await;
    assert_ne!(other["id"], plain["id"], "other fit settings, another job");
    assert_eq!(submit_with(&app, did, fixed).await["id"], other["id"]);
    let fit = &other["payload"]["options"]["fit"];
    assert_eq!(fit["lambda_rule"], "fixed", "{other}");
    assert_eq!(fit["lambda"], 0.001);
    assert_eq!(
        fit["huber_rule"], "noise-scaled",
        "unset fields keep their defaults"
    );

    let strict = submit_with(
        &app,
        did,
        json!({"sufficiency": {"min_fitted_fraction": 0.9}}),
    )
    .await;
    assert_ne!(strict["id"], plain["id"], "other criteria, another job");
    assert_eq!(strict["payload"]["sufficiency"]["min_fitted_fraction"], 0.9);

    // The temporal prior is a fit setting: stored in the options, another job.
    assert_eq!(plain["payload"]["options"]["fit"]["temporal"], false);
    let coupled = submit_with(&app, did, json!({"fit": {"temporal": true}})).await;
    assert_ne!(
        coupled["id"], plain["id"],
        "the temporal prior, another job"
    );
    assert_eq!(coupled["payload"]["options"]["fit"]["temporal"], true);

    // The uncertainty's draws are settings too: stored in the options, another job.
    assert_eq!(plain["payload"]["options"]["uncertainty"]["draws"], 8);
    let none = submit_with(&app, did, json!({"uncertainty_draws": 0})).await;
    assert_ne!(none["id"], plain["id"], "other draws, another job");
    assert_eq!(none["payload"]["options"]["uncertainty"]["draws"], 0);
    assert_eq!(
        submit_with(&app, did, json!({"uncertainty_draws": 8})).await["id"],
        plain["id"],
        "the default written out is the same job"
    );
}

/// The fit settings reach the pipeline (a fixed λ and k are the ones it fitted with), are
/// stored in the reconstruction's inputs, and staleness compares like with like: a
/// reconstruction with fixed settings is current beside one with the defaults, and each
/// unchanged request returns its own earlier job.
#[tokio::test]
async fn settings_reach_the_fit_and_staleness_compares_like_with_like() {
    let app = TestApp::spawn().await;
    let trial = import_synth(&app, "like", 4, 1).await;
    let did = digitizations(&app, trial).await[0]["id"].as_i64().unwrap();
    let fixed = json!({"fit": {"lambda_rule": "fixed", "lambda": 0.002,
                                "huber_rule": "fixed", "huber_k_mm": 0.4}});
    let fixed_job = run(&app, did, fixed.clone()).await;
    let default_job = run(&app, did, json!({})).await;
    let f = reconstruction_of(&app, &fixed_job).await;
    let d = reconstruction_of(&app, &default_job).await;
    assert_ne!(f["id"], d["id"]);
    assert_eq!(f["summary"]["fit_lambda"], 0.002, "{f}");
    assert_eq!(f["summary"]["fit_huber_k_mm"], 0.4, "{f}");
    assert_eq!(f["inputs"]["options"]["fit"]["lambda_rule"], "fixed");
    assert_eq!(f["inputs"]["options"]["fit"]["huber_k_mm"], 0.4);
    assert_eq!(f["inputs"]["sufficiency"]["min_markers"], 4);
    assert_ne!(d["summary"]["fit_lambda"], 0.002, "{d}");
    for r in [&f, &d] {
        assert_eq!(r["stale"], false, "{r}");
        assert_eq!(r["insufficient"], false, "{r}");
        assert_eq!(r["insufficient_reasons"], json!([]));
        // 0.7 px clicks: no warning.
        assert_eq!(r["warnings"], json!([]), "{r}");
    }
    assert_eq!(fixed_job["result"]["insufficient"], false, "{fixed_job}");
    assert_eq!(run(&app, did, fixed).await["id"], fixed_job["id"]);
    assert_eq!(run(&app, did, json!({})).await["id"], default_job["id"]);
}

/// Visible-marker counts per wing and frame, and whether the frame was fitted, from a
/// reconstruction's JSON.
fn visibility(full: &Value) -> Vec<(String, Vec<(u64, bool)>)> {
    full["wings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| {
            let frames = w["frames"]
                .as_array()
                .unwrap()
                .iter()
                .map(|f| {
                    let fit = &f["fit"];
                    (fit["visible"].as_u64().unwrap(), fit["status"] == "fitted")
                })
                .collect();
            (w["name"].as_str().unwrap().to_string(), frames)
        })
        .collect()
}

/// A `fit.min_markers` that leaves some wing-frames fitted but a wing with fewer than half of
/// its frames (with ≥ 4 markers) fitted, and the fitted-frame count it predicts per wing;
/// `None` if the trial has no such value.
pub(crate) fn starving_min_markers(full: &Value) -> Option<(u64, Vec<u64>)> {
    let vis = visibility(full);
    let top = vis.iter().flat_map(|(_, f)| f.iter().map(|v| v.0)).max()?;
    (5..=top).rev().find_map(|m| {
        let fitted: Vec<u64> = vis
            .iter()
            .map(|(_, f)| f.iter().filter(|(v, ok)| *ok && *v >= m).count() as u64)
            .collect();
        let starved = vis.iter().zip(&fitted).any(|((_, f), &n)| {
            let eligible = f.iter().filter(|(v, _)| *v >= 4).count() as u64;
            2 * n < eligible
        });
        (fitted.iter().sum::<u64>() > 0 && starved).then_some((m, fitted))
    })
}

/// The reconstruction's JSON.
pub(crate) async fn full_json(app: &TestApp, rec: &Value) -> Value {
    let id = rec["id"].as_i64().unwrap();
    json(
        app.admin(
            Method::GET,
            &format!("/api/v1/reconstructions/{id}/reconstruction.json"),
        )
        .send()
        .await
        .unwrap(),
    )
    .await
}

/// A fit that accepts too few wing-frames succeeds flagged `insufficient`, with the reasons
/// (per wing, fitted of eligible frames) in the job result, the summary and the DTO, and the
/// per-wing counts the fit's own `visible` numbers predict. A fit that accepts none fails,
/// and its error says why: frames fitted per wing and the click noise.
#[tokio::test]
async fn too_few_fitted_frames_are_insufficient_and_none_fails() {
    let app = TestApp::spawn().await;
    let trial = import_synth(&app, "starve", 6, 1).await;
    let did = digitizations(&app, trial).await[0]["id"].as_i64().unwrap();
    let base = reconstruction_of(&app, &run(&app, did, json!({})).await).await;
    assert_eq!(base["insufficient"], false, "{base}");
    let full = full_json(&app, &base).await;
    let (m, fitted) = starving_min_markers(&full)
        .expect("the synthetic trial's wings differ in how many markers they show in a frame");

    let job = run(&app, did, json!({"fit": {"min_markers": m}})).await;
    assert_eq!(job["state"], "succeeded", "{job}");
    assert_eq!(job["result"]["insufficient"], true, "{job}");
    let rec = reconstruction_of(&app, &job).await;
    assert_eq!(rec["insufficient"], true, "{rec}");
    assert_eq!(rec["stale"], false);
    let reasons = rec["insufficient_reasons"].as_array().unwrap();
    assert!(!reasons.is_empty());
    assert_eq!(
        rec["summary"]["insufficient_reasons"],
        rec["insufficient_reasons"]
    );
    let wings = rec["summary"]["wings"].as_array().unwrap();
    for (w, n) in wings.iter().zip(&fitted) {
        assert_eq!(w["frames_fitted"].as_u64(), Some(*n), "{w}");
        let eligible = w["frames_eligible"].as_u64().unwrap();
        let poor = 2 * n < eligible;
        assert_eq!(w["sufficient"], !poor, "{w}");
        let named = reasons.iter().any(|r| {
            r.as_str()
                .unwrap()
                .starts_with(&format!("wing {}:", w["name"].as_str().unwrap()))
        });
        assert_eq!(named, poor, "{w} vs {reasons:?}");
    }

    // Nothing fitted at all: the job fails with the reason.
    let job = run(&app, did, json!({"fit": {"min_markers": 1000}})).await;
    assert_eq!(job["state"], "failed", "{job}");
    let error = job["error"].as_str().unwrap();
    assert!(error.contains("no wing-frame could be fitted"), "{error}");
    assert!(error.contains("click noise σ̂ ="), "{error}");
    for w in wings {
        let name = w["name"].as_str().unwrap();
        assert!(error.contains(&format!("{name}: 0 of ")), "{error}");
    }
    assert_eq!(job["attempts"], 1, "not retried: {job}");
}

/// A synthetic bundle with extra `nodus synth` flags, imported as trial `name`.
async fn import_synth_with(app: &TestApp, name: &str, args: &[&str]) -> i64 {
    let work = tempfile::tempdir().unwrap();
    let dir = work.path().join("b");
    let out = std::process::Command::new(nodus_bin())
        .args(["synth", "--seed", "5", "--out"])
        .arg(&dir)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let res = app
        .admin(Method::POST, &format!("/api/v1/bundles?trial={name}"))
        .header("content-type", "application/zip")
        .body(crate::bundles::zip_dir(&dir))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201, "import the bundle");
    json(res).await["id"].as_i64().unwrap()
}

/// Clicks scattered by 5 px: the result carries a click-noise warning (σ̂ above 3 px) in the
/// job result, the summary and the DTO; the threshold is a criterion of the request.
#[tokio::test]
async fn noisy_clicks_warn() {
    let app = TestApp::spawn().await;
    let trial = import_synth_with(
        &app,
        "noisy",
        &[
            "--frames",
            "3",
            "--operators",
            "1",
            "--click-sigma",
            "5",
            "--gross-rate",
            "0",
        ],
    )
    .await;
    let did = digitizations(&app, trial).await[0]["id"].as_i64().unwrap();
    let job = run(&app, did, json!({})).await;
    let rec = reconstruction_of(&app, &job).await;
    let sigma = rec["summary"]["click_noise_px"].as_f64().unwrap();
    assert!(sigma > 3.0, "σ̂ = {sigma}");
    let warnings = rec["warnings"].as_array().unwrap();
    assert_eq!(warnings.len(), 1, "{rec}");
    assert!(
        warnings[0].as_str().unwrap().contains("is above 3 px"),
        "{warnings:?}"
    );
    assert_eq!(job["result"]["warnings"], rec["warnings"]);
    assert_eq!(rec["summary"]["warnings"], rec["warnings"]);
    // A looser threshold is another reconstruction, without the warning.
    let loose = json!({"sufficiency": {"max_click_noise_px": 2.0 * sigma}});
    let rec = reconstruction_of(&app, &run(&app, did, loose).await).await;
    assert_eq!(rec["warnings"], json!([]), "{rec}");
}
