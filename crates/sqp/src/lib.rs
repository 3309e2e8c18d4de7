//! SQP solver for the sparse NLPs of rusttraj, with QP subproblems solved by Clarabel.
//!
//! Solves `min J(y) s.t. g_lo <= g(y) <= g_hi, y_lo <= y <= y_hi` for any
//! [`Nlp`](rusttraj_transcription::Nlp):
//! - QP subproblems with the exact Lagrangian Hessian made positive definite by an
//!   augmented-Lagrangian term on the working set (default), an adaptive `delta I` or a
//!   Gershgorin shift, or a dense damped BFGS matrix;
//!   the Clarabel problem is built once and updated in place every iteration;
//! - a funnel line search with second-order correction and a restoration phase (proximal
//!   elastic QPs minimising the l1 violation) when the linearised constraints are
//!   infeasible; a filter line search sharing that restoration phase; or an l1
//!   exact-penalty merit line search with an elastic QP;
//! - IPOPT-style scaled KKT termination.
//!
//! ```no_run
//! # fn run(nlp: &mut impl rusttraj_transcription::Nlp, y0: &[f64]) -> Result<(), rusttraj_sqp::SqpError> {
//! use rusttraj_sqp::{SqpSettings, SqpSolver, Status};
//! let mut settings = SqpSettings::default();
//! settings.set_option("tol", 1e-8.into())?;
//! let result = SqpSolver::new(settings)?.solve(nlp, y0)?;
//! assert_eq!(result.status, Status::Solved);
//! # Ok(()) }
//! ```

mod active_set;
mod augment;
mod bfgs;
mod convexify;
mod coo;
mod error;
mod eval;
mod filter;
mod funnel;
mod hessian;
mod ipm;
mod kkt;
mod layout;
mod line_search;
mod merit;
mod qp;
mod result;
mod schur;
mod settings;
mod solver;
mod warm;
mod workspace;

pub use error::SqpError;
pub use kkt::KktResiduals;
pub use result::{IterationInfo, SolveStats, SqpResult, Status, TimeBreakdown};
pub use settings::{
    Convexification, Globalization, HessianMode, OptionValue, QpColdSolver, SqpSettings,
};
pub use solver::{IterationCallback, SqpSolver};
pub use warm::{ActiveSet, WarmStart};
