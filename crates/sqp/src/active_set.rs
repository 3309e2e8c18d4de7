//! Warm-started QP solves on a predicted active set.
//!
//! Between consecutive SQP iterations the active set of the QP subproblem rarely changes,
//! and not at all near a solution. Given a working set `W` (the equality rows and the
//! inequality rows active in the previous QP), the QP
//! `min 1/2 d'Pd + q'd  s.t.  A d + s = b, s in K` reduces to the equality-constrained QP
//! `min 1/2 d'Pd + q'd  s.t.  a_r d = b_r (r in W)`, whose KKT system
//!
//! ```text
//! [ P    A_W' ] [ d   ]   [ -q  ]
//! [ A_W  0    ] [ z_W ] = [ b_W ]
//! ```
//!
//! costs one sparse `LDL'` factorisation (Clarabel's QDLDL with an AMD ordering): the work
//! of a single interior-point iteration. Its solution is the QP's solution exactly when it
//! satisfies the KKT conditions of the convex QP: the rows outside `W` hold
//! (`s_r = b_r - a_r d >= 0`) and the inequality rows in `W` have `z_r >= 0`. Otherwise the
//! working set is corrected by the primal-dual active-set rule (add the violated rows, drop
//! the rows with negative multipliers) a few times before the caller falls back to the
//! interior-point solve. A corrected working set is solved through the Schur complement of
//! the factorised one (the `schur` module: one back-solve per changed row) while few rows
//! have changed, and refactorised otherwise.
//!
//! The KKT matrix holds every row with a fixed pattern: a row outside `W` has its entries
//! set to zero and its diagonal to -1, which decouples `z_r = 0`. Changing `W` therefore
//! changes values only, and the symbolic analysis is done once. The factorised matrix is
//! regularised (`+eps` on the `P` block, `-eps` on the rows of `W`); iterative refinement
//! against the unregularised system removes the perturbation.
//!
//! The elastic QP `min 1/2 d'Pd + q'd + nu sum t  s.t.  A d + s = b + t` (slacks `t >= 0`
//! relaxing every row, both ways on the equality rows) is solved on the same KKT matrix.
//! At its solution a relaxed row (`t_r > 0`) has the dual `+-nu`, fixed: its term
//! `+-nu a_r` moves into the linear cost and the row leaves the KKT system like an
//! inactive one. A working set of the elastic QP is thus a state per row (inactive,
//! active, relaxed upwards or downwards; rows without slacks, such as variable bounds,
//! are never relaxed); the slack columns never enter the factorisation
//! (they would be columns with a zero diagonal), and a change between inactive and relaxed
//! changes the right-hand side only. Its optimality conditions add `|z_r| <= nu` on the
//! active rows and the sign of the violation on the relaxed ones.
//!
//! With inertia control (the `kkt_inertia` convexification) `P` may be indefinite: the
//! factorisation runs without QDLDL's dynamic regularisation, and a working set is solved
//! only if its KKT matrix has the inertia `(n, m, 0)` (`m` the rows, each outside `W`
//! contributing its `-1`), i.e. `P` is positive definite on the null space of `A_W` when
//! `A_W` has full row rank (Gould). The positive pivots of `D` give the inertia of a
//! factorisation, Haynsworth's formula that of a Schur-complement update (the `schur`
//! module). A wrong inertia shifts the `P` block by `delta I`, `delta` from IPOPT's trial
//! sequence (the `convexify` module's `Regularization`), and refactorises; the shift of a
//! solved QP is added to the caller's `P` ([`ActiveSetQp::commit_shift`]), so that the
//! caller's QP is the one solved.

use crate::convexify::Regularization;
use crate::schur::{Base, Bordering, RowIndex, SchurComplement};
use clarabel::algebra::CscMatrix;
use clarabel::qdldl::{QDLDLFactorisation, QDLDLSettings};
use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};
use std::panic::{catch_unwind, AssertUnwindSafe};

/// Static regularisation of the factorised KKT matrix.
const STATIC_REG: f64 = 1e-10;
/// Iterative-refinement steps allowed per solve.
const MAX_REFINEMENT: usize = 8;
/// Refinement stops once the residual is below this, relative to the right-hand side.
const REFINEMENT_TOL: f64 = 1e-13;
/// Refinement also stops once the residual is below this (relative as
/// [`REFINEMENT_TOL`]) and the last step changed `d` by at most [`SETTLED_CHANGE`] of its
/// size. Refinement steps (one back-solve each) were most of the active-set solve's
/// back-solves: this rule saved 10-25 % of them on the ballbot's one_obstacle from the
/// zero guess (N = 100-190) with the same iterates. The residual alone at 1e-11 saved
/// 25-35 %, but the trust-region globalisation then lost its tiny steps near the solution
/// (two_obstacles_bounds from the incremental guess: 27 iterations became a numerical
/// failure after 800), whose relative accuracy a residual relative to the gradient does
/// not bound.
const SETTLED_TOL: f64 = 1e-11;
/// See [`SETTLED_TOL`].
const SETTLED_CHANGE: f64 = 1e-6;
/// A solve whose final relative residual exceeds this is rejected (singular `A_W`).
const RESIDUAL_LIMIT: f64 = 1e-9;

/// Factorisations an elastic solve may spend on its corrections before it gives up. A
/// factorisation of the KKT matrix (which holds every row) costs about one interior-point
/// iteration. Measured on the restoration QPs of one_obstacle from zero (N = 190, 195) and
/// the quadrotor (N = 50, 75): the elastic solves that succeeded used at most 5, the ones
/// that failed at the correction limit 10 to 16, as much as the interior-point solve they
/// then fell back to; a budget of 6 kept every warm solve and saved 20 to 50
/// factorisations per solve of the NLP, 4 lost some.
const ELASTIC_FACTORIZATIONS: usize = 6;

/// The QP data the active-set solve reads, borrowed from the QP subproblem.
pub(crate) struct QpData<'a> {
    /// Upper triangle of `P`.
    pub p: &'a CscMatrix<f64>,
    /// Constraint matrix.
    pub a: &'a CscMatrix<f64>,
    /// Linear cost.
    pub q: &'a [f64],
    /// Right-hand side.
    pub b: &'a [f64],
}

/// The solution of a QP found by the active-set solve.
pub(crate) struct QpSolution<'a> {
    /// Step.
    pub d: &'a mut [f64],
    /// Duals of the rows (zero outside the active set).
    pub z: &'a mut [f64],
    /// Slacks `b - A d` of the rows (zero on the active set).
    pub s: &'a mut [f64],
}

/// The working sets a correction loop has tried, by hash. The correction rule is
/// deterministic (the next working set depends on the current one only), so a working set
/// seen before starts a cycle that never reaches the optimum.
#[derive(Default)]
struct Tried(Vec<u64>);

impl Tried {
    /// Records `set`; false if it was tried before.
    fn first_visit<T: Hash + ?Sized>(&mut self, set: &T) -> bool {
        let mut hasher = DefaultHasher::new();
        set.hash(&mut hasher);
        let key = hasher.finish();
        if self.0.contains(&key) {
            return false;
        }
        self.0.push(key);
        true
    }
}

/// The state of a constraint row in a working set of the elastic QP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum RowState {
    /// Not binding and not relaxed (inequality rows only): dual zero.
    Inactive,
    /// Binding: the row holds with equality, its dual within `[-nu, nu]` (`[0, nu]` for an
    /// inequality row).
    Active,
    /// Relaxed with `a_r d > b_r`: dual `+nu`.
    Above,
    /// Relaxed with `a_r d < b_r` (equality rows only): dual `-nu`.
    Below,
}

impl RowState {
    /// The fixed dual of a relaxed row as a multiple of `nu`; zero otherwise.
    fn relaxed_sign(self) -> f64 {
        match self {
            RowState::Above => 1.0,
            RowState::Below => -1.0,
            RowState::Inactive | RowState::Active => 0.0,
        }
    }
}

/// The predictions of the next plain and elastic solves.
pub(crate) struct Prediction {
    plain: Option<Vec<bool>>,
    elastic: Option<Vec<RowState>>,
}

/// The KKT matrix over all rows, its factorisation and the working set it was built for.
pub(crate) struct ActiveSetQp {
    n: usize,
    n_eq: usize,
    n_rows: usize,
    pattern: KktPattern,
    factor: Option<QDLDLFactorisation<f64>>,
    /// Whether `factor` holds the current `P`, `A` and `base`.
    fresh: bool,
    /// The working set of the factorisation.
    base: Vec<bool>,
    /// The current working set: `base` changed by the borders of `schur`.
    working: Vec<bool>,
    /// Rows of `A`, for the border columns.
    rows: RowIndex,
    /// The border of `factor` for `working`.
    schur: SchurComplement,
    /// Rows by which `working` may differ from `base` before a refactorisation.
    max_border_rows: usize,
    /// Back-solves that cost as much as one factorisation, from the factor's sparsity.
    solves_per_factorization: f64,
    /// The inertia control's `delta` sequence, if `P` may be indefinite.
    inertia: Option<Regularization>,
    /// `delta` added to the `P` block of `factor` beyond the caller's `P`.
    shift: f64,
    /// `delta` already added to the caller's `P` since its values last changed.
    committed: f64,
    /// The predicted active set for the next solve, if any.
    predicted: Option<Vec<bool>>,
    /// The predicted row states for the next elastic solve, if any.
    predicted_elastic: Option<Vec<RowState>>,
    rhs: Vec<f64>,
    x: Vec<f64>,
    residual: Vec<f64>,
    /// Factorisations performed.
    pub factorizations: usize,
    /// Working-set changes handled by the Schur complement instead of a factorisation.
    pub schur_updates: usize,
    /// Shifts of `P` made by the inertia control (each followed by a factorisation).
    pub inertia_corrections: usize,
    /// QPs solved.
    pub solves: usize,
}

impl ActiveSetQp {
    /// The KKT pattern for `P` (upper triangle, with its diagonal) and `A` with `n_eq`
    /// leading equality rows. A working set that differs from the factorised one in at
    /// most `max_border_rows` rows is solved through the Schur complement (0: every change
    /// refactorises).
    pub(crate) fn new(
        p: &CscMatrix<f64>,
        a: &CscMatrix<f64>,
        n_eq: usize,
        max_border_rows: usize,
    ) -> Self {
        let (n, n_rows) = (a.n, a.m);
        let rows = RowIndex::new(a);
        let pattern = KktPattern::new(p, a, &rows);
        let dim = n + n_rows;
        Self {
            n,
            n_eq,
            n_rows,
            pattern,
            factor: None,
            fresh: false,
            base: vec![false; n_rows],
            working: vec![false; n_rows],
            rows,
            schur: SchurComplement::default(),
            max_border_rows,
            solves_per_factorization: 0.0,
            inertia: None,
            shift: 0.0,
            committed: 0.0,
            predicted: None,
            predicted_elastic: None,
            rhs: vec![0.0; dim],
            x: vec![0.0; dim],
            residual: vec![0.0; dim],
            factorizations: 0,
            schur_updates: 0,
            inertia_corrections: 0,
            solves: 0,
        }
    }

    /// Turns on inertia control (see the module documentation) with the trial sequence of
    /// `regularization`.
    pub(crate) fn with_inertia_control(mut self, regularization: Regularization) -> Self {
        self.inertia = Some(regularization);
        self
    }

    /// With inertia control, the predicted active set and row states (the corrections of a
    /// failed solve change them), for [`ActiveSetQp::restore`]; `None` without.
    pub(crate) fn prediction(&self) -> Option<Prediction> {
        self.inertia.is_some().then(|| Prediction {
            plain: self.predicted.clone(),
            elastic: self.predicted_elastic.clone(),
        })
    }

    /// Sets the predicted active set and row states to `prediction`.
    pub(crate) fn restore(&mut self, prediction: Prediction) {
        self.predicted = prediction.plain;
        self.predicted_elastic = prediction.elastic;
    }

    /// Adds the shift of the last solve to the diagonal of `p` (the values of the `P` the
    /// solve was given), which the factorisation then holds exactly; returns the whole
    /// `delta` in `p` since its values last changed.
    pub(crate) fn commit_shift(&mut self, p: &mut [f64]) -> f64 {
        if self.shift != 0.0 {
            for (v, &diag) in p.iter_mut().zip(self.pattern.p_diagonal()) {
                if diag {
                    *v += self.shift;
                }
            }
            self.committed += self.shift;
            self.shift = 0.0;
        }
        self.committed
    }

    /// Back-solves with a factorised KKT matrix (refinement steps and border columns).
    pub(crate) fn back_solves(&self) -> usize {
        self.schur.back_solves
    }

    /// Zeroes the counters.
    pub(crate) fn reset_counts(&mut self) {
        self.factorizations = 0;
        self.schur_updates = 0;
        self.inertia_corrections = 0;
        self.solves = 0;
        self.schur.back_solves = 0;
    }

    /// `P` or `A` changed: the factorisation must be redone (and the inertia control
    /// starts its trial sequence for the new `P` at `delta = 0`).
    pub(crate) fn invalidate(&mut self) {
        self.fresh = false;
        self.shift = 0.0;
        self.committed = 0.0;
        if let Some(reg) = self.inertia.as_mut() {
            reg.restart();
        }
    }

    /// Forgets the predicted active set and row states (the next solve goes to the
    /// interior-point method).
    pub(crate) fn forget(&mut self) {
        self.predicted = None;
        self.predicted_elastic = None;
    }

    /// Predicts the active set of the next QP from a QP solution: the equality rows and
    /// the rows whose dual exceeds their slack.
    pub(crate) fn predict(&mut self, z: &[f64], s: &[f64]) {
        let n_eq = self.n_eq;
        let active = self.predicted.get_or_insert_with(|| vec![false; z.len()]);
        for (r, a) in active.iter_mut().enumerate() {
            *a = r < n_eq || z[r] > s[r];
        }
    }

    /// Predicts the active set of the next QP as the working set `rows` (equality rows
    /// always): a warm start from a previous solve.
    pub(crate) fn predict_rows(&mut self, rows: &[bool]) {
        let n_eq = self.n_eq;
        let active = self
            .predicted
            .get_or_insert_with(|| vec![false; rows.len()]);
        for (r, (a, &w)) in active.iter_mut().zip(rows).enumerate() {
            *a = r < n_eq || w;
        }
    }

    /// Predicts the active set of the next plain QP from an elastic solution: the equality
    /// rows and the rows it holds. A relaxed inequality row is left out: the linearisation
    /// could not hold it with the others, and with it the working set's equations tended to
    /// have no solution. Predicting relaxed rows too (as before) cost one_obstacle from the
    /// zero guess a warm QP and 18-21 interior-point iterations per solve at N = 180 and
    /// 190 (0.94 and 0.90 of the CPU time with this rule; the other cases the same).
    pub(crate) fn predict_from_elastic(&mut self) {
        if let Some(states) = self.predicted_elastic.as_ref() {
            let n_eq = self.n_eq;
            let rows = states.iter().enumerate();
            self.predicted = Some(
                rows.map(|(r, &s)| r < n_eq || s == RowState::Active)
                    .collect(),
            );
        }
    }

    /// Predicts the row states of the next elastic QP from an interior-point solution of
    /// the elastic QP: `z` and `s` the (unscaled) duals and slacks of the rows, and for each
    /// row its relaxation `t_up` (of `a_r d > b_r`) and `t_down` (of `a_r d < b_r`) with the
    /// duals `w_up`, `w_down` of their bounds `t >= 0`. A relaxation is predicted where it
    /// exceeds its bound's dual, an active row where its dual exceeds its slack.
    pub(crate) fn predict_elastic(
        &mut self,
        z: &[f64],
        s: &[f64],
        relaxations: impl Iterator<Item = ((f64, f64), (f64, f64))>,
    ) {
        let n_eq = self.n_eq;
        let states = self
            .predicted_elastic
            .get_or_insert_with(|| vec![RowState::Inactive; z.len()]);
        for (r, (state, ((t_up, w_up), (t_down, w_down)))) in
            states.iter_mut().zip(relaxations).enumerate()
        {
            *state = if t_up > w_up {
                RowState::Above
            } else if t_down > w_down {
                RowState::Below
            } else if r < n_eq || z[r] > s[r] {
                RowState::Active
            } else {
                RowState::Inactive
            };
        }
    }

    /// Solves the elastic QP with penalty `nu` (relaxing the rows marked in `relaxable`) on
    /// the predicted row states, correcting them up to `max_changes` times (the primal-dual
    /// active-set rule extended by the dual bound `nu`) and with at most
    /// [`ELASTIC_FACTORIZATIONS`] factorisations. On success `out` holds the step,
    /// the duals (`+-nu` on relaxed rows) and the slacks (zero on active and relaxed rows),
    /// and the final states become the next prediction. Returns false if no prediction
    /// exists or no state tried is optimal to `tol`.
    pub(crate) fn solve_elastic(
        &mut self,
        data: &QpData<'_>,
        (nu, relaxable): (f64, &[bool]),
        out: &mut QpSolution<'_>,
        max_changes: usize,
        tol: f64,
    ) -> bool {
        let Some(mut states) = self.predicted_elastic.take() else {
            return false;
        };
        let mut solved = false;
        let mut active = vec![false; self.n_rows];
        let mut tried = Tried::default();
        let factorizations = self.factorizations;
        for _ in 0..=max_changes {
            if !tried.first_visit(states.as_slice())
                || self.factorizations - factorizations >= ELASTIC_FACTORIZATIONS
            {
                break;
            }
            for (a, &state) in active.iter_mut().zip(&states) {
                *a = state == RowState::Active;
            }
            if !self.fresh || self.working != active {
                self.working.copy_from_slice(&active);
                if !self.prepare_tracked(data, &mut tried, states.as_slice()) {
                    break;
                }
            }
            if !self.solve_kkt(data, Some((&states, nu))) {
                break;
            }
            if self.check_elastic(data, (nu, relaxable), out, &mut states, tol) {
                solved = true;
                break;
            }
        }
        self.predicted_elastic = Some(states);
        self.finish(solved)
    }

    /// Solves the QP on the predicted active set, correcting it up to `max_changes` times
    /// (stopping early at a working set tried before: a cycle). Returns false (keeping the
    /// corrected prediction) if no working set tried satisfies the QP's optimality
    /// conditions to `tol`.
    pub(crate) fn solve(
        &mut self,
        data: &QpData<'_>,
        out: &mut QpSolution<'_>,
        max_changes: usize,
        tol: f64,
    ) -> bool {
        let Some(mut active) = self.predicted.take() else {
            return false;
        };
        let mut solved = false;
        let mut tried = Tried::default();
        for _ in 0..=max_changes {
            if !tried.first_visit(active.as_slice()) {
                break;
            }
            if !self.fresh || self.working != active {
                self.working.copy_from_slice(&active);
                if !self.prepare_tracked(data, &mut tried, active.as_slice()) {
                    break;
                }
            }
            if !self.solve_kkt(data, None) {
                break;
            }
            if self.check(data, out, &mut active, tol) {
                solved = true;
                break;
            }
        }
        self.predicted = Some(active);
        self.finish(solved)
    }

    /// Counts a solved QP; after a failure, drops a shift the caller's `P` does not hold.
    fn finish(&mut self, solved: bool) -> bool {
        if solved {
            self.solves += 1;
            if let Some(reg) = self.inertia.as_mut() {
                reg.accept();
            }
        } else if self.shift != 0.0 {
            self.shift = 0.0;
            self.fresh = false;
        }
        solved
    }

    /// [`ActiveSetQp::prepare`]; after a shift of `P` (another QP, whose working sets are
    /// all new) `tried` restarts from `key`, the current one.
    fn prepare_tracked<T: Hash + ?Sized>(
        &mut self,
        data: &QpData<'_>,
        tried: &mut Tried,
        key: &T,
    ) -> bool {
        let corrections = self.inertia_corrections;
        let prepared = self.prepare(data);
        if prepared && self.inertia_corrections != corrections {
            *tried = Tried::default();
            tried.first_visit(key);
        }
        prepared
    }

    /// Makes the working set solvable: through the Schur complement of the factorised one
    /// if it holds the current `P` and `A`, the border stays within `max_border_rows` rows
    /// and its new columns cost fewer back-solves than a factorisation; else (or if the
    /// Schur complement is singular) by a factorisation.
    fn prepare(&mut self, data: &QpData<'_>) -> bool {
        if self.fresh && self.max_border_rows > 0 {
            if let Some(factor) = self.factor.as_mut() {
                let changed = self
                    .base
                    .iter()
                    .zip(&self.working)
                    .filter(|(b, w)| b != w)
                    .count();
                let new_columns = self.schur.new_columns(&self.base, &self.working);
                if changed <= self.max_border_rows
                    && (new_columns as f64) < self.solves_per_factorization
                {
                    let mut base = Base {
                        factor,
                        working: &self.base,
                        a: data.a,
                        rows: &self.rows,
                    };
                    match self
                        .schur
                        .update(&mut base, &self.working, self.inertia.is_some())
                    {
                        Bordering::Ready => {
                            self.schur_updates += 1;
                            return true;
                        }
                        Bordering::WrongInertia => {
                            if !self.shift_up() {
                                return false;
                            }
                        }
                        Bordering::Singular => {}
                    }
                }
            }
        }
        self.factorize_controlled(data)
    }

    /// [`ActiveSetQp::factorize`], and with inertia control the shifts of `P` until the
    /// factorisation has the inertia `(n, m, 0)`. False if no factorisation succeeds (or
    /// the shift would pass `delta_max`).
    fn factorize_controlled(&mut self, data: &QpData<'_>) -> bool {
        loop {
            let factorized = self.factorize(data);
            if self.inertia.is_none() {
                return factorized;
            }
            let n = self.n;
            if factorized
                && self
                    .factor
                    .as_ref()
                    .is_some_and(|f| f.positive_inertia() == n)
            {
                return true;
            }
            // A failed factorisation of an indefinite matrix is retried shifted, too.
            if !self.shift_up() {
                self.fresh = false;
                return false;
            }
        }
    }

    /// The next `delta` of the inertia control's trial sequence into `shift`; false at
    /// its end.
    fn shift_up(&mut self) -> bool {
        let Some(delta) = self.inertia.as_mut().and_then(Regularization::next_trial) else {
            return false;
        };
        self.shift = delta - self.committed;
        self.fresh = false;
        self.inertia_corrections += 1;
        true
    }

    /// Writes the KKT values for the current working set and factorises.
    fn factorize(&mut self, data: &QpData<'_>) -> bool {
        self.schur.clear();
        self.base.copy_from_slice(&self.working);
        let working = &self.working;
        let pattern = &mut self.pattern;
        pattern.write_p(data.p, 1.0, STATIC_REG + self.shift);
        for (k, &v) in data.a.nzval.iter().enumerate() {
            let row = data.a.rowval[k];
            pattern.kkt.nzval[pattern.a_map[k]] = if working[row] { v } else { 0.0 };
        }
        for (r, &pos) in pattern.row_diag.iter().enumerate() {
            pattern.kkt.nzval[pos] = if working[r] { -STATIC_REG } else { -1.0 };
        }
        self.factorizations += 1;
        // Dynamic regularisation would force the pivots' signs, hiding the inertia.
        self.fresh = pattern.refactor(&mut self.factor, self.inertia.is_none());
        match self.factor.as_ref() {
            Some(factor) if self.fresh => {
                self.solves_per_factorization = crate::schur::solves_per_factorization(factor);
            }
            _ => {
                self.factor = None;
                self.fresh = false;
            }
        }
        self.fresh
    }

    /// Solves the unregularised KKT system of the working set by iterative refinement;
    /// the solution `(d, z)` is left in `self.x`. `relaxed` gives the row states and the
    /// penalty of an elastic QP, whose relaxed rows add `+-nu a_r` to the linear cost.
    /// False if it does not converge.
    fn solve_kkt(&mut self, data: &QpData<'_>, relaxed: Option<(&[RowState], f64)>) -> bool {
        if self.refine(data, relaxed) {
            return true;
        }
        // A bordered solve that does not converge is retried on a factorisation.
        self.schur.len() > 0 && self.factorize_controlled(data) && self.refine(data, relaxed)
    }

    /// The iterative refinement of [`ActiveSetQp::solve_kkt`] on the current factorisation
    /// and border.
    fn refine(&mut self, data: &QpData<'_>, relaxed: Option<(&[RowState], f64)>) -> bool {
        let Some(factor) = self.factor.as_mut() else {
            return false;
        };
        let mut base = Base {
            factor,
            working: &self.base,
            a: data.a,
            rows: &self.rows,
        };
        let n = self.n;
        for (t, &q) in self.rhs[..n].iter_mut().zip(data.q) {
            *t = -q;
        }
        if let Some((states, nu)) = relaxed {
            for (col, t) in self.rhs[..n].iter_mut().enumerate() {
                for k in data.a.colptr[col]..data.a.colptr[col + 1] {
                    *t -= nu * states[data.a.rowval[k]].relaxed_sign() * data.a.nzval[k];
                }
            }
        }
        for (r, t) in self.rhs[n..].iter_mut().enumerate() {
            *t = if self.working[r] { data.b[r] } else { 0.0 };
        }
        let scale = 1.0 + self.rhs.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        self.x.fill(0.0);
        self.residual.copy_from_slice(&self.rhs);
        let mut norm = f64::INFINITY;
        for _ in 0..MAX_REFINEMENT {
            self.schur.solve(&mut base, &mut self.residual);
            for (x, &dx) in self.x.iter_mut().zip(&self.residual) {
                *x += dx;
            }
            let change = max_abs(&self.residual[..n]);
            let system = (data, self.shift, self.working.as_slice());
            kkt_residual(system, &self.rhs, &self.x, &mut self.residual);
            norm = max_abs(&self.residual);
            let settled =
                norm <= SETTLED_TOL * scale && change <= SETTLED_CHANGE * max_abs(&self.x[..n]);
            if !norm.is_finite() || norm <= REFINEMENT_TOL * scale || settled {
                break;
            }
        }
        norm <= RESIDUAL_LIMIT * scale
    }

    /// Checks the QP's optimality conditions for the solution in `self.x`. If they hold,
    /// writes the solution to `out`; otherwise updates `active` by the primal-dual
    /// active-set rule.
    fn check(
        &self,
        data: &QpData<'_>,
        out: &mut QpSolution<'_>,
        active: &mut [bool],
        tol: f64,
    ) -> bool {
        let (n, n_eq) = (self.n, self.n_eq);
        let (d, z) = self.x.split_at(n);
        let primal_tol = row_slacks(data, d, out.s, tol);
        let dual_tol = tol * (1.0 + z.iter().fold(0.0_f64, |m, v| m.max(v.abs())));
        let joining = self.most_violated_coupling_row(out.s, primal_tol, |r| !self.working[r]);
        let mut optimal = true;
        for r in n_eq..self.n_rows {
            if self.working[r] && z[r] < -dual_tol {
                active[r] = false;
                optimal = false;
            } else if !self.working[r] && out.s[r] < -primal_tol {
                if self.rows.row(r).len() == 1 || -out.s[r] >= joining {
                    active[r] = true;
                }
                optimal = false;
            }
        }
        if !optimal {
            return false;
        }
        out.d.copy_from_slice(d);
        for (r, (&working, (z_out, s_out))) in self
            .working
            .iter()
            .zip(out.z.iter_mut().zip(out.s.iter_mut()))
            .enumerate()
        {
            if working {
                *z_out = if r < n_eq { z[r] } else { z[r].max(0.0) };
                *s_out = 0.0;
            } else {
                *z_out = 0.0;
                *s_out = s_out.max(0.0);
            }
        }
        true
    }
}

impl ActiveSetQp {
    /// The largest violation `-s_r` beyond `primal_tol` of the inequality rows `outside`
    /// the working set that couple variables (more than one entry; a bound row has one), or
    /// infinity if none is violated. Of these rows only the most violated joins the
    /// working set in a correction (of the plain or the elastic QP), while every violated
    /// bound row joins: bounds decouple
    /// (a joining bound fixes one variable), and the primal-dual rule adds them all at once
    /// well, but coupling rows joining together overshoot. The obstacle's rows at
    /// consecutive nodes all joined, every second one left with a negative multiplier, and
    /// the set narrowed by a few rows per correction towards the one or two that bind
    /// (one_obstacle from the zero guess: up to 39 corrections of a QP, 194 in 18 QPs at
    /// N = 180; with this rule 69, and 30 % less CPU time per NLP solve).
    fn most_violated_coupling_row(
        &self,
        s: &[f64],
        primal_tol: f64,
        outside: impl Fn(usize) -> bool,
    ) -> f64 {
        (self.n_eq..self.n_rows)
            .filter(|&r| outside(r) && s[r] < -primal_tol && self.rows.row(r).len() > 1)
            .map(|r| -s[r])
            .reduce(f64::max)
            .unwrap_or(f64::INFINITY)
    }

    /// The elastic counterpart of [`ActiveSetQp::check`]: an active relaxable row's dual
    /// must lie in `[-nu, nu]` (`[0, nu]` for an inequality row), a relaxed row must be violated in its
    /// direction, an inactive row must hold. Violations update `states`: a dual beyond
    /// `nu` relaxes the row, a negative inequality dual drops it, a relaxed row that holds
    /// and an inactive row that is violated become active.
    fn check_elastic(
        &self,
        data: &QpData<'_>,
        (nu, relaxable): (f64, &[bool]),
        out: &mut QpSolution<'_>,
        states: &mut [RowState],
        tol: f64,
    ) -> bool {
        let (n, n_eq) = (self.n, self.n_eq);
        let (d, z) = self.x.split_at(n);
        let primal_tol = row_slacks(data, d, out.s, tol);
        let dual_tol = tol * (1.0 + nu);
        let joining =
            self.most_violated_coupling_row(out.s, primal_tol, |r| states[r] == RowState::Inactive);
        let mut optimal = true;
        for (r, state) in states.iter_mut().enumerate() {
            let (zr, sr, soft) = (z[r], out.s[r], relaxable[r]);
            let next = match *state {
                RowState::Active if soft && zr > nu + dual_tol => RowState::Above,
                RowState::Active if soft && r < n_eq && zr < -nu - dual_tol => RowState::Below,
                RowState::Active if r >= n_eq && zr < -dual_tol => RowState::Inactive,
                RowState::Inactive if sr < -primal_tol => {
                    optimal = false;
                    if self.rows.row(r).len() == 1 || -sr >= joining {
                        RowState::Active
                    } else {
                        RowState::Inactive
                    }
                }
                RowState::Above if sr > primal_tol => RowState::Active,
                RowState::Below if sr < -primal_tol => RowState::Active,
                other => other,
            };
            if next != *state {
                *state = next;
                optimal = false;
            }
        }
        if !optimal {
            return false;
        }
        out.d.copy_from_slice(d);
        for (r, (state, (z_out, s_out))) in states
            .iter()
            .zip(out.z.iter_mut().zip(out.s.iter_mut()))
            .enumerate()
        {
            match state {
                RowState::Active => {
                    let bound = if relaxable[r] { nu } else { f64::INFINITY };
                    let lower = if r < n_eq { -bound } else { 0.0 };
                    *z_out = z[r].clamp(lower, bound);
                    *s_out = 0.0;
                }
                RowState::Above | RowState::Below => {
                    *z_out = nu * state.relaxed_sign();
                    *s_out = 0.0;
                }
                RowState::Inactive => {
                    *z_out = 0.0;
                    *s_out = s_out.max(0.0);
                }
            }
        }
        true
    }
}

/// The KKT matrix `[P, A'; A, diag]` over every row of `A`, with a fixed pattern: `P`'s
/// upper triangle (with its diagonal) in the first `n` columns, then per row `r` the
/// column `[a_r; diag_r]`. Values are written in place, so the symbolic analysis (AMD
/// ordering, elimination tree) of QDLDL is done once per pattern.
pub(crate) struct KktPattern {
    /// The matrix (upper triangle), values as last written.
    pub kkt: CscMatrix<f64>,
    /// Position in `kkt.nzval` of each entry of `P.nzval`.
    p_map: Vec<usize>,
    /// Whether each entry of `P.nzval` is on the diagonal.
    p_diag: Vec<bool>,
    /// Position in `kkt.nzval` of each entry of `A.nzval`.
    pub a_map: Vec<usize>,
    /// Position in `kkt.nzval` of the diagonal entry of each row.
    pub row_diag: Vec<usize>,
    /// All positions of `kkt.nzval`, for QDLDL's value update.
    all: Vec<usize>,
}

impl KktPattern {
    /// The pattern for `P` (upper triangle, with its diagonal) and `A` (`rows` its row
    /// index); all values zero.
    pub(crate) fn new(p: &CscMatrix<f64>, a: &CscMatrix<f64>, rows: &RowIndex) -> Self {
        let (n, n_rows) = (a.n, a.m);
        let dim = n + n_rows;
        let mut colptr = Vec::with_capacity(dim + 1);
        let mut rowval = Vec::with_capacity(p.rowval.len() + a.rowval.len() + n_rows);
        let mut p_map = vec![0; p.rowval.len()];
        let mut p_diag = vec![false; p.rowval.len()];
        colptr.push(0);
        for col in 0..n {
            for k in p.colptr[col]..p.colptr[col + 1] {
                p_map[k] = rowval.len();
                p_diag[k] = p.rowval[k] == col;
                rowval.push(p.rowval[k]);
            }
            colptr.push(rowval.len());
        }
        let mut a_map = vec![0; a.rowval.len()];
        let mut row_diag = vec![0; n_rows];
        for (r, diag) in row_diag.iter_mut().enumerate() {
            for &(col, k) in rows.row(r) {
                a_map[k] = rowval.len();
                rowval.push(col);
            }
            *diag = rowval.len();
            rowval.push(n + r);
            colptr.push(rowval.len());
        }
        let nnz = rowval.len();
        Self {
            kkt: CscMatrix::new(dim, dim, colptr, rowval, vec![0.0; nnz]),
            p_map,
            p_diag,
            a_map,
            row_diag,
            all: (0..nnz).collect(),
        }
    }

    /// Writes `scale P + diagonal I` into the `P` block.
    pub(crate) fn write_p(&mut self, p: &CscMatrix<f64>, scale: f64, diagonal: f64) {
        for (k, &v) in p.nzval.iter().enumerate() {
            let v = scale * v;
            self.kkt.nzval[self.p_map[k]] = if self.p_diag[k] { v + diagonal } else { v };
        }
    }

    /// Whether each entry of `P.nzval` is on the diagonal.
    pub(crate) fn p_diagonal(&self) -> &[bool] {
        &self.p_diag
    }

    /// Factorises the current values into `factor`: a numeric refactorisation if it holds
    /// one (same pattern), else a new factorisation with the signs `+` on the `P` block
    /// and `-` on the rows, dynamically regularised to them if `regularize`. False (and
    /// `factor` emptied) if the factorisation fails or has a non-finite pivot; a panic in
    /// QDLDL counts as a failure.
    pub(crate) fn refactor(
        &self,
        factor: &mut Option<QDLDLFactorisation<f64>>,
        regularize: bool,
    ) -> bool {
        if factor.is_some() {
            return refactor_guarded(factor, |f| f.update_values(&self.all, &self.kkt.nzval));
        }
        let outcome = catch_unwind(AssertUnwindSafe(|| {
            let n = self.kkt.n - self.row_diag.len();
            let mut signs = vec![1_i8; self.kkt.n];
            signs[n..].fill(-1);
            let settings = QDLDLSettings {
                Dsigns: Some(signs),
                regularize_enable: regularize,
                ..QDLDLSettings::default()
            };
            match QDLDLFactorisation::new(&self.kkt, Some(settings)) {
                Ok(f) => {
                    *factor = Some(f);
                    true
                }
                Err(_) => false,
            }
        }));
        settle(factor, matches!(outcome, Ok(true)))
    }

    /// Refactorises `factor` (which holds this pattern's factorisation) after changing
    /// only the row diagonal to `values`; as [`KktPattern::refactor`] otherwise.
    pub(crate) fn refactor_rows(
        &self,
        factor: &mut Option<QDLDLFactorisation<f64>>,
        values: &[f64],
    ) -> bool {
        refactor_guarded(factor, |f| f.update_values(&self.row_diag, values))
    }
}

/// A numeric refactorisation of `factor` after `update` wrote new values into it; a
/// missing factorisation, a failure, a non-finite pivot or a panic in QDLDL empties
/// `factor` and gives false.
fn refactor_guarded(
    factor: &mut Option<QDLDLFactorisation<f64>>,
    update: impl FnOnce(&mut QDLDLFactorisation<f64>),
) -> bool {
    let outcome = factor.as_mut().map(|f| {
        catch_unwind(AssertUnwindSafe(|| {
            update(f);
            f.refactor().is_ok()
        }))
    });
    settle(factor, matches!(outcome, Some(Ok(true))))
}

/// `ok` and a finite factorisation; otherwise `factor` is emptied.
fn settle(factor: &mut Option<QDLDLFactorisation<f64>>, ok: bool) -> bool {
    let ok = ok
        && factor
            .as_ref()
            .is_some_and(|f| f.D.iter().all(|v| v.is_finite()));
    if !ok {
        *factor = None;
    }
    ok
}

/// The largest magnitude in `v`.
fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0_f64, |m, x| m.max(x.abs()))
}

/// Writes the rows' slacks `s = b - A d` into `s` and returns the primal tolerance
/// `tol (1 + |b|_inf)` that [`ActiveSetQp::check`] and its elastic counterpart test them
/// against.
fn row_slacks(data: &QpData<'_>, d: &[f64], s: &mut [f64], tol: f64) -> f64 {
    s.copy_from_slice(data.b);
    for (col, &d_col) in d.iter().enumerate() {
        for k in data.a.colptr[col]..data.a.colptr[col + 1] {
            s[data.a.rowval[k]] -= data.a.nzval[k] * d_col;
        }
    }
    tol * (1.0 + data.b.iter().fold(0.0_f64, |m, v| m.max(v.abs())))
}

/// `residual = rhs - K x` for the unregularised KKT matrix of the working set (rows
/// outside it: `z_r = 0`) with `P + shift I`.
fn kkt_residual(
    (data, shift, working): (&QpData<'_>, f64, &[bool]),
    rhs: &[f64],
    x: &[f64],
    residual: &mut [f64],
) {
    let n = data.p.n;
    let (d, z) = x.split_at(n);
    residual.copy_from_slice(rhs);
    let (r_d, r_z) = residual.split_at_mut(n);
    for (r, &di) in r_d.iter_mut().zip(d) {
        *r -= shift * di;
    }
    let p = data.p;
    for col in 0..n {
        for k in p.colptr[col]..p.colptr[col + 1] {
            let row = p.rowval[k];
            let v = p.nzval[k];
            r_d[row] -= v * d[col];
            if row != col {
                r_d[col] -= v * d[row];
            }
        }
    }
    let a = data.a;
    for col in 0..n {
        for k in a.colptr[col]..a.colptr[col + 1] {
            let row = a.rowval[k];
            if working[row] {
                let v = a.nzval[k];
                r_d[col] -= v * z[row];
                r_z[row] -= v * d[col];
            }
        }
    }
    for (r, (res, &zr)) in r_z.iter_mut().zip(z).enumerate() {
        if !working[r] {
            *res = zr;
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use clarabel::solver::{
        DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
    };

    /// A deterministic generator of numbers in [-1, 1).
    pub(crate) struct Lcg(pub u64);
    impl Lcg {
        pub(crate) fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        }
    }

    /// A random convex QP: `P = M'M + 0.1 I` (dense upper triangle), `n_eq` equality
    /// rows and `n_ineq` inequality rows, feasible at a random point with half of the
    /// inequalities tight there.
    #[derive(Clone)]
    pub(crate) struct RandomQp {
        pub p: CscMatrix<f64>,
        pub a: CscMatrix<f64>,
        pub q: Vec<f64>,
        pub b: Vec<f64>,
        pub n_eq: usize,
    }

    pub(crate) fn dense_csc(
        rows: usize,
        cols: usize,
        value: impl Fn(usize, usize) -> Option<f64>,
    ) -> CscMatrix<f64> {
        let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
        for c in 0..cols {
            for r in 0..rows {
                if let Some(v) = value(r, c) {
                    rowval.push(r);
                    nzval.push(v);
                }
            }
            colptr.push(rowval.len());
        }
        CscMatrix::new(rows, cols, colptr, rowval, nzval)
    }

    pub(crate) fn random_qp(seed: u64, n: usize, n_eq: usize, n_ineq: usize) -> RandomQp {
        let mut rng = Lcg(seed);
        let m: Vec<Vec<f64>> = (0..n)
            .map(|_| (0..n).map(|_| rng.next()).collect())
            .collect();
        let p = dense_csc(n, n, |r, c| {
            (r <= c).then(|| {
                (0..n).map(|k| m[k][r] * m[k][c]).sum::<f64>() + if r == c { 0.1 } else { 0.0 }
            })
        });
        let rows = n_eq + n_ineq;
        let a_rows: Vec<Vec<f64>> = (0..rows)
            .map(|_| (0..n).map(|_| rng.next()).collect())
            .collect();
        let a = dense_csc(rows, n, |r, c| Some(a_rows[r][c]));
        let x0: Vec<f64> = (0..n).map(|_| rng.next()).collect();
        let b = (0..rows)
            .map(|r| {
                let ax: f64 = (0..n).map(|c| a_rows[r][c] * x0[c]).sum();
                if r < n_eq || r % 2 == 0 {
                    ax
                } else {
                    ax + rng.next().abs()
                }
            })
            .collect();
        let q = (0..n).map(|_| 3.0 * rng.next()).collect();
        RandomQp { p, a, q, b, n_eq }
    }

    /// Clarabel's solution `(d, z, s)`.
    pub(crate) fn clarabel(qp: &RandomQp) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let rows = qp.a.m;
        let cones = [
            SupportedConeT::ZeroConeT(qp.n_eq),
            SupportedConeT::NonnegativeConeT(rows - qp.n_eq),
        ];
        let settings = DefaultSettings {
            verbose: false,
            tol_gap_abs: 1e-10,
            tol_gap_rel: 1e-10,
            tol_feas: 1e-10,
            ..DefaultSettings::default()
        };
        let mut solver = DefaultSolver::new(&qp.p, &qp.q, &qp.a, &qp.b, &cones, settings).unwrap();
        solver.solve();
        assert_eq!(solver.solution.status, SolverStatus::Solved);
        let sol = &solver.solution;
        (sol.x.clone(), sol.z.clone(), sol.s.clone())
    }

    /// A solution `(d, z, s)`.
    type Primal = (Vec<f64>, Vec<f64>, Vec<f64>);

    fn solve_from(qp: &RandomQp, prediction: &[bool], max_changes: usize) -> Option<Primal> {
        solve_counted(qp, prediction, max_changes, 40).0
    }

    /// [`solve_from`] with `max_border_rows`, and the solver's factorisation and
    /// Schur-update counts.
    fn solve_counted(
        qp: &RandomQp,
        prediction: &[bool],
        max_changes: usize,
        max_border_rows: usize,
    ) -> (Option<Primal>, usize, usize) {
        let (n, rows) = (qp.a.n, qp.a.m);
        let mut active_set = ActiveSetQp::new(&qp.p, &qp.a, qp.n_eq, max_border_rows);
        active_set.predicted = Some(prediction.to_vec());
        let (mut d, mut z, mut s) = (vec![0.0; n], vec![0.0; rows], vec![0.0; rows]);
        let data = data_of(qp);
        let mut out = QpSolution {
            d: &mut d,
            z: &mut z,
            s: &mut s,
        };
        let solved = active_set.solve(&data, &mut out, max_changes, 1e-9);
        (
            solved.then_some((d, z, s)),
            active_set.factorizations,
            active_set.schur_updates,
        )
    }

    pub(crate) fn data_of(qp: &RandomQp) -> QpData<'_> {
        QpData {
            p: &qp.p,
            a: &qp.a,
            q: &qp.q,
            b: &qp.b,
        }
    }

    /// The QP's cost gradient `Pd + q`.
    pub(crate) fn gradient(qp: &RandomQp, d: &[f64]) -> Vec<f64> {
        let mut grad = qp.q.clone();
        for col in 0..qp.p.n {
            for k in qp.p.colptr[col]..qp.p.colptr[col + 1] {
                let (row, v) = (qp.p.rowval[k], qp.p.nzval[k]);
                grad[row] += v * d[col];
                if row != col {
                    grad[col] += v * d[row];
                }
            }
        }
        grad
    }

    /// The largest violation of the QP's KKT conditions by `(d, z, s)`: stationarity
    /// `Pd + q + A'z = 0`, `Ad + s = b`, cone membership and complementarity.
    pub(crate) fn kkt_violation(qp: &RandomQp, d: &[f64], z: &[f64], s: &[f64]) -> f64 {
        let mut stat = gradient(qp, d);
        let mut prim: Vec<f64> = s.iter().zip(&qp.b).map(|(s, b)| s - b).collect();
        for col in 0..qp.p.n {
            for k in qp.a.colptr[col]..qp.a.colptr[col + 1] {
                let (row, v) = (qp.a.rowval[k], qp.a.nzval[k]);
                stat[col] += v * z[row];
                prim[row] += v * d[col];
            }
        }
        let mut worst = stat
            .iter()
            .chain(&prim)
            .fold(0.0_f64, |m, v| m.max(v.abs()));
        for r in 0..qp.a.m {
            if r < qp.n_eq {
                worst = worst.max(s[r].abs());
            } else {
                worst = worst.max((-z[r]).max(-s[r]).max((z[r] * s[r]).abs()));
            }
        }
        worst
    }

    pub(crate) fn max_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
    }

    /// A QP whose step is tiny against its gradient (near an SQP solution, where the
    /// gradient is balanced by the multipliers): refinement stops on the residual relative
    /// to the gradient only once the step itself has settled, so the step keeps its
    /// relative accuracy. The exact solution `(d, z)` is built in: `b = A d`,
    /// `q = -(P d + A'z)`.
    #[test]
    fn tiny_steps_keep_their_relative_accuracy() {
        for seed in 0..10 {
            for size in [1e-4, 1e-7, 1e-10] {
                let mut qp = random_qp(seed, 12, 5, 0);
                let mut rng = Lcg(100 + seed);
                let d: Vec<f64> = (0..12).map(|_| size * rng.next()).collect();
                let z: Vec<f64> = (0..5).map(|_| 0.05 * rng.next()).collect();
                let mut b = vec![0.0; 5];
                let mut q = gradient(
                    &RandomQp {
                        q: vec![0.0; 12],
                        ..qp.clone()
                    },
                    &d,
                );
                for col in 0..12 {
                    for k in qp.a.colptr[col]..qp.a.colptr[col + 1] {
                        let (row, v) = (qp.a.rowval[k], qp.a.nzval[k]);
                        b[row] += v * d[col];
                        q[col] += v * z[row];
                    }
                }
                qp.b = b;
                qp.q = q.iter().map(|v| -v).collect();
                let (d2, z2, _) = solve_from(&qp, &[true; 5], 0).expect("an equality QP");
                let scale = max_abs(&d);
                assert!(
                    max_diff(&d, &d2) <= 1e-6 * scale,
                    "seed {seed}, |d| {size}: error {} against {scale}",
                    max_diff(&d, &d2)
                );
                assert!(max_diff(&z, &z2) <= 1e-9, "seed {seed}, |d| {size}");
            }
        }
    }

    #[test]
    fn the_correct_active_set_gives_the_clarabel_solution() {
        for seed in 0..20 {
            let qp = random_qp(seed, 12, 3, 10);
            let (d, z, s) = clarabel(&qp);
            let active: Vec<bool> = (0..qp.a.m).map(|r| r < qp.n_eq || z[r] > s[r]).collect();
            let (d2, z2, s2) = solve_from(&qp, &active, 0).expect("the optimal active set");
            let violation = kkt_violation(&qp, &d2, &z2, &s2);
            // Refinement may stop at SETTLED_TOL relative to 1 + |rhs| (data of order 1).
            assert!(
                violation < 10.0 * SETTLED_TOL,
                "seed {seed}: KKT violated by {violation}"
            );
            assert!(
                max_diff(&d, &d2) < 1e-6,
                "seed {seed}: d differs from Clarabel"
            );
            assert!(
                max_diff(&z, &z2) < 1e-6,
                "seed {seed}: z differs from Clarabel"
            );
        }
    }

    #[test]
    fn dependent_active_rows_are_solved_to_the_clarabel_solution() {
        // Row 5 is a copy of row 4, which holds with equality at the random feasible
        // point: where row 4 binds, the active rows are linearly dependent (LICQ fails)
        // and the multipliers are not unique, the step is.
        let (mut degenerate, mut solved) = (0, 0);
        for seed in 0..40 {
            let mut qp = random_qp(900 + seed, 12, 3, 10);
            let (first, second) = (4, 5);
            for col in 0..qp.a.n {
                let k = qp.a.colptr[col];
                qp.a.nzval[k + second] = qp.a.nzval[k + first];
            }
            qp.b[second] = qp.b[first];
            let (d, z, s) = clarabel(&qp);
            let active: Vec<bool> = (0..qp.a.m).map(|r| r < qp.n_eq || z[r] > s[r]).collect();
            if !(active[first] && active[second]) {
                continue;
            }
            degenerate += 1;
            let (found, _, _) = solve_counted(&qp, &active, 15, 40);
            if let Some((d2, z2, s2)) = found {
                let violation = kkt_violation(&qp, &d2, &z2, &s2);
                assert!(violation < 1e-8, "seed {seed}: KKT violated by {violation}");
                assert!(max_diff(&d, &d2) < 1e-6, "seed {seed}: step differs");
                // Only the twins' total multiplier is determined.
                let (total, total2) = (z[first] + z[second], z2[first] + z2[second]);
                assert!(
                    (total - total2).abs() < 1e-6 * (1.0 + total.abs()),
                    "seed {seed}"
                );
                solved += 1;
            }
        }
        assert!(
            degenerate >= 5 && solved == degenerate,
            "{degenerate} degenerate, {solved} solved"
        );
    }

    #[test]
    fn a_wrong_prediction_is_rejected_without_corrections_and_repaired_with_them() {
        let mut repaired = 0;
        for seed in 0..20 {
            let qp = random_qp(100 + seed, 12, 3, 10);
            let (d, _, s) = clarabel(&qp);
            let equalities_only: Vec<bool> = (0..qp.a.m).map(|r| r < qp.n_eq).collect();
            let binding = s[qp.n_eq..].iter().any(|&v| v < 1e-9);
            if binding {
                assert!(
                    solve_from(&qp, &equalities_only, 0).is_none(),
                    "seed {seed}"
                );
            }
            if let Some((d2, _, _)) = solve_from(&qp, &equalities_only, 20) {
                assert!(
                    max_diff(&d, &d2) < 1e-8,
                    "seed {seed}: repaired step differs"
                );
                repaired += 1;
            }
        }
        assert!(
            repaired >= 10,
            "the active-set rule repaired only {repaired} of 20"
        );
    }

    /// The elastic QP of `qp` with penalty `nu` in Clarabel form: variables `(d, t)`, one
    /// slack per inequality row (`a d - t <= b`) and two per equality row
    /// (`a d + t_down - t_up = b`), rows `t >= 0` appended, and its row states derived by
    /// [`ActiveSetQp::predict_elastic`] from Clarabel's solution.
    pub(crate) fn clarabel_elastic(qp: &RandomQp, nu: f64) -> (Vec<f64>, Vec<RowState>) {
        let (n, rows) = (qp.a.n, qp.a.m);
        let mut slacks = Vec::new();
        for r in (0..rows).filter(|&r| relaxable(qp, r)) {
            if r < qp.n_eq {
                slacks.push((r, 1.0));
            }
            slacks.push((r, -1.0));
        }
        let n_t = slacks.len();
        let mut p_colptr = qp.p.colptr.clone();
        p_colptr.resize(n + n_t + 1, qp.p.nzval.len());
        let p = CscMatrix::new(
            n + n_t,
            n + n_t,
            p_colptr,
            qp.p.rowval.clone(),
            qp.p.nzval.clone(),
        );
        let (mut colptr, mut rowval, mut nzval) =
            (qp.a.colptr.clone(), qp.a.rowval.clone(), qp.a.nzval.clone());
        for (k, &(row, coef)) in slacks.iter().enumerate() {
            rowval.extend([row, rows + k]);
            nzval.extend([coef, -1.0]);
            colptr.push(rowval.len());
        }
        let a = CscMatrix::new(rows + n_t, n + n_t, colptr, rowval, nzval);
        let mut q = qp.q.clone();
        q.resize(n + n_t, nu);
        let mut b = qp.b.clone();
        b.resize(rows + n_t, 0.0);
        let cones = [
            SupportedConeT::ZeroConeT(qp.n_eq),
            SupportedConeT::NonnegativeConeT(rows + n_t - qp.n_eq),
        ];
        let settings = DefaultSettings {
            verbose: false,
            tol_gap_abs: 1e-11,
            tol_gap_rel: 1e-11,
            tol_feas: 1e-11,
            ..DefaultSettings::default()
        };
        let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings).unwrap();
        solver.solve();
        assert_eq!(solver.solution.status, SolverStatus::Solved);
        let sol = &solver.solution;
        let mut relaxations = vec![((0.0, 0.0), (0.0, 0.0)); rows];
        for (k, &(row, coef)) in slacks.iter().enumerate() {
            let pair = (sol.x[n + k], sol.z[rows + k]);
            if coef < 0.0 {
                relaxations[row].0 = pair;
            } else {
                relaxations[row].1 = pair;
            }
        }
        let mut active_set = ActiveSetQp::new(&qp.p, &qp.a, qp.n_eq, 40);
        active_set.predict_elastic(&sol.z[..rows], &sol.s[..rows], relaxations.into_iter());
        let states = active_set.predicted_elastic.take().unwrap();
        (sol.x[..n].to_vec(), states)
    }

    /// Whether row `r` of the test QPs has slacks: all but every fourth inequality row
    /// (hard rows, like the variable bounds of the SQP).
    pub(crate) fn relaxable(qp: &RandomQp, r: usize) -> bool {
        r < qp.n_eq || !r.is_multiple_of(4)
    }

    /// A random QP whose constraints are inconsistent: more equality rows than variables
    /// are too many to hold at once, so the elastic QP relaxes some of them. The hard rows
    /// keep the feasible point of [`random_qp`].
    pub(crate) fn random_infeasible_qp(seed: u64) -> RandomQp {
        let mut qp = random_qp(seed, 8, 10, 10);
        let mut rng = Lcg(seed + 7);
        for r in 0..qp.a.m {
            if relaxable(&qp, r) {
                qp.b[r] += 0.5 * rng.next();
            }
        }
        qp
    }

    /// An elastic solution `(d, z)`.
    type Elastic = (Vec<f64>, Vec<f64>);

    fn solve_elastic_from(
        qp: &RandomQp,
        nu: f64,
        states: &[RowState],
        max_changes: usize,
    ) -> Option<Elastic> {
        solve_elastic_counted(qp, nu, states, max_changes, 40).0
    }

    /// [`solve_elastic_from`] with `max_border_rows`, and the solver's Schur-update count.
    fn solve_elastic_counted(
        qp: &RandomQp,
        nu: f64,
        states: &[RowState],
        max_changes: usize,
        max_border_rows: usize,
    ) -> (Option<Elastic>, usize) {
        let (n, rows) = (qp.a.n, qp.a.m);
        let mut active_set = ActiveSetQp::new(&qp.p, &qp.a, qp.n_eq, max_border_rows);
        active_set.predicted_elastic = Some(states.to_vec());
        let (mut d, mut z, mut s) = (vec![0.0; n], vec![0.0; rows], vec![0.0; rows]);
        let data = data_of(qp);
        let mut out = QpSolution {
            d: &mut d,
            z: &mut z,
            s: &mut s,
        };
        let soft: Vec<bool> = (0..rows).map(|r| relaxable(qp, r)).collect();
        let solved = active_set.solve_elastic(&data, (nu, &soft), &mut out, max_changes, 1e-10);
        (solved.then_some((d, z)), active_set.schur_updates)
    }

    /// The stationarity residual `Pd + q + A'z` and the rows' values `A d - b`.
    pub(crate) fn stationarity_and_rows(
        qp: &RandomQp,
        d: &[f64],
        z: &[f64],
    ) -> (Vec<f64>, Vec<f64>) {
        let mut stat = gradient(qp, d);
        let mut v: Vec<f64> = qp.b.iter().map(|b| -b).collect();
        for col in 0..qp.p.n {
            for k in qp.a.colptr[col]..qp.a.colptr[col + 1] {
                let (row, a) = (qp.a.rowval[k], qp.a.nzval[k]);
                stat[col] += a * z[row];
                v[row] += a * d[col];
            }
        }
        (stat, v)
    }

    /// The largest violation of the optimality conditions of
    /// `min 1/2 d'Pd + q'd + nu (sum_ineq max(0, v_r) + sum_eq |v_r|)` over the relaxable
    /// rows, `v = A d - b`, subject to the hard rows `v_r <= 0`, by `(d, z)`: stationarity
    /// `Pd + q + A'z = 0`, `z` in `[0, nu]` (`[-nu, nu]` on equality rows; `z >= 0` and
    /// `v <= 0` on hard rows), `z = +-nu` where a relaxable row is violated and `z = 0`
    /// where an inequality holds strictly.
    pub(crate) fn l1_violation(qp: &RandomQp, nu: f64, d: &[f64], z: &[f64]) -> f64 {
        let (stat, v) = stationarity_and_rows(qp, d, z);
        let mut worst = stat.iter().fold(0.0_f64, |m, s| m.max(s.abs()));
        for r in 0..qp.a.m {
            if !relaxable(qp, r) {
                worst = worst.max(-z[r]).max(v[r]);
                if v[r] < -1e-9 {
                    worst = worst.max(z[r].abs());
                }
                continue;
            }
            let lower = if r < qp.n_eq { -nu } else { 0.0 };
            worst = worst.max(lower - z[r]).max(z[r] - nu);
            if v[r] > 1e-9 {
                worst = worst.max((nu - z[r]).abs());
            } else if v[r] < -1e-9 {
                let expected = if r < qp.n_eq { -nu } else { 0.0 };
                worst = worst.max((z[r] - expected).abs());
            }
        }
        worst
    }

    #[test]
    fn the_elastic_states_of_the_clarabel_solution_give_its_step() {
        let mut relaxed = 0;
        for seed in 0..20 {
            let qp = random_infeasible_qp(200 + seed);
            let nu = 2.0;
            let (d, states) = clarabel_elastic(&qp, nu);
            relaxed += states
                .iter()
                .filter(|s| matches!(s, RowState::Above | RowState::Below))
                .count();
            let (d2, z2) = solve_elastic_from(&qp, nu, &states, 0).expect("the optimal states");
            let violation = l1_violation(&qp, nu, &d2, &z2);
            assert!(
                violation < 1e-9,
                "seed {seed}: optimality violated by {violation}"
            );
            assert!(
                max_diff(&d, &d2) < 1e-6,
                "seed {seed}: d differs from Clarabel"
            );
        }
        assert!(
            relaxed >= 20,
            "only {relaxed} relaxed rows: the QPs are not elastic"
        );
    }

    #[test]
    fn wrong_elastic_states_are_repaired_by_corrections() {
        let mut repaired = 0;
        for seed in 0..20 {
            let qp = random_infeasible_qp(300 + seed);
            let nu = 2.0;
            let (d, states) = clarabel_elastic(&qp, nu);
            // The states of a neighbouring QP: the same matrices, other right-hand sides.
            let mut other = random_infeasible_qp(300 + seed);
            let mut rng = Lcg(seed);
            for b in other.b.iter_mut() {
                *b += 0.05 * rng.next();
            }
            let (_, other_states) = clarabel_elastic(&other, nu);
            if let Some((d2, z2)) = solve_elastic_from(&qp, nu, &other_states, 15) {
                assert!(l1_violation(&qp, nu, &d2, &z2) < 1e-9, "seed {seed}");
                assert!(
                    max_diff(&d, &d2) < 1e-6,
                    "seed {seed}: repaired step differs"
                );
                repaired += usize::from(other_states != states);
            }
        }
        assert!(
            repaired >= 5,
            "corrections repaired only {repaired} of 20 predictions"
        );
    }

    #[test]
    fn an_elastic_solve_stops_at_its_factorisation_budget() {
        let (mut at_budget, mut solved) = (0, 0);
        for seed in 0..20 {
            let qp = random_infeasible_qp(800 + seed);
            let (n, rows) = (qp.a.n, qp.a.m);
            // Every correction refactorises (no Schur updates), from the optimal states of a
            // QP with other right-hand sides: far from this one's.
            let mut active_set = ActiveSetQp::new(&qp.p, &qp.a, qp.n_eq, 0);
            let mut other = random_infeasible_qp(800 + seed);
            let mut rng = Lcg(seed);
            for b in other.b.iter_mut() {
                *b += 0.5 * rng.next();
            }
            active_set.predicted_elastic = Some(clarabel_elastic(&other, 2.0).1);
            let (mut d, mut z, mut s) = (vec![0.0; n], vec![0.0; rows], vec![0.0; rows]);
            let mut out = QpSolution {
                d: &mut d,
                z: &mut z,
                s: &mut s,
            };
            let soft: Vec<bool> = (0..rows).map(|r| relaxable(&qp, r)).collect();
            let ok = active_set.solve_elastic(&data_of(&qp), (2.0, &soft), &mut out, 100, 1e-10);
            assert!(
                active_set.factorizations <= ELASTIC_FACTORIZATIONS,
                "seed {seed}"
            );
            if ok {
                assert!(l1_violation(&qp, 2.0, &d, &z) < 1e-9, "seed {seed}");
                solved += 1;
            } else {
                at_budget += usize::from(active_set.factorizations == ELASTIC_FACTORIZATIONS);
            }
        }
        assert!(
            solved >= 1 && at_budget >= 1,
            "{solved} solved, {at_budget} at the budget"
        );
    }

    /// The solution `(d, z)` of the KKT system of `working` on `active_set`, reached from
    /// its current factorisation (a Schur update if it allows one).
    fn kkt_solution(
        active_set: &mut ActiveSetQp,
        data: &QpData<'_>,
        working: &[bool],
    ) -> Option<Vec<f64>> {
        active_set.working.copy_from_slice(working);
        (active_set.prepare(data) && active_set.solve_kkt(data, None)).then(|| active_set.x.clone())
    }

    /// The largest residual of the equality-constrained QP of `working` at `x = (d, z)`:
    /// `Pd + q + A_W' z_W = 0`, `a_r d = b_r` on `W`, `z_r = 0` outside.
    fn working_set_violation(qp: &RandomQp, working: &[bool], x: &[f64]) -> f64 {
        let n = qp.a.n;
        let (d, z) = x.split_at(n);
        let mut stat = gradient(qp, d);
        let mut rows: Vec<f64> = qp.b.iter().map(|b| -b).collect();
        for col in 0..n {
            for k in qp.a.colptr[col]..qp.a.colptr[col + 1] {
                let (row, v) = (qp.a.rowval[k], qp.a.nzval[k]);
                if working[row] {
                    stat[col] += v * z[row];
                    rows[row] += v * d[col];
                }
            }
        }
        let mut worst = stat.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        for (r, &w) in working.iter().enumerate() {
            worst = worst.max(if w { rows[r].abs() } else { z[r].abs() });
        }
        worst
    }

    /// `working` with one to three random inequality rows toggled, at most `limit` rows
    /// in all.
    fn toggle_rows(qp: &RandomQp, rng: &mut Lcg, working: &[bool], limit: usize) -> Vec<bool> {
        let mut next = working.to_vec();
        let n_ineq = qp.a.m - qp.n_eq;
        let toggles = 1 + (rng.next().abs() * 3.0) as usize;
        for _ in 0..toggles {
            let r = qp.n_eq + ((rng.next().abs() * n_ineq as f64) as usize).min(n_ineq - 1);
            let count = next.iter().filter(|&&w| w).count();
            if next[r] || count < limit {
                next[r] = !next[r];
            }
        }
        next
    }

    #[test]
    fn schur_updates_give_the_fresh_factorisations_solution() {
        let mut updates = 0;
        for seed in 0..20 {
            let qp = random_qp(400 + seed, 12, 3, 10);
            let data = data_of(&qp);
            let mut rng = Lcg(seed);
            let mut bordered = ActiveSetQp::new(&qp.p, &qp.a, qp.n_eq, 40);
            // A sequence of working sets from one factorisation: rows join and leave, some
            // return to the factorised set (their border columns are dropped or reused).
            let mut working: Vec<bool> = (0..qp.a.m).map(|r| r < qp.n_eq + 3).collect();
            kkt_solution(&mut bordered, &data, &working).expect("the first working set");
            for step in 0..6 {
                working = toggle_rows(&qp, &mut rng, &working, 10);
                let x = kkt_solution(&mut bordered, &data, &working).expect("a Schur solve");
                let mut fresh = ActiveSetQp::new(&qp.p, &qp.a, qp.n_eq, 0);
                let x0 = kkt_solution(&mut fresh, &data, &working).expect("a factorisation");
                let violation = working_set_violation(&qp, &working, &x);
                assert!(violation < 1e-10, "seed {seed}, step {step}: {violation}");
                let diff = max_diff(&x, &x0);
                assert!(diff < 1e-9, "seed {seed}, step {step}: differs by {diff}");
            }
            assert_eq!(bordered.factorizations, 1, "seed {seed}: refactorised");
            updates += bordered.schur_updates;
        }
        assert!(updates >= 100, "only {updates} Schur updates");
    }

    #[test]
    fn corrections_through_the_schur_complement_match_refactorisations() {
        let (mut updates, mut solved) = (0, 0);
        for seed in 0..20 {
            let qp = random_qp(500 + seed, 12, 3, 10);
            let equalities_only: Vec<bool> = (0..qp.a.m).map(|r| r < qp.n_eq).collect();
            let (with, with_factorizations, schur_updates) =
                solve_counted(&qp, &equalities_only, 20, 40);
            let (without, factorizations, none) = solve_counted(&qp, &equalities_only, 20, 0);
            assert_eq!(none, 0);
            assert_eq!(with.is_some(), without.is_some(), "seed {seed}");
            if let (Some((d, z, s)), Some((d0, z0, _))) = (with, without) {
                assert!(kkt_violation(&qp, &d, &z, &s) < 1e-9, "seed {seed}");
                assert!(max_diff(&d, &d0) < 1e-9, "seed {seed}: steps differ");
                assert!(max_diff(&z, &z0) < 1e-9, "seed {seed}: multipliers differ");
                // Each correction is a Schur update or a factorisation, never both.
                assert_eq!(with_factorizations + schur_updates, factorizations);
                solved += 1;
                updates += schur_updates;
            }
        }
        assert!(
            solved >= 10 && updates >= 10,
            "{solved} solved, {updates} updates"
        );

        let mut elastic_updates = 0;
        for seed in 0..20 {
            let qp = random_infeasible_qp(600 + seed);
            let mut other = random_infeasible_qp(600 + seed);
            let mut rng = Lcg(seed);
            for b in other.b.iter_mut() {
                *b += 0.05 * rng.next();
            }
            let (_, states) = clarabel_elastic(&other, 2.0);
            let (with, schur_updates) = solve_elastic_counted(&qp, 2.0, &states, 15, 40);
            let (without, _) = solve_elastic_counted(&qp, 2.0, &states, 15, 0);
            assert_eq!(with.is_some(), without.is_some(), "seed {seed}");
            if let (Some((d, z)), Some((d0, z0))) = (with, without) {
                assert!(l1_violation(&qp, 2.0, &d, &z) < 1e-9, "seed {seed}");
                assert!(
                    max_diff(&d, &d0) < 1e-9,
                    "seed {seed}: elastic steps differ"
                );
                assert!(
                    max_diff(&z, &z0) < 1e-9,
                    "seed {seed}: elastic duals differ"
                );
                elastic_updates += schur_updates;
            }
        }
        assert!(
            elastic_updates >= 5,
            "only {elastic_updates} elastic Schur updates"
        );
    }

    /// A string of `n` heights `x` pulled to zero and smoothed by `w (x_(k+1) - x_k)^2`,
    /// held above a bump by rows coupling neighbours: `(x_k + x_(k+1)) / 2 >= h_k`, as in
    /// `A x + s = b` with `-(x_k + x_(k+1)) / 2 + s = -h_k`; and the bounds `x_k <= 2`.
    fn string_over_a_bump(n: usize) -> RandomQp {
        let w = 50.0;
        let p = dense_csc(n, n, |r, c| match c.checked_sub(r) {
            Some(0) => Some(1.0 + w * if r == 0 || r == n - 1 { 1.0 } else { 2.0 }),
            Some(1) => Some(-w),
            _ => None,
        });
        let m = n - 1;
        let a = dense_csc(m + n, n, |r, c| {
            if r < m {
                (c == r || c == r + 1).then_some(-0.5)
            } else {
                (c == r - m).then_some(1.0)
            }
        });
        let centre = m as f64 / 2.0;
        let b = (0..m + n)
            .map(|r| {
                if r < m {
                    let t = (r as f64 - centre) / (m as f64 / 6.0);
                    -(1.0 - t * t).max(0.0)
                } else {
                    2.0
                }
            })
            .collect();
        RandomQp {
            p,
            a,
            q: vec![0.0; n],
            b,
            n_eq: 0,
        }
    }

    #[test]
    fn a_string_pushed_by_a_bump_reaches_its_minimum_in_few_corrections() {
        // From no active row, all the bump's rows are violated. The minimum (Clarabel's)
        // holds 10 rows near the top; a correction adding every violated coupling row at
        // once overshot, and the set then narrowed by a few rows per correction.
        let qp = string_over_a_bump(60);
        let (d0, _, _) = clarabel(&qp);
        let none = vec![false; qp.a.m];
        // Corrections are deterministic linear algebra (no threads, no timing): with every
        // violated coupling row joining at once, this QP took 22 corrections, now 9. (One
        // joining coupling row per correction needs at least as many corrections as such
        // rows bind: at 100 nodes 22, where all at once took 7.)
        let (d, z, s) = solve_from(&qp, &none, 12).expect("solved within 12 corrections");
        assert!(kkt_violation(&qp, &d, &z, &s) < 1e-9);
        assert!(max_diff(&d, &d0) < 1e-6, "{}", max_diff(&d, &d0));
    }

    #[test]
    fn an_elastic_solution_predicts_its_held_rows_and_the_equalities() {
        let qp = random_qp(950, 6, 2, 4);
        let mut solver = ActiveSetQp::new(&qp.p, &qp.a, qp.n_eq, 40);
        use RowState::{Above, Active, Below, Inactive};
        solver.predicted_elastic = Some(vec![Below, Active, Inactive, Active, Above, Inactive]);
        solver.predict_from_elastic();
        let expected = [true, true, false, true, false, false];
        assert_eq!(solver.predicted.as_deref(), Some(&expected[..]));
    }

    #[test]
    fn a_badly_scaled_row_leaves_through_the_schur_complement() {
        // A working row scaled by 1e-4 (its multiplier 1e4 times as sensitive: the border
        // column of its leaving is ~1e8 long) leaves while a row of unit scale joins. The
        // bordered system is well posed, and the Schur update solves it as a fresh
        // factorisation does.
        let mut updates = 0;
        for seed in 0..10 {
            let mut qp = random_qp(900 + seed, 12, 3, 10);
            let (small, joining) = (qp.n_eq, qp.n_eq + 1);
            for col in 0..qp.a.n {
                qp.a.nzval[qp.a.colptr[col] + small] *= 1e-4;
            }
            qp.b[small] *= 1e-4;
            let data = data_of(&qp);
            let base: Vec<bool> = (0..qp.a.m).map(|r| r <= small).collect();
            let mut working = base.clone();
            working[small] = false;
            working[joining] = true;
            let mut bordered = ActiveSetQp::new(&qp.p, &qp.a, qp.n_eq, 40);
            kkt_solution(&mut bordered, &data, &base).expect("the factorised working set");
            let x = kkt_solution(&mut bordered, &data, &working).expect("a Schur solve");
            assert_eq!(bordered.factorizations, 1, "seed {seed}: refactorised");
            updates += bordered.schur_updates;
            let mut fresh = ActiveSetQp::new(&qp.p, &qp.a, qp.n_eq, 0);
            let x0 = kkt_solution(&mut fresh, &data, &working).expect("a factorisation");
            let violation = working_set_violation(&qp, &working, &x);
            assert!(violation < 1e-10, "seed {seed}: {violation}");
            let diff = max_diff(&x, &x0);
            assert!(diff < 1e-9, "seed {seed}: differs by {diff}");
        }
        assert_eq!(updates, 10);
    }

    #[test]
    fn a_large_or_singular_border_refactorises() {
        let qp = random_qp(700, 12, 3, 10);
        let data = data_of(&qp);
        let base: Vec<bool> = (0..qp.a.m).map(|r| r < qp.n_eq).collect();
        // Four rows join: more than the two the solver allows.
        let mut working = base.clone();
        working[qp.n_eq..qp.n_eq + 4].fill(true);
        let mut small = ActiveSetQp::new(&qp.p, &qp.a, qp.n_eq, 2);
        kkt_solution(&mut small, &data, &base).unwrap();
        let x = kkt_solution(&mut small, &data, &working).unwrap();
        assert_eq!((small.factorizations, small.schur_updates), (2, 0));
        assert!(working_set_violation(&qp, &working, &x) < 1e-10);

        // A joining row equal to a row of the factorised working set: S is singular (of
        // the order of the regularisation).
        let mut twin = random_qp(700, 12, 3, 10);
        let (first, second) = (qp.n_eq, qp.n_eq + 1);
        for col in 0..twin.a.n {
            let k = twin.a.colptr[col];
            twin.a.nzval[k + second] = twin.a.nzval[k + first];
        }
        twin.b[second] = twin.b[first];
        let data = data_of(&twin);
        let mut base = base.clone();
        base[first] = true;
        let mut working = base.clone();
        working[second] = true;
        let mut solver = ActiveSetQp::new(&twin.p, &twin.a, twin.n_eq, 40);
        kkt_solution(&mut solver, &data, &base).unwrap();
        solver.working.copy_from_slice(&working);
        solver.prepare(&data);
        assert_eq!((solver.factorizations, solver.schur_updates), (2, 0));
    }

    /// The regularisation sequence of the default settings.
    fn default_regularization() -> Regularization {
        Regularization::new(&crate::settings::SqpSettings::default())
    }

    /// An orthogonal `n x n` matrix (columns): the Householder reflection of a random
    /// vector.
    fn orthogonal(n: usize, rng: &mut Lcg) -> Vec<Vec<f64>> {
        let v: Vec<f64> = (0..n).map(|_| rng.next()).collect();
        let vv: f64 = v.iter().map(|x| x * x).sum();
        (0..n)
            .map(|c| {
                (0..n)
                    .map(|r| f64::from(u8::from(r == c)) - 2.0 * v[r] * v[c] / vv)
                    .collect()
            })
            .collect()
    }

    /// The QP with `P = Q diag(lambda) Q'` and rows `q_(cols[r])'` (the `r`-th row the
    /// eigenvector of `lambda[cols[r]]`), all inequalities, `b = 1`, random `q`.
    fn spectral_qp(seed: u64, lambda: &[f64], cols: &[usize]) -> RandomQp {
        let n = lambda.len();
        let mut rng = Lcg(seed);
        let q_mat = orthogonal(n, &mut rng);
        let p = dense_csc(n, n, |r, c| {
            (r <= c).then(|| (0..n).map(|k| q_mat[k][r] * lambda[k] * q_mat[k][c]).sum())
        });
        let a = dense_csc(cols.len(), n, |r, c| Some(q_mat[cols[r]][c]));
        let q = (0..n).map(|_| rng.next()).collect();
        RandomQp {
            p,
            a,
            q,
            b: vec![1.0; cols.len()],
            n_eq: 0,
        }
    }

    /// The number of positive eigenvalues of the factorised KKT matrix of `working`,
    /// assembled densely as [`ActiveSetQp::factorize`] assembles it.
    fn dense_positive_eigenvalues(qp: &RandomQp, working: &[bool]) -> usize {
        let (n, m) = (qp.a.n, qp.a.m);
        let mut k = nalgebra::DMatrix::<f64>::zeros(n + m, n + m);
        for col in 0..n {
            for idx in qp.p.colptr[col]..qp.p.colptr[col + 1] {
                let row = qp.p.rowval[idx];
                k[(row, col)] = qp.p.nzval[idx];
                k[(col, row)] = qp.p.nzval[idx];
            }
            k[(col, col)] += STATIC_REG;
            for idx in qp.a.colptr[col]..qp.a.colptr[col + 1] {
                let row = qp.a.rowval[idx];
                if working[row] {
                    k[(n + row, col)] = qp.a.nzval[idx];
                    k[(col, n + row)] = qp.a.nzval[idx];
                }
            }
        }
        for (r, &w) in working.iter().enumerate() {
            k[(n + r, n + r)] = if w { -STATIC_REG } else { -1.0 };
        }
        k.symmetric_eigenvalues()
            .iter()
            .filter(|&&v| v > 0.0)
            .count()
    }

    #[test]
    fn kkt_inertia_counts_the_reduced_hessians_eigenvalues() {
        // Rows 0..4 are the eigenvectors of -2, -0.5, 3 and -1: a working set has the KKT
        // inertia (n, m, 0) exactly when it holds the rows of all three negative ones, and
        // in general n - (negative eigenvalues outside the rows of W) positive eigenvalues.
        let lambda = [3.0, -2.0, 1.5, -0.5, 2.0, 1.0, 4.0, -1.0];
        let cols = [1, 3, 0, 7];
        let qp = spectral_qp(11, &lambda, &cols);
        let data = data_of(&qp);
        let n = lambda.len();
        let expected = |working: &[bool]| {
            let held: Vec<usize> = (0..cols.len())
                .filter(|&r| working[r])
                .map(|r| cols[r])
                .collect();
            n - (0..n)
                .filter(|j| lambda[*j] < 0.0 && !held.contains(j))
                .count()
        };
        let sets: Vec<Vec<bool>> = (0..16_u32)
            .map(|mask| (0..4).map(|r| mask & (1 << r) != 0).collect())
            .collect();
        let mut solver =
            ActiveSetQp::new(&qp.p, &qp.a, 0, 0).with_inertia_control(default_regularization());
        for working in &sets {
            solver.working.copy_from_slice(working);
            assert!(solver.factorize(&data));
            let factor = solver.factor.as_ref().unwrap();
            let positive = factor.positive_inertia();
            assert_eq!(positive, expected(working), "{working:?}");
            assert_eq!(
                positive,
                dense_positive_eigenvalues(&qp, working),
                "{working:?}"
            );
        }

        // Haynsworth through the Schur complement: from the factorisation of a working set
        // of the right inertia, a bordered working set is ready exactly when it has the
        // right inertia, too.
        let base = [true, true, false, true];
        let (mut ready, mut wrong) = (0, 0);
        for working in &sets {
            solver.working.copy_from_slice(&base);
            assert!(solver.factorize(&data));
            let factor = solver.factor.as_mut().unwrap();
            assert_eq!(factor.positive_inertia(), n);
            let mut bordered = Base {
                factor,
                working: &base,
                a: &qp.a,
                rows: &solver.rows,
            };
            let outcome = solver.schur.update(&mut bordered, working, true);
            if expected(working) == n {
                assert_eq!(outcome, Bordering::Ready, "{working:?}");
                ready += 1;
            } else {
                assert_eq!(outcome, Bordering::WrongInertia, "{working:?}");
                wrong += 1;
            }
        }
        assert_eq!((ready, wrong), (2, 14));
    }

    /// `qp` with `delta` added to the diagonal of `P`.
    fn shifted_qp(qp: &RandomQp, delta: f64) -> RandomQp {
        let mut p = qp.p.clone();
        for col in 0..p.n {
            for k in p.colptr[col]..p.colptr[col + 1] {
                if p.rowval[k] == col {
                    p.nzval[k] += delta;
                }
            }
        }
        RandomQp {
            p,
            a: qp.a.clone(),
            q: qp.q.clone(),
            b: qp.b.clone(),
            n_eq: qp.n_eq,
        }
    }

    /// Solves `qp` from `prediction` with inertia control and up to 20 corrections: the
    /// solution, the working set, the shift committed to `P` and the inertia corrections.
    fn solve_with_inertia_control(
        qp: &RandomQp,
        prediction: &[bool],
    ) -> Option<(Primal, Vec<bool>, f64, usize)> {
        let (n, rows) = (qp.a.n, qp.a.m);
        let mut solver = ActiveSetQp::new(&qp.p, &qp.a, qp.n_eq, 40)
            .with_inertia_control(default_regularization());
        solver.predicted = Some(prediction.to_vec());
        let (mut d, mut z, mut s) = (vec![0.0; n], vec![0.0; rows], vec![0.0; rows]);
        let mut out = QpSolution {
            d: &mut d,
            z: &mut z,
            s: &mut s,
        };
        if !solver.solve(&data_of(qp), &mut out, 20, 1e-9) {
            return None;
        }
        let mut p = qp.p.nzval.clone();
        let delta = solver.commit_shift(&mut p);
        let shifted = shifted_qp(qp, delta);
        assert!(max_diff(&p, &shifted.p.nzval) == 0.0, "the committed shift");
        Some((
            (d, z, s),
            solver.working.clone(),
            delta,
            solver.inertia_corrections,
        ))
    }

    #[test]
    fn a_nonconvex_qp_gets_the_shift_its_working_set_needs() {
        // Negative curvature along eigenvectors no row covers: the reduced Hessian of
        // every working set is indefinite until the shift exceeds 2.
        let lambda = [3.0, -2.0, 1.5, -0.5, 2.0, 1.0, 4.0, 0.5];
        for seed in 0..10 {
            let qp = spectral_qp(30 + seed, &lambda, &[0, 2, 4]);
            let none = vec![false; 3];
            let ((d, z, s), working, delta, corrections) =
                solve_with_inertia_control(&qp, &none).expect("solved with a shift");
            assert!(corrections >= 1, "seed {seed}");
            assert!(
                delta > 2.0 && delta < 2.0 * 100.0,
                "seed {seed}: delta {delta}"
            );
            let shifted = shifted_qp(&qp, delta);
            let violation = kkt_violation(&shifted, &d, &z, &s);
            assert!(violation < 1e-9, "seed {seed}: KKT violated by {violation}");
            let n = lambda.len();
            assert_eq!(
                dense_positive_eigenvalues(&shifted, &working),
                n,
                "seed {seed}"
            );
        }

        // Negative curvature only along equality rows (as the dynamics of a transcription):
        // no shift, and the solution meets the unshifted QP's optimality conditions.
        for seed in 0..10 {
            let qp = RandomQp {
                n_eq: 2,
                ..spectral_qp(50 + seed, &lambda, &[1, 3, 0, 7])
            };
            let ((d, z, s), _, delta, corrections) =
                solve_with_inertia_control(&qp, &[true, true, false, false]).expect("solved");
            assert_eq!(
                (delta, corrections),
                (0.0, 0),
                "seed {seed}: no shift needed"
            );
            let violation = kkt_violation(&qp, &d, &z, &s);
            assert!(violation < 1e-9, "seed {seed}: KKT violated by {violation}");
        }
    }

    #[test]
    fn inertia_control_leaves_convex_qps_unchanged() {
        let mut compared = 0;
        for seed in 0..20 {
            let qp = random_qp(800 + seed, 12, 3, 10);
            let equalities_only: Vec<bool> = (0..qp.a.m).map(|r| r < qp.n_eq).collect();
            let plain = solve_from(&qp, &equalities_only, 20);
            let controlled = solve_with_inertia_control(&qp, &equalities_only);
            assert_eq!(plain.is_some(), controlled.is_some(), "seed {seed}");
            if let (Some((d0, z0, _)), Some(((d, z, s), _, delta, corrections))) =
                (plain, controlled)
            {
                assert_eq!((delta, corrections), (0.0, 0), "seed {seed}");
                assert!(kkt_violation(&qp, &d, &z, &s) < 1e-9, "seed {seed}");
                assert!(max_diff(&d, &d0) < 1e-9, "seed {seed}: steps differ");
                assert!(max_diff(&z, &z0) < 1e-9, "seed {seed}: multipliers differ");
                compared += 1;
            }
        }
        assert!(compared >= 10, "only {compared} solved");
    }
}
