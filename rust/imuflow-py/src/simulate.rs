//! Bindings of `imuflow::simulate`: motions, ideal signals and the simulator.

use crate::convert::{arg, flat, opt_arg, rows, run, to_array};
use imuflow::simulate as sim;
use numpy::{PyArray1, PyArray2, PyReadonlyArrayDyn};
use pyo3::prelude::*;

type In<'py> = PyReadonlyArrayDyn<'py, f64>;
type Arr<'py> = Bound<'py, PyArray2<f64>>;
type MotionOut<'py> = (Arr<'py>, Arr<'py>, Arr<'py>, Arr<'py>);

fn motion_out<'py>(py: Python<'py>, m: sim::Motion) -> PyResult<MotionOut<'py>> {
    let n = m.quat.len();
    let next = m.next_quat.unwrap_or([f64::NAN; 4]);
    Ok((
        to_array(py, m.quat)?,
        to_array(py, m.pos)?,
        to_array(py, m.acc.unwrap_or_else(|| vec![[f64::NAN; 3]; n]))?,
        to_array(py, vec![next])?,
    ))
}

fn one<const K: usize>(a: &In<'_>, name: &str) -> PyResult<[f64; K]> {
    let r = rows::<K>(a, name)?;
    r.first()
        .copied()
        .ok_or_else(|| crate::errors::ShapeError::new_err(format!("Expected `{name}` to have {K} values.")))
}

#[pyfunction]
fn sim_seed_fig8<'py>(
    py: Python<'py>,
    duration: &Bound<'py, PyAny>,
    rate: &Bound<'py, PyAny>,
    amplitude: &Bound<'py, PyAny>,
    period: &Bound<'py, PyAny>,
    rest: &Bound<'py, PyAny>,
    initial: &Bound<'py, PyAny>,
) -> PyResult<MotionOut<'py>> {
    let duration: f64 = arg(duration, "duration")?;
    let rate: f64 = arg(rate, "rate")?;
    let amplitude: f64 = arg(amplitude, "amplitude")?;
    let period: f64 = arg(period, "period")?;
    let rest: f64 = arg(rest, "rest")?;
    let initial: In<'py> = arg(initial, "initial")?;
    let q0 = one::<4>(&initial, "initial")?;
    motion_out(py, run(py, || sim::seed_fig8(duration, rate, amplitude, period, rest, q0))?)
}

#[pyfunction]
fn sim_stationary<'py>(
    py: Python<'py>,
    duration: &Bound<'py, PyAny>,
    rate: &Bound<'py, PyAny>,
    quat: &Bound<'py, PyAny>,
    pos: &Bound<'py, PyAny>,
) -> PyResult<MotionOut<'py>> {
    let duration: f64 = arg(duration, "duration")?;
    let rate: f64 = arg(rate, "rate")?;
    let quat: In<'py> = arg(quat, "quat")?;
    let pos: In<'py> = arg(pos, "pos")?;
    let (q, p) = (one::<4>(&quat, "quat")?, one::<3>(&pos, "pos")?);
    motion_out(py, run(py, || sim::stationary(duration, rate, q, p))?)
}

#[pyfunction]
#[pyo3(signature = (duration, rate, seed, peak_rate, peak_acc, bandwidth, components, initial=None))]
fn sim_random_motion<'py>(
    py: Python<'py>,
    duration: &Bound<'py, PyAny>,
    rate: &Bound<'py, PyAny>,
    seed: &Bound<'py, PyAny>,
    peak_rate: &Bound<'py, PyAny>,
    peak_acc: &Bound<'py, PyAny>,
    bandwidth: &Bound<'py, PyAny>,
    components: &Bound<'py, PyAny>,
    initial: Option<&Bound<'py, PyAny>>,
) -> PyResult<MotionOut<'py>> {
    let duration: f64 = arg(duration, "duration")?;
    let rate: f64 = arg(rate, "rate")?;
    let seed: u64 = arg(seed, "seed")?;
    let peak_rate: f64 = arg(peak_rate, "peak_rate")?;
    let peak_acc: f64 = arg(peak_acc, "peak_acc")?;
    let bandwidth: f64 = arg(bandwidth, "bandwidth")?;
    let components: usize = arg(components, "components")?;
    let initial: Option<In<'py>> = opt_arg(initial, "initial")?;
    let q0 = initial.as_ref().map(|q| one::<4>(q, "initial")).transpose()?;
    motion_out(
        py,
        run(py, || sim::random_motion(duration, rate, seed, peak_rate, peak_acc, bandwidth, components, q0))?,
    )
}

fn motion_in<'a>(
    quat: &'a In<'_>,
    pos: &'a In<'_>,
    acc: &'a Option<In<'_>>,
    next_quat: &Option<In<'_>>,
    rate: f64,
) -> PyResult<sim::MotionView<'a>> {
    Ok(sim::MotionView {
        quat: rows::<4>(quat, "quat")?,
        pos: rows::<3>(pos, "pos")?,
        acc: acc.as_ref().map(|a| rows::<3>(a, "acc")).transpose()?,
        next_quat: next_quat.as_ref().map(|q| one::<4>(q, "next_quat")).transpose()?,
        rate,
    })
}

fn frame(ned: bool) -> sim::Frame {
    if ned { sim::Frame::Ned } else { sim::Frame::Enu }
}

#[pyfunction]
#[pyo3(signature = (quat, pos, acc, next_quat, rate, ned, gravity, field))]
fn sim_ideal<'py>(
    py: Python<'py>,
    quat: &Bound<'py, PyAny>,
    pos: &Bound<'py, PyAny>,
    acc: Option<&Bound<'py, PyAny>>,
    next_quat: Option<&Bound<'py, PyAny>>,
    rate: &Bound<'py, PyAny>,
    ned: &Bound<'py, PyAny>,
    gravity: &Bound<'py, PyAny>,
    field: &Bound<'py, PyAny>,
) -> PyResult<(Arr<'py>, Arr<'py>, Arr<'py>)> {
    let quat: In<'py> = arg(quat, "quat")?;
    let pos: In<'py> = arg(pos, "pos")?;
    let acc: Option<In<'py>> = opt_arg(acc, "acc")?;
    let next_quat: Option<In<'py>> = opt_arg(next_quat, "next_quat")?;
    let rate: f64 = arg(rate, "rate")?;
    let ned: bool = arg(ned, "ned")?;
    let gravity: f64 = arg(gravity, "gravity")?;
    let field: (f64, f64, f64) = arg(field, "field")?;
    let m = motion_in(&quat, &pos, &acc, &next_quat, rate)?;
    let f = sim::MagneticField { strength: field.0, dip: field.1, declination: field.2 };
    let i = run(py, || sim::ideal(m, frame(ned), gravity, &f))?;
    Ok((to_array(py, i.gyr)?, to_array(py, i.acc)?, to_array(py, i.mag)?))
}

type Truth<'py> = (Arr<'py>, Arr<'py>, Arr<'py>, Arr<'py>, Arr<'py>);
type SimOut<'py> = (
    Arr<'py>,
    Arr<'py>,
    Arr<'py>,
    Option<Bound<'py, PyArray1<f64>>>,
    Bound<'py, PyArray1<bool>>,
    Vec<Truth<'py>>,
    (Arr<'py>, Arr<'py>, Arr<'py>),
);

#[pyfunction]
#[pyo3(signature = (quat, pos, acc, next_quat, rate, ned, gravity, field, errors, disturbances, seed))]
fn sim_simulate<'py>(
    py: Python<'py>,
    quat: &Bound<'py, PyAny>,
    pos: &Bound<'py, PyAny>,
    acc: Option<&Bound<'py, PyAny>>,
    next_quat: Option<&Bound<'py, PyAny>>,
    rate: &Bound<'py, PyAny>,
    ned: &Bound<'py, PyAny>,
    gravity: &Bound<'py, PyAny>,
    field: &Bound<'py, PyAny>,
    errors: &Bound<'py, PyAny>,
    disturbances: &Bound<'py, PyAny>,
    seed: &Bound<'py, PyAny>,
) -> PyResult<SimOut<'py>> {
    let quat: In<'py> = arg(quat, "quat")?;
    let pos: In<'py> = arg(pos, "pos")?;
    let acc: Option<In<'py>> = opt_arg(acc, "acc")?;
    let next_quat: Option<In<'py>> = opt_arg(next_quat, "next_quat")?;
    let rate: f64 = arg(rate, "rate")?;
    let ned: bool = arg(ned, "ned")?;
    let gravity: f64 = arg(gravity, "gravity")?;
    let field: (f64, f64, f64) = arg(field, "field")?;
    let errors: In<'py> = arg(errors, "errors")?;
    let disturbances: In<'py> = arg(disturbances, "disturbances")?;
    let seed: u64 = arg(seed, "seed")?;
    let m = motion_in(&quat, &pos, &acc, &next_quat, rate)?;
    let f = sim::MagneticField { strength: field.0, dip: field.1, declination: field.2 };
    let (e, d) = (flat(&errors, "errors")?, rows::<5>(&disturbances, "disturbances")?);
    let s = run(py, || {
        let e = sim::ImuErrors::from_flat(e, d)?;
        sim::simulate(m, frame(ned), gravity, &f, &e, seed)
    })?;
    let truth = s
        .truth
        .into_iter()
        .map(|t| {
            Ok((
                to_array(py, vec![t.bias])?,
                to_array(py, t.drift)?,
                to_array(py, vec![t.scale])?,
                to_array(py, vec![t.misalignment])?,
                to_array(py, vec![t.matrix])?,
            ))
        })
        .collect::<PyResult<Vec<_>>>()?;
    Ok((
        to_array(py, s.gyr)?,
        to_array(py, s.acc)?,
        to_array(py, s.mag)?,
        s.timestamps.map(|t| PyArray1::from_vec(py, t)),
        PyArray1::from_vec(py, s.dropped),
        truth,
        (to_array(py, s.ideal.gyr)?, to_array(py, s.ideal.acc)?, to_array(py, s.ideal.mag)?),
    ))
}

#[pyfunction]
fn sim_integrate<'py>(
    py: Python<'py>,
    q0: &Bound<'py, PyAny>,
    gyr: &Bound<'py, PyAny>,
    rate: &Bound<'py, PyAny>,
) -> PyResult<Arr<'py>> {
    let q0: In<'py> = arg(q0, "q0")?;
    let gyr: In<'py> = arg(gyr, "gyr")?;
    let rate: f64 = arg(rate, "rate")?;
    let (q0, g) = (one::<4>(&q0, "q0")?, rows::<3>(&gyr, "gyr")?);
    to_array(py, run(py, || Ok(sim::signals::integrate(q0, g, rate)))?)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(sim_seed_fig8, m)?)?;
    m.add_function(wrap_pyfunction!(sim_stationary, m)?)?;
    m.add_function(wrap_pyfunction!(sim_random_motion, m)?)?;
    m.add_function(wrap_pyfunction!(sim_ideal, m)?)?;
    m.add_function(wrap_pyfunction!(sim_simulate, m)?)?;
    m.add_function(wrap_pyfunction!(sim_integrate, m)?)?;
    Ok(())
}
