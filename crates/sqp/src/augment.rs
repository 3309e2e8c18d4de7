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
    /// Positions in `P` of the pairs of row `r`, `pair_ptr[r]..pair_ptr[r + 1]` into
    /// `pair_pos`: the entry pairs `(i, j)`, `i <= j`, of the row in the order
    /// [`pairs_of`] gives them (the upper triangle of `a_r a_r'`).
    pair_ptr: Vec<usize>,
    pair_pos: Vec<usize>,
    active: Vec<bool>,
    /// `1 / |a_r|^2` (0 for empty rows), from the last [`WorkingSet::gram`].
    weights: Vec<f64>,
    /// The values of `A` in row order (scratch of [`WorkingSet::gram`]).
    row_vals: Vec<f64>,
}

/// The entry pairs `(i, j)`, `i <= j`, of the entries `entries` of one row, in the order
/// of `pair_pos`.
fn pairs_of(entries: std::ops::Range<usize>) -> impl Iterator<Item = (usize, usize)> {
    let end = entries.end;
    entries.flat_map(move |i| (i..end).map(move |j| (i, j)))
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
        for r in 0..n_rows {
            let len = row_ptr[r + 1] - row_ptr[r];
            pair_ptr[r + 1] = pair_ptr[r] + len * (len + 1) / 2;
        }
        Self {
            n_eq,
            row_ptr,
            cols,
            a_pos,
            pair_pos: vec![usize::MAX; pair_ptr[n_rows]],
            pair_ptr,
            active: vec![false; n_rows],
            weights: vec![0.0; n_rows],
            row_vals: vec![0.0; nnz],
        }
    }

    /// Upper-triangle coordinates `(col, row)` of all outer products (with repeats), in
    /// the order of `pair_pos`.
    pub(crate) fn coordinates(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        (0..self.active.len())
            .flat_map(|r| pairs_of(self.row_ptr[r]..self.row_ptr[r + 1]))
            .map(|(i, j)| {
                let (a, b) = (self.cols[i], self.cols[j]);
                (a.max(b), a.min(b))
            })
    }

    /// Finds each pair's position in the upper-triangular pattern `(colptr, rowval)`,
    /// which must contain [`WorkingSet::coordinates`].
    pub(crate) fn resolve(&mut self, colptr: &[usize], rowval: &[usize]) {
        self.pair_pos = self
            .coordinates()
            .map(|(col, row)| {
                let column = &rowval[colptr[col]..colptr[col + 1]];
                colptr[col] + column.partition_point(|&r| r < row)
            })
            .collect();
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
        for (v, &k) in self.row_vals.iter_mut().zip(&self.a_pos) {
            *v = a[k];
        }
        let mut any = false;
        for r in 0..self.active.len() {
            let vals = &self.row_vals[self.row_ptr[r]..self.row_ptr[r + 1]];
            let norm2: f64 = vals.iter().map(|v| v * v).sum();
            self.weights[r] = if norm2 > 0.0 { 1.0 / norm2 } else { 0.0 };
            if !self.active[r] || norm2 == 0.0 {
                continue;
            }
            any = true;
            let w = self.weights[r];
            let mut pos = &self.pair_pos[self.pair_ptr[r]..self.pair_ptr[r + 1]];
            for (i, &vi) in vals.iter().enumerate() {
                let (row_i, rest) = pos.split_at(vals.len() - i);
                for (&vj, &p) in vals[i..].iter().zip(row_i) {
                    out[p] += w * vi * vj;
                }
                pos = rest;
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic pseudo-random sequence in [-1, 1).
    fn lcg(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    #[test]
    fn gram_is_the_weighted_outer_product_sum_of_the_working_rows() {
        let (m, n, n_eq) = (9, 7, 3);
        let mut state = 7;
        let mut dense = vec![vec![0.0; n]; m];
        for row in dense.iter_mut() {
            for v in row.iter_mut() {
                if lcg(&mut state) > 0.2 {
                    *v = lcg(&mut state);
                }
            }
        }
        dense[5] = vec![0.0; n]; // an empty row has no weight
        let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
        for c in 0..n {
            for (r, row) in dense.iter().enumerate() {
                if row[c] != 0.0 {
                    rowval.push(r);
                    nzval.push(row[c]);
                }
            }
            colptr.push(rowval.len());
        }
        let a = CscMatrix::new(m, n, colptr, rowval, nzval.clone());
        let mut ws = WorkingSet::new(&a, n_eq);
        // The pattern of P: the outer products' coordinates, sorted by column then row.
        let mut coords: Vec<(usize, usize)> = ws.coordinates().collect();
        coords.extend((0..n).map(|i| (i, i)));
        coords.sort_unstable();
        coords.dedup();
        let mut p_colptr = vec![0; n + 1];
        for &(c, _) in &coords {
            p_colptr[c + 1] += 1;
        }
        for c in 0..n {
            p_colptr[c + 1] += p_colptr[c];
        }
        let p_rowval: Vec<usize> = coords.iter().map(|&(_, r)| r).collect();
        ws.resolve(&p_colptr, &p_rowval);
        let rows: Vec<bool> = (0..m).map(|r| r % 2 == 0).collect();
        ws.set(&rows);
        let mut out = vec![f64::NAN; coords.len()];
        assert!(ws.gram(&nzval, &mut out));
        for (k, &(c, r)) in coords.iter().enumerate() {
            let expected: f64 = (0..m)
                .filter(|&i| (i < n_eq || rows[i]) && dense[i].iter().any(|&v| v != 0.0))
                .map(|i| {
                    let norm2: f64 = dense[i].iter().map(|v| v * v).sum();
                    dense[i][r] * dense[i][c] / norm2
                })
                .sum();
            assert!(
                (out[k] - expected).abs() <= 1e-14,
                "({r}, {c}): {} vs {expected}",
                out[k]
            );
        }
    }
}
