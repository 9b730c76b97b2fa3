//! The point files of a digitization, in and out: parsing an imported `xypts` file (flat CSV
//! or sparse TSV) and checking it against the trial before anything is written, and writing
//! the export block by block so that its memory is bounded whatever the trial's frame count
//! (issue 19, defects 5 and 7).

use nalgebra::Vector2;
use nodus_recon as recon;
use recon::formats::points::{Dialect, XyPoints};

use crate::http::error::{ApiError, ApiResult};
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

/// Cells (frames × columns) of one block of an `xypts` export: 2²⁰ f64, 8 MiB, whatever the
/// trial's frame count, so the response is streamed in memory bounded by this, not by frames.
const EXPORT_BLOCK_CELLS: usize = 1 << 20;

/// An `xypts` file written block by block: the first block with the header, each of at most
/// [`EXPORT_BLOCK_CELLS`] cells, filled from `clicks` (sorted by frame, all within `frames`).
pub(super) struct XyptsBlocks {
    pub(super) from: recon::camera::ImageConvention,
    pub(super) to: recon::camera::ImageConvention,
    /// The trial's markers' ids, in column order.
    pub(super) marker_ids: Vec<i64>,
    /// The trial's cameras' ids and heights (px, for the convention change), in column order.
    pub(super) cameras: Vec<(i64, f64)>,
    pub(super) names: Vec<String>,
    pub(super) dialect: Dialect,
    pub(super) clicks: Vec<store::digitizations::Point>,
    pub(super) next_click: usize,
    pub(super) next_frame: usize,
    pub(super) frames: usize,
    /// Whether the header (with the first block) has been written.
    pub(super) header_done: bool,
}

impl Iterator for XyptsBlocks {
    type Item = String;

    fn next(&mut self) -> Option<String> {
        if self.header_done && self.next_frame >= self.frames {
            return None;
        }
        let cols = (self.names.len() * self.cameras.len() * 2).max(1);
        let rows = (EXPORT_BLOCK_CELLS / cols)
            .max(1)
            .min(self.frames - self.next_frame);
        let mut table = XyPoints::new(self.names.clone(), self.cameras.len(), rows);
        let end = self.next_frame + rows;
        while let Some(c) = self.clicks.get(self.next_click) {
            let frame = c.frame as usize;
            if frame >= end {
                break;
            }
            self.next_click += 1;
            let (Some(p), Some(k)) = (
                self.marker_ids.iter().position(|m| *m == c.marker_id),
                self.cameras.iter().position(|cam| cam.0 == c.camera_id),
            ) else {
                continue;
            };
            let uv = self
                .from
                .convert_point(self.to, self.cameras[k].1, &Vector2::new(c.u, c.v));
            table.set(frame - self.next_frame, p, k, Some(uv));
        }
        self.next_frame = end;
        let header = !std::mem::replace(&mut self.header_done, true);
        Some(recon::formats::points::write_xypts_block(
            &table,
            self.dialect,
            header,
        ))
    }
}
