//! Runtime configuration of `nodus serve`, from flags or `NODUS_*` environment variables.

use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::PathBuf;
use std::time::Duration;

/// Where Nodus keeps its data and how it listens.
#[derive(Debug, Clone, clap::Args)]
pub struct Config {
    /// The data directory: the SQLite database (`nodus.db`) and blobs. Created if missing.
    #[arg(long, env = "NODUS_DATA_DIR", default_value = "./nodus-data")]
    pub data_dir: PathBuf,

    /// The address to listen on. Loopback by default: put a TLS proxy in front to serve a lab.
    #[arg(long, env = "NODUS_HOST", default_value_t = IpAddr::V4(Ipv4Addr::LOCALHOST))]
    pub host: IpAddr,

    /// The TCP port to listen on (0 picks a free one and prints it).
    #[arg(long, env = "NODUS_PORT", default_value_t = 8080)]
    pub port: u16,

    /// Largest request body accepted on ordinary routes, in bytes.
    #[arg(long, env = "NODUS_BODY_LIMIT", default_value_t = 1024 * 1024)]
    pub body_limit: usize,

    /// Largest frame or mask upload (one image or a zip of frames), in bytes. Uploads stream
    /// to disk, so this bounds disk use per request, not memory.
    #[arg(long, env = "NODUS_UPLOAD_LIMIT", default_value_t = 2 * 1024 * 1024 * 1024)]
    pub upload_limit: u64,

    /// Largest camera recording (a .cine, a Photron .mraw, a TIFF stack or a video), in bytes;
    /// sent whole or in resumable chunks, it streams to disk.
    #[arg(long, env = "NODUS_RECORDING_LIMIT", default_value_t = 64 * 1024 * 1024 * 1024)]
    pub recording_limit: u64,

    /// Seconds a request may take before it is answered 408.
    #[arg(long, env = "NODUS_REQUEST_TIMEOUT", default_value_t = 30)]
    pub request_timeout_s: u64,

    /// Seconds an upload (frames, masks, bundles, digitization imports) may take, transfer
    /// included, before it is answered 408.
    #[arg(long, env = "NODUS_UPLOAD_TIMEOUT", default_value_t = 3600)]
    pub upload_timeout_s: u64,

    /// Derived files (figures, meshes, glTF, pictures, accuracy) made at once; past them a
    /// request waits in the queue (`--derived-queue`) within its time limit. 0: the machine's
    /// cores.
    #[arg(long, env = "NODUS_DERIVED_SLOTS", default_value_t = 0)]
    pub derived_slots: usize,

    /// MiB the derived files being made may reserve together (each 64 MiB to start, the
    /// animated mesosurface ~100 B per vertex-frame); past it a request is answered 503. 0:
    /// half the machine's memory.
    #[arg(long, env = "NODUS_DERIVED_MEMORY_MIB", default_value_t = 0)]
    pub derived_memory_mib: u64,

    /// Requests for derived files that may wait for a slot (each within its time limit);
    /// past them a request is answered 503 with `Retry-After` at once.
    #[arg(long, env = "NODUS_DERIVED_QUEUE", default_value_t = 32)]
    pub derived_queue: usize,

    /// Testing only: pause this many ms at every cancellation check of a derived file's work,
    /// so that a test can make it outlast its request. 0 (the default) never pauses.
    #[arg(
        long,
        env = "NODUS_DERIVED_STEP_DELAY_MS",
        default_value_t = 0,
        hide = true
    )]
    pub derived_step_delay_ms: u64,

    /// Mark the session cookie `Secure` (set this when Nodus is served over HTTPS).
    #[arg(long, env = "NODUS_SECURE_COOKIES")]
    pub secure_cookies: bool,

    /// How long a browser login lasts, in hours.
    #[arg(long, env = "NODUS_SESSION_HOURS", default_value_t = 12)]
    pub session_hours: u64,

    /// Background workers: jobs (reconstructions, aggregates, exports) run this many at a
    /// time. 0 runs none (jobs wait in the queue, e.g. on a read-only replica).
    #[arg(long, env = "NODUS_WORKERS", default_value_t = 1)]
    pub workers: usize,

    /// Seconds a worker's claim on a job lasts without a heartbeat; after that the job is
    /// given to another worker.
    #[arg(long, env = "NODUS_JOB_LEASE_S", default_value_t = 30)]
    pub job_lease_s: u64,

    /// Testing only: pause this many ms at every step of a job, so that a test can stop the
    /// server in the middle of one. 0 (the default) never pauses.
    #[arg(
        long,
        env = "NODUS_JOB_STEP_DELAY_MS",
        default_value_t = 0,
        hide = true
    )]
    pub job_step_delay_ms: u64,

    /// Testing only, and only in debug builds: the job with this id panics in its blocking
    /// computation, so that a test can check a poison job fails at once and the queue goes on.
    #[cfg(debug_assertions)]
    #[arg(long, env = "NODUS_TEST_PANIC_JOB", hide = true)]
    pub test_panic_job: Option<i64>,
}

impl Config {
    /// The socket address to bind.
    pub fn addr(&self) -> SocketAddr {
        SocketAddr::new(self.host, self.port)
    }

    /// The SQLite database file.
    pub fn db_path(&self) -> PathBuf {
        self.data_dir.join("nodus.db")
    }

    /// The worker pool's settings.
    pub fn job_settings(&self) -> crate::jobs::Settings {
        crate::jobs::Settings {
            workers: self.workers,
            lease: Duration::from_secs(self.job_lease_s.max(1)),
            step_delay: Duration::from_millis(self.job_step_delay_ms),
            #[cfg(debug_assertions)]
            panic_job: self.test_panic_job,
            #[cfg(not(debug_assertions))]
            panic_job: None,
        }
    }

    /// The budget of derived work (`domain::work`): the flags, 0 meaning the machine's own.
    pub fn derived_settings(&self) -> crate::domain::work::Settings {
        let machine = crate::domain::work::Settings::of_machine();
        crate::domain::work::Settings {
            slots: if self.derived_slots > 0 {
                self.derived_slots
            } else {
                machine.slots
            },
            memory_bytes: if self.derived_memory_mib > 0 {
                self.derived_memory_mib << 20
            } else {
                machine.memory_bytes
            },
            queue: self.derived_queue,
            step_delay: Duration::from_millis(self.derived_step_delay_ms),
        }
    }

    /// The request timeout.
    pub fn request_timeout(&self) -> Duration {
        Duration::from_secs(self.request_timeout_s)
    }

    /// The time limit of upload routes.
    pub fn upload_timeout(&self) -> Duration {
        Duration::from_secs(self.upload_timeout_s)
    }
}
