//! Fig 9: the wing coloured by its signed distance to the least-squares plane Ω, seen along
//! Ω's normal from the dorsal side with X₀ at the origin (Koehler et al. 2012, Fig. 9), with
//! a colour bar in mm.
//!
//! # Colour
//! Diverging (ColorBrewer RdBu, `style` module), symmetric: the scale is [−L, L] with L the
//! largest |distance| over every panel ([`DistanceMap::limit_mm`]), so Ω itself is the middle
//! colour and both sides of it read alike. Each triangle is split into s² sub-triangles
//! (barycentric grid, s chosen so a panel has about [`TARGET_POLYGONS`] of them) and each
//! sub-triangle is filled with the colour of the distance interpolated linearly at its
//! centroid; between tessellation vertices the surface is flat, so this is the exact distance
//! at that point. SVG has no per-vertex colour interpolation, hence the split.
//!
//! # Seams
//! Neighbouring filled polygons are anti-aliased independently, which leaves faint
//! background-coloured hairlines along shared edges when rasterized. Each sub-triangle is
//! therefore also stroked in its own fill colour (0.8 px), added to plotters' `<polygon>`
//! elements after drawing (plotters fills polygons without a stroke).

use std::collections::BTreeMap;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use super::FigureError;
use super::axes::{Area, anchored, draw_err, text};
use super::input::{DistanceMap, DistancePanel};
use super::style::{
    DISTANCE_MAP_SIZE, GREY, LABEL_PT, LIGHT_GREY, PANEL_TITLE_PT, TICK_PT, TITLE_PT, WHITE,
    diverging, register_font,
};

/// About how many filled polygons a panel is drawn with (module docs).
pub const TARGET_POLYGONS: usize = 2500;
const X_LABEL_PX: u32 = 64;
const Y_LABEL_PX: u32 = 90;
const MARGIN_PX: u32 = 14;
/// The colour bar's box in the right-hand column (px).
const BAR: (i32, i32, i32, i32) = (40, 150, 84, 850);

/// The colour bar's range [−L, L] (mm): L = max |distance| (module docs).
pub fn colour_bar_range(input: &DistanceMap) -> (f64, f64) {
    let l = input.limit_mm();
    (-l, l)
}

/// The text of a colour bar end label.
pub fn bar_label(value: f64) -> String {
    if value > 0.0 {
        format!("+{value:.3}")
    } else if value < 0.0 {
        format!("−{:.3}", -value)
    } else {
        "0".to_owned()
    }
}

/// The SVG of Fig 9 for `input`.
///
/// # Errors
/// [`FigureError::Draw`] if plotting fails.
pub fn svg(input: &DistanceMap) -> Result<String, FigureError> {
    register_font();
    let (lo, hi) = colour_bar_range(input);
    let limit = hi;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, DISTANCE_MAP_SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        let root = root
            .titled(
                &format!(
                    "Distance to the least-squares plane Ω — {}, seen along Ω's normal (dorsal view)",
                    input.wing
                ),
                text(TITLE_PT),
            )
            .map_err(draw_err)?;
        let (plots, bar) = root.split_horizontally(1370);
        if input.panels.is_empty() {
            plots
                .draw(&Text::new(
                    "no measured frames",
                    (685, 300),
                    anchored(LABEL_PT, HPos::Center, VPos::Center).color(&GREY),
                ))
                .map_err(draw_err)?;
        } else {
            let cells = plots.split_evenly((input.panels.len(), 1));
            let (cw, ch) = cells[0].dim_in_pixel();
            let title_px = (PANEL_TITLE_PT * 1.3) as u32;
            let plot_w = cw.saturating_sub(Y_LABEL_PX + 2 * MARGIN_PX).max(10);
            let plot_h = ch
                .saturating_sub(X_LABEL_PX + 2 * MARGIN_PX + title_px)
                .max(10);
            let (xr, yr) = equal_aspect(&input.panels, plot_w, plot_h);
            for (panel, cell) in input.panels.iter().zip(&cells) {
                draw_panel(cell, panel, xr, yr, limit)?;
            }
        }
        draw_colour_bar(&bar, lo, hi)?;
        root.present().map_err(draw_err)?;
    }
    Ok(stroke_polygons(&svg))
}

/// Equal-aspect ranges covering every panel's wing for a plotting area of `w` × `h` px.
fn equal_aspect(panels: &[DistancePanel], w: u32, h: u32) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in panels.iter().flat_map(|p| &p.points) {
        x0 = x0.min(p[0]);
        x1 = x1.max(p[0]);
        y0 = y0.min(p[1]);
        y1 = y1.max(p[1]);
    }
    if !(x0.is_finite() && y0.is_finite()) {
        (x0, x1, y0, y1) = (-1.0, 1.0, -1.0, 1.0);
    }
    let (xs, ys) = ((x1 - x0).max(1e-3) * 1.06, (y1 - y0).max(1e-3) * 1.06);
    let scale = (w as f64 / xs).min(h as f64 / ys);
    let (xc, yc) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let (hw, hh) = (0.5 * w as f64 / scale, 0.5 * h as f64 / scale);
    ((xc - hw, xc + hw), (yc - hh, yc + hh))
}

/// The s of the module docs for `triangles` triangles.
fn subdivisions(triangles: usize) -> usize {
    (1..=8)
        .find(|s| triangles * s * s >= TARGET_POLYGONS)
        .unwrap_or(8)
}

fn draw_panel(
    cell: &Area,
    panel: &DistancePanel,
    xr: (f64, f64),
    yr: (f64, f64),
    limit: f64,
) -> Result<(), FigureError> {
    let cell = cell
        .titled(&panel.caption, text(PANEL_TITLE_PT))
        .map_err(draw_err)?;
    let mut chart = ChartBuilder::on(&cell)
        .margin(MARGIN_PX)
        .x_label_area_size(X_LABEL_PX)
        .y_label_area_size(Y_LABEL_PX)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        .map_err(draw_err)?;
    let fmt = |v: &f64| super::axes::tick_label(*v, 0);
    chart
        .configure_mesh()
        .x_desc("along Ω's axis e₁, root → tip (mm)")
        .y_desc("along e₂ = n × e₁ (mm)")
        .axis_desc_style(text(TICK_PT))
        .label_style(text(TICK_PT))
        .x_labels(12)
        .y_labels(6)
        .x_label_formatter(&fmt)
        .y_label_formatter(&fmt)
        .bold_line_style(LIGHT_GREY.stroke_width(1))
        .light_line_style(TRANSPARENT)
        .axis_style(BLACK.stroke_width(2))
        .draw()
        .map_err(draw_err)?;

    let s = subdivisions(panel.triangles.len());
    let mut polygons = Vec::with_capacity(panel.triangles.len() * s * s);
    for t in &panel.triangles {
        let (p, d) = (t.map(|i| panel.points[i]), t.map(|i| panel.distance_mm[i]));
        // Barycentric grid point (i, j) of the triangle: weights (s−i−j, i, j)/s.
        let at = |i: f64, j: f64| {
            let (b1, b2) = (i / s as f64, j / s as f64);
            let b0 = 1.0 - b1 - b2;
            (
                b0 * p[0][0] + b1 * p[1][0] + b2 * p[2][0],
                b0 * p[0][1] + b1 * p[1][1] + b2 * p[2][1],
            )
        };
        let value = |c: [(f64, f64); 3]| {
            // Distance at the sub-triangle's centroid, from its barycentric weights.
            let (ci, cj) = (
                (c[0].0 + c[1].0 + c[2].0) / 3.0,
                (c[0].1 + c[1].1 + c[2].1) / 3.0,
            );
            let (b1, b2) = (ci / s as f64, cj / s as f64);
            (1.0 - b1 - b2) * d[0] + b1 * d[1] + b2 * d[2]
        };
        for i in 0..s {
            for j in 0..s - i {
                let (fi, fj) = (i as f64, j as f64);
                let mut subs = vec![[(fi, fj), (fi + 1.0, fj), (fi, fj + 1.0)]];
                if i + j + 1 < s {
                    subs.push([(fi + 1.0, fj), (fi + 1.0, fj + 1.0), (fi, fj + 1.0)]);
                }
                for c in subs {
                    let colour = diverging(value(c), limit);
                    let pts = c.iter().map(|&(a, b)| at(a, b)).collect::<Vec<_>>();
                    polygons.push(Polygon::new(pts, colour.filled()));
                }
            }
        }
    }
    chart.draw_series(polygons).map_err(draw_err)?;

    // The outline, one path per boundary loop: drawn edge by edge, the short edges of a fine
    // tessellation round to zero-length paths, which the rasterizer cannot stroke.
    let outline = boundary_loops(&panel.triangles).into_iter().map(|lp| {
        PathElement::new(
            lp.iter()
                .map(|&v| (panel.points[v][0], panel.points[v][1]))
                .collect::<Vec<_>>(),
            RGBColor(60, 60, 60).stroke_width(2),
        )
    });
    chart.draw_series(outline).map_err(draw_err)?;
    // X₀, the centroid the view is centred on.
    chart
        .draw_series(std::iter::once(Cross::new(
            (0.0, 0.0),
            7,
            BLACK.stroke_width(2),
        )))
        .map_err(draw_err)?;
    Ok(())
}

/// The boundary of a triangle mesh (the edges used by one triangle only) as chains of vertex
/// indices, each closed (its first vertex repeated at the end) when the boundary closes, as it
/// does on a manifold wing surface. Edges are followed in ascending order of their lowest
/// unused neighbour, so the output does not depend on hashing.
pub(super) fn boundary_loops(triangles: &[[usize; 3]]) -> Vec<Vec<usize>> {
    let mut uses: BTreeMap<(usize, usize), usize> = BTreeMap::new();
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *uses.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    let mut next: BTreeMap<usize, Vec<usize>> = BTreeMap::new();
    for (&(a, b), _) in uses.iter().filter(|(_, n)| **n == 1) {
        next.entry(a).or_default().push(b);
        next.entry(b).or_default().push(a);
    }
    let mut loops = Vec::new();
    while let Some((&start, _)) = next.iter().find(|(_, n)| !n.is_empty()) {
        let mut chain = vec![start];
        let mut at = start;
        while let Some(to) = next
            .get_mut(&at)
            .and_then(|n| (!n.is_empty()).then(|| n.remove(0)))
        {
            if let Some(back) = next.get_mut(&to) {
                back.retain(|&v| v != at);
            }
            chain.push(to);
            at = to;
            if to == start {
                break;
            }
        }
        loops.push(chain);
    }
    loops
}

/// A "nice" tick step (1, 2, 2.5 or 5 × 10ⁿ) giving about `count` steps over `span`.
fn nice_step(span: f64, count: f64) -> f64 {
    let raw = span / count;
    let mag = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag)
}

fn draw_colour_bar(area: &Area, lo: f64, hi: f64) -> Result<(), FigureError> {
    let (x0, y0, x1, y1) = BAR;
    area.draw(&Text::new(
        "distance to Ω (mm)",
        (x0 - 8, y0 - 60),
        anchored(LABEL_PT, HPos::Left, VPos::Center),
    ))
    .map_err(draw_err)?;
    area.draw(&Text::new(
        "dorsal (+)",
        (x0 - 8, y0 - 24),
        anchored(TICK_PT, HPos::Left, VPos::Center).color(&GREY),
    ))
    .map_err(draw_err)?;
    area.draw(&Text::new(
        "ventral (−)",
        (x0 - 8, y1 + 26),
        anchored(TICK_PT, HPos::Left, VPos::Center).color(&GREY),
    ))
    .map_err(draw_err)?;
    // One 2-px band per step, top = hi; bands meet on whole pixels, so no seams.
    let mut y = y0;
    while y < y1 {
        let yb = (y + 2).min(y1);
        let mid = 0.5 * (y + yb) as f64;
        let v = hi - (mid - y0 as f64) / (y1 - y0) as f64 * (hi - lo);
        area.draw(&Rectangle::new(
            [(x0, y), (x1, yb)],
            diverging(v, hi).filled(),
        ))
        .map_err(draw_err)?;
        y = yb;
    }
    area.draw(&Rectangle::new([(x0, y0), (x1, y1)], BLACK.stroke_width(1)))
        .map_err(draw_err)?;
    let to_y = |v: f64| y0 as f64 + (hi - v) / (hi - lo) * (y1 - y0) as f64;
    let tick = |v: f64, label: String| -> Result<(), FigureError> {
        let y = to_y(v).round() as i32;
        area.draw(&PathElement::new(
            vec![(x1, y), (x1 + 8, y)],
            BLACK.stroke_width(2),
        ))
        .map_err(draw_err)?;
        area.draw(&Text::new(
            label,
            (x1 + 14, y),
            anchored(TICK_PT, HPos::Left, VPos::Center),
        ))
        .map_err(draw_err)
    };
    // The ends carry the exact limits; nice ticks in between, none crowding an end.
    tick(hi, bar_label(hi))?;
    tick(lo, bar_label(lo))?;
    let step = nice_step(hi - lo, 6.0);
    let decimals = (-step.log10().floor()).max(0.0) as usize + 1;
    let mut k = (lo / step).ceil() as i64;
    while (k as f64) * step <= hi {
        let v = k as f64 * step;
        if (hi - v).abs() > 0.08 * (hi - lo) && (v - lo).abs() > 0.08 * (hi - lo) {
            let label = if v.abs() < 1e-12 {
                "0".to_owned()
            } else {
                format!("{v:.decimals$}").replace('-', "−")
            };
            tick(v, label)?;
        }
        k += 1;
    }
    Ok(())
}

/// Adds a stroke in its own fill colour to every `<polygon>` (module docs, Seams).
fn stroke_polygons(svg: &str) -> String {
    let mut out = String::with_capacity(svg.len() + svg.len() / 4);
    for line in svg.split_inclusive('\n') {
        if let Some(rest) = line.strip_prefix("<polygon ")
            && let Some(start) = rest.find("fill=\"")
        {
            let colour = &rest[start + 6..];
            if let Some(end) = colour.find('"') {
                out.push_str("<polygon stroke=\"");
                out.push_str(&colour[..end]);
                out.push_str("\" stroke-width=\"0.8\" stroke-linejoin=\"round\" ");
                out.push_str(rest);
                continue;
            }
        }
        out.push_str(line);
    }
    out
}
