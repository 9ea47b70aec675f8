"""``python -m imuflow``: a short demonstration on built-in data (no downloads)."""

from __future__ import annotations

import argparse
import sys

import numpy as np


def _rotation_demo() -> None:
    from imuflow import rotation as rot

    print("imuflow rotation demo: a sensor pitched to 90° (the seed's Fig. 5 gimbal lock)")
    for pitch in (0.0, 45.0, 89.0, 90.0):
        q = rot.from_euler("ZYX", [30.0, pitch, 20.0], degrees=True)
        ypr = rot.to_euler(q, "ZYX", degrees=True, suppress_warnings=True)
        back = rot.from_euler("ZYX", ypr, degrees=True)
        err = np.degrees(rot.angle_between(q, back))
        print(
            f"  pitch {pitch:5.1f}°: quaternion {np.array2string(q, precision=4)}  "
            f"yaw/pitch/roll {np.array2string(ypr, precision=2)}°  round-trip error {err:.1e}°"
        )
    print("  At 90° only yaw − roll is defined; the quaternion and matrix stay exact.")


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else list(argv)
    if args[:1] == ["evaluate"]:  # benchmark filters on a dataset: see imuflow.evaluate
        from imuflow.evaluate import main as evaluate_main

        return evaluate_main(args[1:])
    parser = argparse.ArgumentParser(prog="imuflow", description=__doc__)
    sub = parser.add_subparsers(dest="command")
    sub.add_parser("demo", help="run the demonstration on built-in data (the default)")
    sub.add_parser("evaluate", help="benchmark filters on a dataset (imuflow evaluate --help)")
    parser.parse_args(args)
    _rotation_demo()
    from imuflow.filters import demo as _filters_demo  # issue 4: filters on simulated data

    print()
    print(_filters_demo())
    return 0


if __name__ == "__main__":
    sys.exit(main())
