"""Rotation maths: imuflow vs scipy's Rotation (as a user calls it) and numpy-quaternion.

Run: ``python benches/bench_rotation.py [N] [--markdown]`` (default N = 10**6). Prints ns per rotation, the
speed-up over each peer, and a memory-bandwidth floor for each operation (the time NumPy needs
just to read the inputs and write the outputs), which shows where arithmetic stops mattering.
Never run by the test suite; nothing here asserts a time.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable

import numpy as np

import imuflow
from imuflow import rotation as rot


def best_ns(fn: Callable[[], object], n: int, repeat: int = 5) -> float:
    fn()  # warm up (page faults, lazy imports)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times) / n * 1e9


def bandwidth_floor(n: int, in_doubles: int, out_doubles: int) -> Callable[[], object]:
    """Reads ``in_doubles`` and writes ``out_doubles`` per element, no arithmetic."""
    src = np.ones((n, in_doubles))

    def run() -> object:
        return (
            src.sum(axis=1, keepdims=False)
            if out_doubles == 1
            else np.repeat(src[:, :1], out_doubles, axis=1)
        )

    return run


def main(n: int = 1_000_000, markdown: bool = False) -> None:
    from scipy.spatial.transform import Rotation as R

    try:
        import quaternion as npq
    except ImportError:
        npq = None

    imuflow.set_num_threads(1)  # one thread unless a row says otherwise (the default is all cores)
    rng = np.random.default_rng(0)
    p = rot.normalize(rng.normal(size=(n, 4)))
    q = rot.normalize(rng.normal(size=(n, 4)))
    v = rng.normal(size=(n, 3))
    m = rot.to_matrix(q)
    ypr = rot.to_euler(q, "ZYX")
    rp, rq = R.from_quat(p, scalar_first=True), R.from_quat(q, scalar_first=True)

    cases: list[
        tuple[str, Callable[[], object], Callable[[], object], Callable[[], object] | None, tuple[int, int]]
    ]
    cases = [
        ("multiply", lambda: rot.multiply(p, q), lambda: rp * rq, None, (8, 4)),
        ("rotate vectors", lambda: rot.rotate(q, v), lambda: rq.apply(v), None, (7, 3)),
        ("quat -> matrix", lambda: rot.to_matrix(q), lambda: rq.as_matrix(), None, (4, 9)),
        ("matrix -> quat", lambda: rot.from_matrix(m), lambda: R.from_matrix(m), None, (9, 4)),
        ("quat -> Euler ZYX", lambda: rot.to_euler(q, "ZYX"), lambda: rq.as_euler("ZYX"), None, (4, 3)),
        (
            "Euler ZYX -> quat",
            lambda: rot.from_euler("ZYX", ypr),
            lambda: R.from_euler("ZYX", ypr),
            None,
            (3, 4),
        ),
    ]
    if npq is not None:
        qa, qb = npq.as_quat_array(p), npq.as_quat_array(q)
        qv = npq.from_vector_part(v)
        peers = {
            "multiply": lambda: qa * qb,
            "rotate vectors": lambda: npq.as_vector_part(qb * qv * qb.conj()),
            "quat -> matrix": lambda: npq.as_rotation_matrix(qb),
            "matrix -> quat": lambda: npq.from_rotation_matrix(m),
        }
        cases = [(c[0], c[1], c[2], peers.get(c[0]), c[4]) for c in cases]

    print(f"N = {n:,} rotations, single thread (imuflow.num_threads() = {imuflow.num_threads()})")
    print(f"SIMD level {imuflow.simd_level()} (in use, best on this CPU); load {os.getloadavg()[0]:.2f}")
    if os.getloadavg()[0] >= 1.2:
        print("WARNING: load >= 1.2: the timings below are noise; only ratios in this process mean anything")
    cols = ("imuflow", "scipy", "np-quat", "vs scipy", "vs np-q", "mem floor")
    head = f"{'operation':<20}" + "".join(f"{c:>10}" for c in cols)
    if markdown:
        print(
            "| ns per rotation | imuflow | scipy | numpy-quaternion | vs scipy | vs np-quat | memory floor |"
        )
        print("|---|---|---|---|---|---|---|")
    else:
        print(head + "\n" + "-" * len(head))
    for name, ours, scipy_fn, npq_fn, (din, dout) in cases:
        t = best_ns(ours, n)
        ts = best_ns(scipy_fn, n, repeat=3)
        tq = best_ns(npq_fn, n) if npq_fn else float("nan")
        floor = best_ns(bandwidth_floor(n, din, dout), n)
        if markdown:
            print(f"| {name} | {t:.1f} | {ts:.1f} | {tq:.1f} | {ts / t:.1f}× | {tq / t:.1f}× | {floor:.1f} |")
        else:
            print(f"{name:<20}{t:>9.1f}n{ts:>9.1f}n{tq:>9.1f}n{ts / t:>9.1f}x{tq / t:>9.1f}x{floor:>9.1f}n")

    load = os.getloadavg()[0]
    print(f"\nSIMD path vs the per-row reference (imuflow.set_simd), same process, load {load:.2f}:")
    for name, ours, *_ in cases:
        t_auto = best_ns(ours, n)
        imuflow.set_simd("scalar")
        t_ref = best_ns(ours, n)
        imuflow.set_simd("auto")
        level = imuflow.simd_level()[0]
        print(f"  {name:<20} {level} {t_auto:6.1f} ns   scalar {t_ref:6.1f} ns   {t_ref / t_auto:4.2f}x")

    print("\nMulti-threaded path (imuflow.set_num_threads), same N:")
    for name, ours, *_ in cases:
        t1 = best_ns(ours, n)
        imuflow.set_num_threads(2)
        t2 = best_ns(ours, n)
        imuflow.set_num_threads(1)
        print(f"  {name:<20} 1 thread {t1:6.1f} ns   2 threads {t2:6.1f} ns   scaling {t1 / t2:4.2f}x")
    print(f"load at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(int(args[0]) if args else 1_000_000, markdown="--markdown" in sys.argv)
