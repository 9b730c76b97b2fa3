//! Camera recordings through the API (issue 23): a Photron pair in a zip, a TIFF stack sent
//! in resumable chunks, the real Photron recording in `../shared/data/photron/`, bad files
//! refused with nothing left behind, and `nodus footage import` into a running server's data
//! directory. Served frames are checked pixel by pixel against the recorded values mapped
//! onto 8 bits by the recording's own bit depth (`round(v · 255 / (2^b − 1))`).

use std::io::Cursor;
use std::path::{Path, PathBuf};

use reqwest::Method;
use serde_json::json;

use crate::footage::{H, W, value, write_recording};
use crate::frames::zip_of;
use crate::support::{TestApp, json, nodus_bin, problem};

/// The zip of a Photron pair written by `footage::write_recording`.
fn photron_zip(frames_declared: u32, frames_written: u32) -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let cih = write_recording(dir.path(), frames_declared, frames_written);
    let header = std::fs::read(&cih).unwrap();
    let mraw = std::fs::read(cih.with_extension("mraw")).unwrap();
    zip_of(&[("clip.cih", &header), ("clip.mraw", &mraw)])
}

/// A trial declaring `frame_count` frames at 1000 frames/s with one camera of `w × h` px;
/// returns (trial id, camera id).
async fn trial_with_camera(app: &TestApp, frame_count: i64, w: u32, h: u32) -> (i64, i64) {
    let study = app
        .admin(Method::POST, "/api/v1/studies")
        .json(&json!({"name": format!("recordings {frame_count} {w}x{h}")}))
        .send()
        .await
        .unwrap();
    let study_id = json(study).await["id"].as_i64().unwrap();
    let trial = app
        .admin(Method::POST, "/api/v1/trials")
        .json(
            &json!({"study_id": study_id, "name": "filmed", "frame_rate_hz": 1000.0,
                      "frame_count": frame_count}),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(trial.status(), 201);
    let trial_id = json(trial).await["id"].as_i64().unwrap();
    let cam = app
        .admin(Method::POST, &format!("/api/v1/trials/{trial_id}/cameras"))
        .json(&json!({"name": "cam1", "width_px": w, "height_px": h}))
        .send()
        .await
        .unwrap();
    assert_eq!(cam.status(), 201);
    (trial_id, json(cam).await["id"].as_i64().unwrap())
}

async fn put_recording(
    app: &TestApp,
    camera: i64,
    body: Vec<u8>,
    range: Option<String>,
) -> reqwest::Response {
    let mut req = app
        .admin(
            Method::PUT,
            &format!("/api/v1/cameras/{camera}/recording?file_name=clip"),
        )
        .header("content-type", "application/octet-stream")
        .body(body);
    if let Some(r) = range {
        req = req.header("content-range", r);
    }
    req.send().await.unwrap()
}

/// The JSON of an admin's `GET path`.
async fn get_json(app: &TestApp, path: &str) -> serde_json::Value {
    json(app.admin(Method::GET, path).send().await.unwrap()).await
}

/// A served frame as 8-bit grey pixels.
async fn frame_pixels(app: &TestApp, camera: i64, frame: i64) -> (Vec<u8>, String) {
    let res = app
        .admin(
            Method::GET,
            &format!("/api/v1/cameras/{camera}/frames/{frame}"),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200, "frame {frame}");
    assert_eq!(res.headers()["content-type"], "image/png");
    assert_eq!(
        res.headers()["cache-control"],
        "public, max-age=31536000, immutable"
    );
    let etag = res.headers()["etag"].to_str().unwrap().to_string();
    let bytes = res.bytes().await.unwrap();
    let img = image::load_from_memory(&bytes).unwrap();
    assert!(
        matches!(img, image::DynamicImage::ImageLuma8(_)),
        "8-bit grey"
    );
    (img.into_luma8().into_raw(), etag)
}

/// `v` of a `bits`-bit recording as served: `round(v · 255 / (2^bits − 1))`.
fn eight_bit(v: u16, bits: u32) -> u8 {
    (f64::from(v) * 255.0 / f64::from((1u32 << bits) - 1)).round() as u8
}

/// Files in the blob store, the upload spool and the staged uploads of `app`.
fn stored_files(app: &TestApp) -> usize {
    fn under(dir: &Path) -> usize {
        std::fs::read_dir(dir).map_or(0, |rd| {
            rd.map(|e| e.unwrap().path())
                .map(|p| if p.is_dir() { under(&p) } else { 1 })
                .sum()
        })
    }
    let data = app.dir.path().join("data");
    under(&data.join("blobs")) + under(&data.join("tmp")) + under(&data.join("uploads"))
}

/// A Photron pair in a zip becomes the camera's recording: its description, the trial's
/// frame count filled, a warning about the frame rate, frames served with the recorded
/// 12-bit values on 8 bits, strong ETags and 304, adjusted variants, the trial's frame check,
/// and no second source of frames for the camera.
#[tokio::test]
async fn a_photron_pair_in_a_zip_is_stored_and_served() {
    let app = TestApp::spawn().await;
    let (trial, cam) = trial_with_camera(&app, 0, W, H).await;
    let res = put_recording(&app, cam, photron_zip(3, 3), None).await;
    assert_eq!(res.status(), 201);
    assert_eq!(
        res.headers()["location"],
        format!("/api/v1/cameras/{cam}/recording")
    );
    let r = json(res).await;
    assert_eq!(r["format"], "photron-mraw");
    assert_eq!(
        r["file_name"], "clip.cih",
        "the pair is named by its header"
    );
    assert_eq!(
        (r["frames"].as_i64(), r["bit_depth"].as_i64()),
        (Some(3), Some(12))
    );
    assert_eq!(
        (r["width"].as_i64(), r["height"].as_i64()),
        (Some(6), Some(4))
    );
    assert_eq!(r["frame_rate_hz"], 5000.0);
    assert_eq!(r["first_frame"], -2);
    assert_eq!(r["exposure_s"], 0.0001);
    assert_eq!(r["grey"], "mono");
    let warnings = r["warnings"].as_array().unwrap();
    assert!(
        warnings
            .iter()
            .any(|w| w.as_str().unwrap().contains("5000")),
        "{warnings:?}"
    );
    let t = get_json(&app, &format!("/api/v1/trials/{trial}")).await;
    assert_eq!(t["frame_count"], 3, "filled from the recording");

    for f in 0..3 {
        let (pixels, _) = frame_pixels(&app, cam, f).await;
        let want: Vec<u8> = (0..H)
            .flat_map(|y| (0..W).map(move |x| eight_bit(value(f as u32, x, y), 12)))
            .collect();
        assert_eq!(pixels, want, "frame {f}");
    }
    let (pixels, etag) = frame_pixels(&app, cam, 2).await;
    assert_eq!(*pixels.last().unwrap(), 255, "the 12-bit maximum is white");
    let again = app
        .admin(Method::GET, &format!("/api/v1/cameras/{cam}/frames/2"))
        .header("if-none-match", &etag)
        .send()
        .await
        .unwrap();
    assert_eq!(again.status(), 304);
    let bright = app
        .admin(
            Method::GET,
            &format!("/api/v1/cameras/{cam}/frames/1?gamma=2"),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(bright.status(), 200);
    assert_ne!(bright.headers()["etag"].to_str().unwrap(), etag);
    let img = image::load_from_memory(&bright.bytes().await.unwrap())
        .unwrap()
        .into_luma8();
    let v = f64::from(value(1, 0, 0)) / 4095.0;
    assert_eq!(img.get_pixel(0, 0).0[0], (v.sqrt() * 255.0).round() as u8);
    let past = app
        .admin(Method::GET, &format!("/api/v1/cameras/{cam}/frames/3"))
        .send()
        .await
        .unwrap();
    problem(past, 404).await;

    let check = get_json(&app, &format!("/api/v1/trials/{trial}/frames")).await;
    let c = &check["cameras"][0];
    assert_eq!(
        (
            c["frames"].as_i64(),
            c["first_frame"].as_i64(),
            c["last_frame"].as_i64()
        ),
        (Some(3), Some(0), Some(2))
    );
    assert_eq!(check["counts_agree"], true, "{check}");
    assert_eq!(c["suggested_offset_frames"], 0.0, "the reference camera");
    assert_eq!(
        check["offset_basis"], "common-trigger",
        "Photron's .cih has no trigger time"
    );

    // A second camera on the same trigger kept 3 frames more before it (start frame −5): its
    // frame G + 3 shows what cam1's frame G shows.
    let cam2 = app
        .admin(Method::POST, &format!("/api/v1/trials/{trial}/cameras"))
        .json(&json!({"name": "cam2", "width_px": W, "height_px": H}))
        .send()
        .await
        .unwrap();
    let cam2 = json(cam2).await["id"].as_i64().unwrap();
    let earlier = {
        let dir = tempfile::tempdir().unwrap();
        let cih = write_recording(dir.path(), 6, 6);
        let header = std::fs::read_to_string(&cih)
            .unwrap()
            .replace("Start Frame : -2", "Start Frame : -5");
        let mraw = std::fs::read(cih.with_extension("mraw")).unwrap();
        zip_of(&[("cam2.cih", header.as_bytes()), ("cam2.mraw", &mraw)])
    };
    assert_eq!(put_recording(&app, cam2, earlier, None).await.status(), 201);
    let check = get_json(&app, &format!("/api/v1/trials/{trial}/frames")).await;
    assert_eq!(
        check["cameras"][1]["suggested_offset_frames"], 3.0,
        "{check}"
    );
    assert_eq!(check["counts_agree"], false, "6 frames against 3");

    let png = {
        let img = image::GrayImage::from_pixel(W, H, image::Luma([9]));
        let mut out = Cursor::new(Vec::new());
        img.write_to(&mut out, image::ImageFormat::Png).unwrap();
        out.into_inner()
    };
    let image_too = app
        .admin(Method::PUT, &format!("/api/v1/cameras/{cam}/frames/0"))
        .header("content-type", "image/png")
        .body(png)
        .send()
        .await
        .unwrap();
    problem(image_too, 409).await;
    let twice = put_recording(&app, cam, photron_zip(3, 3), None).await;
    problem(twice, 409).await;

    let viewer = app.user_with_token("watcher", "viewer").await;
    let got = app
        .req(
            Method::GET,
            &format!("/api/v1/cameras/{cam}/recording"),
            &viewer,
        )
        .send()
        .await
        .unwrap();
    assert_eq!(json(got).await["frames"], 3, "readers see the description");
    let refused = app
        .req(
            Method::DELETE,
            &format!("/api/v1/cameras/{cam}/recording"),
            &viewer,
        )
        .send()
        .await
        .unwrap();
    assert_eq!(refused.status(), 403);
    let gone = app
        .admin(Method::DELETE, &format!("/api/v1/cameras/{cam}/recording"))
        .send()
        .await
        .unwrap();
    assert_eq!(gone.status(), 204);
    for path in [
        format!("/api/v1/cameras/{cam}/recording"),
        format!("/api/v1/cameras/{cam}/frames/0"),
    ] {
        problem(app.admin(Method::GET, &path).send().await.unwrap(), 404).await;
    }
}

/// A 16-bit TIFF stack of `frames` pages of `w × h`; page `i`'s pixel (x, y) is
/// `i · 3000 + y · w + x`.
fn tiff_stack(w: u32, h: u32, frames: u32) -> Vec<u8> {
    let mut out = Cursor::new(Vec::new());
    let mut enc = tiff::encoder::TiffEncoder::new(&mut out).unwrap();
    for i in 0..frames {
        let data: Vec<u16> = (0..w * h).map(|p| (i * 3000 + p) as u16).collect();
        enc.write_image::<tiff::encoder::colortype::Gray16>(w, h, &data)
            .unwrap();
    }
    out.into_inner()
}

/// A recording sent in chunks: a chunk before the first is refused, a chunk at the wrong
/// offset names where the upload stands, a broken chunk keeps what arrived and says where to
/// resume, and the last chunk stores the whole (202 … 201).
#[tokio::test]
async fn a_recording_in_chunks_resumes_where_it_broke() {
    let app = TestApp::spawn().await;
    let (w, h, n) = (40u32, 30u32, 12u32);
    let (_, cam) = trial_with_camera(&app, 12, w, h).await;
    let file = tiff_stack(w, h, n);
    let total = file.len();
    let range = |a: usize, b: usize| Some(format!("bytes {a}-{b}/{total}"));
    let upload = format!("/api/v1/cameras/{cam}/recording/upload");

    let early = put_recording(
        &app,
        cam,
        file[10_000..20_000].to_vec(),
        range(10_000, 19_999),
    )
    .await;
    problem(early, 409).await;
    let first = put_recording(&app, cam, file[..10_000].to_vec(), range(0, 9_999)).await;
    assert_eq!(first.status(), 202);
    let p = json(first).await;
    assert_eq!(
        (p["received_bytes"].as_i64(), p["total_bytes"].as_i64()),
        (Some(10_000), Some(total as i64))
    );
    let wrong = put_recording(&app, cam, file[5_000..10_000].to_vec(), range(5_000, 9_999)).await;
    let detail = problem(wrong, 409).await["detail"]
        .as_str()
        .unwrap()
        .to_string();
    assert!(detail.contains("byte 10000"), "{detail}");

    // A chunk that breaks off: the bytes that came are kept.
    let short = put_recording(
        &app,
        cam,
        file[10_000..15_000].to_vec(),
        range(10_000, 19_999),
    )
    .await;
    let detail = problem(short, 422).await["detail"]
        .as_str()
        .unwrap()
        .to_string();
    assert!(detail.contains("resume from byte 15000"), "{detail}");
    let p = json(app.admin(Method::GET, &upload).send().await.unwrap()).await;
    assert_eq!(p["received_bytes"], 15_000);

    let last = put_recording(&app, cam, file[15_000..].to_vec(), range(15_000, total - 1)).await;
    assert_eq!(last.status(), 201, "{}", last.text().await.unwrap());
    let r = json(last).await;
    assert_eq!(r["format"], "tiff-stack");
    assert_eq!(
        (r["frames"].as_i64(), r["bit_depth"].as_i64()),
        (Some(12), Some(16))
    );
    assert!(r["warnings"].as_array().unwrap().is_empty(), "{r}");
    problem(app.admin(Method::GET, &upload).send().await.unwrap(), 404).await;

    let (pixels, _) = frame_pixels(&app, cam, 7).await;
    let want: Vec<u8> = (0..w * h)
        .map(|p| eight_bit((7 * 3000 + p) as u16, 16))
        .collect();
    assert_eq!(pixels, want);
}

/// A truncated recording (with its complete frames counted), bytes that are no recording, a
/// zip without the `.mraw`, and frames of the wrong size: 422 naming the problem, and not a
/// file or a row left behind.
#[tokio::test]
async fn bad_recordings_are_refused_and_leave_nothing() {
    let app = TestApp::spawn().await;
    let (_, cam) = trial_with_camera(&app, 0, W, H).await;
    let (_, small) = trial_with_camera(&app, 0, W - 1, H).await;
    let before = stored_files(&app);
    let header = {
        let dir = tempfile::tempdir().unwrap();
        std::fs::read(write_recording(dir.path(), 3, 3)).unwrap()
    };
    let cases: [(i64, Vec<u8>, &str); 5] = [
        (cam, photron_zip(5, 3), "only the first 3 are complete"),
        // "not a recording this server reads" without video; FFmpeg's own words with it.
        (cam, b"these bytes are no recording at all".to_vec(), ""),
        (cam, zip_of(&[("clip.cih", &header)]), ".mraw"),
        (
            cam,
            zip_of(&[("clip.cih", &header), ("clip.mraw", b"short")]),
            "truncated",
        ),
        (small, photron_zip(3, 3), "camera cam1's are 5×4 px"),
    ];
    // A chunked upload under way to `cam` outlives the whole files refused meanwhile.
    let started = put_recording(&app, cam, vec![1; 100], Some("bytes 0-99/1000".into())).await;
    assert_eq!(started.status(), 202);
    for (camera, body, says) in cases {
        let res = put_recording(&app, camera, body, None).await;
        let p = problem(res, 422).await;
        let text = p.to_string();
        assert!(text.contains(says), "expected {says:?} in {text}");
        assert_eq!(p["errors"][0]["field"], "body", "{p}");
    }
    let upload = format!("/api/v1/cameras/{cam}/recording/upload");
    assert_eq!(get_json(&app, &upload).await["received_bytes"], 100);
    // A chunked upload whose whole fails its check drops its staged bytes too.
    let bytes = b"II*\0 but not a TIFF after all".to_vec();
    let total = bytes.len();
    let res = put_recording(
        &app,
        cam,
        bytes,
        Some(format!("bytes 0-{}/{total}", total - 1)),
    )
    .await;
    problem(res, 422).await;
    problem(
        app.admin(
            Method::GET,
            &format!("/api/v1/cameras/{cam}/recording/upload"),
        )
        .send()
        .await
        .unwrap(),
        404,
    )
    .await;
    for c in [cam, small] {
        problem(
            app.admin(Method::GET, &format!("/api/v1/cameras/{c}/recording"))
                .send()
                .await
                .unwrap(),
            404,
        )
        .await;
    }
    assert_eq!(stored_files(&app), before, "nothing half-stored");
}

fn shared_photron() -> Option<PathBuf> {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/photron");
    if d.join("beam.cihx").exists() && d.join("beam.mraw").exists() {
        Some(d)
    } else {
        eprintln!(
            "SKIPPED: the real Photron recording is not at {} (see the README's test data)",
            d.display()
        );
        None
    }
}

/// The real Photron recording (`beam.cihx` + `beam.mraw`, 4 frames of 1024 × 80, 12 bits in
/// 16): uploaded as a zip through the API, its last frame is served as the reference decoder
/// reads it (whose sum is the reference reader's, pyMRAW's 63 477 990), mapped onto 8 bits.
#[tokio::test]
async fn the_real_photron_recording_through_the_api() {
    let Some(dir) = shared_photron() else { return };
    let app = TestApp::spawn().await;
    let (_, cam) = trial_with_camera(&app, 4, 1024, 80).await;
    let header = std::fs::read(dir.join("beam.cihx")).unwrap();
    let mraw = std::fs::read(dir.join("beam.mraw")).unwrap();
    let body = zip_of(&[("beam/beam.cihx", &header), ("beam/beam.mraw", &mraw)]);
    let res = put_recording(&app, cam, body, None).await;
    assert_eq!(res.status(), 201);
    let r = json(res).await;
    assert_eq!(
        (r["frames"].as_i64(), r["bit_depth"].as_i64()),
        (Some(4), Some(12))
    );
    assert_eq!(r["frame_rate_hz"], 50_000.0);
    assert_eq!(r["first_frame"], 0);

    let mut reference = nodus_footage::open(&dir.join("beam.cihx")).unwrap();
    let frame = reference.read_frame(3).unwrap();
    assert_eq!(frame.sum(), 63_477_990, "the reference reader's sum");
    let want: Vec<u8> = (0..80)
        .flat_map(|y| (0..1024).map(move |x| (x, y)))
        .map(|(x, y)| eight_bit(frame.get(x, y), 12))
        .collect();
    let (pixels, _) = frame_pixels(&app, cam, 3).await;
    assert_eq!(pixels, want);
}

/// `nodus footage import` stores a recording into a running server's data directory with
/// the same checks as the API, and the server serves it.
#[tokio::test]
async fn footage_import_stores_what_the_api_serves() {
    let app = TestApp::spawn().await;
    let (_, cam) = trial_with_camera(&app, 0, W, H).await;
    let dir = tempfile::tempdir().unwrap();
    let cih = write_recording(dir.path(), 3, 3);
    let out = std::process::Command::new(nodus_bin())
        .args(["footage", "import"])
        .arg(&cih)
        .args(["--camera", &cam.to_string(), "--data-dir"])
        .arg(app.dir.path().join("data"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let printed: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(
        (printed["camera_id"].as_i64(), printed["frames"].as_i64()),
        (Some(cam), Some(3))
    );
    let (pixels, _) = frame_pixels(&app, cam, 2).await;
    assert_eq!(pixels[0], eight_bit(value(2, 0, 0), 12));

    let again = std::process::Command::new(nodus_bin())
        .args(["footage", "import"])
        .arg(&cih)
        .args(["--camera", &cam.to_string(), "--data-dir"])
        .arg(app.dir.path().join("data"))
        .output()
        .unwrap();
    assert!(!again.status.success());
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(err.contains("has a recording already"), "{err}");
}

/// `nodus gc` frees a deleted recording's files (the `.mraw` and its header) and the staged
/// bytes of an upload whose camera was deleted half-way, and keeps an upload still under way.
#[tokio::test]
async fn gc_frees_deleted_recordings_and_orphaned_uploads() {
    let mut app = TestApp::spawn().await;
    let (trial, cam) = trial_with_camera(&app, 0, W, H).await;
    assert_eq!(
        put_recording(&app, cam, photron_zip(3, 3), None)
            .await
            .status(),
        201
    );
    let mut waiting = Vec::new();
    for name in ["cam2", "cam3"] {
        let res = app
            .admin(Method::POST, &format!("/api/v1/trials/{trial}/cameras"))
            .json(&json!({"name": name, "width_px": W, "height_px": H}))
            .send()
            .await
            .unwrap();
        let id = json(res).await["id"].as_i64().unwrap();
        let chunk = put_recording(&app, id, vec![7; 100], Some("bytes 0-99/1000".into())).await;
        assert_eq!(chunk.status(), 202);
        waiting.push(id);
    }
    let gone = app
        .admin(Method::DELETE, &format!("/api/v1/cameras/{}", waiting[0]))
        .send()
        .await
        .unwrap();
    assert_eq!(gone.status(), 204);
    let deleted = app
        .admin(Method::DELETE, &format!("/api/v1/cameras/{cam}/recording"))
        .send()
        .await
        .unwrap();
    assert_eq!(deleted.status(), 204);
    let before = stored_files(&app);
    app.kill();
    let out = std::process::Command::new(nodus_bin())
        .arg("gc")
        .arg("--data-dir")
        .arg(app.dir.path().join("data"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.starts_with("removed 2 blob records"), "{text}");
    assert_eq!(stored_files(&app), before - 3, "{text}");
    let kept = app
        .dir
        .path()
        .join(format!("data/uploads/recording-{}.part", waiting[1]));
    assert!(kept.exists(), "an upload under way keeps its bytes");
}

/// The footage crate's writers of camera files (per the published layouts), shared with its
/// own tests.
#[path = "../../footage/tests/support/mod.rs"]
pub(crate) mod files;

/// Two Phantom `.cine` recordings (12-bit packed, bottom-up rows) of two cameras, the second
/// triggered 1 s later: each is described from its header (first image number, rate, trigger
/// time), its frames are served as recorded, and the frame offset suggested from the trigger
/// times is −1 s × the rate.
#[tokio::test]
async fn phantom_cine_recordings_with_trigger_times() {
    let app = TestApp::spawn().await;
    let (w, h) = (64u32, 48u32);
    let (trial, cam1) = trial_with_camera(&app, 0, w, h).await;
    let cam2 = app
        .admin(Method::POST, &format!("/api/v1/trials/{trial}/cameras"))
        .json(&json!({"name": "cam2", "width_px": w, "height_px": h}))
        .send()
        .await
        .unwrap();
    let cam2 = json(cam2).await["id"].as_i64().unwrap();
    let frames: Vec<Vec<u16>> = (0..5).map(|i| files::pattern(w, h, i, 4095)).collect();
    let mut spec = files::CineSpec::new(w, h, files::CineLayout::Packed12);
    let mut described = Vec::new();
    for cam in [cam1, cam2] {
        let res = put_recording(&app, cam, spec.file(&frames), None).await;
        assert_eq!(res.status(), 201);
        described.push(json(res).await);
        spec.trigger_seconds += 1;
    }
    let r = &described[0];
    assert_eq!(r["format"], "phantom-cine");
    assert_eq!(
        (r["frames"].as_i64(), r["bit_depth"].as_i64()),
        (Some(5), Some(12))
    );
    assert_eq!(r["first_frame"], -100);
    assert!(
        r["trigger_time"]
            .as_str()
            .unwrap()
            .starts_with("2023-11-14T22:13:20.5"),
        "{r}"
    );
    let (pixels, _) = frame_pixels(&app, cam2, 4).await;
    let want: Vec<u8> = frames[4].iter().map(|&v| eight_bit(v, 12)).collect();
    assert_eq!(pixels, want);

    let check = get_json(&app, &format!("/api/v1/trials/{trial}/frames")).await;
    assert_eq!(check["offset_basis"], "trigger-times");
    let rate = r["frame_rate_hz"].as_f64().unwrap();
    let o = check["cameras"][1]["suggested_offset_frames"]
        .as_f64()
        .unwrap();
    assert!((o + rate).abs() < 1e-6, "{o} against −{rate}");
}

/// A video (lossless FFV1 grey in Matroska, made by the `ffmpeg` command) through the API:
/// with a server built with video (`NODUS_BUILD_FEATURES=nodus/video`, as `.ci/run` runs this
/// test), it is described as FFmpeg reads it and its frames are served exactly as `ffmpeg`
/// decodes them; without, it is refused with a 422 that says the build reads no video.
#[tokio::test]
async fn a_video_through_the_api() {
    let Ok(probe) = std::process::Command::new("ffmpeg")
        .arg("-version")
        .output()
    else {
        assert!(
            std::env::var_os("NODUS_REQUIRE_FFMPEG").is_none(),
            "NODUS_REQUIRE_FFMPEG is set but the ffmpeg command is missing"
        );
        eprintln!("SKIPPED: no ffmpeg command (apt install ffmpeg)");
        return;
    };
    assert!(probe.status.success());
    let (w, h, n) = (64u32, 48u32, 10u32);
    let dir = tempfile::tempdir().unwrap();
    let video = dir.path().join("clip.mkv");
    let made = std::process::Command::new("ffmpeg")
        .args(["-hide_banner", "-loglevel", "error", "-f", "lavfi", "-i"])
        .arg(format!(
            "testsrc2=size={w}x{h}:rate=250:duration={}",
            f64::from(n) / 250.0
        ))
        .args(["-pix_fmt", "gray", "-c:v", "ffv1", "-g", "4"])
        .arg(&video)
        .status()
        .unwrap();
    assert!(made.success());
    let app = TestApp::spawn().await;
    let (_, cam) = trial_with_camera(&app, 0, w, h).await;
    let res = put_recording(&app, cam, std::fs::read(&video).unwrap(), None).await;
    let with_video = std::env::var("NODUS_BUILD_FEATURES").is_ok_and(|f| f.contains("video"));
    if !with_video {
        let p = problem(res, 422).await;
        assert!(p.to_string().contains("reads no video"), "{p}");
        eprintln!("(this server reads no video; .ci/run runs this test again with nodus/video)");
        return;
    }
    assert_eq!(res.status(), 201, "{}", res.text().await.unwrap());
    let r = json(res).await;
    assert_eq!(r["format"], "video");
    assert_eq!(
        (r["frames"].as_i64(), r["bit_depth"].as_i64()),
        (Some(i64::from(n)), Some(8))
    );
    assert_eq!(r["frame_rate_hz"], 250.0);
    assert_eq!(r["first_frame"], 0);
    // Frame 6 sits after a key frame (every 4th): the server decodes from frame 4 onwards.
    for f in [6u32, 0, 9] {
        let raw = std::process::Command::new("ffmpeg")
            .args(["-hide_banner", "-loglevel", "error", "-i"])
            .arg(&video)
            .arg("-vf")
            .arg(format!("select=eq(n\\,{f})"))
            .args(["-frames:v", "1", "-f", "rawvideo", "-pix_fmt", "gray", "-"])
            .output()
            .unwrap();
        assert!(raw.status.success());
        let (pixels, _) = frame_pixels(&app, cam, i64::from(f)).await;
        assert_eq!(pixels, raw.stdout, "frame {f} as ffmpeg decodes it");
    }
}
