"""6D (no magnetometer) against 9D orientations for the arm chain, on simulated sessions it was
not tuned on: the static pose alone (``calibrate_static``) against ``kinematics.calibrate``
(static pose + the elbow's functional axis and relative heading), in a clean and in a
disturbed magnetic field.

Run: ``python benches/kinematics_6d.py [--seeds 11 12 13 14 15] [--tasks reach nine_hole_peg pronation]
[--align]`` (``--align``: every combination also with ``align_elbow_heading``).

Every session: ``simulate_arm`` with ±30° mounting errors, MEMS errors, trunk sway 0.1 rad,
the subject facing 40° north of east; orientations by ``kinematics.orientations`` (the default
``ComplementaryFilter``). "disturbed": each sensor's magnetometer gets its own constant extra
field (0.6 × the Earth's field, random direction) over the middle half of the session, as
near furniture indoors — neighbouring sensors' 9D headings then disagree. Prints the RMSE of
the elbow and shoulder angles (rows not gimbal-flagged) and of the hand position in the trunk
frame, mean and worst over seeds; the calibration pose is the second half of the first rest
(the causal filters converge in the first). Never run by the test suite.
"""

from __future__ import annotations

import argparse
import os
import warnings

import numpy as np

import imuflow
from imuflow import kinematics as K
from imuflow import rotation as R

HEADING = 0.7
FWD = [np.cos(HEADING), np.sin(HEADING), 0.0]


def wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.nanmean(np.asarray(x) ** 2)))


def recordings(sim: K.ArmSimulation, mode: str, seed: int) -> dict[str, imuflow.recording.Recording]:
    out = {}
    rng = np.random.default_rng(1000 + seed)
    for k, r in sim.recordings.items():
        if mode == "6D":
            out[k] = imuflow.recording.Recording(gyr=r.gyr, acc=r.acc, rate=r.nominal_rate, name=k)
            continue
        mag = np.array(r.mag, dtype=float)
        if mode == "9D disturbed":
            n = len(mag)
            w = slice(n // 4, 3 * n // 4)
            d = rng.normal(size=3)
            d *= 0.6 * np.linalg.norm(np.nanmean(mag, axis=0)) / np.linalg.norm(d)
            mag[w] += R.rotate(r.quat[w], d, inverse=True)  # a global field, seen in the sensor frame
        out[k] = imuflow.recording.Recording(gyr=r.gyr, acc=r.acc, mag=mag, rate=r.nominal_rate, name=k)
    return out


def session(task: str, seed: int, mode: str, method: str, align: bool = False) -> dict[str, float]:
    sim = K.simulate_arm(task, mount_error=np.radians(30.0), trunk_sway=0.1, heading=HEADING, seed=seed)
    rec = recordings(sim, mode, seed)
    q = K.orientations(rec)
    # The still pose's second half: the causal filters converge during the first.
    w = slice(sim.still.stop // 2, sim.still.stop)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", imuflow.errors.ImuflowWarning)
        if method == "static":
            cal = K.calibrate_static(q, w, forward=FWD, max_spread=np.radians(3.0))
        else:
            cal = K.calibrate(rec, q, forward=FWD, window=w)
    if align:
        q, _ = K.align_elbow_heading(q, cal)
    kin = K.arm_kinematics(cal.segments(q), sim.model)
    out: dict[str, float] = {}
    for joint in ("elbow", "shoulder"):
        ja = getattr(kin, joint)
        ok = ~ja.gimbal
        d = np.degrees(wrap(ja.angles[ok] - sim.angles[joint][ok]))
        for i, name in enumerate(ja.names):
            out[f"{joint} {name} °"] = rms(d[:, i])
    truth = K.forward_kinematics(sim.model, *(sim.segments[k] for k in K.SEGMENTS))
    out["hand mm"] = 1000 * rms(np.linalg.norm(kin.positions.hand_trunk - truth.hand_trunk, axis=1))
    out["functional"] = float(cal.method != "static")
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[11, 12, 13, 14, 15])
    ap.add_argument("--tasks", nargs="+", default=["reach", "nine_hole_peg", "pronation"])
    ap.add_argument("--align", action="store_true", help="each combination also with align_elbow_heading")
    args = ap.parse_args()
    print(
        f"load average {os.getloadavg()[0]:.2f}; seeds {args.seeds}; ComplementaryFilter(); RMSE mean (worst)"
    )
    combos = [("9D", "static"), ("9D disturbed", "static"), ("6D", "static"), ("6D", "calibrate")]
    combos += [("9D disturbed", "calibrate")]
    aligns = (False, True) if args.align else (False,)
    for task in args.tasks:
        print(f"\n{task}:")
        for (mode, method), align in ((c, a) for c in combos for a in aligns):
            rows = [session(task, s, mode, method, align) for s in args.seeds]
            cells = []
            for key in rows[0]:
                if key == "functional":
                    continue
                v = np.array([r[key] for r in rows])
                cells.append(f"{key} {v.mean():5.1f} ({v.max():5.1f})")
            used = sum(r["functional"] for r in rows)
            label = f"{method}{'+align' if align else ''}"
            print(f"  {mode:12s} {label:15s} [{used:.0f}/{len(rows)} functional]  " + "  ".join(cells))


if __name__ == "__main__":
    main()
