//! The domain layer: what the service does with its data, between the HTTP edge (`http/`),
//! the background jobs (`jobs/`) and the database (`store/`).
//!
//! Each module holds one idea, callable from a handler and from a job alike:
//! - [`convention`]: the image conventions a trial's points and coefficients are written in;
//! - [`calibration`]: loading a calibration for computing, and computing or importing one;
//! - [`clicks`]: a digitization's stored clicks as the frames × markers × cameras table the
//!   pipeline reads and the `xypts` export writes;
//! - [`digitizing`]: an operator's clicks on a trial: starting a digitization, moving its
//!   state, writing click batches and imported point files, each logged as an event;
//! - [`reconstruction`]: a stored reconstruction's result and the templates it was made with;
//! - [`recording`]: a camera's recording as filmed (.cine, Photron, TIFF stack, video):
//!   checking and storing an upload, decoding its frames for browsers;
//! - [`recording_upload`]: a recording sent in resumable chunks, staged until whole;
//! - [`scoring`]: a reconstruction's accuracy against the trial's expert masks (Table 2,
//!   Fig 4) and its CSV;
//! - [`derived`]: files made from a blob and a recipe, kept in the `derived_image` cache;
//! - [`figures`]: the paper's figures of a reconstruction's wing (Figs 6–9) or an aggregate's
//!   (Figs 7–8 with error bars), as SVG or PNG;
//! - [`meshes`]: a reconstruction's surfaces as files (one wing's OBJ, PLY or VTK of a frame,
//!   its control points, every wing as glTF);
//! - [`mesosurface`]: a reconstruction's wings displaced by their height maps and textured
//!   with their venation (glTF, OBJ zip, Fig 10E sections, a shaded picture);
//! - [`png`]: encoding and decoding the PNGs the service makes and reads;
//! - [`work`]: derived work on blocking threads, cancelled with its request and run within
//!   the process's budget of slots and memory.
//!
//! Functions here return [`Error`], which says what went wrong in the domain's terms (an
//! invalid input field, something missing, a conflict with stored data, a failure); the HTTP
//! edge turns it into a problem response (`impl From<domain::Error> for http::error::ApiError`)
//! and a job into a job error. Nothing here imports `http` or `cli`.

pub mod calibration;
pub mod clicks;
pub mod convention;
pub mod derived;
pub mod digitizing;
pub mod figures;
pub mod meshes;
pub mod mesosurface;
pub mod png;
pub mod reconstruction;
pub mod recording;
pub mod recording_upload;
pub mod scoring;
pub mod work;

/// What can go wrong in the domain layer.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An input field's value is refused: the field (a path into the request, such as
    /// `rig.views` or `coefficients_csv.csv`) and why.
    #[error("{field}: {reason}")]
    Invalid { field: String, reason: String },
    /// Something named does not exist (or the request names something it lacks).
    #[error("{0}")]
    NotFound(String),
    /// The request clashes with stored data (a template changed since a reconstruction, a
    /// wing without the analysis asked for).
    #[error("{0}")]
    Conflict(String),
    /// The request's body is larger than a limit allows (what and which limit).
    #[error("{0}")]
    TooLarge(String),
    /// The request could not be read (its client's stream broke off).
    #[error("{0}")]
    BadRequest(String),
    /// The budget for derived work is full ([`work`]): try again after `retry_after_s`.
    #[error("{reason}")]
    Busy { reason: String, retry_after_s: u64 },
    /// The work was cancelled: its request timed out or its client left ([`work::check`]).
    #[error("cancelled: the request timed out or its client left")]
    Cancelled,
    /// A change was made against a version of the resource that is no longer current (a
    /// [`Precondition`] failed): what was expected and what is stored.
    #[error("{0}")]
    PreconditionFailed(String),
    /// A database error, kept as it is so that the HTTP edge can tell constraint violations
    /// (409) from failures.
    #[error(transparent)]
    Database(#[from] sqlx::Error),
    /// Anything else: a failure, not the request's fault.
    #[error(transparent)]
    Internal(#[from] anyhow::Error),
}

/// A condition on a versioned resource's stored version, checked inside the write
/// transaction that changes it, so that a change made against a stale read is refused rather
/// than overwriting newer work (the HTTP edge's `If-Match`).
pub trait Precondition {
    /// `Ok` if the resource, now at `version`, may be changed; otherwise
    /// [`Error::PreconditionFailed`].
    fn check_version(&self, version: i64) -> Result<()>;
}

/// `Result` with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An [`Error::Invalid`] for one field.
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::Invalid {
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// An [`Error::NotFound`] for a resource kind and id: "trial 7 does not exist".
    pub fn not_found(kind: &str, id: impl std::fmt::Display) -> Self {
        Error::NotFound(format!("{kind} {id} does not exist"))
    }

    /// An [`Error::Internal`] from any error.
    pub fn internal(e: impl std::fmt::Display) -> Self {
        Error::Internal(anyhow::anyhow!("{e}"))
    }
}

impl From<serde_json::Error> for Error {
    fn from(e: serde_json::Error) -> Self {
        Error::Internal(e.into())
    }
}

impl From<tokio::task::JoinError> for Error {
    fn from(e: tokio::task::JoinError) -> Self {
        Error::Internal(e.into())
    }
}

impl From<std::io::Error> for Error {
    fn from(e: std::io::Error) -> Self {
        Error::Internal(e.into())
    }
}
