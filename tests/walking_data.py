"""Readers of the walking recordings in ``../shared/data/walking`` for tests and benches.

Not a general file reader: each function reads one known file layout and converts units to SI
(deg/s → rad/s, g → m/s², mm → m). The directory comes from ``$IMUFLOW_WALKING_DIR`` or
``../shared/data/walking`` beside the repository; functions return ``None`` when it is absent.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

G = 9.81
ROOT = Path(__file__).resolve().parents[1]


def walking_dir() -> Path | None:
    p = Path(os.environ.get("IMUFLOW_WALKING_DIR", ROOT.parent / "shared" / "data" / "walking"))
    return p if p.is_dir() else None


def broad_file(trial: str = "14_") -> Path | None:
    d = Path(os.environ.get("IMUFLOW_BROAD_DIR", ROOT.parent / "shared" / "data" / "broad"))
    if not d.is_dir():
        return None
    hits = sorted(d.glob(f"{trial}*.hdf5"))
    return hits[0] if hits else None


def load_xio() -> dict[str, Any] | None:
    """x-io short walk: ``t`` (s, raw, with its repeated rows), ``gyr`` rad/s, ``acc`` m/s²."""
    d = walking_dir()
    if d is None or not (d / "xio" / "short_walk.csv").is_file():
        return None
    a = np.loadtxt(d / "xio" / "short_walk.csv", delimiter=",", skiprows=1)
    return {"t": a[:, 0], "gyr": np.radians(a[:, 1:4]), "acc": a[:, 4:7] * G, "rate": 400.0}


def load_gaitmap() -> dict[str, Any] | None:
    """gaitmap example: per foot ``gyr`` rad/s, ``acc`` m/s² at 204.8 Hz, heel marker ``heel``
    (m, 100 Hz, synchronised), and the mocap stride events (IMU samples)."""
    d = walking_dir()
    if d is None or not (d / "gaitmap" / "imu_sample.csv").is_file():
        return None
    g = d / "gaitmap"
    with open(g / "imu_sample.csv") as f:
        sensors = f.readline().strip().split(",")[1:]
        axes = f.readline().strip().split(",")[1:]
    imu = np.loadtxt(g / "imu_sample.csv", delimiter=",", skiprows=2)[:, 1:]
    with open(g / "mocap_sample.csv") as f:
        markers = f.readline().strip().split(",")[1:]
        maxes = f.readline().strip().split(",")[1:]
    mocap = np.loadtxt(g / "mocap_sample.csv", delimiter=",", skiprows=2)[:, 1:] / 1000.0
    ev = np.genfromtxt(g / "stride_events_sample.csv", delimiter=",", names=True, dtype=None, encoding=None)
    out: dict[str, Any] = {"rate": 204.8, "mocap_rate": 100.0}
    for foot, sensor, heel in (("left", "left_sensor", "L_FCC"), ("right", "right_sensor", "R_FCC")):

        def col(name: str, sensor: str = sensor) -> np.ndarray:
            k = next(
                i for i, (s, a) in enumerate(zip(sensors, axes, strict=True)) if s == sensor and a == name
            )
            return imu[:, k]

        acc = np.column_stack([col("acc_x"), col("acc_y"), col("acc_z")])
        gyr = np.radians(np.column_stack([col("gyr_x"), col("gyr_y"), col("gyr_z")]))
        hcols = [i for i, (m, a) in enumerate(zip(markers, maxes, strict=True)) if m == heel]
        hcols = sorted(hcols, key=lambda i: maxes[i])
        sel = ev[ev["foot"] == foot]
        out[foot] = {
            "gyr": gyr,
            "acc": acc,
            "heel": mocap[:, hcols],
            "start": sel["start"].astype(int),
            "end": sel["end"].astype(int),
        }
    return out


def load_broad(trial: str = "14_") -> dict[str, Any] | None:
    """A BROAD trial: ``gyr``, ``acc``, ``mag``, ``opt_pos`` (m), ``movement``, ``rate``."""
    p = broad_file(trial)
    if p is None:
        return None
    import h5py

    with h5py.File(p) as f:
        out = {k: np.asarray(f[k]) for k in ("imu_gyr", "imu_acc", "imu_mag", "opt_pos", "movement")}
        out["rate"] = float(f.attrs["sampling_rate"])
    return out


def heel_at_imu(heel: np.ndarray, n: int, rate: float, mocap_rate: float) -> np.ndarray:
    """The heel marker interpolated at the IMU sample times (NaN outside the recording)."""
    tm = np.arange(len(heel)) / mocap_rate
    ti = np.arange(n) / rate
    return np.column_stack([np.interp(ti, tm, heel[:, j], left=np.nan, right=np.nan) for j in range(3)])


def waving_wrist(turn: float) -> tuple[np.ndarray, np.ndarray]:
    """A simulated wrist waving for 30 s at 100 Hz (no periodic stance): ``gyr`` rad/s, ``acc``
    m/s²; ``turn`` rad/s is the mean rate about z (3: never still; 1: quiet instants)."""
    rng = np.random.default_rng(1)
    n, rate = 3000, 100.0
    t = np.arange(n) / rate
    gyr = np.column_stack([2.5 * np.sin(2 * t), 3.0 * np.cos(1.3 * t), turn + np.sin(t)])
    gyr += rng.normal(0, 0.05, gyr.shape)
    acc = np.tile([0.0, 0.0, 9.81], (n, 1)) + np.column_stack([4 * np.sin(3 * t), 3 * np.cos(2 * t), 0 * t])
    return gyr, acc
