//! Orientation filters (seed §IV.3 and the field's standard filters), one file each, behind
//! one trait and one driver loop.
//!
//! Every filter works internally in ENU (x east, y north, z up; the accelerometer reads `+g`
//! along the axis pointing up at rest) and the driver converts the output to the requested
//! [`Frame`]. Filters are plain structs of settings and state: the state can be read and
//! restored ([`Filter::state`], [`Filter::set_state`]), so a recording processed in chunks gives
//! bit-identical output to one call over the whole recording.
//!
//! NaN policy (per sample): a NaN gyroscope row holds the orientation and sets
//! [`GYR_MISSING`]; a NaN accelerometer or magnetometer row skips only that correction.
//! Infinite values are errors. Output quaternions are always finite and unit.

pub mod complementary;
pub mod euler;
pub mod gyro;
pub mod kalman;
pub mod madgwick;
pub mod mahony;
pub mod rest;

pub use complementary::{Complementary, ComplementarySettings};
pub use euler::EulerComplementary;
pub use gyro::GyroIntegrator;
pub use kalman::{Kalman, KalmanSettings};
pub use madgwick::Madgwick;
pub use mahony::Mahony;

use crate::batch::pool;
use crate::error::{Error, Result};
use crate::orientation::Frame;
use crate::rotation::quaternion::{Quat, Vec3, exp_rotvec, quat, row};
use nalgebra::{Quaternion, Vector3};
use rayon::prelude::*;

/// Flag bit: the sample was detected as rest.
pub const REST: u8 = 1;
/// Flag bit: the accelerometer correction was skipped (missing or gated).
pub const ACC_REJECTED: u8 = 2;
/// Flag bit: the magnetometer correction was skipped (missing or magnetic disturbance).
pub const MAG_REJECTED: u8 = 4;
/// Flag bit: the gyroscope row was missing; the orientation was held.
pub const GYR_MISSING: u8 = 8;

/// An orientation filter processing one sample at a time (all vectors in the sensor frame,
/// orientation sensor → ENU).
pub trait Filter: Clone + Send + Sync {
    /// Processes one sample: `gyr` rad/s, `acc` m/s², `mag` any unit (`None` in 6D mode),
    /// `dt` seconds since the previous sample. Missing rows are NaN. Returns the flag bits.
    fn update(&mut self, gyr: &Vector3<f64>, acc: &Vector3<f64>, mag: Option<&Vector3<f64>>, dt: f64) -> u8;
    /// The current orientation, sensor → ENU, unit.
    fn quat(&self) -> Quaternion<f64>;
    /// The current gyroscope-bias estimate (rad/s, sensor frame).
    fn bias(&self) -> Vector3<f64> {
        Vector3::zeros()
    }
    /// Starts from orientation `q` (sensor → ENU, unit) instead of initialising from the first
    /// accelerometer and magnetometer samples.
    fn set_orientation(&mut self, q: &Quaternion<f64>);
    /// The full state as numbers (settings excluded).
    fn state(&self) -> Vec<f64>;
    /// Restores a state read with [`Filter::state`].
    fn set_state(&mut self, s: &[f64]) -> Result<()>;
    /// Processes rows `start..` of `job`, appending to `out` (orientation in `frame`) and
    /// setting `inf` if an input is infinite. The default calls [`Filter::update`] per row; a
    /// filter may override it with a faster arrangement that gives the same numbers.
    fn run_rows(&mut self, job: &Job<'_>, frame: Frame, out: &mut Output, start: usize, inf: &mut bool) {
        for i in start..job.gyr.len() {
            if i % 8 == 0 {
                prefetch_rows(job, out, i + PREFETCH_AHEAD, 8);
            }
            let dt = job.dt.at(i);
            *inf |= big(&job.gyr[i]) | big(&job.acc[i]);
            let g = Vector3::from(job.gyr[i]);
            let a = Vector3::from(job.acc[i]);
            let flags = match job.mag {
                Some(m) => {
                    *inf |= big(&m[i]);
                    self.update(&g, &a, Some(&Vector3::from(m[i])), dt)
                }
                None => self.update(&g, &a, None, dt),
            };
            push(self, frame, out, flags);
        }
    }
}

/// [`Filter::run_rows`] with the rows converted to `Vector3`s a block at a time, well before
/// `update` reads them: for a filter whose update reads its inputs with wide loads, a copy made
/// just before each call is read back while its stores are still in flight (measured per filter
/// with the filter_speed example; the numbers are the same either way).
pub(crate) fn run_rows_blocked<F: Filter>(
    f: &mut F,
    job: &Job<'_>,
    frame: Frame,
    out: &mut Output,
    start: usize,
    inf: &mut bool,
) {
    const BLOCK: usize = 64;
    let mut gb = [Vector3::zeros(); BLOCK];
    let mut ab = [Vector3::zeros(); BLOCK];
    let mut mb = [Vector3::zeros(); BLOCK];
    let n = job.gyr.len();
    let mut base = start;
    while base < n {
        let end = (base + BLOCK).min(n);
        for (k, i) in (base..end).enumerate() {
            *inf |= big(&job.gyr[i]) | big(&job.acc[i]);
            gb[k] = Vector3::from(job.gyr[i]);
            ab[k] = Vector3::from(job.acc[i]);
        }
        if let Some(m) = job.mag {
            for (k, i) in (base..end).enumerate() {
                *inf |= big(&m[i]);
                mb[k] = Vector3::from(m[i]);
            }
        }
        for (k, i) in (base..end).enumerate() {
            if k % 8 == 0 {
                prefetch_rows(job, out, i + PREFETCH_AHEAD, 8);
            }
            let mag = if job.mag.is_some() { Some(&mb[k]) } else { None };
            let flags = f.update(&gb[k], &ab[k], mag, job.dt.at(i));
            push(f, frame, out, flags);
        }
        base = end;
    }
}

/// The state of a filter that holds one quaternion: `q`, then `extra` values, then whether it
/// is initialised.
pub(crate) fn quat_state(q: &Quaternion<f64>, extra: &[f64], initialised: bool) -> Vec<f64> {
    let mut s = vec![q.w, q.i, q.j, q.k];
    s.extend_from_slice(extra);
    s.push(f64::from(u8::from(initialised)));
    s
}

/// Reads a state written by [`quat_state`] with `extra` values: `(q, extra, initialised)`.
pub(crate) fn read_quat_state(s: &[f64], extra: usize) -> Result<(Quaternion<f64>, &[f64], bool)> {
    state_len(s, 5 + extra)?;
    Ok((Quaternion::new(s[0], s[1], s[2], s[3]), &s[4..4 + extra], s[4 + extra] != 0.0))
}

/// Checks the length of a state vector.
pub(crate) fn state_len(s: &[f64], n: usize) -> Result<()> {
    if s.len() != n {
        return Err(Error::Value { arg: "state", msg: format!("expected {n} values, got {}.", s.len()) });
    }
    if s.iter().any(|x| x.is_infinite()) {
        return Err(Error::Value { arg: "state", msg: "expected finite values.".into() });
    }
    Ok(())
}

/// The exponential map `exp(v)` for the small rotation vectors of one gyroscope step.
///
/// Specialised: below 0.06 rad the Taylor series of `cos(θ/2)` and `sin(θ/2)/θ` in `θ²` is
/// exact to rounding (the first omitted term is < 1e-22) and needs no square root or trig
/// call, which makes the filters' inner loop measurably faster; larger steps use the general
/// [`exp_rotvec`].
#[inline]
pub fn exp_step(v: &Vector3<f64>) -> Quaternion<f64> {
    if v.norm_squared() < EXP_SMALL { exp_small(v) } else { exp_rotvec(v) }
}

/// Squared rotation angle below which [`exp_small`] is exact to rounding.
pub(crate) const EXP_SMALL: f64 = 3.6e-3;

/// The series branch of [`exp_step`] (branch-free, so that blocks of steps vectorise).
#[inline(always)]
pub(crate) fn exp_small(v: &Vector3<f64>) -> Quaternion<f64> {
    let t2 = v.norm_squared();
    let c = 1.0 - t2 * (1.0 / 8.0 - t2 * (1.0 / 384.0 - t2 * (1.0 / 46080.0 - t2 / 10321920.0)));
    let s = 0.5 - t2 * (1.0 / 48.0 - t2 * (1.0 / 3840.0 - t2 * (1.0 / 645120.0 - t2 / 185794560.0)));
    Quaternion::from_parts(c, v * s)
}

/// [`exp_step`] with a shorter series for the small rotations of one gyroscope step or one
/// correction: below `θ² = 1e-4` two terms of each series are exact to rounding (the dropped
/// ones, `θ⁶/46080` and `θ⁶/645120`, are < 2.2e-17), which shortens the filters' chains.
#[inline(always)]
pub(crate) fn exp_tiny(v: &Vector3<f64>) -> Quaternion<f64> {
    let t2 = v.norm_squared();
    if t2 < 1e-4 {
        let c = 1.0 - t2 * (1.0 / 8.0 - t2 * (1.0 / 384.0));
        let s = 0.5 - t2 * (1.0 / 48.0 - t2 * (1.0 / 3840.0));
        Quaternion::from_parts(c, v * s)
    } else {
        exp_step(v)
    }
}

/// `1 / |q|` for a quaternion known to be near unit norm.
///
/// This sits on the filters' dependency chains. A product of unit quaternions is unit to
/// within rounding, where one Newton step of 1/√n², `(3 − n²)/2`, is exact to rounding and
/// needs no square root or division (measurably faster); otherwise normalise fully.
#[inline(always)]
pub(crate) fn unit_factor(q: &Quaternion<f64>) -> f64 {
    let n2 = q.norm_squared();
    if (n2 - 1.0).abs() < 1e-6 { 1.5 - 0.5 * n2 } else { 1.0 / n2.sqrt() }
}

/// `q / |q|` for a quaternion known to be near unit norm.
#[inline]
pub(crate) fn renorm(q: Quaternion<f64>) -> Quaternion<f64> {
    q * unit_factor(&q)
}

/// `q ⊗ e / |q|` for a near-unit `q` and a unit `e`: one integration step kept at unit norm.
///
/// The factor of [`unit_factor`] is taken from `q` itself, so it is computed alongside the
/// product instead of after it and the normalisation leaves the filters' dependency chain
/// (measurably faster); the product's own rounding (~1e-16) is corrected one step later.
#[inline]
pub(crate) fn mul_renorm(q: Quaternion<f64>, e: Quaternion<f64>) -> Quaternion<f64> {
    (q * e) * unit_factor(&q)
}

/// How far a magnetic field may depart from a reference and still count as the same field:
/// its norm within the relative `norm_th` and its dip within `dip_th` (rad). Fields are given
/// as (horizontal, vertical) parts, and are compared by squared norms and a dot product, with
/// no square root or arctangent per reading.
#[derive(Clone, Copy, Debug)]
pub(crate) struct FieldTolerance {
    lo2: f64,
    hi2: f64,
    /// `c·|c|` for `c = cos(dip_th)`.
    cos_dip2: f64,
}

impl FieldTolerance {
    pub(crate) fn new(norm_th: f64, dip_th: f64) -> Self {
        let (lo, hi) = ((1.0 - norm_th).max(0.0), 1.0 + norm_th);
        let c = dip_th.cos();
        FieldTolerance { lo2: lo * lo, hi2: hi * hi, cos_dip2: c * c.abs() }
    }

    /// Whether field `a` is within the tolerance of field `b`.
    #[inline(always)]
    pub(crate) fn close(&self, a: [f64; 2], b: [f64; 2]) -> bool {
        let (a2, b2, dot) = (a[0] * a[0] + a[1] * a[1], b[0] * b[0] + b[1] * b[1], a[0] * b[0] + a[1] * b[1]);
        // The angle between them below dip_th, cos > c: squared with signs kept,
        // dot·|dot| > c·|c|·|a|²·|b|², which holds for either sign of c (no square root).
        let dip = dot * dot.abs() > self.cos_dip2 * a2 * b2;
        // `&`, not `&&`: no branches (this runs once or twice per sample).
        (self.lo2 * b2 < a2) & (a2 < self.hi2 * b2) & dip
    }
}

/// The (horizontal, vertical) parts of a field vector in a z-up frame.
#[inline(always)]
pub(crate) fn field_parts(m: &Vector3<f64>) -> [f64; 2] {
    [(m.x * m.x + m.y * m.y).sqrt(), m.z]
}

/// One first-order low-pass step `x + k·(u − x)`, written `x·(1 − k) + u·k`: one operation
/// fewer on the dependency chain through `x` (the filters' recursions are latency-bound).
#[inline(always)]
pub(crate) fn low_pass<T>(x: T, u: T, k: f64) -> T
where
    T: std::ops::Mul<f64, Output = T> + std::ops::Add<Output = T>,
{
    x * (1.0 - k) + u * k
}

/// `1 − exp(−dt/τ)`: the gain of a first-order low-pass step, rate independent
/// (`τ = 0` gives 1, `τ = ∞` gives 0).
#[inline]
pub fn gain(dt: f64, tau: f64) -> f64 {
    if tau <= 0.0 { 1.0 } else { -(-dt / tau).exp_m1() }
}

/// `a` wrapped into (−π, π].
#[inline]
pub fn wrap(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if a > PI {
        a - TAU
    } else if a <= -PI {
        a + TAU
    } else {
        a
    }
}

/// The sample spacing of a run.
#[derive(Clone, Copy, Debug)]
pub enum Dt<'a> {
    /// One period for every sample (s).
    Fixed(f64),
    /// The time since the previous sample, per sample (s, ≥ 0).
    PerSample(&'a [f64]),
}

impl<'a> Dt<'a> {
    /// The spacing of `n` samples given as one value (one period for all samples) or one per
    /// sample, as the bindings receive it.
    pub fn of(dt: &'a [f64], n: usize) -> Self {
        if dt.len() == 1 && n != 1 { Dt::Fixed(dt[0]) } else { Dt::PerSample(dt) }
    }

    /// Checks a spacing for `n` samples: a positive finite period, or `n` finite values ≥ 0.
    pub fn check(&self, n: usize) -> Result<()> {
        match *self {
            Dt::Fixed(dt) if !(dt.is_finite() && dt > 0.0) => Err(Error::Value {
                arg: "dt",
                msg: format!("expected a positive finite period in seconds, got {dt}."),
            }),
            Dt::PerSample(d) if d.len() != n => Err(Error::Length { args: ("gyr", "dt"), got: (n, d.len()) }),
            Dt::PerSample(d) => match d.iter().position(|x| !(x.is_finite() && *x >= 0.0)) {
                Some(row) => Err(Error::Timestamps { arg: "timestamps", row }),
                None => Ok(()),
            },
            _ => Ok(()),
        }
    }

    /// The spacing before sample `i`.
    #[inline(always)]
    pub fn at(&self, i: usize) -> f64 {
        match self {
            Dt::Fixed(d) => *d,
            Dt::PerSample(d) => d[i],
        }
    }
}

/// One recording to process.
#[derive(Clone, Copy, Debug)]
pub struct Job<'a> {
    /// Gyroscope, rad/s.
    pub gyr: &'a [Vec3],
    /// Accelerometer, m/s².
    pub acc: &'a [Vec3],
    /// Magnetometer (any unit), or `None` for 6D.
    pub mag: Option<&'a [Vec3]>,
    /// Sample spacing.
    pub dt: Dt<'a>,
    /// Initial orientation in the output frame, or `None` to initialise from the data.
    pub q0: Option<Quat>,
}

/// The per-sample outputs of a run.
#[derive(Clone, Debug, Default)]
pub struct Output {
    /// Orientation (sensor → output frame), unit.
    pub quat: Vec<Quat>,
    /// Gyroscope-bias estimate, rad/s.
    pub bias: Vec<Vec3>,
    /// Flag bits ([`REST`], [`ACC_REJECTED`], [`MAG_REJECTED`], [`GYR_MISSING`]).
    pub flags: Vec<u8>,
}

fn check_rows(a: &[Vec3], name: &'static str, n: usize, first: &'static str, scan: bool) -> Result<()> {
    if a.len() != n {
        return Err(Error::Length { args: (first, name), got: (n, a.len()) });
    }
    if !scan {
        return Ok(());
    }
    if let Some(k) = a.as_flattened().iter().position(|x| x.is_infinite()) {
        return Err(Error::NonFinite { arg: name, row: k / 3 });
    }
    Ok(())
}

/// Checks lengths, values and sample spacing; with `scan = false` the search for infinite
/// values is left to the caller (see [`run`]) unless another check fails, so that errors keep
/// their order.
fn check_job(job: &Job<'_>, scan: bool) -> Result<()> {
    let n = job.gyr.len();
    check_rows(job.gyr, "gyr", n, "gyr", false)?;
    check_rows(job.acc, "acc", n, "gyr", false)?;
    if let Some(m) = job.mag {
        check_rows(m, "mag", n, "gyr", false)?;
    }
    if scan {
        check_rows(job.gyr, "gyr", n, "gyr", true)?;
        check_rows(job.acc, "acc", n, "gyr", true)?;
        if let Some(m) = job.mag {
            check_rows(m, "mag", n, "gyr", true)?;
        }
    }
    job.dt.check(n)
}

/// Runs `f` over one recording from its current state, converting output to `frame`
/// (`job.q0`, in `frame`, replaces the state's orientation first).
pub fn run<F: Filter>(f: &mut F, job: &Job<'_>, frame: Frame) -> Result<Output> {
    // Infinite inputs are searched for in the loop itself, where the rows are in registers
    // anyway (a separate pass over the inputs cost ~5 % of a run, memory-bound); if one is seen,
    // the state is restored and the full checks report the first offending row.
    if let Err(e) = check_job(job, false) {
        return Err(check_job(job, true).err().unwrap_or(e));
    }
    let saved = f.clone();
    let mut inf = false;
    let n = job.gyr.len();
    let mut out =
        Output { quat: Vec::with_capacity(n), bias: Vec::with_capacity(n), flags: Vec::with_capacity(n) };
    let mut start = 0;
    if let Some(q0) = job.q0 {
        let q = quat(&q0);
        let norm = q.norm();
        if !(norm.is_finite() && norm > 0.0) {
            return Err(Error::ZeroNorm { arg: "q0", row: 0 });
        }
        f.set_orientation(&frame.to_enu(&(q / norm)));
        // q0 is the orientation at the first sample: nothing to integrate or correct there.
        if n > 0 {
            inf |= big(&job.gyr[0]) | big(&job.acc[0]) | job.mag.is_some_and(|m| big(&m[0]));
            out.quat.push(row(&frame.out(&f.quat())));
            let b = f.bias();
            out.bias.push([b.x, b.y, b.z]);
            out.flags.push(0);
            start = 1;
        }
    }
    rows(f, job, frame, &mut out, start, &mut inf);
    if inf {
        *f = saved;
        check_job(job, true)?;
    }
    Ok(out)
}

/// [`Filter::run_rows`], compiled a second time for AVX2 and chosen at run time: the filters'
/// block passes vectorise over more lanes (measured ~1.3× on the complementary filter). The
/// numbers are the same bit for bit: Rust never fuses or reorders floating-point operations,
/// so wider instructions compute the same IEEE operations (tested below).
#[allow(unsafe_code)] // Calling a `target_feature` function; the feature is checked first.
fn rows<F: Filter>(f: &mut F, job: &Job<'_>, frame: Frame, out: &mut Output, start: usize, inf: &mut bool) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above), all `rows_avx2` requires.
        return unsafe { rows_avx2(f, job, frame, out, start, inf) };
    }
    f.run_rows(job, frame, out, start, inf)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn rows_avx2<F: Filter>(
    f: &mut F,
    job: &Job<'_>,
    frame: Frame,
    out: &mut Output,
    start: usize,
    inf: &mut bool,
) {
    f.run_rows(job, frame, out, start, inf)
}

/// How many rows ahead the per-row drivers prefetch (as good as 128 for Mahony; 32 is worse).
const PREFETCH_AHEAD: usize = 64;

/// Asks the CPU to bring rows `from..from + count` of the job's inputs and of `out` (rows not
/// written yet: the vectors hold the capacity for all rows) into cache ahead of use, every other
/// row (a 64-byte line holds 2–2.7). On this machine the hardware prefetcher keeps up neither
/// with the filters' three input streams nor with their output stores. Prefetching the inputs a
/// block ahead took the Mahony driver from 61.7 to 56.8 ns/sample and the ComplementaryFilter's
/// from 39.4 to 36.5 (filter_speed `run:` lines); the outputs as well took the
/// ComplementaryFilter from 36–38 to 33.4–34.5 ns/sample from Python. A hint only: it changes no
/// result.
#[inline(always)]
pub(crate) fn prefetch_rows(job: &Job<'_>, out: &Output, from: usize, count: usize) {
    for a in [job.gyr, job.acc].into_iter().chain(job.mag) {
        for r in a.iter().skip(from).take(count).step_by(2) {
            prefetch(r.as_ptr().cast());
        }
    }
    prefetch_spare(&out.quat, from, count, 2);
    prefetch_spare(&out.bias, from, count, 2);
    prefetch_spare(&out.flags, from, count, 64);
}

/// Prefetches elements `from..from + count` of `v`'s allocation that lie past its length and
/// within its capacity, every `step`-th one.
#[inline(always)]
fn prefetch_spare<T>(v: &Vec<T>, from: usize, count: usize, step: usize) {
    let end = (from + count).min(v.capacity());
    for k in (from.max(v.len())..end).step_by(step) {
        // In the allocation, so the offset is in bounds; nothing is read through it.
        prefetch(v.as_ptr().wrapping_add(k).cast());
    }
}

#[inline(always)]
#[allow(unsafe_code)] // One intrinsic call; see the SAFETY note.
fn prefetch(p: *const i8) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch never faults and reads nothing architecturally (the callers pass
    // addresses in their allocations anyway); SSE, which provides it, is part of every x86-64 CPU.
    unsafe {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        _mm_prefetch::<_MM_HINT_T0>(p);
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

/// Whether a row holds an infinite value.
#[inline(always)]
pub(crate) fn big(v: &Vec3) -> bool {
    v[0].abs().max(v[1].abs()).max(v[2].abs()) == f64::INFINITY
}

#[inline(always)]
pub(crate) fn push<F: Filter>(f: &F, frame: Frame, out: &mut Output, flags: u8) {
    out.quat.push(row(&frame.out(&f.quat())));
    let b = f.bias();
    out.bias.push([b.x, b.y, b.z]);
    out.flags.push(flags);
}

/// Runs a copy of `template` (in its current state) over each recording, in parallel on the
/// shared pool; results come back in order, a bad recording as its own error.
pub fn run_many<F: Filter>(template: &F, jobs: &[Job<'_>], frame: Frame) -> Vec<Result<Output>> {
    let one = |job: &Job<'_>| {
        let mut f = template.clone();
        run(&mut f, job, frame)
    };
    if crate::batch::num_threads() <= 1 || jobs.len() <= 1 {
        return jobs.iter().map(one).collect();
    }
    pool().install(|| jobs.par_iter().map(one).collect())
}

/// Settings given by name: every filter's settings parse themselves from `(name, value)` pairs
/// so that the bindings need no per-filter code.
pub trait Settings: Sized + Default {
    /// Sets one named setting.
    fn set(&mut self, name: &str, value: f64) -> Result<()>;
    /// Default settings with the given overrides.
    fn from_pairs(pairs: &[(String, f64)]) -> Result<Self> {
        let mut s = Self::default();
        for (k, v) in pairs {
            if v.is_nan() || *v == f64::NEG_INFINITY {
                return Err(Error::Value {
                    arg: "settings",
                    msg: format!("`{k}` must be a number, got {v}."),
                });
            }
            s.set(k, *v)?;
        }
        Ok(s)
    }
}

/// Error for a setting name a filter does not know.
pub(crate) fn unknown(name: &str, known: &[&str]) -> Error {
    Error::Value {
        arg: "settings",
        msg: format!("unknown setting `{name}`; expected one of {}.", known.join(", ")),
    }
}

/// Error for a setting value out of range.
pub(crate) fn bad(name: &str, value: f64, want: &str) -> Error {
    Error::Value { arg: "settings", msg: format!("`{name}` must be {want}, got {value}.") }
}

/// The initial orientation from one accelerometer (+ magnetometer) sample:
/// [`crate::orientation::from_accel_mag_enu`], or the tilt alone when the field is missing.
/// `None` while the accelerometer is missing; the flag says whether the field was used.
pub(crate) fn initial(acc: &Vector3<f64>, mag: Option<&Vector3<f64>>) -> Option<(Quaternion<f64>, bool)> {
    let n = acc.norm();
    if !(n.is_finite() && n > 0.0) {
        return None;
    }
    if let Some(m) = mag {
        let q = crate::orientation::from_accel_mag_enu(acc, m);
        if q.w.is_finite() {
            return Some((q, true));
        }
    }
    Some((crate::orientation::tilt_quat(acc), false))
}

/// The start of an update shared by the filters that hold one quaternion (Madgwick, Mahony):
/// the field if usable (finite, non-zero); the first accelerometer (+ field) sample sets the
/// orientation, and a missing gyroscope row holds it. `Err(flags)` ends the update there.
#[inline(always)]
pub(crate) fn begin<'m>(
    q: &mut Quaternion<f64>,
    initialised: &mut bool,
    gyr: &Vector3<f64>,
    acc: &Vector3<f64>,
    mag: Option<&'m Vector3<f64>>,
) -> std::result::Result<Option<&'m Vector3<f64>>, u8> {
    let mag = mag.filter(|m| m.iter().all(|x| x.is_finite()) && m.norm_squared() > 0.0);
    if !*initialised && let Some((q0, _)) = initial(acc, mag) {
        *q = q0;
        *initialised = true;
        return Err(if mag.is_some() { 0 } else { MAG_REJECTED });
    }
    if !gyr.iter().all(|x| x.is_finite()) {
        return Err(GYR_MISSING);
    }
    Ok(mag)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn field_tolerance_matches_its_definition() {
        // Norm ratio within 1 ± th and angle below dip_th, for thresholds on both sides of 90°
        // (the squared comparison must hold for either sign of cos(dip_th)).
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut uniform = move || {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (state >> 11) as f64 / (1u64 << 53) as f64 * 4.0 - 2.0
        };
        for dip_th in [0.1f64, 0.5, 1.5, 2.0, 3.0] {
            let tol = FieldTolerance::new(0.1, dip_th);
            for _ in 0..5000 {
                // b: a turned by up to ±π and scaled by 0.8–1.2, so both outcomes are common.
                let a = [uniform(), uniform()];
                let (turn, scale) = (uniform() * std::f64::consts::FRAC_PI_2, 1.0 + 0.1 * uniform());
                let (s, c) = turn.sin_cos();
                let b = [scale * (c * a[0] - s * a[1]), scale * (s * a[0] + c * a[1])];
                let (na, nb) = (a[0].hypot(a[1]), b[0].hypot(b[1]));
                let angle = ((a[0] * b[0] + a[1] * b[1]) / (na * nb)).clamp(-1.0, 1.0).acos();
                let ratio = na / nb;
                if (ratio - 0.9).abs() < 1e-9 || (ratio - 1.1).abs() < 1e-9 || (angle - dip_th).abs() < 1e-9 {
                    continue; // rounding decides on the boundary
                }
                let expected = ratio > 0.9 && ratio < 1.1 && angle < dip_th;
                assert_eq!(tol.close(a, b), expected, "dip_th {dip_th}, a {a:?}, b {b:?}");
            }
        }
    }

    #[test]
    fn exp_step_and_exp_tiny_match_the_exact_exponential() {
        // Both sides of each series' threshold (exp_step 0.06 rad, exp_tiny 0.01 rad).
        for &t in &[0.0, 1e-9, 1e-4, 0.005, 0.0099, 0.0101, 0.059, 0.061, 0.3, 0.5] {
            let v = Vector3::new(0.3, -0.5, 0.8).normalize() * t;
            for (name, exp) in [("exp_step", exp_step(&v)), ("exp_tiny", exp_tiny(&v))] {
                assert!((exp.coords - exp_rotvec(&v).coords).norm() < 2e-16, "{name} {t}");
            }
        }
    }

    #[test]
    fn renorm_is_exact_near_unit_and_safe_far_from_it() {
        let q = Quaternion::new(0.5, -0.5, 0.5, 0.5) * (1.0 + 3e-9);
        assert!((renorm(q).norm() - 1.0).abs() < 4e-16);
        let far = Quaternion::new(2.0, 0.0, 0.0, 0.0);
        assert!((renorm(far).norm() - 1.0).abs() < 4e-16);
    }

    #[test]
    fn blocked_driver_is_bit_identical_in_any_chunking() {
        // Block boundaries (64 rows) must not matter: one run equals runs of 1 and of 100 rows.
        let n = 300;
        let gyr: Vec<Vec3> = (0..n).map(|i| [(i as f64 * 0.1).sin(), 0.3, -0.2]).collect();
        let acc: Vec<Vec3> = (0..n).map(|i| [0.1 * (i as f64).cos(), 0.2, 9.8]).collect();
        let mag: Vec<Vec3> = (0..n).map(|i| [0.5 * (i as f64 * 0.3).sin(), 20.0, -40.0]).collect();
        let job = |a: usize, b: usize| Job {
            gyr: &gyr[a..b],
            acc: &acc[a..b],
            mag: Some(&mag[a..b]),
            dt: Dt::Fixed(0.01),
            q0: None,
        };
        let mut f = Complementary::default();
        let whole = run(&mut f, &job(0, n), Frame::Enu).unwrap();
        for chunk in [1, 100] {
            let mut g = Complementary::default();
            let mut quat = Vec::new();
            for a in (0..n).step_by(chunk) {
                quat.extend(run(&mut g, &job(a, (a + chunk).min(n)), Frame::Enu).unwrap().quat);
            }
            assert_eq!(quat, whole.quat, "chunks of {chunk}");
        }
    }

    #[test]
    #[cfg(target_arch = "x86_64")]
    #[allow(unsafe_code)]
    fn avx2_rows_are_bit_identical_to_the_portable_ones() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let n = 1000;
        let gyr: Vec<Vec3> = (0..n).map(|i| [(i as f64 * 0.01).sin(), 0.3, -0.2]).collect();
        let acc: Vec<Vec3> = (0..n).map(|i| [0.1 * (i as f64).cos(), 0.2, 9.8]).collect();
        let mag: Vec<Vec3> = (0..n).map(|i| [0.5 * (i as f64 * 0.3).sin(), 20.0, -40.0]).collect();
        let job = Job { gyr: &gyr, acc: &acc, mag: Some(&mag), dt: Dt::Fixed(0.01), q0: None };
        let (mut a, mut b) = (Complementary::default(), Complementary::default());
        let (mut oa, mut ob) = (Output::default(), Output::default());
        let (mut ia, mut ib) = (false, false);
        a.run_rows(&job, Frame::Enu, &mut oa, 0, &mut ia);
        // SAFETY: AVX2 is present (checked above).
        unsafe { rows_avx2(&mut b, &job, Frame::Enu, &mut ob, 0, &mut ib) };
        let bits = |o: &Output| o.quat.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&oa), bits(&ob));
        assert_eq!(a.state(), b.state());
    }

    #[test]
    fn field_tolerance_is_the_norm_and_dip_rule() {
        let field = |norm: f64, dip_deg: f64| {
            let d = dip_deg.to_radians();
            [norm * d.cos(), norm * d.sin()]
        };
        let reference = field(50.0, -60.0);
        let tol = FieldTolerance::new(0.1, 10f64.to_radians());
        for (norm, dip, close) in [
            (50.0, -60.0, true),
            (54.9, -60.0, true),
            (55.1, -60.0, false),
            (45.1, -60.0, true),
            (44.9, -60.0, false),
            (50.0, -50.1, true),
            (50.0, -49.9, false),
            (50.0, -69.9, true),
            (50.0, -70.1, false),
            (50.0, 60.0, false),
        ] {
            assert_eq!(tol.close(field(norm, dip), reference), close, "{norm} {dip}");
        }
        // A dip tolerance beyond 90°: the square-root branch.
        let wide = FieldTolerance::new(0.1, 120f64.to_radians());
        assert!(wide.close(field(50.0, 55.0), reference));
        assert!(!wide.close(field(50.0, 65.0), reference));
    }

    #[test]
    fn gain_is_rate_independent() {
        // Ten steps of dt equal one step of 10 dt.
        let (k1, k10) = (gain(0.01, 2.0), gain(0.1, 2.0));
        assert!(((1.0 - k1).powi(10) - (1.0 - k10)).abs() < 1e-15);
    }
}
