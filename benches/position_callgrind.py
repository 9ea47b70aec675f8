"""Instructions per sample of the position pipeline by callgrind: a proxy for speed that a busy
machine does not disturb.

Run: ``python benches/position_callgrind.py [--what fwd rts adaptive shoe ared amvd mag combined
periods fixed stream]`` (needs ``valgrind``). For each target a child Python runs it on the first
20 000 and on the first 120 000 samples of a simulated walk (200 Hz, MEMS errors) under
``valgrind --tool=callgrind``; the difference of the two instruction totals over 100 000 samples
is the cost per sample, free of the start-up (imports, data). ``fwd``: ``track(smooth=False)``;
``rts``: ``track()``; ``adaptive``, ``shoe``, ``ared``, ``amvd``, ``mag``, ``combined``:
``detect`` of that kind; ``periods``: ``detect(stride_periods=1.25)``; ``fixed``:
``detect(stride_periods=None)`` (the fixed stride window); ``stream``: ``Tracker`` in chunks of
1000. Never part of the test suite; prints a table, asserts nothing.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = """
import sys, numpy as np
from imuflow import position
n, what, d = int(sys.argv[1]), sys.argv[2], sys.argv[3]
g = np.load(d + "/gyr.npy")[:n].copy(); a = np.load(d + "/acc.npy")[:n].copy()
if what == "fwd": position.track(g, a, rate=200.0, smooth=False)
elif what == "rts": position.track(g, a, rate=200.0)
elif what == "adaptive": position.detect(g, a, rate=200.0)
elif what in ("shoe", "ared", "amvd", "mag", "combined"): position.detect(g, a, rate=200.0, kind=what)
elif what == "periods": position.detect(g, a, rate=200.0, stride_periods=1.25)
elif what == "fixed": position.detect(g, a, rate=200.0, stride_periods=None)
elif what == "stream":
    tr = position.Tracker(rate=200.0)
    for k in range(0, n, 1000): tr.update(g[k:k + 1000], a[k:k + 1000])
    tr.finish()
"""


def total(out: Path) -> int:
    m = re.search(r"^summary:\s*(\d+)", out.read_text(), re.M)
    if m is None:
        raise RuntimeError(f"no summary in {out}")
    return int(m.group(1))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--what", nargs="+", default=["fwd", "rts", "adaptive", "shoe", "stream"])
    a = ap.parse_args()
    if shutil.which("valgrind") is None:
        print("valgrind not installed: skipped")
        return
    import numpy as np

    from imuflow import position
    from imuflow import simulate as sim

    with tempfile.TemporaryDirectory() as d:
        w = position.simulate_walk(strides=120_000 // 200 + 10, rate=200.0)
        rec = sim.simulate(w.motion, sim.ImuErrors(), seed=1)
        np.save(f"{d}/gyr.npy", rec.gyr)
        np.save(f"{d}/acc.npy", rec.acc)
        Path(d, "child.py").write_text(CHILD)
        for what in a.what:
            counts = []
            for n in (20_000, 120_000):
                out = Path(d, f"cg.{what}.{n}")
                subprocess.run(
                    [
                        "valgrind",
                        "--tool=callgrind",
                        f"--callgrind-out-file={out}",
                        sys.executable,
                        f"{d}/child.py",
                        str(n),
                        what,
                        d,
                    ],
                    check=True,
                    capture_output=True,
                )
                counts.append(total(out))
            print(f"  {what:9s} {(counts[1] - counts[0]) / 100_000:8.0f} instructions/sample", flush=True)


if __name__ == "__main__":
    main()
