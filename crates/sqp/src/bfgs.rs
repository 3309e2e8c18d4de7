//! Dense damped BFGS approximation of the Lagrangian Hessian (Powell damping, Nocedal &
//! Wright Procedure 18.2), kept positive definite.

use crate::error::SqpError;

/// A dense symmetric positive definite `n x n` matrix `B`, row-major.
#[derive(Debug, Clone)]
pub(crate) struct DenseBfgs {
    n: usize,
    b: Vec<f64>,
    bs: Vec<f64>,
    r_bar: Vec<f64>,
    updated: bool,
}

/// Largest NLP the dense BFGS accepts. Its matrix, the dense upper triangle of the QP's
/// `P` and the QP factorisation all grow with `n^2`: at this size they take about 1 GiB.
pub(crate) const MAX_VARIABLES: usize = 5000;

impl DenseBfgs {
    /// Checks, before anything dense is allocated, that `n` variables are within
    /// [`MAX_VARIABLES`]; the error names the option and the size it would need.
    pub(crate) fn check_size(n: usize) -> Result<(), SqpError> {
        if n <= MAX_VARIABLES {
            return Ok(());
        }
        let gib = 5.0 * 8.0 * (n as f64).powi(2) / f64::from(1u32 << 30);
        Err(SqpError::InvalidProblem(format!(
            "hessian = \"bfgs\" keeps dense {n} x {n} matrices (about {gib:.1} GiB); it \
             accepts at most {MAX_VARIABLES} variables: use hessian = \"exact\" (fewer nodes \
             also work)"
        )))
    }

    /// `B = I`.
    pub(crate) fn new(n: usize) -> Self {
        let mut b = vec![0.0; n * n];
        for i in 0..n {
            b[i * n + i] = 1.0;
        }
        Self {
            n,
            b,
            bs: vec![0.0; n],
            r_bar: vec![0.0; n],
            updated: false,
        }
    }

    /// Entry `(i, j)` of `B`.
    pub(crate) fn get(&self, i: usize, j: usize) -> f64 {
        self.b[i * self.n + j]
    }

    /// Damped update with the step `s` and the Lagrangian-gradient change `r`. Before the
    /// first update `B` is rescaled to `(r'r / s'r) I` when `s'r > 0`. Degenerate steps are
    /// skipped.
    pub(crate) fn update(&mut self, s: &[f64], r: &[f64]) {
        let n = self.n;
        let sr = dot(s, r);
        if !self.updated && sr > 0.0 {
            let scale = dot(r, r) / sr;
            if scale.is_finite() && scale > 0.0 {
                for i in 0..n {
                    self.b[i * n + i] = scale;
                }
            }
        }
        for i in 0..n {
            self.bs[i] = dot(&self.b[i * n..(i + 1) * n], s);
        }
        let sbs = dot(s, &self.bs);
        if !(sbs > 0.0 && sbs.is_finite() && sr.is_finite()) {
            return;
        }
        let theta = if sr >= 0.2 * sbs {
            1.0
        } else {
            0.8 * sbs / (sbs - sr)
        };
        for ((rb, &ri), &bsi) in self.r_bar.iter_mut().zip(r).zip(&self.bs) {
            *rb = theta * ri + (1.0 - theta) * bsi;
        }
        let sr_bar = dot(s, &self.r_bar);
        if sr_bar.is_nan() || sr_bar <= 0.0 {
            return;
        }
        for i in 0..n {
            for j in 0..n {
                self.b[i * n + j] +=
                    self.r_bar[i] * self.r_bar[j] / sr_bar - self.bs[i] * self.bs[j] / sbs;
            }
        }
        self.updated = true;
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}
