//! DLT coefficient CSV: 11 rows (L1…L11) × one column per camera, no header, comma-separated,
//! as DLTcal8, easyWand6, DLTdv8 and Argus write it (docs/method.md, "File formats").
//!
//! Values are read exactly as written: MATLAB's `dlmwrite` keeps ~5 significant digits, and
//! DLTdv computes with those same rounded values. Nodus writes the shortest decimal that reads
//! back to the same f64, so its own files round-trip exactly.

use super::{FormatError, FormatErrorKind, Table, push_exact, read_csv, write_csv};
use crate::camera::Dlt;

/// Rows in an 11-parameter DLT coefficient file.
pub const COEFFICIENT_ROWS: usize = 11;

/// Reads a coefficient file into one [`Dlt`] per column (camera 1 first).
///
/// # Errors
/// A non-numeric or ragged field ([`FormatErrorKind::NotANumber`], [`FormatErrorKind::FieldCount`]),
/// a row count other than 11 ([`FormatErrorKind::RowCount`]; 8 rows is a 2D DLT, not supported),
/// no columns, or a NaN/inf coefficient.
pub fn parse_coefs(text: &str) -> Result<Vec<Dlt>, FormatError> {
    let (_, t) = read_csv(text, false)?;
    if t.rows != COEFFICIENT_ROWS {
        let line = t.rows.min(COEFFICIENT_ROWS) + 1;
        return Err(FormatError::new(
            line,
            0,
            FormatErrorKind::RowCount {
                expected: COEFFICIENT_ROWS,
                found: t.rows,
            },
        ));
    }
    if t.cols == 0 {
        return Err(FormatError::new(
            1,
            0,
            FormatErrorKind::Missing {
                what: "no camera columns".into(),
            },
        ));
    }
    (0..t.cols)
        .map(|c| {
            let mut l = [0.0; COEFFICIENT_ROWS];
            for (r, v) in l.iter_mut().enumerate() {
                *v = t.get(r, c);
                if !v.is_finite() {
                    return Err(FormatError::new(
                        r + 1,
                        c + 1,
                        FormatErrorKind::NotANumber {
                            text: format!("{v}"),
                        },
                    ));
                }
            }
            Ok(Dlt::from_coefficients(l))
        })
        .collect()
}

/// Writes one column per camera, 11 rows, no header, each value the shortest exact decimal.
pub fn write_coefs(dlts: &[Dlt]) -> String {
    let mut t = Table::nan(COEFFICIENT_ROWS, dlts.len());
    for (c, d) in dlts.iter().enumerate() {
        for r in 0..COEFFICIENT_ROWS {
            t.set(r, c, d.l[r]);
        }
    }
    write_csv(&[], &t, push_exact)
}
