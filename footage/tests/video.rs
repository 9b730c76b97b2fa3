//! Videos made by the `ffmpeg` command from known frames, read back frame-exactly in any
//! order: lossless grey (FFV1, 8 and 10 bit) exactly, and an MPEG-4 Part 2 file with key
//! frames every 6 frames and B-frames identically to its sequential decode.
//!
//! Skipped, with a message, where `ffmpeg` is not installed, unless `NODUS_REQUIRE_FFMPEG` is
//! set (as `.ci/run` does), where a missing `ffmpeg` fails.
#![cfg(feature = "video")]

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use nodus_footage::video::Video;
use nodus_footage::{Format, Frame, FrameSource, Grey, Samples};

const W: u32 = 64;
const H: u32 = 48;
const N: u32 = 20;

/// Frame `i`: a diagonal ramp lifted by 12 per frame, so neighbours differ everywhere.
fn source(i: u32, x: u32, y: u32) -> u16 {
    (i * 12 + (x + 2 * y) % 16) as u16
}

fn has_ffmpeg() -> bool {
    let found = Command::new("ffmpeg")
        .arg("-version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !found {
        assert!(
            std::env::var_os("NODUS_REQUIRE_FFMPEG").is_none(),
            "NODUS_REQUIRE_FFMPEG is set but `ffmpeg` is not installed"
        );
        eprintln!("SKIPPED: `ffmpeg` is not installed (apt package ffmpeg)");
    }
    found
}

/// Encodes the source frames (raw `pix_fmt`, 16-bit little-endian if `wide`) with `codec_args`
/// into `dir/name`.
fn encode(dir: &Path, name: &str, pix_fmt: &str, wide: bool, codec_args: &[&str]) -> PathBuf {
    let out = dir.join(name);
    let mut child = Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-f", "rawvideo", "-pix_fmt", pix_fmt])
        .args(["-s", &format!("{W}x{H}"), "-r", "25", "-i", "-"])
        .args(codec_args)
        .arg(&out)
        .stdin(Stdio::piped())
        .spawn()
        .expect("run ffmpeg");
    let mut raw = Vec::new();
    for i in 0..N {
        for y in 0..H {
            for x in 0..W {
                let v = source(i, x, y);
                if wide {
                    raw.extend_from_slice(&(v * 4).to_le_bytes());
                } else {
                    raw.push(v as u8);
                }
            }
        }
    }
    child.stdin.take().unwrap().write_all(&raw).unwrap();
    assert!(child.wait().unwrap().success(), "ffmpeg failed for {name}");
    out
}

fn values(f: &Frame) -> Vec<u16> {
    match &f.samples {
        Samples::U8(s) => s.iter().map(|&v| u16::from(v)).collect(),
        Samples::U16(s) => s.clone(),
    }
}

/// Reads every frame sequentially, then in a scrambled order, and checks both agree.
fn read_both_ways(v: &mut Video) -> Vec<Vec<u16>> {
    let n = v.description().frames;
    let seq: Vec<Vec<u16>> = (0..n).map(|i| values(&v.read_frame(i).unwrap())).collect();
    for k in 0..n {
        let i = (k * 7 + 5) % n;
        assert_eq!(
            values(&v.read_frame(i).unwrap()),
            seq[i as usize],
            "frame {i}"
        );
    }
    seq
}

/// FFV1 grey in AVI, lossless: every frame is the source, in any order.
#[test]
fn lossless_grey_avi_is_exact() {
    if !has_ffmpeg() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let path = encode(
        dir.path(),
        "g.avi",
        "gray",
        false,
        &["-c:v", "ffv1", "-pix_fmt", "gray"],
    );
    let mut v = Video::open(&path).unwrap();
    let d = v.description().clone();
    assert_eq!((d.format, d.grey), (Format::Video, Grey::Luma));
    assert_eq!(
        (d.frames, d.width, d.height, d.bit_depth),
        (N as u64, W, H, 8)
    );
    assert_eq!((d.frame_rate_hz, d.first_frame), (Some(25.0), 0));
    let frames = read_both_ways(&mut v);
    for (i, f) in frames.iter().enumerate() {
        let want: Vec<u16> = (0..W * H).map(|p| source(i as u32, p % W, p / W)).collect();
        assert_eq!(f, &want, "frame {i}");
    }
}

/// 10-bit FFV1 in Matroska: `u16` samples with the recorded values (the source × 4, up to
/// 1020), not rescaled to 16 bits.
#[test]
fn ten_bit_mkv_keeps_recorded_values() {
    if !has_ffmpeg() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let path = encode(dir.path(), "g10.mkv", "gray10le", true, &["-c:v", "ffv1"]);
    let mut v = nodus_footage::open(&path).unwrap();
    assert_eq!(v.description().bit_depth, 10);
    let f = v.read_frame(N as u64 - 1).unwrap();
    assert!(matches!(f.samples, Samples::U16(_)));
    for y in 0..H {
        for x in 0..W {
            assert_eq!(f.get(x, y), source(N - 1, x, y) * 4);
        }
    }
}

/// MPEG-4 with a key frame every 6 frames and 2 B-frames, in MP4 and MOV: random access gives the
/// sequential decode's frames, and each frame is its source (mean luma rises frame by frame).
#[test]
fn long_gop_mp4_seeks_frame_exactly() {
    if !has_ffmpeg() {
        return;
    }
    for name in ["lossy.mp4", "lossy.mov"] {
        long_gop(name);
    }
}

fn long_gop(name: &str) {
    let dir = tempfile::tempdir().unwrap();
    let path = encode(
        dir.path(),
        name,
        "gray",
        false,
        &[
            "-c:v", "mpeg4", "-q:v", "2", "-g", "6", "-bf", "2", "-pix_fmt", "yuv420p",
        ],
    );
    let mut v = nodus_footage::open(&path).unwrap();
    assert_eq!(v.description().frames, N as u64);
    let n = v.description().frames;
    let seq: Vec<Vec<u16>> = (0..n).map(|i| values(&v.read_frame(i).unwrap())).collect();
    for k in 0..n {
        let i = (k * 7 + 5) % n;
        assert_eq!(
            values(&v.read_frame(i).unwrap()),
            seq[i as usize],
            "{name} frame {i}"
        );
    }
    let means: Vec<f64> = seq
        .iter()
        .map(|f| f.iter().map(|&x| f64::from(x)).sum::<f64>() / f.len() as f64)
        .collect();
    for i in 1..means.len() {
        assert!(means[i] > means[i - 1] + 5.0, "means {means:?}");
    }
}

/// A file FFmpeg cannot read is FFmpeg's error, not a panic.
#[test]
fn garbage_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("junk.mp4");
    std::fs::write(&path, b"this is not a video").unwrap();
    assert!(Video::open(&path).is_err());
}
