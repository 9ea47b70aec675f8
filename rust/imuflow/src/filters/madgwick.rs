//! Madgwick's gradient-descent filter (S. Madgwick, A. Harrison, R. Vaidyanathan, "Estimation
//! of IMU and MARG orientation using a gradient descent algorithm", ICORR 2011).
//!
//! `q̇ = ½ q ⊗ ω − β ∇f/|∇f|` with `f = [q* ⊗ ẑ ⊗ q − â ; q* ⊗ b ⊗ q − m̂]`. The magnetic
//! reference `b` is the measured field rotated into the earth frame, `h = q ⊗ m̂ ⊗ q*`, with its
//! horizontal part turned to north: `b = (0, |h_xy|, h_z)` in ENU. (Ports that build `b` from
//! doubled intermediate terms without halving them mis-scale it by two.) The gradient of
//! `½|q* ⊗ d ⊗ q − s|²` is `−2·d ⊗ q ⊗ e` for the residual `e`, used for both terms.

use super::lanes::{self, LaneKernel, M, V, splat};
use super::settings::{Settings, non_negative};
use super::state::{checked, unit_state};
use super::{ACC_REJECTED, Filter, MAG_REJECTED, begin, renorm};
use crate::error::Result;
use crate::rotation::quaternion::rotate_vec;
use nalgebra::{Quaternion, Vector3};

crate::settings! {
    /// Settings of [`Madgwick`].
    MadgwickSettings {
        /// Gradient-descent gain β (rad/s), default 0.1.
        beta: f64 = 0.1, non_negative;
    }
}

crate::state! {
    /// The state of a [`Madgwick`] filter.
    MadgwickState {
        /// Orientation, sensor → ENU.
        q: Quaternion<f64>,
        /// Whether the orientation was set (from the first samples or explicitly).
        initialised: bool,
    }
}

/// Madgwick's filter (see the module docs).
#[derive(Clone, Debug)]
pub struct Madgwick {
    settings: MadgwickSettings,
    q: Quaternion<f64>,
    initialised: bool,
}

impl Default for Madgwick {
    fn default() -> Self {
        Madgwick { settings: MadgwickSettings::default(), q: Quaternion::identity(), initialised: false }
    }
}

fn pure(v: &Vector3<f64>) -> Quaternion<f64> {
    Quaternion::from_parts(0.0, *v)
}

/// Madgwick's gradient `Jᵀf` of the residual `f = q* ⊗ d ⊗ q − s` (eqs. 20–21 and 29–30 of the
/// 2010 report): his `f` writes its diagonal terms with `|q| = 1` (e.g. `½ − q₂² − q₃²`), so his
/// Jacobian is that of the homogeneous form, whose gradient of `½|f|²` is `−2·d ⊗ q ⊗ f`, less
/// `2 d qᵀ`: the gradient less its part along `q`, `2q(d·f)`. (Without that part the normalised
/// step differs from the paper's by up to 1.45× for the same β.)
#[inline]
pub fn residual_gradient(q: &Quaternion<f64>, d: &Vector3<f64>, s: &Vector3<f64>) -> Quaternion<f64> {
    let e = rotate_vec(&q.conjugate(), d) - s;
    pure(d) * q * pure(&e) * -2.0 - q * (2.0 * d.dot(&e))
}

impl Filter for Madgwick {
    type Settings = MadgwickSettings;
    type State = MadgwickState;

    fn with_settings(settings: MadgwickSettings) -> Result<Self> {
        settings.validate()?;
        Ok(Madgwick { settings, ..Default::default() })
    }

    fn settings(&self) -> &MadgwickSettings {
        &self.settings
    }

    fn set_settings(&mut self, settings: MadgwickSettings) -> Result<()> {
        settings.validate()?;
        self.settings = settings;
        Ok(())
    }

    fn update(&mut self, gyr: &Vector3<f64>, acc: &Vector3<f64>, mag: Option<&Vector3<f64>>, dt: f64) -> u8 {
        let mag = match begin(&mut self.q, &mut self.initialised, gyr, acc, mag) {
            Ok(mag) => mag,
            Err(flags) => return flags,
        };
        let mut flags = 0;
        // Gyroscope step first (Madgwick's first-order integration), then the gradient step
        // evaluated at the prediction for this sample's time: evaluating it at the previous
        // estimate, as the usual code does, lags by one sample (an error of ω·dt in rotation).
        let step = self.q + self.q * pure(gyr) * (0.5 * dt);
        let q = if step.norm_squared() < 1e290 {
            renorm(step)
        } else {
            // ω·dt beyond ~1e300 overflows the sum: the same step as q ⊗ unit(1, ω·dt/2).
            let inc = Quaternion::from_parts(1.0, gyr * (0.5 * dt));
            renorm(self.q * crate::rotation::quaternion::unit(&inc))
        };
        let mut qdot = Quaternion::new(0.0, 0.0, 0.0, 0.0);
        let an = acc.norm();
        if an > 0.0 && an.is_finite() {
            let a = acc / an;
            let mut grad = residual_gradient(&q, &Vector3::z(), &a);
            match mag {
                Some(m) => {
                    let m = m / m.norm();
                    let h = rotate_vec(&q, &m);
                    let b = Vector3::new(0.0, (h.x * h.x + h.y * h.y).sqrt(), h.z); // no overflow risk: unit h
                    grad += residual_gradient(&q, &b, &m);
                }
                None => flags |= MAG_REJECTED,
            }
            let gn = grad.norm();
            if gn > 0.0 {
                qdot -= grad * (self.settings.beta / gn);
            }
        } else {
            flags |= ACC_REJECTED | MAG_REJECTED;
        }
        self.q = renorm(q + qdot * dt);
        flags
    }

    const LANE_KERNEL: bool = true;

    fn lanes(
        filters: &mut [Self],
        jobs: &[super::Job<'_>],
        frame: crate::orientation::Frame,
        sink: &mut lanes::Sink<'_>,
    ) -> Option<[bool; lanes::LANES]> {
        Some(lanes::run_group(filters, jobs, frame, sink))
    }

    fn quat(&self) -> Quaternion<f64> {
        self.q
    }

    fn set_orientation(&mut self, q: &Quaternion<f64>) {
        self.q = *q;
        self.initialised = true;
    }

    fn state(&self) -> MadgwickState {
        MadgwickState { q: self.q, initialised: self.initialised }
    }

    fn set_state(&mut self, s: &MadgwickState) -> Result<()> {
        checked(s)?;
        (self.q, self.initialised) = (unit_state(&s.q, "q")?, s.initialised);
        Ok(())
    }
}

/// [`Madgwick`]'s state and settings in lanes.
#[derive(Clone, Debug)]
pub struct MadgwickLanes {
    q: Quaternion<V>,
    initialised: M,
}

fn pure_v(v: &Vector3<V>) -> Quaternion<V> {
    Quaternion::from_parts(splat(0.0), *v)
}

/// [`residual_gradient`] lane-wise: the same operations in the same order.
#[inline(always)]
fn residual_gradient_v(q: &Quaternion<V>, d: &Vector3<V>, s: &Vector3<V>) -> Quaternion<V> {
    let e = lanes::rotate_vec(&q.conjugate(), d) - s;
    lanes::qmul(&lanes::qmul(&pure_v(d), q), &pure_v(&e)) * splat(-2.0) - q * (splat(2.0) * d.dot(&e))
}

impl LaneKernel for Madgwick {
    type Pack = MadgwickLanes;
    /// β per lane.
    type Params = V;

    fn pack(f: &[Self]) -> (MadgwickLanes, V) {
        let p =
            MadgwickLanes { q: lanes::pack_quat(|l| f[l].q), initialised: lanes::mask(|l| f[l].initialised) };
        (p, lanes::pack_f64(|l| f[l].settings.beta))
    }

    fn unpack(p: &MadgwickLanes, _: &V, l: usize, into: &mut Self) {
        into.q = lanes::lane_quat(&p.q, l);
        into.initialised = p.initialised.0[l];
    }

    fn repack(p: &mut MadgwickLanes, _: &mut V, l: usize, from: &Self) {
        lanes::set_quat(&mut p.q, l, &from.q);
        p.initialised.0[l] = from.initialised;
    }

    /// [`Madgwick::update`]'s common case: initialised, gyroscope and accelerometer finite with
    /// a non-zero reading, the field (9D) usable, a non-zero gradient.
    #[inline(always)]
    fn step(
        p: &mut MadgwickLanes,
        beta: &V,
        gyr: &Vector3<V>,
        acc: &Vector3<V>,
        mag: Option<&Vector3<V>>,
        dt: V,
    ) -> (M, [u8; lanes::LANES]) {
        let mut ok = lanes::and(p.initialised, lanes::finite3(gyr));
        let q = p.q + lanes::qmul(&p.q, &pure_v(gyr)) * (splat(0.5) * dt);
        let q = q * lanes::unit_factor(&q);
        let mut qdot = Quaternion::new(splat(0.0), splat(0.0), splat(0.0), splat(0.0));
        let an = acc.norm();
        ok = lanes::and(ok, lanes::and(lanes::gt(an, splat(0.0)), lanes::finite3(acc)));
        let a = acc / an;
        let mut grad = residual_gradient_v(&q, &Vector3::z(), &a);
        let flags = match mag {
            Some(m) => {
                let n2 = m.norm_squared();
                ok = lanes::and(ok, lanes::and(lanes::finite3(m), lanes::gt(n2, splat(0.0))));
                let m = m / m.norm();
                let h = lanes::rotate_vec(&q, &m);
                let b = Vector3::new(splat(0.0), lanes::sqrt(h.x * h.x + h.y * h.y), h.z);
                grad += residual_gradient_v(&q, &b, &m);
                0
            }
            None => MAG_REJECTED,
        };
        let gn = grad.norm();
        ok = lanes::and(ok, lanes::gt(gn, splat(0.0)));
        qdot -= grad * (*beta / gn);
        let q = q + qdot * dt;
        p.q = q * lanes::unit_factor(&q);
        (ok, [flags; lanes::LANES])
    }

    fn quat(p: &MadgwickLanes) -> Quaternion<V> {
        p.q
    }

    fn bias(_: &MadgwickLanes) -> Vector3<V> {
        Vector3::new(splat(0.0), splat(0.0), splat(0.0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_finite_differences() {
        let q = Quaternion::new(0.8, 0.3, -0.4, 0.2).normalize();
        let d = Vector3::new(0.0, 0.6, -0.8);
        let s = Vector3::new(0.1, 0.5, -0.7);
        let cost = |q: &Quaternion<f64>| 0.5 * (rotate_vec(&q.conjugate(), &d) - s).norm_squared();
        // rotate_vec assumes a unit quaternion; differentiate the quadratic form q*⊗d⊗q instead.
        let cost_raw = |q: &Quaternion<f64>| 0.5 * ((q.conjugate() * pure(&d) * q).imag() - s).norm_squared();
        assert!((cost(&q) - cost_raw(&q)).abs() < 1e-12);
        // The homogeneous form's gradient is Madgwick's plus 2q(d·f).
        let e = rotate_vec(&q.conjugate(), &d) - s;
        let g = residual_gradient(&q, &d, &s) + q * (2.0 * d.dot(&e));
        for k in 0..4 {
            let mut dq = Quaternion::new(0.0, 0.0, 0.0, 0.0);
            dq.coords[k] = 1e-6;
            let fd = (cost_raw(&(q + dq)) - cost_raw(&(q - dq))) / 2e-6;
            assert!((fd - g.coords[k]).abs() < 1e-6, "{k}: {fd} vs {}", g.coords[k]);
        }
    }
}
