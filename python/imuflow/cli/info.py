"""``imuflow info FILE``: what a reader of :mod:`imuflow.io` sees in a file."""

from __future__ import annotations

import argparse
import textwrap
from typing import Any

from imuflow.cli._common import path, read_options, reader_options

EXAMPLES = """examples:
  imuflow info ../shared/data/walking/xio/short_walk.csv
  imuflow info imu_sample.csv --rate 204.8 --json
  imuflow info log.csv --format csv --units gyr=deg/s --units acc=g --option rate=100

exit status: 0 the file was read (warnings are printed, not failures); 1 it cannot be read;
2 usage error.
"""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    info = sub.add_parser(
        "info",
        help="what imuflow reads in a file: format, sensors, rate, duration, units, gaps",
        description=textwrap.fill(
            "Read FILE as imuflow.io.read_all does and describe each recording in it: the format "
            "(guessed from the content unless --format), the sensors, samples, rate, duration, the "
            "fields, units declared and guessed, timestamps dropped by the repair policy, gaps, missing "
            "values, and every warning the reader issued. Nothing is written.",
            width=88,
        ),
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    info.add_argument("file", type=path, metavar="FILE", help="the file to read")
    reader_options(info, sensor=False)
    info.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    return info


def describe(rec: Any) -> dict[str, Any]:
    import numpy as np

    from imuflow import _core
    from imuflow.io._common import SI

    m = rec.meta
    t = rec.time
    units, guessed = m.get("units"), m.get("units_guessed")
    if units is None:  # imuflow's own files: the computing units
        units = {k: SI[k] for k in ("gyr", "acc", "mag") if getattr(rec, k) is not None}
    if guessed is None:  # readers that convert themselves (BROAD, own files): checked here as others are
        guessed = {
            k: _core.io_check_units(k, np.ascontiguousarray(getattr(rec, k)), u)[2]
            for k, u in units.items()
            if getattr(rec, k, None) is not None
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
        "missing": m.get("missing", {}),
        "warnings": list(m.get("warnings", [])),
    }


def run(a: argparse.Namespace) -> int:
    """``imuflow info FILE``: describes what the readers see; 0 when read, 1 when not."""
    import json
    import warnings

    from imuflow import io

    opts = read_options(a)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fmt = a.format or io.guess_format(a.file)
        recs = io.read_all(a.file, format=fmt, **opts)
    described = [describe(r) for r in recs]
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
        missing_rows = {k: v for k, v in d["missing"].items() if v}
        if missing_rows:
            print("  missing   " + ", ".join(f"{k} {v} rows (NaN)" for k, v in missing_rows.items()))
    warned = [w for d in described for w in d["warnings"]] + other
    if warned:
        print("\nwarnings")
        for w in warned:
            print(f"  - {w}")
    return 0
