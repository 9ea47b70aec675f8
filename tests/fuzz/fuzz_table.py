"""The fuzzer's call table: a valid baseline call for every public function and class.

Each entry builds ``(callable, args, kwargs)`` from shared fixtures; the fuzzer replaces one
argument at a time by a hostile value. ``tests/fuzz/test_fuzz.py::test_every_public_name_is_covered``
fails when a public name (``imuflow.__all__`` and each submodule's ``__all__``) is neither here
nor in :data:`NOT_CALLED` (with the reason), so a new function cannot go unfuzzed.
"""

from __future__ import annotations

import dataclasses
import inspect
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

import imuflow
from imuflow import kinematics, metrics, orientation, position, rotation, sensors, simulate


class Fixtures:
    """Valid inputs, built once per worker: 60 samples of a plain gyro, accelerometer, field."""

    def __init__(self) -> None:
        rng = np.random.default_rng(17)
        n = 60
        self.n = n
        self.g = rng.normal(0, 0.1, (n, 3))
        self.a = np.tile([0.0, 0.0, 9.81], (n, 1)) + rng.normal(0, 0.1, (n, 3))
        self.m = np.tile([20.0, 5.0, -40.0], (n, 1)) + rng.normal(0, 0.5, (n, 3))
        self.q = rotation.normalize(rng.normal(size=(n, 4)))
        self.q2 = rotation.normalize(rng.normal(size=(n, 4)))
        self.v = rng.normal(size=(n, 3))
        self.ang = rng.uniform(-3, 3, n)
        self.t = np.arange(n) * 0.01
        self.mat = rotation.to_matrix(self.q)
        self.motion = simulate.random_motion(2.0, 50.0, seed=1)
        self.rec = simulate.simulate(self.motion, seed=1)
        self.still = simulate.simulate(simulate.stationary(4.0, 50.0), seed=2)
        self.walk = position.simulate_walk(2, 100.0, rest=1.0)
        self.walk_rec = simulate.simulate(
            self.walk.motion,
            simulate.ImuErrors.ideal() if hasattr(simulate.ImuErrors, "ideal") else None,
            seed=3,
        )
        self.arm = kinematics.simulate_arm("reach", repetitions=1, rate=50.0, rest=1.0)
        # The arm pipeline on the simulation's true orientations: calibration, segments, angles.
        self.arm_q = {k: r.quat for k, r in self.arm.recordings.items()}
        self.arm_cal = kinematics.calibrate_static(self.arm_q, self.arm.still, forward=[1.0, 0.0, 0.0])
        self.arm_seg = self.arm_cal.segments(self.arm_q)
        self.arm_kin = kinematics.arm_kinematics(self.arm_seg, self.arm.model)
        self.six = np.array(
            [[0, 0, 9.81], [0, 0, -9.81], [0, 9.81, 0], [0, -9.81, 0], [9.81, 0, 0], [-9.81, 0, 0.0]]
        )
        self.speed = np.abs(np.sin(np.linspace(0, np.pi, 200)))
        self.pos = np.cumsum(rng.normal(0, 0.01, (n, 3)), axis=0)


@dataclass
class Entry:
    """One baseline call; ``quat_out`` a regex of result paths holding unit quaternions."""

    build: Callable[[Fixtures], tuple[Callable[..., Any], list[Any], dict[str, Any]]]
    quat_out: str | None = None
    extra_names: tuple[str, ...] = ()
    #: Calls to repeat with each hostile mutation in a child process only (all are).
    slots: tuple[int | str, ...] | None = None

    def names(self, fn: Callable[..., Any], args: list[Any], kwargs: dict[str, Any]) -> list[str]:
        try:
            params = list(inspect.signature(fn).parameters)
        except (TypeError, ValueError):
            params = []
        return params[: len(args)] + list(kwargs)


def call(
    fn: Callable[..., Any], *args: Any, **kwargs: Any
) -> tuple[Callable[..., Any], list[Any], dict[str, Any]]:
    """The call ``fn(*args, **kwargs)``, with every further parameter that has a number, bool,
    string or None default passed at that default, so that it is fuzzed too (the call is the
    same)."""
    return fn, list(args), {**_defaults(fn, len(args), kwargs), **kwargs}


def _defaults(fn: Callable[..., Any], given: int, kwargs: dict[str, Any]) -> dict[str, Any]:
    try:
        params = list(inspect.signature(fn).parameters.values())
    except (TypeError, ValueError):
        return {}
    kinds = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    return {
        p.name: p.default
        for p in params[given:]
        if p.kind in kinds
        and p.name not in kwargs
        and (p.default is None or isinstance(p.default, (bool, int, float, str)))
    }


def settings_call(run: Callable[..., Any], defaults: dict[str, Any]) -> Callable[..., Any]:
    """``run(**settings)`` with a signature that lists every setting at its default, so that
    :func:`call` passes each one and the fuzz draws it (the settings of a filter or a
    settings class, which take them by keyword)."""

    def fn(**kw: Any) -> Any:
        return run(**kw)

    fn.__signature__ = inspect.Signature(  # type: ignore[attr-defined]
        [inspect.Parameter(k, inspect.Parameter.KEYWORD_ONLY, default=v) for k, v in defaults.items()]
    )
    return fn


def filter_settings(name: str, f: Fixtures) -> tuple[Callable[..., Any], list[Any], dict[str, Any]]:
    """Filter ``name`` built with every one of its settings, then run on the fixtures."""
    cls = getattr(imuflow, name)
    return call(settings_call(lambda **kw: cls(**kw).run(f.g, f.a, f.m, rate=100.0), dict(cls().settings)))


def track_settings(
    cls: Any, f: Fixtures, stream: bool = False
) -> tuple[Callable[..., Any], list[Any], dict[str, Any]]:
    """``position.track`` (or, with ``stream``, ``position.Tracker``) with a ``Detector`` or
    ``EskfSettings`` built with every field."""
    key = "detector" if cls is position.Detector else "eskf"
    defaults = {fl.name: getattr(cls(), fl.name) for fl in dataclasses.fields(cls)}
    run = track_stream if stream else position.track
    g, a = f.walk_rec.gyr, f.walk_rec.acc
    return call(settings_call(lambda **kw: run(g, a, rate=100.0, **{key: cls(**kw)}), defaults))


def two_updates(gyr: Any, acc: Any, mag: Any, **kw: Any) -> list[Any]:
    """``ComplementaryFilter.update`` over two chunks (the fuzzed arguments go into both)."""
    cf = imuflow.ComplementaryFilter()
    if isinstance(gyr, np.ndarray) and isinstance(acc, np.ndarray) and gyr.ndim == acc.ndim == 2:
        h = len(acc) // 2
        m = [mag[:h], mag[h:]] if isinstance(mag, np.ndarray) and mag.ndim == 2 else [mag, mag]
        return [cf.update(gyr[:h], acc[:h], m[0], **kw), cf.update(gyr[h:], acc[h:], m[1], **kw)]
    return [cf.update(gyr, acc, mag, **kw)]


def stacked_window(gyr: Any, acc: Any, *, i: Any, **kw: Any) -> Any:
    """Two stacked windows through ``Madgwick.run_stacked``, and one of them taken out."""
    g = np.stack([gyr, gyr]) if isinstance(gyr, np.ndarray) and gyr.ndim == 2 else gyr
    a = np.stack([acc, acc]) if isinstance(acc, np.ndarray) and acc.ndim == 2 else acc
    return imuflow.Madgwick().run_stacked(g, a, **kw).window(i)


def track_stream(gyr: Any, acc: Any, **kw: Any) -> list[Any]:
    """``position.Tracker`` over two chunks and its end (the fuzzed arguments go into them)."""
    tr = position.Tracker(**kw)
    if isinstance(gyr, np.ndarray) and isinstance(acc, np.ndarray) and gyr.ndim == acc.ndim == 2:
        h = len(acc) // 2
        parts = [tr.update(gyr[:h], acc[:h]), tr.update(gyr[h:], acc[h:])]
    else:
        parts = [tr.update(gyr, acc)]
    return [*parts, tr.finish()]


Q = r"(\[\d+\])?"  # a quaternion result (or one element of a tuple of them)

TABLE: dict[str, Entry] = {
    # ---- rotation
    "rotation.multiply": Entry(lambda f: call(rotation.multiply, f.q, f.q2)),
    "rotation.conjugate": Entry(lambda f: call(rotation.conjugate, f.q)),
    "rotation.inverse": Entry(lambda f: call(rotation.inverse, f.q)),
    "rotation.normalize": Entry(lambda f: call(rotation.normalize, f.q), quat_out=""),
    "rotation.canonical": Entry(lambda f: call(rotation.canonical, f.q), quat_out=""),
    "rotation.rotate": Entry(lambda f: call(rotation.rotate, f.q, f.v, False)),
    "rotation.relative": Entry(lambda f: call(rotation.relative, f.q, f.q2), quat_out=""),
    "rotation.angle_between": Entry(lambda f: call(rotation.angle_between, f.q, f.q2)),
    "rotation.slerp": Entry(lambda f: call(rotation.slerp, f.q, f.q2, f.t), quat_out=""),
    # Flips signs only (no normalisation, documented): no unit-norm check.
    "rotation.make_continuous": Entry(lambda f: call(rotation.make_continuous, f.q)),
    "rotation.mean": Entry(lambda f: call(rotation.mean, f.q, np.ones(f.n)), quat_out=""),
    "rotation.rx": Entry(lambda f: call(rotation.rx, f.ang, False)),
    "rotation.ry": Entry(lambda f: call(rotation.ry, f.ang, False)),
    "rotation.rz": Entry(lambda f: call(rotation.rz, f.ang, True)),
    "rotation.rot2d": Entry(lambda f: call(rotation.rot2d, f.ang, False)),
    "rotation.to_matrix": Entry(lambda f: call(rotation.to_matrix, f.q)),
    "rotation.from_matrix": Entry(lambda f: call(rotation.from_matrix, f.mat, 1e-6), quat_out=""),
    "rotation.from_euler": Entry(lambda f: call(rotation.from_euler, "ZYX", f.v, False), quat_out=""),
    "rotation.singularity_distance": Entry(
        lambda f: call(rotation.singularity_distance, rotation.to_euler(f.q, "ZYX"), "ZYX")
    ),
    "rotation.to_euler": Entry(lambda f: call(rotation.to_euler, f.q, "xyz", False, True)),
    "rotation.from_rotvec": Entry(lambda f: call(rotation.from_rotvec, f.v, False), quat_out=""),
    "rotation.to_rotvec": Entry(lambda f: call(rotation.to_rotvec, f.q, False)),
    "rotation.from_axis_angle": Entry(
        lambda f: call(rotation.from_axis_angle, f.v, f.ang, False), quat_out=""
    ),
    "rotation.to_axis_angle": Entry(lambda f: call(rotation.to_axis_angle, f.q, False)),
    "rotation.to_scipy": Entry(lambda f: call(rotation.to_scipy, f.q)),
    "rotation.from_scipy": Entry(lambda f: call(rotation.from_scipy, rotation.to_scipy(f.q)), quat_out=""),
    "rotation.align_vectors": Entry(
        lambda f: call(rotation.align_vectors, f.v, rotation.rotate(f.q[0], f.v), np.ones(f.n)),
        quat_out=r"\.quat",
    ),
    "rotation.resample": Entry(lambda f: call(rotation.resample, f.t, f.q, f.t[1:-1] + 0.004), quat_out=""),
    "rotation.approx_equal": Entry(lambda f: call(rotation.approx_equal, f.q, f.q2, 1e-8, False)),
    # ---- orientation
    "orientation.tilt_from_accel": Entry(lambda f: call(orientation.tilt_from_accel, f.a, "ENU")),
    "orientation.heading_from_mag": Entry(
        lambda f: call(orientation.heading_from_mag, f.m, f.ang * 0.1, f.ang * 0.05, "ENU")
    ),
    "orientation.from_accel_mag": Entry(
        lambda f: call(orientation.from_accel_mag, f.a, f.m, "NED"), quat_out=""
    ),
    # ---- metrics
    "metrics.error_quat": Entry(lambda f: call(metrics.error_quat, f.q, f.q2), quat_out=""),
    "metrics.total_error": Entry(lambda f: call(metrics.total_error, f.q, f.q2, False)),
    "metrics.heading_error": Entry(lambda f: call(metrics.heading_error, f.q, f.q2, True)),
    "metrics.inclination_error": Entry(lambda f: call(metrics.inclination_error, f.q, f.q2, False)),
    "metrics.error_series": Entry(lambda f: call(metrics.error_series, f.q, f.q2, False)),
    "metrics.euler_errors": Entry(lambda f: call(metrics.euler_errors, f.q, f.q2, "ZYX", False, True)),
    "metrics.heading_offset": Entry(lambda f: call(metrics.heading_offset, f.q, f.q2, np.ones(f.n, bool))),
    "metrics.remove_heading_offset": Entry(
        lambda f: call(metrics.remove_heading_offset, f.q, f.q2), quat_out=r"\[0\]"
    ),
    "metrics.broad_errors": Entry(lambda f: call(metrics.broad_errors, f.q, f.q2, np.ones(f.n, bool))),
    "metrics.scored_errors": Entry(lambda f: call(metrics.scored_errors, f.q, f.q2, remove_heading=True)),
    "metrics.rmse": Entry(lambda f: call(metrics.rmse, f.ang)),
    "metrics.statistic": Entry(lambda f: call(metrics.statistic, f.ang, "rmse")),
    "metrics.check_statistic": Entry(lambda f: call(metrics.check_statistic, "p90")),
    "metrics.percentiles": Entry(lambda f: call(metrics.percentiles, np.abs(f.ang), (50.0, 90.0))),
    "metrics.group_means": Entry(
        lambda f: call(metrics.group_means, {"a": 1.0, "b": 2.0}, {"g": ["a", "b"]})
    ),
    # ---- sensors
    "sensors.allan_deviation": Entry(lambda f: call(sensors.allan_deviation, f.g, 100.0, per_decade=5)),
    "sensors.gyro_bias": Entry(
        lambda f: call(sensors.gyro_bias, f.still.gyr, 50.0, window=0.5, threshold=0.05)
    ),
    "sensors.accelerometer_calibration": Entry(
        lambda f: call(sensors.accelerometer_calibration, f.six, 9.81)
    ),
    "sensors.magnetometer_calibration": Entry(
        lambda f: call(sensors.magnetometer_calibration, f.v * 40.0, 40.0)
    ),
    "sensors.check_sensor": Entry(
        lambda f: call(sensors.check_sensor, sensors.Datasheet(acc_range=16.0), session=600.0, max_rate=8.7),
    ),
    # ---- simulate
    "simulate.stationary": Entry(
        lambda f: call(simulate.stationary, 1.0, 50.0, quat=f.q[0], pos=f.v[0]), quat_out=r"\.quat"
    ),
    "simulate.seed_fig8": Entry(
        lambda f: call(simulate.seed_fig8, 10.0, 50.0, amplitude=1.0, period=4.0, rest=1.0, initial=f.q[0]),
        quat_out=r"\.quat",
    ),
    "simulate.random_motion": Entry(
        lambda f: call(
            simulate.random_motion,
            1.0,
            50.0,
            seed=3,
            peak_rate=3.0,
            peak_acc=5.0,
            bandwidth=2.0,
            components=4,
        ),
        quat_out=r"\.quat",
    ),
    "simulate.concatenate": Entry(
        lambda f: call(simulate.concatenate, f.motion, f.motion, name="x"), quat_out=r"\.quat"
    ),
    "simulate.ideal": Entry(lambda f: call(simulate.ideal, f.motion, frame="ENU", gravity=9.81)),
    "simulate.simulate": Entry(
        lambda f: call(simulate.simulate, f.motion, None, seed=4, gravity=9.81), quat_out=r"\.quat"
    ),
    "simulate.from_motion": Entry(
        lambda f: call(simulate.from_motion, f.motion.quat, f.motion.pos, 50.0, seed=5, gravity=9.81),
        quat_out=r"\.quat",
    ),
    # ---- every setting of the filters and of the position tracker, each at its default
    **{
        f"{name}.settings": Entry(lambda f, name=name: filter_settings(name, f), quat_out=r"\.quat")
        for name in ("ComplementaryFilter", "KalmanFilter", "Madgwick", "Mahony", "OfflineEstimator")
    },
    "position.Detector": Entry(lambda f: track_settings(position.Detector, f)),
    "position.EskfSettings": Entry(lambda f: track_settings(position.EskfSettings, f)),
    # the stream takes every detector setting too (stride_periods, its default, since the twelfth session)
    "position.Tracker.detector": Entry(
        lambda f: track_settings(position.Detector, f, stream=True), quat_out=r"\[\d+\]\.quat"
    ),
    # ---- filters' methods with every optional argument (rate given: dt, timestamps and q0 are drawn)
    **{
        f"{name}.run": Entry(
            lambda f, name=name: call(getattr(imuflow, name)().run, f.g, f.a, f.m, rate=100.0),
            quat_out=r"\.quat",
        )
        for name in ("ComplementaryFilter", "KalmanFilter", "Madgwick", "Mahony", "OfflineEstimator")
    },
    "ComplementaryFilter.update": Entry(
        lambda f: call(two_updates, f.g, f.a, f.m, rate=100.0), quat_out=r"\[\d\]\.quat"
    ),
    "Madgwick.run_stacked": Entry(
        lambda f: call(stacked_window, f.g, f.a, rate=100.0, i=1), quat_out=r"\.quat"
    ),
    "FilterResult.euler": Entry(
        lambda f: call(imuflow.ComplementaryFilter().run(f.g, f.a, f.m, rate=100.0).euler, "ZYX")
    ),
    # ---- filters (constructors with a setting, and run)
    "ComplementaryFilter": Entry(
        lambda f: call(
            lambda gyr, acc, mag, rate, tau_acc: imuflow.ComplementaryFilter(tau_acc=tau_acc).run(
                gyr, acc, mag, rate=rate
            ),
            f.g,
            f.a,
            f.m,
            100.0,
            3.0,
        ),
        quat_out=r"\.quat",
    ),
    "EulerComplementaryFilter": Entry(
        lambda f: call(
            lambda gyr, acc, mag, dt: imuflow.EulerComplementaryFilter().run(gyr, acc, mag, dt=dt),
            f.g,
            f.a,
            f.m,
            0.01,
        ),
        quat_out=r"\.quat",
    ),
    "GyroIntegrator": Entry(
        lambda f: call(
            lambda gyr, acc, timestamps: imuflow.GyroIntegrator().run(gyr, acc, timestamps=timestamps),
            f.g,
            f.a,
            f.t,
        ),
        quat_out=r"\.quat",
    ),
    "KalmanFilter": Entry(
        lambda f: call(
            lambda gyr, acc, mag, rate, gyr_noise: imuflow.KalmanFilter(gyr_noise=gyr_noise).run(
                gyr, acc, mag, rate=rate
            ),
            f.g,
            f.a,
            f.m,
            100.0,
            0.005,
        ),
        quat_out=r"\.quat",
    ),
    "Madgwick": Entry(
        lambda f: call(
            lambda gyr, acc, rate, beta: imuflow.Madgwick(beta=beta).run(gyr, acc, rate=rate),
            f.g,
            f.a,
            100.0,
            0.1,
        ),
        quat_out=r"\.quat",
    ),
    "Mahony": Entry(
        lambda f: call(
            lambda gyr, acc, mag, q0, kp: imuflow.Mahony(kp=kp).run(gyr, acc, mag, rate=100.0, q0=q0),
            f.g,
            f.a,
            f.m,
            f.q[0],
            0.3,
        ),
        quat_out=r"\.quat",
    ),
    "OfflineEstimator": Entry(
        lambda f: call(
            lambda gyr, acc, mag, rate, tau_acc: imuflow.OfflineEstimator(tau_acc=tau_acc).run(
                gyr, acc, mag, rate=rate
            ),
            f.g,
            f.a,
            f.m,
            100.0,
            1.5,
        ),
        quat_out=r"\.quat",
    ),
    "run_many": Entry(lambda f: call(imuflow.run_many, imuflow.ComplementaryFilter(), [f.rec, f.rec])),
    "set_num_threads": Entry(lambda f: call(imuflow.set_num_threads, 1)),
    "num_threads": Entry(lambda f: call(imuflow.num_threads)),
    # ---- position
    "position.remove_gravity": Entry(lambda f: call(position.remove_gravity, f.q, f.a, gravity=9.81)),
    "position.integrate": Entry(lambda f: call(position.integrate, f.v, rate=100.0, v0=f.v[0])),
    "position.detect": Entry(lambda f: call(position.detect, f.g, f.a, rate=100.0, kind="shoe")),
    "position.distance": Entry(lambda f: call(position.distance, f.pos)),
    "position.position_errors": Entry(lambda f: call(position.position_errors, f.pos, f.pos[::-1].copy())),
    "position.align_heading": Entry(lambda f: call(position.align_heading, f.pos, f.pos[::-1].copy())),
    "position.average_rmse": Entry(lambda f: call(position.average_rmse, [f.pos], [f.pos[::-1].copy()])),
    "position.summary": Entry(lambda f: call(position.summary, f.pos, f.pos[::-1].copy())),
    "position.repair_timestamps": Entry(lambda f: call(position.repair_timestamps, np.arange(60) * 10_000)),
    "position.simulate_walk": Entry(
        lambda f: call(position.simulate_walk, 2, 100.0, stride_length=1.4, stride_time=1.1, rest=1.0),
        quat_out=r"\.quat",
    ),
    "position.track": Entry(
        lambda f: call(
            position.track,
            f.walk_rec.gyr,
            f.walk_rec.acc,
            rate=100.0,
            detector=position.Detector(),
            eskf=position.EskfSettings(),
        )
    ),
    "position.track_many": Entry(lambda f: call(position.track_many, [f.rec, f.rec])),
    "position.Tracker": Entry(
        lambda f: call(
            track_stream, f.walk_rec.gyr, f.walk_rec.acc, rate=100.0, detector=position.Detector()
        ),
        quat_out=r"\[\d+\]\.quat",
    ),
    # ---- datasets (read_broad_file: on the hostile files of fuzz_files.py)
    "datasets.set_cache_size": Entry(lambda f: call(imuflow.datasets.set_cache_size, 1 << 30)),
    # ---- the arm pipeline (fixtures: a simulated reach and its static calibration)
    "kinematics.still_window": Entry(lambda f: call(kinematics.still_window, f.arm.recordings, 1.0)),
    "kinematics.orientations": Entry(
        lambda f: call(kinematics.orientations, f.arm.recordings), quat_out=r"\['\w+'\]"
    ),
    "kinematics.calibrate_static": Entry(
        lambda f: call(kinematics.calibrate_static, f.arm_q, f.arm.still, forward=np.array([1.0, 0.0, 0.0]))
    ),
    "kinematics.calibrate": Entry(
        lambda f: call(kinematics.calibrate, f.arm.recordings, f.arm_q, forward=np.array([1.0, 0.0, 0.0]))
    ),
    "kinematics.arm_kinematics": Entry(lambda f: call(kinematics.arm_kinematics, f.arm_seg, f.arm.model)),
    "kinematics.forward_kinematics": Entry(
        lambda f: call(
            kinematics.forward_kinematics,
            f.arm.model,
            f.arm_seg["trunk"],
            f.arm_seg["upper_arm"],
            f.arm_seg["forearm"],
            f.arm_seg["hand"],
        )
    ),
    "kinematics.planar_kinematics": Entry(
        lambda f: call(kinematics.planar_kinematics, f.arm.model, f.ang, f.ang[::-1].copy(), f.ang * 0.5)
    ),
    "kinematics.range_of_motion": Entry(lambda f: call(kinematics.range_of_motion, f.arm_kin.elbow.angles)),
    "kinematics.relative_heading": Entry(
        lambda f: call(kinematics.relative_heading, f.arm_q["upper_arm"], f.arm_q["forearm"], f.arm_cal)
    ),
    "kinematics.align_elbow_heading": Entry(
        lambda f: call(kinematics.align_elbow_heading, f.arm_q, f.arm_cal), quat_out=r"\[0\]\['\w+'\]"
    ),
    "kinematics.task_metrics": Entry(lambda f: call(kinematics.task_metrics, f.arm_kin, 50.0)),
    # ---- kinematics
    "kinematics.path_length": Entry(lambda f: call(kinematics.path_length, f.pos)),
    "kinematics.reach_extent": Entry(lambda f: call(kinematics.reach_extent, f.pos, f.v[0])),
    "kinematics.ldlj": Entry(lambda f: call(kinematics.ldlj, np.tile(f.speed[:, None], (1, 3)), 100.0)),
    "kinematics.sparc": Entry(
        lambda f: call(kinematics.sparc, f.speed, 100.0, max_frequency=10.0, threshold=0.05)
    ),
    "kinematics.movement_time": Entry(
        lambda f: call(kinematics.movement_time, f.speed, 100.0, fraction=0.05)
    ),
    "kinematics.repetitions": Entry(lambda f: call(kinematics.repetitions, f.speed, prominence=0.1)),
    "kinematics.upright_trunk": Entry(
        lambda f: call(kinematics.upright_trunk, np.array([0.0, 1.0, 0.0])), quat_out=""
    ),
    "kinematics.pose_segments": Entry(lambda f: call(kinematics.pose_segments, "t", side="left")),
    "kinematics.joint_angles": Entry(
        lambda f: call(kinematics.joint_angles, "elbow", f.q, f.q2, side="right")
    ),
    "kinematics.segment_from_angles": Entry(
        lambda f: call(kinematics.segment_from_angles, "elbow", f.q, f.v * 0.3, side="right"), quat_out=""
    ),
    "kinematics.elbow_axis": Entry(
        lambda f: call(kinematics.elbow_axis, f.q, f.q2, f.v[0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0])
    ),
    "kinematics.hinge_angle": Entry(
        lambda f: call(kinematics.hinge_angle, f.q, f.q2, f.v[0], f.v[1], heading_window=5)
    ),
    "kinematics.two_dof_angles": Entry(
        lambda f: call(kinematics.two_dof_angles, f.q, f.q2, f.v[0], f.v[1], zero=slice(0, 2), rate=100.0)
    ),
    "kinematics.spherical_angles": Entry(
        lambda f: call(kinematics.spherical_angles, f.q, f.q2, delta=0.3, seq="ZXY")
    ),
    "kinematics.hinge_axis": Entry(
        lambda f: call(kinematics.hinge_axis, f.g * 10, f.g[::-1] * 10, min_rate=0.2, q1=f.q, q2=f.q2)
    ),
    "kinematics.simulate_arm": Entry(
        lambda f: call(kinematics.simulate_arm, "reach", repetitions=1, rate=50.0, rest=1.0, move_time=1.0)
    ),
}


#: Public names the fuzzer does not call, with the reason (each is reviewed; shrink this list).
NOT_CALLED: dict[str, str] = {
    # Classes of results, settings and errors: built by the functions above (and fuzzed there).
    **{
        n: "a result, settings or error class"
        for n in (
            "FilterResult",
            "FilterState",
            "Estimator",
            "SettingValue",
            "FILTERS",
            "GAP_FACTOR",
            "BroadErrors",
            "ErrorSeries",
            "ScoredErrors",
            "STATISTICS",
            "AccelerometerCalibration",
            "AllanDeviation",
            "Check",
            "Datasheet",
            "GyroCalibration",
            "MagnetometerCalibration",
            "NoiseTerms",
            "SelectionReport",
            "Disturbance",
            "IdealSignals",
            "ImuErrors",
            "MagneticField",
            "Motion",
            "SensorErrors",
            "Detection",
            "Detector",
            "EskfSettings",
            "Strides",
            "TrackChunk",
            "TrackResult",
            "Walk",
            "ArmKinematics",
            "ArmModel",
            "ArmPositions",
            "ArmSimulation",
            "Calibration",
            "ElbowAxis",
            "Heading",
            "HingeAngle",
            "HingeAxis",
            "JointAngles",
            "TwoDofAngles",
            "RangeOfMotion",
            "Repetition",
            "TaskMetrics",
            "DEFAULT_GIMBAL_TOL",
            "DEFAULT_HEADING_WINDOW",
            "JOINTS",
            "SEGMENTS",
            "Alignment",
            "BroadDataset",
            "Dataset",
            "DatasetError",
            "DatasetReader",
            "InMemoryDataset",
            "ENV_DIR",
            "ArgumentError",
            "DTypeError",
            "FileFormatError",
            "ImuflowError",
            "NonFiniteError",
            "NotOrthonormalError",
            "SequenceError",
            "ShapeError",
            "TimestampError",
            "ZeroNormError",
            "__version__",
        )
    },
    **{n: "a constant" for n in ("ENV_CACHE", "READERS", "DPS", "G", "UG")},
    # Whole-dataset functions: not fuzzed here yet (broken files: tests/test_datasets.py).
    **{
        n: "reads a dataset's folder: not fuzzed yet (broken files: tests/test_datasets.py)"
        for n in (
            "load_broad",
            "load_broad_trial",
            "open_dataset",
            "broad_dir",
            "available_datasets",
            "clear_cache",
        )
    },
    # Needs a functional movement of its own (a pure hinge): tests/test_kinematics_functional*.
    "calibrate_functional": "needs a hinge movement of its own (tests/test_kinematics*.py)",
    "set_simd": "changes a process-wide switch (tested in the core's simd.rs and tests/test_lanes.py)",
    # Warnings are raised by the readers, never called.
    **{
        n: "a warning class"
        for n in (
            "GapWarning",
            "ImuflowWarning",
            "MissingDataWarning",
            "TimestampWarning",
            "TruncatedWarning",
            "UnitWarning",
        )
    },
    "StackedResult": "a result class",
    # Folder-level orchestration: run_batch on hostile files in tests/fuzz/fuzz_files.py; the
    # rest are its parts and result types (bad files and dead workers: tests/test_batch.py).
    **{
        n: "parts and results of batch.run_batch (fuzzed on hostile files in fuzz_files.py)"
        for n in (
            "batch.BatchReport",
            "batch.Job",
            "batch.Outcome",
            "batch.collect",
            "batch.plan",
            "batch.run_job",
        )
    },
    # The readers are fuzzed on hostile files (fuzz_files.CALLS); these are no readers.
    **{
        n: "a format registry or result type, no reader (the readers: fuzz_files.CALLS)"
        for n in ("io.FORMATS", "io.Format", "io.ResultFile", "io.formats")
    },
    **{
        n: "a writer: full disks and read-only folders are tests/test_batch.py's fault tests"
        for n in ("io.write", "io.write_result")
    },
    "simd_level": "no arguments",
}


#: Entries that test the harness itself (never public).
HARNESS: dict[str, Entry] = {
    "__abort__": Entry(lambda f: call(os.abort)),
    "__hang__": Entry(lambda f: call(time.sleep, 600)),
}
