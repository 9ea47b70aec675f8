//! The gyroscope-versus-accelerometer timing offset of one recording, estimated from its own
//! zero-velocity updates.
//!
//! A gyroscope that lags the accelerometer by `d` samples makes the strapdown attitude lag, and
//! the error `(R(t − d) − R(t)) f ≈ −d R (ω × f)` rotates the swing's large accelerations into
//! the wrong axes: a velocity error at the end of every swing that the next stance's
//! zero-velocity update sees (its innovation). The estimate is the least-squares (maximum
//! likelihood under white innovations) fit of those swing-end velocities over the delay jointly
//! with constant accelerometer and gyroscope biases (3 + 3 nuisance parameters, so that a bias
//! does not pass for a delay): Gauss–Newton on the forward filter ([`super::eskf`]) run over the
//! same stance mask, its Jacobian by finite differences (one run per parameter). A zero-velocity
//! aided timing calibration in the spirit of the delay states of Li & Mourikis, "Online temporal
//! calibration for camera–IMU systems", IJRR 33(7), 2014, done offline over the whole recording.
//!
//! Offsets are in samples of the nominal period; the correction resamples the gyroscope at
//! `k + s` by linear interpolation ([`shift_rows`]), held at the ends.

use super::eskf::{self, EskfSettings, Inputs};
use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector, Quaternion, Vector3};

/// Largest offset the estimate may return, samples (beyond it the linearisation has no meaning:
/// a sensor whose axes are this far apart needs its timestamps fixed, not an estimate).
pub const MAX_OFFSET: f64 = 8.0;

/// The rows of `x` at fractional sample `k + s` (linear interpolation, held at the ends).
pub fn shift_rows(x: &[Vector3<f64>], s: f64) -> Vec<Vector3<f64>> {
    let n = x.len();
    if s == 0.0 || n < 2 {
        return x.to_vec();
    }
    let last = (n - 1) as f64;
    (0..n)
        .map(|k| {
            let u = (k as f64 + s).clamp(0.0, last);
            let i = (u.floor() as usize).min(n - 2);
            let w = u - i as f64;
            x[i] * (1.0 - w) + x[i + 1] * w
        })
        .collect()
}

/// The estimate of [`estimate`]: the offset `s` (samples: the gyroscope is read at `k + s`),
/// the number of swings it used, and the RMS swing-end velocity before and after, m/s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Offset {
    /// Gyroscope-versus-accelerometer offset, samples (positive: the gyroscope lags).
    pub samples: f64,
    /// Swings whose end velocity entered the fit.
    pub swings: usize,
    /// RMS swing-end velocity with no offset and with the estimate, m/s.
    pub rms: (f64, f64),
    /// Standard deviation of the offset, samples: from the fit's normal matrix, scaled by the
    /// residual's size when it exceeds the assumed one (large when strides are all alike and a
    /// bias explains the swing-end velocities as well; `None` when not estimated).
    pub sd: Option<f64>,
}

/// Estimates the gyroscope-versus-accelerometer offset of one recording: `inp` as the forward
/// filter takes it (its stance mask is kept for every run), `q0` its initial attitude. Needs at
/// least 8 swings (a stance after motion); fewer gives 0 with `swings` telling why.
pub fn estimate(inp: &Inputs<'_>, q0: Quaternion<f64>, s: &EskfSettings) -> Result<Offset> {
    // The last sample of each swing: moving, and the next sample is a stance.
    let ends: Vec<usize> =
        (0..inp.zupt.len().saturating_sub(1)).filter(|&k| !inp.zupt[k] && inp.zupt[k + 1]).collect();
    if ends.len() < 8 {
        return Ok(Offset { samples: 0.0, swings: ends.len(), rms: (0.0, 0.0), sd: None });
    }
    // Parameters: offset (samples), accelerometer bias (m/s²), gyroscope bias (rad/s). The
    // finite-difference steps are a size each reaches on a MEMS foot sensor; the prior standard
    // deviations keep the nuisance parameters where zero-velocity updates barely observe them
    // (a horizontal accelerometer bias is nearly a tilt) from taking the fit anywhere (MAP).
    const STEPS: [f64; 7] = [1.0, 0.05, 0.05, 0.05, 0.005, 0.005, 0.005];
    const PRIOR: [f64; 7] = [10.0, 0.2, 0.2, 0.2, 0.005, 0.005, 0.005];
    // Standard deviation of a swing-end velocity, m/s (only the ratio to `PRIOR` matters).
    const SV: f64 = 0.02;
    let resid = |th: &[f64; 7]| -> Result<DVector<f64>> {
        let bg = Vector3::new(th[4], th[5], th[6]);
        let ba = Vector3::new(th[1], th[2], th[3]);
        let g: Vec<Vector3<f64>> = shift_rows(inp.gyr, th[0]).into_iter().map(|w| w + bg).collect();
        let a: Vec<Vector3<f64>> = inp.acc.iter().map(|f| f + ba).collect();
        let run = Inputs { gyr: &g, acc: &a, ..*inp };
        let out = eskf::run(&run, q0, s, false)?;
        Ok(DVector::from_iterator(ends.len() * 3, ends.iter().flat_map(|&k| out.states[k].v.iter().copied())))
    };
    let rms = |r: &DVector<f64>| (r.norm_squared() / ends.len() as f64).sqrt();
    let mut th = [0.0; 7];
    let mut r = resid(&th)?;
    let rms0 = rms(&r);
    let m = r.len();
    // Gauss–Newton steps on [r / SV; θ / PRIOR]: the swing velocities are nearly linear in
    // these parameters, two steps converge on simulated walks.
    let mut sd = None;
    for _ in 0..2 {
        let mut a = DMatrix::zeros(m + 7, 7);
        let mut b = DVector::zeros(m + 7);
        for i in 0..7 {
            let mut t = th;
            t[i] += STEPS[i];
            a.view_mut((0, i), (m, 1)).copy_from(&((resid(&t)? - &r) / (STEPS[i] * SV)));
            a[(m + i, i)] = 1.0 / PRIOR[i];
            b[m + i] = -th[i] / PRIOR[i];
        }
        b.rows_mut(0, m).copy_from(&(-&r / SV));
        let chi2 = b.norm_squared() / (m.saturating_sub(7).max(1)) as f64;
        sd = (a.transpose() * &a)
            .try_inverse()
            .map(|c| (c[(0, 0)] * chi2.max(1.0)).sqrt())
            .filter(|v| v.is_finite());
        let step = a
            .svd(true, true)
            .solve(&b, 1e-12)
            .map_err(|e| Error::Value { arg: "time_offset", msg: e.into() })?;
        for i in 0..7 {
            th[i] += step[i];
        }
        th[0] = th[0].clamp(-MAX_OFFSET, MAX_OFFSET);
        r = resid(&th)?;
    }
    if !th[0].is_finite() {
        return Ok(Offset { samples: 0.0, swings: ends.len(), rms: (rms0, rms0), sd: None });
    }
    Ok(Offset { samples: th[0], swings: ends.len(), rms: (rms0, rms(&r)), sd })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shift_rows_interpolates_and_holds_the_ends() {
        let x: Vec<Vector3<f64>> = (0..5).map(|k| Vector3::repeat(k as f64)).collect();
        let y = shift_rows(&x, 1.5);
        assert_eq!(y[0].x, 1.5);
        assert_eq!(y[2].x, 3.5);
        assert_eq!(y[4].x, 4.0);
        let z = shift_rows(&x, -0.25);
        assert_eq!(z[0].x, 0.0);
        assert_eq!(z[1].x, 0.75);
        assert_eq!(shift_rows(&x, 0.0), x);
    }

    /// The estimate (within 0.3 samples: the gyroscope bias trades against the offset under its
    /// prior) on a simulated walk (ideal signals plus constant biases) whose gyroscope
    /// was delayed by `d` samples, with the walk's true stance mask.
    fn estimate_walk(d: f64) -> Offset {
        use crate::rotation::quaternion::quat;
        use crate::simulate::{
            Frame, MagneticField, ideal,
            walking::{WalkSettings, walking},
        };
        let w = walking(&WalkSettings { strides: 16, turn: 0.1, ..Default::default() }).unwrap();
        let sig = ideal(&w.motion, Frame::Enu, 9.81, &MagneticField::default()).unwrap();
        let bg = Vector3::new(0.004, -0.003, 0.002);
        let ba = Vector3::new(0.03, -0.02, 0.04);
        let g: Vec<Vector3<f64>> = sig.gyr.iter().map(|r| Vector3::from(*r)).collect();
        let gyr: Vec<Vector3<f64>> = shift_rows(&g, -d).into_iter().map(|v| v + bg).collect();
        let acc: Vec<Vector3<f64>> = sig.acc.iter().map(|r| Vector3::from(*r) + ba).collect();
        let t: Vec<f64> = (0..acc.len()).map(|k| k as f64 / 200.0).collect();
        let lapsed = vec![false; acc.len()];
        let inp = Inputs { gyr: &gyr, acc: &acc, mag: None, t: &t, zupt: &w.stance, unaided: &lapsed };
        estimate(&inp, quat(&w.motion.quat[0]), &EskfSettings::default()).unwrap()
    }

    #[test]
    fn a_delay_injected_in_a_simulated_walk_is_recovered() {
        for d in [0.0, 1.5, -1.5, 3.0] {
            let o = estimate_walk(d);
            assert!((o.samples - d).abs() < 0.3, "injected {d}, estimated {o:?}");
            assert!(o.swings == 16 && o.rms.1 < o.rms.0 || d == 0.0, "{o:?}");
        }
    }

    #[test]
    fn the_tracker_takes_no_offset_and_a_bad_one_is_refused() {
        use crate::position::{TimeOffset, TrackSettings, Tracker};
        let s = TrackSettings { time_offset: Some(TimeOffset::Auto), ..Default::default() };
        assert!(Tracker::new(&s, Some(200.0), None).is_err());
        let s = TrackSettings { time_offset: Some(TimeOffset::Seconds(f64::NAN)), ..Default::default() };
        assert!(crate::position::track::check_settings(&s).is_err());
        assert!(TimeOffset::parse("AUTO").is_ok() && TimeOffset::parse("soon").is_err());
    }
}
