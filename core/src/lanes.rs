//! `N` floats (f64 unless said) that move together: element-wise arithmetic the compiler turns
//! into vector instructions, so a per-pixel computation written once runs on one pixel (`N` = 1)
//! or on a few at a time, each lane rounding exactly as the one-pixel code does (IEEE
//! operations, one at a time, in the same order: no fused multiply-add, no reassociation).
//!
//! Branches become [`Lanes::select`]: both sides are computed and each lane keeps its own, so
//! a side a lane does not take may hold anything (a division by 0), never looked at. A lane's
//! condition is a [`Mask`]: its bits all set or all clear, as a vector comparison leaves it, so
//! conditions combine and choose in the registers (as arrays of `bool` they went through a byte
//! per lane, and that shuffling was a third of the S filter's lane code).

use std::fmt::Debug;
use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

/// What a lane holds: f64, or f32 where the values are f32 to begin with and twice the lanes
/// fit a register (the S filter's windows, whose sums are f32).
pub(crate) trait Element:
    Copy
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// An unsigned integer of the same width, for a lane's [`Mask`].
    type Bits: Copy
        + Debug
        + PartialEq
        + BitAnd<Output = Self::Bits>
        + BitOr<Output = Self::Bits>
        + Not<Output = Self::Bits>;
    /// Every bit of [`Element::Bits`] set.
    const ALL: Self::Bits;
    const NONE: Self::Bits;
    fn to_bits(self) -> Self::Bits;
    fn from_bits(bits: Self::Bits) -> Self;
    /// A constant in this precision.
    fn of(v: f64) -> Self;
    fn sqrt(self) -> Self;
    fn abs(self) -> Self;
    fn max(self, other: Self) -> Self;
    fn min(self, other: Self) -> Self;
    fn copysign(self, sign: Self) -> Self;
    fn is_finite(self) -> bool;
}

macro_rules! element {
    ($t:ident, $bits:ident) => {
        impl Element for $t {
            type Bits = $bits;
            const ALL: $bits = $bits::MAX;
            const NONE: $bits = 0;
            #[inline(always)]
            fn to_bits(self) -> $bits {
                $t::to_bits(self)
            }
            #[inline(always)]
            fn from_bits(bits: $bits) -> Self {
                $t::from_bits(bits)
            }
            #[inline(always)]
            fn of(v: f64) -> Self {
                v as $t
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                $t::sqrt(self)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                $t::abs(self)
            }
            #[inline(always)]
            fn max(self, other: Self) -> Self {
                $t::max(self, other)
            }
            #[inline(always)]
            fn min(self, other: Self) -> Self {
                $t::min(self, other)
            }
            #[inline(always)]
            fn copysign(self, sign: Self) -> Self {
                $t::copysign(self, sign)
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                $t::is_finite(self)
            }
        }
    };
}

element!(f32, u32);
element!(f64, u64);

/// Per lane of a [`Lanes`] of `T`, whether a condition holds: all of the lane's bits set, or
/// none.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Mask<const N: usize, T: Element = f64>([T::Bits; N]);

impl<const N: usize, T: Element> Mask<N, T> {
    /// Every lane, or none.
    #[inline(always)]
    pub(crate) fn splat(holds: bool) -> Self {
        Mask([Self::bits(holds); N])
    }

    /// A lane's bits where it `holds`, or not.
    #[inline(always)]
    fn bits(holds: bool) -> T::Bits {
        if holds {
            T::ALL
        } else {
            T::NONE
        }
    }

    /// Whether lane `l` holds.
    #[inline(always)]
    pub(crate) fn lane(&self, l: usize) -> bool {
        self.0[l] != T::NONE
    }

    /// Where this holds and every one of `values` is finite: a loop, not an iterator chain
    /// (whose `fold` the inliner left a call, in the S filter's innermost code).
    #[inline(always)]
    pub(crate) fn and_finite(mut self, values: &[Lanes<N, T>]) -> Self {
        for v in values {
            self = self & v.finite();
        }
        self
    }

    /// Whether any lane holds.
    #[inline(always)]
    pub(crate) fn any(&self) -> bool {
        // A loop, not `fold` (see [`Mask::and_finite`]).
        let mut any = T::NONE;
        for m in self.0 {
            any = any | m;
        }
        any != T::NONE
    }
}

impl<const N: usize, T: Element> Not for Mask<N, T> {
    type Output = Self;
    #[inline(always)]
    fn not(mut self) -> Self {
        for m in &mut self.0 {
            *m = !*m;
        }
        self
    }
}

impl<const N: usize, T: Element> BitAnd for Mask<N, T> {
    type Output = Self;
    #[inline(always)]
    fn bitand(mut self, other: Self) -> Self {
        for (m, o) in self.0.iter_mut().zip(other.0) {
            *m = *m & o;
        }
        self
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Lanes<const N: usize, T: Element = f64>(pub(crate) [T; N]);

/// `L` values of `plane` from `x`: a row's lane group, as an array.
#[inline(always)]
pub(crate) fn group<const L: usize>(plane: &[f32], x: usize) -> [f32; L] {
    plane[x..x + L].try_into().expect("a lane group of the row")
}

impl<const N: usize> Lanes<N, f32> {
    /// [`group`] as lanes.
    #[inline(always)]
    pub(crate) fn group(plane: &[f32], x: usize) -> Self {
        Lanes(group(plane, x))
    }
}

impl<const N: usize, T: Element> Lanes<N, T> {
    #[inline(always)]
    pub(crate) fn splat(v: T) -> Self {
        Lanes([v; N])
    }

    // Each lane operation is a loop over the lanes, not `array::map` or `array::from_fn`: their
    // machinery (`try_map`) was sometimes left a call by the inliner, and a lane group's values
    // then went through memory.
    #[inline(always)]
    fn map(mut self, f: impl Fn(T) -> T) -> Self {
        for v in &mut self.0 {
            *v = f(*v);
        }
        self
    }

    #[inline(always)]
    fn zip(mut self, other: Self, f: impl Fn(T, T) -> T) -> Self {
        for (v, o) in self.0.iter_mut().zip(other.0) {
            *v = f(*v, o);
        }
        self
    }

    #[inline(always)]
    fn test(self, other: Self, f: impl Fn(T, T) -> bool) -> Mask<N, T> {
        let mut mask = [T::NONE; N];
        for ((m, v), o) in mask.iter_mut().zip(self.0).zip(other.0) {
            *m = Mask::<N, T>::bits(f(v, o));
        }
        Mask(mask)
    }

    #[inline(always)]
    pub(crate) fn sqrt(self) -> Self {
        self.map(T::sqrt)
    }

    #[inline(always)]
    pub(crate) fn abs(self) -> Self {
        self.map(T::abs)
    }

    /// [`f64::max`] per lane (a NaN lane takes the other value).
    #[inline(always)]
    pub(crate) fn max(self, other: Self) -> Self {
        self.zip(other, T::max)
    }

    #[inline(always)]
    pub(crate) fn min(self, other: Self) -> Self {
        self.zip(other, T::min)
    }

    /// `self`'s magnitudes with `sign`'s signs.
    #[inline(always)]
    pub(crate) fn copysign(self, sign: Self) -> Self {
        self.zip(sign, T::copysign)
    }

    /// Per lane, `if_true` where `mask` holds, else `if_false`.
    #[inline(always)]
    pub(crate) fn select(mask: Mask<N, T>, if_true: Self, mut if_false: Self) -> Self {
        for ((v, t), m) in if_false.0.iter_mut().zip(if_true.0).zip(mask.0) {
            *v = T::from_bits((t.to_bits() & m) | (v.to_bits() & !m));
        }
        if_false
    }

    #[inline(always)]
    pub(crate) fn ge(self, other: Self) -> Mask<N, T> {
        self.test(other, |a, b| a >= b)
    }

    #[inline(always)]
    pub(crate) fn gt(self, other: Self) -> Mask<N, T> {
        self.test(other, |a, b| a > b)
    }

    #[inline(always)]
    pub(crate) fn lt(self, other: Self) -> Mask<N, T> {
        self.test(other, |a, b| a < b)
    }

    #[inline(always)]
    pub(crate) fn eq(self, other: Self) -> Mask<N, T> {
        self.test(other, |a, b| a == b)
    }

    /// Per lane, whether it is finite.
    #[inline(always)]
    pub(crate) fn finite(self) -> Mask<N, T> {
        self.test(self, |a, _| a.is_finite())
    }

    /// [`f64::clamp`] per lane (`min ≤ max`): the same comparisons in the same order, so a
    /// signed zero comes out as it does there.
    #[inline(always)]
    pub(crate) fn clamp(self, min: Self, max: Self) -> Self {
        let low = Lanes::select(self.lt(min), min, self);
        Lanes::select(low.gt(max), max, low)
    }

    /// Lane `l` of each.
    #[inline(always)]
    pub(crate) fn lane<const M: usize>(values: &[Self; M], l: usize) -> [T; M] {
        values.map(|v| v.0[l])
    }
}

/// `fn $widest(args) -> R` calling `$portable` (an `#[inline(always)]` function, and what it
/// calls for its loops) built for the widest vectors the CPU has: AVX-512 (x86-64-v4: F, VL,
/// DQ, BW) as `$avx512`, else AVX2 as `$avx2`, else as it is elsewhere. The same operations
/// every way, so the same bits, with sixteen f32 lanes to a register in the loops the compiler
/// vectorises (eight in the lane code, with mask registers for its selects), eight in AVX2's,
/// where the baseline x86-64 has four. (On this Zen 4 the AVX-512 build of the estimate took 8%
/// less time than the AVX2 one.) `$avx512` and `$avx2` are there for the tests that hold them
/// to the portable build.
macro_rules! widest {
    ($(#[$attr:meta])* fn $widest:ident, $avx512:ident, $avx2:ident => $portable:ident $(::<$wide:literal, $narrow:literal>)? ($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)?) => {
        $(#[$attr])*
        fn $widest($($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            if $crate::lanes::has_avx512() {
                // SAFETY: the CPU has what the AVX-512 build asks of it beyond safe code.
                #[allow(unsafe_code)]
                return unsafe { $avx512($($arg),*) };
            }
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2, all that the AVX2 build asks of it beyond safe code.
                #[allow(unsafe_code)]
                return unsafe { $avx2($($arg),*) };
            }
            $portable $(::<$narrow>)? ($($arg),*)
        }

        #[doc = concat!("[`", stringify!($portable), "`] built for AVX-512 (the caller checks the CPU has it: [`crate::lanes::has_avx512`]).")]
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2,avx512f,avx512vl,avx512dq,avx512bw")]
        fn $avx512($($arg: $ty),*) $(-> $ret)? {
            $portable $(::<$wide>)? ($($arg),*)
        }

        #[doc = concat!("[`", stringify!($portable), "`] built for AVX2 (the caller checks the CPU has it).")]
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        fn $avx2($($arg: $ty),*) $(-> $ret)? {
            $portable $(::<$narrow>)? ($($arg),*)
        }
    };
}

/// Which build of a [`widest`] function a test calls.
#[cfg(test)]
#[derive(Clone, Copy, Debug)]
pub(crate) enum Build {
    Avx512,
    Avx2,
    Portable,
}

/// Whether the CPU has the AVX-512 that [`widest`]'s AVX-512 builds are compiled for.
#[cfg(target_arch = "x86_64")]
pub(crate) fn has_avx512() -> bool {
    use std::arch::is_x86_feature_detected as has;
    has!("avx2") && has!("avx512f") && has!("avx512vl") && has!("avx512dq") && has!("avx512bw")
}
pub(crate) use widest;

/// `[f(0), f(1), f(2)]`, for the lane code's vectors and matrices: as `array::from_fn` makes
/// it, without the machinery the inliner sometimes left a call (see [`Lanes`]'s operations).
#[inline(always)]
pub(crate) fn three<T>(mut f: impl FnMut(usize) -> T) -> [T; 3] {
    [f(0), f(1), f(2)]
}

macro_rules! element_wise {
    ($trait:ident, $method:ident, $op:tt) => {
        impl<const N: usize, T: Element> $trait for Lanes<N, T> {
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

impl<const N: usize, T: Element> Neg for Lanes<N, T> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        self.map(|v| -v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bools<const N: usize>(mask: Mask<N>) -> [bool; N] {
        std::array::from_fn(|l| mask.lane(l))
    }

    #[test]
    fn each_lane_computes_what_one_value_does() {
        let (a, b) = (Lanes([1.5, -0.0, f64::NAN, 3.0]), Lanes([2.0, 0.0, 1.0, -f64::INFINITY]));
        assert_eq!((a + b).0[0], 3.5);
        assert_eq!((a - b).0[3], f64::INFINITY);
        assert_eq!((a * b).0[1].to_bits(), (-0.0f64 * 0.0).to_bits());
        assert_eq!((a / b).0[3].to_bits(), (3.0 / -f64::INFINITY).to_bits());
        assert_eq!(a.max(b).0[2], 1.0, "f64::max takes the number over a NaN");
        assert_eq!(bools(a.ge(b)), [false, true, false, true]);
        let mask = Lanes([0.0, 1.0, 0.0, 1.0]).eq(Lanes::splat(0.0));
        assert_eq!(Lanes::select(mask, a, b).0[..2], [1.5, 0.0]);
        assert!(mask.lane(2) && !mask.lane(3) && mask.any() && !Mask::<4>::splat(false).any());
        assert_eq!(bools(mask & a.ge(b)), [false, false, false, false]);
        let signed = a.copysign(-b).0;
        assert_eq!([signed[0], signed[1], signed[3]].map(f64::to_bits), [-1.5f64, -0.0, 3.0].map(f64::to_bits));
        assert!(signed[2].is_nan() && signed[2].is_sign_negative());
        assert_eq!(bools(a.finite()), [true, true, false, true]);
        assert_eq!(bools(a.lt(b)), [true, false, false, false]);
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
