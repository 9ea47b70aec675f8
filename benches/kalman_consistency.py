"""KalmanFilter on simulated recordings: accuracy against ComplementaryFilter and vqf, and the
consistency of its covariance (how often the true error lies inside the filter's 3σ).

Scenarios (the error-model simulator, :mod:`imuflow.simulate`, MEMS errors with the gyroscope's
scale-factor and misalignment errors raised; each with several seeds): ``issue12`` is the
reproducer of issue 12 (30 s rest, 120 s ``random_motion(peak_rate=12, peak_acc=15)``, 30 s
rest at 285.7 Hz, 0.5 % scale, 0.5° misalignment, dip 69°); the others have the typical MEMS
errors of :class:`~imuflow.simulate.ImuErrors` at 100 Hz: ``moderate``, ``fast_rotation`` and
``translation`` vary rate and linear acceleration, ``breaks`` interrupts the motion with rests,
``magnet`` adds a 20 s disturbance. RMSE (degrees)
is over the motion segment only; coverage is the fraction of all samples (after 5 s) whose
inclination / heading error lies within ``3·sigma`` (``FilterResult.sigma``); ``nrms`` is the
RMS of error/sigma (about 1 for an honest covariance, below 1 for a cautious one).

Usage::

    python benches/kalman_consistency.py [--seeds 3] [--scenarios issue12,moderate] [--no-vqf]
                                         [--set name=value ...]

``--set`` passes KalmanFilter settings (for exploring on simulation, never on the shared trials).
Asserts nothing.
"""

from __future__ import annotations

import argparse

import numpy as np

from imuflow import filters, metrics, simulate
from imuflow.recording import Recording
from imuflow.simulate import Disturbance, ImuErrors, MagneticField, SensorErrors

DEG = np.pi / 180.0


def errors(scale: float = 0.005, mis_deg: float = 0.5) -> ImuErrors:
    g = SensorErrors.mems_gyroscope()
    g.scale_sd = scale
    g.misalignment_sd = mis_deg * DEG
    return ImuErrors(gyr=g)


def scenario(name: str, seed: int, calibrated: bool = False) -> tuple[Recording, np.ndarray]:
    """(recording, motion mask) of a named scenario."""
    rate, dip = 100.0, 66.0
    peak_rate, peak_acc, length, bw = 3.0, 5.0, 120.0, 2.0
    err = ImuErrors()  # typical MEMS (0.5 % scale, 0.1° misalignment)
    breaks = False
    if name == "issue12":
        rate, dip, peak_rate, peak_acc = 285.7, 69.0, 12.0, 15.0
        err = errors()
    elif name == "moderate":
        pass
    elif name == "fast_rotation":
        peak_rate, peak_acc = 10.0, 3.0
    elif name == "translation":
        peak_rate, peak_acc, bw = 1.5, 12.0, 1.0
    elif name == "breaks":
        peak_rate, peak_acc, breaks = 6.0, 8.0, True
    elif name == "magnet":
        peak_rate, peak_acc = 4.0, 5.0
        err.disturbances = [Disturbance(start=70.0, stop=90.0, field=(15.0, -10.0, 20.0))]
    else:
        raise SystemExit(f"unknown scenario {name!r}")
    rest = simulate.stationary(30.0, rate)
    if breaks:
        parts = []
        for i in range(4):
            parts += [
                simulate.random_motion(
                    25.0, rate, seed=10 * seed + i, peak_rate=peak_rate, peak_acc=peak_acc
                ),
                simulate.stationary(5.0, rate),
            ]
        move = simulate.concatenate(*parts)
    else:
        move = simulate.random_motion(
            length, rate, seed=seed, peak_rate=peak_rate, peak_acc=peak_acc, bandwidth=bw
        )
    if calibrated:
        err.acc.bias_sd = 2e-3 * 9.81
    m = simulate.concatenate(rest, move, simulate.stationary(30.0, rate))
    field = MagneticField(dip=float(np.radians(dip)))
    rec = simulate.simulate(m, err, seed=seed + 100, field=field)
    n0 = len(rest)
    mask = np.zeros(len(m), bool)
    mask[n0 : n0 + len(move)] = True
    return rec, mask


def vqf_quat(rec: Recording, six: bool) -> np.ndarray:
    from vqf import VQF

    ts = 1.0 / float(rec.rate)
    r = VQF(ts).updateBatch(
        np.ascontiguousarray(rec.gyr),
        np.ascontiguousarray(rec.acc),
        None if six else np.ascontiguousarray(rec.mag),
    )
    return np.asarray(r["quat6D" if six else "quat9D"])


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--scenarios", default="issue12,moderate,fast_rotation,translation,breaks,magnet")
    ap.add_argument("--no-vqf", action="store_true")
    ap.add_argument("--dims", default="9,6", help="9, 6 or both")
    ap.add_argument("--calibrated", action="store_true", help="accelerometer bias 2 mg instead of 20 mg")
    ap.add_argument("--set", nargs="*", default=[])
    args = ap.parse_args(argv)
    kset = {}
    for kv in args.set:
        k, v = kv.split("=")
        kset[k] = None if v == "None" else (v == "True" if v in ("True", "False") else float(v))
    summary: dict[str, list[dict[str, float]]] = {}
    print(
        f"{'scenario':<14}{'dims':>5}{'cf':>8}{'kalman':>8}{'vqf':>8}"
        f"{'cov tilt':>10}{'cov head':>10}{'nrms t':>8}{'nrms h':>8}"
    )
    for name in args.scenarios.split(","):
        for six in [d == "6" for d in args.dims.split(",")]:
            cols: dict[str, list[float]] = {k: [] for k in ("cf", "kalman", "vqf", "ct", "ch", "nt", "nh")}
            for seed in range(args.seeds):
                rec, mask = scenario(name, seed, args.calibrated)
                mag = None if six else rec.mag
                cf = filters.ComplementaryFilter().run(rec.gyr, rec.acc, mag, rate=rec.rate).quat
                res = filters.KalmanFilter(**kset).run(rec.gyr, rec.acc, mag, rate=rec.rate)
                ests = {"cf": cf, "kalman": res.quat}
                if not args.no_vqf:
                    ests["vqf"] = vqf_quat(rec, six)
                for k, q in ests.items():
                    if six:
                        q = metrics.remove_heading_offset(q, rec.quat, mask)[0]
                    cols[k].append(metrics.rmse(metrics.total_error(q, rec.quat, degrees=True), mask))
                late = np.arange(len(rec.gyr)) >= int(5 * rec.rate)
                incl = metrics.inclination_error(res.quat, rec.quat)
                head = metrics.heading_error(res.quat, rec.quat)
                assert res.sigma is not None
                cols["ct"].append(float(np.mean(incl[late] <= 3 * res.sigma[late, 0])))
                cols["nt"].append(float(np.sqrt(np.mean((incl[late] / res.sigma[late, 0]) ** 2))))
                if not six:
                    cols["ch"].append(float(np.mean(head[late] <= 3 * res.sigma[late, 1])))
                    cols["nh"].append(float(np.sqrt(np.mean((head[late] / res.sigma[late, 1]) ** 2))))
            mean = {k: float(np.mean(v)) if v else float("nan") for k, v in cols.items()}
            summary.setdefault("6D" if six else "9D", []).append(mean)
            print(
                f"{name:<14}{'6D' if six else '9D':>5}"
                f"{mean['cf']:8.2f}{mean['kalman']:8.2f}{mean['vqf']:8.2f}"
                f"{mean['ct']:10.3f}{mean['ch']:10.3f}{mean['nt']:8.2f}{mean['nh']:8.2f}"
            )
    for dims, rows in summary.items():
        m = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
        print(
            f"{'mean':<14}{dims:>5}{m['cf']:8.2f}{m['kalman']:8.2f}{m['vqf']:8.2f}"
            f"{m['ct']:10.3f}{m['ch']:10.3f}{m['nt']:8.2f}{m['nh']:8.2f}"
        )


if __name__ == "__main__":
    main()
