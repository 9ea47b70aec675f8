//! Mahony's explicit complementary filter (R. Mahony, T. Hamel, J.-M. Pflimlin, "Nonlinear
//! complementary filters on the special orthogonal group", IEEE TAC 53(5), 2008): a PI
//! controller on the measurement error `e = â × v̂ + m̂ × ŵ`, where `v̂ = q* ⊗ ẑ ⊗ q` and
//! `ŵ = q* ⊗ b ⊗ q` are the predicted directions of gravity and of the field (reference
//! `b = (0, |h_xy|, h_z)` from `h = q ⊗ m̂ ⊗ q*`, north on y in ENU):
//! `ω_c = ω + k_p e + ∫k_i e dt`, discretised as a prediction `q⁻ = q ⊗ exp((ω + ∫k_i e) dt)`,
//! the error `e` evaluated at `q⁻`, then `q = q⁻ ⊗ exp(k_p e dt)`. The integral is minus the
//! bias estimate.

use super::{
    ACC_REJECTED, Filter, GYR_MISSING, MAG_REJECTED, Settings, bad, exp_step, initial, renorm, state_len,
    unknown,
};
use crate::error::Result;
use crate::rotation::quaternion::rotate_vec;
use nalgebra::{Quaternion, Vector3};

/// Mahony's filter: proportional gain `kp` (rad/s, default 0.3) and integral gain `ki`
/// (rad/s², default 0.001; larger integral gains let linear accelerations and magnetic
/// disturbances wind the bias estimate up — on BROAD ki = 0.1 tripled the error).
#[derive(Clone, Debug)]
pub struct Mahony {
    /// Proportional gain (rad/s per unit error).
    pub kp: f64,
    /// Integral gain (rad/s² per unit error).
    pub ki: f64,
    q: Quaternion<f64>,
    integral: Vector3<f64>,
    initialised: bool,
}

impl Default for Mahony {
    fn default() -> Self {
        Mahony {
            kp: 0.3,
            ki: 0.001,
            q: Quaternion::identity(),
            integral: Vector3::zeros(),
            initialised: false,
        }
    }
}

impl Settings for Mahony {
    fn set(&mut self, name: &str, v: f64) -> Result<()> {
        if !(v >= 0.0 && v.is_finite()) {
            return Err(bad(name, v, "a finite non-negative number"));
        }
        match name {
            "kp" => self.kp = v,
            "ki" => self.ki = v,
            _ => return Err(unknown(name, &["kp", "ki"])),
        }
        Ok(())
    }
}

impl Filter for Mahony {
    fn update(&mut self, gyr: &Vector3<f64>, acc: &Vector3<f64>, mag: Option<&Vector3<f64>>, dt: f64) -> u8 {
        let mag = mag.filter(|m| m.iter().all(|x| x.is_finite()) && m.norm_squared() > 0.0);
        if !self.initialised
            && let Some((q, _)) = initial(acc, mag)
        {
            self.q = q;
            self.initialised = true;
            return if mag.is_some() { 0 } else { MAG_REJECTED };
        }
        if !gyr.iter().all(|x| x.is_finite()) {
            return GYR_MISSING;
        }
        let mut flags = 0;
        let an = acc.norm();
        // Predict to this sample's time first, so the measurement is compared with the
        // orientation of the same instant (comparing with the previous estimate, as the usual
        // code does, lags by one sample: an error of ω·dt under rotation). A product of unit
        // quaternions is unit to rounding: the one renormalisation below covers both steps.
        let pred = self.q * exp_step(&((gyr + self.integral) * dt));
        if an > 0.0 && an.is_finite() {
            // The error is formed in the reference frame, `R e = R â × ẑ + R m̂ × b`
            // (cross products commute with rotations), and the correction applied there,
            // `q⁻ ⊗ exp(k_p e dt) = exp(k_p R e dt) ⊗ q⁻`: one rotation fewer on the update's
            // dependency chain than rotating ẑ and b into the sensor frame (measurably faster).
            let a_e = rotate_vec(&pred, &(acc / an));
            let mut e_n = Vector3::new(a_e.y, -a_e.x, 0.0);
            match mag {
                Some(m) => {
                    let h = rotate_vec(&pred, &(m / m.norm()));
                    let b = Vector3::new(0.0, (h.x * h.x + h.y * h.y).sqrt(), h.z); // no overflow risk: unit h
                    e_n += h.cross(&b);
                }
                None => flags |= MAG_REJECTED,
            }
            let e = rotate_vec(&pred.conjugate(), &e_n);
            self.integral += e * (self.ki * dt);
            // Integral first, then the proportional correction on top of the prediction.
            self.q = renorm(exp_step(&(e_n * (self.kp * dt))) * pred);
        } else {
            flags |= ACC_REJECTED | MAG_REJECTED;
            self.q = renorm(pred);
        }
        flags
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

    fn state(&self) -> Vec<f64> {
        let i = self.integral;
        vec![self.q.w, self.q.i, self.q.j, self.q.k, i.x, i.y, i.z, f64::from(u8::from(self.initialised))]
    }

    fn set_state(&mut self, s: &[f64]) -> Result<()> {
        state_len(s, 8)?;
        self.q = Quaternion::new(s[0], s[1], s[2], s[3]);
        self.integral = Vector3::new(s[4], s[5], s[6]);
        self.initialised = s[7] != 0.0;
        Ok(())
    }
}
