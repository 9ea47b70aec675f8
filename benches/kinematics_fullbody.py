"""The upper-limb chain on the real 16-IMU full-body recording (``../shared/data/fullbody/``,
qmt's example data, 100 Hz, no magnetometer): issue 26's real-data targets.

Run: ``python benches/kinematics_fullbody.py [--method static|auto|both] [--filter complementary|offline]``.

Trunk = ``upper_back``; 6D orientations of every sensor from the library's filters (default
the ``OfflineEstimator``, no magnetometer); the calibration (``static``: ``calibrate_static`` in
the stillest second's N-pose, the failure issue 26 reports; ``auto``: ``kinematics.calibrate``,
which picks static, functional or both from the data). Per arm it prints:

* elbow flexion at its 1st and 99th percentile (target: 1st ≥ −10°);
* the angle between each arm segment's long (``Y``) axis from our calibration and from the
  recording's hand-tuned ``q_segment2sensor`` (README; our mounting ``m`` with
  ``q_segment = q_sensor ⊗ m*`` corresponds to ``m = conj(q_segment2sensor)``) (target ≤ 10°);
* the percentage of rows whose elbow angles are finite (target ≥ 99 %);
* the 1st percentile of elbow flexion over the rows of locomotion (the trunk's acceleration
  norm spreading by > 2 m/s² within a second) and over the other rows.

Never run by the test suite; the data path comes from ``IMUFLOW_FULLBODY`` or the default.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

import numpy as np

import imuflow
from imuflow import kinematics as K
from imuflow import rotation as R

FULLBODY = Path(os.environ.get("IMUFLOW_FULLBODY", Path(__file__).parents[1] / "../shared/data/fullbody"))
MAT = FULLBODY / "full_body_example_data.mat"

# The recording's hand-tuned q_segment2sensor (its README, from qmt's example).
QMT = {
    "upper_back": [0.579, 0.579, 0.406, -0.406],
    "upper_arm_right": [0.43, 0.467, 0.617, -0.465],
    "forearm_right": [0.542, 0.455, 0.455, -0.542],
    "hand_right": [0.46, 0.478, 0.622, -0.416],
    "upper_arm_left": [0.488, 0.354, 0.449, -0.66],
    "forearm_left": [0.482, 0.517, 0.517, -0.482],
    "hand_left": [0.5, 0.5, 0.5, -0.5],
}
TRUNK_AXIS = [0.0, 0.0, -1.0]  # the upper_back sensor's z axis points out of the back


def load(side: str) -> dict[str, Any]:
    import scipy.io

    d = scipy.io.loadmat(MAT, squeeze_me=True, struct_as_record=False)
    names = {"trunk": "upper_back", "upper_arm": f"upper_arm_{side}", "forearm": f"forearm_{side}"}
    names["hand"] = f"hand_{side}"
    rec = {
        k: imuflow.recording.Recording(gyr=d[v].gyr, acc=d[v].acc, rate=100.0, name=v)
        for k, v in names.items()
    }
    return {"names": names, "recordings": rec}


def long_axis_error(mount: np.ndarray, qmt_segment2sensor: list[float]) -> float:
    """Degrees between the segment's Y axis (in the sensor frame) from ``mount`` and from qmt's."""
    mq = R.conjugate(R.normalize(np.array(qmt_segment2sensor)))
    ya = R.rotate(R.conjugate(mount), [0.0, 1.0, 0.0])
    yb = R.rotate(R.conjugate(mq), [0.0, 1.0, 0.0])
    return float(np.degrees(np.arccos(np.clip(float(ya @ yb), -1.0, 1.0))))


def walking_rows(acc: np.ndarray, rate: float = 100.0) -> np.ndarray:
    """Rows of locomotion: the trunk's acceleration norm spreads by > 2 m/s² over the
    surrounding second (the recording's walking/running part)."""
    a = np.linalg.norm(acc, axis=1)
    k = np.ones(round(rate)) / round(rate)
    spread = np.sqrt(np.maximum(np.convolve(a**2, k, "same") - np.convolve(a, k, "same") ** 2, 0.0))
    return spread > 2.0


def run(side: str, method: str, filt: str) -> dict[str, float]:
    data = load(side)
    rec = data["recordings"]
    f = imuflow.OfflineEstimator() if filt == "offline" else imuflow.ComplementaryFilter()
    q = K.orientations(rec, f)
    still = K.still_window(rec, 1.0)
    side_model = K.ArmModel(side=side)
    if method == "static":
        cal = K.calibrate_static(q, still, side=side, trunk_axis=TRUNK_AXIS, max_spread=np.radians(3.0))
    else:
        cal = K.calibrate(rec, q, side=side, trunk_axis=TRUNK_AXIS)
    kin = K.arm_kinematics(cal.segments(q), side_model)
    flex = np.degrees(kin.elbow["flexion"])
    walking = walking_rows(rec["trunk"].acc)
    out = {
        "elbow flexion p1": float(np.nanpercentile(flex, 1)),
        "p1 walking": float(np.nanpercentile(flex[walking], 1)) if walking.any() else float("nan"),
        "p1 other": float(np.nanpercentile(flex[~walking], 1)),
        "elbow flexion p99": float(np.nanpercentile(flex, 99)),
        "finite rows %": 100.0 * float(np.isfinite(kin.elbow.angles).all(axis=1).mean()),
    }
    for k in ("upper_arm", "forearm", "hand"):
        out[f"{k} long axis °"] = long_axis_error(cal.mounts[k], QMT[data["names"][k]])
    out["_method"] = getattr(cal, "method", method)  # type: ignore[assignment]
    report = getattr(cal, "report", None)
    if report:
        print(f"  {side}: calibration report: {report}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--method", choices=["static", "auto", "both"], default="both")
    ap.add_argument("--filter", choices=["offline", "complementary"], default="complementary")
    args = ap.parse_args()
    if not MAT.exists():
        print(f"full-body recording not found at {MAT} (set IMUFLOW_FULLBODY)")
        return
    print(f"load average {os.getloadavg()[0]:.2f}; filter {args.filter} (6D); trunk = upper_back")
    methods = ["static", "auto"] if args.method == "both" else [args.method]
    for method in methods:
        print(f"\ncalibration: {method}")
        for side in ("right", "left"):
            r = run(side, method, args.filter)
            m = r.pop("_method")
            cells = "  ".join(f"{k} {v:7.1f}" for k, v in r.items())
            ok = (
                r["elbow flexion p1"] >= -10.0
                and max(r[f"{k} long axis °"] for k in ("upper_arm", "forearm", "hand")) <= 10.0
                and r["finite rows %"] >= 99.0
            )
            print(f"  {side:5s} [{m}] {cells}   targets {'met' if ok else 'MISSED'}")


if __name__ == "__main__":
    main()
