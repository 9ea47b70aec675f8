"""Speed of the position pipeline, ns per sample, and the accuracy targets on the shared walks.

Run: ``python benches/bench_position.py [--n 1000000] [--repeat 5] [--time-offset auto]
[--accuracy-only]``. Prints the time per sample
of each zero-velocity detector, the forward filter, the streaming ``Tracker`` (chunks of 1000 and
100 samples), the filter with the RTS smoother, and —
when ``gaitmap`` is installed — gaitmap's ``RtsKalman`` on the same data in the same process
(its first call, which includes numba's compilation, is shown apart). Then the accuracy on the
x-io short walk (closure under each timestamp policy), gaitmap's two feet (final error, stride
length against the heel marker) and BROAD trial 14 (drift-controlled against naive error per
movement segment), each skipped when its data is absent; ``--time-offset`` passes that setting
to every accuracy track (``auto`` or seconds). Never part of the test suite.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

import imuflow
from imuflow import position
from imuflow import simulate as sim

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import walking_data as W


def best(f, repeat: int) -> float:
    t = []
    for _ in range(repeat):
        s = time.perf_counter()
        f()
        t.append(time.perf_counter() - s)
    return min(t)


def speed(n: int, repeat: int) -> None:
    rate = 200.0
    strides = max(1, int(n / rate / 1.1) - 4)
    walk = position.simulate_walk(strides=strides, rate=rate)
    rec = sim.simulate(walk.motion, sim.ImuErrors(), seed=1)
    gyr, acc = rec.gyr, rec.acc
    m = len(acc)
    imuflow.set_num_threads(1)
    print(
        f"speed on a simulated walk, {m} samples at {rate:.0f} Hz (one thread), "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    for kind in ("adaptive", "shoe", "ared", "amvd", "mag", "combined"):
        d = position.Detector(kind=kind)
        t = best(lambda d=d: d.detect(gyr, acc, rate=rate), repeat)
        print(f"  detector {kind:9s} {t / m * 1e9:8.1f} ns/sample")
    # the first call of the filter: no warm-up
    s = time.perf_counter()
    position.track(gyr[:2000], acc[:2000], rate=rate)
    print(f"  first call (2000 samples) {(time.perf_counter() - s) * 1e3:.2f} ms")
    t_f = best(lambda: position.track(gyr, acc, rate=rate, smooth=False), repeat)
    t_s = best(lambda: position.track(gyr, acc, rate=rate), repeat)
    t_b = best(lambda: position.track(gyr, acc, rate=rate, eskf=position.EskfSettings(bias=True)), repeat)

    def stream(chunk: int) -> None:
        tr = position.Tracker(rate=rate)
        for k in range(0, m, chunk):
            tr.update(gyr[k : k + chunk], acc[k : k + chunk])
        tr.finish()

    t_t = best(lambda: stream(1000), repeat)
    t_t1 = best(lambda: stream(100), max(1, repeat // 2))
    print(f"  track, forward filter    {t_f / m * 1e6:8.3f} µs/sample")
    print(f"  Tracker, chunks of 1000  {t_t / m * 1e6:8.3f} µs/sample (chunks of 100: {t_t1 / m * 1e6:.3f})")
    print(f"  track, with RTS smoother {t_s / m * 1e6:8.3f} µs/sample")
    print(f"  track, 15 states + RTS   {t_b / m * 1e6:8.3f} µs/sample")
    try:
        import pandas as pd
        from gaitmap.trajectory_reconstruction import RtsKalman
    except ImportError as e:
        print(f"  gaitmap: not installed ({e}); no peer timing")
        return
    k = min(m, 20000)
    df = pd.DataFrame(
        np.column_stack([acc[:k], np.degrees(gyr[:k])]),
        columns=["acc_x", "acc_y", "acc_z", "gyr_x", "gyr_y", "gyr_z"],
    )
    s = time.perf_counter()
    RtsKalman().estimate(df.iloc[:500], sampling_rate_hz=rate)
    print(f"  gaitmap RtsKalman first call (500 samples, with JIT) {time.perf_counter() - s:.1f} s")
    t_g = best(lambda: RtsKalman().estimate(df, sampling_rate_hz=rate), max(1, repeat // 2))
    t_i = best(lambda: position.track(gyr[:k], acc[:k], rate=rate), repeat)
    print(
        f"  gaitmap RtsKalman {t_g / k * 1e6:8.3f} µs/sample, imuflow track {t_i / k * 1e6:.3f}: "
        f"{t_g / t_i:.1f}× faster"
    )


#: Extra settings of every accuracy track (``--time-offset``, ``--stride-periods``).
KW: dict[str, object] = {}


def offset_note(r: position.TrackResult, rate: float) -> str:
    note = ""
    if "time_offset" in KW:
        off, sd = r.info["time_offset"] * rate, (r.info["time_offset_sd"] or np.nan) * rate
        note += f" [time_offset {off:+.2f} ± {sd:.2f} samples]"
    if "detector" in KW:
        note += f" [stride window {r.info['stride_window']:.2f} s]"
    return note


def xio() -> None:
    x = W.load_xio()
    if x is None:
        print("x-io: data absent")
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = position.track(x["gyr"], x["acc"], timestamps=x["t"], **KW)
    print("x-io short walk, closure (final horizontal displacement; x-io: 82 mm)")
    print(
        f"  policy (drop repeated rows, keep timestamps): {np.linalg.norm(r.pos[-1, :2]) * 1e3:6.1f} mm"
        + offset_note(r, 400.0)
    )
    r = position.track(x["gyr"], x["acc"], rate=400.0, **KW)
    print(f"  every row, re-gridded at 400 Hz:              {np.linalg.norm(r.pos[-1, :2]) * 1e3:6.1f} mm")
    keep = np.r_[True, np.diff(x["t"]) > 0]
    dt = np.median(np.diff(x["t"]))
    r = position.track(x["gyr"][keep], x["acc"][keep], rate=1 / dt, **KW)
    print(f"  repeated rows dropped, re-gridded:            {np.linalg.norm(r.pos[-1, :2]) * 1e3:6.1f} mm")


def gaitmap() -> None:
    gm = W.load_gaitmap()
    if gm is None:
        print("gaitmap: data absent")
        return
    print("gaitmap example, both feet (gaitmap's RTS: closure 0.34–0.41 m, stride −5/−1 cm, MAE 6–7 cm)")
    for foot in ("left", "right"):
        f = gm[foot]
        r = position.track(f["gyr"], f["acc"], rate=gm["rate"], **KW)
        heel = W.heel_at_imu(f["heel"], len(f["acc"]), gm["rate"], gm["mocap_rate"])
        last = np.where(np.isfinite(heel).all(1))[0][-1]
        _, al = position.align_heading(r.pos[: last + 1], heel[: last + 1])
        fin = np.linalg.norm((al[-1] - heel[last])[:2])
        e = position.position_errors(r.pos[: last + 1], heel[: last + 1])
        d = position.distance(heel[: last + 1])
        length = np.linalg.norm(r.pos[f["end"], :2] - r.pos[f["start"], :2], axis=1)
        ref = np.linalg.norm(heel[f["end"], :2] - heel[f["start"], :2], axis=1)
        err = length - ref
        print(
            f"  {foot:5s}: final error {fin:.3f} m ({100 * fin / d:.2f} % of {d:.1f} m), "
            f"RMSE {np.sqrt(np.mean(e**2)):.3f} m, IMU closure {np.linalg.norm(r.pos[-1, :2]):.3f} m "
            f"(heel marker: {np.linalg.norm(heel[last, :2] - heel[0, :2]):.3f} m), stride length error "
            f"mean {100 * err.mean():+.1f} cm, MAE {100 * np.abs(err).mean():.1f} cm ({len(err)} strides), "
            f"height at the end {r.pos[last, 2]:+.2f} m" + offset_note(r, gm["rate"])
        )


def broad() -> None:
    b = W.load_broad("14_")
    if b is None:
        print("BROAD 14: data absent")
        return
    gyr, acc, opt, rate = b["imu_gyr"], b["imu_acc"], b["opt_pos"], b["rate"]
    q = imuflow.ComplementaryFilter().run(gyr, acc, rate=rate).quat
    kw = {k: v for k, v in KW.items() if k != "detector"}
    periods = KW["detector"].stride_periods if "detector" in KW else position.Detector().stride_periods  # type: ignore[attr-defined]
    det = position.Detector(min_duration=1.0, stride_periods=periods)
    r = position.track(gyr, acc, rate=rate, method="dedrift", quat=q, detector=det, **kw)
    lin = position.remove_gravity(q, acc)
    edges = np.flatnonzero(np.diff(r.zupt.astype(int)))
    print("BROAD 14 (hand-held, breaks), ComplementaryFilter attitude, per movement segment, RMSE")
    for a, c in zip(edges[::2], edges[1::2], strict=False):
        seg = slice(a, c + 2)
        ref = opt[seg] - opt[a]
        ok = np.isfinite(ref).all(1)
        if position.distance(ref[ok]) < 1.0:
            continue
        _, naive = position.integrate(lin[seg], rate=rate)
        e_d = np.sqrt(np.mean(position.position_errors((r.pos[seg] - r.pos[a])[ok], ref[ok]) ** 2))
        e_n = np.sqrt(np.mean(position.position_errors(naive[ok], ref[ok]) ** 2))
        print(
            f"  samples {a}–{c + 1} ({(c + 1 - a) / rate:.1f} s): de-drifted {e_d:.3f} m, naive {e_n:.3f} m, "
            f"{e_n / e_d:.1f}× lower"
        )


def simulated() -> None:
    """PyShoe-style metrics on simulated walks with the default MEMS error model."""
    est, ref, final = [], [], []
    for seed in range(5):
        walk = position.simulate_walk(strides=30, rate=200.0, turn=0.05)
        rec = sim.simulate(walk.motion, sim.ImuErrors(), seed=seed)
        r = position.track(rec.gyr, rec.acc, rate=200.0, **KW)
        est.append(r.pos)
        ref.append(walk.motion.pos)
        e = position.position_errors(r.pos, walk.motion.pos)
        final.append(100 * e[-1] / position.distance(walk.motion.pos))
    print(
        f"simulated walks (5 seeds, 30 strides, MEMS errors): ARMSE {position.average_rmse(est, ref):.3f} m, "
        f"final error median {np.median(final):.2f} % of distance"
    )


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--n", type=int, default=1_000_000)
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--time-offset", default=None, help='"auto" or seconds, for the accuracy tracks')
    p.add_argument(
        "--stride-periods", default=None, help='Detector(stride_periods=) of tracks: a number or "none"'
    )
    p.add_argument("--accuracy-only", action="store_true")
    a = p.parse_args()
    if a.time_offset is not None:
        KW["time_offset"] = a.time_offset if a.time_offset == "auto" else float(a.time_offset)
    if a.stride_periods is not None:
        c = None if a.stride_periods.lower() == "none" else float(a.stride_periods)
        KW["detector"] = position.Detector(stride_periods=c)
    print(f"load average {os.getloadavg()[0]:.2f}; accuracy settings {KW or 'defaults'}")
    if not a.accuracy_only:
        speed(a.n, a.repeat)
    simulated()
    xio()
    gaitmap()
    broad()


if __name__ == "__main__":
    main()
