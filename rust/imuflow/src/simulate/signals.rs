//! Ideal sensor signals of a motion: what a perfect IMU would read.
//!
//! * Angular rate (gyroscope): `ω_k = log(q_k* ⊗ q_{k+1}) / δt`, the constant body rate that
//!   carries `q_k` to `q_{k+1}` over `[t_k, t_{k+1}]`. It is the exact inverse of the strapdown
//!   step `q_{k+1} = q_k ⊗ exp(ω_k δt)`, so integrating ideal rates returns the truth to rounding.
//! * Specific force (accelerometer): `a_S = q* ⊗ (a_G − g_G) ⊗ q` (seed eq. 11 inverted), with
//!   `g_G = (0, 0, −g)` in ENU and `(0, 0, +g)` in NED: at rest the axis pointing up reads `+g`.
//! * Magnetic field (magnetometer): `m_S = q* ⊗ m_G ⊗ q`, with `m_G` from the field strength,
//!   the inclination (dip, positive downwards) and the declination (east of north).

use crate::error::{Error, Result, check_rate};
use crate::rotation::quaternion::{Quat, Vec3, exp_rotvec, log_rotvec, quat, rotate_vec};
use nalgebra::Vector3;

/// The global frame: ENU (x east, y north, z up) or NED (x north, y east, z down).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Frame {
    /// East, north, up (the default).
    #[default]
    Enu,
    /// North, east, down.
    Ned,
}

/// The Earth's magnetic field at the place of the recording.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MagneticField {
    /// Field strength, any unit (µT in the defaults). Default 50.
    pub strength: f64,
    /// Inclination (dip) in rad, positive when the field points below the horizon. Default 1.15 (66°).
    pub dip: f64,
    /// Declination in rad, positive east of true north. Default 0.
    pub declination: f64,
}

impl Default for MagneticField {
    fn default() -> Self {
        MagneticField { strength: 50.0, dip: 66f64.to_radians(), declination: 0.0 }
    }
}

/// The gravity vector `g_G` (m/s²) of the frame: pointing down.
pub fn gravity_vector(frame: Frame, g: f64) -> Vec3 {
    match frame {
        Frame::Enu => [0.0, 0.0, -g],
        Frame::Ned => [0.0, 0.0, g],
    }
}

/// The magnetic field vector `m_G` in the frame.
pub fn field_vector(frame: Frame, f: &MagneticField) -> Vec3 {
    let (si, ci) = f.dip.sin_cos();
    let (sd, cd) = f.declination.sin_cos();
    let (north, east, down) = (f.strength * ci * cd, f.strength * ci * sd, f.strength * si);
    match frame {
        Frame::Enu => [east, north, -down],
        Frame::Ned => [north, east, down],
    }
}

/// Body angular rates (rad/s) of an orientation sequence at `rate` Hz: row `k` is the rate over
/// `[t_k, t_{k+1}]`. The last row uses `next` (the orientation one sample after the end) when
/// given, and repeats the previous rate otherwise; a single sample has zero rate.
pub fn body_rate(q: &[Quat], next: Option<Quat>, rate: f64) -> Vec<Vec3> {
    let n = q.len();
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let b = if k + 1 < n { Some(q[k + 1]) } else { next };
        match b {
            Some(b) => {
                let w = log_rotvec(&relative(&q[k], &b)) * rate;
                out.push([w.x, w.y, w.z]);
            }
            None => out.push(if k > 0 { out[k - 1] } else { [0.0; 3] }),
        }
    }
    out
}

/// `p* ⊗ q`, written as `(p_w q_w + p_v·q_v, p_w q_v − q_w p_v − p_v × q_v)` so that equal
/// inputs give exactly zero vector part (a sensor at rest reads exactly zero rate).
#[inline]
fn relative(p: &Quat, q: &Quat) -> nalgebra::Quaternion<f64> {
    let (pv, qv) = (Vector3::new(p[1], p[2], p[3]), Vector3::new(q[1], q[2], q[3]));
    nalgebra::Quaternion::from_parts(p[0] * q[0] + pv.dot(&qv), qv * p[0] - pv * q[0] - pv.cross(&qv))
}

/// Strapdown integration `q_{k+1} = q_k ⊗ exp(ω_k δt)` from `q0`: the inverse of [`body_rate`].
pub fn integrate(q0: Quat, gyr: &[Vec3], rate: f64) -> Vec<Quat> {
    let mut out = Vec::with_capacity(gyr.len());
    let mut q = quat(&q0);
    for w in gyr {
        out.push([q.w, q.i, q.j, q.k]);
        q *= exp_rotvec(&(Vector3::from(*w) / rate));
    }
    out
}

/// Linear acceleration (m/s²) of sampled positions by finite differences: the central second
/// difference `(p_{k+1} − 2p_k + p_{k−1}) / δt²` inside, the second-order one-sided
/// `(2p_0 − 5p_1 + 4p_2 − p_3) / δt²` at each end (N ≥ 4); fewer than 3 samples give zeros and
/// 3 samples share their one central value.
pub fn acceleration_of(pos: &[Vec3], rate: f64) -> Vec<Vec3> {
    let n = pos.len();
    let r2 = rate * rate;
    let comb = |c: &[(usize, f64)]| -> Vec3 {
        let mut a = [0.0; 3];
        for &(i, w) in c {
            for j in 0..3 {
                a[j] += w * pos[i][j] * r2;
            }
        }
        a
    };
    if n < 3 {
        return vec![[0.0; 3]; n];
    }
    let mut out: Vec<Vec3> = (0..n)
        .map(|k| {
            let k = k.clamp(1, n - 2);
            comb(&[(k - 1, 1.0), (k, -2.0), (k + 1, 1.0)])
        })
        .collect();
    if n >= 4 {
        out[0] = comb(&[(0, 2.0), (1, -5.0), (2, 4.0), (3, -1.0)]);
        out[n - 1] = comb(&[(n - 1, 2.0), (n - 2, -5.0), (n - 3, 4.0), (n - 4, -1.0)]);
    }
    out
}

/// Specific force in the sensor frame: `q* ⊗ (a_G − g_G) ⊗ q` for each row.
pub fn specific_force(q: &[Quat], acc_global: &[Vec3], g_g: Vec3) -> Vec<Vec3> {
    q.iter()
        .zip(acc_global)
        .map(|(q, a)| {
            let f = Vector3::new(a[0] - g_g[0], a[1] - g_g[1], a[2] - g_g[2]);
            let v = rotate_vec(&quat(q).conjugate(), &f);
            [v.x, v.y, v.z]
        })
        .collect()
}

/// A global-frame vector seen in the sensor frame: `q* ⊗ v_G ⊗ q` for each row.
pub fn in_sensor_frame(q: &[Quat], v_g: Vec3) -> Vec<Vec3> {
    let v = Vector3::from(v_g);
    q.iter()
        .map(|q| {
            let r = rotate_vec(&quat(q).conjugate(), &v);
            [r.x, r.y, r.z]
        })
        .collect()
}

/// Checks a motion's orientation and position samples and returns unit quaternions.
pub fn checked_motion(q: &[Quat], pos: &[Vec3], rate: f64) -> Result<Vec<Quat>> {
    check_rate("rate", rate)?;
    if q.len() != pos.len() {
        return Err(Error::Length { args: ("quat", "pos"), got: (q.len(), pos.len()) });
    }
    if q.is_empty() {
        return Err(Error::Value { arg: "quat", msg: "expected at least one sample, got none.".into() });
    }
    if let Some(k) = pos.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
        return Err(Error::NonFinite { arg: "pos", row: k });
    }
    q.iter()
        .enumerate()
        .map(|(k, r)| {
            if !r.iter().all(|x| x.is_finite()) {
                return Err(Error::NonFinite { arg: "quat", row: k });
            }
            let n = quat(r).norm();
            if n == 0.0 {
                return Err(Error::ZeroNorm { arg: "quat", row: k });
            }
            Ok([r[0] / n, r[1] / n, r[2] / n, r[3] / n])
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::quaternion::rotation_angle;

    #[test]
    fn strapdown_of_ideal_rates_returns_the_truth() {
        let q: Vec<Quat> = (0..500)
            .map(|k| {
                let t = k as f64 * 0.01;
                let v = Vector3::new((1.3 * t).sin(), 2.0 * (0.7 * t).cos(), 0.5 * t);
                let e = exp_rotvec(&v);
                [e.w, e.i, e.j, e.k]
            })
            .collect();
        let w = body_rate(&q, None, 100.0);
        let back = integrate(q[0], &w, 100.0);
        for (a, b) in q.iter().zip(&back) {
            assert!(rotation_angle(&(quat(a).conjugate() * quat(b))) < 1e-11);
        }
    }

    #[test]
    fn rest_reads_plus_g_up_in_both_frames() {
        let id = [[1.0, 0.0, 0.0, 0.0]];
        let up = specific_force(&id, &[[0.0; 3]], gravity_vector(Frame::Enu, 9.81));
        assert_eq!(up[0], [0.0, 0.0, 9.81]);
        let down = specific_force(&id, &[[0.0; 3]], gravity_vector(Frame::Ned, 9.81));
        assert_eq!(down[0], [0.0, 0.0, -9.81]);
    }

    #[test]
    fn finite_differences_are_exact_on_cubics() {
        let p: Vec<Vec3> = (0..10).map(|k| [(k as f64 * 0.1).powi(3), 0.0, 0.0]).collect();
        let a = acceleration_of(&p, 10.0);
        for (k, r) in a.iter().enumerate() {
            assert!((r[0] - 6.0 * k as f64 * 0.1).abs() < 1e-9, "{k}: {}", r[0]);
        }
    }
}
