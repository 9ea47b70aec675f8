"""``imuflow allan FILE``: noise terms of a simulated static recording (known noise), its files,
and exit codes. Recordings are written with imuflow.io.write (npz)."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pytest

import imuflow
from imuflow import io, simulate
from imuflow.cli import main
from imuflow.recording import Recording

GYR_DENSITY = 0.005 * simulate.DPS  # rad/s/√Hz: 0.3 °/√h
ACC_DENSITY = 100.0 * simulate.UG  # m/s²/√Hz
GYR_B = 5.0 * simulate.DPS / 3600.0  # 5 °/h Gauss–Markov drift


def static(path: Path, seconds: float = 1200.0, rate: float = 100.0) -> Path:
    errors = simulate.ImuErrors.ideal()
    errors.gyr = simulate.SensorErrors(noise_density=GYR_DENSITY, bias_instability=GYR_B, bias_tau=20.0)
    errors.acc = simulate.SensorErrors(noise_density=ACC_DENSITY)
    sim = simulate.simulate(simulate.stationary(seconds, rate), errors, seed=7)
    # the simulation's meta (its error model as objects) is not for a file: samples only
    io.write(path, Recording(gyr=sim.gyr, acc=sim.acc, rate=rate, name="bench"))
    return path


def table(text: str, title: str) -> dict[str, list[float]]:
    """Rows of one printed table: axis → its numbers."""
    block = text.split(title + "\n", 1)[1].split("\n\n", 1)[0].splitlines()
    return {ln.split()[0]: [float(v) for v in ln.split()[1:]] for ln in block[1:] if ln.strip()}


def test_allan_prints_the_fitted_terms(tmp_path: Path, capsys) -> None:
    path = static(tmp_path / "static.npz")
    assert main(["allan", str(path)]) == 0
    out = capsys.readouterr().out
    assert "120000 samples at 100 Hz" in out
    gyr = table(out, "gyroscope")
    acc = table(out, "accelerometer")
    assert sorted(gyr) == ["x", "y", "z"] == sorted(acc)
    for axis in "xyz":
        n_si, arw = gyr[axis][0], gyr[axis][1]
        assert abs(n_si - GYR_DENSITY) / GYR_DENSITY < 0.1
        assert abs(arw - GYR_DENSITY * 180 / np.pi * 60) < 0.1 * 0.3  # 0.3 °/√h
        # the datasheet read-out of a Gauss–Markov drift of std q is about 0.93 q (sensors docs)
        assert 0.5 * 5.0 < gyr[axis][4] < 1.5 * 5.0
        assert abs(acc[axis][0] - ACC_DENSITY) / ACC_DENSITY < 0.1


def test_allan_writes_curves_terms_and_figure(tmp_path: Path, capsys) -> None:
    path = static(tmp_path / "static.npz", seconds=300.0)
    out_dir = tmp_path / "out"
    assert main(["allan", str(path), "--out", str(out_dir), "--plot", "--format", "npz"]) == 0
    text = capsys.readouterr().out
    assert "allan.csv" in text and "allan.png" in text
    with open(out_dir / "allan.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    dev = imuflow.sensors.allan_deviation(io.read(path), signal="gyr")
    assert len(rows) == len(dev.tau)
    assert np.allclose([float(r["gyr_y"]) for r in rows], dev.adev[:, 1], rtol=1e-12)
    with open(out_dir / "noise_terms.csv", newline="") as f:
        terms = list(csv.DictReader(f))
    assert [(t["signal"], t["axis"]) for t in terms] == [(s, a) for s in ("gyr", "acc") for a in "xyz"]
    assert np.isclose(float(terms[0]["random_walk"]), dev.noise().random_walk[0], rtol=1e-12)
    if pytest.importorskip("matplotlib"):
        import matplotlib.image as mpimg

        img = mpimg.imread(out_dir / "allan.png")
        assert img.shape[:2] == (450, 1100)  # two panels of 5.5 × 4.5 in at 100 dpi
        assert len(np.unique(img[..., :3].reshape(-1, 3), axis=0)) > 20


def test_allan_refuses_a_gap(tmp_path: Path, capsys) -> None:
    """A gap (NaN row) cannot go into the estimator: a clear error, exit 1."""
    rec = simulate.simulate(simulate.stationary(10.0, 100.0), seed=1, name="a")
    gyr = rec.gyr.copy()
    gyr[100] = np.nan
    bad = tmp_path / "gap.npz"
    io.write(bad, Recording(gyr=gyr, acc=rec.acc, rate=100.0, name="gap"))
    assert main(["allan", str(bad)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("imuflow allan: error:") and re.search("NaN|gap|finite", err)


@pytest.mark.parametrize(
    ("argv", "code", "message"),
    [
        (["allan"], 2, "FILE"),
        (["allan", "x.npz", "--format", "nosuch"], 2, "invalid choice"),
        (["allan", "missing.npz"], 1, "existing file"),
    ],
)
def test_allan_exit_codes(
    argv: list[str], code: int, message: str, capsys, tmp_path: Path, monkeypatch
) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(argv) == code
    assert message in capsys.readouterr().err


def test_allan_too_short(tmp_path: Path, capsys) -> None:
    p = tmp_path / "short.npz"
    io.write(p, Recording(gyr=np.zeros((4, 3)), acc=np.zeros((4, 3)), rate=100.0))
    assert main(["allan", str(p)]) == 1
    assert "longer" in capsys.readouterr().err


def test_allan_help_reads_as_text(capsys) -> None:
    assert main(["allan", "--help"]) == 0
    out = capsys.readouterr().out
    assert "usage: imuflow allan" in out and "random walk" in out and "exit status" in out
