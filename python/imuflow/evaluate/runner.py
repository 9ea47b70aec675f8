"""Running every filter setting on every recording, in parallel, and scoring it: :func:`evaluate`.

The protocol is BROAD's (D. Laidig, M. Caruso, A. Cereatti, T. Seel, "BROAD — A Benchmark for
Robust Inertial Orientation Estimation", *Data* 6(7):72, 2021, doi:10.3390/data6070072): every
filter runs on every trial and is scored with :mod:`imuflow.metrics` (total, heading and
inclination error over the scored samples; a 6D estimate's constant heading offset removed per
trial). Datasets come as any sized iterable of :class:`~imuflow.recording.Recording`, with their
groups when they follow :class:`imuflow.datasets.Dataset`.

Scheduling: work units are (parameter setting × trial). imuflow's causal filters run a whole
grid in one core call (``score_grid``: every setting on every trial, parallel on imuflow's thread
pool sized to ``workers``, settings in SIMD lanes where the filter has a lane kernel, and the BROAD
metrics computed in the core as the output is produced — no orientation or error arrays come
back to Python; see ``docs/lanes.md``); the offline estimator goes through
``imuflow.filters.run_many`` (one call per setting, parallel across trials); other filters that
declare ``releases_gil = True`` run on threads; Python callables and peers that hold the GIL run
in forked worker processes that inherit the decoded recordings (no pickling of arrays);
``workers=1`` runs the core's grid on one thread and everything else in the calling thread.
Each unit catches its own failure, so one diverging run never loses the others.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from imuflow import metrics as me
from imuflow._arrays import F64, as_rows
from imuflow.datasets.base import Dataset
from imuflow.errors import ImuflowError
from imuflow.evaluate import peers
from imuflow.evaluate.errors import EvaluationError, SpecError
from imuflow.evaluate.results import UNGROUPED, Results, format_params
from imuflow.evaluate.specs import FilterSpec, resolve
from imuflow.recording import Recording

__all__ = ["BACKENDS", "METRICS", "check_metrics", "evaluate"]

#: The three BROAD errors; each may carry a statistic: ``total`` (RMSE), ``total_mean``, ``total_max``,
#: ``total_p95`` (:func:`imuflow.metrics.statistic`).
METRICS = ("total", "heading", "inclination")
#: How units may run: ``"auto"`` picks per filter (see the module docstring).
BACKENDS = ("auto", "threads", "processes", "serial")


@dataclass
class _Candidate:
    spec: FilterSpec
    setting: int
    params: dict[str, Any]
    mag: bool
    mode: str  # "serial" | "threads" | "processes" | "run_many"


@dataclass
class _Job:
    candidates: list[_Candidate]
    recordings: list[Recording]
    metrics: tuple[tuple[str, str, str], ...]  # (name, error, statistic)
    heading_offset: bool | None
    masks: list[Any] = field(default_factory=list)  # per recording: scored rows
    refs: list[F64] = field(default_factory=list)  # per recording: the reference on those rows

    def __post_init__(self) -> None:
        # the scored rows and their reference once per recording, not once per run
        for r in self.recordings:
            if r.quat is None:
                raise EvaluationError(f"Recording {r.name!r} has no reference orientation to score against.")
            m = r.mask
            self.masks.append(m)
            self.refs.append(np.ascontiguousarray(r.quat[m]))


_JOB: _Job | None = None  # the job a forked worker inherits


def _is_imuflow(est: Any) -> bool:
    return type(est).__module__.split(".")[0] == "imuflow" and not peers.is_peer(est)


def _run_many() -> Callable[..., Any] | None:
    # looked up per evaluation, not at import: imuflow.filters may be replaced (tests) or absent
    try:
        from imuflow.filters import run_many
    except ImportError:
        return None
    return run_many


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
    raise SpecError(f"Expected a filter with .run or a callable, got {est!r}.")


def _score(q: F64, job: _Job, ti: int, mag: bool) -> tuple[dict[str, float], float | None]:
    remove = (not mag) if job.heading_offset is None else job.heading_offset
    s = me.scored_errors(q[job.masks[ti]], job.refs[ti], remove_heading=remove)
    vals = {name: me.statistic(getattr(s, error), stat) for name, error, stat in job.metrics}
    return vals, s.heading_offset


def check_metrics(metrics: Sequence[str]) -> tuple[tuple[str, str, str], ...]:
    """``"total_p95"`` → ``("total_p95", "total", "p95")``; ``"heading"`` → RMSE."""
    out = []
    for name in metrics:
        error, _, stat = name.partition("_")
        try:
            ok = error in METRICS and bool(me.check_statistic(stat or "rmse"))
        except ImuflowError:
            ok = False
        if not ok:
            raise EvaluationError(
                f"Expected metrics like 'total', 'heading', 'inclination', 'total_mean', 'total_max' or "
                f"'total_p95', got {name!r}."
            )
        out.append((name, error, stat or "rmse"))
    if not out:
        raise EvaluationError("Expected at least one metric.")
    return tuple(out)


def _outcome(ci: int, ti: int, seconds: float, values: Any = None, offset: Any = None, error: Any = None):
    return {"ci": ci, "ti": ti, "values": values, "offset": offset, "seconds": seconds, "error": error}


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
        return _outcome(ci, ti, t1 - t0, vals, off)
    except Exception as e:  # reported by the caller (raised or recorded)
        return _outcome(ci, ti, time.perf_counter() - t0, error=f"{type(e).__name__}: {e}")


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
        recs = [dataclasses.replace(r, mag=None) for r in recs]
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
            out.append(_outcome(ci, ti, per, vals, off))
        except Exception as e:
            out.append(_outcome(ci, ti, per, error=f"{type(e).__name__}: {e}"))
    return out


def _grid_spec(job: _Job, cis: list[int]) -> list[dict[str, Any]] | None:
    """Every setting of one spec on every trial in one core call, scored in the core
    (``score_grid``: settings in SIMD lanes where the filter has a lane kernel, no orientation or
    error arrays back in Python). ``None`` when the spec is not an imuflow causal filter (the
    caller then runs ``run_many`` per setting)."""
    try:  # looked up per evaluation, as run_many (imuflow.filters may be replaced, in tests)
        from imuflow.filters import _Filter
    except ImportError:
        return None
    try:
        ests = [job.candidates[ci].spec.factory(**job.candidates[ci].params) for ci in cis]
    except Exception:
        return None
    if not ests or not all(isinstance(e, _Filter) for e in ests):
        return None
    if len({(type(e), e.frame) for e in ests}) != 1:
        return None
    c0 = job.candidates[cis[0]]
    recs = job.recordings
    mags = [_uses_mag(ests[0], c0.mag, r) for r in recs]
    remove = [(not m) if job.heading_offset is None else bool(job.heading_offset) for m in mags]
    runs = [
        (r.gyr, r.acc, r.mag if m else None, r.rate, r.timestamps) for r, m in zip(recs, mags, strict=True)
    ]
    refs = [(np.ascontiguousarray(r.quat, dtype=np.float64), np.ascontiguousarray(r.mask)) for r in recs]
    t0 = time.perf_counter()
    vals, offs, _, errs, _ = ests[0]._core.score_grid(
        [e.settings for e in ests], runs, refs, [(e, st) for _, e, st in job.metrics], remove
    )
    nr, nm = len(recs), len(job.metrics)
    per = (time.perf_counter() - t0) / max(len(cis) * nr, 1)
    vals = vals.reshape(len(cis), nr, nm)
    out = []
    for a, ci in enumerate(cis):
        for ti in range(nr):
            err = errs[a * nr + ti]
            if err is not None:
                out.append(_outcome(ci, ti, per, error=f"{type(err).__name__}: {err}"))
                continue
            values = {name: float(vals[a, ti, m]) for m, (name, _, _) in enumerate(job.metrics)}
            off = float(offs[a * nr + ti]) if remove[ti] else None
            out.append(_outcome(ci, ti, per, values, off))
    return out


def _intake(dataset: Any) -> tuple[list[Recording], dict[str, list[str]], list[str]]:
    """The recordings (distinct names), trial → groups, and the dataset's group order."""
    if isinstance(dataset, Recording):
        dataset = [dataset]
    elif isinstance(dataset, (str, bytes, os.PathLike)):
        raise SpecError(
            f"Expected `dataset` to be recordings or a Dataset, got the path {os.fsdecode(dataset)!r}; "
            "open it first, e.g. imuflow.datasets.open_dataset('broad', path)."
        )
    try:
        recs = list(dataset)
    except TypeError:
        raise SpecError(f"Expected `dataset` to be an iterable of Recording, got {dataset!r}.") from None
    if not recs:
        raise EvaluationError("Expected `dataset` to hold at least one recording, got none.")
    for r in recs:
        if not isinstance(r, Recording):
            raise SpecError(f"Expected `dataset` to yield Recording objects, got {type(r).__name__}.")
    names = [r.name or f"trial{i}" for i, r in enumerate(recs)]
    if len(set(names)) != len(names):
        raise EvaluationError("Expected the recordings of `dataset` to have distinct names.")
    recs = [r if r.name == n else dataclasses.replace(r, name=n) for r, n in zip(recs, names, strict=True)]
    if isinstance(dataset, Dataset):
        groups = dataset.groups()
        trial_groups = {n: [g for g, members in groups.items() if n in members] for n in names}
        order = list(groups)
    else:  # plain recordings: the groups they carry (Recording.meta["groups"])
        trial_groups = {n: list(r.meta.get("groups") or []) for n, r in zip(names, recs, strict=True)}
        order = []
    if not any(trial_groups.values()):
        trial_groups = {n: [UNGROUPED] for n in names}
    return recs, trial_groups, order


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
        :func:`~imuflow.evaluate.resolve`): imuflow filters, objects with ``run``, callables
        ``estimate(gyr, acc, mag, rate) -> quat``, ``(factory, grid)`` pairs, filter names.
    dataset
        Recordings with a reference ``quat``: a :class:`~imuflow.datasets.Dataset` (its groups
        are the result's groups, e.g. :func:`~imuflow.datasets.load_broad`), a list of
        :class:`~imuflow.recording.Recording` (groups from ``meta["groups"]``), or one recording.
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
        ``"raise"`` (default) stops after the runs with an :class:`EvaluationError` naming
        filter, parameters and trial of the first failure; ``"nan"`` records NaN values and the
        message in ``Results.runs``.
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
        raise EvaluationError(f"Expected `on_error` to be 'raise' or 'nan', got {on_error!r}.")
    if backend not in BACKENDS:
        raise EvaluationError(f"Expected `backend` to be one of {', '.join(BACKENDS)}, got {backend!r}.")
    mets = check_metrics(metrics)
    recs, trial_groups, group_order = _intake(dataset)
    specs = resolve(filters, grid)
    nw = _cpus() if workers is None else int(workers)
    if nw < 1:
        raise EvaluationError(f"Expected `workers` to be >= 1, got {workers}.")
    cands: list[_Candidate] = []
    for spec in specs:
        settings = spec.settings()
        m = mag if spec.mag is None else spec.mag
        # One worker runs the same core grid path on one thread; only threads and processes of
        # Python-level work become the calling thread.
        mode = _mode(spec, settings[0], backend)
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
            # Each spec's whole grid in one core call where it is an imuflow causal filter.
            rest: list[int] = []
            for sid in dict.fromkeys(id(cands[ci].spec) for ci in cis):
                mine = [ci for ci in cis if id(cands[ci].spec) == sid]
                scored = _grid_spec(job, mine)
                if scored is None:
                    rest += mine
                else:
                    add(scored)
            with ThreadPoolExecutor(max(1, min(2, len(rest)))) as ex:
                for part in ex.map(lambda ci: _run_many_candidate(job, ci, rm), rest):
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
    return _results(job, outs, wall, trial_groups, group_order)


def _results(
    job: _Job, outs: list[dict[str, Any]], wall: float, groups: dict[str, list[str]], order: list[str]
) -> Results:
    outs = sorted(outs, key=lambda o: (o["ci"], o["ti"]))
    names = [m[0] for m in job.metrics]
    rows: list[dict[str, Any]] = []
    runs: list[dict[str, Any]] = []
    params: dict[tuple[str, int], dict[str, Any]] = {}
    for o in outs:
        c, r = job.candidates[o["ci"]], job.recordings[o["ti"]]
        params[(c.spec.name, c.setting)] = dict(c.params)
        base = {
            "filter": c.spec.name,
            "setting": c.setting,
            "params": format_params(c.params),
            "trial": r.name,
        }
        vals = o["values"] or dict.fromkeys(names, float("nan"))
        rows += [{**base, "metric": k, "value": vals[k]} for k in names]
        runs.append({**base, "seconds": o["seconds"], "heading_offset": o["offset"], "error": o["error"]})
    return Results(rows, params, runs, groups, wall, order)


def _cpus() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)
