//! Importing a synthetic trial bundle (`nodus-synth-bundle/2`, written by `nodus synth`, laid
//! out as `nodus_recon::synth::bundle` documents) into the database: study, trial, cameras, a
//! calibration computed from the bundle's rig, wing templates, markers, frames, expert masks,
//! and one digitization per simulated operator.
//!
//! The same importer reads a bundle from a directory (`nodus import-bundle DIR`), from a zip
//! archive (`POST /api/v1/bundles`) or straight from memory (the demo trial seeded on first
//! start), through [`Source`].
//!
//! Work happens in two phases: [`prepare`] does everything slow and fallible (parsing, the
//! calibration, PNG checks, writing image blobs) without touching the database; [`store`] then
//! writes every row in one `BEGIN IMMEDIATE` transaction, so a failed import leaves no rows.
//! Blobs written by a failed import stay on disk unreferenced (content-addressed, so a retry
//! reuses them).

use std::io::{Cursor, Read};
use std::path::{Component, Path, PathBuf};
use std::sync::Mutex;

use anyhow::{Context, bail};
use nodus_recon as recon;
use serde_json::Value;

use crate::blobs::Blobs;
use crate::report::CalibrationReportDto;
use crate::store::{self, Db};
use crate::unzip::{Bounded, Budget};

/// The bundle schema this importer reads.
pub const SCHEMA: &str = "nodus-synth-bundle/2";

/// Where a bundle's files come from.
pub trait Source: Send + Sync {
    /// A text file (CSV or JSON).
    fn text(&self, path: &str) -> anyhow::Result<String>;
    /// A PNG image, encoded.
    fn png(&self, path: &str) -> anyhow::Result<Vec<u8>>;
}

/// A bundle directory on disk.
pub struct DirSource(pub PathBuf);

impl DirSource {
    fn resolve(&self, path: &str) -> anyhow::Result<PathBuf> {
        let rel = Path::new(path);
        if !rel.components().all(|c| matches!(c, Component::Normal(_))) {
            bail!("bundle path {path:?} leaves the bundle");
        }
        Ok(self.0.join(rel))
    }
}

impl Source for DirSource {
    fn text(&self, path: &str) -> anyhow::Result<String> {
        let p = self.resolve(path)?;
        std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))
    }
    fn png(&self, path: &str) -> anyhow::Result<Vec<u8>> {
        let p = self.resolve(path)?;
        std::fs::read(&p).with_context(|| format!("reading {}", p.display()))
    }
}

/// A zip archive of a bundle (the bundle directory's contents, optionally inside one
/// top-level folder).
pub struct ZipSource {
    archive: Mutex<zip::ZipArchive<Cursor<Vec<u8>>>>,
    prefix: String,
    /// What the archive may still inflate to, across every file read (crate::unzip).
    budget: Mutex<Budget>,
}

/// Largest file of a bundle (bytes): its largest files are 1024² px PNG frames and masks
/// (a few MB) and digitization CSVs of a few thousand frames; 64 MiB leaves room for ten times
/// that and stops a zip bomb long before it costs memory.
pub const MAX_BUNDLE_FILE_BYTES: u64 = 64 << 20;

/// Most a bundle archive may inflate to in all (bytes), over every file it is read for.
pub const MAX_BUNDLE_INFLATED_BYTES: u64 = 4 << 30;

impl ZipSource {
    /// Opens an archive and finds its `manifest.json`.
    pub fn new(bytes: Vec<u8>) -> anyhow::Result<Self> {
        let archive = zip::ZipArchive::new(Cursor::new(bytes)).context("not a zip archive")?;
        let manifest = archive
            .file_names()
            .filter_map(|n| n.ok().map(|n| n.into_owned()))
            .filter(|n| n == "manifest.json" || n.ends_with("/manifest.json"))
            .min_by_key(|n| n.len())
            .context("the archive has no manifest.json")?;
        let prefix = manifest.trim_end_matches("manifest.json").to_string();
        Ok(Self {
            archive: Mutex::new(archive),
            prefix,
            budget: Mutex::new(Budget::new(MAX_BUNDLE_INFLATED_BYTES)),
        })
    }

    fn read(&self, path: &str) -> anyhow::Result<Vec<u8>> {
        let mut archive = self.archive.lock().expect("zip lock");
        let name = format!("{}{path}", self.prefix);
        let mut f = archive
            .by_name(&name)
            .with_context(|| format!("the archive has no {path}"))?;
        // The declared size is the sender's word: capacity is capped, the output bounded.
        let mut out = Vec::with_capacity(f.size().min(MAX_BUNDLE_FILE_BYTES) as usize);
        let compressed = f.compressed_size();
        let mut budget = self.budget.lock().expect("budget lock");
        Bounded::new(&mut f, path, compressed, MAX_BUNDLE_FILE_BYTES, &mut budget)
            .read_to_end(&mut out)
            .with_context(|| format!("unpacking {path}"))?;
        Ok(out)
    }
}

impl Source for ZipSource {
    fn text(&self, path: &str) -> anyhow::Result<String> {
        String::from_utf8(self.read(path)?).with_context(|| format!("{path} is not UTF-8"))
    }
    fn png(&self, path: &str) -> anyhow::Result<Vec<u8>> {
        self.read(path)
    }
}

/// A bundle generated in memory (images rendered and encoded on request).
pub struct MemorySource(pub recon::synth::Bundle);

impl Source for MemorySource {
    fn text(&self, path: &str) -> anyhow::Result<String> {
        self.0
            .text(path)
            .map(str::to_string)
            .with_context(|| format!("the bundle has no text file {path}"))
    }
    fn png(&self, path: &str) -> anyhow::Result<Vec<u8>> {
        let file = self
            .0
            .files
            .get(path)
            .with_context(|| format!("the bundle has no file {path}"))?;
        let img = self
            .0
            .image(file)
            .with_context(|| format!("{path} is not an image"))?;
        crate::domain::png::encode_grey(&img)
    }
}

/// Names for what an import creates.
#[derive(Debug, Clone)]
pub struct Naming {
    /// The study to put the trial in (created if missing).
    pub study: String,
    /// The trial's name (must be new in the study).
    pub trial: Option<String>,
}

/// One stored image and where it belongs.
struct Image {
    camera: usize,
    frame: i64,
    wing: Option<String>,
    sha256: String,
    size: i64,
    width: i64,
    height: i64,
}

/// Everything an import writes, computed before the database is touched.
pub struct Prepared {
    trial_name: String,
    frame_rate_hz: f64,
    frame_count: i64,
    image_origin: String,
    first_pixel: i64,
    up_axis: String,
    cameras: Vec<(String, i64, i64)>,
    calibration: recon::calibrate::Calibration,
    templates: Vec<(String, String, Vec<String>)>,
    operators: Vec<(String, recon::formats::points::XyPoints)>,
    images: Vec<Image>,
}

fn field<'a>(v: &'a Value, key: &str) -> anyhow::Result<&'a Value> {
    v.get(key)
        .with_context(|| format!("manifest.json: missing field {key:?}"))
}

fn str_field<'a>(v: &'a Value, key: &str) -> anyhow::Result<&'a str> {
    field(v, key)?
        .as_str()
        .with_context(|| format!("manifest.json: {key:?} is not a string"))
}

/// Parses `frames/<cam>/frame<NNNNNN>.png` or `masks/<wing>/<cam>/frame<NNNNNN>.png` into
/// (wing, camera name, 0-based frame).
fn image_path(path: &str) -> Option<(Option<&str>, &str, i64)> {
    let parts: Vec<&str> = path.split('/').collect();
    let (wing, cam, file) = match parts.as_slice() {
        ["frames", cam, file] => (None, *cam, *file),
        ["masks", wing, cam, file] => (Some(*wing), *cam, *file),
        _ => return None,
    };
    let n: i64 = file
        .strip_prefix("frame")?
        .strip_suffix(".png")?
        .parse()
        .ok()?;
    Some((wing, cam, n - 1))
}

/// The size of a PNG, checking that it is one.
fn png_size(bytes: &[u8]) -> anyhow::Result<(u32, u32)> {
    let decoder = png::Decoder::new(Cursor::new(bytes));
    let reader = decoder.read_info().context("not a PNG image")?;
    let info = reader.info();
    Ok((info.width, info.height))
}

/// Phase 1: reads and checks the bundle, calibrates the cameras from its rig, and writes the
/// images to the blob store. Blocking (file I/O and computation): call it off the async
/// runtime.
pub fn prepare(src: &dyn Source, blobs: &Blobs, naming: &Naming) -> anyhow::Result<Prepared> {
    let manifest: Value =
        serde_json::from_str(&src.text("manifest.json")?).context("manifest.json is not JSON")?;
    let schema = str_field(&manifest, "schema")?;
    if schema != SCHEMA {
        bail!("manifest.json: schema {schema:?}; this Nodus imports {SCHEMA:?}");
    }
    let conv = field(&manifest, "image_convention")?;
    let image_origin = str_field(conv, "origin")?.to_string();
    let first_pixel = field(conv, "first_pixel_centre")?
        .as_i64()
        .context("manifest.json: first_pixel_centre is not an integer")?;
    let up_axis = str_field(field(&manifest, "world")?, "up")?.to_string();
    let frame_rate_hz = field(&manifest, "frame_rate_hz")?
        .as_f64()
        .context("manifest.json: frame_rate_hz is not a number")?;
    let frame_count = field(&manifest, "frame_count")?
        .as_i64()
        .context("manifest.json: frame_count is not an integer")?;
    let seed = manifest
        .pointer("/options/seed")
        .and_then(Value::as_u64)
        .unwrap_or(0);
    let trial_name = naming
        .trial
        .clone()
        .unwrap_or_else(|| format!("synthetic seed {seed}, {frame_count} frames"));

    let mut cameras = Vec::new();
    for c in field(&manifest, "cameras")?
        .as_array()
        .context("manifest.json: cameras is not a list")?
    {
        let size = |k: &str| -> anyhow::Result<i64> {
            field(c, k)?
                .as_i64()
                .with_context(|| format!("manifest.json: camera {k} is not an integer"))
        };
        cameras.push((
            str_field(c, "name")?.to_string(),
            size("width")?,
            size("height")?,
        ));
    }

    let rig = recon::formats::rig::parse_rig(&src.text("calibration/rig_points.csv")?)
        .context("calibration/rig_points.csv")?;
    let clicks =
        recon::formats::rig::parse_calibration_points(&src.text("calibration/rig_xypts.csv")?)
            .context("calibration/rig_xypts.csv")?;
    if clicks.len() != cameras.len() {
        bail!(
            "calibration/rig_xypts.csv has {} cameras, the manifest {}",
            clicks.len(),
            cameras.len()
        );
    }
    let calibration =
        recon::calibrate::calibrate(&rig, &clicks, recon::calibrate::Solver::Normalized)
            .context("calibrating the bundle's rig")?;

    let mut templates = Vec::new();
    for w in field(&manifest, "wings")?
        .as_array()
        .context("manifest.json: wings is not a list")?
    {
        let name = str_field(w, "name")?.to_string();
        let json = src.text(str_field(w, "template")?)?;
        let t: recon::template::Template =
            serde_json::from_str(&json).with_context(|| format!("template of {name}"))?;
        t.validate()
            .with_context(|| format!("template of {name}"))?;
        let markers = t.markers.iter().map(|m| m.name.clone()).collect();
        templates.push((name, json, markers));
    }

    let mut operators = Vec::new();
    for o in field(&manifest, "operators")?
        .as_array()
        .context("manifest.json: operators is not a list")?
    {
        let name = str_field(o, "name")?.to_string();
        let file = str_field(o, "file")?;
        let (points, _) = recon::formats::points::parse_xypts(&src.text(file)?)
            .with_context(|| file.to_string())?;
        if points.n_cameras != cameras.len() {
            bail!(
                "{file} has {} cameras, the manifest {}",
                points.n_cameras,
                cameras.len()
            );
        }
        operators.push((name, points));
    }

    let mut images = Vec::new();
    for f in field(&manifest, "files")?
        .as_array()
        .context("manifest.json: files is not a list")?
    {
        let kind = str_field(f, "kind")?;
        if kind != "frame" && kind != "mask" {
            continue;
        }
        let path = str_field(f, "path")?;
        let (wing, cam, frame) =
            image_path(path).with_context(|| format!("unexpected image path {path}"))?;
        let camera = cameras
            .iter()
            .position(|c| c.0 == cam)
            .with_context(|| format!("{path}: no camera {cam}"))?;
        let bytes = src.png(path)?;
        let (w, h) = png_size(&bytes).with_context(|| path.to_string())?;
        if (i64::from(w), i64::from(h)) != (cameras[camera].1, cameras[camera].2) {
            bail!(
                "{path} is {w}×{h}, camera {cam} is {}×{}",
                cameras[camera].1,
                cameras[camera].2
            );
        }
        let sha256 = blobs.put(&bytes)?;
        images.push(Image {
            camera,
            frame,
            wing: wing.map(str::to_string),
            sha256,
            size: bytes.len() as i64,
            width: i64::from(w),
            height: i64::from(h),
        });
    }

    Ok(Prepared {
        trial_name,
        frame_rate_hz,
        frame_count,
        image_origin,
        first_pixel,
        up_axis,
        cameras,
        calibration,
        templates,
        operators,
        images,
    })
}

/// What an import made.
#[derive(Debug, Clone, Copy)]
pub struct Imported {
    pub study_id: i64,
    pub trial_id: i64,
    pub calibration_id: i64,
    pub digitizations: usize,
    pub frames: usize,
    pub masks: usize,
}

/// Phase 2: writes the prepared bundle in one transaction. Operators are users named as in
/// the bundle (`op1` …), created with the operator role if they do not exist.
pub async fn store(
    db: &Db,
    p: &Prepared,
    naming: &Naming,
    created_by: i64,
) -> anyhow::Result<Imported> {
    let mut tx = db.begin_write().await?;
    let study_id = match store::studies::by_name(&mut *tx, &naming.study).await? {
        Some(id) => id,
        None => store::studies::insert(&mut tx, &naming.study, "", created_by).await?,
    };
    let trial_id = store::trials::insert(
        &mut tx,
        &store::trials::Trial {
            trial_id: 0,
            study_id,
            name: p.trial_name.clone(),
            species: "Erythemis simplicicollis (synthetic)".into(),
            frame_rate_hz: p.frame_rate_hz,
            frame_count: p.frame_count,
            image_origin: p.image_origin.clone(),
            first_pixel: p.first_pixel,
            up_axis: p.up_axis.clone(),
            notes: "Generated by nodus synth; the bundle's truth/ holds the ground truth.".into(),
            created_by: Some(created_by),
            version: 1,
            created_at: 0,
            updated_at: 0,
        },
    )
    .await
    .with_context(|| {
        format!(
            "creating trial {:?} in study {:?}",
            p.trial_name, naming.study
        )
    })?;
    let mut camera_ids = Vec::new();
    for (name, w, h) in &p.cameras {
        camera_ids.push(store::cameras::insert(&mut tx, trial_id, name, *w, *h).await?);
    }
    let report = CalibrationReportDto::new(&p.calibration.report, &camera_ids);
    let rows = camera_ids
        .iter()
        .zip(&p.calibration.cameras)
        .map(|(id, d)| {
            Ok(store::calibrations::CalibrationCamera {
                camera_id: *id,
                dlt_json: serde_json::to_string(&d.l)?,
                profile_json: None,
            })
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let calibration_id = store::calibrations::insert(
        &mut tx,
        &store::calibrations::NewCalibration {
            trial_id,
            name: "rig (normalized DLT)",
            source: "rig",
            solver: Some(report.solver.as_str()),
            report_json: Some(&serde_json::to_string(&report)?),
            created_by,
        },
        &rows,
    )
    .await?;
    for (name, json, markers) in &p.templates {
        store::templates::insert(&mut tx, trial_id, name, json).await?;
        for m in markers {
            store::markers::ensure(&mut tx, trial_id, m).await?;
        }
    }
    for (username, points) in &p.operators {
        let user_id = match store::users::by_username(&mut *tx, username).await? {
            Some(u) => u.user_id,
            None => {
                store::users::insert(
                    &mut tx,
                    &store::users::NewUser {
                        username,
                        display_name: &format!("synthetic operator {username}"),
                        role: "operator",
                        password_hash: None,
                    },
                )
                .await?
            }
        };
        let d = store::digitizations::insert(
            &mut tx,
            trial_id,
            user_id,
            store::digitizations::DigitizationState::Completed,
            "import",
        )
        .await?;
        // The bundle's clicks are in its convention, which the trial was given.
        store::digitizations::insert_xypoints(
            &mut tx,
            trial_id,
            d,
            points,
            &camera_ids,
            |_, uv| uv,
        )
        .await?;
    }
    let (mut frames, mut masks) = (0, 0);
    for img in &p.images {
        store::images::insert_blob(&mut tx, &img.sha256, img.size, "image/png").await?;
        let camera_id = camera_ids[img.camera];
        match &img.wing {
            None => {
                store::images::upsert_frame(
                    &mut tx,
                    camera_id,
                    img.frame,
                    &img.sha256,
                    img.width,
                    img.height,
                )
                .await?;
                frames += 1;
            }
            Some(wing) => {
                store::images::upsert_mask(
                    &mut tx,
                    camera_id,
                    wing,
                    img.frame,
                    &img.sha256,
                    Some(created_by),
                )
                .await?;
                masks += 1;
            }
        }
    }
    tx.commit().await?;
    Ok(Imported {
        study_id,
        trial_id,
        calibration_id,
        digitizations: p.operators.len(),
        frames,
        masks,
    })
}
