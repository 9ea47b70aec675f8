"""A threshold search over the 19 shared PyShoe trials: 5 detectors × 20 thresholds, each with
full tracking (ESKF + RTS smoother) and scoring (PyShoe's ARMSE), timed.

Run: ``python benches/position_search.py [--threads 2]``. The recordings of each setting run
in parallel on the core's thread pool (:func:`imuflow.position.track_many`); the issue's target
is < 7 s on 2 cores. Prints the load average, the time, and the best threshold per detector
(in-sample: a search like this tunes to the trials, which is why the defaults are chosen by
leave-one-session-out in ``position_pyshoe.py --cv`` instead). Never part of the test suite.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

import imuflow
from imuflow import position
from imuflow.recording import Recording

sys.path.insert(0, str(Path(__file__).resolve().parent))
import position_pyshoe as P

GRIDS = {
    "shoe": ("gamma", np.geomspace(1e3, 1e7, 20)),
    "ared": ("gyr_threshold", np.geomspace(0.1, 3.0, 20)),
    "amvd": ("acc_var_threshold", np.geomspace(0.1, 5.0, 20)),
    "mag": ("acc_mag_threshold", np.geomspace(0.1, 5.0, 20)),
    "adaptive": ("ratio", np.geomspace(1.2, 20.0, 20)),
}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--no-smooth", action="store_true", help="forward filter only")
    args = ap.parse_args()
    trials = P.load_trials()
    if not trials:
        print("PyShoe VICON data absent: skipped")
        return
    imuflow.set_num_threads(args.threads)
    recs = [Recording(gyr=t["gyr"], acc=t["acc"], timestamps=t["ts"]) for t in trials]
    print(f"load average {os.getloadavg()[0]:.2f}; threads {args.threads}; {len(trials)} trials")
    t0 = time.perf_counter()
    best = {}
    for kind, (name, values) in GRIDS.items():
        scores = []
        for v in values:
            det = position.Detector(kind=kind, **{name: float(v)})
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                out = position.track_many(recs, detector=det, smooth=not args.no_smooth)
            a = [
                P.score(r.pos, t["gt"])[0] if isinstance(r, position.TrackResult) else np.inf
                for r, t in zip(out, trials, strict=True)
            ]
            scores.append(float(np.mean(a)))
        k = int(np.argmin(scores))
        best[kind] = (name, float(values[k]), scores[k])
    dt = time.perf_counter() - t0
    print(f"5 detectors × 20 thresholds, tracking and scoring: {dt:.2f} s (load {os.getloadavg()[0]:.2f})")
    for kind, (name, v, s) in best.items():
        print(f"  {kind:9s} best {name} = {v:.4g}: mean ARMSE {s:.3f} m (in-sample)")


if __name__ == "__main__":
    main()
