//! Camera profiles: easyWand6 / Argus `*profile.txt`, one space-separated row per camera with
//! 12 columns `camNum f width height cx cy AR k1 k2 p1 p2 k3` (docs/method.md, "File formats").
//! The pixel convention of (cx, cy) is the profile's own (Argus: 0-based, upper-left).

use super::{FormatError, FormatErrorKind};
use crate::distortion::CameraProfile;

/// Columns in a pinhole + Brown–Conrady profile (13 is CMei, more is Scaramuzza: not supported).
pub const PROFILE_COLUMNS: usize = 12;

/// Reads every non-blank line as one camera's profile.
///
/// # Errors
/// A line without exactly 12 numeric fields (naming line and column), or a non-positive focal
/// length or size.
pub fn parse_profiles(text: &str) -> Result<Vec<CameraProfile>, FormatError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.is_empty() {
            continue;
        }
        if fields.len() != PROFILE_COLUMNS {
            return Err(FormatError::new(
                line_no,
                fields.len().min(PROFILE_COLUMNS) + 1,
                FormatErrorKind::FieldCount {
                    expected: PROFILE_COLUMNS,
                    found: fields.len(),
                },
            ));
        }
        let mut v = [0.0; PROFILE_COLUMNS];
        for (k, f) in fields.iter().enumerate() {
            v[k] = f
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    FormatError::new(
                        line_no,
                        k + 1,
                        FormatErrorKind::NotANumber {
                            text: (*f).to_owned(),
                        },
                    )
                })?;
        }
        for k in [1, 2, 3, 6] {
            if v[k] <= 0.0 {
                return Err(FormatError::new(
                    line_no,
                    k + 1,
                    FormatErrorKind::NotANumber {
                        text: format!("{} (must be > 0)", fields[k]),
                    },
                ));
            }
        }
        out.push(CameraProfile {
            camera: v[0] as u32,
            focal_px: v[1],
            width_px: v[2],
            height_px: v[3],
            cx_px: v[4],
            cy_px: v[5],
            aspect_ratio: v[6],
            k1: v[7],
            k2: v[8],
            p1: v[9],
            p2: v[10],
            k3: v[11],
        });
    }
    Ok(out)
}

/// Writes one line per profile, space-separated, exact decimals.
pub fn write_profiles(profiles: &[CameraProfile]) -> String {
    let mut out = String::new();
    for p in profiles {
        let vals = [
            p.focal_px,
            p.width_px,
            p.height_px,
            p.cx_px,
            p.cy_px,
            p.aspect_ratio,
            p.k1,
            p.k2,
            p.p1,
            p.p2,
            p.k3,
        ];
        out.push_str(&p.camera.to_string());
        for v in vals {
            out.push(' ');
            super::push_exact(&mut out, v);
        }
        out.push('\n');
    }
    out
}
