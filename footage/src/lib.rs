//! Camera recordings read frame-exact and seekably: what high-speed cameras write, returned
//! as grey images with their real bit depth (a 12-bit pixel of 4095 stays 4095).
//!
//! Every reader works over `Read + Seek`: opening reads the header and indexes where each
//! frame lies (from the header's sizes, or the file's own offsets table), and reading frame
//! *i* seeks there and decodes that frame only. A recording of several GB is never read into
//! memory; before anything is allocated, the sizes the header declares are checked against
//! the file's length, so a corrupt or hostile header costs an error, not memory.
//!
//! Frames are numbered by their 0-based position in the file. The camera's own number of the
//! first stored frame (Phantom's first image number, Photron's start frame, often negative
//! when the trigger ends the recording) is [`Description::first_frame`].
//!
//! # Layout
//! - [`photron`]: Photron FASTCAM `.mraw` with its `.cih` (text) or `.cihx` (XML) header;
//!   8-bit, 12-bit packed and 16-bit.
//! - [`cine`]: Vision Research Phantom `.cine`; 8- and 16-bit, 10- and 12-bit packed,
//!   monochrome, raw Bayer and interpolated colour (grey from the green channel).
//! - [`tiff_stack`]: multi-page TIFF stacks of 8- or 16-bit grey pages.
//! - [`video`] (feature `video`): AVI, MP4, MOV and what else FFmpeg reads, through FFmpeg's
//!   libraries, seeking to the previous key frame and decoding forward.
//! - [`error`]: [`FootageError`], what is wrong with a file.
//! - `unpack` (private): the packed-pixel layouts and the Bayer green channel.

pub mod cine;
pub mod error;
pub mod photron;
pub mod tiff_stack;
mod unpack;
#[cfg(feature = "video")]
pub mod video;

use std::fs::File;
use std::path::Path;

pub use error::{FootageError, Result};

/// The largest width or height accepted, in pixels. The largest high-speed sensors are about
/// 4 k wide; a side past this is a corrupt header, refused before any allocation.
pub const MAX_SIDE_PX: u32 = 1 << 15;

/// The most pixels one frame may have (64 Mi px, 128 MiB as 16-bit samples): bounds the
/// memory of one decoded frame whatever the header says.
pub const MAX_FRAME_PIXELS: u64 = 1 << 26;

/// Which kind of file a recording came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// Photron `.mraw` (header in `.cih` or `.cihx`).
    PhotronMraw,
    /// Vision Research Phantom `.cine`.
    PhantomCine,
    /// A multi-page TIFF, one page per frame.
    TiffStack,
    /// A video file read through FFmpeg (feature `video`).
    Video,
}

impl Format {
    /// The stable name used in JSON and messages: `photron-mraw`, `phantom-cine`,
    /// `tiff-stack`, `video`.
    pub fn name(self) -> &'static str {
        match self {
            Format::PhotronMraw => "photron-mraw",
            Format::PhantomCine => "phantom-cine",
            Format::TiffStack => "tiff-stack",
            Format::Video => "video",
        }
    }
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// How the grey image was obtained from what the sensor recorded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Grey {
    /// A monochrome sensor: the recorded values.
    Mono,
    /// A raw (uninterpolated) Bayer mosaic: the green channel, recorded values at green sites
    /// and the mean of the four green neighbours (fewer at the border) at red and blue sites.
    BayerGreen,
    /// An interpolated colour (BGR) image: its green channel.
    RgbGreen,
    /// A video's luma (Y) plane as stored.
    Luma,
    /// A video in a pixel format without a luma plane (RGB, packed YUV, palette), converted
    /// to 8-bit grey by libswscale.
    Converted,
}

/// An absolute time: seconds since 1970-01-01 UTC and nanoseconds within the second.
///
/// Kept as integers: an `f64` of today's Unix time resolves only about 0.2 µs, too coarse
/// for comparing the triggers of cameras at 100 000 frames per second.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct TriggerTime {
    pub unix_seconds: i64,
    pub nanos: u32,
}

/// What a recording is, from its header.
#[derive(Debug, Clone, PartialEq)]
pub struct Description {
    pub format: Format,
    /// Frames stored in the file (all readable: a shorter file is refused at open).
    pub frames: u64,
    pub width: u32,
    pub height: u32,
    /// Significant bits per sample (8, 10, 12, 14 or 16); samples are `u8` at 8 bits and
    /// `u16` above, never rescaled.
    pub bit_depth: u8,
    /// Recording rate, frames per second, when the header has it.
    pub frame_rate_hz: Option<f64>,
    /// The camera's own number of the first stored frame (Phantom: first image number;
    /// Photron: start frame; 0 when the format has none).
    pub first_frame: i64,
    /// Exposure of one frame in seconds, when the header has it.
    pub exposure_s: Option<f64>,
    /// When the camera was triggered, when the header has it.
    pub trigger_time: Option<TriggerTime>,
    /// How the grey samples relate to the sensor's.
    pub grey: Grey,
}

impl Description {
    /// `index` as a position into the stored frames; [`FootageError::FrameOutOfRange`] past
    /// the last one. Every reader's `read_frame` starts here.
    pub fn frame_position(&self, index: u64) -> Result<usize> {
        if index >= self.frames {
            return Err(FootageError::FrameOutOfRange {
                index,
                frames: self.frames,
            });
        }
        Ok(index as usize)
    }
}

/// One frame's samples, row-major, top row first.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Samples {
    U8(Vec<u8>),
    U16(Vec<u16>),
}

/// One decoded grey frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    pub width: u32,
    pub height: u32,
    /// Significant bits per sample, as in [`Description::bit_depth`].
    pub bit_depth: u8,
    pub samples: Samples,
}

impl Frame {
    /// The sample at column `x`, row `y` (0-based, top-left origin), widened to `u16`.
    ///
    /// # Panics
    /// If `(x, y)` is outside the frame.
    pub fn get(&self, x: u32, y: u32) -> u16 {
        assert!(x < self.width && y < self.height, "pixel outside the frame");
        let i = y as usize * self.width as usize + x as usize;
        match &self.samples {
            Samples::U8(s) => u16::from(s[i]),
            Samples::U16(s) => s[i],
        }
    }

    /// The sum of all samples (what reference readers are compared by).
    pub fn sum(&self) -> u64 {
        match &self.samples {
            Samples::U8(s) => s.iter().map(|&v| u64::from(v)).sum(),
            Samples::U16(s) => s.iter().map(|&v| u64::from(v)).sum(),
        }
    }
}

/// A recording whose frames can be read in any order.
pub trait FrameSource {
    /// What the header says, checked against the file.
    fn description(&self) -> &Description;

    /// Decodes the frame at 0-based position `index`.
    ///
    /// # Errors
    /// [`FootageError::FrameOutOfRange`] past the last frame; I/O errors; a frame whose own
    /// header is corrupt ([`FootageError::CorruptFrame`]).
    fn read_frame(&mut self, index: u64) -> Result<Frame>;
}

/// File name extensions opened as videos (through FFmpeg, with the `video` feature).
pub const VIDEO_EXTENSIONS: [&str; 10] = [
    "avi", "mp4", "mov", "m4v", "mkv", "webm", "mpg", "mpeg", "wmv", "mj2",
];

/// Opens a recording by its file name's extension: `.cih`/`.cihx` (with the `.mraw` beside
/// it), `.cine`, `.tif`/`.tiff`, and with the `video` feature [`VIDEO_EXTENSIONS`].
///
/// # Errors
/// [`FootageError::UnknownFormat`] for another extension, and whatever the format's reader
/// finds wrong with the file.
pub fn open(path: &Path) -> Result<Box<dyn FrameSource + Send>> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    Ok(match ext.as_str() {
        "cih" | "cihx" => Box::new(photron::Mraw::open(path)?),
        "mraw" => {
            return Err(FootageError::UnknownFormat {
                detail: "a Photron recording is opened by its .cih or .cihx header, with the \
                         .mraw beside it"
                    .into(),
            });
        }
        "cine" => Box::new(cine::Cine::new(open_file(path)?)?),
        "tif" | "tiff" => Box::new(tiff_stack::TiffStack::new(open_file(path)?)?),
        #[cfg(feature = "video")]
        ext if VIDEO_EXTENSIONS.contains(&ext) => Box::new(video::Video::open(path)?),
        #[cfg(not(feature = "video"))]
        ext if VIDEO_EXTENSIONS.contains(&ext) => {
            return Err(FootageError::UnknownFormat {
                detail: format!(
                    "{}: this build reads no video (the footage crate's `video` feature is off)",
                    path.display()
                ),
            });
        }
        _ => {
            return Err(FootageError::UnknownFormat {
                detail: format!(
                    "{}: expected .cih, .cihx, .cine, .tif, .tiff or a video ({})",
                    path.display(),
                    VIDEO_EXTENSIONS.join(", ")
                ),
            });
        }
    })
}

fn open_file(path: &Path) -> Result<File> {
    File::open(path).map_err(|source| FootageError::Open {
        path: path.to_owned(),
        source,
    })
}

/// Checks a header's frame size and returns its pixel count.
fn check_dimensions(width: u64, height: u64) -> Result<u64> {
    if width == 0
        || height == 0
        || width > u64::from(MAX_SIDE_PX)
        || height > u64::from(MAX_SIDE_PX)
        || width * height > MAX_FRAME_PIXELS
    {
        return Err(FootageError::AbsurdDimensions { width, height });
    }
    Ok(width * height)
}

/// The length of a seekable stream, leaving its position at the start.
fn stream_len<R: std::io::Seek>(r: &mut R) -> Result<u64> {
    let len = r.seek(std::io::SeekFrom::End(0))?;
    r.rewind()?;
    Ok(len)
}
