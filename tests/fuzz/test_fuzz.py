"""Hostile-input fuzzing of every public function (issue 17).

Every public name (``imuflow.__all__`` and each public submodule's ``__all__``) is either in the
call table (``fuzz_table.TABLE``: a valid baseline call) or listed with its reason in
``fuzz_table.NOT_CALLED``. Hypothesis draws, per function, which argument to replace and by
which hostile value (wrong shapes, dtypes and layouts, empty, one row, NaN/inf, ±1e300 and
1e-300, the largest double in one element or in all, −1.7e-158 (whose square is subnormal),
zeros, big-endian, object/complex/string/float16/uint8 arrays, a row fewer or more than the
call's other arrays, an all-NaN array or one NaN row, −0.0, read-only, 0-d and (N, 3, 1); for
scalars 0, −0.0, −1, ±inf, NaN, ±1e300, 1e-300, 10⁹, 10³⁰, a fraction for an integer, complex,
0-d arrays, bool, None, strings; for strings padded and NUL-terminated names). Each call runs in
a worker process started with ``spawn`` (``fuzz_worker.serve``) with a timeout, so an abort or a
hang is a reported failure, not a dead test run. Invariants: no abort, no hang; every exception
an ``ImuflowError`` whose message names an argument of the call (never "internal error"); finite
input gives finite output (except the documented NaN results in ``fuzz_worker.NAN_OK``);
quaternion results are unit; inputs are never mutated.

Runs in bounded time: ``IMUFLOW_FUZZ_EXAMPLES`` examples per function (default 12, derandomised
so CI is reproducible); ``HYPOTHESIS_PROFILE=thorough`` or a larger count explores further.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import re
import types
import warnings
from typing import Any

import fuzz_files
import fuzz_table
import fuzz_worker
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import imuflow

EXAMPLES = int(os.environ.get("IMUFLOW_FUZZ_EXAMPLES", "12"))
TIMEOUT = float(os.environ.get("IMUFLOW_FUZZ_TIMEOUT", "30"))


class Worker:
    """One spawned child serving calls; restarted after a crash or a hang."""

    def __init__(self, timeout: float = TIMEOUT, target: Any = None) -> None:
        self.proc: Any = None
        self.conn: Any = None
        self.timeout = timeout
        self.target = target or fuzz_worker.serve

    def start(self) -> None:
        ctx = mp.get_context("spawn")
        parent, child = ctx.Pipe()
        self.proc = ctx.Process(target=self.target, args=(child,), daemon=True)
        self.proc.start()
        child.close()  # so that a dead worker reads as end-of-file at once
        self.conn = parent
        if not parent.poll(120) or parent.recv() != "ready":
            raise RuntimeError("the fuzz worker did not start")

    def call(self, spec: dict[str, Any]) -> dict[str, Any]:
        if self.proc is None or not self.proc.is_alive():
            self.start()
        self.conn.send(spec)
        if self.conn.poll(self.timeout):
            try:
                return self.conn.recv()
            except EOFError:  # the worker died: wait for its exit code
                self.proc.join(10)
        alive = self.proc.is_alive()
        code = self.proc.exitcode
        self.stop()
        what = f"hang (no answer in {self.timeout} s)" if alive else f"process died (exit code {code})"
        return {"key": spec["key"], "arg": spec.get("arg"), "kind": spec.get("kind"), "problems": [what]}

    def stop(self) -> None:
        if self.proc is not None:
            if self.proc.is_alive():
                self.proc.kill()
            self.proc.join(5)
        self.proc = None


def serving(target: Any = None) -> Any:
    """A module-scoped fixture: a :class:`Worker` running ``target``, stopped after the module."""

    @pytest.fixture(scope="module")
    def fixture() -> Any:
        w = Worker(target=target)
        yield w
        if w.proc is not None and w.proc.is_alive():
            w.conn.send(None)
            w.proc.join(5)
        w.stop()

    return fixture


worker = serving()


def public_names() -> set[str]:
    """Every public name: the package's and each public submodule's ``__all__``."""
    names = set()
    for n in imuflow.__all__:
        obj = getattr(imuflow, n)
        if isinstance(obj, types.ModuleType):
            for m in getattr(obj, "__all__", []):
                if not isinstance(getattr(obj, m), types.ModuleType):
                    names.add(f"{n}.{m}")
        else:
            names.add(n)
    return names


def covered(name: str) -> bool:
    short = name.split(".")[-1]
    return (
        name in fuzz_table.TABLE
        or name in fuzz_files.CALLS
        or short in fuzz_table.TABLE
        or short in fuzz_table.NOT_CALLED
        or (name in fuzz_table.NOT_CALLED)
    )


def test_every_public_name_is_covered() -> None:
    missing = sorted(n for n in public_names() if not covered(n))
    assert not missing, f"public names neither fuzzed nor listed in NOT_CALLED: {missing}"


def _slots(key: str) -> list[Any]:
    """The arguments of the baseline call that can be mutated (built in this process)."""
    fx = _fixtures()
    _, args, kwargs = fuzz_table.TABLE[key].build(fx)
    out: list[Any] = [i for i, a in enumerate(args) if fuzz_worker.mutations_for(a)]
    out += [k for k, v in kwargs.items() if fuzz_worker.mutations_for(v)]
    return out


_FX: list[Any] = []


def _fixtures() -> Any:
    if not _FX:
        _FX.append(fuzz_table.Fixtures())
    return _FX[0]


def _base(key: str, slot: Any) -> Any:
    _, args, kwargs = fuzz_table.TABLE[key].build(_fixtures())
    return args[slot] if isinstance(slot, int) else kwargs[slot]


def _report(v: dict[str, Any]) -> str:
    return f"{v['key']}({v.get('arg')} ← {v.get('kind')}): " + "; ".join(v["problems"])


def _known(report: str) -> str | None:
    return next((why for pat, why in fuzz_worker.KNOWN.items() if re.match(pat, report)), None)


def _check(found: list[str]) -> None:
    """Fails on any finding not in ``fuzz_worker.KNOWN``; warns with the known ones."""
    new = [f for f in found if _known(f) is None]
    known = sorted({f"{_known(f)}: {f.split(':')[0]}" for f in found if _known(f) is not None})
    if known:
        warnings.warn("known, not fixed:\n" + "\n".join(known), stacklevel=2)
    assert not new, f"{len(new)} findings:\n" + "\n".join(sorted(set(new)))


@pytest.mark.parametrize("key", sorted(fuzz_table.TABLE))
def test_baseline_call_is_valid(key: str, worker: Worker) -> None:
    v = worker.call({"key": key})
    assert not v["problems"], _report(v)
    assert "raised" not in v, f"{key}: the baseline call raised {v['raised']}"


@pytest.mark.parametrize("key", sorted(fuzz_table.TABLE))
def test_hostile_arguments(key: str, worker: Worker) -> None:
    slots = _slots(key)
    if not slots:
        pytest.skip("no argument to mutate")
    found: list[str] = []

    @settings(
        max_examples=EXAMPLES,
        derandomize=True,
        deadline=None,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(st.data())
    def run(data: st.DataObject) -> None:
        slot = data.draw(st.sampled_from(slots), label="argument")
        kind = data.draw(st.sampled_from(fuzz_worker.mutations_for(_base(key, slot))), label="mutation")
        where = data.draw(st.integers(0, 1000), label="element")
        v = worker.call({"key": key, "arg": slot, "kind": kind, "where": where})
        if v["problems"]:
            found.append(_report(v))

    run()
    _check(found)


def test_every_mutation_of_every_argument_once(worker: Worker) -> None:
    """Exhaustive over (function, argument, mutation) with the first element: the systematic
    complement of the random draws (each call a few ms in the worker)."""
    if os.environ.get("IMUFLOW_FUZZ_EXHAUSTIVE", "1") == "0":
        pytest.skip("IMUFLOW_FUZZ_EXHAUSTIVE=0")
    found = []
    for key in sorted(fuzz_table.TABLE):
        for slot in _slots(key):
            for kind in fuzz_worker.mutations_for(_base(key, slot)):
                v = worker.call({"key": key, "arg": slot, "kind": kind, "where": 0})
                if v["problems"]:
                    found.append(_report(v))
    _check(found)


def test_worker_reports_a_crash_and_a_hang() -> None:
    """The harness itself: a broken entry, a dead and a silent worker are reported, and the
    next call still runs (in a fresh worker)."""
    w = Worker(timeout=3.0)
    assert "harness error" in w.call({"key": "__no_such__"})["problems"][0]
    assert "died" in w.call({"key": "__abort__"})["problems"][0]
    assert "hang" in w.call({"key": "__hang__"})["problems"][0]
    assert w.call({"key": "rotation.normalize"})["problems"] == []
    w.stop()
