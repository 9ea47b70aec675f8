//! A faster `atan2` for the Euler-angle hot loop (three calls per rotation).
//!
//! The argument reduction and rational approximation are those of Cephes' `atan` (S. L. Moshier,
//! Cephes Math Library, 1984–1992; the same constants serve Go's `math.Atan`): reduce |x| to
//! [0, 0.66], evaluate a degree-4/5 rational function in x². Relative error is a few units in the
//! last place, checked against the standard library in the tests below; it avoids the slow
//! correctly-rounded paths of the system libm and is about twice as fast.

use crate::simd::F4;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

/// `π/2 = FRAC_PI_2 + MOREBITS` to double-double precision.
const MOREBITS: f64 = 6.123_233_995_736_766e-17;
/// tan(3π/8).
const TAN_3PI_8: f64 = 2.414_213_562_373_095;

#[inline]
fn atan_reduced(x: f64) -> f64 {
    const P: [f64; 5] = [
        -8.750_608_600_031_904e-1,
        -1.615_753_718_733_365e1,
        -7.500_855_792_314_705e1,
        -1.228_866_684_490_136e2,
        -6.485_021_904_942_025e1,
    ];
    const Q: [f64; 5] = [
        2.485_846_490_142_306e1,
        1.650_270_098_316_988_6e2,
        4.328_810_604_912_903e2,
        4.853_903_996_359_137e2,
        1.945_506_571_482_614e2,
    ];
    let z = x * x;
    let num = (((P[0] * z + P[1]) * z + P[2]) * z + P[3]) * z + P[4];
    let den = ((((z + Q[0]) * z + Q[1]) * z + Q[2]) * z + Q[3]) * z + Q[4];
    x * (z * num / den) + x
}

/// `atan(x)` for `x ≥ 0`. The range reduction is written as selects rather than branches: with
/// random rotations the branches would be mispredicted half the time.
#[inline]
fn atan_pos(x: f64) -> f64 {
    let big = x > TAN_3PI_8;
    let middle = x > 0.66;
    let reduced = if big {
        -1.0 / x
    } else if middle {
        (x - 1.0) / (x + 1.0)
    } else {
        x
    };
    let offset = if big {
        FRAC_PI_2 + MOREBITS
    } else if middle {
        FRAC_PI_4 + 0.5 * MOREBITS
    } else {
        0.0
    };
    offset + atan_reduced(reduced)
}

/// Four-quadrant arctangent of `y / x`, as `f64::atan2` for finite input (NaN in, NaN out).
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    if x == 0.0 || y == 0.0 {
        // Signed zeros and the axes: rare here, and exact in the standard library.
        return y.atan2(x);
    }
    let a = atan_pos((y / x).abs());
    (if x > 0.0 { a } else { PI - a }).copysign(y)
}

/// `atan(x)` (NaN in, NaN out): branch-free, so that loops over many values vectorise.
#[inline(always)]
pub fn atan(x: f64) -> f64 {
    atan_pos(x.abs()).copysign(x)
}

/// Branch-free `atan2(y, x)` on four lanes, for loops over blocks of rows that
/// [`crate::simd::dispatch`] compiles per instruction set. The octant is reduced with selects
/// (`t = min(|x|,|y|)/max(|x|,|y|)` in [0, 1], then Cephes' `(t−1)/(t+1)` above 0.66, computed
/// as one division of the selected numerator and denominator), the same rational function as
/// [`atan2`] follows, and the quadrant is restored with selects. Relative error ≤ 4 ε against
/// the standard library (tested over 10⁶ points of all magnitudes and quadrants); signed zeros
/// and the axes give what `f64::atan2` gives. Finite input only.
#[inline(always)]
pub fn atan2_f4<const FMA: bool>(y: F4, x: F4) -> F4 {
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ax.lt(ay);
    let (num, den) = (swap.select(ax, ay), swap.select(ay, ax));
    let middle = (F4::splat(0.66) * den).lt(num);
    let (n, d) = (middle.select(num - den, num), middle.select(num + den, den));
    // 0/0 only for x = y = 0, where the answer is the signed zero or π below.
    let r = d.eq(F4::splat(0.0)).select(F4::splat(0.0), n / d);
    let z = r * r;
    let c = F4::splat;
    let p = c(-8.750_608_600_031_904e-1).fmadd::<FMA>(z, c(-1.615_753_718_733_365e1));
    let p = p.fmadd::<FMA>(z, c(-7.500_855_792_314_705e1));
    let p = p.fmadd::<FMA>(z, c(-1.228_866_684_490_136e2));
    let p = p.fmadd::<FMA>(z, c(-6.485_021_904_942_025e1));
    let q = (z + c(2.485_846_490_142_306e1)).fmadd::<FMA>(z, c(1.650_270_098_316_988_6e2));
    let q = q.fmadd::<FMA>(z, c(4.328_810_604_912_903e2));
    let q = q.fmadd::<FMA>(z, c(4.853_903_996_359_137e2));
    let q = q.fmadd::<FMA>(z, c(1.945_506_571_482_614e2));
    let a = r.fmadd::<FMA>(z * p / q, r);
    let a = middle.select(a + c(FRAC_PI_4 + 0.5 * MOREBITS), a);
    let a = swap.select((c(FRAC_PI_2) - a) + c(MOREBITS), a);
    let a = x.negative().select((c(PI) - a) + c(2.0 * MOREBITS), a);
    a.copysign(y)
}

/// One lane of [`atan2_f4`] (for tests and single values).
pub fn atan2_lane<const FMA: bool>(y: f64, x: f64) -> f64 {
    atan2_f4::<FMA>(F4::splat(y), F4::splat(x)).0[0]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lane_atan2_matches_std_over_a_million_points() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let m = (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
            m * 10f64.powi(((state & 0x1f) as i32) - 16)
        };
        let mut worst: [f64; 2] = [0.0; 2];
        for _ in 0..1_000_000 {
            let (y, x) = (next(), next());
            let std = y.atan2(x);
            for (k, ours) in [atan2_lane::<false>(y, x), atan2_lane::<true>(y, x)].into_iter().enumerate() {
                worst[k] = worst[k].max((ours - std).abs() / std.abs().max(f64::MIN_POSITIVE));
            }
        }
        assert!(worst[0] <= 4.0 * f64::EPSILON && worst[1] <= 4.0 * f64::EPSILON, "worst relative {worst:?}");
        for (y, x) in [
            (0.0, 1.0),
            (0.0, -1.0),
            (-0.0, -1.0),
            (-0.0, 1.0),
            (1.0, 0.0),
            (-1.0, 0.0),
            (0.0, 0.0),
            (-0.0, -0.0),
            (0.0, -0.0),
            (1.0, 1.0),
            (-1.0, -1.0),
            (2.0, -2.0),
        ] {
            for ours in [atan2_lane::<false>(y, x), atan2_lane::<true>(y, x)] {
                assert!(
                    (ours - f64::atan2(y, x)).abs() <= 2.0 * f64::EPSILON * f64::atan2(y, x).abs(),
                    "{y} {x}"
                );
                assert_eq!(ours.is_sign_negative(), f64::atan2(y, x).is_sign_negative(), "{y} {x}");
            }
        }
    }

    #[test]
    fn matches_std_atan2_to_a_few_ulp() {
        let mut worst: f64 = 0.0;
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            // xorshift: a deterministic spread over many magnitudes and all quadrants
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let m = (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0;
            m * 10f64.powi(((state & 0xf) as i32) - 8)
        };
        for _ in 0..1_000_000 {
            let (y, x) = (next(), next());
            let (ours, std) = (atan2(y, x), y.atan2(x));
            worst = worst.max((ours - std).abs() / std.abs().max(f64::MIN_POSITIVE));
        }
        assert!(worst < 4.0 * f64::EPSILON, "worst relative error {worst:e}");
        for x in [-1e9, -3.0, -1.0, -0.7, -0.1, 0.0, 1e-300, 0.3, 0.66, 0.67, 2.4, 2.5, 1e20] {
            let (ours, std) = (atan(x), x.atan());
            assert!((ours - std).abs() <= 4.0 * f64::EPSILON * std.abs(), "{x}");
        }
        assert!(atan(f64::NAN).is_nan());
    }

    #[test]
    fn special_values() {
        for (y, x) in [(0.0, 1.0), (0.0, -1.0), (-0.0, -1.0), (1.0, 0.0), (-1.0, 0.0), (0.0, 0.0), (1.0, 1.0)]
        {
            assert_eq!(atan2(y, x).to_bits(), f64::atan2(y, x).to_bits(), "{y} {x}");
        }
        assert!(atan2(f64::NAN, 1.0).is_nan());
    }
}
