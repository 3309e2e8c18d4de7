//! NLP evaluation costs at the paper's size (ballbot, N = 100). Every call alternates
//! between two points, so the per-point cache of node evaluations never hits and each
//! figure is the full cost of a fresh point. `hessian_after_jacobian` is the Hessian in the
//! order IPOPT asks for it (after the Jacobian at the same point, whose node and midpoint
//! evaluations it reuses).
//! Run: `cargo bench -p rusttraj-transcription --bench nlp`.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use rusttraj_dynamics::Ballbot;
use rusttraj_transcription::{tasks, Guess, Nlp, Scheme, Transcription};

fn nlp(c: &mut Criterion) {
    for scheme in [Scheme::Trapezoidal, Scheme::HermiteSimpson] {
        let problem = tasks::ballbot(Ballbot::default(), "two_obstacles").unwrap();
        c.bench_function(&format!("setup/ballbot/{}/N100", scheme.name()), |b| {
            b.iter(|| Transcription::new(black_box(problem.clone()), scheme, 100).unwrap())
        });
        let mut t = Transcription::new(problem, scheme, 100).unwrap();
        let mut y = t.initial_guess(Guess::Linear);
        for (i, v) in y.iter_mut().enumerate().take(1300) {
            *v += 0.01 * ((i as f64) * 0.7).sin();
        }
        let mut y2 = y.clone();
        y2[20] += 1e-3;
        let points = [y, y2];
        let mut turn = 0usize;
        let mut next = move || {
            turn += 1;
            turn % 2
        };
        let lambda: Vec<f64> = (0..t.m()).map(|i| ((i as f64) * 0.3).cos()).collect();
        let mut g = vec![0.0; t.m()];
        let mut grad = vec![0.0; t.n()];
        let mut jac = vec![0.0; t.jacobian_structure().0.len()];
        let mut hess = vec![0.0; t.hessian_structure().0.len()];
        let name = scheme.name();
        c.bench_function(&format!("objective+gradient/ballbot/{name}/N100"), |b| {
            b.iter(|| {
                let y = &points[next()];
                black_box(t.objective(y));
                t.gradient(y, &mut grad)
            })
        });
        c.bench_function(&format!("constraints/ballbot/{name}/N100"), |b| {
            b.iter(|| t.constraints(&points[next()], &mut g))
        });
        c.bench_function(&format!("jacobian/ballbot/{name}/N100"), |b| {
            b.iter(|| t.jacobian_values(&points[next()], &mut jac))
        });
        c.bench_function(&format!("hessian/ballbot/{name}/N100"), |b| {
            b.iter(|| t.hessian_values(&points[next()], 1.0, &lambda, &mut hess))
        });
        c.bench_function(
            &format!("hessian_after_jacobian/ballbot/{name}/N100"),
            |b| {
                b.iter_custom(|iters| {
                    let mut spent = std::time::Duration::ZERO;
                    for _ in 0..iters {
                        let y = &points[next()];
                        t.jacobian_values(y, &mut jac);
                        let start = std::time::Instant::now();
                        t.hessian_values(black_box(y), 1.0, &lambda, &mut hess);
                        spent += start.elapsed();
                    }
                    spent
                })
            },
        );
    }
}

criterion_group!(benches, nlp);
criterion_main!(benches);
