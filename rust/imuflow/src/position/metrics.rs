//! Position-error metrics after heading alignment, as used to compare pedestrian trackers
//! (Wagstaff, Peretroukhin, Kelly, "Improving foot-mounted inertial navigation through real-time
//! motion classification", IPIN 2017, and "Robust data-driven zero-velocity detection for
//! foot-mounted inertial navigation", IEEE Sensors J. 2020: the average RMSE, ARMSE).
//!
//! Heading alignment: both trajectories are shifted to start at their first sample, and the
//! estimate is rotated about the vertical by the angle minimising the horizontal squared error
//! (the closed-form 2-D Procrustes angle `atan2(Σ e×r, Σ e·r)`) — the heading of an inertial
//! track is arbitrary without a magnetometer.

use crate::error::{Error, Result, check_magnitude};
use crate::rotation::quaternion::Vec3;

/// The heading alignment of `est` to `reference` (both m, z up): the rotation angle about z (rad)
/// and the aligned, start-shifted estimate. NaN rows of the reference are ignored.
pub fn align_heading(est: &[Vec3], reference: &[Vec3]) -> Result<(f64, Vec<Vec3>)> {
    if est.len() != reference.len() {
        return Err(Error::Length { args: ("pos", "reference"), got: (est.len(), reference.len()) });
    }
    check_magnitude("pos", est)?;
    check_magnitude("reference", reference)?;
    let Some(k0) = reference.iter().position(|r| r.iter().all(|v| v.is_finite())) else {
        return Err(Error::Value { arg: "reference", msg: "has no finite row.".into() });
    };
    let (e0, r0) = (est[k0], reference[k0]);
    let (mut c, mut s) = (0.0, 0.0);
    for (e, r) in est.iter().zip(reference) {
        if !r.iter().all(|v| v.is_finite()) || !e.iter().all(|v| v.is_finite()) {
            continue;
        }
        let (ex, ey, rx, ry) = (e[0] - e0[0], e[1] - e0[1], r[0] - r0[0], r[1] - r0[1]);
        c += ex * rx + ey * ry;
        s += ex * ry - ey * rx;
    }
    let angle = if c == 0.0 && s == 0.0 { 0.0 } else { s.atan2(c) };
    let (sn, cs) = angle.sin_cos();
    let out = est
        .iter()
        .map(|e| {
            let (x, y) = (e[0] - e0[0], e[1] - e0[1]);
            [cs * x - sn * y + r0[0], sn * x + cs * y + r0[1], e[2] - e0[2] + r0[2]]
        })
        .collect();
    Ok((angle, out))
}

/// Per-sample 3-D position error (m) after [`align_heading`] (NaN where the reference is NaN).
pub fn position_errors(est: &[Vec3], reference: &[Vec3]) -> Result<Vec<f64>> {
    let (_, a) = align_heading(est, reference)?;
    Ok(a.iter()
        .zip(reference)
        .map(|(e, r)| ((e[0] - r[0]).powi(2) + (e[1] - r[1]).powi(2) + (e[2] - r[2]).powi(2)).sqrt())
        .collect())
}

/// Path length (m) of a trajectory, NaN rows skipped; positions beyond ±1e100 m are refused.
pub fn distance(pos: &[Vec3]) -> Result<f64> {
    check_magnitude("pos", pos)?;
    let mut last: Option<Vec3> = None;
    let mut d = 0.0;
    for p in pos.iter().filter(|p| p.iter().all(|v| v.is_finite())) {
        if let Some(l) = last {
            d += ((p[0] - l[0]).powi(2) + (p[1] - l[1]).powi(2) + (p[2] - l[2]).powi(2)).sqrt();
        }
        last = Some(*p);
    }
    Ok(d)
}
