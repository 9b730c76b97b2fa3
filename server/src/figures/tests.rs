//! Tests of the figures: the SVG is well-formed XML with the expected series and labels, the
//! PNG decodes at the canvas size and shows the data's colours, Fig 9's colour bar spans
//! exactly ± max |distance|, a flat wing is uniformly the middle colour, aggregates draw error
//! bars, output is deterministic; and a synthetic trial's true metrics rendered for review.

use std::collections::BTreeSet;

use nalgebra::{Rotation3, Vector3};
use nodus_recon::measure::{
    BoundaryTags, Side, Stations, Surface, WingMetrics, analyse_stroke, least_squares_plane,
    measure_wing,
};
use nodus_recon::synth::{SURFACE_NU, SURFACE_NV, SynthOptions, generate, surface_faces};

use super::input::{
    DistanceMap, DistancePanel, FrameInput, Metric, SeriesPoint, StrokeSeries, TimeAxis,
    TimeSeries, Window,
};
use super::style::{DIVERGING_MID, station_colour};
use super::{Figure, WingFigures, fig7, fig8, fig9, write_figures};

fn parse(svg: &str) -> roxmltree::Document<'_> {
    roxmltree::Document::parse(svg).expect("the SVG is well-formed XML")
}

fn count(doc: &roxmltree::Document, tag: &str) -> usize {
    doc.descendants().filter(|n| n.has_tag_name(tag)).count()
}

/// Every stroked `<polyline>` spans more than one point: one that collapses to a pixel is a
/// path the rasterizer cannot stroke (tiny-skia logs "path stroking failed" for each).
fn assert_no_point_paths(name: &str, svg: &str) {
    let doc = parse(svg);
    for n in doc.descendants().filter(|n| n.has_tag_name("polyline")) {
        let pts: BTreeSet<&str> = n
            .attribute("points")
            .unwrap_or("")
            .split_whitespace()
            .collect();
        assert!(pts.len() > 1, "{name}: a polyline collapses to {pts:?}");
    }
}

fn texts(doc: &roxmltree::Document) -> Vec<String> {
    doc.descendants()
        .filter(|n| n.has_tag_name("text"))
        .filter_map(|n| n.text().map(|t| t.trim().to_owned()))
        .collect()
}

fn hex(c: plotters::style::RGBColor) -> String {
    format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2)
}

/// Decodes an RGBA8 PNG: (width, height, pixels).
fn decode(png_bytes: &[u8]) -> (u32, u32, Vec<[u8; 4]>) {
    let decoder = png::Decoder::new(std::io::Cursor::new(png_bytes));
    let mut reader = decoder.read_info().expect("PNG header");
    let mut buf = vec![0; reader.output_buffer_size().expect("buffer size")];
    let info = reader.next_frame(&mut buf).expect("PNG frame");
    assert_eq!(info.color_type, png::ColorType::Rgba);
    assert_eq!(info.bit_depth, png::BitDepth::Eight);
    let px = buf[..info.buffer_size()]
        .chunks_exact(4)
        .map(|c| [c[0], c[1], c[2], c[3]])
        .collect();
    (info.width, info.height, px)
}

/// A camber-ratio input: chord-wise stations 10, 50, 90 %, span-wise 30, 70 %, 21 frames over
/// one beat, the reversal at 0.45; with `sd`, every point carries a s.d.
fn series(sd: bool) -> StrokeSeries {
    let line = |station: f64| TimeSeries {
        station,
        label: format!("{} %", (station * 100.0).round()),
        points: (0..=20)
            .map(|i| {
                let t = i as f64 / 20.0;
                SeriesPoint {
                    t,
                    value: 0.05 * station * (std::f64::consts::TAU * t).sin(),
                    sd: sd.then_some(0.004),
                    identifiable: true,
                }
            })
            .collect(),
    };
    StrokeSeries {
        wing: "hindwing-right".to_owned(),
        metric: Metric::CamberRatio,
        axis: TimeAxis::StrokeFraction,
        range: (0.0, 1.0),
        reversals: vec![0.45],
        chordwise: [0.1, 0.5, 0.9].map(line).to_vec(),
        spanwise: [0.3, 0.7].map(line).to_vec(),
        operators: sd.then_some(8),
        band: false,
    }
}

/// An n × n grid over [−1, 1]² mapped through `f`, plus a centre vertex per cell (`f` at
/// the cell's centre) and four triangles around it, so the mesh keeps the grid's symmetries;
/// wound so that the identity map's normal is +z.
fn grid(n: usize, f: impl Fn(f64, f64) -> [f64; 3]) -> (Vec<[f64; 3]>, Vec<[usize; 3]>) {
    let at = |i: f64| -1.0 + 2.0 * i / (n - 1) as f64;
    let mut pos = Vec::new();
    for j in 0..n {
        for i in 0..n {
            pos.push(f(at(i as f64), at(j as f64)));
        }
    }
    let mut tris = Vec::new();
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            let q = [
                j * n + i,
                j * n + i + 1,
                (j + 1) * n + i + 1,
                (j + 1) * n + i,
            ];
            let c = pos.len();
            pos.push(f(at(i as f64 + 0.5), at(j as f64 + 0.5)));
            for k in 0..4 {
                tris.push([q[k], q[(k + 1) % 4], c]);
            }
        }
    }
    (pos, tris)
}

mod stroke_series {
    use super::*;

    /// Fig 7 is XML with one polyline per series in each station's colour, a legend entry per
    /// station, the reversal legend and the axis titles with their units.
    #[test]
    fn svg_has_series_and_labels() {
        let svg = fig7::svg(&series(false)).unwrap();
        let doc = parse(&svg);
        let polylines: Vec<_> = doc
            .descendants()
            .filter(|n| n.has_tag_name("polyline"))
            .collect();
        for k in [0.1, 0.5, 0.9, 0.3, 0.7] {
            let c = hex(station_colour(k));
            let n = polylines
                .iter()
                .filter(|p| p.attribute("stroke") == Some(c.as_str()))
                .count();
            // One data line, plus the legend sample (a polyline too).
            assert_eq!(n, 2, "station {k}: {n} polylines in {c}");
        }
        let t = texts(&doc);
        for label in ["10 %", "30 %", "50 %", "70 %", "90 %", "stroke reversal"] {
            assert!(t.iter().any(|s| s == label), "legend lacks {label:?}");
        }
        assert!(t.iter().any(|s| s.starts_with("t/Γ")));
        assert!(t.iter().any(|s| s.contains("camber-to-chord ratio")));
        assert!(t.iter().any(|s| s == "downstroke") && t.iter().any(|s| s == "upstroke"));
        assert!(
            !t.iter().any(|s| s.contains("s.d.")),
            "no error bars without s.d."
        );
    }

    /// The aggregate draws one error bar per point: plotters' ErrorBar is three lines (the
    /// bar and two caps) and a circle at the mean, so the element counts grow by exactly
    /// 3 × and 1 × the number of points; the legend explains the bars.
    #[test]
    fn aggregate_draws_error_bars() {
        let plain = fig8::svg(&series(false)).unwrap();
        let agg = fig8::svg(&series(true)).unwrap();
        let (p, a) = (parse(&plain), parse(&agg));
        let points: usize = series(true)
            .chordwise
            .iter()
            .chain(&series(true).spanwise)
            .map(|s| s.points.len())
            .sum();
        // (The legend's error-bar sample is drawn as polylines, not lines.)
        assert_eq!(count(&a, "line") - count(&p, "line"), 3 * points);
        assert_eq!(count(&a, "circle") - count(&p, "circle"), points);
        let t = texts(&a);
        assert!(t.iter().any(|s| s == "± 1 s.d."));
        assert!(
            t.iter()
                .any(|s| s.contains("mean ± s.d. across 8 operators"))
        );
    }

    /// One reconstruction's posterior s.d.s are a band, not error bars: one translucent
    /// polygon per series (every point has an s.d., no gap), no error-bar lines; points the
    /// markers do not see get a hollow ring (a white disc under a coloured circle: two
    /// circles each); the legend explains both.
    #[test]
    fn posterior_draws_bands_and_hollow_rings() {
        let mut post = series(true);
        post.operators = None;
        post.band = true;
        let mut hidden = 0;
        for s in post.chordwise.iter_mut() {
            for p in s.points.iter_mut().step_by(4) {
                p.identifiable = false;
                hidden += 1;
            }
        }
        let plain_svg = fig7::svg(&series(false)).unwrap();
        let svg = fig7::svg(&post).unwrap();
        let (p, d) = (parse(&plain_svg), parse(&svg));
        let lines = post.chordwise.len() + post.spanwise.len();
        assert_eq!(count(&d, "polygon") - count(&p, "polygon"), lines);
        assert_eq!(count(&d, "line"), count(&p, "line"), "no error bars");
        // Legend: the ring sample is one more circle.
        assert_eq!(count(&d, "circle") - count(&p, "circle"), 2 * hidden + 1);
        let t = texts(&d);
        assert!(t.iter().any(|s| s == "± 1 posterior s.d."), "{t:?}");
        assert!(t.iter().any(|s| s == "not identifiable"), "{t:?}");
        assert!(!t.iter().any(|s| s == "± 1 s.d."));
    }

    /// An s.d. far below a pixel draws no error bar (its stroke would collapse to a point,
    /// which the rasterizer cannot draw), only the line.
    #[test]
    fn sub_pixel_spread_draws_no_error_bar() {
        let mut tiny = series(true);
        for s in tiny.chordwise.iter_mut().chain(tiny.spanwise.iter_mut()) {
            for p in &mut s.points {
                p.sd = Some(1e-7);
            }
        }
        let plain_svg = fig8::svg(&series(false)).unwrap();
        let plain = parse(&plain_svg);
        let svg = fig8::svg(&tiny).unwrap();
        let doc = parse(&svg);
        assert_eq!(count(&doc, "line"), count(&plain, "line"));
        assert_eq!(count(&doc, "circle"), count(&plain, "circle"));
        for n in doc.descendants().filter(|n| n.has_tag_name("line")) {
            let a = |k| n.attribute(k).unwrap_or("");
            assert!(
                (a("x1"), a("y1")) != (a("x2"), a("y2")),
                "a point-length line"
            );
        }
    }

    /// The PNG has the canvas size, an opaque page, and pixels of exactly the 10 % line's
    /// colour (the 3-px line's core is not anti-aliased).
    #[test]
    fn png_decodes_and_shows_the_lines() {
        let fig = Figure::from_svg("fig7", fig7::svg(&series(false)).unwrap()).unwrap();
        let (w, h, px) = decode(&fig.png);
        assert_eq!((w, h), (1600, 1000));
        let c = station_colour(0.1);
        let hits = px.iter().filter(|p| **p == [c.0, c.1, c.2, 255]).count();
        assert!(hits > 300, "{hits} pixels of the 10 % colour");
        let white = px.iter().filter(|p| **p == [255, 255, 255, 255]).count();
        assert!(
            white < px.len() * 98 / 100,
            "not blank: {white} of {} white",
            px.len()
        );
        // Text was rasterized: dark pixels exist outside the lines' colours.
        assert!(px.iter().any(|p| p[0] < 40 && p[1] < 40 && p[2] < 40));
    }

    /// Same input, same bytes (SVG and PNG).
    #[test]
    fn deterministic() {
        let a = Figure::from_svg("fig7", fig7::svg(&series(true)).unwrap()).unwrap();
        let b = Figure::from_svg("fig7", fig7::svg(&series(true)).unwrap()).unwrap();
        assert_eq!(a, b);
    }
}

mod distance_map {
    use super::*;

    /// A saddle z = a·x·y over [−1, 1]² is symmetric about z = 0, so its least-squares plane
    /// is z = 0 and max |d| = a, at the corners: the colour bar spans exactly [−a, a] and
    /// its end labels say so.
    #[test]
    fn colour_bar_spans_max_abs_distance() {
        let a = 0.37;
        let (pos, tris) = grid(21, |x, y| [10.0 * x, 3.0 * y, a * x * y]);
        let plane = least_squares_plane(&pos, &tris).unwrap();
        let map = DistanceMap {
            wing: "saddle".to_owned(),
            panels: vec![DistancePanel::new("saddle", &plane, &pos, &tris)],
        };
        let (lo, hi) = fig9::colour_bar_range(&map);
        // The plane is exact up to rounding of sums over 800 triangles.
        assert!((hi - a).abs() < 1e-9 && (lo + a).abs() < 1e-9, "{lo} {hi}");
        let svg = fig9::svg(&map).unwrap();
        let t = texts(&parse(&svg));
        assert!(t.contains(&"+0.370".to_owned()) && t.contains(&"−0.370".to_owned()));
        assert!(t.iter().any(|s| s.contains("distance to Ω (mm)")));
        // Both ends of the map are used: the darkest blue and red classes appear.
        assert!(svg.contains("fill=\"#05"), "no deep blue");
        assert!(svg.contains("fill=\"#67"), "no deep red");
    }

    /// A flat wing, tilted arbitrarily in space: every distance is rounding noise, so every
    /// wing polygon has the middle colour, and the PNG shows it inside the wing.
    #[test]
    fn flat_wing_is_uniform_mid_colour() {
        let r = Rotation3::from_euler_angles(0.4, -0.7, 1.1);
        let (pos, tris) = grid(15, |x, y| {
            (r * Vector3::new(20.0 * x, 5.0 * y, 0.0) + Vector3::new(3.0, -2.0, 7.0)).into()
        });
        let plane = least_squares_plane(&pos, &tris).unwrap();
        let map = DistanceMap {
            wing: "plate".to_owned(),
            panels: vec![DistancePanel::new("plate", &plane, &pos, &tris)],
        };
        assert!(map.max_abs_mm() < 1e-12);
        let svg = fig9::svg(&map).unwrap();
        let doc = parse(&svg);
        let fills: BTreeSet<&str> = doc
            .descendants()
            .filter(|n| n.has_tag_name("polygon"))
            .filter_map(|n| n.attribute("fill"))
            .collect();
        assert_eq!(fills, BTreeSet::from([hex(DIVERGING_MID).as_str()]));
        let fig = Figure::from_svg("fig9", svg).unwrap();
        let (w, h, px) = decode(&fig.png);
        assert_eq!((w, h), (1600, 1000));
        let m = DIVERGING_MID;
        let mid = px.iter().filter(|p| **p == [m.0, m.1, m.2, 255]).count();
        // The plate is 40 × 10 mm drawn at equal aspect across ~1200 px: tens of thousands of
        // pixels, minus the colour bar's middle band.
        assert!(mid > 20_000, "{mid} mid-colour pixels");
    }
}

/// Without two top reversals there is no t/Γ: the window falls back to frames.
#[test]
fn window_without_a_complete_beat_uses_frames() {
    let n = 12;
    let root = vec![[0.0; 3]; n];
    // One downstroke only: the tip descends monotonically after a top at frame 3.
    let tip: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            let phi = (-(i as f64 - 3.0).powi(2) / 4.0).exp() - 0.1 * i as f64;
            [40.0 * phi.cos(), 0.0, 40.0 * phi.sin()]
        })
        .collect();
    let stroke = analyse_stroke(&root, &tip, &[[0.0, 0.0, 1.0]], 1.0).unwrap();
    let w = Window::from_stroke(&stroke, 100);
    assert_eq!(w.axis, TimeAxis::Frame);
    assert_eq!(w.range, (100.0, 111.0));
    assert_eq!(w.time(5), Some(105.0));
}

/// The synthetic trial's true surfaces, measured as recon's measure tests do, one wing:
/// (stroke, measured frames with their meshes).
struct TruthWing {
    name: String,
    stroke: nodus_recon::measure::Stroke,
    metrics: Vec<WingMetrics>,
    positions: Vec<Vec<[f64; 3]>>,
    faces: Vec<[usize; 3]>,
}

fn truth_wings(opts: &SynthOptions) -> Vec<TruthWing> {
    let trial = generate(opts).unwrap();
    let id = |i: usize, j: usize| i * SURFACE_NV + j;
    let mut edges = Vec::new();
    // The beta chord vanishes at the tip, so the grid's tip row is one point and span-wise
    // cuts leave through the rounded outline: its outer tenth (u ≥ 0.9) is tagged as tip,
    // the role the template's tip edges play.
    let tip_from = (0.9 * (SURFACE_NU - 1) as f64).round() as usize;
    for i in 0..SURFACE_NU - 1 {
        let (le, te) = if i >= tip_from {
            (Side::Tip, Side::Tip)
        } else {
            (Side::Leading, Side::Trailing)
        };
        edges.push(([id(i, 0), id(i + 1, 0)], le));
        edges.push(([id(i, SURFACE_NV - 1), id(i + 1, SURFACE_NV - 1)], te));
    }
    for j in 0..SURFACE_NV - 1 {
        edges.push(([id(0, j), id(0, j + 1)], Side::Root));
        edges.push((
            [id(SURFACE_NU - 1, j), id(SURFACE_NU - 1, j + 1)],
            Side::Tip,
        ));
    }
    let tags = BoundaryTags::from_edges(edges);
    let stations = Stations::default();
    trial
        .wings
        .iter()
        .enumerate()
        .map(|(wi, w)| {
            let mut faces = surface_faces();
            if w.id.side() < 0.0 {
                // Right wings are mirrored into the world: keep the winding dorsal.
                for f in &mut faces {
                    f.swap(1, 2);
                }
            }
            let mi = |name: &str| w.markers.iter().position(|m| m.name == name).unwrap();
            let (ri, ti) = (mi(&w.template.root_marker), mi(&w.template.tip_marker));
            let (mut roots, mut tips, mut ups) = (Vec::new(), Vec::new(), Vec::new());
            let mut metrics = Vec::new();
            let mut positions = Vec::new();
            for fr in &trial.frames {
                let wf = &fr.wings[wi];
                let pos: Vec<[f64; 3]> = wf.surface.iter().map(|p| (*p).into()).collect();
                let surface = Surface {
                    positions: &pos,
                    triangles: &faces,
                    tags: &tags,
                };
                let (r, t) = (wf.markers[ri].into(), wf.markers[ti].into());
                metrics.push(measure_wing(&surface, r, t, &stations).unwrap());
                roots.push(r);
                tips.push(t);
                ups.push((fr.body.rotation * Vector3::z()).into());
                positions.push(pos);
            }
            let stroke = analyse_stroke(&roots, &tips, &ups, 5.0).unwrap();
            TruthWing {
                name: w.id.name().to_owned(),
                stroke,
                metrics,
                positions,
                faces,
            }
        })
        .collect()
}

/// Renders every wing of the default synthetic trial (3 wing-beats at 42 Hz, 1000 fps) from
/// its true metrics into `target/figures-review/` for people to look at, and checks what the
/// truth fixes: 9 + 9 series, the reversal at the synth's downstroke fraction, eight Fig 6
/// panels, two Fig 9 instants, every file written and decodable at its size.
#[test]
fn review_figures_from_synthetic_truth() {
    // Three beats, so every wing has a complete one between two top reversals.
    let opts = SynthOptions {
        wing_beats: 3.0,
        ..SynthOptions::default()
    };
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/figures-review");
    let mut sets = Vec::new();
    for w in truth_wings(&opts) {
        let frames: Vec<FrameInput> = w
            .metrics
            .iter()
            .zip(&w.positions)
            .enumerate()
            .map(|(index, (metrics, positions))| FrameInput {
                index,
                metrics,
                spread: None,
                positions,
                triangles: &w.faces,
            })
            .collect();
        let set = WingFigures::from_measure(&w.name, &w.stroke, 0, &frames);
        assert_eq!(set.twist.axis, TimeAxis::StrokeFraction, "{}", w.name);
        assert_eq!(set.twist.chordwise.len(), 9);
        eprintln!(
            "{}: span-wise series at {:?}",
            w.name,
            set.camber_ratio
                .spanwise
                .iter()
                .map(|s| s.station)
                .collect::<Vec<_>>()
        );
        assert!(!set.camber_ratio.spanwise.is_empty());
        // The synth's downstroke takes 45 % of the beat in its stroke angle; the reversal
        // here is the extremum of the flapping angle (elevation of root → tip above the
        // pitching body's horizontal, a different angle, whose extrema shift with the
        // deviation and pitch oscillation), sub-frame at 24 frames per beat: it lands within
        // 0.06 of 0.45 (measured 0.41 … 0.45).
        assert_eq!(set.twist.reversals.len(), 1, "{}", w.name);
        let r = set.twist.reversals[0];
        eprintln!("{}: reversal at t/Γ = {r:.3}", w.name);
        assert!(
            (r - opts.downstroke_fraction).abs() < 0.06,
            "{}: {r}",
            w.name
        );
        assert_eq!(set.camber_lines.chordwise.len(), 8);
        assert_eq!(set.distance.panels.len(), 2);
        sets.push(set);
    }
    let written = write_figures(&dir, &sets).unwrap();
    assert_eq!(written.len(), 4 * 8);
    for path in &written {
        let bytes = std::fs::read(path).unwrap();
        if path.extension().is_some_and(|e| e == "png") {
            let (w, h, _) = decode(&bytes);
            let fig6 = path
                .file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("fig6");
            assert_eq!((w, h), if fig6 { (1600, 1200) } else { (1600, 1000) });
        } else {
            parse(std::str::from_utf8(&bytes).unwrap());
        }
    }
    eprintln!("figures for review in {}", dir.display());
}

/// The pipeline adapter: a reconstruction of the synth's true clicks (two wing-beats, so
/// each wing has a complete one) becomes one figure set per analysed wing whose series are
/// exactly the reconstruction's metrics at the stroke's t/Γ, and whose Fig 9 meshes are the
/// re-tessellated fitted surfaces.
#[test]
fn from_reconstruction_feeds_the_pipeline_output() {
    use nodus_recon::formats::{coefs, points};
    use nodus_recon::pipeline::{
        self, NoProgress, PipelineInput, PipelineOptions, StrokeOutcome, WingInput,
    };
    use nodus_recon::synth::bundle::TRUTH_XYPTS;

    let b = nodus_recon::synth::generate_bundle(&SynthOptions {
        seed: 3,
        wing_beats: 2.0,
        ..SynthOptions::default()
    })
    .unwrap();
    let dlts = coefs::parse_coefs(b.text("calibration/dlt_coefficients.csv").unwrap()).unwrap();
    let wings: Vec<WingInput> = b
        .trial
        .wings
        .iter()
        .map(|w| WingInput {
            name: w.id.name().to_owned(),
            template: w.template.clone(),
        })
        .collect();
    let (xy, _) = points::parse_xypts(b.text(TRUTH_XYPTS).unwrap()).unwrap();
    let rec = pipeline::reconstruct(
        &PipelineInput {
            dlts: &dlts,
            profiles: None,
            points: &xy,
            wings: &wings,
            options: &PipelineOptions::default(),
        },
        &mut NoProgress,
    )
    .unwrap();
    let super::ReconstructionFigures {
        wings: sets,
        skipped,
    } = super::from_reconstruction(&rec, &wings).unwrap();
    assert_eq!(sets.len() + skipped.len(), rec.wings.len());
    assert!(!sets.is_empty(), "skipped: {skipped:?}");
    for set in &sets {
        let w = rec.wing(&set.wing).unwrap();
        let StrokeOutcome::Analysed { start, stroke } = &w.stroke else {
            panic!("{} has figures but no stroke", set.wing);
        };
        // Every plotted twist point is the reconstruction's α at that frame's time (t/Γ, or
        // the frame number when the analysed run holds no complete beat).
        let s10 = &set.twist.chordwise[0];
        assert!(!s10.points.is_empty());
        for p in &s10.points {
            let i = match set.twist.axis {
                TimeAxis::StrokeFraction => stroke
                    .frames
                    .iter()
                    .position(|f| f.t_over_period == Some(p.t))
                    .expect("a stroke frame at this t/Γ"),
                TimeAxis::Frame => p.t as usize - (rec.first_frame + start),
            };
            let m = w.frames[start + i].metrics.as_ref().unwrap();
            let cut = m.chordwise[0].result.as_ref().unwrap();
            assert_eq!(p.value, cut.twist_deg);
        }
        for panel in &set.distance.panels {
            assert!(!panel.triangles.is_empty());
            assert_eq!(panel.points.len(), panel.distance_mm.len());
        }
    }
    let files = super::figure_files(&sets[..1]).unwrap();
    // For review beside the truth's figures.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../target/figures-review/from-reconstruction");
    std::fs::create_dir_all(&dir).unwrap();
    for (name, bytes) in &files {
        std::fs::write(dir.join(name), bytes).unwrap();
    }
    eprintln!(
        "{} wings with figures ({:?} axis for {}), skipped {skipped:?}",
        sets.len(),
        sets[0].twist.axis,
        sets[0].wing
    );
    for (name, bytes) in files.iter().filter(|(n, _)| n.ends_with(".svg")) {
        assert_no_point_paths(name, std::str::from_utf8(bytes).unwrap());
    }
    let names: Vec<&str> = files.iter().map(|(n, _)| n.as_str()).collect();
    let w = &sets[0].wing;
    assert_eq!(
        names,
        ["fig6", "fig7", "fig8", "fig9"]
            .iter()
            .flat_map(|f| [format!("{f}-{w}.svg"), format!("{f}-{w}.png")])
            .collect::<Vec<_>>()
    );
}

/// The outline of Fig 9 is one closed path per boundary loop: on a grid of cells, the loop
/// visits the 4(n − 1) boundary vertices once each and returns to its start.
#[test]
fn fig9_outline_is_one_closed_loop() {
    let n = 5;
    let (_, tris) = grid(n, |x, y| [x, y, 0.0]);
    let loops = super::fig9::boundary_loops(&tris);
    assert_eq!(loops.len(), 1);
    let lp = &loops[0];
    assert_eq!(lp.len(), 4 * (n - 1) + 1);
    assert_eq!(lp.first(), lp.last());
    let on_boundary = |v: usize| {
        let (i, j) = (v % n, v / n);
        v < n * n && (i == 0 || j == 0 || i == n - 1 || j == n - 1)
    };
    assert!(lp.iter().all(|&v| on_boundary(v)), "{lp:?}");
    let distinct: BTreeSet<usize> = lp.iter().copied().collect();
    assert_eq!(distinct.len(), 4 * (n - 1));
    // Consecutive vertices share a boundary edge (one step along a side).
    for w in lp.windows(2) {
        let (a, b) = (w[0] as i64, w[1] as i64);
        assert!((a - b).abs() == 1 || (a - b).abs() == n as i64, "{a} → {b}");
    }
}
