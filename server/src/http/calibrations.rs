//! Calibrations of a trial's cameras (from a rig, or imported coefficients), and the two
//! questions the digitizer asks on every click: where is this point in 3D
//! (`POST /calibrations/{id}/triangulate`), and where may it be in the other views
//! (`POST /calibrations/{id}/epipolar`).

use axum::Json;
use axum::extract::{OriginalUri, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use nalgebra::{Vector2, Vector3};
use nodus_recon as recon;
use recon::calibrate::Solver;
use recon::camera::Dlt;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

use super::dto::{
    CalibrationCameraDto, CalibrationCreate, CalibrationDto, CalibrationReportDto, CameraDlt,
    Checks, EpipolarLineDto, EpipolarRequest, EpipolarResponse, ImageConvention, PageQuery,
    Paginated, ReprojectionDto, TriangulateRequest, TriangulateResponse, TriangulatedPoint,
    timestamp,
};
use super::error::{ApiError, ApiResult};
use super::extract::{AdminRole, AppJson, AppPath, AppQuery, Auth, IfMatch};
use super::{AppState, created, with_etag};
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

/// Most points one triangulate request may carry.
const MAX_TRIANGULATE_POINTS: usize = 1000;

/// A trial's camera as calibration needs it.
pub(crate) struct Cam {
    pub(crate) camera_id: i64,
    height_px: f64,
    width_px: f64,
}

/// A calibration loaded for computing: cameras in id order with their coefficients.
pub(crate) struct Loaded {
    pub(crate) row: store::calibrations::Calibration,
    pub(crate) cams: Vec<Cam>,
    pub(crate) dlts: Vec<Dlt>,
    /// Lens profiles (upper-left-0 px), for coefficients that expect undistorted clicks.
    profiles: Vec<Option<recon::distortion::CameraProfile>>,
    convention: ImageConvention,
}

impl Loaded {
    /// Camera `k`'s DLT in the upper-left, 0-based convention of `recon::raster` (a mask's
    /// pixel (i, j) centred at (i, j)).
    pub(crate) fn dlt_upper_left0(&self, k: usize) -> Dlt {
        let from = recon::camera::ImageConvention::from(self.convention);
        self.dlts[k].converted(
            from,
            recon::camera::ImageConvention::UpperLeft0,
            self.cams[k].height_px,
        )
    }

    /// Camera `k` as accuracy scoring projects through it: the DLT of
    /// [`Loaded::dlt_upper_left0`] and, if the camera has one, its lens profile (stored in
    /// upper-left, 0-based px), which maps the DLT's ideal pixels to the observed image.
    pub(crate) fn view_camera(&self, k: usize) -> recon::accuracy::ViewCamera {
        recon::accuracy::ViewCamera {
            dlt: self.dlt_upper_left0(k),
            profile: self.profiles[k],
        }
    }

    /// A click (trial convention) with the camera's lens distortion removed, if it has a
    /// profile. Where undistortion does not converge the click becomes non-finite, which
    /// triangulation reports for that point instead of using a wrong position.
    pub(crate) fn undistorted(&self, k: usize, uv: Vector2<f64>) -> Vector2<f64> {
        let Some(p) = &self.profiles[k] else {
            return uv;
        };
        let to_profile = recon::camera::ImageConvention::from(self.convention);
        let ul0 = recon::camera::ImageConvention::UpperLeft0;
        let h = self.cams[k].height_px;
        match p.undistort(&to_profile.convert_point(ul0, h, &uv)) {
            Ok(x) => ul0.convert_point(to_profile, h, &x),
            Err(_) => Vector2::repeat(f64::INFINITY),
        }
    }

    fn index_of(&self, camera_id: i64, field: &str) -> ApiResult<usize> {
        self.cams
            .iter()
            .position(|c| c.camera_id == camera_id)
            .ok_or_else(|| {
                ApiError::invalid(
                    field,
                    format!(
                        "camera {camera_id} is not part of calibration {}",
                        self.row.calibration_id
                    ),
                )
            })
    }
}

/// Largest magnitude a DLT coefficient may have. Coefficients are px per mm (L1–L3, L5–L7),
/// px (L4, L8) and 1/mm (L9–L11): in any unit a lab uses they stay far below 10¹²; larger
/// values overflow the products of triangulation (issue 19: 1e308 was accepted).
const MAX_DLT_COEFFICIENT: f64 = 1e12;

/// Smallest |det M| / (‖m₁‖·‖m₂‖·‖m₃‖) of the DLT's 3×3 part M (rows m₁ = L1–L3, m₂ = L5–L7,
/// m₃ = L9–L11): the volume of its rows against that of orthogonal rows of the same lengths,
/// scale-free. 0 means no camera centre exists (all-zero or rank-deficient coefficients);
/// real cameras are near 1e-3 and more (m₃ is the viewing direction, m₁ and m₂ the image axes).
const MIN_DLT_VOLUME: f64 = 1e-12;

/// Checks 11 DLT coefficients describe a camera: each within [`MAX_DLT_COEFFICIENT`], and the
/// 3×3 part invertible (H&Z §6.2.4: the centre is −M⁻¹·p₄, so a singular M has none).
///
/// # Errors
/// Why not, as a sentence for a 422.
fn check_dlt(l: &[f64; 11]) -> Result<(), String> {
    if let Some((i, x)) = l
        .iter()
        .enumerate()
        .find(|(_, x)| !(x.is_finite() && x.abs() <= MAX_DLT_COEFFICIENT))
    {
        return Err(format!(
            "coefficient L{} = {x} is beyond ±{MAX_DLT_COEFFICIENT:e}",
            i + 1
        ));
    }
    let m = nalgebra::Matrix3::new(l[0], l[1], l[2], l[4], l[5], l[6], l[8], l[9], l[10]);
    let scale: f64 = m.row_iter().map(|r| r.norm()).product();
    let volume = m.determinant().abs() / scale;
    if !(scale > 0.0 && volume.is_finite() && volume >= MIN_DLT_VOLUME) {
        return Err(
            "the coefficients are degenerate: their 3×3 part (L1–L3, L5–L7, L9–L11) is not \
             invertible, so they describe no camera"
                .into(),
        );
    }
    Ok(())
}

/// Loads a calibration with its cameras' coefficients and lens profiles (404 if absent).
pub(super) async fn load(state: &AppState, calibration_id: i64) -> ApiResult<Loaded> {
    load_from(&state.db, calibration_id).await
}

/// [`load`] outside a request (background jobs).
pub(crate) async fn load_from(db: &store::Db, calibration_id: i64) -> ApiResult<Loaded> {
    let db = db.read();
    let row = store::calibrations::get(db, calibration_id)
        .await?
        .ok_or_else(|| ApiError::not_found("calibration", calibration_id))?;
    let trial = store::trials::get(db, row.trial_id)
        .await?
        .ok_or_else(|| ApiError::not_found("trial", row.trial_id))?;
    let convention = ImageConvention::of_trial(&trial)?;
    let mut cams = Vec::new();
    let mut dlts = Vec::new();
    let mut profiles = Vec::new();
    for c in store::calibrations::cameras(db, calibration_id).await? {
        let camera = store::cameras::get(db, c.camera_id)
            .await?
            .ok_or_else(|| ApiError::not_found("camera", c.camera_id))?;
        let l: [f64; 11] = serde_json::from_str(&c.dlt_json).map_err(anyhow::Error::from)?;
        cams.push(Cam {
            camera_id: c.camera_id,
            height_px: camera.height_px as f64,
            width_px: camera.width_px as f64,
        });
        dlts.push(Dlt::from_coefficients(l));
        profiles.push(match &c.profile_json {
            Some(j) => Some(serde_json::from_str(j).map_err(anyhow::Error::from)?),
            None => None,
        });
    }
    Ok(Loaded {
        row,
        cams,
        dlts,
        profiles,
        convention,
    })
}

fn to_dto(l: &Loaded) -> ApiResult<CalibrationDto> {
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
    let trial = store::trials::get(state.db.read(), trial_id)
        .await?
        .ok_or_else(|| ApiError::not_found("trial", trial_id))?;
    let cameras = store::cameras::list(state.db.read(), trial_id, store::Window::all())
        .await?
        .0;
    let trial_convention = ImageConvention::of_trial(&trial)?;
    let made = make(&req, &cameras, trial_convention)?;
    let report_json = match &made.report {
        Some(r) => Some(serde_json::to_string(r).map_err(anyhow::Error::from)?),
        None => None,
    };
    let rows: Vec<store::calibrations::CalibrationCamera> = made
        .cameras
        .iter()
        .zip(&made.profiles)
        .map(|(c, p)| {
            let profile_json = match p {
                Some(p) => Some(serde_json::to_string(p).map_err(anyhow::Error::from)?),
                None => None,
            };
            Ok(store::calibrations::CalibrationCamera {
                camera_id: c.camera_id,
                dlt_json: serde_json::to_string(&c.dlt).map_err(anyhow::Error::from)?,
                profile_json,
            })
        })
        .collect::<ApiResult<_>>()?;
    let mut tx = state.db.begin_write().await?;
    let id = store::calibrations::insert(
        &mut tx,
        &store::calibrations::NewCalibration {
            trial_id,
            name: &req.name,
            source: made.source,
            solver: made.report.as_ref().map(|r| r.solver.as_str()),
            report_json: report_json.as_deref(),
            created_by: auth.user.user_id,
        },
        &rows,
    )
    .await?;
    tx.commit().await?;
    let loaded = load(&state, id).await?;
    let version = loaded.row.version;
    Ok(created(
        format!("/api/v1/calibrations/{id}"),
        Some(version),
        to_dto(&loaded)?,
    ))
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
    if req.points.is_empty() || req.points.len() > MAX_TRIANGULATE_POINTS {
        return Err(ApiError::invalid(
            "points",
            format!("must hold 1 to {MAX_TRIANGULATE_POINTS} points"),
        ));
    }
    let loaded = load(&state, calibration_id).await?;
    let mode = req.mode.unwrap_or_default().into();
    let mut uvs = vec![None; loaded.dlts.len()];
    let mut results = Vec::with_capacity(req.points.len());
    for (i, clicks) in req.points.iter().enumerate() {
        uvs.iter_mut().for_each(|u| *u = None);
        for (j, c) in clicks.iter().enumerate() {
            let field = format!("points[{i}][{j}].camera_id");
            let k = loaded.index_of(c.camera_id, &field)?;
            let uv = loaded.undistorted(k, Vector2::new(c.u, c.v));
            if uvs[k].replace(uv).is_some() {
                return Err(ApiError::invalid(
                    field,
                    "the same camera appears twice in a point",
                ));
            }
        }
        results.push(
            match recon::triangulate::triangulate_point(&loaded.dlts, &uvs, mode) {
                Ok(t) => TriangulatedPoint {
                    xyz_mm: Some(t.xyz_mm),
                    residual_px: t.residual_px.is_finite().then_some(t.residual_px),
                    camera_count: t.camera_count,
                    reprojections: t
                        .reprojections
                        .iter()
                        .map(|r| ReprojectionDto {
                            camera_id: loaded.cams[r.camera].camera_id,
                            u: r.uv_px[0],
                            v: r.uv_px[1],
                            error_px: r.error_px,
                        })
                        .collect(),
                    outlier_camera_id: t.outlier.map(|o| loaded.cams[o.camera].camera_id),
                    residual_without_outlier_px: t.outlier.map(|o| o.residual_without_px),
                    error: None,
                },
                Err(e) => TriangulatedPoint {
                    xyz_mm: None,
                    residual_px: None,
                    camera_count: uvs.iter().flatten().count(),
                    reprojections: Vec::new(),
                    outlier_camera_id: None,
                    residual_without_outlier_px: None,
                    error: Some(e.to_string()),
                },
            },
        );
    }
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

/// A rig's points (mm), each camera's id and clicks (px), the solver, and the field to blame.
type RigParts<'a> = (
    Vec<Vector3<f64>>,
    Vec<(i64, Vec<Option<Vector2<f64>>>)>,
    Solver,
    &'a str,
);

/// What a create request computes: coefficients per camera (trial convention) and a report.
struct Made {
    source: &'static str,
    cameras: Vec<CameraDlt>,
    /// Per camera, its lens profile (imports with `profiles_txt` only).
    profiles: Vec<Option<recon::distortion::CameraProfile>>,
    report: Option<CalibrationReportDto>,
}

/// Turns one of the four input forms into coefficients in the trial's convention, running the
/// calibration for rigs.
fn make(
    req: &CalibrationCreate,
    cameras: &[store::cameras::Camera],
    trial_convention: ImageConvention,
) -> ApiResult<Made> {
    let given = [
        req.rig.is_some(),
        req.rig_csv.is_some(),
        req.coefficients.is_some(),
        req.coefficients_csv.is_some(),
    ];
    if given.iter().filter(|g| **g).count() != 1 {
        return Err(ApiError::invalid(
            "body",
            "give exactly one of rig, rig_csv, coefficients and coefficients_csv",
        ));
    }
    let from: recon::camera::ImageConvention = req.convention.unwrap_or(trial_convention).into();
    let to: recon::camera::ImageConvention = trial_convention.into();
    let height = |field: &str, camera_id: i64| -> ApiResult<f64> {
        cameras
            .iter()
            .find(|c| c.camera_id == camera_id)
            .map(|c| c.height_px as f64)
            .ok_or_else(|| {
                ApiError::invalid(
                    field,
                    format!("camera {camera_id} is not a camera of this trial"),
                )
            })
    };
    let check_unique = |field: &str, ids: &[i64]| -> ApiResult<()> {
        for (i, id) in ids.iter().enumerate() {
            if ids[..i].contains(id) {
                return Err(ApiError::invalid(
                    field,
                    format!("camera {id} is listed twice"),
                ));
            }
        }
        if ids.is_empty() {
            return Err(ApiError::invalid(field, "at least one camera is needed"));
        }
        Ok(())
    };
    let format_error =
        |field: &str, e: recon::formats::FormatError| ApiError::invalid(field, e.to_string());

    // Coefficients: convert each camera's DLT (P' = T·P, rescaled) and done.
    let imported = match (&req.coefficients, &req.coefficients_csv) {
        (Some(list), _) => Some(
            list.iter()
                .map(|c| (c.camera_id, Dlt::from_coefficients(c.dlt)))
                .collect::<Vec<_>>(),
        ),
        (_, Some(csv)) => {
            let dlts = recon::formats::coefs::parse_coefs(&csv.csv)
                .map_err(|e| format_error("coefficients_csv.csv", e))?;
            if dlts.len() != csv.camera_ids.len() {
                return Err(ApiError::invalid(
                    "coefficients_csv.camera_ids",
                    format!(
                        "the CSV has {} camera columns but {} camera ids were given",
                        dlts.len(),
                        csv.camera_ids.len()
                    ),
                ));
            }
            Some(csv.camera_ids.iter().copied().zip(dlts).collect())
        }
        _ => None,
    };
    if let Some(pairs) = imported {
        let field = if req.coefficients.is_some() {
            "coefficients"
        } else {
            "coefficients_csv.camera_ids"
        };
        let ids: Vec<i64> = pairs.iter().map(|p| p.0).collect();
        check_unique(field, &ids)?;
        let mut out = Vec::with_capacity(pairs.len());
        for (camera_id, dlt) in pairs {
            if let Some(bad) = dlt.l.iter().find(|v| !v.is_finite()) {
                return Err(ApiError::invalid(
                    field,
                    format!("camera {camera_id}: coefficient {bad} is not finite"),
                ));
            }
            check_dlt(&dlt.l)
                .map_err(|why| ApiError::invalid(field, format!("camera {camera_id}: {why}")))?;
            let h = height(field, camera_id)?;
            out.push(CameraDlt {
                camera_id,
                dlt: dlt.converted(from, to, h).l,
            });
        }
        let profiles = match &req.profiles_txt {
            None => vec![None; out.len()],
            Some(text) => {
                let p = recon::formats::profile::parse_profiles(text)
                    .map_err(|e| format_error("profiles_txt", e))?;
                if p.len() != out.len() {
                    return Err(ApiError::invalid(
                        "profiles_txt",
                        format!("{} profiles for {} cameras", p.len(), out.len()),
                    ));
                }
                p.into_iter().map(Some).collect()
            }
        };
        return Ok(Made {
            source: "import",
            cameras: out,
            profiles,
            report: None,
        });
    }

    // A rig: gather the 3D points and each camera's clicks, convert the clicks, calibrate.
    let (points_mm, views, solver, field): RigParts = match (&req.rig, &req.rig_csv) {
        (Some(rig), _) => (
            rig.points_mm.iter().map(|p| Vector3::from(*p)).collect(),
            rig.views
                .iter()
                .map(|v| {
                    (
                        v.camera_id,
                        v.points_px.iter().map(|p| p.map(Vector2::from)).collect(),
                    )
                })
                .collect(),
            rig.solver.unwrap_or_default().into(),
            "rig.views",
        ),
        (_, Some(csv)) => {
            let points = recon::formats::rig::parse_rig(&csv.rig_csv)
                .map_err(|e| format_error("rig_csv.rig_csv", e))?;
            let clicks = recon::formats::rig::parse_calibration_points(&csv.points_csv)
                .map_err(|e| format_error("rig_csv.points_csv", e))?;
            if clicks.len() != csv.camera_ids.len() {
                return Err(ApiError::invalid(
                    "rig_csv.camera_ids",
                    format!(
                        "the clicks have {} cameras but {} camera ids were given",
                        clicks.len(),
                        csv.camera_ids.len()
                    ),
                ));
            }
            (
                points,
                csv.camera_ids.iter().copied().zip(clicks).collect(),
                csv.solver.unwrap_or_default().into(),
                "rig_csv.camera_ids",
            )
        }
        _ => unreachable!("exactly one input form was checked above"),
    };
    let ids: Vec<i64> = views.iter().map(|v| v.0).collect();
    check_unique(field, &ids)?;
    let mut clicks = Vec::with_capacity(views.len());
    for (camera_id, pts) in &views {
        let h = height(field, *camera_id)?;
        clicks.push(
            pts.iter()
                .map(|p| p.map(|uv| from.convert_point(to, h, &uv)))
                .collect::<Vec<_>>(),
        );
    }
    let calibration = recon::calibrate::calibrate(&points_mm, &clicks, solver).map_err(|e| {
        // recon names cameras by 1-based position; say which of the trial's cameras that is.
        let camera = match &e {
            recon::calibrate::CalibrateError::MismatchedCounts { camera, .. }
            | recon::calibrate::CalibrateError::NonFiniteClick { camera, .. }
            | recon::calibrate::CalibrateError::TooFewPoints { camera, .. }
            | recon::calibrate::CalibrateError::Collinear { camera, .. }
            | recon::calibrate::CalibrateError::Coplanar { camera, .. }
            | recon::calibrate::CalibrateError::IllConditioned { camera, .. } => Some(ids[*camera]),
            _ => None,
        };
        match camera {
            Some(id) => ApiError::invalid(field, format!("camera {id}: {e}")),
            None => ApiError::invalid(field, e.to_string()),
        }
    })?;
    if req.profiles_txt.is_some() {
        return Err(ApiError::invalid(
            "profiles_txt",
            "lens profiles go with imported coefficients, not with a rig calibration",
        ));
    }
    Ok(Made {
        source: "rig",
        profiles: vec![None; ids.len()],
        cameras: ids
            .iter()
            .zip(&calibration.cameras)
            .map(|(id, d)| CameraDlt {
                camera_id: *id,
                dlt: d.l,
            })
            .collect(),
        report: Some(CalibrationReportDto::new(&calibration.report, &ids)),
    })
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
