//! NLP evaluation costs (ballbot, two_obstacles, N = 25, 50, 100 and 200, every scheme).
//! Every call alternates between two points, so the per-point cache of node evaluations
//! never hits and each figure is the full cost of a fresh point. `hessian_after_jacobian`
//! is the Hessian in the order IPOPT asks for it (after the Jacobian at the same point,
//! whose node and midpoint evaluations it reuses). `setup` is timed at N = 100 only.
//! Run: `cargo bench -p rusttraj-transcription --bench nlp`; one size, e.g.
//! `cargo bench -p rusttraj-transcription --bench nlp -- '^(jacobian|hessian).*N100'`.
//! The node evaluations use as many threads as `RAYON_NUM_THREADS` asks for (default one).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use rusttraj_dynamics::Ballbot;
use rusttraj_transcription::{tasks, Guess, Nlp, Scheme, Transcription};

/// The node counts timed.
const NODES: [usize; 4] = [25, 50, 100, 200];

fn nlp(c: &mut Criterion) {
    let schemes = [Scheme::Euler, Scheme::Trapezoidal, Scheme::HermiteSimpson];
    for (scheme, nodes) in schemes.into_iter().flat_map(|s| NODES.map(|n| (s, n))) {
        let problem = tasks::ballbot(Ballbot::default(), "two_obstacles").unwrap();
        let name = format!("ballbot/{}/N{nodes}", scheme.name());
        if nodes == 100 {
            c.bench_function(&format!("setup/{name}"), |b| {
                b.iter(|| Transcription::new(black_box(problem.clone()), scheme, nodes).unwrap())
            });
        }
        let mut t = Transcription::new(problem, scheme, nodes).unwrap();
        let mut y = t.initial_guess(Guess::Linear);
        let perturbed = 13 * nodes;
        for (i, v) in y.iter_mut().enumerate().take(perturbed) {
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
        c.bench_function(&format!("objective+gradient/{name}"), |b| {
            b.iter(|| {
                let y = &points[next()];
                black_box(t.objective(y));
                t.gradient(y, &mut grad)
            })
        });
        c.bench_function(&format!("constraints/{name}"), |b| {
            b.iter(|| t.constraints(&points[next()], &mut g))
        });
        c.bench_function(&format!("jacobian/{name}"), |b| {
            b.iter(|| t.jacobian_values(&points[next()], &mut jac))
        });
        c.bench_function(&format!("hessian/{name}"), |b| {
            b.iter(|| t.hessian_values(&points[next()], 1.0, &lambda, &mut hess))
        });
        c.bench_function(&format!("hessian_after_jacobian/{name}"), |b| {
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
        });
    }
}

criterion_group!(benches, nlp);
criterion_main!(benches);
