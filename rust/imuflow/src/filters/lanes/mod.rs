//! The lane-parallel filter engine: up to [`LANES`] runs of one filter type advance together,
//! one run per SIMD lane — several settings over one recording (the parameter grid of an
//! evaluation) or several recordings with one setting (many recordings, stacked windows).
//!
//! Each lane computes exactly the IEEE operations of the single-stream update, in the same
//! order: the lane kernels are the filters' own nalgebra expressions instantiated for
//! [`V`] (simba's `AutoSimd<[f64; 8]>`, whose operations are the `f64` operations lane by lane;
//! Rust neither fuses nor reorders them), so a lane's output is the single-stream output bit for
//! bit (tested in `tests/test_lanes.py` and below). A kernel handles the common case only
//! (initialised, all inputs finite, no large step needing trigonometry); a sample on which a
//! lane leaves it — the first samples, missing rows, rare branches — is redone for that lane by
//! the filter's scalar `update` from the lane's state before the sample, so every branch of the
//! single-stream code keeps its exact arithmetic.
//!
//! The instruction set follows [`crate::simd::level`]: an AVX-512 and an AVX2 copy of the loop
//! are chosen at run time; `scalar` runs every lane through the single-stream driver (the
//! reference path). Filters without a lane kernel ([`Filter::LANE_KERNEL`] false: the Euler,
//! gyroscope and Kalman filters today) always run single-stream; callers
//! report which engine ran ([`Engine`]).
//!
//! [`score`] holds the BROAD metrics computed in the core, fed block by block, so a grid of
//! settings is scored without per-setting error arrays ([`score_grid`]).

pub mod score;

use super::driver::check_job;
use super::timebase::Spacing;
use super::{Chunk, Filter, Job, Output, Samples, Stream, TimeBase, big, run, run_into};
use crate::error::Result;
use crate::orientation::Frame;
use crate::rotation::quaternion::{Quat, Vec3};
use nalgebra::{Quaternion, Vector3};
use rayon::prelude::*;
pub use score::{Reference, Score, Scorer, Scoring, Stat, Which};
use simba::simd::{AutoBoolx8, AutoF64x8, SimdValue};

/// Runs per lane group: eight `f64` lanes (one AVX-512 register, two AVX2 registers).
pub const LANES: usize = 8;
/// Eight `f64`s, one per lane; arithmetic is lane-wise `f64` arithmetic.
pub type V = AutoF64x8;
/// Eight lane-wise booleans.
pub type M = AutoBoolx8;

/// Rows per output block handed to a [`Sink`].
const BLK: usize = 64;

/// Which engine ran a call.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Engine {
    /// SIMD lanes.
    Lanes,
    /// One stream at a time (the filter has no lane kernel, or the level is `scalar`).
    Single,
}

impl Engine {
    /// The name Python shows.
    pub fn name(self) -> &'static str {
        match self {
            Engine::Lanes => "lanes",
            Engine::Single => "single",
        }
    }
}

/// Where a lane group's output goes: `(lane, first row, quat rows, bias rows, flags)`, called
/// block by block in row order for each lane.
pub type Sink<'s> = dyn FnMut(usize, usize, &[Quat], &[Vec3], &[u8]) + 's;

/// The lane form of a filter: its state (and settings) for [`LANES`] runs, and one update of
/// the common case.
pub trait LaneKernel: Filter {
    /// The state of `LANES` filters, lane-wise (copied before every sample: keep it small).
    type Pack: Clone;
    /// Their settings and derived gains, lane-wise.
    type Params;
    /// Packs `LANES` filters.
    fn pack(lanes: &[Self]) -> (Self::Pack, Self::Params);
    /// Writes lane `l`'s state into `into` (whose settings are that lane's).
    fn unpack(p: &Self::Pack, c: &Self::Params, l: usize, into: &mut Self);
    /// Writes `from`'s state (and gains) into lane `l`.
    fn repack(p: &mut Self::Pack, c: &mut Self::Params, l: usize, from: &Self);
    /// One update of every lane; returns the lanes that took the common case (their new state
    /// is the scalar update's, bit for bit) and the flags of every lane. The other lanes'
    /// state is garbage: the engine redoes them with [`Filter::update`].
    fn step(
        p: &mut Self::Pack,
        c: &Self::Params,
        gyr: &Vector3<V>,
        acc: &Vector3<V>,
        mag: Option<&Vector3<V>>,
        dt: V,
    ) -> (M, [u8; LANES]);
    /// The lanes' orientations (sensor → ENU), as [`Filter::quat`].
    fn quat(p: &Self::Pack) -> Quaternion<V>;
    /// The lanes' bias estimates, as [`Filter::bias`].
    fn bias(p: &Self::Pack) -> Vector3<V>;
}

/// `x` in every lane.
#[inline(always)]
pub fn splat(x: f64) -> V {
    V::splat(x)
}

/// Lane-wise `f(l)`.
#[inline(always)]
pub fn mask(f: impl Fn(usize) -> bool) -> M {
    simba::simd::AutoSimd(std::array::from_fn(f))
}

/// Lanes whose three components are finite.
#[inline(always)]
pub fn finite3(v: &Vector3<V>) -> M {
    mask(|l| v.x.0[l].is_finite() & v.y.0[l].is_finite() & v.z.0[l].is_finite())
}

/// Lane-wise `a && b`.
#[inline(always)]
pub fn and(a: M, b: M) -> M {
    mask(|l| a.0[l] & b.0[l])
}

/// Lane-wise `x < y`.
#[inline(always)]
pub fn lt(x: V, y: V) -> M {
    mask(|l| x.0[l] < y.0[l])
}

/// Lane-wise `x > y`.
#[inline(always)]
pub fn gt(x: V, y: V) -> M {
    mask(|l| x.0[l] > y.0[l])
}

/// Lane-wise `if c { a } else { b }`.
#[inline(always)]
pub fn select(c: M, a: V, b: V) -> V {
    a.select(c, b)
}

/// Lane-wise square root (IEEE, correctly rounded as `f64::sqrt`).
#[inline(always)]
pub fn sqrt(x: V) -> V {
    nalgebra::SimdComplexField::simd_sqrt(x)
}

/// Lane-wise absolute value.
#[inline(always)]
pub fn abs(x: V) -> V {
    nalgebra::SimdComplexField::simd_abs(x)
}

/// `(w, x, y, z)` of lane `l`.
#[inline(always)]
pub fn lane_quat(q: &Quaternion<V>, l: usize) -> Quaternion<f64> {
    Quaternion::new(q.w.0[l], q.i.0[l], q.j.0[l], q.k.0[l])
}

/// Lane `l` of a vector.
#[inline(always)]
pub fn lane_vec(v: &Vector3<V>, l: usize) -> Vector3<f64> {
    Vector3::new(v.x.0[l], v.y.0[l], v.z.0[l])
}

/// Sets lane `l` of a quaternion.
#[inline(always)]
pub fn set_quat(q: &mut Quaternion<V>, l: usize, s: &Quaternion<f64>) {
    (q.w.0[l], q.i.0[l], q.j.0[l], q.k.0[l]) = (s.w, s.i, s.j, s.k);
}

/// Sets lane `l` of a vector.
#[inline(always)]
pub fn set_vec(v: &mut Vector3<V>, l: usize, s: &Vector3<f64>) {
    (v.x.0[l], v.y.0[l], v.z.0[l]) = (s.x, s.y, s.z);
}

/// Quaternions of every lane's filter, packed.
pub fn pack_quat(q: impl Fn(usize) -> Quaternion<f64>) -> Quaternion<V> {
    let mut p = Quaternion::new(splat(0.0), splat(0.0), splat(0.0), splat(0.0));
    for l in 0..LANES {
        set_quat(&mut p, l, &q(l));
    }
    p
}

/// Vectors of every lane's filter, packed.
pub fn pack_vec(v: impl Fn(usize) -> Vector3<f64>) -> Vector3<V> {
    let mut p = Vector3::new(splat(0.0), splat(0.0), splat(0.0));
    for l in 0..LANES {
        set_vec(&mut p, l, &v(l));
    }
    p
}

/// Numbers of every lane's filter, packed.
pub fn pack_f64(x: impl Fn(usize) -> f64) -> V {
    simba::simd::AutoSimd(std::array::from_fn(x))
}

/// [`crate::rotation::quaternion::rotate_vec`] lane-wise, the same operations in the same order.
#[inline(always)]
pub fn rotate_vec(q: &Quaternion<V>, v: &Vector3<V>) -> Vector3<V> {
    let u = q.imag();
    let t = u.cross(v) * splat(2.0);
    v + t * q.w + u.cross(&t)
}

/// The `unit_factor` of the filters' kernels lane-wise: the Newton step where `|q|²` is within
/// 1e-6 of 1, else `1/|q|` (computed only when a lane needs it).
#[inline(always)]
pub fn unit_factor(q: &Quaternion<V>) -> V {
    let n2 = q.norm_squared();
    let near = lt(abs(n2 - splat(1.0)), splat(1e-6));
    let newton = splat(1.5) - splat(0.5) * n2;
    if near.0.iter().all(|&b| b) { newton } else { select(near, newton, splat(1.0) / sqrt(n2)) }
}

/// `exp_tiny` of the kernels lane-wise for rotation vectors with `θ² < EXP_SMALL`; the lanes at
/// or above it are returned as not handled (they need the trigonometric exponential).
#[inline(always)]
pub fn exp_tiny(v: &Vector3<V>) -> (Quaternion<V>, M) {
    let t2 = v.norm_squared();
    let tiny = lt(t2, splat(1e-4));
    let c = splat(1.0) - t2 * (splat(1.0 / 8.0) - t2 * splat(1.0 / 384.0));
    let s = splat(0.5) - t2 * (splat(1.0 / 48.0) - t2 * splat(1.0 / 3840.0));
    if tiny.0.iter().all(|&b| b) {
        return (Quaternion::from_parts(c, v * s), tiny);
    }
    let (small, vs) = (exp_small(v), v * s);
    let q = Quaternion::new(
        select(tiny, c, small.w),
        select(tiny, vs.x, small.i),
        select(tiny, vs.y, small.j),
        select(tiny, vs.z, small.k),
    );
    (q, lt(t2, splat(super::EXP_SMALL)))
}

/// `exp_small` of the kernels lane-wise (the divisions kept where it divides).
#[inline(always)]
pub fn exp_small(v: &Vector3<V>) -> Quaternion<V> {
    let t2 = v.norm_squared();
    let c = splat(1.0)
        - t2 * (splat(1.0 / 8.0)
            - t2 * (splat(1.0 / 384.0) - t2 * (splat(1.0 / 46080.0) - t2 / splat(10321920.0))));
    let s = splat(0.5)
        - t2 * (splat(1.0 / 48.0)
            - t2 * (splat(1.0 / 3840.0) - t2 * (splat(1.0 / 645120.0) - t2 / splat(185794560.0))));
    Quaternion::from_parts(c, v * s)
}

/// The Hamilton product `a ⊗ b` lane-wise: nalgebra's formula, term by term in its order,
/// written here so that it is inlined into the lane loop (nalgebra's was called out of line).
#[inline(always)]
pub fn qmul(a: &Quaternion<V>, b: &Quaternion<V>) -> Quaternion<V> {
    Quaternion::new(
        a.w * b.w - a.i * b.i - a.j * b.j - a.k * b.k,
        a.w * b.i + a.i * b.w + a.j * b.k - a.k * b.j,
        a.w * b.j - a.i * b.k + a.j * b.w + a.k * b.i,
        a.w * b.k + a.i * b.j - a.j * b.i + a.k * b.w,
    )
}

/// `frame.out(q)` lane-wise.
#[inline(always)]
fn frame_out(frame: Frame, q: Quaternion<V>) -> Quaternion<V> {
    match frame {
        Frame::Enu => q,
        _ => {
            let c = frame.from_enu();
            qmul(&Quaternion::new(splat(c.w), splat(c.i), splat(c.j), splat(c.k)), &q)
        }
    }
}

/// The loop of one lane group (see the module docs). `filters` has one entry per lane in use
/// (1 to [`LANES`]), fresh or in any state, and ends in the lanes' final states; `jobs` one
/// non-empty job each, without `q0`, all 9D or all 6D. Returns per lane whether an input was
/// infinite (that lane's output is then to be discarded).
#[inline(always)]
fn group_loop<F: LaneKernel>(
    filters: &mut [F],
    jobs: &[Job<'_>],
    frame: Frame,
    sink: &mut Sink<'_>,
) -> [bool; LANES] {
    let nl = filters.len();
    let mut lf: Vec<F> = (0..LANES).map(|l| filters[l.min(nl - 1)].clone()).collect();
    let job = |l: usize| &jobs[l.min(nl - 1)];
    let (mut pack, mut params) = F::pack(&lf);
    let with_mag = jobs[0].mag.is_some();
    let n_max = jobs.iter().map(|j| j.len()).max().unwrap_or(0);
    let mut inf = [false; LANES];
    let mut qb = vec![[[0.0; 4]; BLK]; LANES];
    let mut bb = vec![[[0.0; 3]; BLK]; LANES];
    let mut fb = vec![[0u8; BLK]; LANES];
    // Per block: the inputs gathered lane-wise first (so the vector loads of the update never
    // wait on the scalar stores of the gather), the updates, then the outputs transposed.
    let mut inp = vec![[splat(0.0); 10]; BLK];
    let mut act = [0u32; BLK];
    let mut qo = vec![[splat(0.0); 4]; BLK];
    let mut bo = vec![[splat(0.0); 3]; BLK];
    let mut fo = [[0u8; LANES]; BLK];
    let mut base = 0;
    while base < n_max {
        let end = (base + BLK).min(n_max);
        act.fill(0);
        for l in 0..LANES {
            let j = job(l);
            let len = j.len();
            for i in base..end {
                let (k, r) = (i - base, i.min(len - 1));
                if i < len && l < nl {
                    act[k] |= 1 << l;
                }
                let (gr, ar) = (&j.gyr[r], &j.acc[r]);
                let x = &mut inp[k];
                (x[0].0[l], x[1].0[l], x[2].0[l]) = (gr[0], gr[1], gr[2]);
                (x[3].0[l], x[4].0[l], x[5].0[l]) = (ar[0], ar[1], ar[2]);
                inf[l] |= big(gr) | big(ar);
                if let Some(mm) = j.mag {
                    let mr = &mm[r];
                    (x[6].0[l], x[7].0[l], x[8].0[l]) = (mr[0], mr[1], mr[2]);
                    inf[l] |= big(mr);
                }
                x[9].0[l] = j.dt.at(r);
            }
        }
        for k in 0..end - base {
            let x = &inp[k];
            let (g, a, m, dt) = (
                Vector3::new(x[0], x[1], x[2]),
                Vector3::new(x[3], x[4], x[5]),
                Vector3::new(x[6], x[7], x[8]),
                x[9],
            );
            let active = act[k];
            let before = pack.clone();
            let (ok, fl) = F::step(&mut pack, &params, &g, &a, with_mag.then_some(&m), dt);
            let mut flags = fl;
            let okb = ok.0.iter().enumerate().fold(0u32, |b, (l, &o)| b | (u32::from(o) << l));
            let redo = active & !okb;
            #[cfg(test)]
            tests::count(active.count_ones() as usize, redo.count_ones() as usize);
            if redo != 0 {
                for l in 0..nl {
                    if redo & (1 << l) != 0 {
                        let f = &mut lf[l];
                        F::unpack(&before, &params, l, f);
                        let mv = lane_vec(&m, l);
                        flags[l] =
                            f.update(&lane_vec(&g, l), &lane_vec(&a, l), with_mag.then_some(&mv), dt.0[l]);
                        F::repack(&mut pack, &mut params, l, f);
                    }
                }
            }
            let q = frame_out(frame, <F as LaneKernel>::quat(&pack));
            let b = <F as LaneKernel>::bias(&pack);
            qo[k] = [q.w, q.i, q.j, q.k];
            bo[k] = [b.x, b.y, b.z];
            fo[k] = flags;
        }
        for l in 0..nl {
            let hi = end.min(jobs[l].len());
            if base < hi {
                for k in 0..hi - base {
                    let (q, b) = (&qo[k], &bo[k]);
                    qb[l][k] = [q[0].0[l], q[1].0[l], q[2].0[l], q[3].0[l]];
                    bb[l][k] = [b[0].0[l], b[1].0[l], b[2].0[l]];
                    fb[l][k] = fo[k][l];
                }
                sink(l, base, &qb[l][..hi - base], &bb[l][..hi - base], &fb[l][..hi - base]);
            }
        }
        base = end;
    }
    for (l, f) in filters.iter_mut().enumerate() {
        F::unpack(&pack, &params, l, f);
    }
    inf
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512dq,avx512vl")]
fn group_avx512<F: LaneKernel>(
    f: &mut [F],
    jobs: &[Job<'_>],
    frame: Frame,
    sink: &mut Sink<'_>,
) -> [bool; LANES] {
    group_loop(f, jobs, frame, sink)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn group_avx2<F: LaneKernel>(
    f: &mut [F],
    jobs: &[Job<'_>],
    frame: Frame,
    sink: &mut Sink<'_>,
) -> [bool; LANES] {
    group_loop(f, jobs, frame, sink)
}

/// Runs one lane group (see `group_loop`) with the instruction set of [`crate::simd::level`];
/// more than [`LANES`] runs go in several groups.
#[allow(unsafe_code)] // Calling `target_feature` functions; the features are checked first.
pub fn run_group<F: LaneKernel>(
    filters: &mut [F],
    jobs: &[Job<'_>],
    frame: Frame,
    sink: &mut Sink<'_>,
) -> [bool; LANES] {
    if filters.len() > LANES {
        // More runs than lanes: groups of LANES, lanes numbered across them (the flags of
        // infinite inputs are those of the first LANES).
        let mut first = [false; LANES];
        for (c, (fs, js)) in filters.chunks_mut(LANES).zip(jobs.chunks(LANES)).enumerate() {
            let inf = run_group(fs, js, frame, &mut |l, at, q, b, f| sink(c * LANES + l, at, q, b, f));
            if c == 0 {
                first = inf;
            }
        }
        return first;
    }
    #[cfg(target_arch = "x86_64")]
    {
        use crate::simd::{Level, level};
        if level() >= Level::Avx512 {
            // SAFETY: `simd::level` never exceeds the CPU's features, which include AVX-512 F/DQ/VL.
            return unsafe { group_avx512(filters, jobs, frame, sink) };
        }
        if level() >= Level::Avx2 {
            // SAFETY: as above, AVX2.
            return unsafe { group_avx2(filters, jobs, frame, sink) };
        }
    }
    group_loop(filters, jobs, frame, sink)
}

/// Whether lanes run for filter type `F` now: it has a kernel used by default
/// ([`Filter::LANE_DEFAULT`]) and the level is not `scalar`.
pub fn available<F: Filter>() -> bool {
    F::LANE_KERNEL && F::LANE_DEFAULT && crate::simd::level() > crate::simd::Level::Scalar
}

/// Whether a job can go into a lane group: non-empty and without `q0`.
fn laneable(j: &Job<'_>) -> bool {
    !j.is_empty() && j.q0.is_none()
}

/// Groups of up to [`LANES`] job indices for lanes — same magnetometer presence, similar
/// lengths (sorted, so that lanes finishing early waste little) — and the indices left to run
/// single-stream.
fn groups(jobs: &[Job<'_>]) -> (Vec<Vec<usize>>, Vec<usize>) {
    let (mut lane, single): (Vec<usize>, Vec<usize>) = (0..jobs.len()).partition(|&i| laneable(&jobs[i]));
    lane.sort_by_key(|&i| (jobs[i].mag.is_some(), jobs[i].len()));
    let mut out: Vec<Vec<usize>> = Vec::new();
    for i in lane {
        match out.last_mut() {
            Some(g) if g.len() < LANES && jobs[g[0]].mag.is_some() == jobs[i].mag.is_some() => g.push(i),
            _ => out.push(vec![i]),
        }
    }
    (out, single)
}

/// The result of a lane run of job `job` given its output and whether an input was infinite:
/// as [`run`] reports it (the first infinite row).
fn settle(out: Output, inf: bool, job: &Job<'_>) -> Result<Output> {
    if inf {
        check_job(job, true)?;
    }
    Ok(out)
}

/// Runs a copy of `template` (in its current state) over each job, as [`super::run_many`], in
/// lanes where [`available`]: results in order, a bad job as its own error, each output the
/// single-stream one bit for bit.
pub fn run_many<F: Filter>(template: &F, jobs: &[Job<'_>], frame: Frame) -> (Vec<Result<Output>>, Engine) {
    if !available::<F>() {
        return (super::run_many(template, jobs, frame), Engine::Single);
    }
    let (lane_groups, single) = groups(jobs);
    let mut results: Vec<Option<Result<Output>>> = (0..jobs.len()).map(|_| None).collect();
    let done = crate::batch::each(&lane_groups, |g| {
        let js: Vec<Job<'_>> = g.iter().map(|&i| jobs[i]).collect();
        let mut fs = vec![template.clone(); g.len()];
        let mut outs: Vec<Output> = js
            .iter()
            .map(|j| Output {
                quat: Vec::with_capacity(j.len()),
                bias: Vec::with_capacity(j.len()),
                flags: Vec::with_capacity(j.len()),
                // No filter with a lane kernel reports sigma (the Kalman filter runs single).
                sigma: Vec::new(),
            })
            .collect();
        let inf = F::lanes(&mut fs, &js, frame, &mut |l, _, q, b, f| {
            outs[l].quat.extend_from_slice(q);
            outs[l].bias.extend_from_slice(b);
            outs[l].flags.extend_from_slice(f);
        })
        .unwrap_or([false; LANES]);
        outs.into_iter().zip(&js).enumerate().map(|(l, (o, j))| settle(o, inf[l], j)).collect::<Vec<_>>()
    });
    for (g, rs) in lane_groups.iter().zip(done) {
        for (&i, r) in g.iter().zip(rs) {
            results[i] = Some(r);
        }
    }
    let rest: Vec<Job<'_>> = single.iter().map(|&i| jobs[i]).collect();
    for (&i, r) in single.iter().zip(super::run_many(template, &rest, frame)) {
        results[i] = Some(r);
    }
    (results.into_iter().map(|r| r.unwrap_or_else(|| Ok(Output::default()))).collect(), Engine::Lanes)
}

/// [`Stream::run_many`] in lanes where [`available`]: a copy of the stream (its filter, frame
/// and time base) over each recording; results in order, a bad recording as its own error.
pub fn stream_many<F: Filter>(s: &Stream<F>, recs: &[Samples<'_>]) -> (Vec<Result<Chunk>>, Engine) {
    if !available::<F>() {
        return (s.run_many(recs), Engine::Single);
    }
    let timed: Vec<Result<super::Timed>> = recs
        .iter()
        .map(|r| {
            let mut t = *s.time();
            t.next(r.gyr.len(), r.spacing)
        })
        .collect();
    let mut jobs = Vec::new();
    let mut slot: Vec<std::result::Result<usize, crate::Error>> = Vec::with_capacity(recs.len());
    for (r, t) in recs.iter().zip(&timed) {
        match t.as_ref().map_err(Clone::clone).and_then(|t| r.job(&t.dt)) {
            Ok(j) => {
                slot.push(Ok(jobs.len()));
                jobs.push(j);
            }
            Err(e) => slot.push(Err(e)),
        }
    }
    let (outs, engine) = run_many(s.filter(), &jobs, s.frame());
    let mut outs: Vec<Option<Result<Output>>> = outs.into_iter().map(Some).collect();
    let chunks = slot
        .into_iter()
        .zip(timed)
        .map(|(s, t)| match s {
            Err(e) => Err(e),
            Ok(k) => {
                let out = outs[k].take().unwrap_or_else(|| Ok(Output::default()))?;
                Ok(Chunk { out, gap: t.map(|t| t.gap).unwrap_or_default() })
            }
        })
        .collect();
    (chunks, engine)
}

/// Many equal-length windows, written in place: `quat`, `bias` and `flags` hold `R·N` rows
/// (window-major) for `R = windows.len()` windows of `N` samples. A copy of `template` (in its
/// current state) runs over each window; a window that fails is reported in its place (its rows
/// are NaN, flags 0) and the others are kept. Lanes where [`available`].
pub fn run_stacked<F: Filter>(
    template: &F,
    windows: &[Job<'_>],
    frame: Frame,
    quat: &mut [Quat],
    bias: &mut [Vec3],
    flags: &mut [u8],
) -> (Vec<Result<()>>, Engine) {
    let r = windows.len();
    let n = quat.len().checked_div(r).unwrap_or(0);
    let engine = if available::<F>() && n > 0 { Engine::Lanes } else { Engine::Single };
    // One stream at a time: short windows grouped (about 4096 rows a task), so one output
    // buffer serves a group and the pool's tasks are not per window.
    let step = if engine == Engine::Lanes { LANES } else { (4096 / n.max(1)).clamp(1, 64) };
    let fail = |q: &mut [Quat], b: &mut [Vec3], f: &mut [u8]| {
        q.fill([f64::NAN; 4]);
        b.fill([f64::NAN; 3]);
        f.fill(0);
    };
    type Part<'p> = (usize, ((&'p mut [Quat], &'p mut [Vec3]), &'p mut [u8]));
    let work = |(k, ((q, b), f)): Part<'_>| -> Vec<Result<()>> {
        let js = &windows[k * step..(k * step + step).min(r)];
        if engine == Engine::Lanes && js.iter().all(laneable) {
            let mut fs = vec![template.clone(); js.len()];
            let inf = F::lanes(&mut fs, js, frame, &mut |l, at, qq, bq, fq| {
                let o = l * n + at;
                q[o..o + qq.len()].copy_from_slice(qq);
                b[o..o + bq.len()].copy_from_slice(bq);
                f[o..o + fq.len()].copy_from_slice(fq);
            })
            .unwrap_or([false; LANES]);
            return js
                .iter()
                .enumerate()
                .map(|(l, j)| {
                    let res = if inf[l] { check_job(j, true) } else { Ok(()) };
                    if res.is_err() {
                        let s = l * n..(l + 1) * n;
                        fail(&mut q[s.clone()], &mut b[s.clone()], &mut f[s]);
                    }
                    res
                })
                .collect();
        }
        let mut o = Output::default();
        js.iter()
            .enumerate()
            .map(|(l, j)| {
                let s = l * n..(l + 1) * n;
                match run_into(&mut template.clone(), j, frame, &mut o) {
                    Ok(()) => {
                        q[s.clone()].copy_from_slice(&o.quat);
                        b[s.clone()].copy_from_slice(&o.bias);
                        f[s].copy_from_slice(&o.flags);
                        Ok(())
                    }
                    Err(e) => {
                        fail(&mut q[s.clone()], &mut b[s.clone()], &mut f[s]);
                        Err(e)
                    }
                }
            })
            .collect()
    };
    let size = step * n.max(1);
    let parts: Vec<_> =
        quat.chunks_mut(size).zip(bias.chunks_mut(size)).zip(flags.chunks_mut(size)).enumerate().collect();
    let out: Vec<Vec<Result<()>>> = if crate::num_threads() > 1 && parts.len() > 1 {
        crate::batch::pool().install(|| parts.into_par_iter().map(work).collect())
    } else {
        parts.into_iter().map(work).collect()
    };
    (out.into_iter().flatten().collect(), engine)
}

/// The jobs of stacked windows: `R` windows of `N` rows each (window-major slices of `R·N`
/// rows), spaced by `spacing` (timestamps: `R·N` values, window-major) from a fresh time base
/// each; returns each window's job or error, and its gap flags.
pub fn stacked_jobs<'a>(
    gyr: &'a [Vec3],
    acc: &'a [Vec3],
    mag: Option<&'a [Vec3]>,
    windows: usize,
    spacing: Spacing<'a>,
    dts: &'a mut Vec<super::Timed>,
) -> Result<Vec<Job<'a>>> {
    let n = gyr.len().checked_div(windows).unwrap_or(0);
    dts.clear();
    for k in 0..windows {
        let sp = match spacing {
            Spacing::Timestamps(t) => Spacing::Timestamps(&t[k * n..(k + 1) * n]),
            Spacing::Intervals(d) => Spacing::Intervals(&d[k * n..(k + 1) * n]),
            other => other,
        };
        dts.push(TimeBase::default().next(n, sp)?);
    }
    let dts: &'a Vec<super::Timed> = dts;
    (0..windows)
        .map(|k| {
            let s = k * n..(k + 1) * n;
            Job::new(&gyr[s.clone()], &acc[s.clone()], mag.map(|m| &m[s]), super::Dt::of(&dts[k].dt, n), None)
        })
        .collect()
}

/// The BROAD scores of every setting (`filters`, fresh or in any state; each is copied) on
/// every recording (`jobs`, with `refs[r]` its reference and `remove[r]` whether its heading
/// offset is removed), `K × R` results setting-major: settings run in lanes over each recording
/// where [`available`], and each run is scored block by block as it is produced ([`Scorer`]),
/// so no per-setting orientation or error arrays are kept (except where a percentile or the
/// heading offset needs the errors).
pub fn score_grid<F: Filter>(
    filters: &[F],
    jobs: &[Job<'_>],
    refs: &[Reference<'_>],
    remove: &[bool],
    scoring: &Scoring,
    frame: Frame,
) -> (Vec<Result<Score>>, Engine) {
    let (k, r) = (filters.len(), jobs.len());
    let lanes = available::<F>();
    // Units: (recording, first setting, settings): lane groups over one recording, or singles.
    let mut units: Vec<(usize, usize, usize)> = Vec::new();
    for ri in 0..r {
        if lanes && laneable(&jobs[ri]) {
            for k0 in (0..k).step_by(LANES) {
                units.push((ri, k0, (k0 + LANES).min(k) - k0));
            }
        } else {
            units.extend((0..k).map(|ki| (ri, ki, 1)));
        }
    }
    let check = |ri: usize| -> Result<()> {
        if refs[ri].quat.len() != jobs[ri].len() {
            return Err(crate::Error::Length {
                args: ("gyr", "quat"),
                got: (jobs[ri].len(), refs[ri].quat.len()),
            });
        }
        if let Some(m) = refs[ri].mask
            && m.len() != jobs[ri].len()
        {
            return Err(crate::Error::Length { args: ("gyr", "mask"), got: (jobs[ri].len(), m.len()) });
        }
        Ok(())
    };
    let done = crate::batch::each(&units, |&(ri, k0, nk)| -> Vec<Result<Score>> {
        if let Err(e) = check(ri) {
            return (0..nk).map(|_| Err(e.clone())).collect();
        }
        let job = jobs[ri];
        if nk > 1 || (lanes && laneable(&job)) {
            let mut fs: Vec<F> = filters[k0..k0 + nk].to_vec();
            let js = vec![job; nk];
            let mut scorers: Vec<Scorer<'_>> =
                (0..nk).map(|_| Scorer::new(&refs[ri], remove[ri], scoring)).collect();
            let inf = F::lanes(&mut fs, &js, frame, &mut |l, at, q, _, _| scorers[l].feed(at, q));
            if let Some(inf) = inf {
                return scorers
                    .into_iter()
                    .enumerate()
                    .map(|(l, s)| {
                        if inf[l] {
                            check_job(&job, true)?;
                        }
                        Ok(s.finish())
                    })
                    .collect();
            }
        }
        (k0..k0 + nk)
            .map(|ki| {
                let out = run(&mut filters[ki].clone(), &job, frame)?;
                let mut s = Scorer::new(&refs[ri], remove[ri], scoring);
                s.feed(0, &out.quat);
                Ok(s.finish())
            })
            .collect()
    });
    let mut res: Vec<Option<Result<Score>>> = (0..k * r).map(|_| None).collect();
    for (&(ri, k0, _), rs) in units.iter().zip(done) {
        for (d, s) in rs.into_iter().enumerate() {
            res[(k0 + d) * r + ri] = Some(s);
        }
    }
    let engine = if lanes { Engine::Lanes } else { Engine::Single };
    (res.into_iter().map(|s| s.unwrap_or_else(|| Ok(Score::default()))).collect(), engine)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filters::{Dt, Madgwick, MadgwickSettings, Mahony, MahonySettings};

    fn data(n: usize, seed: u64) -> (Vec<Vec3>, Vec<Vec3>, Vec<Vec3>) {
        let mut s = seed;
        let mut u = move || {
            s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut w = [0.0; 3];
        let mut gyr = Vec::new();
        let (mut acc, mut mag) = (Vec::new(), Vec::new());
        for i in 0..n {
            for c in &mut w {
                *c += 0.05 * u();
            }
            // a few large steps (the trigonometric exponential) and missing rows
            let big_step = if i % 97 == 50 { 8.0 } else { 1.0 };
            gyr.push([w[0] * big_step, w[1], w[2]]);
            acc.push([0.3 * u(), 0.3 * u(), 9.81 + 0.3 * u()]);
            mag.push([20.0 * u(), 20.0 + u(), -40.0 + u()]);
        }
        gyr[30] = [f64::NAN; 3];
        acc[40] = [f64::NAN; 3];
        mag[45] = [f64::NAN; 3];
        acc[60] = [0.0; 3];
        (gyr, acc, mag)
    }

    thread_local! {
        /// Lane-samples run, and those redone by the scalar update, on this thread.
        static COUNTS: std::cell::Cell<(usize, usize)> = const { std::cell::Cell::new((0, 0)) };
    }

    pub(super) fn count(active: usize, redone: usize) {
        COUNTS.with(|c| {
            let (a, r) = c.get();
            c.set((a + active, r + redone));
        });
    }

    fn bits(o: &Output) -> (Vec<u64>, Vec<u64>, Vec<u8>) {
        (
            o.quat.iter().flatten().map(|x| x.to_bits()).collect(),
            o.bias.iter().flatten().map(|x| x.to_bits()).collect(),
            o.flags.clone(),
        )
    }

    fn check_lanes<F: Filter>(settings: &[F], frame: Frame) {
        for mag in [true, false] {
            let sets: Vec<_> = (0..3).map(|s| data(500 + 37 * s, s as u64 + 1)).collect();
            let jobs: Vec<Job<'_>> = sets
                .iter()
                .map(|(g, a, m)| Job::new(g, a, mag.then_some(&m[..]), Dt::Fixed(0.01), None).unwrap())
                .collect();
            // K settings over one recording
            COUNTS.with(|c| c.set((0, 0)));
            for job in &jobs {
                let mut fs = settings.to_vec();
                let js = vec![*job; fs.len()];
                let mut outs = vec![Output::default(); fs.len()];
                F::lanes(&mut fs, &js, frame, &mut |l, _, q, b, f| {
                    outs[l].quat.extend_from_slice(q);
                    outs[l].bias.extend_from_slice(b);
                    outs[l].flags.extend_from_slice(f);
                })
                .unwrap();
                for (s, o) in settings.iter().zip(&outs) {
                    let want = run(&mut s.clone(), job, frame).unwrap();
                    assert_eq!(bits(o), bits(&want));
                }
            }
            // The lanes did the work: few samples were redone by the scalar update (the first,
            // the missing rows, large steps, lanes correcting the bias in motion).
            let (all, redone) = COUNTS.with(|c| c.get());
            assert!(all > 0 && redone * 5 < all, "{redone} of {all} lane-samples redone");
            // recordings of different lengths in lanes
            let (many, engine) = run_many(&settings[0], &jobs, frame);
            assert_eq!(engine, if F::LANE_DEFAULT { Engine::Lanes } else { Engine::Single });
            for (j, o) in jobs.iter().zip(many) {
                assert_eq!(bits(&o.unwrap()), bits(&run(&mut settings[0].clone(), j, frame).unwrap()));
            }
        }
    }

    #[test]
    fn madgwick_lanes_are_bit_identical() {
        let fs: Vec<Madgwick> = [0.0, 0.01, 0.05, 0.1, 0.3, 1.0, 2.0, 0.033, 0.2]
            .iter()
            .map(|&beta| Madgwick::with_settings(MadgwickSettings { beta }).unwrap())
            .collect();
        check_lanes(&fs, Frame::Enu);
        check_lanes(&fs[..3], Frame::Ned);
    }

    #[test]
    fn complementary_lanes_are_bit_identical() {
        use crate::filters::{Complementary, ComplementarySettings};
        let d = ComplementarySettings::default();
        let fs: Vec<Complementary> = [
            ComplementarySettings { tau_acc: 1.0, ..d.clone() },
            ComplementarySettings { tau_acc: 0.3, tau_mag: 2.0, acc_lp_order: 1, ..d.clone() },
            ComplementarySettings { rest_detection: false, ..d.clone() },
            ComplementarySettings { mag_rejection: false, acc_gate: Some(0.2), ..d.clone() },
            ComplementarySettings { tau_bias_motion: Some(30.0), ..d.clone() },
            ComplementarySettings { mag_norm_th: 0.01, mag_dip_th: 0.02, mag_new_time: 0.5, ..d.clone() },
            ComplementarySettings { rest_th_gyr: 1.0, rest_th_acc: 2.0, rest_min_t: 0.1, ..d.clone() },
            ComplementarySettings { mag_max_rejection: 0.3, bias_clip: 0.001, ..d.clone() },
            // the heading gate: closing and widening on these scattered fields
            ComplementarySettings {
                tau_mag: 1.0,
                mag_heading_gate: Some(0.05),
                tau_mag_gate: 0.05,
                mag_gate_drift: 0.5,
                mag_gate_rate: 0.2,
                ..d.clone()
            },
            ComplementarySettings { tau_mag: 0.5, mag_heading_gate: None, ..d.clone() },
            d.clone(),
        ]
        .into_iter()
        .map(|s| Complementary::with_settings(s).unwrap())
        .collect();
        check_lanes(&fs, Frame::Enu);
        check_lanes(&fs[..4], Frame::Ned);
    }

    #[test]
    fn mahony_lanes_are_bit_identical() {
        let fs: Vec<Mahony> = [(0.3, 0.001), (1.0, 0.1), (0.0, 0.0), (5.0, 0.5), (0.1, 0.01)]
            .iter()
            .map(|&(kp, ki)| Mahony::with_settings(MahonySettings { kp, ki }).unwrap())
            .collect();
        check_lanes(&fs, Frame::Enu);
        check_lanes(&fs[..2], Frame::Nwu);
    }
}
