"""The generic joint API on simulated chains of 3–5 segments with known angles: hinge,
2-DoF and spherical joints from each sensor's own orientation (noise-free: exact; MEMS errors
and 6D orientations: the errors stated), with seeds not used to choose anything."""

from __future__ import annotations

import numpy as np
import pytest

import imuflow
from imuflow import kinematics as K
from imuflow import rotation as R
from imuflow.errors import ImuflowError

KINDS = ("hinge", "two_dof", "spherical")


def wrap(x):
    return (np.asarray(x) + np.pi) % (2 * np.pi) - np.pi


def _chain(n_segments, seed, errors, rate=40.0, duration=60.0):
    """A chain whose joints cycle hinge (about the proximal z), 2-DoF (z, then the distal y,
    10° carrying between them), spherical; the base swings freely; one sensor per segment at a
    random mounting, its reference with a random heading (as 6D filters have). Returns the
    recordings (``errors=None``: MEMS errors; ``"ideal"``: the true orientations only), each
    joint's kind and true angles (hinge: (N,), 2-DoF: (N, 2), spherical: the joint rotation
    (N, 4)) and the mountings."""
    from imuflow import simulate as S

    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, 1.0 / rate)
    base = R.multiply(
        R.from_axis_angle([0.0, 0.0, 1.0], 0.6 * np.sin(0.21 * t)),
        R.from_axis_angle(np.array([1.0, 0.3, 0.0]) / np.hypot(1.0, 0.3), 0.7 * np.sin(0.33 * t + 1.0)),
    )

    def wave():
        return rng.uniform(0.5, 1.0) * np.sin(rng.uniform(0.3, 0.9) * t + rng.uniform(0, 6)) + rng.uniform(
            -0.4, 0.4
        )

    segs, joints = [base], []
    for k in range(n_segments - 1):
        kind = KINDS[k % 3]
        if kind == "hinge":
            th = wave()
            rel = R.from_axis_angle([0.0, 0.0, 1.0], th)
        elif kind == "two_dof":
            th = np.c_[wave(), wave()]
            rel = R.multiply(
                R.multiply(
                    R.from_axis_angle([0.0, 0.0, 1.0], th[:, 0]), R.from_axis_angle([1.0, 0.0, 0.0], 0.17)
                ),
                R.from_axis_angle([0.0, 1.0, 0.0], th[:, 1]),
            )
        else:
            rel = R.from_rotvec(np.c_[0.5 * wave(), 0.5 * wave(), 0.5 * wave()])
            th = rel
        joints.append((kind, th))
        segs.append(R.multiply(segs[-1], rel))
    mounts = R.from_rotvec(rng.uniform(-1.0, 1.0, size=(n_segments, 3)))
    headings = rng.uniform(-np.pi, np.pi, n_segments)
    recs = []
    for k, s in enumerate(segs):
        q = R.multiply(s, mounts[k])
        if errors == "ideal":
            recs.append(R.multiply(R.from_axis_angle([0.0, 0.0, 1.0], headings[k]), q))
            continue
        m = S.Motion(q, np.zeros((len(t), 3)), rate, name=f"s{k}")
        recs.append(S.simulate(m, None, seed=seed * 10 + k))
    return recs, joints, mounts, headings


def _axes(kind, mounts, k):
    if kind == "hinge":
        return R.rotate(R.conjugate(mounts[k]), [0.0, 0.0, 1.0]), R.rotate(
            R.conjugate(mounts[k + 1]), [0.0, 0.0, 1.0]
        )
    return R.rotate(R.conjugate(mounts[k]), [0.0, 0.0, 1.0]), R.rotate(
        R.conjugate(mounts[k + 1]), [0.0, 1.0, 0.0]
    )


@pytest.mark.parametrize("n_segments", [3, 4, 5])
def test_noise_free_chains_are_exact(n_segments):
    q, joints, mounts, headings = _chain(n_segments, seed=100 + n_segments, errors="ideal", duration=20.0)
    for k, (kind, truth) in enumerate(joints):
        j1, j2 = _axes(kind, mounts, k)
        if kind == "hinge":
            a = K.hinge_angle(q[k], q[k + 1], j1, j2).angle
            assert np.abs(wrap(a - (truth - truth[0]))).max() < 1e-9
        elif kind == "two_dof":
            j = K.two_dof_angles(q[k], q[k + 1], j1, j2)
            assert np.abs(wrap(j.angles - (truth - truth[0]))).max() < 1e-9
            assert abs(j.cos_angle - np.sin(0.17)) < 1e-9 and np.abs(j.residual).max() < 1e-9
        else:
            d = headings[k] - headings[k + 1]  # the references' heading, known here
            got = K.spherical_angles(q[k], q[k + 1], delta=d, seq="quat")
            m = mounts[k]
            want = R.multiply(R.multiply(R.conjugate(m), R.multiply(truth, R.conjugate(truth[0]))), m)
            assert np.degrees(R.angle_between(got, want)).max() < 1e-7
            e = K.spherical_angles(q[k], q[k + 1], delta=d, seq="ZXY")
            assert np.allclose(R.angle_between(R.from_euler("ZXY", e), got), 0.0, atol=1e-9)
            assert np.allclose(
                R.angle_between(
                    R.from_rotvec(K.spherical_angles(q[k], q[k + 1], delta=d, seq="rotvec")), got
                ),
                0.0,
                atol=1e-9,
            )


@pytest.mark.parametrize("n_segments", [3, 4, 5])
def test_chains_from_6d_orientations_at_40_hz(n_segments):
    # MEMS errors, 40 Hz, 60 s, 6D OfflineEstimator per sensor (each its own heading), the
    # true axes in the sensor frames; the heading from each joint's constraint, one constant
    # (no rate) or per row over ±DEFAULT_HEADING_WINDOW s (given the rate).
    recs, joints, mounts, _ = _chain(n_segments, seed=200 + n_segments, errors=None)
    six = [imuflow.recording.Recording(gyr=r.gyr, acc=r.acc, rate=r.nominal_rate) for r in recs]
    q = [r.quat for r in imuflow.run_many(imuflow.OfflineEstimator(), six)]
    for k, (kind, truth) in enumerate(joints):
        j1, j2 = _axes(kind, mounts, k)
        rmse = []
        for rate in (None, 40.0):
            if kind == "hinge":
                a = K.hinge_angle(q[k], q[k + 1], j1, j2, rate=rate).angle
            elif kind == "two_dof":
                a = K.two_dof_angles(q[k], q[k + 1], j1, j2, rate=rate).angles
            else:
                break  # no constraint fixes a spherical joint's heading in 6D
            rmse.append(np.degrees(np.sqrt(np.mean(wrap(a - (truth - truth[0])) ** 2, axis=0))))
        if not rmse:
            continue
        print(n_segments, k, kind, "one heading", np.round(rmse[0], 2), "windowed", np.round(rmse[1], 2))
        # Measured (seeds 203–205), one heading: hinge 2.7–6.4°, 2-DoF 3.0–8.9° (about j1) and
        # 1.6–5.0° (j2); windowed: hinge 0.9–2.7°, 2-DoF 1.2–2.7° and 0.7–5.2°.
        assert np.all(rmse[0] < 10.0) and np.all(rmse[1] < 6.0), (n_segments, k, kind, rmse)
        if kind == "hinge":
            assert rmse[1] < 3.0, (n_segments, k, rmse)


def test_bad_input():
    q, _, mounts, _ = _chain(3, seed=1, errors="ideal", duration=5.0)
    j1, j2 = _axes("two_dof", mounts, 1)
    with pytest.raises(ImuflowError, match="cos_angle"):
        K.two_dof_angles(q[1], q[2], j1, j2, cos_angle=1.0)
    with pytest.raises(ImuflowError, match="zero"):
        K.two_dof_angles(q[1], q[2], j1, j2, zero=slice(5, 5))
    with pytest.raises(ImuflowError, match="q_distal"):
        K.spherical_angles(q[1], q[2][:-1])
    with pytest.raises(ImuflowError, match="delta"):
        K.spherical_angles(q[1], q[2], delta=float("nan"))
    # A missing row is missing in the output only.
    q2 = q[2].copy()
    q2[7] = np.nan
    j = K.two_dof_angles(q[1], q2, j1, j2)
    assert np.isnan(j.angles[7]).all() and np.isfinite(np.delete(j.angles, 7, axis=0)).all()
    s = K.spherical_angles(q[1], q2)
    assert np.isnan(s[7]).all() and np.isfinite(np.delete(s, 7, axis=0)).all()


def test_hinge_axis_checked_against_the_orientations():
    # The chain of benches/kinematics_joints.py's seed 1009 (40 Hz): its base swings little and
    # the gyroscope fit's lowest minimum has the proximal axis 86° wrong; the inclination
    # constraint of the 6D orientations picks the right minimum.
    recs, _, mounts, _ = _chain(3 + 1009 % 3, seed=1009, errors=None, rate=40.0, duration=120.0)
    six = [imuflow.recording.Recording(gyr=r.gyr, acc=r.acc, rate=r.nominal_rate) for r in recs]
    q = [r.quat for r in imuflow.run_many(imuflow.OfflineEstimator(), six)]
    j1, j2 = _axes("hinge", mounts, 0)
    err = []
    for qs in ({}, {"q1": q[0], "q2": q[1]}):
        h = K.hinge_axis(recs[0].gyr, recs[1].gyr, **qs)
        err.append(np.degrees(np.arccos(min(1.0, abs(float(h.j1 @ j1))))))
        assert np.degrees(np.arccos(min(1.0, abs(float(h.j2 @ j2))))) < 3.0
    assert err[0] > 45.0 and err[1] < 10.0, err
    with pytest.raises(ImuflowError, match="q1"):
        K.hinge_axis(recs[0].gyr, recs[1].gyr, q1=q[0])
    with pytest.raises(ImuflowError, match="q2"):
        K.hinge_axis(recs[0].gyr, recs[1].gyr, q1=q[0], q2=q[1][:-1])
