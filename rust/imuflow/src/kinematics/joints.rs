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
    let n = crate::batch::common_len(&inp)?;
    // The block path (4 rows per lane set); a NaN, infinite or zero row sends the whole call to
    // the per-row path below, which reports it (and is the `IMUFLOW_SIMD=scalar` reference).
    let fast = if crate::simd::level() > crate::simd::Level::Scalar && n >= W {
        angle_blocks(joint, side, proximal, distal, n, gimbal_tol)
    } else {
        None
    };
    if let Some((angles, flagged)) = fast {
        // Every row is defined here; the gimbal test per row only where a block found a row
        // within the tolerance (or redid one), since no other row can be.
        let gimbal = if flagged { gimbal_rows(joint, &angles, gimbal_tol) } else { vec![false; n] };
        return Ok(JointAngles { angles, gimbal, missing: vec![false; n] });
    }
    let angles = joint_angles_rows(joint, side, proximal, distal, &inp)?;
    let missing: Vec<bool> = angles.iter().map(|a| a[0].is_nan()).collect();
    let gimbal =
        angles.iter().map(|a| !a[0].is_nan() && joint.singularity_distance(a) <= gimbal_tol).collect();
    Ok(JointAngles { angles, gimbal, missing })
}

/// Whether each row of (finite) angles is within `tol` of the singularity: the test of
/// [`Joint::singularity_distance`] written once per joint outside the loop, so that the loop has
/// no branch and is vectorised (with the default tolerance of 5° some rows of most recordings
/// are flagged, so this runs on most calls).
fn gimbal_rows(joint: Joint, angles: &[[f64; 3]], tol: f64) -> Vec<bool> {
    // (every joint but the shoulder has the elbow's decomposition and distance)
    match joint {
        Joint::Shoulder => angles.iter().map(|a| Joint::Shoulder.singularity_distance(a) <= tol).collect(),
        _ => angles.iter().map(|a| Joint::Elbow.singularity_distance(a) <= tol).collect(),
    }
}

/// The per-row path of [`joint_angles`].
fn joint_angles_rows(
    joint: Joint,
    side: Side,
    proximal: &[Quat],
    distal: &[Quat],
    inp: &[Input<'_>],
) -> Result<Vec<[f64; 3]>> {
    map_rows(
        inp,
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
    )
}

/// Rows per block of the block path (the lanes of [`crate::simd::F4`]).
const W: usize = 4;
/// [`JointBlocks`]' flags: a row of the block needs the per-row code (near the singularity, zero
/// or not finite: its angles were set to NaN); a row lies within the gimbal tolerance.
const REDO: u64 = 1;
const GIMBAL: u64 = 2;

/// [`joint_angles`]' angles on blocks of [`W`] rows over [`crate::simd::F4`] lanes, written
/// straight into the output by [`crate::batch::fill_rows`] (dispatched, in parts on the pool for
/// large inputs); `n` rows, an input of one row broadcasts. Rows near the singularity are redone
/// by [`scalar_angles`] (the closed form's own fallback); `None` when a row stays undefined (NaN,
/// infinite or zero: the caller's per-row path reports it). With the angles, whether any row
/// was flagged (within `tol` of the singularity, or redone).
fn angle_blocks(
    joint: Joint,
    side: Side,
    p: &[Quat],
    q: &[Quat],
    n: usize,
    tol: f64,
) -> Option<(Vec<[f64; 3]>, bool)> {
    let (blocks, flags) = crate::batch::fill_rows(n.div_ceil(W), JointBlocks { joint, side, p, q, tol });
    let mut out = blocks.into_flattened();
    out.truncate(n);
    if flags & REDO != 0 {
        for (i, o) in out.iter_mut().enumerate() {
            if !o.iter().all(|v| v.is_finite()) {
                *o = scalar_angles(joint, side, &at(p, i), &at(q, i));
                if !o.iter().all(|v| v.is_finite()) {
                    return None;
                }
            }
        }
    }
    Some((out, flags != 0))
}

/// The block kernel of [`angle_blocks`], for [`crate::batch::fill_rows`]: block `b` of rows.
#[derive(Clone, Copy)]
struct JointBlocks<'a> {
    joint: Joint,
    side: Side,
    p: &'a [Quat],
    q: &'a [Quat],
    tol: f64,
}

impl crate::batch::RowFn<[[f64; 3]; W], u64> for JointBlocks<'_> {
    #[inline(always)]
    fn row<const FMA: bool>(self, b: usize) -> ([[f64; 3]; W], u64) {
        // A partial last block is padded with a rotation far from both decompositions'
        // singularities (Rx(1.29 rad) after the identity), so that padding is never flagged.
        let a = crate::batch::block_of(self.p, b, [1.0, 0.0, 0.0, 0.0]);
        let d = crate::batch::block_of(self.q, b, [0.8, 0.6, 0.0, 0.0]);
        angle_block::<FMA>(self.joint, self.side, &a, &d, self.tol)
    }
}

/// One row of the per-row path: the joint rotation `p* ⊗ q`, mirrored, by [`angles_fast`].
#[inline]
fn scalar_angles(joint: Joint, side: Side, p: &Quat, q: &Quat) -> [f64; 3] {
    let r = quat(p).conjugate() * quat(q);
    if r.norm_squared() > 0.0 { angles_fast(joint, &mirror(side, row(&r))) } else { [f64::NAN; 3] }
}

/// [`angles_fast`]'s closed forms on 4 rows: `r = a* ⊗ b` (Hamilton), mirrored for a left arm,
/// then the matrix elements and three `atan2_f4`. Lanes within 1e-6 of the singularity
/// (relative to `|r|²`; also zero and non-finite ones) get NaN angles; [`REDO`] when a lane's
/// angles are not finite;
/// [`GIMBAL`] when a lane's middle angle is within `tol` of the singularity
/// ([`Joint::singularity_distance`] on lanes).
#[inline(always)]
fn angle_block<const FMA: bool>(
    joint: Joint,
    side: Side,
    a: &[Quat; 4],
    b: &[Quat; 4],
    tol: f64,
) -> ([[f64; 3]; 4], u64) {
    use crate::fastmath::atan2_f4;
    use crate::rotation::euler::wrap_lanes;
    use crate::simd::{F, F4};
    let col = |m: &[Quat; 4], i: usize| F([m[0][i], m[1][i], m[2][i], m[3][i]]);
    let (aw, ax, ay, az) = (col(a, 0), col(a, 1), col(a, 2), col(a, 3));
    let (bw, bx, by, bz) = (col(b, 0), col(b, 1), col(b, 2), col(b, 3));
    let w = aw.fmadd::<FMA>(bw, ax.fmadd::<FMA>(bx, ay.fmadd::<FMA>(by, az * bz)));
    let x = aw.fmadd::<FMA>(bx, az.fmadd::<FMA>(by, -(ax.fmadd::<FMA>(bw, ay * bz))));
    let y = aw.fmadd::<FMA>(by, ax.fmadd::<FMA>(bz, -(ay.fmadd::<FMA>(bw, az * bx))));
    let z = aw.fmadd::<FMA>(bz, ay.fmadd::<FMA>(bx, -(ax.fmadd::<FMA>(by, az * bw))));
    let (x, y) = match side {
        Side::Right => (x, y),
        Side::Left => (-x, -y),
    };
    let two = F4::splat(2.0);
    let n2 = w.fmadd::<FMA>(w, x.fmadd::<FMA>(x, y.fmadd::<FMA>(y, z * z)));
    let (ww, xx, yy, zz) = (w * w, x * x, y * y, z * z);
    let r01 = two * x.fmadd::<FMA>(y, -(w * z));
    let r21 = two * y.fmadd::<FMA>(z, w * x);
    let r11 = ww - xx + yy - zz;
    let (first, middle, third, s) = match joint {
        Joint::Shoulder => {
            let r10 = two * x.fmadd::<FMA>(y, w * z);
            let r12 = two * y.fmadd::<FMA>(z, -(w * x));
            let s = r10.fmadd::<FMA>(r10, r12 * r12).sqrt();
            (atan2_f4::<FMA>(-r01, -r21), atan2_f4::<FMA>(s, r11), atan2_f4::<FMA>(-r10, r12), s)
        }
        _ => {
            let r20 = two * x.fmadd::<FMA>(z, -(w * y));
            let r22 = ww - xx - yy + zz;
            let c = r20.fmadd::<FMA>(r20, r22 * r22).sqrt();
            (atan2_f4::<FMA>(-r01, r11), atan2_f4::<FMA>(r21, c), atan2_f4::<FMA>(-r20, r22), c)
        }
    };
    // Not `s <= 1e-6·|r|²` but its negation, so that NaN lanes are not `fine` either.
    let fine = (F4::splat(1e-6) * n2).lt(s);
    let first = fine.select(wrap_lanes(first), F4::splat(f64::NAN));
    let third = wrap_lanes(third);
    let m = middle.abs();
    let dist = match joint {
        Joint::Shoulder => m.min((F4::splat(PI) - m).abs()),
        _ => (F4::splat(FRAC_PI_2) - m).abs(),
    };
    let bad = [first, middle, third].iter().fold(0, |acc, v| crate::batch::non_finite_bits(acc, &v.0));
    let flags = (bad >> 63) * REDO + u64::from(dist.le(F4::splat(tol)).any()) * GIMBAL;
    // Through memory, as `rotation::euler`'s blocks: rows built straight from the lanes made the
    // vectoriser split the block's arithmetic into `xmm` pieces and scalars.
    let cols = std::hint::black_box([first.0, middle.0, third.0]);
    (std::array::from_fn(|l| [cols[0][l], cols[1][l], cols[2][l]]), flags)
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

/// The two sensors' unit orientations per row (`None` where either is NaN: missing); an error
/// names `q_proximal`/`q_distal` and the row for an infinite or zero quaternion.
type Pair = (nalgebra::Quaternion<f64>, nalgebra::Quaternion<f64>);
type Unit = nalgebra::UnitQuaternion<f64>;
fn pairs(q1: &[Quat], q2: &[Quat]) -> Result<Vec<Option<Pair>>> {
    if q1.len() != q2.len() {
        return Err(Error::Length { args: ("q_proximal", "q_distal"), got: (q1.len(), q2.len()) });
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
    Ok(rot)
}

/// Checks a joint's zero rows: a non-empty range within the `n` rows.
fn check_zero(zero: &std::ops::Range<usize>, n: usize) -> Result<()> {
    if zero.start >= zero.end || zero.end > n {
        return Err(Error::Value {
            arg: "zero",
            msg: format!("expected a non-empty range of rows within 0..{n}, got {zero:?}."),
        });
    }
    Ok(())
}

/// The joint rotations `r = q₁* ⊗ Rz(δ) ⊗ q₂` per row and their mean over the zero rows
/// (sign-aligned chordal mean); an error when no zero row has both sensors.
fn relative_rows(
    rot: &[Option<Pair>],
    delta: impl Fn(usize) -> f64,
    zero: &std::ops::Range<usize>,
) -> Result<(Vec<Option<nalgebra::Quaternion<f64>>>, Unit)> {
    use crate::rotation::quaternion::from_axis_angle_unit;
    let rz = |k: usize| from_axis_angle_unit(&nalgebra::Vector3::z(), delta(k));
    let r: Vec<_> = rot.iter().enumerate().map(|(k, p)| p.map(|(a, b)| a.conjugate() * rz(k) * b)).collect();
    let mut sum = nalgebra::Quaternion::new(0.0, 0.0, 0.0, 0.0);
    for q in r[zero.clone()].iter().flatten() {
        sum += if q.coords.dot(&sum.coords) < 0.0 { -q } else { *q };
    }
    if sum.norm() == 0.0 {
        return Err(Error::Value {
            arg: "q_proximal",
            msg: "expected a row with both sensors among the zero rows (`zero`).".into(),
        });
    }
    Ok((r, Unit::new_normalize(sum)))
}

/// A 2-DoF joint's angles over time (a knee with ab/adduction, an elbow's flexion and
/// pronation, a universal joint), with the heading between the sensors' references.
#[derive(Clone, Debug, PartialEq)]
pub struct TwoDof {
    /// Per row, the rotation (rad, in (−π, π]) about `j1` (fixed in the proximal sensor) and
    /// about `j2` (fixed in the distal one), both 0 at the zero pose; NaN where a sensor is missing.
    pub angles: Vec<[f64; 2]>,
    /// Per row, how far (rad) the distal axis leaves the cone it sweeps about `j1` at the
    /// zero pose's angle (0 for an ideal 2-DoF joint; the third, unmodelled degree of freedom).
    pub residual: Vec<f64>,
    /// `δ` (rad): `Rz(δ) ⊗ q₂` is in sensor 1's reference (ENU, rotation about global z).
    pub delta: f64,
    /// The cosine of the axes' angle (given, or fitted with `δ`).
    pub cos_angle: f64,
    /// How well the rows fix `δ` (as [`crate::kinematics::calibration::Heading::excitation`]).
    pub excitation: f64,
    /// RMS of the constraint's residual at `δ` (cosine units).
    pub rms: f64,
}

/// The angles of a 2-DoF joint from its two sensors' orientations (6D ones suffice) and its
/// two axes: `j1` fixed in the proximal sensor's frame, `j2` in the distal one's, so that the
/// joint rotation is `Rot(j₁, α) · C · Rot(j₂, β)` (C: the zero pose's). The heading offset of
/// sensor 2's reference comes from the constraint `j₁·(q₁* Rz(δ) q₂ j₂) = cos φ` (the axes keep
/// their angle φ: Laidig, Lehmann, Bégin & Seel, EMBC 2019; Laidig et al. 2017), fitted with
/// `cos φ` when `cos_angle` is `None`. Per row, `α` is the turn about `j₁` of the distal axis
/// (`r j₂`, `r = q₁* Rz(δ) q₂`) from its zero-pose direction `C j₂`, and `β` the turn about `j₂`
/// left in `(Rot(j₁, α) C)* r`; `C` is the mean of `r` over the rows `zero`. Exact for an ideal
/// 2-DoF joint; NaN rows stay NaN. An error when the axes are (nearly) parallel (within 5°:
/// the two angles are then not separable) or no zero row has both sensors. `window = Some(w)`:
/// `δ` is instead fitted per row over the rows within `w` of it (the same least squares on
/// running sums, Newton from the neighbouring row's `δ`), following a drift of the references'
/// relative heading; the reported `delta` is then the whole recording's.
pub fn two_dof_angles(
    q1: &[Quat],
    q2: &[Quat],
    j1: &crate::rotation::quaternion::Vec3,
    j2: &crate::rotation::quaternion::Vec3,
    cos_angle: Option<f64>,
    zero: std::ops::Range<usize>,
    window: Option<usize>,
) -> Result<TwoDof> {
    use crate::kinematics::calibration::heading_from_axes;
    use crate::rotation::quaternion::{from_axis_angle_unit, rotate_vec};
    use nalgebra::Vector3;
    let rot = pairs(q1, q2)?;
    check_zero(&zero, q1.len())?;
    let h = heading_from_axes(q1, q2, j1, j2, cos_angle)
        .map_err(|e| e.renamed(&[("q1", "q_proximal"), ("q2", "q_distal")]))?;
    let (a1, a2) = (Vector3::from(*j1).normalize(), Vector3::from(*j2).normalize());
    // The axes' angle is the joint's, one constant: the windows fit only the heading, with the
    // whole recording's angle (a per-window angle let the real elbow's heading jump to spurious
    // minima, `benches/kinematics_fullbody.py`'s arms).
    let deltas = window.map(|w| {
        let mut c = h.cos_angle;
        let mut d = windowed_deltas(&rot, &a1, &a2, Some(c), h.delta, w);
        if cos_angle.is_none() {
            // Alternating least squares on the same cost: the angle given the per-row headings,
            // then the headings again (the one-heading fit's angle absorbs part of the drift).
            for _ in 0..2 {
                c = mean_cos(&rot, &a1, &a2, &d);
                d = windowed_deltas(&rot, &a1, &a2, Some(c), h.delta, w);
            }
        }
        d
    });
    let (r, c) = relative_rows(&rot, |k| deltas.as_ref().map_or(h.delta, |d| d[k]), &zero)?;
    if h.cos_angle.abs() > 5f64.to_radians().cos() {
        return Err(Error::Value {
            arg: if cos_angle.is_some() { "cos_angle" } else { "j2" },
            msg: format!(
                "the joint's axes are {:.1}° apart (at least 5° needed): a 2-DoF joint needs two axes.",
                h.cos_angle.abs().min(1.0).acos().to_degrees()
            ),
        });
    }
    let v0 = c * a2;
    let turn = |from: &Vector3<f64>, to: &Vector3<f64>, axis: &Vector3<f64>| {
        let (f, t) = (from - axis * axis.dot(from), to - axis * axis.dot(to));
        f.cross(&t).dot(axis).atan2(f.dot(&t))
    };
    let u2 = {
        let a = if a2.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
        (a - a2 * a2.dot(&a)).normalize()
    };
    let cone = v0.dot(&a1).clamp(-1.0, 1.0).asin();
    let mut angles = Vec::with_capacity(r.len());
    let mut residual = Vec::with_capacity(r.len());
    for q in &r {
        let Some(q) = q else {
            angles.push([f64::NAN; 2]);
            residual.push(f64::NAN);
            continue;
        };
        let v = rotate_vec(q, &a2);
        let alpha = turn(&v0, &v, &a1);
        let e = from_axis_angle_unit(&a1, alpha) * c.quaternion();
        let d = e.conjugate() * q;
        let beta = turn(&u2, &rotate_vec(&d, &u2), &a2);
        angles.push([alpha, beta]);
        residual.push(v.dot(&a1).clamp(-1.0, 1.0).asin() - cone);
    }
    Ok(TwoDof {
        angles,
        residual,
        delta: h.delta,
        cos_angle: h.cos_angle,
        excitation: h.excitation,
        rms: h.rms,
    })
}

/// The mean of `j₁·(q₁* Rz(δ_k) q₂ j₂)` over the rows with both sensors (the least-squares
/// constant cosine of the axes' angle given per-row headings), clamped to [−1, 1].
fn mean_cos(
    rot: &[Option<Pair>],
    a1: &nalgebra::Vector3<f64>,
    a2: &nalgebra::Vector3<f64>,
    d: &[f64],
) -> f64 {
    use crate::kinematics::calibration::constraint_terms;
    use crate::rotation::quaternion::rotate_vec;
    let (mut sum, mut n) = (0.0, 0usize);
    for (r, dk) in rot.iter().zip(d) {
        if let Some((a, b)) = r {
            let (c, s, z) = constraint_terms(&rotate_vec(a, a1), &rotate_vec(b, a2));
            sum += c * dk.cos() + s * dk.sin() + z;
            n += 1;
        }
    }
    (sum / n.max(1) as f64).clamp(-1.0, 1.0)
}

/// Per row, the `δ` minimising the 2-DoF constraint's squared residual over the rows within
/// `w` of it: `f(δ) = xᵀ M x` with `x = (cos δ, sin δ, 1)` and `M` the window's scatter of the
/// rows' terms `(C, S, Z − cos φ)` (centred when `cos φ` is `None`), from prefix sums; Newton
/// steps from the previous row's `δ` (the first row's from `start`). Windows without a row
/// keep the previous `δ`.
fn windowed_deltas(
    rot: &[Option<Pair>],
    a1: &nalgebra::Vector3<f64>,
    a2: &nalgebra::Vector3<f64>,
    cos_angle: Option<f64>,
    start: f64,
    w: usize,
) -> Vec<f64> {
    use crate::kinematics::calibration::constraint_terms;
    use crate::rotation::quaternion::rotate_vec;
    let known = cos_angle.unwrap_or(0.0);
    // Prefix sums of [n, C, S, Z, CC, SS, ZZ, CS, CZ, SZ].
    let mut p = vec![[0.0f64; 10]; rot.len() + 1];
    for (k, r) in rot.iter().enumerate() {
        let mut x = p[k];
        if let Some((a, b)) = r {
            let (c, s, z) = constraint_terms(&rotate_vec(a, a1), &rotate_vec(b, a2));
            let z = z - known;
            for (i, v) in [1.0, c, s, z, c * c, s * s, z * z, c * s, c * z, s * z].iter().enumerate() {
                x[i] += v;
            }
        }
        p[k + 1] = x;
    }
    let mut d = start;
    (0..rot.len())
        .map(|k| {
            let (lo, hi) = (k.saturating_sub(w), (k + w + 1).min(rot.len()));
            let m: [f64; 10] = std::array::from_fn(|i| p[hi][i] - p[lo][i]);
            let n = m[0];
            if n < 1.0 {
                return d;
            }
            let (mut cc, mut ss, mut cs, mut cz, mut sz) = (m[4], m[5], m[7], m[8], m[9]);
            if cos_angle.is_none() {
                let (mc, ms, mz) = (m[1] / n, m[2] / n, m[3] / n);
                cc -= n * mc * mc;
                ss -= n * ms * ms;
                cs -= n * mc * ms;
                cz -= n * mc * mz;
                sz -= n * ms * mz;
            }
            for _ in 0..8 {
                let (s, c) = d.sin_cos();
                let g = (ss - cc) * s * c + cs * (c * c - s * s) - cz * s + sz * c;
                let h = (ss - cc) * (c * c - s * s) - 4.0 * cs * s * c - cz * c - sz * s;
                let step = if h > 0.0 { -g / h } else { -g.signum() * 0.05 };
                d += step.clamp(-0.1, 0.1);
                if step.abs() < 1e-12 {
                    break;
                }
            }
            d
        })
        .collect()
}

/// A spherical (3-DoF) joint's rotation per row, `J = r ⊗ C*` with `r = q₁* ⊗ Rz(δ) ⊗ q₂` and
/// `C` the mean of `r` over the rows `zero` — the distal sensor's rotation in the proximal
/// sensor's frame since the zero pose (identity there). No constraint fixes `δ` for a
/// spherical joint: it is given (0 when both references share a heading, e.g. 9D
/// orientations, or from a neighbouring hinge). NaN rows stay NaN.
pub fn spherical(q1: &[Quat], q2: &[Quat], delta: f64, zero: std::ops::Range<usize>) -> Result<Vec<Quat>> {
    if !delta.is_finite() {
        return Err(Error::Value { arg: "delta", msg: format!("expected a finite heading, got {delta}.") });
    }
    let rot = pairs(q1, q2)?;
    check_zero(&zero, q1.len())?;
    let (r, c) = relative_rows(&rot, |_| delta, &zero)?;
    let ci = c.quaternion().conjugate();
    Ok(r.iter().map(|q| q.map_or([f64::NAN; 4], |q| row(&(q * ci)))).collect())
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
    use crate::rotation::quaternion::rotate_vec;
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
    check_zero(&zero, q1.len())?;
    let rot = pairs(q1, q2)?;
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
        let mut rng = crate::test_rng::Xorshift(0x9E37_79B9_7F4A_7C15u64);
        let mut next = move || rng.uniform();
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
    fn block_kernel_matches_the_row_path() {
        let mut rng = crate::test_rng::Xorshift(0x2545_F491_4F6C_DD1Du64);
        let mut next = move || rng.uniform();
        let n = 2003; // a partial last block
        let p: Vec<Quat> = (0..n).map(|_| [next(), next(), next(), next()]).collect();
        let mut q: Vec<Quat> = (0..n).map(|_| [next(), next(), next(), next()]).collect();
        for joint in [Joint::Shoulder, Joint::Elbow, Joint::Wrist] {
            for side in [Side::Right, Side::Left] {
                // Rows at and near each decomposition's singularity.
                for (i, a) in [[0.3, 0.0, 0.2], [0.3, 1e-9, 0.2], [0.3, PI, 0.2], [0.1, FRAC_PI_2, 0.4]]
                    .iter()
                    .enumerate()
                {
                    let r = rotation_of(joint, side, a);
                    q[10 + i] = row(&(quat(&p[10 + i]) * quat(&r)));
                }
                for prox in [&p[..], &p[..1]] {
                    let inp = [Input::new("proximal", prox), Input::new("distal", &q)];
                    let want = joint_angles_rows(joint, side, prox, &q, &inp).unwrap();
                    let tol = 1e-3;
                    let got = crate::simd::on_each_level(|| angle_blocks(joint, side, prox, &q, n, tol));
                    let flagged = (0..n).any(|i| joint.singularity_distance(&want[i]) <= tol);
                    for (got, flags) in got.into_iter().map(|g| g.expect("finite rows")) {
                        // The flag is set whenever a row needs the gimbal test.
                        assert!(flags || !flagged, "{joint:?} {side:?}");
                        for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                            for c in 0..3 {
                                // Bound: the closed forms' rounding (products, FMA) through atan2.
                                assert!(
                                    wrap(g[c] - w[c]).abs() < 1e-12,
                                    "{joint:?} {side:?} row {i}: {g:?} {w:?}"
                                );
                            }
                        }
                    }
                }
                // The padding of a partial last block is never flagged; a NaN or zero row
                // leaves the block path (the per-row path reports it: a NaN row is missing).
                let (_, flags) = angle_blocks(joint, side, &p[..7], &q[..7], 7, 1e-3).unwrap();
                assert!(!flags, "{joint:?} {side:?}");
                let mut bad = q.clone();
                bad[1001] = [f64::NAN; 4];
                assert!(angle_blocks(joint, side, &p, &bad, n, 1e-3).is_none());
                let j = joint_angles(joint, side, &p, &bad, 1e-3).unwrap();
                assert!(j.missing.iter().enumerate().all(|(i, m)| *m == (i == 1001)));
                bad[1001] = [0.0; 4];
                assert!(angle_blocks(joint, side, &p, &bad, n, 1e-3).is_none());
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
    fn two_dof_and_spherical_joints_of_a_simulated_chain_with_6d_headings() {
        use crate::rotation::quaternion::{from_axis_angle_unit, quat, rotate_vec, row, unit};
        use nalgebra::Vector3;
        // Segment 0 swings freely; joint 0 is 2-DoF (axes 80° apart, not the frames' axes),
        // joint 1 spherical. Each sensor has its own mounting and its reference its own heading.
        let m =
            [[0.9, 0.1, -0.3, 0.3], [0.6, -0.5, 0.4, 0.5], [0.7, 0.2, 0.2, -0.66]].map(|q| unit(&quat(&q)));
        let off = [0.3, 1.1, -2.0].map(|d: f64| from_axis_angle_unit(&Vector3::z(), d));
        let j1 = Vector3::new(0.2, 0.1, 1.0).normalize();
        let j2 = Vector3::new(0.1, 1.0, 0.0).normalize();
        let c = from_axis_angle_unit(&Vector3::new(1.0, 0.0, 0.2).normalize(), 0.35);
        let mut q: [Vec<Quat>; 3] = [vec![], vec![], vec![]];
        let (mut truth, mut sph) = (vec![], vec![]);
        for k in 0..800 {
            let t = k as f64 * 0.01;
            let base = from_axis_angle_unit(
                &Vector3::new(0.3 * t.sin(), 1.0, 0.2).normalize(),
                0.8 * (0.5 * t).sin(),
            );
            let (al, be) = (0.9 * (1.3 * t).sin(), 0.7 * (0.9 * t).cos() - 0.7);
            let s1 = base * from_axis_angle_unit(&j1, al) * c * from_axis_angle_unit(&j2, be);
            let j = from_axis_angle_unit(
                &Vector3::new((0.4 * t).sin(), 0.5, 1.0).normalize(),
                0.6 * (0.8 * t).sin(),
            );
            let s2 = s1 * j;
            for (i, s) in [base, s1, s2].iter().enumerate() {
                q[i].push(row(&(off[i] * s * m[i])));
            }
            truth.push([al, be]);
            sph.push(j);
        }
        let (a1, a2) = (rotate_vec(&m[0].conjugate(), &j1), rotate_vec(&m[1].conjugate(), &j2));
        let windows = [None, Some(50)];
        for (cos, window) in
            [None, Some(j1.dot(&rotate_vec(&c, &j2)))].into_iter().flat_map(|c| windows.map(|w| (c, w)))
        {
            let h = two_dof_angles(&q[0], &q[1], &a1.into(), &a2.into(), cos, 0..1, window).unwrap();
            assert!(h.rms < 1e-9 && (h.cos_angle - j1.dot(&rotate_vec(&c, &j2))).abs() < 1e-9, "{h:?}");
            for (k, a) in h.angles.iter().enumerate() {
                for i in 0..2 {
                    assert!(wrap(a[i] - (truth[k][i] - truth[0][i])).abs() < 1e-9, "row {k}: {a:?}");
                }
                assert!(h.residual[k].abs() < 1e-9);
            }
        }
        // The spherical joint, with the heading between sensors 1 and 2 given (here known):
        // r ⊗ C* = m₁* (J_k J₀*) m₁, the joint's rotation since the zero pose in sensor 1's frame.
        let d = 1.1 - (-2.0); // off₁ ⊗ off₂*
        let r = spherical(&q[1], &q[2], d, 0..1).unwrap();
        for (k, x) in r.iter().enumerate() {
            let want = row(&(m[1].conjugate() * sph[k] * sph[0].conjugate() * m[1]));
            assert!(angle_between(&[*x], &[want]).unwrap()[0] < 1e-9, "row {k}");
        }
        assert!(spherical(&q[1], &q[2], f64::NAN, 0..1).is_err());
        assert!(spherical(&q[1], &q[2], 0.0, 3..3).is_err());
        // Parallel axes are not a 2-DoF joint.
        let e = two_dof_angles(&q[0], &q[1], &a1.into(), &a2.into(), Some(1.0), 0..1, None);
        assert!(matches!(e, Err(Error::Value { arg: "cos_angle", .. })), "{:?}", e.map(|h| h.cos_angle));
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
