"""``imuflow evaluate``: benchmark filters on a dataset and write a report, as in D. Laidig,
M. Caruso, A. Cereatti, T. Seel, "BROAD — A Benchmark for Robust Inertial Orientation
Estimation", *Data* 6(7):72, 2021 (:mod:`imuflow.evaluate`, :mod:`imuflow.report`)."""

from __future__ import annotations

import argparse
import sys
import textwrap
import time
from typing import Any

from imuflow.cli._common import Usage, check_destination, filter_name, parse_values, path, positive_int

EXAMPLES = """examples:
  imuflow evaluate --dataset broad ../shared/data/broad --filters complementary vqf \\
      --grid complementary.tau_acc=log:0.5:20:50 --out report/
  imuflow evaluate --dataset broad DIR --filters offline kalman:6d --trials 02 10
  imuflow evaluate --dataset broad DIR --filters mahony --optimise mahony.kp=0.01:2
  imuflow evaluate --list

exit status: 0 ok; 1 something failed (a run that failed is NaN in the report, which is still
written); 2 usage error.
"""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    from imuflow.datasets import READERS
    from imuflow.evaluate import METRICS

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
        type=filter_name,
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
        type=positive_int,
        default=None,
        metavar="N",
        help="parallel workers (default: the CPUs available)",
    )
    run.add_argument(
        "--out", type=path, metavar="DIR", help="folder for results.csv, group_means.csv, report.md, figures"
    )
    run.add_argument(
        "--report",
        type=path,
        metavar="DIR",
        help="also write DIR/report.html: tables and figures on one self-contained page",
    )
    run.add_argument("--no-figures", action="store_true", help="write no figures (they need matplotlib)")
    run.add_argument(
        "--list", action="store_true", help="list the available filters and dataset kinds, then exit"
    )
    return ev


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
            raise Usage(f"--grid expects [FILTER.]PARAM=VALUES, got {g!r}")
        target, dot, param = lhs.rpartition(".")
        for f in [target] if dot else a.filters:
            if f not in grids:
                raise Usage(f"--grid names filter {f!r}, which is not in --filters")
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
            raise Usage(
                f"--optimise expects FILTER.PARAM=LOW:HIGH with LOW < HIGH and FILTER in --filters, got {o!r}"
            )
        bounds.setdefault(target, {})[param] = (low, high)
    return grids, bounds


def run(a: argparse.Namespace) -> int:
    """``imuflow evaluate``: runs, writes the report, returns 0 or 1 (failed runs)."""
    from imuflow.datasets import open_dataset
    from imuflow.evaluate import evaluate, expand, optimise
    from imuflow.evaluate.results import format_params
    from imuflow.evaluate.runner import check_metrics
    from imuflow.report import markdown_report, write_report

    if a.list:
        return _list()
    if not a.dataset or not a.filters:
        raise Usage("--dataset KIND DIR and --filters are required (or --list)")
    kind, folder = a.dataset
    from imuflow.datasets import READERS

    if kind.lower() not in READERS:
        raise Usage(f"unknown dataset kind {kind!r} (choose from {', '.join(READERS)})")
    try:
        check_metrics(a.metrics)
    except ValueError as e:
        raise Usage(str(e)) from None
    check_destination("--out", a.out, folder=True)
    check_destination("--report", a.report, folder=True)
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
