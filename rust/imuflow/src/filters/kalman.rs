//! A multiplicative (error-state) extended Kalman filter with a gyroscope-bias state whose
//! covariance is meant to be honest: the true attitude error should lie inside its 3σ.
//!
//! References: F. L. Markley, "Attitude error representations for Kalman filtering", J. Guid.
//! Control Dyn. 26(2), 2003 (the multiplicative error state); J. Solà, "Quaternion kinematics
//! for the error-state Kalman filter", arXiv:1711.02508, 2017, §7 (the error in the reference
//! frame, "global" error); A. M. Sabatini, "Quaternion-based extended Kalman filter for
//! determining orientation by inertial and magnetic sensing", IEEE TBME 53(7), 2006, and
//! "Kalman-filter-based orientation determination using inertial/magnetic sensors:
//! observability analysis and performance evaluation", Sensors 11, 2011 (adaptive
//! accelerometer noise, magnetometer decoupled from tilt); D. Laidig, T. Seel, "VQF: Highly
//! accurate IMU orientation estimation with bias estimation and magnetic disturbance
//! rejection", Information Fusion 91, 2023 (the specific force low-pass filtered in a
//! quasi-inertial frame, rest detection, field reference).
//!
//! **States.** Nominal orientation `q` (sensor → ENU) and bias `b`; error state
//! `x = [δθ, δb]` with `q_true = exp(δθ) ⊗ q` (δθ in ENU, rad) and `b_true = b + δb` (sensor
//! frame, rad/s); covariance `P` (6×6).
//!
//! **Prediction.** `q ← q ⊗ exp((ω − b)·dt)`; δθ is constant over the step but for the bias
//! error, `Φ = [[I, −R dt], [0, I]]` (`R` the rotation matrix of `q`). Process noise on δθ:
//! `(σ_g² + (k_ω·|ω − b|)²)·dt·I`, white gyroscope noise (`gyr_noise`) plus a
//! rate-proportional term (`gyr_rate_noise`) for the scale-factor and misalignment errors,
//! which grow with the rotation rate; on δb: `σ_b²·dt` (`bias_noise`).
//!
//! **Accelerometer.** The specific force is rotated into the reference frame with the
//! predicted `q` and low-pass filtered there (two first-order stages of `tau_acc/2`, mean delay
//! `tau_acc`), as VQF does in its almost-inertial frame: each correction of `q` also rotates
//! the filtered vector, so it stays in a frame that moves only with the gyroscope's errors, and
//! linear accelerations average out instead of being gated out. Its direction observes the
//! two tilt errors, `a/|a| ≈ ẑ + ẑ × δθ`, so `z = (a_y, −a_x)`, `H = [I₂, 0₂ₓ₄]`. Noise: the
//! direction error of the filtered vector, variance `σ_a² + (c·ℓ)²` with `σ_a = acc_noise`
//! (accelerometer bias and misalignment), `ℓ` the filtered level of `|a − a_lp|/g` (linear
//! acceleration) and `c = acc_lin_factor` what the low-pass leaves of it, grown at most
//! `acc_inflation_max`-fold; that error is correlated over `tau_acc`, so one update per
//! `tau_acc` is worth one independent reading: `R = (σ_a² + (c·ℓ)²)·tau_acc/dt`. Its gain on the
//! heading error and on the bias about the sensor's vertical is removed (gravity cannot
//! observe them).
//!
//! **Magnetometer (heading only).** The field in the estimated frame gives the heading
//! residual `ψ = atan2(m_x, m_y)`. A tilt error moves it too: to first order
//! `ψ = δθ_z + (v/h)·u·δθ`, with `u` the field's horizontal direction, `h` and `v` its
//! horizontal and downward parts (the `tan(dip)` coupling), so `H = [(v/h)u_x, (v/h)u_y, 1, 0₃]`
//! and the tilt uncertainty enters `S`. The attitude gain is then projected on the vertical,
//! so the magnetometer never changes the tilt. `R = (σ_m² + |H_tilt|²σ_ab²)·tau_mag/dt`: a
//! heading error `σ_m` (`mag_noise`) and the share of the accelerometer bias's tilt error
//! `σ_ab` (`acc_bias`, a "consider" error the filter cannot estimate), correlated over
//! `tau_mag`, as for the accelerometer. Fields
//! whose norm or dip departs from the learned reference (`mag_norm_th`, `mag_dip_th`) are
//! rejected; the reference follows accepted fields with `tau_mag_ref`.
//!
//! **Rest.** At rest (gyroscope and accelerometer within thresholds of their 0.5 s low-pass
//! values for 1.5 s, as in the complementary filter) a zero-rate update: the gyroscope reads
//! the bias, `z = ω = b + n`, `H = [0, I]`, `R = σ_r²/dt`; it observes all three bias axes, the
//! vertical one included, which nothing else does in 6D. The gravity magnitude (used to
//! normalise `ℓ` and for the optional `acc_gate`) is learned at rest.
//!
//! The updates of a step are sequential about the predicted state (each residual corrected to
//! first order by the corrections before it); their sum is applied once, `q ← exp(δθ) ⊗ q`,
//! `b ← b + δb` (clipped to `bias_clip`). The covariance updates are the Joseph form of the
//! projected gains in an equivalent form that needs only rank-2 or rank-1 products and keeps
//! `P` exactly symmetric (see `Kalman::downdate`). [`Kalman::sigma`] gives the standard
//! deviations of the tilt (`√(P₀₀ + P₁₁ + 2σ_ab²)`) and heading (`√P₂₂`) errors.

use super::rest::{RestDetector, RestThresholds};
use super::settings::{
    Settings, any, at_least_one, non_negative, off_or_non_negative, off_or_positive, positive,
};
use super::state::{checked, unit_state};
use super::{
    ACC_REJECTED, FieldTolerance, Filter, GYR_MISSING, MAG_REJECTED, MAX_READING, REST, exp_tiny,
    field_parts, finite, gain, initial, low_pass, mul_renorm, unit_factor,
};
use crate::error::Result;
use crate::fastmath;
use crate::rotation::quaternion::rotate_vec;
use nalgebra::{ArrayStorage, Matrix2, Matrix3, Matrix6, Quaternion, SMatrix, Vector2, Vector3, Vector6};

crate::settings! {
    /// Settings of [`Kalman`] (noise values are physical: one setting for every recording).
    KalmanSettings {
        /// Gyroscope white-noise density (rad/s/√Hz), default 0.002 (with margin for
        /// quantisation and vibration).
        gyr_noise: f64 = 0.002, positive;
        /// Rate-proportional gyroscope error (scale factor, misalignment): process-noise density
        /// `gyr_rate_noise·|ω|` (√s), default 0.006 (a consumer MEMS part's 0.5 % scale and 0.1°
        /// misalignment, accumulating over the ~1.5 s the accelerometer needs to correct them).
        gyr_rate_noise: f64 = 0.006, non_negative;
        /// Gyroscope-bias random walk (rad/s/√s), default 2e-5.
        bias_noise: f64 = 2e-5, non_negative;
        /// Direction error of the low-passed specific force without linear acceleration (rad),
        /// default 0.01 (≈ 10 mg of accelerometer bias).
        acc_noise: f64 = 0.01, positive;
        /// Tilt error of the accelerometer's bias, which the filter cannot observe (rad), default
        /// 0.02 (≈ 20 mg, a consumer MEMS part's turn-on bias): a "consider" term added to the
        /// reported tilt variance and, times the tilt's share of the heading residual, to the
        /// magnetometer's noise.
        acc_bias: f64 = 0.02, non_negative;
        /// Fraction of the linear-acceleration level (`|a − a_lp|/g`) left in the low-passed
        /// direction, default 0.3.
        acc_lin_factor: f64 = 0.3, non_negative;
        /// Largest growth of the accelerometer variance (bounded adaptivity), default 100.
        acc_inflation_max: f64 = 100.0, at_least_one;
        /// Mean delay of the specific force's low-pass in the quasi-inertial frame, and the
        /// correlation time of its error (s), default 1.5.
        tau_acc: f64 = 1.5, non_negative;
        /// Heading error of the magnetometer (rad: calibration residuals, field
        /// inhomogeneity indoors), default 0.1.
        mag_noise: f64 = 0.1, positive;
        /// Correlation time of the magnetometer's heading error (s), default 10.
        tau_mag: f64 = 10.0, non_negative;
        /// Initial bias standard deviation (rad/s), default 0.01.
        bias_init: f64 = 0.01, non_negative;
        /// Gravity (m/s²) until it is learned at rest, default 9.81.
        gravity: f64 = 9.81, positive;
        /// Largest bias estimated, per axis (rad/s), default 2°/s.
        bias_clip: f64 = 2f64.to_radians(), non_negative;
        /// Relative field-norm deviation rejected, default 0.1.
        mag_norm_th: f64 = 0.1, non_negative;
        /// Dip deviation rejected (rad), default 10°.
        mag_dip_th: f64 = 10f64.to_radians(), non_negative;
        /// Time constant of the learned field reference (s), default 20.
        tau_mag_ref: f64 = 20.0, non_negative;
        /// Innovation gate: readings are rejected while the heading residual of the field's
        /// direction low-pass filtered with `tau_mag_gate` exceeds this many standard deviations
        /// of the predicted heading (`√(H P Hᵀ + mag_noise²)`), or `None`: off. Default 3.
        mag_gate: Option<f64> = Some(3.0), off_or_positive;
        /// Time constant of the direction the gate tests (s), default 1: a field turned for a
        /// while is gated, readings scattered about the heading average out.
        tau_mag_gate: f64 = 1.0, non_negative;
        /// Skip the accelerometer update when `| |a| − g |` exceeds this (m/s²), or `None`, the
        /// default: off (the low-pass filter averages linear accelerations out).
        acc_gate: Option<f64> = None, off_or_non_negative;
        /// Rest detection and the zero-rate update, default on.
        rest_detection: bool = true, any;
        /// Gyroscope deviation from its low-pass value tolerated at rest (rad/s), default 2°/s.
        rest_th_gyr: f64 = 2f64.to_radians(), non_negative;
        /// Accelerometer deviation from its low-pass value tolerated at rest (m/s²), default 0.5.
        rest_th_acc: f64 = 0.5, non_negative;
        /// Time the thresholds must hold before rest is declared (s), default 1.5.
        rest_min_t: f64 = 1.5, non_negative;
        /// Low-pass time constant of the rest detector (s), default 0.5.
        tau_rest: f64 = 0.5, non_negative;
        /// White-noise density of the gyroscope in the zero-rate update at rest (rad/s/√Hz),
        /// default 0.001: at rest the reading is the bias plus this noise.
        rest_gyr_noise: f64 = 0.001, positive;
    }
}

crate::state! {
    /// The state of a [`Kalman`] filter.
    KalmanState {
        /// Orientation, sensor → ENU.
        q: Quaternion<f64>,
        /// Gyroscope-bias estimate, rad/s.
        bias: Vector3<f64>,
        /// Error covariance of `[δθ, δb]` (δθ in ENU, rad; δb rad/s), symmetric.
        p: Matrix6<f64>,
        /// The specific force in the reference frame, low-pass filtered (first stage), m/s².
        acc_lp1: Vector3<f64>,
        /// The same, second stage, m/s².
        acc_lp: Vector3<f64>,
        /// The filtered linear-acceleration level `(|a − a_lp|/g)²`.
        lin: f64,
        /// The gravity magnitude (learned at rest), m/s².
        g: f64,
        /// The learned field reference's (horizontal, vertical) parts.
        mag_ref: [f64; 2],
        /// Whether the filter was initialised (from the first samples or an orientation).
        initialised: bool,
        /// The rest detector.
        rest: RestDetector,
        /// The field's horizontal direction in the reference frame, low-pass filtered for the gate.
        mag_gate_dir: [f64; 2],
    }
}

/// The multiplicative EKF (see the module docs).
#[derive(Clone, Debug)]
pub struct Kalman {
    settings: KalmanSettings,
    q: Quaternion<f64>,
    bias: Vector3<f64>,
    /// The error covariance: only its lower triangle is kept (the upper one is scratch;
    /// `state` writes the mirrored matrix). Mirroring each step cost ~10 % of the update:
    /// scalar stores read back as pairs stall store forwarding.
    p: Matrix6<f64>,
    acc_lp1: Vector3<f64>,
    acc_lp: Vector3<f64>,
    lin: f64,
    g: f64,
    mag_ref: [f64; 2],
    initialised: bool,
    rest: RestDetector,
    mag_gate_dir: [f64; 2],
    gains: Gains,
}

/// Per-dt constants, recomputed only when the sample spacing or the settings change
/// (`exp_m1` per sample was ~5 % of the update, and divisions are slow).
#[derive(Clone, Debug)]
struct Gains {
    /// The `dt` they were computed for (NaN: none; `set_settings` resets it, so the settings
    /// need no place in the key).
    dt: f64,
    /// `1/dt` (the measurement noise variances are densities over `dt`).
    inv_dt: f64,
    /// `max(tau_acc, dt)/dt`: readings per correlation time of the accelerometer's error.
    acc_corr: f64,
    /// `max(tau_mag, dt)/dt`, the same for the magnetometer's error.
    mag_corr: f64,
    /// The gain of one low-pass stage of the specific force (`tau_acc/2`).
    acc: f64,
    rest: f64,
    mag_ref: f64,
    field: FieldTolerance,
    gate: f64,
    /// Products of settings the update used to form per sample (the same operations, once):
    /// `gyr_noise²`, `gyr_rate_noise²`, `bias_noise²·dt`, `acc_noise²`, `acc_lin_factor²`,
    /// `acc_noise²·acc_inflation_max`, `mag_noise²`.
    gyr_var: f64,
    rate_var: f64,
    qb: f64,
    acc_var: f64,
    lin_var: f64,
    acc_var_max: f64,
    mag_var: f64,
}

/// The rotation matrix of the unit `q` (`matrix_of`, built in place).
fn rotation(q: &Quaternion<f64>) -> Matrix3<f64> {
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    let (xx, yy, zz) = (x * x, y * y, z * z);
    let (xy, xz, yz) = (x * y, x * z, y * z);
    let (wx, wy, wz) = (w * x, w * y, w * z);
    #[rustfmt::skip]
    let r = Matrix3::new(
        1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
        2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
        2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy),
    );
    r
}

/// The inverse of a symmetric 3×3 matrix (its lower triangle is read) by cofactors, with one
/// division (nalgebra's general inverse divides each entry); `None` if singular.
fn sym_inverse(s: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let (a, b, c, d, e, f) = (s[(0, 0)], s[(1, 0)], s[(2, 0)], s[(1, 1)], s[(2, 1)], s[(2, 2)]);
    let (c00, c10, c20) = (d * f - e * e, c * e - b * f, b * e - c * d);
    let det = a * c00 + b * c10 + c * c20;
    if det == 0.0 {
        return None;
    }
    let k = 1.0 / det;
    let (c00, c10, c20) = (c00 * k, c10 * k, c20 * k);
    let (c11, c21, c22) = ((a * f - c * c) * k, (b * c - a * e) * k, (a * d - b * b) * k);
    Some(Matrix3::new(c00, c10, c20, c10, c11, c21, c20, c21, c22))
}

/// The last `R` rows of column `j` of `P − K₀Cᵀ + W` (`w` the column of `W`).
#[inline(always)]
fn update_column<const R: usize, const M: usize>(
    p: &mut Matrix6<f64>,
    j: usize,
    k0: &SMatrix<f64, 6, M>,
    c: &SMatrix<f64, 6, M>,
    w: &Vector6<f64>,
) {
    let k = |m: usize| k0.fixed_view::<R, 1>(6 - R, m) * c[(j, m)];
    let kc = (1..M).fold(k(0), |kc, m| kc + k(m));
    let col = p.fixed_view::<R, 1>(6 - R, j) + (w.fixed_rows::<R>(6 - R) - kc);
    p.fixed_view_mut::<R, 1>(6 - R, j).copy_from(&col);
}

/// Copies the lower triangle of `p` onto the upper one.
fn mirror(p: &mut Matrix6<f64>) {
    for j in 0..6 {
        for i in j + 1..6 {
            p[(j, i)] = p[(i, j)];
        }
    }
}

/// Initial standard deviation of the heading error when it comes from the first
/// magnetometer sample (rad).
const INIT_HEADING_STD: f64 = 0.5;

/// Column `j` of the symmetric `p` read from its lower triangle.
#[inline(always)]
fn column(p: &Matrix6<f64>, j: usize) -> Vector6<f64> {
    // (element by element: `from_fn` goes through an iterator nalgebra does not always inline)
    let l = |i: usize| if i >= j { p[(i, j)] } else { p[(j, i)] };
    Vector6::new(l(0), l(1), l(2), l(3), l(4), l(5))
}

impl Kalman {
    /// A filter with the given settings, initialised from the first samples.
    pub(crate) fn new(settings: KalmanSettings) -> Self {
        let g = settings.gravity;
        let mut k = Kalman {
            settings,
            q: Quaternion::identity(),
            bias: Vector3::zeros(),
            p: Matrix6::zeros(),
            acc_lp1: Vector3::new(0.0, 0.0, g),
            acc_lp: Vector3::new(0.0, 0.0, g),
            lin: 0.0,
            g,
            mag_ref: [0.0; 2],
            initialised: false,
            rest: RestDetector::default(),
            mag_gate_dir: [0.0, 1.0],
            gains: Gains {
                dt: f64::NAN,
                inv_dt: 0.0,
                acc_corr: 0.0,
                mag_corr: 0.0,
                acc: 0.0,
                rest: 0.0,
                mag_ref: 0.0,
                field: FieldTolerance::new(0.0, 0.0),
                gate: 0.0,
                gyr_var: 0.0,
                rate_var: 0.0,
                qb: 0.0,
                acc_var: 0.0,
                lin_var: 0.0,
                acc_var_max: 0.0,
                mag_var: 0.0,
            },
        };
        k.reset_covariance(0.05);
        k
    }

    /// The standard deviations (rad) of the tilt error, `√(P₀₀ + P₁₁ + 2σ_ab²)` (the
    /// inclination, with the unobservable accelerometer bias `σ_ab = acc_bias` per axis), and
    /// of the heading error, `√P₂₂`, from the covariance.
    pub fn sigma(&self) -> [f64; 2] {
        let (p, b) = (&self.p, self.settings.acc_bias);
        [(p[(0, 0)] + p[(1, 1)] + 2.0 * b * b).sqrt(), p[(2, 2)].sqrt()]
    }

    fn reset_covariance(&mut self, attitude_std: f64) {
        let b = self.settings.bias_init;
        self.p = Matrix6::from_diagonal(&Vector6::new(
            attitude_std * attitude_std,
            attitude_std * attitude_std,
            attitude_std * attitude_std,
            b * b,
            b * b,
            b * b,
        ));
    }

    /// The covariance update of a gain `K = Π K₀`: the Kalman gain `K₀ = C S⁻¹` (`C = PHᵀ`,
    /// `S = HPHᵀ + R`) with rows projected out, `Π = I − V`. Its Joseph form
    /// `P − KCᵀ − CKᵀ + KSKᵀ` equals `P − K₀Cᵀ + V K₀Cᵀ Vᵀ` exactly (it needs only `K₀S = C`,
    /// so it holds for the projected gains too); `w(j)` supplies column `j` of the last term.
    /// Only the lower triangle is kept up to date (column `j` is updated from row `j` rounded
    /// down to even: whole pairs vectorise), which keeps `P` exactly symmetric.
    #[inline(always)]
    fn downdate<const M: usize>(
        &mut self,
        k0: &SMatrix<f64, 6, M>,
        c: &SMatrix<f64, 6, M>,
        w: impl Fn(usize) -> Vector6<f64>,
    ) {
        for j in 0..2 {
            update_column::<6, M>(&mut self.p, j, k0, c, &w(j));
        }
        for j in 2..4 {
            update_column::<4, M>(&mut self.p, j, k0, c, &w(j));
        }
        for j in 4..6 {
            update_column::<2, M>(&mut self.p, j, k0, c, &w(j));
        }
    }

    /// The reset `q ← exp(δθ) ⊗ q`, `b ← b + δb` (clipped); the filtered specific force turns
    /// with the orientation (to first order), so it stays in the quasi-inertial frame.
    #[inline(always)] // (in the AVX2 build of the driver, as `update_tested`)
    fn apply(&mut self, dx: &Vector6<f64>) {
        let dth = Vector3::new(dx[0], dx[1], dx[2]);
        // A reference-frame correction, e ⊗ q, normalised by q's own factor (off the chain).
        self.q = (exp_tiny(&dth) * self.q) * unit_factor(&self.q);
        self.acc_lp1 += dth.cross(&self.acc_lp1);
        self.acc_lp += dth.cross(&self.acc_lp);
        let clip = self.settings.bias_clip;
        self.bias = (self.bias + Vector3::new(dx[3], dx[4], dx[5])).map(|b| b.clamp(-clip, clip));
    }

    #[inline(always)]
    fn update_gains(&mut self, dt: f64) {
        if self.gains.dt != dt {
            self.new_gains(dt);
        }
    }

    #[cold]
    fn new_gains(&mut self, dt: f64) {
        let s = &self.settings;
        let inv_dt = 1.0 / dt.max(1e-9);
        self.gains = Gains {
            dt,
            inv_dt,
            acc_corr: s.tau_acc.max(dt) * inv_dt,
            mag_corr: s.tau_mag.max(dt) * inv_dt,
            acc: gain(dt, 0.5 * s.tau_acc),
            rest: gain(dt, s.tau_rest),
            mag_ref: gain(dt, s.tau_mag_ref),
            field: FieldTolerance::new(s.mag_norm_th, s.mag_dip_th),
            gate: gain(dt, s.tau_mag_gate),
            gyr_var: s.gyr_noise * s.gyr_noise,
            rate_var: s.gyr_rate_noise * s.gyr_rate_noise,
            qb: s.bias_noise * s.bias_noise * dt,
            acc_var: s.acc_noise * s.acc_noise,
            lin_var: s.acc_lin_factor * s.acc_lin_factor,
            acc_var_max: s.acc_noise * s.acc_noise * s.acc_inflation_max,
            mag_var: s.mag_noise * s.mag_noise,
        };
    }

    /// The covariance prediction `P ← Φ P Φᵀ + Q`: the reference-frame error is constant over
    /// the step but for the bias error, `Φ = [[I, −B], [0, I]]` with `B = R dt` (`R` of the new
    /// `q`), applied blockwise on the lower triangle (P is symmetric; P21 = P12ᵀ is the block
    /// below the diagonal): P21 ← P21 − P22 Bᵀ, P11 ← P11 − P21ᵀBᵀ − B P21(new) + Q_g,
    /// P22 ← P22 + Q_b. Written out entry by entry, each the sum of the same products in the
    /// same order as the matrix product `P22 Bᵀ` and the dot products of columns it replaces
    /// (as small vectors of four lanes LLVM split them into scalars anyway, with more moves).
    #[inline(always)]
    fn predict_covariance(&mut self, rot: &Matrix3<f64>, w: &Vector3<f64>, dt: f64) {
        let pm = self.p;
        let l = |i: usize, j: usize| pm[(i, j)];
        // Bᵀ = Rᵀ dt: bt[k][i] = Bᵀ[k][i] = R[i][k]·dt.
        let bt: [[f64; 3]; 3] = std::array::from_fn(|k| std::array::from_fn(|i| rot[(i, k)] * dt));
        // P22 from its lower triangle.
        let p22 = |r: usize, m: usize| if r >= m { l(3 + r, 3 + m) } else { l(3 + m, 3 + r) };
        // N21 = P21 − P22 Bᵀ: n21[c][r] = P21[r][c] − Σ_m P22[r][m]·Bᵀ[m][c], summed in order.
        let n21: [[f64; 3]; 3] = std::array::from_fn(|c| {
            std::array::from_fn(|r| {
                l(3 + r, c) - ((p22(r, 0) * bt[0][c] + p22(r, 1) * bt[1][c]) + p22(r, 2) * bt[2][c])
            })
        });
        // White noise plus the rate-proportional error (scale factor, misalignment).
        let g = &self.gains;
        // Capped at π² rad² (no attitude information left), so absurd rates (|ω| ≳ 1e150,
        // where |ω|² overflows) keep P finite instead of poisoning it with inf.
        let qg = ((g.gyr_var + g.rate_var * w.norm_squared()) * dt).min(std::f64::consts::PI.powi(2));
        // P11 −= D, D[i][j] = P21[:, i]·Bᵀ[:, j] + Bᵀ[:, i]·N21[:, j] (each dot product summed in
        // order), on the lower triangle.
        for j in 0..3 {
            for i in j..3 {
                let d = ((l(3, i) * bt[0][j] + l(4, i) * bt[1][j]) + l(5, i) * bt[2][j])
                    + ((bt[0][i] * n21[j][0] + bt[1][i] * n21[j][1]) + bt[2][i] * n21[j][2]);
                // (`x − d` is `x + (−d)` bit for bit)
                self.p[(i, j)] = if i == j { l(i, j) + (qg - d) } else { l(i, j) - d };
            }
        }
        for (c, n) in n21.iter().enumerate() {
            for r in 0..3 {
                self.p[(3 + r, c)] = n[r];
            }
        }
        let qb = g.qb;
        for i in 3..6 {
            self.p[(i, i)] += qb;
        }
    }

    /// Rest: gyroscope and accelerometer within their thresholds of their low-pass values (and
    /// the gyroscope's low-pass value a plausible bias) for `rest_min_t`.
    #[inline(always)] // (in the AVX2 build of the driver, as `update_tested`)
    fn rest_detect(&mut self, gyr: &Vector3<f64>, acc: &Vector3<f64>, dt: f64) -> bool {
        let s = &self.settings;
        if !s.rest_detection {
            return false;
        }
        let th = RestThresholds {
            gyr: s.rest_th_gyr,
            acc: s.rest_th_acc,
            bias_clip: s.bias_clip,
            min_t: s.rest_min_t,
        };
        self.rest.update(gyr, acc, dt, self.gains.rest, &th)
    }

    /// Zero-rate update at rest: the gyroscope reads the bias, `z = b + n`, `H = [0, I]`; the
    /// first update of a step, so the correction `dx` is still zero and is set. The gravity
    /// magnitude is learned here too.
    #[inline(never)] // (rare; inlined, the whole update came out slower)
    fn rest_update(&mut self, gyr: &Vector3<f64>, acc: &Vector3<f64>, dx: &mut Vector6<f64>) {
        self.g = low_pass(self.g, acc.norm(), self.gains.rest);
        // Rare (only at rest): the whole P12 column block is read, so mirror first.
        mirror(&mut self.p);
        let r = self.settings.rest_gyr_noise.powi(2) * self.gains.inv_dt;
        let y = gyr - self.bias;
        let cols = &self.p.data.0;
        // (the blocks copied from P's columns: `into_owned` of a view copies through an iterator)
        let p22 = |c: usize| [cols[c][3], cols[c][4], cols[c][5]];
        let sm =
            Matrix3::from_array_storage(ArrayStorage([p22(3), p22(4), p22(5)])) + Matrix3::identity() * r;
        let Some(si) = sym_inverse(&sm) else { return };
        let c = SMatrix::<f64, 6, 3>::from_array_storage(ArrayStorage([cols[3], cols[4], cols[5]]));
        let k = c * si;
        self.downdate(&k, &c, |_| Vector6::zeros());
        *dx = k * y;
    }

    /// The accelerometer update, `rot` the rotation matrix of `q` before the correction `dx`
    /// of this step so far (to which its own is added).
    #[inline(always)] // (in the AVX2 build of the driver, as `update_tested`)
    fn acc_update(&mut self, acc: &Vector3<f64>, rot: &Matrix3<f64>, dx: &mut Vector6<f64>) -> bool {
        let n2 = acc.norm_squared();
        // A reading beyond MAX_READING would overflow once rotated: no direction to use.
        if n2.is_nan() || n2 <= 0.0 || acc.amax() > MAX_READING {
            return false;
        }
        let s = &self.settings;
        if let Some(gate) = s.acc_gate
            && (n2.sqrt() - self.g).abs() > gate
        {
            return false;
        }
        // The specific force in the reference frame and its low-pass (two stages).
        let ag = rot * acc;
        let kl = self.gains.acc;
        self.acc_lp1 = low_pass(self.acc_lp1, ag, kl);
        self.acc_lp = low_pass(self.acc_lp, self.acc_lp1, kl);
        let e = ag - self.acc_lp;
        self.lin = low_pass(self.lin, e.norm_squared() / (self.g * self.g), kl);
        let gs = &self.gains;
        let r = (gs.acc_var + gs.lin_var * self.lin).min(gs.acc_var_max) * gs.acc_corr;
        let ln2 = self.acc_lp.norm_squared();
        if ln2 <= 0.0 {
            return false;
        }
        // In the reference frame `a/|a| − ẑ ≈ ẑ × δθ = (−δθ_y, δθ_x, 0)`: the filtered direction
        // observes the two tilt errors directly, `z = (a_y, −a_x)`, `H = [I₂, 0]`, noise `r I₂`
        // (isotropic noise stays isotropic when rotated), so `C = P[:, :2]`.
        let a = self.acc_lp * (1.0 / ln2.sqrt());
        let a = a + dx.fixed_rows::<3>(0).cross(&a);
        let z = Vector2::new(a.y, -a.x);
        // P's first two columns (`into_owned` of a view copies through an iterator nalgebra
        // does not inline).
        let cols = &self.p.data.0;
        let mut c = SMatrix::<f64, 6, 2>::from_array_storage(ArrayStorage([cols[0], cols[1]]));
        c[(0, 1)] = c[(1, 0)]; // (only the lower triangle is up to date)
        let (s00, s10, s11) = (c[(0, 0)] + r, c[(1, 0)], c[(1, 1)] + r);
        let det = s00 * s11 - s10 * s10;
        if det == 0.0 {
            return false;
        }
        let k = 1.0 / det;
        let (i00, i10, i11) = (s11 * k, -s10 * k, s00 * k);
        let si = Matrix2::new(i00, i10, i10, i11);
        // K₀ = C S⁻¹ column by column (S⁻¹ symmetric; nalgebra's product is ~2× the instructions).
        let (c0, c1) = (c.column(0), c.column(1));
        let k0 = SMatrix::<f64, 6, 2>::from_columns(&[c0 * i00 + c1 * i10, c0 * i10 + c1 * i11]);
        // Gravity says nothing about the heading (the accelerometer only tilts, as the
        // magnetometer only turns) nor about the bias about the vertical `v` (else linear
        // accelerations walk it, through correlations, and the heading drifts): the gain is
        // projected, `Π = I − V`, `V = diag(ẑẑᵀ, vvᵀ)` (the bias is in the sensor frame).
        let v = rot.row(2).transpose();
        let t = si * z;
        let kd = c0 * t.x + c1 * t.y;
        let db = Vector3::new(kd[3], kd[4], kd[5]);
        let db = db - v * v.dot(&db);
        *dx += Vector6::new(kd[0], kd[1], 0.0, db.x, db.y, db.z);
        // V K₀Cᵀ Vᵀ = U S⁻¹ Uᵀ with U = V C: row 2 of C, and v·(vᵀC_b) in the bias rows.
        let e2 = c.row(2).transpose();
        let rb = c.fixed_rows::<3>(3).tr_mul(&v);
        let (t2, tb) = (si * e2, si * rb);
        let (a22, ab2, abb) = (e2.dot(&t2), rb.dot(&t2), rb.dot(&tb));
        let u2 = Vector6::new(0.0, 0.0, a22, ab2 * v.x, ab2 * v.y, ab2 * v.z);
        let ub = Vector6::new(0.0, 0.0, ab2, abb * v.x, abb * v.y, abb * v.z);
        self.downdate(&k0, &c, |j| match j {
            0 | 1 => Vector6::zeros(),
            2 => u2,
            _ => ub * v[j - 3],
        });
        true
    }

    /// The magnetometer update, `rot` and `dx` as in [`Kalman::acc_update`].
    #[inline(always)] // (in the AVX2 build of the driver, as `update_tested`)
    fn mag_update(&mut self, mag: &Vector3<f64>, rot: &Matrix3<f64>, dx: &mut Vector6<f64>) -> bool {
        // The field in the corrected frame, to first order in the correction so far.
        let m = rot * mag;
        let m = m + dx.fixed_rows::<3>(0).cross(&m);
        let cur = field_parts(&m);
        let n2 = m.norm_squared(); // (from m, not from the square root in `cur`)
        if n2.is_nan() || n2 <= 0.0 {
            return false;
        }
        let h2 = m.x * m.x + m.y * m.y;
        if h2 >= 1e-12 * n2 {
            let (inv, kg, d) = (1.0 / h2.sqrt(), self.gains.gate, self.mag_gate_dir);
            self.mag_gate_dir = [low_pass(d[0], m.x * inv, kg), low_pass(d[1], m.y * inv, kg)];
        }
        if self.mag_ref == [0.0, 0.0] {
            self.mag_ref = cur;
        }
        if !self.gains.field.close(cur, self.mag_ref) {
            return false;
        }
        if h2 < 1e-12 * n2 {
            return false;
        }
        // Heading residual: rotating the estimate by ψ about the vertical turns the field
        // north. To first order ψ = δθ_z + (v/h)·u·δθ (u = (m_x, m_y)/h, v = −m_z): a tilt
        // error about the field's horizontal direction reads as tan(dip) times as much heading.
        let psi = fastmath::atan2(m.x, m.y);
        let ct = -m.z / h2;
        let (hx, hy) = (ct * m.x, ct * m.y);
        let sb = self.settings.acc_bias;
        let r = (self.gains.mag_var + (hx * hx + hy * hy) * sb * sb) * self.gains.mag_corr;
        let c = column(&self.p, 0) * hx + column(&self.p, 1) * hy + column(&self.p, 2);
        let hph = hx * c[0] + hy * c[1] + c[2];
        if let Some(n) = self.settings.mag_gate {
            // The innovation gate on the filtered direction's residual (the field's norm and dip
            // may be right while its direction is turned).
            let d = self.mag_gate_dir;
            let psi_lp = fastmath::atan2(d[0], d[1]);
            if psi_lp * psi_lp > n * n * (hph + self.gains.mag_var) {
                return false;
            }
        }
        let kr = self.gains.mag_ref;
        self.mag_ref = [low_pass(self.mag_ref[0], cur[0], kr), low_pass(self.mag_ref[1], cur[1], kr)];
        let sv = hph + r;
        let k = 1.0 / sv;
        let k0 = c * k;
        // The magnetometer may only turn the estimate about the vertical: the tilt rows of the
        // gain are projected out, `V = diag(I₂, 0₄)`, and V K₀Cᵀ Vᵀ = u uᵀ/S with u = V C.
        *dx += Vector6::new(0.0, 0.0, k0[2], k0[3], k0[4], k0[5]) * psi;
        let u = Vector6::new(c[0], c[1], 0.0, 0.0, 0.0, 0.0);
        let ku = u * k;
        self.downdate(&k0, &c, |j| if j < 2 { ku * u[j] } else { Vector6::zeros() });
        true
    }
}

impl Default for Kalman {
    fn default() -> Self {
        Kalman::new(KalmanSettings::default())
    }
}

impl Filter for Kalman {
    type Settings = KalmanSettings;
    type State = KalmanState;

    fn with_settings(settings: KalmanSettings) -> Result<Self> {
        settings.validate()?;
        Ok(Kalman::new(settings))
    }

    fn settings(&self) -> &KalmanSettings {
        &self.settings
    }

    fn set_settings(&mut self, settings: KalmanSettings) -> Result<()> {
        settings.validate()?;
        self.settings = settings;
        // The gains were derived from the old settings.
        self.gains.dt = f64::NAN;
        Ok(())
    }

    fn update(&mut self, gyr: &Vector3<f64>, acc: &Vector3<f64>, mag: Option<&Vector3<f64>>, dt: f64) -> u8 {
        self.update_tested(gyr, acc, mag, dt, [finite(gyr), finite(acc), mag.is_some_and(finite)])
    }

    /// The update itself, with the rows' finiteness as `run_rows` tested it.
    #[inline(always)]
    fn update_tested(
        &mut self,
        gyr: &Vector3<f64>,
        acc: &Vector3<f64>,
        mag: Option<&Vector3<f64>>,
        dt: f64,
        [gyr_ok, acc_ok, mag_ok]: [bool; 3],
    ) -> u8 {
        let mag = mag.filter(|m| mag_ok && m.norm_squared() > 0.0);
        if !self.initialised
            && let Some((q, with_mag)) = initial(acc, mag)
        {
            self.q = q;
            self.initialised = true;
            self.reset_covariance(0.05);
            // The heading of one magnetometer sample is uncertain (noise, and tan(dip) times the
            // first sample's tilt error): a wide prior lets the first readings average it.
            self.p[(2, 2)] = INIT_HEADING_STD * INIT_HEADING_STD;
            if !with_mag {
                // Heading unknown without the field: variance 1 about the sensor's z axis,
                // written in the reference frame, lets the first readings set it.
                let z = rotate_vec(&q, &Vector3::z());
                let s2 = 0.05 * 0.05;
                let p11 = Matrix3::identity() * s2 + z * z.transpose() * (1.0 - s2);
                self.p.fixed_view_mut::<3, 3>(0, 0).copy_from(&p11);
            }
            self.acc_lp = rotate_vec(&q, acc);
            self.acc_lp1 = self.acc_lp;
            if let Some(m) = mag {
                let mr = rotate_vec(&q, m);
                self.mag_ref = field_parts(&mr);
            }
            self.mag_gate_dir = [0.0, 1.0];
            return if mag.is_some() { 0 } else { MAG_REJECTED };
        }
        if !gyr_ok {
            return GYR_MISSING;
        }
        self.update_gains(dt);
        let w = gyr - self.bias;
        self.q = mul_renorm(self.q, exp_tiny(&(w * dt)));
        let rot = rotation(&self.q);
        self.predict_covariance(&rot, &w, dt);
        // Sequential updates, all linearised about the predicted state: each adds its
        // correction to `dx`, with its residual corrected to first order by the previous ones
        // (as if the state had been reset in between), and the sum is applied once.
        let mut dx = Vector6::zeros();
        let mut flags = 0;
        if acc_ok && self.rest_detect(gyr, acc, dt) {
            self.rest_update(gyr, acc, &mut dx);
            flags |= REST;
        }
        if !(acc_ok && self.acc_update(acc, &rot, &mut dx)) {
            flags |= ACC_REJECTED;
        }
        match mag {
            Some(m) if self.mag_update(m, &rot, &mut dx) => {}
            _ => flags |= MAG_REJECTED,
        }
        if flags & (REST | ACC_REJECTED | MAG_REJECTED) != ACC_REJECTED | MAG_REJECTED {
            self.apply(&dx);
        }
        flags
    }

    fn quat(&self) -> Quaternion<f64> {
        self.q
    }

    fn bias(&self) -> Vector3<f64> {
        self.bias
    }

    fn sigma(&self) -> Option<[f64; 2]> {
        Some(Kalman::sigma(self))
    }

    fn set_orientation(&mut self, q: &Quaternion<f64>) {
        self.q = *q;
        self.initialised = true;
        self.reset_covariance(0.01);
        self.acc_lp = Vector3::new(0.0, 0.0, self.g);
        self.acc_lp1 = self.acc_lp;
        self.mag_gate_dir = [0.0, 1.0];
    }

    fn state(&self) -> KalmanState {
        let mut p = self.p;
        mirror(&mut p);
        KalmanState {
            q: self.q,
            bias: self.bias,
            p,
            acc_lp1: self.acc_lp1,
            acc_lp: self.acc_lp,
            lin: self.lin,
            g: self.g,
            mag_ref: self.mag_ref,
            initialised: self.initialised,
            rest: self.rest.clone(),
            mag_gate_dir: self.mag_gate_dir,
        }
    }

    fn set_state(&mut self, s: &KalmanState) -> Result<()> {
        checked(s)?;
        self.q = unit_state(&s.q, "q")?;
        self.bias = s.bias;
        self.p = s.p;
        self.acc_lp1 = s.acc_lp1;
        self.acc_lp = s.acc_lp;
        self.lin = s.lin;
        self.g = s.g;
        self.mag_ref = s.mag_ref;
        self.initialised = s.initialised;
        self.rest = s.rest.clone();
        self.mag_gate_dir = s.mag_gate_dir;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_rate_update_estimates_the_vertical_bias_at_rest() {
        let b = Vector3::new(0.01, -0.02, 0.015);
        let acc = Vector3::new(0.0, 0.0, 9.81);
        let mut k = Kalman::default();
        let mut rest = 0;
        for _ in 0..1000 {
            rest = k.update(&b, &acc, None, 0.01) & REST;
        }
        assert_eq!(rest, REST);
        assert!((k.bias() - b).amax() < 1e-4, "{:?}", k.bias());
        // Without rest detection gravity cannot see the bias about the vertical.
        let s = KalmanSettings { rest_detection: false, ..KalmanSettings::default() };
        let mut k = Kalman::new(s);
        for _ in 0..1000 {
            assert_eq!(k.update(&b, &acc, None, 0.01) & REST, 0);
        }
        assert!((k.bias().z - b.z).abs() > 0.01, "{:?}", k.bias());
    }

    #[test]
    fn gravity_is_learned_at_rest() {
        let mut k = Kalman::default();
        let (z, acc) = (Vector3::zeros(), Vector3::new(0.0, 0.3, 9.87));
        for _ in 0..1000 {
            k.update(&z, &acc, None, 0.01);
        }
        assert!((k.g - acc.norm()).abs() < 1e-6, "{}", k.g);
    }

    #[test]
    fn heading_jacobian_is_the_derivative_of_the_residual() {
        // ψ(δθ) = atan2 of the field turned by −δθ: its finite-difference gradient at 0 is
        // H = [−m_z m_x/h², −m_z m_y/h², 1] (the tan(dip) coupling of a tilt error).
        let m = Vector3::new(12.0, 17.0, -41.0);
        let psi = |d: Vector3<f64>| {
            let r = rotation(&exp_tiny(&(-d)));
            let v = r * m;
            v.x.atan2(v.y)
        };
        let h2 = m.x * m.x + m.y * m.y;
        let want = [-m.z * m.x / h2, -m.z * m.y / h2, 1.0];
        for (i, w) in want.iter().enumerate() {
            let mut d = Vector3::zeros();
            d[i] = 1e-6;
            let g = (psi(d) - psi(-d)) / 2e-6;
            assert!((g - w).abs() < 1e-6, "{i}: {g} vs {w}");
        }
    }

    #[test]
    fn sigma_is_the_covariance() {
        let k = Kalman::default();
        let s = k.sigma();
        let b = k.settings.acc_bias;
        assert!((s[0] - (2.0 * 0.05f64.powi(2) + 2.0 * b * b).sqrt()).abs() < 1e-15);
        assert_eq!(Filter::sigma(&k), Some(s));
    }

    #[test]
    fn innovation_gate_rejects_a_turned_field_and_uses_a_scattered_one() {
        // See `filters::gate_tests` and the complementary filter's test of the same name. The
        // gyroscope is known to be right (bias_init 0.001 rad/s): the predicted heading's variance
        // grows slowly while readings are rejected. (With the default 0.01 rad/s, 0.6°/s, its 3σ
        // passes 60° after ~25 s of rejection: the gate reopens as the covariance says it must.)
        use crate::filters::gate_tests::{SCATTERED, TURNED, turning_in_a_field};
        let run = |gate: Option<f64>, turn: &dyn Fn(usize) -> f64| {
            let s = KalmanSettings { mag_gate: gate, bias_init: 0.001, ..Default::default() };
            turning_in_a_field(&mut Kalman::new(s), turn)
        };
        let (gated, rejected) = run(Some(3.0), &TURNED);
        let (plain, _) = run(None, &TURNED);
        assert!(gated < 6.0 && rejected > 2500, "gated: {gated}°, {rejected} rejected");
        assert!(plain > 30.0, "without the gate: {plain}°");
        let (err, rejected) = run(Some(3.0), &SCATTERED);
        assert!(err < 2.0 && rejected == 0, "scattered: {err}°, {rejected} rejected");
    }

    #[test]
    fn acceleration_gate_skips_the_update() {
        let s = KalmanSettings { acc_gate: Some(1.0), ..KalmanSettings::default() };
        let mut k = Kalman::new(s);
        let z = Vector3::zeros();
        k.update(&z, &Vector3::new(0.0, 0.0, 9.81), None, 0.01);
        let f = k.update(&z, &Vector3::new(0.0, 0.0, 12.0), None, 0.01);
        assert_eq!(f & ACC_REJECTED, ACC_REJECTED);
        let f = k.update(&z, &Vector3::new(0.3, 0.0, 9.81), None, 0.01);
        assert_eq!(f & ACC_REJECTED, 0);
    }
}
