//! `_core.TermFunction`: a general problem term (a running or terminal cost, or path
//! constraints) as checked tapes for its value, Jacobian and Lagrangian Hessian.

use crate::tape::PyTape;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rusttraj_transcription::TermFunction;
use std::sync::Arc;

/// A vector function of one argument vector, as tapes (Rust), checked when built.
#[pyclass(name = "TermFunction", module = "rusttraj._core", frozen)]
pub struct PyTermFunction {
    pub(crate) inner: Arc<TermFunction>,
}

#[pymethods]
impl PyTermFunction {
    /// `value`: argument `v`, output `r`; `jacobian`: outputs `r` and `dr/dv`; `hessian`:
    /// arguments `v` and `lam`, output the Hessian of `lam . r`. `name` prefixes errors.
    #[new]
    fn new(name: &str, value: &PyTape, jacobian: &PyTape, hessian: &PyTape) -> PyResult<Self> {
        let inner = TermFunction::new(
            name,
            value.inner.clone(),
            jacobian.inner.clone(),
            hessian.inner.clone(),
        )
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(PyTermFunction {
            inner: Arc::new(inner),
        })
    }

    /// Length of the argument.
    #[getter]
    fn n_in(&self) -> usize {
        self.inner.n_in()
    }

    /// Length of the value.
    #[getter]
    fn n_out(&self) -> usize {
        self.inner.n_out()
    }
}
