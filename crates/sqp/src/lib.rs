//! SQP solver.
