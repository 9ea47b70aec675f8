"""The ``imuflow`` command line on a small BROAD-format folder written by the test: exit codes, files."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from imuflow import simulate
from imuflow.cli import main

h5py = pytest.importorskip("h5py")


def write_trial(path: Path, seed: int, broken: bool = False) -> None:
    rec = simulate.simulate(simulate.random_motion(6.0, 100.0, seed=seed), seed=seed)
    gyr = np.array(rec.gyr)
    if broken:
        gyr[50] = np.inf  # the filters refuse infinite input: this trial fails
    with h5py.File(path, "w") as f:
        f["imu_gyr"], f["imu_acc"], f["imu_mag"], f["opt_quat"] = gyr, rec.acc, rec.mag, rec.quat
        f["movement"] = np.ones(len(rec), dtype=np.uint8)
        f.attrs["sampling_rate"] = rec.rate


@pytest.fixture()
def folder(tmp_path: Path) -> Path:
    d = tmp_path / "broad"
    d.mkdir()
    write_trial(d / "01_undisturbed_a.hdf5", 1)
    write_trial(d / "02_disturbed_b.hdf5", 2)
    info = {
        "groups": [{"name": n} for n in ("all_trials", "undisturbed", "disturbed")],
        "trials": {
            "01_undisturbed_a": {"groups": ["all_trials", "undisturbed"]},
            "02_disturbed_b": {"groups": ["all_trials", "disturbed"]},
        },
    }
    (d / "trials.json").write_text(json.dumps(info))
    return d


def test_evaluate_writes_the_report_and_exits_0(folder: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "report"
    argv = ["evaluate", "--dataset", "broad", str(folder), "--filters", "complementary", "offline:6d"]
    argv += ["--grid", "complementary.tau_acc=log:1:4:2", "--out", str(out), "--no-figures", "--workers", "1"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "| undisturbed | 1 |" in text and "| disturbed | 1 |" in text
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == (2 + 1) * 2 * 3  # settings × trials × metrics
    assert all(np.isfinite(float(r["value"])) for r in rows)
    with open(out / "group_means.csv", newline="") as f:
        groups = [r["group"] for r in csv.DictReader(f)]
    assert list(dict.fromkeys(groups)) == ["all_trials", "undisturbed", "disturbed"]  # the dataset's order


def test_a_failing_run_exits_1_and_still_writes_the_report(folder: Path, tmp_path: Path, capsys) -> None:
    write_trial(folder / "03_broken.hdf5", 3, broken=True)
    out = tmp_path / "report"
    argv = ["evaluate", "--dataset", "broad", str(folder), "--filters", "complementary", "--out", str(out)]
    assert main([*argv, "--no-figures"]) == 1
    err = capsys.readouterr().err
    assert "1 of 3 runs failed" in err and "03_broken" in err
    with open(out / "results.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["trial"] == "03_broken"]
    assert rows and all(r["value"] == "nan" for r in rows)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["evaluate", "--dataset", "broad", "X", "--filters", "cf"], "unknown filter 'cf'"),
        (["evaluate", "--dataset", "nope", "X", "--filters", "complementary"], "unknown dataset kind"),
        (["evaluate", "--filters", "complementary"], "required"),
        (["evaluate", "--dataset", "broad", "X", "--filters", "kalman", "--grid", "mahony.kp=1"], "not in"),
        (["evaluate", "--dataset", "broad", "X", "--filters", "kalman", "--grid", "kp=log:0:1:3"], "log"),
        (["evaluate", "--dataset", "broad", "X", "--filters", "kalman", "--optimise", "kalman.x=2:1"], "LOW"),
        (["evaluate", "--dataset", "broad", "X", "--filters", "kalman", "--metrics", "speed"], "metrics"),
        (["evaluate", "--workers", "0"], "positive integer"),
        (["frobnicate"], "invalid choice"),
    ],
)
def test_usage_errors_exit_2(argv: list[str], message: str, capsys) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "usage:" in err


def test_unreadable_dataset_exits_1(tmp_path: Path, capsys) -> None:
    assert main(["evaluate", "--dataset", "broad", str(tmp_path / "missing"), "--filters", "kalman"]) == 1
    assert "not a directory" in capsys.readouterr().err


def test_help_list_and_version_exit_0(capsys) -> None:
    assert main(["evaluate", "--help"]) == 0
    text = capsys.readouterr().out
    for option in (
        "--dataset KIND DIR",
        "--filters NAME",
        "--grid",
        "--optimise",
        "examples:",
        "exit status",
    ):
        assert option in text
    assert main(["--help"]) == 0
    assert "evaluate" in capsys.readouterr().out
    assert main(["evaluate", "--list"]) == 0
    listed = capsys.readouterr().out
    assert "euler" in listed and "offline" in listed and "dataset kinds: broad" in listed
    assert main(["--version"]) == 0


def test_console_entry_and_python_m_share_exit_codes(folder: Path) -> None:
    ok = subprocess.run(
        [sys.executable, "-m", "imuflow", "evaluate", "--help"], capture_output=True, text=True
    )
    assert ok.returncode == 0 and "usage: imuflow evaluate" in ok.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "imuflow", "evaluate", "--dataset", "broad", str(folder), "--filters", "x"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "unknown filter 'x'" in bad.stderr


def test_evaluate_report_writes_a_self_contained_page(folder: Path, tmp_path: Path, capsys) -> None:
    pytest.importorskip("matplotlib")
    page_dir = tmp_path / "page"
    argv = ["evaluate", "--dataset", "broad", str(folder), "--filters", "complementary", "mahony"]
    argv += ["--grid", "complementary.tau_acc=1,4", "--report", str(page_dir), "--workers", "1"]
    assert main(argv) == 0
    assert f"wrote {page_dir / 'report.html'}" in capsys.readouterr().out
    assert sorted(p.name for p in page_dir.iterdir()) == ["report.html"]  # one file, nothing beside it
    text = (page_dir / "report.html").read_text(encoding="utf-8")
    assert "<script" not in text and "http" not in text
    assert "<td>undisturbed</td>" in text and "<td>disturbed</td>" in text
    assert text.count('src="data:image/png;base64,') == 2  # groups bar chart, tau_acc curve
    # without figures the page still holds the tables and says why
    assert main([*argv[:-4], "--report", str(tmp_path / "plain"), "--no-figures", "--workers", "1"]) == 0
    plain = (tmp_path / "plain" / "report.html").read_text(encoding="utf-8")
    assert "Figures were not asked for." in plain and "base64" not in plain
