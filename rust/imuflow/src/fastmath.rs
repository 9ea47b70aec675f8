//! A faster `atan2` for the Euler-angle hot loop (three calls per rotation), and a four-lane
//! `sin`/`cos` for the other direction (three half-angles per rotation).
//!
//! The argument reduction and rational approximation are those of Cephes' `atan` (S. L. Moshier,
//! Cephes Math Library, 1984–1992; the same constants serve Go's `math.Atan`): reduce |x| to
//! [0, 0.66], evaluate a degree-4/5 rational function in x². Relative error is a few units in the
//! last place, checked against the standard library in the tests below; it avoids the slow
//! correctly-rounded paths of the system libm and is about twice as fast.
//!
//! `sin_cos_f4` is Cephes' `sin.c`/`cos.c`: x reduced by the nearest multiple m of π/2 (π/2 in
//! three parts, Cody–Waite, exact products for |m| < 2³¹), a degree-6 polynomial each for sin and
//! cos on [−π/4, π/4], and m mod 4 choosing which is which and its sign — with selects instead of
//! branches, both polynomials evaluated for every lane.

use crate::simd::{F, F4};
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
    atan2_lanes::<4, FMA>(y, x)
}

/// [`atan2_f4`] on any number of lanes (the same operations lane by lane, so the same values).
#[inline(always)]
pub fn atan2_lanes<const N: usize, const FMA: bool>(y: F<N>, x: F<N>) -> F<N> {
    let c = F::<N>::splat;
    let a = atan2_first_quadrant::<N, FMA>(y.abs(), x.abs());
    let a = x.negative().select((c(PI) - a) + c(2.0 * MOREBITS), a);
    a.copysign(y)
}

/// [`atan2_lanes`] for `y, x ≥ +0` (the same values there, without the quadrant's selects).
#[inline(always)]
pub fn atan2_first_quadrant<const N: usize, const FMA: bool>(ay: F<N>, ax: F<N>) -> F<N> {
    let swap = ax.lt(ay);
    let (num, den) = (swap.select(ax, ay), swap.select(ay, ax));
    let middle = (F::<N>::splat(0.66) * den).lt(num);
    let (n, d) = (middle.select(num - den, num), middle.select(num + den, den));
    // 0/0 only for x = y = 0, where the answer is the signed zero or π below.
    let r = d.eq(F::<N>::splat(0.0)).select(F::<N>::splat(0.0), n / d);
    let z = r * r;
    let c = F::<N>::splat;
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
    swap.select((c(FRAC_PI_2) - a) + c(MOREBITS), a)
}

/// One lane of [`atan2_f4`] (for tests and single values).
pub fn atan2_lane<const FMA: bool>(y: f64, x: f64) -> f64 {
    atan2_f4::<FMA>(F4::splat(y), F4::splat(x)).0[0]
}

/// Cephes' `sincof`: `sin z = z + z³·P(z²)` on [−π/4, π/4].
const SIN_COEF: [f64; 6] = [
    1.589_623_015_765_465_7e-10,
    -2.505_074_776_285_780_7e-8,
    2.755_731_362_138_572_3e-6,
    -1.984_126_982_958_954e-4,
    8.333_333_333_322_118e-3,
    -1.666_666_666_666_663e-1,
];
/// Cephes' `coscof`: `cos z = 1 − z²/2 + z⁴·Q(z²)` on [−π/4, π/4].
const COS_COEF: [f64; 6] = [
    -1.135_853_652_138_768_2e-11,
    2.087_570_084_197_473_3e-9,
    -2.755_731_417_929_674e-7,
    2.480_158_728_885_170_4e-5,
    -1.388_888_888_887_305_6e-3,
    4.166_666_666_666_659e-2,
];
/// π/2 as Cephes' `DP1 + DP2 + DP3` doubled: the first part has 22 significant bits.
const PIO2: [f64; 3] = [1.570_796_251_296_997, 7.549_789_415_861_596e-8, 5.390_302_858_158_119e-15];
/// Beyond this |x| the three-part reduction loses accuracy (Cephes' `lossth` is 1.07·10⁹).
pub const SIN_COS_MAX: f64 = 1e8;

/// `(sin x, cos x)` of four lanes for |x| ≤ [`SIN_COS_MAX`] (finite input only). Error ≤ 2 ε
/// absolute against the standard library, relative for |x| < 1 (tested over 10⁶ points).
#[inline(always)]
pub fn sin_cos_f4<const FMA: bool>(x: F4) -> (F4, F4) {
    // Adding 1.5·2⁵² rounds to an integer, which then sits in the low mantissa bits.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    let c = F4::splat;
    let t = x * c(std::f64::consts::FRAC_2_PI) + c(ROUND);
    let m = t - c(ROUND);
    let z = ((x - m * c(PIO2[0])) - m * c(PIO2[1])) - m * c(PIO2[2]);
    let zz = z * z;
    let horner = |k: [f64; 6]| k[1..].iter().fold(c(k[0]), |p, &k| p.fmadd::<FMA>(zz, c(k)));
    // sin z has the sign of z on [−π/4, π/4]; the copy keeps sin(−0) = −0.
    let s = z.fmadd::<FMA>(zz * horner(SIN_COEF), z).copysign(z);
    let co = (zz * zz).fmadd::<FMA>(horner(COS_COEF), c(1.0) - c(0.5) * zz);
    // Quadrant m mod 4: odd swaps sin and cos; sin is negative in 2, 3, cos in 1, 2.
    let quadrant = |i: usize| t.0[i].to_bits() & 3;
    let lanes = |f: &dyn Fn(usize) -> f64| F([f(0), f(1), f(2), f(3)]);
    let pick = |i: usize, odd_pick: f64, even_pick: f64, flip: bool| {
        let v = if quadrant(i) & 1 == 1 { odd_pick } else { even_pick };
        f64::from_bits(v.to_bits() ^ (u64::from(flip) << 63))
    };
    let sin = lanes(&|i| pick(i, co.0[i], s.0[i], quadrant(i) & 2 != 0));
    let cos = lanes(&|i| pick(i, s.0[i], co.0[i], matches!(quadrant(i), 1 | 2)));
    (sin, cos)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lane_atan2_matches_std_over_a_million_points() {
        let mut rng = crate::test_rng::Xorshift(0x9e37_79b9_7f4a_7c15u64);
        let mut next = move || rng.spread(0x1f, 16);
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
        let mut rng = crate::test_rng::Xorshift(0x2545_f491_4f6c_dd1du64);
        let mut next = move || rng.spread(0xf, 8);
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

    #[test]
    fn lane_sin_cos_match_std_over_a_million_points() {
        let mut rng = crate::test_rng::Xorshift(0x853c_49e6_748f_ea9bu64);
        let mut next = move || rng.spread(0xf, 7);
        let mut worst: [f64; 2] = [0.0; 2];
        let mut check = |x: f64| {
            for (k, fma) in [false, true].into_iter().enumerate() {
                let (s, c) =
                    if fma { sin_cos_f4::<true>(F4::splat(x)) } else { sin_cos_f4::<false>(F4::splat(x)) };
                let (es, ec) = (x.sin(), x.cos());
                let scale = |v: f64| if x.abs() < 1.0 { v.abs().max(f64::MIN_POSITIVE) } else { 1.0 };
                worst[k] = worst[k].max((s.0[0] - es).abs() / scale(es)).max((c.0[0] - ec).abs() / scale(ec));
            }
        };
        for _ in 0..1_000_000 {
            check(next());
        }
        for k in -64..=64 {
            // the quadrant edges, where m changes
            let edge = k as f64 * std::f64::consts::FRAC_PI_4;
            for x in [edge, edge.next_up(), edge.next_down(), -0.0, 0.0, 1e-300, SIN_COS_MAX, -SIN_COS_MAX] {
                check(x);
            }
        }
        assert!(worst[0] <= 2.0 * f64::EPSILON && worst[1] <= 2.0 * f64::EPSILON, "worst {worst:?}");
        let (s, c) = sin_cos_f4::<false>(F4::splat(-0.0));
        assert!(s.0[0] == 0.0 && s.0[0].is_sign_negative() && c.0[0] == 1.0);
    }
}
