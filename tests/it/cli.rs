//! The command line: help, and the admin commands against a real data directory.

use std::process::Command;

use reqwest::Method;

use crate::support::{TestApp, nodus_bin};

/// `nodus --help` lists the subcommands, `serve` first.
#[test]
fn help_lists_subcommands() {
    let out = Command::new(nodus_bin()).arg("--help").output().unwrap();
    assert!(out.status.success());
    let help = String::from_utf8(out.stdout).unwrap();
    for sub in ["serve", "migrate", "user", "token", "openapi"] {
        assert!(help.contains(sub), "--help lacks {sub}:\n{help}");
    }
}

/// `nodus migrate` creates a database; `nodus user create` and `nodus token create` make an
/// account whose printed token the server then accepts; `nodus token revoke` ends it.
#[tokio::test]
async fn admin_commands_share_the_servers_database() {
    let app = TestApp::spawn().await;
    let data = app.dir.path().join("data");
    let run = |args: &[&str]| {
        let out = Command::new(nodus_bin())
            .args(args)
            .arg("--data-dir")
            .arg(&data)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "nodus {args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    let ready = crate::support::json(app.anon(Method::GET, "/readyz").send().await.unwrap()).await;
    let version = ready["schema_version"].as_i64().unwrap();
    assert!(run(&["migrate"]).contains(&format!("schema version {version}")));
    run(&["user", "create", "--username", "ana", "--role", "viewer"]);
    let token = run(&["token", "create", "--username", "ana", "--name", "laptop"]);
    let token = token.trim();
    let me = app
        .req(Method::GET, "/api/v1/auth/me", token)
        .send()
        .await
        .unwrap();
    assert_eq!(me.status(), 200);
    let listing = run(&["token", "list"]);
    let prefix = token.split('_').nth(1).unwrap();
    assert!(
        listing.contains(prefix) && listing.contains("laptop"),
        "{listing}"
    );
    run(&["token", "revoke", prefix]);
    let me = app
        .req(Method::GET, "/api/v1/auth/me", token)
        .send()
        .await
        .unwrap();
    assert_eq!(me.status(), 401);
    assert!(run(&["user", "list"]).contains("ana"));
}

/// Bad arguments fail with a message and a non-zero exit.
#[test]
fn bad_arguments_fail_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let out = Command::new(nodus_bin())
        .args(["user", "create", "--username", "no spaces", "--data-dir"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--username"));
}
