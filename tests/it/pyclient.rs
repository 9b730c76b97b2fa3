//! The API description as a client generator reads it: `openapi-python-client` (PyPI) builds a
//! Python client from the committed `openapi/openapi.json`, every operation whose media types
//! it supports is in it, and `tests/pyclient/drive_demo.py`, using only that client, drives the
//! demo trial on a real `nodus`: list the trials, reconstruct a demo digitization, follow the
//! job, read the metrics, download a figure.
//!
//! Skipped, with a message, when `python3 -m openapi_python_client` is not installed, unless
//! `NODUS_REQUIRE_PYCLIENT=1` (set by `.ci/run`, which installs the pinned version).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde_json::Value;
use tokio::process::Command;

use crate::support::TestApp;

/// Media types that openapi-python-client 0.29 has no code for. Request bodies: it sends JSON,
/// forms, multipart and `application/octet-stream` only; responses: it parses JSON, `text/*`
/// and `application/octet-stream` only, and leaves any other 2xx body unparsed (the operation
/// is still generated, its `Response.content` holds the bytes).
const UNSUPPORTED: &[&str] = &[
    "text/csv",
    "application/zip",
    "image/png",
    "image/jpeg",
    "image/tiff",
    "image/svg+xml",
    "model/gltf-binary",
];

/// The operations it leaves out: each takes its body only as a media type above. Importing a
/// point file needs `Content-Type: text/…` (the route answers 415 to anything else).
const SKIPPED: &[&str] = &["POST /api/v1/trials/{trial_id}/digitizations/import"];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Whether the generator is installed; panics when it is not but `NODUS_REQUIRE_PYCLIENT=1`.
async fn generator_available() -> bool {
    let present = Command::new("python3")
        .args(["-m", "openapi_python_client", "--version"])
        .output()
        .await
        .is_ok_and(|o| o.status.success());
    if !present {
        assert!(
            std::env::var("NODUS_REQUIRE_PYCLIENT").as_deref() != Ok("1"),
            "NODUS_REQUIRE_PYCLIENT=1 but `python3 -m openapi_python_client` is not installed"
        );
        eprintln!(
            "SKIPPED: the generated-client test needs openapi-python-client \
             (pip install openapi-python-client, the version in .ci/run)"
        );
    }
    present
}

/// One warning of the generator: the operation, whether it was left out, and the media types
/// it names as unsupported (empty when it gave another reason).
#[derive(Debug)]
struct Warning {
    operation: String,
    skipped: bool,
    media_types: Vec<String>,
    text: String,
}

/// The warnings in the generator's output: blocks opening with `WARNING parsing METHOD PATH
/// within TAG.`, followed by the reason and the offending part of the spec.
fn warnings(output: &str) -> Vec<Warning> {
    let mut found = Vec::new();
    for block in output.split("WARNING parsing ").skip(1) {
        let header = block.lines().next().unwrap_or_default();
        let operation = header
            .split(" within ")
            .next()
            .unwrap_or_default()
            .to_owned();
        let skipped = header.contains("Endpoint will not be generated");
        // The reason: the lines before the spec excerpt (which opens with `{`).
        let reason: Vec<&str> = block
            .lines()
            .skip(1)
            .take_while(|l| !l.starts_with('{'))
            .filter(|l| !l.trim().is_empty())
            .collect();
        let mut media_types = Vec::new();
        for line in &reason {
            if let Some(rest) = line.split("Unsupported content type ").nth(1) {
                media_types.push(rest.trim().to_owned());
            } else if let Some(rest) = line.split("Unsupported content_type ").nth(1) {
                let list = rest.split(')').next().unwrap_or_default();
                media_types.extend(list.split(',').map(|t| t.trim().to_owned()));
            }
        }
        found.push(Warning {
            operation,
            skipped,
            media_types,
            text: reason.join("\n"),
        });
    }
    found
}

/// `METHOD PATH` of every operation in the spec.
fn operations(spec: &Value) -> BTreeSet<String> {
    let mut ops = BTreeSet::new();
    for (path, item) in spec["paths"].as_object().unwrap() {
        for method in ["get", "put", "post", "delete", "patch", "head", "options"] {
            if item.get(method).is_some() {
                ops.insert(format!("{} {path}", method.to_uppercase()));
            }
        }
    }
    ops
}

/// The generated operations: one module with a `sync_detailed` each under `<package>/api/`.
fn generated_operations(dir: &Path) -> usize {
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            n += generated_operations(&path);
        } else if path.extension().is_some_and(|e| e == "py") {
            let text = std::fs::read_to_string(&path).unwrap();
            n += text.matches("\ndef sync_detailed(").count();
        }
    }
    n
}

#[tokio::test]
async fn generated_python_client_drives_the_demo() {
    if !generator_available().await {
        return;
    }
    let app = TestApp::spawn_seeded().await;
    let spec_path = root().join("openapi/openapi.json");
    let spec: Value = serde_json::from_str(&std::fs::read_to_string(&spec_path).unwrap()).unwrap();

    // Generate the client, as a user of the API would, from the committed description.
    let tmp = tempfile::tempdir().unwrap();
    let out_dir = tmp.path().join("client");
    let gen_out = Command::new("python3")
        .args(["-m", "openapi_python_client", "generate", "--path"])
        .arg(&spec_path)
        .arg("--output-path")
        .arg(&out_dir)
        .output()
        .await
        .expect("run openapi-python-client");
    let log = format!(
        "{}\n{}",
        String::from_utf8_lossy(&gen_out.stdout),
        String::from_utf8_lossy(&gen_out.stderr)
    );
    assert!(gen_out.status.success(), "generation failed:\n{log}");

    // No error of another kind (a schema it could not read, a property it could not make),
    // every warning is about a media type it cannot handle, and only the operations listed
    // in SKIPPED (for that reason) are left out.
    for other in [
        "Error(s) encountered",
        "Unable to ",
        "Problem creating a Property",
        "Could not ",
    ] {
        assert!(!log.contains(other), "the generator said {other:?}:\n{log}");
    }
    let found = warnings(&log);
    for w in &found {
        assert!(
            !w.media_types.is_empty(),
            "{}: a warning that is not about a media type:\n{}",
            w.operation,
            w.text
        );
        for t in &w.media_types {
            assert!(
                UNSUPPORTED.contains(&t.as_str()),
                "{}: unsupported media type {t:?} not documented in UNSUPPORTED:\n{}",
                w.operation,
                w.text
            );
        }
    }
    let skipped: BTreeSet<&str> = found
        .iter()
        .filter(|w| w.skipped)
        .map(|w| w.operation.as_str())
        .collect();
    assert_eq!(
        skipped,
        SKIPPED.iter().copied().collect::<BTreeSet<_>>(),
        "operations left out of the generated client"
    );
    let ops = operations(&spec);
    for op in SKIPPED {
        assert!(ops.contains(*op), "{op} is not in the spec");
    }
    let package = out_dir.join("nodus_client");
    assert_eq!(
        generated_operations(&package.join("api")),
        ops.len() - SKIPPED.len(),
        "one generated module per operation of the spec, less those left out"
    );

    // Drive the demo through it.
    let script = root().join("tests/pyclient/drive_demo.py");
    let run = Command::new("python3")
        .arg(&script)
        .arg(&app.url)
        .arg(&app.admin_token)
        .env("PYTHONPATH", &out_dir)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .kill_on_drop(true)
        .output();
    let run = tokio::time::timeout(Duration::from_secs(300), run)
        .await
        .expect("drive_demo.py within 300 s")
        .expect("run python3");
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        run.status.success(),
        "drive_demo.py failed:\n{stdout}\n{stderr}"
    );
    let r: Value = serde_json::from_str(stdout.lines().last().unwrap_or_default())
        .unwrap_or_else(|e| panic!("drive_demo.py printed no JSON ({e}):\n{stdout}\n{stderr}"));
    eprintln!("drive_demo.py: {r}");

    assert!(r["trials"].as_i64().unwrap() >= 1, "{r}");
    assert_eq!(r["trial_frames"], 24, "the demo trial: {r}");
    assert!(r["digitization_points"].as_i64().unwrap() > 0, "{r}");
    assert_eq!(r["submit_status"], 202, "{r}");
    assert_eq!(r["job_kind"], "reconstruct", "{r}");
    assert_eq!(r["job_state"], "succeeded", "{r}");
    assert_eq!(r["reconstruction_digitization_id"], r["digitization_id"]);
    assert!(r["metrics_rows"].as_i64().unwrap() > 0, "{r}");
    let columns: Vec<&str> = r["metrics_columns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_str().unwrap())
        .collect();
    assert_eq!(&columns[..4], ["wing", "frame", "direction", "cut"], "{r}");
    assert!(!r["wings"].as_array().unwrap().is_empty(), "{r}");

    // The spec declares that answer a PNG of binary string bytes.
    let declared = &spec["paths"]["/api/v1/reconstructions/{reconstruction_id}/figures/{file}"]["get"]
        ["responses"]["200"]["content"]["image/png"]["schema"];
    assert_eq!(declared["$ref"], "#/components/schemas/Binary");
    let binary = &spec["components"]["schemas"]["Binary"];
    assert_eq!(
        (&binary["type"], &binary["format"]),
        (&"string".into(), &"binary".into())
    );
    let png = &r["figure"];
    assert_eq!(png["status"], 200, "{r}");
    assert_eq!(png["content_type"], "image/png", "as declared: {r}");
    assert_eq!(png["head_hex"], "89504e470d0a1a0a", "PNG signature: {r}");
    assert!(png["bytes"].as_i64().unwrap() > 1000, "{r}");
}

#[test]
fn warnings_are_parsed_from_the_generators_output() {
    let log = "Generating /tmp/x\nWarning(s) encountered while generating.\n\n\
        WARNING parsing POST /api/v1/bundles within trials.\n\n\
        Unsupported content type application/zip\n\n{\n  \"a\": 1\n}\n\n\
        WARNING parsing POST /api/v1/trials/{trial_id}/digitizations/import within digitizations. Endpoint will not be generated.\n\n\
        Unsupported content type text/csv\n\n\n\
        WARNING parsing GET /api/v1/x within jobs.\n\n\
        Cannot parse response for status code <obj> (Unsupported content_type image/svg+xml, image/png), response will be omitted from generated client\n\n{}\n\
        If you believe this was a mistake ...\n";
    let w = warnings(log);
    assert_eq!(w.len(), 3);
    assert_eq!(w[0].operation, "POST /api/v1/bundles");
    assert!(!w[0].skipped);
    assert_eq!(w[0].media_types, ["application/zip"]);
    assert_eq!(
        w[1].operation,
        "POST /api/v1/trials/{trial_id}/digitizations/import"
    );
    assert!(w[1].skipped);
    assert_eq!(w[1].media_types, ["text/csv"]);
    assert_eq!(w[2].media_types, ["image/svg+xml", "image/png"]);
}
