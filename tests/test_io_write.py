"""Result files (imuflow.io.results): CSV, Parquet and HDF5 read back to what was written,
in one piece or in chunks, with positions, joint angles, diagnostics and metadata."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import imuflow
from imuflow import io, kinematics, position, rotation, simulate
from imuflow.errors import FileFormatError, ImuflowError, SequenceError
from imuflow.io.results import ResultFile, concat, open_writer, read_result, write_result
from imuflow.recording import Recording

SUFFIX = {"result-csv": ".csv", "result-parquet": ".parquet", "result-hdf5": ".h5"}
FORMATS = list(SUFFIX)


def _needs(fmt: str) -> None:
    if fmt == "result-parquet":
        pytest.importorskip("pyarrow")
    if fmt == "result-hdf5":
        pytest.importorskip("h5py")


@pytest.fixture(scope="module")
def sim() -> Recording:
    rec = simulate.simulate(simulate.random_motion(20.0, 100.0, seed=3), seed=3)
    # The simulator's meta holds its error model (arrays in nested dicts): kept as JSON + arrays.
    return Recording(
        gyr=rec.gyr, acc=rec.acc, mag=rec.mag, rate=rec.rate, quat=rec.quat, pos=rec.pos,
        valid=np.arange(len(rec)) % 7 != 0, name="sim 3", meta={"seed": 3, "errors": rec.meta["errors"]},
    )  # fmt: skip


@pytest.fixture(scope="module")
def full(sim: Recording) -> ResultFile:
    """A result with everything: signals, reference, orientation, diagnostics, positions, joints."""
    f = imuflow.ComplementaryFilter(tau_acc=2.0)
    res = f.run(sim)
    trk = position.track(sim.gyr, sim.acc, rate=sim.rate, zupt=np.arange(len(sim)) % 50 < 10)
    upper = res.quat
    fore = rotation.multiply(upper, rotation.from_euler("ZXY", [[60.0, -5.0, 30.0]], degrees=True))
    joints = [
        kinematics.joint_angles("elbow", upper, fore),
        kinematics.joint_angles("shoulder", np.array([1.0, 0, 0, 0]), upper, side="left"),
    ]
    rf = ResultFile.of(sim, res, filter=f, track=trk, joints=joints, meta={"operator": "A. B.", "trial": 3})
    arm = kinematics.arm_kinematics({"upper_arm": upper, "forearm": fore})
    rf.points = ResultFile.of(sim, joints=arm).points  # elbow, wrist, hand (+ in the trunk frame)
    assert set(rf.points) == {"elbow", "wrist", "hand", "elbow_trunk", "wrist_trunk", "hand_trunk"}
    return rf


def _same_rotation(a: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> bool:
    return bool(np.max(rotation.angle_between(a, b)) < tol)


@pytest.mark.parametrize("fmt", FORMATS)
def test_quaternion_files_read_back_equal(fmt: str, full: ResultFile, tmp_path: Path) -> None:
    _needs(fmt)
    path = tmp_path / f"out{SUFFIX[fmt]}"
    write_result(path, full)
    back = read_result(path)
    assert back == full
    assert back.settings["filter"] == "complementary" and back.settings["settings"]["tau_acc"] == 2.0
    assert back.version == imuflow.__version__
    assert back.meta == {"operator": "A. B.", "trial": 3}
    assert set(back.joints) == {"right_elbow", "left_shoulder"}
    # The registry reads the input signals back to the very Recording, content sniffed.
    assert io.guess_format(path) == fmt
    assert io.read(path) == full.recording


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize(
    ("orientation", "seq", "degrees"),
    [("matrix", "ZYX", False), ("euler", "ZYX", True), ("euler", "xyz", False), ("euler", "ZXZ", True)],
)
def test_matrix_and_euler_read_back_to_the_same_rotation(
    fmt: str, orientation: str, seq: str, degrees: bool, full: ResultFile, tmp_path: Path
) -> None:
    _needs(fmt)
    path = tmp_path / f"out{SUFFIX[fmt]}"
    write_result(path, full, orientation=orientation, seq=seq, degrees=degrees)
    back = read_result(path)
    assert _same_rotation(back.result.quat, full.result.quat)
    # Everything but the quaternion's representation is exact.
    back.result.quat = full.result.quat
    if degrees:  # joint angles went through degrees and back
        for k, ja in back.joints.items():
            np.testing.assert_allclose(ja.angles, full.joints[k].angles, rtol=1e-14, atol=1e-15)
            ja.angles = full.joints[k].angles
    assert back == full


def test_euler_columns_and_units(full: ResultFile, tmp_path: Path) -> None:
    path = tmp_path / "e.csv"
    write_result(path, full, orientation="euler", seq="ZYX", degrees=True)
    lines = path.read_text().splitlines()
    header = lines[1].split(",")
    assert header[:4] == ["time", "gyr_x", "gyr_y", "gyr_z"]
    i = header.index("euler1_Z")
    assert header[i : i + 3] == ["euler1_Z", "euler2_Y", "euler3_X"]
    row = np.array(lines[2 + 100].split(","), dtype=float)
    np.testing.assert_allclose(
        row[i : i + 3], full.result.euler("ZYX", degrees=True)[100], rtol=0, atol=1e-12
    )
    names = "bias_x rest acc_rejected mag_rejected gyr_missing gap pos_x vel_z zupt right_elbow.flexion"
    for name in [*names.split(), "right_elbow.gimbal", "ref_q_w", "valid", "wrist_trunk_z"]:
        assert name in header, name
    assert '"degrees": true' in lines[0] and '"version": "' in lines[0]


def test_timestamped_recording_without_result(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.005, 0.015, 300))
    rec = Recording(
        gyr=rng.normal(size=(300, 3)), acc=rng.normal(size=(300, 3)), timestamps=t, name="irregular"
    )
    for fmt in FORMATS:
        _needs(fmt)
        path = tmp_path / f"r{SUFFIX[fmt]}"
        io.write(path, rec)  # the suffix picks the writer
        assert io.read(path) == rec
        assert read_result(path).result is None


def test_without_signals_the_result_reads_back_but_not_a_recording(full: ResultFile, tmp_path: Path) -> None:
    path = tmp_path / "lean.csv"
    lean = ResultFile.of(full.recording, full.result, signals=False)
    write_result(path, lean)
    assert read_result(path) == lean
    with pytest.raises(FileFormatError, match="without its input signals"):
        io.read(path)


@pytest.mark.parametrize("fmt", FORMATS)
def test_written_in_chunks_equals_written_at_once(fmt: str, sim: Recording, tmp_path: Path) -> None:
    _needs(fmt)
    f = imuflow.ComplementaryFilter()
    one, parts = tmp_path / f"one{SUFFIX[fmt]}", tmp_path / f"parts{SUFFIX[fmt]}"
    write_result(one, ResultFile.of(sim, f.run(sim), filter=f))
    g = imuflow.ComplementaryFilter()
    with open_writer(parts) as w:
        for i, chunk in enumerate(io.slice_recording(sim, 333)):
            res = g.run(chunk) if i == 0 else g.update(chunk)
            w.append(ResultFile.of(chunk, res, filter=f))
    assert read_result(parts) == read_result(one)
    if fmt == "result-csv":
        assert parts.read_bytes() == one.read_bytes()
    # ... and reading it in chunks gives the chunks back.
    chunks = list(io.read_chunks(parts, 500))
    assert [len(c) for c in chunks] == [500, 500, 500, 500]
    assert concat([ResultFile.of(c) for c in chunks]).recording == read_result(one).recording


def test_an_hdf5_file_written_in_its_last_append_is_contiguous(sim: Recording, tmp_path: Path) -> None:
    _needs("result-hdf5")
    import h5py

    f = imuflow.ComplementaryFilter()
    rf = ResultFile.of(sim, f.run(sim), filter=f)
    whole, chunked = tmp_path / "whole.h5", tmp_path / "chunked.h5"
    write_result(whole, rf)
    with open_writer(chunked) as w:
        w.append(rf)
    with h5py.File(whole) as a, h5py.File(chunked) as b:
        assert sorted(a) == sorted(b)
        assert all(a[k].chunks is None and b[k].chunks is not None for k in a)
    assert read_result(whole) == read_result(chunked) == read_result(tmp_path / "whole.h5")
    assert [len(c) for c in io.read_chunks(whole, 1500)] == [1500, 500]
    with pytest.raises(FileFormatError, match="last chunk"), open_writer(tmp_path / "x.h5") as w:
        w.append(rf, last=True)
        w.append(rf)
    assert not (tmp_path / "x.h5").exists()


def test_npz_streams_in_chunks(sim: Recording, tmp_path: Path) -> None:
    rec = Recording(
        gyr=sim.gyr, acc=sim.acc, mag=sim.mag, rate=sim.rate, quat=sim.quat, name="x", meta={"k": 1}
    )
    path = tmp_path / "r.npz"
    io.write(path, rec)
    chunks = list(io.read_chunks(path, 777))
    assert [len(c) for c in chunks] == [777, 777, 446]
    expect = list(io.slice_recording(rec, 777))
    assert all(a == b for a, b in zip(chunks, expect, strict=True))


def test_a_failed_write_leaves_no_file(sim: Recording, tmp_path: Path) -> None:
    path = tmp_path / "x.csv"
    with pytest.raises(RuntimeError), open_writer(path) as w:
        w.append(ResultFile.of(sim))
        raise RuntimeError("disk full")
    assert not path.exists()


def test_bad_arguments_and_files_are_clear_errors(sim: Recording, full: ResultFile, tmp_path: Path) -> None:
    with pytest.raises(FileFormatError, match="`orientation`"):
        write_result(tmp_path / "a.csv", full, orientation="axis-angle")
    with pytest.raises(SequenceError):
        write_result(tmp_path / "a.csv", full, orientation="euler", seq="ZZY")
    with pytest.raises(FileFormatError, match="`recording`"):
        write_result(tmp_path / "a.csv", full.result)
    with pytest.raises(FileFormatError, match="JSON values or arrays"):
        write_result(tmp_path / "a.csv", ResultFile.of(sim, meta={"when": object()}))
    with pytest.raises(FileFormatError, match="Cannot tell the result format"):
        write_result(tmp_path / "a.txt", full)
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    with pytest.raises(FileFormatError, match="not an imuflow result CSV"):
        read_result(tmp_path / "other.csv")
    with pytest.raises(ImuflowError, match="`size`"):
        list(io.read_chunks(tmp_path / "other.csv", 0))
    with pytest.raises(FileFormatError, match="`pos`"):
        ResultFile(time=np.arange(10.0), pos=np.zeros((9, 3)))


def test_module_examples_run() -> None:
    import doctest

    from imuflow.io import npz, results

    for m in (results, npz):
        r = doctest.testmod(m, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
        assert r.failed == 0, f"{r.failed} of {r.attempted} examples failed in {m.__name__}"


def test_csv_text_is_shortest_round_trip() -> None:
    from imuflow import _core

    rng = np.random.default_rng(3)
    table = np.concatenate(
        [
            rng.normal(size=(500, 4)) * 10.0 ** rng.integers(-300, 300, (500, 4)),
            [[0.0, -0.0, 5e-324, np.finfo(float).max], [np.nan, np.inf, -np.inf, 0.1]],
        ]
    )
    text = _core.io_csv_rows(np.ascontiguousarray(table)).tobytes().decode()
    cells = [row.split(",") for row in text.splitlines()]
    back = np.array([[float(c) for c in row] for row in cells])
    assert np.array_equal(back.view(np.int64)[~np.isnan(back)], table.view(np.int64)[~np.isnan(table)])
    assert cells[-1] == ["NaN", "inf", "-inf", "0.1"]
    # no longer than Python's own shortest form (repr), value by value
    assert all(len(c) <= len(repr(float(c))) + 2 for row in cells for c in row)
    with pytest.raises(ImuflowError, match="table"):
        _core.io_csv_rows(np.zeros(6))
