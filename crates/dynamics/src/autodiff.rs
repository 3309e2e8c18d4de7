//! Exact derivatives of a model written once, generic over the scalar type.
//!
//! A model provides `eval<D: Scalar>(&self, x: &[D], u: &[D], out: &mut [D])`.
//! [`impl_dynamics_by_autodiff!`](crate::impl_dynamics_by_autodiff) turns it into a
//! [`Dynamics`](crate::Dynamics) implementation by forward-mode automatic differentiation:
//!
//! - the Jacobian is assembled from a few column groups, each one evaluation of `f` with
//!   the packed dual number `Packed<|S|>` ([`crate::packed`]) seeded on the group `S`
//!   ([`jacobian_group`]); variables that `f` does not depend on are in no group. Two
//!   narrow groups (the variables the expensive terms depend on; the rest: inputs that
//!   enter through a few products, rates that only kinematic rows `qdot = v` copy) cost
//!   less than one wide group;
//! - the Hessian of `lam . f` comes from a tape traced once from `eval`
//!   ([`crate::trace`]): forward-over-reverse on the expression graph, so only its
//!   structurally non-zero entries get code (for control-affine models no `u x u` entry),
//!   and the interpreter runs it on many points at once.
//!
//! The column groups are part of each model and are verified by the finite-difference
//! tests over all of `z` and by comparisons with one dense num-dual `DualSVec64` /
//! `Dual2SVec64` over all of `z`.

use crate::packed::Packed;

/// Writes the columns `active` (indices into `z = (x, u)`) of the `NX x (NX + NU)`
/// row-major Jacobian `jac`, and `f` into `out`, from one evaluation of `f` with
/// `Packed<N>` seeded on `active`.
#[inline]
pub fn jacobian_group<const NX: usize, const NU: usize, const N: usize>(
    eval: impl FnOnce(&[Packed<N>; NX], &[Packed<N>; NU], &mut [Packed<N>; NX]),
    (x, u): (&[f64], &[f64]),
    active: &[usize; N],
    out: &mut [f64],
    jac: &mut [f64],
) {
    let seed = |i: usize, v: f64| match active.iter().position(|&a| a == i) {
        Some(k) => Packed::variable(v, k),
        None => Packed::constant(v),
    };
    let zx: [Packed<N>; NX] = std::array::from_fn(|i| seed(i, x[i]));
    let zu: [Packed<N>; NU] = std::array::from_fn(|i| seed(NX + i, u[i]));
    let mut fz = [Packed::<N>::constant(0.0); NX];
    eval(&zx, &zu, &mut fz);
    let nz = NX + NU;
    for (i, fi) in fz.iter().enumerate() {
        out[i] = fi.re;
        for (k, &j) in active.iter().enumerate() {
            jac[i * nz + j] = fi.eps[k];
        }
    }
}

/// Implements [`Dynamics`](crate::Dynamics) for a model with a generic `eval`.
///
/// Arguments: the type, `nx`, `nu`, the Jacobian's column groups `jac_groups` (each an
/// index list into `z` and its length), how Jacobians at many points are computed
/// (`many_jacobians = packed`: point by point; `traced`: a Jacobian tape traced from
/// `eval`, run on many points at once, from [`TRACED_MIN_POINTS`] points on), and the
/// model's name. The groups must be disjoint and cover every variable `f` depends on. The
/// type must have a field `hessian_tape: LazyHessian` ([`crate::trace::LazyHessian`]),
/// which holds the Hessian tape traced on first use, and with `traced` a field
/// `jacobian_tape: LazyJacobian` ([`crate::trace::LazyJacobian`]).
#[macro_export]
macro_rules! impl_dynamics_by_autodiff {
    ($ty:ty, nx = $nx:literal, nu = $nu:literal,
     jac_groups = [$([$($ja:literal),+] ($nj:literal)),+ $(,)?],
     many_jacobians = $many:ident,
     name = $name:literal, states = $states:expr, inputs = $inputs:expr) => {
        impl $ty {
            /// The traced Hessian tape of `lam . f` (traced on the first call).
            fn traced_hessian(&self) -> &$crate::trace::HessianTape {
                self.hessian_tape
                    .get($nx, $nu, |x, u, out| self.eval(x, u, out))
            }
        }

        impl $crate::Dynamics for $ty {
            fn name(&self) -> &str {
                $name
            }
            fn nx(&self) -> usize {
                $nx
            }
            fn nu(&self) -> usize {
                $nu
            }
            fn state_names(&self) -> Vec<&str> {
                $states.to_vec()
            }
            fn input_names(&self) -> Vec<&str> {
                $inputs.to_vec()
            }
            fn f(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
                self.eval(&x[..$nx], &u[..$nu], &mut out[..$nx]);
            }
            fn jacobian(&self, x: &[f64], u: &[f64], out: &mut [f64], jac: &mut [f64]) {
                let nz = $nx + $nu;
                jac[..$nx * nz].iter_mut().for_each(|v| *v = 0.0);
                $(
                    $crate::autodiff::jacobian_group::<$nx, $nu, $nj>(
                        |x, u, out| self.eval(x, u, out),
                        (x, u),
                        &[$($ja),+],
                        out,
                        jac,
                    );
                )+
            }
            fn jacobian_many(&self, zs: &[f64], out: &mut [f64], jac: &mut [f64]) {
                $crate::impl_dynamics_by_autodiff!(@many $many, self, zs, out, jac, $nx, $nu);
            }
            fn hessian(&self, x: &[f64], u: &[f64], lam: &[f64], hess: &mut [f64]) {
                self.traced_hessian().eval(&x[..$nx], &u[..$nu], &lam[..$nx], hess);
            }
            fn hessian_many(&self, zs: &[f64], lams: &[f64], hess: &mut [f64]) {
                self.traced_hessian().eval_many(zs, lams, hess);
            }
            fn jacobian_pattern(&self) -> Vec<bool> {
                $crate::autodiff::probe_jacobian_pattern(self)
            }
            fn hessian_pattern(&self) -> Vec<bool> {
                self.traced_hessian().pattern.clone()
            }
            fn planar_position(&self) -> Option<[(usize, f64); 2]> {
                Some(self.position_map())
            }
            fn facts(&self) -> $crate::ModelFacts {
                self.model_facts()
            }
            fn parameters(&self) -> Vec<(&str, f64)> {
                use $crate::Parameters;
                self.params.to_list()
            }
        }
    };
    // Batched Jacobians point by point in packed dual numbers.
    (@many packed, $self:ident, $zs:ident, $out:ident, $jac:ident, $nx:literal, $nu:literal) => {
        $crate::autodiff::jacobians_point_by_point($self, $zs, $out, $jac)
    };
    // Batched Jacobians from the traced Jacobian tape, from `TRACED_MIN_POINTS` points on.
    (@many traced, $self:ident, $zs:ident, $out:ident, $jac:ident, $nx:literal, $nu:literal) => {
        if $zs.len() < $crate::autodiff::TRACED_MIN_POINTS * ($nx + $nu) {
            $crate::autodiff::jacobians_point_by_point($self, $zs, $out, $jac)
        } else {
            $self
                .jacobian_tape
                .get($nx, $nu, |x, u, out| $self.eval(x, u, out))
                .eval_many($zs, $out, $jac)
        }
    };
}

/// The fewest points for which a traced Jacobian tape pays over packed dual numbers point
/// by point (the interpreter's dispatch is shared by the points of a group of lanes; the
/// ballbot breaks even at about 8).
pub const TRACED_MIN_POINTS: usize = 8;

/// [`Dynamics::jacobian`] at every point of `zs`, one after the other.
pub fn jacobians_point_by_point(
    model: &(impl Dynamics + ?Sized),
    zs: &[f64],
    out: &mut [f64],
    jac: &mut [f64],
) {
    let (nx, nz) = (model.nx(), model.nz());
    let rows = zs.chunks_exact(nz).zip(out.chunks_exact_mut(nx));
    for ((z, o), j) in rows.zip(jac.chunks_exact_mut(nx * nz)) {
        model.jacobian(&z[..nx], &z[nx..], o, j);
    }
}

use crate::Dynamics;

/// Deterministic pseudo-random probe points in `[-0.7, 0.7]` (a fixed LCG, so patterns are
/// reproducible).
fn probe_points(nz: usize, count: usize) -> Vec<Vec<f64>> {
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    (0..count)
        .map(|_| {
            (0..nz)
                .map(|_| {
                    state = state
                        .wrapping_mul(6_364_136_223_846_793_005)
                        .wrapping_add(1_442_695_040_888_963_407);
                    ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 1.4
                })
                .collect()
        })
        .collect()
}

/// Structural Jacobian pattern: the union of non-zeros over a few generic probe points.
/// An entry that is zero at generic points only by cancellation is structurally zero.
pub fn probe_jacobian_pattern(model: &(impl Dynamics + ?Sized)) -> Vec<bool> {
    let (nx, nz) = (model.nx(), model.nz());
    let mut pattern = vec![false; nx * nz];
    let mut f = vec![0.0; nx];
    let mut jac = vec![0.0; nx * nz];
    for z in probe_points(nz, 3) {
        model.jacobian(&z[..nx], &z[nx..], &mut f, &mut jac);
        for (p, v) in pattern.iter_mut().zip(&jac) {
            *p |= *v != 0.0;
        }
    }
    pattern
}
