//! A model given as expression tapes (a user model, e.g. traced from CasADi expressions):
//! `f`, `f` with its sparse Jacobian, and the sparse Hessian of `lam . f`, each a
//! [`Tape`], evaluated in Rust. The structural patterns are the entries the tapes write.

use crate::facts::ModelFacts;
use crate::params::ParamError;
use crate::tape::{Strided, Tape, TapeError};
use crate::Dynamics;

/// The descriptive facts of a tape model.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelInfo {
    /// The model's name.
    pub name: String,
    /// State names, in order (their count is `nx`).
    pub state_names: Vec<String>,
    /// Input names, in order (their count is `nu`).
    pub input_names: Vec<String>,
    /// Named parameters and their values, passed to every tape as its last argument.
    pub parameters: Vec<(String, f64)>,
    /// The planar position map, if the model has one.
    pub planar_position: Option<[(usize, f64); 2]>,
    /// Units, default tracking weights, rest input and angle states.
    pub facts: ModelFacts,
}

/// A model whose `f` and derivatives are tapes:
/// - `f`: arguments `(x, u, p)`, output `f` (`nx`, every entry written);
/// - `jacobian`: arguments `(x, u, p)`, outputs `f` (`nx`) and `[df/dx | df/du]`
///   (`nx * nz`, row-major, structural entries only);
/// - `hessian`: arguments `(x, u, lam, p)`, output the Hessian of `lam . f` in `(x, u)`
///   (`nz * nz`, row-major, both triangles of the structural entries).
#[derive(Debug, Clone)]
pub struct TapeModel {
    info: ModelInfo,
    values: Vec<f64>,
    f: Tape,
    jacobian: Tape,
    hessian: Tape,
    jac_pattern: Vec<bool>,
    hess_pattern: Vec<bool>,
}

fn expect_shape(
    name: &str,
    tape: &Tape,
    inputs: &[usize],
    outputs: &[usize],
) -> Result<(), TapeError> {
    if tape.inputs() != inputs || tape.outputs() != outputs {
        return Err(TapeError(format!(
            "{name}: expected arguments {inputs:?} and outputs {outputs:?}, got {:?} and {:?}",
            tape.inputs(),
            tape.outputs()
        )));
    }
    Ok(())
}

impl TapeModel {
    /// Checks the tapes' shapes against `info` and that `f` is written in full; the model
    /// keeps the tapes optimised ([`Tape::optimised`]: the same values from fewer
    /// instructions).
    pub fn new(info: ModelInfo, f: Tape, jacobian: Tape, hessian: Tape) -> Result<Self, TapeError> {
        let (nx, nu, np) = (
            info.state_names.len(),
            info.input_names.len(),
            info.parameters.len(),
        );
        let nz = nx + nu;
        if nx == 0 {
            return Err(TapeError(
                "state_names: a model needs at least one state".into(),
            ));
        }
        expect_shape("f", &f, &[nx, nu, np], &[nx])?;
        expect_shape("jacobian", &jacobian, &[nx, nu, np], &[nx, nx * nz])?;
        expect_shape("hessian", &hessian, &[nx, nu, nx, np], &[nz * nz])?;
        for (name, tape) in [("f", &f), ("jacobian", &jacobian)] {
            if let Some(i) = tape.written(0).iter().position(|w| !w) {
                return Err(TapeError(format!(
                    "{name}: output entry {i} of f is never written"
                )));
            }
        }
        if let Some([(ix, _), (iy, _)]) = info.planar_position {
            if ix >= nx || iy >= nx {
                return Err(TapeError(format!(
                    "planar_position: state indices must be below {nx}, got ({ix}, {iy})"
                )));
            }
        }
        info.facts.validate(nx, nu).map_err(TapeError)?;
        let hess_pattern = hessian.written(0);
        if let Some(e) =
            (0..nz * nz).find(|&e| hess_pattern[e] != hess_pattern[(e % nz) * nz + e / nz])
        {
            return Err(TapeError(format!(
                "hessian: entry ({}, {}) is written but its mirror is not",
                e / nz,
                e % nz
            )));
        }
        Ok(TapeModel {
            values: info.parameters.iter().map(|(_, v)| *v).collect(),
            jac_pattern: jacobian.written(1),
            hess_pattern,
            info,
            f: f.optimised(),
            jacobian: jacobian.optimised(),
            hessian: hessian.optimised(),
        })
    }

    /// The same model with the named parameters set to new values.
    pub fn with_parameters(&self, overrides: &[(&str, f64)]) -> Result<Self, ParamError> {
        let mut model = self.clone();
        for &(name, value) in overrides {
            let slot = model
                .info
                .parameters
                .iter()
                .position(|(n, _)| n == name)
                .ok_or_else(|| ParamError::Unknown {
                    name: name.to_string(),
                    allowed: self
                        .info
                        .parameters
                        .iter()
                        .map(|(n, _)| n.clone())
                        .collect(),
                })?;
            if !value.is_finite() {
                return Err(ParamError::Invalid {
                    name: name.to_string(),
                    value,
                    expected: "a finite number",
                });
            }
            model.info.parameters[slot].1 = value;
            model.values[slot] = value;
        }
        Ok(model)
    }

    /// The arguments `(x, u, p)` of every point of `zs` (rows `z = (x, u)`).
    fn point_args<'a>(&'a self, zs: &'a [f64]) -> [Strided<'a>; 3] {
        let [x, u] = Strided::state_and_input(zs, self.nx(), self.nz());
        [
            x,
            u,
            Strided {
                data: &self.values,
                offset: 0,
                stride: 0,
            },
        ]
    }

    /// The model's descriptive facts.
    pub fn info(&self) -> &ModelInfo {
        &self.info
    }

    /// Instruction counts of the `f`, Jacobian and Hessian tapes.
    pub fn tape_lengths(&self) -> [usize; 3] {
        [self.f.len(), self.jacobian.len(), self.hessian.len()]
    }
}

impl Dynamics for TapeModel {
    fn name(&self) -> &str {
        &self.info.name
    }
    fn nx(&self) -> usize {
        self.info.state_names.len()
    }
    fn nu(&self) -> usize {
        self.info.input_names.len()
    }
    fn state_names(&self) -> Vec<&str> {
        self.info.state_names.iter().map(String::as_str).collect()
    }
    fn input_names(&self) -> Vec<&str> {
        self.info.input_names.iter().map(String::as_str).collect()
    }
    fn f(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
        let (nx, nu) = (self.nx(), self.nu());
        self.f
            .eval(&[&x[..nx], &u[..nu], &self.values], &mut [&mut out[..nx]]);
    }
    fn jacobian(&self, x: &[f64], u: &[f64], out: &mut [f64], jac: &mut [f64]) {
        let (nx, nu) = (self.nx(), self.nu());
        let jac = &mut jac[..nx * (nx + nu)];
        jac.iter_mut().for_each(|v| *v = 0.0);
        self.jacobian.eval(
            &[&x[..nx], &u[..nu], &self.values],
            &mut [&mut out[..nx], jac],
        );
    }
    fn hessian(&self, x: &[f64], u: &[f64], lam: &[f64], hess: &mut [f64]) {
        let (nx, nu) = (self.nx(), self.nu());
        let hess = &mut hess[..(nx + nu) * (nx + nu)];
        hess.iter_mut().for_each(|v| *v = 0.0);
        self.hessian
            .eval(&[&x[..nx], &u[..nu], &lam[..nx], &self.values], &mut [hess]);
    }
    fn f_many(&self, zs: &[f64], out: &mut [f64]) {
        let (nx, nz) = (self.nx(), self.nz());
        let count = zs.len() / nz;
        self.f
            .eval_many(count, &self.point_args(zs), &mut [&mut out[..count * nx]]);
    }
    fn jacobian_many(&self, zs: &[f64], out: &mut [f64], jac: &mut [f64]) {
        let (nx, nz) = (self.nx(), self.nz());
        let count = zs.len() / nz;
        let jac = &mut jac[..count * nx * nz];
        jac.iter_mut().for_each(|v| *v = 0.0);
        self.jacobian.eval_many(
            count,
            &self.point_args(zs),
            &mut [&mut out[..count * nx], jac],
        );
    }
    fn hessian_many(&self, zs: &[f64], lams: &[f64], hess: &mut [f64]) {
        let (nx, nz) = (self.nx(), self.nz());
        let count = zs.len() / nz;
        let hess = &mut hess[..count * nz * nz];
        hess.iter_mut().for_each(|v| *v = 0.0);
        let [x, u, p] = self.point_args(zs);
        let lam = Strided {
            data: lams,
            offset: 0,
            stride: nx,
        };
        self.hessian.eval_many(count, &[x, u, lam, p], &mut [hess]);
    }
    fn jacobian_pattern(&self) -> Vec<bool> {
        self.jac_pattern.clone()
    }
    fn hessian_pattern(&self) -> Vec<bool> {
        self.hess_pattern.clone()
    }
    fn planar_position(&self) -> Option<[(usize, f64); 2]> {
        self.info.planar_position
    }
    fn facts(&self) -> ModelFacts {
        self.info.facts.clone()
    }
    fn parameters(&self) -> Vec<(&str, f64)> {
        self.info
            .parameters
            .iter()
            .map(|(n, v)| (n.as_str(), *v))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::{ModelInfo, TapeModel};
    use crate::facts::ModelFacts;
    use crate::tape::{Tape, OP_NAMES};
    use crate::Dynamics;

    fn op(name: &str) -> i64 {
        OP_NAMES.iter().position(|n| *n == name).unwrap() as i64
    }

    /// `xdot = k * x * u` with one parameter `k`, written as tapes by hand.
    fn scaled_product() -> TapeModel {
        let info = ModelInfo {
            name: "product".into(),
            state_names: vec!["x".into()],
            input_names: vec!["u".into()],
            parameters: vec![("k".into(), 2.0)],
            planar_position: None,
            facts: ModelFacts::plain(1, 1),
        };
        let load = vec![
            [op("input"), 0, 0, 0],
            [op("input"), 1, 1, 0],
            [op("input"), 2, 2, 0],
        ];
        let mut f = load.clone();
        f.extend([
            [op("mul"), 0, 0, 1],
            [op("mul"), 0, 0, 2],
            [op("output"), 0, 0, 0],
        ]);
        // f and [k u, k x]
        let mut j = load.clone();
        j.extend([
            [op("mul"), 3, 0, 1],
            [op("mul"), 3, 3, 2],
            [op("output"), 3, 0, 0],
            [op("mul"), 3, 1, 2],
            [op("output"), 3, 1, 0],
            [op("mul"), 3, 0, 2],
            [op("output"), 3, 1, 1],
        ]);
        // d2(lam k x u)/dx du = lam k, both triangles
        let h = vec![
            [op("input"), 0, 2, 0],
            [op("input"), 1, 3, 0],
            [op("mul"), 0, 0, 1],
            [op("output"), 0, 0, 1],
            [op("output"), 0, 0, 2],
        ];
        let tape = |code: &[[i64; 4]], regs, inputs: &[usize], outputs: &[usize]| {
            Tape::new(code, &vec![0.0; code.len()], regs, inputs, outputs).unwrap()
        };
        TapeModel::new(
            info,
            tape(&f, 3, &[1, 1, 1], &[1]),
            tape(&j, 4, &[1, 1, 1], &[1, 2]),
            tape(&h, 2, &[1, 1, 1, 1], &[4]),
        )
        .unwrap()
    }

    #[test]
    fn evaluates_and_overrides_parameters() {
        let m = scaled_product();
        let (mut f, mut jac, mut hess) = ([0.0], [9.0; 2], [9.0; 4]);
        m.jacobian(&[3.0], &[0.5], &mut f, &mut jac);
        assert_eq!((f, jac), ([3.0], [1.0, 6.0]));
        m.hessian(&[3.0], &[0.5], &[-1.5], &mut hess);
        assert_eq!(hess, [0.0, -3.0, -3.0, 0.0]);
        assert_eq!(m.hessian_pattern(), vec![false, true, true, false]);
        let m = m.with_parameters(&[("k", 4.0)]).unwrap();
        m.f(&[3.0], &[0.5], &mut f);
        assert_eq!(f, [6.0]);
        assert_eq!(m.parameters(), vec![("k", 4.0)]);
        let err = m.with_parameters(&[("q", 1.0)]).unwrap_err().to_string();
        assert!(err.contains("'q'") && err.contains("k"), "{err}");
    }

    #[test]
    fn many_points_equal_single_points() {
        let m = scaled_product();
        let zs = [3.0, 0.5, -1.0, 2.0, 0.25, 4.0, 7.0, -0.5, 1.5, 1.0];
        let lams = [-1.5, 0.5, 2.0, -1.0, 3.0];
        let (mut f, mut jac, mut hess) = ([0.0; 5], [9.0; 10], [9.0; 20]);
        m.f_many(&zs, &mut f);
        let mut f2 = [0.0; 5];
        m.jacobian_many(&zs, &mut f2, &mut jac);
        m.hessian_many(&zs, &lams, &mut hess);
        for p in 0..5 {
            let (mut f1, mut j1, mut h1) = ([0.0], [0.0; 2], [0.0; 4]);
            m.jacobian(
                &zs[2 * p..2 * p + 1],
                &zs[2 * p + 1..2 * p + 2],
                &mut f1,
                &mut j1,
            );
            m.hessian(
                &zs[2 * p..2 * p + 1],
                &zs[2 * p + 1..2 * p + 2],
                &lams[p..p + 1],
                &mut h1,
            );
            assert_eq!((f[p], f2[p]), (f1[0], f1[0]));
            assert_eq!(jac[2 * p..2 * p + 2], j1);
            assert_eq!(hess[4 * p..4 * p + 4], h1);
        }
    }

    #[test]
    fn rejects_mismatched_tapes() {
        let m = scaled_product();
        let mut info = m.info().clone();
        info.state_names.push("y".into());
        let err = TapeModel::new(info, m.f.clone(), m.jacobian.clone(), m.hessian.clone())
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("f: expected arguments [2, 1, 1]"), "{err}");
    }
}
