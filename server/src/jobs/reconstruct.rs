//! The `reconstruct` job: one operator's digitization through `nodus_recon::pipeline`.
//!
//! A reconstruction is named by its inputs ([`Inputs`]): the digitization, calibration and
//! wing templates with their versions, the pipeline options (with the fit settings the request
//! chose) and the sufficiency criteria. [`Inputs::current`] reads them as they are now (at
//! submission); the job re-reads them and refuses to run if any changed in between, so the
//! stored versions always describe what was computed. The same inputs give the same
//! [`Inputs::key`], which is both the job's idempotency key and the reconstruction's identity:
//! submitting unchanged inputs again returns the earlier job, and the same digitization with
//! other fit settings or criteria is another reconstruction.
//!
//! Staleness compares like with like ([`Inputs::stale_reasons`]): the current inputs are read
//! with the reconstruction's own [`Settings`], so a reconstruction made with λ fixed at 0.001
//! is not stale because the defaults say otherwise; only a changed digitization, calibration,
//! template, frame offset or pipeline default (other than the fit settings) makes it stale.
//!
//! After the pipeline, the result is judged ([`nodus_recon::pipeline::sufficiency`]): with no
//! fitted wing-frame at all the job fails, saying why (frames fitted per wing, click noise);
//! with too few it succeeds flagged `insufficient`, with the reasons and warnings in the
//! summary, and is never pooled into an aggregate.

use std::sync::Arc;

use nodus_recon as recon;
use recon::formats::points::XyPoints;
use recon::pipeline::sufficiency::{self, Criteria, Verdict};
use recon::pipeline::{
    self, FitSettings, PipelineError, PipelineInput, PipelineOptions, UncertaintyOptions, WingInput,
};
use serde::{Deserialize, Serialize};
use sqlx::SqliteConnection;

use super::{Context, Control, JobError};
use crate::{domain, store};

/// A wing template as used: id, name and version.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct TemplateRef {
    pub id: i64,
    pub name: String,
    pub version: i64,
}

/// What a reconstruction is made from; the job's payload.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Inputs {
    pub trial_id: i64,
    pub digitization_id: i64,
    pub operator_id: i64,
    pub digitization_version: i64,
    pub calibration_id: i64,
    pub calibration_version: i64,
    /// Ordered by name.
    pub templates: Vec<TemplateRef>,
    /// The pipeline options (`nodus_recon::pipeline::PipelineOptions` as JSON), with the
    /// request's fit settings in `fit`.
    pub options: serde_json::Value,
    /// What makes the result sufficient; `None` for reconstructions made before the criteria
    /// existed (never assessed).
    #[serde(default)]
    pub sufficiency: Option<Criteria>,
}

/// What a request chooses beyond the input versions: the fit settings and the sufficiency
/// criteria.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// `nodus_recon::pipeline::FitSettings` as JSON: kept as the request resolved it, so that
    /// a stored reconstruction's settings compare with themselves.
    pub fit: serde_json::Value,
    pub sufficiency: Option<Criteria>,
    /// How the metrics' posterior s.d.s are drawn (`options.uncertainty`).
    pub uncertainty: UncertaintyOptions,
}

impl Settings {
    /// The settings of a request.
    pub fn new(fit: &FitSettings, sufficiency: Criteria, uncertainty: UncertaintyOptions) -> Self {
        Settings {
            fit: serde_json::to_value(fit).unwrap_or_default(),
            sufficiency: Some(sufficiency),
            uncertainty,
        }
    }

    /// The defaults: an empty request.
    pub fn defaults() -> Self {
        Settings::new(
            &FitSettings::default(),
            Criteria::default(),
            UncertaintyOptions::default(),
        )
    }

    /// The settings `inputs` were made with.
    pub fn of(inputs: &Inputs) -> Self {
        Settings {
            fit: inputs
                .options
                .get("fit")
                .cloned()
                .unwrap_or_else(|| Settings::defaults().fit),
            sufficiency: inputs.sufficiency,
            uncertainty: inputs
                .options
                .get("uncertainty")
                .and_then(|u| serde_json::from_value(u.clone()).ok())
                .unwrap_or_default(),
        }
    }
}

/// Why inputs cannot be read: the field of the request to blame, and the reason.
#[derive(Debug)]
pub struct InputError {
    pub field: &'static str,
    pub reason: String,
    /// The digitization does not exist (404 rather than 422).
    pub missing_digitization: bool,
}

impl InputError {
    fn new(field: &'static str, reason: impl Into<String>) -> Self {
        InputError {
            field,
            reason: reason.into(),
            missing_digitization: false,
        }
    }
}

impl Inputs {
    /// The inputs of reconstructing `digitization_id` now, with `calibration_id` or else the
    /// trial's newest calibration, and `settings`.
    pub async fn current(
        conn: &mut SqliteConnection,
        digitization_id: i64,
        calibration_id: Option<i64>,
        settings: &Settings,
    ) -> Result<Result<Inputs, InputError>, sqlx::Error> {
        let Some(d) = store::digitizations::get(&mut *conn, digitization_id).await? else {
            return Ok(Err(InputError {
                field: "digitization_id",
                reason: format!("digitization {digitization_id} does not exist"),
                missing_digitization: true,
            }));
        };
        let Some(trial) = store::trials::get(&mut *conn, d.trial_id).await? else {
            return Ok(Err(InputError::new("digitization_id", "its trial is gone")));
        };
        let calibration = match calibration_id {
            Some(id) => match store::calibrations::get(&mut *conn, id).await? {
                Some(c) if c.trial_id == d.trial_id => c,
                Some(_) => {
                    return Ok(Err(InputError::new(
                        "calibration_id",
                        format!(
                            "calibration {id} is not a calibration of trial {}",
                            d.trial_id
                        ),
                    )));
                }
                None => {
                    return Ok(Err(InputError::new(
                        "calibration_id",
                        format!("calibration {id} does not exist"),
                    )));
                }
            },
            None => match store::calibrations::newest(&mut *conn, d.trial_id).await? {
                Some(c) => c,
                None => {
                    return Ok(Err(InputError::new(
                        "calibration_id",
                        format!(
                            "trial {} has no calibration to reconstruct with",
                            d.trial_id
                        ),
                    )));
                }
            },
        };
        let templates = store::templates::list(&mut *conn, d.trial_id)
            .await?
            .into_iter()
            .map(|t| TemplateRef {
                id: t.wing_template_id,
                name: t.name,
                version: t.version,
            })
            .collect();
        // The cameras' frame offsets, in the calibration's camera order (its DLTs' order),
        // are part of the options when any is set: changing one makes reconstructions stale.
        let mut offsets = Vec::new();
        for c in store::calibrations::cameras(&mut *conn, calibration.calibration_id).await? {
            offsets.push(store::frames::offset(&mut *conn, c.camera_id).await?);
        }
        if offsets.iter().all(|&o| o == 0.0) {
            offsets.clear();
        }
        Ok(Ok(Inputs {
            trial_id: d.trial_id,
            digitization_id,
            operator_id: d.operator_id,
            digitization_version: d.version,
            calibration_id: calibration.calibration_id,
            calibration_version: calibration.version,
            templates,
            options: default_options(&trial, offsets, settings),
            sufficiency: settings.sufficiency,
        }))
    }

    /// What changed since these inputs were read (empty: they are current), comparing like
    /// with like: the current inputs are read with this calibration and these [`Settings`].
    pub async fn stale_reasons(
        &self,
        conn: &mut SqliteConnection,
    ) -> Result<Vec<String>, sqlx::Error> {
        let settings = Settings {
            // Made before the criteria existed: compare with today's, so that it is stale.
            sufficiency: self.sufficiency.or(Some(Criteria::default())),
            ..Settings::of(self)
        };
        let now = Inputs::current(
            conn,
            self.digitization_id,
            Some(self.calibration_id),
            &settings,
        )
        .await?;
        Ok(self.changes(&now))
    }

    /// The inputs a stored reconstruction was made from.
    pub fn of_row(r: &store::reconstructions::Reconstruction) -> Result<Inputs, serde_json::Error> {
        Ok(Inputs {
            trial_id: r.trial_id,
            digitization_id: r.digitization_id,
            operator_id: r.operator_id,
            digitization_version: r.digitization_version,
            calibration_id: r.calibration_id,
            calibration_version: r.calibration_version,
            templates: serde_json::from_str(&r.templates_json)?,
            options: serde_json::from_str(&r.options_json)?,
            sufficiency: match &r.sufficiency_json {
                Some(j) => Some(serde_json::from_str(j)?),
                None => None,
            },
        })
    }

    /// The canonical text of the inputs: equal inputs, equal key.
    pub fn key(&self) -> String {
        let t: Vec<[i64; 2]> = self.templates.iter().map(|t| [t.id, t.version]).collect();
        serde_json::json!({
            "digitization": [self.digitization_id, self.digitization_version],
            "calibration": [self.calibration_id, self.calibration_version],
            "templates": t,
            "options": self.options,
            "sufficiency": self.sufficiency,
        })
        .to_string()
    }

    /// What differs between these inputs and `now` (empty if nothing), for people to read.
    pub fn changes(&self, now: &Result<Inputs, InputError>) -> Vec<String> {
        let now = match now {
            Ok(n) => n,
            Err(e) => return vec![e.reason.clone()],
        };
        let mut out = Vec::new();
        if now.digitization_version != self.digitization_version {
            out.push(format!(
                "digitization {} is at version {}, was {}",
                self.digitization_id, now.digitization_version, self.digitization_version
            ));
        }
        if now.calibration_id != self.calibration_id
            || now.calibration_version != self.calibration_version
        {
            out.push(format!(
                "calibration {} v{} is now calibration {} v{}",
                self.calibration_id,
                self.calibration_version,
                now.calibration_id,
                now.calibration_version
            ));
        }
        if now.templates != self.templates {
            let show = |ts: &[TemplateRef]| {
                ts.iter()
                    .map(|t| format!("{} (id {}, v{})", t.name, t.id, t.version))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            out.push(format!(
                "wing templates are [{}], were [{}]",
                show(&now.templates),
                show(&self.templates)
            ));
        }
        // The cameras' frame offsets travel in the options; name them when they are what moved.
        let offsets = |o: &serde_json::Value| o.get("frame_offsets").cloned();
        let without = |o: &serde_json::Value| {
            let mut o = o.clone();
            if let Some(m) = o.as_object_mut() {
                m.remove("frame_offsets");
            }
            o
        };
        if offsets(&now.options) != offsets(&self.options) {
            let show =
                |o: Option<serde_json::Value>| o.map_or("none".to_owned(), |v| v.to_string());
            out.push(format!(
                "the cameras' frame offsets are {}, were {}",
                show(offsets(&now.options)),
                show(offsets(&self.options))
            ));
        }
        if without(&now.options) != without(&self.options) {
            out.push("the pipeline options changed".into());
        }
        if now.sufficiency != self.sufficiency {
            let show = |c: Option<Criteria>| {
                c.map_or(
                    "none (made before reconstructions were assessed)".to_owned(),
                    |c| serde_json::to_string(&c).unwrap_or_default(),
                )
            };
            out.push(format!(
                "the sufficiency criteria are {}, were {}",
                show(now.sufficiency),
                show(self.sufficiency)
            ));
        }
        out
    }
}

/// The pipeline's options for a trial: its frame rate, up axis and image convention, the
/// cameras' frame offsets (empty when all are 0), the fit settings and the uncertainty's
/// draws of `settings`; defaults otherwise.
fn default_options(
    trial: &store::trials::Trial,
    frame_offsets: Vec<f64>,
    settings: &Settings,
) -> serde_json::Value {
    let fit = &settings.fit;
    let mut o = PipelineOptions {
        frame_rate_hz: Some(trial.frame_rate_hz),
        frame_offsets,
        uncertainty: settings.uncertainty,
        ..PipelineOptions::default()
    };
    if let Some(c) = crate::domain::convention::ImageConvention::from_columns(
        &trial.image_origin,
        trial.first_pixel,
    ) {
        o.convention = c.into();
    }
    // "+Z", "-Y", …: the sign, then the axis.
    let sign = if trial.up_axis.starts_with('-') {
        -1.0
    } else {
        1.0
    };
    if let Some(k) = ["X", "Y", "Z"]
        .iter()
        .position(|a| trial.up_axis.ends_with(a))
    {
        o.up = [0.0; 3];
        o.up[k] = sign;
    }
    let mut v = serde_json::to_value(&o).unwrap_or_default();
    if let Some(m) = v.as_object_mut() {
        m.insert("fit".to_owned(), fit.clone());
    }
    v
}

/// Everything the pipeline needs, read from the database.
struct Loaded {
    dlts: Vec<recon::camera::Dlt>,
    points: XyPoints,
    wings: Vec<(String, recon::template::Template)>,
}

/// Reads the inputs named by `want` and checks they are still at those versions.
async fn load(ctx: &Context, want: &Inputs) -> Result<Loaded, JobError> {
    // One read transaction: the versions and the clicks come from the same snapshot.
    let mut rx = ctx.db.read().begin().await?;
    let changes = want.stale_reasons(&mut rx).await?;
    if !changes.is_empty() {
        return Err(JobError::Invalid(format!(
            "the inputs changed after the job was submitted ({}); submit it again",
            changes.join("; ")
        )));
    }
    let markers = store::markers::list(&mut *rx, want.trial_id).await?;
    let clicks = store::digitizations::points(&mut *rx, want.digitization_id).await?;
    let trial = store::trials::get(&mut *rx, want.trial_id)
        .await?
        .ok_or_else(|| JobError::Invalid(format!("trial {} is gone", want.trial_id)))?;
    let mut wings = Vec::new();
    for t in &want.templates {
        let row = store::templates::get(&mut *rx, t.id)
            .await?
            .ok_or_else(|| JobError::Invalid(format!("wing template {} is gone", t.id)))?;
        let template: recon::template::Template = serde_json::from_str(&row.template_json)
            .map_err(|e| JobError::Invalid(format!("wing template {}: {e}", t.id)))?;
        wings.push((row.name, template));
    }
    rx.commit().await?;
    // Calibrations are never updated in place (only created and deleted), so reading the
    // coefficients outside the snapshot cannot mix versions; the version is checked again.
    let cal = crate::domain::calibration::load(&ctx.db, want.calibration_id)
        .await
        .map_err(|e| JobError::Invalid(format!("calibration {}: {e}", want.calibration_id)))?;
    if cal.row.version != want.calibration_version {
        return Err(JobError::Invalid(format!(
            "calibration {} changed after the job was submitted; submit it again",
            want.calibration_id
        )));
    }
    let names: Vec<String> = markers.iter().map(|m| m.name.clone()).collect();
    if names.len() > crate::bounds::MAX_MARKERS {
        return Err(JobError::Invalid(format!(
            "trial {} has {} markers, more than the {} a trial may have",
            want.trial_id,
            names.len(),
            crate::bounds::MAX_MARKERS
        )));
    }
    // Clicks stored before the bounds existed may index frames no table can hold: refuse them
    // by name rather than size a table by them (crate::bounds).
    let limit = crate::bounds::frame_limit(&trial);
    let bad: Vec<&store::digitizations::Point> = clicks
        .iter()
        .filter(|c| !domain::clicks::in_bounds(c, limit))
        .collect();
    if let Some(first) = bad.first() {
        return Err(JobError::Invalid(format!(
            "digitization {} has {} click(s) outside the trial's frames 0..{limit} or not finite \
             (first: marker {}, frame {}); delete them and submit again",
            want.digitization_id,
            bad.len(),
            first.marker,
            first.frame
        )));
    }
    let frames = domain::clicks::frame_count(&trial, &clicks);
    // The pipeline's table is dense (frames × markers × cameras × 2), so a trial declaring 10⁶
    // frames is refused by its size rather than allocated (crate::bounds::MAX_DENSE_CELLS).
    let cols = names.len() * cal.cams.len() * 2;
    if crate::bounds::dense_cells(frames, cols).is_none() {
        return Err(JobError::Invalid(format!(
            "the clicks' table would be {frames} frames (the trial's frame_count or last click) \
             × {cols} columns ({} markers × {} cameras × 2), more than the {} cells a \
             reconstruction may hold; lower the trial's frame_count to the frames digitized",
            names.len(),
            cal.cams.len(),
            crate::bounds::MAX_DENSE_CELLS
        )));
    }
    // Columns in the calibration's camera order, the order of its DLTs; clicks in cameras the
    // calibration does not cover cannot be triangulated and are left out. Lens distortion is
    // removed here, per camera, so the pipeline sees ideal DLT coordinates.
    let marker_ids: Vec<i64> = markers.iter().map(|m| m.marker_id).collect();
    let camera_ids: Vec<i64> = cal.cams.iter().map(|c| c.camera_id).collect();
    let columns = domain::clicks::Columns {
        marker_ids: &marker_ids,
        camera_ids: &camera_ids,
    };
    let points = domain::clicks::table(names, &columns, frames, &clicks, |k, uv| {
        cal.undistorted(k, uv)
    });
    Ok(Loaded {
        dlts: cal.dlts,
        points,
        wings,
    })
}

/// The clicks the inputs name, as the pipeline saw them (calibration camera order, lens
/// distortion removed); an error if the inputs are no longer current.
pub async fn clicks(ctx: &Context, inputs: &Inputs) -> Result<XyPoints, JobError> {
    Ok(load(ctx, inputs).await?.points)
}

/// The stored result: the reconstruction's JSON, a small summary of it, and the verdict.
struct Computed {
    json: Vec<u8>,
    summary: serde_json::Value,
    assessment: sufficiency::Assessment,
}

/// Runs the pipeline (blocking; call on a blocking thread) and judges its result by
/// `criteria`.
///
/// # Errors
/// [`JobError::Invalid`] for bad options or inputs, and when no wing-frame was fitted at all
/// (with the per-wing counts and the click noise).
fn compute(
    loaded: &Loaded,
    options: &serde_json::Value,
    criteria: &Criteria,
    c: &Control,
) -> Result<Computed, JobError> {
    let options: PipelineOptions = serde_json::from_value(options.clone())
        .map_err(|e| JobError::Invalid(format!("pipeline options: {e}")))?;
    let wings: Vec<WingInput> = loaded
        .wings
        .iter()
        .map(|(name, template)| WingInput {
            name: name.clone(),
            template: template.clone(),
        })
        .collect();
    let input = PipelineInput {
        dlts: &loaded.dlts,
        // Clicks were undistorted per camera when loaded.
        profiles: None,
        points: &loaded.points,
        wings: &wings,
        options: &options,
    };
    let mut progress = |fraction: f64, message: &str| c.step(0.05 + 0.9 * fraction, message);
    let rec = match pipeline::reconstruct(&input, &mut progress) {
        Ok(r) => r,
        Err(PipelineError::Cancelled) => {
            return Err(c.stop_reason().unwrap_or(JobError::Cancelled));
        }
        Err(e) => return Err(JobError::Invalid(format!("reconstruction: {e}"))),
    };
    let assessment = sufficiency::assess(&rec, criteria);
    if assessment.verdict == Verdict::NothingFitted {
        return Err(JobError::Invalid(format!(
            "no wing-frame could be fitted, so there is nothing to report: {}",
            assessment.explain()
        )));
    }
    let _ = c.step(0.96, "storing the result");
    let json = crate::domain::reconstruction::encode(&rec);
    let insufficient = assessment.verdict != Verdict::Sufficient;
    let summary = serde_json::json!({
        "schema": rec.schema,
        "frames": rec.frames,
        "points": rec.points.len(),
        "interpolated_fraction": rec.interpolated_fraction,
        "click_noise_px": rec.fitted.noise.map(|n| n.click_px),
        "marker_noise_mm": rec.fitted.noise.map(|n| n.marker_mm),
        "fit_lambda": rec.fit_options().lambda,
        "fit_huber_k_mm": rec.fit_options().huber_k_mm,
        "insufficient": insufficient,
        "insufficient_reasons": assessment.reasons,
        "warnings": assessment.warnings,
        "wings": rec.wings.iter().zip(&assessment.wings).map(|(w, a)| serde_json::json!({
            "name": w.name,
            "frames_fitted": w.fitted_count(),
            "lambda": rec.wing_lambda(w),
            "lambda_criterion": w.smoothing.as_ref().map(|s| s.criterion),
            "frames_measured": w.frames.iter().filter(|f| f.metrics.is_some()).count(),
            "frames_eligible": a.eligible_frames,
            "fitted_fraction": a.fitted_fraction,
            "sufficient": a.sufficient,
        })).collect::<Vec<_>>(),
        "result_bytes": json.len(),
    });
    Ok(Computed {
        json,
        summary,
        assessment,
    })
}

/// A stored reconstruction's verdict, read from its summary (reconstructions made before
/// they were assessed read as sufficient, without reasons or warnings; their
/// `sufficiency_json` is NULL, which makes them stale).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Judged {
    pub insufficient: bool,
    pub reasons: Vec<String>,
    pub warnings: Vec<String>,
}

impl Judged {
    /// The verdict in a reconstruction's `summary_json`.
    pub fn of_row(r: &store::reconstructions::Reconstruction) -> Judged {
        let s: serde_json::Value = serde_json::from_str(&r.summary_json).unwrap_or_default();
        let strings =
            |k: &str| -> Vec<String> { serde_json::from_value(s[k].clone()).unwrap_or_default() };
        Judged {
            insufficient: s["insufficient"].as_bool().unwrap_or(false),
            reasons: strings("insufficient_reasons"),
            warnings: strings("warnings"),
        }
    }
}

/// Runs a `reconstruct` job to its end: load, compute, store (one transaction with the job's
/// success).
pub async fn run(
    ctx: &Context,
    job: &store::jobs::Job,
    owner: &str,
    control: Arc<Control>,
) -> Result<(), JobError> {
    let mut inputs: Inputs = serde_json::from_str(&job.payload_json)
        .map_err(|e| JobError::Invalid(format!("the job's payload is not valid: {e}")))?;
    // Queued before the criteria existed: judge by the defaults.
    let criteria = *inputs.sufficiency.get_or_insert_with(Criteria::default);
    let _ = control.step(0.0, "loading inputs");
    control.check()?;
    let key = inputs.key();
    let loaded = load(ctx, &inputs).await?;
    let c = control.clone();
    let options = inputs.options.clone();
    let settings = ctx.settings.clone();
    let job_id = job.job_id;
    let computed = tokio::task::spawn_blocking(move || {
        super::test_panic_hook(&settings, job_id);
        compute(&loaded, &options, &criteria, &c)
    })
    .await
    .map_err(JobError::from_join)??;
    control.check()?;
    let blobs = ctx.blobs.clone();
    let json = computed.json;
    let size = json.len() as i64;
    let sha = tokio::task::spawn_blocking(move || blobs.put(&json))
        .await
        .map_err(JobError::from_join)??;
    let templates_json =
        serde_json::to_string(&inputs.templates).map_err(|e| JobError::Transient(e.to_string()))?;
    let options_json = inputs.options.to_string();
    let sufficiency_json =
        serde_json::to_string(&criteria).map_err(|e| JobError::Transient(e.to_string()))?;
    let summary_json = computed.summary.to_string();
    let mut tx = ctx.db.begin_write().await?;
    store::images::insert_blob(
        &mut tx,
        &sha,
        size,
        nodus_recon::pipeline::stored::MEDIA_TYPE,
    )
    .await?;
    let id = store::reconstructions::insert(
        &mut tx,
        &store::reconstructions::NewReconstruction {
            trial_id: inputs.trial_id,
            digitization_id: inputs.digitization_id,
            operator_id: inputs.operator_id,
            digitization_version: inputs.digitization_version,
            calibration_id: inputs.calibration_id,
            calibration_version: inputs.calibration_version,
            templates_json: &templates_json,
            options_json: &options_json,
            sufficiency_json: &sufficiency_json,
            inputs_key: &key,
            job_id: job.job_id,
            result_sha256: &sha,
            summary_json: &summary_json,
        },
    )
    .await?;
    let a = &computed.assessment;
    let result = serde_json::json!({
        "reconstruction_id": id,
        "insufficient": a.verdict != Verdict::Sufficient,
        "insufficient_reasons": a.reasons,
        "warnings": a.warnings,
    })
    .to_string();
    if !store::jobs::succeed(&mut tx, job.job_id, owner, &result).await? {
        // Dropping `tx` rolls the reconstruction back: the job belongs to someone else now.
        return Err(JobError::LeaseLost);
    }
    tx.commit().await?;
    Ok(())
}

/// The metrics CSV of a stored reconstruction's bytes.
pub fn metrics_csv(bytes: &[u8]) -> Result<String, String> {
    let rec = crate::domain::reconstruction::decode(bytes).map_err(|e| e.to_string())?;
    Ok(rec.metrics_csv())
}
