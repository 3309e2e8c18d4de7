//! `_core.Tape`: a checked expression tape (see `rusttraj_dynamics::tape`), the form in
//! which a user model's expression graphs cross into Rust once.

use numpy::{PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rusttraj_dynamics::Tape;

/// An expression tape (Rust), checked when built.
#[pyclass(name = "Tape", module = "rusttraj._core", frozen)]
pub struct PyTape {
    pub(crate) inner: Tape,
}

#[pymethods]
impl PyTape {
    /// `code (n, 4)`: raw instructions `[op, r, a, b]` with `op` an index into `TAPE_OPS`;
    /// `constants (n,)`; `registers`: size of the register file; `inputs` / `outputs`: the
    /// argument and output sizes.
    #[new]
    fn new(
        code: PyReadonlyArray2<'_, i64>,
        constants: PyReadonlyArray1<'_, f64>,
        registers: usize,
        inputs: Vec<usize>,
        outputs: Vec<usize>,
    ) -> PyResult<Self> {
        let shape = code.shape();
        if shape[1] != 4 {
            return Err(PyValueError::new_err(format!(
                "code: expected shape (n, 4), got ({}, {})",
                shape[0], shape[1]
            )));
        }
        let raw: Vec<[i64; 4]> = code
            .as_array()
            .rows()
            .into_iter()
            .map(|r| [r[0], r[1], r[2], r[3]])
            .collect();
        let constants = constants.as_array().to_vec();
        let inner = Tape::new(&raw, &constants, registers, &inputs, &outputs)
            .map_err(|e| PyValueError::new_err(format!("tape: {e}")))?;
        Ok(PyTape { inner })
    }

    /// Number of instructions.
    fn __len__(&self) -> usize {
        self.inner.len()
    }
}
