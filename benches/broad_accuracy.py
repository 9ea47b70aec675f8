"""Orientation accuracy on the BROAD trials (Laidig et al., Data 6(7):72, 2021), imuflow vs vqf.

Reads the HDF5 trials directly (h5py) and computes the README's metrics: error quaternion
``e = q_est ⊗ conj(q_ref)`` in the earth frame; total ``2·acos(|e_w|)``, heading
``2·atan(|e_z|/|e_w|)``, inclination ``2·acos(√(e_w² + e_z²))``; RMSE per trial over the valid
samples (``movement`` and finite ``opt_quat``), in degrees; mean over trials per group. For 6D
estimates one constant heading offset per trial is removed first.

Usage::

    python benches/broad_accuracy.py [BROAD_DIR] [--filters cf,madgwick,...] [--offline cf,kalman]
                                     [--no-vqf] [--per-trial]

BROAD_DIR defaults to ``$IMUFLOW_BROAD_DIR`` or ``../shared/data/broad``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

import imuflow
from imuflow import filters


def load(path: Path) -> dict[str, np.ndarray | float]:
    import h5py

    with h5py.File(path, "r") as f:
        d: dict[str, np.ndarray | float] = {
            k: np.asarray(f[k]) for k in ("imu_gyr", "imu_acc", "imu_mag", "opt_quat")
        }
        d["movement"] = np.asarray(f["movement"]).astype(bool)
        d["rate"] = float(f.attrs["sampling_rate"])
    return d


def qmul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = np.moveaxis(p, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def errors(
    q_est: np.ndarray, q_ref: np.ndarray, valid: np.ndarray, six_d: bool
) -> tuple[float, float, float]:
    """RMSE (deg) of total, heading and inclination error over the valid samples."""
    e = qmul(q_est[valid], conj(q_ref[valid]))
    if six_d:
        # Remove the best constant heading offset: the mean heading of e, applied as Rz(−ψ) ⊗ e.
        psi = 2.0 * np.arctan2(e[:, 3], e[:, 0])
        off = np.arctan2(np.mean(np.sin(psi)), np.mean(np.cos(psi)))
        r = np.array([np.cos(off / 2), 0.0, 0.0, -np.sin(off / 2)])
        e = qmul(r, e)
    ew, ez = np.abs(e[:, 0]), np.abs(e[:, 3])
    total = 2.0 * np.arccos(np.clip(ew, -1, 1))
    heading = 2.0 * np.arctan2(ez, ew)
    incl = 2.0 * np.arccos(np.clip(np.sqrt(ew**2 + ez**2), -1, 1))
    rms = lambda x: float(np.degrees(np.sqrt(np.mean(x**2))))  # noqa: E731
    return rms(total), rms(heading), rms(incl)


def estimators(
    names: list[str], with_vqf: bool, offline: tuple[str, ...] = ("cf",)
) -> dict[str, tuple[object, bool]]:
    """name -> (callable(trial) -> quat, six_d); the filters in ``offline`` also with ``causal=False``."""
    out: dict[str, tuple[object, bool]] = {}

    def imu(f: filters._Filter, six: bool, causal: bool = True):
        def go(d):
            m = None if six else d["imu_mag"]
            return f.run(d["imu_gyr"], d["imu_acc"], m, rate=d["rate"], causal=causal).quat

        return go

    table = {
        "cf": lambda: filters.ComplementaryFilter(),
        "madgwick": lambda: filters.Madgwick(),
        "mahony": lambda: filters.Mahony(),
        "gyro": lambda: filters.GyroIntegrator(),
        "euler": lambda: filters.EulerComplementaryFilter(),
        "kalman": lambda: filters.KalmanFilter(),
    }
    for n in names:
        for six in (False, True):
            out[f"{n} {'6D' if six else '9D'}"] = (imu(table[n](), six), six)
    for n in names:
        if n in offline:
            for six in (False, True):
                out[f"{n} offline {'6D' if six else '9D'}"] = (imu(table[n](), six, False), six)
    if with_vqf:
        from vqf import VQF, offlineVQF

        def vqf(six: bool, offline: bool):
            def go(d):
                g, a, m = (np.ascontiguousarray(d[k]) for k in ("imu_gyr", "imu_acc", "imu_mag"))
                ts = 1.0 / d["rate"]
                if offline:
                    r = offlineVQF(g, a, None if six else m, ts)
                else:
                    r = VQF(ts).updateBatch(g, a, None if six else m)
                return r["quat6D" if six else "quat9D"]

            return go

        for six in (False, True):
            out[f"vqf {'6D' if six else '9D'}"] = (vqf(six, False), six)
            out[f"offlineVQF {'6D' if six else '9D'}"] = (vqf(six, True), six)
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("broad_dir", nargs="?", default=None)
    ap.add_argument("--filters", default="cf,madgwick,mahony")
    ap.add_argument("--no-vqf", action="store_true")
    ap.add_argument("--offline", default="cf", help="filters also run with causal=False (default cf)")
    ap.add_argument("--per-trial", action="store_true")
    args = ap.parse_args(argv)
    root = Path(
        args.broad_dir
        or os.environ.get("IMUFLOW_BROAD_DIR")
        or Path(__file__).resolve().parents[1].parent / "shared" / "data" / "broad"
    )
    files = sorted(root.glob("*.hdf5"))
    if not files:
        sys.exit(f"no BROAD trials in {root}")
    est = estimators(
        [s for s in args.filters.split(",") if s],
        not args.no_vqf,
        tuple(s for s in args.offline.split(",") if s),
    )
    res: dict[str, dict[str, tuple[float, float, float]]] = {k: {} for k in est}
    times: dict[str, float] = dict.fromkeys(est, 0.0)
    for path in files:
        d = load(path)
        valid = d["movement"] & np.isfinite(d["opt_quat"]).all(axis=1)  # type: ignore[union-attr]
        for name, (fn, six) in est.items():
            t0 = time.perf_counter()
            q = fn(d)  # type: ignore[operator]
            times[name] += time.perf_counter() - t0
            res[name][path.stem] = errors(np.asarray(q), d["opt_quat"], valid, six)  # type: ignore[arg-type]
    trials = [p.stem for p in files]
    und = [t for t in trials if "undisturbed" in t]
    dis = [t for t in trials if "undisturbed" not in t]
    print(f"BROAD: {len(trials)} trials in {root} (imuflow {imuflow.__version__})")
    print("mean RMSE in degrees: total (undisturbed / disturbed), heading, inclination")
    print(f"{'estimator':<18}{'total':>8}{'undist':>8}{'dist':>8}{'heading':>8}{'incl':>8}{'time s':>8}")
    for name in est:
        r = res[name]

        def m(ts: list[str], k: int, r: dict = r) -> float:
            return float(np.mean([r[t][k] for t in ts]))

        cols = [m(trials, 0), m(und, 0), m(dis, 0), m(trials, 1), m(trials, 2)]
        print(f"{name:<18}" + "".join(f"{c:8.2f}" for c in cols) + f"{times[name]:8.2f}")
    if args.per_trial:
        print("\nper trial total RMSE (deg)")
        names = list(est)
        print(f"{'trial':<44}" + "".join(f"{n[:11]:>12}" for n in names))
        for t in trials:
            print(f"{t:<44}" + "".join(f"{res[n][t][0]:12.2f}" for n in names))


if __name__ == "__main__":
    main()
