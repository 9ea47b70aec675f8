"""The readers of :mod:`imuflow.io`: every format on small files written here (so CI without data
covers each reader) and on the shared recordings (skipped with a reason when absent); every
warning (units, timestamps, gaps) and every error (a FileFormatError naming the file/column);
and ``imuflow info``."""

from __future__ import annotations

import contextlib
import doctest
import importlib
import json
import os
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import walking_data
from conftest import broad_path

from imuflow import io
from imuflow.cli import main
from imuflow.errors import (
    FileFormatError,
    GapWarning,
    ImuflowWarning,
    MissingDataWarning,
    TimestampWarning,
    TruncatedWarning,
    UnitWarning,
)
from imuflow.recording import Recording

G = 9.80665
DEG = np.pi / 180
FULLBODY = Path(os.environ.get("IMUFLOW_FULLBODY", Path(__file__).parents[1] / "../shared/data/fullbody"))
MAT = FULLBODY / "full_body_example_data.mat"


def motion(n: int = 500, rate: float = 100.0, seed: int = 0) -> dict[str, np.ndarray]:
    """A sensor swinging at up to ≈ 300 °/s, in SI units, with the Earth's field in µT."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    gyr = np.column_stack([5.0 * np.sin(2 * np.pi * t), 2.0 * np.cos(3 * t), 0.5 * np.sin(t)])
    gyr += 0.01 * rng.standard_normal((n, 3))
    acc = np.tile([0.0, 0.0, G], (n, 1)) + 0.5 * rng.standard_normal((n, 3))
    mag = np.tile([20.0, 0.0, -40.0], (n, 1)) + 0.3 * rng.standard_normal((n, 3))
    return {"t": t, "gyr": gyr, "acc": acc, "mag": mag}


def write_csv(path: Path, header: list[str], columns: list[np.ndarray], delimiter: str = ",") -> Path:
    table = np.column_stack(columns)
    with open(path, "w") as f:
        f.write(delimiter.join(header) + "\n")
        for row in table:
            f.write(delimiter.join(f"{x:.9g}" for x in row) + "\n")
    return path


@contextlib.contextmanager
def no_warnings() -> Iterator[None]:
    """Any imuflow warning inside is an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", ImuflowWarning)
        yield


# --------------------------------------------------------------------------------------------
# generic CSV
# --------------------------------------------------------------------------------------------


def test_csv_with_a_mapping_declared_units_and_a_rate(tmp_path: Path) -> None:
    m = motion()
    p = write_csv(
        tmp_path / "log.csv",
        ["GX", "GY", "GZ", "AX", "AY", "AZ", "MX", "MY", "MZ"],
        [m["gyr"] / DEG, m["acc"] / G, m["mag"] / 100.0],
    )
    cols = {"gyr": ["GX", "GY", "GZ"], "acc": ["AX", "AY", "AZ"], "mag": ["MX", "MY", "MZ"]}
    with no_warnings():
        rec = io.read(
            p, format="csv", columns=cols, units={"gyr": "deg/s", "acc": "g", "mag": "gauss"}, rate=100
        )
    assert rec.rate == 100.0 and rec.timestamps is None and len(rec) == 500
    np.testing.assert_allclose(rec.gyr, m["gyr"], rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(rec.acc, m["acc"], rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(rec.mag, m["mag"], rtol=1e-8, atol=1e-7)
    assert rec.meta["units"] == {"gyr": "deg/s", "acc": "g", "mag": "gauss"}
    assert rec.meta["columns"]["acc"] == ["AX", "AY", "AZ"] and rec.meta["format"] == "csv"
    # indices work as well as names
    rec2 = io.read(
        p,
        format="csv",
        columns={"gyr": [0, 1, 2], "acc": [3, 4, 5]},
        units={"gyr": "dps", "acc": "G"},
        rate=100,
    )
    np.testing.assert_array_equal(rec2.gyr, rec.gyr)


def test_csv_finds_columns_time_and_units_in_the_header(tmp_path: Path) -> None:
    m = motion()
    header = [
        "timestamp [ms]",
        "gyro_x [deg/s]",
        "gyro_y [deg/s]",
        "gyro_z [deg/s]",
        "acc_x [g]",
        "acc_y [g]",
        "acc_z [g]",
    ]
    p = write_csv(
        tmp_path / "auto.tsv", header, [m["t"] * 1000, m["gyr"] / DEG, m["acc"] / G], delimiter="\t"
    )
    with no_warnings():
        rec = io.read(p)  # .tsv → csv by suffix, the rest from the header
    assert rec.meta["units"] == {"gyr": "deg/s", "acc": "g"}
    np.testing.assert_allclose(rec.timestamps, m["t"], atol=1e-9)
    np.testing.assert_allclose(rec.gyr, m["gyr"], rtol=1e-8, atol=1e-9)
    # semicolons and a comment block
    q = tmp_path / "semi.csv"
    q.write_text("# exported by a logger\n" + p.read_text().replace("\t", ";"))
    assert io.read(q) == io.read(q)
    np.testing.assert_allclose(io.read(q).acc, rec.acc)


def test_csv_empty_cells_are_missing_values(tmp_path: Path) -> None:
    p = tmp_path / "gaps.csv"
    rows = [f"{i / 100},0.1,0.2,0.3,0,0,9.81" for i in range(50)]
    rows[7] = "0.07,,,,0,0,9.81"
    p.write_text("t,gx,gy,gz,ax,ay,az\n" + "\n".join(rows))
    with pytest.warns(MissingDataWarning, match=r"gaps\.csv: 1 gyroscope rows of 50 have empty or NaN"):
        rec = io.read(p)
    assert np.isnan(rec.gyr[7]).all() and np.isfinite(rec.gyr[8]).all()
    assert rec.meta["missing"] == {"gyr": 1, "acc": 0}
    # comment and blank lines among the data are skipped
    rows[7] = "0.07,0.1,0.2,0.3,0,0,9.81"
    p.write_text("t,gx,gy,gz,ax,ay,az\n" + "\n".join(rows[:20]) + "\n# paused\n\n" + "\n".join(rows[20:]))
    assert len(io.read(p)) == 50


def test_csv_errors_name_the_file_and_the_column(tmp_path: Path) -> None:
    m = motion(50)
    p = write_csv(tmp_path / "e.csv", ["gx", "gy", "gz", "ax", "ay", "az"], [m["gyr"], m["acc"]])
    with pytest.raises(FileFormatError, match=r"e\.csv.*no column 'wz'"):
        io.read(p, columns={"gyr": ["gx", "gy", "wz"], "acc": ["ax", "ay", "az"]}, rate=100)
    with pytest.raises(FileFormatError, match=r"e\.csv.*no time column.*rate"):
        io.read(p)
    with pytest.raises(FileFormatError, match=r"e\.csv.*gx, gy, gz.*unknown gyr unit \"furlong/s\""):
        io.read(p, rate=100, units={"gyr": "furlong/s"})
    with pytest.raises(FileFormatError, match=r"columns\['gyr'\]"):
        io.read(p, rate=100, columns={"gyr": ["gx"], "acc": ["ax", "ay", "az"]})
    with pytest.raises(FileFormatError, match="positive number of Hz"):
        io.read(p, rate=-1)
    q = write_csv(tmp_path / "noacc.csv", ["time", "gx", "gy", "gz"], [m["t"], m["gyr"]])
    with pytest.raises(FileFormatError, match=r"noacc\.csv.*no acc columns"):
        io.read(q)
    bad = tmp_path / "bad.csv"
    bad.write_text("t,gx,gy,gz,ax,ay,az\n0,0,0,0,0,0,9.8\nnan,0,0,0,0,0,9.8\n")
    with pytest.raises(FileFormatError, match=r"bad\.csv.*column t.*non-finite time in data row 1"):
        io.read(bad)
    with pytest.raises(FileFormatError, match="existing file"):
        io.read(tmp_path / "missing.csv")
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(FileFormatError, match=r"empty\.csv.*no header"):
        io.read(tmp_path / "empty.csv")
    (tmp_path / "x.bin").write_bytes(b"\x00\x01garbage")
    with pytest.raises(FileFormatError, match=r"Cannot tell the format of .*x\.bin"):
        io.read(tmp_path / "x.bin")


@pytest.mark.parametrize(
    ("cell", "message"),
    [
        ("abc", r"h\.csv', line 22, column 'gy': 'abc' is not a number"),
        ("1.0.2", r"h\.csv', line 22, column 'gy': '1\.0\.2' is not a number"),
        ("inf", r"h\.csv', line 22, column 'gy': an infinite value"),
        ("-Infinity", r"h\.csv', line 22, column 'gy': an infinite value"),
    ],
)
def test_csv_text_and_infinite_cells_are_errors_naming_file_line_and_column(
    tmp_path: Path, cell: str, message: str
) -> None:
    rows = [f"{i / 100},0.01,0.02,0.0,0.1,0.2,9.8" for i in range(60)]
    rows[20] = rows[20].replace("0.02", cell, 1)
    p = tmp_path / "h.csv"
    p.write_text("time,gx,gy,gz,ax,ay,az\n" + "\n".join(rows) + "\n")
    with pytest.raises(FileFormatError, match=message):
        io.read(p)
    # the command line: exit 1 and the same message, no result written
    assert main(["info", str(p)]) == 1
    assert main(["run", str(p), "--out", str(tmp_path / "out.csv")]) == 1
    assert not (tmp_path / "out.csv").exists()


def _rest(n: int = 100) -> Recording:
    return Recording(gyr=np.zeros((n, 3)), acc=np.tile([0.0, 0.0, 9.81], (n, 1)), rate=100.0, name="r")


@pytest.mark.parametrize("chunked", [False, True])
def test_npz_text_and_infinite_members_are_errors_naming_the_file(tmp_path: Path, chunked: bool) -> None:
    good = tmp_path / "good.npz"
    io.write(good, _rest())
    members = dict(np.load(good))
    gyr = members["gyr"].copy()
    gyr[60, 1] = -np.inf
    np.savez(tmp_path / "inf.npz", **{**members, "gyr": gyr})
    np.savez(tmp_path / "text.npz", **{**members, "acc": np.full((100, 3), "abc")})

    def read(p: Path) -> list[Recording]:
        return list(io.read_chunks(p, 25)) if chunked else io.read_all(p)

    with pytest.raises(
        FileFormatError, match=r"inf\.npz: an infinite value in column gyr\[:, 1\] of data row 60"
    ):
        read(tmp_path / "inf.npz")
    with pytest.raises(FileFormatError, match=r"text\.npz: member 'acc': expected numbers"):
        read(tmp_path / "text.npz")
    assert len(read(good)) == (4 if chunked else 1)
    for name in ("inf.npz", "text.npz"):  # the command line says what is wrong, and exits 1
        assert main(["info", str(tmp_path / name)]) == 1
        assert main(["run", str(tmp_path / name), "--out", str(tmp_path / "o.csv")]) == 1
        assert not (tmp_path / "o.csv").exists()


@pytest.mark.parametrize("fmt", ["result-csv", "result-parquet", "result-hdf5"])
def test_result_files_with_an_infinity_are_refused_naming_file_row_and_column(
    tmp_path: Path, fmt: str
) -> None:
    import imuflow

    rec = _rest(300)
    res = imuflow.ComplementaryFilter().run(rec)
    res.bias[250, 2] = np.inf  # as a hand-edited or corrupted file would hold
    p = tmp_path / f"r.{ {'result-csv': 'csv', 'result-parquet': 'parquet', 'result-hdf5': 'h5'}[fmt] }"
    io.write_result(p, io.ResultFile.of(rec, res), format=fmt)
    with pytest.raises(FileFormatError, match=r"r\.\w+: an infinite value in column bias_z of data row 250"):
        io.read_result(p)
    with pytest.raises(FileFormatError, match="data row 250"):
        list(io.read_chunks(p, 100))


def test_an_option_the_reader_does_not_take_is_an_error_naming_it(tmp_path: Path) -> None:
    p = tmp_path / "r.npz"
    io.write(p, _rest())
    with pytest.raises(
        FileFormatError, match=r"r\.npz': the npz reader takes no option 'rate' \(its files carry"
    ):
        io.read(p, rate=100.0)
    with pytest.raises(FileFormatError, match=r"takes no option 'delimitr'.*'delimiter'"):
        io.read(write_csv(tmp_path / "c.csv", ["t", "gx", "gy", "gz", "ax", "ay", "az"],
                          [np.arange(5) / 100, np.zeros((5, 3)), np.ones((5, 3))]), delimitr=";")  # fmt: skip
    with pytest.raises(FileFormatError, match="takes no option 'rate'"):
        list(io.read_chunks(p, 10, rate=100.0))
    assert main(["info", str(p), "--rate", "100"]) == 1  # an error, not a traceback


def test_csv_short_lines_and_binary_files(tmp_path: Path) -> None:
    rows = [f"{i / 100},0.01,0.02,0.0,0.1,0.2,9.8" for i in range(60)]
    cut = tmp_path / "cut.csv"
    cut.write_text("time,gx,gy,gz,ax,ay,az\n" + "\n".join(rows)[:-9])  # the last line cut off
    with pytest.warns(TruncatedWarning, match=r"cut\.csv', line 61: the last line has 5 of 7 cells"):
        assert len(io.read(cut)) == 59
    mid = tmp_path / "mid.csv"
    mid.write_text("time,gx,gy,gz,ax,ay,az\n" + "\n".join([*rows[:10], "0.1,0,0", *rows[11:]]))
    with pytest.raises(FileFormatError, match=r"mid\.csv', line 12: 3 cells, the header has 7"):
        io.read(mid)
    noise = tmp_path / "noise.csv"
    noise.write_bytes(np.random.default_rng(0).bytes(3000))
    with pytest.raises(FileFormatError, match=r"noise\.csv' is not a text file"):
        io.read(noise)
    latin = tmp_path / "latin.csv"
    latin.write_bytes("time,gx (°/s),gy,gz,ax,ay,az\n".encode("latin-1") + "\n".join(rows).encode())
    assert len(io.read(latin, units={"gyr": "deg/s"})) == 60


# --------------------------------------------------------------------------------------------
# plausibility warnings, timestamp policy, gaps
# --------------------------------------------------------------------------------------------


def test_unit_mistakes_are_warned_naming_the_columns(tmp_path: Path) -> None:
    m = motion()
    header = ["time", "gx", "gy", "gz", "ax", "ay", "az", "mx", "my", "mz"]
    p = write_csv(tmp_path / "raw.csv", header, [m["t"], m["gyr"] / DEG, m["acc"] / G, m["mag"] / 100.0])
    with pytest.warns(UnitWarning) as record:
        rec = io.read(p)  # declared (by default) rad/s, m/s², µT: all three wrong
    text = [str(w.message) for w in record]
    assert len(text) == 3, text
    assert any("gyroscope columns gx, gy, gz declared rad/s" in t and "look like deg/s" in t for t in text)
    assert any("accelerometer columns ax, ay, az declared m/s^2" in t and "look like g" in t for t in text)
    assert any("magnetometer columns mx, my, mz declared uT" in t and "look like gauss" in t for t in text)
    assert all("raw.csv" in t for t in text) and rec.meta["warnings"] == text
    assert rec.meta["units_guessed"] == {"gyr": "deg/s", "acc": "g", "mag": "gauss"}
    # the warning points at the caller, not at imuflow's internals
    assert record[0].filename == __file__
    # raw counts fit no unit: still warned
    q = write_csv(tmp_path / "counts.csv", header[:7], [m["t"], m["gyr"], m["acc"] / G * 16384])
    with pytest.warns(UnitWarning, match="ax, ay, az.*fit no known unit"):
        io.read(q)
    # declared right: no warning; magnetometer counts are not checked
    with no_warnings():
        io.read(p, units={"gyr": "deg/s", "acc": "g", "mag": "counts"})


def test_a_gyroscope_at_rest_is_never_flagged(tmp_path: Path) -> None:
    n = 300
    rest = [np.arange(n) / 100, np.full((n, 3), 0.5), np.tile([0, 0, G], (n, 1))]
    p = write_csv(tmp_path / "rest.csv", ["t", "gx", "gy", "gz", "ax", "ay", "az"], rest)
    with no_warnings():
        io.read(p)  # 0.5 °/s or 0.5 rad/s: cannot tell, so no false alarm


def test_repeated_and_backward_timestamps_are_dropped_with_a_count(tmp_path: Path) -> None:
    m = motion(200)
    t = m["t"].copy()
    t[50] = t[49]  # repeated
    t[120] = t[118]  # going back
    g = m["gyr"].copy()
    p = write_csv(tmp_path / "ts.csv", ["time", "gx", "gy", "gz", "ax", "ay", "az"], [t, g, m["acc"]])
    with pytest.warns(
        TimestampWarning,
        match=r"ts\.csv: 2 timestamps in column time do not increase \(1 repeated, 1 going back\)"
        r".*198 of 200 kept",
    ):
        rec = io.read(p)
    assert len(rec) == 198 and rec.meta["dropped"] == {"repeated": 1, "backwards": 1}
    keep = np.ones(200, bool)
    keep[[50, 120]] = False
    np.testing.assert_allclose(rec.gyr, g[keep], rtol=1e-8)
    np.testing.assert_allclose(rec.timestamps, t[keep], atol=1e-12)


def test_gaps_are_reported_never_filled(tmp_path: Path) -> None:
    m = motion(300)
    keep = np.ones(300, bool)
    keep[100:150] = False  # 0.5 s lost
    keep[200] = False  # one lost sample: two periods, within GAP_FACTOR = 3
    cols = [m["t"][keep], m["gyr"][keep], m["acc"][keep]]
    p = write_csv(tmp_path / "gap.csv", ["time", "gx", "gy", "gz", "ax", "ay", "az"], cols)
    with pytest.warns(
        GapWarning, match=r"gap\.csv: 1 gap\(s\).*50 samples missing.*longest 0\.51 s after t = 0\.99 s"
    ):
        rec = io.read(p)
    assert len(rec) == int(keep.sum())  # nothing interpolated
    (gap,) = rec.meta["gaps"]
    assert gap["row"] == 100 and gap["missing"] == 50 and abs(gap["interval"] - 0.51) < 1e-9
    json.dumps(rec.meta)  # meta stays JSON (the npz writer stores it)


# --------------------------------------------------------------------------------------------
# x-io
# --------------------------------------------------------------------------------------------

XIO_HEADER = [
    "Time (s)",
    *[f"Gyroscope {a} (deg/s)" for a in "XYZ"],
    *[f"Accelerometer {a} (g)" for a in "XYZ"],
    *[f"Magnetometer {a} (uT)" for a in "XYZ"],
    "Barometer (hPa)",
]


def test_xio_ngimu_export_with_repeated_rows(tmp_path: Path) -> None:
    m = motion(400, 400.0)
    t, g, a, mg = m["t"], m["gyr"] / DEG, m["acc"] / G, m["mag"]
    dup = [10, 11, 200]  # the logger re-sends a row where one was lost
    idx = np.sort(np.concatenate([np.arange(400), dup]))
    cols = [t[idx], g[idx], a[idx], mg[idx], np.full(len(idx), 1013.0)]
    p = write_csv(tmp_path / "sensors.csv", XIO_HEADER, cols)
    assert io.guess_format(p) == "xio"
    with pytest.warns(TimestampWarning, match="3 timestamps .* do not increase .3 repeated, 0 going back"):
        rec = io.read(p)
    assert len(rec) == 400 and rec.meta["units"] == {"gyr": "deg/s", "acc": "g", "mag": "uT"}
    np.testing.assert_allclose(rec.gyr, m["gyr"], rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(rec.mag, m["mag"], rtol=1e-7)
    assert abs(rec.nominal_rate - 400.0) < 1e-6


def test_xio_ximu3_inertial_export(tmp_path: Path) -> None:
    m = motion(300)
    header = ["Timestamp (us)", *XIO_HEADER[1:7]]
    p = write_csv(tmp_path / "Inertial.csv", header, [m["t"] * 1e6 + 5e6, m["gyr"] / DEG, m["acc"] / G])
    with no_warnings():
        rec = io.read(p)
    np.testing.assert_allclose(rec.timestamps, m["t"] + 5.0, atol=1e-9)
    assert rec.mag is None and rec.meta["format"] == "xio"
    with pytest.raises(FileFormatError, match="not an x-io CSV export"):
        io.read(
            write_csv(
                tmp_path / "o.csv", ["t", "gx", "gy", "gz", "ax", "ay", "az"], [m["t"], m["gyr"], m["acc"]]
            ),
            format="xio",
        )


@pytest.fixture(scope="module")
def walking() -> Path:
    d = walking_data.walking_dir()
    if d is None:
        pytest.skip(
            "walking recordings not found: set IMUFLOW_WALKING_DIR or place them in ../shared/data/walking"
        )
    return d


def test_xio_short_walk(walking: Path) -> None:
    p = walking / "xio" / "short_walk.csv"
    assert io.guess_format(p) == "xio"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec = io.read(p)
    kinds = sorted(type(w.message).__name__ for w in caught)
    assert kinds == ["GapWarning", "TimestampWarning"], kinds  # no unit alarm on the right units
    assert "205 timestamps" in str(next(w.message for w in caught if w.category is TimestampWarning))
    raw = walking_data.load_xio()
    assert raw is not None and len(rec) == len(raw["t"]) - 205 == 16539 - 205
    assert rec.meta["units_guessed"] == {"gyr": "deg/s", "acc": "g"}
    assert abs(rec.nominal_rate - 400) < 5 and rec.meta["dropped"] == {"repeated": 205, "backwards": 0}
    assert abs(rec.time[-1] - rec.time[0] - 41.6) < 0.2
    # real packet loss: intervals over 3 periods (≤ 5 periods here), reported and kept as they are;
    # the nominal period is the median of the first 15 intervals (the filters' causal time base),
    # here 8e-7 below the whole file's median, so two intervals of 3.000 periods count too
    gaps = rec.meta["gaps"]
    assert len(gaps) == 41 and max(g["interval"] for g in gaps) < 6 / rec.nominal_rate
    np.testing.assert_array_equal(
        np.diff(rec.timestamps)[[g["row"] - 1 for g in gaps]], [g["interval"] for g in gaps]
    )
    # declared wrong (rad/s, m/s²), both are caught
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        io.read(p, units={"gyr": "rad/s", "acc": "m/s^2"})
    text = " ".join(str(w.message) for w in record if w.category is UnitWarning)
    assert (
        "Gyroscope X (deg/s), Gyroscope Y (deg/s), Gyroscope Z (deg/s) declared rad/s" in text
        and "look like deg/s" in text
    )
    assert (
        "Accelerometer X (g), Accelerometer Y (g), Accelerometer Z (g) declared m/s^2" in text
        and "look like g" in text
    )


# --------------------------------------------------------------------------------------------
# gaitmap
# --------------------------------------------------------------------------------------------


def write_gaitmap(path: Path, index: np.ndarray, data: dict[str, dict[str, np.ndarray]]) -> Path:
    axes = [f"{f}_{a}" for f in ("acc", "gyr") for a in "xyz"]
    sensors = list(data)
    cols = [(s, ax) for ax in axes for s in sensors]
    with open(path, "w") as f:
        f.write("sensor," + ",".join(s for s, _ in cols) + "\n")
        f.write("axis," + ",".join(ax for _, ax in cols) + "\n")
        for k, i in enumerate(index):
            vals = [data[s][ax[:3]][k, "xyz".index(ax[-1])] for s, ax in cols]
            f.write(f"{i}," + ",".join(f"{v:.9g}" for v in vals) + "\n")
    return path


def test_gaitmap_two_sensors(tmp_path: Path) -> None:
    a, b = motion(200, seed=1), motion(200, seed=2)
    data = {s: {"acc": m["acc"], "gyr": m["gyr"] / DEG} for s, m in (("left_sensor", a), ("right_sensor", b))}
    p = write_gaitmap(tmp_path / "imu.csv", np.arange(200), data)
    assert io.guess_format(p) == "gaitmap"
    with no_warnings():
        left, right = io.read_all(p, rate=204.8)
    assert (left.name, right.name, left.rate) == ("left_sensor", "right_sensor", 204.8)
    np.testing.assert_allclose(right.gyr, b["gyr"], rtol=1e-7, atol=1e-9)
    assert io.read(p, sensor="right_sensor", rate=204.8) == right
    with pytest.raises(FileFormatError, match=r"imu\.csv.*no sampling rate; pass `rate`"):
        io.read_all(p)
    with pytest.raises(FileFormatError, match="holds 2 recordings; pass `sensor`"):
        io.read(p, rate=100)
    # a jump in the sample index is a gap: timestamps, and a report
    idx = np.concatenate([np.arange(100), np.arange(140, 240)])
    q = write_gaitmap(tmp_path / "jump.csv", idx, data)
    with pytest.warns(GapWarning, match="40 samples missing"):
        recs = io.read_all(q, rate=100.0)
    assert recs[0].rate is None and recs[0].timestamps[100] == 1.4


def test_gaitmap_example(walking: Path) -> None:
    p = walking / "gaitmap" / "imu_sample.csv"
    with no_warnings():
        left, right = io.read_all(p, rate=204.8)
    ref = walking_data.load_gaitmap()
    assert ref is not None and len(left) == 7928 and left.rate == 204.8
    np.testing.assert_allclose(left.gyr, ref["left"]["gyr"], rtol=1e-12)
    np.testing.assert_allclose(right.acc, ref["right"]["acc"], rtol=1e-12)
    assert left.meta["units_guessed"] == {"acc": "m/s^2", "gyr": "deg/s"}


# --------------------------------------------------------------------------------------------
# Xsens MT Manager
# --------------------------------------------------------------------------------------------


def write_xsens(
    path: Path,
    m: dict[str, np.ndarray],
    *,
    fine0: int,
    counter0: int,
    lost: slice | None = None,
    sep: str = "\t",
) -> Path:
    """An MT Manager export as MT Manager writes it (see imuflow.io.xsens): comment lines, a
    header of data identifiers, one packet per row; SampleTimeFine in 0.1 ms ticks."""
    n = len(m["t"])
    q = np.column_stack([np.cos(m["t"] / 4), np.zeros(n), np.zeros(n), np.sin(m["t"] / 4)])
    rows = np.arange(n) if lost is None else np.delete(np.arange(n), lost)
    head = [
        "// Start Time: Unknown",
        "// Update Rate: 100.0Hz",
        "// Filter Profile: human (46.1)",
        "// Option Flags: AHS Disabled ICC Disabled",
        "// Firmware Version: 4.0.2",
    ]
    names = ["PacketCounter", "SampleTimeFine", *[f"{s}_{a}" for s in ("Acc", "Gyr", "Mag") for a in "XYZ"]]
    names += [f"Quat_q{i}" for i in range(4)] + ["Roll", "Pitch", "Yaw"]
    lines = [*head, sep.join(names)]
    for k in rows:
        counter = (counter0 + k) % 65536
        fine = (fine0 + 100 * k) % 2**32
        vals = [*m["acc"][k], *m["gyr"][k], *(m["mag"][k] / 50.0), *q[k], 0.0, 0.0, 0.0]
        lines.append(sep.join([str(counter), str(fine), *(f"{v:.6f}" for v in vals)]))
    path.write_text("\n".join(lines) + "\n")
    return path


def test_xsens_export_with_wrapping_clocks(tmp_path: Path) -> None:
    m = motion(300)
    # SampleTimeFine wraps at 2³² and PacketCounter at 65536 inside the file
    p = write_xsens(tmp_path / "MT_012005D6_000.txt", m, fine0=2**32 - 10_000, counter0=65500)
    assert io.guess_format(p) == "xsens"
    with no_warnings():
        rec = io.read(p)  # Mag in a.u. (≈ 1): no gauss alarm
    assert len(rec) == 300 and rec.meta["units"] == {"acc": "m/s^2", "gyr": "rad/s", "mag": "a.u."}
    np.testing.assert_allclose(np.diff(rec.timestamps), 0.01, atol=1e-9)
    np.testing.assert_allclose(rec.acc, m["acc"], atol=1e-6)
    np.testing.assert_allclose(rec.mag, m["mag"] / 50.0, atol=1e-6)
    assert rec.quat is not None and rec.meta["quat_source"] == "device" and rec.meta["update_rate"] == 100.0
    np.testing.assert_allclose(rec.quat[:, 0], np.cos(m["t"] / 4), atol=1e-6)
    # lost packets: a gap in SampleTimeFine, reported
    q = write_xsens(tmp_path / "lost.txt", m, fine0=0, counter0=0, lost=slice(100, 130), sep=",")
    with pytest.warns(GapWarning, match="30 samples missing"):
        rec = io.read(q)
    assert len(rec) == 270 and rec.meta["gaps"][0]["row"] == 100


def test_xsens_packet_counter_only(tmp_path: Path) -> None:
    m = motion(100)
    lines = ["// Update Rate: 100.0Hz", "PacketCounter\tAcc_X\tAcc_Y\tAcc_Z\tGyr_X\tGyr_Y\tGyr_Z"]
    for k in [*range(0, 40), *range(60, 100)]:
        lines.append("\t".join([str(k), *(f"{v:.6f}" for v in (*m["acc"][k], *m["gyr"][k]))]))
    p = tmp_path / "counter.txt"
    p.write_text("\n".join(lines))
    with pytest.warns(GapWarning, match="20 samples missing"):
        rec = io.read(p)
    assert rec.rate is None and rec.timestamps[40] == 0.6
    p.write_text("\n".join(lines[:1] + lines[1:41]))
    assert io.read(p).rate == 100.0  # no lost packet: a plain rate
    p.write_text("\n".join(lines[1:]))
    with pytest.raises(FileFormatError, match=r"counter\.txt.*no '// Update Rate' line"):
        io.read(p, format="xsens")
    p.write_text(
        "// Update Rate: 100.0Hz\nPacketCounter\tAcc_X\tAcc_Y\tGyr_X\tGyr_Y\tGyr_Z\n1\t0\t0\t0\t0\t0\n"
    )
    with pytest.raises(FileFormatError, match=r"counter\.txt.*\['Acc_Z'\] are missing"):
        io.read(p)


# --------------------------------------------------------------------------------------------
# MATLAB
# --------------------------------------------------------------------------------------------


def test_mat_v5_structs_and_top_level(tmp_path: Path) -> None:
    sio = pytest.importorskip("scipy.io")
    a, b = motion(100, seed=3), motion(100, seed=4)
    p = tmp_path / "session.mat"
    sio.savemat(
        p,
        {
            "hand_right": {"gyr": a["gyr"], "acc": a["acc"], "quat": np.tile([1.0, 0, 0, 0], (100, 1))},
            "forearm_right": {"gyr": b["gyr"].T, "acc": b["acc"].T, "mag": b["mag"]},  # (3, N): transposed
            "t": a["t"] + 40.0,
        },
    )
    assert io.guess_format(p) == "mat"
    with no_warnings():
        recs = io.read_all(p)
    assert [r.name for r in recs] == ["hand_right", "forearm_right"]
    np.testing.assert_allclose(recs[1].gyr, b["gyr"])
    assert recs[0].quat is not None and recs[1].mag is not None and recs[0].timestamps[0] == 40.0
    assert [r.name for r in io.read_all(p, sensors=["forearm_right"])] == ["forearm_right"]
    with pytest.raises(FileFormatError, match="Expected `sensors` to be among"):
        io.read_all(p, sensors=["head"])
    q = tmp_path / "flat.mat"
    sio.savemat(q, {"gyr": a["gyr"] / DEG, "acc": a["acc"], "fs": 100.0})
    with pytest.warns(UnitWarning, match=r"flat\.mat.*flat\.gyr declared rad/s.*look like deg/s"):
        rec = io.read(q)
    assert rec.name == "flat" and rec.rate == 100.0
    np.testing.assert_allclose(io.read(q, units={"gyr": "deg/s"}).gyr, a["gyr"])
    sio.savemat(q, {"gyr": a["gyr"], "acc": a["acc"]})
    with pytest.raises(FileFormatError, match=r"flat\.mat: flat: no time vector"):
        io.read(q)
    sio.savemat(q, {"x": np.zeros(3)})
    with pytest.raises(FileFormatError, match=r"flat\.mat.*holds no sensor.*\['x'\]"):
        io.read(q)


def test_mat_v73(tmp_path: Path) -> None:
    h5py = pytest.importorskip("h5py")
    m = motion(100)
    p = tmp_path / "v73.mat"
    with h5py.File(p, "w", userblock_size=512) as f:
        f["head/gyr"] = m["gyr"].T  # MATLAB v7.3 stores the transpose
        f["head/acc"] = m["acc"].T
        f["t"] = m["t"][None, :]
    with open(p, "r+b") as f:
        f.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64".ljust(128, b" "))
    assert io.guess_format(p) == "mat"
    (rec,) = io.read_all(p)
    assert rec.name == "head"
    np.testing.assert_allclose(rec.gyr, m["gyr"])


def test_fullbody_mat() -> None:
    if not MAT.is_file():
        pytest.skip(f"full-body recording not found at {MAT} (set IMUFLOW_FULLBODY)")
    with no_warnings():
        recs = io.read_all(MAT)
    names = [r.name for r in recs]
    assert len(recs) == 16 and {"upper_arm_left", "forearm_right", "hand_left", "upper_back"} <= set(names)
    r = io.read(MAT, sensor="upper_arm_right")
    assert len(r) == 10_000 and abs(r.nominal_rate - 100.0) < 1e-6 and r.quat is not None
    assert abs(r.timestamps[0] - 40.0) < 1e-6 and r.meta["units_guessed"] == {"gyr": "rad/s", "acc": "m/s^2"}


# --------------------------------------------------------------------------------------------
# HDF5 and BROAD
# --------------------------------------------------------------------------------------------


def test_hdf5_generic_layout(tmp_path: Path) -> None:
    h5py = pytest.importorskip("h5py")
    a, b = motion(120, seed=5), motion(120, seed=6)
    p = tmp_path / "session.h5"
    with h5py.File(p, "w") as f:
        f.attrs["rate"] = 100.0
        g = f.create_group("subject1/wrist")
        g["gyr"] = a["gyr"] / DEG
        g["gyr"].attrs["units"] = "deg/s"
        g["acc"] = a["acc"]
        g["mag"] = a["mag"]
        g["valid"] = np.arange(120) > 10
        g.attrs["meta"] = json.dumps({"subject": 1, "format": "ignored"})
        h = f.create_group("subject1/ankle")
        h["gyr"], h["acc"] = b["gyr"], b["acc"]
        h["timestamps"] = b["t"] * 1000
        h["timestamps"].attrs["units"] = "ms"
        h.attrs["name"] = "ankle"
    assert io.guess_format(p) == "hdf5"
    with no_warnings():
        recs = {r.name: r for r in io.read_all(p)}
    w, k = recs["subject1/wrist"], recs["ankle"]
    np.testing.assert_allclose(w.gyr, a["gyr"])
    assert w.rate == 100.0 and w.meta["subject"] == 1 and w.meta["format"] == "hdf5" and w.valid.sum() == 109
    np.testing.assert_allclose(k.timestamps, b["t"], atol=1e-12)
    q = tmp_path / "root.hdf5"
    with h5py.File(q, "w") as f:
        f["gyr"], f["acc"] = a["gyr"], a["acc"] / G
    with pytest.raises(FileFormatError, match=r"root\.hdf5: /: no timestamps dataset"):
        io.read(q)
    with pytest.warns(UnitWarning, match=r"columns /acc declared m/s\^2.*look like g"):
        rec = io.read(q, rate=50)
    assert rec.name == "root"
    with h5py.File(q, "w") as f:
        f["other"] = np.zeros(3)
    with pytest.raises(FileFormatError, match=r"root\.hdf5.*no recording group.*\['other'\]"):
        io.read(q)
    (tmp_path / "trunc.h5").write_bytes(b"\x89HDF\r\n\x1a\n" + b"\x00" * 20)
    with pytest.raises(FileFormatError, match=r"trunc\.h5"):
        io.read(tmp_path / "trunc.h5")


def test_broad_file_synthetic(tmp_path: Path) -> None:
    h5py = pytest.importorskip("h5py")
    m = motion(100)
    p = tmp_path / "01_undisturbed.hdf5"
    with h5py.File(p, "w") as f:
        f["imu_gyr"], f["imu_acc"], f["imu_mag"] = m["gyr"], m["acc"] / G, m["mag"]
        f.attrs["sampling_rate"] = 100.0
    assert io.guess_format(p) == "broad"
    with pytest.warns(UnitWarning, match="imu_acc declared m/s\\^2.*look like g"):
        rec = io.read(p)
    assert rec.name == "01_undisturbed" and rec.meta["format"] == "broad"
    with h5py.File(p, "w") as f:
        f["imu_gyr"] = m["gyr"]
    with pytest.raises(FileFormatError, match="not a BROAD trial"):
        io.read(p)
    # a BROAD trial as MATLAB v5: found by the mat reader, handed to the broad one
    sio = pytest.importorskip("scipy.io")
    q = tmp_path / "02_trial.mat"
    sio.savemat(q, {"imu_gyr": m["gyr"], "imu_acc": m["acc"], "sampling_rate": 100.0})
    with no_warnings():
        rec = io.read(q)
    assert io.guess_format(q) == "mat" and rec.meta["format"] == "broad" and rec.name == "02_trial"


def test_broad_trial() -> None:
    d = broad_path()
    if d is None:
        pytest.skip("BROAD trials not found: set IMUFLOW_BROAD_DIR or place them in ../shared/data/broad")
    p = sorted(d.glob("*.hdf5"))[0]
    with no_warnings():
        rec = io.read(p)
    assert rec.meta["format"] == "broad" and rec.quat is not None and abs(rec.rate - 286) < 1


# --------------------------------------------------------------------------------------------
# the table, the modules' own examples, and `imuflow info`
# --------------------------------------------------------------------------------------------


def test_every_format_is_in_the_table() -> None:
    readers = ["broad", "csv", "gaitmap", "hdf5", "mat", "npz", "xio", "xsens"]
    results = ["result-csv", "result-hdf5", "result-parquet"]
    assert io.formats() == sorted(readers + results)
    with pytest.raises(FileFormatError, match="Expected `format` to be one of"):
        io.read(__file__, format="excel")


@pytest.mark.parametrize("name", ["delimited", "xio", "gaitmap", "xsens", "matlab", "hdf5", "broad"])
def test_module_examples(name: str) -> None:
    module = importlib.import_module(f"imuflow.io.{name}")
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0


def test_info_text_and_json(tmp_path: Path, capsys) -> None:
    m = motion(300)
    keep = np.ones(300, bool)
    keep[100:150] = False
    t = m["t"][keep].copy()
    t[10] = t[9]
    p = write_csv(tmp_path / "s.csv", XIO_HEADER[:7], [t, m["gyr"][keep] / DEG, m["acc"][keep] / G])
    assert main(["info", str(p)]) == 0
    out = capsys.readouterr().out
    assert "format    xio" in out and "samples   249 (1 rows dropped: 1 repeated, 0 going back)" in out
    assert "gyr       deg/s  [Gyroscope X (deg/s), Gyroscope Y (deg/s), Gyroscope Z (deg/s)]" in out
    assert "gaps      1 (50 samples missing" in out and "warnings" in out
    assert main(["info", str(p), "--json", "--units", "gyr=rad/s"]) == 0
    report = json.loads(capsys.readouterr().out)
    (r,) = report["recordings"]
    assert report["format"] == "xio" and r["samples"] == 249 and r["units_guessed"]["gyr"] == "deg/s"
    assert any("look like deg/s" in w for w in r["warnings"]) and r["gaps"][0]["missing"] == 50
    q = write_csv(tmp_path / "plain.csv", ["a", "b", "c", "d", "e", "f"], [m["gyr"], m["acc"]])
    opts = ["--option", "columns=x", "--rate", "100"]
    assert main(["info", str(q), *opts]) == 1  # a reader error: exit 1, message on stderr
    assert "Expected `columns` to map" in capsys.readouterr().err
    assert main(["info", str(tmp_path / "none.csv")]) == 1
    # imuflow's own .npz keeps the first reader's meta
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ImuflowWarning)
        rec = io.read(p)
    io.write(tmp_path / "own.npz", rec)
    capsys.readouterr()
    assert main(["info", str(tmp_path / "own.npz")]) == 0
    out = capsys.readouterr().out
    assert "format    npz" in out and "gyr       deg/s" in out  # units as the first reader declared
    assert main(["info", str(tmp_path / "own.npz"), "--format", "npz", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["format"] == "npz"
    # a recording made in Python (no reader meta): computing units, checked as a reader would
    io.write(tmp_path / "py.npz", Recording(gyr=m["gyr"] / DEG, acc=m["acc"], rate=100.0))
    assert main(["info", str(tmp_path / "py.npz")]) == 0
    out = capsys.readouterr().out
    assert "gyr       rad/s, looks like deg/s\n" in out and "acc       m/s^2\n" in out
    assert main(["info", str(q), "--format", "excel"]) == 2
    assert main(["info", str(q), "--units", "speed=3"]) == 2
    capsys.readouterr()


def test_info_on_gaitmap(walking: Path, capsys) -> None:
    p = walking / "gaitmap" / "imu_sample.csv"
    assert main(["info", str(p), "--rate", "204.8"]) == 0
    out = capsys.readouterr().out
    assert "sensors   2: left_sensor, right_sensor" in out and "204.8 Hz (fixed rate)" in out
    assert main(["info", str(p)]) == 1
    assert "pass `rate`" in capsys.readouterr().err


def test_csv_read_in_blocks_equals_the_whole_file(tmp_path: Path) -> None:
    """Blocks of a delimited file (read_chunks) are the whole file cut: same values, same rows
    dropped (a repeated time at a block boundary too), the same gaps with file-wide rows, each
    warning once; a filter's update over the blocks equals one run; imuflow run streams it."""
    import imuflow

    m = motion(3000)
    t = m["t"].copy()
    t[1000] = t[999]  # repeated exactly at the boundary of 1000-row blocks (row 999 ends block 1)
    t[1500:] += 0.05  # a gap inside a block
    t[2000:] += 0.05  # a gap exactly at a boundary
    p = write_csv(
        tmp_path / "long.csv", ["time", "gx", "gy", "gz", "ax", "ay", "az"], [t, m["gyr"], m["acc"]]
    )
    with warnings.catch_warnings(record=True) as w_whole:
        warnings.simplefilter("always")
        whole = io.read(p)
    with warnings.catch_warnings(record=True) as w_parts:
        warnings.simplefilter("always")
        parts = list(io.read_chunks(p, 1000))
    assert len(parts) == 3 and sum(len(c) for c in parts) == len(whole) == 2999
    for k in ("gyr", "acc", "timestamps"):
        np.testing.assert_array_equal(np.concatenate([getattr(c, k) for c in parts]), getattr(whole, k))
    assert [g for c in parts for g in c.meta["gaps"]] == whole.meta["gaps"] and len(whole.meta["gaps"]) == 2
    assert sum(c.meta["dropped"]["repeated"] for c in parts) == 1
    assert sorted(type(w.message).__name__ for w in w_parts) == sorted(
        type(w.message).__name__ for w in w_whole
    )
    f, s = imuflow.ComplementaryFilter(), imuflow.ComplementaryFilter()
    one = f.run(whole)
    streamed = [s.update(c) for c in parts]
    for k in ("quat", "bias", "flags", "gap"):
        np.testing.assert_array_equal(np.concatenate([getattr(r, k) for r in streamed]), getattr(one, k))
    out = tmp_path / "long.h5"
    pytest.importorskip("h5py")
    assert main(["run", str(p), "--out", str(out)]) == 0
    got = io.read_result(out)
    np.testing.assert_array_equal(got.result.quat, one.quat)
    np.testing.assert_array_equal(got.result.gap, one.gap)


def test_npz_members_read_in_place_are_checked_and_equal(tmp_path: Path) -> None:
    """imuflow's .npz members are read straight into their arrays: the same recording as numpy's
    own reader, whole or in chunks, compressed or in Fortran order; a flipped byte fails the
    member's CRC-32 naming the file and the member."""
    rng = np.random.default_rng(3)
    rec = Recording(gyr=rng.normal(size=(1000, 3)), acc=rng.normal(size=(1000, 3)) + np.array([0, 0, 9.81]),
                    timestamps=np.cumsum(rng.uniform(0.009, 0.011, 1000)), name="x")  # fmt: skip
    p = tmp_path / "x.npz"
    io.write(p, rec)
    assert io.read(p) == rec
    parts = list(io.read_chunks(p, 300))
    assert [len(c) for c in parts] == [300, 300, 300, 100]
    assert np.array_equal(np.concatenate([c.gyr for c in parts]), rec.gyr)
    z = tmp_path / "z.npz"
    io.write(z, rec, compress=True)
    assert io.read(z) == rec and [len(c) for c in io.read_chunks(z, 300)] == [300, 300, 300, 100]
    members = dict(np.load(p))
    np.savez(tmp_path / "f.npz", **{**members, "gyr": np.asfortranarray(members["gyr"])})
    assert io.read(tmp_path / "f.npz") == rec
    assert [len(c) for c in io.read_chunks(tmp_path / "f.npz", 300)] == [300, 300, 300, 100]
    raw = bytearray(p.read_bytes())
    raw[raw.find(b"\x93NUMPY", raw.find(b"gyr.npy")) + 500] ^= 0x55
    (tmp_path / "bad.npz").write_bytes(bytes(raw))
    with pytest.raises(FileFormatError, match=r"bad\.npz': member 'gyr' is corrupt \(its CRC-32 differs\)"):
        io.read(tmp_path / "bad.npz")
    with pytest.raises(FileFormatError, match="CRC-32"):
        list(io.read_chunks(tmp_path / "bad.npz", 300))
