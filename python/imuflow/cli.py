"""The ``imuflow`` command line: every command, one parser, exit codes scripts can rely on.

Commands:

* ``imuflow demo`` (also plain ``imuflow``): imuflow end to end on simulated data
  (:mod:`imuflow.demo`); nothing is downloaded.
* ``imuflow info FILE``: what a reader of :mod:`imuflow.io` sees in a file: format, sensors,
  samples, rate, duration, units declared and guessed, dropped timestamps, gaps, warnings.
* ``imuflow evaluate``: benchmark filters on a dataset and write a report, as in D. Laidig,
  M. Caruso, A. Cereatti, T. Seel, "BROAD — A Benchmark for Robust Inertial Orientation
  Estimation", *Data* 6(7):72, 2021 (:mod:`imuflow.evaluate`, :mod:`imuflow.report`);
  ``--report DIR`` writes a self-contained HTML page.
* ``imuflow allan FILE``: Allan deviation of a static recording's gyroscope and accelerometer and
  the fitted noise terms (random walk = the seed's noise density, eq. 2; bias instability; rate
  random walk; IEEE Std 952-1997) (:mod:`imuflow.sensors`).
* ``imuflow run FILE``: one filter over one recording, the result written to a file
  (:mod:`imuflow.io.results`).
* ``imuflow batch DIR|GLOB --out DIR``: the same over a folder, on all cores or a Dask cluster
  (:mod:`imuflow.batch`).

Exit status: 0 when everything ran, 1 when something failed (a dataset that cannot be read, a
filter that failed on a trial: the report is still written, with NaN for that run), 2 for a usage
error (an unknown option, filter, dataset kind or malformed value). Filter names come from
:data:`imuflow.filters.FILTERS` and :data:`imuflow.evaluate.PEERS`, dataset kinds from
:data:`imuflow.datasets.READERS`.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["main", "parse_values"]

EXAMPLES = """examples:
  imuflow evaluate --dataset broad ../shared/data/broad --filters complementary vqf \\
      --grid complementary.tau_acc=log:0.5:20:50 --out report/
  imuflow evaluate --dataset broad DIR --filters offline kalman:6d --trials 02 10
  imuflow evaluate --dataset broad DIR --filters mahony --optimise mahony.kp=0.01:2
  imuflow evaluate --list

exit status: 0 ok; 1 something failed (a run that failed is NaN in the report, which is still
written); 2 usage error.
"""


class _Usage(Exception):
    """A usage error found after parsing (exit status 2)."""


def parse_values(text: str) -> list[Any]:
    """``1,2,3`` or ``log:LOW:HIGH:N`` or ``lin:LOW:HIGH:N`` → a list of values.

    Comma lists become ints, floats, booleans (``true``/``false``) or strings.

    >>> parse_values("log:1:100:3"), parse_values("1,2.5,true,x")
    ([1.0, 10.0, 100.0], [1, 2.5, True, 'x'])
    """
    import numpy as np

    if text.startswith(("log:", "lin:")):
        kind, *nums = text.split(":")
        try:
            lo, hi, n = float(nums[0]), float(nums[1]), int(nums[2])
            if len(nums) != 3 or n < 1 or (kind == "log" and not (lo > 0 and hi > 0)):
                raise ValueError
        except (ValueError, IndexError):
            raise _Usage(
                f"expected {kind}:LOW:HIGH:COUNT with numbers (positive for log), got {text!r}"
            ) from None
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


def _filter_name(text: str) -> str:
    """An argparse type: a filter name known to imuflow or the peers, with ``:6d``/``:9d``."""
    from imuflow.evaluate import specs
    from imuflow.evaluate.errors import EvaluationError

    try:
        base, _ = specs.split_name(text)
    except EvaluationError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    known = [*specs.peers.PEERS, *specs.imuflow_filters()]
    if base not in known:
        raise argparse.ArgumentTypeError(f"unknown filter {text!r} (choose from {', '.join(known)})")
    return text


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


def _parser() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    from imuflow import __version__
    from imuflow.datasets import READERS
    from imuflow.evaluate import METRICS

    p = argparse.ArgumentParser(
        prog="imuflow",
        description="imuflow: raw IMU data to 3D orientation. Without a command, runs the demo.",
        epilog="exit status: 0 ok, 1 something failed, 2 usage error. "
        "'imuflow COMMAND --help' describes a command.",
    )
    p.add_argument("--version", action="version", version=f"imuflow {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    demo = sub.add_parser(
        "demo",
        help="the demonstration on built-in, simulated data (the default)",
        description="Simulates a 60 s recording with MEMS errors and a magnetic disturbance, and scores "
        "every orientation filter on it (9D and 6D); then a simulated upper-limb session (three "
        "reaching movements, four sensors) through calibration and ISB joint angles. Writes a short "
        "report folder (report.md, report.html and, with matplotlib, figures). Nothing is downloaded.",
    )
    demo.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="the report folder (default: ./imuflow-demo in the current directory)",
    )
    demo.add_argument("--no-report", action="store_true", help="print the tables only, write no files")
    ev = sub.add_parser(
        "evaluate",
        help="benchmark filters on a dataset and write a report",
        description=textwrap.fill(
            "Run orientation filters over every trial of a dataset (every combination of a "
            "parameter grid, or a golden-section search) and report total/heading/inclination RMSE "
            "(degrees) per group, with each filter's best single setting for all trials "
            "(BROAD: Laidig et al., Data 6(7):72, 2021).",
            width=88,
        ),
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    data = ev.add_argument_group("data")
    data.add_argument(
        "--dataset",
        nargs=2,
        metavar=("KIND", "DIR"),
        help=f"dataset kind ({', '.join(READERS)}) and its folder",
    )
    data.add_argument("--trials", nargs="+", metavar="TRIAL", help="trial names or numbers (default: all)")
    data.add_argument("--groups", nargs="+", metavar="GROUP", help="keep the trials of these groups")
    what = ev.add_argument_group("what to evaluate")
    what.add_argument(
        "--filters",
        nargs="+",
        default=[],
        type=_filter_name,
        metavar="NAME",
        help="filter names, e.g. complementary offline vqf kalman:6d (':6d' = without magnetometer; "
        "--list shows them)",
    )
    what.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="[FILTER.]PARAM=VALUES",
        help="parameter values: 1,2,3 or log:LOW:HIGH:N or lin:LOW:HIGH:N; without FILTER. for "
        "every filter (repeatable)",
    )
    what.add_argument(
        "--optimise",
        action="append",
        default=[],
        metavar="FILTER.PARAM=LOW:HIGH",
        help="search PARAM of FILTER in [LOW, HIGH] by golden section (log scale) instead of a grid "
        "(repeatable)",
    )
    what.add_argument(
        "--metrics",
        nargs="+",
        default=list(METRICS),
        metavar="METRIC",
        help="total, heading, inclination (RMSE) or e.g. total_mean, total_max, total_p95 "
        f"(default: {' '.join(METRICS)})",
    )
    what.add_argument("--no-mag", action="store_true", help="run every filter without magnetometer (6D)")
    run = ev.add_argument_group("running and output")
    run.add_argument(
        "--workers",
        type=_positive_int,
        default=None,
        metavar="N",
        help="parallel workers (default: the CPUs available)",
    )
    run.add_argument(
        "--out", type=Path, metavar="DIR", help="folder for results.csv, group_means.csv, report.md, figures"
    )
    run.add_argument(
        "--report",
        type=Path,
        metavar="DIR",
        help="also write DIR/report.html: tables and figures on one self-contained page",
    )
    run.add_argument("--no-figures", action="store_true", help="write no figures (they need matplotlib)")
    run.add_argument(
        "--list", action="store_true", help="list the available filters and dataset kinds, then exit"
    )
    commands = {"demo": demo, "evaluate": ev}
    commands["allan"] = _allan_parser(sub)
    commands["info"] = _info_parser(sub)
    commands.update(_run_batch_parsers(sub))
    return p, commands


# --------------------------------------------------------------------------------------------
# imuflow info FILE
# --------------------------------------------------------------------------------------------

INFO_EXAMPLES = """examples:
  imuflow info ../shared/data/walking/xio/short_walk.csv
  imuflow info imu_sample.csv --rate 204.8 --json
  imuflow info log.csv --format csv --units gyr=deg/s --units acc=g --option rate=100

exit status: 0 the file was read (warnings are printed, not failures); 1 it cannot be read;
2 usage error.
"""


def _info_parser(sub: Any) -> argparse.ArgumentParser:
    from imuflow.io import FORMATS

    info = sub.add_parser(
        "info",
        help="what imuflow reads in a file: format, sensors, rate, duration, units, gaps",
        description=textwrap.fill(
            "Read FILE as imuflow.io.read_all does and describe each recording in it: the format "
            "(guessed from the content unless --format), the sensors, samples, rate, duration, the "
            "fields, units declared and guessed, timestamps dropped by the repair policy, gaps, and "
            "every warning the reader issued. Nothing is written.",
            width=88,
        ),
        epilog=INFO_EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    info.add_argument("file", type=Path, metavar="FILE", help="the file to read")
    info.add_argument(
        "--format",
        choices=sorted(FORMATS),
        metavar="NAME",
        help=f"the file format ({', '.join(sorted(FORMATS))})",
    )
    info.add_argument("--rate", type=float, metavar="HZ", help="sampling rate for files without timestamps")
    info.add_argument(
        "--units",
        action="append",
        default=[],
        metavar="FIELD=UNIT",
        help="declared unit of gyr, acc or mag, e.g. gyr=deg/s (repeatable)",
    )
    info.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="any other reader option, e.g. delimiter=';' or time_unit=ms (repeatable)",
    )
    info.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    return info


def _info_options(a: argparse.Namespace) -> dict[str, Any]:
    opts: dict[str, Any] = {}
    for text in a.option:
        key, sep, value = text.partition("=")
        if not sep or not key:
            raise _Usage(f"--option expects KEY=VALUE, got {text!r}")
        vals = parse_values(value) if value else [""]
        opts[key] = vals[0] if len(vals) == 1 else vals
    units = {}
    for text in a.units:
        key, sep, value = text.partition("=")
        if not sep or key not in ("gyr", "acc", "mag"):
            raise _Usage(f"--units expects gyr=UNIT, acc=UNIT or mag=UNIT, got {text!r}")
        units[key] = value
    if units:
        opts["units"] = units
    if a.rate is not None:
        opts["rate"] = a.rate
    return opts


def _describe(rec: Any) -> dict[str, Any]:
    import numpy as np

    from imuflow import _core
    from imuflow.io._common import SI

    m = rec.meta
    t = rec.time
    units, guessed = m.get("units"), m.get("units_guessed")
    if units is None:  # imuflow's own files: the computing units, checked here as a reader would
        units = {k: SI[k] for k in ("gyr", "acc", "mag") if getattr(rec, k) is not None}
        guessed = {
            k: _core.io_check_units(k, np.ascontiguousarray(getattr(rec, k)), u)[2] for k, u in units.items()
        }
    fields = [k for k in ("gyr", "acc", "mag", "quat", "pos", "valid") if getattr(rec, k) is not None]
    return {
        "name": rec.name,
        "format": m.get("format"),
        "samples": len(rec),
        "rate": rec.nominal_rate if len(rec) > 1 or rec.rate is not None else None,
        "time_base": "rate" if rec.rate is not None else "timestamps",
        "start": float(t[0]) if len(t) else None,
        "duration": float(t[-1] - t[0]) + (1.0 / rec.rate if rec.rate else 0.0) if len(t) else 0.0,
        "fields": fields,
        "columns": m.get("columns", {}),
        "units": units,
        "units_guessed": guessed or {},
        "dropped": m.get("dropped", {"repeated": 0, "backwards": 0}),
        "gaps": m.get("gaps", []),
        "warnings": list(m.get("warnings", [])),
    }


def _info(a: argparse.Namespace) -> int:
    """``imuflow info FILE``: describes what the readers see; 0 when read, 1 when not."""
    import json
    import warnings

    from imuflow import io

    opts = _info_options(a)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fmt = a.format or io.guess_format(a.file)
        recs = io.read_all(a.file, format=fmt, **opts)
    described = [_describe(r) for r in recs]
    known = {w for d in described for w in d["warnings"]}
    other = [str(w.message) for w in caught if str(w.message) not in known]
    report = {"file": str(a.file), "format": fmt, "recordings": described, "warnings": other}
    if a.json:
        print(json.dumps(report, indent=2, default=float))
        return 0
    doc = io.FORMATS[fmt].doc
    print(f"file      {a.file}")
    print(f"format    {fmt}" + (f" ({doc})" if doc else ""))
    print(f"sensors   {len(recs)}: {', '.join(r.name for r in recs)}")
    for d in described:
        print(f"\n[{d['name']}]")
        drop = d["dropped"]
        n_drop = drop.get("repeated", 0) + drop.get("backwards", 0)
        extra = (
            f" ({n_drop} rows dropped: {drop['repeated']} repeated, {drop['backwards']} going back)"
            if n_drop
            else ""
        )
        print(f"  samples   {d['samples']}{extra}")
        rate = f"{d['rate']:.6g} Hz" if d["rate"] else "unknown"
        base = "fixed rate" if d["time_base"] == "rate" else "from timestamps, median interval"
        print(f"  rate      {rate} ({base})")
        print(f"  duration  {d['duration']:.6g} s from t = {d['start']:.6g} s")
        print(f"  fields    {' '.join(d['fields'])}")
        for k in ("gyr", "acc", "mag"):
            if k in d["units"]:
                cols = ", ".join(d["columns"].get(k, []))
                g = d["units_guessed"].get(k)
                verdict = "" if g == d["units"][k] else f", looks like {g}" if g else ", fits no known unit"
                if g is None and k == "mag" and d["units"][k] == "a.u.":
                    verdict = ", not checked"
                print(f"  {k}       {d['units'][k]}{verdict}" + (f"  [{cols}]" if cols else ""))
        gaps = d["gaps"]
        if gaps:
            worst = max(gaps, key=lambda g: g["interval"])
            missing = sum(g["missing"] for g in gaps)
            print(
                f"  gaps      {len(gaps)} ({missing} samples missing; longest {worst['interval']:.6g} s "
                f"after t = {worst['start']:.6g} s)"
            )
        else:
            print("  gaps      none")
    warned = [w for d in described for w in d["warnings"]] + other
    if warned:
        print("\nwarnings")
        for w in warned:
            print(f"  - {w}")
    return 0


def _progress(done: int, total: int) -> None:
    if sys.stderr.isatty():
        sys.stderr.write(f"\r{done}/{total} runs" + ("\n" if done == total else ""))
        sys.stderr.flush()


def _grids(
    a: argparse.Namespace,
) -> tuple[dict[str, dict[str, list[Any]]], dict[str, dict[str, tuple[float, float]]]]:
    grids: dict[str, dict[str, list[Any]]] = {f: {} for f in a.filters}
    for g in a.grid:
        lhs, sep, rhs = g.partition("=")
        if not sep or not lhs:
            raise _Usage(f"--grid expects [FILTER.]PARAM=VALUES, got {g!r}")
        target, dot, param = lhs.rpartition(".")
        for f in [target] if dot else a.filters:
            if f not in grids:
                raise _Usage(f"--grid names filter {f!r}, which is not in --filters")
            grids[f][param] = parse_values(rhs)
    bounds: dict[str, dict[str, tuple[float, float]]] = {}
    for o in a.optimise:
        lhs, sep, rhs = o.partition("=")
        target, dot, param = lhs.rpartition(".")
        lo, colon, hi = rhs.partition(":")
        try:
            low, high = float(lo), float(hi)
        except ValueError:
            low = high = float("nan")
        if not (sep and dot and colon and low < high) or target not in grids:
            raise _Usage(
                f"--optimise expects FILTER.PARAM=LOW:HIGH with LOW < HIGH and FILTER in --filters, got {o!r}"
            )
        bounds.setdefault(target, {})[param] = (low, high)
    return grids, bounds


def _evaluate(a: argparse.Namespace) -> int:
    """``imuflow evaluate``: runs, writes the report, returns 0 or 1 (failed runs)."""
    from imuflow.datasets import open_dataset
    from imuflow.evaluate import evaluate, expand, optimise
    from imuflow.evaluate.results import format_params
    from imuflow.evaluate.runner import check_metrics
    from imuflow.report import markdown_report, write_report

    if not a.dataset or not a.filters:
        raise _Usage("--dataset KIND DIR and --filters are required (or --list)")
    kind, folder = a.dataset
    from imuflow.datasets import READERS

    if kind.lower() not in READERS:
        raise _Usage(f"unknown dataset kind {kind!r} (choose from {', '.join(READERS)})")
    try:
        check_metrics(a.metrics)
    except ValueError as e:
        raise _Usage(str(e)) from None
    grids, bounds = _grids(a)
    ds = open_dataset(kind, folder, trials=a.trials, groups=a.groups)
    recs = list(ds)  # decoded once for every setting
    specs = {f: (f, grids[f]) for f in a.filters if f not in bounds}
    n = sum(len(expand(grids[f])) for f in specs)
    print(f"evaluating {len(a.filters)} filter(s), {n} grid setting(s), {len(ds)} trial(s) ...", flush=True)
    from imuflow.datasets import InMemoryDataset

    data = InMemoryDataset(recs, ds.groups())
    common: dict[str, Any] = {
        "metrics": a.metrics,
        "mag": not a.no_mag,
        "workers": a.workers,
        "on_error": "nan",
    }
    t0 = time.perf_counter()
    parts = []
    if specs:
        parts.append(evaluate(specs, data, progress=_progress, **common))
    for f, b in bounds.items():
        fixed = {k: v[0] for k, v in grids[f].items() if k not in b}
        found = optimise(f, data, b, fixed=fixed, **common)
        print(
            f"optimised {f}: {format_params(found.params)} -> mean total {found.value:.3f}° "
            f"({found.evaluations} runs)"
        )
        parts.append(found.results)
    res = parts[0]
    for r in parts[1:]:
        res = res.merge(r)
    print(f"done in {time.perf_counter() - t0:.1f} s")
    if a.out is not None:  # files first, so a closed stdout (| head) cannot lose them
        files = write_report(res, a.out, figures=not a.no_figures)
        print("wrote", ", ".join(str(f) for f in files))
    if a.report is not None:
        from imuflow.report import evaluation_html

        print("wrote", evaluation_html(res, a.report, figures=not a.no_figures))
    print(markdown_report(res))
    failed = [run for run in res.runs if run["error"] is not None]
    if failed:
        print(f"imuflow evaluate: {len(failed)} of {len(res.runs)} runs failed:", file=sys.stderr)
        for run in failed[:10]:
            print(
                f"  {run['filter']} ({run['params'] or 'defaults'}) on {run['trial']}: {run['error']}",
                file=sys.stderr,
            )
        if len(failed) > 10:
            print(f"  ... and {len(failed) - 10} more (see results.csv)", file=sys.stderr)
        return 1
    return 0


def _list() -> int:
    from imuflow.datasets import available_datasets
    from imuflow.evaluate import available_filters

    print("available filters:", " ".join(available_filters()) or "(none)")
    print("dataset kinds:", " ".join(available_datasets()))
    return 0


# ----------------------------------------------------------------------------------------------
# imuflow allan FILE


ALLAN_EXAMPLES = """examples:
  imuflow allan static.npz
  imuflow allan session.npz --sensor wrist --out allan/ --plot

The recording must be static (the sensor still, at constant temperature) and gap-free; an hour or
more shows the bias instability and rate random walk, minutes only the random walk.
exit status: 0 ok; 1 the file cannot be read or is too short / has gaps; 2 usage error.
"""

_D = 180.0 / 3.141592653589793


def _allan_parser(sub: Any) -> argparse.ArgumentParser:
    from imuflow.io import formats

    p = sub.add_parser(
        "allan",
        help="Allan deviation and noise terms of a static recording",
        description=textwrap.fill(
            "Overlapping Allan deviation (IEEE Std 952-1997) of a static recording's gyroscope and "
            "accelerometer, and the fit sigma^2(tau) = N^2/tau + (2 ln2/pi) B^2 + K^2 tau/3 per axis: "
            "N the random walk (angle / velocity random walk, the noise density of the seed's eq. 2), "
            "B the bias instability, K the rate random walk; B is also read off the curve's minimum.",
            width=88,
        ),
        epilog=ALLAN_EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("file", type=Path, metavar="FILE", help="the recording (read with imuflow.io.read)")
    p.add_argument(
        "--format", choices=formats(), metavar="NAME", help=f"file format ({', '.join(formats())})"
    )
    p.add_argument("--sensor", metavar="NAME", help="the sensor to use from a file of several")
    p.add_argument(
        "--out", type=Path, metavar="DIR", help="write allan.csv (the curves) and noise_terms.csv (SI units)"
    )
    p.add_argument("--plot", action="store_true", help="write allan.png (in --out, else the current folder)")
    return p


def _allan_table(title: str, dev: Any, gyro: bool) -> list[str]:
    """The fitted terms of one signal per axis, in SI and in datasheet units."""
    import numpy as np

    from imuflow.errors import ImuflowError

    t = dev.noise()
    try:
        b_min = dev.bias_instability()
    except ImuflowError:  # too short for a reliable minimum
        b_min = np.full(dev.adev.shape[1], np.nan)
    if gyro:
        head = (
            "N (rad/s/√Hz)",
            "ARW (°/√h)",
            "B (rad/s)",
            "B (°/h)",
            "B min (°/h)",
            "K (rad/s/√s)",
            "RRW (°/h/√h)",
        )
        conv = (1.0, _D * 60.0, 1.0, _D * 3600.0, _D * 3600.0, 1.0, _D * 3600.0**1.5)
    else:
        head = (
            "N (m/s²/√Hz)",
            "VRW (m/s/√h)",
            "B (m/s²)",
            "B (mg)",
            "B min (mg)",
            "K (m/s²/√s)",
            "K (m/s/h^1.5)",
        )
        mg = 1000.0 / 9.80665
        conv = (1.0, 60.0, 1.0, mg, mg, 1.0, 3600.0**1.5)
    width = [max(len(h), 10) for h in head]
    lines = [title, "  axis  " + "  ".join(h.rjust(w) for h, w in zip(head, width, strict=True))]
    for k, axis in enumerate("xyz"[: dev.adev.shape[1]]):
        n, b, rrw = t.random_walk[k], t.bias_instability[k], t.rate_random_walk[k]
        vals = (n, n, b, b, b_min[k], rrw, rrw)
        cells = [f"{v * c:.4g}".rjust(w) for v, c, w in zip(vals, conv, width, strict=True)]
        lines.append(f"  {axis:<4}  " + "  ".join(cells))
    return lines


def _allan(a: argparse.Namespace) -> int:
    """``imuflow allan FILE``: prints the noise terms, writes the curves and the figure if asked."""
    import csv

    import numpy as np

    from imuflow import io
    from imuflow.errors import ImuflowError
    from imuflow.sensors import allan_deviation

    rec = io.read(a.file, format=a.format, sensor=a.sensor)
    rate = rec.nominal_rate
    note = "" if rec.rate is not None else f" (timestamps: taken at the median interval, {rate:.6g} Hz)"
    devs = {"gyr": allan_deviation(rec.gyr, rate), "acc": allan_deviation(rec.acc, rate)}
    if len(devs["gyr"].tau) < 3:
        raise ImuflowError(f"Expected a longer recording for an Allan deviation, got {len(rec)} samples.")
    n = len(rec)
    print(
        f"Allan deviation of {a.file} ({rec.name or 'recording'}): {n} samples at {rate:.6g} Hz, "
        f"{n / rate:.6g} s{note}; {len(devs['gyr'].tau)} averaging times, "
        f"{devs['gyr'].tau[0]:.3g}–{devs['gyr'].tau[-1]:.3g} s."
    )
    print("Fit σ²(τ) = N²/τ + (2 ln2/π)·B² + K²·τ/3 (IEEE Std 952); B min = the curve's minimum / 0.664.")
    print()
    print("\n".join(_allan_table("gyroscope", devs["gyr"], gyro=True)))
    print()
    print("\n".join(_allan_table("accelerometer", devs["acc"], gyro=False)))
    out_dir = a.out
    if out_dir is not None:
        try:
            out_dir.mkdir(parents=True, exist_ok=True)
            with open(out_dir / "allan.csv", "w", newline="", encoding="utf-8") as f:
                w = csv.writer(f)
                w.writerow(["tau_s", "terms", *(f"{s}_{x}" for s in devs for x in "xyz")])
                g = devs["gyr"]
                for i in range(len(g.tau)):
                    w.writerow(
                        [
                            repr(float(g.tau[i])),
                            int(g.terms[i]),
                            *(repr(float(devs[s].adev[i, k])) for s in devs for k in range(3)),
                        ]
                    )
            with open(out_dir / "noise_terms.csv", "w", newline="", encoding="utf-8") as f:
                w = csv.writer(f)
                w.writerow(
                    [
                        "signal",
                        "axis",
                        "random_walk",
                        "bias_instability",
                        "rate_random_walk",
                        "bias_instability_min",
                    ]
                )
                for s, dev in devs.items():
                    t = dev.noise()
                    try:
                        b_min = dev.bias_instability()
                    except ImuflowError:
                        b_min = np.full(3, np.nan)
                    for k, x in enumerate("xyz"):
                        w.writerow(
                            [
                                s,
                                x,
                                *(
                                    repr(float(v[k]))
                                    for v in (t.random_walk, t.bias_instability, t.rate_random_walk, b_min)
                                ),
                            ]
                        )
        except OSError as e:
            raise ImuflowError(f"Could not write to {str(out_dir)!r}: {e.strerror or e}.") from e
        print(f"\nwrote {out_dir / 'allan.csv'}, {out_dir / 'noise_terms.csv'}")
    if a.plot:
        from imuflow import plot

        path = (out_dir or Path(".")) / "allan.png"
        fig = plot.allan(devs, title=f"Allan deviation: {rec.name or a.file.name}")
        print("wrote", plot.save(fig, path))
    return 0


# ----- imuflow run / imuflow batch ----------------------------------------------------------------------
RUN_EXAMPLES = """examples:
  imuflow run walk.npz --out walk.csv
  imuflow run trial.h5 --filter kalman --set acc_gate=2.0 --out trial.parquet --orientation euler --degrees
  imuflow run trial.npz --filter offline --set tau_mag=12 --out trial.h5

exit status: 0 ok; 1 the file could not be read, processed or written; 2 usage error.
"""

BATCH_EXAMPLES = """examples:
  imuflow batch recordings/ --out results/
  imuflow batch 'site-*/**/*.npz' --out results/ --jobs 8 --out-format result-parquet
  imuflow batch /shared/recordings --out /shared/results --scheduler tcp://head-node:8786

Finished outputs are skipped (--overwrite replaces them), so an interrupted batch is resumed by
running the same command again. Outputs are written under a temporary name and renamed, so a
partial output is never left behind.

exit status: 0 every input processed (now or before); 1 one or more inputs failed (listed in
the summary); 2 usage error.
"""


def _processing_options(p: argparse.ArgumentParser) -> None:
    from imuflow.filters import FILTERS
    from imuflow.io import formats

    g = p.add_argument_group("filter")
    g.add_argument(
        "--filter",
        default="complementary",
        choices=sorted(FILTERS),
        metavar="NAME",
        help=f"the estimator ({', '.join(sorted(FILTERS))}; default complementary)",
    )
    g.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a setting of the filter, typed as declared (e.g. tau_acc=2.5, rest_detection=false, "
        "acc_gate=none); repeatable",
    )
    g.add_argument("--frame", default="ENU", choices=["ENU", "NED", "NWU"], help="global frame (default ENU)")
    io_ = p.add_argument_group("files")
    io_.add_argument(
        "--format",
        choices=formats(),
        metavar="NAME",
        help=f"input format ({', '.join(formats())}; default: guessed)",
    )
    io_.add_argument(
        "--orientation",
        default="quat",
        choices=["quat", "matrix", "euler"],
        help="orientation columns: quaternion (default), rotation matrix or Euler angles",
    )
    io_.add_argument(
        "--seq", default="ZYX", help="Euler sequence, scipy's names (default ZYX: yaw, pitch, roll)"
    )
    io_.add_argument(
        "--degrees", action="store_true", help="Euler and joint angles in degrees (default radians)"
    )
    io_.add_argument(
        "--no-signals", action="store_true", help="leave the input signals out of the result file (smaller)"
    )


def _run_batch_parsers(sub: Any) -> dict[str, argparse.ArgumentParser]:
    run = sub.add_parser(
        "run",
        help="run a filter over one recording and write the result",
        description=textwrap.fill(
            "Read the recording in FILE, run an orientation filter on it and write the orientation, "
            "bias, rest/rejection flags and gaps (and the input signals) to --out (.csv, .parquet or "
            ".h5, read back by imuflow.io.read_result). Without --out, print a summary.",
            width=88,
        ),
        epilog=RUN_EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    run.add_argument("file", type=Path, metavar="FILE", help="the recording")
    run.add_argument("--sensor", help="the sensor to use, in a file of several")
    run.add_argument("--out", type=Path, metavar="FILE", help="the result file (.csv, .parquet, .h5)")
    run.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    run.add_argument(
        "--plot", type=Path, metavar="FILE", help="also save a figure of the orientation (needs matplotlib)"
    )
    run.add_argument(
        "--report",
        type=Path,
        metavar="DIR",
        help="also write a self-contained HTML page of the run (DIR/report.html; figures need matplotlib)",
    )
    _processing_options(run)
    batch = sub.add_parser(
        "batch",
        help="run a filter over every recording of a folder (all cores, or a Dask cluster)",
        description=textwrap.fill(
            "Run an orientation filter over every recording in DIR (its files of a known format) or "
            "matched by GLOB ('**' recursive), writing one result per input into --out. Resumable, a "
            "bad file never stops the rest, nothing is overwritten without --overwrite.",
            width=88,
        ),
        epilog=BATCH_EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    batch.add_argument(
        "inputs", metavar="DIR|GLOB", help="a folder of recordings or a glob pattern (quote it)"
    )
    batch.add_argument("--out", type=Path, required=True, metavar="DIR", help="folder for the results")
    batch.add_argument(
        "--overwrite", action="store_true", help="replace existing results (default: skip them)"
    )
    batch.add_argument(
        "--out-format",
        default="result-csv",
        choices=["result-csv", "result-parquet", "result-hdf5"],
        help="result file format (default result-csv)",
    )
    where = batch.add_argument_group("where to run")
    where.add_argument(
        "--jobs", type=_positive_int, metavar="N", help="worker processes on this machine (default: all CPUs)"
    )
    where.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="a Dask scheduler (tcp://host:8786) to run on: one task per recording; inputs and --out "
        "must be reachable by every worker",
    )
    where.add_argument(
        "--chunk",
        type=_positive_int,
        default=None,
        metavar="SAMPLES",
        help="samples per streamed chunk (memory bound)",
    )
    where.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    where.add_argument(
        "--all", action="store_true", help="list every input in the summary, not only the failed"
    )
    _processing_options(batch)
    return {"run": run, "batch": batch}


def _make_filter(a: argparse.Namespace) -> Any:
    """The filter named by --filter with the --set values, typed by the filter's declared fields."""
    from imuflow import _core
    from imuflow.errors import ImuflowError
    from imuflow.filters import FILTERS, OfflineEstimator

    cls: Any = FILTERS[a.filter]
    fields = {f[0]: f[1] for f in (_core.Offline if cls is OfflineEstimator else cls._core_class).fields()}
    settings: dict[str, Any] = {}
    for item in a.set:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise _Usage(f"--set expects KEY=VALUE, got {item!r}")
        if key not in fields:
            raise _Usage(f"{a.filter} has no setting {key!r} (settings: {', '.join(fields) or 'none'})")
        vals = parse_values(text)
        if len(vals) != 1:
            raise _Usage(f"--set {key} expects one value, got {text!r}")
        v = vals[0]
        kind = fields[key]
        if isinstance(v, str) and v.lower() in ("none", "off") and "None" in kind:
            v = None
        elif kind.startswith("float") and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        settings[key] = v
    try:
        return cls(frame=a.frame, **settings)
    except ImuflowError as e:
        raise _Usage(str(e)) from None


def _check_output_options(a: argparse.Namespace) -> None:
    from imuflow.errors import ImuflowError
    from imuflow.io.results import _check_orientation

    try:
        _check_orientation(a.orientation, a.seq)
    except ImuflowError as e:
        raise _Usage(str(e)) from None


def _run(a: argparse.Namespace) -> int:
    """``imuflow run``: one recording through one filter, to a file or a summary."""
    import numpy as np

    from imuflow import io
    from imuflow.batch import _publish, _remove, _tmp_name
    from imuflow.io.results import ResultFile, describe, write_result

    f = _make_filter(a)
    _check_output_options(a)
    if a.out is not None and a.out.exists() and not a.overwrite:
        raise _Usage(f"{a.out} exists (pass --overwrite to replace it)")
    plot: Any = None
    if a.plot is not None:
        import importlib.util

        if importlib.util.find_spec("matplotlib") is None:
            raise _Usage("--plot needs matplotlib (pip install 'imuflow[plot]')")
        from imuflow import plot
    t0 = time.perf_counter()
    rec = io.read(a.file, format=a.format, sensor=a.sensor)
    res = f.run(rec)
    elapsed = time.perf_counter() - t0
    rf = ResultFile.of(rec, res, signals=not a.no_signals, meta={"source": str(a.file)})
    rf.settings = describe(f)
    yaw, pitch, roll = np.degrees(res.euler("ZYX")[-1])
    print(f"{a.file}: {len(rec)} samples, {rec.time[-1] - rec.time[0]:.1f} s at {rec.nominal_rate:g} Hz, "
          f"{'9D' if rec.mag is not None else '6D'}, {f!r}")  # fmt: skip
    print(f"  final yaw/pitch/roll {yaw:.2f}/{pitch:.2f}/{roll:.2f}°, rest {res.rest.mean():.0%}, "
          f"acc rejected {res.acc_rejected.mean():.0%}, mag rejected {res.mag_rejected.mean():.0%}, "
          f"gaps {int(res.gap.sum())}; final bias {np.degrees(res.bias[-1]).round(3).tolist()} °/s; "
          f"{elapsed:.2f} s")  # fmt: skip
    if a.out is not None:
        tmp = _tmp_name(a.out)
        try:
            a.out.parent.mkdir(parents=True, exist_ok=True)
            write_result(tmp, rf, format=_result_format(a.out), orientation=a.orientation, seq=a.seq,
                         degrees=a.degrees)  # fmt: skip
            if not _publish(tmp, a.out, a.overwrite):
                raise _Usage(f"{a.out} appeared meanwhile (pass --overwrite to replace it)")
        finally:
            _remove(tmp)
        print("wrote", a.out)
    if plot is not None:
        fig = plot.orientation(res, rec, seq=a.seq)  # Euler angles with gimbal-lock rows shaded
        plot.save(fig, a.plot)
        print("wrote", a.plot)
    if a.report is not None:
        from imuflow.report import run_report

        print("wrote", run_report(rec, res, a.report, filter=f, seq=a.seq))
    return 0


def _result_format(path: Path) -> str:
    from imuflow.io.results import FORMATS

    for name, f in FORMATS.items():
        if path.suffix.lower() in f.suffixes:
            return name
    raise _Usage(f"--out {path}: expected a .csv, .parquet or .h5 file name")


def _batch(a: argparse.Namespace) -> int:
    """``imuflow batch``: a folder through one filter; returns 1 when any input failed."""
    from imuflow.batch import CHUNK, run_batch

    f = _make_filter(a)
    _check_output_options(a)
    report = run_batch(
        a.inputs,
        a.out,
        filter=f,
        format=a.format,
        out_format=a.out_format,
        orientation=a.orientation,
        seq=a.seq,
        degrees=a.degrees,
        signals=not a.no_signals,
        overwrite=a.overwrite,
        jobs=a.jobs,
        scheduler=a.scheduler,
        chunk=a.chunk or CHUNK,
        progress=False if a.quiet else None,
    )
    if not report.outcomes:
        print(f"imuflow batch: no recordings found in {a.inputs!r}", file=sys.stderr)
        return 1
    print(report.table(all_rows=a.all))
    return 0 if report.ok else 1


def main(argv: Sequence[str] | None = None) -> int:
    """Runs one ``imuflow`` command and returns its exit status (0 ok, 1 failure, 2 usage).

    >>> main(["evaluate", "--list"])  # doctest: +ELLIPSIS
    available filters: ... complementary ... euler ... offline
    dataset kinds: broad
    0
    """
    from imuflow.errors import ImuflowError

    parser, commands = _parser()
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        a = parser.parse_args(args)
    except SystemExit as e:  # --help, --version (0) and usage errors (2)
        return int(e.code or 0)
    command = a.command or "demo"
    try:
        if command == "demo":
            from imuflow.demo import main as demo_main

            out = getattr(a, "out", None)
            demo_main(None if getattr(a, "no_report", False) else (out or Path("imuflow-demo")))
            return 0
        if command == "allan":
            return _allan(a)
        if command == "info":
            return _info(a)
        if command == "run":
            return _run(a)
        if command == "batch":
            return _batch(a)
        if a.list:
            return _list()
        return _evaluate(a)
    except _Usage as e:
        commands[command].print_usage(sys.stderr)
        print(f"imuflow {command}: error: {e}", file=sys.stderr)
        return 2
    except ImuflowError as e:
        print(f"imuflow {command}: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
