//! An orientation series resampled at new times by piecewise spherical linear interpolation
//! between its keys (Shoemake, "Animating rotation with quaternion curves", SIGGRAPH 1985),
//! as scipy's `Slerp`: between keys `qᵢ` at `tᵢ` and `qᵢ₊₁`, `q(t) = qᵢ ⊗ exp(u·log(qᵢ* ⊗ qᵢ₊₁))`
//! with `u = (t − tᵢ)/(tᵢ₊₁ − tᵢ)`, along the shorter arc. Used to put an IMU's orientations
//! and a reference system's on common times.

use super::quaternion::{Quat, exp_rotvec, log_rotvec, quat, row, unit};
use crate::error::{Error, Result};

/// The orientations `q` (one per strictly increasing time in `times`, s) at `new_times` (s, each
/// within `[times[0], times[last]]`; any order). A NaN key makes the intervals next to it NaN;
/// a NaN new time gives a NaN row. Times outside the keys' span are an error (no extrapolation).
///
/// ```
/// use imuflow::rotation::resample::resample;
/// let h = std::f64::consts::FRAC_1_SQRT_2;
/// let q = [[1.0, 0.0, 0.0, 0.0], [h, 0.0, 0.0, h]]; // 0° and 90° about z
/// let out = resample(&[0.0, 1.0], &q, &[0.5]).unwrap();
/// assert!((out[0][3] - (std::f64::consts::PI / 8.0).sin()).abs() < 1e-15);
/// ```
pub fn resample(times: &[f64], q: &[Quat], new_times: &[f64]) -> Result<Vec<Quat>> {
    let n = times.len();
    if q.len() != n {
        return Err(Error::Length { args: ("times", "q"), got: (n, q.len()) });
    }
    if n < 2 {
        return Err(Error::Value { arg: "times", msg: format!("expected at least 2 keys, got {n}.") });
    }
    if let Some(row) = times.iter().position(|t| !t.is_finite()) {
        return Err(Error::Value {
            arg: "times",
            msg: format!("expected finite seconds, got {} in row {row}.", times[row]),
        });
    }
    if let Some(row) = (1..n).find(|&i| times[i] <= times[i - 1]) {
        return Err(Error::Timestamps { arg: "times", row });
    }
    if let Some(row) = q.iter().position(|r| r.iter().any(|x| x.is_infinite())) {
        return Err(Error::NonFinite { arg: "q", row });
    }
    let keys: Vec<Quat> = q.iter().map(|r| row(&unit(&quat(r)))).collect();
    if let Some(row) = (0..n).find(|&i| !q[i].iter().any(|x| x.is_nan()) && keys[i][0].is_nan()) {
        return Err(Error::ZeroNorm { arg: "q", row });
    }
    let (t0, t1) = (times[0], times[n - 1]);
    if let Some(row) = new_times.iter().position(|t| t.is_infinite() || *t < t0 || *t > t1) {
        return Err(Error::Value {
            arg: "new_times",
            msg: format!(
                "expected times within the keys' span [{t0}, {t1}] s, got {} in row {row}.",
                new_times[row]
            ),
        });
    }
    // Rotation vectors of each interval, once.
    let delta: Vec<_> =
        (0..n - 1).map(|i| log_rotvec(&(quat(&keys[i]).conjugate() * quat(&keys[i + 1])))).collect();
    Ok(new_times
        .iter()
        .map(|&t| {
            if t.is_nan() {
                return [f64::NAN; 4];
            }
            // The interval [t_i, t_{i+1}] holding t (the last key's time falls in the last one).
            let i = times.partition_point(|&x| x <= t).clamp(1, n - 1) - 1;
            let u = (t - times[i]) / (times[i + 1] - times[i]);
            row(&(quat(&keys[i]) * exp_rotvec(&(delta[i] * u))))
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_reproduced_and_bad_times_refused() {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let q = [[1.0, 0.0, 0.0, 0.0], [h, h, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]];
        let t = [0.0, 1.0, 3.0];
        let out = resample(&t, &q, &[0.0, 1.0, 3.0, 2.0]).unwrap();
        for k in 0..3 {
            let d: f64 = (0..4).map(|j| out[k][j] * q[k][j]).sum();
            assert!((d.abs() - 1.0).abs() < 1e-15);
        }
        // Halfway between 90° and 180° about x.
        let a = 2.0 * out[3][1].atan2(out[3][0]);
        assert!((a - 0.75 * std::f64::consts::PI).abs() < 1e-14, "{a}");
        assert!(resample(&t, &q, &[3.5]).is_err());
        assert!(matches!(resample(&[0.0, 0.0, 1.0], &q, &[0.5]), Err(Error::Timestamps { row: 1, .. })));
    }
}
