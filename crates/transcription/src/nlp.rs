//! The solver-facing interface of a sparse nonlinear program.
//!
//! ```text
//! minimise    J(y)
//! subject to  g_lo <= g(y) <= g_hi      (equality rows have g_lo == g_hi)
//!             y_lo <= y    <= y_hi      (infinite bounds are +-f64::INFINITY)
//! ```
//!
//! Sparsity is fixed when the NLP is built: the Jacobian of `g` and the lower triangle of
//! the Lagrangian Hessian `obj_factor * d2J + sum_i lambda_i d2g_i` are given as
//! coordinate (row, column) lists, and every values call writes the entries in that order
//! into a caller-owned buffer. Duplicate coordinates are not used. Evaluations take
//! `&mut self` so implementations can keep scratch space and allocate nothing per call.

/// A sparse NLP with exact first and second derivatives.
pub trait Nlp {
    /// Number of variables.
    fn n(&self) -> usize;
    /// Number of constraint rows.
    fn m(&self) -> usize;
    /// Variable bounds `(y_lo, y_hi)`.
    fn variable_bounds(&self) -> (&[f64], &[f64]);
    /// Constraint bounds `(g_lo, g_hi)`.
    fn constraint_bounds(&self) -> (&[f64], &[f64]);
    /// `J(y)`.
    fn objective(&mut self, y: &[f64]) -> f64;
    /// `grad = dJ/dy`.
    fn gradient(&mut self, y: &[f64], grad: &mut [f64]);
    /// `g = g(y)`.
    fn constraints(&mut self, y: &[f64], g: &mut [f64]);
    /// Coordinates `(rows, cols)` of the constraint Jacobian's structural non-zeros.
    fn jacobian_structure(&self) -> (&[usize], &[usize]);
    /// Values of the constraint Jacobian, in the order of [`Nlp::jacobian_structure`].
    fn jacobian_values(&mut self, y: &[f64], values: &mut [f64]);
    /// Coordinates `(rows, cols)`, `row >= col`, of the Lagrangian Hessian's lower triangle.
    fn hessian_structure(&self) -> (&[usize], &[usize]);
    /// Values of the Lagrangian Hessian's lower triangle, in the order of
    /// [`Nlp::hessian_structure`], for `obj_factor * J + lambda . g`.
    fn hessian_values(&mut self, y: &[f64], obj_factor: f64, lambda: &[f64], values: &mut [f64]);
}
