//! The `digitization` and `point2d` tables.

use serde::{Deserialize, Serialize};
use sqlx::{SqliteConnection, SqlitePool};
use utoipa::ToSchema;

use super::{Window, now_ms};

/// Where a digitization stands. Operators move their own forward (`new` → `in_progress` →
/// `completed`); admins may also reopen a completed one.
// Stored by its snake-case name (`sqlx::Type`); the same enum is the wire form.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema, sqlx::Type)]
#[serde(rename_all = "snake_case")]
#[sqlx(rename_all = "snake_case")]
pub enum DigitizationState {
    New,
    InProgress,
    Completed,
}

impl DigitizationState {
    /// The name, as stored and sent.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::New => "new",
            Self::InProgress => "in_progress",
            Self::Completed => "completed",
        }
    }
}

/// A row of `digitization`, with its number of clicks.
#[derive(Debug, Clone)]
pub struct Digitization {
    pub digitization_id: i64,
    pub trial_id: i64,
    pub operator_id: i64,
    pub state: DigitizationState,
    pub blind: bool,
    pub source: String,
    pub version: i64,
    pub created_at: i64,
    pub updated_at: i64,
    pub points: i64,
    /// The operator's display name, or user name if it has none.
    pub operator_name: String,
}

/// A click, with the marker's name.
#[derive(Debug, Clone)]
pub struct Point {
    pub marker_id: i64,
    pub marker: String,
    pub camera_id: i64,
    pub frame: i64,
    pub u: f64,
    pub v: f64,
}

/// Inserts an empty digitization and returns its id.
pub async fn insert(
    tx: &mut SqliteConnection,
    trial_id: i64,
    operator_id: i64,
    state: DigitizationState,
    source: &str,
) -> Result<i64, sqlx::Error> {
    let now = now_ms();
    sqlx::query_scalar!(
        r#"INSERT INTO digitization (trial_id, operator_id, state, source, created_at, updated_at)
           VALUES ($1, $2, $3, $4, $5, $5) RETURNING digitization_id AS "id!: i64""#,
        trial_id,
        operator_id,
        state,
        source,
        now
    )
    .fetch_one(tx)
    .await
}

/// Clicks per multi-row INSERT: 6 bound values each, well under SQLite's 32 766 variables per
/// statement.
const INSERT_BATCH: usize = 1000;

/// Writes every click of a DLTdv point file into a digitization: the file's point `p` becomes
/// the trial's marker of the same name (created if new), its camera `k` the trial's camera
/// `camera_ids[k]`, and each click goes through `convert(k, uv)` (an image-convention change).
/// Clicks go in multi-row statements of [`INSERT_BATCH`]: one statement per
/// click kept the writer for minutes on a 2-million-click file (issue 19, defect 4). The
/// statement text is built at run time (`QueryBuilder`), since its row count varies; the
/// columns and conflict rule are those of [`upsert_points`].
pub async fn insert_xypoints(
    tx: &mut SqliteConnection,
    trial_id: i64,
    digitization_id: i64,
    points: &nodus_recon::formats::points::XyPoints,
    camera_ids: &[i64],
    convert: impl Fn(usize, nalgebra::Vector2<f64>) -> nalgebra::Vector2<f64>,
) -> Result<(), sqlx::Error> {
    let mut rows: Vec<(i64, i64, i64, f64, f64)> = Vec::with_capacity(INSERT_BATCH);
    for (p, name) in points.names.iter().enumerate() {
        let marker_id = super::markers::ensure(&mut *tx, trial_id, name).await?;
        for frame in 0..points.frames() {
            for (k, camera_id) in camera_ids.iter().enumerate() {
                if let Some(uv) = points.get(frame, p, k) {
                    let uv = convert(k, uv);
                    rows.push((marker_id, *camera_id, frame as i64, uv.x, uv.y));
                    if rows.len() == INSERT_BATCH {
                        insert_batch(&mut *tx, digitization_id, &rows).await?;
                        rows.clear();
                    }
                }
            }
        }
    }
    if !rows.is_empty() {
        insert_batch(&mut *tx, digitization_id, &rows).await?;
    }
    Ok(())
}

/// Upserts a batch of clicks (marker, camera, frame, u, v) of a digitization in multi-row
/// statements of [`INSERT_BATCH`] (an autosave's 50 clicks are one statement instead of 50;
/// issue 21 item 5). A later row of the same key wins, as with one statement a click.
pub async fn upsert_points(
    tx: &mut SqliteConnection,
    digitization_id: i64,
    rows: &[(i64, i64, i64, f64, f64)],
) -> Result<(), sqlx::Error> {
    for chunk in rows.chunks(INSERT_BATCH) {
        insert_batch(&mut *tx, digitization_id, chunk).await?;
    }
    Ok(())
}

/// A digitization's version, state and blind flag, without [`get`]'s count of its clicks (a
/// scan of every click): what a write checks its precondition against.
pub async fn head(
    conn: impl sqlx::SqliteExecutor<'_>,
    digitization_id: i64,
) -> Result<Option<Head>, sqlx::Error> {
    sqlx::query_as!(
        Head,
        r#"SELECT version, state AS "state: DigitizationState", blind AS "blind: bool"
           FROM digitization WHERE digitization_id = $1"#,
        digitization_id
    )
    .fetch_optional(conn)
    .await
}

/// What [`head`] reads.
#[derive(Debug, Clone, Copy)]
pub struct Head {
    pub version: i64,
    pub state: DigitizationState,
    pub blind: bool,
}

/// One multi-row upsert of clicks (marker, camera, frame, u, v) of a digitization.
async fn insert_batch(
    tx: &mut SqliteConnection,
    digitization_id: i64,
    rows: &[(i64, i64, i64, f64, f64)],
) -> Result<(), sqlx::Error> {
    let mut q = sqlx::QueryBuilder::<sqlx::Sqlite>::new(
        "INSERT INTO point2d (digitization_id, marker_id, camera_id, frame, u, v) ",
    );
    q.push_values(rows, |mut b, &(marker_id, camera_id, frame, u, v)| {
        b.push_bind(digitization_id)
            .push_bind(marker_id)
            .push_bind(camera_id)
            .push_bind(frame)
            .push_bind(u)
            .push_bind(v);
    });
    q.push(
        " ON CONFLICT (digitization_id, frame, marker_id, camera_id) \
         DO UPDATE SET u = excluded.u, v = excluded.v",
    );
    q.build().execute(tx).await?;
    Ok(())
}

/// The digitization with this id, if any.
pub async fn get(
    conn: impl sqlx::SqliteExecutor<'_>,
    digitization_id: i64,
) -> Result<Option<Digitization>, sqlx::Error> {
    sqlx::query_as!(
        Digitization,
        r#"SELECT d.digitization_id AS "digitization_id!: i64", d.trial_id, d.operator_id,
                  d.state AS "state: DigitizationState", d.blind AS "blind: bool", d.source, d.version, d.created_at,
                  d.updated_at,
                  (SELECT count(*) FROM point2d p WHERE p.digitization_id = d.digitization_id)
                      AS "points!: i64",
                  (SELECT coalesce(nullif(u.display_name, ''), u.username) FROM user u
                    WHERE u.user_id = d.operator_id) AS "operator_name!: String"
           FROM digitization d WHERE d.digitization_id = $1"#,
        digitization_id
    )
    .fetch_optional(conn)
    .await
}

/// The operator's digitization of a trial, if any.
pub async fn of_operator(
    conn: impl sqlx::SqliteExecutor<'_>,
    trial_id: i64,
    operator_id: i64,
) -> Result<Option<i64>, sqlx::Error> {
    sqlx::query_scalar!(
        r#"SELECT digitization_id AS "id!: i64" FROM digitization
           WHERE trial_id = $1 AND operator_id = $2"#,
        trial_id,
        operator_id
    )
    .fetch_optional(conn)
    .await
}

/// A page of a trial's digitizations ordered by id, and their count.
pub async fn list(
    pool: &SqlitePool,
    trial_id: i64,
    w: Window,
) -> Result<(Vec<Digitization>, i64), sqlx::Error> {
    let rows = sqlx::query_as!(
        Digitization,
        r#"SELECT d.digitization_id AS "digitization_id!: i64", d.trial_id, d.operator_id,
                  d.state AS "state: DigitizationState", d.blind AS "blind: bool", d.source, d.version, d.created_at,
                  d.updated_at,
                  (SELECT count(*) FROM point2d p WHERE p.digitization_id = d.digitization_id)
                      AS "points!: i64",
                  (SELECT coalesce(nullif(u.display_name, ''), u.username) FROM user u
                    WHERE u.user_id = d.operator_id) AS "operator_name!: String"
           FROM digitization d WHERE d.trial_id = $1
           ORDER BY d.digitization_id LIMIT $2 OFFSET $3"#,
        trial_id,
        w.limit,
        w.offset
    )
    .fetch_all(pool)
    .await?;
    let count = sqlx::query_scalar!(
        r#"SELECT count(*) AS "n!: i64" FROM digitization WHERE trial_id = $1"#,
        trial_id
    )
    .fetch_one(pool)
    .await?;
    Ok((rows, count))
}

/// A trial's digitizations as `(digitization_id, operator_id, state)`, by id.
pub async fn states(
    conn: &mut SqliteConnection,
    trial_id: i64,
) -> Result<Vec<(i64, i64, DigitizationState)>, sqlx::Error> {
    let rows = sqlx::query!(
        r#"SELECT digitization_id AS "digitization_id!: i64", operator_id,
                  state AS "state: DigitizationState"
           FROM digitization WHERE trial_id = $1 ORDER BY digitization_id"#,
        trial_id
    )
    .fetch_all(&mut *conn)
    .await?;
    Ok(rows
        .into_iter()
        .map(|r| (r.digitization_id, r.operator_id, r.state))
        .collect())
}

/// Every click of a digitization, ordered by frame, marker and camera.
pub async fn points(
    conn: impl sqlx::SqliteExecutor<'_>,
    digitization_id: i64,
) -> Result<Vec<Point>, sqlx::Error> {
    sqlx::query_as!(
        Point,
        r#"SELECT p.marker_id, m.name AS marker, p.camera_id, p.frame, p.u, p.v
           FROM point2d p JOIN marker m ON m.marker_id = p.marker_id
           WHERE p.digitization_id = $1
           ORDER BY p.frame, m.ordinal, p.camera_id"#,
        digitization_id
    )
    .fetch_all(conn)
    .await
}

/// Deletes a digitization and its clicks.
pub async fn delete(tx: &mut SqliteConnection, digitization_id: i64) -> Result<(), sqlx::Error> {
    sqlx::query!(
        "DELETE FROM digitization WHERE digitization_id = $1",
        digitization_id
    )
    .execute(tx)
    .await?;
    Ok(())
}

/// Deletes one click, if present.
pub async fn delete_point(
    tx: &mut SqliteConnection,
    digitization_id: i64,
    marker_id: i64,
    camera_id: i64,
    frame: i64,
) -> Result<(), sqlx::Error> {
    sqlx::query!(
        "DELETE FROM point2d
         WHERE digitization_id = $1 AND marker_id = $2 AND camera_id = $3 AND frame = $4",
        digitization_id,
        marker_id,
        camera_id,
        frame
    )
    .execute(tx)
    .await?;
    Ok(())
}

/// Sets state and blind flag and bumps the version; returns the new version.
pub async fn update(
    tx: &mut SqliteConnection,
    digitization_id: i64,
    state: DigitizationState,
    blind: bool,
) -> Result<i64, sqlx::Error> {
    let now = now_ms();
    sqlx::query_scalar!(
        r#"UPDATE digitization SET state = $2, blind = $3, version = version + 1, updated_at = $4
           WHERE digitization_id = $1 RETURNING version AS "version!: i64""#,
        digitization_id,
        state,
        blind,
        now
    )
    .fetch_one(tx)
    .await
}

/// Appends an event to the digitization's log.
pub async fn append_event(
    tx: &mut SqliteConnection,
    digitization_id: i64,
    actor_id: i64,
    version: i64,
    kind: &str,
    payload_json: &str,
) -> Result<(), sqlx::Error> {
    let now = now_ms();
    sqlx::query!(
        "INSERT INTO digitization_event (digitization_id, actor_id, at, version, kind, payload_json)
         VALUES ($1, $2, $3, $4, $5, $6)",
        digitization_id,
        actor_id,
        now,
        version,
        kind,
        payload_json
    )
    .execute(tx)
    .await?;
    Ok(())
}

/// An entry of a digitization's log.
#[derive(Debug, Clone)]
pub struct Event {
    pub digitization_event_id: i64,
    pub actor_id: Option<i64>,
    pub at: i64,
    pub version: i64,
    pub kind: String,
    pub payload_json: String,
}

/// The log of a digitization after `since_version`, oldest first.
pub async fn events(
    pool: &SqlitePool,
    digitization_id: i64,
    since_version: i64,
    w: Window,
) -> Result<(Vec<Event>, i64), sqlx::Error> {
    let rows = sqlx::query_as!(
        Event,
        r#"SELECT digitization_event_id AS "digitization_event_id!: i64", actor_id, at, version,
                  kind, payload_json
           FROM digitization_event WHERE digitization_id = $1 AND version > $2
           ORDER BY digitization_event_id LIMIT $3 OFFSET $4"#,
        digitization_id,
        since_version,
        w.limit,
        w.offset
    )
    .fetch_all(pool)
    .await?;
    let count = sqlx::query_scalar!(
        r#"SELECT count(*) AS "n!: i64" FROM digitization_event
           WHERE digitization_id = $1 AND version > $2"#,
        digitization_id,
        since_version
    )
    .fetch_one(pool)
    .await?;
    Ok((rows, count))
}

/// Clicks of a digitization within frames `[from, to]` and, optionally, one camera.
pub async fn points_in(
    conn: impl sqlx::SqliteExecutor<'_>,
    digitization_id: i64,
    from: i64,
    to: i64,
    camera_id: Option<i64>,
) -> Result<Vec<Point>, sqlx::Error> {
    sqlx::query_as!(
        Point,
        r#"SELECT p.marker_id, m.name AS marker, p.camera_id, p.frame, p.u, p.v
           FROM point2d p JOIN marker m ON m.marker_id = p.marker_id
           WHERE p.digitization_id = $1 AND p.frame BETWEEN $2 AND $3
             AND ($4 IS NULL OR p.camera_id = $4)
           ORDER BY p.frame, m.ordinal, p.camera_id"#,
        digitization_id,
        from,
        to,
        camera_id
    )
    .fetch_all(conn)
    .await
}

/// Bumps the version after a batch of clicks; returns the new version.
pub async fn touch(tx: &mut SqliteConnection, digitization_id: i64) -> Result<i64, sqlx::Error> {
    let now = now_ms();
    sqlx::query_scalar!(
        r#"UPDATE digitization SET version = version + 1, updated_at = $2
           WHERE digitization_id = $1 RETURNING version AS "version!: i64""#,
        digitization_id,
        now
    )
    .fetch_one(tx)
    .await
}
