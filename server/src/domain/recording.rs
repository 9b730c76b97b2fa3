//! A camera's recording as filmed: the original file stored once and its frames decoded when
//! asked, instead of one image per frame (issue 23).
//!
//! - **What is accepted** (recognized by content, not by name): a Phantom `.cine` (it starts
//!   with `CI`), a multi-page TIFF (`II*\0` or `MM\0*`), a zip holding a Photron pair (one
//!   `.cih` or `.cihx` header and its `.mraw`, unpacked as a stream within
//!   [`crate::unzip`]'s bounds), and, in a build with the `video` feature, whatever FFmpeg
//!   opens (AVI, MP4, MOV, …). Everything is read by [`nodus_footage`].
//! - **Checked before anything is stored**: the header against the file's length (a
//!   truncated file is refused with the number of complete frames), the first and the last
//!   frame decoded, and the frame size against the camera's. A camera has a recording or
//!   uploaded frame images, never both, so one camera frame number means one image.
//! - **Stored** as blobs (the file, and for Photron its header), content-addressed like every
//!   other file, so deleting the recording leaves them to `nodus gc`.
//! - **Served** frame by frame: camera frame *n* is the recording's 0-based position *n*, the
//!   numbering of uploaded frame images. Browsers get an 8-bit grey PNG, samples of bit depth
//!   *b* mapped as `round(v · 255 / (2^b − 1))` (a 12-bit 4095 is white, unlike 16-bit image
//!   uploads, which map the 16-bit range); the display adjustments (`imaging::Adjust`) apply
//!   to `v / (2^b − 1)`. Open readers and recent PNGs are kept in bounded caches
//!   ([`OPEN_READERS`], [`PNG_CACHE_BYTES`]); a PNG's ETag names the recording, the frame
//!   and the recipe, so a browser's repeat is answered 304 without decoding.

use std::collections::VecDeque;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;
use std::sync::{Arc, Mutex, OnceLock};

use image::{DynamicImage, ImageBuffer, Luma};
use nodus_footage::{Description, FootageError, Format, Frame, FrameSource, Grey, Samples};
use nodus_recon::sync::{OffsetBasis, RecordingClock, suggested_offset};
use sha2::{Digest, Sha256};

use super::{Error, Result};
use crate::blobs::{Blobs, HashingWriter, hex};
use crate::imaging::{Adjust, encode_png};
use crate::store;
use crate::unzip::{Bounded, Budget, Refused};

/// Recordings whose readers stay open (header parsed, frame index built; for video, the
/// demuxer and decoder): enough for the cameras of two trials being digitized at once.
pub const OPEN_READERS: usize = 8;

/// Bytes of served PNGs kept in memory for repeats and neighbouring requests (a 1-megapixel
/// grey PNG is about 0.3–1 MB).
pub const PNG_CACHE_BYTES: usize = 256 << 20;

/// The largest `.cih`/`.cihx` header accepted (real ones are a few KB).
const MAX_HEADER_BYTES: u64 = 1 << 20;

/// Named in the ETag of served frames; change it when the PNG encoding changes.
const ENCODING_VERSION: &str = "recording-png-1";

/// The field that names the upload in errors.
const FIELD: &str = "body";

/// An upload checked and described, its files waiting in temporary files until stored.
pub struct Prepared {
    pub description: Description,
    /// The recording's bytes (the `.mraw` for Photron), its SHA-256 and size.
    pub data: Staged,
    /// Photron's header bytes, if any.
    pub header: Option<Vec<u8>>,
    /// The name the recording was uploaded as (the zip's `.cih`/`.cihx` for Photron).
    pub file_name: String,
}

/// A file waiting to become a blob.
pub struct Staged {
    pub file: tempfile::NamedTempFile,
    pub sha256: String,
    pub size_bytes: u64,
}

/// What the first bytes of an upload say it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Cine,
    Tiff,
    Zip,
    Other,
}

fn kind_of(head: &[u8]) -> Kind {
    if head.starts_with(b"CI") {
        Kind::Cine
    } else if head.starts_with(b"II*\0") || head.starts_with(b"MM\0*") {
        Kind::Tiff
    } else if head.starts_with(b"PK\x03\x04") {
        Kind::Zip
    } else {
        Kind::Other
    }
}

/// A footage error as a refusal of the upload (422 on `body`), in the reader's words.
fn refused(e: FootageError) -> Error {
    match e {
        FootageError::Io(e) => Error::Internal(e.into()),
        e => Error::invalid(FIELD, e.to_string()),
    }
}

/// Checks an uploaded file and describes it (blocking: it reads headers and decodes two
/// frames). `upload` is the whole upload, `sha256` its hash; `limit` bounds what a zip may
/// unpack to.
///
/// # Errors
/// [`Error::Invalid`] on `body` for anything wrong with the file: not a recording, a corrupt
/// or truncated one (with the complete frames counted), an unsupported encoding, a zip
/// without a Photron pair or unpacking past its bounds.
pub fn prepare(upload: Staged, file_name: &str, blobs: &Blobs, limit: u64) -> Result<Prepared> {
    let mut head = [0u8; 4];
    // Through a handle of its own: the staged file's may stand anywhere.
    let n = upload.file.reopen()?.read(&mut head)?;
    let kind = kind_of(&head[..n]);
    if kind == Kind::Zip {
        return prepare_photron_zip(&upload, blobs, limit);
    }
    let format = match kind {
        Kind::Cine => Format::PhantomCine,
        Kind::Tiff => Format::TiffStack,
        Kind::Zip | Kind::Other => Format::Video,
    };
    let source = open_as(format, upload.file.path(), None).map_err(|e| match e {
        FootageError::UnknownFormat { .. } => Error::invalid(
            FIELD,
            "not a recording this server reads: send a Phantom .cine, a multi-page TIFF, or a \
             zip of a Photron .cih/.cihx with its .mraw (this build reads no video: its \
             `video` feature is off)",
        ),
        e => refused(e),
    })?;
    let description = checked(source)?;
    Ok(Prepared {
        description,
        data: upload,
        header: None,
        file_name: file_name.to_string(),
    })
}

/// Decodes the first and the last frame (a recording whose frames cannot be decoded is
/// refused now, not at the first operator's click) and returns the description.
fn checked(mut source: Box<dyn FrameSource + Send>) -> Result<Description> {
    let d = source.description().clone();
    if d.frames == 0 {
        return Err(Error::invalid(FIELD, "the recording holds no frames"));
    }
    for i in [0, d.frames - 1] {
        source.read_frame(i).map_err(refused)?;
    }
    Ok(d)
}

/// The Photron pair in a zip: the header read into memory, the `.mraw` unpacked as a stream
/// into a temporary file and hashed on the way.
fn prepare_photron_zip(upload: &Staged, blobs: &Blobs, limit: u64) -> Result<Prepared> {
    let mut zip = zip::ZipArchive::new(BufReader::new(upload.file.reopen()?))
        .map_err(|e| Error::invalid(FIELD, format!("not a zip archive: {e}")))?;
    let (mut header_at, mut mraw_at) = (None, None);
    for i in 0..zip.len() {
        let entry = zip
            .by_index_raw(i)
            .map_err(|e| Error::invalid(FIELD, format!("zip entry {i}: {e}")))?;
        let name = entry.name().unwrap_or_default().to_string();
        if entry.is_dir() || name.starts_with("__MACOSX/") || name.contains("/.") {
            continue;
        }
        let lower = name.to_ascii_lowercase();
        let slot = if lower.ends_with(".cih") || lower.ends_with(".cihx") {
            &mut header_at
        } else if lower.ends_with(".mraw") {
            &mut mraw_at
        } else {
            continue;
        };
        if let Some((_, other)) = slot.replace((i, name.clone())) {
            return Err(Error::invalid(
                FIELD,
                format!("the zip holds two Photron files of one kind: {other} and {name}"),
            ));
        }
    }
    let (Some((hi, header_name)), Some((mi, mraw_name))) = (header_at, mraw_at) else {
        return Err(Error::invalid(
            FIELD,
            "a zip recording must hold a Photron .cih or .cihx header and its .mraw",
        ));
    };
    let mut budget = Budget::new(limit);
    let header = {
        let mut entry = zip
            .by_index(hi)
            .map_err(|e| Error::invalid(FIELD, format!("{header_name}: {e}")))?;
        let compressed = entry.compressed_size();
        let mut r = Bounded::new(
            &mut entry,
            &header_name,
            compressed,
            MAX_HEADER_BYTES,
            &mut budget,
        );
        let mut bytes = Vec::new();
        r.read_to_end(&mut bytes)
            .map_err(|e| unpack_error(&header_name, &e))?;
        bytes
    };
    let data = {
        let mut entry = zip
            .by_index(mi)
            .map_err(|e| Error::invalid(FIELD, format!("{mraw_name}: {e}")))?;
        let compressed = entry.compressed_size();
        let mut r = Bounded::new(&mut entry, &mraw_name, compressed, limit, &mut budget);
        stage(blobs, &mut r).map_err(|e| unpack_error(&mraw_name, &e))?
    };
    prepare_photron(header, header_name, data)
}

/// Checks and describes a Photron recording from its header's bytes and its staged `.mraw`
/// (blocking).
///
/// # Errors
/// As [`prepare`].
pub fn prepare_photron(header: Vec<u8>, header_name: String, data: Staged) -> Result<Prepared> {
    let source = open_as(Format::PhotronMraw, data.file.path(), Some(&header)).map_err(refused)?;
    let description = checked(source)?;
    Ok(Prepared {
        description,
        data,
        header: Some(header),
        file_name: header_name,
    })
}

/// Copies `from` into a new temporary file on the blobs' file system, hashing it on the way.
///
/// # Errors
/// The reader's or the disk's.
pub fn stage(blobs: &Blobs, from: &mut impl Read) -> std::io::Result<Staged> {
    let file = blobs.temp_file()?;
    let mut out = HashingWriter::new(std::io::BufWriter::new(file.reopen()?));
    let size_bytes = std::io::copy(from, &mut out)?;
    let (w, sha256) = out.finish();
    w.into_inner().map_err(|e| e.into_error())?.sync_all()?;
    Ok(Staged {
        file,
        sha256,
        size_bytes,
    })
}

fn unpack_error(name: &str, e: &std::io::Error) -> Error {
    match Refused::of(e) {
        Some(r) => Error::invalid(FIELD, r.to_string()),
        None => Error::invalid(FIELD, format!("cannot unpack {name}: {e}")),
    }
}

/// A whole recording as received, waiting to be checked.
pub struct Received {
    pub staged: Staged,
    /// Whether it came in resumable chunks (`recording_upload`) rather than as one body.
    pub from_chunks: bool,
    /// The name it was uploaded as, if given.
    pub file_name: String,
}

/// Checks a whole uploaded recording ([`prepare`], on a blocking thread) and stores it as
/// camera `camera_id`'s ([`store`]). When it came in resumable chunks, a file that fails its
/// checks is not kept for another try: its upload ends with it.
///
/// # Errors
/// As [`prepare`] and [`store`].
pub async fn check_and_store(
    db: &store::Db,
    blobs: &Blobs,
    camera_id: i64,
    received: Received,
    user_id: i64,
    limit: u64,
) -> Result<store::recordings::Recording> {
    let Received {
        staged,
        from_chunks,
        file_name,
    } = received;
    let b = blobs.clone();
    let prepared =
        tokio::task::spawn_blocking(move || prepare(staged, &file_name, &b, limit)).await?;
    match prepared {
        Ok(p) => store(db, blobs, camera_id, p, user_id).await,
        Err(e) => {
            if from_chunks {
                super::recording_upload::end(db, blobs, camera_id).await?;
            }
            Err(e)
        }
    }
}

/// Stores a prepared recording as camera `camera_id`'s: its blobs, then one short
/// transaction that checks the camera has neither a recording nor frame images and that the
/// sizes agree, records it, fills the trial's `frame_count` when it is 0, and ends any
/// resumable upload to the camera. Returns the stored row.
///
/// # Errors
/// [`Error::NotFound`] without the camera; [`Error::Conflict`] if it has a recording or frame
/// images already; [`Error::Invalid`] on `body` if the frame size is not the camera's.
pub async fn store(
    db: &store::Db,
    blobs: &Blobs,
    camera_id: i64,
    prepared: Prepared,
    user_id: i64,
) -> Result<store::recordings::Recording> {
    let Prepared {
        description: d,
        data,
        header,
        file_name,
    } = prepared;
    let row = row_of(
        camera_id,
        &d,
        &data.sha256,
        header.as_deref(),
        &file_name,
        user_id,
    );
    let (b, sha, size) = (blobs.clone(), data.sha256.clone(), data.size_bytes);
    let header_len = header.as_ref().map_or(0, Vec::len) as i64;
    let created = tokio::task::spawn_blocking(move || -> std::io::Result<Vec<String>> {
        let mut created = Vec::new();
        if b.persist(data.file, &sha)? {
            created.push(sha);
        }
        if let Some(h) = &header {
            let hs = hex(&Sha256::digest(h));
            let fresh = !b.contains(&hs);
            b.put(h)?;
            if fresh {
                created.push(hs);
            }
        }
        Ok(created)
    })
    .await??;
    let result = record(db, &row, size, header_len).await;
    if result.is_err() {
        for sha in &created {
            let _ = blobs.remove(sha);
        }
    }
    result.map(|()| row)
}

async fn record(
    db: &store::Db,
    row: &store::recordings::Recording,
    size: u64,
    header_len: i64,
) -> Result<()> {
    let mut tx = db.begin_write().await?;
    let camera = store::cameras::get(&mut *tx, row.camera_id)
        .await?
        .ok_or_else(|| Error::not_found("camera", row.camera_id))?;
    if store::recordings::get(&mut *tx, row.camera_id)
        .await?
        .is_some()
    {
        return Err(Error::Conflict(format!(
            "camera {} has a recording already; DELETE it first",
            camera.name
        )));
    }
    let images = store::images::frame_count(&mut *tx, row.camera_id).await?;
    if images > 0 {
        return Err(Error::Conflict(format!(
            "camera {} has {images} uploaded frame image(s); a camera's frames come from a \
             recording or from images, not both (DELETE the images first)",
            camera.name
        )));
    }
    if (camera.width_px, camera.height_px) != (row.width_px, row.height_px) {
        return Err(Error::invalid(
            FIELD,
            format!(
                "the recording's frames are {}×{} px; camera {}'s are {}×{} px",
                row.width_px, row.height_px, camera.name, camera.width_px, camera.height_px
            ),
        ));
    }
    store::images::insert_blob(
        &mut tx,
        &row.sha256,
        size as i64,
        "application/octet-stream",
    )
    .await?;
    if let Some(h) = &row.header_sha256 {
        store::images::insert_blob(&mut tx, h, header_len, "text/plain").await?;
    }
    store::recordings::insert(&mut tx, row).await?;
    store::trials::fill_frame_count(&mut tx, camera.trial_id, row.frames).await?;
    store::recordings::end_upload(&mut tx, row.camera_id).await?;
    tx.commit().await?;
    Ok(())
}

fn row_of(
    camera_id: i64,
    d: &Description,
    sha256: &str,
    header: Option<&[u8]>,
    file_name: &str,
    user_id: i64,
) -> store::recordings::Recording {
    let name: String = file_name
        .chars()
        .rev()
        .take(255)
        .collect::<Vec<_>>()
        .into_iter()
        .rev()
        .collect();
    store::recordings::Recording {
        camera_id,
        format: d.format.name().to_string(),
        sha256: sha256.to_string(),
        header_sha256: header.map(|h| hex(&Sha256::digest(h))),
        file_name: name,
        frames: d.frames as i64,
        width_px: i64::from(d.width),
        height_px: i64::from(d.height),
        bit_depth: i64::from(d.bit_depth),
        frame_rate_hz: d.frame_rate_hz.filter(|r| r.is_finite() && *r > 0.0),
        first_frame: d.first_frame,
        exposure_s: d.exposure_s.filter(|e| e.is_finite()),
        trigger_unix_s: d.trigger_time.map(|t| t.unix_seconds),
        trigger_nanos: d.trigger_time.map(|t| i64::from(t.nanos)),
        grey: grey_name(d.grey).to_string(),
        created_by: Some(user_id),
        created_at: store::now_ms(),
    }
}

/// The stable name of how a recording's grey samples were obtained.
pub fn grey_name(g: Grey) -> &'static str {
    match g {
        Grey::Mono => "mono",
        Grey::BayerGreen => "bayer-green",
        Grey::RgbGreen => "rgb-green",
        Grey::Luma => "luma",
        Grey::Converted => "converted",
    }
}

/// The frame offsets a trial's recordings suggest, by camera id, relative to the first of
/// `recordings` (pass them in camera-name order), and what they assume: trigger times when
/// every header has one, else a common trigger (`recon::sync::suggested_offset`). Cameras
/// whose frame rate differs from the reference's get none.
pub fn suggested_offsets(
    recordings: &[store::recordings::Recording],
) -> (Vec<(i64, f64)>, Option<OffsetBasis>) {
    let clock = |r: &store::recordings::Recording| {
        Some(RecordingClock {
            first_frame: r.first_frame,
            frame_rate_hz: r.frame_rate_hz?,
            trigger: r.trigger_unix_s.zip(r.trigger_nanos.map(|n| n as u32)),
        })
    };
    let Some(reference) = recordings.first().and_then(clock) else {
        return (Vec::new(), None);
    };
    let all_triggered = recordings.iter().all(|r| r.trigger_unix_s.is_some());
    let mut out = Vec::new();
    for r in recordings {
        let Some(mut c) = clock(r) else { continue };
        let mut reference = reference;
        if !all_triggered {
            (c.trigger, reference.trigger) = (None, None);
        }
        if let Some((o, _)) = suggested_offset(&reference, &c) {
            out.push((r.camera_id, o));
        }
    }
    let basis = if all_triggered {
        OffsetBasis::TriggerTimes
    } else {
        OffsetBasis::CommonTrigger
    };
    (out, Some(basis))
}

/// The stable name of an offset basis.
pub fn basis_name(b: OffsetBasis) -> &'static str {
    match b {
        OffsetBasis::TriggerTimes => "trigger-times",
        OffsetBasis::CommonTrigger => "common-trigger",
    }
}

// ---------------------------------------------------------------------------------------------
// Serving frames

/// The strong ETag of camera frame `index` of `rec` served with `recipe` (empty for none):
/// the same recording bytes, frame and recipe always give the same PNG bytes.
pub fn frame_etag(rec: &store::recordings::Recording, index: i64, recipe: &str) -> String {
    let key = format!("{ENCODING_VERSION};{};{index};{recipe}", rec.sha256);
    format!("\"{}\"", hex(&Sha256::digest(key.as_bytes())))
}

/// Camera frame `index` of `rec` as an 8-bit grey PNG, adjusted if asked (module docs), from
/// the PNG cache or decoded now (blocking).
///
/// # Errors
/// [`Error::NotFound`] past the recording's frames; [`Error::Internal`] if the stored file
/// cannot be read any more.
pub fn frame_png(
    blobs: &Blobs,
    rec: &store::recordings::Recording,
    index: i64,
    adjust: Option<Adjust>,
) -> Result<Arc<Vec<u8>>> {
    if !(0..rec.frames).contains(&index) {
        return Err(Error::NotFound(format!(
            "camera {} has no frame {index}: its recording has frames 0 to {}",
            rec.camera_id,
            rec.frames - 1
        )));
    }
    let recipe = adjust.map(|a| a.recipe()).unwrap_or_default();
    let key = frame_etag(rec, index, &recipe);
    if let Some(png) = png_cache().get(&key) {
        return Ok(png);
    }
    let reader = reader(blobs, rec)?;
    let frame = reader
        .lock()
        .map_err(|_| Error::internal("a recording's reader was poisoned"))?
        .read_frame(index as u64)
        .map_err(|e| {
            Error::Internal(anyhow::anyhow!("camera {}'s recording: {e}", rec.camera_id))
        })?;
    let png = Arc::new(to_png(&frame, adjust));
    png_cache().put(key, png.clone());
    Ok(png)
}

/// A decoded frame as the PNG browsers get (module docs).
fn to_png(frame: &Frame, adjust: Option<Adjust>) -> Vec<u8> {
    let (w, h) = (frame.width, frame.height);
    let max = f64::from((1u32 << frame.bit_depth.clamp(1, 16)) - 1);
    let scaled = |v: u16| f64::from(v.min(max as u16)) / max;
    match adjust {
        None => {
            let data: Vec<u8> = match &frame.samples {
                Samples::U8(s) if frame.bit_depth == 8 => s.clone(),
                Samples::U8(s) => s
                    .iter()
                    .map(|&v| (scaled(u16::from(v)) * 255.0).round() as u8)
                    .collect(),
                Samples::U16(s) => s
                    .iter()
                    .map(|&v| (scaled(v) * 255.0).round() as u8)
                    .collect(),
            };
            let img = ImageBuffer::<Luma<u8>, _>::from_raw(w, h, data).expect("one sample a pixel");
            encode_png(&DynamicImage::ImageLuma8(img))
        }
        Some(a) => {
            // At 16-bit precision, so that an adjustment of dark 12-bit footage keeps its steps.
            let wide = |v: u16| (scaled(v) * 65535.0).round() as u16;
            let data: Vec<u16> = match &frame.samples {
                Samples::U8(s) => s.iter().map(|&v| wide(u16::from(v))).collect(),
                Samples::U16(s) => s.iter().map(|&v| wide(v)).collect(),
            };
            let img =
                ImageBuffer::<Luma<u16>, _>::from_raw(w, h, data).expect("one sample a pixel");
            a.apply(&DynamicImage::ImageLuma16(img))
        }
    }
}

type Reader = Arc<Mutex<Box<dyn FrameSource + Send>>>;

/// The open reader of a stored recording (opened now if it is not among the last
/// [`OPEN_READERS`]).
fn reader(blobs: &Blobs, rec: &store::recordings::Recording) -> Result<Reader> {
    static OPEN: OnceLock<Mutex<VecDeque<(String, Reader)>>> = OnceLock::new();
    let open = OPEN.get_or_init(Default::default);
    {
        let mut list = open
            .lock()
            .map_err(|_| Error::internal("reader cache poisoned"))?;
        if let Some(i) = list.iter().position(|(k, _)| *k == rec.sha256) {
            let entry = list.remove(i).expect("found");
            let r = entry.1.clone();
            list.push_front(entry);
            return Ok(r);
        }
    }
    let source = open_stored(blobs, rec)?;
    let r: Reader = Arc::new(Mutex::new(source));
    let mut list = open
        .lock()
        .map_err(|_| Error::internal("reader cache poisoned"))?;
    list.push_front((rec.sha256.clone(), r.clone()));
    list.truncate(OPEN_READERS);
    Ok(r)
}

/// Opens a stored recording from its blobs.
fn open_stored(
    blobs: &Blobs,
    rec: &store::recordings::Recording,
) -> Result<Box<dyn FrameSource + Send>> {
    let format = [
        Format::PhotronMraw,
        Format::PhantomCine,
        Format::TiffStack,
        Format::Video,
    ]
    .into_iter()
    .find(|f| f.name() == rec.format)
    .ok_or_else(|| Error::internal(format!("unknown recording format {}", rec.format)))?;
    let header = match format {
        Format::PhotronMraw => {
            let h = rec
                .header_sha256
                .as_deref()
                .ok_or_else(|| Error::internal("a Photron recording without its header"))?;
            Some(blobs.get(h)?)
        }
        _ => None,
    };
    open_as(format, &blobs.path(&rec.sha256), header.as_deref()).map_err(|e| {
        Error::Internal(anyhow::anyhow!(
            "camera {}'s stored recording: {e}",
            rec.camera_id
        ))
    })
}

/// Opens the file at `path` as a recording of `format` (Photron's `.mraw` with its header's
/// bytes), the one place an upload and a stored recording are opened alike. A video in a
/// build without the `video` feature is [`FootageError::UnknownFormat`].
fn open_as(
    format: Format,
    path: &Path,
    header: Option<&[u8]>,
) -> nodus_footage::Result<Box<dyn FrameSource + Send>> {
    use nodus_footage::{cine::Cine, photron::Mraw, tiff_stack::TiffStack};
    Ok(match format {
        Format::PhotronMraw => Box::new(Mraw::new(header.unwrap_or_default(), File::open(path)?)?),
        Format::PhantomCine => Box::new(Cine::new(File::open(path)?)?),
        Format::TiffStack => Box::new(TiffStack::new(BufReader::new(File::open(path)?))?),
        Format::Video => open_video(path)?,
    })
}

#[cfg(feature = "video")]
fn open_video(path: &Path) -> nodus_footage::Result<Box<dyn FrameSource + Send>> {
    Ok(Box::new(nodus_footage::video::Video::open(path)?))
}

#[cfg(not(feature = "video"))]
fn open_video(_: &Path) -> nodus_footage::Result<Box<dyn FrameSource + Send>> {
    Err(FootageError::UnknownFormat {
        detail: "this build reads no video (its `video` feature is off)".into(),
    })
}

/// Recently served PNGs, least recently used dropped first past [`PNG_CACHE_BYTES`].
#[derive(Default)]
struct PngCache {
    entries: VecDeque<(String, Arc<Vec<u8>>)>,
    bytes: usize,
}

/// Hand-written rather than a crate: a few hundred entries scanned linearly cost
/// microseconds beside the milliseconds of decoding one frame.
struct Shared {
    cache: Mutex<PngCache>,
    /// Bytes kept at most.
    cap: usize,
}

impl Shared {
    fn get(&self, key: &str) -> Option<Arc<Vec<u8>>> {
        let mut c = self.cache.lock().ok()?;
        let i = c.entries.iter().position(|(k, _)| k == key)?;
        let e = c.entries.remove(i)?;
        let png = e.1.clone();
        c.entries.push_front(e);
        Some(png)
    }

    fn put(&self, key: String, png: Arc<Vec<u8>>) {
        let Ok(mut c) = self.cache.lock() else {
            return;
        };
        if png.len() > self.cap || c.entries.iter().any(|(k, _)| *k == key) {
            return;
        }
        c.bytes += png.len();
        c.entries.push_front((key, png));
        while c.bytes > self.cap {
            let Some((_, old)) = c.entries.pop_back() else {
                break;
            };
            c.bytes -= old.len();
        }
    }
}

fn png_cache() -> &'static Shared {
    static CACHE: OnceLock<Shared> = OnceLock::new();
    CACHE.get_or_init(|| Shared {
        cache: Mutex::default(),
        cap: PNG_CACHE_BYTES,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_are_told_by_their_first_bytes() {
        assert_eq!(kind_of(b"CI\x2c\0"), Kind::Cine);
        assert_eq!(kind_of(b"II*\0"), Kind::Tiff);
        assert_eq!(kind_of(b"MM\0*"), Kind::Tiff);
        assert_eq!(kind_of(b"PK\x03\x04"), Kind::Zip);
        assert_eq!(kind_of(b"RIFF"), Kind::Other);
        assert_eq!(kind_of(b""), Kind::Other);
    }

    #[test]
    fn deep_samples_map_their_own_range_onto_eight_bits() {
        let frame = Frame {
            width: 3,
            height: 1,
            bit_depth: 12,
            samples: Samples::U16(vec![0, 2048, 4095]),
        };
        let png = to_png(&frame, None);
        let img = image::load_from_memory(&png).unwrap().into_luma8();
        // 2048 · 255 / 4095 = 127.55 → 128.
        assert_eq!(img.as_raw(), &[0, 128, 255]);
    }

    #[test]
    fn the_png_cache_drops_the_least_recent_past_its_bound() {
        let c = Shared {
            cache: Mutex::default(),
            cap: 1000,
        };
        let big = Arc::new(vec![0u8; 500]);
        c.put("a".into(), big.clone());
        c.put("b".into(), big.clone());
        assert!(c.get("a").is_some());
        c.put("c".into(), big);
        assert!(c.get("b").is_none(), "b was the least recently used");
        assert!(c.get("a").is_some() && c.get("c").is_some());
    }
}
