//! Python bindings of imuflow, built as the extension module `imuflow._core`.
//!
//! This crate only converts arrays, releases the GIL and maps errors; all maths lives in the
//! `imuflow` crate. The Python package (`python/imuflow`) checks shapes and dtypes and hands
//! C-contiguous float64 arrays to these functions.

mod align;
#[cfg(target_os = "linux")]
mod alloc;
mod convert;
mod errors;
mod filters;
mod kinematics;
mod orientation;
mod plausibility;
mod position;
mod rotation;
mod sensors;
mod simulate;
mod smooth;

use crate::convert::arg;
use pyo3::prelude::*;

#[cfg(target_os = "linux")]
#[global_allocator]
static ALLOC: alloc::HugePageHint = alloc::HugePageHint;

/// Sets how many threads batch functions and `run_many` may use: 0, the default, means one per
/// core; 1 is single-threaded (as in the worker processes of a pool of one's own); at most 1024.
#[pyfunction]
fn set_num_threads(n: &Bound<'_, PyAny>) -> PyResult<()> {
    let n: usize = arg(n, "n")?;
    imuflow::set_num_threads(n).map_err(errors::to_py)
}

/// `rate` (Hz) as every API takes it (`imuflow::error::check_rate`), for the Python-level
/// functions that only pass it on to NumPy.
#[pyfunction]
fn check_rate(rate: &Bound<'_, PyAny>) -> PyResult<f64> {
    let rate: f64 = arg(rate, "rate")?;
    imuflow::error::check_rate("rate", rate).map_err(errors::to_py)
}

/// The number of threads batch functions and `run_many` may use.
#[pyfunction]
fn num_threads() -> usize {
    imuflow::num_threads()
}

/// Caps the instruction set of the vectorised kernels ("auto", "scalar", "baseline", "avx2",
/// "avx512"; never above the CPU's) and returns the level now in use.
#[pyfunction]
fn set_simd(level: &Bound<'_, PyAny>) -> PyResult<&'static str> {
    let level: &str = arg(level, "level")?;
    let l = imuflow::simd::Level::parse(level).map_err(errors::to_py)?;
    Ok(imuflow::simd::set_level(l).name())
}

/// The instruction set the vectorised kernels use now, and the best this CPU supports.
#[pyfunction]
fn simd_level() -> (&'static str, &'static str) {
    (imuflow::simd::level().name(), imuflow::simd::detected().name())
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    errors::register(m)?;
    rotation::register(m)?;
    align::register(m)?;
    simulate::register(m)?;
    sensors::register(m)?;
    filters::register(m)?;
    orientation::register(m)?;
    position::register(m)?;
    smooth::register(m)?;
    kinematics::register(m)?;
    plausibility::register(m)?;
    m.add_function(wrap_pyfunction!(set_num_threads, m)?)?;
    m.add_function(wrap_pyfunction!(check_rate, m)?)?;
    m.add_function(wrap_pyfunction!(num_threads, m)?)?;
    m.add_function(wrap_pyfunction!(set_simd, m)?)?;
    m.add_function(wrap_pyfunction!(simd_level, m)?)?;
    Ok(())
}
