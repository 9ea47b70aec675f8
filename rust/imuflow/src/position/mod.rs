//! Position from inertial data: the seed's dead reckoning (§V.3) made usable.
//!
//! Naive double integration of gravity-removed acceleration drifts quadratically within seconds.
//! This module holds what makes it usable for foot-mounted (pedestrian) and limb-mounted sensors:
//!
//! * [`gravity`]: specific force rotated to the global frame minus gravity (seed §V.3);
//! * [`integrate`]: trapezoidal velocity and position, the seed's baseline;
//! * [`zupt`]: zero-velocity detectors of Skog, Händel, Nilsson and Rantakokko, "Zero-velocity
//!   detection — an algorithm evaluation", IEEE TBME 57(11), 2010 (SHOE, ARED, AMVD, MAG);
//! * [`eskf`]: strapdown mechanisation with an error-state Kalman filter and zero-velocity
//!   updates (Foxlin 2005; Nilsson et al., OpenShoe 2012), and the Rauch–Tung–Striebel smoother
//!   (Rauch, Tung, Striebel 1965) in its multiplicative error-state form;
//! * [`dedrift`]: per-period linear velocity de-drift (x-io Gait-Tracking);
//! * [`strides`]: stride segmentation at zero-velocity phases and per-stride parameters;
//! * [`metrics`]: heading alignment, the PyShoe average RMSE (Wagstaff, Peretroukhin, Kelly
//!   2017/2020), final and closure errors;
//! * [`time`]: sample times, and the repair policy for timestamps that repeat or go back;
//! * [`timing`]: the gyroscope-versus-accelerometer timing offset of a recording;
//! * [`track`]: the whole pipeline;
//! * [`stream`]: its causal estimate from chunks of samples ([`Tracker`]).

pub mod cadence;
pub mod dedrift;
pub mod eskf;
pub mod gravity;
pub mod integrate;
pub mod metrics;
pub mod stream;
pub mod strides;
pub mod time;
pub mod timing;
pub mod track;
pub mod zupt;

pub use gravity::remove_gravity;
pub use integrate::integrate;
pub use stream::{Chunk, Tracker};
pub use time::{Repair, repair_timestamps, times};
pub use track::{Method, Recording, TimeOffset, Track, TrackSettings, track, track_many};
pub use zupt::{Detection, Detector, DetectorKind, detect};

use crate::error::{Error, Result};
use nalgebra::Vector3;

/// Rows with NaN (missing data) filled by linear interpolation in time between the nearest
/// finite rows, held beyond the ends; returns the filled rows and the missing mask. Infinite
/// values are an error, and so is an argument without any finite row.
pub(crate) fn fill_missing(
    x: &[[f64; 3]],
    t: &[f64],
    arg: &'static str,
) -> Result<(Vec<Vector3<f64>>, Vec<bool>)> {
    if x.iter().all(|r| r.iter().all(|v| v.is_finite())) {
        return Ok((x.iter().map(|r| Vector3::from(*r)).collect(), vec![false; x.len()]));
    }
    let mut missing = vec![false; x.len()];
    let mut at = Vec::new();
    let mut y = Vec::new();
    for (k, r) in x.iter().enumerate() {
        if r.iter().any(|v| v.is_infinite()) {
            return Err(Error::NonFinite { arg, row: k });
        }
        if r.iter().any(|v| v.is_nan()) {
            missing[k] = true;
        } else {
            at.push(k);
            y.push(Vector3::from(*r));
        }
    }
    if at.is_empty() {
        return Err(Error::Value { arg, msg: "has no finite row (every row is missing).".into() });
    }
    if at.len() == x.len() {
        return Ok((y, missing));
    }
    let mut out = crate::offline::interpolate(&at, &y, |k| t[k], x.len());
    // The finite rows are their own values exactly (the interpolation's `y + 0·Δy` would turn
    // a −0 into +0), so a stream that cannot know whether rows will go missing gets the same.
    for (&k, v) in at.iter().zip(&y) {
        out[k] = *v;
    }
    Ok((out, missing))
}
