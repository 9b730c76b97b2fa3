//! Shared chart code: text styles, the time-series panel of Figs 7–8 (lines per cut, dashed
//! stroke reversals, half-stroke labels, error bars or posterior bands, hollow rings where the
//! markers do not see a value) and the station legend.

use std::fmt::Display;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::FigureError;
use super::input::{SeriesPoint, StrokeSeries, TimeAxis, TimeSeries};
use super::style::{
    BLACK, FONT_FAMILY, GREY, LABEL_PT, LEGEND_PT, LIGHT_GREY, LINE_PX, PANEL_TITLE_PT, TICK_PT,
    station_colour, station_label,
};

/// A drawing area of the SVG backend.
pub(crate) type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

/// Text in the figures' font, `pt` points, black.
pub(crate) fn text(pt: f64) -> TextStyle<'static> {
    (FONT_FAMILY, pt).into_font().color(&BLACK)
}

/// Text anchored at `h`/`v` of the position it is drawn at.
pub(crate) fn anchored(pt: f64, h: HPos, v: VPos) -> TextStyle<'static> {
    text(pt).pos(Pos::new(h, v))
}

/// plotters' drawing errors (they carry the backend's I/O error type) as a [`FigureError`].
pub(crate) fn draw_err<E: Display>(e: E) -> FigureError {
    FigureError::Draw(e.to_string())
}

/// The padded value range of a set of values (each with its ± s.d.); `fallback` when empty.
pub(crate) fn padded_range(
    values: impl IntoIterator<Item = (f64, f64)>,
    include_zero: bool,
    fallback: (f64, f64),
) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (v, sd) in values {
        lo = lo.min(v - sd);
        hi = hi.max(v + sd);
    }
    if !lo.is_finite() || !hi.is_finite() {
        return fallback;
    }
    if include_zero {
        lo = lo.min(0.0);
        hi = hi.max(0.0);
    }
    let span = hi - lo;
    // A constant series still gets a visible axis: ± a tenth of its magnitude, or of the
    // fallback's half-width.
    let pad = if span > 0.0 {
        0.08 * span
    } else {
        0.1 * lo.abs().max(0.5 * (fallback.1 - fallback.0))
    };
    (lo - pad, hi + pad)
}

/// A tick value to `decimals` places, without a "−0.0" for values that round to zero, and
/// with a true minus sign.
pub(crate) fn tick_label(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        s.trim_start_matches('-').to_owned()
    } else {
        s.replace('-', "−")
    }
}

/// The x-axis title of a time axis.
pub(crate) fn time_desc(axis: TimeAxis) -> &'static str {
    match axis {
        TimeAxis::StrokeFraction => {
            "t/Γ (fraction of the wing-beat from the start of the downstroke)"
        }
        TimeAxis::Frame => "frame (no complete wing-beat: t/Γ undefined)",
    }
}

/// Labels what a panel of a time series shows.
pub(crate) struct SeriesPanel<'s> {
    pub title: String,
    pub y_desc: String,
    pub series: &'s [TimeSeries],
    /// Whether the y range always contains 0 (twist: yes).
    pub include_zero: bool,
    /// Decimals of the y tick labels.
    pub y_decimals: usize,
}

/// Draws one panel of Fig 7 or 8 into `area`: a line per cut station, error bars (± s.d.)
/// where the points carry them, the reversals dashed, the half-strokes named, 0 marked.
pub(crate) fn draw_series_panel(
    area: &Area,
    input: &StrokeSeries,
    panel: &SeriesPanel,
) -> Result<(), FigureError> {
    let (x0, x1) = input.range;
    let (y0, y1) = padded_range(
        panel.series.iter().flat_map(|s| {
            s.points
                .iter()
                .map(|p| (p.value, p.sd.filter(|_| !input.band).unwrap_or(0.0)))
        }),
        panel.include_zero,
        (-1.0, 1.0),
    );
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, text(PANEL_TITLE_PT))
        .margin(12)
        .margin_right(24)
        .x_label_area_size(70)
        .y_label_area_size(110)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(draw_err)?;
    let y_fmt = |v: &f64| tick_label(*v, panel.y_decimals);
    let x_fmt = |v: &f64| match input.axis {
        TimeAxis::StrokeFraction => format!("{v:.1}"),
        TimeAxis::Frame => format!("{v:.0}"),
    };
    chart
        .configure_mesh()
        .x_desc(time_desc(input.axis))
        .y_desc(&panel.y_desc)
        .axis_desc_style(text(LABEL_PT))
        .label_style(text(TICK_PT))
        .x_labels(11)
        .y_labels(8)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .bold_line_style(LIGHT_GREY.stroke_width(1))
        .light_line_style(TRANSPARENT)
        .axis_style(BLACK.stroke_width(2))
        .draw()
        .map_err(draw_err)?;

    // Zero, thin and grey, behind the data.
    if y0 < 0.0 && y1 > 0.0 {
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(x0, 0.0), (x1, 0.0)],
                GREY.stroke_width(1),
            )))
            .map_err(draw_err)?;
    }
    // Stroke reversals, dashed, with the half-strokes named on either side.
    for &r in &input.reversals {
        chart
            .draw_series(DashedLineSeries::new(
                vec![(r, y0), (r, y1)],
                14,
                9,
                BLACK.stroke_width(2),
            ))
            .map_err(draw_err)?;
    }
    if input.axis == TimeAxis::StrokeFraction
        && let Some(&r) = input.reversals.first()
    {
        let y = y1 - 0.03 * (y1 - y0);
        let style = anchored(TICK_PT, HPos::Center, VPos::Top).color(&GREY);
        chart
            .draw_series([
                Text::new("downstroke", (0.5 * (x0 + r), y), style.clone()),
                Text::new("upstroke", (0.5 * (r + x1), y), style),
            ])
            .map_err(draw_err)?;
    }
    for s in panel.series {
        let colour = station_colour(s.station);
        // Missing frames break the line: draw each run of consecutive frames separately, so
        // a gap is visible rather than bridged. A "run" ends where the time step exceeds
        // 1.5 × the series' smallest step.
        let step = s
            .points
            .windows(2)
            .map(|w| w[1].t - w[0].t)
            .fold(f64::INFINITY, f64::min);
        let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
        for (i, p) in s.points.iter().enumerate() {
            if i == 0 || p.t - s.points[i - 1].t > 1.5 * step {
                runs.push(Vec::new());
            }
            runs.last_mut().expect("pushed").push((p.t, p.value));
        }
        if input.band {
            draw_bands(&mut chart, s, step, colour, (y0, y1))?;
        }
        for run in runs {
            if run.len() == 1 {
                chart
                    .draw_series(std::iter::once(Circle::new(run[0], 4, colour.filled())))
                    .map_err(draw_err)?;
            } else {
                chart
                    .draw_series(LineSeries::new(run, colour.stroke_width(LINE_PX)))
                    .map_err(draw_err)?;
            }
        }
        // Error bars shorter than a pixel are left out: their stroke would be a point, which
        // the rasterizer cannot draw, and the line itself already shows that little spread.
        let visible = |p: &SeriesPoint, sd: f64| {
            chart.backend_coord(&(p.t, p.value - sd)).1
                != chart.backend_coord(&(p.t, p.value + sd)).1
        };
        let bars: Vec<_> = s
            .points
            .iter()
            .filter(|_| !input.band)
            .filter_map(|p| {
                let sd = p.sd?;
                visible(p, sd).then_some((p, sd))
            })
            .collect();
        chart
            .draw_series(bars.into_iter().map(|(p, sd)| {
                ErrorBar::new_vertical(
                    p.t,
                    p.value - sd,
                    p.value,
                    p.value + sd,
                    colour.filled().stroke_width(2),
                    10,
                )
            }))
            .map_err(draw_err)?;
        // Values the markers do not see: a hollow ring on a white disc, never a confident
        // point on the line.
        let hollow: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter(|p| !p.identifiable)
            .map(|p| (p.t, p.value))
            .collect();
        chart
            .draw_series(
                hollow
                    .iter()
                    .map(|&p| Circle::new(p, 6, super::style::WHITE.filled())),
            )
            .map_err(draw_err)?;
        chart
            .draw_series(
                hollow
                    .iter()
                    .map(|&p| Circle::new(p, 6, colour.stroke_width(2))),
            )
            .map_err(draw_err)?;
    }
    if panel.series.iter().all(|s| s.points.is_empty()) {
        chart
            .draw_series(std::iter::once(Text::new(
                "no measured cuts",
                (0.5 * (x0 + x1), 0.5 * (y0 + y1)),
                anchored(LABEL_PT, HPos::Center, VPos::Center).color(&GREY),
            )))
            .map_err(draw_err)?;
    }
    Ok(())
}

/// The ± 1 s.d. band of one series: a translucent polygon per run of consecutive points with
/// an s.d. (a run ends where the time step exceeds 1.5 × `step`, as the line's runs do),
/// clipped to the panel's value range `y0`–`y1` (a posterior s.d. can be far wider than the
/// values where the markers see nothing; the axis follows the values, not the bands).
fn draw_bands<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    s: &TimeSeries,
    step: f64,
    colour: RGBColor,
    (y0, y1): (f64, f64),
) -> Result<(), FigureError> {
    let mut runs: Vec<Vec<(f64, f64, f64)>> = Vec::new();
    let mut last: Option<f64> = None;
    for p in &s.points {
        let Some(sd) = p.sd else {
            last = None;
            continue;
        };
        if last.is_none_or(|t| p.t - t > 1.5 * step) {
            runs.push(Vec::new());
        }
        runs.last_mut().expect("pushed").push((
            p.t,
            (p.value - sd).max(y0),
            (p.value + sd).min(y1),
        ));
        last = Some(p.t);
    }
    for run in runs.iter().filter(|r| r.len() >= 2) {
        let outline: Vec<(f64, f64)> = run
            .iter()
            .map(|&(t, _, hi)| (t, hi))
            .chain(run.iter().rev().map(|&(t, lo, _)| (t, lo)))
            .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(
                outline,
                colour.mix(BAND_ALPHA).filled(),
            )))
            .map_err(|e| FigureError::Draw(e.to_string()))?;
    }
    Ok(())
}

/// Opacity of a posterior band: light enough that crossing bands and the lines stay legible.
const BAND_ALPHA: f64 = 0.18;

/// One legend row.
pub(crate) enum LegendMark {
    /// A solid line in a station's colour.
    Station(f64),
    /// The dashed reversal line.
    Dashed,
    /// An error bar.
    ErrorBar,
    /// A posterior band.
    Band,
    /// A hollow ring: not identifiable.
    Hollow,
}

/// Draws a legend column into `area` from its top: a heading, then one row per entry.
pub(crate) fn draw_legend(
    area: &Area,
    heading: &str,
    entries: &[(LegendMark, String)],
) -> Result<(), FigureError> {
    let (x, mut y) = (16, 90);
    area.draw(&Text::new(
        heading.to_owned(),
        (x, y),
        anchored(LABEL_PT, HPos::Left, VPos::Center),
    ))
    .map_err(draw_err)?;
    y += 44;
    for (mark, label) in entries {
        match mark {
            LegendMark::Station(k) => area
                .draw(&PathElement::new(
                    vec![(x, y), (x + 44, y)],
                    station_colour(*k).stroke_width(LINE_PX + 1),
                ))
                .map_err(draw_err)?,
            LegendMark::Dashed => {
                for s in [0, 18, 36] {
                    area.draw(&PathElement::new(
                        vec![(x + s, y), (x + s + 10, y)],
                        BLACK.stroke_width(2),
                    ))
                    .map_err(draw_err)?;
                }
            }
            LegendMark::Band => area
                .draw(&Rectangle::new(
                    [(x, y - 12), (x + 44, y + 12)],
                    GREY.mix(2.0 * BAND_ALPHA).filled(),
                ))
                .map_err(draw_err)?,
            LegendMark::Hollow => area
                .draw(&Circle::new((x + 22, y), 6, GREY.stroke_width(2)))
                .map_err(draw_err)?,
            LegendMark::ErrorBar => {
                let c = GREY.stroke_width(2);
                for seg in [
                    vec![(x + 22, y - 12), (x + 22, y + 12)],
                    vec![(x + 17, y - 12), (x + 27, y - 12)],
                    vec![(x + 17, y + 12), (x + 27, y + 12)],
                ] {
                    area.draw(&PathElement::new(seg, c)).map_err(draw_err)?;
                }
            }
        }
        area.draw(&Text::new(
            label.clone(),
            (x + 58, y),
            anchored(LEGEND_PT, HPos::Left, VPos::Center),
        ))
        .map_err(draw_err)?;
        y += 36;
    }
    Ok(())
}

/// The legend entries of a station set: one per station, ascending.
pub(crate) fn station_entries(
    stations: impl IntoIterator<Item = f64>,
) -> Vec<(LegendMark, String)> {
    let mut ks: Vec<f64> = stations.into_iter().collect();
    ks.sort_by(f64::total_cmp);
    ks.dedup_by(|a, b| (*a - *b).abs() < 5e-4);
    ks.into_iter()
        .map(|k| (LegendMark::Station(k), station_label(k)))
        .collect()
}

/// What differs between Fig 7 and Fig 8.
pub(crate) struct StrokeFigure<'a> {
    pub title: &'a str,
    /// y-axis titles of panels A (chord-wise) and B (span-wise).
    pub y_desc: [&'a str; 2],
    pub include_zero: bool,
    pub y_decimals: usize,
}

/// A whole time-series figure: title, panel A (chord-wise cuts) over panel B (span-wise),
/// the legend on the right. Returns the SVG.
pub(crate) fn stroke_figure(
    input: &StrokeSeries,
    fig: &StrokeFigure,
) -> Result<String, FigureError> {
    super::style::register_font();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, super::style::SERIES_SIZE).into_drawing_area();
        root.fill(&super::style::WHITE).map_err(draw_err)?;
        let subtitle = match input.operators {
            Some(n) => format!("{}: mean ± s.d. across {n} operators", input.wing),
            None => input.wing.clone(),
        };
        let root = root
            .titled(
                &format!("{} — {subtitle}", fig.title),
                text(super::style::TITLE_PT),
            )
            .map_err(draw_err)?;
        let (plots, legend) = root.split_horizontally(1370);
        let (a, b) = plots.split_vertically(plots.dim_in_pixel().1 / 2);
        let panels = [
            (
                &a,
                "(A) chord-wise cuts χk (k: % from root to tip)",
                &input.chordwise,
                fig.y_desc[0],
            ),
            (
                &b,
                "(B) span-wise cuts (k: % from leading to trailing edge)",
                &input.spanwise,
                fig.y_desc[1],
            ),
        ];
        for (area, title, series, y_desc) in panels {
            draw_series_panel(
                area,
                input,
                &SeriesPanel {
                    title: title.to_owned(),
                    y_desc: y_desc.to_owned(),
                    series,
                    include_zero: fig.include_zero,
                    y_decimals: fig.y_decimals,
                },
            )?;
        }
        let mut entries = station_entries(
            input
                .chordwise
                .iter()
                .chain(&input.spanwise)
                .map(|s| s.station),
        );
        if !input.reversals.is_empty() {
            entries.push((LegendMark::Dashed, "stroke reversal".to_owned()));
        }
        if input.band {
            entries.push((LegendMark::Band, "± 1 posterior s.d.".to_owned()));
        } else if input.has_error_bars() {
            entries.push((LegendMark::ErrorBar, "± 1 s.d.".to_owned()));
        }
        if input.has_unidentifiable() {
            entries.push((LegendMark::Hollow, "not identifiable".to_owned()));
        }
        draw_legend(&legend, "cut k", &entries)?;
        root.present().map_err(draw_err)?;
    }
    Ok(svg)
}
