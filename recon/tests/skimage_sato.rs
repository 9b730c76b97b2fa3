//! The Sato and Frangi ridge filters of `nodus_recon::meso::ridge` against scikit-image's
//! `filters.sato(image, sigmas, black_ridges=True)` and `filters.frangi(image, sigmas,
//! black_ridges=True)` on a deterministic test image (dark lines of several widths, straight,
//! slanted and curved, on a shaded, slightly noisy background).
//!
//! The reference comes from `scripts/skimage_sato.py`, run here with `python3`. Without
//! python3 or scikit-image the test prints why and passes; `NODUS_REQUIRE_SKIMAGE=1` (set by
//! `.ci/run`) makes that a failure.
//!
//! # What must agree, and why not exactly
//! Both compute σ² · max(λ₁, 0) of Gaussian-derivative Hessians with mirrored borders, but
//! scikit-image builds each second derivative from two first-derivative passes at σ/√2,
//! truncated at 8σ/√2 (100σ/√2 for σ ≤ 1), while Nodus samples the second-derivative kernel at
//! σ, truncated at ⌈4σ⌉ and renormalised to be exact on quadratics. The two discretisations
//! of the same continuous operator differ most at the smallest scale (σ = 1 px, where a
//! sampled Gaussian is coarse), by a few percent of the peak response. So the comparison is
//! on the interior (12 px = 4σ_max from the border, where the truncation and mirroring
//! differ), by Pearson correlation ≥ 0.95 (as required) and by the largest difference over the
//! largest reference response, ≤ 0.05 (measured with scikit-image 0.26.0: correlation
//! 0.99999, max 0.021, mean 0.0005 of the peak).

use std::path::PathBuf;
use std::process::Command;

use nodus_recon::meso::{FrangiParams, RidgeImage, frangi, sato};
use rand::{Rng, SeedableRng};

const SIGMAS: [f64; 3] = [1.0, 2.0, 3.0];
const MARGIN: usize = 12;
/// Frangi tolerances, as fractions of the peak (see `frangi_matches_scikit_image`).
const FRANGI_MAX: f64 = 0.06;
const FRANGI_MEAN: f64 = 0.003;

fn test_image() -> RidgeImage {
    let (w, h) = (160usize, 120usize);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(10);
    let mut data = Vec::with_capacity(w * h);
    for r in 0..h {
        for c in 0..w {
            let (x, y) = (c as f64, r as f64);
            let line = |d: f64, s: f64, depth: f64| depth * (-(d / s).powi(2) / 2.0).exp();
            // Background shading, then lines: horizontal (s = 1.5), slanted (s = 2.5),
            // an arc of radius 50 about (80, 130) (s = 1), a short thin branch (s = 0.8).
            let mut v = 0.7 + 0.1 * x / w as f64 + 0.05 * y / h as f64;
            v -= line(y - 30.0, 1.5, 0.4);
            v -= line((0.4 * x - y + 60.0) / (1.0f64 + 0.16).sqrt(), 2.5, 0.3);
            v -= line(
                ((x - 80.0).powi(2) + (y - 130.0).powi(2)).sqrt() - 50.0,
                1.0,
                0.35,
            );
            if x > 100.0 {
                v -= line(y - 0.5 * x + 10.0, 0.8, 0.25);
            }
            v += 0.01 * (rng.random::<f64>() - 0.5);
            data.push(v);
        }
    }
    RidgeImage::new(w, h, data).unwrap()
}

/// Runs the script; `Err(why)` if python3 or scikit-image is missing.
fn reference(img: &RidgeImage, filter: &str) -> Result<Vec<f64>, String> {
    let dir = std::env::temp_dir().join(format!("nodus-skimage-{filter}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let (src, dst) = (dir.join("in.txt"), dir.join("out.txt"));
    let mut text = format!("{} {}\n", img.width, img.height);
    for row in img.data.chunks(img.width) {
        let line: Vec<String> = row.iter().map(|v| format!("{v:?}")).collect();
        text.push_str(&line.join(" "));
        text.push('\n');
    }
    std::fs::write(&src, text).map_err(|e| e.to_string())?;
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scripts/skimage_sato.py");
    let sigmas: Vec<String> = SIGMAS.iter().map(|s| s.to_string()).collect();
    let out = Command::new("python3")
        .arg(&script)
        .arg(&src)
        .arg(&dst)
        .arg(sigmas.join(","))
        .arg(filter)
        .output()
        .map_err(|e| format!("python3: {e}"))?;
    if !out.status.success() {
        return Err(String::from_utf8_lossy(&out.stderr).trim().to_owned());
    }
    eprintln!("{}", String::from_utf8_lossy(&out.stdout).trim());
    let text = std::fs::read_to_string(&dst).map_err(|e| e.to_string())?;
    let _ = std::fs::remove_dir_all(&dir);
    let mut lines = text.lines();
    let size: Vec<usize> = lines
        .next()
        .unwrap()
        .split_whitespace()
        .map(|t| t.parse().unwrap())
        .collect();
    assert_eq!(size, vec![img.width, img.height]);
    Ok(lines
        .flat_map(|l| l.split_whitespace().map(|t| t.parse::<f64>().unwrap()))
        .collect())
}

/// The reference of `filter`, or `None` (after saying why) when scikit-image is unavailable
/// and not required.
fn reference_or_skip(img: &RidgeImage, filter: &str) -> Option<Vec<f64>> {
    match reference(img, filter) {
        Ok(v) => Some(v),
        Err(why) => {
            if std::env::var("NODUS_REQUIRE_SKIMAGE").is_ok_and(|v| v == "1") {
                panic!("scikit-image comparison required but unavailable: {why}");
            }
            eprintln!("SKIPPED scikit-image comparison: {why}");
            None
        }
    }
}

/// Over the interior (`MARGIN` px from the border): Pearson correlation, largest and mean
/// |ours − theirs| over the largest reference value, and that peak.
fn agreement(ours: &[f64], theirs: &[f64], w: usize, h: usize) -> (f64, f64, f64, f64) {
    assert_eq!(theirs.len(), ours.len());
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for r in MARGIN..h - MARGIN {
        for c in MARGIN..w - MARGIN {
            a.push(ours[r * w + c]);
            b.push(theirs[r * w + c]);
        }
    }
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(&b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    let corr = sab / (saa * sbb).sqrt();
    let peak = b.iter().copied().fold(0.0, f64::max);
    let max_err = a
        .iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
        / peak;
    let mean_err = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).sum::<f64>() / n / peak;
    (corr, max_err, mean_err, peak)
}

#[test]
fn sato_matches_scikit_image() {
    let img = test_image();
    let Some(theirs) = reference_or_skip(&img, "sato") else {
        return;
    };
    let ours = sato(&img, &SIGMAS).unwrap();
    let (w, h) = (img.width, img.height);
    let (corr, max_err, mean_err, peak) = agreement(&ours, &theirs, w, h);
    eprintln!(
        "sato vs scikit-image, interior {}×{}: correlation {corr:.6}, max |Δ|/peak {max_err:.4}, \
         mean |Δ|/peak {mean_err:.5}, peak {peak:.4}",
        w - 2 * MARGIN,
        h - 2 * MARGIN
    );
    assert!(corr >= 0.95, "correlation {corr}");
    assert!(max_err <= 0.05, "max error {max_err} of the peak");
}

/// Frangi with scikit-image's defaults (β = 0.5, γ = half the largest S at the first scale).
///
/// Tolerance: the Hessians differ as in the Sato comparison (up to ~2 % of the peak, at σ =
/// 1 px), and F passes them through two exponentials whose slopes are bounded: ∂F/∂R_B ≤
/// e^{−½}/β ≈ 1.2 (at R_B = β) and S·∂F/∂S ≤ 2/e ≈ 0.74, so F may differ by a few % of its
/// peak where R_B ≈ β or S ≈ γ, and by far less elsewhere. Required: correlation ≥ 0.95 (as
/// for Sato), largest |Δ| ≤ 6 % and mean |Δ| ≤ 0.3 % of the peak (measured with
/// scikit-image 0.26.0: correlation 0.99994, max 0.023, mean 0.0004 of the peak).
#[test]
fn frangi_matches_scikit_image() {
    let img = test_image();
    let Some(theirs) = reference_or_skip(&img, "frangi") else {
        return;
    };
    let ours = frangi(&img, &SIGMAS, &FrangiParams::default()).unwrap();
    let (w, h) = (img.width, img.height);
    let (corr, max_err, mean_err, peak) = agreement(&ours, &theirs, w, h);
    eprintln!(
        "frangi vs scikit-image, interior {}×{}: correlation {corr:.6}, max |Δ|/peak {max_err:.4}, \
         mean |Δ|/peak {mean_err:.5}, peak {peak:.4}",
        w - 2 * MARGIN,
        h - 2 * MARGIN
    );
    assert!(corr >= 0.95, "correlation {corr}");
    assert!(max_err <= FRANGI_MAX, "max error {max_err} of the peak");
    assert!(mean_err <= FRANGI_MEAN, "mean error {mean_err} of the peak");
}
