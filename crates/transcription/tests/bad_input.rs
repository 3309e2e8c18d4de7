//! Inputs that must be errors or honest metrics: absurd node counts, boundary states outside
//! the state bounds, NaN in the decision vector.

use rusttraj_dynamics::{Ballbot, Quadrotor};
use rusttraj_transcription::{tasks, Guess, Nlp, Problem, Scheme, Transcription};

fn goto() -> Problem {
    tasks::ballbot(Ballbot::default(), "goto").unwrap()
}

#[test]
fn absurd_node_counts_are_errors_naming_nodes_not_aborts() {
    for nodes in [1_000_000_000_000, 1 << 62, usize::MAX / 13 + 1, usize::MAX] {
        let err = Transcription::new(goto(), Scheme::HermiteSimpson, nodes).unwrap_err();
        assert!(err.0.starts_with("nodes: "), "{err}");
        assert!(err.0.contains(&nodes.to_string()), "{err}");
    }
    // 10^12 nodes fit the address space; the message gives the size they imply.
    let err = Transcription::new(goto(), Scheme::Trapezoidal, 1_000_000_000_000).unwrap_err();
    assert!(err.0.contains("13000000000001 variables"), "{err}");
    assert!(err.0.contains("iB"), "{err}");
}

#[test]
fn boundary_states_outside_the_state_bounds_are_rejected_naming_both() {
    let mut p = goto();
    let (lo, mut hi) = (vec![-1.0; 10], vec![1.0; 10]);
    p.state_bounds = Some((lo.clone(), hi.clone()));
    // the goal has th_x = 8 (index 6)
    let err = Transcription::new(p.clone(), Scheme::Trapezoidal, 10).unwrap_err();
    for word in ["x_goal", "state_bounds", "th_x", "8", "[-1, 1]"] {
        assert!(err.0.contains(word), "{err}");
    }
    hi[6] = 8.0;
    hi[8] = 24.0;
    p.state_bounds = Some((lo.clone(), hi.clone()));
    assert!(Transcription::new(p.clone(), Scheme::Trapezoidal, 10).is_ok());
    p.x_init[0] = -2.0;
    let err = Transcription::new(p, Scheme::Trapezoidal, 10).unwrap_err();
    assert!(err.0.starts_with("x_init: component 0"), "{err}");

    let mut q = tasks::quadrotor(Quadrotor::default(), "cylinder").unwrap();
    q.state_bounds = Some((vec![-1.0; 12], vec![1.0; 12]));
    let err = Transcription::new(q, Scheme::Trapezoidal, 10).unwrap_err();
    assert!(err.0.starts_with("x_goal: component 0 (px) = 5"), "{err}");
}

#[test]
fn metrics_propagate_nan() {
    let mut t = Transcription::new(goto(), Scheme::HermiteSimpson, 20).unwrap();
    let y = t.initial_guess(Guess::Linear);
    assert!(t.max_defect(&y).is_finite());
    assert!(t.variable_violations(&y).iter().all(|v| *v == 0.0));
    let mut bad = y.clone();
    bad[13 * 5 + 2] = f64::NAN; // a state of node 5
    assert!(t.max_defect(&bad).is_nan());
    assert!(t.row_violations(&bad).iter().any(|v| v.is_nan()));
    assert!(t.variable_violations(&bad)[13 * 5 + 2].is_nan());
    let last = 13 * 19;
    bad[last + 6] = f64::NAN; // the final th_x
    assert!(t.terminal_error(&bad).is_nan());
}

#[test]
fn variable_violations_measure_the_bounds() {
    let t = Transcription::new(goto(), Scheme::Trapezoidal, 11).unwrap();
    let mut y = t.initial_guess(Guess::Zero);
    let (lo, hi) = t.variable_bounds();
    let dt = t.n() - 1;
    y[dt] = hi[dt] + 0.25;
    y[0] = lo[0] - 0.5; // x_init is fixed at 0
    let v = t.variable_violations(&y);
    assert_eq!(v[dt], 0.25);
    assert_eq!(v[0], 0.5);
    assert_eq!(v.iter().filter(|x| **x > 0.0).count(), 2);
    assert_eq!(t.variable_name(dt), "dT");
    assert_eq!(t.variable_name(13 * 3 + 6), "node 3, th_x");
    assert_eq!(t.variable_name(13 * 3 + 11), "node 3, tau2");
}
