//! Derived files: deterministic functions of a stored blob and a recipe (a frame with contrast
//! and gamma, a figure, a mesh or glTF of a reconstruction's result), made once and kept as a
//! blob in the `derived_image` cache, keyed by the source blob's SHA-256 and the recipe that
//! names the request. Later requests find the blob by that key.
//!
//! A file is made as a derived work (`super::work`): within the process's budget (503 with
//! `Retry-After` past it) and cancelled when its request times out or its client leaves, in
//! which case nothing is stored.

use nodus_recon::pipeline::{Reconstruction, WingInput};
use sha2::{Digest, Sha256};

use super::{Result, reconstruction};
use crate::store;

/// The SHA-256 of the derived blob of `recipe` from source blob `source`, making it first with
/// `make` (a derived work on a blocking thread, [`super::work::run`]) and recording it as
/// `media` if it is not cached yet.
pub async fn cached_or_make<F>(
    db: &store::Db,
    blobs: &crate::blobs::Blobs,
    source: &str,
    recipe: &str,
    media: &str,
    make: F,
) -> Result<String>
where
    F: FnOnce(&crate::blobs::Blobs) -> Result<Vec<u8>> + Send + 'static,
{
    if let Some(sha) = store::frames::derived(db.read(), source, recipe).await? {
        return Ok(sha);
    }
    let b = blobs.clone();
    let (sha, len, fresh) = super::work::run(move || -> Result<_> {
        let out = make(&b)?;
        // Cancelled while the last piece was made: keep nothing.
        super::work::check()?;
        let fresh = !b.contains(&crate::blobs::hex(&Sha256::digest(&out)));
        let sha = b.put(&out)?;
        Ok((sha, out.len() as i64, fresh))
    })
    .await?;
    let stored = async {
        let mut tx = db.begin_write().await?;
        store::images::insert_blob(&mut tx, &sha, len, media).await?;
        store::frames::insert_derived(&mut tx, source, recipe, &sha).await?;
        tx.commit().await
    }
    .await;
    if let Err(e) = stored {
        if fresh {
            let _ = std::fs::remove_file(blobs.path(&sha));
        }
        return Err(e.into());
    }
    Ok(sha)
}

/// [`cached_or_make`] for a file made from reconstruction `r`'s stored result and the wing
/// templates it was made with (a conflict if one changed since).
pub async fn of_reconstruction<F>(
    db: &store::Db,
    blobs: &crate::blobs::Blobs,
    r: &store::reconstructions::Reconstruction,
    recipe: &str,
    media: &str,
    make: F,
) -> Result<String>
where
    F: FnOnce(&Reconstruction, &[WingInput]) -> Result<Vec<u8>> + Send + 'static,
{
    if let Some(sha) = store::frames::derived(db.read(), &r.result_sha256, recipe).await? {
        return Ok(sha);
    }
    let wings = reconstruction::templates_of(db, r).await?;
    let result = r.result_sha256.clone();
    cached_or_make(db, blobs, &r.result_sha256, recipe, media, move |b| {
        let rec = reconstruction::result(b, &result)?;
        super::work::check()?;
        make(&rec, &wings)
    })
    .await
}
