"""KalmanFilter: an honest covariance (the true error inside its 3σ), the per-sample σ output,
heading-only magnetometer corrections, rate-proportional process noise, streaming, and the
issue-12 reproducer (fast random motion with gyroscope scale and misalignment errors)."""

from __future__ import annotations

import itertools
import pickle

import numpy as np
import pytest

from imuflow import filters, metrics, simulate
from imuflow.simulate import ImuErrors, MagneticField, SensorErrors

DEG = np.pi / 180.0


def recording(seed: int, peak_rate: float, peak_acc: float, rate: float = 100.0, move: float = 40.0, **gyr):
    """Rest, random motion, rest with typical MEMS errors (gyroscope errors overridable)."""
    g = SensorErrors.mems_gyroscope()
    for k, v in gyr.items():
        setattr(g, k, v)
    m = simulate.concatenate(
        simulate.stationary(10.0, rate),
        simulate.random_motion(move, rate, seed=seed, peak_rate=peak_rate, peak_acc=peak_acc),
        simulate.stationary(10.0, rate),
    )
    return simulate.simulate(m, ImuErrors(gyr=g), seed=seed + 50, field=MagneticField(dip=66 * DEG))


@pytest.mark.parametrize(("peak_rate", "peak_acc"), [(3.0, 5.0), (8.0, 3.0), (1.5, 10.0)])
@pytest.mark.parametrize("seed", [0, 1])
def test_true_error_lies_inside_three_sigma(peak_rate: float, peak_acc: float, seed: int) -> None:
    rec = recording(seed, peak_rate, peak_acc)
    for mag in (rec.mag, None):
        res = filters.KalmanFilter().run(rec.gyr, rec.acc, mag, rate=rec.rate)
        assert res.sigma is not None and res.sigma.shape == (len(rec.gyr), 2)
        assert np.all(np.isfinite(res.sigma)) and np.all(res.sigma > 0)
        late = slice(int(5 * rec.rate), None)  # after the first readings have set the heading
        incl = metrics.inclination_error(res.quat, rec.quat)[late]
        assert np.mean(incl <= 3 * res.sigma[late, 0]) >= 0.97
        if mag is not None:
            head = metrics.heading_error(res.quat, rec.quat)[late]
            assert np.mean(head <= 3 * res.sigma[late, 1]) >= 0.97
            # Not uselessly wide either (a 0.1 rad magnetometer error correlated over 10 s).
            assert np.median(res.sigma[late, 1]) < 10 * DEG
        assert np.median(res.sigma[late, 0]) < 5 * DEG


def test_sigma_is_none_for_filters_without_a_covariance() -> None:
    rec = recording(0, 2.0, 2.0, move=5.0)
    assert filters.ComplementaryFilter().run(rec.gyr, rec.acc, rec.mag, rate=rec.rate).sigma is None
    off = filters.OfflineEstimator(detector=filters.KalmanFilter())
    assert off.run(rec.gyr, rec.acc, rec.mag, rate=rec.rate).sigma is None


def test_heading_sigma_grows_without_magnetometer_and_tilt_sigma_with_rate() -> None:
    n, rate = 3000, 100.0
    acc = np.tile([0.0, 0.0, 9.81], (n, 1))
    mag = np.tile([0.0, 20.0, -40.0], (n, 1))
    still = np.zeros((n, 3))
    s6 = filters.KalmanFilter().run(still, acc, rate=rate).sigma
    s9 = filters.KalmanFilter().run(still, acc, mag, rate=rate).sigma
    assert s6 is not None and s9 is not None
    assert s6[-1, 1] > 10 * s9[-1, 1]
    # Rotating about the vertical (gravity stays vertical): the rate-proportional process noise
    # widens the tilt σ over what it is at rest (rest detection off in both).
    spin = np.tile([0.0, 0.0, 5.0], (n, 1))
    k = filters.KalmanFilter(rest_detection=False)
    s_rest = k.run(still, acc, rate=rate).sigma
    s_spin = k.run(spin, acc, rate=rate).sigma
    assert s_rest is not None and s_spin is not None
    assert s_spin[-1, 0] > 1.2 * s_rest[-1, 0]
    flat = filters.KalmanFilter(rest_detection=False, gyr_rate_noise=0.0).run(spin, acc, rate=rate).sigma
    assert flat is not None and flat[-1, 0] == pytest.approx(s_rest[-1, 0], rel=0.05)


def test_magnetometer_does_not_change_the_tilt() -> None:
    # One step from the same state with two field readings whose headings differ by 20°: the
    # heading moves, the tilt does not (to second order in the correction).
    rec = recording(3, 3.0, 3.0, move=10.0)
    k = filters.KalmanFilter()
    k.run(rec.gyr[:1500], rec.acc[:1500], rec.mag[:1500], rate=rec.rate)
    s = k.state
    m = rec.mag[1500]
    c, sn = np.cos(20 * DEG), np.sin(20 * DEG)
    turned = np.array([[c, -sn, 0], [sn, c, 0], [0, 0, 1]]) @ m  # about the sensor's z axis
    out = []
    for field in (m, turned):
        k.state = s
        out.append(k.update(rec.gyr[1500:1501], rec.acc[1500:1501], field[None, :], rate=rec.rate).quat)
    dh = metrics.heading_error(out[0], out[1])[0]
    dt = metrics.inclination_error(out[0], out[1])[0]
    assert dh > 1e-4
    assert dt < 1e-3 * dh


def test_chunks_give_the_same_result_as_one_run_sigma_included() -> None:
    rec = recording(4, 4.0, 4.0, move=20.0)
    gyr = rec.gyr.copy()
    gyr[700:705] = np.nan  # missing rows are held
    one = filters.KalmanFilter().run(gyr, rec.acc, rec.mag, rate=rec.rate)
    k = filters.KalmanFilter()
    parts, edges = [], [0, 333, 1000, 2501, len(gyr)]
    k.reset()
    for a, b in itertools.pairwise(edges):
        if a == 1000:
            k = pickle.loads(pickle.dumps(k))  # the state travels too
        parts.append(k.update(gyr[a:b], rec.acc[a:b], rec.mag[a:b], rate=rec.rate))
    assert np.array_equal(np.concatenate([p.quat for p in parts]), one.quat)
    assert np.array_equal(np.concatenate([p.sigma for p in parts]), one.sigma)
    assert np.array_equal(np.concatenate([p.bias for p in parts]), one.bias)


def test_issue12_reproducer_kalman_not_worse_than_complementary() -> None:
    # 30 s rest, 120 s random_motion(peak_rate=12, peak_acc=15), 30 s rest at 285.7 Hz;
    # gyroscope 0.5 % scale and 0.5° misalignment, dip 69° (issue 12: 9.85° vs 3.02° before).
    rate = 285.7
    rest = simulate.stationary(30.0, rate)
    move = simulate.random_motion(120.0, rate, seed=0, peak_rate=12.0, peak_acc=15.0)
    m = simulate.concatenate(rest, move, simulate.stationary(30.0, rate))
    g = SensorErrors.mems_gyroscope()
    g.scale_sd, g.misalignment_sd = 0.005, 0.5 * DEG
    rec = simulate.simulate(m, ImuErrors(gyr=g), seed=100, field=MagneticField(dip=69 * DEG))
    motion = np.zeros(len(m), bool)
    motion[len(rest) : len(rest) + len(move)] = True
    err = {}
    for name, f in (("kalman", filters.KalmanFilter()), ("cf", filters.ComplementaryFilter())):
        q = f.run(rec.gyr, rec.acc, rec.mag, rate=rec.rate).quat
        err[name] = metrics.rmse(metrics.total_error(q, rec.quat), motion)
    assert err["kalman"] <= err["cf"], err
