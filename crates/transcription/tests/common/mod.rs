//! Shared helpers for the transcription tests.
#![allow(dead_code)]

use rusttraj_dynamics::{Ballbot, Quadrotor};
use rusttraj_transcription::{tasks, Guess, Nlp, Problem, Scheme, Transcription};

/// Deterministic pseudo-random numbers.
pub struct Lcg(pub u64);
impl Lcg {
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// Every paper task.
pub fn all_tasks() -> Vec<(String, Problem)> {
    let mut out: Vec<(String, Problem)> = tasks::BALLBOT_TASKS
        .iter()
        .map(|t| {
            (
                format!("ballbot/{t}"),
                tasks::ballbot(Ballbot::default(), t).unwrap(),
            )
        })
        .collect();
    out.push((
        "quadrotor/cylinder".into(),
        tasks::quadrotor(Quadrotor::default(), "cylinder").unwrap(),
    ));
    out
}

pub const SCHEMES: [Scheme; 3] = [Scheme::Euler, Scheme::Trapezoidal, Scheme::HermiteSimpson];

/// The linear guess plus noise, with a dT inside its bounds.
pub fn noisy_point(t: &Transcription, rng: &mut Lcg, scale: f64) -> Vec<f64> {
    let mut y = t.initial_guess(Guess::Linear);
    let n = y.len();
    for v in y.iter_mut().take(n - 1) {
        *v += rng.uniform(-scale, scale);
    }
    let (lo, hi) = t.variable_bounds();
    y[n - 1] = 0.5 * (lo[n - 1] + hi[n - 1]);
    y
}
