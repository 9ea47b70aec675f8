"""Where the gaitmap stride-length bias and the foot's vertical drift come from: gyroscope timing.

Run: ``python benches/position_timing.py [--shifts -1 0 0.5 1 2 3]``. For each shift ``s``
(samples) the gyroscope is resampled at ``k + s`` (linear interpolation; ``s > 0`` uses later
gyroscope samples, i.e. undoes a gyroscope that lags the accelerometer) and every recording is
tracked with the defaults: the PyShoe ARMSE and vertical RMSE (19 trials), gaitmap's final error,
stride-length error and final height (both feet, level walk: true height change ≈ 0), and the
x-io closure. ``s = 0.5`` is the midpoint rule for sensors that sample the rate at ``t_k``
(imuflow's mechanisation, like its simulator, takes row ``k`` as the rate over
``[t_k, t_{k+1}]``). A diagnosis, not a setting: the best shift differs between sensors. Never
part of the test suite; prints a table, asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from pathlib import Path

import numpy as np

from imuflow import position

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import position_pyshoe as P
import walking_data as W


def shifted(g: np.ndarray, s: float) -> np.ndarray:
    """The rows of ``g`` at fractional sample ``k + s`` (held at the ends)."""
    k = np.arange(len(g), dtype=float)
    return np.column_stack([np.interp(k + s, k, g[:, j]) for j in range(3)])


def quiet_track(*args: object, **kw: object) -> position.TrackResult:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return position.track(*args, **kw)  # type: ignore[arg-type]


def gaitmap_foot(gm: dict, foot: str, s: float) -> str:
    f, rate = gm[foot], gm["rate"]
    r = quiet_track(shifted(f["gyr"], s), f["acc"], rate=rate)
    heel = W.heel_at_imu(f["heel"], len(f["acc"]), rate, gm["mocap_rate"])
    last = np.where(np.isfinite(heel).all(1))[0][-1]
    _, al = position.align_heading(r.pos[: last + 1], heel[: last + 1])
    fin = np.linalg.norm((al[-1] - heel[last])[:2])
    length = np.linalg.norm(r.pos[f["end"], :2] - r.pos[f["start"], :2], axis=1)
    ref = np.linalg.norm(heel[f["end"], :2] - heel[f["start"], :2], axis=1)
    err = 100 * (length - ref)
    mae = np.abs(err).mean()
    return f"{foot[0]} {fin:.3f} m {err.mean():+5.1f} cm {mae:4.1f} cm z {r.pos[last, 2]:+.2f} m"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--shifts", type=float, nargs="+", default=[-1, 0, 0.5, 1, 1.5, 2, 3])
    a = ap.parse_args()
    trials, gm, xio = P.load_trials(), W.load_gaitmap(), W.load_xio()
    print(f"load average {os.getloadavg()[0]:.2f}")
    print(
        "shift | PyShoe ARMSE (median/mean/worst), z-RMSE median | x-io closure | "
        "gaitmap final, stride mean/MAE, height"
    )
    for s in a.shifts:
        cells = []
        if trials:
            arm, zr = [], []
            for t in trials:
                r = quiet_track(shifted(t["gyr"], s), t["acc"], timestamps=t["ts"])
                arm.append(P.score(r.pos, t["gt"])[0])
                zr.append(np.sqrt(np.mean((r.pos[:, 2] - t["gt"][:, 2]) ** 2)))
            fig = f"{np.median(arm):.3f}/{np.mean(arm):.3f}/{np.max(arm):.3f} m"
            cells.append(f"{fig}, z {np.median(zr):.3f} m")
        if xio is not None:
            r = quiet_track(shifted(xio["gyr"], s), xio["acc"], timestamps=xio["t"])
            cells.append(f"x-io {np.linalg.norm(r.pos[-1, :2]) * 1e3:5.1f} mm")
        if gm is not None:
            cells += [gaitmap_foot(gm, foot, s) for foot in ("left", "right")]
        print(f"{s:+5.1f} | " + " | ".join(cells), flush=True)


if __name__ == "__main__":
    main()
