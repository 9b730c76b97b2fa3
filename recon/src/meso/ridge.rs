//! Multi-scale Hessian ridge filter for dark, minimum-intensity ridges (wing veins in a
//! back-lit top-down image): Sato et al.'s (1998) tubeness in 2-D, scale-normalised.
//!
//! # Model
//! For each scale σ (px) the Hessian of the Gaussian-smoothed image I_σ = G_σ ∗ I is
//!
//! ```text
//! H_σ = [ ∂²I_σ/∂r²   ∂²I_σ/∂r∂c ]       (r rows, c columns, px⁻² · intensity)
//!       [ ∂²I_σ/∂r∂c  ∂²I_σ/∂c²  ]
//! ```
//!
//! with eigenvalues λ₁ ≥ λ₂. Across a dark line the intensity has a minimum, so the second
//! derivative across it is large and positive (λ₁ > 0) while along it it is ≈ 0. The
//! response at one scale and the multi-scale filter are
//!
//! ```text
//! T_σ = σ² · max(λ₁, 0)           V = max_σ T_σ
//! ```
//!
//! σ² is Lindeberg's γ = 1 normalisation for second derivatives: a line of Gaussian profile
//! of width s gives the peak T_σ ∝ σ² s / (s² + σ²)^{3/2}, largest at σ ≈ s·√2, so the best scale
//! follows the vein width. This is the definition scikit-image's `filters.sato(…,
//! black_ridges=True)` uses (the geometric mean of all eigenvalues but the smallest, clipped at
//! 0, times σ², in 2-D only λ₁), which is the reference of the CI comparison.
//!
//! # Frangi vesselness ([`frangi`])
//! The same Hessians, combined as Frangi et al. (1998) do in 2-D, in the form of
//! scikit-image's `filters.frangi(…, black_ridges=True)` (its reference in the CI comparison).
//! With the eigenvalues ordered by magnitude, |λ_a| ≤ |λ_b|, at each scale σ:
//!
//! ```text
//! F_σ  = 0                         if λ_b ≤ 0 (a dark ridge has λ_b > 0 across it)
//! R_B  = |λ_a| / λ_b               (blobness: 0 on a line, 1 on a blob)
//! S    = √(λ_a² + λ_b²)            (structureness: 0 on flat background)
//! F_σ  = exp(−R_B² / 2β²) · (1 − exp(−S² / 2γ²))          F = max_σ F_σ ∈ [0, 1)
//! ```
//!
//! scikit-image gets the zero for λ_b ≤ 0 by clipping λ_b to 10⁻¹⁰, which makes R_B huge
//! unless λ_a is itself below ~10⁻¹¹: on the crest of a perfectly straight *bright* line
//! (λ_a = 0 exactly) it answers ≈ 1. Here the case is explicit (Frangi et al.'s definition),
//! so the two agree except on such noise-free bright lines.
//!
//! Parameters: β = 0.5 (Frangi's and scikit-image's default) and γ; when γ is not given it is
//! half the largest S over the image at the **first** scale, and that value is kept for every
//! further scale (scikit-image's rule; Frangi suggests half the largest Hessian norm). Unlike
//! [`sato`], the Hessian is not scale-normalised (as in scikit-image): R_B does not depend on
//! the normalisation, and S only enters through S/γ. F is dimensionless; veins are dark
//! ("black ridges").
//!
//! # Gaussian derivatives
//! Separable convolution with sampled kernels on [−R, R], R = ⌈4σ⌉ px (the Gaussian beyond
//! 4σ holds 6·10⁻⁵ of its mass), each normalised so that it is exact on low-order
//! polynomials, whatever σ (sampling a Gaussian of small σ otherwise loses mass and moments):
//!
//! ```text
//! g₀(x) ∝ e^{−x²/2σ²},                 Σ g₀ = 1
//! g₁(x) ∝ −x/σ² · g₀(x),               Σ x g₁ = −1       (so g₁ ∗ x = 1)
//! g₂(x) ∝ (x²/σ⁴ − 1/σ²) · g₀(x) − m g₀, Σ g₂ = 0, ½ Σ x² g₂ = 1 (so g₂ ∗ 1 = 0, g₂ ∗ x²/2 = 1)
//! ```
//!
//! Out-of-image samples are mirrored about the border between pixels (… c b a | a b c …, the
//! `reflect` mode of SciPy and scikit-image). Hand-written: the Rust image crates either lack
//! Gaussian derivative filters (`image`, `imageproc`) or Hessian eigen-filters in f64, and the
//! filter is a few dozen lines.
//!
//! # References
//! - Sato, Nakajima, Shiraga et al. (1998), *Three-dimensional multi-scale line filter for
//!   segmentation and visualization of curvilinear structures in medical images*, Medical
//!   Image Analysis 2(2):143–168.
//! - Lindeberg (1998), *Edge detection and ridge detection with automatic scale selection*,
//!   IJCV 30(2):117–156.
//! - Frangi, Niessen, Vincken & Viergever (1998), *Multiscale vessel enhancement filtering*,
//!   MICCAI 1998, LNCS 1496:130–137 (the same Hessian eigenvalues, the combination of
//!   [`frangi`]).

use super::MesoError;

/// A single-channel f64 image, row-major, row 0 at the top (intensity in any unit; veins
/// darker than the membrane).
#[derive(Debug, Clone, PartialEq)]
pub struct RidgeImage {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f64>,
}

impl RidgeImage {
    /// An image from row-major samples.
    ///
    /// # Errors
    /// [`MesoError::Invalid`] if `data` is not `width · height` finite values or the image is
    /// empty.
    pub fn new(width: usize, height: usize, data: Vec<f64>) -> Result<Self, MesoError> {
        if width == 0 || height == 0 || data.len() != width * height {
            return Err(MesoError::Invalid {
                field: "image",
                reason: format!("{} samples for a {width} × {height} image", data.len()),
            });
        }
        if data.iter().any(|v| !v.is_finite()) {
            return Err(MesoError::Invalid {
                field: "image",
                reason: "samples must be finite".into(),
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Luminance in [0, 1] of a PNG (gray, gray+alpha, RGB or RGBA at 8 or 16 bits; RGB as
    /// Rec. 709 luma 0.2126 R + 0.7152 G + 0.0722 B; alpha ignored).
    ///
    /// # Errors
    /// [`MesoError::Png`] if the bytes are not a PNG.
    pub fn from_png(bytes: &[u8]) -> Result<Self, MesoError> {
        let (buf, info) = super::image::decode_png(bytes, true)?;
        let channels = info.color_type.samples();
        let (w, h) = (info.width as usize, info.height as usize);
        let samples: Vec<f64> = match info.bit_depth {
            png::BitDepth::Sixteen => buf[..w * h * channels * 2]
                .chunks_exact(2)
                .map(|b| f64::from(u16::from_be_bytes([b[0], b[1]])) / 65535.0)
                .collect(),
            _ => buf[..w * h * channels]
                .iter()
                .map(|&b| f64::from(b) / 255.0)
                .collect(),
        };
        let data = samples
            .chunks_exact(channels)
            .map(|px| match channels {
                1 | 2 => px[0],
                _ => 0.2126 * px[0] + 0.7152 * px[1] + 0.0722 * px[2],
            })
            .collect();
        Self::new(w, h, data)
    }

    /// The sample at (column, row).
    pub fn get(&self, col: usize, row: usize) -> f64 {
        self.data[row * self.width + col]
    }
}

/// The sampled, normalised Gaussian derivative kernel of `order` 0, 1 or 2 at scale `sigma`
/// (px), on offsets −R … R with R = ⌈4σ⌉ (module docs).
///
/// # Panics
/// For `order` > 2 or a non-positive σ.
pub fn gaussian_kernel(sigma: f64, order: usize) -> Vec<f64> {
    assert!(sigma > 0.0 && order <= 2, "σ > 0 and order ≤ 2");
    let r = (4.0 * sigma).ceil() as i64;
    let xs: Vec<f64> = (-r..=r).map(|i| i as f64).collect();
    let s2 = sigma * sigma;
    let g: Vec<f64> = xs.iter().map(|x| (-x * x / (2.0 * s2)).exp()).collect();
    let total: f64 = g.iter().sum();
    let g: Vec<f64> = g.iter().map(|v| v / total).collect();
    match order {
        0 => g,
        1 => {
            let k: Vec<f64> = xs.iter().zip(&g).map(|(x, g)| -x / s2 * g).collect();
            let m: f64 = xs.iter().zip(&k).map(|(x, k)| x * k).sum();
            k.iter().map(|k| k / -m).collect()
        }
        _ => {
            let k: Vec<f64> = xs
                .iter()
                .zip(&g)
                .map(|(x, g)| (x * x / (s2 * s2) - 1.0 / s2) * g)
                .collect();
            let sum: f64 = k.iter().sum();
            let k: Vec<f64> = k.iter().zip(&g).map(|(k, g)| k - sum * g).collect();
            let m: f64 = xs.iter().zip(&k).map(|(x, k)| x * x * k).sum::<f64>() / 2.0;
            k.iter().map(|k| k / m).collect()
        }
    }
}

/// Mirror index (half-sample symmetric, period 2n) of i into 0 … n−1.
fn reflect(i: i64, n: usize) -> usize {
    let n = n as i64;
    let p = i.rem_euclid(2 * n);
    (if p < n { p } else { 2 * n - 1 - p }) as usize
}

/// Convolution along rows (`along_columns` false: each row filtered over its columns) or
/// columns, with a symmetric-offset kernel k[j] at offset j − R: out(x) = Σ_j k[j] f(x − (j − R)).
fn convolve(img: &[f64], w: usize, h: usize, k: &[f64], along_columns: bool) -> Vec<f64> {
    let r = (k.len() / 2) as i64;
    let mut out = vec![0.0; w * h];
    for row in 0..h {
        for col in 0..w {
            let mut s = 0.0;
            for (j, kj) in k.iter().enumerate() {
                let off = j as i64 - r;
                let (c, rr) = if along_columns {
                    (col, reflect(row as i64 - off, h))
                } else {
                    (reflect(col as i64 - off, w), row)
                };
                s += kj * img[rr * w + c];
            }
            out[row * w + col] = s;
        }
    }
    out
}

/// The Hessian (H_rr, H_rc, H_cc) of the image smoothed at σ (px⁻² · intensity).
pub fn hessian(image: &RidgeImage, sigma: f64) -> [Vec<f64>; 3] {
    let (w, h) = (image.width, image.height);
    let [g0, g1, g2] = [0, 1, 2].map(|o| gaussian_kernel(sigma, o));
    // "along_columns = true" differentiates along r (down a column).
    let sep = |kr: &[f64], kc: &[f64]| {
        let t = convolve(&image.data, w, h, kc, false);
        convolve(&t, w, h, kr, true)
    };
    [sep(&g2, &g0), sep(&g1, &g1), sep(&g0, &g2)]
}

/// Sato tubeness of dark ridges, V = max over `sigmas` of σ² · max(λ₁, 0) (module docs).
///
/// # Errors
/// [`MesoError::Invalid`] for no scales or a non-positive or non-finite one.
pub fn sato(image: &RidgeImage, sigmas: &[f64]) -> Result<Vec<f64>, MesoError> {
    if sigmas.is_empty() || sigmas.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(MesoError::Invalid {
            field: "sigmas",
            reason: "need at least one positive, finite scale (px)".into(),
        });
    }
    let mut best = vec![0.0f64; image.data.len()];
    for &sigma in sigmas {
        let [hrr, hrc, hcc] = hessian(image, sigma);
        for i in 0..best.len() {
            let mean = (hrr[i] + hcc[i]) / 2.0;
            let half = (hrr[i] - hcc[i]) / 2.0;
            let l1 = mean + (half * half + hrc[i] * hrc[i]).sqrt();
            best[i] = best[i].max(sigma * sigma * l1.max(0.0));
        }
    }
    Ok(best)
}

/// Parameters of [`frangi`] (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrangiParams {
    /// Blobness sensitivity β (> 0); 0.5 by default.
    pub beta: f64,
    /// Structureness sensitivity γ (> 0, intensity · px⁻²); `None`: half the largest S at the
    /// first scale.
    pub gamma: Option<f64>,
}

impl Default for FrangiParams {
    fn default() -> Self {
        Self {
            beta: 0.5,
            gamma: None,
        }
    }
}

/// Frangi vesselness of dark ridges, F = max over `sigmas` of F_σ (module docs), in [0, 1).
///
/// # Errors
/// [`MesoError::Invalid`] for no scales or a non-positive or non-finite one (`sigmas`), or a
/// non-positive β or γ (`beta`, `gamma`).
pub fn frangi(
    image: &RidgeImage,
    sigmas: &[f64],
    params: &FrangiParams,
) -> Result<Vec<f64>, MesoError> {
    if sigmas.is_empty() || sigmas.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(MesoError::Invalid {
            field: "sigmas",
            reason: "need at least one positive, finite scale (px)".into(),
        });
    }
    if !(params.beta.is_finite() && params.beta > 0.0) {
        return Err(MesoError::Invalid {
            field: "beta",
            reason: "must be positive".into(),
        });
    }
    if params.gamma.is_some_and(|g| !(g.is_finite() && g > 0.0)) {
        return Err(MesoError::Invalid {
            field: "gamma",
            reason: "must be positive".into(),
        });
    }
    let mut gamma = params.gamma;
    let two_beta2 = 2.0 * params.beta * params.beta;
    let mut best = vec![0.0f64; image.data.len()];
    for &sigma in sigmas {
        let [hrr, hrc, hcc] = hessian(image, sigma);
        let eig: Vec<(f64, f64)> = (0..best.len())
            .map(|i| {
                let mean = (hrr[i] + hcc[i]) / 2.0;
                let half = (hrr[i] - hcc[i]) / 2.0;
                let r = (half * half + hrc[i] * hrc[i]).sqrt();
                let (p, q) = (mean + r, mean - r);
                if p.abs() <= q.abs() { (p, q) } else { (q, p) }
            })
            .collect();
        let g = *gamma.get_or_insert_with(|| {
            let s_max = eig
                .iter()
                .map(|(a, b)| (a * a + b * b).sqrt())
                .fold(0.0f64, f64::max);
            if s_max > 0.0 { s_max / 2.0 } else { 1.0 }
        });
        let two_gamma2 = 2.0 * g * g;
        for (b, &(la, lb)) in best.iter_mut().zip(&eig) {
            if lb <= 0.0 {
                continue; // not a dark ridge (module docs)
            }
            let rb = la.abs() / lb;
            let s2 = la * la + lb * lb;
            let v = (-rb * rb / two_beta2).exp() * (1.0 - (-s2 / two_gamma2).exp());
            *b = b.max(v);
        }
    }
    Ok(best)
}
