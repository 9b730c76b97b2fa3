//! The `blob`, `frame` and `mask` tables: what the image files under `blobs/` are, and which
//! camera frame or expert segmentation each one is.

use sqlx::SqliteConnection;

use super::now_ms;

/// Records a stored file (a no-op if it is recorded already).
pub async fn insert_blob(
    tx: &mut SqliteConnection,
    sha256: &str,
    size_bytes: i64,
    media_type: &str,
) -> Result<(), sqlx::Error> {
    let now = now_ms();
    sqlx::query!(
        "INSERT INTO blob (sha256, size_bytes, media_type, created_at) VALUES ($1, $2, $3, $4)
         ON CONFLICT (sha256) DO NOTHING",
        sha256,
        size_bytes,
        media_type,
        now
    )
    .execute(tx)
    .await?;
    Ok(())
}

/// Sets a camera frame's image.
pub async fn upsert_frame(
    tx: &mut SqliteConnection,
    camera_id: i64,
    frame: i64,
    sha256: &str,
    width_px: i64,
    height_px: i64,
) -> Result<(), sqlx::Error> {
    sqlx::query!(
        "INSERT INTO frame (camera_id, frame, sha256, width_px, height_px)
         VALUES ($1, $2, $3, $4, $5)
         ON CONFLICT (camera_id, frame)
         DO UPDATE SET sha256 = excluded.sha256, width_px = excluded.width_px,
                       height_px = excluded.height_px",
        camera_id,
        frame,
        sha256,
        width_px,
        height_px
    )
    .execute(tx)
    .await?;
    Ok(())
}

/// The blob of a camera frame, if stored.
pub async fn frame_blob(
    conn: impl sqlx::SqliteExecutor<'_>,
    camera_id: i64,
    frame: i64,
) -> Result<Option<String>, sqlx::Error> {
    sqlx::query_scalar!(
        "SELECT sha256 FROM frame WHERE camera_id = $1 AND frame = $2",
        camera_id,
        frame
    )
    .fetch_optional(conn)
    .await
}

/// The number of stored frames of a camera.
pub async fn frame_count(
    conn: impl sqlx::SqliteExecutor<'_>,
    camera_id: i64,
) -> Result<i64, sqlx::Error> {
    sqlx::query_scalar!(
        r#"SELECT count(*) AS "n!: i64" FROM frame WHERE camera_id = $1"#,
        camera_id
    )
    .fetch_one(conn)
    .await
}

/// Sets the expert mask of one wing in one camera and frame.
pub async fn upsert_mask(
    tx: &mut SqliteConnection,
    camera_id: i64,
    wing: &str,
    frame: i64,
    sha256: &str,
    created_by: Option<i64>,
) -> Result<(), sqlx::Error> {
    let now = now_ms();
    sqlx::query!(
        "INSERT INTO mask (camera_id, wing, frame, sha256, created_by, created_at)
         VALUES ($1, $2, $3, $4, $5, $6)
         ON CONFLICT (camera_id, wing, frame)
         DO UPDATE SET sha256 = excluded.sha256, created_by = excluded.created_by,
                       created_at = excluded.created_at",
        camera_id,
        wing,
        frame,
        sha256,
        created_by,
        now
    )
    .execute(tx)
    .await?;
    Ok(())
}

/// The number of masks of a camera.
pub async fn mask_count(
    conn: impl sqlx::SqliteExecutor<'_>,
    camera_id: i64,
) -> Result<i64, sqlx::Error> {
    sqlx::query_scalar!(
        r#"SELECT count(*) AS "n!: i64" FROM mask WHERE camera_id = $1"#,
        camera_id
    )
    .fetch_one(conn)
    .await
}
