//! Primal-dual warm starts and the structures a solver keeps between solves.

mod common;

use common::{Hs71, Rosenbrock};
use rusttraj_sqp::{SqpSettings, SqpSolver, Status, WarmStart};

fn solver() -> SqpSolver {
    SqpSolver::new(SqpSettings::default()).unwrap()
}

#[test]
fn warm_start_from_the_solution_is_optimal_at_once_and_keeps_the_working_set() {
    let mut s = solver();
    let cold = s.solve(&mut Hs71::new(), &Hs71::START).unwrap();
    assert_eq!(cold.status, Status::Solved);
    // x1 >= 1 and the product constraint (>= 25) hold at their lower bounds; the sum of
    // squares (= 40) is an equality row.
    assert_eq!(cold.active.variables, vec![-1, 0, 0, 0]);
    assert_eq!(cold.active.constraints, vec![-1, 1]);
    let warm = WarmStart {
        lambda: cold.lambda.clone(),
        z_lo: cold.z_lo.clone(),
        z_hi: cold.z_hi.clone(),
        active: Some(cold.active.clone()),
    };
    let again = s
        .solve_warm(&mut Hs71::new(), &cold.y, Some(&warm))
        .unwrap();
    assert_eq!(again.status, Status::Solved);
    assert!(again.stats.iterations <= 1, "{again:?}");
    assert!((again.objective - Hs71::F_STAR).abs() <= 1e-6 * Hs71::F_STAR);
    assert_eq!(again.active, cold.active);
    let (primal, dual, compl, _) = common::kkt_check(&mut Hs71::new(), &again);
    assert!(primal <= 1e-6 && dual <= 1e-6 && compl <= 1e-6);
}

#[test]
fn duals_and_working_set_save_iterations_near_the_solution() {
    let mut s = solver();
    let cold = s.solve(&mut Hs71::new(), &Hs71::START).unwrap();
    let near: Vec<f64> = cold.y.iter().map(|v| v + 1e-3).collect();
    let primal = s.solve(&mut Hs71::new(), &near).unwrap();
    let warm = WarmStart {
        lambda: cold.lambda.clone(),
        z_lo: cold.z_lo.clone(),
        z_hi: cold.z_hi.clone(),
        active: None, // derived from the nonzero multipliers
    };
    let dual = s.solve_warm(&mut Hs71::new(), &near, Some(&warm)).unwrap();
    assert_eq!(primal.status, Status::Solved);
    assert_eq!(dual.status, Status::Solved);
    assert!((dual.objective - cold.objective).abs() <= 1e-8 * cold.objective);
    // Loose (counts vary with the platform's arithmetic): with the multipliers the first
    // Hessian is the Lagrangian's and the first QP needs no interior-point solve; the
    // primal-only start is also pushed 1e-2 inside the bound x1 >= 1.
    assert!(
        dual.stats.iterations < primal.stats.iterations,
        "{dual:?} {primal:?}"
    );
    assert_eq!(dual.stats.qp_iterations, 0, "{dual:?}");
    assert_eq!(dual.stats.qp_ipm_iterations, 0, "{dual:?}");
}

#[test]
fn a_warm_start_of_the_wrong_size_is_an_error_naming_it() {
    let warm = WarmStart {
        lambda: vec![0.0; 3],
        z_lo: vec![0.0; 4],
        z_hi: vec![0.0; 4],
        active: None,
    };
    let err = solver()
        .solve_warm(&mut Hs71::new(), &Hs71::START, Some(&warm))
        .unwrap_err()
        .to_string();
    assert!(err.contains("lambda has 3 entries, expected 2"), "{err}");
}

#[test]
fn one_solver_solves_nlps_of_different_structures_in_turn() {
    let mut s = solver();
    let first = s.solve(&mut Hs71::new(), &Hs71::START).unwrap();
    let other = s
        .solve(&mut Rosenbrock::new(Some(1.5)), &[0.0, 0.0])
        .unwrap();
    let back = s.solve(&mut Hs71::new(), &Hs71::START).unwrap();
    assert_eq!(other.status, Status::Solved);
    assert_eq!(back.status, Status::Solved);
    assert!((back.objective - first.objective).abs() <= 1e-8 * first.objective);
    // Counters are per solve, not summed over the solver's life.
    let summed = first.stats.qp_solves + other.stats.qp_solves;
    assert!(back.stats.qp_solves < summed, "{back:?}");
}
