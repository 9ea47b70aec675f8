//! Orientation from single accelerometer and magnetometer samples (seed §IV.1–IV.2).
//!
//! * Roll and pitch from gravity (seed eqs. 12–13) in the quadrant-safe `atan2` form of the
//!   intrinsic ZYX Euler angles.
//! * Tilt-compensated magnetic heading (seed eq. 14): the field is de-rotated by roll and pitch
//!   into the horizontal plane, `(X_h, Y_h) = Ry(θ)·Rx(φ)·m`, and the heading is
//!   `ψ = atan2(−Y_h, X_h)` in north-referenced frames (NED, NWU) and `ψ = atan2(X_h, Y_h)` in
//!   ENU, whose yaw is measured from east.
//! * The full orientation as a quaternion (TRIAD construction, no Euler angles involved).
//!
//! The accelerometer reads the specific force: at rest `+g` along the axis pointing up, in
//! every frame. Internally everything is computed in ENU; [`Frame`] converts.

use crate::batch::{Input, map_rows};
use crate::error::{Error, Result};
use crate::rotation::matrix::quat_of;
use crate::rotation::quaternion::{Quat, Vec3, quat, row};
use nalgebra::{Quaternion, Vector3};

/// The global frame of an orientation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Frame {
    /// x east, y north, z up (the default).
    #[default]
    Enu,
    /// x north, y east, z down.
    Ned,
    /// x north, y west, z up.
    Nwu,
}

impl Frame {
    /// Parses `"ENU"`, `"NED"` or `"NWU"` (case-insensitive).
    pub fn parse(s: &str) -> Result<Self> {
        match s.to_ascii_uppercase().as_str() {
            "ENU" => Ok(Frame::Enu),
            "NED" => Ok(Frame::Ned),
            "NWU" => Ok(Frame::Nwu),
            _ => Err(Error::Value {
                arg: "frame",
                msg: format!("expected \"ENU\", \"NED\" or \"NWU\", got {s:?}."),
            }),
        }
    }

    /// The frame's name, as [`Frame::parse`] reads it.
    pub fn name(self) -> &'static str {
        match self {
            Frame::Enu => "ENU",
            Frame::Ned => "NED",
            Frame::Nwu => "NWU",
        }
    }

    /// The rotation `c` from ENU to this frame: `q_frame = c ⊗ q_ENU`.
    #[inline]
    pub fn from_enu(self) -> Quaternion<f64> {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        match self {
            Frame::Enu => Quaternion::identity(),
            // v_NED = (y, x, −z) of v_ENU: a half turn about (1, 1, 0)/√2.
            Frame::Ned => Quaternion::new(0.0, h, h, 0.0),
            // v_NWU = (y, −x, z) of v_ENU: −90° about z.
            Frame::Nwu => Quaternion::new(h, 0.0, 0.0, -h),
        }
    }

    /// `q_ENU` (rows) to this frame.
    #[inline]
    pub fn out(self, q: &Quaternion<f64>) -> Quaternion<f64> {
        match self {
            Frame::Enu => *q,
            _ => self.from_enu() * q,
        }
    }

    /// A quaternion of this frame to ENU.
    #[inline]
    pub fn to_enu(self, q: &Quaternion<f64>) -> Quaternion<f64> {
        match self {
            Frame::Enu => *q,
            _ => self.from_enu().conjugate() * q,
        }
    }
}

/// Roll `φ` and pitch `θ` (rad) of one accelerometer sample as ZYX Euler angles of `frame`
/// (`R = Rz(ψ)·Ry(θ)·Rx(φ)` maps sensor to global). NaN for a zero vector.
#[inline]
pub fn tilt_one(a: &Vec3, frame: Frame) -> [f64; 2] {
    // At rest a = Rᵀ·up·g; in z-up frames up = +z: a = g(−sinθ, cosθ sinφ, cosθ cosφ);
    // in NED up = −z and every component changes sign.
    let s = if frame == Frame::Ned { -1.0 } else { 1.0 };
    let (x, y, z) = (s * a[0], s * a[1], s * a[2]);
    if x == 0.0 && y == 0.0 && z == 0.0 {
        return [f64::NAN; 2];
    }
    [y.atan2(z), (-x).atan2(y.hypot(z))]
}

/// The seed's printed eqs. 12–13 literally: `φ = tan⁻¹(A_y/√(A_x²+A_z²))`,
/// `θ = tan⁻¹(A_x/√(A_y²+A_z²))` (NaN for a zero vector).
#[inline]
pub fn tilt_printed_one(a: &Vec3) -> [f64; 2] {
    let [x, y, z] = *a;
    if x == 0.0 && y == 0.0 && z == 0.0 {
        return [f64::NAN; 2];
    }
    // atan2 with a non-negative second argument is tan⁻¹ of the ratio, without 0/0.
    [y.atan2(x.hypot(z)), x.atan2(y.hypot(z))]
}

/// Tilt-compensated heading (rad, yaw of the ZYX sequence of `frame`) of one magnetometer
/// sample given roll and pitch (seed eq. 14 with the arctangent made quadrant-safe).
#[inline]
pub fn heading_one(m: &Vec3, roll: f64, pitch: f64, frame: Frame) -> f64 {
    let (sp, cp) = roll.sin_cos();
    let (st, ct) = pitch.sin_cos();
    // (X_h, Y_h) = first two rows of Ry(θ)·Rx(φ)·m.
    let xh = m[0] * ct + m[1] * st * sp + m[2] * st * cp;
    let yh = m[1] * cp - m[2] * sp;
    match frame {
        // Horizontal field = Rz(−ψ)·(0, B_n) in ENU, Rz(−ψ)·(B_n, 0) in NED and NWU.
        Frame::Enu => xh.atan2(yh),
        Frame::Ned | Frame::Nwu => (-yh).atan2(xh),
    }
}

/// `2^(1023 − e)` for the biased exponent `e` of `m` (clamped to the normal range): the power of
/// two that scales `m` into [1, 2) (into [2, 4) above 2¹⁰²³, whose inverse is not normal) — bit
/// operations only, no branch.
#[inline(always)]
fn pow2_unit_scale(m: f64) -> f64 {
    let e = ((m.to_bits() >> 52) & 0x7ff).clamp(1, 2045);
    f64::from_bits((2046 - e) << 52)
}

/// The shortest rotation taking the direction of `a` to +z (a unit vector is not required).
/// For `a` pointing straight down, a half turn about x.
#[inline]
pub fn tilt_quat(a: &Vector3<f64>) -> Quaternion<f64> {
    // q ∝ (|a| + a_z, a_y, −a_x, 0), the half-angle form of the axis a × ẑ; its squared norm is
    // 2|a|(|a| + a_z): two square roots and one division (this sits in the filters' hot loop).
    // Scaled first by the power of two that brings its largest component into [1, 2), so
    // 2|a|(|a| + a_z) neither under- nor overflows (|a| = 1e-158 or 1e300). Branch-free, so the
    // filters' block loops still vectorise, and exact: for ordinary readings the quaternion is
    // the same to the last bit as without it.
    let a = &(a * pow2_unit_scale(a.amax()));
    let r = a.norm();
    let w = r + a.z;
    let s = 1.0 / (2.0 * r * w).sqrt();
    if w > 1e-12 * r {
        Quaternion::new(w * s, a.y * s, -a.x * s, 0.0)
    } else {
        Quaternion::new(0.0, 1.0, 0.0, 0.0)
    }
}

/// Orientation (sensor → ENU) of one accelerometer + magnetometer sample by TRIAD:
/// up = a/|a|, east = m × up, north = up × east. NaN when `a` is zero or `m` is parallel to it.
#[inline]
pub fn from_accel_mag_enu(a: &Vector3<f64>, m: &Vector3<f64>) -> Quaternion<f64> {
    let up = a / a.norm();
    let east = m.cross(&up);
    let ne = east.norm();
    if ne.is_nan() || ne <= 1e-9 * m.norm() || !up.x.is_finite() {
        return Quaternion::new(f64::NAN, f64::NAN, f64::NAN, f64::NAN);
    }
    let east = east / ne;
    let north = up.cross(&east);
    // Rows of R (sensor → ENU) are the ENU axes in sensor coordinates.
    let r = [east.x, east.y, east.z, north.x, north.y, north.z, up.x, up.y, up.z];
    quat(&quat_of(&r))
}

/// Roll and pitch (rad) of every accelerometer row; `printed` selects the seed's literal
/// eqs. 12–13 instead of the ZYX Euler angles. NaN rows give NaN; a zero row is an error.
pub fn tilt_from_accel(acc: &[Vec3], frame: Frame, printed: bool) -> Result<Vec<[f64; 2]>> {
    map_rows(
        &[Input::new("acc", acc)],
        |i| if printed { tilt_printed_one(&acc[i]) } else { tilt_one(&acc[i], frame) },
        |row| Error::ZeroNorm { arg: "acc", row },
    )
}

/// Tilt-compensated heading (rad) of every magnetometer row (roll and pitch broadcast).
pub fn heading_from_mag(mag: &[Vec3], roll: &[f64], pitch: &[f64], frame: Frame) -> Result<Vec<f64>> {
    let inp = [Input::new("mag", mag), Input::scalars("roll", roll), Input::scalars("pitch", pitch)];
    let at = |s: &[f64], i: usize| s[if s.len() == 1 { 0 } else { i }];
    let out = map_rows(
        &inp,
        |i| {
            let m = mag[if mag.len() == 1 { 0 } else { i }];
            if m == [0.0; 3] { [f64::NAN] } else { [heading_one(&m, at(roll, i), at(pitch, i), frame)] }
        },
        |row| Error::ZeroNorm { arg: "mag", row },
    )?;
    Ok(out.into_iter().map(|[h]| h).collect())
}

/// Orientation quaternions (sensor → `frame`) from accelerometer and magnetometer rows.
/// NaN rows give NaN; a zero `acc`, or `mag` parallel to `acc`, is an error.
pub fn from_accel_mag(acc: &[Vec3], mag: &[Vec3], frame: Frame) -> Result<Vec<Quat>> {
    let inp = [Input::new("acc", acc), Input::new("mag", mag)];
    let pick = |s: &[Vec3], i: usize| Vector3::from(s[if s.len() == 1 { 0 } else { i }]);
    map_rows(
        &inp,
        |i| row(&frame.out(&from_accel_mag_enu(&pick(acc, i), &pick(mag, i)))),
        |i| {
            let a = pick(acc, i);
            if a.norm() == 0.0 {
                Error::ZeroNorm { arg: "acc", row: if acc.len() == 1 { 0 } else { i } }
            } else {
                Error::Value {
                    arg: "mag",
                    msg: format!("row {i} is zero or parallel to `acc`, which leaves the heading undefined."),
                }
            }
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::euler::{Sequence, quat_from_euler};
    use crate::rotation::quaternion::rotate_vec;

    fn same_rotation(p: &Quaternion<f64>, q: &Quaternion<f64>, tol: f64) -> bool {
        (p.coords.dot(&q.coords)).abs() > 1.0 - tol
    }

    #[test]
    fn tilt_heading_and_quaternion_agree_with_euler_angles() {
        let zyx = Sequence::parse("ZYX").unwrap();
        for frame in [Frame::Enu, Frame::Ned, Frame::Nwu] {
            let c = frame.from_enu();
            // Gravity (specific force, up) and a field with north and vertical parts, in `frame`.
            let up = rotate_vec(&c, &Vector3::new(0.0, 0.0, 9.81));
            let field = rotate_vec(&c, &Vector3::new(0.0, 20.0, -40.0));
            for &(yaw, pitch, roll) in &[(0.3, -0.4, 0.5), (-2.5, 1.2, -2.9), (3.0, 0.0, 0.0)] {
                let q = quat(&quat_from_euler(&zyx, &[yaw, pitch, roll]));
                let a = rotate_vec(&q.conjugate(), &up);
                let m = rotate_vec(&q.conjugate(), &field);
                let [r, p] = tilt_one(&[a.x, a.y, a.z], frame);
                assert!((r - roll).abs() < 1e-12 && (p - pitch).abs() < 1e-12, "{frame:?}");
                let h = heading_one(&[m.x, m.y, m.z], r, p, frame);
                assert!((h - yaw).abs() < 1e-12, "{frame:?} {h} {yaw}");
                let e = frame.out(&from_accel_mag_enu(&a, &m));
                assert!(same_rotation(&e, &q, 1e-14), "{frame:?}");
            }
        }
    }

    #[test]
    fn tilt_quat_levels_any_direction() {
        for a in [Vector3::new(0.1, -0.2, 0.9), Vector3::new(1.0, 0.0, -0.5), Vector3::new(0.0, 0.0, -2.0)] {
            let v = rotate_vec(&tilt_quat(&a), &a.normalize());
            assert!((v.z - 1.0).abs() < 1e-12);
        }
    }
}
