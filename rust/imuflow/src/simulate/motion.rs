//! Ground-truth motions: orientation and position samples with their analytic acceleration.
//!
//! * [`seed_fig8`]: the seed paper's Fig. 8 test, a rotation about the sensor y axis only.
//! * [`random_motion`]: a smooth random 3D rotation and translation, band-limited, with a chosen
//!   peak angular rate and peak acceleration, deterministic per seed.
//! * [`stationary`]: a sensor at rest, for Allan variance and bias tests.
//!
//! A [`Motion`] also carries the orientation one sample after its end, so that the ideal rate of
//! its last interval is exact.

use super::rng::Rng;
use crate::error::{Error, Result, check_rate};
use crate::rotation::quaternion::{Quat, Vec3, exp_rotvec, quat, unit};
use nalgebra::Vector3;
use std::f64::consts::PI;

/// Orientation (sensor → global) and position samples on a regular grid.
#[derive(Clone, Debug)]
pub struct Motion {
    /// Unit quaternions `(w, x, y, z)`, one per sample.
    pub quat: Vec<Quat>,
    /// Positions in metres, global frame.
    pub pos: Vec<Vec3>,
    /// Linear acceleration in m/s², global frame (analytic); `None`: finite differences of `pos`.
    pub acc: Option<Vec<Vec3>>,
    /// The orientation at `t_N`, one sample after the last; `None`: the last rate is repeated.
    pub next_quat: Option<Quat>,
    /// Sampling rate in Hz.
    pub rate: f64,
}

/// A borrowed [`Motion`] (for callers that already hold the samples, e.g. in NumPy arrays).
#[derive(Clone, Copy, Debug)]
pub struct MotionView<'a> {
    /// Quaternions `(w, x, y, z)`, one per sample (normalised when used).
    pub quat: &'a [Quat],
    /// Positions in metres, global frame.
    pub pos: &'a [Vec3],
    /// Linear acceleration in m/s², global frame; `None`: finite differences of `pos`.
    pub acc: Option<&'a [Vec3]>,
    /// The orientation at `t_N`; `None`: the last rate is repeated.
    pub next_quat: Option<Quat>,
    /// Sampling rate in Hz.
    pub rate: f64,
}

impl<'a> From<&'a Motion> for MotionView<'a> {
    fn from(m: &'a Motion) -> Self {
        MotionView { quat: &m.quat, pos: &m.pos, acc: m.acc.as_deref(), next_quat: m.next_quat, rate: m.rate }
    }
}

/// The most samples a simulated motion may have (~12 days at 100 Hz, ~10 GB with its signals):
/// larger requests are refused before anything is allocated.
pub const MAX_SAMPLES: usize = 100_000_000;

/// The most sinusoids per axis of [`random_motion`] (its cost grows with samples × components).
pub const MAX_COMPONENTS: usize = 1000;

fn samples(duration: f64, rate: f64) -> Result<usize> {
    check_rate("rate", rate)?;
    if !(duration.is_finite() && duration > 0.0) {
        return Err(Error::Value {
            arg: "duration",
            msg: format!("expected a positive number of seconds, got {duration}."),
        });
    }
    let n = (duration * rate).round();
    if !(1.0..=MAX_SAMPLES as f64).contains(&n) {
        return Err(Error::Value {
            arg: "duration",
            msg: format!(
                "gives {n} samples at {rate} Hz; expected 1 to {MAX_SAMPLES} (checked before allocating)."
            ),
        });
    }
    Ok(n as usize)
}

fn positive(arg: &'static str, x: f64) -> Result<f64> {
    if x.is_finite() && x > 0.0 {
        Ok(x)
    } else {
        Err(Error::Value { arg, msg: format!("expected a positive finite number, got {x}.") })
    }
}

fn non_negative(arg: &'static str, x: f64) -> Result<f64> {
    if x.is_finite() && x >= 0.0 {
        Ok(x)
    } else {
        Err(Error::Value { arg, msg: format!("expected a non-negative finite number, got {x}.") })
    }
}

fn unit_quat(arg: &'static str, q: Quat) -> Result<Quat> {
    let u = unit(&quat(&q));
    if u.coords.iter().all(|x| x.is_finite()) {
        Ok([u.w, u.i, u.j, u.k])
    } else {
        Err(Error::ZeroNorm { arg, row: 0 })
    }
}

/// The seed's Fig. 8 test: after `rest` s at rest, a smooth back-and-forth pitch about the sensor
/// y axis, `θ(τ) = A·sin(2πτ/period)·sin(πτ/T)` over the `T = duration − 2·rest` s of motion
/// (zero angle and rate at both ends), then `rest` s at rest again; `q = initial ⊗ Ry(θ)`.
/// `amplitude` in rad, times in s. The position stays at the origin.
pub fn seed_fig8(
    duration: f64,
    rate: f64,
    amplitude: f64,
    period: f64,
    rest: f64,
    initial: Quat,
) -> Result<Motion> {
    let n = samples(duration, rate)?;
    let period = positive("period", period)?;
    if period < 2.0 / rate {
        // Faster than the samples can show (and 2π τ/period overflows for a subnormal period).
        return Err(Error::Value {
            arg: "period",
            msg: format!(
                "expected at least two samples per period (≥ {:e} s at {rate} Hz), got {period:e} s.",
                2.0 / rate
            ),
        });
    }
    let rest = non_negative("rest", rest)?;
    if !amplitude.is_finite() {
        return Err(Error::Value {
            arg: "amplitude",
            msg: format!("expected a finite angle, got {amplitude}."),
        });
    }
    let moving = duration - 2.0 * rest;
    if moving <= 0.0 {
        return Err(Error::Value {
            arg: "rest",
            msg: format!("expected less than half of `duration` ({duration} s), got {rest} s."),
        });
    }
    let q0 = quat(&unit_quat("initial", initial)?);
    let at = |k: usize| -> Quat {
        let tau = (k as f64 / rate - rest).clamp(0.0, moving);
        let theta = amplitude * (2.0 * PI * tau / period).sin() * (PI * tau / moving).sin();
        let (s, c) = (0.5 * theta).sin_cos();
        let q = q0 * nalgebra::Quaternion::new(c, 0.0, s, 0.0);
        [q.w, q.i, q.j, q.k]
    };
    Ok(Motion {
        quat: (0..n).map(at).collect(),
        pos: vec![[0.0; 3]; n],
        acc: Some(vec![[0.0; 3]; n]),
        next_quat: Some(at(n)),
        rate,
    })
}

/// A sensor at rest for `duration` s with orientation `q` and position `pos`.
pub fn stationary(duration: f64, rate: f64, q: Quat, pos: Vec3) -> Result<Motion> {
    let n = samples(duration, rate)?;
    let q = unit_quat("quat", q)?;
    if !pos.iter().all(|x| x.is_finite()) {
        return Err(Error::NonFinite { arg: "pos", row: 0 });
    }
    Ok(Motion { quat: vec![q; n], pos: vec![pos; n], acc: Some(vec![[0.0; 3]; n]), next_quat: Some(q), rate })
}

/// Sums of sinusoids with random frequencies in `[f_lo, f_hi]` Hz, phases and normal amplitudes.
struct Sines {
    f: Vec<[f64; 3]>,
    phase: Vec<[f64; 3]>,
    amp: Vec<[f64; 3]>,
}

impl Sines {
    fn draw(rng: &mut Rng, components: usize, f_lo: f64, f_hi: f64) -> Self {
        let mut s = Sines { f: vec![], phase: vec![], amp: vec![] };
        for _ in 0..components {
            let mut f = [0.0; 3];
            let mut p = [0.0; 3];
            let mut a = [0.0; 3];
            for j in 0..3 {
                f[j] = f_lo + (f_hi - f_lo) * rng.uniform();
                p[j] = 2.0 * PI * rng.uniform();
                a[j] = rng.normal();
            }
            s.f.push(f);
            s.phase.push(p);
            s.amp.push(a);
        }
        s
    }

    /// `(Σ a·sin(2πf t_k + φ), Σ a/(2πf)²·sin(2πf t_k + φ))` per axis on the grid
    /// `t_k = t0 + k·dt`, `k < n`: the sum and its double integral (negated), from one set of
    /// sines. The sines advance by a rotation recurrence, re-synchronised with exact `sin_cos`
    /// every 512 samples so rounding cannot accumulate (error ≲ 1e-13).
    fn grid(&self, n: usize, t0: f64, dt: f64) -> (Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
        let k = self.f.len() * 3;
        let w: Vec<f64> = self.f.iter().flatten().map(|f| 2.0 * PI * f).collect();
        let ph: Vec<f64> = self.phase.iter().flatten().copied().collect();
        let amp: Vec<f64> = self.amp.iter().flatten().copied().collect();
        let inv: Vec<f64> = amp.iter().zip(&w).map(|(a, w)| a / (w * w)).collect();
        let (ds, dc): (Vec<f64>, Vec<f64>) = w.iter().map(|w| (w * dt).sin_cos()).unzip();
        let (mut s, mut c) = (vec![0.0; k], vec![0.0; k]);
        let (mut sum, mut int2) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for step in 0..n {
            if step % 512 == 0 {
                let t = t0 + step as f64 * dt;
                for i in 0..k {
                    (s[i], c[i]) = (w[i] * t + ph[i]).sin_cos();
                }
            }
            let (mut a, mut p) = ([0.0; 3], [0.0; 3]);
            for i in 0..k {
                a[i % 3] += amp[i] * s[i];
                p[i % 3] += inv[i] * s[i];
                let (si, ci) = (s[i], c[i]);
                s[i] = si * dc[i] + ci * ds[i];
                c[i] = ci * dc[i] - si * ds[i];
            }
            sum.push(Vector3::from(a));
            int2.push(Vector3::from(p));
        }
        (sum, int2)
    }
}

/// The slowest motion bandwidth simulated (Hz, a period of ~12 days): below it the position
/// amplitudes of the accelerations overflow.
pub const MIN_BANDWIDTH: f64 = 1e-6;

/// A smooth random 3D motion, deterministic per `seed`.
///
/// The body angular rate is a sum of `components` sinusoids per axis with frequencies drawn in
/// `[bandwidth/10, bandwidth]` Hz, scaled so that its largest norm on the grid is `peak_rate`
/// rad/s; the orientation follows from `initial` by `q_{k+1} = q_k ⊗ exp(ω(t_k + δt/2)·δt)`, so
/// the ideal gyroscope reads `ω` at mid-interval. The position is a sum of sinusoids of the same
/// band whose analytic acceleration peaks at `peak_acc` m/s²; it starts at the origin.
/// `initial = None` draws a uniformly random initial orientation.
pub fn random_motion(
    duration: f64,
    rate: f64,
    seed: u64,
    peak_rate: f64,
    peak_acc: f64,
    bandwidth: f64,
    components: usize,
    initial: Option<Quat>,
) -> Result<Motion> {
    let n = samples(duration, rate)?;
    let peak_rate = non_negative("peak_rate", peak_rate)?;
    let peak_acc = non_negative("peak_acc", peak_acc)?;
    let bandwidth = positive("bandwidth", bandwidth)?;
    if bandwidth < MIN_BANDWIDTH {
        return Err(Error::Value {
            arg: "bandwidth",
            msg: format!(
                "expected at least {MIN_BANDWIDTH:e} Hz (the positions of slower motions, a/(2πf)², \
                 overflow), got {bandwidth} Hz."
            ),
        });
    }
    if bandwidth >= 0.5 * rate {
        return Err(Error::Value {
            arg: "bandwidth",
            msg: format!("expected less than the Nyquist frequency {} Hz, got {bandwidth} Hz.", 0.5 * rate),
        });
    }
    if components == 0 || components > MAX_COMPONENTS {
        return Err(Error::Value {
            arg: "components",
            msg: format!("expected 1 to {MAX_COMPONENTS} sinusoids per axis, got {components}."),
        });
    }
    let dt = 1.0 / rate;
    let mut rng = Rng::stream(seed, 0x4D4F54); // "MOT"
    let q0 = match initial {
        Some(q) => unit_quat("initial", q)?,
        None => {
            let g = rng.normal3();
            let w = rng.normal();
            unit_quat("initial", [w, g[0], g[1], g[2]])?
        }
    };
    let rot = Sines::draw(&mut rng, components, 0.1 * bandwidth, bandwidth);
    let tra = Sines::draw(&mut rng, components, 0.1 * bandwidth, bandwidth);

    let (mid, _) = rot.grid(n, 0.5 * dt, dt);
    let top = mid.iter().map(|w| w.norm()).fold(0.0, f64::max);
    let ws = if top > 0.0 { peak_rate / top } else { 0.0 };
    let mut quats = Vec::with_capacity(n);
    let mut q = quat(&q0);
    for w in &mid {
        quats.push([q.w, q.i, q.j, q.k]);
        q = unit(&(q * exp_rotvec(&(w * (ws * dt)))));
    }
    let next = [q.w, q.i, q.j, q.k];

    // Position amplitude a/(2πf)², so each component contributes acceleration amplitude a.
    let (mut acc, pos) = tra.grid(n, 0.0, dt);
    acc.iter_mut().for_each(|a| *a = -*a);
    let top = acc.iter().map(|a| a.norm()).fold(0.0, f64::max);
    let s = if top > 0.0 { peak_acc / top } else { 0.0 };
    let p0 = pos[0];
    let pos = pos
        .iter()
        .map(|p| {
            let p = (p - p0) * s;
            [p.x, p.y, p.z]
        })
        .collect();
    Ok(Motion {
        quat: quats,
        pos,
        acc: Some(acc.iter().map(|a| [a.x * s, a.y * s, a.z * s]).collect()),
        next_quat: Some(next),
        rate,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulate::signals::{acceleration_of, body_rate};

    #[test]
    fn fig8_rotates_about_y_only() {
        let m = seed_fig8(10.0, 100.0, 1.0, 2.0, 1.0, [1.0, 0.0, 0.0, 0.0]).unwrap();
        let w = body_rate(&m.quat, m.next_quat, m.rate);
        assert!(w.iter().all(|r| r[0].abs() < 1e-12 && r[2].abs() < 1e-12));
        assert!(w.iter().map(|r| r[1].abs()).fold(0.0, f64::max) > 1.0);
        assert!(w[0][1].abs() < 1e-12 && w[999][1].abs() < 1e-12);
    }

    #[test]
    fn random_motion_hits_its_peaks_and_analytic_acc_matches_differences() {
        let m = random_motion(20.0, 200.0, 3, 2.0, 4.0, 2.0, 6, None).unwrap();
        let w = body_rate(&m.quat, m.next_quat, m.rate);
        let peak = w.iter().map(|r| Vector3::from(*r).norm()).fold(0.0, f64::max);
        assert!((peak - 2.0).abs() < 1e-9, "{peak}");
        let acc = m.acc.as_ref().unwrap();
        let fd = acceleration_of(&m.pos, m.rate);
        // Central differences err by h²/12·a'''' ≈ (1/200)²/12·4·(2π·2)⁴ ≈ 2e-3 m/s² at most.
        for k in 1..acc.len() - 1 {
            for j in 0..3 {
                assert!((acc[k][j] - fd[k][j]).abs() < 5e-3);
            }
        }
        let again = random_motion(20.0, 200.0, 3, 2.0, 4.0, 2.0, 6, None).unwrap();
        assert_eq!(again.quat, m.quat);
    }
}
