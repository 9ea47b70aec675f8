"""``imuflow run FILE``: one orientation filter over one recording, the result written to a file
(:mod:`imuflow.io.results`) or summarised."""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field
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
    path,
    product_parser,
    publish,
    read_one,
    read_options,
    reader_options,
    result_format,
    write_out,
)

EXAMPLES = """examples:
  imuflow run walk.npz --out walk.csv
  imuflow run trial.h5 --filter kalman --set acc_gate=2.0 --out trial.parquet --orientation euler --degrees
  imuflow run trial.npz --filter offline --set tau_mag=12 --out trial.h5
  imuflow run imu_sample.csv --sensor left_sensor --rate 204.8 --out left.parquet

exit status: 0 ok; 1 the file could not be read, processed or written; 2 usage error.
"""


def add_parser(sub: Any) -> argparse.ArgumentParser:
    run = product_parser(
        sub,
        "run",
        help="run an orientation filter over one recording and write the result",
        description="Read the recording in FILE, run an orientation filter on it and write the orientation, "
        "bias, rest/rejection flags and gaps (and the input signals) to --out (.csv, .parquet or "
        ".h5, read back by imuflow.io.read_result). Without --out, print a summary.",
        epilog=EXAMPLES,
        file="the recording",
    )
    run.add_argument(
        "--plot", type=path, metavar="FILE", help="also save a figure of the orientation (needs matplotlib)"
    )
    reader_options(run)
    filter_options(run)
    output_options(run)
    return run


@dataclass
class Tally:
    """What the summary of a run says, gathered chunk by chunk (a streamed run never holds the
    whole result)."""

    samples: int = 0
    start: float = 0.0
    end: float = 0.0
    rate: float = 0.0
    ninedof: bool = False
    counts: dict[str, int] = field(default_factory=dict)
    last: Any = None

    def add(self, rec: Any, res: Any) -> None:
        import numpy as np

        if not self.samples:
            self.start, self.rate, self.ninedof = float(rec.time[0]), rec.nominal_rate, rec.mag is not None
        self.samples += len(rec)
        self.end = float(rec.time[-1])
        for k in ("rest", "acc_rejected", "mag_rejected", "gap"):
            self.counts[k] = self.counts.get(k, 0) + int(np.sum(getattr(res, k)))
        self.last = res

    def lines(self, f: Any, elapsed: float, source: Path) -> list[str]:
        """Two lines: the recording, then the final orientation and the diagnostics (the
        magnetometer's only when there is one)."""
        import numpy as np

        res, n = self.last, max(self.samples, 1)
        yaw, pitch, roll = np.degrees(res.euler("ZYX")[-1])
        share = {k: v / n for k, v in self.counts.items()}
        diag = [f"rest {share['rest']:.0%}", f"acc rejected {share['acc_rejected']:.0%}"]
        if self.ninedof:
            diag.append(f"mag rejected {share['mag_rejected']:.0%}")
        diag.append(f"gaps {self.counts['gap']}")
        return [
            f"{source}: {self.samples} samples, {self.end - self.start:.1f} s at {self.rate:g} Hz, "
            f"{'9D' if self.ninedof else '6D'}, {f!r}",
            f"  final yaw/pitch/roll {yaw:.2f}/{pitch:.2f}/{roll:.2f}°, {', '.join(diag)}; final bias "
            f"{np.degrees(res.bias[-1]).round(3).tolist()} °/s; {elapsed:.2f} s",
        ]


def run(a: argparse.Namespace) -> int:
    """``imuflow run``: one recording through one filter, to a file or a summary."""
    from imuflow.errors import ImuflowError
    from imuflow.filters import OfflineEstimator
    from imuflow.io.results import ResultFile, describe

    f = make_filter(a)
    check_output_options(a)
    check_out(a)
    plot: Any = None
    if a.plot is not None:
        import importlib.util

        if importlib.util.find_spec("matplotlib") is None:
            raise Usage("--plot needs matplotlib (pip install 'imuflow[plot]')")
        from matplotlib.figure import Figure

        kinds = Figure().canvas.get_supported_filetypes()
        if a.plot.suffix.lower().lstrip(".") not in kinds:
            ends = ", .".join(sorted(kinds))
            raise Usage(f"--plot {a.plot}: expected a figure file name ending in .{ends}")
        check_destination("--plot", a.plot, overwrite=a.overwrite)
        from imuflow import plot
    t0 = time.perf_counter()
    tally = Tally()
    if a.out is not None and plot is None and a.report is None and not isinstance(f, OfflineEstimator):
        # Streamed: the file is read, filtered and written chunk by chunk (bounded memory for a
        # day-long recording), the same result as one run (the filters' update continues it).
        from imuflow import io
        from imuflow.batch import CHUNK, Job, _stream

        read = read_options(a)
        job = Job(a.file, a.out, f, a.format, result_format(a.out), a.orientation, a.seq, a.degrees,
                  not a.no_signals, CHUNK, a.overwrite, read)  # fmt: skip
        chunks = io.read_chunks(a.file, CHUNK, format=a.format, sensor=a.sensor, **read)
        try:
            publish(a.out, a.overwrite, lambda tmp: _stream(job, tmp, chunks, tally.add))
        except ImuflowError as e:
            raise type(e)(str(e) if str(a.file) in str(e) else f"{a.file}: {e}") from None
        print("\n".join(tally.lines(f, time.perf_counter() - t0, a.file)))
        print("wrote", a.out)
        return 0
    rec = read_one(a)
    try:
        res = f.run(rec)
    except ImuflowError as e:
        raise type(e)(f"{a.file}: {e}") from None
    elapsed = time.perf_counter() - t0
    tally.add(rec, res)
    rf = ResultFile.of(rec, res, signals=not a.no_signals, meta={"source": str(a.file)})
    rf.settings = describe(f)
    print("\n".join(tally.lines(f, elapsed, a.file)))
    if a.out is not None:
        write_out(a, rf)
    if plot is not None:
        fig = plot.orientation(res, rec, seq=a.seq)  # Euler angles with gimbal-lock rows shaded
        plot.save(fig, a.plot)
        print("wrote", a.plot)
    if a.report is not None:
        from imuflow.report import run_report

        print("wrote", run_report(rec, res, a.report, filter=f, seq=a.seq))
    return 0
