//! A synthetic trial laid out as files: the `nodus-synth-bundle/2` schema.
//!
//! # Markers
//! A lab digitizes every marker of the four wings in one DLTdv project, so one operator's
//! work is one point file and marker names are unique across the trial. Markers are numbered
//! in a fixed wing order, `forewing-left`, `forewing-right`, `hindwing-left`,
//! `hindwing-right`, each wing's station by station from the root, leading edge first
//! ([`super::PointHeader::marker_name`]):
//! - `--point-header dltdv83` (default): on the default marker layout (18 markers per
//!   forewing, 22 per hindwing) `pt1`…`pt18` forewing-left, `pt19`…`pt36` forewing-right,
//!   `pt37`…`pt58` hindwing-left, `pt59`…`pt80` hindwing-right; columns
//!   `pt1_cam1_X,pt1_cam1_Y,pt1_cam2_X,…`.
//! - `--point-header dltdv84`: `FL01`…`FL18`, `FR01`…, `HL01`…, `HR01`…`HR22`; columns
//!   `FL01_cam1_U,FL01_cam1_V,…`.
//!
//! Every marker file below has one column group per trial marker in that order, cameras
//! within a marker. Each wing's template names exactly its wing's markers (`markers`,
//! `root_marker`, `tip_marker`), so a template picks its markers out of any point file.
//!
//! # Layout (paths relative to the bundle directory)
//! - `manifest.json`: schema, options, `marker_layout` (the layout and its spacings, mm, as
//!   used: the options' `null` spacings resolved), conventions, cameras, `markers` (every trial marker
//!   as `{name, wing}`, in column order), wings with their markers and their true kinematic
//!   and deformation parameters, `operators` (`{name, file}`), `truth` (the marker truth
//!   files) and `files` (every other file as `{path, kind}`).
//! - `calibration/rig_points.csv`: `X,Y,Z` (mm), one row per rig point (DLTcal8 spec form).
//! - `calibration/rig_xypts.csv`: `cam1_X,cam1_Y,…` (px), one row per rig point.
//! - `calibration/dlt_coefficients.csv`: 11 rows × one column per camera, no header.
//! - `templates/<wing>.json`: template JSON (docs/method.md, "File formats"; [`template_path`]).
//! - `frames/<cam>/frame<NNNNNN>.png`: 8-bit grayscale renders (frame numbers from 1).
//! - `masks/<wing>/<cam>/frame<NNNNNN>.png`: expert masks, 255 = wing.
//! - `digitizations/<op>_xypts.csv`: operator `<op>`'s DLTdv 8 point file over every marker
//!   of the trial (one row per frame, `%.6f`, `NaN` where not clicked; [`digitization_path`]).
//! - `truth/markers/xyzpts.csv`: true marker centres, `pt1_X,pt1_Y,pt1_Z,…` (DLTdv xyzpts
//!   layout, mm); `truth/markers/xypts.csv`: their true projections, laid out exactly like an
//!   operator's file (no noise, not hidden); `truth/markers/visible.csv`: `pt1_cam1,…`, 1 when
//!   an operator can see the marker, else 0. One file each for the whole trial, like the
//!   digitizations.
//! - `truth/surfaces/<wing>.csv`: `frame,i,j,X,Y,Z`, the dense true surface (u = i/(NU−1) =
//!   ξ/R, v = j/(NV−1) = η/c(ξ)).
//! - `truth/metrics.csv`: the true twist and camber, in the metrics table
//!   (`wing,frame,direction,cut,twist_deg,…`) measured on the dense true surface with the
//!   default cut stations ([`super::truth`]).
//! - `truth/kinematics.csv`, `truth/body.csv`, `truth/operator_bias.csv`,
//!   `truth/gross_errors.csv`: per-frame angles and deformation, body pose, each operator's
//!   bias per camera, and every injected gross error (by trial marker name).
//!
//! # Changes from `nodus-synth-bundle/1`
//! Version 1 had one file per operator and wing (`digitizations/<op>/<wing>_xypts.csv`) and
//! per-wing truth files (`truth/markers/<wing>_*.csv`), every wing numbering its markers
//! `pt1…` again; operators listed `files`, wings a `truth_markers` path.
//!
//! Every 2D coordinate and the DLT coefficients are in the DLTdv 8 image convention
//! (upper-left origin, first pixel centre at 1). Images are not encoded here (recon does no
//! I/O and knows no PNG): the bundle names them ([`BundleFile::Frame`], [`BundleFile::Mask`])
//! and renders them on request ([`Bundle::image`]), so that a writer holds one at a time.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use nalgebra::Vector2;
use serde_json::json;

use super::render::{Layers, render_frame, wing_mask};
use super::{PointHeader, SURFACE_NU, SURFACE_NV, Trial};

/// The schema name written in the manifest.
pub const SCHEMA: &str = "nodus-synth-bundle/2";

/// True marker centres of the whole trial (DLTdv xyzpts layout).
pub const TRUTH_XYZPTS: &str = "truth/markers/xyzpts.csv";
/// True marker projections of the whole trial (an operator file's layout).
pub const TRUTH_XYPTS: &str = "truth/markers/xypts.csv";
/// Whether an operator can see each marker in each view.
pub const TRUTH_VISIBLE: &str = "truth/markers/visible.csv";

/// The true deformation metrics of every wing and frame, the metrics table measured
/// on the dense true surface ([`super::truth`]).
pub const TRUTH_METRICS: &str = "truth/metrics.csv";

/// The path of operator `op`'s point file: `digitizations/<op>_xypts.csv`.
pub fn digitization_path(op: &str) -> String {
    format!("digitizations/{op}_xypts.csv")
}

/// The path of wing `wing`'s template: `templates/<wing>.json`.
pub fn template_path(wing: &str) -> String {
    format!("templates/{wing}.json")
}

/// One file of a bundle.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BundleFile {
    /// A text file (CSV or JSON), complete.
    Text(String),
    /// The render of frame `frame` (0-based) by camera `camera`.
    Frame { camera: usize, frame: usize },
    /// The mask of wing `wing` in camera `camera` at frame `frame` (all 0-based).
    Mask {
        wing: usize,
        camera: usize,
        frame: usize,
    },
}

/// An 8-bit grayscale image, row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GrayImage {
    pub width: usize,
    pub height: usize,
    pub pixels: Vec<u8>,
}

/// A trial as files: path → contents, in path order.
#[derive(Debug, Clone)]
pub struct Bundle {
    pub files: BTreeMap<String, BundleFile>,
    /// The trial the files describe (typed access for importers and tests).
    pub trial: Trial,
}

impl Bundle {
    /// Renders an image file; `None` for text files.
    pub fn image(&self, file: &BundleFile) -> Option<GrayImage> {
        let t = &self.trial;
        match *file {
            BundleFile::Text(_) => None,
            BundleFile::Frame { camera, frame } => {
                let c = render_frame(t, camera, frame, Layers::ALL);
                Some(GrayImage {
                    width: c.width(),
                    height: c.height(),
                    pixels: c.to_gray8(),
                })
            }
            BundleFile::Mask {
                wing,
                camera,
                frame,
            } => {
                let cam = &t.cameras[camera];
                let m = wing_mask(cam, &t.frames[frame].wings[wing]);
                Some(GrayImage {
                    width: m.width(),
                    height: m.height(),
                    pixels: m.to_bytes(255),
                })
            }
        }
    }

    /// The text of `path`, if it is a text file of the bundle.
    pub fn text(&self, path: &str) -> Option<&str> {
        match self.files.get(path)? {
            BundleFile::Text(s) => Some(s),
            _ => None,
        }
    }

    /// Each operator's digitization: (operator name, its DLTdv point file), in operator
    /// order. One file per operator holds every marker of the trial.
    pub fn digitizations(&self) -> impl Iterator<Item = (&str, &str)> {
        self.trial.operators.iter().map(|op| {
            let text = self
                .text(&digitization_path(&op.name))
                .expect("every operator has a point file");
            (op.name.as_str(), text)
        })
    }

    /// Each wing's template: (wing name, template JSON), in wing order. The typed templates
    /// are `trial.wings[i].template`.
    pub fn templates(&self) -> impl Iterator<Item = (&'static str, &str)> {
        self.trial.wings.iter().map(|w| {
            let text = self
                .text(&template_path(w.id.name()))
                .expect("every wing has a template");
            (w.id.name(), text)
        })
    }
}

/// `%.6f`, or `NaN` (DLTdv's flat CSV).
fn f6(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.6}")
    } else {
        "NaN".to_owned()
    }
}

fn frame_name(frame: usize) -> String {
    format!("frame{:06}.png", frame + 1)
}

impl Trial {
    /// Lays the trial out as files (module docs).
    pub fn bundle(self) -> Bundle {
        let mut files: BTreeMap<String, BundleFile> = BTreeMap::new();
        let mut kinds: BTreeMap<String, &'static str> = BTreeMap::new();
        let mut add = |path: String, kind: &'static str, f: BundleFile| {
            kinds.insert(path.clone(), kind);
            files.insert(path, f);
        };
        let n_frames = self.frames.len();
        let n_cams = self.cameras.len();

        // Calibration.
        let mut s = String::from("X,Y,Z\n");
        for p in &self.rig.points {
            let _ = writeln!(s, "{},{},{}", f6(p.x), f6(p.y), f6(p.z));
        }
        add(
            "calibration/rig_points.csv".into(),
            "rig-points",
            BundleFile::Text(s),
        );
        let mut s = (1..=n_cams)
            .map(|c| format!("cam{c}_X,cam{c}_Y"))
            .collect::<Vec<_>>()
            .join(",");
        s.push('\n');
        for i in 0..self.rig.points.len() {
            let row: Vec<String> = self
                .rig
                .clicks
                .iter()
                .flat_map(|cam| [f6(cam[i].x), f6(cam[i].y)])
                .collect();
            s.push_str(&row.join(","));
            s.push('\n');
        }
        add(
            "calibration/rig_xypts.csv".into(),
            "rig-xypts",
            BundleFile::Text(s),
        );
        let dlts: Vec<_> = self.cameras.iter().map(|c| c.dlt_dltdv()).collect();
        let mut s = String::new();
        for k in 0..11 {
            let row: Vec<String> = dlts.iter().map(|d| format!("{:e}", d.l[k])).collect();
            s.push_str(&row.join(","));
            s.push('\n');
        }
        add(
            "calibration/dlt_coefficients.csv".into(),
            "dlt-coefficients",
            BundleFile::Text(s),
        );

        // Templates.
        for w in &self.wings {
            let json = serde_json::to_string_pretty(&w.template).expect("templates serialize");
            add(
                template_path(w.id.name()),
                "template",
                BundleFile::Text(json + "\n"),
            );
        }

        // Frames and masks.
        for (ci, cam) in self.cameras.iter().enumerate() {
            for f in 0..n_frames {
                add(
                    format!("frames/{}/{}", cam.name, frame_name(f)),
                    "frame",
                    BundleFile::Frame {
                        camera: ci,
                        frame: f,
                    },
                );
                for (wi, w) in self.wings.iter().enumerate() {
                    add(
                        format!("masks/{}/{}/{}", w.id.name(), cam.name, frame_name(f)),
                        "mask",
                        BundleFile::Mask {
                            wing: wi,
                            camera: ci,
                            frame: f,
                        },
                    );
                }
            }
        }

        // Digitizations and marker truth: one table over every marker of the trial, as a lab's
        // single DLTdv project holds them (module docs).
        let names: Vec<&str> = self
            .wings
            .iter()
            .flat_map(|w| w.markers.iter().map(|m| m.name.as_str()))
            .collect();
        // (wing, marker within the wing) of each trial marker, in column order.
        let columns: Vec<(usize, usize)> = self
            .wings
            .iter()
            .enumerate()
            .flat_map(|(wi, w)| (0..w.markers.len()).map(move |m| (wi, m)))
            .collect();
        let header = self.options.point_header;
        let (a, b) = match header {
            PointHeader::Dltdv83 => ("X", "Y"),
            PointHeader::Dltdv84 => ("U", "V"),
        };
        let header2d = names
            .iter()
            .flat_map(|n| (1..=n_cams).map(move |c| format!("{n}_cam{c}_{a},{n}_cam{c}_{b}")))
            .collect::<Vec<_>>()
            .join(",");
        // A point file: `cell(wing, frame, marker, camera)` for every column, NaN for `None`.
        let table2d = |cell: &dyn Fn(usize, usize, usize, usize) -> Option<Vector2<f64>>| {
            let mut s = header2d.clone();
            s.push('\n');
            for f in 0..n_frames {
                let mut row = Vec::with_capacity(columns.len() * n_cams * 2);
                for &(wi, m) in &columns {
                    for c in 0..n_cams {
                        match cell(wi, f, m, c) {
                            Some(uv) => {
                                row.push(f6(uv.x));
                                row.push(f6(uv.y));
                            }
                            None => {
                                row.push("NaN".into());
                                row.push("NaN".into());
                            }
                        }
                    }
                }
                s.push_str(&row.join(","));
                s.push('\n');
            }
            s
        };
        for op in &self.operators {
            let s = table2d(&|wi, f, m, c| op.wings[wi].get(f, m, c).map(|k| k.uv));
            add(
                digitization_path(&op.name),
                "digitization",
                BundleFile::Text(s),
            );
        }
        // True 3D markers.
        let mut s = names
            .iter()
            .map(|n| format!("{n}_X,{n}_Y,{n}_Z"))
            .collect::<Vec<_>>()
            .join(",");
        s.push('\n');
        for fr in &self.frames {
            let row: Vec<String> = columns
                .iter()
                .flat_map(|&(wi, m)| {
                    let p = fr.wings[wi].markers[m];
                    [f6(p.x), f6(p.y), f6(p.z)]
                })
                .collect();
            s.push_str(&row.join(","));
            s.push('\n');
        }
        add(TRUTH_XYZPTS.into(), "truth-xyzpts", BundleFile::Text(s));
        // True projections and visibility, indexed like `Trial::projections`.
        let idx = |wi: usize, f: usize, m: usize, c: usize| {
            (f * self.wings[wi].markers.len() + m) * n_cams + c
        };
        let s = table2d(&|wi, f, m, c| self.projections[wi][idx(wi, f, m, c)]);
        add(TRUTH_XYPTS.into(), "truth-xypts", BundleFile::Text(s));
        let mut v = names
            .iter()
            .flat_map(|n| (1..=n_cams).map(move |c| format!("{n}_cam{c}")))
            .collect::<Vec<_>>()
            .join(",");
        v.push('\n');
        for f in 0..n_frames {
            let row: Vec<&str> = columns
                .iter()
                .flat_map(|&(wi, m)| (0..n_cams).map(move |c| (wi, m, c)))
                .map(|(wi, m, c)| {
                    if self.visible[wi][idx(wi, f, m, c)] {
                        "1"
                    } else {
                        "0"
                    }
                })
                .collect();
            v.push_str(&row.join(","));
            v.push('\n');
        }
        add(
            TRUTH_VISIBLE.into(),
            "truth-visibility",
            BundleFile::Text(v),
        );

        // Dense surfaces.
        for (wi, w) in self.wings.iter().enumerate() {
            let mut s = String::from("frame,i,j,X,Y,Z\n");
            for (f, fr) in self.frames.iter().enumerate() {
                for i in 0..SURFACE_NU {
                    for j in 0..SURFACE_NV {
                        let p = fr.wings[wi].surface[i * SURFACE_NV + j];
                        let _ =
                            writeln!(s, "{},{i},{j},{},{},{}", f + 1, f6(p.x), f6(p.y), f6(p.z));
                    }
                }
            }
            add(
                format!("truth/surfaces/{}.csv", w.id.name()),
                "truth-surface",
                BundleFile::Text(s),
            );
        }

        // Per-frame kinematics and body.
        let mut s = String::from(
            "frame,time_ms,wing,phase_deg,half_stroke,flap_deg,deviation_deg,pitch_deg,\
             stroke_sign,twist_deg_per_mm,camber_scale,bend_mm\n",
        );
        let mut b = String::from("frame,time_ms,X,Y,Z,pitch_deg\n");
        for (f, fr) in self.frames.iter().enumerate() {
            for (wi, w) in self.wings.iter().enumerate() {
                let wf = &fr.wings[wi];
                let a = &wf.angles;
                let _ = writeln!(
                    s,
                    "{},{},{},{},{},{},{},{},{},{},{},{}",
                    f + 1,
                    f6(fr.time_s * 1e3),
                    w.id.name(),
                    f6(a.phase.to_degrees().rem_euclid(360.0)),
                    if a.is_downstroke() { "down" } else { "up" },
                    f6(a.flap.to_degrees()),
                    f6(a.deviation.to_degrees()),
                    f6(a.pitch.to_degrees()),
                    f6(wf.deform.stroke_sign),
                    f6(wf.deform.twist_deg_per_mm),
                    f6(wf.deform.camber_scale),
                    f6(wf.deform.bend_mm),
                );
            }
            let p = fr.body.position;
            let _ = writeln!(
                b,
                "{},{},{},{},{},{}",
                f + 1,
                f6(fr.time_s * 1e3),
                f6(p.x),
                f6(p.y),
                f6(p.z),
                f6(fr.body.pitch.to_degrees())
            );
        }
        add(
            "truth/kinematics.csv".into(),
            "truth-kinematics",
            BundleFile::Text(s),
        );
        add("truth/body.csv".into(), "truth-body", BundleFile::Text(b));
        add(
            TRUTH_METRICS.into(),
            "truth-metrics",
            BundleFile::Text(super::truth::true_metrics_csv(&self)),
        );

        // Operators' biases and gross errors.
        let mut s = String::from("operator,camera,bias_u_px,bias_v_px\n");
        let mut g = String::from("operator,wing,frame,marker,camera,kind\n");
        for op in &self.operators {
            for (c, bias) in op.bias_px.iter().enumerate() {
                let _ = writeln!(
                    s,
                    "{},{},{},{}",
                    op.name,
                    self.cameras[c].name,
                    f6(bias.x),
                    f6(bias.y)
                );
            }
            for (wi, w) in self.wings.iter().enumerate() {
                let d = &op.wings[wi];
                for f in 0..d.frames {
                    for m in 0..d.markers {
                        for c in 0..d.cameras {
                            if let Some(kind) = d.get(f, m, c).and_then(|k| k.gross) {
                                let kind = match kind {
                                    super::operators::GrossError::Offset => "offset",
                                    super::operators::GrossError::Swap => "swap",
                                };
                                let _ = writeln!(
                                    g,
                                    "{},{},{},{},{},{kind}",
                                    op.name,
                                    w.id.name(),
                                    f + 1,
                                    w.markers[m].name,
                                    self.cameras[c].name
                                );
                            }
                        }
                    }
                }
            }
        }
        add(
            "truth/operator_bias.csv".into(),
            "truth-operator-bias",
            BundleFile::Text(s),
        );
        add(
            "truth/gross_errors.csv".into(),
            "truth-gross-errors",
            BundleFile::Text(g),
        );

        let manifest = self.manifest(&kinds);
        files.insert(
            "manifest.json".into(),
            BundleFile::Text(serde_json::to_string_pretty(&manifest).expect("json") + "\n"),
        );
        Bundle { files, trial: self }
    }

    /// The manifest (module docs); `kinds` lists every other file.
    fn manifest(&self, kinds: &BTreeMap<String, &'static str>) -> serde_json::Value {
        let cameras: Vec<_> = self
            .cameras
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let d = c.dlt_dltdv();
                json!({
                    "name": c.name,
                    "width": c.width,
                    "height": c.height,
                    "dlt_column": i + 1,
                    "dlt": d.l,
                    "centre_mm": [c.centre.x, c.centre.y, c.centre.z],
                    "principal_distance_px": c.k[(0, 0)],
                    "principal_point_px": [c.k[(0, 2)] + 1.0, c.k[(1, 2)] + 1.0],
                    "rotation_world_to_camera": [
                        [c.r[(0, 0)], c.r[(0, 1)], c.r[(0, 2)]],
                        [c.r[(1, 0)], c.r[(1, 1)], c.r[(1, 2)]],
                        [c.r[(2, 0)], c.r[(2, 1)], c.r[(2, 2)]],
                    ],
                    "frames": format!("frames/{}/", c.name),
                })
            })
            .collect();
        let wings: Vec<_> = self
            .wings
            .iter()
            .map(|w| {
                let n = w.id.name();
                json!({
                    "name": n,
                    "side": if w.id.side() > 0.0 { "left" } else { "right" },
                    "template": format!("templates/{n}.json"),
                    "markers": w.markers,
                    "root_marker": w.template.root_marker,
                    "tip_marker": w.template.tip_marker,
                    "hinge_body_mm": [w.hinge_body_mm.x, w.hinge_body_mm.y, w.hinge_body_mm.z],
                    "planform": w.planform,
                    "area_mm2": w.planform.area_mm2(),
                    "mean_chord_mm": w.planform.mean_chord_mm(),
                    "stroke": w.stroke,
                    "warp_epsilon": w.stroke.warp_epsilon(),
                    "deformation": w.deform,
                    "masks": format!("masks/{n}/"),
                    "truth_surface": format!("truth/surfaces/{n}.csv"),
                })
            })
            .collect();
        let operators: Vec<_> = self
            .operators
            .iter()
            .map(|o| {
                json!({
                    "name": o.name,
                    "file": digitization_path(&o.name),
                })
            })
            .collect();
        let markers: Vec<_> = self
            .wings
            .iter()
            .flat_map(|w| {
                w.markers
                    .iter()
                    .map(move |m| json!({ "name": m.name, "wing": w.id.name() }))
            })
            .collect();
        let files: Vec<_> = kinds
            .iter()
            .map(|(p, k)| json!({ "path": p, "kind": k }))
            .collect();
        json!({
            "schema": SCHEMA,
            "generator": format!("nodus-recon {}", env!("CARGO_PKG_VERSION")),
            "options": self.options,
            "marker_layout": self.options.marker_spacing(),
            "frame_count": self.frames.len(),
            "frame_rate_hz": self.options.frame_rate_hz,
            "first_frame": 1,
            "world": { "units": "mm", "up": "+Z" },
            "image_convention": { "origin": "upper-left", "first_pixel_centre": 1 },
            "point_header": self.options.point_header,
            "cameras": cameras,
            "markers": markers,
            "wings": wings,
            "body": {
                "motion": self.body_motion,
                "parts": super::BODY_PARTS.iter().map(|(n, c, r)| json!({
                    "name": n, "centre_body_mm": c, "semi_axes_mm": r
                })).collect::<Vec<_>>(),
            },
            "surface_grid": {
                "nu": SURFACE_NU,
                "nv": SURFACE_NV,
                "u": "i/(nu-1) = xi/R (root to tip)",
                "v": "j/(nv-1) = eta/c(xi) (leading to trailing edge)",
            },
            "click_model": {
                "sigma_px": self.options.click_sigma_px,
                "bias_sigma_px": self.options.bias_sigma_px,
                "gross_error_rate": self.options.gross_error_rate,
            },
            "operators": operators,
            "truth": {
                "xyzpts": TRUTH_XYZPTS,
                "xypts": TRUTH_XYPTS,
                "visible": TRUTH_VISIBLE,
                "metrics": TRUTH_METRICS,
            },
            "files": files,
        })
    }
}
