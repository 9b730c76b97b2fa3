//! Sparse stencil tables: each output point is a weighted sum of source points.
//!
//! A table is a sparse matrix S in compressed-row form, so `points_out = S · points_in` for
//! every coordinate at once. Refinement to level L is `S_L ⋯ S_1`, a limit point is one more
//! row, and [`StencilTable::compose`] multiplies them, so any refined or limit point of a
//! template is a fixed linear combination of its control vertices. That is what makes a
//! per-frame surface fit linear in the control points: the rows for the marker vertices are
//! the design matrix, computed once per template (see [`StencilTable::select`] and
//! [`StencilTable::to_dense`]).
//!
//! # Invariants
//! - Indices within a row are strictly increasing and every weight is non-zero.
//! - Rows of refinement and limit-position tables sum to 1 (affine invariance); rows of
//!   tangent tables sum to 0.

use nalgebra::DMatrix;

/// A sparse matrix of weights from `num_sources` source points to `num_rows()` outputs.
#[derive(Debug, Clone, PartialEq)]
pub struct StencilTable {
    num_sources: usize,
    offsets: Vec<usize>,
    indices: Vec<usize>,
    weights: Vec<f64>,
}

/// One row of a [`StencilTable`]: output = Σ `weights[k]` · source[`indices[k]`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stencil<'a> {
    pub indices: &'a [usize],
    pub weights: &'a [f64],
}

impl Stencil<'_> {
    /// Σ weights (1 for a position, 0 for a tangent).
    pub fn weight_sum(&self) -> f64 {
        self.weights.iter().sum()
    }

    /// Applies the row to `src`.
    pub fn apply<const D: usize>(&self, src: &[[f64; D]]) -> [f64; D] {
        let mut out = [0.0; D];
        for (&i, &w) in self.indices.iter().zip(self.weights) {
            for d in 0..D {
                out[d] += w * src[i][d];
            }
        }
        out
    }
}

/// Accumulates one sparse row; duplicate indices are summed and zeros dropped on `finish`.
#[derive(Debug, Default)]
pub(crate) struct RowBuilder {
    entries: Vec<(usize, f64)>,
}

impl RowBuilder {
    pub fn add(&mut self, index: usize, weight: f64) {
        if weight != 0.0 {
            self.entries.push((index, weight));
        }
    }
}

/// Builds a table row by row.
#[derive(Debug)]
pub(crate) struct TableBuilder {
    table: StencilTable,
    row: RowBuilder,
}

impl TableBuilder {
    pub fn new(num_sources: usize) -> Self {
        Self {
            table: StencilTable {
                num_sources,
                offsets: vec![0],
                indices: Vec::new(),
                weights: Vec::new(),
            },
            row: RowBuilder::default(),
        }
    }

    /// The row being built.
    pub fn row(&mut self) -> &mut RowBuilder {
        &mut self.row
    }

    /// Closes the current row (merging duplicates) and starts the next.
    pub fn end_row(&mut self) {
        let entries = &mut self.row.entries;
        entries.sort_unstable_by_key(|&(i, _)| i);
        let mut k = 0;
        while k < entries.len() {
            let i = entries[k].0;
            let mut w = 0.0;
            while k < entries.len() && entries[k].0 == i {
                w += entries[k].1;
                k += 1;
            }
            if w != 0.0 {
                debug_assert!(i < self.table.num_sources);
                self.table.indices.push(i);
                self.table.weights.push(w);
            }
        }
        entries.clear();
        self.table.offsets.push(self.table.indices.len());
    }

    pub fn finish(self) -> StencilTable {
        self.table
    }
}

impl StencilTable {
    /// The n × n identity (level 0 in terms of itself).
    pub fn identity(n: usize) -> Self {
        Self {
            num_sources: n,
            offsets: (0..=n).collect(),
            indices: (0..n).collect(),
            weights: vec![1.0; n],
        }
    }

    /// Number of output points.
    pub fn num_rows(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Number of source points each row refers to.
    pub fn num_sources(&self) -> usize {
        self.num_sources
    }

    /// Total number of non-zero weights.
    pub fn num_weights(&self) -> usize {
        self.weights.len()
    }

    /// Row `i`.
    pub fn row(&self, i: usize) -> Stencil<'_> {
        let r = self.offsets[i]..self.offsets[i + 1];
        Stencil {
            indices: &self.indices[r.clone()],
            weights: &self.weights[r],
        }
    }

    /// All rows in order.
    pub fn rows(&self) -> impl Iterator<Item = Stencil<'_>> {
        (0..self.num_rows()).map(|i| self.row(i))
    }

    /// S · src for points of any dimension.
    ///
    /// # Panics
    /// If `src.len()` differs from [`StencilTable::num_sources`].
    pub fn apply<const D: usize>(&self, src: &[[f64; D]]) -> Vec<[f64; D]> {
        assert_eq!(
            src.len(),
            self.num_sources,
            "stencils expect {} source points",
            self.num_sources
        );
        self.rows().map(|r| r.apply(src)).collect()
    }

    /// The product `self · inner`: rows of `self` refer to outputs of `inner`, rows of the
    /// result refer to the sources of `inner`.
    ///
    /// # Panics
    /// If `self.num_sources() != inner.num_rows()`.
    pub fn compose(&self, inner: &StencilTable) -> StencilTable {
        assert_eq!(self.num_sources, inner.num_rows(), "stencil sizes differ");
        let n = inner.num_sources;
        let mut dense = vec![0.0; n];
        let mut seen = vec![false; n];
        let mut touched: Vec<usize> = Vec::new();
        let mut out = StencilTable {
            num_sources: n,
            offsets: Vec::with_capacity(self.num_rows() + 1),
            indices: Vec::new(),
            weights: Vec::new(),
        };
        out.offsets.push(0);
        for row in self.rows() {
            for (&j, &w) in row.indices.iter().zip(row.weights) {
                let inner_row = inner.row(j);
                for (&k, &u) in inner_row.indices.iter().zip(inner_row.weights) {
                    if !seen[k] {
                        seen[k] = true;
                        touched.push(k);
                    }
                    dense[k] += w * u;
                }
            }
            touched.sort_unstable();
            for &k in &touched {
                if dense[k] != 0.0 {
                    out.indices.push(k);
                    out.weights.push(dense[k]);
                }
                dense[k] = 0.0;
                seen[k] = false;
            }
            touched.clear();
            out.offsets.push(out.indices.len());
        }
        out
    }

    /// The table of the given rows only, in the given order (e.g. the marker vertices of a
    /// template, for a least-squares design matrix).
    pub fn select(&self, rows: &[usize]) -> StencilTable {
        let mut out = StencilTable {
            num_sources: self.num_sources,
            offsets: Vec::with_capacity(rows.len() + 1),
            indices: Vec::new(),
            weights: Vec::new(),
        };
        out.offsets.push(0);
        for &i in rows {
            let r = self.row(i);
            out.indices.extend_from_slice(r.indices);
            out.weights.extend_from_slice(r.weights);
            out.offsets.push(out.indices.len());
        }
        out
    }

    /// The dense `num_rows × num_sources` matrix.
    pub fn to_dense(&self) -> DMatrix<f64> {
        let mut m = DMatrix::zeros(self.num_rows(), self.num_sources);
        for (i, r) in self.rows().enumerate() {
            for (&j, &w) in r.indices.iter().zip(r.weights) {
                m[(i, j)] = w;
            }
        }
        m
    }
}
