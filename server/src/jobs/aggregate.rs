//! The `aggregate` job: several operators' reconstructions of one trial pooled into error
//! bars by `nodus_recon::aggregate` (per wing, metric, cut and frame n, mean, s.d., min, max,
//! 95 % CI; per marker the 3D spread; per click the 2D spread; outlier operators).
//!
//! An aggregate is named by the reconstructions it pools (their ids, ascending: each
//! reconstruction is immutable and names its own inputs), which is the job's idempotency
//! key. The 2D click spread needs the clicks each reconstruction was made from; when a
//! digitization has changed since its reconstruction, those clicks are gone, and the
//! aggregate is made without click spread (its summary says so).

use std::sync::Arc;

use nodus_recon as recon;
use serde::{Deserialize, Serialize};
use sqlx::SqliteConnection;

use super::reconstruct::{self, Inputs, Judged};
use super::{Context, Control, JobError};
use crate::store;

/// The job's payload.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Payload {
    pub trial_id: i64,
    /// Ascending, distinct.
    pub reconstruction_ids: Vec<i64>,
}

impl Payload {
    /// The idempotency key.
    pub fn key(&self) -> String {
        serde_json::json!({"trial": self.trial_id, "reconstructions": self.reconstruction_ids})
            .to_string()
    }
}

/// The fewest reconstructions an aggregate pools: a spread needs two.
pub const MIN_MEMBERS: usize = 2;

/// The payload for pooling `ids` of trial `trial_id`, or by default each digitization's
/// newest current (not stale) reconstruction that is not flagged insufficient. `Err` names
/// what is wrong with `ids` (an insufficient reconstruction is never pooled).
pub async fn plan(
    conn: &mut SqliteConnection,
    trial_id: i64,
    ids: Option<Vec<i64>>,
) -> Result<Result<Payload, String>, sqlx::Error> {
    let mut chosen: Vec<i64> = match ids {
        Some(ids) => {
            let mut digs = Vec::new();
            for id in &ids {
                match store::reconstructions::get(&mut *conn, *id).await? {
                    Some(r) if Judged::of_row(&r).insufficient => {
                        return Ok(Err(format!(
                            "reconstruction {id} is flagged insufficient and is never pooled"
                        )));
                    }
                    Some(r) if r.trial_id == trial_id => {
                        if digs.contains(&r.digitization_id) {
                            return Ok(Err(format!(
                                "two reconstructions of digitization {}: pool one per operator",
                                r.digitization_id
                            )));
                        }
                        digs.push(r.digitization_id);
                    }
                    Some(_) => {
                        return Ok(Err(format!(
                            "reconstruction {id} is not of trial {trial_id}"
                        )));
                    }
                    None => return Ok(Err(format!("reconstruction {id} does not exist"))),
                }
            }
            ids
        }
        None => {
            let (rows, _) =
                store::reconstructions::list_in(&mut *conn, trial_id, store::Window::all()).await?;
            let mut newest: Vec<store::reconstructions::Reconstruction> = Vec::new();
            // Rows ascend by id, so a later row of a digitization is newer.
            for r in rows {
                let Ok(made) = Inputs::of_row(&r) else {
                    continue;
                };
                if !made.stale_reasons(&mut *conn).await?.is_empty()
                    || Judged::of_row(&r).insufficient
                {
                    continue;
                }
                newest.retain(|n| n.digitization_id != r.digitization_id);
                newest.push(r);
            }
            newest.iter().map(|r| r.reconstruction_id).collect()
        }
    };
    chosen.sort_unstable();
    chosen.dedup();
    if chosen.len() < MIN_MEMBERS {
        return Ok(Err(format!(
            "an aggregate pools at least {MIN_MEMBERS} operators' current reconstructions; \
             {} found",
            chosen.len()
        )));
    }
    Ok(Ok(Payload {
        trial_id,
        reconstruction_ids: chosen,
    }))
}

/// Runs an `aggregate` job to its end.
pub async fn run(
    ctx: &Context,
    job: &store::jobs::Job,
    owner: &str,
    control: Arc<Control>,
) -> Result<(), JobError> {
    let p: Payload = serde_json::from_str(&job.payload_json)
        .map_err(|e| JobError::Invalid(format!("the job's payload is not valid: {e}")))?;
    let _ = control.step(0.0, "loading reconstructions");
    let mut members = Vec::new();
    let mut clicks = Vec::new();
    let mut with_clicks = true;
    for (i, id) in p.reconstruction_ids.iter().enumerate() {
        control.check()?;
        let row = store::reconstructions::get(ctx.db.read(), *id)
            .await?
            .ok_or_else(|| JobError::Invalid(format!("reconstruction {id} is gone")))?;
        let operator = match store::users::get(ctx.db.read(), row.operator_id).await? {
            Some(u) => u.username,
            None => format!("user {}", row.operator_id),
        };
        let blobs = ctx.blobs.clone();
        let sha = row.result_sha256.clone();
        let rec: recon::pipeline::Reconstruction = tokio::task::spawn_blocking(move || {
            let bytes = blobs.get(&sha)?;
            serde_json::from_slice(&bytes).map_err(std::io::Error::other)
        })
        .await
        .map_err(|e| JobError::Transient(format!("loading a reconstruction panicked: {e}")))??;
        if with_clicks {
            let inputs = Inputs::of_row(&row)
                .map_err(|e| JobError::Invalid(format!("reconstruction {id}: {e}")))?;
            match reconstruct::clicks(ctx, &inputs).await {
                Ok(x) => clicks.push(x),
                Err(JobError::Invalid(_)) => with_clicks = false,
                Err(e) => return Err(e),
            }
        }
        members.push((operator, rec));
        let f = 0.5 * (i + 1) as f64 / p.reconstruction_ids.len() as f64;
        let _ = control.step(f, "loading reconstructions");
    }
    control.check()?;
    let c = control.clone();
    let (json, operators) = tokio::task::spawn_blocking(move || {
        let recs: Vec<(&str, &recon::pipeline::Reconstruction)> =
            members.iter().map(|(o, r)| (o.as_str(), r)).collect();
        let _ = c.step(0.6, "pooling");
        let mut agg = recon::aggregate::aggregate(&recs);
        if with_clicks {
            let named: Vec<(&str, &recon::formats::points::XyPoints)> = members
                .iter()
                .zip(&clicks)
                .map(|((o, _), x)| (o.as_str(), x))
                .collect();
            let first = members.first().map_or(1, |m| m.1.first_frame);
            agg = agg.with_clicks(&named, first);
        }
        let _ = c.step(0.9, "storing the result");
        serde_json::to_vec(&agg).map(|j| (j, agg.operators.len()))
    })
    .await
    .map_err(|e| JobError::Transient(format!("pooling panicked: {e}")))?
    .map_err(|e| JobError::Invalid(format!("the aggregate does not serialize: {e}")))?;
    control.check()?;
    let size = json.len() as i64;
    let blobs = ctx.blobs.clone();
    let sha = tokio::task::spawn_blocking(move || blobs.put(&json))
        .await
        .map_err(|e| JobError::Transient(format!("storing the result panicked: {e}")))??;
    let mut tx = ctx.db.begin_write().await?;
    store::images::insert_blob(&mut tx, &sha, size, "application/json").await?;
    let id = store::aggregates::insert(
        &mut tx,
        p.trial_id,
        &p.key(),
        job.job_id,
        &sha,
        &p.reconstruction_ids,
    )
    .await?;
    let result = serde_json::json!({
        "aggregate_id": id,
        "operators": operators,
        "click_spread": with_clicks,
    })
    .to_string();
    if !store::jobs::succeed(&mut tx, job.job_id, owner, &result).await? {
        return Err(JobError::LeaseLost);
    }
    tx.commit().await?;
    Ok(())
}

/// Why an aggregate no longer pools its trial's current reconstructions (empty: it does),
/// computed on read like a reconstruction's staleness: a member reconstruction was deleted,
/// is stale itself (an input changed since it was made), or was superseded by a newer
/// reconstruction of the same digitization.
pub async fn stale_reasons(
    conn: &mut SqliteConnection,
    a: &store::aggregates::Aggregate,
) -> Result<Vec<String>, sqlx::Error> {
    let named: Vec<i64> = serde_json::from_str::<serde_json::Value>(&a.inputs_key)
        .ok()
        .and_then(|k| serde_json::from_value(k["reconstructions"].clone()).ok())
        .unwrap_or_default();
    let members = store::aggregates::members(&mut *conn, a.aggregate_id).await?;
    let (all, _) =
        store::reconstructions::list_in(&mut *conn, a.trial_id, store::Window::all()).await?;
    let mut out = Vec::new();
    for id in named.iter().filter(|id| !members.contains(id)) {
        out.push(format!("reconstruction {id} was deleted"));
    }
    for id in &members {
        let Some(r) = all.iter().find(|r| r.reconstruction_id == *id) else {
            out.push(format!("reconstruction {id} was deleted"));
            continue;
        };
        let Ok(made) = Inputs::of_row(r) else {
            out.push(format!("reconstruction {id}'s inputs cannot be read"));
            continue;
        };
        let changes = made.stale_reasons(&mut *conn).await?;
        if !changes.is_empty() {
            out.push(format!(
                "reconstruction {id} is stale: {}",
                changes.join("; ")
            ));
        }
        if let Some(newer) = all
            .iter()
            .rev()
            .find(|n| n.digitization_id == r.digitization_id && n.reconstruction_id > *id)
        {
            out.push(format!(
                "reconstruction {id} was superseded by reconstruction {} of the same \
                 digitization",
                newer.reconstruction_id
            ));
        }
    }
    Ok(out)
}
