//! `_core.Model`: a robot model by name, with batched `f`, Jacobians and Hessians.

use crate::facts::PyModelFacts;
use crate::registry;
use crate::tape::PyTape;
use numpy::ndarray::{Array, Dimension, ShapeBuilder};
use numpy::{IntoPyArray, PyArray2, PyArray3, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyMemoryError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use rusttraj_dynamics::{Ballbot, Dynamics, ModelInfo, TapeModel};
use std::collections::HashMap;
use std::sync::Arc;

/// Builds a built-in model by name with parameter overrides.
fn build_model(name: &str, params: &HashMap<String, f64>) -> PyResult<Model> {
    let entry = registry::find(name)?;
    let overrides: Vec<(&str, f64)> = params.iter().map(|(k, v)| (k.as_str(), *v)).collect();
    let (inner, ballbot) =
        (entry.build)(&overrides).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(Model {
        inner,
        ballbot,
        built_in: Some(entry),
    })
}

/// A robot model (Rust): a built-in one by name, or a user model from tapes. Python wraps
/// it in `rusttraj.Ballbot`, `rusttraj.Quadrotor` or a user model.
#[pyclass(module = "rusttraj._core", frozen)]
pub struct Model {
    pub(crate) inner: Arc<dyn Dynamics>,
    /// The concrete ballbot, for its mechanics helpers (mass matrix, energy, ...).
    ballbot: Option<Ballbot>,
    /// The registry entry of a built-in model (`None` for a user model).
    pub(crate) built_in: Option<&'static registry::BuiltIn>,
}

/// Checks a `(K, n)` batch and returns `K`.
fn batch_rows(name: &str, a: &PyReadonlyArray2<f64>, n: usize) -> PyResult<usize> {
    let shape = a.shape();
    if shape[1] != n {
        return Err(PyValueError::new_err(format!(
            "{name}: expected shape (K, {n}), got ({}, {})",
            shape[0], shape[1]
        )));
    }
    Ok(shape[0])
}

fn same_rows(name: &str, k: usize, other: usize) -> PyResult<()> {
    if k != other {
        return Err(PyValueError::new_err(format!(
            "{name}: expected {k} rows (one per state row), got {other}"
        )));
    }
    Ok(())
}

/// Zeros for a batch of `k` results of `width` values each, allocated fallibly: the size
/// comes from the caller, so running out of memory is a `MemoryError`, not an abort.
fn batch_zeros(k: usize, width: usize) -> PyResult<Vec<f64>> {
    let too_big = || {
        PyMemoryError::new_err(format!(
            "x: a batch of K = {k} points needs {} values ({:.1} GiB) for the result, which \
             could not be allocated; pass fewer points per call",
            k.saturating_mul(width),
            k as f64 * width as f64 * 8.0 / f64::from(1u32 << 30)
        ))
    };
    let len = k.checked_mul(width).ok_or_else(too_big)?;
    let mut v = Vec::new();
    v.try_reserve_exact(len).map_err(|_| too_big())?;
    v.resize(len, 0.0);
    Ok(v)
}

/// `values` as an array of shape `dim` (their lengths agree by construction).
fn shaped<D: Dimension, S: ShapeBuilder<Dim = D>>(
    values: Vec<f64>,
    dim: S,
) -> PyResult<Array<f64, D>> {
    Array::from_shape_vec(dim, values).map_err(|e| PyValueError::new_err(e.to_string()))
}

impl Model {
    fn ballbot_state(&self, x: &[f64]) -> PyResult<&Ballbot> {
        let b = self.ballbot.as_ref().ok_or_else(|| {
            PyValueError::new_err(format!(
                "model: only the ballbot has this; this is the {}",
                self.inner.name()
            ))
        })?;
        if x.len() != 10 {
            return Err(PyValueError::new_err(format!(
                "x: expected shape (10,), got ({},)",
                x.len()
            )));
        }
        Ok(b)
    }
}

#[pymethods]
impl Model {
    #[new]
    #[pyo3(signature = (name, params = None))]
    fn new(name: &str, params: Option<HashMap<String, f64>>) -> PyResult<Self> {
        build_model(name, &params.unwrap_or_default())
    }

    /// Pickle and copy support: a built-in model is rebuilt from its name and all its
    /// parameters (a user model pickles through its Python wrapper, which keeps the tapes).
    fn __getnewargs__(&self) -> PyResult<(String, HashMap<String, f64>)> {
        if self.built_in.is_none() {
            return Err(PyTypeError::new_err(
                "pickle: a user model's core pickles through rusttraj's UserModel, not alone",
            ));
        }
        Ok((
            self.inner.name().to_string(),
            self.inner
                .parameters()
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
        ))
    }

    /// A user model from its tapes: `f (x, u, p) -> f`, `jacobian (x, u, p) -> (f, df/dz)`
    /// and `hessian (x, u, lam, p) -> d2(lam . f)/dz2` (see `rusttraj_dynamics::TapeModel`).
    #[staticmethod]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (name, state_names, input_names, parameters, planar_position, facts, f, jacobian, hessian))]
    fn from_tapes(
        name: String,
        state_names: Vec<String>,
        input_names: Vec<String>,
        parameters: Vec<(String, f64)>,
        planar_position: Option<[(usize, f64); 2]>,
        facts: &PyModelFacts,
        f: &PyTape,
        jacobian: &PyTape,
        hessian: &PyTape,
    ) -> PyResult<Self> {
        let info = ModelInfo {
            name,
            state_names,
            input_names,
            parameters,
            planar_position,
            facts: facts.inner.clone(),
        };
        let model = TapeModel::new(
            info,
            f.inner.clone(),
            jacobian.inner.clone(),
            hessian.inner.clone(),
        )
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(Model {
            inner: Arc::new(model),
            ballbot: None,
            built_in: None,
        })
    }

    /// Units, default TVLQR weights, rest input and angle states.
    #[getter]
    fn facts(&self) -> PyModelFacts {
        PyModelFacts {
            inner: self.inner.facts(),
        }
    }

    /// The names of the model's preset tasks (none for a user model).
    #[getter]
    fn task_names(&self) -> Vec<&'static str> {
        self.built_in.map_or_else(Vec::new, |b| b.tasks.to_vec())
    }

    /// The model's name.
    #[getter]
    fn name(&self) -> String {
        self.inner.name().to_string()
    }

    /// Number of states.
    #[getter]
    fn nx(&self) -> usize {
        self.inner.nx()
    }

    /// Number of inputs.
    #[getter]
    fn nu(&self) -> usize {
        self.inner.nu()
    }

    /// State names, in order.
    #[getter]
    fn state_names(&self) -> Vec<String> {
        self.inner
            .state_names()
            .iter()
            .map(|s| s.to_string())
            .collect()
    }

    /// Input names, in order.
    #[getter]
    fn input_names(&self) -> Vec<String> {
        self.inner
            .input_names()
            .iter()
            .map(|s| s.to_string())
            .collect()
    }

    /// The physical parameters as `{name: value}`.
    fn parameters(&self) -> Vec<(String, f64)> {
        self.inner
            .parameters()
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect()
    }

    /// Linear map from the state to the planar position, `[(index, scale), (index, scale)]`,
    /// or `None` for a model without one.
    fn planar_position(&self) -> Option<Vec<(usize, f64)>> {
        self.inner.planar_position().map(|p| p.to_vec())
    }

    /// Ballbot only: the 5x5 mass matrix `M(q)`, `q = (phi_r, phi_p, phi_y, th_x, th_y)`.
    fn mass_matrix(&self, x: Vec<f64>) -> PyResult<[[f64; 5]; 5]> {
        Ok(self.ballbot_state(&x)?.mass_matrix(&x))
    }

    /// Ballbot only: the 5x3 input matrix `S(q)` (generalised forces `Q = S u`).
    fn input_matrix(&self, x: Vec<f64>) -> PyResult<[[f64; 3]; 5]> {
        Ok(self.ballbot_state(&x)?.input_matrix(&x))
    }

    /// Ballbot only: total energy `T + V`.
    fn energy(&self, x: Vec<f64>) -> PyResult<f64> {
        Ok(self.ballbot_state(&x)?.energy(&x))
    }

    /// Ballbot only: mechanical power of the motors, `u . (S^T qd)`.
    fn motor_power(&self, x: Vec<f64>, u: Vec<f64>) -> PyResult<f64> {
        let b = self.ballbot_state(&x)?;
        if u.len() != 3 {
            return Err(PyValueError::new_err(format!(
                "u: expected shape (3,), got ({},)",
                u.len()
            )));
        }
        Ok(b.motor_power(&x, &u))
    }

    /// `f` for a batch: `x (K, nx)`, `u (K, nu)` -> `(K, nx)`.
    fn f<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'py, f64>,
        u: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let m = &self.inner;
        let (nx, nu) = (m.nx(), m.nu());
        let k = batch_rows("x", &x, nx)?;
        same_rows("u", k, batch_rows("u", &u, nu)?)?;
        let (xs, us) = (x.as_array(), u.as_array());
        let mut out = batch_zeros(k, nx)?;
        let mut xi = vec![0.0; nx];
        let mut ui = vec![0.0; nu];
        for (r, row) in out.chunks_exact_mut(nx).enumerate() {
            xi.iter_mut().zip(xs.row(r)).for_each(|(a, b)| *a = *b);
            ui.iter_mut().zip(us.row(r)).for_each(|(a, b)| *a = *b);
            m.f(&xi, &ui, row);
        }
        Ok(shaped(out, (k, nx))?.into_pyarray(py))
    }

    /// Jacobians for a batch: `(A (K, nx, nx), B (K, nx, nu))`.
    #[allow(clippy::type_complexity)]
    fn jacobians<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'py, f64>,
        u: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<(Bound<'py, PyArray3<f64>>, Bound<'py, PyArray3<f64>>)> {
        let m = &self.inner;
        let (nx, nu, nz) = (m.nx(), m.nu(), m.nz());
        let k = batch_rows("x", &x, nx)?;
        same_rows("u", k, batch_rows("u", &u, nu)?)?;
        let (xs, us) = (x.as_array(), u.as_array());
        let mut a = batch_zeros(k, nx * nx)?;
        let mut b = batch_zeros(k, nx * nu)?;
        let mut xi = vec![0.0; nx];
        let mut ui = vec![0.0; nu];
        let mut f = vec![0.0; nx];
        let mut jac = vec![0.0; nx * nz];
        for r in 0..k {
            xi.iter_mut().zip(xs.row(r)).for_each(|(d, s)| *d = *s);
            ui.iter_mut().zip(us.row(r)).for_each(|(d, s)| *d = *s);
            m.jacobian(&xi, &ui, &mut f, &mut jac);
            let (ar, br) = (&mut a[r * nx * nx..], &mut b[r * nx * nu..]);
            for i in 0..nx {
                ar[i * nx..(i + 1) * nx].copy_from_slice(&jac[i * nz..i * nz + nx]);
                br[i * nu..(i + 1) * nu].copy_from_slice(&jac[i * nz + nx..(i + 1) * nz]);
            }
        }
        Ok((
            shaped(a, (k, nx, nx))?.into_pyarray(py),
            shaped(b, (k, nx, nu))?.into_pyarray(py),
        ))
    }

    /// Hessians of `lam . f` in `(x, u)` for a batch: `(K, nz, nz)`.
    fn hessian<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray2<'py, f64>,
        u: PyReadonlyArray2<'py, f64>,
        lam: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray3<f64>>> {
        let m = &self.inner;
        let (nx, nu, nz) = (m.nx(), m.nu(), m.nz());
        let k = batch_rows("x", &x, nx)?;
        same_rows("u", k, batch_rows("u", &u, nu)?)?;
        same_rows("lam", k, batch_rows("lam", &lam, nx)?)?;
        let (xs, us, ls) = (x.as_array(), u.as_array(), lam.as_array());
        let mut out = batch_zeros(k, nz * nz)?;
        let mut zs = batch_zeros(k, nz)?;
        let mut lams = batch_zeros(k, nx)?;
        for (r, (z, l)) in zs
            .chunks_exact_mut(nz)
            .zip(lams.chunks_exact_mut(nx))
            .enumerate()
        {
            z[..nx].iter_mut().zip(xs.row(r)).for_each(|(d, s)| *d = *s);
            z[nx..].iter_mut().zip(us.row(r)).for_each(|(d, s)| *d = *s);
            l.iter_mut().zip(ls.row(r)).for_each(|(d, s)| *d = *s);
        }
        // One batched call: the models evaluate several points per instruction.
        m.hessian_many(&zs, &lams, &mut out);
        Ok(shaped(out, (k, nz, nz))?.into_pyarray(py))
    }
}
