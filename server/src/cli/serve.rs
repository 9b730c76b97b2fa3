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
    super::runtime()?.block_on(async move {
        let db = open_data_dir(&config).await?;
        if let Some(token) = accounts::bootstrap_admin(&db).await? {
            println!("First start: created the user `admin`.");
            println!("admin API token (shown only this once): {token}");
        }
        let listener = TcpListener::bind(config.addr()).await?;
        let addr = listener.local_addr()?;
        println!("Nodus is serving http://{addr}/ (API docs: http://{addr}/docs/)");
        tracing::info!(%addr, data_dir = %config.data_dir.display(), "listening");
        let state = AppState {
            db: db.clone(),
            config: Arc::new(config),
        };
        crate::run(listener, state, shutdown_signal()).await?;
        db.close().await;
        tracing::info!("stopped");
        Ok(())
    })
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
