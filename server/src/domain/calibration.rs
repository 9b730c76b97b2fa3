//! Calibrations: a stored calibration loaded for computing ([`Calibration`], [`load`]), and a
//! new one computed from a rig or imported from coefficients ([`create`]), validated and
//! converted to the trial's image convention (docs/method.md, "Cameras and calibration").

use nalgebra::{Vector2, Vector3};
use nodus_recon as recon;
use recon::calibrate::Solver;
use recon::camera::Dlt;

use super::convention::ImageConvention;
use super::{Error, Result};
use crate::report::CalibrationReportDto;
use crate::store;

/// A trial's camera as calibration needs it.
pub struct Camera {
    pub camera_id: i64,
    pub height_px: f64,
    pub width_px: f64,
}

/// A calibration loaded for computing: cameras in id order with their coefficients.
pub struct Calibration {
    pub row: store::calibrations::Calibration,
    pub cams: Vec<Camera>,
    /// Per camera, its DLT in the trial's image convention.
    pub dlts: Vec<Dlt>,
    /// Lens profiles (upper-left-0 px), for coefficients that expect undistorted clicks.
    pub profiles: Vec<Option<recon::distortion::CameraProfile>>,
    /// The trial's image convention, which the coefficients and clicks are in.
    pub convention: ImageConvention,
}

impl Calibration {
    /// Camera `k`'s DLT in the upper-left, 0-based convention of `recon::raster` (a mask's
    /// pixel (i, j) centred at (i, j)).
    pub fn dlt_upper_left0(&self, k: usize) -> Dlt {
        let from = recon::camera::ImageConvention::from(self.convention);
        self.dlts[k].converted(
            from,
            recon::camera::ImageConvention::UpperLeft0,
            self.cams[k].height_px,
        )
    }

    /// Camera `k` as accuracy scoring projects through it: the DLT of
    /// [`Calibration::dlt_upper_left0`] and, if the camera has one, its lens profile (stored
    /// in upper-left, 0-based px), which maps the DLT's ideal pixels to the observed image.
    pub fn view_camera(&self, k: usize) -> recon::accuracy::ViewCamera {
        recon::accuracy::ViewCamera {
            dlt: self.dlt_upper_left0(k),
            profile: self.profiles[k],
        }
    }

    /// A click (trial convention) with the camera's lens distortion removed, if it has a
    /// profile. Where undistortion does not converge the click becomes non-finite, which
    /// triangulation reports for that point instead of using a wrong position.
    pub fn undistorted(&self, k: usize, uv: Vector2<f64>) -> Vector2<f64> {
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

    /// The index of camera `camera_id`; an invalid `field` if the calibration lacks it.
    pub fn index_of(&self, camera_id: i64, field: &str) -> Result<usize> {
        self.cams
            .iter()
            .position(|c| c.camera_id == camera_id)
            .ok_or_else(|| {
                Error::invalid(
                    field,
                    format!(
                        "camera {camera_id} is not part of calibration {}",
                        self.row.calibration_id
                    ),
                )
            })
    }
}

/// Loads a calibration with its cameras' coefficients and lens profiles (not found if absent).
pub async fn load(db: &store::Db, calibration_id: i64) -> Result<Calibration> {
    let db = db.read();
    let row = store::calibrations::get(db, calibration_id)
        .await?
        .ok_or_else(|| Error::not_found("calibration", calibration_id))?;
    let trial = store::trials::get(db, row.trial_id)
        .await?
        .ok_or_else(|| Error::not_found("trial", row.trial_id))?;
    let convention = ImageConvention::of_trial(&trial)?;
    let mut cams = Vec::new();
    let mut dlts = Vec::new();
    let mut profiles = Vec::new();
    for c in store::calibrations::cameras(db, calibration_id).await? {
        let camera = store::cameras::get(db, c.camera_id)
            .await?
            .ok_or_else(|| Error::not_found("camera", c.camera_id))?;
        let l: [f64; 11] = serde_json::from_str(&c.dlt_json)?;
        cams.push(Camera {
            camera_id: c.camera_id,
            height_px: camera.height_px as f64,
            width_px: camera.width_px as f64,
        });
        dlts.push(Dlt::from_coefficients(l));
        profiles.push(match &c.profile_json {
            Some(j) => Some(serde_json::from_str(j)?),
            None => None,
        });
    }
    Ok(Calibration {
        row,
        cams,
        dlts,
        profiles,
        convention,
    })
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
fn check_dlt(l: &[f64; 11]) -> std::result::Result<(), String> {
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

/// The four forms a new calibration comes in. Errors name the request fields these came from
/// (`rig.views`, `rig_csv.rig_csv`, `coefficients`, `coefficients_csv.csv`, …).
pub enum Input {
    /// A rig: its points (mm), each camera's clicks of them (px, `None` where not seen).
    Rig {
        points_mm: Vec<[f64; 3]>,
        views: Vec<(i64, Vec<Option<[f64; 2]>>)>,
        solver: Solver,
    },
    /// A rig as DLTcal/easyWand CSV text, with the trial's camera for each column pair.
    RigCsv {
        rig_csv: String,
        points_csv: String,
        camera_ids: Vec<i64>,
        solver: Solver,
    },
    /// Coefficients per camera, as given.
    Coefficients(Vec<(i64, [f64; 11])>),
    /// Coefficients as DLTdv/easyWand/Argus CSV text, with the trial's camera per column.
    CoefficientsCsv { csv: String, camera_ids: Vec<i64> },
}

/// A new calibration as asked for.
pub struct NewCalibration {
    /// 1–200 characters, unique within the trial (checked by the caller).
    pub name: String,
    /// The convention of the clicks or coefficients given; default the trial's.
    pub convention: Option<ImageConvention>,
    /// The forms given; exactly one is allowed.
    pub inputs: Vec<Input>,
    /// With imported coefficients: the easyWand/Argus `profile.txt` of the same cameras.
    pub profiles_txt: Option<String>,
}

/// What a new calibration computes: coefficients per camera (trial convention) and a report.
struct Computed {
    source: &'static str,
    /// (camera id, L1…L11 in the trial's convention).
    cameras: Vec<(i64, [f64; 11])>,
    /// Per camera, its lens profile (imports with `profiles_txt` only).
    profiles: Vec<Option<recon::distortion::CameraProfile>>,
    report: Option<CalibrationReportDto>,
}

/// Computes (rig, by the LM calibration on a blocking thread) or imports a calibration of
/// trial `trial_id` and stores it; returns its id.
pub async fn create(
    db: &store::Db,
    trial_id: i64,
    new: NewCalibration,
    created_by: i64,
) -> Result<i64> {
    let trial = store::trials::get(db.read(), trial_id)
        .await?
        .ok_or_else(|| Error::not_found("trial", trial_id))?;
    let cameras = store::cameras::list(db.read(), trial_id, store::Window::all())
        .await?
        .0;
    let trial_convention = ImageConvention::of_trial(&trial)?;
    let (made, new) = tokio::task::spawn_blocking(move || {
        compute(&new, &cameras, trial_convention).map(|made| (made, new))
    })
    .await??;
    let report_json = match &made.report {
        Some(r) => Some(serde_json::to_string(r)?),
        None => None,
    };
    let rows: Vec<store::calibrations::CalibrationCamera> = made
        .cameras
        .iter()
        .zip(&made.profiles)
        .map(|((camera_id, dlt), p)| {
            let profile_json = match p {
                Some(p) => Some(serde_json::to_string(p)?),
                None => None,
            };
            Ok(store::calibrations::CalibrationCamera {
                camera_id: *camera_id,
                dlt_json: serde_json::to_string(dlt)?,
                profile_json,
            })
        })
        .collect::<Result<_>>()?;
    let mut tx = db.begin_write().await?;
    let id = store::calibrations::insert(
        &mut tx,
        &store::calibrations::NewCalibration {
            trial_id,
            name: &new.name,
            source: made.source,
            solver: made.report.as_ref().map(|r| r.solver.as_str()),
            report_json: report_json.as_deref(),
            created_by,
        },
        &rows,
    )
    .await?;
    tx.commit().await?;
    Ok(id)
}

/// Turns one of the four input forms into coefficients in the trial's convention, running the
/// calibration for rigs.
fn compute(
    req: &NewCalibration,
    cameras: &[store::cameras::Camera],
    trial_convention: ImageConvention,
) -> Result<Computed> {
    let [input] = req.inputs.as_slice() else {
        return Err(Error::invalid(
            "body",
            "give exactly one of rig, rig_csv, coefficients and coefficients_csv",
        ));
    };
    let from: recon::camera::ImageConvention = req.convention.unwrap_or(trial_convention).into();
    let to: recon::camera::ImageConvention = trial_convention.into();
    let height = |field: &str, camera_id: i64| -> Result<f64> {
        cameras
            .iter()
            .find(|c| c.camera_id == camera_id)
            .map(|c| c.height_px as f64)
            .ok_or_else(|| {
                Error::invalid(
                    field,
                    format!("camera {camera_id} is not a camera of this trial"),
                )
            })
    };
    let check_unique = |field: &str, ids: &[i64]| -> Result<()> {
        for (i, id) in ids.iter().enumerate() {
            if ids[..i].contains(id) {
                return Err(Error::invalid(
                    field,
                    format!("camera {id} is listed twice"),
                ));
            }
        }
        if ids.is_empty() {
            return Err(Error::invalid(field, "at least one camera is needed"));
        }
        Ok(())
    };
    let format_error =
        |field: &str, e: recon::formats::FormatError| Error::invalid(field, e.to_string());

    // Coefficients: convert each camera's DLT (P' = T·P, rescaled) and done.
    let imported = match input {
        Input::Coefficients(list) => Some(
            list.iter()
                .map(|(id, l)| (*id, Dlt::from_coefficients(*l)))
                .collect::<Vec<_>>(),
        ),
        Input::CoefficientsCsv { csv, camera_ids } => {
            let dlts = recon::formats::coefs::parse_coefs(csv)
                .map_err(|e| format_error("coefficients_csv.csv", e))?;
            if dlts.len() != camera_ids.len() {
                return Err(Error::invalid(
                    "coefficients_csv.camera_ids",
                    format!(
                        "the CSV has {} camera columns but {} camera ids were given",
                        dlts.len(),
                        camera_ids.len()
                    ),
                ));
            }
            Some(camera_ids.iter().copied().zip(dlts).collect())
        }
        _ => None,
    };
    if let Some(pairs) = imported {
        let field = if matches!(input, Input::Coefficients(_)) {
            "coefficients"
        } else {
            "coefficients_csv.camera_ids"
        };
        let ids: Vec<i64> = pairs.iter().map(|p| p.0).collect();
        check_unique(field, &ids)?;
        let mut out = Vec::with_capacity(pairs.len());
        for (camera_id, dlt) in pairs {
            if let Some(bad) = dlt.l.iter().find(|v| !v.is_finite()) {
                return Err(Error::invalid(
                    field,
                    format!("camera {camera_id}: coefficient {bad} is not finite"),
                ));
            }
            check_dlt(&dlt.l)
                .map_err(|why| Error::invalid(field, format!("camera {camera_id}: {why}")))?;
            let h = height(field, camera_id)?;
            out.push((camera_id, dlt.converted(from, to, h).l));
        }
        let profiles = match &req.profiles_txt {
            None => vec![None; out.len()],
            Some(text) => {
                let p = recon::formats::profile::parse_profiles(text)
                    .map_err(|e| format_error("profiles_txt", e))?;
                if p.len() != out.len() {
                    return Err(Error::invalid(
                        "profiles_txt",
                        format!("{} profiles for {} cameras", p.len(), out.len()),
                    ));
                }
                p.into_iter().map(Some).collect()
            }
        };
        return Ok(Computed {
            source: "import",
            cameras: out,
            profiles,
            report: None,
        });
    }

    // A rig: gather the 3D points and each camera's clicks, convert the clicks, calibrate.
    type Views = Vec<(i64, Vec<Option<Vector2<f64>>>)>;
    let (points_mm, views, solver, field): (Vec<Vector3<f64>>, Views, Solver, &str) = match input {
        Input::Rig {
            points_mm,
            views,
            solver,
        } => (
            points_mm.iter().map(|p| Vector3::from(*p)).collect(),
            views
                .iter()
                .map(|(id, pts)| (*id, pts.iter().map(|p| p.map(Vector2::from)).collect()))
                .collect(),
            *solver,
            "rig.views",
        ),
        Input::RigCsv {
            rig_csv,
            points_csv,
            camera_ids,
            solver,
        } => {
            let points = recon::formats::rig::parse_rig(rig_csv)
                .map_err(|e| format_error("rig_csv.rig_csv", e))?;
            let clicks = recon::formats::rig::parse_calibration_points(points_csv)
                .map_err(|e| format_error("rig_csv.points_csv", e))?;
            if clicks.len() != camera_ids.len() {
                return Err(Error::invalid(
                    "rig_csv.camera_ids",
                    format!(
                        "the clicks have {} cameras but {} camera ids were given",
                        clicks.len(),
                        camera_ids.len()
                    ),
                ));
            }
            (
                points,
                camera_ids.iter().copied().zip(clicks).collect(),
                *solver,
                "rig_csv.camera_ids",
            )
        }
        Input::Coefficients(_) | Input::CoefficientsCsv { .. } => {
            unreachable!("imports returned above")
        }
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
            Some(id) => Error::invalid(field, format!("camera {id}: {e}")),
            None => Error::invalid(field, e.to_string()),
        }
    })?;
    if req.profiles_txt.is_some() {
        return Err(Error::invalid(
            "profiles_txt",
            "lens profiles go with imported coefficients, not with a rig calibration",
        ));
    }
    Ok(Computed {
        source: "rig",
        profiles: vec![None; ids.len()],
        cameras: ids
            .iter()
            .zip(&calibration.cameras)
            .map(|(id, d)| (*id, d.l))
            .collect(),
        report: Some(CalibrationReportDto::new(&calibration.report, &ids)),
    })
}

/// Most points one triangulation may carry.
pub const MAX_TRIANGULATE_POINTS: usize = 1000;

/// Why a point has no position, and how many cameras it was clicked in.
pub struct Untriangulated {
    pub camera_count: usize,
    pub reason: String,
}

/// Points triangulated through a calibration, in request order, with its cameras' ids (the
/// camera indices of the results index these).
pub struct Triangulated {
    pub camera_ids: Vec<i64>,
    pub points: Vec<std::result::Result<recon::triangulate::Triangulation, Untriangulated>>,
}

/// Triangulates up to [`MAX_TRIANGULATE_POINTS`] points through calibration
/// `calibration_id`, each given as its clicks `(camera_id, uv)` (px, trial convention; lens
/// distortion removed first), on a blocking thread (up to 1000 nonlinear refinements).
///
/// # Errors
/// Invalid `points` if there are none or too many; not found without the calibration;
/// invalid `points[i][j].camera_id` for a camera the calibration lacks or one that appears
/// twice in a point.
pub async fn triangulate(
    db: &store::Db,
    calibration_id: i64,
    points: Vec<Vec<(i64, Vector2<f64>)>>,
    mode: recon::triangulate::Mode,
) -> Result<Triangulated> {
    if points.is_empty() || points.len() > MAX_TRIANGULATE_POINTS {
        return Err(Error::invalid(
            "points",
            format!("must hold 1 to {MAX_TRIANGULATE_POINTS} points"),
        ));
    }
    let cal = load(db, calibration_id).await?;
    tokio::task::spawn_blocking(move || {
        let mut points: Vec<_> = (points.iter().enumerate())
            .map(|(i, clicks)| triangulate_one(&cal, i, clicks, mode))
            .collect::<Result<_>>()?;
        let test = recon::triangulate::OutlierTest::at_noise(request_noise_px(&points));
        for t in points.iter_mut().flatten() {
            test.apply(t);
        }
        let camera_ids = cal.cams.iter().map(|c| c.camera_id).collect();
        Ok(Triangulated { camera_ids, points })
    })
    .await?
}

/// Points a request needs for its own click-noise estimate.
const MIN_POINTS_FOR_NOISE: usize = 20;
/// The click noise assumed for fewer points, px: on the high side of hand clicks, so that a
/// small request flags only clear outliers.
const SMALL_REQUEST_NOISE_PX: f64 = 1.0;

/// The click noise an outlier camera is tested at (`recon::triangulate::significance`): the
/// request's own, estimated from its points when it has [`MIN_POINTS_FOR_NOISE`], else
/// [`SMALL_REQUEST_NOISE_PX`].
fn request_noise_px(
    points: &[std::result::Result<recon::triangulate::Triangulation, Untriangulated>],
) -> f64 {
    let ok: Vec<&recon::triangulate::Triangulation> = points.iter().flatten().collect();
    if ok.len() < MIN_POINTS_FOR_NOISE {
        return SMALL_REQUEST_NOISE_PX;
    }
    recon::triangulate::significance::estimate_noise_px(ok).unwrap_or(SMALL_REQUEST_NOISE_PX)
}

/// Point `i` of a triangulation, from its clicks.
fn triangulate_one(
    cal: &Calibration,
    i: usize,
    clicks: &[(i64, Vector2<f64>)],
    mode: recon::triangulate::Mode,
) -> Result<std::result::Result<recon::triangulate::Triangulation, Untriangulated>> {
    let mut uvs = vec![None; cal.dlts.len()];
    for (j, (camera_id, uv)) in clicks.iter().enumerate() {
        let field = format!("points[{i}][{j}].camera_id");
        let k = cal.index_of(*camera_id, &field)?;
        if uvs[k].replace(cal.undistorted(k, *uv)).is_some() {
            return Err(Error::invalid(
                field,
                "the same camera appears twice in a point",
            ));
        }
    }
    Ok(
        recon::triangulate::triangulate_point(&cal.dlts, &uvs, mode).map_err(|e| Untriangulated {
            camera_count: uvs.iter().flatten().count(),
            reason: e.to_string(),
        }),
    )
}
