//! The stride period of a foot recording, for the adaptive detector's widened stride window
//! ([`super::zupt::Detector::stride_periods`]).

use crate::rotation::quaternion::Vec3;

/// The stride period of a foot recording, s: the lag of the first strong peak of the
/// autocorrelation of `|ω|` (means over 0.05 s bins, NaN rows left out, the mean removed)
/// between 0.4 and 5 s — the shortest lag whose local maximum reaches 0.8 of the highest, so
/// that a multiple of the period is not taken for it. Lags need two periods of data; `None`
/// without a positive peak. O(n) (at most 100 lags of n/b bins).
pub fn stride_period(gyr: &[Vec3], dt: f64) -> Option<f64> {
    if !(dt > 0.0 && dt.is_finite()) {
        return None;
    }
    let b = ((0.05 / dt).round() as usize).max(1);
    let mut x: Vec<f64> = gyr
        .chunks_exact(b)
        .map(|c| {
            let (mut s, mut k) = (0.0, 0usize);
            for w in c {
                let m = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
                if !m.is_nan() {
                    s += m;
                    k += 1;
                }
            }
            if k > 0 { s / k as f64 } else { f64::NAN }
        })
        .collect();
    let nb = x.len();
    let (sum, cnt) = x.iter().filter(|v| !v.is_nan()).fold((0.0, 0usize), |(s, c), v| (s + v, c + 1));
    if cnt == 0 {
        return None;
    }
    let mean = sum / cnt as f64;
    for v in &mut x {
        *v = if v.is_nan() { 0.0 } else { *v - mean };
    }
    let bs = b as f64 * dt;
    let lo = ((0.4 / bs).round() as usize).max(1);
    let hi = ((5.0 / bs).round() as usize).min(nb / 2);
    if hi < lo {
        return None;
    }
    let ac: Vec<f64> = (0..=hi + 1)
        .map(|k| x[..nb - k].iter().zip(&x[k..]).map(|(a, b)| a * b).sum::<f64>() / (nb - k) as f64)
        .collect();
    let peak = |k: usize| ac[k] > 0.0 && ac[k] >= ac[k - 1] && ac[k] >= ac[k + 1];
    let top = (lo..=hi).filter(|&k| peak(k)).map(|k| ac[k]).fold(f64::NEG_INFINITY, f64::max);
    (lo..=hi).find(|&k| peak(k) && ac[k] >= 0.8 * top).map(|k| k as f64 * bs)
}
