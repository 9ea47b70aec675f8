//! Bindings of `imuflow::filters`: one class holding any filter, its `run` over a recording
//! (or a chunk of one), state access, and `filt_run_many`.

use crate::convert::{flat, rows, run};
use crate::errors::to_py;
use imuflow::filters::{self as fl, Dt, Filter, Job, Output, Settings};
use imuflow::orientation::Frame;
use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArrayDyn};
use pyo3::prelude::*;

type In<'py> = PyReadonlyArrayDyn<'py, f64>;

// One filter object lives per Python filter: boxing the large variant would buy nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Clone)]
enum Any {
    Gyro(fl::GyroIntegrator),
    Complementary(fl::Complementary),
    Madgwick(fl::Madgwick),
    Mahony(fl::Mahony),
    Euler(fl::EulerComplementary),
    Kalman(fl::Kalman),
}

macro_rules! each {
    ($any:expr, $f:ident => $body:expr) => {
        match $any {
            Any::Gyro($f) => $body,
            Any::Complementary($f) => $body,
            Any::Madgwick($f) => $body,
            Any::Mahony($f) => $body,
            Any::Euler($f) => $body,
            Any::Kalman($f) => $body,
        }
    };
}

/// One filter of any kind, in a given output frame.
#[pyclass(module = "imuflow._core", skip_from_py_object)]
#[derive(Clone)]
struct FilterCore {
    f: Any,
    frame: Frame,
}

type Arrays<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<u8>>);

fn arrays<'py>(py: Python<'py>, o: Output) -> PyResult<Arrays<'py>> {
    let n = o.quat.len();
    Ok((
        PyArray1::from_vec(py, o.quat.into_flattened()).reshape([n, 4])?,
        PyArray1::from_vec(py, o.bias.into_flattened()).reshape([n, 3])?,
        PyArray1::from_vec(py, o.flags),
    ))
}

/// Borrowed views of one recording (arrays were checked and made contiguous in Python).
struct Views<'a> {
    gyr: &'a [[f64; 3]],
    acc: &'a [[f64; 3]],
    mag: Option<&'a [[f64; 3]]>,
    dt: &'a [f64],
    q0: Option<[f64; 4]>,
}

impl<'a> Views<'a> {
    fn new(
        gyr: &'a In<'_>,
        acc: &'a In<'_>,
        mag: Option<&'a In<'_>>,
        dt: &'a In<'_>,
        q0: Option<&'a In<'_>>,
    ) -> PyResult<Self> {
        let q0 = match q0 {
            Some(q) => Some(*rows::<4>(q, "q0")?.first().ok_or_else(|| {
                crate::errors::ShapeError::new_err("Expected `q0` to have shape (4,), got an empty array.")
            })?),
            None => None,
        };
        Ok(Views {
            gyr: rows(gyr, "gyr")?,
            acc: rows(acc, "acc")?,
            mag: mag.map(|m| rows(m, "mag")).transpose()?,
            dt: flat(dt, "dt")?,
            q0,
        })
    }

    fn job(&self) -> Job<'a> {
        Job { gyr: self.gyr, acc: self.acc, mag: self.mag, dt: Dt::of(self.dt, self.gyr.len()), q0: self.q0 }
    }
}

fn make<S: Settings>(settings: &[(String, f64)]) -> PyResult<S> {
    S::from_pairs(settings).map_err(to_py)
}

#[pymethods]
impl FilterCore {
    #[new]
    fn new(kind: &str, settings: Vec<(String, f64)>, frame: &str) -> PyResult<Self> {
        let frame = Frame::parse(frame).map_err(to_py)?;
        let f = match kind {
            "gyro" => {
                if let Some((k, _)) = settings.first() {
                    return Err(to_py(imuflow::Error::Value {
                        arg: "settings",
                        msg: format!("GyroIntegrator has no settings, got `{k}`."),
                    }));
                }
                Any::Gyro(fl::GyroIntegrator::default())
            }
            "complementary" => Any::Complementary(fl::Complementary::new(make(&settings)?)),
            "madgwick" => Any::Madgwick(make(&settings)?),
            "mahony" => Any::Mahony(make(&settings)?),
            "euler" => Any::Euler(make(&settings)?),
            "kalman" => Any::Kalman(fl::Kalman::new(make(&settings)?)),
            _ => {
                return Err(to_py(imuflow::Error::Value {
                    arg: "kind",
                    msg: format!("unknown filter {kind:?}."),
                }));
            }
        };
        Ok(FilterCore { f, frame })
    }

    /// Runs over one recording or chunk from the current state.
    #[pyo3(signature = (gyr, acc, mag, dt, q0=None))]
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        gyr: In<'py>,
        acc: In<'py>,
        mag: Option<In<'py>>,
        dt: In<'py>,
        q0: Option<In<'py>>,
    ) -> PyResult<Arrays<'py>> {
        let v = Views::new(&gyr, &acc, mag.as_ref(), &dt, q0.as_ref())?;
        let job = v.job();
        let frame = self.frame;
        let f = &mut self.f;
        let out = run(py, move || each!(f, x => fl::run(x, &job, frame)))?;
        arrays(py, out)
    }

    /// The state as a flat float64 array.
    fn get_state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, each!(&self.f, x => x.state()))
    }

    /// Restores a state read with `get_state`.
    fn set_state(&mut self, state: In<'_>) -> PyResult<()> {
        let s = flat(&state, "state")?;
        each!(&mut self.f, x => x.set_state(s)).map_err(to_py)
    }

    /// An independent copy (settings and state).
    fn copy(&self) -> Self {
        self.clone()
    }
}

type JobArgs<'py> = (In<'py>, In<'py>, Option<In<'py>>, In<'py>, Option<In<'py>>);

/// Recordings whose arrays are borrowed at a time in [`filt_run_many`]: rust-numpy checks each
/// new borrow against every live one of the same base array, so borrowing all recordings at
/// once was quadratic in their number (10⁴ windows of one array: 0.74 s instead of 0.05 s).
/// 64 rather than 256 took another 0.8 µs off each of 10⁴ windows of 100 samples (32 gained
/// nothing more); a batch still gives the thread pool plenty of work.
const BATCH: usize = 64;

/// Runs copies of `core` (in its current state) over many recordings in parallel with the GIL
/// released. Returns, in order, a `(quat, bias, flags)` tuple or the exception of each recording.
#[pyfunction]
fn filt_run_many<'py>(
    py: Python<'py>,
    core: &FilterCore,
    jobs: Vec<Bound<'py, PyAny>>,
) -> PyResult<Vec<Py<PyAny>>> {
    let mut out = Vec::with_capacity(jobs.len());
    for batch in jobs.chunks(BATCH) {
        let args: Vec<PyResult<JobArgs<'py>>> = batch.iter().map(|j| j.extract()).collect();
        let views: Vec<PyResult<Views<'_>>> = args
            .iter()
            .map(|a| match a {
                Ok((g, a, m, d, q)) => Views::new(g, a, m.as_ref(), d, q.as_ref()),
                Err(e) => Err(e.clone_ref(py)),
            })
            .collect();
        let ok: Vec<Job<'_>> = views.iter().filter_map(|v| v.as_ref().ok().map(|v| v.job())).collect();
        let (f, frame) = (&core.f, core.frame);
        let mut results = run(py, move || Ok(each!(f, x => fl::run_many(x, &ok, frame))))?.into_iter();
        for v in views {
            let item: PyResult<Py<PyAny>> = match v {
                Err(e) => Ok(e.into_value(py).into_any()),
                Ok(_) => match results.next() {
                    Some(Ok(o)) => Ok(arrays(py, o)?.into_pyobject(py)?.into_any().unbind()),
                    Some(Err(e)) => Ok(to_py(e).into_value(py).into_any()),
                    None => unreachable!("one result per valid job"),
                },
            };
            out.push(item?);
        }
    }
    Ok(out)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<FilterCore>()?;
    m.add_function(wrap_pyfunction!(filt_run_many, m)?)?;
    Ok(())
}
