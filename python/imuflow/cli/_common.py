"""What every command shares: usage errors, value parsing, the reader options (``--format``,
``--sensor``, ``--rate``, ``--units``, ``--option``, declared once for ``info``, ``run``, ``track``,
``batch`` and ``allan``), the filter options (``--filter``, ``--set``, ``--frame``) and the
atomic writing of an output file."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


class Usage(Exception):
    """A usage error found after parsing (exit status 2)."""


def parse_values(text: str) -> list[Any]:
    """``1,2,3`` or ``log:LOW:HIGH:N`` or ``lin:LOW:HIGH:N`` → a list of values.

    Comma lists become ints, floats, booleans (``true``/``false``) or strings.

    >>> parse_values("log:1:100:3"), parse_values("1,2.5,true,x")
    ([1.0, 10.0, 100.0], [1, 2.5, True, 'x'])
    """
    import numpy as np

    if text.startswith(("log:", "lin:")):
        kind, *nums = text.split(":")
        try:
            lo, hi, n = float(nums[0]), float(nums[1]), int(nums[2])
            if len(nums) != 3 or n < 1 or (kind == "log" and not (lo > 0 and hi > 0)):
                raise ValueError
        except (ValueError, IndexError):
            raise Usage(
                f"expected {kind}:LOW:HIGH:COUNT with numbers (positive for log), got {text!r}"
            ) from None
        vals = np.geomspace(lo, hi, n) if kind == "log" else np.linspace(lo, hi, n)
        return [float(v) for v in vals]
    out: list[Any] = []
    for tok in text.split(","):
        tok = tok.strip()
        if tok.lower() in ("true", "false"):
            out.append(tok.lower() == "true")
            continue
        try:
            out.append(int(tok))
        except ValueError:
            try:
                out.append(float(tok))
            except ValueError:
                out.append(tok)
    return out


def filter_name(text: str) -> str:
    """An argparse type: a filter name known to imuflow or the peers, with ``:6d``/``:9d``."""
    from imuflow.evaluate import specs
    from imuflow.evaluate.errors import EvaluationError

    try:
        base, _ = specs.split_name(text)
    except EvaluationError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    known = [*specs.peers.PEERS, *specs.imuflow_filters()]
    if base not in known:
        raise argparse.ArgumentTypeError(f"unknown filter {text!r} (choose from {', '.join(known)})")
    return text


def path(text: str) -> Path:
    """An argparse type: a file or folder name (an empty one would mean the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"expected a file or folder name, got {text!r}")
    return Path(text)


def positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        v = 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return v


# ----- a command that turns one file into a result -------------------------------------------------
def product_parser(sub: Any, name: str, *, help: str, description: str, epilog: str, file: str) -> Any:
    """The parser of a command that reads FILE and writes ``--out`` (and ``--report``): ``run``,
    ``track`` and ``kinematics`` share these four arguments and the layout of their help."""
    import textwrap

    p = sub.add_parser(
        name,
        help=help,
        description=textwrap.fill(description, width=88),
        epilog=epilog,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("file", type=path, metavar="FILE", help=file)
    p.add_argument("--out", type=path, metavar="FILE", help="the result file (.csv, .parquet, .h5)")
    p.add_argument("--overwrite", action="store_true", help="replace the outputs if they exist")
    p.add_argument(
        "--report",
        type=path,
        metavar="DIR",
        help="also write a self-contained HTML page, DIR/report.html (figures need matplotlib)",
    )
    return p


# ----- reading a file -------------------------------------------------------------------------
def reader_options(p: argparse.ArgumentParser, *, sensor: bool = True) -> None:
    """``--format``, ``--sensor``, ``--rate``, ``--units``, ``--option``: how a file is read."""
    from imuflow.io import formats

    g = p.add_argument_group("reading the input")
    g.add_argument(
        "--format",
        choices=formats(),
        metavar="NAME",
        help=f"input format ({', '.join(formats())}; default: guessed)",
    )
    if sensor:
        g.add_argument("--sensor", metavar="NAME", help="the sensor to use, in a file of several")
    g.add_argument(
        "--rate",
        type=positive_float,
        metavar="HZ",
        help="sampling rate, for files without timestamps (gaitmap)",
    )
    g.add_argument(
        "--units",
        action="append",
        default=[],
        metavar="FIELD=UNIT",
        help="declared unit of gyr, acc or mag, e.g. gyr=deg/s (repeatable)",
    )
    g.add_argument(
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="any other reader option, e.g. delimiter=';' or time_unit=ms (repeatable)",
    )


def read_options(a: argparse.Namespace) -> dict[str, Any]:
    """The keyword arguments of :func:`imuflow.io.read_all` that :func:`reader_options` gave."""
    opts: dict[str, Any] = {}
    for text in a.option:
        key, sep, value = text.partition("=")
        if not sep or not key:
            raise Usage(f"--option expects KEY=VALUE, got {text!r}")
        vals = parse_values(value) if value else [""]
        opts[key] = vals[0] if len(vals) == 1 else vals
    units = {}
    for text in a.units:
        key, sep, value = text.partition("=")
        if not sep or key not in ("gyr", "acc", "mag"):
            raise Usage(f"--units expects gyr=UNIT, acc=UNIT or mag=UNIT, got {text!r}")
        units[key] = value
    if units:
        opts["units"] = units
    if a.rate is not None:
        opts["rate"] = a.rate
    return opts


def read_one(a: argparse.Namespace) -> Any:
    """The recording a command's FILE (and ``--sensor``) names, read with the reader options."""
    from imuflow import io

    return io.read(a.file, format=a.format, sensor=a.sensor, **read_options(a))


def positive_float(text: str) -> float:
    """An argparse type: a finite number above zero."""
    import math

    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return v


# ----- the orientation filter --------------------------------------------------------------------
def filter_options(p: argparse.ArgumentParser, *, default: str = "complementary") -> None:
    """``--filter``, ``--set``, ``--frame``."""
    from imuflow.filters import FILTERS

    g = p.add_argument_group("orientation filter")
    g.add_argument(
        "--filter",
        default=default,
        choices=sorted(FILTERS),
        metavar="NAME",
        help=f"the estimator ({', '.join(sorted(FILTERS))}; default {default})",
    )
    g.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a setting of the filter, typed as declared (e.g. tau_acc=2.5, rest_detection=false, "
        "acc_gate=none); repeatable",
    )
    g.add_argument("--frame", default="ENU", choices=["ENU", "NED", "NWU"], help="global frame (default ENU)")


def make_filter(a: argparse.Namespace) -> Any:
    """The filter named by --filter with the --set values, typed by the filter's declared fields."""
    from imuflow import _core
    from imuflow.errors import ImuflowError
    from imuflow.filters import FILTERS, OfflineEstimator

    cls: Any = FILTERS[a.filter]
    fields = {f[0]: f[1] for f in (_core.Offline if cls is OfflineEstimator else cls._core_class).fields()}
    settings: dict[str, Any] = {}
    for item in a.set:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise Usage(f"--set expects KEY=VALUE, got {item!r}")
        if key not in fields:
            raise Usage(f"{a.filter} has no setting {key!r} (settings: {', '.join(fields) or 'none'})")
        vals = parse_values(text)
        if len(vals) != 1:
            raise Usage(f"--set {key} expects one value, got {text!r}")
        v = vals[0]
        kind = fields[key]
        if isinstance(v, str) and v.lower() in ("none", "off") and "None" in kind:
            v = None
        elif kind.startswith("float") and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        settings[key] = v
    try:
        return cls(frame=a.frame, **settings)
    except ImuflowError as e:
        raise Usage(str(e)) from None


# ----- writing a result ---------------------------------------------------------------------------
def output_options(p: argparse.ArgumentParser) -> None:
    """How a result file holds the orientation, and whether it carries the input signals."""
    g = p.add_argument_group("result files")
    g.add_argument(
        "--orientation",
        default="quat",
        choices=["quat", "matrix", "euler"],
        help="orientation columns: quaternion (default), rotation matrix or Euler angles",
    )
    g.add_argument(
        "--seq", default="ZYX", help="Euler sequence, scipy's names (default ZYX: yaw, pitch, roll)"
    )
    g.add_argument(
        "--degrees", action="store_true", help="Euler and joint angles in degrees (default radians)"
    )
    g.add_argument(
        "--no-signals", action="store_true", help="leave the input signals out of the result file (smaller)"
    )


def check_output_options(a: argparse.Namespace) -> None:
    from imuflow.errors import ImuflowError
    from imuflow.io.results import _check_orientation

    try:
        _check_orientation(a.orientation, a.seq)
    except ImuflowError as e:
        raise Usage(str(e)) from None


def result_format(path: Path) -> str:
    """The result format a file name asks for (``--out x.parquet``)."""
    from imuflow.io.results import FORMATS

    for name, f in FORMATS.items():
        if path.suffix.lower() in f.suffixes:
            return name
    raise Usage(f"--out {path}: expected a .csv, .parquet or .h5 file name")


def check_out(a: argparse.Namespace) -> None:
    """``--out`` is a result file name that may be written (exists only with ``--overwrite``),
    ``--report`` a folder that may be written."""
    check_destination("--report", a.report, folder=True)
    if a.out is None:
        return
    result_format(a.out)
    check_destination("--out", a.out, overwrite=a.overwrite)


def check_destination(
    option: str, dest: Path | None, *, folder: bool = False, overwrite: bool = True
) -> None:
    """An output the command will write can be written: a file name that is not a folder (and
    exists only with ``--overwrite``), or a folder that is not a file, below a folder this user
    may write. Checked before any work, so that a bad destination leaves no other output: a
    usage error for a name of the wrong kind, an ``ImuflowError`` for a folder not writable."""
    import os

    if dest is None:
        return
    if dest.exists():
        if folder and not dest.is_dir():
            raise Usage(f"{option} {dest}: is a file, expected a folder")
        if not folder and dest.is_dir():
            raise Usage(f"{option} {dest}: is a folder, expected a file name")
        if not folder and not overwrite:
            raise Usage(f"{dest} exists (pass --overwrite to replace it)")
    parent = dest if folder and dest.is_dir() else dest.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise Usage(f"{option} {dest}: {parent} is a file, not a folder")
    # The file system's answer, not the permission bits (root passes `os.access` where the
    # file system refuses: /proc, a read-only mount): an empty file made and removed; exit 1.
    import tempfile

    try:
        fd, probe = tempfile.mkstemp(prefix=".imuflow-probe-", dir=parent)
    except OSError as e:
        from imuflow.errors import FileFormatError

        raise FileFormatError(
            f"Cannot write {dest} ({option}): the folder {parent} is not writable ({e.strerror or e})."
        ) from None
    os.close(fd)
    os.unlink(probe)


def publish(dest: Path, overwrite: bool, write: Any) -> None:
    """Calls ``write(tmp)`` for a temporary name next to ``dest``, then publishes it atomically
    (never a partial output; errors name ``dest``, not the temporary file)."""
    from imuflow.batch import _publish, _remove, _tmp_name
    from imuflow.errors import FileFormatError

    tmp = _tmp_name(dest)
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
        write(tmp)
        if not _publish(tmp, dest, overwrite):
            raise Usage(f"{dest} appeared meanwhile (pass --overwrite to replace it)")
    except OSError as e:
        raise FileFormatError(f"Cannot write {dest}: {e.strerror or e}.") from None
    except FileFormatError as e:  # name the output, not its temporary file
        raise FileFormatError(str(e).replace(str(tmp), str(dest))) from None
    finally:
        _remove(tmp)


def write_out(a: argparse.Namespace, rf: Any) -> None:
    """Writes ``rf`` to ``--out`` (see :func:`publish`)."""
    from imuflow.io.results import write_result

    fmt = result_format(a.out)
    publish(
        a.out,
        a.overwrite,
        lambda tmp: write_result(
            tmp, rf, format=fmt, orientation=a.orientation, seq=a.seq, degrees=a.degrees
        ),
    )
    print("wrote", a.out)
