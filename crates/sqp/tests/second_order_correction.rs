//! The Maratos example (Nocedal & Wright, Example 15.4): full SQP steps from points on the
//! constraint increase the l1 merit function; the second-order correction restores them.

use rusttraj_sqp::{Globalization, SqpResult, SqpSettings, SqpSolver, Status};
use rusttraj_transcription::Nlp;

/// `min 2 (x1^2 + x2^2 - 1) - x1 s.t. x1^2 + x2^2 = 1`: solution (1, 0), `lambda = -3/2`.
struct Maratos {
    free: Vec<f64>,
    g_b: Vec<f64>,
    jac: (Vec<usize>, Vec<usize>),
    hess: (Vec<usize>, Vec<usize>),
}

impl Maratos {
    fn new() -> Self {
        Self {
            free: vec![
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
                f64::INFINITY,
                f64::INFINITY,
            ],
            g_b: vec![1.0],
            jac: (vec![0, 0], vec![0, 1]),
            hess: (vec![0, 1], vec![0, 1]),
        }
    }
}

impl Nlp for Maratos {
    fn n(&self) -> usize {
        2
    }
    fn m(&self) -> usize {
        1
    }
    fn variable_bounds(&self) -> (&[f64], &[f64]) {
        (&self.free[..2], &self.free[2..])
    }
    fn constraint_bounds(&self) -> (&[f64], &[f64]) {
        (&self.g_b, &self.g_b)
    }
    fn objective(&mut self, y: &[f64]) -> f64 {
        2.0 * (y[0] * y[0] + y[1] * y[1] - 1.0) - y[0]
    }
    fn gradient(&mut self, y: &[f64], grad: &mut [f64]) {
        grad[0] = 4.0 * y[0] - 1.0;
        grad[1] = 4.0 * y[1];
    }
    fn constraints(&mut self, y: &[f64], g: &mut [f64]) {
        g[0] = y[0] * y[0] + y[1] * y[1];
    }
    fn jacobian_structure(&self) -> (&[usize], &[usize]) {
        (&self.jac.0, &self.jac.1)
    }
    fn jacobian_values(&mut self, y: &[f64], v: &mut [f64]) {
        v[0] = 2.0 * y[0];
        v[1] = 2.0 * y[1];
    }
    fn hessian_structure(&self) -> (&[usize], &[usize]) {
        (&self.hess.0, &self.hess.1)
    }
    fn hessian_values(&mut self, _y: &[f64], s: f64, l: &[f64], v: &mut [f64]) {
        v.fill(4.0 * s + 2.0 * l[0]);
    }
}

fn solve(globalization: Globalization, soc: bool, theta: f64) -> (SqpResult, Vec<f64>) {
    let settings = SqpSettings {
        globalization,
        second_order_correction: soc,
        tol: 1e-10,
        ..SqpSettings::default()
    };
    let mut solver = SqpSolver::new(settings).unwrap();
    let steps = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let log = steps.clone();
    solver.set_callback(move |info| {
        log.lock().unwrap().push(info.step_length);
        true
    });
    let r = solver
        .solve(&mut Maratos::new(), &[theta.cos(), theta.sin()])
        .unwrap();
    let steps = steps.lock().unwrap().clone();
    (r, steps)
}

#[test]
fn second_order_correction_keeps_full_steps() {
    for globalization in [
        Globalization::Merit,
        Globalization::Funnel,
        Globalization::Filter,
        Globalization::TrustRegion,
    ] {
        for theta in [0.3, 0.8] {
            let (with, steps_with) = solve(globalization, true, theta);
            let (without, steps_without) = solve(globalization, false, theta);
            for r in [&with, &without] {
                assert_eq!(r.status, Status::Solved, "{r:?}");
                assert!(
                    (r.y[0] - 1.0).abs() <= 1e-8 && r.y[1].abs() <= 1e-8,
                    "{:?}",
                    r.y
                );
                assert!((r.lambda[0] + 1.5).abs() <= 1e-8, "{:?}", r.lambda);
            }
            println!(
                "{globalization:?} theta {theta}: {} iterations with SOC (steps {steps_with:?}), {} without ({steps_without:?})",
                with.stats.iterations, without.stats.iterations
            );
            // Fewer shortened steps, and none in the tail.
            let short = |steps: &[f64]| steps[1..].iter().filter(|&&a| a < 1.0).count();
            assert!(steps_with[steps_with.len() - 3..].iter().all(|&a| a == 1.0));
            if globalization == Globalization::Merit {
                assert!(with.stats.iterations < without.stats.iterations);
                assert!(short(&steps_with) < short(&steps_without));
            } else if globalization == Globalization::TrustRegion {
                // Without the correction the radius shrinks after rejected full steps.
                assert!(with.stats.iterations <= without.stats.iterations);
            } else {
                // The funnel accepts a violation increase inside its bound and the filter
                // one that the objective pays for, so the full step is often accepted
                // without the correction: the correction must not hurt.
                assert!(with.stats.iterations <= without.stats.iterations);
                assert!(short(&steps_with) <= short(&steps_without));
            }
        }
    }
}
