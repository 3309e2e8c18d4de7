//! Exact derivatives of a model written once, generic over the scalar type.
//!
//! A model provides `eval<D: DualNum<f64> + Copy>(&self, x: &[D], u: &[D], out: &mut [D])`.
//! [`impl_dynamics_by_autodiff!`](crate::impl_dynamics_by_autodiff) turns it into a
//! [`Dynamics`](crate::Dynamics) implementation:
//!
//! - the Jacobian is one evaluation with `DualSVec64<NJ>`, seeded only on the `NJ`
//!   variables of `z = (x, u)` that `f` depends on at all;
//! - the Hessian of `lam . f` is one evaluation with `Dual2SVec64<NH>`, seeded only on the
//!   `NH` variables that enter `f` nonlinearly (variables that enter linearly have zero
//!   second derivatives).
//!
//! The index lists are part of each model and are verified by the finite-difference
//! tests over all of `z`.

/// Writes the symmetric part of the `k x k` `block` into the `nz x nz` row-major buffer
/// at the `active x active` entries (zero elsewhere). Symmetrising removes the last-bit
/// asymmetry of forward-mode second derivatives.
#[inline]
pub fn scatter_square(active: &[usize], nz: usize, block: &[f64], out: &mut [f64]) {
    out.iter_mut().for_each(|v| *v = 0.0);
    let k = active.len();
    for (a, &i) in active.iter().enumerate() {
        for (b, &j) in active.iter().enumerate() {
            out[i * nz + j] = 0.5 * (block[a * k + b] + block[b * k + a]);
        }
    }
}

/// Implements [`Dynamics`](crate::Dynamics) for a model with a generic `eval`.
///
/// Arguments: the type, `nx`, `nu`, the Jacobian's active indices into `z` (`NJ` of them),
/// the Hessian's active indices (`NH`), and the model's name.
#[macro_export]
macro_rules! impl_dynamics_by_autodiff {
    ($ty:ty, nx = $nx:literal, nu = $nu:literal,
     jac_active = [$($ja:literal),+ $(,)?] ($nj:literal),
     hess_active = [$($ha:literal),+ $(,)?] ($nh:literal),
     name = $name:literal, states = $states:expr, inputs = $inputs:expr) => {
        impl $ty {
            const JAC_ACTIVE: [usize; $nj] = [$($ja),+];
            const HESS_ACTIVE: [usize; $nh] = [$($ha),+];
        }

        impl $crate::Dynamics for $ty {
            fn name(&self) -> &'static str {
                $name
            }
            fn nx(&self) -> usize {
                $nx
            }
            fn nu(&self) -> usize {
                $nu
            }
            fn state_names(&self) -> &'static [&'static str] {
                $states
            }
            fn input_names(&self) -> &'static [&'static str] {
                $inputs
            }
            fn f(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
                self.eval(&x[..$nx], &u[..$nu], &mut out[..$nx]);
            }
            fn jacobian(&self, x: &[f64], u: &[f64], out: &mut [f64], jac: &mut [f64]) {
                use num_dual::{Derivative, DualSVec64};
                type D = DualSVec64<$nj>;
                let mut z = [D::from_re(0.0); $nx + $nu];
                for (i, zi) in z.iter_mut().enumerate() {
                    *zi = D::from_re(if i < $nx { x[i] } else { u[i - $nx] });
                }
                for (k, &i) in Self::JAC_ACTIVE.iter().enumerate() {
                    z[i].eps = Derivative::derivative_generic(
                        nalgebra::Const::<$nj>,
                        nalgebra::U1,
                        k,
                    );
                }
                let mut fz = [D::from_re(0.0); $nx];
                self.eval(&z[..$nx], &z[$nx..], &mut fz);
                let nz = $nx + $nu;
                jac[..$nx * nz].iter_mut().for_each(|v| *v = 0.0);
                for (i, fi) in fz.iter().enumerate() {
                    out[i] = fi.re;
                    let eps = fi.eps.clone().unwrap_generic(nalgebra::Const::<$nj>, nalgebra::U1);
                    for (k, &j) in Self::JAC_ACTIVE.iter().enumerate() {
                        jac[i * nz + j] = eps[k];
                    }
                }
            }
            fn hessian(&self, x: &[f64], u: &[f64], lam: &[f64], hess: &mut [f64]) {
                use num_dual::{Derivative, Dual2SVec64};
                type D = Dual2SVec64<$nh>;
                let mut z = [D::from_re(0.0); $nx + $nu];
                for (i, zi) in z.iter_mut().enumerate() {
                    *zi = D::from_re(if i < $nx { x[i] } else { u[i - $nx] });
                }
                for (k, &i) in Self::HESS_ACTIVE.iter().enumerate() {
                    z[i].v1 = Derivative::derivative_generic(
                        nalgebra::U1,
                        nalgebra::Const::<$nh>,
                        k,
                    );
                }
                let mut fz = [D::from_re(0.0); $nx];
                self.eval(&z[..$nx], &z[$nx..], &mut fz);
                let mut acc = nalgebra::SMatrix::<f64, $nh, $nh>::zeros();
                for (fi, li) in fz.iter().zip(lam) {
                    if *li != 0.0 {
                        acc += fi.v2.clone().unwrap_generic(
                            nalgebra::Const::<$nh>,
                            nalgebra::Const::<$nh>,
                        ) * *li;
                    }
                }
                let nz = $nx + $nu;
                $crate::autodiff::scatter_square(
                    &Self::HESS_ACTIVE,
                    nz,
                    acc.as_slice(),
                    &mut hess[..nz * nz],
                );
            }
            fn jacobian_pattern(&self) -> Vec<bool> {
                $crate::autodiff::probe_jacobian_pattern(self)
            }
            fn hessian_pattern(&self) -> Vec<bool> {
                $crate::autodiff::probe_hessian_pattern(self)
            }
            fn planar_position(&self) -> [(usize, f64); 2] {
                self.position_map()
            }
            fn parameters(&self) -> Vec<(&'static str, f64)> {
                use $crate::Parameters;
                self.params.to_list()
            }
        }
    };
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

/// Structural pattern of the Hessian of `lam . f` for generic multipliers.
pub fn probe_hessian_pattern(model: &(impl Dynamics + ?Sized)) -> Vec<bool> {
    let (nx, nz) = (model.nx(), model.nz());
    let mut pattern = vec![false; nz * nz];
    let mut hess = vec![0.0; nz * nz];
    for (z, lam) in probe_points(nz, 3)
        .into_iter()
        .zip(probe_points(nx, 4).into_iter().skip(1))
    {
        model.hessian(&z[..nx], &z[nx..], &lam, &mut hess);
        for (p, v) in pattern.iter_mut().zip(&hess) {
            *p |= *v != 0.0;
        }
    }
    pattern
}
