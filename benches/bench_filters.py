"""Speed of imuflow's orientation filters against vqf, imufusion and ahrs, in one process.

Prints ns/sample on the same 9D data (a smooth random rotation at 285.7 Hz with noise) and the
ratio of each peer to imuflow's ComplementaryFilter. Slow peers run on a shorter slice (their
per-sample cost does not depend on the length). Never part of the tests; asserts nothing.

Where the time goes (``perf`` on ``cargo run --release -p imuflow --example filter_speed [NAME]``,
which times the core loops on the same kind of noisy data; its ``run:`` lines are the whole Rust
driver). ComplementaryFilter: a recording is processed in blocks of 32 samples, in passes: the
recursions (rest detection and bias, the gyroscope integration, the two low-pass filters, the
magnetic-disturbance logic) run sample after sample, each a short dependency chain, and between
them the work that needs only their results (step quaternions, the specific force in the
inertial frame, the tilt, the field in the frame of q6 with its norm and dip, the output) runs over
the block and vectorises; the driver is compiled a second time for AVX2 and picked at run time
(bit-identical). With a fixed period the gains are constants of the run, not per-sample
values. Every driver prefetches its input rows and its output rows a block ahead: this
machine's hardware prefetcher keeps up neither with three input streams nor with the output
stores (inputs: CF 38.7 → 36.2, Mahony 61.5 → 57.2 ns/sample in the Rust driver; outputs too:
CF 36–37 → 33.5 from Python). Blocks without missing gyroscope rows skip the per-sample checks,
and the exact path of the step quaternions runs only for a block with a large step (33.5 → 32.3).
By callgrind (~378 instructions/sample for the whole driver; throughput-bound:
interleaving the recursions of two blocks gained nothing), per sample: the magnetic-disturbance logic
~110, rest detection and bias ~85, the gyroscope integration ~50 (one quaternion product), the
vectorised passes ~65 (step quaternions, specific force in I, tilt, field, output), the
accelerometer low-pass ~25, loading and checking the inputs ~30 (counted before the last
changes: ~416 in all). From Python, 10⁶ samples take ~32 ms once the output memory is reused
(the first calls of a process also pay for fresh pages: page faults and, with transparent huge
pages on a fragmented machine, compaction).
KalmanFilter (~1135 instructions/sample by callgrind in ``examples/filter_cg.rs``, 1685 before its
update was inlined into the AVX2 driver; docs/simd.md): the covariance prediction ~220, the
accelerometer update ~220 and the magnetometer's ~70 plus their covariance downdates ~95, the
low-pass steps and quaternion products ~150, the reset ~85, the driver's loads, prefetches and
output ~110; the attitude error is kept in the reference frame so the measurement Jacobians are
constant. Mahony (~440 instructions per update, ~600 with the driver): the error is formed from
the rows of R(q) (no rotation on the chain) and the field reference's horizontal magnitude is the
previous update's (no square root on the chain: ~50 → ~44 ns per update); two quaternion products
per update. Its latency matters: moving the cross products after the square root made it slower.
For many short recordings (``run_many``) the
per-recording cost dominates below ~1000 samples: ~3 us of argument checks, ~2 us in the
core call (borrowing the inputs, 64 recordings at a time; three output arrays), ~0.5 us
wrapping the result (the flags are decoded only on access). The offline estimate
(``OfflineEstimator``): two passes of the detector filter (forward and backward) for rest and disturbances,
then in the core the strapdown integration, six zero-phase smoothings (tilt, heading and its four
reweighting iterations; each two recursions per direction, bound by memory traffic) and, without
rest phases as in this data, the drift fit of the bias (three Gauss–Newton evaluations) started
from two KalmanFilter passes.

Measured driver choices (figures moved here from the code comments, filter_speed ``run:`` lines
unless stated): the AVX2 build of the per-row loop is ~1.3× faster for the ComplementaryFilter;
prefetching the input rows a block ahead took the Mahony driver from 61.7 to 56.8 ns/sample and
the ComplementaryFilter's from 39.4 to 36.5, the output rows as well took the ComplementaryFilter
from 36–38 to 33.4–34.5 ns/sample from Python; blocked input copies took Mahony from ~64 to ~61.

Usage::

    python benches/bench_filters.py [--n 1000000] [--repeat 5]
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import numpy as np
from timing import best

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


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    imuflow.set_num_threads(1)  # one thread unless a row says otherwise (the default is all cores)
    n, rep = args.n, args.repeat
    gyr, acc, mag = data(n)
    rows: list[tuple[str, float, int]] = []

    def add(name: str, fn: Callable[[], object], m: int, repeat: int | None = None) -> None:
        rows.append((name, best(fn, repeat or rep) / m * 1e9, m))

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
    # Per-sample timestamps with jitter: the gains are recomputed every sample.
    ts = np.sort(np.arange(n) / RATE + np.random.default_rng(1).uniform(0, 0.2 / RATE, n))
    add("imuflow ComplementaryFilter 9D, jittered t", lambda: cf.run(gyr, acc, mag, timestamps=ts), n)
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
    # The offline estimate (no rest phases in this data: the bias is fitted to the drift), alone
    # and for 8 recordings through run_many (the core's pool).
    k = min(n, 200_000)
    offline = filters.OfflineEstimator()
    add("imuflow OfflineEstimator 9D", lambda: offline.run(gyr[:k], acc[:k], mag[:k], rate=RATE), k, 3)
    off = [Recording(gyr=g, acc=a, mag=m, rate=RATE) for g, a, m in (data(k // 8, s) for s in range(8))]
    for threads in (1, 2):
        imuflow.set_num_threads(threads)
        add(
            f"imuflow run_many OfflineEstimator 9D, {threads} thr.",
            lambda: filters.run_many(offline, off),
            8 * (k // 8),
            3,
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
