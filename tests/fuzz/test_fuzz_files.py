"""Hostile files through the readers, the batch and the command line (issue 24).

Every entry point of :data:`fuzz_files.CALLS` on every file of :data:`fuzz_files.FILES` (empty,
binary, NUL bytes, cells that are no number or infinite, 1e300 and −1.7e−158, ragged and cut-off
lines, a 600 kB line, time going back, CSV under an HDF5 or Parquet name, broken and object
``.npz``, a folder, a missing path), each in a spawned worker with a timeout: no crash, no hang,
every error an ``ImuflowError`` naming the file, finite numbers read as finite numbers.
"""

from __future__ import annotations

import fuzz_files
import pytest
from test_fuzz import Worker, serving

file_worker = serving(fuzz_files.serve)


@pytest.mark.parametrize("call", sorted(fuzz_files.CALLS))
def test_hostile_files(call: str, file_worker: Worker) -> None:
    found = []
    for kind in sorted(fuzz_files.FILES):
        v = file_worker.call({"call": call, "file": kind})
        found += [f"{v['key']}: {p}" for p in v["problems"]]
    assert not found, "\n".join(found)


def test_valid_file_is_read(file_worker: Worker) -> None:
    for call in ("io.read", "io.read_chunks", "batch.run_batch", "cli.run"):
        v = file_worker.call({"call": call, "file": "valid"})
        assert not v["problems"] and "raised" not in v, v
