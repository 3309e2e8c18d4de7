//! The NLP's gradient, Jacobian and Lagrangian Hessian against forward-mode automatic
//! differentiation of the whole NLP (num-dual, dense over every variable) at small `N`, to
//! 1e-12: the objective and constraints are written here once more, generic over the
//! scalar type, from the model's generic `eval`, and checked against the transcription's
//! own values first. Unlike the finite-difference tests this pins the derivatives to
//! round-off, so a change in how the sparse blocks are assembled must give the same
//! numbers.

mod common;

use common::{noisy_point, Lcg, SCHEMES};
use nalgebra::{Const, U1};
use num_dual::{Derivative, Dual2SVec64, DualSVec64};
use rusttraj_dynamics::{Ballbot, Quadrotor, Scalar};
use rusttraj_transcription::{tasks, Nlp, Problem, Scheme, Terminal, Transcription};

/// The model's `f`, generic over the scalar type.
trait Model {
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], out: &mut [D]);
}

impl Model for Ballbot {
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], out: &mut [D]) {
        Ballbot::eval(self, x, u, out)
    }
}

impl Model for Quadrotor {
    fn eval<D: Scalar>(&self, x: &[D], u: &[D], out: &mut [D]) {
        Quadrotor::eval(self, x, u, out)
    }
}

/// `x'Qx + u'Ru` at `z = (x, u)`.
fn psi<D: Scalar>(p: &Problem, z: &[D]) -> D {
    let nx = p.q_diag.len();
    let mut v = D::from(0.0);
    for (i, &zi) in z.iter().enumerate() {
        let w = if i < nx {
            p.q_diag[i]
        } else {
            p.r_diag[i - nx]
        };
        v += zi * zi * w;
    }
    v
}

/// The objective and the constraint rows (in the transcription's row order) at `y`.
fn objective_and_constraints<D: Scalar>(
    model: &impl Model,
    p: &Problem,
    scheme: Scheme,
    nodes: usize,
    y: &[D],
) -> (D, Vec<D>) {
    let (nx, nz) = (p.q_diag.len(), p.q_diag.len() + p.r_diag.len());
    let dt = y[nodes * nz];
    let z = |k: usize| &y[k * nz..(k + 1) * nz];
    let f: Vec<Vec<D>> = (0..nodes)
        .map(|k| {
            let mut out = vec![D::from(0.0); nx];
            model.eval(&z(k)[..nx], &z(k)[nx..], &mut out);
            out
        })
        .collect();
    let last = nodes - 1;
    let weight = |k: usize| match scheme {
        Scheme::Euler => f64::from(k < last),
        Scheme::Trapezoidal if k == 0 || k == last => 0.5,
        Scheme::Trapezoidal => 1.0,
        Scheme::HermiteSimpson if k == 0 || k == last => 1.0 / 6.0,
        Scheme::HermiteSimpson => 2.0 / 6.0,
    };
    let mut cost = D::from(0.0);
    for k in 0..nodes {
        cost += psi(p, z(k)) * weight(k);
    }
    let mut g = vec![];
    for k in 0..last {
        let (za, zb) = (z(k), z(k + 1));
        let mut fc = vec![D::from(0.0); nx];
        if scheme == Scheme::HermiteSimpson {
            let zc: Vec<D> = (0..nz)
                .map(|i| {
                    let mean = (za[i] + zb[i]) * 0.5;
                    if i < nx {
                        mean + dt * (f[k][i] - f[k + 1][i]) / 8.0
                    } else {
                        mean
                    }
                })
                .collect();
            model.eval(&zc[..nx], &zc[nx..], &mut fc);
            cost += psi(p, &zc) * (4.0 / 6.0);
        }
        for i in 0..nx {
            let step = match scheme {
                Scheme::Euler => dt * f[k][i],
                Scheme::Trapezoidal => dt * (f[k][i] + f[k + 1][i]) * 0.5,
                Scheme::HermiteSimpson => dt * (f[k][i] + fc[i] * 4.0 + f[k + 1][i]) / 6.0,
            };
            g.push(zb[i] - za[i] - step);
        }
    }
    if p.terminal == Terminal::Constraint {
        for i in p.fixed_goal() {
            g.push(z(last)[i] - p.x_goal[i]);
        }
    }
    if let Some([(ix, sx), (iy, sy)]) = p.model.planar_position() {
        for k in 0..nodes {
            let (px, py) = (z(k)[ix] * sx, z(k)[iy] * sy);
            for o in &p.obstacles {
                let (dx, dy) = (px - o.center[0], py - o.center[1]);
                g.push(dx * dx + dy * dy);
            }
        }
    }
    (dt * cost, g)
}

fn close(got: f64, want: f64) -> bool {
    (got - want).abs() <= 1e-12 * want.abs().max(1.0)
}

/// Values, gradient, Jacobian and Hessian of one transcription against num-dual; `N` is
/// the number of variables.
fn check<const N: usize>(model: &impl Model, problem: Problem, scheme: Scheme, nodes: usize) {
    let name = format!("{} {scheme:?}", problem.model.name());
    let mut t = Transcription::new(problem.clone(), scheme, nodes).unwrap();
    assert_eq!(t.n(), N);
    assert!(problem.terms.path_rows() == 0 && problem.terms.running_cost.is_none());
    let mut rng = Lcg(17);
    let y = noisy_point(&t, &mut rng, 0.3);
    let m = t.m();
    let lambda: Vec<f64> = (0..m).map(|_| rng.uniform(-2.0, 2.0)).collect();
    let obj_factor = 0.7;

    // Values: the generic functions are the transcription's.
    let (j0, g0) = objective_and_constraints(model, &problem, scheme, nodes, &y);
    assert!(close(t.objective(&y), j0), "{name}: objective");
    let mut g = vec![0.0; m];
    t.constraints(&y, &mut g);
    assert_eq!(g0.len(), m);
    for r in 0..m {
        assert!(close(g[r], g0[r]), "{name}: {}", t.row_name(r));
    }

    // First derivatives.
    let yd: Vec<DualSVec64<N>> = (0..N)
        .map(|i| {
            let mut v = DualSVec64::from_re(y[i]);
            v.eps = Derivative::derivative_generic(Const::<N>, U1, i);
            v
        })
        .collect();
    let (jd, gd) = objective_and_constraints(model, &problem, scheme, nodes, &yd);
    let mut grad = vec![0.0; N];
    t.gradient(&y, &mut grad);
    let want_grad = jd.eps.unwrap_generic(Const::<N>, U1);
    for i in 0..N {
        assert!(close(grad[i], want_grad[i]), "{name}: dJ/dy{i}");
    }
    let mut dense = vec![0.0; m * N];
    let mut vals = vec![f64::NAN; t.jacobian_structure().0.len()];
    t.jacobian_values(&y, &mut vals);
    let (rows, cols) = t.jacobian_structure();
    for ((&r, &c), v) in rows.iter().zip(cols).zip(&vals) {
        dense[r * N + c] += v;
    }
    for (r, gr) in gd.iter().enumerate() {
        let want = gr.eps.unwrap_generic(Const::<N>, U1);
        for c in 0..N {
            let got = dense[r * N + c];
            assert!(
                close(got, want[c]),
                "{name}: d[{}]/dy{c}: {got:e} vs {:e}",
                t.row_name(r),
                want[c]
            );
        }
    }

    // The Lagrangian Hessian (lower triangle).
    let yd2: Vec<Dual2SVec64<N>> = (0..N)
        .map(|i| {
            let mut v = Dual2SVec64::from_re(y[i]);
            v.v1 = Derivative::derivative_generic(U1, Const::<N>, i);
            v
        })
        .collect();
    let (jd2, gd2) = objective_and_constraints(model, &problem, scheme, nodes, &yd2);
    let mut lag = jd2 * obj_factor;
    for (gr, &l) in gd2.iter().zip(&lambda) {
        lag += *gr * l;
    }
    let want = lag.v2.unwrap_generic(Const::<N>, Const::<N>);
    let mut vals = vec![f64::NAN; t.hessian_structure().0.len()];
    t.hessian_values(&y, obj_factor, &lambda, &mut vals);
    let mut dense = vec![0.0; N * N];
    let (rows, cols) = t.hessian_structure();
    for ((&r, &c), v) in rows.iter().zip(cols).zip(&vals) {
        dense[r * N + c] += v;
    }
    for i in 0..N {
        for j in 0..=i {
            let got = dense[i * N + j];
            assert!(
                close(got, want[(i, j)]),
                "{name}: d2L/dy{i}dy{j}: {got:e} vs {:e}",
                want[(i, j)]
            );
        }
    }
}

/// num-dual's second-order numbers over 40-49 variables are large stack values.
fn with_big_stack(f: impl FnOnce() + Send + 'static) {
    std::thread::Builder::new()
        .stack_size(512 << 20)
        .spawn(f)
        .unwrap()
        .join()
        .unwrap();
}

#[test]
fn ballbot_derivatives_equal_dense_automatic_differentiation() {
    with_big_stack(|| {
        let model = Ballbot::default();
        for scheme in SCHEMES {
            let problem = tasks::ballbot(model.clone(), "two_obstacles").unwrap();
            check::<40>(&model, problem, scheme, 3);
        }
    });
}

#[test]
fn quadrotor_derivatives_equal_dense_automatic_differentiation() {
    with_big_stack(|| {
        let model = Quadrotor::default();
        for scheme in SCHEMES {
            let problem = tasks::quadrotor(model.clone(), "cylinder").unwrap();
            check::<49>(&model, problem, scheme, 3);
        }
    });
}
