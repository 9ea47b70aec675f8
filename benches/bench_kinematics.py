"""The upper-limb chain's speed: raw data of four sensors to joint angles and positions, and
the ISB decomposition alone, against scipy doing the same decomposition in the same process.

Run: ``python benches/bench_kinematics.py [--minutes 10] [--repeat 7] [--threads 1]``. Prints
the best of ``repeat`` runs and the load average. ``--threads 1``: the pipeline on one core
(issue 26's target: ≤ 50 ms); the decomposition alone always runs on one thread, on the block
kernel and on the per-row reference path (``imuflow.set_simd("scalar")``). Never run by the
test suite; nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import os

import numpy as np
from timing import best

import imuflow
from imuflow import kinematics as K
from imuflow import rotation as R


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--threads", type=int, default=0, help="threads for the pipeline (0: all)")
    args = ap.parse_args()
    imuflow.set_num_threads(args.threads)
    print(f"load average {os.getloadavg()[0]:.2f}")
    from scipy.spatial.transform import Rotation

    rate = 100.0
    # Nine-hole peg repetitions (19 one-second moves each) until the duration is covered.
    reps = max(1, round((args.minutes * 60 - 6) / 19))
    sim = K.simulate_arm("nine_hole_peg", repetitions=reps, mount_error=np.radians(30), seed=1)
    rec = sim.recordings
    n = len(rec["trunk"])
    print(
        f"4 sensors x {n} samples ({n / rate / 60:.1f} min at {rate:.0f} Hz), {imuflow.num_threads()} threads"
    )
    filt = imuflow.ComplementaryFilter()
    q0 = K.orientations(rec, filt)
    cal = K.calibrate_static(q0, sim.still, forward=[1.0, 0.0, 0.0])

    def pipeline() -> object:
        q = K.orientations(rec, filt)
        return K.arm_kinematics(cal.segments(q), sim.model)

    def pipeline_with_calibration() -> object:
        q = K.orientations(rec, filt)
        c = K.calibrate_static(q, sim.still, forward=[1.0, 0.0, 0.0])
        return K.arm_kinematics(c.segments(q), sim.model)

    t_all = best(pipeline, args.repeat)
    t_cal = best(pipeline_with_calibration, args.repeat)
    t_filter = best(lambda: K.orientations(rec, filt), args.repeat)
    seg = cal.segments(q0)
    t_kin = best(lambda: K.arm_kinematics(seg, sim.model), args.repeat)
    print(f"raw data -> joint angles + positions:          {t_all * 1e3:7.1f} ms  (target <= 50 ms)")
    print(f"  ... including the static calibration:        {t_cal * 1e3:7.1f} ms")
    print(f"  of which orientation filter (run_many):      {t_filter * 1e3:7.1f} ms")
    print(f"  of which segments -> 3 joints + positions:   {t_kin * 1e3:7.1f} ms")

    # The decomposition alone, one thread, on 10^6 random pairs.
    imuflow.set_num_threads(1)
    m = 1_000_000
    rng = np.random.default_rng(0)
    p = R.normalize(rng.normal(size=(m, 4)))
    d = R.normalize(rng.normal(size=(m, 4)))
    rp, rd = Rotation.from_quat(p, scalar_first=True), Rotation.from_quat(d, scalar_first=True)
    for joint, seq in (("shoulder", "YXY"), ("elbow", "ZXY")):
        ours = best(lambda j=joint: K.joint_angles(j, p, d), args.repeat) / m * 1e9
        ref = best(lambda s=seq: (rp.inv() * rd).as_euler(s), 3) / m * 1e9
        level = imuflow.simd_level()[0]
        imuflow.set_simd("scalar")
        rows = best(lambda j=joint: K.joint_angles(j, p, d), args.repeat) / m * 1e9
        imuflow.set_simd(level)
        print(
            f"{joint:8s} angles: {ours:6.1f} ns/sample/joint ({level}; per-row path {rows:6.1f}); "
            f"scipy (inv * as_euler) {ref:6.1f} ns: {ref / ours:4.1f}x (target >= 20x)"
        )
    t_fk = best(lambda: K.forward_kinematics(sim.model, p, d, p, d), args.repeat) / m * 1e9
    # The same six points with scipy: each segment's vector rotated, the chain summed, the
    # three points turned into the trunk frame.
    lu, lf, lh = sim.model.lengths
    s = np.asarray(sim.model.shoulder_position)

    def scipy_fk() -> object:
        e = rd.apply([0.0, -lu, 0.0])
        w = e + rp.apply([0.0, -lf, 0.0])
        h = w + rd.apply([0.0, -lh, 0.0])
        ti = rp.inv()
        return e, w, h, s + ti.apply(e), s + ti.apply(w), s + ti.apply(h)

    ref = best(scipy_fk, 3) / m * 1e9
    print(
        f"forward kinematics (4 segments): {t_fk:6.1f} ns/sample; scipy (apply, inv) {ref:6.1f} ns: "
        f"{ref / t_fk:4.1f}x (target >= 20x)"
    )
    imuflow.set_num_threads(0)


if __name__ == "__main__":
    main()
