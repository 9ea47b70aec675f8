//! Gravity removal (seed §V.3): the accelerometer's specific force rotated to the global frame,
//! `a_G = q ⊗ f_S ⊗ q* − g·up`, or the same in the sensor frame, `a_S = f_S − q* ⊗ (g·up) ⊗ q`.
//!
//! At rest the accelerometer reads `+g` along up (`up = +z` in ENU and NWU, `−z` in NED), so the
//! result is the linear acceleration: zero at rest.

use crate::batch::{Input, map_rows};
use crate::error::{Error, Result};
use crate::orientation::Frame;
use crate::rotation::quaternion::{Quat, Vec3, quat, rotate_vec};
use nalgebra::Vector3;

/// A gravity setting within the physical range of the signals (it enters every specific force:
/// beyond ±[`crate::error::MAX_MAGNITUDE`] it overflows the strides' statistics).
pub fn check_gravity(g: f64) -> Result<()> {
    use crate::error::MAX_MAGNITUDE;
    if g > MAX_MAGNITUDE {
        return Err(Error::Value {
            arg: "gravity",
            msg: format!("expected m/s² within the physical range (±{MAX_MAGNITUDE:e}), got {g:e}."),
        });
    }
    Ok(())
}

/// The up direction of `frame`, times `g`.
#[inline]
pub fn gravity_up(frame: Frame, g: f64) -> Vector3<f64> {
    if frame == Frame::Ned { Vector3::new(0.0, 0.0, -g) } else { Vector3::new(0.0, 0.0, g) }
}

/// Linear acceleration (m/s²) from orientations `q` (sensor → `frame`, normalised here) and
/// specific force `acc` (m/s²): in the global frame, or in the sensor frame when `sensor_frame`.
/// Rows broadcast; NaN rows give NaN rows; a zero quaternion is an error.
pub fn remove_gravity(
    q: &[Quat],
    acc: &[Vec3],
    frame: Frame,
    gravity: f64,
    sensor_frame: bool,
) -> Result<Vec<Vec3>> {
    if !(gravity.is_finite() && gravity >= 0.0) {
        return Err(Error::Value { arg: "gravity", msg: format!("expected m/s² ≥ 0, got {gravity}.") });
    }
    let up = gravity_up(frame, gravity);
    let at = |s: usize, i: usize| if s == 1 { 0 } else { i };
    map_rows(
        &[Input::new("quat", q), Input::new("acc", acc)],
        |i| {
            let u = quat(&q[at(q.len(), i)]);
            let u = u / u.norm();
            let f = Vector3::from(acc[at(acc.len(), i)]);
            let a = if sensor_frame { f - rotate_vec(&u.conjugate(), &up) } else { rotate_vec(&u, &f) - up };
            [a.x, a.y, a.z]
        },
        |row| Error::ZeroNorm { arg: "quat", row },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rest_gives_zero_in_every_frame_and_mounting() {
        // A sensor upside down (z down): half turn about x; at rest it reads −g on its z.
        let q = [[0.0, 1.0, 0.0, 0.0]];
        let a = remove_gravity(&q, &[[0.0, 0.0, -9.81]], Frame::Enu, 9.81, false).unwrap();
        assert!(a[0].iter().all(|v| v.abs() < 1e-12));
        let a = remove_gravity(&q, &[[0.0, 0.0, -9.81]], Frame::Enu, 9.81, true).unwrap();
        assert!(a[0].iter().all(|v| v.abs() < 1e-12));
        // NED, level sensor whose z points down: reads +g on −z.
        let a =
            remove_gravity(&[[1.0, 0.0, 0.0, 0.0]], &[[0.0, 0.0, -9.81]], Frame::Ned, 9.81, false).unwrap();
        assert!(a[0].iter().all(|v| v.abs() < 1e-12));
        assert!(remove_gravity(&[[0.0; 4]], &[[0.0; 3]], Frame::Enu, 9.81, false).is_err());
    }
}
