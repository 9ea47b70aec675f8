//! A faster `atan2` for the Euler-angle hot loop (three calls per rotation).
//!
//! The argument reduction and rational approximation are those of Cephes' `atan` (S. L. Moshier,
//! Cephes Math Library, 1984–1992; the same constants serve Go's `math.Atan`): reduce |x| to
//! [0, 0.66], evaluate a degree-4/5 rational function in x². Relative error is a few units in the
//! last place, checked against the standard library in the tests below; it avoids the slow
//! correctly-rounded paths of the system libm and is about twice as fast.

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

/// Branch-free `atan2(y, x)` for finite input, for loops over blocks of rows that
/// [`crate::simd::dispatch`] vectorises. The octant is reduced with selects
/// (`t = min(|x|,|y|)/max(|x|,|y|)` in [0, 1], then Cephes' `(t−1)/(t+1)` above 0.66, computed
/// as one division of the selected numerator and denominator), the same rational function as
/// [`atan2`] follows, and the quadrant is restored with selects. Relative error ≤ 4 ε against
/// the standard library (tested over 10⁶ points of all magnitudes and quadrants); signed zeros
/// and the axes give exactly what `f64::atan2` gives.
#[inline(always)]
pub fn atan2_lane<const FMA: bool>(y: f64, x: f64) -> f64 {
    use crate::simd::fmadd;
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay > ax;
    let (num, den) = if swap { (ax, ay) } else { (ay, ax) };
    let middle = num > 0.66 * den;
    let (n, d) = if middle { (num - den, num + den) } else { (num, den) };
    // 0/0 only for x = y = 0, where the answer is the signed zero or π below.
    let r = if d == 0.0 { 0.0 } else { n / d };
    let z = r * r;
    let p = fmadd::<FMA>(
        fmadd::<FMA>(
            fmadd::<FMA>(
                fmadd::<FMA>(-8.750_608_600_031_904e-1, z, -1.615_753_718_733_365e1),
                z,
                -7.500_855_792_314_705e1,
            ),
            z,
            -1.228_866_684_490_136e2,
        ),
        z,
        -6.485_021_904_942_025e1,
    );
    let q = fmadd::<FMA>(
        fmadd::<FMA>(
            fmadd::<FMA>(
                fmadd::<FMA>(z + 2.485_846_490_142_306e1, z, 1.650_270_098_316_988_6e2),
                z,
                4.328_810_604_912_903e2,
            ),
            z,
            4.853_903_996_359_137e2,
        ),
        z,
        1.945_506_571_482_614e2,
    );
    let mut a = fmadd::<FMA>(r, z * p / q, r);
    if middle {
        a += FRAC_PI_4 + 0.5 * MOREBITS;
    }
    if swap {
        a = (FRAC_PI_2 - a) + MOREBITS;
    }
    if x.is_sign_negative() {
        a = (PI - a) + 2.0 * MOREBITS;
    }
    a.copysign(y)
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
