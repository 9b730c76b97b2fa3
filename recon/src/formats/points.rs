//! DLTdv and Argus point files: `xypts` (clicks), `xyzpts` (3D), `xyzres` (residuals) and
//! `offsets`, flat CSV in three header dialects, plus the sparse TSV variant.
//!
//! Every row is one frame (numbered by camera 1's frames); there is no frame column. Values are
//! px (`xypts`, `xyzres`), mm (`xyzpts`) or frames (`offsets`). DLTdv writes `%.6f` and `NaN`.
//!
//! | file | DLTdv ≤ 8.3 (and 5–7) | DLTdv ≥ 8.4 | Argus |
//! |---|---|---|---|
//! | xypts | `pt1_cam1_X,pt1_cam1_Y,…` | `<name>_cam1_U,<name>_cam1_V,…` | `Track 1_cam_1_x,…` |
//! | xyzpts | `pt1_X,pt1_Y,pt1_Z,…` | `<name>_X,…` | `Track 1_x,…` |
//! | xyzres | `pt1_dltres,…` | `<name>_dltres,…` | `Track 1,…` |
//! | offsets | `cam1_offset,…` | `cam1_offset,…` | `camera_1,…` |
//!
//! DLTdv's columns are point-major (point, then camera, then coordinate). Argus sorts its
//! headers lexicographically (`Track 10` before `Track 2`), so columns are read by name and
//! tracks are returned in natural order (`Track 2` before `Track 10`); Argus files are written
//! sorted again.
//!
//! Sparse TSV (DLTdv `sparseSave.m`): a free-text title line, `nrows<TAB>ncols<TAB>nnz`, then
//! one `row<TAB>col<TAB>value` per stored value, 1-based, `%d\t%d\t%.6f`, in MATLAB's
//! column-major `find` order. Argus's variant has the title `Row\tColumn\tEntry` and writes the
//! counts as floats; both are read. Absent entries are missing (DLTdv's sparse 0).
//!
//! # References
//! docs/method.md, "File formats"; DLTdv8a `ExportMenuSelected`, argus-click
//! `save_non_sparse`/`save_sparse`.

use nalgebra::{Vector2, Vector3};

use super::{FormatError, FormatErrorKind, Table, push_exact, push_fixed6, read_csv, write_csv};

/// The header dialect of a point file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Dialect {
    /// DLTdv 5 … 8.3: `pt1_cam1_X`, `pt1_X`, `pt1_dltres`, `cam1_offset`.
    Dltdv83,
    /// DLTdv ≥ 8.4: `<name>_cam1_U`, `<name>_X`, `<name>_dltres`, `cam1_offset`.
    Dltdv84,
    /// Argus 3: `Track 1_cam_1_x`, `Track 1_x`, `Track 1`, `camera_1`; sorted headers.
    Argus,
}

/// Clicks of named points in every camera and frame (an `xypts` file).
#[derive(Debug, Clone, PartialEq)]
pub struct XyPoints {
    /// Point names in order (`pt1`, … for DLTdv ≤ 8.3).
    pub names: Vec<String>,
    /// Number of cameras.
    pub n_cameras: usize,
    /// frames × (points·cameras·2), DLTdv's column order; NaN = not clicked.
    pub table: Table,
}

impl XyPoints {
    /// An empty (all-missing) set of clicks.
    pub fn new(names: Vec<String>, n_cameras: usize, frames: usize) -> Self {
        let cols = names.len() * n_cameras * 2;
        Self {
            names,
            n_cameras,
            table: Table::nan(frames, cols),
        }
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.table.rows
    }

    /// The click of `point` in `camera` at `frame` (all 0-based), `None` if either coordinate is
    /// NaN. A half-NaN click is treated as missing, as DLTdv does.
    pub fn get(&self, frame: usize, point: usize, camera: usize) -> Option<Vector2<f64>> {
        let c = (point * self.n_cameras + camera) * 2;
        let (u, v) = (self.table.get(frame, c), self.table.get(frame, c + 1));
        (!(u.is_nan() || v.is_nan())).then(|| Vector2::new(u, v))
    }

    /// Sets (or with `None`, clears) a click.
    pub fn set(&mut self, frame: usize, point: usize, camera: usize, uv: Option<Vector2<f64>>) {
        let c = (point * self.n_cameras + camera) * 2;
        let uv = uv.unwrap_or(Vector2::repeat(f64::NAN));
        self.table.set(frame, c, uv.x);
        self.table.set(frame, c + 1, uv.y);
    }

    /// The clicks of `point` at `frame` in every camera, into `out` (length n_cameras).
    pub fn views_into(&self, frame: usize, point: usize, out: &mut [Option<Vector2<f64>>]) {
        for (camera, o) in out.iter_mut().enumerate() {
            *o = self.get(frame, point, camera);
        }
    }
}

/// 3D points per frame (an `xyzpts` file).
#[derive(Debug, Clone, PartialEq)]
pub struct XyzPoints {
    /// Point names in order.
    pub names: Vec<String>,
    /// frames × (points·3), mm; NaN = not reconstructed.
    pub table: Table,
}

impl XyzPoints {
    /// An all-missing set.
    pub fn new(names: Vec<String>, frames: usize) -> Self {
        let cols = names.len() * 3;
        Self {
            names,
            table: Table::nan(frames, cols),
        }
    }

    /// The point at `frame`, `None` if missing.
    pub fn get(&self, frame: usize, point: usize) -> Option<Vector3<f64>> {
        let c = point * 3;
        let x = Vector3::new(
            self.table.get(frame, c),
            self.table.get(frame, c + 1),
            self.table.get(frame, c + 2),
        );
        (!x.iter().any(|v| v.is_nan())).then_some(x)
    }

    /// Sets (or clears) a point.
    pub fn set(&mut self, frame: usize, point: usize, x: Option<Vector3<f64>>) {
        let x = x.unwrap_or(Vector3::repeat(f64::NAN));
        for i in 0..3 {
            self.table.set(frame, point * 3 + i, x[i]);
        }
    }
}

/// One value per point and frame (an `xyzres` file): DLTdv residuals, px.
#[derive(Debug, Clone, PartialEq)]
pub struct Residuals {
    /// Point names in order.
    pub names: Vec<String>,
    /// frames × points, px; NaN = none.
    pub table: Table,
}

/// Per-frame camera offsets (an `offsets` file), in frames.
#[derive(Debug, Clone, PartialEq)]
pub struct Offsets {
    /// frames × cameras.
    pub table: Table,
}

fn header_error(column: usize, text: &str, reason: impl Into<String>) -> FormatError {
    FormatError::new(
        1,
        column,
        FormatErrorKind::Header {
            text: text.to_owned(),
            reason: reason.into(),
        },
    )
}

/// Splits `s` at its last occurrence of `sep` followed by a positive integer and then the end:
/// ("pt1_cam", "3") for `sep = "_cam"` and s = "pt1_cam3".
fn split_number_suffix<'a>(s: &'a str, sep: &str) -> Option<(&'a str, usize)> {
    let i = s.rfind(sep)?;
    let n: usize = s[i + sep.len()..].parse().ok()?;
    (n >= 1 && s[i + sep.len()..].bytes().all(|b| b.is_ascii_digit())).then_some((&s[..i], n))
}

/// The natural sort key of a track name: text with a trailing integer compares by the integer.
fn natural_key(name: &str) -> (String, u64, String) {
    let digits = name.len() - name.bytes().rev().take_while(u8::is_ascii_digit).count();
    let (stem, num) = name.split_at(digits);
    (stem.to_owned(), num.parse().unwrap_or(0), name.to_owned())
}

/// Orders point names: first appearance for DLTdv, natural order for Argus.
fn ordered_names(seen: Vec<String>, dialect: Dialect) -> Vec<String> {
    let mut names: Vec<String> = Vec::with_capacity(seen.len());
    for n in seen {
        if !names.contains(&n) {
            names.push(n);
        }
    }
    if dialect == Dialect::Argus {
        names.sort_by_key(|n| natural_key(n));
    }
    names
}

/// Places parsed columns (name, index within point, column of file) into a table with
/// `per_point` columns per name; checks each slot is filled exactly once.
fn place(
    header: &[String],
    parsed: &[(String, usize)],
    names: &[String],
    per_point: usize,
    src: &Table,
) -> Result<Table, FormatError> {
    let mut map = vec![usize::MAX; names.len() * per_point];
    for (col, (name, slot)) in parsed.iter().enumerate() {
        let p = names
            .iter()
            .position(|n| n == name)
            .expect("name collected");
        let dst = p * per_point + slot;
        if map[dst] != usize::MAX {
            return Err(header_error(col + 1, &header[col], "duplicate column"));
        }
        map[dst] = col;
    }
    if let Some(missing) = map.iter().position(|&m| m == usize::MAX) {
        return Err(header_error(
            0,
            &header.join(","),
            format!(
                "point {:?} lacks column {} of {}",
                names[missing / per_point],
                missing % per_point + 1,
                per_point
            ),
        ));
    }
    let mut t = Table::nan(src.rows, map.len());
    for r in 0..src.rows {
        for (dst, &col) in map.iter().enumerate() {
            t.set(r, dst, src.get(r, col));
        }
    }
    Ok(t)
}

/// Reads an `xypts` file in any dialect, detected from the first header field.
///
/// # Errors
/// A header not in one dialect (naming the column), inconsistent camera counts, a
/// non-numeric field, or a truncated/ragged row (naming line and column).
pub fn parse_xypts(text: &str) -> Result<(XyPoints, Dialect), FormatError> {
    let (header, src) = read_csv(text, true)?;
    let first = header.first().map(String::as_str).unwrap_or("");
    let dialect = if first.contains("_cam_") && (first.ends_with("_x") || first.ends_with("_y")) {
        Dialect::Argus
    } else if first.ends_with("_U") || first.ends_with("_V") {
        Dialect::Dltdv84
    } else {
        Dialect::Dltdv83
    };
    let (sep, cu, cv) = match dialect {
        Dialect::Dltdv83 => ("_cam", "_X", "_Y"),
        Dialect::Dltdv84 => ("_cam", "_U", "_V"),
        Dialect::Argus => ("_cam_", "_x", "_y"),
    };
    let mut cols = Vec::with_capacity(header.len());
    for (i, h) in header.iter().enumerate() {
        let (stem, coord) = if let Some(s) = h.strip_suffix(cu) {
            (s, 0)
        } else if let Some(s) = h.strip_suffix(cv) {
            (s, 1)
        } else {
            return Err(header_error(
                i + 1,
                h,
                format!("expected <point>{sep}N{cu} or <point>{sep}N{cv} ({dialect:?})"),
            ));
        };
        let (name, cam) = split_number_suffix(stem, sep).ok_or_else(|| {
            header_error(
                i + 1,
                h,
                format!("expected <point>{sep}N{cu} ({dialect:?})"),
            )
        })?;
        cols.push((name.to_owned(), cam, coord));
    }
    let n_cameras = cols.iter().map(|c| c.1).max().unwrap_or(0);
    if n_cameras == 0 {
        return Err(header_error(0, "", "no columns"));
    }
    let names = ordered_names(cols.iter().map(|c| c.0.clone()).collect(), dialect);
    let parsed: Vec<(String, usize)> = cols
        .into_iter()
        .map(|(n, cam, coord)| (n, (cam - 1) * 2 + coord))
        .collect();
    let table = place(&header, &parsed, &names, n_cameras * 2, &src)?;
    Ok((
        XyPoints {
            names,
            n_cameras,
            table,
        },
        dialect,
    ))
}

/// Writes an `xypts` file: DLTdv dialects with `%.6f`, Argus with exact decimals and sorted
/// headers.
pub fn write_xypts(points: &XyPoints, dialect: Dialect) -> String {
    write_xypts_block(points, dialect, true)
}

/// Writes the rows of `points` as [`write_xypts`] does, with the header line only if
/// `header`: a long file is written block by block (the first with its header, the others
/// without), so that no table of all its frames need exist at once.
pub fn write_xypts_block(points: &XyPoints, dialect: Dialect, header: bool) -> String {
    let names = xypts_columns(&points.names, points.n_cameras, dialect);
    write_dialect_with(names, &points.table, dialect, header)
}

/// The column names of an `xypts` file of points `names` in `n_cameras` cameras, in DLTdv's
/// point-major order (point, camera, coordinate), as `dialect` spells them (unsorted, also
/// for Argus).
pub fn xypts_columns(names: &[String], n_cameras: usize, dialect: Dialect) -> Vec<String> {
    let mut columns = Vec::with_capacity(names.len() * n_cameras * 2);
    for n in names {
        for c in 1..=n_cameras {
            columns.extend(match dialect {
                Dialect::Dltdv83 => [format!("{n}_cam{c}_X"), format!("{n}_cam{c}_Y")],
                Dialect::Dltdv84 => [format!("{n}_cam{c}_U"), format!("{n}_cam{c}_V")],
                Dialect::Argus => [format!("{n}_cam_{c}_x"), format!("{n}_cam_{c}_y")],
            });
        }
    }
    columns
}

/// Appends one row of a flat DLTdv file (`xypts` and the others of the ≤ 8.3 and ≥ 8.4
/// dialects; not Argus, whose columns are sorted by name): `values` as `%.6f` separated by
/// commas, `NaN` where missing, ending in `\n`. With the header line of
/// [`xypts_columns`] joined by commas, the rows make the file [`write_xypts`] writes, one row
/// at a time, so that a long file needs no table of all its frames.
pub fn push_flat_row(out: &mut String, values: &[f64]) {
    for (i, &v) in values.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        push_fixed6(out, v);
    }
    out.push('\n');
}

/// DLTdv: as is, `%.6f`. Argus: columns sorted by header, exact decimals.
fn write_dialect(header: Vec<String>, table: &Table, dialect: Dialect) -> String {
    write_dialect_with(header, table, dialect, true)
}

/// [`write_dialect`], writing the header line only if `emit_header`.
fn write_dialect_with(
    header: Vec<String>,
    table: &Table,
    dialect: Dialect,
    emit_header: bool,
) -> String {
    if dialect != Dialect::Argus {
        let shown: &[String] = if emit_header { &header } else { &[] };
        return write_csv(shown, table, push_fixed6);
    }
    let mut order: Vec<usize> = (0..header.len()).collect();
    order.sort_by(|&a, &b| header[a].cmp(&header[b]));
    let sorted_header: Vec<String> = order.iter().map(|&i| header[i].clone()).collect();
    let mut t = Table::nan(table.rows, table.cols);
    for r in 0..table.rows {
        for (dst, &src) in order.iter().enumerate() {
            t.set(r, dst, table.get(r, src));
        }
    }
    let shown: &[String] = if emit_header { &sorted_header } else { &[] };
    write_csv(shown, &t, push_exact)
}

/// Reads an `xyzpts` file (`<name>_X` in DLTdv, `<name>_x` in Argus).
///
/// # Errors
/// As [`parse_xypts`].
pub fn parse_xyzpts(text: &str) -> Result<(XyzPoints, Dialect), FormatError> {
    let (header, src) = read_csv(text, true)?;
    let first = header.first().map(String::as_str).unwrap_or("");
    let dialect = if first.ends_with("_x") {
        Dialect::Argus
    } else {
        Dialect::Dltdv83
    };
    let suffixes: [&str; 3] = if dialect == Dialect::Argus {
        ["_x", "_y", "_z"]
    } else {
        ["_X", "_Y", "_Z"]
    };
    let mut parsed = Vec::with_capacity(header.len());
    for (i, h) in header.iter().enumerate() {
        let found = suffixes
            .iter()
            .enumerate()
            .find_map(|(k, s)| h.strip_suffix(s).map(|n| (n.to_owned(), k)));
        let (name, k) = found.ok_or_else(|| {
            header_error(
                i + 1,
                h,
                format!("expected <point>{} ({dialect:?})", suffixes[0]),
            )
        })?;
        if name.is_empty() {
            return Err(header_error(i + 1, h, "empty point name"));
        }
        parsed.push((name, k));
    }
    let names = ordered_names(parsed.iter().map(|c| c.0.clone()).collect(), dialect);
    let table = place(&header, &parsed, &names, 3, &src)?;
    Ok((XyzPoints { names, table }, dialect))
}

/// Writes an `xyzpts` file (DLTdv ≤ 8.3 and ≥ 8.4 share `<name>_X`).
pub fn write_xyzpts(points: &XyzPoints, dialect: Dialect) -> String {
    let s: [&str; 3] = if dialect == Dialect::Argus {
        ["x", "y", "z"]
    } else {
        ["X", "Y", "Z"]
    };
    let header = points
        .names
        .iter()
        .flat_map(|n| s.iter().map(move |c| format!("{n}_{c}")))
        .collect();
    write_dialect(header, &points.table, dialect)
}

/// Reads an `xyzres` file (`<name>_dltres` in DLTdv; bare track names in Argus).
///
/// # Errors
/// As [`parse_xypts`].
pub fn parse_xyzres(text: &str) -> Result<(Residuals, Dialect), FormatError> {
    let (header, src) = read_csv(text, true)?;
    let dltdv = header.first().is_some_and(|h| h.ends_with("_dltres"));
    let dialect = if dltdv {
        Dialect::Dltdv83
    } else {
        Dialect::Argus
    };
    let mut parsed = Vec::with_capacity(header.len());
    for (i, h) in header.iter().enumerate() {
        let name = if dltdv {
            h.strip_suffix("_dltres")
                .ok_or_else(|| header_error(i + 1, h, "expected <point>_dltres"))?
        } else {
            h.as_str()
        };
        if name.is_empty() {
            return Err(header_error(i + 1, h, "empty point name"));
        }
        parsed.push((name.to_owned(), 0));
    }
    let names = ordered_names(parsed.iter().map(|c| c.0.clone()).collect(), dialect);
    let table = place(&header, &parsed, &names, 1, &src)?;
    Ok((Residuals { names, table }, dialect))
}

/// Writes an `xyzres` file.
pub fn write_xyzres(res: &Residuals, dialect: Dialect) -> String {
    let header = res
        .names
        .iter()
        .map(|n| match dialect {
            Dialect::Argus => n.clone(),
            _ => format!("{n}_dltres"),
        })
        .collect();
    write_dialect(header, &res.table, dialect)
}

/// Reads an `offsets` file (`cam1_offset` in DLTdv, `camera_1` in Argus).
///
/// # Errors
/// As [`parse_xypts`].
pub fn parse_offsets(text: &str) -> Result<(Offsets, Dialect), FormatError> {
    let (header, src) = read_csv(text, true)?;
    let argus = header.first().is_some_and(|h| h.starts_with("camera_"));
    let dialect = if argus {
        Dialect::Argus
    } else {
        Dialect::Dltdv83
    };
    let mut parsed = Vec::with_capacity(header.len());
    for (i, h) in header.iter().enumerate() {
        let cam = if argus {
            h.strip_prefix("camera_")
                .and_then(|n| n.parse::<usize>().ok())
        } else {
            h.strip_prefix("cam")
                .and_then(|s| s.strip_suffix("_offset"))
                .and_then(|n| n.parse::<usize>().ok())
        };
        let cam = cam
            .filter(|&c| c >= 1)
            .ok_or_else(|| header_error(i + 1, h, "expected camN_offset or camera_N"))?;
        parsed.push(("cameras".to_owned(), cam - 1));
    }
    let n = parsed.len();
    let table = place(&header, &parsed, &["cameras".to_owned()], n, &src)?;
    Ok((Offsets { table }, dialect))
}

/// Writes an `offsets` file.
pub fn write_offsets(offsets: &Offsets, dialect: Dialect) -> String {
    let header = (1..=offsets.table.cols)
        .map(|c| match dialect {
            Dialect::Argus => format!("camera_{c}"),
            _ => format!("cam{c}_offset"),
        })
        .collect();
    write_dialect(header, &offsets.table, dialect)
}

/// Title line DLTdv's `sparseSave.m` writes.
pub const SPARSE_TITLE: &str = "Sparse format camera coordinates file";

/// Reads a sparse TSV (DLTdv or Argus) into a dense table, NaN where no entry is stored.
///
/// # Errors
/// A missing or non-numeric size line, an entry with a bad field count, a non-integer or
/// out-of-range index, a non-numeric value, or a number of entries different from nnz.
pub fn parse_sparse(text: &str) -> Result<Table, FormatError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    // Line 1: a title (DLTdv) or `Row\tColumn\tEntry` (Argus); either way not data.
    lines.next().ok_or_else(|| {
        FormatError::new(
            1,
            0,
            FormatErrorKind::Missing {
                what: "empty sparse file".into(),
            },
        )
    })?;
    let (size_no, size_line) = lines.next().ok_or_else(|| {
        FormatError::new(
            2,
            0,
            FormatErrorKind::Missing {
                what: "no size line (nrows ncols nnz)".into(),
            },
        )
    })?;
    let size = parse_fields::<3>(size_line, size_no + 1)?;
    let index = |x: f64, line: usize, column: usize| -> Result<usize, FormatError> {
        if x.fract() == 0.0 && (0.0..1e12).contains(&x) {
            Ok(x as usize)
        } else {
            Err(FormatError::new(
                line,
                column,
                FormatErrorKind::NotANumber {
                    text: format!("{x} (not a count)"),
                },
            ))
        }
    };
    let rows = index(size[0], size_no + 1, 1)?;
    let cols = index(size[1], size_no + 1, 2)?;
    let nnz = index(size[2], size_no + 1, 3)?;
    if rows
        .checked_mul(cols)
        .is_none_or(|n| n > super::MAX_TABLE_CELLS)
    {
        return Err(FormatError::new(
            size_no + 1,
            0,
            FormatErrorKind::TooLarge {
                rows,
                cols,
                max: super::MAX_TABLE_CELLS,
            },
        ));
    }
    let mut t = Table::nan(rows, cols);
    let mut count = 0;
    for (no, line) in lines {
        let f = parse_fields::<3>(line, no + 1)?;
        let r = index(f[0], no + 1, 1)?;
        let c = index(f[1], no + 1, 2)?;
        if r == 0 || r > rows {
            return Err(FormatError::new(
                no + 1,
                1,
                FormatErrorKind::NotANumber {
                    text: format!("row {r} outside 1..={rows}"),
                },
            ));
        }
        if c == 0 || c > cols {
            return Err(FormatError::new(
                no + 1,
                2,
                FormatErrorKind::NotANumber {
                    text: format!("column {c} outside 1..={cols}"),
                },
            ));
        }
        t.set(r - 1, c - 1, f[2]);
        count += 1;
    }
    if count != nnz {
        return Err(FormatError::new(
            2,
            3,
            FormatErrorKind::RowCount {
                expected: nnz,
                found: count,
            },
        ));
    }
    Ok(t)
}

/// Exactly `N` tab- (or space-) separated numbers on one line.
fn parse_fields<const N: usize>(line: &str, line_no: usize) -> Result<[f64; N], FormatError> {
    let fields: Vec<&str> = line.split(['\t', ' ']).filter(|s| !s.is_empty()).collect();
    if fields.len() != N {
        return Err(FormatError::new(
            line_no,
            fields.len().min(N) + 1,
            FormatErrorKind::FieldCount {
                expected: N,
                found: fields.len(),
            },
        ));
    }
    let mut out = [0.0; N];
    for (i, f) in fields.iter().enumerate() {
        out[i] = super::parse_number(f)
            .filter(|_| !f.is_empty())
            .ok_or_else(|| {
                FormatError::new(
                    line_no,
                    i + 1,
                    FormatErrorKind::NotANumber {
                        text: (*f).to_owned(),
                    },
                )
            })?;
    }
    Ok(out)
}

/// Writes a DLTdv sparse TSV: title, `nrows\tncols\tnnz`, then `%d\t%d\t%.6f` entries in
/// column-major order, skipping NaN (missing) values.
pub fn write_sparse(table: &Table) -> String {
    let nnz = table.data.iter().filter(|v| !v.is_nan()).count();
    let mut out = sparse_head(table.rows, table.cols, nnz);
    out.reserve(nnz * 24);
    for c in 0..table.cols {
        for r in 0..table.rows {
            let v = table.get(r, c);
            if !v.is_nan() {
                push_sparse_entry(&mut out, r, c, v);
            }
        }
    }
    out
}

/// The first two lines of a DLTdv sparse TSV of a `rows` × `cols` table holding `nnz` values:
/// the title and `nrows\tncols\tnnz`. Followed by `nnz` [`push_sparse_entry`] lines in
/// column-major order, they make the file [`write_sparse`] writes, from the values alone (no
/// dense table: the file is sized by its values, whatever `rows`).
pub fn sparse_head(rows: usize, cols: usize, nnz: usize) -> String {
    format!("{SPARSE_TITLE}\n{rows}\t{cols}\t{nnz}\n")
}

/// Appends one entry of a sparse TSV: 0-based `row` and `col` written 1-based, `%d\t%d\t%.6f`.
pub fn push_sparse_entry(out: &mut String, row: usize, col: usize, value: f64) {
    use std::fmt::Write;
    let _ = write!(out, "{}\t{}\t", row + 1, col + 1);
    push_fixed6(out, value);
    out.push('\n');
}
