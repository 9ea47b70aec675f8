//! Joint angles per the ISB recommendation (Wu et al., "ISB recommendation on definitions of
//! joint coordinate systems of various joints for the reporting of human joint motion — Part
//! II: shoulder, elbow, wrist and hand", J. Biomech. 38(5), 2005).
//!
//! Segment frames are the ISB anatomical frames: `X` anterior, `Y` along the segment towards
//! its proximal end (up in the anatomical position), `Z = X × Y` pointing to the subject's right.
//! A joint's rotation is the distal segment's orientation in the proximal one's frame,
//! `R = q_proximal* ⊗ q_distal`, decomposed as
//!
//! * shoulder (humerus in thorax), intrinsic `YXY`: `R = Ry(plane)·Rx(−elevation)·Ry(axial)`
//!   — ISB's floating-axis angle is the negative elevation; it is reported positive;
//! * elbow (forearm in humerus) and wrist (hand in forearm), intrinsic `ZXY`:
//!   `R = Rz(flexion)·Rx(adduction)·Ry(rotation)` (elbow: flexion, carrying angle as
//!   adduction — a valgus carrying angle reads negative —, pronation; wrist: flexion, ulnar
//!   deviation, rotation).
//!
//! Left arms are mirrored in the sagittal plane first (`R → M·R·M`, `M = diag(1, 1, −1)`, i.e.
//! the quaternion `(w, x, y, z) → (w, −x, −y, z)`), so that every angle has the same anatomical
//! meaning on both sides: flexion, elevation, internal rotation and pronation are positive.
//!
//! The shoulder's `YXY` decomposition is singular at elevation 0 (the arm at rest: the plane
//! of elevation is undefined) and 180°; the elbow's and wrist's `ZXY` at adduction ±90°. Rows
//! closer to the singularity than a tolerance are flagged; in the exactly singular case the
//! plane of elevation is set to 0 and the axial rotation carries the whole rotation about `Y`.

use crate::batch::{Input, at, map_rows};
use crate::error::{Error, Result};
use crate::fastmath::atan2;
use crate::rotation::euler::{Sequence, euler_from_quat, quat_from_euler, wrap};
use crate::rotation::quaternion::{Quat, quat, row, unit};
use std::f64::consts::{FRAC_PI_2, PI};

/// Which arm.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Side {
    /// The right arm (ISB's own convention).
    #[default]
    Right,
    /// The left arm (mirrored, see the module docs).
    Left,
}

impl Side {
    /// Parses `"right"` / `"left"` (case-insensitive; `"r"` / `"l"` too).
    pub fn parse(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "right" | "r" => Ok(Side::Right),
            "left" | "l" => Ok(Side::Left),
            _ => {
                Err(Error::Value { arg: "side", msg: format!("expected \"right\" or \"left\", got {s:?}.") })
            }
        }
    }
}

/// A joint of the arm and its ISB decomposition.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Joint {
    /// Humerus relative to thorax: plane of elevation, elevation, axial rotation (`YXY`).
    Shoulder,
    /// Forearm relative to humerus: flexion, carrying angle (adduction), pronation (`ZXY`).
    Elbow,
    /// Hand relative to forearm: flexion, ulnar deviation, rotation (`ZXY`).
    Wrist,
}

impl Joint {
    /// Parses `"shoulder"`, `"elbow"` or `"wrist"`.
    pub fn parse(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "shoulder" => Ok(Joint::Shoulder),
            "elbow" => Ok(Joint::Elbow),
            "wrist" => Ok(Joint::Wrist),
            _ => Err(Error::Value {
                arg: "joint",
                msg: format!("expected \"shoulder\", \"elbow\" or \"wrist\", got {s:?}."),
            }),
        }
    }

    fn sequence(self) -> Sequence {
        match self {
            Joint::Shoulder => Sequence { axes: [1, 0, 1], extrinsic: false },
            _ => Sequence { axes: [2, 0, 1], extrinsic: false },
        }
    }

    /// How far (rad) the middle angle of these angles is from the decomposition's singularity.
    #[inline]
    pub fn singularity_distance(self, angles: &[f64; 3]) -> f64 {
        match self {
            Joint::Shoulder => angles[1].abs().min((PI - angles[1].abs()).abs()),
            _ => (FRAC_PI_2 - angles[1].abs()).abs(),
        }
    }
}

/// The sagittal mirror `M·R·M` of a rotation (identity for the right side).
#[inline]
pub fn mirror(side: Side, q: Quat) -> Quat {
    match side {
        Side::Right => q,
        Side::Left => [q[0], -q[1], -q[2], q[3]],
    }
}

/// The ISB angles (rad) of one joint rotation `r` (unit, already mirrored for a left arm).
#[inline]
pub fn angles_of(joint: Joint, r: &Quat) -> [f64; 3] {
    let a = euler_from_quat(&joint.sequence(), r);
    match joint {
        Joint::Shoulder => {
            // scipy's branch has the middle angle in [0, π]; ISB's has it in [−π, 0]:
            // Ry(a)·Rx(b)·Ry(c) = Ry(a + π)·Rx(−b)·Ry(c − π).
            let tol = crate::rotation::euler::GIMBAL_TOL;
            if a[2] == 0.0 && a[1].abs() <= tol {
                // Exactly singular (the method returned the whole Y rotation as the first
                // angle): no plane of elevation, the axial rotation is all of it.
                [0.0, a[1], a[0]]
            } else if a[2] == 0.0 && a[1].abs() >= PI - tol {
                // Exactly singular at 180° elevation (the middle angle may come as −π):
                // Ry(a)·Rx(±π) = Rx(π)·Ry(−a), so plane 0, elevation π, axial −a.
                [0.0, PI, wrap(-a[0])]
            } else {
                [wrap(a[0] + PI), a[1], wrap(a[2] - PI)]
            }
        }
        _ => a,
    }
}

/// [`angles_of`] by closed forms on the rotation matrix's elements (from a quaternion of any
/// non-zero norm, no normalisation): for `ZXY`, `flexion = atan2(−R₀₁, R₁₁)`,
/// `adduction = atan2(R₂₁, ‖(R₂₀, R₂₂)‖)`, `rotation = atan2(−R₂₀, R₂₂)`; for the shoulder's
/// `YXY` on ISB's branch, `plane = atan2(−R₀₁, −R₂₁)`, `elevation = atan2(‖(R₁₀, R₁₂)‖, R₁₁)`,
/// `axial = atan2(−R₁₀, R₁₂)`. Near the singularity (within 1e-6 rad) it defers to [`angles_of`],
/// whose convention at lock it keeps.
#[inline]
pub fn angles_fast(joint: Joint, q: &Quat) -> [f64; 3] {
    let [w, x, y, z] = *q;
    let n2 = w * w + x * x + y * y + z * z;
    match joint {
        Joint::Shoulder => {
            let (r01, r21) = (2.0 * (x * y - w * z), 2.0 * (y * z + w * x));
            let (r10, r12) = (2.0 * (x * y + w * z), 2.0 * (y * z - w * x));
            let r11 = w * w - x * x + y * y - z * z;
            let s = (r10 * r10 + r12 * r12).sqrt();
            if s <= 1e-6 * n2 {
                return angles_of(joint, q);
            }
            [wrap(atan2(-r01, -r21)), atan2(s, r11), wrap(atan2(-r10, r12))]
        }
        _ => {
            let (r01, r21, r20) = (2.0 * (x * y - w * z), 2.0 * (y * z + w * x), 2.0 * (x * z - w * y));
            let r11 = w * w - x * x + y * y - z * z;
            let r22 = w * w - x * x - y * y + z * z;
            let c = (r20 * r20 + r22 * r22).sqrt();
            if c <= 1e-6 * n2 {
                return angles_of(joint, q);
            }
            [wrap(atan2(-r01, r11)), atan2(r21, c), wrap(atan2(-r20, r22))]
        }
    }
}

/// The joint rotation (unmirrored, in the proximal segment's frame) of ISB angles (rad).
#[inline]
pub fn rotation_of(joint: Joint, side: Side, angles: &[f64; 3]) -> Quat {
    let a = match joint {
        Joint::Shoulder => [angles[0], -angles[1], angles[2]],
        _ => *angles,
    };
    mirror(side, quat_from_euler(&joint.sequence(), &a))
}

/// Joint angles of one joint over time.
#[derive(Clone, Debug, PartialEq)]
pub struct JointAngles {
    /// Angles (rad) in the order of the decomposition; NaN rows where a segment is missing.
    pub angles: Vec<[f64; 3]>,
    /// Rows within the tolerance of the decomposition's singularity (first and third angles
    /// ill-defined there).
    pub gimbal: Vec<bool>,
    /// Rows where an input was a NaN row (missing data).
    pub missing: Vec<bool>,
}

/// ISB angles of `joint` from the global orientations (sensor-to-global convention, of the
/// segments' anatomical frames) of its proximal and distal segment; one row of either
/// broadcasts (a fixed trunk). `gimbal_tol` (rad, ≥ 0) is the distance from the singularity
/// below which a row is flagged.
///
/// ```
/// use imuflow::kinematics::joints::{Joint, Side, joint_angles, rotation_of};
/// let r = rotation_of(Joint::Elbow, Side::Right, &[1.2, 0.1, 0.5]);
/// let a = joint_angles(Joint::Elbow, Side::Right, &[[1.0, 0.0, 0.0, 0.0]], &[r], 0.1).unwrap();
/// assert!((a.angles[0][0] - 1.2).abs() < 1e-12 && !a.gimbal[0]);
/// ```
pub fn joint_angles(
    joint: Joint,
    side: Side,
    proximal: &[Quat],
    distal: &[Quat],
    gimbal_tol: f64,
) -> Result<JointAngles> {
    if !(gimbal_tol.is_finite() && gimbal_tol >= 0.0) {
        return Err(Error::Value {
            arg: "gimbal_tol",
            msg: format!("expected a non-negative finite angle in rad, got {gimbal_tol}."),
        });
    }
    let inp = [Input::new("proximal", proximal), Input::new("distal", distal)];
    let angles = map_rows(
        &inp,
        |i| {
            // The decomposition takes ratios of components only, so the product of the raw
            // quaternions (norm |p|·|q|) needs no normalisation; a zero one gives NaN.
            let r = quat(&at(proximal, i)).conjugate() * quat(&at(distal, i));
            if r.norm_squared() > 0.0 { angles_fast(joint, &mirror(side, row(&r))) } else { [f64::NAN; 3] }
        },
        |i| {
            let arg = if quat(&at(proximal, i)).norm() == 0.0 { "proximal" } else { "distal" };
            Error::ZeroNorm { arg, row: i }
        },
    )?;
    let missing: Vec<bool> = angles.iter().map(|a| a[0].is_nan()).collect();
    let gimbal =
        angles.iter().map(|a| !a[0].is_nan() && joint.singularity_distance(a) <= gimbal_tol).collect();
    Ok(JointAngles { angles, gimbal, missing })
}

/// The distal segment's global orientation from the proximal one's and the joint's ISB angles
/// (the inverse of [`joint_angles`]; one row of either input broadcasts).
pub fn distal_from_angles(
    joint: Joint,
    side: Side,
    proximal: &[Quat],
    angles: &[[f64; 3]],
) -> Result<Vec<Quat>> {
    let inp = [Input::new("proximal", proximal), Input::new("angles", angles)];
    map_rows(
        &inp,
        |i| row(&(unit(&quat(&at(proximal, i))) * quat(&rotation_of(joint, side, &at(angles, i))))),
        |i| Error::ZeroNorm { arg: "proximal", row: i },
    )
}

/// A hinge (1-DoF) joint's angle over time, with the heading between the sensors' references.
#[derive(Clone, Debug, PartialEq)]
pub struct Hinge {
    /// The angle (rad, in (−π, π]) per row, 0 at the zero rows; NaN where a sensor is missing.
    pub angle: Vec<f64>,
    /// `δ` (rad): `Rz(δ) ⊗ q₂` is in sensor 1's reference (ENU, rotation about global z).
    pub delta: f64,
    /// Whether `j2` was flipped to point as `j1` does.
    pub flipped: bool,
    /// How well the rows fix `δ`: the mean horizontal length of the axis (0: always vertical).
    pub excitation: f64,
    /// RMS angle (rad) between the two sensors' axes in the common reference after `δ`.
    pub rms: f64,
}

/// The angle of a hinge joint from the two sensors' orientations (6D ones suffice) and the
/// hinge axis in each sensor's frame (e.g. from [`crate::kinematics::calibration::hinge_axis`],
/// Seel, Raisch & Schauer 2014). The heading offset of sensor 2's reference is taken from the
/// hinge constraint (Laidig, Seel et al. 2017: the axis is one line in both, `q₁ j₁ = Rz(δ) q₂ j₂`,
/// `q1`/`q2` the proximal/distal sensor, named `q_proximal`/`q_distal` in errors):
/// the least-squares `δ` over all rows, in closed form. The angle is the rotation about the
/// axis from a vector `x₁ ⟂ j₁` of sensor 1 to `x₂ ⟂ j₂` of sensor 2, positive about `j₁`,
/// measured from its mean over the rows `zero` (the joint's zero pose). NaN rows stay NaN.
/// `window = Some(w)`: `δ` is instead fitted per row over the rows within `w` of it (the same
/// closed form on running sums), following a drift of the references' relative heading; the
/// reported `delta` is then the whole recording's.
pub fn hinge_angle(
    q1: &[Quat],
    q2: &[Quat],
    j1: &crate::rotation::quaternion::Vec3,
    j2: &crate::rotation::quaternion::Vec3,
    zero: std::ops::Range<usize>,
    window: Option<usize>,
) -> Result<Hinge> {
    use crate::rotation::quaternion::{quat, rotate_vec, unit};
    use nalgebra::Vector3;
    if q1.len() != q2.len() {
        return Err(Error::Length { args: ("q_proximal", "q_distal"), got: (q1.len(), q2.len()) });
    }
    let (a1, a2) = (Vector3::from(*j1), Vector3::from(*j2));
    for (arg, v) in [("j1", &a1), ("j2", &a2)] {
        if !(v.norm().is_finite() && v.norm() > 0.0) {
            return Err(Error::ZeroNorm { arg, row: 0 });
        }
    }
    let (a1, a2) = (a1.normalize(), a2.normalize());
    if zero.start >= zero.end || zero.end > q1.len() {
        return Err(Error::Value {
            arg: "zero",
            msg: format!("expected a non-empty range of rows within 0..{}, got {zero:?}.", q1.len()),
        });
    }
    let mut rot = Vec::with_capacity(q1.len());
    for (k, (p, q)) in q1.iter().zip(q2).enumerate() {
        for (arg, x) in [("q_proximal", p), ("q_distal", q)] {
            if x.iter().any(|v| v.is_infinite()) {
                return Err(Error::NonFinite { arg, row: k });
            }
        }
        if !(p.iter().chain(q.iter()).all(|v| v.is_finite())) {
            rot.push(None);
            continue;
        }
        let (a, b) = (unit(&quat(p)), unit(&quat(q)));
        if !(a.w.is_finite() && b.w.is_finite()) {
            return Err(Error::ZeroNorm {
                arg: if a.w.is_finite() { "q_distal" } else { "q_proximal" },
                row: k,
            });
        }
        rot.push(Some((a, b)));
    }
    // δ maximising Σ (q₁j₁)·Rz(δ)(q₂j₂), for j2 and −j2: atan2 of the summed cross and dot terms.
    let best = |sign: f64| {
        let (mut c, mut s, mut z, mut h, mut n) = (0.0, 0.0, 0.0, 0.0, 0usize);
        for (a, b) in rot.iter().flatten() {
            let u = rotate_vec(a, &a1);
            let v = rotate_vec(b, &(a2 * sign));
            c += u.x * v.x + u.y * v.y;
            s += u.y * v.x - u.x * v.y;
            z += u.z * v.z;
            h += (u.x * u.x + u.y * u.y).sqrt();
            n += 1;
        }
        let d = s.atan2(c);
        ((c * c + s * s).sqrt() + z, d, h / n.max(1) as f64, n)
    };
    let (fit_p, fit_m) = (best(1.0), best(-1.0));
    let flipped = fit_m.0 > fit_p.0;
    let (score, delta, excitation, n) = if flipped { fit_m } else { fit_p };
    if n < 2 {
        return Err(Error::Value {
            arg: "q_proximal",
            msg: format!("expected at least 2 rows with both sensors, got {n}."),
        });
    }
    let a2 = if flipped { -a2 } else { a2 };
    let rms = (2.0 * (1.0 - (score / n as f64).min(1.0))).sqrt(); // chord → angle (small angles)
    // Per-row δ over a moving window: prefix sums of the same cross and dot terms.
    let deltas: Option<Vec<f64>> = window.map(|w| {
        let mut pc = vec![0.0; rot.len() + 1];
        let mut ps = vec![0.0; rot.len() + 1];
        for (k, r) in rot.iter().enumerate() {
            let (c, s) = match r {
                Some((a, b)) => {
                    let u = rotate_vec(a, &a1);
                    let v = rotate_vec(b, &a2);
                    (u.x * v.x + u.y * v.y, u.y * v.x - u.x * v.y)
                }
                None => (0.0, 0.0),
            };
            pc[k + 1] = pc[k] + c;
            ps[k + 1] = ps[k] + s;
        }
        (0..rot.len())
            .map(|k| {
                let (lo, hi) = (k.saturating_sub(w), (k + w + 1).min(rot.len()));
                let (c, s) = (pc[hi] - pc[lo], ps[hi] - ps[lo]);
                if c == 0.0 && s == 0.0 { delta } else { s.atan2(c) }
            })
            .collect()
    });
    let rz_of = |d: f64| crate::rotation::quaternion::from_axis_angle_unit(&Vector3::z(), d);
    let rz = rz_of(delta);
    let perp = |j: &Vector3<f64>| {
        let a = if j.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
        (a - j * j.dot(&a)).normalize()
    };
    let (x1, x2) = (perp(&a1), perp(&a2));
    let raw: Vec<f64> = rot
        .iter()
        .enumerate()
        .map(|(k, r)| match r {
            None => f64::NAN,
            Some((a, b)) => {
                let j = rotate_vec(a, &a1);
                let u = rotate_vec(a, &x1);
                let rk = deltas.as_ref().map_or(rz, |d| rz_of(d[k]));
                let v = rotate_vec(&(rk * b), &x2);
                let v = v - j * j.dot(&v);
                u.cross(&v).dot(&j).atan2(u.dot(&v))
            }
        })
        .collect();
    // The zero: the circular mean over the zero rows.
    let (sz, cz) = raw[zero.clone()]
        .iter()
        .filter(|x| x.is_finite())
        .fold((0.0, 0.0), |(s, c), x| (s + x.sin(), c + x.cos()));
    if sz == 0.0 && cz == 0.0 {
        return Err(Error::Value {
            arg: "q_proximal",
            msg: "expected a row with both sensors among the zero rows (`zero`).".into(),
        });
    }
    let z0 = sz.atan2(cz);
    let angle = raw
        .iter()
        .map(|x| {
            let d = x - z0;
            d - 2.0 * PI * ((d + PI) / (2.0 * PI)).floor()
        })
        .collect();
    Ok(Hinge { angle, delta, flipped, excitation, rms })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::quaternion::angle_between;

    #[test]
    fn round_trip_both_sides_and_all_joints() {
        for side in [Side::Right, Side::Left] {
            for joint in [Joint::Shoulder, Joint::Elbow, Joint::Wrist] {
                let a = [0.7, 1.1, -0.4];
                let r = rotation_of(joint, side, &a);
                let back = angles_of(joint, &mirror(side, r));
                for k in 0..3 {
                    assert!((back[k] - a[k]).abs() < 1e-12, "{joint:?} {side:?} {back:?}");
                }
            }
        }
    }

    #[test]
    fn closed_forms_match_the_general_method() {
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..20000 {
            let q = [next(), next(), next(), next()];
            let s = 3.0 * next().abs() + 0.01; // any norm
            let q = q.map(|v| v * s);
            for joint in [Joint::Shoulder, Joint::Elbow, Joint::Wrist] {
                let (a, b) = (angles_fast(joint, &q), angles_of(joint, &q));
                if joint.singularity_distance(&b) > 1e-3 {
                    for k in 0..3 {
                        let d = wrap(a[k] - b[k]).abs();
                        assert!(d < 1e-11, "{joint:?} {a:?} {b:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn anatomical_meaning() {
        // Shoulder flexion (plane 90°, elevation 60°) brings the right elbow forward (+X).
        let q = rotation_of(Joint::Shoulder, Side::Right, &[FRAC_PI_2, 1.0, 0.0]);
        let elbow =
            crate::rotation::quaternion::rotate_vec(&quat(&q), &nalgebra::Vector3::new(0.0, -1.0, 0.0));
        assert!(elbow.x > 0.8 && elbow.z.abs() < 1e-12);
        // Abduction (plane 0) moves the right arm to the right (+Z), the left one to −Z.
        for (side, s) in [(Side::Right, 1.0), (Side::Left, -1.0)] {
            let q = rotation_of(Joint::Shoulder, side, &[0.0, 1.0, 0.0]);
            let e =
                crate::rotation::quaternion::rotate_vec(&quat(&q), &nalgebra::Vector3::new(0.0, -1.0, 0.0));
            assert!(e.z * s > 0.8, "{side:?} {e:?}");
        }
        // Pronation (+Y rotation) turns the right palm (facing +X) medially (−Z).
        let q = rotation_of(Joint::Elbow, Side::Right, &[0.0, 0.0, FRAC_PI_2]);
        let palm = crate::rotation::quaternion::rotate_vec(&quat(&q), &nalgebra::Vector3::new(1.0, 0.0, 0.0));
        assert!(palm.z < -0.99);
    }

    #[test]
    fn rest_is_flagged_and_keeps_the_rotation() {
        let r = rotation_of(Joint::Shoulder, Side::Right, &[0.0, 0.0, 0.3]);
        let j = joint_angles(Joint::Shoulder, Side::Right, &[[1.0, 0.0, 0.0, 0.0]], &[r], 1e-3).unwrap();
        assert!(j.gimbal[0]);
        assert!((j.angles[0][2] - 0.3).abs() < 1e-12 && j.angles[0][0] == 0.0);
        let back = rotation_of(Joint::Shoulder, Side::Right, &j.angles[0]);
        assert!(angle_between(&[r], &[back]).unwrap()[0] < 1e-12);
    }

    #[test]
    fn nan_rows_are_missing_and_bad_input_errs() {
        let n = [f64::NAN; 4];
        let j =
            joint_angles(Joint::Elbow, Side::Left, &[[1.0, 0.0, 0.0, 0.0]], &[n, [1.0, 0.0, 0.0, 0.0]], 0.1)
                .unwrap();
        assert_eq!(j.missing, vec![true, false]);
        assert!(!j.gimbal[0]);
        let e = joint_angles(Joint::Elbow, Side::Left, &[[0.0; 4]], &[[1.0, 0.0, 0.0, 0.0]], 0.1);
        assert!(matches!(e, Err(Error::ZeroNorm { arg: "proximal", .. })));
        assert!(
            joint_angles(Joint::Elbow, Side::Left, &[[1.0, 0.0, 0.0, 0.0]], &[[1.0, 0.0, 0.0, 0.0]], -1.0)
                .is_err()
        );
    }
    #[test]
    fn hinge_angle_of_a_simulated_chain_with_6d_headings() {
        use crate::rotation::quaternion::{from_axis_angle_unit, quat, rotate_vec, row, unit};
        use nalgebra::Vector3;
        // Three segments, two hinges (axes along each proximal segment's z); each sensor's
        // reference has its own heading and each sensor its own mounting.
        let m =
            [[0.9, 0.1, -0.3, 0.3], [0.6, -0.5, 0.4, 0.5], [0.7, 0.2, 0.2, -0.66]].map(|q| unit(&quat(&q)));
        let off = [0.0, 1.1, -2.0].map(|d: f64| from_axis_angle_unit(&Vector3::z(), d));
        let mut q: [Vec<Quat>; 3] = [vec![], vec![], vec![]];
        let mut truth = [vec![], vec![]];
        for k in 0..800 {
            let t = k as f64 * 0.01;
            let base = from_axis_angle_unit(
                &Vector3::new(0.3 * t.sin(), 1.0, 0.2).normalize(),
                0.8 * (0.5 * t).sin(),
            );
            let th = [0.9 * (1.3 * t).sin(), 0.6 * (0.7 * t).cos() - 0.6];
            let s1 = base * from_axis_angle_unit(&Vector3::z(), th[0]);
            let s2 = s1 * from_axis_angle_unit(&Vector3::z(), th[1]);
            for (i, s) in [base, s1, s2].iter().enumerate() {
                q[i].push(row(&(off[i] * s * m[i])));
            }
            truth[0].push(th[0]);
            truth[1].push(th[1]);
        }
        for (i, tr) in truth.iter().enumerate() {
            let j1 = rotate_vec(&m[i].conjugate(), &Vector3::z());
            let j2 = rotate_vec(&m[i + 1].conjugate(), &(-Vector3::z())); // signs are not known
            let h = hinge_angle(&q[i], &q[i + 1], &j1.into(), &j2.into(), 0..1, None).unwrap();
            assert!(h.flipped && h.rms < 1e-6, "{h:?}");
            for (k, a) in h.angle.iter().enumerate() {
                let want = tr[k] - tr[0];
                assert!((a - want).abs() < 1e-9, "joint {i} row {k}: {a} vs {want}");
            }
        }
    }
}
