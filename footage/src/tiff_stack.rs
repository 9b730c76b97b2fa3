//! Multi-page TIFF stacks: one grey page per frame, all of the same size and depth.
//!
//! # Layout
//! TIFF 6.0 (Adobe, 1992): a chain of image file directories (IFDs), one per page, each
//! pointing at its strips or tiles. Decoding is the `tiff` crate's (image-rs); opening walks
//! the IFD chain once (reading directories only, never pixels), so page *i* is then one seek
//! to its directory and the decode of that page. The `tiff` crate's default limits bound the
//! memory of a page and of each directory value.
//!
//! Pages must be 8- or 16-bit grey (`PhotometricInterpretation` BlackIsZero or WhiteIsZero,
//! one sample per pixel); `bit_depth` is the stored `BitsPerSample`. TIFF has no frame rate
//! or camera frame number: `frame_rate_hz` is `None` and `first_frame` 0.

use std::io::{Read, Seek};

use tiff::ColorType;
use tiff::decoder::{Decoder, DecodingResult};

use crate::{Description, FootageError, Format, Frame, FrameSource, Grey, Result, Samples};

const FORMAT: Format = Format::TiffStack;

/// A multi-page TIFF, its pages decoded on demand.
pub struct TiffStack<R: Read + Seek> {
    decoder: Decoder<R>,
    desc: Description,
}

impl<R: Read + Seek> std::fmt::Debug for TiffStack<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TiffStack")
            .field("desc", &self.desc)
            .finish()
    }
}

fn page_kind<R: Read + Seek>(d: &mut Decoder<R>, page: u64) -> Result<(u32, u32, u8)> {
    let (w, h) = d.dimensions()?;
    crate::check_dimensions(u64::from(w), u64::from(h))?;
    match d.colortype()? {
        ColorType::Gray(bits @ (8 | 16)) => Ok((w, h, bits)),
        ColorType::Gray(bits) => Err(FootageError::UnsupportedBitDepth {
            format: FORMAT,
            detail: format!("page {page} is {bits}-bit grey (8 and 16 are read)"),
        }),
        other => Err(FootageError::UnsupportedEncoding {
            format: FORMAT,
            detail: format!("page {page} is {other:?}, not grey"),
        }),
    }
}

impl<R: Read + Seek> TiffStack<R> {
    /// Opens a TIFF and indexes its pages.
    ///
    /// # Errors
    /// The `tiff` crate's errors ([`FootageError::Tiff`]: not a TIFF, corrupt directories,
    /// unsupported compression); pages that are not 8/16-bit grey; pages whose size or depth
    /// differ from the first page's ([`FootageError::CorruptHeader`]).
    pub fn new(r: R) -> Result<Self> {
        let mut decoder = Decoder::new(r)?;
        let (width, height, bits) = page_kind(&mut decoder, 0)?;
        let mut frames = 1u64;
        while decoder.more_images() {
            decoder.next_image()?;
            let kind = page_kind(&mut decoder, frames)?;
            if kind != (width, height, bits) {
                return Err(FootageError::CorruptHeader {
                    format: FORMAT,
                    detail: format!(
                        "page {frames} is {} × {} px at {} bits, page 0 {width} × {height} px at {bits} bits",
                        kind.0, kind.1, kind.2
                    ),
                });
            }
            frames += 1;
        }
        Ok(TiffStack {
            decoder,
            desc: Description {
                format: FORMAT,
                frames,
                width,
                height,
                bit_depth: bits,
                frame_rate_hz: None,
                first_frame: 0,
                exposure_s: None,
                trigger_time: None,
                grey: Grey::Mono,
            },
        })
    }
}

impl<R: Read + Seek> FrameSource for TiffStack<R> {
    fn description(&self) -> &Description {
        &self.desc
    }

    fn read_frame(&mut self, index: u64) -> Result<Frame> {
        let i = self.desc.frame_position(index)?;
        self.decoder.seek_to_image(i)?;
        let samples = match self.decoder.read_image()? {
            DecodingResult::U8(v) => Samples::U8(v),
            DecodingResult::U16(v) => Samples::U16(v),
            _ => {
                return Err(FootageError::CorruptFrame {
                    index,
                    detail: "decoded to a sample type other than u8 or u16".into(),
                });
            }
        };
        Ok(Frame {
            width: self.desc.width,
            height: self.desc.height,
            bit_depth: self.desc.bit_depth,
            samples,
        })
    }
}
