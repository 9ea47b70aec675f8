"""Speed of imuflow's orientation filters against vqf, imufusion and ahrs, in one process.

Prints ns/sample on the same 9D data (a smooth random rotation at 285.7 Hz with noise) and the
ratio of each peer to imuflow's ComplementaryFilter. Slow peers run on a shorter slice (their
per-sample cost does not depend on the length). Never part of the tests; asserts nothing.

Where the time goes (``perf`` on ``cargo run --release -p imuflow --example filter_speed [NAME]``,
which times the core loops alone on the same kind of noisy data, and its ``run:`` lines, the whole
Rust driver): each update is one long dependency chain (latency-bound, not throughput-bound;
the portable x86-64 build has no FMA). ComplementaryFilter: the tilt step (rotate the filtered
specific force, one square root, a quaternion product, one normalisation) is the longest chain;
6D costs ~58 ns/sample in the core loop, the heading step adds ~55 and the magnetic-disturbance
bookkeeping ~23 (field norm and dip per sample); the driver (checks, output vectors) adds ~15-20
(~45 before the input rows were converted in blocks). No libm call remains in its loop
(``asin``/``atan2`` were replaced by ``fastmath::atan2``). The Kalman filter's covariance
products dominate its update (the measurement updates use the zero bias half of H: 6×3
products). Mahony: two quaternion products and one rotation on the chain. From Python,
preparing the inputs and wrapping the outputs adds a few ns per sample; ``run_many`` scales
~1.9× on 2 free cores (much less when another process shares them).

Usage::

    python benches/bench_filters.py [--n 1000000] [--repeat 5]
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np

import imuflow
from imuflow import filters
from imuflow.recording import Recording

RATE = 285.714


def data(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE
    gyr = np.stack([np.sin(0.7 * t + k) + 0.3 * np.sin(2.3 * t + 2 * k) for k in range(3)], axis=1)
    gyr += rng.normal(0, 0.01, (n, 3)) + 0.005
    # Readings only need realistic magnitudes and variation for timing purposes.
    acc = np.array([0.0, 0.0, 9.81]) + rng.normal(0, 0.3, (n, 3))
    mag = np.array([0.0, 20.0, -40.0]) + rng.normal(0, 1.0, (n, 3))
    return gyr, acc, mag


def best(fn: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    n, rep = args.n, args.repeat
    gyr, acc, mag = data(n)
    rows: list[tuple[str, float, int]] = []

    def add(name: str, fn: Callable[[], object], m: int) -> None:
        rows.append((name, best(fn, rep) / m * 1e9, m))

    for name, f in [
        ("imuflow ComplementaryFilter 9D", filters.ComplementaryFilter()),
        ("imuflow GyroIntegrator", filters.GyroIntegrator()),
        ("imuflow Madgwick 9D", filters.Madgwick()),
        ("imuflow Mahony 9D", filters.Mahony()),
        ("imuflow KalmanFilter 9D", filters.KalmanFilter()),
        ("imuflow EulerComplementaryFilter 9D", filters.EulerComplementaryFilter()),
    ]:
        add(name, lambda f=f: f.run(gyr, acc, mag, rate=RATE), n)
    cf = filters.ComplementaryFilter()
    add("imuflow ComplementaryFilter 6D", lambda: cf.run(gyr, acc, rate=RATE), n)
    # run_many: 8 recordings of n/8 samples, 1 thread vs 2.
    recs = [Recording(gyr=g, acc=a, mag=m, rate=RATE) for g, a, m in (data(n // 8, s) for s in range(8))]
    for threads in (1, 2):
        imuflow.set_num_threads(threads)
        add(f"imuflow run_many CF 9D, {threads} thread(s)", lambda: filters.run_many(cf, recs), 8 * (n // 8))
    # Many short recordings (windows of one array): per-recording overhead, not the loops.
    short = [
        Recording(gyr=gyr[i : i + 100], acc=acc[i : i + 100], mag=mag[i : i + 100], rate=RATE)
        for i in range(0, n, 100)
    ]
    for threads in (1, 2):
        imuflow.set_num_threads(threads)
        add(
            f"imuflow run_many CF 9D, {len(short)} x 100, {threads} thr.",
            lambda: filters.run_many(cf, short),
            n,
        )
    imuflow.set_num_threads(1)

    try:
        from vqf import VQF, BasicVQF, offlineVQF

        g, a, m = (np.ascontiguousarray(x) for x in (gyr, acc, mag))
        add("vqf VQF.updateBatch 9D", lambda: VQF(1 / RATE).updateBatch(g, a, m), n)
        add("vqf BasicVQF.updateBatch 9D", lambda: BasicVQF(1 / RATE).updateBatch(g, a, m), n)
        k = min(n, 200_000)
        add("vqf offlineVQF 9D", lambda: offlineVQF(g[:k], a[:k], m[:k], 1 / RATE), k)
    except ImportError:
        print("vqf not installed")
    try:
        import imufusion

        k = min(n, 50_000)

        def fusion() -> None:
            ahrs = imufusion.Ahrs()
            ahrs.set_sample_period(1 / RATE)
            out = np.empty((k, 4))
            gd, ad, md = np.degrees(gyr[:k]), acc[:k] / 9.81, mag[:k]
            for i in range(k):
                ahrs.update(gd[i], ad[i], md[i])  # this version takes the period from its settings
                out[i] = ahrs.get_quaternion()

        add("imufusion Ahrs (Python loop)", fusion, k)
    except ImportError:
        print("imufusion not installed")
    try:
        from ahrs.filters import Madgwick as AMadgwick

        k = min(n, 5_000)
        add(
            "ahrs Madgwick 9D",
            lambda: AMadgwick(gyr=gyr[:k], acc=acc[:k], mag=mag[:k], frequency=RATE),
            k,
        )
    except ImportError:
        print("ahrs not installed")

    ref = rows[0][1]
    print(f"{n} samples, best of {rep}; ratio = time per sample / imuflow ComplementaryFilter 9D")
    print(f"{'estimator':<42}{'ns/sample':>12}{'ratio':>9}{'samples':>10}")
    for name, ns, m in rows:
        print(f"{name:<42}{ns:12.1f}{ns / ref:9.2f}{m:10d}")


if __name__ == "__main__":
    main()
