"""The cache of decoded recordings shared by every dataset reader: in memory, and optionally on disk.

Decoding a benchmark file (HDF5, MATLAB) costs far more than the filters that run on it, and a
parameter search reads every trial many times, so each reader decodes through :func:`load`:
decoded arrays are kept in an in-process LRU bounded by bytes (:func:`set_cache_size`,
:func:`clear_cache`) and, with ``cache_dir=`` or ``$IMUFLOW_CACHE_DIR``, in a folder of ``.npz``
files shared between processes and runs. Entries are keyed by reader, absolute path, size and
modification time, so a changed file is decoded again. Cached arrays are read-only (several
recordings share them); copy them before modifying them in place.
"""

from __future__ import annotations

import hashlib
import os
import threading
import warnings
import zipfile
from collections import OrderedDict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from imuflow.datasets.base import DatasetError

__all__ = ["ENV_CACHE", "clear_cache", "load", "set_cache_size"]

ENV_CACHE = "IMUFLOW_CACHE_DIR"

_Key = tuple[str, str, int, int]


class _Cache:
    """A thread-safe LRU of decoded files, bounded by total bytes."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self._items: OrderedDict[_Key, dict[str, Any]] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()

    @staticmethod
    def _size(item: dict[str, Any]) -> int:
        return sum(v.nbytes for v in item.values() if isinstance(v, np.ndarray))

    def get(self, key: _Key) -> dict[str, Any] | None:
        with self._lock:
            item = self._items.get(key)
            if item is not None:
                self._items.move_to_end(key)
            return item

    def put(self, key: _Key, item: dict[str, Any]) -> None:
        size = self._size(item)
        with self._lock:
            if key in self._items or size > self.max_bytes:
                return
            self._items[key] = item
            self._bytes += size
            self._trim()

    def _trim(self) -> None:
        while self._bytes > self.max_bytes and self._items:
            _, old = self._items.popitem(last=False)
            self._bytes -= self._size(old)

    def resize(self, max_bytes: int) -> None:
        with self._lock:
            self.max_bytes = max_bytes
            self._trim()

    def clear(self) -> None:
        with self._lock:
            self._items.clear()
            self._bytes = 0


_CACHE = _Cache(1 << 30)


def set_cache_size(max_bytes: int) -> None:
    """Bounds the in-memory cache of decoded files (bytes; 0 disables it; default 1 GiB).

    >>> set_cache_size(512 * 2**20)
    >>> set_cache_size(2**30)
    """
    if isinstance(max_bytes, bool) or not isinstance(max_bytes, (int, np.integer)) or max_bytes < 0:
        raise DatasetError(f"Expected `max_bytes` to be a whole number of bytes >= 0, got {max_bytes!r}.")
    _CACHE.resize(int(max_bytes))


def clear_cache() -> None:
    """Empties the in-memory cache of decoded files (an ``.npz`` cache folder is left alone).

    >>> clear_cache()
    """
    _CACHE.clear()


def _freeze(d: dict[str, Any]) -> dict[str, Any]:
    for v in d.values():
        if isinstance(v, np.ndarray):
            v.flags.writeable = False
    return d


def _cache_file(cache_dir: Path, path: Path, key: _Key) -> Path:
    h = hashlib.sha1(repr(key).encode()).hexdigest()[:16]
    return cache_dir / f"{path.stem}-{h}.npz"


def _read_npz(cfile: Path) -> dict[str, Any] | None:
    """The arrays of a cache file, or ``None`` when it is unreadable (then it is decoded again)."""
    try:
        with np.load(cfile) as z:
            # 0-d arrays (scalars such as a sampling rate) come back as NumPy scalars
            return {k: z[k][()] if z[k].ndim == 0 else z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError):
        return None


def _write_npz(cfile: Path, data: dict[str, Any]) -> None:
    tmp = cfile.with_suffix(f".{os.getpid()}.{threading.get_ident()}.tmp.npz")
    try:
        cfile.parent.mkdir(parents=True, exist_ok=True)
        np.savez(tmp, **data)
        os.replace(tmp, cfile)  # atomic: a reader never sees half a file
    except OSError as e:
        tmp.unlink(missing_ok=True)
        warnings.warn(f"Could not write the dataset cache file {str(cfile)!r}: {e}", stacklevel=3)


def load(
    path: str | os.PathLike[str],
    decode: Callable[[Path], dict[str, Any]],
    *,
    reader: str,
    cache_dir: str | os.PathLike[str] | None = None,
) -> dict[str, Any]:
    """``decode(path)`` (a dict of arrays and scalars), from the cache when the file is unchanged.

    ``reader`` names the decoder (two readers of one file never share entries); ``cache_dir``
    (default ``$IMUFLOW_CACHE_DIR``) keeps an ``.npz`` copy for other processes. The arrays are
    read-only.

    >>> import tempfile
    >>> p = Path(tempfile.mkdtemp()) / "x.txt"
    >>> _ = p.write_text("1 2 3")
    >>> d = load(p, lambda f: {"x": np.loadtxt(f)}, reader="doc")
    >>> d["x"], d["x"].flags.writeable, load(p, print, reader="doc") is d
    (array([1., 2., 3.]), False, True)
    """
    p = Path(path)
    try:
        st = p.stat()
    except OSError as e:
        raise DatasetError(f"Expected an existing file, got {str(p)!r} ({e.strerror}).") from None
    key: _Key = (reader, str(p.resolve()), st.st_size, st.st_mtime_ns)
    data = _CACHE.get(key)
    if data is not None:
        return data
    cdir = cache_dir if cache_dir is not None else os.environ.get(ENV_CACHE)
    cfile = _cache_file(Path(cdir), p, key) if cdir else None
    data = _read_npz(cfile) if cfile is not None and cfile.exists() else None
    if data is None:
        data = decode(p)
        if cfile is not None:
            _write_npz(cfile, data)
    data = _freeze(data)
    _CACHE.put(key, data)
    return data
