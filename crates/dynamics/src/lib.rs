//! Robot models for trajectory optimisation, with exact derivatives.
//!
//! Every model implements [`Dynamics`]: the continuous dynamics `xdot = f(x, u)`, its
//! Jacobian `[df/dx | df/du]`, and the Hessian of `lam . f(x, u)` with respect to
//! `z = (x, u)` that a Lagrangian Hessian needs. The models write `f` once, generic over
//! the scalar type ([`num_dual::DualNum`]); the derivatives come from forward-mode
//! automatic differentiation seeded only on the variables each model actually depends on
//! (see [`autodiff`]).
//!
//! Models: [`Ballbot`] (docs/ballbot.md) and [`Quadrotor`]
//! (docs/quadrotor.md).

pub mod autodiff;
mod ballbot;
mod params;
mod quadrotor;

pub use ballbot::{Ballbot, BallbotParams};
pub use params::{ParamError, Parameters};
pub use quadrotor::{Quadrotor, QuadrotorParams};

/// Continuous-time dynamics `xdot = f(x, u)` with exact first and second derivatives.
///
/// Layouts (all row-major, caller-owned buffers, nothing allocated per call):
/// - `jac` is `nx x (nx + nu)`: `jac[i * nz + j] = d f_i / d z_j`, `z = (x, u)`;
/// - `hess` is `nz x nz` (full, symmetric): `hess[i * nz + j] = d^2 (lam . f) / dz_i dz_j`.
///
/// Callers pass slices of the right lengths; implementations may panic otherwise (the
/// Python bindings check lengths before calling).
pub trait Dynamics: Send + Sync + std::fmt::Debug {
    /// Short model name, e.g. `"ballbot"`.
    fn name(&self) -> &'static str;
    /// Number of states.
    fn nx(&self) -> usize;
    /// Number of inputs.
    fn nu(&self) -> usize;
    /// `nx + nu`.
    fn nz(&self) -> usize {
        self.nx() + self.nu()
    }
    /// Names of the state components, in order.
    fn state_names(&self) -> &'static [&'static str];
    /// Names of the input components, in order.
    fn input_names(&self) -> &'static [&'static str];
    /// `out = f(x, u)`.
    fn f(&self, x: &[f64], u: &[f64], out: &mut [f64]);
    /// `out = f(x, u)` and `jac = [df/dx | df/du]` (row-major, `nx x nz`).
    fn jacobian(&self, x: &[f64], u: &[f64], out: &mut [f64], jac: &mut [f64]);
    /// `hess` = Hessian of `lam . f(x, u)` in `z = (x, u)` (row-major, `nz x nz`).
    fn hessian(&self, x: &[f64], u: &[f64], lam: &[f64], hess: &mut [f64]);
    /// Structural sparsity of the Jacobian: `true` where `d f_i / d z_j` can be non-zero
    /// (row-major, `nx x nz`).
    fn jacobian_pattern(&self) -> Vec<bool>;
    /// Structural sparsity of the Hessian of `lam . f` (row-major, `nz x nz`, symmetric).
    fn hessian_pattern(&self) -> Vec<bool>;
    /// The planar position of the robot as a linear map of the state:
    /// `p_x = scale_x * x[index_x]`, `p_y = scale_y * x[index_y]`. Obstacles act on it.
    fn planar_position(&self) -> [(usize, f64); 2];
    /// The physical parameters, by name, with their current values.
    fn parameters(&self) -> Vec<(&'static str, f64)>;
}
