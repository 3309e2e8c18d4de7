//! docs/quadrotor.md 5.6 check values, the layout of docs/ballbot.md 6, the initial guesses, and the
//! defects of each scheme on trajectories it integrates exactly.

mod common;

use rusttraj_dynamics::{Ballbot, Dynamics, Quadrotor};
use rusttraj_transcription::{tasks, Guess, Nlp, Problem, Scheme, Terminal, Transcription};
use std::sync::Arc;

fn close(got: f64, want: f64, tol: f64) -> bool {
    (got - want).abs() <= tol * want.abs().max(1.0)
}

fn quadrotor_test_vector(t: &Transcription) -> Vec<f64> {
    let mut y = t.initial_guess(Guess::Linear);
    let fh = Quadrotor::default().hover_thrust();
    for k0 in 0..4 {
        for j in 0..12 {
            y[k0 * 16 + j] += 0.1 * ((16 * k0 + j + 1) as f64).sin();
        }
        for j in 0..4 {
            y[k0 * 16 + 12 + j] = fh + 0.1 * ((16 * k0 + 12 + j + 1) as f64).sin();
        }
    }
    y[64] = 0.5;
    y
}

#[test]
fn quadrotor_nlp_check_values() {
    let cases = [
        (
            Scheme::Trapezoidal,
            10.860898419865121,
            14.983458723417591,
            1.8598582273126258,
            [
                1.4911106641343308,
                1.4985437021915118,
                1.6605482184483753,
                0.1596581610491947,
                0.18230803625191502,
                0.02963964121268327,
                -0.11204473450660762,
                -0.17025907168565005,
                -0.02966977124185615,
                0.6210147812673006,
                -0.7267748920321064,
                0.5490110437906284,
            ],
        ),
        (
            Scheme::HermiteSimpson,
            11.129915098249597,
            15.481343006268954,
            1.8370592837330886,
            [
                1.5273290961567703,
                1.4638990762598567,
                1.6480952203306456,
                -0.27935288016246784,
                0.18581030680864352,
                -0.11569966335630216,
                -0.07728461691861727,
                -0.1851448315720363,
                -0.053840718384993796,
                0.6241851712850803,
                -0.560017679407448,
                0.5490110437906232,
            ],
        ),
    ];
    for (scheme, j_want, sum_want, max_want, first) in cases {
        let problem = tasks::quadrotor(Quadrotor::default(), "cylinder").unwrap();
        let mut t = Transcription::new(problem, scheme, 4).unwrap();
        assert_eq!((t.n(), t.m()), (65, 36 + 4));
        let y = quadrotor_test_vector(&t);
        assert!(
            close(y[12], 1.3810817036826644, 1e-15) && close(y[3], -0.07568024953079283, 1e-15)
        );
        assert!(
            close(t.objective(&y), j_want, 1e-12),
            "{scheme:?} J = {}",
            t.objective(&y)
        );
        let mut g = vec![0.0; t.m()];
        t.constraints(&y, &mut g);
        let defects = &g[..36];
        assert!(close(defects.iter().sum(), sum_want, 1e-12));
        assert!(close(
            defects.iter().fold(0.0, |a: f64, v| a.max(v.abs())),
            max_want,
            1e-12
        ));
        for (got, want) in defects[..12].iter().zip(first) {
            assert!(
                close(*got, want, 1e-12),
                "{scheme:?} defect 1: {got} vs {want}"
            );
        }
        let h = [
            11.639964746470264,
            1.6891690151528218,
            1.656518835427454,
            11.901721093633316,
        ];
        for (got, want) in g[36..].iter().zip(h) {
            assert!(close(*got, want, 1e-12));
        }
    }
}

#[test]
fn quadrotor_layout_counts_at_n50() {
    let problem = tasks::quadrotor(Quadrotor::default(), "cylinder").unwrap();
    let t = Transcription::new(problem, Scheme::HermiteSimpson, 50).unwrap();
    assert_eq!(t.n(), 801);
    assert_eq!(t.m(), 588 + 50);
    let (lo, hi) = t.variable_bounds();
    let fixed = lo.iter().zip(hi).filter(|(a, b)| a == b).count();
    assert_eq!(fixed, 24, "x_1 and x_N fixed by bounds");
    assert!(close(lo[800], 1.0 / 49.0, 1e-15) && close(hi[800], 10.0 / 49.0, 1e-15));
    let (glo, ghi) = t.constraint_bounds();
    assert!(close(glo[600], 1.5625, 1e-15) && ghi[600].is_infinite());
}

#[test]
fn ballbot_layout_guesses_and_row_names() {
    let problem = tasks::ballbot(Ballbot::default(), "two_obstacles_bounds").unwrap();
    let mut t = Transcription::new(problem, Scheme::HermiteSimpson, 100).unwrap();
    assert_eq!(t.n(), 13 * 100 + 1);
    assert_eq!(t.m(), 99 * 10 + 10 + 2 * 100);
    let (lo, hi) = t.variable_bounds();
    assert_eq!((lo[13 + 10], hi[13 + 10]), (-3.0, 3.0), "torque bounds");
    assert_eq!((lo[13 + 3], hi[13 + 3]), (-0.6, 0.6), "pitch-rate bounds");
    assert!(lo[13 + 6].is_infinite(), "ball angles free");
    assert!(close(hi[1300], 3.5 / 99.0, 1e-15));
    let zero = t.initial_guess(Guess::Zero);
    assert!(zero[..1300].iter().all(|v| *v == 0.0) && close(zero[1300], 2.25 / 99.0, 1e-15));
    let lin = t.initial_guess(Guess::Linear);
    assert!(close(lin[99 * 13 + 6], 8.0, 1e-15) && close(lin[99 * 13 + 8], 24.0, 1e-15));
    assert!(close(lin[50 * 13 + 8], 24.0 * 50.0 / 99.0, 1e-15));
    // the zero guess starts with the terminal rows violated by the goal itself
    assert!(close(t.terminal_error(&zero), 24.0, 1e-15));
    assert_eq!(
        t.row_name(17 * 10 + 3),
        "hermite_simpson defect, interval 17, dphi_p"
    );
    assert_eq!(t.row_name(990 + 8), "terminal state, node 99, th_y");
    assert_eq!(t.row_name(1000 + 2 * 7 + 1), "obstacle 1, node 7");
    assert!(
        t.row_violations(&lin).iter().any(|v| *v > 0.0),
        "the straight line hits an obstacle"
    );
}

#[test]
fn bad_input_is_rejected_with_the_field_named() {
    let p = tasks::ballbot(Ballbot::default(), "goto").unwrap();
    let err = Transcription::new(p.clone(), Scheme::Euler, 1)
        .unwrap_err()
        .to_string();
    assert!(err.contains("nodes"), "{err}");
    let mut bad = p.clone();
    bad.t_bounds = (3.0, 1.0);
    assert!(Transcription::new(bad, Scheme::Euler, 10)
        .unwrap_err()
        .to_string()
        .contains("t_bounds"));
    let mut bad = p.clone();
    bad.x_goal[3] = f64::INFINITY;
    assert!(Transcription::new(bad, Scheme::Euler, 10)
        .unwrap_err()
        .to_string()
        .contains("x_goal"));
    // A NaN goal component is free: one terminal row fewer, and none names it.
    let mut free = p.clone();
    free.x_goal[3] = f64::NAN;
    let fixed = Transcription::new(p.clone(), Scheme::Euler, 10).unwrap();
    let t = Transcription::new(free, Scheme::Euler, 10).unwrap();
    assert_eq!(t.m(), fixed.m() - 1);
    let state = p.model.state_names()[3];
    assert!((0..t.m())
        .map(|r| t.row_name(r))
        .all(|n| !(n.starts_with("terminal") && n.ends_with(state))));
    assert!(Scheme::parse("rk4")
        .unwrap_err()
        .to_string()
        .contains("hermite_simpson"));
    assert!(tasks::ballbot(Ballbot::default(), "slalom")
        .unwrap_err()
        .to_string()
        .contains("two_obstacles"));
}

/// `p' = v, v' = u`: polynomial trajectories are integrated exactly by each scheme's rule.
#[derive(Debug)]
struct DoubleIntegrator;

impl Dynamics for DoubleIntegrator {
    fn name(&self) -> &str {
        "double_integrator"
    }
    fn nx(&self) -> usize {
        2
    }
    fn nu(&self) -> usize {
        1
    }
    fn state_names(&self) -> Vec<&str> {
        vec!["p", "v"]
    }
    fn input_names(&self) -> Vec<&str> {
        vec!["a"]
    }
    fn f(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
        out[0] = x[1];
        out[1] = u[0];
    }
    fn jacobian(&self, x: &[f64], u: &[f64], out: &mut [f64], jac: &mut [f64]) {
        self.f(x, u, out);
        jac.copy_from_slice(&[0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    }
    fn hessian(&self, _x: &[f64], _u: &[f64], _lam: &[f64], hess: &mut [f64]) {
        hess.iter_mut().for_each(|v| *v = 0.0);
    }
    fn jacobian_pattern(&self) -> Vec<bool> {
        vec![false, true, false, false, false, true]
    }
    fn hessian_pattern(&self) -> Vec<bool> {
        vec![false; 9]
    }
    fn planar_position(&self) -> Option<[(usize, f64); 2]> {
        Some([(0, 1.0), (1, 1.0)])
    }
    fn parameters(&self) -> Vec<(&str, f64)> {
        vec![]
    }
}

fn double_integrator_problem() -> Problem {
    Problem {
        model: Arc::new(DoubleIntegrator),
        x_init: vec![0.0, 0.0],
        x_goal: vec![1.0, 0.0],
        q_diag: vec![1.0, 1.0],
        r_diag: vec![1.0],
        t_bounds: (0.5, 4.0),
        obstacles: vec![],
        clearance: 0.0,
        state_bounds: None,
        input_bounds: None,
        terminal: Terminal::Constraint,
        t_init: 2.0,
        terms: Default::default(),
    }
}

/// Max defect of the samples of `(p(t), v(t), u(t))` at the nodes.
fn max_defect_of(scheme: Scheme, traj: impl Fn(f64) -> [f64; 3]) -> f64 {
    let nodes = 7;
    let mut t = Transcription::new(double_integrator_problem(), scheme, nodes).unwrap();
    let dt = 0.37;
    let mut y = vec![0.0; t.n()];
    for k in 0..nodes {
        y[k * 3..k * 3 + 3].copy_from_slice(&traj(k as f64 * dt));
    }
    y[t.dt_index()] = dt;
    t.max_defect(&y)
}

#[test]
fn defects_vanish_on_trajectories_each_scheme_integrates_exactly() {
    // Euler: constant f (v constant, u = 0).
    let linear = |s: f64| [0.3 + 1.2 * s, 1.2, 0.0];
    // trapezoidal: f linear in t (u constant).
    let quadratic = |s: f64| [0.3 + 1.2 * s + 0.35 * s * s, 1.2 + 0.7 * s, 0.7];
    // Hermite-Simpson: cubic states, linear input.
    let cubic = |s: f64| {
        [
            0.3 + 1.2 * s + 0.35 * s * s - 0.4 * s.powi(3),
            1.2 + 0.7 * s - 1.2 * s * s,
            0.7 - 2.4 * s,
        ]
    };
    assert!(max_defect_of(Scheme::Euler, linear) < 1e-14);
    assert!(max_defect_of(Scheme::Euler, quadratic) > 1e-3);
    assert!(max_defect_of(Scheme::Trapezoidal, quadratic) < 1e-14);
    assert!(max_defect_of(Scheme::Trapezoidal, cubic) > 1e-3);
    assert!(max_defect_of(Scheme::HermiteSimpson, cubic) < 1e-14);
    let quartic = |s: f64| [s.powi(4), 4.0 * s.powi(3), 12.0 * s * s];
    assert!(max_defect_of(Scheme::HermiteSimpson, quartic) > 1e-4);
}

#[test]
fn cost_quadratures_are_exact_for_their_polynomial_degree() {
    // psi along the trajectory: p^2 + v^2 + u^2; with p = c (constant), v = u = 0 it is c^2.
    let nodes = 5;
    for scheme in common::SCHEMES {
        let mut t = Transcription::new(double_integrator_problem(), scheme, nodes).unwrap();
        let mut y = vec![0.0; t.n()];
        for k in 0..nodes {
            y[k * 3] = 0.5;
        }
        y[t.dt_index()] = 0.25;
        assert!(
            close(t.objective(&y), 0.25 * 0.25 * 4.0, 1e-15),
            "{scheme:?}"
        );
    }
    // Simpson integrates psi = (s)^2 exactly for p = s: int_0^1 s^2 = 1/3 (v = 1 adds 1).
    let mut t =
        Transcription::new(double_integrator_problem(), Scheme::HermiteSimpson, nodes).unwrap();
    let mut y = vec![0.0; t.n()];
    for k in 0..nodes {
        let s = k as f64 * 0.25;
        y[k * 3] = s;
        y[k * 3 + 1] = 1.0;
    }
    y[t.dt_index()] = 0.25;
    assert!(close(t.objective(&y), 1.0 / 3.0 + 1.0, 1e-14));
}

/// A transcription re-made for moved obstacles and a new initial state and duration
/// evaluates exactly as one built from scratch; another structure is refused.
#[test]
fn with_problem_matches_a_new_transcription() {
    let base = tasks::ballbot(Ballbot::default(), "one_obstacle").unwrap();
    let tr = Transcription::new(base.clone(), Scheme::HermiteSimpson, 12).unwrap();
    let mut moved = base.clone();
    moved.obstacles[0].center[0] += 0.05;
    moved.obstacles[0].center[1] -= 0.03;
    moved.x_init[1] = 0.2;
    moved.t_bounds = (0.8, 3.0);
    let mut fresh = Transcription::new(moved.clone(), Scheme::HermiteSimpson, 12).unwrap();
    let mut reused = tr.with_problem(moved.clone()).unwrap().unwrap();
    assert_eq!(reused.variable_bounds(), fresh.variable_bounds());
    assert_eq!(reused.constraint_bounds(), fresh.constraint_bounds());
    let mut rng = common::Lcg(7);
    let y = common::noisy_point(&fresh, &mut rng, 0.1);
    let (mut g1, mut g2) = (vec![0.0; fresh.m()], vec![0.0; fresh.m()]);
    fresh.constraints(&y, &mut g1);
    reused.constraints(&y, &mut g2);
    assert_eq!(g1, g2);
    assert_eq!(fresh.objective(&y), reused.objective(&y));
    let mut two = base.clone();
    two.obstacles.push(two.obstacles[0]);
    assert!(tr.with_problem(two).unwrap().is_none());
    let mut other_model = base.clone();
    other_model.model = Arc::new(Ballbot::default());
    assert!(tr.with_problem(other_model).unwrap().is_none());
    // A zero weight is left out of the Hessian pattern, so making it non-zero is another
    // structure.
    let mut weighted = base.clone();
    assert_eq!(weighted.q_diag[6], 0.0);
    weighted.q_diag[6] = 1.0;
    assert!(tr.with_problem(weighted).unwrap().is_none());
    let mut free = base.clone();
    free.x_goal[0] = f64::NAN;
    assert!(tr.with_problem(free).unwrap().is_none());
    let mut bad = base;
    bad.x_init[0] = f64::NAN;
    assert!(tr.with_problem(bad).is_err());
}
