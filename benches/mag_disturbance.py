"""Several sensors in one disturbed room: does each sensor's heading stay consistent with its
neighbours' when its own field is wrong for a while? (issue 25)

Simulated (:mod:`imuflow.simulate`, typical MEMS errors): ``--sensors`` sensors, each with its
own smooth random motion (10 s rest, ``--length`` s of motion, 10 s rest), in the Earth's field
(dip 66°). Every sensor but the first meets ``--per-sensor`` local disturbances at random
times, each 20–90 s long, of two kinds drawn at random:

* ``heading``: the field turned about the vertical by 30–90° (either way), its norm and dip
  unchanged — invisible to a norm/dip test, as near large steel structures;
* ``magnet``: a field of 0.3–1.5× the Earth's, in a random direction, added (norm and dip move).

Scores (degrees, after the first 10 s): the orientation RMSE of each sensor (mean over
sensors), and the RMSE of the relative orientation between neighbouring sensors
(``q_i* ⊗ q_{i+1}``, what a joint angle is made of), mean and worst over pairs; each a mean over
``--seeds`` rooms. Filters: ComplementaryFilter and KalmanFilter (9D, defaults, or ``--set`` /
``--kset``), vqf's VQF 9D; offline: OfflineEstimator (defaults) and vqf's offlineVQF. Asserts
nothing.

Usage::

    python benches/mag_disturbance.py [--seeds 5] [--sensors 4] [--per-sensor 2] [--rate 100]
                                      [--length 240] [--set name=value ...] [--kinds heading,magnet]
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable

import numpy as np

from imuflow import filters, metrics, rotation, simulate
from imuflow.evaluate.peers import VQFAdapter
from imuflow.recording import Recording
from imuflow.simulate import Disturbance, ImuErrors, MagneticField

DEG = np.pi / 180.0
FIELD = MagneticField(dip=66.0 * DEG)


def earth_field() -> np.ndarray:
    h, v = FIELD.strength * np.cos(FIELD.dip), FIELD.strength * np.sin(FIELD.dip)
    return np.array([0.0, h, -v])


def disturbances(
    rng: np.random.Generator, count: int, t0: float, t1: float, kinds: list[str]
) -> list[Disturbance]:
    """``count`` non-overlapping local disturbances inside ``[t0, t1]``."""
    b = earth_field()
    out: list[Disturbance] = []
    slots = np.linspace(t0, t1, count + 1)
    for k in range(count):
        length = rng.uniform(20.0, 90.0)
        start = rng.uniform(slots[k], max(slots[k], slots[k + 1] - length))
        kind = kinds[rng.integers(len(kinds))]
        if kind == "heading":
            angle = rng.uniform(30.0, 90.0) * DEG * rng.choice([-1.0, 1.0])
            turned = rotation.rotate(_rz_quat(angle), b)
            d = turned - b
        else:
            u = rng.normal(size=3)
            d = rng.uniform(0.3, 1.5) * FIELD.strength * u / np.linalg.norm(u)
        out.append(Disturbance(start=float(start), stop=float(start + length), field=d))
    return out


def _rz_quat(angle: float) -> np.ndarray:
    return np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])


def room(seed: int, n: int, per_sensor: int, rate: float, length: float, kinds: list[str]) -> list[Recording]:
    rng = np.random.default_rng(seed)
    recs = []
    for i in range(n):
        m = simulate.concatenate(
            simulate.stationary(10.0, rate),
            simulate.random_motion(length, rate, seed=1000 * seed + i, peak_rate=3.0, peak_acc=4.0),
            simulate.stationary(10.0, rate),
        )
        err = ImuErrors()
        if i > 0:
            err.disturbances = disturbances(rng, per_sensor, 15.0, 10.0 + length, kinds)
        recs.append(simulate.simulate(m, err, seed=1000 * seed + 100 + i, field=FIELD))
    return recs


def vqf_quat(rec: Recording, offline: bool = False) -> np.ndarray:
    variant = "offline" if offline else "VQF"
    return VQFAdapter(variant).run(rec.gyr, rec.acc, rec.mag, rate=float(rec.rate)).quat


def scores(recs: list[Recording], estimate: Callable[[Recording], np.ndarray]) -> tuple[float, float, float]:
    """(orientation RMSE mean over sensors, relative RMSE mean and worst over neighbour pairs)."""
    ests = [estimate(r) for r in recs]
    late = np.arange(len(recs[0].gyr)) >= int(10 * recs[0].rate)
    ori = [
        metrics.rmse(metrics.total_error(q, r.quat, degrees=True), late)
        for q, r in zip(ests, recs, strict=True)
    ]
    rel = []
    for i in range(len(recs) - 1):
        est = rotation.relative(ests[i], ests[i + 1])
        ref = rotation.relative(recs[i].quat, recs[i + 1].quat)
        rel.append(metrics.rmse(metrics.total_error(est, ref, degrees=True), late))
    return float(np.mean(ori)), float(np.mean(rel)), float(np.max(rel))


def parse_settings(pairs: list[str]) -> dict[str, object]:
    out: dict[str, object] = {}
    for kv in pairs:
        k, v = kv.split("=", 1)
        out[k] = None if v == "None" else (v == "True" if v in ("True", "False") else float(v))
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--sensors", type=int, default=4)
    ap.add_argument("--per-sensor", type=int, default=2)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--length", type=float, default=240.0)
    ap.add_argument("--kinds", default="heading,magnet")
    ap.add_argument("--set", nargs="*", default=[], help="ComplementaryFilter settings name=value")
    ap.add_argument("--kset", nargs="*", default=[], help="KalmanFilter settings name=value")
    args = ap.parse_args(argv)
    cf_set, k_set = parse_settings(args.set), parse_settings(args.kset)
    kinds = args.kinds.split(",")

    def cf(r: Recording) -> np.ndarray:
        return filters.ComplementaryFilter(**cf_set).run(r.gyr, r.acc, r.mag, rate=r.rate).quat

    def kf(r: Recording) -> np.ndarray:
        return filters.KalmanFilter(**k_set).run(r.gyr, r.acc, r.mag, rate=r.rate).quat

    estimators: dict[str, Callable[[Recording], np.ndarray]] = {
        "ComplementaryFilter 9D": cf,
        "KalmanFilter 9D": kf,
        "vqf VQF 9D": vqf_quat,
        "OfflineEstimator 9D": lambda r: (
            filters.OfflineEstimator().run(r.gyr, r.acc, r.mag, rate=r.rate).quat
        ),
        "vqf offlineVQF 9D": lambda r: vqf_quat(r, offline=True),
    }
    table = {k: [] for k in estimators}
    for seed in range(args.seeds):
        recs = room(seed, args.sensors, args.per_sensor, args.rate, args.length, kinds)
        for name, est in estimators.items():
            table[name].append(scores(recs, est))
    print(
        f"{args.seeds} rooms × {args.sensors} sensors, {args.per_sensor} disturbances each ({args.kinds}), "
        f"{args.rate:g} Hz, {args.length:g} s; CF settings {cf_set or 'defaults'}; "
        f"load {os.getloadavg()[0]:.2f}"
    )
    print(f"{'filter':<26}{'orientation':>12}{'relative':>10}{'worst pair':>12}")
    for name, rows in table.items():
        o, r, w = np.mean(rows, axis=0)
        print(f"{name:<26}{o:>12.2f}{r:>10.2f}{w:>12.2f}")


if __name__ == "__main__":
    main()
