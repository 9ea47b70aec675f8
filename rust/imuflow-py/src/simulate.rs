//! Bindings of `imuflow::simulate`: motions, ideal signals and the simulator.

use crate::convert::{flat, rows, run, to_array};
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
    duration: f64,
    rate: f64,
    amplitude: f64,
    period: f64,
    rest: f64,
    initial: In<'py>,
) -> PyResult<MotionOut<'py>> {
    let q0 = one::<4>(&initial, "initial")?;
    motion_out(py, run(py, || sim::seed_fig8(duration, rate, amplitude, period, rest, q0))?)
}

#[pyfunction]
fn sim_stationary<'py>(
    py: Python<'py>,
    duration: f64,
    rate: f64,
    quat: In<'py>,
    pos: In<'py>,
) -> PyResult<MotionOut<'py>> {
    let (q, p) = (one::<4>(&quat, "quat")?, one::<3>(&pos, "pos")?);
    motion_out(py, run(py, || sim::stationary(duration, rate, q, p))?)
}

#[pyfunction]
#[pyo3(signature = (duration, rate, seed, peak_rate, peak_acc, bandwidth, components, initial=None))]
fn sim_random_motion<'py>(
    py: Python<'py>,
    duration: f64,
    rate: f64,
    seed: u64,
    peak_rate: f64,
    peak_acc: f64,
    bandwidth: f64,
    components: usize,
    initial: Option<In<'py>>,
) -> PyResult<MotionOut<'py>> {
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
    quat: In<'py>,
    pos: In<'py>,
    acc: Option<In<'py>>,
    next_quat: Option<In<'py>>,
    rate: f64,
    ned: bool,
    gravity: f64,
    field: (f64, f64, f64),
) -> PyResult<(Arr<'py>, Arr<'py>, Arr<'py>)> {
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
    quat: In<'py>,
    pos: In<'py>,
    acc: Option<In<'py>>,
    next_quat: Option<In<'py>>,
    rate: f64,
    ned: bool,
    gravity: f64,
    field: (f64, f64, f64),
    errors: In<'py>,
    disturbances: In<'py>,
    seed: u64,
) -> PyResult<SimOut<'py>> {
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
fn sim_integrate<'py>(py: Python<'py>, q0: In<'py>, gyr: In<'py>, rate: f64) -> PyResult<Arr<'py>> {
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
