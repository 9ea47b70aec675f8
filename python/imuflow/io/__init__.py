"""Files in and out: readers that turn a user's file into :class:`~imuflow.recording.Recording`
objects, and writers of recordings and results.

:data:`FORMATS` is the one table of file formats: :func:`read`, :func:`read_all`, :func:`write`,
:func:`guess_format` and the command line (``imuflow run/batch/info --format NAME``) read it. A
new format is one module defining a :class:`Format` and one line here.

* :func:`read` — the one recording in a file (a file of several sensors needs ``sensor=``);
* :func:`read_all` — every recording in a file (one per sensor);
* :func:`write` — a recording, or a result with the recording it came from, to a file;
* :func:`read_chunks` — a long recording as consecutive pieces, in bounded memory;
* :func:`read_result` / :func:`write_result` / :class:`ResultFile` — the result files of
  ``imuflow run`` and ``imuflow batch`` (CSV, Parquet, HDF5; :mod:`imuflow.io.results`).

Readers (one module each): ``csv`` (:mod:`~imuflow.io.delimited`, any delimited text with a
column mapping and declared units), ``xio`` (x-io NGIMU/x-IMU3), ``gaitmap`` (two-row header),
``xsens`` (MT Manager text export), ``mat`` (:mod:`~imuflow.io.matlab`, one struct per sensor),
``hdf5`` (a generic layout), ``broad`` (BROAD trials), ``npz`` (imuflow's own). Every reader
converts to rad/s, m/s² and µT, checks the units against physics (a
:class:`~imuflow.errors.UnitWarning` naming the columns), drops rows whose timestamp repeats or
goes back (a :class:`~imuflow.errors.TimestampWarning` with the count: the policy of
:mod:`imuflow.position` too) and reports gaps without filling them (``meta["gaps"]``, a
:class:`~imuflow.errors.GapWarning`); see ``docs/io.md``.

>>> import tempfile, os
>>> import numpy as np
>>> rec = Recording(gyr=np.zeros((100, 3)), acc=np.tile([0.0, 0.0, 9.81], (100, 1)), rate=100.0, name="rest")
>>> path = os.path.join(tempfile.mkdtemp(), "rest.npz")
>>> write(path, rec)
>>> read(path) == rec
True
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from imuflow.errors import FileFormatError
from imuflow.recording import Recording

__all__ = [
    "FORMATS",
    "Format",
    "ResultFile",
    "formats",
    "guess_format",
    "read",
    "read_all",
    "read_chunks",
    "read_result",
    "write",
    "write_result",
]


PathLike = str | os.PathLike[str]


@dataclass(frozen=True)
class Format:
    """One file format: how to recognise it and how to read (and optionally write) it.

    ``sniff(path)`` says whether a file is in this format by its name and first bytes (cheap,
    never raises); ``read_all(path, **options)`` returns every recording in the file;
    ``write(path, obj, **options)`` writes a recording or a result, when the format has a writer;
    ``chunks(path, size)`` yields the file's one recording as consecutive recordings of at most
    ``size`` samples without reading it whole, when the format can (with the reader's options
    too when ``chunk_options``). ``signed`` formats mark their files (a magic header): a file
    their ``sniff`` rejects is never theirs by suffix.
    """

    name: str
    suffixes: tuple[str, ...]
    sniff: Callable[[Path], bool]
    read_all: Callable[..., list[Recording]]
    write: Callable[..., None] | None = None
    doc: str = ""
    chunks: Callable[..., Iterator[Recording]] | None = None
    signed: bool = False
    chunk_options: bool = False


def _registry() -> dict[str, Format]:
    from imuflow.io import broad, delimited, gaitmap, hdf5, matlab, npz, results, xio, xsens

    return {
        f.name: f
        for f in (
            npz.FORMAT,
            delimited.FORMAT,
            xio.FORMAT,
            gaitmap.FORMAT,
            xsens.FORMAT,
            matlab.FORMAT,
            hdf5.FORMAT,
            broad.FORMAT,
            *results.FORMATS.values(),
        )
    }


#: Every file format by its name (``--format NAME``).
FORMATS: dict[str, Format] = _registry()


def formats() -> list[str]:
    """The format names :func:`read` and :func:`write` accept."""
    return sorted(FORMATS)


def _path(path: PathLike, must_exist: bool = True) -> Path:
    try:
        p = Path(os.fspath(path))
    except TypeError:
        raise FileFormatError(f"Expected `path` to be a file path, got {type(path).__name__}.") from None
    if must_exist and not p.is_file():
        raise FileFormatError(f"Expected `path` to be an existing file, got {str(p)!r}.")
    return p


def _format(name: str | None, path: Path, writing: bool = False) -> Format:
    if name is not None:
        if not isinstance(name, str) or name not in FORMATS:
            raise FileFormatError(f"Expected `format` to be one of {formats()}, got {name!r}.")
        f = FORMATS[name]
    else:
        f = FORMATS[guess_format(path, by_content=not writing, writable=writing)]
    if writing and f.write is None:
        writable = [n for n in formats() if FORMATS[n].write is not None]
        raise FileFormatError(f"Format {f.name!r} has no writer; `format` can be one of {writable}.")
    return f


def guess_format(path: PathLike, *, by_content: bool = True, writable: bool = False) -> str:
    """The name of the format of ``path``: by content first, then by the file name's suffix
    (among the formats with a writer when ``writable``)."""
    p = _path(path, must_exist=by_content)
    rejected: set[str] = set()
    if by_content:
        hits = [f.name for f in FORMATS.values() if f.sniff(p)]
        if len(hits) == 1:
            return hits[0]
        rejected = {f.name for f in FORMATS.values() if f.signed and f.name not in hits}
    by_suffix = [
        f.name
        for f in FORMATS.values()
        if p.suffix.lower() in f.suffixes and (f.write is not None or not writable) and f.name not in rejected
    ]
    if len(by_suffix) == 1:
        return by_suffix[0]
    raise FileFormatError(f"Cannot tell the format of {str(p)!r}; pass `format`, one of {formats()}.")


def check_options(
    f: Format, path: Path, options: dict[str, Any], reader: Callable[..., Any] | None = None
) -> None:
    """A FileFormatError naming ``path`` for each option the format's reader (``f.read_all``, or
    ``reader``) does not take: ``rate`` for a file that has its own timestamps, a misspelling."""
    import inspect

    params = inspect.signature(reader or f.read_all).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return
    known = list(params)[1:]  # after the path
    unknown = sorted(k for k in options if k not in known)
    if unknown:
        takes = f"its options are {known}" if known else "it takes no options"
        hint = " (its files carry their own timestamps)" if "rate" in unknown and "rate" not in known else ""
        raise FileFormatError(
            f"{str(path)!r}: the {f.name} reader takes no option {', '.join(map(repr, unknown))}{hint}; "
            f"{takes}."
        )


def read_all(path: PathLike, *, format: str | None = None, **options: Any) -> list[Recording]:
    """Every recording in the file at ``path`` (one per sensor), in the file's order."""
    p = _path(path)
    f = _format(format, p)
    check_options(f, p, options)
    recs = f.read_all(p, **options)
    if not recs:
        raise FileFormatError(f"The file {str(p)!r} holds no recording.")
    return recs


def read(
    path: PathLike, *, format: str | None = None, sensor: str | None = None, **options: Any
) -> Recording:
    """The recording in the file at ``path``; ``sensor`` picks one from a file of several."""
    recs = read_all(path, format=format, **options)
    if sensor is not None:
        hit = [r for r in recs if r.name == sensor]
        if len(hit) != 1:
            raise FileFormatError(f"Expected `sensor` to be one of {[r.name for r in recs]}, got {sensor!r}.")
        return hit[0]
    if len(recs) > 1:
        raise FileFormatError(
            f"The file {str(path)!r} holds {len(recs)} recordings; pass `sensor` (one of "
            f"{[r.name for r in recs]}) or use read_all."
        )
    return recs[0]


def write(path: PathLike, obj: Any, *, format: str | None = None, **options: Any) -> None:
    """Write ``obj`` (a :class:`Recording`, or what the format's writer documents) to ``path``."""
    p = _path(path, must_exist=False)
    _format(format, p, writing=True).write(p, obj, **options)  # type: ignore[misc]


def read_chunks(
    path: PathLike, size: int, *, format: str | None = None, sensor: str | None = None, **options: Any
) -> Iterator[Recording]:
    """The recording in ``path`` as consecutive recordings of at most ``size`` samples.

    Formats that can (``Format.chunks``: npz, the result formats, delimited text) never hold
    more than one chunk in memory; others are read whole and then cut. Chunks on a regular grid keep ``rate``
    (each chunk's ``time`` starts at 0); timestamped chunks keep their timestamps, so a filter's
    :meth:`~imuflow.filters.ComplementaryFilter.update` over the chunks continues its time base.

    >>> import tempfile, os
    >>> import numpy as np
    >>> rec = Recording(gyr=np.zeros((10, 3)), acc=np.tile([0.0, 0.0, 9.81], (10, 1)), rate=100.0)
    >>> path = os.path.join(tempfile.mkdtemp(), "r.npz")
    >>> write(path, rec)
    >>> [len(c) for c in read_chunks(path, 4)]
    [4, 4, 2]
    """
    if not isinstance(size, int) or isinstance(size, bool) or size < 1:
        raise FileFormatError(f"Expected `size` to be a positive integer, got {size!r}.")
    p = _path(path)
    f = _format(format, p)
    check_options(f, p, options)
    if f.chunks is not None and sensor is None and (f.chunk_options or not options):
        yield from f.chunks(p, size, **options)
        return
    rec = read(p, format=format, sensor=sensor, **options)
    yield from slice_recording(rec, size)


def slice_recording(rec: Recording, size: int) -> Iterator[Recording]:
    """``rec`` as consecutive recordings of at most ``size`` samples (see :func:`read_chunks`)."""
    n = len(rec)
    for i in range(0, n, size):
        s = slice(i, i + size)
        yield Recording(
            gyr=rec.gyr[s],
            acc=rec.acc[s],
            mag=None if rec.mag is None else rec.mag[s],
            rate=rec.rate,
            timestamps=None if rec.timestamps is None else rec.timestamps[s],
            quat=None if rec.quat is None else rec.quat[s],
            pos=None if rec.pos is None else rec.pos[s],
            valid=None if rec.valid is None else rec.valid[s],
            name=rec.name,
            meta=rec.meta,
        )


from imuflow.io.results import ResultFile, read_result, write_result  # noqa: E402
