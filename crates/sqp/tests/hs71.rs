//! Hock-Schittkowski 71 with every Hessian option.

mod common;

use common::Hs71;
use rusttraj_sqp::{SqpResult, SqpSettings, SqpSolver, Status};

fn solve(options: &[(&str, &str)]) -> SqpResult {
    let mut settings = SqpSettings::default();
    for &(name, value) in options {
        settings.set_option(name, value.into()).unwrap();
    }
    let mut nlp = Hs71::new();
    SqpSolver::new(settings)
        .unwrap()
        .solve(&mut nlp, &Hs71::START)
        .unwrap()
}

fn check(r: &SqpResult) {
    assert_eq!(r.status, Status::Solved, "{r:?}");
    let rel = (r.objective - Hs71::F_STAR).abs() / Hs71::F_STAR;
    assert!(
        rel <= 1e-6,
        "objective {} (relative error {rel})",
        r.objective
    );
    for (a, e) in r.y.iter().zip(Hs71::X_STAR) {
        assert!((a - e).abs() <= 1e-5, "y = {:?}", r.y);
    }
    let (primal, dual, compl, sign) = common::kkt_check(&mut Hs71::new(), r);
    assert!(primal <= 1e-6, "primal infeasibility {primal}");
    assert!(dual <= 1e-6, "dual infeasibility {dual}");
    assert!(compl <= 1e-6, "complementarity {compl}");
    assert_eq!(sign, 0.0);
    assert!(r.kkt.satisfied(1e-6));
    // IPOPT's multipliers for HS71.
    assert!(
        (r.lambda[0] + 0.552_293_66).abs() <= 1e-5,
        "lambda = {:?}",
        r.lambda
    );
    assert!(
        (r.lambda[1] - 0.161_468_56).abs() <= 1e-5,
        "lambda = {:?}",
        r.lambda
    );
    assert!(
        (r.z_lo[0] - 1.087_871_21).abs() <= 1e-5,
        "z_lo = {:?}",
        r.z_lo
    );
}

#[test]
fn hs71_default_exact_hessian_augmented() {
    let r = solve(&[]);
    check(&r);
    // The augmented convexification recovers the Newton-SQP step: few iterations.
    assert!(
        r.stats.iterations <= 15,
        "{} iterations",
        r.stats.iterations
    );
    println!("augmented: {} iterations", r.stats.iterations);
}

#[test]
fn hs71_filter_reaches_the_funnel_optimum() {
    let filter = solve(&[("globalization", "filter")]);
    let funnel = solve(&[("globalization", "funnel")]);
    check(&filter);
    check(&funnel);
    assert!((filter.objective - funnel.objective).abs() <= 1e-9 * Hs71::F_STAR);
    for (a, b) in filter.y.iter().zip(&funnel.y) {
        assert!((a - b).abs() <= 1e-6, "{:?} vs {:?}", filter.y, funnel.y);
    }
    println!(
        "filter: {} iterations, funnel: {}",
        filter.stats.iterations, funnel.stats.iterations
    );
}

#[test]
fn hs71_trust_region_reaches_the_funnel_optimum() {
    let trust = solve(&[("globalization", "trust_region")]);
    let funnel = solve(&[("globalization", "funnel")]);
    check(&trust);
    assert!((trust.objective - funnel.objective).abs() <= 1e-9 * Hs71::F_STAR);
    for (a, b) in trust.y.iter().zip(&funnel.y) {
        assert!((a - b).abs() <= 1e-6, "{:?} vs {:?}", trust.y, funnel.y);
    }
    println!(
        "trust region: {} iterations ({} QPs), funnel: {}",
        trust.stats.iterations, trust.stats.qp_solves, funnel.stats.iterations
    );
}

#[test]
fn hs71_exact_hessian_inertia_regularization() {
    let r = solve(&[("convexification", "inertia")]);
    check(&r);
    println!("inertia: {} iterations", r.stats.iterations);
}

#[test]
fn hs71_kkt_inertia_reaches_the_augmented_optimum() {
    let kkt = solve(&[("convexification", "kkt_inertia")]);
    let augmented = solve(&[]);
    check(&kkt);
    assert!((kkt.objective - augmented.objective).abs() <= 1e-9 * Hs71::F_STAR);
    for (a, b) in kkt.y.iter().zip(&augmented.y) {
        assert!((a - b).abs() <= 1e-6, "{:?} vs {:?}", kkt.y, augmented.y);
    }
    println!(
        "kkt_inertia: {} iterations ({} inertia corrections), augmented: {}",
        kkt.stats.iterations, kkt.stats.qp_inertia_corrections, augmented.stats.iterations
    );
}

#[test]
fn hs71_exact_hessian_gershgorin() {
    let r = solve(&[("convexification", "gershgorin")]);
    check(&r);
    println!("gershgorin: {} iterations", r.stats.iterations);
}

#[test]
fn hs71_bfgs() {
    let r = solve(&[("hessian", "bfgs")]);
    check(&r);
    println!("bfgs: {} iterations", r.stats.iterations);
}

#[test]
fn hs71_warm_started_qps_follow_the_same_path_as_interior_point_solves_alone() {
    let mut settings = SqpSettings::default();
    settings.set_option("qp_warm_start", false.into()).unwrap();
    let cold = SqpSolver::new(settings)
        .unwrap()
        .solve(&mut Hs71::new(), &Hs71::START)
        .unwrap();
    let warm = solve(&[]);
    check(&cold);
    check(&warm);
    assert_eq!(cold.stats.qp_warm_solves, 0);
    assert!(
        warm.stats.qp_warm_solves >= warm.stats.iterations / 2,
        "{:?}",
        warm.stats
    );
    let interior = |r: &SqpResult| r.stats.qp_iterations + r.stats.qp_ipm_iterations;
    assert!(interior(&warm) < interior(&cold));
    assert_eq!(warm.stats.iterations, cold.stats.iterations);
    for (a, b) in warm.y.iter().zip(&cold.y) {
        assert!((a - b).abs() <= 1e-7, "{:?} vs {:?}", warm.y, cold.y);
    }
}
