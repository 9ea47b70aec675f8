"""The real arms' elbow against the recording's hand-tuned reference (issue 26, diagnosis).

Run: ``python benches/kinematics_reference.py`` (the full-body recording, as
``benches/kinematics_fullbody.py``; never run by the test suite).

On the same 6D orientations (``ComplementaryFilter()``, per sensor) the elbow's flexion /
carrying / pronation percentiles come from four sets of segment frames:

* ``ours``: ``kinematics.calibrate`` (mountings and heading corrections);
* ``ref``: the recording's hand-tuned ``q_segment2sensor`` and heading offsets (qmt's example:
  ``q_segment = Rz(h) ⊗ q_sensor ⊗ q_segment2sensor``; our mounting is its conjugate). Scoring
  only: they are never an input to the method;
* ``ref ua + ours fa`` / ``ours ua + ref fa``: one segment's frame swapped, to say which one
  carries the difference (the forearm's frame and heading go together: in the pose a heading
  change and a turn of the mounting about the long axis are the same thing).

It also prints how our segment frames differ from the reference ones, as a rotation in the
reference segment's frame split into ``ZXY`` angles (``Z`` flexion axis, ``X``, ``Y`` long
axis), and whether the reference's heading offsets fit our filters' headings (the segments'
anterior axes in the still pose).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).parent))
from kinematics_fullbody import MAT, QMT, TRUNK_AXIS, load, walking_rows

import imuflow
from imuflow import kinematics as K
from imuflow import rotation as R

# The recording's hand-tuned heading offsets (degrees; qmt's example, the README).
QMT_HEADING = {
    "upper_back": 15.0,
    "upper_arm_right": 60.0,
    "forearm_right": 80.0,
    "hand_right": 54.0,
    "upper_arm_left": -89.5,
    "forearm_left": -95.0,
    "hand_left": -85.0,
}


def _rz(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([np.cos(a / 2), 0.0, 0.0, np.sin(a / 2)])


def _axis(m: np.ndarray, v: list[float]) -> np.ndarray:
    """A segment axis in its sensor's frame from the mounting ``m``."""
    return R.rotate(R.conjugate(m), v)


def _segment(q: np.ndarray, m: np.ndarray, heading: float) -> np.ndarray:
    """``Rz(heading) ⊗ q ⊗ m*``, heading in rad."""
    return R.multiply(R.multiply(_rz(np.degrees(heading)), q), R.conjugate(m))


def elbow_row(ua: np.ndarray, fa: np.ndarray, side: str, walking: np.ndarray, still: slice) -> str:
    a = K.joint_angles("elbow", ua, fa, side=side).degrees()
    f, c, p = a[:, 0], a[:, 1], a[:, 2]
    cells = [
        np.percentile(f, 1),
        np.percentile(f[walking], 1),
        np.percentile(f[~walking], 1),
        np.percentile(f, 99),
        np.mean(f[still]),
        np.percentile(c, 1),
        np.percentile(c, 99),
        np.percentile(p, 50),
    ]
    return " | ".join(f"{v:6.1f}" for v in cells)


def main() -> None:
    if not MAT.exists():
        print(f"full-body recording not found at {MAT} (set IMUFLOW_FULLBODY)")
        return
    print(f"load average {os.getloadavg()[0]:.2f}; ComplementaryFilter() 6D; trunk = upper_back")
    from imuflow._core import kin_mount_from_axes
    from imuflow.kinematics.calibration import Calibration

    for side in ("right", "left"):
        data = load(side)
        rec, names = data["recordings"], data["names"]
        q = K.orientations(rec, imuflow.ComplementaryFilter())
        still = K.still_window(rec, 1.0)
        walking = walking_rows(rec["trunk"].acc)
        cal = K.calibrate(rec, q, side=side, trunk_axis=TRUNK_AXIS)
        mo = cal.mounts
        ho = {k: cal.headings.get(k, 0.0) for k in ("upper_arm", "forearm")}
        mr = {k: R.conjugate(R.normalize(np.array(QMT[names[k]]))) for k in ("upper_arm", "forearm", "hand")}
        print(f"\n{side} arm: {cal.notes[0] if cal.notes else cal.method}")
        # The reference mountings' own relative heading: the 2-DoF constraint with their axes.
        ref_cal = Calibration({k: mr[k] for k in ("upper_arm", "forearm")}, {}, np.array([1.0, 0.0, 0.0]))
        dh_ref = K.relative_heading(q["upper_arm"], q["forearm"], ref_cal).delta
        dh_qmt = np.radians(QMT_HEADING[names["forearm"]] - QMT_HEADING[names["upper_arm"]])
        dh_o = ho["forearm"] - ho["upper_arm"]
        print(
            f"  forearm heading against the upper arm's: ours {np.degrees(dh_o):.1f}°, the reference axes' "
            f"2-DoF fit {np.degrees(dh_ref):.1f}°, the hand-tuned offsets {np.degrees(dh_qmt):.1f}° "
            "(tuned on qmt's own filter, not ours)"
        )
        for k in ("upper_arm", "forearm", "hand"):
            d = R.multiply(mr[k], R.conjugate(mo[k]))  # our frame in the reference segment's
            z, x, y = np.degrees(Rotation.from_quat(d, scalar_first=True).as_euler("ZXY"))
            print(f"  ours in the reference {k:9s} frame (ZXY): Z {z:6.1f}°, X {x:6.1f}°, Y {y:6.1f}°")
        # In the pose (ours: upper arm's heading), each long axis' tilt in the upright trunk frame.
        trunk = cal.segments(q)["trunk"][still]
        for k in ("upper_arm", "forearm"):
            for lab, m in (("ref", mr[k]), ("ours", mo[k])):
                yg = R.rotate(R.multiply(_rz(np.degrees(ho[k])), q[k][still]), _axis(m, [0.0, 1.0, 0.0]))
                yt = R.rotate(trunk, yg, inverse=True).mean(axis=0)
                print(
                    f"  pose: {k:9s} {lab:4s} long axis (to proximal) tilted "
                    f"{np.degrees(np.arctan2(yt[0], yt[1])):5.1f}° anterior, "
                    f"{np.degrees(np.arctan2(yt[2], yt[1])):5.1f}° to the right"
                )
        y_axis = {k: _axis(m["upper_arm"], [0.0, 1.0, 0.0]) for k, m in (("r", mr), ("o", mo))}
        z_axis = {k: _axis(m["upper_arm"], [0.0, 0.0, 1.0]) for k, m in (("r", mr), ("o", mo))}
        ua_y = kin_mount_from_axes(y_axis["r"], z_axis["o"])[0]  # the reference's long axis only
        ua_z = kin_mount_from_axes(y_axis["o"], z_axis["r"])[0]  # the reference's flexion axis only
        rows = {
            "ours (calibrate)": ((mo["upper_arm"], 0.0), (mo["forearm"], dh_o)),
            "ref mountings, our heading": ((mr["upper_arm"], 0.0), (mr["forearm"], dh_o)),
            "ref mountings, their 2-DoF heading": ((mr["upper_arm"], 0.0), (mr["forearm"], dh_ref)),
            "ours, upper arm long axis from ref": ((ua_y, 0.0), (mo["forearm"], dh_o)),
            "ours, flexion axis from ref": ((ua_z, 0.0), (mo["forearm"], dh_o)),
            "ours, forearm mounting from ref": ((mo["upper_arm"], 0.0), (mr["forearm"], dh_o)),
        }
        print(
            "  elbow (°): flexion p1 all | p1 walking | p1 other | p99 | pose mean | "
            "carrying p1 | p99 | pronation p50"
        )
        for lab, ((mu, hu), (mf, hf)) in rows.items():
            ua = _segment(q["upper_arm"], mu, hu)
            fa = _segment(q["forearm"], mf, hf)
            print(f"  {lab:36s} {elbow_row(ua, fa, side, walking, still)}")


if __name__ == "__main__":
    main()
