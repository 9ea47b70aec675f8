"""``python -m imuflow`` / ``imuflow``: the demonstration on built-in data, or ``evaluate``.

* ``imuflow demo`` (the default) simulates a recording and scores every filter on it
  (:mod:`imuflow.demo`); nothing is downloaded.
* ``imuflow evaluate ...`` benchmarks filters on a dataset (``imuflow evaluate --help``,
  :mod:`imuflow.evaluate`).
"""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else list(argv)
    if args[:1] == ["evaluate"]:
        from imuflow.evaluate import main as evaluate_main

        return evaluate_main(args[1:])
    parser = argparse.ArgumentParser(prog="imuflow", description=__doc__)
    sub = parser.add_subparsers(dest="command")
    sub.add_parser("demo", help="run the demonstration on built-in data (the default)")
    sub.add_parser("evaluate", help="benchmark filters on a dataset (imuflow evaluate --help)")
    parser.parse_args(args)
    from imuflow.demo import main as demo_main

    demo_main()
    return 0


if __name__ == "__main__":
    sys.exit(main())
