"""``imuflow allan FILE``: Allan deviation and noise terms of a static recording (IEEE Std
952-1997; the random walk is the seed's noise density, eq. 2), through :mod:`imuflow.sensors`."""

from __future__ import annotations

import argparse
import textwrap
from pathlib import Path
from typing import Any

from imuflow.cli._common import check_destination, path, read_one, reader_options

EXAMPLES = """examples:
  imuflow allan static.npz
  imuflow allan session.npz --sensor wrist --out allan/ --plot

The recording must be static (the sensor still, at constant temperature) and gap-free; an hour or
more shows the bias instability and rate random walk, minutes only the random walk.
exit status: 0 ok; 1 the file cannot be read or is too short / has gaps; 2 usage error.
"""

_D = 180.0 / 3.141592653589793


def add_parser(sub: Any) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "allan",
        help="Allan deviation and noise terms of a static recording",
        description=textwrap.fill(
            "Overlapping Allan deviation (IEEE Std 952-1997) of a static recording's gyroscope and "
            "accelerometer, and the fit sigma^2(tau) = N^2/tau + (2 ln2/pi) B^2 + K^2 tau/3 per axis: "
            "N the random walk (angle / velocity random walk, the noise density of the seed's eq. 2), "
            "B the bias instability, K the rate random walk; B is also read off the curve's minimum.",
            width=88,
        ),
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("file", type=path, metavar="FILE", help="the recording (read with imuflow.io.read)")
    reader_options(p)
    p.add_argument(
        "--out", type=path, metavar="DIR", help="write allan.csv (the curves) and noise_terms.csv (SI units)"
    )
    p.add_argument("--plot", action="store_true", help="write allan.png (in --out, else the current folder)")
    return p


def _allan_table(title: str, dev: Any, gyro: bool) -> list[str]:
    """The fitted terms of one signal per axis, in SI and in datasheet units."""
    import numpy as np

    from imuflow.errors import ImuflowError

    t = dev.noise()
    try:
        b_min = dev.bias_instability()
    except ImuflowError:  # too short for a reliable minimum
        b_min = np.full(dev.adev.shape[1], np.nan)
    if gyro:
        head = (
            "N (rad/s/√Hz)",
            "ARW (°/√h)",
            "B (rad/s)",
            "B (°/h)",
            "B min (°/h)",
            "K (rad/s/√s)",
            "RRW (°/h/√h)",
        )
        conv = (1.0, _D * 60.0, 1.0, _D * 3600.0, _D * 3600.0, 1.0, _D * 3600.0**1.5)
    else:
        head = (
            "N (m/s²/√Hz)",
            "VRW (m/s/√h)",
            "B (m/s²)",
            "B (mg)",
            "B min (mg)",
            "K (m/s²/√s)",
            "K (m/s/h^1.5)",
        )
        mg = 1000.0 / 9.80665
        conv = (1.0, 60.0, 1.0, mg, mg, 1.0, 3600.0**1.5)
    width = [max(len(h), 10) for h in head]
    lines = [title, "  axis  " + "  ".join(h.rjust(w) for h, w in zip(head, width, strict=True))]
    for k, axis in enumerate("xyz"[: dev.adev.shape[1]]):
        n, b, rrw = t.random_walk[k], t.bias_instability[k], t.rate_random_walk[k]
        vals = (n, n, b, b, b_min[k], rrw, rrw)
        cells = [f"{v * c:.4g}".rjust(w) for v, c, w in zip(vals, conv, width, strict=True)]
        lines.append(f"  {axis:<4}  " + "  ".join(cells))
    return lines


def run(a: argparse.Namespace) -> int:
    """``imuflow allan FILE``: prints the noise terms, writes the curves and the figure if asked."""
    import csv

    import numpy as np

    from imuflow.errors import ImuflowError
    from imuflow.sensors import allan_deviation

    check_destination("--out", a.out, folder=True)
    rec = read_one(a)
    rate = rec.nominal_rate
    note = "" if rec.rate is not None else f" (timestamps: taken at the median interval, {rate:.6g} Hz)"
    devs = {"gyr": allan_deviation(rec.gyr, rate), "acc": allan_deviation(rec.acc, rate)}
    if len(devs["gyr"].tau) < 3:
        raise ImuflowError(f"Expected a longer recording for an Allan deviation, got {len(rec)} samples.")
    n = len(rec)
    print(
        f"Allan deviation of {a.file} ({rec.name or 'recording'}): {n} samples at {rate:.6g} Hz, "
        f"{n / rate:.6g} s{note}; {len(devs['gyr'].tau)} averaging times, "
        f"{devs['gyr'].tau[0]:.3g}–{devs['gyr'].tau[-1]:.3g} s."
    )
    print("Fit σ²(τ) = N²/τ + (2 ln2/π)·B² + K²·τ/3 (IEEE Std 952); B min = the curve's minimum / 0.664.")
    print()
    print("\n".join(_allan_table("gyroscope", devs["gyr"], gyro=True)))
    print()
    print("\n".join(_allan_table("accelerometer", devs["acc"], gyro=False)))
    out_dir = a.out
    if out_dir is not None:
        try:
            out_dir.mkdir(parents=True, exist_ok=True)
            with open(out_dir / "allan.csv", "w", newline="", encoding="utf-8") as f:
                w = csv.writer(f)
                w.writerow(["tau_s", "terms", *(f"{s}_{x}" for s in devs for x in "xyz")])
                g = devs["gyr"]
                for i in range(len(g.tau)):
                    w.writerow(
                        [
                            repr(float(g.tau[i])),
                            int(g.terms[i]),
                            *(repr(float(devs[s].adev[i, k])) for s in devs for k in range(3)),
                        ]
                    )
            with open(out_dir / "noise_terms.csv", "w", newline="", encoding="utf-8") as f:
                w = csv.writer(f)
                w.writerow(
                    [
                        "signal",
                        "axis",
                        "random_walk",
                        "bias_instability",
                        "rate_random_walk",
                        "bias_instability_min",
                    ]
                )
                for s, dev in devs.items():
                    t = dev.noise()
                    try:
                        b_min = dev.bias_instability()
                    except ImuflowError:
                        b_min = np.full(3, np.nan)
                    for k, x in enumerate("xyz"):
                        w.writerow(
                            [
                                s,
                                x,
                                *(
                                    repr(float(v[k]))
                                    for v in (t.random_walk, t.bias_instability, t.rate_random_walk, b_min)
                                ),
                            ]
                        )
        except OSError as e:
            raise ImuflowError(f"Could not write to {str(out_dir)!r}: {e.strerror or e}.") from e
        print(f"\nwrote {out_dir / 'allan.csv'}, {out_dir / 'noise_terms.csv'}")
    if a.plot:
        from imuflow import plot

        path = (out_dir or Path(".")) / "allan.png"
        fig = plot.allan(devs, title=f"Allan deviation: {rec.name or a.file.name}")
        print("wrote", plot.save(fig, path))
    return 0
