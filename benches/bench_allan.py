"""Benchmark: overlapping Allan deviation of a long static record, imuflow vs allantools.

Both compute the same averaging times (about 10 per decade) on the same data; the table gives
the time, ns per sample and per averaging time, and the ratio. Asserts nothing.

    python benches/bench_allan.py [N]
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

import imuflow
from imuflow import sensors


def best(fn: Callable[[], Any], repeat: int = 3) -> tuple[float, Any]:
    t, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        t.append(time.perf_counter() - t0)
    return min(t), out


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 10_000_000
    imuflow.set_num_threads(1)  # one thread unless a row says otherwise (the default is all cores)
    rate = 100.0
    rng = np.random.default_rng(0)
    y = 1e-3 * rng.standard_normal(n) + np.cumsum(1e-6 * rng.standard_normal(n))
    t1, ours = best(lambda: sensors.allan_deviation(y, rate))
    imuflow.set_num_threads(2)
    t2, _ = best(lambda: sensors.allan_deviation(y, rate))
    imuflow.set_num_threads(1)
    rows = [("imuflow allan_deviation", t1), ("imuflow allan_deviation, 2 threads", t2)]
    try:
        import allantools

        ta, theirs = best(lambda: allantools.oadev(y, rate=rate, data_type="freq", taus=ours.tau), 1)
        rows.append(("allantools.oadev", ta))
        err = np.max(np.abs(theirs[1] / ours.adev[:, 0] - 1))
    except ImportError:
        err = float("nan")
    k = len(ours.tau)
    print(f"N = {n}, {k} averaging times, max relative difference to allantools {err:.1e}")
    print(f"{'what':38s} {'time (s)':>9s} {'ns/sample':>10s} {'ns/(sample·τ)':>14s} {'× imuflow':>10s}")
    for name, t in rows:
        print(f"{name:38s} {t:9.3f} {t / n * 1e9:10.1f} {t / n / k * 1e9:14.2f} {t / t1:10.2f}")


if __name__ == "__main__":
    main()
