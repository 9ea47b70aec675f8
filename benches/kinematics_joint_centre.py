"""Could the humerus' long axis (the elbow's flexion zero) come from the movement? A trial of
the ISB definition — the line from the glenohumeral centre to the elbow centre — with both
centres from Seel, Schauer & Raisch's accelerometer joint-position fit (Sensors 2014:
``‖a₁ + K(ω₁, ω̇₁) r₁‖ = ‖a₂ + K(ω₂, ω̇₂) r₂‖``, ``K r = ω × (ω × r) + ω̇ × r``), solved by
``scipy.optimize.least_squares`` from three starts. Not part of the library (it was not good
enough, see ``docs/kinematics.md``); this script reproduces the figures.

Run: ``python benches/kinematics_joint_centre.py``. It prints, for simulated sessions (seeds
1–3; ideal and MEMS sensors) the error of the humerus axis found, as a turn about the true
flexion axis, and for the real full-body recording (``benches/kinematics_fullbody.py``'s data)
that turn against our static long axis next to the hand-tuned reference's, with the distance
between the two centres found (a humerus is ≈ 30 cm).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import savgol_filter

sys.path.insert(0, str(Path(__file__).parent))
from kinematics_fullbody import MAT, QMT, TRUNK_AXIS, load, walking_rows

from imuflow import kinematics as K
from imuflow import rotation as R
from imuflow.simulate import ImuErrors


def _skew(v: np.ndarray) -> np.ndarray:
    z = np.zeros(len(v))
    return np.stack(
        [
            np.stack([z, -v[:, 2], v[:, 1]], -1),
            np.stack([v[:, 2], z, -v[:, 0]], -1),
            np.stack([-v[:, 1], v[:, 0], z], -1),
        ],
        1,
    )


def _k(gyr: np.ndarray, rate: float) -> np.ndarray:
    dw = savgol_filter(gyr, 9, 2, deriv=1, axis=0) * rate
    s = _skew(gyr)
    return s @ s + _skew(dw)


def joint_centre(g1, a1, g2, a2, rate, rows=None):  # type: ignore[no-untyped-def]
    """The joint's position in each sensor's frame (m)."""
    k1, k2 = _k(g1, rate), _k(g2, rate)
    if rows is not None:
        k1, k2, a1, a2 = k1[rows], k2[rows], a1[rows], a2[rows]

    def res(x: np.ndarray) -> np.ndarray:
        p1 = np.linalg.norm(a1 + np.einsum("nij,j->ni", k1, x[:3]), axis=1)
        return p1 - np.linalg.norm(a2 + np.einsum("nij,j->ni", k2, x[3:]), axis=1)

    starts = ([0.1] * 6, [-0.1, 0.1] * 3, [0.0] * 6)
    best = min((least_squares(res, np.array(x0)) for x0 in starts), key=lambda r: r.cost)
    return best.x[:3], best.x[3:]


def humerus(rec, rate, rows=None):  # type: ignore[no-untyped-def]
    """Shoulder centre minus elbow centre in the upper-arm sensor's frame, and its length."""
    e, _ = joint_centre(
        rec["upper_arm"].gyr, rec["upper_arm"].acc, rec["forearm"].gyr, rec["forearm"].acc, rate, rows
    )
    _, s = joint_centre(
        rec["trunk"].gyr, rec["trunk"].acc, rec["upper_arm"].gyr, rec["upper_arm"].acc, rate, rows
    )
    return s - e


def turn_about(y: np.ndarray, ref: np.ndarray, axis: np.ndarray) -> float:
    """Degrees from ``ref`` to ``y`` (both projected ⟂ ``axis``) about ``axis``."""
    y = y - (y @ axis) * axis
    y = y / np.linalg.norm(y)
    return float(np.degrees(np.arctan2(np.cross(ref, y) @ axis, ref @ y)))


def main() -> None:
    print("simulated (mountings ±30°, trunk sway 0.1 rad): humerus axis error about the flexion axis, °")
    for task in ("reach", "nine_hole_peg", "pronation"):
        for ideal in (True, False):
            cells = []
            for seed in (1, 2, 3):
                kw = {"errors": ImuErrors.ideal()} if ideal else {}
                sim = K.simulate_arm(task, mount_error=np.radians(30), seed=seed, trunk_sway=0.1, **kw)
                m = sim.mounts["upper_arm"]
                y = humerus(sim.recordings, sim.rate)
                cells.append(
                    turn_about(
                        y, R.rotate(R.conjugate(m), [0, 1.0, 0]), R.rotate(R.conjugate(m), [0, 0, 1.0])
                    )
                )
            print(f"  {task:14s} {'ideal' if ideal else 'MEMS ':5s} " + " ".join(f"{c:7.2f}" for c in cells))
    if not MAT.exists():
        print(f"full-body recording not found at {MAT}")
        return
    print("real arms: the humerus axis' turn from our static long axis about our flexion axis, °")
    for side in ("right", "left"):
        data = load(side)
        rec = data["recordings"]
        cal = K.calibrate(rec, K.orientations(rec), side=side, trunk_axis=TRUNK_AXIS)
        j1 = R.rotate(R.conjugate(cal.mounts["upper_arm"]), [0, 0, 1.0])
        ours = R.rotate(R.conjugate(cal.mounts["upper_arm"]), [0, 1.0, 0])
        ref = R.rotate(R.normalize(np.array(QMT[data["names"]["upper_arm"]])), [0, 1.0, 0])
        walking = walking_rows(rec["trunk"].acc)
        print(f"  {side}: the hand-tuned reference {turn_about(ref, ours, j1):6.1f}")
        for lab, rows in (("all rows", None), ("other rows", ~walking), ("walking rows", walking)):
            y = humerus(rec, 100.0, rows)
            print(
                f"    {lab:12s} joint centres {turn_about(y, ours, j1):6.1f}  "
                f"(centres {100 * np.linalg.norm(y):4.1f} cm apart)"
            )


if __name__ == "__main__":
    main()
