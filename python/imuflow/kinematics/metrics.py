"""Task metrics: repetitions, range of motion, path length, movement time, reach, SPARC and
LDLJ — a face over the core's ``kinematics::metrics``."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from imuflow import _core
from imuflow._arrays import F64, as_float, as_instance, as_real, as_rows, as_scalars, as_sequence
from imuflow.errors import ImuflowError, ShapeError
from imuflow.kinematics.angles import ArmKinematics, JointAngles, arm_kinematics  # noqa: F401  (arm_kinematics: examples)
from imuflow.kinematics.simulation import simulate_arm  # noqa: F401  (docstring examples)


@dataclass(frozen=True)
class Repetition:
    """Sample indices of one repetition: ``start`` (minimum), ``peak``, ``end`` (minimum)."""

    start: int
    peak: int
    end: int

    @property
    def rows(self) -> slice:
        """The repetition's rows, ``start`` to ``end`` inclusive."""
        return slice(self.start, self.end + 1)


def repetitions(x: ArrayLike, *, prominence: float) -> list[Repetition]:
    """Repetitions of a signal (a joint angle, the hand's distance) by hysteresis: a peak
    counts once ``x`` has risen ``prominence`` (same unit) above the minimum before it and
    fallen ``prominence`` below it; each runs from the minimum before its peak to the one after.

    >>> x = np.sin(np.linspace(0, 6 * np.pi, 600) - np.pi / 2)
    >>> [(r.start, r.peak, r.end) for r in repetitions(x, prominence=1.0)]
    [(0, 100, 200), (200, 299, 399), (399, 499, 599)]
    """
    a, _ = as_scalars(x, "x")
    return [Repetition(*r) for r in _core.kin_repetitions(a, as_real(prominence, "prominence"))]


@dataclass
class RangeOfMotion:
    """Per angle (columns): ``minimum``, ``maximum`` and ``range`` = max − min, in the input's
    unit; ``(k,)`` over all rows, or ``(R, k)`` per repetition."""

    minimum: F64
    maximum: F64

    @property
    def range(self) -> F64:
        return self.maximum - self.minimum


def range_of_motion(
    angles: JointAngles | ArrayLike, reps: Sequence[Repetition] | None = None, *, include_gimbal: bool = False
) -> RangeOfMotion:
    """Range of motion of each angle, over all rows or per repetition, ignoring missing rows
    and (for :class:`JointAngles`, unless ``include_gimbal``) gimbal-flagged rows, whose first
    and third angles are undefined.

    >>> rom = range_of_motion(np.array([[0.0, 1.0], [0.5, -1.0], [0.2, 0.0]]))
    >>> rom.range
    array([0.5, 2. ])
    """
    if isinstance(angles, JointAngles):
        a = angles.angles.copy()
        if not include_gimbal:
            a[angles.gimbal, 0] = np.nan
            a[angles.gimbal, 2] = np.nan
    else:
        a = as_float(angles, "angles")
        if a.ndim not in (1, 2):
            raise ShapeError(f"Expected `angles` to have shape (N,) or (N, k), got {a.shape}.")
        a = a[:, None] if a.ndim == 1 else a.copy()
    if reps is not None:
        reps = [
            as_instance(r, Repetition, "reps", "a sequence of kinematics.Repetition")
            for r in as_sequence(reps, "reps", "a sequence of Repetitions")
        ]
    parts = [a] if reps is None else [a[r.rows] for r in reps]
    lo = np.array([_nan_reduce(np.nanmin, p) for p in parts]).reshape(len(parts), a.shape[1])
    hi = np.array([_nan_reduce(np.nanmax, p) for p in parts]).reshape(len(parts), a.shape[1])
    if reps is None:
        return RangeOfMotion(lo[0], hi[0])
    return RangeOfMotion(lo, hi)


def _nan_reduce(f: Any, a: F64) -> F64:
    out = np.full(a.shape[1], np.nan)
    ok = np.isfinite(a).any(axis=0)
    if ok.any():
        out[ok] = f(a[:, ok], axis=0)
    return out


def path_length(pos: ArrayLike) -> float:
    """Length (m) of a path of positions ``(N, 3)``; missing rows break it (gaps not bridged).

    >>> path_length([[0, 0, 0], [3, 4, 0], [3, 4, 1]])
    6.0
    """
    p, _ = as_rows(pos, "pos", (3,))
    return float(_core.kin_path_length(p))


def _speed(pos: F64, rate: float) -> F64:
    return np.asarray(np.linalg.norm(np.gradient(pos, 1.0 / rate, axis=0), axis=1), dtype=np.float64)


def movement_time(speed: ArrayLike, rate: float, *, fraction: float = 0.05) -> float:
    """Duration (s) from the first to the last sample at which ``speed`` reaches ``fraction``
    of its peak (onset/offset at 5 % of peak speed, a common clinical choice); NaN when
    there is no sample.

    >>> t = np.linspace(0, 1, 101)
    >>> round(movement_time(np.sin(np.pi * t) ** 2, 100.0), 2)
    0.84
    """
    s, _ = as_scalars(speed, "speed")
    b = _core.kin_movement_bounds(s, as_real(fraction, "fraction"))
    r = as_real(rate, "rate")
    if not (np.isfinite(r) and r > 0):
        raise ImuflowError(f"Invalid `rate`: expected a positive number of Hz, got {r}.")
    return float("nan") if b is None else (b[1] - b[0]) / r


def reach_extent(pos: ArrayLike, reference: ArrayLike = (0.0, 0.0, 0.0)) -> float:
    """The largest distance (m) of ``pos`` ``(N, 3)`` from ``reference`` (missing rows ignored).

    >>> reach_extent([[0.3, 0.0, 0.4], [0.0, 0.1, 0.0]])
    0.5
    """
    p, _ = as_rows(pos, "pos", (3,))
    ref, _ = as_rows(reference, "reference", (3,))
    if len(ref) != 1:
        raise ShapeError(f"Expected `reference` to have shape (3,), got {np.shape(reference)}.")
    return float(_core.kin_reach_extent(p, ref))


def sparc(speed: ArrayLike, rate: float, *, max_frequency: float = 10.0, threshold: float = 0.05) -> float:
    """Spectral arc length of a speed profile (Balasubramanian et al., J. NeuroEng. Rehabil.
    12:112, 2015; adaptive cut-off below ``max_frequency`` Hz at magnitude ``threshold``).
    0 is perfectly smooth; a minimum-jerk profile scores −1.4 to −1.6 (the padding's resolution).

    >>> t = np.linspace(0, 1, 101)
    >>> round(sparc(30 * t**2 * (1 - t) ** 2, 100.0), 2)
    -1.41
    """
    s, _ = as_scalars(speed, "speed")
    return float(
        _core.kin_sparc(
            s, as_real(rate, "rate"), as_real(max_frequency, "max_frequency"), as_real(threshold, "threshold")
        )
    )


def ldlj(velocity: ArrayLike, rate: float) -> float:
    """Log dimensionless jerk (Hogan & Sternad, J. Mot. Behav. 41(6), 2009) of a velocity
    profile ``(N, 3)`` or a speed ``(N,)``: ``−ln(T³/v_peak² ∫‖d²v/dt²‖² dt)``; closer to 0
    is smoother. A velocity without jerk (all zero, or constant) has no finite value and raises
    :class:`~imuflow.errors.ImuflowError` naming ``velocity``.

    >>> t = np.linspace(0, 1, 101)
    >>> round(ldlj(30 * t**2 * (1 - t) ** 2, 100.0), 2)
    -5.3
    """
    v = as_float(velocity, "velocity")
    if v.ndim == 1:
        v = np.column_stack([v, np.zeros_like(v), np.zeros_like(v)])
    v, _ = as_rows(v, "velocity", (3,))
    return float(_core.kin_ldlj(v, as_real(rate, "rate")))


@dataclass
class TaskMetrics:
    """Metrics per repetition of a task (arrays of length R, one per repetition).

    ``repetitions``; ``movement_time`` (s); ``path_length`` (m, of the hand in the trunk frame);
    ``reach_extent`` (m, the hand's largest distance from the shoulder); ``sparc`` and ``ldlj``
    of the hand's speed; ``rom``: per joint a :class:`RangeOfMotion` per repetition (rad).
    """

    repetitions: list[Repetition]
    movement_time: F64
    path_length: F64
    reach_extent: F64
    sparc: F64
    ldlj: F64
    rom: dict[str, RangeOfMotion]


def task_metrics(
    kin: ArmKinematics,
    rate: float,
    *,
    signal: ArrayLike | None = None,
    prominence: float = 0.05,
) -> TaskMetrics:
    """Repetitions and their metrics. Repetitions are segmented on ``signal`` (default: the
    hand's distance from the shoulder, m, with ``prominence`` in the same unit); each one's
    hand metrics come from the trunk-frame hand position (the seed's trunk reference, as in the
    nine-hole peg test).

    >>> sim = simulate_arm("reach", repetitions=1, seed=0)
    >>> kin = arm_kinematics(sim.segments, sim.model)
    >>> m = task_metrics(kin, sim.rate)
    >>> len(m.repetitions), bool(np.all(m.reach_extent > 0.5))
    (3, True)
    """
    as_instance(kin, ArmKinematics, "kin", "a kinematics.ArmKinematics")
    rate = _core.check_rate(as_real(rate, "rate"))
    hand = kin.positions.hand_trunk
    x = np.linalg.norm(kin.positions.hand, axis=1) if signal is None else as_scalars(signal, "signal")[0]
    if len(x) != len(hand):
        raise ShapeError(f"Expected `signal` to have one value per row ({len(hand)}), got {len(x)}.")
    reps = repetitions(x, prominence=prominence)
    speed = _speed(hand, rate)
    if np.isinf(speed).any():
        raise ImuflowError(f"Invalid `rate`: {rate:g} Hz makes the hand's speed overflow.")
    mt, pl, ext, sp, lj = [], [], [], [], []
    for r in reps:
        rows = r.rows
        s = speed[rows]
        mt.append(movement_time(s, rate))
        pl.append(path_length(hand[rows]))
        ext.append(reach_extent(kin.positions.hand[rows]))
        ok = bool(np.isfinite(s).all() and len(s) > 2)
        sp.append(sparc(s, rate) if ok else np.nan)
        vel = np.gradient(hand[rows], 1.0 / rate, axis=0)
        lj.append(ldlj(vel, rate) if ok else np.nan)
    rom = {"shoulder": range_of_motion(kin.shoulder, reps), "elbow": range_of_motion(kin.elbow, reps)}
    if kin.wrist is not None:
        rom["wrist"] = range_of_motion(kin.wrist, reps)
    return TaskMetrics(reps, np.array(mt), np.array(pl), np.array(ext), np.array(sp), np.array(lj), rom)
