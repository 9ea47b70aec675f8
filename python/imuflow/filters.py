"""Orientation filters: gyroscope, accelerometer and magnetometer to orientation (seed §IV.3).

* :class:`GyroIntegrator` — strapdown integration, exact quaternion exponential per step.
* :class:`ComplementaryFilter` — the seed's eq. 15 on quaternions, in the structure of VQF
  (Laidig & Seel, Information Fusion 91, 2023): tilt from the accelerometer low-pass filtered in
  an almost-inertial frame (time constant ``tau_acc``), heading from the magnetometer about the
  vertical only (``tau_mag``), with rest detection, gyroscope-bias estimation, acceleration gating
  and magnetic-disturbance rejection.
* :class:`Madgwick` (gradient descent, ICORR 2011) and :class:`Mahony` (PI on SO(3), IEEE TAC 2008),
  the field's baselines.
* :class:`EulerComplementaryFilter` — eq. 15 literally on roll, pitch and yaw (gimbal lock at
  pitch ±90°), for reproducing the paper.
* :class:`KalmanFilter` — multiplicative (error-state) EKF with a gyroscope-bias state (Markley
  2003) and an honest covariance: per-sample tilt and heading σ in ``FilterResult.sigma``.
* :class:`OfflineEstimator` — the offline (non-causal) estimate of a recording known as a whole.
* :func:`run_many` — many recordings in parallel (Rust threads, GIL released; SIMD lanes where
  the filter has a lane kernel), and ``f.run_stacked`` — many equal-length windows in one call
  (:class:`StackedResult`).
* :data:`FILTERS` — every estimator by its registry name.

Every algorithm and every check runs in the Rust core (``rust/imuflow/src/filters``); each class
here wraps the core class of the same filter. Conventions: quaternions scalar first, sensor →
global frame (``"ENU"`` default, ``"NED"``, ``"NWU"``); gyroscope rad/s, accelerometer m/s² (+g
along up at rest), magnetometer any unit; time in seconds. Time constants are in seconds, so the
behaviour does not depend on the sampling rate.

Settings are keyword-only and typed: a switch is a ``bool``, an order an ``int``, a threshold that
can be off ``None``. ``f.settings`` returns them with those types, ``f.set(tau_acc=2.0)`` changes
them (checked; what was derived from the old value is recomputed, the state is kept).

Missing data: a NaN accelerometer or magnetometer row skips only that correction (flagged in
``acc_rejected`` / ``mag_rejected``); a NaN gyroscope row holds the orientation (``gyr_missing``).
The output is always a finite unit quaternion. Infinite values raise
:class:`~imuflow.errors.NonFiniteError`; non-increasing timestamps raise
:class:`~imuflow.errors.TimestampError`. Intervals longer than ``GAP_FACTOR`` nominal periods (the
median of the first 15 intervals, so chunks fed to ``update`` flag what one ``run`` flags) are
integrated over (constant rate assumed) and flagged in ``gap``.

Accuracy on the 11 BROAD trials of the development set (mean total RMSE, default settings,
``python benches/broad_accuracy.py``; vqf 2.1.2 run in the same script): ComplementaryFilter
9D 2.03° (VQF 2.46°), 6D 1.65° (VQF 1.64°), OfflineEstimator 9D 1.61° / 6D 1.59° (offlineVQF
1.94° / 1.60°); KalmanFilter 9D 1.96° / 6D 1.68°, Madgwick 5.25°, Mahony 10.1°.

Streaming: :meth:`ComplementaryFilter.update` continues from the filter's state (time base
included), and chunks fed to it give bit-identical output to one
:meth:`~ComplementaryFilter.run` over the whole recording. Filters, their state
(``f.state``), results and recordings pickle, so they travel to worker processes.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imuflow import _core
from imuflow._arrays import F64, as_float, as_rows
from imuflow.errors import ArgumentError, ImuflowError, ShapeError
from imuflow.recording import Recording

_B = NDArray[np.bool_]

# Flag bits of the Rust core (rust/imuflow/src/filters/mod.rs).
_REST, _ACC, _MAG, _GYR = 1, 2, 4, 8
#: Intervals longer than this many nominal periods are flagged as gaps (the core's value).
GAP_FACTOR: float = _core.GAP_FACTOR

#: A setting's value: a number, a switch, or ``None`` for off.
SettingValue = float | int | bool | None


class _Flags:
    """The diagnostic bits of ``flags`` decoded on access (and the length of ``quat``), shared
    by :class:`FilterResult` and :class:`StackedResult`."""

    quat: F64
    flags: NDArray[np.uint8]

    # The flags are decoded only when asked for: with many short recordings, or one long one,
    # four decodes per run cost more than a few percent of the filter itself.
    @property
    def rest(self) -> _B:
        return (self.flags & _REST) != 0

    @property
    def acc_rejected(self) -> _B:
        return (self.flags & _ACC) != 0

    @property
    def mag_rejected(self) -> _B:
        return (self.flags & _MAG) != 0

    @property
    def gyr_missing(self) -> _B:
        return (self.flags & _GYR) != 0

    def __len__(self) -> int:
        return len(self.quat)


@dataclass(eq=False)
class FilterResult(_Flags):
    """The output of a filter run: orientation plus per-sample diagnostics.

    Attributes
    ----------
    quat : (N, 4) float64
        Orientation, unit quaternions (w, x, y, z), sensor → global frame.
    bias : (N, 3) float64
        Gyroscope-bias estimate, rad/s, sensor frame (zeros for filters without one).
    flags : (N,) uint8
        The per-sample diagnostics as bits, decoded on access by ``rest`` (1),
        ``acc_rejected`` (2), ``mag_rejected`` (4) and ``gyr_missing`` (8).
    rest : (N,) bool
        Rest detected.
    acc_rejected : (N,) bool
        Accelerometer correction skipped (missing row or acceleration gate).
    mag_rejected : (N,) bool
        Magnetometer correction skipped (missing row, magnetic disturbance, or 6D mode).
    gyr_missing : (N,) bool
        NaN gyroscope row: the orientation was held.
    gap : (N,) bool
        The time since the previous sample exceeded ``GAP_FACTOR`` nominal periods.
    frame : str
        The global frame of ``quat``.
    sigma : (N, 2) float64 or None
        The filter's own standard deviations of the tilt (inclination) and heading errors, rad,
        from its covariance (:class:`KalmanFilter`); ``None`` for filters without one.
    """

    quat: F64
    bias: F64
    flags: NDArray[np.uint8]
    gap: _B
    frame: str = "ENU"
    sigma: F64 | None = None

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, FilterResult):
            return NotImplemented
        arrays = ("quat", "bias", "flags", "gap")
        a, b = self.sigma, other.sigma
        same_sigma = (a is None and b is None) or (a is not None and b is not None and np.array_equal(a, b))
        return (
            same_sigma
            and self.frame == other.frame
            and all(np.array_equal(getattr(self, a), getattr(other, a)) for a in arrays)
        )

    def euler(self, seq: str = "ZYX", degrees: bool = False) -> F64:
        """Euler angles of ``quat`` (see :func:`imuflow.rotation.to_euler`); ``"ZYX"`` gives
        ``(yaw, pitch, roll)``."""
        from imuflow.rotation import to_euler

        return to_euler(self.quat, seq, degrees=degrees, suppress_warnings=True)

    def matrix(self) -> F64:
        """Rotation matrices ``(N, 3, 3)`` of ``quat`` (sensor → global)."""
        from imuflow.rotation import to_matrix

        return to_matrix(self.quat)


@dataclass(eq=False)
class FilterState:
    """A filter's complete state (settings excluded), time base included: restore it with
    ``f.state = s``. ``values`` are the core's state as numbers."""

    kind: str
    values: F64

    def copy(self) -> FilterState:
        return FilterState(self.kind, self.values.copy())

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, FilterState):
            return NotImplemented
        return self.kind == other.kind and np.array_equal(self.values, other.values)


@dataclass(eq=False)
class StackedResult(_Flags):
    """The output of :meth:`ComplementaryFilter.run_stacked` (any causal filter): ``R`` windows
    of ``N`` samples, each run from the filter's initial state.

    Attributes
    ----------
    quat : (R, N, 4) float64
        Orientation per window and sample (NaN rows for a window that failed).
    bias : (R, N, 3) float64
        Gyroscope-bias estimate, rad/s.
    flags : (R, N) uint8
        Diagnostic bits as in :class:`FilterResult` (decoded by ``rest``, ``acc_rejected``,
        ``mag_rejected``, ``gyr_missing``).
    gap : (R, N) bool
        Intervals longer than ``GAP_FACTOR`` nominal periods.
    errors : list of ImuflowError or None
        One entry per window: ``None``, or the exception that window raised (e.g. an infinite
        value); the other windows are kept.
    frame : str
        The global frame of ``quat``.
    engine : str
        ``"lanes"`` (SIMD lanes, bit-identical to one :meth:`run` per window) or ``"single"``.
    """

    quat: F64
    bias: F64
    flags: NDArray[np.uint8]
    gap: _B
    errors: list[ImuflowError | None]
    frame: str = "ENU"
    engine: str = "single"

    @property
    def ok(self) -> _B:
        """``(R,)``: whether each window ran."""
        return np.array([e is None for e in self.errors], dtype=bool)

    def window(self, i: int) -> FilterResult:
        """Window ``i`` as a :class:`FilterResult` (its exception is raised if it failed)."""
        from imuflow._arrays import as_int

        i = as_int(i, "i", -len(self.errors), len(self.errors) - 1)
        e = self.errors[i]
        if e is not None:
            raise e
        return FilterResult(self.quat[i], self.bias[i], self.flags[i], self.gap[i], self.frame)


def _stack(x: ArrayLike, name: str) -> F64:
    a = as_float(x, name)
    if a.ndim != 3 or a.shape[2] != 3:
        raise ShapeError(f"Expected `{name}` to have shape (R, N, 3), got {a.shape}.")
    return a


def _series(x: ArrayLike, name: str) -> F64:
    a, single = as_rows(x, name, (3,))
    return a.reshape(1, 3) if single else a


def _arguments(
    gyr: ArrayLike | Recording,
    acc: ArrayLike | None,
    mag: ArrayLike | None,
    rate: float | None,
    dt: float | ArrayLike | None,
    timestamps: ArrayLike | None,
    q0: ArrayLike | None,
) -> dict[str, Any]:
    """The core's arguments of a run: arrays converted once, a Recording unpacked. The core
    checks lengths, the time base and values."""
    if isinstance(gyr, Recording):
        if any(x is not None for x in (acc, mag, rate, dt, timestamps)):
            raise ImuflowError("Expected either a Recording or arrays, got both.")
        rec = gyr
        gyr, acc, mag, rate, timestamps = rec.gyr, rec.acc, rec.mag, rec.rate, rec.timestamps
    if acc is None:
        raise ImuflowError("Expected `acc` (the accelerometer), got None.")
    args: dict[str, Any] = {"gyr": _series(gyr, "gyr"), "acc": _series(acc, "acc")}
    args["mag"] = None if mag is None else _series(mag, "mag")
    if rate is not None:
        args["rate"] = _number(rate, "rate")
    if dt is not None:
        args["dt"] = _number(dt, "dt") if np.ndim(dt) == 0 else as_float(dt, "dt")
    if timestamps is not None:
        args["timestamps"] = as_float(timestamps, "timestamps")
    if q0 is not None:
        q = as_float(q0, "q0")
        if q.shape != (4,):
            raise ShapeError(f"Expected `q0` to have shape (4,), got {q.shape}.")
        args["q0"] = q
    return args


def _number(x: Any, name: str) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        raise ImuflowError(f"Expected `{name}` to be a number, got {x!r}.") from None


def _checked_settings(cls: type) -> None:
    """Makes ``cls(...)`` refuse a positional value or an unknown keyword with an
    :class:`~imuflow.errors.ArgumentError` naming ``settings``, the same for every estimator
    (Python's own signature error would name neither the setting nor the choices)."""
    import functools
    import inspect

    init = cls.__dict__.get("__init__")
    if init is None:
        return
    sig = inspect.signature(init)
    names = [p.name for p in sig.parameters.values() if p.kind is inspect.Parameter.KEYWORD_ONLY]

    @functools.wraps(init)
    def checked(self: Any, *args: Any, **kwargs: Any) -> None:
        if args:
            raise ArgumentError(
                f"Expected `settings` of {cls.__name__} by keyword ({', '.join(names)}), got "
                f"{len(args)} positional value(s) {args!r:.60}."
            )
        try:
            sig.bind(self, **kwargs)
        except TypeError:
            unknown = sorted(set(kwargs) - set(names))
            raise ArgumentError(
                f"Expected `settings` of {cls.__name__} among {', '.join(names)}, got {', '.join(unknown)}."
            ) from None
        init(self, **kwargs)

    cls.__init__ = checked  # type: ignore[misc]


def _result(out: tuple[Any, ...], frame: str) -> FilterResult:
    quat, bias, flags, gap, sigma = out
    return FilterResult(quat=quat, bias=bias, flags=flags, gap=gap, frame=frame, sigma=sigma)


class _Filter:
    """Shared machinery of the causal filters: the core object, settings, state, results."""

    #: The core class this filter wraps.
    _core_class: ClassVar[Any]
    #: The registry name.
    name: ClassVar[str]

    def __init__(self, *, frame: str = "ENU", **settings: SettingValue) -> None:
        if not isinstance(frame, str):
            raise ImuflowError(f'Expected `frame` to be "ENU", "NED" or "NWU", got {frame!r}.')
        self._core = self._core_class(frame=frame, **settings)

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls.name = cls._core_class.NAME
        _checked_settings(cls)

    @classmethod
    def _wrap(cls, core: Any) -> Any:
        f = cls.__new__(cls)
        f._core = core
        return f

    # ----- settings and state -------------------------------------------------------------
    @property
    def settings(self) -> dict[str, SettingValue]:
        """Every setting with its value and type (see the class docs for units and defaults)."""
        return dict(self._core.settings)

    def set(self, **settings: SettingValue) -> None:
        """Changes settings (checked; derived gains are recomputed, the state is kept).

        >>> f = ComplementaryFilter()
        >>> f.set(tau_acc=2.0, rest_detection=False)
        >>> f.settings["tau_acc"], f.settings["rest_detection"]
        (2.0, False)
        """
        for k, v in settings.items():
            self._core.set(k, v)

    @property
    def frame(self) -> str:
        """The global frame of the output (and of ``q0``)."""
        return str(self._core.frame)

    def __repr__(self) -> str:
        defaults = {f[0]: f[3] for f in self._core_class.fields()}
        changed = [f"{k}={v!r}" for k, v in self.settings.items() if v != defaults.get(k)]
        return f"{type(self).__name__}({', '.join([f'frame={self.frame!r}', *changed])})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, _Filter):
            return NotImplemented
        return (
            type(self) is type(other)
            and self.frame == other.frame
            and self.settings == other.settings
            and self.state == other.state
        )

    __hash__ = None  # type: ignore[assignment]  # mutable, compared by value

    @property
    def state(self) -> FilterState:
        """A copy of the current state (pickles; restore with ``f.state = s``)."""
        return FilterState(self.name, self._core.get_state())

    @state.setter
    def state(self, s: FilterState) -> None:
        if not isinstance(s, FilterState) or s.kind != self.name:
            raise ImuflowError(f"Expected `state` to be a FilterState of a {type(self).__name__}, got {s!r}.")
        self._core.set_state(as_float(s.values, "state"))

    def reset(self) -> None:
        """Back to the initial state (the next sample initialises the orientation)."""
        self._core.reset()

    def copy(self) -> Any:
        """An independent copy with the same settings and state."""
        return self._wrap(self._core.copy())

    # ----- running --------------------------------------------------------------------------
    def run(
        self,
        gyr: ArrayLike | Recording,
        acc: ArrayLike | None = None,
        mag: ArrayLike | None = None,
        *,
        rate: float | None = None,
        dt: float | ArrayLike | None = None,
        timestamps: ArrayLike | None = None,
        q0: ArrayLike | None = None,
    ) -> FilterResult:
        """Processes a whole recording from a fresh state.

        Parameters
        ----------
        gyr : (N, 3) array_like or Recording
            Angular rate, rad/s; or a :class:`~imuflow.recording.Recording` (then ``acc``, ``mag``
            and the time base come from it and must not be given).
        acc : (N, 3) array_like
            Specific force, m/s².
        mag : (N, 3) array_like, optional
            Magnetic field, any unit; ``None`` runs the 6D (magnetometer-free) mode.
        rate : float, optional
            Sampling rate, Hz.
        dt : float or (N,) array_like, optional
            Sampling period (s), or the time since the previous sample, per sample.
        timestamps : (N,) array_like, optional
            Sample times, s, strictly increasing (irregular sampling).
        q0 : (4,) array_like, optional
            Orientation at the first sample (sensor → frame), returned as the first output;
            default: from the first accelerometer and magnetometer samples
            (:func:`imuflow.orientation.from_accel_mag`).

        Give exactly one of ``rate``, ``dt`` and ``timestamps``. The offline (non-causal)
        estimate of a whole recording is :class:`OfflineEstimator`.
        """
        self.reset()
        return self.update(gyr, acc, mag, rate=rate, dt=dt, timestamps=timestamps, q0=q0)

    def update(
        self,
        gyr: ArrayLike | Recording,
        acc: ArrayLike | None = None,
        mag: ArrayLike | None = None,
        *,
        rate: float | None = None,
        dt: float | ArrayLike | None = None,
        timestamps: ArrayLike | None = None,
        q0: ArrayLike | None = None,
    ) -> FilterResult:
        """Processes the next chunk of a recording, continuing from the current state.

        Arguments as for :meth:`run`; chunks give bit-identical results to one :meth:`run`.
        """
        args = _arguments(gyr, acc, mag, rate, dt, timestamps, q0)
        return _result(self._core.run(**args), self.frame)

    @property
    def engine(self) -> str:
        """The engine :func:`run_many`, :meth:`run_stacked` and :func:`imuflow.evaluate.evaluate`
        use for this filter now: ``"lanes"`` (several runs in the SIMD lanes of one pass,
        bit-identical to one :meth:`run` each; Madgwick and Mahony today)
        or ``"single"`` (one stream at a time: the filter has no lane kernel yet, or
        ``imuflow.set_simd("scalar")``)."""
        return str(self._core.lanes_engine())

    def run_stacked(
        self,
        gyr: ArrayLike,
        acc: ArrayLike,
        mag: ArrayLike | None = None,
        *,
        rate: float | None = None,
        dt: float | None = None,
        timestamps: ArrayLike | None = None,
    ) -> StackedResult:
        """Runs the filter over ``R`` equal-length windows at once, each from its initial state.

        One call, one borrow of each ``(R, N, 3)`` input and one ``(R, N, 4)`` output array, no
        per-window Python work; in SIMD lanes where the filter has a lane kernel
        (:attr:`engine`), in parallel on imuflow's thread pool. Each window's output is
        bit-identical to ``f.run(gyr[i], acc[i], mag[i], ...)``. A window that fails (e.g. an
        infinite value) gets NaN rows and its exception in ``errors``; the others are kept.

        Parameters
        ----------
        gyr, acc, mag : (R, N, 3) array_like
            Angular rate (rad/s), specific force (m/s²), magnetic field (any unit; ``None``: 6D).
        rate : float, optional
            Sampling rate, Hz (the same for all windows).
        dt : float, optional
            Sampling period, s.
        timestamps : (R, N) array_like, optional
            Sample times per window, s.

        Examples
        --------
        >>> import numpy as np
        >>> acc = np.tile([0.0, 0.0, 9.81], (4, 100, 1))
        >>> gyr = np.zeros((4, 100, 3))
        >>> gyr[2, 50] = np.inf  # a bad window is reported, the others kept
        >>> out = Madgwick().run_stacked(gyr, acc, rate=100.0)
        >>> out.quat.shape, out.ok.tolist()
        ((4, 100, 4), [True, True, False, True])
        >>> bool(np.array_equal(out.quat[0], Madgwick().run(gyr[0], acc[0], rate=100.0).quat))
        True
        """
        g, a = _stack(gyr, "gyr"), _stack(acc, "acc")
        m = None if mag is None else _stack(mag, "mag")
        for name, x in (("acc", a), ("mag", m)):
            if x is not None and x.shape != g.shape:
                raise ShapeError(f"Expected `{name}` to have the shape of `gyr` {g.shape}, got {x.shape}.")
        kw: dict[str, Any] = {}
        if rate is not None:
            kw["rate"] = _number(rate, "rate")
        if dt is not None:
            kw["dt"] = _number(dt, "dt")
        if timestamps is not None:
            t = as_float(timestamps, "timestamps")
            if t.shape != g.shape[:2]:
                raise ShapeError(f"Expected `timestamps` to have shape {g.shape[:2]}, got {t.shape}.")
            kw["timestamps"] = t
        core = self._core.copy()
        core.reset()
        r, n = g.shape[:2]
        quat, bias, flags, gap, errors, engine = core.run_stacked(g, a, m, **kw)
        return StackedResult(
            quat=quat.reshape(r, n, 4),
            bias=bias.reshape(r, n, 3),
            flags=flags.reshape(r, n),
            gap=gap.reshape(r, n),
            errors=list(errors),
            frame=self.frame,
            engine=str(engine),
        )


class GyroIntegrator(_Filter):
    """Gyroscope-only strapdown integration: ``q_k = q_{k−1} ⊗ exp(ω_k·dt)``.

    The exact quaternion exponential of each step (rotation rate constant over the step); the
    orientation drifts with the gyroscope's bias and noise. Starts from the first accelerometer
    (+ magnetometer) sample unless ``q0`` is given; the accelerometer and magnetometer are not
    used after that. It has no settings.

    Parameters
    ----------
    frame : {"ENU", "NED", "NWU"}
        Global frame of the output (and of ``q0``).

    Examples
    --------
    >>> import numpy as np
    >>> gyr = np.tile([0.0, 0.0, np.pi / 2], (100, 1))  # 90°/s about z for 1 s
    >>> acc = np.tile([0.0, 0.0, 9.81], (100, 1))
    >>> res = GyroIntegrator().run(gyr, acc, rate=100.0)
    >>> round(float(res.euler("ZYX", degrees=True)[-1, 0]), 6)  # the first sample is the start
    89.1
    """

    _core_class = _core.GyroIntegrator

    def __init__(self, *, frame: str = "ENU") -> None:
        super().__init__(frame=frame)


class ComplementaryFilter(_Filter):
    """Quaternion complementary filter with bias estimation and disturbance rejection.

    The orientation is ``q = Rz(δ) ⊗ q_acc ⊗ q_gyr``: ``q_gyr`` integrates the bias-corrected
    gyroscope; the accelerometer, rotated by ``q_gyr`` into an almost-inertial frame, is
    low-pass filtered there (two first-order stages of ``tau_acc/2``: mean delay ``tau_acc``,
    −40 dB/decade against linear accelerations, as VQF's second-order filter) and ``q_acc`` makes
    it vertical; ``δ`` turns the horizontal magnetic field north with time constant ``tau_mag``,
    about the vertical only, so the magnetometer never disturbs the tilt (design of VQF, Laidig &
    Seel 2023). The seed's ~0.05 Hz crossover corresponds to ``tau = 1/(2π·0.05) ≈ 3.2 s``.

    Parameters
    ----------
    tau_acc : float
        Tilt time constant, s (default 3).
    tau_mag : float
        Heading time constant, s (default 9).
    frame : {"ENU", "NED", "NWU"}
        Global frame of the output (and of ``q0``).
    rest_detection, bias_estimation, mag_rejection : bool
        Robustness features, all on by default: rest detection (gyroscope within 2°/s and
        accelerometer within 0.5 m/s² of their 0.5 s low-pass values for 1.5 s); gyroscope-bias
        estimation at rest (2 s; in motion too with ``tau_bias_motion`` — off by default, as
        linear accelerations leak into it and it raised the error on BROAD); rejection of
        magnetometer readings whose norm (±10 %) or dip (±10°) departs from the learned field,
        with a new field adopted after 20 s of consistent readings in motion, and of readings
        whose direction, averaged over 1 s, turns more than 20° from the current heading
        (``mag_heading_gate``: a field turned by a nearby structure keeps its norm and dip; the
        gate widens at 0.3°/s plus 1 % of the rotation while it rejects).
    acc_gate : float or None
        Skip tilt corrections when ``| |a| − 9.81 |`` exceeds this (m/s²); default ``None``
        (off), as the low-pass filter in the inertial frame already averages linear
        accelerations out.
    **advanced
        Further settings of the Rust core (rad, rad/s, s; see ``ComplementaryFilter.fields()``):
        ``acc_lp_order`` (int, 1 or 2, default 2), ``rest_th_gyr``, ``rest_th_acc``,
        ``rest_min_t``, ``tau_rest``, ``tau_bias_rest``, ``tau_bias_motion`` (float or None),
        ``bias_clip``, ``gravity``, ``mag_norm_th``, ``mag_dip_th``, ``tau_mag_current``,
        ``tau_mag_ref``, ``mag_new_time``, ``mag_new_min_gyr``, ``mag_min_undisturbed``,
        ``mag_max_rejection``, ``mag_rejection_factor``, ``mag_heading_gate`` (float or None),
        ``tau_mag_gate``, ``mag_gate_drift``, ``mag_gate_rate``.

    Examples
    --------
    >>> import numpy as np
    >>> n = 1000
    >>> gyr = np.tile([0.0, 0.0, 0.01], (n, 1))  # a bias of 0.01 rad/s, at rest
    >>> acc = np.tile([0.0, 0.0, 9.81], (n, 1))
    >>> mag = np.tile([0.0, 20.0, -40.0], (n, 1))
    >>> res = ComplementaryFilter().run(gyr, acc, mag, rate=100.0)
    >>> bool(res.rest[-1]), bool(np.allclose(res.bias[-1], [0.0, 0.0, 0.01], atol=2e-4))
    (True, True)
    >>> bool(np.degrees(abs(res.euler()[-1, 0])) < 0.5)  # the heading stays put
    True
    """

    _core_class = _core.Complementary

    def __init__(
        self,
        *,
        tau_acc: float = 3.0,
        tau_mag: float = 9.0,
        frame: str = "ENU",
        rest_detection: bool = True,
        bias_estimation: bool = True,
        mag_rejection: bool = True,
        acc_gate: float | None = None,
        **advanced: SettingValue,
    ) -> None:
        super().__init__(
            frame=frame,
            tau_acc=tau_acc,
            tau_mag=tau_mag,
            rest_detection=rest_detection,
            bias_estimation=bias_estimation,
            mag_rejection=mag_rejection,
            acc_gate=acc_gate,
            **advanced,
        )


class Madgwick(_Filter):
    """Madgwick's gradient-descent filter (ICORR 2011), 6D or 9D.

    ``q̇ = ½ q ⊗ ω − β ∇f/|∇f|``, with the magnetic reference taken from the measured field
    rotated into the earth frame and turned north, ``b = (0, |h_xy|, h_z)`` in ENU.

    Parameters
    ----------
    beta : float
        Gradient gain, rad/s (default 0.1).
    frame : {"ENU", "NED", "NWU"}

    Examples
    --------
    >>> import numpy as np
    >>> acc = np.tile([0.0, 0.0, 9.81], (200, 1))
    >>> res = Madgwick(beta=0.1).run(np.zeros((200, 3)), acc, rate=100.0)
    >>> np.round(res.quat[-1], 6)
    array([1., 0., 0., 0.])
    """

    _core_class = _core.Madgwick

    def __init__(self, *, beta: float = 0.1, frame: str = "ENU") -> None:
        super().__init__(frame=frame, beta=beta)


class Mahony(_Filter):
    """Mahony's explicit complementary filter (IEEE TAC 2008): PI control on the direction errors.

    ``ω_c = ω + k_p e + ∫ k_i e dt`` with ``e = â × v̂ + m̂ × ŵ``; the integral is minus the
    gyroscope-bias estimate (reported in ``bias``).

    Parameters
    ----------
    kp : float
        Proportional gain, rad/s (default 0.3).
    ki : float
        Integral gain, rad/s² (default 0.001: larger integral gains let linear accelerations and
        magnetic disturbances wind the bias estimate up).
    frame : {"ENU", "NED", "NWU"}

    Examples
    --------
    >>> import numpy as np
    >>> gyr = np.tile([0.02, 0.0, 0.0], (3000, 1))  # bias about x
    >>> acc = np.tile([0.0, 0.0, 9.81], (3000, 1))
    >>> res = Mahony(kp=1.0, ki=0.3).run(gyr, acc, rate=100.0)
    >>> bool(np.allclose(res.bias[-1], [0.02, 0.0, 0.0], atol=1e-3))
    True
    """

    _core_class = _core.Mahony

    def __init__(self, *, kp: float = 0.3, ki: float = 0.001, frame: str = "ENU") -> None:
        super().__init__(frame=frame, kp=kp, ki=ki)


class EulerComplementaryFilter(_Filter):
    """The seed's eq. 15 literally, on roll, pitch and yaw: for reproducing the paper.

    ``angle = (1 − α)·(angle + ω·dt) + α·angle_acc`` per angle, with ``α = dt/(τ + dt)``; roll
    and pitch from the accelerometer (eqs. 12–13, atan2 form), yaw from the tilt-compensated
    magnetometer (eq. 14; gyroscope only in 6D), ``ω`` the ZYX Euler-angle rates of the body rates.

    Gimbal lock: the Euler rates divide by ``cos(pitch)``, and at pitch ±90° roll and yaw cannot
    be told apart (seed §III.1), so this filter breaks down near vertical pitch. Use
    :class:`ComplementaryFilter` for anything but reproducing the paper.

    Parameters
    ----------
    tau : float
        Time constant, s (default ``1/(2π·0.05)`` ≈ 3.18 s, the seed's ~0.05 Hz crossover).
    frame : {"ENU", "NED", "NWU"}

    Examples
    --------
    >>> import numpy as np
    >>> n = 500
    >>> acc = np.tile([0.0, 0.0, 9.81], (n, 1))
    >>> res = EulerComplementaryFilter().run(np.zeros((n, 3)), acc, rate=100.0)
    >>> np.round(res.quat[-1], 6)
    array([1., 0., 0., 0.])
    """

    _core_class = _core.EulerComplementary

    def __init__(self, *, tau: float = 1.0 / (2.0 * np.pi * 0.05), frame: str = "ENU") -> None:
        super().__init__(frame=frame, tau=tau)


class KalmanFilter(_Filter):
    """Multiplicative (error-state) extended Kalman filter with a gyroscope-bias state, 6D/9D,
    whose covariance is honest: ``FilterResult.sigma`` gives its tilt and heading σ per sample.

    Nominal orientation and bias; error state ``[δθ, δb]`` (attitude error in the global frame,
    Markley 2003, Solà 2017). Process noise: white gyroscope noise plus a rate-proportional term
    for scale-factor and misalignment errors (``gyr_rate_noise·|ω|``), and a bias random walk.
    The specific force is low-pass filtered in a quasi-inertial frame (as in VQF and
    :class:`ComplementaryFilter`; mean delay ``tau_acc``), so the accelerometer stays
    informative in motion; its noise is the direction error of that filtered vector
    (``acc_noise``, grown with the measured linear-acceleration level at most
    ``acc_inflation_max``-fold) correlated over ``tau_acc``. It corrects the tilt and neither the
    heading nor the bias about the vertical. The magnetometer corrects only the heading: its
    Jacobian includes the ``tan(dip)`` share of the tilt error (so tilt uncertainty weakens it)
    and its gain is projected on the vertical (it never changes the tilt); fields whose norm
    or dip depart from the learned reference are rejected. At rest (detected as in
    :class:`ComplementaryFilter`) a zero-rate update — the gyroscope reads the bias —
    estimates the bias about all three axes, and the gravity magnitude is learned. The model,
    with its papers, is documented in ``rust/imuflow/src/filters/kalman.rs`` and
    ``docs/kalman.md``.

    Parameters
    ----------
    gyr_noise : float
        Gyroscope white-noise density, rad/s/√Hz (default 0.002).
    gyr_rate_noise : float
        Rate-proportional gyroscope error (scale factor, misalignment): process-noise density
        ``gyr_rate_noise·|ω|``, √s (default 0.006).
    acc_noise : float
        Direction error of the low-passed specific force without linear acceleration, rad
        (default 0.01: about 10 mg of accelerometer bias).
    tau_acc : float
        Low-pass mean delay of the specific force in the quasi-inertial frame and correlation
        time of its error, s (default 1.5).
    mag_noise : float
        Heading error of the magnetometer, rad (default 0.1), correlated over ``tau_mag`` s
        (default 10).
    bias_noise : float
        Bias random walk, rad/s/√s (default 2e-5).
    frame : {"ENU", "NED", "NWU"}
    rest_detection : bool
        Rest detection and the zero-rate update (default on).
    acc_gate : float or None
        Skip the accelerometer update when ``| |a| − g |`` exceeds this (m/s², g learned at
        rest); default ``None`` (off: the low-pass averages linear accelerations out).
    **advanced
        ``acc_bias`` (rad, default 0.02: the tilt error of an accelerometer bias the filter
        cannot observe, added to the reported tilt σ and to the magnetometer's noise),
        ``acc_lin_factor`` (default 0.3: the share of the linear-acceleration level left after
        the low-pass), ``acc_inflation_max`` (default 100), ``tau_mag`` (s),
        ``rest_gyr_noise`` (rad/s/√Hz, default 0.001: the gyroscope's white noise at rest),
        ``rest_th_gyr`` (rad/s), ``rest_th_acc`` (m/s²), ``rest_min_t``, ``tau_rest`` (s),
        ``bias_init`` (rad/s), ``bias_clip`` (rad/s), ``gravity`` (m/s², until learned),
        ``mag_norm_th``, ``mag_dip_th`` (rad), ``tau_mag_ref`` (s), ``mag_gate`` (float or
        None, default 3: the innovation gate — readings are rejected while the heading residual
        of the field's direction averaged over ``tau_mag_gate`` s, default 1, exceeds this many
        standard deviations of the predicted heading; a field turned by a nearby structure keeps
        its norm and dip).

    Examples
    --------
    >>> import numpy as np
    >>> n = 3000
    >>> gyr = np.tile([0.01, -0.01, 0.005], (n, 1))  # bias, at rest
    >>> acc = np.tile([0.0, 0.0, 9.81], (n, 1))
    >>> res = KalmanFilter().run(gyr, acc, rate=100.0)
    >>> bool(res.rest[-1]), bool(np.allclose(res.bias[-1], [0.01, -0.01, 0.005], atol=1e-3))
    (True, True)
    >>> res.sigma.shape, bool(res.sigma[-1, 0] < res.sigma[0, 0])  # tilt σ shrinks at rest
    ((3000, 2), True)
    """

    _core_class = _core.Kalman

    def __init__(
        self,
        *,
        gyr_noise: float = 0.002,
        gyr_rate_noise: float = 0.006,
        acc_noise: float = 0.01,
        tau_acc: float = 1.5,
        mag_noise: float = 0.1,
        bias_noise: float = 2e-5,
        frame: str = "ENU",
        rest_detection: bool = True,
        acc_gate: float | None = None,
        **advanced: SettingValue,
    ) -> None:
        super().__init__(
            frame=frame,
            gyr_noise=gyr_noise,
            gyr_rate_noise=gyr_rate_noise,
            acc_noise=acc_noise,
            tau_acc=tau_acc,
            mag_noise=mag_noise,
            bias_noise=bias_noise,
            rest_detection=rest_detection,
            acc_gate=acc_gate,
            **advanced,
        )


class OfflineEstimator:
    """The offline (non-causal) orientation estimate of a recording known as a whole.

    An estimator of its own, not a mode of the causal ones (as vqf's ``offlineVQF``); the
    algorithm is the core's ``offline`` module. The ``detector`` (a :class:`ComplementaryFilter`
    or a :class:`KalmanFilter` with its settings; default ``ComplementaryFilter()``) runs
    forwards and backwards in time to detect rest and magnetic disturbances (a sample counts as
    rest, or as disturbed, when either pass says so). The gyroscope bias is the mean reading of
    each rest phase, interpolated linearly in time between them and held before the first and
    after the last. Without any rest phase it is the average of forward and backward
    :class:`KalmanFilter` estimates; in 9D that is the start of a fit of one constant to the
    whole recording, so that gravity's and the undisturbed field's directions stay fixed in the
    frame the corrected gyroscope integrates into (Gauss–Newton in 20 s windows). The
    bias-corrected gyroscope is integrated into an almost-inertial frame; the specific force
    there is smoothed with a zero-phase local-linear kernel and made vertical (tilt), and the
    magnetometer's horizontal direction is smoothed the same way, disturbed readings left out and
    outliers down-weighted (heading). In 6D the heading starts at ``q0``'s when it is given.

    Parameters
    ----------
    detector : ComplementaryFilter or KalmanFilter, optional
        The filter whose settings the detection passes use (its state and frame are not used).
    frame : {"ENU", "NED", "NWU"}
        Global frame of the output (and of ``q0``).
    tau_acc : float
        Time constant of each of the ``order`` two-sided exponential smoothers of the specific
        force in the almost-inertial frame, s (default 1.5).
    tau_mag : float
        The same for the heading disagreement angle, s (default 9).
    order : int
        Passes of the two-sided exponential kernel, 1 to 3 (default 2).
    degree : int
        1 (default): local linear regression, which follows a trend (a residual bias) to the ends
        of the recording and across gaps; 0: the weighted mean.
    rest_margin : float
        Time trimmed from both ends of each rest phase before its mean gyroscope reading is taken
        as the bias, s (default 0.3).
    rest_min : float
        Shortest rest phase (after trimming) used for the bias, s (default 0.5).
    disturbed_weight : float
        Weight, relative to an undisturbed reading, of a magnetometer reading that either pass
        flagged as disturbed (default 1e-4).
    robust_iter : int
        Reweighting iterations of the heading, 0 to 100 (default 4; 0 trusts the flags alone).
    robust_sigma : float
        Scale of the Cauchy weights ``1/(1 + (r/σ)²)`` on each reading's disagreement with the
        smoothed heading, rad (default 0.03 ≈ 1.7°).

    ``bias``, ``rest`` and ``mag_rejected`` of the result are the offline ones, the other flags
    the detector's forward pass's. The defaults were chosen on the 11 BROAD trials of the
    development set, one set for all trials (mean total RMSE 9D 1.61°, 6D 1.59°; offlineVQF
    1.94° / 1.60°).

    Examples
    --------
    >>> import numpy as np
    >>> n = 1000
    >>> gyr = np.tile([0.0, 0.0, 0.01], (n, 1))  # a bias of 0.01 rad/s, at rest
    >>> acc = np.tile([0.0, 0.0, 9.81], (n, 1))
    >>> res = OfflineEstimator(tau_mag=12.0).run(gyr, acc, rate=100.0)
    >>> bool(np.allclose(res.bias, [0.0, 0.0, 0.01], atol=1e-4))  # from the start on
    True
    >>> bool(np.degrees(abs(res.euler()[:, 0])).max() < 0.01)  # so the heading holds
    True
    """

    name: ClassVar[str] = _core.Offline.NAME

    def __init__(
        self,
        *,
        detector: ComplementaryFilter | KalmanFilter | None = None,
        frame: str = "ENU",
        tau_acc: float = 1.5,
        tau_mag: float = 9.0,
        order: int = 2,
        degree: int = 1,
        rest_margin: float = 0.3,
        rest_min: float = 0.5,
        disturbed_weight: float = 1e-4,
        robust_iter: int = 4,
        robust_sigma: float = 0.03,
    ) -> None:
        if detector is not None and not isinstance(detector, (ComplementaryFilter, KalmanFilter)):
            raise ImuflowError(
                f"Expected `detector` to be a ComplementaryFilter or a KalmanFilter, got {detector!r}."
            )
        if not isinstance(frame, str):
            raise ImuflowError(f'Expected `frame` to be "ENU", "NED" or "NWU", got {frame!r}.')
        self._core = _core.Offline(
            detector=None if detector is None else detector._core,
            frame=frame,
            tau_acc=tau_acc,
            tau_mag=tau_mag,
            order=order,
            degree=degree,
            rest_margin=rest_margin,
            rest_min=rest_min,
            disturbed_weight=disturbed_weight,
            robust_iter=robust_iter,
            robust_sigma=robust_sigma,
        )

    @property
    def settings(self) -> dict[str, SettingValue]:
        """The smoothing settings with their values (the detector's are its own)."""
        return dict(self._core.settings)

    def set(self, **settings: SettingValue) -> None:
        """Changes smoothing settings (checked)."""
        for k, v in settings.items():
            self._core.set(k, v)

    @property
    def detector(self) -> ComplementaryFilter | KalmanFilter:
        """The detector filter (a fresh copy)."""
        core = self._core.detector
        cls = ComplementaryFilter if isinstance(core, _core.Complementary) else KalmanFilter
        return cls._wrap(core)  # type: ignore[no-any-return]

    @property
    def frame(self) -> str:
        """The global frame of the output (and of ``q0``)."""
        return str(self._core.frame)

    def __repr__(self) -> str:
        return f"OfflineEstimator(detector={self.detector!r}, frame={self.frame!r}, settings={self.settings})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, OfflineEstimator):
            return NotImplemented
        return (
            self.frame == other.frame
            and self.settings == other.settings
            and type(self.detector) is type(other.detector)
            and self.detector.settings == other.detector.settings
        )

    __hash__ = None  # type: ignore[assignment]  # mutable, compared by value

    def copy(self) -> OfflineEstimator:
        """An independent copy."""
        c = OfflineEstimator.__new__(OfflineEstimator)
        c._core = self._core.copy()
        return c

    def run(
        self,
        gyr: ArrayLike | Recording,
        acc: ArrayLike | None = None,
        mag: ArrayLike | None = None,
        *,
        rate: float | None = None,
        dt: float | ArrayLike | None = None,
        timestamps: ArrayLike | None = None,
        q0: ArrayLike | None = None,
    ) -> FilterResult:
        """The offline estimate of a whole recording; arguments as for :meth:`ComplementaryFilter.run`."""
        args = _arguments(gyr, acc, mag, rate, dt, timestamps, q0)
        return _result(self._core.run(**args), self.frame)


#: Every orientation estimator of imuflow by its registry name: evaluate, the command line, the
#: benches and the tests derive their lists from it. The causal filters' names come from the
#: core's list (``imuflow._core.FILTER_NAMES``).
FILTERS: dict[str, type[_Filter] | type[OfflineEstimator]] = {
    c.name: c
    for c in (
        GyroIntegrator,
        ComplementaryFilter,
        Madgwick,
        Mahony,
        EulerComplementaryFilter,
        KalmanFilter,
        OfflineEstimator,
    )
}

Estimator = _Filter | OfflineEstimator


_checked_settings(OfflineEstimator)


def run_many(
    filter: _Filter | OfflineEstimator, recordings: Iterable[Recording]
) -> list[FilterResult | ImuflowError]:
    """Runs ``filter`` (fresh, from its settings) over many recordings in parallel.

    The loops run on imuflow's Rust thread pool with the GIL released (one thread per core unless
    set otherwise with :func:`imuflow.set_num_threads`), for the causal filters and the
    :class:`OfflineEstimator` alike. Filters with a lane kernel (``filter.engine == "lanes"``:
    Madgwick, Mahony) run up to eight recordings in the SIMD lanes of one pass, each output
    bit-identical to its own :meth:`~ComplementaryFilter.run`; the others one stream at a time.
    Results come back in the order given; a recording that cannot be processed gives its
    exception object in its place, without losing the others.

    Examples
    --------
    >>> import numpy as np
    >>> from imuflow.recording import Recording
    >>> good = Recording(gyr=np.zeros((50, 3)), acc=np.tile([0, 0, 9.81], (50, 1)), rate=50.0)
    >>> bad = Recording(gyr=np.full((50, 3), np.inf), acc=np.tile([0, 0, 9.81], (50, 1)), rate=50.0)
    >>> out = run_many(ComplementaryFilter(), [good, bad, good])
    >>> [type(r).__name__ for r in out]
    ['FilterResult', 'NonFiniteError', 'FilterResult']
    >>> [type(r).__name__ for r in run_many(OfflineEstimator(), [good, bad])]
    ['FilterResult', 'NonFiniteError']
    """
    if not isinstance(filter, (_Filter, OfflineEstimator)):
        raise ImuflowError(f"Expected `filter` to be an imuflow filter, got {filter!r}.")
    if isinstance(recordings, (str, bytes, Recording)) or not isinstance(recordings, Iterable):
        raise ImuflowError(
            "Expected `recordings` to be a list (or other iterable) of Recordings, got "
            f"{type(recordings).__name__}."
        )
    core: Any = filter._core
    if isinstance(filter, _Filter):
        core = filter._core.copy()
        core.reset()
    jobs: list[tuple[F64, F64, F64 | None, float | None, F64 | None]] = []
    slots: list[int | ImuflowError] = []
    for rec in recordings:
        if isinstance(rec, Recording):
            slots.append(len(jobs))
            jobs.append((rec.gyr, rec.acc, rec.mag, rec.rate, rec.timestamps))
        else:
            slots.append(ImuflowError(f"Expected `recordings` to hold Recordings, got {type(rec).__name__}."))
    raw = core.run_many(jobs)
    out: list[FilterResult | ImuflowError] = []
    for s in slots:
        r: Any = raw[s] if isinstance(s, int) else s
        out.append(r if isinstance(r, ImuflowError) else _result(r, filter.frame))
    return out


__all__ = [
    "FILTERS",
    "GAP_FACTOR",
    "ComplementaryFilter",
    "Estimator",
    "EulerComplementaryFilter",
    "FilterResult",
    "FilterState",
    "GyroIntegrator",
    "KalmanFilter",
    "Madgwick",
    "Mahony",
    "OfflineEstimator",
    "SettingValue",
    "StackedResult",
    "run_many",
]
