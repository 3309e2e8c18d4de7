//! Solves with the KKT matrix of one working set through the factorisation of another's.
//!
//! The active-set KKT matrix `K(W)` (see the `active_set` module) holds every row: a row
//! `r` in `W` has its entries `a_r` and the equation `a_r d = b_r`, a row outside has the
//! decoupled equation `-z_r = 0`. Given the factorisation of `K0 = K(W0)`, a working set
//! `W` that differs from `W0` in a few rows is solved as the bordered system
//!
//! ```text
//! [ K0  B ] [ u ]   [ f ]
//! [ B'  0 ] [ w ] = [ g ]
//! ```
//!
//! with one border column per changed row (the Schur-complement method of Gill, Murray,
//! Saunders and Wright, as in QPSchur and qpOASES' sparse variant): a row joining `W` has
//! the column `[a_r; 0]`, whose unknown `w_r` is its multiplier (the row's own equation in
//! `K0` keeps its multiplier at zero); a row leaving `W` has the unit column `e_(n+r)`,
//! whose equation fixes its multiplier to zero while `w_r` absorbs the row's slack.
//! Eliminating `u = K0^-1 (f - B w)` leaves the dense Schur complement `S = -B' K0^-1 B`:
//! `S w = g - B' K0^-1 f`. Each border column costs one back-solve with `K0` when it is
//! added; a solve costs one back-solve, a dense `|B| x |B|` solve and `dim |B|` more
//! operations.
//!
//! The inertia of the bordered matrix `M` follows from Haynsworth's formula
//! `In(M) = In(K0) + In(S)`. If `K0` has the inertia of a working-set KKT matrix whose
//! Hessian is positive definite on the null space of its rows (`dim(P)` positive
//! eigenvalues, one negative per row), `M` has that property for `W` exactly when `S` has
//! one negative eigenvalue per joining row and one positive per leaving row: a joining row
//! adds a row to the working set (and its decoupled equation stays in `K0`), a leaving row
//! removes one and adds the pair `(z_r, w_r)` of inertia `(1, 1)`.

use clarabel::algebra::CscMatrix;
use clarabel::qdldl::QDLDLFactorisation;
use nalgebra::{DMatrix, DVector};

/// An LU pivot of the scaled `S` (see [`SchurComplement::update`], entries at most 1)
/// smaller than this marks `S` as singular: the working set's KKT matrix is then singular
/// or nearly so (a joining row dependent on the working rows gives a pivot of the order of
/// the static regularisation, 1e-10, relative to its column).
const PIVOT_RATIO: f64 = 1e-8;

/// The rows of `A` as lists of `(column, position in A.nzval)`, columns ascending.
pub(crate) struct RowIndex {
    start: Vec<usize>,
    entries: Vec<(usize, usize)>,
}

impl RowIndex {
    /// The row index of `a`.
    pub(crate) fn new(a: &CscMatrix<f64>) -> Self {
        let mut start = vec![0; a.m + 1];
        for &r in &a.rowval {
            start[r + 1] += 1;
        }
        for r in 0..a.m {
            start[r + 1] += start[r];
        }
        let mut next = start.clone();
        let mut entries = vec![(0, 0); a.rowval.len()];
        for col in 0..a.n {
            for k in a.colptr[col]..a.colptr[col + 1] {
                let r = a.rowval[k];
                entries[next[r]] = (col, k);
                next[r] += 1;
            }
        }
        Self { start, entries }
    }

    /// The `(column, position in A.nzval)` pairs of row `r`.
    pub(crate) fn row(&self, r: usize) -> &[(usize, usize)] {
        &self.entries[self.start[r]..self.start[r + 1]]
    }
}

/// A row where the working set differs from the factorised one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Border {
    row: usize,
    /// In the working set but not in the factorised one.
    joins: bool,
}

/// How [`SchurComplement::update`] ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Bordering {
    /// The bordered system is ready to solve.
    Ready,
    /// `S` is singular or not finite (borders cleared).
    Singular,
    /// The inertia check was asked for and `S` has the wrong inertia (borders kept): the
    /// working set's Hessian is not positive definite on the null space of its rows.
    WrongInertia,
}

/// The border columns of the changed rows, their back-solves and the Schur complement.
#[derive(Default)]
pub(crate) struct SchurComplement {
    borders: Vec<Border>,
    /// `K0^-1 b` for each border column `b`.
    columns: Vec<Vec<f64>>,
    /// LU factors of `S`, if there are borders.
    lu: Option<nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>>,
    /// The scale `D_i` of each border column in the factorised `D S D`.
    column_scale: Vec<f64>,
    /// Back-solves with `K0` done (border columns and solves).
    pub back_solves: usize,
}

/// The factorised matrix a [`SchurComplement`] borders, and what it needs of the QP.
pub(crate) struct Base<'a> {
    pub factor: &'a mut QDLDLFactorisation<f64>,
    /// Working set of `factor`.
    pub working: &'a [bool],
    pub a: &'a CscMatrix<f64>,
    pub rows: &'a RowIndex,
}

impl SchurComplement {
    /// Number of border rows.
    pub(crate) fn len(&self) -> usize {
        self.borders.len()
    }

    /// Forgets all borders (the factorised working set is the current one).
    pub(crate) fn clear(&mut self) {
        self.borders.clear();
        self.columns.clear();
        self.lu = None;
    }

    /// The border columns that `working` would add to the current ones.
    pub(crate) fn new_columns(&self, base: &[bool], working: &[bool]) -> usize {
        base.iter()
            .zip(working)
            .enumerate()
            .filter(|&(r, (b, w))| b != w && !self.borders.iter().any(|x| x.row == r))
            .count()
    }

    /// Borders the factorised matrix for `working`: keeps the columns of rows still
    /// changed, back-solves the new ones and factorises `S`. With `check_inertia` (and
    /// `K0` of the inertia described in the module documentation), also checks that `S` has
    /// one negative eigenvalue per joining row.
    pub(crate) fn update(
        &mut self,
        base: &mut Base<'_>,
        working: &[bool],
        check_inertia: bool,
    ) -> Bordering {
        let n = base.a.n;
        let dim = base.factor.D.len();
        let mut borders = Vec::new();
        let mut columns = Vec::new();
        for (row, (&b, &w)) in base.working.iter().zip(working).enumerate() {
            if b == w {
                continue;
            }
            let border = Border { row, joins: w };
            let column = match self.borders.iter().position(|x| *x == border) {
                Some(i) => std::mem::take(&mut self.columns[i]),
                None => {
                    let mut column = vec![0.0; dim];
                    if border.joins {
                        for &(col, k) in base.rows.row(row) {
                            column[col] = base.a.nzval[k];
                        }
                    } else {
                        column[n + row] = 1.0;
                    }
                    base.factor.solve(&mut column);
                    self.back_solves += 1;
                    column
                }
            };
            borders.push(border);
            columns.push(column);
        }
        self.borders = borders;
        self.columns = columns;
        self.lu = None;
        let k = self.borders.len();
        if k == 0 {
            return Bordering::Ready;
        }
        // S is factorised scaled, `D S D` with `D_i = 1 / sqrt(|b_i| |K0^-1 b_i|)`: its
        // entries are then at most 1 in magnitude (Cauchy-Schwarz), so that the pivot test
        // is relative to each column's own size. Unscaled, against the largest column, a
        // leaving row (whose column, the multipliers' sensitivity to it, can be 1e8 long)
        // made a well-posed joining row's pivot of 1e-2 look singular: on the ballbot's
        // one_obstacle from the zero guess most refactorisations between Schur updates were
        // these.
        let column_scale: Vec<f64> = self
            .borders
            .iter()
            .zip(&self.columns)
            .map(|(&border, column)| (border_norm(border, base) * norm(column)).sqrt().recip())
            .collect();
        if !column_scale.iter().all(|c| c.is_finite()) {
            self.clear();
            return Bordering::Singular;
        }
        let s = DMatrix::from_fn(k, k, |i, j| {
            -border_dot(self.borders[i], base, &self.columns[j]) * column_scale[i] * column_scale[j]
        });
        // A congruence: the scaled S has the inertia of S.
        let negative = check_inertia.then(|| negative_eigenvalues(&s));
        let lu = s.lu();
        let smallest = lu
            .lu_internal()
            .diagonal()
            .iter()
            .fold(f64::INFINITY, |m, v| m.min(v.abs()));
        if !(smallest.is_finite() && smallest > PIVOT_RATIO) {
            self.clear();
            return Bordering::Singular;
        }
        self.column_scale = column_scale;
        self.lu = Some(lu);
        let joining = self.borders.iter().filter(|b| b.joins).count();
        match negative {
            Some(count) if count != joining => Bordering::WrongInertia,
            _ => Bordering::Ready,
        }
    }

    /// Overwrites `res`, a right-hand side of the current working set's KKT system, with
    /// that system's solution (through `K0`, regularised as it was factorised).
    pub(crate) fn solve(&mut self, base: &mut Base<'_>, res: &mut [f64]) {
        let n = base.a.n;
        let Some(lu) = self.lu.as_ref() else {
            base.factor.solve(res);
            self.back_solves += 1;
            return;
        };
        let k = self.borders.len();
        // g: the joining rows' equations; a leaving row's multiplier is -res (its
        // equation in K(W) is -z_r = res), set after the solve.
        let mut g = DVector::zeros(k);
        let mut leaving = vec![0.0; k];
        for (i, border) in self.borders.iter().enumerate() {
            let slot = &mut res[n + border.row];
            if border.joins {
                g[i] = *slot;
            } else {
                leaving[i] = -*slot;
            }
            *slot = 0.0;
        }
        base.factor.solve(res);
        self.back_solves += 1;
        for (i, &border) in self.borders.iter().enumerate() {
            g[i] -= border_dot(border, base, res);
        }
        // S w = g as (D S D) (D^-1 w) = D g.
        for (g, &c) in g.iter_mut().zip(&self.column_scale) {
            *g *= c;
        }
        lu.solve_mut(&mut g);
        for (g, &c) in g.iter_mut().zip(&self.column_scale) {
            *g *= c;
        }
        for (column, &w) in self.columns.iter().zip(g.iter()) {
            for (u, &c) in res.iter_mut().zip(column) {
                *u -= w * c;
            }
        }
        for ((border, &w), &z) in self.borders.iter().zip(g.iter()).zip(&leaving) {
            res[n + border.row] = if border.joins { w } else { z };
        }
    }
}

/// The number of negative eigenvalues of the symmetric part of `s`.
fn negative_eigenvalues(s: &DMatrix<f64>) -> usize {
    let symmetric = (s + s.transpose()) * 0.5;
    symmetric
        .symmetric_eigenvalues()
        .iter()
        .filter(|&&v| v < 0.0)
        .count()
}

/// The Euclidean norm of `v`.
fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// `|b|` for the border column `b` of `border`.
fn border_norm(border: Border, base: &Base<'_>) -> f64 {
    if border.joins {
        let row = base.rows.row(border.row);
        row.iter()
            .map(|&(_, k)| base.a.nzval[k].powi(2))
            .sum::<f64>()
            .sqrt()
    } else {
        1.0
    }
}

/// `b' v` for the border column `b` of `border`.
fn border_dot(border: Border, base: &Base<'_>, v: &[f64]) -> f64 {
    if border.joins {
        base.rows
            .row(border.row)
            .iter()
            .map(|&(col, k)| base.a.nzval[k] * v[col])
            .sum()
    } else {
        v[base.a.n + border.row]
    }
}

/// How many back-solves with `factor` cost as much as its numeric factorisation, from the
/// column counts `c_j` of `L`: an up-looking `LDL'` does about `sum c_j^2` multiply-adds,
/// a back-solve `2 nnz(L)` plus `3 dim` for the permutations and the diagonal.
pub(crate) fn solves_per_factorization(factor: &QDLDLFactorisation<f64>) -> f64 {
    let colptr = &factor.L.colptr;
    let factorization: f64 = colptr
        .windows(2)
        .map(|w| ((w[1] - w[0]) as f64).powi(2))
        .sum();
    let solve = 2.0 * factor.L.nnz() as f64 + 3.0 * factor.D.len() as f64;
    factorization / solve.max(1.0)
}
