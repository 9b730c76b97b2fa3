//! Camera recordings (`recording`, migration 0012) and resumable uploads of them under way
//! (`recording_upload`). The recording's bytes are blobs (`images::insert_blob`); the staged
//! bytes of an upload are a file under the data directory, not a row.

use sqlx::SqliteConnection;

use super::now_ms;

/// A row of `recording`.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    pub camera_id: i64,
    /// `photron-mraw`, `phantom-cine`, `tiff-stack` or `video` (`nodus_footage::Format`).
    pub format: String,
    pub sha256: String,
    pub header_sha256: Option<String>,
    pub file_name: String,
    pub frames: i64,
    pub width_px: i64,
    pub height_px: i64,
    pub bit_depth: i64,
    pub frame_rate_hz: Option<f64>,
    pub first_frame: i64,
    pub exposure_s: Option<f64>,
    pub trigger_unix_s: Option<i64>,
    pub trigger_nanos: Option<i64>,
    /// `mono`, `bayer-green`, `rgb-green`, `luma` or `converted` (`nodus_footage::Grey`).
    pub grey: String,
    pub created_by: Option<i64>,
    pub created_at: i64,
}

/// Records a camera's recording (its blobs must be recorded first). Fails on the primary key
/// if the camera has one already.
pub async fn insert(tx: &mut SqliteConnection, r: &Recording) -> Result<(), sqlx::Error> {
    let now = now_ms();
    sqlx::query!(
        "INSERT INTO recording (camera_id, format, sha256, header_sha256, file_name, frames,
                                width_px, height_px, bit_depth, frame_rate_hz, first_frame,
                                exposure_s, trigger_unix_s, trigger_nanos, grey, created_by,
                                created_at)
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15, $16, $17)",
        r.camera_id,
        r.format,
        r.sha256,
        r.header_sha256,
        r.file_name,
        r.frames,
        r.width_px,
        r.height_px,
        r.bit_depth,
        r.frame_rate_hz,
        r.first_frame,
        r.exposure_s,
        r.trigger_unix_s,
        r.trigger_nanos,
        r.grey,
        r.created_by,
        now
    )
    .execute(tx)
    .await?;
    Ok(())
}

/// A camera's recording, if it has one.
pub async fn get(
    conn: impl sqlx::SqliteExecutor<'_>,
    camera_id: i64,
) -> Result<Option<Recording>, sqlx::Error> {
    sqlx::query_as!(
        Recording,
        r#"SELECT camera_id AS "camera_id!: i64", format, sha256, header_sha256, file_name,
                  frames, width_px, height_px, bit_depth, frame_rate_hz, first_frame,
                  exposure_s, trigger_unix_s, trigger_nanos, grey, created_by, created_at
           FROM recording WHERE camera_id = $1"#,
        camera_id
    )
    .fetch_optional(conn)
    .await
}

/// Deletes a camera's recording; whether it had one. The blob files stay until `nodus gc`.
pub async fn delete(tx: &mut SqliteConnection, camera_id: i64) -> Result<bool, sqlx::Error> {
    let r = sqlx::query!("DELETE FROM recording WHERE camera_id = $1", camera_id)
        .execute(tx)
        .await?;
    Ok(r.rows_affected() > 0)
}

/// The recordings of a trial's cameras, by camera id.
pub async fn of_trial(
    conn: impl sqlx::SqliteExecutor<'_>,
    trial_id: i64,
) -> Result<Vec<Recording>, sqlx::Error> {
    sqlx::query_as!(
        Recording,
        r#"SELECT r.camera_id AS "camera_id!: i64", r.format, r.sha256, r.header_sha256,
                  r.file_name, r.frames, r.width_px, r.height_px, r.bit_depth, r.frame_rate_hz,
                  r.first_frame, r.exposure_s, r.trigger_unix_s, r.trigger_nanos, r.grey,
                  r.created_by, r.created_at
           FROM recording r JOIN camera c ON c.camera_id = r.camera_id
           WHERE c.trial_id = $1 ORDER BY r.camera_id"#,
        trial_id
    )
    .fetch_all(conn)
    .await
}

/// A resumable upload under way.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Upload {
    pub camera_id: i64,
    pub total_bytes: i64,
    pub created_by: Option<i64>,
    pub started_at: i64,
    pub updated_at: i64,
}

/// The upload under way to a camera, if any.
pub async fn upload(
    conn: impl sqlx::SqliteExecutor<'_>,
    camera_id: i64,
) -> Result<Option<Upload>, sqlx::Error> {
    sqlx::query_as!(
        Upload,
        r#"SELECT camera_id AS "camera_id!: i64", total_bytes, created_by, started_at, updated_at
           FROM recording_upload WHERE camera_id = $1"#,
        camera_id
    )
    .fetch_optional(conn)
    .await
}

/// Starts (or restarts) an upload of `total_bytes` to a camera.
pub async fn start_upload(
    tx: &mut SqliteConnection,
    camera_id: i64,
    total_bytes: i64,
    user_id: i64,
) -> Result<(), sqlx::Error> {
    let now = now_ms();
    sqlx::query!(
        "INSERT INTO recording_upload (camera_id, total_bytes, created_by, started_at, updated_at)
         VALUES ($1, $2, $3, $4, $4)
         ON CONFLICT (camera_id) DO UPDATE SET total_bytes = excluded.total_bytes,
             created_by = excluded.created_by, started_at = excluded.started_at,
             updated_at = excluded.updated_at",
        camera_id,
        total_bytes,
        user_id,
        now
    )
    .execute(tx)
    .await?;
    Ok(())
}

/// Notes that an upload received more bytes.
pub async fn touch_upload(tx: &mut SqliteConnection, camera_id: i64) -> Result<(), sqlx::Error> {
    let now = now_ms();
    sqlx::query!(
        "UPDATE recording_upload SET updated_at = $2 WHERE camera_id = $1",
        camera_id,
        now
    )
    .execute(tx)
    .await?;
    Ok(())
}

/// Ends an upload (finished or abandoned); whether one was under way.
pub async fn end_upload(tx: &mut SqliteConnection, camera_id: i64) -> Result<bool, sqlx::Error> {
    let r = sqlx::query!(
        "DELETE FROM recording_upload WHERE camera_id = $1",
        camera_id
    )
    .execute(tx)
    .await?;
    Ok(r.rows_affected() > 0)
}

/// The uploads under way to a trial's cameras, by camera id.
pub async fn uploads_of_trial(
    conn: impl sqlx::SqliteExecutor<'_>,
    trial_id: i64,
) -> Result<Vec<Upload>, sqlx::Error> {
    sqlx::query_as!(
        Upload,
        r#"SELECT u.camera_id AS "camera_id!: i64", u.total_bytes, u.created_by, u.started_at,
                  u.updated_at
           FROM recording_upload u JOIN camera c ON c.camera_id = u.camera_id
           WHERE c.trial_id = $1 ORDER BY u.camera_id"#,
        trial_id
    )
    .fetch_all(conn)
    .await
}

/// Every camera with an upload under way (for sweeping staged files nothing refers to).
pub async fn uploads(conn: impl sqlx::SqliteExecutor<'_>) -> Result<Vec<i64>, sqlx::Error> {
    sqlx::query_scalar!(r#"SELECT camera_id AS "c!: i64" FROM recording_upload"#)
        .fetch_all(conn)
        .await
}
