//! Background jobs: a persistent lease queue in the `job` table, and the worker pool that runs
//! it.
//!
//! # Lifecycle
//! 1. **Enqueue**: a handler inserts the job in the same write transaction as the rows it
//!    concerns, and answers 202 with the job's URL. [`Handle::wake`] nudges idle workers.
//! 2. **Claim**: a worker takes the next runnable job with one `UPDATE … RETURNING` inside
//!    `BEGIN IMMEDIATE` ([`store::jobs::claim`]), setting a lease (`--job-lease-s`).
//! 3. **Run**: CPU work runs on `spawn_blocking`. Meanwhile a heartbeat task writes progress,
//!    extends the lease, and reads `cancel_requested`; the job's steps see the flag through
//!    [`Control`] and stop between steps.
//! 4. **Finish**: the job kind writes its result rows and marks the job succeeded in one
//!    transaction, guarded by the lease owner, so a job completes at most once even if a lost
//!    lease let another worker run it again. A failed attempt is retried with exponential
//!    back-off while attempts remain; errors in the inputs fail at once.
//! 5. **Reap**: at start, running jobs left by an earlier process of this data directory are
//!    put back in the queue; periodically, so are jobs whose lease expired.
//!
//! # Poison jobs
//! A job whose work panics (in its async steps or on its blocking thread) is caught
//! (`catch_unwind`, or the `JoinError` of `spawn_blocking`) and failed at once with the panic
//! message: retrying code that panicked on the same inputs would panic again. The worker goes
//! on with the next job. A job that kills the whole process (an abort, e.g. on allocation
//! failure) cannot be caught; the start after such a death counts a crash against every job the
//! dead process was running (`job.crashes`), and the start that finds a job's second crash
//! quarantines it (fails it with the reason) instead of running it a third time.
//!
//! Lease owners are `<node>/<process>/<worker>`: the node id is kept in the data directory
//! (`node-id`), the process id is random per start, so a restarted server never mistakes an
//! old lease for its own and a dead process's leases are recognised at once.
//!
//! # Shutdown
//! On Ctrl-C or SIGTERM the workers stop claiming, running jobs stop at their next step and go
//! back to the queue without counting the attempt, and the pool waits for them to do so.

pub mod aggregate;
pub mod export;
pub mod reconstruct;

use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use futures_util::FutureExt;
use tokio::sync::{Notify, watch};
use tokio::task::JoinHandle;

use crate::blobs::Blobs;
use crate::store::jobs::JobState;
use crate::store::{self, Db};

/// Worker settings (from `nodus serve` flags).
#[derive(Debug, Clone)]
pub struct Settings {
    /// Worker tasks; each runs one job at a time.
    pub workers: usize,
    /// How long a claim lasts without a heartbeat.
    pub lease: Duration,
    /// Test knob: a pause at every step of a job (0 = none). Makes jobs slow enough to kill
    /// the server in the middle of one; never set it in production.
    pub step_delay: Duration,
    /// Test knob (debug builds only, `--test-panic-job`): the job with this id panics in its
    /// blocking computation. Always `None` in release builds.
    pub panic_job: Option<i64>,
}

/// A job to enqueue from a submission route: its kind, its payload and the payload's
/// idempotency key, the trial it concerns and who asked.
pub struct Submission<'a, P> {
    pub kind: &'static str,
    pub key: &'a str,
    pub payload: &'a P,
    pub trial_id: i64,
    pub created_by: i64,
}

/// Enqueues `s` in the caller's write transaction (step 1 of the lifecycle), unless a job of
/// its kind with its key exists: the same inputs give the earlier job, which is returned
/// instead. Every submission route (reconstruct, aggregate, export) goes through here.
pub async fn submit<P: serde::Serialize>(
    tx: &mut sqlx::SqliteConnection,
    s: Submission<'_, P>,
) -> crate::domain::Result<store::jobs::Job> {
    let job_id = match store::jobs::by_key(&mut *tx, s.kind, s.key).await? {
        Some(existing) => existing.job_id,
        None => {
            let payload_json = serde_json::to_string(s.payload)?;
            let new = store::jobs::NewJob {
                kind: s.kind,
                payload_json: &payload_json,
                trial_id: Some(s.trial_id),
                priority: 0,
                max_attempts: 3,
                idempotency_key: Some(s.key),
                created_by: Some(s.created_by),
            };
            store::jobs::insert(&mut *tx, &new).await?
        }
    };
    store::jobs::get(&mut *tx, job_id)
        .await?
        .ok_or_else(|| crate::domain::Error::not_found("job", job_id))
}

/// The jobs side of the application state: wakes workers and tells streams to end.
#[derive(Clone, Debug)]
pub struct Handle {
    wake: Arc<Notify>,
    stop: Arc<watch::Sender<bool>>,
}

impl Handle {
    /// Wakes an idle worker (after an enqueue).
    pub fn wake(&self) {
        self.wake.notify_one();
    }

    /// Completes when the server begins to shut down.
    pub async fn stopping(&self) {
        let mut rx = self.stop.subscribe();
        let _ = rx.wait_for(|s| *s).await;
    }

    /// Whether the server is shutting down.
    pub fn is_stopping(&self) -> bool {
        *self.stop.borrow()
    }

    /// Tells the workers to stop (running jobs go back to the queue at their next step) and
    /// event streams to end.
    pub fn begin_shutdown(&self) {
        let _ = self.stop.send(true);
        self.wake.notify_waiters();
    }
}

/// The running worker pool.
pub struct Pool {
    tasks: Vec<JoinHandle<()>>,
    handle: Handle,
}

/// Everything a job can reach.
#[derive(Clone)]
pub struct Context {
    pub db: Db,
    pub blobs: Blobs,
    pub settings: Settings,
}

/// Why an attempt ended without a result.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    /// The inputs are wrong or missing; trying again will not help.
    #[error("{0}")]
    Invalid(String),
    /// Something that may pass (I/O, the database); retried with back-off.
    #[error("{0}")]
    Transient(String),
    /// A user cancelled the job.
    #[error("cancelled")]
    Cancelled,
    /// The server is stopping; the job goes back to the queue.
    #[error("the server is shutting down")]
    Shutdown,
    /// This worker's lease was taken away; someone else owns the job now.
    #[error("the lease was lost")]
    LeaseLost,
    /// The job's code panicked (a bug met by these inputs); it fails at once, since running
    /// the same code on the same inputs again would panic again.
    #[error("the job panicked: {0}")]
    Panicked(String),
}

impl JobError {
    /// The error of a blocking task that did not return: its panic, or (the runtime shutting
    /// down) a shutdown.
    pub fn from_join(e: tokio::task::JoinError) -> JobError {
        if e.is_panic() {
            JobError::Panicked(panic_message(e.into_panic().as_ref()))
        } else {
            JobError::Shutdown
        }
    }
}

/// The text of a panic payload (`panic!` with a literal gives `&str`, with arguments `String`).
pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "a panic without a message".to_string()
    }
}

/// The test knob of [`Settings::panic_job`]: panics if `job_id` is the job to poison. Call on
/// the job's blocking thread.
pub fn test_panic_hook(settings: &Settings, job_id: i64) {
    if settings.panic_job == Some(job_id) {
        panic!("test panic in job {job_id} (--test-panic-job)");
    }
}

impl From<sqlx::Error> for JobError {
    fn from(e: sqlx::Error) -> Self {
        JobError::Transient(format!("database: {e}"))
    }
}

impl From<std::io::Error> for JobError {
    fn from(e: std::io::Error) -> Self {
        JobError::Transient(format!("storage: {e}"))
    }
}

/// Shared between a running job's steps (on a blocking thread) and its heartbeat task.
#[derive(Debug, Default)]
pub struct Control {
    progress: Mutex<(f64, String)>,
    cancel: AtomicBool,
    shutdown: AtomicBool,
    lost: AtomicBool,
    step_delay: Duration,
}

impl Control {
    fn new(step_delay: Duration) -> Self {
        Control {
            progress: Mutex::new((0.0, "started".into())),
            step_delay,
            ..Default::default()
        }
    }

    /// Records progress (0–1) and says whether to go on. Called between a job's steps.
    pub fn step(&self, fraction: f64, message: &str) -> ControlFlow<()> {
        if let Ok(mut p) = self.progress.lock() {
            *p = (fraction.clamp(0.0, 1.0), message.to_string());
        }
        if !self.step_delay.is_zero() {
            std::thread::sleep(self.step_delay);
        }
        match self.stop_reason() {
            Some(_) => ControlFlow::Break(()),
            None => ControlFlow::Continue(()),
        }
    }

    /// Why the job must stop, if it must.
    pub fn stop_reason(&self) -> Option<JobError> {
        if self.lost.load(Ordering::Relaxed) {
            Some(JobError::LeaseLost)
        } else if self.shutdown.load(Ordering::Relaxed) {
            Some(JobError::Shutdown)
        } else if self.cancel.load(Ordering::Relaxed) {
            Some(JobError::Cancelled)
        } else {
            None
        }
    }

    /// Errors out if the job must stop (for use with `?` between steps).
    pub fn check(&self) -> Result<(), JobError> {
        match self.stop_reason() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    fn snapshot(&self) -> (f64, String) {
        self.progress
            .lock()
            .map(|p| p.clone())
            .unwrap_or((0.0, String::new()))
    }
}

/// Back-off before retry `attempt` (1-based): 2 s, 4 s, 8 s, … at most 5 min.
pub fn backoff(attempt: i64) -> Duration {
    let exp = attempt.clamp(1, 20) as u32 - 1;
    Duration::from_secs((2u64 << exp).min(300))
}

/// The node id of a data directory, created on first use.
pub fn node_id(data_dir: &std::path::Path) -> std::io::Result<String> {
    let path = data_dir.join("node-id");
    match std::fs::read_to_string(&path) {
        Ok(s) if !s.trim().is_empty() => Ok(s.trim().to_string()),
        _ => {
            let id = uuid::Uuid::new_v4().simple().to_string()[..12].to_string();
            std::fs::write(&path, &id)?;
            Ok(id)
        }
    }
}

impl Pool {
    /// Re-queues what an earlier process left running, then starts the workers and the reaper.
    pub async fn start(ctx: Context, node: &str) -> anyhow::Result<Pool> {
        let process = uuid::Uuid::new_v4().simple().to_string()[..8].to_string();
        let live = format!("{node}/{process}/");
        let mut tx = ctx.db.begin_write().await?;
        let quarantined =
            store::jobs::quarantine_crashed(&mut tx, &format!("{node}/"), &live).await?;
        let reaped = store::jobs::reap(&mut tx, &format!("{node}/"), &live).await?;
        tx.commit().await?;
        if quarantined > 0 {
            tracing::warn!(
                quarantined,
                "failed jobs that were running during two process deaths (poison jobs)"
            );
        }
        if reaped > 0 {
            tracing::info!(reaped, "re-queued jobs left running by an earlier process");
        }
        let handle = Handle {
            wake: Arc::new(Notify::new()),
            stop: Arc::new(watch::channel(false).0),
        };
        let mut tasks = Vec::new();
        for n in 0..ctx.settings.workers {
            let owner = format!("{live}{n}");
            tasks.push(tokio::spawn(worker(ctx.clone(), handle.clone(), owner)));
        }
        tasks.push(tokio::spawn(reaper(ctx.clone(), handle.clone(), live)));
        Ok(Pool { tasks, handle })
    }

    /// The handle handlers use.
    pub fn handle(&self) -> Handle {
        self.handle.clone()
    }

    /// Stops the workers and waits for them.
    pub async fn shutdown(self) {
        self.handle.begin_shutdown();
        for t in self.tasks {
            let _ = t.await;
        }
    }
}

/// How often an idle worker looks for due jobs (retries whose back-off ended, jobs enqueued
/// by another process) without being woken.
const IDLE_POLL: Duration = Duration::from_millis(500);

/// How often a running job's progress is written.
const PROGRESS_EVERY: Duration = Duration::from_millis(200);

async fn worker(ctx: Context, handle: Handle, owner: String) {
    let mut stopping = handle.stop.subscribe();
    loop {
        if *stopping.borrow() {
            break;
        }
        let claimed = async {
            let mut tx = ctx.db.begin_write().await?;
            let lease = ctx.settings.lease.as_millis() as i64;
            let job = store::jobs::claim(&mut tx, &owner, lease).await?;
            tx.commit().await?;
            Ok::<_, sqlx::Error>(job)
        }
        .await;
        match claimed {
            Ok(Some(job)) => run_one(&ctx, &handle, &owner, job).await,
            Ok(None) => {
                tokio::select! {
                    _ = handle.wake.notified() => {}
                    _ = tokio::time::sleep(IDLE_POLL) => {}
                    _ = stopping.wait_for(|s| *s) => {}
                }
            }
            Err(e) => {
                tracing::warn!(error = %e, "could not claim a job");
                tokio::time::sleep(IDLE_POLL).await;
            }
        }
    }
}

async fn reaper(ctx: Context, handle: Handle, live: String) {
    let every = (ctx.settings.lease / 2).max(Duration::from_millis(100));
    loop {
        tokio::select! {
            _ = tokio::time::sleep(every) => {}
            _ = handle.stopping() => break,
        }
        let res = async {
            let mut tx = ctx.db.begin_write().await?;
            // Only expired leases: the prefix pair matches nothing by ownership.
            let n = store::jobs::reap(&mut tx, &live, &live).await?;
            tx.commit().await?;
            Ok::<_, sqlx::Error>(n)
        }
        .await;
        match res {
            Ok(0) => {}
            Ok(n) => {
                tracing::info!(n, "re-queued jobs whose lease expired");
                handle.wake();
            }
            Err(e) => tracing::warn!(error = %e, "could not reap expired leases"),
        }
    }
}

async fn run_one(ctx: &Context, handle: &Handle, owner: &str, job: store::jobs::Job) {
    let control = Arc::new(Control::new(ctx.settings.step_delay));
    let beat = tokio::spawn(heartbeat(
        ctx.clone(),
        handle.clone(),
        owner.to_string(),
        job.job_id,
        control.clone(),
    ));
    tracing::info!(job_id = job.job_id, kind = %job.kind, attempt = job.attempts, "job started");
    let work = async {
        match job.kind.as_str() {
            "reconstruct" => reconstruct::run(ctx, &job, owner, control.clone()).await,
            "aggregate" => aggregate::run(ctx, &job, owner, control.clone()).await,
            "export" => export::run(ctx, &job, owner, control.clone()).await,
            other => Err(JobError::Invalid(format!("unknown job kind {other:?}"))),
        }
    };
    // A panic in the job's async steps would otherwise end this worker task, leaving the job
    // `running` with live heartbeats and the queue one worker short. The job's state is in the
    // database and the control block, so nothing shared is left half-changed by unwinding.
    let result = match std::panic::AssertUnwindSafe(work).catch_unwind().await {
        Ok(r) => r,
        Err(payload) => Err(JobError::Panicked(panic_message(payload.as_ref()))),
    };
    beat.abort();
    let _ = beat.await;
    let end = async {
        let mut tx = ctx.db.begin_write().await?;
        let id = job.job_id;
        match &result {
            Ok(()) => {}
            Err(JobError::LeaseLost) => {}
            Err(JobError::Cancelled) => {
                store::jobs::finish(
                    &mut tx,
                    id,
                    owner,
                    JobState::Cancelled,
                    "cancelled on request",
                )
                .await?;
            }
            Err(JobError::Shutdown) => {
                store::jobs::requeue(&mut tx, id, owner, store::now_ms(), None, true).await?;
            }
            Err(JobError::Invalid(msg)) => {
                store::jobs::finish(&mut tx, id, owner, JobState::Failed, msg).await?;
            }
            Err(e @ JobError::Panicked(_)) => {
                tracing::error!(job_id = id, error = %e, "a job panicked; failed at once");
                store::jobs::finish(&mut tx, id, owner, JobState::Failed, &e.to_string()).await?;
            }
            Err(JobError::Transient(msg)) if job.attempts < job.max_attempts => {
                let after = store::now_ms() + backoff(job.attempts).as_millis() as i64;
                store::jobs::requeue(&mut tx, id, owner, after, Some(msg), false).await?;
            }
            Err(JobError::Transient(msg)) => {
                let msg = format!("{msg} (after {} attempts)", job.attempts);
                store::jobs::finish(&mut tx, id, owner, JobState::Failed, &msg).await?;
            }
        }
        tx.commit().await?;
        Ok::<_, sqlx::Error>(())
    }
    .await;
    match (&result, end) {
        (_, Err(e)) => {
            // The lease expires and the reaper re-queues the job.
            tracing::error!(job_id = job.job_id, error = %e, "could not record the job's end");
        }
        (Ok(()), _) => tracing::info!(job_id = job.job_id, "job succeeded"),
        (Err(e), _) => tracing::info!(job_id = job.job_id, error = %e, "job attempt ended"),
    }
}

async fn heartbeat(ctx: Context, handle: Handle, owner: String, job_id: i64, c: Arc<Control>) {
    let lease = ctx.settings.lease.as_millis() as i64;
    let renew_every = (ctx.settings.lease / 3).as_millis() as i64;
    let mut last_written: Option<(f64, String)> = None;
    let mut last_renewed = store::now_ms();
    let mut stopping = handle.stop.subscribe();
    loop {
        if c.shutdown.load(Ordering::Relaxed) {
            // Keep the lease alive until the job has stopped.
            tokio::time::sleep(PROGRESS_EVERY).await;
        } else {
            tokio::select! {
                _ = tokio::time::sleep(PROGRESS_EVERY) => {}
                _ = stopping.wait_for(|s| *s) => c.shutdown.store(true, Ordering::Relaxed),
            }
        }
        let now = store::now_ms();
        let snap = c.snapshot();
        if last_written.as_ref() == Some(&snap) && now - last_renewed < renew_every {
            continue;
        }
        let res = async {
            let mut tx = ctx.db.begin_write().await?;
            let r = store::jobs::heartbeat(&mut tx, job_id, &owner, lease, snap.0, &snap.1).await?;
            tx.commit().await?;
            Ok::<_, sqlx::Error>(r)
        }
        .await;
        match res {
            Ok(Some(cancel)) => {
                if cancel {
                    c.cancel.store(true, Ordering::Relaxed);
                }
                last_written = Some(snap);
                last_renewed = now;
            }
            Ok(None) => {
                c.lost.store(true, Ordering::Relaxed);
                return;
            }
            Err(e) => tracing::warn!(job_id, error = %e, "heartbeat failed"),
        }
    }
}
