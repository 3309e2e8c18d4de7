//! `_core.SolveResult` and its two solver-specific subclasses `_core.SqpResult` and
//! `_core.IpoptResult`: what the Rust-driven solvers hand back to Python, read-only.

use numpy::{IntoPyArray, PyArray1};
use pyo3::prelude::*;
use rusttraj_ipopt::IpoptResult;
use rusttraj_sqp::SqpResult;

/// What every Rust-driven solve returns: status, final primal-dual point, objective and
/// iteration count. Vectors are returned as new numpy arrays on each access.
#[pyclass(name = "SolveResult", module = "rusttraj._core", frozen, subclass)]
pub struct PySolveResult {
    status: String,
    success: bool,
    iterations: usize,
    objective: f64,
    y: Vec<f64>,
    multipliers: Vec<f64>,
    z_lo: Vec<f64>,
    z_hi: Vec<f64>,
}

#[pymethods]
impl PySolveResult {
    /// The solver's status name: the SQP's (`"solved"`, `"iteration_limit"`, ...) or
    /// IPOPT's (`"solve_succeeded"`, ...), `"interrupted"` after Ctrl-C in both.
    #[getter]
    fn status(&self) -> &str {
        &self.status
    }

    /// Whether the solver converged to its tolerance.
    #[getter]
    fn success(&self) -> bool {
        self.success
    }

    /// Major iterations.
    #[getter]
    fn iterations(&self) -> usize {
        self.iterations
    }

    /// Objective at the final iterate.
    #[getter]
    fn objective(&self) -> f64 {
        self.objective
    }

    /// The final iterate.
    #[getter]
    fn y<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.y.clone().into_pyarray(py)
    }

    /// Constraint multipliers, one per row; the Lagrangian is `J + multipliers . g`.
    #[getter]
    fn multipliers<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.multipliers.clone().into_pyarray(py)
    }

    /// Multipliers (>= 0) of the lower variable bounds.
    #[getter]
    fn z_lo<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.z_lo.clone().into_pyarray(py)
    }

    /// Multipliers (>= 0) of the upper variable bounds.
    #[getter]
    fn z_hi<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.z_hi.clone().into_pyarray(py)
    }

    fn __repr__(&self) -> String {
        format!(
            "SolveResult(status={:?}, iterations={}, objective={})",
            self.status, self.iterations, self.objective
        )
    }
}

/// The Rust SQP's result: the common fields plus the final working set, QP counters,
/// final KKT residuals and the wall-time parts [s], which add up to the solve's time
/// inside Rust.
#[pyclass(name = "SqpResult", module = "rusttraj._core", frozen, extends = PySolveResult)]
pub struct PySqpResult {
    active_constraints: Vec<i8>,
    active_variables: Vec<i8>,
    qp_iterations: usize,
    qp_solves: usize,
    qp_warm_solves: usize,
    qp_factorizations: usize,
    qp_back_solves: usize,
    qp_schur_updates: usize,
    qp_inertia_corrections: usize,
    qp_ipm_iterations: usize,
    qp_ipm_fallbacks: usize,
    time_qp_active_set: f64,
    primal_infeasibility: f64,
    dual_infeasibility: f64,
    complementarity: f64,
    time_evaluation: f64,
    time_qp: f64,
    time_line_search: f64,
    time_other: f64,
}

impl PySqpResult {
    /// The Python object for `result`.
    pub fn new_py(py: Python<'_>, result: SqpResult) -> PyResult<Py<PySqpResult>> {
        let stats = result.stats;
        let base = PySolveResult {
            status: result.status.as_str().to_string(),
            success: result.status == rusttraj_sqp::Status::Solved,
            iterations: stats.iterations,
            objective: result.objective,
            y: result.y,
            multipliers: result.lambda,
            z_lo: result.z_lo,
            z_hi: result.z_hi,
        };
        let sub = PySqpResult {
            active_constraints: result.active.constraints,
            active_variables: result.active.variables,
            qp_iterations: stats.qp_iterations,
            qp_solves: stats.qp_solves,
            qp_warm_solves: stats.qp_warm_solves,
            qp_factorizations: stats.qp_factorizations,
            qp_back_solves: stats.qp_back_solves,
            qp_schur_updates: stats.qp_schur_updates,
            qp_inertia_corrections: stats.qp_inertia_corrections,
            qp_ipm_iterations: stats.qp_ipm_iterations,
            qp_ipm_fallbacks: stats.qp_ipm_fallbacks,
            time_qp_active_set: stats.qp_active_set_time.as_secs_f64(),
            primal_infeasibility: result.kkt.primal_infeasibility,
            dual_infeasibility: result.kkt.dual_infeasibility,
            complementarity: result.kkt.complementarity,
            time_evaluation: stats.time.evaluation.as_secs_f64(),
            time_qp: stats.time.qp.as_secs_f64(),
            time_line_search: stats.time.line_search.as_secs_f64(),
            time_other: stats.time.other.as_secs_f64(),
        };
        Py::new(py, PyClassInitializer::from(base).add_subclass(sub))
    }
}

#[pymethods]
impl PySqpResult {
    /// The final working set per constraint row: -1 at the lower bound, 1 at the upper
    /// bound or an equality, 0 neither.
    #[getter]
    fn active_constraints<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i8>> {
        self.active_constraints.clone().into_pyarray(py)
    }

    /// The final working set per variable, coded as `active_constraints`.
    #[getter]
    fn active_variables<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i8>> {
        self.active_variables.clone().into_pyarray(py)
    }

    /// Clarabel interior-point iterations, summed over all QP solves.
    #[getter]
    fn qp_iterations(&self) -> usize {
        self.qp_iterations
    }

    /// QP solves (retries, elastic QPs and second-order corrections included).
    #[getter]
    fn qp_solves(&self) -> usize {
        self.qp_solves
    }

    /// QP solves done on the predicted active set without Clarabel (of `qp_solves`).
    #[getter]
    fn qp_warm_solves(&self) -> usize {
        self.qp_warm_solves
    }

    /// Sparse LDL' factorisations of the active-set KKT system.
    #[getter]
    fn qp_factorizations(&self) -> usize {
        self.qp_factorizations
    }

    /// Back-solves with those factorisations (refinement steps and Schur-complement
    /// columns).
    #[getter]
    fn qp_back_solves(&self) -> usize {
        self.qp_back_solves
    }

    /// Working-set corrections solved through a Schur complement instead of a new
    /// factorisation.
    #[getter]
    fn qp_schur_updates(&self) -> usize {
        self.qp_schur_updates
    }

    /// Shifts of the QP Hessian made because a working-set KKT factorisation had the wrong
    /// inertia (`convexification = "kkt_inertia"`).
    #[getter]
    fn qp_inertia_corrections(&self) -> usize {
        self.qp_inertia_corrections
    }

    /// Iterations of the own interior-point QP method (`qp_cold_solver = "ipm"`), summed
    /// over all QP solves.
    #[getter]
    fn qp_ipm_iterations(&self) -> usize {
        self.qp_ipm_iterations
    }

    /// Cold QP solves the own interior-point method left to Clarabel.
    #[getter]
    fn qp_ipm_fallbacks(&self) -> usize {
        self.qp_ipm_fallbacks
    }

    /// Seconds of the QP time spent in the active-set solves (failed attempts included).
    #[getter]
    fn time_qp_active_set(&self) -> f64 {
        self.time_qp_active_set
    }

    /// Scaled primal infeasibility at the final point.
    #[getter]
    fn primal_infeasibility(&self) -> f64 {
        self.primal_infeasibility
    }

    /// Scaled dual infeasibility (stationarity) at the final point.
    #[getter]
    fn dual_infeasibility(&self) -> f64 {
        self.dual_infeasibility
    }

    /// Scaled complementarity at the final point.
    #[getter]
    fn complementarity(&self) -> f64 {
        self.complementarity
    }

    /// In the NLP (functions, derivatives, Hessian), line search included [s].
    #[getter]
    fn time_evaluation(&self) -> f64 {
        self.time_evaluation
    }

    /// In the QP solver [s].
    #[getter]
    fn time_qp(&self) -> f64 {
        self.time_qp
    }

    /// In the line search itself, without its evaluations and QP solves [s].
    #[getter]
    fn time_line_search(&self) -> f64 {
        self.time_line_search
    }

    /// Everything else (convexification, BFGS updates, residuals, bookkeeping) [s].
    #[getter]
    fn time_other(&self) -> f64 {
        self.time_other
    }
}

/// IPOPT's result through its C interface: the common fields plus IPOPT's return code and
/// where the wall time went [s].
#[pyclass(name = "IpoptResult", module = "rusttraj._core", frozen, extends = PySolveResult)]
pub struct PyIpoptResult {
    status_code: i32,
    time_evaluation: f64,
    time_hessian: f64,
    time_callback_overhead: f64,
    time_total: f64,
}

impl PyIpoptResult {
    /// The Python object for `result`.
    pub fn new_py(py: Python<'_>, result: IpoptResult) -> PyResult<Py<PyIpoptResult>> {
        let base = PySolveResult {
            status: rusttraj_ipopt::status_name(result.status, result.stopped_by_caller),
            success: result.status == 0,
            iterations: result.iterations,
            objective: result.objective,
            y: result.y,
            multipliers: result.lambda,
            z_lo: result.z_lo,
            z_hi: result.z_hi,
        };
        let t = result.timings;
        let sub = PyIpoptResult {
            status_code: result.status,
            time_evaluation: t.evaluation.as_secs_f64(),
            time_hessian: t.hessian.as_secs_f64(),
            time_callback_overhead: t.callback_overhead.as_secs_f64(),
            time_total: t.total.as_secs_f64(),
        };
        Py::new(py, PyClassInitializer::from(base).add_subclass(sub))
    }
}

#[pymethods]
impl PyIpoptResult {
    /// IPOPT's `ApplicationReturnStatus` code (0: solve succeeded).
    #[getter]
    fn status_code(&self) -> i32 {
        self.status_code
    }

    /// In the NLP: objective, gradient, constraints and Jacobian [s].
    #[getter]
    fn time_evaluation(&self) -> f64 {
        self.time_evaluation
    }

    /// In the NLP: the Lagrangian Hessian [s].
    #[getter]
    fn time_hessian(&self) -> f64 {
        self.time_hessian
    }

    /// In the callbacks outside the NLP (index conversion, the Ctrl-C check) [s].
    #[getter]
    fn time_callback_overhead(&self) -> f64 {
        self.time_callback_overhead
    }

    /// The whole `IpoptSolve` [s].
    #[getter]
    fn time_total(&self) -> f64 {
        self.time_total
    }
}
