//! Bindings of `imuflow::offline::smooth`: zero-phase weighted local regression.

use crate::convert::{arg, flat, run};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;

type In<'py> = PyReadonlyArrayDyn<'py, f64>;

/// `x` is (N, K) (or (N,), one column); returns the smoothed (N, K).
#[pyfunction]
fn smooth<'py>(
    py: Python<'py>,
    x: &Bound<'py, PyAny>,
    w: &Bound<'py, PyAny>,
    t: &Bound<'py, PyAny>,
    tau: &Bound<'py, PyAny>,
    order: &Bound<'py, PyAny>,
    degree: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let x: In<'py> = arg(x, "x")?;
    let w: In<'py> = arg(w, "w")?;
    let t: In<'py> = arg(t, "t")?;
    let tau: f64 = arg(tau, "tau")?;
    let order: usize = arg(order, "order")?;
    let degree: usize = arg(degree, "degree")?;
    let cols = if x.ndim() == 2 { x.shape()[1] } else { 1 };
    let (xs, ws, ts) = (flat(&x, "x")?, flat(&w, "w")?, flat(&t, "t")?);
    let out = run(py, || imuflow::offline::smooth::smooth(xs, cols, ws, ts, tau, order, degree))?;
    PyArray1::from_vec(py, out).reshape([ws.len(), cols])
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(smooth, m)?)?;
    Ok(())
}
