//! `_core.Problem`: a motion problem built and validated once in Rust, from fields or as a
//! built-in model's preset task, and transcribed from there.

use crate::model::Model;
use crate::nlp::PyTranscription;
use crate::terms::PyTermFunction;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rusttraj_transcription::{
    Obstacle, PathConstraints, Problem, Scheme, Terminal, Terms, Transcription,
};
use std::sync::Arc;

fn value_error(e: impl ToString) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Bounds given as `(lower, upper)` lists.
type Bounds = Option<(Vec<f64>, Vec<f64>)>;

/// A validated motion problem (Rust).
#[pyclass(name = "Problem", module = "rusttraj._core", frozen)]
pub struct PyProblem {
    pub(crate) inner: Problem,
}

fn terminal_name(t: Terminal) -> &'static str {
    match t {
        Terminal::Constraint => "constraint",
        Terminal::Bounds => "bounds",
    }
}

#[pymethods]
impl PyProblem {
    /// The problem of `model` with these fields; every field is checked and errors name it.
    /// `terminal` is "constraint" (goal as constraint rows) or "bounds" (fixed variables);
    /// NaN goal components are free. `running_cost` (of `z = (x, u)`, added to the
    /// diagonal cost), `terminal_cost` (of `(x, T)`) and `path_constraints` (`(h, lo, hi)`,
    /// `h` of `z`) are the optional general terms.
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (model, x_init, x_goal, q, r, t_bounds, obstacles, clearance, state_bounds, input_bounds, terminal, t_init, running_cost=None, terminal_cost=None, path_constraints=None))]
    fn new(
        model: &Model,
        x_init: Vec<f64>,
        x_goal: Vec<f64>,
        q: Vec<f64>,
        r: Vec<f64>,
        t_bounds: (f64, f64),
        obstacles: Vec<(f64, f64, f64)>,
        clearance: f64,
        state_bounds: Bounds,
        input_bounds: Bounds,
        terminal: &str,
        t_init: f64,
        running_cost: Option<PyRef<'_, PyTermFunction>>,
        terminal_cost: Option<PyRef<'_, PyTermFunction>>,
        path_constraints: Option<(PyRef<'_, PyTermFunction>, Vec<f64>, Vec<f64>)>,
    ) -> PyResult<Self> {
        let terminal = match terminal {
            "constraint" => Terminal::Constraint,
            "bounds" => Terminal::Bounds,
            other => {
                return Err(PyValueError::new_err(format!(
                    "terminal: unknown value '{other}'; allowed: constraint, bounds"
                )))
            }
        };
        let inner = Problem {
            model: Arc::clone(&model.inner),
            x_init,
            x_goal,
            q_diag: q,
            r_diag: r,
            t_bounds,
            obstacles: obstacles
                .into_iter()
                .map(|(cx, cy, rho)| Obstacle {
                    center: [cx, cy],
                    radius: rho,
                })
                .collect(),
            clearance,
            state_bounds,
            input_bounds,
            terminal,
            t_init,
            terms: Terms {
                running_cost: running_cost.map(|t| Arc::clone(&t.inner)),
                terminal_cost: terminal_cost.map(|t| Arc::clone(&t.inner)),
                path_constraints: path_constraints.map(|(h, lo, hi)| {
                    Arc::new(PathConstraints {
                        h: (*h.inner).clone(),
                        lo,
                        hi,
                    })
                }),
            },
        };
        inner.validate().map_err(value_error)?;
        Ok(PyProblem { inner })
    }

    /// The preset task `name` of a built-in model (with the model's parameters).
    #[staticmethod]
    fn task(model: &Model, name: &str) -> PyResult<Self> {
        let entry = model.built_in.ok_or_else(|| {
            PyValueError::new_err(format!(
                "task: the user model '{}' has no preset tasks; build an rt.Problem",
                model.inner.name()
            ))
        })?;
        let params: Vec<(&str, f64)> = model.inner.parameters();
        let inner = (entry.task)(&params, name).map_err(value_error)?;
        Ok(PyProblem { inner })
    }

    /// The NLP of this problem under `scheme` on `nodes` nodes.
    fn transcribe(&self, scheme: &str, nodes: usize) -> PyResult<PyTranscription> {
        let scheme = Scheme::parse(scheme).map_err(value_error)?;
        Ok(PyTranscription::new(
            Transcription::new(self.inner.clone(), scheme, nodes).map_err(value_error)?,
        ))
    }

    /// Fixed initial state.
    #[getter]
    fn x_init(&self) -> Vec<f64> {
        self.inner.x_init.clone()
    }

    /// Goal state.
    #[getter]
    fn x_goal(&self) -> Vec<f64> {
        self.inner.x_goal.clone()
    }

    /// Diagonal of the state weight.
    #[getter]
    fn q(&self) -> Vec<f64> {
        self.inner.q_diag.clone()
    }

    /// Diagonal of the input weight.
    #[getter]
    fn r(&self) -> Vec<f64> {
        self.inner.r_diag.clone()
    }

    /// Bounds on the duration.
    #[getter]
    fn t_bounds(&self) -> (f64, f64) {
        self.inner.t_bounds
    }

    /// Circular obstacles `(cx, cy, radius)`.
    #[getter]
    fn obstacles(&self) -> Vec<(f64, f64, f64)> {
        let obstacles = &self.inner.obstacles;
        obstacles
            .iter()
            .map(|o| (o.center[0], o.center[1], o.radius))
            .collect()
    }

    /// Added to every obstacle radius [m].
    #[getter]
    fn clearance(&self) -> f64 {
        self.inner.clearance
    }

    /// State bounds `(lower, upper)`, if any.
    #[getter]
    fn state_bounds(&self) -> Bounds {
        self.inner.state_bounds.clone()
    }

    /// Input bounds `(lower, upper)`, if any.
    #[getter]
    fn input_bounds(&self) -> Bounds {
        self.inner.input_bounds.clone()
    }

    /// "constraint" or "bounds".
    #[getter]
    fn terminal(&self) -> &'static str {
        terminal_name(self.inner.terminal)
    }

    /// Duration of the zero and linear guesses.
    #[getter]
    fn t_init(&self) -> f64 {
        self.inner.t_init
    }
}
