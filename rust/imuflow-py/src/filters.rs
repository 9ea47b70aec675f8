//! Bindings of `imuflow::filters` and `imuflow::offline`: one class per filter of the core's
//! list (`for_each_filter!`, so a filter the core lists cannot be missing here), each a
//! `Stream` of that filter with typed settings, its state, pickling and `run_many`; and the
//! offline estimator.

use crate::convert::{arg, flat, opt_arg, rows, run, to_array};
use crate::errors::to_py;
use imuflow::filters::{Chunk, Kind, Samples, Settings, Spacing, Value, lanes};
use imuflow::orientation::Frame;
use numpy::{PyArray1, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyTuple};

type In<'py> = PyReadonlyArrayDyn<'py, f64>;

/// A Python value as a setting's value; the core checks its kind and range.
fn value(name: &str, v: &Bound<'_, PyAny>) -> PyResult<Value> {
    if v.is_none() {
        return Ok(Value::None);
    }
    if v.is_instance_of::<PyBool>() || v.get_type().name()?.to_cow()?.starts_with("bool") {
        return Ok(Value::Bool(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(v.extract::<i64>().map_or_else(|_| Value::Float(f64::INFINITY), Value::Int));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(Value::Float(v.extract()?));
    }
    // NumPy scalars and other numbers.
    if let Ok(i) = v.extract::<i64>() {
        return Ok(Value::Int(i));
    }
    v.extract::<f64>().map(Value::Float).map_err(|_| {
        to_py(imuflow::Error::Value {
            arg: "settings",
            msg: format!(
                "`{name}` must be a number, a bool or None, got {}.",
                v.repr().map_or_else(|_| "?".into(), |r| r.to_string())
            ),
        })
    })
}

fn py_value(py: Python<'_>, v: Value) -> PyResult<Py<PyAny>> {
    Ok(match v {
        Value::Bool(b) => PyBool::new(py, b).to_owned().into_any().unbind(),
        Value::Int(i) => i.into_pyobject(py)?.into_any().unbind(),
        Value::Float(x) => x.into_pyobject(py)?.into_any().unbind(),
        Value::None => py.None(),
    })
}

/// Settings as a dict of typed values.
fn settings_dict<'py, S: Settings>(py: Python<'py>, s: &S) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in s.values() {
        d.set_item(k, py_value(py, v)?)?;
    }
    Ok(d)
}

/// `base` with the settings of a dict (keyword arguments) applied.
fn settings_from<S: Settings>(mut base: S, given: Option<&Bound<'_, PyDict>>) -> PyResult<S> {
    if let Some(d) = given {
        for (k, v) in d.iter() {
            let name: String = k.extract()?;
            base.set(&name, value(&name, &v)?).map_err(to_py)?;
        }
    }
    Ok(base)
}

/// A declared setting for Python: `(name, type, doc, default)`.
type FieldInfo = (&'static str, &'static str, &'static str, Py<PyAny>);

/// The declared settings.
fn fields<S: Settings>(py: Python<'_>) -> PyResult<Vec<FieldInfo>> {
    let d = S::default();
    S::FIELDS
        .iter()
        .map(|f| {
            let kind = match f.kind {
                Kind::Bool => "bool",
                Kind::Int => "int",
                Kind::Float => "float",
                Kind::OptFloat => "float | None",
            };
            Ok((f.name, kind, f.doc, py_value(py, d.get(f.name).unwrap_or(Value::None))?))
        })
        .collect()
}

fn frame(s: &str) -> PyResult<Frame> {
    Frame::parse(s).map_err(to_py)
}

/// One recording's arrays as Python gave them (C-contiguous float64, checked in Python).
struct Arrays<'py> {
    gyr: In<'py>,
    acc: In<'py>,
    mag: Option<In<'py>>,
    rate: Option<f64>,
    period: Option<f64>,
    intervals: Option<In<'py>>,
    timestamps: Option<In<'py>>,
    q0: Option<In<'py>>,
}

impl<'py> Arrays<'py> {
    /// The arguments of a `run`, each converted by name; `dt` is a period (a float) or
    /// intervals (an array).
    #[allow(clippy::too_many_arguments)]
    fn new(
        gyr: &Bound<'py, PyAny>,
        acc: &Bound<'py, PyAny>,
        mag: Option<&Bound<'py, PyAny>>,
        rate: Option<&Bound<'py, PyAny>>,
        dt: Option<&Bound<'py, PyAny>>,
        timestamps: Option<&Bound<'py, PyAny>>,
        q0: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Self> {
        let gyr: In<'py> = arg(gyr, "gyr")?;
        let acc: In<'py> = arg(acc, "acc")?;
        let mag: Option<In<'py>> = opt_arg(mag, "mag")?;
        let rate: Option<f64> = opt_arg(rate, "rate")?;
        let timestamps: Option<In<'py>> = opt_arg(timestamps, "timestamps")?;
        let q0: Option<In<'py>> = opt_arg(q0, "q0")?;
        let (mut period, mut intervals) = (None, None);
        if let Some(d) = dt {
            match d.extract::<In<'py>>() {
                Ok(a) => intervals = Some(a),
                Err(_) => period = Some(d.extract::<f64>()?),
            }
        }
        Ok(Arrays { gyr, acc, mag, rate, period, intervals, timestamps, q0 })
    }

    /// From a `(gyr, acc, mag, rate, timestamps)` tuple of `run_many`.
    fn from_job(job: &Bound<'py, PyAny>) -> PyResult<Self> {
        let (gyr, acc, mag, rate, timestamps): (
            In<'py>,
            In<'py>,
            Option<In<'py>>,
            Option<f64>,
            Option<In<'py>>,
        ) = job.extract()?;
        Ok(Arrays { gyr, acc, mag, rate, period: None, intervals: None, timestamps, q0: None })
    }

    fn samples(&self) -> PyResult<Samples<'_>> {
        let q0 = match &self.q0 {
            Some(q) => Some(*rows::<4>(q, "q0")?.first().ok_or_else(|| {
                crate::errors::ShapeError::new_err("Expected `q0` to have shape (4,), got an empty array.")
            })?),
            None => None,
        };
        let intervals = self.intervals.as_ref().map(|d| flat(d, "dt")).transpose()?;
        let timestamps = self.timestamps.as_ref().map(|t| flat(t, "timestamps")).transpose()?;
        Ok(Samples {
            gyr: rows(&self.gyr, "gyr")?,
            acc: rows(&self.acc, "acc")?,
            mag: self.mag.as_ref().map(|m| rows(m, "mag")).transpose()?,
            spacing: Spacing::one_of(self.rate, self.period, intervals, timestamps).map_err(to_py)?,
            q0,
        })
    }
}

/// `(quat (N, 4), bias (N, 3), flags (N,) uint8, gap (N,) bool, sigma (N, 2) or None)`;
/// `sigma` (the Kalman filter's tilt and heading standard deviations) is `None` when empty.
fn chunk<'py>(py: Python<'py>, c: Chunk) -> PyResult<Bound<'py, PyTuple>> {
    let Chunk { out, gap } = c;
    let sigma =
        if out.sigma.is_empty() { py.None().into_bound(py) } else { to_array(py, out.sigma)?.into_any() };
    PyTuple::new(
        py,
        [
            to_array(py, out.quat)?.into_any(),
            to_array(py, out.bias)?.into_any(),
            PyArray1::from_vec(py, out.flags).into_any(),
            PyArray1::from_vec(py, gap).into_any(),
            sigma,
        ],
    )
}

/// Recordings whose arrays are borrowed at a time in `run_many`: rust-numpy checks each new
/// borrow against every live one of the same base array, so borrowing all recordings at once
/// was quadratic in their number; 64 keeps the pool busy.
const BATCH: usize = 64;

/// Runs `f` over recordings given as `run_many` tuples, `BATCH` at a time with the GIL
/// released; returns, in order, a result tuple or the exception of each recording.
fn many<'py>(
    py: Python<'py>,
    jobs: &[Bound<'py, PyAny>],
    f: impl Fn(&[Samples<'_>]) -> Vec<imuflow::Result<Chunk>> + Sync,
) -> PyResult<Vec<Py<PyAny>>> {
    let mut out = Vec::with_capacity(jobs.len());
    for batch in jobs.chunks(BATCH) {
        let arrays: Vec<PyResult<Arrays<'py>>> = batch.iter().map(Arrays::from_job).collect();
        let samples: Vec<PyResult<Samples<'_>>> = arrays
            .iter()
            .map(|a| match a {
                Ok(a) => a.samples(),
                Err(e) => Err(e.clone_ref(py)),
            })
            .collect();
        let ok: Vec<Samples<'_>> = samples.iter().filter_map(|s| s.as_ref().ok().copied()).collect();
        let mut results = run(py, || Ok(f(&ok)))?.into_iter();
        for s in samples {
            let item = match s {
                Err(e) => e.into_value(py).into_any(),
                Ok(_) => match results.next() {
                    Some(Ok(c)) => chunk(py, c)?.into_any().unbind(),
                    Some(Err(e)) => to_py(e).into_value(py).into_any(),
                    None => unreachable!("one result per valid recording"),
                },
            };
            out.push(item);
        }
    }
    Ok(out)
}

/// One class per filter: `$ty::$ty` wraps `Stream<imuflow::filters::$ty>`.
macro_rules! filter_classes {
    ($($name:literal => $ty:ident,)*) => {
        $(
            #[allow(non_snake_case)]
            pub mod $ty {
                use super::*;
                use imuflow::filters::{Filter, Stream};

                type Core = imuflow::filters::$ty;
                type CoreSettings = <Core as Filter>::Settings;

                #[doc = concat!("The core's `", stringify!($ty), "` filter fed chunk by chunk.")]
                #[pyclass(module = "imuflow._core", skip_from_py_object)]
                #[derive(Clone)]
                pub struct $ty {
                    pub(crate) s: Stream<Core>,
                }

                impl $ty {
                    pub(crate) fn build(frame_name: &str, settings: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
                        let settings = settings_from(CoreSettings::default(), settings)?;
                        let f = Core::with_settings(settings).map_err(to_py)?;
                        Ok($ty { s: Stream::new(f, frame(frame_name)?) })
                    }

                    pub(crate) fn settings_of(&self) -> &CoreSettings {
                        self.s.filter().settings()
                    }
                }

                #[pymethods]
                impl $ty {
                    #[new]
                    #[pyo3(signature = (*, frame = "ENU", **settings))]
                    fn new(frame: &str, settings: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
                        Self::build(frame, settings)
                    }

                    /// The registry name.
                    #[classattr]
                    const NAME: &'static str = $name;

                    /// The declared settings: `(name, type, doc, default)` each.
                    #[staticmethod]
                    fn fields(py: Python<'_>) -> PyResult<Vec<FieldInfo>> {
                        fields::<CoreSettings>(py)
                    }

                    /// The settings, typed.
                    #[getter]
                    fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
                        settings_dict(py, self.settings_of())
                    }

                    /// Sets one setting (checked); gains derived from the old value are recomputed.
                    fn set(&mut self, name: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
                        let mut s = self.settings_of().clone();
                        s.set(name, super::value(name, value)?).map_err(to_py)?;
                        self.s.set_settings(s).map_err(to_py)
                    }

                    /// The output frame.
                    #[getter]
                    fn frame(&self) -> &'static str {
                        self.s.frame().name()
                    }

                    /// Runs over the next chunk (see `Stream::update`).
                    #[pyo3(signature = (gyr, acc, mag = None, *, rate = None, dt = None, timestamps = None, q0 = None))]
                    #[allow(clippy::too_many_arguments)]
                    fn run<'py>(
                        &mut self,
                        py: Python<'py>,
                        gyr: &Bound<'py, PyAny>,
                        acc: &Bound<'py, PyAny>,
                        mag: Option<&Bound<'py, PyAny>>,
                        rate: Option<&Bound<'py, PyAny>>,
                        dt: Option<&Bound<'py, PyAny>>,
                        timestamps: Option<&Bound<'py, PyAny>>,
                        q0: Option<&Bound<'py, PyAny>>,
                    ) -> PyResult<Bound<'py, PyTuple>> {
                        let a = Arrays::new(gyr, acc, mag, rate, dt, timestamps, q0)?;
                        let samples = a.samples()?;
                        let s = &mut self.s;
                        let c = run(py, move || s.update(&samples))?;
                        chunk(py, c)
                    }

                    /// A fresh copy of this filter (its current state) over each `(gyr, acc, mag,
                    /// rate, timestamps)`, in parallel with the GIL released; in SIMD lanes where
                    /// the filter has a lane kernel (`lanes_engine`), bit-identical either way.
                    fn run_many<'py>(&self, py: Python<'py>, jobs: &Bound<'py, PyAny>) -> PyResult<Vec<Py<PyAny>>> {
                        let jobs: Vec<Bound<'py, PyAny>> = arg(jobs, "jobs")?;
                        many(py, &jobs, |s| lanes::stream_many(&self.s, s).0)
                    }

                    /// Whether this filter has a lane kernel (see `imuflow::filters::lanes`).
                    #[classattr]
                    const LANES: bool = <Core as Filter>::LANE_KERNEL;

                    /// The engine `run_many`, `run_stacked` and `score_grid` use now:
                    /// "lanes" or "single" (no lane kernel, or the SIMD level is "scalar").
                    #[staticmethod]
                    fn lanes_engine() -> &'static str {
                        if lanes::available::<Core>() { "lanes" } else { "single" }
                    }

                    /// A fresh copy of this filter (its current state) over each of `R` windows
                    /// of `N` samples: `gyr`, `acc`, `mag` C-contiguous `(R, N, 3)`; spacing a
                    /// rate, a period or `(R, N)` timestamps. Returns `(quat (R·N, 4), bias
                    /// (R·N, 3), flags (R·N,), gap (R·N,), errors, engine)`, `errors` one entry
                    /// per window: `None` or the window's exception (its rows are NaN).
                    #[pyo3(signature = (gyr, acc, mag = None, *, rate = None, dt = None, timestamps = None))]
                    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
                    fn run_stacked<'py>(
                        &self,
                        py: Python<'py>,
                        gyr: &Bound<'py, PyAny>,
                        acc: &Bound<'py, PyAny>,
                        mag: Option<&Bound<'py, PyAny>>,
                        rate: Option<&Bound<'py, PyAny>>,
                        dt: Option<&Bound<'py, PyAny>>,
                        timestamps: Option<&Bound<'py, PyAny>>,
                    ) -> PyResult<(Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>, Bound<'py, PyAny>, Vec<Py<PyAny>>, &'static str)> {
                        let gyr: In<'py> = arg(gyr, "gyr")?;
                        let acc: In<'py> = arg(acc, "acc")?;
                        let mag: Option<In<'py>> = opt_arg(mag, "mag")?;
                        let rate: Option<f64> = opt_arg(rate, "rate")?;
                        let dt: Option<f64> = opt_arg(dt, "dt")?;
                        let timestamps: Option<In<'py>> = opt_arg(timestamps, "timestamps")?;
                        let windows = gyr.shape().first().copied().unwrap_or(0);
                        let g = rows::<3>(&gyr, "gyr")?;
                        let a = rows::<3>(&acc, "acc")?;
                        let m = mag.as_ref().map(|m| rows::<3>(m, "mag")).transpose()?;
                        let t = timestamps.as_ref().map(|t| flat(t, "timestamps")).transpose()?;
                        let spacing = Spacing::one_of(rate, dt, None, t).map_err(to_py)?;
                        let (f, frame) = (self.s.filter(), self.s.frame());
                        let (quat, bias, flags, gap, res, engine) = run(py, move || {
                            if a.len() != g.len() {
                                return Err(imuflow::Error::Length { args: ("gyr", "acc"), got: (g.len(), a.len()) });
                            }
                            if let Some(m) = m && m.len() != g.len() {
                                return Err(imuflow::Error::Length { args: ("gyr", "mag"), got: (g.len(), m.len()) });
                            }
                            let mut timed = Vec::new();
                            let jobs = lanes::stacked_jobs(g, a, m, windows, spacing, &mut timed)?;
                            let n = g.len();
                            let (mut q, mut b, mut fl) = (vec![[0.0; 4]; n], vec![[0.0; 3]; n], vec![0u8; n]);
                            let (res, engine) = lanes::run_stacked(f, &jobs, frame, &mut q, &mut b, &mut fl);
                            let gap: Vec<bool> = timed.into_iter().flat_map(|t| t.gap).collect();
                            Ok((q, b, fl, gap, res, engine))
                        })?;
                        let errors = res
                            .into_iter()
                            .map(|r| match r {
                                Ok(()) => py.None(),
                                Err(e) => to_py(e).into_value(py).into_any(),
                            })
                            .collect();
                        Ok((
                            to_array(py, quat)?.into_any(),
                            to_array(py, bias)?.into_any(),
                            PyArray1::from_vec(py, flags).into_any(),
                            PyArray1::from_vec(py, gap).into_any(),
                            errors,
                            engine.name(),
                        ))
                    }

                    /// BROAD scores of every setting dict (over the defaults, this filter's frame)
                    /// on every `(gyr, acc, mag, rate, timestamps)` recording against its
                    /// `(quat (N, 4), mask (N,) bool or None)` reference, `remove[r]` whether that
                    /// recording's heading offset is removed, `metrics` `(error, statistic)`
                    /// pairs. Returns `(values (K·R·M,), offsets (K·R,), samples (K·R,), errors,
                    /// engine)`, setting-major; `errors` one entry per run, `None` or its exception.
                    #[allow(clippy::type_complexity)]
                    fn score_grid<'py>(
                        &self,
                        py: Python<'py>,
                        settings: &Bound<'py, PyAny>,
                        jobs: &Bound<'py, PyAny>,
                        refs: &Bound<'py, PyAny>,
                        metrics: &Bound<'py, PyAny>,
                        remove: &Bound<'py, PyAny>,
                    ) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<u64>>, Vec<Py<PyAny>>, &'static str)> {
                        let settings: Vec<Bound<'py, PyDict>> = arg(settings, "settings")?;
                        let jobs: Vec<Bound<'py, PyAny>> = arg(jobs, "jobs")?;
                        let refs: Vec<(In<'py>, Option<PyReadonlyArrayDyn<'py, bool>>)> = arg(refs, "refs")?;
                        let metrics: Vec<(String, String)> = arg(metrics, "metrics")?;
                        let remove: Vec<bool> = arg(remove, "remove")?;
                        let scoring = lanes::Scoring {
                            metrics: metrics
                                .iter()
                                .map(|(w, s)| Ok((lanes::Which::parse(w)?, lanes::Stat::parse(s)?)))
                                .collect::<imuflow::Result<Vec<_>>>()
                                .map_err(to_py)?,
                        };
                        let filters = settings
                            .iter()
                            .map(|d| {
                                let s = settings_from(CoreSettings::default(), Some(d))?;
                                Core::with_settings(s).map_err(to_py)
                            })
                            .collect::<PyResult<Vec<Core>>>()?;
                        if refs.len() != jobs.len() || remove.len() != jobs.len() {
                            return Err(to_py(imuflow::Error::Value {
                                arg: "refs",
                                msg: format!("expected one reference and one `remove` per recording ({}), got {} and {}.", jobs.len(), refs.len(), remove.len()),
                            }));
                        }
                        let arrays = jobs.iter().map(Arrays::from_job).collect::<PyResult<Vec<_>>>()?;
                        let samples = arrays.iter().map(|a| a.samples()).collect::<PyResult<Vec<_>>>()?;
                        let mut references = Vec::with_capacity(refs.len());
                        for (q, m) in &refs {
                            let mask = match m {
                                Some(m) => Some(m.as_slice().map_err(|_| {
                                    crate::errors::ShapeError::new_err("Expected `mask` to be a C-contiguous bool array.")
                                })?),
                                None => None,
                            };
                            references.push(lanes::Reference { quat: rows::<4>(q, "quat")?, mask });
                        }
                        let frame = self.s.frame();
                        let (k, r, m) = (filters.len(), samples.len(), scoring.metrics.len());
                        let (scores, engine) = run(py, move || {
                            let mut timed = Vec::with_capacity(r);
                            for s in &samples {
                                timed.push(imuflow::filters::TimeBase::default().next(s.gyr.len(), s.spacing)?);
                            }
                            let jobs = samples
                                .iter()
                                .zip(&timed)
                                .map(|(s, t)| s.job(&t.dt))
                                .collect::<imuflow::Result<Vec<_>>>()?;
                            Ok(lanes::score_grid(&filters, &jobs, &references, &remove, &scoring, frame))
                        })?;
                        let mut values = Vec::with_capacity(k * r * m);
                        let (mut offsets, mut counts, mut errors) = (Vec::new(), Vec::new(), Vec::new());
                        for s in scores {
                            match s {
                                Ok(s) => {
                                    values.extend(s.values);
                                    offsets.push(s.heading_offset.unwrap_or(f64::NAN));
                                    counts.push(s.samples as u64);
                                    errors.push(py.None());
                                }
                                Err(e) => {
                                    values.extend(std::iter::repeat_n(f64::NAN, m));
                                    offsets.push(f64::NAN);
                                    counts.push(0);
                                    errors.push(to_py(e).into_value(py).into_any());
                                }
                            }
                        }
                        Ok((
                            PyArray1::from_vec(py, values),
                            PyArray1::from_vec(py, offsets),
                            PyArray1::from_vec(py, counts),
                            errors,
                            engine.name(),
                        ))
                    }

                    /// Back to the initial state.
                    fn reset(&mut self) {
                        self.s.reset();
                    }

                    /// The state (the filter's, then the time base's) as numbers.
                    fn get_state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
                        PyArray1::from_vec(py, self.s.state_values())
                    }

                    /// Restores a state read with `get_state` (checked).
                    fn set_state(&mut self, state: &Bound<'_, PyAny>) -> PyResult<()> {
                        let state: In<'_> = arg(state, "state")?;
                        self.s.set_state_values(flat(&state, "state")?).map_err(to_py)
                    }

                    /// An independent copy (settings and state).
                    fn copy(&self) -> Self {
                        self.clone()
                    }

                    fn __deepcopy__(&self, _memo: &Bound<'_, PyAny>) -> Self {
                        self.clone()
                    }

                    fn __getstate__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
                        let settings = settings_dict(py, self.settings_of())?;
                        (self.frame(), settings, self.s.state_values()).into_pyobject(py)
                    }

                    fn __setstate__(&mut self, state: &Bound<'_, PyTuple>) -> PyResult<()> {
                        let (frame, settings, values): (String, Bound<'_, PyDict>, Vec<f64>) = state.extract()?;
                        let mut new = Self::build(&frame, Some(&settings))?;
                        new.s.set_state_values(&values).map_err(to_py)?;
                        *self = new;
                        Ok(())
                    }

                    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
                        let py = slf.py();
                        let state = slf.borrow().__getstate__(py)?;
                        (slf.get_type(), PyTuple::empty(py), state).into_pyobject(py)
                    }
                }
            }
        )*

        /// The registry names, in the core's order.
        const FILTER_NAMES: &[&str] = &[$($name),*];

        fn register_filters(m: &Bound<'_, PyModule>) -> PyResult<()> {
            $( m.add_class::<$ty::$ty>()?; )*
            m.add("FILTER_NAMES", FILTER_NAMES.to_vec())?;
            Ok(())
        }
    };
}

imuflow::for_each_filter!(filter_classes);

mod offline {
    use super::*;
    use imuflow::offline::{Detector, Offline as Core, OfflineSettings};

    /// The core's offline estimator.
    #[pyclass(module = "imuflow._core", skip_from_py_object)]
    #[derive(Clone)]
    pub struct Offline {
        o: Core,
        frame: Frame,
    }

    impl Offline {
        fn build(
            detector: Option<&Bound<'_, PyAny>>,
            frame_name: &str,
            settings: Option<&Bound<'_, PyDict>>,
        ) -> PyResult<Self> {
            let detector = match detector {
                None => Detector::default(),
                Some(d) => {
                    if let Ok(c) = d.extract::<PyRef<'_, super::Complementary::Complementary>>() {
                        Detector::Complementary(c.s.filter().clone())
                    } else if let Ok(k) = d.extract::<PyRef<'_, super::Kalman::Kalman>>() {
                        Detector::Kalman(k.s.filter().clone())
                    } else {
                        return Err(to_py(imuflow::Error::Value {
                            arg: "detector",
                            msg: format!(
                                "expected a ComplementaryFilter or a KalmanFilter, got {}.",
                                d.repr().map_or_else(|_| "?".into(), |r| r.to_string())
                            ),
                        }));
                    }
                }
            };
            let settings = settings_from(OfflineSettings::default(), settings)?;
            Ok(Offline { o: Core::new(settings, detector).map_err(to_py)?, frame: frame(frame_name)? })
        }
    }

    #[pymethods]
    impl Offline {
        #[new]
        #[pyo3(signature = (*, detector = None, frame = "ENU", **settings))]
        fn new(
            detector: Option<&Bound<'_, PyAny>>,
            frame: &str,
            settings: Option<&Bound<'_, PyDict>>,
        ) -> PyResult<Self> {
            Self::build(detector, frame, settings)
        }

        /// The registry name.
        #[classattr]
        const NAME: &'static str = "offline";

        /// The declared settings: `(name, type, doc, default)` each.
        #[staticmethod]
        fn fields(py: Python<'_>) -> PyResult<Vec<FieldInfo>> {
            fields::<OfflineSettings>(py)
        }

        /// The smoothing settings, typed.
        #[getter]
        fn settings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
            settings_dict(py, self.o.settings())
        }

        /// Sets one smoothing setting (checked).
        fn set(&mut self, name: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
            let mut s = self.o.settings().clone();
            s.set(name, super::value(name, value)?).map_err(to_py)?;
            self.o.set_settings(s).map_err(to_py)
        }

        /// The detector, a fresh core filter with its settings.
        #[getter]
        fn detector(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
            Ok(match self.o.detector() {
                Detector::Complementary(f) => {
                    let s = super::Complementary::Complementary {
                        s: imuflow::filters::Stream::new(f.clone(), self.frame),
                    };
                    Py::new(py, s)?.into_any()
                }
                Detector::Kalman(f) => {
                    let s = super::Kalman::Kalman { s: imuflow::filters::Stream::new(f.clone(), self.frame) };
                    Py::new(py, s)?.into_any()
                }
            })
        }

        /// The output frame.
        #[getter]
        fn frame(&self) -> &'static str {
            self.frame.name()
        }

        /// The offline estimate of a whole recording.
        #[pyo3(signature = (gyr, acc, mag = None, *, rate = None, dt = None, timestamps = None, q0 = None))]
        #[allow(clippy::too_many_arguments)]
        fn run<'py>(
            &self,
            py: Python<'py>,
            gyr: &Bound<'py, PyAny>,
            acc: &Bound<'py, PyAny>,
            mag: Option<&Bound<'py, PyAny>>,
            rate: Option<&Bound<'py, PyAny>>,
            dt: Option<&Bound<'py, PyAny>>,
            timestamps: Option<&Bound<'py, PyAny>>,
            q0: Option<&Bound<'py, PyAny>>,
        ) -> PyResult<Bound<'py, PyTuple>> {
            let a = Arrays::new(gyr, acc, mag, rate, dt, timestamps, q0)?;
            let samples = a.samples()?;
            let (o, frame) = (&self.o, self.frame);
            let c = run(py, move || o.run(&samples, frame))?;
            chunk(py, c)
        }

        /// The estimate of each `(gyr, acc, mag, rate, timestamps)`, in parallel with the GIL released.
        fn run_many<'py>(&self, py: Python<'py>, jobs: &Bound<'py, PyAny>) -> PyResult<Vec<Py<PyAny>>> {
            let jobs: Vec<Bound<'py, PyAny>> = arg(jobs, "jobs")?;
            many(py, &jobs, |s| self.o.run_many(s, self.frame))
        }

        /// An independent copy.
        fn copy(&self) -> Self {
            self.clone()
        }

        fn __getstate__<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
            let (kind, det) = match self.o.detector() {
                Detector::Complementary(f) => {
                    ("complementary", settings_dict(py, imuflow::filters::Filter::settings(f))?)
                }
                Detector::Kalman(f) => ("kalman", settings_dict(py, imuflow::filters::Filter::settings(f))?),
            };
            (self.frame(), settings_dict(py, self.o.settings())?, kind, det).into_pyobject(py)
        }

        fn __setstate__(&mut self, state: &Bound<'_, PyTuple>) -> PyResult<()> {
            let py = state.py();
            let (frame, settings, kind, det): (String, Bound<'_, PyDict>, String, Bound<'_, PyDict>) =
                state.extract()?;
            let detector = if kind == "kalman" {
                Py::new(py, super::Kalman::Kalman::build("ENU", Some(&det))?)?.into_any()
            } else {
                Py::new(py, super::Complementary::Complementary::build("ENU", Some(&det))?)?.into_any()
            };
            *self = Self::build(Some(detector.bind(py)), &frame, Some(&settings))?;
            Ok(())
        }

        fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyTuple>> {
            let py = slf.py();
            let state = slf.borrow().__getstate__(py)?;
            (slf.get_type(), PyTuple::empty(py), state).into_pyobject(py)
        }
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    register_filters(m)?;
    m.add_class::<offline::Offline>()?;
    m.add("GAP_FACTOR", imuflow::filters::GAP_FACTOR)?;
    Ok(())
}
