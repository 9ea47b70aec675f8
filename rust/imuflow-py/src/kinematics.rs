//! Bindings of `imuflow::kinematics` and `imuflow::simulate::arm`.

use crate::convert::{arg, flat, opt_arg, rows, run, to_array};
use imuflow::kinematics::{calibration as cal, chain, joints, metrics};
use imuflow::simulate::arm;
use numpy::{PyArray1, PyArray2, PyReadonlyArrayDyn};
use pyo3::prelude::*;

type In<'py> = PyReadonlyArrayDyn<'py, f64>;
type Arr<'py> = Bound<'py, PyArray2<f64>>;
type Flags<'py> = Bound<'py, PyArray1<bool>>;

fn side(s: &str) -> PyResult<joints::Side> {
    joints::Side::parse(s).map_err(crate::errors::to_py)
}

fn joint(s: &str) -> PyResult<joints::Joint> {
    joints::Joint::parse(s).map_err(crate::errors::to_py)
}

fn one<const K: usize>(a: &In<'_>, name: &str) -> PyResult<[f64; K]> {
    rows::<K>(a, name)?
        .first()
        .copied()
        .ok_or_else(|| crate::errors::ShapeError::new_err(format!("Expected `{name}` to have {K} values.")))
}

fn lengths(l: (f64, f64, f64)) -> chain::Lengths {
    chain::Lengths { upper_arm: l.0, forearm: l.1, hand: l.2 }
}

#[pyfunction]
fn kin_joint_angles<'py>(
    py: Python<'py>,
    joint_name: &Bound<'py, PyAny>,
    side_name: &Bound<'py, PyAny>,
    proximal: &Bound<'py, PyAny>,
    distal: &Bound<'py, PyAny>,
    gimbal_tol: &Bound<'py, PyAny>,
) -> PyResult<(Arr<'py>, Flags<'py>, Flags<'py>)> {
    let joint_name: &str = arg(joint_name, "joint_name")?;
    let side_name: &str = arg(side_name, "side_name")?;
    let proximal: In<'py> = arg(proximal, "proximal")?;
    let distal: In<'py> = arg(distal, "distal")?;
    let gimbal_tol: f64 = arg(gimbal_tol, "gimbal_tol")?;
    let (j, s) = (joint(joint_name)?, side(side_name)?);
    let (p, d) = (rows::<4>(&proximal, "proximal")?, rows::<4>(&distal, "distal")?);
    let r = run(py, || joints::joint_angles(j, s, p, d, gimbal_tol))?;
    Ok((to_array(py, r.angles)?, PyArray1::from_vec(py, r.gimbal), PyArray1::from_vec(py, r.missing)))
}

#[pyfunction]
fn kin_distal_from_angles<'py>(
    py: Python<'py>,
    joint_name: &Bound<'py, PyAny>,
    side_name: &Bound<'py, PyAny>,
    proximal: &Bound<'py, PyAny>,
    angles: &Bound<'py, PyAny>,
) -> PyResult<Arr<'py>> {
    let joint_name: &str = arg(joint_name, "joint_name")?;
    let side_name: &str = arg(side_name, "side_name")?;
    let proximal: In<'py> = arg(proximal, "proximal")?;
    let angles: In<'py> = arg(angles, "angles")?;
    let (j, s) = (joint(joint_name)?, side(side_name)?);
    let (p, a) = (rows::<4>(&proximal, "proximal")?, rows::<3>(&angles, "angles")?);
    to_array(py, run(py, || joints::distal_from_angles(j, s, p, a))?)
}

#[pyfunction]
#[pyo3(signature = (trunk, upper_arm, forearm, hand, segment_lengths, shoulder))]
fn kin_forward<'py>(
    py: Python<'py>,
    trunk: &Bound<'py, PyAny>,
    upper_arm: &Bound<'py, PyAny>,
    forearm: &Bound<'py, PyAny>,
    hand: Option<&Bound<'py, PyAny>>,
    segment_lengths: &Bound<'py, PyAny>,
    shoulder: &Bound<'py, PyAny>,
) -> PyResult<Arr<'py>> {
    let trunk: In<'py> = arg(trunk, "trunk")?;
    let upper_arm: In<'py> = arg(upper_arm, "upper_arm")?;
    let forearm: In<'py> = arg(forearm, "forearm")?;
    let hand: Option<In<'py>> = opt_arg(hand, "hand")?;
    let segment_lengths: (f64, f64, f64) = arg(segment_lengths, "segment_lengths")?;
    let shoulder: In<'py> = arg(shoulder, "shoulder")?;
    let (t, u, f) =
        (rows::<4>(&trunk, "trunk")?, rows::<4>(&upper_arm, "upper_arm")?, rows::<4>(&forearm, "forearm")?);
    let h = hand.as_ref().map(|h| rows::<4>(h, "hand")).transpose()?;
    let s = one::<3>(&shoulder, "shoulder")?;
    let l = lengths(segment_lengths);
    to_array(py, run(py, || chain::forward(t, u, f, h, &l, s))?.rows)
}

#[pyfunction]
#[pyo3(signature = (shoulder, elbow, wrist, segment_lengths))]
fn kin_planar<'py>(
    py: Python<'py>,
    shoulder: &Bound<'py, PyAny>,
    elbow: &Bound<'py, PyAny>,
    wrist: Option<&Bound<'py, PyAny>>,
    segment_lengths: &Bound<'py, PyAny>,
) -> PyResult<Vec<Arr<'py>>> {
    let shoulder: In<'py> = arg(shoulder, "shoulder")?;
    let elbow: In<'py> = arg(elbow, "elbow")?;
    let wrist: Option<In<'py>> = opt_arg(wrist, "wrist")?;
    let segment_lengths: (f64, f64, f64) = arg(segment_lengths, "segment_lengths")?;
    let (s, e) = (flat(&shoulder, "shoulder")?, flat(&elbow, "elbow")?);
    let w = wrist.as_ref().map(|w| flat(w, "wrist")).transpose()?;
    let l = lengths(segment_lengths);
    let out = run(py, || chain::planar(s, e, w, &l))?;
    out.into_iter().map(|v| to_array(py, v)).collect()
}

#[pyfunction]
fn kin_still_mean<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    max_spread: &Bound<'py, PyAny>,
) -> PyResult<(Arr<'py>, f64)> {
    let q: In<'py> = arg(q, "q")?;
    let max_spread: f64 = arg(max_spread, "max_spread")?;
    let q = rows::<4>(&q, "q")?;
    let (m, s) = run(py, || cal::still_mean(q, "q", max_spread))?;
    Ok((to_array(py, vec![m])?, s))
}

#[pyfunction]
fn kin_stillest_window(
    py: Python<'_>,
    gyr: &Bound<'_, PyAny>,
    duration: &Bound<'_, PyAny>,
    rate: &Bound<'_, PyAny>,
) -> PyResult<(usize, usize, f64)> {
    let gyr: Vec<In<'_>> = arg(gyr, "gyr")?;
    let duration: f64 = arg(duration, "duration")?;
    let rate: f64 = arg(rate, "rate")?;
    let g = gyr.iter().map(|g| rows::<3>(g, "gyr")).collect::<PyResult<Vec<_>>>()?;
    run(py, || cal::stillest_window(&g, duration, rate))
}

#[pyfunction]
fn kin_upright<'py>(py: Python<'py>, forward: &Bound<'py, PyAny>) -> PyResult<Arr<'py>> {
    let forward: In<'py> = arg(forward, "forward")?;
    let f = one::<3>(&forward, "forward")?;
    to_array(py, vec![run(py, || cal::upright(&f))?])
}

#[pyfunction]
fn kin_static_pose<'py>(
    py: Python<'py>,
    sensors: &Bound<'py, PyAny>,
    pose: &Bound<'py, PyAny>,
    forward: &Bound<'py, PyAny>,
) -> PyResult<Arr<'py>> {
    let sensors: In<'py> = arg(sensors, "sensors")?;
    let pose: In<'py> = arg(pose, "pose")?;
    let forward: In<'py> = arg(forward, "forward")?;
    let (s, p, f) =
        (rows::<4>(&sensors, "sensors")?, rows::<4>(&pose, "pose")?, one::<3>(&forward, "forward")?);
    to_array(py, run(py, || cal::static_pose(s, p, &f))?)
}

#[pyfunction]
fn kin_mount_from_axes<'py>(
    py: Python<'py>,
    y: &Bound<'py, PyAny>,
    z: &Bound<'py, PyAny>,
) -> PyResult<Arr<'py>> {
    let y: In<'py> = arg(y, "y")?;
    let z: In<'py> = arg(z, "z")?;
    let (y, z) = (one::<3>(&y, "y")?, one::<3>(&z, "z")?);
    to_array(py, vec![run(py, || cal::mount_from_axes(&y, &z))?])
}

#[pyfunction]
#[pyo3(signature = (gyr1, gyr2, min_rate, q1=None, q2=None))]
fn kin_hinge_axis<'py>(
    py: Python<'py>,
    gyr1: &Bound<'py, PyAny>,
    gyr2: &Bound<'py, PyAny>,
    min_rate: &Bound<'py, PyAny>,
    q1: Option<&Bound<'py, PyAny>>,
    q2: Option<&Bound<'py, PyAny>>,
) -> PyResult<(Arr<'py>, Arr<'py>, f64, f64, usize)> {
    let gyr1: In<'py> = arg(gyr1, "gyr1")?;
    let gyr2: In<'py> = arg(gyr2, "gyr2")?;
    let min_rate: f64 = arg(min_rate, "min_rate")?;
    let q1: Option<In<'py>> = opt_arg(q1, "q1")?;
    let q2: Option<In<'py>> = opt_arg(q2, "q2")?;
    let (a, b) = (rows::<3>(&gyr1, "gyr1")?, rows::<3>(&gyr2, "gyr2")?);
    let q = match (&q1, &q2) {
        (Some(x), Some(y)) => Some((rows::<4>(x, "q1")?, rows::<4>(y, "q2")?)),
        _ => None,
    };
    let h = run(py, || cal::hinge_axis_with(a, b, min_rate, q))?;
    Ok((to_array(py, vec![h.j1])?, to_array(py, vec![h.j2])?, h.rms, h.observability, h.samples))
}

/// The 2-DoF heading; `cos_angle` `None` fits the axes' cosine with it (`heading_from_axes`).
#[pyfunction]
#[pyo3(signature = (q1, q2, j1, j2, cos_angle))]
fn kin_relative_heading<'py>(
    py: Python<'py>,
    q1: &Bound<'py, PyAny>,
    q2: &Bound<'py, PyAny>,
    j1: &Bound<'py, PyAny>,
    j2: &Bound<'py, PyAny>,
    cos_angle: Option<&Bound<'py, PyAny>>,
) -> PyResult<(f64, f64, f64, usize, f64)> {
    let q1: In<'py> = arg(q1, "q1")?;
    let q2: In<'py> = arg(q2, "q2")?;
    let j1: In<'py> = arg(j1, "j1")?;
    let j2: In<'py> = arg(j2, "j2")?;
    let cos_angle: Option<f64> = opt_arg(cos_angle, "cos_angle")?;
    let (a, b) = (rows::<4>(&q1, "q1")?, rows::<4>(&q2, "q2")?);
    let (j1, j2) = (one::<3>(&j1, "j1")?, one::<3>(&j2, "j2")?);
    let names = [("q1", "q_upper_arm"), ("q2", "q_forearm"), ("cos_angle", "carrying_angle")];
    let h = run(py, || cal::heading_from_axes(a, b, &j1, &j2, cos_angle).map_err(|e| e.renamed(&names)))?;
    Ok((h.delta, h.rms, h.excitation, h.samples, h.cos_angle))
}

#[pyfunction]
fn kin_flexion_axis<'py>(
    py: Python<'py>,
    v: &Bound<'py, PyAny>,
    reference: &Bound<'py, PyAny>,
    reference_long: &Bound<'py, PyAny>,
    min_angle: &Bound<'py, PyAny>,
) -> PyResult<([f64; 3], f64, f64, usize)> {
    let v: In<'py> = arg(v, "v")?;
    let reference: In<'py> = arg(reference, "reference")?;
    let reference_long: In<'py> = arg(reference_long, "reference_long")?;
    let min_angle: f64 = arg(min_angle, "min_angle")?;
    let v = rows::<3>(&v, "v")?;
    let (r, l) = (one::<3>(&reference, "reference")?, one::<3>(&reference_long, "reference_long")?);
    let f = run(py, || cal::flexion_axis(v, &r, &l, min_angle))?;
    Ok((f.axis, f.rms, f.observability, f.samples))
}

#[pyfunction]
#[allow(clippy::too_many_arguments)] // the core function's arguments, one by one
fn kin_elbow_axis<'py>(
    py: Python<'py>,
    q1: &Bound<'py, PyAny>,
    q2: &Bound<'py, PyAny>,
    j2: &Bound<'py, PyAny>,
    reference: &Bound<'py, PyAny>,
    reference_long: &Bound<'py, PyAny>,
    min_angle: &Bound<'py, PyAny>,
    delta_range: &Bound<'py, PyAny>,
) -> PyResult<([f64; 3], f64, f64, usize, f64, f64)> {
    let q1: In<'py> = arg(q1, "q1")?;
    let q2: In<'py> = arg(q2, "q2")?;
    let j2: In<'py> = arg(j2, "j2")?;
    let reference: In<'py> = arg(reference, "reference")?;
    let reference_long: In<'py> = arg(reference_long, "reference_long")?;
    let min_angle: f64 = arg(min_angle, "min_angle")?;
    let delta_range: (f64, f64) = arg(delta_range, "delta_range")?;
    let (a, b) = (rows::<4>(&q1, "q_upper_arm")?, rows::<4>(&q2, "q_forearm")?);
    let j2 = one::<3>(&j2, "j2")?;
    let (r, l) = (one::<3>(&reference, "reference")?, one::<3>(&reference_long, "reference_long")?);
    let e = run(py, || cal::elbow_axis(a, b, &j2, &r, &l, min_angle, delta_range))?;
    Ok((e.axis.axis, e.axis.rms, e.axis.observability, e.axis.samples, e.delta, e.heading_contrast))
}

#[pyfunction]
#[allow(clippy::type_complexity)] // the binding's flat tuple, named in the Python face
fn kin_hinge_angle<'py>(
    py: Python<'py>,
    q1: &Bound<'py, PyAny>,
    q2: &Bound<'py, PyAny>,
    j1: &Bound<'py, PyAny>,
    j2: &Bound<'py, PyAny>,
    zero: &Bound<'py, PyAny>,
    window: Option<&Bound<'py, PyAny>>,
) -> PyResult<(Bound<'py, PyArray1<f64>>, f64, bool, f64, f64)> {
    let q1: In<'py> = arg(q1, "q1")?;
    let q2: In<'py> = arg(q2, "q2")?;
    let j1: In<'py> = arg(j1, "j1")?;
    let j2: In<'py> = arg(j2, "j2")?;
    let zero: (usize, usize) = arg(zero, "zero")?;
    let window: Option<usize> = opt_arg(window, "window")?;
    let (a, b) = (rows::<4>(&q1, "q_proximal")?, rows::<4>(&q2, "q_distal")?);
    let (j1, j2) = (one::<3>(&j1, "j1")?, one::<3>(&j2, "j2")?);
    let h = run(py, || joints::hinge_angle(a, b, &j1, &j2, zero.0..zero.1, window))?;
    Ok((PyArray1::from_vec(py, h.angle), h.delta, h.flipped, h.excitation, h.rms))
}

#[pyfunction]
#[allow(clippy::type_complexity)] // the binding's flat tuple, named in the Python face
#[pyo3(signature = (q1, q2, j1, j2, cos_angle, zero, window))]
fn kin_two_dof_angles<'py>(
    py: Python<'py>,
    q1: &Bound<'py, PyAny>,
    q2: &Bound<'py, PyAny>,
    j1: &Bound<'py, PyAny>,
    j2: &Bound<'py, PyAny>,
    cos_angle: Option<&Bound<'py, PyAny>>,
    zero: &Bound<'py, PyAny>,
    window: Option<&Bound<'py, PyAny>>,
) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>, f64, f64, f64, f64)> {
    let q1: In<'py> = arg(q1, "q1")?;
    let q2: In<'py> = arg(q2, "q2")?;
    let j1: In<'py> = arg(j1, "j1")?;
    let j2: In<'py> = arg(j2, "j2")?;
    let cos_angle: Option<f64> = opt_arg(cos_angle, "cos_angle")?;
    let zero: (usize, usize) = arg(zero, "zero")?;
    let window: Option<usize> = opt_arg(window, "window")?;
    let (a, b) = (rows::<4>(&q1, "q_proximal")?, rows::<4>(&q2, "q_distal")?);
    let (j1, j2) = (one::<3>(&j1, "j1")?, one::<3>(&j2, "j2")?);
    let h = run(py, || joints::two_dof_angles(a, b, &j1, &j2, cos_angle, zero.0..zero.1, window))?;
    Ok((
        to_array(py, h.angles)?,
        PyArray1::from_vec(py, h.residual),
        h.delta,
        h.cos_angle,
        h.excitation,
        h.rms,
    ))
}

#[pyfunction]
fn kin_spherical<'py>(
    py: Python<'py>,
    q1: &Bound<'py, PyAny>,
    q2: &Bound<'py, PyAny>,
    delta: &Bound<'py, PyAny>,
    zero: &Bound<'py, PyAny>,
) -> PyResult<Arr<'py>> {
    let q1: In<'py> = arg(q1, "q1")?;
    let q2: In<'py> = arg(q2, "q2")?;
    let delta: f64 = arg(delta, "delta")?;
    let zero: (usize, usize) = arg(zero, "zero")?;
    let (a, b) = (rows::<4>(&q1, "q_proximal")?, rows::<4>(&q2, "q_distal")?);
    to_array(py, run(py, || joints::spherical(a, b, delta, zero.0..zero.1))?)
}

#[pyfunction]
fn kin_sparc(
    py: Python<'_>,
    speed: &Bound<'_, PyAny>,
    rate: &Bound<'_, PyAny>,
    max_frequency: &Bound<'_, PyAny>,
    threshold: &Bound<'_, PyAny>,
) -> PyResult<f64> {
    let speed: In<'_> = arg(speed, "speed")?;
    let rate: f64 = arg(rate, "rate")?;
    let max_frequency: f64 = arg(max_frequency, "max_frequency")?;
    let threshold: f64 = arg(threshold, "threshold")?;
    let s = flat(&speed, "speed")?;
    run(py, || metrics::sparc(s, rate, max_frequency, threshold))
}

#[pyfunction]
fn kin_ldlj(py: Python<'_>, velocity: &Bound<'_, PyAny>, rate: &Bound<'_, PyAny>) -> PyResult<f64> {
    let velocity: In<'_> = arg(velocity, "velocity")?;
    let rate: f64 = arg(rate, "rate")?;
    let v = rows::<3>(&velocity, "velocity")?;
    run(py, || metrics::ldlj(v, rate))
}

#[pyfunction]
fn kin_path_length(py: Python<'_>, pos: &Bound<'_, PyAny>) -> PyResult<f64> {
    let pos: In<'_> = arg(pos, "pos")?;
    let p = rows::<3>(&pos, "pos")?;
    run(py, || metrics::path_length(p))
}

#[pyfunction]
fn kin_reach_extent(py: Python<'_>, pos: &Bound<'_, PyAny>, reference: &Bound<'_, PyAny>) -> PyResult<f64> {
    let pos: In<'_> = arg(pos, "pos")?;
    let reference: In<'_> = arg(reference, "reference")?;
    let p = rows::<3>(&pos, "pos")?;
    let r = one::<3>(&reference, "reference")?;
    run(py, || metrics::reach_extent(p, &r))
}

#[pyfunction]
fn kin_movement_bounds(
    py: Python<'_>,
    speed: &Bound<'_, PyAny>,
    fraction: &Bound<'_, PyAny>,
) -> PyResult<Option<(usize, usize)>> {
    let speed: In<'_> = arg(speed, "speed")?;
    let fraction: f64 = arg(fraction, "fraction")?;
    let s = flat(&speed, "speed")?;
    run(py, || metrics::movement_bounds(s, fraction))
}

#[pyfunction]
fn kin_repetitions(
    py: Python<'_>,
    x: &Bound<'_, PyAny>,
    prominence: &Bound<'_, PyAny>,
) -> PyResult<Vec<(usize, usize, usize)>> {
    let x: In<'_> = arg(x, "x")?;
    let prominence: f64 = arg(prominence, "prominence")?;
    let x = flat(&x, "x")?;
    let r = run(py, || metrics::repetitions(x, prominence))?;
    Ok(r.into_iter().map(|r| (r.start, r.peak, r.end)).collect())
}

type SensorOut<'py> = (Arr<'py>, Arr<'py>, Arr<'py>, Arr<'py>);
type ArmOut<'py> = (Vec<Arr<'py>>, Vec<Arr<'py>>, Vec<Arr<'py>>, Vec<SensorOut<'py>>, usize);

#[pyfunction]
#[pyo3(signature = (task, side_name, repetitions, rate, rest, move_time, segment_lengths, shoulder, trunk_sway, heading, mounts))]
fn sim_arm<'py>(
    py: Python<'py>,
    task: &Bound<'py, PyAny>,
    side_name: &Bound<'py, PyAny>,
    repetitions: &Bound<'py, PyAny>,
    rate: &Bound<'py, PyAny>,
    rest: &Bound<'py, PyAny>,
    move_time: &Bound<'py, PyAny>,
    segment_lengths: &Bound<'py, PyAny>,
    shoulder: &Bound<'py, PyAny>,
    trunk_sway: &Bound<'py, PyAny>,
    heading: &Bound<'py, PyAny>,
    mounts: &Bound<'py, PyAny>,
) -> PyResult<ArmOut<'py>> {
    let task: &str = arg(task, "task")?;
    let side_name: &str = arg(side_name, "side_name")?;
    let repetitions: usize = arg(repetitions, "repetitions")?;
    let rate: f64 = arg(rate, "rate")?;
    let rest: f64 = arg(rest, "rest")?;
    let move_time: f64 = arg(move_time, "move_time")?;
    let segment_lengths: (f64, f64, f64) = arg(segment_lengths, "segment_lengths")?;
    let shoulder: In<'py> = arg(shoulder, "shoulder")?;
    let trunk_sway: f64 = arg(trunk_sway, "trunk_sway")?;
    let heading: f64 = arg(heading, "heading")?;
    let mounts: In<'py> = arg(mounts, "mounts")?;
    let t = arm::ArmTask::parse(task).map_err(crate::errors::to_py)?;
    let s = side(side_name)?;
    let m = rows::<4>(&mounts, "mounts")?;
    if m.len() != 4 {
        return Err(crate::errors::ShapeError::new_err(format!(
            "Expected `mounts` to have 4 rows (trunk, upper arm, forearm, hand), got {}.",
            m.len()
        )));
    }
    let mut st = arm::ArmSettings::new(t, s);
    st.repetitions = repetitions;
    st.rate = rate;
    st.rest = rest;
    st.move_time = move_time;
    st.lengths = lengths(segment_lengths);
    st.shoulder = one::<3>(&shoulder, "shoulder")?;
    st.trunk_sway = trunk_sway;
    st.heading = heading;
    st.mounts = [m[0], m[1], m[2], m[3]];
    let a = run(py, || arm::arm_motion(&st))?;
    let angles = a.angles.into_iter().map(|v| to_array(py, v)).collect::<PyResult<_>>()?;
    let segments = a.segments.into_iter().map(|v| to_array(py, v)).collect::<PyResult<_>>()?;
    let joints = a.joints.into_iter().map(|v| to_array(py, v)).collect::<PyResult<_>>()?;
    let sensors = a
        .sensors
        .into_iter()
        .map(|m| {
            let n = m.quat.len();
            Ok((
                to_array(py, m.quat)?,
                to_array(py, m.pos)?,
                to_array(py, m.acc.unwrap_or_else(|| vec![[f64::NAN; 3]; n]))?,
                to_array(py, vec![m.next_quat.unwrap_or([f64::NAN; 4])])?,
            ))
        })
        .collect::<PyResult<_>>()?;
    Ok((angles, segments, joints, sensors, a.still))
}

#[pyfunction]
fn sim_mount_errors<'py>(
    py: Python<'py>,
    nominal: &Bound<'py, PyAny>,
    mount_error: &Bound<'py, PyAny>,
    seed: &Bound<'py, PyAny>,
) -> PyResult<Arr<'py>> {
    let nominal: In<'py> = arg(nominal, "nominal")?;
    let mount_error: f64 = arg(mount_error, "mount_error")?;
    let seed: u64 = arg(seed, "seed")?;
    let m = rows::<4>(&nominal, "nominal")?;
    if m.len() != 4 {
        return Err(crate::errors::ShapeError::new_err(format!(
            "Expected `nominal` to have 4 rows, got {}.",
            m.len()
        )));
    }
    let n = [m[0], m[1], m[2], m[3]];
    to_array(py, run(py, || arm::mount_errors(&n, mount_error, seed))?.to_vec())
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(kin_joint_angles, m)?)?;
    m.add_function(wrap_pyfunction!(kin_distal_from_angles, m)?)?;
    m.add_function(wrap_pyfunction!(kin_forward, m)?)?;
    m.add_function(wrap_pyfunction!(kin_planar, m)?)?;
    m.add_function(wrap_pyfunction!(kin_still_mean, m)?)?;
    m.add_function(wrap_pyfunction!(kin_stillest_window, m)?)?;
    m.add_function(wrap_pyfunction!(kin_upright, m)?)?;
    m.add_function(wrap_pyfunction!(kin_static_pose, m)?)?;
    m.add_function(wrap_pyfunction!(kin_mount_from_axes, m)?)?;
    m.add_function(wrap_pyfunction!(kin_hinge_axis, m)?)?;
    m.add_function(wrap_pyfunction!(kin_relative_heading, m)?)?;
    m.add_function(wrap_pyfunction!(kin_flexion_axis, m)?)?;
    m.add_function(wrap_pyfunction!(kin_elbow_axis, m)?)?;
    m.add_function(wrap_pyfunction!(kin_hinge_angle, m)?)?;
    m.add_function(wrap_pyfunction!(kin_two_dof_angles, m)?)?;
    m.add_function(wrap_pyfunction!(kin_spherical, m)?)?;
    m.add_function(wrap_pyfunction!(kin_sparc, m)?)?;
    m.add_function(wrap_pyfunction!(kin_ldlj, m)?)?;
    m.add_function(wrap_pyfunction!(kin_path_length, m)?)?;
    m.add_function(wrap_pyfunction!(kin_reach_extent, m)?)?;
    m.add_function(wrap_pyfunction!(kin_movement_bounds, m)?)?;
    m.add_function(wrap_pyfunction!(kin_repetitions, m)?)?;
    m.add_function(wrap_pyfunction!(sim_arm, m)?)?;
    m.add_function(wrap_pyfunction!(sim_mount_errors, m)?)?;
    Ok(())
}
