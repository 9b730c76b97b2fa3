//! Photron FASTCAM recordings: a `.mraw` of raw frames and its `.cih` or `.cihx` header.
//!
//! # Layout
//! Sources: Photron's "FASTCAM Viewer" file descriptions as implemented by pyMRAW
//! (ladisk/pyMRAW, `pyMRAW.py`: `get_cih`, `load_images`, `_read_uint12_video`; J. Javh,
//! J. Slavič, M. Boltežar, *Mech. Syst. Signal Process.* 88, 2017), checked against a real
//! SA-Z recording and pyMRAW's per-frame sums.
//!
//! - **`.mraw`**: no header; frames back to back, each `width × height` pixels row-major, top
//!   row first. `Color Bit` 8: one byte per pixel; 16: little-endian `u16`; 12: packed, two
//!   pixels in three bytes, most significant bit first (see `unpack`). Frame *i* starts at
//!   byte `i × frame_bytes`.
//! - **`.cih`**: text, one `Key : Value` per line (`Image Width`, `Image Height`,
//!   `Total Frame`, `Start Frame`, `Record Rate(fps)`, `Shutter Speed(s)` as `1/N`,
//!   `Shutter Type2(nsec)`, `Color Type`, `Color Bit`, `EffectiveBit Depth`,
//!   `EffectiveBit Side`, `File Format`).
//! - **`.cihx`**: a short binary preamble, then an XML document `<cih>…</cih>` with the same
//!   facts under `imageDataInfo/resolution/{width,height}`, `imageDataInfo/colorInfo/{type,bit}`,
//!   `imageDataInfo/effectiveBit/{depth,side}`, `frameInfo/{totalFrame,startFrame}`,
//!   `recordInfo/{recordRate,shutterSpeed,shutterSpeedNsec}`, `imageFileInfo/fileFormat`.
//!
//! # Bit depth
//! A 16-bit container with `EffectiveBit Depth` 12 holds 12-bit values: on the `Lower` side
//! they are the stored values (reported `bit_depth` 12); on the `Higher` side they are shifted
//! down by 16 − 12 bits so that 4095 stays 4095.
//!
//! Colour recordings (`Color Type` other than `Mono`) are refused as unsupported, as is a
//! `File Format` other than `MRaw`. Photron's trigger time is not read (its headers give only
//! a date and a minute).

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use crate::{Description, FootageError, Format, Frame, FrameSource, Grey, Result, Samples, unpack};

const FORMAT: Format = Format::PhotronMraw;

/// The largest `.cih`/`.cihx` accepted (real ones are 2–20 KB).
const MAX_HEADER_BYTES: u64 = 1 << 20;

/// How the `.mraw` stores one pixel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Packing {
    Bits8,
    Packed12,
    /// Little-endian `u16`; values shifted down by this many bits (effective bits on the
    /// `Higher` side).
    Bits16 {
        shift: u8,
    },
}

/// A Photron recording, its frames read on demand from the `.mraw`.
#[derive(Debug)]
pub struct Mraw<R> {
    mraw: R,
    desc: Description,
    packing: Packing,
    frame_bytes: u64,
    /// The undecoded bytes of the last frame read, reused.
    buf: Vec<u8>,
}

impl Mraw<File> {
    /// Opens a `.cih` or `.cihx` header and the `.mraw` beside it (same name, extension
    /// `.mraw` or `.MRAW`).
    ///
    /// # Errors
    /// A missing file, a corrupt or unsupported header, a `.mraw` too short for the declared
    /// frames ([`FootageError::Truncated`], with the complete frames counted).
    pub fn open(header: &Path) -> Result<Self> {
        let mut f = File::open(header).map_err(|source| FootageError::Open {
            path: header.to_owned(),
            source,
        })?;
        let len = crate::stream_len(&mut f)?;
        if len > MAX_HEADER_BYTES {
            return Err(FootageError::CorruptHeader {
                format: FORMAT,
                detail: format!(
                    "{} is {len} bytes, not a .cih/.cihx header",
                    header.display()
                ),
            });
        }
        let mut text = Vec::new();
        f.read_to_end(&mut text)?;
        let mraw_path = mraw_beside(header);
        let mraw = File::open(&mraw_path).map_err(|source| FootageError::Open {
            path: mraw_path,
            source,
        })?;
        Self::new(&text, mraw)
    }
}

/// The `.mraw` next to a header: the same stem with `.mraw`, or `.MRAW` if only that exists.
fn mraw_beside(header: &Path) -> PathBuf {
    let lower = header.with_extension("mraw");
    if lower.exists() {
        return lower;
    }
    let upper = header.with_extension("MRAW");
    if upper.exists() { upper } else { lower }
}

impl<R: Read + Seek> Mraw<R> {
    /// Reads a recording from its header's bytes (`.cih` text or `.cihx`) and its `.mraw`.
    ///
    /// # Errors
    /// As [`Mraw::open`].
    pub fn new(header: &[u8], mut mraw: R) -> Result<Self> {
        let h = parse_header(header)?;
        let pixels = crate::check_dimensions(h.width, h.height)?;
        let (packing, bit_depth) = match h.color_bit {
            8 => (Packing::Bits8, 8),
            12 => (Packing::Packed12, 12),
            16 => match h.effective_bits {
                Some(e @ 1..=15) => {
                    let shift = if h.effective_high { 16 - e } else { 0 };
                    (Packing::Bits16 { shift }, e)
                }
                _ => (Packing::Bits16 { shift: 0 }, 16),
            },
            other => {
                return Err(FootageError::UnsupportedBitDepth {
                    format: FORMAT,
                    detail: format!("Color Bit {other} (8, 12 and 16 are read)"),
                });
            }
        };
        // The 12-bit stream runs on across frames (pyMRAW unpacks the whole file at once): with
        // an odd pixel count, every other frame would start inside a byte. Real sensors' sizes
        // are even; an odd one is refused rather than misread.
        if packing == Packing::Packed12 && pixels % 2 == 1 {
            return Err(FootageError::UnsupportedEncoding {
                format: FORMAT,
                detail: format!(
                    "12-bit packed frames of an odd pixel count ({} × {})",
                    h.width, h.height
                ),
            });
        }
        let frame_bytes = match packing {
            Packing::Bits8 => pixels,
            Packing::Packed12 => (pixels * 12).div_ceil(8),
            Packing::Bits16 { .. } => pixels * 2,
        };
        let file_bytes = crate::stream_len(&mut mraw)?;
        let readable = file_bytes / frame_bytes;
        if readable < h.frames {
            return Err(FootageError::Truncated {
                format: FORMAT,
                declared: h.frames,
                readable,
            });
        }
        Ok(Mraw {
            mraw,
            desc: Description {
                format: FORMAT,
                frames: h.frames,
                width: h.width as u32,
                height: h.height as u32,
                bit_depth,
                frame_rate_hz: h.frame_rate_hz,
                first_frame: h.start_frame,
                exposure_s: h.exposure_s,
                trigger_time: None,
                grey: Grey::Mono,
            },
            packing,
            frame_bytes,
            buf: Vec::new(),
        })
    }
}

impl<R: Read + Seek> FrameSource for Mraw<R> {
    fn description(&self) -> &Description {
        &self.desc
    }

    fn read_frame(&mut self, index: u64) -> Result<Frame> {
        self.desc.frame_position(index)?;
        let pixels = self.desc.width as usize * self.desc.height as usize;
        self.buf.resize(self.frame_bytes as usize, 0);
        self.mraw.seek(SeekFrom::Start(index * self.frame_bytes))?;
        self.mraw
            .read_exact(&mut self.buf)
            .map_err(|e| changed_under_us(index, e))?;
        let samples = match self.packing {
            Packing::Bits8 => Samples::U8(self.buf.clone()),
            Packing::Packed12 => {
                let mut out = vec![0u16; pixels];
                unpack::unpack12(&self.buf, &mut out);
                Samples::U16(out)
            }
            Packing::Bits16 { shift } => Samples::U16(
                self.buf
                    .chunks_exact(2)
                    .map(|b| u16::from_le_bytes([b[0], b[1]]) >> shift)
                    .collect(),
            ),
        };
        Ok(Frame {
            width: self.desc.width,
            height: self.desc.height,
            bit_depth: self.desc.bit_depth,
            samples,
        })
    }
}

/// A short read of a frame that was complete at open: the file changed since.
fn changed_under_us(index: u64, e: std::io::Error) -> FootageError {
    if e.kind() == std::io::ErrorKind::UnexpectedEof {
        FootageError::CorruptFrame {
            index,
            detail: "the file ended inside the frame (was it truncated since it was opened?)"
                .into(),
        }
    } else {
        e.into()
    }
}

/// The facts of a `.cih` / `.cihx` this reader uses.
#[derive(Debug, Clone, PartialEq)]
struct Header {
    width: u64,
    height: u64,
    frames: u64,
    start_frame: i64,
    color_bit: u64,
    effective_bits: Option<u8>,
    effective_high: bool,
    frame_rate_hz: Option<f64>,
    exposure_s: Option<f64>,
}

/// Parses either header form: `.cihx` if the bytes hold a `<cih>` element, `.cih` text
/// otherwise.
fn parse_header(bytes: &[u8]) -> Result<Header> {
    let fields = match find(bytes, b"<cih>") {
        Some(start) => cihx_fields(bytes, start)?,
        None => cih_fields(bytes),
    };
    let get = |key: &str| fields.iter().find(|(k, _)| k == key).map(|(_, v)| v.trim());
    let need = |key: &str| {
        get(key)
            .filter(|v| !v.is_empty())
            .ok_or_else(|| corrupt(format!("no {key}")))
    };
    let int = |key: &str| -> Result<i64> {
        let v = need(key)?;
        v.parse::<i64>()
            .map_err(|_| corrupt(format!("{key} is {v:?}, not an integer")))
    };
    let uint = |key: &str| -> Result<u64> {
        let v = int(key)?;
        u64::try_from(v).map_err(|_| corrupt(format!("{key} is negative ({v})")))
    };
    let file_format = need("File Format")?;
    if !file_format.eq_ignore_ascii_case("mraw") {
        return Err(FootageError::UnsupportedEncoding {
            format: FORMAT,
            detail: format!("File Format {file_format} (only MRaw is read)"),
        });
    }
    if let Some(kind) = get("Color Type")
        && !kind.eq_ignore_ascii_case("mono")
    {
        return Err(FootageError::UnsupportedEncoding {
            format: FORMAT,
            detail: format!("Color Type {kind} (only Mono recordings are read)"),
        });
    }
    let effective_bits = match get("EffectiveBit Depth") {
        None | Some("") => None,
        Some(v) => Some(
            v.parse::<u8>()
                .map_err(|_| corrupt(format!("EffectiveBit Depth is {v:?}")))?,
        ),
    };
    let effective_high = get("EffectiveBit Side").is_some_and(|s| s.eq_ignore_ascii_case("higher"));
    let frame_rate_hz = get("Record Rate(fps)")
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|r| r.is_finite() && *r > 0.0);
    let exposure_ns = get("Shutter Type2(nsec)")
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|ns| ns.is_finite() && *ns > 0.0);
    let exposure_s = exposure_ns
        .map(|ns| ns / 1e9)
        .or_else(|| get("Shutter Speed(s)").and_then(parse_shutter));
    Ok(Header {
        width: uint("Image Width")?,
        height: uint("Image Height")?,
        frames: uint("Total Frame")?,
        start_frame: match get("Start Frame") {
            None | Some("") => 0,
            Some(_) => int("Start Frame")?,
        },
        color_bit: uint("Color Bit")?,
        effective_bits,
        effective_high,
        frame_rate_hz,
        exposure_s,
    })
}

/// `1/200000` or `0.000005` seconds.
fn parse_shutter(v: &str) -> Option<f64> {
    let s = match v.split_once('/') {
        Some((n, d)) => n.trim().parse::<f64>().ok()? / d.trim().parse::<f64>().ok()?,
        None => v.parse::<f64>().ok()?,
    };
    (s.is_finite() && s > 0.0).then_some(s)
}

fn corrupt(detail: String) -> FootageError {
    FootageError::CorruptHeader {
        format: FORMAT,
        detail,
    }
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

/// `.cih` text: `Key : Value` lines (split at the first colon; some keys have no space before
/// it, and values such as times contain colons). Non-UTF-8 bytes (Japanese comments in
/// Shift-JIS) are replaced, which the numeric fields never contain.
fn cih_fields(bytes: &[u8]) -> Vec<(String, String)> {
    String::from_utf8_lossy(bytes)
        .lines()
        .filter_map(|line| {
            let (k, v) = line.split_once(':')?;
            Some((k.trim().to_owned(), v.trim().to_owned()))
        })
        .collect()
}

/// `.cihx`: the XML from `<cih>` to `</cih>`, its facts under the `.cih` keys.
fn cihx_fields(bytes: &[u8], start: usize) -> Result<Vec<(String, String)>> {
    let end = find(&bytes[start..], b"</cih>")
        .map(|e| start + e + b"</cih>".len())
        .ok_or_else(|| corrupt("the XML has no </cih>".into()))?;
    let xml = String::from_utf8_lossy(&bytes[start..end]);
    let doc = roxmltree::Document::parse(&xml).map_err(|e| corrupt(format!("XML: {e}")))?;
    let at = |path: &[&str]| -> Option<String> {
        let mut node = doc.root_element();
        for name in path {
            node = node.children().find(|n| n.has_tag_name(*name))?;
        }
        Some(node.text().unwrap_or("").trim().to_owned())
    };
    const MAP: [(&str, &[&str]); 12] = [
        ("Image Width", &["imageDataInfo", "resolution", "width"]),
        ("Image Height", &["imageDataInfo", "resolution", "height"]),
        ("Color Type", &["imageDataInfo", "colorInfo", "type"]),
        ("Color Bit", &["imageDataInfo", "colorInfo", "bit"]),
        (
            "EffectiveBit Depth",
            &["imageDataInfo", "effectiveBit", "depth"],
        ),
        (
            "EffectiveBit Side",
            &["imageDataInfo", "effectiveBit", "side"],
        ),
        ("Total Frame", &["frameInfo", "totalFrame"]),
        ("Start Frame", &["frameInfo", "startFrame"]),
        ("Record Rate(fps)", &["recordInfo", "recordRate"]),
        ("Shutter Speed(s)", &["recordInfo", "shutterSpeed"]),
        ("Shutter Type2(nsec)", &["recordInfo", "shutterSpeedNsec"]),
        ("File Format", &["imageFileInfo", "fileFormat"]),
    ];
    Ok(MAP
        .iter()
        .filter_map(|(key, path)| {
            let mut v = at(path)?;
            // In the XML the shutter speed is the denominator: 200000 means 1/200000 s.
            if *key == "Shutter Speed(s)" && !v.contains('/') {
                v = format!("1/{v}");
            }
            Some(((*key).to_owned(), v))
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cih_text_fields() {
        let h = parse_header(
            b"#Camera Information Header\nTime : 00:11\nRecord Rate(fps) : 60000\n\
              Shutter Speed(s) : 1/800000\nTotal Frame : 12\nStart Frame : -49300\n\
              Image Width : 896\nImage Height : 368\nColor Type : Mono\nColor Bit : 16\n\
              File Format : MRaw\nEffectiveBit Depth : 12\nEffectiveBit Side : Lower\n\
              Partition Number: 1\n",
        )
        .unwrap();
        assert_eq!(
            (h.width, h.height, h.frames, h.start_frame),
            (896, 368, 12, -49300)
        );
        assert_eq!(h.frame_rate_hz, Some(60000.0));
        assert_eq!(h.exposure_s, Some(1.0 / 800000.0));
        assert_eq!((h.color_bit, h.effective_bits), (16, Some(12)));
    }

    #[test]
    fn shutter_forms() {
        assert_eq!(parse_shutter("1/200000"), Some(5e-6));
        assert_eq!(parse_shutter("0.5"), Some(0.5));
        assert_eq!(parse_shutter("1/0"), None);
    }
}
