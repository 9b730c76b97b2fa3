//! `nodus serve`: open (or create) the data directory, migrate, and serve HTTP.

use std::sync::Arc;

use clap::Parser;
use tokio::net::TcpListener;
use tracing_subscriber::EnvFilter;

use crate::accounts;
use crate::config::Config;
use crate::http::AppState;
use crate::store::Db;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub config: Config,
    /// Do not seed the demo trial on first start.
    #[arg(long, env = "NODUS_NO_DEMO")]
    pub no_demo: bool,
}

/// `nodus` without arguments means `nodus serve` with its defaults (and `NODUS_*` variables).
#[derive(Parser)]
struct ServeDefaults {
    #[command(flatten)]
    args: Args,
}

impl Args {
    /// The arguments of a bare `nodus`: defaults, overridden by the environment.
    pub fn parse_default() -> Args {
        ServeDefaults::parse_from(["nodus"]).args
    }
}

/// Runs the service until Ctrl-C or SIGTERM.
pub fn run(args: Args) -> anyhow::Result<()> {
    init_logging();
    let config = args.config;
    empty_spool(&config.data_dir);
    // Held while serving: `nodus gc` must not run beside a process that stores blobs. A file
    // system without locks only loses that protection, so it is a warning, not a failure.
    let _lock = crate::blobs::DataDirLock::shared(&config.data_dir)
        .inspect_err(|e| {
            tracing::warn!(
                data_dir = %config.data_dir.display(),
                error = %e,
                "cannot lock the blob store; `nodus gc` will not see that this server runs"
            );
        })
        .ok();
    super::runtime()?.block_on(async move {
        let db = open_data_dir(&config).await?;
        let blobs = crate::blobs::Blobs::open(&config.data_dir)?;
        let mut seed_demo = false;
        if let Some(token) = accounts::bootstrap_admin(&db).await? {
            println!("First start: created the user `admin`.");
            println!("admin API token (shown only this once): {token}");
            seed_demo = !args.no_demo;
        }
        if seed_demo {
            tokio::spawn(seed_demo_trial(db.clone(), blobs.clone()));
        }
        crate::domain::work::configure(config.derived_settings());
        let listener = TcpListener::bind(config.addr()).await?;
        let addr = listener.local_addr()?;
        println!("Nodus is serving http://{addr}/ (API docs: http://{addr}/docs/)");
        tracing::info!(%addr, data_dir = %config.data_dir.display(), "listening");
        let pool = crate::jobs::Pool::start(
            crate::jobs::Context {
                db: db.clone(),
                blobs: blobs.clone(),
                settings: config.job_settings(),
            },
            &crate::jobs::node_id(&config.data_dir)?,
        )
        .await?;
        let state = AppState {
            db: db.clone(),
            blobs,
            config: Arc::new(config),
            jobs: pool.handle(),
        };
        // On a signal, workers stop first (their jobs return to the queue) and event streams
        // end, so that the HTTP server's graceful shutdown is not held open by them.
        let stopping = pool.handle();
        let stop_workers = async move {
            shutdown_signal().await;
            stopping.begin_shutdown();
        };
        crate::run(listener, state, stop_workers).await?;
        pool.shutdown().await;
        db.close().await;
        tracing::info!("stopped");
        Ok(())
    })
}

/// Imports the built-in demo bundle (`nodus_recon::synth::demo_bundle`) as the trial a new
/// user finds, in the background so that the server answers at once.
async fn seed_demo_trial(db: Db, blobs: crate::blobs::Blobs) {
    let started = std::time::Instant::now();
    let naming = crate::bundle::Naming {
        study: "Demo".into(),
        trial: Some("synthetic Erythemis, one wing-beat".into()),
    };
    let result = async {
        let admin = crate::store::users::by_username(db.read(), "admin")
            .await?
            .ok_or_else(|| anyhow::anyhow!("no admin user"))?;
        let n = naming.clone();
        let prepared = tokio::task::spawn_blocking(move || {
            let src = crate::bundle::MemorySource(nodus_recon::synth::demo_bundle());
            crate::bundle::prepare(&src, &blobs, &n)
        })
        .await??;
        crate::bundle::store(&db, &prepared, &naming, admin.user_id).await
    }
    .await;
    match result {
        Ok(done) => tracing::info!(
            trial_id = done.trial_id,
            seconds = started.elapsed().as_secs_f64(),
            "seeded the demo trial"
        ),
        Err(e) => tracing::error!(error = %format!("{e:#}"), "could not seed the demo trial"),
    }
}

/// Empties the upload spool of what killed uploads left (issue 19, item 6), if no other
/// process uses the data directory: with another server or an import running, their files in
/// the spool are live, so it is left for the next start or `nodus gc`.
fn empty_spool(data_dir: &std::path::Path) {
    let emptied = crate::blobs::DataDirLock::exclusive(data_dir).and_then(|lock| {
        let Some(_lock) = lock else {
            return Ok(None);
        };
        crate::blobs::Blobs::open(data_dir)?.empty_spool().map(Some)
    });
    match emptied {
        Ok(Some(swept)) if swept.files > 0 => tracing::info!(
            files = swept.files,
            bytes = swept.bytes,
            "emptied the upload spool of interrupted uploads"
        ),
        Ok(Some(_)) => {}
        Ok(None) => tracing::warn!("another process uses the data directory; spool left as is"),
        Err(e) => tracing::warn!(error = %e, "could not empty the upload spool"),
    }
}

/// Creates the data directory if needed, opens the database and applies migrations.
pub async fn open_data_dir(config: &Config) -> anyhow::Result<Db> {
    std::fs::create_dir_all(&config.data_dir).map_err(|e| {
        anyhow::anyhow!(
            "cannot create the data directory {}: {e}",
            config.data_dir.display()
        )
    })?;
    let db = Db::open(&config.db_path()).await?;
    db.migrate().await?;
    Ok(db)
}

/// Installs the log subscriber: `RUST_LOG` if set, else info for Nodus and its HTTP layer.
pub fn init_logging() {
    let filter = EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| EnvFilter::new("nodus=info,tower_http=info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_writer(std::io::stderr)
        .try_init();
}

/// Completes on Ctrl-C or SIGTERM.
async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
    tracing::info!("shutting down");
}
