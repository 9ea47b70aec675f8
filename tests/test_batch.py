"""imuflow.batch: a folder of recordings through one filter — resumable, failures reported,
chunked streaming equal to one-shot, a process pool and a real Dask cluster with a worker killed."""

from __future__ import annotations

import dataclasses
import os
import shutil
import signal
import time
from pathlib import Path

import numpy as np
import pytest

import imuflow
from imuflow import io, simulate
from imuflow.batch import collect, plan, run_batch
from imuflow.errors import ImuflowError
from imuflow.io.results import ResultFile, read_result
from imuflow.recording import Recording


def _sim(seconds: float, seed: int, name: str) -> Recording:
    r = simulate.simulate(simulate.random_motion(seconds, 100.0, seed=seed), seed=seed)
    return Recording(gyr=r.gyr, acc=r.acc, mag=r.mag, rate=r.rate, quat=r.quat, name=name)


def _expected(rec: Recording, f: imuflow.filters.Estimator, source: Path) -> ResultFile:
    rf = ResultFile.of(rec, f.run(rec), meta={"source": str(source)})
    rf.settings = io.results.describe(f)
    return rf


@pytest.fixture()
def folder(tmp_path: Path) -> Path:
    d = tmp_path / "in"
    d.mkdir()
    for i in range(4):
        io.write(d / f"rec{i}.npz", _sim(20.0, i, f"rec{i}"))
    bad = _sim(5.0, 9, "inf")
    gyr = bad.gyr.copy()
    gyr[300] = np.inf  # the filter refuses infinite input
    io.write(d / "inf.npz", Recording(gyr=gyr, acc=bad.acc, rate=bad.rate, name="inf"))
    (d / "broken.npz").write_bytes(b"PK\x03\x04 this is not a zip archive")
    (d / "notes.md").write_text("not a recording (no reader has this suffix): not collected")
    return d


def _no_temporaries(d: Path) -> bool:
    return not [p for p in d.rglob("*") if ".imuflow-tmp-" in p.name]


def test_outputs_equal_a_one_shot_run_and_failures_are_rows(folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    f = imuflow.ComplementaryFilter(tau_acc=2.0)
    report = run_batch(folder, out, filter=f, jobs=1)
    status = {o.source.name: o.status for o in report.outcomes}
    assert status == {
        "broken.npz": "failed",
        "inf.npz": "failed",
        **{f"rec{i}.npz": "done" for i in range(4)},
    }
    assert not report.ok and len(report.failed) == 2
    inf = next(o.error for o in report.failed if o.source.name == "inf.npz")
    assert "FileFormatError" in inf and "inf.npz: an infinite value in column gyr" in inf
    assert "FileFormatError" in next(o.error for o in report.failed if o.source.name == "broken.npz")
    table = report.table()
    assert "4 done, 0 skipped (output exists), 2 failed" in table and "broken.npz" in table
    assert _outputs(out) == [f"rec{i}.csv" for i in range(4)]
    assert (out / ".imuflow-failed.json").is_file()  # the journal of failures (a dot file)
    for i in range(4):
        src = folder / f"rec{i}.npz"
        assert read_result(out / f"rec{i}.csv") == _expected(io.read(src), f, src)
    assert _no_temporaries(out)


def _outputs(out: Path) -> list[str]:
    """The result files and folders in ``out`` (not the journal or other dot files)."""
    return sorted(p.name for p in out.iterdir() if not p.name.startswith("."))


def test_resumable_and_nothing_overwritten_without_overwrite(folder: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    run_batch(folder, out, jobs=1)
    stamps = {n: (out / n).stat().st_mtime_ns for n in _outputs(out)}
    (out / "rec1.csv").unlink()  # as if the first run had been killed before this one
    again = run_batch(folder, out, jobs=1)
    assert {o.source.name: o.status for o in again.outcomes if o.status != "failed"} == {
        "rec0.npz": "skipped", "rec1.npz": "done", "rec2.npz": "skipped", "rec3.npz": "skipped"
    }  # fmt: skip
    assert all((out / n).stat().st_mtime_ns == t for n, t in stamps.items() if n != "rec1.csv")
    forced = run_batch(folder, out, jobs=1, overwrite=True)
    assert forced.count("done") == 4
    assert all((out / n).stat().st_mtime_ns != t for n, t in stamps.items())


def test_a_process_pool_writes_the_same_files(folder: Path, tmp_path: Path) -> None:
    one, two = tmp_path / "one", tmp_path / "two"
    run_batch(folder, one, jobs=1)
    report = run_batch(folder, two, jobs=2, out_format="result-csv")
    assert report.count("done") == 4 and report.count("failed") == 2
    for name in _outputs(one):
        assert (two / name).read_bytes() == (one / name).read_bytes()


@pytest.mark.parametrize("fmt", ["result-csv", "result-hdf5", "result-parquet"])
def test_chunked_streaming_equals_one_shot(fmt: str, folder: Path, tmp_path: Path) -> None:
    if fmt == "result-parquet":
        pytest.importorskip("pyarrow")
    if fmt == "result-hdf5":
        pytest.importorskip("h5py")
    a, b = tmp_path / "a", tmp_path / "b"
    sources = [folder / "rec0.npz", folder / "rec1.npz"]
    big = run_batch(sources, a, out_format=fmt, jobs=1)
    small = run_batch(sources, b, out_format=fmt, jobs=1, chunk=257)  # 2000 samples: 8 chunks
    assert big.ok and small.ok
    for p in a.iterdir():
        assert read_result(b / p.name) == read_result(p)


def test_timestamps_streamed_from_a_result_file(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    r = _sim(12.0, 5, "irregular")
    t = np.arange(len(r)) / 100.0 + rng.uniform(0, 0.004, len(r))
    rec = Recording(gyr=r.gyr, acc=r.acc, mag=r.mag, timestamps=t, name="irregular")
    src = tmp_path / "in" / "irregular.parquet"
    src.parent.mkdir()
    pytest.importorskip("pyarrow")
    io.write(src, rec)  # a result file of a bare recording is an input like any other
    f = imuflow.KalmanFilter()
    run_batch(src, tmp_path / "one", filter=f, jobs=1)
    run_batch(src, tmp_path / "parts", filter=f, jobs=1, chunk=100)
    one = read_result(tmp_path / "one" / "irregular.csv")
    assert read_result(tmp_path / "parts" / "irregular.csv") == one
    # Result files keep no σ yet (FilterResult.sigma): everything else equals one run.
    assert one.result.sigma is None
    assert one.result == dataclasses.replace(f.run(rec), sigma=None)


def test_the_offline_estimator_reads_whole_recordings(folder: Path, tmp_path: Path) -> None:
    f = imuflow.OfflineEstimator()
    report = run_batch([folder / "rec2.npz"], tmp_path / "o", filter=f, jobs=1, chunk=100)
    assert report.ok
    got = read_result(tmp_path / "o" / "rec2.csv")
    assert got.result == f.run(io.read(folder / "rec2.npz"))
    assert got.settings["filter"] == "offline" and "detector" in got.settings


def test_a_failure_mid_stream_leaves_no_partial_output(tmp_path: Path) -> None:
    r = _sim(10.0, 2, "late")
    gyr = r.gyr.copy()
    gyr[-5] = np.inf  # found in the last chunk, after the first were written
    src = tmp_path / "late.npz"
    io.write(src, Recording(gyr=gyr, acc=r.acc, rate=r.rate))
    out = tmp_path / "out"
    report = run_batch([src], out, jobs=1, chunk=128)
    assert report.outcomes[0].status == "failed"
    assert _outputs(out) == [] and _no_temporaries(out)


def test_several_sensors_in_one_file_give_a_folder(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    recs = [_sim(5.0, 1, "left wrist"), _sim(5.0, 2, "right/wrist")]

    def read_all(path: Path) -> list[Recording]:
        return recs

    fake = io.Format("pair", (".pair",), lambda p: p.suffix == ".pair", read_all)
    monkeypatch.setitem(io.FORMATS, "pair", fake)
    (tmp_path / "in").mkdir()
    (tmp_path / "in" / "s.pair").write_text("two sensors")
    report = run_batch(tmp_path / "in", tmp_path / "out", jobs=1)
    assert report.ok and report.outcomes[0].recordings == 2
    # a folder named after the input, without a result suffix
    assert report.outcomes[0].output == tmp_path / "out" / "s"
    assert sorted(p.name for p in (tmp_path / "out" / "s").iterdir()) == [
        "left_wrist.csv",
        "right_wrist.csv",
    ]
    got = read_result(tmp_path / "out" / "s" / "left_wrist.csv")
    assert got.recording == recs[0]
    assert run_batch(tmp_path / "in", tmp_path / "out", jobs=1).outcomes[0].status == "skipped"
    assert _no_temporaries(tmp_path / "out")


def test_collect_and_plan(folder: Path, tmp_path: Path) -> None:
    files, base = collect(folder)
    assert [f.name for f in files] == ["broken.npz", "inf.npz", *[f"rec{i}.npz" for i in range(4)]]
    assert base == folder
    sub = folder / "site" / "day1"
    sub.mkdir(parents=True)
    io.write(sub / "rec0.npz", _sim(2.0, 1, "x"))
    files, base = collect(str(folder / "**" / "rec0.npz"))
    assert base == folder and [f.relative_to(folder).as_posix() for f in files] == [
        "rec0.npz",
        "site/day1/rec0.npz",
    ]
    pairs = plan(files, base, tmp_path / "o", "result-parquet")
    assert [p[1].relative_to(tmp_path / "o").as_posix() for p in pairs] == [
        "rec0.parquet",
        "site/day1/rec0.parquet",
    ]
    (folder / "rec0.csv").write_text("x")
    clash = plan([folder / "rec0.npz", folder / "rec0.csv"], folder, tmp_path / "o")
    assert [p[1].name for p in clash] == ["rec0.npz.csv", "rec0.csv.csv"]
    with pytest.raises(ImuflowError, match="`inputs`"):
        collect(tmp_path / "nowhere")
    with pytest.raises(ImuflowError, match="`filter`"):
        run_batch(folder, tmp_path / "o", filter="complementary")


def test_outputs_inside_the_input_folder_are_not_inputs(folder: Path) -> None:
    report = run_batch(folder, folder / "results", jobs=1, out_format="result-parquet")
    again = run_batch(str(folder / "**" / "*.parquet"), folder / "results", jobs=1)
    assert report.count("done") == 4 and again.outcomes == []


def test_progress_bar_on_stderr(folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("tqdm")
    run_batch([folder / "rec0.npz"], tmp_path / "p", jobs=1, progress=True)
    err = capsys.readouterr().err
    assert "imuflow batch" in err and "1/1" in err and "rec/s" in err
    run_batch([folder / "rec1.npz"], tmp_path / "p", jobs=1)  # not a terminal: no bar
    assert capsys.readouterr().err == ""


def test_dask_cluster_with_a_worker_killed_mid_run(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    pytest.importorskip("h5py")
    src = tmp_path / "in"
    src.mkdir()
    base = _sim(300.0, 4, "base")  # 30 000 samples: each task takes a noticeable fraction of a second
    n = 12
    io.write(src / "r00.npz", Recording(gyr=base.gyr, acc=base.acc, mag=base.mag, rate=100.0, name="r"))
    for i in range(1, n):
        shutil.copy(src / "r00.npz", src / f"r{i:02d}.npz")
    out = tmp_path / "out"
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=50
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        import threading

        killed: list[int] = []

        def kill_one_when_started() -> None:
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                done = list(out.glob("*.h5")) if out.is_dir() else []
                busy = [w for w, keys in client.processing().items() if keys] if len(done) >= 2 else []
                if busy:  # a worker with a recording in flight: kill it, its task must be rerun
                    pid = client.run(os.getpid, workers=busy[:1])[busy[0]]
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)
                    return
                time.sleep(0.05)

        t = threading.Thread(target=kill_one_when_started)
        t.start()
        report = run_batch(src, out, client=client, out_format="result-hdf5")
        t.join()
    assert killed, "no worker was killed: the test did not test anything"
    # Dask reruns every task whose result was still in the killed worker's memory: a rerun of
    # one that had published its output finds it and skips it (several can, when tasks are
    # short). Nothing is lost: every input has one outcome and a correct output.
    assert report.ok and {o.status for o in report.outcomes} <= {"done", "skipped"}, report.table(
        all_rows=True
    )
    assert report.count("done") >= 1 and len(report.outcomes) == n
    assert sorted(o.source.name for o in report.outcomes) == [f"r{i:02d}.npz" for i in range(n)]
    assert sorted(p.name for p in out.iterdir()) == [f"r{i:02d}.h5" for i in range(n)]
    assert _no_temporaries(out)
    expect = imuflow.ComplementaryFilter().run(base)
    for i in range(n):
        got = read_result(out / f"r{i:02d}.h5")
        assert got.result == expect and len(got) == len(base)


def _dies_on_rec1(job):  # type: ignore[no-untyped-def]
    """A job runner whose process dies (like a segfault or the OOM killer) on one input."""
    from imuflow.batch import run_job

    if job.source.name == "rec1.npz":
        os._exit(3)
    return run_job(job)


def test_a_worker_that_dies_costs_only_its_own_input(folder: Path, tmp_path: Path) -> None:
    from imuflow.batch import Job, _local, _sweep

    f = imuflow.ComplementaryFilter()
    pairs = plan(sorted(folder.glob("rec*.npz")), folder, tmp_path / "out")
    jobs = [Job(src, dst, f) for src, dst in pairs]
    (tmp_path / "out").mkdir()
    seen: list[str] = []
    outcomes = _local(jobs, 2, lambda o: seen.append(o.source.name), work=_dies_on_rec1)
    assert [o.status for o in outcomes] == ["done", "failed", "done", "done"]
    assert "worker process died" in outcomes[1].error and sorted(seen) == [f"rec{i}.npz" for i in range(4)]
    _sweep([j.output for j in jobs])  # a broken pool kills its other workers mid-write too: run_batch sweeps
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["rec0.csv", "rec2.csv", "rec3.csv"]


@pytest.fixture(scope="module")
def long_npz(tmp_path_factory: pytest.TempPathFactory) -> Path:
    n = 200_000  # 33 min at 100 Hz: 10 MB of input signals, ~29 MB of output columns
    rng = np.random.default_rng(0)
    rec = Recording(
        gyr=rng.normal(0, 0.1, (n, 3)), acc=rng.normal(0, 0.1, (n, 3)) + np.array([0, 0, 9.81]), rate=100.0
    )
    src = tmp_path_factory.mktemp("long") / "long.npz"
    io.write(src, rec)
    return src


@pytest.mark.parametrize("chunk", [10_000, 200_000])
def test_streaming_keeps_memory_bounded(long_npz: Path, tmp_path: Path, chunk: int) -> None:
    import tracemalloc

    pytest.importorskip("h5py")
    tracemalloc.start()
    try:
        report = run_batch([long_npz], tmp_path / "out", jobs=1, out_format="result-hdf5", chunk=chunk)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert report.ok and len(read_result(tmp_path / "out" / "long.h5")) == 200_000
    # A chunk is 10 000 × (7 input + 12 output columns) × 8 B ≈ 1.5 MB; one piece ~15 MB (the
    # .npz members are read straight into their arrays; the second case shows that the
    # measurement sees the difference).
    if chunk == 10_000:
        assert peak < 8e6, f"peak {peak / 1e6:.1f} MB"
    else:
        assert peak > 12e6, f"peak {peak / 1e6:.1f} MB"


def test_external_scheduler_and_workers_with_one_killed_by_pid(tmp_path: Path) -> None:
    """``imuflow batch --scheduler tcp://…`` against a real ``dask scheduler`` and two ``dask worker``
    processes on 127.0.0.1 (no nanny: the PID is the worker), one SIGKILLed mid-batch: every
    output exists once and equals the in-process run bit for bit."""
    pytest.importorskip("distributed")
    import json
    import subprocess
    import sys
    import threading

    from imuflow.cli import main

    src = tmp_path / "in"
    src.mkdir()
    base = _sim(300.0, 6, "base")
    n = 10
    io.write(src / "r00.npz", Recording(gyr=base.gyr, acc=base.acc, mag=base.mag, rate=100.0, name="r"))
    for i in range(1, n):
        shutil.copy(src / "r00.npz", src / f"r{i:02d}.npz")
    file = tmp_path / "scheduler.json"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "distributed.cli.dask_scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(file),
            ],
            env=env,
            **quiet,
        )
    ]
    try:
        deadline = time.monotonic() + 60
        while not file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert file.exists(), "the scheduler did not start"
        address = json.loads(file.read_text())["address"]
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [
                        sys.executable,
                        "-m",
                        "distributed.cli.dask_worker",
                        "--scheduler-file",
                        str(file),
                        "--nthreads",
                        "1",
                        "--no-nanny",
                        "--no-dashboard",
                        "--host",
                        "127.0.0.1",
                    ],
                    env=env,
                    **quiet,
                )
            )
        import distributed

        with distributed.Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=60)
        out = tmp_path / "out"
        victim = procs[2]

        def kill_when_two_are_done() -> None:
            end = time.monotonic() + 120
            while time.monotonic() < end:
                if out.is_dir() and len(list(out.glob("*.h5"))) >= 2:
                    os.kill(victim.pid, signal.SIGKILL)
                    return
                time.sleep(0.02)

        t = threading.Thread(target=kill_when_two_are_done)
        t.start()
        argv = [
            "batch",
            str(src),
            "--out",
            str(out),
            "--scheduler",
            address,
            "--out-format",
            "result-hdf5",
            "-q",
        ]
        status = main(argv)
        t.join()
        assert victim.wait(timeout=10) == -signal.SIGKILL, "the worker was not killed: nothing was tested"
        assert status == 0
        assert sorted(p.name for p in out.iterdir()) == [f"r{i:02d}.h5" for i in range(n)]
        assert _no_temporaries(out)
        local = tmp_path / "local"
        run_batch(src, local, jobs=1, out_format="result-hdf5")
        for i in range(n):
            assert read_result(out / f"r{i:02d}.h5") == read_result(local / f"r{i:02d}.h5")
    finally:
        for p in procs[::-1]:
            if p.poll() is None:
                p.kill()
            p.wait(timeout=30)


@pytest.fixture()
def small_device(tmp_path: Path):  # type: ignore[no-untyped-def]
    """A 3 MB tmpfs (a full file system on demand); skipped where mounting is not allowed."""
    import subprocess

    mnt = tmp_path / "dev"
    mnt.mkdir()
    ok = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mnt)], capture_output=True)
    if ok.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {ok.stderr.decode().strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


@pytest.mark.parametrize("fmt", ["result-csv", "result-hdf5", "result-parquet"])
def test_a_full_file_system_fails_by_name_and_leaves_nothing_half_written(
    small_device: Path, tmp_path: Path, fmt: str
) -> None:
    pytest.importorskip("h5py" if fmt == "result-hdf5" else "pyarrow")
    src = tmp_path / "in"
    src.mkdir()
    for i in range(10):
        r = _sim(30.0, i, f"r{i}")  # 3000 samples, ~0.5–1.5 MB of output each
        io.write(src / f"r{i}.npz", Recording(gyr=r.gyr, acc=r.acc, mag=r.mag, rate=100.0, name=r.name))
    out = small_device / "out"
    report = run_batch(src, out, jobs=1, out_format=fmt, signals=True)
    done = [o for o in report.outcomes if o.status == "done"]
    failed = report.failed
    assert done and failed, report.table(all_rows=True)  # some fit, the rest do not
    for o in failed:
        assert str(o.output) in o.error and "space" in o.error.lower(), o.error
    assert _no_temporaries(out)
    for o in done:  # the outputs that were written are whole
        assert len(read_result(o.output)) == 3000


def test_a_read_only_output_folder_fails_by_name(tmp_path: Path) -> None:
    import subprocess

    mnt = tmp_path / "ro"
    mnt.mkdir()
    ok = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(mnt)], capture_output=True)
    if ok.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {ok.stderr.decode().strip()}")
    try:
        src = tmp_path / "in"
        src.mkdir()
        r = _sim(5.0, 1, "r")
        io.write(src / "r.npz", Recording(gyr=r.gyr, acc=r.acc, rate=100.0))
        from imuflow.cli import main

        assert main(["run", str(src / "r.npz"), "--out", str(mnt / "r.csv")]) == 1
        assert not list(mnt.iterdir())
        with pytest.raises(ImuflowError, match=r"output folder .*ro/out.*Read-only"):
            run_batch(src, mnt / "out", jobs=1)
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def test_segment_map_takes_one_sensor_per_segment() -> None:
    from imuflow.batch import segment_map

    names = ["upper_back", "upper_arm_right", "forearm_right"]
    assert segment_map(names, "right", {"forearm": "upper_back"}) == {
        "forearm": "upper_back",
        "upper_arm": "upper_arm_right",
    }  # the given sensor is not also guessed for the trunk by its name
    with pytest.raises(ImuflowError, match=r"one sensor per segment.*'upper_back' for trunk and forearm"):
        segment_map(names, "right", {"trunk": "upper_back", "forearm": "upper_back"})
