//! `N` f64 values that move together: element-wise arithmetic the compiler turns into vector
//! instructions, so a per-pixel computation written once runs on one pixel (`N` = 1) or on a
//! few at a time, each lane rounding exactly as the one-pixel code does (IEEE operations, one
//! at a time, in the same order: no fused multiply-add, no reassociation).
//!
//! Branches become [`Lanes::select`]: both sides are computed and each lane keeps its own, so
//! a side a lane does not take may hold anything (a division by 0), never looked at.

use std::ops::{Add, Div, Mul, Neg, Sub};

#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Lanes<const N: usize>(pub(crate) [f64; N]);

impl<const N: usize> Lanes<N> {
    #[inline(always)]
    pub(crate) fn splat(v: f64) -> Self {
        Lanes([v; N])
    }

    #[inline(always)]
    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        Lanes(self.0.map(f))
    }

    #[inline(always)]
    fn zip(self, other: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        Lanes(std::array::from_fn(|i| f(self.0[i], other.0[i])))
    }

    #[inline(always)]
    pub(crate) fn sqrt(self) -> Self {
        self.map(f64::sqrt)
    }

    #[inline(always)]
    pub(crate) fn abs(self) -> Self {
        self.map(f64::abs)
    }

    /// [`f64::max`] per lane (a NaN lane takes the other value).
    #[inline(always)]
    pub(crate) fn max(self, other: Self) -> Self {
        self.zip(other, f64::max)
    }

    #[inline(always)]
    pub(crate) fn min(self, other: Self) -> Self {
        self.zip(other, f64::min)
    }

    /// `self`'s magnitudes with `sign`'s signs.
    #[inline(always)]
    pub(crate) fn copysign(self, sign: Self) -> Self {
        self.zip(sign, f64::copysign)
    }

    /// Per lane, `if_true` where `mask` holds, else `if_false`.
    #[inline(always)]
    pub(crate) fn select(mask: [bool; N], if_true: Self, if_false: Self) -> Self {
        Lanes(std::array::from_fn(|i| if mask[i] { if_true.0[i] } else { if_false.0[i] }))
    }

    #[inline(always)]
    pub(crate) fn ge(self, other: Self) -> [bool; N] {
        std::array::from_fn(|i| self.0[i] >= other.0[i])
    }

    #[inline(always)]
    pub(crate) fn gt(self, other: Self) -> [bool; N] {
        std::array::from_fn(|i| self.0[i] > other.0[i])
    }

    #[inline(always)]
    pub(crate) fn eq(self, other: Self) -> [bool; N] {
        std::array::from_fn(|i| self.0[i] == other.0[i])
    }
}

macro_rules! element_wise {
    ($trait:ident, $method:ident, $op:tt) => {
        impl<const N: usize> $trait for Lanes<N> {
            type Output = Self;
            #[inline(always)]
            fn $method(self, rhs: Self) -> Self {
                self.zip(rhs, |a, b| a $op b)
            }
        }
    };
}

element_wise!(Add, add, +);
element_wise!(Sub, sub, -);
element_wise!(Mul, mul, *);
element_wise!(Div, div, /);

impl<const N: usize> Neg for Lanes<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(|v| -v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_lane_computes_what_one_value_does() {
        let (a, b) = (Lanes([1.5, -0.0, f64::NAN, 3.0]), Lanes([2.0, 0.0, 1.0, -f64::INFINITY]));
        assert_eq!((a + b).0[0], 3.5);
        assert_eq!((a - b).0[3], f64::INFINITY);
        assert_eq!((a * b).0[1].to_bits(), (-0.0f64 * 0.0).to_bits());
        assert_eq!((a / b).0[3].to_bits(), (3.0 / -f64::INFINITY).to_bits());
        assert_eq!(a.max(b).0[2], 1.0, "f64::max takes the number over a NaN");
        assert_eq!(a.ge(b), [false, true, false, true]);
        assert_eq!(Lanes::select([true, false, true, false], a, b).0[..2], [1.5, 0.0]);
        let signed = a.copysign(-b).0;
        assert_eq!([signed[0], signed[1], signed[3]].map(f64::to_bits), [-1.5f64, -0.0, 3.0].map(f64::to_bits));
        assert!(signed[2].is_nan() && signed[2].is_sign_negative());
    }
}
