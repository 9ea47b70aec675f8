//! Euler angles in all 12 sequences (seed Table 1, §III.1), named as scipy names them:
//! upper case is intrinsic (rotations about the moving axes), lower case extrinsic (fixed axes).
//! The seed's roll/pitch/yaw is intrinsic `"ZYX"` with angles `(ψ, θ, φ)`, so that
//! `R_GS = Rz(ψ)·Ry(θ)·Rx(φ)` (seed eq. 9).
//!
//! Quaternion → angles uses the direct method of Bernardes & Viollet, "Quaternion to Euler
//! angles conversion: A direct, general and computationally efficient method", PLoS ONE 17(11),
//! 2022, the method scipy uses. At gimbal lock (middle angle within [`GIMBAL_TOL`] of 0 or π for
//! proper sequences, of ±π/2 for Tait–Bryan ones) the first and third angles are not separable:
//! the third is set to zero and the first carries the whole rotation, as scipy does.

use super::quaternion::{Quat, row, tame};
use crate::batch::{Input, map_rows, never_invalid};
use crate::error::{Error, Result};
use crate::fastmath::atan2;
use crate::simd::{F, F4, M};
use nalgebra::Quaternion;
use std::f64::consts::{FRAC_PI_2, PI};

/// Distance (rad) of the middle angle from its singular value below which a rotation counts as
/// gimbal-locked (scipy uses the same).
pub const GIMBAL_TOL: f64 = 1e-7;

/// A parsed Euler sequence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sequence {
    /// Axis indices (0 = x, 1 = y, 2 = z) in the order the sequence names them.
    pub axes: [usize; 3],
    /// Fixed axes (lower case) or moving axes (upper case).
    pub extrinsic: bool,
}

impl Sequence {
    /// Parses `"xyz"`-style (extrinsic) or `"XYZ"`-style (intrinsic) names.
    pub fn parse(seq: &str) -> Result<Self> {
        let bad = |why: &str| {
            Error::Sequence(format!(
                "Expected `seq` to be 3 axes from 'xyz' (extrinsic) or 'XYZ' (intrinsic), {why}, got {seq:?}."
            ))
        };
        let chars: Vec<char> = seq.chars().collect();
        if chars.len() != 3 {
            return Err(bad("exactly 3 of them"));
        }
        let extrinsic = chars.iter().all(|c| matches!(c, 'x' | 'y' | 'z'));
        let intrinsic = chars.iter().all(|c| matches!(c, 'X' | 'Y' | 'Z'));
        if !(extrinsic || intrinsic) {
            return Err(bad("all of one case"));
        }
        let mut axes = [0; 3];
        for (k, c) in chars.iter().enumerate() {
            axes[k] = match c.to_ascii_lowercase() {
                'x' => 0,
                'y' => 1,
                _ => 2,
            };
        }
        if axes[0] == axes[1] || axes[1] == axes[2] {
            return Err(bad("with no two consecutive axes equal"));
        }
        Ok(Sequence { axes, extrinsic })
    }

    /// Proper Euler (first axis repeated, e.g. ZXZ) rather than Tait–Bryan (e.g. ZYX).
    pub fn is_proper(&self) -> bool {
        self.axes[0] == self.axes[2]
    }
}

fn elementary(axis: usize, angle: f64) -> Quaternion<f64> {
    let (s, c) = (0.5 * angle).sin_cos();
    let mut v = [0.0; 3];
    v[axis] = s;
    Quaternion::new(c, v[0], v[1], v[2])
}

/// The quaternion of one set of Euler angles (rad), given in the order the sequence names the axes.
#[inline]
pub fn quat_from_euler(seq: &Sequence, a: &[f64; 3]) -> Quat {
    let mut q = elementary(seq.axes[0], a[0]);
    for k in 1..3 {
        let e = elementary(seq.axes[k], a[k]);
        q = if seq.extrinsic { e * q } else { q * e };
    }
    row(&q)
}

/// The Euler angles (rad) of one quaternion (any non-zero norm); the first and third in [−π, π), the middle in
/// [0, π] (proper) or [−π/2, π/2] (Tait–Bryan).
#[inline]
pub fn euler_from_quat(seq: &Sequence, q: &Quat) -> [f64; 3] {
    // The method is written for extrinsic sequences; an intrinsic one is the reversed extrinsic.
    let [mut i, j, mut k] = seq.axes;
    if !seq.extrinsic {
        std::mem::swap(&mut i, &mut k);
    }
    let proper = i == k;
    if proper {
        k = 3 - i - j;
    }
    let sign = ((i as i32 - j as i32) * (j as i32 - k as i32) * (k as i32 - i as i32) / 2) as f64;
    let (w, v) = (q[0], [q[1], q[2], q[3]]);
    let (a, b, c, d) = if proper {
        (w, v[i], v[j], v[k] * sign)
    } else {
        (w - v[j], v[i] + v[k] * sign, v[j] + w, v[k] * sign - v[i])
    };
    let mid = 2.0 * atan2((c * c + d * d).sqrt(), (a * a + b * b).sqrt());
    let half_sum = atan2(b, a);
    let half_diff = atan2(d, c);
    let near_zero = mid.abs() <= GIMBAL_TOL;
    let locked = near_zero || (mid - PI).abs() <= GIMBAL_TOL;
    // Slots of the extrinsic formulation's first and third angle in the user's order.
    let (first, third) = if seq.extrinsic { (0, 2) } else { (2, 0) };
    let mut out = [0.0, mid, 0.0];
    if locked {
        // The user's third angle stays zero; the first carries the whole rotation.
        out[0] =
            if near_zero { 2.0 * half_sum } else { 2.0 * half_diff * if seq.extrinsic { -1.0 } else { 1.0 } };
    } else {
        out[first] = half_sum - half_diff;
        out[third] = half_sum + half_diff;
    }
    if !proper {
        out[third] *= sign;
        out[1] -= FRAC_PI_2;
    }
    out.map(wrap)
}

/// Wraps an angle in (−3π, 3π) to [−π, π) (a branch, not `fmod`, which is slow).
#[inline]
pub(crate) fn wrap(x: f64) -> f64 {
    if x < -PI {
        x + 2.0 * PI
    } else if x >= PI {
        x - 2.0 * PI
    } else {
        x
    }
}

/// Distance (rad) of the middle angle of [`euler_from_quat`]'s angles from its singular value
/// (0 or π for proper sequences, ±π/2 for Tait–Bryan ones); NaN for a NaN row. Near the
/// singularity an orientation error ε becomes an error of up to ε/sin(distance) in the first
/// and third angles, so a plot or a table can mark the rows closer than a tolerance of its own.
#[inline]
pub fn singularity_distance(seq: &Sequence, angles: &[f64; 3]) -> f64 {
    let m = angles[1].abs();
    if seq.is_proper() { m.min(PI - m) } else { (FRAC_PI_2 - m).abs() }
}

/// [`singularity_distance`] of every row of angles (rad).
///
/// ```
/// use imuflow::rotation::euler::{Sequence, singularity_distances};
/// let zyx = Sequence::parse("ZYX").unwrap();
/// let d = singularity_distances(&zyx, &[[0.3, 1.5, 0.1], [0.0, -1.6, 0.0]]);
/// assert!((d[0] - (std::f64::consts::FRAC_PI_2 - 1.5)).abs() < 1e-15 && d[1] < 0.03);
/// ```
pub fn singularity_distances(seq: &Sequence, angles: &[[f64; 3]]) -> Vec<f64> {
    angles.iter().map(|a| singularity_distance(seq, a)).collect()
}

/// Whether angles returned by [`euler_from_quat`] sit at gimbal lock.
#[inline]
pub fn is_gimbal_locked(seq: &Sequence, angles: &[f64; 3]) -> bool {
    singularity_distance(seq, angles) <= GIMBAL_TOL
}

/// Euler angles (rad) to unit quaternions.
pub fn from_euler(seq: &Sequence, angles: &[[f64; 3]]) -> Result<Vec<Quat>> {
    // An infinite angle makes the block path give up: the reference path reports it.
    if crate::simd::level() > crate::simd::Level::Scalar
        && let Some(done) = from_euler_blocks(seq, angles)
    {
        return Ok(done);
    }
    from_euler_rows(seq, angles)
}

/// The reference path, one row at a time (`IMUFLOW_SIMD=scalar`, and input with infinite rows).
pub fn from_euler_rows(seq: &Sequence, angles: &[[f64; 3]]) -> Result<Vec<Quat>> {
    map_rows(&[Input::new("angles", angles)], |i| quat_from_euler(seq, &angles[i]), never_invalid)
}

/// The block path over four rows at a time ([`FromEulerBlocks`]); `None` on an infinite angle.
fn from_euler_blocks(seq: &Sequence, angles: &[[f64; 3]]) -> Option<Vec<Quat>> {
    let seq = *seq;
    crate::batch::in_parts(angles, |a| crate::simd::dispatch(FromEulerBlocks { seq, angles: a }))
}

/// [`quat_from_euler`] of four rows at once: the half-angles' sines and cosines by
/// [`crate::fastmath::sin_cos_f4`], the three elementary rotations composed as
/// `q ⊗ (c + s·e_k)` (intrinsic) or `(c + s·e_k) ⊗ q` (extrinsic) written out per axis, where
/// the product with an axis is a signed permutation of `q`. Blocks with a NaN or a very large
/// angle take the per-row code.
struct FromEulerBlocks<'a> {
    seq: Sequence,
    angles: &'a [[f64; 3]],
}

impl crate::simd::Kernel for FromEulerBlocks<'_> {
    type Output = Option<Vec<Quat>>;

    #[inline(always)]
    fn run<const FMA: bool>(self) -> Self::Output {
        let (seq, angles) = (self.seq, self.angles);
        let mut out: Vec<Quat> = Vec::with_capacity(angles.len().next_multiple_of(4));
        for rows in angles.chunks(4) {
            let fast = rows.iter().flatten().all(|a| a.abs() <= 2.0 * crate::fastmath::SIN_COS_MAX);
            if !fast {
                // NaN (missing) rows give NaN rows, as `map_rows` does; infinite ones an error.
                if rows.iter().flatten().any(|a| a.is_infinite()) {
                    return None;
                }
                out.extend(rows.iter().map(|a| {
                    if a.iter().any(|x| x.is_nan()) { [f64::NAN; 4] } else { quat_from_euler(&seq, a) }
                }));
                continue;
            }
            let mut b = [[0.0; 3]; 4];
            b[..rows.len()].copy_from_slice(rows);
            let q = compose::<FMA>(&seq, &b);
            out.extend_from_slice(&q[..rows.len()]);
        }
        Some(out)
    }
}

/// The quaternions (rows) of four rows of angles; see [`FromEulerBlocks`].
#[inline(always)]
fn compose<const FMA: bool>(seq: &Sequence, b: &[[f64; 3]; 4]) -> [Quat; 4] {
    let half = |k: usize| F([b[0][k], b[1][k], b[2][k], b[3][k]]) * F4::splat(0.5);
    let (s, c) = crate::fastmath::sin_cos_f4::<FMA>(half(0));
    let zero = F4::splat(0.0);
    // q as [w, x, y, z] columns; the first rotation is the elementary one itself.
    let mut q = [c, zero, zero, zero];
    q[1 + seq.axes[0]] = s;
    for k in 1..3 {
        let (s, c) = crate::fastmath::sin_cos_f4::<FMA>(half(k));
        let a = seq.axes[k];
        let (i, j1, j2) = (1 + a, 1 + (a + 1) % 3, 1 + (a + 2) % 3);
        // q ⊗ e_a and e_a ⊗ q differ only in the sign of the cross-product terms.
        let st = if seq.extrinsic { -s } else { s };
        let (w, qi, q1, q2) = (q[0], q[i], q[j1], q[j2]);
        q[0] = c * w - s * qi;
        q[i] = c * qi + s * w;
        q[j1] = c * q1 + st * q2;
        q[j2] = c * q2 - st * q1;
    }
    std::array::from_fn(|r| [q[0].0[r], q[1].0[r], q[2].0[r], q[3].0[r]])
}

/// Quaternions to Euler angles (rad), with the number of gimbal-locked rows. The method only
/// takes ratios of components, so any non-zero norm gives the angles of the normalised quaternion.
///
/// ```
/// use imuflow::rotation::{Sequence, from_euler, to_euler};
/// let zyx = Sequence::parse("ZYX").unwrap();
/// let q = from_euler(&zyx, &[[0.3, 0.2, 0.1], [0.3, std::f64::consts::FRAC_PI_2, 0.1]]).unwrap();
/// let (angles, locked) = to_euler(&zyx, &q).unwrap();
/// assert!((angles[0][0] - 0.3).abs() < 1e-12);
/// assert_eq!(locked, 1); // the second row sits at pitch 90°
/// ```
pub fn to_euler(seq: &Sequence, q: &[Quat]) -> Result<(Vec<[f64; 3]>, usize)> {
    // A non-finite or zero row makes the block path give up: the reference path reports it.
    if crate::simd::level() > crate::simd::Level::Scalar
        && let Some(done) = to_euler_blocks(seq, q)
    {
        return Ok(done);
    }
    to_euler_rows(seq, q)
}

/// The reference path, one row at a time (`IMUFLOW_SIMD=scalar`, and input with bad rows).
pub fn to_euler_rows(seq: &Sequence, q: &[Quat]) -> Result<(Vec<[f64; 3]>, usize)> {
    let out = map_rows(
        &[Input::new("q", q)],
        |i| {
            // Rescaled when |q|² would over- or underflow (the method squares components).
            let t = tame(&q[i]);
            if t.iter().any(|x| *x != 0.0) { euler_from_quat(seq, &t) } else { [f64::NAN; 3] }
        },
        |row| Error::ZeroNorm { arg: "q", row },
    )?;
    let locked = out.iter().filter(|a| is_gimbal_locked(seq, a)).count();
    Ok((out, locked))
}

/// Rows per block of the block path: one [`F4`] per value. (Eight rows in `F<8>` lanes on the
/// AVX-512 path came out slower: the compiler split them into `xmm`/`zmm` pieces; see
/// `docs/simd.md`.)
const W: usize = 4;
/// [`EulerRows`]' flags: a row of the block is gimbal-locked; a row needs [`tame`] (or is zero
/// or not finite).
const LOCKED: u64 = 1;
const RARE: u64 = 2;

/// The block path: `None` when some row is not finite or has zero norm (the caller then takes
/// the reference path, which reports it). The angles are written straight into the output
/// ([`crate::batch::fill_rows`], in parts on the pool for large inputs); the locked rows are
/// counted afterwards, only when a block flagged one.
fn to_euler_blocks(seq: &Sequence, q: &[Quat]) -> Option<(Vec<[f64; 3]>, usize)> {
    let plan = Plan::new(seq);
    let (mut out, flags) = if plan.proper {
        blocks::<true>(EulerRows { plan, q })
    } else {
        blocks::<false>(EulerRows { plan, q })
    };
    if flags & RARE != 0 {
        // Tiny or huge norms (rescaled, as the reference path does), zero or non-finite rows.
        for (o, x) in out.iter_mut().zip(q) {
            if tame_enough(x) {
                continue;
            }
            let t = tame(x);
            if !t.iter().all(|v| v.is_finite()) || t.iter().all(|v| *v == 0.0) {
                return None;
            }
            *o = if plan.proper {
                plan.block::<1, false, true>(&[t]).0[0]
            } else {
                plan.block::<1, false, false>(&[t]).0[0]
            };
        }
    }
    let locked = if flags == 0 { 0 } else { out.iter().filter(|a| is_gimbal_locked(seq, a)).count() };
    Some((out, locked))
}

/// What [`euler_from_quat`] derives from the sequence, once per call.
#[derive(Clone, Copy)]
struct Plan {
    i: usize,
    j: usize,
    k: usize,
    sign: f64,
    proper: bool,
    extrinsic: bool,
}

impl Plan {
    fn new(seq: &Sequence) -> Plan {
        let [mut i, j, mut k] = seq.axes;
        if !seq.extrinsic {
            std::mem::swap(&mut i, &mut k);
        }
        let proper = i == k;
        if proper {
            k = 3 - i - j;
        }
        let sign = ((i as i32 - j as i32) * (j as i32 - k as i32) * (k as i32 - i as i32) / 2) as f64;
        Plan { i, j, k, sign, proper, extrinsic: seq.extrinsic }
    }

    /// [`euler_from_quat`] of `N` rows at once, the branches written as selects on [`F`] lanes
    /// (structure of arrays) with [`crate::fastmath::atan2_lanes`]; with the rows that
    /// [`is_gimbal_locked`] (on the result still in registers, the same formula) and the rows
    /// that are not [`tame_enough`]. `PROPER` is `self.proper`, a constant so that the kernel
    /// has no branch on it; the axes are picked by `match` on the (loop-invariant) indices, not
    /// by indexing an array of lanes, which put the array on the stack.
    #[inline(always)]
    fn block<const N: usize, const FMA: bool, const PROPER: bool>(
        &self,
        b: &[Quat; N],
    ) -> ([[f64; 3]; N], M<N>, M<N>) {
        use crate::fastmath::{atan2_first_quadrant, atan2_lanes};
        let col = |k: usize| F(std::array::from_fn(|r| b[r][k]));
        let (w, x, y, z) = (col(0), col(1), col(2), col(3));
        let splat = F::<N>::splat;
        let n2 = w * w + x * x + y * y + z * z;
        let tame = crate::rotation::quaternion::tame_lanes(n2);
        let axis = |k: usize| match k {
            0 => x,
            1 => y,
            _ => z,
        };
        let (vi, vj, vk) = (axis(self.i), axis(self.j), axis(self.k));
        let sign = splat(self.sign);
        let (a, b, c, d) =
            if PROPER { (w, vi, vj, vk * sign) } else { (w - vj, vi + vk * sign, vj + w, vk * sign - vi) };
        let cd = c.fmadd::<FMA>(c, d * d).sqrt();
        let ab = a.fmadd::<FMA>(a, b * b).sqrt();
        let two = splat(2.0);
        let tol = splat(GIMBAL_TOL);
        let mid = two * atan2_first_quadrant::<N, FMA>(cd, ab);
        let half_sum = atan2_lanes::<N, FMA>(b, a);
        let half_diff = atan2_lanes::<N, FMA>(d, c);
        let near_zero = mid.abs().le(tol);
        let locked = near_zero.or((mid - splat(PI)).abs().le(tol));
        let flip = splat(if self.extrinsic { -2.0 } else { 2.0 });
        let lock_value = near_zero.select(two * half_sum, flip * half_diff);
        // The extrinsic formulation's first and third angle, in the user's slots 0 and 2.
        let (first, third) = (half_sum - half_diff, half_sum + half_diff);
        let (o0, o2) = if self.extrinsic { (first, third) } else { (third, first) };
        let (o0, o2) = (locked.select(lock_value, o0), locked.select(splat(0.0), o2));
        // Tait–Bryan: the third angle's sign, after the lock (as the reference path does it).
        let (o0, o2) = match (PROPER, self.extrinsic) {
            (true, _) => (o0, o2),
            (false, true) => (o0, o2 * sign),
            (false, false) => (o0 * sign, o2),
        };
        let (o0, o2) = (wrap_lanes(o0), wrap_lanes(o2));
        // The middle angle: [0, π] (proper; π wraps to −π as on the reference path) or
        // [−π/2, π/2], where the wrap changes nothing.
        let o1 = if PROPER { wrap_lanes(mid) } else { mid - splat(FRAC_PI_2) };
        // As `is_gimbal_locked(seq, &out)`.
        let m = o1.abs();
        let dist = if PROPER { m.min(splat(PI) - m) } else { (splat(FRAC_PI_2) - m).abs() };
        // Through memory: built straight from the lanes, the rows led the vectoriser to
        // compute the block in pieces along the rows (105 against 85 instructions per row).
        let cols = std::hint::black_box([o0.0, o1.0, o2.0]);
        let rows = std::array::from_fn(|r| [cols[0][r], cols[1][r], cols[2][r]]);
        (rows, dist.le(tol), tame)
    }
}

/// [`wrap`] on lanes, with selects.
#[inline(always)]
pub(crate) fn wrap_lanes<const N: usize>(x: F<N>) -> F<N> {
    let tau = F::splat(2.0 * PI);
    let x = x.lt(F::splat(-PI)).select(x + tau, x);
    F::splat(PI).le(x).select(x - tau, x)
}

/// [`to_euler`]'s rows in blocks of [`W`] (lanes of [`F`]), for [`crate::batch::fill_rows`]; a
/// partial last block padded with the identity. `PROPER` as in [`Plan::block`].
#[derive(Clone, Copy)]
struct EulerRows<'a, const PROPER: bool> {
    plan: Plan,
    q: &'a [Quat],
}

/// |q|² inside this range needs no rescaling (as [`tame`]).
#[inline(always)]
fn tame_enough(q: &Quat) -> bool {
    let n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    n2 > 1e-290 && n2 < 1e290
}

/// The rows of [`to_euler_blocks`] in blocks of [`W`] rows, and the blocks' flags OR-ed.
fn blocks<const PROPER: bool>(rows: EulerRows<'_, PROPER>) -> (Vec<[f64; 3]>, u64) {
    let (blocks, flags) = crate::batch::fill_rows(rows.q.len().div_ceil(W), rows);
    let mut out = blocks.into_flattened();
    out.truncate(rows.q.len());
    (out, flags)
}

impl<const PROPER: bool> EulerRows<'_, PROPER> {
    /// The angles of a block, and its flags for its first `valid` rows.
    #[inline(always)]
    fn block<const FMA: bool>(self, b: &[Quat; W], valid: usize) -> ([[f64; 3]; W], u64) {
        let (rows, locked, tame) = self.plan.block::<W, FMA, PROPER>(b);
        // Vertical tests, reduced once (slicing the masks by `valid` moved them to scalars).
        let locked = M::<W>(std::array::from_fn(|r| locked.0[r] & (r < valid)));
        let rare = M::<W>(std::array::from_fn(|r| !tame.0[r] & (r < valid)));
        let flags = u64::from(locked.any()) * LOCKED + u64::from(rare.any()) * RARE;
        (rows, flags)
    }
}

impl<const PROPER: bool> crate::batch::RowFn<[[f64; 3]; W], u64> for EulerRows<'_, PROPER> {
    #[inline(always)]
    fn row<const FMA: bool>(self, i: usize) -> ([[f64; 3]; W], u64) {
        let s = i * W;
        match self.q.get(s..s + W) {
            Some(b) => self.block::<FMA>(b.try_into().unwrap_or_else(|_| unreachable!()), W),
            None => {
                let rest = &self.q[s..];
                let mut b = [[1.0, 0.0, 0.0, 0.0]; W];
                b[..rest.len()].copy_from_slice(rest);
                self.block::<FMA>(&b, rest.len())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rotation::quaternion::{angle_between, quat};
    use proptest::prelude::*;

    const ALL: [&str; 12] =
        ["xyz", "xzy", "yxz", "yzx", "zxy", "zyx", "xyx", "xzx", "yxy", "yzy", "zxz", "zyz"];

    #[test]
    fn singularity_distance_of_both_kinds() {
        let zyx = Sequence::parse("ZYX").unwrap();
        let zxz = Sequence::parse("zxz").unwrap();
        assert!((singularity_distance(&zyx, &[1.0, -1.2, 2.0]) - (FRAC_PI_2 - 1.2)).abs() < 1e-15);
        assert!((singularity_distance(&zxz, &[1.0, 3.0, 2.0]) - (PI - 3.0)).abs() < 1e-15);
        assert!((singularity_distance(&zxz, &[1.0, 0.2, 2.0]) - 0.2).abs() < 1e-15);
        assert!(singularity_distance(&zyx, &[f64::NAN; 3]).is_nan());
        let q = from_euler(&zyx, &[[0.3, FRAC_PI_2, 0.1]]).unwrap();
        let (a, locked) = to_euler(&zyx, &q).unwrap();
        assert_eq!(locked, 1);
        assert!(singularity_distances(&zyx, &a)[0] <= GIMBAL_TOL);
    }

    #[test]
    fn parse_errors() {
        for bad in ["xy", "xyzx", "xYz", "xxy", "abc", "zyy"] {
            assert!(matches!(Sequence::parse(bad), Err(Error::Sequence(_))), "{bad}");
        }
        assert!(Sequence::parse("ZYX").is_ok());
    }

    #[test]
    fn zyx_intrinsic_is_seed_eq9_order() {
        // Intrinsic ZYX (ψ, θ, φ) = q_z(ψ) ⊗ q_y(θ) ⊗ q_x(φ), i.e. Rz·Ry·Rx.
        let seq = Sequence::parse("ZYX").unwrap();
        let q = quat_from_euler(&seq, &[0.4, 0.2, -0.3]);
        let expected = elementary(2, 0.4) * elementary(1, 0.2) * elementary(0, -0.3);
        assert!((quat(&q) - expected).norm() < 1e-15);
    }

    #[test]
    fn gimbal_lock_keeps_the_rotation() {
        let seq = Sequence::parse("ZYX").unwrap();
        let q = quat_from_euler(&seq, &[0.3, FRAC_PI_2, 0.2]);
        let (a, locked) = to_euler(&seq, &[q]).unwrap();
        assert_eq!(locked, 1);
        assert_eq!(a[0][2], 0.0);
        let back = quat_from_euler(&seq, &a[0]);
        assert!(angle_between(&[q], &[back]).unwrap()[0] < 1e-7);
    }

    /// Random rows of many norms, gimbal-locked rows of both kinds, and a length that leaves a
    /// partial block.
    fn awkward_rows(seq: &Sequence) -> Vec<Quat> {
        let mut rng = crate::test_rng::Xorshift(0x2545_f491_4f6c_dd1du64);
        let mut next = move || rng.uniform();
        let mut q: Vec<Quat> = (0..20_003).map(|_| [next(), next(), next(), next()]).collect();
        let mid = if seq.is_proper() { [0.0, PI] } else { [FRAC_PI_2, -FRAC_PI_2] };
        for (k, m) in mid.iter().enumerate() {
            q[k * 7 + 1] = quat_from_euler(seq, &[0.3, *m, -1.2]);
            q[k * 7 + 2] = quat_from_euler(seq, &[0.3, m + 1e-8, -1.2]);
        }
        q[5] = [1e-200, 3e-200, 0.0, -1e-201];
        q[6] = [1e200, 3e200, 0.0, -1e201];
        q[9] = [0.0, 0.0, 0.0, 1.0];
        q
    }

    #[test]
    fn block_path_matches_the_reference_rows_on_every_sequence() {
        for name in ALL.iter().flat_map(|s| [s.to_string(), s.to_uppercase()]) {
            let seq = Sequence::parse(&name).unwrap();
            let q = awkward_rows(&seq);
            let (want, want_locked) = to_euler_rows(&seq, &q).unwrap();
            // Baseline, AVX2 and the best level of this CPU.
            let runs =
                crate::simd::on_each_level(|| to_euler_blocks(&seq, &q).map(|(a, l)| (a, Some(l))).unwrap());
            for (got, got_locked) in runs {
                assert_eq!(got_locked, Some(want_locked), "{name}");
                assert_eq!(got.len(), want.len());
                for (r, (g, w)) in got.iter().zip(&want).enumerate() {
                    for k in 0..3 {
                        // Angles of ±π may come out on either end of [−π, π) from rounding.
                        let d = (g[k] - w[k]).abs();
                        assert!(
                            d <= 1e-14 || (d - 2.0 * PI).abs() <= 1e-14,
                            "{name} row {r}: {g:?} vs {w:?}"
                        );
                    }
                }
            }
            // The parallel path (two parts or more) gives the same rows.
            // Two parts or more of `batch::CHUNK` (2¹⁴) blocks.
            let big: Vec<Quat> = q.iter().cycle().take(2 * (1 << 14) * W + 5).copied().collect();
            let (a, la) = to_euler_rows(&seq, &big).unwrap();
            crate::batch::set_num_threads(2).unwrap();
            let (b, lb) = to_euler_blocks(&seq, &big).unwrap();
            crate::batch::set_num_threads(0).unwrap();
            assert_eq!(la, lb);
            assert!(a.iter().zip(&b).all(|(x, y)| (0..3).all(|k| {
                let d = (x[k] - y[k]).abs();
                d <= 1e-14 || (d - 2.0 * PI).abs() <= 1e-14
            })));
        }
    }

    #[test]
    fn block_path_hands_bad_rows_to_the_reference() {
        let seq = Sequence::parse("ZYX").unwrap();
        let mut q = vec![[1.0, 0.0, 0.0, 0.0]; 9];
        q[4] = [0.0; 4];
        assert!(to_euler_blocks(&seq, &q).is_none());
        assert!(matches!(to_euler(&seq, &q), Err(Error::ZeroNorm { row: 4, .. })));
        q[4] = [f64::NAN; 4];
        let (a, _) = to_euler(&seq, &q).unwrap();
        assert!(a[4][0].is_nan() && a[3][0] == 0.0);
    }

    #[test]
    fn from_euler_blocks_match_the_reference_rows_on_every_sequence() {
        use crate::simd::Kernel;
        let mut rng = crate::test_rng::Xorshift(0x9e37_79b9_7f4a_7c15u64);
        let mut next = move || rng.uniform() * 4.0 * PI;
        // Random angles, the quadrant edges, a NaN row, a very large angle, and 4k + 3 rows.
        let mut a: Vec<[f64; 3]> = (0..4003).map(|_| [next(), next(), next()]).collect();
        a[1] = [FRAC_PI_2, -PI, 0.0];
        a[2] = [-0.0, 0.0, PI];
        a[7] = [f64::NAN, 0.1, 0.2];
        a[13] = [3e8, 0.1, -0.2];
        for name in ALL.iter().flat_map(|s| [s.to_string(), s.to_uppercase()]) {
            let seq = Sequence::parse(&name).unwrap();
            let want = from_euler_rows(&seq, &a).unwrap();
            let runs = [
                FromEulerBlocks { seq, angles: &a }.run::<false>().unwrap(),
                FromEulerBlocks { seq, angles: &a }.run::<true>().unwrap(),
                from_euler(&seq, &a).unwrap(),
            ];
            for got in runs {
                assert_eq!(got.len(), want.len());
                for (r, (g, w)) in got.iter().zip(&want).enumerate() {
                    if r == 7 {
                        assert!(g.iter().chain(w).all(|x| x.is_nan()), "{name}: NaN row");
                        continue;
                    }
                    assert!(
                        (0..4).all(|k| (g[k] - w[k]).abs() <= 4.0 * f64::EPSILON),
                        "{name} row {r}: {g:?} vs {w:?}"
                    );
                }
            }
            let _steady = crate::simd::hold_level();
            crate::batch::set_num_threads(2).unwrap();
            let big: Vec<[f64; 3]> = a.iter().cycle().take(3 * (1 << 14) + 9).copied().collect();
            let par = from_euler_blocks(&seq, &big).unwrap();
            crate::batch::set_num_threads(0).unwrap();
            let serial = crate::simd::dispatch(FromEulerBlocks { seq, angles: &big }).unwrap();
            assert!(
                par.iter()
                    .zip(&serial)
                    .all(|(p, s)| p.iter().zip(s).all(|(x, y)| x.to_bits() == y.to_bits()))
            );
        }
        let seq = Sequence::parse("xyz").unwrap();
        a[5][1] = f64::INFINITY;
        assert!(from_euler_blocks(&seq, &a).is_none());
        assert!(matches!(from_euler(&seq, &a), Err(Error::NonFinite { row: 5, .. })));
    }

    proptest! {
        #[test]
        fn round_trip_all_sequences(k in 0usize..12, upper in any::<bool>(), a in prop::array::uniform3(-3.0f64..3.0)) {
            let name = if upper { ALL[k].to_uppercase() } else { ALL[k].to_string() };
            let seq = Sequence::parse(&name).unwrap();
            let q = quat_from_euler(&seq, &a);
            let back = quat_from_euler(&seq, &euler_from_quat(&seq, &q));
            prop_assert!(angle_between(&[q], &[back]).unwrap()[0] < 1e-9);
        }
    }
}
