"""The upper-limb chain: ISB angles against scipy, forward kinematics against a NumPy
transcription, exactness on noise-free simulation, calibration, metrics against the reference
code of their papers, bad input, and the real full-body recording (skipped when absent)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import imuflow
from imuflow import kinematics as K
from imuflow import rotation as R
from imuflow.errors import ImuflowError, ShapeError
from imuflow.simulate import ImuErrors

RNG = np.random.default_rng(7)


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def random_quats(n):
    return Rotation.random(n, random_state=3).as_quat(scalar_first=True)


def mirror(q):
    return q * np.array([1.0, -1.0, -1.0, 1.0])


@pytest.mark.parametrize("side", ["right", "left"])
@pytest.mark.parametrize("joint", ["shoulder", "elbow", "wrist"])
def test_isb_angles_match_scipy(joint, side):
    p, d = random_quats(2000), random_quats(2000)[::-1].copy()
    rel = R.multiply(R.conjugate(p), d)
    if side == "left":
        rel = mirror(rel)
    seq = "YXY" if joint == "shoulder" else "ZXY"
    ref = Rotation.from_quat(rel, scalar_first=True).as_euler(seq)
    if joint == "shoulder":  # ISB's branch: elevation = −(floating-axis angle) ≥ 0
        ref = np.column_stack([wrap(ref[:, 0] + np.pi), ref[:, 1], wrap(ref[:, 2] - np.pi)])
    ja = K.joint_angles(joint, p, d, side=side)
    far = ~ja.gimbal
    assert far.mean() > 0.9
    assert np.abs(wrap(ja.angles[far] - ref[far])).max() < 1e-9
    # Every row, flagged or not, rebuilds the joint rotation.
    back = K.segment_from_angles(joint, p, ja.angles, side=side)
    assert np.degrees(R.angle_between(back, d)).max() < 1e-6


def test_left_and_right_mean_the_same_motion():
    """A mirrored motion gives the same angles on the left as on the right."""
    a = np.radians([[60.0, 70.0, 20.0]])
    right = K.segment_from_angles("shoulder", [1, 0, 0, 0], a, side="right")
    left = K.segment_from_angles("shoulder", [1, 0, 0, 0], a, side="left")
    # The left elbow is the right one reflected in the sagittal plane (z → −z).
    pr = R.rotate(right, [0.0, -1.0, 0.0])
    pl = R.rotate(left, [0.0, -1.0, 0.0])
    assert np.allclose(pl, pr * [1, 1, -1], atol=1e-15)
    assert np.allclose(K.joint_angles("shoulder", [1, 0, 0, 0], left, side="left").angles, a, atol=1e-12)


def test_gimbal_flag_and_rest_convention():
    ua = K.segment_from_angles("shoulder", [1, 0, 0, 0], np.radians([[30.0, 0.0, 20.0], [30.0, 3.0, 20.0]]))
    ja = K.joint_angles("shoulder", [1, 0, 0, 0], ua)
    assert ja.gimbal.tolist() == [True, True]
    assert ja.angles[0, 0] == 0.0 and abs(ja.angles[0, 2] - np.radians(50.0)) < 1e-12
    assert not K.joint_angles("shoulder", [1, 0, 0, 0], ua, gimbal_tol=np.radians(1.0)).gimbal[1]


def numpy_forward(model, trunk, ua, fa, hd):
    def down(q, length):
        return Rotation.from_quat(q, scalar_first=True).apply([0.0, -length, 0.0])

    e = down(ua, model.upper_arm)
    w = e + down(fa, model.forearm)
    h = w + down(hd, model.hand)
    t = Rotation.from_quat(trunk, scalar_first=True).inv()
    s = model.shoulder_position
    return e, w, h, s + t.apply(e), s + t.apply(w), s + t.apply(h)


@pytest.mark.parametrize("side", ["right", "left"])
def test_forward_kinematics_matches_numpy(side):
    m = K.ArmModel(side=side, upper_arm=0.31, forearm=0.27, hand=0.09)
    q = [random_quats(500)[np.roll(np.arange(500), k)] for k in range(4)]
    p = K.forward_kinematics(m, *q)
    ref = numpy_forward(m, *q)
    got = (p.elbow, p.wrist, p.hand, p.elbow_trunk, p.wrist_trunk, p.hand_trunk)
    for a, b in zip(got, ref, strict=True):
        assert np.abs(a - b).max() < 1e-14


def test_planar_is_the_seed_formula():
    m = K.ArmModel(hand=0.08)
    t1, t2, t3 = RNG.uniform(-2, 2, (3, 100))
    e, w, h = K.planar_kinematics(m, t1, t2, t3)
    ex = m.upper_arm * np.column_stack([np.sin(t1), -np.cos(t1)])
    wx = ex + m.forearm * np.column_stack([np.sin(t1 + t2), -np.cos(t1 + t2)])
    hx = wx + m.hand * np.column_stack([np.sin(t1 + t2 + t3), -np.cos(t1 + t2 + t3)])
    assert np.abs(e - ex).max() < 1e-15 and np.abs(w - wx).max() < 1e-15 and np.abs(h - hx).max() < 1e-15


@pytest.mark.parametrize("task", ["reach", "nine_hole_peg", "elbow_flexion", "pronation"])
@pytest.mark.parametrize("side", ["right", "left"])
def test_noise_free_simulation_is_exact(task, side):
    """True sensor orientations + static calibration (mountings 30° off) → the true angles to
    1e-9 rad away from gimbal lock and the true positions to 1e-12 m."""
    sim = K.simulate_arm(
        task,
        model=K.ArmModel(side=side),
        mount_error=np.radians(30),
        trunk_sway=0.1,
        heading=0.4,
        errors=ImuErrors.ideal(),
        seed=5,
    )
    q = {k: r.quat for k, r in sim.recordings.items()}
    cal = K.calibrate_static(q, sim.still, forward=[np.cos(0.4), np.sin(0.4), 0.0], side=side)
    for k, m in cal.mounts.items():
        assert np.degrees(R.angle_between(m, sim.mounts[k])) < 1e-9
    kin = K.arm_kinematics(cal.segments(q), sim.model)
    for j in ("shoulder", "elbow", "wrist"):
        ja = getattr(kin, j)
        ok = ~ja.gimbal
        assert ok.sum() > 0.5 * len(ok) or j != "elbow"
        assert np.abs(wrap(ja.angles[ok] - sim.angles[j][ok])).max() < 1e-9, j
    for name in ("elbow", "wrist", "hand"):
        rel = sim.joints[name] - sim.joints["shoulder"]
        assert np.abs(getattr(kin.positions, name) - rel).max() < 1e-12


def pipeline(task, seed):
    sim = K.simulate_arm(task, mount_error=np.radians(30), trunk_sway=0.1, heading=0.7, seed=seed)
    rec = sim.recordings
    res = imuflow.run_many(imuflow.OfflineEstimator(), list(rec.values()))
    q = dict(zip(rec, [r.quat for r in res], strict=True))
    cal = K.calibrate_static(q, sim.still, forward=[np.cos(0.7), np.sin(0.7), 0.0])
    flex = K.simulate_arm("elbow_flexion", mount_error=np.radians(30), heading=0.7, seed=seed)
    cal = K.calibrate_functional(cal, flex.recordings, flex.still)
    return sim, flex, cal, K.arm_kinematics(cal.segments(q), sim.model)


def test_mems_simulation_accuracy():
    """Mountings ±30° off, MEMS errors, the offline complementary filter: the elbow axis within
    2°, functional mountings within 2.5°, elbow and hand close to the truth."""
    sim, _flex, cal, kin = pipeline("reach", 3)
    for seg, axis in (("upper_arm", [0, 0, 1.0]), ("forearm", [-1.0, 0, 0])):
        true = R.rotate(R.conjugate(sim.mounts[seg]), axis)
        j = cal.hinge.j1 if seg == "upper_arm" else cal.hinge.j2
        assert np.degrees(np.arccos(min(1.0, abs(float(true @ j))))) < 2.0
        assert np.degrees(R.angle_between(cal.mounts[seg], sim.mounts[seg])) < 2.5
    ok = ~kin.elbow.gimbal
    rmse = np.degrees(np.sqrt(np.mean(wrap(kin.elbow.angles[ok] - sim.angles["elbow"][ok]) ** 2, axis=0)))
    assert rmse[0] < 3.0 and rmse[2] < 5.0, rmse
    truth = K.forward_kinematics(sim.model, *(sim.segments[k] for k in K.SEGMENTS))
    e = np.linalg.norm(kin.positions.hand_trunk - truth.hand_trunk, axis=1)
    assert np.sqrt(np.mean(e**2)) < 0.030


def test_relative_heading_recovers_a_6d_offset():
    sim = K.simulate_arm("reach", mount_error=np.radians(30), seed=4, errors=ImuErrors.ideal())
    q = {k: r.quat for k, r in sim.recordings.items()}
    cal = K.calibrate_static(q, sim.still, forward=[1.0, 0.0, 0.0])
    off = np.array([np.cos(0.5), 0.0, 0.0, np.sin(-0.5)])  # the forearm's reference turned by −1 rad
    h = K.relative_heading(q["upper_arm"], R.multiply(off, q["forearm"]), cal)
    assert abs(h.delta - 1.0) < 1e-6 and h.excitation > 0.1
    assert np.degrees(R.angle_between(h.apply(R.multiply(off, q["forearm"])), q["forearm"])).max() < 1e-6


def test_relative_heading_fits_the_carrying_angle_when_not_given():
    # A 2-DoF elbow with a 12° carrying angle: R = Rz(flexion)·Rx(c)·Ry(pronation).
    t = np.linspace(0.0, 20.0, 2001)
    ua = R.from_euler("ZXY", np.c_[0.8 * np.sin(0.3 * t), 0.5 * np.sin(0.2 * t), 0.6 * np.cos(0.25 * t)])
    c = np.radians(12.0)
    rel = R.from_euler("ZXY", np.c_[1.0 + 0.9 * np.sin(0.7 * t), np.full_like(t, c), 1.2 * np.sin(0.45 * t)])
    off = np.array([np.cos(0.35), 0.0, 0.0, np.sin(0.35)])  # the forearm's reference turned by 0.7 rad
    fa = R.multiply(off, R.multiply(ua, rel))
    ident = np.array([1.0, 0.0, 0.0, 0.0])
    cal = K.Calibration({"upper_arm": ident, "forearm": ident}, {}, np.array([1.0, 0.0, 0.0]))
    fitted = K.relative_heading(ua, fa, cal, carrying_angle=None)
    assert abs(fitted.delta + 0.7) < 1e-6 and abs(fitted.cos_angle - np.sin(c)) < 1e-6
    given = K.relative_heading(ua, fa, cal, carrying_angle=c)
    assert abs(given.delta + 0.7) < 1e-6
    assert abs(K.relative_heading(ua, fa, cal).delta + 0.7) > 1e-3  # 0° assumed: biased


def _heading(q):
    """Heading (rad) of each row's rotation, as the turn about z of its x axis."""
    x = R.rotate(q, [1.0, 0.0, 0.0])
    return np.arctan2(x[:, 1], x[:, 0])


def test_align_elbow_heading_splits_the_relative_heading():
    sim = K.simulate_arm("reach", mount_error=np.radians(30), seed=4, errors=ImuErrors.ideal())
    q = {k: r.quat for k, r in sim.recordings.items()}
    cal = K.calibrate_static(q, sim.still, forward=[1.0, 0.0, 0.0])
    rz = lambda a: np.array([np.cos(a / 2), 0.0, 0.0, np.sin(a / 2)])  # noqa: E731
    off = dict(q, upper_arm=R.multiply(rz(0.3), q["upper_arm"]), forearm=R.multiply(rz(-0.2), q["forearm"]))
    aligned, h = K.align_elbow_heading(off, cal)
    assert abs(h.delta - 0.5) < 1e-6
    # Both sensors end at the mean of their offsets, 0.05 rad; the others are untouched.
    for k in ("upper_arm", "forearm"):
        assert np.degrees(R.angle_between(aligned[k], R.multiply(rz(0.05), q[k]))).max() < 1e-6
    assert aligned["hand"] is off["hand"] or np.array_equal(aligned["hand"], off["hand"])
    e = K.arm_kinematics(cal.segments(aligned), sim.model).elbow.angles - sim.angles["elbow"]
    assert np.abs(e).max() < 1e-6
    # The calibration's own heading corrections are taken into account, not undone.
    # (1.7 rad, beyond warn_delta: a warning says the calibration may not fit.)
    cal.headings = {"forearm": -1.2}
    with pytest.warns(imuflow.errors.ImuflowWarning, match="heading correction of 97.4°"):
        _, h2 = K.align_elbow_heading(off, cal)
    assert abs(h2.delta - 1.7) < 1e-6
    with pytest.raises(ImuflowError, match="forearm"):
        K.align_elbow_heading({"upper_arm": q["upper_arm"]}, cal)


def test_align_elbow_heading_removes_the_filters_relative_heading_error():
    # 9D filters on MEMS data: each sensor's heading has an error of its own; the elbow sees
    # their difference, which the alignment should remove (to the constraint's accuracy).
    sim = K.simulate_arm("nine_hole_peg", mount_error=np.radians(30), trunk_sway=0.1, seed=6)
    res = imuflow.run_many(imuflow.OfflineEstimator(), list(sim.recordings.values()))
    q = dict(zip(sim.recordings, [r.quat for r in res], strict=True))
    flex = K.simulate_arm("elbow_flexion", mount_error=np.radians(30), seed=6)
    static = K.calibrate_static(q, sim.still, forward=[1.0, 0.0, 0.0])
    cal = K.calibrate_functional(static, flex.recordings, flex.still)
    aligned, h = K.align_elbow_heading(q, cal)

    def relative_error(qq):
        e = [
            _heading(R.multiply(qq[k], R.conjugate(sim.recordings[k].quat))) for k in ("upper_arm", "forearm")
        ]
        return np.degrees(np.abs(np.angle(np.mean(np.exp(1j * (e[1] - e[0]))))))

    before, after = relative_error(q), relative_error(aligned)
    assert h.excitation > 0.1
    assert after < 1.5 and after < 0.5 * before, (before, after)


# --- bad input --------------------------------------------------------------------------------


def test_missing_rows_are_flagged_not_wrong():
    sim = K.simulate_arm("reach", repetitions=1, errors=ImuErrors.ideal())
    seg = dict(sim.segments)
    seg["forearm"] = seg["forearm"].copy()
    seg["forearm"][100:150] = np.nan
    kin = K.arm_kinematics(seg, sim.model)
    assert kin.elbow.missing[100:150].all() and not kin.elbow.missing[:100].any()
    assert np.isnan(kin.positions.hand[100:150]).all() and np.isfinite(kin.positions.hand[:100]).all()
    assert not kin.shoulder.missing.any()


def test_segments_of_different_lengths_are_refused():
    sim = K.simulate_arm("reach", repetitions=1, errors=ImuErrors.ideal())
    seg = dict(sim.segments)
    seg["forearm"] = seg["forearm"][:-5]
    with pytest.raises(ShapeError, match="same samples"):
        K.arm_kinematics(seg, sim.model)
    with pytest.raises(ImuflowError, match="upper_arm"):
        K.arm_kinematics({"forearm": seg["forearm"]})


def test_sensors_at_different_rates_or_lengths_are_refused():
    sim = K.simulate_arm("reach", repetitions=1, errors=ImuErrors.ideal())
    rec = dict(sim.recordings)
    fa = rec["forearm"]
    rec["forearm"] = imuflow.recording.Recording(gyr=fa.gyr[::2], acc=fa.acc[::2], rate=50.0)
    with pytest.raises(ImuflowError, match="one sampling rate"):
        K.orientations(rec)
    rec["forearm"] = imuflow.recording.Recording(gyr=fa.gyr[:-3], acc=fa.acc[:-3], rate=100.0)
    with pytest.raises(ShapeError, match="same samples"):
        K.still_window(rec)


def test_calibration_pose_must_be_still():
    sim = K.simulate_arm("reach", repetitions=1, errors=ImuErrors.ideal())
    q = {k: r.quat for k, r in sim.recordings.items()}
    with pytest.raises(ImuflowError, match="not still"):
        K.calibrate_static(q, slice(200, 500), forward=[1.0, 0.0, 0.0])
    with pytest.raises(ImuflowError, match="forward"):
        K.calibrate_static(q, sim.still)


def test_unobservable_hinge_is_refused():
    # Elbow flexion with the upper arm still: its axis cannot be found from its gyroscope.
    t = np.arange(2000) / 100.0
    g2 = np.column_stack([np.zeros_like(t), np.zeros_like(t), 2.0 * np.sin(t)])
    g1 = np.zeros_like(g2) + 1e-3
    with pytest.raises(ImuflowError, match="unobservable"):
        K.hinge_axis(g1, g2)


def test_functional_calibration_needs_a_hanging_pose():
    sim = K.simulate_arm("elbow_flexion", repetitions=1, errors=ImuErrors.ideal())
    q = {k: r.quat for k, r in sim.recordings.items()}
    cal = K.calibrate_static(q, sim.still, pose="t", forward=[1.0, 0.0, 0.0])
    with pytest.raises(ImuflowError, match="vertical"):
        K.calibrate_functional(cal, sim.recordings, sim.still)


# --- metrics against the reference code of their papers -----------------------------------------


def sparc_reference(movement, fs, padlevel=4, fc=10.0, amp_th=0.05):
    """Balasubramanian et al. 2015, their published Python (github.com/siva82kb/SPARC)."""
    nfft = int(pow(2, np.ceil(np.log2(len(movement))) + padlevel))
    f = np.arange(0, fs, fs / nfft)
    mf = abs(np.fft.fft(movement, nfft))
    mf = mf / max(mf)
    fc_inx = ((f <= fc) * 1).nonzero()
    f_sel = f[fc_inx]
    mf_sel = mf[fc_inx]
    inx = ((mf_sel >= amp_th) * 1).nonzero()[0]
    fc_inx = range(inx[0], inx[-1] + 1)
    f_sel = f_sel[fc_inx]
    mf_sel = mf_sel[fc_inx]
    return -sum(np.sqrt(pow(np.diff(f_sel) / (f_sel[-1] - f_sel[0]), 2) + pow(np.diff(mf_sel), 2)))


def ldlj_reference(movement, fs):
    """The same repository's log dimensionless jerk of a speed profile."""
    dt = 1.0 / fs
    peak = max(abs(movement))
    dur = len(movement) * dt
    jerk = np.diff(movement, 2) / pow(dt, 2)
    return -np.log(abs(-pow(dur, 3) / pow(peak, 2) * sum(pow(jerk, 2)) * dt))


@pytest.mark.parametrize("n", [50, 101, 333, 1000])
def test_sparc_and_ldlj_match_reference(n):
    t = np.linspace(0, 1, n)
    for v in (30 * t**2 * (1 - t) ** 2, np.abs(np.sin(3 * np.pi * t)) + 0.2 * t):
        assert abs(K.sparc(v, 100.0) - sparc_reference(v, 100.0)) < 1e-9
        assert abs(K.ldlj(v, 100.0) - ldlj_reference(v, 100.0)) < 1e-9


def test_task_metrics_of_a_reach():
    sim = K.simulate_arm("reach", repetitions=2, errors=ImuErrors.ideal())
    kin = K.arm_kinematics(sim.segments, sim.model)
    hand = kin.positions.hand
    dist = np.linalg.norm(hand, axis=1)
    m = K.task_metrics(kin, sim.rate, signal=-dist, prominence=0.1)
    assert len(m.repetitions) == 7  # six reaches and back, plus the return to the N-pose
    assert np.all(m.sparc < 0) and np.all(m.ldlj < 0)
    el = m.rom["elbow"].range[:, 0]
    assert np.degrees(el[1:6]).round().tolist() == [85.0] * 5  # 100° → 15° → 100°
    assert abs(K.path_length(hand) - np.linalg.norm(np.diff(hand, axis=0), axis=1).sum()) < 1e-12


def test_repetitions_of_elbow_flexion():
    sim = K.simulate_arm("elbow_flexion", repetitions=3, errors=ImuErrors.ideal())
    reps = K.repetitions(sim.angles["elbow"][:, 0], prominence=np.radians(30))
    assert len(reps) == 6  # two flexions per pattern


# --- real data --------------------------------------------------------------------------------

FULLBODY = Path(os.environ.get("IMUFLOW_FULLBODY", Path(__file__).parents[1] / "../shared/data/fullbody"))
MAT = FULLBODY / "full_body_example_data.mat"

# qmt's hand-tuned sensor-to-segment quaternions (../shared/data/fullbody/README.md)
QMT = {
    "right": {
        "upper_arm": [0.43, 0.467, 0.617, -0.465],
        "forearm": [0.542, 0.455, 0.455, -0.542],
        "hand": [0.46, 0.478, 0.622, -0.416],
    },
    "left": {
        "upper_arm": [0.488, 0.354, 0.449, -0.66],
        "forearm": [0.482, 0.517, 0.517, -0.482],
        "hand": [0.5, 0.5, 0.5, -0.5],
    },
}


def fullbody_recordings(side):
    scipy_io = pytest.importorskip("scipy.io")
    if not MAT.exists():
        pytest.skip(f"full-body recording not found at {MAT} (set IMUFLOW_FULLBODY)")
    d = scipy_io.loadmat(MAT, squeeze_me=True, struct_as_record=False)
    names = {
        "trunk": "upper_back",
        "upper_arm": f"upper_arm_{side}",
        "forearm": f"forearm_{side}",
        "hand": f"hand_{side}",
    }
    return {
        k: imuflow.recording.Recording(gyr=d[v].gyr, acc=d[v].acc, rate=100.0, name=v)
        for k, v in names.items()
    }


@pytest.mark.parametrize("side", ["right", "left"])
def test_fullbody_pipeline_runs_with_plausible_ranges(side):
    rec = fullbody_recordings(side)
    res = imuflow.run_many(imuflow.OfflineEstimator(), list(rec.values()))
    q = dict(zip(rec, [r.quat for r in res], strict=True))
    still = K.still_window(rec, 1.0)
    # The trunk sensor's x axis points up, its z axis backwards (qmt's upper_back mounting).
    cal = K.calibrate_static(q, still, side=side, trunk_axis=[0.0, 0.0, -1.0], max_spread=np.radians(3.0))
    kin = K.arm_kinematics(cal.segments(q), K.ArmModel(side=side))
    flex = np.degrees(np.nanpercentile(kin.elbow["flexion"], [1, 99]))
    elev = np.degrees(np.nanpercentile(kin.shoulder["elevation"], [1, 99]))
    assert -35 < flex[0] and flex[1] < 160 and flex[1] - flex[0] > 60, flex  # elbow flexion
    assert elev[1] < 150 and elev[1] - elev[0] > 30, elev  # shoulder elevation
    assert np.isfinite(kin.positions.hand_trunk).all()
    assert np.linalg.norm(kin.positions.hand, axis=1).max() <= 0.65 + 1e-9
    # qmt's hand-tuned q_segment2sensor maps segment to sensor coordinates, segment y up: our
    # mounting's counterpart is its conjugate. The segments' long axes agree (the heading about
    # them is where a 6D estimate and qmt's separate heading offsets differ).
    for seg in ("upper_arm", "forearm", "hand"):
        mq = R.conjugate(R.normalize(np.array(QMT[side][seg])))
        ya = R.rotate(R.conjugate(cal.mounts[seg]), [0.0, 1.0, 0.0])
        yb = R.rotate(R.conjugate(mq), [0.0, 1.0, 0.0])
        assert np.degrees(np.arccos(np.clip(ya @ yb, -1, 1))) < 25.0, seg


@pytest.mark.parametrize("name", ["model", "angles", "calibration", "metrics", "simulation"])
def test_docstring_examples_of_the_package_modules(name):
    import doctest
    import importlib

    module = importlib.import_module(f"imuflow.kinematics.{name}")
    flags = doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS
    result = doctest.testmod(module, optionflags=flags, extraglobs={"np": np})
    assert result.attempted > 0 and result.failed == 0, (name, result)


def test_calibrate_falls_back_to_static_with_a_warning_when_the_elbow_does_not_move():
    sim = K.simulate_arm("reach", repetitions=1, errors=ImuErrors.ideal(), seed=2)
    w = sim.still  # only the still N-pose
    still = {
        k: imuflow.recording.Recording(gyr=r.gyr[w], acc=r.acc[w], rate=sim.rate, name=k)
        for k, r in sim.recordings.items()
    }
    q = {k: r.quat[w] for k, r in sim.recordings.items()}
    with pytest.warns(imuflow.errors.ImuflowWarning, match="static calibration only"):
        cal = K.calibrate(still, q, side="right", forward=[1.0, 0.0, 0.0])
    assert cal.method == "static" and cal.notes


def test_calibrate_one_source_for_the_side():
    sim = K.simulate_arm("reach", repetitions=1, errors=ImuErrors.ideal(), seed=2)
    q = {k: r.quat for k, r in sim.recordings.items()}
    with pytest.raises(ImuflowError, match=r"model\.side"):
        K.calibrate(sim.recordings, q, side="left", model=K.ArmModel(side="right"), forward=[1.0, 0.0, 0.0])


@pytest.mark.parametrize("side", ["right", "left"])
def test_fullbody_functional_elbow_axis_reduces_the_hyperextension(side):
    rec = fullbody_recordings(side)
    q = K.orientations(rec)
    still = K.still_window(rec, 1.0)
    static = K.calibrate_static(q, still, side=side, trunk_axis=[0.0, 0.0, -1.0], max_spread=np.radians(3.0))
    cal = K.calibrate(rec, q, side=side, trunk_axis=[0.0, 0.0, -1.0])
    assert cal.method == "static+functional", cal.notes
    model = K.ArmModel(side=side)
    p1 = [
        np.degrees(np.nanpercentile(K.arm_kinematics(c.segments(q), model).elbow["flexion"], 1))
        for c in (static, cal)
    ]
    # Measured: static −22° / −25°, functional −13° / −14° (issue 26's target −10° is not met yet).
    assert p1[1] > p1[0] + 5.0 and p1[1] > -16.0, p1


def _six_d(sim):
    """The simulated recordings without their magnetometers: 6D orientations, each filter with
    its own heading."""
    return {
        k: imuflow.recording.Recording(gyr=r.gyr, acc=r.acc, rate=r.nominal_rate, name=k)
        for k, r in sim.recordings.items()
    }


@pytest.mark.parametrize("seed", [1, 3])
def test_calibrate_recovers_the_elbow_from_6d_orientations(seed):
    # 30° mounting errors, MEMS errors, trunk sway; no magnetometer, so the static pose alone
    # turns each sensor's arbitrary heading into a wrong mounting (elbow errors of 45–117°).
    sim = K.simulate_arm("reach", mount_error=np.radians(30), trunk_sway=0.1, heading=0.7, seed=seed)
    rec = _six_d(sim)
    q = K.orientations(rec)
    fwd = [np.cos(0.7), np.sin(0.7), 0.0]
    static = K.calibrate_static(q, sim.still, forward=fwd, max_spread=np.radians(3.0))
    cal = K.calibrate(rec, q, forward=fwd, window=sim.still)
    assert cal.method == "static+functional" and "elbow" in cal.axes
    truth_z = R.rotate(R.conjugate(sim.mounts["upper_arm"]), [0.0, 0.0, 1.0])
    assert np.degrees(np.arccos(cal.axes["elbow"].axis @ truth_z)) < 2.0  # measured 1.1–1.2°
    rmse = []
    for c in (static, cal):
        kin = K.arm_kinematics(c.segments(q), sim.model)
        ok = ~kin.elbow.gimbal
        err = np.degrees(wrap(kin.elbow.angles[ok] - sim.angles["elbow"][ok]))
        rmse.append(np.sqrt(np.mean(err**2, axis=0)))
    assert rmse[0][0] > 30.0  # static: 117° / 45° flexion RMSE
    assert np.all(rmse[1] < 4.0), rmse[1]  # measured ≤ 3.3°


@pytest.mark.parametrize(
    "angles", [[0.0, 180.0, 0.0], [30.0, 180.0, 20.0], [45.0, 180.0, -30.0], [0.0, 0.0, 40.0]]
)
def test_shoulder_at_exactly_0_or_180_elevation_rebuilds(angles):
    q = K.segment_from_angles("shoulder", [1.0, 0.0, 0.0, 0.0], angles, degrees=True)
    ja = K.joint_angles("shoulder", [1.0, 0.0, 0.0, 0.0], q)
    assert ja.gimbal[0]
    assert abs(ja.degrees()[0, 1] - angles[1]) < 1e-9  # 180° reads +180°, not −180°
    back = K.segment_from_angles("shoulder", [1.0, 0.0, 0.0, 0.0], ja.angles)
    assert R.angle_between(q, back)[0] < 1e-12


def test_orientations_accept_a_list_of_named_recordings():
    sim = K.simulate_arm("reach", repetitions=1, rate=50.0, rest=1.0, seed=4)
    recs = [
        imuflow.recording.Recording(gyr=r.gyr, acc=r.acc, rate=r.nominal_rate, name=k)
        for k, r in sim.recordings.items()
    ]
    as_list = K.orientations(recs)
    as_map = K.orientations({r.name: r for r in recs})
    assert sorted(as_list) == sorted(K.SEGMENTS)
    assert all(np.array_equal(as_list[k], as_map[k]) for k in as_map)
    with pytest.raises(imuflow.errors.DTypeError, match="recordings"):
        K.orientations([recs[0].gyr])


def test_calibrate_static_takes_the_side_from_the_model():
    model = K.ArmModel(side="left")
    sim = K.simulate_arm("pronation", model=model, repetitions=1, errors=ImuErrors.ideal(), seed=5)
    q = {k: r.quat for k, r in sim.recordings.items()}
    cal = K.calibrate_static(q, sim.still, forward=[1.0, 0.0, 0.0], model=model)
    kin = K.arm_kinematics(cal.segments(q), model)
    assert np.abs(wrap(kin.elbow.angles - sim.angles["elbow"])).max() < 1e-6  # pronation right, not 180° off
    with pytest.raises(ImuflowError, match=r"model\.side"):
        K.calibrate_static(q, sim.still, forward=[1.0, 0.0, 0.0], model=model, side="right")


def test_a_missing_forearm_row_keeps_the_elbow_and_no_hand_segment_puts_the_hand_at_the_wrist():
    sim = K.simulate_arm("reach", repetitions=1, errors=ImuErrors.ideal(), seed=6)
    seg = {k: sim.segments[k].copy() for k in ("trunk", "upper_arm", "forearm")}
    seg["forearm"][10] = np.nan
    kin = K.arm_kinematics(seg, sim.model)
    p = kin.positions
    assert np.isfinite(p.elbow[10]).all() and np.isfinite(p.elbow_trunk[10]).all()
    assert np.isnan(p.wrist[10]).all() and np.isnan(p.hand_trunk[10]).all()
    assert kin.elbow.missing[10] and not kin.shoulder.missing[10]
    ok = np.arange(len(p.hand)) != 10
    assert np.array_equal(p.hand[ok], p.wrist[ok])  # no hand segment: the hand is the wrist
    seg["trunk"][20] = np.nan
    p = K.arm_kinematics(seg, sim.model).positions
    assert np.isfinite(p.wrist[20]).all() and np.isnan(p.wrist_trunk[20]).all()


def test_without_a_trunk_sensor_the_trunk_is_upright_and_the_n_pose_reads_elevation_0():
    sim = K.simulate_arm("reach", repetitions=1, heading=0.7, errors=ImuErrors.ideal(), seed=7)
    q = {k: r.quat for k, r in sim.recordings.items() if k != "trunk"}
    cal = K.calibrate_static(q, sim.still, forward=[np.cos(0.7), np.sin(0.7), 0.0])
    seg = cal.segments(q)
    assert seg["trunk"].shape == (4,)
    kin = K.arm_kinematics(seg, sim.model)
    assert np.abs(kin.shoulder["elevation"][sim.still]).max() < 1e-9
    # The calibration's facing direction: the shoulder angles agree with the truth (no trunk sway).
    err = wrap(kin.shoulder.angles - sim.angles["shoulder"])[~kin.shoulder.gimbal]
    assert np.abs(err).max() < 1e-6


def test_calibrate_refuses_recordings_of_different_rates_and_warns_without_a_forearm():
    sim = K.simulate_arm("reach", repetitions=1, errors=ImuErrors.ideal(), seed=8)
    q = {k: r.quat for k, r in sim.recordings.items()}
    rec = dict(sim.recordings)
    r = rec["forearm"]
    rec["forearm"] = imuflow.recording.Recording(
        gyr=r.gyr, acc=r.acc, rate=2 * r.nominal_rate, name="forearm"
    )
    with pytest.raises(ImuflowError, match="resample"):
        K.calibrate(rec, q, forward=[1.0, 0.0, 0.0])
    q.pop("forearm")
    rec.pop("forearm")
    with pytest.warns(imuflow.errors.ImuflowWarning, match="no upper arm and forearm"):
        cal = K.calibrate(rec, q, forward=[1.0, 0.0, 0.0], window=sim.still)
    assert cal.method == "static" and "forearm" not in cal.mounts


def _hinge_chain(n_segments, seed, errors):
    """A chain of ``n_segments`` rigid segments linked by hinges (each about its proximal
    segment's z), the base swinging freely; one sensor per segment, mounted at random, each
    simulated with ``errors``. Returns the recordings, the true hinge angles and mountings."""
    from imuflow import simulate as S

    rng = np.random.default_rng(seed)
    rate, t = 100.0, np.arange(0, 40.0, 0.01)
    base = R.multiply(
        R.from_axis_angle([0.0, 0.0, 1.0], 0.6 * np.sin(0.21 * t)),
        R.from_axis_angle([1.0, 0.3, 0.0] / np.linalg.norm([1.0, 0.3, 0.0]), 0.7 * np.sin(0.33 * t + 1.0)),
    )
    angles, segs = [], [base]
    for _ in range(n_segments - 1):
        f = rng.uniform(0.3, 0.9)
        th = rng.uniform(0.5, 1.0) * np.sin(f * t + rng.uniform(0, 6)) + rng.uniform(-0.5, 0.5)
        angles.append(th)
        segs.append(R.multiply(segs[-1], R.from_axis_angle([0.0, 0.0, 1.0], th)))
    mounts = R.from_rotvec(rng.uniform(-1.0, 1.0, size=(n_segments, 3)))
    recs = []
    for k, s in enumerate(segs):
        q = R.multiply(s, mounts[k])
        pos = np.zeros((len(t), 3))
        recs.append(S.simulate(S.Motion(q, pos, rate, name=f"s{k}"), errors, seed=seed * 10 + k))
    return recs, angles, mounts


@pytest.mark.parametrize("n_segments", [3, 4, 5])
def test_hinge_angles_of_a_chain_from_6d_orientations(n_segments):
    # MEMS errors, 6D offline orientations (each sensor its own drifting heading), the hinge
    # axes known in the sensor frames (the mountings); the heading from the hinge constraint.
    recs, angles, mounts = _hinge_chain(n_segments, seed=n_segments, errors=None)
    six = [imuflow.recording.Recording(gyr=r.gyr, acc=r.acc, rate=r.nominal_rate) for r in recs]
    q = [r.quat for r in imuflow.run_many(imuflow.OfflineEstimator(), six)]
    for k, truth in enumerate(angles):
        j1 = R.rotate(R.conjugate(mounts[k]), [0.0, 0.0, 1.0])
        j2 = R.rotate(R.conjugate(mounts[k + 1]), [0.0, 0.0, -1.0])  # the sign is found
        rmse = []
        for window in (None, 1000):  # one heading; one per ±10 s
            h = K.hinge_angle(q[k], q[k + 1], j1, j2, heading_window=window)
            assert h.flipped
            rmse.append(np.sqrt(np.mean(np.degrees(wrap(h.angle - (truth - truth[0]))) ** 2)))
        # Measured (seeds 3, 4, 5): one heading 1.3–11.9°, windowed 0.4–5.2°.
        assert rmse[0] < 12.5 and rmse[1] < 6.0, (k, rmse)


def test_repeated_large_calls_reuse_the_output_buffer_and_stay_exact() -> None:
    """The binding keeps one freed large buffer for the next result of the same size
    (``alloc.rs``): the second of two 10⁶-row forward kinematics faults in (almost) no fresh
    pages, and its values are those of the rows computed alone (nothing of the first result
    is left in the reused buffer)."""
    resource = pytest.importorskip("resource")
    rng = np.random.default_rng(5)
    m = 1_000_000
    model = K.ArmModel()

    def faults() -> int:
        return resource.getrusage(resource.RUSAGE_SELF).ru_minflt

    a = [rng.normal(size=(m, 4)) for _ in range(4)]
    b = [rng.normal(size=(m, 4)) for _ in range(4)]
    f0 = faults()
    first = K.forward_kinematics(model, *a)
    f1 = faults()
    del first
    second = K.forward_kinematics(model, *b)
    f2 = faults()
    rows = K.forward_kinematics(model, *(q[-1000:] for q in b))
    np.testing.assert_array_equal(second.hand_trunk[-1000:], rows.hand_trunk)
    np.testing.assert_array_equal(second.elbow[-1000:], rows.elbow)
    if f1 - f0 < 100:
        pytest.skip("the first call faulted in no fresh pages here: nothing to compare")
    assert f2 - f1 < (f1 - f0) / 4, (f1 - f0, f2 - f1)
