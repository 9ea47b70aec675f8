//! Bindings of `imuflow::rotation::{align, resample}`: vector alignment, resampling of an
//! orientation series, approximate equality.

use crate::convert::{arg, flat, opt_arg, rows, run, to_array};
use imuflow::rotation as rot;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArrayDyn};
use pyo3::prelude::*;

type In<'py> = PyReadonlyArrayDyn<'py, f64>;
type Arr<'py> = Bound<'py, PyArray2<f64>>;

/// Returns the quaternion (1, 4), rssd and the sensitivity matrix (3, 3).
#[pyfunction]
#[pyo3(signature = (a, b, weights=None))]
fn rot_align_vectors<'py>(
    py: Python<'py>,
    a: &Bound<'py, PyAny>,
    b: &Bound<'py, PyAny>,
    weights: Option<&Bound<'py, PyAny>>,
) -> PyResult<(Arr<'py>, f64, Arr<'py>)> {
    let a: In<'py> = arg(a, "a")?;
    let b: In<'py> = arg(b, "b")?;
    let weights: Option<In<'py>> = opt_arg(weights, "weights")?;
    let (a, b) = (rows::<3>(&a, "a")?, rows::<3>(&b, "b")?);
    let w = weights.as_ref().map(|w| flat(w, "weights")).transpose()?;
    let r = run(py, || rot::align_vectors(a, b, w))?;
    let s = PyArray1::from_vec(py, r.sensitivity.to_vec()).reshape([3, 3])?;
    Ok((to_array(py, vec![r.quat])?, r.rssd, s))
}

#[pyfunction]
fn rot_resample<'py>(
    py: Python<'py>,
    times: &Bound<'py, PyAny>,
    q: &Bound<'py, PyAny>,
    new_times: &Bound<'py, PyAny>,
) -> PyResult<Arr<'py>> {
    let times: In<'py> = arg(times, "times")?;
    let q: In<'py> = arg(q, "q")?;
    let new_times: In<'py> = arg(new_times, "new_times")?;
    let (t, q, nt) = (flat(&times, "times")?, rows::<4>(&q, "q")?, flat(&new_times, "new_times")?);
    to_array(py, run(py, || rot::resample(t, q, nt))?)
}

#[pyfunction]
fn rot_approx_equal<'py>(
    py: Python<'py>,
    p: &Bound<'py, PyAny>,
    q: &Bound<'py, PyAny>,
    atol: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<bool>>> {
    let p: In<'py> = arg(p, "p")?;
    let q: In<'py> = arg(q, "q")?;
    let atol: f64 = arg(atol, "atol")?;
    let (p, q) = (rows::<4>(&p, "p")?, rows::<4>(&q, "q")?);
    Ok(PyArray1::from_vec(py, run(py, || rot::approx_equal(p, q, atol))?))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(rot_align_vectors, m)?)?;
    m.add_function(wrap_pyfunction!(rot_resample, m)?)?;
    m.add_function(wrap_pyfunction!(rot_approx_equal, m)?)?;
    Ok(())
}
