//! Video files (AVI, MP4, MOV, MKV and whatever else FFmpeg demuxes) through FFmpeg's own
//! libraries (`libavformat`, `libavcodec`, `libswscale`, by the `ffmpeg-next` binding). Built
//! with the `video` feature; the machine needs FFmpeg's development files (Debian:
//! `libavcodec-dev libavformat-dev libavutil-dev libswscale-dev`, plus `libclang-dev` and
//! `pkg-config` for the binding's bindgen).
//!
//! # Frame-exact seeking
//! Opening demuxes every packet of the best video stream once, without decoding, and keeps
//! its presentation timestamps (PTS) sorted: frame *i* is the packet with the *i*-th smallest
//! PTS (so B-frame reordering does not matter), and `frames` is exact, not estimated from the
//! duration; the key frames' PTS and decoding timestamps (DTS) are kept too. Reading frame *i*
//! seeks the demuxer to the DTS of the last key frame shown at or before that PTS (FFmpeg's
//! `avformat_seek_file` with it as the upper bound: demuxers such as MP4's seek by DTS, which
//! B-frames put before the PTS), flushes the decoder and decodes forward until the frame of
//! that PTS comes out; if the first frame out is already past it, the key frame before is
//! tried, back to the first. Reading the next frame after the last one continues decoding
//! without a seek.
//!
//! # What is returned
//! For planar YUV and grey pixel formats (what cameras and encoders write), the luma plane
//! as stored: 8-bit formats give `u8`, deeper ones (`yuv420p10le`, `gray12le`, …) `u16`
//! with the recorded values; limited-range luma stays in 16–235 (not stretched). Other pixel
//! formats (RGB, packed YUV, palettes) are converted to 8-bit grey by libswscale. `first_frame`
//! is 0; exposure and trigger time are unknown.

use std::path::Path;

use ffmpeg::format::Pixel;
use ffmpeg::media::Type;
use ffmpeg::software::scaling;
use ffmpeg_next as ffmpeg;

use crate::{Description, FootageError, Format, Frame, FrameSource, Grey, Result, Samples};

const FORMAT: Format = Format::Video;

/// `AVPixFmtDescriptor.flags` bits (libavutil/pixdesc.h).
const FLAG_BE: u64 = 1 << 0;
const FLAG_PAL: u64 = 1 << 1;
const FLAG_RGB: u64 = 1 << 5;

fn video_err(e: ffmpeg::Error) -> FootageError {
    FootageError::Video(e.to_string())
}

/// How a decoded frame becomes grey.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Luma {
    /// Plane 0 is luma, one byte per sample.
    Plane8,
    /// Plane 0 is luma, little-endian `u16` samples of `depth` bits.
    Plane16,
    /// Anything else: libswscale to GRAY8.
    Scale,
}

/// Reads the pixel format's descriptor: where its first component lies and how deep it is.
fn luma_of(format: Pixel) -> Result<(Luma, u8)> {
    let desc = format
        .descriptor()
        .ok_or_else(|| FootageError::UnsupportedEncoding {
            format: FORMAT,
            detail: format!("pixel format {format:?} has no descriptor"),
        })?;
    // SAFETY: `av_pix_fmt_desc_get` returns a pointer to FFmpeg's static, immutable table of
    // descriptors, valid for the program's lifetime; `descriptor()` checked it is not null.
    let (flags, plane, step, depth) = unsafe {
        let d = &*desc.as_ptr();
        let c = d.comp[0];
        (d.flags, c.plane, c.step, c.depth)
    };
    let yuv_or_grey = flags & (FLAG_RGB | FLAG_PAL) == 0 && plane == 0;
    Ok(match (yuv_or_grey, step, depth) {
        (true, 1, 8) => (Luma::Plane8, 8),
        (true, 2, 9..=16) if flags & FLAG_BE == 0 => (Luma::Plane16, depth as u8),
        _ => (Luma::Scale, 8),
    })
}

/// A key frame's presentation and decoding timestamps (stream time base).
#[derive(Debug, Clone, Copy)]
struct KeyFrame {
    pts: i64,
    dts: i64,
}

/// Why decoding forward did not give the frame.
enum Miss {
    /// The first frame out was already past the target: the seek landed too late (a demuxer
    /// that seeks by decoding timestamps, B-frames shown before their key frame).
    Passed,
    Failed(FootageError),
}

impl From<ffmpeg::Error> for Miss {
    fn from(e: ffmpeg::Error) -> Self {
        Miss::Failed(video_err(e))
    }
}

impl From<FootageError> for Miss {
    fn from(e: FootageError) -> Self {
        Miss::Failed(e)
    }
}

/// A video's best video stream, its frames decoded on demand.
pub struct Video {
    input: ffmpeg::format::context::Input,
    decoder: ffmpeg::decoder::Video,
    stream: usize,
    time_base: ffmpeg::Rational,
    /// Every frame's PTS, ascending: frame `i` has `pts[i]`.
    pts: Vec<i64>,
    /// The key frames, by ascending PTS.
    keys: Vec<KeyFrame>,
    luma: Luma,
    desc: Description,
    /// The last frame returned, so that the next one is decoded without seeking.
    last: Option<u64>,
}

impl std::fmt::Debug for Video {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Video").field("desc", &self.desc).finish()
    }
}

impl Video {
    /// Opens a video file and indexes its frames (one pass over its packets, no decoding).
    ///
    /// # Errors
    /// [`FootageError::Video`] when FFmpeg cannot open or demux it;
    /// [`FootageError::UnsupportedEncoding`] when it has no video stream, FFmpeg has no
    /// decoder for it, or its packets carry no timestamps; [`FootageError::AbsurdDimensions`].
    pub fn open(path: &Path) -> Result<Self> {
        ffmpeg::init().map_err(video_err)?;
        let mut input = ffmpeg::format::input(path).map_err(video_err)?;
        let (stream, time_base, rate, params) = {
            let s = input.streams().best(Type::Video).ok_or_else(|| {
                FootageError::UnsupportedEncoding {
                    format: FORMAT,
                    detail: "no video stream".into(),
                }
            })?;
            (s.index(), s.time_base(), s.avg_frame_rate(), s.parameters())
        };
        let ctx = ffmpeg::codec::Context::from_parameters(params).map_err(video_err)?;
        let decoder = ctx
            .decoder()
            .video()
            .map_err(|e| FootageError::UnsupportedEncoding {
                format: FORMAT,
                detail: format!("no decoder for this codec ({e})"),
            })?;
        let (width, height) = (decoder.width(), decoder.height());
        crate::check_dimensions(u64::from(width), u64::from(height))?;
        let (luma, bit_depth) = luma_of(decoder.format())?;

        let mut pts = Vec::new();
        let mut keys = Vec::new();
        for (s, packet) in input.packets() {
            if s.index() != stream {
                continue;
            }
            let t =
                packet
                    .pts()
                    .or(packet.dts())
                    .ok_or_else(|| FootageError::UnsupportedEncoding {
                        format: FORMAT,
                        detail: "video packets without timestamps cannot be indexed".into(),
                    })?;
            pts.push(t);
            if packet.is_key() {
                keys.push(KeyFrame {
                    pts: t,
                    dts: packet.dts().unwrap_or(t),
                });
            }
        }
        pts.sort_unstable();
        pts.dedup();
        keys.sort_unstable_by_key(|k| k.pts);
        let frame_rate_hz = (rate.denominator() != 0 && rate.numerator() > 0)
            .then(|| f64::from(rate.numerator()) / f64::from(rate.denominator()));
        Ok(Video {
            input,
            decoder,
            stream,
            time_base,
            desc: Description {
                format: FORMAT,
                frames: pts.len() as u64,
                width,
                height,
                bit_depth,
                frame_rate_hz,
                first_frame: 0,
                exposure_s: None,
                trigger_time: None,
                grey: if luma == Luma::Scale {
                    Grey::Converted
                } else {
                    Grey::Luma
                },
            },
            pts,
            keys,
            luma,
            last: None,
        })
    }

    /// Seeks the demuxer to the last key frame at or before `ts` (stream time base; FFmpeg's
    /// `avformat_seek_file` with `ts` as its upper bound) and flushes the decoder. `ts` is
    /// rounded down into `AV_TIME_BASE` units, so the key frame found is never after it.
    fn seek_to(&mut self, ts: i64) -> Result<()> {
        let (num, den) = (
            i128::from(self.time_base.numerator()),
            i128::from(self.time_base.denominator()),
        );
        // AV_TIME_BASE (libavutil/avutil.h): microseconds.
        let us = (i128::from(ts) * num * 1_000_000).div_euclid(den.max(1));
        let us = i64::try_from(us).unwrap_or(i64::MAX);
        // ffmpeg-next passes `..us`'s end as avformat_seek_file's inclusive max_ts.
        self.input.seek(us, ..us).map_err(video_err)?;
        self.decoder.flush();
        Ok(())
    }

    /// Seeks before the frame of PTS `target` and decodes forward to it. The seek goes to the
    /// decoding time of the last key frame shown at or before the target; should decoding
    /// still start past the target (a demuxer that lands on a later key frame), it tries the
    /// key frame before, and so on back to the first.
    fn seek_and_decode(&mut self, index: u64, target: i64) -> Result<ffmpeg::frame::Video> {
        let before = self.keys.partition_point(|k| k.pts <= target);
        for k in (0..before).rev() {
            self.seek_to(self.keys[k].dts)?;
            match self.decode_until(target) {
                Ok(f) => return Ok(f),
                Err(Miss::Passed) => continue,
                Err(Miss::Failed(e)) => return Err(e),
            }
        }
        // No key frame at or before it (or every one landed late): from the start.
        // (The key frame nearest time 0, with no bound either side: the first.)
        self.input.seek(0, ..).map_err(video_err)?;
        self.decoder.flush();
        self.decode_until(target).map_err(|m| match m {
            Miss::Passed => FootageError::CorruptFrame {
                index,
                detail: format!("no seek reaches the frame of PTS {target}"),
            },
            Miss::Failed(e) => e,
        })
    }

    /// Decodes forward until the frame of PTS `target` comes out.
    fn decode_until(&mut self, target: i64) -> Result<ffmpeg::frame::Video, Miss> {
        let mut frame = ffmpeg::frame::Video::empty();
        let mut eof = false;
        loop {
            while self.decoder.receive_frame(&mut frame).is_ok() {
                match frame.timestamp().or(frame.pts()) {
                    Some(t) if t == target => return Ok(frame),
                    Some(t) if t > target => return Err(Miss::Passed),
                    _ => {}
                }
            }
            if eof {
                return Err(Miss::Passed);
            }
            let mut sent = false;
            for (s, packet) in self.input.packets() {
                if s.index() == self.stream {
                    self.decoder.send_packet(&packet)?;
                    sent = true;
                    break;
                }
            }
            if !sent {
                self.decoder.send_eof()?;
                eof = true;
            }
        }
    }

    fn grey(&self, frame: &ffmpeg::frame::Video) -> Result<Samples> {
        let (w, h) = (self.desc.width as usize, self.desc.height as usize);
        if (frame.width() as usize, frame.height() as usize) != (w, h) {
            return Err(FootageError::UnsupportedEncoding {
                format: FORMAT,
                detail: "the frame size changes within the stream".into(),
            });
        }
        let rows = |frame: &ffmpeg::frame::Video, bytes_per_row: usize| -> Vec<u8> {
            let stride = frame.stride(0);
            let data = frame.data(0);
            let mut out = Vec::with_capacity(bytes_per_row * h);
            for r in 0..h {
                out.extend_from_slice(&data[r * stride..r * stride + bytes_per_row]);
            }
            out
        };
        Ok(match self.luma {
            Luma::Plane8 if frame.format() == self.decoder.format() => Samples::U8(rows(frame, w)),
            Luma::Plane16 if frame.format() == self.decoder.format() => Samples::U16(
                rows(frame, 2 * w)
                    .chunks_exact(2)
                    .map(|b| u16::from_le_bytes([b[0], b[1]]))
                    .collect(),
            ),
            _ => {
                let mut scaler = scaling::Context::get(
                    frame.format(),
                    frame.width(),
                    frame.height(),
                    Pixel::GRAY8,
                    frame.width(),
                    frame.height(),
                    scaling::Flags::POINT,
                )
                .map_err(video_err)?;
                let mut grey = ffmpeg::frame::Video::empty();
                scaler.run(frame, &mut grey).map_err(video_err)?;
                Samples::U8(rows(&grey, w))
            }
        })
    }
}

impl FrameSource for Video {
    fn description(&self) -> &Description {
        &self.desc
    }

    fn read_frame(&mut self, index: u64) -> Result<Frame> {
        let i = self.desc.frame_position(index)?;
        let target = self.pts[i];
        let next = self.last.is_some_and(|l| l + 1 == index);
        self.last = None;
        let frame = match next {
            // The next frame: go on decoding from where the last one came out.
            true => match self.decode_until(target) {
                Ok(f) => f,
                Err(Miss::Failed(e)) => return Err(e),
                Err(Miss::Passed) => self.seek_and_decode(index, target)?,
            },
            false => self.seek_and_decode(index, target)?,
        };
        let samples = self.grey(&frame)?;
        self.last = Some(index);
        Ok(Frame {
            width: self.desc.width,
            height: self.desc.height,
            bit_depth: self.desc.bit_depth,
            samples,
        })
    }
}
