//! Bindings of the offline estimate's core steps: `imuflow::drift` (the constant gyroscope bias
//! fitted to a recording's drift) and `imuflow::offline` (the smoothed orientation).

use crate::convert::{flat, rows, run, to_array};
use crate::errors::ShapeError;
use imuflow::drift::{DriftFit, Reference};
use imuflow::filters::Dt;
use imuflow::offline::{self, Recording, Smoothing};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;

type In<'py> = PyReadonlyArrayDyn<'py, f64>;
type Flags<'py> = PyReadonlyArrayDyn<'py, bool>;

/// Views a C-contiguous bool array.
fn bools<'a>(a: &'a Flags<'_>, name: &str) -> PyResult<&'a [bool]> {
    a.as_slice().map_err(|_| {
        ShapeError::new_err(format!(
            "Expected `{name}` to be a C-contiguous bool array, got shape {:?}.",
            a.shape()
        ))
    })
}

/// `refs` holds `(readings (N, 3), usable (N,) bool)` pairs; returns the bias (rad/s).
#[pyfunction]
#[allow(clippy::too_many_arguments)] // the core function's arguments, one for one
fn bias_from_drift(
    py: Python<'_>,
    gyr: In<'_>,
    t: In<'_>,
    dt: In<'_>,
    refs: Vec<(In<'_>, Flags<'_>)>,
    b0: [f64; 3],
    window: f64,
    iterations: usize,
) -> PyResult<[f64; 3]> {
    let (g, ts) = (rows::<3>(&gyr, "gyr")?, flat(&t, "t")?);
    let d = Dt::of(flat(&dt, "dt")?, g.len());
    let mut views = Vec::with_capacity(refs.len());
    for (x, ok) in &refs {
        views.push(Reference { readings: rows::<3>(x, "readings")?, usable: bools(ok, "usable")? });
    }
    let fit = DriftFit { window, iterations };
    run(py, || imuflow::drift::bias_from_drift(g, ts, d, &views, b0, fit))
}

/// `(tau_acc, tau_mag, order, degree, disturbed_weight, robust_iter, robust_sigma)`, as
/// `OfflineSettings` orders them.
type SmoothingArgs = (f64, f64, usize, usize, f64, usize, f64);

/// The orientation (N, 4) and the field readings not used (N,).
type Oriented<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<bool>>);

/// The smoothed orientation (N, 4), sensor → ENU, and the field readings not used (N,).
#[pyfunction]
#[allow(clippy::too_many_arguments)] // the core struct's fields, one for one
#[pyo3(signature = (gyr, acc, mag, dt, t, bias, acc_ok, disturbed, settings))]
fn offline_orientation<'py>(
    py: Python<'py>,
    gyr: In<'py>,
    acc: In<'py>,
    mag: Option<In<'py>>,
    dt: In<'py>,
    t: In<'py>,
    bias: In<'py>,
    acc_ok: Flags<'py>,
    disturbed: Flags<'py>,
    settings: SmoothingArgs,
) -> PyResult<Oriented<'py>> {
    let (tau_acc, tau_mag, order, degree, disturbed_weight, robust_iter, robust_sigma) = settings;
    let s = Smoothing { tau_acc, tau_mag, order, degree, disturbed_weight, robust_iter, robust_sigma };
    let gyr = rows(&gyr, "gyr")?;
    let r = Recording {
        gyr,
        acc: rows(&acc, "acc")?,
        mag: mag.as_ref().map(|m| rows(m, "mag")).transpose()?,
        dt: Dt::of(flat(&dt, "dt")?, gyr.len()),
        t: flat(&t, "t")?,
        bias: rows(&bias, "bias")?,
        acc_ok: bools(&acc_ok, "acc_ok")?,
        disturbed: bools(&disturbed, "disturbed")?,
    };
    let (q, rejected) = run(py, || offline::orientation(&r, &s))?;
    Ok((to_array(py, q)?, rejected.into_pyarray(py)))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(bias_from_drift, m)?)?;
    m.add_function(wrap_pyfunction!(offline_orientation, m)?)?;
    Ok(())
}
