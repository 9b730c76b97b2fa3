//! `TestApp`: the real `nodus` binary, started on 127.0.0.1 with a fresh data directory.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use reqwest::{Client, Method, RequestBuilder, Response};
use serde_json::Value;

/// The `nodus` binary under test: `$NODUS_BIN` if set, else the workspace's own build for the
/// profile these tests were built with (built once per test run).
pub fn nodus_bin() -> PathBuf {
    static BIN: OnceLock<PathBuf> = OnceLock::new();
    BIN.get_or_init(|| {
        if let Some(p) = std::env::var_os("NODUS_BIN") {
            return PathBuf::from(p);
        }
        // The test executable lives in <target>/<profile>/deps/.
        let exe = std::env::current_exe().expect("test executable path");
        let profile_dir = exe
            .parent()
            .and_then(|deps| deps.parent())
            .expect("<target>/<profile>/deps layout")
            .to_path_buf();
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut build = Command::new(cargo);
        build.args(["build", "--quiet", "-p", "nodus", "--bin", "nodus"]);
        // The features the test run was built with (CI: `nodus/video`), so that this build
        // reuses that one instead of rebuilding the binary without them.
        if let Some(features) = std::env::var_os("NODUS_BUILD_FEATURES") {
            build.arg("--features").arg(features);
        }
        if profile_dir.file_name().is_some_and(|n| n == "release") {
            build.arg("--release");
        }
        let status = build
            .status()
            .expect("run cargo build for the nodus binary");
        assert!(status.success(), "cargo build of the nodus binary failed");
        profile_dir.join("nodus")
    })
    .clone()
}

/// A running `nodus serve` with its own temporary data directory, stopped on drop.
pub struct TestApp {
    /// `http://127.0.0.1:<port>`.
    pub url: String,
    /// The admin token printed on first start.
    pub admin_token: String,
    /// The data directory (deleted on drop).
    pub dir: tempfile::TempDir,
    pub client: Client,
    child: Child,
}

impl TestApp {
    /// Starts the binary on a free port (without the demo trial) and waits for it to print its
    /// URL and admin token.
    pub async fn spawn() -> TestApp {
        Self::spawn_with(&[]).await
    }

    /// As [`TestApp::spawn`], with extra `nodus serve` arguments.
    pub async fn spawn_with(extra: &[&str]) -> TestApp {
        Self::launch(extra, false).await
    }

    /// As [`TestApp::spawn`], but seeding the demo trial as a first start does by default.
    pub async fn spawn_seeded() -> TestApp {
        Self::launch(&[], true).await
    }

    /// As [`TestApp::spawn_seeded`], with extra `nodus serve` arguments.
    pub async fn spawn_seeded_with(extra: &[&str]) -> TestApp {
        Self::launch(extra, true).await
    }

    async fn launch(extra: &[&str], demo: bool) -> TestApp {
        let dir = tempfile::tempdir().expect("temp dir");
        let (child, url, token) = start(&dir.path().join("data"), extra, demo);
        TestApp {
            url,
            admin_token: token.expect("first start prints an admin token"),
            dir,
            client: Client::builder()
                .timeout(Duration::from_secs(30))
                .build()
                .unwrap(),
            child,
        }
    }

    /// The server's resident memory (`VmRSS` of `/proc/<pid>/status`), in KiB; `None` where
    /// there is no `/proc` (not Linux).
    pub fn rss_kib(&self) -> Option<u64> {
        let status = std::fs::read_to_string(format!("/proc/{}/status", self.child.id())).ok()?;
        status
            .lines()
            .find_map(|l| l.strip_prefix("VmRSS:"))
            .and_then(|v| v.split_whitespace().next())
            .and_then(|kib| kib.parse().ok())
    }

    /// Kills the server at once (SIGKILL: no shutdown, no cleanup), as a crash would.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Kills the server (if running) and starts it again on the same data directory, with
    /// `extra` arguments; the URL changes, the admin token stays valid.
    pub async fn restart(&mut self, extra: &[&str]) {
        self.kill();
        let (child, url, _) = start(&self.dir.path().join("data"), extra, false);
        self.child = child;
        self.url = url;
    }

    /// A request to `path` (absolute, e.g. `/api/v1/trials`) without credentials.
    pub fn anon(&self, method: Method, path: &str) -> RequestBuilder {
        self.client.request(method, format!("{}{path}", self.url))
    }

    /// A request with a bearer token.
    pub fn req(&self, method: Method, path: &str, token: &str) -> RequestBuilder {
        self.anon(method, path).bearer_auth(token)
    }

    /// A request as the first-start admin.
    pub fn admin(&self, method: Method, path: &str) -> RequestBuilder {
        self.req(method, path, &self.admin_token)
    }

    /// Creates a user with `role` and returns a token for them.
    pub async fn user_with_token(&self, username: &str, role: &str) -> String {
        let user = self
            .admin(Method::POST, "/api/v1/users")
            .json(&serde_json::json!({"username": username, "role": role}))
            .send()
            .await
            .unwrap();
        assert_eq!(user.status(), 201, "create user {username}");
        let id = json(user).await["id"].as_i64().unwrap();
        let token = self
            .admin(Method::POST, "/api/v1/tokens")
            .json(&serde_json::json!({"name": "test", "user_id": id}))
            .send()
            .await
            .unwrap();
        assert_eq!(token.status(), 201, "create token for {username}");
        json(token).await["token"].as_str().unwrap().to_string()
    }

    /// A new digitization of trial `trial` by the user of `token` (201): its location.
    pub async fn new_digitization(&self, trial: i64, token: &str) -> String {
        let res = self
            .req(
                Method::POST,
                &format!("/api/v1/trials/{trial}/digitizations"),
                token,
            )
            .json(&serde_json::json!({}))
            .send()
            .await
            .unwrap();
        assert_eq!(res.status(), 201);
        res.headers()["location"].to_str().unwrap().to_string()
    }

    /// Creates a study, a trial in it and returns `(study_id, trial_id)`.
    pub async fn study_and_trial(&self) -> (i64, i64) {
        let study = self
            .admin(Method::POST, "/api/v1/studies")
            .json(&serde_json::json!({"name": "Erythemis 2026"}))
            .send()
            .await
            .unwrap();
        assert_eq!(study.status(), 201);
        let study_id = json(study).await["id"].as_i64().unwrap();
        let trial = self
            .admin(Method::POST, "/api/v1/trials")
            .json(&serde_json::json!({
                "study_id": study_id, "name": "flight 1", "species": "Erythemis simplicicollis",
                "frame_rate_hz": 1000.0, "frame_count": 200
            }))
            .send()
            .await
            .unwrap();
        assert_eq!(trial.status(), 201);
        (study_id, json(trial).await["id"].as_i64().unwrap())
    }
}

/// Starts `nodus serve` on `data` and waits for it to print its URL (and, on a first start,
/// the admin token).
fn start(data: &std::path::Path, extra: &[&str], demo: bool) -> (Child, String, Option<String>) {
    let mut child = Command::new(nodus_bin())
        .arg("serve")
        .args(["--port", "0", "--data-dir"])
        .arg(data)
        .args(if demo { None } else { Some("--no-demo") })
        .args(extra)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start nodus");
    let stdout = child.stdout.take().expect("piped stdout");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let deadline = Instant::now() + Duration::from_secs(60);
    let (mut url, mut token) = (None, None);
    while url.is_none() {
        let left = deadline.saturating_duration_since(Instant::now());
        let line = rx
            .recv_timeout(left)
            .expect("nodus printed its URL in time");
        if line.contains("token") {
            token = line.split_whitespace().last().map(String::from);
        }
        if let Some(rest) = line.split("http://").nth(1) {
            let host = rest.split('/').next().unwrap_or_default();
            url = Some(format!("http://{host}"));
        }
    }
    (child, url.unwrap(), token)
}

impl Drop for TestApp {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The JSON body of a response.
pub async fn json(res: Response) -> Value {
    res.json().await.expect("a JSON body")
}

/// Asserts that `res` is a problem with `status`, and returns its body.
pub async fn problem(res: Response, status: u16) -> Value {
    assert_eq!(res.status().as_u16(), status, "status");
    let ct = res
        .headers()
        .get("content-type")
        .and_then(|v| v.to_str().ok())
        .unwrap_or_default()
        .to_string();
    assert_eq!(ct, "application/problem+json", "problem content type");
    let request_id = res
        .headers()
        .get("x-request-id")
        .and_then(|v| v.to_str().ok())
        .unwrap_or_default()
        .to_string();
    let body = json(res).await;
    assert_eq!(body["status"].as_u64(), Some(u64::from(status)), "{body}");
    assert!(
        body["title"].is_string() && body["type"].is_string(),
        "{body}"
    );
    assert!(
        !body["detail"].as_str().unwrap_or_default().is_empty(),
        "{body}"
    );
    assert!(!request_id.is_empty(), "x-request-id header");
    assert_eq!(
        body["request_id"].as_str(),
        Some(request_id.as_str()),
        "{body}"
    );
    body
}
