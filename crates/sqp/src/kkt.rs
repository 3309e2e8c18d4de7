//! KKT residuals and the termination test, scaled as in IPOPT.
//!
//! With `s_max = 100`, `s_d = max(s_max, (|lambda|_1 + |z_lo|_1 + |z_hi|_1) / (m + n)) / s_max`
//! and `s_c = max(s_max, (|z_lo|_1 + |z_hi|_1 + |lambda_I|_1) / (n + m_I)) / s_max`
//! (`lambda_I`: multipliers of the `m_I` inequality constraints):
//! - primal infeasibility: the largest violation of a constraint or variable bound;
//! - dual infeasibility: `|grad J + J_g' lambda - z_lo + z_hi|_inf / s_d`;
//! - complementarity: the largest product of a multiplier and the distance to its bound,
//!   divided by `s_c`.

use crate::coo::CooPattern;
use crate::layout::Layout;

/// IPOPT's multiplier-scaling threshold `s_max`.
const S_MAX: f64 = 100.0;

/// KKT residuals of a primal-dual point.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct KktResiduals {
    /// Largest constraint or bound violation (unscaled).
    pub primal_infeasibility: f64,
    /// Scaled dual infeasibility `|grad L|_inf / s_d`.
    pub dual_infeasibility: f64,
    /// Scaled complementarity.
    pub complementarity: f64,
    /// The dual scaling factor `s_d` (>= 1).
    pub dual_scaling: f64,
}

impl KktResiduals {
    /// Whether all three residuals are at most `tol`.
    pub fn satisfied(&self, tol: f64) -> bool {
        self.primal_infeasibility <= tol
            && self.dual_infeasibility <= tol
            && self.complementarity <= tol
    }
}

/// The primal-dual point and derivatives the residuals are computed from.
pub(crate) struct KktPoint<'a> {
    pub y: &'a [f64],
    pub g: &'a [f64],
    pub grad: &'a [f64],
    pub jac: &'a [f64],
    pub lambda: &'a [f64],
    pub z_lo: &'a [f64],
    pub z_hi: &'a [f64],
}

/// Residuals at `p`; `work` (length n) is scratch for the Lagrangian gradient.
pub(crate) fn residuals(
    layout: &Layout,
    jac: &CooPattern,
    p: &KktPoint<'_>,
    work: &mut [f64],
) -> KktResiduals {
    let (n, m) = (layout.n(), layout.m());
    let mut primal = layout.max_violation(p.g);
    for j in 0..n {
        primal = primal
            .max(layout.y_lo[j] - p.y[j])
            .max(p.y[j] - layout.y_hi[j]);
    }

    work.copy_from_slice(p.grad);
    jac.add_mul_transpose(p.jac, p.lambda, work);
    for ((w, &hi), &lo) in work.iter_mut().zip(p.z_hi).zip(p.z_lo) {
        *w += hi - lo;
    }
    let dual = work.iter().fold(0.0_f64, |a, v| a.max(v.abs()));

    let mut compl = 0.0_f64;
    let mut ineq_sum = 0.0;
    let mut n_ineq = 0;
    for i in 0..m {
        let (lo, hi, v, l) = (layout.g_lo[i], layout.g_hi[i], p.g[i], p.lambda[i]);
        if lo == hi {
            continue;
        }
        n_ineq += 1;
        ineq_sum += l.abs();
        if l > 0.0 && hi.is_finite() {
            compl = compl.max(l * (hi - v).abs());
        }
        if l < 0.0 && lo.is_finite() {
            compl = compl.max(-l * (v - lo).abs());
        }
    }
    for j in 0..n {
        let (lo, hi, v) = (layout.y_lo[j], layout.y_hi[j], p.y[j]);
        if lo.is_finite() {
            compl = compl.max(p.z_lo[j] * (v - lo).abs());
        }
        if hi.is_finite() {
            compl = compl.max(p.z_hi[j] * (hi - v).abs());
        }
    }

    let z_sum: f64 = p.z_lo.iter().chain(p.z_hi).map(|v| v.abs()).sum();
    let lambda_sum: f64 = p.lambda.iter().map(|v| v.abs()).sum();
    let s_d = scaling(lambda_sum + z_sum, n + m);
    let s_c = scaling(z_sum + ineq_sum, n + n_ineq);
    KktResiduals {
        primal_infeasibility: primal.max(0.0),
        dual_infeasibility: dual / s_d,
        complementarity: compl / s_c,
        dual_scaling: s_d,
    }
}

/// `max(s_max, sum / count) / s_max`.
fn scaling(sum: f64, count: usize) -> f64 {
    let mean = if count > 0 { sum / count as f64 } else { 0.0 };
    mean.max(S_MAX) / S_MAX
}
