//! Mahony's explicit complementary filter (R. Mahony, T. Hamel, J.-M. Pflimlin, "Nonlinear
//! complementary filters on the special orthogonal group", IEEE TAC 53(5), 2008): a PI
//! controller on the measurement error `e = â × v̂ + m̂ × ŵ`, where `v̂ = q* ⊗ ẑ ⊗ q` and
//! `ŵ = q* ⊗ b ⊗ q` are the predicted directions of gravity and of the field (reference
//! `b = (0, |h_xy|, h_z)` from `h = q ⊗ m̂ ⊗ q*`, north on y in ENU; `|h_xy|` is taken from the
//! previous update, which keeps its square root off the dependency chain):
//! `ω_c = ω + k_p e + ∫k_i e dt`, discretised as a prediction `q⁻ = q ⊗ exp((ω + ∫k_i e) dt)`,
//! the error `e` evaluated at `q⁻`, then `q = q⁻ ⊗ exp(k_p e dt)`. The integral is minus the
//! bias estimate.

use super::lanes::{self, LaneKernel, M, V, splat};
use super::settings::{Settings, non_negative};
use super::state::{checked, unit_state};
use super::{ACC_REJECTED, Filter, Job, MAG_REJECTED, Output, begin, exp_tiny, mul_renorm, run_rows_blocked};
use crate::error::Result;
use crate::orientation::Frame;
use crate::rotation::matrix::matrix_of;
use nalgebra::{Quaternion, Vector3};

crate::settings! {
    /// Settings of [`Mahony`].
    MahonySettings {
        /// Proportional gain `k_p` (rad/s per unit error), default 0.3.
        kp: f64 = 0.3, non_negative;
        /// Integral gain `k_i` (rad/s² per unit error), default 0.001: larger integral gains let
        /// linear accelerations and magnetic disturbances wind the bias estimate up (on BROAD
        /// `ki = 0.1` tripled the error).
        ki: f64 = 0.001, non_negative;
    }
}

crate::state! {
    /// The state of a [`Mahony`] filter.
    MahonyState {
        /// Orientation, sensor → ENU.
        q: Quaternion<f64>,
        /// The integral term `∫k_i e dt` (rad/s): minus the gyroscope-bias estimate.
        integral: Vector3<f64>,
        /// `|h_xy|` of the field reference at the previous update (0 before the first reading).
        h_xy: f64,
        /// Whether the orientation was set (from the first samples or explicitly).
        initialised: bool,
    }
}

/// Mahony's filter (see the module docs).
#[derive(Clone, Debug)]
pub struct Mahony {
    settings: MahonySettings,
    q: Quaternion<f64>,
    integral: Vector3<f64>,
    /// `|h_xy|` of the previous update (0 before the first field reading).
    h_xy: f64,
    initialised: bool,
}

impl Default for Mahony {
    fn default() -> Self {
        Mahony {
            settings: MahonySettings::default(),
            q: Quaternion::identity(),
            integral: Vector3::zeros(),
            h_xy: 0.0,
            initialised: false,
        }
    }
}

/// `|(hx, hy)|` for the first field reading of [`Mahony`] (kept out of line: see its use).
#[cold]
#[inline(never)]
fn horizontal(hx: f64, hy: f64) -> f64 {
    (hx * hx + hy * hy).sqrt()
}

impl Filter for Mahony {
    type Settings = MahonySettings;
    type State = MahonyState;

    fn with_settings(settings: MahonySettings) -> Result<Self> {
        settings.validate()?;
        Ok(Mahony { settings, ..Default::default() })
    }

    fn settings(&self) -> &MahonySettings {
        &self.settings
    }

    fn set_settings(&mut self, settings: MahonySettings) -> Result<()> {
        settings.validate()?;
        self.settings = settings;
        Ok(())
    }

    // The update loads the input rows with wide loads that stall on the driver's per-row copies
    // still in flight: blocked inputs avoid that.
    fn run_rows(&mut self, job: &Job<'_>, frame: Frame, out: &mut Output, start: usize, inf: &mut bool) {
        run_rows_blocked(self, job, frame, out, start, inf);
    }

    fn update(&mut self, gyr: &Vector3<f64>, acc: &Vector3<f64>, mag: Option<&Vector3<f64>>, dt: f64) -> u8 {
        let mag = match begin(&mut self.q, &mut self.initialised, gyr, acc, mag) {
            Ok(mag) => mag,
            Err(flags) => return flags,
        };
        let mut flags = 0;
        let an = acc.norm();
        // Predict to this sample's time first, so the measurement is compared with the
        // orientation of the same instant (comparing with the previous estimate, as the usual
        // code does, lags by one sample: an error of ω·dt under rotation). A product of unit
        // quaternions is unit to rounding: one renormalisation, by the Newton factor of the
        // previous estimate (`mul_renorm`: off the dependency chain), covers both steps.
        let pred = mul_renorm(self.q, exp_tiny(&((gyr + self.integral) * dt)));
        if an > 0.0 && an.is_finite() {
            // The rows of R(q⁻) are the reference axes seen from the sensor: v̂ is the last,
            // h = R m̂ is three dot products, and ŵ = Rᵀb = |h_xy| n̂ + h_z v̂ (n̂ the middle row),
            // so m̂ × ŵ is formed from m̂ × n̂ and m̂ × v̂ before the square root is known: no
            // rotation on the update's dependency chain (measurably faster than rotating into
            // either frame).
            let r = matrix_of(&[pred.w, pred.i, pred.j, pred.k]);
            let (east, north, up) = (
                Vector3::new(r[0], r[1], r[2]),
                Vector3::new(r[3], r[4], r[5]),
                Vector3::new(r[6], r[7], r[8]),
            );
            let mut e = (acc / an).cross(&up);
            match mag {
                Some(m) => {
                    let m = m / m.norm();
                    let (hx, hy, hz) = (east.dot(&m), north.dot(&m), up.dot(&m));
                    // The reference's horizontal magnitude as of the previous update (it changes
                    // only as the tilt estimate does), so the square root leaves the chain; the
                    // first reading has no previous one (a call, so not a select on the chain).
                    let h_xy = if self.h_xy > 0.0 { self.h_xy } else { horizontal(hx, hy) };
                    self.h_xy = (hx * hx + hy * hy).sqrt(); // no overflow risk: unit h
                    e += m.cross(&north) * h_xy + m.cross(&up) * hz;
                }
                None => flags |= MAG_REJECTED,
            }
            self.integral += e * (self.settings.ki * dt);
            // Integral first, then the proportional correction on top of the prediction.
            self.q = pred * exp_tiny(&(e * (self.settings.kp * dt)));
        } else {
            flags |= ACC_REJECTED | MAG_REJECTED;
            self.q = pred;
        }
        flags
    }

    const LANE_KERNEL: bool = true;

    fn lanes(
        filters: &mut [Self],
        jobs: &[Job<'_>],
        frame: Frame,
        sink: &mut lanes::Sink<'_>,
    ) -> Option<[bool; lanes::LANES]> {
        Some(lanes::run_group(filters, jobs, frame, sink))
    }

    fn quat(&self) -> Quaternion<f64> {
        self.q
    }

    fn bias(&self) -> Vector3<f64> {
        -self.integral
    }

    fn set_orientation(&mut self, q: &Quaternion<f64>) {
        self.q = *q;
        self.initialised = true;
    }

    fn state(&self) -> MahonyState {
        MahonyState { q: self.q, integral: self.integral, h_xy: self.h_xy, initialised: self.initialised }
    }

    fn set_state(&mut self, s: &MahonyState) -> Result<()> {
        checked(s)?;
        self.q = unit_state(&s.q, "q")?;
        (self.integral, self.h_xy, self.initialised) = (s.integral, s.h_xy, s.initialised);
        Ok(())
    }
}

/// [`Mahony`]'s state and settings in lanes.
#[derive(Clone, Debug)]
pub struct MahonyLanes {
    q: Quaternion<V>,
    integral: Vector3<V>,
    h_xy: V,
    initialised: M,
}

impl LaneKernel for Mahony {
    type Pack = MahonyLanes;
    /// `(kp, ki)` per lane.
    type Params = (V, V);

    fn pack(f: &[Self]) -> (MahonyLanes, (V, V)) {
        let p = MahonyLanes {
            q: lanes::pack_quat(|l| f[l].q),
            integral: lanes::pack_vec(|l| f[l].integral),
            h_xy: lanes::pack_f64(|l| f[l].h_xy),
            initialised: lanes::mask(|l| f[l].initialised),
        };
        (p, (lanes::pack_f64(|l| f[l].settings.kp), lanes::pack_f64(|l| f[l].settings.ki)))
    }

    fn unpack(p: &MahonyLanes, _: &(V, V), l: usize, into: &mut Self) {
        into.q = lanes::lane_quat(&p.q, l);
        into.integral = lanes::lane_vec(&p.integral, l);
        into.h_xy = p.h_xy.0[l];
        into.initialised = p.initialised.0[l];
    }

    fn repack(p: &mut MahonyLanes, _: &mut (V, V), l: usize, from: &Self) {
        lanes::set_quat(&mut p.q, l, &from.q);
        lanes::set_vec(&mut p.integral, l, &from.integral);
        p.h_xy.0[l] = from.h_xy;
        p.initialised.0[l] = from.initialised;
    }

    /// [`Mahony::update`]'s common case: initialised, inputs finite with a non-zero
    /// accelerometer (and usable field in 9D, after the first reading), both exponentials by
    /// their series.
    #[inline(always)]
    fn step(
        p: &mut MahonyLanes,
        &(kp, ki): &(V, V),
        gyr: &Vector3<V>,
        acc: &Vector3<V>,
        mag: Option<&Vector3<V>>,
        dt: V,
    ) -> (M, [u8; lanes::LANES]) {
        let mut ok = lanes::and(p.initialised, lanes::finite3(gyr));
        let an = acc.norm();
        let (step, small) = lanes::exp_tiny(&((gyr + p.integral) * dt));
        let pred = lanes::qmul(&p.q, &step) * lanes::unit_factor(&p.q);
        ok = lanes::and(ok, lanes::and(small, lanes::and(lanes::gt(an, splat(0.0)), lanes::finite3(acc))));
        let r = matrix_v(&pred);
        let (east, north, up) =
            (Vector3::new(r[0], r[1], r[2]), Vector3::new(r[3], r[4], r[5]), Vector3::new(r[6], r[7], r[8]));
        let mut e = (acc / an).cross(&up);
        let flags = match mag {
            Some(m) => {
                let n2 = m.norm_squared();
                ok = lanes::and(ok, lanes::and(lanes::finite3(m), lanes::gt(n2, splat(0.0))));
                let m = m / m.norm();
                let (hx, hy, hz) = (east.dot(&m), north.dot(&m), up.dot(&m));
                let now = lanes::sqrt(hx * hx + hy * hy);
                let h_xy = lanes::select(lanes::gt(p.h_xy, splat(0.0)), p.h_xy, now);
                p.h_xy = now;
                e += m.cross(&north) * h_xy + m.cross(&up) * hz;
                0
            }
            None => MAG_REJECTED,
        };
        p.integral += e * (ki * dt);
        let (corr, small) = lanes::exp_tiny(&(e * (kp * dt)));
        p.q = lanes::qmul(&pred, &corr);
        (lanes::and(ok, small), [flags; lanes::LANES])
    }

    fn quat(p: &MahonyLanes) -> Quaternion<V> {
        p.q
    }

    fn bias(p: &MahonyLanes) -> Vector3<V> {
        -p.integral
    }
}

/// `matrix_of` (rotation/matrix.rs) lane-wise, the same operations in the same order.
#[inline(always)]
fn matrix_v(q: &Quaternion<V>) -> [V; 9] {
    let (w, x, y, z) = (q.w, q.i, q.j, q.k);
    let s = splat(2.0);
    let one = splat(1.0);
    let (xx, yy, zz) = (x * x, y * y, z * z);
    let (xy, xz, yz) = (x * y, x * z, y * z);
    let (wx, wy, wz) = (w * x, w * y, w * z);
    [
        one - s * (yy + zz),
        s * (xy - wz),
        s * (xz + wy),
        s * (xy + wz),
        one - s * (xx + zz),
        s * (yz - wx),
        s * (xz - wy),
        s * (yz + wx),
        one - s * (xx + yy),
    ]
}
