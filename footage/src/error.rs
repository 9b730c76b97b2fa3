//! What can be wrong with a recording. Every variant names the problem in words a user can
//! act on; none is a panic.

use std::path::PathBuf;

use crate::Format;

pub type Result<T, E = FootageError> = std::result::Result<T, E>;

/// Why a recording or one of its frames cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum FootageError {
    /// The file name's extension is not a format this crate reads.
    #[error("unknown footage format: {detail}")]
    UnknownFormat { detail: String },

    /// A file (for Photron, the `.mraw` beside the header) could not be opened.
    #[error("cannot open {path}: {source}")]
    Open {
        path: PathBuf,
        source: std::io::Error,
    },

    /// The file does not start as the format's files do.
    #[error("not a {format} file: {detail}")]
    WrongMagic { format: Format, detail: String },

    /// The header is unreadable, misses a field, or contradicts itself.
    #[error("corrupt {format} header: {detail}")]
    CorruptHeader { format: Format, detail: String },

    /// A bit depth this reader does not decode.
    #[error("unsupported {format} bit depth: {detail}")]
    UnsupportedBitDepth { format: Format, detail: String },

    /// A compression, codec or pixel layout this reader does not decode.
    #[error("unsupported {format} encoding: {detail}")]
    UnsupportedEncoding { format: Format, detail: String },

    /// A frame size of zero, or past [`crate::MAX_SIDE_PX`] or [`crate::MAX_FRAME_PIXELS`].
    #[error(
        "absurd frame size {width} × {height} px (each side 1..={max_side}, at most {max_pixels} px)",
        max_side = crate::MAX_SIDE_PX,
        max_pixels = crate::MAX_FRAME_PIXELS
    )]
    AbsurdDimensions { width: u64, height: u64 },

    /// The header declares more frames than the file could index at all (its frame table, or
    /// its frames' minimum size, would run past the end of the file).
    #[error(
        "the {format} header declares {declared} frames but a file of {file_bytes} bytes cannot hold them"
    )]
    ImpossibleFrameCount {
        format: Format,
        declared: u64,
        file_bytes: u64,
    },

    /// The file ends before its last declared frame: `readable` frames are complete.
    #[error(
        "truncated {format} file: {declared} frames declared, only the first {readable} are complete"
    )]
    Truncated {
        format: Format,
        declared: u64,
        readable: u64,
    },

    /// A frame past the last one was asked for.
    #[error("frame {index} does not exist: the recording has {frames} frames (0-based)")]
    FrameOutOfRange { index: u64, frames: u64 },

    /// One frame's own header (e.g. a Phantom image's annotation block) is corrupt, or the
    /// file changed since it was opened.
    #[error("frame {index}: {detail}")]
    CorruptFrame { index: u64, detail: String },

    /// The TIFF decoder's own error.
    #[error("TIFF: {0}")]
    Tiff(#[from] tiff::TiffError),

    /// FFmpeg's own error (feature `video`): it cannot open, demux or decode the file.
    #[error("FFmpeg: {0}")]
    Video(String),

    #[error("I/O: {0}")]
    Io(#[from] std::io::Error),
}
