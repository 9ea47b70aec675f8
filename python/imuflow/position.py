"""Position from inertial data: the seed's dead reckoning (§V.3) with drift control.

Naive double integration of gravity-removed acceleration is useless after seconds. This module
gives the baseline and what makes inertial position usable: zero-velocity detection and updates
for foot-mounted (pedestrian) tracking, smoothing, and rest-to-rest drift removal.

* :func:`remove_gravity` — ``a_G = q ⊗ f ⊗ q* − g·up`` (or in the sensor frame), seed §V.3;
* :func:`integrate` — trapezoidal velocity and position, the reference baseline;
* :class:`Detector` / :func:`detect` — zero-velocity detectors of Skog, Händel, Nilsson and
  Rantakokko, "Zero-velocity detection — an algorithm evaluation", IEEE TBME 57(11), 2010:
  SHOE (the GLRT), ARED, AMVD, MAG and their combination;
* :func:`track` — strapdown mechanisation with an error-state Kalman filter and zero-velocity
  updates (Foxlin 2005; Nilsson et al., OpenShoe 2012), the Rauch–Tung–Striebel smoother
  (1965), or x-io Gait-Tracking's per-period linear velocity de-drift; strides;
* :class:`Tracker` — :func:`track`'s causal estimate from chunks (streaming, pickles);
* :func:`repair_timestamps` — the policy for timestamps that repeat or go back;
* :func:`align_heading`, :func:`position_errors`, :func:`average_rmse`, :func:`distance`,
  :func:`summary` —
  metrics after heading alignment (Wagstaff, Peretroukhin, Kelly, PyShoe 2017/2020);
* :func:`simulate_walk` — a walking foot with known trajectory and stance phases.

Units: rad/s, m/s², seconds, metres. Positions are in the global frame (ENU by default: z up),
starting at the origin. Every loop runs in the Rust core with the GIL released.

>>> import numpy as np
>>> from imuflow import position
>>> walk = position.simulate_walk(strides=4, rate=200.0)
>>> rec = walk.ideal()
>>> res = position.track(rec.gyr, rec.acc, rate=200.0, zupt=walk.stance)
>>> bool(np.abs(res.pos[-1] - walk.motion.pos[-1]).max() < 1e-6)
True
"""

from __future__ import annotations

import inspect
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imuflow import _core
from imuflow._arrays import F64, as_float, as_instance, as_int, as_real, as_rows, as_scalars, shaped
from imuflow.errors import DTypeError, ImuflowError, ShapeError
from imuflow.recording import Recording
from imuflow.simulate import Motion

__all__ = [
    "Detection",
    "Detector",
    "EskfSettings",
    "Strides",
    "TrackChunk",
    "TrackResult",
    "Tracker",
    "Walk",
    "align_heading",
    "average_rmse",
    "detect",
    "distance",
    "integrate",
    "position_errors",
    "remove_gravity",
    "repair_timestamps",
    "simulate_walk",
    "summary",
    "track",
    "track_many",
]


def _series(x: ArrayLike, name: str) -> F64:
    a, single = as_rows(x, name, (3,))
    if single:
        raise ShapeError(f"Expected `{name}` to be a time series of shape (N, 3), got (3,).")
    return a


def _time(rate: float | None, timestamps: ArrayLike | None) -> tuple[float | None, F64 | None]:
    ts = None if timestamps is None else as_scalars(timestamps, "timestamps")[0]
    return (None if rate is None else as_real(rate, "rate")), ts


def _start(x: ArrayLike, name: str) -> F64:
    """A scalar or (3,) initial value as (3,)."""
    a = as_float(x, name)
    if a.shape not in ((), (1,), (3,)):
        raise ShapeError(f"Expected `{name}` to be a scalar or have shape (3,), got {a.shape}.")
    return np.broadcast_to(a.reshape(-1), (3,)).copy()


def remove_gravity(
    quat: ArrayLike, acc: ArrayLike, *, frame: str = "ENU", gravity: float = 9.81, sensor_frame: bool = False
) -> Any:
    """Linear acceleration: specific force minus gravity (seed §V.3).

    ``a_G = q ⊗ f_S ⊗ q* − g·up`` in the global frame (``up = +z`` in ENU/NWU, ``−z`` in NED),
    or ``a_S = f_S − q* ⊗ (g·up) ⊗ q`` in the sensor frame when ``sensor_frame=True``.

    Parameters
    ----------
    quat : (N, 4) or (4,) array_like
        Orientation, sensor → ``frame`` (normalised here).
    acc : (N, 3) or (3,) array_like
        Specific force, m/s² (at rest ``+g`` along up). Rows broadcast; NaN rows give NaN.
    frame : {"ENU", "NED", "NWU"}
    gravity : float
        m/s².
    sensor_frame : bool
        Return the result in the sensor frame.

    Examples
    --------
    >>> remove_gravity([0.0, 1.0, 0.0, 0.0], [0.0, 0.0, -9.81])  # upside down, at rest
    array([0., 0., 0.])
    """
    q, s1 = as_rows(quat, "quat", (4,))
    a, s2 = as_rows(acc, "acc", (3,))
    out = _core.pos_remove_gravity(q, a, str(frame), as_real(gravity, "gravity"), bool(sensor_frame))
    return shaped(out, s1 and s2, (3,))


def integrate(
    acc: ArrayLike,
    *,
    rate: float | None = None,
    timestamps: ArrayLike | None = None,
    v0: ArrayLike = 0.0,
    p0: ArrayLike = 0.0,
) -> tuple[F64, F64]:
    """Trapezoidal velocity and position, the seed's dead-reckoning baseline (§V.3).

    ``v_{k+1} = v_k + δt (a_k + a_{k+1})/2`` and ``p_{k+1} = p_k + δt (v_k + v_{k+1})/2``.
    NaN rows are missing samples: the acceleration is interpolated linearly in time across them.

    Parameters
    ----------
    acc : (N, 3) array_like
        Linear acceleration, m/s² (e.g. from :func:`remove_gravity`).
    rate, timestamps
        Sampling rate in Hz, or strictly increasing sample times in s (exactly one).
    v0, p0 : float or (3,) array_like
        Initial velocity (m/s) and position (m).

    Returns
    -------
    vel, pos : (N, 3) arrays

    Examples
    --------
    >>> vel, pos = integrate([[1.0, 0, 0]] * 11, rate=10.0)
    >>> float(vel[-1, 0]), round(float(pos[-1, 0]), 12)
    (1.0, 0.5)
    """
    a = _series(acc, "acc")
    r, ts = _time(rate, timestamps)
    v, p = _start(v0, "v0"), _start(p0, "p0")
    return _core.pos_integrate(a, r, ts, v, p)  # type: ignore[no-any-return]


@dataclass(frozen=True)
class Detection:
    """Output of a zero-velocity detector."""

    #: (N,) bool, zero velocity per sample.
    mask: NDArray[np.bool_]
    #: (N,) test statistic (units of the detector; NaN where the window has no finite sample).
    stat: F64
    #: (N,) threshold the statistic was compared with (it varies with ``"adaptive"`` only).
    threshold: F64
    #: Window length in samples.
    window: int
    #: The adaptive detector's widest stride window, s (widened with ``stride_periods``).
    stride_window: float


_DET_DEFAULTS = _core.pos_detector_defaults()


@dataclass(frozen=True)
class Detector:
    """A zero-velocity detector (Skog et al. 2010); settings in physical units.

    Over a window of ``window`` s centred on each sample (shortened at the ends, NaN rows left
    out), with ``ā`` the window's mean specific force:

    * ``"shoe"``: ``T = (1/W) Σ (‖a − g ā/‖ā‖‖²/σ_a² + ‖ω‖²/σ_ω²)`` (dimensionless GLRT), zero
      velocity when ``T < gamma``: i.e. thresholds ``σ_a√γ`` m/s² and ``σ_ω√γ`` rad/s;
    * ``"ared"``: RMS angular rate (rad/s) ``< gyr_threshold``;
    * ``"amvd"``: RMS deviation of ``a`` from ``ā`` (m/s²) ``< acc_var_threshold``;
    * ``"mag"``: RMS of ``‖a‖ − g`` (m/s²) ``< acc_mag_threshold``;
    * ``"combined"``: ARED, AMVD and MAG all below threshold; ``T = max(T_i/threshold_i)``;
    * ``"adaptive"`` (default): the SHOE statistic against a threshold that follows the gait,
      ``γ_n = clamp(ratio · min T over stride_window s centred on n, gamma_min, gamma_max)``:
      each stride's quietest samples (its stance) set the threshold, so running, whose stance
      never gets as still as walking's, still gets its zero-velocity updates (after the
      adaptive ZUPT of Wagstaff, Peretroukhin & Kelly 2017/2020, which switches the SHOE
      threshold by gait). Constants chosen by leave-one-session-out on the PyShoe trials.

    ``stride_periods`` (default 1.0: every window holds a stride; ``None``: the fixed
    ``stride_window``): widen the stride window to at least this many stride periods, the
    period known at each sample from the samples up to it (the first strong peak, 0.4–5 s, of
    the autocorrelation of ``|ω|`` over the last 20 s, updated every second, the median of the
    last five estimates), so that slow gait (a crawl's stances come seconds apart) has a stance
    in every window; the window's half width changes by at most a sample per sample.
    ``Detection.stride_window`` is the widest window used. :class:`Tracker` gives the same
    (its :attr:`~Tracker.delay` grows to half the widest window it can use: 2.5 s).

    Zero-velocity runs shorter than ``min_duration`` s are discarded.

    Examples
    --------
    >>> import numpy as np
    >>> acc = np.tile([0.0, 0.0, 9.81], (100, 1)); gyr = np.zeros((100, 3))
    >>> bool(Detector().detect(gyr, acc, rate=100.0).mask.all())
    True
    """

    kind: str = "adaptive"
    window: float = _DET_DEFAULTS[0]
    sigma_acc: float = _DET_DEFAULTS[1]
    sigma_gyr: float = _DET_DEFAULTS[2]
    gamma: float = _DET_DEFAULTS[3]
    gyr_threshold: float = _DET_DEFAULTS[4]
    acc_var_threshold: float = _DET_DEFAULTS[5]
    acc_mag_threshold: float = _DET_DEFAULTS[6]
    gravity: float = _DET_DEFAULTS[7]
    min_duration: float = _DET_DEFAULTS[8]
    ratio: float = _DET_DEFAULTS[9]
    stride_window: float = _DET_DEFAULTS[10]
    gamma_min: float = _DET_DEFAULTS[11]
    gamma_max: float = _DET_DEFAULTS[12]
    stride_periods: float | None = None if np.isnan(_DET_DEFAULTS[13]) else _DET_DEFAULTS[13]

    def _args(self) -> list[float]:
        return [
            float("nan") if getattr(self, f.name) is None else as_real(getattr(self, f.name), f.name)
            for f in fields(self)[1:]
        ]

    def detect(
        self,
        gyr: ArrayLike,
        acc: ArrayLike,
        *,
        rate: float | None = None,
        timestamps: ArrayLike | None = None,
    ) -> Detection:
        """Runs the detector on ``gyr`` (rad/s) and ``acc`` (m/s²)."""
        g, a = _series(gyr, "gyr"), _series(acc, "acc")
        r, ts = _time(rate, timestamps)
        mask, stat, thr, w, sw = _core.pos_detect(g, a, r, ts, str(self.kind), self._args())
        return Detection(mask, stat, thr, int(w), float(sw))


def detect(
    gyr: ArrayLike,
    acc: ArrayLike,
    *,
    rate: float | None = None,
    timestamps: ArrayLike | None = None,
    kind: str = "adaptive",
    **settings: float,
) -> Detection:
    """Zero-velocity detection: ``Detector(kind=kind, **settings).detect(...)``.

    Examples
    --------
    >>> import numpy as np
    >>> d = detect(np.zeros((10, 3)), np.tile([0, 0, 9.81], (10, 1)), rate=100.0, kind="ared")
    >>> bool(d.mask.all()), float(d.stat.max())
    (True, 0.0)
    """
    return Detector(kind=kind, **settings).detect(gyr, acc, rate=rate, timestamps=timestamps)


_ESKF_DEFAULTS = _core.pos_eskf_defaults()


@dataclass(frozen=True)
class EskfSettings:
    """Error-state Kalman filter settings (units in the names' docs; NaN/None switches off).

    Attributes
    ----------
    acc_noise : float
        Accelerometer noise density driving the velocity error, m/s²/√Hz.
    gyr_noise : float
        Gyroscope noise density driving the attitude error, rad/s/√Hz.
    bias : bool
        Accelerometer and gyroscope bias states (with a zero-angular-rate update at rest).
    acc_bias_walk, gyr_bias_walk : float
        Bias random walks, m/s³/√Hz and rad/s²/√Hz (with ``bias``).
    acc_bias_sd, gyr_bias_sd : float
        Initial bias uncertainty, m/s² and rad/s.
    zupt_noise : float
        Zero-velocity measurement standard deviation, m/s.
    zaru_noise : float
        Zero-angular-rate measurement standard deviation, rad/s (with ``bias``).
    level_noise : float or None
        Level walking: ``p_z = 0`` at zero-velocity samples with this standard deviation, m.
    heading_noise : float or None
        Magnetometer heading aid at zero-velocity samples, rad (needs ``mag``).
    init_tilt_sd, init_heading_sd : float
        Initial attitude uncertainty, rad.
    init_vel_sd : float
        Initial velocity uncertainty, m/s.
    unaided_noise : float
        Where no stance has been found for longer than ``max_unaided`` (see :func:`track`): a
        pseudo-measurement ``v = 0`` whose information over each second equals one measurement
        with this standard deviation, m/s. It keeps the velocity error bounded (the position
        error grows linearly, not cubically) until the next stance.
    """

    acc_noise: float = _ESKF_DEFAULTS[0]
    gyr_noise: float = _ESKF_DEFAULTS[1]
    bias: bool = False
    acc_bias_walk: float = 1e-3
    gyr_bias_walk: float = 1e-5
    acc_bias_sd: float = _ESKF_DEFAULTS[4]
    gyr_bias_sd: float = _ESKF_DEFAULTS[5]
    zupt_noise: float = _ESKF_DEFAULTS[6]
    zaru_noise: float = _ESKF_DEFAULTS[7]
    level_noise: float | None = None
    heading_noise: float | None = None
    init_tilt_sd: float = _ESKF_DEFAULTS[10]
    init_heading_sd: float = _ESKF_DEFAULTS[11]
    init_vel_sd: float = _ESKF_DEFAULTS[12]
    unaided_noise: float = _ESKF_DEFAULTS[14]

    def _args(self, gravity: float) -> tuple[float, ...]:
        nan = float("nan")
        if not isinstance(self.bias, (bool, np.bool_)):
            raise DTypeError(
                f"Expected `bias` to be a bool, got {type(self.bias).__name__} {self.bias!r:.40}."
            )

        def real(name: str, off: bool = False) -> float:
            """The setting ``name`` as a float (NaN when ``off``, or None where None switches off)."""
            v = getattr(self, name)
            return (
                nan if off or (v is None and name in ("level_noise", "heading_noise")) else as_real(v, name)
            )

        return (
            real("acc_noise"),
            real("gyr_noise"),
            real("acc_bias_walk", off=not self.bias),
            real("gyr_bias_walk", off=not self.bias),
            real("acc_bias_sd"),
            real("gyr_bias_sd"),
            real("zupt_noise"),
            real("zaru_noise"),
            real("level_noise"),
            real("heading_noise"),
            real("init_tilt_sd"),
            real("init_heading_sd"),
            real("init_vel_sd"),
            as_real(gravity, "gravity"),
            real("unaided_noise"),
        )


@dataclass(frozen=True)
class Strides:
    """Stride table: one entry per stride between two zero-velocity phases."""

    #: First and last sample of each stride (mid-stance borders), int arrays.
    start: NDArray[np.int64]
    end: NDArray[np.int64]
    #: Duration, s.
    duration: F64
    #: Horizontal displacement, m.
    length: F64
    #: Mean speed, m/s.
    speed: F64
    #: Largest height above the line joining the borders, m.
    clearance: F64
    #: Height change, m.
    height_change: F64

    def __len__(self) -> int:
        return len(self.start)


@dataclass(frozen=True)
class TrackResult:
    """Output of :func:`track`, one row per input row."""

    #: (N, 3) position, m, global frame (z up in ENU), starting at the origin.
    pos: F64
    #: (N, 3) velocity, m/s.
    vel: F64
    #: (N, 4) orientation, sensor → global.
    quat: F64
    #: (N,) zero-velocity samples used.
    zupt: NDArray[np.bool_]
    #: (N,) the detector's statistic.
    stat: F64
    #: (N, 3) forward-filter position standard deviation, m.
    pos_sd: F64
    #: (N,) sample times used, s.
    time: F64
    #: The strides.
    strides: Strides
    #: (N,) bool: samples in a run without any zero-velocity sample longer than
    #: ``max_unaided`` s — their position is not aided by stance (only bounded by the
    #: velocity pseudo-measurement), so treat it as unreliable.
    unaided: NDArray[np.bool_]
    #: What was done about bad input: dropped repeated / backward rows, missing, saturated
    #: rows, gaps (intervals over 5 median intervals), whether any rest was found, and the
    #: ``unaided_spans`` as (start, end) times in s.
    info: dict[str, Any] = field(default_factory=dict)


def repair_timestamps(timestamps: ArrayLike) -> tuple[NDArray[np.int64], int, int]:
    """The one policy for timestamps that repeat or go back: drop those rows.

    A row whose timestamp is not larger than the last kept one is dropped; the kept rows keep
    their timestamps (a lost sample stays a longer interval). Returns, for every row, the kept
    row whose estimate it takes (itself when kept), and the numbers of repeated and backward rows.

    Examples
    --------
    >>> src, rep, back = repair_timestamps([0.0, 0.1, 0.1, 0.3, 0.2, 0.4])
    >>> src.tolist(), rep, back
    ([0, 1, 1, 3, 3, 5], 1, 1)
    """
    return _core.pos_repair_timestamps(as_scalars(timestamps, "timestamps")[0])  # type: ignore[no-any-return]


def track(
    gyr: ArrayLike,
    acc: ArrayLike,
    mag: ArrayLike | None = None,
    *,
    rate: float | None = None,
    timestamps: ArrayLike | None = None,
    method: str = "eskf",
    smooth: bool = True,
    detector: Detector | None = None,
    zupt: ArrayLike | None = None,
    eskf: EskfSettings | None = None,
    q0: ArrayLike | None = None,
    quat: ArrayLike | None = None,
    frame: str = "ENU",
    gravity: float = 9.81,
    acc_range: float | None = None,
    gyr_range: float | None = None,
    init_window: float = 1.0,
    max_unaided: float = 2.0,
    time_offset: str | float | None = None,
) -> TrackResult:
    """Position of an IMU that is still from time to time (foot-mounted, hand-held).

    Pipeline: timestamps that repeat or go back are dropped (:func:`repair_timestamps`; a
    warning gives the count, and those rows take the estimate of the row before); NaN rows are
    filled by interpolation and never used as zero-velocity samples; zero velocity is detected
    (``detector``, or the mask ``zupt``); the initial attitude comes from the mean specific force
    (and field, with ``mag``) over the first zero-velocity phase (any mounting, z down too); then

    * ``method="eskf"``: strapdown mechanisation with an error-state Kalman filter updated with
      zero velocity (position, velocity, attitude; bias states with ``eskf.bias``; level walking
      and magnetometer heading aid as options), followed by the Rauch–Tung–Striebel smoother
      when ``smooth`` (offline; ``smooth=False`` is the causal forward filter, which
      :class:`Tracker` gives from chunks, bit for bit);
    * ``method="dedrift"``: the forward filter's attitude, with velocity integrated, held at zero
      in zero-velocity phases and de-drifted linearly over each moving period (x-io).

    Parameters
    ----------
    gyr : (N, 3) array_like
        Angular rate, rad/s.
    acc : (N, 3) array_like
        Specific force, m/s².
    mag : (N, 3) array_like, optional
        Magnetic field (any unit): initial heading, and the heading aid if asked.
    rate, timestamps
        Sampling rate in Hz, or sample times in s (exactly one).
    detector : Detector
        Zero-velocity detector (default ``Detector()``).
    zupt : (N,) bool array_like, optional
        A zero-velocity mask to use instead of the detector's.
    eskf : EskfSettings
    q0 : (4,) array_like, optional
        Initial orientation (sensor → ``frame``) instead of the one from gravity.
    quat : (N, 4) array_like, optional
        With ``method="dedrift"``: an orientation series (sensor → ``frame``), e.g. from
        :class:`imuflow.ComplementaryFilter`, used instead of the filter's attitude — the
        rest-to-rest drift control for hand-held or limb-mounted sensors.
    frame : {"ENU", "NED", "NWU"}
    acc_range, gyr_range : float, optional
        Sensor ranges (m/s², rad/s): saturated samples are never zero-velocity samples.
    init_window : float
        Longest part of the first zero-velocity phase averaged for the initial attitude, s.
    max_unaided : float
        Longest time without a zero-velocity sample a moving foot shows, s (a slow stride lasts
        about 1.5 s). Longer runs are flagged in ``result.unaided`` with a warning giving their
        time spans, and get the velocity pseudo-measurement ``eskf.unaided_noise`` from this
        time into the run on (the causal filter knows only then). A recording without any
        stance is flagged whole.
    time_offset : "auto", float or None
        Gyroscope-versus-accelerometer timing: ``None`` takes the rows as simultaneous; a
        number (s; positive when the gyroscope lags) resamples the gyroscope at ``t + offset``
        (linear interpolation) before the filter; ``"auto"`` estimates it from the recording's
        own zero-velocity updates (least squares of the swing-end velocities over the offset
        and constant sensor biases; needs 8 swings, else 0). The value used is in
        ``result.info["time_offset"]``, the estimate's standard deviation (s) in
        ``info["time_offset_sd"]`` (``None`` unless estimated): strides that are all alike leave the
        offset unobservable (a bias explains it as well) and this large; see docs/position.md.
        Offline only (:class:`Tracker` takes none).

    Examples
    --------
    >>> walk = simulate_walk(strides=6, rate=100.0)
    >>> rec = walk.ideal()
    >>> res = track(rec.gyr, rec.acc, rate=100.0)
    >>> len(res.strides), round(float(res.strides.length.mean()), 2)  # simulated: 1.4 m
    (6, 1.4)
    """
    g, a = _series(gyr, "gyr"), _series(acc, "acc")
    m = None if mag is None else _series(mag, "mag")
    r, ts = _time(rate, timestamps)
    det = Detector() if detector is None else detector
    es = EskfSettings() if eskf is None else eskf
    z = None
    if zupt is not None:
        z = np.ascontiguousarray(np.asarray(zupt), dtype=bool)
        if z.ndim != 1:
            raise ShapeError(f"Expected `zupt` to have shape (N,), got {z.shape}.")
    qq = None if q0 is None else as_rows(q0, "q0", (4,))[0]
    qs = None if quat is None else as_rows(quat, "quat", (4,))[0]
    st = _settings(det, es, gravity, method, smooth, frame, acc_range, gyr_range, init_window, max_unaided)
    args: tuple[Any, ...] = (*st, _time_offset(time_offset))
    raw = _core.pos_track(g, a, m, r, ts, z, qq, qs, *args)
    return _result(raw, max_unaided, 3)


def _settings(
    det: Detector,
    es: EskfSettings,
    gravity: float,
    method: str,
    smooth: bool,
    frame: str,
    acc_range: float | None,
    gyr_range: float | None,
    init_window: float,
    max_unaided: float,
) -> tuple[Any, ...]:
    """The settings arguments of ``_core.pos_track`` / ``pos_track_many``."""
    as_instance(det, Detector, "detector", "a position.Detector")
    as_instance(es, EskfSettings, "eskf", "a position.EskfSettings")
    return (
        str(det.kind),
        det._args(),
        es._args(as_real(gravity, "gravity")),
        str(method),
        bool(smooth),
        str(frame),
        None if acc_range is None else as_real(acc_range, "acc_range"),
        None if gyr_range is None else as_real(gyr_range, "gyr_range"),
        as_real(init_window, "init_window"),
        as_real(max_unaided, "max_unaided"),
    )


def _time_offset(x: str | float | None) -> str | float | None:
    """``time_offset`` as the core takes it (``"auto"``, seconds or ``None``; checked there)."""
    return x if x is None or isinstance(x, str) else as_real(x, "time_offset")


def _result(raw: Any, max_unaided: float, stacklevel: int) -> TrackResult:
    """A :class:`TrackResult` from the core's outputs, with the warnings of :func:`track`."""
    (pos, vel, quat, zu, stat), (sd, t, st, unaided), counts = raw
    repeated, backwards, missing, saturated, gaps, rest, offset, offset_sd, stride_window = counts
    if repeated or backwards:
        warnings.warn(
            f"{repeated + backwards} timestamps do not increase ({repeated} repeated, {backwards} going "
            "back): those rows were dropped and take the estimate of the row before.",
            stacklevel=stacklevel,
        )
    if saturated:
        warnings.warn(
            f"{saturated} saturated samples: never used as zero-velocity samples.", stacklevel=stacklevel
        )
    if gaps:
        warnings.warn(
            f"{gaps} gaps longer than 5 sample intervals: integrated across.", stacklevel=stacklevel
        )
    spans = _spans(unaided, t)
    if not rest:
        warnings.warn(
            "No zero-velocity sample found: the position is unaided strapdown integration, bounded "
            "only by the velocity pseudo-measurement; it is not a track (result.unaided is all True).",
            stacklevel=stacklevel,
        )
    elif spans:
        shown = ", ".join(f"{a:.2f}–{b:.2f} s" for a, b in spans[:5]) + (" …" if len(spans) > 5 else "")
        warnings.warn(
            f"No zero-velocity sample for longer than {max_unaided:g} s in {len(spans)} span(s) "
            f"({shown}): the position there is not aided by stance (result.unaided).",
            stacklevel=stacklevel,
        )
    strides = Strides(
        st[:, 0].astype(np.int64),
        st[:, 1].astype(np.int64),
        st[:, 2].copy(),
        st[:, 3].copy(),
        st[:, 4].copy(),
        st[:, 5].copy(),
        st[:, 6].copy(),
    )
    info = {
        "repeated": repeated,
        "backwards": backwards,
        "missing": missing,
        "saturated": saturated,
        "gaps": gaps,
        "rest_found": rest,
        "unaided_spans": spans,
        "time_offset": offset,
        "time_offset_sd": offset_sd,
        "stride_window": stride_window,
    }
    return TrackResult(pos, vel, quat, zu, stat, sd, t, strides, unaided, info)


def track_many(recordings: Iterable[Recording], **settings: Any) -> list[TrackResult | ImuflowError]:
    """:func:`track` of many recordings with the same keyword settings, in parallel.

    The recordings (:class:`imuflow.recording.Recording`: ``gyr``, ``acc``, ``mag``, ``rate`` or
    ``timestamps``) run on imuflow's Rust thread pool with the GIL released (one thread per core
    unless set otherwise with :func:`imuflow.set_num_threads`); each result is exactly its own
    :func:`track` call's, warnings included. A recording that cannot be tracked gives its
    exception object in its place, without losing the others. ``zupt``, ``q0`` and ``quat``,
    which belong to one recording, are not accepted.

    Examples
    --------
    >>> from imuflow.recording import Recording
    >>> rec = simulate_walk(strides=3, rate=100.0).ideal()
    >>> good = Recording(gyr=rec.gyr, acc=rec.acc, rate=100.0)
    >>> bad = Recording(gyr=rec.gyr * np.inf, acc=rec.acc, rate=100.0)
    >>> [type(r).__name__ for r in track_many([good, bad, good])]
    ['TrackResult', 'NonFiniteError', 'TrackResult']
    """
    # the defaults are track's own (declared once, in its signature)
    shared = {
        p.name: p.default
        for p in inspect.signature(track).parameters.values()
        if p.kind is p.KEYWORD_ONLY and p.name not in ("rate", "timestamps", "zupt", "q0", "quat")
    }
    extra = sorted(set(settings) - set(shared))
    if extra:
        raise ImuflowError(f"track_many takes the settings of track only, got {', '.join(map(repr, extra))}.")
    kw: dict[str, Any] = {**shared, **settings}
    det = Detector() if kw["detector"] is None else kw["detector"]
    es = EskfSettings() if kw["eskf"] is None else kw["eskf"]
    args = _settings(
        det,
        es,
        kw["gravity"],
        kw["method"],
        kw["smooth"],
        kw["frame"],
        kw["acc_range"],
        kw["gyr_range"],
        kw["init_window"],
        kw["max_unaided"],
    )
    args = (*args, _time_offset(kw["time_offset"]))
    jobs: list[Any] = []
    slots: list[int | ImuflowError] = []
    for rec in recordings:
        if isinstance(rec, Recording):
            slots.append(len(jobs))
            jobs.append((rec.gyr, rec.acc, rec.mag, rec.rate, rec.timestamps))
        else:
            slots.append(ImuflowError(f"Expected `recordings` to hold Recordings, got {type(rec).__name__}."))
    raw = _core.pos_track_many(jobs, *args)
    out: list[TrackResult | ImuflowError] = []
    for slot in slots:
        r: Any = raw[slot] if isinstance(slot, int) else slot
        out.append(r if isinstance(r, ImuflowError) else _result(r, kw["max_unaided"], 2))
    return out


@dataclass(frozen=True)
class TrackChunk:
    """Estimates that became final in one :meth:`Tracker.update` (or :meth:`Tracker.finish`).

    One row per input row, in input order, from input row ``first_row`` on (counted from the
    tracker's first row); each equals the same row of ``track(..., smooth=False)`` over the
    whole recording, bit for bit — but ``unaided``, which is the causal flag (see
    :class:`Tracker`).
    """

    #: Input row of the first estimate (rows counted from the stream's start).
    first_row: int
    #: (M, 3) position, m.
    pos: F64
    #: (M, 3) velocity, m/s.
    vel: F64
    #: (M, 4) orientation, sensor → frame.
    quat: F64
    #: (M,) zero-velocity samples used.
    zupt: NDArray[np.bool_]
    #: (M,) the detector's statistic.
    stat: F64
    #: (M, 3) position standard deviation, m.
    pos_sd: F64
    #: (M,) sample times, s from the first sample.
    time: F64
    #: (M,) from ``max_unaided`` s into a run without zero-velocity sample on (the filter's
    #: pseudo-measurement applies there).
    unaided: NDArray[np.bool_]

    def __len__(self) -> int:
        return len(self.pos)


class Tracker:
    """Streaming :func:`track`: chunks in, positions out (the causal ESKF, ``smooth=False``).

    Every estimate equals, bit for bit, the same row of one ``track(gyr, acc, rate=...,
    smooth=False)`` (or ``timestamps=``) call over all the samples, wherever the chunks are cut
    — inside a stance too. An estimate is returned once it is final: the detector looks
    ahead (half its window, plus half the stride window for the adaptive detector — with
    ``stride_periods``, the default, half the window at that sample, at most half of
    ``stride_periods`` × 5 s — plus ``detector.min_duration``), at most :attr:`delay` s;
    positions for samples up to ``t − delay`` are final. Rows with missing (NaN) values wait
    for the next finite row (they are interpolated), and nothing comes out before the initial
    attitude is known (the first stance, up to ``init_window`` s of it). :meth:`finish` returns
    the rest, with the windows shortened at the end as one call does.

    The settings are :func:`track`'s (``method`` is ``"eskf"``; no ``mag``, ``zupt`` or
    ``quat``). Timestamps that repeat or go back are dropped (with a warning, as in
    :func:`track`), also across chunks. The window lengths come from the first 16 samples'
    nominal period (so does :func:`track`). ``unaided`` is the causal flag (from
    ``max_unaided`` s into a run without stance on); :func:`track` flags such runs whole. Each
    such run is warned once, with its time, by the call that returns its first flagged row. The
    tracker pickles (settings and state): resumed in a new process it goes on exactly.

    Examples
    --------
    >>> rec = simulate_walk(strides=4, rate=100.0).ideal()
    >>> tr = Tracker(rate=100.0)
    >>> parts = [tr.update(rec.gyr[k : k + 50], rec.acc[k : k + 50]) for k in range(0, len(rec.acc), 50)]
    >>> parts.append(tr.finish())
    >>> pos = np.concatenate([p.pos for p in parts])
    >>> bool(np.array_equal(pos, track(rec.gyr, rec.acc, rate=100.0, smooth=False).pos))
    True
    """

    def __init__(
        self,
        *,
        rate: float | None = None,
        detector: Detector | None = None,
        eskf: EskfSettings | None = None,
        q0: ArrayLike | None = None,
        frame: str = "ENU",
        gravity: float = 9.81,
        acc_range: float | None = None,
        gyr_range: float | None = None,
        init_window: float = 1.0,
        max_unaided: float = 2.0,
    ) -> None:
        self._kw: dict[str, Any] = {
            "rate": rate,
            "detector": detector,
            "eskf": eskf,
            "q0": None if q0 is None else as_rows(q0, "q0", (4,))[0],
            "frame": frame,
            "gravity": gravity,
            "acc_range": acc_range,
            "gyr_range": gyr_range,
            "init_window": init_window,
            "max_unaided": max_unaided,
        }
        self._core = self._make(self._kw)
        self._unaided = False  # whether the last row returned was in an unaided run

    @staticmethod
    def _make(kw: dict[str, Any]) -> Any:
        det = Detector() if kw["detector"] is None else kw["detector"]
        es = EskfSettings() if kw["eskf"] is None else kw["eskf"]
        st = _settings(
            det,
            es,
            kw["gravity"],
            "eskf",
            False,
            kw["frame"],
            kw["acc_range"],
            kw["gyr_range"],
            kw["init_window"],
            kw["max_unaided"],
        )
        kind, dargs, eargs, _method, _smooth, frame, acc_range, gyr_range, init_window, max_unaided = st
        rate = None if kw["rate"] is None else as_real(kw["rate"], "rate")
        return _core.PosTracker(
            rate, kw["q0"], kind, dargs, eargs, frame, acc_range, gyr_range, init_window, max_unaided
        )

    @property
    def delay(self) -> float | None:
        """The output delay, s: estimates up to ``t − delay`` are final (``None`` until the
        sample period is known, after 16 samples)."""
        return self._core.delay  # type: ignore[no-any-return]

    @property
    def info(self) -> dict[str, Any]:
        """Counts so far: repeated / backward rows dropped, missing, saturated rows and gaps
        (over the rows returned), whether a zero-velocity sample was found, rows in and out."""
        rep, back, miss, sat, gaps, rest, n_in, n_out = self._core.counts
        return {
            "repeated": rep,
            "backwards": back,
            "missing": miss,
            "saturated": sat,
            "gaps": gaps,
            "rest_found": rest,
            "rows_in": n_in,
            "rows_out": n_out,
        }

    def update(self, gyr: ArrayLike, acc: ArrayLike, *, timestamps: ArrayLike | None = None) -> TrackChunk:
        """Takes in a chunk (``gyr`` rad/s, ``acc`` m/s², (M, 3) or one (3,) row; ``timestamps`` s
        when the tracker has no ``rate``) and returns the estimates that became final."""
        g, a = as_rows(gyr, "gyr", (3,))[0], as_rows(acc, "acc", (3,))[0]
        ts = None if timestamps is None else as_scalars(timestamps, "timestamps")[0]
        before = self._core.counts
        out = self._chunk(self._core.update(g, a, ts))
        after = self._core.counts
        dropped = (after[0] - before[0]) + (after[1] - before[1])
        if dropped:
            warnings.warn(
                f"{dropped} timestamps do not increase ({after[0] - before[0]} repeated, "
                f"{after[1] - before[1]} going back): those rows were dropped and take the estimate "
                "of the row before.",
                stacklevel=2,
            )
        self._warn_unaided(out)
        return out

    def _warn_unaided(self, out: TrackChunk) -> None:
        """Warns once per run without stance, when the chunk that flags it comes out (the
        streamed flag is causal: from ``max_unaided`` s into the run on)."""
        if not len(out) or not self._core.counts[5]:
            return  # nothing returned, or no stance at all (finish() says so)
        starts = np.flatnonzero(out.unaided & ~np.r_[self._unaided, out.unaided[:-1]])
        if len(starts):
            shown = ", ".join(f"{out.time[k]:.2f} s" for k in starts[:5]) + (" …" if len(starts) > 5 else "")
            warnings.warn(
                f"No zero-velocity sample for longer than {self._kw['max_unaided']:g} s (flagged from "
                f"{shown} on): the position there is not aided by stance (chunk.unaided).",
                stacklevel=3,
            )
        self._unaided = bool(out.unaided[-1])

    def finish(self) -> TrackChunk:
        """The end of the recording: every estimate left. Warns as :func:`track` does when no
        zero-velocity sample was found."""
        out = self._chunk(self._core.finish())
        self._warn_unaided(out)
        if not self._core.counts[5]:
            warnings.warn(
                "No zero-velocity sample found: the position is unaided strapdown integration, "
                "bounded only by the velocity pseudo-measurement; it is not a track.",
                stacklevel=2,
            )
        return out

    @staticmethod
    def _chunk(raw: Any) -> TrackChunk:
        first, (pos, vel, quat, zu, stat), (sd, t, unaided) = raw
        return TrackChunk(int(first), pos, vel, quat, zu, stat, sd, t, unaided)

    def __getstate__(self) -> dict[str, Any]:
        return {"settings": self._kw, "state": np.asarray(self._core.state()), "unaided": self._unaided}

    def __setstate__(self, st: dict[str, Any]) -> None:
        if not (isinstance(st, dict) and isinstance(st.get("settings"), dict) and "state" in st):
            raise ImuflowError("Invalid `state`: expected the pickled state of a position.Tracker.")
        self._kw = dict(st["settings"])
        self._core = self._make(self._kw)
        self._core.set_state(np.ascontiguousarray(st["state"], dtype=np.float64))
        self._unaided = bool(st.get("unaided", False))

    def __repr__(self) -> str:
        i = self.info
        return f"Tracker(rate={self._kw['rate']}, rows_in={i['rows_in']}, rows_out={i['rows_out']})"


def _spans(flag: NDArray[np.bool_], t: F64) -> list[tuple[float, float]]:
    """The (start, end) times of the runs of ``True`` in ``flag``."""
    d = np.diff(np.r_[0, flag.astype(np.int8), 0])
    return [
        (float(t[a]), float(t[b - 1]))
        for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True)
    ]


def align_heading(pos: ArrayLike, reference: ArrayLike) -> tuple[float, F64]:
    """Rotates ``pos`` about the vertical onto ``reference`` (least squares, both start-shifted).

    Returns the angle (rad) and the aligned trajectory, which starts at the reference's first
    finite row. The heading of an inertial track is arbitrary without a magnetometer.

    Examples
    --------
    >>> ang, al = align_heading([[0, 0, 0], [0, 1, 0]], [[0, 0, 0], [1, 0, 0]])
    >>> round(ang, 6), np.round(al[1], 6).tolist()
    (-1.570796, [1.0, 0.0, 0.0])
    """
    return _core.pos_align_heading(_series(pos, "pos"), _series(reference, "reference"))  # type: ignore[no-any-return]


def position_errors(pos: ArrayLike, reference: ArrayLike) -> F64:
    """Per-sample 3-D position error, m, after :func:`align_heading`.

    Examples
    --------
    >>> position_errors([[0, 0, 0], [0, 1, 0]], [[0, 0, 0], [1, 0, 0]]).round(9).tolist()
    [0.0, 0.0]
    """
    return _core.pos_position_errors(_series(pos, "pos"), _series(reference, "reference"))  # type: ignore[no-any-return]


def distance(pos: ArrayLike) -> float:
    """Path length, m (NaN rows skipped).

    Examples
    --------
    >>> distance([[0, 0, 0], [3, 4, 0]])
    5.0
    """
    return float(_core.pos_distance(_series(pos, "pos")))


def summary(pos: ArrayLike, reference: ArrayLike | None = None) -> dict[str, float]:
    """The usual figures of a track: ``closure`` (m, horizontal distance from start to end) and
    ``distance`` (m, path length); with a ``reference`` also, after :func:`align_heading`,
    ``rmse`` (m), ``final`` (m, 3-D error at the last sample where the reference is finite) and
    ``final_percent`` (the final error in % of the reference's path length).

    Examples
    --------
    >>> s = summary([[0, 0, 0], [3, 4, 0], [0, 0, 0]], [[0, 0, 0], [5, 0, 0], [0, 0, 0.1]])
    >>> round(s["closure"], 9), round(s["final"], 9), round(s["final_percent"], 6)
    (0.0, 0.1, 0.9999)
    """
    p = _series(pos, "pos")
    if not len(p):
        raise ShapeError("Expected `pos` to have at least one row, got none.")
    out = {"closure": float(np.linalg.norm(p[-1, :2] - p[0, :2])), "distance": distance(p)}
    if reference is None:
        return out
    r = _series(reference, "reference")
    e = position_errors(p, r)
    ok = np.flatnonzero(np.isfinite(e))
    last = float(e[ok[-1]]) if len(ok) else float("nan")
    d = distance(r)
    out.update(
        rmse=float(np.sqrt(np.mean(e[ok] ** 2))),
        final=last,
        final_percent=100.0 * last / d if d > 0 else float("nan"),
    )
    return out


def average_rmse(estimates: list[ArrayLike], references: list[ArrayLike]) -> float:
    """PyShoe's average RMSE (ARMSE): the mean over trials of each trial's position RMSE (m)
    after heading alignment.

    Examples
    --------
    >>> average_rmse([[[0, 0, 0], [1, 0, 0]]], [[[0, 0, 0], [1, 0, 0.5]]])
    0.3535533905932738
    """
    if len(estimates) != len(references) or not estimates:
        raise ShapeError("Expected as many estimates as references, at least one.")
    rm = [
        float(np.sqrt(np.nanmean(position_errors(e, r) ** 2)))
        for e, r in zip(estimates, references, strict=True)
    ]
    return float(np.mean(rm))


@dataclass(frozen=True)
class Walk:
    """A simulated walking foot: the motion (with analytic acceleration) and its stance phases."""

    motion: Motion
    #: (N,) bool, whether the foot is still.
    stance: NDArray[np.bool_]

    def ideal(self, gravity: float = 9.81) -> Any:
        """The ideal (noise-free) recording of the walk (:func:`imuflow.simulate.simulate`)."""
        from imuflow import simulate

        return simulate.simulate(self.motion, simulate.ImuErrors.ideal(), gravity=gravity)


def simulate_walk(
    strides: int = 10,
    rate: float = 200.0,
    *,
    stride_length: float = 1.4,
    stride_time: float = 1.1,
    swing: float = 0.6,
    clearance: float = 0.12,
    pitch: float = 0.5,
    turn: float = 0.0,
    rest: float = 2.0,
) -> Walk:
    """A foot walking ``strides`` strides (lengths m, times s, angles rad), known exactly.

    After ``rest`` s standing, each stride is a stance (foot flat and still) then a swing of
    ``swing · stride_time`` s along a 7th-order smooth chord (velocity, acceleration and jerk zero
    at both ends), rising ``clearance`` m, pitching ``pitch`` rad and turning ``turn`` rad; then
    ``rest`` s standing. Pass ``walk.motion`` to :func:`imuflow.simulate.simulate` with an error
    model to measure its effect, or use :meth:`Walk.ideal`.

    Examples
    --------
    >>> w = simulate_walk(strides=2, rate=100.0)
    >>> w.motion.pos.shape, round(float(w.motion.pos[-1, 0]), 9)
    ((621, 3), 2.8)
    """
    q, p, a, nxt, stance = _core.sim_walking(
        as_int(strides, "strides", 0),
        as_real(rate, "rate"),
        as_real(stride_length, "stride_length"),
        as_real(stride_time, "stride_time"),
        as_real(swing, "swing"),
        as_real(clearance, "clearance"),
        as_real(pitch, "pitch"),
        as_real(turn, "turn"),
        as_real(rest, "rest"),
    )
    return Walk(Motion(q, p, as_real(rate, "rate"), acc=a, next_quat=nxt[0], name="walk"), stance)
