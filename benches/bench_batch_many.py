"""A batch of many small files in constant memory (issue 24): ``--count`` CSV recordings of
``--rows`` samples (100 Hz, 6D) through ``imuflow.batch.run_batch`` (one process, the default
filter, a progress bar on stderr), with the resident memory (VmRSS, sampled every 0.5 s by a
thread) at ten times of the run and the peak (VmHWM). Never part of the tests; asserts nothing.

    python benches/bench_batch_many.py                  # 10 000 files of 200 rows
    python benches/bench_batch_many.py --count 1000
"""

from __future__ import annotations

import argparse
import os
import tempfile
import threading
import time
from pathlib import Path

import numpy as np


def rss(field: str) -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) / 1024
    return float("nan")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--count", type=int, default=10_000)
    ap.add_argument("--rows", type=int, default=200)
    args = ap.parse_args()
    from imuflow.batch import run_batch

    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as d:
        src, out = Path(d) / "in", Path(d) / "out"
        src.mkdir()
        t = np.arange(args.rows) / 100.0
        for k in range(args.count):
            g = rng.normal(0, 0.05, (args.rows, 3))
            a = np.array([0, 0, 9.81]) + rng.normal(0, 0.05, (args.rows, 3))
            np.savetxt(
                src / f"r{k:05d}.csv",
                np.column_stack([t, g, a]),
                delimiter=",",
                fmt="%.6f",
                header="t,gx,gy,gz,ax,ay,az",
                comments="",
            )
        files = sorted(src.iterdir())
        print(f"{args.count} files of {args.rows} rows; load {os.getloadavg()[0]:.2f}")
        samples: list[tuple[float, float]] = []
        done = threading.Event()

        def sample() -> None:
            while not done.wait(0.5):
                samples.append((time.perf_counter() - t0, rss("VmRSS")))

        t0 = time.perf_counter()
        th = threading.Thread(target=sample, daemon=True)
        th.start()
        rep = run_batch(files, out, jobs=1, progress=True)
        done.set()
        th.join()
        assert rep.ok, rep.table()
        for k in np.linspace(0, len(samples) - 1, min(len(samples), 10)).astype(int):
            print(f"at {samples[k][0]:7.1f} s: VmRSS {samples[k][1]:7.1f} MB")
        print(
            f"peak VmHWM {rss('VmHWM'):.1f} MB; {args.count} files in {time.perf_counter() - t0:.1f} s; "
            f"load {os.getloadavg()[0]:.2f}"
        )


if __name__ == "__main__":
    main()
