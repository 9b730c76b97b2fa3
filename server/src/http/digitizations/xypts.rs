//! The point files of a digitization, in and out: parsing an imported `xypts` file (flat CSV
//! or sparse TSV) and checking it against the trial before anything is written, and the
//! exports (issue 19, defects 5 and 7).
//!
//! # Exports
//! Both forms are written from the stored clicks alone, as a stream of chunks of at most
//! [`CHUNK_BYTES`], so the server's memory is the clicks plus one chunk whatever the trial's
//! frame count, and a client that leaves stops the writing (the body is dropped):
//! - `xypts.csv`, DLTdv's flat file: one row per frame of the trial (`frame_count`), `NaN`
//!   where not clicked. DLTdv 8 refuses a point file whose row count differs from the video's
//!   frame count (DLTdv8a, "The length of the imported points file does not match the number
//!   of video frames"), so the trailing empty rows are kept, and the file is bounded instead:
//!   past [`bounds::MAX_DENSE_CELLS`] rows × columns it is 413, pointing to the sparse form.
//! - `xypts.tsv`, DLTdv's sparse file (`sparseSave.m`): the table's size, then one line per
//!   clicked coordinate, so it is sized by the clicks; DLTdv 8 (and Nodus's import) reads it
//!   as the same table.
//!
//! Each chunk is a bounded slice of formatting (tens of µs), made when hyper asks for it, on
//! the connection's task: a blocking thread would be held for as long as the slowest client
//! takes to read.

use axum::body::{Body, Bytes};
use axum::http::header;
use axum::response::{IntoResponse, Response};
use nalgebra::Vector2;
use nodus_recon as recon;
use recon::formats::points::{Dialect, XyPoints};

use crate::http::AppState;
use crate::http::dto::{ExportQuery, ImageConvention};
use crate::http::error::{ApiError, ApiResult};
use crate::http::extract::{AppPath, AppQuery, Auth};
use crate::{bounds, store};

/// Checks an imported file against the trial before anything is written: every value is a
/// finite number or missing (`NaN`; `inf`, `1e309` and 400-digit numbers are not), rows beyond
/// the trial's frames hold no clicks, and every click, converted by `convert` to the trial's
/// convention, lies within [`bounds::coord_range`] of its camera's image (`sizes`, px).
///
/// # Errors
/// 422 on `body`, naming the data row (1-based, frame = row − 1), marker, camera and
/// coordinate of the first bad value.
pub(super) fn check_imported(
    points: &XyPoints,
    trial: &store::trials::Trial,
    sizes: &[(i64, i64)],
    convert: impl Fn(usize, Vector2<f64>) -> Vector2<f64>,
) -> ApiResult<()> {
    let limit = bounds::frame_limit(trial) as usize;
    let t = &points.table;
    for row in 0..t.rows {
        for col in 0..t.cols {
            let x = t.get(row, col);
            if x.is_nan() {
                continue;
            }
            let (p, k, axis) = (
                col / (2 * points.n_cameras),
                (col / 2) % points.n_cameras,
                col % 2,
            );
            // Where, in words: formatted only for a refusal (millions of cells are checked).
            let at = || {
                format!(
                    "data row {} (frame {row}), marker {}, camera {}, {}",
                    row + 1,
                    points.names.get(p).map_or("?", String::as_str),
                    k + 1,
                    ["u", "v"][axis]
                )
            };
            if !x.is_finite() {
                return Err(ApiError::invalid(
                    "body",
                    format!(
                        "{}: {x} is not a finite number (write NaN where not clicked)",
                        at()
                    ),
                ));
            }
            if row >= limit {
                return Err(ApiError::invalid(
                    "body",
                    format!("{}: the trial has {limit} frames (frame_count)", at()),
                ));
            }
        }
        for p in 0..points.names.len() {
            for (k, &(w, h)) in sizes.iter().enumerate() {
                let Some(uv) = points.get(row, p, k) else {
                    continue;
                };
                let uv = convert(k, uv);
                if !bounds::click_ok(uv.x, uv.y, w, h) {
                    return Err(ApiError::invalid(
                        "body",
                        format!(
                            "data row {} (frame {row}), marker {}, camera {}: ({}, {}) px is \
                             outside the {w}×{h} px image extended by its size on each side",
                            row + 1,
                            points.names[p],
                            k + 1,
                            uv.x,
                            uv.y
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// Comma-separated camera ids.
pub(super) fn parse_ids(s: &str) -> ApiResult<Vec<i64>> {
    let ids: Vec<i64> = s
        .split(',')
        .map(|t| t.trim().parse::<i64>())
        .collect::<Result<_, _>>()
        .map_err(|_| {
            ApiError::BadRequest("bad query: cameras must be comma-separated camera ids".into())
        })?;
    for (i, id) in ids.iter().enumerate() {
        if ids[..i].contains(id) {
            return Err(ApiError::invalid(
                "cameras",
                format!("camera {id} is listed twice"),
            ));
        }
    }
    Ok(ids)
}

/// A flat `xypts` CSV (any dialect) or a sparse TSV, checked against the camera count.
pub(super) fn parse_points(text: &str, n_cameras: usize) -> ApiResult<XyPoints> {
    let sparse = text.lines().nth(1).is_some_and(|l| l.contains('\t'));
    let points = if sparse {
        let table = recon::formats::points::parse_sparse(text)
            .map_err(|e| ApiError::invalid("body", e.to_string()))?;
        if table.cols % (2 * n_cameras) != 0 {
            return Err(ApiError::invalid(
                "body",
                format!(
                    "{} columns do not divide into {n_cameras} cameras × (u, v)",
                    table.cols
                ),
            ));
        }
        let names = (1..=table.cols / (2 * n_cameras))
            .map(|i| format!("pt{i}"))
            .collect();
        XyPoints {
            names,
            n_cameras,
            table,
        }
    } else {
        recon::formats::points::parse_xypts(text)
            .map_err(|e| ApiError::invalid("body", e.to_string()))?
            .0
    };
    if points.n_cameras != n_cameras {
        return Err(ApiError::invalid(
            "cameras",
            format!(
                "the file has {} cameras but {n_cameras} camera ids were given",
                points.n_cameras
            ),
        ));
    }
    Ok(points)
}

/// The clicks as a DLTdv 8 flat `xypts` CSV (`%.6f`, `NaN` where not clicked), one column pair
/// per marker and camera (cameras in id order), one row per frame of the trial (its
/// `frame_count`, which DLTdv 8 requires the file's length to equal), in `convention`
/// (default the trial's; DLTdv 8 itself reads `upper-left-1`). Streamed. Past
/// 2²⁵ ≈ 3.4·10⁷ cells (frames × 2 · markers · cameras; what an import accepts) the answer is
/// 413 pointing to `xypts.tsv`, the sparse form of the same table.
#[utoipa::path(get, path = "/digitizations/{digitization_id}/xypts.csv", tag = "digitizations",
    params(("digitization_id" = i64, Path, description = "The digitization's id"), ExportQuery),
    responses(
        (status = 200, description = "DLTdv 8 flat CSV", body = String, content_type = "text/csv"),
        (status = 404, description = "No such digitization", body = crate::http::error::Problem),
        (status = 413, description = "The flat file would pass 2²⁵ cells; ask for `xypts.tsv`", body = crate::http::error::Problem),
    ))]
pub(super) async fn digitizations_xypts(
    axum::extract::State(state): axum::extract::State<AppState>,
    _auth: Auth,
    AppPath(digitization_id): AppPath<i64>,
    AppQuery(q): AppQuery<ExportQuery>,
) -> ApiResult<Response> {
    export(&state, digitization_id, q.convention, Form::Flat).await
}

/// The clicks as DLTdv's sparse TSV (`sparseSave.m`: a title, `nrows<TAB>ncols<TAB>nnz`, then
/// `row<TAB>col<TAB>value` per clicked coordinate, 1-based, column-major): the table of
/// `xypts.csv` (same rows, columns and convention) sized by the clicks rather than by the
/// trial's frames. DLTdv 8 loads it as `*xypts.tsv`; the marker names are not in it (DLTdv
/// keeps them in `pointNames.tsv`). Streamed.
#[utoipa::path(get, path = "/digitizations/{digitization_id}/xypts.tsv", tag = "digitizations",
    params(("digitization_id" = i64, Path, description = "The digitization's id"), ExportQuery),
    responses(
        (status = 200, description = "DLTdv sparse TSV", body = String, content_type = "text/tab-separated-values"),
        (status = 404, description = "No such digitization", body = crate::http::error::Problem),
    ))]
pub(super) async fn digitizations_xypts_tsv(
    axum::extract::State(state): axum::extract::State<AppState>,
    _auth: Auth,
    AppPath(digitization_id): AppPath<i64>,
    AppQuery(q): AppQuery<ExportQuery>,
) -> ApiResult<Response> {
    export(&state, digitization_id, q.convention, Form::Sparse).await
}

/// The two forms of a point file export (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Form {
    Flat,
    Sparse,
}

/// Largest chunk of an export's body: 64 KiB, a few hundred rows of a typical file.
const CHUNK_BYTES: usize = 64 * 1024;

/// The export of `digitization_id` in `form` (module docs), streamed.
async fn export(
    state: &AppState,
    digitization_id: i64,
    convention: Option<ImageConvention>,
    form: Form,
) -> ApiResult<Response> {
    let db = state.db.read();
    let d = store::digitizations::get(db, digitization_id)
        .await?
        .ok_or_else(|| ApiError::not_found("digitization", digitization_id))?;
    let trial = store::trials::get(db, d.trial_id)
        .await?
        .ok_or_else(|| ApiError::not_found("trial", d.trial_id))?;
    let trial_convention = ImageConvention::of_trial(&trial)?;
    let cameras = store::cameras::list(db, d.trial_id, store::Window::all())
        .await?
        .0;
    let markers = store::markers::list(db, d.trial_id).await?;
    let mut clicks = store::digitizations::points(db, digitization_id).await?;
    // Clicks stored before the bounds existed may index frames no file should hold; they are
    // left out (and logged) rather than sizing the file by them (crate::bounds).
    let limit = bounds::frame_limit(&trial);
    let before = clicks.len();
    clicks.retain(|c| bounds::frame_ok(c.frame, limit) && c.u.is_finite() && c.v.is_finite());
    if clicks.len() < before {
        tracing::warn!(
            digitization_id,
            skipped = before - clicks.len(),
            limit,
            "xypts export left out stored clicks outside the trial's frames or not finite"
        );
    }
    let rows = clicks
        .iter()
        .map(|p| p.frame + 1)
        .max()
        .unwrap_or(0)
        .max(trial.frame_count.min(limit)) as usize;
    let names: Vec<String> = markers.iter().map(|m| m.name.clone()).collect();
    let n_cameras = cameras.len();
    let cols = names.len() * n_cameras * 2;
    if form == Form::Flat {
        check_flat_size(rows, names.len(), n_cameras)?;
    }
    let (from, to): (
        recon::camera::ImageConvention,
        recon::camera::ImageConvention,
    ) = (
        trial_convention.into(),
        convention.unwrap_or(trial_convention).into(),
    );
    // (frame, column, value) of every clicked coordinate, in the file's columns.
    let mut values = Vec::with_capacity(clicks.len() * 2);
    for c in &clicks {
        let (Some(p), Some(k)) = (
            markers.iter().position(|m| m.marker_id == c.marker_id),
            cameras.iter().position(|cam| cam.camera_id == c.camera_id),
        ) else {
            continue;
        };
        let height = cameras[k].height_px as f64;
        let uv = from.convert_point(to, height, &Vector2::new(c.u, c.v));
        let col = (p * n_cameras + k) * 2;
        values.push((c.frame as usize, col, uv.x));
        values.push((c.frame as usize, col + 1, uv.y));
    }
    drop(clicks);
    let (media, chunks): (&str, Box<dyn Iterator<Item = Bytes> + Send>) = match form {
        Form::Flat => {
            let dialect = if names
                .iter()
                .enumerate()
                .all(|(i, n)| *n == format!("pt{}", i + 1))
            {
                Dialect::Dltdv83
            } else {
                Dialect::Dltdv84
            };
            let mut header =
                recon::formats::points::xypts_columns(&names, n_cameras, dialect).join(",");
            header.push('\n');
            // Clicks come sorted by frame, marker, camera: the values by frame, then column.
            (
                "text/csv; charset=utf-8",
                Box::new(FlatRows::new(header, rows, cols, values)),
            )
        }
        Form::Sparse => {
            // MATLAB's `find` order: by column, then row.
            values.sort_unstable_by_key(|&(row, col, _)| (col, row));
            let head = recon::formats::points::sparse_head(rows, cols, values.len());
            (
                "text/tab-separated-values; charset=utf-8",
                Box::new(SparseEntries {
                    head: Some(head),
                    values: values.into_iter(),
                }),
            )
        }
    };
    let stream = futures_util::stream::iter(chunks.map(Ok::<_, std::convert::Infallible>));
    Ok(([(header::CONTENT_TYPE, media)], Body::from_stream(stream)).into_response())
}

/// 413 when a flat file of `rows` frames × `markers` · `cameras` · 2 columns would pass
/// [`bounds::MAX_DENSE_CELLS`] (module docs), naming the sizes and the sparse form.
fn check_flat_size(rows: usize, markers: usize, cameras: usize) -> ApiResult<()> {
    let cols = markers * cameras * 2;
    if bounds::dense_cells(rows, cols).is_some() {
        return Ok(());
    }
    Err(ApiError::PayloadTooLarge(format!(
        "the flat xypts.csv would be {rows} rows (one per frame of the trial, its frame_count) × \
         {cols} columns ({markers} markers × {cameras} cameras × 2), more than the {} cells a \
         flat point file may hold; ask for xypts.tsv, DLTdv's sparse form of the same table, \
         sized by the clicks (DLTdv 8 loads it as well)",
        bounds::MAX_DENSE_CELLS
    )))
}

/// A flat file's chunks: the header, then one row per frame made from the values of that
/// frame (`NaN` elsewhere), each chunk at most about [`CHUNK_BYTES`].
struct FlatRows {
    header: Option<String>,
    rows: usize,
    next_row: usize,
    /// (frame, column, value), sorted by frame.
    values: std::vec::IntoIter<(usize, usize, f64)>,
    pending: Option<(usize, usize, f64)>,
    /// One row's values (reused).
    row: Vec<f64>,
    /// A row without clicks, written (copied) for every frame without any.
    empty_row: String,
}

impl FlatRows {
    fn new(header: String, rows: usize, cols: usize, values: Vec<(usize, usize, f64)>) -> Self {
        let mut empty_row = String::new();
        recon::formats::points::push_flat_row(&mut empty_row, &vec![f64::NAN; cols]);
        let mut values = values.into_iter();
        FlatRows {
            header: Some(header),
            rows,
            next_row: 0,
            pending: values.next(),
            values,
            row: vec![f64::NAN; cols],
            empty_row,
        }
    }
}

impl Iterator for FlatRows {
    type Item = Bytes;

    fn next(&mut self) -> Option<Bytes> {
        let mut out = self.header.take().unwrap_or_default();
        while self.next_row < self.rows && out.len() < CHUNK_BYTES {
            let r = self.next_row;
            self.next_row += 1;
            if self.pending.is_none_or(|(frame, _, _)| frame != r) {
                out.push_str(&self.empty_row);
                continue;
            }
            self.row.fill(f64::NAN);
            while let Some((frame, col, v)) = self.pending.filter(|p| p.0 == r) {
                debug_assert_eq!(frame, r);
                self.row[col] = v;
                self.pending = self.values.next();
            }
            recon::formats::points::push_flat_row(&mut out, &self.row);
        }
        (!out.is_empty()).then(|| Bytes::from(out))
    }
}

/// A sparse file's chunks: its head, then its entries (sorted column-major).
struct SparseEntries {
    head: Option<String>,
    values: std::vec::IntoIter<(usize, usize, f64)>,
}

impl Iterator for SparseEntries {
    type Item = Bytes;

    fn next(&mut self) -> Option<Bytes> {
        let mut out = self.head.take().unwrap_or_default();
        while out.len() < CHUNK_BYTES {
            let Some((row, col, v)) = self.values.next() else {
                break;
            };
            recon::formats::points::push_sparse_entry(&mut out, row, col, v);
        }
        (!out.is_empty()).then(|| Bytes::from(out))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn collect(chunks: impl Iterator<Item = Bytes>) -> (String, usize) {
        let mut text = String::new();
        let mut largest = 0;
        for c in chunks {
            largest = largest.max(c.len());
            text.push_str(std::str::from_utf8(&c).unwrap());
        }
        (text, largest)
    }

    /// Rows made from the values alone equal recon's dense writer, chunk by bounded chunk.
    #[test]
    fn flat_rows_from_values_equal_the_dense_file() {
        let names = vec!["pt1".to_string(), "pt2".to_string()];
        let rows = 20_000;
        let mut dense = XyPoints::new(names.clone(), 2, rows);
        let mut values = Vec::new();
        for (frame, p, k) in [(0, 0, 0), (0, 1, 1), (7, 1, 0), (19_999, 0, 1)] {
            let uv = Vector2::new(frame as f64 + 0.25, 3.5);
            dense.set(frame, p, k, Some(uv));
            let col = (p * 2 + k) * 2;
            values.extend([(frame, col, uv.x), (frame, col + 1, uv.y)]);
        }
        let mut header =
            recon::formats::points::xypts_columns(&names, 2, Dialect::Dltdv83).join(",");
        header.push('\n');
        let (text, largest) = collect(FlatRows::new(header, rows, 8, values.clone()));
        assert_eq!(
            text,
            recon::formats::points::write_xypts(&dense, Dialect::Dltdv83)
        );
        assert!(largest <= CHUNK_BYTES + 200, "{largest}");

        values.sort_unstable_by_key(|&(r, c, _)| (c, r));
        let head = recon::formats::points::sparse_head(rows, 8, values.len());
        let (text, _) = collect(SparseEntries {
            head: Some(head),
            values: values.into_iter(),
        });
        assert_eq!(text, recon::formats::points::write_sparse(&dense.table));
    }

    /// A 10⁶-frame trial of 256 markers in 6 cameras is refused as a flat file, naming the
    /// sparse one; 10⁶ frames of one marker in 3 cameras are not.
    #[test]
    fn flat_files_are_bounded_by_their_cells() {
        assert!(check_flat_size(1_000_000, 1, 3).is_ok());
        let Err(ApiError::PayloadTooLarge(detail)) = check_flat_size(1_000_000, 256, 6) else {
            panic!("not refused");
        };
        assert!(detail.contains("xypts.tsv"), "{detail}");
        assert!(check_flat_size(usize::MAX, 2, 2).is_err());
    }
}
