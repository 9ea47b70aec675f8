"""The ``imuflow`` command line: every command, one parser, exit codes scripts can rely on.

Commands:

* ``imuflow demo`` (also plain ``imuflow``): imuflow end to end on simulated data
  (:mod:`imuflow.demo`); nothing is downloaded.
* ``imuflow info FILE``: what a reader of :mod:`imuflow.io` sees in a file: format, sensors,
  samples, rate, duration, units declared and guessed, dropped timestamps, gaps, warnings.
* ``imuflow evaluate``: benchmark filters on a dataset and write a report, as in D. Laidig,
  M. Caruso, A. Cereatti, T. Seel, "BROAD — A Benchmark for Robust Inertial Orientation
  Estimation", *Data* 6(7):72, 2021 (:mod:`imuflow.evaluate`, :mod:`imuflow.report`).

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
        "every orientation filter on it (9D and 6D). Nothing is downloaded.",
    )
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
    run.add_argument("--no-figures", action="store_true", help="write no figures (they need matplotlib)")
    run.add_argument(
        "--list", action="store_true", help="list the available filters and dataset kinds, then exit"
    )
    info = _info_parser(sub)
    return p, {"demo": demo, "evaluate": ev, "info": info}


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

            demo_main()
            return 0
        if command == "info":
            return _info(a)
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
