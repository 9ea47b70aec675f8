//! A small, fast, seedable random number generator: xoshiro256++ (Blackman & Vigna, "Scrambled
//! linear pseudorandom number generators", ACM TOMS 47(4), 2021), seeded by SplitMix64, with
//! normal deviates by the Marsaglia polar method.
//!
//! Every error term of the simulator draws from its own stream (`Rng::stream(seed, id)`), so
//! switching one term on or off leaves the draws of all others unchanged.

/// xoshiro256++ state.
#[derive(Clone, Debug)]
pub struct Rng {
    s: [u64; 4],
    spare: Option<f64>,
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
        Rng { s, spare: None }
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

    /// Standard normal deviate (Marsaglia polar method; the second value of each pair is kept).
    #[inline]
    pub fn normal(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        loop {
            let u = 2.0 * self.uniform() - 1.0;
            let v = 2.0 * self.uniform() - 1.0;
            let s = u * u + v * v;
            if s > 0.0 && s < 1.0 {
                let f = (-2.0 * s.ln() / s).sqrt();
                self.spare = Some(v * f);
                return u * f;
            }
        }
    }

    /// Three independent standard normal deviates.
    #[inline]
    pub fn normal3(&mut self) -> [f64; 3] {
        [self.normal(), self.normal(), self.normal()]
    }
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
    }
}
