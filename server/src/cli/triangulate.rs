//! `nodus triangulate`: 3D points and DLTdv residuals from DLT coefficients and clicks.
//!
//! Reads a coefficient CSV and an `xypts` file (any dialect: DLTdv ≤ 8.3, ≥ 8.4, Argus),
//! triangulates every point and frame seen in ≥ 2 cameras with
//! [`nodus_recon::triangulate::triangulate_point`], optionally fills short gaps
//! ([`nodus_recon::gapfill`]), and writes `PREFIXxyzpts.csv` and `PREFIXxyzres.csv` in DLTdv's
//! flat format (`%.6f`, `NaN`). Everything is validated before anything is written.

use std::path::PathBuf;

use anyhow::{Context as _, bail};
use nalgebra::Vector2;
use nodus_recon::camera::ImageConvention;
use nodus_recon::formats::points::{self, Dialect, Residuals, XyzPoints};
use nodus_recon::formats::{Table, coefs, profile};
use nodus_recon::gapfill;
use nodus_recon::triangulate::{self, Mode, TriangulateError};

use super::files::{read_text, write_all_or_nothing};

/// Triangulate clicked points into DLTdv-format xyzpts and xyzres files.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// DLT coefficients: 11 rows × one column per camera, no header.
    #[arg(long, value_name = "COEFS.csv")]
    pub coefs: PathBuf,
    /// Clicks: a DLTdv or Argus xypts file (NaN = not clicked).
    #[arg(long, value_name = "XYPTS.csv")]
    pub xypts: PathBuf,
    /// Image convention shared by the coefficients and the clicks (DLTdv ≤ 7 and Argus:
    /// lower-left-1; DLTdv 8: upper-left-1). Triangulation is unchanged by a convention change
    /// applied to both, so it matters only with --profiles.
    #[arg(long, default_value = "upper-left-1")]
    pub convention: ImageConvention,
    /// `dltdv`: DLTdv's linear least squares (reproduces DLTdv's xyzpts); `optimal`: then refine
    /// the reprojection error.
    #[arg(long, default_value = "optimal")]
    pub mode: Mode,
    /// Fill interior gaps of at most N frames per point with a cubic spline (never
    /// extrapolated); filled frames get NaN residuals. Without it, no gap is filled.
    #[arg(long, value_name = "N")]
    pub max_gap: Option<usize>,
    /// Camera profiles (12-column easyWand/Argus profile.txt, one row per camera, principal
    /// point upper-left-0): undistort the clicks before triangulating.
    #[arg(long, value_name = "PROFILE.txt")]
    pub profiles: Option<PathBuf>,
    /// Output prefix: writes PREFIXxyzpts.csv and PREFIXxyzres.csv.
    #[arg(long, value_name = "PREFIX")]
    pub out: String,
}

/// Runs the subcommand.
///
/// # Errors
/// Unreadable or malformed input (naming file, line and column), a camera-count mismatch, a
/// non-finite click, or an unwritable output. No output file is left behind on error.
pub fn run(args: Args) -> anyhow::Result<()> {
    let coef_text = read_text(&args.coefs, "coefficients")?;
    let xy_text = read_text(&args.xypts, "xypts")?;
    let dlts = coefs::parse_coefs(&coef_text).with_context(|| args.coefs.display().to_string())?;
    let (mut xy, _dialect) =
        points::parse_xypts(&xy_text).with_context(|| args.xypts.display().to_string())?;
    if xy.n_cameras != dlts.len() {
        bail!(
            "{} has {} cameras but {} has coefficients for {}",
            args.xypts.display(),
            xy.n_cameras,
            args.coefs.display(),
            dlts.len()
        );
    }
    if let Some(path) = &args.profiles {
        let text = read_text(path, "camera profiles")?;
        let profiles =
            profile::parse_profiles(&text).with_context(|| path.display().to_string())?;
        if profiles.len() != dlts.len() {
            bail!(
                "{} has {} profiles for {} cameras",
                path.display(),
                profiles.len(),
                dlts.len()
            );
        }
        undistort(&mut xy, &profiles, args.convention)?;
    }
    let frames = xy.frames();
    let n_points = xy.names.len();
    let mut xyz = XyzPoints::new(xy.names.clone(), frames);
    let mut res = Residuals {
        names: xy.names.clone(),
        table: Table::nan(frames, n_points),
    };
    let mut views = vec![None; dlts.len()];
    let (mut done, mut degenerate) = (0usize, 0usize);
    let mut candidates = Vec::new();
    for f in 0..frames {
        for p in 0..n_points {
            xy.views_into(f, p, &mut views);
            match triangulate::triangulate_point(&dlts, &views, args.mode) {
                Ok(t) => {
                    xyz.set(f, p, Some(t.xyz()));
                    res.table.set(f, p, t.residual_px);
                    done += 1;
                    // What the outlier test reads (not the reprojections).
                    candidates.push(triangulate::Triangulation {
                        reprojections: Vec::new(),
                        ..t
                    });
                }
                Err(TriangulateError::TooFewViews { .. }) => {}
                Err(TriangulateError::Degenerate { .. }) => degenerate += 1,
                Err(e) => bail!("frame {}, point {}: {e}", f + 1, xy.names[p]),
            }
        }
    }
    if let Some(max_gap) = args.max_gap {
        let mut all = Vec::new();
        for p in 0..n_points {
            let track: Vec<_> = (0..frames).map(|f| xyz.get(f, p)).collect();
            let filled = gapfill::fill_track(&track, max_gap);
            for (f, x) in filled.points.iter().enumerate() {
                xyz.set(f, p, *x);
            }
            all.extend(filled.provenance);
        }
        eprintln!(
            "gap filling (max {max_gap} frames): interpolated fraction {:.4}",
            gapfill::interpolated_fraction(&all)
        );
    }
    write_all_or_nothing(&[
        (
            PathBuf::from(format!("{}xyzpts.csv", args.out)),
            points::write_xyzpts(&xyz, Dialect::Dltdv83),
        ),
        (
            PathBuf::from(format!("{}xyzres.csv", args.out)),
            points::write_xyzres(&res, Dialect::Dltdv83),
        ),
    ])?;
    // A camera is an outlier when leaving it out lowers the error significantly at the
    // file's own noise (nodus_recon::triangulate::significance).
    let noise = triangulate::significance::estimate_noise_px(&candidates);
    let outliers = noise.map_or(0, |s| {
        let test = triangulate::OutlierTest::at_noise(s);
        candidates.iter().filter(|t| test.is_significant(t)).count()
    });
    eprintln!(
        "triangulated {done} point-frames ({:?} mode); click noise {}; {outliers} have an \
         outlier camera (χ² test, α = {}); {degenerate} degenerate",
        args.mode,
        noise.map_or("unknown".to_owned(), |s| format!("{s:.3} px")),
        triangulate::significance::DEFAULT_ALPHA
    );
    Ok(())
}

/// Undistorts every click in place: convention → upper-left-0 (the profile's) with the
/// profile's image height, undistort, and back.
fn undistort(
    xy: &mut points::XyPoints,
    profiles: &[nodus_recon::distortion::CameraProfile],
    convention: ImageConvention,
) -> anyhow::Result<()> {
    let ul0 = ImageConvention::UpperLeft0;
    for f in 0..xy.frames() {
        for p in 0..xy.names.len() {
            for (c, prof) in profiles.iter().enumerate() {
                let Some(uv) = xy.get(f, p, c) else { continue };
                let h = prof.height_px;
                let ideal: Vector2<f64> = prof
                    .undistort(&convention.convert_point(ul0, h, &uv))
                    .with_context(|| {
                        format!("frame {}, point {}, cam{}", f + 1, xy.names[p], c + 1)
                    })?;
                xy.set(f, p, c, Some(ul0.convert_point(convention, h, &ideal)));
            }
        }
    }
    Ok(())
}
