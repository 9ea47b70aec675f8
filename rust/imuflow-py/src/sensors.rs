//! Bindings of `imuflow::sensors`: Allan deviation and static calibration.

use crate::convert::{arg, flat, opt_arg, rows, run, to_array};
use imuflow::sensors::{allan, calibration as cal};
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;

type In<'py> = PyReadonlyArrayDyn<'py, f64>;
type Arr<'py> = Bound<'py, PyArray2<f64>>;
type Vec1<'py> = Bound<'py, PyArray1<f64>>;

#[pyfunction]
fn sens_allan_m(n: &Bound<'_, PyAny>, per_decade: &Bound<'_, PyAny>) -> PyResult<Vec<usize>> {
    let n: usize = arg(n, "n")?;
    let per_decade: i64 = arg(per_decade, "per_decade")?;
    allan::allan_m(n, per_decade).map_err(crate::errors::to_py)
}

/// `data` is (N, K); returns the deviations (T, K) and the number of terms (T,).
#[pyfunction]
fn sens_adev<'py>(
    py: Python<'py>,
    data: &Bound<'py, PyAny>,
    rate: &Bound<'py, PyAny>,
    m: &Bound<'py, PyAny>,
) -> PyResult<(Arr<'py>, Bound<'py, PyArray1<u64>>)> {
    let data: In<'py> = arg(data, "data")?;
    let rate: f64 = arg(rate, "rate")?;
    let m: Vec<usize> = arg(m, "m")?;
    let width = if data.ndim() == 2 { data.shape()[1] } else { 1 };
    let d = flat(&data, "data")?;
    let (dev, terms) = run(py, || allan::overlapping_adev(d, width, rate, &m))?;
    let t = m.len();
    let dev = PyArray1::from_vec(py, dev).reshape([t, width])?;
    Ok((dev, PyArray1::from_vec(py, terms.into_iter().map(|x| x as u64).collect())))
}

/// Fits the noise terms of each channel of `adev` (T, K); returns terms (3, K), their
/// standard errors (3, K) and the degrees of freedom (T, K).
#[pyfunction]
fn sens_allan_fit<'py>(
    py: Python<'py>,
    n: &Bound<'py, PyAny>,
    m: &Bound<'py, PyAny>,
    rate: &Bound<'py, PyAny>,
    adev: &Bound<'py, PyAny>,
) -> PyResult<(Arr<'py>, Arr<'py>, Arr<'py>)> {
    let n: usize = arg(n, "n")?;
    let m: Vec<usize> = arg(m, "m")?;
    let rate: f64 = arg(rate, "rate")?;
    let adev: In<'py> = arg(adev, "adev")?;
    let width = if adev.ndim() == 2 { adev.shape()[1] } else { 1 };
    let d = flat(&adev, "adev")?;
    let t = m.len();
    let fits = run(py, || {
        (0..width)
            .map(|c| {
                let dev: Vec<f64> = (0..t).map(|i| d[i * width + c]).collect();
                allan::fit_noise_adev(n, &m, rate, &dev)
            })
            .collect::<imuflow::Result<Vec<_>>>()
    })?;
    let terms = (0..3).map(|k| fits.iter().map(|f| f.terms[k]).collect::<Vec<f64>>()).collect::<Vec<_>>();
    let std = (0..3).map(|k| fits.iter().map(|f| f.std[k]).collect::<Vec<f64>>()).collect::<Vec<_>>();
    let edf: Vec<f64> = (0..t).flat_map(|i| fits.iter().map(move |f| f.edf[i])).collect();
    Ok((
        PyArray1::from_vec(py, terms.concat()).reshape([3, width])?,
        PyArray1::from_vec(py, std.concat()).reshape([3, width])?,
        PyArray1::from_vec(py, edf).reshape([t, width])?,
    ))
}

/// The (low, high) confidence interval of each deviation (any shape, with `edf` alike).
#[pyfunction]
fn sens_allan_ci<'py>(
    py: Python<'py>,
    adev: &Bound<'py, PyAny>,
    edf: &Bound<'py, PyAny>,
    ci: &Bound<'py, PyAny>,
) -> PyResult<(Vec1<'py>, Vec1<'py>)> {
    let adev: In<'py> = arg(adev, "adev")?;
    let edf: In<'py> = arg(edf, "edf")?;
    let ci: f64 = arg(ci, "ci")?;
    let (d, e) = (flat(&adev, "adev")?, flat(&edf, "edf")?);
    let out = run(py, || {
        if d.len() != e.len() {
            return Err(imuflow::Error::Length { args: ("adev", "edf"), got: (d.len(), e.len()) });
        }
        d.iter()
            .zip(e)
            .map(|(&d, &e)| allan::confidence_interval(d, e, ci))
            .collect::<imuflow::Result<Vec<_>>>()
    })?;
    let (lo, hi): (Vec<f64>, Vec<f64>) = out.into_iter().unzip();
    Ok((PyArray1::from_vec(py, lo), PyArray1::from_vec(py, hi)))
}

#[pyfunction]
#[pyo3(signature = (gyr, acc, window, threshold, acc_threshold))]
fn sens_gyro_bias<'py>(
    py: Python<'py>,
    gyr: &Bound<'py, PyAny>,
    acc: Option<&Bound<'py, PyAny>>,
    window: &Bound<'py, PyAny>,
    threshold: &Bound<'py, PyAny>,
    acc_threshold: &Bound<'py, PyAny>,
) -> PyResult<(Arr<'py>, Arr<'py>, f64, usize)> {
    let gyr: In<'py> = arg(gyr, "gyr")?;
    let acc: Option<In<'py>> = opt_arg(acc, "acc")?;
    let window: usize = arg(window, "window")?;
    let threshold: f64 = arg(threshold, "threshold")?;
    let acc_threshold: f64 = arg(acc_threshold, "acc_threshold")?;
    let g = rows::<3>(&gyr, "gyr")?;
    let a = acc.as_ref().map(|a| rows::<3>(a, "acc")).transpose()?;
    let r = run(py, || cal::gyro_bias(g, a, window, threshold, acc_threshold))?;
    Ok((to_array(py, vec![r.bias])?, to_array(py, vec![r.std])?, r.departure, r.samples))
}

#[pyfunction]
fn sens_acc_calibration<'py>(
    py: Python<'py>,
    means: &Bound<'py, PyAny>,
    gravity: &Bound<'py, PyAny>,
) -> PyResult<(Arr<'py>, Arr<'py>, f64)> {
    let means: In<'py> = arg(means, "means")?;
    let gravity: f64 = arg(gravity, "gravity")?;
    let m = rows::<3>(&means, "positions")?;
    let r = run(py, || cal::accelerometer(m, gravity))?;
    Ok((to_array(py, vec![r.bias])?, to_array(py, vec![r.scale])?, r.rms))
}

#[pyfunction]
#[pyo3(signature = (mag, radius=None))]
fn sens_mag_calibration<'py>(
    py: Python<'py>,
    mag: &Bound<'py, PyAny>,
    radius: Option<&Bound<'py, PyAny>>,
) -> PyResult<(Arr<'py>, Arr<'py>, f64, f64)> {
    let mag: In<'py> = arg(mag, "mag")?;
    let radius: Option<f64> = opt_arg(radius, "radius")?;
    let m = rows::<3>(&mag, "mag")?;
    let r = run(py, || cal::magnetometer(m, radius))?;
    Ok((to_array(py, vec![r.hard_iron])?, to_array(py, vec![r.correction])?, r.radius, r.rms))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(sens_allan_m, m)?)?;
    m.add_function(wrap_pyfunction!(sens_adev, m)?)?;
    m.add_function(wrap_pyfunction!(sens_allan_fit, m)?)?;
    m.add_function(wrap_pyfunction!(sens_allan_ci, m)?)?;
    m.add_function(wrap_pyfunction!(sens_gyro_bias, m)?)?;
    m.add_function(wrap_pyfunction!(sens_acc_calibration, m)?)?;
    m.add_function(wrap_pyfunction!(sens_mag_calibration, m)?)?;
    Ok(())
}
