//! The driver loop every filter runs in: checks, output-frame conversion, the AVX2 build of the
//! per-row loop, prefetching, and many recordings on the thread pool.

use super::Filter;
use crate::error::{Error, Result, check_q0};
use crate::orientation::Frame;
use crate::rotation::quaternion::{Quat, Vec3, quat, row};
use nalgebra::Vector3;

/// [`Filter::run_rows`] with the rows converted to `Vector3`s a block at a time, well before
/// `update` reads them: for a filter whose update reads its inputs with wide loads, a copy made
/// just before each call is read back while its stores are still in flight (the numbers are
/// the same either way; `examples/filter_speed.rs` shows which filters gain).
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

/// One recording to process, checked when it is made ([`Job::new`]): every array has one row
/// per sample, so no driver loop can index past one.
#[derive(Clone, Copy, Debug)]
pub struct Job<'a> {
    /// Gyroscope, rad/s.
    pub(crate) gyr: &'a [Vec3],
    /// Accelerometer, m/s².
    pub(crate) acc: &'a [Vec3],
    /// Magnetometer (any unit), or `None` for 6D.
    pub(crate) mag: Option<&'a [Vec3]>,
    /// Sample spacing.
    pub(crate) dt: Dt<'a>,
    /// Initial orientation in the output frame, or `None` to initialise from the data.
    pub(crate) q0: Option<Quat>,
}

impl<'a> Job<'a> {
    /// A recording: gyroscope (rad/s), accelerometer (m/s²) and optionally magnetometer rows of
    /// equal length, their spacing, and optionally the orientation at the first sample (in the
    /// output frame; non-zero). Infinite values are found when the job runs.
    pub fn new(
        gyr: &'a [Vec3],
        acc: &'a [Vec3],
        mag: Option<&'a [Vec3]>,
        dt: Dt<'a>,
        q0: Option<Quat>,
    ) -> Result<Self> {
        let job = Job { gyr, acc, mag, dt, q0 };
        check_job(&job, false)?;
        if let Some(q) = &q0 {
            check_q0(q)?;
        }
        Ok(job)
    }

    /// The number of samples.
    pub fn len(&self) -> usize {
        self.gyr.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.gyr.is_empty()
    }

    /// The same recording with a different spacing (checked).
    pub fn with_dt(&self, dt: Dt<'a>) -> Result<Self> {
        dt.check(self.len())?;
        Ok(Job { dt, ..*self })
    }

    /// The same recording without magnetometer (6D).
    pub fn without_mag(&self) -> Self {
        Job { mag: None, ..*self }
    }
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
    /// Standard deviations (rad) of the tilt and heading errors ([`Filter::sigma`]), per
    /// sample; empty for filters without a covariance.
    pub sigma: Vec<[f64; 2]>,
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
pub(crate) fn check_job(job: &Job<'_>, scan: bool) -> Result<()> {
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
    let mut out = Output::default();
    run_into(f, job, frame, &mut out)?;
    Ok(out)
}

/// [`run`] into `out`, which is cleared first and keeps its allocations (many short runs in a
/// row allocate once). On an error `out` holds no meaningful rows.
pub fn run_into<F: Filter>(f: &mut F, job: &Job<'_>, frame: Frame, out: &mut Output) -> Result<()> {
    // Lengths and spacing were checked when the job was made. Infinite inputs are searched for
    // in the loop itself, where the rows are in registers anyway (a separate pass over the
    // inputs cost ~5 % of a run, memory-bound); if one is seen, the state is restored and the
    // full checks report the first offending row.
    let saved = f.clone();
    let mut inf = false;
    let n = job.gyr.len();
    out.quat.clear();
    out.bias.clear();
    out.flags.clear();
    out.sigma.clear();
    out.quat.reserve(n);
    out.bias.reserve(n);
    out.flags.reserve(n);
    if f.sigma().is_some() {
        out.sigma.reserve(n);
    }
    let mut start = 0;
    if let Some(q0) = job.q0 {
        let q = quat(&q0);
        f.set_orientation(&frame.to_enu(&(q / q.norm())));
        // q0 is the orientation at the first sample: nothing to integrate or correct there.
        if n > 0 {
            inf |= big(&job.gyr[0]) | big(&job.acc[0]) | job.mag.is_some_and(|m| big(&m[0]));
            out.quat.push(row(&frame.out(&f.quat())));
            let b = f.bias();
            out.bias.push([b.x, b.y, b.z]);
            out.flags.push(0);
            if let Some(s) = f.sigma() {
                out.sigma.push(s);
            }
            start = 1;
        }
    }
    rows(f, job, frame, out, start, &mut inf);
    if inf {
        *f = saved;
        check_job(job, true)?;
    }
    Ok(())
}

/// [`Filter::run_rows`], compiled a second time for AVX2 and chosen at run time: the filters'
/// block passes vectorise over more lanes (`benches/bench_filters.py` has the figures). The
/// numbers are the same bit for bit: Rust never fuses or reorders floating-point operations,
/// so wider instructions compute the same IEEE operations (tested below).
#[allow(unsafe_code)] // Calling a `target_feature` function; the feature is checked first.
fn rows<F: Filter>(f: &mut F, job: &Job<'_>, frame: Frame, out: &mut Output, start: usize, inf: &mut bool) {
    #[cfg(target_arch = "x86_64")]
    if crate::simd::level() >= crate::simd::Level::Avx2 {
        // SAFETY: the CPU supports AVX2 (`simd::level` never exceeds it), all `rows_avx2` requires.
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
pub(crate) const PREFETCH_AHEAD: usize = 64;

/// Asks the CPU to bring rows `from..from + count` of the job's inputs and of `out` (rows not
/// written yet: the vectors hold the capacity for all rows) into cache ahead of use, every other
/// row (a 64-byte line holds 2–2.7): the hardware prefetcher keeps up neither with the filters'
/// three input streams nor with their output stores (figures in `benches/bench_filters.py`).
/// A hint only: it changes no result.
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

/// Whether every component is finite (`0·x` is ±0 for finite `x`, NaN for an infinity or NaN):
/// five operations, where three `is_finite` tests and their branches were ~4 each.
#[inline(always)]
pub(crate) fn finite(v: &Vector3<f64>) -> bool {
    v.x * 0.0 + v.y * 0.0 + v.z * 0.0 == 0.0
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
    if let Some(s) = f.sigma() {
        out.sigma.push(s);
    }
}

/// Runs a copy of `template` (in its current state) over each recording, in parallel on the
/// shared pool; results come back in order, a bad recording as its own error.
pub fn run_many<F: Filter>(template: &F, jobs: &[Job<'_>], frame: Frame) -> Vec<Result<Output>> {
    crate::batch::each(jobs, |job| run(&mut template.clone(), job, frame))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::filters::{Complementary, ComplementarySettings, Kalman, KalmanSettings};

    #[test]
    fn a_job_with_rows_missing_is_an_error_not_a_panic() {
        // Regression: the public `run_rows` indexed the rows unchecked, so a job with a short
        // accelerometer or spacing panicked; a job is now checked when it is made.
        let (gyr, acc) = (vec![[0.0; 3]; 10], vec![[0.0, 0.0, 9.81]; 9]);
        assert!(matches!(Job::new(&gyr, &acc, None, Dt::Fixed(0.01), None), Err(Error::Length { .. })));
        let d = [0.01; 9];
        assert!(Job::new(&gyr, &gyr, Some(&acc), Dt::Fixed(0.01), None).is_err());
        assert!(Job::new(&gyr, &gyr, None, Dt::PerSample(&d), None).is_err());
        assert!(Job::new(&gyr, &gyr, None, Dt::Fixed(0.01), Some([0.0; 4])).is_err());
        let job = Job::new(&gyr, &gyr, None, Dt::Fixed(0.01), None).unwrap();
        assert!(job.with_dt(Dt::PerSample(&d)).is_err());
        // Rows past the end are no rows: nothing to do, and no panic.
        let mut f = Complementary::default();
        let mut out = Output::default();
        f.run_rows(&job, Frame::Enu, &mut out, 20, &mut false);
        assert!(out.quat.is_empty());
    }

    #[test]
    fn changed_settings_take_effect_mid_run() {
        // Regression: the gain cache was keyed on dt alone, so a setting changed after the first
        // update had no effect. A filter whose settings change mid-run equals one that had the
        // new settings from the start with the same state.
        let n = 400;
        let gyr: Vec<Vec3> = (0..n).map(|i| [(i as f64 * 0.05).sin(), 0.3, -0.2]).collect();
        let acc: Vec<Vec3> = (0..n).map(|i| [0.5 * (i as f64 * 0.1).cos(), 0.2, 9.8]).collect();
        let mag: Vec<Vec3> = (0..n).map(|i| [0.5 * (i as f64 * 0.3).sin(), 20.0, -40.0]).collect();
        let half = |a: usize, b: usize| {
            Job::new(&gyr[a..b], &acc[a..b], Some(&mag[a..b]), Dt::Fixed(0.01), None).unwrap()
        };
        let mut f = Complementary::default();
        run(&mut f, &half(0, 200), Frame::Enu).unwrap();
        let new = ComplementarySettings { tau_acc: 0.3, tau_mag: 1.0, ..Default::default() };
        let mut g = Complementary::with_settings(new.clone()).unwrap();
        g.set_state(&f.state()).unwrap();
        let unchanged = run(&mut f.clone(), &half(200, n), Frame::Enu).unwrap();
        f.set_settings(new).unwrap();
        let changed = run(&mut f, &half(200, n), Frame::Enu).unwrap();
        assert_eq!(changed.quat, run(&mut g, &half(200, n), Frame::Enu).unwrap().quat);
        assert_ne!(changed.quat, unchanged.quat);
        // The same for the Kalman filter, and settings are checked on the way in.
        let mut k = Kalman::default();
        run(&mut k, &half(0, 200), Frame::Enu).unwrap();
        let new = KalmanSettings { acc_noise: 0.005, ..Default::default() };
        let mut h = Kalman::with_settings(new.clone()).unwrap();
        h.set_state(&k.state()).unwrap();
        k.set_settings(new).unwrap();
        assert_eq!(
            run(&mut k, &half(200, n), Frame::Enu).unwrap().quat,
            run(&mut h, &half(200, n), Frame::Enu).unwrap().quat
        );
        assert!(k.set_settings(KalmanSettings { gyr_noise: -1.0, ..Default::default() }).is_err());
        assert_eq!(k.settings().acc_noise, 0.005);
    }

    #[test]
    fn blocked_driver_is_bit_identical_in_any_chunking() {
        // Block boundaries (64 rows) must not matter: one run equals runs of 1 and of 100 rows.
        let n = 300;
        let gyr: Vec<Vec3> = (0..n).map(|i| [(i as f64 * 0.1).sin(), 0.3, -0.2]).collect();
        let acc: Vec<Vec3> = (0..n).map(|i| [0.1 * (i as f64).cos(), 0.2, 9.8]).collect();
        let mag: Vec<Vec3> = (0..n).map(|i| [0.5 * (i as f64 * 0.3).sin(), 20.0, -40.0]).collect();
        let job = |a: usize, b: usize| {
            Job::new(&gyr[a..b], &acc[a..b], Some(&mag[a..b]), Dt::Fixed(0.01), None).unwrap()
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
        let bits = |o: &Output| {
            let q = o.quat.iter().flatten().chain(o.bias.iter().flatten()).chain(o.sigma.iter().flatten());
            q.map(|x| x.to_bits()).collect::<Vec<_>>()
        };
        fn both<F: Filter>(f: F, job: &Job<'_>) -> (Output, Output, F, F) {
            let (mut a, mut b) = (f.clone(), f);
            let (mut oa, mut ob) = (Output::default(), Output::default());
            let (mut ia, mut ib) = (false, false);
            a.run_rows(job, Frame::Enu, &mut oa, 0, &mut ia);
            // SAFETY: AVX2 is present (checked by the caller).
            unsafe { rows_avx2(&mut b, job, Frame::Enu, &mut ob, 0, &mut ib) };
            (oa, ob, a, b)
        }
        let (oa, ob, a, b) = both(Complementary::default(), &job);
        assert_eq!(bits(&oa), bits(&ob));
        assert_eq!(a.state(), b.state());
        // The Kalman filter's update is inlined into the AVX2 loop (the default `run_rows`, which
        // hands it the rows' finiteness).
        for job in [job, job.without_mag()] {
            let (oa, ob, a, b) = both(Kalman::default(), &job);
            assert_eq!(bits(&oa), bits(&ob));
            assert_eq!(oa.flags, ob.flags);
            assert_eq!(a.state(), b.state());
        }
    }
}
