//! The QP Hessian `P`: its fixed upper-triangular pattern and its values each iteration,
//! from the exact Lagrangian Hessian (convexified) or from damped BFGS.

use crate::augment::WorkingSet;
use crate::bfgs::DenseBfgs;
use crate::convexify::{gershgorin_shift, InertiaTest, Regularization};
use crate::error::SqpError;
use crate::settings::{Convexification, HessianMode, SqpSettings};
use clarabel::algebra::CscMatrix;

/// Growth factor between the augmentation weights tried in one iteration.
const AUGMENTATION_GROWTH: f64 = 10.0;
/// Number of nonzero augmentation weights tried per iteration.
const AUGMENTATION_TRIALS: usize = 3;

/// Where the unconvexified values come from.
enum Source {
    /// Exact Hessian: `coo_to_p[k]` is the position in `P` of Hessian entry `k`.
    Exact {
        coo_to_p: Vec<usize>,
        values: Vec<f64>,
    },
    /// Dense BFGS on the full upper-triangular pattern.
    Bfgs(DenseBfgs),
}

/// The augmented-Lagrangian part: working set, `A_W'A_W` and the weights `rho`.
struct Augmentation {
    working_set: WorkingSet,
    gram: Vec<f64>,
    /// Weight in the current `P` (0 if none).
    rho: f64,
    /// First nonzero relative weight tried next iteration.
    rho_next: f64,
    rho_min: f64,
    rho_max: f64,
}

/// Produces the values of `P = base + delta I` with a fixed pattern, where `base` is the
/// Hessian `H` (or BFGS matrix), possibly plus the Gershgorin shift or `rho A_W'A_W`.
pub(crate) struct HessianModel {
    source: Source,
    convexification: Option<Convexification>,
    pattern: CscMatrix<f64>,
    diag: Vec<usize>,
    hess: Vec<f64>,
    base: Vec<f64>,
    row_sums: Vec<f64>,
    inertia: Option<InertiaTest>,
    augmentation: Option<Augmentation>,
    reg: Regularization,
    /// `P` holds the unconvexified `H` for the active-set solve's inertia control
    /// ([`Convexification::KktInertia`]); [`HessianModel::convexify`] has not run on it.
    unconvexified: bool,
}

/// Upper-triangular CSC pattern of the coordinates `(col, row)` plus the diagonal, with
/// the diagonal positions.
fn upper_pattern(n: usize, mut coords: Vec<(usize, usize)>) -> (CscMatrix<f64>, Vec<usize>) {
    coords.extend((0..n).map(|i| (i, i)));
    coords.sort_unstable();
    coords.dedup();
    let mut colptr = vec![0; n + 1];
    let mut rowval = Vec::with_capacity(coords.len());
    let mut diag = vec![0; n];
    for (pos, &(col, row)) in coords.iter().enumerate() {
        colptr[col + 1] += 1;
        rowval.push(row);
        if row == col {
            diag[col] = pos;
        }
    }
    for c in 0..n {
        colptr[c + 1] += colptr[c];
    }
    let nnz = rowval.len();
    (CscMatrix::new(n, n, colptr, rowval, vec![0.0; nnz]), diag)
}

impl HessianModel {
    /// Builds the pattern of `P`: the dense upper triangle (BFGS), or the transposed
    /// Hessian lower triangle plus the diagonal, plus the outer products of the rows of
    /// `A` (which has `n_eq` leading equality rows) for the augmented convexification.
    pub(crate) fn new(
        settings: &SqpSettings,
        hess_rows: &[usize],
        hess_cols: &[usize],
        a: &CscMatrix<f64>,
        n_eq: usize,
    ) -> Result<Self, SqpError> {
        let n = a.n;
        let (pattern, diag, source, convexification, mut augmentation) = match settings.hessian {
            HessianMode::Bfgs => {
                DenseBfgs::check_size(n)?;
                let coords = (0..n).flat_map(|c| (0..c).map(move |r| (c, r))).collect();
                let (pattern, diag) = upper_pattern(n, coords);
                (pattern, diag, Source::Bfgs(DenseBfgs::new(n)), None, None)
            }
            HessianMode::Exact => {
                if hess_rows.len() != hess_cols.len() {
                    return Err(SqpError::InvalidProblem(format!(
                        "Hessian structure has {} rows and {} columns",
                        hess_rows.len(),
                        hess_cols.len()
                    )));
                }
                if let Some(k) =
                    (0..hess_rows.len()).find(|&k| hess_rows[k] >= n || hess_cols[k] >= n)
                {
                    return Err(SqpError::InvalidProblem(format!(
                        "Hessian entry {k} at ({}, {}) is outside {n} x {n}",
                        hess_rows[k], hess_cols[k]
                    )));
                }
                let upper = |k: usize| {
                    let (r, c) = (hess_rows[k], hess_cols[k]);
                    (r.max(c), r.min(c))
                };
                let mut coords: Vec<(usize, usize)> = (0..hess_rows.len()).map(upper).collect();
                let augmentation = matches!(
                    settings.convexification,
                    Convexification::Augmented | Convexification::KktInertia
                )
                .then(|| WorkingSet::new(a, n_eq));
                if let Some(ws) = &augmentation {
                    coords.extend(ws.coordinates());
                }
                let (pattern, diag) = upper_pattern(n, coords);
                let coo_to_p = (0..hess_rows.len())
                    .map(|k| {
                        let (col, row) = upper(k);
                        let column = &pattern.rowval[pattern.colptr[col]..pattern.colptr[col + 1]];
                        pattern.colptr[col] + column.partition_point(|&r| r < row)
                    })
                    .collect();
                let source = Source::Exact {
                    coo_to_p,
                    values: vec![0.0; hess_rows.len()],
                };
                let augmentation = augmentation.map(|working_set| Augmentation {
                    working_set,
                    gram: Vec::new(),
                    rho: 0.0,
                    rho_next: settings.augmentation_init,
                    rho_min: settings.augmentation_init,
                    rho_max: settings.augmentation_max,
                });
                (
                    pattern,
                    diag,
                    source,
                    Some(settings.convexification),
                    augmentation,
                )
            }
        };
        let nnz = pattern.nzval.len();
        if let Some(aug) = &mut augmentation {
            aug.working_set.resolve(&pattern.colptr, &pattern.rowval);
            aug.gram = vec![0.0; nnz];
        }
        let inertia = match convexification {
            Some(
                Convexification::Augmented | Convexification::Inertia | Convexification::KktInertia,
            ) => Some(InertiaTest::new(&pattern)?),
            _ => None,
        };
        Ok(Self {
            source,
            convexification,
            pattern,
            diag,
            hess: vec![0.0; nnz],
            base: vec![0.0; nnz],
            row_sums: vec![0.0; n],
            inertia,
            augmentation,
            reg: Regularization::new(settings),
            unconvexified: false,
        })
    }

    /// Column pointers and row indices of the pattern of `P`.
    pub(crate) fn pattern(&self) -> (Vec<usize>, Vec<usize>) {
        (self.pattern.colptr.clone(), self.pattern.rowval.clone())
    }

    /// The buffer for the NLP's Hessian values, if the exact Hessian is used.
    pub(crate) fn exact_values_mut(&mut self) -> Option<&mut [f64]> {
        match &mut self.source {
            Source::Exact { values, .. } => Some(values),
            Source::Bfgs(_) => None,
        }
    }

    /// Regularisation `delta` currently in `P`.
    pub(crate) fn delta(&self) -> f64 {
        self.reg.current()
    }

    /// Augmentation weight `rho` currently in `P` (0 if none).
    pub(crate) fn rho(&self) -> f64 {
        self.augmentation.as_ref().map_or(0.0, |a| a.rho)
    }

    /// The working set of the augmented convexification: the QP rows `rows`.
    pub(crate) fn set_working_set(&mut self, rows: &[bool]) {
        if let Some(aug) = &mut self.augmentation {
            aug.working_set.set(rows);
        }
    }

    /// Computes `P` for a new iteration (after the exact values were written, if any) from
    /// the values `a` of the constraint matrix. False if no acceptable regularisation was
    /// found.
    pub(crate) fn fill(&mut self, a: &[f64], p: &mut [f64]) -> bool {
        self.load();
        self.unconvexified = false;
        match self.convexification {
            None => {}
            Some(Convexification::Gershgorin) => gershgorin_shift(
                &self.pattern.colptr,
                &self.pattern.rowval,
                &self.diag,
                &mut self.base,
                &mut self.row_sums,
            ),
            Some(Convexification::Augmented) => {
                return self.augmented(a, p);
            }
            Some(Convexification::Inertia) => return self.search(p),
            Some(Convexification::KktInertia) => {
                if let Some(aug) = &mut self.augmentation {
                    aug.rho = 0.0;
                }
                self.reg.clear();
                p.copy_from_slice(&self.hess);
                self.unconvexified = true;
                return true;
            }
        }
        let delta = self.reg.decayed();
        shifted(&self.base, &self.diag, delta, p);
        true
    }

    /// Writes the unconvexified values into `hess` and `base`.
    fn load(&mut self) {
        self.hess.fill(0.0);
        match &self.source {
            Source::Exact { coo_to_p, values } => {
                for (&pos, &v) in coo_to_p.iter().zip(values) {
                    self.hess[pos] += v;
                }
            }
            Source::Bfgs(bfgs) => {
                for col in 0..self.diag.len() {
                    for k in self.pattern.colptr[col]..self.pattern.colptr[col + 1] {
                        self.hess[k] = bfgs.get(self.pattern.rowval[k], col);
                    }
                }
            }
        }
        self.base.copy_from_slice(&self.hess);
    }

    /// Tries the relative weights `0, rho_next, 10 rho_next, 100 rho_next` without
    /// `delta`; on success `P` holds `H + rho A_W'A_W`. Otherwise `base` keeps the largest
    /// weight tried (for the `delta` search) and `rho_next` grows.
    fn try_augmentation(&mut self, a: &[f64], p: &mut [f64]) -> bool {
        let (Some(aug), Some(inertia)) = (&mut self.augmentation, &mut self.inertia) else {
            return false;
        };
        aug.rho = 0.0;
        // Relative weights: rho = 1 gives the normalised rows the magnitude of H (or 1).
        let scale = if aug.working_set.gram(a, &mut aug.gram) {
            max_abs(&self.hess).max(1.0)
        } else {
            0.0
        };
        let trials = if scale > 0.0 { AUGMENTATION_TRIALS } else { 0 };
        let mut relative = 0.0;
        for trial in 0..=trials {
            if trial > 0 {
                let next = if trial == 1 {
                    aug.rho_next
                } else {
                    AUGMENTATION_GROWTH * relative
                };
                if next > aug.rho_max {
                    break;
                }
                relative = next;
            }
            aug.rho = relative * scale;
            for ((b, &h), &g) in self.base.iter_mut().zip(&self.hess).zip(&aug.gram) {
                *b = h + aug.rho * g;
            }
            if inertia.is_definite(&self.base) {
                if trial == 1 {
                    aug.rho_next = (aug.rho_next / AUGMENTATION_GROWTH).max(aug.rho_min);
                } else if trial > 1 {
                    aug.rho_next = relative;
                }
                self.reg.clear();
                p.copy_from_slice(&self.base);
                return true;
            }
        }
        if trials > 0 {
            aug.rho_next = (AUGMENTATION_GROWTH * aug.rho_next).min(aug.rho_max);
        }
        false
    }

    /// `P = H + rho A_W'A_W` by [`HessianModel::try_augmentation`], else `base + delta I`
    /// with the smallest `delta > 0` of the trial sequence: the trial `delta = 0` would
    /// factorise the augmentation's last rejected matrix (`base`) a second time.
    fn augmented(&mut self, a: &[f64], p: &mut [f64]) -> bool {
        if self.augmentation.is_none() {
            return self.search(p);
        }
        if self.try_augmentation(a, p) {
            return true;
        }
        let Some(inertia) = &mut self.inertia else {
            return false;
        };
        let (base, diag) = (&self.base, &self.diag);
        self.reg.restart();
        while let Some(delta) = self.reg.next_trial() {
            shifted(base, diag, delta, p);
            if inertia.is_definite(p) {
                self.reg.accept();
                return true;
            }
        }
        false
    }

    /// The inertia-controlled `delta` search on `base`.
    fn search(&mut self, p: &mut [f64]) -> bool {
        let Some(inertia) = &mut self.inertia else {
            return false;
        };
        let (base, diag) = (&self.base, &self.diag);
        self.reg
            .search(|delta| {
                shifted(base, diag, delta, p);
                inertia.is_definite(p)
            })
            .is_some()
    }

    /// Convexifies an unconvexified `P` (see [`Convexification::KktInertia`]) as
    /// [`Convexification::Augmented`] does, adding the augmentation's term to `q`; no effect
    /// on a `P` convexified already. False if no regularisation was found.
    pub(crate) fn convexify(&mut self, a: &[f64], b: &[f64], p: &mut [f64], q: &mut [f64]) -> bool {
        if !self.unconvexified {
            return true;
        }
        self.unconvexified = false;
        let convex = self.augmented(a, p);
        self.augment_q(a, b, q);
        convex
    }

    /// After a failure: an unconvexified `P` convexified (without the augmentation's term
    /// in `q`, which the caller loads next), `P` without augmentation if it had some, else
    /// with a larger `delta`; false beyond `delta_max`.
    pub(crate) fn increase(&mut self, a: &[f64], p: &mut [f64]) -> bool {
        if self.unconvexified {
            self.unconvexified = false;
            return self.augmented(a, p);
        }
        if let Some(aug) = &mut self.augmentation {
            if aug.rho > 0.0 {
                aug.rho = 0.0;
                self.base.copy_from_slice(&self.hess);
                return self.search(p);
            }
        }
        match self.reg.increased() {
            Some(delta) => {
                shifted(&self.base, &self.diag, delta, p);
                true
            }
            None => false,
        }
    }

    /// Adds `value` to the diagonal of `P`.
    pub(crate) fn add_diagonal(&self, p: &mut [f64], value: f64) {
        for &k in &self.diag {
            p[k] += value;
        }
    }

    /// `q -= rho A_W'N b_W` for the current augmentation.
    pub(crate) fn augment_q(&self, a: &[f64], b: &[f64], q: &mut [f64]) {
        if let Some(aug) = self.augmentation.as_ref().filter(|aug| aug.rho > 0.0) {
            aug.working_set.add_to_q(aug.rho, a, b, q);
        }
    }

    /// `d' (rho A_W'N A_W) d`, the augmentation's share of `d'Pd`.
    pub(crate) fn augmentation_curvature(&self, a: &[f64], d: &[f64]) -> f64 {
        match self.augmentation.as_ref().filter(|aug| aug.rho > 0.0) {
            Some(aug) => aug.rho * aug.working_set.curvature(a, d),
            None => 0.0,
        }
    }

    /// Maps the duals of the augmented QP to those of the unmodified QP.
    pub(crate) fn correct_duals(&self, a: &[f64], d: &[f64], b: &[f64], z: &mut [f64]) {
        if let Some(aug) = self.augmentation.as_ref().filter(|aug| aug.rho > 0.0) {
            aug.working_set.correct_duals(aug.rho, a, d, b, z);
        }
    }

    /// Damped BFGS update with step `s` and Lagrangian-gradient change `r` (no-op for the
    /// exact Hessian).
    pub(crate) fn update(&mut self, s: &[f64], r: &[f64]) {
        if let Source::Bfgs(bfgs) = &mut self.source {
            bfgs.update(s, r);
        }
    }

    /// Whether [`HessianModel::update`] is used (so the caller must form `s` and `r`).
    pub(crate) fn is_quasi_newton(&self) -> bool {
        matches!(self.source, Source::Bfgs(_))
    }
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// `p = base + delta` on the diagonal positions.
fn shifted(base: &[f64], diag: &[usize], delta: f64, p: &mut [f64]) {
    p.copy_from_slice(base);
    for &k in diag {
        p[k] += delta;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_delta_search_after_a_failed_augmentation_does_not_refactorise_its_last_matrix() {
        // H = diag(1, [[1, 2], [2, 1]]) is indefinite on the null space of the one equality
        // row e_1', so no augmentation weight helps and P needs delta > 1.
        let settings = SqpSettings::default();
        let a = CscMatrix::new(1, 3, vec![0, 1, 1, 1], vec![0], vec![1.0]);
        let (rows, cols) = ([0, 1, 2, 2], [0, 1, 2, 1]);
        let mut model = HessianModel::new(&settings, &rows, &cols, &a, 1).unwrap();
        model
            .exact_values_mut()
            .unwrap()
            .copy_from_slice(&[1.0, 1.0, 1.0, 2.0]);
        model.set_working_set(&[true]);
        let mut p = vec![0.0; model.pattern().1.len()];
        assert!(model.fill(&a.nzval, &mut p));
        // The trial sequence without an earlier delta (IPOPT's): 1e-4, 1e-2, 1, 100.
        let delta = model.delta();
        assert!((delta - 100.0).abs() < 1e-9, "delta {delta}");
        // The largest weight tried stays in P: 100 relative to max |H| = 2.
        assert_eq!(model.rho(), 200.0);
        // Weights 0, 1, 10 and 100 (relative to max |H| = 2) are factorised once each, then
        // every delta of the sequence, but not the largest weight again with delta = 0.
        let factorizations = model.inertia.as_ref().unwrap().factorizations;
        assert_eq!(factorizations, 4 + 4);
        let dense = |i: usize, j: usize| {
            let (col, row) = (i.max(j), i.min(j));
            let k = model.pattern.colptr[col]
                + model.pattern.rowval[model.pattern.colptr[col]..model.pattern.colptr[col + 1]]
                    .partition_point(|&r| r < row);
            p[k]
        };
        // P = H + 100 * 2 * e_1 e_1' + delta I: the largest weight's Gram term stays.
        assert!((dense(0, 0) - (1.0 + 200.0 + delta)).abs() < 1e-12);
        assert!((dense(1, 1) - (1.0 + delta)).abs() < 1e-12);
        assert!((dense(2, 1) - 2.0).abs() < 1e-12);
    }
}
