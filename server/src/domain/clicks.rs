//! A digitization's stored clicks as the field's table of them ([`XyPoints`]: frames ×
//! markers × cameras, `None` where not clicked), the form the pipeline reads and the `xypts`
//! export writes. The table is as long as the trial's declared frames or its last click,
//! whichever is later; clicks stored before the bounds existed ([`crate::bounds`]) may index
//! frames no table should hold, and each caller says what to do with them ([`in_bounds`]).

use nalgebra::Vector2;
use nodus_recon::formats::points::XyPoints;

use super::Result;
use crate::bounds;
use crate::store::{self, Db};
use store::digitizations::Point;

/// Whether a click lies within frames `0..limit` ([`bounds::frame_limit`]) and has finite
/// coordinates.
pub fn in_bounds(c: &Point, limit: i64) -> bool {
    bounds::frame_ok(c.frame, limit) && c.u.is_finite() && c.v.is_finite()
}

/// The frames of a table of `clicks` (all [`in_bounds`]): the trial's declared frame count or
/// one past the last clicked frame, whichever is more.
pub fn frame_count(trial: &store::trials::Trial, clicks: &[Point]) -> usize {
    let limit = bounds::frame_limit(trial);
    clicks
        .iter()
        .map(|p| p.frame + 1)
        .max()
        .unwrap_or(0)
        .max(trial.frame_count.min(limit)) as usize
}

/// The columns of a table: its markers' and cameras' ids, in column order.
pub struct Columns<'a> {
    pub marker_ids: &'a [i64],
    pub camera_ids: &'a [i64],
}

/// Fills `table`, whose row 0 is frame `first_frame`, from `clicks` (in bounds and within the
/// table's frames), each through `convert(k, uv)` for camera column `k`. Clicks of markers or
/// cameras not among `columns` are left out.
pub fn fill(
    table: &mut XyPoints,
    first_frame: usize,
    columns: &Columns<'_>,
    clicks: &[Point],
    convert: impl Fn(usize, Vector2<f64>) -> Vector2<f64>,
) {
    for c in clicks {
        let (Some(p), Some(k)) = (
            columns.marker_ids.iter().position(|m| *m == c.marker_id),
            columns
                .camera_ids
                .iter()
                .position(|cam| *cam == c.camera_id),
        ) else {
            continue;
        };
        let uv = convert(k, Vector2::new(c.u, c.v));
        table.set(c.frame as usize - first_frame, p, k, Some(uv));
    }
}

/// The table of `clicks` (all [`in_bounds`]) over `frames` frames, with a column pair per
/// marker (named `names`) and camera of `columns`, each click through `convert(k, uv)`.
pub fn table(
    names: Vec<String>,
    columns: &Columns<'_>,
    frames: usize,
    clicks: &[Point],
    convert: impl Fn(usize, Vector2<f64>) -> Vector2<f64>,
) -> XyPoints {
    let mut points = XyPoints::new(names, columns.camera_ids.len(), frames);
    fill(&mut points, 0, columns, clicks, convert);
    points
}

/// A digitization's clicks as an export writes them, with what their table needs.
pub struct Stored {
    pub trial: store::trials::Trial,
    /// The trial's cameras, in id order.
    pub cameras: Vec<store::cameras::Camera>,
    /// The trial's markers, in their order.
    pub markers: Vec<store::markers::Marker>,
    /// The clicks [`in_bounds`], ordered by frame, marker and camera.
    pub clicks: Vec<Point>,
    /// The table's frames ([`frame_count`]).
    pub frames: usize,
}

/// The clicks of digitization `d` of trial `trial_id` with the trial, its cameras and its
/// markers. Clicks out of bounds are left out (and logged) rather than sizing the table by
/// them.
///
/// # Errors
/// Not found without the trial.
pub async fn stored(db: &Db, trial_id: i64, digitization_id: i64) -> Result<Stored> {
    let conn = db.read();
    let trial = store::trials::get(conn, trial_id)
        .await?
        .ok_or_else(|| super::Error::not_found("trial", trial_id))?;
    let cameras = store::cameras::list(conn, trial_id, store::Window::all())
        .await?
        .0;
    let markers = store::markers::list(conn, trial_id).await?;
    let mut clicks = store::digitizations::points(conn, digitization_id).await?;
    let limit = bounds::frame_limit(&trial);
    let before = clicks.len();
    clicks.retain(|c| in_bounds(c, limit));
    if clicks.len() < before {
        tracing::warn!(
            digitization_id,
            skipped = before - clicks.len(),
            limit,
            "xypts export left out stored clicks outside the trial's frames or not finite"
        );
    }
    let frames = frame_count(&trial, &clicks);
    Ok(Stored {
        trial,
        cameras,
        markers,
        clicks,
        frames,
    })
}
