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
//!   (low-pass filtered as a unit vector in the frame of `q_acc ⊗ q_gyr`) with time constant
//!   `tau_mag`: the magnetometer never changes the tilt.
//!
//! Only the gyroscope integration and the low-pass filters are recursions; `q_acc` and `δ` are
//! computed afresh from the filtered values each sample, so a recording is processed in blocks
//! whose per-sample rotations run as independent work between the recursions.
//!
//! Robustness (each switchable, reported per sample): rest detection (gyroscope and
//! accelerometer close to their low-pass values for `rest_min_t`), gyroscope-bias estimation at
//! rest (low-pass of the gyroscope) and, optionally, in motion (an integral term on the tilt
//! correction, which a bias of the horizontal axes produces; off by default), acceleration gating (`| |a| − g | > acc_gate`),
//! and magnetic-disturbance rejection (field norm or dip departing from a learned reference;
//! a new homogeneous field is adopted after `mag_new_time` of consistent readings in motion).

use super::lanes::{self, LaneKernel, M, V, splat};
use super::rest::{RestDetector, RestThresholds};
use super::settings::{
    Settings, any, at_least_one, non_negative, off_or_non_negative, off_or_positive, positive,
};
use super::state::{checked, unit_state};
use super::{
    ACC_REJECTED, Dt, EXP_SMALL, FieldTolerance, Filter, GYR_MISSING, Job, MAG_REJECTED, Output, REST, big,
    exp_small, field_parts, gain, initial, low_pass, prefetch_rows, push, renorm,
};
use crate::error::Result;
use crate::fastmath;
use crate::orientation::{Frame, tilt_quat};
use crate::rotation::quaternion::{Quat, Vec3, exp_rotvec, rotate_vec, row};
use nalgebra::{Quaternion, Vector3};

const DEG: f64 = std::f64::consts::PI / 180.0;

crate::settings! {
    /// Settings of [`Complementary`]; every time constant is in seconds, so behaviour does not
    /// depend on the sampling rate.
    ComplementarySettings {
        /// Tilt time constant (s), default 3. The seed's ~0.05 Hz crossover is `1/(2π·0.05)` ≈ 3.2 s.
        tau_acc: f64 = 3.0, non_negative;
        /// Heading time constant (s), default 9.
        tau_mag: f64 = 9.0, non_negative;
        /// Order of the accelerometer low-pass in the inertial frame: 1, or 2 (two first-order
        /// stages of `tau_acc/2`, the same mean delay `tau_acc` but −40 dB/decade against linear
        /// accelerations). Default 2.
        acc_lp_order: usize = 2, |v: &usize| if *v == 1 || *v == 2 { Ok(()) } else { Err("1 or 2") };
        /// Rest detection, default on.
        rest_detection: bool = true, any;
        /// Gyroscope deviation from its low-pass value tolerated at rest (rad/s), default 2°/s.
        rest_th_gyr: f64 = 2.0 * DEG, non_negative;
        /// Accelerometer deviation from its low-pass value tolerated at rest (m/s²), default 0.5.
        rest_th_acc: f64 = 0.5, non_negative;
        /// Time the thresholds must hold before rest is declared (s), default 1.5.
        rest_min_t: f64 = 1.5, non_negative;
        /// Low-pass time constant of the rest detector (s), default 0.5.
        tau_rest: f64 = 0.5, non_negative;
        /// Gyroscope-bias estimation, default on.
        bias_estimation: bool = true, any;
        /// Time constant of the bias estimate at rest (s), default 2.
        tau_bias_rest: f64 = 2.0, non_negative;
        /// Time constant of the bias estimate in motion (s, ≫ `tau_acc` for a damped loop), or
        /// `None`, the default: off (linear accelerations leak into it, and on the BROAD trials
        /// it raised the error).
        tau_bias_motion: Option<f64> = None, off_or_positive;
        /// Largest bias estimated, per axis (rad/s), default 2°/s.
        bias_clip: f64 = 2.0 * DEG, non_negative;
        /// Skip the tilt correction when `| |a| − g |` exceeds this (m/s²), or `None`, the
        /// default: off (the low-pass filter in the inertial frame already averages linear
        /// accelerations out).
        acc_gate: Option<f64> = None, off_or_non_negative;
        /// Gravity (m/s²) for the gate, default 9.81.
        gravity: f64 = 9.81, positive;
        /// Magnetic-disturbance rejection, default on.
        mag_rejection: bool = true, any;
        /// Relative field-norm deviation that counts as a disturbance, default 0.1.
        mag_norm_th: f64 = 0.1, non_negative;
        /// Dip-angle deviation that counts as a disturbance (rad), default 10°.
        mag_dip_th: f64 = 10.0 * DEG, non_negative;
        /// Low-pass time constant of the current field (its horizontal and vertical parts, whose
        /// norm and dip are compared with the reference) (s), default 0.05.
        tau_mag_current: f64 = 0.05, non_negative;
        /// Time constant with which the reference field is refined (s), default 20.
        tau_mag_ref: f64 = 20.0, non_negative;
        /// Consistent disturbed readings in motion for this long become the new reference (s), default 20.
        mag_new_time: f64 = 20.0, non_negative;
        /// Rotation rate that counts as motion for a new reference (rad/s), default 20°/s.
        mag_new_min_gyr: f64 = 20.0 * DEG, non_negative;
        /// Undisturbed time before the reference is refined (s), default 0.5.
        mag_min_undisturbed: f64 = 0.5, non_negative;
        /// After this long (s) of rejection the field is used again with a slower gain, default 60.
        mag_max_rejection: f64 = 60.0, non_negative;
        /// Factor by which `tau_mag` grows when the field is used despite a disturbance, default 2.
        mag_rejection_factor: f64 = 2.0, at_least_one;
        /// With `mag_rejection`: while the field's horizontal direction, low-pass filtered with
        /// `tau_mag_gate`, disagrees with the current heading by more than this (rad), readings
        /// are rejected whatever their norm and dip (an innovation gate), or `None`: off.
        /// Default 20°. It acts once `tau_mag` s of readings have set the heading.
        mag_heading_gate: Option<f64> = Some(20.0 * DEG), off_or_non_negative;
        /// Time constant of the direction the gate compares (s), default 1: a field that turns
        /// and stays turned is gated; readings scattered about the heading (an offset turning
        /// with the sensor) average out and are used.
        tau_mag_gate: f64 = 1.0, non_negative;
        /// How fast the gate widens while readings are rejected: the heading drift of a
        /// gyroscope whose bias has been estimated at rest (rad/s), default 0.1°/s (before the
        /// first rest, with `bias_estimation`, it widens at `bias_clip`); it narrows
        /// `mag_rejection_factor` times as fast while readings inside it are used.
        mag_gate_drift: f64 = 0.1 * DEG, non_negative;
        /// And a share of the rotation rate (scale-factor errors of rotations in one sense),
        /// default 0: rotations back and forth cancel theirs.
        mag_gate_rate: f64 = 0.0, non_negative;
    }
}

/// Per-dt coefficients, recomputed only when the sample spacing changes.
#[derive(Clone, Copy, Debug, Default)]
struct Gains {
    dt: f64,
    acc: f64,
    mag: f64,
    /// Heading gain while a long disturbance is used anyway (`tau_mag · mag_rejection_factor`).
    mag_slow: f64,
    rest: f64,
    bias_rest: f64,
    current: f64,
    reference: f64,
    /// See [`gate_cos2`].
    gate_cos2: f64,
    gate: f64,
}

/// The quaternion complementary filter (see the module docs).
///
/// `q_acc` and `δ` are not state of their own: they are functions of the filtered specific
/// force and field direction ([`tilt_quat`], [`half_heading`]).
#[derive(Clone, Debug)]
pub struct Complementary {
    settings: ComplementarySettings,
    gains: Gains,
    // --- state ---
    q_gyr: Quaternion<f64>,
    /// Steps since `q_gyr` was last renormalised.
    steps: f64,
    /// The specific force in the frame I, low-pass filtered (second stage).
    acc_lp: Vector3<f64>,
    /// First stage of the second-order low-pass.
    acc_lp1: Vector3<f64>,
    bias: Vector3<f64>,
    rest: RestDetector,
    k_mag_init: f64,
    mag_ref: [f64; 2],
    mag_cur: [f64; 2],
    mag_cand: [f64; 2],
    mag_cand_t: f64,
    mag_undisturbed_t: f64,
    mag_reject_t: f64,
    /// How far the heading gate has widened (rad).
    mag_gate_slack: f64,
    /// The field's horizontal direction in the frame of q6, low-pass filtered with `tau_mag_gate`.
    mag_gate_lp: [f64; 2],
    /// Time of readings used, up to `tau_mag` (s): the gate acts from then on.
    mag_used_t: f64,
    /// The field's horizontal unit direction in the frame of `q_acc ⊗ q_gyr`, low-pass filtered
    /// (its length drops below 1 where directions vary; only its direction is used).
    mag_lp: [f64; 2],
    initialised: bool,
    /// Whether the bias has been estimated at rest (until then the heading gate widens at
    /// `bias_clip`).
    rested: bool,
}

crate::state! {
    /// The state of a [`Complementary`] filter (see the module docs for the quantities).
    ComplementaryState {
        /// `q_gyr`: the integrated, bias-corrected gyroscope (sensor → I).
        q_gyr: Quaternion<f64>,
        /// The specific force in I, low-pass filtered (second stage), m/s².
        acc_lp: Vector3<f64>,
        /// First stage of the second-order low-pass, m/s².
        acc_lp1: Vector3<f64>,
        /// The gyroscope-bias estimate, rad/s.
        bias: Vector3<f64>,
        /// The rest detector.
        rest: RestDetector,
        /// Heading gain factor of the first field readings (1 before any, 0.5 after the first).
        k_mag_init: f64,
        /// The reference field's (horizontal, vertical) parts.
        mag_ref: [f64; 2],
        /// The current field's (horizontal, vertical) parts, low-pass filtered.
        mag_cur: [f64; 2],
        /// A candidate new reference field.
        mag_cand: [f64; 2],
        /// How long the candidate has been consistent in motion, s.
        mag_cand_t: f64,
        /// How long the field has been undisturbed, s.
        mag_undisturbed_t: f64,
        /// How long the field has been rejected, s.
        mag_reject_t: f64,
        /// How far the heading gate has widened, rad.
        mag_gate_slack: f64,
        /// The field's horizontal direction in the frame of q6, low-pass filtered for the gate.
        mag_gate_lp: [f64; 2],
        /// Time of readings used, up to `tau_mag`, s.
        mag_used_t: f64,
        /// The field's horizontal unit direction in the frame of `q_acc ⊗ q_gyr`, low-pass filtered.
        mag_lp: [f64; 2],
        /// Whether the filter was initialised (from the first samples or an orientation).
        initialised: bool,
        /// Whether the bias has been estimated at rest.
        rested: bool,
        /// Steps since `q_gyr` was last renormalised.
        steps: f64,
    }
}

/// `c·|c|` for `c = cos(mag_heading_gate)` (−1 without a gate: nothing is beyond it).
fn gate_cos2(gate: Option<f64>) -> f64 {
    let c = gate.map_or(-1.0, |g| g.min(std::f64::consts::PI).cos());
    c * c.abs()
}

/// `(cos δ/2, sin δ/2)` of the heading correction `δ = atan2(v_x, v_y)` that turns the field
/// direction `v` to north: the half-angle vector is `∝ (|v| + v_y, v_x)` (no trig call).
#[inline(always)]
fn half_heading(v: [f64; 2]) -> [f64; 2] {
    let r = (v[0] * v[0] + v[1] * v[1]).sqrt();
    let c = r + v[1];
    let n = 1.0 / (c * c + v[0] * v[0]).sqrt();
    if c > 1e-12 * r { [c * n, v[0] * n] } else { [0.0, 1.0] }
}

/// `Rz(δ) ⊗ q` for the half-angle vector `h` of `δ`, written out (a rotation about z only).
#[inline(always)]
fn with_heading(h: [f64; 2], q: &Quaternion<f64>) -> Quaternion<f64> {
    let [c, s] = h;
    Quaternion::new(c * q.w - s * q.k, c * q.i - s * q.j, c * q.j + s * q.i, c * q.k + s * q.w)
}

/// Samples per block in [`Complementary::run_rows`]: enough for the per-sample work that does
/// not depend on the previous sample to vectorise, few enough to stay in L1.
const BLOCK: usize = 32;

/// Input finiteness bits of a sample in a [`Block`].
const GYR_OK: u8 = 1;
const ACC_OK: u8 = 2;
const MAG_OK: u8 = 4;

/// One block of `B` samples, structure of arrays (component-major, so that loops over the
/// samples vectorise), with the intermediate results of each pass.
struct Block<const B: usize> {
    gyr: [[f64; B]; 3],
    acc: [[f64; B]; 3],
    mag: [[f64; B]; 3],
    dt: [f64; B],
    gains: [Gains; B],
    ok: [u8; B],
    /// Whether the accelerometer reading is used (see pass 4 of `process`).
    use_acc: [bool; B],
    flags: [u8; B],
    /// Rotation vector of each gyroscope step, and its quaternion.
    rotvec: [[f64; B]; 3],
    step: [[f64; B]; 4],
    /// The bias estimate, as output rows.
    bias: [Vec3; B],
    q_gyr: [[f64; B]; 4],
    /// The specific force in I, then its low-pass value.
    acc_i: [[f64; B]; 3],
    /// `q_acc ⊗ q_gyr`, then the output.
    q6: [[f64; B]; 4],
    /// Field: horizontal unit direction (x, y), horizontal and vertical parts.
    field: [[f64; B]; 4],
    mag_lp: [[f64; B]; 2],
    /// The output rows.
    quat: [Quat; B],
}

impl<const B: usize> Block<B> {
    fn new() -> Self {
        Block {
            gyr: [[0.0; B]; 3],
            acc: [[0.0; B]; 3],
            mag: [[0.0; B]; 3],
            dt: [0.0; B],
            gains: [Gains::default(); B],
            ok: [0; B],
            use_acc: [false; B],
            flags: [0; B],
            rotvec: [[0.0; B]; 3],
            step: [[0.0; B]; 4],
            bias: [[0.0; 3]; B],
            q_gyr: [[0.0; B]; 4],
            acc_i: [[0.0; B]; 3],
            q6: [[0.0; B]; 4],
            field: [[0.0; B]; 4],
            mag_lp: [[0.0; B]; 2],
            quat: [[0.0; 4]; B],
        }
    }
}

/// Copies rows into a block's columns and sets `bit` in `ok` for the rows whose values are all
/// finite (past the rows, for whatever the columns hold: those samples are not used); returns
/// whether a row holds an infinite value. The check runs over the columns, where it vectorises;
/// only a block with a non-finite value is searched for infinities.
#[inline(always)]
fn load<const B: usize>(rows: &[Vec3], cols: &mut [[f64; B]; 3], ok: &mut [u8; B], bit: u8) -> bool {
    for (k, r) in rows.iter().enumerate() {
        for c in 0..3 {
            cols[c][k] = r[c];
        }
    }
    let mut all = true;
    for k in 0..B {
        let finite = cols[0][k].is_finite() & cols[1][k].is_finite() & cols[2][k].is_finite();
        ok[k] |= u8::from(finite) * bit;
        all &= finite;
    }
    !all && rows.iter().any(big)
}

#[inline(always)]
fn v3<const B: usize>(a: &[[f64; B]; 3], k: usize) -> Vector3<f64> {
    Vector3::new(a[0][k], a[1][k], a[2][k])
}

#[inline(always)]
fn put3<const B: usize>(a: &mut [[f64; B]; 3], k: usize, v: &Vector3<f64>) {
    (a[0][k], a[1][k], a[2][k]) = (v.x, v.y, v.z);
}

#[inline(always)]
fn q4<const B: usize>(a: &[[f64; B]; 4], k: usize) -> Quaternion<f64> {
    Quaternion::new(a[0][k], a[1][k], a[2][k], a[3][k])
}

#[inline(always)]
fn put4<const B: usize>(a: &mut [[f64; B]; 4], k: usize, q: &Quaternion<f64>) {
    (a[0][k], a[1][k], a[2][k], a[3][k]) = (q.w, q.i, q.j, q.k);
}

impl Complementary {
    /// A filter with the given settings, to be initialised from the first samples.
    pub(crate) fn new(settings: ComplementarySettings) -> Self {
        Complementary {
            settings,
            gains: Gains { dt: f64::NAN, ..Gains::default() },
            q_gyr: Quaternion::identity(),
            steps: 0.0,
            acc_lp: Vector3::zeros(),
            acc_lp1: Vector3::zeros(),
            bias: Vector3::zeros(),
            rest: RestDetector::default(),
            k_mag_init: 1.0,
            mag_ref: [0.0; 2],
            mag_cur: [0.0; 2],
            mag_cand: [0.0; 2],
            mag_cand_t: 0.0,
            mag_undisturbed_t: 0.0,
            mag_reject_t: 0.0,
            mag_gate_slack: 0.0,
            mag_gate_lp: [0.0, 1.0],
            mag_used_t: 0.0,
            mag_lp: [0.0, 1.0],
            initialised: false,
            rested: false,
        }
    }

    #[inline]
    fn gains_for(&mut self, dt: f64) {
        if self.gains.dt == dt {
            return;
        }
        let s = &self.settings;
        // Independent of dt: a cosine kept from the last gains unless they are fresh (NaN dt:
        // new or changed settings), which with jittered timestamps saves one call per sample.
        let cos2 = if self.gains.dt.is_nan() { gate_cos2(s.mag_heading_gate) } else { self.gains.gate_cos2 };
        self.gains = Gains {
            dt,
            acc: gain(dt, if s.acc_lp_order == 2 { 0.5 * s.tau_acc } else { s.tau_acc }),
            mag: gain(dt, s.tau_mag),
            mag_slow: gain(dt, s.tau_mag * s.mag_rejection_factor),
            rest: gain(dt, s.tau_rest),
            bias_rest: gain(dt, s.tau_bias_rest),
            current: gain(dt, s.tau_mag_current),
            reference: gain(dt, s.tau_mag_ref),
            gate_cos2: cos2,
            gate: gain(dt, s.tau_mag_gate),
        };
    }

    /// The orientation from the state: `Rz(δ) ⊗ q_acc ⊗ q_gyr`.
    fn compose(&self) -> Quaternion<f64> {
        with_heading(half_heading(self.mag_lp), &(tilt_quat(&self.acc_lp) * self.q_gyr))
    }

    /// Whether the gyroscope bias is corrected from the tilt in motion: then each sample needs
    /// the previous one's correction and blocks are one sample long.
    fn bias_in_motion(&self) -> bool {
        self.settings.bias_estimation && self.settings.tau_bias_motion.is_some()
    }

    /// The first usable sample: the orientation from the accelerometer (and magnetometer).
    fn start(&mut self, acc: &Vector3<f64>, mag: Option<&Vector3<f64>>, gyr_ok: bool) -> u8 {
        let mag = mag.filter(|m| m.iter().all(|x| x.is_finite()));
        let Some((q, with_mag)) = initial(acc, mag) else {
            // Nothing to start from yet: hold the identity (or q0).
            return if gyr_ok {
                ACC_REJECTED | MAG_REJECTED
            } else {
                GYR_MISSING | ACC_REJECTED | MAG_REJECTED
            };
        };
        self.q_gyr = q;
        self.acc_lp = rotate_vec(&q, acc);
        self.acc_lp1 = self.acc_lp;
        self.mag_lp = [0.0, 1.0];
        self.k_mag_init = if with_mag { 0.5 } else { 1.0 };
        self.initialised = true;
        if let Some(m) = mag {
            let mr = rotate_vec(&q, m);
            self.mag_ref = field_parts(&mr);
            self.mag_cur = self.mag_ref;
            self.mag_cand = self.mag_ref;
        }
        if mag.is_some() { 0 } else { MAG_REJECTED }
    }

    /// The magnetic-disturbance logic for one field reading (`cur` = its horizontal and vertical
    /// parts in the frame of q6, `dir` its horizontal unit direction there; `lp` the filtered
    /// direction so far): the heading gain to use, or `None` to reject the reading.
    #[inline(always)]
    fn mag_gain(
        &mut self,
        g: &Gains,
        tol: &FieldTolerance,
        (cur, dir, lp): ([f64; 2], [f64; 2], [f64; 2]),
        gyr2: f64,
        dt: f64,
    ) -> Option<f64> {
        let k = self.mag_field_gain(g, tol, cur, gyr2, dt);
        let s = &self.settings;
        let Some(gate) = s.mag_heading_gate.filter(|_| s.mag_rejection) else { return k };
        let d = &mut self.mag_gate_lp;
        *d = [low_pass(d[0], dir[0], g.gate), low_pass(d[1], dir[1], g.gate)];
        let slack = self.mag_gate_slack;
        // (used, inside the gate without its widening)
        let (used, inside) = match k {
            // The innovation gate, once readings have set the heading.
            Some(_) if self.mag_used_t >= s.tau_mag => {
                let (dot, cross) = (lp[0] * d[0] + lp[1] * d[1], lp[0] * d[1] - lp[1] * d[0]);
                let nm2 = (lp[0] * lp[0] + lp[1] * lp[1]) * (d[0] * d[0] + d[1] * d[1]);
                // dot ≥ cos(gate)·|lp|·|d|, squared with its sign (no root, no trig)
                let inside = dot * dot.abs() >= g.gate_cos2 * nm2;
                (inside || (slack > 0.0 && fastmath::atan2(cross.abs(), dot) <= gate + slack), inside)
            }
            Some(_) => (true, true),
            None => (false, false),
        };
        // The gate widens as the heading may drift while readings are rejected; it narrows
        // `mag_rejection_factor` times as fast while readings inside it confirm the heading, and
        // holds while a reading is used only thanks to its widening (the heading converging).
        let widen = || {
            let drift = if s.bias_estimation && !self.rested { s.bias_clip } else { s.mag_gate_drift };
            (drift + s.mag_gate_rate * gyr2.sqrt()) * dt
        };
        if used {
            if inside && slack > 0.0 {
                self.mag_gate_slack = (slack - s.mag_rejection_factor * widen()).max(0.0);
            }
            self.mag_used_t = (self.mag_used_t + dt).min(s.tau_mag);
            k
        } else {
            self.mag_gate_slack = slack + widen();
            None
        }
    }

    /// [`Complementary::mag_gain`] without the heading gate: the norm and dip tests, the
    /// reference's refinement and replacement, and the first readings' gain.
    #[inline(always)]
    fn mag_field_gain(
        &mut self,
        g: &Gains,
        tol: &FieldTolerance,
        cur: [f64; 2],
        gyr2: f64,
        dt: f64,
    ) -> Option<f64> {
        let s = &self.settings;
        let (min_undisturbed, factor) = (s.mag_min_undisturbed, s.mag_rejection_factor);
        let (new_min_gyr, new_time, max_rejection) = (s.mag_new_min_gyr, s.mag_new_time, s.mag_max_rejection);
        let mut k = g.mag;
        if s.mag_rejection {
            if self.mag_ref == [0.0, 0.0] {
                // The first field seen is the reference until refined or replaced.
                self.mag_ref = cur;
                self.mag_cur = cur;
                self.mag_cand = cur;
            }
            let kc = g.current;
            self.mag_cur[0] = low_pass(self.mag_cur[0], cur[0], kc);
            self.mag_cur[1] = low_pass(self.mag_cur[1], cur[1], kc);
            let kr = g.reference;
            let mut undisturbed = tol.close(self.mag_cur, self.mag_ref);
            if undisturbed {
                self.mag_undisturbed_t += dt;
                self.mag_reject_t = (self.mag_reject_t - factor * dt).max(0.0);
                if self.mag_undisturbed_t >= min_undisturbed {
                    self.mag_ref[0] = low_pass(self.mag_ref[0], self.mag_cur[0], kr);
                    self.mag_ref[1] = low_pass(self.mag_ref[1], self.mag_cur[1], kr);
                }
                self.mag_cand = self.mag_cur;
                self.mag_cand_t = 0.0;
            } else {
                self.mag_undisturbed_t = 0.0;
                self.mag_reject_t += dt;
                if tol.close(self.mag_cur, self.mag_cand) {
                    self.mag_cand[0] = low_pass(self.mag_cand[0], self.mag_cur[0], kr);
                    self.mag_cand[1] = low_pass(self.mag_cand[1], self.mag_cur[1], kr);
                    if gyr2 >= new_min_gyr * new_min_gyr {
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
                    return None;
                }
                // Disturbed for too long: trust the gyroscope less than forever, but slowly.
                k = g.mag_slow;
            }
        }
        if self.k_mag_init > 0.0 {
            // Averages the first heading readings, then hands over to tau_mag.
            k = k.max(self.k_mag_init);
            self.k_mag_init /= self.k_mag_init + 1.0;
            if self.k_mag_init < g.mag {
                self.k_mag_init = 0.0;
            }
        }
        Some(k)
    }

    /// Updates an initialised filter with the first `n` samples of `b`, in passes: the
    /// recursions (rest and bias, gyroscope integration, the two low-pass filters, the
    /// magnetic logic) run sample after sample, and between them the work that only needs
    /// their results (rotations, tilt, field direction, output) runs over the whole block,
    /// where it vectorises. Each sample's arithmetic is the same as one sample at a time.
    /// `GYR_ALL`: no gyroscope row of the block is missing, so the passes need not check (~14
    /// instructions per sample); the step quaternions' exact path runs only for a block that
    /// has a large step (the check had been its own loop, ~20 instructions per sample).
    #[inline(always)]
    fn process<const B: usize, const FIXED: bool, const GYR_ALL: bool>(
        &mut self,
        b: &mut Block<B>,
        n: usize,
        with_mag: bool,
        frame: Frame,
    ) {
        let s = self.settings.clone();
        // 1. Rest detection and the bias at rest (they depend on the inputs only).
        // The detector and the bias as locals, which stay in registers across the loop.
        let (mut detector, mut bias) = (self.rest.clone(), self.bias);
        for k in 0..n {
            let (g, a) = (v3(&b.gyr, k), v3(&b.acc, k));
            let mut w = Vector3::zeros();
            // With a fixed period the gains are `self.gains`; otherwise those of this sample's
            // spacing, computed once (with jittered timestamps each is a few exponentials) and
            // kept for the later passes.
            let dt = if FIXED { self.gains.dt } else { b.dt[k] };
            if !FIXED {
                self.gains_for(dt);
                b.gains[k] = self.gains;
            }
            b.flags[k] = if !GYR_ALL && b.ok[k] & GYR_OK == 0 {
                GYR_MISSING
            } else {
                let th = RestThresholds {
                    gyr: s.rest_th_gyr,
                    acc: s.rest_th_acc,
                    bias_clip: s.bias_clip,
                    min_t: s.rest_min_t,
                };
                let rest = b.ok[k] & ACC_OK != 0
                    && s.rest_detection
                    && detector.update(&g, &a, dt, self.gains.rest, &th);
                if rest && s.bias_estimation {
                    let clip = s.bias_clip;
                    bias = low_pass(bias, detector.gyr_lp, self.gains.bias_rest);
                    bias = bias.map(|x| x.clamp(-clip, clip));
                }
                w = (g - bias) * dt;
                if rest { REST } else { 0 }
            };
            b.bias[k] = bias.into();
            put3(&mut b.rotvec, k, &w);
        }
        (self.rest, self.bias) = (detector, bias);
        // 2. The step quaternions: the series everywhere, the rare large steps exactly.
        let mut large = false;
        for k in 0..B {
            let w = v3(&b.rotvec, k);
            large |= w.norm_squared() >= EXP_SMALL;
            put4(&mut b.step, k, &exp_small(&w));
        }
        // (`large` may also come from the unused rows past `n`: then this loop just finds none.)
        if large {
            for k in 0..n {
                let w = v3(&b.rotvec, k);
                if w.norm_squared() >= EXP_SMALL {
                    put4(&mut b.step, k, &exp_rotvec(&w));
                }
            }
        }
        // 3. The gyroscope integration.
        let mut q = self.q_gyr;
        for k in 0..n {
            if GYR_ALL || b.flags[k] & GYR_MISSING == 0 {
                // A product of unit quaternions is unit to rounding: renormalising every 32 steps
                // (|q| stays within ~1e-15 of 1) keeps the normalisation off this recursion.
                q *= q4(&b.step, k);
                self.steps += 1.0;
                if self.steps >= 32.0 {
                    q = renorm(q);
                    self.steps = 0.0;
                }
            }
            put4(&mut b.q_gyr, k, &q);
        }
        self.q_gyr = q;
        // 4. The specific force in I, and whether the reading is used (present, non-zero and,
        // with a gate, close enough to g).
        let gate = s.acc_gate.unwrap_or(f64::INFINITY);
        for k in 0..B {
            let a = v3(&b.acc, k);
            let n2 = a.norm_squared();
            let gated = gate.is_finite() && (n2.sqrt() - s.gravity).abs() > gate;
            b.use_acc[k] = b.ok[k] & ACC_OK != 0 && n2 > 0.0 && !gated;
            put3(&mut b.acc_i, k, &rotate_vec(&q4(&b.q_gyr, k), &a));
        }
        // 5. Its low-pass filter.
        let prev_lp = self.acc_lp;
        if s.acc_lp_order == 2 {
            self.acc_low_pass::<B, FIXED, GYR_ALL, true>(b, n);
        } else {
            self.acc_low_pass::<B, FIXED, GYR_ALL, false>(b, n);
        }
        // 6. The tilt, q6 = q_acc ⊗ q_gyr, and the field in the frame of q6.
        for k in 0..B {
            let q6 = tilt_quat(&v3(&b.acc_i, k)) * q4(&b.q_gyr, k);
            put4(&mut b.q6, k, &q6);
            if with_mag {
                let m = rotate_vec(&q6, &v3(&b.mag, k));
                let h = (m.x * m.x + m.y * m.y).sqrt();
                let inv = 1.0 / h;
                b.field[0][k] = m.x * inv;
                b.field[1][k] = m.y * inv;
                b.field[2][k] = h;
                b.field[3][k] = m.z;
            }
        }
        if self.bias_in_motion() {
            // B = 1 here (see `bias_in_motion`): the correction feeds the next sample's step.
            let old = tilt_quat(&prev_lp);
            for k in 0..n {
                if b.flags[k] & (GYR_MISSING | ACC_REJECTED | REST) == 0 {
                    // A bias error b̃ turns I at R·b̃; the correction undoes its horizontal part,
                    // so its rotation vector (2·imag for these small corrections), mapped back
                    // to the sensor frame, is −b̃·dt (horizontal part): integrate it with time
                    // constant tau_bias_motion.
                    let corr = tilt_quat(&v3(&b.acc_i, k)) * old.conjugate();
                    let corr = if corr.w < 0.0 { -corr } else { corr };
                    let e = rotate_vec(&q4(&b.q6, k).conjugate(), &(corr.imag() * 2.0));
                    let clip = s.bias_clip;
                    self.bias -= e / s.tau_bias_motion.unwrap_or(f64::INFINITY).max(1e-9);
                    self.bias = self.bias.map(|x| x.clamp(-clip, clip));
                    b.bias[k] = self.bias.into();
                }
            }
        }
        // 7. The magnetic logic and the field direction's low-pass filter.
        let tol = FieldTolerance::new(s.mag_norm_th, s.mag_dip_th);
        let fixed = self.gains;
        let mut lp = self.mag_lp;
        for k in 0..n {
            if GYR_ALL || b.flags[k] & GYR_MISSING == 0 {
                self.rested |= b.flags[k] & REST != 0;
                let h = b.field[2][k];
                let usable = with_mag && b.ok[k] & MAG_OK != 0 && h > 0.0;
                let kg = if usable {
                    let g = v3(&b.gyr, k);
                    let (gains, dt) = if FIXED { (&fixed, fixed.dt) } else { (&b.gains[k], b.dt[k]) };
                    let dir = [b.field[0][k], b.field[1][k]];
                    self.mag_gain(gains, &tol, ([h, b.field[3][k]], dir, lp), g.norm_squared(), dt)
                } else {
                    None
                };
                match kg {
                    Some(kg) => {
                        // A plain low-pass filter of unit vectors: to first order the same as
                        // δ += k·(angle error), with no trig or normalisation on the recursion
                        // (only the direction is used; see `half_heading`).
                        lp = [low_pass(lp[0], b.field[0][k], kg), low_pass(lp[1], b.field[1][k], kg)];
                    }
                    None => b.flags[k] |= MAG_REJECTED,
                }
            }
            (b.mag_lp[0][k], b.mag_lp[1][k]) = (lp[0], lp[1]);
        }
        self.mag_lp = lp;
        // 8. The output, Rz(δ) ⊗ q6, as rows in `frame`.
        let q = |k: usize| with_heading(half_heading([b.mag_lp[0][k], b.mag_lp[1][k]]), &q4(&b.q6, k));
        if frame == Frame::Enu {
            for k in 0..B {
                b.quat[k] = row(&q(k));
            }
        } else {
            let to = frame.from_enu();
            for k in 0..B {
                b.quat[k] = row(&(to * q(k)));
            }
        }
    }

    /// Pass 5 of [`Complementary::process`]: the low-pass filter of the specific force in I
    /// (of order 2 if `SECOND`: the order is a setting, and a branch on it in the loop cost ~2
    /// instructions per sample), flagging the readings not used.
    #[inline(always)]
    fn acc_low_pass<const B: usize, const FIXED: bool, const GYR_ALL: bool, const SECOND: bool>(
        &mut self,
        b: &mut Block<B>,
        n: usize,
    ) {
        let (mut lp1, mut lp, ka) = (self.acc_lp1, self.acc_lp, self.gains.acc);
        for k in 0..n {
            if GYR_ALL || b.flags[k] & GYR_MISSING == 0 {
                if b.use_acc[k] {
                    let (ai, kg) = (v3(&b.acc_i, k), if FIXED { ka } else { b.gains[k].acc });
                    if SECOND {
                        lp1 = low_pass(lp1, ai, kg);
                        lp = low_pass(lp, lp1, kg);
                    } else {
                        lp = low_pass(lp, ai, kg);
                    }
                } else {
                    b.flags[k] |= ACC_REJECTED;
                }
            }
            put3(&mut b.acc_i, k, &lp);
        }
        (self.acc_lp1, self.acc_lp) = (lp1, lp);
    }

    /// [`Filter::run_rows`] with blocks of `B` samples.
    #[inline(always)]
    fn rows<const B: usize, const FIXED: bool>(
        &mut self,
        job: &Job<'_>,
        frame: Frame,
        out: &mut Output,
        start: usize,
        inf: &mut bool,
    ) {
        let mut b = Block::<B>::new();
        let total = job.gyr.len();
        let mut i = start;
        while i < total {
            let n = (total - i).min(B);
            let rows = i..i + n;
            prefetch_rows(job, out, i + B, B);
            b.ok.fill(0);
            *inf |= load(&job.gyr[rows.clone()], &mut b.gyr, &mut b.ok, GYR_OK);
            *inf |= load(&job.acc[rows.clone()], &mut b.acc, &mut b.ok, ACC_OK);
            if let Some(m) = job.mag {
                *inf |= load(&m[rows.clone()], &mut b.mag, &mut b.ok, MAG_OK);
            }
            if !FIXED {
                for (k, r) in rows.enumerate() {
                    b.dt[k] = job.dt.at(r);
                }
            }
            // A block without missing gyroscope rows (the usual case) skips the per-sample checks.
            if b.ok[..n].iter().all(|o| o & GYR_OK != 0) {
                self.process::<B, FIXED, true>(&mut b, n, job.mag.is_some(), frame);
            } else {
                self.process::<B, FIXED, false>(&mut b, n, job.mag.is_some(), frame);
            }
            out.quat.extend_from_slice(&b.quat[..n]);
            out.bias.extend_from_slice(&b.bias[..n]);
            out.flags.extend_from_slice(&b.flags[..n]);
            i += n;
        }
    }
}

impl Default for Complementary {
    fn default() -> Self {
        Complementary::new(ComplementarySettings::default())
    }
}

impl Filter for Complementary {
    type Settings = ComplementarySettings;
    type State = ComplementaryState;

    fn with_settings(settings: ComplementarySettings) -> Result<Self> {
        settings.validate()?;
        Ok(Complementary::new(settings))
    }

    fn settings(&self) -> &ComplementarySettings {
        &self.settings
    }

    fn set_settings(&mut self, settings: ComplementarySettings) -> Result<()> {
        settings.validate()?;
        self.settings = settings;
        // The gains were derived from the old settings.
        self.gains = Gains { dt: f64::NAN, ..Gains::default() };
        Ok(())
    }

    fn update(&mut self, gyr: &Vector3<f64>, acc: &Vector3<f64>, mag: Option<&Vector3<f64>>, dt: f64) -> u8 {
        self.gains_for(dt);
        if !self.initialised {
            return self.start(acc, mag, gyr.iter().all(|x| x.is_finite()));
        }
        let mut b = Block::<1>::new();
        load(&[(*gyr).into()], &mut b.gyr, &mut b.ok, GYR_OK);
        load(&[(*acc).into()], &mut b.acc, &mut b.ok, ACC_OK);
        if let Some(m) = mag {
            load(&[(*m).into()], &mut b.mag, &mut b.ok, MAG_OK);
        }
        b.dt[0] = dt;
        self.process::<1, true, false>(&mut b, 1, mag.is_some(), Frame::Enu);
        b.flags[0]
    }

    #[inline(always)]
    fn run_rows(&mut self, job: &Job<'_>, frame: Frame, out: &mut Output, start: usize, inf: &mut bool) {
        let mut i = start;
        while i < job.gyr.len() && !self.initialised {
            // Samples before (and of) the initialisation, one at a time.
            *inf |= big(&job.gyr[i]) | big(&job.acc[i]) | job.mag.is_some_and(|m| big(&m[i]));
            let g = Vector3::from(job.gyr[i]);
            let flags =
                self.update(&g, &job.acc[i].into(), job.mag.map(|m| m[i].into()).as_ref(), job.dt.at(i));
            push(self, frame, out, flags);
            i += 1;
        }
        if let Dt::Fixed(dt) = job.dt {
            self.gains_for(dt);
        }
        match (self.bias_in_motion(), job.dt) {
            (true, Dt::Fixed(_)) => self.rows::<1, true>(job, frame, out, i, inf),
            (true, Dt::PerSample(_)) => self.rows::<1, false>(job, frame, out, i, inf),
            (false, Dt::Fixed(_)) => self.rows::<BLOCK, true>(job, frame, out, i, inf),
            (false, Dt::PerSample(_)) => self.rows::<BLOCK, false>(job, frame, out, i, inf),
        }
    }

    const LANE_KERNEL: bool = true;
    // Bit-identical (tested), but slower than the single stream so far (benches/bench_lanes.py:
    // the lane code is not yet vectorised wide enough to pay for evaluating every branch).
    const LANE_DEFAULT: bool = false;

    fn lanes(
        filters: &mut [Self],
        jobs: &[Job<'_>],
        frame: Frame,
        sink: &mut lanes::Sink<'_>,
    ) -> Option<[bool; lanes::LANES]> {
        Some(lanes::run_group(filters, jobs, frame, sink))
    }

    fn quat(&self) -> Quaternion<f64> {
        if self.initialised { self.compose() } else { Quaternion::identity() }
    }

    fn bias(&self) -> Vector3<f64> {
        self.bias
    }

    fn set_orientation(&mut self, q: &Quaternion<f64>) {
        self.q_gyr = *q;
        // Trust q0: the filtered specific force starts vertical and the first readings only
        // pull it with the filter's own time constants (q_acc and δ start at the identity).
        self.acc_lp = Vector3::new(0.0, 0.0, self.settings.gravity);
        self.acc_lp1 = self.acc_lp;
        self.mag_lp = [0.0, 1.0];
        self.k_mag_init = 0.0;
        self.initialised = true;
    }

    fn state(&self) -> ComplementaryState {
        ComplementaryState {
            q_gyr: self.q_gyr,
            acc_lp: self.acc_lp,
            acc_lp1: self.acc_lp1,
            bias: self.bias,
            rest: self.rest.clone(),
            k_mag_init: self.k_mag_init,
            mag_ref: self.mag_ref,
            mag_cur: self.mag_cur,
            mag_cand: self.mag_cand,
            mag_cand_t: self.mag_cand_t,
            mag_undisturbed_t: self.mag_undisturbed_t,
            mag_reject_t: self.mag_reject_t,
            mag_gate_slack: self.mag_gate_slack,
            mag_gate_lp: self.mag_gate_lp,
            mag_used_t: self.mag_used_t,
            mag_lp: self.mag_lp,
            initialised: self.initialised,
            rested: self.rested,
            steps: self.steps,
        }
    }

    fn set_state(&mut self, s: &ComplementaryState) -> Result<()> {
        checked(s)?;
        self.q_gyr = unit_state(&s.q_gyr, "q_gyr")?;
        self.acc_lp = s.acc_lp;
        self.acc_lp1 = s.acc_lp1;
        self.bias = s.bias;
        self.rest = s.rest.clone();
        self.k_mag_init = s.k_mag_init;
        self.mag_ref = s.mag_ref;
        self.mag_cur = s.mag_cur;
        self.mag_cand = s.mag_cand;
        self.mag_cand_t = s.mag_cand_t;
        self.mag_undisturbed_t = s.mag_undisturbed_t;
        self.mag_reject_t = s.mag_reject_t;
        self.mag_gate_slack = s.mag_gate_slack;
        self.mag_gate_lp = s.mag_gate_lp;
        self.mag_used_t = s.mag_used_t;
        self.mag_lp = s.mag_lp;
        self.initialised = s.initialised;
        self.rested = s.rested;
        self.steps = s.steps;
        Ok(())
    }
}

/// [`Complementary`]'s state in lanes (see `filters::lanes`).
#[derive(Clone, Debug)]
pub struct ComplementaryLanes {
    // --- state ---
    q_gyr: Quaternion<V>,
    steps: V,
    acc_lp: Vector3<V>,
    acc_lp1: Vector3<V>,
    bias: Vector3<V>,
    rest_gyr_lp: Vector3<V>,
    rest_acc_lp: Vector3<V>,
    rest_init: M,
    rest_t: V,
    k_mag_init: V,
    mag_ref: [V; 2],
    mag_cur: [V; 2],
    mag_cand: [V; 2],
    mag_cand_t: V,
    mag_undisturbed_t: V,
    mag_reject_t: V,
    mag_gate_slack: V,
    mag_gate_lp: [V; 2],
    mag_used_t: V,
    mag_lp: [V; 2],
    initialised: M,
    rested: M,
    /// The output of the last sample, `Rz(δ) ⊗ q6`.
    out: Quaternion<V>,
}

/// [`Complementary`]'s gains (of `g_dt`) and settings in lanes.
#[derive(Clone, Debug)]
pub struct ComplementaryParams {
    g_dt: V,
    g_acc: V,
    g_mag: V,
    g_mag_slow: V,
    g_rest: V,
    g_bias_rest: V,
    g_current: V,
    g_reference: V,
    /// Lanes that never take the lane path (bias correction in motion: blocks of one sample).
    motion: M,
    order2: M,
    rest_detection: M,
    bias_estimation: M,
    rest_th_gyr: V,
    rest_th_acc: V,
    rest_min_t: V,
    bias_clip: V,
    gate: V,
    /// Lanes with an acceleration gate.
    gate_on: M,
    gravity: V,
    mag_rejection: M,
    tol_lo2: V,
    tol_hi2: V,
    tol_cos_dip2: V,
    mag_min_undisturbed: V,
    mag_rejection_factor: V,
    mag_new_min_gyr: V,
    mag_new_time: V,
    mag_max_rejection: V,
    g_gate_cos2: V,
    g_gate: V,
    tau_mag: V,
    /// `mag_heading_gate`, ∞ without a gate.
    mag_heading_gate: V,
    mag_gate_drift: V,
    mag_gate_rate: V,
}

/// `low_pass` lane-wise: `x·(1 − k) + u·k`.
#[inline(always)]
fn lp_v(x: V, u: V, k: V) -> V {
    x * (splat(1.0) - k) + u * k
}

/// `low_pass` of vectors lane-wise.
#[inline(always)]
fn lp3(x: &Vector3<V>, u: &Vector3<V>, k: V) -> Vector3<V> {
    x * (splat(1.0) - k) + u * k
}

fn sel3(c: M, a: &Vector3<V>, b: &Vector3<V>) -> Vector3<V> {
    Vector3::new(lanes::select(c, a.x, b.x), lanes::select(c, a.y, b.y), lanes::select(c, a.z, b.z))
}

fn sel2(c: M, a: [V; 2], b: [V; 2]) -> [V; 2] {
    [lanes::select(c, a[0], b[0]), lanes::select(c, a[1], b[1])]
}

fn selq(c: M, a: &Quaternion<V>, b: &Quaternion<V>) -> Quaternion<V> {
    Quaternion::new(
        lanes::select(c, a.w, b.w),
        lanes::select(c, a.i, b.i),
        lanes::select(c, a.j, b.j),
        lanes::select(c, a.k, b.k),
    )
}

fn not(a: M) -> M {
    lanes::mask(|l| !a.0[l])
}

fn or(a: M, b: M) -> M {
    lanes::mask(|l| a.0[l] | b.0[l])
}

fn le(x: V, y: V) -> M {
    lanes::mask(|l| x.0[l] <= y.0[l])
}

fn ge(x: V, y: V) -> M {
    lanes::mask(|l| x.0[l] >= y.0[l])
}

/// `f64::max` for the non-NaN values it is used on, as a select (equal values are the same
/// number here: no signed zeros reach it).
fn max_v(x: V, y: V) -> V {
    lanes::select(lanes::gt(x, y), x, y)
}

/// `FieldTolerance::close` lane-wise.
#[inline(always)]
fn close_v(c: &ComplementaryParams, a: [V; 2], b: [V; 2]) -> M {
    let (a2, b2, dot) = (a[0] * a[0] + a[1] * a[1], b[0] * b[0] + b[1] * b[1], a[0] * b[0] + a[1] * b[1]);
    let dip = lanes::gt(dot * lanes::abs(dot), c.tol_cos_dip2 * a2 * b2);
    lanes::and(lanes::and(lanes::lt(c.tol_lo2 * b2, a2), lanes::lt(a2, c.tol_hi2 * b2)), dip)
}

/// `tilt_quat` lane-wise.
#[inline(always)]
fn tilt_v(a: &Vector3<V>) -> Quaternion<V> {
    let r = a.norm();
    let w = r + a.z;
    let s = splat(1.0) / lanes::sqrt(splat(2.0) * r * w);
    let ok = lanes::gt(w, splat(1e-12) * r);
    let z = splat(0.0);
    let q = Quaternion::new(w * s, a.y * s, -a.x * s, z);
    selq(ok, &q, &Quaternion::new(z, splat(1.0), z, z))
}

/// `half_heading` lane-wise.
#[inline(always)]
fn half_heading_v(v: [V; 2]) -> [V; 2] {
    let r = lanes::sqrt(v[0] * v[0] + v[1] * v[1]);
    let c = r + v[1];
    let n = splat(1.0) / lanes::sqrt(c * c + v[0] * v[0]);
    let ok = lanes::gt(c, splat(1e-12) * r);
    sel2(ok, [c * n, v[0] * n], [splat(0.0), splat(1.0)])
}

/// `with_heading` lane-wise.
#[inline(always)]
fn with_heading_v(h: [V; 2], q: &Quaternion<V>) -> Quaternion<V> {
    let [c, s] = h;
    Quaternion::new(c * q.w - s * q.k, c * q.i - s * q.j, c * q.j + s * q.i, c * q.k + s * q.w)
}

impl LaneKernel for Complementary {
    type Pack = ComplementaryLanes;
    type Params = ComplementaryParams;

    fn pack(f: &[Self]) -> (ComplementaryLanes, ComplementaryParams) {
        let v = |g: &dyn Fn(&Complementary) -> f64| lanes::pack_f64(|l| g(&f[l]));
        let b = |g: &dyn Fn(&Complementary) -> bool| lanes::mask(|l| g(&f[l]));
        // FieldTolerance::new's numbers, the same operations.
        let tol: Vec<[f64; 3]> = f
            .iter()
            .map(|c| {
                let th = c.settings.mag_norm_th;
                let (lo, hi) = ((1.0 - th).max(0.0), 1.0 + th);
                let cd = c.settings.mag_dip_th.cos();
                [lo * lo, hi * hi, cd * cd.abs()]
            })
            .collect();
        let mut p = ComplementaryLanes {
            q_gyr: lanes::pack_quat(|l| f[l].q_gyr),
            steps: v(&|c| c.steps),
            acc_lp: lanes::pack_vec(|l| f[l].acc_lp),
            acc_lp1: lanes::pack_vec(|l| f[l].acc_lp1),
            bias: lanes::pack_vec(|l| f[l].bias),
            rest_gyr_lp: lanes::pack_vec(|l| f[l].rest.gyr_lp),
            rest_acc_lp: lanes::pack_vec(|l| f[l].rest.acc_lp),
            rest_init: b(&|c| c.rest.init),
            rest_t: v(&|c| c.rest.t),
            k_mag_init: v(&|c| c.k_mag_init),
            mag_ref: [v(&|c| c.mag_ref[0]), v(&|c| c.mag_ref[1])],
            mag_cur: [v(&|c| c.mag_cur[0]), v(&|c| c.mag_cur[1])],
            mag_cand: [v(&|c| c.mag_cand[0]), v(&|c| c.mag_cand[1])],
            mag_cand_t: v(&|c| c.mag_cand_t),
            mag_undisturbed_t: v(&|c| c.mag_undisturbed_t),
            mag_reject_t: v(&|c| c.mag_reject_t),
            mag_gate_slack: v(&|c| c.mag_gate_slack),
            mag_gate_lp: [v(&|c| c.mag_gate_lp[0]), v(&|c| c.mag_gate_lp[1])],
            mag_used_t: v(&|c| c.mag_used_t),
            mag_lp: [v(&|c| c.mag_lp[0]), v(&|c| c.mag_lp[1])],
            initialised: b(&|c| c.initialised),
            rested: b(&|c| c.rested),
            out: lanes::pack_quat(|l| f[l].quat()),
        };
        let mut c = ComplementaryParams {
            g_dt: v(&|c| c.gains.dt),
            g_acc: v(&|c| c.gains.acc),
            g_mag: v(&|c| c.gains.mag),
            g_mag_slow: v(&|c| c.gains.mag_slow),
            g_rest: v(&|c| c.gains.rest),
            g_bias_rest: v(&|c| c.gains.bias_rest),
            g_current: v(&|c| c.gains.current),
            g_reference: v(&|c| c.gains.reference),
            motion: b(&|c| c.bias_in_motion()),
            order2: b(&|c| c.settings.acc_lp_order == 2),
            rest_detection: b(&|c| c.settings.rest_detection),
            bias_estimation: b(&|c| c.settings.bias_estimation),
            rest_th_gyr: v(&|c| c.settings.rest_th_gyr),
            rest_th_acc: v(&|c| c.settings.rest_th_acc),
            rest_min_t: v(&|c| c.settings.rest_min_t),
            bias_clip: v(&|c| c.settings.bias_clip),
            gate: v(&|c| c.settings.acc_gate.unwrap_or(f64::INFINITY)),
            gate_on: b(&|c| c.settings.acc_gate.is_some_and(f64::is_finite)),
            gravity: v(&|c| c.settings.gravity),
            mag_rejection: b(&|c| c.settings.mag_rejection),
            tol_lo2: lanes::pack_f64(|l| tol[l][0]),
            tol_hi2: lanes::pack_f64(|l| tol[l][1]),
            tol_cos_dip2: lanes::pack_f64(|l| tol[l][2]),
            mag_min_undisturbed: v(&|c| c.settings.mag_min_undisturbed),
            mag_rejection_factor: v(&|c| c.settings.mag_rejection_factor),
            mag_new_min_gyr: v(&|c| c.settings.mag_new_min_gyr),
            mag_new_time: v(&|c| c.settings.mag_new_time),
            mag_max_rejection: v(&|c| c.settings.mag_max_rejection),
            g_gate_cos2: v(&|c| c.gains.gate_cos2),
            g_gate: v(&|c| c.gains.gate),
            tau_mag: v(&|c| c.settings.tau_mag),
            mag_heading_gate: v(&|c| c.settings.mag_heading_gate.unwrap_or(f64::INFINITY)),
            mag_gate_drift: v(&|c| c.settings.mag_gate_drift),
            mag_gate_rate: v(&|c| c.settings.mag_gate_rate),
        };
        for (l, x) in f.iter().enumerate() {
            Self::repack(&mut p, &mut c, l, x);
        }
        (p, c)
    }

    fn unpack(p: &ComplementaryLanes, k: &ComplementaryParams, l: usize, c: &mut Self) {
        c.q_gyr = lanes::lane_quat(&p.q_gyr, l);
        c.steps = p.steps.0[l];
        c.acc_lp = lanes::lane_vec(&p.acc_lp, l);
        c.acc_lp1 = lanes::lane_vec(&p.acc_lp1, l);
        c.bias = lanes::lane_vec(&p.bias, l);
        c.rest.gyr_lp = lanes::lane_vec(&p.rest_gyr_lp, l);
        c.rest.acc_lp = lanes::lane_vec(&p.rest_acc_lp, l);
        c.rest.init = p.rest_init.0[l];
        c.rest.t = p.rest_t.0[l];
        c.k_mag_init = p.k_mag_init.0[l];
        c.mag_ref = [p.mag_ref[0].0[l], p.mag_ref[1].0[l]];
        c.mag_cur = [p.mag_cur[0].0[l], p.mag_cur[1].0[l]];
        c.mag_cand = [p.mag_cand[0].0[l], p.mag_cand[1].0[l]];
        c.mag_cand_t = p.mag_cand_t.0[l];
        c.mag_undisturbed_t = p.mag_undisturbed_t.0[l];
        c.mag_reject_t = p.mag_reject_t.0[l];
        c.mag_gate_slack = p.mag_gate_slack.0[l];
        c.mag_gate_lp = [p.mag_gate_lp[0].0[l], p.mag_gate_lp[1].0[l]];
        c.mag_used_t = p.mag_used_t.0[l];
        c.mag_lp = [p.mag_lp[0].0[l], p.mag_lp[1].0[l]];
        c.initialised = p.initialised.0[l];
        c.rested = p.rested.0[l];
        c.gains = Gains {
            dt: k.g_dt.0[l],
            acc: k.g_acc.0[l],
            mag: k.g_mag.0[l],
            mag_slow: k.g_mag_slow.0[l],
            rest: k.g_rest.0[l],
            bias_rest: k.g_bias_rest.0[l],
            current: k.g_current.0[l],
            reference: k.g_reference.0[l],
            gate_cos2: k.g_gate_cos2.0[l],
            gate: k.g_gate.0[l],
        };
    }

    fn repack(p: &mut ComplementaryLanes, k: &mut ComplementaryParams, l: usize, c: &Self) {
        lanes::set_quat(&mut p.q_gyr, l, &c.q_gyr);
        p.steps.0[l] = c.steps;
        lanes::set_vec(&mut p.acc_lp, l, &c.acc_lp);
        lanes::set_vec(&mut p.acc_lp1, l, &c.acc_lp1);
        lanes::set_vec(&mut p.bias, l, &c.bias);
        lanes::set_vec(&mut p.rest_gyr_lp, l, &c.rest.gyr_lp);
        lanes::set_vec(&mut p.rest_acc_lp, l, &c.rest.acc_lp);
        p.rest_init.0[l] = c.rest.init;
        p.rest_t.0[l] = c.rest.t;
        p.k_mag_init.0[l] = c.k_mag_init;
        for i in 0..2 {
            p.mag_ref[i].0[l] = c.mag_ref[i];
            p.mag_cur[i].0[l] = c.mag_cur[i];
            p.mag_cand[i].0[l] = c.mag_cand[i];
            p.mag_lp[i].0[l] = c.mag_lp[i];
            p.mag_gate_lp[i].0[l] = c.mag_gate_lp[i];
        }
        p.mag_cand_t.0[l] = c.mag_cand_t;
        p.mag_undisturbed_t.0[l] = c.mag_undisturbed_t;
        p.mag_reject_t.0[l] = c.mag_reject_t;
        p.mag_gate_slack.0[l] = c.mag_gate_slack;
        p.mag_used_t.0[l] = c.mag_used_t;
        p.initialised.0[l] = c.initialised;
        p.rested.0[l] = c.rested;
        lanes::set_quat(&mut p.out, l, &c.quat());
        let g = &c.gains;
        (k.g_dt.0[l], k.g_acc.0[l], k.g_mag.0[l], k.g_mag_slow.0[l]) = (g.dt, g.acc, g.mag, g.mag_slow);
        (k.g_rest.0[l], k.g_bias_rest.0[l], k.g_current.0[l], k.g_reference.0[l]) =
            (g.rest, g.bias_rest, g.current, g.reference);
        (k.g_gate_cos2.0[l], k.g_gate.0[l]) = (g.gate_cos2, g.gate);
    }

    /// [`Complementary::update`] (a block of one sample) in its common case: initialised, the
    /// gains of this `dt` already derived, inputs finite, no large gyroscope step, the bias not
    /// corrected in motion, the field's reference set and its horizontal part non-zero (9D).
    #[inline(always)]
    fn step(
        p: &mut ComplementaryLanes,
        c: &ComplementaryParams,
        g: &Vector3<V>,
        a: &Vector3<V>,
        mag: Option<&Vector3<V>>,
        dt: V,
    ) -> (M, [u8; lanes::LANES]) {
        let z = splat(0.0);
        let mut ok = lanes::and(
            lanes::and(p.initialised, not(c.motion)),
            lanes::and(lanes::finite3(g), lanes::finite3(a)),
        );
        ok = lanes::and(ok, lanes::mask(|l| c.g_dt.0[l] == dt.0[l]));
        let mut flags = [0u8; lanes::LANES];
        // 1. Rest detection and the bias at rest.
        let seeded = p.rest_init;
        let gl = sel3(seeded, &p.rest_gyr_lp, g);
        let al = sel3(seeded, &p.rest_acc_lp, a);
        let gl = lp3(&gl, g, c.g_rest);
        let al = lp3(&al, a, c.g_rest);
        let amax = max_v(max_v(lanes::abs(gl.x), lanes::abs(gl.y)), lanes::abs(gl.z));
        let still = lanes::and(
            lanes::and(
                le((g - gl).norm_squared(), c.rest_th_gyr * c.rest_th_gyr),
                le((a - al).norm_squared(), c.rest_th_acc * c.rest_th_acc),
            ),
            le(amax, c.bias_clip),
        );
        let t = lanes::select(still, p.rest_t + dt, z);
        let det = c.rest_detection;
        p.rest_gyr_lp = sel3(det, &gl, &p.rest_gyr_lp);
        p.rest_acc_lp = sel3(det, &al, &p.rest_acc_lp);
        p.rest_init = or(det, p.rest_init);
        p.rest_t = lanes::select(det, t, p.rest_t);
        let rest = lanes::and(det, ge(t, c.rest_min_t));
        p.rested = or(p.rested, rest);
        let upd = lanes::and(rest, c.bias_estimation);
        let nb = lp3(&p.bias, &p.rest_gyr_lp, c.g_bias_rest);
        let clip = c.bias_clip;
        // f64::clamp as selects (x < −clip: −clip; x > clip: clip).
        let cl = |x: V| lanes::select(lanes::lt(x, -clip), -clip, lanes::select(lanes::gt(x, clip), clip, x));
        let nb = Vector3::new(cl(nb.x), cl(nb.y), cl(nb.z));
        p.bias = sel3(upd, &nb, &p.bias);
        for (l, f) in flags.iter_mut().enumerate() {
            *f = if rest.0[l] { REST } else { 0 };
        }
        let w = (g - p.bias) * dt;
        // 2.–3. The step quaternion (series) and the gyroscope integration.
        ok = lanes::and(ok, lanes::lt(w.norm_squared(), splat(EXP_SMALL)));
        let q = lanes::qmul(&p.q_gyr, &lanes::exp_small(&w));
        let steps = p.steps + splat(1.0);
        let renorm = ge(steps, splat(32.0));
        p.q_gyr =
            if renorm.0.iter().any(|&b| b) { selq(renorm, &(q * lanes::unit_factor(&q)), &q) } else { q };
        p.steps = lanes::select(renorm, z, steps);
        // 4.–5. The specific force in I and its low-pass filter.
        let n2 = a.norm_squared();
        let gated = lanes::and(c.gate_on, lanes::gt(lanes::abs(lanes::sqrt(n2) - c.gravity), c.gate));
        let use_acc = lanes::and(lanes::gt(n2, z), not(gated));
        let ai = lanes::rotate_vec(&p.q_gyr, a);
        let ka = c.g_acc;
        let lp1 = lp3(&p.acc_lp1, &ai, ka);
        let lp = sel3(c.order2, &lp3(&p.acc_lp, &lp1, ka), &lp3(&p.acc_lp, &ai, ka));
        let u1 = lanes::and(use_acc, c.order2);
        p.acc_lp1 = sel3(u1, &lp1, &p.acc_lp1);
        p.acc_lp = sel3(use_acc, &lp, &p.acc_lp);
        for (l, f) in flags.iter_mut().enumerate() {
            if !use_acc.0[l] {
                *f |= ACC_REJECTED;
            }
        }
        // 6. The tilt, and the field in the frame of q6.
        let q6 = lanes::qmul(&tilt_v(&p.acc_lp), &p.q_gyr);
        match mag {
            Some(m) => {
                ok = lanes::and(ok, lanes::finite3(m));
                let mr = lanes::rotate_vec(&q6, m);
                let h = lanes::sqrt(mr.x * mr.x + mr.y * mr.y);
                let inv = splat(1.0) / h;
                let field = [mr.x * inv, mr.y * inv];
                let cur = [h, mr.z];
                ok = lanes::and(ok, lanes::gt(h, z));
                // 7. The magnetic logic (`mag_gain`), every branch a select.
                let rej = c.mag_rejection;
                ok = lanes::and(
                    ok,
                    or(not(rej), lanes::mask(|l| p.mag_ref[0].0[l] != 0.0 || p.mag_ref[1].0[l] != 0.0)),
                );
                let kc = c.g_current;
                let mcur = [lp_v(p.mag_cur[0], cur[0], kc), lp_v(p.mag_cur[1], cur[1], kc)];
                let kr = c.g_reference;
                let und = close_v(c, mcur, p.mag_ref);
                // undisturbed branch
                let u_t = p.mag_undisturbed_t + dt;
                let u_rej = max_v(p.mag_reject_t - c.mag_rejection_factor * dt, z);
                let refine = ge(u_t, c.mag_min_undisturbed);
                let u_ref = sel2(
                    refine,
                    [lp_v(p.mag_ref[0], mcur[0], kr), lp_v(p.mag_ref[1], mcur[1], kr)],
                    p.mag_ref,
                );
                // disturbed branch
                let d_rej = p.mag_reject_t + dt;
                let near = close_v(c, mcur, p.mag_cand);
                let moving = ge(g.norm_squared(), c.mag_new_min_gyr * c.mag_new_min_gyr);
                let c_lp = [lp_v(p.mag_cand[0], mcur[0], kr), lp_v(p.mag_cand[1], mcur[1], kr)];
                let d_cand = sel2(near, c_lp, mcur);
                let d_cand_t = lanes::select(near, lanes::select(moving, p.mag_cand_t + dt, p.mag_cand_t), z);
                let adopt = ge(d_cand_t, c.mag_new_time);
                let d_ref = sel2(adopt, d_cand, p.mag_ref);
                let d_rej = lanes::select(adopt, z, d_rej);
                let n_ref = sel2(und, u_ref, d_ref);
                let n_cur = mcur;
                let n_cand = sel2(und, mcur, d_cand);
                let n_cand_t = lanes::select(und, z, d_cand_t);
                let n_und_t = lanes::select(und, u_t, z);
                let n_rej = lanes::select(und, u_rej, d_rej);
                let undisturbed = or(und, adopt);
                let reject = lanes::and(not(undisturbed), le(n_rej, c.mag_max_rejection));
                let k = lanes::select(undisturbed, c.g_mag, c.g_mag_slow);
                // without rejection: the plain gain, no state of the logic changes
                let k = lanes::select(rej, k, c.g_mag);
                let rejected = lanes::and(rej, reject);
                // the heading gate, once readings have set the heading (`mag_gain`)
                let gate_on = lanes::and(rej, lanes::mask(|l| c.mag_heading_gate.0[l].is_finite()));
                let d =
                    [lp_v(p.mag_gate_lp[0], field[0], c.g_gate), lp_v(p.mag_gate_lp[1], field[1], c.g_gate)];
                p.mag_gate_lp = sel2(gate_on, d, p.mag_gate_lp);
                let lp = p.mag_lp;
                let (dot, cross) = (lp[0] * d[0] + lp[1] * d[1], lp[0] * d[1] - lp[1] * d[0]);
                let nm2 = (lp[0] * lp[0] + lp[1] * lp[1]) * (d[0] * d[0] + d[1] * d[1]);
                let inside = ge(dot * lanes::abs(dot), c.g_gate_cos2 * nm2);
                let slack = p.mag_gate_slack;
                let wide = lanes::mask(|l| {
                    slack.0[l] > 0.0
                        && fastmath::atan2(cross.0[l].abs(), dot.0[l]) <= c.mag_heading_gate.0[l] + slack.0[l]
                });
                let ready = lanes::and(gate_on, ge(p.mag_used_t, c.tau_mag));
                let rejected = or(rejected, lanes::and(ready, not(or(inside, wide))));
                // `inside` as the scalar path has it (true where the gate does not act)
                let inside = or(not(ready), inside);
                let drift = lanes::select(
                    lanes::and(c.bias_estimation, not(p.rested)),
                    c.bias_clip,
                    c.mag_gate_drift,
                );
                let widen = (drift + c.mag_gate_rate * lanes::sqrt(g.norm_squared())) * dt;
                let narrowed = lanes::select(inside, max_v(slack - c.mag_rejection_factor * widen, z), slack);
                let slack = lanes::select(rejected, slack + widen, narrowed);
                p.mag_gate_slack = lanes::select(gate_on, slack, p.mag_gate_slack);
                let used_t = lanes::pack_f64(|l| (p.mag_used_t.0[l] + dt.0[l]).min(c.tau_mag.0[l]));
                p.mag_used_t = lanes::select(lanes::and(gate_on, not(rejected)), used_t, p.mag_used_t);
                p.mag_ref = sel2(rej, n_ref, p.mag_ref);
                p.mag_cur = sel2(rej, n_cur, p.mag_cur);
                p.mag_cand = sel2(rej, n_cand, p.mag_cand);
                p.mag_cand_t = lanes::select(rej, n_cand_t, p.mag_cand_t);
                p.mag_undisturbed_t = lanes::select(rej, n_und_t, p.mag_undisturbed_t);
                p.mag_reject_t = lanes::select(rej, n_rej, p.mag_reject_t);
                // the first readings' gain
                let init = lanes::gt(p.k_mag_init, z);
                let ki = p.k_mag_init;
                let k = lanes::select(init, max_v(k, ki), k);
                let nki = ki / (ki + splat(1.0));
                let nki = lanes::select(lanes::lt(nki, c.g_mag), z, nki);
                let used = not(rejected);
                p.k_mag_init = lanes::select(lanes::and(init, used), nki, p.k_mag_init);
                let lp = [lp_v(p.mag_lp[0], field[0], k), lp_v(p.mag_lp[1], field[1], k)];
                p.mag_lp = sel2(used, lp, p.mag_lp);
                for (l, f) in flags.iter_mut().enumerate() {
                    if rejected.0[l] {
                        *f |= MAG_REJECTED;
                    }
                }
            }
            None => {
                for f in &mut flags {
                    *f |= MAG_REJECTED;
                }
            }
        }
        // 8. The output.
        p.out = with_heading_v(half_heading_v(p.mag_lp), &q6);
        (ok, flags)
    }

    fn quat(p: &ComplementaryLanes) -> Quaternion<V> {
        p.out
    }

    fn bias(p: &ComplementaryLanes) -> Vector3<V> {
        p.bias
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filters::{Dt, run};

    #[test]
    fn field_norm_and_dip_thresholds() {
        // At rest, level, north along +y: a field whose norm or dip moves past the thresholds
        // (10 %, 10°) is rejected once the current estimate has followed it (0.05 s), one within
        // them is used.
        let (g, a) = (Vector3::zeros(), Vector3::new(0.0, 0.0, 9.81));
        let field = |norm: f64, dip_deg: f64| {
            let d = dip_deg.to_radians();
            Vector3::new(0.0, norm * d.cos(), -norm * d.sin())
        };
        for (norm, dip, rejected) in [
            (50.0, 60.0, false),
            (54.0, 60.0, false),
            (56.0, 60.0, true),
            (44.0, 60.0, true),
            (50.0, 68.0, false),
            (50.0, 72.0, true),
            (50.0, 48.0, true),
        ] {
            let mut f = Complementary::default();
            f.update(&g, &a, Some(&field(50.0, 60.0)), 0.01);
            let mut flags = 0;
            for _ in 0..100 {
                flags = f.update(&g, &a, Some(&field(norm, dip)), 0.01);
            }
            assert_eq!(flags & MAG_REJECTED != 0, rejected, "norm {norm}, dip {dip}");
        }
    }

    #[test]
    fn heading_gate_rejects_a_turned_field_and_uses_a_scattered_one() {
        // A field turned 60° for 30 s with its norm and dip unchanged (only the gate can see
        // it; see `filters::gate_tests`). What leaks in before the gate's 1 s direction crosses
        // 20° (≈ 0.4 s of a 60° error at tau_mag 9 s) is the ~3° bound. The gyroscope is known
        // to be right (no bias estimation): the gate widens at 0.1°/s.
        use crate::filters::gate_tests::{SCATTERED, TURNED, turning_in_a_field};
        let run = |gate: Option<f64>, turn: &dyn Fn(usize) -> f64| {
            let s = ComplementarySettings {
                mag_heading_gate: gate,
                bias_estimation: false,
                ..Default::default()
            };
            turning_in_a_field(&mut Complementary::new(s), turn)
        };
        let (gated, rejected) = run(Some(20f64.to_radians()), &TURNED);
        let (plain, _) = run(None, &TURNED);
        assert!(gated < 4.0 && rejected > 2900, "gated: {gated}°, {rejected} rejected");
        assert!(plain > 40.0, "without the gate: {plain}°");
        // Readings scattered ±40° about the true direction (alternating) average out: used.
        let (err, rejected) = run(Some(20f64.to_radians()), &SCATTERED);
        assert!(err < 1.0 && rejected == 0, "scattered: {err}°, {rejected} rejected");
        // With bias estimation but no rest yet, the bias may be anything up to `bias_clip`
        // (2°/s): the gate widens that fast and the turned field is used within ~20 s.
        let (_, rejected) = turning_in_a_field(&mut Complementary::default(), &TURNED);
        assert!((1000..2900).contains(&rejected), "unrested: {rejected} rejected");
    }

    #[test]
    fn update_per_sample_equals_blocked_run() {
        // `update` is a block of one sample: the same numbers as the blocked driver, also with
        // missing rows and with the bias corrected in motion (which runs blocks of one).
        let n = 500;
        let nan = f64::NAN;
        let gyr: Vec<Vec3> =
            (0..n).map(|i| if i == 77 { [nan; 3] } else { [(i as f64 * 0.05).sin(), 0.3, -0.2] }).collect();
        let acc: Vec<Vec3> =
            (0..n).map(|i| if i == 90 { [nan; 3] } else { [0.3 * (i as f64).cos(), 0.2, 9.8] }).collect();
        let mag: Vec<Vec3> = (0..n).map(|i| [0.5 * (i as f64 * 0.3).sin(), 20.0, -40.0]).collect();
        // A fixed period, and per-sample spacings (gains per sample).
        let jittered: Vec<f64> = (0..n).map(|i| 0.01 + 0.002 * (i as f64 * 0.7).sin()).collect();
        for (dt, at) in [(Dt::Fixed(0.01), vec![0.01; n]), (Dt::PerSample(&jittered), jittered.clone())] {
            let job = Job { gyr: &gyr, acc: &acc, mag: Some(&mag), dt, q0: None };
            check_blocked_run(&job, &at);
        }
    }

    /// `update` sample by sample (spacings `dt`) against one blocked `run` of `job`.
    fn check_blocked_run(job: &Job<'_>, dt: &[f64]) {
        let (gyr, acc, mag, n) = (job.gyr, job.acc, job.mag.unwrap(), job.gyr.len());
        for motion in [None, Some(30.0)] {
            let settings = ComplementarySettings { tau_bias_motion: motion, ..Default::default() };
            let whole = run(&mut Complementary::new(settings.clone()), job, Frame::Enu).unwrap();
            let mut f = Complementary::new(settings);
            for i in 0..n {
                let v = |r: &Vec3| Vector3::from(*r);
                let flags = f.update(&v(&gyr[i]), &v(&acc[i]), Some(&v(&mag[i])), dt[i]);
                assert_eq!(flags, whole.flags[i], "row {i}");
                assert_eq!(row(&f.quat()), whole.quat[i], "row {i}");
                assert_eq!(f.bias(), Vector3::from(whole.bias[i]), "row {i}");
            }
        }
    }

    #[test]
    fn state_round_trips() {
        let mut f = Complementary::default();
        let (g, a, m) =
            (Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.5, 0.2, 9.7), Vector3::new(3.0, 20.0, -40.0));
        for _ in 0..500 {
            f.update(&g, &a, Some(&m), 0.01);
        }
        let s = f.state();
        assert_eq!(crate::filters::state::to_values(&s).len(), 40);
        let mut h = Complementary::default();
        h.set_state(&s).unwrap();
        assert_eq!(h.state(), s);
        assert_eq!(f.update(&g, &a, Some(&m), 0.01), h.update(&g, &a, Some(&m), 0.01));
        assert_eq!(f.quat(), h.quat());
    }
}
