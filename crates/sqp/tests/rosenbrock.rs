//! Rosenbrock's function, unconstrained and on the disk `x^2 + y^2 <= 1.5`.

mod common;

use common::Rosenbrock;
use rusttraj_sqp::{SqpResult, SqpSettings, SqpSolver, Status};

const R2: f64 = 1.5;

fn gradient(x: f64, y: f64) -> (f64, f64) {
    (
        -2.0 * (1.0 - x) - 400.0 * x * (y - x * x),
        200.0 * (y - x * x),
    )
}

/// Independent reference: the only stationary point of Rosenbrock's function is (1, 1),
/// outside the disk, so the constrained minimiser lies on the circle `x = r cos t,
/// y = r sin t`. The best of a dense sampling in `t` brackets a root of `df/dt`, which
/// bisection finds to machine precision.
fn reference() -> (f64, f64, f64) {
    let r = R2.sqrt();
    let point = |t: f64| (r * t.cos(), r * t.sin());
    let f = |t: f64| {
        let (x, y) = point(t);
        Rosenbrock::f(x, y)
    };
    let df = |t: f64| {
        let (x, y) = point(t);
        let (gx, gy) = gradient(x, y);
        -gx * y + gy * x
    };
    let n = 20_000;
    let step = std::f64::consts::TAU / n as f64;
    let best = (0..n).min_by(|&a, &b| f(a as f64 * step).total_cmp(&f(b as f64 * step)));
    let t0 = best.unwrap() as f64 * step;
    let (mut a, mut b) = (t0 - step, t0 + step);
    assert!(df(a) < 0.0 && df(b) > 0.0);
    for _ in 0..200 {
        let c = 0.5 * (a + b);
        if df(c) < 0.0 {
            a = c;
        } else {
            b = c;
        }
    }
    let t = 0.5 * (a + b);
    let (x, y) = point(t);
    (x, y, f(t))
}

fn solve(options: &[(&str, &str)], r2: Option<f64>, y0: [f64; 2]) -> SqpResult {
    let mut settings = SqpSettings {
        tol: 1e-9,
        ..SqpSettings::default()
    };
    for &(name, value) in options {
        settings.set_option(name, value.into()).unwrap();
    }
    SqpSolver::new(settings)
        .unwrap()
        .solve(&mut Rosenbrock::new(r2), &y0)
        .unwrap()
}

fn check_constrained(r: &SqpResult) {
    let (x, y, f) = reference();
    assert!((x * x + y * y - R2).abs() < 1e-12);
    assert_eq!(r.status, Status::Solved, "{r:?}");
    assert!(
        (r.y[0] - x).abs() <= 1e-6 && (r.y[1] - y).abs() <= 1e-6,
        "{:?} vs ({x}, {y})",
        r.y
    );
    assert!(
        (r.objective - f).abs() <= 1e-9 * f.max(1.0),
        "{} vs {f}",
        r.objective
    );
    // Active upper bound: positive multiplier; stationarity grad f + 2 lambda (x, y) = 0.
    let lambda_ref = -gradient(x, y).1 / (2.0 * y);
    assert!(
        (r.lambda[0] - lambda_ref).abs() <= 1e-6,
        "{} vs {lambda_ref}",
        r.lambda[0]
    );
    let (primal, dual, compl, sign) = common::kkt_check(&mut Rosenbrock::new(Some(R2)), r);
    assert!(primal <= 1e-9 && dual <= 1e-8 && compl <= 1e-9 && sign == 0.0);
}

#[test]
fn reference_optimum_is_a_kkt_point() {
    let (x, y, f) = reference();
    let (gx, gy) = gradient(x, y);
    // grad f = -lambda * (2x, 2y) with the same lambda > 0 in both components.
    let (lx, ly) = (-gx / (2.0 * x), -gy / (2.0 * y));
    assert!(lx > 0.0 && (lx - ly).abs() <= 1e-12, "{lx} {ly}");
    // A minimum, not a maximum, along the circle; below f at (1, 1) scaled into the disk.
    assert!(f < Rosenbrock::f(x * 0.999, y * 0.999) && f < Rosenbrock::f(0.0, 0.0));
}

#[test]
fn disk_constrained_from_infeasible_start() {
    let r = solve(&[], Some(R2), [-1.2, 1.0]);
    check_constrained(&r);
    println!("augmented: {} iterations", r.stats.iterations);
}

#[test]
fn disk_constrained_from_origin() {
    check_constrained(&solve(&[], Some(R2), [0.0, 0.0]));
}

#[test]
fn disk_constrained_inertia_and_bfgs() {
    check_constrained(&solve(
        &[("convexification", "inertia")],
        Some(R2),
        [-1.2, 1.0],
    ));
    check_constrained(&solve(&[("hessian", "bfgs")], Some(R2), [-1.2, 1.0]));
}

#[test]
fn disk_constrained_with_kkt_inertia_from_three_starts() {
    for y0 in [[0.0, 0.0], [-1.2, 1.0], [3.0, -2.0]] {
        let r = solve(&[("convexification", "kkt_inertia")], Some(R2), y0);
        check_constrained(&r);
        println!(
            "kkt_inertia from {y0:?}: {} iterations, {} inertia corrections",
            r.stats.iterations, r.stats.qp_inertia_corrections
        );
    }
}

#[test]
fn kkt_inertia_shifts_the_indefinite_hessian_above_the_valley() {
    // Above the parabola y = x^2 + 0.005 the Rosenbrock Hessian is indefinite: from (0, 1)
    // and (0.5, 1) the warm QPs need the inertia control's shift, with and without the disk.
    let kkt = [("convexification", "kkt_inertia")];
    for y0 in [[0.0, 1.0], [0.5, 1.0]] {
        let r = solve(&kkt, None, y0);
        assert_eq!(r.status, Status::Solved, "{r:?}");
        assert!(
            (r.y[0] - 1.0).abs() <= 1e-6 && (r.y[1] - 1.0).abs() <= 1e-6,
            "{:?}",
            r.y
        );
        assert!(r.stats.qp_inertia_corrections > 0, "from {y0:?}: no shift");
        let r = solve(&kkt, Some(R2), y0);
        check_constrained(&r);
        assert!(
            r.stats.qp_inertia_corrections > 0,
            "disk from {y0:?}: no shift"
        );
        println!(
            "kkt_inertia on the disk from {y0:?}: {} iterations, {} inertia corrections",
            r.stats.iterations, r.stats.qp_inertia_corrections
        );
    }
}

#[test]
fn disk_constrained_with_the_filter_from_three_starts() {
    // Inside the disk, on the far side outside it, and far outside (theta = 17.5).
    for y0 in [[0.0, 0.0], [-1.2, 1.0], [3.0, -2.0]] {
        let r = solve(&[("globalization", "filter")], Some(R2), y0);
        check_constrained(&r);
        println!("filter from {y0:?}: {} iterations", r.stats.iterations);
    }
}

#[test]
fn disk_constrained_with_the_trust_region_from_three_starts() {
    for y0 in [[0.0, 0.0], [-1.2, 1.0], [3.0, -2.0]] {
        let r = solve(&[("globalization", "trust_region")], Some(R2), y0);
        check_constrained(&r);
        println!(
            "trust region from {y0:?}: {} iterations",
            r.stats.iterations
        );
    }
}

#[test]
fn unconstrained_from_standard_start() {
    let r = solve(&[], None, [-1.2, 1.0]);
    assert_eq!(r.status, Status::Solved, "{r:?}");
    assert!(
        (r.y[0] - 1.0).abs() <= 1e-6 && (r.y[1] - 1.0).abs() <= 1e-6,
        "{:?}",
        r.y
    );
    assert!(r.objective <= 1e-12);
}
