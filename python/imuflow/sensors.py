"""Sensor characterisation: Allan deviation and its noise terms, static calibration, and the
seed paper's sensor-selection criteria.

* :func:`allan_deviation` — overlapping Allan deviation (IEEE Std 952-1997 Annex C; NIST SP 1065
  eq. 16) in Rust, O(N) per averaging time through cumulative sums; :meth:`AllanDeviation.noise`
  fits ``σ²(τ) = N²/τ + (2 ln2/π)·B² + K²·τ/3`` for the angle/velocity random walk ``N``
  (= noise density, seed eq. 2), the bias instability ``B`` and the rate random walk ``K``.
* :func:`gyro_bias`, :func:`accelerometer_calibration`, :func:`magnetometer_calibration` — static
  calibration; each returns an object whose ``.apply`` corrects arrays or recordings.
* :func:`check_sensor` — the seed's §II criteria (accelerometer range ``≥ ±5 g``, bandwidth
  30–60 Hz) and the orientation drift of the gyroscope alone over a session.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imuflow import _core
from imuflow._arrays import F64, as_float, as_instance, as_int, as_real, as_rows
from imuflow.errors import ImuflowError, ShapeError
from imuflow.recording import Recording

__all__ = [
    "AccelerometerCalibration",
    "AllanDeviation",
    "Check",
    "Datasheet",
    "GyroCalibration",
    "MagnetometerCalibration",
    "NoiseTerms",
    "SelectionReport",
    "accelerometer_calibration",
    "allan_deviation",
    "check_sensor",
    "gyro_bias",
    "magnetometer_calibration",
]

_FLICKER = 2 * np.log(2) / np.pi  # σ² of flicker noise per B² (IEEE 952)


@dataclass
class NoiseTerms:
    """Noise terms of an Allan fit, one value per channel (unit = the signal's unit).

    Attributes
    ----------
    random_walk : (K,) unit/√Hz = unit·√s
        Angle (gyroscope) or velocity (accelerometer) random walk ``N``: ``σ(τ) = N/√τ``; equal
        to the white-noise density. In °/√h: ``N_rad_s·(180/π)·60``.
    bias_instability : (K,) unit
        ``B`` of the flat part, ``σ = B·√(2 ln2/π) ≈ 0.664 B``.
    rate_random_walk : (K,) unit/√s
        ``K``: ``σ(τ) = K·√(τ/3)``.
    """

    random_walk: F64
    bias_instability: F64
    rate_random_walk: F64
    std: F64 | None = None
    """(3, K): standard errors of ``random_walk``, ``bias_instability``, ``rate_random_walk``
    from the fit's covariance (0 for a term fitted as zero)."""
    edf: F64 | None = None
    """(T, K): equivalent degrees of freedom of each averaging time at the fitted noise mix."""

    def model(self, tau: ArrayLike) -> F64:
        """The fitted Allan deviation at ``tau`` (s): shape (T, K)."""
        t = np.asarray(tau, dtype=np.float64)[:, None]
        var = self.random_walk**2 / t + _FLICKER * self.bias_instability**2 + self.rate_random_walk**2 * t / 3
        return np.sqrt(var)


@dataclass
class AllanDeviation:
    """Overlapping Allan deviation of a static record: plot ``adev`` against ``tau`` on log axes.

    Attributes
    ----------
    tau : (T,) s
        Averaging times ``m/rate``.
    adev : (T, K)
        Allan deviation per channel, in the signal's unit.
    terms : (T,) int
        Number of terms in each sum (``N + 1 − 2m``); few terms mean a noisy estimate.
    rate : float
        Sampling rate, Hz.
    """

    tau: F64
    adev: F64
    terms: NDArray[np.int64]
    rate: float

    @property
    def samples(self) -> int:
        """The number of samples of the record (``terms + 2m − 1``)."""
        m0 = round(float(self.tau[0]) * self.rate)
        return int(self.terms[0]) + 2 * m0 - 1

    def noise(self) -> NoiseTerms:
        """Fits ``σ²(τ) = N²/τ + (2 ln2/π)·B² + K²·τ/3`` (non-negative terms) per channel.

        Weighted least squares on ``σ²`` where each point's weight is ``ν/σ⁴`` of the *model*
        (``ν``: equivalent degrees of freedom of the overlapping estimator for the noise type
        that dominates there, NIST SP 1065 Table 5, as allantools' ``edf_simple``), iterated to
        convergence in the Rust core. Weights from the observed variances would favour points
        that came out low, biasing the rate random walk low (0.78 of the truth on average; now
        within a few per cent, ``tests/test_hostile_allan.py``). The standard errors and the
        degrees of freedom come with the terms.

        >>> rng = np.random.default_rng(0)
        >>> a = allan_deviation(rng.normal(0, 0.1, (100_000, 1)), rate=100.0)
        >>> n = a.noise().random_walk[0]  # density = σ/√rate = 0.01
        >>> bool(abs(n - 0.01) < 3e-4)
        True
        """
        m = [round(float(t) * self.rate) for t in self.tau]
        terms, std, edf = _core.sens_allan_fit(self.samples, m, self.rate, np.ascontiguousarray(self.adev))
        return NoiseTerms(terms[0], terms[1], terms[2], std=std, edf=edf)

    def confidence_interval(
        self, ci: float = 0.6826894921370859, edf: ArrayLike | None = None
    ) -> tuple[F64, F64]:
        """The ``ci`` confidence interval ``(low, high)`` of each deviation, (T, K) each, from
        χ² quantiles with ``edf`` degrees of freedom (NIST SP 1065 eq. 45, as allantools'
        ``confidence_interval``); ``edf`` defaults to the fitted noise mix's (:meth:`noise`).
        The default ``ci`` is one sigma.

        >>> rng = np.random.default_rng(0)
        >>> a = allan_deviation(rng.normal(0, 1, 10_000), rate=1.0, taus=[1, 100])
        >>> lo, hi = a.confidence_interval()
        >>> bool(np.all(lo < a.adev) and np.all(a.adev < hi))
        True
        """
        given = self.noise().edf if edf is None else as_float(edf, "edf")
        assert given is not None  # noise() always fills edf
        nu = np.ascontiguousarray(np.broadcast_to(given, self.adev.shape), dtype=np.float64)
        lo, hi = _core.sens_allan_ci(np.ascontiguousarray(self.adev), nu, as_real(ci, "ci"))
        return lo.reshape(self.adev.shape), hi.reshape(self.adev.shape)

    def bias_instability(self, min_averages: float = 20.0) -> F64:
        """The datasheet read-out of the bias instability per channel: the curve's minimum over
        ``√(2 ln2/π) ≈ 0.664`` (IEEE 952), in the signal's unit, taken over the averaging times
        with at least ``min_averages`` independent averages (``terms/m``; fewer make the
        minimum noisy and biased low). Unlike the fitted ``B`` of :meth:`noise` it needs no
        model of the flat part (a Gauss–Markov drift of std ``q`` reads ≈ 0.93 q), but where
        white noise and rate random walk leave no flat part it is only an upper bound.

        >>> rng = np.random.default_rng(2)
        >>> a = allan_deviation(rng.normal(0, 1, (10_000, 2)), rate=1.0)
        >>> a.bias_instability().shape
        (2,)
        """
        ok = self.terms / np.round(self.tau * self.rate) >= min_averages
        if not ok.any():
            raise ImuflowError(f"No averaging time has {min_averages} independent averages; record longer.")
        return self.adev[ok].min(axis=0) / np.sqrt(_FLICKER)

    def plot(self, ax: Any = None, *, fit: bool = True, labels: tuple[str, ...] = ("x", "y", "z")) -> Any:
        """Log-log plot of the deviation (and the fit) on ``ax`` (matplotlib, imported lazily)."""
        import matplotlib.pyplot as plt

        ax = ax or plt.gca()
        model = self.noise().model(self.tau) if fit else None
        for c in range(self.adev.shape[1]):
            (line,) = ax.loglog(self.tau, self.adev[:, c], label=labels[c] if c < len(labels) else str(c))
            if model is not None:
                ax.loglog(self.tau, model[:, c], "--", color=line.get_color(), lw=0.8)
        ax.set_xlabel("τ (s)")
        ax.set_ylabel("Allan deviation")
        ax.legend()
        return ax


def allan_deviation(
    data: ArrayLike | Recording,
    rate: float | None = None,
    *,
    taus: str | ArrayLike = "log",
    per_decade: int = 10,
    signal: str = "gyr",
) -> AllanDeviation:
    """Overlapping Allan deviation of a static record (rates: rad/s, m/s², ...).

    ``data`` is (N,) or (N, K) at ``rate`` Hz, or a :class:`~imuflow.recording.Recording` (its
    ``signal``, ``"gyr"`` or ``"acc"``, at its ``rate``). ``taus``: ``"log"`` (about
    ``per_decade`` averaging times per decade), ``"octave"`` (``m = 2^k``), ``"all"`` (every
    ``m``), or an array of times in s (rounded to whole samples). NaN (a gap) raises an error:
    the estimator needs a gap-free record. Runs in Rust without the GIL: about 0.9 s per
    channel for 10⁷ samples at ~64 averaging times (~15× allantools; ``benches/bench_allan.py``).

    >>> rng = np.random.default_rng(1)
    >>> a = allan_deviation(rng.normal(0, 1, 10_000), rate=1.0, taus=[1, 10])
    >>> a.tau, a.adev.shape
    (array([ 1., 10.]), (2, 1))
    """
    if isinstance(data, Recording):
        if data.rate is None:
            raise ImuflowError("Expected a recording on a regular grid (`rate`), got timestamps.")
        rate = data.rate if rate is None else rate
        data = getattr(data, signal)
    assert not isinstance(data, Recording)
    if rate is None:
        raise ImuflowError("Give `rate` (Hz) with an array.")
    rate = as_real(rate, "rate")
    x = as_float(data, "data")
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2:
        raise ShapeError(f"Expected `data` to have shape (N,) or (N, K), got {x.shape}.")
    n = len(x)
    top = (n - 1) // 2
    if isinstance(taus, str):
        if taus == "log":
            m = list(_core.sens_allan_m(n, as_int(per_decade, "per_decade")))
        elif taus == "octave":
            m = [2**k for k in range(int(np.log2(max(top, 1))) + 1)] if top else []
        elif taus == "all":
            m = list(range(1, top + 1))
        else:
            raise ImuflowError(f'Expected `taus` to be "log", "octave", "all" or times in s, got {taus!r}.')
    else:
        t = as_float(taus, "taus").ravel()
        with np.errstate(all="ignore"):
            mt = np.round(t * rate)
        bad = ~((mt >= 1) & (mt <= max(top, 1)))
        if bad.any() and np.isfinite(rate) and rate > 0:  # (a bad rate is the core's to report)
            raise ImuflowError(
                f"Expected `taus` to be averaging times of 1 to {top} samples of {n} at {rate} Hz, "
                f"got {t[bad][:3]} s."
            )
        m = sorted({int(v) for v in mt[~bad]}) or [1]
    if not m:
        raise ImuflowError(f"Expected `data` to have at least 3 samples for an Allan deviation, got {n}.")
    dev, terms = _core.sens_adev(x, as_real(rate, "rate"), m)
    return AllanDeviation(
        np.asarray(m) / as_real(rate, "rate"), dev, terms.astype(np.int64), as_real(rate, "rate")
    )


def _replace(x: Any, key: str, fn: Any) -> Any:
    if isinstance(x, Recording):
        v = getattr(x, key)
        if v is None:
            raise ImuflowError(f"The recording has no `{key}`.")
        return dataclasses.replace(x, **{key: fn(v)}, meta=dict(x.meta))
    a, single = as_rows(x, key, (3,))
    out = fn(a)
    return out[0] if single else out


@dataclass
class GyroCalibration:
    """Gyroscope bias (rad/s) from a rest window; ``std`` is the per-axis noise (rad/s) and
    ``samples`` the samples used. ``apply`` subtracts the bias from an (N, 3) array or a
    recording's ``gyr`` (a new recording is returned)."""

    bias: F64
    std: F64
    samples: int

    @overload
    def apply(self, x: Recording) -> Recording: ...
    @overload
    def apply(self, x: ArrayLike) -> F64: ...
    def apply(self, x: Any) -> Any:
        """Corrected gyr: ``gyr − bias``. NaN rows stay NaN."""
        return _replace(x, "gyr", lambda g: g - self.bias)


def gyro_bias(
    gyr: ArrayLike | Recording,
    rate: float | None = None,
    *,
    acc: ArrayLike | None = None,
    window: float = 0.5,
    threshold: float = 0.02,
    acc_threshold: float = 0.2,
) -> GyroCalibration:
    """Gyroscope bias from a period at rest, refusing a window that contains motion.

    ``gyr`` (N, 3) rad/s at ``rate`` Hz, or a recording (its ``gyr``, ``acc`` and rate). The
    window is refused (:class:`~imuflow.errors.ImuflowError`) when a ``window``-second mean of
    the rate departs from the overall mean by more than ``threshold`` rad/s (default ≈ 1.1 °/s,
    far above MEMS noise averaged over 0.5 s), or a ``window``-second mean of ``|acc|`` by more
    than ``acc_threshold`` m/s². NaN rows are left out.

    >>> from imuflow import simulate as sim
    >>> rec = sim.simulate(sim.stationary(20.0), seed=2)
    >>> cal = gyro_bias(rec)
    >>> bool(np.allclose(cal.bias, rec.meta["errors"]["gyr"]["bias"], atol=1e-3))
    True
    """
    if isinstance(gyr, Recording):
        if acc is None:
            acc = gyr.acc
        rate = rate or gyr.nominal_rate
        gyr = gyr.gyr
    if rate is None:
        raise ImuflowError("Give `rate` (Hz) with an array.")
    rate, window = as_real(rate, "rate"), as_real(window, "window")
    if not (np.isfinite(rate) and rate > 0 and np.isfinite(window) and window > 0):
        raise ImuflowError(
            f"Expected `rate` (Hz) and `window` (s) to be positive numbers, got {rate!r} and {window!r}."
        )
    g, _ = as_rows(gyr, "gyr", (3,))
    a = None if acc is None else as_rows(acc, "acc", (3,))[0]
    if window * rate > len(g):
        raise ImuflowError(
            f"Expected `window` ({window} s) to be at most the record ({len(g)} samples at {rate} Hz)."
        )
    w = max(1, round(window * rate))
    bias, std, _, n = _core.sens_gyro_bias(
        g, a, w, as_real(threshold, "threshold"), as_real(acc_threshold, "acc_threshold")
    )
    return GyroCalibration(bias[0], std[0], int(n))


@dataclass
class AccelerometerCalibration:
    """Accelerometer model ``a_meas = diag(1 + scale)·a + bias`` (m/s², fraction); ``rms`` is
    the RMS of ``|a| − g`` over the positions after correction (m/s²)."""

    bias: F64
    scale: F64
    rms: float

    @overload
    def apply(self, x: Recording) -> Recording: ...
    @overload
    def apply(self, x: ArrayLike) -> F64: ...
    def apply(self, x: Any) -> Any:
        """Corrected acc: ``(a_meas − bias) / (1 + scale)``."""
        return _replace(x, "acc", lambda a: (a - self.bias) / (1 + self.scale))


def accelerometer_calibration(
    positions: ArrayLike | list[ArrayLike], gravity: float = 9.81
) -> AccelerometerCalibration:
    """Accelerometer bias and scale from a multi-position routine.

    ``positions`` is a list of (N_i, 3) static windows (m/s²; each is averaged, NaN rows left
    out) or a (K, 3) array of their means, K ≥ 6 — each axis pointing up and then down is the
    classic six-position routine. Fits ``|diag(1+s)⁻¹·(a − b)| = gravity`` by Gauss–Newton.

    >>> g = 9.81
    >>> up_down = np.vstack([np.eye(3) * g, -np.eye(3) * g])
    >>> cal = accelerometer_calibration(up_down * 1.01 + [0.1, 0.0, -0.2], gravity=g)
    >>> np.round(cal.bias, 6), np.round(cal.scale, 6)
    (array([ 0.1,  0. , -0.2]), array([0.01, 0.01, 0.01]))
    """
    if isinstance(positions, list | tuple):
        means = np.array([np.nanmean(as_rows(p, "positions", (3,))[0], axis=0) for p in positions])
    else:
        means = as_rows(positions, "positions", (3,))[0]
    bias, scale, rms = _core.sens_acc_calibration(
        np.ascontiguousarray(means, dtype=np.float64), as_real(gravity, "gravity")
    )
    return AccelerometerCalibration(bias[0], scale[0], rms)


@dataclass
class MagnetometerCalibration:
    """Magnetometer hard iron ``hard_iron`` (field unit) and soft-iron correction ``soft_iron``
    (3, 3): ``m = soft_iron @ (m_meas − hard_iron)`` lies on a sphere of ``radius``; ``rms`` is
    the fit's RMS departure from it. For ``m_meas = S·m + h`` with symmetric ``S``,
    ``soft_iron = S⁻¹`` (a non-symmetric ``S`` is recovered up to a rotation)."""

    hard_iron: F64
    soft_iron: F64
    radius: float
    rms: float

    @overload
    def apply(self, x: Recording) -> Recording: ...
    @overload
    def apply(self, x: ArrayLike) -> F64: ...
    def apply(self, x: Any) -> Any:
        """Corrected mag: ``soft_iron @ (m − hard_iron)`` per row."""
        return _replace(x, "mag", lambda m: (m - self.hard_iron) @ self.soft_iron.T)


def magnetometer_calibration(
    mag: ArrayLike | Recording, strength: float | None = None
) -> MagnetometerCalibration:
    """Hard and soft iron by a least-squares ellipsoid fit of magnetometer samples (N, 3).

    The samples must cover many directions (rotate the sensor through all orientations); NaN
    rows are left out. ``strength`` sets the corrected field's magnitude; ``None`` keeps the
    ellipsoid's volume.

    >>> from imuflow import simulate as sim
    >>> e = sim.ImuErrors.ideal()
    >>> e.hard_iron = (10.0, -5.0, 3.0)
    >>> rec = sim.simulate(sim.random_motion(60.0, seed=4, peak_rate=3.0), e)
    >>> cal = magnetometer_calibration(rec, strength=50.0)
    >>> np.round(cal.hard_iron, 6)
    array([10., -5.,  3.])
    """
    if isinstance(mag, Recording):
        if mag.mag is None:
            raise ImuflowError("The recording has no `mag`.")
        mag = mag.mag
    m, _ = as_rows(mag, "mag", (3,))
    h, w, r, rms = _core.sens_mag_calibration(m, None if strength is None else as_real(strength, "strength"))
    return MagnetometerCalibration(h[0], w[0].reshape(3, 3), r, rms)


@dataclass
class Datasheet:
    """What a datasheet states (SI units; ``None`` = not stated).

    Attributes
    ----------
    acc_range : m/s²
        Accelerometer full scale (±).
    acc_bandwidth : Hz
    gyr_range : rad/s
        Gyroscope full scale (±).
    gyr_bandwidth : Hz
    gyr_noise_density : rad/s/√Hz
        Also the angle random walk in rad/√s (seed eq. 2).
    gyr_bias_stability : rad/s
        In-run bias instability.
    gyr_bias : rad/s
        Residual bias after calibration (turn-on repeatability).
    acc_resolution, gyr_resolution : m/s², rad/s
        One LSB.
    """

    acc_range: float | None = None
    acc_bandwidth: float | None = None
    gyr_range: float | None = None
    gyr_bandwidth: float | None = None
    gyr_noise_density: float | None = None
    gyr_bias_stability: float | None = None
    gyr_bias: float | None = None
    acc_resolution: float | None = None
    gyr_resolution: float | None = None


@dataclass
class Check:
    """One criterion: its ``name``, the ``value`` stated, the ``required`` bound, whether it
    passes (``ok``; ``None`` when the datasheet does not say) and where the bound comes from."""

    name: str
    value: float | None
    required: str
    ok: bool | None
    source: str


@dataclass
class SelectionReport:
    """The verdict of :func:`check_sensor`.

    ``suitable`` is True when no check fails (unstated values do not fail but are listed).
    The drift terms are 1σ orientation errors (rad) of the gyroscope alone over ``session`` s:
    ``drift_random_walk = N·√T`` (seed eq. 2), ``drift_bias_instability = B·T``,
    ``drift_bias = b·T`` and their root sum of squares ``drift``.
    """

    suitable: bool
    checks: list[Check]
    session: float
    drift_random_walk: float
    drift_bias_instability: float
    drift_bias: float
    drift: float
    notes: list[str] = field(default_factory=list)


def check_sensor(
    sheet: Datasheet,
    *,
    session: float = 600.0,
    max_rate: float = np.radians(500.0),
    g: float = 9.80665,
) -> SelectionReport:
    """Whether an IMU suits upper-limb motion tracking by the seed's §II criteria.

    Checks: accelerometer range ``≥ ±5 g`` (seed §II.1), accelerometer and gyroscope bandwidth
    ``≥ 30 Hz`` (seed §II.1: 30–60 Hz suffices, human motion stays below 10–12 Hz; below
    60 Hz a note is added), and gyroscope range ``≥ max_rate`` rad/s (an assumption, default
    500 °/s, not from the seed). Reports the gyroscope-only orientation drift over ``session``
    s (seed §II.2: constant bias and ARW are the dominant errors).

    >>> from imuflow.simulate import DPS
    >>> sheet = Datasheet(acc_range=8 * 9.81, acc_bandwidth=44, gyr_range=2000 * DPS,
    ...                   gyr_bandwidth=41, gyr_noise_density=0.01 * DPS,
    ...                   gyr_bias_stability=10 * DPS / 3600, gyr_bias=0.1 * DPS)
    >>> r = check_sensor(sheet, session=600.0)
    >>> r.suitable, round(float(np.degrees(r.drift)), 1)  # the bias dominates: 0.1°/s · 600 s
    (True, 60.0)
    """
    checks: list[Check] = []
    notes: list[str] = []

    def check(name: str, value: float | None, lo: float, req: str, source: str) -> None:
        ok = None if value is None else bool(value >= lo)
        checks.append(Check(name, value, req, ok, source))

    as_instance(sheet, Datasheet, "sheet", "a sensors.Datasheet")
    max_rate, g = as_real(max_rate, "max_rate"), as_real(g, "g")
    for arg, x in (("max_rate", max_rate), ("g", g)):
        if not (np.isfinite(x) and x > 0):
            raise ImuflowError(f"Expected `{arg}` to be a positive number, got {x!r}.")
    check("acc_range", sheet.acc_range, 5 * g, "≥ 5 g", "seed §II.1: ±5 g is enough for the upper limb")
    for name, v in (("acc_bandwidth", sheet.acc_bandwidth), ("gyr_bandwidth", sheet.gyr_bandwidth)):
        check(name, v, 30.0, "≥ 30 Hz", "seed §II.1: 30–60 Hz is adequate for human motion")
        if v is not None and 30.0 <= v < 60.0:
            notes.append(f"{name} {v:g} Hz: adequate, below the seed's preferred ~60 Hz.")
    check(
        "gyr_range", sheet.gyr_range, max_rate, f"≥ {np.degrees(max_rate):g} °/s", "assumption (`max_rate`)"
    )
    t = as_real(session, "session")
    if not (np.isfinite(t) and 0 <= t <= 1e9):
        raise ImuflowError(f"Expected `session` to be a duration from 0 to 1e9 s, got {t!r}.")
    arw = (sheet.gyr_noise_density or 0.0) * np.sqrt(t)
    bi = (sheet.gyr_bias_stability or 0.0) * t
    b = (sheet.gyr_bias or 0.0) * t
    if sheet.gyr_noise_density is None:
        notes.append("gyr_noise_density not stated: its drift is left out.")
    elif sheet.gyr_resolution is not None and sheet.gyr_bandwidth is not None:
        sigma = sheet.gyr_noise_density * np.sqrt(2 * sheet.gyr_bandwidth)  # noise in the band
        if sheet.gyr_resolution > sigma:
            notes.append(
                f"gyr_resolution {sheet.gyr_resolution:.3g} rad/s exceeds the in-band noise"
                f" {sigma:.3g} rad/s: quantisation, not noise, limits slow rotations."
            )
    if sheet.acc_resolution is not None:
        tilt = np.degrees(sheet.acc_resolution / g)
        notes.append(f"acc_resolution gives a tilt resolution of {tilt:.3g}° (seed eqs. 12–13).")
    suitable = all(c.ok is not False for c in checks)
    return SelectionReport(suitable, checks, t, arw, bi, b, float(np.sqrt(arw**2 + bi**2 + b**2)), notes)
