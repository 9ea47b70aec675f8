//! The one mapping from core errors to Python exceptions. All derive from `ImuflowError`, a
//! `ValueError`, so `except ValueError` keeps working. They are created in `imuflow.errors`,
//! where the Python package re-exports them, so they pickle and print with their public path.

use pyo3::create_exception;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};

create_exception!(
    imuflow.errors,
    ImuflowError,
    PyValueError,
    "Base class of imuflow's errors (a ValueError)."
);
create_exception!(imuflow.errors, ShapeError, ImuflowError, "An array of the wrong shape or length.");
create_exception!(
    imuflow.errors,
    NonFiniteError,
    ImuflowError,
    "An infinite value (NaN marks missing data instead)."
);
create_exception!(imuflow.errors, ZeroNormError, ImuflowError, "A quaternion or direction of zero norm.");
create_exception!(imuflow.errors, NotOrthonormalError, ImuflowError, "A matrix that is not a rotation.");
create_exception!(imuflow.errors, SequenceError, ImuflowError, "A malformed Euler sequence.");
create_exception!(imuflow.errors, TimestampError, ImuflowError, "Timestamps that do not increase strictly.");

/// `DTypeError(ImuflowError, TypeError)`: a value of the wrong type (None, a string where a number
/// belongs, complex or object arrays). Two bases, so it is made by `type(...)` once.
static DTYPE_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();

fn dtype_error_type(py: Python<'_>) -> PyResult<&Bound<'_, PyType>> {
    DTYPE_ERROR
        .get_or_try_init(py, || {
            let bases = PyTuple::new(py, [py.get_type::<ImuflowError>(), py.get_type::<PyTypeError>()])?;
            let ns = PyDict::new(py);
            ns.set_item("__module__", "imuflow.errors")?;
            ns.set_item("__doc__", "An argument or array whose values are not of the type expected (None, a string where a number belongs, complex, objects).")?;
            let t = py.get_type::<PyType>().call1(("DTypeError", bases, ns))?;
            Ok::<_, PyErr>(t.cast_into::<PyType>()?.unbind())
        })
        .map(|t| t.bind(py))
}

/// The boundary's one mapping of pyo3's conversion errors: a `TypeError` (wrong type, None, a
/// string where a number belongs, a dtype the binding cannot take) becomes a `DTypeError`, an
/// `OverflowError` or other conversion error an `ImuflowError`, each naming the argument.
pub fn conversion(py: Python<'_>, name: &str, e: PyErr) -> PyErr {
    if e.is_instance_of::<ImuflowError>(py) {
        return e;
    }
    let msg = format!("Invalid `{name}`: {}", e.value(py));
    if e.is_instance_of::<PyTypeError>(py) {
        match dtype_error_type(py) {
            Ok(t) => PyErr::from_type(t.clone(), msg),
            Err(e) => e,
        }
    } else {
        ImuflowError::new_err(msg)
    }
}

/// Maps a core error to the Python exception of its kind.
pub fn to_py(e: imuflow::Error) -> PyErr {
    use imuflow::Error as E;
    let msg = e.to_string();
    match e {
        E::Length { .. } => ShapeError::new_err(msg),
        E::NonFinite { .. } => NonFiniteError::new_err(msg),
        E::ZeroNorm { .. } => ZeroNormError::new_err(msg),
        E::NotOrthonormal { .. } => NotOrthonormalError::new_err(msg),
        E::Sequence(_) => SequenceError::new_err(msg),
        E::Timestamps { .. } => TimestampError::new_err(msg),
        E::Value { .. } => ImuflowError::new_err(msg),
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("ImuflowError", py.get_type::<ImuflowError>())?;
    m.add("ShapeError", py.get_type::<ShapeError>())?;
    m.add("NonFiniteError", py.get_type::<NonFiniteError>())?;
    m.add("ZeroNormError", py.get_type::<ZeroNormError>())?;
    m.add("NotOrthonormalError", py.get_type::<NotOrthonormalError>())?;
    m.add("SequenceError", py.get_type::<SequenceError>())?;
    m.add("TimestampError", py.get_type::<TimestampError>())?;
    m.add("DTypeError", dtype_error_type(py)?)?;
    Ok(())
}
