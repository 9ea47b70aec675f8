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
use crate::rotation::quaternion::{Quat, Vec3, quat, tame_lanes, unit};
use crate::simd::{F, M};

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

/// Positions of the chain's joints over time, all six points of a sample in one row (one
/// buffer, written in one pass: the binding hands out the points as views of it).
#[derive(Clone, Debug, PartialEq)]
pub struct Positions {
    /// Per sample: elbow, wrist and hand relative to the shoulder (global frame), then elbow,
    /// wrist and hand in the trunk frame relative to its origin; three values each, m.
    pub rows: Vec<[f64; 18]>,
}

impl Positions {
    /// Point `k` of every sample: 0–2 elbow, wrist, hand relative to the shoulder; 3–5 the
    /// same in the trunk frame.
    pub fn point(&self, k: usize) -> Vec<Vec3> {
        self.rows.iter().map(|o| [o[3 * k], o[3 * k + 1], o[3 * k + 2]]).collect()
    }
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
/// assert!((p.point(1)[0][1] + 0.55).abs() < 1e-15); // the wrist hangs 0.55 m below
/// assert!((p.point(4)[0][2] - 0.2).abs() < 1e-15);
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
    let chain = Chain { lengths: [lengths.upper_arm, lengths.forearm, hand_len], shoulder };
    let segs = Segments { trunk, upper_arm, forearm, hand };
    if let Some(rows) = every_row(&chain, &segs, n) {
        return Ok(Positions { rows });
    }
    // Blocks of rows on vector lanes; a block with a non-finite output (an input that is not
    // finite, a zero quaternion) or a trunk whose norm needs rescaling sends the call to the
    // per-row path, which sorts the rows out.
    let (blocks, flags) = crate::batch::fill_rows(n.div_ceil(W), Blocks { chain, segs });
    if flags == 0 {
        let mut rows = blocks.into_flattened();
        rows.truncate(n);
        return Ok(Positions { rows });
    }
    let kernel = |i: usize| chain.row(segs.row(i));
    let mut rows = map_rows(&inp, kernel, |i| {
        let names = ["trunk", "upper_arm", "forearm", "hand"];
        let segs = [trunk, upper_arm, forearm, hand];
        let k = (0..4).find(|&k| quat(&at(segs[k], i)).norm() == 0.0).unwrap_or(0);
        Error::ZeroNorm { arg: names[k], row: i }
    })?;
    debug_assert_eq!(rows.len(), n);
    // A missing (NaN) segment row blanks the whole batch row; keep what is still defined: the
    // elbow needs only the upper arm, the wrist the forearm too, the trunk-frame ones the trunk.
    for (i, o) in rows.iter_mut().enumerate() {
        if o[0].is_nan() {
            *o = kernel(i).map(|x| if x.is_finite() { x } else { f64::NAN });
        }
    }
    Ok(Positions { rows })
}

/// Rows per block of [`forward`]'s vectorised path (the lanes of [`F`]).
const W: usize = 4;

/// What [`forward`] needs besides the orientations.
#[derive(Clone, Copy)]
struct Chain {
    /// Upper arm, forearm and hand, m (the hand 0 without a hand segment).
    lengths: [f64; 3],
    shoulder: Vec3,
}

/// The four segments' orientations (each one row or `n`).
#[derive(Clone, Copy)]
struct Segments<'a> {
    trunk: &'a [Quat],
    upper_arm: &'a [Quat],
    forearm: &'a [Quat],
    hand: &'a [Quat],
}

impl Segments<'_> {
    /// Row `i` of each (broadcasting single rows).
    #[inline(always)]
    fn row(&self, i: usize) -> [Quat; 4] {
        [at(self.trunk, i), at(self.upper_arm, i), at(self.forearm, i), at(self.hand, i)]
    }
}

/// `R(q/|q|)·(0, −l, 0)` on lanes without normalising `q`: `v + s·(w·c + u×c)` with `c = u×v =
/// (−z·v_y, 0, x·v_y)` and `s = 2/|q|²`. Non-finite wherever `q` is not finite or zero (an
/// infinite component meets `s = 0` or a zero factor).
#[inline(always)]
fn down<const N: usize>(q: [F<N>; 4], l: f64) -> [F<N>; 3] {
    let [w, x, y, z] = q;
    let vy = F::splat(-l);
    let (cx, cz) = (-(z * vy), x * vy);
    let s = F::splat(2.0) / (w * w + x * x + y * y + z * z);
    // `v`'s zeros added too: a hanging segment's point reads +0, not −0.
    let zero = F::splat(0.0);
    [zero + (cx * w + y * cz) * s, vy + (z * cx - x * cz) * s, zero + (cz * w - y * cx) * s]
}

/// `q / |q|` on lanes, and whether `|q|²` lies in [`unit`]'s direct range (where that is what
/// `unit` computes, up to the order of the sum of squares).
#[inline(always)]
fn normalised<const N: usize>(q: [F<N>; 4]) -> ([F<N>; 4], M<N>) {
    let [w, x, y, z] = q;
    let n2 = w * w + x * x + y * y + z * z;
    let tame = tame_lanes(n2);
    let norm = n2.sqrt();
    ([w / norm, x / norm, y / norm, z / norm], tame)
}

/// `p` rotated by the conjugate of the unit quaternion `t`, plus `o`: `p + w·k + u×k` with
/// `u = −t_xyz`, `k = 2·u×p`.
#[inline(always)]
fn into_frame<const N: usize>(t: [F<N>; 4], p: [F<N>; 3], o: &Vec3) -> [F<N>; 3] {
    let (w, u) = (t[0], [-t[1], -t[2], -t[3]]);
    let cross = |a: [F<N>; 3], b: [F<N>; 3]| {
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    };
    let two = F::splat(2.0);
    let k = cross(u, p).map(|c| two * c);
    let uk = cross(u, k);
    std::array::from_fn(|j| F::splat(o[j]) + (p[j] + w * k[j] + uk[j]))
}

impl Chain {
    /// The six points of `N` rows (quaternion columns `q[segment][component]`, the trunk already
    /// a unit quaternion): the one formula of the block and the row path.
    #[inline(always)]
    fn points<const N: usize>(&self, q: [[F<N>; 4]; 4]) -> [[F<N>; 3]; 6] {
        let [t, ua, fa, ha] = q;
        let add = |a: [F<N>; 3], b: [F<N>; 3]| std::array::from_fn(|j| a[j] + b[j]);
        let e = down(ua, self.lengths[0]);
        let w = add(e, down(fa, self.lengths[1]));
        let h = add(w, down(ha, self.lengths[2]));
        let s = &self.shoulder;
        [e, w, h, into_frame(t, e, s), into_frame(t, w, s), into_frame(t, h, s)]
    }

    /// One row of [`forward`]: [`Self::points`] on one lane, the trunk normalised as in the
    /// blocks, or by [`unit`] (which rescales) when its norm is out of that direct range.
    #[inline(always)]
    fn row(&self, q: [Quat; 4]) -> [f64; 18] {
        let lanes = |r: &Quat| r.map(|x| F([x]));
        let (t, tame) = normalised(lanes(&q[0]));
        let t = if tame.0[0] {
            t
        } else {
            let u = unit(&quat(&q[0]));
            lanes(&[u.w, u.i, u.j, u.k])
        };
        let p = self.points::<1>([t, lanes(&q[1]), lanes(&q[2]), lanes(&q[3])]);
        std::array::from_fn(|k| p[k / 3][k % 3].0[0])
    }
}

/// [`forward`] when every segment has `n` rows and one thread runs it: [`Chain::points`] on one
/// lane per row in a plain loop ([`crate::batch::map_rows_finite`]), which the compiler
/// vectorises across rows itself, its loads and its 18-value rows as shuffles of whole registers
/// (the block path's rows went to memory and back one value at a time). `None` when an output
/// is not finite (a NaN, infinite or zero input reaches an output, and a trunk out of [`unit`]'s
/// direct range is made to): the block path sorts those calls out, bit for bit the same rows.
fn every_row(chain: &Chain, segs: &Segments<'_>, n: usize) -> Option<Vec<[f64; 18]>> {
    if [segs.trunk, segs.upper_arm, segs.forearm, segs.hand].iter().any(|s| s.len() != n) {
        return None;
    }
    // Slices of exactly `n` rows, so that the loop over `0..n` needs no bounds checks.
    let (t, u, f, h) = (&segs.trunk[..n], &segs.upper_arm[..n], &segs.forearm[..n], &segs.hand[..n]);
    let chain = *chain;
    crate::batch::map_rows_finite(n, move |i| {
        let lane = |r: &Quat| r.map(|x| F([x]));
        let (mut t, tame) = normalised(lane(&t[i]));
        t[0] = tame.select(t[0], F([f64::NAN]));
        let p = chain.points::<1>([t, lane(&u[i]), lane(&f[i]), lane(&h[i])]);
        std::array::from_fn(|k| p[k / 3][k % 3].0[0])
    })
}

/// [`forward`]'s rows in blocks of [`W`], for [`crate::batch::fill_rows`]; a partial last block
/// padded with identities. Flags a block with a non-finite output or a trunk out of
/// [`unit`]'s direct range.
#[derive(Clone, Copy)]
struct Blocks<'a> {
    chain: Chain,
    segs: Segments<'a>,
}

impl crate::batch::RowFn<[[f64; 18]; W], u64> for Blocks<'_> {
    #[inline(always)]
    fn row<const FMA: bool>(self, b: usize) -> ([[f64; 18]; W], u64) {
        // Each segment's block of rows as quaternion columns (the last block padded with
        // identities).
        let block = |seg: &[Quat]| -> [F<W>; 4] {
            let rows: [Quat; W] = crate::batch::block_of(seg, b, [1.0, 0.0, 0.0, 0.0]);
            std::array::from_fn(|c| F(std::array::from_fn(|r| rows[r][c])))
        };
        let g = &self.segs;
        let q = [block(g.trunk), block(g.upper_arm), block(g.forearm), block(g.hand)];
        let (t, tame) = normalised(q[0]);
        let p = self.chain.points::<W>([t, q[1], q[2], q[3]]);
        let bits = p.iter().flatten().fold(0, |acc, v| crate::batch::non_finite_bits(acc, &v.0));
        let rare = u64::from(bits >> 63 != 0 || tame.count() < W);
        // Through memory, as `to_euler`'s blocks: built straight from the lanes, the rows split
        // the block's arithmetic into pieces along the rows.
        let cols: [[f64; W]; 18] = std::hint::black_box(std::array::from_fn(|k| p[k / 3][k % 3].0));
        (std::array::from_fn(|r| std::array::from_fn(|k| cols[k][r])), rare)
    }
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
            let q = p.point(k)[0];
            assert!((q[0] - v[0][0]).abs() < 1e-15 && (q[1] - v[0][1]).abs() < 1e-15 && q[2].abs() < 1e-15);
        }
        // Shoulder flexion in ISB terms is plane 90°, elevation θ₁.
        let ua = rotation_of(Joint::Shoulder, Side::Right, &[std::f64::consts::FRAC_PI_2, a1, 0.0]);
        let p2 = forward(&[[1.0, 0.0, 0.0, 0.0]], &[ua], &[ua], None, &l, [0.0; 3]).unwrap();
        assert!((p2.point(0)[0][0] - e[0][0]).abs() < 1e-15);
    }

    #[test]
    fn block_path_is_the_row_path_and_a_nan_row_changes_no_other_row() {
        let mut rng = crate::test_rng::Xorshift(0x9e37_79b9_7f4a_7c15);
        let mut quats =
            |n: usize| -> Vec<Quat> { (0..n).map(|_| std::array::from_fn(|_| rng.uniform())).collect() };
        let n = 1003; // a partial last block
        let (t, u, f, h) = (quats(n), quats(n), quats(n), quats(n));
        let l = Lengths::default();
        let s = [0.01, 0.35, 0.18];
        let chain = Chain { lengths: [l.upper_arm, l.forearm, l.hand], shoulder: s };
        let segs = Segments { trunk: &t, upper_arm: &u, forearm: &f, hand: &h };
        let want: Vec<[f64; 18]> = (0..n).map(|i| chain.row(segs.row(i))).collect();
        for got in crate::simd::on_each_level(|| forward(&t, &u, &f, Some(&h), &l, s).unwrap()) {
            // bit for bit, on every instruction set
            assert!(
                got.rows == want,
                "first difference at row {:?}",
                got.rows.iter().zip(&want).position(|(a, b)| a != b)
            );
        }
        // A fixed trunk (one row) takes the block path: the same bits as the row formula too.
        let want1: Vec<[f64; 18]> = (0..n).map(|i| chain.row([t[0], u[i], f[i], h[i]])).collect();
        for got in crate::simd::on_each_level(|| forward(&t[..1], &u, &f, Some(&h), &l, s).unwrap()) {
            assert!(
                got.rows == want1,
                "first difference at row {:?}",
                got.rows.iter().zip(&want1).position(|(a, b)| a != b)
            );
        }
        // A missing forearm row: the call takes the per-row path, and the other rows stay.
        let mut f2 = f.clone();
        f2[500] = [f64::NAN; 4];
        let got = forward(&t, &u, &f2, Some(&h), &l, s).unwrap();
        for (i, (g, w)) in got.rows.iter().zip(&want).enumerate() {
            if i == 500 {
                assert!(g[3..6].iter().all(|x| x.is_nan()) && g[..3] == w[..3]); // the elbow stays
            } else {
                assert!(g == w, "row {i}");
            }
        }
        // A trunk out of `unit`'s direct range is rescaled (the row path), not lost.
        let mut t2 = t.clone();
        t2[7] = t2[7].map(|x| x * 1e200);
        let got = forward(&t2, &u, &f, Some(&h), &l, s).unwrap();
        assert!(got.rows[7].iter().all(|x| x.is_finite()));
        assert!(got.rows[7].iter().zip(&want[7]).all(|(a, b)| (a - b).abs() < 1e-15));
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
        assert!(p.point(5)[0][0].is_nan() && p.point(5)[1][0].is_finite());
        let e = forward(&id, &[[0.0; 4], id[0]], &id, None, &Lengths::default(), [0.0; 3]);
        assert!(matches!(e, Err(Error::ZeroNorm { arg: "upper_arm", row: 0 })));
        let l = forward(&id, &[id[0]; 3], &[id[0]; 2], None, &Lengths::default(), [0.0; 3]);
        assert!(matches!(l, Err(Error::Length { .. })));
    }
}
