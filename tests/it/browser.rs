//! The browser app in a real headless Chromium (Debian's `chromium` + `chromium-driver`),
//! driven over WebDriver against a real `nodus` on 127.0.0.1 with the demo trial.
//!
//! Skipped, with a message, when `chromedriver` is not installed, unless
//! `NODUS_REQUIRE_BROWSER=1` (set by `.ci/run`, which installs it). Screenshots of each main
//! screen are written to `target/screenshots/` for review.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fantoccini::actions::{InputSource, MOUSE_BUTTON_LEFT, MouseActions, PointerAction};
use fantoccini::wd::WebDriverCompatibleCommand;
use fantoccini::{Client, ClientBuilder, Locator};
use reqwest::Method;
use serde_json::{Value, json as j};

use crate::support::{TestApp, json};

const CHROMEDRIVER: &str = "/usr/bin/chromedriver";
const CHROMIUM: &str = "/usr/bin/chromium";

/// `chromedriver` on a free port, killed on drop.
struct Driver {
    child: Child,
    url: String,
    _profile: tempfile::TempDir,
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn browser_available() -> bool {
    let present =
        std::path::Path::new(CHROMEDRIVER).exists() && std::path::Path::new(CHROMIUM).exists();
    if !present {
        assert!(
            std::env::var("NODUS_REQUIRE_BROWSER").as_deref() != Ok("1"),
            "NODUS_REQUIRE_BROWSER=1 but {CHROMEDRIVER} or {CHROMIUM} is missing"
        );
        eprintln!(
            "SKIPPED: browser test needs {CHROMIUM} and {CHROMEDRIVER} (apt install chromium chromium-driver)"
        );
    }
    present
}

async fn start_browser() -> (Driver, Client) {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let child = Command::new(CHROMEDRIVER)
        .arg(format!("--port={port}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start chromedriver");
    let profile = tempfile::tempdir().unwrap();
    let driver = Driver {
        child,
        url: format!("http://127.0.0.1:{port}"),
        _profile: profile,
    };
    // The flags keep Chromium off the network (this machine has none) and headless.
    let caps = j!({
        "browserName": "chrome",
        "goog:chromeOptions": {
            "binary": CHROMIUM,
            // WebGL (the 3D viewers) through SwiftShader, Chromium's software renderer.
            "args": ["--headless", "--no-sandbox", "--use-angle=swiftshader",
                     "--enable-unsafe-swiftshader", "--disable-quic",
                     "--no-first-run", "--disable-background-networking",
                     "--disable-component-update", "--disable-sync", "--window-size=1920,1080",
                     format!("--user-data-dir={}", driver._profile.path().display())]
        }
    });
    let caps: serde_json::Map<String, Value> = caps.as_object().unwrap().clone();
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let attempt = ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
            .capabilities(caps.clone())
            .connect(&driver.url)
            .await;
        match attempt {
            Ok(client) => return (driver, client),
            Err(e) if Instant::now() < deadline => {
                eprintln!("waiting for chromedriver: {e}");
                tokio::time::sleep(Duration::from_millis(300)).await;
            }
            Err(e) => panic!("chromedriver did not start: {e}"),
        }
    }
}

/// A Chrome DevTools Protocol command through chromedriver's `goog/cdp/execute` endpoint.
#[derive(Debug)]
struct Cdp {
    cmd: &'static str,
    params: Value,
}

impl WebDriverCompatibleCommand for Cdp {
    fn endpoint(
        &self,
        base: &url::Url,
        session: Option<&str>,
    ) -> Result<url::Url, url::ParseError> {
        base.join(&format!(
            "session/{}/goog/cdp/execute",
            session.unwrap_or_default()
        ))
    }

    fn method_and_body(&self, _url: &url::Url) -> (http::Method, Option<String>) {
        let body = j!({"cmd": self.cmd, "params": self.params}).to_string();
        (http::Method::POST, Some(body))
    }
}

/// Takes the page's network away (or gives it back), as a dropped Wi-Fi would.
async fn set_offline(c: &Client, offline: bool) {
    c.issue_cmd(Cdp {
        cmd: "Network.enable",
        params: j!({}),
    })
    .await
    .unwrap();
    c.issue_cmd(Cdp {
        cmd: "Network.emulateNetworkConditions",
        params: j!({"offline": offline, "latency": 0, "downloadThroughput": -1, "uploadThroughput": -1}),
    })
    .await
    .unwrap();
}

fn screenshot_dir() -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target"));
    let dir = target.join("screenshots");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

async fn shot(c: &Client, name: &str) {
    let png = c.screenshot().await.unwrap();
    std::fs::write(screenshot_dir().join(format!("{name}.png")), png).unwrap();
}

/// Polls `script` (a JS expression returning a value) until it is truthy.
async fn wait_js(c: &Client, script: &str, what: &str) -> Value {
    // Generous: debug builds on a loaded 2-core CI machine render figures slowly, and the
    // reconstruction page's figures queue behind its accuracy scoring, which the default marker
    // layout's larger cages (200–216 control vertices, was 119–130) made slower.
    let deadline = Instant::now() + Duration::from_secs(300);
    loop {
        let v = c
            .execute(&format!("return ({script});"), vec![])
            .await
            .unwrap();
        if !(v.is_null() || v == Value::Bool(false) || v == j!(0) || v == j!("")) {
            return v;
        }
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        tokio::time::sleep(Duration::from_millis(150)).await;
    }
}

/// The app reported no errors and loaded no resource that failed.
async fn assert_clean(c: &Client, page: &str) {
    let errors = c
        .execute("return window.nodusErrors || ['no error hook'];", vec![])
        .await
        .unwrap();
    assert_eq!(errors, j!([]), "errors on {page}");
    let failed = c
        .execute(
            "return performance.getEntriesByType('resource').filter(e => e.responseStatus >= 400).map(e => e.name + ' ' + e.responseStatus);",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(failed, j!([]), "failed loads on {page}");
}

/// Clicks canvas `view` at image point (u, v) px in upper-left-1 (the demo's convention).
/// Returns the view's zoom (CSS px per image px).
async fn click_image(c: &Client, camera_id: i64, u: f64, v: f64) -> f64 {
    let canvas = c
        .find(Locator::Id(&format!("view-{camera_id}")))
        .await
        .unwrap();
    // The view starts fitted: zoom = min(w/W, h/H), image centre at the canvas centre, and
    // WebDriver's element offsets are from the element's centre.
    let geom = c
        .execute(
            "const r = arguments[0].getBoundingClientRect(); return [r.width, r.height];",
            vec![serde_json::to_value(&canvas).unwrap()],
        )
        .await
        .unwrap();
    let (w, h) = (geom[0].as_f64().unwrap(), geom[1].as_f64().unwrap());
    let (iw, ih) = (1024.0, 1024.0);
    let zoom = (w / iw).min(h / ih);
    let (x, y) = ((u - 0.5 - iw / 2.0) * zoom, (v - 0.5 - ih / 2.0) * zoom);
    let mouse = MouseActions::new("mouse".into())
        .then(PointerAction::MoveToElement {
            element: canvas,
            duration: None,
            x,
            y,
        })
        .then(PointerAction::Down {
            button: MOUSE_BUTTON_LEFT,
        })
        .then(PointerAction::Up {
            button: MOUSE_BUTTON_LEFT,
        });
    c.perform_actions(mouse).await.unwrap();
    zoom
}

/// Log in, open the demo trial, start a digitization, click one marker in two views, see the
/// epipolar line and the residual, reload and find the clicks saved.
#[tokio::test]
async fn digitize_a_marker_in_two_views_and_find_it_saved() {
    if !browser_available() {
        return;
    }
    // The reconstruction page asks for four figures, the accuracy table and the 3D meshes at
    // once; in a debug build on 2 cores each takes 15–25 s alone with the default marker
    // layout's cages (200–216 control vertices), so together they pass the 30 s request limit
    // and are answered 408. A release build answers in a fraction of that; the limit is raised
    // here rather than for the product (making derived results cheap is issue 21).
    let app = TestApp::spawn_seeded_with(&["--request-timeout-s", "600"]).await;
    let trial = wait_for_demo(&app).await;
    let trial_id = trial["id"].as_i64().unwrap();
    assert_eq!(trial["image_convention"], "upper-left-1");
    // An operator with a password, for the browser login.
    let res = app
        .admin(Method::POST, "/api/v1/users")
        .json(&j!({"username": "ana", "role": "operator", "display_name": "Ana", "password": "correct horse battery"}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);
    // Where the demo's first operator clicked pt1 in frame 0: real marker positions.
    let cams = json(
        app.admin(Method::GET, &format!("/api/v1/trials/{trial_id}/cameras"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    let cam_ids: Vec<i64> = cams["results"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["id"].as_i64().unwrap())
        .collect();
    let digs = json(
        app.admin(
            Method::GET,
            &format!("/api/v1/trials/{trial_id}/digitizations"),
        )
        .send()
        .await
        .unwrap(),
    )
    .await;
    let first = digs["results"][0]["id"].as_i64().unwrap();
    let pts = json(
        app.admin(
            Method::GET,
            &format!("/api/v1/digitizations/{first}/points?frame_to=0"),
        )
        .send()
        .await
        .unwrap(),
    )
    .await;
    let click_of = |cam: i64| {
        pts["points"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["marker"] == "pt1" && p["camera_id"] == cam)
            .map(|p| (p["u"].as_f64().unwrap(), p["v"].as_f64().unwrap()))
    };
    let (a, b) = (
        click_of(cam_ids[0]).expect("pt1 in cam 1"),
        click_of(cam_ids[1]).expect("pt1 in cam 2"),
    );

    // Camera 3 runs one frame behind: trial frame G shows its frame G + 1.
    let res = app
        .admin(
            Method::PUT,
            &format!("/api/v1/cameras/{}/frame-offset", cam_ids[2]),
        )
        .json(&j!({"offset_frames": 1.0}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);

    let (_driver, c) = start_browser().await;
    log_in(&c, &app, "ana", "correct horse battery", Some("01-login")).await;
    c.wait()
        .for_element(Locator::Css(".trial-link"))
        .await
        .unwrap();
    shot(&c, "02-home").await;
    assert_clean(&c, "home").await;
    c.find(Locator::Css(".trial-link"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    c.wait()
        .for_element(Locator::Id("start-digitization"))
        .await
        .unwrap();
    shot(&c, "03-trial").await;
    // Operators by name and times in local time, not ids and raw ISO strings.
    let text = c
        .execute(
            "return document.getElementById('main').textContent;",
            vec![],
        )
        .await
        .unwrap();
    let text = text.as_str().unwrap();
    assert!(
        !text.contains("operator #"),
        "operators shown by id: {text}"
    );
    let iso = c
        .execute(
            r"return /\d{4}-\d\d-\d\dT\d\d:\d\d/.test(document.getElementById('main').textContent);",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(iso, j!(false), "raw ISO times on the trial page: {text}");
    c.find(Locator::Id("start-digitization"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    c.wait()
        .for_element(Locator::Id(&format!("view-{}", cam_ids[0])))
        .await
        .unwrap();
    wait_js(
        &c,
        "document.querySelector('.marker.current')?.dataset.marker === 'pt1'",
        "pt1 current",
    )
    .await;

    // pt1 in camera 1: its epipolar line appears in camera 2.
    let zoom = click_image(&c, cam_ids[0], a.0, a.1).await;
    wait_js(
        &c,
        &format!(
            "document.getElementById('view-{}').dataset.epipolar === '1'",
            cam_ids[1]
        ),
        "epipolar line in camera 2",
    )
    .await;
    // … then in camera 2: triangulated, with a residual and a reprojection in camera 3.
    click_image(&c, cam_ids[1], b.0, b.1).await;
    let residual = wait_js(&c, "/residual [0-9.]+ px/.test(document.getElementById('residual').textContent) && document.getElementById('residual').textContent", "the residual").await;
    eprintln!("digitizer says: {residual}");
    wait_js(
        &c,
        &format!(
            "document.getElementById('view-{}').dataset.reprojected",
            cam_ids[2]
        ),
        "reprojection in camera 3",
    )
    .await;
    wait_js(
        &c,
        "document.getElementById('save-state').textContent === 'All changes saved'",
        "autosave",
    )
    .await;
    shot(&c, "04-digitizer").await;
    assert_clean(&c, "digitizer").await;
    // The offset camera's view loaded its frames 1, 2, … for trial frames 0, 1, …, never 0.
    let loaded = c
        .execute(
            &format!(
                "return performance.getEntriesByType('resource').map(e => e.name)\
                 .filter(n => n.includes('/cameras/{}/frames/'))\
                 .map(n => Number(n.split('/frames/')[1]));",
                cam_ids[2]
            ),
            vec![],
        )
        .await
        .unwrap();
    let loaded: Vec<i64> = serde_json::from_value(loaded).unwrap();
    assert!(loaded.contains(&1) && !loaded.contains(&0), "{loaded:?}");

    // Reload: the two clicks are back (from the server, not from a local queue).
    c.execute("localStorage.removeItem(Object.keys(localStorage).find(k => k.startsWith('nodus.pending.')) || 'none');", vec![]).await.unwrap();
    c.refresh().await.unwrap();
    wait_js(
        &c,
        "document.querySelector('.marker[data-marker=pt1] .n')?.textContent === '2/3'",
        "pt1 with 2 of 3 views after reload",
    )
    .await;
    let hash = c.execute("return location.hash;", vec![]).await.unwrap();
    let dig_id: i64 = hash
        .as_str()
        .unwrap()
        .rsplit('/')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    let saved = json(
        app.admin(
            Method::GET,
            &format!("/api/v1/digitizations/{dig_id}/points"),
        )
        .send()
        .await
        .unwrap(),
    )
    .await;
    let saved = saved["points"].as_array().unwrap();
    assert_eq!(saved.len(), 2, "{saved:?}");
    // WebDriver moves the pointer to whole CSS px from the element's (rounded) centre: up to
    // 1 CSS px off per axis, i.e. 1/zoom image px, plus rounding of the centre itself.
    let tol = 1.5 / zoom;
    for (p, (cam, uv)) in saved.iter().zip([(cam_ids[0], a), (cam_ids[1], b)]) {
        assert_eq!(p["marker"], "pt1");
        assert_eq!(p["camera_id"], cam);
        let du = p["u"].as_f64().unwrap() - uv.0;
        let dv = p["v"].as_f64().unwrap() - uv.1;
        assert!(
            du.abs() <= tol && dv.abs() <= tol,
            "click landed {du:.2}, {dv:.2} px from the target (tolerance {tol:.2} px)"
        );
    }
    shot(&c, "05-digitizer-reloaded").await;
    assert_clean(&c, "digitizer after reload").await;

    // The connection drops: a click is kept in the browser and said to be unsaved; when the
    // network is back it is sent without anyone pressing anything.
    let demo_click = |marker: &str, cam: i64| {
        pts["points"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["marker"] == marker && p["camera_id"] == cam)
            .map(|p| (p["u"].as_f64().unwrap(), p["v"].as_f64().unwrap()))
    };
    // A marker of another span-wise station than pt1 (pt4 onwards on the default layout:
    // pt2 and pt3 share pt1's chord, ≈ 2 mm apart, within the click radius at the views'
    // zoom, so a click there would grab pt1), clicked by the demo operator in camera 1.
    let far = (4..=18)
        .map(|k| format!("pt{k}"))
        .find(|m| demo_click(m, cam_ids[0]).is_some())
        .expect("a marker of another station clicked by the demo operator in frame 0");
    c.execute(
        &format!("document.querySelector('.marker[data-marker={far}]').click();"),
        vec![],
    )
    .await
    .unwrap();
    set_offline(&c, true).await;
    let (u, v) = demo_click(&far, cam_ids[0]).expect("found above");
    click_image(&c, cam_ids[0], u, v).await;
    wait_js(
        &c,
        "document.getElementById('save-state').textContent.startsWith('Offline: 1 unsaved')",
        "the offline indicator",
    )
    .await;
    let queued = c
        .execute("return Object.keys(localStorage).filter(k => k.startsWith('nodus.pending.')).map(k => localStorage.getItem(k)).join('');", vec![])
        .await
        .unwrap();
    assert!(
        queued.as_str().unwrap().contains(&format!("\"{far}\"")),
        "queued locally: {queued}"
    );
    shot(&c, "06-digitizer-offline").await;
    set_offline(&c, false).await;
    wait_js(
        &c,
        "document.getElementById('save-state').textContent === 'All changes saved'",
        "the queued click sent after reconnecting",
    )
    .await;

    // Someone else writes the same digitization: the next autosave is refused (412), the app
    // says so instead of overwriting, and "keep mine" merges both.
    let etag = app
        .admin(
            Method::GET,
            &format!("/api/v1/digitizations/{dig_id}/points"),
        )
        .send()
        .await
        .unwrap()
        .headers()["etag"]
        .to_str()
        .unwrap()
        .to_string();
    let res = app
        .admin(Method::PATCH, &format!("/api/v1/digitizations/{dig_id}/points"))
        .header("if-match", etag)
        .json(&j!({"upserts": [{"marker": "pt5", "camera_id": cam_ids[2], "frame": 0, "u": 100.0, "v": 200.0}]}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200, "the other writer's batch");
    // A marker near the tip (pt10–pt18), far from the clicks made so far, so the click places
    // rather than grabs.
    let tip = (10..=18)
        .rev()
        .map(|k| format!("pt{k}"))
        .find(|m| *m != far && demo_click(m, cam_ids[1]).is_some())
        .expect("a marker near the tip clicked by the demo operator in frame 0");
    c.execute(
        &format!("document.querySelector('.marker[data-marker={tip}]').click();"),
        vec![],
    )
    .await
    .unwrap();
    let (u, v) = demo_click(&tip, cam_ids[1]).expect("found above");
    click_image(&c, cam_ids[1], u, v).await;
    wait_js(&c, "document.getElementById('conflict').style.display !== 'none' && document.getElementById('conflict').textContent.includes('Someone else changed')", "the conflict banner").await;
    shot(&c, "07-digitizer-conflict").await;
    c.find(Locator::Id("keep-mine"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    wait_js(
        &c,
        "document.getElementById('save-state').textContent === 'All changes saved'",
        "saved after keeping mine",
    )
    .await;
    let saved = json(
        app.admin(
            Method::GET,
            &format!("/api/v1/digitizations/{dig_id}/points"),
        )
        .send()
        .await
        .unwrap(),
    )
    .await;
    let keys: Vec<(String, i64)> = saved["points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            (
                p["marker"].as_str().unwrap().to_string(),
                p["camera_id"].as_i64().unwrap(),
            )
        })
        .collect();
    for want in [
        ("pt1", cam_ids[0]),
        ("pt1", cam_ids[1]),
        (far.as_str(), cam_ids[0]),
        (tip.as_str(), cam_ids[1]),
        ("pt5", cam_ids[2]),
    ] {
        assert!(
            keys.contains(&(want.0.to_string(), want.1)),
            "{want:?} in {keys:?}"
        );
    }
    // The refused batch is the one failed load, by design; nothing else failed.
    let failed = c
        .execute(
            "const f = performance.getEntriesByType('resource').filter(e => e.responseStatus >= 400).map(e => e.responseStatus); performance.clearResourceTimings(); return f;",
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(failed, j!([412]), "only the stale batch was refused");
    assert_clean(&c, "digitizer after offline and conflict").await;

    // Tracing: `t`, four clicks around pt1 in camera 1, Enter: a polygon mask of the first
    // wing, served back as a PNG of the camera's size.
    let body = c.find(Locator::Css("body")).await.unwrap();
    body.send_keys("t").await.unwrap();
    wait_js(
        &c,
        "document.getElementById('trace-mode').checked",
        "trace mode",
    )
    .await;
    for (du, dv) in [(-40.0, -30.0), (40.0, -30.0), (40.0, 30.0), (-40.0, 30.0)] {
        click_image(&c, cam_ids[0], a.0 + du, a.1 + dv).await;
    }
    body.send_keys("\u{E007}").await.unwrap();
    wait_js(
        &c,
        &format!(
            "document.getElementById('view-{}').dataset.maskSaved",
            cam_ids[0]
        ),
        "the traced mask saved",
    )
    .await;
    shot(&c, "08-tracing").await;
    let wing = c
        .execute(
            "return document.getElementById('trace-wing').value;",
            vec![],
        )
        .await
        .unwrap();
    let mask = app
        .admin(
            Method::GET,
            &format!(
                "/api/v1/cameras/{}/frames/0/masks/{}",
                cam_ids[0],
                wing.as_str().unwrap()
            ),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(mask.status(), 200, "the traced mask is stored");
    assert_eq!(&mask.bytes().await.unwrap()[..4], b"\x89PNG");
    body.send_keys("t").await.unwrap();
    assert_clean(&c, "tracing").await;

    // The calibration page: the demo's rig calibration with its report and cameras in 3D.
    c.goto(&format!("{}/#/trials/{trial_id}/calibrate", app.url))
        .await
        .unwrap();
    c.wait()
        .for_element(Locator::Id("calibration-report"))
        .await
        .unwrap();
    wait_js(
        &c,
        "document.querySelector('#camera-layout canvas') !== null",
        "the cameras in 3D",
    )
    .await;
    shot(&c, "09-calibration").await;
    assert_clean(&c, "calibration").await;

    // An admin reconstructs a demo operator's complete digitization from the trial page,
    // watches the job to its end, and lands on the reconstruction with its figures and 3D view.
    let res = app
        .admin(Method::POST, "/api/v1/users")
        .json(&j!({"username": "pi", "role": "admin", "password": "another long passphrase"}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);
    c.find(Locator::Id("logout"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    c.wait()
        .for_element(Locator::Id("username"))
        .await
        .unwrap()
        .send_keys("pi")
        .await
        .unwrap();
    c.find(Locator::Id("password"))
        .await
        .unwrap()
        .send_keys("another long passphrase")
        .await
        .unwrap();
    c.find(Locator::Id("login"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    c.wait()
        .for_element(Locator::Css(".trial-link"))
        .await
        .unwrap();
    c.goto(&format!("{}/#/trials/{trial_id}", app.url))
        .await
        .unwrap();
    let button = c
        .wait()
        .for_element(Locator::Css(&format!(
            "button.reconstruct[data-digitization='{first}']"
        )))
        .await
        .unwrap();
    button.click().await.unwrap();
    wait_js(
        &c,
        "document.querySelector('.job progress') !== null || location.hash.startsWith('#/reconstructions/')",
        "the job's progress bar",
    )
    .await;
    shot(&c, "10-reconstructing").await;
    let deadline = Instant::now() + Duration::from_secs(600);
    loop {
        let hash = c.execute("return location.hash;", vec![]).await.unwrap();
        if hash
            .as_str()
            .unwrap_or_default()
            .starts_with("#/reconstructions/")
        {
            break;
        }
        let failed = c
            .execute(
                "return document.querySelector('.job[data-state=failed] .job-message')?.textContent || null;",
                vec![],
            )
            .await
            .unwrap();
        assert!(failed.is_null(), "reconstruction failed: {failed}");
        assert!(Instant::now() < deadline, "no reconstruction after 600 s");
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
    // Fig 8 (twist through the stroke) of the first wing, as an SVG image that loaded.
    wait_js(
        &c,
        "(() => { const i = document.querySelector('img[data-figure=fig8]'); return i && i.complete && i.naturalWidth > 0; })()",
        "Fig 8 rendered",
    )
    .await;
    wait_js(
        &c,
        "document.getElementById('viewer')?.dataset.loaded === '4'",
        "the 3D view of four wings",
    )
    .await;
    shot(&c, "11-reconstruction").await;
    assert_clean(&c, "reconstruction").await;
    // With height maps on the templates, the toggle shows the corrugated, textured wings.
    let templates = json(
        app.admin(Method::GET, &format!("/api/v1/trials/{trial_id}/templates"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    for t in templates["results"].as_array().unwrap() {
        let res = app
            .admin(
                Method::PUT,
                &format!("/api/v1/templates/{}/height-map", t["id"]),
            )
            .json(&j!({"kind": "procedural"}))
            .send()
            .await
            .unwrap();
        assert_eq!(res.status(), 200);
    }
    c.find(Locator::Id("viewer-meso"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    wait_js(
        &c,
        "document.getElementById('viewer')?.dataset.meso === 'true' && document.getElementById('viewer').dataset.loaded === '4'",
        "the mesosurface of four wings",
    )
    .await;
    shot(&c, "12-mesosurface").await;
    assert_clean(&c, "mesosurface").await;
    c.close().await.unwrap();
}

async fn wait_for_demo(app: &TestApp) -> Value {
    let deadline = Instant::now() + Duration::from_secs(240);
    loop {
        let trials = json(
            app.admin(Method::GET, "/api/v1/trials")
                .send()
                .await
                .unwrap(),
        )
        .await;
        if trials["count"] == 1 {
            let t = trials["results"][0].clone();
            let digs = json(
                app.admin(
                    Method::GET,
                    &format!("/api/v1/trials/{}/digitizations", t["id"]),
                )
                .send()
                .await
                .unwrap(),
            )
            .await;
            if digs["count"] == 8 {
                return t;
            }
        }
        assert!(Instant::now() < deadline, "no demo trial after 240 s");
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
}

/// Opens the app and signs in on its login page (screenshot `shot_name` of the filled form).
async fn log_in(c: &Client, app: &TestApp, user: &str, password: &str, shot_name: Option<&str>) {
    c.goto(&format!("{}/", app.url)).await.unwrap();
    c.wait().for_element(Locator::Id("username")).await.unwrap();
    fill(c, "username", user).await;
    fill(c, "password", password).await;
    if let Some(name) = shot_name {
        shot(c, name).await;
    }
    c.find(Locator::Id("login"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
}

/// Types `text` into the input `id`, replacing what it holds.
async fn fill(c: &Client, id: &str, text: &str) {
    let input = c.find(Locator::Id(id)).await.unwrap();
    input.clear().await.unwrap();
    input.send_keys(text).await.unwrap();
}

/// An admin sets up a trial from an empty server in the browser: a new study and trial, a
/// camera, and the camera's recording (a 1-megapixel 12-bit Phantom `.cine` of 9 MB, sent
/// in two chunks with a progress bar), after which the trial has its frame count from the
/// recording and the camera's frames are served.
#[tokio::test]
async fn set_up_a_trial_and_upload_a_recording_in_the_browser() {
    if !browser_available() {
        return;
    }
    let app = TestApp::spawn().await;
    let res = app
        .admin(Method::POST, "/api/v1/users")
        .json(
            &j!({"username": "lab-admin", "role": "admin", "display_name": "Lab admin",
                   "password": "correct horse battery"}),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);
    let (w, h, n) = (1024u32, 1024u32, 6u32);
    let dir = tempfile::tempdir().unwrap();
    let cine = dir.path().join("flight-a-cam1.cine");
    {
        use crate::recordings::files;
        let frames: Vec<Vec<u16>> = (0..n).map(|i| files::pattern(w, h, i, 4095)).collect();
        let spec = files::CineSpec::new(w, h, files::CineLayout::Packed12);
        std::fs::write(&cine, spec.file(&frames)).unwrap();
    }
    assert!(
        std::fs::metadata(&cine).unwrap().len() > 8 << 20,
        "two chunks"
    );

    let (_driver, c) = start_browser().await;
    log_in(&c, &app, "lab-admin", "correct horse battery", None).await;
    c.wait()
        .for_element(Locator::Id("new-trial"))
        .await
        .unwrap();
    fill(&c, "study-name", "Dragonflies 2026").await;
    fill(&c, "trial-name", "flight A").await;
    fill(&c, "trial-rate", "3000").await;
    shot(&c, "20-new-trial").await;
    c.find(Locator::Id("create-trial"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    c.wait()
        .for_element(Locator::Id("new-camera"))
        .await
        .unwrap();
    fill(&c, "camera-name", "cam1").await;
    fill(&c, "camera-width", "1024").await;
    fill(&c, "camera-height", "1024").await;
    c.find(Locator::Id("add-camera"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    let trials = json(
        app.admin(Method::GET, "/api/v1/trials")
            .send()
            .await
            .unwrap(),
    )
    .await;
    let trial = &trials["results"][0];
    assert_eq!(
        (trial["name"].as_str(), trial["frame_count"].as_i64()),
        (Some("flight A"), Some(0))
    );
    let trial_id = trial["id"].as_i64().unwrap();
    let cams = json(
        app.admin(Method::GET, &format!("/api/v1/trials/{trial_id}/cameras"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    let cam = cams["results"][0]["id"].as_i64().unwrap();
    let input = c
        .wait()
        .for_element(Locator::Id(&format!("recording-file-{cam}")))
        .await
        .unwrap();
    input.send_keys(cine.to_str().unwrap()).await.unwrap();
    let text = wait_js(
        &c,
        &format!("document.querySelector('#recording-{cam} .recording-description')?.textContent"),
        "the stored recording's description",
    )
    .await;
    assert_eq!(
        text,
        j!("phantom-cine · 6 frames · 12-bit · 2999.5 frames/s")
    );
    shot(&c, "21-trial-with-recording").await;
    let warning = c
        .execute(
            &format!("return document.querySelector('#recording-{cam} .warning')?.textContent;"),
            vec![],
        )
        .await
        .unwrap();
    assert!(
        warning.as_str().is_some_and(|t| t.contains("2999.5")),
        "the trial's 3000 frames/s is not the recording's: {warning}"
    );
    let status = c
        .execute_async(
            &format!(
                "const done = arguments[0]; fetch('/api/v1/cameras/{cam}/frames/5').then(r => done(r.status));"
            ),
            vec![],
        )
        .await
        .unwrap();
    assert_eq!(
        status,
        j!(200),
        "the browser gets the recording's last frame"
    );
    assert_clean(&c, "trial set-up").await;
    let t = json(
        app.admin(Method::GET, &format!("/api/v1/trials/{trial_id}"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(t["frame_count"], 6, "filled from the recording");
}
