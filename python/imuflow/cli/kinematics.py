"""``imuflow kinematics FILE``: the upper-limb chain of a multi-sensor recording (seed §V.2):
orientations of each sensor, sensor-to-segment calibration (:func:`imuflow.kinematics.calibrate`:
the still pose plus the elbow's axis from the movement), ISB joint angles and the elbow, wrist
and hand positions, written to a result file."""

from __future__ import annotations

import argparse
import time
from typing import Any

from imuflow.cli._common import (
    Usage,
    check_out,
    check_output_options,
    filter_options,
    make_filter,
    output_options,
    parse_values,
    product_parser,
    read_options,
    reader_options,
    write_out,
)

EXAMPLES = """examples:
  imuflow kinematics full_body_example_data.mat --side right --trunk-axis 0,0,-1 --out right_arm.csv
  imuflow kinematics session.mat --side left --map upper_arm=LUA,forearm=LFA,hand=LH,trunk=STERNUM
  imuflow kinematics session.mat --side right --method static --report page/ --degrees --out arm.h5

Segments are found by name (upper_arm_right, forearm_right, hand_right; trunk: upper_back,
trunk, thorax, sternum) unless --map names them. Orientations are 6D by default (no
magnetometer: indoor fields turn neighbouring sensors' headings apart); --nine-d uses it.
exit status: 0 ok; 1 the file could not be read, calibrated or written; 2 usage error.
"""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    p = product_parser(
        sub,
        "kinematics",
        help="upper-limb joint angles and positions from a multi-sensor recording",
        description="Read the sensors of FILE, estimate each one's orientation, calibrate the "
        "sensor-to-segment mountings (imuflow.kinematics.calibrate: the stillest second's pose, "
        "plus the elbow's flexion axis and the forearm's heading from the movement when the "
        "elbow moves enough), then write the ISB shoulder, elbow and wrist angles and the elbow, "
        "wrist and hand positions to --out.",
        epilog=EXAMPLES,
        file="a recording of several sensors",
    )
    arm_options(p)
    reader_options(p, sensor=False)
    filter_options(p)
    output_options(p)
    return p


def arm_options(p: argparse.ArgumentParser) -> None:
    """``--side``, ``--map``, ``--method``, ``--trunk-axis``, ``--forward``, ``--nine-d``."""
    g = p.add_argument_group("the arm")
    g.add_argument("--side", choices=["right", "left"], default="right", help="the arm (default right)")
    g.add_argument(
        "--map",
        action="append",
        default=[],
        metavar="SEGMENT=SENSOR",
        help="the sensor of a segment (trunk, upper_arm, forearm, hand), comma-separated or repeated",
    )
    g.add_argument(
        "--method",
        choices=["auto", "static"],
        default="auto",
        help="auto: kinematics.calibrate (static pose, functional elbow axis when it moves); "
        "static: the pose only",
    )
    g.add_argument(
        "--trunk-axis",
        metavar="X,Y,Z",
        help="the trunk sensor's axis pointing forward out of the chest, in its frame "
        "(e.g. 0,0,-1 on the back)",
    )
    g.add_argument(
        "--forward",
        metavar="X,Y,Z",
        help="instead of --trunk-axis: the global direction the subject faces in the still pose",
    )
    g.add_argument("--nine-d", action="store_true", help="use the magnetometer in the orientations")


def arm_kwargs(a: argparse.Namespace) -> dict[str, Any]:
    """The options of :func:`imuflow.batch.arm_result` that :func:`arm_options` gave."""
    from imuflow.batch import SEGMENT_NAMES

    def vector(text: str | None, option: str) -> list[float] | None:
        if text is None:
            return None
        v = parse_values(text)
        if len(v) != 3 or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            raise Usage(f"{option} expects three numbers X,Y,Z, got {text!r}")
        return [float(x) for x in v]

    axis, forward = vector(a.trunk_axis, "--trunk-axis"), vector(a.forward, "--forward")
    if axis is not None and forward is not None:
        raise Usage("give --trunk-axis or --forward, not both")
    given: dict[str, str] = {}
    for item in (x for m in a.map for x in m.split(",") if x):
        seg, sep, sensor = item.partition("=")
        if not sep or seg not in SEGMENT_NAMES:
            names = ", ".join(SEGMENT_NAMES)
            raise Usage(f"--map expects SEGMENT=SENSOR with SEGMENT one of {names}, got {item!r}")
        given[seg] = sensor
    return {
        "side": a.side,
        "map": given,
        "method": a.method,
        "trunk_axis": axis,
        "forward": forward,
        "nine_d": bool(a.nine_d),
    }


def run(a: argparse.Namespace) -> int:
    """``imuflow kinematics``: one arm of a recording, to a file or a summary."""
    import numpy as np

    from imuflow import io
    from imuflow.batch import Job, arm_result
    from imuflow.errors import ImuflowError

    f = make_filter(a)
    check_output_options(a)
    check_out(a)
    opts = arm_kwargs(a)
    t0 = time.perf_counter()
    recs = io.read_all(a.file, format=a.format, **read_options(a))
    job = Job(a.file, a.out or a.file, f, product="arm", arm=opts)
    try:
        rf, kin, cal = arm_result(recs, job)
    except ImuflowError as e:
        if any(k in str(e) for k in ("needs `trunk_axis`", "No sensor found", "has no sensor")):
            raise Usage(str(e)) from None  # what the options must say
        raise type(e)(f"{a.file}: {e}") from None
    elapsed = time.perf_counter() - t0
    seg = rf.meta["sensors"]
    first = next(r for r in recs if r.name == seg["upper_arm"])
    deg = np.degrees
    flex = deg(kin.elbow["flexion"])
    print(
        f"{a.file}: {a.side} arm, sensors {', '.join(f'{k}={v}' for k, v in seg.items())}; "
        f"{len(first)} samples at {first.nominal_rate:g} Hz; {'9D' if a.nine_d else '6D'} {f!r}"
    )
    print(
        f"  calibration {cal.method}; elbow flexion {np.nanpercentile(flex, 1):.1f} to "
        f"{np.nanpercentile(flex, 99):.1f}° (1st–99th percentile), shoulder elevation up to "
        f"{np.nanpercentile(deg(kin.shoulder.angles[:, 1]), 99):.1f}°; {elapsed:.2f} s"
    )
    for note in cal.notes:
        print(f"  note: {note}")
    if a.out is not None:
        write_out(a, rf)
    if a.report is not None:
        from imuflow.report import kinematics_report

        page = kinematics_report(kin, a.report, rate=first.nominal_rate, calibration=cal, title=str(a.file))
        print("wrote", page)
    return 0
