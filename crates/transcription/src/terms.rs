//! General problem terms given as expression tapes (traced from user expressions): a
//! running cost `L(x, u)` added to the diagonal `x'Qx + u'Ru`, a terminal cost
//! `phi(x_N, T)`, and path constraints `lo <= h(x, u) <= hi` at every node.
//!
//! Each term is a [`TermFunction`]: a vector function `r(v)` of one argument vector `v`
//! (`v = z = (x, u)` for running costs and path constraints, `v = (x, T)` for the terminal
//! cost) with three tapes: its value, its sparse Jacobian and the sparse Hessian of
//! `lam . r`. The structural patterns are the entries the tapes write.

use crate::problem::ProblemError;
use rusttraj_dynamics::Tape;
use std::cell::RefCell;
use std::sync::Arc;

thread_local! {
    /// Value and derivative buffers of the `add_*` methods (grown on demand, so
    /// evaluations allocate nothing once they are large enough).
    static BUFFERS: RefCell<(Vec<f64>, Vec<f64>)> = const { RefCell::new((Vec::new(), Vec::new())) };
}

/// Runs `f` on two zeroed buffers of lengths `a` and `b`.
fn with_buffers<R>(a: usize, b: usize, f: impl FnOnce(&mut [f64], &mut [f64]) -> R) -> R {
    BUFFERS.with_borrow_mut(|(va, vb)| {
        va.clear();
        va.resize(a, 0.0);
        vb.clear();
        vb.resize(b, 0.0);
        f(va, vb)
    })
}

/// A vector function `r(v)`, `v` of `n_in` entries and `r` of `n_out`, as tapes:
/// - `value`: argument `v`, output `r` (every entry written);
/// - `jacobian`: argument `v`, outputs `r` and `dr/dv` (`n_out * n_in`, row-major);
/// - `hessian`: arguments `v` and `lam` (`n_out`), output the Hessian of `lam . r`
///   (`n_in * n_in`, row-major, both triangles of the structural entries).
#[derive(Debug, Clone, PartialEq)]
pub struct TermFunction {
    n_in: usize,
    n_out: usize,
    value: Tape,
    jacobian: Tape,
    hessian: Tape,
    jac_pattern: Vec<bool>,
    hess_pattern: Vec<bool>,
}

impl TermFunction {
    /// Checks the tapes' shapes against each other; `name` prefixes every error. The
    /// function keeps the tapes optimised ([`Tape::optimised`]: the same values).
    pub fn new(
        name: &str,
        value: Tape,
        jacobian: Tape,
        hessian: Tape,
    ) -> Result<Self, ProblemError> {
        let bad = |what: String| ProblemError(format!("{name}: {what}"));
        let (&[n_in], &[n_out]) = (value.inputs(), value.outputs()) else {
            return Err(bad(format!(
                "value tape: expected one argument and one output, got arguments {:?} and \
                 outputs {:?}",
                value.inputs(),
                value.outputs()
            )));
        };
        let jac_len = n_out
            .checked_mul(n_in)
            .ok_or_else(|| bad("sizes overflow".into()))?;
        let hess_len = n_in
            .checked_mul(n_in)
            .ok_or_else(|| bad("sizes overflow".into()))?;
        for (what, tape, inputs, outputs) in [
            ("jacobian", &jacobian, vec![n_in], vec![n_out, jac_len]),
            ("hessian", &hessian, vec![n_in, n_out], vec![hess_len]),
        ] {
            if tape.inputs() != inputs || tape.outputs() != outputs {
                return Err(bad(format!(
                    "{what} tape: expected arguments {inputs:?} and outputs {outputs:?}, got \
                     {:?} and {:?}",
                    tape.inputs(),
                    tape.outputs()
                )));
            }
        }
        for (what, tape) in [("value", &value), ("jacobian", &jacobian)] {
            if let Some(i) = tape.written(0).iter().position(|w| !w) {
                return Err(bad(format!(
                    "{what} tape: output entry {i} is never written"
                )));
            }
        }
        let hess_pattern = hessian.written(0);
        if let Some(e) =
            (0..hess_len).find(|&e| hess_pattern[e] != hess_pattern[(e % n_in) * n_in + e / n_in])
        {
            return Err(bad(format!(
                "hessian tape: entry ({}, {}) is written but its mirror is not",
                e / n_in,
                e % n_in
            )));
        }
        Ok(TermFunction {
            n_in,
            n_out,
            jac_pattern: jacobian.written(1),
            hess_pattern,
            value: value.optimised(),
            jacobian: jacobian.optimised(),
            hessian: hessian.optimised(),
        })
    }

    /// Length of the argument `v`.
    pub fn n_in(&self) -> usize {
        self.n_in
    }

    /// Length of the value `r`.
    pub fn n_out(&self) -> usize {
        self.n_out
    }

    /// Structural entries of `dr/dv` (`n_out x n_in`, row-major).
    pub fn jacobian_pattern(&self) -> &[bool] {
        &self.jac_pattern
    }

    /// Structural entries of the Hessian of `lam . r` (`n_in x n_in`, symmetric).
    pub fn hessian_pattern(&self) -> &[bool] {
        &self.hess_pattern
    }

    /// `r(v)` into `out` (`n_out`).
    pub fn value(&self, v: &[f64], out: &mut [f64]) {
        self.value.eval(&[v], &mut [out]);
    }

    /// `r(v)` into `out` and `dr/dv` into `jac` (dense, `n_out * n_in`).
    pub fn jacobian(&self, v: &[f64], out: &mut [f64], jac: &mut [f64]) {
        jac.iter_mut().for_each(|x| *x = 0.0);
        self.jacobian.eval(&[v], &mut [out, jac]);
    }

    /// The Hessian of `lam . r` at `v` into `hess` (dense, `n_in * n_in`).
    pub fn hessian(&self, v: &[f64], lam: &[f64], hess: &mut [f64]) {
        hess.iter_mut().for_each(|x| *x = 0.0);
        self.hessian.eval(&[v, lam], &mut [hess]);
    }

    /// `out += scale * dr_0/dv` (for a scalar `r`); returns `r_0(v)`.
    pub fn add_gradient(&self, v: &[f64], scale: f64, out: &mut [f64]) -> f64 {
        with_buffers(self.n_out, self.n_out * self.n_in, |r, jac| {
            self.jacobian.eval(&[v], &mut [r, jac]);
            for (o, g) in out.iter_mut().zip(&jac[..self.n_in]) {
                *o += scale * g;
            }
            r[0]
        })
    }

    /// `out += ` the Hessian of `lam . r` at `v` (dense, `n_in * n_in`).
    pub fn add_hessian(&self, v: &[f64], lam: &[f64], out: &mut [f64]) {
        with_buffers(self.n_in * self.n_in, 0, |hess, _| {
            self.hessian.eval(&[v, lam], &mut [hess]);
            for (o, h) in out.iter_mut().zip(hess.iter()) {
                *o += h;
            }
        })
    }

    /// The first value `r_0(v)`.
    pub fn scalar_value(&self, v: &[f64]) -> f64 {
        with_buffers(self.n_out, 0, |r, _| {
            self.value.eval(&[v], &mut [r]);
            r[0]
        })
    }

    fn expect_sizes(&self, name: &str, n_in: usize, what: &str) -> Result<(), ProblemError> {
        if self.n_in != n_in {
            return Err(ProblemError(format!(
                "{name}: expected a function of {what} ({n_in} values), got one of {} values",
                self.n_in
            )));
        }
        Ok(())
    }
}

/// Path constraints `lo <= h(x, u) <= hi`, imposed at every node.
#[derive(Debug, Clone)]
pub struct PathConstraints {
    /// `h(z)`, `z = (x, u)`.
    pub h: TermFunction,
    /// Lower bounds (`-inf` for none).
    pub lo: Vec<f64>,
    /// Upper bounds (`+inf` for none).
    pub hi: Vec<f64>,
}

/// The general terms of a problem; all optional.
#[derive(Debug, Clone, Default)]
pub struct Terms {
    /// `L(x, u)`, a scalar added to `x'Qx + u'Ru` and quadratured like it.
    pub running_cost: Option<Arc<TermFunction>>,
    /// `phi(x_N, T)`, a scalar added to the objective.
    pub terminal_cost: Option<Arc<TermFunction>>,
    /// Path constraints at every node.
    pub path_constraints: Option<Arc<PathConstraints>>,
}

impl Terms {
    /// Checks the terms' sizes against a model with `nx` states and `nu` inputs.
    pub fn validate(&self, nx: usize, nu: usize) -> Result<(), ProblemError> {
        let nz = nx + nu;
        if let Some(l) = &self.running_cost {
            l.expect_sizes("running_cost", nz, "(x, u)")?;
            scalar("running_cost", l)?;
        }
        if let Some(phi) = &self.terminal_cost {
            phi.expect_sizes("terminal_cost", nx + 1, "(x, T)")?;
            scalar("terminal_cost", phi)?;
        }
        if let Some(p) = &self.path_constraints {
            p.h.expect_sizes("path_constraints", nz, "(x, u)")?;
            let nh = p.h.n_out();
            for (what, b) in [("lower", &p.lo), ("upper", &p.hi)] {
                if b.len() != nh {
                    return Err(ProblemError(format!(
                        "path_constraints: expected {nh} {what} bounds, got {}",
                        b.len()
                    )));
                }
                if b.iter().any(|v| v.is_nan()) {
                    return Err(ProblemError(format!(
                        "path_constraints: NaN {what} bound (use +-inf for none)"
                    )));
                }
            }
            if let Some(i) = (0..nh).find(|&i| p.lo[i] > p.hi[i]) {
                return Err(ProblemError(format!(
                    "path_constraints: row {i}: lower bound {} exceeds upper bound {}",
                    p.lo[i], p.hi[i]
                )));
            }
        }
        Ok(())
    }

    /// `L(z)`, 0 without a running cost.
    pub fn running_value(&self, z: &[f64]) -> f64 {
        self.running_cost
            .as_ref()
            .map_or(0.0, |l| l.scalar_value(z))
    }

    /// `out += grad L(z)`.
    pub fn add_running_gradient(&self, z: &[f64], out: &mut [f64]) {
        if let Some(l) = &self.running_cost {
            l.add_gradient(z, 1.0, out);
        }
    }

    /// `out += scale * hess L(z)` (dense `nz x nz`).
    pub fn add_running_hessian(&self, z: &[f64], scale: f64, out: &mut [f64]) {
        if let Some(l) = &self.running_cost {
            if scale != 0.0 {
                l.add_hessian(z, &[scale], out);
            }
        }
    }

    /// `out += sum_i lam_i hess h_i(z)` (dense `nz x nz`).
    pub fn add_path_hessian(&self, z: &[f64], lam: &[f64], out: &mut [f64]) {
        if let Some(p) = &self.path_constraints {
            p.h.add_hessian(z, lam, out);
        }
    }

    /// Structural entries (`nz x nz`) of the running cost's Hessian.
    pub fn running_hessian_pattern(&self, nz: usize) -> Vec<bool> {
        pattern_or_empty(self.running_cost.as_deref(), nz)
    }

    /// Structural entries (`nz x nz`) of the path constraints' Lagrangian Hessian.
    pub fn path_hessian_pattern(&self, nz: usize) -> Vec<bool> {
        pattern_or_empty(self.path_constraints.as_deref().map(|p| &p.h), nz)
    }

    /// Whether `other` has the same functions (the path constraints' bounds may differ):
    /// then a transcription's patterns hold for both.
    pub fn same_structure(&self, other: &Terms) -> bool {
        fn same<T>(a: &Option<Arc<T>>, b: &Option<Arc<T>>, eq: impl Fn(&T, &T) -> bool) -> bool {
            match (a, b) {
                (None, None) => true,
                (Some(a), Some(b)) => Arc::ptr_eq(a, b) || eq(a, b),
                _ => false,
            }
        }
        same(&self.running_cost, &other.running_cost, |a, b| a == b)
            && same(&self.terminal_cost, &other.terminal_cost, |a, b| a == b)
            && same(&self.path_constraints, &other.path_constraints, |a, b| {
                a.h == b.h
            })
    }

    /// Number of path-constraint rows per node.
    pub fn path_rows(&self) -> usize {
        self.path_constraints.as_ref().map_or(0, |p| p.h.n_out())
    }
}

fn pattern_or_empty(t: Option<&TermFunction>, n: usize) -> Vec<bool> {
    t.map_or_else(|| vec![false; n * n], |t| t.hessian_pattern().to_vec())
}

fn scalar(name: &str, t: &TermFunction) -> Result<(), ProblemError> {
    if t.n_out() != 1 {
        return Err(ProblemError(format!(
            "{name}: expected a scalar function, got {} outputs",
            t.n_out()
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::TermFunction;
    use rusttraj_dynamics::tape::{Tape, OP_NAMES};

    fn op(name: &str) -> i64 {
        OP_NAMES.iter().position(|n| *n == name).unwrap() as i64
    }

    fn tape(code: &[[i64; 4]], regs: usize, inputs: &[usize], outputs: &[usize]) -> Tape {
        Tape::new(code, &vec![0.0; code.len()], regs, inputs, outputs).unwrap()
    }

    /// `r(v) = v0 * v1` with gradient `(v1, v0)` and Hessian `lam [[0, 1], [1, 0]]`.
    fn product() -> (Tape, Tape, Tape) {
        let load = [[op("input"), 0, 0, 0], [op("input"), 1, 0, 1]];
        let mut value = load.to_vec();
        value.extend([[op("mul"), 2, 0, 1], [op("output"), 2, 0, 0]]);
        let mut jac = value.clone();
        jac.extend([[op("output"), 1, 1, 0], [op("output"), 0, 1, 1]]);
        let hess = [
            [op("input"), 0, 1, 0],
            [op("output"), 0, 0, 1],
            [op("output"), 0, 0, 2],
        ];
        (
            tape(&value, 3, &[2], &[1]),
            tape(&jac, 3, &[2], &[1, 2]),
            tape(&hess, 1, &[2, 1], &[4]),
        )
    }

    #[test]
    fn evaluates_value_jacobian_and_hessian() {
        let (v, j, h) = product();
        let t = TermFunction::new("running_cost", v, j, h).unwrap();
        let (mut r, mut jac, mut hess) = ([0.0], [9.0; 2], [9.0; 4]);
        t.jacobian(&[3.0, -2.0], &mut r, &mut jac);
        assert_eq!((r, jac), ([-6.0], [-2.0, 3.0]));
        t.hessian(&[3.0, -2.0], &[0.5], &mut hess);
        assert_eq!(hess, [0.0, 0.5, 0.5, 0.0]);
        assert_eq!(t.hessian_pattern(), [false, true, true, false]);
    }

    #[test]
    fn rejects_mismatched_tapes() {
        let (v, j, _) = product();
        let (_, _, h) = product();
        let err = TermFunction::new("terminal_cost", v.clone(), v, h)
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("terminal_cost: jacobian tape"), "{err}");
        let (_, _, h2) = product();
        assert!(TermFunction::new("x", product().0, j, h2).is_ok());
    }
}
