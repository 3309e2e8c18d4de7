//! The SQP major-iteration loop.
//!
//! Each iteration: evaluate the Lagrangian Hessian at `(y, lambda)` and convexify it (or use
//! BFGS), update the QP values in place and solve it (warm-started, Clarabel as fallback),
//! then backtrack along the step until the globalisation accepts a trial point, trying a
//! second-order correction when the full step is rejected.
//! - Funnel (default): the funnel test decides (see `funnel.rs`). An infeasible QP, one with
//!   huge multipliers at an infeasible point, or a failed line search starts the
//!   restoration phase: l1 Gauss-Newton steps (proximal elastic QPs) with a
//!   Levenberg-Marquardt weight, until the violation has halved and the linearisation is
//!   nearly consistent (or two steps more have passed); a stationary point of the
//!   violation ends the solve as infeasible. A phase started by huge multipliers of a
//!   feasible QP keeps a small weight on the objective's gradient in its QPs.
//! - Filter: the filter test decides (see `filter.rs`), down to the filter's smallest
//!   useful step length; the funnel's restoration phase, entered in the same cases with
//!   the current iterate added to the filter, ends only at a point the filter accepts.
//! - Merit: the l1 penalty is updated and the merit function decides; an infeasible QP is
//!   replaced by the elastic QP (Byrd-Nocedal-Waltz steering of its penalty).
//! - Trust region: the same QPs and penalty as merit, with the step bounded by a radius
//!   instead of a line search (see `trust_region.rs`).
//!
//! A QP failure or an unusable step increases the regularisation and re-solves (the merit
//! globalisation with the elastic QP), up to [`SqpSettings::max_retries`] times.

use crate::coo::CooPattern;
use crate::error::SqpError;
use crate::eval::Evaluator;
use crate::filter::Filter;
use crate::funnel::{Funnel, Prediction, StepKind};
use crate::hessian::HessianModel;
use crate::kkt::{residuals, KktPoint, KktResiduals};
use crate::layout::Layout;
use crate::line_search::Backtracking;
use crate::merit::{linearized_violation, slope, violation, Penalty};
use crate::qp::{constraint_matrix, convex_as_given, Convexify, QpOutcome, QpSubproblem};
use crate::result::{IterationInfo, SolveStats, SqpResult, Status, TimeBreakdown};
use crate::settings::{Globalization, SqpSettings};
use crate::warm::{ActiveSet, WarmStart};
use crate::workspace::Workspace;
use rusttraj_transcription::Nlp;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use trust_region::TrustRegion;

mod trust_region;

/// The elastic QP's penalty grows until its step removes at least this fraction of the
/// reduction of the l1 constraint violation achievable with the largest penalty.
const ELASTIC_SUFFICIENT_REDUCTION: f64 = 0.1;
/// Growth factor of the elastic penalty.
const ELASTIC_GROWTH: f64 = 10.0;
/// With the largest penalty, an elastic step removing less than this fraction of the
/// violation means the iterate may be a stationary point of the violation: infeasible
/// unless the step (driven by the objective and curvature) still decreases the merit
/// function or the restoration phase finds a reduction (see `infeasible_verdict`).
const INFEASIBLE_REDUCTION: f64 = 1e-6;
/// Accepted steps at an infeasible stationary point of the violation (see
/// [`INFEASIBLE_REDUCTION`]) that may pass without the violation falling by the fraction
/// [`STALL_PROGRESS`] before the iterate is declared infeasible.
const STALL_ITERATIONS: usize = 5;
/// See [`STALL_ITERATIONS`].
const STALL_PROGRESS: f64 = 0.01;
/// A row is left violated by an elastic step if its linearised violation exceeds this
/// multiple of the QP tolerance (relative to the row value).
const RELAXED_TOL: f64 = 100.0;
/// The merit slope computed from a QP solution is exact only up to about
/// `QP_NOISE * qp_tol * (1 + |phi| + nu)` (duality gap and feasibility tolerances).
const QP_NOISE: f64 = 10.0;

/// The restoration phase ends once the violation has fallen below this fraction of its
/// value at the start of the phase (IPOPT: 0.9). Measured with
/// [`RESTORATION_MULTIPLIER_LIMIT`]: 0.5 solved one_obstacle from zero and
/// two_obstacles_bounds from the linear guess in the fewest iterations; 0.9 took up to 5x
/// more on two_obstacles_bounds, and without the multiplier limit only 0.1 solved
/// one_obstacle from zero at large N.
const RESTORATION_REDUCTION: f64 = 0.5;
/// Once the violation is down to [`RESTORATION_REDUCTION`] of its value at the start, the
/// phase ends only after a step whose QP predicted at least this fraction of the violation
/// away (the linearisation then nearly consistent, so the next regular QP is not infeasible
/// again), or after [`RESTORATION_INCONSISTENT_STEPS`] steps that did not. On the quadrotor
/// from zero the phases ended at 60-88 % predicted, each next QP was infeasible and started
/// another phase (three in all); waiting for 90 % without a limit left two_obstacles from zero
/// in the restoration at a violation of about 1 until the iteration limit.
const RESTORATION_CONSISTENT: f64 = 0.9;
/// See [`RESTORATION_CONSISTENT`]: steps taken at a halved violation with an inconsistent
/// linearisation before the phase ends anyway. 1 cost the quadrotor at trapezoidal N = 50
/// a Clarabel fallback and 1.8 times the CPU time; 2 solved every measured case.
const RESTORATION_INCONSISTENT_STEPS: usize = 2;
/// At an infeasible iterate, a regular QP whose multipliers exceed this in magnitude
/// starts (or continues) the restoration phase: its linearisation is nearly degenerate.
const RESTORATION_MULTIPLIER_LIMIT: f64 = 1e4;
/// Clarabel iterations after which a regular QP at an infeasible iterate is stopped to see
/// whether its multipliers already exceed [`RESTORATION_MULTIPLIER_LIMIT`] (then the
/// restoration phase starts, as it would after the full solve); otherwise it is solved to
/// the end. Regular QPs took 13 to 34 Clarabel iterations on two_obstacles_bounds from the
/// linear guess, the nearly degenerate ones up to 200, with multipliers of 1e10 from
/// iteration 40 on.
const DEGENERACY_SCREEN_ITERATIONS: usize = 40;
/// Weight `zeta` of the proximal term `zeta/2 |d|^2` of the restoration QP: it bounds the
/// step where the linearisation is degenerate (1 gave steps too short to restore
/// one_obstacle from zero). A phase started by huge multipliers of a feasible QP starts
/// from the smaller of this and the weight the previous phase ended with: it returns to
/// the same nearly degenerate linearisation, whose reach the previous phase has measured.
/// On two_obstacles_bounds from the linear guess (N = 100) that took 23 -> 14 iterations
/// (Hermite-Simpson) and 18 -> 14 (trapezoidal) at 0.57 and 0.75 of the CPU time; the
/// quadrotor from zero and one_obstacle from zero at N = 60-180 kept their iterations or
/// lost up to 5. Carrying the weight over into phases started by infeasible QPs as well
/// changed the quadrotor's path from zero (N = 50: 1.7 times the CPU time).
const RESTORATION_PROXIMAL: f64 = 1e-2;
/// Factor by which `zeta` changes between restoration steps (Levenberg-Marquardt style):
/// down after a full step whose actual reduction of the violation reaches
/// [`RESTORATION_AGREEMENT`] of the predicted one, up after a shortened step or a failed QP.
const RESTORATION_PROXIMAL_FACTOR: f64 = 10.0;
/// [`RESTORATION_PROXIMAL_FACTOR`] after accepted steps of a phase started by huge
/// multipliers of a feasible QP. With 10, such phases on two_obstacles from the zero guess
/// alternated a full step after each decrease of `zeta` with a step cut to 1/8 after it
/// (the violation falling by 1-3 % per step, 23 steps in one phase); with 3, Clarabel
/// solved 25 instead of 34 (trapezoidal) and 13 instead of 18 (Hermite-Simpson) of their
/// restoration QPs, at 0.76 and 0.70 times the CPU time (N = 100). With 3 (or 2) in every
/// phase, two_obstacles_bounds from the linear guess took 74-141 iterations instead of 14.
const RESTORATION_DEGENERATE_PROXIMAL_FACTOR: f64 = 3.0;
/// See [`RESTORATION_PROXIMAL_FACTOR`].
const RESTORATION_AGREEMENT: f64 = 0.5;
/// Bounds of `zeta`.
const RESTORATION_PROXIMAL_RANGE: (f64, f64) = (1e-8, 1e4);
/// Weight of the objective's gradient in the restoration QPs of a phase started by huge
/// multipliers of a feasible QP (relative to the l1 weight 1 of the violation). Measured on
/// two_obstacles_bounds from the linear guess (N = 100): without it the phase took about 80
/// Gauss-Newton steps along the feasible manifold of a nearly degenerate linearisation (91
/// SQP iterations on trapezoidal); with 1e-2 the phase moves toward low objective and the
/// solve takes 18 (trapezoidal) and 23 (Hermite-Simpson, was 28); 3e-2 took 16 and 16 but
/// 24 instead of 19 on two_obstacles Hermite-Simpson; 1e-1 took 45 and 42.
const RESTORATION_OBJECTIVE_WEIGHT: f64 = 1e-2;
/// Tolerance of the interior-point solves of the restoration QPs (relative residuals and
/// duality gap, as the QP tolerance; the larger of the two applies). The line search and
/// the stationarity test below use the reduction that the returned step predicts, exact
/// for the inexact step, so its last digits are not needed: the method's last iterations
/// are spent on the duality gap alone (relative gap 1e-4 to 1e-10 in 2 to 4 iterations of
/// 12 to 18). With 1e-6, 11 % fewer interior-point iterations on the cases from the zero
/// guess and the same SQP iterations and minima; 1e-4 saved 16 %.
const RESTORATION_QP_TOL: f64 = 1e-6;
/// A restoration step whose linearised violation reduction is below this fraction of the
/// violation means the iterate is a stationary point of the violation: infeasible if the
/// constraints are violated by more than the tolerance.
const RESTORATION_STATIONARY: f64 = 1e-4;
/// A restoration step predicting less than this fraction of the violation counts as a
/// stalled step (see [`STALL_ITERATIONS`]): near-stationary steps that do not reduce the
/// violation end the solve as infeasible before the model decrease itself vanishes.
const RESTORATION_NEAR_STATIONARY: f64 = 1e-3;

/// An iteration callback: receives the progress report, returns false to stop the solve.
pub type IterationCallback = Box<dyn FnMut(&IterationInfo) -> bool + Send>;

/// SQP solver for any [`Nlp`]; reusable across problems. It keeps what it built from the
/// last NLP's structure (patterns, symbolic factorisations, the QP solvers), so the next
/// solve of an NLP with the same structure starts without that setup.
pub struct SqpSolver {
    settings: SqpSettings,
    interrupt: Option<Arc<AtomicBool>>,
    callback: Option<IterationCallback>,
    workspace: Option<Workspace>,
}

impl SqpSolver {
    /// A solver with validated settings.
    pub fn new(settings: SqpSettings) -> Result<Self, SqpError> {
        settings.validate()?;
        Ok(Self {
            settings,
            interrupt: None,
            callback: None,
            workspace: None,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &SqpSettings {
        &self.settings
    }

    /// Sets [`SqpSettings::max_iter`] for the next solves, keeping what the solver built
    /// (a real-time iteration takes one major iteration per solve).
    pub fn set_max_iter(&mut self, max_iter: usize) {
        self.settings.max_iter = max_iter;
    }

    /// A flag checked at every major iteration; once set, the solve returns
    /// [`Status::Interrupted`] (the flag is not reset).
    pub fn set_interrupt(&mut self, flag: Arc<AtomicBool>) {
        self.interrupt = Some(flag);
    }

    /// A callback run at every major iteration; returning false interrupts the solve.
    pub fn set_callback(&mut self, callback: impl FnMut(&IterationInfo) -> bool + Send + 'static) {
        self.callback = Some(Box::new(callback));
    }

    /// Solves `nlp` from `y0` (projected onto the variable bounds). Errors only for an
    /// inconsistent problem; every outcome of the iteration is a [`Status`].
    pub fn solve<N: Nlp + ?Sized>(
        &mut self,
        nlp: &mut N,
        y0: &[f64],
    ) -> Result<SqpResult, SqpError> {
        self.solve_warm(nlp, y0, None)
    }

    /// Solves `nlp` from `y0` and, if given, the multipliers and working set of `warm`
    /// (see [`WarmStart`]). Errors for an inconsistent problem or a warm start of the
    /// wrong size.
    pub fn solve_warm<N: Nlp + ?Sized>(
        &mut self,
        nlp: &mut N,
        y0: &[f64],
        warm: Option<&WarmStart>,
    ) -> Result<SqpResult, SqpError> {
        let start = Instant::now();
        let mut run = Run::new(&self.settings, nlp, y0, warm, self.workspace.take())?;
        let deadline = Duration::try_from_secs_f64(self.settings.max_wall_time)
            .ok()
            .and_then(|limit| start.checked_add(limit));
        let status = run.iterate(deadline, self.interrupt.as_deref(), self.callback.as_mut());
        let (result, workspace) = run.finish(status, start);
        self.workspace = Some(workspace);
        Ok(result)
    }
}

/// What the QP stage of an iteration produced.
enum Direction {
    /// A step predicting a decrease of the objective or the violation (for the merit
    /// globalisation: a descent direction of the merit with slope bound `slope`);
    /// `allowance` is nonzero if the predicted decrease is below the QP's accuracy.
    /// `stalled`: the linearised violation cannot be reduced (elastic QP with the largest
    /// penalty), so if the step is rejected the iterate is an infeasible stationary point.
    Step {
        slope: f64,
        prediction: Prediction,
        elastic: bool,
        stalled: bool,
    },
    /// The QP failed or its step is unusable: regularise more and retry.
    Retry,
    /// The linearised constraints are infeasible (or, if `degenerate`, feasible with huge
    /// multipliers): the funnel globalisation enters its restoration phase.
    Restore { degenerate: bool },
    /// The iterate is an infeasible stationary point of the constraint violation.
    Infeasible,
}

/// The restoration phase of the funnel globalisation: minimising the l1 violation by
/// proximal elastic QPs until the violation has been reduced.
#[derive(Debug, Clone, Copy)]
struct Restoration {
    /// Violation at the start of the phase.
    theta_entry: f64,
    /// Current weight of the proximal term.
    zeta: f64,
    /// Weight of the objective's gradient in the restoration QPs.
    objective_weight: f64,
    /// Factor of the changes of `zeta` after accepted steps.
    zeta_factor: f64,
    /// Steps taken at a halved violation whose QPs predicted less than
    /// [`RESTORATION_CONSISTENT`] of the violation away.
    inconsistent_steps: usize,
    /// Whether the last restoration QP given an active-set attempt was not solved by it.
    warm_failed: bool,
}

/// All state of one solve, allocated up front.
struct Run<'a, N: Nlp + ?Sized> {
    settings: &'a SqpSettings,
    eval: Evaluator<'a, N>,
    layout: Layout,
    jac: CooPattern,
    hess_rows: Vec<usize>,
    hess_cols: Vec<usize>,
    hessian: HessianModel,
    qp: QpSubproblem,
    penalty: Penalty,
    funnel: Funnel,
    filter: Filter,
    trust: TrustRegion,
    /// When the solve must end ([`SqpSettings::max_wall_time`]).
    deadline: Option<Instant>,
    /// The restoration phase, while it lasts.
    restoration: Option<Restoration>,
    /// The proximal weight the last restoration phase ended with (see
    /// [`RESTORATION_PROXIMAL`]).
    restoration_zeta: f64,
    iterations: usize,
    /// Consecutive stalled steps and the violation when they began.
    stalled_iterations: usize,
    stall_theta: f64,
    step_length: f64,
    line_search_time: Duration,
    y: Vec<f64>,
    y_trial: Vec<f64>,
    f: f64,
    f_trial: f64,
    g: Vec<f64>,
    g_trial: Vec<f64>,
    theta: f64,
    theta_trial: f64,
    grad: Vec<f64>,
    jac_vals: Vec<f64>,
    lambda: Vec<f64>,
    z_lo: Vec<f64>,
    z_hi: Vec<f64>,
    lambda_qp: Vec<f64>,
    z_lo_qp: Vec<f64>,
    z_hi_qp: Vec<f64>,
    /// Duals (of the unmodified QP) and slacks of the QP rows of the current step.
    z_rows: Vec<f64>,
    s_rows: Vec<f64>,
    /// The working set: the QP rows predicted active (from the warm start, the first
    /// right-hand side, then each accepted step's QP).
    working: Vec<bool>,
    /// Whether the first QP starts on `working` (a warm start).
    warm: bool,
    d: Vec<f64>,
    d_soc: Vec<f64>,
    jd: Vec<f64>,
    c_soc: Vec<f64>,
    work: Vec<f64>,
    s: Vec<f64>,
}

/// Whether the step `d` is below the rounding level of `y`.
fn is_negligible(d: &[f64], y: &[f64]) -> bool {
    let y_max = y.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    d.iter()
        .all(|v| v.abs() <= 10.0 * f64::EPSILON * (1.0 + y_max))
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0_f64, |m, x| m.max(x.abs()))
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl<'a, N: Nlp + ?Sized> Run<'a, N> {
    fn new(
        settings: &'a SqpSettings,
        nlp: &'a mut N,
        y0: &[f64],
        warm: Option<&WarmStart>,
        cached: Option<Workspace>,
    ) -> Result<Self, SqpError> {
        let (n, m) = (nlp.n(), nlp.m());
        if let Some(warm) = warm {
            warm.validate(n, m)?;
        }
        let (y_lo, y_hi) = nlp.variable_bounds();
        let (g_lo, g_hi) = nlp.constraint_bounds();
        let layout = match settings.globalization {
            Globalization::TrustRegion => {
                Layout::with_step_rows(y_lo, y_hi, g_lo, g_hi, (n, m), trust_region::RADIUS_INIT)?
            }
            _ => Layout::new(y_lo, y_hi, g_lo, g_hi, n, m)?,
        };
        if y0.len() != n || !y0.iter().all(|v| v.is_finite()) {
            return Err(SqpError::InvalidProblem(format!(
                "the starting point must have {n} finite entries"
            )));
        }
        let (rows, cols) = nlp.jacobian_structure();
        if rows.len() != cols.len() {
            return Err(SqpError::InvalidProblem(format!(
                "Jacobian structure has {} rows and {} columns",
                rows.len(),
                cols.len()
            )));
        }
        if let Some(k) = (0..rows.len()).find(|&k| rows[k] >= m || cols[k] >= n) {
            return Err(SqpError::InvalidProblem(format!(
                "Jacobian entry {k} at ({}, {}) is outside {m} x {n}",
                rows[k], cols[k]
            )));
        }
        let (h_rows, h_cols) = nlp.hessian_structure();
        let (jac, hess_rows, hess_cols, hessian, mut qp) = match cached {
            Some(ws) if ws.fits(&layout, (rows, cols), (h_rows, h_cols)) => {
                (ws.jac, ws.hess_rows, ws.hess_cols, ws.hessian, ws.qp)
            }
            _ => {
                let jac = CooPattern {
                    rows: rows.to_vec(),
                    cols: cols.to_vec(),
                };
                let constraint_matrix = constraint_matrix(&layout, &jac.rows, &jac.cols);
                let hessian =
                    HessianModel::new(settings, h_rows, h_cols, &constraint_matrix.0, layout.n_eq)?;
                let (p_colptr, p_rowval) = hessian.pattern();
                let qp =
                    QpSubproblem::new(&layout, p_colptr, p_rowval, constraint_matrix, settings);
                (jac, h_rows.to_vec(), h_cols.to_vec(), hessian, qp)
            }
        };
        qp.start_solve();
        let n_rows = layout.n_rows;
        let mut y = y0.to_vec();
        layout.project(&mut y);
        let mut working = vec![false; n_rows];
        match warm {
            Some(warm) => warm.working_rows(&layout, &mut working),
            None => layout.push_inside(&mut y, settings.bound_push),
        }
        let nnz = jac.rows.len();
        Ok(Self {
            settings,
            eval: Evaluator::new(nlp),
            layout,
            jac,
            hess_rows,
            hess_cols,
            hessian,
            qp,
            penalty: Penalty::new(settings.penalty_init, settings.penalty_max),
            funnel: Funnel::new(0.0, settings.armijo),
            filter: Filter::new(0.0, settings.armijo),
            trust: TrustRegion::new(trust_region::RADIUS_INIT),
            deadline: None,
            restoration: None,
            restoration_zeta: RESTORATION_PROXIMAL,
            iterations: 0,
            stalled_iterations: 0,
            stall_theta: f64::INFINITY,
            step_length: 0.0,
            line_search_time: Duration::ZERO,
            y_trial: y.clone(),
            y,
            f: f64::NAN,
            f_trial: f64::NAN,
            g: vec![0.0; m],
            g_trial: vec![0.0; m],
            theta: 0.0,
            theta_trial: 0.0,
            grad: vec![0.0; n],
            jac_vals: vec![0.0; nnz],
            lambda: warm.map_or_else(|| vec![0.0; m], |w| w.lambda.clone()),
            z_lo: warm.map_or_else(
                || vec![0.0; n],
                |w| w.z_lo.iter().map(|v| v.max(0.0)).collect(),
            ),
            z_hi: warm.map_or_else(
                || vec![0.0; n],
                |w| w.z_hi.iter().map(|v| v.max(0.0)).collect(),
            ),
            lambda_qp: vec![0.0; m],
            z_lo_qp: vec![0.0; n],
            z_hi_qp: vec![0.0; n],
            z_rows: vec![0.0; n_rows],
            s_rows: vec![0.0; n_rows],
            working,
            warm: warm.is_some(),
            d: vec![0.0; n],
            d_soc: vec![0.0; n],
            jd: vec![0.0; m],
            c_soc: vec![0.0; m],
            work: vec![0.0; n],
            s: vec![0.0; n],
        })
    }

    /// The major-iteration loop; returns how it ended.
    fn iterate(
        &mut self,
        deadline: Option<Instant>,
        interrupt: Option<&AtomicBool>,
        mut callback: Option<&mut IterationCallback>,
    ) -> Status {
        self.deadline = deadline;
        match self.eval.values(&self.y, &mut self.g) {
            Some(f) => self.f = f,
            None => return Status::NumericalFailure,
        }
        self.theta = violation(&self.layout, &self.g);
        self.funnel = Funnel::new(self.theta, self.settings.armijo);
        self.filter = Filter::new(self.theta, self.settings.armijo);
        if !self
            .eval
            .derivatives(&self.y, &mut self.grad, &mut self.jac_vals)
        {
            return Status::NumericalFailure;
        }
        self.layout.fill_rhs(&self.g, &self.y, self.qp.b_mut());
        if self.warm {
            self.qp.predict(&self.working);
        } else {
            // The first working set: equality rows and rows violated or tight at `y0`.
            let n_eq = self.layout.n_eq;
            for (r, (w, &b)) in self
                .working
                .iter_mut()
                .zip(self.qp.constraints().1)
                .enumerate()
            {
                *w = r < n_eq || b <= 0.0;
            }
        }
        self.hessian.set_working_set(&self.working);
        loop {
            let kkt = self.kkt();
            if kkt.satisfied(self.settings.tol) {
                return Status::Solved;
            }
            if self.iterations >= self.settings.max_iter {
                return Status::IterationLimit;
            }
            if interrupt.is_some_and(|flag| flag.load(Ordering::Relaxed)) {
                return Status::Interrupted;
            }
            if deadline.is_some_and(|t| Instant::now() >= t) {
                return Status::TimeLimit;
            }
            let info = IterationInfo {
                iteration: self.iterations,
                objective: self.f,
                kkt,
                penalty: self.penalty.nu(),
                funnel_width: match self.settings.globalization {
                    Globalization::Funnel => self.funnel.width(),
                    Globalization::Merit | Globalization::Filter | Globalization::TrustRegion => {
                        f64::INFINITY
                    }
                },
                regularization: self.hessian.delta(),
                augmentation: self.hessian.rho(),
                step_length: self.step_length,
            };
            if let Some(callback) = callback.as_mut() {
                if !callback(&info) {
                    return Status::Interrupted;
                }
            }
            if self.settings.verbose {
                print_iteration(&info);
            }
            if let Err(status) = self.major_iteration() {
                return status;
            }
            self.iterations += 1;
        }
    }

    fn kkt(&mut self) -> KktResiduals {
        let point = KktPoint {
            y: &self.y,
            g: &self.g,
            grad: &self.grad,
            jac: &self.jac_vals,
            lambda: &self.lambda,
            z_lo: &self.z_lo,
            z_hi: &self.z_hi,
        };
        residuals(&self.layout, &self.jac, &point, &mut self.work)
    }

    /// One accepted step, or the status ending the solve.
    fn major_iteration(&mut self) -> Result<(), Status> {
        if self.restoration.is_some() {
            return self.restoration_iteration();
        }
        if let Some(values) = self.hessian.exact_values_mut() {
            if !self.eval.hessian(&self.y, 1.0, &self.lambda, values) {
                return Err(Status::NumericalFailure);
            }
        }
        self.qp.set_jacobian(&self.jac_vals);
        let (a, p) = self.qp.hessian_parts();
        if !self.hessian.fill(a, p) {
            return Err(Status::NumericalFailure);
        }
        if self.settings.globalization == Globalization::TrustRegion {
            return self.trust_region_iteration();
        }
        let mut force_elastic = false;
        for attempt in 0..=self.settings.max_retries {
            if attempt > 0 && !self.increase_hessian() {
                break;
            }
            match self.direction(force_elastic) {
                Direction::Retry => {
                    force_elastic = self.settings.globalization == Globalization::Merit
                }
                Direction::Restore { degenerate } => {
                    let weight = if degenerate {
                        RESTORATION_OBJECTIVE_WEIGHT
                    } else {
                        0.0
                    };
                    return self.enter_restoration(weight);
                }
                Direction::Infeasible => return self.infeasible_verdict(),
                Direction::Step {
                    slope,
                    prediction,
                    elastic,
                    stalled,
                } => {
                    let accepted = match self.settings.globalization {
                        Globalization::Funnel => self.funnel_line_search(&prediction, elastic)?,
                        Globalization::Filter => self.filter_line_search(&prediction, elastic)?,
                        // Merit (the trust region has its own iteration, above).
                        _ => self.merit_line_search(slope, prediction.allowance, elastic)?,
                    };
                    if accepted {
                        return self.track_stall(stalled);
                    }
                    if stalled {
                        return self.infeasible_verdict();
                    }
                    if self.settings.globalization.has_restoration() {
                        return self.enter_restoration(0.0);
                    }
                    force_elastic = true;
                }
            }
        }
        Err(Status::NumericalFailure)
    }

    /// Starts the restoration phase at the current iterate, with `objective_weight` on the
    /// objective's gradient in its QPs, and takes its first step.
    fn enter_restoration(&mut self, objective_weight: f64) -> Result<(), Status> {
        match self.settings.globalization {
            Globalization::Filter => self.filter.augment(self.f, self.theta),
            Globalization::TrustRegion => self.reset_trust_region(),
            Globalization::Funnel | Globalization::Merit => {}
        }
        let zeta = if objective_weight > 0.0 {
            self.restoration_zeta.min(RESTORATION_PROXIMAL)
        } else {
            RESTORATION_PROXIMAL
        };
        let zeta_factor = if objective_weight > 0.0 {
            RESTORATION_DEGENERATE_PROXIMAL_FACTOR
        } else {
            RESTORATION_PROXIMAL_FACTOR
        };
        self.restoration = Some(Restoration {
            theta_entry: self.theta,
            zeta,
            objective_weight,
            zeta_factor,
            inconsistent_steps: 0,
            warm_failed: false,
        });
        self.stalled_iterations = 0;
        self.stall_theta = self.theta;
        self.restoration_iteration()
    }

    /// One step of the restoration phase: the elastic QP of `min theta` with the proximal
    /// term `zeta/2 |d|^2` as its only curvature (an l1 Gauss-Newton step: no multiplier
    /// estimates, whose size near degenerate linearisations is what derails the regular
    /// QPs), plus the phase's weight `w` on the objective's gradient, and a backtracking
    /// search for an Armijo decrease of `theta`. A step with `w > 0` that predicts almost no
    /// reduction of the violation is replaced by the step with `w = 0` (the objective must
    /// not stop the restoration; the stationarity test below sees only pure feasibility
    /// steps). Ends the phase once `theta` has fallen to [`RESTORATION_REDUCTION`] of its
    /// value at the start and the step's linearisation was consistent (see
    /// [`RESTORATION_CONSISTENT`]); reports an infeasible problem at a stationary point of
    /// the violation.
    fn restoration_iteration(&mut self) -> Result<(), Status> {
        self.qp.set_jacobian(&self.jac_vals);
        let Some(mut phase) = self.restoration else {
            return Err(Status::NumericalFailure);
        };
        let (zeta_min, zeta_max) = RESTORATION_PROXIMAL_RANGE;
        for attempt in 0..=self.settings.max_retries {
            if attempt > 0 {
                phase.zeta = (RESTORATION_PROXIMAL_FACTOR * phase.zeta).min(zeta_max);
            }
            self.restoration = Some(phase);
            let p = self.qp.p_values_mut();
            p.fill(0.0);
            self.hessian.add_diagonal(p, phase.zeta);
            self.layout.fill_rhs(&self.g, &self.y, self.qp.b_mut());
            // In a phase started by an infeasible QP, once a restoration QP's active-set
            // attempt has failed, the phase's later QPs go straight to the interior-point
            // method: their linearisations change too much from step to step for the last
            // solution's active set (on the quadrotor from zero at Hermite-Simpson N = 75, 9
            // of 11 attempts failed, after up to 13 ms of factorisations each). Phases
            // started by huge multipliers keep the attempts: on two_obstacles from zero they
            // succeed now and then after failures, and skipping them there too cost up to
            // 1.5 times the CPU time.
            let warm_first = !(phase.warm_failed && phase.objective_weight == 0.0);
            let warm_solves = self.qp.counts().warm_solves;
            let step = self.restoration_step(phase.objective_weight, warm_first);
            if warm_first {
                phase.warm_failed = self.qp.counts().warm_solves == warm_solves;
            }
            let Some(pred_h) = step else {
                continue;
            };
            if pred_h <= RESTORATION_STATIONARY * self.theta {
                if self.layout.max_violation(&self.g) > self.settings.tol {
                    return Err(Status::Infeasible);
                }
                self.leave_restoration();
                return Ok(());
            }
            self.z_rows.copy_from_slice(self.qp.duals());
            self.s_rows.copy_from_slice(self.qp.slacks());
            let start = Instant::now();
            let nested = self.eval.elapsed + self.qp.elapsed;
            let allowance = QP_NOISE * self.settings.qp_tol * (1.0 + self.theta);
            let mut alpha = 1.0;
            let accepted = loop {
                self.trial(alpha, false);
                if self.theta_trial.is_finite()
                    && self.theta_trial
                        <= self.theta - self.settings.armijo * alpha * pred_h + allowance
                {
                    break true;
                }
                alpha *= 0.5;
                if alpha < self.settings.min_step {
                    break false;
                }
            };
            let inner = (self.eval.elapsed + self.qp.elapsed).saturating_sub(nested);
            self.line_search_time += start.elapsed().saturating_sub(inner);
            if accepted {
                let near_stationary = pred_h <= RESTORATION_NEAR_STATIONARY * self.theta;
                let agrees =
                    alpha == 1.0 && self.theta - self.theta_trial >= RESTORATION_AGREEMENT * pred_h;
                phase.zeta = if agrees {
                    (phase.zeta / phase.zeta_factor).max(zeta_min)
                } else if alpha < 1.0 {
                    (phase.zeta * phase.zeta_factor).min(zeta_max)
                } else {
                    phase.zeta
                };
                let consistent = pred_h >= RESTORATION_CONSISTENT * self.theta
                    || phase.inconsistent_steps >= RESTORATION_INCONSISTENT_STEPS;
                let halved = self.theta_trial <= RESTORATION_REDUCTION * phase.theta_entry;
                if halved && !consistent {
                    phase.inconsistent_steps += 1;
                }
                self.restoration = Some(phase);
                self.accept(alpha, false)?;
                if halved && consistent && self.restoration_may_end() {
                    self.leave_restoration();
                    return Ok(());
                }
                return self.track_stall(near_stationary);
            }
        }
        Err(Status::NumericalFailure)
    }

    /// Whether the globalisation takes the restored iterate: for the filter, it must be
    /// acceptable to the filter (which holds the iterate the phase started from).
    fn restoration_may_end(&self) -> bool {
        self.settings.globalization != Globalization::Filter
            || self.filter.admits(self.f, self.theta)
    }

    /// Solves the restoration QP (its Hessian and constraint values already loaded) with
    /// weight `weight` on the objective's gradient, falling back to weight 0 if that step
    /// predicts a reduction of the violation below [`RESTORATION_NEAR_STATIONARY`]. Leaves
    /// the step in `d` and `J d` in `jd`; the predicted reduction of the violation, `None` if
    /// a QP failed.
    fn restoration_step(&mut self, mut weight: f64, warm_first: bool) -> Option<f64> {
        loop {
            let q = self.qp.linear_parts().2;
            for (q, &g) in q.iter_mut().zip(&self.grad) {
                *q = weight * g;
            }
            // The proximal Hessian is positive definite.
            let outcome =
                self.qp
                    .solve_elastic_to(1.0, RESTORATION_QP_TOL, warm_first, &mut convex_as_given);
            if outcome != QpOutcome::Solved {
                return None;
            }
            self.d.copy_from_slice(self.qp.step());
            self.jac.mul(&self.jac_vals, &self.d, &mut self.jd);
            let pred_h = self.theta - linearized_violation(&self.layout, &self.g, &self.jd);
            if weight == 0.0 || pred_h > RESTORATION_NEAR_STATIONARY * self.theta {
                return Some(pred_h);
            }
            weight = 0.0;
        }
    }

    /// Ends the restoration phase: the funnel shrinks as after a violation step, and the
    /// multipliers restart from zero (those from before the phase belong to QPs that were
    /// infeasible or nearly so).
    fn leave_restoration(&mut self) {
        if let Some(phase) = self.restoration.take() {
            self.restoration_zeta = phase.zeta;
        }
        self.stalled_iterations = 0;
        self.stall_theta = self.theta;
        self.funnel.accept(StepKind::Violation, self.theta);
        self.lambda.fill(0.0);
        self.z_lo.fill(0.0);
        self.z_hi.fill(0.0);
    }

    /// Counts consecutive accepted steps taken while the linearised violation could not be
    /// reduced (or restoration steps); once [`STALL_ITERATIONS`] of them pass without the
    /// violation falling by [`STALL_PROGRESS`], the iterate is declared infeasible.
    fn track_stall(&mut self, stalled: bool) -> Result<(), Status> {
        if !stalled || self.theta <= (1.0 - STALL_PROGRESS) * self.stall_theta {
            self.stalled_iterations = 0;
            self.stall_theta = self.theta;
            return Ok(());
        }
        self.stalled_iterations += 1;
        if self.stalled_iterations >= STALL_ITERATIONS {
            return self.infeasible_verdict();
        }
        Ok(())
    }

    /// Ends the solve as infeasible at a stationary point of the violation, except that the
    /// verdict of the merit and trust-region globalisations (from elastic QPs carrying the
    /// regularised Lagrangian Hessian, whose regularisation after huge multipliers can
    /// shrink every step to nothing, and for the trust region a small radius) is first
    /// checked by the restoration phase, whose proximal-only QPs see the violation alone:
    /// it reports infeasibility at its own stationary point, or restores.
    fn infeasible_verdict(&mut self) -> Result<(), Status> {
        if !self.settings.globalization.has_restoration() && self.restoration.is_none() {
            return self.enter_restoration(0.0);
        }
        Err(Status::Infeasible)
    }

    /// Solves the QP (elastic if it is infeasible or `force_elastic`, and for the trust
    /// region if its multipliers exceed the penalty), extracts the step and multipliers and
    /// updates the penalty.
    fn direction(&mut self, force_elastic: bool) -> Direction {
        self.load_linearization(false);
        // At an infeasible iterate a QP with huge multipliers starts the restoration phase,
        // and Clarabel's iterate after a few dozen iterations shows them already.
        let screen = self.settings.globalization.has_restoration()
            && self.layout.max_violation(&self.g) > self.settings.tol;
        let cap = screen.then_some(DEGENERACY_SCREEN_ITERATIONS);
        let outcome = match self.solve_qp(|qp, convexify| qp.solve_within(cap, convexify)) {
            QpOutcome::Unfinished => {
                self.load_qp_multipliers();
                if max_abs(&self.lambda_qp) > RESTORATION_MULTIPLIER_LIMIT {
                    return Direction::Restore { degenerate: true };
                }
                self.qp.solve_cold()
            }
            outcome => outcome,
        };
        let elastic = force_elastic
            || match outcome {
                QpOutcome::Solved => {
                    self.settings.globalization == Globalization::TrustRegion
                        && self.multipliers_exceed_penalty()
                }
                QpOutcome::Infeasible if self.settings.globalization.has_restoration() => {
                    return Direction::Restore { degenerate: false }
                }
                QpOutcome::Infeasible => true,
                QpOutcome::Failed | QpOutcome::Unfinished => return Direction::Retry,
            };
        let mut stalled = false;
        if elastic {
            match self.steer_elastic() {
                Some(flag) => stalled = flag,
                None => return Direction::Retry,
            }
        }
        self.d.copy_from_slice(self.qp.step());
        if stalled && is_negligible(&self.d, &self.y) {
            return Direction::Infeasible;
        }
        self.load_qp_multipliers();
        let grad_d = dot(&self.grad, &self.d);
        self.jac.mul(&self.jac_vals, &self.d, &mut self.jd);
        let theta_lin = linearized_violation(&self.layout, &self.g, &self.jd);
        if elastic {
            self.drop_relaxed_multipliers();
            if self.penalty.nu() > self.settings.elastic_multiplier_limit {
                // With a large penalty the elastic duals sit anywhere up to nu at the kinks
                // of the l1 terms: no curvature information, but Hessian terms that would
                // need a regularisation of the order of nu. The next Hessian is then the
                // objective's until a regular QP provides multipliers again.
                self.lambda_qp.fill(0.0);
                self.z_lo_qp.fill(0.0);
                self.z_hi_qp.fill(0.0);
            }
        }
        // Curvature of the unaugmented QP Hessian (N&W's sigma = 0 if not positive).
        let dpd = (self.qp.curvature(&self.d)
            - self
                .hessian
                .augmentation_curvature(self.qp.constraints().0, &self.d))
        .max(0.0);
        if !elastic {
            let lambda_max = max_abs(&self.lambda_qp);
            if self.settings.globalization.has_restoration()
                && lambda_max > RESTORATION_MULTIPLIER_LIMIT
                && self.layout.max_violation(&self.g) > self.settings.tol
            {
                // A barely feasible linearisation: its multipliers would derail the next
                // Hessians (regularisation 1e16 and a stalled funnel were measured).
                return Direction::Restore { degenerate: true };
            }
            // The trust region's penalty is steered by its elastic QPs only.
            if self.settings.globalization != Globalization::TrustRegion {
                self.penalty
                    .update(grad_d, dpd, self.theta - theta_lin, lambda_max);
            }
        }
        let nu = self.penalty.nu();
        let slope = slope(grad_d, nu, self.theta, theta_lin);
        let mut prediction = Prediction {
            f: self.f,
            theta: self.theta,
            pred_f: -(grad_d + 0.5 * dpd),
            grad_d,
            pred_h: (self.theta - theta_lin).max(0.0),
            allowance: 0.0,
        };
        match self.settings.globalization {
            Globalization::Merit => {
                let noise =
                    QP_NOISE * self.settings.qp_tol * (1.0 + (self.f + nu * self.theta).abs() + nu);
                if !slope.is_finite() || slope > noise {
                    return Direction::Retry;
                }
                prediction.allowance = if slope > -noise { noise } else { 0.0 };
            }
            Globalization::Funnel => {
                let noise = QP_NOISE * self.settings.qp_tol * (1.0 + self.f.abs() + self.theta);
                if !(prediction.pred_f.is_finite() && prediction.pred_h.is_finite()) {
                    return Direction::Retry;
                }
                self.funnel.update_sigma(&prediction);
                prediction.allowance = noise;
                if !self.funnel.is_useful(&prediction) {
                    return Direction::Retry;
                }
            }
            Globalization::TrustRegion => {
                // The model's decrease: a step predicting an increase (beyond the QP's
                // accuracy) comes from the augmented QP, whose linear term is not the
                // objective's gradient; re-solve without the augmentation.
                let phi = self.f + nu * self.theta;
                let noise = QP_NOISE * self.settings.qp_tol * (1.0 + phi.abs());
                let predicted = prediction.pred_f + nu * prediction.pred_h;
                if !(predicted.is_finite() && predicted > -noise) {
                    return Direction::Retry;
                }
            }
            Globalization::Filter => {
                let noise = QP_NOISE * self.settings.qp_tol * (1.0 + self.f.abs() + self.theta);
                prediction.allowance = noise;
                // A step predicting neither an objective nor a violation decrease (beyond
                // the QP's accuracy) is not worth a line search: regularise and retry.
                let useful = prediction.pred_f > -noise || prediction.pred_h > noise;
                if !(prediction.pred_f.is_finite() && prediction.pred_h.is_finite() && useful) {
                    return Direction::Retry;
                }
            }
        }
        Direction::Step {
            slope: slope.min(0.0),
            prediction,
            elastic,
            stalled,
        }
    }

    /// The multipliers of the QP's solution (its duals, slacks and the multipliers in the
    /// NLP's terms, with the augmentation's correction; the trust region's step bounds
    /// carry none) for the step in `d`.
    fn load_qp_multipliers(&mut self) {
        self.z_rows.copy_from_slice(self.qp.duals());
        self.s_rows.copy_from_slice(self.qp.slacks());
        let (a, b) = self.qp.constraints();
        self.hessian
            .correct_duals(a, self.qp.step(), b, &mut self.z_rows);
        self.layout.clear_step_duals(&self.y, &mut self.z_rows);
        self.layout.multipliers(
            &self.z_rows,
            &mut self.lambda_qp,
            &mut self.z_lo_qp,
            &mut self.z_hi_qp,
        );
    }

    /// Elastic mode (Byrd, Nocedal & Waltz's steering rule): the reduction of the
    /// linearised violation achievable at all is measured with the largest penalty; the
    /// penalty is then raised by factors of 10 from its current value until the elastic
    /// step achieves a fixed fraction of it (one elastic QP suffices when the step at the
    /// current penalty already removes that fraction of the violation itself). Leaves the
    /// chosen step in the QP. Returns
    /// whether no reduction is achievable (stalled), `None` if a QP failed.
    fn steer_elastic(&mut self) -> Option<bool> {
        let nu_max = self.penalty.max();
        let mut nu = self
            .penalty
            .nu()
            .max(self.settings.penalty_init)
            .min(nu_max);
        // The achievable reduction is at most theta, and the linearised violation of the
        // elastic step does not increase with nu: a step at the current penalty removing
        // the required fraction of theta passes the test without measuring the best.
        if self.elastic_reduction(nu)? >= ELASTIC_SUFFICIENT_REDUCTION * self.theta {
            self.penalty.raise_to(nu);
            return Some(false);
        }
        let best = self.elastic_reduction(nu_max)?;
        let stalled = best <= INFEASIBLE_REDUCTION * self.theta
            && self.layout.max_violation(&self.g) > self.settings.tol;
        if nu < nu_max {
            loop {
                let reduction = self.elastic_reduction(nu)?;
                if stalled || reduction >= ELASTIC_SUFFICIENT_REDUCTION * best || nu >= nu_max {
                    break;
                }
                nu = (ELASTIC_GROWTH * nu).min(nu_max);
            }
        }
        self.penalty.raise_to(nu);
        Some(stalled)
    }

    /// Solves the elastic QP with penalty `nu`; the reduction of the linearised violation
    /// of its step, `None` if the QP failed.
    fn elastic_reduction(&mut self, nu: f64) -> Option<f64> {
        let hessian = &mut self.hessian;
        let convexify =
            &mut |a: &[f64], b: &[f64], p: &mut [f64], q: &mut [f64]| hessian.convexify(a, b, p, q);
        if self.qp.solve_elastic(nu, convexify) != QpOutcome::Solved {
            return None;
        }
        self.jac.mul(&self.jac_vals, self.qp.step(), &mut self.jd);
        Some(self.theta - linearized_violation(&self.layout, &self.g, &self.jd))
    }

    /// Zeroes the multipliers of the rows the elastic step leaves violated: they sit at the
    /// penalty bound `nu` and carry no curvature information, but with a large `nu` their
    /// Hessian terms (negative curvature for concave violations such as keep-out zones)
    /// would force a huge regularisation and, in turn, an ever larger penalty.
    fn drop_relaxed_multipliers(&mut self) {
        let tol = RELAXED_TOL * self.settings.qp_tol;
        for (i, l) in self.lambda_qp.iter_mut().enumerate() {
            let v = self.g[i] + self.jd[i];
            if self.layout.g_violation(i, v) > tol * (1.0 + v.abs()) {
                *l = 0.0;
            }
        }
    }

    /// Writes `b` from the constraint values (`g`, or `c_soc` for a second-order
    /// correction) and `q` from the gradient, with the augmentation term.
    fn load_linearization(&mut self, soc: bool) {
        let c = if soc { &self.c_soc } else { &self.g };
        self.layout.fill_rhs(c, &self.y, self.qp.b_mut());
        let (a, b, q) = self.qp.linear_parts();
        q.copy_from_slice(&self.grad);
        self.hessian.augment_q(a, b, q);
    }

    /// Backtracking along `d` until the funnel accepts a trial point (see
    /// [`Funnel::test`]); accepts the step on success.
    fn funnel_line_search(&mut self, p: &Prediction, elastic: bool) -> Result<bool, Status> {
        let accepted = self.halving_search(elastic, self.settings.min_step, |run, alpha| {
            run.funnel.test(p, alpha, run.f_trial, run.theta_trial)
        });
        match accepted {
            Some((alpha, kind)) => {
                self.funnel.accept(kind, self.theta_trial);
                self.accept(alpha, true).map(|_| true)
            }
            None => Ok(false),
        }
    }

    /// Backtracking along `d` until the filter accepts a trial point (see
    /// [`Filter::test`]), down to the filter's smallest useful step length; accepts the
    /// step on success.
    fn filter_line_search(&mut self, p: &Prediction, elastic: bool) -> Result<bool, Status> {
        let alpha_min = self.filter.alpha_min(p).max(self.settings.min_step);
        let accepted = self.halving_search(elastic, alpha_min, |run, alpha| {
            run.filter.test(p, alpha, run.f_trial, run.theta_trial)
        });
        match accepted {
            Some((alpha, kind)) => {
                self.filter.accept(kind, p);
                self.accept(alpha, true).map(|_| true)
            }
            None => Ok(false),
        }
    }

    /// Halves the step length from 1 until `test` accepts the trial point in the trial
    /// buffers, with a second-order correction (tested as the full step) after the full
    /// step is rejected, unless the step is elastic; `None` once below `alpha_min`. On
    /// success the trial buffers hold the accepted point and `d` its step.
    fn halving_search<K>(
        &mut self,
        elastic: bool,
        alpha_min: f64,
        test: impl Fn(&Self, f64) -> Option<K>,
    ) -> Option<(f64, K)> {
        let start = Instant::now();
        let nested = self.eval.elapsed + self.qp.elapsed;
        let mut alpha = 1.0;
        let mut soc_pending = self.settings.second_order_correction && !elastic;
        let accepted = loop {
            self.trial(alpha, false);
            if let Some(kind) = test(self, alpha) {
                break Some((alpha, kind));
            }
            if soc_pending {
                soc_pending = false;
                if self.solve_correction() {
                    self.trial(1.0, true);
                    if let Some(kind) = test(self, 1.0) {
                        self.d.copy_from_slice(&self.d_soc);
                        break Some((alpha, kind));
                    }
                }
            }
            alpha *= 0.5;
            if alpha < alpha_min {
                break None;
            }
        };
        let inner = (self.eval.elapsed + self.qp.elapsed).saturating_sub(nested);
        self.line_search_time += start.elapsed().saturating_sub(inner);
        accepted
    }

    /// Backtracking on the merit function along `d`; accepts the step on success.
    fn merit_line_search(
        &mut self,
        slope: f64,
        allowance: f64,
        elastic: bool,
    ) -> Result<bool, Status> {
        let start = Instant::now();
        let nested = self.eval.elapsed + self.qp.elapsed;
        let nu = self.penalty.nu();
        let mut search = Backtracking::new(
            self.f + nu * self.theta,
            slope,
            self.settings.armijo,
            self.settings.min_step,
            allowance,
        );
        let mut soc_pending = self.settings.second_order_correction && !elastic;
        let accepted = loop {
            let alpha = search.alpha();
            let phi = self.trial(alpha, false);
            if search.accepts(phi) {
                break Some(alpha);
            }
            if soc_pending {
                soc_pending = false;
                if self.second_order_correction(&search) {
                    break Some(alpha);
                }
            }
            if !search.backtrack(phi) {
                break None;
            }
        };
        let inner = (self.eval.elapsed + self.qp.elapsed).saturating_sub(nested);
        self.line_search_time += start.elapsed().saturating_sub(inner);
        match accepted {
            Some(alpha) => self.accept(alpha, true).map(|_| true),
            None => Ok(false),
        }
    }

    /// Evaluates the merit function at `y + alpha d` (or `y + d_soc`) into the trial
    /// buffers; infinite if the point cannot be evaluated.
    fn trial(&mut self, alpha: f64, soc: bool) -> f64 {
        let step = if soc { &self.d_soc } else { &self.d };
        for ((t, &y), &d) in self.y_trial.iter_mut().zip(&self.y).zip(step) {
            *t = y + alpha * d;
        }
        self.layout.project(&mut self.y_trial);
        match self.eval.values(&self.y_trial, &mut self.g_trial) {
            Some(f) => {
                self.f_trial = f;
                self.theta_trial = violation(&self.layout, &self.g_trial);
                f + self.penalty.nu() * self.theta_trial
            }
            None => f64::INFINITY,
        }
    }

    /// After the full step was rejected: re-solves the QP with the constraint values at the
    /// trial point, `g(y + d) + J (d_soc - d)` linearised, and tests `y + d_soc`. On
    /// success the trial buffers hold the corrected point and `d` the corrected step.
    fn second_order_correction(&mut self, search: &Backtracking) -> bool {
        if !self.solve_correction() {
            return false;
        }
        let phi = self.trial(1.0, true);
        if search.accepts(phi) {
            self.d.copy_from_slice(&self.d_soc);
            true
        } else {
            false
        }
    }

    /// After a failed QP or an unusable step: a convexified or more regularised `P` (see
    /// [`HessianModel::increase`]); false beyond the largest regularisation.
    fn increase_hessian(&mut self) -> bool {
        let (a, p) = self.qp.hessian_parts();
        self.hessian.increase(a, p)
    }

    /// Solves the loaded QP by `solve` ([`QpSubproblem::solve_within`] or
    /// [`QpSubproblem::solve_optional`]), whose `P` is convexified before an interior-point
    /// solve if it is not yet (see [`HessianModel::convexify`]).
    fn solve_qp(
        &mut self,
        solve: impl FnOnce(&mut QpSubproblem, &mut Convexify<'_>) -> QpOutcome,
    ) -> QpOutcome {
        let hessian = &mut self.hessian;
        let convexify =
            &mut |a: &[f64], b: &[f64], p: &mut [f64], q: &mut [f64]| hessian.convexify(a, b, p, q);
        solve(&mut self.qp, convexify)
    }

    /// Solves the second-order correction QP into `d_soc` (the trial buffers must hold the
    /// full step's values); false if the QP failed.
    fn solve_correction(&mut self) -> bool {
        for ((c, &gt), &jd) in self.c_soc.iter_mut().zip(&self.g_trial).zip(&self.jd) {
            *c = gt - jd;
        }
        self.load_linearization(true);
        if self.solve_qp(QpSubproblem::solve_optional) != QpOutcome::Solved {
            return false;
        }
        self.d_soc.copy_from_slice(self.qp.step());
        true
    }

    /// Moves to the trial point, steps the multipliers by `alpha` (if `multipliers`),
    /// evaluates the derivatives there and updates the quasi-Newton matrix.
    fn accept(&mut self, alpha: f64, multipliers: bool) -> Result<(), Status> {
        std::mem::swap(&mut self.y, &mut self.y_trial);
        std::mem::swap(&mut self.g, &mut self.g_trial);
        self.f = self.f_trial;
        self.theta = self.theta_trial;
        self.step_length = alpha;
        let n_eq = self.layout.n_eq;
        for (r, w) in self.working.iter_mut().enumerate() {
            *w = r < n_eq || self.z_rows[r] > self.s_rows[r];
        }
        self.hessian.set_working_set(&self.working);
        let weight = if multipliers { alpha } else { 0.0 };
        for (v, &t) in self
            .lambda
            .iter_mut()
            .chain(self.z_lo.iter_mut())
            .chain(self.z_hi.iter_mut())
            .zip(
                self.lambda_qp
                    .iter()
                    .chain(&self.z_lo_qp)
                    .chain(&self.z_hi_qp),
            )
        {
            *v += weight * (t - *v);
        }
        let quasi_newton = self.hessian.is_quasi_newton();
        if quasi_newton {
            self.work.copy_from_slice(&self.grad);
            self.jac
                .add_mul_transpose(&self.jac_vals, &self.lambda, &mut self.work);
        }
        if !self
            .eval
            .derivatives(&self.y, &mut self.grad, &mut self.jac_vals)
        {
            return Err(Status::NumericalFailure);
        }
        if quasi_newton {
            for i in 0..self.y.len() {
                self.s[i] = self.y[i] - self.y_trial[i];
                self.work[i] = self.grad[i] - self.work[i];
            }
            self.jac
                .add_mul_transpose(&self.jac_vals, &self.lambda, &mut self.work);
            self.hessian.update(&self.s, &self.work);
        }
        Ok(())
    }

    /// The result, and the structure-dependent parts for the next solve.
    fn finish(mut self, status: Status, start: Instant) -> (SqpResult, Workspace) {
        let kkt = self.kkt();
        let evaluation = self.eval.elapsed;
        let qp = self.qp.elapsed;
        let line_search = self.line_search_time;
        let counts = self.qp.counts();
        let other = start
            .elapsed()
            .saturating_sub(evaluation + qp + line_search);
        let result = SqpResult {
            status,
            active: ActiveSet::from_rows(&self.layout, &self.working),
            y: self.y,
            lambda: self.lambda,
            z_lo: self.z_lo,
            z_hi: self.z_hi,
            objective: self.f,
            kkt,
            stats: SolveStats {
                iterations: self.iterations,
                qp_iterations: counts.clarabel_iterations,
                qp_solves: counts.solves,
                qp_warm_solves: counts.warm_solves,
                qp_factorizations: counts.factorizations,
                qp_back_solves: counts.back_solves,
                qp_schur_updates: counts.schur_updates,
                qp_inertia_corrections: counts.inertia_corrections,
                qp_ipm_iterations: counts.ipm_iterations,
                qp_ipm_fallbacks: counts.ipm_fallbacks,
                qp_active_set_time: counts.active_set_time,
                time: TimeBreakdown {
                    evaluation,
                    qp,
                    line_search,
                    other,
                },
            },
        };
        let workspace = Workspace {
            layout: self.layout,
            jac: self.jac,
            hess_rows: self.hess_rows,
            hess_cols: self.hess_cols,
            hessian: self.hessian,
            qp: self.qp,
        };
        (result, workspace)
    }
}

fn print_iteration(info: &IterationInfo) {
    if info.iteration.is_multiple_of(20) {
        println!(
            "{:>5} {:>15} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
            "iter",
            "objective",
            "inf_pr",
            "inf_du",
            "compl",
            "penalty",
            "funnel",
            "rho",
            "delta",
            "alpha"
        );
    }
    println!(
        "{:>5} {:>15.8e} {:>9.2e} {:>9.2e} {:>9.2e} {:>9.2e} {:>9.2e} {:>9.2e} {:>9.2e} {:>9.2e}",
        info.iteration,
        info.objective,
        info.kkt.primal_infeasibility,
        info.kkt.dual_infeasibility,
        info.kkt.complementarity,
        info.penalty,
        info.funnel_width,
        info.augmentation,
        info.regularization,
        info.step_length
    );
}
