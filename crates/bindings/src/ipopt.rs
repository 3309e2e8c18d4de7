//! `_core.solve_ipopt` and `_core.check_ipopt_options`: IPOPT from a `libipopt` loaded at
//! run time, driven from Rust through its C interface, with the GIL released.

use crate::nlp::PyTranscription;
use crate::result::PyIpoptResult;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyString};
use pyo3::IntoPyObjectExt;
use rusttraj_ipopt::{IpoptLibrary, KeptProblem, OptionValue, StartMultipliers};
use rusttraj_transcription::Nlp;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock, TryLockError};

/// Libraries stay loaded once opened: unloading and reloading a libipopt (and its MUMPS)
/// per solve would cost more than many solves.
fn library(path: &str) -> PyResult<Arc<IpoptLibrary>> {
    static LOADED: OnceLock<Mutex<HashMap<String, Arc<IpoptLibrary>>>> = OnceLock::new();
    let mut loaded = LOADED
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    if let Some(lib) = loaded.get(path) {
        return Ok(Arc::clone(lib));
    }
    let lib = Arc::new(IpoptLibrary::load(path).map_err(|e| PyValueError::new_err(e.0))?);
    loaded.insert(path.to_string(), Arc::clone(&lib));
    Ok(lib)
}

fn option_value(name: &str, value: &Bound<'_, PyAny>) -> PyResult<OptionValue> {
    if value.is_instance_of::<PyBool>() {
        Err(PyValueError::new_err(format!(
            "options['{name}']: expected a number or a string, got {value} (IPOPT's switches \
             take 'yes' or 'no')"
        )))
    } else if value.is_instance_of::<PyInt>() {
        Ok(OptionValue::Int(value.extract().map_err(|_| {
            PyValueError::new_err(format!("options['{name}']: {value} is out of range"))
        })?))
    } else if value.is_instance_of::<PyFloat>() {
        Ok(OptionValue::Num(value.extract()?))
    } else if value.is_instance_of::<PyString>() {
        Ok(OptionValue::Str(value.extract()?))
    } else {
        Err(PyValueError::new_err(format!(
            "options['{name}']: expected a number or a string, got {}",
            value.get_type().name()?
        )))
    }
}

/// `options` (a dict of IPOPT option names to int, float or str) as the driver's list.
fn option_list(options: &Bound<'_, PyDict>) -> PyResult<Vec<(String, OptionValue)>> {
    let mut opts = Vec::with_capacity(options.len());
    for (key, value) in options.iter() {
        let name: String = key.extract().map_err(|_| {
            PyValueError::new_err(format!(
                "options: keys must be IPOPT option names, got {key}"
            ))
        })?;
        opts.push((name.clone(), option_value(&name, &value)?));
    }
    Ok(opts)
}

/// Checks `options` (as for `solve_ipopt`) with the IPOPT in the shared library
/// `library_path` without solving, and returns them in the types IPOPT accepted (an int
/// given for a real option comes back a float, and the other way round). ValueError
/// naming the first option IPOPT rejects; IPOPT prints its reason to standard output.
#[pyfunction]
pub fn check_ipopt_options<'py>(
    py: Python<'py>,
    library_path: &str,
    options: &Bound<'py, PyDict>,
) -> PyResult<Bound<'py, PyDict>> {
    let lib = library(library_path)?;
    let opts = option_list(options)?;
    let accepted =
        rusttraj_ipopt::check_options(&lib, &opts).map_err(|e| PyValueError::new_err(e.0))?;
    let out = PyDict::new(py);
    for (name, value) in accepted {
        let v = match value {
            OptionValue::Str(s) => s.into_bound_py_any(py)?,
            OptionValue::Int(i) => i.into_bound_py_any(py)?,
            OptionValue::Num(x) => x.into_bound_py_any(py)?,
        };
        out.set_item(name, v)?;
    }
    Ok(out)
}

/// An IPOPT problem kept between solves (`solve_ipopt(..., kept=...)`): a solve with the
/// same bounds, sizes and options as the one before runs on that solve's IPOPT problem
/// again instead of creating one (IPOPT copies the bounds and keeps the options in it).
#[pyclass(name = "KeptIpoptProblem", module = "rusttraj._core")]
#[derive(Default)]
pub struct PyKeptIpoptProblem {
    // Held by one solve at a time (an IPOPT problem is not to be shared between threads).
    inner: Mutex<KeptProblem>,
}

#[pymethods]
impl PyKeptIpoptProblem {
    #[new]
    fn new() -> Self {
        Self::default()
    }

    /// How many solves ran on a kept problem instead of a new one.
    #[getter]
    fn reuses(&self) -> usize {
        self.kept().reuses()
    }
}

impl PyKeptIpoptProblem {
    fn kept(&self) -> std::sync::MutexGuard<'_, KeptProblem> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// Solves `tr` from `y0` with the IPOPT in the shared library `library`; `options` are
/// IPOPT options by name (int, float or str, in the option's own type). `lambda_`, `z_lo`
/// and `z_hi` (all three or none) are starting constraint and bound multipliers, read by
/// IPOPT when `warm_start_init_point` is "yes". `kept` (a `KeptIpoptProblem`) keeps the
/// IPOPT problem for the next solve with the same bounds and options. Returns an
/// `IpoptResult`; an option IPOPT rejects, a start of the wrong size or a library without
/// IPOPT's C interface raises ValueError. Ctrl-C (checked once per iteration) stops the
/// solve.
#[pyfunction]
#[pyo3(signature = (tr, library_path, y0, options, lambda_=None, z_lo=None, z_hi=None, kept=None))]
#[allow(clippy::too_many_arguments)]
pub fn solve_ipopt<'py>(
    py: Python<'py>,
    mut tr: PyRefMut<'py, PyTranscription>,
    library_path: &str,
    y0: Vec<f64>,
    options: &Bound<'py, PyDict>,
    lambda_: Option<Vec<f64>>,
    z_lo: Option<Vec<f64>>,
    z_hi: Option<Vec<f64>>,
    kept: Option<PyRef<'py, PyKeptIpoptProblem>>,
) -> PyResult<Py<PyIpoptResult>> {
    if y0.len() != tr.inner.n() {
        return Err(PyValueError::new_err(format!(
            "y0: expected shape ({},), got ({},)",
            tr.inner.n(),
            y0.len()
        )));
    }
    let lib = library(library_path)?;
    let opts = option_list(options)?;
    let multipliers = match (&lambda_, &z_lo, &z_hi) {
        (Some(lambda), Some(z_lo), Some(z_hi)) => Some(StartMultipliers { lambda, z_lo, z_hi }),
        (None, None, None) => None,
        _ => {
            return Err(PyValueError::new_err(
                "lambda_, z_lo, z_hi: give all three or none",
            ))
        }
    };
    let nlp = &mut tr.inner;
    // A kept problem another thread is solving on is left to it: this solve makes its own
    // (waiting for it here, with the GIL held, would block that solve's Ctrl-C checks).
    let mut kept = kept.as_ref().and_then(|k| match k.inner.try_lock() {
        Ok(guard) => Some(guard),
        Err(TryLockError::Poisoned(e)) => Some(e.into_inner()),
        Err(TryLockError::WouldBlock) => None,
    });
    let kept = kept.as_deref_mut();
    let mut keep_going = || Python::with_gil(|py| py.check_signals().is_ok());
    let result = py
        .allow_threads(|| {
            rusttraj_ipopt::solve(&lib, nlp, &y0, multipliers, &opts, &mut keep_going, kept)
        })
        .map_err(|e| PyValueError::new_err(e.0))?;
    PyIpoptResult::new_py(py, result)
}
