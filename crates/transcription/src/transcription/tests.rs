//! The evaluations split into tasks give the same bits as one task on one thread, on any
//! number of threads (see `parallel`).

use super::{Local, Transcription};
use crate::scheme::{Guess, Scheme};
use crate::{tasks, Nlp, Problem};
use rusttraj_dynamics::{Ballbot, Quadrotor};

/// Everything the NLP evaluates at `y`, in the order a solver asks for it (constraints,
/// then the derivatives reusing their node values), then at a second point in the other
/// order (derivatives first, on fresh node values), as bits.
fn evaluations(t: &mut Transcription, y: &[f64], y2: &[f64], lambda: &[f64]) -> Vec<u64> {
    let mut g = vec![0.0; t.m()];
    let mut grad = vec![0.0; t.n()];
    let mut jac = vec![0.0; t.jacobian_structure().0.len()];
    let mut hess = vec![0.0; t.hessian_structure().0.len()];
    let mut out = vec![];
    let mut take = |v: &[f64]| out.extend(v.iter().map(|x| x.to_bits()));
    let f = t.objective(y);
    t.constraints(y, &mut g);
    t.gradient(y, &mut grad);
    t.jacobian_values(y, &mut jac);
    t.hessian_values(y, 0.7, lambda, &mut hess);
    take(&[f]);
    take(&g);
    take(&grad);
    take(&jac);
    take(&hess);
    t.hessian_values(y2, 1.3, lambda, &mut hess);
    take(&hess);
    t.jacobian_values(y2, &mut jac);
    t.gradient(y2, &mut grad);
    t.constraints(y2, &mut g);
    let f2 = t.objective(y2);
    take(&jac);
    take(&grad);
    take(&g);
    take(&[f2]);
    out
}

/// `t` evaluated as one node task and one interval task.
fn one_task(t: &Transcription) -> Transcription {
    let mut one = t.clone();
    one.node_tasks = std::iter::once(0..t.nodes).collect();
    one.interval_tasks = std::iter::once(0..t.nodes - 1).collect();
    one.scratch.locals = vec![Local::new(t.nx, t.nz); 2];
    one
}

fn problems() -> Vec<(&'static str, Problem)> {
    vec![
        (
            "ballbot/two_obstacles",
            tasks::ballbot(Ballbot::default(), "two_obstacles").unwrap(),
        ),
        (
            "quadrotor/cylinder",
            tasks::quadrotor(Quadrotor::default(), "cylinder").unwrap(),
        ),
    ]
}

#[test]
fn tasks_on_any_number_of_threads_give_the_bits_of_one_task() {
    let pools: Vec<rayon::ThreadPool> = [1, 2, 4]
        .iter()
        .map(|&n| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .unwrap()
        })
        .collect();
    let schemes = [Scheme::Euler, Scheme::Trapezoidal, Scheme::HermiteSimpson];
    for (name, problem) in problems() {
        for scheme in schemes {
            // 101 nodes: a merged short last task; 160: equal tasks.
            for nodes in [101, 160] {
                let t = Transcription::new(problem.clone(), scheme, nodes).unwrap();
                assert!(t.node_tasks.len() >= 3 && t.interval_tasks.len() >= 3);
                let mut y = t.initial_guess(Guess::Linear);
                let last = y.len() - 1;
                for (i, v) in y.iter_mut().enumerate().take(last) {
                    *v += 0.05 * ((i as f64) * 0.37).sin();
                }
                let mut y2 = y.clone();
                y2[7] += 1e-3;
                y2[last] *= 1.01;
                let lambda: Vec<f64> = (0..t.m()).map(|i| (i as f64 * 0.3).cos()).collect();
                let reference = evaluations(&mut one_task(&t), &y, &y2, &lambda);
                for pool in &pools {
                    let got = pool.install(|| evaluations(&mut t.clone(), &y, &y2, &lambda));
                    let threads = pool.current_num_threads();
                    let first = reference.iter().zip(&got).position(|(a, b)| a != b);
                    assert!(
                        got.len() == reference.len() && first.is_none(),
                        "{name} {} N = {nodes}, {threads} threads: first difference at {first:?}",
                        scheme.name()
                    );
                }
                // Outside any pool: this process's own helpers.
                let got = evaluations(&mut t.clone(), &y, &y2, &lambda);
                assert!(got == reference, "{name} {} N = {nodes}", scheme.name());
            }
        }
    }
}
