"""Benchmarking orientation filters against ground truth: evaluation, parameter search, peers.

Implements the evaluation protocol of D. Laidig, M. Caruso, A. Cereatti, T. Seel, "BROAD — A
Benchmark for Robust Inertial Orientation Estimation", *Data* 6(7):72, 2021 (CC-BY-4.0),
doi:10.3390/data6070072: every filter runs on every trial, the total/heading/inclination RMSE
(degrees, :mod:`imuflow.metrics`) is computed over the scored samples, per-trial RMSEs are
averaged within groups, and a parameter setting is chosen as the one that minimises the mean
total RMSE over all trials ("same parameters for all trials", the benchmark's TAGP), next to the
per-trial optimum.

What can be evaluated (:func:`evaluate`'s ``filters``):

* an object with ``run(gyr, acc, mag=None, *, rate=None)`` returning something with ``.quat``
  (imuflow's filters; the peer adapters below); imuflow filters go through
  ``imuflow.filters.run_many`` when it exists;
* a plain callable ``estimate(gyr, acc, mag, rate) -> quat`` (``(N, 4)``, scalar first,
  sensor → ENU earth frame);
* a factory with a parameter grid: ``(cls_or_factory, {"tau_acc": [...], ...})`` or a class with
  ``grid=``; the factory is called as ``factory(**params)`` for every combination;
* a name: ``"vqf"``, ``"vqf-offline"``, ``"vqf-basic"``, ``"imufusion"``, ``"ahrs-madgwick"``,
  ``"ahrs-mahony"`` (peers, when installed) or imuflow's ``"complementary"``, ``"madgwick"``,
  ``"mahony"``, ``"kalman"``, ``"gyro"``; append ``":6d"`` to run without magnetometer.

Magnetometer-free (6D) runs (``mag=False``) get ``mag=None`` and have their constant heading
offset removed per trial before scoring, as the benchmark prescribes.

Parallelism: work units are (parameter setting × trial). imuflow's Rust filters go through
``imuflow.filters.run_many`` (one call per setting, parallel across trials on imuflow's thread
pool, sized to ``workers`` for the call); other filters that declare ``releases_gil = True`` run
on threads; Python callables and peers that hold the GIL run in forked worker processes that
inherit the decoded recordings (no pickling of arrays); ``workers=1`` runs everything in the
calling thread.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import multiprocessing as mp
import os
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from imuflow import metrics as me
from imuflow._arrays import F64, as_rows
from imuflow.errors import ImuflowError
from imuflow.recording import Recording

__all__ = [
    "AhrsAdapter",
    "Best",
    "FilterSpec",
    "ImufusionAdapter",
    "PeerResult",
    "Results",
    "SearchResult",
    "VQFAdapter",
    "available_filters",
    "evaluate",
    "expand",
    "main",
    "optimise",
    "resolve",
]

METRICS = ("total", "heading", "inclination")


class EvaluationError(ImuflowError):
    """A filter that failed or returned something that is not an orientation time series."""


# --------------------------------------------------------------------------------------------
# peer adapters
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PeerResult:
    """The output of a peer adapter: ``quat`` ``(N, 4)``, scalar first, sensor → ENU."""

    quat: F64


def _rate(rate: float | None) -> float:
    if rate is None or not rate > 0:
        raise ValueError(f"Expected `rate` to be a positive number of Hz, got {rate}.")
    return float(rate)


def _rz90(q: F64) -> F64:
    """``rz(90°) ⊗ q``: NWU earth frame → ENU."""
    from imuflow import rotation as rot

    s = math.sqrt(0.5)
    return np.asarray(rot.multiply([s, 0.0, 0.0, s], q), dtype=np.float64)


class VQFAdapter:
    """The ``vqf`` package (D. Laidig, T. Seel, "VQF", *Information Fusion* 91, 2023).

    ``variant`` is ``"VQF"`` (C++), ``"BasicVQF"``, ``"PyVQF"`` (pure Python, slow) or
    ``"offline"`` (``offlineVQF``); ``params`` are vqf's own names (``tauAcc``, ``tauMag``,
    ``motionBiasEstEnabled``, ...). VQF's earth frame is ENU already. With ``mag=False`` (or no
    magnetometer given to :meth:`run`) the 6D quaternion is returned.

    >>> import numpy as np
    >>> f = VQFAdapter(tauAcc=2.0)  # doctest: +SKIP
    >>> f.run(np.zeros((10, 3)), np.tile([0, 0, 9.81], (10, 1)), rate=100.0).quat[-1]  # doctest: +SKIP
    array([1., 0., 0., 0.])
    """

    releases_gil = False

    def __init__(self, variant: str = "VQF", *, mag: bool = True, **params: Any) -> None:
        import vqf  # noqa: F401  (fail early when vqf is missing)

        if variant not in ("VQF", "BasicVQF", "PyVQF", "offline"):
            raise ValueError(f"Expected `variant` to be VQF, BasicVQF, PyVQF or offline, got {variant!r}.")
        self.variant = variant
        self.uses_mag = mag
        self.params = params

    def run(
        self, gyr: ArrayLike, acc: ArrayLike, mag: ArrayLike | None = None, *, rate: float | None = None
    ) -> PeerResult:
        """Runs VQF on a whole recording (arrays ``(N, 3)``, rad/s, m/s², any magnetic unit)."""
        import vqf

        ts = 1.0 / _rate(rate)
        g = np.ascontiguousarray(gyr, dtype=np.float64)
        a = np.ascontiguousarray(acc, dtype=np.float64)
        m = None if (mag is None or not self.uses_mag) else np.ascontiguousarray(mag, dtype=np.float64)
        if self.variant == "offline":
            out = vqf.offlineVQF(g, a, m, ts, self.params or None)
        else:
            cls = getattr(vqf, self.variant)
            f = cls(ts, **self.params)
            out = f.updateBatch(g, a, m) if m is not None else f.updateBatch(g, a)
        q = out["quat9D"] if m is not None else out["quat6D"]
        return PeerResult(np.asarray(q, dtype=np.float64))


class ImufusionAdapter:
    """x-io's Fusion AHRS through ``imufusion`` (S. Madgwick), ENU convention.

    ``params`` are :class:`imufusion.AhrsSettings` attributes (``gain``, ``gyroscope_range``
    in °/s, ``acceleration_rejection`` and ``magnetic_rejection`` in degrees,
    ``rejection_timeout`` in samples). Gyroscope input is converted to °/s and the accelerometer
    to g. The update loop runs per sample in Python (about 1.5 µs each).

    >>> f = ImufusionAdapter(gain=0.5)  # doctest: +SKIP
    """

    releases_gil = False

    def __init__(self, *, mag: bool = True, **params: Any) -> None:
        import imufusion  # noqa: F401  (fail early when imufusion is missing)

        self.uses_mag = mag
        self.params = params

    def run(
        self, gyr: ArrayLike, acc: ArrayLike, mag: ArrayLike | None = None, *, rate: float | None = None
    ) -> PeerResult:
        """Runs the Fusion AHRS sample by sample."""
        import imufusion as fu

        r = _rate(rate)
        s = fu.AhrsSettings()
        # constructor keywords are ignored by imufusion 1.3 (checked): set attributes instead
        s.convention = fu.CONVENTION_ENU
        s.sample_rate = r
        for k, v in self.params.items():
            if not hasattr(s, k):
                raise ValueError(f"Unknown imufusion setting {k!r}.")
            setattr(s, k, v)
        ahrs = fu.Ahrs()
        ahrs.set_settings(s)
        ahrs.set_sample_period(1.0 / r)
        g = np.degrees(np.asarray(gyr, dtype=np.float64))
        a = np.asarray(acc, dtype=np.float64) / 9.80665
        out = np.empty((len(g), 4))
        if mag is None or not self.uses_mag:
            for i in range(len(g)):
                ahrs.update_no_magnetometer(g[i], a[i])
                out[i] = ahrs.get_quaternion()
        else:
            m = np.asarray(mag, dtype=np.float64)
            for i in range(len(g)):
                ahrs.update(g[i], a[i], m[i])
                out[i] = ahrs.get_quaternion()
        return PeerResult(out)


class AhrsAdapter:
    """Madgwick or Mahony of the ``ahrs`` package (M. Garcia), converted to ENU.

    ``params`` go to ``ahrs.filters.Madgwick``/``Mahony`` (``gain``; ``k_P``, ``k_I``). ahrs'
    9D Madgwick output has a north-west-up earth frame (checked on BROAD: a 90° heading
    offset), so it is rotated by ``rz(90°)``; its Mahony is already ENU. Pure Python: about
    70 µs per sample, minutes per BROAD pass.

    >>> f = AhrsAdapter("Madgwick", gain=0.05)  # doctest: +SKIP
    """

    releases_gil = False

    def __init__(self, algorithm: str = "Madgwick", *, mag: bool = True, **params: Any) -> None:
        import ahrs.filters

        if algorithm not in ("Madgwick", "Mahony"):
            raise ValueError(f"Expected `algorithm` to be 'Madgwick' or 'Mahony', got {algorithm!r}.")
        self._cls = getattr(ahrs.filters, algorithm)
        self.algorithm = algorithm
        self.uses_mag = mag
        self.params = params

    def run(
        self, gyr: ArrayLike, acc: ArrayLike, mag: ArrayLike | None = None, *, rate: float | None = None
    ) -> PeerResult:
        """Runs the ahrs filter on a whole recording."""
        g = np.asarray(gyr, dtype=np.float64)
        a = np.asarray(acc, dtype=np.float64)
        m = None if (mag is None or not self.uses_mag) else np.asarray(mag, dtype=np.float64)
        f = self._cls(gyr=g, acc=a, mag=m, frequency=_rate(rate), **self.params)
        q = np.asarray(f.Q, dtype=np.float64)
        if self.algorithm == "Madgwick" and m is not None:
            q = _rz90(q)
        return PeerResult(q)


# --------------------------------------------------------------------------------------------
# filter specifications
# --------------------------------------------------------------------------------------------

_IMUFLOW = {
    "complementary": "ComplementaryFilter",
    "madgwick": "Madgwick",
    "mahony": "Mahony",
    "kalman": "KalmanFilter",
    "gyro": "GyroIntegrator",
}


def _peer_factory(name: str) -> Callable[..., Any] | None:
    peers: dict[str, Callable[..., Any]] = {
        "vqf": lambda mag=True, **p: VQFAdapter("VQF", mag=mag, **p),
        "vqf-basic": lambda mag=True, **p: VQFAdapter("BasicVQF", mag=mag, **p),
        "vqf-offline": lambda mag=True, **p: VQFAdapter("offline", mag=mag, **p),
        "pyvqf": lambda mag=True, **p: VQFAdapter("PyVQF", mag=mag, **p),
        "imufusion": lambda mag=True, **p: ImufusionAdapter(mag=mag, **p),
        "ahrs-madgwick": lambda mag=True, **p: AhrsAdapter("Madgwick", mag=mag, **p),
        "ahrs-mahony": lambda mag=True, **p: AhrsAdapter("Mahony", mag=mag, **p),
    }
    return peers.get(name)


_PEER_MODULES = {
    "vqf": "vqf",
    "vqf-basic": "vqf",
    "vqf-offline": "vqf",
    "pyvqf": "vqf",
    "imufusion": "imufusion",
    "ahrs-madgwick": "ahrs",
    "ahrs-mahony": "ahrs",
}


def available_filters() -> list[str]:
    """Names :func:`resolve` accepts in this environment (peers only when installed).

    >>> "vqf" in available_filters() or True
    True
    """
    import importlib.util

    out = []
    for name, mod in _PEER_MODULES.items():
        if importlib.util.find_spec(mod) is not None:
            out.append(name)
    try:
        import imuflow.filters as fl  # type: ignore[import-not-found, unused-ignore]

        out += [k for k, v in _IMUFLOW.items() if hasattr(fl, v)]
    except ImportError:
        pass
    return out


@dataclass
class FilterSpec:
    """One filter to evaluate: how to build it, over which parameters, with or without magnetometer.

    Attributes
    ----------
    name : str
        The label in result tables.
    factory : callable
        ``factory(**params)`` returns an estimator: an object with ``run`` or a callable
        ``estimate(gyr, acc, mag, rate)``.
    grid : dict
        Parameter name → values; every combination is evaluated (empty: one setting).
    mag : bool or None
        Pass the magnetometer (9D). ``False``: 6D, heading offset removed. ``None``: the
        ``mag`` argument of :func:`evaluate`.
    fixed : bool
        The factory returns one fixed object or function (no parameters); a grid given to
        :func:`evaluate` for all filters skips it.
    """

    name: str
    factory: Callable[..., Any]
    grid: dict[str, list[Any]] = field(default_factory=dict)
    mag: bool | None = None
    fixed: bool = False

    def settings(self) -> list[dict[str, Any]]:
        """All parameter combinations of the grid, in row-major order."""
        return expand(self.grid)


def expand(grid: Mapping[str, Iterable[Any]]) -> list[dict[str, Any]]:
    """Every combination of a parameter grid, last parameter fastest.

    >>> expand({"a": [1, 2], "b": [0.5]})
    [{'a': 1, 'b': 0.5}, {'a': 2, 'b': 0.5}]
    >>> expand({})
    [{}]
    """
    names = list(grid)
    values = []
    for k in names:
        v = grid[k]
        vals = [v] if isinstance(v, (str, bytes)) or np.ndim(v) == 0 else list(v)  # type: ignore[arg-type]
        if not vals:
            raise ValueError(f"Expected grid values for `{k}`, got an empty sequence.")
        values.append([x.item() if isinstance(x, np.generic) else x for x in vals])
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*values)]


def _constant(obj: Any) -> Callable[..., Any]:
    def make(**params: Any) -> Any:
        if params:
            raise TypeError("A fixed filter object or estimate function takes no grid parameters.")
        return obj

    return make


def _by_name(name: str) -> FilterSpec:
    base, _, dims = name.partition(":")
    mag: bool | None = None
    if dims:
        if dims.lower() not in ("6d", "9d"):
            raise ValueError(f"Expected a filter name suffix ':6d' or ':9d', got {name!r}.")
        mag = dims.lower() == "9d"
    peer = _peer_factory(base)
    if peer is not None:
        import importlib.util

        if importlib.util.find_spec(_PEER_MODULES[base]) is None:
            raise ImportError(f"Filter {base!r} needs the {_PEER_MODULES[base]!r} package: pip install it.")
        m = mag

        def make(**p: Any) -> Any:
            return peer(mag=True if m is None else m, **p)

        return FilterSpec(name, make, {}, mag)
    if base in _IMUFLOW:
        try:
            import imuflow.filters as fl
        except ImportError:
            raise ImportError(f"Filter {base!r} needs imuflow.filters, which this build lacks.") from None
        cls = getattr(fl, _IMUFLOW[base], None)
        if cls is None:
            raise ImportError(f"imuflow.filters has no {_IMUFLOW[base]}.")
        return FilterSpec(name, cls, {}, mag)
    raise ValueError(f"Unknown filter {name!r}; available: {', '.join(available_filters())}.")


def _label(obj: Any) -> str:
    if isinstance(obj, type) or (callable(obj) and hasattr(obj, "__name__")):
        return str(getattr(obj, "__name__", type(obj).__name__))
    return type(obj).__name__


def resolve(filters: Any, grid: Mapping[str, Any] | None = None) -> list[FilterSpec]:
    """Normalises :func:`evaluate`'s ``filters`` and ``grid`` to a list of :class:`FilterSpec`.

    ``filters`` is one specification or a list of them, or a dict label → specification. A
    specification is a :class:`FilterSpec`, a name, a class, an object with ``run``, a callable
    ``estimate(gyr, acc, mag, rate)``, or ``(factory, grid)``. ``grid`` is a parameter grid for
    every factory, or a dict label → grid.

    >>> [s.name for s in resolve({"perfect": lambda g, a, m, r: None})]
    ['perfect']
    >>> resolve((dict, {"x": [1, 2]}))[0].settings()
    [{'x': 1}, {'x': 2}]
    """
    items: list[tuple[str | None, Any]]
    if isinstance(filters, Mapping):
        items = [(str(k), v) for k, v in filters.items()]
    elif isinstance(filters, (list, tuple)) and not _is_pair(filters):
        items = [(None, v) for v in filters]
    else:
        items = [(None, filters)]
    specs: list[FilterSpec] = []
    seen: dict[str, int] = {}
    for label, obj in items:
        if isinstance(obj, FilterSpec):
            spec = FilterSpec(obj.name, obj.factory, dict(obj.grid), obj.mag, obj.fixed)
        elif isinstance(obj, str):
            spec = _by_name(obj)
        elif _is_pair(obj):
            fac, g = obj
            if isinstance(fac, str):
                spec = _by_name(fac)
                spec.grid = {k: list(v) if np.ndim(v) else [v] for k, v in g.items()}
            else:
                spec = FilterSpec(_label(fac), fac, {k: list(v) if np.ndim(v) else [v] for k, v in g.items()})
        elif isinstance(obj, type):
            spec = FilterSpec(obj.__name__, obj)
        elif hasattr(obj, "run") or callable(obj):
            spec = FilterSpec(_label(obj), _constant(obj), fixed=True)
        else:
            raise TypeError(
                "Expected a filter (object with .run, callable, class, name or (factory, grid)), "
                f"got {obj!r}."
            )
        if label is not None:
            spec.name = label
        if grid is not None and not isinstance(obj, FilterSpec):
            by_name = _grid_by_name(grid, items)
            g = grid.get(spec.name, None) if by_name else (None if spec.fixed else grid)
            if g and spec.fixed:
                raise TypeError(f"Filter {spec.name!r} is a fixed object or function: it takes no grid.")
            if g:
                spec.grid = {**spec.grid, **{k: list(v) if np.ndim(v) else [v] for k, v in g.items()}}
        n = seen.get(spec.name, 0)
        seen[spec.name] = n + 1
        if n:
            spec.name = f"{spec.name}#{n + 1}"
        specs.append(spec)
    return specs


def _is_pair(obj: Any) -> bool:
    return isinstance(obj, tuple) and len(obj) == 2 and isinstance(obj[1], Mapping)


def _grid_by_name(grid: Mapping[str, Any], items: list[tuple[str | None, Any]]) -> bool:
    """Whether ``grid`` is keyed by filter label rather than by parameter name."""
    return bool(grid) and all(isinstance(v, Mapping) for v in grid.values())


# --------------------------------------------------------------------------------------------
# running
# --------------------------------------------------------------------------------------------


@dataclass
class _Candidate:
    spec: FilterSpec
    setting: int
    params: dict[str, Any]
    mag: bool
    mode: str  # "threads" | "processes" | "run_many"


@dataclass
class _Job:
    candidates: list[_Candidate]
    recordings: list[Recording]
    metrics: tuple[str, ...]
    heading_offset: bool | None
    masks: list[Any] = field(default_factory=list)  # per recording: scored rows
    refs: list[F64] = field(default_factory=list)  # per recording: the reference on those rows

    def __post_init__(self) -> None:
        for r in self.recordings:
            if r.quat is None:
                raise EvaluationError(f"Recording {r.name!r} has no reference orientation to score against.")
            m = r.mask
            self.masks.append(m)
            self.refs.append(np.ascontiguousarray(r.quat[m]))


_JOB: _Job | None = None  # the job a forked worker inherits


def _is_imuflow(est: Any) -> bool:
    return type(est).__module__.split(".")[0] == "imuflow" and not isinstance(
        est, (VQFAdapter, ImufusionAdapter, AhrsAdapter)
    )


def _run_many() -> Callable[..., Any] | None:
    try:
        from imuflow.filters import run_many  # type: ignore[import-not-found, unused-ignore]
    except ImportError:
        return None
    return run_many  # type: ignore[no-any-return, unused-ignore]


def _quat_of(res: Any, n: int, where: str) -> F64:
    if isinstance(res, Mapping) and "quat" in res:
        res = res["quat"]
    q = getattr(res, "quat", res)
    if q is None:
        raise EvaluationError(f"{where} returned no orientation (got None).")
    try:
        a, _ = as_rows(q, "quat", (4,))
    except ValueError as e:
        raise EvaluationError(f"{where}: {e}") from None
    if len(a) != n:
        raise EvaluationError(f"{where} returned {len(a)} orientations for {n} samples.")
    return a


def _estimate(est: Any, rec: Recording, mag: bool) -> Any:
    m = rec.mag if mag else None
    rate = rec.rate
    if hasattr(est, "run"):
        if rate is None:
            return est.run(rec.gyr, rec.acc, m, timestamps=rec.timestamps)
        return est.run(rec.gyr, rec.acc, m, rate=rate)
    if callable(est):
        return est(rec.gyr, rec.acc, m, rec.nominal_rate)
    raise EvaluationError(f"Expected a filter with .run or a callable, got {est!r}.")


def _score(q: F64, job: _Job, ti: int, mag: bool) -> tuple[dict[str, float], float | None]:
    metrics, heading_offset = job.metrics, job.heading_offset
    remove = (not mag) if heading_offset is None else heading_offset
    qm, ref = q[job.masks[ti]], job.refs[ti]  # only the scored rows
    if not np.isfinite(qm).all():
        return dict.fromkeys(metrics, float("nan")), None
    off: float | None = None
    if remove:
        qm, d = me.remove_heading_offset(qm, ref)
        off = float(np.degrees(d))
    s = me.error_series(qm, ref, degrees=True)
    out: dict[str, float] = {}
    for name in metrics:
        kind, _, stat = name.partition("_")
        x = getattr(s, kind)
        if not len(x):
            out[name] = float("nan")
        elif stat == "":
            out[name] = float(np.sqrt(np.mean(x**2)))
        elif stat == "mean":
            out[name] = float(np.mean(x))
        elif stat == "max":
            out[name] = float(np.max(x))
        else:
            out[name] = float(np.percentile(x, float(stat[1:])))
    return out, off


def _check_metrics(metrics: Sequence[str]) -> tuple[str, ...]:
    out = tuple(metrics)
    for name in out:
        kind, _, stat = name.partition("_")
        ok = kind in METRICS and (stat in ("", "mean", "max") or _is_percentile(stat))
        if not ok:
            raise ValueError(
                f"Expected metrics like 'total', 'heading', 'inclination', 'total_mean', 'total_max' or "
                f"'total_p95', got {name!r}."
            )
    if not out:
        raise ValueError("Expected at least one metric.")
    return out


def _is_percentile(stat: str) -> bool:
    if not stat.startswith("p"):
        return False
    try:
        v = float(stat[1:])
    except ValueError:
        return False
    return 0.0 <= v <= 100.0


def _unit(job: _Job, ci: int, ti: int) -> dict[str, Any]:
    """Runs one candidate on one trial; never raises (errors are returned as text)."""
    c = job.candidates[ci]
    rec = job.recordings[ti]
    t0 = time.perf_counter()
    try:
        est = c.spec.factory(**c.params)
        mag = _uses_mag(est, c.mag, rec)
        res = _estimate(est, rec, mag)
        q = _quat_of(res, len(rec), f"{c.spec.name} {c.params or ''} on {rec.name}".replace("  ", " "))
        t1 = time.perf_counter()
        vals, off = _score(q, job, ti, mag)
        return {"ci": ci, "ti": ti, "values": vals, "offset": off, "seconds": t1 - t0, "error": None}
    except Exception as e:  # reported by the caller (raised or recorded)
        return {
            "ci": ci,
            "ti": ti,
            "values": None,
            "offset": None,
            "seconds": time.perf_counter() - t0,
            "error": f"{type(e).__name__}: {e}",
        }


def _uses_mag(est: Any, wanted: bool, rec: Recording) -> bool:
    """9D only if asked for, the recording has a magnetometer and the estimator uses it."""
    return bool(wanted and rec.mag is not None and getattr(est, "uses_mag", True))


def _process_chunk(chunk: list[tuple[int, int]]) -> list[dict[str, Any]]:
    assert _JOB is not None
    return [_unit(_JOB, ci, ti) for ci, ti in chunk]


def _worker_init() -> None:
    from imuflow import set_num_threads

    set_num_threads(1)  # never use the parent's thread pool from a forked child


def _run_many_candidate(job: _Job, ci: int, run_many: Callable[..., Any]) -> list[dict[str, Any]]:
    c = job.candidates[ci]
    t0 = time.perf_counter()
    recs = job.recordings
    if not c.mag:
        recs = [
            Recording(
                gyr=r.gyr,
                acc=r.acc,
                mag=None,
                rate=r.rate,
                timestamps=r.timestamps,
                quat=r.quat,
                valid=r.valid,
                name=r.name,
                meta=r.meta,
            )
            for r in recs
        ]
    try:
        est = c.spec.factory(**c.params)
        results = list(run_many(est, recs))
    except Exception:  # fall back to one unit at a time, which reports the failing trial
        return [_unit(job, ci, ti) for ti in range(len(recs))]
    per = (time.perf_counter() - t0) / max(len(recs), 1)
    out = []
    for ti, (rec, res) in enumerate(zip(job.recordings, results, strict=True)):
        try:
            if isinstance(res, BaseException):  # run_many reports a failed recording in its place
                raise res
            q = _quat_of(res, len(rec), f"{c.spec.name} on {rec.name}")
            vals, off = _score(q, job, ti, _uses_mag(est, c.mag, rec))
            out.append({"ci": ci, "ti": ti, "values": vals, "offset": off, "seconds": per, "error": None})
        except Exception as e:
            out.append(
                {
                    "ci": ci,
                    "ti": ti,
                    "values": None,
                    "offset": None,
                    "seconds": per,
                    "error": f"{type(e).__name__}: {e}",
                }
            )
    return out


def _recordings(dataset: Any) -> list[Recording]:
    if isinstance(dataset, Recording):
        return [dataset]
    if isinstance(dataset, (str, os.PathLike)):
        from imuflow.datasets import load_broad

        dataset = load_broad(dataset)
    recs = list(dataset)
    if not recs:
        raise ValueError("Expected `dataset` to hold at least one recording, got none.")
    for r in recs:
        if not isinstance(r, Recording):
            raise TypeError(f"Expected `dataset` to yield Recording objects, got {type(r).__name__}.")
    names = [r.name or f"trial{i}" for i, r in enumerate(recs)]
    if len(set(names)) != len(names):
        raise ValueError("Expected the recordings of `dataset` to have distinct names.")
    return [r if r.name == n else dataclasses.replace(r, name=n) for r, n in zip(recs, names, strict=True)]


def _mode(spec: FilterSpec, params: dict[str, Any], backend: str) -> str:
    if backend in ("threads", "processes", "serial"):
        return backend
    try:
        probe = spec.factory(**params)
    except Exception:
        return "processes"
    if _is_imuflow(probe):
        return "run_many" if _run_many() is not None else "threads"
    return "threads" if getattr(probe, "releases_gil", False) else "processes"


def evaluate(
    filters: Any,
    dataset: Any,
    grid: Mapping[str, Any] | None = None,
    *,
    metrics: Sequence[str] = METRICS,
    mag: bool = True,
    heading_offset: bool | None = None,
    workers: int | None = None,
    backend: str = "auto",
    on_error: str = "raise",
    progress: Callable[[int, int], None] | None = None,
) -> Results:
    """Runs every filter × parameter setting on every recording and scores it (BROAD metrics).

    Parameters
    ----------
    filters
        One filter specification, a list, or a dict label → specification (see
        :func:`resolve`): imuflow filters, objects with ``run``, callables
        ``estimate(gyr, acc, mag, rate) -> quat``, ``(factory, grid)`` pairs, peer names.
    dataset
        Recordings with a reference ``quat``: a :class:`~imuflow.datasets.BroadDataset`, a
        list of :class:`~imuflow.recording.Recording`, one recording, or a BROAD folder path.
    grid
        A parameter grid (name → values) for the factories, or label → grid.
    metrics
        ``"total"``, ``"heading"``, ``"inclination"`` (RMSE, degrees) and variants
        ``"<error>_mean"``, ``"<error>_max"``, ``"<error>_p<percentile>"``.
    mag
        Pass the magnetometer (default); ``False`` runs 6D and removes each trial's heading
        offset. A spec's own ``mag`` (e.g. ``"vqf:6d"``) wins.
    heading_offset
        Force heading-offset removal on (``True``) or off (``False``); default: only for 6D.
    workers
        Parallel workers (default: the CPUs available); 1 runs in the calling thread.
    backend
        ``"auto"``: imuflow filters through ``run_many`` (threads if it is missing), filters
        with ``releases_gil = True`` on threads, everything else in forked processes (serial
        where ``fork`` is unavailable); or force ``"threads"``, ``"processes"`` or ``"serial"``.
    on_error
        ``"raise"`` (default) stops at the first failing run with a message naming filter,
        parameters and trial; ``"nan"`` records NaN values and the message in ``Results.runs``.
    progress
        Called as ``progress(done, total)`` (runs) in the calling thread as results arrive.

    Returns
    -------
    Results
        The tidy table and its summaries (:meth:`Results.best`, :meth:`Results.per_trial_best`,
        :meth:`Results.group_means`).

    >>> from imuflow.recording import Recording
    >>> q = np.tile([1.0, 0, 0, 0], (50, 1))
    >>> rec = Recording(gyr=np.zeros((50, 3)), acc=np.ones((50, 3)), rate=100.0, quat=q, name="still")
    >>> res = evaluate({"perfect": lambda gyr, acc, mag, rate: q}, [rec], workers=1)
    >>> [(r["filter"], r["trial"], r["metric"], r["value"]) for r in res.rows][:2]
    [('perfect', 'still', 'total', 0.0), ('perfect', 'still', 'heading', 0.0)]
    """
    global _JOB
    if on_error not in ("raise", "nan"):
        raise ValueError(f"Expected `on_error` to be 'raise' or 'nan', got {on_error!r}.")
    if backend not in ("auto", "threads", "processes", "serial"):
        raise ValueError(f"Expected `backend` to be auto, threads, processes or serial, got {backend!r}.")
    mets = _check_metrics(metrics)
    recs = _recordings(dataset)
    specs = resolve(filters, grid)
    nw = _cpus() if workers is None else int(workers)
    if nw < 1:
        raise ValueError(f"Expected `workers` to be >= 1, got {workers}.")
    cands: list[_Candidate] = []
    for spec in specs:
        settings = spec.settings()
        m = mag if spec.mag is None else spec.mag
        mode = "serial" if nw == 1 and backend == "auto" else _mode(spec, settings[0], backend)
        if nw == 1 and mode in ("threads", "processes"):
            mode = "serial"
        for k, p in enumerate(settings):
            cands.append(_Candidate(spec, k, p, m, mode))
    job = _Job(cands, recs, mets, heading_offset)
    units = {
        mode: [(ci, ti) for ci, c in enumerate(cands) if c.mode == mode for ti in range(len(recs))]
        for mode in ("serial", "threads", "processes", "run_many")
    }
    total = sum(len(u) for u in units.values())

    outs: list[dict[str, Any]] = []

    def add(more: Iterable[dict[str, Any]]) -> None:
        outs.extend(more)
        if progress is not None:
            progress(len(outs), total)

    t0 = time.perf_counter()
    if units["processes"]:
        work = units["processes"]
        ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
        if ctx is None or nw == 1 or len(work) == 1:
            for ci, ti in work:
                add([_unit(job, ci, ti)])
        else:
            size = max(1, len(work) // (nw * 4))
            chunks = [work[i : i + size] for i in range(0, len(work), size)]
            _JOB = job
            try:
                with ctx.Pool(min(nw, len(chunks)), initializer=_worker_init) as pool:
                    for part in pool.imap_unordered(_process_chunk, chunks):
                        add(part)
            finally:
                _JOB = None
    for ci, ti in units["serial"]:
        add([_unit(job, ci, ti)])
    if units["threads"]:
        with ThreadPoolExecutor(nw) as ex:
            for o in ex.map(lambda u: _unit(job, *u), units["threads"]):
                add([o])
    if units["run_many"]:
        rm = _run_many()
        assert rm is not None
        cis = sorted({ci for ci, _ in units["run_many"]})
        from imuflow import num_threads, set_num_threads

        # run_many parallelises across trials on imuflow's Rust pool, sized by set_num_threads:
        # give it the workers for this call; two candidates in flight let scoring overlap.
        before = num_threads()
        set_num_threads(nw)
        try:
            with ThreadPoolExecutor(max(1, min(2, len(cis)))) as ex:
                for part in ex.map(lambda ci: _run_many_candidate(job, ci, rm), cis):
                    add(part)
        finally:
            set_num_threads(before)
    wall = time.perf_counter() - t0
    if on_error == "raise":
        for o in sorted(outs, key=lambda o: (o["ci"], o["ti"])):
            if o["error"] is not None:
                c, r = cands[o["ci"]], recs[o["ti"]]
                raise EvaluationError(
                    f"Filter {c.spec.name!r} with parameters {c.params} failed on {r.name!r}: {o['error']}"
                )
    return Results._build(job, outs, wall)


def _cpus() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def _fmt(params: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in params.items())


# --------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------


def _demo_results() -> Results:
    """A tiny evaluation for the doc examples: two trials, a constant tilt error of 1° or 2°."""
    q = np.tile([1.0, 0.0, 0.0, 0.0], (20, 1))
    recs = [
        Recording(gyr=np.zeros((20, 3)), acc=np.ones((20, 3)), rate=10.0, quat=q, name=n, meta={"groups": g})
        for n, g in (("t1", ["all_trials", "a"]), ("t2", ["all_trials", "b"]))
    ]

    def tilted(err: float) -> Callable[..., F64]:
        e = np.array([math.cos(math.radians(err) / 2), math.sin(math.radians(err) / 2), 0.0, 0.0])
        return lambda g, a, m, r: np.tile(e, (len(g), 1))

    return evaluate({"tilt": (tilted, {"err": [2.0, 1.0]})}, recs, workers=1)


@dataclass(frozen=True)
class Best:
    """The best setting of one filter: its index, parameters and score (degrees)."""

    filter: str
    setting: int
    params: dict[str, Any]
    value: float
    metric: str
    group: str


class Results:
    """The tidy outcome of :func:`evaluate`: one row per filter × setting × trial × metric.

    Attributes
    ----------
    rows : list of dict
        ``filter``, ``setting`` (index into the filter's grid), ``params`` (text), ``trial``,
        ``metric``, ``value`` (degrees).
    params : dict
        ``(filter, setting)`` → the parameter dict.
    runs : list of dict
        One per filter × setting × trial: ``seconds`` (estimation time), ``heading_offset``
        (degrees, 6D), ``error`` (text or None).
    trial_groups : dict
        trial → its groups (``Recording.meta["groups"]``, else ``["all_trials"]``).
    group_order : list of str
        Group names in first-seen order.
    wall_seconds : float
        Wall-clock time of the evaluation.
    """

    def __init__(
        self,
        rows: list[dict[str, Any]],
        params: dict[tuple[str, int], dict[str, Any]],
        runs: list[dict[str, Any]],
        trial_groups: dict[str, list[str]],
        wall_seconds: float = 0.0,
    ) -> None:
        self.rows = rows
        self.params = params
        self.runs = runs
        self.trial_groups = trial_groups
        order: list[str] = []
        for gs in trial_groups.values():
            order += [g for g in gs if g not in order]
        self.group_order = order
        self.wall_seconds = wall_seconds

    @classmethod
    def _build(cls, job: _Job, outs: list[dict[str, Any]], wall: float) -> Results:
        outs = sorted(outs, key=lambda o: (o["ci"], o["ti"]))
        rows: list[dict[str, Any]] = []
        runs: list[dict[str, Any]] = []
        params: dict[tuple[str, int], dict[str, Any]] = {}
        for o in outs:
            c, r = job.candidates[o["ci"]], job.recordings[o["ti"]]
            params[(c.spec.name, c.setting)] = dict(c.params)
            base = {"filter": c.spec.name, "setting": c.setting, "params": _fmt(c.params), "trial": r.name}
            vals = o["values"] or dict.fromkeys(job.metrics, float("nan"))
            rows += [{**base, "metric": k, "value": vals[k]} for k in job.metrics]
            runs.append({**base, "seconds": o["seconds"], "heading_offset": o["offset"], "error": o["error"]})
        groups = {r.name: list(r.meta.get("groups") or ["all_trials"]) for r in job.recordings}
        return cls(rows, params, runs, groups, wall)

    def __len__(self) -> int:
        return len(self.rows)

    def __repr__(self) -> str:
        f = sorted({r["filter"] for r in self.rows})
        return f"Results({len(self.rows)} rows; filters {f}; {len(self.trial_groups)} trials)"

    @property
    def filters(self) -> list[str]:
        """Filter labels in evaluation order.

        >>> _demo_results().filters
        ['tilt']
        """
        return list(dict.fromkeys(r["filter"] for r in self.rows))

    @property
    def metrics(self) -> list[str]:
        """Metric names in evaluation order.

        >>> _demo_results().metrics
        ['total', 'heading', 'inclination']
        """
        return list(dict.fromkeys(r["metric"] for r in self.rows))

    def merge(self, other: Results) -> Results:
        """Both tables as one: settings of a filter with equal parameters become one setting.

        So evaluations of more parameter values, or of the same settings on more trials, can
        be combined (a trial evaluated twice with one setting keeps both rows: avoid that).

        >>> r = _demo_results()
        >>> len(r.merge(r).params)  # the same two settings
        2
        """
        params = dict(self.params)
        remap: dict[tuple[str, int], int] = {}
        for (f, k), p in other.params.items():
            same = [s for (g, s), q in params.items() if g == f and q == p]
            if same:
                remap[(f, k)] = same[0]
            else:
                new = 1 + max((s for (g, s) in params if g == f), default=-1)
                remap[(f, k)] = new
                params[(f, new)] = dict(p)

        def moved(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
            return [{**r, "setting": remap[(r["filter"], r["setting"])]} for r in rows]

        return Results(
            self.rows + moved(other.rows),
            params,
            self.runs + moved(other.runs),
            {**self.trial_groups, **other.trial_groups},
            self.wall_seconds + other.wall_seconds,
        )

    def values(self, filter: str, metric: str = "total") -> F64:
        """A ``(settings, trials)`` array of one filter's metric, trials in ``trials()`` order.

        >>> _demo_results().values("tilt", "total").round(6)
        array([[2., 2.],
               [1., 1.]])
        """
        trials = self.trials()
        ti = {t: i for i, t in enumerate(trials)}
        ns = 1 + max((s for (f, s) in self.params if f == filter), default=-1)
        if ns == 0:
            raise KeyError(f"No results for filter {filter!r}; have {self.filters}.")
        out = np.full((ns, len(trials)), np.nan)
        for r in self.rows:
            if r["filter"] == filter and r["metric"] == metric:
                out[r["setting"], ti[r["trial"]]] = r["value"]
        return out

    def trials(self) -> list[str]:
        """Trial names in evaluation order.

        >>> _demo_results().trials()
        ['t1', 't2']
        """
        return list(self.trial_groups)

    def _members(self, group: str) -> list[int]:
        trials = self.trials()
        idx = [i for i, t in enumerate(trials) if group in self.trial_groups[t]]
        if not idx:
            raise KeyError(f"No trial belongs to group {group!r}; groups: {self.group_order}.")
        return idx

    def best(self, metric: str = "total", group: str = "all_trials") -> dict[str, Best]:
        """Per filter, the one setting with the lowest mean ``metric`` over the group's trials.

        This is BROAD's "same parameters for all trials" rule (the TAGP when ``group`` is
        ``all_trials`` and the metric is the total RMSE). Settings with a NaN on any trial of
        the group lose.

        >>> b = _demo_results().best()["tilt"]
        >>> b.setting, b.params, round(b.value, 6)
        (1, {'err': 1.0}, 1.0)
        """
        out = {}
        idx = self._members(group)
        for f in self.filters:
            v = self.values(f, metric)[:, idx].mean(axis=1)
            v = np.where(np.isnan(v), np.inf, v)
            k = int(np.argmin(v))
            out[f] = Best(f, k, dict(self.params[(f, k)]), float(v[k]), metric, group)
        return out

    def per_trial_best(self, metric: str = "total") -> list[dict[str, Any]]:
        """Per filter and trial, the setting with the lowest ``metric`` (the per-trial optimum).

        >>> [(r["trial"], r["params"]) for r in _demo_results().per_trial_best()]
        [('t1', 'err=1'), ('t2', 'err=1')]
        """
        rows = []
        for f in self.filters:
            v = self.values(f, metric)
            for j, t in enumerate(self.trials()):
                col = np.where(np.isnan(v[:, j]), np.inf, v[:, j])
                k = int(np.argmin(col))
                rows.append(
                    {
                        "filter": f,
                        "trial": t,
                        "setting": k,
                        "params": _fmt(self.params[(f, k)]),
                        "metric": metric,
                        "value": float(v[k, j]),
                    }
                )
        return rows

    def group_means(
        self, metrics: Sequence[str] | None = None, setting: str | Mapping[str, int] = "best"
    ) -> list[dict[str, Any]]:
        """Rows ``filter, setting, params, group, metric, value``: the mean over each group's trials.

        ``setting="best"`` takes each filter's :meth:`best` setting (by total RMSE over all
        trials, or the first metric when there is no total); ``"per_trial"`` averages each
        trial's own optimum (BROAD's "minimum value" rows); a dict filter → setting index
        picks explicitly.

        >>> [(r["group"], round(r["value"], 6)) for r in _demo_results().group_means(["total"])]
        [('all_trials', 1.0), ('a', 1.0), ('b', 1.0)]
        """
        mets = list(metrics) if metrics is not None else self.metrics
        key = "total" if "total" in self.metrics else self.metrics[0]
        rows = []
        for f in self.filters:
            if setting == "per_trial":
                k: int | None = None
            elif setting == "best":
                top = "all_trials" if "all_trials" in self.group_order else self.group_order[0]
                k = self.best(key, top)[f].setting
            elif isinstance(setting, Mapping):
                k = int(setting[f])
            else:
                raise ValueError(f"Expected `setting` to be 'best', 'per_trial' or a dict, got {setting!r}.")
            for g in self.group_order:
                idx = self._members(g)
                for m in mets:
                    v = self.values(f, m)
                    val = float(np.nanmin(v, axis=0)[idx].mean()) if k is None else float(v[k, idx].mean())
                    rows.append(
                        {
                            "filter": f,
                            "setting": "per_trial" if k is None else k,
                            "params": "per trial" if k is None else _fmt(self.params[(f, k)]),
                            "group": g,
                            "metric": m,
                            "value": val,
                        }
                    )
        return rows

    def to_pandas(self, expand_params: bool = True) -> Any:
        """The rows as a ``pandas.DataFrame`` (parameters as their own columns by default).

        >>> _demo_results().to_pandas().shape  # doctest: +SKIP
        (12, 7)
        """
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("Results.to_pandas needs pandas: pip install pandas") from None
        return pd.DataFrame(self._records(expand_params))

    def to_polars(self, expand_params: bool = True) -> Any:
        """The rows as a ``polars.DataFrame`` (parameters as their own columns by default).

        >>> _demo_results().to_polars().shape  # doctest: +SKIP
        (12, 7)
        """
        try:
            import polars as pl
        except ImportError:
            raise ImportError("Results.to_polars needs polars: pip install polars") from None
        return pl.DataFrame(self._records(expand_params))

    def _records(self, expand_params: bool) -> list[dict[str, Any]]:
        if not expand_params:
            return [dict(r) for r in self.rows]
        names = list(dict.fromkeys(k for p in self.params.values() for k in p))
        out = []
        for r in self.rows:
            p = self.params[(r["filter"], r["setting"])]
            out.append({**r, **{f"param_{k}": p.get(k) for k in names}})
        return out

    def to_csv(self, path: str | os.PathLike[str], expand_params: bool = True) -> None:
        """Writes the tidy rows as CSV (no pandas needed).

        >>> import tempfile, os
        >>> p = os.path.join(tempfile.mkdtemp(), "r.csv")
        >>> _demo_results().to_csv(p)
        >>> open(p).readline().strip()
        'filter,setting,params,trial,metric,value,param_err'
        """
        import csv

        recs = self._records(expand_params)
        cols = list(dict.fromkeys(k for r in recs for k in r))
        with open(path, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=cols)
            w.writeheader()
            w.writerows(recs)


# --------------------------------------------------------------------------------------------
# optimiser
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SearchResult:
    """The outcome of :func:`optimise`: best parameters, their score and every evaluation."""

    params: dict[str, float]
    value: float
    evaluations: int
    results: Results


def optimise(
    filter: Any,
    dataset: Any,
    bounds: Mapping[str, tuple[float, float]],
    *,
    fixed: Mapping[str, Any] | None = None,
    metric: str = "total",
    group: str = "all_trials",
    log: bool | Mapping[str, bool] = True,
    sweeps: int = 2,
    tol: float = 0.02,
    **kwargs: Any,
) -> SearchResult:
    """A simple optimiser: coordinate-wise golden-section search of the mean ``metric`` (degrees).

    Each parameter is searched within ``bounds`` (on a log scale when ``log``, the default,
    for positive time constants and gains) while the others are held; ``sweeps`` rounds over
    all parameters. Every evaluation runs all trials (in parallel, ``kwargs`` go to
    :func:`evaluate`). The result is the best single setting for all trials of ``group``.

    ``filter`` is a factory (class or ``params -> estimator`` callable, called as
    ``filter(**params)``) or a peer/imuflow filter name.

    >>> from imuflow.recording import Recording
    >>> q = np.tile([1.0, 0, 0, 0], (20, 1))
    >>> rec = Recording(gyr=np.zeros((20, 3)), acc=np.ones((20, 3)), rate=10.0, quat=q, name="t")
    >>> def make(tilt):  # error grows with |tilt − 0.3|
    ...     e = np.array([np.cos((tilt - 0.3) / 2), np.sin((tilt - 0.3) / 2), 0, 0])
    ...     return lambda g, a, m, r: np.tile(e, (len(g), 1))
    >>> r = optimise(make, [rec], {"tilt": (0.0, 1.0)}, log=False, workers=1, tol=1e-4)
    >>> round(r.params["tilt"], 3)
    0.3
    """
    fixed = dict(fixed or {})
    mets = tuple(kwargs.pop("metrics", (metric,)))
    if metric not in mets:
        mets = (metric, *mets)
    names = list(bounds)
    if not names:
        raise ValueError("Expected `bounds` to name at least one parameter.")
    for k, (lo, hi) in bounds.items():
        if not lo < hi:
            raise ValueError(f"Expected bounds of `{k}` to satisfy low < high, got ({lo}, {hi}).")
        if (log if isinstance(log, bool) else log.get(k, True)) and lo <= 0:
            raise ValueError(
                f"Expected positive bounds for log-scale `{k}`, got ({lo}, {hi}); pass log=False."
            )
    if isinstance(filter, (str, FilterSpec)) or _is_pair(filter):
        base = resolve(filter)[0]
    elif callable(filter):
        base = FilterSpec(_label(filter), filter)
    else:
        raise TypeError(f"Expected `filter` to be a factory, a name or a FilterSpec, got {filter!r}.")
    recs = _recordings(dataset)
    cache: dict[tuple[float, ...], float] = {}
    collected: list[Results] = []

    def is_log(k: str) -> bool:
        return log if isinstance(log, bool) else bool(log.get(k, True))

    def to_x(k: str, v: float) -> float:
        return math.log(v) if is_log(k) else v

    def from_x(k: str, x: float) -> float:
        return math.exp(x) if is_log(k) else x

    def cost(p: dict[str, float]) -> float:
        key = tuple(round(p[k], 12) for k in names)
        if key not in cache:
            spec = FilterSpec(base.name, base.factory, {k: [v] for k, v in {**fixed, **p}.items()}, base.mag)
            res = evaluate(spec, recs, metrics=mets, **kwargs)
            collected.append(res)
            v = float(np.mean(res.values(base.name, metric)[0, res._members(group)]))
            cache[key] = v if np.isfinite(v) else math.inf
        return cache[key]

    cur = {k: from_x(k, (to_x(k, lo) + to_x(k, hi)) / 2) for k, (lo, hi) in bounds.items()}
    gr = (math.sqrt(5) - 1) / 2
    for _ in range(max(1, sweeps)):
        for k in names:
            a, b = to_x(k, bounds[k][0]), to_x(k, bounds[k][1])
            width = b - a

            def f(x: float, k: str = k) -> float:
                return cost({**cur, k: from_x(k, x)})

            c, d = b - gr * (b - a), a + gr * (b - a)
            fc, fd = f(c), f(d)
            while b - a > tol * width:
                if fc <= fd:
                    b, d, fd = d, c, fc
                    c = b - gr * (b - a)
                    fc = f(c)
                else:
                    a, c, fc = c, d, fd
                    d = a + gr * (b - a)
                    fd = f(d)
            x = (a + b) / 2
            # keep the best point seen on this line (ends included)
            cand = {x: f(x), c: fc, d: fd}
            best_x = min(cand, key=lambda z: cand[z])
            if cand[best_x] <= cost(cur):
                cur[k] = from_x(k, best_x)
    allres = collected[0]
    for r in collected[1:]:
        allres = allres.merge(r)
    return SearchResult(dict(cur), cost(cur), len(cache), allres)


# --------------------------------------------------------------------------------------------
# command line
# --------------------------------------------------------------------------------------------


def _parse_values(text: str) -> list[Any]:
    """``1,2,3`` or ``log:0.1:10:50`` or ``lin:0:1:11`` → a list of values."""
    if text.startswith(("log:", "lin:")):
        kind, *nums = text.split(":")
        if len(nums) != 3:
            raise ValueError(f"Expected {kind}:LOW:HIGH:COUNT, got {text!r}.")
        lo, hi, n = float(nums[0]), float(nums[1]), int(nums[2])
        vals = np.geomspace(lo, hi, n) if kind == "log" else np.linspace(lo, hi, n)
        return [float(v) for v in vals]
    out: list[Any] = []
    for tok in text.split(","):
        tok = tok.strip()
        if tok.lower() in ("true", "false"):
            out.append(tok.lower() == "true")
            continue
        try:
            out.append(int(tok))
        except ValueError:
            try:
                out.append(float(tok))
            except ValueError:
                out.append(tok)
    return out


def _progress(done: int, total: int) -> None:
    if sys.stderr.isatty():
        sys.stderr.write(f"\r{done}/{total} runs" + ("\n" if done == total else ""))
        sys.stderr.flush()


def main(argv: Sequence[str] | None = None) -> int:
    """``imuflow evaluate``: evaluates filters on a dataset and writes a report.

    >>> main(["--list"])  # doctest: +ELLIPSIS
    available filters: ...
    0
    """
    import argparse

    p = argparse.ArgumentParser(
        prog="imuflow evaluate",
        description="Evaluate orientation filters on BROAD (Laidig et al., Data 6(7):72, 2021) and report "
        "total/heading/inclination RMSE per group.",
    )
    p.add_argument("--dataset", nargs=2, metavar=("KIND", "DIR"), help="dataset kind ('broad') and folder")
    p.add_argument("--filters", nargs="+", default=[], help="filter names, e.g. vqf vqf:6d complementary")
    p.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="[FILTER.]PARAM=VALUES",
        help="parameter values: 1,2,3 or log:LOW:HIGH:N or lin:LOW:HIGH:N (repeatable)",
    )
    p.add_argument(
        "--optimise",
        action="append",
        default=[],
        metavar="FILTER.PARAM=LOW:HIGH",
        help="search PARAM of FILTER in [LOW, HIGH] by golden section (log scale) instead of a grid",
    )
    p.add_argument("--trials", nargs="+", help="trial names or numbers (default: all)")
    p.add_argument("--groups", nargs="+", help="keep trials of these groups")
    p.add_argument("--metrics", nargs="+", default=list(METRICS))
    p.add_argument("--no-mag", action="store_true", help="run all filters without magnetometer (6D)")
    p.add_argument("--workers", type=int, default=None)
    p.add_argument("--out", type=Path, help="folder for results.csv, report.md, group_means.csv, figures")
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--list", action="store_true", help="list the available filters and exit")
    a = p.parse_args(argv)
    if a.list:
        print("available filters:", " ".join(available_filters()) or "(none)")
        return 0
    if not a.dataset or not a.filters:
        p.error("--dataset KIND DIR and --filters are required")
    kind, folder = a.dataset
    if kind.lower() != "broad":
        p.error(f"unknown dataset kind {kind!r} (supported: broad)")
    from imuflow.datasets import load_broad
    from imuflow.report import write_report

    ds = load_broad(folder, trials=a.trials, groups=a.groups)
    grids: dict[str, dict[str, list[Any]]] = {f: {} for f in a.filters}
    for g in a.grid:
        lhs, sep, rhs = g.partition("=")
        if not sep:
            p.error(f"--grid expects PARAM=VALUES, got {g!r}")
        target, dot, param = lhs.rpartition(".")
        for f in [target] if dot else a.filters:
            if f not in grids:
                p.error(f"--grid names filter {f!r}, which is not in --filters")
            grids[f][param] = _parse_values(rhs)
    bounds: dict[str, dict[str, tuple[float, float]]] = {}
    for o in a.optimise:
        lhs, sep, rhs = o.partition("=")
        target, dot, param = lhs.rpartition(".")
        lo, colon, hi = rhs.partition(":")
        if not (sep and dot and colon) or target not in grids:
            p.error(f"--optimise expects FILTER.PARAM=LOW:HIGH with FILTER in --filters, got {o!r}")
        bounds.setdefault(target, {})[param] = (float(lo), float(hi))
    specs = {f: (f, grids[f]) for f in a.filters if f not in bounds}
    n = sum(len(expand(grids[f])) for f in specs)
    print(f"evaluating {len(a.filters)} filter(s), {n} grid setting(s), {len(ds)} trial(s) ...", flush=True)
    recs = list(ds)
    t0 = time.perf_counter()
    parts = []
    if specs:
        parts.append(
            evaluate(specs, recs, metrics=a.metrics, mag=not a.no_mag, workers=a.workers, progress=_progress)
        )
    for f, b in bounds.items():
        fixed = {k: v[0] for k, v in grids[f].items() if k not in b}
        found = optimise(f, recs, b, fixed=fixed, metrics=a.metrics, mag=not a.no_mag, workers=a.workers)
        print(
            f"optimised {f}: {_fmt(found.params)} -> mean total {found.value:.3f}° ({found.evaluations} runs)"
        )
        parts.append(found.results)
    res = parts[0]
    for r in parts[1:]:
        res = res.merge(r)
    print(f"done in {time.perf_counter() - t0:.1f} s")
    from imuflow.report import markdown_report

    if a.out is not None:  # files first, so a closed stdout (| head) cannot lose them
        files = write_report(res, a.out, figures=not a.no_figures, group_order=ds.group_names)
        print("wrote", ", ".join(str(f) for f in files))
    print(markdown_report(res, group_order=ds.group_names))
    return 0
