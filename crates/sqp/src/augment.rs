//! Augmented-Lagrangian convexification: `P = H + rho A_W' N A_W`,
//! `q = grad - rho A_W' N b_W` over a working set `W` of QP rows (all equality rows plus the
//! rows predicted active by the previous QP, `z_r > s_r`), with `N` the diagonal of
//! `1 / |a_r|^2` so that every row counts alike whatever its scaling.
//!
//! The added term `rho/2 |N^(1/2) (A_W d - b_W)|^2` vanishes wherever the rows of `W` hold with
//! equality, so when `W` is the QP's active set the QP solution is unchanged, while
//! `H + rho A_W'A_W` is positive definite for a large enough `rho` whenever `H` is positive
//! definite on the null space of `A_W` (second-order sufficiency). Near a solution this
//! gives the unmodified Newton-SQP step although `H` itself is indefinite. The duals of
//! the modified QP are mapped back by `z_r += rho (a_r d - b_r) / |a_r|^2`.

use clarabel::algebra::CscMatrix;

/// Row-wise view of `A` and the positions in `P` of each row's outer product.
pub(crate) struct WorkingSet {
    n_eq: usize,
    /// Entries of row `r`: `row_ptr[r]..row_ptr[r + 1]` into `cols` and `a_pos`.
    row_ptr: Vec<usize>,
    cols: Vec<usize>,
    a_pos: Vec<usize>,
    /// Pairs of row `r`: `pair_ptr[r]..pair_ptr[r + 1]` into `pairs`, each
    /// `(position in P, entry, entry)` of the upper triangle of `a_r a_r'`.
    pair_ptr: Vec<usize>,
    pairs: Vec<(usize, usize, usize)>,
    active: Vec<bool>,
    /// `1 / |a_r|^2` (0 for empty rows), from the last [`WorkingSet::gram`].
    weights: Vec<f64>,
}

impl WorkingSet {
    /// The row view of `A` (with `n_eq` leading equality rows); positions in `P` are set
    /// by [`WorkingSet::resolve`].
    pub(crate) fn new(a: &CscMatrix<f64>, n_eq: usize) -> Self {
        let n_rows = a.m;
        let mut row_ptr = vec![0; n_rows + 1];
        for &r in &a.rowval {
            row_ptr[r + 1] += 1;
        }
        for r in 0..n_rows {
            row_ptr[r + 1] += row_ptr[r];
        }
        let mut next = row_ptr.clone();
        let nnz = a.rowval.len();
        let (mut cols, mut a_pos) = (vec![0; nnz], vec![0; nnz]);
        for col in 0..a.n {
            for k in a.colptr[col]..a.colptr[col + 1] {
                let slot = &mut next[a.rowval[k]];
                cols[*slot] = col;
                a_pos[*slot] = k;
                *slot += 1;
            }
        }
        let mut pair_ptr = vec![0; n_rows + 1];
        let mut pairs = Vec::new();
        for r in 0..n_rows {
            for i in row_ptr[r]..row_ptr[r + 1] {
                for j in i..row_ptr[r + 1] {
                    pairs.push((usize::MAX, i, j));
                }
            }
            pair_ptr[r + 1] = pairs.len();
        }
        Self {
            n_eq,
            row_ptr,
            cols,
            a_pos,
            pair_ptr,
            pairs,
            active: vec![false; n_rows],
            weights: vec![0.0; n_rows],
        }
    }

    /// Upper-triangle coordinates `(col, row)` of all outer products (with repeats).
    pub(crate) fn coordinates(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.pairs.iter().map(|&(_, i, j)| {
            let (a, b) = (self.cols[i], self.cols[j]);
            (a.max(b), a.min(b))
        })
    }

    /// Finds each pair's position in the upper-triangular pattern `(colptr, rowval)`,
    /// which must contain [`WorkingSet::coordinates`].
    pub(crate) fn resolve(&mut self, colptr: &[usize], rowval: &[usize]) {
        for pair in &mut self.pairs {
            let (a, b) = (self.cols[pair.1], self.cols[pair.2]);
            let (col, row) = (a.max(b), a.min(b));
            let column = &rowval[colptr[col]..colptr[col + 1]];
            pair.0 = colptr[col] + column.partition_point(|&r| r < row);
        }
    }

    /// Sets the working set to the rows `rows` (equality rows always).
    pub(crate) fn set(&mut self, rows: &[bool]) {
        for (r, (active, &w)) in self.active.iter_mut().zip(rows).enumerate() {
            *active = r < self.n_eq || w;
        }
    }

    fn active_rows(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.active.len()).filter(|&r| self.active[r])
    }

    /// `out = A_W' N A_W` in the pattern of `P` (updating the row weights `N`); false if
    /// it is zero.
    pub(crate) fn gram(&mut self, a: &[f64], out: &mut [f64]) -> bool {
        out.fill(0.0);
        let mut any = false;
        for r in 0..self.active.len() {
            let norm2: f64 = (self.row_ptr[r]..self.row_ptr[r + 1])
                .map(|e| a[self.a_pos[e]].powi(2))
                .sum();
            self.weights[r] = if norm2 > 0.0 { 1.0 / norm2 } else { 0.0 };
            if !self.active[r] || norm2 == 0.0 {
                continue;
            }
            any = true;
            for &(pos, i, j) in &self.pairs[self.pair_ptr[r]..self.pair_ptr[r + 1]] {
                out[pos] += self.weights[r] * a[self.a_pos[i]] * a[self.a_pos[j]];
            }
        }
        any
    }

    fn row_times(&self, r: usize, a: &[f64], d: &[f64]) -> f64 {
        (self.row_ptr[r]..self.row_ptr[r + 1])
            .map(|e| a[self.a_pos[e]] * d[self.cols[e]])
            .sum()
    }

    /// `d' A_W' N A_W d`.
    pub(crate) fn curvature(&self, a: &[f64], d: &[f64]) -> f64 {
        self.active_rows()
            .map(|r| self.weights[r] * self.row_times(r, a, d).powi(2))
            .sum()
    }

    /// `q -= rho A_W' N b_W`.
    pub(crate) fn add_to_q(&self, rho: f64, a: &[f64], b: &[f64], q: &mut [f64]) {
        for r in self.active_rows() {
            for e in self.row_ptr[r]..self.row_ptr[r + 1] {
                q[self.cols[e]] -= rho * self.weights[r] * b[r] * a[self.a_pos[e]];
            }
        }
    }

    /// Duals of the unmodified QP: `z_r += rho (a_r d - b_r) / |a_r|^2` on `W`, clipped at
    /// zero on inequality rows.
    pub(crate) fn correct_duals(&self, rho: f64, a: &[f64], d: &[f64], b: &[f64], z: &mut [f64]) {
        for r in self.active_rows() {
            z[r] += rho * self.weights[r] * (self.row_times(r, a, d) - b[r]);
            if r >= self.n_eq {
                z[r] = z[r].max(0.0);
            }
        }
    }
}
