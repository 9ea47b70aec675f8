//! A walking foot: known trajectory, orientation and stance phases, for dead-reckoning tests.
//!
//! After `rest` s standing, each of `strides` strides lasts `stride_time` s: a stance (the foot
//! flat and still) of `(1 − swing) · stride_time`, then a swing of `T_s = swing · stride_time`
//! in which, with `u = τ / T_s`,
//!
//! * the foot moves `stride_length` m along the chord by the 9th-order smooth step `σ(u)`
//!   (derivatives up to the 4th zero at both ends, so stance is exactly still);
//! * it rises `clearance · 4096 u⁶(1 − u)⁶` m (peak `clearance` at mid-swing);
//! * it pitches by `pitch · sin(2πu) · 4096 u⁶(1 − u)⁶` rad about its y axis (toe-off then
//!   heel strike) and turns by `turn · σ(u)` rad about the vertical;
//!
//! Phase borders fall on samples (durations rounded to whole samples), so each swing is one
//! smooth piece between samples and trapezoidal integration of the exact signals reaches the
//! next stance with an error of high order in the sample interval.
//!
//! then `rest` s standing again. The foot frame is level at stance with its z axis up, so the
//! orientation is `q = Rz(ψ) ⊗ Ry(θ)` (sensor → ENU). Accelerations are analytic; the ideal
//! signals then come from [`super::ideal`] and the error model from [`super::simulate`].

use super::motion::Motion;
use crate::error::{Error, MAX_MAGNITUDE, Result, check_rate};
use crate::rotation::quaternion::{Quat, Vec3};

/// Settings of [`walking`] (units in each field).
#[derive(Clone, Debug, PartialEq)]
pub struct WalkSettings {
    /// Number of strides.
    pub strides: usize,
    /// Sampling rate, Hz.
    pub rate: f64,
    /// Stride length, m.
    pub stride_length: f64,
    /// Stride duration, s.
    pub stride_time: f64,
    /// Swing fraction of a stride, in (0, 1).
    pub swing: f64,
    /// Peak foot height, m.
    pub clearance: f64,
    /// Peak foot pitch, rad.
    pub pitch: f64,
    /// Heading change per stride, rad.
    pub turn: f64,
    /// Standing time before and after, s.
    pub rest: f64,
}

impl Default for WalkSettings {
    fn default() -> Self {
        WalkSettings {
            strides: 10,
            rate: 200.0,
            stride_length: 1.4,
            stride_time: 1.1,
            swing: 0.6,
            clearance: 0.12,
            pitch: 0.5,
            turn: 0.0,
            rest: 2.0,
        }
    }
}

/// A walking motion and its stance phases.
#[derive(Clone, Debug)]
pub struct Walk {
    /// Orientation, position and analytic acceleration.
    pub motion: Motion,
    /// Whether the foot is still, per sample.
    pub stance: Vec<bool>,
}

/// The 9th-order smooth step `σ(u) = 126u⁵ − 420u⁶ + 540u⁷ − 315u⁸ + 70u⁹` and its first two
/// derivatives: `σ' = 630 w⁴`, `σ'' = 2520 w³ (1 − 2u)` with `w = u(1 − u)`.
fn sigma(u: f64) -> [f64; 3] {
    let w = u * (1.0 - u);
    let u5 = u.powi(5);
    [
        u5 * (126.0 - 420.0 * u + 540.0 * u * u - 315.0 * u.powi(3) + 70.0 * u.powi(4)),
        630.0 * w.powi(4),
        2520.0 * w.powi(3) * (1.0 - 2.0 * u),
    ]
}

/// `b(u) = 4096 w⁶` (peak 1 at `u = ½`) and its first two derivatives.
fn bump(u: f64) -> [f64; 3] {
    let w = u * (1.0 - u);
    let d = 1.0 - 2.0 * u;
    [4096.0 * w.powi(6), 4096.0 * 6.0 * w.powi(5) * d, 4096.0 * (30.0 * w.powi(4) * d * d - 12.0 * w.powi(5))]
}

/// The walking motion of `s` (see the module docs).
pub fn walking(s: &WalkSettings) -> Result<Walk> {
    let pos = [
        ("rate", s.rate),
        ("stride_length", s.stride_length + f64::MIN_POSITIVE),
        ("stride_time", s.stride_time),
        ("swing", s.swing),
        ("rest", s.rest + f64::MIN_POSITIVE),
        ("clearance", s.clearance + f64::MIN_POSITIVE),
    ];
    for (arg, x) in pos {
        if !(x.is_finite() && x > 0.0) {
            return Err(Error::Value { arg, msg: format!("expected a positive finite number, got {x}.") });
        }
    }
    // The lengths' squares and the swing's polynomial stay finite below the physical range.
    for (arg, x) in [("stride_length", s.stride_length), ("clearance", s.clearance)] {
        if x > MAX_MAGNITUDE {
            return Err(Error::Value {
                arg,
                msg: format!(
                    "expected a length within the physical range (±{MAX_MAGNITUDE:e} m), got {x:e}."
                ),
            });
        }
    }
    check_rate("rate", s.rate)?;
    if s.swing >= 1.0 || !s.pitch.is_finite() || !s.turn.is_finite() {
        return Err(Error::Value {
            arg: "swing",
            msg: format!("expected a fraction in (0, 1), got {}.", s.swing),
        });
    }
    // The size in floating point first: a rounded count cast to usize saturates, and a product
    // of counts could wrap, which would allocate something else than was asked for.
    let size =
        2.0 * (s.rest * s.rate).round() + s.strides as f64 * (s.stride_time * s.rate).round().max(2.0) + 1.0;
    if size.is_nan() || size > super::motion::MAX_SAMPLES as f64 {
        return Err(Error::Value {
            arg: "strides",
            msg: format!(
                "gives {size} samples at {} Hz; expected at most {} (checked before allocating).",
                s.rate,
                super::motion::MAX_SAMPLES
            ),
        });
    }
    // Phases start and end on samples, so that every swing is one polynomial between samples.
    let rest_n = (s.rest * s.rate).round() as usize;
    let stride_n = ((s.stride_time * s.rate).round() as usize).max(2);
    let swing_n = ((s.swing * s.stride_time * s.rate).round() as usize).clamp(1, stride_n - 1);
    let stance_n = stride_n - swing_n;
    let n = 2 * rest_n + s.strides * stride_n + 1;
    if n > 1_000_000_000 {
        return Err(Error::Value { arg: "strides", msg: format!("gives {n} samples.") });
    }
    let ts = swing_n as f64 / s.rate;
    let chord = |j: usize| s.turn * (j as f64 + 0.5);
    let mut quat: Vec<Quat> = Vec::with_capacity(n);
    let mut p: Vec<Vec3> = Vec::with_capacity(n);
    let mut acc: Vec<Vec3> = Vec::with_capacity(n);
    let mut stance = Vec::with_capacity(n);
    let mut base = [0.0f64; 2];
    let mut done = 0; // strides completed before sample k
    for k in 0..n {
        // Stride i's swing runs over samples [rest + i·stride + stance, rest + (i+1)·stride].
        while done < s.strides && k >= rest_n + (done + 1) * stride_n {
            let d = chord(done);
            base[0] += s.stride_length * d.cos();
            base[1] += s.stride_length * d.sin();
            done += 1;
        }
        let a = rest_n + done * stride_n + stance_n;
        let swinging = done < s.strides && k > a && k < a + swing_n;
        let heading0 = s.turn * done as f64;
        let (mut psi, mut theta, mut pk, mut ak) = (heading0, 0.0, [base[0], base[1], 0.0], [0.0; 3]);
        if swinging {
            let u = (k - a) as f64 / swing_n as f64;
            let [sg, _, sg2] = sigma(u);
            let [b, _, b2] = bump(u);
            let (ds, dc) = chord(done).sin_cos();
            pk = [base[0] + s.stride_length * sg * dc, base[1] + s.stride_length * sg * ds, s.clearance * b];
            let sc = s.stride_length * sg2 / (ts * ts);
            ak = [sc * dc, sc * ds, s.clearance * b2 / (ts * ts)];
            psi = heading0 + s.turn * sg;
            theta = s.pitch * (2.0 * std::f64::consts::PI * u).sin() * b;
        }
        let (sz, cz) = (0.5 * psi).sin_cos();
        let (sy, cy) = (0.5 * theta).sin_cos();
        // Rz(ψ) ⊗ Ry(θ)
        quat.push([cz * cy, -sz * sy, cz * sy, sz * cy]);
        p.push(pk);
        acc.push(ak);
        stance.push(!swinging);
    }
    let next_quat = quat.last().copied();
    Ok(Walk { motion: Motion { quat, pos: p, acc: Some(acc), next_quat, rate: s.rate }, stance })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn analytic_acceleration_matches_finite_differences() {
        let w = walking(&WalkSettings { strides: 2, rate: 1000.0, turn: 0.3, ..Default::default() }).unwrap();
        let (p, a) = (&w.motion.pos, w.motion.acc.as_ref().unwrap());
        let r2 = 1e6;
        for k in (1..p.len() - 1).step_by(37) {
            for j in 0..3 {
                let fd = (p[k + 1][j] - 2.0 * p[k][j] + p[k - 1][j]) * r2;
                assert!((fd - a[k][j]).abs() < 1e-3 * (1.0 + a[k][j].abs()), "{k} {j} {fd} {}", a[k][j]);
            }
        }
        assert!(w.stance[0] && !w.stance[2800] && w.stance[2440]);
        let last = p.last().unwrap();
        assert!((last[0] - 1.4 * (0.15f64.cos() + 0.45f64.cos())).abs() < 1e-12);
    }
}
