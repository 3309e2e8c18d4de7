//! `_core.Transcription`: a transcribed problem, evaluated from Python into caller-owned
//! numpy buffers (one Rust call per solver callback, no Python loop over nodes).

use crate::problem::PyProblem;
use numpy::{IntoPyArray, PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadwriteArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rusttraj_transcription::{Guess, Nlp, Terminal, Transcription};
use std::hash::{DefaultHasher, Hash, Hasher};
use std::sync::Arc;

fn value_error(e: impl ToString) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A transcribed NLP (Rust).
#[pyclass(name = "Transcription", module = "rusttraj._core")]
pub struct PyTranscription {
    pub(crate) inner: Transcription,
    /// Computed once; shared by the transcriptions re-made from this one.
    structure: Arc<Structure>,
}

impl PyTranscription {
    /// The Python object of `inner`, with its structure key.
    pub(crate) fn new(inner: Transcription) -> Self {
        let structure = Arc::new(Structure::of(&inner));
        Self { inner, structure }
    }
}

/// What the rows and variables of a transcription are indexed by: the model (name, state
/// names, inputs), the scheme and number of nodes, the sizes, the terminal kind and fixed
/// goal components, the number of obstacles and of path-constraint rows per node. Two transcriptions with
/// equal structures have the same row names in the same order, so a multiplier vector or
/// working set of one fits the other.
#[derive(Debug, PartialEq, Eq, Hash)]
struct Structure {
    model: String,
    states: Vec<String>,
    nu: usize,
    scheme: &'static str,
    nodes: usize,
    n: usize,
    m: usize,
    terminal_bounds: bool,
    fixed_goal: Vec<usize>,
    obstacles: usize,
    path_rows: usize,
}

impl Structure {
    fn of(tr: &Transcription) -> Self {
        let problem = tr.problem();
        let model = &problem.model;
        Self {
            model: model.name().to_string(),
            states: model.state_names().iter().map(|s| s.to_string()).collect(),
            nu: model.nu(),
            scheme: tr.scheme().name(),
            nodes: tr.nodes(),
            n: tr.n(),
            m: tr.m(),
            terminal_bounds: problem.terminal == Terminal::Bounds,
            fixed_goal: problem.fixed_goal(),
            obstacles: problem.obstacles.len(),
            path_rows: problem.terms.path_rows(),
        }
    }
}

/// The structure key of a transcription (`Transcription.structure()`): equal keys mean
/// the same constraint rows and variables in the same order. Hashable; computed once per
/// transcription and shared with those re-made by `with_problem`.
#[pyclass(name = "NlpStructure", module = "rusttraj._core", frozen)]
pub struct PyNlpStructure {
    inner: Arc<Structure>,
}

#[pymethods]
impl PyNlpStructure {
    fn __eq__(&self, other: &Bound<'_, PyAny>) -> bool {
        other.downcast::<Self>().is_ok_and(|o| {
            let o = &o.get().inner;
            Arc::ptr_eq(&self.inner, o) || *self.inner == **o
        })
    }

    fn __hash__(&self) -> u64 {
        let mut h = DefaultHasher::new();
        self.inner.hash(&mut h);
        h.finish()
    }

    fn __repr__(&self) -> String {
        let s = &self.inner;
        format!(
            "NlpStructure(model={:?}, scheme={:?}, nodes={}, n={}, m={}, obstacles={}, \
             path_rows={}, fixed_goal={:?})",
            s.model, s.scheme, s.nodes, s.n, s.m, s.obstacles, s.path_rows, s.fixed_goal
        )
    }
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
        Ok(inner.map(|inner| PyTranscription {
            inner,
            structure: Arc::clone(&self.structure),
        }))
    }

    /// The structure key: equal for transcriptions whose constraint rows and variables
    /// are laid out alike (see `NlpStructure`).
    fn structure(&self) -> PyNlpStructure {
        PyNlpStructure {
            inner: Arc::clone(&self.structure),
        }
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
