//! Symmetric positive definite matrices with block bandwidth 2, the shape of a per-frame model
//! coupled by second differences in time: their Cholesky factor, solves, and the diagonal
//! blocks of the inverse (the temporal prior of `temporal`).
//!
//! # Shape
//! T × T blocks of size r × r: `K_tt = D_t`, `K_{t+1,t} = E_t`, `K_{t+2,t} = F_t`, all others
//! zero. Its Cholesky factor `K = L Lᵀ` has the same band:
//!
//! ```text
//! L_tt      = chol(D_t − L_{t,t−1} L_{t,t−1}ᵀ − L_{t,t−2} L_{t,t−2}ᵀ)
//! L_{t+1,t} = (E_t − L_{t+1,t−1} L_{t,t−1}ᵀ) L_tt⁻ᵀ
//! L_{t+2,t} = F_t L_tt⁻ᵀ
//! ```
//!
//! # Diagonal blocks of the inverse (selected inversion)
//! `Z = K⁻¹` satisfies `Lᵀ Z = L⁻¹`, which is block lower triangular with diagonal blocks
//! `L_tt⁻¹`. Reading block (t, s ≥ t) of it (Takahashi, Fagan & Chen 1973), from the last
//! block back:
//!
//! ```text
//! Z_ts = L_tt⁻ᵀ (δ_ts L_tt⁻¹ − L_{t+1,t}ᵀ Z_{t+1,s} − L_{t+2,t}ᵀ Z_{t+2,s}),   s = t+2, t+1, t
//! ```
//!
//! which only ever needs Z inside the band: the posterior covariance of every frame costs as
//! much as the factorization.
//!
//! # Cost
//! O(T r³) for each of factorization and selected inversion, O(T r²) per solve; nalgebra has no
//! banded or block-banded Cholesky, hence this module.
//!
//! # References
//! - Takahashi, Fagan & Chen (1973), *Formation of a sparse bus impedance matrix and its
//!   application to short circuit study*, Proc. PICA 8:63–69 (the inverse inside the band).
//! - Golub & Van Loan (2013), *Matrix Computations*, 4th ed., §4.3 (banded Cholesky).

use nalgebra::DMatrix;

/// A block-banded SPD matrix (module docs): `diag[t] = K_tt`, `sub1[t] = K_{t+1,t}`,
/// `sub2[t] = K_{t+2,t}` (`sub1` has T − 1 entries, `sub2` T − 2, fewer when T is small).
#[derive(Debug, Clone)]
pub struct BlockBanded {
    pub diag: Vec<DMatrix<f64>>,
    pub sub1: Vec<DMatrix<f64>>,
    pub sub2: Vec<DMatrix<f64>>,
}

/// The Cholesky factor of a [`BlockBanded`] matrix, in the same layout.
#[derive(Debug, Clone)]
pub struct BandedCholesky {
    diag: Vec<DMatrix<f64>>,
    sub1: Vec<DMatrix<f64>>,
    sub2: Vec<DMatrix<f64>>,
}

/// X L⁻ᵀ for a lower-triangular L: the solution Y of Y Lᵀ = X, i.e. L Yᵀ = Xᵀ.
fn right_solve_lt(l: &DMatrix<f64>, x: &DMatrix<f64>) -> DMatrix<f64> {
    l.solve_lower_triangular(&x.transpose())
        .expect("a Cholesky factor has a positive diagonal")
        .transpose()
}

impl BlockBanded {
    /// The number of block rows T.
    pub fn len(&self) -> usize {
        self.diag.len()
    }

    /// Whether the matrix has no block.
    pub fn is_empty(&self) -> bool {
        self.diag.is_empty()
    }

    /// Its Cholesky factor (module docs); `None` if it is not positive definite.
    pub fn cholesky(&self) -> Option<BandedCholesky> {
        let t_len = self.len();
        let mut diag: Vec<DMatrix<f64>> = Vec::with_capacity(t_len);
        let mut sub1: Vec<DMatrix<f64>> = Vec::with_capacity(t_len.saturating_sub(1));
        let mut sub2: Vec<DMatrix<f64>> = Vec::with_capacity(t_len.saturating_sub(2));
        for t in 0..t_len {
            let mut s = self.diag[t].clone();
            if t >= 1 {
                let l = &sub1[t - 1];
                s -= l * l.transpose();
            }
            if t >= 2 {
                let l = &sub2[t - 2];
                s -= l * l.transpose();
            }
            let ltt = nalgebra::Cholesky::new(s)?.unpack();
            if t + 1 < t_len {
                let mut e = self.sub1[t].clone();
                if t >= 1 {
                    // L_{t+1,t−1} L_{t,t−1}ᵀ
                    e -= &sub2[t - 1] * sub1[t - 1].transpose();
                }
                sub1.push(right_solve_lt(&ltt, &e));
            }
            if t + 2 < t_len {
                sub2.push(right_solve_lt(&ltt, &self.sub2[t]));
            }
            diag.push(ltt);
        }
        Some(BandedCholesky { diag, sub1, sub2 })
    }
}

impl BandedCholesky {
    /// Solves K X = B for block rows `b[t]` (r × c each).
    pub fn solve(&self, b: &[DMatrix<f64>]) -> Vec<DMatrix<f64>> {
        let t_len = self.diag.len();
        let mut y: Vec<DMatrix<f64>> = Vec::with_capacity(t_len);
        for t in 0..t_len {
            let mut v = b[t].clone();
            if t >= 1 {
                v -= &self.sub1[t - 1] * &y[t - 1];
            }
            if t >= 2 {
                v -= &self.sub2[t - 2] * &y[t - 2];
            }
            let v = self.diag[t]
                .solve_lower_triangular(&v)
                .expect("a Cholesky factor has a positive diagonal");
            y.push(v);
        }
        let mut x: Vec<DMatrix<f64>> = vec![DMatrix::zeros(0, 0); t_len];
        for t in (0..t_len).rev() {
            let mut v = y[t].clone();
            if t + 1 < t_len {
                v -= self.sub1[t].transpose() * &x[t + 1];
            }
            if t + 2 < t_len {
                v -= self.sub2[t].transpose() * &x[t + 2];
            }
            x[t] = self.diag[t]
                .tr_solve_lower_triangular(&v)
                .expect("a Cholesky factor has a positive diagonal");
        }
        x
    }

    /// The diagonal blocks (K⁻¹)_tt (module docs: selected inversion).
    pub fn inverse_diagonal(&self) -> Vec<DMatrix<f64>> {
        let t_len = self.diag.len();
        let mut out: Vec<DMatrix<f64>> = vec![DMatrix::zeros(0, 0); t_len];
        // Z_{t+1,t+2} carried from the step before (Z_{t,t+1} becomes it for t − 1).
        let mut z12: Option<DMatrix<f64>> = None;
        for t in (0..t_len).rev() {
            let l = &self.diag[t];
            let lt_inv = |x: DMatrix<f64>| {
                l.tr_solve_lower_triangular(&x)
                    .expect("a Cholesky factor has a positive diagonal")
            };
            let has1 = t + 1 < t_len;
            let has2 = t + 2 < t_len;
            // Z_{t,t+2}
            let z_t2 = has2.then(|| {
                let mut v = self.sub1[t].transpose() * z12.as_ref().expect("Z_{t+1,t+2}");
                v += self.sub2[t].transpose() * &out[t + 2];
                -lt_inv(v)
            });
            // Z_{t,t+1}
            let z_t1 = has1.then(|| {
                let mut v = self.sub1[t].transpose() * &out[t + 1];
                if has2 {
                    v += self.sub2[t].transpose() * z12.as_ref().expect("Z_{t+1,t+2}").transpose();
                }
                -lt_inv(v)
            });
            // Z_tt
            let r = l.nrows();
            let mut v = l
                .solve_lower_triangular(&DMatrix::identity(r, r))
                .expect("a Cholesky factor has a positive diagonal");
            if let Some(z) = &z_t1 {
                v -= self.sub1[t].transpose() * z.transpose();
            }
            if let Some(z) = &z_t2 {
                v -= self.sub2[t].transpose() * z.transpose();
            }
            let z = lt_inv(v);
            out[t] = 0.5 * (&z + z.transpose());
            z12 = z_t1;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A random SPD block-banded matrix and its dense form.
    fn random(t_len: usize, r: usize, seed: u64) -> (BlockBanded, DMatrix<f64>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut m = |rows, cols| DMatrix::from_fn(rows, cols, |_, _| rng.random_range(-1.0..1.0));
        let n = t_len * r;
        // A banded B with Bᵀ B dominant: K = BᵀB + I is SPD with block bandwidth 2 when B has
        // block bandwidth 1 (lower) … built directly instead: fill the band, then add n·I.
        let mut dense = DMatrix::zeros(n, n);
        let mut k = BlockBanded {
            diag: vec![],
            sub1: vec![],
            sub2: vec![],
        };
        for t in 0..t_len {
            let a = m(r, r);
            let d = &a * a.transpose() + DMatrix::identity(r, r) * (4.0 * r as f64);
            dense.view_mut((t * r, t * r), (r, r)).copy_from(&d);
            k.diag.push(d);
            if t + 1 < t_len {
                let e = m(r, r);
                dense.view_mut(((t + 1) * r, t * r), (r, r)).copy_from(&e);
                dense
                    .view_mut((t * r, (t + 1) * r), (r, r))
                    .copy_from(&e.transpose());
                k.sub1.push(e);
            }
            if t + 2 < t_len {
                let f = m(r, r);
                dense.view_mut(((t + 2) * r, t * r), (r, r)).copy_from(&f);
                dense
                    .view_mut((t * r, (t + 2) * r), (r, r))
                    .copy_from(&f.transpose());
                k.sub2.push(f);
            }
        }
        (k, dense)
    }

    #[test]
    fn solve_and_inverse_diagonal_match_the_dense_matrix() {
        for (t_len, r, seed) in [(1, 3, 1), (2, 2, 2), (3, 4, 3), (9, 3, 4), (25, 5, 5)] {
            let (k, dense) = random(t_len, r, seed);
            let l = k.cholesky().expect("SPD");
            let mut rng = ChaCha8Rng::seed_from_u64(seed + 100);
            let b: Vec<DMatrix<f64>> = (0..t_len)
                .map(|_| DMatrix::from_fn(r, 2, |_, _| rng.random_range(-1.0..1.0)))
                .collect();
            let x = l.solve(&b);
            let mut bd = DMatrix::zeros(t_len * r, 2);
            for (t, bt) in b.iter().enumerate() {
                bd.view_mut((t * r, 0), (r, 2)).copy_from(bt);
            }
            let xd = dense.clone().cholesky().expect("SPD").solve(&bd);
            let inv = dense.try_inverse().expect("invertible");
            let z = l.inverse_diagonal();
            for t in 0..t_len {
                let xt = xd.view((t * r, 0), (r, 2));
                assert!((&x[t] - xt).amax() < 1e-10, "solve T={t_len} block {t}");
                let zt = inv.view((t * r, t * r), (r, r));
                assert!((&z[t] - zt).amax() < 1e-10, "inverse T={t_len} block {t}");
            }
        }
    }

    #[test]
    fn an_indefinite_matrix_has_no_factor() {
        let (mut k, _) = random(4, 2, 9);
        k.diag[2] = -DMatrix::identity(2, 2);
        assert!(k.cholesky().is_none());
    }
}
