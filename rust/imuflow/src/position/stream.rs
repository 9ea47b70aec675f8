//! The streaming tracker: the causal estimate of [`super::track`] (`Method::Eskf` without the
//! smoother) from chunks of samples, bit-identical to one call over the same samples.
//!
//! Every step of the pipeline runs here as in one call, on a buffer of the rows it still needs:
//! the timestamp policy (rows that repeat or go back are dropped and take the estimate of the
//! kept row before), the detector's sliding sums (recomputed at the same sample indices), the
//! adaptive threshold's sliding minimum (exact, so the order of evaluation does not matter),
//! the minimum zero-velocity duration, missing-row filling, the initial attitude over the first
//! zero-velocity phase, the unaided flags and the filter's step ([`super::eskf::Forward`]). The
//! window lengths come from the nominal period of the first samples
//! ([`super::zupt::nominal_period`], the filters' causal rule), as they do in one call.
//!
//! **Output delay.** A sample's estimate is final, and emitted, once what it depends on has
//! arrived: half the detector window ahead, plus, for the adaptive detector, half the stride
//! window (its threshold is the lowest statistic over `±L/2`), plus up to `min_duration` (a
//! zero-velocity run is kept only once it is long enough) — [`Tracker::delay`] s in all — and
//! the next kept row (whether rows after it are dropped). Rows with missing values wait for the
//! next finite row (they are interpolated), and nothing is emitted before the initial attitude
//! is known (the first zero-velocity phase, up to `init_window` s of it). [`Tracker::finish`]
//! emits the rest, with the windows shortened at the end as in one call.
//!
//! The unaided flag streamed is the causal one (from `max_unaided` s into a run without
//! zero-velocity sample on), i.e. where the filter applies the pseudo-measurement; one call's
//! [`super::Track::unaided`] flags such runs whole.

use super::eskf::{EskfSettings, Forward};
use super::track::{Method, TrackSettings, check_settings, initial_attitude, saturated_row, to_frame};
use super::zupt::{
    DetectorKind, MinQueue, StrideHalf, Sums, adaptive_threshold, nominal_period, statistic, threshold,
};
use crate::error::{Error, Result, check_magnitude, check_q0, check_times};
use crate::filters::timebase::{MAX_INTERVAL, NOMINAL_WINDOW};
use crate::rotation::quaternion::{Quat, Vec3, quat, row};
use nalgebra::{Quaternion, SMatrix, Vector3};
use std::collections::VecDeque;

/// One kept row and what the stages found for it.
#[derive(Clone, Debug, PartialEq)]
struct Row {
    t: f64,
    g: Vec3,
    a: Vec3,
    miss_g: bool,
    miss_a: bool,
    sat: bool,
    /// Dropped input rows right after this one (they take its estimate).
    dup: usize,
    stat: f64,
    det: bool,
    fin: bool,
    mask: bool,
    lapsed: bool,
    /// The adaptive threshold's half stride window, samples.
    half: usize,
    gf: Vector3<f64>,
    af: Vector3<f64>,
}

impl Row {
    const LEN: usize = 23;
    fn pack(&self, o: &mut Vec<f64>) {
        o.push(self.t);
        o.extend_from_slice(&self.g);
        o.extend_from_slice(&self.a);
        for b in [self.miss_g, self.miss_a, self.sat] {
            o.push(f64::from(u8::from(b)));
        }
        o.push(self.dup as f64);
        o.push(self.stat);
        for b in [self.det, self.fin, self.mask, self.lapsed] {
            o.push(f64::from(u8::from(b)));
        }
        o.push(self.half as f64);
        o.extend_from_slice(self.gf.as_slice());
        o.extend_from_slice(self.af.as_slice());
    }
    fn unpack(r: &mut Reader<'_>) -> Result<Self> {
        Ok(Row {
            t: r.f()?,
            g: r.v3()?,
            a: r.v3()?,
            miss_g: r.b()?,
            miss_a: r.b()?,
            sat: r.b()?,
            dup: r.u()?,
            stat: r.f()?,
            det: r.b()?,
            fin: r.b()?,
            mask: r.b()?,
            lapsed: r.b()?,
            half: r.u()?,
            gf: Vector3::from(r.v3()?),
            af: Vector3::from(r.v3()?),
        })
    }
}

#[derive(Clone, Debug, PartialEq)]
enum Fwd {
    Nine(Box<Forward<9>>),
    Fifteen(Box<Forward<15>>),
}

impl Fwd {
    fn new(q0: Quaternion<f64>, s: &EskfSettings) -> Self {
        if s.bias.is_some() {
            Fwd::Fifteen(Box::new(Forward::new(q0, s)))
        } else {
            Fwd::Nine(Box::new(Forward::new(q0, s)))
        }
    }
}

fn pack_fwd<const N: usize>(f: &Forward<N>, o: &mut Vec<f64>) {
    o.push(N as f64);
    o.extend_from_slice(f.x.p.as_slice());
    o.extend_from_slice(f.x.v.as_slice());
    o.extend_from_slice(&[f.x.q.w, f.x.q.i, f.x.q.j, f.x.q.k]);
    o.extend_from_slice(f.x.ba.as_slice());
    o.extend_from_slice(f.x.bg.as_slice());
    o.extend_from_slice(f.p.as_slice());
    match f.prev {
        Some((g, a, t)) => {
            o.push(1.0);
            o.extend_from_slice(g.as_slice());
            o.extend_from_slice(a.as_slice());
            o.push(t);
        }
        None => o.extend_from_slice(&[0.0; 8]),
    }
}

fn unpack_fwd<const N: usize>(r: &mut Reader<'_>, s: &EskfSettings) -> Result<Forward<N>> {
    let mut f = Forward::<N>::new(Quaternion::identity(), s);
    f.x.p = Vector3::from(r.v3()?);
    f.x.v = Vector3::from(r.v3()?);
    let [w, i, j, k] = r.arr::<4>()?;
    f.x.q = Quaternion::new(w, i, j, k);
    f.x.ba = Vector3::from(r.v3()?);
    f.x.bg = Vector3::from(r.v3()?);
    f.p = SMatrix::<f64, N, N>::from_column_slice(r.take(N * N)?);
    let has = r.b()?;
    let (g, a, t) = (r.v3()?, r.v3()?, r.f()?);
    f.prev = has.then(|| (Vector3::from(g), Vector3::from(a), t));
    Ok(f)
}

/// Newly final estimates, one per input row, in input order (a dropped row takes the estimate of
/// the kept row before it).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Chunk {
    /// Input row (counted from the stream's first row) of the first estimate.
    pub first_row: usize,
    /// Position, m.
    pub pos: Vec<Vec3>,
    /// Velocity, m/s.
    pub vel: Vec<Vec3>,
    /// Orientation, sensor → frame.
    pub quat: Vec<Quat>,
    /// Zero-velocity samples used.
    pub zupt: Vec<bool>,
    /// The detector's statistic.
    pub stat: Vec<f64>,
    /// Position standard deviation, m.
    pub pos_sd: Vec<Vec3>,
    /// Sample times, s (from the first sample).
    pub t: Vec<f64>,
    /// From `max_unaided` s into a run without zero-velocity sample on (the causal flag).
    pub unaided: Vec<bool>,
}

/// The streaming tracker (see the module docs).
#[derive(Clone, Debug)]
pub struct Tracker {
    s: TrackSettings,
    rate: Option<f64>,
    q_given: Option<Quaternion<f64>>,
    // --- state ---
    rows: VecDeque<Row>,
    /// Kept index of `rows[0]`.
    base: usize,
    /// Input rows seen, kept rows.
    n_in: usize,
    n: usize,
    emitted_in: usize,
    c_half: usize,
    c_stat: usize,
    c_thr: usize,
    c_run: usize,
    c_fill_g: usize,
    c_fill_a: usize,
    c_out: usize,
    drop_until: usize,
    init_scan: usize,
    last_g: Option<usize>,
    last_a: Option<usize>,
    t0_raw: Option<f64>,
    last_raw: Option<f64>,
    dt: Option<f64>,
    sums: Sums,
    lo: usize,
    hi: usize,
    mq: MinQueue,
    /// The lower end of the last adaptive threshold's window (rows before it are not needed).
    thr_lo: usize,
    /// The stride window's half widths with `stride_periods` (once the sample period is known).
    sh: Option<StrideHalf>,
    run_keep: bool,
    false_start: Option<f64>,
    rest_found: bool,
    finished: bool,
    counts: [usize; 5],
    fwd: Option<Fwd>,
}

/// The state's layout: 2 since the time-varying stride window (`stride_periods`).
const VERSION: f64 = 2.0;

struct Reader<'a>(&'a [f64]);

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [f64]> {
        if self.0.len() < n {
            return Err(bad_state("too few values"));
        }
        let (h, t) = self.0.split_at(n);
        self.0 = t;
        Ok(h)
    }
    fn f(&mut self) -> Result<f64> {
        Ok(self.take(1)?[0])
    }
    fn arr<const N: usize>(&mut self) -> Result<[f64; N]> {
        let mut a = [0.0; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }
    fn v3(&mut self) -> Result<Vec3> {
        self.arr::<3>()
    }
    fn b(&mut self) -> Result<bool> {
        let x = self.f()?;
        if x == 0.0 || x == 1.0 { Ok(x == 1.0) } else { Err(bad_state("a flag is neither 0 nor 1")) }
    }
    fn u(&mut self) -> Result<usize> {
        let x = self.f()?;
        if x.is_finite() && x >= 0.0 && x.fract() == 0.0 && x < 2f64.powi(52) {
            Ok(x as usize)
        } else {
            Err(bad_state("a count is not a non-negative integer"))
        }
    }
    fn opt(&mut self) -> Result<Option<f64>> {
        let has = self.b()?;
        let x = self.f()?;
        Ok(has.then_some(x))
    }
    fn opt_u(&mut self) -> Result<Option<usize>> {
        let has = self.b()?;
        let x = self.u()?;
        Ok(has.then_some(x))
    }
}

fn bad_state(what: &str) -> Error {
    Error::Value { arg: "state", msg: format!("expected a state of this tracker's settings: {what}.") }
}

fn put_opt(o: &mut Vec<f64>, x: Option<f64>) {
    o.extend_from_slice(&[f64::from(u8::from(x.is_some())), x.unwrap_or(0.0)]);
}

impl Tracker {
    /// A tracker with settings `s` (`Method::Eskf`; the smoother setting is ignored: a stream
    /// is causal), at `rate` Hz (else every chunk brings its timestamps), from orientation `q0`
    /// (sensor → `s.frame`) if given, else from gravity over the first zero-velocity phase.
    pub fn new(s: &TrackSettings, rate: Option<f64>, q0: Option<Quat>) -> Result<Self> {
        check_settings(s)?;
        if s.method != Method::Eskf {
            return Err(Error::Value {
                arg: "method",
                msg: "the streaming tracker runs method \"eskf\" (de-drift needs each period's end).".into(),
            });
        }
        if s.time_offset.is_some() {
            return Err(Error::Value {
                arg: "time_offset",
                msg: "the streaming tracker takes none (resample the gyroscope before streaming).".into(),
            });
        }
        if let Some(r) = rate {
            super::times(Some(r), None, 1)?;
        }
        let q_given = match q0 {
            Some(q) => {
                check_q0(&q)?;
                let u = quat(&q);
                Some(s.frame.to_enu(&(u / u.norm())))
            }
            None => None,
        };
        Ok(Tracker {
            s: TrackSettings { smooth: false, ..s.clone() },
            rate,
            q_given,
            rows: VecDeque::new(),
            base: 0,
            n_in: 0,
            n: 0,
            emitted_in: 0,
            c_half: 0,
            c_stat: 0,
            c_thr: 0,
            c_run: 0,
            c_fill_g: 0,
            c_fill_a: 0,
            c_out: 0,
            drop_until: 0,
            init_scan: 0,
            last_g: None,
            last_a: None,
            t0_raw: None,
            last_raw: None,
            dt: None,
            sums: Sums::default(),
            lo: 0,
            hi: 0,
            mq: MinQueue::new(0),
            thr_lo: 0,
            sh: None,
            run_keep: false,
            false_start: None,
            rest_found: false,
            finished: false,
            counts: [0; 5],
            fwd: None,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &TrackSettings {
        &self.s
    }

    /// The output delay, s, once the sample period is known (after the first 16 samples): how
    /// far behind the newest sample the estimates are final (rows with missing values and the
    /// start, before the initial attitude, can wait longer; see the module docs).
    pub fn delay(&self) -> Option<f64> {
        let dt = self.dt?;
        let d = &self.s.detector;
        let ahead = d.window_samples(dt) / 2 + d.max_stride_half(dt);
        Some(ahead.max(1) as f64 * dt + d.min_duration)
    }

    /// `(repeated, backwards, missing, saturated, gaps)` so far (missing, saturated and gaps
    /// over the emitted rows).
    pub fn counts(&self) -> [usize; 5] {
        self.counts
    }

    /// Whether a zero-velocity sample has been found (among the rows decided so far).
    pub fn rest_found(&self) -> bool {
        self.rest_found
    }

    /// Input rows taken in, and estimates emitted.
    pub fn rows(&self) -> (usize, usize) {
        (self.n_in, self.emitted_in)
    }

    fn row(&self, k: usize) -> &Row {
        &self.rows[k - self.base]
    }

    fn row_mut(&mut self, k: usize) -> &mut Row {
        &mut self.rows[k - self.base]
    }

    /// Takes in a chunk (`gyr` rad/s, `acc` m/s²; `timestamps` s when no rate was given) and
    /// returns the estimates that became final. A chunk with an error changes nothing.
    pub fn update(&mut self, gyr: &[Vec3], acc: &[Vec3], timestamps: Option<&[f64]>) -> Result<Chunk> {
        if self.finished {
            return Err(Error::Value {
                arg: "gyr",
                msg: "the tracker was finished; make a new one (or restore a state) to go on.".into(),
            });
        }
        let m = acc.len();
        if gyr.len() != m {
            return Err(Error::Length { args: ("gyr", "acc"), got: (gyr.len(), m) });
        }
        check_magnitude("gyr", gyr)?;
        check_magnitude("acc", acc)?;
        match (self.rate, timestamps) {
            (Some(_), Some(_)) => {
                return Err(Error::Value {
                    arg: "timestamps",
                    msg: "the tracker was made with a rate: give no timestamps (or make it without a rate)."
                        .into(),
                });
            }
            (None, None) => {
                return Err(Error::Value {
                    arg: "rate",
                    msg: "give the tracker a `rate` (Hz) or every chunk its `timestamps` (s).".into(),
                });
            }
            (None, Some(ts)) if ts.len() != m => {
                return Err(Error::Length { args: ("acc", "timestamps"), got: (m, ts.len()) });
            }
            _ => {}
        }
        for (arg, x) in [("gyr", gyr), ("acc", acc)] {
            if let Some(row) = x.iter().position(|r| r.iter().any(|v| v.is_infinite())) {
                return Err(Error::NonFinite { arg, row });
            }
        }
        if let Some(ts) = timestamps {
            check_times("timestamps", ts)?;
            // The intervals of the kept rows, as one call checks them.
            let mut last = self.last_raw;
            for (row, &x) in ts.iter().enumerate() {
                match last {
                    Some(l) if x <= l => {}
                    Some(l) if x - l > MAX_INTERVAL => {
                        return Err(Error::Value {
                            arg: "timestamps",
                            msg: format!(
                                "expected sample spacings of at most {MAX_INTERVAL:e} s (a unit error?), got an interval before row {row} of {:e}.",
                                x - l
                            ),
                        });
                    }
                    _ => last = Some(x),
                }
            }
        }
        for k in 0..m {
            let t = match timestamps {
                Some(ts) => {
                    let x = ts[k];
                    if let Some(l) = self.last_raw
                        && x <= l
                    {
                        self.counts[if x == l { 0 } else { 1 }] += 1;
                        self.rows.back_mut().expect("a kept row precedes a dropped one").dup += 1;
                        self.n_in += 1;
                        continue;
                    }
                    self.last_raw = Some(x);
                    x - *self.t0_raw.get_or_insert(x)
                }
                None => self.n as f64 / self.rate.unwrap_or(1.0),
            };
            let (g, a) = (gyr[k], acc[k]);
            let miss_g = g.iter().any(|v| v.is_nan());
            let miss_a = a.iter().any(|v| v.is_nan());
            let sat = saturated_row(&a, self.s.acc_range) || saturated_row(&g, self.s.gyr_range);
            self.rows.push_back(Row {
                t,
                g,
                a,
                miss_g,
                miss_a,
                sat,
                dup: 0,
                stat: f64::NAN,
                det: false,
                fin: false,
                mask: false,
                lapsed: false,
                half: 0,
                gf: Vector3::zeros(),
                af: Vector3::zeros(),
            });
            self.n += 1;
            self.n_in += 1;
        }
        let mut out = Chunk { first_row: self.emitted_in, ..Chunk::default() };
        crate::simd::dispatch(Advance { t: self, out: &mut out })?;
        Ok(out)
    }

    /// The end of the recording: emits every estimate left (windows shortened at the end as in
    /// one call). Errors as one call's: no finite gyroscope or accelerometer row at all, or a
    /// zero mean specific force over the initial window.
    pub fn finish(&mut self) -> Result<Chunk> {
        let mut out = Chunk { first_row: self.emitted_in, ..Chunk::default() };
        if self.n == 0 {
            return Err(Error::Value { arg: "acc", msg: "expected at least one sample, got none.".into() });
        }
        self.finished = true;
        crate::simd::dispatch(Advance { t: self, out: &mut out })?;
        Ok(out)
    }

    #[inline(always)]
    fn advance(&mut self, out: &mut Chunk) -> Result<()> {
        let (n, fin) = (self.n, self.finished);
        if self.dt.is_none() {
            if n > NOMINAL_WINDOW || (fin && n > 0) {
                let ts: Vec<f64> = self.rows.iter().take(NOMINAL_WINDOW + 1).map(|r| r.t).collect();
                self.dt = Some(nominal_period(&ts));
                self.sh = self.s.detector.stride_halves(nominal_period(&ts));
            } else {
                return Ok(());
            }
        }
        let dt = self.dt.unwrap_or(0.0);
        let d = self.s.detector.clone();
        let w = d.window_samples(dt);
        let (back, ahead) = ((w - 1) / 2, w / 2);
        let g = d.gravity;
        let mag = d.needs_magnitude();
        let adaptive = d.kind == DetectorKind::Adaptive;

        // 0. The adaptive threshold's half stride window at each row (from the rows up to it).
        let hl = d.max_stride_half(dt);
        while self.c_half < n {
            let k = self.c_half;
            let h = match self.sh.as_mut() {
                Some(sh) => sh.next(&self.rows[k - self.base].g),
                None => hl,
            };
            self.row_mut(k).half = h;
            self.c_half += 1;
        }

        // 1. The detector's statistic: the sliding sums of one call, step by step.
        while self.c_stat < n {
            let k = self.c_stat;
            if !fin && k + ahead >= n {
                break;
            }
            let (l, h) = (k.saturating_sub(back), (k + ahead).min(n - 1));
            if k.is_multiple_of(1024) {
                self.sums = Sums::default();
                for i in l..=h {
                    let r = &self.rows[i - self.base];
                    self.sums.add(&r.a, &r.g, g, 1.0, mag);
                }
            } else {
                for i in self.hi + 1..=h {
                    let r = &self.rows[i - self.base];
                    self.sums.add(&r.a, &r.g, g, 1.0, mag);
                }
                for i in self.lo..l {
                    let r = &self.rows[i - self.base];
                    self.sums.add(&r.a, &r.g, g, -1.0, mag);
                }
            }
            (self.lo, self.hi) = (l, h);
            let st = statistic(&self.sums, &d, g);
            self.row_mut(k).stat = st;
            self.c_stat += 1;
        }
        // 2. The threshold (the adaptive one: the lowest statistic over ±h, a monotonic queue).
        while self.c_thr < self.c_stat {
            let k = self.c_thr;
            let thr = if adaptive {
                let h = self.row(k).half;
                let need = k.saturating_add(h);
                let complete = fin && self.c_stat == n;
                if need >= self.c_stat && !complete {
                    break;
                }
                let (lo, top) = (k.saturating_sub(h), need.min(n - 1));
                while self.mq.next() <= top {
                    self.mq.push(self.rows[self.mq.next() - self.base].stat);
                }
                self.thr_lo = lo;
                adaptive_threshold(&d, self.mq.min(lo))
            } else {
                threshold(&d)
            };
            let r = self.row_mut(k);
            r.det = r.stat < thr;
            self.c_thr += 1;
        }
        // 3. Minimum zero-velocity duration, the mask used, the causal unaided flag.
        while self.c_run < self.c_thr {
            let k = self.c_run;
            let keep = if k < self.drop_until || !self.row(k).det {
                self.run_keep = false;
                false
            } else if d.min_duration <= 0.0 || self.run_keep {
                true
            } else {
                // The start of an undecided run: kept once it lasts min_duration.
                let t0 = self.row(k).t;
                let mut j = k;
                let mut long = false;
                while j < self.c_thr && self.row(j).det {
                    if self.row(j).t - t0 >= d.min_duration {
                        long = true;
                        break;
                    }
                    j += 1;
                }
                if long {
                    self.run_keep = true;
                    true
                } else if j < self.c_thr || (fin && j == n) {
                    self.drop_until = j;
                    false
                } else {
                    break;
                }
            };
            let max = self.s.max_unaided;
            let mut fs = self.false_start;
            let r = self.row_mut(k);
            r.fin = keep;
            r.mask = keep && !(r.miss_g || r.miss_a || r.sat);
            r.lapsed = if r.mask {
                fs = None;
                false
            } else {
                r.t - *fs.get_or_insert(r.t) > max
            };
            let m = r.mask;
            self.false_start = fs;
            self.rest_found |= m;
            self.c_run += 1;
        }
        // 4. Missing rows: linear in time between the nearest finite rows, held at the ends.
        self.fill(true)?;
        self.fill(false)?;
        // 5. The initial attitude.
        if self.fwd.is_none() {
            let q = match self.q_given {
                Some(q) => Some(q),
                None => self.initial()?,
            };
            match q {
                Some(q) => self.fwd = Some(Fwd::new(q, &self.s.eskf)),
                None => return Ok(()),
            }
        }
        // 6. The filter and the output.
        while self.c_out < self.c_run.min(self.c_fill_g).min(self.c_fill_a) {
            let k = self.c_out;
            if k + 1 >= n && !fin {
                break;
            }
            let es = &self.s.eskf;
            let r = &self.rows[k - self.base];
            let gap = k > 0 && r.t - self.rows[k - 1 - self.base].t > 5.0 * dt;
            let (x, sd) = match self.fwd.as_mut().expect("initialised") {
                Fwd::Nine(f) => {
                    let _ = f.step(&r.gf, &r.af, None, r.t, r.mask, r.lapsed, es);
                    (f.x, f.pos_sd())
                }
                Fwd::Fifteen(f) => {
                    let _ = f.step(&r.gf, &r.af, None, r.t, r.mask, r.lapsed, es);
                    (f.x, f.pos_sd())
                }
            };
            self.counts[2] += usize::from(r.miss_g || r.miss_a);
            self.counts[3] += usize::from(r.sat);
            self.counts[4] += usize::from(gap);
            let frame = self.s.frame;
            let (p, v, q) = (to_frame(frame, &x.p), to_frame(frame, &x.v), row(&frame.out(&x.q)));
            for _ in 0..=r.dup {
                out.pos.push(p);
                out.vel.push(v);
                out.quat.push(q);
                out.zupt.push(r.mask);
                out.stat.push(r.stat);
                out.pos_sd.push(sd);
                out.t.push(r.t);
                out.unaided.push(r.lapsed);
            }
            self.emitted_in += 1 + r.dup;
            self.c_out += 1;
        }
        // 7. Rows no stage needs any more.
        let mut need = self
            .lo
            .min(if adaptive { self.thr_lo } else { self.c_thr })
            .min(self.c_out.saturating_sub(1))
            .min(self.c_fill_g)
            .min(self.c_fill_a);
        for l in [self.last_g, self.last_a].into_iter().flatten() {
            need = need.min(l);
        }
        while self.base < need && !self.rows.is_empty() {
            self.rows.pop_front();
            self.base += 1;
        }
        Ok(())
    }

    /// Fills the missing rows of the gyroscope (`gyr`) or the accelerometer as far as known.
    fn fill(&mut self, gyr: bool) -> Result<()> {
        let (n, fin) = (self.n, self.finished);
        let miss = |r: &Row| if gyr { r.miss_g } else { r.miss_a };
        let raw = |r: &Row| Vector3::from(if gyr { r.g } else { r.a });
        let set = |r: &mut Row, v: Vector3<f64>| if gyr { r.gf = v } else { r.af = v };
        let (mut c, mut last) = if gyr { (self.c_fill_g, self.last_g) } else { (self.c_fill_a, self.last_a) };
        while c < n {
            if !miss(self.row(c)) {
                let v = raw(self.row(c));
                set(self.row_mut(c), v);
                last = Some(c);
                c += 1;
                continue;
            }
            let next = (c + 1..n).find(|&j| !miss(self.row(j)));
            match (last, next) {
                (None, Some(j)) => {
                    let v = raw(self.row(j));
                    for i in c..j {
                        set(self.row_mut(i), v);
                    }
                    c = j;
                }
                (Some(a), Some(j)) => {
                    let (ya, yb) = (raw(self.row(a)), raw(self.row(j)));
                    let (p, q) = (self.row(a).t, self.row(j).t);
                    for i in c..j {
                        let w = if q > p { (self.row(i).t - p) / (q - p) } else { 0.0 };
                        set(self.row_mut(i), ya + (yb - ya) * w);
                    }
                    c = j;
                }
                (Some(a), None) if fin => {
                    let v = raw(self.row(a));
                    for i in c..n {
                        set(self.row_mut(i), v);
                    }
                    c = n;
                }
                (None, None) if fin => {
                    return Err(Error::Value {
                        arg: if gyr { "gyr" } else { "acc" },
                        msg: "has no finite row (every row is missing).".into(),
                    });
                }
                _ => break,
            }
        }
        if gyr {
            (self.c_fill_g, self.last_g) = (c, last);
        } else {
            (self.c_fill_a, self.last_a) = (c, last);
        }
        Ok(())
    }

    /// The initial attitude once the first zero-velocity phase (up to `init_window` s of it) is
    /// known — or, at the end of a recording without any, over the first detector window.
    fn initial(&mut self) -> Result<Option<Quaternion<f64>>> {
        let (n, fin) = (self.n, self.finished);
        while self.init_scan < self.c_run && !self.row(self.init_scan).mask {
            self.init_scan += 1;
        }
        let upto = if self.init_scan < self.c_run {
            let s = self.init_scan;
            let t0 = self.row(s).t;
            let mut e = s;
            while e + 1 < self.c_run && self.row(e + 1).mask && self.row(e + 1).t - t0 <= self.s.init_window {
                e += 1;
            }
            if e + 1 >= self.c_run && !(fin && e + 1 == n) {
                return Ok(None);
            }
            (e + 2).min(n)
        } else if fin && self.c_run == n {
            n
        } else {
            return Ok(None);
        };
        if self.c_fill_a < upto.min(n) {
            return Ok(None);
        }
        // Nothing was dropped from the buffer before the initial attitude (base 0).
        let acc: Vec<Vector3<f64>> = self.rows.iter().take(upto).map(|r| r.af).collect();
        let mask: Vec<bool> = self.rows.iter().take(upto).map(|r| r.mask).collect();
        let t: Vec<f64> = self.rows.iter().take(upto).map(|r| r.t).collect();
        let w = self.s.detector.window_samples(self.dt.unwrap_or(0.0));
        // Without a stance, one call averages the first `w` of all n rows.
        initial_attitude(&acc, None, &mask, &t, self.s.init_window, w).map(Some)
    }

    /// The state as numbers (for pickling; the settings are not part of it).
    pub fn state(&self) -> Vec<f64> {
        let mut o = vec![VERSION];
        for u in [
            self.base,
            self.n_in,
            self.n,
            self.emitted_in,
            self.c_half,
            self.c_stat,
            self.c_thr,
            self.c_run,
            self.c_fill_g,
            self.c_fill_a,
            self.c_out,
            self.drop_until,
            self.init_scan,
            self.lo,
            self.hi,
            self.mq.next(),
            self.thr_lo,
        ] {
            o.push(u as f64);
        }
        for l in [self.last_g, self.last_a] {
            put_opt(&mut o, l.map(|x| x as f64));
        }
        for x in [self.t0_raw, self.last_raw, self.dt, self.false_start] {
            put_opt(&mut o, x);
        }
        let s = &self.sums;
        o.extend_from_slice(&[s.c, s.a[0], s.a[1], s.a[2], s.aa, s.ww, s.m]);
        for b in [self.run_keep, self.rest_found, self.finished] {
            o.push(f64::from(u8::from(b)));
        }
        o.extend(self.counts.iter().map(|&c| c as f64));
        match &self.sh {
            None => o.push(0.0),
            Some(sh) => {
                o.push(1.0);
                sh.pack(&mut o);
            }
        }
        match &self.fwd {
            None => o.push(0.0),
            Some(Fwd::Nine(f)) => pack_fwd(f, &mut o),
            Some(Fwd::Fifteen(f)) => pack_fwd(f, &mut o),
        }
        o.push(self.rows.len() as f64);
        for r in &self.rows {
            r.pack(&mut o);
        }
        o
    }

    /// Restores a state read with [`Tracker::state`] from a tracker of the same settings
    /// (checked for its layout and the order of its counters; the tracker is unchanged on error).
    pub fn set_state(&mut self, values: &[f64]) -> Result<()> {
        let mut r = Reader(values);
        let version = r.f()?;
        if version != VERSION {
            return Err(Error::Value {
                arg: "state",
                msg: format!(
                    "expected a state of layout {VERSION} (this imuflow), got {version}: a state of an older \
                     imuflow cannot be resumed (its stride window was fixed); start a new tracker."
                ),
            });
        }
        let mut t = self.clone();
        let mut u = [0usize; 17];
        for x in u.iter_mut() {
            *x = r.u()?;
        }
        [
            t.base,
            t.n_in,
            t.n,
            t.emitted_in,
            t.c_half,
            t.c_stat,
            t.c_thr,
            t.c_run,
            t.c_fill_g,
            t.c_fill_a,
            t.c_out,
            t.drop_until,
            t.init_scan,
            t.lo,
            t.hi,
            _,
            t.thr_lo,
        ] = u;
        let mq_next = u[15];
        t.last_g = r.opt_u()?;
        t.last_a = r.opt_u()?;
        t.t0_raw = r.opt()?;
        t.last_raw = r.opt()?;
        t.dt = r.opt()?;
        t.false_start = r.opt()?;
        let [c, a0, a1, a2, aa, ww, m] = r.arr::<7>()?;
        t.sums = Sums { c, a: [a0, a1, a2], aa, ww, m };
        t.run_keep = r.b()?;
        t.rest_found = r.b()?;
        t.finished = r.b()?;
        for c in t.counts.iter_mut() {
            *c = r.u()?;
        }
        let want = t.dt.and_then(|dt| self.s.detector.stride_halves(dt));
        t.sh = match (r.b()?, want) {
            (false, None) => None,
            (true, Some(mut sh)) => {
                sh.unpack(r.take(sh.packed_len())?).ok_or_else(|| bad_state("the stride period's state"))?;
                Some(sh)
            }
            _ => return Err(bad_state("the stride window's setting differs from the settings'")),
        };
        let nst = r.u()?;
        let es = self.s.eskf.clone();
        t.fwd = match (nst, es.bias.is_some()) {
            (0, _) => None,
            (9, false) => Some(Fwd::Nine(Box::new(unpack_fwd::<9>(&mut r, &es)?))),
            (15, true) => Some(Fwd::Fifteen(Box::new(unpack_fwd::<15>(&mut r, &es)?))),
            _ => return Err(bad_state("the filter's size differs from the settings'")),
        };
        let len = r.u()?;
        if r.0.len() != len * Row::LEN {
            return Err(bad_state("the rows' length"));
        }
        t.rows = (0..len).map(|_| Row::unpack(&mut r)).collect::<Result<_>>()?;
        let ordered = t.base + len == t.n
            && t.base <= t.c_out
            && t.c_out <= t.c_run
            && t.c_run <= t.c_thr
            && t.c_thr <= t.c_stat
            && t.c_stat <= t.c_half
            && t.c_half <= t.n
            && (t.c_half == 0 || t.dt.is_some())
            && t.thr_lo <= t.c_thr
            && (t.s.detector.kind != DetectorKind::Adaptive || t.base <= t.thr_lo)
            && t.c_out <= t.c_fill_g.min(t.c_fill_a)
            && t.c_fill_g.max(t.c_fill_a) <= t.n
            && t.lo <= t.hi
            && t.base <= t.lo
            && t.hi < t.n.max(1)
            && mq_next <= t.c_stat
            && t.emitted_in <= t.n_in
            && t.n <= t.n_in
            && (t.fwd.is_some() || t.base == 0)
            && [t.last_g, t.last_a].iter().flatten().all(|&l| l >= t.base && l < t.n);
        if !ordered {
            return Err(bad_state("its counters are out of order"));
        }
        // The sliding minimum's queue is rebuilt from the rows it covers (an exact minimum).
        t.mq = MinQueue::new(t.thr_lo.max(t.base));
        *self = t;
        Ok(())
    }
}

/// [`Tracker::advance`] compiled once per instruction set and chosen at run time, as
/// [`super::eskf::run`] runs the filter: the same numbers on every path (no fused multiply-add).
struct Advance<'a> {
    t: &'a mut Tracker,
    out: &'a mut Chunk,
}

impl crate::simd::Kernel for Advance<'_> {
    type Output = Result<()>;
    #[inline(always)]
    fn run<const FMA: bool>(self) -> Result<()> {
        self.t.advance(self.out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::position::track;

    fn walk(n: usize) -> (Vec<Vec3>, Vec<Vec3>) {
        gait(n, |_| 1.1)
    }

    /// A walking foot whose stride lasts `period(k)` s at sample `k`.
    fn gait(n: usize, period: impl Fn(usize) -> f64) -> (Vec<Vec3>, Vec<Vec3>) {
        let rate = 200.0;
        let mut gyr = Vec::with_capacity(n);
        let mut acc = Vec::with_capacity(n);
        let mut cycles = 0.0;
        for k in 0..n {
            cycles += 1.0 / (rate * period(k));
            let ph = cycles.fract();
            let swing = ph > 0.45;
            let s = if swing { (std::f64::consts::PI * (ph - 0.45) / 0.55).sin() } else { 0.0 };
            let jitter = ((k * 7919) % 101) as f64 * 1e-4;
            gyr.push([0.01 + jitter, 6.0 * s * s + jitter, 0.1 * s]);
            acc.push([8.0 * s * (2.0 * ph).cos() + jitter, 0.2 * s, 9.81 + 3.0 * s - jitter]);
        }
        (gyr, acc)
    }

    fn stream(tr: &mut Tracker, g: &[Vec3], a: &[Vec3], ts: Option<&[f64]>, cuts: &[usize]) -> Chunk {
        let mut all = Chunk::default();
        let start = tr.rows().1;
        let push = |c: Chunk, all: &mut Chunk| {
            assert_eq!(c.first_row, start + all.pos.len());
            all.pos.extend(c.pos);
            all.vel.extend(c.vel);
            all.quat.extend(c.quat);
            all.zupt.extend(c.zupt);
            all.stat.extend(c.stat);
            all.pos_sd.extend(c.pos_sd);
            all.t.extend(c.t);
            all.unaided.extend(c.unaided);
        };
        let mut s = 0;
        for &e in cuts.iter().chain(std::iter::once(&a.len())) {
            let c = tr.update(&g[s..e], &a[s..e], ts.map(|t| &t[s..e])).unwrap();
            push(c, &mut all);
            s = e;
        }
        let c = tr.finish().unwrap();
        push(c, &mut all);
        all
    }

    #[test]
    fn chunks_give_one_calls_causal_estimate_bit_for_bit() {
        let (mut g, mut a) = walk(3000);
        g[700] = [f64::NAN; 3];
        a[701][1] = f64::NAN;
        let s = TrackSettings { smooth: false, ..Default::default() };
        let one = track(&g, &a, None, Some(200.0), None, None, None, None, &s).unwrap();
        for cuts in [vec![], vec![1, 2, 3, 17, 1024, 1500], (7..3000).step_by(7).collect::<Vec<_>>()] {
            let mut tr = Tracker::new(&s, Some(200.0), None).unwrap();
            let c = stream(&mut tr, &g, &a, None, &cuts);
            assert_eq!(c.pos, one.pos);
            assert_eq!(c.vel, one.vel);
            assert_eq!(c.quat, one.quat);
            assert_eq!(c.zupt, one.zupt);
            assert_eq!(c.pos_sd, one.pos_sd);
            assert_eq!(c.t, one.t);
            let st: Vec<u64> = c.stat.iter().map(|x| x.to_bits()).collect();
            assert_eq!(st, one.stat.iter().map(|x| x.to_bits()).collect::<Vec<_>>());
        }
    }

    #[test]
    fn a_changing_stride_period_streams_bit_for_bit() {
        // Walking (1.1 s), a crawl-like 3.2 s stride from 25 s, walking again from 50 s: the
        // stride window widens and narrows while chunks are cut.
        let n = 15_000;
        let (g, a) = gait(n, |k| if (5000..10_000).contains(&k) { 3.2 } else { 1.1 });
        let d = crate::position::Detector { stride_periods: Some(1.0), ..Default::default() };
        let s = TrackSettings { smooth: false, detector: d.clone(), ..Default::default() };
        let one = track(&g, &a, None, Some(200.0), None, None, None, None, &s).unwrap();
        let det = crate::position::detect(&g, &a, &one.t, &d).unwrap();
        assert!((det.stride_window - 3.2).abs() <= 0.15, "{}", det.stride_window);
        let mut sh = d.stride_halves(0.005).unwrap();
        let halves: Vec<usize> = g.iter().map(|r| sh.next(r)).collect();
        assert_eq!((halves[4000], halves[14_999]), (150, 150), "{halves:?}");
        assert!((310..=330).contains(&halves[9000]), "{}", halves[9000]);
        let mut tr = Tracker::new(&s, Some(200.0), None).unwrap();
        assert_eq!(tr.delay(), None);
        let cuts: Vec<usize> = [1, 17, 4999, 5000, 5001, 6003, 7777, 9990, 10_000, 10_001, 12_345]
            .into_iter()
            .chain((13_000..14_000).step_by(97))
            .collect();
        let c = stream(&mut tr, &g, &a, None, &cuts);
        // Half the SHOE window (5 samples) and half the widest stride window (5 s: 500).
        assert_eq!(tr.delay(), Some(505.0 * 0.005));
        assert_eq!(c.pos, one.pos);
        assert_eq!(c.vel, one.vel);
        assert_eq!(c.zupt, one.zupt);
        assert_eq!(c.pos_sd, one.pos_sd);
        // Resumed from a state taken while the window widens.
        for at in [5200, 6100, 10_150] {
            let mut tr = Tracker::new(&s, Some(200.0), None).unwrap();
            let first = tr.update(&g[..at], &a[..at], None).unwrap();
            let mut resumed = Tracker::new(&s, Some(200.0), None).unwrap();
            resumed.set_state(&tr.state()).unwrap();
            let rest = stream(&mut resumed, &g[at..], &a[at..], None, &[at + 333 - at]);
            let mut pos = first.pos.clone();
            pos.extend(rest.pos.iter().copied());
            assert_eq!(pos, one.pos, "{at}");
        }
        // A state of another stride setting is refused.
        let fixed = TrackSettings {
            smooth: false,
            detector: crate::position::Detector { stride_periods: None, ..Default::default() },
            ..Default::default()
        };
        let mut tr = Tracker::new(&s, Some(200.0), None).unwrap();
        tr.update(&g[..3000], &a[..3000], None).unwrap();
        assert!(Tracker::new(&fixed, Some(200.0), None).unwrap().set_state(&tr.state()).is_err());
        let mut old = tr.state();
        old[0] = 1.0;
        let e = Tracker::new(&s, Some(200.0), None).unwrap().set_state(&old).unwrap_err();
        assert!(e.to_string().contains("older"), "{e}");
    }

    #[test]
    fn state_round_trip_resumes_exactly() {
        let (g, a) = walk(2000);
        let ts: Vec<f64> = (0..2000).map(|k| 10.0 + k as f64 * 0.005).collect();
        let s = TrackSettings {
            smooth: false,
            detector: crate::position::Detector { min_duration: 0.05, ..Default::default() },
            ..Default::default()
        };
        let mut one = Tracker::new(&s, None, None).unwrap();
        let whole = stream(&mut one, &g, &a, Some(&ts), &[]);
        let mut tr = Tracker::new(&s, None, None).unwrap();
        let first = tr.update(&g[..1234], &a[..1234], Some(&ts[..1234])).unwrap();
        let mut resumed = Tracker::new(&s, None, None).unwrap();
        resumed.set_state(&tr.state()).unwrap();
        let rest = stream(&mut resumed, &g[1234..], &a[1234..], Some(&ts[1234..]), &[]);
        let mut pos = first.pos.clone();
        pos.extend(rest.pos.iter().copied());
        assert_eq!(pos, whole.pos);
        assert!(resumed.set_state(&[1.0, 2.0]).is_err());
    }
}
