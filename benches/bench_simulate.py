"""Benchmark: simulating 9-axis IMU data with the full error model, against peers.

Peers measured in the same process: a vectorised NumPy/scipy implementation of the same chain
(ideal signals by scipy's Rotation, first-order filters by ``scipy.signal.lfilter``) and
``ahrs.Sensors`` (ideal signals + white noise only). Prints ns/sample and ratios; asserts nothing.

    python benches/bench_simulate.py [N]
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

import imuflow
from imuflow import simulate as sim


def best(fn: Callable[[], Any], repeat: int = 3) -> float:
    t = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    return min(t)


def full_errors() -> sim.ImuErrors:
    e = (
        sim.ImuErrors()
    )  # MEMS: bias, turn-on, Gauss–Markov, noise, scale, misalignment, range, LSB, bandwidth
    e.gyr.random_walk = 1e-5
    e.acc.random_walk = 1e-4
    e.hard_iron = (10.0, -5.0, 3.0)
    e.soft_iron = [[1.1, 0.05, 0], [0.05, 0.95, 0], [0, 0, 1.0]]
    e.disturbances = [sim.Disturbance(10.0, 20.0, (0.0, 30.0, 0.0))]
    e.drop_probability = 1e-3
    e.jitter = 1e-4
    return e


def numpy_reference(m: sim.Motion, e: sim.ImuErrors, seed: int = 0) -> tuple[np.ndarray, ...]:
    """The same chain, vectorised: what one writes without imuflow."""
    from scipy.signal import lfilter
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    r = Rotation.from_quat(np.concatenate([m.quat[:, 1:], m.quat[:, :1]], axis=1))
    nxt = Rotation.from_quat(np.r_[m.next_quat[1:], m.next_quat[:1]])
    r_next = Rotation.concatenate([r[1:], nxt])
    gyr = (r.inv() * r_next).as_rotvec() * m.rate
    acc = r.inv().apply(m.acc - [0, 0, -9.81])
    f = sim.MagneticField()
    mg = f.strength * np.array([0.0, np.cos(f.dip), -np.sin(f.dip)])
    mag = r.inv().apply(mg) @ np.asarray(e.soft_iron).T + e.hard_iron
    out = []
    dt = 1 / m.rate
    for x, s in ((gyr, e.gyr), (acc, e.acc), (mag, e.mag)):
        if np.isfinite(s.bandwidth):
            a = 1 - np.exp(-2 * np.pi * s.bandwidth * dt)
            x, _ = lfilter([a], [1, a - 1], x, axis=0, zi=((1 - a) * x[:1]))
        mat = (
            np.eye(3) + np.diag(s.scale_sd * rng.normal(size=3)) + s.misalignment_sd * rng.normal(size=(3, 3))
        )
        y = x @ mat.T + s.bias_sd * rng.normal(size=3)
        if s.bias_instability > 0:
            phi = np.exp(-dt / s.bias_tau)
            w = s.bias_instability * np.sqrt(1 - phi**2) * rng.normal(size=x.shape)
            y += lfilter([1.0], [1, -phi], w, axis=0)
        if s.random_walk > 0:
            y += np.cumsum(s.random_walk * np.sqrt(dt) * rng.normal(size=x.shape), axis=0)
        y += s.noise_density * np.sqrt(m.rate) * rng.normal(size=x.shape)
        if s.resolution > 0:
            y = np.round(y / s.resolution) * s.resolution
        out.append(np.clip(y, -s.range, s.range))
    return tuple(out)


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000
    imuflow.set_num_threads(1)  # one thread unless a row says otherwise (the default is all cores)
    rate = 100.0
    m = sim.random_motion(n / rate, rate, seed=1)
    e = full_errors()
    rows: list[tuple[str, int, float]] = []
    rows.append(("imuflow random_motion (truth)", n, best(lambda: sim.random_motion(n / rate, rate, seed=1))))
    rows.append(("imuflow simulate, ideal", n, best(lambda: sim.simulate(m, sim.ImuErrors.ideal()))))
    t_full = best(lambda: sim.simulate(m, e, seed=0))
    rows.append(("imuflow simulate, full error model", n, t_full))
    imuflow.set_num_threads(2)
    rows.append(("imuflow simulate, full, 2 threads", n, best(lambda: sim.simulate(m, e, seed=0))))
    imuflow.set_num_threads(1)
    rows.append(("NumPy/scipy same chain", n, best(lambda: numpy_reference(m, e))))
    try:
        from ahrs import Sensors

        k = min(n, 100_000)
        q = m.quat[:k]
        rows.append(("ahrs.Sensors (noise only)", k, best(lambda: Sensors(quaternions=q, freq=rate), 1)))
    except ImportError:
        pass
    base = t_full / n
    print(f"{'what':40s} {'N':>9s} {'time (s)':>10s} {'ns/sample':>10s} {'× imuflow full':>15s}")
    for name, k, t in rows:
        print(f"{name:40s} {k:9d} {t:10.4f} {t / k * 1e9:10.1f} {t / k / base:15.2f}")


if __name__ == "__main__":
    main()
