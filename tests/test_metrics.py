"""BROAD error metrics on constructed cases with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from imuflow import metrics as me
from imuflow import rotation as rot
from imuflow.errors import ShapeError

RNG = np.random.default_rng(5)


def random_quats(n: int, rng: np.random.Generator = RNG) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def rz(angle: float) -> np.ndarray:
    return np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])


def broad_reference(q_est: np.ndarray, q_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The BROAD example code's formulas, written out in plain NumPy."""
    a = q_est / np.linalg.norm(q_est, axis=1, keepdims=True)
    b = q_ref * np.array([1, -1, -1, -1]) / np.linalg.norm(q_ref, axis=1, keepdims=True)
    w1, x1, y1, z1 = a.T
    w2, x2, y2, z2 = b.T
    e = np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=1,
    )
    total = 2 * np.arccos(np.clip(np.abs(e[:, 0]), 0, 1))
    heading = 2 * np.arctan(np.abs(e[:, 3] / e[:, 0]))
    incl = 2 * np.arccos(np.clip(np.sqrt(e[:, 0] ** 2 + e[:, 3] ** 2), 0, 1))
    return total, heading, incl


def test_matches_broad_formulas_on_random_quaternions() -> None:
    q_est, q_ref = random_quats(500), random_quats(500)
    total, heading, incl = broad_reference(q_est, q_ref)
    s = me.error_series(q_est, q_ref)
    np.testing.assert_allclose(s.total, total, atol=1e-9)
    np.testing.assert_allclose(s.heading, heading, atol=1e-9)
    np.testing.assert_allclose(s.inclination, incl, atol=1e-9)
    np.testing.assert_allclose(me.total_error(q_est, q_ref), total, atol=1e-9)
    np.testing.assert_allclose(me.heading_error(q_est, q_ref), heading, atol=1e-9)
    np.testing.assert_allclose(me.inclination_error(q_est, q_ref), incl, atol=1e-9)


@pytest.mark.parametrize("delta_deg", [0.5, 10.0, -37.0, 179.0])
def test_pure_heading_offset(delta_deg: float) -> None:
    q_ref = random_quats(200)
    q_est = rot.multiply(rz(np.radians(delta_deg)), q_ref)
    s = me.error_series(q_est, q_ref, degrees=True)
    np.testing.assert_allclose(s.heading, abs(delta_deg), atol=1e-7)
    np.testing.assert_allclose(s.total, abs(delta_deg), atol=1e-7)
    np.testing.assert_allclose(s.inclination, 0.0, atol=1e-5)
    r = me.broad_errors(q_est, q_ref)
    assert r.heading == pytest.approx(abs(delta_deg), abs=1e-7)
    assert r.inclination == pytest.approx(0.0, abs=1e-5)


@pytest.mark.parametrize("axis", [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.6, -0.8, 0.0]])
def test_pure_tilt_offset(axis: list[float]) -> None:
    q_ref = random_quats(200)
    tilt = rot.from_axis_angle(axis, np.radians(4.0))
    q_est = rot.multiply(tilt, q_ref)  # a rotation about a horizontal axis of the earth frame
    r = me.broad_errors(q_est, q_ref)
    assert r.inclination == pytest.approx(4.0, abs=1e-7)
    assert r.total == pytest.approx(4.0, abs=1e-7)
    assert r.heading == pytest.approx(0.0, abs=1e-6)


def test_constant_one_degree_error_about_any_axis() -> None:
    q_ref = random_quats(300)
    axes = RNG.normal(size=(300, 3))
    q_est = rot.multiply(rot.from_axis_angle(axes, np.full(300, np.radians(1.0))), q_ref)
    r = me.broad_errors(q_est, q_ref)
    assert r.total == pytest.approx(1.0, abs=1e-9)
    # heading and inclination split the 1°: each at most 1°, and not both zero
    assert 0 < r.heading < 1.0 + 1e-9 and 0 < r.inclination < 1.0 + 1e-9


def test_error_is_sign_invariant_and_normalises() -> None:
    q_ref = random_quats(50)
    q_est = rot.multiply(rz(0.1), q_ref)
    np.testing.assert_allclose(me.total_error(-3.0 * q_est, q_ref), me.total_error(q_est, q_ref), atol=1e-12)


def test_valid_mask_and_nan_reference_rows_are_not_scored() -> None:
    q_ref = random_quats(100)
    q_est = rot.multiply(rz(np.radians(2.0)), q_ref)
    q_est[:10] = rot.multiply(rz(np.radians(50.0)), q_ref[:10])  # large error, masked out below
    valid = np.ones(100, dtype=bool)
    valid[:10] = False
    q_ref_nan = q_ref.copy()
    q_ref_nan[50:60] = np.nan
    r = me.broad_errors(q_est, q_ref_nan, valid)
    assert r.samples == 80
    assert r.total == pytest.approx(2.0, abs=1e-9)
    assert np.isnan(me.total_error(q_est, q_ref_nan)[55])
    assert me.broad_errors(q_est, q_ref).total > 10  # without the mask the bad rows count


def test_non_finite_estimate_on_scored_sample_gives_nan() -> None:
    q_ref = random_quats(20)
    q_est = q_ref.copy()
    q_est[3] = np.nan
    assert np.isnan(me.broad_errors(q_est, q_ref).total)
    valid = np.ones(20, dtype=bool)
    valid[3] = False
    assert me.broad_errors(q_est, q_ref, valid).total == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("delta", [0.3, -2.0, np.pi - 0.01])
def test_heading_offset_recovered_and_removed(delta: float) -> None:
    rng = np.random.default_rng(1)
    q_ref = random_quats(400, rng)
    noise = rng.normal(scale=0.02, size=400)
    noise -= noise.mean()  # zero-mean heading noise: the offset is exactly delta
    tilt = rot.from_rotvec([0.02, 0.0, 0.0])
    heading = np.stack([rz(delta + n) for n in noise])
    q_est = rot.multiply(heading, rot.multiply(tilt, q_ref))
    d = me.heading_offset(q_est, q_ref)
    assert np.angle(np.exp(1j * (d - delta))) == pytest.approx(0.0, abs=2e-4)
    r6 = me.broad_errors(q_est, q_ref, remove_heading=True)
    r9 = me.broad_errors(q_est, q_ref)
    assert r6.heading_offset is not None
    assert np.radians(r6.heading_offset) == pytest.approx(d, abs=1e-9)
    assert r6.heading < 1.5  # only the noise is left (~1.15° RMS)
    assert r9.heading > 10
    assert r6.inclination == pytest.approx(r9.inclination, abs=1e-9)
    assert r9.heading_offset is None


def test_heading_offset_without_usable_samples_is_nan() -> None:
    q = np.full((5, 4), np.nan)
    assert np.isnan(me.heading_offset(q, q))
    out, d = me.remove_heading_offset(q, q)
    assert np.isnan(d) and out.shape == (5, 4)


def test_rmse_and_percentiles() -> None:
    x = RNG.normal(size=1000)
    assert me.rmse(x) == pytest.approx(np.sqrt(np.mean(x**2)))
    m = x > 0
    assert me.rmse(x, m) == pytest.approx(np.sqrt(np.mean(x[m] ** 2)))
    assert np.isnan(me.rmse([np.nan]))
    p = me.percentiles(x, (5, 50, 95))
    np.testing.assert_allclose(list(p.values()), np.percentile(x, [5, 50, 95]))
    assert all(np.isnan(v) for v in me.percentiles([np.nan], (50,)).values())
    with pytest.raises(ValueError, match="percentiles"):
        me.percentiles(x, (120,))


def test_euler_errors_wrap_and_follow_sequence() -> None:
    q_ref = rot.from_euler("ZYX", [[179.0, 10.0, 5.0], [0.0, -20.0, 30.0]], degrees=True)
    q_est = rot.from_euler("ZYX", [[-179.0, 11.0, 5.0], [3.0, -20.0, 27.0]], degrees=True)
    d = me.euler_errors(q_est, q_ref, "ZYX", degrees=True)
    np.testing.assert_allclose(d, [[2.0, 1.0, 0.0], [3.0, 0.0, -3.0]], atol=1e-9)
    d_xyz = me.euler_errors(q_est, q_ref, "xyz", degrees=True)  # extrinsic xyz = intrinsic ZYX reversed
    np.testing.assert_allclose(d_xyz, d[:, ::-1], atol=1e-9)


def test_group_means() -> None:
    vals = {"a": 1.0, "b": 2.0, "c": 6.0}
    groups = {"a": ["all", "x"], "b": ["all", "y"], "c": ["all", "y"]}
    assert me.group_means(vals, groups, order=["all", "y", "x", "empty"]) == {"all": 3.0, "y": 4.0, "x": 1.0}
    assert np.isnan(me.group_means({"a": float("nan")}, groups)["all"])


def test_bad_input_names_the_argument() -> None:
    with pytest.raises(ShapeError, match="q_est"):
        me.total_error(np.zeros((3, 3)), random_quats(3))
    with pytest.raises(ShapeError, match="equal length"):
        me.total_error(random_quats(3), random_quats(4))
    with pytest.raises(ShapeError, match="valid"):
        me.broad_errors(random_quats(3), random_quats(3), np.ones(4, dtype=bool))
    with pytest.raises(TypeError, match="valid"):
        me.broad_errors(random_quats(3), random_quats(3), np.ones(3))


def test_doc_examples_run() -> None:
    import doctest

    assert doctest.testmod(me).failed == 0
