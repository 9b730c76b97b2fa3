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
    for sub in ["serve", "migrate", "user", "token", "openapi", "gc"] {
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

/// `nodus synth` then `nodus reconstruct` on its output: every table is written with
/// the metrics header of docs/method.md and one row per wing, fitted frame, direction and cut (18
/// cuts); a template naming a marker the point file lacks fails with the marker's name and writes
/// nothing.
#[test]
fn reconstruct_runs_the_pipeline_on_a_synthetic_trial() {
    let dir = tempfile::tempdir().unwrap();
    let (bundle, out) = (dir.path().join("b"), dir.path().join("r"));
    let run = |args: &[&std::ffi::OsStr]| Command::new(nodus_bin()).args(args).output().unwrap();
    let synth = run(&[
        "synth".as_ref(),
        "--seed".as_ref(),
        "5".as_ref(),
        "--frames".as_ref(),
        "6".as_ref(),
        "--operators".as_ref(),
        "1".as_ref(),
        "--out".as_ref(),
        bundle.as_os_str(),
    ]);
    assert!(
        synth.status.success(),
        "{}",
        String::from_utf8_lossy(&synth.stderr)
    );
    let coefs = bundle.join("calibration/dlt_coefficients.csv");
    let xypts = bundle.join("digitizations/op1_xypts.csv");
    let wings = [
        "forewing-left",
        "forewing-right",
        "hindwing-left",
        "hindwing-right",
    ];
    let templates: Vec<std::path::PathBuf> = wings
        .iter()
        .map(|w| bundle.join(format!("templates/{w}.json")))
        .collect();
    let reconstruct = |templates: &[std::path::PathBuf], out: &std::path::Path| {
        let zip = out.with_extension("zip");
        let mut args: Vec<&std::ffi::OsStr> = vec![
            "--zip".as_ref(),
            zip.as_os_str(),
            "--coefs".as_ref(),
            coefs.as_os_str(),
            "--xypts".as_ref(),
            xypts.as_os_str(),
            "--obj-frame".as_ref(),
            "2".as_ref(),
            "--out".as_ref(),
            out.as_os_str(),
        ];
        for t in templates {
            args.push("--template".as_ref());
            args.push(t.as_os_str());
        }
        args.insert(0, "reconstruct".as_ref());
        run(&args)
    };
    let r = reconstruct(&templates, &out);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let metrics = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
    let mut lines = metrics.lines();
    assert_eq!(
        lines.next().unwrap(),
        "wing,frame,direction,cut,twist_deg,camber_ratio,camber_position,length_mm,camber_mm,\
         twist_sd_deg,camber_ratio_sd,camber_position_sd,identifiable,twist_identifiable,\
         camber_identifiable"
    );
    // Every measured cut has its posterior s.d. and flags (issue 18 items 3–4).
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let cuts: Vec<&Vec<&str>> = rows.iter().filter(|r| !r[4].is_empty()).collect();
    assert!(!cuts.is_empty());
    let with_sd = cuts.iter().filter(|r| !r[9].is_empty()).count();
    assert!(
        with_sd * 10 >= cuts.len() * 9,
        "{with_sd} of {} cuts have an s.d.",
        cuts.len()
    );
    for r in cuts.iter().filter(|r| !r[9].is_empty()) {
        let sd: f64 = r[9].parse().expect("twist_sd_deg");
        assert!(sd.is_finite() && sd >= 0.0, "{r:?}");
        assert!(["true", "false"].contains(&r[12]), "{r:?}");
    }
    let rec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("reconstruction.json")).unwrap())
            .unwrap();
    assert_eq!(rec["schema"], "nodus-reconstruction/1");
    let measured: usize = rec["wings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| {
            w["frames"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|f| !f["metrics"].is_null())
                .count()
        })
        .sum();
    assert!(measured >= 20, "{measured} of 24 wing-frames measured");
    assert_eq!(rows.len(), measured * 18);
    // Every wing is measured in some frames (frames whose visible markers fix the placement
    // poorly are refused by the fit, so not necessarily the first).
    for w in wings {
        assert!(
            metrics
                .lines()
                .any(|l| l.starts_with(&format!("{w},")) && l.contains(",chordwise,10,")),
            "{w} has a 10 % chord-wise cut"
        );
    }
    let stroke = std::fs::read_to_string(out.join("stroke.csv")).unwrap();
    assert!(stroke.starts_with("wing,frame,wingbeat,t_over_T,half_stroke,flap_deg"));
    let planes = std::fs::read_to_string(out.join("planes.csv")).unwrap();
    assert_eq!(planes.lines().count(), measured + 1);
    assert!(
        std::fs::metadata(out.join("meshes/reconstruction.glb"))
            .unwrap()
            .len()
            > 1000
    );
    let obj = std::fs::read_to_string(out.join("meshes/frame000002.obj")).unwrap();
    assert!(obj.contains("forewing-left"));
    // --zip: the server's export archive, with the same tables and JSON as the directory.
    let mut zip =
        zip::ZipArchive::new(std::fs::File::open(out.with_extension("zip")).unwrap()).unwrap();
    let mut entry = |name: &str| {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut zip.by_name(name).unwrap(), &mut s).unwrap();
        s
    };
    assert_eq!(entry("metrics.csv"), metrics);
    assert_eq!(
        entry("reconstruction.json"),
        std::fs::read_to_string(out.join("reconstruction.json")).unwrap()
    );
    let readme = entry("README.txt");
    assert!(readme.contains("clicks (xypts): "));
    assert!(readme.contains("fit: Huber k = "));
    for w in wings {
        assert!(
            readme.contains(&format!("{w}: thin-plate λ = ")) && readme.contains(" by C_p over "),
            "{readme}"
        );
    }
    assert!(entry("markers.csv").starts_with("point,frame,x_mm"));
    let names: Vec<String> = zip.file_names().map(|n| n.unwrap().to_string()).collect();
    // The default archive: control points and glTF of every surface kind, no per-frame meshes.
    assert!(
        !names
            .iter()
            .any(|n| n.ends_with(".ply") || n.ends_with(".obj")),
        "no per-frame meshes by default: {names:?}"
    );
    for kind in ["deformable", "paper", "best-fit"] {
        for w in wings {
            assert!(
                names.contains(&format!("wings/{w}/control-{kind}.csv")),
                "{w} has {kind} control points"
            );
        }
        assert!(names.contains(&format!("wings-{kind}.glb")), "{kind} glTF");
    }

    // The fit's starting λ follows op1's own marker noise (0.7 px clicks, 0.3 px bias, gross
    // errors): σ̂ near 0.7 px, λ = 0.1·(σ̂/σ_ref)² with σ_ref = 0.7 px · 0.1778 mm/px; each wing's
    // own λ is then chosen by REML from its frames, and recorded with its curve.
    let fitted = &rec["fitted"];
    let click = fitted["noise"]["click_px"].as_f64().unwrap();
    let marker = fitted["noise"]["marker_mm"].as_f64().unwrap();
    let lambda = fitted["lambda"].as_f64().unwrap();
    assert!((0.5..1.2).contains(&click), "σ̂ {click} px");
    let expected = 0.1 * (marker / (0.7 * 0.1778)).powi(2);
    assert!(
        (lambda - expected).abs() < 1e-12,
        "λ {lambda} vs {expected}"
    );
    // Huber's k: the configured 0.25 mm raised to 2.795 σ̂ where that is larger.
    let k = fitted["huber_k_mm"].as_f64().unwrap();
    let expected_k = (2.795_483 * marker).max(0.25);
    assert!((k - expected_k).abs() < 1e-12, "k {k} vs {expected_k}");
    assert!(readme.contains(&format!("Huber k = {k:.3} mm (noise-scaled)")));
    for w in rec["wings"].as_array().unwrap() {
        let s = &w["smoothing"];
        assert_eq!(s["criterion"], "cp", "{}", w["name"]);
        let chosen = s["lambda"].as_f64().unwrap();
        assert_eq!(w["lambda"].as_f64().unwrap(), chosen);
        // The chosen λ minimizes the recorded C_p curve (to the grid's resolution).
        let curve = s["curve"].as_array().unwrap();
        let best = curve
            .iter()
            .min_by(|a, b| {
                a["cp"]
                    .as_f64()
                    .unwrap()
                    .total_cmp(&b["cp"].as_f64().unwrap())
            })
            .unwrap();
        let ratio = chosen / best["lambda"].as_f64().unwrap();
        assert!(
            (0.5..2.0).contains(&ratio),
            "λ {chosen} vs grid best {best}"
        );
        assert!(s["loo_rms_mm"].as_f64().unwrap() > 0.0);
    }
    // The truth's exact projections: no noise, λ at its floor 1e-3 and k at the configured
    // 0.25 mm; the `fixed` rules keep the configured values whatever the noise.
    let truth = bundle.join("truth/markers/xypts.csv");
    for (extra, want, want_k) in [
        (vec![], 1e-3, 0.25),
        (
            vec![
                "--lambda-rule",
                "fixed",
                "--lambda",
                "0.05",
                "--huber-rule",
                "fixed",
                "--huber-k",
                "0.4",
            ],
            0.05,
            0.4,
        ),
    ] {
        let out3 = dir.path().join(format!("r3-{}", extra.len()));
        let mut args: Vec<&std::ffi::OsStr> = vec![
            "reconstruct".as_ref(),
            "--coefs".as_ref(),
            coefs.as_os_str(),
            "--xypts".as_ref(),
            truth.as_os_str(),
            "--template".as_ref(),
            templates[0].as_os_str(),
            "--out".as_ref(),
            out3.as_os_str(),
        ];
        args.extend(extra.iter().map(std::ffi::OsStr::new));
        let r = run(&args);
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let rec: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out3.join("reconstruction.json")).unwrap(),
        )
        .unwrap();
        assert!(rec["fitted"]["noise"]["click_px"].as_f64().unwrap() < 1e-3);
        assert_eq!(rec["fitted"]["lambda"].as_f64().unwrap(), want, "{extra:?}");
        assert_eq!(
            rec["fitted"]["huber_k_mm"].as_f64().unwrap(),
            want_k,
            "{extra:?}"
        );
        let (rule, huber_rule) = if extra.is_empty() {
            ("cp", "noise-scaled")
        } else {
            ("fixed", "fixed")
        };
        assert_eq!(rec["options"]["fit"]["lambda_rule"], rule);
        assert_eq!(rec["options"]["fit"]["huber_rule"], huber_rule);
    }

    // A template whose marker is not in the point file: a clear error, no output.
    let mut t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&templates[0]).unwrap()).unwrap();
    t["markers"][2]["name"] = "nowhere".into();
    if t["root_marker"] == "nowhere" || t["tip_marker"] == "nowhere" {
        unreachable!("marker 2 is neither root nor tip");
    }
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, t.to_string()).unwrap();
    let out2 = dir.path().join("r2");
    let r = reconstruct(&[bad], &out2);
    assert!(!r.status.success());
    assert!(!out2.with_extension("zip").exists(), "no archive on error");
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("\"nowhere\"") && err.contains("no point column"),
        "{err}"
    );
    assert!(!out2.join("metrics.csv").exists());
}
