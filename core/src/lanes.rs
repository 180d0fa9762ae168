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

    // Each lane operation is a loop over the lanes, not `array::map` or `array::from_fn`: their
    // machinery (`try_map`) was sometimes left a call by the inliner, and a lane group's values
    // then went through memory.
    #[inline(always)]
    fn map(mut self, f: impl Fn(f64) -> f64) -> Self {
        for v in &mut self.0 {
            *v = f(*v);
        }
        self
    }

    #[inline(always)]
    fn zip(mut self, other: Self, f: impl Fn(f64, f64) -> f64) -> Self {
        for (v, o) in self.0.iter_mut().zip(other.0) {
            *v = f(*v, o);
        }
        self
    }

    #[inline(always)]
    fn test(self, other: Self, f: impl Fn(f64, f64) -> bool) -> [bool; N] {
        let mut mask = [false; N];
        for ((m, v), o) in mask.iter_mut().zip(self.0).zip(other.0) {
            *m = f(v, o);
        }
        mask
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
    pub(crate) fn select(mask: [bool; N], if_true: Self, mut if_false: Self) -> Self {
        for ((v, t), m) in if_false.0.iter_mut().zip(if_true.0).zip(mask) {
            *v = if m { t } else { *v };
        }
        if_false
    }

    #[inline(always)]
    pub(crate) fn ge(self, other: Self) -> [bool; N] {
        self.test(other, |a, b| a >= b)
    }

    #[inline(always)]
    pub(crate) fn gt(self, other: Self) -> [bool; N] {
        self.test(other, |a, b| a > b)
    }

    #[inline(always)]
    pub(crate) fn lt(self, other: Self) -> [bool; N] {
        self.test(other, |a, b| a < b)
    }

    #[inline(always)]
    pub(crate) fn eq(self, other: Self) -> [bool; N] {
        self.test(other, |a, b| a == b)
    }

    /// Per lane, whether it is finite.
    #[inline(always)]
    pub(crate) fn finite(self) -> [bool; N] {
        self.test(self, |a, _| a.is_finite())
    }

    /// [`f64::clamp`] per lane (`min ≤ max`): the same comparisons in the same order, so a
    /// signed zero comes out as it does there.
    #[inline(always)]
    pub(crate) fn clamp(self, min: Self, max: Self) -> Self {
        let low = Lanes::select(self.lt(min), min, self);
        Lanes::select(low.gt(max), max, low)
    }

    /// The first `N` of `values`, each made an f64 by `widen`.
    #[inline(always)]
    pub(crate) fn load<T: Copy>(values: &[T], widen: impl Fn(T) -> f64) -> Self {
        let mut lanes = [0.0; N];
        for (lane, v) in lanes.iter_mut().zip(&values[..N]) {
            *lane = widen(*v);
        }
        Lanes(lanes)
    }

    /// Lane `l` of each.
    #[inline(always)]
    pub(crate) fn lane<const M: usize>(values: &[Self; M], l: usize) -> [f64; M] {
        values.map(|v| v.0[l])
    }
}

/// `[f(0), f(1), f(2)]`, for the lane code's vectors and matrices: as `array::from_fn` makes
/// it, without the machinery the inliner sometimes left a call (see [`Lanes`]'s operations).
#[inline(always)]
pub(crate) fn three<T>(mut f: impl FnMut(usize) -> T) -> [T; 3] {
    [f(0), f(1), f(2)]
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
        assert_eq!(a.finite(), [true, true, false, true]);
        assert_eq!(a.lt(b), [true, false, false, false]);
    }

    #[test]
    fn clamp_is_f64_clamp_to_the_bit() {
        let values = [-2.0, -1.0, -0.5, -0.0, 0.0, 0.5, 1.0, 2.0, f64::INFINITY, f64::NEG_INFINITY, f64::NAN];
        for bound in [0.0, 0.5, 1.0, f64::INFINITY] {
            for v in values {
                let lane = Lanes([v]).clamp(Lanes([-bound]), Lanes([bound])).0[0];
                assert_eq!(lane.to_bits(), v.clamp(-bound, bound).to_bits(), "{v} within ±{bound}");
            }
        }
    }
}
