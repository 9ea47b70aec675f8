"""The ``imuflow`` command line on a small BROAD-format folder written by the test: exit codes, files."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from imuflow import io, simulate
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


# ----- imuflow run / imuflow batch --------------------------------------------------------------------
def _npz_folder(d: Path) -> Path:
    from imuflow import io
    from imuflow.recording import Recording

    d.mkdir()
    for i in range(2):
        r = simulate.simulate(simulate.random_motion(8.0, 100.0, seed=i), seed=i)
        io.write(d / f"rec{i}.npz", Recording(gyr=r.gyr, acc=r.acc, mag=r.mag, rate=100.0, name=f"rec{i}"))
    return d


def test_run_writes_a_result_equal_to_the_python_api(tmp_path: Path, capsys) -> None:
    import imuflow
    from imuflow import io

    src = _npz_folder(tmp_path / "in") / "rec0.npz"
    out = tmp_path / "rec0.parquet"
    pytest.importorskip("pyarrow")
    argv = ["run", str(src), "--filter", "kalman", "--set", "acc_gate=2", "--set", "rest_detection=false"]
    assert main([*argv, "--out", str(out), "--orientation", "euler", "--degrees"]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    got = io.read_result(out)
    f = imuflow.KalmanFilter(acc_gate=2.0, rest_detection=False)
    expect = f.run(io.read(src))
    assert np.max(imuflow.rotation.angle_between(got.result.quat, expect.quat)) < 1e-9
    assert got.settings["settings"]["acc_gate"] == 2.0 and got.settings["settings"]["rest_detection"] is False
    assert main([*argv, "--out", str(out)]) == 2  # exists: not overwritten
    assert "exists" in capsys.readouterr().err
    assert main([*argv, "--out", str(out), "--overwrite"]) == 0


@pytest.mark.parametrize(
    ("sets", "message"),
    [
        (["--set", "nope=1"], "no setting 'nope'"),
        (["--set", "tau_acc"], "KEY=VALUE"),
        (["--set", "tau_acc=1,2"], "one value"),
        (["--set", "tau_acc=-1"], "tau_acc"),
        (["--orientation", "euler", "--seq", "ZZX"], "ZZX"),
    ],
)
def test_run_usage_errors_exit_2(tmp_path: Path, capsys, sets: list[str], message: str) -> None:
    src = _npz_folder(tmp_path / "in") / "rec0.npz"
    assert main(["run", str(src), *sets]) == 2
    assert message in capsys.readouterr().err


def test_run_errors_on_the_file_exit_1_and_plot_is_optional(tmp_path: Path, capsys) -> None:
    import importlib.util

    (tmp_path / "junk.npz").write_bytes(b"junk")
    assert main(["run", str(tmp_path / "junk.npz")]) == 1
    assert "junk.npz" in capsys.readouterr().err
    src = _npz_folder(tmp_path / "in") / "rec1.npz"
    if importlib.util.find_spec("matplotlib") is None:
        assert main(["run", str(src), "--plot", str(tmp_path / "o.png")]) == 2
        assert "matplotlib" in capsys.readouterr().err
    else:
        argv = ["run", str(src), "--plot", str(tmp_path / "o.png"), "--report", str(tmp_path / "page")]
        assert main(argv) == 0
        assert (tmp_path / "o.png").stat().st_size > 10_000
        page = (tmp_path / "page" / "report.html").read_text()
        assert "<img" in page and "rec1" in page
        capsys.readouterr()
    assert main(["run", str(src), "--set", "acc_gate=none"]) == 0
    assert "rec1.npz: 800 samples, 8.0 s at 100 Hz, 9D" in capsys.readouterr().out


def test_batch_exit_codes_summary_and_resume(tmp_path: Path, capsys) -> None:
    d = _npz_folder(tmp_path / "in")
    (d / "bad.npz").write_bytes(b"not a zip")
    out = tmp_path / "out"
    assert main(["batch", str(d), "--out", str(out), "--jobs", "1", "--set", "tau_acc=2"]) == 1
    text = capsys.readouterr().out
    assert "3 input(s): 2 done, 0 skipped (output exists), 1 failed" in text and "bad.npz" in text
    # a rerun reports the failure again without retrying it; --retry-failed retries it
    assert main(["batch", str(d), "--out", str(out), "--jobs", "1", "--set", "tau_acc=2"]) == 1
    text = capsys.readouterr().out
    assert "in an earlier run; --retry-failed tries again" in text and "2 skipped" in text
    argv = ["batch", str(d), "--out", str(out), "--jobs", "1", "--set", "tau_acc=2", "--retry-failed"]
    assert main(argv) == 1
    assert "earlier run" not in capsys.readouterr().out
    (d / "bad.npz").unlink()
    assert main(["batch", str(d / "*.npz"), "--out", str(out), "--jobs", "1", "--all"]) == 0
    text = capsys.readouterr().out
    assert "2 input(s): 0 done, 2 skipped" in text and "rec0.npz  skipped" in text
    assert sorted(p.name for p in out.iterdir()) == ["rec0.csv", "rec1.csv"]
    assert main(["batch", str(d), "--out", str(out), "--filter", "nofilter"]) == 2
    assert main(["batch", str(tmp_path / "empty*"), "--out", str(out)]) == 1


def test_batch_as_a_console_script(tmp_path: Path) -> None:
    d = _npz_folder(tmp_path / "in")
    out = tmp_path / "out"
    cmd = [
        sys.executable,
        "-m",
        "imuflow",
        "batch",
        str(d),
        "--out",
        str(out),
        "--jobs",
        "2",
        "--out-format",
        "result-hdf5",
    ]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "2 input(s): 2 done" in p.stdout and p.stderr == ""  # not a terminal: no progress bar
    assert sorted(x.name for x in out.iterdir()) == ["rec0.h5", "rec1.h5"]


def test_batch_over_hostile_files_reports_each_and_keeps_the_good(tmp_path: Path) -> None:
    """Text and infinities in CSV and .npz inputs: one summary row each naming the file and the
    problem, exit 1, no partial output; the good files' outputs are whole, and the readers'
    warnings from the worker processes print as imuflow's, not with a library file:line."""
    d = tmp_path / "in"
    d.mkdir()
    rows = [f"{i / 100},0.01,0.02,0.0,0.1,0.2,9.8" for i in range(300)]
    head = "time,gx,gy,gz,ax,ay,az\n"
    (d / "good.csv").write_text(head + "\n".join(rows) + "\n")
    nan = list(rows)
    nan[40] = "0.4,,0.02,0.0,0.1,0.2,9.8"
    (d / "holes.csv").write_text(head + "\n".join(nan) + "\n")
    text = list(rows)
    text[7] = "0.07,1.0,abc,0.0,0.1,0.2,9.8"
    (d / "text.csv").write_text(head + "\n".join(text) + "\n")
    inf = list(rows)
    inf[19] = "0.19,inf,0.02,0.0,0.1,0.2,9.8"
    (d / "inf.csv").write_text(head + "\n".join(inf) + "\n")
    n = 100
    gyr = np.zeros((n, 3))
    gyr[30, 2] = np.inf
    np.savez(d / "inf.npz", _imuflow=np.array('{"format": "imuflow.recording/1", "rate": 100.0}'),
             gyr=gyr, acc=np.tile([0.0, 0.0, 9.81], (n, 1)))  # fmt: skip
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "imuflow", "batch", str(d), "--out", str(out), "--jobs", "2"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert p.returncode == 1, p.stderr
    assert "5 input(s): 2 done, 0 skipped (output exists), 3 failed" in p.stdout
    summary = {line.split()[0]: line for line in p.stdout.splitlines()[2:]}
    assert "line 9, column 'gy': 'abc' is not a number" in summary[str(d / "text.csv")]
    assert "line 21, column 'gx': an infinite value" in summary[str(d / "inf.csv")]
    assert "inf.npz: an infinite value in column gyr[:, 2] of data row 30" in summary[str(d / "inf.npz")]
    assert sorted(x.name for x in out.iterdir()) == [".imuflow-failed.json", "good.csv", "holes.csv"]
    assert len(io.read_result(out / "good.csv")) == 300
    assert "imuflow batch: warning: " in p.stderr and "holes.csv: 1 gyroscope rows of 300" in p.stderr
    assert ".py:" not in p.stderr, p.stderr  # no library file:line
