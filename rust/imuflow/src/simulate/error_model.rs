//! The sensor-error model: settings per sensor triad and their application to ideal signals.
//!
//! Each triad (gyroscope, accelerometer, magnetometer) goes through, in this order:
//!
//! 1. a first-order low-pass filter of cut-off `bandwidth` (the sensor's dynamics),
//!    `y_k = y_{k−1} + α(x_k − y_{k−1})`, `α = 1 − exp(−2π f_c δt)`;
//! 2. the gain matrix `M = I + diag(scale) + misalignment` (off-diagonal axis coupling);
//! 3. a constant bias plus a drifting bias: a first-order Gauss–Markov process of standard
//!    deviation `bias_instability` and correlation time `bias_tau`, plus a random walk of density
//!    `random_walk` (unit/s/√Hz, the rate random walk `K` of an Allan plot);
//! 4. white noise of density `noise_density` (unit/√Hz): per sample `σ = density·√rate`, so that
//!    the angle random walk is `ARW = σ·√δt` (seed eq. 2);
//! 5. quantisation to multiples of `resolution`, then saturation at `±range`.
//!
//! The magnetometer first sees soft- and hard-iron distortion `m' = S·(m + d) + h`, with `d` any
//! time-limited disturbance (a field in the global frame, e.g. a nearby magnet). Whole samples
//! can be dropped (NaN rows) and the reported timestamps can carry jitter.
//!
//! Terms marked "drawn" are random per seed; each has its own random stream.

use super::rng::Rng;
use crate::error::{Error, Result};
use crate::rotation::matrix::Mat3;
use crate::rotation::quaternion::Vec3;

/// Error settings of one sensor triad. Units are those of the sensor: rad/s (gyroscope),
/// m/s² (accelerometer) or the field unit (magnetometer); "unit" below stands for it.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorErrors {
    /// Constant bias per axis, unit.
    pub bias: Vec3,
    /// Standard deviation of a drawn turn-on bias per axis, unit (added to `bias`).
    pub bias_sd: f64,
    /// Standard deviation `q` of the Gauss–Markov bias drift, unit (0 = none). Its Allan deviation
    /// peaks at 0.617 q near τ ≈ 1.89 `bias_tau`, read as a bias instability B ≈ 0.93 q.
    pub bias_instability: f64,
    /// Correlation time of the Gauss–Markov drift, s.
    pub bias_tau: f64,
    /// Random-walk density of the bias, unit/s/√Hz = unit/√s (0 = none).
    pub random_walk: f64,
    /// White-noise density, unit/√Hz (0 = none).
    pub noise_density: f64,
    /// Scale-factor error per axis, fraction (0.01 = +1 %).
    pub scale: Vec3,
    /// Standard deviation of a drawn scale-factor error per axis, fraction.
    pub scale_sd: f64,
    /// Axis misalignment: off-diagonal coupling, row-major 3×3, rad (diagonal must be 0).
    pub misalignment: Mat3,
    /// Standard deviation of drawn off-diagonal coupling terms, rad.
    pub misalignment_sd: f64,
    /// Dynamic range: outputs saturate at ±range, unit (∞ = none).
    pub range: f64,
    /// Resolution (one LSB), unit (0 = no quantisation).
    pub resolution: f64,
    /// First-order bandwidth (cut-off frequency), Hz (∞ = none).
    pub bandwidth: f64,
}

impl SensorErrors {
    /// No error at all.
    pub fn ideal() -> Self {
        SensorErrors {
            bias: [0.0; 3],
            bias_sd: 0.0,
            bias_instability: 0.0,
            bias_tau: 100.0,
            random_walk: 0.0,
            noise_density: 0.0,
            scale: [0.0; 3],
            scale_sd: 0.0,
            misalignment: [0.0; 9],
            misalignment_sd: 0.0,
            range: f64::INFINITY,
            resolution: 0.0,
            bandwidth: f64::INFINITY,
        }
    }

    /// A typical consumer MEMS gyroscope (MPU-9250/BMI160 class), rad/s: noise 0.01 °/s/√Hz,
    /// turn-on bias 0.5 °/s, bias instability 10 °/h (τ = 100 s), scale 0.5 %, misalignment 0.1°,
    /// range ±2000 °/s with 16 bits, bandwidth 40 Hz.
    pub fn mems_gyroscope() -> Self {
        let d = std::f64::consts::PI / 180.0;
        SensorErrors {
            bias_sd: 0.5 * d,
            bias_instability: 10.0 * d / 3600.0,
            noise_density: 0.01 * d,
            scale_sd: 0.005,
            misalignment_sd: 0.1 * d,
            range: 2000.0 * d,
            resolution: 4000.0 * d / 65536.0,
            bandwidth: 40.0,
            ..Self::ideal()
        }
    }

    /// A typical consumer MEMS accelerometer, m/s²: noise 150 µg/√Hz, turn-on bias 20 mg,
    /// bias instability 40 µg (τ = 100 s), scale 0.5 %, misalignment 0.1°, range ±8 g with
    /// 16 bits, bandwidth 40 Hz.
    pub fn mems_accelerometer() -> Self {
        let g = 9.80665;
        let d = std::f64::consts::PI / 180.0;
        SensorErrors {
            bias_sd: 20e-3 * g,
            bias_instability: 40e-6 * g,
            noise_density: 150e-6 * g,
            scale_sd: 0.005,
            misalignment_sd: 0.1 * d,
            range: 8.0 * g,
            resolution: 16.0 * g / 65536.0,
            bandwidth: 40.0,
            ..Self::ideal()
        }
    }

    /// A typical MEMS magnetometer (AK8963 class), µT: noise 0.03 µT/√Hz, scale 1 %,
    /// misalignment 0.2°, range ±4900 µT, resolution 0.15 µT.
    pub fn mems_magnetometer() -> Self {
        let d = std::f64::consts::PI / 180.0;
        SensorErrors {
            noise_density: 0.03,
            scale_sd: 0.01,
            misalignment_sd: 0.2 * d,
            range: 4900.0,
            resolution: 0.15,
            ..Self::ideal()
        }
    }

    /// Number of values in [`SensorErrors::from_flat`].
    pub const FLAT: usize = 25;

    /// From the flat layout `bias(3) bias_sd bias_instability bias_tau random_walk noise_density
    /// scale(3) scale_sd misalignment(9) misalignment_sd range resolution bandwidth`.
    pub fn from_flat(v: &[f64]) -> Self {
        let v3 = |i: usize| [v[i], v[i + 1], v[i + 2]];
        let mut m = [0.0; 9];
        m.copy_from_slice(&v[12..21]);
        SensorErrors {
            bias: v3(0),
            bias_sd: v[3],
            bias_instability: v[4],
            bias_tau: v[5],
            random_walk: v[6],
            noise_density: v[7],
            scale: v3(8),
            scale_sd: v[11],
            misalignment: m,
            misalignment_sd: v[21],
            range: v[22],
            resolution: v[23],
            bandwidth: v[24],
        }
    }

    fn check(&self, arg: &'static str) -> Result<()> {
        let bad = |what: &str, x: f64| Error::Value { arg, msg: format!("`{what}` is {x}, out of range.") };
        let fin = self.bias.iter().chain(&self.scale).chain(&self.misalignment);
        if let Some(x) = fin.copied().find(|x| !x.is_finite()) {
            return Err(bad("bias/scale/misalignment", x));
        }
        for (what, x) in [
            ("bias_sd", self.bias_sd),
            ("bias_instability", self.bias_instability),
            ("random_walk", self.random_walk),
            ("noise_density", self.noise_density),
            ("scale_sd", self.scale_sd),
            ("misalignment_sd", self.misalignment_sd),
            ("resolution", self.resolution),
        ] {
            if !(x.is_finite() && x >= 0.0) {
                return Err(bad(what, x));
            }
        }
        if self.bias_instability > 0.0 && !(self.bias_tau.is_finite() && self.bias_tau > 0.0) {
            return Err(bad("bias_tau", self.bias_tau));
        }
        if self.range.is_nan() || self.range <= 0.0 {
            return Err(bad("range", self.range));
        }
        if self.bandwidth.is_nan() || self.bandwidth <= 0.0 {
            return Err(bad("bandwidth", self.bandwidth));
        }
        if (0..3).any(|i| self.misalignment[4 * i] != 0.0) {
            return Err(Error::Value {
                arg,
                msg: "`misalignment` must have a zero diagonal (per-axis gain errors go in `scale`).".into(),
            });
        }
        Ok(())
    }
}

/// A time-limited magnetic disturbance: `field` (global frame, field unit) added from `start`
/// to `stop` (s, `start ≤ t < stop`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Disturbance {
    /// Start time, s.
    pub start: f64,
    /// Stop time, s.
    pub stop: f64,
    /// The added field in the global frame.
    pub field: Vec3,
}

/// Error settings of a 9-axis IMU.
#[derive(Clone, Debug, PartialEq)]
pub struct ImuErrors {
    /// Gyroscope, rad/s.
    pub gyr: SensorErrors,
    /// Accelerometer, m/s².
    pub acc: SensorErrors,
    /// Magnetometer, field unit.
    pub mag: SensorErrors,
    /// Magnetometer hard iron `h`, field unit (sensor frame).
    pub hard_iron: Vec3,
    /// Magnetometer soft iron `S`, row-major 3×3 (identity = none).
    pub soft_iron: Mat3,
    /// Time-limited magnetic disturbances.
    pub disturbances: Vec<Disturbance>,
    /// Probability that a sample is dropped (all nine values NaN).
    pub drop_probability: f64,
    /// Standard deviation of the reported timestamps' jitter, s (truncated at ±0.45 δt so that
    /// timestamps keep increasing).
    pub jitter: f64,
}

impl ImuErrors {
    /// No error at all.
    pub fn ideal() -> Self {
        ImuErrors {
            gyr: SensorErrors::ideal(),
            acc: SensorErrors::ideal(),
            mag: SensorErrors::ideal(),
            hard_iron: [0.0; 3],
            soft_iron: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            disturbances: vec![],
            drop_probability: 0.0,
            jitter: 0.0,
        }
    }

    /// A typical consumer MEMS IMU (see the `mems_*` constructors); no iron, drops or jitter.
    pub fn mems() -> Self {
        ImuErrors {
            gyr: SensorErrors::mems_gyroscope(),
            acc: SensorErrors::mems_accelerometer(),
            mag: SensorErrors::mems_magnetometer(),
            ..Self::ideal()
        }
    }

    /// Number of values in [`ImuErrors::from_flat`] before the disturbances.
    pub const FLAT: usize = 3 * SensorErrors::FLAT + 14;

    /// From the flat layout `gyr acc mag (each SensorErrors::FLAT) hard_iron(3) soft_iron(9)
    /// drop_probability jitter` and disturbance rows `start stop field(3)`; checks every value.
    pub fn from_flat(v: &[f64], disturbances: &[[f64; 5]]) -> Result<Self> {
        if v.len() != Self::FLAT {
            return Err(Error::Value {
                arg: "errors",
                msg: format!("expected {} values, got {}.", Self::FLAT, v.len()),
            });
        }
        let s = SensorErrors::FLAT;
        let o = 3 * s;
        let mut soft = [0.0; 9];
        soft.copy_from_slice(&v[o + 3..o + 12]);
        let e = ImuErrors {
            gyr: SensorErrors::from_flat(&v[..s]),
            acc: SensorErrors::from_flat(&v[s..2 * s]),
            mag: SensorErrors::from_flat(&v[2 * s..o]),
            hard_iron: [v[o], v[o + 1], v[o + 2]],
            soft_iron: soft,
            disturbances: disturbances
                .iter()
                .map(|d| Disturbance { start: d[0], stop: d[1], field: [d[2], d[3], d[4]] })
                .collect(),
            drop_probability: v[o + 12],
            jitter: v[o + 13],
        };
        e.check()?;
        Ok(e)
    }

    /// Checks every setting.
    pub fn check(&self) -> Result<()> {
        self.gyr.check("errors.gyr")?;
        self.acc.check("errors.acc")?;
        self.mag.check("errors.mag")?;
        if !self.hard_iron.iter().chain(&self.soft_iron).all(|x| x.is_finite()) {
            return Err(Error::Value {
                arg: "errors",
                msg: "`hard_iron` and `soft_iron` must be finite.".into(),
            });
        }
        if !(0.0..=1.0).contains(&self.drop_probability) {
            return Err(Error::Value {
                arg: "errors",
                msg: format!("`drop_probability` must be in [0, 1], got {}.", self.drop_probability),
            });
        }
        if !(self.jitter.is_finite() && self.jitter >= 0.0) {
            return Err(Error::Value {
                arg: "errors",
                msg: format!("`jitter` must be ≥ 0, got {}.", self.jitter),
            });
        }
        for d in &self.disturbances {
            if !(d.start.is_finite() && d.stop.is_finite() && d.field.iter().all(|x| x.is_finite())) {
                return Err(Error::Value {
                    arg: "errors",
                    msg: "magnetic disturbances must have finite start, stop and field.".into(),
                });
            }
        }
        Ok(())
    }
}

/// What was drawn for one triad: the truth of each error term.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorTruth {
    /// Constant bias (fixed + drawn turn-on), unit.
    pub bias: Vec3,
    /// Bias drift (Gauss–Markov + random walk) per sample, unit; empty when there is none.
    pub drift: Vec<Vec3>,
    /// Scale-factor error (fixed + drawn), fraction.
    pub scale: Vec3,
    /// Off-diagonal coupling (fixed + drawn), row-major.
    pub misalignment: Mat3,
    /// The gain matrix `I + diag(scale) + misalignment`.
    pub matrix: Mat3,
}

/// Stream identifiers: one per sensor and term.
const TURN_ON: u64 = 1;
const SCALE: u64 = 2;
const MISALIGN: u64 = 3;
const MARKOV: u64 = 4;
const WALK: u64 = 5;
const NOISE: u64 = 6;

/// Applies the error chain (steps 1–5 of the module docs) of `e` to the triad samples `x`, in place.
pub fn corrupt(x: &mut [Vec3], e: &SensorErrors, rate: f64, seed: u64, sensor: u64) -> SensorTruth {
    let rng = |term: u64| Rng::stream(seed, sensor * 16 + term);
    let dt = 1.0 / rate;

    let mut r = rng(TURN_ON);
    let bias: Vec3 = std::array::from_fn(|i| e.bias[i] + e.bias_sd * r.normal());
    let mut r = rng(SCALE);
    let scale: Vec3 = std::array::from_fn(|i| e.scale[i] + e.scale_sd * r.normal());
    let mut r = rng(MISALIGN);
    let mut mis = e.misalignment;
    for (k, m) in mis.iter_mut().enumerate() {
        if k % 4 != 0 {
            *m += e.misalignment_sd * r.normal();
        }
    }
    let mut m = mis;
    for i in 0..3 {
        m[4 * i] = 1.0 + scale[i];
    }

    // 1. bandwidth
    if e.bandwidth.is_finite() && !x.is_empty() {
        let a = 1.0 - (-2.0 * std::f64::consts::PI * e.bandwidth * dt).exp();
        let mut y = x[0];
        for v in x.iter_mut() {
            for j in 0..3 {
                y[j] += a * (v[j] - y[j]);
            }
            *v = y;
        }
    }

    // 3. drift series, only when there is one.
    let mut drift = Vec::new();
    if e.bias_instability > 0.0 || e.random_walk > 0.0 {
        drift.reserve_exact(x.len());
        let phi = if e.bias_instability > 0.0 { (-dt / e.bias_tau).exp() } else { 0.0 };
        let drive = e.bias_instability * (1.0 - phi * phi).sqrt();
        let step = e.random_walk * dt.sqrt();
        let mut gm_rng = rng(MARKOV);
        let mut rw_rng = rng(WALK);
        let mut gm: Vec3 = std::array::from_fn(|_| e.bias_instability * gm_rng.normal());
        let mut rw = [0.0; 3];
        for _ in 0..x.len() {
            drift.push([gm[0] + rw[0], gm[1] + rw[1], gm[2] + rw[2]]);
            for j in 0..3 {
                gm[j] = phi * gm[j] + drive * gm_rng.normal();
                rw[j] += step * rw_rng.normal();
            }
        }
    }

    let sigma = e.noise_density * rate.sqrt();
    let mut noise = rng(NOISE);
    let quantise = e.resolution > 0.0;
    for (k, v) in x.iter_mut().enumerate() {
        let d = drift.get(k).copied().unwrap_or([0.0; 3]);
        let n = if sigma > 0.0 { noise.normal3() } else { [0.0; 3] };
        let u = *v;
        for i in 0..3 {
            // 2. gain, 3. bias, 4. noise
            let mut y =
                m[3 * i] * u[0] + m[3 * i + 1] * u[1] + m[3 * i + 2] * u[2] + bias[i] + d[i] + sigma * n[i];
            // 5. quantisation, then saturation (so a clipped value is exactly ±range)
            if quantise {
                y = (y / e.resolution).round() * e.resolution;
            }
            v[i] = y.clamp(-e.range, e.range);
        }
    }
    SensorTruth { bias, drift, scale, misalignment: mis, matrix: m }
}
