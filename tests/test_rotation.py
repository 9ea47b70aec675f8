"""imuflow.rotation against scipy's Rotation: every function, all 12 Euler sequences in both
conventions, random and near-singular inputs, with quaternions compared sign-invariantly."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import assume, example, given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.spatial.transform import Rotation as R

from imuflow import rotation as rot

SEQS = ["xyz", "xzy", "yxz", "yzx", "zxy", "zyx", "xyx", "xzx", "yxy", "yzy", "zxz", "zyz"]
ALL_SEQS = SEQS + [s.upper() for s in SEQS]
TOL = 1e-12

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)


@st.composite
def quats(draw, n=None):
    """Batches of unit quaternions, scalar first (both signs of w occur)."""
    n = draw(st.integers(1, 20)) if n is None else n
    q = draw(hnp.arrays(np.float64, (n, 4), elements=finite))
    norms = np.linalg.norm(q, axis=1)
    assume((norms > 1e-3).all())
    return q / norms[:, None]


vecs = hnp.arrays(np.float64, st.tuples(st.integers(1, 20), st.just(3)), elements=st.floats(-1e3, 1e3))
angles3 = st.floats(-np.pi, np.pi, allow_nan=False)


def scipy_of(q):
    return R.from_quat(np.roll(q, -1, axis=-1))


def assert_angles_close(a, b, tol):
    """Angles equal modulo 2π."""
    d = (np.asarray(a) - np.asarray(b) + np.pi) % (2 * np.pi) - np.pi
    assert np.abs(d).max(initial=0) <= tol, np.abs(d).max()


def assert_same_rotation(a, b, tol=TOL):
    """Quaternions equal up to sign, row by row."""
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    d = np.abs(np.sum(a * b, axis=1))
    np.testing.assert_allclose(d, 1.0, atol=tol)


@given(quats(), quats())
def test_multiply_matches_scipy_composition(p, q):
    n = min(len(p), len(q))
    p, q = p[:n], q[:n]
    ours = rot.multiply(p, q)
    ref = rot.from_scipy(scipy_of(p) * scipy_of(q))
    assert_same_rotation(ours, ref)


@given(quats(n=1), quats())
def test_multiply_broadcasts_one_against_many(p, q):
    ours = rot.multiply(p[0], q)
    assert ours.shape == q.shape
    np.testing.assert_allclose(ours, np.stack([rot.multiply(p[0], x) for x in q]), atol=0)


@given(quats())
def test_conjugate_inverse_normalize_canonical(q):
    scaled = q * 3.0
    np.testing.assert_allclose(
        rot.multiply(scaled, rot.inverse(scaled)), np.tile([1, 0, 0, 0], (len(q), 1)), atol=TOL
    )
    np.testing.assert_allclose(rot.normalize(scaled), q, atol=TOL)
    assert_same_rotation(rot.conjugate(q), rot.from_scipy(scipy_of(q).inv()))
    c = rot.canonical(-scaled)
    assert (c[:, 0] >= 0).all()
    assert_same_rotation(c, q)


@given(quats(), vecs)
def test_rotate_and_inverse_match_scipy_apply(q, v):
    n = min(len(q), len(v))
    q, v = q[:n], v[:n]
    scale = max(1.0, np.abs(v).max())
    np.testing.assert_allclose(rot.rotate(q, v), scipy_of(q).apply(v), atol=TOL * scale)
    np.testing.assert_allclose(
        rot.rotate(q, v, inverse=True), scipy_of(q).apply(v, inverse=True), atol=TOL * scale
    )
    np.testing.assert_allclose(rot.rotate(q, rot.rotate(q, v), inverse=True), v, atol=10 * TOL * scale)


@given(quats())
def test_matrix_round_trip_and_scipy(q):
    m = rot.to_matrix(q)
    np.testing.assert_allclose(m, scipy_of(q).as_matrix(), atol=TOL)
    assert_same_rotation(rot.from_matrix(m), q)
    assert (rot.from_matrix(m)[:, 0] >= 0).all()


@pytest.mark.parametrize("angle", [0.0, np.pi / 2, np.pi, np.pi - 1e-9, 1e-9])
@pytest.mark.parametrize("axis", [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [-1, 2, 0.5]])
def test_from_matrix_is_robust_at_every_angle(angle, axis):
    r = R.from_rotvec(np.array(axis, float) / np.linalg.norm(axis) * angle)
    assert_same_rotation(rot.from_matrix(r.as_matrix()), rot.from_scipy(r))


@pytest.mark.parametrize("seq", ALL_SEQS)
@given(a=hnp.arrays(np.float64, st.tuples(st.integers(1, 20), st.just(3)), elements=angles3))
def test_from_euler_matches_scipy(seq, a):
    assert_same_rotation(rot.from_euler(seq, a), rot.from_scipy(R.from_euler(seq, a)))


@pytest.mark.parametrize("seq", ALL_SEQS)
@given(q=quats())
def test_to_euler_matches_scipy(seq, q):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        ours = rot.to_euler(q, seq)
        ref = scipy_of(q).as_euler(seq)
    # Away from gimbal lock the angles are well conditioned and must agree to 1e-12 (mod 2π);
    # near it only the rotation is well defined, so compare through the rotation there.
    far = np.abs(np.sin(ours[:, 1] if seq[0].lower() == seq[2].lower() else np.cos(ours[:, 1]))) > 1e-3
    assert_angles_close(ours[far], ref[far], TOL)
    assert_same_rotation(rot.from_euler(seq, ours), q)


def _singular_middle(seq):
    return [0.0, np.pi] if seq[0].lower() == seq[2].lower() else [np.pi / 2, -np.pi / 2]


@pytest.mark.parametrize("seq", ALL_SEQS)
@given(
    a=hnp.arrays(np.float64, st.tuples(st.integers(1, 10), st.just(3)), elements=angles3),
    offset=st.sampled_from([0.0, 1e-9, -1e-9, 1e-6, -1e-6]),
    which=st.integers(0, 1),
)
def test_near_gimbal_lock_compared_through_the_rotation(seq, a, offset, which):
    a = a.copy()
    a[:, 1] = _singular_middle(seq)[which] + offset
    q = rot.from_euler(seq, a)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        back = rot.from_euler(seq, rot.to_euler(q, seq))
    assert_same_rotation(back, q, tol=1e-12)


@pytest.mark.parametrize("seq", ["ZYX", "zyx", "ZXZ", "xyx"])
def test_gimbal_lock_warns_once_and_zeroes_the_third_angle(seq):
    a = np.array([[0.3, _singular_middle(seq)[0], 0.2]] * 5)
    q = rot.from_euler(seq, a)
    with pytest.warns(UserWarning, match="Gimbal lock detected in 5 of 5") as record:
        out = rot.to_euler(q, seq)
    assert len(record) == 1
    np.testing.assert_array_equal(out[:, 2], 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rot.to_euler(q, seq, suppress_warnings=True)
        ref = scipy_of(q).as_euler(seq, suppress_warnings=True)
    assert_angles_close(out, ref, 1e-12)


def test_seed_fig5_stationary_at_90_degrees_pitch():
    """Seed Fig. 5: a sensor held at 90° pitch. Tiny noise moves yaw and roll wildly while the
    quaternion and matrix change by the size of the noise: only their difference is defined."""
    rng = np.random.default_rng(5)
    n = 200
    ypr = np.column_stack([np.full(n, 0.4), np.full(n, np.pi / 2), np.full(n, -0.3)])
    ypr += rng.normal(0, 1e-5, (n, 3))
    q = rot.from_euler("ZYX", ypr)
    out = rot.to_euler(q, "ZYX", suppress_warnings=True)
    # Yaw and roll separately swing by far more than the 1e-5 rad perturbation ...
    assert np.ptp(out[:, 0]) > 1e-2 or np.ptp(out[:, 2]) > 1e-2
    # ... while yaw − roll (the defined combination at +90°) stays within the perturbation,
    assert_angles_close(out[:, 0] - out[:, 2], 0.7, 1e-3)
    # the matrix is continuous (neighbouring samples differ by the noise only),
    m = rot.to_matrix(q)
    assert np.abs(np.diff(m, axis=0)).max() < 1e-3
    # and every representation returns the same rotation.
    assert_same_rotation(rot.from_euler("ZYX", out), q)
    assert_same_rotation(rot.from_matrix(m), q)


def test_seed_eq9_rgs_is_intrinsic_zyx():
    psi, theta, phi = 0.7, -0.4, 1.1
    m = rot.to_matrix(rot.from_euler("ZYX", [psi, theta, phi]))
    np.testing.assert_allclose(m, rot.rz(psi) @ rot.ry(theta) @ rot.rx(phi), atol=TOL)
    np.testing.assert_allclose(rot.rx(phi), R.from_euler("x", phi).as_matrix().reshape(3, 3), atol=TOL)
    np.testing.assert_allclose(rot.ry(theta), R.from_euler("y", theta).as_matrix().reshape(3, 3), atol=TOL)
    np.testing.assert_allclose(rot.rz(psi), R.from_euler("z", psi).as_matrix().reshape(3, 3), atol=TOL)
    np.testing.assert_allclose(rot.rot2d([theta])[0], rot.rz(theta)[:2, :2], atol=TOL)


@given(vecs)
def test_rotvec_matches_scipy(v):
    v = v / 1e3 * 3.0  # angles up to ~5 rad, across the π boundary
    assert_same_rotation(rot.from_rotvec(v), rot.from_scipy(R.from_rotvec(v)))
    q = rot.from_rotvec(v)
    np.testing.assert_allclose(rot.to_rotvec(q), scipy_of(q).as_rotvec(), atol=TOL)


@given(quats())
# A vector part whose squares are subnormal: the axis must still be a unit vector.
@example(np.array([[1.0, 3e-160, 3e-160, 3e-160]]))
def test_axis_angle_round_trip(q):
    axis, angle = rot.to_axis_angle(q)
    np.testing.assert_allclose(np.linalg.norm(axis, axis=1), 1.0, atol=TOL)
    assert ((angle >= 0) & (angle <= np.pi)).all()
    assert_same_rotation(rot.from_axis_angle(axis, angle), q)
    np.testing.assert_allclose(angle, scipy_of(q).magnitude(), atol=TOL)


@given(quats(), quats())
def test_relative_and_angle_between(p, q):
    n = min(len(p), len(q))
    p, q = p[:n], q[:n]
    r = rot.relative(p, q)
    assert_same_rotation(r, rot.from_scipy(scipy_of(p).inv() * scipy_of(q)))
    np.testing.assert_allclose(
        rot.angle_between(p, q), (scipy_of(p).inv() * scipy_of(q)).magnitude(), atol=TOL
    )
    np.testing.assert_allclose(rot.angle_between(p, -q), rot.angle_between(p, q), atol=0)


@given(quats(), quats(), st.floats(0, 1))
def test_slerp_matches_scipy(p, q, t):
    from scipy.spatial.transform import Slerp

    n = min(len(p), len(q))
    for i in range(n):
        assume(rot.angle_between(p[i], q[i]) < np.pi - 1e-6)  # antipodal: no unique shorter arc
        s = Slerp([0, 1], scipy_of(np.stack([p[i], q[i]])))
        assert_same_rotation(rot.slerp(p[i], q[i], t), rot.from_scipy(s(t)), tol=TOL)


@given(quats())
def test_make_continuous(q):
    flips = np.where(np.arange(len(q)) % 2 == 0, 1.0, -1.0)
    c = rot.make_continuous(q * flips[:, None])
    assert (np.sum(c[1:] * c[:-1], axis=1) >= 0).all()
    assert_same_rotation(c, q)


@given(quats(), st.data())
def test_mean_matches_scipy(q, data):
    w = data.draw(hnp.arrays(np.float64, len(q), elements=st.floats(0.1, 10)))
    ref = rot.from_scipy(scipy_of(q).mean(weights=w))
    # Sign-invariant input: flipping any quaternion does not change the mean.
    flipped = q * np.where(np.arange(len(q)) % 3 == 0, -1.0, 1.0)[:, None]
    ours = rot.mean(flipped, weights=w)
    # The mean is unique only if the top eigenvalue is separated; compare through the objective.
    m = sum(wi * np.outer(x, x) for wi, x in zip(w, q, strict=True))
    assert ours @ m @ ours >= ref @ m @ ref - 1e-10


def test_scipy_interop_round_trip():
    q = rot.from_euler("xyz", [[0.1, 0.2, 0.3], [1.0, -0.5, 2.0]])
    r = rot.to_scipy(q)
    assert_same_rotation(rot.from_scipy(r), q)
    assert rot.to_scipy(q[0]).single
    assert rot.from_scipy(r[0]).shape == (4,)


# --- input handling ---------------------------------------------------------------------------


def test_single_sample_keeps_rank_and_lists_work():
    assert rot.multiply([1, 0, 0, 0], [0, 1, 0, 0]).shape == (4,)
    assert rot.to_matrix([1, 0, 0, 0]).shape == (3, 3)
    assert rot.to_euler([1, 0, 0, 0]).shape == (3,)
    assert rot.rx([0.1, 0.2]).shape == (2, 3, 3)
    assert isinstance(rot.angle_between([1, 0, 0, 0], [1, 0, 0, 0]), float)


def test_float32_fortran_strided_integer_inputs():
    q = rot.from_euler("ZYX", np.random.default_rng(0).uniform(-1, 1, (50, 3)))
    ref = rot.to_matrix(q)
    np.testing.assert_allclose(rot.to_matrix(q.astype(np.float32)), ref, atol=1e-6)
    np.testing.assert_allclose(rot.to_matrix(np.asfortranarray(q)), ref, atol=0)
    wide = np.zeros((50, 8))
    wide[:, ::2] = q
    np.testing.assert_allclose(rot.to_matrix(wide[:, ::2]), ref, atol=0)
    np.testing.assert_allclose(rot.to_matrix(np.array([[1, 0, 0, 0]], dtype=np.int64)), [np.eye(3)])


def test_empty_arrays_give_empty_results():
    assert rot.multiply(np.zeros((0, 4)), np.zeros((0, 4))).shape == (0, 4)
    assert rot.to_matrix(np.zeros((0, 4))).shape == (0, 3, 3)
    assert rot.to_euler(np.zeros((0, 4))).shape == (0, 3)
    assert rot.from_euler("xyz", np.zeros((0, 3))).shape == (0, 4)
    assert rot.angle_between(np.zeros((0, 4)), [1, 0, 0, 0]).shape == (0,)


def test_nan_rows_stay_in_their_rows():
    q = rot.from_euler("xyz", [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6], [0.7, 0.8, 0.9]])
    q[1, 2] = np.nan
    for fn in (rot.normalize, rot.canonical, rot.to_rotvec, rot.to_euler, rot.to_matrix, rot.conjugate):
        out = np.asarray(fn(q)).reshape(3, -1)
        assert np.isnan(out[1]).all(), fn.__name__
        assert np.isfinite(out[[0, 2]]).all(), fn.__name__
    v = rot.rotate(q, [1.0, 2.0, 3.0])
    assert np.isnan(v[1]).all() and np.isfinite(v[[0, 2]]).all()
    assert np.isfinite(rot.mean(q)).all()
    m = rot.make_continuous(q)
    assert np.isnan(m[1]).all() and np.isfinite(m[[0, 2]]).all()


def test_errors_name_the_argument_and_problem():
    from imuflow import errors as E

    with pytest.raises(E.ShapeError, match=r"Expected `q` to have shape \(N, 4\) or \(4,\), got \(10, 3\)"):
        rot.to_matrix(np.ones((10, 3)))
    with pytest.raises(E.ShapeError, match=r"`matrix`.*\(N, 3, 3\)"):
        rot.from_matrix(np.ones((3, 4)))
    with pytest.raises(E.DTypeError, match=r"`q`.*complex"):
        rot.normalize(np.ones(4, dtype=complex))
    with pytest.raises(TypeError):
        rot.normalize(["a", "b", "c", "d"])
    with pytest.raises(E.NonFiniteError, match=r"`v`.*row 1"):
        rot.rotate([1, 0, 0, 0], [[0, 0, 0], [np.inf, 0, 0]])
    with pytest.raises(E.ZeroNormError, match=r"`q`.*row 2"):
        rot.normalize([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 0]])
    with pytest.raises(E.ZeroNormError, match="`axis`"):
        rot.from_axis_angle([0, 0, 0], 1.0)
    with pytest.raises(E.NotOrthonormalError, match=r"`matrix`.*row 0"):
        rot.from_matrix(np.diag([1.0, 1.0, 2.0]))
    with pytest.raises(E.NotOrthonormalError):
        rot.from_matrix(np.diag([-1.0, 1.0, 1.0]))  # a reflection
    for bad in ["xy", "xyzx", "xYz", "xxy", "abc", "zyy", ""]:
        with pytest.raises(E.SequenceError, match="`seq`"):
            rot.from_euler(bad, [0, 0, 0])
        with pytest.raises(E.SequenceError):
            rot.to_euler([1, 0, 0, 0], bad)
    with pytest.raises(E.ShapeError):
        rot.multiply(np.ones((3, 4)), np.ones((2, 4)))
    with pytest.raises(E.ImuflowError, match="weights"):
        rot.mean([[1, 0, 0, 0]], weights=[-1.0])
    # All are ValueErrors, so generic handlers keep working.
    assert issubclass(E.ZeroNormError, ValueError) and issubclass(E.DTypeError, TypeError)


@given(quats())
def test_finite_input_never_gives_nan(q):
    for out in (
        rot.to_euler(q, "zxz", suppress_warnings=True),
        rot.to_rotvec(q),
        rot.to_matrix(q),
        rot.from_matrix(rot.to_matrix(q)),
        rot.slerp(q, q[::-1], 0.3),
        rot.relative(q, q[::-1]),
    ):
        assert np.isfinite(out).all()


def test_multithreaded_path_matches_single_thread():
    import imuflow

    rng = np.random.default_rng(1)
    q = rot.normalize(rng.normal(size=(200_000, 4)))
    v = rng.normal(size=(200_000, 3))
    try:
        imuflow.set_num_threads(1)
        single = rot.rotate(q, v)
        imuflow.set_num_threads(2)
        assert imuflow.num_threads() == 2
        np.testing.assert_array_equal(rot.rotate(q, v), single)
    finally:
        imuflow.set_num_threads(0)


def test_the_default_is_one_thread_per_core():
    import os
    import subprocess
    import sys

    code = "import imuflow; print(imuflow.num_threads())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert int(out.stdout) == len(os.sched_getaffinity(0))


@pytest.mark.parametrize("seq", ALL_SEQS)
def test_singularity_distance_against_scipys_middle_angle(seq: str) -> None:
    rng = np.random.default_rng(5)
    q = R.random(500, random_state=rng)
    mid = q.as_euler(seq)[:, 1]
    proper = seq[0].lower() == seq[2].lower()
    expected = np.minimum(np.abs(mid), np.pi - np.abs(mid)) if proper else np.abs(np.pi / 2 - np.abs(mid))
    ours = rot.to_euler(rot.from_scipy(q), seq, suppress_warnings=True)
    d = rot.singularity_distance(ours, seq)
    np.testing.assert_allclose(d, expected, atol=1e-9)
    np.testing.assert_allclose(rot.singularity_distance(np.degrees(ours), seq, degrees=True), np.degrees(d))


def test_singularity_distance_at_lock_nan_and_one_row() -> None:
    q = rot.from_euler("ZYX", [[0.3, np.pi / 2, 0.1], [np.nan] * 3])
    d = rot.singularity_distance(rot.to_euler(q, suppress_warnings=True))
    assert d[0] < 1e-7 and np.isnan(d[1])
    assert rot.singularity_distance([0.0, 0.5, 0.0], "zxz") == pytest.approx(0.5)
    with pytest.raises(ValueError, match="shape"):
        rot.singularity_distance(np.zeros((3, 2)))
