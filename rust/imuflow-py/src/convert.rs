//! Array conversion without copies, and running core code with the GIL released.

use crate::errors::{ImuflowError, ShapeError, conversion, to_py};
use numpy::{IntoPyArray, PyArray2, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use std::panic::{AssertUnwindSafe, catch_unwind};

/// Extracts the argument `name` of a binding function from the object Python passed: the one
/// place where pyo3's conversion errors become imuflow's (see [`conversion`]), paid only when a
/// conversion fails. The functions take `&Bound<PyAny>` and call this instead of letting pyo3
/// convert, because pyo3's own message is a bare `TypeError` ("argument 'x': ...").
pub fn arg<'a, 'py, T: FromPyObject<'a, 'py>>(obj: &'a Bound<'py, PyAny>, name: &str) -> PyResult<T> {
    obj.extract::<T>().map_err(|e| conversion(obj.py(), name, e.into()))
}

/// [`arg`] of an optional argument (`None` stays `None`).
pub fn opt_arg<'a, 'py, T: FromPyObject<'a, 'py>>(
    obj: Option<&'a Bound<'py, PyAny>>,
    name: &str,
) -> PyResult<Option<T>> {
    obj.map(|o| arg(o, name)).transpose()
}

/// Views a C-contiguous float64 array as rows of `K` values (its shape was checked in Python).
pub fn rows<'a, const K: usize>(a: &'a PyReadonlyArrayDyn<'_, f64>, name: &str) -> PyResult<&'a [[f64; K]]> {
    let s = a
        .as_slice()
        .map_err(|_| ShapeError::new_err(format!("Expected `{name}` to be a C-contiguous float64 array.")))?;
    let (chunks, rest) = s.as_chunks::<K>();
    if !rest.is_empty() {
        return Err(ShapeError::new_err(format!(
            "Expected `{name}` to have rows of {K} values, got shape {:?}.",
            a.shape()
        )));
    }
    Ok(chunks)
}

/// Views a C-contiguous float64 array as a flat slice.
pub fn flat<'a>(a: &'a PyReadonlyArrayDyn<'_, f64>, name: &str) -> PyResult<&'a [f64]> {
    rows::<1>(a, name).map(|r| r.as_flattened())
}

/// Hands rows back to NumPy as an `(N, O)` array without copying.
pub fn to_array<'py, const O: usize>(
    py: Python<'py>,
    v: Vec<[f64; O]>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let n = v.len();
    v.into_flattened().into_pyarray(py).reshape([n, O])
}

/// Runs core code without the GIL; core errors become their Python exception, and a panic
/// (a bug) becomes an `ImuflowError` instead of tearing down the interpreter.
pub fn run<T: Send>(py: Python<'_>, f: impl FnOnce() -> imuflow::Result<T> + Send) -> PyResult<T> {
    match py.detach(|| catch_unwind(AssertUnwindSafe(f))) {
        Ok(r) => r.map_err(to_py),
        Err(p) => {
            let what = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            Err(ImuflowError::new_err(format!("internal error in imuflow (please report): {what}")))
        }
    }
}
