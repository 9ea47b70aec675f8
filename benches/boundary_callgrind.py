"""Instructions per call at the Python ↔ Rust boundary (issue 24), counted by callgrind.

Each case runs twice under ``valgrind --tool=callgrind`` (N and 2N calls, same process set-up);
the difference of the collected instruction counts divided by N is the cost of one call, free of
start-up and of the load on the machine. Run: ``python benches/boundary_callgrind.py``.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile

N = int(os.environ.get("IMUFLOW_CALLGRIND_CALLS", "20000"))

SETUP = """
import numpy as np
import imuflow
from imuflow import _core, rotation
p = np.array([[0.5, 0.5, 0.5, 0.5]])
q = np.array([[1.0, 0.0, 0.0, 0.0]])
"""

CASES = {
    "_core.quat_multiply(p, q), 1 row": "_core.quat_multiply(p, q)",
    "rotation.multiply(p, q), 1 row": "rotation.multiply(p, q)",
    "_core.quat_conjugate(q), 1 row": "_core.quat_conjugate(q)",
}


def collected(stmt: str, n: int) -> int:
    code = SETUP + f"\nfor _ in range({n}):\n    {stmt}\n"
    with tempfile.NamedTemporaryFile("w", suffix=".py", delete=False) as f:
        f.write(code)
    try:
        r = subprocess.run(
            ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", sys.executable, f.name],
            capture_output=True,
            text=True,
            check=True,
        )
    finally:
        os.unlink(f.name)
    m = re.search(r"Collected : (\d+)", r.stderr)
    if m is None:
        raise RuntimeError(r.stderr[-2000:])
    return int(m.group(1))


def main() -> None:
    print(f"instructions per call (callgrind, difference of {N} and {2 * N} calls)")
    for name, stmt in CASES.items():
        per = (collected(stmt, 2 * N) - collected(stmt, N)) / N
        print(f"{name:40s} {per:8.0f}")


if __name__ == "__main__":
    main()
