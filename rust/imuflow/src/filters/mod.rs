//! Orientation filters (seed §IV.3 and the field's standard filters), one file each, behind
//! one trait and one driver loop.
//!
//! Layout: this file holds the [`Filter`] trait, the flag bits and the core's list of filters
//! ([`for_each_filter!`](crate::for_each_filter)); `driver` the loop (checks, output frame,
//! prefetching, the AVX2 build, many recordings); `kernels` the small numerical pieces the
//! filters share; [`settings`] and [`state`] the declarations of typed settings and named
//! states; [`timebase`] the sample spacing of a stream of chunks, and `stream` the [`Stream`]
//! that carries a filter, its output frame and its time base across chunks.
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
mod driver;
pub mod euler;
pub mod gyro;
pub mod kalman;
mod kernels;
pub mod lanes;
pub mod madgwick;
pub mod mahony;
pub mod rest;
pub mod settings;
pub mod state;
mod stream;
pub mod timebase;

pub use complementary::{Complementary, ComplementarySettings, ComplementaryState};
pub use driver::{Dt, Job, Output, run, run_into, run_many};
pub use euler::{EulerComplementary, EulerSettings, EulerState};
pub use gyro::{GyroIntegrator, GyroSettings, GyroState, strapdown};
pub use kalman::{Kalman, KalmanSettings, KalmanState};
pub use kernels::{exp_step, gain, wrap};
pub use madgwick::{Madgwick, MadgwickSettings, MadgwickState};
pub use mahony::{Mahony, MahonySettings, MahonyState};
pub use settings::{Field, Kind, Settings, Value};
pub use state::Pack;
pub use stream::{Chunk, Samples, Stream};
pub use timebase::{GAP_FACTOR, Spacing, TimeBase, Timed};

pub(crate) use driver::{PREFETCH_AHEAD, big, finite, prefetch_rows, push, run_rows_blocked};
pub(crate) use kernels::{
    EXP_SMALL, FieldTolerance, begin, exp_small, exp_tiny, field_parts, initial, low_pass, mul_renorm,
    renorm, unit_factor,
};

use crate::error::Result;
use crate::orientation::Frame;
use nalgebra::{Quaternion, Vector3};

/// The largest magnitude of a reading whose direction the corrections use: beyond it a rotated
/// vector can overflow, so such an accelerometer or magnetometer row counts as missing.
pub const MAX_READING: f64 = 1e300;

/// Flag bit: the sample was detected as rest.
pub const REST: u8 = 1;
/// Flag bit: the accelerometer correction was skipped (missing or gated).
pub const ACC_REJECTED: u8 = 2;
/// Flag bit: the magnetometer correction was skipped (missing or magnetic disturbance).
pub const MAG_REJECTED: u8 = 4;
/// Flag bit: the gyroscope row was missing; the orientation was held.
pub const GYR_MISSING: u8 = 8;

/// The core's list of filters: registry name, type. Adding a filter is a file of its own
/// and one line here; the bindings build one class per line from it (`for_each_filter!`),
/// so a filter missing from a layer is a compile error there.
#[macro_export]
macro_rules! for_each_filter {
    ($m:ident) => {
        $m! {
            "gyro" => GyroIntegrator,
            "complementary" => Complementary,
            "madgwick" => Madgwick,
            "mahony" => Mahony,
            "euler" => EulerComplementary,
            "kalman" => Kalman,
        }
    };
}

macro_rules! names {
    ($($name:literal => $ty:ident,)*) => {
        /// The registry names of the filters, in the order of [`for_each_filter!`](crate::for_each_filter).
        pub const NAMES: &[&str] = &[$($name),*];
    };
}
for_each_filter!(names);

/// An orientation filter processing one sample at a time (all vectors in the sensor frame,
/// orientation sensor → ENU), with typed settings and a named state.
pub trait Filter: Clone + Send + Sync {
    /// The filter's settings (see [`settings!`](crate::settings)).
    type Settings: Settings;
    /// The filter's state (see [`state!`](crate::state)): everything that evolves with the samples.
    type State: Pack + Clone + std::fmt::Debug + PartialEq;
    /// A filter with the given settings, checked, to be initialised from the first samples.
    fn with_settings(settings: Self::Settings) -> Result<Self>;
    /// The settings.
    fn settings(&self) -> &Self::Settings;
    /// Replaces the settings after checking them; what was derived from the old ones (gains)
    /// is recomputed, the state is kept.
    fn set_settings(&mut self, settings: Self::Settings) -> Result<()>;
    /// Processes one sample: `gyr` rad/s, `acc` m/s², `mag` any unit (`None` in 6D mode),
    /// `dt` seconds since the previous sample. Missing rows are NaN. Returns the flag bits.
    fn update(&mut self, gyr: &Vector3<f64>, acc: &Vector3<f64>, mag: Option<&Vector3<f64>>, dt: f64) -> u8;
    /// The current orientation, sensor → ENU, unit.
    fn quat(&self) -> Quaternion<f64>;
    /// The current gyroscope-bias estimate (rad/s, sensor frame).
    fn bias(&self) -> Vector3<f64> {
        Vector3::zeros()
    }
    /// The standard deviations (rad) of the tilt and heading errors from the filter's own
    /// covariance, or `None` for a filter without one (only the Kalman filter has one).
    fn sigma(&self) -> Option<[f64; 2]> {
        None
    }
    /// Starts from orientation `q` (sensor → ENU, unit) instead of initialising from the first
    /// accelerometer and magnetometer samples.
    fn set_orientation(&mut self, q: &Quaternion<f64>);
    /// A copy of the state (settings excluded).
    fn state(&self) -> Self::State;
    /// Restores a state read with [`Filter::state`]; values that are not finite, or a zero
    /// quaternion, are refused.
    fn set_state(&mut self, s: &Self::State) -> Result<()>;
    /// Whether [`Filter::lanes`] runs lanes (a [`lanes::LaneKernel`]); `false`: callers run
    /// every stream single-stream.
    const LANE_KERNEL: bool = false;
    /// Whether callers (`run_many`, `run_stacked`, `score_grid`) use the lane kernel by default:
    /// `false` for a kernel that is bit-identical but measured slower than the single stream.
    const LANE_DEFAULT: bool = true;
    /// Runs `filters` (1 to [`lanes::LANES`], one per lane) over `jobs` (one each, non-empty,
    /// without `q0`, all 9D or all 6D) in SIMD lanes, handing the output to `sink` block by
    /// block; returns per lane whether an input was infinite, or `None` when this filter has no
    /// lane kernel. Each lane's output is [`run`]'s bit for bit.
    fn lanes(
        filters: &mut [Self],
        jobs: &[Job<'_>],
        frame: Frame,
        sink: &mut lanes::Sink<'_>,
    ) -> Option<[bool; lanes::LANES]> {
        let _ = (filters, jobs, frame, sink);
        None
    }
    /// [`Filter::update`] of a row whose finiteness the caller has tested (`finite`: gyr, acc,
    /// mag), so a filter that tests it too can take the result; the default ignores it.
    #[inline(always)]
    fn update_tested(
        &mut self,
        gyr: &Vector3<f64>,
        acc: &Vector3<f64>,
        mag: Option<&Vector3<f64>>,
        dt: f64,
        finite: [bool; 3],
    ) -> u8 {
        let _ = finite;
        self.update(gyr, acc, mag, dt)
    }
    /// Processes rows `start..` of `job`, appending to `out` (orientation in `frame`) and
    /// setting `inf` if an input is infinite. The default tests each row for finiteness once
    /// (only a row that is not finite is searched for infinities) and calls
    /// [`Filter::update_tested`]; it is inlined into the driver, so the driver's AVX2 build
    /// covers the update. A filter may override it with a faster arrangement that gives the
    /// same numbers.
    #[inline(always)]
    fn run_rows(&mut self, job: &Job<'_>, frame: Frame, out: &mut Output, start: usize, inf: &mut bool) {
        for i in start..job.gyr.len() {
            if i % 8 == 0 {
                prefetch_rows(job, out, i + PREFETCH_AHEAD, 8);
            }
            let dt = job.dt.at(i);
            let (g, a) = (Vector3::from(job.gyr[i]), Vector3::from(job.acc[i]));
            let (gf, af) = (finite(&g), finite(&a));
            if !(gf & af) {
                *inf |= big(&job.gyr[i]) | big(&job.acc[i]);
            }
            let flags = match job.mag {
                Some(m) => {
                    let mv = Vector3::from(m[i]);
                    let mf = finite(&mv);
                    if !mf {
                        *inf |= big(&m[i]);
                    }
                    self.update_tested(&g, &a, Some(&mv), dt, [gf, af, mf])
                }
                None => self.update_tested(&g, &a, None, dt, [gf, af, false]),
            };
            push(self, frame, out, flags);
        }
    }
}

/// A level sensor turning about z in a field whose direction a test turns (the heading gates).
#[cfg(test)]
pub(crate) mod gate_tests {
    use super::Filter;
    use super::MAG_REJECTED;
    use crate::rotation::quaternion::rotate_vec;
    use nalgebra::Vector3;

    /// The field turned 60° about the vertical for samples 2000..5000.
    pub(crate) const TURNED: fn(usize) -> f64 =
        |i| if (2000..5000).contains(&i) { 60f64.to_radians() } else { 0.0 };
    /// The field turned ±40° on alternate samples (an offset scattered about the truth).
    pub(crate) const SCATTERED: fn(usize) -> f64 =
        |i| if i.is_multiple_of(2) { 40f64.to_radians() } else { -40f64.to_radians() };

    /// 60 s at 100 Hz, level, turning about z at 0.2 rad/s (a perfect gyroscope), in a field of
    /// norm 50 and dip 60° turned by `turn(i)` rad about the vertical (norm and dip unchanged):
    /// the worst heading error (degrees) and the rejected readings over samples 2000..5000.
    pub(crate) fn turning_in_a_field<F: Filter>(f: &mut F, turn: &dyn Fn(usize) -> f64) -> (f64, usize) {
        let (dt, w) = (0.01, 0.2);
        let (h, v) = (50.0 * 60f64.to_radians().cos(), 50.0 * 60f64.to_radians().sin());
        let (acc, gyr) = (Vector3::new(0.0, 0.0, 9.81), Vector3::new(0.0, 0.0, w));
        let (mut worst, mut rejected) = (0.0f64, 0usize);
        for i in 0..6000 {
            // the field in the frame of a sensor at heading ψ
            let a = turn(i) - w * (i as f64 * dt);
            let flags = f.update(&gyr, &acc, Some(&Vector3::new(-h * a.sin(), h * a.cos(), -v)), dt);
            // the sensor's y axis in ENU: heading 0 = y north
            let y = rotate_vec(&f.quat(), &Vector3::new(0.0, 1.0, 0.0));
            let e = ((-y.x).atan2(y.y) - w * ((i + 1) as f64 * dt)).sin().asin().abs();
            if (2000..5000).contains(&i) {
                worst = worst.max(e);
                rejected += usize::from(flags & MAG_REJECTED != 0);
            }
        }
        (worst.to_degrees(), rejected)
    }
}
