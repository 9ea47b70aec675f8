//! Bindings of `imuflow::kinematics` and `imuflow::simulate::arm`.

use crate::convert::{flat, rows, run, to_array};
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
    joint_name: &str,
    side_name: &str,
    proximal: In<'py>,
    distal: In<'py>,
    gimbal_tol: f64,
) -> PyResult<(Arr<'py>, Flags<'py>, Flags<'py>)> {
    let (j, s) = (joint(joint_name)?, side(side_name)?);
    let (p, d) = (rows::<4>(&proximal, "proximal")?, rows::<4>(&distal, "distal")?);
    let r = run(py, || joints::joint_angles(j, s, p, d, gimbal_tol))?;
    Ok((to_array(py, r.angles)?, PyArray1::from_vec(py, r.gimbal), PyArray1::from_vec(py, r.missing)))
}

#[pyfunction]
fn kin_distal_from_angles<'py>(
    py: Python<'py>,
    joint_name: &str,
    side_name: &str,
    proximal: In<'py>,
    angles: In<'py>,
) -> PyResult<Arr<'py>> {
    let (j, s) = (joint(joint_name)?, side(side_name)?);
    let (p, a) = (rows::<4>(&proximal, "proximal")?, rows::<3>(&angles, "angles")?);
    to_array(py, run(py, || joints::distal_from_angles(j, s, p, a))?)
}

#[pyfunction]
#[pyo3(signature = (trunk, upper_arm, forearm, hand, segment_lengths, shoulder))]
fn kin_forward<'py>(
    py: Python<'py>,
    trunk: In<'py>,
    upper_arm: In<'py>,
    forearm: In<'py>,
    hand: Option<In<'py>>,
    segment_lengths: (f64, f64, f64),
    shoulder: In<'py>,
) -> PyResult<Vec<Arr<'py>>> {
    let (t, u, f) =
        (rows::<4>(&trunk, "trunk")?, rows::<4>(&upper_arm, "upper_arm")?, rows::<4>(&forearm, "forearm")?);
    let h = hand.as_ref().map(|h| rows::<4>(h, "hand")).transpose()?;
    let s = one::<3>(&shoulder, "shoulder")?;
    let l = lengths(segment_lengths);
    let p = run(py, || chain::forward(t, u, f, h, &l, s))?;
    let [a, b, c] = p.shoulder_relative;
    let [d, e, g] = p.trunk_relative;
    [a, b, c, d, e, g].into_iter().map(|v| to_array(py, v)).collect()
}

#[pyfunction]
#[pyo3(signature = (shoulder, elbow, wrist, segment_lengths))]
fn kin_planar<'py>(
    py: Python<'py>,
    shoulder: In<'py>,
    elbow: In<'py>,
    wrist: Option<In<'py>>,
    segment_lengths: (f64, f64, f64),
) -> PyResult<Vec<Arr<'py>>> {
    let (s, e) = (flat(&shoulder, "shoulder")?, flat(&elbow, "elbow")?);
    let w = wrist.as_ref().map(|w| flat(w, "wrist")).transpose()?;
    let l = lengths(segment_lengths);
    let out = run(py, || chain::planar(s, e, w, &l))?;
    out.into_iter().map(|v| to_array(py, v)).collect()
}

#[pyfunction]
fn kin_still_mean<'py>(py: Python<'py>, q: In<'py>, max_spread: f64) -> PyResult<(Arr<'py>, f64)> {
    let q = rows::<4>(&q, "q")?;
    let (m, s) = run(py, || cal::still_mean(q, "q", max_spread))?;
    Ok((to_array(py, vec![m])?, s))
}

#[pyfunction]
fn kin_stillest_window(py: Python<'_>, gyr: Vec<In<'_>>, len: usize) -> PyResult<(usize, f64)> {
    let g = gyr.iter().map(|g| rows::<3>(g, "gyr")).collect::<PyResult<Vec<_>>>()?;
    run(py, || cal::stillest_window(&g, len))
}

#[pyfunction]
fn kin_upright<'py>(py: Python<'py>, forward: In<'py>) -> PyResult<Arr<'py>> {
    let f = one::<3>(&forward, "forward")?;
    to_array(py, vec![run(py, || cal::upright(&f))?])
}

#[pyfunction]
fn kin_static_pose<'py>(
    py: Python<'py>,
    sensors: In<'py>,
    pose: In<'py>,
    forward: In<'py>,
) -> PyResult<Arr<'py>> {
    let (s, p, f) =
        (rows::<4>(&sensors, "sensors")?, rows::<4>(&pose, "pose")?, one::<3>(&forward, "forward")?);
    to_array(py, run(py, || cal::static_pose(s, p, &f))?)
}

#[pyfunction]
fn kin_mount_from_axes<'py>(py: Python<'py>, y: In<'py>, z: In<'py>) -> PyResult<Arr<'py>> {
    let (y, z) = (one::<3>(&y, "y")?, one::<3>(&z, "z")?);
    to_array(py, vec![run(py, || cal::mount_from_axes(&y, &z))?])
}

#[pyfunction]
#[pyo3(signature = (gyr1, gyr2, min_rate, q1=None, q2=None))]
fn kin_hinge_axis<'py>(
    py: Python<'py>,
    gyr1: In<'py>,
    gyr2: In<'py>,
    min_rate: f64,
    q1: Option<In<'py>>,
    q2: Option<In<'py>>,
) -> PyResult<(Arr<'py>, Arr<'py>, f64, f64, usize)> {
    let (a, b) = (rows::<3>(&gyr1, "gyr1")?, rows::<3>(&gyr2, "gyr2")?);
    let q = match (&q1, &q2) {
        (Some(x), Some(y)) => Some((rows::<4>(x, "q1")?, rows::<4>(y, "q2")?)),
        _ => None,
    };
    let h = run(py, || cal::hinge_axis_with(a, b, min_rate, q))?;
    Ok((to_array(py, vec![h.j1])?, to_array(py, vec![h.j2])?, h.rms, h.observability, h.samples))
}

#[pyfunction]
fn kin_relative_heading<'py>(
    py: Python<'py>,
    q1: In<'py>,
    q2: In<'py>,
    j1: In<'py>,
    j2: In<'py>,
    cos_angle: f64,
) -> PyResult<(f64, f64, f64, usize)> {
    let (a, b) = (rows::<4>(&q1, "q1")?, rows::<4>(&q2, "q2")?);
    let (j1, j2) = (one::<3>(&j1, "j1")?, one::<3>(&j2, "j2")?);
    let h = run(py, || cal::relative_heading(a, b, &j1, &j2, cos_angle))?;
    Ok((h.delta, h.rms, h.excitation, h.samples))
}

#[pyfunction]
fn kin_flexion_axis<'py>(
    py: Python<'py>,
    v: In<'py>,
    reference: In<'py>,
    reference_long: In<'py>,
    min_angle: f64,
) -> PyResult<([f64; 3], f64, f64, usize)> {
    let v = rows::<3>(&v, "v")?;
    let (r, l) = (one::<3>(&reference, "reference")?, one::<3>(&reference_long, "reference_long")?);
    let f = run(py, || cal::flexion_axis(v, &r, &l, min_angle))?;
    Ok((f.axis, f.rms, f.observability, f.samples))
}

#[pyfunction]
#[allow(clippy::too_many_arguments)] // the core function's arguments, one by one
fn kin_elbow_axis<'py>(
    py: Python<'py>,
    q1: In<'py>,
    q2: In<'py>,
    j2: In<'py>,
    reference: In<'py>,
    reference_long: In<'py>,
    min_angle: f64,
    delta_range: (f64, f64),
) -> PyResult<([f64; 3], f64, f64, usize, f64, f64)> {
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
    q1: In<'py>,
    q2: In<'py>,
    j1: In<'py>,
    j2: In<'py>,
    zero: (usize, usize),
    window: Option<usize>,
) -> PyResult<(Bound<'py, PyArray1<f64>>, f64, bool, f64, f64)> {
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
    q1: In<'py>,
    q2: In<'py>,
    j1: In<'py>,
    j2: In<'py>,
    cos_angle: Option<f64>,
    zero: (usize, usize),
    window: Option<usize>,
) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>, f64, f64, f64, f64)> {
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
    q1: In<'py>,
    q2: In<'py>,
    delta: f64,
    zero: (usize, usize),
) -> PyResult<Arr<'py>> {
    let (a, b) = (rows::<4>(&q1, "q_proximal")?, rows::<4>(&q2, "q_distal")?);
    to_array(py, run(py, || joints::spherical(a, b, delta, zero.0..zero.1))?)
}

#[pyfunction]
fn kin_sparc(py: Python<'_>, speed: In<'_>, rate: f64, max_frequency: f64, threshold: f64) -> PyResult<f64> {
    let s = flat(&speed, "speed")?;
    run(py, || metrics::sparc(s, rate, max_frequency, threshold))
}

#[pyfunction]
fn kin_ldlj(py: Python<'_>, velocity: In<'_>, rate: f64) -> PyResult<f64> {
    let v = rows::<3>(&velocity, "velocity")?;
    run(py, || metrics::ldlj(v, rate))
}

#[pyfunction]
fn kin_path_length(py: Python<'_>, pos: In<'_>) -> PyResult<f64> {
    let p = rows::<3>(&pos, "pos")?;
    run(py, || metrics::path_length(p))
}

#[pyfunction]
fn kin_movement_bounds(py: Python<'_>, speed: In<'_>, fraction: f64) -> PyResult<Option<(usize, usize)>> {
    let s = flat(&speed, "speed")?;
    run(py, || metrics::movement_bounds(s, fraction))
}

#[pyfunction]
fn kin_repetitions(py: Python<'_>, x: In<'_>, prominence: f64) -> PyResult<Vec<(usize, usize, usize)>> {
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
    task: &str,
    side_name: &str,
    repetitions: usize,
    rate: f64,
    rest: f64,
    move_time: f64,
    segment_lengths: (f64, f64, f64),
    shoulder: In<'py>,
    trunk_sway: f64,
    heading: f64,
    mounts: In<'py>,
) -> PyResult<ArmOut<'py>> {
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
fn sim_mount_errors<'py>(py: Python<'py>, nominal: In<'py>, max_error: f64, seed: u64) -> PyResult<Arr<'py>> {
    let m = rows::<4>(&nominal, "nominal")?;
    if m.len() != 4 {
        return Err(crate::errors::ShapeError::new_err(format!(
            "Expected `nominal` to have 4 rows, got {}.",
            m.len()
        )));
    }
    let n = [m[0], m[1], m[2], m[3]];
    to_array(py, run(py, || arm::mount_errors(&n, max_error, seed))?.to_vec())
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
    m.add_function(wrap_pyfunction!(kin_movement_bounds, m)?)?;
    m.add_function(wrap_pyfunction!(kin_repetitions, m)?)?;
    m.add_function(wrap_pyfunction!(sim_arm, m)?)?;
    m.add_function(wrap_pyfunction!(sim_mount_errors, m)?)?;
    Ok(())
}
