//! Sub-pixel centres of ink dots (issue 22, item 1).
//!
//! # Model
//! A marker is a dark ink dot, 1–6 px across, on a back-lit scene whose local background is
//! the plain background or a translucent membrane (darker), possibly with a membrane edge
//! crossing the neighbourhood. With I the image (intensity in [0, 1]) around the guess:
//!
//! 1. **Background** B = I • K, the grey-scale morphological *closing* of I by a square K of
//!    2h + 1 px, h = ⌈d_max/2⌉ + 1 (d_max: [`DotOptions::max_diameter_px`]): a dilation (max
//!    over K) then an erosion (min over K). A dark blob narrower than K (a dot) is filled in,
//!    also where it straddles a straight membrane edge; edges and the membrane itself are
//!    kept. (Dark strips narrower than K, a nearly edge-on membrane or a vein, are filled in
//!    too and then look like dots: they are refused by size, step 7, when they cross the
//!    whole window.)
//! 2. **Relative darkness** R = 1 − I/B − median(1 − I/B) (the median removes the closing's
//!    upward bias on noise: a max of noise, then a min). The scene is back-lit and composited by
//!    transmittance ([`crate::raster::Canvas`]): a dot of opacity α covering a fraction a of
//!    a pixel leaves I = B·(1 − α·a), so R = α·a whatever the background's brightness, and
//!    a dot across a membrane edge is weighted evenly on both sides.
//! 3. **Smoothing** R_s = R ∗ b₅, b₅ = [1 4 6 4 1]/16 ⊗ [1 4 6 4 1]/16 (a binomial ≈ Gaussian
//!    of σ = 1 px, noise gain 70/256 = 0.273): it preserves a blob's centroid and keeps the
//!    noise's extremes from making peaks.
//! 4. **Noise** σ = 1.4826 · median|I(x+1, y) − I(x, y)| / √2 over the neighbourhood (the MAD
//!    of neighbour differences; robust to the dots and edges, which are few pixels), floored
//!    at [`NOISE_FLOOR`]; σ_s = 0.273 σ / median(B).
//! 5. **Candidates**: local maxima of R_s with SNR = R_s(peak)/σ_s ≥
//!    [`DotOptions::min_snr`] whose peak lies within the search radius of the guess.
//! 6. **Centre**: the grey-value weighted centroid c = Σ w(x)·x / Σ w(x),
//!    w = max(R_s − 2σ_s, 0), over the pixels within r_c = d_max/2 + 2 px of c that are
//!    nearer this peak than any other significant peak (so a neighbour dot does not pull
//!    it), iterated from the integer peak ([`CENTROID_ITERATIONS`] times, so the window sits
//!    on the dot). Optionally ([`DotOptions::gaussian_fit`]) refined by a least-squares fit
//!    of R_s ≈ A·exp(−|x − c|²/(2s²)) (Gauss–Newton on A and c, s by a 1D step).
//! 7. **Measures**: contrast C = max R within 1.5 px of c (the Weber contrast of the darkest
//!    pixel, so a dot on a membrane has the same contrast as on the background); equivalent
//!    diameter d = 2√(Σ_{R_s>2σ_s} R_s / (π·max R_s)) − 2 px (the smoothing widens a blob by
//!    about 2 px). Candidates with C < [`DotOptions::min_contrast`] or d > 1.5·d_max are not
//!    dots.
//! 8. **Refusal**: no candidate → [`DotError::NoDot`]; a second candidate whose contrast is
//!    at least [`DotOptions::rival_ratio`] of the best one's → [`DotError::Ambiguous`]
//!    (two dots compete: a wrong point is worse than a missing one).
//! 9. **Confidence** = min(1, SNR/(3·SNR_min)) · (1 − C₂/C₁), C₂ the rival's contrast (0 if
//!    none): 1 for a clear, isolated dot, falling with noise and with competition.
//!
//! Motion blur smears a dot along its path during the shutter; the centroid is then the dot's
//! mean position over the exposure (its position at mid-exposure for uniform motion).
//!
//! # Accuracy (measured, `track/tests.rs`)
//! - Isolated dots (`mod dot`: 1.2–5 px across, opacity 0.3–0.9, on background, membrane
//!   and next to a membrane edge, 8-bit, guess 1.5 px off): RMS 0.02 px noise-free (0.018 px
//!   with the Gaussian fit); 0.19–0.25 px with σ = 0.02 noise (5 grey levels), ~7 % of the
//!   faintest refused. Issue 22's targets: 0.15 and 0.3 px.
//! - Rendered trials (`mod rendered_dots`: every view an operator sees with no other dot
//!   within 8 px, guess = truth + N(0, 0.5²) px): noise-free, 0.12 px RMS over the 96 % of
//!   dots found within 1 px; the other 4.6 % are *blunders* where a body or wing outline
//!   crosses the dot and its concave corner fills in under the closing (max 5.5 px). With
//!   σ = 0.02 noise, a 0.1 ms shutter and 30 % vignetting: 0.46 px RMS within 1 px, 9.5 %
//!   blunders (a second recipe, 0.8 mm dots of opacity 0.6: 0.41 px, 5.6 %): the noisy
//!   target (0.3 px) is **not met** on rendered trials. Not yet measured why the trial is
//!   worse than the isolated scenes at the same σ (candidates: blurred dots on the
//!   membrane have half the contrast of the isolated ones; vignetting lowers the light).
//!
//! # Units
//! Pixel coordinates in px, 0-based pixel centres ([`super::image`]); intensities, contrast
//! and σ dimensionless (fractions of white).
//!
//! # References
//! - Koehler et al. (2012), "High-speed photogrammetry": rig markers "refined with sub-pixel
//!   accuracy based on the neighboring gray values".
//! - Soille (2003), *Morphological Image Analysis*, 2nd ed., §4.4 (top-hats).
//! - Shortis, Clarke & Short (1994), A comparison of some techniques for the subpixel location
//!   of discrete target images, Proc. SPIE 2350 (centroid with threshold, Gaussian fit).
//! - docs/method.md, "Marker tracking".

use nalgebra::{Matrix3, Vector2, Vector3};

use super::image::GrayPixels;

/// Lowest noise σ assumed (a quarter of an 8-bit step), so that a noise-free image gives a
/// finite signal-to-noise ratio.
pub const NOISE_FLOOR: f64 = 0.25 / 255.0;
/// Centroid iterations from the integer peak; the shift after the third is < 0.01 px on the
/// tested dots.
pub const CENTROID_ITERATIONS: usize = 4;
/// Standard deviation of the 5 × 5 binomial smoothing's output for unit white noise:
/// Σk² = 70/256 per axis, so √(70/256)² = 0.273.
const SMOOTHING_NOISE_GAIN: f64 = 70.0 / 256.0;

/// How dots are looked for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DotOptions {
    /// Largest dot diameter expected (motion blur included), px. Sets the background
    /// filter's width.
    pub max_diameter_px: f64,
    /// Smallest Weber contrast 1 − I/B of a dot.
    pub min_contrast: f64,
    /// Smallest signal-to-noise ratio of a dot.
    pub min_snr: f64,
    /// A second dot with at least this fraction of the best one's contrast makes the search
    /// ambiguous.
    pub rival_ratio: f64,
    /// Refine the centroid by a 2D Gaussian fit.
    pub gaussian_fit: bool,
}

impl Default for DotOptions {
    /// 6 px dots (issue 22), contrast ≥ 0.08, SNR ≥ 8, rivals at half the contrast, centroid
    /// only.
    fn default() -> Self {
        Self {
            max_diameter_px: 6.0,
            min_contrast: 0.08,
            min_snr: 8.0,
            rival_ratio: 0.5,
            gaussian_fit: false,
        }
    }
}

/// One dark blob found near the guess.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Sub-pixel centre, px.
    pub centre_px: Vector2<f64>,
    /// Weber contrast 1 − I/B at the darkest pixel.
    pub contrast: f64,
    /// R_s(peak)/σ_s.
    pub snr: f64,
    /// Equivalent diameter, px.
    pub diameter_px: f64,
}

/// The dot found near a guess.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dot {
    /// Sub-pixel centre, px.
    pub centre_px: Vector2<f64>,
    /// Weber contrast 1 − I/B at the darkest pixel.
    pub contrast: f64,
    /// R_s(peak)/σ_s.
    pub snr: f64,
    /// Equivalent diameter, px.
    pub diameter_px: f64,
    /// In [0, 1] (module docs, step 9).
    pub confidence: f64,
}

/// Why no dot centre is returned.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum DotError {
    /// Nothing dark enough, small enough and clear enough of the noise near the guess.
    #[error("no dot within the search radius")]
    NoDot,
    /// Two dots of similar contrast compete.
    #[error(
        "two dots compete, at ({:.2}, {:.2}) and ({:.2}, {:.2}) px (contrast ratio {ratio:.2})",
        first_px[0], first_px[1], second_px[0], second_px[1]
    )]
    Ambiguous {
        /// The stronger dot's centre, px.
        first_px: [f64; 2],
        /// The rival's centre, px.
        second_px: [f64; 2],
        /// Rival contrast / best contrast.
        ratio: f64,
    },
    /// The guess is not finite or the search disc misses the image.
    #[error("the search disc lies outside the image")]
    OutsideImage,
}

/// The dot nearest in contrast to being unique within `radius_px` of `guess` (module docs).
///
/// # Units
/// `guess` and `radius_px` in px (0-based pixel centres).
///
/// # Errors
/// [`DotError::NoDot`], [`DotError::Ambiguous`], [`DotError::OutsideImage`].
pub fn find_dot(
    image: &impl GrayPixels,
    guess: Vector2<f64>,
    radius_px: f64,
    opts: &DotOptions,
) -> Result<Dot, DotError> {
    let cands = dot_candidates(image, guess, radius_px, opts)?;
    let Some(best) = cands.first() else {
        return Err(DotError::NoDot);
    };
    let rival = cands.get(1).map_or(0.0, |c| c.contrast / best.contrast);
    if rival >= opts.rival_ratio {
        return Err(DotError::Ambiguous {
            first_px: best.centre_px.into(),
            second_px: cands[1].centre_px.into(),
            ratio: rival,
        });
    }
    Ok(Dot {
        centre_px: best.centre_px,
        contrast: best.contrast,
        snr: best.snr,
        diameter_px: best.diameter_px,
        confidence: (best.snr / (3.0 * opts.min_snr)).min(1.0) * (1.0 - rival),
    })
}

/// Every dot (module docs, steps 1–7) whose peak lies within `radius_px` of `guess`, by
/// decreasing contrast.
///
/// # Units
/// As [`find_dot`].
///
/// # Errors
/// [`DotError::OutsideImage`].
pub fn dot_candidates(
    image: &impl GrayPixels,
    guess: Vector2<f64>,
    radius_px: f64,
    opts: &DotOptions,
) -> Result<Vec<Candidate>, DotError> {
    let (w, h) = (image.width() as f64, image.height() as f64);
    if !(guess.x.is_finite() && guess.y.is_finite() && radius_px.is_finite())
        || guess.x + radius_px < -0.5
        || guess.y + radius_px < -0.5
        || guess.x - radius_px > w - 0.5
        || guess.y - radius_px > h - 0.5
    {
        return Err(DotError::OutsideImage);
    }
    let half = (opts.max_diameter_px / 2.0).ceil() as i64 + 1;
    let rc = opts.max_diameter_px / 2.0 + 2.0;
    let margin = (radius_px + rc).ceil() as i64 + 2 * half + 3;
    let p = Patch::read(image, guess, margin);
    if p.w < 3 || p.h < 3 {
        return Ok(Vec::new());
    }
    let sigma = p.noise_sigma();
    let closed = square_closing(&p.data, p.w, p.h, half as usize);
    // Relative darkness 1 − I/B: α·coverage for a dot composited by transmittance.
    let mut dark_raw: Vec<f32> = closed
        .iter()
        .zip(&p.data)
        .map(|(b, i)| if *b > 0.0 { 1.0 - i / b } else { 0.0 })
        .collect();
    // The closing of a noisy image lies above its mean (a max of noise, then a min): remove
    // that offset, the median darkness of the patch (mostly background).
    let offset = median(&dark_raw);
    dark_raw.iter_mut().for_each(|d| *d -= offset);
    let dark_s = binomial5(&dark_raw, p.w, p.h);
    // Noise of the relative darkness: σ over the patch's median background.
    let b_med = f64::from(median(&closed)).max(1e-3);
    let sigma_s = SMOOTHING_NOISE_GAIN * sigma / b_med;

    // Every significant peak of the patch (those outside the search disc too: they bound
    // the centroid windows of those inside).
    let mut peaks: Vec<(Vector2<f64>, f64)> = Vec::new();
    for y in 1..p.h - 1 {
        for x in 1..p.w - 1 {
            let i = y * p.w + x;
            let s = dark_s[i];
            let snr = f64::from(s) / sigma_s;
            if s <= 0.0 || snr < opts.min_snr {
                continue;
            }
            // A local maximum; plateaus keep their first pixel in raster order.
            let is_max = (-1i64..=1).all(|dy| {
                (-1i64..=1).all(|dx| {
                    let j = ((y as i64 + dy) as usize) * p.w + (x as i64 + dx) as usize;
                    j == i || (if j < i { s > dark_s[j] } else { s >= dark_s[j] })
                })
            });
            if is_max {
                let q = Vector2::new((p.x0 + x as i64) as f64, (p.y0 + y as i64) as f64);
                peaks.push((q, snr));
            }
        }
    }
    let tau = (2.0 * sigma_s) as f32;
    let mut out: Vec<Candidate> = Vec::new();
    for (k, &(q, snr)) in peaks.iter().enumerate() {
        if (q - guess).norm() > radius_px {
            continue;
        }
        let others: Vec<Vector2<f64>> = peaks
            .iter()
            .enumerate()
            .filter(|&(j, o)| j != k && (o.0 - q).norm() < 2.0 * rc)
            .map(|(_, o)| o.0)
            .collect();
        let Some(c) = p.measure(&dark_s, &dark_raw, q, &others, rc, tau, opts) else {
            continue;
        };
        if c.contrast < opts.min_contrast || c.diameter_px > 1.5 * opts.max_diameter_px {
            continue;
        }
        out.push(Candidate { snr, ..c });
    }
    // Two maxima of one (blurred) dot converge on one centre: keep the stronger.
    out.sort_by(|a, b| b.contrast.total_cmp(&a.contrast));
    let mut kept: Vec<Candidate> = Vec::with_capacity(out.len());
    for c in out {
        if !kept
            .iter()
            .any(|k| (k.centre_px - c.centre_px).norm() < 0.5 * opts.max_diameter_px)
        {
            kept.push(c);
        }
    }
    Ok(kept)
}

/// A copy of the image around a point, clipped to the image.
struct Patch {
    /// Image coordinates of the patch's first pixel.
    x0: i64,
    y0: i64,
    w: usize,
    h: usize,
    data: Vec<f32>,
}

impl Patch {
    fn read(image: &impl GrayPixels, centre: Vector2<f64>, margin: i64) -> Self {
        let (cx, cy) = (centre.x.round() as i64, centre.y.round() as i64);
        let x0 = (cx - margin).max(0);
        let y0 = (cy - margin).max(0);
        let x1 = (cx + margin).min(image.width() as i64 - 1);
        let y1 = (cy + margin).min(image.height() as i64 - 1);
        let (w, h) = ((x1 - x0 + 1).max(0) as usize, (y1 - y0 + 1).max(0) as usize);
        let mut data = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                data.push(image.value(x0 as usize + x, y0 as usize + y));
            }
        }
        Self { x0, y0, w, h, data }
    }

    /// Robust noise σ from horizontal neighbour differences (module docs, step 4), in
    /// intensity.
    fn noise_sigma(&self) -> f64 {
        let mut d: Vec<f32> = Vec::with_capacity(self.data.len());
        for row in self.data.chunks_exact(self.w) {
            d.extend(row.windows(2).map(|p| (p[1] - p[0]).abs()));
        }
        if d.is_empty() {
            return NOISE_FLOOR;
        }
        let mid = d.len() / 2;
        let (_, m, _) = d.select_nth_unstable_by(mid, f32::total_cmp);
        (1.4826 * f64::from(*m) / std::f64::consts::SQRT_2).max(NOISE_FLOOR)
    }

    /// Centroid, contrast and size of the dot whose peak is at `peak` (module docs, steps
    /// 6–7); the window keeps the pixels nearer `peak` than any of the `others` peaks.
    #[allow(clippy::too_many_arguments)]
    fn measure(
        &self,
        dark_s: &[f32],
        dark_raw: &[f32],
        peak: Vector2<f64>,
        others: &[Vector2<f64>],
        rc: f64,
        tau: f32,
        opts: &DotOptions,
    ) -> Option<Candidate> {
        let own = |q: Vector2<f64>| {
            let d = (q - peak).norm_squared();
            others.iter().all(|o| (q - o).norm_squared() > d)
        };
        let mut c = peak;
        for _ in 0..CENTROID_ITERATIONS {
            let (mut sw, mut sx, mut sy) = (0.0f64, 0.0f64, 0.0f64);
            self.for_disc(c, rc, |q, i| {
                if own(q) {
                    let wt = f64::from((dark_s[i] - tau).max(0.0));
                    sw += wt;
                    sx += wt * q.x;
                    sy += wt * q.y;
                }
            });
            if sw <= 0.0 {
                return None;
            }
            c = Vector2::new(sx / sw, sy / sw);
        }
        let (mut dmax, mut area) = (0.0f32, 0.0f64);
        self.for_disc(c, 1.5, |_, i| dmax = dmax.max(dark_raw[i]));
        let mut speak = 0.0f32;
        self.for_disc(c, rc, |q, i| {
            if own(q) && dark_s[i] > tau {
                area += f64::from(dark_s[i]);
                speak = speak.max(dark_s[i]);
            }
        });
        if dmax <= 0.0 || speak <= 0.0 {
            return None;
        }
        if opts.gaussian_fit {
            c = self.gaussian_fit(dark_s, c, rc).unwrap_or(c);
        }
        // The smoothing spreads a dot over ~2 px² more than it covers (binomial variance
        // 1 px² per axis): the equivalent diameter is of the smoothed blob, less 2 px.
        let d_s = 2.0 * (area / (std::f64::consts::PI * f64::from(speak))).sqrt();
        Some(Candidate {
            centre_px: c,
            contrast: f64::from(dmax),
            snr: 0.0,
            diameter_px: (d_s - 2.0).max(0.0),
        })
    }

    /// Calls `f(pixel centre, patch index)` for each patch pixel within `r` of `c`.
    fn for_disc(&self, c: Vector2<f64>, r: f64, mut f: impl FnMut(Vector2<f64>, usize)) {
        let lx = ((c.x - r).floor() as i64 - self.x0).max(0);
        let hx = ((c.x + r).ceil() as i64 - self.x0).min(self.w as i64 - 1);
        let ly = ((c.y - r).floor() as i64 - self.y0).max(0);
        let hy = ((c.y + r).ceil() as i64 - self.y0).min(self.h as i64 - 1);
        for y in ly..=hy {
            for x in lx..=hx {
                let q = Vector2::new((self.x0 + x) as f64, (self.y0 + y) as f64);
                if (q - c).norm_squared() <= r * r {
                    f(q, y as usize * self.w + x as usize);
                }
            }
        }
    }

    /// Gauss–Newton fit of R_s ≈ A·exp(−|x − c|²/(2s²)) over the disc, from the centroid;
    /// `None` when it does not converge to a centre within 1 px of the start.
    fn gaussian_fit(&self, dark: &[f32], start: Vector2<f64>, rc: f64) -> Option<Vector2<f64>> {
        let mut c = start;
        let mut s = 1.0f64;
        let mut a = 0.0f32;
        self.for_disc(c, rc, |_, i| a = a.max(dark[i]));
        let mut a = f64::from(a);
        for _ in 0..10 {
            // Parameters (A, cx, cy) with s updated by a 1D step: a 4 × 4 system is not
            // needed for the centre, which is what the fit is for.
            let mut jtj = Matrix3::zeros();
            let mut jtr = Vector3::zeros();
            let (mut num, mut den) = (0.0, 0.0);
            self.for_disc(start, rc, |q, i| {
                let d = q - c;
                let e = (-d.norm_squared() / (2.0 * s * s)).exp();
                let g = Vector3::new(e, a * e * d.x / (s * s), a * e * d.y / (s * s));
                let r = f64::from(dark[i]) - a * e;
                jtj += g * g.transpose();
                jtr += g * r;
                let gs = a * e * d.norm_squared() / (s * s * s);
                num += gs * r;
                den += gs * gs;
            });
            let step = jtj.try_inverse()? * jtr;
            a += step.x;
            c += Vector2::new(step.y, step.z);
            if den > 0.0 {
                s = (s + num / den).clamp(0.3, rc);
            }
            if step.yz().norm() < 1e-4 {
                break;
            }
        }
        ((c - start).norm() < 1.0 && a > 0.0).then_some(c)
    }
}

/// The median of `v` (the upper one for even lengths); 0 when empty.
fn median(v: &[f32]) -> f32 {
    if v.is_empty() {
        return 0.0;
    }
    let mut v = v.to_vec();
    let mid = v.len() / 2;
    *v.select_nth_unstable_by(mid, f32::total_cmp).1
}

/// The grey closing of `data` by a (2·`half` + 1)² square: a running max, then a running
/// min, each separable (rows, then columns), clipped at the border (module docs, step 2).
fn square_closing(data: &[f32], w: usize, h: usize, half: usize) -> Vec<f32> {
    let mut v = data.to_vec();
    for op in [f32::max as fn(f32, f32) -> f32, f32::min] {
        v = line_filter(&v, w, h, half, (1, 0), op);
        v = line_filter(&v, w, h, half, (0, 1), op);
    }
    v
}

/// Running `op` (max or min) along the line through each pixel in direction `dir`, `half`
/// steps each way, clipped at the border.
fn line_filter(
    data: &[f32],
    w: usize,
    h: usize,
    half: usize,
    dir: (i64, i64),
    op: fn(f32, f32) -> f32,
) -> Vec<f32> {
    let mut out = vec![0.0f32; data.len()];
    let (wi, hi) = (w as i64, h as i64);
    for y in 0..hi {
        for x in 0..wi {
            let mut v = data[(y * wi + x) as usize];
            for k in 1..=half as i64 {
                for s in [-1, 1] {
                    let (xx, yy) = (x + s * k * dir.0, y + s * k * dir.1);
                    if xx >= 0 && yy >= 0 && xx < wi && yy < hi {
                        v = op(v, data[(yy * wi + xx) as usize]);
                    }
                }
            }
            out[(y * wi + x) as usize] = v;
        }
    }
    out
}

/// 5 × 5 binomial smoothing [1 4 6 4 1]/16 ⊗ [1 4 6 4 1]/16, borders replicated.
fn binomial5(data: &[f32], w: usize, h: usize) -> Vec<f32> {
    const K: [f32; 5] = [1.0 / 16.0, 4.0 / 16.0, 6.0 / 16.0, 4.0 / 16.0, 1.0 / 16.0];
    let clamp = |i: i64, n: usize| i.clamp(0, n as i64 - 1) as usize;
    let mut tmp = vec![0.0f32; data.len()];
    for y in 0..h {
        for x in 0..w {
            tmp[y * w + x] = (0..5)
                .map(|k| K[k] * data[y * w + clamp(x as i64 + k as i64 - 2, w)])
                .sum();
        }
    }
    let mut out = vec![0.0f32; data.len()];
    for y in 0..h {
        for x in 0..w {
            out[y * w + x] = (0..5)
                .map(|k| K[k] * tmp[clamp(y as i64 + k as i64 - 2, h) * w + x])
                .sum();
        }
    }
    out
}
