//! Frame offsets (how many frames each camera's sequence is shifted against the trial's
//! numbering) and the trial's frame-count check across its cameras.

use axum::Json;
use axum::extract::State;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::AppState;
use super::dto::{CameraFramesDto, FrameOffset, FrameOffsetDto, TrialFramesDto};
use super::error::{ApiError, ApiResult};
use super::extract::{AdminRole, AppPath, Auth};
use super::frames::camera;
use crate::{domain, store};

/// The routes of this module.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(offset_get, offset_put))
        .routes(routes!(trial_frames))
}

/// A camera's frame offset.
#[utoipa::path(get, path = "/cameras/{camera_id}/frame-offset", tag = "frames",
    params(("camera_id" = i64, Path, description = "The camera's id")),
    responses(
        (status = 200, description = "The offset", body = FrameOffsetDto),
        (status = 404, description = "No such camera", body = super::error::Problem),
    ))]
async fn offset_get(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(camera_id): AppPath<i64>,
) -> ApiResult<Json<FrameOffsetDto>> {
    camera(&state, camera_id).await?;
    let o = store::frames::offset(state.db.read(), camera_id).await?;
    Ok(Json(FrameOffsetDto::new(camera_id, o)))
}

/// Sets a camera's frame offset (admins): trial frame G is camera frame G + offset (DLTdv).
#[utoipa::path(put, path = "/cameras/{camera_id}/frame-offset", tag = "frames",
    params(("camera_id" = i64, Path, description = "The camera's id")),
    request_body = FrameOffset,
    responses(
        (status = 200, description = "Set", body = FrameOffsetDto),
        (status = 404, description = "No such camera", body = super::error::Problem),
    ))]
async fn offset_put(
    State(state): State<AppState>,
    auth: Auth<AdminRole>,
    AppPath(camera_id): AppPath<i64>,
    super::extract::AppJson(req): super::extract::AppJson<FrameOffset>,
) -> ApiResult<Json<FrameOffsetDto>> {
    if !(req.offset_frames.is_finite() && req.offset_frames.abs() <= 1e6) {
        return Err(ApiError::invalid(
            "offset_frames",
            "must be a number within ±1000000",
        ));
    }
    camera(&state, camera_id).await?;
    let mut tx = state.db.begin_write().await?;
    store::frames::set_offset(&mut tx, camera_id, req.offset_frames, auth.user.user_id).await?;
    tx.commit().await?;
    Ok(Json(FrameOffsetDto::new(camera_id, req.offset_frames)))
}

/// The trial's frames per camera with offsets, and the frame-count check across cameras.
#[utoipa::path(get, path = "/trials/{trial_id}/frames", tag = "frames",
    params(("trial_id" = i64, Path, description = "The trial's id")),
    responses(
        (status = 200, description = "The check", body = TrialFramesDto),
        (status = 404, description = "No such trial", body = super::error::Problem),
    ))]
async fn trial_frames(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(trial_id): AppPath<i64>,
) -> ApiResult<Json<TrialFramesDto>> {
    let trial = store::trials::get(state.db.read(), trial_id)
        .await?
        .ok_or_else(|| ApiError::not_found("trial", trial_id))?;
    let rows = store::frames::trial_summary(state.db.read(), trial_id).await?;
    let (suggested, basis) = {
        let mut recs = store::recordings::of_trial(state.db.read(), trial_id).await?;
        let order: Vec<i64> = rows.iter().map(|r| r.camera_id).collect();
        recs.sort_by_key(|r| order.iter().position(|&c| c == r.camera_id));
        domain::recording::suggested_offsets(&recs)
    };
    let mut problems = Vec::new();
    let cameras: Vec<CameraFramesDto> = rows
        .into_iter()
        .map(|r| {
            let missing = match (r.first_frame, r.last_frame) {
                (Some(a), Some(b)) => b - a + 1 - r.frames,
                _ => 0,
            };
            if missing > 0 {
                problems.push(format!(
                    "{} lacks {missing} frame(s) between {} and {}",
                    r.name,
                    r.first_frame.unwrap_or(0),
                    r.last_frame.unwrap_or(0)
                ));
            }
            if trial.frame_count > 0 && r.frames != trial.frame_count {
                problems.push(format!(
                    "{} has {} frame(s); the trial declares {}",
                    r.name, r.frames, trial.frame_count
                ));
            }
            CameraFramesDto {
                offset: FrameOffsetDto::new(r.camera_id, r.offset_frames),
                camera_id: r.camera_id,
                name: r.name,
                width_px: r.width_px,
                height_px: r.height_px,
                frames: r.frames,
                first_frame: r.first_frame,
                last_frame: r.last_frame,
                missing,
                suggested_offset_frames: suggested
                    .iter()
                    .find(|(c, _)| *c == r.camera_id)
                    .map(|&(_, o)| o),
            }
        })
        .collect();
    if let (Some(lo), Some(hi)) = (
        cameras.iter().map(|c| c.frames).min(),
        cameras.iter().map(|c| c.frames).max(),
    ) && lo != hi
    {
        let list: Vec<String> = cameras
            .iter()
            .map(|c| format!("{} {}", c.name, c.frames))
            .collect();
        problems.push(format!(
            "frame counts differ across cameras: {}",
            list.join(", ")
        ));
    }
    Ok(Json(TrialFramesDto {
        trial_id,
        declared_frame_count: trial.frame_count,
        counts_agree: problems.is_empty(),
        cameras,
        problems,
        offset_basis: basis.map(|b| domain::recording::basis_name(b).to_string()),
    }))
}
