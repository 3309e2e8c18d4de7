//! A strictly convex QP with a known solution and multipliers: one major iteration.

mod common;

use rusttraj_sqp::{SqpSettings, SqpSolver, Status};
use rusttraj_transcription::Nlp;

/// `min 1/2 sum h_i (x_i - c_i)^2` s.t. `x1 + x2 + x3 = 3`, `x1 - x2 >= 1.5`,
/// `0 <= x1 <= 10`, `x2 >= -10`, `x3 <= 0.5`.
///
/// Built backwards from the KKT conditions: `x* = (2, 0.5, 0.5)`, `lambda = (-1, -2)`,
/// `z_hi = (0, 0, 0.5)`, and `c = x* + H^-1 (J'lambda + z_hi) = (-1, 1, 0.375)`.
struct ConvexQp {
    lo: Vec<f64>,
    hi: Vec<f64>,
    g_lo: Vec<f64>,
    g_hi: Vec<f64>,
    jac_rows: Vec<usize>,
    jac_cols: Vec<usize>,
    hess_rows: Vec<usize>,
    hess_cols: Vec<usize>,
}

const H: [f64; 3] = [1.0, 2.0, 4.0];
const C: [f64; 3] = [-1.0, 1.0, 0.375];

impl ConvexQp {
    fn new() -> Self {
        Self {
            lo: vec![0.0, -10.0, f64::NEG_INFINITY],
            hi: vec![10.0, f64::INFINITY, 0.5],
            g_lo: vec![3.0, 1.5],
            g_hi: vec![3.0, f64::INFINITY],
            jac_rows: vec![0, 0, 0, 1, 1],
            jac_cols: vec![0, 1, 2, 0, 1],
            // (1, 0) is a structural entry that is always zero: it must survive in P.
            hess_rows: vec![0, 1, 1, 2],
            hess_cols: vec![0, 0, 1, 2],
        }
    }
}

impl Nlp for ConvexQp {
    fn n(&self) -> usize {
        3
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
        (0..3).map(|i| 0.5 * H[i] * (x[i] - C[i]).powi(2)).sum()
    }
    fn gradient(&mut self, x: &[f64], grad: &mut [f64]) {
        for i in 0..3 {
            grad[i] = H[i] * (x[i] - C[i]);
        }
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) {
        g[0] = x[0] + x[1] + x[2];
        g[1] = x[0] - x[1];
    }
    fn jacobian_structure(&self) -> (&[usize], &[usize]) {
        (&self.jac_rows, &self.jac_cols)
    }
    fn jacobian_values(&mut self, _x: &[f64], v: &mut [f64]) {
        v.copy_from_slice(&[1.0, 1.0, 1.0, 1.0, -1.0]);
    }
    fn hessian_structure(&self) -> (&[usize], &[usize]) {
        (&self.hess_rows, &self.hess_cols)
    }
    fn hessian_values(&mut self, _x: &[f64], s: f64, _l: &[f64], v: &mut [f64]) {
        v.copy_from_slice(&[s * H[0], 0.0, s * H[1], s * H[2]]);
    }
}

fn assert_close(actual: &[f64], expected: &[f64], tol: f64, what: &str) {
    for (i, (a, e)) in actual.iter().zip(expected).enumerate() {
        assert!((a - e).abs() <= tol, "{what}[{i}] = {a}, expected {e}");
    }
}

#[test]
fn convex_qp_is_solved_in_one_iteration_with_exact_multipliers() {
    let mut nlp = ConvexQp::new();
    let mut solver = SqpSolver::new(SqpSettings::default()).unwrap();
    let r = solver.solve(&mut nlp, &[0.0, 0.0, 0.0]).unwrap();
    assert_eq!(r.status, Status::Solved);
    assert_eq!(r.stats.iterations, 1);
    assert_close(&r.y, &[2.0, 0.5, 0.5], 1e-8, "y");
    assert_close(&r.lambda, &[-1.0, -2.0], 1e-8, "lambda");
    assert_close(&r.z_lo, &[0.0, 0.0, 0.0], 1e-8, "z_lo");
    assert_close(&r.z_hi, &[0.0, 0.0, 0.5], 1e-8, "z_hi");
    let f_star = nlp.objective(&[2.0, 0.5, 0.5]);
    assert!((r.objective - f_star).abs() <= 1e-8 * f_star.abs());
    let (primal, dual, compl, sign) = common::kkt_check(&mut nlp, &r);
    assert!(primal <= 1e-8 && dual <= 1e-8 && compl <= 1e-8 && sign == 0.0);
}

#[test]
fn time_breakdown_adds_up_and_counters_are_filled() {
    let mut nlp = ConvexQp::new();
    let r = SqpSolver::new(SqpSettings::default())
        .unwrap()
        .solve(&mut nlp, &[0.0, 0.0, 0.0])
        .unwrap();
    let t = r.stats.time;
    assert_eq!(t.total(), t.evaluation + t.qp + t.line_search + t.other);
    assert!(t.qp > std::time::Duration::ZERO);
    assert!(r.stats.qp_solves >= 1);
    // Every QP not solved on a predicted active set takes interior-point iterations
    // (Clarabel's or the own method's).
    let cold = r.stats.qp_solves - r.stats.qp_warm_solves;
    assert!(cold >= 1);
    assert!(r.stats.qp_iterations + r.stats.qp_ipm_iterations >= cold);
}
