//! Storage: the SQLite database under the data directory. All SQL of the service lives in this
//! module, one file per table; everything else calls these functions.
//!
//! # Connections
//! SQLite allows one writer at a time. A deferred transaction that reads and later writes must
//! upgrade its lock, and under a concurrent writer that upgrade fails at once with
//! `SQLITE_BUSY`, without consulting the busy timeout. So the store keeps:
//! - one **writer** connection (a pool of size 1); every write transaction starts with
//!   `BEGIN IMMEDIATE` ([`Db::begin_write`]), taking the write lock up front, so writers queue
//!   in the pool instead of failing;
//! - a **reader** pool of read-only connections, which in WAL mode never block the writer and
//!   are never blocked by it.
//!
//! Both use WAL, `synchronous = NORMAL` (durable across application crashes; in WAL mode the
//! last transactions can be lost only on power failure, which SQLite's docs call "normally all
//! one needs"), foreign keys on, and a busy timeout.
//!
//! # Migrations
//! The files in the top-level `migrations/` are embedded in the binary ([`MIGRATOR`]) and run on
//! every start (and by `nodus migrate`); `/readyz` reports whether the database is current.

pub mod aggregates;
pub mod blobs;
pub mod calibrations;
pub mod cameras;
pub mod digitizations;
pub mod exports;
pub mod frames;
pub mod health;
pub mod images;
pub mod jobs;
pub mod markers;
pub mod mesosurface;
pub mod reconstructions;
pub mod recordings;
pub mod sessions;
pub mod studies;
pub mod templates;
pub mod tokens;
pub mod trials;
pub mod users;

use std::path::Path;
use std::str::FromStr;
use std::time::Duration;

use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{Sqlite, SqlitePool, Transaction};

/// The embedded migrations (top-level `migrations/`).
pub static MIGRATOR: sqlx::migrate::Migrator = sqlx::migrate!("../migrations");

/// A write transaction (started with `BEGIN IMMEDIATE`). Commit it, or it rolls back on drop.
pub type WriteTx = Transaction<'static, Sqlite>;

/// How long a connection waits for a lock before giving up with `SQLITE_BUSY`.
const BUSY_TIMEOUT: Duration = Duration::from_secs(5);

/// Read connections. Two cores serve a lab; a handful of readers keeps every core busy
/// without holding many WAL snapshots open.
const READ_CONNECTIONS: u32 = 8;

/// The database: one writer, several readers (see the module docs).
#[derive(Clone, Debug)]
pub struct Db {
    writer: SqlitePool,
    reader: SqlitePool,
}

impl Db {
    /// Opens (creating if missing) the database file at `path`. Does not migrate.
    pub async fn open(path: &Path) -> Result<Self, sqlx::Error> {
        let base = SqliteConnectOptions::from_str("sqlite:")?
            .filename(path)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Normal)
            .foreign_keys(true)
            .busy_timeout(BUSY_TIMEOUT);
        // The writer is opened first: it creates the file and switches it to WAL, which the
        // read-only connections cannot do.
        let writer = SqlitePoolOptions::new()
            .max_connections(1)
            .connect_with(base.clone().create_if_missing(true))
            .await?;
        let reader = SqlitePoolOptions::new()
            .max_connections(READ_CONNECTIONS)
            .connect_with(base.read_only(true))
            .await?;
        Ok(Self { writer, reader })
    }

    /// Applies the embedded migrations that have not run yet.
    pub async fn migrate(&self) -> Result<(), sqlx::migrate::MigrateError> {
        MIGRATOR.run(&self.writer).await
    }

    /// Starts a write transaction with `BEGIN IMMEDIATE`, waiting for the writer connection.
    pub async fn begin_write(&self) -> Result<WriteTx, sqlx::Error> {
        self.writer.begin_with("BEGIN IMMEDIATE").await
    }

    /// The read-only pool, for queries outside a write transaction.
    pub fn read(&self) -> &SqlitePool {
        &self.reader
    }

    /// Closes both pools, checkpointing the WAL.
    pub async fn close(&self) {
        self.reader.close().await;
        self.writer.close().await;
    }
}

/// Milliseconds since the Unix epoch, the unit of every timestamp column.
pub fn now_ms() -> i64 {
    let now = time::OffsetDateTime::now_utc();
    (now.unix_timestamp_nanos() / 1_000_000) as i64
}

/// `LIMIT`/`OFFSET` for a page of a list.
#[derive(Debug, Clone, Copy)]
pub struct Window {
    pub limit: i64,
    pub offset: i64,
}

impl Window {
    /// The whole list.
    pub fn all() -> Self {
        Self {
            limit: i64::MAX,
            offset: 0,
        }
    }
}
