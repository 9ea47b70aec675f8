"""A batch of many small files in constant memory (issue 24): the Python memory traced while
``run_batch`` works through 400 files exceeds that of 100 files by no more than the 300 extra
outcomes it reports (a few kB each), and the progress bar counts every input. The 10 000-file
figure is ``benches/bench_batch_many.py``'s (docs/robustness.md)."""

from __future__ import annotations

import io
import tracemalloc
from contextlib import redirect_stderr
from pathlib import Path

import numpy as np
import pytest

from imuflow.batch import MAX_JOBS, run_batch
from imuflow.errors import ImuflowError


def _files(d: Path, n: int) -> list[Path]:
    rng = np.random.default_rng(0)
    t = np.arange(50) / 100.0
    out = []
    for k in range(n):
        p = d / f"r{k:04d}.csv"
        g = rng.normal(0, 0.05, (50, 3))
        a = np.array([0, 0, 9.81]) + rng.normal(0, 0.05, (50, 3))
        np.savetxt(
            p,
            np.column_stack([t, g, a]),
            delimiter=",",
            fmt="%.5f",
            header="t,gx,gy,gz,ax,ay,az",
            comments="",
        )
        out.append(p)
    return out


def _peak(files: list[Path], out: Path) -> int:
    tracemalloc.start()
    try:
        rep = run_batch(files, out, jobs=1, progress=False)
        assert rep.ok, rep.table()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_many_small_files_in_constant_memory(tmp_path: Path) -> None:
    files = _files(tmp_path, 400)
    run_batch(files[:5], tmp_path / "warm", jobs=1, progress=False)  # imports and caches first
    small = _peak(files[:100], tmp_path / "a")
    large = _peak(files, tmp_path / "b")
    assert large - small < 300 * 4096, (small, large)


def test_the_progress_bar_counts_every_input(tmp_path: Path) -> None:
    files = _files(tmp_path, 30)
    err = io.StringIO()
    with redirect_stderr(err):
        rep = run_batch(files, tmp_path / "out", jobs=1, progress=True)
    assert rep.ok and len(rep.outcomes) == 30
    assert "30/30" in err.getvalue()


@pytest.mark.parametrize("jobs", [0, -1, True, 2.0, MAX_JOBS + 1, 2**63 - 1])
def test_a_job_count_out_of_range_is_refused_by_name(tmp_path: Path, jobs: object) -> None:
    files = _files(tmp_path, 2)
    with pytest.raises(ImuflowError, match="`jobs`"):
        run_batch(files, tmp_path / "out", jobs=jobs, progress=False)  # type: ignore[arg-type]
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_a_bool_chunk_is_refused_by_name(tmp_path: Path) -> None:
    with pytest.raises(ImuflowError, match="`chunk`"):
        run_batch(_files(tmp_path, 1), tmp_path / "out", jobs=1, chunk=True, progress=False)
