//! The arm as a kinematic chain of rigid segments (seed §V.2): forward kinematics from segment
//! orientations to elbow, wrist and hand positions, in 3D and in the seed's 2D planar case.
//!
//! Each segment hangs from its proximal joint along its own `−Y` axis (ISB anatomical frames,
//! see [`super::joints`]): with `R_s` the global orientation of segment `s` and `L_s` its
//! length,
//!
//! `p_elbow = R_upper_arm·(0, −L_ua, 0)`, `p_wrist = p_elbow + R_forearm·(0, −L_fa, 0)`,
//! `p_hand = p_wrist + R_hand·(0, −L_hand, 0)`,
//!
//! relative to the shoulder in the global frame (the seed's shoulder reference frame), and
//! `p_trunk = shoulder + R_trunk*·p` in the trunk's anatomical frame (the seed's trunk
//! reference frame, e.g. for the peg positions of the nine-hole peg test), where `shoulder` is
//! the shoulder joint's position in the trunk frame.
//!
//! The planar case: in the sagittal (`X`–`Y`) plane, with shoulder flexion `θ₁` and elbow
//! flexion `θ₂` (rad, 0 = hanging), `p_elbow = L_ua·(sin θ₁, −cos θ₁)` and
//! `p_wrist = p_elbow + L_fa·(sin(θ₁+θ₂), −cos(θ₁+θ₂))` — the 3D chain with rotations about `Z`.

use crate::batch::{Input, at, common_len, map_rows, never_invalid};
use crate::error::{Error, Result};
use crate::rotation::quaternion::{Quat, Vec3, quat, rotate_vec, unit};
use nalgebra::Vector3;

/// Segment lengths in metres (joint centre to joint centre; the hand to its chosen end point).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lengths {
    /// Shoulder to elbow, m.
    pub upper_arm: f64,
    /// Elbow to wrist, m.
    pub forearm: f64,
    /// Wrist to the hand's end point (e.g. the third knuckle or a held peg), m.
    pub hand: f64,
}

impl Default for Lengths {
    /// Adult averages (Winter, "Biomechanics and Motor Control of Human Movement", 2009, for a
    /// 1.75 m subject): 0.30, 0.25 and 0.10 m.
    fn default() -> Self {
        Lengths { upper_arm: 0.30, forearm: 0.25, hand: 0.10 }
    }
}

impl Lengths {
    /// Positive finite lengths, or an error naming the segment.
    pub fn check(&self) -> Result<()> {
        for (arg, v) in [("upper_arm", self.upper_arm), ("forearm", self.forearm), ("hand", self.hand)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::Value {
                    arg,
                    msg: format!("expected a non-negative length in m, got {v}."),
                });
            }
        }
        Ok(())
    }
}

/// Positions of the chain's joints over time.
#[derive(Clone, Debug, PartialEq)]
pub struct Positions {
    /// Elbow, wrist and hand relative to the shoulder, global frame, m.
    pub shoulder_relative: [Vec<Vec3>; 3],
    /// Elbow, wrist and hand in the trunk frame relative to its origin, m.
    pub trunk_relative: [Vec<Vec3>; 3],
}

/// Forward kinematics (see the module docs). `trunk`, `upper_arm`, `forearm` and `hand` are
/// global orientations of the segments' anatomical frames; a single row broadcasts (a fixed
/// trunk), `hand = None` puts the hand at the wrist. `shoulder` is the shoulder's position in
/// the trunk frame, m. A NaN (missing) segment row makes NaN only the positions that depend on
/// it (a missing forearm leaves the elbow defined).
///
/// ```
/// use imuflow::kinematics::chain::{Lengths, forward};
/// let id = [[1.0, 0.0, 0.0, 0.0]];
/// let p = forward(&id, &id, &id, None, &Lengths::default(), [0.0, 0.0, 0.2]).unwrap();
/// assert!((p.shoulder_relative[1][0][1] + 0.55).abs() < 1e-15); // the wrist hangs 0.55 m below
/// assert!((p.trunk_relative[1][0][2] - 0.2).abs() < 1e-15);
/// ```
pub fn forward(
    trunk: &[Quat],
    upper_arm: &[Quat],
    forearm: &[Quat],
    hand: Option<&[Quat]>,
    lengths: &Lengths,
    shoulder: Vec3,
) -> Result<Positions> {
    lengths.check()?;
    if !shoulder.iter().all(|x| x.is_finite()) {
        return Err(Error::NonFinite { arg: "shoulder", row: 0 });
    }
    let ident = [[1.0, 0.0, 0.0, 0.0]];
    // Without a hand segment the hand is at the wrist (not hanging from it, whatever the forearm does).
    let hand_len = if hand.is_some() { lengths.hand } else { 0.0 };
    let hand = hand.unwrap_or(&ident);
    let inp = [
        Input::new("trunk", trunk),
        Input::new("upper_arm", upper_arm),
        Input::new("forearm", forearm),
        Input::new("hand", hand),
    ];
    let n = common_len(&inp)?;
    // R(q/|q|)·(0, −l, 0) without normalising q: v + s·(w·(u×v) + u×(u×v)), s = 2/|q|².
    let down = |q: &Quat, l: f64| {
        let (w, u) = (q[0], Vector3::new(q[1], q[2], q[3]));
        let v = Vector3::new(0.0, -l, 0.0);
        let c = u.cross(&v);
        v + (c * w + u.cross(&c)) * (2.0 / (w * w + u.norm_squared()))
    };
    let s = Vector3::from(shoulder);
    // One kernel computes all six outputs (18 values) for each row.
    let kernel = |i: usize| {
        let e = down(&at(upper_arm, i), lengths.upper_arm);
        let w = e + down(&at(forearm, i), lengths.forearm);
        let h = w + down(&at(hand, i), hand_len);
        let t = unit(&quat(&at(trunk, i))).conjugate();
        let (et, wt, ht) = (s + rotate_vec(&t, &e), s + rotate_vec(&t, &w), s + rotate_vec(&t, &h));
        let mut o = [0.0; 18];
        for (k, v) in [e, w, h, et, wt, ht].iter().enumerate() {
            o[3 * k..3 * k + 3].copy_from_slice(v.as_slice());
        }
        o
    };
    let mut out = map_rows(&inp, kernel, |i| {
        let names = ["trunk", "upper_arm", "forearm", "hand"];
        let segs = [trunk, upper_arm, forearm, hand];
        let k = (0..4).find(|&k| quat(&at(segs[k], i)).norm() == 0.0).unwrap_or(0);
        Error::ZeroNorm { arg: names[k], row: i }
    })?;
    debug_assert_eq!(out.len(), n);
    // A missing (NaN) segment row blanks the whole batch row; keep what is still defined: the
    // elbow needs only the upper arm, the wrist the forearm too, the trunk-frame ones the trunk.
    for (i, o) in out.iter_mut().enumerate() {
        if o[0].is_nan() {
            *o = kernel(i).map(|x| if x.is_finite() { x } else { f64::NAN });
        }
    }
    let col = |k: usize| out.iter().map(|o| [o[3 * k], o[3 * k + 1], o[3 * k + 2]]).collect::<Vec<_>>();
    Ok(Positions { shoulder_relative: [col(0), col(1), col(2)], trunk_relative: [col(3), col(4), col(5)] })
}

/// The seed's planar chain: elbow, wrist and hand `(x, y)` positions (m, x anterior, y up,
/// relative to the shoulder) from the shoulder, elbow and wrist flexion angles (rad, 0 =
/// hanging; `wrist = None`: 0). One value of any angle broadcasts; NaN gives NaN.
///
/// ```
/// use imuflow::kinematics::chain::{Lengths, planar};
/// let h = std::f64::consts::FRAC_PI_2;
/// let l = Lengths { upper_arm: 0.3, forearm: 0.25, hand: 0.0 };
/// let [e, w, _] = planar(&[h], &[h], None, &l).unwrap();
/// assert!((e[0][0] - 0.3).abs() < 1e-15 && (w[0][1] - 0.25).abs() < 1e-15);
/// ```
pub fn planar(
    shoulder: &[f64],
    elbow: &[f64],
    wrist: Option<&[f64]>,
    lengths: &Lengths,
) -> Result<[Vec<[f64; 2]>; 3]> {
    lengths.check()?;
    let zero = [0.0];
    let wrist = wrist.unwrap_or(&zero);
    let inp = [
        Input::scalars("shoulder", shoulder),
        Input::scalars("elbow", elbow),
        Input::scalars("wrist", wrist),
    ];
    let out = map_rows(
        &inp,
        |i| {
            let a1 = at(shoulder, i);
            let a2 = a1 + at(elbow, i);
            let a3 = a2 + at(wrist, i);
            let (s1, c1) = a1.sin_cos();
            let (s2, c2) = a2.sin_cos();
            let (s3, c3) = a3.sin_cos();
            let e = [lengths.upper_arm * s1, -lengths.upper_arm * c1];
            let w = [e[0] + lengths.forearm * s2, e[1] - lengths.forearm * c2];
            [e[0], e[1], w[0], w[1], w[0] + lengths.hand * s3, w[1] - lengths.hand * c3]
        },
        never_invalid,
    )?;
    let col = |k: usize| out.iter().map(|o| [o[2 * k], o[2 * k + 1]]).collect::<Vec<_>>();
    Ok([col(0), col(1), col(2)])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::joints::{Joint, Side, rotation_of};

    #[test]
    fn planar_is_the_3d_chain_about_z() {
        let l = Lengths::default();
        let (a1, a2, a3) = (0.8, 1.1, -0.3);
        let [e, w, h] = planar(&[a1], &[a2], Some(&[a3]), &l).unwrap();
        let rz = |a: f64| [(0.5 * a).cos(), 0.0, 0.0, (0.5 * a).sin()];
        let p = forward(
            &[[1.0, 0.0, 0.0, 0.0]],
            &[rz(a1)],
            &[rz(a1 + a2)],
            Some(&[rz(a1 + a2 + a3)]),
            &l,
            [0.0; 3],
        )
        .unwrap();
        for (k, v) in [&e, &w, &h].iter().enumerate() {
            let q = p.shoulder_relative[k][0];
            assert!((q[0] - v[0][0]).abs() < 1e-15 && (q[1] - v[0][1]).abs() < 1e-15 && q[2].abs() < 1e-15);
        }
        // Shoulder flexion in ISB terms is plane 90°, elevation θ₁.
        let ua = rotation_of(Joint::Shoulder, Side::Right, &[std::f64::consts::FRAC_PI_2, a1, 0.0]);
        let p2 = forward(&[[1.0, 0.0, 0.0, 0.0]], &[ua], &[ua], None, &l, [0.0; 3]).unwrap();
        assert!((p2.shoulder_relative[0][0][0] - e[0][0]).abs() < 1e-15);
    }

    #[test]
    fn lengths_and_nan_rows() {
        let id = [[1.0, 0.0, 0.0, 0.0]];
        let bad = Lengths { forearm: -1.0, ..Lengths::default() };
        assert!(matches!(
            forward(&id, &id, &id, None, &bad, [0.0; 3]),
            Err(Error::Value { arg: "forearm", .. })
        ));
        let p = forward(&id, &[[f64::NAN; 4], id[0]], &id, None, &Lengths::default(), [0.0; 3]).unwrap();
        assert!(p.trunk_relative[2][0][0].is_nan() && p.trunk_relative[2][1][0].is_finite());
        let e = forward(&id, &[[0.0; 4], id[0]], &id, None, &Lengths::default(), [0.0; 3]);
        assert!(matches!(e, Err(Error::ZeroNorm { arg: "upper_arm", row: 0 })));
        let l = forward(&id, &[id[0]; 3], &[id[0]; 2], None, &Lengths::default(), [0.0; 3]);
        assert!(matches!(l, Err(Error::Length { .. })));
    }
}
