"""The parts of a batch's cost per recording, A/B in one process (ratios hold under load).

Reads one of ``benches/bench_batch.py``'s cached 10-minute recordings (run it once first, or pass
``--file``) and times, interleaved, median of ``--repeat``:

* reading the ``.npz``: numpy's own reader (``np.load``, what imuflow used before) against
  imuflow's (members read straight into their arrays, CRC-32 checked);
* the Parquet writer's columns: one copy per column (what it does) against one transposition per
  block (tried: not faster, not used);
* writing each result format (fresh files), against the filter alone.

    python benches/bench_batch_parts.py
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

import imuflow
from imuflow import io
from imuflow.io import npz
from imuflow.io.results import ResultFile, write_result


def interleaved(fns: dict[str, object], repeat: int) -> dict[str, float]:
    times: dict[str, list[float]] = {k: [] for k in fns}
    for f in fns.values():
        f()  # type: ignore[operator]
    for _ in range(repeat):
        for k, f in fns.items():
            t0 = time.perf_counter()
            f()  # type: ignore[operator]
            times[k].append(time.perf_counter() - t0)
    return {k: float(np.median(v)) for k, v in times.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default = Path(tempfile.gettempdir()) / "imuflow_bench_batch" / "40x10min" / "rec000.npz"
    ap.add_argument("--file", type=Path, default=default)
    ap.add_argument("--repeat", type=int, default=21)
    a = ap.parse_args()
    print(f"{a.file}; load average {os.getloadavg()[0]:.1f}")
    p = a.file
    t = interleaved(
        {
            "np.load (before)": lambda: npz._load_whole(p),
            "imuflow .npz reader": lambda: io.read(p),
        },
        a.repeat,
    )
    for k, v in t.items():
        print(f"read   {k:<28} {v * 1e3:7.2f} ms")
    rec = io.read(p)
    f = imuflow.ComplementaryFilter()
    res = f.run(rec)
    rf = ResultFile.of(rec, res, filter=f)
    blocks = [rf.recording.gyr, rf.recording.acc, rf.recording.mag, res.quat, res.bias]  # type: ignore[union-attr]
    t = interleaved(
        {
            "a copy per column (used)": lambda: [
                np.ascontiguousarray(b[:, i]) for b in blocks for i in range(3)
            ],
            "a transposition per block (tried)": lambda: [np.asfortranarray(b) for b in blocks],
        },
        a.repeat,
    )
    for k, v in t.items():
        print(f"columns {k:<27} {v * 1e3:7.2f} ms")
    out = Path(tempfile.mkdtemp())
    n = [0]

    def writer(fmt: str, suffix: str):  # type: ignore[no-untyped-def]
        def w() -> None:
            n[0] += 1
            q = out / f"{n[0]}{suffix}"
            write_result(q, rf, format=fmt)
            q.unlink()

        return w

    t = interleaved(
        {
            "filter": lambda: f.run(rec),
            "result-hdf5": writer("result-hdf5", ".h5"),
            "result-parquet": writer("result-parquet", ".parquet"),
            "result-csv": writer("result-csv", ".csv"),
        },
        max(5, a.repeat // 3),
    )
    for k, v in t.items():
        what = "run" if k == "filter" else "write"
        print(f"{what:<6} {k:<28} {v * 1e3:7.2f} ms  ({v / t['filter']:.1f}× the filter)")
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
