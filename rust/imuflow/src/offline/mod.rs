//! The offline (non-causal) orientation estimator: a recording known as a whole, processed
//! forwards and backwards in time. An estimator of its own (as vqf's `offlineVQF`), not a mode
//! of the causal filters.
//!
//! 1. A causal *detector* filter ([`Detector`]: the complementary or the Kalman filter, with its
//!    own settings) runs forwards and backwards in time; a sample is at rest, or its field
//!    disturbed, when either pass says so (each detects a change only some time after it
//!    happens, in its own direction of time).
//! 2. The gyroscope bias is the mean reading of each rest phase (trimmed by `rest_margin`, at
//!    least `rest_min` long), interpolated linearly in time between them and held beyond the
//!    first and last. Without any rest phase it is the average of forward and backward
//!    Kalman-filter estimates; with a magnetometer that average starts a fit of one constant to
//!    the whole recording ([`drift`]), which keeps gravity's and the undisturbed field's
//!    directions fixed in the frame the corrected gyroscope integrates into.
//! 3. The orientation from the bias-corrected gyroscope, the smoothed specific force (tilt) and
//!    the smoothed field direction (heading) ([`orientation`], with the zero-phase kernels of
//!    [`smooth`]). In 6D the heading is free; it starts at `q0`'s when one is given.
//!
//! As the complementary filter (seed eq. 15) splits the spectrum between the gyroscope and the
//! references, this splits it with a two-sided kernel: no lag, and no transient at the ends.

pub mod drift;
pub mod orientation;
pub mod smooth;

pub(crate) use orientation::interpolate;
pub use orientation::{Recording, Smoothing};

use crate::error::{Error, Result};
use crate::filters::settings::{Settings, non_negative, positive};
use crate::filters::{
    Chunk, Complementary, Dt, Filter, Job, Kalman, MAG_REJECTED, MAX_READING, Output, REST, Samples,
    TimeBase, run,
};
use crate::orientation::Frame;
use crate::rotation::quaternion::{Vec3, quat, row};
use nalgebra::Quaternion;

crate::settings! {
    /// Settings of the [`Offline`] estimator; times in seconds.
    OfflineSettings {
        /// Time constant of each of the `order` two-sided exponential smoothers of the specific
        /// force in the almost-inertial frame (s), default 1.5.
        tau_acc: f64 = 1.5, positive;
        /// The same for the heading disagreement angle (s), default 9: with the bias known from
        /// the rest phases, the integrated gyroscope holds the heading well over tens of seconds.
        tau_mag: f64 = 9.0, positive;
        /// Passes of the two-sided exponential kernel, 1 to 3 (default 2: a smooth bell-shaped kernel).
        order: usize = 2, |v: &usize| if (1..=3).contains(v) { Ok(()) } else { Err("1, 2 or 3") };
        /// 1 (default): local linear regression, which follows a trend (a residual bias) to the
        /// ends of the recording and across gaps; 0: the weighted mean.
        degree: usize = 1, |v: &usize| if *v <= 1 { Ok(()) } else { Err("0 or 1") };
        /// Time trimmed from both ends of each rest phase before its mean gyroscope reading is
        /// taken as the bias (s), default 0.3.
        rest_margin: f64 = 0.3, non_negative;
        /// Shortest rest phase (after trimming) used for the bias (s), default 0.5.
        rest_min: f64 = 0.5, non_negative;
        /// Weight, relative to an undisturbed reading, of a magnetometer reading that either pass
        /// flagged as disturbed, default 1e-4 (such readings count only when there is nothing
        /// else within many time constants).
        disturbed_weight: f64 = 1e-4, non_negative;
        /// Reweighting iterations of the heading, 0 to 100 (default 4; 0 trusts the flags alone).
        robust_iter: usize = 4, |v: &usize| if *v <= 100 { Ok(()) } else { Err("at most 100") };
        /// Scale of the Cauchy weights `1/(1 + (r/σ)²)` on each reading's disagreement `r` with
        /// the smoothed heading (rad), default 0.03 ≈ 1.7°.
        robust_sigma: f64 = 0.03, positive;
    }
}

/// Windows (s) and Gauss–Newton steps of the drift fit.
const DRIFT: drift::DriftFit = drift::DriftFit { window: 20.0, iterations: 2 };

/// The causal filter whose passes detect rest and magnetic disturbances.
#[derive(Clone, Debug)]
// One detector per estimator, built once: the Kalman filter's larger state is not worth a box.
#[allow(clippy::large_enum_variant)]
pub enum Detector {
    /// [`Complementary`], with its settings (the default, with default settings).
    Complementary(Complementary),
    /// [`Kalman`], with its settings; its bias estimates also start the drift fit.
    Kalman(Kalman),
}

impl Default for Detector {
    fn default() -> Self {
        Detector::Complementary(Complementary::default())
    }
}

impl Detector {
    /// A run of a fresh copy (the detector's settings, initial state).
    fn run(&self, job: &Job<'_>, frame: Frame) -> Result<Output> {
        match self {
            Detector::Complementary(f) => {
                run(&mut Complementary::with_settings(f.settings().clone())?, job, frame)
            }
            Detector::Kalman(f) => run(&mut Kalman::with_settings(f.settings().clone())?, job, frame),
        }
    }
}

/// The offline estimator (see the module docs).
#[derive(Clone, Debug, Default)]
pub struct Offline {
    settings: OfflineSettings,
    detector: Detector,
}

/// Rows that are finite and not all zero.
fn usable(rows: &[Vec3]) -> Vec<bool> {
    // Beyond MAX_READING a reading overflows once rotated: it gives no direction (like NaN).
    rows.iter().map(|r| r.iter().all(|x| x.abs() <= MAX_READING) && r.iter().any(|&x| x != 0.0)).collect()
}

/// `numpy.interp`: `y`, known at the increasing abscissas `xk`, at each of `x` (held beyond the
/// ends). `xk` must not be empty.
fn interp(xk: &[f64], y: &[Vec3], x: &[f64]) -> Vec<Vec3> {
    let mut j = 0;
    x.iter()
        .map(|&t| {
            while j + 1 < xk.len() && xk[j + 1] <= t {
                j += 1;
            }
            if t <= xk[0] {
                y[0]
            } else if j + 1 == xk.len() {
                y[j]
            } else {
                let w = (t - xk[j]) / (xk[j + 1] - xk[j]);
                std::array::from_fn(|c| y[j][c] + (y[j + 1][c] - y[j][c]) * w)
            }
        })
        .collect()
}

/// `[start, end)` of the runs of `true`.
fn runs(mask: &[bool]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (i, &m) in mask.iter().chain([&false]).enumerate() {
        match (m, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                out.push((s, i));
                start = None;
            }
            _ => {}
        }
    }
    out
}

fn mean3(rows: impl Iterator<Item = Vec3>) -> Option<Vec3> {
    let (mut s, mut k) = ([0.0; 3], 0usize);
    for r in rows {
        for c in 0..3 {
            s[c] += r[c];
        }
        k += 1;
    }
    (k > 0).then(|| s.map(|x| x / k as f64))
}

impl Offline {
    /// An estimator with the given smoothing settings and detector, both checked.
    pub fn new(settings: OfflineSettings, detector: Detector) -> Result<Self> {
        settings.validate()?;
        match &detector {
            Detector::Complementary(f) => f.settings().validate()?,
            Detector::Kalman(f) => f.settings().validate()?,
        }
        Ok(Offline { settings, detector })
    }

    /// The smoothing settings.
    pub fn settings(&self) -> &OfflineSettings {
        &self.settings
    }

    /// Replaces the smoothing settings after checking them.
    pub fn set_settings(&mut self, settings: OfflineSettings) -> Result<()> {
        settings.validate()?;
        self.settings = settings;
        Ok(())
    }

    /// The detector.
    pub fn detector(&self) -> &Detector {
        &self.detector
    }

    /// [`Offline::estimate`] of samples with any spacing, with the gap flags.
    pub fn run(&self, s: &Samples<'_>, frame: Frame) -> Result<Chunk> {
        let timed = TimeBase::default().next(s.gyr.len(), s.spacing)?;
        let out = self.estimate(&s.job(&timed.dt)?, frame)?;
        Ok(Chunk { out, gap: timed.gap })
    }

    /// [`Offline::run`] of each recording, in parallel on the shared pool; results in order, a
    /// bad recording as its own error.
    pub fn run_many(&self, recordings: &[Samples<'_>], frame: Frame) -> Vec<Result<Chunk>> {
        crate::batch::each(recordings, |s| self.run(s, frame))
    }

    /// The offline estimate of a whole recording, orientation in `frame`. `bias`, the `REST`
    /// flags and the `MAG_REJECTED` flags are the offline ones; the other flags the detector's
    /// forward pass's.
    pub fn estimate(&self, job: &Job<'_>, frame: Frame) -> Result<Output> {
        let s = &self.settings;
        let mut out = self.detector.run(job, frame)?;
        let n = job.len();
        if n < 3 {
            return Ok(out);
        }
        // Backward pass: step j goes from forward sample N−j to N−1−j, with the rate (negated)
        // and the interval of forward sample N−j.
        let back_idx = |j: usize| if j == 0 { 0 } else { n - j };
        let g_back: Vec<Vec3> = (0..n).map(|j| job.gyr[back_idx(j)].map(|x| -x)).collect();
        let a_back: Vec<Vec3> = job.acc.iter().rev().copied().collect();
        let m_back: Option<Vec<Vec3>> = job.mag.map(|m| m.iter().rev().copied().collect());
        let d_back: Vec<f64> = match job.dt {
            Dt::Fixed(d) => vec![d],
            Dt::PerSample(d) => (0..n).map(|j| d[back_idx(j)]).collect(),
        };
        let back_job = Job::new(&g_back, &a_back, m_back.as_deref(), Dt::of(&d_back, n), None)?;
        let back = self.detector.run(&back_job, Frame::Enu)?;
        let flag = |o: &Output, bit: u8, i: usize| o.flags[i] & bit != 0;
        let rest: Vec<bool> = (0..n).map(|i| flag(&out, REST, i) || flag(&back, REST, n - 1 - i)).collect();
        let disturbed: Vec<bool> =
            (0..n).map(|i| flag(&out, MAG_REJECTED, i) || flag(&back, MAG_REJECTED, n - 1 - i)).collect();
        // Sample times from the first sample (s).
        let t: Vec<f64> = match job.dt {
            Dt::Fixed(d) => (0..n).map(|k| k as f64 * d).collect(),
            Dt::PerSample(d) => {
                let mut acc = 0.0;
                d.iter()
                    .map(|&x| {
                        acc += x;
                        acc - d[0]
                    })
                    .collect()
            }
        };
        let acc_ok = usable(job.acc);
        let bias = match self.rest_bias(job, &t, &rest) {
            Some(b) => b,
            None => self.drift_bias(job, &t, &out, &back, &back_job, &acc_ok, &disturbed)?,
        };
        let rec = Recording {
            gyr: job.gyr,
            acc: job.acc,
            mag: job.mag,
            dt: job.dt,
            t: &t,
            bias: &bias,
            acc_ok: &acc_ok,
            disturbed: &disturbed,
        };
        let smoothing = Smoothing {
            tau_acc: s.tau_acc,
            tau_mag: s.tau_mag,
            order: s.order,
            degree: s.degree,
            disturbed_weight: s.disturbed_weight,
            robust_iter: s.robust_iter,
            robust_sigma: s.robust_sigma,
        };
        let (mut q, mag_rejected) = orientation::orientation(&rec, &smoothing)?;
        if job.mag.is_none()
            && let Some(q0) = job.q0
        {
            // 6D: the heading is free; start at q0's (q0 is in the output frame).
            let q0 = frame.to_enu(&quat(&q0).normalize());
            let rel = q0 * quat(&q[0]).conjugate();
            let half = rel.k.atan2(rel.w);
            let rz = Quaternion::new(half.cos(), 0.0, 0.0, half.sin());
            for r in q.iter_mut() {
                *r = row(&(rz * quat(r)).normalize());
            }
        }
        out.quat = q.iter().map(|r| row(&frame.out(&quat(r)))).collect();
        out.bias = bias;
        // The detector's own standard deviations do not describe the offline estimate.
        out.sigma = Vec::new();
        for i in 0..n {
            let f = out.flags[i] & !(REST | MAG_REJECTED);
            out.flags[i] =
                f | if rest[i] { REST } else { 0 } | if mag_rejected[i] { MAG_REJECTED } else { 0 };
        }
        Ok(out)
    }

    /// The bias from the rest phases, or `None` without a usable one.
    fn rest_bias(&self, job: &Job<'_>, t: &[f64], rest: &[bool]) -> Option<Vec<Vec3>> {
        let s = &self.settings;
        let (mut centres, mut means) = (Vec::new(), Vec::new());
        for (a, e) in runs(rest) {
            let (lo, hi) = (t[a] + s.rest_margin, t[e - 1] - s.rest_margin);
            let keep: Vec<usize> = (a..e)
                .filter(|&i| t[i] >= lo && t[i] <= hi && job.gyr[i].iter().all(|x| x.is_finite()))
                .collect();
            let (Some(&first), Some(&last)) = (keep.first(), keep.last()) else { continue };
            if t[last] - t[first] < s.rest_min {
                continue;
            }
            centres.push(keep.iter().map(|&i| t[i]).sum::<f64>() / keep.len() as f64);
            means.push(mean3(keep.iter().map(|&i| job.gyr[i]))?);
        }
        (!centres.is_empty()).then(|| interp(&centres, &means, t))
    }

    /// The bias without rest phases: the Kalman filter's, averaged over both directions of
    /// time, and with a magnetometer the constant fitted to the whole recording's drift from it.
    #[allow(clippy::too_many_arguments)]
    fn drift_bias(
        &self,
        job: &Job<'_>,
        t: &[f64],
        fwd: &Output,
        back: &Output,
        back_job: &Job<'_>,
        acc_ok: &[bool],
        disturbed: &[bool],
    ) -> Result<Vec<Vec3>> {
        let n = job.len();
        let (b_f, b_b) = match &self.detector {
            Detector::Kalman(_) => (fwd.bias.clone(), back.bias.clone()),
            Detector::Complementary(_) => {
                let f = run(&mut Kalman::default(), &Job { q0: None, ..*job }, Frame::Enu)?;
                let b = run(&mut Kalman::default(), back_job, Frame::Enu)?;
                (f.bias, b.bias)
            }
        };
        // The backward pass estimates minus the bias, in reverse order.
        let b0: Vec<Vec3> =
            (0..n).map(|i| std::array::from_fn(|c| 0.5 * (b_f[i][c] - b_b[n - 1 - i][c]))).collect();
        let Some(m) = job.mag else { return Ok(b0) };
        // With the field, which pins the vertical axis, a constant bias fitted to the whole
        // recording is far better under linear accelerations. (In 6D, gyroscope scale and
        // misalignment errors bias that fit on short recordings; the Kalman filter's
        // time-varying estimate stays.)
        let start =
            mean3(b0.iter().copied()).ok_or(Error::Value { arg: "gyr", msg: "no samples.".into() })?;
        let mag_ok: Vec<bool> = usable(m).iter().zip(disturbed).map(|(&u, &d)| u && !d).collect();
        let refs = [
            drift::Reference { readings: job.acc, usable: acc_ok },
            drift::Reference { readings: m, usable: &mag_ok },
        ];
        let b = drift::bias_from_drift(job.gyr, t, job.dt, &refs, start, DRIFT)?;
        Ok(vec![b; n])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interp_and_runs_as_numpy() {
        let y = [[0.0; 3], [2.0, 4.0, 6.0]];
        let out = interp(&[1.0, 3.0], &y, &[0.0, 1.0, 2.0, 3.0, 4.0]);
        assert_eq!(out, [[0.0; 3], [0.0; 3], [1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [2.0, 4.0, 6.0]]);
        assert_eq!(runs(&[true, true, false, true]), [(0, 2), (3, 4)]);
        assert_eq!(runs(&[false]), []);
    }

    #[test]
    fn a_known_bias_from_a_rest_phase() {
        let n = 1000;
        let gyr = vec![[0.0, 0.0, 0.01]; n];
        let acc = vec![[0.0, 0.0, 9.81]; n];
        let job = Job::new(&gyr, &acc, None, Dt::Fixed(0.01), None).unwrap();
        let out = Offline::default().estimate(&job, Frame::Enu).unwrap();
        assert!(out.bias.iter().all(|b| (b[2] - 0.01).abs() < 1e-12));
        assert!(out.flags.iter().skip(200).all(|f| f & REST != 0));
    }
}
