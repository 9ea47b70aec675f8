"""Orientation error metrics: the BROAD definitions and what users ask for besides.

Implements the error metrics of D. Laidig, M. Caruso, A. Cereatti, T. Seel, "BROAD — A
Benchmark for Robust Inertial Orientation Estimation", *Data* 6(7):72, 2021 (CC-BY-4.0),
doi:10.3390/data6070072. With the error quaternion in the earth frame
``e = q_est ⊗ conj(q_ref)`` (both normalised):

* total error ``2·acos(|e_w|)``,
* heading error ``2·atan(|e_z| / |e_w|)`` (the rotation about the vertical),
* inclination error ``2·acos(sqrt(e_w² + e_z²))`` (the remaining tilt),

per trial the RMSE over the valid samples (``valid`` and a finite reference), and per group the
mean of the trial RMSEs. For magnetometer-free (6D) estimates the heading is arbitrary, so one
constant heading offset per trial is removed first (:func:`remove_heading_offset`); it changes
neither the inclination error nor anything but the vertical axis.

Units: per-sample errors are radians unless ``degrees=True``; the trial summaries
(:func:`broad_errors`) are in **degrees**, as the benchmark reports them.

Missing data: a NaN row in the reference gives NaN errors on that row, and those rows are not
scored. A non-finite *estimate* on a scored row makes the RMSE NaN — a filter that fails is
never silently rewarded by skipping the samples it failed on.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imuflow import rotation as rot
from imuflow._arrays import F64, as_float, as_rows, as_sequence
from imuflow.errors import DTypeError, ImuflowError, NonFiniteError, ShapeError, ZeroNormError

__all__ = [
    "STATISTICS",
    "BroadErrors",
    "ErrorSeries",
    "ScoredErrors",
    "broad_errors",
    "check_statistic",
    "error_quat",
    "error_series",
    "euler_errors",
    "group_means",
    "heading_error",
    "heading_offset",
    "inclination_error",
    "percentiles",
    "remove_heading_offset",
    "rmse",
    "scored_errors",
    "statistic",
    "total_error",
]


def _pair(q_est: ArrayLike, q_ref: ArrayLike) -> tuple[F64, F64]:
    a, _ = as_rows(q_est, "q_est", (4,))
    b, _ = as_rows(q_ref, "q_ref", (4,))
    if len(a) != len(b) and len(a) != 1 and len(b) != 1:
        raise ShapeError(
            f"Expected `q_est` ({len(a)} rows) and `q_ref` ({len(b)} rows) to have equal length."
        )
    # One row broadcasts, to an empty series too (every later step then sees equal lengths).
    if len(a) == 1 and len(b) != 1:
        a = np.repeat(a, len(b), axis=0)
    elif len(b) == 1 and len(a) != 1:
        b = np.repeat(b, len(a), axis=0)
    return a, b


def _checked(q_est: ArrayLike, q_ref: ArrayLike) -> tuple[F64, F64]:
    """The pair, with infinite values and zero-norm rows reported under their own names."""
    a, b = _pair(q_est, q_ref)
    for name, x in (("q_est", a), ("q_ref", b)):
        if np.isinf(x).any():
            raise NonFiniteError(
                f"Expected `{name}` to be finite (NaN marks missing data), got an infinite value in "
                f"row {int(np.argmax(np.isinf(x).any(axis=1)))}."
            )
        zero = ~np.any(x != 0, axis=1)
        if zero.any():
            raise ZeroNormError(
                f"Expected `{name}` to have non-zero norm, got zero norm in row {int(np.argmax(zero))}."
            )
    return a, b


def _unit(q: F64) -> F64:
    # Scaled by the largest component first, so that 1e300 (or 1e-300) components normalise.
    with np.errstate(invalid="ignore", divide="ignore"):
        m = np.max(np.abs(q), axis=1, keepdims=True) if len(q) else np.ones((0, 1))
        m[m == 0] = np.nan  # zero norm: no orientation
        s = q / m
        n = np.sqrt(np.einsum("ij,ij->i", s, s))[:, None]
    return np.asarray(s / n, dtype=np.float64)


def error_quat(q_est: ArrayLike, q_ref: ArrayLike) -> F64:
    """The error in the earth frame, ``e = q_est ⊗ conj(q_ref)``, normalised, ``(N, 4)``.

    The inputs need not be unit quaternions: both are normalised (with a scaled norm, so any
    finite scale works). NaN rows give NaN rows; zero-norm rows are a
    :class:`~imuflow.errors.ZeroNormError`. One quaternion broadcasts against many.

    >>> error_quat([1, 0, 0, 0], rot.from_rotvec([0, 0, 0.2])).round(4) + 0.0
    array([[ 0.995 ,  0.    ,  0.    , -0.0998]])
    """
    a, b = _checked(q_est, q_ref)
    # Normalised first: the product of two 1e300-scaled quaternions would overflow.
    return _unit(rot.multiply(_unit(a), rot.conjugate(_unit(b))).reshape(-1, 4))


def _deg(x: F64, degrees: bool) -> F64:
    return np.degrees(x) if degrees else x


def total_error(q_est: ArrayLike, q_ref: ArrayLike, degrees: bool = False) -> F64:
    """Total error ``2·acos(|e_w|)`` per sample, in [0, π] (rad; degrees with ``degrees=True``).

    >>> total_error([1, 0, 0, 0], rot.from_rotvec([0.3, 0, 0])).round(6)
    array([0.3])
    """
    e = error_quat(q_est, q_ref)
    return _deg(2 * np.arccos(np.clip(np.abs(e[:, 0]), 0.0, 1.0)), degrees)


def heading_error(q_est: ArrayLike, q_ref: ArrayLike, degrees: bool = False) -> F64:
    """Heading error ``2·atan(|e_z| / |e_w|)`` per sample: the rotation about the vertical, in [0, π].

    >>> heading_error([1, 0, 0, 0], rot.from_rotvec([0, 0, 0.3])).round(6)
    array([0.3])
    """
    e = error_quat(q_est, q_ref)
    return _deg(2 * np.arctan2(np.abs(e[:, 3]), np.abs(e[:, 0])), degrees)


def inclination_error(q_est: ArrayLike, q_ref: ArrayLike, degrees: bool = False) -> F64:
    """Inclination error ``2·acos(sqrt(e_w² + e_z²))`` per sample: the tilt part, in [0, π].

    >>> inclination_error([1, 0, 0, 0], rot.from_rotvec([0, 0.3, 0])).round(6)
    array([0.3])
    """
    e = error_quat(q_est, q_ref)
    return _deg(2 * np.arccos(np.clip(np.sqrt(e[:, 0] ** 2 + e[:, 3] ** 2), 0.0, 1.0)), degrees)


@dataclass(frozen=True)
class ErrorSeries:
    """Total, heading and inclination error over time, ``(N,)`` each (rad or degrees)."""

    total: F64
    heading: F64
    inclination: F64
    degrees: bool


def error_series(q_est: ArrayLike, q_ref: ArrayLike, degrees: bool = False) -> ErrorSeries:
    """All three BROAD errors per sample from one error-quaternion computation.

    >>> s = error_series([1, 0, 0, 0], rot.from_rotvec([0, 0, 0.3]), degrees=True)
    >>> s.total.round(3), s.heading.round(3), s.inclination.round(3)
    (array([17.189]), array([17.189]), array([0.]))
    """
    e = error_quat(q_est, q_ref)
    w, z = np.abs(e[:, 0]), np.abs(e[:, 3])
    total = 2 * np.arccos(np.clip(w, 0.0, 1.0))
    heading = 2 * np.arctan2(z, w)
    incl = 2 * np.arccos(np.clip(np.sqrt(w**2 + z**2), 0.0, 1.0))
    return ErrorSeries(_deg(total, degrees), _deg(heading, degrees), _deg(incl, degrees), degrees)


def _mask(n: int, valid: ArrayLike | None, q_ref: F64 | None = None) -> NDArray[np.bool_]:
    if valid is None:
        m = np.ones(n, dtype=bool)
    else:
        m = np.asarray(valid)
        if m.dtype != bool:
            raise DTypeError(f"Expected `valid` to be a boolean mask, got dtype {m.dtype}.")
        if m.shape != (n,):
            raise ShapeError(f"Expected `valid` to have shape ({n},), got {m.shape}.")
        m = m.copy()
    if q_ref is not None and len(q_ref) == n:
        m &= np.isfinite(q_ref).all(axis=1)
    return m


def heading_offset(q_est: ArrayLike, q_ref: ArrayLike, valid: ArrayLike | None = None) -> float:
    """The constant heading offset (rad, in (−π, π]) of ``q_est`` relative to ``q_ref``.

    The circular mean, over the valid samples with finite estimate and reference, of the signed
    heading error ``2·atan2(e_z, e_w)`` (with ``e_w ≥ 0``); rotating ``q_est`` about the
    vertical by minus this angle is what :func:`remove_heading_offset` does. NaN when no sample
    is usable.

    >>> q_ref = rot.from_rotvec([[0.1, 0.2, 0.0], [0.0, 0.3, 1.0]])
    >>> q_est = rot.multiply(rot.from_rotvec([0, 0, 0.5]), q_ref)  # 0.5 rad about global z
    >>> round(heading_offset(q_est, q_ref), 6)
    0.5
    """
    e = error_quat(q_est, q_ref)
    m = _mask(len(e), valid) & np.isfinite(e).all(axis=1)
    if not m.any():
        return float("nan")
    e = e[m] * np.where(e[m, :1] < 0, -1.0, 1.0)
    ang = 2 * np.arctan2(e[:, 3], e[:, 0])
    return float(np.arctan2(np.sin(ang).mean(), np.cos(ang).mean()))


def remove_heading_offset(
    q_est: ArrayLike, q_ref: ArrayLike, valid: ArrayLike | None = None
) -> tuple[F64, float]:
    """``q_est`` with its constant heading offset removed, and the offset (rad).

    Returns ``(rz(−δ) ⊗ q_est, δ)`` with ``δ = heading_offset(q_est, q_ref, valid)``, the BROAD
    treatment of magnetometer-free (6D) estimates. If ``δ`` is NaN ``q_est`` is returned as is.

    >>> q_ref = rot.from_rotvec([[0.1, 0.2, 0.0], [0.0, 0.3, 1.0]])
    >>> q_est = rot.multiply(rot.from_rotvec([0, 0, -2.0]), q_ref)
    >>> q, d = remove_heading_offset(q_est, q_ref)
    >>> round(d, 6), float(total_error(q, q_ref).max()) < 1e-12
    (-2.0, True)
    """
    a, _ = as_rows(q_est, "q_est", (4,))
    d = heading_offset(a, q_ref, valid)
    if not np.isfinite(d):
        return a, d
    rz = np.array([np.cos(-d / 2), 0.0, 0.0, np.sin(-d / 2)])
    return _unit(rot.multiply(rz, _unit(a)).reshape(-1, 4)), d


def rmse(err: ArrayLike, valid: ArrayLike | None = None) -> float:
    """Root mean square of ``err`` over ``valid`` samples, skipping NaN (BROAD's ``nanmean``).

    NaN when no finite sample is left.

    >>> rmse([3.0, 4.0, np.nan])
    3.5355339059327378
    >>> rmse([3.0, 4.0, 100.0], valid=[True, True, False])
    3.5355339059327378
    """
    x = as_float(err, "err")
    if x.ndim != 1:
        raise ShapeError(f"Expected `err` to have shape (N,), got {x.shape}.")
    m = _mask(len(x), None if valid is None else np.asarray(valid, dtype=bool))
    x = x[m]
    x = x[np.isfinite(x)]
    if not len(x):
        return float("nan")
    scale = float(np.max(np.abs(x)))  # scaled, so errors near 1e300 do not overflow when squared
    return scale * float(np.sqrt(np.mean((x / scale) ** 2))) if scale > 0 else 0.0


@dataclass(frozen=True)
class BroadErrors:
    """One trial's BROAD summary, all in **degrees**.

    Attributes
    ----------
    total, heading, inclination : float
        RMSE of the three errors over the scored samples (NaN if the estimate is not finite there).
    heading_offset : float or None
        The constant heading offset removed (6D), degrees; ``None`` when none was removed.
    samples : int
        Number of scored samples (valid mask and finite reference).
    """

    total: float
    heading: float
    inclination: float
    heading_offset: float | None
    samples: int

    def as_dict(self) -> dict[str, Any]:
        """The fields as a plain dict (e.g. for a table row)."""
        return asdict(self)


@dataclass(frozen=True)
class ScoredErrors:
    """One trial's per-sample errors on its scored samples only, in **degrees**.

    Attributes
    ----------
    total, heading, inclination : (M,) float64
        The three errors on the ``M`` scored samples (all NaN when the estimate is not finite on
        one of them, so that no statistic rewards a filter for the samples it failed on).
    heading_offset : float or None
        The constant heading offset removed (6D), degrees; ``None`` when none was removed.
    """

    total: F64
    heading: F64
    inclination: F64
    heading_offset: float | None

    @property
    def samples(self) -> int:
        """Number of scored samples."""
        return len(self.total)


def scored_errors(
    q_est: ArrayLike,
    q_ref: ArrayLike,
    valid: ArrayLike | None = None,
    *,
    remove_heading: bool = False,
) -> ScoredErrors:
    """BROAD's per-sample errors (degrees) on the scored samples, 6D heading offset removed if asked.

    Scored samples are those where ``valid`` is true and ``q_ref`` is finite; with
    ``remove_heading=True`` the constant heading offset is estimated over them and removed
    first. Summarise the result with :func:`statistic`; :func:`broad_errors` is the RMSE of it.

    >>> q_ref = rot.from_rotvec(np.tile([0.0, 0.0, 0.3], (4, 1)))
    >>> q_est = rot.multiply(rot.from_rotvec([0, 0, 0.5]), q_ref)  # a constant heading offset
    >>> s = scored_errors(q_est, q_ref, [True, True, True, False], remove_heading=True)
    >>> s.samples, round(s.heading_offset, 4), float(s.total.max()) < 1e-6
    (3, 28.6479, True)
    """
    a, b = _pair(q_est, q_ref)
    n = max(len(a), len(b))
    # a reference finite everywhere (evaluate passes the scored rows) needs no per-row check,
    # which costs more than the error maths on long trials
    m = _mask(n, valid, None if np.isfinite(b).all() else b)
    if len(a) != n or len(b) != n:  # one quaternion against many
        a, b = np.broadcast_to(a, (n, 4)), np.broadcast_to(b, (n, 4))
    if not m.all():  # (evaluate passes the scored rows only: no copy then)
        a, b = a[m], b[m]
    off: float | None = None
    if remove_heading:
        a, d = remove_heading_offset(a, b)
        off = float(np.degrees(d))
    if not np.isfinite(a).all():
        nan = np.full(len(a), np.nan)
        return ScoredErrors(nan, nan, nan, off)
    s = error_series(a, b, degrees=True)
    return ScoredErrors(s.total, s.heading, s.inclination, off)


#: The summaries :func:`statistic` computes: root mean square, mean, maximum, percentile ``p<q>``.
STATISTICS = ("rmse", "mean", "max", "p<q>")


def check_statistic(stat: str) -> str:
    """``stat`` if :func:`statistic` knows it, else a clear error.

    >>> check_statistic("p95")
    'p95'
    """
    if not isinstance(stat, str):
        raise DTypeError(f"Expected `stat` to be a string, got {type(stat).__name__}.")
    if stat in ("rmse", "mean", "max"):
        return stat
    if stat.startswith("p"):
        try:
            q = float(stat[1:])
        except ValueError:
            q = float("nan")
        if 0.0 <= q <= 100.0:
            return stat
    raise ImuflowError(f"Expected `stat` to be 'rmse', 'mean', 'max' or 'p<0-100>', got {stat!r:.60}.")


def statistic(err: ArrayLike, stat: str = "rmse") -> float:
    """One summary of an error distribution: ``"rmse"``, ``"mean"``, ``"max"`` or ``"p<q>"``.

    Over every sample given: a NaN error makes the summary NaN (unlike :func:`rmse`, which skips
    NaN as BROAD's ``nanmean`` does); NaN when there is no sample. Units are those of ``err``.

    >>> statistic([3.0, 4.0]), statistic([3.0, 4.0], "max"), statistic(np.arange(101.0), "p95")
    (3.5355339059327378, 4.0, 95.0)
    """
    x = as_float(err, "err")
    if x.ndim != 1:
        raise ShapeError(f"Expected `err` to have shape (N,), got {x.shape}.")
    check_statistic(stat)
    if not len(x):
        return float("nan")
    if stat == "rmse":
        return float(np.sqrt(np.mean(x**2)))
    if stat == "mean":
        return float(np.mean(x))
    if stat == "max":
        return float(np.max(x))
    return float(np.percentile(x, float(stat[1:])))


def broad_errors(
    q_est: ArrayLike,
    q_ref: ArrayLike,
    valid: ArrayLike | None = None,
    *,
    remove_heading: bool = False,
) -> BroadErrors:
    """Total, heading and inclination RMSE (degrees) of one trial, as BROAD defines them.

    Scored samples are those where ``valid`` (e.g. ``Recording.valid``, BROAD's ``movement``) is
    true and ``q_ref`` is finite. With ``remove_heading=True`` (for 6D estimates) the constant
    heading offset is removed first, estimated over the same samples (:func:`scored_errors`).

    >>> q_ref = rot.from_rotvec(np.tile([0.0, 0.0, 0.3], (4, 1)))
    >>> tilt = rot.from_rotvec([np.radians(1.0), 0, 0])   # a constant 1° tilt error
    >>> r = broad_errors(rot.multiply(tilt, q_ref), q_ref)
    >>> round(r.total, 9), round(r.heading, 9), round(r.inclination, 9), r.samples
    (1.0, 0.0, 1.0, 4)
    """
    s = scored_errors(q_est, q_ref, valid, remove_heading=remove_heading)
    return BroadErrors(
        statistic(s.total), statistic(s.heading), statistic(s.inclination), s.heading_offset, s.samples
    )


def percentiles(
    err: ArrayLike, q: Sequence[float] = (50.0, 90.0, 95.0, 99.0), valid: ArrayLike | None = None
) -> dict[float, float]:
    """The error distribution: percentiles ``q`` (0–100) of ``err`` over valid finite samples.

    Units are those of ``err``. NaN for every percentile when no sample is left.

    >>> percentiles(np.arange(101.0), q=(50, 90))
    {50.0: 50.0, 90.0: 90.0}
    """
    x = as_float(err, "err")
    if x.ndim != 1:
        raise ShapeError(f"Expected `err` to have shape (N,), got {x.shape}.")
    qs = [float(v) for v in q]
    if any(not 0.0 <= v <= 100.0 for v in qs):
        raise ImuflowError(f"Expected `q` to be percentiles in [0, 100], got {qs}.")
    m = _mask(len(x), None if valid is None else np.asarray(valid, dtype=bool))
    x = x[m]
    x = x[np.isfinite(x)]
    if not len(x):
        return dict.fromkeys(qs, float("nan"))
    vals = np.percentile(x, qs)
    return {k: float(v) for k, v in zip(qs, vals, strict=True)}


def euler_errors(
    q_est: ArrayLike,
    q_ref: ArrayLike,
    seq: str = "ZYX",
    degrees: bool = False,
    suppress_warnings: bool = True,
) -> F64:
    """Difference of Euler angles ``angles(q_est) − angles(q_ref)``, wrapped to (−π, π], ``(N, 3)``.

    ``seq`` as in :func:`imuflow.rotation.to_euler` (upper case intrinsic, lower case extrinsic);
    the columns follow the sequence's axes, e.g. ``"ZYX"`` gives (yaw, pitch, roll) errors. Near
    gimbal lock the individual angles are ill-defined and so are their errors (warnings are
    suppressed by default). NaN rows stay NaN.

    >>> q_ref = rot.from_euler("ZYX", [10.0, 20.0, 30.0], degrees=True)
    >>> q_est = rot.from_euler("ZYX", [12.0, 20.0, 29.0], degrees=True)
    >>> euler_errors(q_est, q_ref, "ZYX", degrees=True).round(6) + 0.0
    array([[ 2.,  0., -1.]])
    """
    a, b = _checked(q_est, q_ref)
    ea = rot.to_euler(a, seq, suppress_warnings=suppress_warnings).reshape(-1, 3)
    eb = rot.to_euler(b, seq, suppress_warnings=suppress_warnings).reshape(-1, 3)
    d = np.angle(np.exp(1j * (ea - eb)))
    return _deg(np.asarray(d, dtype=np.float64), degrees)


def group_means(
    values: Mapping[str, float], groups: Mapping[str, Iterable[str]], order: Sequence[str] | None = None
) -> dict[str, float]:
    """The mean of per-trial values within each group (BROAD's group averages).

    ``values`` maps trial → value (e.g. total RMSE in degrees), ``groups`` maps trial → the
    groups it belongs to. Groups without any trial in ``values`` are left out; a NaN trial value
    makes its groups' means NaN. ``order`` (e.g. ``BroadDataset.group_names``) fixes the order.

    >>> group_means({"t1": 1.0, "t2": 3.0}, {"t1": ["all", "a"], "t2": ["all"]})
    {'all': 2.0, 'a': 1.0}
    """
    if order is not None:
        order = as_sequence(order, "order", "a sequence of group names")
    members: dict[str, list[float]] = {}
    for trial, v in values.items():
        for g in groups.get(trial, ()):
            members.setdefault(g, []).append(float(v))
    names = [g for g in order if g in members] if order is not None else list(members)
    if order is not None:
        names += [g for g in members if g not in names]
    return {g: float(np.mean(members[g])) for g in names}
