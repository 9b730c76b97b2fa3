//! Vision Research Phantom `.cine` recordings.
//!
//! # Layout
//! Source: "The Cine File Format", Vision Research (document for software release 13.5.792,
//! June 2020, and the 2007 edition for release 640), with field offsets as laid out by
//! pycine's `cine.py` ctypes structures (ottomatic-io/pycine). Little-endian throughout.
//!
//! - **CINEFILEHEADER** (44 bytes at 0): `Type` "CI" (0), `Headersize` (2), `Compression`
//!   (4: 0 grey or interpolated colour, 1 JPEG, 2 raw uninterpolated Bayer), `Version` (6),
//!   `FirstMovieImage` (8), `TotalImageCount` (12), `FirstImageNo` i32 (16), `ImageCount` u32
//!   (20), `OffImageHeader` (24), `OffSetup` (28), `OffImageOffsets` (32), `TriggerTime`
//!   TIME64 (36: fractions of a second × 2³², then 40: seconds since 1970 UTC).
//! - **BITMAPINFOHEADER** (40 bytes at `OffImageHeader`), as in Windows BMP: `biWidth` (4),
//!   `biHeight` (8; its magnitude is taken), `biBitCount` (14), `biCompression` (16: 0 plain,
//!   256 = 10-bit packed "P10", 1024 = 12-bit packed "P12L").
//! - **SETUP** (at `OffSetup`, packed to 1 byte): `FrameRate16` u16 (0), `Mark` "ST" (140),
//!   `Length` u16 (142: how many bytes of SETUP this file has; fields past it are absent),
//!   `bFlipV` (760), `FrameRate` u32 (768), `Shutter` µs u32 (772), `CFA` u32 (808), `RealBPP` u32 (896),
//!   `ShutterNs` u32 (1568), `dFrameRate` f64 (13472).
//! - **Image offsets**: `ImageCount` i64 file offsets at `OffImageOffsets`.
//! - **Each image**, at its offset: `AnnotationSize` u32 (the annotation block's length,
//!   itself and `ImageSize` included), annotation bytes, `ImageSize` u32, then the pixels,
//!   rows without padding: 8 bit one byte, 16 bit `u16` (values up to 2^`RealBPP` − 1), 24/48
//!   bit BGR, P10/P12L packed most significant bit first (see `unpack`).
//!
//! # Row order
//! Plain images are stored bottom-up, packed (P10, P12L) ones top-down, and `bFlipV` ≠ 0
//! reverses either, as FFmpeg's Phantom demuxer (`libavformat/cinedec.c`) reads them; pycine
//! agrees (it flips plain images only).
//!
//! # What is returned
//! The recorded values, top row first, never rescaled (pycine
//! maps them through the black and white levels; we do not). `bit_depth` is 8 for 8-bit
//! images, `RealBPP` for 16-bit ones, 10 and 12 for P10 and P12L. P10 values are Phantom's
//! 10-bit codes as stored (the camera encodes 12-bit data non-linearly into them; this reader
//! does not apply the linearizing table).
//!
//! Colour: a raw Bayer file (`Compression` 2, `CFA` ≠ 0) gives the green channel, interpolated
//! at the red and blue sites ([`Grey::BayerGreen`]); an interpolated colour file (24 or 48
//! bits) gives its green channel ([`Grey::RgbGreen`]). The `CFA` codes' first pattern is read
//! as the top row's (1 `gbrg`, 3 `gb/rg`: green where row + column is even; 2 `bggr`, 4
//! `rg/gb`: where it is odd); other codes are refused. JPEG-compressed cines are refused.

use std::io::{Read, Seek, SeekFrom};

use crate::{
    Description, FootageError, Format, Frame, FrameSource, Grey, Result, Samples, TriggerTime,
    unpack,
};

const FORMAT: Format = Format::PhantomCine;

const CINEFILEHEADER_BYTES: usize = 44;
const BITMAPINFOHEADER_BYTES: usize = 40;
/// Every SETUP field this reader uses lies within this many bytes (`dFrameRate` ends there).
const SETUP_BYTES_USED: usize = 13480;
/// The largest annotation block accepted before an image (real ones are 8 bytes up to a few
/// hundred); past it the offset is taken as corrupt.
const MAX_ANNOTATION_BYTES: u32 = 1 << 20;

/// `biCompression` of the packed layouts ("The Cine File Format", BITMAPINFOHEADER).
const BI_PACKED_10: u32 = 256;
const BI_PACKED_12L: u32 = 1024;

/// How one image's pixels are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Layout {
    Mono8,
    Mono16,
    Packed10,
    Packed12,
    Bgr8,
    Bgr16,
}

impl Layout {
    fn bits_per_pixel(self) -> u64 {
        match self {
            Layout::Mono8 => 8,
            Layout::Packed10 => 10,
            Layout::Packed12 => 12,
            Layout::Mono16 => 16,
            Layout::Bgr8 => 24,
            Layout::Bgr16 => 48,
        }
    }
}

/// A Phantom recording, its frames read on demand.
#[derive(Debug)]
pub struct Cine<R> {
    r: R,
    desc: Description,
    layout: Layout,
    bottom_up: bool,
    /// For [`Grey::BayerGreen`]: green sites are where `(row + col) % 2` equals this.
    green_parity: usize,
    frame_bytes: u64,
    file_bytes: u64,
    offsets: Vec<u64>,
    buf: Vec<u8>,
}

fn le_u16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

fn le_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

fn corrupt(detail: String) -> FootageError {
    FootageError::CorruptHeader {
        format: FORMAT,
        detail,
    }
}

/// Reads `n` bytes at `at`, or says which header part the file is too short for.
fn read_at<R: Read + Seek>(
    r: &mut R,
    file_bytes: u64,
    at: u64,
    n: usize,
    what: &str,
) -> Result<Vec<u8>> {
    if at.checked_add(n as u64).is_none_or(|end| end > file_bytes) {
        return Err(corrupt(format!(
            "the {what} ({n} bytes at offset {at}) runs past the end of the file ({file_bytes} bytes)"
        )));
    }
    let mut b = vec![0u8; n];
    r.seek(SeekFrom::Start(at))?;
    r.read_exact(&mut b)?;
    Ok(b)
}

impl<R: Read + Seek> Cine<R> {
    /// Reads the headers and the image offsets of a `.cine`.
    ///
    /// # Errors
    /// [`FootageError::WrongMagic`] if it does not start with "CI";
    /// [`FootageError::CorruptHeader`] for headers that run past the file or contradict
    /// themselves; [`FootageError::UnsupportedEncoding`] / [`FootageError::UnsupportedBitDepth`]
    /// for JPEG, unknown CFA codes or bit counts; [`FootageError::AbsurdDimensions`];
    /// [`FootageError::ImpossibleFrameCount`] when the offsets table cannot fit in the file;
    /// [`FootageError::Truncated`] when images lie past its end.
    pub fn new(mut r: R) -> Result<Self> {
        let file_bytes = crate::stream_len(&mut r)?;
        if file_bytes < CINEFILEHEADER_BYTES as u64 {
            return Err(FootageError::WrongMagic {
                format: FORMAT,
                detail: format!("{file_bytes} bytes, shorter than the 44-byte file header"),
            });
        }
        let h = read_at(&mut r, file_bytes, 0, CINEFILEHEADER_BYTES, "file header")?;
        if &h[0..2] != b"CI" {
            return Err(FootageError::WrongMagic {
                format: FORMAT,
                detail: format!("starts with {:02x?}, not \"CI\"", &h[0..2]),
            });
        }
        let compression = le_u16(&h, 4);
        let first_image = i64::from(le_u32(&h, 16) as i32);
        let frames = u64::from(le_u32(&h, 20));
        let off_bitmap = u64::from(le_u32(&h, 24));
        let off_setup = u64::from(le_u32(&h, 28));
        let off_offsets = u64::from(le_u32(&h, 32));
        let fractions = le_u32(&h, 36);
        let seconds = le_u32(&h, 40);

        let bi = read_at(
            &mut r,
            file_bytes,
            off_bitmap,
            BITMAPINFOHEADER_BYTES,
            "BITMAPINFOHEADER",
        )?;
        let width = i64::from(le_u32(&bi, 4) as i32);
        let height_signed = i64::from(le_u32(&bi, 8) as i32);
        let bit_count = le_u16(&bi, 14);
        let bi_compression = le_u32(&bi, 16);
        if width < 0 {
            return Err(corrupt(format!("negative biWidth {width}")));
        }
        let pixels = crate::check_dimensions(width as u64, height_signed.unsigned_abs())?;
        let (width, height) = (width as u32, height_signed.unsigned_abs() as u32);

        let setup_head = read_at(&mut r, file_bytes, off_setup, 144, "SETUP")?;
        if &setup_head[140..142] != b"ST" {
            return Err(corrupt("the SETUP block has no \"ST\" mark".into()));
        }
        let setup_len = usize::from(le_u16(&setup_head, 142)).clamp(144, SETUP_BYTES_USED);
        let setup = read_at(&mut r, file_bytes, off_setup, setup_len, "SETUP")?;
        let field_u32 = |at: usize| (at + 4 <= setup.len()).then(|| le_u32(&setup, at));
        let real_bpp = field_u32(896).unwrap_or(0);
        let flip_v = field_u32(760).unwrap_or(0) != 0;
        let cfa = field_u32(808).unwrap_or(0);

        let layout = match (compression, bi_compression, bit_count) {
            (1, _, _) => {
                return Err(FootageError::UnsupportedEncoding {
                    format: FORMAT,
                    detail: "JPEG-compressed cine (Compression 1)".into(),
                });
            }
            (0 | 2, 0, 8) => Layout::Mono8,
            (0 | 2, 0, 16) => Layout::Mono16,
            (0, 0, 24) => Layout::Bgr8,
            (0, 0, 48) => Layout::Bgr16,
            (0 | 2, BI_PACKED_10, _) => Layout::Packed10,
            (0 | 2, BI_PACKED_12L, _) => Layout::Packed12,
            (0 | 2, 0, bits) => {
                return Err(FootageError::UnsupportedBitDepth {
                    format: FORMAT,
                    detail: format!("biBitCount {bits} (8, 16, 24, 48 and packed 10/12 are read)"),
                });
            }
            (0 | 2, other, _) => {
                return Err(FootageError::UnsupportedEncoding {
                    format: FORMAT,
                    detail: format!("biCompression {other}"),
                });
            }
            (other, _, _) => {
                return Err(FootageError::UnsupportedEncoding {
                    format: FORMAT,
                    detail: format!("Compression {other}"),
                });
            }
        };
        let (grey, green_parity) = match layout {
            Layout::Bgr8 | Layout::Bgr16 => (Grey::RgbGreen, 0),
            _ if compression == 2 && cfa & 0xff != 0 => match cfa & 0xff {
                1 | 3 => (Grey::BayerGreen, 0),
                2 | 4 => (Grey::BayerGreen, 1),
                code => {
                    return Err(FootageError::UnsupportedEncoding {
                        format: FORMAT,
                        detail: format!("colour filter array code {code} (1 to 4 are read)"),
                    });
                }
            },
            _ => (Grey::Mono, 0),
        };
        let bit_depth = match layout {
            Layout::Mono8 | Layout::Bgr8 => 8,
            Layout::Packed10 => 10,
            Layout::Packed12 => 12,
            Layout::Mono16 | Layout::Bgr16 => match real_bpp {
                9..=16 => real_bpp as u8,
                _ => 16,
            },
        };
        let frame_bytes = (pixels * layout.bits_per_pixel()).div_ceil(8);

        // The offsets table: refuse a count the file cannot index before allocating it.
        let table_end = frames
            .checked_mul(8)
            .and_then(|n| n.checked_add(off_offsets));
        if table_end.is_none_or(|end| end > file_bytes) {
            return Err(FootageError::ImpossibleFrameCount {
                format: FORMAT,
                declared: frames,
                file_bytes,
            });
        }
        // Each image needs its 8-byte annotation and its pixels: no more than this many can
        // lie in the file, so only this many offsets are read (bounding the table's memory by
        // the file's length over the frame size, whatever the header claims).
        let fit = file_bytes / (frame_bytes + 8);
        let indexed = frames.min(fit);
        let table = read_at(
            &mut r,
            file_bytes,
            off_offsets,
            indexed as usize * 8,
            "image offsets",
        )?;
        let mut offsets = Vec::with_capacity(indexed as usize);
        for e in table.chunks_exact(8) {
            let off = i64::from_le_bytes(e.try_into().expect("8 bytes"));
            let fits = u64::try_from(off)
                .ok()
                .and_then(|o| o.checked_add(8 + frame_bytes))
                .is_some_and(|end| end <= file_bytes);
            if !fits {
                break;
            }
            offsets.push(off as u64);
        }
        // The coarse check above assumed 8-byte annotations; check the last images exactly
        // (in offset order, latest first: a cut file loses its last images).
        let mut by_offset: Vec<usize> = (0..offsets.len()).collect();
        by_offset.sort_unstable_by_key(|&i| std::cmp::Reverse(offsets[i]));
        for i in by_offset {
            if i >= offsets.len() {
                continue;
            }
            if image_fits(&mut r, offsets[i], frame_bytes, file_bytes)? {
                break;
            }
            offsets.truncate(i);
        }
        if (offsets.len() as u64) < frames {
            return Err(FootageError::Truncated {
                format: FORMAT,
                declared: frames,
                readable: offsets.len() as u64,
            });
        }

        let frame_rate_hz = setup
            .get(13472..13480)
            .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")))
            .filter(|f| f.is_finite() && *f > 0.0)
            .or_else(|| field_u32(768).filter(|&f| f > 0).map(f64::from))
            .or_else(|| Some(f64::from(le_u16(&setup, 0))).filter(|&f| f > 0.0));
        let exposure_s = field_u32(1568)
            .filter(|&ns| ns > 0)
            .map(|ns| f64::from(ns) / 1e9)
            .or_else(|| {
                field_u32(772)
                    .filter(|&us| us > 0)
                    .map(|us| f64::from(us) / 1e6)
            });
        // TIME64: 32.32 fixed point seconds. The two lowest fraction bits carry IRIG and
        // event-input flags ("The Cine File Format", TIME64); their weight is < 1 ns.
        let trigger_time = (seconds != 0 || fractions != 0).then(|| TriggerTime {
            unix_seconds: i64::from(seconds),
            nanos: ((u64::from(fractions) * 1_000_000_000) >> 32) as u32,
        });

        Ok(Cine {
            r,
            desc: Description {
                format: FORMAT,
                frames,
                width,
                height,
                bit_depth,
                frame_rate_hz,
                first_frame: first_image,
                exposure_s,
                trigger_time,
                grey,
            },
            layout,
            // Plain rows bottom-up, packed top-down, `bFlipV` reversing either (cinedec.c).
            bottom_up: matches!(layout, Layout::Packed10 | Layout::Packed12) == flip_v,
            green_parity,
            frame_bytes,
            file_bytes,
            offsets,
            buf: Vec::new(),
        })
    }
}

/// Whether the image at `off` (annotation block, then `frame_bytes` of pixels) ends within
/// the file. An unreadable annotation size counts as not fitting.
fn image_fits<R: Read + Seek>(
    r: &mut R,
    off: u64,
    frame_bytes: u64,
    file_bytes: u64,
) -> Result<bool> {
    let mut word = [0u8; 4];
    r.seek(SeekFrom::Start(off))?;
    r.read_exact(&mut word)?;
    let annotation = u32::from_le_bytes(word);
    Ok((8..=MAX_ANNOTATION_BYTES).contains(&annotation)
        && off + u64::from(annotation) + frame_bytes <= file_bytes)
}

impl<R: Read + Seek> FrameSource for Cine<R> {
    fn description(&self) -> &Description {
        &self.desc
    }

    fn read_frame(&mut self, index: u64) -> Result<Frame> {
        let i = self.desc.frame_position(index)?;
        let off = self.offsets[i];
        let bad = |detail: String| FootageError::CorruptFrame { index, detail };
        let mut word = [0u8; 4];
        self.r.seek(SeekFrom::Start(off))?;
        self.r.read_exact(&mut word)?;
        let annotation = u32::from_le_bytes(word);
        if !(8..=MAX_ANNOTATION_BYTES).contains(&annotation) {
            return Err(bad(format!(
                "annotation size {annotation} (8..={MAX_ANNOTATION_BYTES})"
            )));
        }
        let data_at = off + u64::from(annotation);
        if data_at + self.frame_bytes > self.file_bytes {
            return Err(bad(format!(
                "its {} bytes of pixels at offset {data_at} run past the end of the file",
                self.frame_bytes
            )));
        }
        self.r.seek(SeekFrom::Start(data_at - 4))?;
        self.r.read_exact(&mut word)?;
        let image_size = u64::from(u32::from_le_bytes(word));
        if image_size < self.frame_bytes {
            return Err(bad(format!(
                "ImageSize {image_size} bytes, {} × {} px need {}",
                self.desc.width, self.desc.height, self.frame_bytes
            )));
        }
        self.buf.resize(self.frame_bytes as usize, 0);
        self.r.read_exact(&mut self.buf)?;

        let (w, h) = (self.desc.width as usize, self.desc.height as usize);
        let mut samples = match self.layout {
            Layout::Mono8 => Samples::U8(self.buf.clone()),
            Layout::Mono16 => Samples::U16(
                self.buf
                    .chunks_exact(2)
                    .map(|b| u16::from_le_bytes([b[0], b[1]]))
                    .collect(),
            ),
            Layout::Packed10 => {
                let mut out = vec![0u16; w * h];
                unpack::unpack10(&self.buf, &mut out);
                Samples::U16(out)
            }
            Layout::Packed12 => {
                let mut out = vec![0u16; w * h];
                unpack::unpack12(&self.buf, &mut out);
                Samples::U16(out)
            }
            // BGR order: green is the middle sample.
            Layout::Bgr8 => Samples::U8(self.buf.chunks_exact(3).map(|p| p[1]).collect()),
            Layout::Bgr16 => Samples::U16(
                self.buf
                    .chunks_exact(6)
                    .map(|p| u16::from_le_bytes([p[2], p[3]]))
                    .collect(),
            ),
        };
        match &mut samples {
            Samples::U8(s) => {
                if self.bottom_up {
                    unpack::flip_rows(s, w);
                }
                if self.desc.grey == Grey::BayerGreen {
                    unpack::bayer_green(s, w, h, self.green_parity);
                }
            }
            Samples::U16(s) => {
                if self.bottom_up {
                    unpack::flip_rows(s, w);
                }
                if self.desc.grey == Grey::BayerGreen {
                    unpack::bayer_green(s, w, h, self.green_parity);
                }
            }
        }
        Ok(Frame {
            width: self.desc.width,
            height: self.desc.height,
            bit_depth: self.desc.bit_depth,
            samples,
        })
    }
}
