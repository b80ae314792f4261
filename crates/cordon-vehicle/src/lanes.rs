//! Arithmetic for one vehicle (`f64`) or [`LANES`] of them at once
//! (`f64x4`, one vehicle per vector lane).
//!
//! The body's Runge-Kutta step and the autopilot's attitude and rate loops
//! are written once, generic over [`Real`], and run either way. Each lane
//! does the same IEEE operations in the same order as the scalar code: the
//! four basic operations and `sqrt` are correctly rounded either way;
//! `max`, `min` and selections are comparisons written the same way for
//! both; `atan2` and `sin_cos` are `wide`'s vector functions for both (the
//! scalar code takes lane 0 of a splat). So a vehicle gets the same bits
//! whether it is stepped alone or beside three others, and a run's bits do
//! not depend on how its vehicles are grouped.

use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

/// How many vehicles share one step in vector lanes.
pub const LANES: usize = 4;

/// One vector of [`LANES`] values.
pub type Wide = wide::f64x4;

/// A number for one vehicle or a vector of them, lane by lane.
pub trait Real:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self> + Neg<Output = Self>
{
    /// A comparison's outcome, lane by lane.
    type Mask: Copy + BitAnd<Output = Self::Mask> + BitOr<Output = Self::Mask> + Not<Output = Self::Mask>;
    /// `v` in every lane.
    fn splat(v: f64) -> Self;
    /// |x|.
    fn abs(self) -> Self;
    /// √x (correctly rounded).
    fn sqrt(self) -> Self;
    /// `a > b`.
    fn gt(a: Self, b: Self) -> Self::Mask;
    /// `a < b`.
    fn lt(a: Self, b: Self) -> Self::Mask;
    /// `a <= b`.
    fn le(a: Self, b: Self) -> Self::Mask;
    /// Neither infinite nor NaN.
    fn finite(self) -> Self::Mask;
    /// `a` where `m`, else `b`.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
    /// The angle of (x, y) = (`x`, `self`), in (−π, π] (rad).
    fn atan2(self, x: Self) -> Self;
    /// (sin x, cos x).
    fn sin_cos(self) -> (Self, Self);
    /// `a` where `a > b`, else `b` (so `b` when either is NaN).
    #[inline(always)]
    fn max(self, b: Self) -> Self {
        Self::select(Self::gt(self, b), self, b)
    }
    /// `a` where `a < b`, else `b` (so `b` when either is NaN).
    #[inline(always)]
    fn min(self, b: Self) -> Self {
        Self::select(Self::lt(self, b), self, b)
    }
    /// `a` where `e > 0`, else `b`.
    #[inline(always)]
    fn if_positive(e: Self, a: Self, b: Self) -> Self {
        Self::select(Self::gt(e, Self::splat(0.0)), a, b)
    }
}

impl Real for f64 {
    type Mask = bool;
    #[inline(always)]
    fn splat(v: f64) -> Self {
        v
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f64::abs(self)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn gt(a: Self, b: Self) -> bool {
        a > b
    }
    #[inline(always)]
    fn lt(a: Self, b: Self) -> bool {
        a < b
    }
    #[inline(always)]
    fn le(a: Self, b: Self) -> bool {
        a <= b
    }
    #[inline(always)]
    fn finite(self) -> bool {
        self.is_finite()
    }
    #[inline(always)]
    fn select(m: bool, a: Self, b: Self) -> Self {
        if m {
            a
        } else {
            b
        }
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        Wide::splat(self).atan2(Wide::splat(x)).to_array()[0]
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        let (s, c) = Wide::splat(self).sin_cos();
        (s.to_array()[0], c.to_array()[0])
    }
}

impl Real for Wide {
    type Mask = Wide;
    #[inline(always)]
    fn splat(v: f64) -> Self {
        Wide::splat(v)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        Wide::abs(self)
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        Wide::sqrt(self)
    }
    #[inline(always)]
    fn gt(a: Self, b: Self) -> Wide {
        a.simd_gt(b)
    }
    #[inline(always)]
    fn lt(a: Self, b: Self) -> Wide {
        a.simd_lt(b)
    }
    #[inline(always)]
    fn le(a: Self, b: Self) -> Wide {
        a.simd_le(b)
    }
    #[inline(always)]
    fn finite(self) -> Wide {
        self.is_finite()
    }
    #[inline(always)]
    fn select(m: Wide, a: Self, b: Self) -> Self {
        wide::Select::select(m, a, b)
    }
    #[inline(always)]
    fn atan2(self, x: Self) -> Self {
        Wide::atan2(self, x)
    }
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        Wide::sin_cos(self)
    }
}

/// The lanes of `f(l)` for each lane `l`.
#[inline(always)]
pub fn gather(f: impl Fn(usize) -> f64) -> Wide {
    Wide::new(std::array::from_fn(f))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each lane of the vector functions is the scalar function of that
    /// lane's input, bit for bit, over angles across every octant and
    /// special values at the comparisons' edges.
    #[test]
    fn every_lane_is_the_scalar_function_of_its_input() {
        let mut xs = vec![
            0.0,
            -0.0,
            1e-300,
            -1e-300,
            0.5,
            -0.5,
            0.66,
            1.0 + std::f64::consts::SQRT_2,
        ];
        for i in 0..400 {
            let a = -7.0 + 14.0 * i as f64 / 399.0;
            xs.push(a);
            xs.push(a.exp2() - 3.0);
        }
        for c in xs.chunks(4).filter(|c| c.len() == 4) {
            let v = Wide::new([c[0], c[1], c[2], c[3]]);
            let y = Wide::new([c[3], -c[2], c[1] * 0.3, c[0] + 1.0]);
            let at = Real::atan2(v, y).to_array();
            let (s, co) = Real::sin_cos(v);
            let mx = Real::max(v, y).to_array();
            let mn = Real::min(v, y).to_array();
            let sq = Real::sqrt(Real::abs(v)).to_array();
            for l in 0..4 {
                let (a, b) = (v.to_array()[l], y.to_array()[l]);
                assert_eq!(at[l].to_bits(), Real::atan2(a, b).to_bits(), "atan2({a}, {b})");
                let (ss, cc) = Real::sin_cos(a);
                assert_eq!(s.to_array()[l].to_bits(), ss.to_bits(), "sin {a}");
                assert_eq!(co.to_array()[l].to_bits(), cc.to_bits(), "cos {a}");
                assert_eq!(mx[l].to_bits(), Real::max(a, b).to_bits());
                assert_eq!(mn[l].to_bits(), Real::min(a, b).to_bits());
                assert_eq!(sq[l].to_bits(), Real::sqrt(a.abs()).to_bits());
            }
        }
    }

    /// `wide`'s atan2 and sin_cos, which both paths use, agree with the
    /// standard library to within a few units in the last place.
    #[test]
    fn the_vector_trigonometry_is_within_a_few_ulps_of_libm() {
        for i in 0..2001 {
            let a = -std::f64::consts::PI + std::f64::consts::TAU * i as f64 / 2000.0;
            let (s, c) = Real::sin_cos(a);
            assert!((s - a.sin()).abs() <= 4.0 * f64::EPSILON, "sin {a}");
            assert!((c - a.cos()).abs() <= 4.0 * f64::EPSILON, "cos {a}");
            let (y, x) = (a.sin() * 3.0, a.cos() * 3.0);
            let at = Real::atan2(y, x);
            assert!(
                (at - y.atan2(x)).abs() <= 4.0 * f64::EPSILON * a.abs().max(1.0),
                "atan2 {a}"
            );
        }
    }
}
