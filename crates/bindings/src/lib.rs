//! `rusttraj._core`: the compiled part of the Python package. Thin by design: it converts
//! arrays, maps Rust errors to Python exceptions and releases the GIL in long calls; all
//! numerics live in the Rust crates.

use pyo3::prelude::*;

mod facts;
mod ipopt;
mod model;
mod nlp;
mod problem;
mod registry;
mod result;
mod sqp;
mod tape;
mod terms;

/// The compiled core of rusttraj.
#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<model::Model>()?;
    m.add_class::<nlp::PyTranscription>()?;
    m.add_class::<nlp::PyNlpStructure>()?;
    m.add_class::<tape::PyTape>()?;
    m.add_class::<facts::PyModelFacts>()?;
    m.add_class::<problem::PyProblem>()?;
    m.add_class::<sqp::PySqpWarmStart>()?;
    m.add_class::<sqp::PySqpSolver>()?;
    m.add_class::<terms::PyTermFunction>()?;
    m.add_class::<result::PySolveResult>()?;
    m.add_class::<result::PySqpResult>()?;
    m.add_class::<result::PyIpoptResult>()?;
    m.add_function(wrap_pyfunction!(sqp::solve_sqp, m)?)?;
    m.add_function(wrap_pyfunction!(ipopt::check_ipopt_options, m)?)?;
    m.add_function(wrap_pyfunction!(ipopt::solve_ipopt, m)?)?;
    m.add_class::<ipopt::PyKeptIpoptProblem>()?;
    m.add_function(wrap_pyfunction!(sqp::check_sqp_options, m)?)?;
    m.add(
        "SCHEME_NAMES",
        rusttraj_transcription::SCHEME_NAMES.to_vec(),
    )?;
    m.add(
        "BALLBOT_TASKS",
        rusttraj_transcription::tasks::BALLBOT_TASKS.to_vec(),
    )?;
    m.add(
        "QUADROTOR_TASKS",
        rusttraj_transcription::tasks::QUADROTOR_TASKS.to_vec(),
    )?;
    let names: Vec<&str> = registry::BUILT_IN.iter().map(|b| b.name).collect();
    m.add("MODEL_NAMES", names)?;
    m.add("TAPE_OPS", rusttraj_dynamics::tape::OP_NAMES.to_vec())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
