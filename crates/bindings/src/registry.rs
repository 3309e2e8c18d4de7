//! The one registry of built-in models: each entry builds its model from parameter
//! overrides and its preset tasks. Nothing else in rusttraj asks for a model by name; a
//! new built-in model is its file in `crates/dynamics` plus one entry here.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rusttraj_dynamics::{Ballbot, Dynamics, ParamError, Quadrotor};
use rusttraj_transcription::{tasks, Problem, ProblemError};
use std::sync::Arc;

/// Parameter overrides by name.
type Overrides<'a> = &'a [(&'a str, f64)];
/// A built model, and (for the ballbot) the concrete model for its mechanics helpers.
type Built = (Arc<dyn Dynamics>, Option<Ballbot>);

/// A built-in model: its constructor and its preset tasks.
pub struct BuiltIn {
    /// The model's name.
    pub name: &'static str,
    /// The model with the default parameters except the overrides.
    pub build: fn(Overrides) -> Result<Built, ParamError>,
    /// The named preset task of the model with these parameters.
    pub task: fn(Overrides, &str) -> Result<Problem, ProblemError>,
    /// The preset task names.
    pub tasks: &'static [&'static str],
}

fn ballbot(p: Overrides) -> Result<Built, ParamError> {
    let b = Ballbot::with_overrides(p)?;
    Ok((Arc::new(b.clone()), Some(b)))
}

fn ballbot_task(p: Overrides, name: &str) -> Result<Problem, ProblemError> {
    let model = Ballbot::with_overrides(p).map_err(|e| ProblemError(e.to_string()))?;
    tasks::ballbot(model, name)
}

fn quadrotor(p: Overrides) -> Result<Built, ParamError> {
    Ok((Arc::new(Quadrotor::with_overrides(p)?), None))
}

fn quadrotor_task(p: Overrides, name: &str) -> Result<Problem, ProblemError> {
    let model = Quadrotor::with_overrides(p).map_err(|e| ProblemError(e.to_string()))?;
    tasks::quadrotor(model, name)
}

/// Every built-in model.
pub const BUILT_IN: &[BuiltIn] = &[
    BuiltIn {
        name: "ballbot",
        build: ballbot,
        task: ballbot_task,
        tasks: tasks::BALLBOT_TASKS,
    },
    BuiltIn {
        name: "quadrotor",
        build: quadrotor,
        task: quadrotor_task,
        tasks: tasks::QUADROTOR_TASKS,
    },
];

/// The built-in model called `name`, or an error listing the names.
pub fn find(name: &str) -> PyResult<&'static BuiltIn> {
    BUILT_IN.iter().find(|b| b.name == name).ok_or_else(|| {
        let names: Vec<&str> = BUILT_IN.iter().map(|b| b.name).collect();
        PyValueError::new_err(format!(
            "model: unknown model '{name}'; allowed: {}",
            names.join(", ")
        ))
    })
}
