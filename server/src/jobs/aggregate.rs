//! The `aggregate` job: several operators' reconstructions of one trial pooled into error
//! bars by `nodus_recon::aggregate` (per wing, metric, cut and frame n, mean, s.d., min, max,
//! 95 % CI; per marker the 3D spread; per click the 2D spread; outlier operators).
//!
//! An aggregate is named by the reconstructions it pools (their ids, ascending: each
//! reconstruction is immutable and names its own inputs), which is the job's idempotency
//! key. The 2D click spread needs the clicks each reconstruction was made from; when a
//! digitization has changed since its reconstruction, those clicks are gone, and the
//! aggregate is made without click spread (its summary says so).
//!
//! # Who is pooled
//! docs/method.md, "Operators and error bars": one reconstruction per operator, and only what
//! should be pooled ([`plan`]). A reconstruction is **poolable** when its digitization is
//! `completed`, it is current (not stale, [`Inputs::stale_reasons`]) and it is not flagged
//! insufficient ([`super::reconstruct::Judged`]). By default the aggregate pools each
//! operator's newest poolable reconstruction; a request may instead list the members, which
//! must all be poolable, of the trial, and one per operator. Every other reconstruction of
//! the trial, and every digitization without one, is reported as left out with a
//! [`LeftOutReason`] and a sentence; members and left-out travel in the job's payload, so the
//! aggregate reports them as they were when it was planned.
//!
//! Not done here yet (docs/method.md, "Operators and error bars", asks for it): refitting
//! every member with one trial-wide noise estimate, so that λ and Huber's k are the same for
//! all operators. Members are pooled as each was fitted.

use std::sync::Arc;

use nodus_recon as recon;
use serde::{Deserialize, Serialize};
use sqlx::SqliteConnection;

use super::reconstruct::{self, Inputs, Judged};
use super::{Context, Control, JobError};
use crate::store;
use crate::store::digitizations::DigitizationState;

/// A pooled reconstruction and whose it is.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Member {
    pub reconstruction_id: i64,
    pub digitization_id: i64,
    pub operator_id: i64,
    /// The operator's username.
    pub operator: String,
}

/// Why a reconstruction (or a digitization) is not in an aggregate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LeftOutReason {
    /// The request listed its members, and not this one.
    NotListed,
    /// Its digitization is not `completed`.
    DigitizationNotCompleted,
    /// An input changed since it was made.
    Stale,
    /// It fitted too few wing-frames.
    Insufficient,
    /// The same operator has a newer poolable reconstruction.
    Superseded,
    /// The digitization has no reconstruction.
    NotReconstructed,
}

/// A reconstruction of the trial that is not pooled, or a digitization with none.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LeftOut {
    /// `None` for a digitization without a reconstruction.
    pub reconstruction_id: Option<i64>,
    pub digitization_id: i64,
    pub operator_id: i64,
    pub operator: String,
    pub reason: LeftOutReason,
    /// The reason in a sentence (what is stale, why insufficient, which is newer, …).
    pub detail: String,
}

/// The job's payload.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Payload {
    pub trial_id: i64,
    /// Ascending, distinct.
    pub reconstruction_ids: Vec<i64>,
    /// One per reconstruction id, in the same order (empty in jobs planned before members
    /// were recorded).
    #[serde(default)]
    pub members: Vec<Member>,
    /// Everything of the trial not pooled, and why.
    #[serde(default)]
    pub left_out: Vec<LeftOut>,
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

/// One reconstruction of the trial and what decides whether it may be pooled.
struct Candidate {
    row: store::reconstructions::Reconstruction,
    operator: String,
    /// Why it may not be pooled at all (empty: poolable), in the order of [`LeftOutReason`].
    problems: Vec<(LeftOutReason, String)>,
}

impl Candidate {
    /// The first reason it may not be pooled, with every reason in a sentence.
    fn unpoolable(&self) -> Option<(LeftOutReason, String)> {
        let (first, _) = self.problems.first()?;
        let all: Vec<&str> = self.problems.iter().map(|(_, d)| d.as_str()).collect();
        Some((*first, all.join("; ")))
    }

    fn left_out(&self, reason: LeftOutReason, detail: String) -> LeftOut {
        LeftOut {
            reconstruction_id: Some(self.row.reconstruction_id),
            digitization_id: self.row.digitization_id,
            operator_id: self.row.operator_id,
            operator: self.operator.clone(),
            reason,
            detail,
        }
    }

    fn member(&self) -> Member {
        Member {
            reconstruction_id: self.row.reconstruction_id,
            digitization_id: self.row.digitization_id,
            operator_id: self.row.operator_id,
            operator: self.operator.clone(),
        }
    }
}

async fn username(conn: &mut SqliteConnection, user_id: i64) -> Result<String, sqlx::Error> {
    Ok(match store::users::get(&mut *conn, user_id).await? {
        Some(u) => u.username,
        None => format!("user {user_id}"),
    })
}

/// Every reconstruction of the trial, oldest first, judged (module docs, "Who is pooled").
async fn candidates(
    conn: &mut SqliteConnection,
    trial_id: i64,
    states: &[(i64, i64, DigitizationState)],
) -> Result<Vec<Candidate>, sqlx::Error> {
    let (rows, _) =
        store::reconstructions::list_in(&mut *conn, trial_id, store::Window::all()).await?;
    let mut out = Vec::with_capacity(rows.len());
    for row in rows {
        let operator = username(conn, row.operator_id).await?;
        let state = states
            .iter()
            .find(|d| d.0 == row.digitization_id)
            .map(|d| d.2);
        let mut problems = Vec::new();
        if state != Some(DigitizationState::Completed) {
            let state = state.map_or("deleted", DigitizationState::as_str);
            problems.push((
                LeftOutReason::DigitizationNotCompleted,
                format!("digitization {} is {state}", row.digitization_id),
            ));
        }
        let stale = match Inputs::of_row(&row) {
            Ok(made) => made.stale_reasons(&mut *conn).await?,
            Err(e) => vec![format!("its inputs cannot be read: {e}")],
        };
        if !stale.is_empty() {
            problems.push((LeftOutReason::Stale, format!("stale: {}", stale.join("; "))));
        }
        let judged = Judged::of_row(&row);
        if judged.insufficient {
            problems.push((
                LeftOutReason::Insufficient,
                format!("insufficient: {}", judged.reasons.join("; ")),
            ));
        }
        out.push(Candidate {
            row,
            operator,
            problems,
        });
    }
    Ok(out)
}

/// The payload for pooling `ids` of trial `trial_id`, or by default each operator's newest
/// poolable reconstruction (module docs). `Err` says what is wrong with `ids`, or that too
/// few reconstructions can be pooled (with who was left out and why).
pub async fn plan(
    conn: &mut SqliteConnection,
    trial_id: i64,
    ids: Option<Vec<i64>>,
) -> Result<Result<Payload, String>, sqlx::Error> {
    let states = store::digitizations::states(&mut *conn, trial_id).await?;
    let all = candidates(&mut *conn, trial_id, &states).await?;
    let mut members: Vec<&Candidate> = Vec::new();
    let mut left_out = Vec::new();
    match ids {
        Some(mut ids) => {
            ids.sort_unstable();
            ids.dedup();
            for id in &ids {
                let Some(c) = all.iter().find(|c| c.row.reconstruction_id == *id) else {
                    return Ok(Err(
                        match store::reconstructions::get(&mut *conn, *id).await? {
                            Some(_) => format!("reconstruction {id} is not of trial {trial_id}"),
                            None => format!("reconstruction {id} does not exist"),
                        },
                    ));
                };
                if let Some((_, why)) = c.unpoolable() {
                    return Ok(Err(format!("reconstruction {id} cannot be pooled: {why}")));
                }
                if let Some(m) = members
                    .iter()
                    .find(|m| m.row.operator_id == c.row.operator_id)
                {
                    return Ok(Err(format!(
                        "reconstructions {} and {id} are both {}'s: pool one per operator",
                        m.row.reconstruction_id, c.operator
                    )));
                }
                members.push(c);
            }
            for c in &all {
                if !ids.contains(&c.row.reconstruction_id) {
                    let detail = match c.unpoolable() {
                        Some((_, why)) => format!("not listed (and {why})"),
                        None => "not listed".to_owned(),
                    };
                    left_out.push(c.left_out(LeftOutReason::NotListed, detail));
                }
            }
        }
        None => {
            for c in &all {
                match c.unpoolable() {
                    Some((reason, why)) => left_out.push(c.left_out(reason, why)),
                    // Rows ascend by id: a later poolable one of the operator is newer.
                    None => {
                        if let Some(i) = members
                            .iter()
                            .position(|m| m.row.operator_id == c.row.operator_id)
                        {
                            let older = members.remove(i);
                            left_out.push(older.left_out(
                                LeftOutReason::Superseded,
                                format!(
                                    "superseded by {}'s newer reconstruction {}",
                                    c.operator, c.row.reconstruction_id
                                ),
                            ));
                        }
                        members.push(c);
                    }
                }
            }
        }
    }
    for (digitization_id, operator_id, state) in &states {
        if !all
            .iter()
            .any(|c| c.row.digitization_id == *digitization_id)
        {
            left_out.push(LeftOut {
                reconstruction_id: None,
                digitization_id: *digitization_id,
                operator_id: *operator_id,
                operator: username(conn, *operator_id).await?,
                reason: LeftOutReason::NotReconstructed,
                detail: format!(
                    "digitization {digitization_id} ({}) has no reconstruction",
                    state.as_str()
                ),
            });
        }
    }
    members.sort_unstable_by_key(|m| m.row.reconstruction_id);
    left_out.sort_by_key(|l| {
        (
            l.reconstruction_id.is_none(),
            l.reconstruction_id,
            l.digitization_id,
        )
    });
    if members.len() < MIN_MEMBERS {
        let why: Vec<String> = left_out
            .iter()
            .map(|l| match l.reconstruction_id {
                Some(id) => format!("reconstruction {id} ({}): {}", l.operator, l.detail),
                None => format!("{}: {}", l.operator, l.detail),
            })
            .collect();
        return Ok(Err(format!(
            "an aggregate pools at least {MIN_MEMBERS} operators' current, sufficient \
             reconstructions of completed digitizations; {} found{}",
            members.len(),
            if why.is_empty() {
                String::new()
            } else {
                format!(" (left out: {})", why.join("; "))
            }
        )));
    }
    Ok(Ok(Payload {
        trial_id,
        reconstruction_ids: members.iter().map(|m| m.row.reconstruction_id).collect(),
        members: members.iter().map(|m| m.member()).collect(),
        left_out,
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
        let judged = Judged::of_row(&row);
        if judged.insufficient {
            return Err(JobError::Invalid(format!(
                "reconstruction {id} is flagged insufficient and is never pooled: {}",
                judged.reasons.join("; ")
            )));
        }
        let operator = match store::users::get(ctx.db.read(), row.operator_id).await? {
            Some(u) => u.username,
            None => format!("user {}", row.operator_id),
        };
        let blobs = ctx.blobs.clone();
        let sha = row.result_sha256.clone();
        let rec: recon::pipeline::Reconstruction = tokio::task::spawn_blocking(move || {
            crate::domain::reconstruction::result(&blobs, &sha).map_err(std::io::Error::other)
        })
        .await
        .map_err(JobError::from_join)??;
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
        (recon::aggregate::encode(&agg), agg.operators.len())
    })
    .await
    .map_err(JobError::from_join)?;
    control.check()?;
    let size = json.len() as i64;
    let blobs = ctx.blobs.clone();
    let sha = tokio::task::spawn_blocking(move || blobs.put(&json))
        .await
        .map_err(JobError::from_join)??;
    let mut tx = ctx.db.begin_write().await?;
    store::images::insert_blob(&mut tx, &sha, size, "application/vnd.nodus.aggregate").await?;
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
/// is stale itself (an input changed since it was made), its digitization was reopened, or
/// its operator has a newer poolable reconstruction (module docs, "Who is pooled").
pub async fn stale_reasons(
    conn: &mut SqliteConnection,
    a: &store::aggregates::Aggregate,
) -> Result<Vec<String>, sqlx::Error> {
    let named: Vec<i64> = serde_json::from_str::<serde_json::Value>(&a.inputs_key)
        .ok()
        .and_then(|k| serde_json::from_value(k["reconstructions"].clone()).ok())
        .unwrap_or_default();
    let members = store::aggregates::members(&mut *conn, a.aggregate_id).await?;
    let states = store::digitizations::states(&mut *conn, a.trial_id).await?;
    let all = candidates(&mut *conn, a.trial_id, &states).await?;
    let mut out = Vec::new();
    for id in named.iter().filter(|id| !members.contains(id)) {
        out.push(format!("reconstruction {id} was deleted"));
    }
    for id in &members {
        let Some(c) = all.iter().find(|c| c.row.reconstruction_id == *id) else {
            out.push(format!("reconstruction {id} was deleted"));
            continue;
        };
        for (reason, why) in &c.problems {
            out.push(match reason {
                LeftOutReason::Stale => format!("reconstruction {id} is {why}"),
                _ => format!("reconstruction {id}: {why}"),
            });
        }
        if let Some(newer) = all.iter().rev().find(|n| {
            n.row.operator_id == c.row.operator_id
                && n.row.reconstruction_id > *id
                && n.problems.is_empty()
        }) {
            out.push(format!(
                "reconstruction {id} was superseded by {}'s newer reconstruction {}",
                c.operator, newer.row.reconstruction_id
            ));
        }
    }
    Ok(out)
}
