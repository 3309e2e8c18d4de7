//! Products with a sparse matrix in coordinate form (the constraint Jacobian).

/// A coordinate-form sparse matrix pattern: `rows[k], cols[k]` of entry `k`.
#[derive(Debug, Clone)]
pub(crate) struct CooPattern {
    /// Row of each entry.
    pub rows: Vec<usize>,
    /// Column of each entry.
    pub cols: Vec<usize>,
}

impl CooPattern {
    /// `out = M x` for the values `vals`.
    pub(crate) fn mul(&self, vals: &[f64], x: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        for ((&r, &c), &v) in self.rows.iter().zip(&self.cols).zip(vals) {
            out[r] += v * x[c];
        }
    }

    /// `out += M' x` for the values `vals`.
    pub(crate) fn add_mul_transpose(&self, vals: &[f64], x: &[f64], out: &mut [f64]) {
        for ((&r, &c), &v) in self.rows.iter().zip(&self.cols).zip(vals) {
            out[c] += v * x[r];
        }
    }
}
