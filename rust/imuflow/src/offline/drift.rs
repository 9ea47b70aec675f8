//! The constant gyroscope bias that best explains a recording's drift: the offline estimate's
//! bias when a recording has no rest phases ([`super::Offline`]).
//!
//! A residual bias `δb` turns the frame the corrected gyroscope integrates into by
//! `θ(t) ≈ M(t)·δb`, with `M(t) = ∫ R(s) ds` (`R`: sensor → that frame). A direction fixed in the
//! global frame, `u₀`, is then seen as `u(t) ≈ u₀ − [u₀]× M(t)·δb`. In windows short enough for
//! the turn to stay small, each window's unknown `u₀` is eliminated by centring, and one `δb` is
//! fitted to all windows by least squares: linear accelerations and noise average out over the
//! recording. Gravity sees every axis the sensor tilts about; the magnetic field the vertical
//! one. Gauss–Newton repeats the fit about the corrected bias.

use super::interpolate;
use crate::error::{Error, Result};
use crate::filters::Dt;
use crate::filters::strapdown;
use crate::rotation::matrix::matrix_of;
use crate::rotation::quaternion::{Vec3, direction, row};
use nalgebra::{Matrix3, Vector3};

/// Readings of a direction that is fixed in the global frame (gravity, an undisturbed field),
/// and which of them to use (finite, non-zero, undisturbed).
pub struct Reference<'a> {
    /// The readings, sensor frame, any unit (only their direction is used).
    pub readings: &'a [Vec3],
    /// One flag per reading.
    pub usable: &'a [bool],
}

/// How the drift is fitted.
#[derive(Clone, Copy, Debug)]
pub struct DriftFit {
    /// Length of the windows (s) in which the turn is taken as small.
    pub window: f64,
    /// Gauss–Newton steps after the first fit.
    pub iterations: usize,
}

/// The constant bias (rad/s) for the gyroscope readings `gyr` at times `t` (s, from the first
/// sample) with spacings `dt` (as the filters take them), starting
/// from `b0` (non-finite components start at 0).
///
/// Missing (non-finite) gyroscope rows are interpolated linearly in time: a held orientation
/// would jump, which no bias explains. Of the estimates tried, the one whose reference
/// directions stay most constant is returned, so the result is never worse than `b0` by that
/// measure; a direction the motion leaves unobserved keeps `b0`'s value (a small ridge). With no
/// finite gyroscope row, `b0` is returned as given.
pub fn bias_from_drift(
    gyr: &[Vec3],
    t: &[f64],
    dt: Dt<'_>,
    refs: &[Reference<'_>],
    b0: Vec3,
    fit: DriftFit,
) -> Result<Vec3> {
    let n = gyr.len();
    if t.len() != n {
        return Err(Error::Length { args: ("gyr", "t"), got: (n, t.len()) });
    }
    dt.check(n)?;
    for r in refs {
        if r.readings.len() != n || r.usable.len() != n {
            return Err(Error::Length {
                args: ("gyr", "refs"),
                got: (n, r.readings.len().min(r.usable.len())),
            });
        }
    }
    if !(fit.window > 0.0 && fit.window.is_finite()) {
        return Err(Error::Value {
            arg: "window",
            msg: format!("expected a finite value > 0, got {}.", fit.window),
        });
    }
    if let Some(row) = t.iter().position(|v| !v.is_finite()) {
        return Err(Error::NonFinite { arg: "t", row });
    }
    let Some(gyr) = fill_missing(gyr, t) else {
        return Ok(b0);
    };
    let mut b = Vector3::from(b0).map(|x| if x.is_finite() { x } else { 0.0 });
    let mut best = (f64::INFINITY, b);
    for it in 0..=fit.iterations {
        let (ata, atb, cost) = normal_equations(&gyr, t, dt, refs, &b, fit.window);
        if !(cost.is_finite() && ata.iter().all(|x| x.is_finite())) {
            break;
        }
        if cost < best.0 {
            best = (cost, b);
        }
        let trace = ata.trace();
        if it == fit.iterations || trace == 0.0 {
            break;
        }
        // The small ridge keeps unobserved directions where they are.
        match (ata + Matrix3::identity() * (1e-9 * trace)).cholesky() {
            Some(c) => b += c.solve(&atb),
            None => break,
        }
    }
    Ok(best.1.into())
}

/// `gyr` with its non-finite rows interpolated linearly in time between the nearest finite rows
/// (held at the ends); `None` if no row is finite.
fn fill_missing(gyr: &[Vec3], t: &[f64]) -> Option<Vec<Vector3<f64>>> {
    let ok: Vec<usize> = (0..gyr.len()).filter(|&k| gyr[k].iter().all(|x| x.is_finite())).collect();
    if ok.is_empty() {
        return None;
    }
    let values: Vec<Vector3<f64>> = ok.iter().map(|&k| Vector3::from(gyr[k])).collect();
    Some(interpolate(&ok, &values, |k| t[k], gyr.len()))
}

/// `(AᵀA, Aᵀr, |r|²)` of the linearised fit about the bias `b`.
fn normal_equations(
    gyr: &[Vector3<f64>],
    t: &[f64],
    dt: Dt<'_>,
    refs: &[Reference<'_>],
    b: &Vector3<f64>,
    window: f64,
) -> (Matrix3<f64>, Vector3<f64>, f64) {
    let mut sums = (Matrix3::zeros(), Vector3::zeros(), 0.0);
    // Per reference, the current window's unit directions in the frame and M at their times.
    let mut seen: Vec<Vec<(Vector3<f64>, Matrix3<f64>)>> = refs.iter().map(|_| Vec::new()).collect();
    let mut m = Matrix3::zeros();
    let mut end = window; // the current sample's window ends here (s)
    for (k, q) in strapdown(gyr.len(), |k| gyr[k] - b, |k| dt.at(k)).enumerate() {
        if t[k] >= end {
            for s in &mut seen {
                add_window(s, &mut sums);
            }
            // Straight to the window of t[k], not one window at a time: with timestamps far
            // apart (nanoseconds read as seconds) the steps would be ~10⁹ per sample.
            end = ((t[k] / window).floor() + 1.0) * window;
            if end <= t[k] {
                end = t[k] + window; // rounding at huge t (or t/window beyond 2^53)
            }
            // M's offset at the window's start cancels in the centring.
            m = Matrix3::zeros();
        }
        let r = Matrix3::from_row_slice(&matrix_of(&row(&q)));
        m += r * dt.at(k);
        for (s, rf) in seen.iter_mut().zip(refs) {
            if rf.usable[k] {
                // The direction by a scaled norm: a 1e-300 reading's |u|² underflows to 0.
                if let Some((u, _)) = direction(&(r * Vector3::from(rf.readings[k]))) {
                    s.push((u, m));
                }
            }
        }
    }
    for s in &mut seen {
        add_window(s, &mut sums);
    }
    sums
}

/// Adds one window's centred equations, `−[u₀]×(M − M̄)·δb ≈ u − ū`, to `sums` and empties it.
fn add_window(seen: &mut Vec<(Vector3<f64>, Matrix3<f64>)>, sums: &mut (Matrix3<f64>, Vector3<f64>, f64)) {
    if seen.len() >= 2 {
        let count = seen.len() as f64;
        let u_mean = seen.iter().map(|(u, _)| u).sum::<Vector3<f64>>() / count;
        let m_mean = seen.iter().map(|(_, m)| m).sum::<Matrix3<f64>>() / count;
        if u_mean.norm() > 0.0 {
            let cross = (u_mean / u_mean.norm()).cross_matrix();
            for (u, m) in seen.iter() {
                // The Jacobian −[u₀]×M, centred like the residual.
                let a = -(cross * (m - m_mean));
                let r = u - u_mean;
                sums.0 += a.transpose() * a;
                sums.1 += a.transpose() * r;
                sums.2 += r.norm_squared();
            }
        }
    }
    seen.clear();
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sensor at rest, level, whose gyroscope reads only its bias: gravity alone pins the
    /// horizontal components, the field (with a horizontal part) the vertical one too.
    #[test]
    fn recovers_the_bias_of_a_sensor_at_rest() {
        let n = 10_000;
        let truth = [0.01, -0.02, 0.005];
        let gyr = vec![truth; n];
        let t: Vec<f64> = (0..n).map(|k| k as f64 * 0.01).collect();
        let acc = vec![[0.0, 0.0, 9.81]; n];
        let mag = vec![[0.0, 20.0, -40.0]; n];
        let ok = vec![true; n];
        let fit = DriftFit { window: 20.0, iterations: 2 };
        let gravity = Reference { readings: &acc, usable: &ok };
        let field = Reference { readings: &mag, usable: &ok };
        let b = bias_from_drift(&gyr, &t, Dt::Fixed(0.01), &[gravity, field], [0.0; 3], fit).unwrap();
        for (e, x) in b.iter().zip(truth) {
            assert!((e - x).abs() < 1e-5, "{b:?}");
        }
        // Gravity alone barely sees the vertical component (only through the tilt the
        // horizontal bias causes): it stays near where it started.
        let gravity = Reference { readings: &acc, usable: &ok };
        let b = bias_from_drift(&gyr, &t, Dt::Fixed(0.01), &[gravity], [0.0, 0.0, 0.003], fit).unwrap();
        assert!((b[0] - truth[0]).abs() < 1e-5 && (b[1] - truth[1]).abs() < 1e-5, "{b:?}");
        assert!((b[2] - 0.003).abs() < 1e-4, "{b:?}");
    }

    #[test]
    fn missing_rows_are_interpolated_in_time() {
        let nan = f64::NAN;
        let g = [[nan; 3], [1.0, 2.0, 3.0], [nan; 3], [nan; 3], [4.0, 5.0, 6.0], [nan; 3]];
        let t = [0.0, 1.0, 2.0, 4.0, 5.0, 6.0];
        let f = fill_missing(&g, &t).unwrap();
        let x: Vec<f64> = f.iter().map(|v| v.x).collect();
        assert_eq!(x, vec![1.0, 1.0, 1.75, 3.25, 4.0, 4.0]);
        assert!(fill_missing(&[[nan; 3]], &[0.0]).is_none());
    }

    #[test]
    fn bad_arguments_are_errors() {
        let fit = DriftFit { window: 20.0, iterations: 2 };
        assert!(matches!(
            bias_from_drift(&[[0.0; 3]; 3], &[0.0, 1.0], Dt::Fixed(1.0), &[], [0.0; 3], fit),
            Err(Error::Length { .. })
        ));
        let bad = DriftFit { window: 0.0, iterations: 2 };
        assert!(matches!(
            bias_from_drift(&[[0.0; 3]; 2], &[0.0, 1.0], Dt::Fixed(1.0), &[], [0.0; 3], bad),
            Err(Error::Value { arg: "window", .. })
        ));
    }
}
