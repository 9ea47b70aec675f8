"""Bulk offline reprocessing: orientation or positions for a folder of recordings, on one machine
or a Dask cluster.

:func:`run_batch` (and ``imuflow batch DIR|GLOB --out DIR``) reads every recording
(:func:`imuflow.io.read_all`, any format in :data:`imuflow.io.FORMATS`), runs one filter on it
and writes one result file (:mod:`imuflow.io.results`) per input into the output folder. It
orchestrates only; the filters are the core's.

* **Resumable.** An input whose output exists is skipped (unless ``overwrite``). An output is
  written under a temporary name in its target folder (``.NAME.imuflow-tmp-…``) and published
  by a rename, without replacing an existing file unless ``overwrite``: a killed run never
  leaves a partial output, and a task run twice (a Dask retry) publishes once.
* **Failures are rows, not crashes.** A file that cannot be read or processed is reported in the
  :class:`BatchReport` (and the command's summary table); the others carry on. Failures are kept
  in a journal in the output folder: a rerun reports them again without retrying them while the
  input and the settings are unchanged (``retry_failed=True``, ``--retry-failed`` to retry).
* **Products.** ``product="orientation"`` (the filter) or ``"position"``
  (:func:`imuflow.position.track`: positions, velocity, stance samples, the stride table). A
  file of several sensors gives a folder named after it (``session/``), one result per sensor.
* **Bounded memory.** Causal filters stream: the input is read in chunks of ``chunk`` samples
  (:func:`imuflow.io.read_chunks`: npz and the result formats never hold more than two chunks:
  the next is read before the current is written, so a one-chunk file is written whole), each
  chunk goes through :meth:`~imuflow.filters.ComplementaryFilter.update` (the state and
  time base carry over) and is appended to the output; the file equals a one-shot run's.
  :class:`~imuflow.filters.OfflineEstimator` needs the whole recording and reads it whole.
* **One machine:** ``jobs`` worker processes (default: every CPU available), each with
  ``imuflow.set_num_threads(1)``. **A cluster:** ``client=`` a :class:`distributed.Client`
  (or ``scheduler="tcp://host:8786"``): one task per recording; the workers read the inputs and
  write the outputs themselves, so both paths must be reachable from every worker (a shared
  filesystem); a task whose worker dies is rerun elsewhere by Dask. See ``docs/batch.md``.

>>> import tempfile, pathlib
>>> import numpy as np
>>> import imuflow
>>> from imuflow.recording import Recording
>>> src, out = pathlib.Path(tempfile.mkdtemp()), pathlib.Path(tempfile.mkdtemp())
>>> rest = Recording(gyr=np.zeros((500, 3)), acc=np.tile([0.0, 0.0, 9.81], (500, 1)), rate=100.0)
>>> for name in ("a", "b"):
...     imuflow.io.write(src / f"{name}.npz", rest)
>>> _ = (src / "broken.npz").write_bytes(b"not a zip")
>>> report = run_batch(src, out, jobs=1)
>>> [(o.source.name, o.status) for o in report.outcomes]
[('a.npz', 'done'), ('b.npz', 'done'), ('broken.npz', 'failed')]
>>> sorted(p.name for p in out.iterdir())  # and the journal of failures
['.imuflow-failed.json', 'a.csv', 'b.csv']
>>> again = run_batch(src, out, jobs=1)  # resumed: nothing to do again
>>> [o.status for o in again.outcomes], "earlier run" in again.outcomes[2].error
(['skipped', 'skipped', 'failed'], True)
"""

from __future__ import annotations

import contextlib
import glob
import os
import shutil
import sys
import time
import uuid
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from imuflow.errors import ImuflowError

__all__ = ["BatchReport", "Job", "Outcome", "collect", "plan", "run_batch", "run_job"]

#: Samples per chunk when streaming (2¹⁸ ≈ 44 min at 100 Hz; a few tens of MB per chunk).
CHUNK = 1 << 18
#: The most worker processes ``jobs`` may ask for (as ``set_num_threads``' 1024 threads).
MAX_JOBS = 1024
#: Result formats an output can have, by ``--out-format`` name, and their file suffix.
OUT_SUFFIX = {"result-csv": ".csv", "result-parquet": ".parquet", "result-hdf5": ".h5"}
_TMP = ".imuflow-tmp-"


@dataclass(frozen=True)
class Job:
    """One input file and what to do with it (pickles: it travels to a worker)."""

    source: Path
    output: Path
    filter: Any
    format: str | None = None
    out_format: str = "result-csv"
    orientation: str = "quat"
    seq: str = "ZYX"
    degrees: bool = False
    signals: bool = True
    chunk: int = CHUNK
    overwrite: bool = False
    #: Options of :func:`imuflow.io.read_all` (``rate``, ``units``, ``sensors``, ...).
    read: dict[str, Any] = field(default_factory=dict)
    #: What is computed: ``"orientation"`` (the filter) or ``"position"``
    #: (:func:`imuflow.position.track`, with ``track`` its keyword arguments).
    product: str = "orientation"
    track: dict[str, Any] = field(default_factory=dict)
    #: With ``product="arm"``: the options of :func:`arm_result`.
    arm: dict[str, Any] = field(default_factory=dict)


#: What a batch can compute per recording.
PRODUCTS = ("orientation", "position", "arm")

#: Sensor names tried for each segment of an arm when the job's ``map`` does not name it.
SEGMENT_NAMES = {
    "trunk": ("trunk", "upper_back", "thorax", "sternum", "torso", "chest"),
    "upper_arm": ("upper_arm_{side}", "{side}_upper_arm", "upperarm_{side}", "upper_arm"),
    "forearm": ("forearm_{side}", "{side}_forearm", "lower_arm_{side}", "forearm"),
    "hand": ("hand_{side}", "{side}_hand", "hand"),
}


def segment_map(names: Sequence[str], side: str, given: dict[str, str] | None = None) -> dict[str, str]:
    """Segment → sensor name for one arm: ``given`` first, then by the names of
    :data:`SEGMENT_NAMES`; an error naming what is missing when there is no upper arm or forearm."""
    out = dict(given or {})
    for seg, sensor in out.items():
        if seg not in SEGMENT_NAMES:
            raise ImuflowError(f"Expected the segments of `map` among {list(SEGMENT_NAMES)}, got {seg!r}.")
        if sensor not in names:
            raise ImuflowError(f"The file has no sensor {sensor!r} (for {seg}); it has {', '.join(names)}.")
        twice = [s for s, n in out.items() if n == sensor and s != seg]
        if twice:
            raise ImuflowError(
                f"Expected one sensor per segment in `map`, got {sensor!r} for {seg} and {twice[0]}."
            )
    # a sensor given for one segment is not guessed for another by its name
    low = {n.lower(): n for n in names if n not in out.values()}
    for seg, patterns in SEGMENT_NAMES.items():
        if seg not in out:
            hit = next((low[x.format(side=side)] for x in patterns if x.format(side=side) in low), None)
            if hit is not None:
                out[seg] = hit
    missing = [s for s in ("upper_arm", "forearm") if s not in out]
    if missing:
        raise ImuflowError(
            f"No sensor found for {', '.join(missing)} ({side} arm); the file has {', '.join(names)}: "
            "name them (`map`, --map SEGMENT=SENSOR)."
        )
    return out


def arm_result(recs: Sequence[Any], job: Job) -> tuple[Any, Any, Any]:
    """One arm of a multi-sensor recording (``job.arm``: ``side``, ``map``, ``method``
    ``"auto"``/``"static"``, ``trunk_axis`` or ``forward``, ``nine_d``): each sensor's orientation
    by ``job.filter`` (6D unless ``nine_d``), :func:`imuflow.kinematics.calibrate` (or the static
    pose alone), ISB angles and positions. Returns the result file, the
    :class:`~imuflow.kinematics.ArmKinematics` and the :class:`~imuflow.kinematics.Calibration`."""
    import dataclasses

    from imuflow import kinematics as K
    from imuflow.io.results import ResultFile

    opts = dict(job.arm)
    side = str(opts.get("side", "right"))
    by_name = {r.name: r for r in recs}
    seg = segment_map(list(by_name), side, opts.get("map"))
    axis, forward = opts.get("trunk_axis"), opts.get("forward")
    if "trunk" in seg and axis is None and forward is None:
        raise ImuflowError(
            f"The trunk sensor {seg['trunk']!r} needs `trunk_axis` (its axis pointing forward out of the "
            "chest, in its own frame; --trunk-axis) or `forward` (the global direction the subject faces)."
        )
    chosen = {s: by_name[n] for s, n in seg.items()}
    if not opts.get("nine_d", False):  # 6D: calibrate finds the sensors' relative headings
        chosen = {s: dataclasses.replace(r, mag=None) for s, r in chosen.items()}
    model = K.ArmModel(side=side)
    q = K.orientations(chosen, job.filter)
    if opts.get("method", "auto") == "static":
        cal = K.calibrate_static(
            q, K.still_window(chosen, 1.0), model=model, trunk_axis=axis, forward=forward
        )
    else:
        cal = K.calibrate(chosen, q, model=model, trunk_axis=axis, forward=forward)
    kin = K.arm_kinematics(cal.segments(q), model)
    meta = {
        "source": str(job.source),
        "side": side,
        "sensors": seg,
        "calibration": {"method": cal.method, "notes": list(cal.notes), "mounts": dict(cal.mounts)},
    }
    rf = ResultFile.of(chosen["upper_arm"], None, joints=kin, signals=False, meta=meta)
    rf.settings = {"product": "arm", "orientation": _describe(job.filter), **{k: v for k, v in opts.items()}}
    return rf, kin, cal


def position_result(rec: Any, job: Job) -> tuple[Any, Any]:
    """The result file of :func:`imuflow.position.track` on one recording (positions, velocity,
    zero-velocity samples, the stride table and the tracker's findings in ``meta``), and the
    :class:`~imuflow.position.TrackResult`; with ``method="dedrift"`` the orientation comes from
    ``job.filter``."""
    import dataclasses

    import numpy as np

    from imuflow import position
    from imuflow.io.results import ResultFile

    opts = dict(job.track)
    res = None
    if opts.get("method") == "dedrift" and "quat" not in opts:
        res = job.filter.copy().run(rec)
        opts["quat"] = res.quat
    tr = position.track(
        rec.gyr, rec.acc, rec.mag, rate=rec.rate, timestamps=None if rec.rate else rec.time, **opts
    )
    strides = {f.name: np.asarray(getattr(tr.strides, f.name)) for f in dataclasses.fields(tr.strides)}
    settings: dict[str, Any] = {"product": "position"}
    for k, v in opts.items():
        if k == "quat":
            settings["orientation"] = _describe(job.filter)
        elif dataclasses.is_dataclass(v) and not isinstance(v, type):
            settings[k] = dataclasses.asdict(v)
        else:
            settings[k] = v
    meta = {"source": str(job.source), "strides": strides, "track": dict(tr.info)}
    rf = ResultFile.of(rec, res, track=tr, signals=job.signals, meta=meta)
    rf.settings = settings
    return rf, tr


@dataclass
class Outcome:
    """What happened to one input: ``status`` is ``"done"``, ``"skipped"`` (its output existed)
    or ``"failed"`` (``error`` says why)."""

    source: Path
    output: Path
    status: str
    recordings: int = 0
    samples: int = 0
    seconds: float = 0.0
    error: str = ""
    warnings: list[tuple[str, str]] = field(default_factory=list)
    """The reader's and the products' warnings about this input (class name, text), issued
    again in the process that runs the batch: a worker's own would print with its file:line."""


@dataclass
class BatchReport:
    """The outcome of every input, in input order."""

    outcomes: list[Outcome] = field(default_factory=list)
    seconds: float = 0.0

    def count(self, status: str) -> int:
        return sum(o.status == status for o in self.outcomes)

    @property
    def failed(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.status == "failed"]

    @property
    def ok(self) -> bool:
        """Every input was processed (now or before)."""
        return not self.failed

    def table(self, all_rows: bool = False) -> str:
        """A plain-text summary: the counts, then one row per failed input (every input with
        ``all_rows``)."""
        done = [o for o in self.outcomes if o.status == "done"]
        samples = sum(o.samples for o in done)
        lines = [
            f"{len(self.outcomes)} input(s): {len(done)} done, {self.count('skipped')} skipped "
            f"(output exists), {len(self.failed)} failed; {samples} samples in {self.seconds:.1f} s"
        ]
        rows = self.outcomes if all_rows else self.failed
        if rows:
            width = max(len(str(o.source)) for o in rows)
            lines.append(f"{'input':<{width}}  {'status':<7}  detail")
            for o in rows:
                detail = o.error if o.status == "failed" else str(o.output)
                lines.append(f"{o.source!s:<{width}}  {o.status:<7}  {detail}")
        return "\n".join(lines)


# ----- which files, which outputs ------------------------------------------------------------------
def _reader_suffixes(format: str | None) -> set[str]:
    from imuflow.io import FORMATS

    fmts = [FORMATS[format]] if format is not None and format in FORMATS else FORMATS.values()
    return {s for f in fmts for s in f.suffixes}


def collect(
    inputs: str | os.PathLike[str] | Sequence[str | os.PathLike[str]], format: str | None = None
) -> tuple[list[Path], Path]:
    """The input files of ``inputs`` (a folder: its files with a known suffix; a glob pattern,
    ``**`` recursive; or a list of files) and the folder their output names are relative to.

    Hidden files (``.name``) are left out, so are files under an ``.imuflow-tmp-`` name.
    """
    if isinstance(inputs, (str, os.PathLike)):
        text = os.fspath(inputs)
        p = Path(text)
        if p.is_dir():
            suffixes = _reader_suffixes(format)
            files = [f for f in p.iterdir() if f.is_file() and f.suffix.lower() in suffixes]
            return sorted(f for f in files if not f.name.startswith(".")), p
        if glob.has_magic(text):
            fixed: list[str] = []
            for part in Path(text).parts:
                if glob.has_magic(part):
                    break
                fixed.append(part)
            base = Path(*fixed) if fixed else Path(".")
            files = [Path(f) for f in glob.glob(text, recursive=True)]
            files = [f for f in files if f.is_file() and not f.name.startswith(".")]
            return sorted(files), base
        if p.is_file():
            return [p], p.parent
        raise ImuflowError(
            f"Expected `inputs` to be a folder, a glob pattern or a file, got {text!r} (not found)."
        )
    files = [Path(os.fspath(f)) for f in inputs]
    missing = [str(f) for f in files if not f.is_file()]
    if missing:
        raise ImuflowError(f"Expected `inputs` to be existing files, got {missing[:3]} (not found).")
    common = Path(os.path.commonpath([str(f.resolve().parent) for f in files])) if files else Path(".")
    return [f.resolve() for f in files], common


def plan(
    files: Sequence[Path], base: Path, out_dir: Path, out_format: str = "result-csv"
) -> list[tuple[Path, Path]]:
    """``(input, output)`` pairs: the output mirrors the input's path below ``base`` in
    ``out_dir``, with the result suffix in place of the input's (kept, when two inputs
    would otherwise share an output: ``a.csv.parquet`` and ``a.npz.parquet``)."""
    if out_format not in OUT_SUFFIX:
        raise ImuflowError(f"Expected `out_format` to be one of {sorted(OUT_SUFFIX)}, got {out_format!r}.")
    suffix = OUT_SUFFIX[out_format]
    out_dir = Path(out_dir)
    rel = []
    for f in files:
        try:
            rel.append(f.resolve().relative_to(base.resolve()))
        except ValueError:
            rel.append(Path(f.name))
    stems = [r.with_suffix(suffix) for r in rel]
    clash = {s for s in stems if stems.count(s) > 1}
    return [
        (f, out_dir / (r.with_name(r.name + suffix) if s in clash else s))
        for f, r, s in zip(files, rel, stems, strict=True)
    ]


# ----- one job -----------------------------------------------------------------------------------------
def _tmp_name(output: Path) -> Path:
    return output.with_name(f".{output.name}{_TMP}{os.getpid()}-{uuid.uuid4().hex[:8]}")


def _publish(tmp: Path, output: Path, overwrite: bool) -> bool:
    """Moves ``tmp`` to ``output`` atomically; without ``overwrite`` never replaces an existing
    output (returns False then: another attempt of the same job finished first)."""
    if overwrite:
        if tmp.is_dir() and output.is_dir():
            trash = _tmp_name(output)
            os.replace(output, trash)
            os.replace(tmp, output)
            shutil.rmtree(trash, ignore_errors=True)
        else:
            os.replace(tmp, output)
        return True
    if tmp.is_dir():
        try:
            os.rename(tmp, output)  # fails on an existing, non-empty folder
            return True
        except OSError:
            if output.exists():
                return False
            raise
    try:
        os.link(tmp, output)  # atomic and never replaces: a hard link fails if `output` exists
    except FileExistsError:
        return False
    except OSError:  # a filesystem without hard links
        if output.exists():
            return False
        os.replace(tmp, output)
        return True
    tmp.unlink()
    return True


def _remove(p: Path) -> None:
    """Removes a temporary file or folder if it is there (cleanup never hides the real error)."""
    if p.is_dir():
        shutil.rmtree(p, ignore_errors=True)
    elif os.path.lexists(p):
        with contextlib.suppress(OSError):
            p.unlink()


def _describe(f: Any) -> dict[str, Any]:
    from imuflow.io.results import describe

    return describe(f)


def _with_last(items: Iterable[Any]) -> Iterator[tuple[Any, bool]]:
    """Each item with whether it is the last (read one ahead)."""
    it = iter(items)
    try:
        cur = next(it)
    except StopIteration:
        return
    for nxt in it:
        yield cur, False
        cur = nxt
    yield cur, True


def _stream(job: Job, tmp: Path, recs: Iterable[Any], seen: Callable[[Any, Any], None] | None = None) -> int:
    """Runs the filter over chunks of one recording, appending each to ``tmp``; ``seen(chunk,
    result)`` is called on each (the command line's summary)."""
    from imuflow.filters import OfflineEstimator
    from imuflow.io.results import ResultFile, open_writer

    f = job.filter.copy()
    settings = _describe(job.filter)
    n = 0
    with open_writer(
        tmp, format=job.out_format, orientation=job.orientation, seq=job.seq, degrees=job.degrees
    ) as w:
        for i, (rec, last) in enumerate(_with_last(recs)):
            if isinstance(f, OfflineEstimator):
                res = f.run(rec)
            else:
                res = f.run(rec) if i == 0 else f.update(rec)
            rf = ResultFile.of(rec, res, signals=job.signals, meta={"source": str(job.source)})
            rf.settings = settings
            w.append(rf, last=last)
            if seen is not None:
                seen(rec, res)
            n += len(rec)
    return n


def run_job(job: Job) -> Outcome:
    """Processes one input into its output (see the module docs); never raises for a bad file.
    Warnings of :mod:`imuflow.errors` are kept in ``Outcome.warnings``, not shown."""
    import warnings

    from imuflow.errors import ImuflowWarning

    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always", ImuflowWarning)
        out = _run_job(job)
    for w in seen:
        if isinstance(w.message, ImuflowWarning):
            out.warnings.append((type(w.message).__name__, str(w.message)))
        else:  # not about the data: shown as usual
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    return out


def _reissue(o: Outcome) -> None:
    """Issues the warnings an input's job kept (:func:`run_job`) in this process."""
    import warnings

    from imuflow import errors

    for name, text in o.warnings:
        category = getattr(errors, name, None)
        if not (isinstance(category, type) and issubclass(category, errors.ImuflowWarning)):
            category = errors.ImuflowWarning
        warnings.warn(text, category, stacklevel=2)


def _run_job(job: Job) -> Outcome:
    from imuflow import io
    from imuflow.filters import OfflineEstimator

    t0 = time.perf_counter()
    out = Outcome(job.source, job.output, "done")
    if _finished(job.output) and not job.overwrite:
        out.status = "skipped"
        return out
    tmp = _tmp_name(job.output)
    target = job.output
    try:
        job.output.parent.mkdir(parents=True, exist_ok=True)
        fmt = io.FORMATS[job.format or io.guess_format(job.source)]
        io.check_options(fmt, job.source, job.read)
        causal = not isinstance(job.filter, OfflineEstimator) and job.product == "orientation"
        if fmt.chunks is not None and causal and (fmt.chunk_options or not job.read):
            out.samples = _stream(job, tmp, fmt.chunks(job.source, job.chunk, **job.read))
            out.recordings = 1
        else:
            recs = fmt.read_all(job.source, **job.read)
            if not recs:
                raise ImuflowError(f"The file {str(job.source)!r} holds no recording.")
            if job.product == "arm":  # one result for the file: the arm of its sensors
                from imuflow.io.results import write_result

                rf = arm_result(recs, job)[0]
                write_result(tmp, rf, format=job.out_format, orientation=job.orientation, seq=job.seq,
                             degrees=job.degrees)  # fmt: skip
                out.samples, out.recordings = len(rf), len(recs)
            elif len(recs) == 1:
                out.samples = _one(job, tmp, recs[0], causal)
            else:  # several sensors: a folder named after the input, one result per sensor
                target = folder_of(job.output)
                tmp = _tmp_name(target)
                tmp.mkdir()
                names = _sensor_names([r.name for r in recs])
                suffix = OUT_SUFFIX[job.out_format]
                for name, rec in zip(names, recs, strict=True):
                    out.samples += _one(job, tmp / f"{name}{suffix}", rec, causal)
            out.recordings = len(recs)
        out.output = target
        if not _publish(tmp, target, job.overwrite):
            out.status = "skipped"
    except OSError as e:  # the output's folder or device: name the output, not a temporary file
        out.status, out.error = "failed", f"{type(e).__name__}: cannot write {target}: {e.strerror or e}"
    except Exception as e:  # a bad file is a row of the report, never the end of the batch
        out.status, out.error = "failed", f"{type(e).__name__}: {e}".replace(str(tmp), str(target))
    finally:
        _remove(tmp)
    out.seconds = time.perf_counter() - t0
    return out


def _one(job: Job, path: Path, rec: Any, causal: bool) -> int:
    """One recording's product written to ``path``; returns its samples."""
    from imuflow import io
    from imuflow.io.results import write_result

    if job.product == "position":
        rf = position_result(rec, job)[0]
        write_result(
            path, rf, format=job.out_format, orientation=job.orientation, seq=job.seq, degrees=job.degrees
        )
        return len(rec)
    return _stream(job, path, io.slice_recording(rec, job.chunk) if causal else [rec])


def folder_of(output: Path) -> Path:
    """Where the results of a file of several sensors go: a folder named like the output file
    without its suffix (``session.csv`` → ``session/``)."""
    return output.with_suffix("")


def _finished(output: Path) -> bool:
    return output.exists() or folder_of(output).is_dir()


def _sensor_names(names: list[str]) -> list[str]:
    clean = [
        "".join(c if c.isalnum() or c in "-_." else "_" for c in n) or f"sensor{i}"
        for i, n in enumerate(names)
    ]
    return [f"{i:02d}_{c}" if clean.count(c) > 1 else c for i, c in enumerate(clean)]


# ----- many jobs -------------------------------------------------------------------------------------------
def _init_worker() -> None:
    import imuflow

    imuflow.set_num_threads(1)  # the processes are the parallelism


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _local(
    jobs: list[Job], n: int, tick: Callable[[Outcome], None], work: Callable[[Job], Outcome] = run_job
) -> list[Outcome]:
    if n <= 1 or len(jobs) <= 1:
        out = []
        for j in jobs:
            out.append(work(j))
            tick(out[-1])
        return out
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    done: dict[int, Outcome] = {}

    def pool(workers: int) -> ProcessPoolExecutor:
        import multiprocessing as mp

        ctx = mp.get_context("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
        return ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker)

    with pool(min(n, len(jobs))) as p:
        futures = {p.submit(work, j): i for i, j in enumerate(jobs)}
        for fut in as_completed(futures):
            try:
                done[futures[fut]] = fut.result()
            except BrokenProcessPool:  # a worker died (not a Python error): its jobs are lost
                continue
            tick(done[futures[fut]])
    # A dead worker breaks the whole pool, so the jobs in flight with it are rerun one per pool:
    # the one that kills its process is then reported, the others are processed.
    for i in [i for i in range(len(jobs)) if i not in done]:
        with pool(1) as p:
            try:
                done[i] = p.submit(work, jobs[i]).result()
            except BrokenProcessPool:
                done[i] = Outcome(jobs[i].source, jobs[i].output, "failed", error="its worker process died")
        tick(done[i])
    return [done[i] for i in range(len(jobs))]


def _dask(jobs: list[Job], client: Any, retries: int, tick: Callable[[Outcome], None]) -> list[Outcome]:
    from distributed import as_completed

    # One task per recording, keyed by its output (pure=False: reruns are real reruns). A task
    # whose worker dies is rescheduled by Dask on another (up to the scheduler's
    # `allowed-failures`); `retries` reruns tasks that raised, which run_job never does for a
    # bad file, only for a failure of the machinery (e.g. a full disk while importing).
    futures = {
        client.submit(run_job, j, key=f"imuflow-batch-{uuid.uuid4().hex}", pure=False, retries=retries): i
        for i, j in enumerate(jobs)
    }
    done: dict[int, Outcome] = {}
    for fut in as_completed(futures):
        i = futures[fut]
        try:
            done[i] = fut.result()
        except Exception as e:  # KilledWorker, a worker without imuflow, ...
            done[i] = Outcome(jobs[i].source, jobs[i].output, "failed", error=f"{type(e).__name__}: {e}")
        tick(done[i])
    return [done[i] for i in range(len(jobs))]


def _sweep(outputs: list[Path]) -> None:
    """Removes the temporary files a killed worker left next to these outputs."""
    for folder in {o.parent for o in outputs}:
        if folder.is_dir():
            names = {o.name for o in outputs if o.parent == folder}
            for p in folder.iterdir():
                if p.name.startswith(".") and _TMP in p.name and p.name[1:].split(_TMP)[0] in names:
                    _remove(p)


def run_batch(
    inputs: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    out_dir: str | os.PathLike[str],
    *,
    filter: Any = None,
    format: str | None = None,
    out_format: str = "result-csv",
    orientation: str = "quat",
    seq: str = "ZYX",
    degrees: bool = False,
    signals: bool = True,
    overwrite: bool = False,
    jobs: int | None = None,
    client: Any = None,
    scheduler: str | None = None,
    retries: int = 1,
    chunk: int = CHUNK,
    progress: bool | None = None,
    read: dict[str, Any] | None = None,
    product: str = "orientation",
    track: dict[str, Any] | None = None,
    arm: dict[str, Any] | None = None,
    retry_failed: bool = False,
) -> BatchReport:
    """Runs ``filter`` (default :class:`~imuflow.filters.ComplementaryFilter()`) over every
    recording of ``inputs`` and writes one result per input into ``out_dir``.

    Parameters
    ----------
    inputs : folder, glob pattern or list of files
        See :func:`collect`; ``format`` forces the input format (default: guessed per file).
    out_dir : folder
        Created if needed; outputs mirror the inputs' names (:func:`plan`).
    out_format, orientation, seq, degrees, signals
        The result files (:func:`imuflow.io.write_result`): ``"result-csv"`` (default),
        ``"result-parquet"`` or ``"result-hdf5"``; ``signals=False`` leaves the input out.
    overwrite : bool
        Replace existing outputs (default: skip their inputs).
    jobs : int, optional
        Worker processes on this machine (default: every CPU available; 1 runs in this process;
        at most :data:`MAX_JOBS`).
    client, scheduler
        A :class:`distributed.Client`, or the address of a Dask scheduler to connect to: run
        there instead, one task per input (``jobs`` is then ignored).
    retries : int
        Dask reruns of a task that raised (default 1).
    chunk : int
        Samples per chunk for causal filters (memory bound), default :data:`CHUNK`.
    progress : bool, optional
        A progress bar (tqdm) on stderr; default: when stderr is a terminal.
    read : dict, optional
        Options of :func:`imuflow.io.read_all` for every input (``rate`` for files without
        timestamps, ``units``, ...).
    product : {"orientation", "position", "arm"}
        What is computed: the filter's orientation (default), positions by
        :func:`imuflow.position.track` (keyword arguments ``track``; ``filter`` then gives the
        orientation of ``method="dedrift"``), or one arm's joint angles and positions from a
        file of several sensors (:func:`arm_result`, options ``arm``; ``filter`` gives each
        sensor's orientation).
    retry_failed : bool
        Inputs that failed in an earlier run into the same ``out_dir`` (its journal,
        ``.imuflow-failed.json``) are reported again without a new attempt, unless the input or
        the settings changed since; ``retry_failed=True`` tries them again.
    """
    from imuflow.filters import ComplementaryFilter, OfflineEstimator, _Filter
    from imuflow.io.results import _check_orientation

    t0 = time.perf_counter()
    if filter is None:
        filter = ComplementaryFilter()
    if not isinstance(filter, (_Filter, OfflineEstimator)):
        raise ImuflowError(f"Expected `filter` to be an imuflow filter, got {filter!r}.")
    _check_orientation(orientation, seq)
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise ImuflowError(f"Expected `chunk` to be a positive integer, got {chunk!r}.")
    if jobs is not None and (
        not isinstance(jobs, int) or isinstance(jobs, bool) or not 1 <= jobs <= MAX_JOBS
    ):
        raise ImuflowError(f"Expected `jobs` to be an integer from 1 to {MAX_JOBS}, got {jobs!r}.")
    from imuflow.io import FORMATS, formats

    if format is not None and format not in FORMATS:
        raise ImuflowError(f"Expected `format` to be one of {formats()}, got {format!r}.")
    if product not in PRODUCTS:
        raise ImuflowError(f"Expected `product` to be one of {list(PRODUCTS)}, got {product!r}.")
    for name, opts in (("read", read), ("track", track), ("arm", arm)):
        if opts is not None and not isinstance(opts, dict):
            raise ImuflowError(f"Expected `{name}` to be a dict of options, got {type(opts).__name__}.")
    if not isinstance(retry_failed, bool):
        raise ImuflowError(f"Expected `retry_failed` to be a bool, got {retry_failed!r}.")
    out = Path(os.fspath(out_dir))
    files, base = collect(inputs, format)
    out_abs = out.resolve()
    files = [f for f in files if out_abs not in f.resolve().parents]  # never our own outputs
    pairs = plan(files, base, out, out_format)
    job_list = [
        Job(
            src,
            dst,
            filter,
            format,
            out_format,
            orientation,
            seq,
            degrees,
            signals,
            chunk,
            overwrite,
            dict(read or {}),
            product,
            dict(track or {}),
            dict(arm or {}),
        )
        for src, dst in pairs
    ]
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ImuflowError(f"Cannot create the output folder {str(out)!r}: {e.strerror or e}.") from None
    bar = _bar(len(job_list), progress)

    failures = 0

    def tick(o: Outcome) -> None:
        nonlocal failures
        _reissue(o)
        if bar is not None:
            if o.status == "failed":
                failures += 1
                bar.set_postfix_str(f"{failures} failed", refresh=False)
            bar.update(1)

    # Finished inputs are skipped here already, so they cost neither a process nor a task.
    journal = _Journal(out)
    outcomes: dict[int, Outcome] = {}
    todo = []
    for i, j in enumerate(job_list):
        if not overwrite and _finished(j.output):
            outcomes[i] = Outcome(j.source, j.output, "skipped")
        elif not retry_failed and (before := journal.failed_before(j)) is not None:
            outcomes[i] = Outcome(
                j.source,
                j.output,
                "failed",
                error=f"{before} (in an earlier run; --retry-failed tries again)",
            )
        else:
            todo.append(i)
    if bar is not None:
        bar.update(len(outcomes))
    pending = [job_list[i] for i in todo]
    own_client = None
    try:
        if client is None and scheduler is not None:
            try:
                from distributed import Client
            except ImportError:
                raise ImuflowError(
                    "A Dask scheduler needs dask.distributed: pip install 'imuflow[batch]'."
                ) from None
            try:
                client = own_client = Client(scheduler, timeout=30)
            except (OSError, TimeoutError) as e:
                raise ImuflowError(f"Cannot reach the Dask scheduler at {scheduler!r}: {e}") from None
        if client is not None:
            results = _dask(pending, client, retries, tick)
        else:
            results = _local(pending, jobs or _cpus(), tick)
    finally:
        if bar is not None:
            bar.close()
        if own_client is not None:
            own_client.close()
        _sweep([p for j in job_list for p in (j.output, folder_of(j.output))])
    outcomes.update(zip(todo, results, strict=True))
    journal.record([(job_list[i], outcomes[i]) for i in todo])
    return BatchReport([outcomes[i] for i in range(len(job_list))], time.perf_counter() - t0)


class _Journal:
    """The failures of earlier runs into one output folder, so that a rerun does not retry them
    (a failure stands while the input file and the job's settings are unchanged)."""

    NAME = ".imuflow-failed.json"

    def __init__(self, out: Path) -> None:
        import json

        self.path = out / self.NAME
        try:
            self.entries: dict[str, Any] = json.loads(self.path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            self.entries = {}

    @staticmethod
    def _key(job: Job) -> str:
        import hashlib
        import json

        what = {
            "product": job.product,
            "filter": _describe(job.filter),
            "format": job.format,
            "out_format": job.out_format,
            "read": job.read,
            "track": job.track,
            "arm": job.arm,
        }
        return hashlib.sha256(json.dumps(what, sort_keys=True, default=repr).encode()).hexdigest()[:16]

    @staticmethod
    def _stamp(p: Path) -> list[int]:
        try:
            st = p.stat()
        except OSError:
            return []
        return [st.st_size, st.st_mtime_ns]

    def failed_before(self, job: Job) -> str | None:
        e = self.entries.get(str(job.source.resolve()))
        if e and e.get("key") == self._key(job) and e.get("stamp") == self._stamp(job.source):
            return str(e.get("error", "failed"))
        return None

    def record(self, done: list[tuple[Job, Outcome]]) -> None:
        import json

        changed = False
        for job, o in done:
            src = str(job.source.resolve())
            if o.status == "failed":
                self.entries[src] = {
                    "error": o.error,
                    "key": self._key(job),
                    "stamp": self._stamp(job.source),
                }
                changed = True
            elif self.entries.pop(src, None) is not None:
                changed = True
        for gone in [k for k in self.entries if not os.path.exists(k)]:
            del self.entries[gone]
            changed = True
        if not changed:
            return
        with contextlib.suppress(OSError):  # the journal only saves time; a read-only folder loses it
            if not self.entries:
                self.path.unlink(missing_ok=True)
                return
            tmp = _tmp_name(self.path)
            tmp.write_text(json.dumps(self.entries, indent=1), encoding="utf-8")
            os.replace(tmp, self.path)


def _bar(total: int, progress: bool | None) -> Any:
    show = sys.stderr.isatty() if progress is None else progress
    if not show:
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    with contextlib.suppress(Exception):
        return tqdm(total=total, unit="rec", file=sys.stderr, dynamic_ncols=True, desc="imuflow batch")
    return None
