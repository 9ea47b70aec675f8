"""Speed of the lane-parallel filter engine (docs/lanes.md), ratios in one process.

Prints ns per sample per core: each filter on one stream (``f.run``), then in SIMD lanes —
eight recordings in one pass (``run_many``, one thread) — and the per-window overhead of
``run_stacked`` for 10⁴ windows × 100 samples (time above the same samples on one long stream,
divided by the windows). vqf's ``updateBatch`` runs on the same data for the ratio of the
issue's target. The instruction set in use and the CPU's best are printed first
(``imuflow.simd_level()``); ``--simd scalar`` forces the portable path. Asserts nothing.

Usage::

    python benches/bench_lanes.py [--n 1000000] [--repeat 5] [--simd auto]
"""

from __future__ import annotations

import argparse

import numpy as np
from bench_filters import RATE, data
from timing import best

import imuflow
from imuflow import filters
from imuflow.recording import Recording


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--simd", default="auto")
    a = ap.parse_args(argv)
    imuflow.set_simd(a.simd)
    imuflow.set_num_threads(1)
    level, cpu = imuflow.simd_level()
    print(
        f"SIMD level in use: {level} (CPU supports up to {cpu}); 1 thread; {a.n} samples, best of {a.repeat}"
    )
    n, rep = a.n, a.repeat
    gyr, acc, mag = data(n)
    k = n // 8
    recs = [Recording(gyr=g, acc=x, mag=m, rate=RATE) for g, x, m in (data(k, s) for s in range(8))]
    rows: list[tuple[str, float]] = []
    single: dict[str, float] = {}
    for name, f in [
        ("ComplementaryFilter 9D", filters.ComplementaryFilter()),
        ("Madgwick 9D", filters.Madgwick()),
        ("Mahony 9D", filters.Mahony()),
        ("KalmanFilter 9D", filters.KalmanFilter()),
    ]:
        t = best(lambda f=f: f.run(gyr, acc, mag, rate=RATE), rep) / n * 1e9
        single[name] = t
        rows.append((f"{name}: one stream", t))
        t8 = best(lambda f=f: filters.run_many(f, recs), rep) / (8 * k) * 1e9
        rows.append((f"{name}: 8 recordings, run_many ({f.engine})", t8))
    try:
        from vqf import VQF

        g, x, m = (np.ascontiguousarray(v) for v in (gyr, acc, mag))
        rows.append(
            ("vqf VQF.updateBatch 9D", best(lambda: VQF(1 / RATE).updateBatch(g, x, m), rep) / n * 1e9)
        )
    except ImportError:
        print("vqf not installed")
    w, s = 10_000, 100
    gw, aw, mw = (v[: w * s].reshape(w, s, 3) for v in (gyr, acc, mag))
    overhead: list[tuple[str, float]] = []
    for name, f in [
        ("ComplementaryFilter 9D", filters.ComplementaryFilter()),
        ("Madgwick 9D", filters.Madgwick()),
    ]:
        t = best(lambda f=f: f.run_stacked(gw, aw, mw, rate=RATE), rep)
        long = best(lambda f=f: f.run(gyr[: w * s], acc[: w * s], mag[: w * s], rate=RATE), rep)
        eng = f.run_stacked(gw[:1], aw[:1], mw[:1], rate=RATE).engine
        rows.append((f"{name}: run_stacked {w} x {s} ({eng})", t / (w * s) * 1e9))
        overhead.append((f"{name} ({eng}) vs one stream", (t - long) / w * 1e6))
    print(f"{'':<58}{'ns/sample/core':>15}")
    for name, t in rows:
        print(f"{name:<58}{t:15.2f}")
    if "vqf VQF.updateBatch 9D" in dict(rows):
        v = dict(rows)["vqf VQF.updateBatch 9D"]
        for name, t in rows:
            if name.startswith(("ComplementaryFilter", "Madgwick", "Mahony")):
                print(f"  vqf updateBatch / {name}: {v / t:.1f}x")
    print("run_stacked overhead per window (us; negative: faster than one long stream):")
    for name, us in overhead:
        print(f"  {name:<56}{us:8.3f}")


if __name__ == "__main__":
    main()
