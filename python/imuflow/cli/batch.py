"""``imuflow batch DIR|GLOB --out DIR``: orientation or positions for every recording of a folder,
on all cores or a Dask cluster (:mod:`imuflow.batch`)."""

from __future__ import annotations

import argparse
import sys
import textwrap
from typing import Any

from imuflow.cli._common import (
    Usage,
    check_destination,
    check_output_options,
    filter_options,
    make_filter,
    output_options,
    path,
    positive_int,
    read_options,
    reader_options,
)
from imuflow.cli.kinematics import arm_kwargs, arm_options
from imuflow.cli.track import track_kwargs, track_options

EXAMPLES = """examples:
  imuflow batch recordings/ --out results/
  imuflow batch 'site-*/**/*.npz' --out results/ --jobs 8 --out-format result-parquet
  imuflow batch walks/ --product position --out tracks/ --out-format result-hdf5
  imuflow batch sessions/ --product arm --side left --trunk-axis 0,0,-1 --out arms/
  imuflow batch gaitmap/ --rate 204.8 --out results/
  imuflow batch /shared/recordings --out /shared/results --scheduler tcp://head-node:8786

Finished outputs are skipped (--overwrite replaces them), so an interrupted batch is resumed by
running the same command again; inputs that failed before are listed again without a new attempt
while they and the settings are unchanged (--retry-failed tries them). Outputs are written under a
temporary name and renamed, so a partial output is never left behind.

exit status: 0 every input processed (now or before); 1 one or more inputs failed (listed in
the summary); 2 usage error.
"""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    from imuflow.batch import PRODUCTS

    batch = sub.add_parser(
        "batch",
        help="orientation or positions for every recording of a folder (all cores, or a Dask cluster)",
        description=textwrap.fill(
            "Run an orientation filter (or the position tracker, --product position) over every "
            "recording in DIR (its files of a known format) or matched by GLOB ('**' recursive), "
            "writing one result per input into --out. Resumable, a bad file never stops the rest, "
            "nothing is overwritten without --overwrite.",
            width=88,
        ),
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    batch.add_argument(
        "inputs", metavar="DIR|GLOB", help="a folder of recordings or a glob pattern (quote it)"
    )
    batch.add_argument("--out", type=path, required=True, metavar="DIR", help="folder for the results")
    batch.add_argument(
        "--overwrite", action="store_true", help="replace existing results (default: skip them)"
    )
    batch.add_argument(
        "--retry-failed", action="store_true", help="try again the inputs that failed in an earlier run"
    )
    batch.add_argument(
        "--product",
        default="orientation",
        choices=list(PRODUCTS),
        help="what to compute: orientation (default), position (imuflow track) or arm (imuflow "
        "kinematics: one result per file of several sensors)",
    )
    batch.add_argument(
        "--out-format",
        default="result-csv",
        choices=["result-csv", "result-parquet", "result-hdf5"],
        help="result file format (default result-csv)",
    )
    where = batch.add_argument_group("where to run")
    where.add_argument(
        "--jobs", type=positive_int, metavar="N", help="worker processes on this machine (default: all CPUs)"
    )
    where.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="a Dask scheduler (tcp://host:8786) to run on: one task per recording; inputs and --out "
        "must be reachable by every worker",
    )
    where.add_argument(
        "--chunk",
        type=positive_int,
        default=None,
        metavar="SAMPLES",
        help="samples per streamed chunk (memory bound)",
    )
    where.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    where.add_argument(
        "--all", action="store_true", help="list every input in the summary, not only the failed"
    )
    reader_options(batch, sensor=False)
    filter_options(batch)
    track_options(batch)
    arm_options(batch)
    output_options(batch)
    return batch


def run(a: argparse.Namespace) -> int:
    """``imuflow batch``: a folder through one product; returns 1 when any input failed."""
    from imuflow.batch import CHUNK, run_batch

    f = make_filter(a)
    check_output_options(a)
    if not a.inputs.strip():
        raise Usage(f"expected a folder, a file or a glob pattern, got {a.inputs!r}")
    check_destination("--out", a.out, folder=True)
    if a.product != "position" and (a.track_set or a.causal or a.track_method != "eskf"):
        raise Usage("--track-method, --causal and --track-set go with --product position")
    arm_given = a.map or a.trunk_axis or a.forward or a.nine_d or a.method != "auto" or a.side != "right"
    if a.product != "arm" and arm_given:
        raise Usage("--side, --map, --trunk-axis, --forward, --nine-d and --method go with --product arm")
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
        read=read_options(a),
        product=a.product,
        track=track_kwargs(a) if a.product == "position" else None,
        arm=arm_kwargs(a) if a.product == "arm" else None,
        retry_failed=a.retry_failed,
    )
    if not report.outcomes:
        print(f"imuflow batch: error: no recordings found in {a.inputs!r}", file=sys.stderr)
        return 1
    print(report.table(all_rows=a.all))
    if not report.ok:
        print(
            f"imuflow batch: error: {len(report.failed)} of {len(report.outcomes)} input(s) failed "
            "(listed above)",
            file=sys.stderr,
        )
    return 0 if report.ok else 1
