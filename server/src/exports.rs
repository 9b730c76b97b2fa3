//! Export archives: everything one reconstruction has, as one zip (issue 7 item 3). The
//! server's `export` job and `nodus reconstruct --zip` both call [`write_zip`].
//!
//! # Layout of the archive
//! - `README.txt`: what each file is, units, the input versions and the Nodus version, and
//!   whether the reconstruction was stale when exported (with the reasons); a list of every
//!   file with its size closes it.
//! - `reconstruction.json`: the whole result (`nodus-reconstruction/1`), the JSON form of
//!   what is stored (`nodus_recon::pipeline::stored`: no camber lines, f32 per-frame numbers).
//! - `metrics.csv`, `stroke.csv`, `planes.csv`, `markers.csv`: the pipeline's tables
//!   (`nodus_recon::pipeline::output`).
//! - per wing `<w>` (the name as a file-name part) and surface kind `<s>` (`deformable`,
//!   `paper`, `best-fit`):
//!   - `wings/<w>/control-<s>.csv`: the control points of every frame with that surface;
//!   - `wings/<w>/<s>/<w>_NNNNNN.obj|.ply|.vtk`, only when `formats` asks for them (the
//!     default is `glb` alone): the surface of trial frame NNNNNN, one file a
//!     frame (frames without the surface have none), with `<w>.vtk.series` and
//!     `<w>.ply.series` indices that ParaView opens as one time-varying dataset
//!     (`nodus_recon::export::series`); Blender imports the numbered OBJ files as a sequence,
//!     or better the animated glTF below;
//!   - `wings/<w>/fig6.svg` … `fig9.svg`: the paper's figures (deformable fit only);
//! - `wings-<s>.glb`: every wing of surface kind `<s>` over the whole trial, one morph target a
//!   frame, animated at the trial's frame rate (metres, +Y up; Blender and three.js play it),
//!   tessellated at [`GLB_LEVEL`];
//! - `accuracy/accuracy.csv`, `accuracy/accuracy.json`: scores against the trial's expert
//!   masks (per view, and Table 2), when the trial has masks.
//!
//! # Aggregate archives
//! [`write_aggregate_zip`]: `README.txt` (members, operators, staleness), `aggregate.json` (as
//! stored), `metrics.csv` (n, mean, s.d., min, max, 95 % CI per wing, frame, direction, cut
//! and metric), `markers.csv` (the markers' 3D spread) and per wing `wings/<w>/fig7.svg`,
//! `fig8.svg` (camber ratio and twist with ± s.d. error bars).
//!
//! # Memory
//! The archive goes to a `Write + Seek` sink (a temporary file in the blob store for the
//! job); `reconstruction.json` and `aggregate.json` are serialized straight into their
//! entries, so neither the zip nor a JSON text is ever held whole.
//!
//! # Determinism
//! Entries carry the zip epoch (1980-01-01) as their time and are written in a fixed order,
//! so equal inputs and options give byte-identical archives (and one content-addressed blob).

use std::io::{Seek, Write};
use std::ops::ControlFlow;

use nodus_recon::export::{self as rexport, GlbOptions};
use nodus_recon::pipeline::{self, Reconstruction, Surfaces, WingInput};
use serde::{Deserialize, Serialize};
use zip::write::SimpleFileOptions;

use crate::figures;

/// Which surfaces of each frame are exported.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Serialize,
    Deserialize,
    utoipa::ToSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum SurfaceKind {
    /// The per-frame deformable fit.
    Deformable,
    /// The `paper` rigid baseline.
    Paper,
    /// The `best-fit` rigid baseline.
    BestFit,
}

impl SurfaceKind {
    /// All kinds, in archive order.
    pub const ALL: [SurfaceKind; 3] = [
        SurfaceKind::Deformable,
        SurfaceKind::Paper,
        SurfaceKind::BestFit,
    ];

    /// The name used in file names and options.
    pub fn as_str(self) -> &'static str {
        match self {
            SurfaceKind::Deformable => "deformable",
            SurfaceKind::Paper => "paper",
            SurfaceKind::BestFit => "best-fit",
        }
    }

    /// The pipeline's selector.
    pub fn surfaces(self) -> Surfaces {
        match self {
            SurfaceKind::Deformable => Surfaces::Deformable,
            SurfaceKind::Paper => Surfaces::Paper,
            SurfaceKind::BestFit => Surfaces::BestFit,
        }
    }
}

/// A mesh file format.
#[derive(
    Debug,
    Clone,
    Copy,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    Hash,
    Serialize,
    Deserialize,
    utoipa::ToSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum MeshFormat {
    /// Wavefront OBJ per frame.
    Obj,
    /// ASCII PLY per frame.
    Ply,
    /// Legacy VTK polydata per frame.
    Vtk,
    /// Binary glTF of the whole trial (animated).
    Glb,
}

impl MeshFormat {
    /// All formats, in archive order.
    pub const ALL: [MeshFormat; 4] = [
        MeshFormat::Obj,
        MeshFormat::Ply,
        MeshFormat::Vtk,
        MeshFormat::Glb,
    ];

    /// The file extension.
    pub fn ext(self) -> &'static str {
        match self {
            MeshFormat::Obj => "obj",
            MeshFormat::Ply => "ply",
            MeshFormat::Vtk => "vtk",
            MeshFormat::Glb => "glb",
        }
    }
}

/// What an archive holds. The default is what a lab keeps: the tables, every surface kind's
/// control points and animated glTF, and the figures; the per-frame OBJ, PLY and VTK files
/// (one file per wing, frame and surface kind, tens of times the bytes) are asked for by name.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ExportOptions {
    /// Surface kinds of the meshes and control points (ascending, distinct).
    pub surfaces: Vec<SurfaceKind>,
    /// Mesh formats (ascending, distinct); empty: no meshes (control points stay).
    pub formats: Vec<MeshFormat>,
    /// Figs 6–9 per wing.
    pub figures: bool,
}

impl Default for ExportOptions {
    fn default() -> Self {
        Self {
            surfaces: SurfaceKind::ALL.to_vec(),
            formats: vec![MeshFormat::Glb],
            figures: true,
        }
    }
}

impl ExportOptions {
    /// The same options in canonical form (sorted, deduplicated), so equal choices compare
    /// and key equal.
    pub fn canonical(mut self) -> Self {
        self.surfaces.sort_unstable();
        self.surfaces.dedup();
        self.formats.sort_unstable();
        self.formats.dedup();
        self
    }
}

/// The accuracy scores, as written.
#[derive(Debug, Clone)]
pub struct AccuracyFiles {
    pub csv: String,
    pub json: Vec<u8>,
}

/// Everything an archive is made from.
pub struct ExportInput<'a> {
    /// The archive's title (e.g. `reconstruction 12`).
    pub title: String,
    /// The result; `reconstruction.json` is its JSON form, written straight into the archive.
    pub rec: &'a Reconstruction,
    /// The wing templates the reconstruction was made with; `Err(reason)` when they cannot be
    /// had (a template changed since): then no meshes, control points or figures.
    pub wings: Result<&'a [WingInput], String>,
    /// The glTF animation's rate and the series' time axis (Hz).
    pub frame_rate_hz: f64,
    /// Input versions for the README, as (what, which) lines.
    pub provenance: Vec<(String, String)>,
    /// Why the reconstruction is stale (empty: current).
    pub stale_reasons: Vec<String>,
    /// The accuracy files ([`Accuracy`]).
    pub accuracy: Accuracy,
}

/// What an archive's accuracy files are: `Ok(None)` when the trial has no expert masks,
/// `Err(reason)` when they could not be scored.
pub type AccuracyOutcome = Result<Option<AccuracyFiles>, String>;

/// An archive's accuracy files: at hand, or being scored elsewhere while the rest of the
/// archive is written (they are its last files, so the two overlap), received when their
/// turn comes. A `Err` received means they could not be had for now (a failure worth a
/// retry, not a note in the README): [`ExportError::Input`].
pub enum Accuracy {
    Ready(AccuracyOutcome),
    Scoring(std::sync::mpsc::Receiver<Result<AccuracyOutcome, String>>),
}

impl Accuracy {
    /// The files, waiting for them if they are being scored.
    fn files(&self) -> Result<AccuracyOutcome, ExportError> {
        match self {
            Accuracy::Ready(a) => Ok(a.clone()),
            Accuracy::Scoring(rx) => match rx.recv() {
                Ok(a) => a.map_err(ExportError::Input),
                Err(_) => Err(ExportError::Input(
                    "scoring the expert masks stopped".into(),
                )),
            },
        }
    }
}

impl From<AccuracyOutcome> for Accuracy {
    fn from(a: AccuracyOutcome) -> Self {
        Accuracy::Ready(a)
    }
}

/// One file of an archive.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Entry {
    /// Path inside the archive.
    pub name: String,
    /// Uncompressed size.
    pub size_bytes: u64,
}

/// Why an archive was not made.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("cancelled")]
    Cancelled,
    #[error("writing the archive: {0}")]
    Zip(#[from] zip::result::ZipError),
    #[error("writing the archive: {0}")]
    Io(#[from] std::io::Error),
    #[error("{0}")]
    Content(String),
    /// An input made elsewhere could not be had (worth a retry).
    #[error("{0}")]
    Input(String),
}

/// Writes the archive of `input` with `options` into `sink` (module docs) and returns its
/// entries in archive order. `progress(fraction, message)` is called between files;
/// `ControlFlow::Break` stops with [`ExportError::Cancelled`].
///
/// # Errors
/// [`ExportError`].
pub fn write_zip<W: Write + Seek>(
    input: &ExportInput,
    options: &ExportOptions,
    sink: W,
    progress: &mut dyn FnMut(f64, &str) -> ControlFlow<()>,
) -> Result<(W, Vec<Entry>), ExportError> {
    let mut zip = Archive {
        w: zip::ZipWriter::new(sink),
        entries: Vec::new(),
    };
    let mut notes: Vec<String> = Vec::new();
    let mut step = |f: f64, m: &str| match progress(f, m) {
        ControlFlow::Continue(()) => Ok(()),
        ControlFlow::Break(()) => Err(ExportError::Cancelled),
    };
    step(0.0, "tables")?;
    let rec = input.rec;
    zip.add_streamed("reconstruction.json", |w| {
        pipeline::stored::write_json(rec, w)
    })?;
    zip.add("metrics.csv", rec.metrics_csv().as_bytes())?;
    zip.add("stroke.csv", rec.stroke_csv().as_bytes())?;
    zip.add("planes.csv", rec.planes_csv().as_bytes())?;
    zip.add("markers.csv", rec.markers_csv().as_bytes())?;

    match input.wings {
        Err(ref reason) => notes.push(format!(
            "No meshes, control points or figures: {reason}. The tables and \
             reconstruction.json are complete."
        )),
        Ok(wings) => {
            let kinds = &options.surfaces;
            let per_frame = options.formats.iter().any(|&f| f != MeshFormat::Glb);
            let glb_level = rec.options.level.min(GLB_LEVEL);
            for (k, &kind) in kinds.iter().enumerate() {
                let view_at = |level| {
                    let rate = input.frame_rate_hz;
                    pipeline::export_view_at(rec, wings, rate, kind.surfaces(), level)
                        .map_err(|e| ExportError::Content(e.to_string()))
                };
                // The control points and per-frame files come from a view at the run's level,
                // the glTF from one at GLB_LEVEL; one view serves both where they agree.
                let light = view_at(glb_level)?;
                let full = if per_frame && glb_level != rec.options.level {
                    Some(view_at(rec.options.level)?)
                } else {
                    None
                };
                let view = full.as_ref().unwrap_or(&light);
                let share = 0.8 / kinds.len().max(1) as f64;
                for (i, track) in view.wings.iter().enumerate() {
                    let done = 0.05 + share * (k as f64 + i as f64 / view.wings.len() as f64);
                    step(
                        done,
                        &format!("{} surfaces of {}", kind.as_str(), track.name),
                    )?;
                    let one = view
                        .only_wing(&track.name)
                        .ok_or_else(|| ExportError::Content("a wing vanished".into()))?;
                    wing_files(&mut zip, &one, kind, &options.formats, &mut notes)?;
                }
                drop(full);
                if options.formats.contains(&MeshFormat::Glb) {
                    match rexport::glb(&light, &GlbOptions::default()) {
                        Ok(bytes) => zip.add(&format!("wings-{}.glb", kind.as_str()), &bytes)?,
                        Err(e) => notes.push(format!(
                            "No wings-{}.glb: {e} (no frame has this surface).",
                            kind.as_str()
                        )),
                    }
                }
            }
            if options.figures {
                step(0.85, "figures")?;
                figure_files(&mut zip, rec, wings, &mut notes)?;
            }
        }
    }
    step(0.95, "accuracy")?;
    match &input.accuracy.files()? {
        Ok(Some(a)) => {
            zip.add("accuracy/accuracy.csv", a.csv.as_bytes())?;
            zip.add("accuracy/accuracy.json", &a.json)?;
        }
        Ok(None) => notes.push("No accuracy files: the trial has no expert masks.".into()),
        Err(reason) => notes.push(format!("No accuracy files: {reason}.")),
    }
    let readme = readme(input, options, &notes, &zip.entries);
    zip.add("README.txt", readme.as_bytes())?;
    step(1.0, "done")?;
    let Archive { w, entries } = zip;
    Ok((w.finish()?, entries))
}

struct Archive<W: Write + Seek> {
    w: zip::ZipWriter<W>,
    entries: Vec<Entry>,
}

/// The subdivision level of the archive's animated glTF (at most the run's): a viewing copy,
/// a quarter of level 3's vertices, each a point of the same limit surface with its limit
/// normal. Level 3 made the 24-frame demo's three glTF files 78 MB (45 MB deflated), most of
/// the archive. The per-frame OBJ, PLY and VTK files keep the run's level (the surface the
/// metrics were measured on).
pub const GLB_LEVEL: usize = 2;

/// The options of every zip entry Nodus writes: deflated, a fixed timestamp (so that an
/// archive is a deterministic function of its contents), mode 0644, ZIP64 only when needed.
pub(crate) fn entry_options(len: usize) -> SimpleFileOptions {
    SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .last_modified_time(zip::DateTime::default())
        .unix_permissions(0o644)
        .large_file(len as u64 >= u32::MAX as u64)
}

/// A small archive of `files` (name, bytes) in memory, entries as [`entry_options`].
pub(crate) fn zip_of(files: &[(String, Vec<u8>)]) -> zip::result::ZipResult<Vec<u8>> {
    let mut w = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    for (name, bytes) in files {
        w.start_file(name.as_str(), entry_options(bytes.len()))?;
        w.write_all(bytes)?;
    }
    Ok(w.finish()?.into_inner())
}

impl<W: Write + Seek> Archive<W> {
    fn add(&mut self, name: &str, bytes: &[u8]) -> Result<(), ExportError> {
        self.w.start_file(name, entry_options(bytes.len()))?;
        self.w.write_all(bytes)?;
        self.entries.push(Entry {
            name: name.to_owned(),
            size_bytes: bytes.len() as u64,
        });
        Ok(())
    }

    /// An entry whose bytes `write` produces straight into the archive (a result's JSON,
    /// hundreds of MB for a long trial, is never held whole). Its size is not known before,
    /// so the entry always carries ZIP64 sizes.
    fn add_streamed(
        &mut self,
        name: &str,
        write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
    ) -> Result<(), ExportError> {
        self.w.start_file(name, entry_options(u32::MAX as usize))?;
        let mut counted = Counted {
            inner: std::io::BufWriter::with_capacity(1 << 16, &mut self.w),
            bytes: 0,
        };
        write(&mut counted)?;
        counted.flush()?;
        let size_bytes = counted.bytes;
        drop(counted);
        self.entries.push(Entry {
            name: name.to_owned(),
            size_bytes,
        });
        Ok(())
    }
}

/// A writer that counts what passes through it.
struct Counted<W: Write> {
    inner: W,
    bytes: u64,
}

impl<W: Write> Write for Counted<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.bytes += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// One wing's control points and per-frame meshes of one surface kind.
fn wing_files<W: Write + Seek>(
    zip: &mut Archive<W>,
    one: &rexport::Reconstruction,
    kind: SurfaceKind,
    formats: &[MeshFormat],
    notes: &mut Vec<String>,
) -> Result<(), ExportError> {
    let track = &one.wings[0];
    let w = figures::file_part(&track.name);
    let s = kind.as_str();
    let content = |e: rexport::ExportError| ExportError::Content(e.to_string());
    let frames = one.fitted_frames();
    if frames.is_empty() {
        notes.push(format!("Wing {}: no frame has a {s} surface.", track.name));
        return Ok(());
    }
    let csv = rexport::control_points_csv(one).map_err(content)?;
    zip.add(&format!("wings/{w}/control-{s}.csv"), csv.as_bytes())?;
    for &format in formats {
        let ext = format.ext();
        let write: fn(&rexport::Reconstruction, usize) -> Result<String, rexport::ExportError> =
            match format {
                MeshFormat::Obj => rexport::obj_frame,
                MeshFormat::Ply => rexport::ply_frame,
                MeshFormat::Vtk => rexport::vtk_frame,
                MeshFormat::Glb => continue,
            };
        for &i in &frames {
            let text = write(one, i).map_err(content)?;
            let name = rexport::frame_file_name(&w, one.first_frame + i, ext);
            zip.add(&format!("wings/{w}/{s}/{name}"), text.as_bytes())?;
        }
        if format != MeshFormat::Obj {
            let series = rexport::series_json(one, &w, ext, &frames).map_err(content)?;
            zip.add(
                &format!("wings/{w}/{s}/{w}.{ext}.series"),
                series.as_bytes(),
            )?;
        }
    }
    Ok(())
}

/// Figs 6–9 (SVG) of every wing with a stroke analysis.
fn figure_files<W: Write + Seek>(
    zip: &mut Archive<W>,
    rec: &Reconstruction,
    wings: &[WingInput],
    notes: &mut Vec<String>,
) -> Result<(), ExportError> {
    let made = figures::from_reconstruction(rec, wings)
        .map_err(|e| ExportError::Content(format!("figures: {e}")))?;
    for (wing, reason) in &made.skipped {
        notes.push(format!("Wing {wing}: no figures ({reason})."));
    }
    let draw = |e: figures::FigureError| ExportError::Content(format!("figures: {e}"));
    for f in &made.wings {
        let w = figures::file_part(&f.wing);
        let svgs = [
            ("fig6", figures::fig6::svg(&f.camber_lines).map_err(draw)?),
            ("fig7", figures::fig7::svg(&f.camber_ratio).map_err(draw)?),
            ("fig8", figures::fig8::svg(&f.twist).map_err(draw)?),
            ("fig9", figures::fig9::svg(&f.distance).map_err(draw)?),
        ];
        for (name, svg) in svgs {
            zip.add(&format!("wings/{w}/{name}.svg"), svg.as_bytes())?;
        }
    }
    Ok(())
}

/// Everything an aggregate's archive is made from.
pub struct AggregateExportInput<'a> {
    /// The archive's title (e.g. `aggregate 3`).
    pub title: String,
    /// The aggregate; `aggregate.json` is its JSON form, written straight into the archive.
    pub agg: &'a nodus_recon::aggregate::Aggregate,
    /// The reconstruction whose stroke timing Figs 7–8 use (the first member), if it can be
    /// had.
    pub timing: Option<&'a Reconstruction>,
    /// The pooled reconstructions etc., for the README, as (what, which) lines.
    pub provenance: Vec<(String, String)>,
    /// Why the aggregate is stale (empty: current).
    pub stale_reasons: Vec<String>,
}

/// Writes an aggregate's archive (module docs) into `sink`; Figs 7–8 only with `figures`.
///
/// # Errors
/// [`ExportError`].
pub fn write_aggregate_zip<W: Write + Seek>(
    input: &AggregateExportInput,
    figures_too: bool,
    sink: W,
    progress: &mut dyn FnMut(f64, &str) -> ControlFlow<()>,
) -> Result<(W, Vec<Entry>), ExportError> {
    let mut zip = Archive {
        w: zip::ZipWriter::new(sink),
        entries: Vec::new(),
    };
    let mut step = |f: f64, m: &str| match progress(f, m) {
        ControlFlow::Continue(()) => Ok(()),
        ControlFlow::Break(()) => Err(ExportError::Cancelled),
    };
    let mut notes = Vec::new();
    step(0.0, "tables")?;
    let agg = input.agg;
    zip.add_streamed("aggregate.json", |w| {
        serde_json::to_writer(w, agg).map_err(std::io::Error::other)
    })?;
    zip.add("metrics.csv", agg.metrics_csv().as_bytes())?;
    zip.add("markers.csv", agg.markers_csv().as_bytes())?;
    if figures_too {
        let mut wings: Vec<&str> = agg.metrics.iter().map(|m| m.wing.as_str()).collect();
        wings.sort_unstable();
        wings.dedup();
        match input.timing {
            None => {
                notes.push("No figures: the member reconstruction that times them is gone.".into())
            }
            Some(timing) => {
                let draw = |e: figures::FigureError| ExportError::Content(format!("figures: {e}"));
                for (i, wing) in wings.iter().enumerate() {
                    step(
                        0.1 + 0.8 * i as f64 / wings.len() as f64,
                        &format!("figures of {wing}"),
                    )?;
                    let (camber, twist) = match figures::adapt::aggregate_series(agg, timing, wing)
                    {
                        Ok(x) => x,
                        Err(e) => {
                            notes.push(format!("Wing {wing}: no figures ({e})."));
                            continue;
                        }
                    };
                    let w = figures::file_part(wing);
                    zip.add(
                        &format!("wings/{w}/fig7.svg"),
                        figures::fig7::svg(&camber).map_err(draw)?.as_bytes(),
                    )?;
                    zip.add(
                        &format!("wings/{w}/fig8.svg"),
                        figures::fig8::svg(&twist).map_err(draw)?.as_bytes(),
                    )?;
                }
            }
        }
    }
    let readme = aggregate_readme(input, figures_too, &notes, &zip.entries);
    zip.add("README.txt", readme.as_bytes())?;
    step(1.0, "done")?;
    let Archive { w, entries } = zip;
    Ok((w.finish()?, entries))
}

fn aggregate_readme(
    input: &AggregateExportInput,
    figures_too: bool,
    notes: &[String],
    entries: &[Entry],
) -> String {
    use std::fmt::Write as _;
    let mut o = String::new();
    let title = format!("Nodus export of {}", input.title);
    let _ = writeln!(o, "{title}\n{}\n", "=".repeat(title.chars().count()));
    let _ = writeln!(
        o,
        "Made by Nodus {} from an aggregate of schema {}: {} operators' reconstructions of one \
         trial pooled per wing, frame, direction, cut and metric.\n",
        env!("CARGO_PKG_VERSION"),
        input.agg.schema,
        input.agg.operators.len()
    );
    status(&mut o, &input.stale_reasons, "Pool again");
    let _ = writeln!(o, "Inputs");
    for (what, which) in &input.provenance {
        let _ = writeln!(o, "  {what}: {which}");
    }
    let _ = writeln!(o, "  operators: {}", input.agg.operators.join(", "));
    let _ = writeln!(
        o,
        "  export options: figures {}\n",
        if figures_too { "yes" } else { "no" }
    );
    o.push_str(AGGREGATE_FILES_TEXT);
    if !notes.is_empty() {
        let _ = writeln!(o, "\nNot included");
        for n in notes {
            let _ = writeln!(o, "  - {n}");
        }
    }
    let _ = writeln!(o, "\nFile list (bytes, uncompressed)");
    for e in entries {
        let _ = writeln!(o, "  {:>12}  {}", e.size_bytes, e.name);
    }
    let _ = writeln!(o, "  {:>12}  README.txt", "(this file)");
    o
}

/// The status paragraph: current, or stale with the reasons and what to do.
fn status(o: &mut String, reasons: &[String], again: &str) {
    use std::fmt::Write as _;
    if reasons.is_empty() {
        let _ = writeln!(
            o,
            "Status: current (every input was at the version used when this was exported).\n"
        );
    } else {
        let _ = writeln!(
            o,
            "Status: STALE. The inputs changed after this was made, so these files describe \
             the inputs listed below, not the current ones:"
        );
        for r in reasons {
            let _ = writeln!(o, "  - {r}");
        }
        let _ = writeln!(o, "{again} for results of the current inputs.\n");
    }
}

const AGGREGATE_FILES_TEXT: &str = "\
Units and conventions
  As in a reconstruction's export: mm, degrees, trial frame numbers (1-based).

Files
  aggregate.json       The whole aggregate: per-cut statistics, marker and click spread,
                       operator outlier scores.
  metrics.csv          Per wing, frame, direction, cut and metric: n operators, mean, s.d.,
                       min, max and the 95 % confidence interval of the mean.
  markers.csv          Per point and frame, the spread of the operators' 3D positions (mm).
  wings/<wing>/fig7.svg, fig8.svg
                       Camber ratio and twist through the stroke, mean with ± s.d. error bars,
                       on the stroke timing of the first member reconstruction.
";

/// The README (module docs).
fn readme(
    input: &ExportInput,
    options: &ExportOptions,
    notes: &[String],
    entries: &[Entry],
) -> String {
    use std::fmt::Write as _;
    let rec = input.rec;
    let mut o = String::new();
    let title = format!("Nodus export of {}", input.title);
    let _ = writeln!(o, "{title}\n{}\n", "=".repeat(title.chars().count()));
    let _ = writeln!(
        o,
        "Made by Nodus {} from a reconstruction of schema {}.\n",
        env!("CARGO_PKG_VERSION"),
        rec.schema
    );
    status(&mut o, &input.stale_reasons, "Reconstruct again");
    let _ = writeln!(o, "Inputs");
    for (what, which) in &input.provenance {
        let _ = writeln!(o, "  {what}: {which}");
    }
    let _ = writeln!(
        o,
        "  frames: {} (trial frames {}–{}), {} points, interpolated fraction {:.4}",
        rec.frames,
        rec.first_frame,
        rec.first_frame + rec.frames.saturating_sub(1),
        rec.points.len(),
        rec.interpolated_fraction
    );
    let noise = rec
        .fitted
        .noise
        .map_or("no observed sample".to_owned(), |n| {
            format!(
                "{:.3} px of click noise, {:.4} mm per coordinate over {} samples",
                n.click_px, n.marker_mm, n.samples
            )
        });
    let rule = |r| match r {
        nodus_recon::fit::noise::NoiseRule::NoiseScaled => "noise-scaled",
        nodus_recon::fit::noise::NoiseRule::Fixed => "fixed",
    };
    let fit = rec.fit_options();
    let _ = writeln!(
        o,
        "  fit: Huber k = {:.3} mm ({}); marker noise {noise}",
        fit.huber_k_mm,
        rule(rec.options.fit.huber_rule),
    );
    for w in &rec.wings {
        let _ = writeln!(o, "    {}", rec.lambda_line(w));
    }
    if rec.wings.iter().any(|w| w.smoothing.is_some()) {
        let _ = writeln!(
            o,
            "    (the criterion's curve over λ, with the leave-one-marker-out RMS at every λ, is in\n     reconstruction.json, wings[].smoothing.curve)"
        );
    }
    let kinds: Vec<&str> = options.surfaces.iter().map(|s| s.as_str()).collect();
    let formats: Vec<&str> = options.formats.iter().map(|f| f.ext()).collect();
    let _ = writeln!(
        o,
        "  export options: surfaces [{}], mesh formats [{}], figures {}\n",
        kinds.join(", "),
        formats.join(", "),
        if options.figures { "yes" } else { "no" }
    );
    o.push_str(FILES_TEXT);
    let _ = writeln!(
        o,
        "  Frame rate of the .series times and the glTF animation: {} Hz.\n",
        input.frame_rate_hz
    );
    if !notes.is_empty() {
        let _ = writeln!(o, "Not included");
        for n in notes {
            let _ = writeln!(o, "  - {n}");
        }
        o.push('\n');
    }
    let _ = writeln!(o, "File list (bytes, uncompressed)");
    for e in entries {
        let _ = writeln!(o, "  {:>12}  {}", e.size_bytes, e.name);
    }
    let _ = writeln!(o, "  {:>12}  README.txt", "(this file)");
    o
}

/// What each file is, for the README.
const FILES_TEXT: &str = "\
Units and conventions
  Lengths in millimetres in the calibration's world frame (glTF: metres, +Y up); angles in
  degrees; image coordinates in pixels; frame numbers are the trial's, 1-based (row 1 of a
  DLTdv points file is frame 1). Empty CSV cells are missing values.

Files
  reconstruction.json  The whole result (triangulated markers with provenance and residuals,
                       per wing and frame the fit, rigid baselines as poses, plane and metrics,
                       stroke); the camber lines are in the figures, not here.
  metrics.csv          Twist and camber per wing, frame, direction and cut (docs/method.md):
                       twist_deg, camber_ratio, camber_position (fraction of the cut),
                       length_mm, camber_mm; then each cut's posterior s.d.
                       (twist_sd_deg, camber_ratio_sd, camber_position_sd) and whether the
                       markers see it (identifiable, twist_identifiable,
                       camber_identifiable: the posterior-to-prior s.d. ratio <= 0.5).
  stroke.csv           Per wing and analysed frame: wing-beat, t/T, half-stroke, flapping
                       angle flap_deg.
  planes.csv           The least-squares plane of each wing and measured frame: centroid
                       (mm), dorsal normal, in-plane axes, eigenvalues (mm^2), flatness,
                       area (mm^2).
  markers.csv          Every point and frame: triangulated x, y, z (mm), provenance
                       (observed = triangulated from clicks, interpolated = gap-filled by the
                       spline, missing), DLTdv residual (px, observed only), cameras that
                       clicked it, and with 3 or more cameras the 0-based camera whose removal
                       lowers the residual most.
  wings/<wing>/control-<surfaces>.csv
                       Control points (mm) per frame with that surface: wing, frame, vertex
                       (template order), x_mm, y_mm, z_mm.
  wings/<wing>/<surfaces>/<wing>_NNNNNN.obj|.ply|.vtk
                       The limit surface of trial frame NNNNNN tessellated at the run's level
                       (the surface the metrics were measured on): positions (mm), unit limit
                       normals, quads. Frames without that surface have no file.
  wings/<wing>/<surfaces>/<wing>.vtk.series, <wing>.ply.series
                       ParaView file-series indices (JSON: file name and time in s per frame):
                       open one in ParaView to play the wing through time. In Blender, import
                       the glTF below, or the numbered OBJ files as a sequence.
  wings/<wing>/fig6.svg ... fig9.svg
                       The paper's figures: camber lines per cut (Fig 6), camber ratio
                       (Fig 7) and twist (Fig 8) through the stroke, distance to the plane
                       (Fig 9).
  wings-<surfaces>.glb Every wing over the whole trial as binary glTF 2.0: one mesh per wing,
                       one morph target per frame, an animation at the trial's frame rate;
                       tessellated at subdivision level 2 (at most the run's), a viewing copy.
  accuracy/accuracy.csv, accuracy/accuracy.json
                       The surfaces against the trial's expert masks: per view TP, FP, FN (px)
                       and a_t = TP/(TP+FP+FN); the JSON adds Table 2 per wing and method.
  <surfaces> is deformable (the per-frame fit), paper or best-fit (the rigid baselines).
";

#[cfg(test)]
mod tests {
    use super::*;

    /// A reconstruction of 3 frames and one point, no wings (built from its JSON form).
    fn tiny() -> Reconstruction {
        let json = serde_json::json!({
            "schema": "nodus-reconstruction/1", "options": {}, "first_frame": 1, "frames": 3,
            "interpolated_fraction": 0.0, "wings": [],
            "points": [{"name": "pt1", "samples": (0..3).map(|i| serde_json::json!({
                "xyz_mm": [i as f64, 0.0, 1.0], "provenance": "observed", "residual_px": 0.5,
                "cameras": 2, "outlier_camera": null})).collect::<Vec<_>>()}],
        });
        serde_json::from_value(json).unwrap()
    }

    fn input(rec: &Reconstruction, stale: Vec<String>) -> ExportInput<'_> {
        ExportInput {
            title: "test".into(),
            rec,
            wings: Err("wing template 7 changed".into()),
            frame_rate_hz: 500.0,
            provenance: vec![("digitization".into(), "3 version 2".into())],
            stale_reasons: stale,
            accuracy: Ok(None).into(),
        }
    }

    fn build(input: &ExportInput) -> (Vec<u8>, Vec<Entry>) {
        let (c, e) = write_zip(
            input,
            &ExportOptions::default(),
            std::io::Cursor::new(Vec::new()),
            &mut |_, _| ControlFlow::Continue(()),
        )
        .unwrap();
        (c.into_inner(), e)
    }

    /// Equal inputs give equal bytes (fixed times and order); the entries are the zip's
    /// files; without templates the README says why meshes are missing; a stale
    /// reconstruction's README gives the reasons.
    #[test]
    fn archives_are_deterministic_and_say_what_is_missing_and_stale() {
        let rec = tiny();
        let (a, entries) = build(&input(&rec, Vec::new()));
        let (b, _) = build(&input(&rec, Vec::new()));
        assert_eq!(a, b, "byte-identical archives");
        let mut zip = zip::ZipArchive::new(std::io::Cursor::new(a)).unwrap();
        let names: Vec<String> = zip.file_names().map(|n| n.unwrap().to_string()).collect();
        let listed: Vec<&str> = entries.iter().map(|e| e.name.as_str()).collect();
        let mut sorted = names.clone();
        sorted.sort();
        let mut listed_sorted = listed.clone();
        listed_sorted.sort();
        assert_eq!(sorted, listed_sorted);
        for want in [
            "README.txt",
            "reconstruction.json",
            "markers.csv",
            "metrics.csv",
        ] {
            assert!(names.iter().any(|n| n == want), "{want} in {names:?}");
        }
        let mut read = |name: &str| {
            let mut s = String::new();
            std::io::Read::read_to_string(&mut zip.by_name(name).unwrap(), &mut s).unwrap();
            s
        };
        let json = read("reconstruction.json");
        assert_eq!(
            json.as_bytes(),
            serde_json::to_vec(&rec).unwrap().as_slice()
        );
        assert_eq!(
            entries
                .iter()
                .find(|e| e.name == "reconstruction.json")
                .map(|e| e.size_bytes),
            Some(json.len() as u64),
            "a streamed entry's listed size is its size"
        );
        assert_eq!(
            read("markers.csv").lines().count(),
            1 + 3,
            "header + 1 point × 3 frames"
        );
        let readme = read("README.txt");
        assert!(readme.contains("Status: current"), "{readme}");
        assert!(readme.contains("wing template 7 changed"), "{readme}");
        assert!(readme.contains("digitization: 3 version 2"), "{readme}");
        assert!(readme.contains(env!("CARGO_PKG_VERSION")));

        let stale = vec!["digitization 3 is at version 4, was 2".to_string()];
        let (c, _) = build(&input(&rec, stale));
        let mut zip = zip::ZipArchive::new(std::io::Cursor::new(c)).unwrap();
        let mut readme = String::new();
        std::io::Read::read_to_string(&mut zip.by_name("README.txt").unwrap(), &mut readme)
            .unwrap();
        assert!(readme.contains("Status: STALE"), "{readme}");
        assert!(readme.contains("  - digitization 3 is at version 4, was 2"));
    }

    /// Progress rises to 1, and a Break stops the archive with `Cancelled`.
    #[test]
    fn progress_reports_and_cancels() {
        let rec = tiny();
        let inp = input(&rec, Vec::new());
        let mut seen = Vec::new();
        let r = write_zip(
            &inp,
            &ExportOptions::default(),
            std::io::Cursor::new(Vec::new()),
            &mut |f, _| {
                seen.push(f);
                ControlFlow::Continue(())
            },
        );
        assert!(r.is_ok());
        assert!(seen.windows(2).all(|w| w[0] <= w[1]), "{seen:?}");
        assert_eq!(seen.last(), Some(&1.0));
        let r = write_zip(
            &inp,
            &ExportOptions::default(),
            std::io::Cursor::new(Vec::new()),
            &mut |f, _| {
                if f > 0.5 {
                    ControlFlow::Break(())
                } else {
                    ControlFlow::Continue(())
                }
            },
        );
        assert!(matches!(r, Err(ExportError::Cancelled)));
    }

    #[test]
    fn options_are_canonical() {
        let o = ExportOptions {
            surfaces: vec![
                SurfaceKind::BestFit,
                SurfaceKind::Deformable,
                SurfaceKind::BestFit,
            ],
            formats: vec![MeshFormat::Glb, MeshFormat::Obj],
            figures: false,
        }
        .canonical();
        assert_eq!(o.surfaces, [SurfaceKind::Deformable, SurfaceKind::BestFit]);
        assert_eq!(o.formats, [MeshFormat::Obj, MeshFormat::Glb]);
        assert_eq!(
            serde_json::to_value(&o).unwrap(),
            serde_json::json!({"surfaces": ["deformable", "best-fit"], "formats": ["obj", "glb"], "figures": false})
        );
    }
}
