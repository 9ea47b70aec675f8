//! Bindings of `imuflow::rotation`: one thin function per core function.

use crate::convert::{arg, flat, opt_arg, rows, run, to_array};
use crate::errors::to_py;
use imuflow::rotation as rot;
use numpy::{PyArray1, PyArray2, PyReadonlyArrayDyn};
use pyo3::prelude::*;

type In<'py> = PyReadonlyArrayDyn<'py, f64>;
type Arr<'py> = Bound<'py, PyArray2<f64>>;
type Out<'py> = PyResult<Arr<'py>>;

#[pyfunction]
fn quat_multiply<'py>(py: Python<'py>, p: &Bound<'py, PyAny>, q: &Bound<'py, PyAny>) -> Out<'py> {
    let p: In<'py> = arg(p, "p")?;
    let q: In<'py> = arg(q, "q")?;
    let (p, q) = (rows(&p, "p")?, rows(&q, "q")?);
    to_array(py, run(py, || rot::multiply(p, q))?)
}

#[pyfunction]
fn quat_conjugate<'py>(py: Python<'py>, q: &Bound<'py, PyAny>) -> Out<'py> {
    let q: In<'py> = arg(q, "q")?;
    let q = rows(&q, "q")?;
    to_array(py, run(py, || rot::conjugate(q))?)
}

#[pyfunction]
fn quat_inverse<'py>(py: Python<'py>, q: &Bound<'py, PyAny>) -> Out<'py> {
    let q: In<'py> = arg(q, "q")?;
    let q = rows(&q, "q")?;
    to_array(py, run(py, || rot::inverse(q))?)
}

#[pyfunction]
fn quat_normalize<'py>(py: Python<'py>, q: &Bound<'py, PyAny>) -> Out<'py> {
    let q: In<'py> = arg(q, "q")?;
    let q = rows(&q, "q")?;
    to_array(py, run(py, || rot::normalize(q))?)
}

#[pyfunction]
fn quat_canonical<'py>(py: Python<'py>, q: &Bound<'py, PyAny>) -> Out<'py> {
    let q: In<'py> = arg(q, "q")?;
    let q = rows(&q, "q")?;
    to_array(py, run(py, || rot::canonical(q))?)
}

#[pyfunction]
fn quat_rotate<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    v: &Bound<'py, PyAny>,
    inverse: &Bound<'py, PyAny>,
) -> Out<'py> {
    let q: In<'py> = arg(q, "q")?;
    let v: In<'py> = arg(v, "v")?;
    let inverse: bool = arg(inverse, "inverse")?;
    let (q, v) = (rows(&q, "q")?, rows(&v, "v")?);
    to_array(py, run(py, || rot::rotate(q, v, inverse))?)
}

#[pyfunction]
fn quat_relative<'py>(py: Python<'py>, p: &Bound<'py, PyAny>, q: &Bound<'py, PyAny>) -> Out<'py> {
    let p: In<'py> = arg(p, "p")?;
    let q: In<'py> = arg(q, "q")?;
    let (p, q) = (rows(&p, "p")?, rows(&q, "q")?);
    to_array(py, run(py, || rot::relative(p, q))?)
}

#[pyfunction]
fn quat_angle_between<'py>(
    py: Python<'py>,
    p: &Bound<'py, PyAny>,
    q: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let p: In<'py> = arg(p, "p")?;
    let q: In<'py> = arg(q, "q")?;
    let (p, q) = (rows(&p, "p")?, rows(&q, "q")?);
    Ok(PyArray1::from_vec(py, run(py, || rot::angle_between(p, q))?))
}

#[pyfunction]
fn quat_slerp<'py>(
    py: Python<'py>,
    p: &Bound<'py, PyAny>,
    q: &Bound<'py, PyAny>,
    t: &Bound<'py, PyAny>,
) -> Out<'py> {
    let p: In<'py> = arg(p, "p")?;
    let q: In<'py> = arg(q, "q")?;
    let t: In<'py> = arg(t, "t")?;
    let (p, q, t) = (rows(&p, "p")?, rows(&q, "q")?, flat(&t, "t")?);
    to_array(py, run(py, || rot::slerp(p, q, t))?)
}

#[pyfunction]
fn quat_make_continuous<'py>(py: Python<'py>, q: &Bound<'py, PyAny>) -> Out<'py> {
    let q: In<'py> = arg(q, "q")?;
    let q = rows(&q, "q")?;
    to_array(py, run(py, || rot::make_continuous(q))?)
}

#[pyfunction]
#[pyo3(signature = (q, weights=None))]
fn quat_mean<'py>(py: Python<'py>, q: &Bound<'py, PyAny>, weights: Option<&Bound<'py, PyAny>>) -> Out<'py> {
    let q: In<'py> = arg(q, "q")?;
    let weights: Option<In<'py>> = opt_arg(weights, "weights")?;
    let q = rows(&q, "q")?;
    let w = weights.as_ref().map(|w| flat(w, "weights")).transpose()?;
    to_array(py, vec![run(py, || rot::mean(q, w))?])
}

#[pyfunction]
fn mat_rx<'py>(py: Python<'py>, angle: &Bound<'py, PyAny>) -> Out<'py> {
    let angle: In<'py> = arg(angle, "angle")?;
    let a = flat(&angle, "angle")?;
    to_array(py, run(py, || rot::rx(a))?)
}

#[pyfunction]
fn mat_ry<'py>(py: Python<'py>, angle: &Bound<'py, PyAny>) -> Out<'py> {
    let angle: In<'py> = arg(angle, "angle")?;
    let a = flat(&angle, "angle")?;
    to_array(py, run(py, || rot::ry(a))?)
}

#[pyfunction]
fn mat_rz<'py>(py: Python<'py>, angle: &Bound<'py, PyAny>) -> Out<'py> {
    let angle: In<'py> = arg(angle, "angle")?;
    let a = flat(&angle, "angle")?;
    to_array(py, run(py, || rot::rz(a))?)
}

#[pyfunction]
fn mat_rot2d<'py>(py: Python<'py>, angle: &Bound<'py, PyAny>) -> Out<'py> {
    let angle: In<'py> = arg(angle, "angle")?;
    let a = flat(&angle, "angle")?;
    to_array(py, run(py, || rot::rot2d(a))?)
}

#[pyfunction]
fn quat_to_matrix<'py>(py: Python<'py>, q: &Bound<'py, PyAny>) -> Out<'py> {
    let q: In<'py> = arg(q, "q")?;
    let q = rows(&q, "q")?;
    to_array(py, run(py, || rot::to_matrix(q))?)
}

#[pyfunction]
fn quat_from_matrix<'py>(py: Python<'py>, matrix: &Bound<'py, PyAny>, atol: &Bound<'py, PyAny>) -> Out<'py> {
    let matrix: In<'py> = arg(matrix, "matrix")?;
    let atol: f64 = arg(atol, "atol")?;
    let m = rows(&matrix, "matrix")?;
    to_array(py, run(py, || rot::from_matrix(m, atol))?)
}

#[pyfunction]
fn quat_from_euler<'py>(py: Python<'py>, seq: &Bound<'py, PyAny>, angles: &Bound<'py, PyAny>) -> Out<'py> {
    let seq: &str = arg(seq, "seq")?;
    let angles: In<'py> = arg(angles, "angles")?;
    let seq = rot::Sequence::parse(seq).map_err(to_py)?;
    let a = rows(&angles, "angles")?;
    to_array(py, run(py, || rot::from_euler(&seq, a))?)
}

/// Returns the angles and the number of gimbal-locked rows (Python warns).
#[pyfunction]
fn quat_to_euler<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
    seq: &Bound<'py, PyAny>,
) -> PyResult<(Arr<'py>, usize)> {
    let q: In<'py> = arg(q, "q")?;
    let seq: &str = arg(seq, "seq")?;
    let seq = rot::Sequence::parse(seq).map_err(to_py)?;
    let q = rows(&q, "q")?;
    let (angles, locked) = run(py, || rot::to_euler(&seq, q))?;
    Ok((to_array(py, angles)?, locked))
}

/// The middle angle's distance (rad) from its singular value, per row of Euler angles.
#[pyfunction]
fn euler_singularity_distance<'py>(
    py: Python<'py>,
    angles: &Bound<'py, PyAny>,
    seq: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let angles: In<'py> = arg(angles, "angles")?;
    let seq: &str = arg(seq, "seq")?;
    let seq = rot::Sequence::parse(seq).map_err(to_py)?;
    let a = rows(&angles, "angles")?;
    let d = run(py, || Ok(rot::euler::singularity_distances(&seq, a)))?;
    Ok(PyArray1::from_vec(py, d))
}

#[pyfunction]
fn quat_from_rotvec<'py>(py: Python<'py>, rotvec: &Bound<'py, PyAny>) -> Out<'py> {
    let rotvec: In<'py> = arg(rotvec, "rotvec")?;
    let v = rows(&rotvec, "rotvec")?;
    to_array(py, run(py, || rot::from_rotvec(v))?)
}

#[pyfunction]
fn quat_to_rotvec<'py>(py: Python<'py>, q: &Bound<'py, PyAny>) -> Out<'py> {
    let q: In<'py> = arg(q, "q")?;
    let q = rows(&q, "q")?;
    to_array(py, run(py, || rot::to_rotvec(q))?)
}

#[pyfunction]
fn quat_from_axis_angle<'py>(
    py: Python<'py>,
    axis: &Bound<'py, PyAny>,
    angle: &Bound<'py, PyAny>,
) -> Out<'py> {
    let axis: In<'py> = arg(axis, "axis")?;
    let angle: In<'py> = arg(angle, "angle")?;
    let (axis, angle) = (rows(&axis, "axis")?, flat(&angle, "angle")?);
    to_array(py, run(py, || rot::from_axis_angle(axis, angle))?)
}

#[pyfunction]
fn quat_to_axis_angle<'py>(
    py: Python<'py>,
    q: &Bound<'py, PyAny>,
) -> PyResult<(Arr<'py>, Bound<'py, PyArray1<f64>>)> {
    let q: In<'py> = arg(q, "q")?;
    let q = rows(&q, "q")?;
    let (axis, angle) = run(py, || rot::to_axis_angle(q))?;
    Ok((to_array(py, axis)?, PyArray1::from_vec(py, angle)))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(quat_multiply, m)?)?;
    m.add_function(wrap_pyfunction!(quat_conjugate, m)?)?;
    m.add_function(wrap_pyfunction!(quat_inverse, m)?)?;
    m.add_function(wrap_pyfunction!(quat_normalize, m)?)?;
    m.add_function(wrap_pyfunction!(quat_canonical, m)?)?;
    m.add_function(wrap_pyfunction!(quat_rotate, m)?)?;
    m.add_function(wrap_pyfunction!(quat_relative, m)?)?;
    m.add_function(wrap_pyfunction!(quat_angle_between, m)?)?;
    m.add_function(wrap_pyfunction!(quat_slerp, m)?)?;
    m.add_function(wrap_pyfunction!(quat_make_continuous, m)?)?;
    m.add_function(wrap_pyfunction!(quat_mean, m)?)?;
    m.add_function(wrap_pyfunction!(mat_rx, m)?)?;
    m.add_function(wrap_pyfunction!(mat_ry, m)?)?;
    m.add_function(wrap_pyfunction!(mat_rz, m)?)?;
    m.add_function(wrap_pyfunction!(mat_rot2d, m)?)?;
    m.add_function(wrap_pyfunction!(quat_to_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(quat_from_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(quat_from_euler, m)?)?;
    m.add_function(wrap_pyfunction!(quat_to_euler, m)?)?;
    m.add_function(wrap_pyfunction!(euler_singularity_distance, m)?)?;
    m.add_function(wrap_pyfunction!(quat_from_rotvec, m)?)?;
    m.add_function(wrap_pyfunction!(quat_to_rotvec, m)?)?;
    m.add_function(wrap_pyfunction!(quat_from_axis_angle, m)?)?;
    m.add_function(wrap_pyfunction!(quat_to_axis_angle, m)?)?;
    Ok(())
}
