//! Calibration input: the known points of the calibration object and their clicks per camera.
//!
//! - Rig ("spec") CSV, as DLTcal8 reads it: one header row, then X, Y, Z per point, mm.
//! - Calibration clicks, DLTcal8's `xypts` layout: header `cam1_X,cam1_Y,cam2_X,…`, one row per
//!   rig point in the rig's order, px, `NaN` where a camera did not see the point.
//!
//! # References
//! docs/method.md, "File formats"; DLTcal8.m (`dlmread(specfile, ',', 1, 0)`, case 5 output).

use nalgebra::{Vector2, Vector3};

use super::{FormatError, FormatErrorKind, Table, push_fixed6, read_csv, write_csv};

/// Reads a rig CSV: a header row, then three columns X, Y, Z in mm. Values are returned as
/// written (NaN included); [`crate::calibrate::calibrate`] rejects non-finite ones.
///
/// # Errors
/// Not three columns, a non-numeric field, a ragged row, or no points.
pub fn parse_rig(text: &str) -> Result<Vec<Vector3<f64>>, FormatError> {
    let (names, t) = read_csv(text, true)?;
    if names.len() != 3 {
        return Err(FormatError::new(
            1,
            0,
            FormatErrorKind::Header {
                text: names.join(","),
                reason: format!(
                    "a rig file has 3 columns (X, Y, Z in mm), found {}",
                    names.len()
                ),
            },
        ));
    }
    if t.rows == 0 {
        return Err(FormatError::new(
            2,
            0,
            FormatErrorKind::Missing {
                what: "no rig points".into(),
            },
        ));
    }
    Ok((0..t.rows)
        .map(|r| Vector3::new(t.get(r, 0), t.get(r, 1), t.get(r, 2)))
        .collect())
}

/// Reads calibration clicks: 2 columns per camera, one row per rig point. Returns `pts[cam][i]`,
/// `None` where both coordinates are NaN; a half-NaN click is kept (as a NaN coordinate) for the
/// calibration to reject by name.
///
/// # Errors
/// An odd number of columns, a header not of the form `camK_X`/`camK_Y` in camera order, a
/// non-numeric field or a ragged row.
pub fn parse_calibration_points(text: &str) -> Result<Vec<Vec<Option<Vector2<f64>>>>, FormatError> {
    let (names, t) = read_csv(text, true)?;
    if names.is_empty() || names.len() % 2 != 0 {
        return Err(FormatError::new(
            1,
            names.len(),
            FormatErrorKind::Header {
                text: names.join(","),
                reason: "expected 2 columns per camera (cam1_X,cam1_Y,…)".into(),
            },
        ));
    }
    for (i, n) in names.iter().enumerate() {
        let want_u = format!("cam{}_X", i / 2 + 1);
        let want_v = format!("cam{}_Y", i / 2 + 1);
        let want = if i % 2 == 0 { &want_u } else { &want_v };
        if !n.eq_ignore_ascii_case(want) {
            return Err(FormatError::new(
                1,
                i + 1,
                FormatErrorKind::Header {
                    text: n.clone(),
                    reason: format!("expected {want}"),
                },
            ));
        }
    }
    Ok((0..t.cols / 2)
        .map(|c| {
            (0..t.rows)
                .map(|r| {
                    let (u, v) = (t.get(r, 2 * c), t.get(r, 2 * c + 1));
                    (!(u.is_nan() && v.is_nan())).then(|| Vector2::new(u, v))
                })
                .collect()
        })
        .collect())
}

/// Writes a rig CSV with header `X,Y,Z`, values `%.6f`.
pub fn write_rig(points: &[Vector3<f64>]) -> String {
    let mut t = Table::nan(points.len(), 3);
    for (r, p) in points.iter().enumerate() {
        for c in 0..3 {
            t.set(r, c, p[c]);
        }
    }
    write_csv(&["X".into(), "Y".into(), "Z".into()], &t, push_fixed6)
}

/// Writes calibration clicks in DLTcal8's layout (`cam1_X,cam1_Y,…`, `%.6f`, `NaN`).
/// All cameras must hold the same number of points.
///
/// # Panics
/// If the cameras hold different numbers of points.
pub fn write_calibration_points(points: &[Vec<Option<Vector2<f64>>>]) -> String {
    let n = points.first().map_or(0, Vec::len);
    assert!(
        points.iter().all(|p| p.len() == n),
        "ragged calibration points"
    );
    let mut t = Table::nan(n, 2 * points.len());
    let mut header = Vec::with_capacity(2 * points.len());
    for (c, cam) in points.iter().enumerate() {
        header.push(format!("cam{}_X", c + 1));
        header.push(format!("cam{}_Y", c + 1));
        for (r, p) in cam.iter().enumerate() {
            if let Some(p) = p {
                t.set(r, 2 * c, p.x);
                t.set(r, 2 * c + 1, p.y);
            }
        }
    }
    write_csv(&header, &t, push_fixed6)
}
