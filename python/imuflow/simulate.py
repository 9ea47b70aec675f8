"""IMU simulator: ground-truth motions, ideal signals and a realistic sensor-error model.

From a motion (orientation and position samples) to what a 9-axis IMU would measure, with every
error term's truth kept, deterministic per seed. All loops run in Rust with the GIL released.

Ideal signals (seed eq. 11 applied in the inverse direction):

* angular rate ``ω_k = log(q_k* ⊗ q_{k+1}) / δt`` — row ``k`` is the body rate over
  ``[t_k, t_{k+1}]``, the exact inverse of the strapdown step ``q_{k+1} = q_k ⊗ exp(ω_k δt)``;
* specific force ``a_S = q* ⊗ (a_G − g_G) ⊗ q`` — at rest the axis pointing up reads ``+g``;
* magnetic field ``m_S = q* ⊗ m_G ⊗ q`` from a strength, dip (inclination) and declination.

Error model per triad, in this order (see :class:`SensorErrors`): first-order bandwidth limit,
gain matrix ``I + diag(scale) + misalignment``, constant + Gauss–Markov + random-walk bias, white
noise of a given density (per sample ``σ = density·√rate``, so ``ARW = σ·√δt``, seed eq. 2),
quantisation, saturation at ``±range`` (seed §II.1: ``±5 g`` suffices for the upper limb). The
magnetometer also sees hard/soft iron and time-limited disturbances; samples can be dropped
(NaN rows) and timestamps can jitter.

Units: rad/s, m/s², any magnetic unit (µT in the defaults), seconds. The helpers :data:`DPS`
(rad/s per °/s), :data:`G` (m/s² per g) and :data:`UG` (m/s² per µg) convert datasheet values,
e.g. ``noise_density=0.01 * DPS`` for 0.01 °/s/√Hz.

Missing data: a ground-truth motion has none (NaN in a motion is an error); the simulated
recording marks dropped samples as NaN rows of gyr, acc and mag.

Motions: :func:`seed_fig8` (the seed's Fig. 8 pitch test at 100 Hz), :func:`random_motion`,
:func:`stationary`, any sampled motion through :class:`Motion` or :func:`from_motion`, joined by
:func:`concatenate`. The upper-limb reaching motion of the issue needs the kinematic chain, which
does not exist yet; it is not provided here.

>>> from imuflow import simulate as sim
>>> rec = sim.simulate(sim.seed_fig8(), sim.ImuErrors(), seed=0)  # 30 s of MEMS data at 100 Hz
>>> rec.gyr.shape, rec.rate, rec.meta["frame"]
((3000, 3), 100.0, 'ENU')
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from imuflow import _core
from imuflow._arrays import F64, as_float, as_instance, as_int, as_real, as_rows
from imuflow.errors import ImuflowError, ShapeError
from imuflow.recording import Recording

__all__ = [
    "DPS",
    "UG",
    "Disturbance",
    "G",
    "IdealSignals",
    "ImuErrors",
    "MagneticField",
    "Motion",
    "SensorErrors",
    "concatenate",
    "from_motion",
    "ideal",
    "random_motion",
    "seed_fig8",
    "simulate",
    "stationary",
]

DPS = np.pi / 180.0
"""One °/s (or one degree) in rad/s (rad)."""
G = 9.80665
"""Standard gravity, m/s² per g."""
UG = 1e-6 * G
"""One µg in m/s²."""


def _vec(x: ArrayLike, name: str, n: int) -> tuple[float, ...]:
    a = as_float(x, name).ravel()
    if a.shape != (n,):
        raise ShapeError(f"Expected `{name}` to have {n} values, got shape {np.shape(x)}.")
    return tuple(float(v) for v in a)


_SCALAR_ERRORS = (
    "bias_sd",
    "bias_instability",
    "bias_tau",
    "random_walk",
    "noise_density",
    "scale_sd",
    "misalignment_sd",
    "range",
    "resolution",
    "bandwidth",
)


@dataclass
class SensorErrors:
    """Error settings of one sensor triad, in the sensor's unit ("unit": rad/s, m/s² or field unit).

    The defaults are an ideal sensor; :meth:`mems_gyroscope`, :meth:`mems_accelerometer` and
    :meth:`mems_magnetometer` give a typical consumer MEMS part. "Drawn" terms are random per
    seed (normal, zero mean) and added to the fixed ones; the truth is in the recording's
    ``meta["errors"]``.

    Attributes
    ----------
    bias : (3,) unit
        Constant bias.
    bias_sd : unit
        Standard deviation of a drawn turn-on bias.
    bias_instability : unit
        Standard deviation ``q`` of a first-order Gauss–Markov bias drift (0 = none). Its Allan
        deviation peaks at ``0.617 q`` near ``τ ≈ 1.89·bias_tau``, which reads as a datasheet
        bias instability ``B = peak/0.664 ≈ 0.93 q``: set ``q`` to the datasheet's ``B``.
    bias_tau : s
        Correlation time of that drift.
    random_walk : unit/√s
        Bias random walk (the rate random walk ``K`` of an Allan plot; 0 = none).
    noise_density : unit/√Hz
        White-noise density; per sample ``σ = noise_density·√rate``.
    scale : (3,) fraction
        Scale-factor error (0.01 = +1 %).
    scale_sd : fraction
        Standard deviation of a drawn scale-factor error.
    misalignment : (3, 3) rad
        Off-diagonal axis coupling (zero diagonal).
    misalignment_sd : rad
        Standard deviation of drawn off-diagonal coupling.
    range : unit
        Outputs saturate at ``±range`` (``inf`` = none).
    resolution : unit
        One LSB: outputs are multiples of it (0 = none).
    bandwidth : Hz
        First-order low-pass cut-off (``inf`` = none).

    >>> SensorErrors.mems_gyroscope().noise_density / DPS  # °/s/√Hz
    0.01
    """

    bias: ArrayLike = (0.0, 0.0, 0.0)
    bias_sd: float = 0.0
    bias_instability: float = 0.0
    bias_tau: float = 100.0
    random_walk: float = 0.0
    noise_density: float = 0.0
    scale: ArrayLike = (0.0, 0.0, 0.0)
    scale_sd: float = 0.0
    misalignment: ArrayLike = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    misalignment_sd: float = 0.0
    range: float = np.inf
    resolution: float = 0.0
    bandwidth: float = np.inf

    def __post_init__(self) -> None:
        # Checked where they are given, so a bad one is named (the core checks the ranges).
        for name in _SCALAR_ERRORS:
            setattr(self, name, as_real(getattr(self, name), name))
        for name in ("bias", "scale"):
            if as_rows(getattr(self, name), name, (3,))[0].shape != (1, 3):
                shape = np.shape(getattr(self, name))
                raise ShapeError(f"Expected `{name}` to have shape (3,), got {shape}.")
        if as_float(self.misalignment, "misalignment").shape != (3, 3):
            shape = np.shape(self.misalignment)
            raise ShapeError(f"Expected `misalignment` to have shape (3, 3), got {shape}.")

    @classmethod
    def mems_gyroscope(cls) -> SensorErrors:
        """Consumer MEMS gyroscope (MPU-9250/BMI160 class), rad/s: 0.01 °/s/√Hz, 0.5 °/s turn-on
        bias, 10 °/h bias instability (τ = 100 s), 0.5 % scale, 0.1° misalignment, ±2000 °/s over
        16 bits, 40 Hz bandwidth."""
        return cls(
            bias_sd=0.5 * DPS,
            bias_instability=10.0 * DPS / 3600.0,
            noise_density=0.01 * DPS,
            scale_sd=0.005,
            misalignment_sd=0.1 * DPS,
            range=2000.0 * DPS,
            resolution=4000.0 * DPS / 65536.0,
            bandwidth=40.0,
        )

    @classmethod
    def mems_accelerometer(cls) -> SensorErrors:
        """Consumer MEMS accelerometer, m/s²: 150 µg/√Hz, 20 mg turn-on bias, 40 µg bias
        instability (τ = 100 s), 0.5 % scale, 0.1° misalignment, ±8 g over 16 bits, 40 Hz."""
        return cls(
            bias_sd=20e-3 * G,
            bias_instability=40.0 * UG,
            noise_density=150.0 * UG,
            scale_sd=0.005,
            misalignment_sd=0.1 * DPS,
            range=8.0 * G,
            resolution=16.0 * G / 65536.0,
            bandwidth=40.0,
        )

    @classmethod
    def mems_magnetometer(cls) -> SensorErrors:
        """Consumer MEMS magnetometer (AK8963 class), µT: 0.03 µT/√Hz, 1 % scale, 0.2°
        misalignment, ±4900 µT, 0.15 µT resolution."""
        return cls(
            noise_density=0.03, scale_sd=0.01, misalignment_sd=0.2 * DPS, range=4900.0, resolution=0.15
        )

    def _flat(self, name: str) -> list[float]:
        scalars = [self.bias_sd, self.bias_instability, self.bias_tau, self.random_walk, self.noise_density]
        return [
            *_vec(self.bias, f"{name}.bias", 3),
            *(float(x) for x in scalars),
            *_vec(self.scale, f"{name}.scale", 3),
            float(self.scale_sd),
            *_vec(self.misalignment, f"{name}.misalignment", 9),
            float(self.misalignment_sd),
            float(self.range),
            float(self.resolution),
            float(self.bandwidth),
        ]


@dataclass
class Disturbance:
    """A magnetic field ``field`` (global frame, field unit) added for ``start ≤ t < stop`` (s),
    e.g. a magnet brought near the sensor."""

    start: float
    stop: float
    field: ArrayLike


@dataclass
class ImuErrors:
    """Error settings of a 9-axis IMU; the defaults are a typical consumer MEMS IMU.

    Attributes
    ----------
    gyr, acc, mag : SensorErrors
        Per-triad settings (rad/s, m/s², field unit).
    hard_iron : (3,) field unit
        Magnetometer hard iron ``h`` (sensor frame): ``m' = S·m + h``.
    soft_iron : (3, 3)
        Magnetometer soft iron ``S`` (identity = none).
    disturbances : list of Disturbance
        Time-limited magnetic disturbances.
    drop_probability : float
        Probability that a sample is dropped: its gyr, acc and mag rows become NaN.
    jitter : s
        Standard deviation of the reported timestamps' jitter (truncated at ±0.45 δt so they keep
        increasing; the samples themselves stay on the regular grid).

    >>> ImuErrors.ideal().gyr.noise_density
    0.0
    """

    gyr: SensorErrors = field(default_factory=SensorErrors.mems_gyroscope)
    acc: SensorErrors = field(default_factory=SensorErrors.mems_accelerometer)
    mag: SensorErrors = field(default_factory=SensorErrors.mems_magnetometer)
    hard_iron: ArrayLike = (0.0, 0.0, 0.0)
    soft_iron: ArrayLike = field(default_factory=lambda: np.eye(3))
    disturbances: list[Disturbance] = field(default_factory=list)
    drop_probability: float = 0.0
    jitter: float = 0.0

    @classmethod
    def ideal(cls) -> ImuErrors:
        """No error at all: the recording holds the ideal signals."""
        return cls(gyr=SensorErrors(), acc=SensorErrors(), mag=SensorErrors())

    def _flat(self) -> tuple[F64, F64]:
        v = [
            *self.gyr._flat("errors.gyr"),
            *self.acc._flat("errors.acc"),
            *self.mag._flat("errors.mag"),
            *_vec(self.hard_iron, "errors.hard_iron", 3),
            *_vec(self.soft_iron, "errors.soft_iron", 9),
            float(self.drop_probability),
            float(self.jitter),
        ]
        d = [
            [float(x.start), float(x.stop), *_vec(x.field, "disturbance.field", 3)] for x in self.disturbances
        ]
        return np.array(v, dtype=np.float64), np.array(d, dtype=np.float64).reshape(-1, 5)


@dataclass(frozen=True)
class MagneticField:
    """The Earth's field: ``strength`` (any unit, µT by default), ``dip`` (inclination, rad,
    positive below the horizon) and ``declination`` (rad, positive east of north).

    >>> f = MagneticField(strength=50.0, dip=0.0)
    >>> f.strength
    50.0
    """

    strength: float = 50.0
    dip: float = float(np.radians(66.0))
    declination: float = 0.0

    def _tuple(self) -> tuple[float, float, float]:
        return (float(self.strength), float(self.dip), float(self.declination))


@dataclass
class Motion:
    """A ground-truth motion on a regular grid.

    Attributes
    ----------
    quat : (N, 4)
        Orientation, scalar first, sensor → global (normalised when simulating).
    pos : (N, 3)
        Position in m, global frame.
    rate : float
        Sampling rate, Hz.
    acc : (N, 3) or None
        Linear acceleration in m/s², global frame. ``None``: second finite differences of
        ``pos`` (central inside, second-order one-sided at the ends).
    next_quat : (4,) or None
        Orientation at ``t_N``, one sample after the end, making the last rate exact; ``None``
        repeats the previous rate.
    name : str
        A label, passed on to the recording.
    """

    quat: F64
    pos: F64
    rate: float
    acc: F64 | None = None
    next_quat: F64 | None = None
    name: str = ""

    def __post_init__(self) -> None:
        self.quat, single = as_rows(self.quat, "quat", (4,))
        if single:
            raise ShapeError("Expected `quat` to be a time series of shape (N, 4), got (4,).")
        n = len(self.quat)
        self.pos = _series(self.pos, "pos", n)
        if self.acc is not None:
            self.acc = _series(self.acc, "acc", n)
        if self.next_quat is not None:
            self.next_quat = np.asarray(_vec(self.next_quat, "next_quat", 4))
        self.rate = float(self.rate)

    def __len__(self) -> int:
        return len(self.quat)

    @property
    def time(self) -> F64:
        """Sample times, s (from 0)."""
        return np.arange(len(self)) / self.rate


def _series(x: ArrayLike, name: str, n: int) -> F64:
    a, single = as_rows(x, name, (3,))
    if single:
        a = np.repeat(a, n, axis=0)
    if len(a) != n:
        raise ShapeError(f"Expected `{name}` to have {n} rows like `quat`, got {len(a)}.")
    return a


def _motion(out: tuple[F64, F64, F64, F64], rate: float, name: str) -> Motion:
    q, p, a, nxt = out
    return Motion(q, p, rate, acc=a, next_quat=nxt[0], name=name)


def seed_fig8(
    duration: float = 30.0,
    rate: float = 100.0,
    *,
    amplitude: float = float(np.radians(60.0)),
    period: float = 4.0,
    rest: float = 3.0,
    initial: ArrayLike = (1.0, 0.0, 0.0, 0.0),
) -> Motion:
    """The seed paper's Fig. 8 test: rotation about the sensor y axis only, at 100 Hz.

    ``rest`` s at rest, then a smooth back-and-forth pitch
    ``θ(τ) = amplitude·sin(2πτ/period)·sin(πτ/T)`` over the ``T = duration − 2·rest`` s of
    motion (zero angle and rate at both ends), then ``rest`` s at rest; ``q = initial ⊗ Ry(θ)``.
    Angles in rad, times in s; the position stays at the origin.

    >>> m = seed_fig8(10.0)
    >>> len(m), m.rate
    (1000, 100.0)
    >>> g = ideal(m).gyr
    >>> bool(np.abs(g[:, [0, 2]]).max() < 1e-12)  # only the y axis turns
    True
    """
    q0 = as_float(initial, "initial")
    return _motion(_core.sim_seed_fig8(duration, rate, amplitude, period, rest, q0), rate, "seed_fig8")


def random_motion(
    duration: float = 60.0,
    rate: float = 100.0,
    *,
    seed: int = 0,
    peak_rate: float = 3.0,
    peak_acc: float = 5.0,
    bandwidth: float = 2.0,
    components: int = 6,
    initial: ArrayLike | None = None,
) -> Motion:
    """A smooth random 3D rotation and translation, band-limited, deterministic per ``seed``.

    The body rate is a sum of ``components`` sinusoids per axis with frequencies in
    ``[bandwidth/10, bandwidth]`` Hz, scaled so its largest norm is ``peak_rate`` rad/s; the
    orientation is integrated exactly from ``initial`` (``None``: a random orientation), so the
    ideal gyroscope reads the mid-interval rate. The position is a sum of sinusoids of the same
    band whose analytic acceleration peaks at ``peak_acc`` m/s², starting at the origin.

    >>> m = random_motion(10.0, seed=1, peak_rate=2.0)
    >>> round(float(np.linalg.norm(ideal(m).gyr, axis=1).max()), 9)
    2.0
    """
    q0 = None if initial is None else as_float(initial, "initial")
    out = _core.sim_random_motion(
        duration, rate, _seed(seed), peak_rate, peak_acc, bandwidth, as_int(components, "components", 0), q0
    )
    return _motion(out, rate, f"random_motion(seed={seed})")


def stationary(
    duration: float = 60.0,
    rate: float = 100.0,
    *,
    quat: ArrayLike = (1.0, 0.0, 0.0, 0.0),
    pos: ArrayLike = (0.0, 0.0, 0.0),
) -> Motion:
    """A sensor at rest for ``duration`` s with orientation ``quat`` and position ``pos`` (m).

    >>> ideal(stationary(1.0)).acc[0]  # +g up in ENU
    array([0.  , 0.  , 9.81])
    """
    q, p = as_float(quat, "quat"), as_float(pos, "pos")
    return _motion(_core.sim_stationary(duration, rate, q, p), rate, "stationary")


def concatenate(*motions: Motion, name: str = "") -> Motion:
    """One motion made of several at the same rate, each continuing where the one before ends.

    Motion ``i + 1`` is turned by the global rotation
    ``R = next_quat_i ⊗ quat_{i+1}[0]*`` and shifted so that it starts at the previous motion's
    orientation (one sample after its end) and last position, so body-frame rates are kept.
    Linear acceleration turns with it; velocity is not matched, so join motions that start and
    end at rest (:func:`seed_fig8`, :func:`stationary`) for a physically consistent record.
    Finite-difference motions (``acc=None``) get their accelerations computed first.

    >>> m = concatenate(stationary(2.0), seed_fig8(10.0), stationary(2.0))
    >>> len(m), bool(np.abs(ideal(m).gyr[:200]).max() == 0.0)
    (1400, True)
    """
    from imuflow import rotation

    if not motions:
        raise ImuflowError("Give at least one motion.")
    for k, m in enumerate(motions):
        as_instance(m, Motion, f"motions[{k}]", "a simulate.Motion")
    rate = motions[0].rate
    if any(m.rate != rate for m in motions):
        raise ImuflowError(f"Expected motions of one rate, got {[m.rate for m in motions]} Hz.")
    qs, ps, accs = [], [], []
    nxt: F64 | None = None
    end_pos: F64 | None = None
    for m in motions:
        q = rotation.normalize(m.quat)
        acc = m.acc if m.acc is not None else _fd_acc(m)
        pos = m.pos
        mn = m.next_quat if m.next_quat is not None else None
        if nxt is not None and end_pos is not None:
            r = rotation.multiply(nxt, rotation.conjugate(q[0]))
            q = rotation.multiply(r, q)
            pos = rotation.rotate(r, pos - pos[0]) + end_pos
            acc = rotation.rotate(r, acc)
            mn = None if mn is None else rotation.multiply(r, mn)
        qs.append(q)
        ps.append(pos)
        accs.append(acc)
        nxt = mn if mn is not None else q[-1]
        end_pos = pos[-1]
    return Motion(np.vstack(qs), np.vstack(ps), rate, acc=np.vstack(accs), next_quat=nxt, name=name)


def _fd_acc(m: Motion) -> F64:
    s = ideal(m, gravity=0.0)  # the specific force without gravity, back in the global frame
    from imuflow import rotation

    return rotation.rotate(m.quat, s.acc)


@dataclass
class IdealSignals:
    """What a perfect IMU reads: ``gyr`` (rad/s, row k over [t_k, t_{k+1}]), ``acc`` (m/s²)
    and ``mag`` (field unit), each (N, 3) in the sensor frame."""

    gyr: F64
    acc: F64
    mag: F64


def _frame(frame: str) -> bool:
    f = str(frame).upper()
    if f not in ("ENU", "NED"):
        raise ImuflowError(f'Expected `frame` to be "ENU" or "NED", got {frame!r}.')
    return f == "NED"


def _field(field: MagneticField | None) -> MagneticField:
    """``field``, checked, or the default field."""
    if field is None:
        return MagneticField()
    return as_instance(field, MagneticField, "field", "a simulate.MagneticField")


def ideal(
    motion: Motion, *, frame: str = "ENU", gravity: float = 9.81, field: MagneticField | None = None
) -> IdealSignals:
    """The ideal signals of ``motion`` (see the module docs); ``gravity`` in m/s².

    Motions must be finite (no NaN rows: a ground truth has no missing data).

    >>> s = ideal(stationary(1.0), frame="NED", field=MagneticField(50.0, dip=0.0))
    >>> s.acc[0], s.mag[0]  # up is −z in NED; the field points north
    (array([ 0.  ,  0.  , -9.81]), array([50.,  0.,  0.]))
    """
    as_instance(motion, Motion, "motion", "a simulate.Motion")
    f = _field(field)._tuple()
    g, a, m = _core.sim_ideal(
        motion.quat, motion.pos, motion.acc, motion.next_quat, motion.rate, _frame(frame), gravity, f
    )
    return IdealSignals(g, a, m)


def simulate(
    motion: Motion,
    errors: ImuErrors | None = None,
    *,
    seed: int = 0,
    frame: str = "ENU",
    gravity: float = 9.81,
    field: MagneticField | None = None,
    name: str | None = None,
) -> Recording:
    """What an IMU with the error model ``errors`` (default: :class:`ImuErrors`, typical MEMS)
    measures along ``motion``; deterministic per ``seed``.

    Returns a :class:`~imuflow.recording.Recording` with ``gyr`` (rad/s), ``acc`` (m/s²),
    ``mag`` (field unit), ``rate`` (or ``timestamps`` when there is jitter), the true ``quat``
    and ``pos``, and in ``meta``: ``"frame"``, ``"seed"``, ``"settings"`` (``errors``),
    ``"ideal"`` (the :class:`IdealSignals`) and ``"errors"``, the truth of each term: per sensor
    ``"bias"`` (3,), ``"drift"`` (N, 3) or None, ``"scale"`` (3,), ``"misalignment"`` (3, 3) and
    ``"matrix"`` (3, 3) = I + diag(scale) + misalignment, the magnetometer's ``"hard_iron"`` and
    ``"soft_iron"``, ``"dropped"`` (N,) bool and ``"time"`` (N,) the true sample times.
    Dropped samples are NaN rows in gyr, acc and mag.

    >>> rec = simulate(stationary(10.0), seed=1)
    >>> rec.gyr.shape, rec.meta["errors"]["gyr"]["bias"].shape
    ((1000, 3), (3,))
    >>> bool(np.allclose(rec.gyr.mean(axis=0), rec.meta["errors"]["gyr"]["bias"], atol=2e-3))
    True
    """
    as_instance(motion, Motion, "motion", "a Motion (e.g. random_motion(...))")
    errors = as_instance(ImuErrors() if errors is None else errors, ImuErrors, "errors", "ImuErrors")
    flat, dist = errors._flat()
    f = _field(field)
    out = _core.sim_simulate(
        motion.quat,
        motion.pos,
        motion.acc,
        motion.next_quat,
        motion.rate,
        _frame(frame),
        gravity,
        f._tuple(),
        flat,
        dist,
        _seed(seed),
    )
    gyr, acc, mag, stamps, dropped, truth, ide = out
    terms: dict[str, Any] = {}
    for key, (bias, drift, scale, mis, mat) in zip(("gyr", "acc", "mag"), truth, strict=True):
        terms[key] = {
            "bias": bias[0],
            "drift": drift if len(drift) else None,
            "scale": scale[0],
            "misalignment": mis.reshape(3, 3),
            "matrix": mat.reshape(3, 3),
        }
    terms["mag"]["hard_iron"] = np.asarray(_vec(errors.hard_iron, "hard_iron", 3))
    terms["mag"]["soft_iron"] = np.asarray(_vec(errors.soft_iron, "soft_iron", 9)).reshape(3, 3)
    terms["dropped"] = dropped
    terms["time"] = motion.time
    meta = {
        "frame": str(frame).upper(),
        "seed": seed,
        "gravity": as_real(gravity, "gravity"),
        "field": f,
        "settings": copy.deepcopy(errors),
        "ideal": IdealSignals(*ide),
        "errors": terms,
    }
    return Recording(
        gyr=gyr,
        acc=acc,
        mag=mag,
        rate=None if stamps is not None else motion.rate,
        timestamps=stamps,
        quat=motion.quat.copy(),
        pos=motion.pos.copy(),
        name=motion.name if name is None else name,
        meta=meta,
    )


def from_motion(
    quat: ArrayLike,
    pos: ArrayLike,
    rate: float,
    errors: ImuErrors | None = None,
    *,
    acc: ArrayLike | None = None,
    next_quat: ArrayLike | None = None,
    seed: int = 0,
    frame: str = "ENU",
    gravity: float = 9.81,
    field: MagneticField | None = None,
) -> Recording:
    """The generic entry: :func:`simulate` along orientation ``quat`` (N, 4) and position
    ``pos`` (N, 3) (m; one row broadcasts) sampled at ``rate`` Hz.

    Without ``acc`` (the global linear acceleration, m/s²), it comes from second finite
    differences of ``pos``, exact for positions cubic in time; give it when it is known.
    The motion must be finite (a NaN or infinite row raises an error naming the argument);
    quaternions are normalised, a zero one raises :class:`~imuflow.errors.ZeroNormError`.

    >>> q = np.tile([1.0, 0.0, 0.0, 0.0], (100, 1))
    >>> rec = from_motion(q, [0.0, 0.0, 0.0], 100.0, ImuErrors.ideal())
    >>> rec.acc[0]
    array([0.  , 0.  , 9.81])
    """
    from imuflow import rotation

    q = as_float(quat, "quat")
    if q.ndim == 2 and q.shape[1:] == (4,):
        try:
            q = rotation.normalize(q)
        except ImuflowError as e:  # the core names its argument `q`
            raise type(e)(str(e).replace("`q`", "`quat`")) from None
    m = Motion(
        q,
        as_float(pos, "pos"),
        as_real(rate, "rate"),
        acc=None if acc is None else as_float(acc, "acc"),
        next_quat=None if next_quat is None else as_float(next_quat, "next_quat"),
    )
    return simulate(m, errors, seed=seed, frame=frame, gravity=gravity, field=field)


def _seed(seed: int) -> int:
    return as_int(seed, "seed", 0, 2**64 - 1)
