//! A stored reconstruction as the things made from it need it: the pipeline result (a blob)
//! and the wing templates it was made with, which must still be at the versions it used.

use nodus_recon::pipeline::{Reconstruction, WingInput};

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

/// The pipeline result stored as blob `sha256` (blocking: reads and parses a file).
pub fn result(blobs: &crate::blobs::Blobs, sha256: &str) -> Result<Reconstruction> {
    let bytes = blobs.get(sha256)?;
    Ok(serde_json::from_slice(&bytes)?)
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
