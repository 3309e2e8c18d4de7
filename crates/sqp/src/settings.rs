//! Solver options: a plain struct with documented defaults, validation, and setting by name.

use crate::error::SqpError;
use std::fmt;

/// How the QP Hessian is obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HessianMode {
    /// The NLP's exact Lagrangian Hessian, convexified as chosen by
    /// [`SqpSettings::convexification`]. The default: it keeps the Hessian's sparsity
    /// (the robot NLPs have ~1300 variables with block-banded Hessians) and gives fast
    /// local convergence whenever the Hessian is convex near the solution.
    Exact,
    /// A dense damped-BFGS (Powell damping) approximation of the Lagrangian Hessian; never
    /// calls [`Nlp::hessian_values`](rusttraj_transcription::Nlp::hessian_values). The QP
    /// then has a dense `n x n` Hessian, so it is meant for small problems.
    Bfgs,
}

/// How the exact Hessian `H` is made positive (semi)definite for Clarabel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Convexification {
    /// `H + rho A_W'A_W` over a working set `W` of QP rows (equalities and the rows the
    /// previous QP found active), with the smallest `rho` of `0, rho_k, 10 rho_k, 100 rho_k`
    /// (relative to the magnitudes of `H` and `A_W'A_W`, `rho_k` adapted from
    /// [`SqpSettings::augmentation_init`]) passing the factorisation test of
    /// [`Convexification::Inertia`]; if none does, that test's `delta` search runs on
    /// `H + rho A_W'A_W` with the largest `rho` tried. The added term vanishes
    /// on the active constraints, so near a solution satisfying second-order sufficiency the
    /// QP step is the unmodified SQP step even though `H` is indefinite (superlinear
    /// convergence, unlike `H + delta I`). The default: transcription Lagrangians are
    /// indefinite but positive definite on the null space of the dynamics constraints. It
    /// adds the outer products of the constraint rows to the pattern of `P`.
    Augmented,
    /// `H + delta I` with the smallest `delta` of an IPOPT-style trial sequence for which
    /// an `LDL'` factorisation of `H + delta I` has only positive pivots. `delta` starts from
    /// a fraction of the previous iteration's value and grows when a QP fails or its step
    /// is not a descent direction. Keeps the pattern of `H`, but converges only linearly
    /// when `H` is indefinite at the solution.
    Inertia,
    /// A diagonal shift making every row of `H` diagonally dominant (Gershgorin), with the
    /// same adaptive `delta I` added on failures. No factorisation, but it can perturb `H`
    /// much more than needed.
    Gershgorin,
    /// `H + delta I` with `delta` decided by the inertia of the active-set QP's own
    /// `LDL'` factorisation of the working-set KKT matrix `[P A_W'; A_W 0]` (Gould: with
    /// inertia `(n, |W|, 0)` the Hessian is positive definite on the null space of `A_W`),
    /// grown by the IPOPT trial sequence of [`Convexification::Inertia`] and refactorised
    /// while the inertia is wrong; no separate factorisation of `P`. A QP the active-set
    /// solve cannot finish is convexified as by [`Convexification::Augmented`] before the
    /// interior-point fallback, which needs a convex `P`.
    KktInertia,
}

/// The solver of the QP subproblems that the active-set solve on the predicted active set
/// does not finish (cold solves: the first QP, elastic and restoration QPs, QPs whose
/// working-set corrections fail).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpColdSolver {
    /// The crate's own primal-dual interior-point method on the active-set KKT pattern
    /// (one QDLDL factorisation of the condensed KKT matrix per iteration, the elastic
    /// slacks eliminated), falling back to Clarabel when it does not converge or the QP is
    /// infeasible. The default.
    Ipm,
    /// Clarabel alone.
    Clarabel,
}

/// How a step of the QP direction is accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Globalization {
    /// The funnel method (see the `funnel` module): a trial point must stay inside a
    /// shrinking bound on the constraint violation and decrease either the objective (when
    /// the QP predicts an objective decrease dominating the violation) or the violation,
    /// with the l1 merit `sigma f + theta` as a fallback. The default: from poor starts the
    /// iterates first become feasible and then minimise the objective, without a penalty
    /// parameter that has to grow past the multipliers.
    Funnel,
    /// Backtracking on the l1 exact-penalty merit `f + nu theta`, `nu` raised to exceed the
    /// multipliers and the elastic QP's steering penalty.
    Merit,
    /// The line-search filter method (see the `filter` module): a trial point must not be
    /// dominated by an earlier iterate in the filter of `(theta, f)` pairs, and must either
    /// decrease the objective by the Armijo fraction (when the predicted decrease dominates
    /// the violation) or reduce the violation or the objective by a margin; iterates left by
    /// other steps enter the filter. It shares the funnel's restoration phase, which it
    /// enters when the step length falls below its smallest useful value.
    Filter,
    /// Fletcher's Sl1QP trust-region method (see the `trust_region` module): the l1-penalty
    /// QP model minimised within a box `|d|_inf <= radius` (the trust region as bounds of
    /// the QP, the elastic QP with its penalty steered where the linearised constraints
    /// are inconsistent with the box), the step accepted by the ratio of the actual to the
    /// predicted reduction of `f + nu theta`, the radius adapted to that ratio.
    TrustRegion,
}

impl Globalization {
    /// Whether an infeasible or degenerate QP, or a failed line search, starts the
    /// restoration phase (instead of the elastic QP of [`Globalization::Merit`] and
    /// [`Globalization::TrustRegion`], which use it only to check an infeasibility verdict).
    pub fn has_restoration(self) -> bool {
        matches!(self, Globalization::Funnel | Globalization::Filter)
    }
}

/// A value given to [`SqpSettings::set_option`].
#[derive(Debug, Clone, PartialEq)]
pub enum OptionValue {
    /// An integer.
    Int(i64),
    /// A floating-point number.
    Float(f64),
    /// A boolean.
    Bool(bool),
    /// A string.
    Str(String),
}

impl fmt::Display for OptionValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OptionValue::Int(v) => write!(f, "{v}"),
            OptionValue::Float(v) => write!(f, "{v}"),
            OptionValue::Bool(v) => write!(f, "{v}"),
            OptionValue::Str(v) => write!(f, "\"{v}\""),
        }
    }
}

impl From<i32> for OptionValue {
    fn from(v: i32) -> Self {
        OptionValue::Int(v.into())
    }
}

impl From<i64> for OptionValue {
    fn from(v: i64) -> Self {
        OptionValue::Int(v)
    }
}

impl From<f64> for OptionValue {
    fn from(v: f64) -> Self {
        OptionValue::Float(v)
    }
}

impl From<bool> for OptionValue {
    fn from(v: bool) -> Self {
        OptionValue::Bool(v)
    }
}

impl From<&str> for OptionValue {
    fn from(v: &str) -> Self {
        OptionValue::Str(v.to_string())
    }
}

impl From<String> for OptionValue {
    fn from(v: String) -> Self {
        OptionValue::Str(v)
    }
}

/// SQP options. Every field can also be set by its name through
/// [`SqpSettings::set_option`]; the defaults are given per field.
#[derive(Debug, Clone, PartialEq)]
pub struct SqpSettings {
    /// Maximum number of major (QP) iterations. Default 1000.
    pub max_iter: usize,
    /// Tolerance on the primal infeasibility, the scaled dual infeasibility and the scaled
    /// complementarity (IPOPT-style scaling, see [`crate::KktResiduals`]). Default 1e-6.
    pub tol: f64,
    /// Hessian of the QP subproblems (`"exact"` or `"bfgs"`). Default [`HessianMode::Exact`].
    pub hessian: HessianMode,
    /// Step acceptance (`"funnel"`, `"merit"`, `"filter"` or `"trust_region"`). Default
    /// [`Globalization::Funnel`].
    pub globalization: Globalization,
    /// Convexification of the exact Hessian (`"augmented"`, `"inertia"`, `"gershgorin"` or
    /// `"kkt_inertia"`). Default [`Convexification::Augmented`].
    pub convexification: Convexification,
    /// Smallest (and first) relative augmentation weight of
    /// [`Convexification::Augmented`], > 0: the weight of the rows of `A_W`, each
    /// normalised to unit length, relative to the largest entry of `|H|` (or 1). Default 1.
    pub augmentation_init: f64,
    /// Largest relative augmentation weight, >= `augmentation_init`. Default 1e4.
    pub augmentation_max: f64,
    /// First nonzero regularisation `delta`, and the floor of a failure-triggered increase.
    /// Default 1e-4.
    pub delta_init: f64,
    /// Smallest nonzero `delta`; smaller values are replaced by 0 (or by this in the trial
    /// sequence). Default 1e-20.
    pub delta_min: f64,
    /// Largest `delta`; needing more is a numerical failure. Default 1e40.
    pub delta_max: f64,
    /// Factor applied to the previous `delta` at the start of an iteration, in (0, 1).
    /// Default 1/3.
    pub delta_decrease: f64,
    /// Growth factor of `delta` in the trial sequence and after failures, > 1. Default 8.
    pub delta_increase: f64,
    /// Growth factor of `delta` in the trial sequence when the previous iteration needed no
    /// regularisation, > 1. Default 100.
    pub delta_increase_first: f64,
    /// Sufficient-decrease (Armijo) constant of the merit line search, in (0, 0.5).
    /// Default 1e-4.
    pub armijo: f64,
    /// Smallest step length tried by the line search, in (0, 1). Default 1e-12.
    pub min_step: f64,
    /// Try a second-order correction when the full step is rejected (counters the Maratos
    /// effect). Default true.
    pub second_order_correction: bool,
    /// Initial penalty parameter of the l1 merit function, > 0. Default 1.
    pub penalty_init: f64,
    /// Largest penalty parameter (also the elastic QP's penalty when measuring the
    /// achievable reduction of the constraint violation), >= `penalty_init`. Default 1e8.
    pub penalty_max: f64,
    /// Penalty above which an elastic step's multipliers are discarded (set to zero), > 0;
    /// used by [`Globalization::Merit`] and [`Globalization::TrustRegion`] only (the
    /// funnel's restoration phase has no elastic multipliers).
    /// Elastic duals are bounded by the penalty, not by the problem; once the penalty has
    /// grown far past the multipliers of a regular QP they only inflate the next Hessian
    /// (measured: regularisation ~1e10 and steps that crawl for hundreds of iterations on
    /// the quadrotor from zero and on two_obstacles_bounds from the linear guess).
    /// Default 100.
    pub elastic_multiplier_limit: f64,
    /// Duality-gap (absolute and relative) and feasibility tolerance given to Clarabel,
    /// > 0. Default 1e-9.
    pub qp_tol: f64,
    /// Clarabel iteration limit per QP. Default 200.
    pub qp_max_iter: usize,
    /// Solve each QP first on the active set predicted by the previous one (one sparse
    /// `LDL'` factorisation of the equality-constrained KKT system, checked against the
    /// QP's optimality conditions), falling back to Clarabel when the prediction and its
    /// corrections fail. Default true.
    pub qp_warm_start: bool,
    /// Solver of the cold QP solves (`"ipm"` or `"clarabel"`), see [`QpColdSolver`].
    /// Default [`QpColdSolver::Ipm`].
    pub qp_cold_solver: QpColdSolver,
    /// Corrections of the predicted active set (primal-dual active-set rule: add violated
    /// rows, drop negative multipliers) tried on a plain QP before falling back to
    /// Clarabel. Its corrections usually converge (fewer rows change at each), so a
    /// generous limit pays: 40 instead of 15 cuts the Clarabel iterations by 25-55 % at the
    /// slow zero-guess ballbot points. Default 40.
    pub qp_active_set_changes: usize,
    /// The same limit for the elastic and restoration QPs, whose corrections tend to
    /// wander (tens to a thousand rows changing per correction) where those of a plain QP
    /// shrink towards its active set. Default 15.
    pub qp_elastic_active_set_changes: usize,
    /// Rows by which a corrected working set may differ from the factorised one and still
    /// be solved through a Schur complement of that factorisation (one back-solve per
    /// changed row instead of a refactorisation; a refactorisation also happens when the
    /// new rows would cost more back-solves than a factorisation). 0 refactorises at every
    /// correction. Default 40.
    pub qp_schur_max_rows: usize,
    /// Number of times a major iteration may increase the regularisation and re-solve its
    /// QP (after a QP failure, a non-descent step or a failed line search). Default 10.
    pub max_retries: usize,
    /// The starting point is projected onto the variable bounds, then moved this far
    /// into their interior (IPOPT's `bound_push` = `bound_frac`, relative to
    /// `max(1, |bound|)` and to the bound interval), in [0, 0.5). A start on a bound can
    /// make the linearisation degenerate (the quadrotor at zero thrust cannot tilt its
    /// thrust), so every QP would be infeasible. Default 1e-2, as IPOPT.
    pub bound_push: f64,
    /// Wall-clock limit of a solve in seconds, checked at every major iteration (> 0,
    /// may be infinite). Default infinite.
    pub max_wall_time: f64,
    /// Print one line per major iteration to stdout. Default false.
    pub verbose: bool,
}

impl Default for SqpSettings {
    fn default() -> Self {
        Self {
            max_iter: 1000,
            tol: 1e-6,
            hessian: HessianMode::Exact,
            globalization: Globalization::Funnel,
            convexification: Convexification::Augmented,
            augmentation_init: 1.0,
            augmentation_max: 1e4,
            delta_init: 1e-4,
            delta_min: 1e-20,
            delta_max: 1e40,
            delta_decrease: 1.0 / 3.0,
            delta_increase: 8.0,
            delta_increase_first: 100.0,
            armijo: 1e-4,
            min_step: 1e-12,
            second_order_correction: true,
            penalty_init: 1.0,
            penalty_max: 1e8,
            elastic_multiplier_limit: 1e2,
            qp_tol: 1e-9,
            qp_max_iter: 200,
            qp_warm_start: true,
            qp_cold_solver: QpColdSolver::Ipm,
            qp_active_set_changes: 40,
            qp_elastic_active_set_changes: 15,
            qp_schur_max_rows: 40,
            max_retries: 10,
            bound_push: 1e-2,
            max_wall_time: f64::INFINITY,
            verbose: false,
        }
    }
}

/// What the value of an option may be.
mod allowed {
    pub const POSITIVE: &str = "a finite number > 0";
    pub const COUNT: &str = "an integer >= 0";
    pub const POSITIVE_COUNT: &str = "an integer >= 1";
    pub const BOOL: &str = "true or false";
    pub const HESSIAN: &str = "\"exact\" or \"bfgs\"";
    pub const QP_COLD_SOLVER: &str = "\"ipm\" or \"clarabel\"";
    pub const GLOBALIZATION: &str = "\"funnel\", \"merit\", \"filter\" or \"trust_region\"";
    pub const CONVEXIFICATION: &str =
        "\"augmented\", \"inertia\", \"gershgorin\" or \"kkt_inertia\"";
    pub const AUGMENTATION_MAX: &str = "a finite number >= augmentation_init";
    pub const UNIT_OPEN: &str = "a number in (0, 1)";
    pub const ARMIJO: &str = "a number in (0, 0.5)";
    pub const GROWTH: &str = "a finite number > 1";
    pub const DELTA_MIN: &str = "a finite number > 0 and <= delta_init";
    pub const DELTA_MAX: &str = "a number >= delta_init";
    pub const PENALTY_MAX: &str = "a finite number >= penalty_init";
    pub const BOUND_PUSH: &str = "a number in [0, 0.5)";
    pub const WALL_TIME: &str = "a number > 0 (seconds, may be infinite)";
}

impl SqpSettings {
    /// Every option name accepted by [`SqpSettings::set_option`].
    pub const OPTION_NAMES: &'static [&'static str] = &[
        "max_iter",
        "tol",
        "hessian",
        "globalization",
        "convexification",
        "augmentation_init",
        "augmentation_max",
        "delta_init",
        "delta_min",
        "delta_max",
        "delta_decrease",
        "delta_increase",
        "delta_increase_first",
        "armijo",
        "min_step",
        "second_order_correction",
        "penalty_init",
        "penalty_max",
        "elastic_multiplier_limit",
        "qp_tol",
        "qp_max_iter",
        "qp_warm_start",
        "qp_cold_solver",
        "qp_active_set_changes",
        "qp_elastic_active_set_changes",
        "qp_schur_max_rows",
        "max_retries",
        "bound_push",
        "max_wall_time",
        "verbose",
    ];

    /// Checks every field; the error names the first bad field and its allowed values.
    pub fn validate(&self) -> Result<(), SqpError> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        let checks: [(&'static str, bool, String, &'static str); 18] = [
            (
                "tol",
                positive(self.tol),
                self.tol.to_string(),
                allowed::POSITIVE,
            ),
            (
                "augmentation_init",
                positive(self.augmentation_init),
                self.augmentation_init.to_string(),
                allowed::POSITIVE,
            ),
            (
                "augmentation_max",
                self.augmentation_max.is_finite()
                    && self.augmentation_max >= self.augmentation_init,
                self.augmentation_max.to_string(),
                allowed::AUGMENTATION_MAX,
            ),
            (
                "delta_init",
                positive(self.delta_init),
                self.delta_init.to_string(),
                allowed::POSITIVE,
            ),
            (
                "delta_min",
                positive(self.delta_min) && self.delta_min <= self.delta_init,
                self.delta_min.to_string(),
                allowed::DELTA_MIN,
            ),
            (
                "delta_max",
                self.delta_max >= self.delta_init,
                self.delta_max.to_string(),
                allowed::DELTA_MAX,
            ),
            (
                "delta_decrease",
                self.delta_decrease > 0.0 && self.delta_decrease < 1.0,
                self.delta_decrease.to_string(),
                allowed::UNIT_OPEN,
            ),
            (
                "delta_increase",
                self.delta_increase.is_finite() && self.delta_increase > 1.0,
                self.delta_increase.to_string(),
                allowed::GROWTH,
            ),
            (
                "delta_increase_first",
                self.delta_increase_first.is_finite() && self.delta_increase_first > 1.0,
                self.delta_increase_first.to_string(),
                allowed::GROWTH,
            ),
            (
                "armijo",
                self.armijo > 0.0 && self.armijo < 0.5,
                self.armijo.to_string(),
                allowed::ARMIJO,
            ),
            (
                "min_step",
                self.min_step > 0.0 && self.min_step < 1.0,
                self.min_step.to_string(),
                allowed::UNIT_OPEN,
            ),
            (
                "penalty_init",
                positive(self.penalty_init),
                self.penalty_init.to_string(),
                allowed::POSITIVE,
            ),
            (
                "penalty_max",
                self.penalty_max.is_finite() && self.penalty_max >= self.penalty_init,
                self.penalty_max.to_string(),
                allowed::PENALTY_MAX,
            ),
            (
                "elastic_multiplier_limit",
                positive(self.elastic_multiplier_limit),
                self.elastic_multiplier_limit.to_string(),
                allowed::POSITIVE,
            ),
            (
                "qp_tol",
                positive(self.qp_tol),
                self.qp_tol.to_string(),
                allowed::POSITIVE,
            ),
            (
                "bound_push",
                (0.0..0.5).contains(&self.bound_push),
                self.bound_push.to_string(),
                allowed::BOUND_PUSH,
            ),
            (
                "max_wall_time",
                self.max_wall_time > 0.0,
                self.max_wall_time.to_string(),
                allowed::WALL_TIME,
            ),
            (
                "qp_max_iter",
                self.qp_max_iter >= 1 && u32::try_from(self.qp_max_iter).is_ok(),
                self.qp_max_iter.to_string(),
                allowed::POSITIVE_COUNT,
            ),
        ];
        match checks.into_iter().find(|(_, ok, _, _)| !ok) {
            Some((name, _, value, allowed)) => Err(SqpError::InvalidOption {
                name,
                value,
                allowed,
            }),
            None => Ok(()),
        }
    }

    /// Sets the option `name` (one of [`SqpSettings::OPTION_NAMES`]). Integers are accepted
    /// for real-valued options and integral floats for integer options. The settings are
    /// left unchanged on error.
    pub fn set_option(&mut self, name: &str, value: OptionValue) -> Result<(), SqpError> {
        let Some(&name) = Self::OPTION_NAMES.iter().find(|n| **n == name) else {
            return Err(SqpError::UnknownOption {
                name: name.to_string(),
                allowed: Self::OPTION_NAMES,
            });
        };
        let mut next = self.clone();
        match name {
            "max_iter" => next.max_iter = as_count(name, &value, allowed::COUNT)?,
            "tol" => next.tol = as_float(name, &value, allowed::POSITIVE)?,
            "hessian" => {
                next.hessian = match as_str(name, &value, allowed::HESSIAN)? {
                    "exact" => HessianMode::Exact,
                    "bfgs" => HessianMode::Bfgs,
                    _ => return Err(invalid(name, &value, allowed::HESSIAN)),
                }
            }
            "globalization" => {
                next.globalization = match as_str(name, &value, allowed::GLOBALIZATION)? {
                    "funnel" => Globalization::Funnel,
                    "merit" => Globalization::Merit,
                    "filter" => Globalization::Filter,
                    "trust_region" => Globalization::TrustRegion,
                    _ => return Err(invalid(name, &value, allowed::GLOBALIZATION)),
                }
            }
            "convexification" => {
                next.convexification = match as_str(name, &value, allowed::CONVEXIFICATION)? {
                    "augmented" => Convexification::Augmented,
                    "inertia" => Convexification::Inertia,
                    "gershgorin" => Convexification::Gershgorin,
                    "kkt_inertia" => Convexification::KktInertia,
                    _ => return Err(invalid(name, &value, allowed::CONVEXIFICATION)),
                }
            }
            "augmentation_init" => {
                next.augmentation_init = as_float(name, &value, allowed::POSITIVE)?
            }
            "augmentation_max" => {
                next.augmentation_max = as_float(name, &value, allowed::AUGMENTATION_MAX)?
            }
            "delta_init" => next.delta_init = as_float(name, &value, allowed::POSITIVE)?,
            "delta_min" => next.delta_min = as_float(name, &value, allowed::DELTA_MIN)?,
            "delta_max" => next.delta_max = as_float(name, &value, allowed::DELTA_MAX)?,
            "delta_decrease" => next.delta_decrease = as_float(name, &value, allowed::UNIT_OPEN)?,
            "delta_increase" => next.delta_increase = as_float(name, &value, allowed::GROWTH)?,
            "delta_increase_first" => {
                next.delta_increase_first = as_float(name, &value, allowed::GROWTH)?
            }
            "armijo" => next.armijo = as_float(name, &value, allowed::ARMIJO)?,
            "min_step" => next.min_step = as_float(name, &value, allowed::UNIT_OPEN)?,
            "second_order_correction" => {
                next.second_order_correction = as_bool(name, &value, allowed::BOOL)?
            }
            "penalty_init" => next.penalty_init = as_float(name, &value, allowed::POSITIVE)?,
            "penalty_max" => next.penalty_max = as_float(name, &value, allowed::PENALTY_MAX)?,
            "elastic_multiplier_limit" => {
                next.elastic_multiplier_limit = as_float(name, &value, allowed::POSITIVE)?
            }
            "qp_tol" => next.qp_tol = as_float(name, &value, allowed::POSITIVE)?,
            "qp_max_iter" => next.qp_max_iter = as_count(name, &value, allowed::POSITIVE_COUNT)?,
            "qp_warm_start" => next.qp_warm_start = as_bool(name, &value, allowed::BOOL)?,
            "qp_cold_solver" => {
                next.qp_cold_solver = match as_str(name, &value, allowed::QP_COLD_SOLVER)? {
                    "ipm" => QpColdSolver::Ipm,
                    "clarabel" => QpColdSolver::Clarabel,
                    _ => return Err(invalid(name, &value, allowed::QP_COLD_SOLVER)),
                }
            }
            "qp_active_set_changes" => {
                next.qp_active_set_changes = as_count(name, &value, allowed::COUNT)?
            }
            "qp_elastic_active_set_changes" => {
                next.qp_elastic_active_set_changes = as_count(name, &value, allowed::COUNT)?
            }
            "qp_schur_max_rows" => next.qp_schur_max_rows = as_count(name, &value, allowed::COUNT)?,
            "max_retries" => next.max_retries = as_count(name, &value, allowed::COUNT)?,
            "bound_push" => next.bound_push = as_float(name, &value, allowed::BOUND_PUSH)?,
            "max_wall_time" => next.max_wall_time = as_float(name, &value, allowed::WALL_TIME)?,
            "verbose" => next.verbose = as_bool(name, &value, allowed::BOOL)?,
            _ => unreachable!("every name in OPTION_NAMES has an arm"),
        }
        next.validate()?;
        *self = next;
        Ok(())
    }
}

fn invalid(name: &'static str, value: &OptionValue, allowed: &'static str) -> SqpError {
    SqpError::InvalidOption {
        name,
        value: value.to_string(),
        allowed,
    }
}

fn as_float(
    name: &'static str,
    value: &OptionValue,
    allowed: &'static str,
) -> Result<f64, SqpError> {
    match *value {
        OptionValue::Float(v) => Ok(v),
        OptionValue::Int(v) => Ok(v as f64),
        _ => Err(invalid(name, value, allowed)),
    }
}

fn as_count(
    name: &'static str,
    value: &OptionValue,
    allowed: &'static str,
) -> Result<usize, SqpError> {
    let converted = match *value {
        OptionValue::Int(v) => usize::try_from(v).ok(),
        OptionValue::Float(v) if v.fract() == 0.0 && v >= 0.0 && v < usize::MAX as f64 => {
            Some(v as usize)
        }
        _ => None,
    };
    converted.ok_or_else(|| invalid(name, value, allowed))
}

fn as_bool(
    name: &'static str,
    value: &OptionValue,
    allowed: &'static str,
) -> Result<bool, SqpError> {
    match *value {
        OptionValue::Bool(v) => Ok(v),
        _ => Err(invalid(name, value, allowed)),
    }
}

fn as_str<'a>(
    name: &'static str,
    value: &'a OptionValue,
    allowed: &'static str,
) -> Result<&'a str, SqpError> {
    match value {
        OptionValue::Str(v) => Ok(v.as_str()),
        _ => Err(invalid(name, value, allowed)),
    }
}
