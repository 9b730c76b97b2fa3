//! Digitizing: one operator's clicks on a trial. A digitization is started empty ([`create`])
//! or from an imported point file ([`import`]), moves through its states ([`change`]: `new` →
//! `in_progress` → `completed`, reopened only by those allowed to) and takes batches of clicks
//! ([`write_points`]); every change is one write transaction that also appends an entry to
//! the digitization's event log.

use std::collections::HashMap;

use nodus_recon as recon;
use recon::formats::points::XyPoints;
use serde::Serialize;

use super::convention::ImageConvention;
use super::{Error, Precondition, Result};
use crate::auth::Role;
use crate::bounds;
use crate::store::{self, Db};
use store::digitizations::Digitization;
use store::digitizations::DigitizationState::{self, Completed, New};

/// Most clicks one batch may upsert or delete.
pub const MAX_BATCH: usize = 10_000;

/// Longest marker name, in characters.
const MAX_MARKER_NAME: usize = 100;

/// The digitization with this id; not found otherwise.
pub async fn get(
    conn: impl sqlx::SqliteExecutor<'_>,
    digitization_id: i64,
) -> Result<Digitization> {
    store::digitizations::get(conn, digitization_id)
        .await?
        .ok_or_else(|| Error::not_found("digitization", digitization_id))
}

/// The digitization's operator `operator_id` exists and may digitize (not a viewer); invalid
/// `operator_id` otherwise. Creation and import check the same way.
pub async fn check_operator(db: &Db, operator_id: i64) -> Result<()> {
    match store::users::get(db.read(), operator_id).await? {
        Some(u) if u.role != Role::Viewer.as_str() => Ok(()),
        Some(_) => Err(Error::invalid("operator_id", "viewers cannot digitize")),
        None => Err(Error::invalid(
            "operator_id",
            format!("user {operator_id} does not exist"),
        )),
    }
}

/// Starts `operator_id`'s empty digitization of a trial, in blind mode if `blind`.
///
/// # Errors
/// Invalid `operator_id` (see [`check_operator`]); not found without the trial; a conflict if
/// the operator already has a digitization of it.
pub async fn create(db: &Db, trial_id: i64, operator_id: i64, blind: bool) -> Result<Digitization> {
    check_operator(db, operator_id).await?;
    let mut tx = db.begin_write().await?;
    if store::trials::get(&mut *tx, trial_id).await?.is_none() {
        return Err(Error::not_found("trial", trial_id));
    }
    if store::digitizations::of_operator(&mut *tx, trial_id, operator_id)
        .await?
        .is_some()
    {
        return Err(Error::Conflict(format!(
            "user {operator_id} already has a digitization of trial {trial_id}"
        )));
    }
    let id = store::digitizations::insert(&mut tx, trial_id, operator_id, New, "manual").await?;
    let mut d = get(&mut *tx, id).await?;
    if blind {
        d.version = store::digitizations::update(&mut tx, id, New, true).await?;
        d.blind = true;
    }
    tx.commit().await?;
    Ok(d)
}

/// A change of a digitization's state or blind flag (`None`: unchanged).
pub struct Change {
    pub state: Option<DigitizationState>,
    pub blind: Option<bool>,
    /// Whether the state may move back (admins reopen a digitization).
    pub may_reopen: bool,
}

/// Applies `change` to a digitization, logged as a `state` event by `actor_id`, and returns
/// it as changed.
///
/// # Errors
/// Not found; a failed `precondition`; a conflict for a backward move without
/// [`Change::may_reopen`].
pub async fn change(
    db: &Db,
    digitization_id: i64,
    precondition: &impl Precondition,
    actor_id: i64,
    change: Change,
) -> Result<Digitization> {
    let mut tx = db.begin_write().await?;
    let d = get(&mut *tx, digitization_id).await?;
    precondition.check_version(d.version)?;
    let from = d.state;
    let to = change.state.unwrap_or(from);
    let forward = (to as u8) >= (from as u8);
    if !forward && !change.may_reopen {
        return Err(Error::Conflict(format!(
            "{} → {}: only admins reopen a digitization",
            from.as_str(),
            to.as_str()
        )));
    }
    let blind = change.blind.unwrap_or(d.blind);
    let version = store::digitizations::update(&mut tx, digitization_id, to, blind).await?;
    let payload = serde_json::json!({"state": to.as_str(), "blind": blind});
    store::digitizations::append_event(
        &mut tx,
        digitization_id,
        actor_id,
        version,
        "state",
        &payload.to_string(),
    )
    .await?;
    let d = get(&mut *tx, digitization_id).await?;
    tx.commit().await?;
    Ok(d)
}

/// One click to store: marker `marker` seen by `camera_id` in frame `frame` at (u, v) px in
/// the trial's image convention. Serialized as the event log records it.
#[derive(Debug, Clone, Serialize)]
pub struct Click {
    pub marker: String,
    pub camera_id: i64,
    pub frame: i64,
    pub u: f64,
    pub v: f64,
}

/// A click to remove.
#[derive(Debug, Clone, Serialize)]
pub struct ClickKey {
    pub marker: String,
    pub camera_id: i64,
    pub frame: i64,
}

/// A batch of clicks, applied in one transaction: deletes first, then upserts. Serialized as
/// the event log records it (the batch as sent).
#[derive(Debug, Serialize)]
pub struct Batch {
    pub upserts: Vec<Click>,
    pub deletes: Vec<ClickKey>,
}

/// What a batch did.
pub struct Written {
    /// The digitization's version after the batch.
    pub version: i64,
    pub upserted: usize,
    pub deleted: usize,
}

/// Writes a batch of clicks into digitization `d`, logged as one `points` event by
/// `actor_id`. A `new` digitization becomes `in_progress`; a `completed` one must be reopened
/// first. Deleting a click that is not stored does nothing.
///
/// # Errors
/// Invalid `upserts` (more than [`MAX_BATCH`], or more markers than [`bounds::MAX_MARKERS`])
/// or `upserts[i].<field>` (a camera of another trial, a frame or coordinate out of bounds, a
/// marker name empty or too long); a failed `precondition`; a conflict if it is completed.
pub async fn write_points(
    db: &Db,
    d: &Digitization,
    actor_id: i64,
    precondition: &impl Precondition,
    batch: &Batch,
) -> Result<Written> {
    if batch.upserts.len() > MAX_BATCH || batch.deletes.len() > MAX_BATCH {
        return Err(Error::invalid(
            "upserts",
            format!("at most {MAX_BATCH} clicks a batch"),
        ));
    }
    check_clicks(db, d.trial_id, &batch.upserts).await?;
    let digitization_id = d.digitization_id;
    let mut tx = db.begin_write().await?;
    let now = store::digitizations::head(&mut *tx, digitization_id)
        .await?
        .ok_or_else(|| Error::not_found("digitization", digitization_id))?;
    precondition.check_version(now.version)?;
    if now.state == DigitizationState::Completed {
        return Err(Error::Conflict(format!(
            "digitization {digitization_id} is completed; an admin must reopen it first"
        )));
    }
    let markers = store::markers::list(&mut *tx, d.trial_id).await?;
    check_marker_room(d.trial_id, &markers, &batch.upserts)?;
    let mut deleted = 0;
    for k in &batch.deletes {
        if let Some(m) = markers.iter().find(|m| m.name == k.marker) {
            store::digitizations::delete_point(
                &mut tx,
                digitization_id,
                m.marker_id,
                k.camera_id,
                k.frame,
            )
            .await?;
            deleted += 1;
        }
    }
    // The batch's marker ids: the trial's, and new names created once each.
    let mut ids: HashMap<&str, i64> = markers
        .iter()
        .map(|m| (m.name.as_str(), m.marker_id))
        .collect();
    let mut rows = Vec::with_capacity(batch.upserts.len());
    for p in &batch.upserts {
        let marker_id = match ids.get(p.marker.as_str()) {
            Some(&id) => id,
            None => {
                let id = store::markers::ensure(&mut tx, d.trial_id, &p.marker).await?;
                ids.insert(&p.marker, id);
                id
            }
        };
        rows.push((marker_id, p.camera_id, p.frame, p.u, p.v));
    }
    store::digitizations::upsert_points(&mut tx, digitization_id, &rows).await?;
    let version = if now.state == DigitizationState::New {
        let in_progress = DigitizationState::InProgress;
        store::digitizations::update(&mut tx, digitization_id, in_progress, now.blind).await?
    } else {
        store::digitizations::touch(&mut tx, digitization_id).await?
    };
    let payload = serde_json::to_string(batch)?;
    store::digitizations::append_event(
        &mut tx,
        digitization_id,
        actor_id,
        version,
        "points",
        &payload,
    )
    .await?;
    tx.commit().await?;
    Ok(Written {
        version,
        upserted: batch.upserts.len(),
        deleted,
    })
}

/// Each click names a camera of the trial, a frame within its bounds, coordinates within the
/// camera's ([`bounds::coord_range`]) and a marker name of 1 to 100 characters; invalid
/// `upserts[i].<field>` for the first that does not.
async fn check_clicks(db: &Db, trial_id: i64, clicks: &[Click]) -> Result<()> {
    let cameras = store::cameras::list(db.read(), trial_id, store::Window::all())
        .await?
        .0;
    let trial = store::trials::get(db.read(), trial_id)
        .await?
        .ok_or_else(|| Error::not_found("trial", trial_id))?;
    let limit = bounds::frame_limit(&trial);
    for (i, p) in clicks.iter().enumerate() {
        let Some(cam) = cameras.iter().find(|c| c.camera_id == p.camera_id) else {
            return Err(Error::invalid(
                format!("upserts[{i}].camera_id"),
                format!("camera {} is not a camera of trial {trial_id}", p.camera_id),
            ));
        };
        if !bounds::frame_ok(p.frame, limit) {
            return Err(Error::invalid(
                format!("upserts[{i}].frame"),
                format!(
                    "must be 0 to {} (trial {trial_id} has {limit} frames)",
                    limit - 1
                ),
            ));
        }
        for (field, x, size) in [("u", p.u, cam.width_px), ("v", p.v, cam.height_px)] {
            let range = bounds::coord_range(size);
            if !(x.is_finite() && range.contains(&x)) {
                return Err(Error::invalid(
                    format!("upserts[{i}].{field}"),
                    format!(
                        "must be a finite number of px from {} to {} (camera {} is {}×{} px)",
                        range.start(),
                        range.end(),
                        cam.name,
                        cam.width_px,
                        cam.height_px
                    ),
                ));
            }
        }
        if p.marker.trim().is_empty() || p.marker.chars().count() > MAX_MARKER_NAME {
            return Err(Error::invalid(
                format!("upserts[{i}].marker"),
                "1 to 100 characters",
            ));
        }
    }
    Ok(())
}

/// The trial keeps at most [`bounds::MAX_MARKERS`] markers once the clicks' new names are
/// added; invalid `upserts` otherwise.
fn check_marker_room(
    trial_id: i64,
    markers: &[store::markers::Marker],
    clicks: &[Click],
) -> Result<()> {
    let mut new_names: Vec<&str> = clicks
        .iter()
        .map(|p| p.marker.as_str())
        .filter(|n| !markers.iter().any(|m| m.name == *n))
        .collect();
    new_names.sort_unstable();
    new_names.dedup();
    if markers.len() + new_names.len() > bounds::MAX_MARKERS {
        return Err(Error::invalid(
            "upserts",
            format!(
                "trial {trial_id} would have {} markers; at most {}",
                markers.len() + new_names.len(),
                bounds::MAX_MARKERS
            ),
        ));
    }
    Ok(())
}

/// The width and height (px) of each of `camera_ids`; invalid `cameras` if one is not a camera
/// of the trial.
pub async fn camera_sizes(db: &Db, trial_id: i64, camera_ids: &[i64]) -> Result<Vec<(i64, i64)>> {
    let mut sizes = Vec::with_capacity(camera_ids.len());
    for id in camera_ids {
        match store::cameras::get(db.read(), *id).await? {
            Some(c) if c.trial_id == trial_id => sizes.push((c.width_px, c.height_px)),
            _ => {
                return Err(Error::invalid(
                    "cameras",
                    format!("camera {id} is not a camera of trial {trial_id}"),
                ));
            }
        }
    }
    Ok(sizes)
}

/// An imported point file, parsed and checked against the trial's cameras.
pub struct Import<'a> {
    pub trial_id: i64,
    /// Whose digitization it becomes.
    pub operator_id: i64,
    /// Who imports it (logged).
    pub actor_id: i64,
    pub points: &'a XyPoints,
    /// The trial's camera for each of the file's cameras.
    pub camera_ids: &'a [i64],
    /// The file's image convention (logged).
    pub convention: ImageConvention,
}

/// Stores an imported point file as `operator_id`'s completed digitization, each click passed
/// through `convert(k, uv)` (camera `k`'s change to the trial's convention), logged as an
/// `import` event.
///
/// # Errors
/// Invalid `body` if the trial would have more than [`bounds::MAX_MARKERS`] markers; a
/// conflict if the operator already has a digitization of the trial.
pub async fn import(
    db: &Db,
    file: Import<'_>,
    convert: impl Fn(usize, nalgebra::Vector2<f64>) -> nalgebra::Vector2<f64>,
) -> Result<Digitization> {
    let Import {
        trial_id,
        operator_id,
        points,
        camera_ids,
        ..
    } = file;
    let known = store::markers::list(db.read(), trial_id).await?;
    let added = points
        .names
        .iter()
        .filter(|n| !known.iter().any(|m| &m.name == *n))
        .count();
    if known.len() + added > bounds::MAX_MARKERS {
        return Err(Error::invalid(
            "body",
            format!(
                "the trial would have {} markers; at most {}",
                known.len() + added,
                bounds::MAX_MARKERS
            ),
        ));
    }
    let mut tx = db.begin_write().await?;
    if store::digitizations::of_operator(&mut *tx, trial_id, operator_id)
        .await?
        .is_some()
    {
        return Err(Error::Conflict(format!(
            "user {operator_id} already has a digitization of trial {trial_id}; delete it first"
        )));
    }
    let id =
        store::digitizations::insert(&mut tx, trial_id, operator_id, Completed, "import").await?;
    store::digitizations::insert_xypoints(&mut tx, trial_id, id, points, camera_ids, convert)
        .await?;
    let payload = serde_json::json!({
        "file_frames": points.frames(), "markers": points.names, "cameras": camera_ids,
        "convention": file.convention,
    });
    store::digitizations::append_event(
        &mut tx,
        id,
        file.actor_id,
        1,
        "import",
        &payload.to_string(),
    )
    .await?;
    let row = get(&mut *tx, id).await?;
    tx.commit().await?;
    Ok(row)
}
