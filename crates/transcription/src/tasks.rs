//! The paper's tasks as named presets (docs/ballbot.md 6.5, docs/quadrotor.md 4).

use crate::problem::{Obstacle, Problem, ProblemError, Terminal};
use crate::terms::Terms;
use rusttraj_dynamics::{Ballbot, Dynamics, Quadrotor};
use std::sync::Arc;

/// The ballbot task names.
pub const BALLBOT_TASKS: &[&str] = &[
    "goto",
    "one_obstacle",
    "two_obstacles",
    "two_obstacles_bounds",
];
/// The quadrotor task names.
pub const QUADROTOR_TASKS: &[&str] = &["cylinder"];

/// Obstacle O1 of docs/ballbot.md 6.5.
pub const BALLBOT_O1: Obstacle = Obstacle {
    center: [0.10, 1.00],
    radius: 0.30,
};
/// Obstacle O2 of docs/ballbot.md 6.5.
pub const BALLBOT_O2: Obstacle = Obstacle {
    center: [0.95, 2.10],
    radius: 0.30,
};

/// A ballbot task: start at rest at the origin, end at rest at (1 m, 3 m), upright, yaw 0.
/// The ball's footprint `r_b` is the obstacles' clearance.
pub fn ballbot(model: Ballbot, name: &str) -> Result<Problem, ProblemError> {
    let obstacles = match name {
        "goto" => vec![],
        "one_obstacle" => vec![BALLBOT_O1],
        "two_obstacles" | "two_obstacles_bounds" => vec![BALLBOT_O1, BALLBOT_O2],
        other => return Err(unknown(other, BALLBOT_TASKS)),
    };
    let (state_bounds, input_bounds) = if name == "two_obstacles_bounds" {
        let inf = f64::INFINITY;
        let hi = vec![0.2, 0.6, 0.2, 0.6, inf, inf, inf, inf, inf, inf];
        let lo = hi.iter().map(|v| -v).collect();
        (Some((lo, hi)), Some((vec![-3.0; 3], vec![3.0; 3])))
    } else {
        (None, None)
    };
    let clearance = model.params().r_b;
    let mut x_goal = vec![0.0; 10];
    x_goal[6] = 8.0;
    x_goal[8] = 24.0;
    Ok(Problem {
        model: Arc::new(model),
        x_init: vec![0.0; 10],
        x_goal,
        q_diag: vec![10.0, 1.0, 10.0, 1.0, 10.0, 1.0, 0.0, 0.1, 0.0, 0.1],
        r_diag: vec![1.0; 3],
        t_bounds: (1.0, 3.5),
        obstacles,
        clearance,
        state_bounds,
        input_bounds,
        terminal: Terminal::Constraint,
        t_init: 2.25,
        terms: Terms::default(),
    })
}

/// The quadrotor task: hover at the origin to hover at (5, 5, 5) around a vertical cylinder
/// of radius 1 at (2.5, 2.5) with a 0.25 m safety margin, thrusts in `[0, F_max]`.
pub fn quadrotor(model: Quadrotor, name: &str) -> Result<Problem, ProblemError> {
    if name != "cylinder" {
        return Err(unknown(name, QUADROTOR_TASKS));
    }
    let f_max = model.params().F_max;
    let nx = model.nx();
    let mut x_goal = vec![0.0; nx];
    x_goal[..3].copy_from_slice(&[5.0, 5.0, 5.0]);
    Ok(Problem {
        model: Arc::new(model),
        x_init: vec![0.0; nx],
        x_goal,
        q_diag: vec![0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.1, 0.1, 0.1],
        r_diag: vec![1.0; 4],
        t_bounds: (1.0, 10.0),
        obstacles: vec![Obstacle {
            center: [2.5, 2.5],
            radius: 1.0,
        }],
        clearance: 0.25,
        state_bounds: None,
        input_bounds: Some((vec![0.0; 4], vec![f_max; 4])),
        terminal: Terminal::Bounds,
        t_init: 5.0,
        terms: Terms::default(),
    })
}

fn unknown(name: &str, allowed: &[&str]) -> ProblemError {
    ProblemError(format!(
        "task: unknown task '{name}'; allowed: {}",
        allowed.join(", ")
    ))
}
