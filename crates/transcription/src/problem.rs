//! The continuous optimal-control problem that a transcription discretises.

use crate::terms::Terms;
use rusttraj_dynamics::Dynamics;
use std::fmt;
use std::sync::Arc;

/// A circular keep-out region on the model's planar position: `|p - c| >= radius + clearance`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    /// Centre `(cx, cy)` [m].
    pub center: [f64; 2],
    /// Radius of the obstacle itself [m].
    pub radius: f64,
}

/// How the goal state is imposed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Terminal {
    /// `x_N - x_goal = 0` as constraint rows (docs/ballbot.md 6.2: the zero guess really starts
    /// with `x_N = 0`).
    Constraint,
    /// `x_goal <= x_N <= x_goal` as variable bounds (docs/quadrotor.md 5.2).
    Bounds,
}

/// Bad problem data, naming the field.
#[derive(Debug, Clone, PartialEq)]
pub struct ProblemError(pub String);

impl fmt::Display for ProblemError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ProblemError {}

/// A motion task: minimise `integral (x'Qx + u'Ru + L(x, u)) dt + phi(x_N, T)` from a fixed
/// initial state to a goal state (hard, except its NaN components, which are free) within
/// `[t_min, t_max]`, outside the obstacles, within the bounds and the path constraints.
/// `L`, `phi` and the path constraints are the optional [`Terms`].
#[derive(Debug, Clone)]
pub struct Problem {
    /// The robot model.
    pub model: Arc<dyn Dynamics>,
    /// Fixed initial state (imposed by variable bounds).
    pub x_init: Vec<f64>,
    /// Goal state (hard terminal condition); NaN components are free.
    pub x_goal: Vec<f64>,
    /// Diagonal of the state weight `Q`.
    pub q_diag: Vec<f64>,
    /// Diagonal of the input weight `R`.
    pub r_diag: Vec<f64>,
    /// Bounds on the duration `T`.
    pub t_bounds: (f64, f64),
    /// Circular obstacles on the planar position, enforced at every node.
    pub obstacles: Vec<Obstacle>,
    /// Added to every obstacle radius: the robot's footprint or a safety margin [m].
    pub clearance: f64,
    /// Optional simple bounds on the states at every node.
    pub state_bounds: Option<(Vec<f64>, Vec<f64>)>,
    /// Optional simple bounds on the inputs at every node.
    pub input_bounds: Option<(Vec<f64>, Vec<f64>)>,
    /// How the goal state is imposed.
    pub terminal: Terminal,
    /// Duration used by the `zero` and `linear` initial guesses.
    pub t_init: f64,
    /// General running and terminal costs and path constraints.
    pub terms: Terms,
}

fn check_len(name: &str, v: &[f64], n: usize) -> Result<(), ProblemError> {
    if v.len() != n {
        return Err(ProblemError(format!(
            "{name}: expected {n} values, got {}",
            v.len()
        )));
    }
    if v.iter().any(|x| x.is_nan()) {
        return Err(ProblemError(format!("{name}: NaN is not allowed")));
    }
    Ok(())
}

fn check_finite(name: &str, v: &[f64]) -> Result<(), ProblemError> {
    if v.iter().any(|x| !x.is_finite()) {
        return Err(ProblemError(format!("{name}: values must be finite")));
    }
    Ok(())
}

fn check_bounds(
    name: &str,
    b: &Option<(Vec<f64>, Vec<f64>)>,
    n: usize,
) -> Result<(), ProblemError> {
    if let Some((lo, hi)) = b {
        check_len(&format!("{name} (lower)"), lo, n)?;
        check_len(&format!("{name} (upper)"), hi, n)?;
        if let Some(i) = (0..n).find(|&i| lo[i] > hi[i]) {
            return Err(ProblemError(format!(
                "{name}: lower bound {} exceeds upper bound {} at index {i}",
                lo[i], hi[i]
            )));
        }
    }
    Ok(())
}

impl Problem {
    /// Checks every field; the error names the field and what it expects.
    pub fn validate(&self) -> Result<(), ProblemError> {
        let (nx, nu) = (self.model.nx(), self.model.nu());
        check_len("x_init", &self.x_init, nx)?;
        check_finite("x_init", &self.x_init)?;
        if self.x_goal.len() != nx {
            return Err(ProblemError(format!(
                "x_goal: expected {nx} values, got {}",
                self.x_goal.len()
            )));
        }
        if self.x_goal.iter().any(|v| v.is_infinite()) {
            return Err(ProblemError(
                "x_goal: values must be finite, or NaN for a free final state".into(),
            ));
        }
        check_len("Q", &self.q_diag, nx)?;
        check_len("R", &self.r_diag, nu)?;
        for (name, d) in [("Q", &self.q_diag), ("R", &self.r_diag)] {
            if d.iter().any(|v| !v.is_finite() || *v < 0.0) {
                return Err(ProblemError(format!(
                    "{name}: diagonal weights must be finite and >= 0"
                )));
            }
        }
        let (t_min, t_max) = self.t_bounds;
        if !(t_min.is_finite() && t_max.is_finite() && t_min > 0.0 && t_min <= t_max) {
            return Err(ProblemError(format!(
                "t_bounds: expected 0 < min <= max, both finite; got ({t_min}, {t_max})"
            )));
        }
        if !(self.t_init.is_finite() && self.t_init > 0.0) {
            return Err(ProblemError(format!(
                "t_init: expected a finite positive duration, got {}",
                self.t_init
            )));
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            if !(o.center.iter().all(|c| c.is_finite()) && o.radius.is_finite() && o.radius >= 0.0)
            {
                return Err(ProblemError(format!(
                    "obstacles[{i}]: expected finite (cx, cy) and radius >= 0"
                )));
            }
        }
        if !self.obstacles.is_empty() && self.model.planar_position().is_none() {
            return Err(ProblemError(format!(
                "obstacles: the model '{}' has no planar position for obstacles to act on",
                self.model.name()
            )));
        }
        if !(self.clearance.is_finite() && self.clearance >= 0.0) {
            return Err(ProblemError(format!(
                "clearance: expected a finite value >= 0, got {}",
                self.clearance
            )));
        }
        check_bounds("state_bounds", &self.state_bounds, nx)?;
        check_bounds("input_bounds", &self.input_bounds, nu)?;
        self.terms.validate(nx, nu)?;
        for (name, x) in [("x_init", &self.x_init), ("x_goal", &self.x_goal)] {
            self.check_within_state_bounds(name, x)?;
        }
        Ok(())
    }

    /// The fixed boundary state `x` must satisfy `state_bounds`: the NLP pins it at the
    /// first or last node, where the bounds also apply.
    fn check_within_state_bounds(&self, name: &str, x: &[f64]) -> Result<(), ProblemError> {
        let Some((lo, hi)) = &self.state_bounds else {
            return Ok(());
        };
        // NaN (free) goal components are not checked.
        if let Some(i) = (0..x.len()).find(|&i| lo[i] > x[i] || x[i] > hi[i]) {
            return Err(ProblemError(format!(
                "{name}: component {i} ({}) = {} lies outside state_bounds [{}, {}]; \
                 widen state_bounds or move {name}",
                self.model.state_names()[i],
                x[i],
                lo[i],
                hi[i]
            )));
        }
        Ok(())
    }

    /// The goal components that are fixed (not NaN), in order.
    pub fn fixed_goal(&self) -> Vec<usize> {
        (0..self.x_goal.len())
            .filter(|&i| !self.x_goal[i].is_nan())
            .collect()
    }

    /// Squared keep-out radius of obstacle `o`: `(radius + clearance)^2`.
    pub fn keep_out_sq(&self, o: &Obstacle) -> f64 {
        (o.radius + self.clearance).powi(2)
    }

    /// The running cost `x'Qx + u'Ru`.
    pub fn running_cost(&self, x: &[f64], u: &[f64]) -> f64 {
        let qx: f64 = x.iter().zip(&self.q_diag).map(|(v, q)| q * v * v).sum();
        let ru: f64 = u.iter().zip(&self.r_diag).map(|(v, r)| r * v * v).sum();
        qx + ru
    }
}
