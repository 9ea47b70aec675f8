//! Overlapping Allan deviation (IEEE Std 952-1997, Annex C; Riley, NIST SP 1065 eq. 16) of a
//! rate signal, in O(N) per averaging time through the cumulative sum ("phase")
//! `x_k = δt·Σ_{i<k} (y_i − ȳ)`:
//!
//! `σ²(m·δt) = Σ_{k=0}^{N−2m} (x_{k+2m} − 2x_{k+m} + x_k)² / (2 (m δt)² (N + 1 − 2m))`.
//!
//! Removing the mean first does not change the result (the second difference cancels a linear
//! phase) but keeps the cumulative sum small, so 10⁷ samples lose no precision.

use crate::error::{Error, Result, check_rate};
use rayon::prelude::*;

/// Start indices per cache block (8192 values = 64 KiB).
const BLOCK: usize = 1 << 13;

/// The most averaging times per decade [`allan_m`] accepts (more only repeat the same `m`).
pub const MAX_PER_DECADE: i64 = 1000;

/// Averaging factors `m` (τ = m·δt) spaced evenly in log over `1..=⌊(n−1)/2⌋`, about
/// `per_decade` (1 to 1000) per decade, unique and increasing.
pub fn allan_m(n: usize, per_decade: i64) -> Result<Vec<usize>> {
    if !(1..=MAX_PER_DECADE).contains(&per_decade) {
        return Err(Error::Value {
            arg: "per_decade",
            msg: format!("expected 1 to {MAX_PER_DECADE} averaging times per decade, got {per_decade}."),
        });
    }
    let top = n.saturating_sub(1) / 2;
    if top == 0 {
        return Ok(vec![]);
    }
    let steps = ((top as f64).log10() * per_decade as f64).ceil() as usize;
    let mut m: Vec<usize> = (0..=steps)
        .map(|i| (10f64.powf(i as f64 / per_decade as f64)).round() as usize)
        .filter(|&m| m >= 1 && m <= top)
        .collect();
    m.dedup();
    Ok(m)
}

/// A power of two near `big` (1 for 0): an exact scale (dividing by it rounds nothing) that
/// stays normal and finite for every double (`log2` of the largest one rounds to 1024).
fn power_of_two_near(big: f64) -> f64 {
    if big > 0.0 {
        let e = (big.log2().round() as i64).clamp(-1022, 1023);
        f64::from_bits(((e + 1023) as u64) << 52)
    } else {
        1.0
    }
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
    check_rate("rate", rate)?;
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
    let mut out = vec![0.0; m.len() * width];
    let mut phase = vec![0.0; n + 1];
    for c in 0..width {
        // σ(τ) is linear in the data and free of the sample period (the phase and τ both carry
        // it): computed on the data over a power of two near its largest value, in sample units,
        // it neither overflows for readings near 1e300 nor for a rate of 1e300 Hz (exact
        // scaling, so ordinary data gives the same value to rounding).
        let big = (0..n).map(|k| data[k * width + c].abs()).fold(0.0, f64::max);
        let scale = power_of_two_near(big);
        let mean = (0..n).map(|k| data[k * width + c] / scale).sum::<f64>() / n as f64;
        let mut acc = 0.0;
        for k in 0..n {
            phase[k] = acc;
            acc += data[k * width + c] / scale - mean;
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
            let tau = m as f64; // in samples: the period cancels (see above)
            scale * (s / (2.0 * tau * tau * (n + 1 - 2 * m) as f64)).sqrt()
        });
        for (i, d) in dev.enumerate() {
            if !d.is_finite() {
                // Swings of ±1e308 between clusters: σ itself is beyond the largest double.
                return Err(Error::Value {
                    arg: "data",
                    msg: format!(
                        "channel {c}'s Allan deviation exceeds the range of a double (values near {big:e})."
                    ),
                });
            }
            out[i * width + c] = d;
        }
    }
    Ok((out, m.iter().map(|&m| n + 1 - 2 * m).collect()))
}

/// `σ²` of flicker (bias-instability) noise per `B²` (IEEE Std 952-1997): `2 ln 2 / π`.
pub const FLICKER: f64 = 2.0 * std::f64::consts::LN_2 / std::f64::consts::PI;

/// The noise types of the Allan fit, by the exponent `α` of the rate's power spectrum
/// `S(f) ∝ f^α` (NIST SP 1065 §5.2): white rate noise (angle random walk, `α = 0`), flicker
/// (bias instability, `α = −1`), random walk of the rate (`α = −2`).
const ALPHAS: [i32; 3] = [0, -1, -2];

/// Equivalent degrees of freedom of the overlapping Allan variance at averaging factor `m` of
/// `n` rate samples (`n + 1` phase points) for power-law noise `α` (NIST SP 1065 Table 5, the
/// simple formulae of allantools' `edf_simple`: Howe, Allan & Barnes 1981).
pub fn edf(n: usize, m: usize, alpha: i32) -> f64 {
    let (big_n, m) = ((n + 1) as f64, m as f64);
    let v = match alpha {
        2 => (big_n + 1.0) * (big_n - 2.0 * m) / (2.0 * (big_n - m)),
        1 => {
            let a = (big_n - 1.0) / (2.0 * m);
            let b = (2.0 * m + 1.0) * (big_n - 1.0) / 4.0;
            (a.ln() * b.ln()).sqrt().exp()
        }
        0 => {
            (3.0 * (big_n - 1.0) / (2.0 * m) - 2.0 * (big_n - 2.0) / big_n)
                * (4.0 * m * m / (4.0 * m * m + 5.0))
        }
        -1 if m == 1.0 => 2.0 * (big_n - 2.0) / (2.3 * big_n - 4.9),
        -1 => 5.0 * big_n * big_n / (4.0 * m * (big_n + 3.0 * m)),
        _ => {
            (big_n - 2.0) / (m * (big_n - 3.0).powi(2))
                * ((big_n - 1.0).powi(2) - 3.0 * m * (big_n - 1.0) + 4.0 * m * m)
        }
    };
    // The formulae are asymptotic; at the last few m of short records they dip below 1.
    v.max(1.0)
}

/// The regularised lower incomplete gamma function `P(a, x)` (series for `x < a + 1`, Lentz's
/// continued fraction otherwise; Numerical Recipes §6.2), to ~1e-14.
fn gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let ln_pre = a * x.ln() - x - ln_gamma(a);
    if x < a + 1.0 {
        let (mut sum, mut term, mut ap) = (1.0 / a, 1.0 / a, a);
        for _ in 0..10_000 {
            ap += 1.0;
            term *= x / ap;
            sum += term;
            if term.abs() < sum.abs() * 1e-16 {
                break;
            }
        }
        (sum.ln() + ln_pre).exp().min(1.0)
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if (del - 1.0).abs() < 1e-16 {
                break;
            }
        }
        (1.0 - (h.ln() + ln_pre).exp()).max(0.0)
    }
}

/// `ln Γ(x)` for `x > 0` (Lanczos, g = 7, n = 9; ~1e-15 relative).
fn ln_gamma(x: f64) -> f64 {
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + 7.5;
    let s = C[0] + (1..9).map(|i| C[i] / (x + i as f64)).sum::<f64>();
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + s.ln()
}

/// The `p` quantile of the χ² distribution with `nu > 0` degrees of freedom (bisection on
/// `P(ν/2, x/2)`, bracketed by doubling; 200 steps reach the float resolution).
pub fn chi2_ppf(p: f64, nu: f64) -> f64 {
    let cdf = |x: f64| gamma_p(0.5 * nu, 0.5 * x);
    let (mut lo, mut hi) = (0.0, nu.max(1.0));
    while cdf(hi) < p && hi < 1e300 {
        lo = hi;
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if cdf(mid) < p {
            lo = mid
        } else {
            hi = mid
        }
        if hi - lo <= 1e-15 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// The confidence interval `(low, high)` of an Allan deviation `dev` with `edf` degrees of
/// freedom at confidence `ci` (0.683 for one sigma): `σ²·ν/χ²_{ν}(1 − (1−ci)/2)` to
/// `σ²·ν/χ²_{ν}((1−ci)/2)`, NIST SP 1065 eq. 45, as allantools' `confidence_interval`.
pub fn confidence_interval(dev: f64, edf: f64, ci: f64) -> Result<(f64, f64)> {
    if !(ci > 0.0 && ci < 1.0) {
        return Err(Error::Value { arg: "ci", msg: format!("expected a confidence in (0, 1), got {ci}.") });
    }
    if !(edf > 0.0 && edf.is_finite()) {
        return Err(Error::Value { arg: "edf", msg: format!("expected a positive number, got {edf}.") });
    }
    let tail = 0.5 * (1.0 - ci);
    let var = dev * dev;
    Ok(((edf * var / chi2_ppf(1.0 - tail, edf)).sqrt(), (edf * var / chi2_ppf(tail, edf)).sqrt()))
}

/// The Allan fit of one channel: the noise terms and what they rest on.
#[derive(Clone, Debug, PartialEq)]
pub struct NoiseFit {
    /// `[N, B, K]`: random walk (unit·√s), bias instability (unit), rate random walk (unit/√s).
    pub terms: [f64; 3],
    /// Their standard errors from the fit's covariance (0 for a term fixed at zero).
    pub std: [f64; 3],
    /// The degrees of freedom of each averaging time at the fitted noise mixture.
    pub edf: Vec<f64>,
}

/// [`fit_noise`] of Allan *deviations*: fitted on the deviations over a power of two near their
/// largest (the terms scale with the data), so deviations near 1e300 do not overflow when
/// squared; the terms and their standard errors come back in the data's unit.
pub fn fit_noise_adev(n: usize, m: &[usize], rate: f64, adev: &[f64]) -> Result<NoiseFit> {
    let big = adev.iter().copied().filter(|v| v.is_finite()).fold(0.0, f64::max);
    let scale = power_of_two_near(big);
    let var: Vec<f64> = adev.iter().map(|d| (d / scale) * (d / scale)).collect();
    let mut fit = fit_noise(n, m, rate, &var)?;
    fit.terms.iter_mut().chain(fit.std.iter_mut()).for_each(|x| *x *= scale);
    Ok(fit)
}

/// Reweighting passes of [`fit_noise`] (it converges in a handful).
const FIT_PASSES: usize = 20;

/// Fits `σ²(τ) = N²/τ + (2 ln 2/π)·B² + K²·τ/3` (IEEE Std 952-1997 Annex C) with non-negative
/// terms to the Allan variances `avar` of one channel (averaging factors `m` of `n` samples at
/// `rate` Hz), by iteratively reweighted least squares with weights from the model, not the
/// observations: an observed variance has variance `2σ⁴/ν`, so each point is weighted by
/// `ν/σ_model⁴`, with `ν` its equivalent degrees of freedom ([`edf`]) for the noise type that
/// dominates the model there. Weights from the observed variances (as before) favour points
/// that came out low, which biased the rate random walk low (0.78 of the truth on average).
/// Points with zero variance are left out.
pub fn fit_noise(n: usize, m: &[usize], rate: f64, avar: &[f64]) -> Result<NoiseFit> {
    if m.len() != avar.len() {
        return Err(Error::Length { args: ("taus", "avar"), got: (m.len(), avar.len()) });
    }
    check_rate("rate", rate)?;
    let top = n.saturating_sub(1) / 2;
    if let Some(&bad) = m.iter().find(|&&m| m == 0 || m > top) {
        return Err(Error::Value {
            arg: "taus",
            msg: format!("averaging factor {bad} is outside 1..={top} for {n} samples."),
        });
    }
    if let Some(i) = avar.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
        return Err(Error::Value {
            arg: "adev",
            msg: format!("expected finite non-negative values, got {} at averaging time {i}.", avar[i]),
        });
    }
    let tau: Vec<f64> = m.iter().map(|&m| m as f64 / rate).collect();
    let basis = |t: f64| [1.0 / t, FLICKER, t / 3.0];
    let ok: Vec<usize> = (0..m.len()).filter(|&i| avar[i] > 0.0).collect();
    // Each variance is scaled by its largest term before squaring, so records of any unit
    // (1e-300 or 1e300) fit the same.
    let scale = ok.iter().map(|&i| avar[i]).fold(0.0, f64::max);
    let edf_at = |x: &[f64; 3], i: usize| {
        let b = basis(tau[i]);
        let k = (0..3).max_by(|&a, &c| (x[a] * b[a]).total_cmp(&(x[c] * b[c]))).unwrap_or(0);
        edf(n, m[i], ALPHAS[k])
    };
    // First pass: the observed variances stand in for the model (the fit is then refined).
    let mut model: Vec<f64> = avar.iter().map(|v| v / scale.max(f64::MIN_POSITIVE)).collect();
    let mut nu: Vec<f64> = (0..m.len()).map(|i| edf(n, m[i], 0)).collect();
    let mut x = [0.0; 3];
    let mut cov = [0.0; 3];
    if ok.is_empty() {
        return Ok(NoiseFit { terms: [0.0; 3], std: [0.0; 3], edf: nu });
    }
    for _ in 0..FIT_PASSES {
        let rows: Vec<([f64; 3], f64)> = ok
            .iter()
            .map(|&i| {
                // Weighted rows: √(ν/2)·(basis/σ², y/σ²), relative error of σ² in its std units.
                let w = (0.5 * nu[i]).sqrt() / model[i];
                let b = basis(tau[i]);
                ([b[0] * w, b[1] * w, b[2] * w], avar[i] / scale * w)
            })
            .collect();
        let (next, diag) = nnls3(&rows);
        let done = (0..3).all(|k| (next[k] - x[k]).abs() <= 1e-10 * next[k].abs().max(1e-300));
        x = next;
        cov = diag;
        model = ok.iter().fold(model, |mut md, &i| {
            let b = basis(tau[i]);
            let v = x[0] * b[0] + x[1] * b[1] + x[2] * b[2];
            md[i] = if v > 0.0 { v } else { avar[i] / scale };
            md
        });
        nu = (0..m.len()).map(|i| edf_at(&x, i)).collect();
        if done {
            break;
        }
    }
    // Terms are square roots of the coefficients; their errors by the delta method.
    let terms = x.map(|c| (c * scale).sqrt());
    let std =
        [0, 1, 2].map(|k| if x[k] > 0.0 { 0.5 * (cov[k] * scale * scale).sqrt() / terms[k] } else { 0.0 });
    Ok(NoiseFit { terms, std, edf: nu })
}

/// Non-negative least squares in three unknowns by trying every active set (seven), and the
/// diagonal of `(AᵀA)⁻¹` over the free unknowns of the best one (their variances when the rows
/// are scaled to unit variance).
fn nnls3(rows: &[([f64; 3], f64)]) -> ([f64; 3], [f64; 3]) {
    use nalgebra::{DMatrix, DVector};
    let mut best = ([0.0; 3], [0.0; 3], rows.iter().map(|r| r.1 * r.1).sum::<f64>());
    for mask in 1u32..8 {
        let cols: Vec<usize> = (0..3).filter(|j| mask >> j & 1 == 1).collect();
        let a = DMatrix::from_fn(rows.len(), cols.len(), |r, c| rows[r].0[cols[c]]);
        let y = DVector::from_iterator(rows.len(), rows.iter().map(|r| r.1));
        let ata = a.transpose() * &a;
        let Some(ch) = ata.clone().cholesky() else { continue };
        let sol = ch.solve(&(a.transpose() * &y));
        if sol.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
            continue;
        }
        let mut full = [0.0; 3];
        cols.iter().zip(sol.iter()).for_each(|(&c, &v)| full[c] = v);
        let res: f64 = rows
            .iter()
            .map(|r| {
                let e = r.0[0] * full[0] + r.0[1] * full[1] + r.0[2] * full[2] - r.1;
                e * e
            })
            .sum();
        if res < best.2 {
            let inv = ch.inverse();
            let mut diag = [0.0; 3];
            cols.iter().enumerate().for_each(|(k, &c)| diag[c] = inv[(k, k)]);
            best = (full, diag, res);
        }
    }
    (best.0, best.1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulate::rng::Rng;

    #[test]
    fn data_near_the_largest_double_gives_a_finite_deviation_or_a_named_error() {
        let n = 400;
        let mut x: Vec<f64> = (0..n).map(|k| ((k * 7919) % 101) as f64 / 101.0 - 0.5).collect();
        let m = [1, 2, 4, 8];
        let (small, _) = overlapping_adev(&x, 1, 100.0, &m).unwrap();
        x[17] = f64::MAX;
        let (one, _) = overlapping_adev(&x, 1, 100.0, &m).unwrap();
        assert!(one.iter().all(|v| v.is_finite()) && one[0] > small[0]);
        let same = vec![f64::MAX; n];
        assert_eq!(overlapping_adev(&same, 1, 100.0, &m).unwrap().0, vec![0.0; 4]);
        let swings: Vec<f64> = (0..n).map(|k| if k % 2 == 0 { f64::MAX } else { -f64::MAX }).collect();
        let e = overlapping_adev(&swings, 1, 100.0, &m).unwrap_err();
        assert!(e.to_string().contains("`data`"), "{e}");
    }

    #[test]
    fn white_noise_follows_sigma_over_root_m() {
        let mut r = Rng::stream(3, 0);
        let y: Vec<f64> = (0..200_000).map(|_| r.normal()).collect();
        let m = allan_m(y.len(), 5).unwrap();
        let (dev, _) = overlapping_adev(&y, 1, 1.0, &m).unwrap();
        for (mi, d) in m.iter().zip(&dev) {
            if *mi <= 100 {
                // σ(τ) = σ/√m; at m ≤ 100 the estimate has > 1000 degrees of freedom (< 3 %).
                assert!((d * (*mi as f64).sqrt() - 1.0).abs() < 0.1, "m = {mi}: {d}");
            }
        }
    }

    #[test]
    fn chi2_quantiles_match_tables() {
        // scipy.stats.chi2.ppf
        for (p, nu, want) in [
            (0.5, 1.0, 0.454_936_423_119_572_7),
            (0.975, 10.0, 20.483_177_350_807_39),
            (0.025, 3.5, 0.338_873_384_302_770_8),
        ] {
            let got = chi2_ppf(p, nu);
            assert!((got - want).abs() < 1e-9 * want.max(1.0), "{p} {nu}: {got}");
        }
    }

    #[test]
    fn bad_input_is_reported() {
        assert!(overlapping_adev(&[1.0, f64::NAN, 2.0], 1, 1.0, &[1]).is_err());
        assert!(overlapping_adev(&[1.0, 2.0, 3.0], 1, 1.0, &[2]).is_err());
    }
}
