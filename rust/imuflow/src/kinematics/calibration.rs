//! Sensor-to-segment calibration.
//!
//! * **Static pose** (as OpenSense and most IMU motion-capture tools do): in a still pose of
//!   known joint angles (N-pose, T-pose, ...), each segment's global orientation is
//!   `q_T ⊗ P_s` — the upright trunk facing a given direction, then the pose — and the
//!   mounting is `m_s = (q_T ⊗ P_s)* ⊗ q_sensor`. This also aligns each sensor's heading to the
//!   trunk's at that moment: any heading offset of a sensor's reference frame is absorbed.
//! * **Segment axes** ([`mount_from_axes`]): the mounting from the segment's `Y` axis (e.g. the
//!   accelerometer's direction while the segment hangs still) and its `Z` axis (e.g. the elbow's
//!   flexion axis from [`hinge_axis`]), both in sensor coordinates; no heading is involved.
//! * **Hinge axis** ([`hinge_axis`]): the joint axis in both sensors' frames from their
//!   gyroscopes only, after T. Seel, J. Raisch, T. Schauer, "IMU-based joint angle measurement
//!   for gait analysis", Sensors 14(4), 2014, eq. (2): `‖ω₁ × j₁‖ − ‖ω₂ × j₂‖ = 0` for a hinge,
//!   solved by Gauss–Newton on the two unit spheres. Its accelerometer part (joint position)
//!   is not implemented.
//! * **Relative heading** ([`relative_heading`]): the heading offset between two sensors'
//!   reference frames from the 2-DoF elbow constraint of D. Laidig, D. Lehmann, M.-A. Bégin,
//!   T. Seel, "Magnetometer-free realtime inertial motion tracking by exploitation of kinematic
//!   constraints in 2-DoF joints", IEEE EMBC 2019: the flexion axis `j₁` (fixed in the upper
//!   arm) and the pronation axis `j₂` (fixed in the forearm) keep a constant angle,
//!   `(q₁ j₁)·Rz(δ)(q₂ j₂) = cos κ`, solved for a constant `δ` over a window by least squares.

use crate::error::{Error, Result, check_rate};
use crate::rotation::matrix::quat_of;
use crate::rotation::quaternion::{Quat, Vec3, mean, quat, rotate_vec, rotation_angle, row, unit};
use nalgebra::{Matrix6, Vector3, Vector6};
use std::f64::consts::PI;

/// The mean orientation of a calibration window and its spread (the largest angle, rad, of a
/// row from the mean); an error when the spread exceeds `max_spread` (the pose was not still)
/// or no row is present. NaN rows are skipped.
///
/// ```
/// use imuflow::kinematics::calibration::still_mean;
/// let q = [[1.0, 0.0, 0.0, 0.0], [0.9999, 0.01, 0.0, 0.0]];
/// let (m, spread) = still_mean(&q, "q", 0.05).unwrap();
/// assert!(spread < 0.02 && m[0] > 0.99);
/// assert!(still_mean(&q, "q", 0.001).is_err());
/// ```
pub fn still_mean(q: &[Quat], arg: &'static str, max_spread: f64) -> Result<(Quat, f64)> {
    if !(max_spread.is_finite() && max_spread >= 0.0) {
        return Err(Error::Value {
            arg: "max_spread",
            msg: format!("expected a non-negative angle, got {max_spread}."),
        });
    }
    let m = mean(q, None).map_err(|e| match e {
        Error::NonFinite { row, .. } => Error::NonFinite { arg, row },
        Error::ZeroNorm { row, .. } => Error::ZeroNorm { arg, row },
        other => other,
    })?;
    if m[0].is_nan() {
        return Err(Error::Value {
            arg,
            msg: "the calibration window has no sample (all rows missing).".into(),
        });
    }
    let mq = quat(&m);
    let spread = q
        .iter()
        .filter(|r| r.iter().all(|x| x.is_finite()))
        .map(|r| rotation_angle(&(mq.conjugate() * unit(&quat(r)))))
        .fold(0.0, f64::max);
    if spread > max_spread {
        return Err(Error::Value {
            arg,
            msg: format!(
                "the calibration pose is not still: the orientation spreads by {:.2}° (at most {:.2}° allowed).",
                spread.to_degrees(),
                max_spread.to_degrees()
            ),
        });
    }
    Ok((m, spread))
}

/// The stillest window of `duration` seconds (at least one sample at `rate`) across several
/// sensors: the start minimising the largest (over sensors) mean angular-rate norm in the
/// window, the window's length in samples, and that mean (rad/s). All sensors must have the
/// same length; windows with a missing (NaN) row in any sensor are skipped.
///
/// ```
/// use imuflow::kinematics::calibration::stillest_window;
/// let mut g = vec![[0.5, 0.0, 0.0]; 100];
/// for r in &mut g[40..60] { *r = [0.001, 0.0, 0.0]; }
/// let (start, len, rate) = stillest_window(&[&g], 0.2, 100.0).unwrap();
/// assert_eq!((start, len), (40, 20));
/// assert!(rate < 0.002);
/// ```
pub fn stillest_window(gyr: &[&[Vec3]], duration: f64, rate: f64) -> Result<(usize, usize, f64)> {
    let rate = check_rate("rate", rate)?;
    let n = gyr.first().map_or(0, |g| g.len());
    if let Some(k) = gyr.iter().position(|g| g.len() != n) {
        return Err(Error::Value {
            arg: "gyr",
            msg: format!(
                "expected sensors of one length, sensor {k} has {} rows, sensor 0 {n}.",
                gyr[k].len()
            ),
        });
    }
    let samples = (duration * rate).round().max(1.0);
    if !(duration > 0.0 && samples <= n as f64) {
        return Err(Error::Value {
            arg: "duration",
            msg: format!(
                "expected a positive number of seconds within the recordings' {n} samples at {rate} Hz, got {duration}."
            ),
        });
    }
    let len = samples as usize;
    // Prefix sums of each sensor's rate norm and of its missing rows.
    let mut sums = Vec::with_capacity(gyr.len());
    for g in gyr {
        let mut p = vec![(0.0, 0usize); n + 1];
        for (k, r) in g.iter().enumerate() {
            if r.iter().any(|x| x.is_infinite()) {
                return Err(Error::NonFinite { arg: "gyr", row: k });
            }
            let v = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
            p[k + 1] = if v.is_nan() { (p[k].0, p[k].1 + 1) } else { (p[k].0 + v, p[k].1) };
        }
        sums.push(p);
    }
    let mut best: Option<(usize, f64)> = None;
    for start in 0..=n - len {
        let mut worst = 0.0f64;
        let mut ok = true;
        for p in &sums {
            if p[start + len].1 != p[start].1 {
                ok = false;
                break;
            }
            worst = worst.max((p[start + len].0 - p[start].0) / len as f64);
        }
        if ok && best.is_none_or(|b| worst < b.1) {
            best = Some((start, worst));
        }
    }
    best.map(|(start, worst)| (start, len, worst))
        .ok_or(Error::Value { arg: "gyr", msg: format!("no window of {len} samples without missing rows.") })
}

fn horizontal(arg: &'static str, v: &Vec3) -> Result<Vector3<f64>> {
    let h = Vector3::new(v[0], v[1], 0.0);
    let n = h.norm();
    if !(n.is_finite() && n > 1e-9) {
        return Err(Error::Value {
            arg,
            msg: format!("expected a direction with a horizontal part, got {v:?}."),
        });
    }
    Ok(h / n)
}

/// The upright trunk frame (ISB: `X` anterior, `Y` up, `Z` right) facing the horizontal part
/// of `forward` (global, ENU).
pub fn upright(forward: &Vec3) -> Result<Quat> {
    let x = horizontal("forward", forward)?;
    let y = Vector3::z();
    let z = x.cross(&y);
    Ok(quat_of(&[x.x, y.x, z.x, x.y, y.y, z.y, x.z, y.z, z.z]))
}

/// Mountings (sensor → segment) from one still pose: `sensors[k]` is sensor `k`'s mean global
/// orientation in the pose, `pose[k]` its segment's orientation relative to the trunk's
/// anatomical frame in that pose (identity for the trunk itself, and for every segment in the
/// N-pose with the palm forward), `forward` the direction the subject faces (global; only its
/// horizontal part is used), the trunk being upright.
///
/// ```
/// use imuflow::kinematics::calibration::{static_pose, upright};
/// let t = upright(&[0.0, 1.0, 0.0]).unwrap();
/// let m = static_pose(&[t], &[[1.0, 0.0, 0.0, 0.0]], &[0.0, 1.0, 0.3]).unwrap();
/// assert!((m[0][0].abs() - 1.0).abs() < 1e-12); // the sensor is aligned with the trunk
/// ```
pub fn static_pose(sensors: &[Quat], pose: &[Quat], forward: &Vec3) -> Result<Vec<Quat>> {
    if sensors.len() != pose.len() {
        return Err(Error::Length { args: ("sensors", "pose"), got: (sensors.len(), pose.len()) });
    }
    let t = quat(&upright(forward)?);
    sensors
        .iter()
        .zip(pose)
        .enumerate()
        .map(|(k, (s, p))| {
            for (arg, v) in [("sensors", s), ("pose", p)] {
                if !v.iter().all(|x| x.is_finite()) {
                    return Err(Error::NonFinite { arg, row: k });
                }
                if quat(v).norm() == 0.0 {
                    return Err(Error::ZeroNorm { arg, row: k });
                }
            }
            Ok(row(&((t * unit(&quat(p))).conjugate() * unit(&quat(s)))))
        })
        .collect()
}

/// The mounting (sensor → segment) whose segment `Y` axis is `y` and whose `Z` axis is the part
/// of `z` orthogonal to it, both in sensor coordinates (any non-zero length).
///
/// ```
/// use imuflow::kinematics::calibration::mount_from_axes;
/// use imuflow::rotation::rotate;
/// let m = mount_from_axes(&[0.0, 0.0, 2.0], &[1.0, 0.0, 0.1]).unwrap();
/// // The sensor's z axis is the segment's Y axis, its x axis the segment's Z axis.
/// let v = rotate(&[m], &[[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]], false).unwrap();
/// assert!((v[0][1] - 1.0).abs() < 1e-12 && (v[1][2] - 1.0).abs() < 1e-12);
/// ```
pub fn mount_from_axes(y: &Vec3, z: &Vec3) -> Result<Quat> {
    let yv = Vector3::from(*y);
    let zv = Vector3::from(*z);
    let ny = yv.norm();
    if !(ny.is_finite() && ny > 0.0) {
        return Err(Error::ZeroNorm { arg: "y", row: 0 });
    }
    let yu = yv / ny;
    let zo = zv - yu * yu.dot(&zv);
    let nz = zo.norm();
    if !(nz.is_finite() && nz > 1e-6 * zv.norm()) {
        return Err(Error::Value { arg: "z", msg: "expected an axis not parallel to `y`.".into() });
    }
    let zu = zo / nz;
    let xu = yu.cross(&zu);
    // Rows are the segment axes in sensor coordinates: v_segment = M·v_sensor.
    Ok(quat_of(&[xu.x, xu.y, xu.z, yu.x, yu.y, yu.z, zu.x, zu.y, zu.z]))
}

/// A hinge axis in two sensors' frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HingeAxis {
    /// Unit axis in the first sensor's frame (its sign is arbitrary: see [`hinge_axis`]).
    pub j1: Vec3,
    /// Unit axis in the second sensor's frame (its sign is arbitrary too).
    pub j2: Vec3,
    /// RMS of the constraint residual `‖ω₁ × j₁‖ − ‖ω₂ × j₂‖` over the samples used, rad/s.
    pub rms: f64,
    /// Observability: the smallest singular value of the residual's Jacobian relative to the
    /// largest (0: an axis is not determined by the movement; the fit is refused below 0.02).
    pub observability: f64,
    /// Samples used.
    pub samples: usize,
}

fn tangent(j: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let a = if j.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let u = j.cross(&a).normalize();
    (u, j.cross(&u))
}

/// Smallest observability accepted by [`hinge_axis`].
pub const MIN_OBSERVABILITY: f64 = 0.02;

/// The hinge axis from the two sensors' angular rates (rad/s, rows at the same times; NaN rows
/// skipped) by Seel et al.'s constraint (see the module docs). Rows where both rates are below
/// `min_rate` (rad/s) are left out. The constraint does not see the signs of `j1` and `j2`:
/// resolve each with an anatomical reference (e.g. a static-pose mounting). An error when the movement leaves an axis unobservable
/// (e.g. the proximal segment never rotates).
///
/// ```
/// use imuflow::kinematics::calibration::hinge_axis;
/// let j = [0.0, 0.6, 0.8];
/// let (g1, g2): (Vec<_>, Vec<_>) = (0..500)
///     .map(|k| {
///         let t = k as f64 * 0.01;
///         let w1 = [(1.3 * t).sin(), (0.7 * t).cos(), 0.5 * (2.1 * t).sin()];
///         let f = 2.0 * (3.0 * t).cos(); // the hinge's rate, added along j (same frames here)
///         (w1, [w1[0] + f * j[0], w1[1] + f * j[1], w1[2] + f * j[2]])
///     })
///     .unzip();
/// let h = hinge_axis(&g1, &g2, 0.05).unwrap();
/// let dot: f64 = (0..3).map(|i| h.j1[i] * j[i]).sum();
/// assert!(dot.abs() > 1.0 - 1e-9);
/// ```
pub fn hinge_axis(gyr1: &[Vec3], gyr2: &[Vec3], min_rate: f64) -> Result<HingeAxis> {
    hinge_axis_with(gyr1, gyr2, min_rate, None)
}

/// [`hinge_axis`] checked against the sensors' orientations `q` (`(q1, q2)`, 6D ones suffice,
/// one row per gyroscope row): the hinge axis has the same inclination in both,
/// `(q₁ j₁)_z = ±(q₂ j₂)_z` (heading-free). The gyroscope cost has spurious local minima when
/// the proximal segment rotates little (an 86° wrong axis at a gyroscope residual like the
/// right one's, in `benches/kinematics_joints.py`); of the Gauss–Newton starts' minima within
/// twice the lowest gyroscope cost, the one that best meets the inclination constraint is
/// returned. `None`: the lowest gyroscope cost, as [`hinge_axis`].
pub fn hinge_axis_with(
    gyr1: &[Vec3],
    gyr2: &[Vec3],
    min_rate: f64,
    q: Option<(&[Quat], &[Quat])>,
) -> Result<HingeAxis> {
    if gyr1.len() != gyr2.len() {
        return Err(Error::Length { args: ("gyr1", "gyr2"), got: (gyr1.len(), gyr2.len()) });
    }
    // The global up direction in each sensor's frame, per row with both orientations.
    let mut up: Vec<(Vector3<f64>, Vector3<f64>)> = Vec::new();
    if let Some((q1, q2)) = q {
        for (arg, x) in [("q1", q1), ("q2", q2)] {
            if x.len() != gyr1.len() {
                return Err(Error::Length { args: (arg, "gyr1"), got: (x.len(), gyr1.len()) });
            }
        }
        for (k, (a, b)) in q1.iter().zip(q2).enumerate() {
            for (arg, x) in [("q1", a), ("q2", b)] {
                if x.iter().any(|v| v.is_infinite()) {
                    return Err(Error::NonFinite { arg, row: k });
                }
            }
            let (a, b) = (unit(&quat(a)), unit(&quat(b)));
            if a.coords.iter().chain(b.coords.iter()).all(|v| v.is_finite()) {
                up.push((
                    rotate_vec(&a.conjugate(), &Vector3::z()),
                    rotate_vec(&b.conjugate(), &Vector3::z()),
                ));
            }
        }
    }
    let inclination = |j1: &Vector3<f64>, j2: &Vector3<f64>| {
        let (mut plus, mut minus) = (0.0, 0.0);
        for (u1, u2) in &up {
            let (a, b) = (u1.dot(j1), u2.dot(j2));
            plus += (a - b).powi(2);
            minus += (a + b).powi(2);
        }
        plus.min(minus)
    };
    if !(min_rate.is_finite() && min_rate >= 0.0) {
        return Err(Error::Value {
            arg: "min_rate",
            msg: format!("expected a non-negative rate, got {min_rate}."),
        });
    }
    let mut g = Vec::with_capacity(gyr1.len());
    for (k, (a, b)) in gyr1.iter().zip(gyr2).enumerate() {
        if a.iter().any(|x| x.is_infinite()) {
            return Err(Error::NonFinite { arg: "gyr1", row: k });
        }
        if b.iter().any(|x| x.is_infinite()) {
            return Err(Error::NonFinite { arg: "gyr2", row: k });
        }
        let (a, b) = (Vector3::from(*a), Vector3::from(*b));
        if a.iter().chain(b.iter()).all(|x| x.is_finite()) && a.norm().max(b.norm()) >= min_rate {
            g.push((a, b));
        }
    }
    if g.len() < 10 {
        return Err(Error::Value {
            arg: "gyr1",
            msg: format!(
                "expected at least 10 moving samples (rate ≥ {min_rate} rad/s in one sensor), got {}.",
                g.len()
            ),
        });
    }
    let residual = |j1: &Vector3<f64>, j2: &Vector3<f64>, a: &Vector3<f64>, b: &Vector3<f64>| {
        a.cross(j1).norm() - b.cross(j2).norm()
    };
    // d‖ω × j‖/dj = (‖ω‖² j − (ω·j) ω) / ‖ω × j‖.
    let grad = |w: &Vector3<f64>, j: &Vector3<f64>| {
        let c = w.cross(j).norm();
        if c > 1e-12 { (w * (-w.dot(j)) + j * w.norm_squared()) / c } else { Vector3::zeros() }
    };
    let cost = |j1: &Vector3<f64>, j2: &Vector3<f64>| {
        g.iter().map(|(a, b)| residual(j1, j2, a, b).powi(2)).sum::<f64>()
    };
    let starts = [
        Vector3::new(1.0, 0.0, 0.0),
        Vector3::new(0.0, 1.0, 0.0),
        Vector3::new(0.0, 0.0, 1.0),
        Vector3::new(1.0, 1.0, 1.0).normalize(),
        Vector3::new(1.0, -1.0, 1.0).normalize(),
        Vector3::new(-1.0, 1.0, 1.0).normalize(),
        Vector3::new(1.0, 1.0, -1.0).normalize(),
    ];
    let mut minima: Vec<(f64, Vector3<f64>, Vector3<f64>, f64)> = Vec::new();
    for s1 in &starts {
        for s2 in &starts {
            let (mut j1, mut j2) = (*s1, *s2);
            let mut c = cost(&j1, &j2);
            let mut lambda = 1e-3;
            let mut obs = 0.0;
            for _ in 0..60 {
                let (u1, v1) = tangent(&j1);
                let (u2, v2) = tangent(&j2);
                let mut h = Matrix6::<f64>::zeros();
                let mut r = Vector6::<f64>::zeros();
                for (a, b) in &g {
                    let e = residual(&j1, &j2, a, b);
                    let d1 = grad(a, &j1);
                    let d2 = -grad(b, &j2);
                    let jac = Vector6::new(d1.dot(&u1), d1.dot(&v1), d2.dot(&u2), d2.dot(&v2), 0.0, 0.0);
                    h += jac * jac.transpose();
                    r += jac * e;
                }
                let h4 = h.fixed_view::<4, 4>(0, 0).into_owned();
                let eig = h4.symmetric_eigenvalues();
                let (lo, hi) = (eig.min(), eig.max());
                obs = if hi > 0.0 { (lo.max(0.0) / hi).sqrt() } else { 0.0 };
                let r4 = r.fixed_rows::<4>(0).into_owned();
                let mut improved = false;
                for _ in 0..8 {
                    let damped = h4
                        + nalgebra::Matrix4::from_diagonal(&h4.diagonal()) * lambda
                        + nalgebra::Matrix4::identity() * 1e-12;
                    let Some(step) = damped.cholesky().map(|ch| ch.solve(&(-r4))) else { break };
                    let n1 = (j1 + u1 * step[0] + v1 * step[1]).normalize();
                    let n2 = (j2 + u2 * step[2] + v2 * step[3]).normalize();
                    let nc = cost(&n1, &n2);
                    if nc < c {
                        let done = c - nc < 1e-15 * c.max(1e-300);
                        (j1, j2, c) = (n1, n2, nc);
                        lambda = (lambda * 0.3).max(1e-9);
                        improved = !done;
                        break;
                    }
                    lambda *= 10.0;
                }
                if !improved {
                    break;
                }
            }
            minima.push((c, j1, j2, obs));
        }
    }
    let lowest = minima.iter().map(|m| m.0).fold(f64::INFINITY, f64::min);
    let pick = if up.is_empty() {
        minima.iter().min_by(|a, b| a.0.total_cmp(&b.0))
    } else {
        minima
            .iter()
            .filter(|m| m.0 <= 2.0 * lowest)
            .min_by(|a, b| inclination(&a.1, &a.2).total_cmp(&inclination(&b.1, &b.2)))
    };
    let Some(&(c, j1, j2, obs)) = pick else { unreachable!("at least one start") };
    if obs < MIN_OBSERVABILITY {
        return Err(Error::Value {
            arg: "gyr1",
            msg: format!(
                "the movement leaves the hinge axis unobservable (observability {obs:.3} < {MIN_OBSERVABILITY}): \
                 both segments must rotate about more than the hinge axis, e.g. move the upper arm while flexing."
            ),
        });
    }
    Ok(HingeAxis {
        j1: j1.into(),
        j2: j2.into(),
        rms: (c / g.len() as f64).sqrt(),
        observability: obs,
        samples: g.len(),
    })
}

/// A flexion axis from the distal segment's long axis over a movement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FlexionAxis {
    /// The unit axis, in the frame the directions were given in (sign as the reference's).
    pub axis: Vec3,
    /// RMS of the directions' component along the axis (the sine of their distance from the plane).
    pub rms: f64,
    /// Observability: √(middle / largest eigenvalue) of the directions' second moment (0: the
    /// distal segment never left one direction; refused below [`MIN_OBSERVABILITY`]).
    pub observability: f64,
    /// Samples used.
    pub samples: usize,
}

/// The flexion axis of a joint whose distal segment's long axis moves in a plane of the
/// proximal segment (the elbow: the forearm's long axis stays perpendicular to the flexion
/// axis, `v·j = sin κ ≈ 0`, whatever the pronation): the normal of the plane through the
/// origin that best fits the distal long axis `v` expressed in the proximal frame — the
/// eigenvector of `Σ v vᵀ` with the smallest eigenvalue (the planar case of the functional
/// axis methods, e.g. Laidig, Müller & Seel 2017's constraint `j₁ ⟂ j₂` with the pronation axis
/// known). Rows whose `v` is within `min_angle` (rad) of `reference_long` (the proximal long
/// axis: the joint extended, where the plane is not seen) are left out, as are NaN rows. The
/// sign follows `reference`. An error when the distal segment never moves out of one direction.
pub fn flexion_axis(
    v: &[Vec3],
    reference: &Vec3,
    reference_long: &Vec3,
    min_angle: f64,
) -> Result<FlexionAxis> {
    let r = Vector3::from(*reference);
    let l = Vector3::from(*reference_long);
    for (arg, x) in [("reference", &r), ("reference_long", &l)] {
        if !(x.norm().is_finite() && x.norm() > 0.0) {
            return Err(Error::ZeroNorm { arg, row: 0 });
        }
    }
    let l = l.normalize();
    let cos_min = min_angle.cos();
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    let mut n = 0usize;
    for (k, x) in v.iter().enumerate() {
        if x.iter().any(|a| a.is_infinite()) {
            return Err(Error::NonFinite { arg: "v", row: k });
        }
        let x = Vector3::from(*x);
        let nx = x.norm();
        if !(nx.is_finite() && nx > 0.0) {
            continue;
        }
        let x = x / nx;
        if x.dot(&l) > cos_min {
            continue;
        }
        m += x * x.transpose();
        n += 1;
    }
    if n < 10 {
        return Err(Error::Value {
            arg: "v",
            msg: format!(
                "expected at least 10 samples with the joint flexed by more than {:.0}°, got {n}: flex the joint.",
                min_angle.to_degrees()
            ),
        });
    }
    let e = (m / n as f64).symmetric_eigen();
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|a, b| e.eigenvalues[*a].total_cmp(&e.eigenvalues[*b]));
    let (lo, mid, hi) = (e.eigenvalues[idx[0]], e.eigenvalues[idx[1]], e.eigenvalues[idx[2]]);
    let obs = if hi > 0.0 { (mid.max(0.0) / hi).sqrt() } else { 0.0 };
    if obs < MIN_OBSERVABILITY {
        return Err(Error::Value {
            arg: "v",
            msg: format!(
                "the movement leaves the flexion axis unobservable (observability {obs:.3} < {MIN_OBSERVABILITY}): \
                 flex the joint through a range of angles."
            ),
        });
    }
    let mut a: Vector3<f64> = e.eigenvectors.column(idx[0]).into_owned();
    if a.dot(&r) < 0.0 {
        a = -a;
    }
    Ok(FlexionAxis { axis: a.into(), rms: lo.max(0.0).sqrt(), observability: obs, samples: n })
}

/// The elbow's flexion axis and the forearm sensor's relative heading, fitted together.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ElbowAxis {
    /// The flexion axis in the upper-arm sensor's frame (as [`FlexionAxis`]).
    pub axis: FlexionAxis,
    /// `δ` (rad, in [−π, π)): `Rz(δ) ⊗ q_forearm` is in the upper-arm sensor's reference.
    pub delta: f64,
    /// How sharply the movement fixes `δ`: 1 − (best residual / median residual over all
    /// headings); near 0 the heading is not determined (refused below [`MIN_OBSERVABILITY`]).
    pub heading_contrast: f64,
}

/// The elbow's flexion axis `j₁` (upper-arm sensor frame, from `q1` = `q_upper_arm`) together with the heading offset `δ`
/// of the forearm sensor's reference, from 6D orientations over a free movement: the 2-DoF
/// elbow keeps the forearm's long (pronation) axis `j₂` perpendicular to the flexion axis
/// (Laidig, Müller & Seel 2017; Laidig et al. 2019), `j₁·(q₁* Rz(δ) q₂ j₂) = 0`. For each `δ`
/// the best `j₁` is [`flexion_axis`]'s plane normal; `δ` minimises its residual (a 0.5° grid,
/// then golden-section search), so both come from one least-squares cost. `j2` is the forearm's
/// long axis in its sensor frame (e.g. the accelerometer's direction in a hanging pose),
/// `reference` and `reference_long` the upper arm's expected flexion and long axes (from a
/// static pose: signs, and rows near extension left out, see [`flexion_axis`]). `δ` is searched
/// in `delta_range = (centre, half_width)` (rad): on real arms the cost has spurious minima far
/// from the heading a static pose implies, so the caller bounds it (`(0, π)`: anywhere).
pub fn elbow_axis(
    q1: &[Quat],
    q2: &[Quat],
    j2: &Vec3,
    reference: &Vec3,
    reference_long: &Vec3,
    min_angle: f64,
    delta_range: (f64, f64),
) -> Result<ElbowAxis> {
    let (centre, half) = delta_range;
    if !(centre.is_finite() && half.is_finite() && half > 0.0) {
        return Err(Error::Value {
            arg: "delta_range",
            msg: format!("expected a finite centre and a positive half-width, got ({centre}, {half})."),
        });
    }
    if q1.len() != q2.len() {
        return Err(Error::Length { args: ("q_upper_arm", "q_forearm"), got: (q1.len(), q2.len()) });
    }
    let a2 = Vector3::from(*j2);
    if !(a2.norm().is_finite() && a2.norm() > 0.0) {
        return Err(Error::ZeroNorm { arg: "j2", row: 0 });
    }
    let a2 = a2.normalize();
    // Per row, the forearm axis in the upper-arm sensor frame is R1ᵀ Rz(δ) u with u = R2 j2.
    let mut rows = Vec::with_capacity(q1.len());
    for (k, (p, q)) in q1.iter().zip(q2).enumerate() {
        if p.iter().any(|x| x.is_infinite()) {
            return Err(Error::NonFinite { arg: "q_upper_arm", row: k });
        }
        if q.iter().any(|x| x.is_infinite()) {
            return Err(Error::NonFinite { arg: "q_forearm", row: k });
        }
        if !(p.iter().chain(q.iter()).all(|x| x.is_finite())) {
            continue;
        }
        let (a, b) = (unit(&quat(p)), unit(&quat(q)));
        if !(a.w.is_finite() && b.w.is_finite()) {
            return Err(Error::ZeroNorm {
                arg: if a.w.is_finite() { "q_forearm" } else { "q_upper_arm" },
                row: k,
            });
        }
        rows.push((a.conjugate(), rotate_vec(&b, &a2)));
    }
    let directions = |d: f64| -> Vec<Vec3> {
        let (s, c) = d.sin_cos();
        rows.iter()
            .map(|(r1, u)| rotate_vec(r1, &Vector3::new(c * u.x - s * u.y, s * u.x + c * u.y, u.z)).into())
            .collect()
    };
    let fit = |d: f64| flexion_axis(&directions(d), reference, reference_long, min_angle);
    let score = |d: f64| fit(d).map(|f| f.rms).unwrap_or(f64::INFINITY);
    if rows.len() < 10 {
        return Err(Error::Value {
            arg: "q_upper_arm",
            msg: format!("expected at least 10 samples with both sensors, got {}.", rows.len()),
        });
    }
    let half = half.min(PI);
    let steps = ((2.0 * half) / (PI / 360.0)).ceil().max(2.0) as usize;
    let grid: Vec<(f64, f64)> = (0..=steps)
        .map(|i| centre - half + 2.0 * half * i as f64 / steps as f64)
        .map(|d| (d, score(d)))
        .collect();
    let Some(&(d0, _)) = grid.iter().min_by(|a, b| a.1.total_cmp(&b.1)) else { unreachable!("a grid") };
    let (mut lo, mut hi) = (d0 - PI / 360.0, d0 + PI / 360.0);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..40 {
        let (x1, x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
        if score(x1) < score(x2) { hi = x2 } else { lo = x1 }
    }
    let d = 0.5 * (lo + hi);
    // Too few flexed rows or no plane: the movement is at fault, named as the forearm's.
    let axis = fit(d).map_err(|e| match e {
        Error::Value { arg: "v", msg } => Error::Value { arg: "q_forearm", msg },
        e => e,
    })?;
    let mut finite: Vec<f64> = grid.iter().map(|x| x.1).filter(|x| x.is_finite()).collect();
    finite.sort_by(f64::total_cmp);
    let median = finite.get(finite.len() / 2).copied().unwrap_or(f64::INFINITY);
    let contrast = if median.is_finite() && median > 0.0 { 1.0 - axis.rms / median } else { 0.0 };
    if contrast < MIN_OBSERVABILITY {
        return Err(Error::Value {
            arg: "q_upper_arm",
            msg: format!(
                "the movement leaves the forearm's heading unobservable (contrast {contrast:.3} < {MIN_OBSERVABILITY}): \
                 flex the elbow with the upper arm in several directions."
            ),
        });
    }
    Ok(ElbowAxis { axis, delta: (d + PI).rem_euclid(2.0 * PI) - PI, heading_contrast: contrast })
}

/// The heading offset between two sensors' reference frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Heading {
    /// `δ` (rad, in [−π, π)): `Rz(δ) ⊗ q₂` is sensor 2's orientation in sensor 1's reference.
    pub delta: f64,
    /// RMS of the constraint residual at `δ` (cosine units).
    pub rms: f64,
    /// Excitation: RMS over samples of the constraint's sensitivity to `δ` (0: the axes are
    /// vertical all the time and `δ` is not observable; below 0.1 the result is poorly determined).
    pub excitation: f64,
    /// Samples used.
    pub samples: usize,
    /// The cosine of the two axes' angle: given, or fitted with `δ` ([`heading_from_axes`]).
    pub cos_angle: f64,
}

/// The heading offset of sensor 2's reference frame against sensor 1's from the 2-DoF joint
/// constraint `(q₁ j₁)·Rz(δ)(q₂ j₂) = cos_angle` (see the module docs), constant over the
/// rows given (NaN rows skipped). `j1` is the flexion axis in sensor 1's frame, `j2` the
/// pronation axis in sensor 2's frame; `cos_angle` the cosine of the angle between them
/// (0 for ISB's perpendicular axes, `sin` of the carrying angle in the Z–X–Y model).
/// Orientations are in ENU (rotation about global z).
pub fn relative_heading(q1: &[Quat], q2: &[Quat], j1: &Vec3, j2: &Vec3, cos_angle: f64) -> Result<Heading> {
    heading_from_axes(q1, q2, j1, j2, Some(cos_angle))
}

/// The 2-DoF constraint's terms for one row: with `a = q₁ j₁` and `b = q₂ j₂` (global),
/// `a·Rz(δ) b = C cos δ + S sin δ + Z`; returns `(C, S, Z)`.
pub fn constraint_terms(a: &Vector3<f64>, b: &Vector3<f64>) -> (f64, f64, f64) {
    (a.x * b.x + a.y * b.y, a.y * b.x - a.x * b.y, a.z * b.z)
}

/// [`relative_heading`] for any 2-DoF joint whose two axes' angle is known (`Some(cos)`) or
/// not (`None`: the constant `cos` is fitted with `δ`, i.e. the residual's mean is removed);
/// [`Heading::cos_angle`] reports the value used.
pub fn heading_from_axes(
    q1: &[Quat],
    q2: &[Quat],
    j1: &Vec3,
    j2: &Vec3,
    cos_angle: Option<f64>,
) -> Result<Heading> {
    if q1.len() != q2.len() {
        return Err(Error::Length { args: ("q1", "q2"), got: (q1.len(), q2.len()) });
    }
    let (a1, a2) = (Vector3::from(*j1), Vector3::from(*j2));
    for (arg, v) in [("j1", &a1), ("j2", &a2)] {
        if !(v.norm().is_finite() && v.norm() > 0.0) {
            return Err(Error::ZeroNorm { arg, row: 0 });
        }
    }
    let (a1, a2) = (a1.normalize(), a2.normalize());
    if let Some(c) = cos_angle
        && !(c.is_finite() && c.abs() <= 1.0)
    {
        return Err(Error::Value {
            arg: "cos_angle",
            msg: format!("expected a cosine in [−1, 1], got {c}."),
        });
    }
    let known = cos_angle.unwrap_or(0.0);
    // Per sample: C cos δ + S sin δ + Z = cos_angle.
    let mut terms = Vec::with_capacity(q1.len());
    for (k, (p, q)) in q1.iter().zip(q2).enumerate() {
        if p.iter().any(|x| x.is_infinite()) {
            return Err(Error::NonFinite { arg: "q1", row: k });
        }
        if q.iter().any(|x| x.is_infinite()) {
            return Err(Error::NonFinite { arg: "q2", row: k });
        }
        if !(p.iter().chain(q.iter()).all(|x| x.is_finite())) {
            continue;
        }
        let a = rotate_vec(&unit(&quat(p)), &a1);
        let b = rotate_vec(&unit(&quat(q)), &a2);
        if !(a.x.is_finite() && b.x.is_finite()) {
            return Err(Error::ZeroNorm { arg: if a.x.is_finite() { "q2" } else { "q1" }, row: k });
        }
        let t = constraint_terms(&a, &b);
        terms.push((t.0, t.1, t.2 - known));
    }
    if terms.len() < 10 {
        return Err(Error::Value {
            arg: "q1",
            msg: format!("expected at least 10 samples with both sensors, got {}.", terms.len()),
        });
    }
    let n = terms.len() as f64;
    // An unknown angle: each term less its mean (the least-squares constant is the mean residual).
    let means = terms.iter().fold((0.0, 0.0, 0.0), |m, t| (m.0 + t.0 / n, m.1 + t.1 / n, m.2 + t.2 / n));
    if cos_angle.is_none() {
        for t in &mut terms {
            *t = (t.0 - means.0, t.1 - means.1, t.2 - means.2);
        }
    }
    let f = |d: f64| {
        let (s, c) = d.sin_cos();
        terms.iter().map(|(cc, ss, z)| (cc * c + ss * s + z).powi(2)).sum::<f64>()
    };
    // A grid, then Newton on the best cell (f is smooth and 2π-periodic).
    let grid = 720;
    let mut d = (0..grid)
        .map(|i| -PI + 2.0 * PI * i as f64 / grid as f64)
        .min_by(|x, y| f(*x).total_cmp(&f(*y)))
        .unwrap_or(0.0);
    for _ in 0..30 {
        let (s, c) = d.sin_cos();
        let (mut g1, mut g2) = (0.0, 0.0);
        for (cc, ss, z) in &terms {
            let e = cc * c + ss * s + z;
            let de = -cc * s + ss * c;
            let dde = -cc * c - ss * s;
            g1 += e * de;
            g2 += de * de + e * dde;
        }
        let step = if g2 > 0.0 { -g1 / g2 } else { -g1.signum() * 0.01 };
        let step = step.clamp(-0.05, 0.05);
        d += step;
        if step.abs() < 1e-13 {
            break;
        }
    }
    let (s, c) = d.sin_cos();
    let excitation = (terms.iter().map(|(cc, ss, _)| (-cc * s + ss * c).powi(2)).sum::<f64>() / n).sqrt();
    let d = (d + PI).rem_euclid(2.0 * PI) - PI;
    let fitted = match cos_angle {
        Some(c) => c,
        None => (means.0 * d.cos() + means.1 * d.sin() + means.2).clamp(-1.0, 1.0),
    };
    Ok(Heading { delta: d, rms: (f(d) / n).sqrt(), excitation, samples: terms.len(), cos_angle: fitted })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::joints::{Joint, Side, rotation_of};
    use crate::rotation::quaternion::from_axis_angle_unit;

    #[test]
    fn static_pose_recovers_mounts() {
        let m_true = [0.8, 0.3, -0.4, 0.3];
        let mt = unit(&quat(&m_true));
        let t = quat(&upright(&[1.0, 1.0, 0.0]).unwrap());
        let pose = rotation_of(Joint::Shoulder, Side::Right, &[0.0, 1.5, 0.0]);
        let s = row(&(t * quat(&pose) * mt));
        let m = static_pose(&[s], &[pose], &[1.0, 1.0, 0.0]).unwrap();
        assert!(rotation_angle(&(quat(&m[0]).conjugate() * mt)) < 1e-12);
        assert!(static_pose(&[s], &[pose], &[0.0, 0.0, 1.0]).is_err());
    }

    #[test]
    fn relative_heading_recovers_an_offset() {
        let delta = 0.7;
        let (j1, j2) = (Vector3::z(), Vector3::y());
        let off = from_axis_angle_unit(&Vector3::z(), -delta);
        let mut q1 = vec![];
        let mut q2 = vec![];
        for k in 0..300 {
            let t = k as f64 * 0.02;
            let ua = row(&(quat(&rotation_of(
                Joint::Shoulder,
                Side::Right,
                &[0.5 * t.sin(), 0.8 + 0.5 * (1.3 * t).sin(), 0.3],
            ))));
            let fa = quat(&ua)
                * quat(&rotation_of(Joint::Elbow, Side::Right, &[1.0 + 0.8 * (0.7 * t).sin(), 0.0, t.cos()]));
            q1.push(ua);
            q2.push(row(&(off * fa)));
        }
        let h = relative_heading(&q1, &q2, &j1.into(), &j2.into(), 0.0).unwrap();
        assert!((h.delta - delta).abs() < 1e-9, "{h:?}");
        assert!(h.excitation > 0.1);
    }

    #[test]
    fn hinge_needs_both_segments_moving() {
        let g1 = vec![[0.0, 0.0, 0.001]; 100];
        let g2: Vec<Vec3> = (0..100).map(|k| [0.0, 0.0, (k as f64 * 0.1).sin() + 0.001]).collect();
        assert!(matches!(hinge_axis(&g1, &g2, 0.0), Err(Error::Value { arg: "gyr1", .. })));
    }
    #[test]
    fn flexion_axis_is_the_plane_normal() {
        let j = Vector3::new(0.3, -0.2, 0.9).normalize();
        let (u, w) = tangent(&j);
        let v: Vec<Vec3> =
            (0..200).map(|k| (u * (k as f64 * 0.01).cos() + w * (k as f64 * 0.01).sin()).into()).collect();
        let f = flexion_axis(&v, &[0.0, 0.0, 1.0], &u.into(), 0.1).unwrap();
        assert!(Vector3::from(f.axis).dot(&j) > 1.0 - 1e-12 && f.rms < 1e-7, "{f:?}");
        let fixed = vec![<[f64; 3]>::from(w); 50];
        assert!(flexion_axis(&fixed, &[0.0, 0.0, 1.0], &u.into(), 0.1).is_err());
    }
    #[test]
    fn elbow_axis_recovers_the_axis_and_the_heading() {
        let m1 = unit(&quat(&[0.8, 0.3, -0.4, 0.3]));
        let m2 = unit(&quat(&[0.5, -0.5, 0.4, 0.6]));
        let delta = 1.2;
        let off = from_axis_angle_unit(&Vector3::z(), -delta);
        let (mut q1, mut q2) = (vec![], vec![]);
        for k in 0..1500 {
            let t = k as f64 * 0.01;
            let ua = quat(&rotation_of(
                Joint::Shoulder,
                Side::Right,
                &[0.7 * (0.3 * t).sin(), 0.8 + 0.6 * (0.45 * t).sin(), 0.4 * (0.2 * t).cos()],
            ));
            let fa = ua
                * quat(&rotation_of(
                    Joint::Elbow,
                    Side::Right,
                    &[1.0 + 0.9 * (0.7 * t).sin(), 0.0, (1.1 * t).cos()],
                ));
            q1.push(row(&(ua * m1)));
            q2.push(row(&(off * fa * m2)));
        }
        let z1 = rotate_vec(&m1.conjugate(), &Vector3::z());
        let y1 = rotate_vec(&m1.conjugate(), &Vector3::y());
        let y2 = rotate_vec(&m2.conjugate(), &Vector3::y());
        let tilt = from_axis_angle_unit(&Vector3::new(1.0, 1.0, 0.0).normalize(), 0.35);
        let e = elbow_axis(&q1, &q2, &y2.into(), &rotate_vec(&tilt, &z1).into(), &y1.into(), 0.2, (0.0, PI))
            .unwrap();
        assert!(Vector3::from(e.axis.axis).dot(&z1) > 1.0 - 1e-9, "{e:?}");
        assert!((e.delta - delta).abs() < 1e-6 && e.heading_contrast > 0.5, "{e:?}");
    }
}
