//! The quaternion complementary filter: the seed's eq. 15 (low-pass the accelerometer's
//! attitude, high-pass the gyroscope's) done on quaternions, in the structure of VQF
//! (D. Laidig, T. Seel, "VQF: Highly accurate IMU orientation estimation with bias estimation
//! and magnetic disturbance rejection", Information Fusion 91, 2023).
//!
//! The orientation is factored as `q = Rz(δ) ⊗ q_acc ⊗ q_gyr`:
//! * `q_gyr` integrates the bias-corrected gyroscope (strapdown, exact exponential) into an
//!   almost-inertial frame `I` that drifts only slowly;
//! * the accelerometer, rotated into `I`, is low-pass filtered there (two first-order stages of
//!   `tau_acc/2` by default: linear accelerations average out, the rotation is already
//!   removed), and `q_acc` is the smallest rotation that makes the filtered specific force
//!   vertical — so the tilt follows the accelerometer with mean delay `tau_acc` at any rate;
//! * `δ`, a rotation about the vertical only, follows the magnetometer's horizontal direction
//!   with time constant `tau_mag`: the magnetometer never changes the tilt.
//!
//! Robustness (each switchable, reported per sample): rest detection (gyroscope and
//! accelerometer close to their low-pass values for `rest_min_t`), gyroscope-bias estimation at
//! rest (low-pass of the gyroscope) and, optionally, in motion (an integral term on the tilt
//! correction, which a bias of the horizontal axes produces; off by default), acceleration gating (`| |a| − g | > acc_gate`),
//! and magnetic-disturbance rejection (field norm or dip departing from a learned reference;
//! a new homogeneous field is adopted after `mag_new_time` of consistent readings in motion).

use super::rest::{RestDetector, RestThresholds};
use super::{
    ACC_REJECTED, Filter, GYR_MISSING, MAG_REJECTED, REST, Settings, bad, dip, exp_step, gain, initial,
    mul_renorm, state_len, unknown,
};
use crate::error::Result;
use crate::fastmath;
use crate::orientation::tilt_quat;
use crate::rotation::quaternion::rotate_vec;
use nalgebra::{Quaternion, Vector3};

const DEG: f64 = std::f64::consts::PI / 180.0;

/// Settings of [`Complementary`]; every time constant is in seconds, so behaviour does not
/// depend on the sampling rate.
#[derive(Clone, Debug, PartialEq)]
pub struct ComplementarySettings {
    /// Tilt time constant (s), default 3. The seed's ~0.05 Hz crossover is `1/(2π·0.05)` ≈ 3.2 s.
    pub tau_acc: f64,
    /// Heading time constant (s), default 9.
    pub tau_mag: f64,
    /// Order of the accelerometer low-pass in the inertial frame: 1, or 2 (two first-order
    /// stages of `tau_acc/2`, the same mean delay `tau_acc` but −40 dB/decade against linear
    /// accelerations). Default 2.
    pub acc_lp_order: f64,
    /// Rest detection on (1) or off (0), default 1.
    pub rest_detection: f64,
    /// Gyroscope deviation from its low-pass value tolerated at rest (rad/s), default 2°/s.
    pub rest_th_gyr: f64,
    /// Accelerometer deviation from its low-pass value tolerated at rest (m/s²), default 0.5.
    pub rest_th_acc: f64,
    /// Time the thresholds must hold before rest is declared (s), default 1.5.
    pub rest_min_t: f64,
    /// Low-pass time constant of the rest detector (s), default 0.5.
    pub rest_tau: f64,
    /// Gyroscope-bias estimation on (1) or off (0), default 1.
    pub bias_estimation: f64,
    /// Time constant of the bias estimate at rest (s), default 2.
    pub tau_bias_rest: f64,
    /// Time constant of the bias estimate in motion (s, ≫ `tau_acc` for a damped loop), default ∞
    /// (off): linear accelerations leak into it, and on the BROAD trials it raised the error.
    pub tau_bias_motion: f64,
    /// Largest bias estimated, per axis (rad/s), default 2°/s.
    pub bias_clip: f64,
    /// Skip the tilt correction when `| |a| − g |` exceeds this (m/s²), default ∞ (off): the
    /// low-pass filter in the inertial frame already averages linear accelerations out.
    pub acc_gate: f64,
    /// Gravity (m/s²) for the gate, default 9.81.
    pub gravity: f64,
    /// Magnetic-disturbance rejection on (1) or off (0), default 1.
    pub mag_rejection: f64,
    /// Relative field-norm deviation that counts as a disturbance, default 0.1.
    pub mag_norm_th: f64,
    /// Dip-angle deviation that counts as a disturbance (rad), default 10°.
    pub mag_dip_th: f64,
    /// Low-pass time constant of the current field norm and dip (s), default 0.05.
    pub mag_current_tau: f64,
    /// Time constant with which the reference norm and dip are refined (s), default 20.
    pub mag_ref_tau: f64,
    /// Consistent disturbed readings in motion for this long become the new reference (s), default 20.
    pub mag_new_time: f64,
    /// Rotation rate that counts as motion for a new reference (rad/s), default 20°/s.
    pub mag_new_min_gyr: f64,
    /// Undisturbed time before the reference is refined (s), default 0.5.
    pub mag_min_undisturbed: f64,
    /// After this long (s) of rejection the field is used again with a slower gain, default 60.
    pub mag_max_rejection: f64,
    /// Factor by which `tau_mag` grows when the field is used despite a disturbance, default 2.
    pub mag_rejection_factor: f64,
}

impl Default for ComplementarySettings {
    fn default() -> Self {
        ComplementarySettings {
            tau_acc: 3.0,
            tau_mag: 9.0,
            acc_lp_order: 2.0,
            rest_detection: 1.0,
            rest_th_gyr: 2.0 * DEG,
            rest_th_acc: 0.5,
            rest_min_t: 1.5,
            rest_tau: 0.5,
            bias_estimation: 1.0,
            tau_bias_rest: 2.0,
            tau_bias_motion: f64::INFINITY,
            bias_clip: 2.0 * DEG,
            acc_gate: f64::INFINITY,
            gravity: 9.81,
            mag_rejection: 1.0,
            mag_norm_th: 0.1,
            mag_dip_th: 10.0 * DEG,
            mag_current_tau: 0.05,
            mag_ref_tau: 20.0,
            mag_new_time: 20.0,
            mag_new_min_gyr: 20.0 * DEG,
            mag_min_undisturbed: 0.5,
            mag_max_rejection: 60.0,
            mag_rejection_factor: 2.0,
        }
    }
}

const NAMES: &[&str] = &[
    "tau_acc",
    "tau_mag",
    "acc_lp_order",
    "rest_detection",
    "rest_th_gyr",
    "rest_th_acc",
    "rest_min_t",
    "rest_tau",
    "bias_estimation",
    "tau_bias_rest",
    "tau_bias_motion",
    "bias_clip",
    "acc_gate",
    "gravity",
    "mag_rejection",
    "mag_norm_th",
    "mag_dip_th",
    "mag_current_tau",
    "mag_ref_tau",
    "mag_new_time",
    "mag_new_min_gyr",
    "mag_min_undisturbed",
    "mag_max_rejection",
    "mag_rejection_factor",
];

impl Settings for ComplementarySettings {
    fn set(&mut self, name: &str, v: f64) -> Result<()> {
        let slot = match name {
            "tau_acc" => &mut self.tau_acc,
            "tau_mag" => &mut self.tau_mag,
            "acc_lp_order" => &mut self.acc_lp_order,
            "rest_detection" => &mut self.rest_detection,
            "rest_th_gyr" => &mut self.rest_th_gyr,
            "rest_th_acc" => &mut self.rest_th_acc,
            "rest_min_t" => &mut self.rest_min_t,
            "rest_tau" => &mut self.rest_tau,
            "bias_estimation" => &mut self.bias_estimation,
            "tau_bias_rest" => &mut self.tau_bias_rest,
            "tau_bias_motion" => &mut self.tau_bias_motion,
            "bias_clip" => &mut self.bias_clip,
            "acc_gate" => &mut self.acc_gate,
            "gravity" => &mut self.gravity,
            "mag_rejection" => &mut self.mag_rejection,
            "mag_norm_th" => &mut self.mag_norm_th,
            "mag_dip_th" => &mut self.mag_dip_th,
            "mag_current_tau" => &mut self.mag_current_tau,
            "mag_ref_tau" => &mut self.mag_ref_tau,
            "mag_new_time" => &mut self.mag_new_time,
            "mag_new_min_gyr" => &mut self.mag_new_min_gyr,
            "mag_min_undisturbed" => &mut self.mag_min_undisturbed,
            "mag_max_rejection" => &mut self.mag_max_rejection,
            "mag_rejection_factor" => &mut self.mag_rejection_factor,
            _ => return Err(unknown(name, NAMES)),
        };
        if v.is_nan() || v < 0.0 {
            return Err(bad(name, v, "a non-negative number"));
        }
        if name == "acc_lp_order" && v != 1.0 && v != 2.0 {
            return Err(bad(name, v, "1 or 2"));
        }
        if name == "mag_rejection_factor" && v < 1.0 {
            return Err(bad(name, v, "at least 1"));
        }
        *slot = v;
        Ok(())
    }
}

/// Per-dt coefficients, recomputed only when the sample spacing changes.
#[derive(Clone, Debug, Default)]
struct Gains {
    dt: f64,
    acc: f64,
    mag: f64,
    rest: f64,
    bias_rest: f64,
    current: f64,
    reference: f64,
}

/// The quaternion complementary filter (see the module docs).
#[derive(Clone, Debug)]
pub struct Complementary {
    /// The settings.
    pub settings: ComplementarySettings,
    gains: Gains,
    // --- state ---
    q_gyr: Quaternion<f64>,
    q_acc: Quaternion<f64>,
    /// `(cos δ/2, sin δ/2)`: the heading correction kept as a half-angle unit vector, so no
    /// trig call is needed to apply it (faster than storing δ; same maths).
    heading: [f64; 2],
    acc_lp: Vector3<f64>,
    /// First stage of the second-order low-pass.
    acc_lp1: Vector3<f64>,
    acc_lp_init: bool,
    bias: Vector3<f64>,
    rest: RestDetector,
    k_mag_init: f64,
    mag_ref: [f64; 2],
    mag_cur: [f64; 2],
    mag_cand: [f64; 2],
    /// The field's horizontal direction (unit) in the frame of `q_acc ⊗ q_gyr`, low-pass filtered.
    mag_lp: [f64; 2],
    mag_cand_t: f64,
    mag_undisturbed_t: f64,
    mag_reject_t: f64,
    initialised: bool,
    /// The output, `Rz(δ) ⊗ q_acc ⊗ q_gyr`, composed once per update (derived, not state).
    q: Quaternion<f64>,
}

const STATE_LEN: usize = 41;

impl Complementary {
    /// A filter with the given settings, to be initialised from the first samples.
    pub fn new(settings: ComplementarySettings) -> Self {
        Complementary {
            settings,
            gains: Gains { dt: f64::NAN, ..Gains::default() },
            q_gyr: Quaternion::identity(),
            q_acc: Quaternion::identity(),
            heading: [1.0, 0.0],
            acc_lp: Vector3::zeros(),
            acc_lp1: Vector3::zeros(),
            acc_lp_init: false,
            bias: Vector3::zeros(),
            rest: RestDetector::default(),
            k_mag_init: 1.0,
            mag_ref: [0.0; 2],
            mag_cur: [0.0; 2],
            mag_cand: [0.0; 2],
            mag_lp: [0.0, 1.0],
            mag_cand_t: 0.0,
            mag_undisturbed_t: 0.0,
            mag_reject_t: 0.0,
            initialised: false,
            q: Quaternion::identity(),
        }
    }

    #[inline]
    fn gains_for(&mut self, dt: f64) {
        if self.gains.dt == dt {
            return;
        }
        let s = &self.settings;
        self.gains = Gains {
            dt,
            acc: gain(dt, if s.acc_lp_order == 2.0 { 0.5 * s.tau_acc } else { s.tau_acc }),
            mag: gain(dt, s.tau_mag),
            rest: gain(dt, s.rest_tau),
            bias_rest: gain(dt, s.tau_bias_rest),
            current: gain(dt, s.mag_current_tau),
            reference: gain(dt, s.mag_ref_tau),
        };
    }

    /// The orientation without the heading correction (`q_acc ⊗ q_gyr`).
    #[inline]
    fn q6(&self) -> Quaternion<f64> {
        self.q_acc * self.q_gyr
    }

    /// `Rz(δ) ⊗ q6`, written out (a rotation about z only).
    #[inline]
    fn with_heading(&self, q: &Quaternion<f64>) -> Quaternion<f64> {
        let [c, s] = self.heading;
        Quaternion::new(c * q.w - s * q.k, c * q.i - s * q.j, c * q.j + s * q.i, c * q.k + s * q.w)
    }

    fn rest_update(&mut self, gyr: &Vector3<f64>, acc: &Vector3<f64>, dt: f64) -> bool {
        let s = &self.settings;
        let th = RestThresholds {
            gyr: s.rest_th_gyr,
            acc: s.rest_th_acc,
            bias_clip: s.bias_clip,
            min_t: s.rest_min_t,
        };
        self.rest.update(gyr, acc, dt, self.gains.rest, &th)
    }

    /// Tilt correction; returns whether it was applied.
    fn acc_update(&mut self, acc: &Vector3<f64>, rest: bool) -> bool {
        let n2 = acc.norm_squared();
        if n2.is_nan() || n2 <= 0.0 {
            return false;
        }
        let s = &self.settings;
        if s.acc_gate.is_finite() && (n2.sqrt() - s.gravity).abs() > s.acc_gate {
            return false;
        }
        let a_i = rotate_vec(&self.q_gyr, acc);
        let first = !self.acc_lp_init;
        if first {
            self.acc_lp = a_i;
            self.acc_lp1 = a_i;
            self.acc_lp_init = true;
        } else if s.acc_lp_order == 2.0 {
            let k = self.gains.acc;
            self.acc_lp1 += (a_i - self.acc_lp1) * k;
            self.acc_lp += (self.acc_lp1 - self.acc_lp) * k;
        } else {
            self.acc_lp += (a_i - self.acc_lp) * self.gains.acc;
        }
        // q_acc is the smallest rotation making the filtered specific force vertical, computed
        // afresh from it (no recursion on q_acc: the filter's only long dependency chain is the
        // gyroscope integration; an incremental correction differs only about the vertical).
        let old = self.q_acc;
        self.q_acc = tilt_quat(&self.acc_lp);
        if s.bias_estimation != 0.0 && s.tau_bias_motion.is_finite() && !rest && !first {
            // A bias error b̃ turns I at R·b̃; the correction undoes its horizontal part, so its
            // rotation vector (2·imag for these small corrections), mapped back to the sensor
            // frame, is −b̃·dt (horizontal part): integrate it with time constant tau_bias_motion.
            let corr = self.q_acc * old.conjugate();
            let corr = if corr.w < 0.0 { -corr } else { corr };
            let e = rotate_vec(&self.q6().conjugate(), &(corr.imag() * 2.0));
            let clip = s.bias_clip;
            self.bias -= e / s.tau_bias_motion.max(1e-9);
            self.bias = self.bias.map(|b| b.clamp(-clip, clip));
        }
        true
    }

    /// Heading correction; returns whether it was applied.
    fn mag_update(&mut self, q6: &Quaternion<f64>, gyr: &Vector3<f64>, mag: &Vector3<f64>, dt: f64) -> bool {
        let m = rotate_vec(q6, mag);
        let h = (m.x * m.x + m.y * m.y).sqrt();
        let norm = (h * h + m.z * m.z).sqrt();
        if h.is_nan() || h <= 0.0 {
            // No horizontal part: no heading information.
            return false;
        }
        let s = &self.settings;
        let (norm_th, dip_th, min_undisturbed, factor) =
            (s.mag_norm_th, s.mag_dip_th, s.mag_min_undisturbed, s.mag_rejection_factor);
        let (new_min_gyr, new_time, max_rejection, tau_mag) =
            (s.mag_new_min_gyr, s.mag_new_time, s.mag_max_rejection, s.tau_mag);
        let mut k = self.gains.mag;
        if s.mag_rejection != 0.0 {
            let cur = [norm, fastmath::atan2(m.z, h)];
            if self.mag_ref[0] == 0.0 {
                // The first field seen is the reference until refined or replaced.
                self.mag_ref = cur;
                self.mag_cur = cur;
                self.mag_cand = cur;
            }
            let kc = self.gains.current;
            self.mag_cur[0] += (cur[0] - self.mag_cur[0]) * kc;
            self.mag_cur[1] += (cur[1] - self.mag_cur[1]) * kc;
            let close = |a: [f64; 2], b: [f64; 2]| {
                (a[0] - b[0]).abs() < norm_th * b[0] && (a[1] - b[1]).abs() < dip_th
            };
            let kr = self.gains.reference;
            let mut undisturbed = close(self.mag_cur, self.mag_ref);
            if undisturbed {
                self.mag_undisturbed_t += dt;
                self.mag_reject_t = (self.mag_reject_t - factor * dt).max(0.0);
                if self.mag_undisturbed_t >= min_undisturbed {
                    self.mag_ref[0] += (self.mag_cur[0] - self.mag_ref[0]) * kr;
                    self.mag_ref[1] += (self.mag_cur[1] - self.mag_ref[1]) * kr;
                }
                self.mag_cand = self.mag_cur;
                self.mag_cand_t = 0.0;
            } else {
                self.mag_undisturbed_t = 0.0;
                self.mag_reject_t += dt;
                if close(self.mag_cur, self.mag_cand) {
                    self.mag_cand[0] += (self.mag_cur[0] - self.mag_cand[0]) * kr;
                    self.mag_cand[1] += (self.mag_cur[1] - self.mag_cand[1]) * kr;
                    if gyr.norm_squared() >= new_min_gyr * new_min_gyr {
                        self.mag_cand_t += dt;
                    }
                } else {
                    self.mag_cand = self.mag_cur;
                    self.mag_cand_t = 0.0;
                }
                if self.mag_cand_t >= new_time {
                    // A new homogeneous field: adopt it.
                    self.mag_ref = self.mag_cand;
                    self.mag_reject_t = 0.0;
                    undisturbed = true;
                }
            }
            if !undisturbed {
                if self.mag_reject_t <= max_rejection {
                    return false;
                }
                // Disturbed for too long: trust the gyroscope less than forever, but slowly.
                k = gain(dt, tau_mag * factor);
            }
        }
        if self.k_mag_init > 0.0 {
            // Averages the first heading readings, then hands over to tau_mag.
            k = k.max(self.k_mag_init);
            self.k_mag_init /= self.k_mag_init + 1.0;
            if self.k_mag_init < self.gains.mag {
                self.k_mag_init = 0.0;
            }
        }
        // The field's horizontal direction is low-pass filtered as a unit vector in the frame of
        // q6, and δ turns it to north: to first order the same as δ += k·(angle error), but with
        // no trig on the recursion (renormalised as in `renorm`: one Newton step near unit).
        let (ux, uy) = (m.x / h, m.y / h);
        let v = [self.mag_lp[0] + (ux - self.mag_lp[0]) * k, self.mag_lp[1] + (uy - self.mag_lp[1]) * k];
        let n2 = v[0] * v[0] + v[1] * v[1];
        let sc = if (n2 - 1.0).abs() < 1e-6 { 1.5 - 0.5 * n2 } else { 1.0 / n2.sqrt() };
        let v = [v[0] * sc, v[1] * sc];
        self.mag_lp = v;
        // δ = atan2(v_x, v_y); its half-angle vector (cos δ/2, sin δ/2) ∝ (|v| + v_y, v_x).
        let r = (v[0] * v[0] + v[1] * v[1]).sqrt();
        let c = r + v[1];
        if c > 1e-12 * r {
            let n = 1.0 / (c * c + v[0] * v[0]).sqrt();
            self.heading = [c * n, v[0] * n];
        } else if r > 0.0 {
            self.heading = [0.0, 1.0];
        }
        true
    }
}

impl Default for Complementary {
    fn default() -> Self {
        Complementary::new(ComplementarySettings::default())
    }
}

impl Filter for Complementary {
    const BLOCK_INPUTS: bool = true;

    fn update(&mut self, gyr: &Vector3<f64>, acc: &Vector3<f64>, mag: Option<&Vector3<f64>>, dt: f64) -> u8 {
        let gyr_ok = gyr.iter().all(|x| x.is_finite());
        let acc_ok = acc.iter().all(|x| x.is_finite());
        let mag = mag.filter(|m| m.iter().all(|x| x.is_finite()));
        self.gains_for(dt);
        if !self.initialised {
            let Some((q, with_mag)) = initial(acc, mag) else {
                // Nothing to start from yet: hold the identity (or q0).
                return if gyr_ok {
                    ACC_REJECTED | MAG_REJECTED
                } else {
                    GYR_MISSING | ACC_REJECTED | MAG_REJECTED
                };
            };
            self.q_gyr = q;
            self.q_acc = Quaternion::identity();
            self.heading = [1.0, 0.0];
            self.mag_lp = [0.0, 1.0];
            self.acc_lp = rotate_vec(&q, acc);
            self.acc_lp1 = self.acc_lp;
            self.acc_lp_init = true;
            self.k_mag_init = if with_mag { 0.5 } else { 1.0 };
            self.initialised = true;
            self.q = q;
            if let Some(m) = mag {
                let mr = rotate_vec(&q, m);
                self.mag_ref = [mr.norm(), dip(&mr)];
                self.mag_cur = self.mag_ref;
                self.mag_cand = self.mag_ref;
            }
            return if mag.is_some() { 0 } else { MAG_REJECTED };
        }
        if !gyr_ok {
            return GYR_MISSING;
        }
        let mut flags = 0;
        let w = gyr - self.bias;
        self.q_gyr = mul_renorm(self.q_gyr, exp_step(&(w * dt)));
        let rest = acc_ok && self.settings.rest_detection != 0.0 && self.rest_update(gyr, acc, dt);
        if rest {
            flags |= REST;
            if self.settings.bias_estimation != 0.0 {
                let clip = self.settings.bias_clip;
                self.bias += (self.rest.gyr_lp - self.bias) * self.gains.bias_rest;
                self.bias = self.bias.map(|b| b.clamp(-clip, clip));
            }
        }
        if !(acc_ok && self.acc_update(acc, rest)) {
            flags |= ACC_REJECTED;
        }
        let q6 = self.q6();
        match mag {
            Some(m) if self.mag_update(&q6, gyr, m, dt) => {}
            _ => flags |= MAG_REJECTED,
        }
        self.q = self.with_heading(&q6);
        flags
    }

    fn quat(&self) -> Quaternion<f64> {
        self.q
    }

    fn bias(&self) -> Vector3<f64> {
        self.bias
    }

    fn set_orientation(&mut self, q: &Quaternion<f64>) {
        self.q_gyr = *q;
        self.q_acc = Quaternion::identity();
        self.heading = [1.0, 0.0];
        self.mag_lp = [0.0, 1.0];
        // Trust q0: the filtered specific force starts vertical and the first readings only
        // pull it with the filter's own time constants.
        self.acc_lp = Vector3::new(0.0, 0.0, self.settings.gravity);
        self.acc_lp1 = self.acc_lp;
        self.acc_lp_init = true;
        self.k_mag_init = 0.0;
        self.initialised = true;
        self.q = *q;
    }

    fn state(&self) -> Vec<f64> {
        let b = |x: bool| f64::from(u8::from(x));
        let mut s = Vec::with_capacity(STATE_LEN);
        s.extend_from_slice(&[self.q_gyr.w, self.q_gyr.i, self.q_gyr.j, self.q_gyr.k]);
        s.extend_from_slice(&[self.q_acc.w, self.q_acc.i, self.q_acc.j, self.q_acc.k]);
        s.extend_from_slice(&self.heading);
        s.extend_from_slice(self.acc_lp.as_slice());
        s.push(b(self.acc_lp_init));
        s.extend_from_slice(self.bias.as_slice());
        s.extend_from_slice(self.rest.gyr_lp.as_slice());
        s.extend_from_slice(self.rest.acc_lp.as_slice());
        s.push(b(self.rest.init));
        s.push(self.rest.t);
        s.push(self.k_mag_init);
        s.extend_from_slice(&self.mag_ref);
        s.extend_from_slice(&self.mag_cur);
        s.extend_from_slice(&self.mag_cand);
        s.extend_from_slice(&[self.mag_cand_t, self.mag_undisturbed_t, self.mag_reject_t]);
        s.push(b(self.initialised));
        s.extend_from_slice(self.acc_lp1.as_slice());
        s.extend_from_slice(&self.mag_lp);
        debug_assert_eq!(s.len(), STATE_LEN);
        s
    }

    fn set_state(&mut self, s: &[f64]) -> Result<()> {
        state_len(s, STATE_LEN)?;
        // Same order as `state`.
        let mut it = s.iter().copied();
        let mut next = || it.next().unwrap_or(0.0);
        let v3 = |next: &mut dyn FnMut() -> f64| Vector3::new(next(), next(), next());
        self.q_gyr = Quaternion::new(next(), next(), next(), next());
        self.q_acc = Quaternion::new(next(), next(), next(), next());
        self.heading = [next(), next()];
        self.acc_lp = v3(&mut next);
        self.acc_lp_init = next() != 0.0;
        self.bias = v3(&mut next);
        self.rest.gyr_lp = v3(&mut next);
        self.rest.acc_lp = v3(&mut next);
        self.rest.init = next() != 0.0;
        self.rest.t = next();
        self.k_mag_init = next();
        self.mag_ref = [next(), next()];
        self.mag_cur = [next(), next()];
        self.mag_cand = [next(), next()];
        self.mag_cand_t = next();
        self.mag_undisturbed_t = next();
        self.mag_reject_t = next();
        self.initialised = next() != 0.0;
        self.acc_lp1 = v3(&mut next);
        self.mag_lp = [next(), next()];
        self.q = self.with_heading(&self.q6());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_round_trips() {
        let mut f = Complementary::default();
        let (g, a, m) =
            (Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.5, 0.2, 9.7), Vector3::new(3.0, 20.0, -40.0));
        for _ in 0..500 {
            f.update(&g, &a, Some(&m), 0.01);
        }
        let s = f.state();
        assert_eq!(s.len(), STATE_LEN);
        let mut h = Complementary::default();
        h.set_state(&s).unwrap();
        assert_eq!(h.state(), s);
        assert_eq!(f.update(&g, &a, Some(&m), 0.01), h.update(&g, &a, Some(&m), 0.01));
        assert_eq!(f.quat(), h.quat());
    }
}
