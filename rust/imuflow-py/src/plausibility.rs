//! Bindings of `imuflow::sensors::plausibility` (unit names and factors, unit checks, gaps) and
//! of `imuflow::text` (the rows of CSV result files).

use crate::convert::{arg, flat, opt_arg, rows, run};
use imuflow::sensors::plausibility as pl;
use numpy::{PyArray1, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;

type In<'py> = PyReadonlyArrayDyn<'py, f64>;

/// The canonical name of a unit of `quantity` ("gyr", "acc", "mag", "time") and its factor to
/// rad/s, m/s², µT or s (0 for arbitrary magnetometer units).
#[pyfunction]
fn io_unit(quantity: &Bound<'_, PyAny>, text: &Bound<'_, PyAny>) -> PyResult<(&'static str, f64)> {
    let quantity: &str = arg(quantity, "quantity")?;
    let text: &str = arg(text, "text")?;
    let u = run_now(|| pl::unit(pl::Quantity::parse(quantity)?, text))?;
    Ok((u.name, u.factor))
}

/// `data` (N, 3) raw values in `declared`: (statistic, plausible, guessed unit or None).
#[pyfunction]
fn io_check_units<'py>(
    py: Python<'py>,
    quantity: &Bound<'py, PyAny>,
    data: &Bound<'py, PyAny>,
    declared: &Bound<'py, PyAny>,
) -> PyResult<(f64, bool, Option<&'static str>)> {
    let quantity: &str = arg(quantity, "quantity")?;
    let data: In<'py> = arg(data, "data")?;
    let declared: &str = arg(declared, "declared")?;
    let q = run_now(|| pl::Quantity::parse(quantity))?;
    let d = rows::<3>(&data, quantity)?;
    let c = run(py, || pl::check_units(q, d, declared))?;
    Ok((c.statistic, c.plausible, c.guess))
}

/// Gaps of increasing timestamps: (rows, start times, intervals, missing samples, nominal period);
/// for a block of a longer series, the previous block's `last_time` and the `nominal` period.
#[pyfunction]
#[pyo3(signature = (timestamps, last_time=None, nominal=None))]
#[allow(clippy::type_complexity)]
fn io_gaps<'py>(
    py: Python<'py>,
    timestamps: &Bound<'py, PyAny>,
    last_time: Option<&Bound<'py, PyAny>>,
    nominal: Option<&Bound<'py, PyAny>>,
) -> PyResult<(
    Bound<'py, PyArray1<i64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<i64>>,
    f64,
)> {
    let timestamps: In<'py> = arg(timestamps, "timestamps")?;
    let last_time: Option<f64> = opt_arg(last_time, "last_time")?;
    let nominal: Option<f64> = opt_arg(nominal, "nominal")?;
    let t = flat(&timestamps, "timestamps")?;
    let (g, nominal) = run(py, || pl::gaps_after(t, last_time, nominal))?;
    Ok((
        PyArray1::from_vec(py, g.iter().map(|x| x.row as i64).collect()),
        PyArray1::from_vec(py, g.iter().map(|x| x.start).collect()),
        PyArray1::from_vec(py, g.iter().map(|x| x.interval).collect()),
        PyArray1::from_vec(py, g.iter().map(|x| x.missing as i64).collect()),
        nominal,
    ))
}

/// The limits of the checks: (standard gravity m/s², gyroscope limit rad/s, field range µT).
#[pyfunction]
fn io_limits() -> (f64, f64, (f64, f64)) {
    (pl::GRAVITY, pl::GYR_LIMIT, pl::MAG_RANGE)
}

/// The filters' gap definition: intervals longer than this many nominal periods.
#[pyfunction]
fn io_gap_factor() -> f64 {
    imuflow::filters::GAP_FACTOR
}

/// The CSV text (UTF-8 bytes, as a uint8 array that owns the core's buffer: no copy) of a
/// C-contiguous (N, K) float64 table: shortest round-trip values.
#[pyfunction]
fn io_csv_rows<'py>(py: Python<'py>, table: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray1<u8>>> {
    let table: In<'py> = arg(table, "table")?;
    let shape = table.shape().to_vec();
    if shape.len() != 2 {
        return Err(crate::errors::ShapeError::new_err(format!(
            "Expected `table` to have shape (N, K), got {shape:?}."
        )));
    }
    let t = flat(&table, "table")?;
    let text = run(py, || imuflow::text::csv_rows(t, shape[1]))?;
    Ok(PyArray1::from_vec(py, text))
}

/// The first infinite cell `(row, column)` of an (N, K) float64 table, or None (NaN is missing data).
#[pyfunction]
fn io_first_infinite<'py>(py: Python<'py>, table: &Bound<'py, PyAny>) -> PyResult<Option<(usize, usize)>> {
    let table: In<'py> = arg(table, "table")?;
    let shape = table.shape().to_vec();
    let columns = match shape.len() {
        1 => 1,
        2 => shape[1],
        _ => {
            return Err(crate::errors::ShapeError::new_err(format!(
                "Expected `table` to have shape (N,) or (N, K), got {shape:?}."
            )));
        }
    };
    let t = flat(&table, "table")?;
    run(py, || imuflow::text::first_infinite(t, columns))
}

fn run_now<T>(f: impl FnOnce() -> imuflow::Result<T>) -> PyResult<T> {
    f().map_err(crate::errors::to_py)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(io_unit, m)?)?;
    m.add_function(wrap_pyfunction!(io_check_units, m)?)?;
    m.add_function(wrap_pyfunction!(io_gaps, m)?)?;
    m.add_function(wrap_pyfunction!(io_limits, m)?)?;
    m.add_function(wrap_pyfunction!(io_gap_factor, m)?)?;
    m.add_function(wrap_pyfunction!(io_csv_rows, m)?)?;
    m.add_function(wrap_pyfunction!(io_first_infinite, m)?)?;
    Ok(())
}
