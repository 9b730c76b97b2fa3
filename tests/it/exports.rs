//! Export archives and mesh downloads of a reconstruction, and aggregates going stale with
//! their members, against the real binary.

use std::collections::{BTreeMap, BTreeSet};
use std::io::Read;
use std::time::Duration;

use reqwest::Method;
use serde_json::{Value, json};

use crate::jobs::{digitizations, import_synth, reconstruction_of, submit, wait_done};
use crate::support::{TestApp, json as body_json, problem};

async fn get(app: &TestApp, path: &str) -> reqwest::Response {
    app.admin(Method::GET, path).send().await.unwrap()
}

/// Submits an export of `rid` with `body` (None: no body at all) and returns the job.
async fn export(app: &TestApp, rid: i64, body: Option<Value>) -> Value {
    let mut req = app.admin(
        Method::POST,
        &format!("/api/v1/reconstructions/{rid}/exports"),
    );
    if let Some(b) = body {
        req = req.json(&b);
    }
    let res = req.send().await.unwrap();
    assert_eq!(res.status(), 202, "submit an export");
    let location = res.headers()["location"].to_str().unwrap().to_string();
    let job = body_json(res).await;
    assert_eq!(location, format!("/api/v1/jobs/{}", job["id"]));
    assert_eq!(job["kind"], "export");
    job
}

/// Waits for an export job and returns the export's metadata.
async fn finished_export(app: &TestApp, job: &Value) -> Value {
    let done = wait_done(app, job["id"].as_i64().unwrap(), Duration::from_secs(600)).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    assert!(done["progress"].as_f64().unwrap() >= 1.0, "{done}");
    let url = done["result_url"].as_str().unwrap();
    assert!(url.starts_with("/api/v1/exports/"), "{url}");
    let res = get(app, url).await;
    assert_eq!(res.status(), 200);
    body_json(res).await
}

/// Downloads an export's zip and reads every entry.
async fn download(app: &TestApp, meta: &Value) -> BTreeMap<String, Vec<u8>> {
    let res = get(app, meta["download_url"].as_str().unwrap()).await;
    assert_eq!(res.status(), 200);
    assert_eq!(res.headers()["content-type"], "application/zip");
    let disposition = res.headers()["content-disposition"].to_str().unwrap();
    assert!(
        disposition.starts_with("attachment; filename=\"") && disposition.ends_with(".zip\""),
        "{disposition}"
    );
    let etag = res.headers()["etag"].to_str().unwrap().to_string();
    assert_eq!(etag, format!("\"{}\"", meta["sha256"].as_str().unwrap()));
    let bytes = res.bytes().await.unwrap();
    assert_eq!(bytes.len() as i64, meta["size_bytes"].as_i64().unwrap());
    let again = app
        .admin(Method::GET, meta["download_url"].as_str().unwrap())
        .header("if-none-match", &etag)
        .send()
        .await
        .unwrap();
    assert_eq!(again.status(), 304, "revalidated by ETag");
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(bytes.to_vec())).unwrap();
    let mut out = BTreeMap::new();
    for i in 0..zip.len() {
        let mut f = zip.by_index(i).unwrap();
        let mut buf = Vec::new();
        f.read_to_end(&mut buf).unwrap();
        out.insert(f.name().unwrap().to_string(), buf);
    }
    out
}

fn text(files: &BTreeMap<String, Vec<u8>>, name: &str) -> String {
    String::from_utf8(
        files
            .get(name)
            .unwrap_or_else(|| panic!("{name} in the zip"))
            .clone(),
    )
    .unwrap()
}

/// (header, data rows) of a CSV, parsed by the rules (quoted fields too).
fn csv_table(text: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut lines = text.lines().filter(|l| !l.is_empty());
    let split = |l: &str| -> Vec<String> {
        let mut out = vec![String::new()];
        let mut quoted = false;
        for c in l.chars() {
            match c {
                '"' => quoted = !quoted,
                ',' if !quoted => out.push(String::new()),
                c => out.last_mut().unwrap().push(c),
            }
        }
        out
    };
    let header = split(lines.next().expect("a header"));
    let rows: Vec<Vec<String>> = lines.map(split).collect();
    for r in &rows {
        assert_eq!(r.len(), header.len(), "row {r:?} has the header's width");
    }
    (header, rows)
}

/// `v ` lines of an OBJ; `element vertex` of a PLY; `POINTS` of a VTK.
fn obj_vertices(t: &str) -> usize {
    t.lines().filter(|l| l.starts_with("v ")).count()
}
fn ply_vertices(t: &str) -> usize {
    let n = t
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .expect("a PLY vertex element");
    n.trim().parse().unwrap()
}
fn vtk_points(t: &str) -> usize {
    assert!(
        t.starts_with("# vtk DataFile Version 3.0"),
        "a legacy VTK file"
    );
    let n = t
        .lines()
        .find_map(|l| l.strip_prefix("POINTS "))
        .expect("VTK points");
    n.split_whitespace().next().unwrap().parse().unwrap()
}

fn file_part(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// A synthetic trial (24 frames: one wing-beat; two operators) is reconstructed twice and
/// pooled. One reconstruction is exported: by default without per-frame meshes (tables,
/// control points, glTF, figures), and with every format: every file the export lists is in the zip and
/// parses, row counts follow the reconstruction (markers: points × frames; control points:
/// fitted frames × control vertices; planes: measured frames), each OBJ has the vertex count
/// of its PLY and VTK, the glTF files are glTF; the same request again returns the same job
/// and archive, other options another one. The mesh routes serve single files with their
/// content types and refuse bad names and frames. Once a member digitization changes, its
/// reconstruction and the aggregate are stale (in the aggregate and the trial's list), and a
/// new export's README says so.
#[tokio::test]
async fn a_reconstruction_exports_as_one_zip_and_aggregates_go_stale() {
    let app = TestApp::spawn_with(&["--workers", "2"]).await;
    let trial = import_synth(&app, "export", 24, 2).await;
    let digs = digitizations(&app, trial).await;
    let mut jobs = Vec::new();
    for d in &digs {
        jobs.push(submit(&app, &app.admin_token, d["id"].as_i64().unwrap()).await);
    }
    let mut recs = Vec::new();
    for job in &jobs {
        let done = wait_done(&app, job["id"].as_i64().unwrap(), Duration::from_secs(900)).await;
        recs.push(reconstruction_of(&app, &done).await);
    }
    let rec = recs[0].clone();
    let rid = rec["id"].as_i64().unwrap();
    let full = body_json(
        get(
            &app,
            &format!("/api/v1/reconstructions/{rid}/reconstruction.json"),
        )
        .await,
    )
    .await;
    let frames = full["frames"].as_u64().unwrap() as usize;
    let first = full["first_frame"].as_u64().unwrap() as usize;
    assert_eq!(frames, 24);

    // Bad options are 422 naming the field, before any job is made.
    for (body, field) in [
        (json!({"surfaces": "soft"}), "surfaces"),
        (json!({"formats": ["stl"]}), "formats"),
        (json!({"colour": true}), "colour"),
    ] {
        let res = app
            .admin(
                Method::POST,
                &format!("/api/v1/reconstructions/{rid}/exports"),
            )
            .json(&body)
            .send()
            .await
            .unwrap();
        let p = problem(res, 422).await;
        assert!(
            p["errors"][0]["field"].as_str().unwrap().contains(field),
            "{p}"
        );
    }
    problem(
        app.admin(Method::POST, "/api/v1/reconstructions/999999/exports")
            .send()
            .await
            .unwrap(),
        404,
    )
    .await;

    // The default archive (no body): tables, control points, animated glTF and figures of
    // every surface kind; no per-frame meshes.
    let started = std::time::Instant::now();
    let job = export(&app, rid, None).await;
    let default_meta = finished_export(&app, &job).await;
    let took = started.elapsed();
    assert_eq!(default_meta["reconstruction_id"], rid);
    assert_eq!(default_meta["stale"], false, "{default_meta}");
    assert_eq!(
        default_meta["options"]["surfaces"],
        json!(["deformable", "paper", "best-fit"])
    );
    assert_eq!(default_meta["options"]["formats"], json!(["glb"]));
    let default_files = download(&app, &default_meta).await;
    eprintln!(
        "default export: {} files, {} bytes zipped, {:.1} s from submit to done",
        default_files.len(),
        default_meta["size_bytes"],
        took.as_secs_f64()
    );
    assert!(
        !default_files
            .keys()
            .any(|k| k.ends_with(".obj") || k.ends_with(".ply") || k.ends_with(".vtk")),
        "no per-frame meshes by default"
    );
    for kind in ["deformable", "paper", "best-fit"] {
        assert!(
            default_files.contains_key(&format!("wings-{kind}.glb")),
            "{kind}"
        );
    }
    for name in [
        "reconstruction.json",
        "metrics.csv",
        "stroke.csv",
        "README.txt",
    ] {
        assert!(default_files.contains_key(name), "{name}");
    }
    assert!(
        default_files
            .keys()
            .any(|k| k.ends_with("control-deformable.csv"))
    );
    assert!(default_files.keys().any(|k| k.ends_with("fig8.svg")));

    // Everything: the per-frame meshes too.
    let started = std::time::Instant::now();
    let every = json!({"formats": ["obj", "ply", "vtk", "glb"]});
    let full_job = export(&app, rid, Some(every)).await;
    assert_ne!(full_job["id"], job["id"]);
    let meta = finished_export(&app, &full_job).await;
    let took = started.elapsed();
    assert_eq!(
        meta["options"]["formats"],
        json!(["obj", "ply", "vtk", "glb"])
    );
    let files = download(&app, &meta).await;
    for (name, bytes) in &default_files {
        if name != "README.txt" {
            assert_eq!(
                files.get(name),
                Some(bytes),
                "{name}: the same in both archives"
            );
        }
    }
    let listed: BTreeSet<String> = meta["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["name"].as_str().unwrap().to_string())
        .collect();
    let present: BTreeSet<String> = files.keys().cloned().collect();
    assert_eq!(
        listed, present,
        "the metadata lists exactly the zip's files"
    );
    for f in meta["files"].as_array().unwrap() {
        let name = f["name"].as_str().unwrap();
        assert_eq!(
            f["size_bytes"].as_u64().unwrap() as usize,
            files[name].len(),
            "{name}"
        );
    }
    eprintln!(
        "export: {} files, {} bytes zipped, {} bytes unzipped, {:.1} s from submit to done",
        files.len(),
        meta["size_bytes"],
        files.values().map(Vec::len).sum::<usize>(),
        took.as_secs_f64()
    );

    // README: provenance, status, the file list.
    let readme = text(&files, "README.txt");
    assert!(readme.contains("Status: current"), "{readme}");
    let d0 = &digs
        .iter()
        .find(|d| d["id"] == rec["digitization_id"])
        .unwrap();
    assert!(
        readme.contains(&format!(
            "digitization: {} version {}",
            d0["id"], rec["inputs"]["digitization_version"]
        )),
        "{readme}"
    );
    assert!(readme.contains(&format!(
        "calibration: {} version {}",
        rec["inputs"]["calibration_id"], rec["inputs"]["calibration_version"]
    )));
    assert!(readme.contains("Made by Nodus "));
    for name in &listed {
        if name != "README.txt" {
            assert!(readme.contains(name.as_str()), "README lists {name}");
        }
    }

    // The JSON is the stored result.
    let stored: Value = serde_json::from_slice(&files["reconstruction.json"]).unwrap();
    assert_eq!(stored, full);

    // Tables.
    let (h, rows) = csv_table(&text(&files, "markers.csv"));
    assert_eq!(h[..3], ["point", "frame", "x_mm"]);
    let points = full["points"].as_array().unwrap().len();
    assert_eq!(rows.len(), points * frames, "markers: points × frames");
    assert!(rows.iter().any(|r| r[5] == "observed"));
    let (h, rows) = csv_table(&text(&files, "planes.csv"));
    assert_eq!(h[0], "wing");
    let wings = rec["summary"]["wings"].as_array().unwrap().clone();
    let measured: u64 = wings
        .iter()
        .map(|w| w["frames_measured"].as_u64().unwrap())
        .sum();
    assert_eq!(
        rows.len() as u64,
        measured,
        "planes: one row per measured wing-frame"
    );
    let (h, rows) = csv_table(&text(&files, "metrics.csv"));
    assert_eq!(h[..4], ["wing", "frame", "direction", "cut"]);
    assert!(rows.len() as u64 > measured);
    let (h, _) = csv_table(&text(&files, "stroke.csv"));
    assert_eq!(h[0], "wing");

    // Per wing and surface kind: control points and per-frame meshes.
    for w in &wings {
        let name = w["name"].as_str().unwrap();
        let part = file_part(name);
        let fitted = w["frames_fitted"].as_u64().unwrap() as usize;
        let (h, rows) = csv_table(&text(
            &files,
            &format!("wings/{part}/control-deformable.csv"),
        ));
        assert_eq!(h, ["wing", "frame", "vertex", "x_mm", "y_mm", "z_mm"]);
        assert!(
            fitted > 0 && rows.len() % fitted == 0,
            "{name}: {} rows",
            rows.len()
        );
        let control = rows.len() / fitted;
        assert!(control >= 4, "{name}: {control} control vertices");
        assert!(rows.iter().all(|r| r[0] == name));
        for kind in ["deformable", "paper", "best-fit"] {
            let dir = format!("wings/{part}/{kind}/");
            let objs: Vec<&String> = files
                .keys()
                .filter(|k| k.starts_with(&dir) && k.ends_with(".obj"))
                .collect();
            if kind == "deformable" {
                assert_eq!(objs.len(), fitted, "{name}: one OBJ per fitted frame");
            }
            for obj in objs {
                let stem = obj.trim_end_matches(".obj");
                let n = obj_vertices(&text(&files, obj));
                assert!(n > control, "{obj}: {n} vertices");
                assert_eq!(
                    ply_vertices(&text(&files, &format!("{stem}.ply"))),
                    n,
                    "{stem}"
                );
                assert_eq!(
                    vtk_points(&text(&files, &format!("{stem}.vtk"))),
                    n,
                    "{stem}"
                );
                let frame: usize = stem.rsplit('_').next().unwrap().parse().unwrap();
                assert!((first..first + frames).contains(&frame), "{stem}");
            }
            for ext in ["vtk", "ply"] {
                let series = format!("{dir}{part}.{ext}.series");
                if let Some(bytes) = files.get(&series) {
                    let doc: Value = serde_json::from_slice(bytes).unwrap();
                    for f in doc["files"].as_array().unwrap() {
                        let listed = format!("{dir}{}", f["name"].as_str().unwrap());
                        assert!(files.contains_key(&listed), "{series} names {listed}");
                    }
                }
            }
        }
        // Figs 6–9 of the wings with a stroke analysis.
        for fig in ["fig6", "fig7", "fig8", "fig9"] {
            if let Some(svg) = files.get(&format!("wings/{part}/{fig}.svg")) {
                assert!(String::from_utf8_lossy(svg).contains("<svg"));
            }
        }
    }
    assert!(
        files.keys().any(|k| k.ends_with("fig8.svg")),
        "a wing-beat gives figures"
    );
    for kind in ["deformable", "paper", "best-fit"] {
        let glb = &files[&format!("wings-{kind}.glb")];
        assert_eq!(&glb[..4], b"glTF");
        assert_eq!(
            u32::from_le_bytes(glb[8..12].try_into().unwrap()) as usize,
            glb.len()
        );
    }
    // The synthetic bundle has expert masks.
    let acc: Value = serde_json::from_slice(&files["accuracy/accuracy.json"]).unwrap();
    let (h, rows) = csv_table(&text(&files, "accuracy/accuracy.csv"));
    assert_eq!(h[0], "wing");
    assert_eq!(rows.len(), acc["views"].as_array().unwrap().len());
    assert!(acc["masks"].as_u64().unwrap() > 0);

    // The same request again: the same job, the same archive.
    let again = export(&app, rid, Some(json!({"surfaces": "all"}))).await;
    assert_eq!(again["id"], job["id"]);
    assert_eq!(again["state"], "succeeded");
    // Other options: another, smaller archive without what was left out.
    let small = export(
        &app,
        rid,
        Some(json!({"surfaces": "deformable", "formats": ["obj"], "figures": false})),
    )
    .await;
    assert_ne!(small["id"], job["id"]);
    let small_meta = finished_export(&app, &small).await;
    let small_files = download(&app, &small_meta).await;
    assert!(small_meta["size_bytes"].as_i64() < meta["size_bytes"].as_i64());
    assert!(small_files.keys().any(|k| k.ends_with(".obj")));
    assert!(!small_files.keys().any(|k| k.ends_with(".ply")
        || k.ends_with(".svg")
        || k.ends_with(".glb")
        || k.contains("/paper/")));
    assert!(small_files.contains_key("markers.csv"));

    // Single mesh files.
    let wing = wings[0]["name"].as_str().unwrap();
    let part = file_part(wing);
    let base = format!("/api/v1/reconstructions/{rid}/meshes");
    let fitted_frame: usize = files
        .keys()
        .find(|k| k.starts_with(&format!("wings/{part}/deformable/")) && k.ends_with(".obj"))
        .unwrap()
        .trim_end_matches(".obj")
        .rsplit('_')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    let zipped = |ext: &str| {
        text(
            &files,
            &format!("wings/{part}/deformable/{part}_{fitted_frame:06}.{ext}"),
        )
    };
    for (ext, media) in [
        ("obj", "model/obj"),
        ("ply", "application/x-ply"),
        ("vtk", "application/x-vtk"),
    ] {
        let res = get(&app, &format!("{base}/{wing}.{ext}?frame={fitted_frame}")).await;
        assert_eq!(res.status(), 200, "{ext}");
        assert_eq!(res.headers()["content-type"], media);
        assert!(res.headers().contains_key("etag"));
        let body = res.text().await.unwrap();
        assert_eq!(body, zipped(ext), "the route serves the zip's {ext}");
    }
    let res = get(
        &app,
        &format!("{base}/{wing}.obj?frame={fitted_frame}&surfaces=paper"),
    )
    .await;
    assert_eq!(res.status(), 200);
    let paper = res.text().await.unwrap();
    assert_eq!(obj_vertices(&paper), obj_vertices(&zipped("obj")));
    assert_ne!(paper, zipped("obj"), "a rigid baseline is another surface");
    let res = get(&app, &format!("{base}/{wing}-control.csv")).await;
    assert_eq!(res.status(), 200);
    assert_eq!(res.headers()["content-type"], "text/csv; charset=utf-8");
    assert_eq!(
        res.text().await.unwrap(),
        text(&files, &format!("wings/{part}/control-deformable.csv"))
    );
    let res = get(
        &app,
        &format!("{base}/{wing}-control.csv?frame={fitted_frame}"),
    )
    .await;
    let (_, rows) = csv_table(&res.text().await.unwrap());
    assert!(!rows.is_empty() && rows.iter().all(|r| r[1] == fitted_frame.to_string()));
    problem(get(&app, &format!("{base}/{wing}.obj")).await, 422).await;
    let p = problem(get(&app, &format!("{base}/{wing}.obj?frame=0")).await, 422).await;
    assert_eq!(p["errors"][0]["field"], "frame");
    problem(
        get(&app, &format!("{base}/{wing}.obj?frame={}", first + frames)).await,
        422,
    )
    .await;
    problem(
        get(&app, &format!("{base}/nowing.obj?frame={fitted_frame}")).await,
        404,
    )
    .await;
    problem(
        get(&app, &format!("{base}/{wing}.stl?frame={fitted_frame}")).await,
        404,
    )
    .await;
    problem(
        get(&app, &format!("{base}/{wing}.obj?frame=1&surfaces=soft")).await,
        400,
    )
    .await;
    problem(
        get(&app, "/api/v1/reconstructions/999999/meshes/x.obj?frame=1").await,
        404,
    )
    .await;
    problem(get(&app, "/api/v1/exports/999999").await, 404).await;
    problem(get(&app, "/api/v1/exports/999999/download").await, 404).await;

    // An aggregate of both operators is current...
    let res = app
        .admin(Method::POST, &format!("/api/v1/trials/{trial}/aggregates"))
        .json(&json!({}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 202);
    let agg_job = body_json(res).await;
    let done = wait_done(
        &app,
        agg_job["id"].as_i64().unwrap(),
        Duration::from_secs(300),
    )
    .await;
    let agg_url = done["result_url"].as_str().unwrap().to_string();
    let agg = body_json(get(&app, &agg_url).await).await;
    assert_eq!(agg["stale"], false, "{agg}");
    assert_eq!(agg["stale_reasons"], json!([]));
    let list = body_json(get(&app, &format!("/api/v1/trials/{trial}/aggregates")).await).await;
    assert_eq!(list["count"], 1);
    assert_eq!(list["results"][0]["stale"], false);

    // The aggregate exports too: its JSON and tables as served, Figs 7–8 per wing.
    let aid = agg["id"].as_i64().unwrap();
    let agg_export = |body: Option<Value>| {
        let mut req = app.admin(Method::POST, &format!("/api/v1/aggregates/{aid}/exports"));
        if let Some(b) = body {
            req = req.json(&b);
        }
        async move {
            let res = req.send().await.unwrap();
            assert_eq!(res.status(), 202, "submit an aggregate export");
            body_json(res).await
        }
    };
    let ajob = agg_export(None).await;
    assert_eq!(ajob["kind"], "export");
    let ameta = finished_export(&app, &ajob).await;
    assert_eq!(ameta["aggregate_id"], aid);
    assert!(ameta["reconstruction_id"].is_null());
    assert_eq!(ameta["stale"], false);
    let afiles = download(&app, &ameta).await;
    let served = get(&app, &format!("/api/v1/aggregates/{aid}/metrics.csv")).await;
    assert_eq!(text(&afiles, "metrics.csv"), served.text().await.unwrap());
    let served = get(&app, &format!("/api/v1/aggregates/{aid}/markers.csv")).await;
    assert_eq!(text(&afiles, "markers.csv"), served.text().await.unwrap());
    let stored: Value = serde_json::from_slice(&afiles["aggregate.json"]).unwrap();
    assert_eq!(stored["operators"].as_array().unwrap().len(), 2);
    assert!(
        afiles.keys().any(|k| k.ends_with("/fig7.svg")),
        "{:?}",
        afiles.keys()
    );
    assert!(afiles.keys().any(|k| k.ends_with("/fig8.svg")));
    assert!(text(&afiles, "README.txt").contains("Status: current"));
    assert_eq!(
        agg_export(Some(json!({"figures": true}))).await["id"],
        ajob["id"]
    );
    problem(
        app.admin(Method::POST, "/api/v1/aggregates/999999/exports")
            .send()
            .await
            .unwrap(),
        404,
    )
    .await;

    // ...until a member's digitization changes: its reconstruction and the aggregate are
    // stale, in the aggregate and in the trial's list.
    let did = rec["digitization_id"].as_i64().unwrap();
    let res = app
        .admin(Method::PATCH, &format!("/api/v1/digitizations/{did}"))
        .json(&json!({"state": "in_progress"}))
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200, "reopen the digitization");
    let now = body_json(get(&app, &format!("/api/v1/reconstructions/{rid}")).await).await;
    assert_eq!(now["stale"], true);
    let agg = body_json(get(&app, &agg_url).await).await;
    assert_eq!(agg["stale"], true, "{agg}");
    let reasons = agg["stale_reasons"].to_string();
    assert!(
        reasons.contains(&format!("reconstruction {rid} is stale")),
        "{reasons}"
    );
    assert!(
        reasons.contains(&format!("digitization {did}")),
        "{reasons}"
    );
    let list = body_json(get(&app, &format!("/api/v1/trials/{trial}/aggregates")).await).await;
    assert_eq!(list["results"][0]["stale"], true);
    problem(get(&app, "/api/v1/trials/999999/aggregates").await, 404).await;

    // A stale reconstruction still exports (a new archive), and its README says why.
    let stale_job = export(&app, rid, Some(json!({"formats": [], "figures": false}))).await;
    let stale_meta = finished_export(&app, &stale_job).await;
    assert_eq!(stale_meta["stale"], true, "{stale_meta}");
    let stale_files = download(&app, &stale_meta).await;
    let readme = text(&stale_files, "README.txt");
    assert!(readme.contains("Status: STALE"), "{readme}");
    assert!(
        readme.contains(&format!("digitization {did} is at version")),
        "{readme}"
    );
    assert!(!stale_files.keys().any(|k| k.ends_with(".obj")));
    assert!(
        stale_files
            .keys()
            .any(|k| k.ends_with("control-deformable.csv"))
    );
}

/// The accuracy is scored once and kept: `GET …/accuracy` and the export archive serve the
/// same numbers (the first to ask fills the cache, the second reads it), and replacing a mask
/// scores again, against the new mask, while putting the old one back finds the first
/// numbers again.
#[tokio::test]
async fn the_accuracy_is_cached_for_the_endpoint_and_the_export_per_masks() {
    let app = TestApp::spawn().await;
    let trial = import_synth(&app, "accuracy-cache", 24, 1).await;
    let d = digitizations(&app, trial).await[0]["id"].as_i64().unwrap();
    let job = submit(&app, &app.admin_token, d).await;
    let done = wait_done(&app, job["id"].as_i64().unwrap(), Duration::from_secs(600)).await;
    let rid = reconstruction_of(&app, &done).await["id"].as_i64().unwrap();
    let base = format!("/api/v1/reconstructions/{rid}");
    let bytes = |path: String| {
        let app = &app;
        async move {
            let res = get(app, &path).await;
            assert_eq!(res.status(), 200, "{path}");
            res.bytes().await.unwrap().to_vec()
        }
    };
    let small = || Some(json!({"surfaces": "deformable", "formats": [], "figures": false}));

    // Scored by the endpoint (the cache was cold: no export or GET before), read back
    // identically, and the same bytes in the archive.
    let first = bytes(format!("{base}/accuracy")).await;
    let first_csv = bytes(format!("{base}/accuracy.csv")).await;
    assert_eq!(
        bytes(format!("{base}/accuracy")).await,
        first,
        "cached = fresh"
    );
    let files = download(
        &app,
        &finished_export(&app, &export(&app, rid, small()).await).await,
    )
    .await;
    assert_eq!(
        files["accuracy/accuracy.json"], first,
        "the export's accuracy.json"
    );
    assert_eq!(
        files["accuracy/accuracy.csv"], first_csv,
        "the export's accuracy.csv"
    );
    let acc: Value = serde_json::from_slice(&first).unwrap();
    assert_eq!(acc["reconstruction_id"], rid);

    // Replace one view's mask by another frame's mask of the same camera and wing.
    let views = acc["views"].as_array().unwrap();
    let key = |v: &Value| {
        (
            v["wing"].clone(),
            v["camera_id"].clone(),
            v["camera_frame"].clone(),
        )
    };
    let v0 = views
        .iter()
        .find(|v| v["method"] == "deformable" && v["true_positive"].as_u64().unwrap() > 0)
        .expect("a scored view");
    let other = views
        .iter()
        .filter(|v| v["wing"] == v0["wing"] && v["camera_id"] == v0["camera_id"])
        .find(|v| {
            (v["camera_frame"].as_i64().unwrap() - v0["camera_frame"].as_i64().unwrap()).abs() >= 6
        })
        .expect("a mask of the same wing and camera several frames away");
    let mask_url = |v: &Value| {
        format!(
            "/api/v1/cameras/{}/frames/{}/masks/{}",
            v["camera_id"],
            v["camera_frame"],
            v["wing"].as_str().unwrap()
        )
    };
    let original = bytes(mask_url(v0)).await;
    let replacement = bytes(mask_url(other)).await;
    assert_ne!(original, replacement);
    let put_mask = |png: Vec<u8>| {
        let app = &app;
        let url = mask_url(v0);
        async move {
            let res = app
                .admin(Method::PUT, &url)
                .header("content-type", "image/png")
                .body(png)
                .send()
                .await
                .unwrap();
            assert!(res.status().is_success(), "mask replaced: {}", res.status());
        }
    };
    put_mask(replacement).await;
    let changed = bytes(format!("{base}/accuracy")).await;
    let after: Value = serde_json::from_slice(&changed).unwrap();
    let rows = |a: &Value, moved: bool| -> Vec<Value> {
        a["views"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|v| (key(v) == key(v0)) == moved)
            .cloned()
            .collect()
    };
    assert_eq!(
        rows(&after, false),
        rows(&acc, false),
        "the other views keep their scores"
    );
    let (old, new) = (rows(&acc, true), rows(&after, true));
    assert_eq!(old.len(), new.len());
    for (o, n) in old.iter().zip(&new) {
        assert_eq!(o["method"], n["method"]);
        assert_ne!(
            (
                &o["true_positive"],
                &o["false_positive"],
                &o["false_negative"]
            ),
            (
                &n["true_positive"],
                &n["false_positive"],
                &n["false_negative"]
            ),
            "scored against the new mask: {o} then {n}"
        );
    }
    // The export follows the masks too (a new export: its key names them).
    let files = download(
        &app,
        &finished_export(&app, &export(&app, rid, small()).await).await,
    )
    .await;
    assert_eq!(files["accuracy/accuracy.json"], changed);

    // The first masks again: the first numbers.
    put_mask(original).await;
    assert_eq!(bytes(format!("{base}/accuracy")).await, first);
}
