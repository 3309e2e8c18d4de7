//! `_core.ModelFacts`: a model's units, default TVLQR weights, rest input and angle states
//! (see `rusttraj_dynamics::ModelFacts`), read by TVLQR, simulation, plots and metrics.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rusttraj_dynamics::ModelFacts;

/// A model's descriptive facts (Rust), checked against the model when it is built.
#[pyclass(name = "ModelFacts", module = "rusttraj._core", frozen)]
#[derive(Clone)]
pub struct PyModelFacts {
    pub(crate) inner: ModelFacts,
}

#[pymethods]
impl PyModelFacts {
    /// Facts for a model with `nx` states and `nu` inputs; every field not given takes
    /// the plain default (unknown units, identity weights, zero rest input, no angles).
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (nx, nu, state_units = None, input_units = None, lqr_q = None, lqr_r = None, rest_input = None, wrapped_states = None, tilt_states = None, heading_state = None, height = None, clearance = 0.0))]
    fn new(
        nx: usize,
        nu: usize,
        state_units: Option<Vec<String>>,
        input_units: Option<Vec<String>>,
        lqr_q: Option<Vec<f64>>,
        lqr_r: Option<Vec<f64>>,
        rest_input: Option<Vec<f64>>,
        wrapped_states: Option<Vec<usize>>,
        tilt_states: Option<Vec<usize>>,
        heading_state: Option<usize>,
        height: Option<(usize, f64)>,
        clearance: f64,
    ) -> PyResult<Self> {
        let plain = ModelFacts::plain(nx, nu);
        let inner = ModelFacts {
            state_units: state_units.unwrap_or(plain.state_units),
            input_units: input_units.unwrap_or(plain.input_units),
            lqr_q: lqr_q.unwrap_or(plain.lqr_q),
            lqr_r: lqr_r.unwrap_or(plain.lqr_r),
            rest_input: rest_input.unwrap_or(plain.rest_input),
            wrapped_states: wrapped_states.unwrap_or_default(),
            tilt_states: tilt_states.unwrap_or_default(),
            heading_state,
            height,
            clearance,
        };
        inner.validate(nx, nu).map_err(PyValueError::new_err)?;
        Ok(PyModelFacts { inner })
    }

    /// Unit of each state.
    #[getter]
    fn state_units(&self) -> Vec<String> {
        self.inner.state_units.clone()
    }

    /// Unit of each input.
    #[getter]
    fn input_units(&self) -> Vec<String> {
        self.inner.input_units.clone()
    }

    /// Diagonal of the default TVLQR state weight.
    #[getter]
    fn lqr_q(&self) -> Vec<f64> {
        self.inner.lqr_q.clone()
    }

    /// Diagonal of the default TVLQR input weight.
    #[getter]
    fn lqr_r(&self) -> Vec<f64> {
        self.inner.lqr_r.clone()
    }

    /// The input that holds the model at rest in its reference state.
    #[getter]
    fn rest_input(&self) -> Vec<f64> {
        self.inner.rest_input.clone()
    }

    /// States that are angles.
    #[getter]
    fn wrapped_states(&self) -> Vec<usize> {
        self.inner.wrapped_states.clone()
    }

    /// Tilt angles whose magnitude beyond a fall angle means the robot fell or flipped.
    #[getter]
    fn tilt_states(&self) -> Vec<usize> {
        self.inner.tilt_states.clone()
    }

    /// The heading state, if any.
    #[getter]
    fn heading_state(&self) -> Option<usize> {
        self.inner.heading_state
    }

    /// The height `(index, scale)` of a robot that moves in 3D, if any.
    #[getter]
    fn height(&self) -> Option<(usize, f64)> {
        self.inner.height
    }

    /// Default obstacle clearance [m].
    #[getter]
    fn clearance(&self) -> f64 {
        self.inner.clearance
    }
}
