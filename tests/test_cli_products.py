"""Every product from the command line: ``imuflow track`` (positions, strides, the report page),
``imuflow batch --product position``, the shared reader options (``--rate`` for files without
timestamps, ``--units``), PyShoe's ``.mat`` layout, and the messages a user reads (warnings without
the library's file:line, errors naming the file, a 6D run that does not speak of a magnetometer)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from imuflow import io, position
from imuflow.cli import main
from imuflow.io import read_result
from imuflow.recording import Recording


@pytest.fixture(scope="module")
def walk_npz(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Recording, position.TrackResult]:
    walk = position.simulate_walk(strides=6, rate=100.0)
    rec = walk.ideal()
    src = tmp_path_factory.mktemp("walk") / "walk.npz"
    io.write(src, Recording(gyr=rec.gyr, acc=rec.acc, rate=100.0, pos=walk.motion.pos, name="walk"))
    return src, io.read(src), position.track(rec.gyr, rec.acc, rate=100.0)


def test_track_writes_positions_strides_and_a_page(walk_npz, tmp_path: Path, capsys) -> None:
    src, _, expected = walk_npz
    out, strides, page = tmp_path / "walk.parquet", tmp_path / "strides.csv", tmp_path / "page"
    pytest.importorskip("pyarrow")
    argv = ["track", str(src), "--out", str(out), "--strides", str(strides), "--report", str(page)]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "6 strides" in text and "against the file's reference" in text
    got = read_result(out)
    # the same numbers as position.track called directly
    np.testing.assert_array_equal(got.pos, expected.pos)
    np.testing.assert_array_equal(got.zupt, expected.zupt)
    assert got.settings["product"] == "position" and got.settings["method"] == "eskf"
    np.testing.assert_array_equal(got.meta["strides"]["length"], expected.strides.length)
    rows = strides.read_text().splitlines()
    assert rows[0].startswith("stride,start,end,duration,length") and len(rows) == 1 + len(expected.strides)
    html = (page / "report.html").read_text(encoding="utf-8")
    assert "Strides" in html and "Against the reference" in html
    # an existing output is not replaced without --overwrite
    assert main(argv) == 2
    assert "exists" in capsys.readouterr().err


def test_track_settings_are_typed_and_checked(walk_npz, capsys) -> None:
    src, rec, _ = walk_npz
    out = src.parent / "ared.csv"
    assert main(["track", str(src), "--causal", "--track-set", "detector.kind=ared", "--out", str(out)]) == 0
    capsys.readouterr()
    want = position.track(rec.gyr, rec.acc, rate=100.0, smooth=False, detector=position.Detector(kind="ared"))
    got = read_result(out)
    np.testing.assert_array_equal(got.pos, want.pos)
    assert got.settings["smooth"] is False and got.settings["detector"]["kind"] == "ared"
    assert main(["track", str(src), "--track-set", "detector.nope=1"]) == 2
    assert "has no field 'nope'" in capsys.readouterr().err
    assert main(["track", str(src), "--track-set", "rate=5"]) == 2
    assert "not a setting of position.track" in capsys.readouterr().err


def test_batch_product_position_equals_track(walk_npz, tmp_path: Path, capsys) -> None:
    src, _, expected = walk_npz
    out = tmp_path / "out"
    assert main(["batch", str(src.parent), "--out", str(out), "--product", "position", "--jobs", "1"]) == 0
    got = read_result(out / "walk.csv")
    np.testing.assert_array_equal(got.pos, expected.pos)
    assert main(["batch", str(src.parent), "--out", str(out), "--causal"]) == 2  # position options alone
    assert "go with --product position" in capsys.readouterr().err


def test_rate_option_reads_a_file_without_timestamps(tmp_path: Path, capsys) -> None:
    rng = np.random.default_rng(0)
    n = 400
    gyr_deg = rng.normal(0, 1.0, (n, 3))
    acc = np.tile([0.0, 0.0, 9.81], (n, 1)) + rng.normal(0, 0.01, (n, 3))
    p = tmp_path / "norate.csv"
    rows = "\n".join(",".join(f"{v:.6f}" for v in (*g, *a)) for g, a in zip(gyr_deg, acc, strict=True))
    p.write_text("gx,gy,gz,ax,ay,az\n" + rows + "\n")
    assert main(["run", str(p)]) == 1
    assert "rate" in capsys.readouterr().err
    assert (
        main(["run", str(p), "--rate", "50", "--units", "gyr=deg/s", "--out", str(tmp_path / "r.csv")]) == 0
    )
    got = read_result(tmp_path / "r.csv")
    assert got.rate == 50.0
    np.testing.assert_allclose(got.recording.gyr, np.radians(np.round(gyr_deg, 6)), rtol=1e-12, atol=1e-15)
    out = capsys.readouterr().out
    assert "6D" in out and "mag rejected" not in out  # a 6D run says nothing of a magnetometer
    assert main(["run", str(p), "--rate", "-3"]) == 2
    out_dir = tmp_path / "b"
    assert (
        main(["batch", str(p), "--rate", "50", "--units", "gyr=deg/s", "--out", str(out_dir), "--jobs", "1"])
        == 0
    )
    assert read_result(out_dir / "norate.csv") == got


def test_warnings_name_the_command_not_the_library(tmp_path: Path, capsys) -> None:
    rows = [f"{i / 100},0.01,0.02,0.0,0.1,0.2,9.8" for i in range(300)]
    rows[100] = rows[99]  # a repeated timestamp
    p = tmp_path / "rep.csv"
    p.write_text("time,gx,gy,gz,ax,ay,az\n" + "\n".join(rows) + "\n")
    assert main(["run", str(p)]) == 0
    err = capsys.readouterr().err
    assert err.startswith("imuflow run: warning: ") and "rep.csv" in err and "_common.py" not in err


def test_errors_from_processing_name_the_file(tmp_path: Path, capsys) -> None:
    g = np.zeros((50, 3))
    g[10] = np.inf
    src = tmp_path / "inf.npz"
    io.write(src, Recording(gyr=g, acc=np.tile([0.0, 0.0, 9.81], (50, 1)), rate=100.0))
    assert main(["run", str(src)]) == 1
    err = capsys.readouterr().err
    assert "inf.npz" in err and "finite" in err


def test_pyshoe_mat_layout(tmp_path: Path) -> None:
    scipy_io = pytest.importorskip("scipy.io")
    n = 300
    t = 0.005 + np.arange(n) / 200.0
    imu = np.column_stack([np.tile([0.0, 0.0, -9.81], (n, 1)), np.zeros((n, 3))])  # z points down
    gt = np.column_stack([np.linspace(0, 1, n), np.linspace(0, 2, n), np.zeros(n)])
    p = tmp_path / "trial.mat"
    scipy_io.savemat(p, {"imu": imu, "ts": t, "gt": gt, "zv_shoe_opt": np.ones(n)})
    rec = io.read(p)
    assert rec.name == "trial" and rec.meta["layout"] == "pyshoe" and len(rec) == n
    np.testing.assert_array_equal(rec.acc, imu[:, :3])
    np.testing.assert_array_equal(rec.gyr, imu[:, 3:])
    np.testing.assert_array_equal(rec.pos, gt * [1, -1, 1])  # VICON's mirrored y, negated
    np.testing.assert_allclose(rec.time, t)


def test_pyshoe_shared_trials() -> None:
    folder = Path(__file__).parents[1] / "../shared/data/walking/pyshoe_vicon"
    files = sorted(folder.glob("*.mat"))
    if not files:
        pytest.skip(f"the PyShoe trials are not in {folder}")
    rec = io.read(files[0])
    assert rec.pos is not None and rec.acc[:50, 2].mean() < -9.0  # at rest, z down
    assert dataclasses.is_dataclass(rec)


def test_hostile_files_are_summary_rows_and_leave_no_output(tmp_path: Path, capsys) -> None:
    """A folder of hostile files with two good ones: every bad file is a failed row naming it and
    its problem, exit status 1, no partial output; the good files' results are intact."""
    d = tmp_path / "in"
    d.mkdir()
    rows = [f"{i / 100},0.01,0.02,0.0,0.1,0.2,9.8" for i in range(300)]
    head = "time,gx,gy,gz,ax,ay,az\n"
    (d / "good1.csv").write_text(head + "\n".join(rows) + "\n")
    (d / "good2.csv").write_text(head + "\n".join(rows[:200]) + "\n")
    bad = {
        "empty.csv": "",
        "header_only.csv": head,
        "text.csv": head + "\n".join([*rows[:20], rows[20].replace("0.02", "abc"), *rows[21:]]),
        "inf.csv": head + "\n".join([*rows[:20], rows[20].replace("0.02", "inf"), *rows[21:]]),
        "short_middle.csv": head + "\n".join([*rows[:20], "0.2,0,0", *rows[21:]]),
    }
    for name, text in bad.items():
        (d / name).write_text(text)
    (d / "random.csv").write_bytes(np.random.default_rng(1).bytes(4096))
    (d / "misnamed.npz").write_text(head + "\n".join(rows))  # text under an archive's name
    (d / "truncated.npz").write_bytes(b"PK\x03\x04" + b"\x00" * 50)
    out = tmp_path / "out"
    assert main(["batch", str(d), "--out", str(out), "--jobs", "1", "-q"]) == 1
    table = capsys.readouterr().out
    assert "10 input(s): 2 done, 0 skipped (output exists), 8 failed" in table
    for name in [*bad, "random.csv", "misnamed.npz", "truncated.npz"]:
        line = next(ln for ln in table.splitlines() if ln.startswith(str(d / name)))
        assert "failed" in line and ("FileFormatError" in line or "Error" in line), line
    assert "'abc' is not a number" in table and "infinite value" in table and "3 cells" in table
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == ["good1.csv", "good2.csv"]
    assert len(read_result(out / "good1.csv")) == 300 and len(read_result(out / "good2.csv")) == 200
    assert not [p for p in out.rglob("*") if ".imuflow-tmp-" in p.name]
    for name in ("text.csv", "random.csv"):
        assert main(["info", str(d / name)]) == 1
        assert name in capsys.readouterr().err


def test_kinematics_command_on_a_simulated_session(tmp_path: Path, capsys) -> None:
    """``imuflow kinematics`` on a .mat of four simulated sensors (structs named like the
    full-body recording): the same angles as the library's pipeline, a result file with the
    joints and positions, the report page; a missing segment is a usage error naming it."""
    scipy_io = pytest.importorskip("scipy.io")
    from imuflow import kinematics as K

    sim = K.simulate_arm("reach", repetitions=2, seed=3, heading=0.7)
    fwd = [float(np.cos(0.7)), float(np.sin(0.7)), 0.0]
    names = {
        "trunk": "upper_back",
        "upper_arm": "upper_arm_right",
        "forearm": "forearm_right",
        "hand": "hand_right",
    }
    mat = {names[k]: {"gyr": r.gyr, "acc": r.acc} for k, r in sim.recordings.items()}
    mat["t"] = sim.recordings["upper_arm"].time
    p = tmp_path / "arm.mat"
    scipy_io.savemat(p, mat)
    out, page = tmp_path / "arm.h5", tmp_path / "page"
    pytest.importorskip("h5py")
    assert main(["kinematics", str(p)]) == 2  # a trunk sensor needs its forward direction
    assert "--trunk-axis" in capsys.readouterr().err
    argv = [
        "kinematics",
        str(p),
        "--forward",
        ",".join(map(str, fwd)),
        "--out",
        str(out),
        "--report",
        str(page),
    ]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "right arm" in text and "upper_arm=upper_arm_right" in text and "calibration" in text
    got = read_result(out)
    assert sorted(got.joints) == ["right_elbow", "right_shoulder", "right_wrist"]
    assert {"elbow", "wrist", "hand"} <= set(got.points)
    # the library's own pipeline on the same file gives the same elbow angles
    recs = {k: io.read(p, sensor=v) for k, v in names.items()}
    import dataclasses as dc

    recs = {k: dc.replace(r, mag=None) for k, r in recs.items()}
    q = K.orientations(recs)
    cal = K.calibrate(recs, q, model=K.ArmModel(side="right"), forward=fwd)
    want = K.arm_kinematics(cal.segments(q), K.ArmModel(side="right"))
    np.testing.assert_array_equal(got.joints["right_elbow"].angles, want.elbow.angles)
    assert "Range of motion" in (page / "report.html").read_text(encoding="utf-8")
    # the same as a batch product: one result per file of several sensors, equal to the command's
    argv = [
        "batch",
        str(p),
        "--product",
        "arm",
        "--forward",
        ",".join(map(str, fwd)),
        "--out",
        str(tmp_path / "b"),
    ]
    assert main([*argv, "--jobs", "1", "--out-format", "result-hdf5"]) == 0
    capsys.readouterr()
    np.testing.assert_array_equal(
        read_result(tmp_path / "b" / "arm.h5").joints["right_elbow"].angles, got.joints["right_elbow"].angles
    )
    assert main(["batch", str(p), "--out", str(tmp_path / "c"), "--side", "left"]) == 2  # arm options alone
    assert "go with --product arm" in capsys.readouterr().err
    # a file without a forearm: a usage error naming what is missing
    del mat["forearm_right"]
    scipy_io.savemat(tmp_path / "noforearm.mat", mat)
    assert main(["kinematics", str(tmp_path / "noforearm.mat"), "--forward", "1,0,0"]) == 2
    assert "No sensor found for forearm" in capsys.readouterr().err
    assert main(["kinematics", str(p), "--map", "forearm=nope", "--forward", "1,0,0"]) == 2
    assert "has no sensor 'nope'" in capsys.readouterr().err


def test_bad_destinations_fail_before_any_output(walk_npz, tmp_path: Path, capsys) -> None:
    """A destination that cannot be written is refused before the work starts, so the other
    outputs are not left behind: an empty name (it would mean the current folder), a file
    given as the report folder, a figure name matplotlib cannot write."""
    src, _, _ = walk_npz
    out = tmp_path / "w.csv"
    assert main(["track", str(src), "--out", ""]) == 2
    assert "expected a file or folder name" in capsys.readouterr().err
    (tmp_path / "page").write_text("not a folder")
    assert main(["track", str(src), "--out", str(out), "--report", str(tmp_path / "page")]) == 2
    assert "--report" in capsys.readouterr().err and not out.exists()
    assert main(["run", str(src), "--out", str(out), "--plot", str(tmp_path / "fig.csv")]) == 2
    assert "--plot" in capsys.readouterr().err and not out.exists()
    assert main(["track", str(src), "--out", str(out), "--strides", str(tmp_path / "new" / "s.csv")]) == 0
    assert out.exists() and (tmp_path / "new" / "s.csv").exists()  # the strides' folder is made


def test_a_failed_batch_says_so_even_quietly(walk_npz, tmp_path: Path, capsys) -> None:
    import shutil

    src, _, _ = walk_npz
    (tmp_path / "in").mkdir()
    shutil.copy(src, tmp_path / "in" / src.name)
    assert main(["batch", str(tmp_path / "in"), "--out", str(tmp_path / "o"), "-q", "--rate", "50"]) == 1
    assert "imuflow batch: error: 1 of 1 input(s) failed" in capsys.readouterr().err
    assert main(["batch", "", "--out", str(tmp_path / "o")]) == 2
