"""Hostile command-line options for every command (issue 24).

Each spec names a command and one of its options (every option of its parser, read from
``imuflow.cli._parser``), and a hostile value for it (:func:`hostile_values`: empty, words
where numbers belong, ±inf, NaN, 1e308, 1e-320, fractions for integers, malformed
``key=value`` lists and vectors, paths that are folders, missing, unwritable or the input
itself), or a flag added to the command's valid baseline call (:data:`BASE`). :func:`serve`
runs it in a worker process, in a fresh working folder holding copies of the fixture files,
and reports every breach of the command line's contract (``imuflow.cli``): an exit status other
than 0, 1 or 2, a traceback, a failure without an ``error:`` line, a usage error that names
neither the option nor its value, a result file left behind by a failed call, or exit status 0
for a value no option accepts (a word for a number, a NaN, an unknown setting).
"""

from __future__ import annotations

import contextlib
import io as _stdio
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from fuzz_worker import answer

#: command → its valid baseline call (fixture names are replaced by their paths; ``OUT`` is the
#: result the call writes, checked to be absent after a failure).
BASE: dict[str, list[str]] = {
    "info": ["info", "orient.npz"],
    "run": ["run", "orient.npz", "--out", "OUT.csv"],
    "track": ["track", "walk.npz", "--out", "OUT.csv"],
    "kinematics": ["kinematics", "arm.mat", "--forward", "1,0,0", "--out", "OUT.csv"],
    "allan": ["allan", "static.npz"],
    "batch": ["batch", "inputs", "--out", "OUT", "--jobs", "1", "-q"],
}

#: Options not fuzzed, with the reason.
NOT_FUZZED = {
    "--help": "prints the help and exits 0 by design",
    "--scheduler": "connects to a Dask scheduler; tested with a real one in tests/test_batch_dask.py",
}

#: Options whose value sizes a pool of threads or processes: no huge numbers for them.
POOL_SIZES = {"--jobs", "--workers"}

#: Values no numeric option accepts (exit status 0 with one of them is a finding).
BAD_NUMBERS = ("", "abc", "nan", "inf", "-inf", "-1", "0x10", "1,2")
#: Values for free-text options (``key=value`` lists, vectors, names).
TEXTS = ("", " ", "=", "x", "x=", "=1", "a=b=c", "1,2", "1,2,3,4", "0,0,0", "nan,0,0", "1e309,0,0", ",,")
#: For ``key=value`` options, a real key with a bad value: the key → values that must fail.
KEYED = {
    "--set": ("tau_acc", ("abc", "nan", "inf", "-1", "", "1e400", "true")),
    "--track-set": ("zupt_noise", ("abc", "nan", "inf", "-1", "", "1e400")),
    "--units": ("gyr", ("furlong/s", "", "deg/s/s", "1e3")),
    "--map": ("forearm", ("", "nope", "upper_arm_right")),
}


def hostile_values(option: str, action: Any) -> list[tuple[str, bool]]:
    """``(value, must_fail)`` pairs for one option."""
    out: list[tuple[str, bool]] = []
    if action.choices:
        first = str(next(iter(action.choices)))
        out += [("", True), ("nope", True), (first.upper() + "X", True), (f" {first}", True)]
        return out
    from imuflow.cli import _common as c

    if action.type in (c.positive_float, c.positive_int):
        out += [(v, True) for v in BAD_NUMBERS]
        out += [("1e-320", False), ("1.5", action.type is c.positive_int)]
        if option not in POOL_SIZES:
            out += [("1e308", False), ("99999999999999999999", False)]
        return out
    if action.type is c.path or action.dest == "inputs":
        return [
            ("", True),
            ("missing/nowhere.csv", False),
            ("inputs", False),  # a folder
            ("orient.npz", False),  # an existing file: the input itself for some commands
            ("x.unknown", False),
            ("x.png", False),
            ("/proc/imuflow-fuzz/x.csv", False),  # unwritable
            ("-", False),
        ]
    out += [(v, False) for v in TEXTS]
    if option in KEYED:
        key, bad = KEYED[option]
        out += [(f"{key}={v}", True) for v in bad]
        out += [("no_such_setting=1", True)]
    return out


def specs() -> list[dict[str, Any]]:
    """Every (command, option, value) and every (command, flag) to try."""
    from imuflow.cli import _parser

    _, commands = _parser()
    out: list[dict[str, Any]] = []
    for command in BASE:
        for action in commands[command]._actions:
            names = action.option_strings or [action.dest]
            option = max(names, key=len)
            if option in NOT_FUZZED:
                continue
            if action.nargs == 0:
                out.append({"command": command, "option": option, "value": None, "must_fail": False})
                continue
            for value, must_fail in hostile_values(option, action):
                out.append({"command": command, "option": option, "value": value, "must_fail": must_fail})
    return out


def _argv(spec: dict[str, Any]) -> list[str]:
    argv = list(BASE[spec["command"]])
    option, value = spec["option"], spec["value"]
    if option is None:
        return argv
    if value is None:
        return [*argv, option]
    if not option.startswith("-"):  # the positional input
        argv[1] = value
        return argv
    if option in argv:  # an option of the baseline itself (`--out`, `--jobs` …): its value replaced
        argv[argv.index(option) + 1] = value
        return argv
    return [*argv, option, value]


def _fixtures(folder: Path) -> None:
    import scipy.io

    from imuflow import io, position, simulate
    from imuflow.kinematics import simulate_arm
    from imuflow.recording import Recording

    rec = simulate.simulate(simulate.stationary(20.0, rate=100.0), simulate.ImuErrors.ideal())
    io.write(folder / "orient.npz", rec)
    (folder / "inputs").mkdir()
    io.write(folder / "inputs" / "a.npz", rec)
    io.write(folder / "static.npz", simulate.simulate(simulate.stationary(120.0, rate=100.0)))
    walk = position.simulate_walk(strides=4, rate=100.0).ideal()
    io.write(folder / "walk.npz", Recording(gyr=walk.gyr, acc=walk.acc, rate=100.0, name="walk"))
    sim = simulate_arm("reach", repetitions=1, seed=3)
    names = {"trunk": "upper_back", "upper_arm": "upper_arm_right", "forearm": "forearm_right"}
    recs = sim.recordings
    mat: dict[str, Any] = {n: {"gyr": recs[k].gyr, "acc": recs[k].acc} for k, n in names.items()}
    mat["t"] = sim.recordings["upper_arm"].time
    scipy.io.savemat(folder / "arm.mat", mat)


def verdict(spec: dict[str, Any], fixtures: Path) -> dict[str, Any]:
    from imuflow.cli import main

    argv = _argv(spec)
    key = f"imuflow {' '.join(repr(a) if (not a or ' ' in a) else a for a in argv)}"
    problems: list[str] = []
    out: dict[str, Any] = {"key": key, "problems": problems}
    here = os.getcwd()
    with tempfile.TemporaryDirectory() as d:
        for f in fixtures.iterdir():
            (shutil.copytree if f.is_dir() else shutil.copy)(f, Path(d) / f.name)
        os.chdir(d)
        err, std = _stdio.StringIO(), _stdio.StringIO()
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
                try:
                    code: Any = main(argv)
                except SystemExit as e:
                    code = e.code
                except BaseException as e:  # anything that escapes main is a finding
                    code = f"{type(e).__name__}: {e}"[:300]
            # a batch's folder keeps its journal of failures (dot files), never a result
            outputs = [q for o in Path(d).glob("OUT*") for q in ([o] if o.is_file() else o.rglob("*"))]
            left = sorted(str(q.relative_to(d)) for q in outputs if not q.name.startswith("."))
        finally:
            os.chdir(here)
    text = err.getvalue()
    out["code"], out["stderr"] = code, text[-300:]
    if code not in (0, 1, 2):
        problems.append(f"exit status {code!r}: {text[-300:]}")
    if "Traceback" in text or "Traceback" in std.getvalue():
        problems.append("printed a traceback: " + text[-300:])
    if code in (1, 2) and "error:" not in text:
        problems.append(f"exit status {code} without an error line: {text[-300:]!r}")
    value = spec["value"]
    if code == 2 and value is not None and value.strip() and spec["option"] not in text and value not in text:
        if not any(part and part in text for part in value.split("=")):
            problems.append(f"usage error names neither {spec['option']} nor {value!r}: {text[-300:]}")
    if code in (1, 2) and left:
        problems.append(f"a failed call left {left} behind")
    if code == 0 and spec["must_fail"]:
        problems.append(f"exit status 0 for {spec['option']} {value!r}")
    return out


def serve(conn: Any) -> None:
    """The worker loop: specs in, verdicts out, until ``None``."""
    import warnings

    import imuflow

    warnings.simplefilter("ignore")
    imuflow.set_num_threads(1)
    os.environ["IMUFLOW_PROGRESS"] = "0"
    with tempfile.TemporaryDirectory() as d:
        _fixtures(Path(d))
        np.seterr(all="ignore")
        answer(conn, lambda spec: verdict(spec, Path(d)))
