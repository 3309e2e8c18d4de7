//! Statuses other than `Solved`, and errors for malformed problems.

mod common;

use common::Hs71;
use rusttraj_sqp::{SqpError, SqpSettings, SqpSolver, Status};
use rusttraj_transcription::Nlp;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

/// `min (x - 2)^2 s.t. x^2 <= -1`: infeasible, with the violation stationary at `x = 0`.
struct NegativeSquare {
    b: Vec<f64>,
    g_lo: Vec<f64>,
    g_hi: Vec<f64>,
    coo: Vec<usize>,
}

impl NegativeSquare {
    fn new() -> Self {
        Self {
            b: vec![f64::NEG_INFINITY, f64::INFINITY],
            g_lo: vec![f64::NEG_INFINITY],
            g_hi: vec![-1.0],
            coo: vec![0],
        }
    }
}

impl Nlp for NegativeSquare {
    fn n(&self) -> usize {
        1
    }
    fn m(&self) -> usize {
        1
    }
    fn variable_bounds(&self) -> (&[f64], &[f64]) {
        (&self.b[..1], &self.b[1..])
    }
    fn constraint_bounds(&self) -> (&[f64], &[f64]) {
        (&self.g_lo, &self.g_hi)
    }
    fn objective(&mut self, y: &[f64]) -> f64 {
        (y[0] - 2.0).powi(2)
    }
    fn gradient(&mut self, y: &[f64], grad: &mut [f64]) {
        grad[0] = 2.0 * (y[0] - 2.0);
    }
    fn constraints(&mut self, y: &[f64], g: &mut [f64]) {
        g[0] = y[0] * y[0];
    }
    fn jacobian_structure(&self) -> (&[usize], &[usize]) {
        (&self.coo, &self.coo)
    }
    fn jacobian_values(&mut self, y: &[f64], v: &mut [f64]) {
        v[0] = 2.0 * y[0];
    }
    fn hessian_structure(&self) -> (&[usize], &[usize]) {
        (&self.coo, &self.coo)
    }
    fn hessian_values(&mut self, _y: &[f64], s: f64, l: &[f64], v: &mut [f64]) {
        v[0] = 2.0 * s + 2.0 * l[0];
    }
}

/// `min (x1 - 0.5)^2 + x2^2 s.t. x1 + x2 >= 3, 0 <= x <= 1`: linear and infeasible.
struct BoxedSum {
    lo: Vec<f64>,
    hi: Vec<f64>,
    g_lo: Vec<f64>,
    g_hi: Vec<f64>,
    jac: (Vec<usize>, Vec<usize>),
    hess: (Vec<usize>, Vec<usize>),
}

impl BoxedSum {
    fn new() -> Self {
        Self {
            lo: vec![0.0; 2],
            hi: vec![1.0; 2],
            g_lo: vec![3.0],
            g_hi: vec![f64::INFINITY],
            jac: (vec![0, 0], vec![0, 1]),
            hess: (vec![0, 1], vec![0, 1]),
        }
    }
}

impl Nlp for BoxedSum {
    fn n(&self) -> usize {
        2
    }
    fn m(&self) -> usize {
        1
    }
    fn variable_bounds(&self) -> (&[f64], &[f64]) {
        (&self.lo, &self.hi)
    }
    fn constraint_bounds(&self) -> (&[f64], &[f64]) {
        (&self.g_lo, &self.g_hi)
    }
    fn objective(&mut self, y: &[f64]) -> f64 {
        (y[0] - 0.5).powi(2) + y[1] * y[1]
    }
    fn gradient(&mut self, y: &[f64], grad: &mut [f64]) {
        grad[0] = 2.0 * (y[0] - 0.5);
        grad[1] = 2.0 * y[1];
    }
    fn constraints(&mut self, y: &[f64], g: &mut [f64]) {
        g[0] = y[0] + y[1];
    }
    fn jacobian_structure(&self) -> (&[usize], &[usize]) {
        (&self.jac.0, &self.jac.1)
    }
    fn jacobian_values(&mut self, _y: &[f64], v: &mut [f64]) {
        v.fill(1.0);
    }
    fn hessian_structure(&self) -> (&[usize], &[usize]) {
        (&self.hess.0, &self.hess.1)
    }
    fn hessian_values(&mut self, _y: &[f64], s: f64, _l: &[f64], v: &mut [f64]) {
        v.fill(2.0 * s);
    }
}

fn solver() -> SqpSolver {
    SqpSolver::new(SqpSettings::default()).unwrap()
}

#[test]
fn nonlinear_infeasible_problem_is_reported() {
    // The trust region (like merit) reaches the infeasible region's edge through elastic
    // steps with a growing penalty, whose minimiser x = 2 / (1 + nu) of f + nu theta stops
    // where the achievable reduction (about x^2) falls below 1e-6 of theta: its point is
    // the least violation to 1e-6 in theta, within 1e-3 in x.
    let cases = [
        ("exact", "funnel", 1e-6),
        ("bfgs", "funnel", 1e-6),
        ("exact", "filter", 1e-6),
        ("exact", "trust_region", 1e-3),
    ];
    for (hessian, globalization, x_tol) in cases {
        let mut settings = SqpSettings::default();
        settings.set_option("hessian", hessian.into()).unwrap();
        settings
            .set_option("globalization", globalization.into())
            .unwrap();
        let r = SqpSolver::new(settings)
            .unwrap()
            .solve(&mut NegativeSquare::new(), &[1.0])
            .unwrap();
        assert_eq!(
            r.status,
            Status::Infeasible,
            "{hessian} {globalization}: {r:?}"
        );
        // The violation x^2 + 1 is minimised at x = 0.
        assert!(
            r.y[0].abs() <= x_tol,
            "{hessian} {globalization}: {:?}",
            r.y
        );
        assert!((r.kkt.primal_infeasibility - 1.0).abs() <= 1e-6);
    }
}

#[test]
fn linear_infeasible_problem_is_reported() {
    for globalization in ["funnel", "filter", "trust_region"] {
        let mut settings = SqpSettings::default();
        settings
            .set_option("globalization", globalization.into())
            .unwrap();
        let r = SqpSolver::new(settings)
            .unwrap()
            .solve(&mut BoxedSum::new(), &[0.2, 0.3])
            .unwrap();
        assert_eq!(r.status, Status::Infeasible, "{globalization}: {r:?}");
        assert!(
            (r.y[0] - 1.0).abs() <= 1e-6 && (r.y[1] - 1.0).abs() <= 1e-6,
            "{globalization}: {:?}",
            r.y
        );
        assert!((r.kkt.primal_infeasibility - 1.0).abs() <= 1e-6);
    }
}

#[test]
fn one_iteration_limit() {
    let settings = SqpSettings {
        max_iter: 1,
        ..SqpSettings::default()
    };
    let r = SqpSolver::new(settings)
        .unwrap()
        .solve(&mut Hs71::new(), &Hs71::START)
        .unwrap();
    assert_eq!(r.status, Status::IterationLimit);
    assert_eq!(r.stats.iterations, 1);
}

#[test]
fn wall_time_limit_is_a_status() {
    let mut settings = SqpSettings::default();
    settings.set_option("max_wall_time", 1e-9.into()).unwrap();
    let r = SqpSolver::new(settings)
        .unwrap()
        .solve(&mut Hs71::new(), &Hs71::START)
        .unwrap();
    assert_eq!(r.status, Status::TimeLimit);
    assert_eq!(r.status.as_str(), "time_limit");
    assert_eq!(r.stats.iterations, 0);
    let mut unlimited = SqpSettings::default();
    unlimited
        .set_option("max_wall_time", f64::INFINITY.into())
        .unwrap();
    let r = SqpSolver::new(unlimited)
        .unwrap()
        .solve(&mut Hs71::new(), &Hs71::START)
        .unwrap();
    assert_eq!(r.status, Status::Solved);
    assert!(SqpSettings::default()
        .set_option("max_wall_time", 0.0.into())
        .is_err());
}

#[test]
fn interrupt_flag_set_before_the_solve() {
    let flag = Arc::new(AtomicBool::new(true));
    let mut solver = solver();
    solver.set_interrupt(flag);
    let r = solver.solve(&mut Hs71::new(), &Hs71::START).unwrap();
    assert_eq!(r.status, Status::Interrupted);
    assert_eq!(r.stats.iterations, 0);
    // HS71's start (1, 5, 5, 1) lies on its bounds 1 <= x <= 5: it is pushed inside by
    // min(0.01 max(1, |bound|), 0.01 (5 - 1)), as IPOPT does.
    let pushed = [1.01, 4.96, 4.96, 1.01];
    for (a, e) in r.y.iter().zip(pushed) {
        assert!((a - e).abs() <= 1e-15, "{:?}", r.y);
    }
}

#[test]
fn bound_push_zero_keeps_the_start_on_its_bounds() {
    let mut settings = SqpSettings::default();
    settings.set_option("bound_push", 0.0.into()).unwrap();
    let mut solver = SqpSolver::new(settings).unwrap();
    solver.set_interrupt(Arc::new(AtomicBool::new(true)));
    let r = solver.solve(&mut Hs71::new(), &Hs71::START).unwrap();
    assert_eq!(r.y, Hs71::START);
    assert!(SqpSettings::default()
        .set_option("bound_push", 0.5.into())
        .is_err());
}

#[test]
fn interrupt_flag_set_during_the_solve() {
    let flag = Arc::new(AtomicBool::new(false));
    let mut solver = solver();
    solver.set_interrupt(flag.clone());
    let seen = Arc::new(AtomicUsize::new(0));
    let counter = seen.clone();
    solver.set_callback(move |info| {
        counter.store(info.iteration, Ordering::Relaxed);
        if info.iteration == 2 {
            flag.store(true, Ordering::Relaxed);
        }
        true
    });
    let r = solver.solve(&mut Hs71::new(), &Hs71::START).unwrap();
    assert_eq!(r.status, Status::Interrupted);
    assert_eq!(r.stats.iterations, 3);
    assert_eq!(seen.load(Ordering::Relaxed), 2);
}

#[test]
fn callback_returning_false_interrupts() {
    let mut solver = solver();
    solver.set_callback(|info| info.iteration < 1);
    let r = solver.solve(&mut Hs71::new(), &Hs71::START).unwrap();
    assert_eq!(r.status, Status::Interrupted);
    assert_eq!(r.stats.iterations, 1);
}

#[test]
fn non_finite_start_values_are_a_numerical_failure() {
    // sqrt(-1) in the objective: the NLP cannot be evaluated at the start.
    struct Nan(Hs71);
    impl Nlp for Nan {
        fn n(&self) -> usize {
            self.0.n()
        }
        fn m(&self) -> usize {
            self.0.m()
        }
        fn variable_bounds(&self) -> (&[f64], &[f64]) {
            self.0.variable_bounds()
        }
        fn constraint_bounds(&self) -> (&[f64], &[f64]) {
            self.0.constraint_bounds()
        }
        fn objective(&mut self, y: &[f64]) -> f64 {
            (-y[0]).sqrt()
        }
        fn gradient(&mut self, y: &[f64], grad: &mut [f64]) {
            self.0.gradient(y, grad)
        }
        fn constraints(&mut self, y: &[f64], g: &mut [f64]) {
            self.0.constraints(y, g)
        }
        fn jacobian_structure(&self) -> (&[usize], &[usize]) {
            self.0.jacobian_structure()
        }
        fn jacobian_values(&mut self, y: &[f64], v: &mut [f64]) {
            self.0.jacobian_values(y, v)
        }
        fn hessian_structure(&self) -> (&[usize], &[usize]) {
            self.0.hessian_structure()
        }
        fn hessian_values(&mut self, y: &[f64], s: f64, l: &[f64], v: &mut [f64]) {
            self.0.hessian_values(y, s, l, v)
        }
    }
    let r = solver().solve(&mut Nan(Hs71::new()), &Hs71::START).unwrap();
    assert_eq!(r.status, Status::NumericalFailure);
}

#[test]
fn malformed_problems_are_errors() {
    let err = solver().solve(&mut Hs71::new(), &[1.0, 2.0]).unwrap_err();
    assert!(matches!(err, SqpError::InvalidProblem(_)), "{err}");
    assert!(err.to_string().contains("4 finite entries"), "{err}");
    let err = solver()
        .solve(&mut Hs71::new(), &[1.0, f64::NAN, 1.0, 1.0])
        .unwrap_err();
    assert!(matches!(err, SqpError::InvalidProblem(_)), "{err}");
}
