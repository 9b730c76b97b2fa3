//! Readers and writers for the files of the field's tools: DLT coefficient CSVs, calibration
//! rigs and their clicks, DLTdv / Argus point files (flat CSV in three header dialects, and the
//! sparse TSV variant), and easyWand / Argus camera profiles.
//!
//! Everything here parses from `&str` and writes to `String`: the caller does the file I/O.
//! Missing values are `NaN` (or an empty field) in flat files and absent entries in sparse ones.
//! DLTdv stores 0 as "missing" internally (`sp2full`), but its flat exports write `NaN`, so a 0 in
//! a flat file is read as the value 0.
//!
//! # Units
//! Image coordinates in px (in the file's image convention, which the caller declares: see
//! [`crate::camera::ImageConvention`]); world coordinates in mm; offsets in frames.
//!
//! # References
//! docs/method.md, "File formats" (as read from DLTdv8a, DLTcal8, easyWand6 and argus_gui).
//!
//! # Layout
//! - [`coefs`]: DLT coefficient CSV, 11 rows × cameras.
//! - [`rig`]: calibration-object CSV (X, Y, Z) and its DLTcal-style clicks (`cam1_X,…`).
//! - [`points`]: `xypts`, `xyzpts`, `xyzres`, `offsets` (DLTdv ≤ 8.3, ≥ 8.4, Argus) and sparse TSV.
//! - [`profile`]: 12-column camera profiles.

pub mod coefs;
pub mod points;
pub mod profile;
pub mod rig;

/// A file that could not be read, with the 1-based line and column of the first problem.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("line {line}, column {column}: {kind}")]
pub struct FormatError {
    /// 1-based line number in the text.
    pub line: usize,
    /// 1-based column (field) number; 0 when the problem is the line as a whole.
    pub column: usize,
    /// What is wrong.
    pub kind: FormatErrorKind,
}

/// What is wrong at a [`FormatError`]'s position.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FormatErrorKind {
    /// A field is not a number (nor `NaN`, nor empty).
    #[error("{text:?} is not a number")]
    NotANumber {
        /// The field as written.
        text: String,
    },
    /// A row has a different number of fields from the header (or first row).
    #[error("expected {expected} fields, found {found} (truncated or ragged row)")]
    FieldCount {
        /// Fields in the header or first row.
        expected: usize,
        /// Fields in this row.
        found: usize,
    },
    /// A header field does not follow the expected pattern.
    #[error("header {text:?}: {reason}")]
    Header {
        /// The field as written.
        text: String,
        /// Which pattern was expected, or what clashes.
        reason: String,
    },
    /// The file has no data where some is required.
    #[error("{what}")]
    Missing {
        /// What was expected.
        what: String,
    },
    /// The file has the wrong number of rows.
    #[error("expected {expected} rows, found {found}")]
    RowCount {
        /// Rows required.
        expected: usize,
        /// Rows present.
        found: usize,
    },
    /// The file declares a table larger than [`MAX_TABLE_CELLS`] (a sparse file's size line).
    #[error("a {rows} × {cols} table is larger than the {max} cells a file may declare")]
    TooLarge {
        /// Rows declared.
        rows: usize,
        /// Columns declared.
        cols: usize,
        /// [`MAX_TABLE_CELLS`].
        max: usize,
    },
    /// The CSV layer itself failed (e.g. invalid UTF-8).
    #[error("{message}")]
    Csv {
        /// The csv crate's message.
        message: String,
    },
}

impl FormatError {
    pub(crate) fn new(line: usize, column: usize, kind: FormatErrorKind) -> Self {
        Self { line, column, kind }
    }
}

/// Most cells (rows × columns) a file may declare for its dense table: 2²⁵ f64, 256 MiB, eight
/// times a 10 000-frame DLTdv recording of 64 markers in 3 cameras (3.84 M cells). Flat files
/// hold every cell they declare, so they are bounded by their length; a sparse file's size
/// line could otherwise ask for any allocation.
pub const MAX_TABLE_CELLS: usize = 1 << 25;

/// A dense numeric table, row-major, NaN for missing; what every flat file holds below its
/// header. Two tables are equal when they have the same shape and every value is equal or both
/// are missing (NaN), i.e. when they would write the same file.
#[derive(Debug, Clone)]
pub struct Table {
    /// Number of rows.
    pub rows: usize,
    /// Number of columns.
    pub cols: usize,
    /// rows × cols values, row-major.
    pub data: Vec<f64>,
}

impl PartialEq for Table {
    fn eq(&self, other: &Self) -> bool {
        self.rows == other.rows
            && self.cols == other.cols
            && self
                .data
                .iter()
                .zip(&other.data)
                .all(|(a, b)| a == b || (a.is_nan() && b.is_nan()))
    }
}

impl Table {
    /// A table of NaN.
    pub fn nan(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            data: vec![f64::NAN; rows * cols],
        }
    }

    /// The value at (row, col), 0-based.
    pub fn get(&self, row: usize, col: usize) -> f64 {
        self.data[row * self.cols + col]
    }

    /// Sets the value at (row, col), 0-based.
    pub fn set(&mut self, row: usize, col: usize, value: f64) {
        self.data[row * self.cols + col] = value;
    }
}

/// Reads a comma-separated numeric table, with one header row if `header`. Every row must have
/// as many fields as the header (or, without one, the first row). Blank lines are skipped; a
/// leading UTF-8 byte-order mark is ignored.
pub(crate) fn read_csv(text: &str, header: bool) -> Result<(Vec<String>, Table), FormatError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let mut names = Vec::new();
    let mut cols: Option<usize> = None;
    let mut data = Vec::new();
    let mut rows = 0;
    let mut record = csv::StringRecord::new();
    let mut first = true;
    loop {
        match reader.read_record(&mut record) {
            Ok(false) => break,
            Ok(true) => {}
            Err(e) => {
                let line = e.position().map_or(0, |p| p.line() as usize);
                return Err(FormatError::new(
                    line,
                    0,
                    FormatErrorKind::Csv {
                        message: e.to_string(),
                    },
                ));
            }
        }
        let line = record.position().map_or(0, |p| p.line() as usize);
        if record.len() == 1 && record[0].is_empty() {
            continue;
        }
        if first && header {
            names = record.iter().map(str::to_owned).collect();
            cols = Some(names.len());
            first = false;
            continue;
        }
        first = false;
        let expected = *cols.get_or_insert(record.len());
        if record.len() != expected {
            return Err(FormatError::new(
                line,
                record.len().min(expected) + 1,
                FormatErrorKind::FieldCount {
                    expected,
                    found: record.len(),
                },
            ));
        }
        for (i, field) in record.iter().enumerate() {
            data.push(parse_number(field).ok_or_else(|| {
                FormatError::new(
                    line,
                    i + 1,
                    FormatErrorKind::NotANumber {
                        text: field.to_owned(),
                    },
                )
            })?);
        }
        rows += 1;
    }
    if header && first {
        return Err(FormatError::new(
            1,
            0,
            FormatErrorKind::Missing {
                what: "empty file: no header row".into(),
            },
        ));
    }
    Ok((
        names,
        Table {
            rows,
            cols: cols.unwrap_or(0),
            data,
        },
    ))
}

/// A number as MATLAB, pandas or Nodus writes it; `NaN` (any case) and the empty field are NaN.
pub(crate) fn parse_number(field: &str) -> Option<f64> {
    if field.is_empty() {
        return Some(f64::NAN);
    }
    field.parse::<f64>().ok()
}

/// `%.6f` as MATLAB's `fprintf` writes it, with `NaN`, `Inf` and `-Inf`. Rust's `{:.6}` rounds
/// the exact binary value correctly, as glibc's printf does, so the digits agree.
pub(crate) fn push_fixed6(out: &mut String, x: f64) {
    use std::fmt::Write;
    if x.is_nan() {
        out.push_str("NaN");
    } else if x.is_infinite() {
        out.push_str(if x > 0.0 { "Inf" } else { "-Inf" });
    } else {
        let _ = write!(out, "{x:.6}");
    }
}

/// The shortest decimal that reads back to the same f64 (Rust's `{:?}`), with `NaN`/`Inf`.
pub(crate) fn push_exact(out: &mut String, x: f64) {
    use std::fmt::Write;
    if x.is_nan() {
        out.push_str("NaN");
    } else if x.is_infinite() {
        out.push_str(if x > 0.0 { "Inf" } else { "-Inf" });
    } else {
        let _ = write!(out, "{x:?}");
    }
}

/// Writes `header` and the table as comma-separated lines ending in `\n`, each value written by
/// `push`.
pub(crate) fn write_csv(header: &[String], table: &Table, push: fn(&mut String, f64)) -> String {
    let mut out = String::with_capacity((table.data.len() + header.len()) * 10);
    if !header.is_empty() {
        out.push_str(&header.join(","));
        out.push('\n');
    }
    for r in 0..table.rows {
        for c in 0..table.cols {
            if c > 0 {
                out.push(',');
            }
            push(&mut out, table.get(r, c));
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests;
