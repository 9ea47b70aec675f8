"""``imuflow kinematics FILE``: the upper-limb chain of a multi-sensor recording (seed §V.2):
orientations of each sensor, sensor-to-segment calibration (:func:`imuflow.kinematics.calibrate`:
the still pose plus the elbow's axis from the movement), ISB joint angles and the elbow, wrist
and hand positions, written to a result file."""

from __future__ import annotations

import argparse
import dataclasses
import time
from typing import Any

from imuflow.cli._common import (
    Usage,
    check_out,
    check_output_options,
    filter_options,
    make_filter,
    output_options,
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

#: Sensor names tried for each segment when --map does not name it ({side} filled in).
NAMES = {
    "trunk": ("trunk", "upper_back", "thorax", "sternum", "torso", "chest"),
    "upper_arm": ("upper_arm_{side}", "{side}_upper_arm", "upperarm_{side}", "upper_arm"),
    "forearm": ("forearm_{side}", "{side}_forearm", "lower_arm_{side}", "forearm"),
    "hand": ("hand_{side}", "{side}_hand", "hand"),
}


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
    reader_options(p, sensor=False)
    filter_options(p)
    output_options(p)
    return p


def segment_map(a: argparse.Namespace, names: list[str]) -> dict[str, str]:
    """Segment → sensor name, from --map and then by the names of :data:`NAMES`."""
    given: dict[str, str] = {}
    for item in (x for m in a.map for x in m.split(",") if x):
        seg, sep, sensor = item.partition("=")
        if not sep or seg not in NAMES:
            raise Usage(f"--map expects SEGMENT=SENSOR with SEGMENT one of {', '.join(NAMES)}, got {item!r}")
        if sensor not in names:
            raise Usage(f"--map {item}: the file has no sensor {sensor!r} (it has {', '.join(names)})")
        given[seg] = sensor
    low = {n.lower(): n for n in names}
    for seg, patterns in NAMES.items():
        if seg in given:
            continue
        hit = next((low[x.format(side=a.side)] for x in patterns if x.format(side=a.side) in low), None)
        if hit is not None:
            given[seg] = hit
    missing = [s for s in ("upper_arm", "forearm") if s not in given]
    if missing:
        raise Usage(
            f"no sensor found for {', '.join(missing)} ({a.side} arm); the file has {', '.join(names)}: "
            "pass --map SEGMENT=SENSOR"
        )
    return given


def run(a: argparse.Namespace) -> int:
    """``imuflow kinematics``: one arm of a recording, to a file or a summary."""
    import numpy as np

    from imuflow import io
    from imuflow import kinematics as K
    from imuflow.cli._common import parse_values
    from imuflow.errors import ImuflowError
    from imuflow.io.results import ResultFile, describe

    f = make_filter(a)
    check_output_options(a)
    check_out(a)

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
    t0 = time.perf_counter()
    recs = io.read_all(a.file, format=a.format, **read_options(a))
    by_name = {r.name: r for r in recs}
    seg = segment_map(a, list(by_name))
    if "trunk" in seg and axis is None and forward is None:
        raise Usage(
            f"the trunk sensor {seg['trunk']!r} needs --trunk-axis (its axis pointing forward out of the "
            "chest, in its own frame) or --forward (the global direction the subject faces)"
        )
    chosen = {s: by_name[n] for s, n in seg.items()}
    if not a.nine_d:  # 6D: each sensor's heading is its own; calibrate finds the relative ones
        chosen = {s: dataclasses.replace(r, mag=None) for s, r in chosen.items()}
    model = K.ArmModel(side=a.side)
    try:
        q = K.orientations(chosen, f)
        if a.method == "static":
            w = K.still_window(chosen, 1.0)
            cal = K.calibrate_static(q, w, model=model, trunk_axis=axis, forward=forward)
        else:
            cal = K.calibrate(chosen, q, model=model, trunk_axis=axis, forward=forward)
        kin = K.arm_kinematics(cal.segments(q), model)
    except ImuflowError as e:
        raise type(e)(f"{a.file}: {e}") from None
    elapsed = time.perf_counter() - t0
    first = chosen["upper_arm"]
    meta = {
        "source": str(a.file),
        "side": a.side,
        "sensors": seg,
        "calibration": {"method": cal.method, "notes": list(cal.notes), "mounts": dict(cal.mounts)},
    }
    rf = ResultFile.of(first, None, joints=kin, signals=False, meta=meta)
    rf.settings = {"product": "arm", "orientation": describe(f), "nine_d": a.nine_d, "method": a.method}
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

        print(
            "wrote",
            kinematics_report(kin, a.report, rate=first.nominal_rate, calibration=cal, title=str(a.file)),
        )
    return 0
