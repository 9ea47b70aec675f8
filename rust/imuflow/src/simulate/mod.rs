//! IMU simulator: from a ground-truth motion to what an IMU with a realistic error model would
//! measure, deterministic for a given seed.
//!
//! * [`motion`]: ground-truth motions (the seed's Fig. 8 pitch test, smooth random 3D motion,
//!   rest);
//! * [`signals`]: ideal gyroscope, accelerometer and magnetometer signals (seed eq. 11:
//!   `a_S = q* ⊗ (a_G − g_G) ⊗ q`, `m_S = q* ⊗ m_G ⊗ q`) and the strapdown step they invert;
//! * [`error_model`]: bias, bias instability, white noise from a noise density (seed eq. 2,
//!   `ARW = σ·√δt`), scale factor, misalignment, saturation (seed §II.1's ±5 g), quantisation,
//!   bandwidth, hard/soft iron, magnetic disturbances, dropped samples, timestamp jitter;
//! * [`rng`]: the seeded random streams.
//!
//! ```
//! use imuflow::simulate::{Frame, ImuErrors, MagneticField, seed_fig8, simulate};
//! let motion = seed_fig8(10.0, 100.0, 1.0, 4.0, 2.0, [1.0, 0.0, 0.0, 0.0]).unwrap();
//! let s = simulate(&motion, Frame::Enu, 9.81, &MagneticField::default(), &ImuErrors::mems(), 7).unwrap();
//! assert_eq!(s.gyr.len(), 1000);
//! // At rest at the start, the gyroscope reads its bias (plus noise and drift).
//! let bias = s.truth[0].bias;
//! assert!((s.gyr[0][1] - bias[1]).abs() < 0.01);
//! ```

pub mod arm;
pub mod error_model;
pub mod motion;
pub mod rng;
pub mod signals;
pub mod walking;

pub use error_model::{Disturbance, ImuErrors, SensorErrors, SensorTruth};
pub use motion::{Motion, MotionView, random_motion, seed_fig8, stationary};
pub use signals::{Frame, MagneticField};

use crate::error::{Error, Result};
use crate::rotation::quaternion::{Vec3, quat, rotate_vec};
use nalgebra::Vector3;
use rng::Rng;

/// Ideal signals of a motion, one row per sample.
#[derive(Clone, Debug)]
pub struct Ideal {
    /// Body angular rate, rad/s (row `k`: the rate over `[t_k, t_{k+1}]`).
    pub gyr: Vec<Vec3>,
    /// Specific force, m/s², sensor frame.
    pub acc: Vec<Vec3>,
    /// Magnetic field, field unit, sensor frame.
    pub mag: Vec<Vec3>,
}

/// The ideal signals of `motion` (see [`signals`]); `gravity` in m/s².
pub fn ideal<'a>(
    motion: impl Into<MotionView<'a>>,
    frame: Frame,
    gravity: f64,
    field: &MagneticField,
) -> Result<Ideal> {
    let motion: MotionView<'a> = motion.into();
    let q = signals::checked_motion(motion.quat, motion.pos, motion.rate)?;
    if !(gravity.is_finite() && gravity >= 0.0) {
        return Err(Error::Value { arg: "gravity", msg: format!("expected m/s² ≥ 0, got {gravity}.") });
    }
    if !(field.strength.is_finite() && field.dip.is_finite() && field.declination.is_finite()) {
        return Err(Error::Value {
            arg: "field",
            msg: "expected finite strength, dip and declination.".into(),
        });
    }
    let fd;
    let acc_g = match motion.acc {
        Some(a) => {
            if a.len() != q.len() {
                return Err(Error::Length { args: ("quat", "acc"), got: (q.len(), a.len()) });
            }
            if let Some(k) = a.iter().position(|r| !r.iter().all(|x| x.is_finite())) {
                return Err(Error::NonFinite { arg: "acc", row: k });
            }
            a
        }
        None => {
            fd = signals::acceleration_of(motion.pos, motion.rate);
            &fd
        }
    };
    let next = match motion.next_quat {
        Some(n) if !n.iter().all(|x| x.is_finite()) || quat(&n).norm() == 0.0 => {
            return Err(Error::ZeroNorm { arg: "next_quat", row: 0 });
        }
        Some(n) => {
            let u = quat(&n).normalize();
            Some([u.w, u.i, u.j, u.k])
        }
        None => None,
    };
    let gyr = || signals::body_rate(&q, next, motion.rate);
    let acc = || signals::specific_force(&q, acc_g, signals::gravity_vector(frame, gravity));
    let mag = || signals::in_sensor_frame(&q, signals::field_vector(frame, field));
    let (gyr, (acc, mag)) = if crate::num_threads() > 1 && q.len() > 1 << 15 {
        crate::batch::pool().install(|| rayon::join(gyr, || rayon::join(acc, mag)))
    } else {
        (gyr(), (acc(), mag()))
    };
    // Finite inputs whose derivatives leave the float range (positions near 1e300, a rate whose
    // square overflows): refused, naming what to change, rather than signals of inf and NaN.
    let beyond = |v: &[Vec3]| v.iter().position(|r| !r.iter().all(|x| x.is_finite()));
    let hz = if motion.rate < 1e6 { format!("{}", motion.rate) } else { format!("{:e}", motion.rate) };
    if let Some(k) = beyond(&gyr) {
        return Err(Error::Value {
            arg: "rate",
            msg: format!(
                "the orientations at {hz} Hz give an angular rate beyond the float range in row {k}."
            ),
        });
    }
    if let Some(k) = beyond(&acc) {
        // From positions, the second differences scale with the rate squared.
        let arg = match motion.acc {
            Some(_) => "acc",
            None if !(motion.rate * motion.rate).is_finite() => "rate",
            None => "pos",
        };
        return Err(Error::Value {
            arg,
            msg: format!(
                "the motion at {hz} Hz gives a specific force beyond the float range in row {k} \
                 (accelerations of physical motions stay far below)."
            ),
        });
    }
    Ok(Ideal { gyr, acc, mag })
}

/// A simulated recording with the truth of every error term.
#[derive(Clone, Debug)]
pub struct Simulated {
    /// Ideal and true signals before errors.
    pub ideal: Ideal,
    /// Measured angular rate, rad/s (NaN rows where dropped).
    pub gyr: Vec<Vec3>,
    /// Measured specific force, m/s².
    pub acc: Vec<Vec3>,
    /// Measured magnetic field.
    pub mag: Vec<Vec3>,
    /// Reported timestamps, s, when there is jitter (`None`: the regular grid `k / rate`).
    pub timestamps: Option<Vec<f64>>,
    /// Dropped samples.
    pub dropped: Vec<bool>,
    /// What was drawn for the gyroscope, accelerometer and magnetometer.
    pub truth: [SensorTruth; 3],
}

const DROP: u64 = 0x100;
const JITTER: u64 = 0x101;

/// Simulates a 9-axis IMU moving along `motion` with the errors `errors` (deterministic per `seed`).
pub fn simulate<'a>(
    motion: impl Into<MotionView<'a>>,
    frame: Frame,
    gravity: f64,
    field: &MagneticField,
    errors: &ImuErrors,
    seed: u64,
) -> Result<Simulated> {
    errors.check()?;
    let motion: MotionView<'a> = motion.into();
    let ideal = ideal(motion, frame, gravity, field)?;
    let rate = motion.rate;
    let n = ideal.gyr.len();

    // Magnetometer: disturbance (global frame), then soft and hard iron.
    let s = &errors.soft_iron;
    let h = errors.hard_iron;
    let mut mag = ideal.mag.clone();
    for (k, m) in mag.iter_mut().enumerate() {
        let t = k as f64 / rate;
        let mut v = Vector3::from(*m);
        for d in &errors.disturbances {
            if d.start <= t && t < d.stop {
                v += rotate_vec(&quat(&motion.quat[k]).normalize().conjugate(), &Vector3::from(d.field));
            }
        }
        *m = std::array::from_fn(|i| s[3 * i] * v.x + s[3 * i + 1] * v.y + s[3 * i + 2] * v.z + h[i]);
    }
    let mut gyr = ideal.gyr.clone();
    let mut acc = ideal.acc.clone();
    let run = |x: &mut Vec<Vec3>, e: &SensorErrors, id: u64| error_model::corrupt(x, e, rate, seed, id);
    let (tg, (ta, tm)) = if crate::num_threads() > 1 {
        crate::batch::pool().install(|| {
            rayon::join(
                || run(&mut gyr, &errors.gyr, 0),
                || rayon::join(|| run(&mut acc, &errors.acc, 1), || run(&mut mag, &errors.mag, 2)),
            )
        })
    } else {
        (run(&mut gyr, &errors.gyr, 0), (run(&mut acc, &errors.acc, 1), run(&mut mag, &errors.mag, 2)))
    };

    let mut dropped = vec![false; n];
    if errors.drop_probability > 0.0 {
        let mut r = Rng::stream(seed, DROP);
        for k in 0..n {
            if r.uniform() < errors.drop_probability {
                dropped[k] = true;
                gyr[k] = [f64::NAN; 3];
                acc[k] = [f64::NAN; 3];
                mag[k] = [f64::NAN; 3];
            }
        }
    }
    let timestamps = (errors.jitter > 0.0).then(|| {
        let mut r = Rng::stream(seed, JITTER);
        let lim = 0.45 / rate;
        (0..n).map(|k| k as f64 / rate + (errors.jitter * r.normal()).clamp(-lim, lim)).collect()
    });
    Ok(Simulated { ideal, gyr, acc, mag, timestamps, dropped, truth: [tg, ta, tm] })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ideal_errors_give_ideal_signals_and_seeds_repeat() {
        let m = random_motion(5.0, 100.0, 1, 2.0, 3.0, 2.0, 5, None).unwrap();
        let f = MagneticField::default();
        let s = simulate(&m, Frame::Enu, 9.81, &f, &ImuErrors::ideal(), 0).unwrap();
        assert_eq!(s.gyr, s.ideal.gyr);
        assert_eq!(s.acc, s.ideal.acc);
        let a = simulate(&m, Frame::Enu, 9.81, &f, &ImuErrors::mems(), 5).unwrap();
        let b = simulate(&m, Frame::Enu, 9.81, &f, &ImuErrors::mems(), 5).unwrap();
        assert_eq!(a.gyr, b.gyr);
        assert_ne!(a.gyr, s.gyr);
    }

    #[test]
    fn saturation_clips_exactly() {
        let m = stationary(1.0, 100.0, [1.0, 0.0, 0.0, 0.0], [0.0; 3]).unwrap();
        let mut e = ImuErrors::ideal();
        e.acc.range = 5.0;
        let s = simulate(&m, Frame::Enu, 9.81, &MagneticField::default(), &e, 0).unwrap();
        assert!(s.acc.iter().all(|a| a[2] == 5.0));
    }
}
