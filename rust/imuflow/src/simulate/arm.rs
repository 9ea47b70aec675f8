//! A multi-sensor arm motion with exact ground truth: ISB joint-angle trajectories (see
//! [`crate::kinematics::joints`]) through the kinematic chain ([`crate::kinematics::chain`]) to
//! the orientation and position of a sensor on each segment, mounted with a known (and, for
//! tests, deliberately wrong) orientation. Each sensor's [`Motion`] then goes through the
//! simulator's error model like any other motion.
//!
//! Joint angles move between waypoints along minimum-jerk profiles
//! (Flash & Hogan, "The coordination of arm movements", J. Neurosci. 5(7), 1985:
//! `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵`), the shape of healthy point-to-point reaching. Every task starts
//! and ends with `rest` seconds in the N-pose (arm hanging, elbow extended, thumb forward:
//! elbow pronation 90°), the still pose a static calibration uses.
//!
//! Sensors: trunk (upper back), upper arm (lateral, mid-segment), forearm (dorsal, near the
//! wrist), hand (dorsal). `q_sensor = q_segment ⊗ m`, `m` the mounting (sensor → segment).

use super::motion::Motion;
use super::rng::Rng;
use crate::error::{Error, Result};
use crate::kinematics::chain::Lengths;
use crate::kinematics::joints::{Joint, Side, rotation_of};
use crate::rotation::euler::{Sequence, quat_from_euler};
use crate::rotation::quaternion::{Quat, Vec3, quat, rotate_vec, row, unit};
use nalgebra::{Quaternion, Vector3};
use std::f64::consts::PI;

/// The movement performed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ArmTask {
    /// Forward reaching to three targets (left, centre, right), elbow extending.
    Reach,
    /// The nine-hole peg test pattern: from a pick-up point to each of nine holes on a 3 × 3
    /// grid and back.
    NineHolePeg,
    /// Elbow flexion–extension with the forearm's pronation held, while the upper arm also
    /// moves (so the hinge axis is observable in both sensors).
    ElbowFlexion,
    /// Forearm pronation–supination with the elbow at about 90°.
    Pronation,
}

impl ArmTask {
    /// Parses `"reach"`, `"nine_hole_peg"`, `"elbow_flexion"` or `"pronation"`.
    pub fn parse(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "reach" => Ok(ArmTask::Reach),
            "nine_hole_peg" => Ok(ArmTask::NineHolePeg),
            "elbow_flexion" => Ok(ArmTask::ElbowFlexion),
            "pronation" => Ok(ArmTask::Pronation),
            _ => Err(Error::Value {
                arg: "task",
                msg: format!(
                    "expected \"reach\", \"nine_hole_peg\", \"elbow_flexion\" or \"pronation\", got {s:?}."
                ),
            }),
        }
    }
}

/// Settings of an arm simulation.
#[derive(Clone, Debug)]
pub struct ArmSettings {
    /// The movement.
    pub task: ArmTask,
    /// How many times the task's pattern is repeated (≥ 1).
    pub repetitions: usize,
    /// Sampling rate, Hz.
    pub rate: f64,
    /// Still N-pose at the start and the end, s.
    pub rest: f64,
    /// Duration of one point-to-point movement, s.
    pub move_time: f64,
    /// Which arm.
    pub side: Side,
    /// Segment lengths, m.
    pub lengths: Lengths,
    /// The shoulder's position in the trunk frame, m (`z` > 0 on the right).
    pub shoulder: Vec3,
    /// Amplitude of the trunk's slow sway after the initial still pose, rad (0: a fixed trunk).
    pub trunk_sway: f64,
    /// The direction the subject faces, rad, counter-clockwise from the global x axis (ENU: east).
    pub heading: f64,
    /// Mountings (sensor → segment) of the trunk, upper-arm, forearm and hand sensors.
    pub mounts: [Quat; 4],
}

impl ArmSettings {
    /// Default settings for `task` on `side`: 3 repetitions at 100 Hz, 3 s of rest, 1 s moves,
    /// default lengths, shoulder 0.18 m to the side and 0.35 m above the trunk origin, a fixed
    /// trunk facing global x, ideal mountings.
    pub fn new(task: ArmTask, side: Side) -> Self {
        let z = if side == Side::Right { 0.18 } else { -0.18 };
        ArmSettings {
            task,
            repetitions: 3,
            rate: 100.0,
            rest: 3.0,
            move_time: 1.0,
            side,
            lengths: Lengths::default(),
            shoulder: [0.0, 0.35, z],
            trunk_sway: 0.0,
            heading: 0.0,
            mounts: [[1.0, 0.0, 0.0, 0.0]; 4],
        }
    }
}

/// The simulated motion and its truth.
#[derive(Clone, Debug)]
pub struct ArmMotion {
    /// ISB angles (rad) of the shoulder, elbow and wrist, one row per sample.
    pub angles: [Vec<[f64; 3]>; 3],
    /// Global orientations of the trunk, upper arm, forearm and hand anatomical frames.
    pub segments: [Vec<Quat>; 4],
    /// Global positions (m) of the shoulder, elbow, wrist and hand end point.
    pub joints: [Vec<Vec3>; 4],
    /// One motion per sensor (trunk, upper arm, forearm, hand).
    pub sensors: Vec<Motion>,
    /// Samples `[0, still)` are the still N-pose at the start.
    pub still: usize,
}

/// Joint angles (deg): shoulder plane, elevation, axial; elbow flexion, carrying, pronation;
/// wrist flexion, deviation, rotation.
type Pose = [f64; 9];

/// The N-pose: arm hanging, elbow extended, thumb forward.
pub const N_POSE: Pose = [0.0, 0.0, 0.0, 0.0, 0.0, 90.0, 0.0, 0.0, 0.0];

fn waypoints(task: ArmTask) -> Vec<Pose> {
    match task {
        ArmTask::Reach => {
            let home = [70.0, 25.0, 10.0, 100.0, 0.0, 90.0, 10.0, 0.0, 0.0];
            let mut w = vec![];
            for plane in [50.0, 85.0, 115.0] {
                w.push(home);
                w.push([plane, 80.0, -5.0, 15.0, 0.0, 100.0, -5.0, 5.0, 0.0]);
            }
            w.push(home);
            w
        }
        ArmTask::NineHolePeg => {
            let pick = [40.0, 30.0, 20.0, 95.0, 0.0, 95.0, 25.0, 5.0, 0.0];
            let mut w = vec![];
            for (elev, flex) in [(32.0, 100.0), (40.0, 85.0), (48.0, 70.0)] {
                for plane in [62.0, 76.0, 90.0] {
                    w.push(pick);
                    w.push([plane, elev, 5.0, flex, 0.0, 110.0, 15.0, -5.0, 0.0]);
                }
            }
            w.push(pick);
            w
        }
        // Pronation held (a pure hinge between the upper-arm and forearm sensors).
        ArmTask::ElbowFlexion => vec![
            [20.0, 15.0, 10.0, 5.0, 0.0, 90.0, 0.0, 0.0, 0.0],
            [70.0, 50.0, -15.0, 130.0, 0.0, 90.0, 10.0, 0.0, 0.0],
            [-10.0, 35.0, 20.0, 40.0, 0.0, 90.0, -10.0, 0.0, 0.0],
            [45.0, 60.0, 0.0, 120.0, 0.0, 90.0, 0.0, 0.0, 0.0],
            [20.0, 15.0, 10.0, 5.0, 0.0, 90.0, 0.0, 0.0, 0.0],
        ],
        ArmTask::Pronation => vec![
            [40.0, 25.0, 0.0, 90.0, 0.0, 90.0, 0.0, 0.0, 0.0],
            [50.0, 35.0, 10.0, 85.0, 0.0, 165.0, 10.0, 0.0, 0.0],
            [30.0, 20.0, -10.0, 95.0, 0.0, 15.0, -10.0, 0.0, 0.0],
            [40.0, 25.0, 0.0, 90.0, 0.0, 90.0, 0.0, 0.0, 0.0],
        ],
    }
}

/// Minimum-jerk position profile on `[0, 1]`.
#[inline]
fn min_jerk(t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
}

struct Trajectory {
    poses: Vec<Pose>,
    rest: f64,
    move_time: f64,
}

impl Trajectory {
    fn duration(&self) -> f64 {
        2.0 * self.rest + (self.poses.len() - 1) as f64 * self.move_time
    }

    /// Joint angles (rad) at time `t` (s).
    fn at(&self, t: f64) -> Pose {
        let u = ((t - self.rest) / self.move_time).clamp(0.0, (self.poses.len() - 1) as f64);
        let k = (u.floor() as usize).min(self.poses.len() - 2);
        let s = min_jerk(u - k as f64);
        let (a, b) = (&self.poses[k], &self.poses[k + 1]);
        std::array::from_fn(|i| (a[i] + s * (b[i] - a[i])).to_radians())
    }
}

/// The trunk's anatomical frame facing `heading` (X anterior, Y up, Z right) in ENU.
pub fn upright_trunk(heading: f64) -> Quat {
    let yaw = Quaternion::new((0.5 * heading).cos(), 0.0, 0.0, (0.5 * heading).sin());
    let up = Quaternion::new(std::f64::consts::FRAC_1_SQRT_2, std::f64::consts::FRAC_1_SQRT_2, 0.0, 0.0);
    row(&(yaw * up))
}

/// Mountings with errors: each of `nominal` turned by intrinsic ZYX angles drawn uniformly in
/// `±mount_error` rad, deterministic per `seed`.
pub fn mount_errors(nominal: &[Quat; 4], mount_error: f64, seed: u64) -> Result<[Quat; 4]> {
    if !(mount_error.is_finite() && mount_error >= 0.0) {
        return Err(Error::Value {
            arg: "mount_error",
            msg: format!("expected a non-negative angle, got {mount_error}."),
        });
    }
    let mut r = Rng::stream(seed, 0x4D4F554E54); // "MOUNT"
    let zyx = Sequence { axes: [2, 1, 0], extrinsic: false };
    Ok(std::array::from_fn(|k| {
        let e: [f64; 3] = std::array::from_fn(|_| mount_error * (2.0 * r.uniform() - 1.0));
        row(&(unit(&quat(&nominal[k])) * quat(&quat_from_euler(&zyx, &e))))
    }))
}

/// Simulates the arm motion of `settings` (see the module docs).
///
/// ```
/// use imuflow::kinematics::joints::Side;
/// use imuflow::simulate::arm::{ArmSettings, ArmTask, arm_motion};
/// let m = arm_motion(&ArmSettings::new(ArmTask::ElbowFlexion, Side::Right)).unwrap();
/// assert_eq!(m.sensors.len(), 4);
/// assert_eq!(m.still, 300);
/// ```
pub fn arm_motion(settings: &ArmSettings) -> Result<ArmMotion> {
    let s = settings;
    s.lengths.check()?;
    let pos = |arg: &'static str, x: f64| {
        if x.is_finite() && x > 0.0 {
            Ok(x)
        } else {
            Err(Error::Value { arg, msg: format!("expected a positive finite number, got {x}.") })
        }
    };
    let rate = pos("rate", s.rate)?;
    let move_time = pos("move_time", s.move_time)?;
    if !(s.rest.is_finite() && s.rest >= 0.0) {
        return Err(Error::Value {
            arg: "rest",
            msg: format!("expected a non-negative duration, got {}.", s.rest),
        });
    }
    if s.repetitions == 0 {
        return Err(Error::Value { arg: "repetitions", msg: "expected at least 1.".into() });
    }
    for (name, x) in [("trunk_sway", s.trunk_sway), ("heading", s.heading)] {
        if !x.is_finite() {
            return Err(Error::Value { arg: name, msg: format!("expected a finite angle, got {x}.") });
        }
    }
    if !s.shoulder.iter().all(|x| x.is_finite()) {
        return Err(Error::NonFinite { arg: "shoulder", row: 0 });
    }
    let mounts: Vec<Quaternion<f64>> = s.mounts.iter().map(|m| unit(&quat(m))).collect();
    if let Some(k) = mounts.iter().position(|m| !m.w.is_finite()) {
        return Err(Error::ZeroNorm { arg: "mounts", row: k });
    }
    let pattern = waypoints(s.task);
    // The size before anything is allocated (the poses too grow with the repetitions).
    let moves = (s.repetitions as f64 * pattern.len() as f64 + 1.0) * move_time;
    let size = ((2.0 * s.rest + moves) * rate).round();
    if size < 2.0 {
        return Err(Error::Value {
            arg: "rate",
            msg: format!("gives {size} samples at {rate} Hz; expected at least 2."),
        });
    }
    if size.is_nan() || size > super::motion::MAX_SAMPLES as f64 {
        return Err(Error::Value {
            arg: "repetitions",
            msg: format!(
                "give {size} samples at {rate} Hz; expected at most {} (checked before allocating).",
                super::motion::MAX_SAMPLES
            ),
        });
    }
    let mut poses = vec![N_POSE];
    for _ in 0..s.repetitions {
        poses.extend_from_slice(&pattern);
    }
    poses.push(N_POSE);
    let traj = Trajectory { poses, rest: s.rest, move_time };
    let n = (traj.duration() * rate).round() as usize;
    let base = quat(&upright_trunk(s.heading));
    let hip = Vector3::new(0.0, 0.0, 0.6);
    let l = s.lengths;
    let side_z = if s.side == Side::Right { 1.0 } else { -1.0 };
    // Where each sensor sits on its segment (segment frame, relative to the proximal joint or,
    // for the trunk, its origin).
    let offsets = [
        Vector3::new(-0.10, 0.25, 0.0),
        Vector3::new(0.0, -0.5 * l.upper_arm, 0.04 * side_z),
        Vector3::new(0.0, -0.8 * l.forearm, 0.0) + Vector3::new(-0.03, 0.0, 0.0),
        Vector3::new(-0.02, -0.5 * l.hand, 0.0),
    ];
    // Everything at sample k (k may run from −1 to n, for central differences and next_quat).
    let sample = |k: i64| {
        let t = k as f64 / rate;
        let a = traj.at(t);
        // The sway fades in after the still pose, so the calibration pose stays still.
        let sway = s.trunk_sway * min_jerk((t - s.rest) / 2.0);
        let sw = Sequence { axes: [2, 0, 1], extrinsic: false };
        let tr = quat_from_euler(
            &sw,
            &[
                sway * (2.0 * PI * 0.11 * t).sin(),
                0.6 * sway * (2.0 * PI * 0.07 * t).sin(),
                0.5 * sway * (2.0 * PI * 0.05 * t).sin(),
            ],
        );
        let trunk = base * quat(&tr);
        let ja = |j: usize| [a[3 * j], a[3 * j + 1], a[3 * j + 2]];
        let ua = trunk * quat(&rotation_of(Joint::Shoulder, s.side, &ja(0)));
        let fa = ua * quat(&rotation_of(Joint::Elbow, s.side, &ja(1)));
        let hd = fa * quat(&rotation_of(Joint::Wrist, s.side, &ja(2)));
        let origin = hip + rotate_vec(&trunk, &Vector3::new(0.0, 0.5, 0.0));
        let sh = origin + rotate_vec(&trunk, &Vector3::from(s.shoulder));
        let el = sh + rotate_vec(&ua, &Vector3::new(0.0, -l.upper_arm, 0.0));
        let wr = el + rotate_vec(&fa, &Vector3::new(0.0, -l.forearm, 0.0));
        let ha = wr + rotate_vec(&hd, &Vector3::new(0.0, -l.hand, 0.0));
        let segs = [trunk, ua, fa, hd];
        let anchors = [origin, sh, el, wr];
        let sensor_q: [Quat; 4] = std::array::from_fn(|i| row(&(segs[i] * mounts[i])));
        let sensor_p: [Vec3; 4] =
            std::array::from_fn(|i| (anchors[i] + rotate_vec(&segs[i], &offsets[i])).into());
        (
            [ja(0), ja(1), ja(2)],
            segs.map(|q| row(&q)),
            [sh, el, wr, ha].map(|v| -> Vec3 { v.into() }),
            sensor_q,
            sensor_p,
        )
    };
    // Samples −1 ..= n: the extra ones give central differences at both ends and next_quat.
    let all: Vec<_> = (-1..=n as i64).map(sample).collect();
    let inner = &all[1..=n];
    let angles: [Vec<[f64; 3]>; 3] = std::array::from_fn(|j| inner.iter().map(|x| x.0[j]).collect());
    let segments: [Vec<Quat>; 4] = std::array::from_fn(|i| inner.iter().map(|x| x.1[i]).collect());
    let joints: [Vec<Vec3>; 4] = std::array::from_fn(|i| inner.iter().map(|x| x.2[i]).collect());
    let r2 = rate * rate;
    let sensors = (0..4)
        .map(|i| {
            let acc = (1..=n)
                .map(|k| {
                    std::array::from_fn(|j| {
                        (all[k + 1].4[i][j] - 2.0 * all[k].4[i][j] + all[k - 1].4[i][j]) * r2
                    })
                })
                .collect();
            Motion {
                quat: inner.iter().map(|x| x.3[i]).collect(),
                pos: inner.iter().map(|x| x.4[i]).collect(),
                acc: Some(acc),
                next_quat: Some(all[n + 1].3[i]),
                rate,
            }
        })
        .collect();
    let still = ((s.rest * rate).floor() as usize).min(n);
    Ok(ArmMotion { angles, segments, joints, sensors, still })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::joints::joint_angles;

    #[test]
    fn truth_is_consistent_and_rest_is_still() {
        for side in [Side::Right, Side::Left] {
            let mut st = ArmSettings::new(ArmTask::Reach, side);
            st.trunk_sway = 0.1;
            st.mounts = mount_errors(&[[1.0, 0.0, 0.0, 0.0]; 4], 0.5, 3).unwrap();
            let m = arm_motion(&st).unwrap();
            let n = m.segments[0].len();
            assert_eq!(m.sensors[1].quat.len(), n);
            let j = joint_angles(Joint::Elbow, side, &m.segments[1], &m.segments[2], 1e-6).unwrap();
            for k in 0..n {
                for c in 0..3 {
                    assert!((j.angles[k][c] - m.angles[1][k][c]).abs() < 1e-9);
                }
            }
            // The first samples are the N-pose: still.
            assert_eq!(m.sensors[2].quat[0], m.sensors[2].quat[m.still - 1]);
            // The hand's height changes by about an arm length when reaching.
            let z: Vec<f64> = m.joints[3].iter().map(|p| p[2]).collect();
            let span =
                z.iter().cloned().fold(f64::MIN, f64::max) - z.iter().cloned().fold(f64::MAX, f64::min);
            assert!(span > 0.4, "{span}");
        }
        assert!(ArmTask::parse("jump").is_err());
    }
}
