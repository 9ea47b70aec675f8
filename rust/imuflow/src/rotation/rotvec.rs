//! Rotation vectors (axis × angle, rad) and axis–angle pairs (seed eq. 10:
//! `q = (cos(α/2), sin(α/2)·n)`), through the exponential and logarithm maps.

use super::quaternion::{
    Quat, Vec3, direction, exp_rotvec, from_axis_angle_unit, log_rotvec, quat, row, unit,
};
use crate::batch::{Input, at, map_rows, overflow};
use crate::error::{Error, Result};
use nalgebra::Vector3;

/// Rotation vectors to unit quaternions (w ≥ 0 for angles up to π).
pub fn from_rotvec(v: &[Vec3]) -> Result<Vec<Quat>> {
    map_rows(
        &[Input::new("rotvec", v)],
        |i| row(&exp_rotvec(&Vector3::from(v[i]))),
        overflow("rotvec", "the angle"),
    )
}

/// Quaternions (normalised first) to rotation vectors with angle in [0, π].
pub fn to_rotvec(q: &[Quat]) -> Result<Vec<Vec3>> {
    map_rows(
        &[Input::new("q", q)],
        |i| log_rotvec(&unit(&quat(&q[i]))).into(),
        |row| Error::ZeroNorm { arg: "q", row },
    )
}

/// Axes (normalised; zero norm is an error) and angles (rad) to unit quaternions.
pub fn from_axis_angle(axis: &[Vec3], angle: &[f64]) -> Result<Vec<Quat>> {
    let inp = [Input::new("axis", axis), Input::scalars("angle", angle)];
    map_rows(
        &inp,
        |i| match direction(&Vector3::from(at(axis, i))) {
            Some((n, _)) => row(&from_axis_angle_unit(&n, at(angle, i))),
            None => [f64::NAN; 4],
        },
        |i| Error::ZeroNorm { arg: "axis", row: if axis.len() == 1 { 0 } else { i } },
    )
}

/// Quaternions (normalised first) to unit axes and angles in [0, π]. The identity has no axis;
/// `(1, 0, 0)` is returned for it, so the result is always a unit vector.
pub fn to_axis_angle(q: &[Quat]) -> Result<(Vec<Vec3>, Vec<f64>)> {
    let out = map_rows(
        &[Input::new("q", q)],
        |i| {
            let u = unit(&quat(&q[i]));
            // From the quaternion itself (not |rotvec|), so the angle never exceeds π by rounding.
            let u = if u.w < 0.0 { -u } else { u };
            match direction(&u.imag()) {
                Some((n, s)) => [n.x, n.y, n.z, 2.0 * s.atan2(u.w)],
                None => [1.0, 0.0, 0.0, 0.0],
            }
        },
        |row| Error::ZeroNorm { arg: "q", row },
    )?;
    Ok(out.into_iter().map(|r| ([r[0], r[1], r[2]], r[3])).unzip())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quarter_turn_about_z() {
        let q = from_rotvec(&[[0.0, 0.0, std::f64::consts::FRAC_PI_2]]).unwrap()[0];
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!((q[0] - h).abs() < 1e-15 && (q[3] - h).abs() < 1e-15);
        let (axis, angle) = to_axis_angle(&[q]).unwrap();
        assert!((angle[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        assert!((axis[0][2] - 1.0).abs() < 1e-15);
    }

    #[test]
    fn tiny_and_huge_axes_keep_their_direction() {
        // Squares of these components underflow or overflow; the direction must not.
        let t = 3e-160;
        let (axis, angle) = to_axis_angle(&[[1.0, t, t, t]]).unwrap();
        let third = 1.0 / 3f64.sqrt();
        assert!(axis[0].iter().all(|a| (a - third).abs() < 1e-15), "{axis:?}");
        assert!((angle[0] - 2.0 * 3f64.sqrt() * t).abs() < 1e-15 * t);
        for s in [1e-170, 1e170] {
            let q = from_axis_angle(&[[0.0, s, 0.0]], &[1.0]).unwrap()[0];
            assert!((q[0] - 0.5f64.cos()).abs() < 1e-15 && (q[2] - 0.5f64.sin()).abs() < 1e-15, "{q:?}");
        }
    }

    #[test]
    fn zero_axis_is_an_error() {
        assert_eq!(
            from_axis_angle(&[[0.0; 3]], &[1.0]).unwrap_err(),
            Error::ZeroNorm { arg: "axis", row: 0 }
        );
    }
}
