//! `nodus footage`: what a camera recording holds, any one of its frames as a PNG, and storing
//! it as a camera's recording in the data directory (as `PUT /cameras/{id}/recording`).
//!
//! Reads Photron `.cih`/`.cihx` (with the `.mraw` beside it), Phantom `.cine` and multi-page
//! TIFF through [`nodus_footage::open`], frame-exact and without reading the whole file.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use nodus_footage::{Description, Frame, FrameSource, Grey, Samples};

use super::files::write_bytes_all_or_nothing;

/// Inspect camera recordings and export their frames.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Print the recording's description as JSON: format, frames, width, height, bit_depth,
    /// frame_rate_hz, first_frame (the camera's number of the first stored frame), and where
    /// the header has them exposure_s and trigger_time.
    Info {
        /// The recording: FILE.cine, FILE.tif(f), or FILE.cih / FILE.cihx with FILE.mraw beside
        /// it.
        #[arg(value_name = "FILE")]
        file: PathBuf,
    },
    /// Write one frame as a grey PNG: 8-bit for 8-bit recordings, 16-bit with the recorded
    /// values (not rescaled: a 12-bit 4095 stays 4095) for deeper ones.
    Frame {
        /// The recording, as for `info`.
        #[arg(value_name = "FILE")]
        file: PathBuf,
        /// The frame's 0-based position in the file (not the camera's frame number).
        #[arg(long, value_name = "I")]
        index: u64,
        /// The PNG to write.
        #[arg(long, value_name = "OUT.png")]
        out: PathBuf,
    },
    /// Store the recording as a camera's, in the data directory: the same checks and storage
    /// as `PUT /api/v1/cameras/{camera_id}/recording`. Prints the stored description as JSON.
    Import {
        /// The recording, as for `info` (for Photron, the header with its .mraw beside it).
        #[arg(value_name = "FILE")]
        file: PathBuf,
        /// The camera whose recording it is.
        #[arg(long, value_name = "ID")]
        camera: i64,
        #[command(flatten)]
        data: super::admin::DataDir,
        /// The user recorded as the uploader.
        #[arg(long, default_value = "admin")]
        username: String,
    },
}

/// Runs the subcommand.
///
/// # Errors
/// An unreadable, unsupported or corrupt recording (the reader's message names what is
/// wrong), a frame index past the end, or an unwritable output (nothing is left behind).
pub fn run(cmd: Command) -> anyhow::Result<()> {
    match cmd {
        Command::Info { file } => {
            let src = open(&file)?;
            let json = serde_json::to_string_pretty(&description_json(src.description()))?;
            println!("{json}");
            Ok(())
        }
        Command::Frame { file, index, out } => {
            let mut src = open(&file)?;
            let frame = src
                .read_frame(index)
                .with_context(|| file.display().to_string())?;
            let png = encode_png(&frame)?;
            write_bytes_all_or_nothing(&[(out, &png)])
        }
        Command::Import {
            file,
            camera,
            data,
            username,
        } => import(&file, camera, &data, &username),
    }
}

/// `nodus footage import`: stages the file (for Photron, the `.mraw` beside the header) in
/// the blob store's spool, then checks and stores it through `domain::recording`.
fn import(
    file: &Path,
    camera: i64,
    data: &super::admin::DataDir,
    username: &str,
) -> anyhow::Result<()> {
    use crate::domain::recording;
    // It writes blobs: keep `nodus gc` out while it runs.
    let _lock = crate::blobs::DataDirLock::shared(&data.data_dir)?;
    let blobs = crate::blobs::Blobs::open(&data.data_dir)?;
    let name = file
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = file
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let prepared = if ext == "cih" || ext == "cihx" {
        let header = std::fs::read(file).with_context(|| file.display().to_string())?;
        let mraw = ["mraw", "MRAW"]
            .iter()
            .map(|e| file.with_extension(e))
            .find(|p| p.exists())
            .with_context(|| format!("no .mraw beside {}", file.display()))?;
        let mut from = std::fs::File::open(&mraw).with_context(|| mraw.display().to_string())?;
        let staged = recording::stage(&blobs, &mut from)?;
        recording::prepare_photron(header, name, staged)
    } else {
        let mut from = std::fs::File::open(file).with_context(|| file.display().to_string())?;
        let staged = recording::stage(&blobs, &mut from)?;
        recording::prepare(staged, &name, &blobs, u64::MAX)
    }
    .map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?;
    super::runtime()?.block_on(async {
        let db = data.open().await?;
        let user = crate::store::users::by_username(db.read(), username)
            .await?
            .ok_or_else(|| anyhow::anyhow!("no user {username} (see `nodus user create`)"))?;
        let row = recording::store(&db, &blobs, camera, prepared, user.user_id)
            .await
            .map_err(|e| anyhow::anyhow!("camera {camera}: {e}"))?;
        db.close().await;
        let dto = crate::http::dto::RecordingDto::new(row, Vec::new());
        println!("{}", serde_json::to_string_pretty(&dto)?);
        Ok(())
    })
}

fn open(file: &Path) -> anyhow::Result<Box<dyn FrameSource + Send>> {
    nodus_footage::open(file).with_context(|| file.display().to_string())
}

/// The description as the command prints it, fields in this order (the footage crate knows
/// no JSON).
#[derive(serde::Serialize)]
struct InfoJson {
    format: &'static str,
    frames: u64,
    width: u32,
    height: u32,
    bit_depth: u8,
    frame_rate_hz: Option<f64>,
    first_frame: i64,
    exposure_s: Option<f64>,
    /// RFC 3339, UTC, to the nanosecond.
    trigger_time: Option<String>,
    /// `mono`, `bayer-green`, `rgb-green`, `luma` or `converted` (see `nodus_footage::Grey`).
    grey: &'static str,
}

fn description_json(d: &Description) -> InfoJson {
    let trigger_time = d.trigger_time.and_then(|t| {
        let at = time::OffsetDateTime::from_unix_timestamp(t.unix_seconds).ok()?
            + time::Duration::nanoseconds(i64::from(t.nanos));
        at.format(&time::format_description::well_known::Rfc3339)
            .ok()
    });
    InfoJson {
        format: d.format.name(),
        frames: d.frames,
        width: d.width,
        height: d.height,
        bit_depth: d.bit_depth,
        frame_rate_hz: d.frame_rate_hz,
        first_frame: d.first_frame,
        exposure_s: d.exposure_s,
        trigger_time,
        grey: match d.grey {
            Grey::Mono => "mono",
            Grey::BayerGreen => "bayer-green",
            Grey::RgbGreen => "rgb-green",
            Grey::Luma => "luma",
            Grey::Converted => "converted",
        },
    }
}

/// A grey PNG of the frame: 8-bit samples as they are, 16-bit samples big-endian as PNG
/// stores them (PNG 1.2 §2.1), values unchanged.
fn encode_png(frame: &Frame) -> anyhow::Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, frame.width, frame.height);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_compression(png::Compression::Fast);
        match &frame.samples {
            Samples::U8(s) => {
                enc.set_depth(png::BitDepth::Eight);
                let mut w = enc.write_header()?;
                w.write_image_data(s)?;
                w.finish()?;
            }
            Samples::U16(s) => {
                enc.set_depth(png::BitDepth::Sixteen);
                let bytes: Vec<u8> = s.iter().flat_map(|v| v.to_be_bytes()).collect();
                let mut w = enc.write_header()?;
                w.write_image_data(&bytes)?;
                w.finish()?;
            }
        }
    }
    Ok(out)
}
