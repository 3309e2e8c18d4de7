//! The scalar types a model's `eval` is written over.
//!
//! A model writes `f` once, generic over [`Scalar`]: plain `f64` for values, the packed
//! forward-mode types of [`crate::packed`] for the derivatives the solvers use, and
//! num-dual's dual numbers, which stay the reference the packed derivatives are tested
//! against.

use num_dual::{Dual2SVec64, DualNum, DualSVec64};
use std::ops::{Add, AddAssign, Div, Mul, Neg, Sub, SubAssign};

/// A real number or a (generalised) dual number over `f64`: the operations a model's
/// `eval` uses.
pub trait Scalar:
    Copy
    + From<f64>
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + Add<f64, Output = Self>
    + Sub<f64, Output = Self>
    + Mul<f64, Output = Self>
    + Div<f64, Output = Self>
    + AddAssign
    + SubAssign
{
    /// `(sin x, cos x)`.
    fn sin_cos(self) -> (Self, Self);
    /// `1 / x`.
    fn recip(self) -> Self;
    /// The real part.
    fn re(&self) -> f64;
}

impl Scalar for f64 {
    #[inline]
    fn sin_cos(self) -> (f64, f64) {
        f64::sin_cos(self)
    }
    #[inline]
    fn recip(self) -> f64 {
        f64::recip(self)
    }
    #[inline]
    fn re(&self) -> f64 {
        *self
    }
}

/// `Scalar` for num-dual types through their `DualNum` implementation.
macro_rules! scalar_by_dual_num {
    ($ty:ty, $($n:ident),+) => {
        impl<$(const $n: usize),+> Scalar for $ty {
            #[inline]
            fn sin_cos(self) -> (Self, Self) {
                DualNum::sin_cos(&self)
            }
            #[inline]
            fn recip(self) -> Self {
                DualNum::recip(&self)
            }
            #[inline]
            fn re(&self) -> f64 {
                DualNum::re(self)
            }
        }
    };
}

scalar_by_dual_num!(DualSVec64<N>, N);
scalar_by_dual_num!(Dual2SVec64<N>, N);
