//! A small, fast, seedable random number generator: xoshiro256++ (Blackman & Vigna, "Scrambled
//! linear pseudorandom number generators", ACM TOMS 47(4), 2021), seeded by SplitMix64, with
//! normal deviates by the ziggurat method of Marsaglia & Tsang (J. Stat. Softw. 5(8), 2000) in
//! Doornik's floating-point form (ZIGNOR, 2005): 128 layers, one 64-bit draw per deviate in
//! about 99 % of the cases.
//!
//! Every error term of the simulator draws from its own stream (`Rng::stream(seed, id)`), so
//! switching one term on or off leaves the draws of all others unchanged.

/// xoshiro256++ state.
#[derive(Clone, Debug)]
pub struct Rng {
    s: [u64; 4],
}

fn splitmix(x: &mut u64) -> u64 {
    *x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *x;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Rng {
    /// The generator of stream `id` for `seed` (distinct `(seed, id)` give unrelated streams).
    pub fn stream(seed: u64, id: u64) -> Self {
        let mut x = seed ^ id.wrapping_mul(0xD1B5_4A32_D192_ED03);
        let mut s = [0u64; 4];
        for v in s.iter_mut() {
            *v = splitmix(&mut x);
        }
        Rng { s }
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let r = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        r
    }

    /// Uniform in [0, 1) with 53 random bits.
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal deviate (ziggurat).
    #[inline]
    pub fn normal(&mut self) -> f64 {
        let z = zig();
        loop {
            let bits = self.next_u64();
            // The top 53 bits make u in (−1, 1), the low 7 bits pick the layer: independent bits.
            let u = 2.0 * ((bits >> 11) as f64 * (1.0 / (1u64 << 53) as f64)) - 1.0;
            let i = (bits & 0x7F) as usize;
            if u.abs() < z.ratio[i] {
                return u * z.x[i];
            }
            if i == 0 {
                return self.tail(u < 0.0);
            }
            let x = u * z.x[i];
            let f0 = (-0.5 * (z.x[i] * z.x[i] - x * x)).exp();
            let f1 = (-0.5 * (z.x[i + 1] * z.x[i + 1] - x * x)).exp();
            if f1 + self.uniform() * (f0 - f1) < 1.0 {
                return x;
            }
        }
    }

    /// A deviate beyond the base layer's edge `R` (Marsaglia 1964).
    #[cold]
    fn tail(&mut self, negative: bool) -> f64 {
        loop {
            // ln of a uniform in (0, 1]: never ln(0).
            let x = (1.0 - self.uniform()).ln() / ZIG_R;
            let y = (1.0 - self.uniform()).ln();
            if -2.0 * y >= x * x {
                return if negative { x - ZIG_R } else { ZIG_R - x };
            }
        }
    }

    /// Three independent standard normal deviates.
    #[inline]
    pub fn normal3(&mut self) -> [f64; 3] {
        [self.normal(), self.normal(), self.normal()]
    }
}

const ZIG_C: usize = 128;
const ZIG_R: f64 = 3.442619855899;
const ZIG_V: f64 = 9.91256303526217e-3;

/// Layer edges `x[i]` (x[0] = V/f(R), x[1] = R, ..., x[128] = 0) and their ratios.
struct Zig {
    x: [f64; ZIG_C + 1],
    ratio: [f64; ZIG_C],
}

fn zig() -> &'static Zig {
    static Z: std::sync::OnceLock<Zig> = std::sync::OnceLock::new();
    Z.get_or_init(|| {
        let mut x = [0.0; ZIG_C + 1];
        let mut f = (-0.5 * ZIG_R * ZIG_R).exp();
        x[0] = ZIG_V / f;
        x[1] = ZIG_R;
        for i in 2..ZIG_C {
            x[i] = (-2.0 * (ZIG_V / x[i - 1] + f).ln()).sqrt();
            f = (-0.5 * x[i] * x[i]).exp();
        }
        let ratio = std::array::from_fn(|i| x[i + 1] / x[i]);
        Zig { x, ratio }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deterministic_and_standard_moments() {
        let mut a = Rng::stream(7, 1);
        let mut b = Rng::stream(7, 1);
        assert_eq!(a.next_u64(), b.next_u64());
        assert_ne!(Rng::stream(7, 2).next_u64(), Rng::stream(7, 1).next_u64());
        let n = 200_000;
        let mut r = Rng::stream(1, 0);
        let x: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let m = x.iter().sum::<f64>() / n as f64;
        let v = x.iter().map(|z| (z - m) * (z - m)).sum::<f64>() / (n - 1) as f64;
        // Standard errors: mean 1/√n ≈ 0.0022, variance √(2/n) ≈ 0.0032; allow 5 of each.
        assert!(m.abs() < 0.011, "{m}");
        assert!((v - 1.0).abs() < 0.016, "{v}");
        // Kurtosis 3 (standard error √(24/n) ≈ 0.011) and the tail beyond the base layer,
        // P(|z| > R) = 5.76e-4 (standard error ≈ 5.4e-5), both within 5 standard errors.
        let k = x.iter().map(|z| (z - m).powi(4)).sum::<f64>() / n as f64 / (v * v);
        assert!((k - 3.0).abs() < 0.055, "{k}");
        let tail = x.iter().filter(|z| z.abs() > ZIG_R).count() as f64 / n as f64;
        assert!((tail - 5.76e-4).abs() < 2.7e-4, "{tail}");
    }
}
