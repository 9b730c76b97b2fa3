//! Frames as uploaded (`frame` with the columns of migration 0007), camera offsets
//! (`camera_sync`), derived display images (`derived_image`) and expert masks with their
//! polygons (`mask`). The blob rows themselves are `images::insert_blob`.

use sqlx::SqliteConnection;

use super::{Window, now_ms};

/// A row of `frame` with its blob's media type.
#[derive(Debug, Clone)]
pub struct Frame {
    pub camera_id: i64,
    pub frame: i64,
    pub sha256: String,
    pub width_px: i64,
    pub height_px: i64,
    pub bit_depth: i64,
    /// The 8-bit PNG served instead of the original, if the original is not browser-ready.
    pub display_sha256: Option<String>,
    /// The original's media type.
    pub media_type: String,
    pub created_by: Option<i64>,
    pub created_at: i64,
}

/// A new frame.
#[derive(Debug, Clone)]
pub struct NewFrame {
    pub camera_id: i64,
    pub frame: i64,
    pub sha256: String,
    pub width_px: i64,
    pub height_px: i64,
    pub bit_depth: i64,
    pub display_sha256: Option<String>,
    pub created_by: Option<i64>,
}

/// Inserts a frame (the blobs must be recorded first).
pub async fn insert(tx: &mut SqliteConnection, f: &NewFrame) -> Result<(), sqlx::Error> {
    let now = now_ms();
    sqlx::query!(
        "INSERT INTO frame (camera_id, frame, sha256, width_px, height_px, bit_depth,
                            display_sha256, created_by, created_at)
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9)",
        f.camera_id,
        f.frame,
        f.sha256,
        f.width_px,
        f.height_px,
        f.bit_depth,
        f.display_sha256,
        f.created_by,
        now
    )
    .execute(tx)
    .await?;
    Ok(())
}

/// One frame of a camera, if stored.
pub async fn get(
    conn: impl sqlx::SqliteExecutor<'_>,
    camera_id: i64,
    frame: i64,
) -> Result<Option<Frame>, sqlx::Error> {
    sqlx::query_as!(
        Frame,
        r#"SELECT f.camera_id AS "camera_id!: i64", f.frame AS "frame!: i64", f.sha256,
                  f.width_px, f.height_px, f.bit_depth, f.display_sha256, b.media_type,
                  f.created_by, f.created_at
           FROM frame f JOIN blob b ON b.sha256 = f.sha256
           WHERE f.camera_id = $1 AND f.frame = $2"#,
        camera_id,
        frame
    )
    .fetch_optional(conn)
    .await
}

/// A page of a camera's frames by index, and their total number.
pub async fn list(
    conn: &mut SqliteConnection,
    camera_id: i64,
    w: Window,
) -> Result<(Vec<Frame>, i64), sqlx::Error> {
    let rows = sqlx::query_as!(
        Frame,
        r#"SELECT f.camera_id AS "camera_id!: i64", f.frame AS "frame!: i64", f.sha256,
                  f.width_px, f.height_px, f.bit_depth, f.display_sha256, b.media_type,
                  f.created_by, f.created_at
           FROM frame f JOIN blob b ON b.sha256 = f.sha256
           WHERE f.camera_id = $1 ORDER BY f.frame LIMIT $2 OFFSET $3"#,
        camera_id,
        w.limit,
        w.offset
    )
    .fetch_all(&mut *conn)
    .await?;
    let count = super::images::frame_count(&mut *conn, camera_id).await?;
    Ok((rows, count))
}

/// The size of some stored frame of a camera (all have the same), if it has any.
pub async fn any_size(
    conn: impl sqlx::SqliteExecutor<'_>,
    camera_id: i64,
) -> Result<Option<(i64, i64)>, sqlx::Error> {
    let row = sqlx::query!(
        "SELECT width_px, height_px FROM frame WHERE camera_id = $1 LIMIT 1",
        camera_id
    )
    .fetch_optional(conn)
    .await?;
    Ok(row.map(|r| (r.width_px, r.height_px)))
}

/// Deletes a frame; whether it existed. Blob files stay (other rows may share them).
pub async fn delete(
    tx: &mut SqliteConnection,
    camera_id: i64,
    frame: i64,
) -> Result<bool, sqlx::Error> {
    let r = sqlx::query!(
        "DELETE FROM frame WHERE camera_id = $1 AND frame = $2",
        camera_id,
        frame
    )
    .execute(tx)
    .await?;
    Ok(r.rows_affected() > 0)
}

/// Per camera of a trial: its frames' count and index range (uploaded images, or its
/// recording's frames 0 … n − 1), and its offset.
#[derive(Debug, Clone)]
pub struct CameraFrames {
    pub camera_id: i64,
    pub name: String,
    pub width_px: i64,
    pub height_px: i64,
    pub frames: i64,
    pub first_frame: Option<i64>,
    pub last_frame: Option<i64>,
    pub offset_frames: f64,
}

/// [`CameraFrames`] of every camera of a trial, by camera name.
pub async fn trial_summary(
    conn: impl sqlx::SqliteExecutor<'_>,
    trial_id: i64,
) -> Result<Vec<CameraFrames>, sqlx::Error> {
    sqlx::query_as!(
        CameraFrames,
        r#"SELECT c.camera_id AS "camera_id!: i64", c.name AS "name!", c.width_px AS "width_px!",
                  c.height_px AS "height_px!",
                  count(f.frame) + coalesce(r.frames, 0) AS "frames!: i64",
                  coalesce(min(f.frame), iif(r.frames IS NULL, NULL, 0)) AS "first_frame?: i64",
                  coalesce(max(f.frame), r.frames - 1) AS "last_frame?: i64",
                  coalesce(s.offset_frames, 0.0) AS "offset_frames!: f64"
           FROM camera c
           LEFT JOIN frame f ON f.camera_id = c.camera_id
           LEFT JOIN recording r ON r.camera_id = c.camera_id
           LEFT JOIN camera_sync s ON s.camera_id = c.camera_id
           WHERE c.trial_id = $1
           GROUP BY c.camera_id ORDER BY c.name"#,
        trial_id
    )
    .fetch_all(conn)
    .await
}

/// A camera's frame offset (0 if never set).
pub async fn offset(
    conn: impl sqlx::SqliteExecutor<'_>,
    camera_id: i64,
) -> Result<f64, sqlx::Error> {
    let v = sqlx::query_scalar!(
        r#"SELECT offset_frames AS "o!: f64" FROM camera_sync WHERE camera_id = $1"#,
        camera_id
    )
    .fetch_optional(conn)
    .await?;
    Ok(v.unwrap_or(0.0))
}

/// Sets a camera's frame offset.
pub async fn set_offset(
    tx: &mut SqliteConnection,
    camera_id: i64,
    offset_frames: f64,
    user_id: i64,
) -> Result<(), sqlx::Error> {
    let now = now_ms();
    sqlx::query!(
        "INSERT INTO camera_sync (camera_id, offset_frames, updated_by, updated_at)
         VALUES ($1, $2, $3, $4)
         ON CONFLICT (camera_id) DO UPDATE SET offset_frames = excluded.offset_frames,
             updated_by = excluded.updated_by, updated_at = excluded.updated_at",
        camera_id,
        offset_frames,
        user_id,
        now
    )
    .execute(tx)
    .await?;
    Ok(())
}

/// The cached derived image of a blob for a recipe, if made before.
pub async fn derived(
    conn: impl sqlx::SqliteExecutor<'_>,
    source_sha256: &str,
    recipe: &str,
) -> Result<Option<String>, sqlx::Error> {
    sqlx::query_scalar!(
        "SELECT sha256 FROM derived_image WHERE source_sha256 = $1 AND recipe = $2",
        source_sha256,
        recipe
    )
    .fetch_optional(conn)
    .await
}

/// Records a derived image (the blob must be recorded first).
pub async fn insert_derived(
    tx: &mut SqliteConnection,
    source_sha256: &str,
    recipe: &str,
    sha256: &str,
) -> Result<(), sqlx::Error> {
    sqlx::query!(
        "INSERT INTO derived_image (source_sha256, recipe, sha256) VALUES ($1, $2, $3)
         ON CONFLICT DO NOTHING",
        source_sha256,
        recipe,
        sha256
    )
    .execute(tx)
    .await?;
    Ok(())
}

/// A row of `mask` with its camera's name.
#[derive(Debug, Clone)]
pub struct MaskRow {
    pub camera_id: i64,
    pub camera: String,
    pub wing: String,
    pub frame: i64,
    pub sha256: String,
    pub created_by: Option<i64>,
    pub created_at: i64,
    pub polygon_json: Option<String>,
}

/// Sets the expert mask of one wing in one camera and frame; whether it replaced one.
pub async fn upsert_mask(
    tx: &mut SqliteConnection,
    camera_id: i64,
    wing: &str,
    frame: i64,
    sha256: &str,
    created_by: i64,
    polygon_json: Option<&str>,
) -> Result<bool, sqlx::Error> {
    let existed = get_mask(&mut *tx, camera_id, frame, wing).await?.is_some();
    let now = now_ms();
    sqlx::query!(
        "INSERT INTO mask (camera_id, wing, frame, sha256, created_by, created_at, polygon_json)
         VALUES ($1, $2, $3, $4, $5, $6, $7)
         ON CONFLICT (camera_id, wing, frame)
         DO UPDATE SET sha256 = excluded.sha256, created_by = excluded.created_by,
                       created_at = excluded.created_at, polygon_json = excluded.polygon_json",
        camera_id,
        wing,
        frame,
        sha256,
        created_by,
        now,
        polygon_json
    )
    .execute(tx)
    .await?;
    Ok(existed)
}

/// One mask, if stored.
pub async fn get_mask(
    conn: impl sqlx::SqliteExecutor<'_>,
    camera_id: i64,
    frame: i64,
    wing: &str,
) -> Result<Option<MaskRow>, sqlx::Error> {
    sqlx::query_as!(
        MaskRow,
        r#"SELECT m.camera_id AS "camera_id!: i64", c.name AS camera, m.wing,
                  m.frame AS "frame!: i64", m.sha256, m.created_by, m.created_at, m.polygon_json
           FROM mask m JOIN camera c ON c.camera_id = m.camera_id
           WHERE m.camera_id = $1 AND m.frame = $2 AND m.wing = $3"#,
        camera_id,
        frame,
        wing
    )
    .fetch_optional(conn)
    .await
}

/// A page of a trial's masks (by wing, camera name, frame), and their total number.
pub async fn list_masks(
    conn: &mut SqliteConnection,
    trial_id: i64,
    w: Window,
) -> Result<(Vec<MaskRow>, i64), sqlx::Error> {
    let rows = sqlx::query_as!(
        MaskRow,
        r#"SELECT m.camera_id AS "camera_id!: i64", c.name AS camera, m.wing,
                  m.frame AS "frame!: i64", m.sha256, m.created_by, m.created_at, m.polygon_json
           FROM mask m JOIN camera c ON c.camera_id = m.camera_id
           WHERE c.trial_id = $1 ORDER BY m.wing, c.name, m.frame LIMIT $2 OFFSET $3"#,
        trial_id,
        w.limit,
        w.offset
    )
    .fetch_all(&mut *conn)
    .await?;
    let count = sqlx::query_scalar!(
        r#"SELECT count(*) AS "n!: i64" FROM mask m JOIN camera c ON c.camera_id = m.camera_id
           WHERE c.trial_id = $1"#,
        trial_id
    )
    .fetch_one(&mut *conn)
    .await?;
    Ok((rows, count))
}
