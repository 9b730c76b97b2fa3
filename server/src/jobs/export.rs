//! The `export` job: one reconstruction as a zip archive ([`crate::exports::write_zip`]),
//! stored as a content-addressed blob with an `export` row.
//!
//! An export is named by its reconstruction (immutable), its options and what else the
//! archive's bytes depend on: the reconstruction's stale reasons (stated in the README), and
//! the trial's expert masks (scored in the accuracy files, read from the cached accuracy that
//! `GET …/accuracy` serves: `domain::scoring::accuracy`). [`plan`] computes that key at
//! submission, and the job computes it again before it runs: if it changed in between, the
//! job fails (submit again) rather than store an archive its key misdescribes. The same key
//! submitted again returns the earlier job, and so the stored export.
//!
//! An aggregate exports the same way ([`plan_aggregate`], [`AggregatePayload`]): its key is
//! the aggregate (immutable), whether figures are included, and its stale reasons.

use std::io::{Read, Seek, SeekFrom};
use std::sync::Arc;

use nodus_recon::pipeline::Reconstruction;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::reconstruct::Inputs;
use super::{Context, Control, JobError};
use crate::domain::{self, reconstruction, scoring};
use crate::exports::{Accuracy, AccuracyFiles, ExportError, ExportInput, ExportOptions, write_zip};
use crate::store::{self, Db};

/// The job's payload.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Payload {
    pub reconstruction_id: i64,
    pub options: ExportOptions,
    /// Why the reconstruction was stale at submission (empty: current).
    pub stale_reasons: Vec<String>,
    /// The idempotency key (module docs).
    pub key: String,
}

/// The payload of exporting reconstruction `r` with `options` now.
pub async fn plan(
    db: &Db,
    r: &store::reconstructions::Reconstruction,
    options: ExportOptions,
) -> Result<Payload, JobError> {
    let options = options.canonical();
    let made = Inputs::of_row(r)
        .map_err(|e| JobError::Invalid(format!("reconstruction {}: {e}", r.reconstruction_id)))?;
    let mut conn = db.read().acquire().await?;
    let stale_reasons = made.stale_reasons(&mut conn).await?;
    let (masks, _) = store::frames::list_masks(&mut conn, r.trial_id, store::Window::all()).await?;
    let key = serde_json::json!({
        "reconstruction": r.reconstruction_id,
        "options": options,
        "stale": stale_reasons,
        "masks": scoring::masks_hash(&masks),
    })
    .to_string();
    Ok(Payload {
        reconstruction_id: r.reconstruction_id,
        options,
        stale_reasons,
        key,
    })
}

/// Maps an error of the domain's loaders: conflicts are reasons to leave a part out, the
/// rest are failures worth a retry.
fn reason_or_transient(e: domain::Error) -> Result<String, JobError> {
    match e {
        domain::Error::Conflict(m) | domain::Error::NotFound(m) => Ok(m),
        other => Err(JobError::Transient(other.to_string())),
    }
}

/// Runs an `export` job to its end.
pub async fn run(
    ctx: &Context,
    job: &store::jobs::Job,
    owner: &str,
    control: Arc<Control>,
) -> Result<(), JobError> {
    let invalid =
        |e: serde_json::Error| JobError::Invalid(format!("the job's payload is not valid: {e}"));
    let value: serde_json::Value = serde_json::from_str(&job.payload_json).map_err(invalid)?;
    if value.get("aggregate_id").is_some() {
        let p: AggregatePayload = serde_json::from_value(value).map_err(invalid)?;
        return run_aggregate(ctx, job, owner, control, p).await;
    }
    let p: Payload = serde_json::from_value(value).map_err(invalid)?;
    let _ = control.step(0.0, "loading the reconstruction");
    control.check()?;
    let id = p.reconstruction_id;
    let row = store::reconstructions::get(ctx.db.read(), id)
        .await?
        .ok_or_else(|| JobError::Invalid(format!("reconstruction {id} is gone")))?;
    let now = plan(&ctx.db, &row, p.options.clone()).await?;
    if now.key != p.key {
        return Err(JobError::Invalid(
            "the reconstruction's inputs or the trial's masks changed after the export was \
             submitted; submit it again"
                .into(),
        ));
    }
    let wings = match reconstruction::templates_of(&ctx.db, &row).await {
        Ok(w) => Ok(w),
        Err(e) => Err(reason_or_transient(e)?),
    };
    let _ = control.step(0.02, "scoring against the expert masks");
    control.check()?;
    let mask_count = {
        let mut conn = ctx.db.read().acquire().await?;
        store::frames::list_masks(
            &mut conn,
            row.trial_id,
            store::Window {
                limit: 1,
                offset: 0,
            },
        )
        .await?
        .1
    };
    // Scored (or read from the cache the accuracy endpoints share) while the rest of the
    // archive is written: the accuracy files come last.
    let (accuracy, _scoring) = if mask_count == 0 {
        (Accuracy::Ready(Ok(None)), None)
    } else {
        let (tx, rx) = std::sync::mpsc::channel();
        let (db, blobs) = (ctx.db.clone(), ctx.blobs.clone());
        let task = tokio::spawn(async move {
            let files = match scoring::accuracy(&db, &blobs, id).await {
                Ok(a) => serde_json::to_vec(&a)
                    .map(|json| {
                        Ok(Some(AccuracyFiles {
                            csv: scoring::accuracy_csv_text(&a),
                            json,
                        }))
                    })
                    .map_err(|e| e.to_string()),
                Err(e) => reason_or_transient(e).map(Err).map_err(|e| e.to_string()),
            };
            let _ = tx.send(files);
        });
        (Accuracy::Scoring(rx), Some(AbortOnDrop(task)))
    };
    control.check()?;
    let provenance = provenance(&ctx.db, &row).await?;
    let trial = store::trials::get(ctx.db.read(), row.trial_id).await?;
    let rate = trial.as_ref().map(|t| t.frame_rate_hz);

    let (blobs, c, options) = (ctx.blobs.clone(), control.clone(), p.options.clone());
    let stale_reasons = p.stale_reasons.clone();
    let sha_of_result = row.result_sha256.clone();
    let built = tokio::task::spawn_blocking(move || -> Result<_, JobError> {
        let rec: Reconstruction = crate::domain::reconstruction::result(&blobs, &sha_of_result)
            .map_err(|e| JobError::Invalid(format!("the stored result does not parse: {e}")))?;
        let frame_rate_hz = rate
            .or(rec.options.frame_rate_hz)
            .filter(|r| *r > 0.0 && r.is_finite())
            .unwrap_or(1.0);
        let input = ExportInput {
            title: format!("reconstruction {id}"),
            rec: &rec,
            wings: wings.as_deref().map_err(Clone::clone),
            frame_rate_hz,
            provenance,
            stale_reasons,
            accuracy,
        };
        let mut tmp = blobs.temp_file()?;
        let mut progress = |f: f64, m: &str| c.step(0.05 + 0.9 * f, m);
        let sink = std::io::BufWriter::with_capacity(1 << 16, tmp.as_file_mut());
        let (_, entries) =
            match write_zip(&input, &options, sink, &mut progress).and_then(|(sink, entries)| {
                Ok((sink.into_inner().map_err(|e| e.into_error())?, entries))
            }) {
                Ok(x) => x,
                Err(ExportError::Cancelled) => {
                    return Err(c.stop_reason().unwrap_or(JobError::Cancelled));
                }
                Err(ExportError::Content(m)) => return Err(JobError::Invalid(m)),
                Err(e) => return Err(JobError::Transient(e.to_string())),
            };
        let (sha, size, fresh) = persist(&blobs, tmp)?;
        Ok((sha, size, fresh, entries))
    })
    .await
    .map_err(JobError::from_join)??;
    let (sha, size, fresh, entries) = built;
    let zip = Stored {
        sha,
        size,
        fresh,
        entries,
    };
    let options_json =
        serde_json::to_string(&p.options).map_err(|e| JobError::Transient(e.to_string()))?;
    store_export(
        ctx,
        job,
        owner,
        zip,
        Some(id),
        None,
        &options_json,
        &p.key,
        &p.stale_reasons,
    )
    .await
}

/// Aborts a task when dropped (the job's scoring when the job stops early): dropping its
/// derived work cancels it.
struct AbortOnDrop(tokio::task::JoinHandle<()>);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// An archive in the blob store.
struct Stored {
    sha: String,
    size: i64,
    /// Whether this write created the blob (so a failed commit removes it).
    fresh: bool,
    entries: Vec<crate::exports::Entry>,
}

/// Hashes a finished archive and moves it into the blob store: (SHA-256, size, fresh).
fn persist(
    blobs: &crate::blobs::Blobs,
    mut tmp: tempfile::NamedTempFile,
) -> Result<(String, i64, bool), JobError> {
    let file = tmp.as_file_mut();
    let size = file.seek(SeekFrom::End(0))?;
    file.seek(SeekFrom::Start(0))?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = file.read(&mut buf)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    let sha = crate::blobs::hex(&h.finalize());
    let fresh = blobs.persist(tmp, &sha)?;
    Ok((sha, size as i64, fresh))
}

/// Records the archive's blob and export row and marks the job succeeded, in one
/// transaction; removes a new blob if that fails.
#[allow(clippy::too_many_arguments)]
async fn store_export(
    ctx: &Context,
    job: &store::jobs::Job,
    owner: &str,
    zip: Stored,
    reconstruction_id: Option<i64>,
    aggregate_id: Option<i64>,
    options_json: &str,
    key: &str,
    stale_reasons: &[String],
) -> Result<(), JobError> {
    let stored = async {
        let mut tx = ctx.db.begin_write().await?;
        store::images::insert_blob(&mut tx, &zip.sha, zip.size, "application/zip").await?;
        let stale_json = serde_json::to_string(stale_reasons).map_err(sqlx::Error::decode)?;
        let files_json = serde_json::to_string(&zip.entries).map_err(sqlx::Error::decode)?;
        let export_id = store::exports::insert(
            &mut tx,
            &store::exports::NewExport {
                reconstruction_id,
                aggregate_id,
                options_json,
                inputs_key: key,
                stale_reasons_json: &stale_json,
                job_id: job.job_id,
                zip_sha256: &zip.sha,
                size_bytes: zip.size,
                files_json: &files_json,
            },
        )
        .await?;
        let result =
            serde_json::json!({ "export_id": export_id, "size_bytes": zip.size }).to_string();
        if !store::jobs::succeed(&mut tx, job.job_id, owner, &result).await? {
            return Ok(false);
        }
        tx.commit().await?;
        Ok::<_, sqlx::Error>(true)
    }
    .await;
    let undo = || {
        if zip.fresh {
            let _ = ctx.blobs.remove(&zip.sha);
        }
    };
    match stored {
        Ok(true) => Ok(()),
        Ok(false) => {
            undo();
            Err(JobError::LeaseLost)
        }
        Err(e) => {
            undo();
            Err(e.into())
        }
    }
}

/// An aggregate export's payload.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AggregatePayload {
    pub aggregate_id: i64,
    /// Figs 7–8 per wing.
    pub figures: bool,
    /// Why the aggregate was stale at submission (empty: current).
    pub stale_reasons: Vec<String>,
    /// The idempotency key: the aggregate (immutable), the options and the stale reasons.
    pub key: String,
}

/// The payload of exporting aggregate `a` now.
pub async fn plan_aggregate(
    db: &Db,
    a: &store::aggregates::Aggregate,
    figures: bool,
) -> Result<AggregatePayload, JobError> {
    let mut conn = db.read().acquire().await?;
    let stale_reasons = super::aggregate::stale_reasons(&mut conn, a).await?;
    let key = serde_json::json!({
        "aggregate": a.aggregate_id,
        "figures": figures,
        "stale": stale_reasons,
    })
    .to_string();
    Ok(AggregatePayload {
        aggregate_id: a.aggregate_id,
        figures,
        stale_reasons,
        key,
    })
}

/// Runs an aggregate's `export` job to its end.
async fn run_aggregate(
    ctx: &Context,
    job: &store::jobs::Job,
    owner: &str,
    control: Arc<Control>,
    p: AggregatePayload,
) -> Result<(), JobError> {
    let _ = control.step(0.0, "loading the aggregate");
    control.check()?;
    let id = p.aggregate_id;
    let a = store::aggregates::get(ctx.db.read(), id)
        .await?
        .ok_or_else(|| JobError::Invalid(format!("aggregate {id} is gone")))?;
    if plan_aggregate(&ctx.db, &a, p.figures).await?.key != p.key {
        return Err(JobError::Invalid(
            "the aggregate's members changed after the export was submitted; submit it again"
                .into(),
        ));
    }
    let members = store::aggregates::members(ctx.db.read(), id).await?;
    let mut provenance = vec![(
        "aggregate".to_owned(),
        format!("{id} (job {}, trial {})", a.job_id, a.trial_id),
    )];
    let mut timing_sha = None;
    for m in &members {
        let Some(r) = store::reconstructions::get(ctx.db.read(), *m).await? else {
            continue;
        };
        timing_sha.get_or_insert_with(|| r.result_sha256.clone());
        provenance.push((
            format!("reconstruction {m}"),
            format!(
                "digitization {} version {}, calibration {} version {}",
                r.digitization_id, r.digitization_version, r.calibration_id, r.calibration_version
            ),
        ));
    }
    provenance.push(("result SHA-256".to_owned(), a.result_sha256.clone()));
    let (blobs, c) = (ctx.blobs.clone(), control.clone());
    let (figures, stale_reasons, sha) =
        (p.figures, p.stale_reasons.clone(), a.result_sha256.clone());
    let (sha, size, fresh, entries) =
        tokio::task::spawn_blocking(move || -> Result<_, JobError> {
            let agg = nodus_recon::aggregate::decode(&blobs.get(&sha)?).map_err(|e| {
                JobError::Invalid(format!("the stored aggregate does not parse: {e}"))
            })?;
            let timing: Option<Reconstruction> = match &timing_sha {
                Some(s) => Some(
                    crate::domain::reconstruction::result(&blobs, s).map_err(|e| {
                        JobError::Invalid(format!("a member reconstruction does not parse: {e}"))
                    })?,
                ),
                None => None,
            };
            let input = crate::exports::AggregateExportInput {
                title: format!("aggregate {id}"),
                agg: &agg,
                timing: timing.as_ref(),
                provenance,
                stale_reasons,
            };
            let mut tmp = blobs.temp_file()?;
            let mut progress = |f: f64, m: &str| c.step(0.05 + 0.9 * f, m);
            let sink = std::io::BufWriter::with_capacity(1 << 16, tmp.as_file_mut());
            let written = crate::exports::write_aggregate_zip(&input, figures, sink, &mut progress)
                .and_then(|(sink, entries)| {
                    Ok((sink.into_inner().map_err(|e| e.into_error())?, entries))
                });
            let (_, entries) = match written {
                Ok(x) => x,
                Err(ExportError::Cancelled) => {
                    return Err(c.stop_reason().unwrap_or(JobError::Cancelled));
                }
                Err(ExportError::Content(m)) => return Err(JobError::Invalid(m)),
                Err(e) => return Err(JobError::Transient(e.to_string())),
            };
            let (sha, size, fresh) = persist(&blobs, tmp)?;
            Ok((sha, size, fresh, entries))
        })
        .await
        .map_err(JobError::from_join)??;
    let options = ExportOptions {
        surfaces: Vec::new(),
        formats: Vec::new(),
        figures: p.figures,
    };
    let options_json =
        serde_json::to_string(&options).map_err(|e| JobError::Transient(e.to_string()))?;
    let zip = Stored {
        sha,
        size,
        fresh,
        entries,
    };
    store_export(
        ctx,
        job,
        owner,
        zip,
        None,
        Some(id),
        &options_json,
        &p.key,
        &p.stale_reasons,
    )
    .await
}

/// The README's input lines of a stored reconstruction.
async fn provenance(
    db: &Db,
    r: &store::reconstructions::Reconstruction,
) -> Result<Vec<(String, String)>, JobError> {
    let made = Inputs::of_row(r).map_err(|e| JobError::Invalid(e.to_string()))?;
    let trial = store::trials::get(db.read(), r.trial_id).await?;
    let operator = store::users::get(db.read(), r.operator_id).await?;
    let mut out = vec![
        (
            "reconstruction".to_owned(),
            format!("{} (job {})", r.reconstruction_id, r.job_id),
        ),
        (
            "trial".to_owned(),
            match trial {
                Some(t) => format!("{} ({:?}, {} Hz)", t.trial_id, t.name, t.frame_rate_hz),
                None => r.trial_id.to_string(),
            },
        ),
        (
            "digitization".to_owned(),
            format!(
                "{} version {} (operator {})",
                made.digitization_id,
                made.digitization_version,
                operator.map_or_else(|| format!("user {}", r.operator_id), |u| u.username)
            ),
        ),
        (
            "calibration".to_owned(),
            format!(
                "{} version {}",
                made.calibration_id, made.calibration_version
            ),
        ),
    ];
    for t in &made.templates {
        out.push((
            format!("wing template {}", t.name),
            format!("id {} version {}", t.id, t.version),
        ));
    }
    out.push(("pipeline options".to_owned(), made.options.to_string()));
    if let Some(c) = &made.sufficiency {
        let judged = super::reconstruct::Judged::of_row(r);
        out.push((
            "sufficiency criteria".to_owned(),
            serde_json::to_string(c).unwrap_or_default(),
        ));
        out.push((
            "verdict".to_owned(),
            if judged.insufficient {
                format!("INSUFFICIENT (never pooled): {}", judged.reasons.join("; "))
            } else {
                "sufficient".to_owned()
            },
        ));
        for w in &judged.warnings {
            out.push(("warning".to_owned(), w.clone()));
        }
    }
    out.push(("result SHA-256".to_owned(), r.result_sha256.clone()));
    Ok(out)
}
