//! Per-call cost of f, f + Jacobian, and the Hessian term for each model.
//! Run: `cargo bench -p rusttraj-dynamics --bench models`.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use rusttraj_dynamics::{Ballbot, Dynamics, Quadrotor};

fn bench_model(c: &mut Criterion, model: &dyn Dynamics, x: &[f64], u: &[f64]) {
    let (nx, nz) = (model.nx(), model.nz());
    let lam: Vec<f64> = (0..nx).map(|i| 0.3 + 0.1 * i as f64).collect();
    let mut out = vec![0.0; nx];
    let mut jac = vec![0.0; nx * nz];
    let mut hess = vec![0.0; nz * nz];
    let name = model.name();
    c.bench_function(&format!("{name}/f"), |b| {
        b.iter(|| model.f(black_box(x), black_box(u), &mut out))
    });
    c.bench_function(&format!("{name}/f+jacobian"), |b| {
        b.iter(|| model.jacobian(black_box(x), black_box(u), &mut out, &mut jac))
    });
    c.bench_function(&format!("{name}/hessian"), |b| {
        b.iter(|| model.hessian(black_box(x), black_box(u), black_box(&lam), &mut hess))
    });
}

fn models(c: &mut Criterion) {
    bench_model(
        c,
        &Ballbot::default(),
        &[0.1, -0.3, -0.2, 0.4, 0.7, 1.1, 2.0, 3.0, -1.0, -2.0],
        &[0.5, -1.0, 2.0],
    );
    bench_model(
        c,
        &Quadrotor::default(),
        &[
            0.1, -0.2, 0.3, 0.1, -0.2, 0.3, 0.5, -0.4, 0.3, 0.2, -0.3, 0.4,
        ],
        &[1.0, 1.2, 1.4, 1.6],
    );
}

criterion_group!(benches, models);
criterion_main!(benches);
