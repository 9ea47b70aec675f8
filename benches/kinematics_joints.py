"""The generic joint API on simulated chains (hinge, 2-DoF and spherical joints) from 6D
orientations: the hinge's heading from one constant over the recording or from a window of
``±w`` seconds around each row, rated by leave-one-seed-out cross-validation (issue 26's
target: hinge RMSE ≤ 3° each on 6D orientations at 40 Hz, disturbed field, defaults).

Run: ``python benches/kinematics_joints.py [--rate 40] [--seeds 20] [--duration 120]``.

Chains of 3–5 segments (``tests/test_kinematics_joints.py::_chain``: MEMS errors, random
mountings and reference headings, the base swinging freely), each sensor's 6D orientation by
the ``OfflineEstimator`` (no magnetometer), the true axes. For each held-out seed the window
is the one with the lowest mean RMSE over the other seeds; the held-out RMSEs are printed, for
the hinges and for the 2-DoF joints (both angles' RMSE together).
Never run by the test suite; no timing.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parents[1] / "tests"))

import imuflow
from imuflow import kinematics as K

WINDOWS = (None, 2.5, 5.0, 10.0, 20.0, 40.0)  # s; None: one heading


def run(seed: int, rate: float, duration: float) -> dict[str, list[list[float]]]:
    from test_kinematics_joints import _axes, _chain, wrap

    recs, joints, mounts, _ = _chain(3 + seed % 3, seed=seed, errors=None, rate=rate, duration=duration)
    six = [imuflow.recording.Recording(gyr=r.gyr, acc=r.acc, rate=r.nominal_rate) for r in recs]
    q = [r.quat for r in imuflow.run_many(imuflow.OfflineEstimator(), six)]
    out: dict[str, list[list[float]]] = {"hinge": [], "two_dof": [], "fitted": []}
    for k, (kind, truth) in enumerate(joints):
        j1, j2 = _axes(kind, mounts, k)
        if kind == "hinge":
            row = []
            for w in WINDOWS:
                hw = None if w is None else round(w * rate)
                a = K.hinge_angle(q[k], q[k + 1], j1, j2, heading_window=hw).angle
                row.append(float(np.degrees(np.sqrt(np.mean(wrap(a - (truth - truth[0])) ** 2)))))
            out["hinge"].append(row)
            # The same with the axes fitted from the gyroscopes (Seel et al. 2014) and the default
            # window (rate given): what a user without known axes gets.
            row = []
            for with_q in (False, True):  # the gyroscopes alone; checked against the orientations
                try:
                    qs = {"q1": q[k], "q2": q[k + 1]} if with_q else {}
                    h = K.hinge_axis(recs[k].gyr, recs[k + 1].gyr, **qs)
                    a = K.hinge_angle(q[k], q[k + 1], h.j1, h.j2, rate=rate).angle
                    e = wrap(a - (truth - truth[0]))
                    e = min(e, wrap(-a - (truth - truth[0])), key=lambda x: float(np.mean(x**2)))  # j1's sign
                    row.append(float(np.degrees(np.sqrt(np.mean(e**2)))))
                except imuflow.errors.ImuflowError as err:
                    row.append(float("nan"))
                    print(f"  seed {seed} joint {k}: hinge_axis refused ({err})")
            out["fitted"].append(row)
        elif kind == "two_dof":
            row = []
            for w in WINDOWS:
                hw = None if w is None else round(w * rate)
                a = K.two_dof_angles(q[k], q[k + 1], j1, j2, heading_window=hw).angles
                row.append(float(np.degrees(np.sqrt(np.mean(wrap(a - (truth - truth[0])) ** 2)))))
            out["two_dof"].append(row)  # both angles' RMSE together
    return out


def rate_kind(res: dict[int, dict[str, list[list[float]]]], kind: str) -> None:
    seeds = list(res)
    names = ["one heading" if w is None else f"±{w:g} s" for w in WINDOWS]
    every = np.array([r for s in seeds for r in res[s][kind]])
    if not len(every):
        return
    print(f"{kind} RMSE (°) per heading window, all seeds ({len(every)} joints):")
    print("  mean  " + "  ".join(f"{n} {v:.2f}" for n, v in zip(names, every.mean(0), strict=True)))
    print("  worst " + "  ".join(f"{n} {v:.2f}" for n, v in zip(names, every.max(0), strict=True)))
    held, chosen = [], set()
    for s in seeds:
        train = np.array([r for t in seeds if t != s for r in res[t][kind]])
        best = int(np.argmin(train.mean(0)))
        chosen.add(names[best])
        held += [r[best] for r in res[s][kind]]
    h = np.array(held)
    print(
        f"  leave-one-seed-out: windows chosen {sorted(chosen)}; held-out RMSE mean {h.mean():.2f}°, "
        f"median {np.median(h):.2f}°, worst {h.max():.2f}°, ≤ 3° in {100 * np.mean(h <= 3.0):.0f} %"
    )


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rate", type=float, default=40.0)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=1000)
    ap.add_argument("--duration", type=float, default=120.0)
    args = ap.parse_args()
    print(
        f"load average {os.getloadavg()[0]:.2f}; {args.rate:g} Hz, {args.duration:g} s, 6D OfflineEstimator"
    )
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    res = {s: run(s, args.rate, args.duration) for s in seeds}
    rate_kind(res, "hinge")
    rate_kind(res, "two_dof")
    for i, how in enumerate(("gyroscopes only", "q1=, q2= given")):
        f = np.array([r[i] for s in seeds for r in res[s]["fitted"]])
        ok = f[np.isfinite(f)]
        print(
            f"hinge with axes fitted by hinge_axis ({how}) and rate= (±{K.DEFAULT_HEADING_WINDOW:g} s): "
            f"RMSE mean {ok.mean():.2f}°, median {np.median(ok):.2f}°, worst {ok.max():.2f}°, ≤ 3° in "
            f"{100 * np.mean(ok <= 3.0):.0f} % of {len(ok)} ({len(f) - len(ok)} refused)"
        )


if __name__ == "__main__":
    main()
