//! A reconstruction's accuracy against the trial's expert masks (the paper's Table 2 and
//! Fig 4, [`nodus_recon::accuracy`]; docs/method.md, "Scoring against expert masks"): per view
//! TP, FP, FN and a_t = TP/(TP+FP+FN) of the deformable fit and both rigid baselines, each
//! surface at the time its mask shows; Table 2 per wing; the per-view CSV; a Fig 4-style
//! classification image of one view.
//!
//! Scoring rasterizes every surface in every masked view, seconds for a short trial, so
//! [`accuracy`] computes it once and keeps it as a derived blob (`super::derived`): its JSON,
//! keyed by the result's SHA-256 and a recipe naming everything else the numbers depend on:
//! the trial's masks ([`masks_hash`], also in the export key), the cameras as scoring projects
//! through them, and the wing templates. The accuracy endpoints and the export job read that
//! one cache; whichever asks first fills it.

use nodus_recon::accuracy::{self, FrameScore, FrameSurface, Method, SegmentedView, SummaryRow};
use nodus_recon::pipeline::{Reconstruction, WingInput};
use nodus_recon::raster::Mask;
use utoipa::ToSchema;

use sha2::{Digest, Sha256};

use super::{Error, Result, calibration, derived, png, reconstruction};
use crate::store;

/// The version of the cached accuracy's recipe: bump it when scoring changes its numbers or
/// the DTO its JSON, so that no older cached file is served.
const RECIPE_VERSION: u32 = 1;

/// One scored view: a wing's surface by one method against the expert mask of one camera
/// and frame.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, ToSchema)]
pub struct ViewScoreDto {
    pub wing: String,
    pub camera_id: i64,
    /// The trial frame (0-based): the mask's camera frame minus the camera's whole-frame
    /// offset (as the reconstruction recorded it), the frame whose clicks were made on the
    /// image the expert traced.
    pub frame: i64,
    /// The camera frame the mask was traced on.
    pub camera_frame: i64,
    /// The trial time the mask shows, frames: camera frame − offset. Off `frame` by up to ½
    /// with a sub-frame offset, when the surface is interpolated between `frame` and its
    /// neighbour on that side.
    pub time_frames: f64,
    /// `deformable`, `rigid-paper` or `rigid-best-fit`.
    pub method: String,
    pub true_positive: u64,
    pub false_positive: u64,
    pub false_negative: u64,
    /// a_t = TP / (TP + FP + FN); null when neither mask has a pixel.
    pub accuracy: Option<f64>,
    /// Projected area / face-on area of the surface in this camera.
    #[serde(deserialize_with = "null_as_nan")]
    pub area_ratio: f64,
    /// Below 30 % of face-on: reported, not counted in Table 2.
    pub edge_on: bool,
}

/// One row of Table 2: a wing and method, over the segmented frames.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, ToSchema)]
pub struct Table2RowDto {
    pub wing: String,
    pub method: String,
    /// Segmented frames with at least one counted view.
    pub frames: usize,
    /// Mean and sample s.d. of the per-frame a_t (eq. 3 summed over the frame's counted views).
    pub mean: Option<f64>,
    pub sd: Option<f64>,
    /// Mean a_t over the counted views.
    pub view_mean: Option<f64>,
    pub views_counted: usize,
    pub views_flagged: usize,
    pub frames_flagged: usize,
}

/// A reconstruction's accuracy against the trial's expert masks.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize, ToSchema)]
pub struct AccuracyDto {
    pub reconstruction_id: i64,
    /// Masks the trial has (each scored for every method that has a surface in its frame).
    pub masks: usize,
    pub table2: Vec<Table2RowDto>,
    pub views: Vec<ViewScoreDto>,
}

/// A number JSON wrote as `null` (serde_json writes a non-finite `f64` so) read back as NaN,
/// so that a cached accuracy reads back to what was computed.
fn null_as_nan<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<f64, D::Error> {
    Ok(<Option<f64> as serde::Deserialize>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// The hash of a trial's expert masks (camera, wing, frame and pixels of each, in the store's
/// order): what the accuracy's cache recipe and the export key know of them. Any mask added,
/// removed or replaced changes it.
pub fn masks_hash(masks: &[store::frames::MaskRow]) -> String {
    let mut h = Sha256::new();
    for m in masks {
        h.update(format!(
            "{} {} {} {}\n",
            m.camera_id, m.wing, m.frame, m.sha256
        ));
    }
    crate::blobs::hex(&h.finalize())
}

/// What scoring reads besides the result blob and the masks' pixels, gathered with database
/// reads only: enough to name the cached accuracy ([`Sources::recipe`]) before any of the
/// expensive work.
struct Sources {
    r: store::reconstructions::Reconstruction,
    wings: Vec<WingInput>,
    cameras: Vec<i64>,
    views: Vec<accuracy::ViewCamera>,
    masks: Vec<store::frames::MaskRow>,
}

impl Sources {
    /// The recipe of the cached accuracy of this reconstruction's result: the masks' hash, and
    /// a hash of the cameras (ids, DLTs and lens profiles as scoring projects through them:
    /// they follow the trial's image convention and the cameras' heights) and of the wing
    /// templates (the rigid baselines' rest shapes, the tessellation).
    fn recipe(&self) -> Result<String> {
        let mut h = Sha256::new();
        for (id, v) in self.cameras.iter().zip(&self.views) {
            // Debug prints each f64 exactly (shortest round-trip form).
            h.update(format!("camera {id} {v:?}\n"));
        }
        for w in &self.wings {
            h.update(format!("wing {:?} ", w.name));
            h.update(serde_json::to_vec(&w.template)?);
            h.update(b"\n");
        }
        Ok(format!(
            "accuracy.json;masks={};inputs={};v={RECIPE_VERSION}",
            masks_hash(&self.masks),
            crate::blobs::hex(&h.finalize())
        ))
    }
}

/// What scoring needs: the reconstruction, its templates, the calibration's cameras (DLTs in
/// the upper-left, 0-based convention) and the trial's masks.
pub struct Inputs {
    rec: Reconstruction,
    wings: Vec<WingInput>,
    cameras: Vec<i64>,
    /// Per camera: its DLT and lens profile, upper-left 0-based px.
    views: Vec<accuracy::ViewCamera>,
    /// (wing, view, pixels) of the masks that fall on a reconstructed frame.
    masks: Vec<(String, SegmentedViewOwned, Mask)>,
    /// Every mask of the trial.
    masks_total: usize,
}

/// A mask's place: camera index into [`Inputs::cameras`], the trial frame it belongs
/// to (its camera frame minus the camera's whole-frame offset), the camera frame it was traced
/// on, and the trial time it shows (camera frame − offset; `recon::sync`).
#[derive(Clone, Copy)]
struct SegmentedViewOwned {
    camera: usize,
    frame: usize,
    camera_frame: i64,
    time: f64,
}

impl Inputs {
    /// The control points of `wing`'s surface by `method` at trial frame `frame`.
    fn control_at(
        &self,
        wing: &str,
        frame: usize,
        method: Method,
    ) -> Option<Vec<nalgebra::Vector3<f64>>> {
        let f = self.rec.wing(wing)?.frames.get(frame)?;
        let rest = || {
            let input = self.wings.iter().find(|w| w.name == wing)?;
            Some(&input.template.vertices)
        };
        let control = match method {
            Method::Deformable => f.fit.fitted().map(|d| d.control.clone()),
            Method::RigidPaper => f.paper.control(rest()?),
            Method::RigidBestFit => f.best_fit.control(rest()?),
        }?;
        Some(
            control
                .iter()
                .map(|p| nalgebra::Vector3::from(*p))
                .collect(),
        )
    }

    /// The control points of `wing`'s surface by `method` at the time of the mask `view`: its
    /// trial frame, or with a sub-frame offset between that frame and its neighbour on the
    /// mask's side (`recon::sync::surface_at`); `None` where a needed frame has no such
    /// surface.
    fn control_for(
        &self,
        wing: &str,
        view: &SegmentedViewOwned,
        method: Method,
    ) -> Option<Vec<nalgebra::Vector3<f64>>> {
        let at = self.control_at(wing, view.frame, method)?;
        let s = view.frame as f64 - view.time;
        if s == 0.0 {
            return Some(at);
        }
        let other = if s > 0.0 {
            view.frame.checked_sub(1)?
        } else {
            view.frame + 1
        };
        let neighbour = self.control_at(wing, other, method)?;
        Some(nodus_recon::sync::surface_at(&neighbour, &at, s))
    }

    fn tessellator(&self, wing: &str) -> Result<nodus_recon::subdiv::Tessellator> {
        let input = self
            .wings
            .iter()
            .find(|w| w.name == wing)
            .ok_or_else(|| Error::Conflict(format!("no template for wing {wing:?}")))?;
        // The tessellator alone: building the whole fit (its thin-plate prior) for it was
        // most of an export's time outside the scoring itself.
        nodus_recon::fit::model::tessellator(&input.template, self.rec.options.level)
            .map_err(Error::internal)
    }
}

async fn sources(db: &store::Db, reconstruction_id: i64) -> Result<Sources> {
    let r = reconstruction::row(db, reconstruction_id).await?;
    let wings = reconstruction::templates_of(db, &r).await?;
    let cal = calibration::load(db, r.calibration_id).await?;
    let cameras: Vec<i64> = cal.cams.iter().map(|c| c.camera_id).collect();
    let views = (0..cameras.len()).map(|k| cal.view_camera(k)).collect();
    let (masks, _) = {
        let mut conn = db.read().acquire().await?;
        store::frames::list_masks(&mut conn, r.trial_id, store::Window::all()).await?
    };
    Ok(Sources {
        r,
        wings,
        cameras,
        views,
        masks,
    })
}

/// Reads the result and decodes the masks that fall on its frames. Blocking.
fn load(blobs: &crate::blobs::Blobs, s: Sources) -> Result<Inputs> {
    let Sources {
        r,
        wings,
        cameras,
        views,
        masks: rows,
    } = s;
    let masks_total = rows.len();
    let rec = reconstruction::result(blobs, &r.result_sha256)?;
    let mut masks = Vec::new();
    for m in rows {
        let Some(camera) = cameras.iter().position(|&c| c == m.camera_id) else {
            continue;
        };
        // The frame offsets the reconstruction was made with (none recorded: all 0), so
        // that its accuracy depends on its own inputs only. Masks on camera frames outside
        // the reconstructed trial frames have no surface.
        let offset = rec
            .options
            .frame_offsets
            .get(camera)
            .copied()
            .unwrap_or(0.0);
        let (frame, time) = nodus_recon::sync::trial_frame_of(m.frame, offset);
        let Ok(frame) = usize::try_from(frame) else {
            continue;
        };
        if frame >= rec.frames {
            continue;
        }
        let png = blobs.get(&m.sha256)?;
        let mask = png::decode_mask(&png)?;
        masks.push((
            m.wing,
            SegmentedViewOwned {
                camera,
                frame,
                camera_frame: m.frame,
                time,
            },
            mask,
        ));
    }
    Ok(Inputs {
        rec,
        wings,
        masks_total,
        cameras,
        views,
        masks,
    })
}

/// What scoring reconstruction `reconstruction_id` needs, loaded (the result and the masks'
/// pixels read on a blocking thread).
pub async fn inputs(
    db: &store::Db,
    blobs: &crate::blobs::Blobs,
    reconstruction_id: i64,
) -> Result<Inputs> {
    let s = sources(db, reconstruction_id).await?;
    let blobs = blobs.clone();
    tokio::task::spawn_blocking(move || load(&blobs, s)).await?
}

/// Reconstruction `reconstruction_id`'s accuracy ([`compute`]) from the cache of derived files,
/// scored first and kept there if it is not cached yet (module docs). A template changed
/// since the reconstruction is a conflict, cached or not.
pub async fn accuracy(
    db: &store::Db,
    blobs: &crate::blobs::Blobs,
    reconstruction_id: i64,
) -> Result<AccuracyDto> {
    let s = sources(db, reconstruction_id).await?;
    let recipe = s.recipe()?;
    let source = s.r.result_sha256.clone();
    let sha = derived::cached_or_make(db, blobs, &source, &recipe, "application/json", move |b| {
        let inputs = load(b, s)?;
        super::work::check()?;
        Ok(serde_json::to_vec(&compute(&inputs, reconstruction_id)?)?)
    })
    .await?;
    let blobs = blobs.clone();
    let mut a: AccuracyDto = tokio::task::spawn_blocking(move || -> Result<AccuracyDto> {
        Ok(serde_json::from_slice(&blobs.get(&sha)?)?)
    })
    .await??;
    // Another reconstruction with the same result may have filled the cache.
    a.reconstruction_id = reconstruction_id;
    Ok(a)
}

/// The accuracy of reconstruction `reconstruction_id` against every expert mask of its trial,
/// for the deformable fit and both rigid baselines (module docs), computed afresh on loaded
/// inputs ([`accuracy`] keeps it in the cache). Blocking; checks `super::work::check` per wing
/// and mask.
fn compute(inputs: &Inputs, reconstruction_id: i64) -> Result<AccuracyDto> {
    let mut scores: Vec<FrameScore> = Vec::new();
    for w in &inputs.rec.wings {
        super::work::check()?;
        let mine = || inputs.masks.iter().filter(|(name, _, _)| *name == w.name);
        if mine().next().is_none() {
            continue;
        }
        let tess = inputs.tessellator(&w.name)?;
        // Masks at a trial frame's own time share that frame's surfaces.
        let views: Vec<SegmentedView> = mine()
            .filter(|(_, v, _)| v.time == v.frame as f64)
            .map(|(_, v, mask)| SegmentedView {
                camera: v.camera,
                frame: v.frame,
                mask,
            })
            .collect();
        let methods = [Method::Deformable, Method::RigidPaper, Method::RigidBestFit];
        let controls: Vec<(usize, Method, Vec<nalgebra::Vector3<f64>>)> = (0..w.frames.len())
            .filter(|j| views.iter().any(|v| v.frame == *j))
            .flat_map(|j| {
                methods
                    .into_iter()
                    .filter_map(move |m| Some((j, m, inputs.control_at(&w.name, j, m)?)))
            })
            .collect();
        let surfaces: Vec<FrameSurface> = controls
            .iter()
            .map(|(frame, method, control)| FrameSurface {
                frame: *frame,
                method: *method,
                control,
            })
            .collect();
        let rec = accuracy::WingReconstruction {
            wing: &w.name,
            tessellator: &tess,
            surfaces,
        };
        scores.extend(accuracy::accuracy_for(&rec, &inputs.views, &views));
        // Masks of cameras with a sub-frame offset: the surface at their own time.
        for (_, v, mask) in mine().filter(|(_, v, _)| v.time != v.frame as f64) {
            super::work::check()?;
            for method in methods {
                let Some(control) = inputs.control_for(&w.name, v, method) else {
                    continue;
                };
                let (vertices, triangles) = accuracy::tessellate(&tess, &control);
                scores.push(FrameScore {
                    wing: w.name.clone(),
                    camera: v.camera,
                    frame: v.frame,
                    method,
                    score: accuracy::score_view(
                        &inputs.views[v.camera],
                        &vertices,
                        &triangles,
                        mask,
                    ),
                });
            }
        }
    }
    let table2 = accuracy::table2(&scores)
        .into_iter()
        .map(table_row)
        .collect();
    let view_of = |s: &FrameScore| {
        inputs
            .masks
            .iter()
            .find(|(w, v, _)| *w == s.wing && v.camera == s.camera && v.frame == s.frame)
            .map(|(_, v, _)| *v)
            .expect("every score is of a mask")
    };
    let views = scores
        .iter()
        .map(|s| (s, view_of(s)))
        .map(|(s, v)| ViewScoreDto {
            wing: s.wing.clone(),
            camera_id: inputs.cameras[s.camera],
            frame: s.frame as i64,
            camera_frame: v.camera_frame,
            time_frames: v.time,
            method: s.method.as_str().into(),
            true_positive: s.score.counts.true_positive as u64,
            false_positive: s.score.counts.false_positive as u64,
            false_negative: s.score.counts.false_negative as u64,
            accuracy: s.score.accuracy,
            area_ratio: s.score.area_ratio,
            edge_on: s.score.edge_on,
        })
        .collect();
    Ok(AccuracyDto {
        reconstruction_id,
        masks: inputs.masks_total,
        table2,
        views,
    })
}

fn table_row(r: SummaryRow) -> Table2RowDto {
    Table2RowDto {
        wing: r.wing,
        method: r.method.as_str().into(),
        frames: r.frames,
        mean: r.mean,
        sd: r.sd,
        view_mean: r.view_mean,
        views_counted: r.views_counted,
        views_flagged: r.views_flagged,
        frames_flagged: r.frames_flagged,
    }
}

/// A Fig 4-style classification image (PNG at the camera's size) of `wing`'s surface by
/// `method` against the expert mask of camera `camera_id` at trial frame `frame`: true
/// positives light grey, false positives black, false negatives dark grey, the rest white.
/// Blocking (rasterizes).
pub fn classification(
    inputs: &Inputs,
    wing: &str,
    camera_id: i64,
    frame: i64,
    method: Method,
) -> Result<Vec<u8>> {
    let k = inputs
        .cameras
        .iter()
        .position(|&c| c == camera_id)
        .ok_or_else(|| {
            Error::NotFound(format!(
                "camera {camera_id} is not in this reconstruction's calibration"
            ))
        })?;
    let (_, view, mask) = inputs
        .masks
        .iter()
        .find(|(w, v, _)| *w == wing && v.camera == k && v.frame as i64 == frame)
        .ok_or_else(|| {
            Error::NotFound(format!(
                "no expert mask of {wing} in camera {camera_id} at trial frame {frame}"
            ))
        })?;
    let control = inputs.control_for(wing, view, method).ok_or_else(|| {
        Error::NotFound(format!(
            "{wing} has no {} surface at frame {frame}",
            method.as_str(),
        ))
    })?;
    let tess = inputs.tessellator(wing)?;
    let (vertices, triangles) = accuracy::tessellate(&tess, &control);
    let projected = accuracy::project_mask(
        &inputs.views[k],
        &vertices,
        &triangles,
        mask.width(),
        mask.height(),
    );
    let rgb = accuracy::classification_image(&projected, mask);
    png::encode_rgb(mask.width(), mask.height(), &rgb)
}

/// The per-view scores as CSV (`accuracy.csv`).
pub fn accuracy_csv_text(a: &AccuracyDto) -> String {
    let mut out = String::from(
        "wing,camera_id,frame,method,true_positive_px,false_positive_px,false_negative_px,accuracy,area_ratio,edge_on,camera_frame,time_frames\n",
    );
    for v in &a.views {
        out.push_str(&format!(
            "{},{},{},{},{},{},{},{},{:.6},{},{},{}\n",
            v.wing,
            v.camera_id,
            v.frame,
            v.method,
            v.true_positive,
            v.false_positive,
            v.false_negative,
            v.accuracy.map_or("NaN".into(), |x| format!("{x:.6}")),
            v.area_ratio,
            v.edge_on,
            v.camera_frame,
            v.time_frames
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mask(camera_id: i64, wing: &str, frame: i64, sha256: &str) -> store::frames::MaskRow {
        store::frames::MaskRow {
            camera_id,
            camera: format!("cam{camera_id}"),
            wing: wing.into(),
            frame,
            sha256: sha256.into(),
            created_by: Some(1),
            created_at: 0,
            polygon_json: None,
        }
    }

    /// The cached accuracy's name changes with every mask: one replaced (new pixels), moved to
    /// another frame or wing, added or removed; who drew it or when does not count.
    #[test]
    fn the_masks_hash_names_every_mask() {
        let masks = vec![mask(1, "fore", 3, "aa"), mask(2, "fore", 3, "bb")];
        let h = masks_hash(&masks);
        assert_eq!(h.len(), 64);
        let mut same = masks.clone();
        same[0].created_at = 99;
        same[0].created_by = None;
        same[0].polygon_json = Some("[]".into());
        assert_eq!(masks_hash(&same), h);
        let changed = |f: &dyn Fn(&mut Vec<store::frames::MaskRow>)| {
            let mut m = masks.clone();
            f(&mut m);
            masks_hash(&m)
        };
        for other in [
            changed(&|m| m[1].sha256 = "cc".into()),
            changed(&|m| m[1].frame = 4),
            changed(&|m| m[1].wing = "hind".into()),
            changed(&|m| m[1].camera_id = 3),
            changed(&|m| m.push(mask(3, "fore", 3, "dd"))),
            changed(&|m| {
                m.pop();
            }),
        ] {
            assert_ne!(other, h);
        }
    }
}
