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
//! - the Hessian of `lam . f` is assembled from a few blocks, each one evaluation of `f`
//!   with a small num-dual type: a diagonal block `S x S` with `Dual2SVec64<|S|>` seeded
//!   on `S` ([`hessian_block_sym`]), an off-diagonal block `A x B` with
//!   `HyperDualSVec64<|A|, |B|>` seeded on `A` (first part) and `B` (second part)
//!   ([`hessian_block_cross`]). Every other entry is structurally zero: variables that
//!   enter `f` linearly, and pairs that never meet in a product (for control-affine
//!   models, `u x u`). Small blocks are much cheaper than one wide `Dual2SVec64`: its
//!   cost grows with the square of the number of seeded variables, and num-dual evaluates
//!   the terms that do not depend on the seeded variables as constants (an absent
//!   derivative is `None`), which a packed second-order number could not.
//!
//! The index lists are part of each model and are verified by the finite-difference
//! tests over all of `z` and by comparisons with one dense num-dual `DualSVec64` /
//! `Dual2SVec64` over all of `z`.

use crate::packed::Packed;
use nalgebra::{Const, SMatrix, U1};
use num_dual::{Derivative, Dual2SVec64, HyperDualSVec64};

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

/// Writes the diagonal block `active x active` of the Hessian of `lam . f` into the
/// `nz x nz` row-major `hess` (`nz = NX + NU`), from one evaluation of `f` with
/// `Dual2SVec64<N>` seeded on `active` (indices into `z = (x, u)`). The block is
/// symmetrised, which removes the last-bit asymmetry of forward-mode second derivatives.
#[inline]
pub fn hessian_block_sym<const NX: usize, const NU: usize, const N: usize>(
    eval: impl FnOnce(&[Dual2SVec64<N>; NX], &[Dual2SVec64<N>; NU], &mut [Dual2SVec64<N>; NX]),
    (x, u, lam): (&[f64], &[f64], &[f64]),
    active: &[usize; N],
    hess: &mut [f64],
) {
    let mut zx: [Dual2SVec64<N>; NX] = std::array::from_fn(|i| Dual2SVec64::from_re(x[i]));
    let mut zu: [Dual2SVec64<N>; NU] = std::array::from_fn(|i| Dual2SVec64::from_re(u[i]));
    for (k, &i) in active.iter().enumerate() {
        let zi = if i < NX { &mut zx[i] } else { &mut zu[i - NX] };
        zi.v1 = Derivative::derivative_generic(U1, Const::<N>, k);
    }
    let mut fz = [Dual2SVec64::<N>::from_re(0.0); NX];
    eval(&zx, &zu, &mut fz);
    let mut acc = SMatrix::<f64, N, N>::zeros();
    for (fi, &li) in fz.iter().zip(lam) {
        if li != 0.0 {
            acc += fi.v2.unwrap_generic(Const::<N>, Const::<N>) * li;
        }
    }
    let nz = NX + NU;
    for (a, &i) in active.iter().enumerate() {
        for (b, &j) in active.iter().enumerate() {
            hess[i * nz + j] = 0.5 * (acc[(a, b)] + acc[(b, a)]);
        }
    }
}

/// Writes the off-diagonal blocks `rows x cols` and `cols x rows` of the Hessian of
/// `lam . f` into the `nz x nz` row-major `hess` (`nz = NX + NU`), from one evaluation
/// of `f` with `HyperDualSVec64<M, N>` seeded on `rows` (first part) and `cols` (second
/// part). `rows` and `cols` must be disjoint.
#[inline]
pub fn hessian_block_cross<const NX: usize, const NU: usize, const M: usize, const N: usize>(
    eval: impl FnOnce(
        &[HyperDualSVec64<M, N>; NX],
        &[HyperDualSVec64<M, N>; NU],
        &mut [HyperDualSVec64<M, N>; NX],
    ),
    (x, u, lam): (&[f64], &[f64], &[f64]),
    rows: &[usize; M],
    cols: &[usize; N],
    hess: &mut [f64],
) {
    let mut zx: [HyperDualSVec64<M, N>; NX] =
        std::array::from_fn(|i| HyperDualSVec64::from_re(x[i]));
    let mut zu: [HyperDualSVec64<M, N>; NU] =
        std::array::from_fn(|i| HyperDualSVec64::from_re(u[i]));
    for (k, &i) in rows.iter().enumerate() {
        let zi = if i < NX { &mut zx[i] } else { &mut zu[i - NX] };
        zi.eps1 = Derivative::derivative_generic(Const::<M>, U1, k);
    }
    for (k, &i) in cols.iter().enumerate() {
        let zi = if i < NX { &mut zx[i] } else { &mut zu[i - NX] };
        zi.eps2 = Derivative::derivative_generic(U1, Const::<N>, k);
    }
    let mut fz = [HyperDualSVec64::<M, N>::from_re(0.0); NX];
    eval(&zx, &zu, &mut fz);
    let mut acc = SMatrix::<f64, M, N>::zeros();
    for (fi, &li) in fz.iter().zip(lam) {
        if li != 0.0 {
            acc += fi.eps1eps2.unwrap_generic(Const::<M>, Const::<N>) * li;
        }
    }
    let nz = NX + NU;
    for (a, &i) in rows.iter().enumerate() {
        for (b, &j) in cols.iter().enumerate() {
            hess[i * nz + j] = acc[(a, b)];
            hess[j * nz + i] = acc[(a, b)];
        }
    }
}

/// Implements [`Dynamics`](crate::Dynamics) for a model with a generic `eval`.
///
/// Arguments: the type, `nx`, `nu`, the Jacobian's column groups `jac_groups` (each an
/// index list into `z` and its length), the Hessian's diagonal blocks `hess_sym` (each an
/// index list and its length) and off-diagonal blocks `hess_cross` (`[rows](M) x [cols](N)`), and the model's name. The
/// groups must be disjoint and cover every variable `f` depends on; the blocks must be
/// disjoint and cover every structurally non-zero Hessian entry.
#[macro_export]
macro_rules! impl_dynamics_by_autodiff {
    ($ty:ty, nx = $nx:literal, nu = $nu:literal,
     jac_groups = [$([$($ja:literal),+] ($nj:literal)),+ $(,)?],
     hess_sym = [$([$($s:literal),+] ($ns:literal)),+ $(,)?],
     hess_cross = [$([$($a:literal),+] ($na:literal) x [$($b:literal),+] ($nb:literal)),* $(,)?],
     name = $name:literal, states = $states:expr, inputs = $inputs:expr) => {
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
            fn hessian(&self, x: &[f64], u: &[f64], lam: &[f64], hess: &mut [f64]) {
                let nz = $nx + $nu;
                hess[..nz * nz].iter_mut().for_each(|v| *v = 0.0);
                $(
                    $crate::autodiff::hessian_block_sym::<$nx, $nu, $ns>(
                        |x, u, out| self.eval(x, u, out),
                        (x, u, lam),
                        &[$($s),+],
                        hess,
                    );
                )+
                $(
                    $crate::autodiff::hessian_block_cross::<$nx, $nu, $na, $nb>(
                        |x, u, out| self.eval(x, u, out),
                        (x, u, lam),
                        &[$($a),+],
                        &[$($b),+],
                        hess,
                    );
                )*
            }
            fn jacobian_pattern(&self) -> Vec<bool> {
                $crate::autodiff::probe_jacobian_pattern(self)
            }
            fn hessian_pattern(&self) -> Vec<bool> {
                $crate::autodiff::probe_hessian_pattern(self)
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

#[cfg(test)]
mod tests {
    use super::{hessian_block_cross, hessian_block_sym};
    use crate::scalar::Scalar;

    /// A control-affine toy model, `nx = 2`, `nu = 1`.
    fn toy<D: Scalar>(x: &[D], u: &[D], out: &mut [D]) {
        out[0] = x[0] * x[0] * x[1] + x[0].sin_cos().0 * u[0];
        out[1] = x[1] * x[1] * x[1] + x[1].sin_cos().1 * u[0];
    }

    #[test]
    fn blocks_write_exactly_their_entries() {
        let (x, u, lam): ([f64; 2], [f64; 1], [f64; 2]) = ([0.3, -0.7], [1.9], [0.6, -1.3]);
        let (l0, l1) = (lam[0], lam[1]);
        let want = {
            let h00 = l0 * (2.0 * x[1] - x[0].sin() * u[0]);
            let h01 = l0 * 2.0 * x[0];
            let h11 = l1 * (6.0 * x[1] - x[1].cos() * u[0]);
            let (h02, h12) = (l0 * x[0].cos(), -l1 * x[1].sin());
            [h00, h01, h02, h01, h11, h12, h02, h12, 0.0]
        };
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-14 * b.abs().max(1.0);

        // One block at a time: only its entries are written.
        let mut hess = [f64::NAN; 9];
        hessian_block_sym::<2, 1, 1>(|x, u, o| toy(x, u, o), (&x, &u, &lam), &[1], &mut hess);
        assert!(close(hess[4], want[4]));
        assert!(hess.iter().enumerate().all(|(k, v)| k == 4 || v.is_nan()));
        let mut hess = [f64::NAN; 9];
        let args = (&x[..], &u[..], &lam[..]);
        hessian_block_cross::<2, 1, 1, 1>(|x, u, o| toy(x, u, o), args, &[2], &[0], &mut hess);
        assert!(close(hess[2], want[2]) && hess[2] == hess[6]);
        assert!(hess
            .iter()
            .enumerate()
            .all(|(k, v)| k == 2 || k == 6 || v.is_nan()));

        // Diagonal block over x and the x-u block give the whole Hessian (u-u is zero).
        let mut hess = [0.0; 9];
        hessian_block_sym::<2, 1, 2>(|x, u, o| toy(x, u, o), args, &[0, 1], &mut hess);
        hessian_block_cross::<2, 1, 2, 1>(|x, u, o| toy(x, u, o), args, &[0, 1], &[2], &mut hess);
        for (got, want) in hess.iter().zip(want) {
            assert!(close(*got, want), "{hess:?} vs {want:?}");
        }
    }
}
