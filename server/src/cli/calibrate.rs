//! `nodus calibrate`: DLT coefficients and a calibration report from a calibration object.
//!
//! Reads the rig (header row, then X,Y,Z in mm) and its clicks (DLTcal-style `cam1_X,cam1_Y,…`,
//! one row per rig point, NaN = not seen), calls [`nodus_recon::calibrate::calibrate`], and
//! writes the coefficients (11 rows × cameras, no header) and the report (JSON). Nothing is
//! written unless everything succeeds.

use std::path::PathBuf;

use anyhow::Context as _;
use nodus_recon::calibrate::{self, Solver};
use nodus_recon::formats::{coefs, rig};

use super::files::{read_text, write_all_or_nothing};

/// Calibrate DLT cameras from known 3D points and their clicks.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Calibration object: a header row, then X,Y,Z per point (mm).
    #[arg(long, value_name = "RIG.csv")]
    pub rig: PathBuf,
    /// Clicks of the rig points: header cam1_X,cam1_Y,cam2_X,…, one row per rig point, NaN where
    /// a camera did not see it (px).
    #[arg(long, value_name = "CAL_XYPTS.csv")]
    pub points: PathBuf,
    /// `normalized`: Hartley-normalized DLT refined by Levenberg–Marquardt; `dltdv`: DLTdv's
    /// unnormalized linear least squares (for exact reproduction).
    #[arg(long, default_value = "normalized")]
    pub solver: Solver,
    /// Where to write the DLT coefficients (11 rows × cameras, no header).
    #[arg(long, value_name = "COEFS.csv")]
    pub out: PathBuf,
    /// Where to write the calibration report (JSON).
    #[arg(long, value_name = "REPORT.json")]
    pub report: PathBuf,
}

/// Runs the subcommand.
///
/// # Errors
/// Unreadable or malformed input (naming file, line and column), a calibration refused by
/// recon (naming the camera and the reason), or an unwritable output.
pub fn run(args: Args) -> anyhow::Result<()> {
    let rig_text = read_text(&args.rig, "rig")?;
    let points_text = read_text(&args.points, "calibration points")?;
    let rig = rig::parse_rig(&rig_text).with_context(|| args.rig.display().to_string())?;
    let points = rig::parse_calibration_points(&points_text)
        .with_context(|| args.points.display().to_string())?;
    let cal = calibrate::calibrate(&rig, &points, args.solver).context("calibration refused")?;
    let report = serde_json::to_string_pretty(&cal.report).context("serializing the report")?;
    write_all_or_nothing(&[
        (args.out.clone(), coefs::write_coefs(&cal.cameras)),
        (args.report.clone(), report + "\n"),
    ])?;
    for c in &cal.report.cameras {
        eprintln!(
            "cam{}: {} points, DLTdv residual {:.3} px, mean reprojection {:.3} px",
            c.camera + 1,
            c.points_used,
            c.dltdv_residual_px,
            c.mean_reprojection_px
        );
    }
    let r = &cal.report.rig;
    eprintln!(
        "rig: {} points, 3D discrepancy {:.4} ± {:.4} mm (max {:.4})",
        r.points_used, r.mean_mm, r.sd_mm, r.max_mm
    );
    Ok(())
}
