//! Task metrics of upper-limb movements.
//!
//! * [`sparc`]: spectral arc length, S. Balasubramanian, A. Melendez-Calderon, A. Roby-Brami,
//!   E. Burdet, "On the analysis of movement smoothness", J. NeuroEng. Rehabil. 12:112, 2015
//!   (the adaptive-cutoff SPARC of their reference code: zero padding to `2^(⌈log₂N⌉+4)`,
//!   magnitude normalised at 0 Hz, cut-off at the last frequency below 10 Hz whose magnitude is
//!   at least 0.05, arc length on frequencies normalised by that cut-off). A minimum-jerk
//!   profile scores −1.4 to −1.6 (depending on the padded resolution); less smooth movements
//!   more negative.
//! * [`ldlj`]: log dimensionless jerk, N. Hogan, D. Sternad, "Sensitivity of smoothness
//!   measures to movement duration, amplitude, and arrests", J. Mot. Behav. 41(6), 2009:
//!   `LDLJ = −ln(T³/v_peak² ∫ ‖d²v/dt²‖² dt)`, with second differences as in Balasubramanian's
//!   code. More negative is less smooth.
//! * [`repetitions`]: segmentation of a signal (a joint angle, the hand's distance) into
//!   repetitions by hysteresis: a peak counts once the signal has risen `prominence` above the
//!   preceding minimum and fallen `prominence` below the peak; each repetition runs from the
//!   minimum before its peak to the minimum after it.
//! * [`path_length`] and [`movement_bounds`] (onset and end at a fraction of peak speed).

use crate::error::{Error, Result, check_magnitude, check_rate};
use crate::rotation::quaternion::Vec3;
use std::f64::consts::PI;

fn finite_series(arg: &'static str, x: &[f64]) -> Result<()> {
    if let Some(row) = x.iter().position(|v| !v.is_finite()) {
        return Err(Error::NonFinite { arg, row });
    }
    Ok(())
}

/// Spectral arc length (dimensionless, ≤ 0) of a speed profile `speed` (≥ 0, m/s or any unit,
/// no missing samples) sampled at `rate` Hz; `max_frequency` Hz (10 in the paper) and
/// `threshold` (0.05) set the adaptive cut-off.
///
/// ```
/// use imuflow::kinematics::metrics::sparc;
/// let n = 200;
/// let v: Vec<f64> = (0..n).map(|k| { let t = k as f64 / (n - 1) as f64; 30.0 * t * t * (1.0 - t).powi(2) }).collect();
/// let s = sparc(&v, 100.0, 10.0, 0.05).unwrap();
/// assert!((s + 1.4).abs() < 0.1, "{s}"); // minimum jerk
/// ```
pub fn sparc(speed: &[f64], rate: f64, max_frequency: f64, threshold: f64) -> Result<f64> {
    let rate = check_rate("rate", rate)?;
    if speed.iter().any(|v| v.is_nan()) {
        return Err(Error::Value {
            arg: "speed",
            msg: "expected no missing samples (NaN) within a movement; cut the movement at the gap.".into(),
        });
    }
    finite_series("speed", speed)?;
    if let Some(k) = speed.iter().position(|v| *v < 0.0) {
        return Err(Error::Value {
            arg: "speed",
            msg: format!("expected a speed profile (≥ 0), got {} at row {k}.", speed[k]),
        });
    }
    if !(max_frequency.is_finite() && max_frequency > 0.0) {
        return Err(Error::Value {
            arg: "max_frequency",
            msg: format!("expected a positive number of Hz, got {max_frequency}."),
        });
    }
    if !(threshold.is_finite() && threshold > 0.0 && threshold < 1.0) {
        return Err(Error::Value {
            arg: "threshold",
            msg: format!("expected a fraction in (0, 1), got {threshold}."),
        });
    }
    let n = speed.len();
    if n < 2 {
        return Err(Error::Value { arg: "speed", msg: format!("expected at least 2 samples, got {n}.") });
    }
    let nfft = 1usize << ((n as f64).log2().ceil() as u32 + 4);
    let df = rate / nfft as f64;
    let bins = ((max_frequency / df).floor() as usize + 1).min(nfft / 2 + 1);
    // The magnitudes are normalised at 0 Hz: scaling by the peak first changes nothing but keeps
    // the sums and squares finite for any finite speed.
    let peak = speed.iter().fold(0.0_f64, |m, v| m.max(*v));
    if peak <= 0.0 {
        return Err(Error::Value { arg: "speed", msg: "expected a movement (all speeds are zero).".into() });
    }
    let speed: Vec<f64> = speed.iter().map(|v| v / peak).collect();
    let m0: f64 = speed.iter().sum();
    // The DFT at the few bins below max_frequency, each by a rotation recurrence.
    let mag: Vec<f64> = (0..bins)
        .map(|b| {
            let w = 2.0 * PI * b as f64 / nfft as f64;
            let (s1, c1) = w.sin_cos();
            let (mut c, mut s) = (1.0, 0.0);
            let (mut re, mut im) = (0.0, 0.0);
            for (k, v) in speed.iter().enumerate() {
                if k % 256 == 0 {
                    (s, c) = (w * k as f64).sin_cos();
                }
                re += v * c;
                im -= v * s;
                (c, s) = (c * c1 - s * s1, s * c1 + c * s1);
            }
            (re * re + im * im).sqrt() / m0
        })
        .collect();
    let first = mag.iter().position(|m| *m >= threshold).unwrap_or(0);
    let last = mag.iter().rposition(|m| *m >= threshold).unwrap_or(0);
    if last <= first {
        return Ok(0.0);
    }
    let span = (last - first) as f64 * df;
    Ok(-(first..last).map(|i| ((df / span).powi(2) + (mag[i + 1] - mag[i]).powi(2)).sqrt()).sum::<f64>())
}

/// Log dimensionless jerk of a velocity profile `velocity` (rows, any unit, no missing samples;
/// a speed fits as `[v, 0, 0]`) sampled at `rate` Hz.
///
/// ```
/// use imuflow::kinematics::metrics::ldlj;
/// let n = 101;
/// let v: Vec<[f64; 3]> = (0..n).map(|k| { let t = k as f64 / (n - 1) as f64; [30.0 * t * t * (1.0 - t).powi(2), 0.0, 0.0] }).collect();
/// let l = ldlj(&v, 100.0).unwrap();
/// assert!(l < -5.0 && l > -7.0, "{l}"); // minimum jerk: −ln(360·(T+δt)³/T³) ≈ −5.9
/// ```
pub fn ldlj(velocity: &[Vec3], rate: f64) -> Result<f64> {
    check_rate("rate", rate)?;
    if velocity.iter().flatten().any(|v| v.is_nan()) {
        return Err(Error::Value {
            arg: "velocity",
            msg: "expected no missing samples (NaN) within a movement; cut the movement at the gap.".into(),
        });
    }
    finite_series("velocity", velocity.as_flattened()).map_err(|e| match e {
        Error::NonFinite { row, .. } => Error::NonFinite { arg: "velocity", row: row / 3 },
        o => o,
    })?;
    let n = velocity.len();
    if n < 3 {
        return Err(Error::Value { arg: "velocity", msg: format!("expected at least 3 samples, got {n}.") });
    }
    // (nδt)³/v_peak² Σ‖Δ²v/δt²‖² δt = n³ Σ‖Δ²u‖² with u = v/v_peak: the rate cancels, and
    // scaling by the largest component first keeps every square finite for any finite input.
    let scale = velocity.as_flattened().iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    if scale == 0.0 {
        return Err(Error::Value {
            arg: "velocity",
            msg: "expected a movement (all velocities are zero).".into(),
        });
    }
    let u: Vec<Vec3> = velocity.iter().map(|v| v.map(|x| x / scale)).collect();
    let peak = u.iter().map(|v| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()).fold(0.0, f64::max);
    let mut sum = 0.0;
    for k in 0..n - 2 {
        for j in 0..3 {
            let a = u[k + 2][j] - 2.0 * u[k + 1][j] + u[k][j];
            sum += a * a;
        }
    }
    if sum == 0.0 {
        // No jerk at all: the log of zero.
        return Err(Error::Value {
            arg: "velocity",
            msg: "expected a movement whose velocity changes (it is constant: no jerk to measure).".into(),
        });
    }
    let dj = (n as f64).powi(3) / (peak * peak) * sum;
    Ok(-dj.ln())
}

/// Positions a distance is taken of: no infinite value, no magnitude beyond [`check_magnitude`]'s.
fn check_positions(arg: &'static str, pos: &[Vec3]) -> Result<()> {
    if let Some(k) = pos.iter().position(|p| p.iter().any(|x| x.is_infinite())) {
        return Err(Error::NonFinite { arg, row: k });
    }
    check_magnitude(arg, pos)
}

/// The largest distance (m) of `pos` from `reference` (NaN rows ignored); NaN when no row is
/// defined.
pub fn reach_extent(pos: &[Vec3], reference: &Vec3) -> Result<f64> {
    check_positions("pos", pos)?;
    check_positions("reference", std::slice::from_ref(reference))?;
    if reference.iter().any(|x| x.is_nan()) {
        return Err(Error::NonFinite { arg: "reference", row: 0 });
    }
    let d = pos.iter().map(|p| {
        ((p[0] - reference[0]).powi(2) + (p[1] - reference[1]).powi(2) + (p[2] - reference[2]).powi(2)).sqrt()
    });
    Ok(d.filter(|d| !d.is_nan()).fold(f64::NAN, f64::max))
}

/// The length (m) of a path of positions (NaN rows break the path: the gaps are not bridged).
pub fn path_length(pos: &[Vec3]) -> Result<f64> {
    check_positions("pos", pos)?;
    Ok(pos
        .windows(2)
        .map(|w| {
            ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2) + (w[1][2] - w[0][2]).powi(2)).sqrt()
        })
        .filter(|d| d.is_finite())
        .sum())
}

/// The first and last sample (inclusive) at which `speed` reaches `fraction` of its peak
/// (NaN rows ignored); `None` when there is no finite sample.
pub fn movement_bounds(speed: &[f64], fraction: f64) -> Result<Option<(usize, usize)>> {
    if !(fraction.is_finite() && (0.0..1.0).contains(&fraction)) {
        return Err(Error::Value {
            arg: "fraction",
            msg: format!("expected a fraction in [0, 1), got {fraction}."),
        });
    }
    if let Some(k) = speed.iter().position(|v| v.is_infinite()) {
        return Err(Error::NonFinite { arg: "speed", row: k });
    }
    let peak = speed.iter().copied().filter(|v| v.is_finite()).fold(f64::NAN, f64::max);
    if peak.is_nan() {
        return Ok(None);
    }
    let th = fraction * peak;
    let first = speed.iter().position(|v| *v >= th);
    let last = speed.iter().rposition(|v| *v >= th);
    Ok(first.zip(last))
}

/// One repetition: sample indices of its start (minimum), peak and end (minimum).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Repetition {
    /// The minimum before the peak.
    pub start: usize,
    /// The peak.
    pub peak: usize,
    /// The minimum after the peak.
    pub end: usize,
}

/// Repetitions of `x` (any unit; NaN rows skipped) by hysteresis with `prominence` (same unit,
/// > 0), see the module docs.
///
/// ```
/// use imuflow::kinematics::metrics::repetitions;
/// let x: Vec<f64> = (0..1000).map(|k| (k as f64 * 0.02).sin()).collect(); // ~3 cycles
/// let r = repetitions(&x, 0.5).unwrap();
/// assert_eq!(r.len(), 3);
/// assert!(r.iter().all(|r| r.start < r.peak && r.peak < r.end));
/// ```
pub fn repetitions(x: &[f64], prominence: f64) -> Result<Vec<Repetition>> {
    if !(prominence.is_finite() && prominence > 0.0) {
        return Err(Error::Value {
            arg: "prominence",
            msg: format!("expected a positive number, got {prominence}."),
        });
    }
    if let Some(k) = x.iter().position(|v| v.is_infinite()) {
        return Err(Error::NonFinite { arg: "x", row: k });
    }
    // Alternating extrema: minima and maxima that differ by at least `prominence`.
    let mut ext: Vec<(usize, bool)> = vec![]; // (index, is_max)
    let mut lo: Option<usize> = None;
    let mut hi: Option<usize> = None;
    let mut rising: Option<bool> = None;
    for (k, &v) in x.iter().enumerate() {
        if v.is_nan() {
            continue;
        }
        let (l, h) = (*lo.get_or_insert(k), *hi.get_or_insert(k));
        if v < x[l] {
            lo = Some(k);
        }
        if v > x[h] {
            hi = Some(k);
        }
        match rising {
            None | Some(false) if v - x[lo.unwrap_or(k)] >= prominence => {
                let l = lo.unwrap_or(k);
                ext.push((l, false));
                rising = Some(true);
                hi = Some(k);
            }
            Some(true) if x[hi.unwrap_or(k)] - v >= prominence => {
                let h = hi.unwrap_or(k);
                ext.push((h, true));
                rising = Some(false);
                lo = Some(k);
            }
            _ => {}
        }
    }
    if rising == Some(false) {
        // The last minimum after the last confirmed peak.
        if let Some(l) = lo {
            ext.push((l, false));
        }
    }
    let mut out = vec![];
    for w in ext.windows(3) {
        if let [(s, false), (p, true), (e, false)] = w {
            out.push(Repetition { start: *s, peak: *p, end: *e });
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repetitions_ignore_small_wiggles_and_nan() {
        let mut x: Vec<f64> =
            (0..2000).map(|k| (k as f64 * 0.01).sin() + 0.05 * (k as f64 * 0.7).sin()).collect();
        x[500] = f64::NAN;
        let r = repetitions(&x, 1.0).unwrap();
        assert_eq!(r.len(), 3);
        assert!(repetitions(&x, 0.0).is_err());
    }

    #[test]
    fn smoothness_orders_movements() {
        let n = 300;
        let smooth: Vec<f64> = (0..n).map(|k| (PI * k as f64 / (n - 1) as f64).sin().powi(2)).collect();
        let jerky: Vec<f64> =
            smooth.iter().enumerate().map(|(k, v)| v * (1.0 + 0.3 * (0.4 * k as f64).sin()).abs()).collect();
        assert!(sparc(&smooth, 100.0, 10.0, 0.05).unwrap() > sparc(&jerky, 100.0, 10.0, 0.05).unwrap());
        let vs: Vec<Vec3> = smooth.iter().map(|v| [*v, 0.0, 0.0]).collect();
        let vj: Vec<Vec3> = jerky.iter().map(|v| [*v, 0.0, 0.0]).collect();
        assert!(ldlj(&vs, 100.0).unwrap() > ldlj(&vj, 100.0).unwrap());
        assert!(sparc(&[1.0, -1.0], 100.0, 10.0, 0.05).is_err());
        // A constant velocity (of any size) has no jerk: refused, not +inf.
        let e = ldlj(&[[f64::MAX, 1.0, -1.0]; 30], 100.0).unwrap_err();
        assert!(e.to_string().contains("constant"), "{e}");
    }

    #[test]
    fn reach_extent_ignores_missing_rows_and_refuses_bad_values() {
        let pos = [[0.3, 0.0, 0.4], [f64::NAN, 0.0, 0.0], [0.0, 0.1, 0.0]];
        assert_eq!(reach_extent(&pos, &[0.0; 3]).unwrap(), 0.5);
        assert!(
            (reach_extent(&pos, &[0.0, 0.1, 0.0]).unwrap() - (0.09f64 + 0.01 + 0.16).sqrt()).abs() < 1e-15
        );
        assert!(reach_extent(&[[f64::NAN; 3]], &[0.0; 3]).unwrap().is_nan());
        assert!(reach_extent(&[], &[0.0; 3]).unwrap().is_nan());
        // 1e99 apart in each axis: finite, where squaring 1e200 would overflow.
        assert!(reach_extent(&[[1e99, -1e99, 1e99]], &[0.0; 3]).unwrap().is_finite());
        assert!(matches!(
            reach_extent(&[[1e101, 0.0, 0.0]], &[0.0; 3]),
            Err(Error::Value { arg: "pos", .. })
        ));
        assert!(matches!(
            reach_extent(&pos, &[f64::INFINITY, 0.0, 0.0]),
            Err(Error::NonFinite { arg: "reference", .. })
        ));
        assert!(matches!(
            reach_extent(&pos, &[f64::NAN, 0.0, 0.0]),
            Err(Error::NonFinite { arg: "reference", .. })
        ));
    }
}
