//! Calibrations of a trial's cameras (from a rig, or imported coefficients), and the two
//! questions the digitizer asks on every click: where is this point in 3D
//! (`POST /calibrations/{id}/triangulate`), and where may it be in the other views
//! (`POST /calibrations/{id}/epipolar`).

use axum::Json;
use axum::extract::{OriginalUri, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use nalgebra::Vector2;
use nodus_recon as recon;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::dto::{
    CalibrationCameraDto, CalibrationCreate, CalibrationDto, CalibrationReportDto, Checks,
    EpipolarLineDto, EpipolarRequest, EpipolarResponse, ImageConvention, PageQuery, Paginated,
    TriangulateRequest, TriangulateResponse, TriangulatedPoint, timestamp,
};
use super::error::{ApiError, ApiResult};
use super::extract::{AdminRole, AppJson, AppPath, AppQuery, Auth, IfMatch};
use super::{AppState, created, with_etag};
use crate::domain::calibration::{self, Calibration, Input, NewCalibration};
use crate::store;

/// The routes of this module.
pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(calibrations_list, calibrations_create))
        .routes(routes!(calibrations_get, calibrations_delete))
        .routes(routes!(calibrations_coefficients))
        .routes(routes!(calibrations_triangulate))
        .routes(routes!(calibrations_epipolar))
}

/// Loads a calibration with its cameras' coefficients and lens profiles (404 if absent).
pub(super) async fn load(state: &AppState, calibration_id: i64) -> ApiResult<Calibration> {
    Ok(calibration::load(&state.db, calibration_id).await?)
}

fn to_dto(l: &Calibration) -> ApiResult<CalibrationDto> {
    let report = match &l.row.report_json {
        Some(json) => {
            Some(serde_json::from_str::<CalibrationReportDto>(json).map_err(anyhow::Error::from)?)
        }
        None => None,
    };
    Ok(CalibrationDto {
        id: l.row.calibration_id,
        trial_id: l.row.trial_id,
        name: l.row.name.clone(),
        source: l.row.source.clone(),
        solver: report.as_ref().map(|r| r.solver),
        image_convention: l.convention,
        cameras: l
            .cams
            .iter()
            .zip(&l.dlts)
            .zip(&l.profiles)
            .map(|((c, d), p)| CalibrationCameraDto {
                camera_id: c.camera_id,
                dlt: d.l,
                profile: p.as_ref().map(Into::into),
            })
            .collect(),
        report,
        created_by: l.row.created_by,
        version: l.row.version,
        created_at: timestamp(l.row.created_at),
    })
}

/// Lists a trial's calibrations, newest first.
#[utoipa::path(get, path = "/trials/{trial_id}/calibrations", tag = "calibrations",
    params(("trial_id" = i64, Path, description = "The trial's id"), PageQuery),
    responses(
        (status = 200, description = "A page of calibrations", body = Paginated<CalibrationDto>),
        (status = 404, description = "No such trial", body = super::error::Problem),
    ))]
async fn calibrations_list(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(trial_id): AppPath<i64>,
    AppQuery(page): AppQuery<PageQuery>,
    OriginalUri(uri): OriginalUri,
) -> ApiResult<Json<Paginated<CalibrationDto>>> {
    if store::trials::get(state.db.read(), trial_id)
        .await?
        .is_none()
    {
        return Err(ApiError::not_found("trial", trial_id));
    }
    let (rows, count) =
        store::calibrations::list(state.db.read(), trial_id, page.window()?).await?;
    let mut results = Vec::with_capacity(rows.len());
    for row in rows {
        results.push(to_dto(&load(&state, row.calibration_id).await?)?);
    }
    Ok(Json(Paginated::new(results, count, &page, &uri)?))
}

/// Creates a calibration (admins): computed from a rig (JSON or DLTcal CSV), or imported
/// coefficients (JSON or the DLTdv/easyWand/Argus CSV). Inputs in another image convention
/// are converted to the trial's.
#[utoipa::path(post, path = "/trials/{trial_id}/calibrations", tag = "calibrations",
    params(("trial_id" = i64, Path, description = "The trial's id")),
    request_body = CalibrationCreate,
    responses(
        (status = 201, description = "Created, with its report", body = CalibrationDto,
         headers(("Location" = String, description = "The new calibration's URL"),
                 ("ETag" = String, description = "The calibration's version"))),
        (status = 404, description = "No such trial", body = super::error::Problem),
        (status = 409, description = "The name is taken", body = super::error::Problem),
    ))]
async fn calibrations_create(
    State(state): State<AppState>,
    auth: Auth<AdminRole>,
    AppPath(trial_id): AppPath<i64>,
    AppJson(req): AppJson<CalibrationCreate>,
) -> ApiResult<Response> {
    Checks::default().name("name", &req.name, 200).finish()?;
    let id =
        calibration::create(&state.db, trial_id, new_calibration(req), auth.user.user_id).await?;
    let loaded = load(&state, id).await?;
    let version = loaded.row.version;
    Ok(created(
        format!("/api/v1/calibrations/{id}"),
        Some(version),
        to_dto(&loaded)?,
    ))
}

/// The domain's form of a create request: each input form given, in the order of the fields.
fn new_calibration(req: CalibrationCreate) -> NewCalibration {
    let mut inputs = Vec::new();
    if let Some(rig) = req.rig {
        inputs.push(Input::Rig {
            points_mm: rig.points_mm,
            views: rig
                .views
                .into_iter()
                .map(|v| (v.camera_id, v.points_px))
                .collect(),
            solver: rig.solver.unwrap_or_default().into(),
        });
    }
    if let Some(csv) = req.rig_csv {
        inputs.push(Input::RigCsv {
            rig_csv: csv.rig_csv,
            points_csv: csv.points_csv,
            camera_ids: csv.camera_ids,
            solver: csv.solver.unwrap_or_default().into(),
        });
    }
    if let Some(list) = req.coefficients {
        inputs.push(Input::Coefficients(
            list.into_iter().map(|c| (c.camera_id, c.dlt)).collect(),
        ));
    }
    if let Some(csv) = req.coefficients_csv {
        inputs.push(Input::CoefficientsCsv {
            csv: csv.csv,
            camera_ids: csv.camera_ids,
        });
    }
    NewCalibration {
        name: req.name,
        convention: req.convention,
        inputs,
        profiles_txt: req.profiles_txt,
    }
}

/// One calibration with its coefficients and report.
#[utoipa::path(get, path = "/calibrations/{calibration_id}", tag = "calibrations",
    params(("calibration_id" = i64, Path, description = "The calibration's id")),
    responses(
        (status = 200, description = "The calibration", body = CalibrationDto,
         headers(("ETag" = String, description = "The calibration's version"))),
        (status = 404, description = "No such calibration", body = super::error::Problem),
    ))]
async fn calibrations_get(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(calibration_id): AppPath<i64>,
) -> ApiResult<Response> {
    let loaded = load(&state, calibration_id).await?;
    Ok(with_etag(loaded.row.version, to_dto(&loaded)?))
}

/// Deletes a calibration (admins).
#[utoipa::path(delete, path = "/calibrations/{calibration_id}", tag = "calibrations",
    params(("calibration_id" = i64, Path, description = "The calibration's id"),
           ("If-Match" = Option<String>, Header, description = "The ETag last read; 412 if stale")),
    responses(
        (status = 204, description = "Deleted"),
        (status = 404, description = "No such calibration", body = super::error::Problem),
        (status = 412, description = "If-Match is stale", body = super::error::Problem),
    ))]
async fn calibrations_delete(
    State(state): State<AppState>,
    _auth: Auth<AdminRole>,
    AppPath(calibration_id): AppPath<i64>,
    if_match: IfMatch,
) -> ApiResult<StatusCode> {
    let mut tx = state.db.begin_write().await?;
    let row = store::calibrations::get(&mut *tx, calibration_id)
        .await?
        .ok_or_else(|| ApiError::not_found("calibration", calibration_id))?;
    if_match.check(row.version)?;
    store::calibrations::delete(&mut tx, calibration_id).await?;
    tx.commit().await?;
    Ok(StatusCode::NO_CONTENT)
}

/// The coefficients as a DLTdv/easyWand CSV (11 rows, one column per camera in id order),
/// in the trial's image convention.
#[utoipa::path(get, path = "/calibrations/{calibration_id}/coefficients.csv", tag = "calibrations",
    params(("calibration_id" = i64, Path, description = "The calibration's id")),
    responses(
        (status = 200, description = "11 rows × cameras, no header", body = String,
         content_type = "text/csv"),
        (status = 404, description = "No such calibration", body = super::error::Problem),
    ))]
async fn calibrations_coefficients(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(calibration_id): AppPath<i64>,
) -> ApiResult<Response> {
    let loaded = load(&state, calibration_id).await?;
    let csv = recon::formats::coefs::write_coefs(&loaded.dlts);
    Ok(([(header::CONTENT_TYPE, "text/csv; charset=utf-8")], csv).into_response())
}

/// Triangulates up to 1000 points from their clicks (px, in the trial's convention): xyz,
/// DLTdv residual, reprojection per camera and, with 3+ cameras, the likely mis-clicked
/// camera. Points that cannot be triangulated say why in `error`.
#[utoipa::path(post, path = "/calibrations/{calibration_id}/triangulate", tag = "calibrations",
    params(("calibration_id" = i64, Path, description = "The calibration's id")),
    request_body = TriangulateRequest,
    responses(
        (status = 200, description = "One result per point, in order", body = TriangulateResponse),
        (status = 404, description = "No such calibration", body = super::error::Problem),
    ))]
async fn calibrations_triangulate(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(calibration_id): AppPath<i64>,
    AppJson(req): AppJson<TriangulateRequest>,
) -> ApiResult<Json<TriangulateResponse>> {
    let points = (req.points.iter())
        .map(|p| (p.iter().map(|c| (c.camera_id, Vector2::new(c.u, c.v)))).collect())
        .collect();
    let mode = req.mode.unwrap_or_default().into();
    let t = calibration::triangulate(&state.db, calibration_id, points, mode).await?;
    let results = (t.points.into_iter())
        .map(|p| TriangulatedPoint::new(p, &t.camera_ids))
        .collect();
    Ok(Json(TriangulateResponse { results }))
}

/// The epipolar line of a click in every other camera of the calibration, with the segment
/// that lies inside each image. With lens profiles the click is undistorted first and the
/// lines are straight in undistorted image coordinates.
#[utoipa::path(post, path = "/calibrations/{calibration_id}/epipolar", tag = "calibrations",
    params(("calibration_id" = i64, Path, description = "The calibration's id")),
    request_body = EpipolarRequest,
    responses(
        (status = 200, description = "One line per other camera", body = EpipolarResponse),
        (status = 404, description = "No such calibration", body = super::error::Problem),
    ))]
async fn calibrations_epipolar(
    State(state): State<AppState>,
    _auth: Auth,
    AppPath(calibration_id): AppPath<i64>,
    AppJson(req): AppJson<EpipolarRequest>,
) -> ApiResult<Json<EpipolarResponse>> {
    let loaded = load(&state, calibration_id).await?;
    let from = loaded.index_of(req.camera_id, "camera_id")?;
    let uv = loaded.undistorted(from, Vector2::new(req.u, req.v));
    // Pixel edges in the trial's convention: centres run from b to size − 1 + b.
    let first = f64::from(u8::from(matches!(
        loaded.convention,
        ImageConvention::UpperLeft1 | ImageConvention::LowerLeft1
    )));
    let lines = (0..loaded.dlts.len())
        .filter(|&k| k != from)
        .filter_map(|k| {
            let line = recon::triangulate::epipolar_line(&loaded.dlts[from], &loaded.dlts[k], &uv)?;
            let cam = &loaded.cams[k];
            let (lo, hi_u, hi_v) = (
                first - 0.5,
                cam.width_px - 0.5 + first,
                cam.height_px - 0.5 + first,
            );
            Some(EpipolarLineDto {
                camera_id: cam.camera_id,
                a: line.a,
                b: line.b,
                c: line.c,
                segment: clip_line(line.a, line.b, line.c, [lo, hi_u], [lo, hi_v]),
            })
        })
        .collect();
    Ok(Json(EpipolarResponse { lines }))
}

/// The part of the line a·u + b·v + c = 0 inside the rectangle `u ∈ [u0, u1]`, `v ∈ [v0, v1]`,
/// or `None` if it misses. Liang–Barsky on the line's parametric form through its closest
/// point to the origin.
fn clip_line(
    a: f64,
    b: f64,
    c: f64,
    [u0, u1]: [f64; 2],
    [v0, v1]: [f64; 2],
) -> Option<[[f64; 2]; 2]> {
    // (a, b) is a unit normal: the closest point is −c·(a, b); the direction is (−b, a).
    let (pu, pv, du, dv) = (-c * a, -c * b, -b, a);
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    for (p, d, lo, hi) in [(pu, du, u0, u1), (pv, dv, v0, v1)] {
        if d.abs() < 1e-15 {
            if p < lo || p > hi {
                return None;
            }
        } else {
            let (ta, tb) = ((lo - p) / d, (hi - p) / d);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
    }
    (t0 <= t1).then_some([[pu + t0 * du, pv + t0 * dv], [pu + t1 * du, pv + t1 * dv]])
}

#[cfg(test)]
mod tests {
    use super::clip_line;

    /// A horizontal line v = 10 crosses a 100 × 50 image from u = 0 to u = 100.
    #[test]
    fn clips_to_the_image() {
        let s = clip_line(0.0, 1.0, -10.0, [0.0, 100.0], [0.0, 50.0]).unwrap();
        let (lo, hi) = if s[0][0] < s[1][0] {
            (s[0], s[1])
        } else {
            (s[1], s[0])
        };
        assert!((lo[0] - 0.0).abs() < 1e-12 && (hi[0] - 100.0).abs() < 1e-12);
        assert!((lo[1] - 10.0).abs() < 1e-12 && (hi[1] - 10.0).abs() < 1e-12);
        assert!(clip_line(0.0, 1.0, -60.0, [0.0, 100.0], [0.0, 50.0]).is_none());
        // The diagonal u − v = 0 of a square runs corner to corner.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let s = clip_line(h, -h, 0.0, [0.0, 10.0], [0.0, 10.0]).unwrap();
        let len = ((s[0][0] - s[1][0]).powi(2) + (s[0][1] - s[1][1]).powi(2)).sqrt();
        assert!((len - 200f64.sqrt()).abs() < 1e-9);
    }
}
