//! Health, readiness, docs and the OpenAPI description.

use reqwest::Method;

use crate::support::{TestApp, json, nodus_bin};

/// `/healthz` and `/readyz` answer without credentials; readiness reports the schema.
#[tokio::test]
async fn health_and_readiness_are_public() {
    let app = TestApp::spawn().await;
    let res = app.anon(Method::GET, "/healthz").send().await.unwrap();
    assert_eq!(res.status(), 200);
    assert_eq!(json(res).await["status"], "ok");
    let res = app.anon(Method::GET, "/readyz").send().await.unwrap();
    assert_eq!(res.status(), 200);
    let body = json(res).await;
    assert_eq!(body["status"], "ready");
    assert_eq!(body["schema_version"], body["expected_schema_version"]);
    assert!(body["schema_version"].as_i64().unwrap() >= 2);
}

/// Swagger UI is served offline at `/docs/`, and `/docs` redirects there.
#[tokio::test]
async fn docs_are_served() {
    let app = TestApp::spawn().await;
    let res = app.anon(Method::GET, "/docs/").send().await.unwrap();
    assert_eq!(res.status(), 200);
    let html = res.text().await.unwrap();
    assert!(html.contains("swagger"), "Swagger UI page");
    let res = app
        .anon(Method::GET, "/docs/swagger-initializer.js")
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    let js = res.text().await.unwrap();
    assert!(
        js.contains("/api/openapi.json"),
        "initializer points at the spec: {js}"
    );
    assert!(
        js.contains("\"validatorUrl\": \"none\"") || js.contains("validatorUrl"),
        "{js}"
    );
}

/// The served spec is OpenAPI 3.1, equals `nodus openapi`, and equals the committed
/// `openapi/openapi.json`. Run with `NODUS_UPDATE_OPENAPI=1` to rewrite the committed file.
#[tokio::test]
async fn committed_spec_matches_the_code() {
    let app = TestApp::spawn().await;
    let res = app
        .anon(Method::GET, "/api/openapi.json")
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    let served = json(res).await;
    assert!(served["openapi"].as_str().unwrap().starts_with("3.1"));

    let out = std::process::Command::new(nodus_bin())
        .arg("openapi")
        .output()
        .unwrap();
    assert!(out.status.success());
    let printed = String::from_utf8(out.stdout).unwrap();
    assert_eq!(
        serde_json::from_str::<serde_json::Value>(&printed).unwrap(),
        served,
        "`nodus openapi` and /api/openapi.json differ"
    );

    let committed_path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../openapi/openapi.json");
    if std::env::var_os("NODUS_UPDATE_OPENAPI").is_some() {
        std::fs::write(&committed_path, &printed).unwrap();
    }
    let committed = std::fs::read_to_string(&committed_path).unwrap_or_default();
    assert!(
        committed == printed,
        "openapi/openapi.json is out of date: run \
         `NODUS_UPDATE_OPENAPI=1 cargo test -p nodus-tests committed_spec` and commit it"
    );
}

/// Every operation but health, login and docs declares a security requirement, and every
/// one documents its error answers as problem details.
#[tokio::test]
async fn every_operation_documents_auth_and_problems() {
    let app = TestApp::spawn().await;
    let spec = json(
        app.anon(Method::GET, "/api/openapi.json")
            .send()
            .await
            .unwrap(),
    )
    .await;
    let public = ["/healthz", "/readyz", "/api/v1/auth/login"];
    for (path, item) in spec["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            let responses = op["responses"].as_object().unwrap();
            for code in ["400", "500"] {
                assert!(responses.contains_key(code), "{method} {path} lacks {code}");
            }
            if !public.contains(&path.as_str()) {
                assert!(responses.contains_key("401"), "{method} {path} lacks 401");
                assert!(
                    op.get("security").is_none(),
                    "{method} {path} overrides security"
                );
            }
            for (code, r) in responses {
                if code.starts_with('4') || code.starts_with('5') {
                    assert!(
                        r["content"].get("application/problem+json").is_some(),
                        "{method} {path} {code} is not a problem"
                    );
                }
            }
        }
    }
    assert!(spec["security"].as_array().is_some_and(|s| !s.is_empty()));
}
