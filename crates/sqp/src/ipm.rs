//! A primal-dual interior-point method for the QP subproblem on the active-set KKT pattern.
//!
//! Solves `min 1/2 d'Pd + q'd  s.t.  A d + s = b, s in K` (`K = {0}^n_eq x R+^(rest)`, the
//! layout of the `qp` module) and its elastic variant `min 1/2 d'Pd + q'd + nu sum t`,
//! where slacks `t >= 0` relax each relaxable row (both ways on an equality row). Every
//! row `r` is written as `a_r d + sum_k c_k v_k = b_r` over its nonnegative variables
//! `v_k`: the slack `s_r` of an inequality row (`c = +1`, cost 0), the relaxation `t_up`
//! of `a_r d > b_r` (`c = -1`, cost `nu`) and `t_down` of `a_r d < b_r` (`c = +1`, cost
//! `nu`). Each `v_k` has a bound multiplier `l_k = cost_k + c_k z_r >= 0` (for the slack,
//! `l = z_r`; for the relaxations, `nu -+ z_r`). The elastic QP is solved with its
//! objective scaled by `1/nu`, so that its duals stay in `[-1, 1]` (as in the `qp`
//! module's Clarabel form).
//!
//! Each iteration is Mehrotra's predictor-corrector (as in OOQP, HPIPM or Clarabel, for
//! the nonnegative orthant only). Eliminating `dv` and `dl` from the Newton system leaves
//! the condensed KKT system
//!
//! ```text
//! [ P    A' ] [ dd ]   [ r_1 ]
//! [ A   -D  ] [ dz ] = [ r_2 ]     D_r = sum_k v_k / l_k  (0 on an equality row)
//! ```
//!
//! whose pattern is exactly that of the active-set solve's KKT matrix over every row (the
//! `active_set` module's [`KktPattern`]): the slacks and relaxations never become columns,
//! and only the row diagonal changes between iterations. The AMD ordering and elimination
//! tree are computed once per NLP; an iteration costs one numeric QDLDL factorisation
//! and two solves with iterative refinement against the unregularised system. Clarabel,
//! in its general conic form, factorises a KKT matrix with a column and a cone row for
//! every slack of the elastic QP (two per equality row, one per inequality row), measured
//! at about 10 ms an iteration on the ballbot at N = 180 against 0.85-1.15 ms for one
//! factorisation of this pattern.
//!
//! Termination follows Clarabel's tests (relative primal and dual residuals, absolute or
//! relative duality gap, each at the QP tolerance). A QP that is not solved within the
//! iteration limit, whose iterates show a certificate of primal infeasibility, or that
//! runs into numerical trouble ends unsolved, and the caller falls back to Clarabel, whose
//! homogeneous embedding gives the infeasibility verdicts.

use crate::active_set::{KktPattern, QpData, QpSolution};
use crate::schur::RowIndex;
use clarabel::algebra::CscMatrix;
use clarabel::qdldl::QDLDLFactorisation;

/// Static regularisation of the factorised matrix (`+` on the `P` block, `-` on the rows);
/// iterative refinement against the unregularised matrix removes it.
const STATIC_REG: f64 = 1e-9;
/// Refinement steps allowed per solve with the factorisation.
const MAX_REFINEMENT: usize = 3;
/// Refinement stops once the residual is below this, relative to `1 + |rhs|`.
const REFINEMENT_TOL: f64 = 1e-11;
/// Fraction of the step to the boundary of the nonnegative orthant taken.
const STEP_FRACTION: f64 = 0.99;
/// A step length below this ends the solve as a numerical failure (a stall).
const MIN_STEP: f64 = 1e-10;
/// Clarabel's default tolerances of its primal infeasibility certificate.
const INFEASIBILITY_TOL: f64 = 1e-8;
/// Coefficient of each kind of nonnegative variable in its row: the slack, `t_up`, `t_down`.
const COEF: [f64; 3] = [1.0, -1.0, 1.0];
/// Cost of each kind in the scaled objective (the elastic QP's `nu` is scaled to 1).
const COST: [f64; 3] = [0.0, 1.0, 1.0];

/// Iterations allowed per solve. Regular QPs of the ballbot and quadrotor take 10 to 30;
/// one that takes more is nearly degenerate or infeasible, and goes to Clarabel.
pub(crate) const MAX_ITERATIONS: usize = 50;

/// How an interior-point solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum IpmStatus {
    /// Converged to the tolerance; the solution is available.
    Solved,
    /// The iterates show a certificate of primal infeasibility.
    Infeasible,
    /// The iteration limit was reached; the last iterate is available.
    Unfinished,
    /// The multipliers exceeded the solve's limit; the last iterate is available.
    LargeMultipliers,
    /// Numerical trouble (a failed factorisation, a stalled step, a non-finite value).
    Failed,
}

/// The interior-point solver: the KKT pattern and its factorisation, and the iterate.
pub(crate) struct InteriorPointQp {
    n: usize,
    n_eq: usize,
    n_rows: usize,
    pattern: KktPattern,
    factor: Option<QDLDLFactorisation<f64>>,
    /// Whether the factorisation's `P` and `A` blocks hold the current QP's values.
    loaded: bool,
    /// Scale of the objective: `1/nu` for the elastic QP, 1 for the plain one.
    scale: f64,
    /// Whether each nonnegative variable `3 r + k` exists (`k` as in [`COEF`]).
    present: Vec<bool>,
    d: Vec<f64>,
    z: Vec<f64>,
    v: Vec<f64>,
    l: Vec<f64>,
    dd: Vec<f64>,
    dz: Vec<f64>,
    dv: Vec<f64>,
    dl: Vec<f64>,
    /// Residuals: dual `P d + q + A'z`, primal `A d + sum c v - b`, and of the bound
    /// multipliers `l - cost - c z`.
    r_dual: Vec<f64>,
    r_primal: Vec<f64>,
    r_bound: Vec<f64>,
    /// Complementarity target residual `v l - sigma mu (+ corrector)` per variable.
    r_comp: Vec<f64>,
    /// `D_r` of each row, unregularised.
    row_d: Vec<f64>,
    /// Regularised `-D_r` of each row, as written into the factorisation.
    row_values: Vec<f64>,
    rhs: Vec<f64>,
    x: Vec<f64>,
    residual: Vec<f64>,
    /// Scratch of length `n`.
    work: Vec<f64>,
    /// Scratch of length `n_rows`.
    row_work: Vec<f64>,
    /// Iterations of the last solve.
    pub iterations: usize,
    /// Factorisations over all solves.
    pub factorizations: usize,
}

impl InteriorPointQp {
    /// The solver for QPs with the patterns of `p` (upper triangle, with its diagonal) and
    /// `a`, whose first `n_eq` rows are equalities.
    pub(crate) fn new(p: &CscMatrix<f64>, a: &CscMatrix<f64>, n_eq: usize) -> Self {
        let (n, n_rows) = (a.n, a.m);
        let pattern = KktPattern::new(p, a, &RowIndex::new(a));
        let dim = n + n_rows;
        let nv = 3 * n_rows;
        Self {
            n,
            n_eq,
            n_rows,
            pattern,
            factor: None,
            loaded: false,
            scale: 1.0,
            present: vec![false; nv],
            d: vec![0.0; n],
            z: vec![0.0; n_rows],
            v: vec![0.0; nv],
            l: vec![0.0; nv],
            dd: vec![0.0; n],
            dz: vec![0.0; n_rows],
            dv: vec![0.0; nv],
            dl: vec![0.0; nv],
            r_dual: vec![0.0; n],
            r_primal: vec![0.0; n_rows],
            r_bound: vec![0.0; nv],
            r_comp: vec![0.0; nv],
            row_d: vec![0.0; n_rows],
            row_values: vec![0.0; n_rows],
            rhs: vec![0.0; dim],
            x: vec![0.0; dim],
            residual: vec![0.0; dim],
            work: vec![0.0; n],
            row_work: vec![0.0; n_rows],
            iterations: 0,
            factorizations: 0,
        }
    }

    /// `P` or `A` changed: their values are loaded again at the next solve.
    pub(crate) fn invalidate(&mut self) {
        self.loaded = false;
    }

    /// Solves the QP `data` (elastic with penalty `nu` on the rows marked in `relaxable`
    /// if `elastic` is given) to the tolerance `tol` in at most `max_iter` iterations,
    /// stopping early once the row multipliers exceed `multiplier_limit` in magnitude.
    pub(crate) fn solve(
        &mut self,
        data: &QpData<'_>,
        elastic: Option<(f64, &[bool])>,
        tol: f64,
        max_iter: usize,
        multiplier_limit: f64,
    ) -> IpmStatus {
        self.iterations = 0;
        let scale = elastic.map_or(1.0, |(nu, _)| 1.0 / nu);
        if scale != self.scale {
            self.scale = scale;
            self.loaded = false;
        }
        for r in 0..self.n_rows {
            let soft = elastic.is_some_and(|(_, relaxable)| relaxable[r]);
            self.present[3 * r] = r >= self.n_eq;
            self.present[3 * r + 1] = soft;
            self.present[3 * r + 2] = soft && r < self.n_eq;
        }
        if !self.initialize(data) {
            return IpmStatus::Failed;
        }
        let b_norm = max_abs(data.b);
        let q_norm = scale * max_abs(data.q);
        let count = self.present.iter().filter(|&&p| p).count();
        let mut status = IpmStatus::Unfinished;
        for _ in 0..max_iter {
            let mu = self.residuals(data);
            let (d_norm, z_norm, v_norm) = (max_abs(&self.d), max_abs(&self.z), max_abs(&self.v));
            let primal = max_abs(&self.r_primal) / (1.0 + b_norm + d_norm + v_norm);
            let dual = max_abs(&self.r_dual).max(max_abs(&self.r_bound))
                / (1.0 + q_norm + d_norm + z_norm);
            let (cost_primal, cost_dual) = self.costs(data);
            let gap = (cost_primal - cost_dual).abs();
            let gap_rel = gap / cost_primal.abs().min(cost_dual.abs()).max(1.0);
            if primal < tol && dual < tol && (gap < tol || gap_rel < tol) {
                status = IpmStatus::Solved;
                break;
            }
            if z_norm > multiplier_limit {
                status = IpmStatus::LargeMultipliers;
                break;
            }
            if elastic.is_none() && self.certifies_infeasibility(data) {
                status = IpmStatus::Infeasible;
                break;
            }
            if !self.factorize() {
                return IpmStatus::Failed;
            }
            // Predictor (affine scaling) direction.
            for i in 0..self.v.len() {
                self.r_comp[i] = if self.present[i] {
                    self.v[i] * self.l[i]
                } else {
                    0.0
                };
            }
            if !self.direction(data) {
                return IpmStatus::Failed;
            }
            let alpha = self.step_to_boundary();
            let mut affine = 0.0;
            for i in 0..self.v.len() {
                if self.present[i] {
                    affine += (self.v[i] + alpha * self.dv[i]) * (self.l[i] + alpha * self.dl[i]);
                }
            }
            let sigma = if count > 0 && mu > 0.0 {
                (affine / count as f64 / mu).clamp(0.0, 1.0).powi(3)
            } else {
                0.0
            };
            // Corrector: centring plus Mehrotra's second-order term.
            for i in 0..self.v.len() {
                if self.present[i] {
                    self.r_comp[i] = self.v[i] * self.l[i] + self.dv[i] * self.dl[i] - sigma * mu;
                }
            }
            if !self.direction(data) {
                return IpmStatus::Failed;
            }
            let alpha = (STEP_FRACTION * self.step_to_boundary()).min(1.0);
            if alpha < MIN_STEP {
                return IpmStatus::Failed;
            }
            axpy(alpha, &self.dd, &mut self.d);
            axpy(alpha, &self.dz, &mut self.z);
            axpy(alpha, &self.dv, &mut self.v);
            axpy(alpha, &self.dl, &mut self.l);
            self.iterations += 1;
            if !self.d.iter().chain(&self.z).all(|x| x.is_finite()) {
                return IpmStatus::Failed;
            }
        }
        status
    }

    /// Writes the last iterate as the QP's solution: the step, the unscaled duals of the
    /// rows (clamped to their cones: nonnegative on inequality rows, within `[-nu, nu]` on
    /// relaxable rows) and the rows' slacks (zero on equality rows).
    pub(crate) fn solution(&self, out: &mut QpSolution<'_>) {
        out.d.copy_from_slice(&self.d);
        for r in 0..self.n_rows {
            let bound = if self.present[3 * r + 1] {
                1.0
            } else {
                f64::INFINITY
            };
            let lower = if r < self.n_eq { -bound } else { 0.0 };
            out.z[r] = self.z[r].clamp(lower, bound) / self.scale;
            out.s[r] = if self.present[3 * r] {
                self.v[3 * r]
            } else {
                0.0
            };
        }
    }

    /// Each row's relaxations with the unscaled multipliers of their bounds,
    /// `((t_up, w_up), (t_down, w_down))` (zeros where a row has none).
    pub(crate) fn relaxations(&self) -> impl Iterator<Item = ((f64, f64), (f64, f64))> + '_ {
        (0..self.n_rows).map(|r| {
            let pair = |k: usize| {
                let i = 3 * r + k;
                if self.present[i] {
                    (self.v[i], self.l[i] / self.scale)
                } else {
                    (0.0, 0.0)
                }
            };
            (pair(1), pair(2))
        })
    }

    /// Loads `P` and `A` if needed and computes the starting point: `d` from the
    /// regularised least-squares system `[P, A'; A, -I]`, each row's variables from its
    /// residual `b_r - a_r d` (the relaxations taking the violation), shifted to at least
    /// 1, and multipliers `l = 1` (1/2 where a slack and a relaxation share the row).
    fn initialize(&mut self, data: &QpData<'_>) -> bool {
        if !self.loaded || self.factor.is_none() {
            self.pattern.write_p(data.p, self.scale, STATIC_REG);
            for (k, &v) in data.a.nzval.iter().enumerate() {
                self.pattern.kkt.nzval[self.pattern.a_map[k]] = v;
            }
            self.loaded = true;
        }
        self.row_d.fill(1.0);
        for (value, &pos) in self.row_values.iter_mut().zip(&self.pattern.row_diag) {
            *value = -1.0 - STATIC_REG;
            self.pattern.kkt.nzval[pos] = *value;
        }
        self.factorizations += 1;
        if !self.pattern.refactor(&mut self.factor, true) {
            self.loaded = false;
            return false;
        }
        let n = self.n;
        for (t, &q) in self.rhs[..n].iter_mut().zip(data.q) {
            *t = -self.scale * q;
        }
        self.rhs[n..].copy_from_slice(data.b);
        if !self.refined_solve(data) {
            return false;
        }
        self.d.copy_from_slice(&self.x[..n]);
        self.z.fill(0.0);
        // The rows' residuals `b - A d`, in `r_primal` until the first iteration's residuals.
        let residual = &mut self.r_primal;
        residual.copy_from_slice(data.b);
        sub_a_times(data.a, &self.d, residual);
        let mut floor = 0.0_f64;
        for (r, &e) in residual.iter().enumerate() {
            let (slack, up, down) = (
                self.present[3 * r],
                self.present[3 * r + 1],
                self.present[3 * r + 2],
            );
            let values = match (slack, up, down) {
                (true, true, _) => [e.max(0.0), (-e).max(0.0), 0.0],
                (false, true, true) => [0.0, (-e).max(0.0), e.max(0.0)],
                (true, false, _) => {
                    floor = floor.max(-e);
                    [e, 0.0, 0.0]
                }
                _ => [0.0; 3],
            };
            self.v[3 * r..3 * r + 3].copy_from_slice(&values);
        }
        let shift = 1.0 + floor;
        for r in 0..self.n_rows {
            let paired = self.present[3 * r + 1];
            for k in 0..3 {
                let i = 3 * r + k;
                if !self.present[i] {
                    self.v[i] = 0.0;
                    self.l[i] = 0.0;
                    continue;
                }
                self.v[i] = if paired {
                    self.v[i] + 1.0
                } else {
                    self.v[i] + shift
                };
                self.l[i] = if paired && self.present[3 * r] {
                    0.5
                } else {
                    1.0
                };
            }
            if paired && self.present[3 * r] {
                self.z[r] = 0.5;
            } else if self.present[3 * r] {
                self.z[r] = 1.0;
            }
        }
        true
    }

    /// Computes the residuals of the current iterate; returns the mean complementarity
    /// `mu` (0 without nonnegative variables).
    fn residuals(&mut self, data: &QpData<'_>) -> f64 {
        let scale = self.scale;
        for (r, &q) in self.r_dual.iter_mut().zip(data.q) {
            *r = scale * q;
        }
        add_p_times(data.p, scale, &self.d, &mut self.r_dual);
        add_at_times(data.a, &self.z, &mut self.r_dual);
        self.r_primal.copy_from_slice(data.b);
        sub_a_times(data.a, &self.d, &mut self.r_primal);
        for rp in self.r_primal.iter_mut() {
            *rp = -*rp;
        }
        let (mut sum, mut count) = (0.0, 0usize);
        for r in 0..self.n_rows {
            for k in 0..3 {
                let i = 3 * r + k;
                if self.present[i] {
                    self.r_primal[r] += COEF[k] * self.v[i];
                    self.r_bound[i] = self.l[i] - COST[k] - COEF[k] * self.z[r];
                    sum += self.v[i] * self.l[i];
                    count += 1;
                } else {
                    self.r_bound[i] = 0.0;
                }
            }
        }
        if count > 0 {
            sum / count as f64
        } else {
            0.0
        }
    }

    /// The primal and dual objectives (scaled) at the current iterate.
    fn costs(&mut self, data: &QpData<'_>) -> (f64, f64) {
        let pd = &mut self.work;
        pd.fill(0.0);
        add_p_times(data.p, self.scale, &self.d, pd);
        let curvature: f64 = pd.iter().zip(&self.d).map(|(a, b)| a * b).sum();
        let linear: f64 = data.q.iter().zip(&self.d).map(|(q, d)| q * d).sum();
        let mut cost_primal = 0.5 * curvature + self.scale * linear;
        for (i, &v) in self.v.iter().enumerate() {
            if self.present[i] {
                cost_primal += COST[i % 3] * v;
            }
        }
        let bz: f64 = data.b.iter().zip(&self.z).map(|(b, z)| b * z).sum();
        (cost_primal, -bz - 0.5 * curvature)
    }

    /// Clarabel's test of a primal infeasibility certificate on the current duals `y`
    /// (the bound multipliers on inequality rows): `b'y < -eps` and
    /// `|A'y| <= -eps b'y max(1, |y|)`.
    fn certifies_infeasibility(&mut self, data: &QpData<'_>) -> bool {
        let y = &mut self.row_work;
        for (r, y) in y.iter_mut().enumerate() {
            *y = if self.present[3 * r] {
                self.l[3 * r]
            } else {
                self.z[r]
            };
        }
        let by: f64 = data.b.iter().zip(y.iter()).map(|(b, y)| b * y).sum();
        if by >= -INFEASIBILITY_TOL {
            return false;
        }
        let aty = &mut self.work;
        aty.fill(0.0);
        add_at_times(data.a, y, aty);
        max_abs(aty) / max_abs(y).max(1.0) < -INFEASIBILITY_TOL * by
    }

    /// Writes `-(D + reg)` on the row diagonal and refactorises.
    fn factorize(&mut self) -> bool {
        for r in 0..self.n_rows {
            let mut sum = 0.0;
            for k in 0..3 {
                let i = 3 * r + k;
                if self.present[i] {
                    sum += self.v[i] / self.l[i];
                }
            }
            self.row_d[r] = sum;
            self.row_values[r] = -sum - STATIC_REG;
        }
        if self.factor.is_none() {
            return false;
        }
        self.factorizations += 1;
        let ok = self
            .pattern
            .refactor_rows(&mut self.factor, &self.row_values);
        if !ok {
            self.loaded = false;
        }
        ok
    }

    /// The Newton direction for the complementarity residual in `r_comp`: solves the
    /// condensed system and recovers `dl = c dz - r_bound` and
    /// `dv = (-r_comp - v dl) / l`.
    fn direction(&mut self, data: &QpData<'_>) -> bool {
        let n = self.n;
        for (t, &r) in self.rhs[..n].iter_mut().zip(&self.r_dual) {
            *t = -r;
        }
        for r in 0..self.n_rows {
            let mut t = -self.r_primal[r];
            for (k, &c) in COEF.iter().enumerate() {
                let i = 3 * r + k;
                if self.present[i] {
                    t -= c * (-self.r_comp[i] + self.v[i] * self.r_bound[i]) / self.l[i];
                }
            }
            self.rhs[n + r] = t;
        }
        if !self.refined_solve(data) {
            return false;
        }
        self.dd.copy_from_slice(&self.x[..n]);
        self.dz.copy_from_slice(&self.x[n..]);
        for r in 0..self.n_rows {
            for (k, &c) in COEF.iter().enumerate() {
                let i = 3 * r + k;
                if self.present[i] {
                    self.dl[i] = c * self.dz[r] - self.r_bound[i];
                    self.dv[i] = (-self.r_comp[i] - self.v[i] * self.dl[i]) / self.l[i];
                } else {
                    self.dl[i] = 0.0;
                    self.dv[i] = 0.0;
                }
            }
        }
        true
    }

    /// The largest `alpha <= 1` keeping `v + alpha dv` and `l + alpha dl` nonnegative.
    fn step_to_boundary(&self) -> f64 {
        let mut alpha = 1.0_f64;
        for i in 0..self.v.len() {
            if self.present[i] {
                if self.dv[i] < 0.0 {
                    alpha = alpha.min(-self.v[i] / self.dv[i]);
                }
                if self.dl[i] < 0.0 {
                    alpha = alpha.min(-self.l[i] / self.dl[i]);
                }
            }
        }
        alpha
    }

    /// Solves `K x = rhs` for the unregularised condensed matrix
    /// `K = [scale P, A'; A, -D]` by iterative refinement on the factorisation.
    fn refined_solve(&mut self, data: &QpData<'_>) -> bool {
        let Some(factor) = self.factor.as_mut() else {
            return false;
        };
        let n = self.n;
        let bound = REFINEMENT_TOL * (1.0 + max_abs(&self.rhs));
        self.x.fill(0.0);
        self.residual.copy_from_slice(&self.rhs);
        for _ in 0..MAX_REFINEMENT {
            factor.solve(&mut self.residual);
            axpy(1.0, &self.residual, &mut self.x);
            // residual = rhs - K x
            self.residual.copy_from_slice(&self.rhs);
            let (d, z) = self.x.split_at(n);
            let (r_d, r_z) = self.residual.split_at_mut(n);
            let pd = &mut self.work;
            pd.fill(0.0);
            add_p_times(data.p, self.scale, d, pd);
            add_at_times(data.a, z, pd);
            for (r, p) in r_d.iter_mut().zip(pd.iter()) {
                *r -= p;
            }
            sub_a_times(data.a, d, r_z);
            for ((r, &zr), &dr) in r_z.iter_mut().zip(z).zip(&self.row_d) {
                *r += dr * zr;
            }
            let norm = max_abs(&self.residual);
            if !norm.is_finite() {
                return false;
            }
            if norm <= bound {
                break;
            }
        }
        self.x.iter().all(|v| v.is_finite())
    }
}

/// The largest magnitude in `v`.
fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0_f64, |m, x| m.max(x.abs()))
}

/// `y += alpha x`.
fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (y, &x) in y.iter_mut().zip(x) {
        *y += alpha * x;
    }
}

/// `out += scale P x` for `P` given by its upper triangle.
fn add_p_times(p: &CscMatrix<f64>, scale: f64, x: &[f64], out: &mut [f64]) {
    for col in 0..p.n {
        for k in p.colptr[col]..p.colptr[col + 1] {
            let (row, v) = (p.rowval[k], scale * p.nzval[k]);
            out[row] += v * x[col];
            if row != col {
                out[col] += v * x[row];
            }
        }
    }
}

/// `out += A' z`.
fn add_at_times(a: &CscMatrix<f64>, z: &[f64], out: &mut [f64]) {
    for (col, o) in out.iter_mut().enumerate() {
        for k in a.colptr[col]..a.colptr[col + 1] {
            *o += a.nzval[k] * z[a.rowval[k]];
        }
    }
}

/// `out -= A x`.
fn sub_a_times(a: &CscMatrix<f64>, x: &[f64], out: &mut [f64]) {
    for (col, &xc) in x.iter().enumerate() {
        for k in a.colptr[col]..a.colptr[col + 1] {
            out[a.rowval[k]] -= a.nzval[k] * xc;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::active_set::tests::{
        clarabel, clarabel_elastic, data_of, dense_csc, gradient, kkt_violation,
        random_infeasible_qp, random_qp, relaxable, stationarity_and_rows, Lcg, RandomQp,
    };

    /// Solves `qp` (elastic with penalty `nu` if given) and returns the status and the
    /// solution `(d, z, s)`.
    fn solve(qp: &RandomQp, nu: Option<f64>) -> (IpmStatus, Vec<f64>, Vec<f64>, Vec<f64>) {
        let (n, rows) = (qp.a.n, qp.a.m);
        let mut ipm = InteriorPointQp::new(&qp.p, &qp.a, qp.n_eq);
        let soft: Vec<bool> = (0..rows).map(|r| relaxable(qp, r)).collect();
        let status = ipm.solve(
            &data_of(qp),
            nu.map(|nu| (nu, soft.as_slice())),
            1e-10,
            100,
            f64::INFINITY,
        );
        let (mut d, mut z, mut s) = (vec![0.0; n], vec![0.0; rows], vec![0.0; rows]);
        ipm.solution(&mut QpSolution {
            d: &mut d,
            z: &mut z,
            s: &mut s,
        });
        (status, d, z, s)
    }

    /// `1/2 d'Pd + q'd`.
    fn objective(qp: &RandomQp, d: &[f64]) -> f64 {
        let g = gradient(qp, d);
        // g = P d + q: 1/2 d'Pd + q'd = 1/2 (g + q)'d.
        g.iter()
            .zip(&qp.q)
            .zip(d)
            .map(|((g, q), d)| 0.5 * (g + q) * d)
            .sum()
    }

    /// The elastic objective: [`objective`] plus `nu` times the relaxable rows' violation.
    fn elastic_objective(qp: &RandomQp, nu: f64, d: &[f64]) -> f64 {
        let (_, v) = stationarity_and_rows(qp, d, &vec![0.0; qp.a.m]);
        let penalty: f64 = (0..qp.a.m)
            .filter(|&r| relaxable(qp, r))
            .map(|r| {
                if r < qp.n_eq {
                    v[r].abs()
                } else {
                    v[r].max(0.0)
                }
            })
            .sum();
        objective(qp, d) + nu * penalty
    }

    /// The largest violation of the elastic QP's KKT conditions by `(d, z)`, with
    /// complementarity as products (an interior-point solution is near, not on, the kinks
    /// of the penalty): stationarity `Pd + q + A'z = 0`; on a relaxable row with violation
    /// `v = a_r d - b_r`, `z` in `[0, nu]` (`[-nu, nu]` on equality rows) and
    /// `max(v, 0) (nu - z)`, `max(-v, 0) (z - lower)` zero; on a hard row `z >= 0`, `v <= 0`
    /// and `v z = 0`.
    fn elastic_kkt_violation(qp: &RandomQp, nu: f64, d: &[f64], z: &[f64]) -> f64 {
        let (stat, v) = stationarity_and_rows(qp, d, z);
        let mut worst = stat.iter().fold(0.0_f64, |m, s| m.max(s.abs()));
        for r in 0..qp.a.m {
            let (vr, zr) = (v[r], z[r]);
            if relaxable(qp, r) {
                let lower = if r < qp.n_eq { -nu } else { 0.0 };
                worst = worst
                    .max(lower - zr)
                    .max(zr - nu)
                    .max(vr.max(0.0) * (nu - zr))
                    .max((-vr).max(0.0) * (zr - lower));
            } else {
                worst = worst.max(-zr).max(vr).max((vr * zr).abs());
            }
        }
        worst
    }

    fn relative(a: f64, b: f64) -> f64 {
        (a - b).abs() / (1.0 + b.abs())
    }

    #[test]
    fn random_convex_qps_are_solved_to_clarabels_minimum() {
        for seed in 0..20 {
            let qp = random_qp(seed, 12, 3, 10);
            let (status, d, z, s) = solve(&qp, None);
            assert_eq!(status, IpmStatus::Solved, "seed {seed}");
            let violation = kkt_violation(&qp, &d, &z, &s);
            assert!(violation < 1e-7, "seed {seed}: KKT violated by {violation}");
            let (d_ref, _, _) = clarabel(&qp);
            let (f, f_ref) = (objective(&qp, &d), objective(&qp, &d_ref));
            assert!(relative(f, f_ref) < 1e-8, "seed {seed}: {f} vs {f_ref}");
        }
    }

    #[test]
    fn elastic_qps_are_solved_to_clarabels_minimum() {
        for seed in 0..12 {
            let qp = random_infeasible_qp(seed);
            for nu in [1.0, 30.0, 1e4] {
                let (status, d, z, _) = solve(&qp, Some(nu));
                assert_eq!(status, IpmStatus::Solved, "seed {seed}, nu {nu}");
                let violation = elastic_kkt_violation(&qp, nu, &d, &z);
                assert!(
                    violation < 1e-6 * (1.0 + nu),
                    "seed {seed}, nu {nu}: optimality violated by {violation}"
                );
                let (d_ref, _) = clarabel_elastic(&qp, nu);
                let (f, f_ref) = (
                    elastic_objective(&qp, nu, &d),
                    elastic_objective(&qp, nu, &d_ref),
                );
                assert!(
                    relative(f, f_ref) < 1e-8,
                    "seed {seed}, nu {nu}: {f} vs {f_ref}"
                );
            }
        }
    }

    /// The random QP with a zero Hessian and the box `-1 <= d <= 1` as rows: a bounded LP.
    fn box_lp(seed: u64, n: usize, n_eq: usize, n_ineq: usize) -> RandomQp {
        let mut qp = random_qp(seed, n, n_eq, n_ineq);
        qp.p.nzval.fill(0.0);
        let rows = qp.a.m;
        let old = qp.a.clone();
        qp.a = dense_csc(rows + 2 * n, n, |r, c| {
            if r < rows {
                let k = (old.colptr[c]..old.colptr[c + 1]).find(|&k| old.rowval[k] == r)?;
                Some(old.nzval[k])
            } else if r - rows == c {
                Some(1.0)
            } else if r - rows == n + c {
                Some(-1.0)
            } else {
                None
            }
        });
        qp.b.resize(rows + 2 * n, 1.0);
        qp
    }

    #[test]
    fn degenerate_qps_are_solved() {
        for seed in 0..10 {
            // A linear program: zero P, the solution at a vertex of the box.
            let lp = box_lp(300 + seed, 8, 2, 4);
            let (status, d, z, s) = solve(&lp, None);
            assert_eq!(status, IpmStatus::Solved, "LP seed {seed}");
            assert!(kkt_violation(&lp, &d, &z, &s) < 1e-7, "LP seed {seed}");
            let (d_ref, _, _) = clarabel(&lp);
            let (f, f_ref) = (objective(&lp, &d), objective(&lp, &d_ref));
            assert!(relative(f, f_ref) < 1e-8, "LP seed {seed}: {f} vs {f_ref}");

            // Dependent rows: an equality row repeated, and an inequality row repeated.
            let mut qp = random_qp(500 + seed, 10, 3, 8);
            for (first, second) in [(0, 1), (4, 5)] {
                for col in 0..qp.a.n {
                    let k = qp.a.colptr[col];
                    qp.a.nzval[k + second] = qp.a.nzval[k + first];
                }
                qp.b[second] = qp.b[first];
            }
            let (status, d, z, s) = solve(&qp, None);
            assert_eq!(status, IpmStatus::Solved, "dependent seed {seed}");
            assert!(
                kkt_violation(&qp, &d, &z, &s) < 1e-7,
                "dependent seed {seed}"
            );
            let (d_ref, _, _) = clarabel(&qp);
            let (f, f_ref) = (objective(&qp, &d), objective(&qp, &d_ref));
            assert!(
                relative(f, f_ref) < 1e-8,
                "dependent seed {seed}: {f} vs {f_ref}"
            );
        }
    }

    #[test]
    fn an_infeasible_qp_is_not_solved() {
        let mut certified = 0;
        for seed in 0..10 {
            let qp = random_infeasible_qp(seed);
            let (status, d, z, _) = solve(&qp, None);
            assert_ne!(status, IpmStatus::Solved, "seed {seed}");
            certified += usize::from(status == IpmStatus::Infeasible);
            // Whatever the end, the iterate stays finite (no panic, no NaN handed on).
            assert!(d.iter().chain(&z).all(|v| v.is_finite()) || status == IpmStatus::Failed);
        }
        assert!(
            certified > 0,
            "no infeasibility certificate in 10 infeasible QPs"
        );
        // The same QP made contradictory outright: d0 <= -1 and d0 >= 1.
        let mut rng = Lcg(3);
        let n = 4;
        let qp = RandomQp {
            p: dense_csc(n, n, |r, c| (r == c).then_some(1.0)),
            a: dense_csc(2, n, |r, c| {
                (c == 0).then_some(if r == 0 { 1.0 } else { -1.0 })
            }),
            q: (0..n).map(|_| rng.next()).collect(),
            b: vec![-1.0, -1.0],
            n_eq: 0,
        };
        let (status, ..) = solve(&qp, None);
        assert_eq!(status, IpmStatus::Infeasible);
    }
}
