//! Test NLPs and an independent KKT check through the `Nlp` trait.

#![allow(dead_code)]

use rusttraj_sqp::SqpResult;
use rusttraj_transcription::Nlp;

/// Independent KKT residuals of a result, unscaled:
/// (max violation, |grad J + J'lambda - z_lo + z_hi|_inf, max complementarity product,
/// worst multiplier-sign violation).
pub fn kkt_check(nlp: &mut dyn Nlp, r: &SqpResult) -> (f64, f64, f64, f64) {
    let (n, m) = (nlp.n(), nlp.m());
    let y = &r.y;
    let (y_lo, y_hi) = {
        let (a, b) = nlp.variable_bounds();
        (a.to_vec(), b.to_vec())
    };
    let (g_lo, g_hi) = {
        let (a, b) = nlp.constraint_bounds();
        (a.to_vec(), b.to_vec())
    };
    let (rows, cols) = {
        let (a, b) = nlp.jacobian_structure();
        (a.to_vec(), b.to_vec())
    };
    let mut g = vec![0.0; m];
    nlp.constraints(y, &mut g);
    let mut grad = vec![0.0; n];
    nlp.gradient(y, &mut grad);
    let mut jac = vec![0.0; rows.len()];
    nlp.jacobian_values(y, &mut jac);

    let mut primal = 0.0_f64;
    for i in 0..m {
        primal = primal.max(g_lo[i] - g[i]).max(g[i] - g_hi[i]);
    }
    for j in 0..n {
        primal = primal.max(y_lo[j] - y[j]).max(y[j] - y_hi[j]);
    }
    let mut stat = grad.clone();
    for k in 0..rows.len() {
        stat[cols[k]] += jac[k] * r.lambda[rows[k]];
    }
    for ((s, &hi), &lo) in stat.iter_mut().zip(&r.z_hi).zip(&r.z_lo) {
        *s += hi - lo;
    }
    let dual = stat.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    let mut compl = 0.0_f64;
    let mut sign = 0.0_f64;
    for i in 0..m {
        let l = r.lambda[i];
        if g_lo[i] == g_hi[i] {
            continue;
        }
        if l > 0.0 {
            if g_hi[i].is_finite() {
                compl = compl.max(l * (g_hi[i] - g[i]).abs());
            } else {
                sign = sign.max(l);
            }
        } else if l < 0.0 {
            if g_lo[i].is_finite() {
                compl = compl.max(-l * (g[i] - g_lo[i]).abs());
            } else {
                sign = sign.max(-l);
            }
        }
    }
    for j in 0..n {
        sign = sign.max(-r.z_lo[j]).max(-r.z_hi[j]);
        if y_lo[j].is_finite() {
            compl = compl.max(r.z_lo[j] * (y[j] - y_lo[j]).abs());
        } else {
            sign = sign.max(r.z_lo[j].abs());
        }
        if y_hi[j].is_finite() {
            compl = compl.max(r.z_hi[j] * (y_hi[j] - y[j]).abs());
        } else {
            sign = sign.max(r.z_hi[j].abs());
        }
    }
    (primal.max(0.0), dual, compl, sign)
}

/// Hock-Schittkowski problem 71.
pub struct Hs71 {
    lo: Vec<f64>,
    hi: Vec<f64>,
    g_lo: Vec<f64>,
    g_hi: Vec<f64>,
    jac_rows: Vec<usize>,
    jac_cols: Vec<usize>,
    hess_rows: Vec<usize>,
    hess_cols: Vec<usize>,
}

impl Hs71 {
    pub const X_STAR: [f64; 4] = [1.0, 4.742_999_63, 3.821_149_98, 1.379_408_29];
    pub const F_STAR: f64 = 17.014_017_3;
    pub const START: [f64; 4] = [1.0, 5.0, 5.0, 1.0];

    pub fn new() -> Self {
        let mut hess_rows = Vec::new();
        let mut hess_cols = Vec::new();
        for r in 0..4 {
            for c in 0..=r {
                hess_rows.push(r);
                hess_cols.push(c);
            }
        }
        Self {
            lo: vec![1.0; 4],
            hi: vec![5.0; 4],
            g_lo: vec![25.0, 40.0],
            g_hi: vec![f64::INFINITY, 40.0],
            jac_rows: vec![0, 0, 0, 0, 1, 1, 1, 1],
            jac_cols: vec![0, 1, 2, 3, 0, 1, 2, 3],
            hess_rows,
            hess_cols,
        }
    }
}

impl Nlp for Hs71 {
    fn n(&self) -> usize {
        4
    }
    fn m(&self) -> usize {
        2
    }
    fn variable_bounds(&self) -> (&[f64], &[f64]) {
        (&self.lo, &self.hi)
    }
    fn constraint_bounds(&self) -> (&[f64], &[f64]) {
        (&self.g_lo, &self.g_hi)
    }
    fn objective(&mut self, x: &[f64]) -> f64 {
        x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2]
    }
    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) {
        grad[0] = x[3] * (2.0 * x[0] + x[1] + x[2]);
        grad[1] = x[0] * x[3];
        grad[2] = x[0] * x[3] + 1.0;
        grad[3] = x[0] * (x[0] + x[1] + x[2]);
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) {
        g[0] = x[0] * x[1] * x[2] * x[3];
        g[1] = x.iter().map(|v| v * v).sum();
    }
    fn jacobian_structure(&self) -> (&[usize], &[usize]) {
        (&self.jac_rows, &self.jac_cols)
    }
    fn jacobian_values(&mut self, x: &[f64], v: &mut [f64]) {
        v[0] = x[1] * x[2] * x[3];
        v[1] = x[0] * x[2] * x[3];
        v[2] = x[0] * x[1] * x[3];
        v[3] = x[0] * x[1] * x[2];
        for j in 0..4 {
            v[4 + j] = 2.0 * x[j];
        }
    }
    fn hessian_structure(&self) -> (&[usize], &[usize]) {
        (&self.hess_rows, &self.hess_cols)
    }
    fn hessian_values(&mut self, x: &[f64], s: f64, l: &[f64], v: &mut [f64]) {
        // Order: (0,0) (1,0) (1,1) (2,0) (2,1) (2,2) (3,0) (3,1) (3,2) (3,3).
        v[0] = s * 2.0 * x[3] + l[1] * 2.0;
        v[1] = s * x[3] + l[0] * x[2] * x[3];
        v[2] = l[1] * 2.0;
        v[3] = s * x[3] + l[0] * x[1] * x[3];
        v[4] = l[0] * x[0] * x[3];
        v[5] = l[1] * 2.0;
        v[6] = s * (2.0 * x[0] + x[1] + x[2]) + l[0] * x[1] * x[2];
        v[7] = s * x[0] + l[0] * x[0] * x[2];
        v[8] = s * x[0] + l[0] * x[0] * x[1];
        v[9] = l[1] * 2.0;
    }
}

/// Rosenbrock's function `(1 - x)^2 + 100 (y - x^2)^2` subject to `x^2 + y^2 <= r2`
/// (no constraint if `r2` is `None`).
pub struct Rosenbrock {
    lo: Vec<f64>,
    hi: Vec<f64>,
    g_lo: Vec<f64>,
    g_hi: Vec<f64>,
    jac_rows: Vec<usize>,
    jac_cols: Vec<usize>,
    hess_rows: Vec<usize>,
    hess_cols: Vec<usize>,
}

impl Rosenbrock {
    pub fn new(r2: Option<f64>) -> Self {
        let m = usize::from(r2.is_some());
        Self {
            lo: vec![f64::NEG_INFINITY; 2],
            hi: vec![f64::INFINITY; 2],
            g_lo: vec![f64::NEG_INFINITY; m],
            g_hi: r2.into_iter().collect(),
            jac_rows: vec![0; 2 * m],
            jac_cols: if m == 1 { vec![0, 1] } else { vec![] },
            hess_rows: vec![0, 1, 1],
            hess_cols: vec![0, 0, 1],
        }
    }

    pub fn f(x: f64, y: f64) -> f64 {
        (1.0 - x).powi(2) + 100.0 * (y - x * x).powi(2)
    }
}

impl Nlp for Rosenbrock {
    fn n(&self) -> usize {
        2
    }
    fn m(&self) -> usize {
        self.g_hi.len()
    }
    fn variable_bounds(&self) -> (&[f64], &[f64]) {
        (&self.lo, &self.hi)
    }
    fn constraint_bounds(&self) -> (&[f64], &[f64]) {
        (&self.g_lo, &self.g_hi)
    }
    fn objective(&mut self, x: &[f64]) -> f64 {
        Self::f(x[0], x[1])
    }
    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) {
        grad[0] = -2.0 * (1.0 - x[0]) - 400.0 * x[0] * (x[1] - x[0] * x[0]);
        grad[1] = 200.0 * (x[1] - x[0] * x[0]);
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) {
        if let Some(g0) = g.first_mut() {
            *g0 = x[0] * x[0] + x[1] * x[1];
        }
    }
    fn jacobian_structure(&self) -> (&[usize], &[usize]) {
        (&self.jac_rows, &self.jac_cols)
    }
    fn jacobian_values(&mut self, x: &[f64], v: &mut [f64]) {
        if v.len() == 2 {
            v[0] = 2.0 * x[0];
            v[1] = 2.0 * x[1];
        }
    }
    fn hessian_structure(&self) -> (&[usize], &[usize]) {
        (&self.hess_rows, &self.hess_cols)
    }
    fn hessian_values(&mut self, x: &[f64], s: f64, l: &[f64], v: &mut [f64]) {
        let lc = l.first().copied().unwrap_or(0.0);
        v[0] = s * (2.0 - 400.0 * x[1] + 1200.0 * x[0] * x[0]) + 2.0 * lc;
        v[1] = s * (-400.0 * x[0]);
        v[2] = s * 200.0 + 2.0 * lc;
    }
}
