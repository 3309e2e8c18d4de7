//! Gradient, Jacobian and Hessian of every scheme on every task against finite differences,
//! and the declared sparsity against the values.

mod common;

use common::{all_tasks, noisy_point, Lcg, SCHEMES};
use rusttraj_transcription::{Nlp, Transcription};

fn dense_jacobian(t: &mut Transcription, y: &[f64]) -> Vec<f64> {
    let (n, m) = (t.n(), t.m());
    let mut vals = vec![0.0; t.jacobian_structure().0.len()];
    t.jacobian_values(y, &mut vals);
    let (rows, cols) = t.jacobian_structure();
    let mut dense = vec![0.0; m * n];
    for ((r, c), v) in rows.iter().zip(cols).zip(&vals) {
        dense[r * n + c] += v;
    }
    dense
}

#[test]
fn gradient_and_jacobian_match_central_differences() {
    let mut rng = Lcg(3);
    for (name, problem) in all_tasks() {
        for scheme in SCHEMES {
            let mut t = Transcription::new(problem.clone(), scheme, 5).unwrap();
            let y = noisy_point(&t, &mut rng, 0.3);
            let (n, m) = (t.n(), t.m());
            let mut grad = vec![0.0; n];
            t.gradient(&y, &mut grad);
            let jac = dense_jacobian(&mut t, &y);
            let h = 1e-6;
            let (mut gp, mut gm) = (vec![0.0; m], vec![0.0; m]);
            for j in 0..n {
                let (mut yp, mut ym) = (y.clone(), y.clone());
                yp[j] += h;
                ym[j] -= h;
                let fd = (t.objective(&yp) - t.objective(&ym)) / (2.0 * h);
                assert!(
                    (fd - grad[j]).abs() <= 1e-6 * grad[j].abs().max(1.0),
                    "{name} {scheme:?}: dJ/dy{j}: exact {} fd {fd}",
                    grad[j]
                );
                t.constraints(&yp, &mut gp);
                t.constraints(&ym, &mut gm);
                for r in 0..m {
                    let fd = (gp[r] - gm[r]) / (2.0 * h);
                    let exact = jac[r * n + j];
                    assert!(
                        (fd - exact).abs() <= 1e-6 * exact.abs().max(1.0),
                        "{name} {scheme:?}: d[{}]/dy{j}: exact {exact} fd {fd}",
                        t.row_name(r)
                    );
                }
            }
        }
    }
}

#[test]
fn lagrangian_hessian_matches_differences_of_the_exact_gradient() {
    let mut rng = Lcg(11);
    for (name, problem) in all_tasks() {
        for scheme in SCHEMES {
            let mut t = Transcription::new(problem.clone(), scheme, 4).unwrap();
            let y = noisy_point(&t, &mut rng, 0.3);
            let (n, m) = (t.n(), t.m());
            let lambda: Vec<f64> = (0..m).map(|_| rng.uniform(-2.0, 2.0)).collect();
            let obj_factor = 0.7;
            let mut vals = vec![0.0; t.hessian_structure().0.len()];
            t.hessian_values(&y, obj_factor, &lambda, &mut vals);
            let (rows, cols) = t.hessian_structure();
            assert!(
                rows.iter().zip(cols).all(|(r, c)| r >= c),
                "lower triangle only"
            );
            let mut dense = vec![0.0; n * n];
            for ((r, c), v) in rows.iter().zip(cols).zip(&vals) {
                dense[r * n + c] += v;
                if r != c {
                    dense[c * n + r] += v;
                }
            }
            let lag_grad = |t: &mut Transcription, y: &[f64]| {
                let mut g = vec![0.0; n];
                t.gradient(y, &mut g);
                let jac = dense_jacobian(t, y);
                for j in 0..n {
                    g[j] =
                        obj_factor * g[j] + (0..m).map(|r| lambda[r] * jac[r * n + j]).sum::<f64>();
                }
                g
            };
            let h = 1e-6;
            for j in 0..n {
                let (mut yp, mut ym) = (y.clone(), y.clone());
                yp[j] += h;
                ym[j] -= h;
                let (gp, gm) = (lag_grad(&mut t, &yp), lag_grad(&mut t, &ym));
                for i in 0..n {
                    let fd = (gp[i] - gm[i]) / (2.0 * h);
                    let exact = dense[i * n + j];
                    assert!(
                        (fd - exact).abs() <= 2e-6 * exact.abs().max(1.0),
                        "{name} {scheme:?}: d2L/dy{i}dy{j}: exact {exact} fd {fd}"
                    );
                }
            }
        }
    }
}

#[test]
fn declared_sparsity_holds_every_nonzero_and_no_row_is_empty() {
    let mut rng = Lcg(5);
    for (name, problem) in all_tasks() {
        for scheme in SCHEMES {
            let mut t = Transcription::new(problem.clone(), scheme, 6).unwrap();
            let (n, m) = (t.n(), t.m());
            let (rows, cols) = t.jacobian_structure();
            let mut declared = vec![false; m * n];
            let mut seen = std::collections::HashSet::new();
            for (r, c) in rows.iter().zip(cols) {
                assert!(
                    seen.insert((*r, *c)),
                    "{name} {scheme:?}: duplicate Jacobian entry"
                );
                declared[r * n + c] = true;
            }
            for r in 0..m {
                assert!(
                    (0..n).any(|c| declared[r * n + c]),
                    "{name} {scheme:?}: row {} empty",
                    t.row_name(r)
                );
            }
            // Finite differences at random points find no non-zero outside the pattern.
            for _ in 0..3 {
                let y = noisy_point(&t, &mut rng, 0.5);
                let mut gp = vec![0.0; m];
                let mut gm = vec![0.0; m];
                for j in 0..n {
                    let (mut yp, mut ym) = (y.clone(), y.clone());
                    yp[j] += 1e-6;
                    ym[j] -= 1e-6;
                    t.constraints(&yp, &mut gp);
                    t.constraints(&ym, &mut gm);
                    for r in 0..m {
                        if !declared[r * n + j] {
                            assert!(
                                (gp[r] - gm[r]).abs() < 1e-12,
                                "{name} {scheme:?}: {} depends on y{j}",
                                t.row_name(r)
                            );
                        }
                    }
                }
            }
        }
    }
}
