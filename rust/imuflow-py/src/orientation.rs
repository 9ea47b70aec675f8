//! Bindings of `imuflow::orientation`: tilt, heading and orientation from single samples.

use crate::convert::{arg, flat, rows, run, to_array};
use imuflow::orientation::{self as ori, Frame};
use numpy::{PyArray1, PyArray2, PyReadonlyArrayDyn};
use pyo3::prelude::*;

type In<'py> = PyReadonlyArrayDyn<'py, f64>;

fn frame(s: &str) -> PyResult<Frame> {
    Frame::parse(s).map_err(crate::errors::to_py)
}

#[pyfunction]
fn ori_tilt_from_accel<'py>(
    py: Python<'py>,
    acc: &Bound<'py, PyAny>,
    frame_name: &Bound<'py, PyAny>,
    printed: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let acc: In<'py> = arg(acc, "acc")?;
    let frame_name: &str = arg(frame_name, "frame_name")?;
    let printed: bool = arg(printed, "printed")?;
    let (acc, f) = (rows(&acc, "acc")?, frame(frame_name)?);
    to_array(py, run(py, || ori::tilt_from_accel(acc, f, printed))?)
}

#[pyfunction]
fn ori_heading_from_mag<'py>(
    py: Python<'py>,
    mag: &Bound<'py, PyAny>,
    roll: &Bound<'py, PyAny>,
    pitch: &Bound<'py, PyAny>,
    frame_name: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let mag: In<'py> = arg(mag, "mag")?;
    let roll: In<'py> = arg(roll, "roll")?;
    let pitch: In<'py> = arg(pitch, "pitch")?;
    let frame_name: &str = arg(frame_name, "frame_name")?;
    let (mag, roll, pitch, f) =
        (rows(&mag, "mag")?, flat(&roll, "roll")?, flat(&pitch, "pitch")?, frame(frame_name)?);
    Ok(PyArray1::from_vec(py, run(py, || ori::heading_from_mag(mag, roll, pitch, f))?))
}

#[pyfunction]
fn ori_from_accel_mag<'py>(
    py: Python<'py>,
    acc: &Bound<'py, PyAny>,
    mag: &Bound<'py, PyAny>,
    frame_name: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let acc: In<'py> = arg(acc, "acc")?;
    let mag: In<'py> = arg(mag, "mag")?;
    let frame_name: &str = arg(frame_name, "frame_name")?;
    let (acc, mag, f) = (rows(&acc, "acc")?, rows(&mag, "mag")?, frame(frame_name)?);
    to_array(py, run(py, || ori::from_accel_mag(acc, mag, f))?)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(ori_tilt_from_accel, m)?)?;
    m.add_function(wrap_pyfunction!(ori_heading_from_mag, m)?)?;
    m.add_function(wrap_pyfunction!(ori_from_accel_mag, m)?)?;
    Ok(())
}
