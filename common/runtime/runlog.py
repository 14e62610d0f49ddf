"""The run log: every cycle's record on disk, one ``.npy`` file per field, written in bounded memory.

A run folder's log is ``OUT/log/<field>.npy``, one file per field of :data:`common.runtime.records.FIELDS`
(units, shapes and which node owns each: docs/SUMMARIES.md), first axis the row. Any numpy opens a
field alone, lazily: ``np.load("OUT/log/q_r.npy", mmap_mode="r")``. :func:`load` reads them all, as
memory maps, and :func:`to_dataframe` gives pandas a table.

:class:`ColumnWriter` appends rows to the files and, after each append, rewrites every file's header
with its new row count. So the files are complete ``.npy`` files after every append: a ``kill -9``
leaves every row up to the last append, and a write that fails (a full disk) leaves every row up to
the one before. The recorder (common/runtime/recorder.py) appends every ``FLUSH_EVERY_ROWS`` rows from a
small window in memory. A failed write stops the log, not the run: :attr:`ColumnWriter.failed` says
why, and the node reports it. A corrupt or foreign log raises :class:`~common.errors.ConfigError`
naming it; a ``log.npz`` of an earlier version is still read.
"""

from __future__ import annotations

import os
import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np

from common.errors import ConfigError, EnvironmentFailure
from common.runtime.records import EXCITE_MARKER, FIELDS, LATER_FIELDS, SCHEMAS, TELEOP_MARKER

LOG_DIR = "log"  # a run folder's log, one file per field
FLUSH_EVERY_ROWS = 100  # rows per append: what a kill -9 may lose at most (0.1 s at 1 kHz)
READ_CHUNK_ROWS = 1 << 16  # rows a reader takes at once (65 s at 1 kHz, 44 MB of a 7-joint log)
_MAGIC = b"\x93NUMPY\x01\x00"
_HEADER = 128  # bytes of our .npy headers, fixed so that a row count can be rewritten in place


def _shape(shape: tuple[int | str, ...], n_dof: int) -> tuple[int, ...]:
    return tuple(n_dof if d == "n" else int(d) for d in shape)


class RunLog:
    """Rows of every field in arrays preallocated for ``capacity`` rows (NaN until written)."""

    def __init__(self, capacity: int, n_dof: int, fields: dict = FIELDS) -> None:
        self.capacity = capacity
        self.n_dof = n_dof
        self.arrays = {name: np.full((capacity, *_shape(shape, n_dof)), np.nan) for name, shape in fields.items()}


def _header(rows: int, shape: tuple[int, ...]) -> bytes:
    text = f"{{'descr': '<f8', 'fortran_order': False, 'shape': {(rows, *shape)!r}, }}".encode()
    return _MAGIC + struct.pack("<H", _HEADER - 10) + text.ljust(_HEADER - 11) + b"\n"


class ColumnWriter:
    """Appends rows to ``folder/<field>.npy`` for every field; ``max_bytes``: stop past this much data.

    ``rows``: the rows every file holds; ``error``: why the log stopped, an environment failure the
    node reports without ending the run (None while it goes on).
    """

    def __init__(self, folder: Path, n_dof: int, *, max_bytes: float = float("inf"), fields: dict = FIELDS) -> None:
        self.folder = Path(folder)
        self.shapes = {name: _shape(shape, n_dof) for name, shape in fields.items()}
        self.row_bytes = 8 * sum(int(np.prod(s)) for s in self.shapes.values())
        self.max_bytes = max_bytes
        self.rows = 0
        self.error: EnvironmentFailure | None = None
        self._fds: dict[str, int] = {}
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            for name, shape in self.shapes.items():
                fd = os.open(self.folder / f"{name}.npy", os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
                self._fds[name] = fd
                os.write(fd, _header(0, shape))
        except OSError as exc:
            self._fail(f"cannot create the log in {self.folder}: {exc.strerror}")

    @property
    def failed(self) -> str:
        """Why the log stopped ("" while it goes on)."""
        return str(self.error) if self.error else ""

    def _fail(self, reason: str) -> None:
        self.error = EnvironmentFailure(reason)
        self.close()

    def append(self, blocks: dict[str, list[np.ndarray]]) -> None:
        """Append the same rows to every field: ``blocks[name]`` is a list of C-contiguous segments of
        its rows (a window's rows may wrap around), in order."""
        if self.error is not None:
            return
        rows = sum(len(seg) for seg in blocks["t"])
        if (self.rows + rows) * self.row_bytes > self.max_bytes:
            self._fail(f"the log reached its limit of {self.max_bytes / 1e9:g} GB at row {self.rows}; "
                       "the run goes on without it")
            return
        try:
            for name, fd in self._fds.items():
                for seg in blocks[name]:
                    data = memoryview(seg).cast("B")
                    while data:  # a short write (a signal, a full disk): the rest, or an OSError
                        data = data[os.write(fd, data):]
            for name, fd in self._fds.items():  # only once every field holds the rows
                os.pwrite(fd, _header(self.rows + rows, self.shapes[name]), 0)
        except OSError as exc:
            self._fail(f"writing the log failed at row {self.rows} ({exc.strerror}); the run goes on without it")
            return
        self.rows += rows

    def close(self) -> None:
        for fd in self._fds.values():
            os.close(fd)
        self._fds = {}


def _log_dir(path: Path) -> Path | None:
    """The folder of a log's ``.npy`` files in ``path`` (a run folder or the log folder), else None."""
    for folder in (path / LOG_DIR, path):
        if (folder / "t.npy").is_file():
            return folder
    return None


def schema_of(folder: Path) -> str:
    """The schema (common.runtime.records.SCHEMAS) of the log in ``folder``, from the field only it has."""
    for name, marker in (("teleop", TELEOP_MARKER), ("excite", EXCITE_MARKER)):
        if (folder / f"{marker}.npy").is_file():
            return name
    return "cloud"


def _load_columns(folder: Path) -> dict[str, np.ndarray]:
    arrays: dict[str, np.ndarray] = {}
    fields = SCHEMAS[schema_of(folder)]
    for name in fields:
        path = folder / f"{name}.npy"
        if not path.is_file():
            if name in LATER_FIELDS:
                continue
            raise ConfigError(f"{folder}: not a tdpa run log (no {name}.npy)")
        try:
            arrays[name] = np.load(path, mmap_mode="r")
        except (OSError, ValueError, SyntaxError, EOFError) as exc:  # a torn header (or none yet), or not a .npy
            raise ConfigError(f"{path}: not a readable .npy file ({exc or type(exc).__name__})") from None
    rows = min(len(a) for a in arrays.values())  # a kill between two fields' appends: the rows all hold
    return _with_later_fields({name: a[:rows] for name, a in arrays.items()})


def _with_later_fields(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """A log of an earlier version, with the fields it predates (:data:`LATER_FIELDS`) as NaN."""
    for name in LATER_FIELDS:
        if name not in arrays and (name != "tau_h_hat" or "tau_h" in arrays):
            arrays[name] = np.full(arrays["tau_r"].shape, np.nan)
    return arrays


def teleop_log(path: str | Path) -> bool:
    """Whether ``path`` (a run folder or its log folder) holds a tele-operation log, from its files alone."""
    return log_schema(path) == "teleop"


def log_schema(path: str | Path) -> str:
    """The schema of the log in ``path`` (a run folder or its log folder), from its files alone; "cloud" for a
    folder without a log (its reader says what is missing)."""
    folder = _log_dir(Path(path))
    return "cloud" if folder is None else schema_of(folder)


def load(path: str | Path) -> dict[str, np.ndarray]:
    """Read a run's log into a dict of arrays, memory-mapped (read when used): a run folder, its
    ``log`` folder, or a ``log.npz`` of an earlier version. A log that is missing, corrupt or not a
    tdpa run log (one without every field of :data:`FIELDS`, or of the tele-operation's schema when it has
    its ``q_m``) raises ConfigError naming it."""
    path = Path(path)
    if path.is_dir():
        folder = _log_dir(path)
        if folder is not None:
            return _load_columns(folder)
        path = path / "log.npz"
        if not path.exists():
            raise ConfigError(f"{path.parent}: no run log (no {LOG_DIR}/ of .npy files)")
    if not path.is_file():
        raise ConfigError(f"{path}: no such file")
    if not zipfile.is_zipfile(path):  # np.load would also take a .npy or a pickle
        raise ConfigError(f"{path}: not a run log (a run folder, its {LOG_DIR}/ folder, or a log.npz)")
    try:
        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error):  # a torn or altered archive
        raise ConfigError(f"{path}: a corrupt log.npz") from None
    missing = [name for name in FIELDS if name not in arrays and name not in LATER_FIELDS]
    if missing:
        raise ConfigError(f"{path}: not a tdpa run log (no {', '.join(missing[:3])}"
                          f"{', ...' if len(missing) > 3 else ''})")
    return _with_later_fields(arrays)


def rows_of(path: str | Path) -> int:
    """How many rows a run's log holds, from its headers only."""
    return len(load(path)["t"])


def read_rows(arrays: dict[str, np.ndarray], start: int, stop: int,
              names: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
    """Rows ``start:stop`` of the fields ``names`` (default all), not to be written to. From a
    memory-mapped log they are read from its files into arrays of their own, not through the mapping:
    the pages a long log's reader touched would otherwise stay in its resident memory (3.4 GB after an
    hour's merge); from arrays in memory they are views."""
    out = {}
    for name in names or arrays:
        a = arrays[name]
        stop_ = min(stop, len(a))
        if isinstance(a, np.memmap) and stop_ > start:
            width = int(np.prod(a.shape[1:], dtype=int))
            flat = np.fromfile(a.filename, dtype="<f8", count=(stop_ - start) * width,
                               offset=a.offset + 8 * start * width)
            out[name] = flat.reshape(stop_ - start, *a.shape[1:])
        else:
            out[name] = a[start:stop_]
    return out


def chunks(arrays: dict[str, np.ndarray], rows: int = READ_CHUNK_ROWS):
    """The log's rows in order, ``rows`` at a time, each chunk a dict of arrays (:func:`read_rows`)."""
    for start in range(0, len(arrays["t"]), rows):
        yield read_rows(arrays, start, start + rows)


def to_dataframe(path: str | Path):  # -> pandas.DataFrame; pandas is optional
    """One column per scalar, ``q_r_0``… for vectors. Needs pandas installed."""
    import pandas as pd

    cols: dict[str, np.ndarray] = {}
    for name, arr in load(path).items():
        if arr.ndim == 1:
            cols[name] = np.asarray(arr)
        else:
            for i in range(arr.shape[1]):
                cols[f"{name}_{i}"] = np.asarray(arr[:, i])
    return pd.DataFrame(cols)

