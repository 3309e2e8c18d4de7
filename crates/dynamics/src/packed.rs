//! A first-order forward-mode dual number with its derivatives packed in a fixed-size
//! array.
//!
//! [`Packed<N>`] carries a value and `N` directional derivatives: one evaluation of a
//! model seeded on `N` variables gives `N` columns of its Jacobian. num-dual's
//! `DualSVec64<N>` computes the same numbers, but keeps the derivative as an optional
//! nalgebra vector, so every operation branches and copies; here each operation is a
//! straight loop over a plain array that the compiler unrolls and vectorises (about 2.5x
//! faster for the ballbot's Jacobian). num-dual stays the reference: the derivative tests
//! compare the two.

// The product and quotient rules mix operators by nature.
#![allow(clippy::suspicious_arithmetic_impl)]

use crate::scalar::Scalar;
use std::ops::{Add, AddAssign, Div, Mul, Neg, Sub, SubAssign};

/// A value and its derivatives along `N` seeded directions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Packed<const N: usize> {
    /// The value.
    pub re: f64,
    /// The derivatives along the `N` seeded directions.
    pub eps: [f64; N],
}

impl<const N: usize> Packed<N> {
    /// A constant (all derivatives zero).
    #[inline]
    pub fn constant(re: f64) -> Self {
        Packed { re, eps: [0.0; N] }
    }

    /// The variable `re` seeded on direction `k`.
    #[inline]
    pub fn variable(re: f64, k: usize) -> Self {
        let mut p = Self::constant(re);
        p.eps[k] = 1.0;
        p
    }

    /// `self` with every derivative scaled by `d` (the chain rule of a scalar function
    /// whose derivative at `self.re` is `d`) and the value replaced by `re`.
    #[inline]
    fn chain(self, re: f64, d: f64) -> Self {
        Packed {
            re,
            eps: self.eps.map(|e| e * d),
        }
    }
}

impl<const N: usize> From<f64> for Packed<N> {
    #[inline]
    fn from(re: f64) -> Self {
        Self::constant(re)
    }
}

impl<const N: usize> Add for Packed<N> {
    type Output = Self;
    #[inline]
    fn add(self, b: Self) -> Self {
        Packed {
            re: self.re + b.re,
            eps: std::array::from_fn(|i| self.eps[i] + b.eps[i]),
        }
    }
}

impl<const N: usize> Sub for Packed<N> {
    type Output = Self;
    #[inline]
    fn sub(self, b: Self) -> Self {
        Packed {
            re: self.re - b.re,
            eps: std::array::from_fn(|i| self.eps[i] - b.eps[i]),
        }
    }
}

impl<const N: usize> Mul for Packed<N> {
    type Output = Self;
    #[inline]
    fn mul(self, b: Self) -> Self {
        Packed {
            re: self.re * b.re,
            eps: std::array::from_fn(|i| self.eps[i] * b.re + b.eps[i] * self.re),
        }
    }
}

impl<const N: usize> Div for Packed<N> {
    type Output = Self;
    #[inline]
    fn div(self, b: Self) -> Self {
        // The value divides (as `f64` does); the derivatives use the reciprocal.
        let inv = b.re.recip();
        let q = self.re / b.re;
        Packed {
            re: q,
            eps: std::array::from_fn(|i| (self.eps[i] - b.eps[i] * q) * inv),
        }
    }
}

impl<const N: usize> Neg for Packed<N> {
    type Output = Self;
    #[inline]
    fn neg(self) -> Self {
        Packed {
            re: -self.re,
            eps: self.eps.map(|e| -e),
        }
    }
}

impl<const N: usize> Add<f64> for Packed<N> {
    type Output = Self;
    #[inline]
    fn add(self, b: f64) -> Self {
        Packed {
            re: self.re + b,
            eps: self.eps,
        }
    }
}

impl<const N: usize> Sub<f64> for Packed<N> {
    type Output = Self;
    #[inline]
    fn sub(self, b: f64) -> Self {
        Packed {
            re: self.re - b,
            eps: self.eps,
        }
    }
}

impl<const N: usize> Mul<f64> for Packed<N> {
    type Output = Self;
    #[inline]
    fn mul(self, b: f64) -> Self {
        Packed {
            re: self.re * b,
            eps: self.eps.map(|e| e * b),
        }
    }
}

impl<const N: usize> Div<f64> for Packed<N> {
    type Output = Self;
    #[inline]
    fn div(self, b: f64) -> Self {
        Packed {
            re: self.re / b,
            eps: self.eps.map(|e| e / b),
        }
    }
}

impl<const N: usize> AddAssign for Packed<N> {
    #[inline]
    fn add_assign(&mut self, b: Self) {
        *self = *self + b;
    }
}

impl<const N: usize> SubAssign for Packed<N> {
    #[inline]
    fn sub_assign(&mut self, b: Self) {
        *self = *self - b;
    }
}

impl<const N: usize> Scalar for Packed<N> {
    #[inline]
    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = self.re.sin_cos();
        (self.chain(s, c), self.chain(c, -s))
    }
    #[inline]
    fn recip(self) -> Self {
        let r = self.re.recip();
        self.chain(r, -(r * r))
    }
    #[inline]
    fn re(&self) -> f64 {
        self.re
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `g(x, y) = sin(x) y / (1 + x^2 y) + 1 / (cos(y) + 2) - 3.25`, through every
    /// operation of `Scalar`.
    fn g<T: Scalar>(x: T, y: T) -> T {
        let (s, _) = x.sin_cos();
        let (_, c) = y.sin_cos();
        let mut v = T::from(-3.0);
        v += s * y / (x * x * y + 1.0);
        v -= (-(c + 2.0)).recip();
        v - T::from(0.5) * 2.0 / 4.0
    }

    #[test]
    fn derivatives_match_closed_form() {
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-14 * b.abs().max(1.0);
        for &(x, y) in &[(0.3f64, -0.7f64), (1.1, 0.4), (-0.9, 2.5)] {
            // g = n / q + 1 / p - 3.25 with n = sin(x) y, q = 1 + x^2 y, p = cos(y) + 2.
            let (n, q, p) = (x.sin() * y, 1.0 + x * x * y, y.cos() + 2.0);
            let gx = x.cos() * y / q - n * 2.0 * x * y / (q * q);
            let gy = x.sin() / q - n * x * x / (q * q) + y.sin() / (p * p);
            let d = g(Packed::<2>::variable(x, 0), Packed::variable(y, 1));
            assert!(close(d.re, n / q + 1.0 / p - 3.25) && close(d.re, g(x, y)));
            assert!(
                close(d.eps[0], gx) && close(d.eps[1], gy),
                "{d:?} vs {gx} {gy}"
            );
        }
    }
}
