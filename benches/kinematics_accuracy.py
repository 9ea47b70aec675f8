"""The upper-limb chain against its targets: simulated tasks with ±30° mounting errors and MEMS
sensor errors (default filter), and the real 16-IMU full-body recording.

Run: ``python benches/kinematics_accuracy.py [--seeds 1 2 3 4 5] [--causal] [--no-align]``. For
each task and seed: the static/functional calibration residuals (angle between estimated and
true mountings), the elbow flexion axis error, joint-angle RMSE (rows not gimbal-flagged; the
plane of elevation also for elevation ≥ 20°) and the hand position RMSE in the trunk frame,
after ``align_elbow_heading`` (the elbow's relative heading from its constraint) unless
``--no-align``; then
the mean over seeds. The full-body part prints ranges of motion and the angles between our
mountings and qmt's hand-tuned ones. Never run by the test suite.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

import imuflow
from imuflow import kinematics as K
from imuflow import rotation as R

HEADING = 0.7  # the subject faces 40° north of east


def wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.nanmean(np.asarray(x) ** 2)))


def deg_between(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(R.angle_between(a, b)))


def simulated(task: str, seed: int, causal: bool, align: bool = True) -> dict[str, float]:
    err = np.radians(30.0)
    sim = K.simulate_arm(task, mount_error=err, trunk_sway=0.1, heading=HEADING, seed=seed)
    # The functional calibration movement: same subject, same sensors (same seed: same mountings).
    flex = K.simulate_arm("elbow_flexion", mount_error=err, heading=HEADING, seed=seed)
    f = imuflow.ComplementaryFilter()
    res = imuflow.run_many(f if causal else imuflow.OfflineEstimator(), list(sim.recordings.values()))
    q = dict(zip(sim.recordings, [r.quat for r in res], strict=True))
    fwd = [np.cos(HEADING), np.sin(HEADING), 0.0]
    static = K.calibrate_static(q, sim.still, forward=fwd)
    cal = K.calibrate_functional(static, flex.recordings, flex.still)
    out: dict[str, float] = {}
    for k in K.SEGMENTS:
        out[f"static {k}"] = deg_between(static.mounts[k], sim.mounts[k])
    for k in ("upper_arm", "forearm"):
        out[f"functional {k}"] = deg_between(cal.mounts[k], sim.mounts[k])
    assert cal.hinge is not None
    z1 = R.rotate(R.conjugate(sim.mounts["upper_arm"]), [0.0, 0.0, 1.0])
    z2 = R.rotate(R.conjugate(sim.mounts["forearm"]), [-1.0, 0.0, 0.0])  # Ry(−90°)·Z at pronation 90°
    out["elbow axis (upper arm)"] = float(np.degrees(np.arccos(min(1.0, abs(float(z1 @ cal.hinge.j1))))))
    out["elbow axis (forearm)"] = float(np.degrees(np.arccos(min(1.0, abs(float(z2 @ cal.hinge.j2))))))
    if align:  # the elbow's sensors' relative heading from its constraint, not their filters
        q, _ = K.align_elbow_heading(q, cal)
    kin = K.arm_kinematics(cal.segments(q), sim.model)
    for joint in ("shoulder", "elbow", "wrist"):
        ja = getattr(kin, joint)
        assert ja is not None
        ok = ~ja.gimbal
        d = np.degrees(wrap(ja.angles[ok] - sim.angles[joint][ok]))
        for i, name in enumerate(ja.names):
            out[f"{joint} {name}"] = rms(d[:, i])
    elev = sim.angles["shoulder"][:, 1]
    hi = elev >= np.radians(20.0)
    out["shoulder plane (elevation >= 20°)"] = rms(
        np.degrees(wrap(kin.shoulder.angles[hi, 0] - sim.angles["shoulder"][hi, 0]))
    )
    truth = K.forward_kinematics(sim.model, *(sim.segments[k] for k in K.SEGMENTS))
    out["hand position, mm"] = 1000 * rms(np.linalg.norm(kin.positions.hand_trunk - truth.hand_trunk, axis=1))
    return out


QMT = {
    "upper_back": [0.579, 0.579, 0.406, -0.406],
    "upper_arm_right": [0.43, 0.467, 0.617, -0.465],
    "forearm_right": [0.542, 0.455, 0.455, -0.542],
    "hand_right": [0.46, 0.478, 0.622, -0.416],
    "upper_arm_left": [0.488, 0.354, 0.449, -0.66],
    "forearm_left": [0.482, 0.517, 0.517, -0.482],
    "hand_left": [0.5, 0.5, 0.5, -0.5],
}


def fullbody(path: Path) -> None:
    import scipy.io

    d = scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)
    print(
        f"\nFull-body recording {path.name}: trunk = upper_back, "
        "offline ComplementaryFilter (6D: no magnetometer)"
    )
    for side in ("right", "left"):
        names = {
            "trunk": "upper_back",
            "upper_arm": f"upper_arm_{side}",
            "forearm": f"forearm_{side}",
            "hand": f"hand_{side}",
        }
        rec = {
            k: imuflow.recording.Recording(gyr=d[v].gyr, acc=d[v].acc, rate=100.0, name=v)
            for k, v in names.items()
        }
        res = imuflow.run_many(imuflow.OfflineEstimator(), list(rec.values()))
        q = dict(zip(rec, [r.quat for r in res], strict=True))
        still = K.still_window(rec, 1.0)
        # The trunk sensor's z axis points backwards (out of the back).
        cal = K.calibrate_static(q, still, side=side, trunk_axis=[0.0, 0.0, -1.0], max_spread=np.radians(3.0))
        kin = K.arm_kinematics(cal.segments(q), K.ArmModel(side=side))
        print(f"  {side} arm, still N-pose at samples {still.start}-{still.stop}")
        for joint in ("shoulder", "elbow", "wrist"):
            ja = getattr(kin, joint)
            a = ja.degrees().copy()
            a[ja.gimbal, 0] = np.nan
            a[ja.gimbal, 2] = np.nan
            lo, hi = np.nanpercentile(a, 1, axis=0), np.nanpercentile(a, 99, axis=0)
            cells = ", ".join(f"{n} {x:.0f}…{y:.0f}°" for n, x, y in zip(ja.names, lo, hi, strict=True))
            print(f"    {joint:8s} (1st–99th percentile): {cells}; gimbal-flagged {ja.gimbal.mean():.0%}")
        m = K.task_metrics(kin, 100.0, prominence=0.05)
        print(
            f"    hand path length {K.path_length(kin.positions.hand_trunk):.1f} m, "
            f"{len(m.repetitions)} hand-distance repetitions"
        )
        print("    vs qmt's hand-tuned q_segment2sensor (its conjugate is our mounting; segment y up):")
        # qmt's forearm and hand frames are ours at pronation 0 (palm facing the body in its
        # neutral pose): compare those with a calibration whose pose has pronation 0 too.
        cal0 = K.calibrate_static(
            q,
            still,
            side=side,
            pose={"elbow": (0, 0, 0)},
            trunk_axis=[0.0, 0.0, -1.0],
            max_spread=np.radians(3.0),
        )
        for k, v in names.items():
            mq = R.conjugate(R.normalize(np.array(QMT[v])))
            print(
                f"      {k:9s} total {deg_between(cal.mounts[k], mq):6.1f}° "
                f"({deg_between(cal0.mounts[k], mq):5.1f}° with qmt's forearm/hand zero)"
            )
        for k, v in names.items():
            mq = R.conjugate(R.normalize(np.array(QMT[v])))
            ya = R.rotate(R.conjugate(cal.mounts[k]), [0.0, 1.0, 0.0])
            yb = R.rotate(R.conjugate(mq), [0.0, 1.0, 0.0])
            print(f"      {k:9s} long (Y) axis {np.degrees(np.arccos(np.clip(ya @ yb, -1, 1))):5.1f}°")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--causal", action="store_true", help="the causal filter instead of the offline one")
    ap.add_argument("--tasks", nargs="+", default=["reach", "nine_hole_peg", "pronation"])
    ap.add_argument(
        "--no-align", action="store_true", help="keep the filters' relative heading (no align_elbow_heading)"
    )
    args = ap.parse_args()
    mode = "causal" if args.causal else "offline"
    print(
        f"ComplementaryFilter() {mode}, 9D, mountings ±30°, MEMS errors, "
        f"trunk sway 0.1 rad, seeds {args.seeds}, "
        + ("the filters' relative heading" if args.no_align else "the elbow's heading aligned")
    )
    for task in args.tasks:
        rows = [simulated(task, s, args.causal, not args.no_align) for s in args.seeds]
        print(f"\n{task}:")
        for key in rows[0]:
            vals = [r[key] for r in rows]
            print(
                f"  {key:36s} mean {np.mean(vals):6.2f}  max {np.max(vals):6.2f}   "
                + " ".join(f"{v:6.2f}" for v in vals)
            )
    path = (
        Path(os.environ.get("IMUFLOW_FULLBODY", Path(__file__).parents[1] / "../shared/data/fullbody"))
        / "full_body_example_data.mat"
    )
    if path.exists():
        fullbody(path)
    else:
        print(f"\n(full-body recording not found at {path})")


if __name__ == "__main__":
    main()
