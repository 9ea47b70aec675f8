"""Benchmark of the evaluation workflow on BROAD: a filter over a 50-point parameter grid.

Run: ``python benches/bench_evaluate.py [--broad DIR] [--points 50] [--workers 1 2] [--peers]``.
Prints tables; asserts nothing. Data: BROAD (Laidig et al., Data 6(7):72, 2021, CC-BY-4.0).

Rows:
* loading the trials (cold from HDF5, then from the in-memory cache);
* a naive loop (read each trial from disk for every setting, run, score with NumPy) against
  ``imuflow.evaluate`` with 1 and 2 workers, for vqf's ``VQF`` over ``tauAcc`` and, when this
  build has them, imuflow's ``ComplementaryFilter`` over ``tau_acc``;
* for imuflow's filter, what ``evaluate`` did before issue 16 (``run_many`` per setting, NumPy
  scoring), in the same run, for the ratio;
* with ``--peers``, one pass of each installed peer with default parameters.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from imuflow import datasets
from imuflow import evaluate as ev
from imuflow import metrics as me
from imuflow.filters import FILTERS


def broad_folder(arg: str | None) -> Path | None:
    cands = [
        arg,
        os.environ.get("IMUFLOW_BROAD_DIR"),
        str(Path(__file__).resolve().parents[2] / "shared/data/broad"),
    ]
    for c in cands:
        if c and Path(c).is_dir() and any(Path(c).glob("*.hdf5")):
            return Path(c)
    return None


def cpu_now() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def naive(folder: Path, names: list[str], make, param: str, grid: list[float]) -> float:
    """What a script without the library does: re-read every trial for every setting."""
    import h5py

    t0 = time.perf_counter()
    for v in grid:
        for n in names:
            with h5py.File(folder / f"{n}.hdf5", "r") as f:
                d = {k: f[k][()] for k in ("imu_gyr", "imu_acc", "imu_mag", "opt_quat", "movement")}
                rate = float(f.attrs["sampling_rate"])
            q = make(**{param: v}).run(d["imu_gyr"], d["imu_acc"], d["imu_mag"], rate=rate).quat
            me.broad_errors(q, d["opt_quat"], d["movement"])
    return time.perf_counter() - t0


def before_lanes(recs, make, param: str, grid, workers: int) -> float:
    """What ``evaluate`` did before scoring moved into the core (issue 16): one ``run_many`` call
    per setting (parallel across trials), the orientations back in Python, scored with NumPy
    (:func:`imuflow.metrics.scored_errors`), two settings in flight."""
    from concurrent.futures import ThreadPoolExecutor

    import imuflow

    masks = [r.mask for r in recs]
    refs = [np.ascontiguousarray(r.quat[m]) for r, m in zip(recs, masks, strict=True)]

    def one(v):
        for res, m, ref in zip(imuflow.run_many(make(**{param: v}), recs), masks, refs, strict=True):
            s = me.scored_errors(res.quat[m], ref)
            [me.statistic(getattr(s, e)) for e in ("total", "heading", "inclination")]

    before = imuflow.num_threads()
    imuflow.set_num_threads(workers)
    t0 = time.perf_counter()
    with ThreadPoolExecutor(2) as ex:
        list(ex.map(one, grid))
    imuflow.set_num_threads(before)
    return time.perf_counter() - t0


def timed(fn):
    c0, t0 = cpu_now(), time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0, cpu_now() - c0


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--broad")
    p.add_argument("--points", type=int, default=50)
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    p.add_argument("--peers", action="store_true", help="also time one pass of each installed peer")
    p.add_argument("--no-naive", action="store_true")
    p.add_argument("--no-vqf", action="store_true", help="skip the VQF grid (slow on a loaded machine)")
    a = p.parse_args()
    folder = broad_folder(a.broad)
    if folder is None:
        print("BROAD trials not found (pass --broad DIR or set IMUFLOW_BROAD_DIR); nothing to measure.")
        return 0
    print(
        f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} "
        "(other jobs distort wall times)"
    )
    datasets.clear_cache()
    ds = datasets.load_broad(folder)
    recs, t_cold, _ = timed(lambda: list(ds))
    _, t_warm, _ = timed(lambda: list(ds))
    import tempfile

    npz = tempfile.mkdtemp(prefix="imuflow-npz-")
    datasets.clear_cache()
    _, t_fill, _ = timed(lambda: list(datasets.load_broad(folder, cache_dir=npz)))
    datasets.clear_cache()
    _, t_npz, _ = timed(lambda: list(datasets.load_broad(folder, cache_dir=npz)))
    print(
        f"npz cache folder: first read {t_fill * 1e3:.0f} ms (writes it), "
        f"a new process reads {t_npz * 1e3:.0f} ms"
    )
    n_samples = sum(len(r) for r in recs)
    print(
        f"\n{len(recs)} trials, {n_samples} samples; "
        f"load cold {t_cold * 1e3:.0f} ms, cached {t_warm * 1e3:.2f} ms"
    )

    cases = []
    try:
        import vqf  # noqa: F401

        if a.no_vqf:
            raise ImportError
        cases.append(("vqf VQF", "tauAcc", np.geomspace(0.5, 20.0, a.points), ev.VQFAdapter))
    except ImportError:
        print("vqf not installed or --no-vqf: skipping the VQF grid")
    cf = FILTERS["complementary"]
    cases.append((f"imuflow {cf.__name__}", "tau_acc", np.geomspace(0.1, 20.0, a.points), cf))

    header = f"{'filter':30} {'how':22} {'runs':>5} {'wall s':>8} {'cpu s':>8} {'ms/run':>8} {'vs naive':>9}"
    print("\n" + header + "\n" + "-" * len(header))
    for label, param, grid, make in cases:
        runs = len(grid) * len(recs)
        t_naive = None
        if not a.no_naive:
            ng = grid[: max(2, len(grid) // 10)]  # a tenth of the grid, scaled up
            t = naive(folder, ds.names, make, param, list(ng))
            t_naive = t * len(grid) / len(ng)
            print(
                f"{label:30} {'naive loop (scaled)':22} {runs:5d} {t_naive:8.1f} {'':>8} "
                f"{1e3 * t_naive / runs:8.1f} {1.0:9.2f}"
            )
        for w in a.workers:
            spec = (make, {param: list(grid)})
            res, wall, cpu = timed(lambda w=w, spec=spec: ev.evaluate(spec, recs, workers=w))
            ratio = f"{t_naive / wall:9.2f}" if t_naive else ""
            print(
                f"{label:30} {f'evaluate workers={w}':22} {runs:5d} {wall:8.1f} {cpu:8.1f} "
                f"{1e3 * wall / runs:8.1f} {ratio}"
            )
            b = res.best()[next(iter(res.best()))]
            if make is cf:
                c0 = cpu_now()
                t_old = before_lanes(recs, make, param, list(grid), w)
                print(
                    f"{label:30} {f'before (run_many+NumPy) w={w}':22} {runs:5d} {t_old:8.1f} "
                    f"{cpu_now() - c0:8.1f} {1e3 * t_old / runs:8.1f}   {t_old / wall:5.1f}x slower"
                )
        est = sum(r["seconds"] for r in res.runs)
        print(
            f"{'':30} estimation {est:.1f} s of runs; "
            f"best {param}={b.params[param]:.3g}: mean total RMSE {b.value:.2f}°"
        )

    if a.peers:
        print(f"\n{'peer (defaults, 1 pass)':30} {'wall s':>8} {'mean total°':>12} {'mean 6D total°':>15}")
        for name in ev.available_filters():
            if name == "pyvqf":
                continue
            r9, wall, _ = timed(lambda n=name: ev.evaluate(n, recs, workers=max(a.workers)))
            r6 = ev.evaluate(f"{name}:6d", recs, workers=max(a.workers))
            print(
                f"{name:30} {wall:8.1f} {r9.best()[name].value:12.2f} {r6.best()[name + ':6d'].value:15.2f}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
