"""Position on the 19 shared PyShoe VICON trials: defaults, per trial, and leave-one-session-out.

Run: ``python benches/position_pyshoe.py`` (data in ``$IMUFLOW_WALKING_DIR/pyshoe_vicon`` or
``../shared/data/walking/pyshoe_vicon``; skipped when absent). ``--cv`` adds the
leave-one-session-out evaluation of the adaptive detector's constants (a session is the date
prefix of the file names: each session is scored with the constants that do best on the other
sessions); ``--cv-offset`` the leave-one-session-out choice between ``time_offset=None`` and
``"auto"`` (the per-recording gyroscope timing estimate), with the estimates per trial;
``--cv-periods`` the tables with ``Detector(stride_periods=c)``, c = None, 1.0, 1.25, 1.5 (the
stride window widened to c causal stride periods) and the leave-one-session-out choice of
``stride_periods``;
``--threads`` sets the core's thread pool.

Metric (PyShoe's, Wagstaff, Peretroukhin & Kelly 2020, as the data README states it): both tracks
start at the origin; the estimate is turned about z so that its first point 0.8 m (horizontally)
from the start points as the reference's does; ARMSE = mean over samples of √(mean over x, y of
e²); the final horizontal error is given in % of the reference's path length. The reference (VICON)
is mirrored: its y is flipped. Never part of the test suite; prints a table, asserts nothing.
"""

from __future__ import annotations

import argparse
import itertools
import os
import sys
import time
import warnings
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from imuflow import position

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import walking_data as W

Trial = dict[str, Any]


def load_trials() -> list[Trial]:
    d = W.walking_dir()
    if d is None or not (d / "pyshoe_vicon").is_dir():
        return []
    import scipy.io as sio

    out = []
    for f in sorted((d / "pyshoe_vicon").glob("*.mat")):
        m = sio.loadmat(f, squeeze_me=True)
        imu = np.asarray(m["imu"], dtype=float)
        gt = np.asarray(m["gt"], dtype=float) * [1.0, -1.0, 1.0]
        out.append(
            {
                "name": f.stem,
                "session": f.stem[:10],
                "acc": np.ascontiguousarray(imu[:, :3]),
                "gyr": np.ascontiguousarray(imu[:, 3:6]),
                "ts": np.asarray(m["ts"], dtype=float),
                "gt": gt - gt[0],
                "oracle": float(np.asarray(m["trial_error"])[0]),
                # strides between the stances VICON shows (its zero-velocity labels)
                "vicon_strides": stances(np.asarray(m["zv_vicon_opt"]).astype(bool), np.asarray(m["ts"])) - 1,
            }
        )
    return out


def stances(z: np.ndarray, t: np.ndarray, min_swing: float = 0.15) -> int:
    """Zero-velocity phases of a mask, those less than ``min_swing`` s apart counted as one (the
    rule of the stride table)."""
    d = np.diff(np.r_[0, z.astype(np.int8), 0])
    s, e = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    return int(1 + np.sum(t[s[1:]] - t[e[:-1]] >= min_swing)) if len(s) else 0


def score(pos: np.ndarray, gt: np.ndarray) -> tuple[float, float]:
    """(ARMSE m, final horizontal error % of path) as PyShoe computes them."""
    p = pos - pos[0]
    r = gt - gt[0]
    dr = np.linalg.norm(r[:, :2], axis=1)
    k = int(np.argmax(dr >= 0.8)) if (dr >= 0.8).any() else len(r) - 1
    de = p[k, :2]
    a = np.arctan2(r[k, 1], r[k, 0]) - np.arctan2(de[1], de[0])
    c, s = np.cos(a), np.sin(a)
    x = c * p[:, 0] - s * p[:, 1]
    y = s * p[:, 0] + c * p[:, 1]
    e2 = ((x - r[:, 0]) ** 2 + (y - r[:, 1]) ** 2) / 2.0
    armse = float(np.mean(np.sqrt(e2)))
    path = float(np.sum(np.linalg.norm(np.diff(r, axis=0), axis=1)))
    final = float(np.hypot(x[-1] - r[-1, 0], y[-1] - r[-1, 1]))
    return armse, 100.0 * final / path


def run(trials: list[Trial], **kw: Any) -> list[tuple[float, float, Any]]:
    out = []
    for t in trials:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = position.track(t["gyr"], t["acc"], timestamps=t["ts"], **kw)
        a, f = score(res.pos, t["gt"])
        out.append((a, f, res))
    return out


def figures(armse: Iterable[float]) -> str:
    a = np.asarray(list(armse))
    return f"median {np.median(a):.3f} m, mean {a.mean():.3f} m, worst {a.max():.3f} m"


def table(trials: list[Trial], rows: list[tuple[float, float, Any]], label: str) -> None:
    print(f"\n{label}")
    head = ("ARMSE m", "final %", "oracle", "zupt %", "strides", "VICON", "unaided %")
    print(f"  {'trial':22s} " + " ".join(f"{h:>8s}" for h in head))
    for t, (a, f, res) in zip(trials, rows, strict=True):
        z, u = 100.0 * float(np.mean(res.zupt)), 100.0 * float(np.mean(res.unaided))
        cells = (a, f, t["oracle"], z, len(res.strides), t["vicon_strides"], u)
        print(
            f"  {t['name']:22s} " + " ".join(f"{c:8d}" if isinstance(c, int) else f"{c:8.3f}" for c in cells)
        )
    print(f"  ARMSE: {figures(r[0] for r in rows)}")
    print(f"  final error: median {np.median([r[1] for r in rows]):.2f} % of path")
    off = [len(r[2].strides) - t["vicon_strides"] for t, r in zip(trials, rows, strict=True)]
    print(f"  strides minus VICON's: {off} ({sum(abs(o) <= 1 for o in off)} of {len(off)} within ±1)")


def loso(
    trials: list[Trial],
    grid: list[dict[str, Any]],
    make: Callable[[dict[str, Any]], dict[str, Any]],
) -> None:
    """Leave one session out: every grid point scored on every trial once, then each session is
    scored with the grid point whose mean ARMSE over the other sessions is lowest."""
    t0 = time.perf_counter()
    scores = np.array([[r[0] for r in run(trials, **make(g))] for g in grid])  # (grid, trial)
    sessions = sorted({t["session"] for t in trials})
    held = np.full(len(trials), np.nan)
    print(f"\nleave-one-session-out over {len(grid)} settings ({time.perf_counter() - t0:.1f} s)")
    for s in sessions:
        inside = np.array([t["session"] == s for t in trials])
        best = int(np.argmin(scores[:, ~inside].mean(axis=1)))
        held[inside] = scores[best, inside]
        print(f"  held out {s}: chosen {grid[best]}, held-out ARMSE {figures(scores[best, inside])}")
    print(f"  held-out ARMSE over all trials: {figures(held)}")
    best = int(np.argmin(scores.mean(axis=1)))
    print(f"  best on all 19 (in-sample, for comparison): {grid[best]}: {figures(scores[best])}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cv", action="store_true", help="leave-one-session-out of the adaptive constants")
    ap.add_argument("--cv-offset", action="store_true", help="leave-one-session-out of time_offset")
    ap.add_argument("--cv-periods", action="store_true", help="leave-one-session-out of stride_periods")
    ap.add_argument("--threads", type=int, default=0)
    args = ap.parse_args()
    trials = load_trials()
    if not trials:
        print("PyShoe VICON data absent: skipped")
        return
    n = sum(len(t["ts"]) for t in trials)
    print(f"load average {os.getloadavg()[0]:.2f}; {len(trials)} trials, {n} samples")
    t0 = time.perf_counter()
    rows = run(trials)
    print(f"defaults: {time.perf_counter() - t0:.2f} s")
    table(trials, rows, "track(gyr, acc, timestamps=ts) with defaults")
    if args.cv_offset:
        auto = run(trials, time_offset="auto")
        table(trials, auto, 'time_offset="auto"')
        est = [
            (r[2].info["time_offset"] / dt, (r[2].info["time_offset_sd"] or np.nan) / dt)
            for t, r in zip(trials, auto, strict=True)
            for dt in [np.median(np.diff(t["ts"]))]
        ]
        print("  estimated offsets ± sd, samples: " + " ".join(f"{e:+.2f}±{s:.2f}" for e, s in est))
        z = [
            [np.sqrt(np.mean((r[2].pos[:, 2] - t["gt"][:, 2]) ** 2)) for t, r in zip(trials, rr, strict=True)]
            for rr in (rows, auto)
        ]
        print(f"  height RMSE median: None {np.median(z[0]):.3f} m, auto {np.median(z[1]):.3f} m")
        loso(trials, [{"time_offset": None}, {"time_offset": "auto"}], lambda g: g)
    if args.cv_periods:
        for c in (None, 1.0, 1.25, 1.5):
            wide = position.Detector(stride_periods=c)
            table(trials, run(trials, detector=wide), f"Detector(stride_periods={c})")
            sw = [wide.detect(t["gyr"], t["acc"], timestamps=t["ts"]).stride_window for t in trials]
            print("  widest stride windows, s: " + " ".join(f"{w:.2f}" for w in sw))
        grid = [{"stride_periods": c} for c in (None, 1.0, 1.25, 1.5, 2.0)]
        loso(trials, grid, lambda g: {"detector": position.Detector(**g)})
    rows = run(trials, detector=position.Detector(kind="shoe"))
    table(trials, rows, "fixed SHOE (Skog 2010 / OpenShoe settings)")
    if args.cv:
        grid = [
            {"ratio": r, "stride_window": w, "gamma_min": g0, "gamma_max": g1}
            for r, w, g0, g1 in itertools.product(
                (1.5, 2.0, 3.0, 5.0), (1.0, 1.5, 2.0), (3e3, 1e4, 3e4), (5e5, 1e6, 2e6)
            )
        ]
        loso(trials, grid, lambda g: {"detector": position.Detector(kind="adaptive", **g)})


if __name__ == "__main__":
    main()
