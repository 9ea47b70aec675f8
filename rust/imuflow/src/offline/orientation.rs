//! The offline (non-causal) orientation of a whole recording, once its gyroscope bias is known
//! (from its rest phases or [`super::drift`]) and its magnetic disturbances are flagged (by a
//! causal filter run in both directions of time).
//!
//! 1. Strapdown integration of the bias-corrected gyroscope into an almost-inertial frame I.
//! 2. Tilt: the specific force in I, smoothed with zero phase ([`super::smooth`]), is gravity's
//!    direction; the smallest rotation turning it to vertical corrects the drift of I's tilt.
//! 3. Heading: the field's horizontal direction in that frame, smoothed the same way (as a unit
//!    vector, so there is no unwrapping and no 2π slip where the field is disturbed), gives the
//!    disagreement angle δ; flagged readings weigh little, and iteratively reweighted least
//!    squares with Cauchy weights `1/(1 + (r/σ)²)` on each reading's residual angle `r` drops
//!    the disturbances the flags missed. The output is `Rz(δ) ⊗ q6`.
//!
//! As the complementary filter (seed eq. 15) splits the spectrum between the gyroscope and the
//! references, this splits it with a two-sided kernel: no lag, and no transient at the ends.

use crate::error::{Error, Result};
// A few units in the last place, twice as fast as the library's: 5 calls per sample here.
use super::smooth::Smoother;
use crate::fastmath::atan2;
use crate::filters::Dt;
use crate::filters::strapdown;
use crate::orientation::tilt_quat;
use crate::rotation::quaternion::{Quat, Vec3, direction, quat, rotate_vec, row, unit};
use nalgebra::{Quaternion, Vector3};
use std::f64::consts::{PI, TAU};

/// The smoothing settings (as `OfflineSettings` in the Python package).
#[derive(Clone, Copy, Debug)]
pub struct Smoothing {
    /// Time constant of the tilt's kernel, s.
    pub tau_acc: f64,
    /// Time constant of the heading's kernel, s.
    pub tau_mag: f64,
    /// Applications of the two-sided exponential kernel (1 to 3).
    pub order: usize,
    /// 0: weighted mean; 1: local lines.
    pub degree: usize,
    /// Weight of a flagged field reading relative to an unflagged one.
    pub disturbed_weight: f64,
    /// Reweighting iterations of the heading.
    pub robust_iter: usize,
    /// Scale of the Cauchy weights, rad.
    pub robust_sigma: f64,
}

/// One recording, with what the causal passes found.
pub struct Recording<'a> {
    /// Gyroscope (rad/s); non-finite rows hold the orientation.
    pub gyr: &'a [Vec3],
    /// Accelerometer; `acc_ok` marks the usable rows.
    pub acc: &'a [Vec3],
    /// Magnetometer (any unit), if any; non-finite rows are not used.
    pub mag: Option<&'a [Vec3]>,
    /// Sample spacing, as the filters take it.
    pub dt: Dt<'a>,
    /// Sample times from the first sample, s.
    pub t: &'a [f64],
    /// Gyroscope bias per sample, rad/s.
    pub bias: &'a [Vec3],
    /// Accelerometer rows to use (finite and not all zero).
    pub acc_ok: &'a [bool],
    /// Field readings flagged as disturbed.
    pub disturbed: &'a [bool],
}

/// The orientation (sensor → ENU, unit) of every sample, and which field readings were not
/// used for the heading (all of them without a magnetometer).
pub fn orientation(r: &Recording<'_>, s: &Smoothing) -> Result<(Vec<Quat>, Vec<bool>)> {
    let n = r.gyr.len();
    let lengths = [
        ("acc", r.acc.len()),
        ("mag", r.mag.map_or(n, <[Vec3]>::len)),
        ("t", r.t.len()),
        ("bias", r.bias.len()),
        ("acc_ok", r.acc_ok.len()),
        ("disturbed", r.disturbed.len()),
    ];
    if let Some(&(name, len)) = lengths.iter().find(|(_, len)| *len != n) {
        return Err(Error::Length { args: ("gyr", name), got: (n, len) });
    }
    r.dt.check(n)?;
    let v = |a: &[Vec3], k: usize| Vector3::from(a[k]);
    // Buffers are reused from step to step: at 10⁵–10⁶ samples fresh memory costs more than the
    // arithmetic (page faults).
    // 1. The almost-inertial frame.
    let mut q: Vec<Quat> =
        strapdown(n, |k| v(r.gyr, k) - v(r.bias, k), |k| r.dt.at(k)).map(|q| row(&q)).collect();
    // 2. The tilt.
    let mut acc_i = Vec::with_capacity(3 * n);
    for (k, qk) in q.iter().enumerate() {
        let a = if r.acc_ok[k] { v(r.acc, k) } else { Vector3::zeros() };
        acc_i.extend_from_slice(rotate_vec(&quat(qk), &a).as_slice());
    }
    let mut w: Vec<f64> = r.acc_ok.iter().map(|&ok| f64::from(u8::from(ok))).collect();
    // One smoother for the tilt and the heading: its buffers are allocated once.
    let mut smoother = Smoother::new(r.t, s.tau_acc, s.order, s.degree)?;
    let mut smoothed = Vec::new();
    smoother.smooth_into(&acc_i, 3, &w, &mut smoothed)?;
    for (qk, g) in q.iter_mut().zip(smoothed.chunks_exact(3)) {
        let g = Vector3::new(g[0], g[1], g[2]);
        // Its direction by a scaled norm (a 1e-300 m/s² reading's |g|² underflows to 0).
        let g = if g.iter().all(|x| x.is_finite()) {
            direction(&g).map_or(Vector3::z(), |(d, _)| d)
        } else {
            Vector3::z()
        };
        *qk = row(&(tilt_quat(&g) * quat(qk)));
    }
    // 3. The heading (without a usable field reading, the tilt-corrected frame as it is).
    let mut rejected = vec![true; n];
    let plain = |mut q: Vec<Quat>| {
        q.iter_mut().for_each(|qk| *qk = row(&unit(&quat(qk))));
        q
    };
    let Some(mag) = r.mag else {
        return Ok((plain(q), rejected));
    };
    let mut u = acc_i;
    u.clear();
    u.resize(2 * n, 0.0);
    w.fill(0.0);
    for (k, qk) in q.iter().enumerate() {
        let m = v(mag, k);
        if !m.iter().all(|x| x.is_finite()) {
            continue;
        }
        let m = rotate_vec(&quat(qk), &m);
        let h = (m.x * m.x + m.y * m.y).sqrt();
        if h > 1e-9 * m.norm().max(1e-300) {
            (u[2 * k], u[2 * k + 1]) = (m.x / h, m.y / h);
            w[k] = if r.disturbed[k] { s.disturbed_weight } else { 1.0 };
            rejected[k] = r.disturbed[k];
        }
    }
    if w.iter().all(|&x| x == 0.0) {
        return Ok((plain(q), rejected));
    }
    smoother.set_tau(s.tau_mag)?;
    let dir = &mut smoothed;
    smoother.smooth_into(&u, 2, &w, dir)?;
    let mut w2 = vec![0.0; n];
    for _ in 0..s.robust_iter {
        for k in 0..n {
            let (a, b) = ((u[2 * k], u[2 * k + 1]), (dir[2 * k], dir[2 * k + 1]));
            let res = atan2(a.0 * b.1 - a.1 * b.0, a.0 * b.0 + a.1 * b.1);
            // No smoothed direction here (no weight within reach): the reading keeps its weight.
            let res = if res.is_nan() { 0.0 } else { res };
            w2[k] = w[k] / (1.0 + (res / s.robust_sigma).powi(2));
        }
        smoother.smooth_into(&u, 2, &w2, dir)?;
    }
    // δ where the smoothed direction exists, unwrapped and interpolated across the rest.
    let (mut known, mut delta) = (Vec::new(), Vec::new());
    for (k, d) in dir.chunks_exact(2).enumerate() {
        if d.iter().all(|x| x.is_finite()) && (d[0] != 0.0 || d[1] != 0.0) {
            known.push(k);
            delta.push(atan2(d[0], d[1]));
        }
    }
    if known.is_empty() {
        return Ok((plain(q), rejected));
    }
    unwrap(&mut delta);
    for (qk, d) in q.iter_mut().zip(interpolate(&known, &delta, |k| k as f64, n)) {
        let (sin, cos) = (0.5 * d).sin_cos();
        *qk = row(&unit(&(Quaternion::new(cos, 0.0, 0.0, sin) * quat(qk))));
    }
    Ok((q, rejected))
}

/// Removes the 2π jumps between consecutive angles (as `numpy.unwrap`).
fn unwrap(a: &mut [f64]) {
    let mut shift = 0.0;
    let mut prev = match a.first() {
        Some(&x) => x,
        None => return,
    };
    for x in a.iter_mut().skip(1) {
        let raw = *x;
        let d = raw - prev;
        if d.abs() >= PI {
            let mut m = (d + PI).rem_euclid(TAU) - PI;
            if m == -PI && d > 0.0 {
                m = PI;
            }
            shift += m - d;
        }
        prev = raw;
        *x = raw + shift;
    }
}

/// The values `y` known at the increasing indices `at`, at every index `0..n`: linear in the
/// abscissa `x(k)` between them (equal abscissas give the earlier value), held beyond the ends
/// (as `numpy.interp`). `at` must not be empty.
pub(crate) fn interpolate<T>(at: &[usize], y: &[T], x: impl Fn(usize) -> f64, n: usize) -> Vec<T>
where
    T: Copy + std::ops::Add<Output = T> + std::ops::Sub<Output = T> + std::ops::Mul<f64, Output = T>,
{
    let mut out = Vec::with_capacity(n);
    let mut j = 0;
    for k in 0..n {
        while j + 1 < at.len() && at[j + 1] <= k {
            j += 1;
        }
        out.push(if k <= at[0] {
            y[0]
        } else if j + 1 == at.len() {
            y[j]
        } else {
            let (p, q) = (x(at[j]), x(at[j + 1]));
            let w = if q > p { (x(k) - p) / (q - p) } else { 0.0 };
            y[j] + (y[j + 1] - y[j]) * w
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unwrap_removes_jumps_of_two_pi() {
        let mut a = [3.0, -3.0, -2.9, 3.1, 0.0];
        unwrap(&mut a);
        let want = [3.0, 3.0 + (TAU - 6.0), -2.9 + TAU, 3.1, 0.0];
        for (x, y) in a.iter().zip(want) {
            assert!((x - y).abs() < 1e-12, "{a:?}");
        }
    }

    #[test]
    fn interpolation_is_linear_inside_and_held_outside() {
        let index = |k: usize| k as f64;
        assert_eq!(interpolate(&[1, 3], &[1.0, 2.0], index, 5), vec![1.0, 1.0, 1.5, 2.0, 2.0]);
        assert_eq!(interpolate(&[2], &[7.0], index, 3), vec![7.0; 3]);
    }

    /// A level sensor at rest with a known bias removed, gravity up and a field to the north:
    /// the identity throughout.
    #[test]
    fn a_sensor_at_rest_stays_at_the_identity() {
        let n = 2000;
        let gyr = vec![[0.01, 0.0, -0.02]; n];
        let bias = gyr.clone();
        let acc = vec![[0.0, 0.0, 9.81]; n];
        let mag = vec![[0.0, 20.0, -40.0]; n];
        let t: Vec<f64> = (0..n).map(|k| k as f64 * 0.01).collect();
        let (ok, disturbed) = (vec![true; n], vec![false; n]);
        let r = Recording {
            gyr: &gyr,
            acc: &acc,
            mag: Some(&mag),
            dt: Dt::Fixed(0.01),
            t: &t,
            bias: &bias,
            acc_ok: &ok,
            disturbed: &disturbed,
        };
        let s = Smoothing {
            tau_acc: 1.5,
            tau_mag: 9.0,
            order: 2,
            degree: 1,
            disturbed_weight: 1e-4,
            robust_iter: 4,
            robust_sigma: 0.03,
        };
        let (q, rejected) = orientation(&r, &s).unwrap();
        assert!(q.iter().all(|q| (q[0] - 1.0).abs() < 1e-12), "{:?}", q[0]);
        assert!(rejected.iter().all(|&x| !x));
    }
}
