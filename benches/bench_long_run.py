"""A day-long recording through ``imuflow run``: peak memory and time, and the same result as
the in-memory run.

Writes (once, cached in ``--data``) a simulated ``--hours``-hour 100 Hz 9D recording (MEMS
errors) as a CSV file (the core's shortest round-trip text) and as an imuflow Parquet recording,
then runs ``python -m imuflow run FILE --out OUT.h5`` on each in a child process (the command
streams causal filters chunk by chunk: ``imuflow.io.read_chunks`` → ``update`` → the result
writer) and reports the child's peak RSS (``VmHWM``, Linux) and wall time; the output's quaternions
are compared bit for bit with ``ComplementaryFilter().run`` on the whole recording in memory.

Never part of the tests; asserts nothing.

    python benches/bench_long_run.py                 # 24 h: 8.64 M rows (~1.3 GB of CSV)
    python benches/bench_long_run.py --hours 1
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import imuflow
from imuflow import _core, io, simulate
from imuflow.recording import Recording


def make(folder: Path, hours: float) -> tuple[Path, Path]:
    folder.mkdir(parents=True, exist_ok=True)
    csv, parquet = folder / f"day_{hours:g}h.csv", folder / f"day_{hours:g}h.parquet"
    if csv.exists() and parquet.exists():
        return csv, parquet
    print(f"simulating {hours:g} h at 100 Hz ...", flush=True)
    # One simulated hour repeated: the simulator's memory for a whole day would dwarf the run's.
    hour = simulate.simulate(simulate.random_motion(3600.0, 100.0, seed=7), seed=7)
    reps = max(1, round(hours))
    n = len(hour)
    tmp = csv.with_suffix(".tmp")
    with open(tmp, "wb") as fh:
        fh.write(b"time,gx,gy,gz,ax,ay,az,mx,my,mz\n")
        for r in range(reps):
            t = (np.arange(n) + r * n) / 100.0
            table = np.column_stack([t, hour.gyr, hour.acc, hour.mag])
            for i in range(0, n, 1 << 16):
                fh.write(_core.io_csv_rows(np.ascontiguousarray(table[i : i + (1 << 16)])))
    os.replace(tmp, csv)
    rec = Recording(
        gyr=np.tile(hour.gyr, (reps, 1)),
        acc=np.tile(hour.acc, (reps, 1)),
        mag=np.tile(hour.mag, (reps, 1)),
        rate=100.0,
        name="day",
    )
    io.write(parquet, rec)
    return csv, parquet


def run_child(src: Path, out: Path) -> tuple[float, float]:
    """Wall seconds and peak RSS (MB) of ``imuflow run`` in a child process."""
    out.unlink(missing_ok=True)
    # VmHWM, the peak of this process image (getrusage's ru_maxrss would carry the forking
    # parent's peak across exec).
    code = (
        "import sys\n"
        "from imuflow.cli import main\n"
        f"status = main(['run', {str(src)!r}, '--out', {str(out)!r}])\n"
        "print(next(l.split()[1] for l in open('/proc/self/status') if l.startswith('VmHWM')))\n"
        "sys.exit(status)\n"
    )
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    wall = time.perf_counter() - t0
    return wall, int(p.stdout.strip().splitlines()[-1]) / 1024.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--hours", type=float, default=24.0)
    ap.add_argument("--data", type=Path, default=Path(tempfile.gettempdir()) / "imuflow_bench_long")
    args = ap.parse_args()
    csv, parquet = make(args.data, args.hours)
    print(f"imuflow {imuflow.__version__}, load {os.getloadavg()[0]:.2f}")
    for src in (csv, parquet):
        out = args.data / f"{src.stem}_{src.suffix[1:]}.h5"
        wall, rss = run_child(src, out)
        whole = io.read(src)  # the in-memory run of the same file (CSV: its timestamps)
        expect = imuflow.ComplementaryFilter().run(whole).quat
        del whole
        got = io.read_result(out).result.quat
        same = got.shape == expect.shape and bool(np.array_equal(got, expect))
        print(
            f"{src.name:<22} {src.stat().st_size / 1e6:8.0f} MB in: imuflow run {wall:6.1f} s, peak RSS "
            f"{rss:6.0f} MB; quaternions equal to the in-memory run: {same} (load {os.getloadavg()[0]:.2f})"
        )
    whole_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"this process, reading each file whole and filtering it in memory: peak RSS {whole_rss:.0f} MB")


if __name__ == "__main__":
    main()
