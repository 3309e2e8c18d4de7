//! Per-point cost of the ballbot as tapes traced from CasADi expressions (the user-model
//! path) against the native num-dual model, one point per call and 100 points per call
//! (as the transcription evaluates nodes and midpoints).
//! Run: `cargo bench -p rusttraj-dynamics --bench tape`.

#[path = "../tests/common/tape_text.rs"]
mod tape_text;

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use rusttraj_dynamics::{Ballbot, Dynamics};

fn bench(c: &mut Criterion) {
    let tape = tape_text::ballbot_tapes();
    let native = Ballbot::default();
    let x = [0.1, -0.3, -0.2, 0.4, 0.7, 1.1, 2.0, 3.0, -1.0, -2.0];
    let u = [0.5, -1.0, 2.0];
    let lam: Vec<f64> = (0..10).map(|i| 0.3 + 0.1 * i as f64).collect();
    let k = 100;
    let zs: Vec<f64> = (0..k * 13)
        .map(|i| x[i % 13 % 10] + 0.001 * i as f64)
        .collect();
    let lams: Vec<f64> = (0..k * 10)
        .map(|i| lam[i % 10] - 0.002 * i as f64)
        .collect();
    let (mut out, mut jac, mut hess) = (vec![0.0; k * 10], vec![0.0; k * 130], vec![0.0; k * 169]);
    // Alternate the two models per quantity so both see the same machine load.
    for (name, m) in [("native", &native as &dyn Dynamics), ("tape", &tape)] {
        c.bench_function(&format!("ballbot/{name}/f+jacobian"), |b| {
            b.iter(|| m.jacobian(black_box(&x), black_box(&u), &mut out, &mut jac))
        });
    }
    for (name, m) in [("native", &native as &dyn Dynamics), ("tape", &tape)] {
        c.bench_function(&format!("ballbot/{name}/hessian"), |b| {
            b.iter(|| m.hessian(black_box(&x), black_box(&u), black_box(&lam), &mut hess))
        });
    }
    for (name, m) in [("native", &native as &dyn Dynamics), ("tape", &tape)] {
        c.bench_function(&format!("ballbot/{name}/f+jacobian x100"), |b| {
            b.iter(|| m.jacobian_many(black_box(&zs), &mut out, &mut jac))
        });
    }
    for (name, m) in [("native", &native as &dyn Dynamics), ("tape", &tape)] {
        c.bench_function(&format!("ballbot/{name}/hessian x100"), |b| {
            b.iter(|| m.hessian_many(black_box(&zs), black_box(&lams), &mut hess))
        });
    }
    for (name, m) in [("native", &native as &dyn Dynamics), ("tape", &tape)] {
        c.bench_function(&format!("ballbot/{name}/f"), |b| {
            b.iter(|| m.f(black_box(&x), black_box(&u), &mut out))
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
