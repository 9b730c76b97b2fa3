//! `nodus footage info` and `nodus footage frame` on a small Photron recording written here
//! (`.cih` text, 16-bit container with 12 effective bits): the printed JSON, the PNG's
//! recorded values (not rescaled), and the error of a truncated `.mraw`.

use std::path::Path;
use std::process::{Command, Output};

use crate::support::nodus_bin;

pub(crate) const W: u32 = 6;
pub(crate) const H: u32 = 4;

/// Frame `f`'s value at (x, y); frame 2's last pixel is the 12-bit maximum.
pub(crate) fn value(f: u32, x: u32, y: u32) -> u16 {
    if f == 2 && x == W - 1 && y == H - 1 {
        4095
    } else {
        (f * 1000 + y * W + x * 150) as u16
    }
}

pub(crate) fn write_recording(
    dir: &Path,
    frames_declared: u32,
    frames_written: u32,
) -> std::path::PathBuf {
    let cih = dir.join("clip.cih");
    std::fs::write(
        &cih,
        format!(
            "#Camera Information Header\nRecord Rate(fps) : 5000\nShutter Speed(s) : 1/10000\n\
             Total Frame : {frames_declared}\nStart Frame : -2\nImage Width : {W}\n\
             Image Height : {H}\nColor Type : Mono\nColor Bit : 16\nFile Format : MRaw\n\
             EffectiveBit Depth : 12\nEffectiveBit Side : Lower\n"
        ),
    )
    .unwrap();
    let mut mraw = Vec::new();
    for f in 0..frames_written {
        for y in 0..H {
            for x in 0..W {
                mraw.extend_from_slice(&value(f, x, y).to_le_bytes());
            }
        }
    }
    std::fs::write(dir.join("clip.mraw"), mraw).unwrap();
    cih
}

fn nodus(args: &[&std::ffi::OsStr]) -> Output {
    Command::new(nodus_bin()).args(args).output().unwrap()
}

/// `info` prints the header's facts; `frame --index 2` writes a 16-bit grey PNG whose
/// samples are the recorded 12-bit values (4095 stays 4095); an index past the end fails.
#[test]
fn footage_info_and_frame() {
    let dir = tempfile::tempdir().unwrap();
    let cih = write_recording(dir.path(), 3, 3);
    let out = nodus(&["footage".as_ref(), "info".as_ref(), cih.as_os_str()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let info: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(info["format"], "photron-mraw");
    assert_eq!(info["frames"], 3);
    assert_eq!(
        (info["width"].as_u64(), info["height"].as_u64()),
        (Some(6), Some(4))
    );
    assert_eq!(info["bit_depth"], 12);
    assert_eq!(info["frame_rate_hz"], 5000.0);
    assert_eq!(info["first_frame"], -2);

    let png = dir.path().join("f2.png");
    let out = nodus(&[
        "footage".as_ref(),
        "frame".as_ref(),
        cih.as_os_str(),
        "--index".as_ref(),
        "2".as_ref(),
        "--out".as_ref(),
        png.as_os_str(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let img = image::open(&png).unwrap();
    let image::DynamicImage::ImageLuma16(img) = img else {
        panic!("not a 16-bit grey PNG: {:?}", img.color());
    };
    for y in 0..H {
        for x in 0..W {
            assert_eq!(img.get_pixel(x, y).0[0], value(2, x, y), "({x}, {y})");
        }
    }

    let out = nodus(&[
        "footage".as_ref(),
        "frame".as_ref(),
        cih.as_os_str(),
        "--index".as_ref(),
        "3".as_ref(),
        "--out".as_ref(),
        dir.path().join("none.png").as_os_str(),
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("does not exist"));
    assert!(!dir.path().join("none.png").exists());
}

/// A `.mraw` holding two of the three frames its header declares: `info` fails and says how
/// many frames are complete.
#[test]
fn footage_info_of_a_truncated_recording() {
    let dir = tempfile::tempdir().unwrap();
    let cih = write_recording(dir.path(), 3, 2);
    let out = nodus(&["footage".as_ref(), "info".as_ref(), cih.as_os_str()]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("truncated") && err.contains("only the first 2"),
        "{err}"
    );
}
