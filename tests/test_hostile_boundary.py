"""Issue 24's cases, each alone: every error an ImuflowError naming the argument, and finite,
unit output from finite input at the edges of the float range (the fuzz suite, ``tests/fuzz``,
checks the class of input; these pin the cases it found)."""

from __future__ import annotations

import numpy as np
import pytest

import imuflow
from imuflow import datasets, metrics, sensors, simulate
from imuflow.errors import ArgumentError, ImuflowError
from imuflow.filters import FILTERS
from imuflow.recording import Recording

RNG = np.random.default_rng(0)
G = RNG.normal(0, 0.1, (60, 3))
A = np.tile([0.0, 0.0, 9.81], (60, 1)) + RNG.normal(0, 0.1, (60, 3))
M = np.tile([20.0, 0.0, -40.0], (60, 1))


@pytest.mark.parametrize("name", sorted(FILTERS))
def test_settings_by_position_or_unknown_name_are_argument_errors(name: str) -> None:
    cls = FILTERS[name]
    with pytest.raises(ArgumentError, match=r"`settings` of \w+ by keyword"):
        cls(0.1)
    # named in the message with the choices (filters with advanced settings: the core's list)
    with pytest.raises(ImuflowError, match=r"`settings`.*no_such_setting|no_such_setting.*`settings`"):
        cls(no_such_setting=1.0)
    assert isinstance(ArgumentError("x"), TypeError)  # still a TypeError for Python's habits


@pytest.mark.parametrize(
    ("call", "names"),
    [
        (lambda: imuflow.filters.run_many(imuflow.Madgwick(), None), "`recordings`"),
        (lambda: imuflow.filters.run_many(imuflow.Madgwick(), "abc"), "`recordings`"),
        (lambda: Recording(G, A, rate="abc"), "`rate`"),
        (lambda: simulate.SensorErrors(bias_sd=None), "`bias_sd`"),
        (lambda: simulate.SensorErrors(bias=(1.0, 2.0)), "`bias`"),
        (lambda: simulate.ideal(None), "`motion`"),
        (lambda: datasets.set_cache_size(float("inf")), "`max_bytes`"),
        (lambda: sensors.gyro_bias(np.zeros((300, 3)), 100.0, acc=np.zeros((299, 3))), "`acc`"),
    ],
)
def test_bad_arguments_are_imuflow_errors_naming_them(call, names: str) -> None:
    with pytest.raises(ImuflowError, match=names):
        call()


def test_stacked_window_index_and_check_sensor_ranges() -> None:
    res = imuflow.Madgwick().run_stacked(np.zeros((2, 60, 3)), np.tile([0, 0, 9.81], (2, 60, 1)), rate=100.0)
    assert len(res.window(-1).quat) == 60
    with pytest.raises(ImuflowError, match="`i`"):
        res.window(7)
    sheet = sensors.Datasheet(acc_range=80.0, acc_bandwidth=44, gyr_range=30.0, gyr_bandwidth=41)
    for kw, name in (
        ({"g": 0.0}, "`g`"),
        ({"session": -1.0}, "`session`"),
        ({"max_rate": np.nan}, "`max_rate`"),
    ):
        with pytest.raises(ImuflowError, match=name):
            sensors.check_sensor(sheet, **kw)
    with pytest.raises(ImuflowError, match="`sheet`"):
        sensors.check_sensor(None)


def test_rmse_of_huge_errors_is_finite() -> None:
    assert metrics.rmse(np.full(6, 1e300)) == pytest.approx(1e300, rel=1e-15)
    assert metrics.rmse([3.0, 4.0, np.nan]) == pytest.approx(np.sqrt(12.5), rel=1e-15)
    assert metrics.rmse([0.0, 0.0]) == 0.0


@pytest.mark.parametrize("name", sorted(FILTERS))
@pytest.mark.parametrize("value", [1e300, np.finfo(float).max, -1.7e-158, 1e-300, 5e-324])
@pytest.mark.parametrize("which", ["gyr", "acc", "mag"])
@pytest.mark.parametrize("rows", ["one", "all"])
def test_extreme_finite_readings_give_finite_unit_quaternions(
    name: str, value: float, which: str, rows: str
) -> None:
    g, a, m = G.copy(), A.copy(), M.copy()
    x = {"gyr": g, "acc": a, "mag": m}[which]
    if rows == "all":
        x[:] = value
    else:
        x[20] = value
    with np.errstate(all="ignore"):
        q = FILTERS[name]().run(g, a, m, rate=100.0).quat
    assert np.isfinite(q).all()
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)


def test_allan_deviation_scales_with_the_data_and_ignores_the_rate_extremes() -> None:
    x = np.random.default_rng(0).normal(size=(2000, 3))
    ref = sensors.allan_deviation(x, 100.0)
    for scale in (1e300, 1e-300):
        dev = sensors.allan_deviation(x * scale, 100.0)
        np.testing.assert_allclose(dev.adev, ref.adev * scale, rtol=1e-12)
        terms = dev.noise()
        for k in ("random_walk", "bias_instability", "rate_random_walk"):
            np.testing.assert_allclose(getattr(terms, k), getattr(ref.noise(), k) * scale, rtol=1e-9, atol=0)
    fast = sensors.allan_deviation(x, 1e300)
    assert np.isfinite(fast.adev).all() and np.isfinite(fast.noise().random_walk).all()


def test_magnetometer_calibration_of_a_huge_field_and_a_too_slow_motion() -> None:
    rng = np.random.default_rng(1)
    u = rng.normal(size=(400, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    cal = sensors.magnetometer_calibration(u * 50.0 + 3.0, strength=1e300)
    assert np.isfinite(cal.rms) and cal.rms < 1e290
    with pytest.raises(ImuflowError, match="`bandwidth`"):
        simulate.random_motion(10.0, 100.0, bandwidth=1e-300)


def test_from_motion_refuses_motions_whose_derivatives_overflow() -> None:
    m = simulate.random_motion(2.0, 50.0, seed=1)
    with pytest.raises(ImuflowError, match=r"`pos`.*beyond the float range"):
        simulate.from_motion(m.quat, m.pos * 1.7e308, 50.0, seed=5)
    with pytest.raises(ImuflowError, match=r"`rate`.*1e300 Hz"):
        simulate.from_motion(m.quat, m.pos, 1e300, seed=5)
    rec = simulate.from_motion(m.quat, m.pos * 1e-300, 50.0, seed=5)  # tiny positions are fine
    assert np.isfinite(rec.acc).all() and np.isfinite(rec.gyr).all()
