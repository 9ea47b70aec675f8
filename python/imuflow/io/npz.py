"""imuflow's own lossless format: a NumPy ``.npz`` archive of one :class:`Recording`.

Every array field is stored as itself; ``name``, ``rate`` and ``meta`` go in a JSON member, so a
written file reads back to an equal recording (``meta`` holds JSON values, arrays, and imuflow's
own value classes such as :class:`~imuflow.simulate.MagneticField`). Archives are uncompressed by
default: zlib makes them about a third smaller and many times slower to write and read (a batch's
bottleneck); ``write(path, rec, compress=True)`` when disk space matters more.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from imuflow.errors import FileFormatError, ImuflowError
from imuflow.io import _common
from imuflow.io.results import _from_json, _to_json
from imuflow.recording import Recording

_ARRAYS = ("gyr", "acc", "mag", "timestamps", "quat", "pos", "valid")
_MAGIC = "imuflow.recording/1"


def _sniff(path: Path) -> bool:
    try:
        with zipfile.ZipFile(path) as z:
            return "_imuflow.npy" in z.namelist()
    except (OSError, zipfile.BadZipFile):
        return False


def _meta_arrays(meta: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    plain, arrays = {}, {}
    for k, v in meta.items():
        if isinstance(v, np.ndarray):
            arrays[f"meta.{k}"] = v
        else:
            plain[k] = v
    return plain, arrays


def read_all(path: Path) -> list[Recording]:
    try:
        with np.load(path, allow_pickle=False) as z:
            head = json.loads(str(z["_imuflow"]))
            if head.get("format") != _MAGIC:
                raise FileFormatError(f"{str(path)!r} is not an imuflow recording ({head.get('format')!r}).")
            arrays = {k: z[k] for k in _ARRAYS if k in z.files}
            meta = dict(_from_json(head.get("meta", {})))
            meta.update({k[5:]: z[k] for k in z.files if k.startswith("meta.")})
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, json.JSONDecodeError) as e:
        raise FileFormatError(f"Cannot read {str(path)!r} as an imuflow .npz recording: {e}") from None
    return [_recording(path, arrays, head, meta)]


def _recording(
    path: Path, arrays: dict[str, Any], head: dict[str, Any], meta: dict[str, Any], first_row: int = 0
) -> Recording:
    """The recording of an archive's arrays (rows from ``first_row`` on): a member of text or
    with an infinity is a FileFormatError naming the file, like every other reader's."""
    for k, a in arrays.items():
        if k == "valid":
            continue
        a = _common.numbers(a, f"{path}: member {k!r}")
        if a.ndim in (1, 2):
            _common.refuse_infinite(str(path), k, a, first_row=first_row)
        arrays[k] = a
    try:
        return Recording(**arrays, rate=head.get("rate"), name=head.get("name", ""), meta=meta)
    except ImuflowError as e:
        raise FileFormatError(f"{path}: {e}") from None


def write(path: Path, rec: Recording, *, compress: bool = False) -> None:
    """Writes ``rec``; uncompressed by default (``compress=True``: zlib, ≈ 3× smaller, far slower)."""
    if not isinstance(compress, bool):
        raise FileFormatError(f"Expected `compress` to be a bool, got {compress!r}.")
    if not isinstance(rec, Recording):
        raise FileFormatError(
            f"Expected `obj` to be a Recording for the npz format, got {type(rec).__name__}."
        )
    plain, meta_arrays = _meta_arrays(rec.meta)
    head = json.dumps(
        {"format": _MAGIC, "name": rec.name, "rate": rec.rate, "meta": _to_json(plain, "obj.meta")}
    )
    arrays: dict[str, Any] = {k: getattr(rec, k) for k in _ARRAYS if getattr(rec, k) is not None}
    save = np.savez_compressed if compress else np.savez
    with open(path, "wb") as fh:
        save(fh, _imuflow=np.array(head), **arrays, **meta_arrays)


def _member(z: zipfile.ZipFile, name: str, path: Path) -> tuple[Any, tuple[int, ...], np.dtype[Any]]:
    """An open stream of one array member, positioned at its first row, with shape and dtype."""
    fh = z.open(f"{name}.npy")
    try:
        version = np.lib.format.read_magic(fh)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
        elif version == (2, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
        else:
            raise ValueError(f"unsupported .npy version {version}")
    except ValueError as e:
        raise FileFormatError(f"Cannot read {str(path)!r}: member {name!r}: {e}") from None
    if fortran or dtype.hasobject:
        raise FileFormatError(f"Cannot stream member {name!r} of {str(path)!r} (Fortran order or objects).")
    return fh, shape, dtype


def chunks(path: Path, size: int) -> Iterator[Recording]:
    """The recording in ``path`` as consecutive recordings of at most ``size`` samples, read
    from the (decompressing) member streams: memory holds one chunk, never the whole file."""
    try:
        z = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as e:
        raise FileFormatError(f"Cannot read {str(path)!r} as an imuflow .npz recording: {e}") from None
    with z:
        try:
            with z.open("_imuflow.npy") as fh:
                head = json.loads(str(np.lib.format.read_array(fh)))
        except (KeyError, ValueError, json.JSONDecodeError) as e:
            raise FileFormatError(f"Cannot read {str(path)!r} as an imuflow .npz recording: {e}") from None
        if head.get("format") != _MAGIC:
            raise FileFormatError(f"{str(path)!r} is not an imuflow recording ({head.get('format')!r}).")
        meta = dict(_from_json(head.get("meta", {})))
        for k in z.namelist():
            if k.startswith("meta."):
                with z.open(k) as fh:
                    meta[k[5:-4]] = np.lib.format.read_array(fh)
        names = [k for k in _ARRAYS if f"{k}.npy" in z.namelist()]
        streams = {k: _member(z, k, path) for k in names}
        try:
            n = streams["gyr"][1][0]
            for i in range(0, n, size):
                m = min(size, n - i)
                parts: dict[str, Any] = {}
                for k, (fh, shape, dtype) in streams.items():
                    row = int(np.prod(shape[1:], dtype=np.int64)) * dtype.itemsize
                    buf = fh.read(m * row)
                    if len(buf) != m * row:
                        raise FileFormatError(f"{str(path)!r}: member {k!r} is shorter than its header says.")
                    parts[k] = np.frombuffer(buf, dtype=dtype).reshape((m, *shape[1:])).copy()
                yield _recording(path, parts, head, meta, first_row=i)
        except KeyError:
            raise FileFormatError(f"{str(path)!r} holds no `gyr` member.") from None
        finally:
            for fh, _, _ in streams.values():
                fh.close()


def _format() -> Any:
    from imuflow.io import Format

    return Format(
        "npz",
        (".npz",),
        _sniff,
        read_all,
        write,
        doc="imuflow's own lossless .npz",
        chunks=chunks,
        signed=True,
    )


FORMAT = _format()
