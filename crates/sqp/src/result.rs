//! What a solve returns: status, primal-dual point, residuals and statistics.

use crate::kkt::KktResiduals;
use crate::warm::ActiveSet;
use std::fmt;
use std::time::Duration;

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// The scaled KKT conditions hold to [`SqpSettings::tol`](crate::SqpSettings::tol).
    Solved,
    /// [`SqpSettings::max_iter`](crate::SqpSettings::max_iter) major iterations were done.
    IterationLimit,
    /// The iterate is a stationary point of the constraint violation that is not feasible:
    /// the elastic QP with the largest penalty cannot reduce the linearised violation.
    Infeasible,
    /// Non-finite function values, or QPs/line searches that kept failing after all retries.
    NumericalFailure,
    /// The interrupt flag was set or the iteration callback asked to stop.
    Interrupted,
    /// [`SqpSettings::max_wall_time`](crate::SqpSettings::max_wall_time) seconds passed.
    TimeLimit,
}

impl Status {
    /// A lower-case name: `"solved"`, `"iteration_limit"`, `"infeasible"`,
    /// `"numerical_failure"`, `"interrupted"` or `"time_limit"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Solved => "solved",
            Status::IterationLimit => "iteration_limit",
            Status::Infeasible => "infeasible",
            Status::NumericalFailure => "numerical_failure",
            Status::Interrupted => "interrupted",
            Status::TimeLimit => "time_limit",
        }
    }
}

impl fmt::Display for Status {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Wall time split into disjoint parts that add up to [`TimeBreakdown::total`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TimeBreakdown {
    /// Every call into the NLP (functions, derivatives, Hessian), line search included.
    pub evaluation: Duration,
    /// Clarabel: QP setup, data updates and solves (second-order corrections included).
    pub qp: Duration,
    /// The line search itself, excluding the evaluations and QP solves it triggers.
    pub line_search: Duration,
    /// Everything else (convexification, BFGS updates, residuals, bookkeeping).
    pub other: Duration,
}

impl TimeBreakdown {
    /// The sum of the parts: the wall time of the solve.
    pub fn total(&self) -> Duration {
        self.evaluation + self.qp + self.line_search + self.other
    }
}

/// Counters and timings of a solve.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SolveStats {
    /// Major (accepted QP step) iterations.
    pub iterations: usize,
    /// Clarabel interior-point iterations, summed over all QP solves.
    pub qp_iterations: usize,
    /// Number of QP solves (retries, elastic QPs and second-order corrections included).
    pub qp_solves: usize,
    /// QP solves done on the predicted active set without Clarabel (of `qp_solves`).
    pub qp_warm_solves: usize,
    /// Sparse `LDL'` factorisations of the active-set KKT system.
    pub qp_factorizations: usize,
    /// Back-solves with those factorisations (iterative-refinement steps and
    /// Schur-complement columns).
    pub qp_back_solves: usize,
    /// Working-set corrections solved through a Schur complement of an earlier
    /// factorisation instead of a new one.
    pub qp_schur_updates: usize,
    /// Shifts `delta I` of the QP Hessian made because a working-set KKT factorisation had
    /// the wrong inertia (`convexification = "kkt_inertia"` only), each followed by a
    /// factorisation.
    pub qp_inertia_corrections: usize,
    /// Iterations of the own interior-point QP method
    /// ([`QpColdSolver::Ipm`](crate::QpColdSolver::Ipm)), summed over all QP solves.
    pub qp_ipm_iterations: usize,
    /// Cold QP solves the own interior-point method left to Clarabel (not converged within
    /// its limit, infeasible, or numerical trouble).
    pub qp_ipm_fallbacks: usize,
    /// Of the QP time, the time in the active-set solves (failed attempts included).
    pub qp_active_set_time: Duration,
    /// Wall-time breakdown.
    pub time: TimeBreakdown,
}

/// The outcome of [`SqpSolver::solve`](crate::SqpSolver::solve).
#[derive(Debug, Clone, PartialEq)]
pub struct SqpResult {
    /// How the solve ended.
    pub status: Status,
    /// The final iterate.
    pub y: Vec<f64>,
    /// Constraint multipliers, IPOPT convention: the Lagrangian is `J + lambda . g`, so
    /// `lambda_i >= 0` at an active upper bound and `<= 0` at an active lower bound.
    pub lambda: Vec<f64>,
    /// Multipliers (>= 0) of the lower variable bounds.
    pub z_lo: Vec<f64>,
    /// Multipliers (>= 0) of the upper variable bounds.
    pub z_hi: Vec<f64>,
    /// The working set at the end: the bounds the last accepted step's QP predicted active
    /// (a warm start's working set if no step was taken); see
    /// [`WarmStart`](crate::WarmStart).
    pub active: ActiveSet,
    /// Objective `J(y)` at the final iterate.
    pub objective: f64,
    /// KKT residuals at the final primal-dual point.
    pub kkt: KktResiduals,
    /// Counters and timings.
    pub stats: SolveStats,
}

/// Progress report passed to the iteration callback at the start of every major iteration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IterationInfo {
    /// Major iterations done so far.
    pub iteration: usize,
    /// Objective at the current iterate.
    pub objective: f64,
    /// KKT residuals at the current primal-dual point.
    pub kkt: KktResiduals,
    /// Current l1 merit penalty parameter.
    pub penalty: f64,
    /// Funnel width: the bound on the l1 constraint violation of the next iterate (see
    /// [`Globalization::Funnel`](crate::Globalization::Funnel); infinite for the merit, the
    /// filter and the trust region).
    pub funnel_width: f64,
    /// Regularisation `delta` added to the Hessian in the previous iteration.
    pub regularization: f64,
    /// Augmentation weight `rho` of the previous iteration (see
    /// [`Convexification::Augmented`](crate::Convexification::Augmented)).
    pub augmentation: f64,
    /// Step length accepted in the previous iteration (0 before the first).
    pub step_length: f64,
}
