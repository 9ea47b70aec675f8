//! Overlapping Allan deviation (IEEE Std 952-1997, Annex C; Riley, NIST SP 1065 eq. 16) of a
//! rate signal, in O(N) per averaging time through the cumulative sum ("phase")
//! `x_k = δt·Σ_{i<k} (y_i − ȳ)`:
//!
//! `σ²(m·δt) = Σ_{k=0}^{N−2m} (x_{k+2m} − 2x_{k+m} + x_k)² / (2 (m δt)² (N + 1 − 2m))`.
//!
//! Removing the mean first does not change the result (the second difference cancels a linear
//! phase) but keeps the cumulative sum small, so 10⁷ samples lose no precision.

use crate::error::{Error, Result};
use rayon::prelude::*;

/// Start indices per cache block (8192 values = 64 KiB).
const BLOCK: usize = 1 << 13;

/// Averaging factors `m` (τ = m·δt) spaced evenly in log over `1..=⌊(n−1)/2⌋`, about
/// `per_decade` per decade, unique and increasing.
pub fn allan_m(n: usize, per_decade: usize) -> Vec<usize> {
    let top = n.saturating_sub(1) / 2;
    if top == 0 {
        return vec![];
    }
    let steps = ((top as f64).log10() * per_decade.max(1) as f64).ceil() as usize;
    let mut m: Vec<usize> = (0..=steps)
        .map(|i| (10f64.powf(i as f64 / per_decade.max(1) as f64)).round() as usize)
        .filter(|&m| m >= 1 && m <= top)
        .collect();
    m.dedup();
    m
}

/// Overlapping Allan deviation of `data` (rows of `width` channels, unit of the signal) sampled
/// at `rate` Hz, for each averaging factor in `m`. Returns `len(m)` rows of `width` values and
/// the number of terms of each sum. NaN (a gap) and infinity are errors: the estimator needs a
/// gap-free record.
pub fn overlapping_adev(
    data: &[f64],
    width: usize,
    rate: f64,
    m: &[usize],
) -> Result<(Vec<f64>, Vec<usize>)> {
    if width == 0 || !data.len().is_multiple_of(width) {
        return Err(Error::Value { arg: "data", msg: format!("expected rows of {width} values.") });
    }
    if !(rate.is_finite() && rate > 0.0) {
        return Err(Error::Value {
            arg: "rate",
            msg: format!("expected a positive number of Hz, got {rate}."),
        });
    }
    let n = data.len() / width;
    if let Some(i) = data.iter().position(|x| !x.is_finite()) {
        if data[i].is_nan() {
            return Err(Error::Value {
                arg: "data",
                msg: format!(
                    "row {} is NaN (missing data): the Allan deviation needs a gap-free record.",
                    i / width
                ),
            });
        }
        return Err(Error::NonFinite { arg: "data", row: i / width });
    }
    let top = n.saturating_sub(1) / 2;
    if let Some(&bad) = m.iter().find(|&&m| m == 0 || m > top) {
        return Err(Error::Value {
            arg: "taus",
            msg: format!("averaging factor {bad} is outside 1..={top} for {n} samples."),
        });
    }
    let dt = 1.0 / rate;
    let mut out = vec![0.0; m.len() * width];
    let mut phase = vec![0.0; n + 1];
    for c in 0..width {
        let mean = (0..n).map(|k| data[k * width + c]).sum::<f64>() / n as f64;
        let mut acc = 0.0;
        for k in 0..n {
            phase[k] = acc;
            acc += (data[k * width + c] - mean) * dt;
        }
        phase[n] = acc;
        let x = &phase;
        // Sums of squared second differences over start indices in [lo, hi), for every m.
        // Blocking keeps x[lo..hi] in cache across all m: two memory streams per m, not three.
        let block = |lo: usize, hi: usize| -> Vec<f64> {
            m.iter()
                .map(|&m| {
                    let hi = hi.min(n + 1 - 2 * m);
                    if lo >= hi {
                        return 0.0;
                    }
                    let (a, b, c2) = (&x[lo..hi], &x[lo + m..hi + m], &x[lo + 2 * m..hi + 2 * m]);
                    // Four partial sums break the dependency chain (and vectorise).
                    let mut s = [0.0f64; 4];
                    let len = hi - lo;
                    let chunks = len / 4;
                    for j in 0..chunks {
                        for l in 0..4 {
                            let i = 4 * j + l;
                            let d = c2[i] - 2.0 * b[i] + a[i];
                            s[l] += d * d;
                        }
                    }
                    for i in 4 * chunks..len {
                        let d = c2[i] - 2.0 * b[i] + a[i];
                        s[0] += d * d;
                    }
                    (s[0] + s[1]) + (s[2] + s[3])
                })
                .collect()
        };
        let add = |mut a: Vec<f64>, b: Vec<f64>| {
            a.iter_mut().zip(&b).for_each(|(x, y)| *x += y);
            a
        };
        let starts: Vec<usize> = (0..n).step_by(BLOCK).collect();
        let run = |&lo: &usize| block(lo, (lo + BLOCK).min(n));
        let zero = || vec![0.0; m.len()];
        let sums = if crate::num_threads() > 1 && n * m.len() > 1 << 20 {
            crate::batch::pool().install(|| starts.par_iter().map(run).reduce(zero, add))
        } else {
            starts.iter().map(run).fold(zero(), add)
        };
        let dev = m.iter().zip(&sums).map(|(&m, s)| {
            let tau = m as f64 * dt;
            (s / (2.0 * tau * tau * (n + 1 - 2 * m) as f64)).sqrt()
        });
        for (i, d) in dev.enumerate() {
            out[i * width + c] = d;
        }
    }
    Ok((out, m.iter().map(|&m| n + 1 - 2 * m).collect()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulate::rng::Rng;

    #[test]
    fn white_noise_follows_sigma_over_root_m() {
        let mut r = Rng::stream(3, 0);
        let y: Vec<f64> = (0..200_000).map(|_| r.normal()).collect();
        let m = allan_m(y.len(), 5);
        let (dev, _) = overlapping_adev(&y, 1, 1.0, &m).unwrap();
        for (mi, d) in m.iter().zip(&dev) {
            if *mi <= 100 {
                // σ(τ) = σ/√m; at m ≤ 100 the estimate has > 1000 degrees of freedom (< 3 %).
                assert!((d * (*mi as f64).sqrt() - 1.0).abs() < 0.1, "m = {mi}: {d}");
            }
        }
    }

    #[test]
    fn bad_input_is_reported() {
        assert!(overlapping_adev(&[1.0, f64::NAN, 2.0], 1, 1.0, &[1]).is_err());
        assert!(overlapping_adev(&[1.0, 2.0, 3.0], 1, 1.0, &[2]).is_err());
    }
}
