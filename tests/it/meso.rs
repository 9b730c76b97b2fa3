//! The mesosurface (issue 10) over HTTP: height maps and venation stored per template with a
//! version, and a reconstruction's displaced, textured wings as glTF, OBJ + MTL, Fig 10E and a
//! rendered picture; the metrics do not change when a height map is added.

use std::io::Read;
use std::time::Duration;

use base64::Engine;
use reqwest::Method;
use serde_json::{Value, json};

use crate::jobs::{digitizations, import_synth, reconstruction_of, submit, wait_done};
use crate::support::{TestApp, json, problem};

fn b64(bytes: &[u8]) -> String {
    base64::engine::general_purpose::STANDARD.encode(bytes)
}

fn png(img: image::DynamicImage) -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

/// A top-down picture of a template at 0.05 mm/px: bright membrane (230) with dark (40)
/// veins 4 px wide along the span at 20 %, 45 % and 70 % of the bounding box's chord, and
/// one cross vein at mid-span. Returns the PNG, mm per px and the origin pixel.
fn vein_image(template: &Value) -> (Vec<u8>, f64, [f64; 2]) {
    let v = template["vertices"].as_array().unwrap();
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in v {
        for k in 0..2 {
            let c = p[k].as_f64().unwrap();
            lo[k] = lo[k].min(c);
            hi[k] = hi[k].max(c);
        }
    }
    let s = 0.05;
    let margin = 10.0;
    let (w, h) = (
        ((hi[0] - lo[0]) / s + 2.0 * margin) as u32,
        ((hi[1] - lo[1]) / s + 2.0 * margin) as u32,
    );
    let origin = [margin - lo[0] / s, margin - lo[1] / s];
    let img = image::GrayImage::from_fn(w, h, |c, r| {
        let y = (f64::from(r) - margin) / (f64::from(h) - 2.0 * margin);
        let x = (f64::from(c) - margin) / (f64::from(w) - 2.0 * margin);
        let near = |t: f64, a: f64, n: f64| ((t - a) * n).abs() < 2.0;
        let vein = [0.2, 0.45, 0.7]
            .iter()
            .any(|&a| near(y, a, f64::from(h) - 2.0 * margin))
            || near(x, 0.5, f64::from(w) - 2.0 * margin);
        image::Luma([if vein { 40 } else { 230 }])
    });
    (png(image::DynamicImage::ImageLuma8(img)), s, origin)
}

async fn get(app: &TestApp, path: &str) -> reqwest::Response {
    app.admin(Method::GET, path).send().await.unwrap()
}

async fn bytes_ok(app: &TestApp, path: &str) -> Vec<u8> {
    let res = get(app, path).await;
    assert_eq!(res.status(), 200, "{path}");
    res.bytes().await.unwrap().to_vec()
}

/// The JSON chunk of a GLB.
fn glb_json(glb: &[u8]) -> Value {
    assert_eq!(&glb[..4], b"glTF");
    assert_eq!(
        u32::from_le_bytes(glb[8..12].try_into().unwrap()) as usize,
        glb.len()
    );
    let len = u32::from_le_bytes(glb[12..16].try_into().unwrap()) as usize;
    assert_eq!(&glb[16..20], b"JSON");
    serde_json::from_slice(&glb[20..20 + len]).unwrap()
}

#[tokio::test]
async fn mesosurface_of_a_reconstruction() {
    let app = TestApp::spawn().await;
    let trial = import_synth(&app, "meso", 4, 1).await;
    let templates = json(get(&app, &format!("/api/v1/trials/{trial}/templates")).await).await;
    let templates = templates["results"].as_array().unwrap().clone();
    let t0 = &templates[0];
    let (tid, wing) = (t0["id"].as_i64().unwrap(), t0["name"].as_str().unwrap());
    let hm = format!("/api/v1/templates/{tid}/height-map");

    // Reconstruct before any height map; keep the metrics.
    let did = digitizations(&app, trial).await[0]["id"].as_i64().unwrap();
    let job = submit(&app, &app.admin_token, did).await;
    let done = wait_done(&app, job["id"].as_i64().unwrap(), Duration::from_secs(300)).await;
    let rec = reconstruction_of(&app, &done).await;
    let rid = rec["id"].as_i64().unwrap();
    let metrics_before =
        bytes_ok(&app, &format!("/api/v1/reconstructions/{rid}/metrics.csv")).await;
    let glb_path = format!("/api/v1/reconstructions/{rid}/mesosurface.glb");
    // Nothing to show yet: 409, and no height map.
    problem(get(&app, &glb_path).await, 409).await;
    problem(get(&app, &hm).await, 404).await;

    // Bad uploads name the field.
    for (body, field) in [
        (json!({"kind": "png", "png_base64": "!!"}), "png_base64"),
        (
            json!({"kind": "png", "png_base64": b64(b"not a png"), "mm_per_unit": 1e-5}),
            "png_base64",
        ),
        (
            json!({"kind": "png", "png_base64": b64(&png(image::DynamicImage::new_luma16(4, 4)))}),
            "mm_per_unit",
        ),
        (
            // 9000 px wide: refused from its header, before decoding.
            json!({"kind": "png", "png_base64": b64(&png(image::DynamicImage::new_luma16(9000, 1))),
                   "mm_per_unit": 1e-5}),
            "png_base64",
        ),
        (
            json!({"kind": "profiles", "csv": "span,x_c,z_c\n0.5,0.2,0.01\n"}),
            "csv",
        ),
        (
            json!({"kind": "procedural", "procedural": {"fillet": 0.9}}),
            "fillet",
        ),
        (json!({"kind": "procedural", "csv": "x"}), "csv"),
    ] {
        let res = app
            .admin(Method::PUT, &hm)
            .json(&body)
            .send()
            .await
            .unwrap();
        let p = problem(res, 422).await;
        assert_eq!(p["errors"][0]["field"], field, "{body}: {p}");
    }
    // Operators may not write templates' height maps.
    let op = app.user_with_token("op", "operator").await;
    let res = app
        .req(Method::PUT, &hm, &op)
        .json(&json!({"kind": "procedural"}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 403);

    // A 16-bit PNG height map, then the procedural profile: the version counts uploads.
    let ramp = image::ImageBuffer::<image::Luma<u16>, _>::from_fn(16, 8, |c, _| {
        image::Luma([(c * 4000) as u16])
    });
    let res = app
        .admin(Method::PUT, &hm)
        .json(
            &json!({"kind": "png", "png_base64": b64(&png(image::DynamicImage::ImageLuma16(ramp))),
                      "mm_per_unit": 1e-5}),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    assert_eq!(res.headers()["etag"], "\"v1\"");
    let v1 = json(res).await;
    assert_eq!(
        (v1["version"].as_i64(), v1["has_file"].as_bool()),
        (Some(1), Some(true))
    );
    assert_eq!(v1["description"]["kind"], "image");
    let res = app
        .admin(Method::PUT, &hm)
        .json(&json!({"kind": "procedural"}))
        .send()
        .await
        .unwrap();
    let v2 = json(res).await;
    assert_eq!(v2["version"], 2, "{v2}");
    assert_eq!(v2["description"]["kind"], "procedural");
    assert_eq!(json(get(&app, &hm).await).await["version"], 2);
    // A stale If-Match is refused; the current one passes.
    let res = app
        .admin(Method::PUT, &hm)
        .header("if-match", "\"v1\"")
        .json(&json!({"kind": "procedural"}))
        .send()
        .await
        .unwrap();
    problem(res, 412).await;
    let res = app
        .admin(Method::PUT, &hm)
        .header("if-match", "\"v2\"")
        .json(&json!({"kind": "procedural"}))
        .send()
        .await
        .unwrap();
    assert_eq!(json(res).await["version"], 3);

    // Venation from a synthetic vein image.
    let (image, mm_per_px, origin) = vein_image(&t0["template"]);
    let ven = format!("/api/v1/templates/{tid}/venation");
    let bad = app
        .admin(Method::PUT, &ven)
        .json(&json!({"image_base64": b64(&image), "mm_per_px": 0.0, "origin_px": origin}))
        .send()
        .await
        .unwrap();
    assert_eq!(problem(bad, 422).await["errors"][0]["field"], "mm_per_px");
    let bad = app
        .admin(Method::PUT, &ven)
        .json(
            &json!({"image_base64": b64(&image), "mm_per_px": mm_per_px, "origin_px": origin,
                      "sigmas_px": [-1.0]}),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(problem(bad, 422).await["errors"][0]["field"], "sigmas_px");
    let res = app
        .admin(Method::PUT, &ven)
        .json(
            &json!({"image_base64": b64(&image), "mm_per_px": mm_per_px, "origin_px": origin,
                      "sigmas_px": [1.0, 2.0], "texture_size": [256, 64]}),
        )
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    assert_eq!(json(res).await["version"], 1);
    let tex = bytes_ok(&app, &format!("{ven}.png")).await;
    let tex = image::load_from_memory(&tex).unwrap().into_rgba8();
    assert_eq!(tex.dimensions(), (256, 64));
    // Veins are opaque, membrane see-through (default membrane alpha 0.2 → 51).
    let opaque = tex.pixels().filter(|p| p[3] > 200).count();
    let clear = tex.pixels().filter(|p| p[3] < 80).count();
    assert!(
        opaque > 256 && clear > 256 * 64 / 2,
        "{opaque} opaque, {clear} clear texels"
    );
    // Frangi finds the same veins: a new version, and the texture's opaque texels mostly
    // where Sato's were.
    let res = app
        .admin(Method::PUT, &ven)
        .json(
            &json!({"image_base64": b64(&image), "mm_per_px": mm_per_px, "origin_px": origin,
                      "filter": "frangi", "sigmas_px": [1.0, 2.0], "texture_size": [256, 64]}),
        )
        .send()
        .await
        .unwrap();
    let v2 = json(res).await;
    assert_eq!(
        (v2["version"].as_i64(), v2["params"]["filter"].as_str()),
        (Some(2), Some("frangi")),
        "{v2}"
    );
    let tex2 = bytes_ok(&app, &format!("{ven}.png")).await;
    let tex2 = image::load_from_memory(&tex2).unwrap().into_rgba8();
    let both = tex
        .pixels()
        .zip(tex2.pixels())
        .filter(|(a, b)| a[3] > 200 && b[3] > 200)
        .count();
    let opaque2 = tex2.pixels().filter(|p| p[3] > 200).count();
    assert!(
        2 * both > opaque2 && opaque2 > 100,
        "{both} shared of {opaque2} Frangi vein texels"
    );

    // The metrics are unchanged: the same reconstruction is reused (height maps are not a
    // reconstruction input) and serves the same table.
    assert_eq!(submit(&app, &app.admin_token, did).await["id"], job["id"]);
    let metrics_after = bytes_ok(&app, &format!("/api/v1/reconstructions/{rid}/metrics.csv")).await;
    assert_eq!(metrics_before, metrics_after);

    // mesosurface.glb: every wing, UVs, normals, the texture, the animation.
    let glb = bytes_ok(&app, &format!("{glb_path}?level=2")).await;
    let doc = glb_json(&glb);
    assert_eq!(doc["meshes"].as_array().unwrap().len(), templates.len());
    for m in doc["meshes"].as_array().unwrap() {
        let attrs = &m["primitives"][0]["attributes"];
        assert!(
            attrs["TEXCOORD_0"].is_u64() && attrs["NORMAL"].is_u64(),
            "{m}"
        );
    }
    assert_eq!(doc["images"].as_array().unwrap().len(), 1);
    assert_eq!(doc["images"][0]["mimeType"], "image/png");
    assert_eq!(doc["animations"][0]["name"], "trial");
    // Served again from the cache, byte for byte; a bad level is a 422.
    assert_eq!(bytes_ok(&app, &format!("{glb_path}?level=2")).await, glb);
    let p = problem(get(&app, &format!("{glb_path}?level=9")).await, 422).await;
    assert_eq!(p["errors"][0]["field"], "level");

    // OBJ + MTL + PNG of frame 0.
    let zip = bytes_ok(
        &app,
        &format!("/api/v1/reconstructions/{rid}/mesosurface/{wing}.zip?frame=0&level=2"),
    )
    .await;
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(zip)).unwrap();
    let mut names: Vec<String> = archive
        .file_names()
        .map(|n| n.unwrap().into_owned())
        .collect();
    names.sort();
    let stem: String = wing
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    assert_eq!(
        names,
        vec![
            format!("{stem}.mtl"),
            format!("{stem}.obj"),
            format!("{stem}.png")
        ]
    );
    let mut obj = String::new();
    archive
        .by_name(&format!("{stem}.obj"))
        .unwrap()
        .read_to_string(&mut obj)
        .unwrap();
    let count = |p: &str| obj.lines().filter(|l| l.starts_with(p)).count();
    assert!(count("v ") > 50 && count("v ") == count("vt ") && count("v ") == count("vn "));
    assert!(obj.contains(&format!("mtllib {stem}.mtl")));
    let mut mtl = String::new();
    archive
        .by_name(&format!("{stem}.mtl"))
        .unwrap()
        .read_to_string(&mut mtl)
        .unwrap();
    assert!(mtl.contains(&format!("map_Kd {stem}.png")), "{mtl}");
    problem(
        get(
            &app,
            &format!("/api/v1/reconstructions/{rid}/mesosurface/{wing}.zip?frame=99"),
        )
        .await,
        404,
    )
    .await;

    // Fig 10E as SVG and PNG; a wing without a height map has none to plot.
    let fig = format!("/api/v1/reconstructions/{rid}/figures/fig10e");
    let svg = String::from_utf8(bytes_ok(&app, &format!("{fig}.svg?wing={wing}")).await).unwrap();
    for s in ["30 % span", "50 % span", "70 % span"] {
        assert!(svg.contains(s), "{s}");
    }
    let fig_png = bytes_ok(&app, &format!("{fig}.png?wing={wing}")).await;
    assert!(image::load_from_memory(&fig_png).is_ok());
    let other = templates[1]["name"].as_str().unwrap();
    problem(get(&app, &format!("{fig}.svg?wing={other}")).await, 409).await;

    // render.png of frame 0: the right size, and the wing is drawn (not all background), with
    // dark veins and light membrane.
    let pic = bytes_ok(
        &app,
        &format!("/api/v1/reconstructions/{rid}/render.png?frame=0&wing={wing}"),
    )
    .await;
    let pic = image::load_from_memory(&pic).unwrap().into_rgb8();
    assert_eq!(pic.dimensions(), (960, 720));
    let bg = *pic.get_pixel(0, 0);
    let wing_px: Vec<_> = pic.pixels().filter(|p| **p != bg).collect();
    assert!(
        wing_px.len() > 960 * 720 / 50,
        "{} wing pixels",
        wing_px.len()
    );
    let dark = wing_px.iter().filter(|p| p[0] < 60).count();
    let light = wing_px.iter().filter(|p| p[0] > 120).count();
    assert!(dark > 50 && light > 50, "{dark} dark, {light} light");
    let p = problem(
        get(
            &app,
            &format!("/api/v1/reconstructions/{rid}/render.png?frame=-1"),
        )
        .await,
        422,
    )
    .await;
    assert_eq!(p["errors"][0]["field"], "frame");

    // Delete keeps the count: the next upload is version 4.
    let res = app.admin(Method::DELETE, &hm).send().await.unwrap();
    assert_eq!(res.status(), 204);
    problem(get(&app, &hm).await, 404).await;
    let res = app
        .admin(Method::PUT, &hm)
        .json(&json!({"kind": "procedural", "procedural": {"fillet": 0.05}}))
        .send()
        .await
        .unwrap();
    assert_eq!(json(res).await["version"], 4);
}
