"""The rotation features calibration needs, checked against scipy: ``align_vectors``,
``resample`` (multi-key slerp), ``approx_equal``, ``from_matrix`` of non-orthonormal matrices."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.spatial.transform import Rotation, Slerp

from imuflow import rotation as rot
from imuflow.errors import ImuflowError, NotOrthonormalError, TimestampError

finite = st.floats(-10, 10, allow_nan=False)
vectors = hnp.arrays(np.float64, st.tuples(st.integers(2, 8), st.just(3)), elements=finite)


def _same_rotation(p: np.ndarray, q: np.ndarray, tol: float) -> bool:
    return bool(rot.angle_between(p, q) <= tol)


@settings(max_examples=200, deadline=None)
@given(b=vectors, seed=st.integers(0, 2**32 - 1), noise=st.sampled_from([0.0, 0.01, 0.3]))
# Two vectors of very different lengths: nalgebra's 3×3 SVD lost 1.1e-7 rad here (scipy 5e-13).
@example(b=np.array([[1.0, 1.0, 8.0], [0.0, 0.125, 0.0]]), seed=0, noise=0.0)
# Nearly of rank two (s₂/s₀ ≈ 6e-11): nalgebra's general SVD alone was 2e-7 rad off; polished.
@example(b=np.array([[0, 2**-14, 0], [0, 1.0, 1.0], [0, 0, 0], [0, 0, 0], [3.0, 0, 0]]), seed=1, noise=0.0)
# An entry of 1e-136 beside ones: nalgebra's SVD was 0.03 rad off (tiny entries are flushed).
@example(b=np.array([[1e-136, 0, 2.45294111], [0, 9.359375, 0]]), seed=9, noise=0.0)
# Nearly of rank two with noise: nalgebra's small singular values were 1e-4 relative off, so an
# rssd from Σs read 0.040312 against 0.040363 (it is now summed term by term).
@example(
    b=np.array([[6.5, 0.125, 5.0], [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 7.0, 0]]),
    seed=0,
    noise=0.01,
)
def test_align_vectors_matches_scipy(b: np.ndarray, seed: int, noise: float) -> None:
    rng = np.random.default_rng(seed)
    truth = rot.normalize(rng.normal(size=4))
    a = rot.rotate(truth, b) + rng.normal(0, noise, b.shape)
    w = rng.uniform(0.1, 2.0, len(b))
    s = np.linalg.svd(np.einsum("i,ij,ik->jk", w, a, b), compute_uv=False)
    if s[1] + s[2] < 1e-6 * max(s[0], 1e-300):
        return  # not uniquely defined (collinear or zero vectors): any answer is as good
    ours = rot.align_vectors(a, b, w)
    theirs, rssd, sens = Rotation.align_vectors(a, b, w, return_sensitivity=True)
    assert _same_rotation(ours.quat, rot.from_scipy(theirs), 1e-7)
    # rssd² = Σw(|a|² + |b|²) − 2Σs cancels near 0 (in scipy too): compare squares at that scale.
    scale = float(np.sum(w * np.sum(a**2 + b**2, axis=1)))
    assert abs(ours.rssd**2 - rssd**2) <= 1e-12 * max(scale, 1e-300)
    if np.isfinite(sens).all():  # scipy's overflows for tiny vectors (1e-83); ours is scaled
        np.testing.assert_allclose(ours.sensitivity, sens, rtol=1e-6, atol=1e-9 * np.abs(sens).max())


@pytest.mark.parametrize("n", [1, 2, 5])
def test_align_vectors_with_an_infinite_weight_or_one_pair_matches_scipy(n: int) -> None:
    rng = np.random.default_rng(n)
    b = rng.normal(size=(n, 3))
    a = rot.rotate(rot.from_rotvec([0.3, -1.0, 2.0]), b) + rng.normal(0, 0.05, (n, 3))
    w = np.ones(n)
    w[0] = np.inf
    theirs, rssd = Rotation.align_vectors(a, b, w)
    ours = rot.align_vectors(a, b, w)
    assert _same_rotation(ours.quat, rot.from_scipy(theirs), 1e-9)
    assert abs(ours.rssd - rssd) < 1e-9
    # The primary pair is aligned exactly.
    np.testing.assert_allclose(
        rot.rotate(ours.quat, b[0]) / np.linalg.norm(b[0]), a[0] / np.linalg.norm(a[0]), atol=1e-12
    )


@pytest.mark.parametrize("v", [[1.0, 0, 0], [0, 0, 1.0], [0.3, -0.2, 0.9]])
def test_align_antiparallel_single_pair(v: list) -> None:
    b = np.array([v])
    r = rot.align_vectors(-b, b)
    np.testing.assert_allclose(rot.rotate(r.quat, b[0]), -b[0], atol=1e-12)


def test_align_vectors_bad_input() -> None:
    with pytest.raises(ImuflowError, match="`weights`"):
        rot.align_vectors(np.eye(3), np.eye(3), [1.0, -1.0, 1.0])
    with pytest.raises(ImuflowError, match="`weights`"):
        rot.align_vectors(np.eye(3), np.eye(3), [np.inf, np.inf, 1.0])
    with pytest.raises(ImuflowError, match="`a`"):
        rot.align_vectors(np.zeros((0, 3)), np.zeros((0, 3)))
    with pytest.raises(ImuflowError, match="`b`"):
        rot.align_vectors(np.eye(3), np.eye(3)[:2])
    # Huge vectors: scaled inside, same rotation.
    b = np.array([[1.0, 0, 0], [0, 1.0, 0]])
    a = rot.rotate(rot.from_rotvec([0, 0, 0.5]), b)
    r = rot.align_vectors(a * 1e300, b * 1e-300)
    np.testing.assert_allclose(rot.to_rotvec(r.quat), [0, 0, 0.5], atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(n=st.integers(2, 12), seed=st.integers(0, 2**32 - 1))
def test_resample_matches_scipy_slerp(n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    times = np.cumsum(rng.uniform(0.01, 1.0, n))
    q = rot.normalize(rng.normal(size=(n, 4)))
    new = rng.uniform(times[0], times[-1], 25)
    new = np.concatenate([new, times])  # the keys themselves too
    ours = rot.resample(times, q, new)
    theirs = rot.from_scipy(Slerp(times, rot.to_scipy(q))(new))
    assert np.all(rot.angle_between(ours, theirs) < 1e-9)
    np.testing.assert_allclose(np.linalg.norm(ours, axis=1), 1, atol=1e-14)


def test_resample_bad_input() -> None:
    q = rot.from_rotvec([[0, 0, 0], [0, 0, 1.0], [0, 1.0, 0]])
    with pytest.raises(ImuflowError, match="`new_times`"):
        rot.resample([0.0, 1.0, 2.0], q, [2.5])
    with pytest.raises(TimestampError, match="`times`"):
        rot.resample([0.0, 1.0, 1.0], q, [0.5])
    with pytest.raises(ImuflowError, match="`times`"):
        rot.resample([0.0], q[:1], [0.0])
    out = rot.resample([0.0, 1.0, 2.0], q, [np.nan, 0.5])
    assert np.isnan(out[0]).all() and np.isfinite(out[1]).all()


def test_approx_equal_matches_scipy() -> None:
    rng = np.random.default_rng(3)
    p = rot.normalize(rng.normal(size=(50, 4)))
    q = rot.multiply(p, rot.from_rotvec(rng.normal(0, 1e-6, (50, 3))))
    for atol in (1e-8, 1e-6, 3e-6, 1e-3):
        theirs = rot.to_scipy(p).approx_equal(rot.to_scipy(-q), atol=atol)
        np.testing.assert_array_equal(rot.approx_equal(p, -q, atol), theirs)
    assert rot.approx_equal([1.0, 0, 0, 0], rot.from_rotvec([0, 0, 1.0]), 60.0, degrees=True)
    with pytest.raises(ImuflowError, match="`atol`"):
        rot.approx_equal(p, q, -1.0)


def test_from_matrix_projects_within_atol_and_refuses_beyond() -> None:
    m = 0.5 * rot.rz(90, degrees=True)
    # The case: was a 67.4° rotation with a large atol.
    np.testing.assert_allclose(
        rot.to_rotvec(rot.from_matrix(m, atol=10.0), degrees=True), [0, 0, 90], atol=1e-9
    )
    with pytest.raises(NotOrthonormalError, match="`matrix`"):
        rot.from_matrix(m)
    # As scipy's from_matrix for noisy and sheared matrices.
    rng = np.random.default_rng(1)
    for _ in range(50):
        r = rot.to_matrix(rot.normalize(rng.normal(size=4)))
        noisy = r + rng.normal(0, 0.05, (3, 3))
        theirs = rot.from_scipy(Rotation.from_matrix(noisy))
        assert rot.angle_between(rot.from_matrix(noisy, atol=np.inf), theirs) < 1e-9
    with pytest.raises(NotOrthonormalError):
        rot.from_matrix(np.zeros((3, 3)), atol=np.inf)


def test_mean_of_nothing_is_refused_and_slerp_extrapolates() -> None:
    with pytest.raises(ImuflowError, match="`q`"):
        rot.mean(np.zeros((0, 4)))
    assert np.isnan(rot.mean([[np.nan] * 4])).all()  # all missing: NaN, as documented
    q = rot.slerp([1.0, 0, 0, 0], rot.from_rotvec([0, 0, 0.5]), 2.0)
    np.testing.assert_allclose(rot.to_rotvec(q), [0, 0, 1.0], atol=1e-15)
    for t in (1e300, -1e300, 1e20):
        q = rot.slerp([1.0, 0, 0, 0], rot.from_rotvec([0, 0, 0.5]), t)
        assert abs(np.linalg.norm(q) - 1) < 1e-15
