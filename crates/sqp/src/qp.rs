//! The QP subproblem in Clarabel form, built once and updated in place.
//!
//! `min 1/2 d'Pd + q'd  s.t.  A d + s = b, s in K` with `K = {0}^n_eq x R+^(rest)` and the
//! row layout of [`Layout`]. The sparsity of `P` (upper triangle) and `A` is fixed at
//! construction; every solve only overwrites values through Clarabel's `update_P`,
//! `update_A`, `update_q` and `update_b`, with presolve and zero-dropping disabled so the
//! structure (explicit zeros included) is kept. Clarabel solvers are created lazily at the
//! first solve, so its equilibration is computed from representative data.
//!
//! The elastic variant adds slacks `t >= 0` relaxing every constraint row (one per
//! inequality row, two per equality row) and minimises
//! `(1/nu)(1/2 d'Pd + q'd) + sum t`: the l1-penalty QP scaled by `1/nu` so that large
//! penalties stay well conditioned. It is always feasible (take `d = 0`).

use crate::active_set::{ActiveSetQp, QpData, QpSolution};
use crate::convexify::Regularization;
use crate::ipm::{InteriorPointQp, IpmStatus, MAX_ITERATIONS};
use crate::layout::Layout;
use crate::settings::{Convexification, HessianMode, QpColdSolver, SqpSettings};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::{Duration, Instant};

/// Working-set corrections of the first active-set attempt on a `P` that only the inertia
/// control may take as it is: a working set that takes more is usually far from the QP's
/// (the shifts of `P` that dropped rows bring each change the QP), and the convexified QP
/// retried from the same prediction needs fewer factorisations (measured 3 against 10
/// and 40 on the ballbot's two_obstacles tasks).
const FIRST_ATTEMPT_CHANGES: usize = 3;

/// The correction limit of the first active-set attempt: [`FIRST_ATTEMPT_CHANGES`] with
/// inertia control (`retried`: a convexified retry follows), else no limit beyond the QP's.
fn first_attempt_changes(retried: bool) -> usize {
    if retried {
        FIRST_ATTEMPT_CHANGES
    } else {
        usize::MAX
    }
}

/// Multipliers at which the method stops a capped plain QP (the degeneracy screen) and
/// returns its iterate as [`QpOutcome::Unfinished`]: 100 times the size at which the
/// screen's caller starts the restoration phase (1e4). On two_obstacles_bounds from the
/// linear guess the nearly degenerate QP's multipliers passed 1e6 at iteration 5 while its
/// residual had barely moved, and the method went on to a certificate of infeasibility
/// after 32 iterations (trapezoidal) or to the cap of 40 (Hermite-Simpson), after which
/// Clarabel's capped solve ran 40 iterations to find multipliers above 1e8. The
/// infeasible QPs' multipliers stayed below 3e5 up to their certificates (2 to 12
/// iterations), and the regular ones' below 3e4.
const SCREEN_MULTIPLIER_STOP: f64 = 1e6;

/// How a QP solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum QpOutcome {
    /// Solved (possibly to reduced accuracy); the step and duals are available.
    Solved,
    /// The linearised constraints are infeasible.
    Infeasible,
    /// Anything else: unbounded, iteration limit, numerical trouble.
    Failed,
    /// Stopped at the iteration cap of [`QpSubproblem::solve_within`]; the step and duals
    /// are the last iterate.
    Unfinished,
}

/// One QP in Clarabel form and its solver, created at the first solve.
struct ClarabelQp {
    solver: Option<DefaultSolver<f64>>,
    p: CscMatrix<f64>,
    a: CscMatrix<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
}

/// The QP subproblem and its Clarabel solvers.
pub(crate) struct QpSubproblem {
    n: usize,
    n_eq: usize,
    n_rows: usize,
    /// The plain QP.
    plain: ClarabelQp,
    /// `(Jacobian entry, position in A.nzval, sign)` for every Jacobian-valued entry of A.
    jac_slots: Vec<(usize, usize, f64)>,
    /// `(row, coefficient)` of each elastic slack in the constraint rows.
    slacks: Vec<(usize, f64)>,
    /// Whether each constraint row has elastic slacks (the variable-bound rows have none).
    relaxable: Vec<bool>,
    settings: DefaultSettings<f64>,
    /// The warm-started solve on the predicted active set, if enabled.
    active_set: Option<ActiveSetQp>,
    /// Working-set corrections allowed in a plain QP's active-set solve.
    active_set_changes: usize,
    /// Working-set corrections allowed in an elastic QP's active-set solve.
    elastic_active_set_changes: usize,
    qp_tol: f64,
    elastic: Option<ClarabelQp>,
    /// The interior-point method for the cold solves, if chosen (else Clarabel alone).
    ipm: Option<InteriorPointQp>,
    /// Interior-point iterations of [`QpSubproblem::ipm`] summed over all solves.
    ipm_iterations: usize,
    /// Cold solves the interior-point method left to Clarabel.
    ipm_fallbacks: usize,
    /// The last solution's step `d`.
    d: Vec<f64>,
    /// The last solution's duals of the constraint rows (unscaled).
    z: Vec<f64>,
    /// The last solution's primal slacks `s = b - A d` of the constraint rows.
    s: Vec<f64>,
    /// Time spent in QP solves (the active-set solve and Clarabel).
    pub elapsed: Duration,
    /// Of `elapsed`, the time in the active-set solve (failed attempts included).
    active_set_elapsed: Duration,
    /// Clarabel iterations summed over all solves.
    pub iterations: usize,
    /// Number of solves.
    pub solves: usize,
}

/// Counts of how the QPs were solved.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct QpCounts {
    /// Clarabel iterations summed over all solves.
    pub clarabel_iterations: usize,
    /// Iterations of the own interior-point method summed over all solves.
    pub ipm_iterations: usize,
    /// Cold solves the own interior-point method left to Clarabel (not converged,
    /// infeasible, or numerical trouble).
    pub ipm_fallbacks: usize,
    /// All QP solves.
    pub solves: usize,
    /// QPs solved on the predicted active set, without Clarabel.
    pub warm_solves: usize,
    /// `LDL'` factorisations of the active-set KKT system.
    pub factorizations: usize,
    /// Back-solves with those factorisations.
    pub back_solves: usize,
    /// Working-set corrections made by a Schur-complement update, not a factorisation.
    pub schur_updates: usize,
    /// Shifts of `P` by the active-set solve's inertia control.
    pub inertia_corrections: usize,
    /// Time in the active-set solve.
    pub active_set_time: Duration,
}

impl QpSubproblem {
    /// Builds the QP from the layout, the upper-triangular pattern of `P` (`colptr`,
    /// `rowval`) and the constraint matrix from [`constraint_matrix`].
    pub(crate) fn new(
        layout: &Layout,
        p_colptr: Vec<usize>,
        p_rowval: Vec<usize>,
        (a, jac_slots): (CscMatrix<f64>, Vec<(usize, usize, f64)>),
        options: &SqpSettings,
    ) -> Self {
        let qp_tol = options.qp_tol;
        let qp_max_iter = u32::try_from(options.qp_max_iter).unwrap_or(u32::MAX);
        let n = layout.n();
        let n_rows = layout.n_rows;
        let p_nnz = p_rowval.len();
        let p = CscMatrix::new(n, n, p_colptr, p_rowval, vec![0.0; p_nnz]);
        let mut slacks = Vec::new();
        for rows in &layout.g_rows {
            for (r, _) in rows.entries() {
                if r < layout.n_eq {
                    slacks.push((r, 1.0));
                    slacks.push((r, -1.0));
                } else {
                    slacks.push((r, -1.0));
                }
            }
        }

        // Presolve and zero-dropping off: both would forbid the in-place updates.
        let settings = DefaultSettings::<f64> {
            verbose: false,
            presolve_enable: false,
            input_sparse_dropzeros: false,
            tol_gap_abs: qp_tol,
            tol_gap_rel: qp_tol,
            tol_feas: qp_tol,
            max_iter: qp_max_iter,
            ..DefaultSettings::default()
        };

        let mut relaxable = vec![false; n_rows];
        for &(r, _) in &slacks {
            relaxable[r] = true;
        }
        let inertia_control = options.hessian == HessianMode::Exact
            && options.convexification == Convexification::KktInertia;
        let ipm = (options.qp_cold_solver == QpColdSolver::Ipm)
            .then(|| InteriorPointQp::new(&p, &a, layout.n_eq));
        let active_set = options.qp_warm_start.then(|| {
            let qp = ActiveSetQp::new(&p, &a, layout.n_eq, options.qp_schur_max_rows);
            if inertia_control {
                qp.with_inertia_control(Regularization::new(options))
            } else {
                qp
            }
        });
        Self {
            n,
            n_eq: layout.n_eq,
            n_rows,
            active_set,
            active_set_changes: options.qp_active_set_changes,
            elastic_active_set_changes: options.qp_elastic_active_set_changes,
            qp_tol,
            plain: ClarabelQp {
                solver: None,
                p,
                a,
                q: vec![0.0; n],
                b: vec![0.0; n_rows],
                cones: cones(layout.n_eq, n_rows - layout.n_eq),
            },
            jac_slots,
            slacks,
            relaxable,
            settings,
            elastic: None,
            ipm,
            ipm_iterations: 0,
            ipm_fallbacks: 0,
            d: vec![0.0; n],
            z: vec![0.0; n_rows],
            s: vec![0.0; n_rows],
            elapsed: Duration::ZERO,
            active_set_elapsed: Duration::ZERO,
            iterations: 0,
            solves: 0,
        }
    }

    /// Values of `P`, in the order of the pattern given at construction.
    pub(crate) fn p_values_mut(&mut self) -> &mut [f64] {
        self.invalidate();
        &mut self.plain.p.nzval
    }

    /// The values of `A`, with those of `P` to be written.
    pub(crate) fn hessian_parts(&mut self) -> (&[f64], &mut [f64]) {
        self.invalidate();
        (&self.plain.a.nzval, &mut self.plain.p.nzval)
    }

    /// The right-hand side `b`, see [`Layout::fill_rhs`].
    pub(crate) fn b_mut(&mut self) -> &mut [f64] {
        &mut self.plain.b
    }

    /// The values of `A` and `b`, with `q` to be written.
    pub(crate) fn linear_parts(&mut self) -> (&[f64], &[f64], &mut [f64]) {
        (&self.plain.a.nzval, &self.plain.b, &mut self.plain.q)
    }

    /// The values of `A` and `b`.
    pub(crate) fn constraints(&self) -> (&[f64], &[f64]) {
        (&self.plain.a.nzval, &self.plain.b)
    }

    /// Writes the Jacobian values (COO order of the structure) into `A`.
    pub(crate) fn set_jacobian(&mut self, jac: &[f64]) {
        self.invalidate();
        for &(_, pos, _) in &self.jac_slots {
            self.plain.a.nzval[pos] = 0.0;
        }
        for &(k, pos, sign) in &self.jac_slots {
            self.plain.a.nzval[pos] += sign * jac[k];
        }
    }

    /// `d' P d` for the current values of `P`.
    pub(crate) fn curvature(&self, d: &[f64]) -> f64 {
        let mut sum = 0.0;
        for col in 0..self.n {
            for k in self.plain.p.colptr[col]..self.plain.p.colptr[col + 1] {
                let row = self.plain.p.rowval[k];
                let term = self.plain.p.nzval[k] * d[row] * d[col];
                sum += if row == col { term } else { 2.0 * term };
            }
        }
        sum
    }

    /// The step of the last successful solve.
    pub(crate) fn step(&self) -> &[f64] {
        &self.d
    }

    /// The duals of the constraint rows of the last successful solve.
    pub(crate) fn duals(&self) -> &[f64] {
        &self.z
    }

    /// The primal slacks of the constraint rows of the last successful solve.
    pub(crate) fn slacks(&self) -> &[f64] {
        &self.s
    }

    fn invalidate(&mut self) {
        if let Some(active_set) = self.active_set.as_mut() {
            active_set.invalidate();
        }
        if let Some(ipm) = self.ipm.as_mut() {
            ipm.invalidate();
        }
    }

    /// How the QPs were solved so far.
    pub(crate) fn counts(&self) -> QpCounts {
        let mut counts = QpCounts {
            clarabel_iterations: self.iterations,
            ipm_iterations: self.ipm_iterations,
            ipm_fallbacks: self.ipm_fallbacks,
            solves: self.solves,
            active_set_time: self.active_set_elapsed,
            ..QpCounts::default()
        };
        if let Some(s) = self.active_set.as_ref() {
            counts.warm_solves = s.solves;
            counts.factorizations = s.factorizations;
            counts.back_solves = s.back_solves();
            counts.schur_updates = s.schur_updates;
            counts.inertia_corrections = s.inertia_corrections;
        }
        counts
    }

    /// Prepares a reused QP for a new solve: zero counters and time, no predicted active
    /// set (the symbolic factorisation and the Clarabel solvers are kept).
    pub(crate) fn start_solve(&mut self) {
        self.elapsed = Duration::ZERO;
        self.active_set_elapsed = Duration::ZERO;
        self.iterations = 0;
        self.ipm_iterations = 0;
        self.ipm_fallbacks = 0;
        self.solves = 0;
        if let Some(active_set) = self.active_set.as_mut() {
            active_set.forget();
            active_set.reset_counts();
        }
    }

    /// Predicts the next QP's active set as the working set `rows` (see
    /// [`ActiveSetQp::predict_rows`]); no effect without the active-set solve.
    pub(crate) fn predict(&mut self, rows: &[bool]) {
        if let Some(active_set) = self.active_set.as_mut() {
            active_set.predict_rows(rows);
        }
    }

    /// Solves the plain QP: on the predicted active set if that succeeds, else with
    /// Clarabel. Either way the solution's active set becomes the next prediction. Before
    /// Clarabel, `convexify(A, b, P, q)` makes the QP convex ([`convex_as_given`] if `P` is;
    /// an indefinite `P` only the active-set solve's inertia control may take as it is);
    /// if it returns false, the solve fails. A `P` it changes is tried on the predicted
    /// active set again before Clarabel. Clarabel stops after `clarabel_iterations`
    /// (`None`: its own limit). A QP still unsolved then ends [`QpOutcome::Unfinished`] with
    /// Clarabel's last iterate as step and duals; [`QpSubproblem::solve_cold`] finishes it.
    /// A nearly degenerate QP (multipliers of 1e10) can take Clarabel 200 iterations where
    /// a regular one takes 15 to 35, and the caller may need no more than the size of its
    /// multipliers.
    pub(crate) fn solve_within(
        &mut self,
        clarabel_iterations: Option<usize>,
        convexify: &mut Convexify<'_>,
    ) -> QpOutcome {
        self.solve_plain(clarabel_iterations, false, convexify)
    }

    /// Solves the plain QP of a second-order correction, which the caller may do without:
    /// as [`QpSubproblem::solve_within`] without a cap, except that a QP the interior-point
    /// method (if it is the cold solver) does not solve ends [`QpOutcome::Failed`] instead
    /// of going to Clarabel. On one_obstacle Hermite-Simpson N = 85 from the zero guess a
    /// correction QP the method certified infeasible in 8 iterations ran Clarabel to its
    /// 200-iteration limit: 0.27 s of a 0.46 s solve, for a correction not taken.
    pub(crate) fn solve_optional(&mut self, convexify: &mut Convexify<'_>) -> QpOutcome {
        self.solve_plain(None, true, convexify)
    }

    /// [`QpSubproblem::solve_within`], or [`QpSubproblem::solve_optional`] if `optional`.
    fn solve_plain(
        &mut self,
        clarabel_iterations: Option<usize>,
        optional: bool,
        convexify: &mut Convexify<'_>,
    ) -> QpOutcome {
        let start = Instant::now();
        if let Some(outcome) = self.solve_warm_first(start, convexify, Self::solve_plain_warm) {
            return outcome;
        }
        // A capped solve (the degeneracy screen at an infeasible iterate) goes to the
        // interior-point method first, whose solution or certificate of infeasibility is
        // taken as it is (the caller then tests the solution's multipliers, or starts the
        // restoration phase), and so is its iterate once the multipliers are huge. A QP
        // the method does not finish otherwise stays with Clarabel's capped solve: the
        // caller reads the size of the multipliers of its unfinished iterate, and the
        // method's iterate at the same cap is another point. Given to the method,
        // the quadrotor at N = 100 after a cylinder move (`bench replan`'s 17th change,
        // seed 0) ran into the time limit after 500 iterations where Clarabel's path took
        // 125.
        if let Some(outcome) = self.solve_plain_ipm(clarabel_iterations, optional) {
            return self.finish(start, 0, outcome);
        }
        let Some(cap) = clarabel_iterations else {
            return self.solve_clarabel(start);
        };
        let mut capped = self.settings.clone();
        capped.max_iter = u32::try_from(cap).unwrap_or(u32::MAX).min(capped.max_iter);
        let (outcome, iters) = self.plain.attempt(&capped);
        let stopped = self.plain.solver.as_ref().and_then(|s| {
            (s.solution.status == SolverStatus::MaxIterations).then_some(&s.solution)
        });
        match (outcome, stopped) {
            (QpOutcome::Failed, Some(sol)) => {
                self.d.copy_from_slice(&sol.x[..self.n]);
                self.z.copy_from_slice(&sol.z[..self.n_rows]);
                self.s.copy_from_slice(&sol.s[..self.n_rows]);
                self.finish(start, iters, QpOutcome::Unfinished)
            }
            (QpOutcome::Failed, None) => {
                // Numerical trouble: the full solve, which rebuilds a reused solver.
                let (outcome, more) = self.plain.solve(&self.settings);
                self.finish_clarabel(start, iters + more, outcome)
            }
            _ => self.finish_clarabel(start, iters, outcome),
        }
    }

    /// The active-set attempts before Clarabel, `warm(self, corrections)` being one of
    /// them: on the predicted active set with few corrections (the convexification may not
    /// have run yet), then, if making the QP convex for Clarabel changed `P`, on the same
    /// prediction with every correction needed. `Some` ends the solve (solved, or failed
    /// because the QP could not be made convex); `None` leaves it to Clarabel.
    fn solve_warm_first(
        &mut self,
        start: Instant,
        convexify: &mut Convexify<'_>,
        mut warm: impl FnMut(&mut Self, usize) -> bool,
    ) -> Option<QpOutcome> {
        let prediction = self.active_set.as_ref().and_then(ActiveSetQp::prediction);
        let first = first_attempt_changes(prediction.is_some());
        if warm(self, first) {
            return Some(self.finish(start, 0, QpOutcome::Solved));
        }
        match self.convexify_for_clarabel(convexify) {
            None => return Some(self.finish(start, 0, QpOutcome::Failed)),
            Some(true) => {
                if let (Some(active_set), Some(prediction)) = (self.active_set.as_mut(), prediction)
                {
                    active_set.restore(prediction);
                    if warm(self, usize::MAX) {
                        return Some(self.finish(start, 0, QpOutcome::Solved));
                    }
                }
            }
            Some(false) => {}
        }
        None
    }

    /// Finishes an [`QpOutcome::Unfinished`] solve with Clarabel alone, from its start
    /// (an interior-point method has no warm start); counted as part of that solve.
    pub(crate) fn solve_cold(&mut self) -> QpOutcome {
        let solves = self.solves;
        let outcome = self.solve_clarabel(Instant::now());
        self.solves = solves;
        outcome
    }

    fn solve_clarabel(&mut self, start: Instant) -> QpOutcome {
        let (outcome, iters) = self.plain.solve(&self.settings);
        self.finish_clarabel(start, iters, outcome)
    }

    /// Takes Clarabel's solution of the plain QP and predicts the next active set from it.
    fn finish_clarabel(&mut self, start: Instant, iters: usize, outcome: QpOutcome) -> QpOutcome {
        if outcome == QpOutcome::Solved {
            let sol = self.plain.solver.as_ref().map(|s| &s.solution);
            if let Some(sol) = sol {
                self.d.copy_from_slice(&sol.x[..self.n]);
                self.z.copy_from_slice(&sol.z[..self.n_rows]);
                self.s.copy_from_slice(&sol.s[..self.n_rows]);
            }
            if let Some(active_set) = self.active_set.as_mut() {
                active_set.predict(&self.z, &self.s);
            }
        }
        self.finish(start, iters, outcome)
    }

    /// Solves the elastic QP with penalty `nu`: on the predicted row states if that succeeds
    /// (see [`ActiveSetQp::solve_elastic`]), else with Clarabel. The duals are returned
    /// unscaled (bounded by `nu` in magnitude for the constraint rows). The solution's row
    /// states predict the next elastic QP, and its active and relaxed rows the next plain
    /// QP's active set. `convexify` as for [`QpSubproblem::solve_within`].
    pub(crate) fn solve_elastic(&mut self, nu: f64, convexify: &mut Convexify<'_>) -> QpOutcome {
        self.solve_elastic_to(nu, self.qp_tol, true, convexify)
    }

    /// [`QpSubproblem::solve_elastic`] with the interior-point method's tolerance
    /// `cold_tol` (at least the QP tolerance) instead of the QP tolerance, and without the
    /// active-set attempts unless `warm_first`.
    pub(crate) fn solve_elastic_to(
        &mut self,
        nu: f64,
        cold_tol: f64,
        warm_first: bool,
        convexify: &mut Convexify<'_>,
    ) -> QpOutcome {
        let start = Instant::now();
        let warm = |qp: &mut Self, changes| qp.solve_elastic_warm(nu, changes);
        if warm_first {
            if let Some(outcome) = self.solve_warm_first(start, convexify, warm) {
                return outcome;
            }
        }
        if self.solve_elastic_ipm(nu, cold_tol.max(self.qp_tol)) {
            return self.finish(start, 0, QpOutcome::Solved);
        }
        let (n, n_rows) = (self.n, self.n_rows);
        if self.elastic.is_none() {
            self.elastic = Some(self.build_elastic());
        }
        let Some(el) = self.elastic.as_mut() else {
            return QpOutcome::Failed;
        };
        for (dst, &src) in el.p.nzval.iter_mut().zip(&self.plain.p.nzval) {
            *dst = src / nu;
        }
        el.a.nzval[..self.plain.a.nzval.len()].copy_from_slice(&self.plain.a.nzval);
        for (dst, &src) in el.q.iter_mut().zip(&self.plain.q) {
            *dst = src / nu;
        }
        el.b[..n_rows].copy_from_slice(&self.plain.b);
        let (outcome, iters) = el.solve(&self.settings);
        if outcome == QpOutcome::Solved {
            if let Some(sol) = el.solver.as_ref().map(|s| &s.solution) {
                self.d.copy_from_slice(&sol.x[..n]);
                for (dst, &src) in self.z.iter_mut().zip(&sol.z[..n_rows]) {
                    *dst = nu * src;
                }
                self.s.copy_from_slice(&sol.s[..n_rows]);
                if let Some(active_set) = self.active_set.as_mut() {
                    // (t, nu w) of each row's relaxations; coefficient -1 relaxes a d > b.
                    let mut relaxations = vec![((0.0, 0.0), (0.0, 0.0)); n_rows];
                    for (k, &(row, coef)) in self.slacks.iter().enumerate() {
                        let pair = (sol.x[n + k], nu * sol.z[n_rows + k]);
                        if coef < 0.0 {
                            relaxations[row].0 = pair;
                        } else {
                            relaxations[row].1 = pair;
                        }
                    }
                    active_set.predict_elastic(&self.z, &self.s, relaxations.into_iter());
                    active_set.predict_from_elastic();
                }
            }
        }
        // The elastic QP is always feasible; an infeasibility report is a numerical failure.
        let outcome = match outcome {
            QpOutcome::Infeasible => QpOutcome::Failed,
            other => other,
        };
        self.finish(start, iters, outcome)
    }

    /// The plain QP's cold solve by the interior-point method, if chosen: `Solved` (the
    /// solution predicts the next active set), or `None` for Clarabel to take over. A solve
    /// capped at `cap` iterations (the degeneracy screen) stops there too; it ends
    /// `Infeasible` on a certificate of infeasibility, and `Unfinished` with the iterate as
    /// step and duals once its multipliers exceed [`SCREEN_MULTIPLIER_STOP`]. An `optional`
    /// QP the method does not solve ends `Failed` (no fallback).
    fn solve_plain_ipm(&mut self, cap: Option<usize>, optional: bool) -> Option<QpOutcome> {
        let ipm = self.ipm.as_mut()?;
        let (data, mut out) = warm_view(&self.plain, &mut self.d, &mut self.z, &mut self.s);
        let max_iter = cap.map_or(MAX_ITERATIONS, |cap| cap.min(MAX_ITERATIONS));
        let limit = cap.map_or(f64::INFINITY, |_| SCREEN_MULTIPLIER_STOP);
        let status = ipm.solve(&data, None, self.qp_tol, max_iter, limit);
        self.ipm_iterations += ipm.iterations;
        match status {
            IpmStatus::Solved => {}
            IpmStatus::Infeasible if cap.is_some() => return Some(QpOutcome::Infeasible),
            IpmStatus::LargeMultipliers => {
                ipm.solution(&mut out);
                return Some(QpOutcome::Unfinished);
            }
            _ if optional => return Some(QpOutcome::Failed),
            _ => {
                self.ipm_fallbacks += 1;
                return None;
            }
        }
        ipm.solution(&mut out);
        if let Some(active_set) = self.active_set.as_mut() {
            active_set.predict(&self.z, &self.s);
        }
        Some(QpOutcome::Solved)
    }

    /// The elastic QP's cold solve by the interior-point method to the tolerance `tol`, if
    /// chosen; on success the solution's row states predict the next elastic QP, and its
    /// active and relaxed rows the next plain QP's active set. False leaves the QP to
    /// Clarabel.
    fn solve_elastic_ipm(&mut self, nu: f64, tol: f64) -> bool {
        let Some(ipm) = self.ipm.as_mut() else {
            return false;
        };
        let (data, mut out) = warm_view(&self.plain, &mut self.d, &mut self.z, &mut self.s);
        let elastic = Some((nu, self.relaxable.as_slice()));
        let status = ipm.solve(&data, elastic, tol, MAX_ITERATIONS, f64::INFINITY);
        self.ipm_iterations += ipm.iterations;
        if status != IpmStatus::Solved {
            self.ipm_fallbacks += 1;
            return false;
        }
        ipm.solution(&mut out);
        if let Some(active_set) = self.active_set.as_mut() {
            active_set.predict_elastic(&self.z, &self.s, ipm.relaxations());
            active_set.predict_from_elastic();
        }
        true
    }

    /// The plain QP's active-set solve on the predicted active set; on success the shift
    /// of its inertia control is in `P` and the solution predicts the next active set.
    fn solve_plain_warm(&mut self, limit: usize) -> bool {
        let start = Instant::now();
        let Some(active_set) = self.active_set.as_mut() else {
            return false;
        };
        let (data, mut out) = warm_view(&self.plain, &mut self.d, &mut self.z, &mut self.s);
        let changes = self.active_set_changes.min(limit);
        let solved = active_set.solve(&data, &mut out, changes, self.qp_tol);
        self.active_set_elapsed += start.elapsed();
        if solved {
            active_set.commit_shift(&mut self.plain.p.nzval);
            active_set.predict(&self.z, &self.s);
        }
        solved
    }

    /// [`QpSubproblem::solve_plain_warm`] for the elastic QP with penalty `nu`.
    fn solve_elastic_warm(&mut self, nu: f64, limit: usize) -> bool {
        let start = Instant::now();
        let Some(active_set) = self.active_set.as_mut() else {
            return false;
        };
        let (data, mut out) = warm_view(&self.plain, &mut self.d, &mut self.z, &mut self.s);
        let elastic = (nu, self.relaxable.as_slice());
        let changes = self.elastic_active_set_changes.min(limit);
        let solved = active_set.solve_elastic(&data, elastic, &mut out, changes, self.qp_tol);
        self.active_set_elapsed += start.elapsed();
        if solved {
            active_set.commit_shift(&mut self.plain.p.nzval);
            active_set.predict_from_elastic();
        }
        solved
    }

    /// Runs `convexify` on the plain QP's data: `None` if it fails, else whether it changed
    /// `P` (which invalidates the active-set factorisation).
    fn convexify_for_clarabel(&mut self, convexify: &mut Convexify<'_>) -> Option<bool> {
        let old = self.plain.p.nzval.clone();
        let plain = &mut self.plain;
        if !convexify(&plain.a.nzval, &plain.b, &mut plain.p.nzval, &mut plain.q) {
            return None;
        }
        let changed = plain.p.nzval != old;
        if changed {
            self.invalidate();
        }
        Some(changed)
    }

    fn finish(&mut self, start: Instant, iters: usize, outcome: QpOutcome) -> QpOutcome {
        self.elapsed += start.elapsed();
        self.iterations += iters;
        self.solves += 1;
        let has_point = matches!(outcome, QpOutcome::Solved | QpOutcome::Unfinished);
        if has_point && !self.d.iter().chain(&self.z).all(|v| v.is_finite()) {
            return QpOutcome::Failed;
        }
        outcome
    }

    fn build_elastic(&self) -> ClarabelQp {
        let (n, n_rows, n_t) = (self.n, self.n_rows, self.slacks.len());
        let nx = n + n_t;
        let mut p_colptr = self.plain.p.colptr.clone();
        p_colptr.resize(nx + 1, self.plain.p.nzval.len());
        let p = CscMatrix::new(
            nx,
            nx,
            p_colptr,
            self.plain.p.rowval.clone(),
            self.plain.p.nzval.clone(),
        );
        let mut colptr = self.plain.a.colptr.clone();
        let mut rowval = self.plain.a.rowval.clone();
        let mut nzval = self.plain.a.nzval.clone();
        for (s, &(row, coef)) in self.slacks.iter().enumerate() {
            rowval.extend([row, n_rows + s]);
            nzval.extend([coef, -1.0]);
            colptr.push(rowval.len());
        }
        let a = CscMatrix::new(n_rows + n_t, nx, colptr, rowval, nzval);
        let mut q = vec![1.0; nx];
        q[..n].fill(0.0);
        ClarabelQp {
            solver: None,
            p,
            a,
            q,
            b: vec![0.0; n_rows + n_t],
            cones: cones(self.n_eq, n_rows + n_t - self.n_eq),
        }
    }
}

/// Makes a QP convex before Clarabel solves it: `(A, b, P, q)` values in, `P` and `q`
/// changed in place; false if no convexification was found.
pub(crate) type Convexify<'a> = dyn FnMut(&[f64], &[f64], &mut [f64], &mut [f64]) -> bool + 'a;

/// The [`Convexify`] of a QP whose `P` is positive semidefinite as it is.
pub(crate) fn convex_as_given(_: &[f64], _: &[f64], _: &mut [f64], _: &mut [f64]) -> bool {
    true
}

/// The constraint matrix `A` of the layout's rows (constant entries for the variable
/// bounds, zeros where Jacobian values go) and its Jacobian slots
/// `(Jacobian entry, position in A.nzval, sign)`.
pub(crate) fn constraint_matrix(
    layout: &Layout,
    jac_rows: &[usize],
    jac_cols: &[usize],
) -> (CscMatrix<f64>, Vec<(usize, usize, f64)>) {
    let n = layout.n();
    // (column, row, Jacobian entry or none, sign)
    let mut entries: Vec<(usize, usize, Option<usize>, f64)> = Vec::new();
    for (k, (&i, &j)) in jac_rows.iter().zip(jac_cols).enumerate() {
        for (r, sign) in layout.g_rows[i].entries() {
            entries.push((j, r, Some(k), sign));
        }
    }
    for (j, rows) in layout.y_rows.iter().enumerate() {
        for (r, sign) in rows.entries() {
            entries.push((j, r, None, sign));
        }
    }
    entries.sort_unstable_by_key(|e| (e.0, e.1));
    let mut colptr = vec![0; n + 1];
    let mut rowval = Vec::with_capacity(entries.len());
    let mut nzval = Vec::with_capacity(entries.len());
    let mut jac_slots = Vec::new();
    let mut last = None;
    for &(col, row, source, sign) in &entries {
        if last != Some((col, row)) {
            rowval.push(row);
            nzval.push(0.0);
            colptr[col + 1] += 1;
            last = Some((col, row));
        }
        let pos = rowval.len() - 1;
        match source {
            Some(k) => jac_slots.push((k, pos, sign)),
            None => nzval[pos] = sign,
        }
    }
    for c in 0..n {
        colptr[c + 1] += colptr[c];
    }
    (
        CscMatrix::new(layout.n_rows, n, colptr, rowval, nzval),
        jac_slots,
    )
}

/// The active-set solve's view of the plain QP's data and of the solution buffers.
fn warm_view<'a>(
    plain: &'a ClarabelQp,
    d: &'a mut [f64],
    z: &'a mut [f64],
    s: &'a mut [f64],
) -> (QpData<'a>, QpSolution<'a>) {
    let data = QpData {
        p: &plain.p,
        a: &plain.a,
        q: &plain.q,
        b: &plain.b,
    };
    (data, QpSolution { d, z, s })
}

/// The cone list: zero cone then nonnegative cone, omitting empty ones.
fn cones(n_eq: usize, n_ineq: usize) -> Vec<SupportedConeT<f64>> {
    let mut cones = Vec::with_capacity(2);
    if n_eq > 0 {
        cones.push(SupportedConeT::ZeroConeT(n_eq));
    }
    if n_ineq > 0 {
        cones.push(SupportedConeT::NonnegativeConeT(n_ineq));
    }
    cones
}

impl ClarabelQp {
    /// Solves with the existing solver (data updated in place) or a new one. If a reused
    /// solver fails, it is rebuilt once from the current data: its equilibration, computed
    /// from the data it was built with, may no longer suit the current values.
    fn solve(&mut self, settings: &DefaultSettings<f64>) -> (QpOutcome, usize) {
        let reused = self.solver.is_some();
        let (outcome, iters) = self.attempt(settings);
        if outcome == QpOutcome::Failed && reused {
            self.solver = None;
            let (outcome, more) = self.attempt(settings);
            return (outcome, iters + more);
        }
        (outcome, iters)
    }

    /// Creates the solver if there is none (from the current data) or updates its data in
    /// place, then solves. A panic inside Clarabel is caught and reported as a failure.
    fn attempt(&mut self, settings: &DefaultSettings<f64>) -> (QpOutcome, usize) {
        let Self {
            solver: slot,
            p,
            a,
            q,
            b,
            cones,
        } = self;
        let result = catch_unwind(AssertUnwindSafe(|| {
            match slot {
                Some(solver) => {
                    let updated = solver
                        .update_P(&p.nzval)
                        .and_then(|_| solver.update_A(&a.nzval))
                        .and_then(|_| solver.update_q(q))
                        .and_then(|_| solver.update_b(b));
                    if updated.is_err() {
                        return None;
                    }
                }
                None => *slot = DefaultSolver::new(p, q, a, b, cones, settings.clone()).ok(),
            }
            let solver = slot.as_mut()?;
            solver.solve();
            Some((solver.solution.status, solver.solution.iterations as usize))
        }));
        match result {
            Ok(Some((status, iters))) => {
                let outcome = match status {
                    SolverStatus::Solved | SolverStatus::AlmostSolved => QpOutcome::Solved,
                    SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                        QpOutcome::Infeasible
                    }
                    _ => QpOutcome::Failed,
                };
                (outcome, iters)
            }
            _ => {
                *slot = None;
                (QpOutcome::Failed, 0)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `min 1/2 d'diag(1, 2, 3)d + (1, -1, 0.5)'d` subject to `d0 + d1 + d2 = 1`,
    /// `d1 - d0 <= 0.5` and `-1 <= d <= 1`, at the linearisation point 0.
    fn small_qp() -> QpSubproblem {
        small_qp_in_box(1.0)
    }

    /// [`small_qp`] with the box `-bound <= d <= bound` (infeasible below `bound = 1/3`).
    fn small_qp_in_box(bound: f64) -> QpSubproblem {
        small_qp_scaled(bound, 1.0)
    }

    /// [`small_qp_in_box`] with the equality row's coefficients `coef` instead of 1.
    fn small_qp_scaled(bound: f64, coef: f64) -> QpSubproblem {
        let inf = f64::INFINITY;
        let layout =
            Layout::new(&[-bound; 3], &[bound; 3], &[1.0, -inf], &[1.0, 0.5], 3, 2).unwrap();
        let (jac_rows, jac_cols) = (vec![0, 0, 0, 1, 1], vec![0, 1, 2, 0, 1]);
        let a = constraint_matrix(&layout, &jac_rows, &jac_cols);
        let mut qp = QpSubproblem::new(
            &layout,
            vec![0, 1, 2, 3],
            vec![0, 1, 2],
            a,
            &SqpSettings::default(),
        );
        qp.set_jacobian(&[coef, coef, coef, -1.0, 1.0]);
        qp.p_values_mut().copy_from_slice(&[1.0, 2.0, 3.0]);
        layout.fill_rhs(&[0.0, 0.0], &[0.0; 3], qp.b_mut());
        qp.linear_parts().2.copy_from_slice(&[1.0, -1.0, 0.5]);
        qp.start_solve();
        qp
    }

    /// The largest residual of `P d + q + A'z = 0`.
    fn stationarity(qp: &QpSubproblem) -> f64 {
        let (d, z) = (qp.step(), qp.duals());
        let mut r = qp.plain.q.clone();
        for (col, rc) in r.iter_mut().enumerate() {
            *rc += qp.plain.p.nzval[col] * d[col];
            for k in qp.plain.a.colptr[col]..qp.plain.a.colptr[col + 1] {
                *rc += qp.plain.a.nzval[k] * z[qp.plain.a.rowval[k]];
            }
        }
        r.iter().fold(0.0_f64, |m, v| m.max(v.abs()))
    }

    #[test]
    fn a_capped_solve_stops_unfinished_and_the_cold_solve_finishes_it() {
        let mut reference = small_qp();
        assert_eq!(
            reference.solve_within(None, &mut convex_as_given),
            QpOutcome::Solved
        );
        assert!(stationarity(&reference) < 1e-8);
        let (d, z) = (reference.step().to_vec(), reference.duals().to_vec());
        // Both rows bind (without the inequality d1 - d0 would be 23/22): on them
        // d = (d0, d0 + 0.5, 0.5 - 2 d0), and the objective's derivative 15 d0 - 3 vanishes.
        let binding = [0.2, 0.7, 0.1];
        assert!(
            d.iter().zip(binding).all(|(a, b)| (a - b).abs() < 1e-7),
            "{d:?}"
        );

        let mut capped = small_qp();
        assert_eq!(
            capped.solve_within(Some(1), &mut convex_as_given),
            QpOutcome::Unfinished
        );
        assert!(capped.step().iter().all(|v| v.is_finite()));
        assert_eq!(capped.solve_cold(), QpOutcome::Solved);
        assert_eq!(capped.solves, 1, "the cold solve continues the capped one");
        for (a, b) in capped
            .step()
            .iter()
            .zip(&d)
            .chain(capped.duals().iter().zip(&z))
        {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }

        let mut generous = small_qp();
        assert_eq!(
            generous.solve_within(Some(1000), &mut convex_as_given),
            QpOutcome::Solved
        );
        // A capped solve the interior-point method finishes is the method's.
        assert!(max_diff(generous.step(), &d) < 1e-12);
        assert_eq!(generous.counts().clarabel_iterations, 0);
    }

    #[test]
    fn a_capped_solve_stops_at_huge_multipliers_with_the_interior_point_methods_iterate() {
        // 1e-4 (d0 + d1 + d2) = 1: feasible, but the row's multiplier is about -3e7.
        let mut reference = small_qp_scaled(1e5, 1e-4);
        assert_eq!(
            reference.solve_within(None, &mut convex_as_given),
            QpOutcome::Solved
        );
        let largest = |v: &[f64]| v.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        assert!(stationarity(&reference) < 1e-9 * largest(reference.duals()));
        assert!(largest(reference.duals()) > 1e7);

        let mut capped = small_qp_scaled(1e5, 1e-4);
        assert_eq!(
            capped.solve_within(Some(40), &mut convex_as_given),
            QpOutcome::Unfinished
        );
        let counts = capped.counts();
        assert_eq!(counts.clarabel_iterations, 0);
        assert!(counts.ipm_iterations < reference.counts().ipm_iterations);
        assert!(largest(capped.duals()) > SCREEN_MULTIPLIER_STOP);
        // The cold solve finishes it at the solution.
        assert_eq!(capped.solve_cold(), QpOutcome::Solved);
        let scale = largest(reference.step());
        assert!(max_diff(capped.step(), reference.step()) < 1e-6 * scale);

        // A regular capped QP is not stopped.
        let mut regular = small_qp_in_box(0.75);
        assert_eq!(
            regular.solve_within(Some(40), &mut convex_as_given),
            QpOutcome::Solved
        );
    }

    #[test]
    fn a_capped_solve_takes_the_interior_point_methods_certificate_of_infeasibility() {
        // d0 + d1 + d2 = 1 cannot be met with |d| <= 0.1.
        let mut capped = small_qp_in_box(0.1);
        assert_eq!(
            capped.solve_within(Some(40), &mut convex_as_given),
            QpOutcome::Infeasible
        );
        let counts = capped.counts();
        assert_eq!(counts.clarabel_iterations, 0);
        assert!((1..=40).contains(&counts.ipm_iterations));
        assert_eq!(counts.ipm_fallbacks, 0);

        // An uncapped solve leaves the verdict to Clarabel.
        let mut uncapped = small_qp_in_box(0.1);
        assert_eq!(
            uncapped.solve_within(None, &mut convex_as_given),
            QpOutcome::Infeasible
        );
        let counts = uncapped.counts();
        assert!(counts.clarabel_iterations > 0);
        assert_eq!(counts.ipm_fallbacks, 1);

        // Feasible (the box just wide enough to hold the reference solution): solved by the
        // method within the cap, at the uncapped solution.
        let mut reference = small_qp_in_box(0.75);
        assert_eq!(
            reference.solve_within(None, &mut convex_as_given),
            QpOutcome::Solved
        );
        let mut feasible = small_qp_in_box(0.75);
        assert_eq!(
            feasible.solve_within(Some(40), &mut convex_as_given),
            QpOutcome::Solved
        );
        assert_eq!(feasible.counts().clarabel_iterations, 0);
        assert!(stationarity(&feasible) < 1e-8);
        assert!(max_diff(feasible.step(), reference.step()) < 1e-12);
    }

    #[test]
    fn an_optional_solve_ends_failed_where_the_interior_point_method_does_not_solve() {
        // Infeasible: no Clarabel solve follows the method's verdict.
        let mut optional = small_qp_in_box(0.1);
        assert_eq!(
            optional.solve_optional(&mut convex_as_given),
            QpOutcome::Failed
        );
        let counts = optional.counts();
        assert_eq!(counts.clarabel_iterations, 0);
        assert!(counts.ipm_iterations > 0);
        assert_eq!(counts.ipm_fallbacks, 0);
        assert_eq!(counts.solves, 1);

        // Feasible: the method's solution, which the regular solve gives too.
        let mut reference = small_qp();
        assert_eq!(
            reference.solve_within(None, &mut convex_as_given),
            QpOutcome::Solved
        );
        let mut solved = small_qp();
        assert_eq!(
            solved.solve_optional(&mut convex_as_given),
            QpOutcome::Solved
        );
        assert!(stationarity(&solved) < 1e-8);
        assert!(max_diff(solved.step(), reference.step()) < 1e-12);
        assert!(max_diff(solved.duals(), reference.duals()) < 1e-12);

        // Without the method as cold solver the optional solve is Clarabel's, as before.
        let mut clarabel = small_qp_in_box(0.1);
        clarabel.ipm = None;
        assert_eq!(
            clarabel.solve_optional(&mut convex_as_given),
            QpOutcome::Infeasible
        );
        assert!(clarabel.counts().clarabel_iterations > 0);
    }

    fn max_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .fold(0.0_f64, |m, (x, y)| m.max((x - y).abs()))
    }
}
