//! Fig 10E: the corrugation of a wing template's mesosurface, as chord-wise sections of the
//! displaced rest surface at 30, 50 and 70 % span (Koehler et al. 2012, Fig. 10E), one panel
//! per section stacked top (30 %) to bottom (70 %), leading edge on the left.
//!
//! Each panel plots the section's height z (mm, along the rest normal: the corrugation
//! itself) against the distance behind the leading edge y − y_L (mm). All panels share one x
//! range (the longest chord) and one height range (the largest |z| over the three), so the
//! sections compare directly; heights are drawn `exaggeration` × taller than the chord-wise
//! scale (a real pleat is a few % of the chord and would be a flat line at 1:1), and the
//! title says by how much. The dashed grey line is the flat rest surface (z = 0).

use nodus_recon::meso::CorrugationSection;
use plotters::prelude::*;

use super::FigureError;
use super::axes::{draw_err, text, tick_label};
use super::style::{GREY, LABEL_PT, LINE_PX, PANEL_TITLE_PT, TICK_PT, TITLE_PT, WHITE};
use super::style::{register_font, station_colour};

/// Canvas of Fig 10E (px).
pub(crate) const SECTIONS_SIZE: (u32, u32) = (1400, 1000);

/// The SVG of Fig 10E of `wing` from its sections (any number; the paper's are 30/50/70 %).
///
/// # Errors
/// [`FigureError::Input`] without sections; [`FigureError::Draw`] if plotting fails.
pub fn svg(wing: &str, sections: &[CorrugationSection]) -> Result<String, FigureError> {
    if sections.is_empty() {
        return Err(FigureError::Input("no sections to plot".into()));
    }
    register_font();
    let x_max = sections
        .iter()
        .flat_map(|s| s.profile.iter().map(|p| p[0]))
        .chain(sections.iter().map(|s| s.chord_mm))
        .fold(0.0f64, f64::max)
        .max(1e-3);
    let z_max = sections
        .iter()
        .flat_map(|s| s.profile.iter().map(|p| p[1].abs()))
        .fold(0.0f64, f64::max)
        .max(1e-4)
        * 1.15;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SECTIONS_SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        let (w, h) = root.dim_in_pixel();
        // Plot-area aspect of one panel: its height in mm per px over its width in mm per px.
        let panel_h = f64::from(h - 80) / sections.len() as f64 - 90.0;
        let panel_w = f64::from(w) - 160.0;
        // px per mm up over px per mm across.
        let exaggeration = (panel_h / (2.0 * z_max)) / (panel_w / x_max);
        let title = format!(
            "Corrugation sections of the mesosurface — {wing} (heights × {})",
            tick_label(exaggeration, if exaggeration < 10.0 { 1 } else { 0 })
        );
        let root = root.titled(&title, text(TITLE_PT)).map_err(draw_err)?;
        let panels = root.split_evenly((sections.len(), 1));
        for (area, s) in panels.iter().zip(sections) {
            let mut chart = ChartBuilder::on(area)
                .caption(
                    format!(
                        "{} % span: x = {} mm, chord {} mm",
                        (s.span_fraction * 100.0).round() as i64,
                        tick_label(s.x_mm, 2),
                        tick_label(s.chord_mm, 2)
                    ),
                    text(PANEL_TITLE_PT),
                )
                .margin(10)
                .x_label_area_size(55)
                .y_label_area_size(95)
                .build_cartesian_2d(-0.02 * x_max..1.02 * x_max, -z_max..z_max)
                .map_err(draw_err)?;
            chart
                .configure_mesh()
                .disable_mesh()
                .x_desc("distance behind the leading edge (mm)")
                .y_desc("height z (mm)")
                .label_style(text(TICK_PT))
                .axis_desc_style(text(LABEL_PT))
                .x_label_formatter(&|v| tick_label(*v, 1))
                .y_label_formatter(&|v| tick_label(*v, 3))
                .draw()
                .map_err(draw_err)?;
            chart
                .draw_series(DashedLineSeries::new(
                    [(0.0, 0.0), (s.chord_mm, 0.0)],
                    8,
                    6,
                    GREY.stroke_width(2),
                ))
                .map_err(draw_err)?;
            chart
                .draw_series(LineSeries::new(
                    s.profile.iter().map(|p| (p[0], p[1])),
                    station_colour(s.span_fraction).stroke_width(LINE_PX),
                ))
                .map_err(draw_err)?;
        }
        root.present().map_err(draw_err)?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A triangle-wave section plots as one polyline per panel, with its span in the caption.
    #[test]
    fn sections_plot_as_svg_and_png() {
        let section = |s: f64| CorrugationSection {
            span_fraction: s,
            x_mm: 10.0 * s,
            chord_mm: 5.0,
            points: vec![],
            profile: (0..=10)
                .map(|i| [0.5 * i as f64, if i % 2 == 0 { 0.1 } else { -0.1 }])
                .collect(),
        };
        let secs = [section(0.3), section(0.5), section(0.7)];
        let svg = svg("fw", &secs).unwrap();
        for s in ["30 % span", "50 % span", "70 % span"] {
            assert!(svg.contains(s), "{s}");
        }
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let lines = doc
            .descendants()
            .filter(|n| n.has_tag_name("polyline"))
            .count();
        assert!(lines >= 3, "{lines} polylines");
        let fig = super::super::Figure::from_svg("fig10e", svg).unwrap();
        assert!(fig.png.starts_with(b"\x89PNG"));
        assert!(matches!(super::svg("fw", &[]), Err(FigureError::Input(_))));
    }

    /// The synthetic forewing through the procedural profile: three sections, each a
    /// polyline of many points from the leading to the trailing edge, whose heights reach the
    /// profile's peak-to-valley scale (7 % of chord at 30 % span: |z| up to ~3.5 % of chord).
    #[test]
    fn procedural_forewing_sections_plot() {
        use nodus_recon::meso::{
            HeightMap, ProceduralProfile, RestUv, corrugation_sections, displace, vertex_heights,
        };
        use nodus_recon::synth::planform::Planform;
        let p = Planform::forewing();
        let t = p
            .template("fw", &p.markers(|k| format!("pt{}", k + 1)))
            .unwrap();
        let (uv, tess) = RestUv::new(&t, 4).unwrap();
        let map = HeightMap::Procedural(ProceduralProfile::default());
        let h = vertex_heights(&uv, &map);
        let mesh = displace(&tess.evaluate(&t.vertices), &uv, &h).unwrap();
        let secs = corrugation_sections(
            &mesh,
            &uv.chord,
            t.vertices.len(),
            &t.edge_tags,
            &[0.3, 0.5, 0.7],
        )
        .unwrap();
        for s in &secs {
            assert!(s.profile.len() > 20, "{} points", s.profile.len());
            let top = s.profile.iter().map(|p| p[1].abs()).fold(0.0, f64::max);
            assert!(
                top > 0.005 * s.chord_mm && top < 0.06 * s.chord_mm,
                "{top} of {}",
                s.chord_mm
            );
        }
        let svg = svg("fw", &secs).unwrap();
        let fig = super::super::Figure::from_svg("fig10e", svg).unwrap();
        if let Ok(dir) = std::env::var("NODUS_FIGURE_DUMP") {
            std::fs::write(std::path::Path::new(&dir).join("fig10e.png"), &fig.png).unwrap();
        }
    }
}
