//! Frames, frame offsets and expert masks (issue 8): uploads (PNG, 16-bit TIFF, zip), serving
//! with ETag/304 and immutable caching, refusals that leave nothing behind, polygon masks.

use std::io::{Cursor, Write};
use std::path::Path;

use image::{DynamicImage, ImageFormat};
use reqwest::Method;
use serde_json::json;

use crate::support::{TestApp, json, problem};

/// An 8-bit grey PNG of `w × h` with pixel value `f(x, y)`.
fn png(w: u32, h: u32, f: impl Fn(u32, u32) -> u8) -> Vec<u8> {
    encode(
        DynamicImage::ImageLuma8(image::ImageBuffer::from_fn(w, h, |x, y| {
            image::Luma([f(x, y)])
        })),
        ImageFormat::Png,
    )
}

fn encode(img: DynamicImage, format: ImageFormat) -> Vec<u8> {
    let mut out = Cursor::new(Vec::new());
    img.write_to(&mut out, format).unwrap();
    out.into_inner()
}

/// A zip of `(name, bytes)` entries, deflated.
pub(crate) fn zip_of(files: &[(&str, &[u8])]) -> Vec<u8> {
    let mut w = zip::ZipWriter::new(Cursor::new(Vec::new()));
    for (name, bytes) in files {
        w.start_file(*name, zip::write::SimpleFileOptions::default())
            .unwrap();
        w.write_all(bytes).unwrap();
    }
    w.finish().unwrap().into_inner()
}

/// Every file under `dir` (recursively); none if it does not exist.
fn files_under(dir: &Path) -> usize {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return 0;
    };
    rd.map(|e| e.unwrap().path())
        .map(|p| if p.is_dir() { files_under(&p) } else { 1 })
        .sum()
}

/// Files in the blob store and the upload spool of `app`.
fn stored_files(app: &TestApp) -> usize {
    let data = app.dir.path().join("data");
    files_under(&data.join("blobs")) + files_under(&data.join("tmp"))
}

/// A trial with one camera of `w × h` px; returns (trial id, camera id).
async fn camera(app: &TestApp, w: u32, h: u32) -> (i64, i64) {
    let (_, trial_id) = app.study_and_trial().await;
    let res = app
        .admin(Method::POST, &format!("/api/v1/trials/{trial_id}/cameras"))
        .json(&json!({"name": "cam1", "width_px": w, "height_px": h}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);
    (trial_id, json(res).await["id"].as_i64().unwrap())
}

async fn put(app: &TestApp, path: &str, ct: &str, body: Vec<u8>) -> reqwest::Response {
    app.admin(Method::PUT, path)
        .header("content-type", ct)
        .body(body)
        .send()
        .await
        .unwrap()
}

/// A PNG frame comes back byte for byte with its hash as strong ETag, immutable caching and
/// 304 on If-None-Match; re-sending it is a no-op, other bytes at the index are 409. A 16-bit
/// TIFF is served as an 8-bit PNG (v/257); a zip stores its entries by the numbers in their
/// names; gamma serves a cached derived PNG. The trial's check reports counts and offsets.
#[tokio::test]
async fn frames_upload_serve_and_cache() {
    let app = TestApp::spawn().await;
    let (trial_id, cam) = camera(&app, 8, 4).await;
    let base = format!("/api/v1/cameras/{cam}/frames");
    let frame0 = png(8, 4, |x, y| (x * 30 + y) as u8);

    let res = put(&app, &format!("{base}/0"), "image/png", frame0.clone()).await;
    assert_eq!(res.status(), 201);
    let dto = json(res).await;
    let sha = dto["sha256"].as_str().unwrap().to_string();
    assert_eq!(
        (dto["converted"].as_bool(), dto["bit_depth"].as_i64()),
        (Some(false), Some(8))
    );

    let res = app
        .admin(Method::GET, &format!("{base}/0"))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    let h = res.headers().clone();
    assert_eq!(h["etag"], format!("\"{sha}\"").as_str());
    assert_eq!(h["cache-control"], "public, max-age=31536000, immutable");
    assert_eq!(h["content-type"], "image/png");
    assert_eq!(res.bytes().await.unwrap().to_vec(), frame0);
    let res = app
        .admin(Method::GET, &format!("{base}/0"))
        .header("if-none-match", format!("\"{sha}\""))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 304);

    assert_eq!(
        put(&app, &format!("{base}/0"), "image/png", frame0.clone())
            .await
            .status(),
        200
    );
    let other = png(8, 4, |_, _| 9);
    problem(
        put(&app, &format!("{base}/0"), "image/png", other).await,
        409,
    )
    .await;

    // 16-bit TIFF: 0, 32896, 65535 → 0, 128, 255.
    let tiff = encode(
        DynamicImage::ImageLuma16(image::ImageBuffer::from_fn(8, 4, |x, _| {
            image::Luma([[0u16, 32896, 65535][x as usize % 3]])
        })),
        ImageFormat::Tiff,
    );
    let res = put(&app, &format!("{base}/1"), "image/tiff", tiff).await;
    assert_eq!(res.status(), 201);
    let dto = json(res).await;
    assert_eq!(
        (dto["converted"].as_bool(), dto["bit_depth"].as_i64()),
        (Some(true), Some(16))
    );
    assert_eq!(dto["media_type"], "image/tiff");
    let res = app
        .admin(Method::GET, &format!("{base}/1"))
        .send()
        .await
        .unwrap();
    assert_eq!(res.headers()["content-type"], "image/png");
    let shown = image::load_from_memory(&res.bytes().await.unwrap()).unwrap();
    let DynamicImage::ImageLuma8(shown) = shown else {
        panic!("an 8-bit grey PNG");
    };
    assert_eq!(&shown.as_raw()[..3], &[0, 128, 255]);

    // A zip of three frames, numbered by their names.
    let f = |v: u8| png(8, 4, move |_, _| v);
    let (a, b, c) = (f(1), f(2), f(3));
    let zip = zip_of(&[
        ("seq/frame000002.png", &a),
        ("seq/frame000003.png", &b),
        ("seq/frame000004.png", &c),
    ]);
    let res = app
        .admin(Method::POST, &base)
        .header("content-type", "application/zip")
        .body(zip)
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    let imported = json(res).await;
    assert_eq!(imported["added"], 3);
    assert_eq!(imported["frames"], json!([2, 3, 4]));
    let listed = json(app.admin(Method::GET, &base).send().await.unwrap()).await;
    assert_eq!(listed["count"], 5);

    // gamma 2 on the PNG frame: a derived image with its own hash, the same when asked again.
    let get_gamma = || app.admin(Method::GET, &format!("{base}/0?gamma=2")).send();
    let r1 = get_gamma().await.unwrap();
    assert_eq!(r1.status(), 200);
    let e1 = r1.headers()["etag"].to_str().unwrap().to_string();
    assert_ne!(e1, format!("\"{sha}\""));
    let r2 = get_gamma().await.unwrap();
    assert_eq!(r2.headers()["etag"].to_str().unwrap(), e1);
    let adjusted = image::load_from_memory(&r2.bytes().await.unwrap())
        .unwrap()
        .to_luma8();
    // Pixel (1, 0) is 30: (30/255)^(1/2)·255 = 87.46 → 87.
    assert_eq!(adjusted.get_pixel(1, 0).0[0], 87);
    problem(
        app.admin(Method::GET, &format!("{base}/0?gamma=0"))
            .send()
            .await
            .unwrap(),
        422,
    )
    .await;

    // Offsets and the frame-count check.
    let res = app
        .admin(Method::PUT, &format!("/api/v1/cameras/{cam}/frame-offset"))
        .json(&json!({"offset_frames": -1.75}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    let o = json(res).await;
    assert_eq!(
        (o["whole_frames"].as_i64(), o["subframe"].as_f64()),
        (Some(-2), Some(0.25))
    );
    let check = json(
        app.admin(Method::GET, &format!("/api/v1/trials/{trial_id}/frames"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    let c0 = &check["cameras"][0];
    assert_eq!(
        (
            c0["frames"].as_i64(),
            c0["first_frame"].as_i64(),
            c0["last_frame"].as_i64()
        ),
        (Some(5), Some(0), Some(4))
    );
    assert_eq!(c0["offset"]["offset_frames"], -1.75);
    // The trial declares 200 frames.
    assert_eq!(check["counts_agree"], false);
    assert!(
        check["problems"][0]
            .as_str()
            .unwrap()
            .contains("declares 200"),
        "{check}"
    );
}

/// Refusals are 422 naming the reason and leave no row and no file: text, a truncated PNG, a
/// frame of the wrong size, a zip with one bad entry; an upload over the limit is 413.
#[tokio::test]
async fn bad_uploads_leave_nothing_behind() {
    let app = TestApp::spawn_with(&["--upload-limit", "4000"]).await;
    let (_, cam) = camera(&app, 8, 4).await;
    let base = format!("/api/v1/cameras/{cam}/frames");
    let before = stored_files(&app);

    let p = problem(
        put(
            &app,
            &format!("{base}/0"),
            "image/png",
            b"not an image".to_vec(),
        )
        .await,
        422,
    )
    .await;
    assert_eq!(p["errors"][0]["field"], "body", "{p}");
    let mut truncated = png(8, 4, |x, _| x as u8);
    truncated.truncate(truncated.len() - 20);
    problem(
        put(&app, &format!("{base}/0"), "image/png", truncated).await,
        422,
    )
    .await;
    let p = problem(
        put(&app, &format!("{base}/0"), "image/png", png(9, 4, |_, _| 1)).await,
        422,
    )
    .await;
    let reason = p["errors"][0]["reason"].as_str().unwrap();
    assert!(reason.contains("9×4") && reason.contains("8×4"), "{reason}");
    let good = png(8, 4, |_, _| 5);
    let zip = zip_of(&[("f1.png", &good), ("f2.png", b"oops")]);
    let res = app
        .admin(Method::POST, &base)
        .header("content-type", "application/zip")
        .body(zip)
        .send()
        .await
        .unwrap();
    let p = problem(res, 422).await;
    assert_eq!(p["errors"][0]["field"], "body[f2.png]", "{p}");
    let big = vec![0u8; 5000];
    problem(put(&app, &format!("{base}/0"), "image/png", big).await, 413).await;

    assert_eq!(
        stored_files(&app),
        before,
        "no blob or temporary file is left"
    );
    let listed = json(app.admin(Method::GET, &base).send().await.unwrap()).await;
    assert_eq!(listed["count"], 0, "no frame row");
}

/// A polygon mask (trial convention upper-left-0) is rasterized at pixel centres with the
/// even-odd rule and served as a 0/255 PNG; a PNG mask is normalized; masks are listed with
/// who made them; a wing without a template is 422.
#[tokio::test]
async fn polygon_mask_is_served_as_png() {
    let app = TestApp::spawn().await;
    let (trial_id, cam) = camera(&app, 10, 8).await;
    let t = json!({
        "name": "hindwing-left", "units": "mm", "boundary": "edge-and-corner",
        "vertices": [[0,0,0],[5.3,0,0],[10.6,0,0],[0,3.6,0],[5.3,3.6,0],[10.6,3.6,0]],
        "faces": [[0,1,4,3],[1,2,5,4]],
        "edge_tags": {"leading": [[1,0],[2,1]], "trailing": [[3,4],[4,5]],
                      "root": [[0,3]], "tip": [[5,2]]},
        "markers": [{"name":"pt1","vertex":0},{"name":"pt2","vertex":3},
                    {"name":"pt3","vertex":2},{"name":"pt4","vertex":5}],
        "root_marker": "pt1", "tip_marker": "pt3"
    });
    let res = app
        .admin(
            Method::POST,
            &format!("/api/v1/trials/{trial_id}/templates"),
        )
        .json(&json!({"template": t}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);
    let mask_path = format!("/api/v1/cameras/{cam}/frames/3/masks/hindwing-left");
    // A 4 × 3 rectangle with corners on pixel centres: centres x ∈ {2..5}, y ∈ {1..3}.
    let poly = json!({"polygon": [[2.0, 1.0], [6.0, 1.0], [6.0, 4.0], [2.0, 4.0]]});
    let res = app
        .admin(Method::PUT, &mask_path)
        .json(&poly)
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 201);
    let dto = json(res).await;
    assert_eq!(dto["source"], "polygon");
    let res = app.admin(Method::GET, &mask_path).send().await.unwrap();
    assert_eq!(res.status(), 200);
    let etag = res.headers()["etag"].to_str().unwrap().to_string();
    assert_eq!(etag, format!("\"{}\"", dto["sha256"].as_str().unwrap()));
    let img = image::load_from_memory(&res.bytes().await.unwrap())
        .unwrap()
        .to_luma8();
    assert_eq!(img.dimensions(), (10, 8));
    for (x, y, p) in img.enumerate_pixels() {
        let inside = (2..6).contains(&x) && (1..4).contains(&y);
        assert_eq!(p.0[0], if inside { 255 } else { 0 }, "pixel ({x}, {y})");
    }
    let res = app
        .admin(Method::GET, &mask_path)
        .header("if-none-match", &etag)
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 304);

    // A PNG mask (any nonzero value is wing) for frame 4.
    let res = put(
        &app,
        &format!("/api/v1/cameras/{cam}/frames/4/masks/hindwing-left"),
        "image/png",
        png(10, 8, |x, _| if x < 3 { 7 } else { 0 }),
    )
    .await;
    assert_eq!(res.status(), 201);
    let list = json(
        app.admin(Method::GET, &format!("/api/v1/trials/{trial_id}/masks"))
            .send()
            .await
            .unwrap(),
    )
    .await;
    assert_eq!(list["count"], 2);
    assert_eq!(list["results"][0]["frame"], 3);
    assert!(list["results"][0]["created_by"].is_i64());
    assert_eq!(list["results"][1]["source"], "png");
    // The same PNG sent as `application/octet-stream`, as the spec also declares (generated
    // clients send binary bodies so).
    let res = put(
        &app,
        &format!("/api/v1/cameras/{cam}/frames/5/masks/hindwing-left"),
        "application/octet-stream",
        png(10, 8, |x, _| if x < 3 { 7 } else { 0 }),
    )
    .await;
    assert_eq!(res.status(), 201);
    assert_eq!(json(res).await["source"], "png");

    let p = problem(
        app.admin(
            Method::PUT,
            &format!("/api/v1/cameras/{cam}/frames/3/masks/forewing-left"),
        )
        .json(&poly)
        .send()
        .await
        .unwrap(),
        422,
    )
    .await;
    assert_eq!(p["errors"][0]["field"], "wing");
}

/// Sends `method path` with `body` by hand over TCP in `pieces` chunks, `pause` apart, and
/// returns the status code and the response text.
async fn trickle(
    app: &TestApp,
    method: &str,
    path: &str,
    ct: &str,
    body: &[u8],
    pieces: usize,
    pause: std::time::Duration,
) -> (u16, String) {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let addr = app.url.trim_start_matches("http://");
    let mut s = tokio::net::TcpStream::connect(addr).await.unwrap();
    let head = format!(
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nAuthorization: Bearer {}\r\n\
         Content-Type: {ct}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        app.admin_token,
        body.len()
    );
    s.write_all(head.as_bytes()).await.unwrap();
    let step = body.len().div_ceil(pieces);
    for chunk in body.chunks(step) {
        tokio::time::sleep(pause).await;
        if s.write_all(chunk).await.is_err() {
            break; // the server may answer and close before the body is complete
        }
    }
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out).await;
    let text = String::from_utf8_lossy(&out).into_owned();
    let status = text
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    (status, text)
}

/// `--request-timeout-s` bounds ordinary requests, but an upload that takes longer to arrive
/// (a big zip on a slow link) is accepted under `--upload-timeout-s`: with a 1 s request limit,
/// a frame trickled in over ≈ 2.5 s is stored (201), and a JSON body trickled in the same way
/// to an ordinary route is abandoned with a 408 problem.
#[tokio::test]
async fn uploads_may_outlast_the_request_timeout() {
    let app = TestApp::spawn_with(&["--request-timeout-s", "1"]).await;
    let (trial_id, cam) = camera(&app, 8, 6).await;
    let frame = png(8, 6, |x, y| (x * 20 + y) as u8);
    let pause = std::time::Duration::from_millis(500);
    let path = format!("/api/v1/cameras/{cam}/frames/0");
    let (status, text) = trickle(&app, "PUT", &path, "image/png", &frame, 5, pause).await;
    assert_eq!(status, 201, "{text}");
    let stored = app
        .admin(Method::GET, &path)
        .send()
        .await
        .unwrap()
        .bytes()
        .await
        .unwrap();
    assert_eq!(stored.as_ref(), frame.as_slice());
    let body = serde_json::to_vec(&json!({"name": "cam2", "width_px": 8, "height_px": 6})).unwrap();
    let path = format!("/api/v1/trials/{trial_id}/cameras");
    let (status, text) = trickle(&app, "POST", &path, "application/json", &body, 5, pause).await;
    assert_eq!(status, 408, "{text}");
    assert!(text.contains("application/problem+json"), "{text}");
}

/// `nodus gc` deletes the files of deleted frames and of the images cached from them, keeps
/// every file still referred to (a frame's bytes shared with a deleted one included), and
/// refuses to run beside a server on the same data directory. `--dry-run` deletes nothing.
#[tokio::test]
async fn gc_deletes_only_what_nothing_refers_to() {
    let mut app = TestApp::spawn().await;
    let (_, cam) = camera(&app, 8, 6).await;
    let base = format!("/api/v1/cameras/{cam}/frames");
    let a = png(8, 6, |x, y| (x * 20 + y) as u8);
    let b = png(8, 6, |x, y| (x + y * 20) as u8);
    for (i, bytes) in [(0, &a), (1, &b), (2, &a)] {
        let res = put(&app, &format!("{base}/{i}"), "image/png", bytes.clone()).await;
        assert_eq!(res.status(), 201);
    }
    // A cached derived image of frame 1.
    let res = app
        .admin(Method::GET, &format!("{base}/1?gamma=2"))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    for i in [1, 2] {
        let res = app
            .admin(Method::DELETE, &format!("{base}/{i}"))
            .send()
            .await
            .unwrap();
        assert_eq!(res.status(), 204);
    }
    let data = app.dir.path().join("data");
    let gc = |extra: &[&str]| {
        std::process::Command::new(crate::support::nodus_bin())
            .arg("gc")
            .arg("--data-dir")
            .arg(&data)
            .args(extra)
            .output()
            .unwrap()
    };
    // A successful run's report.
    let report = |extra: &[&str]| {
        let out = gc(extra);
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        assert!(out.status.success(), "{err}");
        String::from_utf8_lossy(&out.stdout).to_string()
    };
    let before = stored_files(&app);
    let out = gc(&[]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("another nodus process"), "{err}");
    app.kill();
    // b and its gamma variant: 2 records, 1 cached derived image, 2 files.
    let text = report(&["--dry-run"]);
    assert!(text.starts_with("would remove 2 blob records"), "{text}");
    assert!(
        text.contains("and 1 cached derived images; 2 files"),
        "{text}"
    );
    assert_eq!(stored_files(&app), before, "a dry run deletes nothing");
    let text = report(&[]);
    assert!(text.starts_with("removed 2 blob records"), "{text}");
    assert_eq!(stored_files(&app), before - 2);
    // Nothing left to collect.
    let text = report(&[]);
    assert!(text.starts_with("removed 0 blob records"), "{text}");
    assert!(text.contains("; 0 files"), "{text}");

    app.restart(&[]).await;
    let res = app
        .admin(Method::GET, &format!("{base}/0"))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    assert_eq!(res.bytes().await.unwrap().to_vec(), a);
    let res = app
        .admin(Method::GET, &format!("{base}/1"))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 404);
}
