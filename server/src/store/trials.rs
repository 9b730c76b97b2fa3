//! The `trial` table.

use sqlx::{SqliteConnection, SqlitePool};

use super::{Window, now_ms};

/// A row of `trial`.
#[derive(Debug, Clone)]
pub struct Trial {
    pub trial_id: i64,
    pub study_id: i64,
    pub name: String,
    pub species: String,
    pub frame_rate_hz: f64,
    pub frame_count: i64,
    pub image_origin: String,
    pub first_pixel: i64,
    pub up_axis: String,
    pub notes: String,
    pub created_by: Option<i64>,
    pub version: i64,
    pub created_at: i64,
    pub updated_at: i64,
}

/// Inserts `trial` (its id, version and timestamps are ignored) and returns the new id.
pub async fn insert(tx: &mut SqliteConnection, t: &Trial) -> Result<i64, sqlx::Error> {
    let now = now_ms();
    sqlx::query_scalar!(
        r#"INSERT INTO trial (study_id, name, species, frame_rate_hz, frame_count, image_origin,
                              first_pixel, up_axis, notes, created_by, created_at, updated_at)
           VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $11)
           RETURNING trial_id AS "id!: i64""#,
        t.study_id,
        t.name,
        t.species,
        t.frame_rate_hz,
        t.frame_count,
        t.image_origin,
        t.first_pixel,
        t.up_axis,
        t.notes,
        t.created_by,
        now
    )
    .fetch_one(tx)
    .await
}

/// The trial with this id, if any.
pub async fn get(
    conn: impl sqlx::SqliteExecutor<'_>,
    trial_id: i64,
) -> Result<Option<Trial>, sqlx::Error> {
    sqlx::query_as!(
        Trial,
        r#"SELECT trial_id AS "trial_id!: i64", study_id, name, species, frame_rate_hz,
                  frame_count, image_origin, first_pixel, up_axis, notes, created_by, version,
                  created_at, updated_at
           FROM trial WHERE trial_id = $1"#,
        trial_id
    )
    .fetch_optional(conn)
    .await
}

/// A page of trials ordered by id, of one study or of all, and the total count.
pub async fn list(
    pool: &SqlitePool,
    study_id: Option<i64>,
    w: Window,
) -> Result<(Vec<Trial>, i64), sqlx::Error> {
    let rows = sqlx::query_as!(
        Trial,
        r#"SELECT trial_id AS "trial_id!: i64", study_id, name, species, frame_rate_hz,
                  frame_count, image_origin, first_pixel, up_axis, notes, created_by, version,
                  created_at, updated_at
           FROM trial WHERE ($1 IS NULL OR study_id = $1)
           ORDER BY trial_id LIMIT $2 OFFSET $3"#,
        study_id,
        w.limit,
        w.offset
    )
    .fetch_all(pool)
    .await?;
    let count = sqlx::query_scalar!(
        r#"SELECT count(*) AS "n!: i64" FROM trial WHERE ($1 IS NULL OR study_id = $1)"#,
        study_id
    )
    .fetch_one(pool)
    .await?;
    Ok((rows, count))
}

/// The number of trials in a study.
pub async fn count_in_study(tx: &mut SqliteConnection, study_id: i64) -> Result<i64, sqlx::Error> {
    sqlx::query_scalar!(
        r#"SELECT count(*) AS "n!: i64" FROM trial WHERE study_id = $1"#,
        study_id
    )
    .fetch_one(tx)
    .await
}

/// Writes the mutable fields of `t` and bumps its version.
pub async fn update(tx: &mut SqliteConnection, t: &Trial) -> Result<(), sqlx::Error> {
    let now = now_ms();
    sqlx::query!(
        "UPDATE trial SET name = $2, species = $3, frame_rate_hz = $4, frame_count = $5,
                image_origin = $6, first_pixel = $7, up_axis = $8, notes = $9,
                version = version + 1, updated_at = $10
         WHERE trial_id = $1",
        t.trial_id,
        t.name,
        t.species,
        t.frame_rate_hz,
        t.frame_count,
        t.image_origin,
        t.first_pixel,
        t.up_axis,
        t.notes,
        now
    )
    .execute(tx)
    .await?;
    Ok(())
}

/// Sets a trial's `frame_count` to `frames` if it is 0 (undeclared), as a camera's recording
/// fills it; whether it changed.
pub async fn fill_frame_count(
    tx: &mut SqliteConnection,
    trial_id: i64,
    frames: i64,
) -> Result<bool, sqlx::Error> {
    let now = now_ms();
    let r = sqlx::query!(
        "UPDATE trial SET frame_count = $2, version = version + 1, updated_at = $3
         WHERE trial_id = $1 AND frame_count = 0",
        trial_id,
        frames,
        now
    )
    .execute(tx)
    .await?;
    Ok(r.rows_affected() > 0)
}

/// The largest frame index the trial's data uses: clicks of any digitization, stored frames
/// and expert masks of any camera; `None` when it has none. A `frame_count` at or below it
/// would orphan that data.
pub async fn last_frame_used(
    tx: &mut SqliteConnection,
    trial_id: i64,
) -> Result<Option<i64>, sqlx::Error> {
    sqlx::query_scalar!(
        r#"SELECT max(f) AS "f?: i64" FROM (
               SELECT max(p.frame) AS f FROM point2d p
                 JOIN digitization d ON d.digitization_id = p.digitization_id
                WHERE d.trial_id = $1
               UNION ALL
               SELECT max(fr.frame) FROM frame fr
                 JOIN camera c ON c.camera_id = fr.camera_id WHERE c.trial_id = $1
               UNION ALL
               SELECT max(m.frame) FROM mask m
                 JOIN camera c ON c.camera_id = m.camera_id WHERE c.trial_id = $1)"#,
        trial_id
    )
    .fetch_one(tx)
    .await
}

/// What still belongs to a trial: `(kind, count)` for cameras, calibrations, digitizations
/// and wing templates, leaving out kinds with none.
pub async fn dependents(
    tx: &mut SqliteConnection,
    trial_id: i64,
) -> Result<Vec<(&'static str, i64)>, sqlx::Error> {
    let row = sqlx::query!(
        r#"SELECT (SELECT count(*) FROM camera WHERE trial_id = $1) AS "cameras!: i64",
                  (SELECT count(*) FROM calibration WHERE trial_id = $1) AS "calibrations!: i64",
                  (SELECT count(*) FROM digitization WHERE trial_id = $1) AS "digitizations!: i64",
                  (SELECT count(*) FROM wing_template WHERE trial_id = $1) AS "templates!: i64""#,
        trial_id
    )
    .fetch_one(tx)
    .await?;
    Ok([
        ("camera", row.cameras),
        ("calibration", row.calibrations),
        ("digitization", row.digitizations),
        ("wing template", row.templates),
    ]
    .into_iter()
    .filter(|(_, n)| *n > 0)
    .collect())
}

/// Deletes a trial and its marker names (the foreign keys refuse it while cameras,
/// calibrations, digitizations or templates refer to it).
pub async fn delete(tx: &mut SqliteConnection, trial_id: i64) -> Result<(), sqlx::Error> {
    sqlx::query!("DELETE FROM marker WHERE trial_id = $1", trial_id)
        .execute(&mut *tx)
        .await?;
    sqlx::query!("DELETE FROM trial WHERE trial_id = $1", trial_id)
        .execute(&mut *tx)
        .await?;
    Ok(())
}
