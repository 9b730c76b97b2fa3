//! Resumable uploads of a camera's recording (issue 23): a multi-GB file sent in chunks, each
//! with `Content-Range: bytes {first}-{last}/{total}`, in order from byte 0.
//!
//! The bytes received so far are the file [`Blobs::upload_part`] (under `<data dir>/uploads/`,
//! which a restart keeps; its length is what was received); the row in `recording_upload`
//! keeps the total. A chunk must start where the upload stands (else a conflict naming that
//! byte); a chunk that breaks off keeps what arrived. One chunk per camera is received at a
//! time ([`Writing`]). When the last byte is in, the file is moved out of the staging name,
//! hashed once and handed on as a [`Staged`] file to `recording::prepare`.

use std::collections::HashSet;
use std::sync::{Mutex, OnceLock};

use futures_util::{Stream, StreamExt};
use tokio::io::AsyncWriteExt;

use super::recording::Staged;
use super::{Error, Result};
use crate::blobs::{Blobs, HashingWriter};
use crate::store;

/// A chunk's place in the whole: bytes `first..=last` of `total`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChunkRange {
    pub first: u64,
    pub last: u64,
    pub total: u64,
}

impl ChunkRange {
    /// Parses `bytes {first}-{last}/{total}` (a `Content-Range` header's value).
    ///
    /// # Errors
    /// [`Error::Invalid`] on `Content-Range` for another form or first > last ≥ total.
    pub fn parse(text: &str) -> Result<ChunkRange> {
        let bad = || {
            Error::invalid(
                "Content-Range",
                "must be `bytes {first}-{last}/{total}` with first ≤ last < total",
            )
        };
        let rest = text.trim().strip_prefix("bytes ").ok_or_else(bad)?;
        let (span, total) = rest.split_once('/').ok_or_else(bad)?;
        let (first, last) = span.split_once('-').ok_or_else(bad)?;
        let parse = |s: &str| s.trim().parse::<u64>().map_err(|_| bad());
        let r = ChunkRange {
            first: parse(first)?,
            last: parse(last)?,
            total: parse(total)?,
        };
        if r.first > r.last || r.last >= r.total {
            return Err(bad());
        }
        Ok(r)
    }

    /// Bytes in this chunk.
    fn len(&self) -> u64 {
        self.last - self.first + 1
    }
}

/// The claim of one request on a camera's recording upload, released when dropped.
pub struct Writing(i64);

impl Writing {
    /// Claims camera `camera_id`'s upload.
    ///
    /// # Errors
    /// [`Error::Conflict`] while another request holds it.
    pub fn claim(camera_id: i64) -> Result<Writing> {
        if busy().lock().expect("not poisoned").insert(camera_id) {
            Ok(Writing(camera_id))
        } else {
            Err(Error::Conflict(format!(
                "another upload to camera {camera_id}'s recording is being received; wait for it"
            )))
        }
    }
}

impl Drop for Writing {
    fn drop(&mut self) {
        busy().lock().expect("not poisoned").remove(&self.0);
    }
}

fn busy() -> &'static Mutex<HashSet<i64>> {
    static BUSY: OnceLock<Mutex<HashSet<i64>>> = OnceLock::new();
    BUSY.get_or_init(Default::default)
}

/// Where an upload under way stands.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Progress {
    pub upload: store::recordings::Upload,
    /// Bytes received so far (the next chunk starts here).
    pub received_bytes: u64,
}

/// Appends one chunk (`body`) to camera `camera_id`'s upload, starting it at byte 0. Returns
/// the whole file once the last chunk is in, `None` before.
///
/// # Errors
/// [`Error::TooLarge`] past `limit` bytes in all; [`Error::Conflict`] if the chunk does not
/// start where the upload stands or another chunk is being received; [`Error::Invalid`] on
/// `body` if it is longer or shorter than its range (what arrived of a short one is kept).
pub async fn receive<S, E>(
    db: &store::Db,
    blobs: &Blobs,
    camera_id: i64,
    user_id: i64,
    range: ChunkRange,
    limit: u64,
    body: S,
) -> Result<Option<Staged>>
where
    S: Stream<Item = std::result::Result<bytes::Bytes, E>> + Unpin,
    E: std::fmt::Display,
{
    if range.total > limit {
        return Err(Error::TooLarge(format!(
            "recordings are limited to {limit} bytes (--recording-limit)"
        )));
    }
    let _writing = Writing::claim(camera_id)?;
    let part = blobs.upload_part(camera_id)?;
    let mut out = open_at(db, &part, camera_id, user_id, range).await?;
    let got = append(&mut out, body, range).await?;
    if got < range.len() {
        return Err(Error::invalid(
            "body",
            format!(
                "{got} bytes, shorter than its Content-Range ({}); resume from byte {}",
                range.len(),
                range.first + got
            ),
        ));
    }
    let mut tx = db.begin_write().await?;
    store::recordings::touch_upload(&mut tx, camera_id).await?;
    tx.commit().await?;
    if range.last + 1 < range.total {
        return Ok(None);
    }
    // Moved out of the staging name while this request still holds the camera (a new
    // upload may start there at once), then hashed once.
    let tmp = blobs.temp_file()?.into_temp_path();
    tokio::fs::rename(&part, &tmp).await?;
    Ok(Some(
        tokio::task::spawn_blocking(move || hashed(tmp)).await??,
    ))
}

/// The staged file opened to take `range`: created (and the upload started) at byte 0,
/// else opened for appending where the upload stands.
async fn open_at(
    db: &store::Db,
    part: &std::path::Path,
    camera_id: i64,
    user_id: i64,
    range: ChunkRange,
) -> Result<tokio::fs::File> {
    if range.first == 0 {
        let mut tx = db.begin_write().await?;
        store::recordings::start_upload(&mut tx, camera_id, range.total as i64, user_id).await?;
        tx.commit().await?;
        return Ok(tokio::fs::File::create(part).await?);
    }
    let up = store::recordings::upload(db.read(), camera_id)
        .await?
        .ok_or_else(|| {
            Error::Conflict(format!(
                "camera {camera_id} has no upload under way; start at byte 0"
            ))
        })?;
    let received = staged_len(part).await?;
    if up.total_bytes as u64 != range.total || received != range.first {
        return Err(Error::Conflict(format!(
            "the upload stands at byte {received} of {total}; send Content-Range: bytes \
             {received}-…/{total}",
            total = up.total_bytes
        )));
    }
    Ok(tokio::fs::OpenOptions::new()
        .append(true)
        .open(part)
        .await?)
}

/// Writes `body` to `out` (flushed to disk), refusing more than `range` holds; the bytes
/// written.
async fn append<S, E>(out: &mut tokio::fs::File, mut body: S, range: ChunkRange) -> Result<u64>
where
    S: Stream<Item = std::result::Result<bytes::Bytes, E>> + Unpin,
    E: std::fmt::Display,
{
    let mut got = 0u64;
    while let Some(chunk) = body.next().await {
        let chunk = chunk.map_err(|e| Error::BadRequest(format!("reading the body: {e}")))?;
        got += chunk.len() as u64;
        if got > range.len() {
            return Err(Error::invalid(
                "body",
                format!("longer than its Content-Range ({} bytes)", range.len()),
            ));
        }
        out.write_all(&chunk).await?;
    }
    out.flush().await?;
    out.sync_all().await?;
    Ok(got)
}

/// The whole file as a [`Staged`] one, hashed (blocking).
fn hashed(tmp: tempfile::TempPath) -> std::io::Result<Staged> {
    let file = std::fs::File::open(&tmp)?;
    let size_bytes = file.metadata()?.len();
    let mut hashing = HashingWriter::new(std::io::sink());
    std::io::copy(&mut std::io::BufReader::new(&file), &mut hashing)?;
    let (_, sha256) = hashing.finish();
    Ok(Staged {
        file: tempfile::NamedTempFile::from_parts(file, tmp),
        sha256,
        size_bytes,
    })
}

/// The length of a staged file (0 if missing).
async fn staged_len(part: &std::path::Path) -> Result<u64> {
    match tokio::fs::metadata(part).await {
        Ok(m) => Ok(m.len()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(0),
        Err(e) => Err(e.into()),
    }
}

/// Where camera `camera_id`'s upload stands.
///
/// # Errors
/// [`Error::NotFound`] with none under way.
pub async fn progress(db: &store::Db, blobs: &Blobs, camera_id: i64) -> Result<Progress> {
    let up = store::recordings::upload(db.read(), camera_id)
        .await?
        .ok_or_else(|| Error::NotFound(format!("camera {camera_id} has no upload under way")))?;
    progress_of(blobs, up).await
}

/// Where `upload` stands.
pub async fn progress_of(blobs: &Blobs, upload: store::recordings::Upload) -> Result<Progress> {
    let received_bytes = staged_len(&blobs.upload_part(upload.camera_id)?).await?;
    Ok(Progress {
        upload,
        received_bytes,
    })
}

/// Ends camera `camera_id`'s upload, if any, and deletes its staged bytes; whether one was
/// under way.
pub async fn end(db: &store::Db, blobs: &Blobs, camera_id: i64) -> Result<bool> {
    let mut tx = db.begin_write().await?;
    let had = store::recordings::end_upload(&mut tx, camera_id).await?;
    tx.commit().await?;
    let part = blobs.upload_part(camera_id)?;
    match tokio::fs::remove_file(&part).await {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            tracing::warn!(path = %part.display(), error = %e, "could not remove a staged upload");
        }
        _ => {}
    }
    Ok(had)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn content_ranges_are_parsed_and_checked() {
        assert_eq!(
            ChunkRange::parse("bytes 0-99/1000").unwrap(),
            ChunkRange {
                first: 0,
                last: 99,
                total: 1000
            }
        );
        for bad in [
            "bytes 100-99/1000",
            "bytes 0-1000/1000",
            "bytes 0-9/*",
            "items 0-9/10",
        ] {
            assert!(ChunkRange::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn one_request_at_a_time_holds_a_camera() {
        let first = Writing::claim(-7).unwrap();
        assert!(Writing::claim(-7).is_err());
        drop(first);
        assert!(Writing::claim(-7).is_ok());
    }
}
