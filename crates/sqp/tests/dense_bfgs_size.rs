//! The dense BFGS refuses NLPs too large for its `n x n` matrices before allocating them.

use rusttraj_dynamics::Ballbot;
use rusttraj_sqp::{HessianMode, SqpError, SqpSettings, SqpSolver, Status};
use rusttraj_transcription::{tasks, Guess, Scheme, Transcription};

fn goto(nodes: usize) -> Transcription {
    let problem = tasks::ballbot(Ballbot::default(), "goto").unwrap();
    Transcription::new(problem, Scheme::Trapezoidal, nodes).unwrap()
}

fn bfgs(max_iter: usize) -> SqpSolver {
    SqpSolver::new(SqpSettings {
        hessian: HessianMode::Bfgs,
        max_iter,
        ..SqpSettings::default()
    })
    .unwrap()
}

#[test]
fn dense_bfgs_at_1000_nodes_is_an_error_naming_the_option_and_the_size() {
    let mut t = goto(1000); // 13001 variables: dense matrices of 169 million entries
    let y0 = t.initial_guess(Guess::Linear);
    let err = bfgs(5).solve(&mut t, &y0).unwrap_err();
    assert!(matches!(err, SqpError::InvalidProblem(_)), "{err}");
    let msg = err.to_string();
    for word in ["bfgs", "13001 x 13001", "GiB", "exact"] {
        assert!(msg.contains(word), "{msg}");
    }
}

#[test]
fn dense_bfgs_below_the_limit_still_runs() {
    let mut t = goto(10);
    let y0 = t.initial_guess(Guess::Linear);
    let r = bfgs(3).solve(&mut t, &y0).unwrap();
    assert!(
        matches!(r.status, Status::Solved | Status::IterationLimit),
        "{:?}",
        r.status
    );
    assert!(r.stats.iterations >= 1);
}
