//! `_core.Transcription`: a transcribed problem, evaluated from Python into caller-owned
//! numpy buffers (one Rust call per solver callback, no Python loop over nodes).

use crate::problem::PyProblem;
use numpy::{IntoPyArray, PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadwriteArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rusttraj_transcription::{Guess, Nlp, Transcription};

fn value_error(e: impl ToString) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A transcribed NLP (Rust).
#[pyclass(name = "Transcription", module = "rusttraj._core")]
pub struct PyTranscription {
    pub(crate) inner: Transcription,
}

fn check_len(name: &str, got: usize, want: usize) -> PyResult<()> {
    if got != want {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape ({want},), got ({got},)"
        )));
    }
    Ok(())
}

/// `out` borrowed for writing. An `out` that shares memory with an input (`tr.gradient(y,
/// y)`) or is read-only is a ValueError, where the borrow would otherwise panic.
fn writable<'py>(out: &Bound<'py, PyArray1<f64>>) -> PyResult<PyReadwriteArray1<'py, f64>> {
    out.try_readwrite().map_err(|_| {
        PyValueError::new_err(
            "out: expected a writable float64 array that shares no memory with the inputs \
             (y, lam)",
        )
    })
}

#[pymethods]
impl PyTranscription {
    /// This transcription for `problem` with every pattern kept, if `problem` has the same
    /// structure (model object, terminal kind, number of obstacles, bounds given or not);
    /// else None. Only values change: a replan's moved obstacles and new initial state.
    fn with_problem(&self, problem: PyRef<'_, PyProblem>) -> PyResult<Option<PyTranscription>> {
        let inner = self
            .inner
            .with_problem(problem.inner.clone())
            .map_err(value_error)?;
        Ok(inner.map(|inner| PyTranscription { inner }))
    }

    /// Number of variables.
    #[getter]
    fn n(&self) -> usize {
        self.inner.n()
    }

    /// Number of constraint rows.
    #[getter]
    fn m(&self) -> usize {
        self.inner.m()
    }

    /// Number of nodes.
    #[getter]
    fn nodes(&self) -> usize {
        self.inner.nodes()
    }

    /// The scheme's name.
    #[getter]
    fn scheme(&self) -> &'static str {
        self.inner.scheme().name()
    }

    /// `(y_lo, y_hi)`.
    fn variable_bounds<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
        let (lo, hi) = self.inner.variable_bounds();
        (lo.to_vec().into_pyarray(py), hi.to_vec().into_pyarray(py))
    }

    /// `(g_lo, g_hi)`.
    fn constraint_bounds<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
        let (lo, hi) = self.inner.constraint_bounds();
        (lo.to_vec().into_pyarray(py), hi.to_vec().into_pyarray(py))
    }

    /// The `zero` or `linear` initial guess.
    fn initial_guess<'py>(
        &self,
        py: Python<'py>,
        kind: &str,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let guess = Guess::parse(kind).map_err(value_error)?;
        Ok(self.inner.initial_guess(guess).into_pyarray(py))
    }

    /// `J(y)`.
    fn objective(&mut self, y: PyReadonlyArray1<'_, f64>) -> PyResult<f64> {
        let y = y.as_slice()?;
        check_len("y", y.len(), self.inner.n())?;
        Ok(self.inner.objective(y))
    }

    /// Writes `dJ/dy` into `out`.
    fn gradient(
        &mut self,
        y: PyReadonlyArray1<'_, f64>,
        out: &Bound<'_, PyArray1<f64>>,
    ) -> PyResult<()> {
        let mut out = writable(out)?;
        let (y, out) = (y.as_slice()?, out.as_slice_mut()?);
        check_len("y", y.len(), self.inner.n())?;
        check_len("out", out.len(), self.inner.n())?;
        self.inner.gradient(y, out);
        Ok(())
    }

    /// Writes `g(y)` into `out`.
    fn constraints(
        &mut self,
        y: PyReadonlyArray1<'_, f64>,
        out: &Bound<'_, PyArray1<f64>>,
    ) -> PyResult<()> {
        let mut out = writable(out)?;
        let (y, out) = (y.as_slice()?, out.as_slice_mut()?);
        check_len("y", y.len(), self.inner.n())?;
        check_len("out", out.len(), self.inner.m())?;
        self.inner.constraints(y, out);
        Ok(())
    }

    /// At a new point: `J(y)` returned, and `dJ/dy`, `g(y)` and the Jacobian values
    /// written into `grad`, `g` and `jac`, in one call (the nodes are evaluated once).
    fn evaluate(
        &mut self,
        y: PyReadonlyArray1<'_, f64>,
        mut grad: PyReadwriteArray1<'_, f64>,
        mut g: PyReadwriteArray1<'_, f64>,
        mut jac: PyReadwriteArray1<'_, f64>,
    ) -> PyResult<f64> {
        let y = y.as_slice()?;
        let (grad, g, jac) = (grad.as_slice_mut()?, g.as_slice_mut()?, jac.as_slice_mut()?);
        check_len("y", y.len(), self.inner.n())?;
        check_len("grad", grad.len(), self.inner.n())?;
        check_len("g", g.len(), self.inner.m())?;
        check_len("jac", jac.len(), self.inner.jacobian_structure().0.len())?;
        self.inner.jacobian_values(y, jac);
        self.inner.gradient(y, grad);
        self.inner.constraints(y, g);
        Ok(self.inner.objective(y))
    }

    /// `(rows, cols)` of the constraint Jacobian.
    fn jacobian_structure<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<usize>>, Bound<'py, PyArray1<usize>>) {
        let (r, c) = self.inner.jacobian_structure();
        (r.to_vec().into_pyarray(py), c.to_vec().into_pyarray(py))
    }

    /// Writes the Jacobian values into `out`.
    fn jacobian_values(
        &mut self,
        y: PyReadonlyArray1<'_, f64>,
        out: &Bound<'_, PyArray1<f64>>,
    ) -> PyResult<()> {
        let mut out = writable(out)?;
        let (y, out) = (y.as_slice()?, out.as_slice_mut()?);
        check_len("y", y.len(), self.inner.n())?;
        check_len("out", out.len(), self.inner.jacobian_structure().0.len())?;
        self.inner.jacobian_values(y, out);
        Ok(())
    }

    /// `(rows, cols)` of the Lagrangian Hessian's lower triangle.
    fn hessian_structure<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<usize>>, Bound<'py, PyArray1<usize>>) {
        let (r, c) = self.inner.hessian_structure();
        (r.to_vec().into_pyarray(py), c.to_vec().into_pyarray(py))
    }

    /// Writes the Lagrangian Hessian values into `out`.
    fn hessian_values(
        &mut self,
        y: PyReadonlyArray1<'_, f64>,
        obj_factor: f64,
        lam: PyReadonlyArray1<'_, f64>,
        out: &Bound<'_, PyArray1<f64>>,
    ) -> PyResult<()> {
        let mut out = writable(out)?;
        let (y, lam, out) = (y.as_slice()?, lam.as_slice()?, out.as_slice_mut()?);
        check_len("y", y.len(), self.inner.n())?;
        check_len("lam", lam.len(), self.inner.m())?;
        check_len("out", out.len(), self.inner.hessian_structure().0.len())?;
        self.inner.hessian_values(y, obj_factor, lam, out);
        Ok(())
    }

    /// The name of every constraint row.
    fn row_names(&self) -> Vec<String> {
        (0..self.inner.m())
            .map(|r| self.inner.row_name(r))
            .collect()
    }

    /// Violation of every constraint row at `y`.
    fn row_violations<'py>(
        &mut self,
        py: Python<'py>,
        y: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let y = y.as_slice()?;
        check_len("y", y.len(), self.inner.n())?;
        Ok(self.inner.row_violations(y).into_pyarray(py))
    }

    /// Violation of every variable bound at `y`.
    fn variable_violations<'py>(
        &self,
        py: Python<'py>,
        y: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let y = y.as_slice()?;
        check_len("y", y.len(), self.inner.n())?;
        Ok(self.inner.variable_violations(y).into_pyarray(py))
    }

    /// The name of every variable.
    fn variable_names(&self) -> Vec<String> {
        (0..self.inner.n())
            .map(|i| self.inner.variable_name(i))
            .collect()
    }

    /// `max_k ||zeta_k||_inf` at `y`.
    fn max_defect(&mut self, y: PyReadonlyArray1<'_, f64>) -> PyResult<f64> {
        let y = y.as_slice()?;
        check_len("y", y.len(), self.inner.n())?;
        Ok(self.inner.max_defect(y))
    }

    /// `||x_N - x_goal||_inf` at `y`.
    fn terminal_error(&self, y: PyReadonlyArray1<'_, f64>) -> PyResult<f64> {
        let y = y.as_slice()?;
        check_len("y", y.len(), self.inner.n())?;
        Ok(self.inner.terminal_error(y))
    }
}
