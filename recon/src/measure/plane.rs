//! The least-squares plane Ω of a triangulated wing surface Π (Koehler et al. 2012, eqs 4–5,
//! in the tessellation-invariant reading of docs/method.md, "Twist and camber").
//!
//! # Model
//! For triangles l with area A_l, centroid g_l and vertices v_lk (mm):
//!
//! ```text
//! A  = Σ A_l                                   surface area, mm²
//! X₀ = Σ A_l g_l / A                           area centroid, mm
//! M  = Σ A_l [ (g_l − X₀)(g_l − X₀)ᵀ + (1/12) Σ_k (v_lk − g_l)(v_lk − g_l)ᵀ ]
//! ```
//!
//! M is the exact second moment of the piecewise-flat surface about X₀ (the 1/12 term is a
//! uniform triangle's moment about its centroid), so E(n) = nᵀ M n = ∫ (n·(x − X₀))² dA and
//! the plane through X₀ with normal n = the eigenvector of M's smallest eigenvalue minimises
//! it. The area appears once: splitting a triangle into pieces leaves its contribution
//! unchanged, so the plane depends on the surface and not on how it was meshed (area² would
//! give finely meshed regions less weight; docs/method.md, "Twist and camber").
//!
//! # Frames and orientation
//! The normal is oriented dorsal: n · Σ_l A_l n̂_l > 0 (the mesh's vector area, i.e. the
//! mean surface normal; the winding decides which side is dorsal). The in-plane axes are e₁,
//! the eigenvector of the largest eigenvalue (≈ the span direction), and e₂ = n × e₁, so
//! (e₁, e₂, n) is right-handed. e₁'s sign is whatever the solver returns unless fixed with
//! [`Plane::with_span_direction`].
//!
//! # Units
//! Positions in mm; eigenvalues are of M/A, in mm² (area-weighted variances along the
//! axes); the flatness λ₃/λ₂ is dimensionless (≈ 0.01 for a 21°-twisted strip, docs/method.md).
//!
//! # References
//! - Koehler, Liang, Gaston, Wan & Dong (2012), J. Exp. Biol. 215:3018–3027, eqs 4–5.
//! - CGAL `linear_least_squares_fitting_3` for triangles (closed-form covariance, the plane
//!   through the centroid).

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// The least-squares plane of a surface.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Plane {
    /// X₀, the area centroid (mm); Ω passes through it.
    pub centroid: [f64; 3],
    /// Unit normal n, oriented dorsal (module docs).
    pub normal: [f64; 3],
    /// In-plane unit axes [e₁, e₂]: e₁ of the largest eigenvalue, e₂ = n × e₁.
    pub axes: [[f64; 3]; 2],
    /// Eigenvalues of M/A, descending λ₁ ≥ λ₂ ≥ λ₃ (mm²); λ₃ belongs to the normal.
    pub eigenvalues: [f64; 3],
    /// Surface area A (mm²).
    pub area_mm2: f64,
}

impl Plane {
    /// λ₃/λ₂, the flatness diagnostic (0 for a flat surface).
    pub fn flatness(&self) -> f64 {
        self.eigenvalues[2] / self.eigenvalues[1]
    }

    /// Signed distance of `p` from Ω, positive on the normal's (dorsal) side (mm).
    pub fn signed_distance(&self, p: [f64; 3]) -> f64 {
        (v(p) - v(self.centroid)).dot(&v(self.normal))
    }

    /// The orthogonal projection of `p` onto Ω (mm).
    pub fn project(&self, p: [f64; 3]) -> [f64; 3] {
        (v(p) - v(self.normal) * self.signed_distance(p)).into()
    }

    /// The same plane with e₁ flipped (and e₂ with it) so that e₁ · `span` ≥ 0, e.g. with
    /// `span` = tip − root.
    pub fn with_span_direction(mut self, span: [f64; 3]) -> Self {
        if v(self.axes[0]).dot(&v(span)) < 0.0 {
            self.axes = [(-v(self.axes[0])).into(), (-v(self.axes[1])).into()];
        }
        self
    }
}

/// Why no plane could be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlaneError {
    /// No triangle has a positive area.
    #[error("the surface has no area")]
    NoArea,
    /// A triangle refers to a vertex that does not exist.
    #[error("triangle {triangle} refers to vertex {vertex}, but there are {count} vertices")]
    BadIndex {
        triangle: usize,
        vertex: usize,
        count: usize,
    },
    /// The vector area is perpendicular to the fitted normal (e.g. a closed or folded surface),
    /// so "dorsal" is undefined.
    #[error("the surface's mean normal is perpendicular to the plane's normal")]
    NoOrientation,
}

fn v(p: [f64; 3]) -> Vector3<f64> {
    Vector3::from(p)
}

/// The least-squares plane Ω of the surface `triangles` over `positions` (module docs).
///
/// Degenerate (zero-area) triangles contribute nothing.
///
/// # Units
/// `positions` in mm; see [`Plane`].
///
/// # Errors
/// [`PlaneError::BadIndex`] for an out-of-range vertex; [`PlaneError::NoArea`] if the total
/// area is zero; [`PlaneError::NoOrientation`] if the vector area is perpendicular to n.
pub fn least_squares_plane(
    positions: &[[f64; 3]],
    triangles: &[[usize; 3]],
) -> Result<Plane, PlaneError> {
    for (t, tri) in triangles.iter().enumerate() {
        if let Some(&bad) = tri.iter().find(|&&i| i >= positions.len()) {
            return Err(PlaneError::BadIndex {
                triangle: t,
                vertex: bad,
                count: positions.len(),
            });
        }
    }
    least_squares_plane_of_valid(positions, triangles)
}

/// [`least_squares_plane`] without its pass checking every triangle's vertex indices, for a
/// caller that already knows them to be in range (e.g. from the triangulation's
/// [`super::MeshTopology`], which records the largest index): the same result, bit for bit.
/// The check is ≈ 5 % of Ω's cost at level 3.
///
/// # Errors
/// [`PlaneError::NoArea`] or [`PlaneError::NoOrientation`], as [`least_squares_plane`].
///
/// # Panics
/// If a triangle refers to a vertex beyond `positions`.
pub(crate) fn least_squares_plane_of_valid(
    positions: &[[f64; 3]],
    triangles: &[[usize; 3]],
) -> Result<Plane, PlaneError> {
    // Shift by the first referenced vertex so that sums of products stay small relative to
    // their terms (the wing may sit far from the calibration origin).
    let origin = match triangles.first() {
        Some(t) => v(positions[t[0]]),
        None => return Err(PlaneError::NoArea),
    };
    let corner = |i: usize| v(positions[i]) - origin;

    // Raw moments about the origin: area, Σ A_l g_l, and the second moment
    // Σ A_l [g_l g_lᵀ + (1/12) Σ_k (v_lk − g_l)(v_lk − g_l)ᵀ]; then M = that / A − x₀x₀ᵀ,
    // which equals the centred form since Σ A_l (g_l − x₀) = 0. The origin shift keeps the
    // cancellation harmless (coordinates within the wing's size of the origin). Per triangle
    // Σ_k (v_k − g)(v_k − g)ᵀ = Σ_k v_k v_kᵀ − 3 g gᵀ, so with s = Σ_k v_k = 3g the bracket
    // is (1/12)(s sᵀ + Σ_k v_k v_kᵀ); only its 6 distinct entries are summed.
    //
    // # Cost
    // One pass over the triangles and one over the vertices, no division in either: the
    // triangle pass sums w = |cross| = 2A_l, w·s and w·s sᵀ and adds w to each corner's
    // weight W_i; since Σ_l w_l Σ_k v_k v_kᵀ = Σ_i W_i v_i v_iᵀ, the vertex pass adds that
    // term once per vertex instead of three times per triangle. The constant factors (½, ⅙,
    // 1/24) are applied once at the end. At level 3 (23 552 triangles) the pass takes ≈ 300 µs
    // on the development machine, bound by its ≈ 60 floating-point operations per triangle:
    // restructurings that keep every bit of the result (corners shifted once per vertex, the
    // 13 sums in one array, coordinate-major blocks, gathering W_i from per-vertex triangle
    // lists instead of scattering, AVX2 code generation) measured no faster than this loop.
    let mut twice_area = 0.0;
    let mut first6 = Vector3::zeros(); // Σ 6 A_l g_l
    let mut twice_vector_area = Vector3::zeros();
    // 24 × the second moment: xx, yy, zz, xy, xz, yz.
    let mut sm = [0.0f64; 6];
    let add = |sm: &mut [f64; 6], ws: &Vector3<f64>, s: &Vector3<f64>| {
        sm[0] += ws[0] * s[0];
        sm[1] += ws[1] * s[1];
        sm[2] += ws[2] * s[2];
        sm[3] += ws[0] * s[1];
        sm[4] += ws[0] * s[2];
        sm[5] += ws[1] * s[2];
    };
    let mut weight = vec![0.0f64; positions.len()];
    // In blocks of 8 triangles, so that the 8 square roots are independent of each other
    // and of the sums (a square root's latency would otherwise stall every triangle).
    for block in triangles.chunks(8) {
        let mut cross = [Vector3::zeros(); 8];
        let mut sum = [Vector3::zeros(); 8];
        let mut norm2 = [0.0f64; 8];
        for (k, &[a, b, c]) in block.iter().enumerate() {
            let (pa, pb, pc) = (corner(a), corner(b), corner(c));
            cross[k] = (pb - pa).cross(&(pc - pa));
            norm2[k] = cross[k].norm_squared();
            sum[k] = pa + pb + pc;
        }
        let norm = norm2.map(f64::sqrt);
        for (k, &[a, b, c]) in block.iter().enumerate() {
            let (w, s) = (norm[k], sum[k]);
            twice_vector_area += cross[k];
            twice_area += w;
            let ws = s * w;
            first6 += ws;
            add(&mut sm, &ws, &s);
            weight[a] += w;
            weight[b] += w;
            weight[c] += w;
        }
    }
    for (i, &w) in weight.iter().enumerate() {
        // Unused vertices (W = 0) are skipped: they are no part of the surface.
        if w != 0.0 {
            let p = corner(i);
            add(&mut sm, &(p * w), &p);
        }
    }
    let area = 0.5 * twice_area;
    let first = first6 / 6.0;
    let vector_area = twice_vector_area * 0.5;
    let sm = sm.map(|x| x / 24.0);
    // Also catches a NaN area (non-finite input).
    if area.is_nan() || area <= 0.0 {
        return Err(PlaneError::NoArea);
    }
    let x0 = first / area;
    let second = Matrix3::new(
        sm[0], sm[3], sm[4], //
        sm[3], sm[1], sm[5], //
        sm[4], sm[5], sm[2],
    );
    let m = second / area - x0 * x0.transpose();

    let eig = SymmetricEigen::new(m);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
    let col = |i: usize| -> Vector3<f64> { eig.eigenvectors.column(order[i]).normalize() };
    let e1 = col(0);
    let mut n = col(2);
    let facing = n.dot(&vector_area);
    if facing == 0.0 {
        return Err(PlaneError::NoOrientation);
    }
    if facing < 0.0 {
        n = -n;
    }
    // Re-orthogonalise e₁ against n (the solver's vectors are orthogonal to rounding only).
    let e1 = (e1 - n * n.dot(&e1)).normalize();
    let e2 = n.cross(&e1);
    Ok(Plane {
        centroid: (x0 + origin).into(),
        normal: n.into(),
        axes: [e1.into(), e2.into()],
        eigenvalues: [
            eig.eigenvalues[order[0]],
            eig.eigenvalues[order[1]],
            eig.eigenvalues[order[2]],
        ],
        area_mm2: area,
    })
}
