"""Output hashes of ``position.track`` on the shared recordings, to show that a change leaves them
bit for bit (or which move).

Run: ``python benches/position_hashes.py [--detector KEY=VALUE ...] > hashes.txt`` with each build
and ``diff`` the files. Per recording (the 19 PyShoe trials, x-io's short walk, gaitmap's two
feet) and mode (RTS, forward filter, fixed SHOE detector): one SHA-256 prefix each of ``pos``,
``vel``, ``quat``, ``zupt``, ``stat``, ``pos_sd``, ``unaided``, ``time`` and the stride lengths
(9 × 3 × 22 = 594 lines). ``--detector stride_periods=none`` sets a ``Detector`` field of every
mode (``none`` for ``None``). Prints the hashes, asserts nothing.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from imuflow import position

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
import walking_data as W
from position_pyshoe import load_trials


def digest(x: Any) -> str:
    return hashlib.sha256(np.ascontiguousarray(x).tobytes()).hexdigest()[:16]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--detector", nargs="*", default=[], help="Detector fields, KEY=VALUE (none: None)")
    a = ap.parse_args()
    det: dict[str, Any] = {}
    for kv in a.detector:
        k, v = kv.split("=")
        det[k] = None if v.lower() == "none" else float(v)
    recs: list[tuple[str, dict[str, Any]]] = []
    for t in load_trials():
        recs.append((t["name"], {"gyr": t["gyr"], "acc": t["acc"], "timestamps": t["ts"]}))
    x = W.load_xio()
    if x is not None:
        recs.append(("xio", {"gyr": x["gyr"], "acc": x["acc"], "timestamps": x["t"]}))
    gm = W.load_gaitmap()
    if gm is not None:
        for foot in ("left", "right"):
            g = gm[foot]
            recs.append((f"gaitmap_{foot}", {"gyr": g["gyr"], "acc": g["acc"], "rate": gm["rate"]}))
    modes: dict[str, dict[str, Any]] = {
        "rts": {"detector": position.Detector(**det)},
        "fwd": {"detector": position.Detector(**det), "smooth": False},
        "shoe": {"detector": position.Detector(kind="shoe", **det)},
    }
    for name, r in recs:
        for mode, kw in modes.items():
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                res = position.track(**r, **kw)
            fields = {
                "pos": res.pos,
                "vel": res.vel,
                "quat": res.quat,
                "zupt": res.zupt,
                "stat": res.stat,
                "pos_sd": res.pos_sd,
                "unaided": res.unaided,
                "time": res.time,
                "strides": res.strides.length,
            }
            for f, v in fields.items():
                print(f"{name} {mode} {f} {digest(v)}")


if __name__ == "__main__":
    main()
