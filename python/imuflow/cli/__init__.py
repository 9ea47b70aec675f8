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
* ``imuflow track FILE``: positions by dead reckoning with zero-velocity updates (seed §V.3,
  :func:`imuflow.position.track`), and the stride table.
* ``imuflow kinematics FILE``: the upper-limb chain of a multi-sensor recording (seed §V.2):
  calibration, ISB joint angles, elbow/wrist/hand positions (:mod:`imuflow.kinematics`).
* ``imuflow batch DIR|GLOB --out DIR``: orientation or positions (``--product``) for a folder, on
  all cores or a Dask cluster (:mod:`imuflow.batch`).

One module per command (``cli/info.py``, ``cli/run.py`` …), each with ``add_parser(sub)`` and
``run(args)``; the options they share (how a file is read, the filter, the result files) are
declared once in ``cli/_common.py``.

Exit status: 0 when everything ran, 1 when something failed (a dataset that cannot be read, a
filter that failed on a trial: the report is still written, with NaN for that run), 2 for a usage
error (an unknown option, filter, dataset kind or malformed value). Filter names come from
:data:`imuflow.filters.FILTERS` and :data:`imuflow.evaluate.PEERS`, dataset kinds from
:data:`imuflow.datasets.READERS`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from imuflow.cli import allan, batch, evaluate, info, kinematics, run, track
from imuflow.cli._common import Usage, parse_values, path

__all__ = ["main", "parse_values"]

#: Every command's module, by name: each has ``add_parser(sub)`` and ``run(args)``.
COMMANDS: dict[str, Any] = {
    "evaluate": evaluate,
    "allan": allan,
    "info": info,
    "run": run,
    "track": track,
    "kinematics": kinematics,
    "batch": batch,
}


def _demo_parser(sub: Any) -> argparse.ArgumentParser:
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
        type=path,
        default=None,
        metavar="DIR",
        help="the report folder (default: ./imuflow-demo in the current directory)",
    )
    demo.add_argument("--no-report", action="store_true", help="print the tables only, write no files")
    return demo


def _parser() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    from imuflow import __version__

    p = argparse.ArgumentParser(
        prog="imuflow",
        description="imuflow: raw IMU data to 3D orientation, position and joint kinematics. Without a "
        "command, runs the demo.",
        epilog="exit status: 0 ok, 1 something failed, 2 usage error. "
        "'imuflow COMMAND --help' describes a command.",
    )
    p.add_argument("--version", action="version", version=f"imuflow {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    commands = {"demo": _demo_parser(sub)}
    commands.update({name: m.add_parser(sub) for name, m in COMMANDS.items()})
    return p, commands


def main(argv: Sequence[str] | None = None) -> int:
    """Runs one ``imuflow`` command and returns its exit status (0 ok, 1 failure, 2 usage).

    >>> main(["evaluate", "--list"])  # doctest: +ELLIPSIS
    available filters: ... complementary ... euler ... offline
    dataset kinds: broad
    0
    """
    import warnings

    from imuflow.errors import ImuflowError

    parser, commands = _parser()
    args = list(sys.argv[1:] if argv is None else argv)
    try:
        a = parser.parse_args(args)
    except SystemExit as e:  # --help, --version (0) and usage errors (2)
        return int(e.code or 0)
    command = a.command or "demo"
    show = warnings.showwarning

    def tell(
        message: Any, category: Any, filename: str, lineno: int, file: Any = None, line: Any = None
    ) -> None:
        from imuflow.errors import ImuflowWarning

        if issubclass(category, ImuflowWarning):  # about the user's data: no library file:line
            print(f"imuflow {command}: warning: {message}", file=sys.stderr)
        else:
            show(message, category, filename, lineno, file, line)

    warnings.showwarning = tell
    try:
        if command == "demo":
            from imuflow.demo import main as demo_main

            out = getattr(a, "out", None)
            demo_main(None if getattr(a, "no_report", False) else (out or Path("imuflow-demo")))
            return 0
        return int(COMMANDS[command].run(a))
    except Usage as e:
        commands[command].print_usage(sys.stderr)
        print(f"imuflow {command}: error: {e}", file=sys.stderr)
        return 2
    except ImuflowError as e:
        print(f"imuflow {command}: error: {e}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # `imuflow info x | head`: the reader left; no traceback
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    finally:
        warnings.showwarning = show


if __name__ == "__main__":
    sys.exit(main())
