"""``imuflow track FILE``: positions of a foot-mounted or hand-held IMU by dead reckoning (seed
§V.3; :func:`imuflow.position.track`), written to a result file, with the stride table."""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path
from typing import Any

from imuflow.cli._common import (
    Usage,
    check_destination,
    check_out,
    check_output_options,
    filter_options,
    make_filter,
    output_options,
    parse_values,
    path,
    product_parser,
    publish,
    read_one,
    reader_options,
    write_out,
)

EXAMPLES = """examples:
  imuflow track short_walk.csv --out walk.parquet
  imuflow track imu_sample.csv --sensor left_sensor --rate 204.8 --strides left_strides.csv
  imuflow track walk.npz --causal --set detector.kind=ared --out walk.h5
  imuflow track reach.npz --method dedrift --filter offline --report page/

exit status: 0 ok; 1 the file could not be read, processed or written; 2 usage error.
"""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    p = product_parser(
        sub,
        "track",
        help="positions by dead reckoning with zero-velocity updates, and the stride table",
        description="Read the recording in FILE and track its position (imuflow.position.track): strapdown "
        "integration with an error-state Kalman filter updated at zero-velocity samples and an RTS "
        "smoother (--method eskf, the default; --causal for the forward filter alone), or rest-to-"
        "rest velocity de-drift with an orientation filter's attitude (--method dedrift). Writes "
        "positions, velocity and the stance samples to --out, the stride table to --strides.",
        epilog=EXAMPLES,
        file="the recording",
    )
    p.add_argument("--strides", type=path, metavar="FILE", help="write the stride table (CSV)")
    track_options(p, short=True)
    reader_options(p)
    filter_options(p)
    output_options(p)
    return p


def track_options(p: argparse.ArgumentParser, *, short: bool = False) -> None:
    """``--track-method`` (``--method`` with ``short``, in ``imuflow track``), ``--causal``,
    ``--track-set detector.X=…`` / ``eskf.X=…`` / ``X=…``."""
    g = p.add_argument_group("position")
    g.add_argument(
        *(("--method",) if short else ("--track-method",)),
        dest="track_method",
        default="eskf",
        choices=["eskf", "dedrift"],
        help="eskf (default) or dedrift (hand-held)",
    )
    g.add_argument("--causal", action="store_true", help="the forward filter only, no smoothing")
    g.add_argument(
        "--track-set",
        dest="track_set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a setting of the tracker: detector.FIELD, eskf.FIELD (imuflow.position.Detector, "
        "EskfSettings) or an argument of position.track such as gravity=9.80665; repeatable",
    )


def track_kwargs(a: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments of :func:`imuflow.position.track` the options ask for, typed by the
    declared fields of ``Detector`` and ``EskfSettings``."""
    import inspect

    from imuflow import position
    from imuflow.errors import ImuflowError

    groups: dict[str, dict[str, Any]] = {"detector": {}, "eskf": {}}
    classes = {"detector": position.Detector, "eskf": position.EskfSettings}
    plain: dict[str, Any] = {}
    allowed = {
        k
        for k, v in inspect.signature(position.track).parameters.items()
        if v.kind is inspect.Parameter.KEYWORD_ONLY and k not in ("rate", "timestamps", "zupt", "quat", "q0")
    }
    for item in a.track_set:
        key, sep, text = item.partition("=")
        vals = parse_values(text) if sep else []
        if not sep or len(vals) != 1:
            raise Usage(f"--track-set expects KEY=VALUE with one value, got {item!r}")
        v = vals[0]
        group, dot, name = key.strip().partition(".")
        if dot:
            if group not in classes:
                raise Usage(f"--track-set {key}: expected detector.FIELD or eskf.FIELD")
            kinds = {f.name: f.type for f in dataclasses.fields(classes[group])}
            if name not in kinds:
                raise Usage(
                    f"--track-set {key}: {classes[group].__name__} has no field {name!r} ({', '.join(kinds)})"
                )
            if "float" in str(kinds[name]) and isinstance(v, int) and not isinstance(v, bool):
                v = float(v)
            groups[group][name] = v
        else:
            if group not in allowed - {"detector", "eskf", "method", "smooth"}:
                raise Usage(f"--track-set {key}: not a setting of position.track")
            plain[group] = float(v) if isinstance(v, int) and not isinstance(v, bool) else v
    out: dict[str, Any] = {"method": a.track_method, "smooth": not a.causal, **plain}
    try:
        for group, values in groups.items():
            if values:
                out[group] = classes[group](**values)
    except (ImuflowError, TypeError) as e:
        raise Usage(str(e)) from None
    return out


def write_strides(dest: Path, strides: Any) -> None:
    """The stride table as CSV, one row per stride (SI units, sample indices)."""
    import csv

    names = [f.name for f in dataclasses.fields(strides)]
    cols = [getattr(strides, n) for n in names]

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(["stride", *names])
            for i in range(len(strides)):
                w.writerow([i, *(repr(c[i].item()) for c in cols)])

    publish(dest, True, write)
    print("wrote", dest)


def run(a: argparse.Namespace) -> int:
    """``imuflow track``: one recording's positions, to a file or a summary."""
    import numpy as np

    from imuflow import position
    from imuflow.batch import Job, position_result
    from imuflow.errors import ImuflowError

    f = make_filter(a)
    check_output_options(a)
    check_out(a)
    check_destination("--strides", a.strides, overwrite=a.overwrite)
    opts = track_kwargs(a)
    t0 = time.perf_counter()
    rec = read_one(a)
    job = Job(a.file, a.out or a.file, f, signals=not a.no_signals, product="position", track=opts)
    try:
        rf, tr = position_result(rec, job)
    except ImuflowError as e:
        raise type(e)(f"{a.file}: {e}") from None
    elapsed = time.perf_counter() - t0
    pos = rf.pos
    s = rf.meta["strides"]
    n = len(s["start"])
    closure = float(np.hypot(*(pos[-1, :2] - pos[0, :2])))
    print(
        f"{a.file}: {len(rec)} samples, {rec.time[-1] - rec.time[0]:.1f} s at {rec.nominal_rate:g} Hz; "
        f"method {opts['method']}{' (causal)' if a.causal else ''}"
    )
    line = (
        f"  path {position.distance(pos):.2f} m, {n} strides"
        + (f" (mean {float(np.nanmean(s['length'])):.2f} m)" if n else "")
        + f", zero velocity {float(np.mean(rf.zupt)):.0%} of samples, end {closure:.3f} m from the start"
    )
    if rec.pos is not None:
        summ = position.summary(pos, rec.pos)
        line += "; against the file's reference: " + ", ".join(f"{k} {v:.3g}" for k, v in summ.items())
    print(line + f"; {elapsed:.2f} s")
    if a.out is not None:
        write_out(a, rf)
    if a.strides is not None:
        from imuflow.position import Strides

        write_strides(a.strides, Strides(**{k: np.asarray(v) for k, v in s.items()}))
    if a.report is not None:
        from imuflow.report import track_report

        print("wrote", track_report(rec, tr, a.report, settings=rf.settings))
    return 0
