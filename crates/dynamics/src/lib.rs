//! Robot models for trajectory optimisation, with exact derivatives.
//!
//! Every model implements [`Dynamics`]: the continuous dynamics `xdot = f(x, u)`, its
//! Jacobian `[df/dx | df/du]`, and the Hessian of `lam . f(x, u)` with respect to
//! `z = (x, u)` that a Lagrangian Hessian needs. The models write `f` once, generic over
//! the scalar type ([`Scalar`]); the Jacobians come from forward-mode automatic
//! differentiation in packed dual numbers ([`packed`]), seeded only on the variables each
//! model actually depends on (see [`autodiff`]), the Hessians from a tape traced once from
//! `f` ([`trace`]); both are tested against num-dual's.
//!
//! Built-in models: [`Ballbot`] (docs/ballbot.md) and [`Quadrotor`] (docs/quadrotor.md).
//! User models are [`TapeModel`]s: expression tapes (see [`tape`]) for `f`, its sparse
//! Jacobian and the sparse Hessian of `lam . f`, interpreted in Rust.

pub mod autodiff;
mod ballbot;
mod facts;
pub mod packed;
mod params;
mod quadrotor;
mod scalar;
pub mod tape;
mod tape_model;
pub mod trace;

pub use ballbot::{Ballbot, BallbotParams};
pub use facts::ModelFacts;
pub use params::{ParamError, Parameters};
pub use quadrotor::{Quadrotor, QuadrotorParams};
pub use scalar::Scalar;
pub use tape::{Tape, TapeError};
pub use tape_model::{ModelInfo, TapeModel};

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
    fn name(&self) -> &str;
    /// Number of states.
    fn nx(&self) -> usize;
    /// Number of inputs.
    fn nu(&self) -> usize;
    /// `nx + nu`.
    fn nz(&self) -> usize {
        self.nx() + self.nu()
    }
    /// Names of the state components, in order.
    fn state_names(&self) -> Vec<&str>;
    /// Names of the input components, in order.
    fn input_names(&self) -> Vec<&str>;
    /// `out = f(x, u)`.
    fn f(&self, x: &[f64], u: &[f64], out: &mut [f64]);
    /// `out = f(x, u)` and `jac = [df/dx | df/du]` (row-major, `nx x nz`).
    fn jacobian(&self, x: &[f64], u: &[f64], out: &mut [f64], jac: &mut [f64]);
    /// `hess` = Hessian of `lam . f(x, u)` in `z = (x, u)` (row-major, `nz x nz`).
    fn hessian(&self, x: &[f64], u: &[f64], lam: &[f64], hess: &mut [f64]);
    /// [`Dynamics::f`] at several points: `zs` holds rows `z = (x, u)` (`nz` each), `out`
    /// the matching rows of `f` (`nx` each).
    fn f_many(&self, zs: &[f64], out: &mut [f64]) {
        let (nx, nz) = (self.nx(), self.nz());
        for (z, o) in zs.chunks_exact(nz).zip(out.chunks_exact_mut(nx)) {
            self.f(&z[..nx], &z[nx..], o);
        }
    }
    /// [`Dynamics::jacobian`] at several points (rows as in [`Dynamics::f_many`]; `jac`
    /// holds one `nx x nz` block per point).
    fn jacobian_many(&self, zs: &[f64], out: &mut [f64], jac: &mut [f64]) {
        autodiff::jacobians_point_by_point(self, zs, out, jac)
    }
    /// [`Dynamics::hessian`] at several points: `lams` holds one multiplier row (`nx`) and
    /// `hess` one `nz x nz` block per point.
    fn hessian_many(&self, zs: &[f64], lams: &[f64], hess: &mut [f64]) {
        let (nx, nz) = (self.nx(), self.nz());
        let rows = zs.chunks_exact(nz).zip(lams.chunks_exact(nx));
        for ((z, lam), h) in rows.zip(hess.chunks_exact_mut(nz * nz)) {
            self.hessian(&z[..nx], &z[nx..], lam, h);
        }
    }
    /// Structural sparsity of the Jacobian: `true` where `d f_i / d z_j` can be non-zero
    /// (row-major, `nx x nz`).
    fn jacobian_pattern(&self) -> Vec<bool>;
    /// Structural sparsity of the Hessian of `lam . f` (row-major, `nz x nz`, symmetric).
    fn hessian_pattern(&self) -> Vec<bool>;
    /// The planar position of the robot as a linear map of the state, if it has one:
    /// `p_x = scale_x * x[index_x]`, `p_y = scale_y * x[index_y]`. Obstacles act on it.
    fn planar_position(&self) -> Option<[(usize, f64); 2]>;
    /// The physical parameters, by name, with their current values.
    fn parameters(&self) -> Vec<(&str, f64)>;
    /// Units, default tracking weights, rest input and angle states (see [`ModelFacts`]).
    fn facts(&self) -> ModelFacts {
        ModelFacts::plain(self.nx(), self.nu())
    }
}
