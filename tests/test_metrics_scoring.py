"""The scoring helpers evaluate uses: scored_errors and statistic, against direct NumPy computation."""

from __future__ import annotations

import numpy as np
import pytest

from imuflow import metrics as me
from imuflow import rotation as rot
from imuflow.errors import ImuflowError


def case(n: int = 300, seed: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    q_ref = rot.from_rotvec(np.cumsum(rng.normal(scale=0.05, size=(n, 3)), axis=0))
    q_ref[10:14] = np.nan  # reference lost
    err = rot.from_rotvec(rng.normal(scale=0.03, size=(n, 3)))
    q_est = rot.multiply(rot.multiply(rot.from_rotvec([0.0, 0.0, 0.7]), err), q_ref)
    q_est[10:14] = [1.0, 0.0, 0.0, 0.0]  # finite where the reference is missing
    valid = np.ones(n, dtype=bool)
    valid[:30] = False
    return q_est, q_ref, valid


def test_scored_errors_are_the_errors_on_the_scored_samples_only() -> None:
    q_est, q_ref, valid = case()
    s = me.scored_errors(q_est, q_ref, valid)
    m = valid & np.isfinite(q_ref).all(axis=1)
    assert s.samples == int(m.sum()) and s.heading_offset is None
    np.testing.assert_array_equal(s.total, me.total_error(q_est[m], q_ref[m], degrees=True))
    np.testing.assert_array_equal(s.heading, me.heading_error(q_est[m], q_ref[m], degrees=True))
    np.testing.assert_array_equal(s.inclination, me.inclination_error(q_est[m], q_ref[m], degrees=True))


def test_scored_errors_remove_the_heading_offset_over_the_scored_samples() -> None:
    q_est, q_ref, valid = case()
    s = me.scored_errors(q_est, q_ref, valid, remove_heading=True)
    m = valid & np.isfinite(q_ref).all(axis=1)
    want, d = me.remove_heading_offset(q_est[m], q_ref[m])
    assert s.heading_offset == pytest.approx(np.degrees(d), abs=0) and abs(s.heading_offset - 40.1) < 1.0
    np.testing.assert_array_equal(s.total, me.total_error(want, q_ref[m], degrees=True))
    # the inclination error does not depend on the heading
    plain = me.scored_errors(q_est, q_ref, valid)
    np.testing.assert_allclose(s.inclination, plain.inclination, atol=1e-9)


def test_a_non_finite_estimate_on_a_scored_sample_makes_every_error_nan() -> None:
    q_est, q_ref, valid = case()
    q_est = q_est.copy()
    q_est[100] = np.nan
    s = me.scored_errors(q_est, q_ref, valid)
    assert s.samples > 0 and np.isnan(s.total).all() and np.isnan(s.heading).all()
    assert np.isnan(me.statistic(s.total, "p95"))
    assert np.isnan(me.broad_errors(q_est, q_ref, valid).total)
    # a non-finite estimate where nothing is scored changes nothing
    q_est[:5] = np.nan
    q_est[100] = q_est[101]
    assert np.isfinite(me.scored_errors(q_est, q_ref, valid).total).all()


def test_statistic_against_numpy() -> None:
    x = np.random.default_rng(1).gamma(2.0, size=1001)
    assert me.statistic(x) == np.sqrt(np.mean(x**2))
    assert me.statistic(x, "mean") == np.mean(x) and me.statistic(x, "max") == np.max(x)
    assert me.statistic(x, "p95") == np.percentile(x, 95.0)
    assert me.statistic(x, "p0") == x.min() and me.statistic(x, "p100") == x.max()
    assert np.isnan(me.statistic(np.array([]), "max"))
    assert np.isnan(me.statistic(np.array([1.0, np.nan])))  # NaN is not skipped here
    assert me.rmse(np.array([1.0, np.nan])) == 1.0  # unlike rmse, BROAD's nanmean


@pytest.mark.parametrize("stat", ["median", "p", "p101", "p-1", "px", "", "RMSE"])
def test_unknown_statistics_are_refused(stat: str) -> None:
    with pytest.raises(ImuflowError, match="Expected `stat` to be"):
        me.check_statistic(stat)
    with pytest.raises(ImuflowError, match="Expected `stat` to be"):
        me.statistic([1.0], stat)


def test_broad_errors_is_the_rmse_of_the_scored_errors() -> None:
    q_est, q_ref, valid = case()
    for six in (False, True):
        b = me.broad_errors(q_est, q_ref, valid, remove_heading=six)
        s = me.scored_errors(q_est, q_ref, valid, remove_heading=six)
        assert (b.total, b.heading, b.inclination) == (
            me.statistic(s.total),
            me.statistic(s.heading),
            me.statistic(s.inclination),
        )
        assert b.samples == s.samples and b.heading_offset == s.heading_offset
