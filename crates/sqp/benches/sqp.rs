//! Whole SQP solves at the paper's size, with the QPs warm started on the predicted
//! active set (the default) and with Clarabel alone.
//! Run: `cargo bench -p rusttraj-sqp --bench sqp`.

use criterion::{criterion_group, criterion_main, Criterion};
use rusttraj_dynamics::{Ballbot, Quadrotor};
use rusttraj_sqp::{SqpSettings, SqpSolver, Status};
use rusttraj_transcription::{tasks, Guess, Problem, Scheme, Transcription};

fn solve(problem: &Problem, scheme: Scheme, nodes: usize, guess: Guess, warm: bool) {
    let mut nlp = Transcription::new(problem.clone(), scheme, nodes).unwrap();
    let y0 = nlp.initial_guess(guess);
    let mut settings = SqpSettings::default();
    settings.set_option("qp_warm_start", warm.into()).unwrap();
    let result = SqpSolver::new(settings)
        .unwrap()
        .solve(&mut nlp, &y0)
        .unwrap();
    assert_eq!(result.status, Status::Solved);
}

fn sqp(c: &mut Criterion) {
    let mut group = c.benchmark_group("sqp");
    group.sample_size(10);
    // Clarabel alone takes 380 iterations on two_obstacles: measured warm only.
    for (task, modes) in [
        ("goto", &[true, false][..]),
        ("one_obstacle", &[true, false][..]),
        ("two_obstacles", &[true][..]),
    ] {
        let problem = tasks::ballbot(Ballbot::default(), task).unwrap();
        for &warm in modes {
            let label = if warm { "warm" } else { "clarabel" };
            group.bench_function(
                format!("ballbot/{task}/hermite_simpson/N100/{label}"),
                |b| b.iter(|| solve(&problem, Scheme::HermiteSimpson, 100, Guess::Linear, warm)),
            );
        }
    }
    let quadrotor = tasks::quadrotor(Quadrotor::default(), "cylinder").unwrap();
    group.bench_function("quadrotor/cylinder/trapezoidal/N50/warm", |b| {
        b.iter(|| solve(&quadrotor, Scheme::Trapezoidal, 50, Guess::Zero, true))
    });
    group.finish();
}

criterion_group!(benches, sqp);
criterion_main!(benches);
