//! The paper's deformation figures (Koehler et al. 2012, Figs 6–9) as SVG and PNG.
//!
//! plotters draws each figure as SVG (text as SVG `<text>`); resvg rasterizes that same SVG
//! to PNG, so the two are one picture. Everything is deterministic: the same input gives the
//! same bytes (one vendored font, no clock, no randomness, ordered maps only).
//!
//! # Layout
//! - [`input`]: the figures' input structs and their constructors from `measure` types.
//! - [`adapt`]: from a pipeline `Reconstruction` to [`WingFigures`].
//! - `style`: canvas sizes, the font, station colours, the diverging colour map.
//! - `axes`: shared chart code (time-series panels, legends).
//! - [`fig6`]: camber lines per cut and instant.
//! - [`fig7`]: camber ratio against t/Γ.
//! - [`fig8`]: twist against t/Γ.
//! - [`fig9`]: the wing coloured by signed distance to Ω.
//! - `render`: SVG → PNG.
//!
//! # Feeding it
//! A pipeline reconstruction: [`from_reconstruction`]. Measure types directly:
//! [`WingFigures::from_measure`] from the stroke and the measured frames (metrics + the mesh
//! they were measured on). An aggregate across operators: build the two
//! [`StrokeSeries`] with [`StrokeSeries::from_samples`] (mean and s.d. per frame) and set
//! [`StrokeSeries::operators`]; Figs 7–8 then draw ± s.d. error bars.

pub mod adapt;
pub mod fig10e;
pub mod fig6;
pub mod fig7;
pub mod fig8;
pub mod fig9;
pub mod input;

mod axes;
mod render;
mod style;

#[cfg(test)]
mod tests;

use std::path::{Path, PathBuf};

use nodus_recon::measure::Stroke;

pub use adapt::{ReconstructionFigures, from_reconstruction};
pub use input::{
    CamberLine, CamberLines, CamberPanel, DistanceMap, DistancePanel, EIGHTHS, FrameInput, Metric,
    Sample, SeriesPoint, StrokeSeries, TimeAxis, TimeSeries, Window,
};

/// Why a figure could not be made.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// plotters failed while drawing (a bug or an unusable input range).
    #[error("drawing the figure failed: {0}")]
    Draw(String),
    /// resvg could not rasterize the SVG.
    #[error("rasterizing the figure failed: {0}")]
    Raster(String),
    /// The input cannot be turned into figures (e.g. surfaces that do not re-tessellate).
    #[error("figure input: {0}")]
    Input(String),
    #[error("writing {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// One rendered figure.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// `fig6` … `fig9`.
    pub name: &'static str,
    pub svg: String,
    pub png: Vec<u8>,
}

impl Figure {
    /// The figure of `svg`, rasterized.
    ///
    /// # Errors
    /// [`FigureError::Raster`].
    pub fn from_svg(name: &'static str, svg: String) -> Result<Self, FigureError> {
        let png = render::svg_to_png(&svg)?;
        Ok(Self { name, svg, png })
    }
}

/// Everything Figs 6–9 show of one wing.
#[derive(Debug, Clone, PartialEq)]
pub struct WingFigures {
    pub wing: String,
    pub camber_lines: CamberLines,
    pub camber_ratio: StrokeSeries,
    pub twist: StrokeSeries,
    pub distance: DistanceMap,
}

impl WingFigures {
    /// One reconstruction of one wing: its stroke timing, the frame number of sequence index
    /// 0, and the measured frames. Figs 6–8 cover the first complete wing-beat (or the whole
    /// sequence in frames without one, [`Window::from_stroke`]); Fig 6 shows the frames
    /// nearest t/Γ = 0, 1/8, … 7/8; Fig 9 the least and the most twisted frame.
    pub fn from_measure(
        wing: &str,
        stroke: &Stroke,
        first_frame: usize,
        frames: &[FrameInput],
    ) -> Self {
        let window = Window::from_stroke(stroke, first_frame);
        let pairs = || frames.iter().map(|f| (f.index, f.metrics));
        let with_spread = || frames.iter().map(|f| (f.index, f.metrics, f.spread));
        Self {
            wing: wing.to_owned(),
            camber_lines: CamberLines::from_metrics(wing, &window, pairs(), &EIGHTHS),
            camber_ratio: StrokeSeries::from_metrics(
                wing,
                Metric::CamberRatio,
                &window,
                with_spread(),
            ),
            twist: StrokeSeries::from_metrics(wing, Metric::Twist, &window, with_spread()),
            distance: DistanceMap::twist_extremes(wing, &window, frames),
        }
    }

    /// Renders Figs 6, 7, 8 and 9 in that order.
    ///
    /// # Errors
    /// [`FigureError::Draw`], [`FigureError::Raster`].
    pub fn render(&self) -> Result<Vec<Figure>, FigureError> {
        Ok(vec![
            Figure::from_svg("fig6", fig6::svg(&self.camber_lines)?)?,
            Figure::from_svg("fig7", fig7::svg(&self.camber_ratio)?)?,
            Figure::from_svg("fig8", fig8::svg(&self.twist)?)?,
            Figure::from_svg("fig9", fig9::svg(&self.distance)?)?,
        ])
    }
}

/// A wing name as a file-name part: ASCII letters, digits, `-`, `_` and `.` kept, anything
/// else `_`.
pub fn file_part(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() || s.chars().all(|c| c == '.') {
        "wing".to_owned()
    } else {
        s
    }
}

/// The figure files of every wing as (file name, bytes): `fig6-<wing>.svg`,
/// `fig6-<wing>.png`, … `fig9-<wing>.png`, in that order (for writers that place files
/// themselves, e.g. all or nothing).
///
/// # Errors
/// As [`WingFigures::render`].
pub fn figure_files(wings: &[WingFigures]) -> Result<Vec<(String, Vec<u8>)>, FigureError> {
    let mut files = Vec::new();
    for w in wings {
        let wing = file_part(&w.wing);
        for fig in w.render()? {
            files.push((format!("{}-{wing}.svg", fig.name), fig.svg.into_bytes()));
            files.push((format!("{}-{wing}.png", fig.name), fig.png));
        }
    }
    Ok(files)
}

/// Writes [`figure_files`] into `dir` (created if missing) and returns the paths written.
///
/// # Errors
/// [`FigureError::Io`] naming the file; drawing errors as [`WingFigures::render`].
pub fn write_figures(dir: &Path, wings: &[WingFigures]) -> Result<Vec<PathBuf>, FigureError> {
    let io = |path: &Path| {
        let path = path.to_owned();
        move |source| FigureError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let mut written = Vec::new();
    for (name, bytes) in figure_files(wings)? {
        let path = dir.join(name);
        std::fs::write(&path, bytes).map_err(io(&path))?;
        written.push(path);
    }
    Ok(written)
}
