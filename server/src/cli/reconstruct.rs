//! `nodus reconstruct`: the whole pipeline on files — triangulate, fill gaps, fit every wing,
//! measure twist and camber, write tables, JSON and meshes.
//!
//! Runs [`nodus_recon::pipeline::reconstruct`], the same code as the server's reconstruct
//! job, on a coefficient CSV, an `xypts` file (any DLTdv/Argus dialect) and one template JSON
//! per wing (docs/method.md, "File formats"; the wing is named after the template's `name`).
//! Everything is read, validated and computed before anything is written; the outputs are then
//! written all or nothing into `--out DIR` (created if needed):
//! - `metrics.csv`: the metrics table, one row per wing, fitted frame, direction, cut;
//! - `stroke.csv`: `wing,frame,wingbeat,t_over_T,half_stroke,flap_deg`;
//! - `planes.csv`: the least-squares plane Ω per wing and fitted frame;
//! - `reconstruction.json`: the whole [`Reconstruction`] (schema `nodus-reconstruction/1`);
//! - `meshes/reconstruction.glb`: every wing over the whole trial (binary glTF, morph-target
//!   animation, metres, +Y up); `meshes/frameNNNNNN.obj` for each `--obj-frame N` (mm, world);
//! - figures: see [`write_figures`];
//! - with `--zip FILE`, also the export archive the server's export job makes
//!   ([`crate::exports::write_zip`]: tables, JSON, per-wing meshes of every surface kind and
//!   format, glTF, figures and a README naming the input files).

use std::path::{Path, PathBuf};
use std::str::FromStr;

use anyhow::{Context as _, bail};
use nodus_recon::camera::ImageConvention;
use nodus_recon::export::{self, GlbOptions};
use nodus_recon::fit::LambdaRule;
use nodus_recon::fit::noise::NoiseRule;
use nodus_recon::formats::{coefs, points, profile};
use nodus_recon::pipeline::{
    self, NoProgress, PipelineInput, PipelineOptions, Reconstruction, WingInput,
};
use nodus_recon::template::Template;
use nodus_recon::triangulate::Mode;

use super::files::{read_text, write_bytes_all_or_nothing};

/// Reconstruct every wing of a digitized trial and measure twist and camber.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// DLT coefficients: 11 rows × one column per camera, no header.
    #[arg(long, value_name = "COEFS.csv")]
    pub coefs: PathBuf,
    /// One operator's clicks: a DLTdv or Argus xypts file (NaN = not clicked).
    #[arg(long, value_name = "XYPTS.csv")]
    pub xypts: PathBuf,
    /// A wing template (JSON, docs/method.md; marker names = point names). Repeat per wing.
    #[arg(long = "template", value_name = "T.json", required = true)]
    pub templates: Vec<PathBuf>,
    /// Image convention of the coefficients and clicks (matters only with --profiles).
    #[arg(long, default_value = "upper-left-1")]
    pub convention: ImageConvention,
    /// Camera profiles (12-column easyWand/Argus profile.txt): undistort clicks first.
    #[arg(long, value_name = "P.txt")]
    pub profiles: Option<PathBuf>,
    /// Fill interior gaps of at most N frames (cubic spline, never extrapolated).
    #[arg(long, value_name = "N", default_value_t = nodus_recon::gapfill::DEFAULT_MAX_GAP)]
    pub max_gap: usize,
    /// Tessellation level of the measured surface.
    #[arg(long, value_name = "L", default_value_t = pipeline::DEFAULT_LEVEL)]
    pub level: usize,
    /// Triangulation: `optimal` (reprojection error) or `dltdv` (DLTdv's linear solve).
    #[arg(long, default_value = "optimal")]
    pub mode: Mode,
    /// The world's up axis: +X, -X, +Y, -Y, +Z or -Z.
    #[arg(long, default_value = "+Z", allow_hyphen_values = true)]
    pub up: UpArg,
    /// Camera frame rate, Hz (the GLB animation's time axis).
    #[arg(long, value_name = "HZ", default_value_t = 1000.0)]
    pub frame_rate: f64,
    /// Also write meshes/frameNNNNNN.obj for this (1-based) frame; repeatable.
    #[arg(long = "obj-frame", value_name = "N")]
    pub obj_frames: Vec<usize>,
    /// Output directory.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Also write the export archive (the server's export zip) to this file.
    #[arg(long, value_name = "FILE.zip")]
    pub zip: Option<PathBuf>,
    /// Per-camera frame offsets, comma-separated in the coefficients' camera order (trial
    /// frame G is camera frame G + offset; fractional parts move the clicks to the trial's
    /// times, `nodus_recon::sync`). Default: synchronous cameras.
    #[arg(
        long,
        value_name = "O1,O2,…",
        value_delimiter = ',',
        allow_hyphen_values = true
    )]
    pub frame_offsets: Vec<f64>,
    /// Thin-plate weight λ of the fit; with `--lambda-rule noise-scaled`, its value at the
    /// reference marker noise (`nodus_recon::fit::noise`).
    #[arg(long, value_name = "L", default_value_t = nodus_recon::fit::DEFAULT_LAMBDA)]
    pub lambda: f64,
    /// `reml`, `gcv` or `cp` (λ chosen per wing from its own frames,
    /// `nodus_recon::fit::smoothing`),
    /// `noise-scaled` (λ follows the trial's own triangulation residuals) or `fixed`.
    #[arg(long, default_value = "cp")]
    pub lambda_rule: LambdaRuleArg,
    /// Huber threshold k of the fit, mm; with `--huber-rule noise-scaled`, the smallest k
    /// (raised to 2.795 × the trial's marker noise, `nodus_recon::fit::noise`).
    #[arg(long, value_name = "MM", default_value_t = nodus_recon::fit::DEFAULT_HUBER_K_MM)]
    pub huber_k: f64,
    /// `noise-scaled` (k follows the trial's own triangulation residuals) or `fixed`.
    #[arg(long, default_value = "noise-scaled")]
    pub huber_rule: NoiseRuleArg,
    /// Posterior (and as many prior) draws per wing-frame for the metrics' s.d. and
    /// identifiability columns (`nodus_recon::pipeline::uncertainty`); 0 leaves them empty.
    #[arg(
        long,
        value_name = "K",
        default_value_t = nodus_recon::pipeline::uncertainty::DEFAULT_DRAWS,
        value_parser = clap::builder::TypedValueParser::map(
            clap::value_parser!(u16).range(0..=256),
            usize::from
        )
    )]
    pub uncertainty_draws: usize,
    /// Couple neighbouring frames by the temporal prior (second differences of the wing's
    /// smooth shape, its weight chosen by C_p; `nodus_recon::fit::temporal`). Off by default:
    /// see the README's "Temporal prior" for what it gains and costs.
    #[arg(long)]
    pub temporal: bool,
}

/// The `--huber-rule` values.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum NoiseRuleArg {
    NoiseScaled,
    Fixed,
}

impl From<NoiseRuleArg> for NoiseRule {
    fn from(a: NoiseRuleArg) -> Self {
        match a {
            NoiseRuleArg::NoiseScaled => NoiseRule::NoiseScaled,
            NoiseRuleArg::Fixed => NoiseRule::Fixed,
        }
    }
}

/// The `--lambda-rule` values.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum LambdaRuleArg {
    Reml,
    Gcv,
    Cp,
    NoiseScaled,
    Fixed,
}

impl From<LambdaRuleArg> for LambdaRule {
    fn from(a: LambdaRuleArg) -> Self {
        match a {
            LambdaRuleArg::Reml => LambdaRule::Reml,
            LambdaRuleArg::Gcv => LambdaRule::Gcv,
            LambdaRuleArg::Cp => LambdaRule::Cp,
            LambdaRuleArg::NoiseScaled => LambdaRule::NoiseScaled,
            LambdaRuleArg::Fixed => LambdaRule::Fixed,
        }
    }
}

/// A signed world axis.
#[derive(Debug, Clone, Copy)]
pub struct UpArg(pub [f64; 3]);

impl FromStr for UpArg {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let v = match s {
            "+X" | "X" => [1.0, 0.0, 0.0],
            "-X" => [-1.0, 0.0, 0.0],
            "+Y" | "Y" => [0.0, 1.0, 0.0],
            "-Y" => [0.0, -1.0, 0.0],
            "+Z" | "Z" => [0.0, 0.0, 1.0],
            "-Z" => [0.0, 0.0, -1.0],
            _ => {
                return Err(format!(
                    "unknown axis {s:?} (expected +X, -X, +Y, -Y, +Z, -Z)"
                ));
            }
        };
        Ok(Self(v))
    }
}

fn read_template(path: &Path) -> anyhow::Result<WingInput> {
    let text = read_text(path, "template")?;
    let t: Template =
        serde_json::from_str(&text).with_context(|| format!("template {}", path.display()))?;
    t.validate()
        .with_context(|| format!("template {}", path.display()))?;
    Ok(WingInput {
        name: t.name.clone(),
        template: t,
    })
}

/// Runs the subcommand.
///
/// # Errors
/// Unreadable or malformed input (naming the file), inconsistent inputs (camera counts, a
/// template marker with no point column, duplicate wing names), an OBJ frame out of range, or
/// an unwritable output. No output is left behind on error.
pub fn run(args: Args) -> anyhow::Result<()> {
    let dlts = coefs::parse_coefs(&read_text(&args.coefs, "coefficients")?)
        .with_context(|| args.coefs.display().to_string())?;
    let (xy, _dialect) = points::parse_xypts(&read_text(&args.xypts, "xypts")?)
        .with_context(|| args.xypts.display().to_string())?;
    let profiles = match &args.profiles {
        Some(p) => Some(
            profile::parse_profiles(&read_text(p, "camera profiles")?)
                .with_context(|| p.display().to_string())?,
        ),
        None => None,
    };
    let wings = args
        .templates
        .iter()
        .map(|p| read_template(p))
        .collect::<anyhow::Result<Vec<_>>>()?;
    if !(args.frame_rate > 0.0 && args.frame_rate.is_finite()) {
        bail!("--frame-rate must be a positive number of Hz");
    }
    for &f in &args.obj_frames {
        if f == 0 || f > xy.frames() {
            bail!("--obj-frame {f}: the trial has frames 1 to {}", xy.frames());
        }
    }
    let options = PipelineOptions {
        mode: args.mode,
        convention: args.convention,
        max_gap: args.max_gap,
        level: args.level,
        up: args.up.0,
        frame_rate_hz: Some(args.frame_rate),
        frame_offsets: args.frame_offsets.clone(),
        fit: pipeline::FitSettings {
            lambda: args.lambda,
            lambda_rule: args.lambda_rule.into(),
            huber_k_mm: args.huber_k,
            huber_rule: args.huber_rule.into(),
            temporal: args.temporal,
            ..pipeline::FitSettings::default()
        },
        uncertainty: pipeline::UncertaintyOptions {
            draws: args.uncertainty_draws,
            ..pipeline::UncertaintyOptions::default()
        },
        ..PipelineOptions::default()
    };
    let rec = pipeline::reconstruct(
        &PipelineInput {
            dlts: &dlts,
            profiles: profiles.as_deref(),
            points: &xy,
            wings: &wings,
            options: &options,
        },
        &mut NoProgress,
    )?;

    let json = serde_json::to_string(&rec)?.into_bytes();
    let archive = match &args.zip {
        Some(path) => Some((path, zip_archive(&rec, &wings, &args, path)?)),
        None => None,
    };
    let mut outputs: Vec<(PathBuf, Vec<u8>)> = vec![
        ("metrics.csv".into(), rec.metrics_csv().into_bytes()),
        ("stroke.csv".into(), rec.stroke_csv().into_bytes()),
        ("planes.csv".into(), rec.planes_csv().into_bytes()),
        ("reconstruction.json".into(), json),
    ];
    outputs.extend(meshes(&rec, &wings, &args)?);
    outputs.extend(write_figures(&rec, &wings)?);

    std::fs::create_dir_all(args.out.join("meshes"))
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    std::fs::create_dir_all(args.out.join("figures"))
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let outputs: Vec<(PathBuf, &[u8])> = outputs
        .iter()
        .map(|(p, b)| (args.out.join(p), b.as_slice()))
        .collect();
    write_bytes_all_or_nothing(&outputs)?;
    if let Some((path, tmp)) = archive {
        tmp.persist(path)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    for w in &rec.wings {
        eprintln!(
            "{}: {} of {} frames fitted",
            w.name,
            w.fitted_count(),
            rec.frames
        );
    }
    if let Some(n) = rec.fitted.noise {
        eprintln!(
            "marker noise: {:.3} px of click noise, {:.4} mm per coordinate ({} samples)",
            n.click_px, n.marker_mm, n.samples
        );
    }
    let fit = rec.fit_options();
    eprintln!("fit: Huber k = {:.3} mm", fit.huber_k_mm);
    for w in &rec.wings {
        eprintln!("  {}", rec.lambda_line(w));
    }
    // The server's verdict with its default criteria (the server flags or fails the job).
    let verdict = pipeline::sufficiency::assess(&rec, &pipeline::sufficiency::Criteria::default());
    if verdict.verdict != pipeline::sufficiency::Verdict::Sufficient {
        eprintln!("INSUFFICIENT: {}", verdict.explain());
    }
    for w in &verdict.warnings {
        eprintln!("warning: {w}");
    }
    eprintln!(
        "interpolated fraction {:.4}; wrote {} files to {}",
        rec.interpolated_fraction,
        outputs.len(),
        args.out.display()
    );
    Ok(())
}

/// The export archive of `rec` (what the server's export job writes by default, with the
/// input files as provenance and no accuracy: the command line has no expert masks), written
/// to a temporary file beside `path` that the caller moves into place.
fn zip_archive(
    rec: &Reconstruction,
    wings: &[WingInput],
    args: &Args,
    path: &std::path::Path,
) -> anyhow::Result<tempfile::NamedTempFile> {
    use crate::exports::{ExportInput, ExportOptions, write_zip};
    let mut provenance = vec![
        (
            "DLT coefficients".to_owned(),
            args.coefs.display().to_string(),
        ),
        (
            "clicks (xypts)".to_owned(),
            args.xypts.display().to_string(),
        ),
    ];
    if let Some(p) = &args.profiles {
        provenance.push(("camera profiles".to_owned(), p.display().to_string()));
    }
    for (w, p) in wings.iter().zip(&args.templates) {
        provenance.push((format!("wing template {}", w.name), p.display().to_string()));
    }
    provenance.push((
        "pipeline options".to_owned(),
        serde_json::to_string(&rec.options)?,
    ));
    let input = ExportInput {
        title: format!("the reconstruction of {}", args.xypts.display()),
        rec,
        wings: Ok(wings),
        frame_rate_hz: args.frame_rate,
        provenance,
        stale_reasons: Vec::new(),
        accuracy: Err("`nodus reconstruct` has no expert masks to score against".into()).into(),
    };
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => std::path::Path::new("."),
    };
    let mut tmp = tempfile::NamedTempFile::new_in(dir)
        .with_context(|| format!("cannot write {}", path.display()))?;
    let (sink, _) = write_zip(
        &input,
        &ExportOptions::default(),
        std::io::BufWriter::new(tmp.as_file_mut()),
        &mut |_, _| std::ops::ControlFlow::Continue(()),
    )?;
    sink.into_inner().map_err(|e| e.into_error())?;
    Ok(tmp)
}

/// The GLB of the whole trial and the requested OBJ frames (paths relative to DIR).
fn meshes(
    rec: &Reconstruction,
    wings: &[WingInput],
    args: &Args,
) -> anyhow::Result<Vec<(PathBuf, Vec<u8>)>> {
    let view = pipeline::export_view(rec, wings, args.frame_rate)?;
    let mut out = Vec::new();
    if view
        .wings
        .iter()
        .any(|w| w.frames.iter().any(Option::is_some))
    {
        out.push((
            PathBuf::from("meshes/reconstruction.glb"),
            export::glb(&view, &GlbOptions::default())?,
        ));
    }
    for &f in &args.obj_frames {
        out.push((
            PathBuf::from(format!("meshes/frame{f:06}.obj")),
            export::obj_frame(&view, f - 1)?.into_bytes(),
        ));
    }
    Ok(out)
}

/// The paper's Figs 6–9 for this reconstruction, as (path relative to DIR, bytes):
/// `figures/fig6-<wing>.svg` … `figures/fig9-<wing>.png` per wing with a stroke analysis.
fn write_figures(
    rec: &Reconstruction,
    wings: &[WingInput],
) -> anyhow::Result<Vec<(PathBuf, Vec<u8>)>> {
    let figures = crate::figures::from_reconstruction(rec, wings)?;
    for (wing, reason) in &figures.skipped {
        eprintln!("{wing}: no figures ({reason})");
    }
    Ok(crate::figures::figure_files(&figures.wings)?
        .into_iter()
        .map(|(name, bytes)| (PathBuf::from("figures").join(name), bytes))
        .collect())
}
