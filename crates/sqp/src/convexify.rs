//! Making the QP Hessian positive (semi)definite: the adaptive regularisation `delta I`,
//! the inertia test deciding the smallest acceptable `delta`, and the Gershgorin shift.

use crate::error::SqpError;
use crate::settings::SqpSettings;
use clarabel::algebra::CscMatrix;
use clarabel::qdldl::{QDLDLFactorisation, QDLDLSettings};

/// The adaptive regularisation `delta` (IPOPT's inertia-correction heuristic): each
/// iteration starts from `delta_decrease * delta_last`; the inertia test grows it by
/// `delta_increase` (`delta_increase_first` if the previous iteration needed none) until the
/// matrix is positive definite; failures grow it by `delta_increase`, to at least
/// `delta_init`.
#[derive(Debug, Clone)]
pub(crate) struct Regularization {
    init: f64,
    min: f64,
    max: f64,
    decrease: f64,
    increase: f64,
    increase_first: f64,
    /// `delta` of the last iteration that needed one (0 if none).
    last: f64,
    /// `delta` currently in the QP Hessian.
    current: f64,
}

impl Regularization {
    /// The parameters from the settings, starting at `delta = 0`.
    pub(crate) fn new(s: &SqpSettings) -> Self {
        Self {
            init: s.delta_init,
            min: s.delta_min,
            max: s.delta_max,
            decrease: s.delta_decrease,
            increase: s.delta_increase,
            increase_first: s.delta_increase_first,
            last: 0.0,
            current: 0.0,
        }
    }

    /// `delta` currently in the QP Hessian.
    pub(crate) fn current(&self) -> f64 {
        self.current
    }

    /// No regularisation in the current matrix (the previous value is kept).
    pub(crate) fn clear(&mut self) {
        self.current = 0.0;
    }

    /// Without an inertia test: the decayed previous value (0 once below `delta_min`).
    pub(crate) fn decayed(&mut self) -> f64 {
        let next = self.decrease * self.last;
        self.last = if next < self.min { 0.0 } else { next };
        self.current = self.last;
        self.current
    }

    /// The smallest `delta` of the trial sequence `0, start, start*k, ...` accepted by
    /// `is_definite`, or `None` beyond `delta_max`.
    pub(crate) fn search(&mut self, mut is_definite: impl FnMut(f64) -> bool) -> Option<f64> {
        self.restart();
        loop {
            if is_definite(self.current) {
                self.accept();
                return Some(self.current);
            }
            self.next_trial()?;
        }
    }

    /// Starts the trial sequence of a new matrix: `delta = 0`.
    pub(crate) fn restart(&mut self) {
        self.current = 0.0;
    }

    /// The trial after `current` was rejected: `delta_init` (no earlier `delta`) or
    /// `max(delta_min, delta_decrease * last)` after 0, else `current` times
    /// `delta_increase_first` (no earlier `delta`) or `delta_increase`; `None` (with
    /// `current` kept) beyond `delta_max`.
    pub(crate) fn next_trial(&mut self) -> Option<f64> {
        let first = self.last == 0.0;
        let next = if self.current == 0.0 {
            if first {
                self.init
            } else {
                (self.decrease * self.last).max(self.min)
            }
        } else if first {
            self.current * self.increase_first
        } else {
            self.current * self.increase
        };
        if next > self.max {
            return None;
        }
        self.current = next;
        Some(next)
    }

    /// `current` was accepted: a nonzero value starts the next matrix's trial sequence.
    pub(crate) fn accept(&mut self) {
        if self.current > 0.0 {
            self.last = self.current;
        }
    }

    /// After a failed QP or line search: a larger `delta`, or `None` beyond `delta_max`.
    pub(crate) fn increased(&mut self) -> Option<f64> {
        let delta = (self.increase * self.current).max(self.init);
        if delta > self.max {
            return None;
        }
        self.last = delta;
        self.current = delta;
        Some(delta)
    }
}

/// Positive-definiteness test of a matrix with the fixed pattern of `P` by an `LDL'`
/// factorisation (QDLDL, AMD ordering computed once) without regularisation. A matrix
/// with a diagonal entry that is not positive is rejected without factorising
/// (`e_i' P e_i <= 0`): the unconvexified trajectory Hessian has such entries (`dT`,
/// states without a cost weight), so the first trial of every iteration costs `O(n)`.
pub(crate) struct InertiaTest {
    factor: QDLDLFactorisation<f64>,
    all: Vec<usize>,
    /// Position of each diagonal entry in the values.
    diag: Vec<usize>,
    n: usize,
    /// Numerical factorisations so far (matrices rejected by their diagonal take none).
    pub factorizations: usize,
}

impl InertiaTest {
    /// Symbolic analysis of the upper-triangular pattern, which must hold the diagonal.
    pub(crate) fn new(p: &CscMatrix<f64>) -> Result<Self, SqpError> {
        let diag = (0..p.n)
            .map(|c| {
                (p.colptr[c]..p.colptr[c + 1])
                    .find(|&k| p.rowval[k] == c)
                    .ok_or_else(|| {
                        SqpError::InvalidProblem(format!("Hessian pattern: no diagonal entry {c}"))
                    })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let opts = QDLDLSettings {
            logical: true,
            regularize_enable: false,
            ..QDLDLSettings::default()
        };
        let factor = QDLDLFactorisation::new(p, Some(opts))
            .map_err(|e| SqpError::InvalidProblem(format!("Hessian pattern: {e}")))?;
        Ok(Self {
            factor,
            all: (0..p.nzval.len()).collect(),
            diag,
            n: p.n,
            factorizations: 0,
        })
    }

    /// Whether the matrix with values `values` (pattern order) is positive definite.
    pub(crate) fn is_definite(&mut self, values: &[f64]) -> bool {
        if !self.diag.iter().all(|&k| values[k] > 0.0) {
            return false;
        }
        self.factor.update_values(&self.all, values);
        self.factorizations += 1;
        self.factor.refactor().is_ok() && self.factor.positive_inertia() == self.n
    }
}

/// Adds to each diagonal entry of the upper-triangular matrix `(colptr, rowval, values)`
/// the amount making its row diagonally dominant; `row_sums` and `diag` are scratch and
/// diagonal positions.
pub(crate) fn gershgorin_shift(
    colptr: &[usize],
    rowval: &[usize],
    diag: &[usize],
    values: &mut [f64],
    row_sums: &mut [f64],
) {
    row_sums.fill(0.0);
    for col in 0..diag.len() {
        for k in colptr[col]..colptr[col + 1] {
            let row = rowval[k];
            if row != col {
                row_sums[row] += values[k].abs();
                row_sums[col] += values[k].abs();
            }
        }
    }
    for (&k, &sum) in diag.iter().zip(row_sums.iter()) {
        values[k] += (sum - values[k]).max(0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether the dense symmetric `a` is positive definite (Cholesky).
    fn cholesky_succeeds(mut a: Vec<Vec<f64>>) -> bool {
        let n = a.len();
        for j in 0..n {
            let d = a[j][j] - (0..j).map(|k| a[j][k] * a[j][k]).sum::<f64>();
            if d <= 0.0 {
                return false;
            }
            a[j][j] = d.sqrt();
            for i in j + 1..n {
                a[i][j] = (a[i][j] - (0..j).map(|k| a[i][k] * a[j][k]).sum::<f64>()) / a[j][j];
            }
        }
        true
    }

    #[test]
    fn inertia_test_agrees_with_cholesky_and_rejects_nonpositive_diagonals() {
        // Tridiagonal with a corner entry: tridiagonal-plus pattern, upper triangle.
        let n = 6;
        let mut colptr = vec![0];
        let mut rowval = Vec::new();
        for c in 0..n {
            if c == n - 1 {
                rowval.push(0);
            }
            if c > 0 {
                rowval.push(c - 1);
            }
            rowval.push(c);
            colptr.push(rowval.len());
        }
        let nnz = rowval.len();
        let p = CscMatrix::new(n, n, colptr.clone(), rowval.clone(), vec![0.0; nnz]);
        let mut test = InertiaTest::new(&p).unwrap();
        // (diagonal, off-diagonal, corner, definite): smallest eigenvalues 0.198, -0.574,
        // 0.0090 and -0.081 for the first four.
        let cases: [(f64, f64, f64, bool); 6] = [
            (2.0, -1.0, 0.5, true),
            (1.0, -0.9, 0.6, false),
            (1.0, 0.55, 0.0, true),
            (1.0, 0.6, 0.0, false),
            (0.0, 0.1, 0.0, false), // zero diagonal: rejected before factorising
            (-1.0, 0.0, 0.0, false),
        ];
        for (diag, off, corner, definite) in cases {
            let mut dense = vec![vec![0.0; n]; n];
            let mut values = vec![0.0; nnz];
            for c in 0..n {
                for k in colptr[c]..colptr[c + 1] {
                    let r = rowval[k];
                    values[k] = if r == c {
                        diag
                    } else if r + 1 == c {
                        off
                    } else {
                        corner
                    };
                    dense[r][c] = values[k];
                    dense[c][r] = values[k];
                }
            }
            let case = format!("diagonal {diag}, off-diagonal {off}, corner {corner}");
            assert_eq!(cholesky_succeeds(dense), definite, "{case}");
            assert_eq!(test.is_definite(&values), definite, "{case}");
        }
    }
}
