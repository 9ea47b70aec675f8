//! Bindings of `imuflow::position`: gravity removal, integration, zero-velocity detection,
//! timestamp repair, tracking, metrics, and the walking simulator.

use crate::convert::{arg, flat, opt_arg, rows, run, to_array};
use imuflow::orientation::Frame;
use imuflow::position::{
    self as pos, Detector, DetectorKind, Method, TimeOffset, TrackSettings, eskf::EskfSettings,
};
use imuflow::simulate::walking::{WalkSettings, walking};
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArrayDyn};
use pyo3::prelude::*;

type In<'py> = PyReadonlyArrayDyn<'py, f64>;
type Arr<'py> = Bound<'py, PyArray2<f64>>;
type Mask<'py> = Bound<'py, PyArray1<bool>>;
type Series<'py> = Bound<'py, PyArray1<f64>>;

fn err<T>(r: imuflow::Result<T>) -> PyResult<T> {
    r.map_err(crate::errors::to_py)
}

fn vec3(a: &In<'_>, name: &str) -> PyResult<[f64; 3]> {
    let r = rows::<3>(a, name)?;
    r.first()
        .copied()
        .ok_or_else(|| crate::errors::ShapeError::new_err(format!("Expected `{name}` to have 3 values.")))
}

#[pyfunction]
fn pos_remove_gravity<'py>(
    py: Python<'py>,
    quat: &Bound<'py, PyAny>,
    acc: &Bound<'py, PyAny>,
    frame: &Bound<'py, PyAny>,
    gravity: &Bound<'py, PyAny>,
    sensor_frame: &Bound<'py, PyAny>,
) -> PyResult<Arr<'py>> {
    let quat: In<'py> = arg(quat, "quat")?;
    let acc: In<'py> = arg(acc, "acc")?;
    let frame: &str = arg(frame, "frame")?;
    let gravity: f64 = arg(gravity, "gravity")?;
    let sensor_frame: bool = arg(sensor_frame, "sensor_frame")?;
    let (q, a, f) = (rows::<4>(&quat, "quat")?, rows::<3>(&acc, "acc")?, err(Frame::parse(frame))?);
    to_array(py, run(py, || pos::remove_gravity(q, a, f, gravity, sensor_frame))?)
}

#[pyfunction]
#[pyo3(signature = (acc, rate, timestamps, v0, p0))]
fn pos_integrate<'py>(
    py: Python<'py>,
    acc: &Bound<'py, PyAny>,
    rate: Option<&Bound<'py, PyAny>>,
    timestamps: Option<&Bound<'py, PyAny>>,
    v0: &Bound<'py, PyAny>,
    p0: &Bound<'py, PyAny>,
) -> PyResult<(Arr<'py>, Arr<'py>)> {
    let acc: In<'py> = arg(acc, "acc")?;
    let rate: Option<f64> = opt_arg(rate, "rate")?;
    let timestamps: Option<In<'py>> = opt_arg(timestamps, "timestamps")?;
    let v0: In<'py> = arg(v0, "v0")?;
    let p0: In<'py> = arg(p0, "p0")?;
    let a = rows::<3>(&acc, "acc")?;
    let ts = match &timestamps {
        Some(t) => Some(flat(t, "timestamps")?),
        None => None,
    };
    let (v0, p0) = (vec3(&v0, "v0")?, vec3(&p0, "p0")?);
    let (v, p) = run(py, || {
        let t = pos::times(rate, ts, a.len())?;
        pos::integrate(a, &t, v0, p0)
    })?;
    Ok((to_array(py, v)?, to_array(py, p)?))
}

/// Detector settings in one list: (window, sigma_acc, sigma_gyr, gamma, gyr_threshold,
/// acc_var_threshold, acc_mag_threshold, gravity, min_duration, ratio, stride_window, gamma_min,
/// gamma_max, stride_periods); stride_periods NaN for off.
type DetArgs = Vec<f64>;

fn detector(kind: &str, d: DetArgs) -> PyResult<Detector> {
    if d.len() != 14 {
        return Err(crate::errors::ShapeError::new_err("Expected 14 detector settings."));
    }
    Ok(Detector {
        kind: err(DetectorKind::parse(kind))?,
        window: d[0],
        sigma_acc: d[1],
        sigma_gyr: d[2],
        gamma: d[3],
        gyr_threshold: d[4],
        acc_var_threshold: d[5],
        acc_mag_threshold: d[6],
        gravity: d[7],
        min_duration: d[8],
        ratio: d[9],
        stride_window: d[10],
        gamma_min: d[11],
        gamma_max: d[12],
        stride_periods: opt(d[13]),
    })
}

#[pyfunction]
fn pos_detector_defaults() -> DetArgs {
    let d = Detector::default();
    vec![
        d.window,
        d.sigma_acc,
        d.sigma_gyr,
        d.gamma,
        d.gyr_threshold,
        d.acc_var_threshold,
        d.acc_mag_threshold,
        d.gravity,
        d.min_duration,
        d.ratio,
        d.stride_window,
        d.gamma_min,
        d.gamma_max,
        d.stride_periods.unwrap_or(f64::NAN),
    ]
}

#[pyfunction]
#[pyo3(signature = (gyr, acc, rate, timestamps, kind, settings))]
fn pos_detect<'py>(
    py: Python<'py>,
    gyr: &Bound<'py, PyAny>,
    acc: &Bound<'py, PyAny>,
    rate: Option<&Bound<'py, PyAny>>,
    timestamps: Option<&Bound<'py, PyAny>>,
    kind: &Bound<'py, PyAny>,
    settings: &Bound<'py, PyAny>,
) -> PyResult<(Mask<'py>, Series<'py>, Series<'py>, usize, f64)> {
    let gyr: In<'py> = arg(gyr, "gyr")?;
    let acc: In<'py> = arg(acc, "acc")?;
    let rate: Option<f64> = opt_arg(rate, "rate")?;
    let timestamps: Option<In<'py>> = opt_arg(timestamps, "timestamps")?;
    let kind: &str = arg(kind, "kind")?;
    let settings: DetArgs = arg(settings, "settings")?;
    let (g, a) = (rows::<3>(&gyr, "gyr")?, rows::<3>(&acc, "acc")?);
    let ts = match &timestamps {
        Some(t) => Some(flat(t, "timestamps")?),
        None => None,
    };
    let d = detector(kind, settings)?;
    let r = run(py, || {
        let t = pos::times(rate, ts, a.len())?;
        pos::detect(g, a, &t, &d)
    })?;
    Ok((
        PyArray1::from_vec(py, r.mask),
        PyArray1::from_vec(py, r.stat),
        PyArray1::from_vec(py, r.threshold),
        r.window,
        r.stride_window,
    ))
}

#[pyfunction]
fn pos_repair_timestamps<'py>(
    py: Python<'py>,
    timestamps: &Bound<'py, PyAny>,
) -> PyResult<(Bound<'py, PyArray1<i64>>, usize, usize)> {
    let timestamps: In<'py> = arg(timestamps, "timestamps")?;
    let ts = flat(&timestamps, "timestamps")?;
    let r = run(py, || pos::repair_timestamps(ts))?;
    let src: Vec<i64> = r.source.iter().map(|&k| k as i64).collect();
    Ok((PyArray1::from_vec(py, src), r.repeated, r.backwards))
}

/// Filter settings in one tuple: (acc_noise, gyr_noise, acc_bias_walk, gyr_bias_walk,
/// acc_bias_sd, gyr_bias_sd, zupt_noise, zaru_noise, level_noise, heading_noise, init_tilt_sd,
/// init_heading_sd, init_vel_sd, gravity, unaided_noise); bias walks, level and heading noise NaN for off.
type EskfArgs = Vec<f64>;

#[pyfunction]
fn pos_eskf_defaults() -> EskfArgs {
    let e = EskfSettings::default();
    let (ba, bg) = e.bias.unwrap_or((f64::NAN, f64::NAN));
    vec![
        e.acc_noise,
        e.gyr_noise,
        ba,
        bg,
        e.bias_sd.0,
        e.bias_sd.1,
        e.zupt_noise,
        e.zaru_noise,
        e.level.unwrap_or(f64::NAN),
        e.heading.unwrap_or(f64::NAN),
        e.init_attitude_sd.0,
        e.init_attitude_sd.1,
        e.init_vel_sd,
        e.gravity,
        e.unaided_noise,
    ]
}

fn opt(x: f64) -> Option<f64> {
    if x.is_nan() { None } else { Some(x) }
}

type TrackOut<'py> = (
    (Arr<'py>, Arr<'py>, Arr<'py>, Bound<'py, PyArray1<bool>>, Bound<'py, PyArray1<f64>>),
    (Arr<'py>, Bound<'py, PyArray1<f64>>, Arr<'py>, Mask<'py>),
    (usize, usize, usize, usize, usize, bool, f64, Option<f64>, f64),
);

#[pyfunction]
#[pyo3(signature = (gyr, acc, mag, rate, timestamps, zupt, q0, quat, kind, det, eskf, method, smooth, frame, acc_range, gyr_range, init_window, max_unaided, time_offset=None))]
fn pos_track<'py>(
    py: Python<'py>,
    gyr: &Bound<'py, PyAny>,
    acc: &Bound<'py, PyAny>,
    mag: Option<&Bound<'py, PyAny>>,
    rate: Option<&Bound<'py, PyAny>>,
    timestamps: Option<&Bound<'py, PyAny>>,
    zupt: Option<&Bound<'py, PyAny>>,
    q0: Option<&Bound<'py, PyAny>>,
    quat: Option<&Bound<'py, PyAny>>,
    kind: &Bound<'py, PyAny>,
    det: &Bound<'py, PyAny>,
    eskf: &Bound<'py, PyAny>,
    method: &Bound<'py, PyAny>,
    smooth: &Bound<'py, PyAny>,
    frame: &Bound<'py, PyAny>,
    acc_range: Option<&Bound<'py, PyAny>>,
    gyr_range: Option<&Bound<'py, PyAny>>,
    init_window: &Bound<'py, PyAny>,
    max_unaided: &Bound<'py, PyAny>,
    time_offset: Option<&Bound<'py, PyAny>>,
) -> PyResult<TrackOut<'py>> {
    let gyr: In<'py> = arg(gyr, "gyr")?;
    let acc: In<'py> = arg(acc, "acc")?;
    let mag: Option<In<'py>> = opt_arg(mag, "mag")?;
    let rate: Option<f64> = opt_arg(rate, "rate")?;
    let timestamps: Option<In<'py>> = opt_arg(timestamps, "timestamps")?;
    let zupt: Option<PyReadonlyArray1<'py, bool>> = opt_arg(zupt, "zupt")?;
    let q0: Option<In<'py>> = opt_arg(q0, "q0")?;
    let quat: Option<In<'py>> = opt_arg(quat, "quat")?;
    let (g, a) = (rows::<3>(&gyr, "gyr")?, rows::<3>(&acc, "acc")?);
    let m = match &mag {
        Some(m) => Some(rows::<3>(m, "mag")?),
        None => None,
    };
    let ts = match &timestamps {
        Some(t) => Some(flat(t, "timestamps")?),
        None => None,
    };
    let z = match &zupt {
        Some(z) => Some(
            z.as_slice()
                .map_err(|_| crate::errors::ShapeError::new_err("Expected `zupt` to be contiguous."))?,
        ),
        None => None,
    };
    let q0 = match &q0 {
        Some(q) => Some(
            rows::<4>(q, "q0")?
                .first()
                .copied()
                .ok_or_else(|| crate::errors::ShapeError::new_err("Expected `q0` to have 4 values."))?,
        ),
        None => None,
    };
    let qs = match &quat {
        Some(q) => Some(rows::<4>(q, "quat")?),
        None => None,
    };
    let s = named_settings(
        kind,
        det,
        eskf,
        method,
        smooth,
        frame,
        acc_range,
        gyr_range,
        init_window,
        max_unaided,
        time_offset,
    )?;
    let r = run(py, || pos::track(g, a, m, rate, ts, z, q0, qs, &s))?;
    track_out(py, r)
}

/// The settings shared by `pos_track` and `pos_track_many`, each converted by name.
#[allow(clippy::too_many_arguments)]
fn named_settings<'py>(
    kind: &Bound<'py, PyAny>,
    det: &Bound<'py, PyAny>,
    eskf: &Bound<'py, PyAny>,
    method: &Bound<'py, PyAny>,
    smooth: &Bound<'py, PyAny>,
    frame: &Bound<'py, PyAny>,
    acc_range: Option<&Bound<'py, PyAny>>,
    gyr_range: Option<&Bound<'py, PyAny>>,
    init_window: &Bound<'py, PyAny>,
    max_unaided: &Bound<'py, PyAny>,
    time_offset: Option<&Bound<'py, PyAny>>,
) -> PyResult<TrackSettings> {
    let kind: &str = arg(kind, "kind")?;
    let det: DetArgs = arg(det, "det")?;
    let eskf: EskfArgs = arg(eskf, "eskf")?;
    let method: &str = arg(method, "method")?;
    let smooth: bool = arg(smooth, "smooth")?;
    let frame: &str = arg(frame, "frame")?;
    let acc_range: Option<f64> = opt_arg(acc_range, "acc_range")?;
    let gyr_range: Option<f64> = opt_arg(gyr_range, "gyr_range")?;
    let init_window: f64 = arg(init_window, "init_window")?;
    let max_unaided: f64 = arg(max_unaided, "max_unaided")?;
    let time_offset: Option<OffsetArg> = opt_arg(time_offset, "time_offset")?;
    let s = settings(kind, det, eskf, method, smooth, frame, acc_range, gyr_range, init_window, max_unaided)?;
    Ok(TrackSettings { time_offset: time_offset_of(time_offset)?, ..s })
}

#[allow(clippy::too_many_arguments)]
fn settings(
    kind: &str,
    det: DetArgs,
    eskf: EskfArgs,
    method: &str,
    smooth: bool,
    frame: &str,
    acc_range: Option<f64>,
    gyr_range: Option<f64>,
    init_window: f64,
    max_unaided: f64,
) -> PyResult<TrackSettings> {
    if eskf.len() != 15 {
        return Err(crate::errors::ShapeError::new_err("Expected 15 filter settings."));
    }
    let e = EskfSettings {
        acc_noise: eskf[0],
        gyr_noise: eskf[1],
        bias: match (opt(eskf[2]), opt(eskf[3])) {
            (Some(x), Some(y)) => Some((x, y)),
            _ => None,
        },
        bias_sd: (eskf[4], eskf[5]),
        zupt_noise: eskf[6],
        zaru_noise: eskf[7],
        level: opt(eskf[8]),
        heading: opt(eskf[9]),
        init_attitude_sd: (eskf[10], eskf[11]),
        init_vel_sd: eskf[12],
        gravity: eskf[13],
        unaided_noise: eskf[14],
    };
    Ok(TrackSettings {
        detector: detector(kind, det)?,
        eskf: e,
        method: err(Method::parse(method))?,
        smooth,
        frame: err(Frame::parse(frame))?,
        acc_range,
        gyr_range,
        init_window,
        max_unaided,
        time_offset: None,
    })
}

/// `time_offset` as Python passes it: `"auto"` or seconds (`None`: off).
#[derive(FromPyObject)]
enum OffsetArg {
    Seconds(f64),
    Name(String),
}

fn time_offset_of(x: Option<OffsetArg>) -> PyResult<Option<TimeOffset>> {
    match x {
        None => Ok(None),
        Some(OffsetArg::Seconds(v)) => Ok(Some(TimeOffset::Seconds(v))),
        Some(OffsetArg::Name(n)) => err(TimeOffset::parse(&n)).map(Some),
    }
}

fn track_out<'py>(py: Python<'py>, r: pos::Track) -> PyResult<TrackOut<'py>> {
    let st: Vec<[f64; 7]> = r
        .strides
        .iter()
        .map(|x| [x.start as f64, x.end as f64, x.duration, x.length, x.speed, x.clearance, x.height_change])
        .collect();
    Ok((
        (
            to_array(py, r.pos)?,
            to_array(py, r.vel)?,
            to_array(py, r.quat)?,
            PyArray1::from_vec(py, r.zupt),
            PyArray1::from_vec(py, r.stat),
        ),
        (
            to_array(py, r.pos_sd)?,
            PyArray1::from_vec(py, r.t),
            to_array(py, st)?,
            PyArray1::from_vec(py, r.unaided),
        ),
        (
            r.dropped.0,
            r.dropped.1,
            r.missing,
            r.saturated,
            r.gaps,
            r.rest_found,
            r.time_offset,
            r.time_offset_sd,
            r.stride_window,
        ),
    ))
}

/// One recording of `pos_track_many`: (gyr, acc, mag, rate, timestamps).
type Job<'py> = (In<'py>, In<'py>, Option<In<'py>>, Option<f64>, Option<In<'py>>);

/// `pos_track` of each recording on the core's thread pool: one item per job, its outputs or
/// its exception (a job whose arrays cannot be read too), in order.
#[pyfunction]
#[pyo3(signature = (jobs, kind, det, eskf, method, smooth, frame, acc_range, gyr_range, init_window, max_unaided, time_offset=None))]
#[allow(clippy::too_many_arguments)]
fn pos_track_many<'py>(
    py: Python<'py>,
    jobs: &Bound<'py, PyAny>,
    kind: &Bound<'py, PyAny>,
    det: &Bound<'py, PyAny>,
    eskf: &Bound<'py, PyAny>,
    method: &Bound<'py, PyAny>,
    smooth: &Bound<'py, PyAny>,
    frame: &Bound<'py, PyAny>,
    acc_range: Option<&Bound<'py, PyAny>>,
    gyr_range: Option<&Bound<'py, PyAny>>,
    init_window: &Bound<'py, PyAny>,
    max_unaided: &Bound<'py, PyAny>,
    time_offset: Option<&Bound<'py, PyAny>>,
) -> PyResult<Vec<Py<PyAny>>> {
    let jobs: Vec<Bound<'py, PyAny>> = arg(jobs, "jobs")?;
    let s = named_settings(
        kind,
        det,
        eskf,
        method,
        smooth,
        frame,
        acc_range,
        gyr_range,
        init_window,
        max_unaided,
        time_offset,
    )?;
    let held: Vec<PyResult<Job<'py>>> = jobs.iter().map(|j| j.extract::<Job<'py>>()).collect();
    let recs: Vec<PyResult<pos::Recording<'_>>> = held
        .iter()
        .map(|j| {
            let (g, a, m, rate, ts) = j.as_ref().map_err(|e| e.clone_ref(py))?;
            Ok(pos::Recording {
                gyr: rows::<3>(g, "gyr")?,
                acc: rows::<3>(a, "acc")?,
                mag: m.as_ref().map(|m| rows::<3>(m, "mag")).transpose()?,
                rate: *rate,
                timestamps: ts.as_ref().map(|t| flat(t, "timestamps")).transpose()?,
            })
        })
        .collect();
    let ok: Vec<pos::Recording<'_>> = recs.iter().filter_map(|r| r.as_ref().ok().copied()).collect();
    let mut results = run(py, || Ok(pos::track_many(&ok, &s)))?.into_iter();
    let mut out = Vec::with_capacity(recs.len());
    for r in recs {
        out.push(match r {
            Err(e) => e.into_value(py).into_any(),
            Ok(_) => match results.next() {
                Some(Ok(t)) => track_out(py, t)?.into_pyobject(py)?.into_any().unbind(),
                Some(Err(e)) => crate::errors::to_py(e).into_value(py).into_any(),
                None => unreachable!("one result per readable recording"),
            },
        });
    }
    Ok(out)
}

type ChunkOut<'py> =
    (usize, (Arr<'py>, Arr<'py>, Arr<'py>, Mask<'py>, Series<'py>), (Arr<'py>, Series<'py>, Mask<'py>));

fn chunk_out<'py>(py: Python<'py>, c: pos::Chunk) -> PyResult<ChunkOut<'py>> {
    Ok((
        c.first_row,
        (
            to_array(py, c.pos)?,
            to_array(py, c.vel)?,
            to_array(py, c.quat)?,
            PyArray1::from_vec(py, c.zupt),
            PyArray1::from_vec(py, c.stat),
        ),
        (to_array(py, c.pos_sd)?, PyArray1::from_vec(py, c.t), PyArray1::from_vec(py, c.unaided)),
    ))
}

/// The streaming tracker (`imuflow::position::Tracker`): chunks in, final estimates out.
#[pyclass(module = "imuflow._core", name = "PosTracker")]
struct PosTracker {
    t: pos::Tracker,
}

#[pymethods]
impl PosTracker {
    #[new]
    #[pyo3(signature = (rate, q0, kind, det, eskf, frame, acc_range, gyr_range, init_window, max_unaided))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        rate: Option<f64>,
        q0: Option<In<'_>>,
        kind: &str,
        det: DetArgs,
        eskf: EskfArgs,
        frame: &str,
        acc_range: Option<f64>,
        gyr_range: Option<f64>,
        init_window: f64,
        max_unaided: f64,
    ) -> PyResult<Self> {
        let s =
            settings(kind, det, eskf, "eskf", false, frame, acc_range, gyr_range, init_window, max_unaided)?;
        let q0 = match &q0 {
            Some(q) => Some(
                rows::<4>(q, "q0")?
                    .first()
                    .copied()
                    .ok_or_else(|| crate::errors::ShapeError::new_err("Expected `q0` to have 4 values."))?,
            ),
            None => None,
        };
        Ok(PosTracker { t: err(pos::Tracker::new(&s, rate, q0))? })
    }

    /// Takes in a chunk; returns `(first_row, (pos, vel, quat, zupt, stat), (pos_sd, t, unaided))`
    /// of the estimates that became final.
    #[pyo3(signature = (gyr, acc, timestamps=None))]
    fn update<'py>(
        &mut self,
        py: Python<'py>,
        gyr: In<'py>,
        acc: In<'py>,
        timestamps: Option<In<'py>>,
    ) -> PyResult<ChunkOut<'py>> {
        let (g, a) = (rows::<3>(&gyr, "gyr")?, rows::<3>(&acc, "acc")?);
        let ts = match &timestamps {
            Some(t) => Some(flat(t, "timestamps")?),
            None => None,
        };
        let tr = &mut self.t;
        let c = run(py, || tr.update(g, a, ts))?;
        chunk_out(py, c)
    }

    /// The end of the recording: every estimate left.
    fn finish<'py>(&mut self, py: Python<'py>) -> PyResult<ChunkOut<'py>> {
        let tr = &mut self.t;
        let c = run(py, || tr.finish())?;
        chunk_out(py, c)
    }

    /// The state as numbers (the settings are not part of it).
    fn state<'py>(&self, py: Python<'py>) -> Series<'py> {
        PyArray1::from_vec(py, self.t.state())
    }

    /// Restores a state read with `state` from a tracker of the same settings.
    fn set_state(&mut self, values: In<'_>) -> PyResult<()> {
        err(self.t.set_state(flat(&values, "state")?))
    }

    /// The output delay, s (None until the sample period is known).
    #[getter]
    fn delay(&self) -> Option<f64> {
        self.t.delay()
    }

    /// `(repeated, backwards, missing, saturated, gaps, rest_found, rows_in, rows_out)`.
    #[getter]
    fn counts(&self) -> (usize, usize, usize, usize, usize, bool, usize, usize) {
        let [a, b, c, d, e] = self.t.counts();
        let (i, o) = self.t.rows();
        (a, b, c, d, e, self.t.rest_found(), i, o)
    }
}

#[pyfunction]
fn pos_align_heading<'py>(
    py: Python<'py>,
    est: &Bound<'py, PyAny>,
    reference: &Bound<'py, PyAny>,
) -> PyResult<(f64, Arr<'py>)> {
    let est: In<'py> = arg(est, "est")?;
    let reference: In<'py> = arg(reference, "reference")?;
    let (e, r) = (rows::<3>(&est, "pos")?, rows::<3>(&reference, "reference")?);
    let (a, out) = run(py, || pos::metrics::align_heading(e, r))?;
    Ok((a, to_array(py, out)?))
}

#[pyfunction]
fn pos_position_errors<'py>(
    py: Python<'py>,
    est: &Bound<'py, PyAny>,
    reference: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let est: In<'py> = arg(est, "est")?;
    let reference: In<'py> = arg(reference, "reference")?;
    let (e, r) = (rows::<3>(&est, "pos")?, rows::<3>(&reference, "reference")?);
    Ok(PyArray1::from_vec(py, run(py, || pos::metrics::position_errors(e, r))?))
}

#[pyfunction]
fn pos_distance(pos: &Bound<'_, PyAny>) -> PyResult<f64> {
    let pos: In<'_> = arg(pos, "pos")?;
    pos::metrics::distance(rows::<3>(&pos, "pos")?).map_err(crate::errors::to_py)
}

#[pyfunction]
#[pyo3(signature = (strides, rate, stride_length, stride_time, swing, clearance, pitch, turn, rest))]
fn sim_walking<'py>(
    py: Python<'py>,
    strides: &Bound<'py, PyAny>,
    rate: &Bound<'py, PyAny>,
    stride_length: &Bound<'py, PyAny>,
    stride_time: &Bound<'py, PyAny>,
    swing: &Bound<'py, PyAny>,
    clearance: &Bound<'py, PyAny>,
    pitch: &Bound<'py, PyAny>,
    turn: &Bound<'py, PyAny>,
    rest: &Bound<'py, PyAny>,
) -> PyResult<(Arr<'py>, Arr<'py>, Arr<'py>, Arr<'py>, Mask<'py>)> {
    let strides: usize = arg(strides, "strides")?;
    let rate: f64 = arg(rate, "rate")?;
    let stride_length: f64 = arg(stride_length, "stride_length")?;
    let stride_time: f64 = arg(stride_time, "stride_time")?;
    let swing: f64 = arg(swing, "swing")?;
    let clearance: f64 = arg(clearance, "clearance")?;
    let pitch: f64 = arg(pitch, "pitch")?;
    let turn: f64 = arg(turn, "turn")?;
    let rest: f64 = arg(rest, "rest")?;
    let s = WalkSettings { strides, rate, stride_length, stride_time, swing, clearance, pitch, turn, rest };
    let w = run(py, || walking(&s))?;
    let m = w.motion;
    let next = m.next_quat.unwrap_or([f64::NAN; 4]);
    let n = m.quat.len();
    Ok((
        to_array(py, m.quat)?,
        to_array(py, m.pos)?,
        to_array(py, m.acc.unwrap_or_else(|| vec![[f64::NAN; 3]; n]))?,
        to_array(py, vec![next])?,
        PyArray1::from_vec(py, w.stance),
    ))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(pos_remove_gravity, m)?)?;
    m.add_function(wrap_pyfunction!(pos_integrate, m)?)?;
    m.add_function(wrap_pyfunction!(pos_detector_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(pos_detect, m)?)?;
    m.add_function(wrap_pyfunction!(pos_repair_timestamps, m)?)?;
    m.add_function(wrap_pyfunction!(pos_eskf_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(pos_track, m)?)?;
    m.add_function(wrap_pyfunction!(pos_track_many, m)?)?;
    m.add_function(wrap_pyfunction!(pos_align_heading, m)?)?;
    m.add_function(wrap_pyfunction!(pos_position_errors, m)?)?;
    m.add_function(wrap_pyfunction!(pos_distance, m)?)?;
    m.add_function(wrap_pyfunction!(sim_walking, m)?)?;
    m.add_class::<PosTracker>()?;
    Ok(())
}
