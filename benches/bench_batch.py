"""Bulk reprocessing throughput: recordings per second for a folder of simulated recordings.

Writes (once, cached in ``--data``) ``--count`` simulated recordings of ``--minutes`` minutes at
100 Hz (9D, MEMS errors) as imuflow ``.npz`` files, then runs ``imuflow.batch.run_batch`` with
the default ComplementaryFilter over the folder:

* one core (``jobs=1``, in this process), all cores (a process pool of every CPU), and a Dask
  ``LocalCluster`` of two worker processes (one thread each);
* the end-to-end cost per recording (read, filter, write) against its parts measured alone in
  this process: reading the ``.npz``, the filter, and writing the result file;
* the file system's floor: the same bytes as each batch's outputs, written as that many plain
  files with one ``write`` each, in the same place (``--out-root``; ``/dev/shm`` takes the disk
  out). No writer can beat it: where it is below the target, the disk is the limit.

Never part of the tests; asserts nothing. Each batch writes into a fresh output folder.

    python benches/bench_batch.py                       # 200 × 10 min, CSV and Parquet outputs
    python benches/bench_batch.py --count 20 --formats result-parquet
    python benches/bench_batch.py --out-root /dev/shm    # outputs in memory (tmpfs)
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

import imuflow
from imuflow import io, simulate
from imuflow.batch import run_batch
from imuflow.io.results import ResultFile, write_result
from imuflow.recording import Recording


def make_folder(folder: Path, count: int, minutes: float) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    paths = [folder / f"rec{i:03d}.npz" for i in range(count)]
    todo = [p for p in paths if not p.exists()]
    if todo:
        print(
            f"writing {len(todo)} simulated recordings of {minutes:g} min at 100 Hz to {folder} ...",
            flush=True,
        )
    for p in todo:
        seed = int(p.stem[3:])
        r = simulate.simulate(simulate.random_motion(60.0 * minutes, 100.0, seed=seed), seed=seed)
        rec = Recording(gyr=r.gyr, acc=r.acc, mag=r.mag, rate=r.rate, name=p.stem)
        tmp = p.with_name(f".{p.name}.tmp.npz")
        io.write(tmp, rec)
        os.replace(tmp, p)
    return paths


def timed(fn) -> float:  # type: ignore[no-untyped-def]
    """Seconds of one call of ``fn`` after an untimed one (imports, first-touch memory)."""
    fn()
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def timed_batch(folder: Path, out: Path, **options: object) -> float:
    t0 = time.perf_counter()
    report = run_batch(folder, out, **options)  # type: ignore[arg-type]
    assert report.ok, report.table()
    return time.perf_counter() - t0


def disk_floor(sizes: list[int], root: Path) -> float:
    """Seconds to write files of these sizes under ``root``, one plain ``write`` each (then the
    files are removed)."""
    folder = Path(tempfile.mkdtemp(prefix="imuflow_bench_floor_", dir=root))
    buf = os.urandom(max(sizes, default=0))
    try:
        t0 = time.perf_counter()
        for i, n in enumerate(sizes):
            with open(folder / f"{i}.bin", "wb") as f:
                f.write(memoryview(buf)[:n])
        return time.perf_counter() - t0
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=200)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--data", type=Path, default=Path(tempfile.gettempdir()) / "imuflow_bench_batch")
    ap.add_argument("--formats", nargs="+", default=["result-csv", "result-parquet"])
    ap.add_argument("--modes", nargs="+", default=["one", "all", "dask"], choices=["one", "all", "dask"])
    ap.add_argument("--parts", type=int, default=10, help="recordings timed for the per-part costs")
    ap.add_argument(
        "--out-root", type=Path, default=Path(tempfile.gettempdir()), help="where the outputs are written"
    )
    a = ap.parse_args()
    folder = a.data / f"{a.count}x{a.minutes:g}min"
    paths = make_folder(folder, a.count, a.minutes)
    cpus = len(os.sched_getaffinity(0))
    n = len(io.read(paths[0]))
    print(f"{a.count} recordings × {n} samples (9D, 100 Hz); {cpus} CPUs; imuflow {imuflow.__version__}; "
          f"load average {os.getloadavg()[0]:.1f}; outputs under {a.out_root}")  # fmt: skip

    # The parts, alone, in this process (one core).
    f = imuflow.ComplementaryFilter()
    sample = paths[: a.parts]
    t_read = timed(lambda: [io.read(p) for p in sample]) / len(sample)
    recs = [io.read(p) for p in sample]
    t_filter = timed(lambda: [f.run(r) for r in recs]) / len(sample)
    results = [f.run(r) for r in recs]
    scratch = Path(tempfile.mkdtemp(dir=a.out_root))
    suffix = {"result-csv": ".csv", "result-parquet": ".parquet", "result-hdf5": ".h5"}
    t_write = {}
    for fmt in a.formats:
        rfs = [ResultFile.of(r, res, filter=f) for r, res in zip(recs, results, strict=True)]
        t_write[fmt] = timed(
            lambda fmt=fmt, rfs=rfs: [
                write_result(scratch / f"{i}{suffix[fmt]}", rf) for i, rf in enumerate(rfs)
            ]
        ) / len(sample)
    shutil.rmtree(scratch)
    print(f"\nper recording, alone (mean of {len(sample)}): read .npz {t_read * 1e3:.1f} ms, "
          f"filter {t_filter * 1e3:.1f} ms ({t_filter / n * 1e9:.0f} ns/sample), "
          + ", ".join(f"write {k} {v * 1e3:.1f} ms" for k, v in t_write.items()))  # fmt: skip

    rows = []
    for fmt in a.formats:
        for mode in a.modes:
            out = Path(tempfile.mkdtemp(prefix="imuflow_bench_out_", dir=a.out_root))
            try:
                if mode == "dask":
                    from distributed import Client, LocalCluster

                    with (
                        LocalCluster(
                            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
                        ) as c,
                        Client(c) as client,
                    ):
                        client.run(lambda: None)  # workers up before the clock starts
                        t = timed_batch(folder, out, out_format=fmt, client=client)
                else:
                    jobs = 1 if mode == "one" else cpus
                    t = timed_batch(folder, out, out_format=fmt, jobs=jobs)
                files = [p for p in out.iterdir() if p.is_file() and not p.name.startswith(".")]
                done = len(files)
                sizes = [p.stat().st_size for p in files]
            finally:
                shutil.rmtree(out, ignore_errors=True)
            floor = disk_floor(sizes, a.out_root) if mode == "one" else None
            label = {
                "one": "one core",
                "all": f"all cores ({cpus} processes)",
                "dask": "Dask LocalCluster, 2 workers",
            }
            rows.append((fmt, label[mode], a.count / t, t / a.count, done, floor, sum(sizes)))
    print(f"\n{'output':<16} {'where':<30} {'rec/s':>7} {'s/rec':>7}  vs filter alone")
    for fmt, where, rate, per, done, floor, size in rows:
        assert done == a.count, f"{done} of {a.count} outputs written"
        line = f"{fmt:<16} {where:<30} {rate:7.2f} {per:7.3f}  {per / t_filter:6.1f}×"
        if floor is not None:
            line += (
                f"   (the same {size / 1e6 / a.count:.1f} MB per file written plainly: "
                f"{a.count / floor:.1f} rec/s, {floor / a.count / t_filter:.1f}× the filter)"
            )
        print(line)
    print(f"load average at the end {os.getloadavg()[0]:.1f}")
    alone = ", ".join(f"{k} {1 / (t_read + t_filter + v):.1f} rec/s" for k, v in t_write.items())
    print(f"\nfilter alone, one core: {1 / t_filter:.1f} rec/s; read + filter + write alone: {alone}")


if __name__ == "__main__":
    main()
