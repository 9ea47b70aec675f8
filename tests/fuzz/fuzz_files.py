"""Hostile files for the readers, the batch and the command line (issue 24).

Each spec names a hostile file (:data:`FILES`, made in a fresh folder) and an entry point
(:data:`CALLS`: ``io.read``, ``io.read_all``, ``io.read_chunks``, ``io.guess_format``,
``io.read_result``, ``batch.run_batch``, ``imuflow run``); :func:`serve` runs it in a worker
process and reports every breach of the contract of ``docs/robustness.md``: an exception that
is not an ``ImuflowError`` naming the file, a failed batch input whose error does not name it,
a command line that ends with a traceback or exit code 0 on a bad file, or a non-finite value
read from a file of finite numbers.
"""

from __future__ import annotations

import contextlib
import io as _stdio
import os
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from fuzz_worker import answer

HEADER = "t,gx,gy,gz,ax,ay,az\n"


def _rows(n: int, value: str | None = None, at: int = 3) -> str:
    lines = []
    for k in range(n):
        cells = [f"{k * 0.01:.2f}", "0.01", "-0.02", "0.03", "0.1", "0.2", "9.81"]
        if value is not None and k == at:
            cells[4] = value
        lines.append(",".join(cells))
    return HEADER + "\n".join(lines) + "\n"


def _npz(path: Path, **arrays: Any) -> None:
    np.savez(path, **arrays)


#: name → (file name, writer of its content into the path). ``finite``: a file of finite
#: numbers (whatever is read from it must be finite, NaN marking missing cells).
FILES: dict[str, tuple[str, Callable[[Path], None], bool]] = {
    "valid": ("ok.csv", lambda p: p.write_text(_rows(40)), True),
    "empty": ("empty.csv", lambda p: p.write_text(""), True),
    "header_only": ("head.csv", lambda p: p.write_text(HEADER), True),
    "nul_bytes": ("nul.csv", lambda p: p.write_bytes(_rows(20).encode()[:60] + b"\0\0\0" + b"1,2,3\n"), True),
    "binary": (
        "noise.csv",
        lambda p: p.write_bytes(bytes(np.random.default_rng(1).integers(0, 256, 4096, np.uint8))),
        True,
    ),
    "not_a_number": ("word.csv", lambda p: p.write_text(_rows(20, "abc")), True),
    "inf_cell": ("inf.csv", lambda p: p.write_text(_rows(20, "inf")), False),
    "overflow_cell": ("1e999.csv", lambda p: p.write_text(_rows(20, "1e999")), False),
    "big": ("big.csv", lambda p: p.write_text(_rows(20, "1e300")), True),
    "tiny": ("tiny.csv", lambda p: p.write_text(_rows(20, "-1.7e-158")), True),
    "nan_cell": ("nan.csv", lambda p: p.write_text(_rows(20, "nan")), True),
    "ragged": ("ragged.csv", lambda p: p.write_text(_rows(20) + "0.5,1,2\n"), True),
    "truncated": ("cut.csv", lambda p: p.write_text(_rows(20)[:-9]), True),
    "long_line": ("long.csv", lambda p: p.write_text(HEADER + "1," * 300_000 + "\n"), True),
    "backwards_time": (
        "back.csv",
        lambda p: p.write_text(HEADER + "0.02,0,0,0,0,0,9.8\n0.01,0,0,0,0,0,9.8\n0.0,0,0,0,0,0,9.8\n"),
        True,
    ),
    "csv_named_h5": ("fake.h5", lambda p: p.write_text(_rows(20)), True),
    "csv_named_parquet": ("fake.parquet", lambda p: p.write_text(_rows(20)), True),
    "npz_garbage": ("bad.npz", lambda p: p.write_bytes(b"PK\x03\x04" + b"\x00" * 100), True),
    "npz_object": (
        "obj.npz",
        lambda p: _npz(p, gyr=np.array([["a"] * 3] * 5, dtype=object), acc=np.zeros((5, 3))),
        True,
    ),
    "npz_wrong_shape": (
        "shape.npz",
        lambda p: _npz(p, gyr=np.zeros((5, 4)), acc=np.zeros((5, 3)), rate=100.0),
        True,
    ),
    "npz_strings": (
        "str.npz",
        lambda p: _npz(p, gyr=np.array([["x"] * 3] * 5), acc=np.zeros((5, 3)), rate=np.array("fast")),
        True,
    ),
    "zip_bomb_name": ("bomb.npz", lambda p: _zip_many(p), True),
    "directory": ("folder.csv", lambda p: p.mkdir(), True),
    "missing": ("nowhere.csv", lambda p: None, True),
}


def _zip_many(p: Path) -> None:
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("gyr.npy", b"\x93NUMPY garbage")


def _finite_arrays(obj: Any, path: str = "") -> list[str]:
    """Paths of float arrays (attributes of recordings and results) holding ±inf."""
    bad = []
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind == "f" and np.isinf(obj).any():
            bad.append(path or "result")
        return bad
    if isinstance(obj, (list, tuple)):
        for k, o in enumerate(obj):
            bad += _finite_arrays(o, f"{path}[{k}]")
        return bad
    for name in ("gyr", "acc", "mag", "t", "timestamps", "quat", "q"):
        v = getattr(obj, name, None)
        if isinstance(v, np.ndarray):
            bad += _finite_arrays(v, f"{path}.{name}")
    return bad


def _cli(path: Path, out: Path) -> Any:
    from imuflow.cli import main

    err = _stdio.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(_stdio.StringIO()):
        try:
            code = main(["run", str(path), "--out", str(out / "x.csv")])
        except SystemExit as e:
            code = e.code
    return {"code": code, "stderr": err.getvalue()}


#: entry point → call on the hostile file's path and a fresh output folder.
CALLS: dict[str, Callable[[Path, Path], Any]] = {
    "io.read": lambda p, o: _io().read(p),
    "io.read_all": lambda p, o: _io().read_all(p),
    "io.read_chunks": lambda p, o: list(_io().read_chunks(p, 16)),
    "io.guess_format": lambda p, o: _io().guess_format(p),
    "io.read_result": lambda p, o: _io().read_result(p),
    "batch.run_batch": lambda p, o: _batch().run_batch([p], o, jobs=1, progress=False),
    "datasets.read_broad_file": lambda p, o: _datasets().read_broad_file(p, cache_dir=o),
    "cli.run": _cli,
}


def _io() -> Any:
    from imuflow import io

    return io


def _datasets() -> Any:
    from imuflow import datasets

    return datasets


def _batch() -> Any:
    from imuflow import batch

    return batch


def verdict(spec: dict[str, Any]) -> dict[str, Any]:
    """Makes the file, runs the call, lists the problems."""
    from imuflow.errors import ImuflowError

    name, make, finite = FILES[spec["file"]]
    problems: list[str] = []
    out: dict[str, Any] = {"key": f"{spec['call']}({spec['file']})", "problems": problems}
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / name
        make(path)
        dest = Path(d) / "out"
        dest.mkdir()
        try:
            res = CALLS[spec["call"]](path, dest)
        except ImuflowError as e:
            if name not in str(e):
                problems.append(f"{type(e).__name__} does not name the file: {e}"[:300])
            out["raised"] = type(e).__name__
            return out
        except Exception as e:
            problems.append(f"{type(e).__name__} outside ImuflowError: {e}"[:300])
            return out
        if spec["call"] == "batch.run_batch":
            for o in res.outcomes:
                if o.status == "failed" and name not in o.error and "nowhere" not in name:
                    problems.append(f"failed input's error does not name the file: {o.error}"[:300])
        elif spec["call"] == "cli.run":
            if "Traceback" in res["stderr"]:
                problems.append("the command line printed a traceback: " + res["stderr"][-300:])
            if res["code"] not in (0, None) and name not in res["stderr"]:
                problems.append(
                    f"exit code {res['code']}, message does not name the file: {res['stderr'][-300:]}"
                )
            if res["code"] in (0, None) and spec["file"] not in GOOD_FOR_CLI:
                problems.append(f"exit code 0 on the hostile file {spec['file']}")
        elif finite:
            problems += [f"non-finite output {p} from a file of finite numbers" for p in _finite_arrays(res)]
    return out


#: Files that hold a readable recording (rows going back in time are dropped with a warning; a
#: line of 300 000 cells is one sample): the command line may succeed on them.
GOOD_FOR_CLI = {
    "valid",
    "big",
    "tiny",
    "nan_cell",
    "ragged",
    "truncated",
    "csv_named_h5",
    "csv_named_parquet",
    "backwards_time",
    "long_line",
}


def serve(conn: Any) -> None:
    """The worker loop: specs in, verdicts out, until ``None``."""
    import warnings

    import imuflow

    warnings.simplefilter("ignore")
    imuflow.set_num_threads(1)
    os.environ.setdefault("IMUFLOW_PROGRESS", "0")
    answer(conn, verdict)
