"""Regression tests for every case of issue 17 (hostile input), each alone.

Cases that would abort or hang the interpreter if they regressed run in a child process with a
timeout (``_in_child``), so a regression fails the test instead of killing the run.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

import imuflow
from imuflow import metrics, rotation, sensors, simulate
from imuflow.errors import DTypeError, ImuflowError

rng = np.random.default_rng(17)
G = rng.normal(0, 0.1, (60, 3))
A = np.tile([0.0, 0.0, 9.81], (60, 1)) + rng.normal(0, 0.1, (60, 3))
M = np.tile([20.0, 5.0, -40.0], (60, 1))


def _in_child(code: str, timeout: float = 60.0) -> str:
    """Runs ``code`` in a fresh interpreter; returns its stdout (fails on a crash or a hang)."""
    src = "import numpy as np, imuflow\nfrom imuflow import simulate, sensors, rotation\n" + textwrap.dedent(
        code
    )
    try:
        r = subprocess.run([sys.executable, "-c", src], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"hang (> {timeout} s): {code}")
    assert r.returncode == 0, f"exit {r.returncode}: {r.stderr[-2000:]}"
    return r.stdout


def _raises_naming(arg: str, fn, *args, **kwargs) -> str:
    with pytest.raises(ImuflowError) as e:
        fn(*args, **kwargs)
    assert f"`{arg}`" in str(e.value), str(e.value)
    return str(e.value)


# ---- aborts: sizes are refused before allocating ------------------------------------------


@pytest.mark.parametrize(
    "call, arg",
    [
        ("simulate.stationary(1e8, 100.0)", "duration"),
        ("simulate.seed_fig8(1e8, 100.0)", "duration"),
        ("simulate.random_motion(1e8, 100.0)", "duration"),
        ("simulate.random_motion(1.0, 100.0, components=10**9)", "components"),
        ("sensors.allan_deviation(np.zeros(1000), 100.0, per_decade=10**9)", "per_decade"),
        ("imuflow.position.simulate_walk(10**12, 100.0)", "strides"),
        ("imuflow.kinematics.simulate_arm(repetitions=10**12)", "repetitions"),
    ],
)
def test_huge_sizes_are_refused_before_allocating(call: str, arg: str) -> None:
    out = _in_child(
        f"""
        try:
            {call}
            print("returned")
        except imuflow.errors.ImuflowError as e:
            print(type(e).__name__, e)
        """,
        timeout=60,
    )
    assert f"`{arg}`" in out, out


# ---- hangs -----------------------------------------------------------------------------------


def test_offline_drift_fit_does_not_step_through_empty_windows() -> None:
    # Nanosecond timestamps read as seconds: 1e7 "s" per sample. Was 3.1 s; the windows are
    # now found by division (seconds of margin on a loaded machine).
    t0 = time.perf_counter()
    res = imuflow.OfflineEstimator().run(G, A, M, timestamps=np.arange(60) * 1e7)
    assert time.perf_counter() - t0 < 1.0
    assert np.isfinite(res.quat).all()


@pytest.mark.parametrize("kw", [{"rate": 1e-300}, {"dt": 1e300}, {"timestamps": np.arange(60) * 1e300}])
def test_absurd_sample_spacings_are_refused(kw: dict) -> None:
    name = next(iter(kw))
    for f in (imuflow.ComplementaryFilter(), imuflow.OfflineEstimator()):
        _raises_naming(name, f.run, G, A, M, **kw)


# ---- wrong exception types -----------------------------------------------------------------


@pytest.mark.parametrize("rate", [0, -1, 0.0, -1.0])
def test_zero_or_negative_rate(rate: float) -> None:
    for cls in (imuflow.ComplementaryFilter, imuflow.Madgwick, imuflow.Mahony, imuflow.KalmanFilter):
        _raises_naming("rate", cls().run, G, A, M, rate=rate)


def test_wrong_kinds_of_argument() -> None:
    with pytest.raises(ImuflowError, match="`r`"):
        rotation.from_scipy(None)  # type: ignore[arg-type]
    with pytest.raises(ImuflowError, match="`filter`"):
        imuflow.run_many(None, [])  # type: ignore[arg-type]
    with pytest.raises(ImuflowError, match="`motion`"):
        simulate.simulate(5)  # type: ignore[arg-type]
    _raises_naming("seed", simulate.random_motion, 1.0, 100.0, seed=-1)
    _raises_naming("per_decade", sensors.allan_deviation, np.zeros(100), 1.0, per_decade=-1)
    with pytest.raises(DTypeError, match="`per_decade`"):
        sensors.allan_deviation(np.zeros(100), 1.0, per_decade=2.5)  # type: ignore[arg-type]
    _raises_naming("rate", sensors.gyro_bias, G, -1.0)
    with pytest.raises(DTypeError, match="`atol`"):
        rotation.from_matrix(np.eye(3), atol=None)  # type: ignore[arg-type]


def test_broad_errors_of_an_empty_estimate() -> None:
    r = metrics.broad_errors(np.zeros((0, 4)), [[1.0, 0, 0, 0]])
    assert r.samples == 0


# ---- non-finite or non-unit output from finite input ---------------------------------------

BIG = np.array([1e300, 1e300, 0.0, 0.0])
H = np.sqrt(0.5)


@pytest.mark.parametrize("scale", [1.0, 1e300, 2.0**600, 2.0**-600, 1e-300])
def test_scaled_quaternions_are_the_same_rotation(scale: float) -> None:
    q = np.array([1.0, 1.0, 0.0, 0.0]) * scale
    ref = np.array([H, H, 0.0, 0.0])
    np.testing.assert_allclose(rotation.normalize(q), ref, atol=1e-15)
    np.testing.assert_allclose(rotation.canonical(-q), ref, atol=1e-15)
    np.testing.assert_allclose(rotation.relative(q, [1.0, 0, 0, 0]), [H, -H, 0, 0], atol=1e-15)
    np.testing.assert_allclose(rotation.slerp(q, [1.0, 0, 0, 0], 0.0), ref, atol=1e-15)
    np.testing.assert_allclose(metrics.error_quat(q, [1.0, 0, 0, 0])[0], ref, atol=1e-15)
    np.testing.assert_allclose(rotation.to_rotvec(q), [np.pi / 2, 0, 0], atol=1e-15)
    assert abs(rotation.angle_between(q, [1.0, 0, 0, 0]) - np.pi / 2) < 1e-15
    np.testing.assert_allclose(rotation.mean([q, q]), ref, atol=1e-15)
    np.testing.assert_allclose(rotation.to_matrix(q), rotation.rx(np.pi / 2), atol=1e-15)
    np.testing.assert_allclose(rotation.rotate(q, [0, 1.0, 0]), [0, 0, 1.0], atol=1e-15)
    np.testing.assert_allclose(rotation.to_euler(q, "xyz"), [np.pi / 2, 0, 0], atol=1e-15)
    assert abs(metrics.total_error(q, [1.0, 0, 0, 0])[0] - np.pi / 2) < 1e-12


def test_huge_weights_in_mean() -> None:
    q = rotation.from_rotvec([[0, 0, 0.2], [0, 0, -0.2]])
    np.testing.assert_allclose(rotation.mean(q, weights=[1e300, 1e300]), [1, 0, 0, 0], atol=1e-15)


def test_huge_gyro_rates_and_rotation_vectors_stay_unit() -> None:
    q = rotation.from_rotvec([1e200, 0, 0])
    assert abs(np.linalg.norm(q) - 1) < 1e-15
    res = imuflow.ComplementaryFilter().run(np.full((60, 3), 1e160), A, M, rate=100.0)
    assert np.isfinite(res.quat).all()
    np.testing.assert_allclose(np.linalg.norm(res.quat, axis=1), 1, atol=1e-12)


@pytest.mark.parametrize(
    "cls, name", [(imuflow.Madgwick, "beta"), (imuflow.KalmanFilter, "gyr_noise"), (imuflow.Mahony, "kp")]
)
@pytest.mark.parametrize("value", [1e300, np.inf, np.nan, 1e-300])
def test_extreme_settings_are_refused_with_their_name(cls, name: str, value: float) -> None:
    with pytest.raises(ImuflowError, match=f"`{name}`"):
        cls(**{name: value})


def test_set_state_refuses_nan() -> None:
    f = imuflow.ComplementaryFilter()
    f.run(G, A, M, rate=100.0)
    bad = f.state.copy()
    bad.values[:4] = np.nan  # the orientation
    with pytest.raises(ImuflowError):
        f.state = bad


# ---- messages --------------------------------------------------------------------------------


def test_messages_blame_the_right_argument() -> None:
    _raises_naming("atol", rotation.from_matrix, np.eye(3), atol=-1.0)
    _raises_naming("weights", rotation.mean, [[1.0, 0, 0, 0], [0, 1.0, 0, 0]], weights=[1.0])
    msg = _raises_naming("weights", rotation.mean, [[1.0, 0, 0, 0], [0, 1.0, 0, 0]], weights=[1.0])
    assert "length 1" not in msg
    _raises_naming(
        "gravity", sensors.accelerometer_calibration, np.eye(3)[[0, 0, 1, 1, 2, 2]] * 9.81, gravity=-1.0
    )
    _raises_naming("q", rotation.mean, np.zeros((0, 4)))
    # A product that truly overflows names `p` (was "Invalid `input`: internal error ...").
    msg = _raises_naming("p", rotation.multiply, BIG * 1e8, BIG * 1e8)
    assert "internal error" not in msg and "overflows" in msg
    # A rotation vector of ~1.7e308 rad keeps its axis (was NaN).
    q = rotation.from_rotvec([1e308, 1e308, 1e308])
    assert abs(np.linalg.norm(q) - 1) < 1e-15 and np.allclose(q[1:] / q[1], 1)


def test_string_arrays_are_dtype_errors() -> None:
    with pytest.raises(DTypeError, match="`q`"):
        rotation.normalize(["a", "b", "c", "d"])


# ---- streaming -------------------------------------------------------------------------------


@pytest.mark.parametrize("first", [0, 1, 2])
def test_streaming_equals_one_shot(first: int) -> None:
    f = imuflow.ComplementaryFilter(rest_detection=True)
    whole = f.run(G, A, M, rate=100.0)
    s = imuflow.ComplementaryFilter(rest_detection=True)
    parts = [
        s.update(G[:first], A[:first], M[:first], rate=100.0),
        s.update(G[first:], A[first:], M[first:], rate=100.0),
    ]
    np.testing.assert_array_equal(np.concatenate([p.quat for p in parts]), whole.quat)
    np.testing.assert_array_equal(np.concatenate([p.gap for p in parts]), whole.gap)


def test_streaming_with_a_spacing_change_at_the_boundary() -> None:
    # The nominal period depends on earlier samples only (the median of the first intervals), so
    # the gap flags of chunks are those of one run, wherever the spacing changes.
    t = np.concatenate([np.arange(30) * 0.01, 0.29 + np.arange(1, 31) * 0.05])
    whole = imuflow.ComplementaryFilter().run(G, A, M, timestamps=t)
    s = imuflow.ComplementaryFilter()
    p1 = s.update(G[:30], A[:30], M[:30], timestamps=t[:30])
    p2 = s.update(G[30:], A[30:], M[30:], timestamps=t[30:])
    np.testing.assert_array_equal(np.concatenate([p1.quat, p2.quat]), whole.quat)
    np.testing.assert_array_equal(np.concatenate([p1.gap, p2.gap]), whole.gap)
    assert whole.gap[31:].all()  # 50 Hz after 100 Hz: every later interval is 5 nominal periods


# ---- accepted though invalid / refused though valid ------------------------------------------


def test_gyro_bias_with_negative_rate_is_refused() -> None:
    _raises_naming("rate", sensors.gyro_bias, G, -1.0)


def test_mean_with_one_weight_for_two_rows() -> None:
    msg = _raises_naming("weights", rotation.mean, [[1.0, 0, 0, 0], [0, 1.0, 0, 0]], weights=[1.0])
    assert "one weight per row" in msg
