//! A stored reconstruction as the things made from it need it: the pipeline result (a blob)
//! and the wing templates it was made with, which must still be at the versions it used.

use nodus_recon::pipeline::{Reconstruction, WingInput, stored};

use super::{Error, Result};
use crate::jobs::reconstruct::TemplateRef;
use crate::store;

/// The stored row of reconstruction `reconstruction_id` (not found if absent).
pub async fn row(
    db: &store::Db,
    reconstruction_id: i64,
) -> Result<store::reconstructions::Reconstruction> {
    store::reconstructions::get(db.read(), reconstruction_id)
        .await?
        .ok_or_else(|| Error::not_found("reconstruction", reconstruction_id))
}

/// The pipeline result stored as blob `sha256` (blocking: reads and decodes a file, in the
/// stored form of `nodus_recon::pipeline::stored` or, for results stored before it, JSON).
pub fn result(blobs: &crate::blobs::Blobs, sha256: &str) -> Result<Reconstruction> {
    let bytes = blobs.get(sha256)?;
    decode(&bytes)
}

/// The reconstruction stored as `bytes` (see [`result`]).
pub fn decode(bytes: &[u8]) -> Result<Reconstruction> {
    stored::decode(bytes).map_err(|e| Error::Internal(anyhow::Error::new(e)))
}

/// The stored form of a run's result (`nodus_recon::pipeline::stored`).
pub fn encode(rec: &Reconstruction) -> Vec<u8> {
    stored::encode(rec)
}

/// The JSON form of `rec`, sent to `chunks` in pieces of about 64 KiB as it is written
/// (blocking: run on a blocking thread), so that a download never holds the whole text;
/// stops early when the receiver is gone.
pub fn stream_json(
    rec: &Reconstruction,
    chunks: &tokio::sync::mpsc::Sender<std::io::Result<Vec<u8>>>,
) {
    let mut out = std::io::BufWriter::with_capacity(64 * 1024, ChunkWriter(chunks.clone()));
    if let Err(e) = stored::write_json(rec, &mut out).and_then(|()| std::io::Write::flush(&mut out))
    {
        // The client left (the channel is closed) or the JSON failed: end the body with the
        // error; the send fails harmlessly if nobody listens.
        let _ = chunks.blocking_send(Err(e));
    }
}

/// An `io::Write` that sends each write as one chunk (behind a `BufWriter`: 64 KiB chunks).
struct ChunkWriter(tokio::sync::mpsc::Sender<std::io::Result<Vec<u8>>>);

impl std::io::Write for ChunkWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0
            .blocking_send(Ok(buf.to_vec()))
            .map_err(|_| std::io::Error::new(std::io::ErrorKind::BrokenPipe, "client left"))?;
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// The templates a reconstruction used, as recorded with it.
pub fn template_refs(r: &store::reconstructions::Reconstruction) -> Result<Vec<TemplateRef>> {
    Ok(serde_json::from_str(&r.templates_json)?)
}

/// The wing templates a reconstruction was made with, as pipeline inputs; a conflict if one
/// has changed (or gone) since, because its surfaces could then not be reproduced.
pub async fn templates_of(
    db: &store::Db,
    r: &store::reconstructions::Reconstruction,
) -> Result<Vec<WingInput>> {
    let mut wings = Vec::new();
    for t in template_refs(r)? {
        let row = store::templates::get(db.read(), t.id).await?;
        let row = match row {
            Some(row) if row.version == t.version => row,
            Some(row) => {
                return Err(Error::Conflict(format!(
                    "wing template {:?} is at version {} but this reconstruction used version {}; \
                     reconstruct again",
                    t.name, row.version, t.version
                )));
            }
            None => {
                return Err(Error::Conflict(format!(
                    "wing template {:?} (id {}) has been deleted since this reconstruction",
                    t.name, t.id
                )));
            }
        };
        let template = serde_json::from_str(&row.template_json)?;
        wings.push(WingInput {
            name: row.name,
            template,
        });
    }
    Ok(wings)
}
