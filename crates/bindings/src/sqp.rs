//! `Transcription.solve_sqp`: the Rust SQP on a transcribed NLP, with the GIL released.

use crate::nlp::PyTranscription;
use crate::result::PySqpResult;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyString};
use rusttraj_sqp::{ActiveSet, OptionValue, SqpSettings, SqpSolver, WarmStart};
use rusttraj_transcription::Nlp;
use std::sync::Mutex;

fn option_value(name: &str, value: &Bound<'_, PyAny>) -> PyResult<OptionValue> {
    if value.is_instance_of::<PyBool>() {
        Ok(OptionValue::Bool(value.extract()?))
    } else if value.is_instance_of::<PyInt>() {
        Ok(OptionValue::Int(value.extract()?))
    } else if value.is_instance_of::<PyFloat>() {
        Ok(OptionValue::Float(value.extract()?))
    } else if value.is_instance_of::<PyString>() {
        Ok(OptionValue::Str(value.extract()?))
    } else {
        Err(PyValueError::new_err(format!(
            "options['{name}']: expected a number, bool or string, got {}",
            value.get_type().name()?
        )))
    }
}

/// The SQP solver with `options` (settings by name) applied and checked.
fn solver_from(options: &Bound<'_, PyDict>) -> PyResult<SqpSolver> {
    let mut settings = SqpSettings::default();
    for (key, value) in options.iter() {
        let name: String = key.extract()?;
        settings
            .set_option(&name, option_value(&name, &value)?)
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
    }
    SqpSolver::new(settings).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// Checks SQP `options` without solving: ValueError naming a bad option and the allowed
/// values, as `solve_sqp` would raise.
#[pyfunction]
pub fn check_sqp_options(options: &Bound<'_, PyDict>) -> PyResult<()> {
    solver_from(options).map(|_| ())
}

/// The dual part of an SQP starting point: constraint multipliers `lambda_`, bound
/// multipliers `z_lo` and `z_hi`, and optionally the working set of a previous solve
/// (`active_constraints`, `active_variables`: -1 at the lower bound, 1 at the upper
/// bound or an equality, 0 neither), as `solve_sqp` returns them.
#[pyclass(name = "SqpWarmStart", module = "rusttraj._core", frozen)]
pub struct PySqpWarmStart {
    inner: WarmStart,
}

#[pymethods]
impl PySqpWarmStart {
    #[new]
    #[pyo3(signature = (lambda_, z_lo, z_hi, active_constraints=None, active_variables=None))]
    fn new(
        lambda_: Vec<f64>,
        z_lo: Vec<f64>,
        z_hi: Vec<f64>,
        active_constraints: Option<Vec<i8>>,
        active_variables: Option<Vec<i8>>,
    ) -> PyResult<Self> {
        let active = match (active_constraints, active_variables) {
            (Some(constraints), Some(variables)) => Some(ActiveSet {
                constraints,
                variables,
            }),
            (None, None) => None,
            _ => {
                return Err(PyValueError::new_err(
                    "active_constraints, active_variables: give both or neither",
                ))
            }
        };
        Ok(Self {
            inner: WarmStart {
                lambda: lambda_,
                z_lo,
                z_hi,
                active,
            },
        })
    }
}

/// An SQP solver with fixed `options` (settings by name) that keeps what it built from
/// the last NLP's structure: a repeated solve of an NLP with the same structure (a replan)
/// skips the pattern analysis and symbolic factorisations.
#[pyclass(name = "SqpSolver", module = "rusttraj._core")]
pub struct PySqpSolver {
    // A Mutex makes the solver (whose iteration callback is Send, not Sync) shareable as
    // a Python object; `solve` takes `&mut self`, so the lock is never contended.
    inner: Mutex<SqpSolver>,
}

#[pymethods]
impl PySqpSolver {
    #[new]
    fn new(options: &Bound<'_, PyDict>) -> PyResult<Self> {
        Ok(Self {
            inner: Mutex::new(solver_from(options)?),
        })
    }

    /// Solves `tr` from `y0` (and `warm`), as `solve_sqp` does; `max_iter`, if given,
    /// replaces the iteration limit for this and later solves.
    #[pyo3(signature = (tr, y0, warm=None, max_iter=None))]
    fn solve<'py>(
        &mut self,
        py: Python<'py>,
        tr: PyRefMut<'py, PyTranscription>,
        y0: Vec<f64>,
        warm: Option<PyRef<'py, PySqpWarmStart>>,
        max_iter: Option<usize>,
    ) -> PyResult<Py<PySqpResult>> {
        let solver = self
            .inner
            .get_mut()
            .map_err(|_| PyValueError::new_err("SqpSolver: a previous solve panicked"))?;
        if let Some(max_iter) = max_iter {
            solver.set_max_iter(max_iter);
        }
        run(py, solver, tr, y0, warm)
    }
}

/// Solves `tr` with the Rust SQP from `y0` (and the multipliers and working set of `warm`);
/// `options` are SQP settings by name. Returns an `SqpResult`. The GIL is released
/// during the solve; Ctrl-C (checked once per major iteration) ends it with status
/// "interrupted".
#[pyfunction]
#[pyo3(signature = (tr, y0, options, warm=None))]
pub fn solve_sqp<'py>(
    py: Python<'py>,
    tr: PyRefMut<'py, PyTranscription>,
    y0: Vec<f64>,
    options: &Bound<'py, PyDict>,
    warm: Option<PyRef<'py, PySqpWarmStart>>,
) -> PyResult<Py<PySqpResult>> {
    let mut solver = solver_from(options)?;
    run(py, &mut solver, tr, y0, warm)
}

fn run<'py>(
    py: Python<'py>,
    solver: &mut SqpSolver,
    mut tr: PyRefMut<'py, PyTranscription>,
    y0: Vec<f64>,
    warm: Option<PyRef<'py, PySqpWarmStart>>,
) -> PyResult<Py<PySqpResult>> {
    if y0.len() != tr.inner.n() {
        return Err(PyValueError::new_err(format!(
            "y0: expected shape ({},), got ({},)",
            tr.inner.n(),
            y0.len()
        )));
    }
    solver.set_callback(|_info| Python::with_gil(|py| py.check_signals().is_ok()));
    let nlp = &mut tr.inner;
    let warm = warm.as_ref().map(|w| &w.inner);
    let result = py
        .allow_threads(|| solver.solve_warm(nlp, &y0, warm))
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    PySqpResult::new_py(py, result)
}
