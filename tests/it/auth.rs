//! Authentication and roles: tokens, browser sessions with CSRF, and the role of every route
//! class.

use reqwest::Method;
use reqwest::header::{COOKIE, SET_COOKIE};
use serde_json::json;

use crate::support::{TestApp, json, problem};

/// Without credentials, with an unknown token or a malformed header, every protected route
/// answers 401 with a problem, `WWW-Authenticate` and `Connection: close`.
#[tokio::test]
async fn protected_routes_need_credentials() {
    let app = TestApp::spawn().await;
    for (method, path) in [
        (Method::GET, "/api/v1/trials"),
        (Method::POST, "/api/v1/trials"),
        (Method::GET, "/api/v1/studies/1"),
        (Method::GET, "/api/v1/users"),
        (Method::GET, "/api/v1/tokens"),
        (Method::GET, "/api/v1/auth/me"),
        (Method::DELETE, "/api/v1/cameras/1"),
    ] {
        let res = app.anon(method.clone(), path).send().await.unwrap();
        assert!(res.headers().contains_key("www-authenticate"));
        // Refused before any body is read: the connection is closed, and says so.
        assert_eq!(
            res.headers().get("connection").map(|v| v.as_bytes()),
            Some(&b"close"[..]),
            "{method} {path}"
        );
        problem(res, 401).await;
        let res = app
            .req(method.clone(), path, "nodus_AAAAAAAA_not-a-real-token")
            .send()
            .await
            .unwrap();
        let body = problem(res, 401).await;
        assert!(
            body["detail"].as_str().unwrap().contains("unknown"),
            "{body}"
        );
        let res = app
            .anon(method.clone(), path)
            .header("authorization", "Basic YWRtaW46YWRtaW4=")
            .send()
            .await
            .unwrap();
        problem(res, 401).await;
    }
}

/// A revoked token stops working at once, and says so.
#[tokio::test]
async fn revoked_tokens_are_refused() {
    let app = TestApp::spawn().await;
    let created = app
        .admin(Method::POST, "/api/v1/tokens")
        .json(&json!({"name": "short-lived", "expires_in_days": 1}))
        .send()
        .await
        .unwrap();
    assert_eq!(created.status(), 201);
    let location = created.headers()["location"].to_str().unwrap().to_string();
    let body = json(created).await;
    let token = body["token"].as_str().unwrap().to_string();
    assert!(token.starts_with("nodus_"));
    assert!(body["expires_at"].is_string());
    let ok = app
        .req(Method::GET, "/api/v1/auth/me", &token)
        .send()
        .await
        .unwrap();
    assert_eq!(ok.status(), 200);
    assert_eq!(json(ok).await["via"], "token");

    // Listing shows the token without its secret.
    let list = json(
        app.admin(Method::GET, "/api/v1/tokens")
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(list["count"], 2);
    assert!(
        !list.to_string().contains(&token),
        "a listing leaked a secret"
    );

    let res = app.admin(Method::DELETE, &location).send().await.unwrap();
    assert_eq!(res.status(), 204);
    let res = app
        .req(Method::GET, "/api/v1/auth/me", &token)
        .send()
        .await
        .unwrap();
    let body = problem(res, 401).await;
    assert!(
        body["detail"].as_str().unwrap().contains("revoked"),
        "{body}"
    );
    let shown = json(app.admin(Method::GET, &location).send().await.unwrap()).await;
    assert!(shown["revoked_at"].is_string());
    assert!(shown["last_used_at"].is_string());
}

/// Viewers read; operators read (and later digitize); admins also write structure and manage
/// accounts. Each route class is checked for each role.
#[tokio::test]
async fn roles_are_enforced_on_every_route_class() {
    let app = TestApp::spawn().await;
    let (study_id, trial_id) = app.study_and_trial().await;
    let viewer = app.user_with_token("vera", "viewer").await;
    let operator = app.user_with_token("otto", "operator").await;
    let new_trial = json!({"study_id": study_id, "name": "t2", "frame_rate_hz": 1000.0});
    for token in [&viewer, &operator] {
        // Reads are open to every role.
        for path in [
            "/api/v1/studies".to_string(),
            format!("/api/v1/trials/{trial_id}"),
            format!("/api/v1/trials/{trial_id}/cameras"),
            "/api/v1/auth/me".to_string(),
            "/api/v1/tokens".to_string(),
        ] {
            let res = app.req(Method::GET, &path, token).send().await.unwrap();
            assert_eq!(res.status(), 200, "GET {path}");
        }
        // Structure and accounts are admin's.
        let writes = [
            (
                Method::POST,
                "/api/v1/studies".to_string(),
                json!({"name": "x"}),
            ),
            (
                Method::POST,
                "/api/v1/trials".to_string(),
                new_trial.clone(),
            ),
            (
                Method::PATCH,
                format!("/api/v1/trials/{trial_id}"),
                json!({"notes": "x"}),
            ),
            (
                Method::POST,
                format!("/api/v1/trials/{trial_id}/cameras"),
                json!({"name": "c", "width_px": 8, "height_px": 8}),
            ),
            (
                Method::POST,
                "/api/v1/users".to_string(),
                json!({"username": "z", "role": "admin"}),
            ),
        ];
        for (method, path, body) in writes {
            let res = app
                .req(method.clone(), &path, token)
                .json(&body)
                .send()
                .await
                .unwrap();
            let body = problem(res, 403).await;
            assert!(
                body["detail"].as_str().unwrap().contains("admin"),
                "{method} {path}"
            );
        }
        for (method, path) in [
            (Method::DELETE, format!("/api/v1/trials/{trial_id}")),
            (Method::GET, "/api/v1/users".to_string()),
        ] {
            let res = app.req(method.clone(), &path, token).send().await.unwrap();
            problem(res, 403).await;
        }
        // Nobody but admins raises their own role.
        let me = json(
            app.req(Method::GET, "/api/v1/auth/me", token)
                .send()
                .await
                .unwrap(),
        )
        .await;
        let id = me["user"]["id"].as_i64().unwrap();
        let res = app
            .req(Method::PATCH, &format!("/api/v1/users/{id}"), token)
            .json(&json!({"role": "admin"}))
            .send()
            .await
            .unwrap();
        problem(res, 403).await;
        // ...but everyone may rename themselves.
        let res = app
            .req(Method::PATCH, &format!("/api/v1/users/{id}"), token)
            .json(&json!({"display_name": "Dr. Who"}))
            .send()
            .await
            .unwrap();
        assert_eq!(res.status(), 200);
    }
    // A viewer cannot read another account or list its tokens.
    let res = app
        .req(Method::GET, "/api/v1/users/1", &viewer)
        .send()
        .await
        .unwrap();
    problem(res, 403).await;
    let res = app
        .req(Method::GET, "/api/v1/tokens?user_id=1", &viewer)
        .send()
        .await
        .unwrap();
    problem(res, 403).await;
}

/// The last enabled admin can neither be demoted nor disabled; a disabled account's tokens
/// stop working.
#[tokio::test]
async fn accounts_keep_an_admin_and_disabling_locks_out() {
    let app = TestApp::spawn().await;
    let res = app
        .admin(Method::PATCH, "/api/v1/users/1")
        .json(&json!({"role": "viewer"}))
        .send()
        .await
        .unwrap();
    problem(res, 409).await;
    let token = app.user_with_token("olga", "operator").await;
    let me = json(
        app.req(Method::GET, "/api/v1/auth/me", &token)
            .send()
            .await
            .unwrap(),
    )
    .await;
    let id = me["user"]["id"].as_i64().unwrap();
    let res = app
        .admin(Method::PATCH, &format!("/api/v1/users/{id}"))
        .json(&json!({"disabled": true}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    let res = app
        .req(Method::GET, "/api/v1/auth/me", &token)
        .send()
        .await
        .unwrap();
    let body = problem(res, 401).await;
    assert!(body["detail"].as_str().unwrap().contains("disabled"));
    // Usernames are unique regardless of case.
    let res = app
        .admin(Method::POST, "/api/v1/users")
        .json(&json!({"username": "OLGA", "role": "viewer"}))
        .send()
        .await
        .unwrap();
    problem(res, 409).await;
}

/// Browser login: argon2id password, HttpOnly cookie, CSRF token required on writes made with
/// the cookie, logout ends the session; wrong passwords are 401.
#[tokio::test]
async fn browser_sessions_need_csrf_on_writes() {
    let app = TestApp::spawn().await;
    let res = app
        .admin(Method::POST, "/api/v1/users")
        .json(&json!({"username": "lab", "role": "admin", "password": "correct horse battery"}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);
    let res = app
        .anon(Method::POST, "/api/v1/auth/login")
        .json(&json!({"username": "lab", "password": "wrong password!"}))
        .send()
        .await
        .unwrap();
    problem(res, 401).await;
    let res = app
        .anon(Method::POST, "/api/v1/auth/login")
        .json(&json!({"username": "lab", "password": "correct horse battery"}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    let set_cookie = res.headers()[SET_COOKIE].to_str().unwrap().to_string();
    assert!(set_cookie.contains("HttpOnly") && set_cookie.contains("SameSite=Lax"));
    let cookie = set_cookie.split(';').next().unwrap().to_string();
    let csrf = json(res).await["csrf_token"].as_str().unwrap().to_string();

    let me = app
        .anon(Method::GET, "/api/v1/auth/me")
        .header(COOKIE, &cookie)
        .send()
        .await
        .unwrap();
    assert_eq!(me.status(), 200);
    assert_eq!(json(me).await["via"], "session");

    let study = json!({"name": "from the browser"});
    let res = app
        .anon(Method::POST, "/api/v1/studies")
        .header(COOKIE, &cookie)
        .json(&study)
        .send()
        .await
        .unwrap();
    let body = problem(res, 403).await;
    assert!(body["detail"].as_str().unwrap().contains("CSRF"));
    let res = app
        .anon(Method::POST, "/api/v1/studies")
        .header(COOKIE, &cookie)
        .header("x-csrf-token", "wrong")
        .json(&study)
        .send()
        .await
        .unwrap();
    problem(res, 403).await;
    let res = app
        .anon(Method::POST, "/api/v1/studies")
        .header(COOKIE, &cookie)
        .header("x-csrf-token", &csrf)
        .json(&study)
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);

    let res = app
        .anon(Method::POST, "/api/v1/auth/logout")
        .header(COOKIE, &cookie)
        .header("x-csrf-token", &csrf)
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 204);
    let me = app
        .anon(Method::GET, "/api/v1/auth/me")
        .header(COOKIE, &cookie)
        .send()
        .await
        .unwrap();
    problem(me, 401).await;
}
