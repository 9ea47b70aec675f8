"""Orientation accuracy on the BROAD trials (Laidig et al., Data 6(7):72, 2021), imuflow vs vqf.

Every estimator runs once on every trial with its default settings and is scored with
:func:`imuflow.metrics.broad_errors`: error quaternion ``e = q_est ⊗ conj(q_ref)`` in the earth
frame; total ``2·acos(|e_w|)``, heading ``2·atan(|e_z|/|e_w|)``, inclination
``2·acos(√(e_w² + e_z²))``; RMSE per trial over the scored samples (``movement`` and finite
``opt_quat``), in degrees; mean over trials per group (``trials.json``). For 6D estimates one
constant heading offset per trial is removed first.

Usage::

    python benches/broad_accuracy.py [BROAD_DIR] [--filters complementary,madgwick,...]
                                     [--offline complementary,kalman] [--no-vqf] [--per-trial]
    python benches/broad_accuracy.py --cv [--filters complementary,kalman] [--workers 2]

``--cv`` is the honest estimate of a default: for each trial left out, the setting of a grid
(``benches/broad_tuned.py``'s ``GRIDS``, which contains the defaults' neighbourhood) with the lowest
mean total RMSE over the *other* trials is chosen and scored on the one left out (leave one trial
out, LOO); and leave one group out (chosen on the undisturbed trials, scored on the disturbed ones
and back, LOGO). vqf's ``VQF`` goes through the same procedure over its own grid, next to its
published defaults. The plain figure (defaults, scored on the trials they were chosen on) stands
beside the cross-validated one.

Filter names are those of ``imuflow.filters.FILTERS`` (``cf`` is short for ``complementary``);
``--offline`` names the detectors of an ``OfflineEstimator`` run as well. BROAD_DIR defaults to
``$IMUFLOW_BROAD_DIR`` or ``../shared/data/broad``. Asserts nothing.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

import imuflow
from imuflow import datasets, metrics
from imuflow.filters import FILTERS, OfflineEstimator
from imuflow.recording import Recording

#: Short names accepted on the command line (the README's spelling).
ALIASES = {"cf": "complementary"}

Estimate = Callable[[Recording], np.ndarray]


def _name(n: str) -> str:
    name = ALIASES.get(n, n)
    if name not in FILTERS or name == "offline":
        sys.exit(f"unknown filter {n!r}; choose from {', '.join(k for k in FILTERS if k != 'offline')}")
    return name


def _imuflow(make: Callable[[], object], six: bool) -> Estimate:
    def go(rec: Recording) -> np.ndarray:
        f = make()
        return f.run(rec.gyr, rec.acc, None if six else rec.mag, rate=rec.rate).quat  # type: ignore[attr-defined]

    return go


def estimators(names: list[str], with_vqf: bool, offline: list[str]) -> dict[str, tuple[Estimate, bool]]:
    """label -> (estimate(recording) -> quat, six_d)."""
    out: dict[str, tuple[Estimate, bool]] = {}
    for n in names:
        for six in (False, True):
            out[f"{n} {'6D' if six else '9D'}"] = (_imuflow(FILTERS[n], six), six)
    for n in offline:
        for six in (False, True):
            make = lambda n=n: OfflineEstimator(detector=FILTERS[n]())  # noqa: E731
            out[f"{n} offline {'6D' if six else '9D'}"] = (_imuflow(make, six), six)
    if with_vqf:
        from vqf import VQF, offlineVQF

        def vqf(six: bool, offline: bool) -> Estimate:
            def go(rec: Recording) -> np.ndarray:
                g, a = np.ascontiguousarray(rec.gyr), np.ascontiguousarray(rec.acc)
                m = None if six or rec.mag is None else np.ascontiguousarray(rec.mag)
                ts = 1.0 / float(rec.rate or rec.nominal_rate)
                r = offlineVQF(g, a, m, ts) if offline else VQF(ts).updateBatch(g, a, m)
                return np.asarray(r["quat6D" if six else "quat9D"])

            return go

        for six in (False, True):
            out[f"vqf {'6D' if six else '9D'}"] = (vqf(six, False), six)
            out[f"offlineVQF {'6D' if six else '9D'}"] = (vqf(six, True), six)
    return out


def loo(values: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """Leave one trial out over a ``(settings, trials)`` array of RMSEs: per trial, the score of
    the setting with the lowest mean over the other trials, and that setting's index."""
    scores, chosen = np.empty(values.shape[1]), []
    for j in range(values.shape[1]):
        others = np.delete(values, j, axis=1)
        s = int(np.nanargmin(np.nanmean(others, axis=1)))
        scores[j] = values[s, j]
        chosen.append(s)
    return scores, chosen


def logo(values: np.ndarray, groups: list[list[int]]) -> np.ndarray:
    """Leave one group out: each group's trials scored with the setting best on the others."""
    scores = np.full(values.shape[1], np.nan)
    for g in groups:
        rest = [j for j in range(values.shape[1]) if j not in g]
        s = int(np.nanargmin(np.nanmean(values[:, rest], axis=1)))
        scores[g] = values[s, g]
    return scores


def cross_validate(ds: datasets.Dataset, names: list[str], *, with_vqf: bool, workers: int) -> None:
    """Prints plain and cross-validated mean total RMSE per filter, 9D and 6D (see the module docs)."""
    from broad_tuned import GRIDS

    from imuflow import evaluate as ev

    trials = ds.names
    groups = ds.groups()
    parts = [[trials.index(t) for t in groups.get(k, [])] for k in ("undisturbed", "disturbed")]
    parts = [p for p in parts if p]
    print(f"BROAD: {len(trials)} trials, mean total RMSE (degrees) of the defaults and cross-validated")
    head = f"{'estimator':<22}{'mode':>5}{'default':>9}{'LOO':>8}{'LOGO':>8}{'tuned':>8}"
    print(head + "  settings chosen (LOO)")
    for name in [*names, *(["vqf"] if with_vqf else [])]:
        grid = GRIDS[name]
        for mode in ("9D", "6D"):
            spec = name if mode == "9D" else f"{name}:6d"
            try:
                plain = ev.evaluate({name: spec}, ds, workers=workers).values(name)[0]
                res = ev.evaluate({name: spec}, ds, grid={name: grid}, workers=workers)
            except ev.MissingDependencyError as e:
                print(f"{name:<22}{mode:>5}  skipped: {e}")
                break
            v = res.values(name)
            scores, chosen = loo(v)
            by_group = logo(v, parts) if len(parts) > 1 else np.full(len(trials), np.nan)
            picks = {s: chosen.count(s) for s in sorted(set(chosen))}
            text = "; ".join(
                f"{ev.results.format_params(res.params[(name, s)])} ×{c}" for s, c in picks.items()
            )
            tuned = float(np.nanmin(np.nanmean(v, axis=1)))
            cells = (np.nanmean(plain), np.nanmean(scores), np.nanmean(by_group), tuned)
            print(f"{name:<22}{mode:>5}" + "".join(f"{c:8.2f} " for c in cells) + f" {text}")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("broad_dir", nargs="?", default=None)
    ap.add_argument("--filters", default="complementary,madgwick,mahony")
    ap.add_argument("--no-vqf", action="store_true")
    ap.add_argument("--offline", default="complementary", help="detectors of OfflineEstimator runs")
    ap.add_argument("--per-trial", action="store_true")
    ap.add_argument("--cv", action="store_true", help="cross-validated defaults (leave one trial/group out)")
    ap.add_argument("--workers", type=int, default=2, help="with --cv: evaluate's workers")
    args = ap.parse_args(argv)
    root = Path(
        args.broad_dir
        or os.environ.get(datasets.ENV_DIR)
        or Path(__file__).resolve().parents[1].parent / "shared" / "data" / "broad"
    )
    if not root.is_dir():
        sys.exit(f"no BROAD trials in {root}")
    ds = datasets.load_broad(root)
    if args.cv:
        names = [_name(s) for s in args.filters.split(",") if s]
        cross_validate(ds, names, with_vqf=not args.no_vqf, workers=args.workers)
        return
    est = estimators(
        [_name(s) for s in args.filters.split(",") if s],
        not args.no_vqf,
        [_name(s) for s in args.offline.split(",") if s],
    )
    res: dict[str, dict[str, metrics.BroadErrors]] = {k: {} for k in est}
    times: dict[str, float] = dict.fromkeys(est, 0.0)
    for rec in ds:
        assert rec.quat is not None
        for label, (fn, six) in est.items():
            t0 = time.perf_counter()
            q = fn(rec)
            times[label] += time.perf_counter() - t0
            res[label][rec.name] = metrics.broad_errors(q, rec.quat, rec.valid, remove_heading=six)
    groups = ds.groups()
    trials = ds.names
    und, dis = groups.get("undisturbed", []), groups.get("disturbed", [])
    print(f"BROAD: {len(trials)} trials in {root} (imuflow {imuflow.__version__})")
    print("mean RMSE in degrees: total (undisturbed / disturbed), heading, inclination")
    print(f"{'estimator':<26}{'total':>8}{'undist':>8}{'dist':>8}{'heading':>8}{'incl':>8}{'time s':>8}")
    for label in est:
        r = res[label]

        def m(ts: list[str], field: str, r: dict[str, metrics.BroadErrors] = r) -> float:
            return float(np.mean([getattr(r[t], field) for t in ts])) if ts else float("nan")

        cols = [m(trials, "total"), m(und, "total"), m(dis, "total"), m(trials, "heading")]
        cols.append(m(trials, "inclination"))
        print(f"{label:<26}" + "".join(f"{c:8.2f}" for c in cols) + f"{times[label]:8.2f}")
    if args.per_trial:
        labels = list(est)
        for field in ("total", "heading", "inclination"):
            print(f"\nper trial {field} RMSE (deg)")
            print(f"{'trial':<44}" + "".join(f"{n[:11]:>12}" for n in labels))
            for t in trials:
                print(f"{t:<44}" + "".join(f"{getattr(res[n][t], field):12.2f}" for n in labels))


if __name__ == "__main__":
    main()
