"""The typed boundary: settings by type, settings that take effect, one registry, pickling (also
through a real spawn process pool) and one root for every exception."""

from __future__ import annotations

import inspect
import multiprocessing as mp
import pickle

import numpy as np
import pytest

import imuflow
from imuflow import _core, errors, filters, simulate
from imuflow.errors import ImuflowError
from imuflow.recording import Recording

CAUSAL = [c for c in filters.FILTERS.values() if c is not filters.OfflineEstimator]


def recording(seed: int = 0, seconds: float = 8.0) -> Recording:
    return simulate.simulate(simulate.random_motion(seconds, 100.0, seed=seed), seed=seed)


def test_the_registry_is_the_cores_list_plus_the_offline_estimator() -> None:
    assert list(filters.FILTERS) == [*_core.FILTER_NAMES, "offline"]
    for name, cls in filters.FILTERS.items():
        assert cls.name == name
    assert imuflow.OfflineEstimator is filters.FILTERS["offline"]


@pytest.mark.parametrize("cls", [*CAUSAL, filters.OfflineEstimator], ids=lambda c: c.name)
def test_python_defaults_are_the_cores(cls: type) -> None:
    # The Python signature documents the settings; the core declares them. They must agree.
    core = cls._core_class if cls is not filters.OfflineEstimator else _core.Offline
    declared = {name: (kind, default) for name, kind, _, default in core.fields()}
    params = inspect.signature(cls).parameters
    for name, p in params.items():
        if name in ("frame", "detector", "advanced"):
            continue
        assert p.kind is inspect.Parameter.KEYWORD_ONLY, name
        assert name in declared, name
        assert p.default == declared[name][1], name
    assert cls().settings == {k: d for k, (_, d) in declared.items()}


def test_settings_have_their_types() -> None:
    s = filters.ComplementaryFilter().settings
    assert s["rest_detection"] is True and s["acc_gate"] is None and s["tau_bias_motion"] is None
    assert type(s["acc_lp_order"]) is int and type(s["tau_acc"]) is float
    assert filters.OfflineEstimator().settings["order"] == 2
    # Regression: switches were stored as floats, and a bool passed for a number was taken.
    with pytest.raises(ImuflowError, match="`rest_detection` must be a bool, got 0"):
        filters.ComplementaryFilter(rest_detection=0)  # type: ignore[arg-type]
    with pytest.raises(ImuflowError, match="`tau_acc` must be a float, got True"):
        filters.ComplementaryFilter(tau_acc=True)
    with pytest.raises(ImuflowError, match=r"`acc_lp_order` must be an int, got 2\.0"):
        filters.ComplementaryFilter(acc_lp_order=2.0)
    with pytest.raises(ImuflowError, match="unknown setting `tau`"):
        filters.ComplementaryFilter(tau=1.0)
    with pytest.raises(ImuflowError, match="`beta` must be 0 or a number from 1e-12 to 1e12, got inf"):
        filters.Madgwick(beta=np.inf)
    with pytest.raises(
        ImuflowError, match=r"`gyr_noise` must be a positive number from 1e-12 to 1e12, got 0\.0"
    ):
        filters.KalmanFilter(gyr_noise=0.0)


@pytest.mark.parametrize("cls", [filters.ComplementaryFilter, filters.KalmanFilter, filters.Mahony])
def test_a_setting_changed_mid_run_takes_effect(cls: type) -> None:
    # Regression: the gain cache was keyed on dt alone, so a changed setting had no effect.
    rec = recording(1)
    first, second = slice(0, 400), slice(400, None)
    change = {
        "ComplementaryFilter": {"tau_acc": 0.4},
        "KalmanFilter": {"acc_noise": 0.005},
        "Mahony": {"kp": 2.0},
    }[cls.__name__]
    f = cls()
    f.update(rec.gyr[first], rec.acc[first], rec.mag[first], rate=rec.rate)
    unchanged = f.copy().update(rec.gyr[second], rec.acc[second], rec.mag[second], rate=rec.rate)
    g = cls(**change)
    g.state = f.state
    f.set(**change)
    changed = f.update(rec.gyr[second], rec.acc[second], rec.mag[second], rate=rec.rate)
    assert changed == g.update(rec.gyr[second], rec.acc[second], rec.mag[second], rate=rec.rate)
    assert not np.array_equal(changed.quat, unchanged.quat)
    with pytest.raises(ImuflowError):
        f.set(**{next(iter(change)): -1.0})
    assert f.settings[next(iter(change))] == change[next(iter(change))]


@pytest.mark.parametrize("cls", CAUSAL, ids=lambda c: c.name)
def test_filters_pickle_with_their_state(cls: type) -> None:
    rec = recording(2)
    f = cls(frame="NED")
    f.update(rec.gyr[:300], rec.acc[:300], rec.mag[:300], timestamps=rec.time[:300])
    g = pickle.loads(pickle.dumps(f))
    assert g == f and g is not f and type(g) is cls
    # The unpickled filter continues exactly as the original (time base included).
    rest = (rec.gyr[300:], rec.acc[300:], rec.mag[300:])
    assert g.update(*rest, timestamps=rec.time[300:]) == f.update(*rest, timestamps=rec.time[300:])
    assert pickle.loads(pickle.dumps(f.state)) == f.state


def test_offline_estimator_results_and_recordings_pickle() -> None:
    est = filters.OfflineEstimator(detector=filters.KalmanFilter(acc_noise=0.03), frame="NWU", tau_mag=5.0)
    est2 = pickle.loads(pickle.dumps(est))
    assert est2 == est
    assert est2.detector.settings["acc_noise"] == 0.03 and est2.frame == "NWU"
    c = est.copy()
    assert c == est
    c.set(tau_mag=7.0)
    assert est.settings["tau_mag"] == 5.0 and c != est
    rec = recording(3)
    rec.gyr[10] = np.nan
    assert pickle.loads(pickle.dumps(rec)) == rec
    res = est.run(rec)
    assert pickle.loads(pickle.dumps(res)) == res == est2.run(rec)


@pytest.mark.parametrize("name", [n for n in errors.__all__ if not issubclass(getattr(errors, n), Warning)])
def test_every_exception_pickles_from_its_public_module(name: str) -> None:
    cls = getattr(errors, name)
    assert issubclass(cls, ImuflowError) and issubclass(cls, ValueError)
    assert cls.__module__ == "imuflow.errors"
    e = pickle.loads(pickle.dumps(cls("Expected `q` to be something.")))
    assert type(e) is cls and str(e) == "Expected `q` to be something."


@pytest.mark.parametrize("name", [n for n in errors.__all__ if issubclass(getattr(errors, n), Warning)])
def test_every_warning_is_an_imuflow_warning_from_its_public_module(name: str) -> None:
    cls = getattr(errors, name)
    assert issubclass(cls, errors.ImuflowWarning) and issubclass(cls, UserWarning)
    assert cls.__module__ == "imuflow.errors"
    w = pickle.loads(pickle.dumps(cls("3 gaps")))
    assert type(w) is cls and str(w) == "3 gaps"


def _run_in_worker(job: tuple[filters.Estimator, Recording]) -> filters.FilterResult | ImuflowError:
    imuflow.set_num_threads(1)
    est, rec = job
    try:
        return est.run(rec)
    except ImuflowError as e:
        return e


def test_filters_and_results_travel_through_a_spawn_pool() -> None:
    recs = [recording(s, 4.0) for s in range(3)]
    bad = Recording(gyr=np.full((10, 3), np.inf), acc=np.tile([0.0, 0.0, 9.81], (10, 1)), rate=100.0)
    ests = [filters.ComplementaryFilter(tau_acc=2.0), filters.Madgwick(beta=0.05), filters.OfflineEstimator()]
    jobs = [(e, r) for e in ests for r in [*recs, bad]]
    with mp.get_context("spawn").Pool(2) as pool:
        out = pool.map(_run_in_worker, jobs)
    for (e, r), got in zip(jobs, out, strict=True):
        if r is bad:
            assert isinstance(got, errors.NonFiniteError) and "gyr" in str(got)
        else:
            assert got == e.run(r)
    # run_many reports a bad recording as an exception that itself pickles.
    reported = filters.run_many(ests[0], [recs[0], bad])[1]
    assert isinstance(pickle.loads(pickle.dumps(reported)), errors.NonFiniteError)


@pytest.mark.parametrize(
    ("call", "arg"),
    [
        (lambda g, a: filters.ComplementaryFilter().run(g, a, rate=-1.0), "rate"),
        (lambda g, a: filters.ComplementaryFilter().run(g, a, rate=0.0), "rate"),
        (lambda g, a: filters.Madgwick().run(g, a, rate=1e-320), "rate"),
        (lambda g, a: filters.Mahony().run(g, a, dt=np.inf), "dt"),
        (lambda g, a: filters.KalmanFilter().run(g, a, dt=np.full(len(g), -0.01)), "dt"),
        (lambda g, a: filters.GyroIntegrator().run(g, a), "rate"),
        (lambda g, a: filters.GyroIntegrator().run(g, a, rate=1.0, dt=1.0), "rate"),
        (lambda g, a: filters.ComplementaryFilter(frame="XYZ"), "frame"),
        (lambda g, a: filters.ComplementaryFilter().run(g, a[:-1], rate=100.0), "acc"),
        (lambda g, a: filters.ComplementaryFilter().run(g, a, a[:5], rate=100.0), "mag"),
        (lambda g, a: filters.ComplementaryFilter().run(g, a, rate=100.0, q0=[0, 0, 0, 0]), "q0"),
        (lambda g, a: filters.ComplementaryFilter().run(g, a, rate=100.0, q0=[1, 0, 0]), "q0"),
        (lambda g, a: filters.ComplementaryFilter().run(g, a, timestamps=np.zeros(len(g))), "timestamps"),
        (lambda g, a: filters.ComplementaryFilter().run(g, None, rate=100.0), "acc"),
        (lambda g, a: filters.ComplementaryFilter().run(g, "x", rate=100.0), "acc"),
        (lambda g, a: filters.OfflineEstimator().run(g, a, rate=float("nan")), "rate"),
        (lambda g, a: filters.run_many(None, []), "filter"),  # type: ignore[arg-type]
        (lambda g, a: filters.ComplementaryFilter().set(tau_mag=-2.0), "tau_mag"),
    ],
)
def test_bad_arguments_raise_imuflow_errors_naming_them(call, arg: str) -> None:  # type: ignore[no-untyped-def]
    g, a = np.zeros((20, 3)), np.tile([0.0, 0.0, 9.81], (20, 1))
    with pytest.raises(ImuflowError, match=f"`{arg}`"):
        call(g, a)


def test_streaming_gaps_match_one_run() -> None:
    # Regression: the gap flags of a first chunk of one sample, or of an empty one, differed.
    rec = recording(4)
    t = rec.time.copy()
    t[500:] += 0.2  # a gap of 20 periods
    one = filters.ComplementaryFilter().run(rec.gyr, rec.acc, rec.mag, timestamps=t)
    f = filters.ComplementaryFilter()
    parts = [
        f.update(rec.gyr[a:b], rec.acc[a:b], rec.mag[a:b], timestamps=t[a:b])
        for a, b in [(0, 0), (0, 1), (1, 2), (2, 700), (700, None)]
    ]
    assert np.array_equal(np.concatenate([p.gap for p in parts]), one.gap)
    assert np.array_equal(np.concatenate([p.quat for p in parts]), one.quat)
    assert one.gap.sum() == 1 and one.gap[500]


def test_wrong_kinds_of_argument_are_imuflow_errors() -> None:
    # Regression (issue 17's list): AttributeErrors and a negative rate accepted.
    from imuflow import rotation, sensors

    with pytest.raises(errors.DTypeError, match="`r`"):
        rotation.from_scipy(None)  # type: ignore[arg-type]
    with pytest.raises(ImuflowError, match="`motion`"):
        simulate.simulate(5)  # type: ignore[arg-type]
    with pytest.raises(ImuflowError, match="`errors`"):
        simulate.simulate(simulate.stationary(1.0), errors={})  # type: ignore[arg-type]
    with pytest.raises(ImuflowError, match="`rate`"):
        sensors.gyro_bias(np.zeros((100, 3)), -1.0)


def _core_functions() -> list[str]:
    return [
        n
        for n in dir(_core)
        if not n.startswith("_") and type(getattr(_core, n)).__name__ == "builtin_function_or_method"
    ]


def test_the_binding_is_not_wrapped_again_in_python() -> None:
    """Issue 24: the conversion errors are mapped in the binding, so ``_core``'s functions are
    the extension's own (no per-call Python wrapper)."""
    names = _core_functions()
    assert len(names) > 50
    for n in names:
        assert type(getattr(_core, n)).__name__ == "builtin_function_or_method", n


@pytest.mark.parametrize("bad", [None, "abc", 1e300 + 1j, -1, object()])
def test_every_binding_function_maps_bad_arguments_itself(bad: object) -> None:
    """Every function of ``_core`` given the same wrong value for each argument raises an
    ``ImuflowError`` naming one of its arguments (never a bare TypeError/OverflowError)."""
    for n in _core_functions():
        fn = getattr(_core, n)
        params = list(inspect.signature(fn).parameters.values())
        if not params:
            continue
        try:
            fn(*[bad for p in params if p.kind is p.POSITIONAL_OR_KEYWORD])
        except ImuflowError as e:
            assert any(f"`{p.name}`" in str(e) for p in params), f"{n}: {e}"
        except Exception as e:  # pragma: no cover - the failure being tested
            pytest.fail(f"{n}({bad!r}, ...) raised {type(e).__name__}: {e}")


@pytest.mark.parametrize("bad", [None, "abc", 1e300 + 1j, object()])
@pytest.mark.parametrize(
    "cls", ["GyroIntegrator", "Complementary", "Madgwick", "Mahony", "Kalman", "Offline"]
)
def test_the_binding_classes_map_bad_arguments_themselves(cls: str, bad: object) -> None:
    """The filter classes of ``_core`` too: a bad argument of ``run``, ``run_many`` or
    ``set_state`` is an ``ImuflowError`` naming it."""
    f = getattr(_core, cls)(frame="ENU")
    g = np.zeros((4, 3))
    calls = [
        ("gyr", lambda: f.run(bad, g)),
        ("rate", lambda: f.run(g, g, rate=bad)),
        ("jobs", lambda: f.run_many(bad)),
    ]
    if bad is None:  # rate=None is the default (no rate given)
        calls.pop(1)
    if hasattr(f, "set_state"):
        calls.append(("state", lambda: f.set_state(bad)))
    for name, call in calls:
        with pytest.raises(ImuflowError, match=f"`{name}`"):
            call()
