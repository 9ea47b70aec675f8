//! The pedestrian-tracking pipeline: timestamps repaired (see [`super::time`]), missing rows
//! filled, zero-velocity detection ([`super::zupt`]), initial attitude from gravity (and the
//! field) over the first zero-velocity phase ([`crate::orientation`]), then the error-state
//! filter with zero-velocity updates and, offline, the RTS smoother ([`super::eskf`]) — or the
//! per-period linear de-drift ([`super::dedrift`]) on the forward filter's attitude — and the
//! stride table ([`super::strides`]). Works in ENU; outputs are converted to the asked frame.

use super::eskf::{self, EskfSettings, Inputs};
use super::strides::{Stride, strides};
use super::time::{repair_timestamps, times};
use super::zupt::{Detector, detect_checked, nominal_period};
use super::{dedrift, fill_missing, timing};
use crate::error::{Error, Result, check_magnitude, check_q0};
use crate::orientation::{Frame, from_accel_mag_enu, tilt_quat};
use crate::rotation::quaternion::{Quat, Vec3, quat, rotate_vec, row};
use nalgebra::{Quaternion, Vector3};

/// How velocity drift is controlled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Error-state Kalman filter with zero-velocity updates (and the RTS smoother if asked).
    Eskf,
    /// Per-period linear velocity de-drift on the forward filter's attitude (x-io).
    Dedrift,
}

impl Method {
    /// `"eskf"` or `"dedrift"`.
    pub fn parse(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "eskf" => Ok(Self::Eskf),
            "dedrift" => Ok(Self::Dedrift),
            _ => Err(Error::Value {
                arg: "method",
                msg: format!("expected \"eskf\" or \"dedrift\", got {s:?}."),
            }),
        }
    }
}

/// The gyroscope-versus-accelerometer timing correction of [`TrackSettings::time_offset`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TimeOffset {
    /// Estimated per recording from its own zero-velocity updates ([`super::timing::estimate`]).
    Auto,
    /// A known offset, s (positive: the gyroscope lags the accelerometer, so it is read later).
    Seconds(f64),
}

impl TimeOffset {
    /// `"auto"` (a number is [`TimeOffset::Seconds`]).
    pub fn parse(s: &str) -> Result<Self> {
        if s.eq_ignore_ascii_case("auto") {
            Ok(Self::Auto)
        } else {
            Err(Error::Value {
                arg: "time_offset",
                msg: format!("expected \"auto\", seconds or None, got {s:?}."),
            })
        }
    }
}

/// Pipeline settings.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackSettings {
    /// Zero-velocity detector.
    pub detector: Detector,
    /// Filter settings.
    pub eskf: EskfSettings,
    /// Drift control.
    pub method: Method,
    /// Run the RTS smoother (offline; `Method::Eskf` only).
    pub smooth: bool,
    /// Output frame.
    pub frame: Frame,
    /// Accelerometer range, m/s²: samples at or beyond it are saturated (never zero velocity).
    pub acc_range: Option<f64>,
    /// Gyroscope range, rad/s (as `acc_range`).
    pub gyr_range: Option<f64>,
    /// Longest initial-attitude window, s (from the start of the first zero-velocity phase).
    pub init_window: f64,
    /// Longest time without a zero-velocity sample that a moving foot can show, s (default 2:
    /// a slow stride lasts 1.5 s, its swing under 1 s). Longer runs are flagged
    /// ([`Track::unaided`]) and, from this time on, get the velocity pseudo-measurement of
    /// [`EskfSettings::unaided_noise`].
    pub max_unaided: f64,
    /// Gyroscope timing correction (`None`: the rows are taken as simultaneous). The gyroscope
    /// is resampled at `t + offset` before the filter; the detector and the initial attitude
    /// see the recorded rows. Offline only: the [`super::Tracker`] takes `None`.
    pub time_offset: Option<TimeOffset>,
}

impl Default for TrackSettings {
    fn default() -> Self {
        TrackSettings {
            detector: Detector::default(),
            eskf: EskfSettings::default(),
            method: Method::Eskf,
            smooth: true,
            frame: Frame::Enu,
            acc_range: None,
            gyr_range: None,
            init_window: 1.0,
            max_unaided: 2.0,
            time_offset: None,
        }
    }
}

/// The result of [`track`], one row per input row.
#[derive(Clone, Debug)]
pub struct Track {
    /// Position, m (starts at the origin).
    pub pos: Vec<Vec3>,
    /// Velocity, m/s.
    pub vel: Vec<Vec3>,
    /// Orientation, sensor → frame.
    pub quat: Vec<Quat>,
    /// Zero-velocity samples used.
    pub zupt: Vec<bool>,
    /// The detector's statistic.
    pub stat: Vec<f64>,
    /// Forward-filter position standard deviation, m.
    pub pos_sd: Vec<Vec3>,
    /// Strides (sample indices of the input rows).
    pub strides: Vec<Stride>,
    /// Sample times used, s (input rows; repeated rows share the time of their kept row).
    pub t: Vec<f64>,
    /// Rows dropped because their timestamp repeated or went back: (repeated, backwards).
    pub dropped: (usize, usize),
    /// Rows with a missing (NaN) gyroscope or accelerometer value.
    pub missing: usize,
    /// Saturated rows.
    pub saturated: usize,
    /// Sample intervals longer than 5 median intervals.
    pub gaps: usize,
    /// Whether any zero-velocity sample was found.
    pub rest_found: bool,
    /// Samples of a run without zero-velocity samples longer than `max_unaided`: the position
    /// there is not aided by stance (bounded by the pseudo-measurement only).
    pub unaided: Vec<bool>,
    /// The gyroscope timing offset applied, s (0 without `time_offset`).
    pub time_offset: f64,
    /// With `TimeOffset::Auto`: the estimate's standard deviation, s ([`timing::Offset::sd`]);
    /// `None` when not estimated.
    pub time_offset_sd: Option<f64>,
    /// The adaptive detector's stride window, s ([`super::zupt::Detection::stride_window`]).
    pub stride_window: f64,
}

/// Runs of `false` in `mask` lasting more than `max` s: `(flag over the whole run, causal flag
/// from `max` s into the run on)`.
pub fn unaided(mask: &[bool], t: &[f64], max: f64) -> (Vec<bool>, Vec<bool>) {
    let n = mask.len();
    let (mut whole, mut causal) = (vec![false; n], vec![false; n]);
    let mut k = 0;
    while k < n {
        if mask[k] {
            k += 1;
            continue;
        }
        let s = k;
        while k < n && !mask[k] {
            causal[k] = t[k] - t[s] > max;
            k += 1;
        }
        if causal[k - 1] {
            whole[s..k].iter_mut().for_each(|u| *u = true);
        }
    }
    (whole, causal)
}

/// Checks a sensor range (`None`, or positive and finite).
pub(crate) fn check_range(range: Option<f64>, arg: &'static str) -> Result<()> {
    match range {
        Some(r) if !(r.is_finite() && r > 0.0) => {
            Err(Error::Value { arg, msg: format!("expected a positive finite range, got {r}.") })
        }
        _ => Ok(()),
    }
}

/// Whether a row is at or beyond the sensor range (a checked one).
#[inline]
pub(crate) fn saturated_row(v: &Vec3, range: Option<f64>) -> bool {
    range.is_some_and(|r| v.iter().any(|c| c.abs() >= r * (1.0 - 1e-9)))
}

fn saturated(x: &[Vec3], range: Option<f64>, arg: &'static str) -> Result<Vec<bool>> {
    check_range(range, arg)?;
    Ok(x.iter().map(|v| saturated_row(v, range)).collect())
}

/// A global-frame (ENU) vector in the output frame.
#[inline]
pub(crate) fn to_frame(frame: Frame, v: &Vector3<f64>) -> Vec3 {
    match frame {
        Frame::Enu => [v.x, v.y, v.z],
        Frame::Ned => [v.y, v.x, -v.z],
        Frame::Nwu => [v.y, -v.x, v.z],
    }
}

/// Checks the settings every tracker shares (the detector's, the filter's and the times).
pub(crate) fn check_settings(s: &TrackSettings) -> Result<()> {
    s.detector.check()?;
    s.eskf.check()?;
    if !(s.max_unaided.is_finite() && s.max_unaided > 0.0) {
        return Err(Error::Value {
            arg: "max_unaided",
            msg: format!("expected a positive number of seconds, got {}.", s.max_unaided),
        });
    }
    if !(s.init_window.is_finite() && s.init_window > 0.0) {
        return Err(Error::Value {
            arg: "init_window",
            msg: format!("expected a positive number of seconds, got {}.", s.init_window),
        });
    }
    if let Some(TimeOffset::Seconds(x)) = s.time_offset
        && !x.is_finite()
    {
        return Err(Error::Value {
            arg: "time_offset",
            msg: format!("expected \"auto\" or finite seconds, got {x}."),
        });
    }
    check_range(s.acc_range, "acc_range")?;
    check_range(s.gyr_range, "gyr_range")
}

fn quat_norm(r: &Quat) -> f64 {
    quat(r).norm()
}

fn quat_of_row(r: &Quat) -> Quaternion<f64> {
    quat(r)
}

fn pick<T: Copy>(x: &[T], idx: &[usize]) -> Vec<T> {
    idx.iter().map(|&k| x[k]).collect()
}

/// Tracks a foot-mounted (or any intermittently still) IMU: `gyr` rad/s, `acc` m/s², optional
/// `mag` (any unit), sampled at `rate` Hz or at `timestamps` s (repeated or backward timestamps
/// are dropped: see [`super::time`]). `zupt` replaces the detector's mask; `q0` the initial
/// orientation (sensor → `settings.frame`); `orientation`, with `Method::Dedrift`, an orientation series
/// (sensor → `settings.frame`, e.g. from an orientation filter) to use instead of the filter's.
pub fn track(
    gyr: &[Vec3],
    acc: &[Vec3],
    mag: Option<&[Vec3]>,
    rate: Option<f64>,
    timestamps: Option<&[f64]>,
    zupt: Option<&[bool]>,
    q0: Option<Quat>,
    orientation: Option<&[Quat]>,
    s: &TrackSettings,
) -> Result<Track> {
    check_settings(s)?;
    let n = acc.len();
    if gyr.len() != n {
        return Err(Error::Length { args: ("gyr", "acc"), got: (gyr.len(), n) });
    }
    if let Some(m) = mag
        && m.len() != n
    {
        return Err(Error::Length { args: ("mag", "acc"), got: (m.len(), n) });
    }
    if let Some(z) = zupt
        && z.len() != n
    {
        return Err(Error::Length { args: ("zupt", "acc"), got: (z.len(), n) });
    }
    if n == 0 {
        return Err(Error::Value { arg: "acc", msg: "expected at least one sample, got none.".into() });
    }
    check_magnitude("gyr", gyr)?;
    check_magnitude("acc", acc)?;
    if let Some(q) = orientation {
        if s.method != Method::Dedrift {
            return Err(Error::Value {
                arg: "quat",
                msg:
                    "an orientation series is used by method \"dedrift\" only (the filter estimates its own)."
                        .into(),
            });
        }
        if q.len() != n {
            return Err(Error::Length { args: ("quat", "acc"), got: (q.len(), n) });
        }
        if let Some(row) = q.iter().position(|r| !r.iter().all(|v| v.is_finite()) || quat_norm(r) == 0.0) {
            return Err(Error::ZeroNorm { arg: "quat", row });
        }
    }
    // Timestamps: the repair policy, then everything runs on the kept rows.
    let (kept, source, dropped) = match (rate, timestamps) {
        (None, Some(ts)) => {
            if ts.len() != n {
                return Err(Error::Length { args: ("acc", "timestamps"), got: (n, ts.len()) });
            }
            let r = repair_timestamps(ts)?;
            (Some(r.kept), r.source, (r.repeated, r.backwards))
        }
        _ => (None, (0..n).collect(), (0, 0)),
    };
    let sub = |x: &[Vec3]| kept.as_ref().map(|k| pick(x, k));
    let (g_k, a_k, m_k) = (sub(gyr), sub(acc), mag.and_then(sub));
    let gyr_u = g_k.as_deref().unwrap_or(gyr);
    let acc_u = a_k.as_deref().unwrap_or(acc);
    let mag_u = m_k.as_deref().or(mag);
    let ts_u = kept.as_ref().map(|k| pick(timestamps.unwrap_or(&[]), k));
    let t = times(rate, ts_u.as_deref().or(timestamps), acc_u.len())?;
    let m = acc_u.len();

    let (gf, gmiss) = fill_missing(gyr_u, &t, "gyr")?;
    let (af, amiss) = fill_missing(acc_u, &t, "acc")?;
    if let Some(mg) = mag_u
        && let Some(row) = mg.iter().position(|r| r.iter().any(|v| v.is_infinite()))
    {
        return Err(Error::NonFinite { arg: "mag", row });
    }
    let sat_a = saturated(acc_u, s.acc_range, "acc_range")?;
    let sat_g = saturated(gyr_u, s.gyr_range, "gyr_range")?;
    // Checked above: the settings, the lengths, infinities (`fill_missing`) and magnitudes.
    let det = detect_checked(gyr_u, acc_u, &t, &s.detector);
    let mut mask = match (zupt, &kept) {
        (Some(z), Some(k)) => pick(z, k),
        (Some(z), None) => z.to_vec(),
        (None, _) => det.mask.clone(),
    };
    for k in 0..m {
        mask[k] &= !(sat_a[k] | sat_g[k] | gmiss[k] | amiss[k]);
    }
    let rest_found = mask.iter().any(|&z| z);

    // Initial attitude: mean specific force (and field) over the first zero-velocity phase.
    let q0 = match q0 {
        Some(q) => {
            check_q0(&q)?;
            let u = quat(&q);
            s.frame.to_enu(&(u / u.norm()))
        }
        None => initial_attitude(&af, mag_u, &mask, &t, s.init_window, det.window)?,
    };
    let (flag, lapsed) = unaided(&mask, &t, s.max_unaided);
    let dt = nominal_period(&t);
    let inp = Inputs { gyr: &gf, acc: &af, mag: mag_u, t: &t, zupt: &mask, unaided: &lapsed };
    let (shift, shift_sd) = match s.time_offset {
        None => (0.0, None),
        Some(TimeOffset::Seconds(x)) => (x / dt, None),
        Some(TimeOffset::Auto) => {
            let o = timing::estimate(&inp, q0, &s.eskf)?;
            (o.samples, o.sd)
        }
    };
    let gs;
    let inp = if shift == 0.0 {
        inp
    } else {
        gs = timing::shift_rows(&gf, shift);
        Inputs { gyr: &gs, ..inp }
    };
    let smooth = s.smooth && s.method == Method::Eskf;
    let gaps = t.windows(2).filter(|w| w[1] - w[0] > 5.0 * dt).count();
    let conv = |v: &Vector3<f64>| to_frame(s.frame, v);
    let (pos, vel, quat, zupt, stat, pos_sd, st, t_out, unaided);
    if kept.is_none() && s.method == Method::Eskf && !smooth {
        // Every row kept, forward filter only: its states go straight into the outputs, with no
        // vector of states and no copies (fresh pages, more than arithmetic, set this path's
        // time: docs/position.md, Speed).
        let (mut p, mut v, mut q, mut sd) =
            (Vec::with_capacity(m), Vec::with_capacity(m), Vec::with_capacity(m), Vec::with_capacity(m));
        // The strides take ENU positions: the output's own in that frame.
        let enu = s.frame == Frame::Enu;
        let mut pos_enu: Vec<Vector3<f64>> = Vec::with_capacity(if enu { 0 } else { m });
        eskf::run_each(&inp, q0, &s.eskf, |x, d| {
            p.push(conv(&x.p));
            v.push(conv(&x.v));
            q.push(row(&s.frame.out(&x.q)));
            sd.push(d);
            if !enu {
                pos_enu.push(x.p);
            }
        })?;
        st = if enu { strides(&p, &mask, &t) } else { strides(&pos_enu, &mask, &t) };
        (pos, vel, quat, zupt, stat, pos_sd, unaided) = (p, v, q, mask, det.stat, sd, flag);
        t_out = t;
    } else {
        let out = eskf::run(&inp, q0, &s.eskf, smooth)?;
        let mut states = out.states;
        if s.method == Method::Dedrift {
            let up = Vector3::new(0.0, 0.0, s.eskf.gravity);
            if let Some(qs) = orientation {
                let qk = kept.as_ref().map(|k| pick(qs, k));
                for (x, q) in states.iter_mut().zip(qk.as_deref().unwrap_or(qs)) {
                    let u = quat_of_row(q);
                    x.q = s.frame.to_enu(&(u / u.norm()));
                }
            }
            let a: Vec<Vector3<f64>> =
                states.iter().zip(&af).map(|(x, f)| rotate_vec(&x.q, f) - up).collect();
            let (v, p) = dedrift::dedrift(&a, &mask, &t);
            for (k, x) in states.iter_mut().enumerate() {
                x.v = v[k];
                x.p = p[k];
            }
        }
        let pos_enu: Vec<Vector3<f64>> = states.iter().map(|x| x.p).collect();
        let st_kept = strides(&pos_enu, &mask, &t);
        // One output row per input row: a dropped row takes the estimate of its kept row.
        let idx: Vec<usize> = match &kept {
            Some(_) => {
                let mut pos_of = vec![0usize; n];
                let mut j = 0;
                for (i, &src) in source.iter().enumerate() {
                    if src == i {
                        pos_of[i] = j;
                        j += 1;
                    } else {
                        pos_of[i] = pos_of[src];
                    }
                }
                pos_of
            }
            None => (0..n).collect(),
        };
        let kept_row = |j: usize| kept.as_ref().map_or(j, |k| k[j]);
        // Every row kept: the kept rows' vectors are the outputs (no copy through `idx`).
        let remap = kept.as_ref().map(|_| idx.as_slice());
        pos = idx.iter().map(|&j| conv(&states[j].p)).collect();
        vel = idx.iter().map(|&j| conv(&states[j].v)).collect();
        quat = idx.iter().map(|&j| row(&s.frame.out(&states[j].q))).collect();
        zupt = per_input(mask, remap);
        stat = per_input(det.stat, remap);
        pos_sd = per_input(out.pos_sd, remap);
        st = st_kept
            .into_iter()
            .map(|mut x| {
                x.start = kept_row(x.start);
                x.end = kept_row(x.end);
                x
            })
            .collect();
        t_out = per_input(t, remap);
        unaided = per_input(flag, remap);
    }
    Ok(Track {
        pos,
        vel,
        quat,
        zupt,
        stat,
        pos_sd,
        strides: st,
        t: t_out,
        dropped,
        missing: gmiss.iter().zip(&amiss).filter(|(a, b)| **a || **b).count(),
        saturated: sat_a.iter().zip(&sat_g).filter(|(a, b)| **a || **b).count(),
        gaps,
        rest_found,
        unaided,
        time_offset: shift * dt,
        time_offset_sd: shift_sd.map(|v| v * dt),
        stride_window: det.stride_window,
    })
}

/// A kept-rows vector with one row per input row: `v` itself when no row was dropped (`idx`
/// `None`), else row `idx[i]` for input row `i` (a dropped row takes its kept row's).
fn per_input<T: Copy>(v: Vec<T>, idx: Option<&[usize]>) -> Vec<T> {
    match idx {
        None => v,
        Some(idx) => idx.iter().map(|&j| v[j]).collect(),
    }
}

/// One recording for [`track_many`]: `gyr` rad/s, `acc` m/s², optional `mag`, and `rate` Hz or
/// `timestamps` s.
#[derive(Clone, Copy, Debug)]
pub struct Recording<'a> {
    /// Angular rate rows, rad/s.
    pub gyr: &'a [Vec3],
    /// Specific force rows, m/s².
    pub acc: &'a [Vec3],
    /// Magnetometer rows (any unit).
    pub mag: Option<&'a [Vec3]>,
    /// Sampling rate, Hz.
    pub rate: Option<f64>,
    /// Sample times, s.
    pub timestamps: Option<&'a [f64]>,
}

/// [`track`] of each recording with the same settings, on the shared thread pool
/// ([`crate::batch::each`]): results in order, each exactly its own call's, a bad recording's
/// error in its place.
pub fn track_many(recordings: &[Recording<'_>], s: &TrackSettings) -> Vec<Result<Track>> {
    crate::batch::each(recordings, |r| track(r.gyr, r.acc, r.mag, r.rate, r.timestamps, None, None, None, s))
}

/// Orientation (sensor → ENU) from the mean specific force (and field) over the first
/// zero-velocity phase, at most `window` s of it; without any, over the first `w` samples.
pub fn initial_attitude(
    acc: &[Vector3<f64>],
    mag: Option<&[Vec3]>,
    mask: &[bool],
    t: &[f64],
    window: f64,
    w: usize,
) -> Result<Quaternion<f64>> {
    let n = acc.len();
    let (s, e) = match mask.iter().position(|&z| z) {
        Some(s) => {
            let mut e = s;
            while e + 1 < n && mask[e + 1] && t[e + 1] - t[s] <= window {
                e += 1;
            }
            (s, e)
        }
        None => (0, w.clamp(1, n) - 1),
    };
    let a: Vector3<f64> = acc[s..=e].iter().sum::<Vector3<f64>>() / (e + 1 - s) as f64;
    if a.norm() == 0.0 {
        return Err(Error::ZeroNorm { arg: "acc", row: s });
    }
    if let Some(m) = mag {
        let rows: Vec<&Vec3> = m[s..=e].iter().filter(|r| r.iter().all(|v| v.is_finite())).collect();
        if !rows.is_empty() {
            let mm =
                rows.iter().fold(Vector3::zeros(), |acc, r| acc + Vector3::from(**r)) / rows.len() as f64;
            let q = from_accel_mag_enu(&a, &mm);
            if q.coords.iter().all(|v| v.is_finite()) {
                return Ok(q);
            }
        }
    }
    Ok(tilt_quat(&a))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unaided_flags_whole_long_runs_and_causally_from_max_on() {
        let t: Vec<f64> = (0..40).map(|k| k as f64 * 0.1).collect();
        let mut mask = vec![true; 40];
        mask[5..10].iter_mut().for_each(|z| *z = false); // 0.4 s: short
        mask[15..38].iter_mut().for_each(|z| *z = false); // 2.2 s: long
        let (whole, causal) = unaided(&mask, &t, 1.0);
        assert!(!whole[..15].iter().any(|&u| u) && whole[15..38].iter().all(|&u| u));
        assert!(!whole[38..].iter().any(|&u| u));
        // causal: from more than 1 s after the run's first sample on
        assert!(!causal[..26].iter().any(|&u| u) && causal[26..38].iter().all(|&u| u));
    }

    #[test]
    fn track_many_is_each_own_call() {
        let n = 600;
        let acc: Vec<Vec3> = (0..n).map(|k| [0.1 * (k as f64 * 0.05).sin(), 0.0, 9.81]).collect();
        let gyr: Vec<Vec3> = (0..n).map(|k| [0.0, 0.5 * (k as f64 * 0.03).cos(), 0.0]).collect();
        let bad = vec![[f64::INFINITY; 3]; n];
        let s = TrackSettings { smooth: false, ..Default::default() };
        let r = Recording { gyr: &gyr, acc: &acc, mag: None, rate: Some(100.0), timestamps: None };
        let out = track_many(&[r, Recording { gyr: &bad, ..r }, r], &s);
        let one = track(&gyr, &acc, None, Some(100.0), None, None, None, None, &s).unwrap();
        assert!(out[1].is_err());
        for o in [&out[0], &out[2]] {
            assert_eq!(o.as_ref().unwrap().pos, one.pos);
        }
    }
}
