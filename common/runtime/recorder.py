"""The one recorder: lockstep and both nodes write their cycles' records into the run log by field name.

With a folder, the recorder streams: it keeps a window of rows in memory (``WINDOW_CHUNKS`` chunks)
and appends a chunk of ``chunk_rows`` rows to the folder's log (common/runtime/runlog.py) at a time,
so its memory is the same for a run of any length, and every row reaches the disk. Without one it
keeps every row in memory, for ``capacity`` rows (a short lockstep run that a test or a benchmark
reads back).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from common.errors import LocalError
from common.runtime.records import FIELDS
from common.runtime.runlog import FLUSH_EVERY_ROWS, LOG_DIR, ColumnWriter, RunLog, load

WINDOW_CHUNKS = 8  # chunks a streaming recorder keeps in memory: 800 rows (0.8 s, 0.5 MB for 7 joints) by default


@dataclass(frozen=True)
class LogOptions:
    """How a streaming recorder logs: every ``every``-th row, ``chunk_rows`` rows per append (what a
    kill -9 may lose at most), and at most ``max_bytes`` of log data (then it stops, the run goes on)."""

    every: int = 1
    chunk_rows: int = FLUSH_EVERY_ROWS
    max_bytes: float = float("inf")


class Recorder:
    """Records the rows of a run of ``n_dof`` joints: in memory for ``capacity`` rows, or streamed to
    ``folder``/log (``capacity`` then unused) as ``options`` say, from a window of ``window`` rows
    (default ``WINDOW_CHUNKS`` chunks). ``fields``: the log's schema (common.runtime.records.SCHEMAS). A kept row's ``t`` column says which cycle it is.
    """

    def __init__(self, n_dof: int, *, capacity: int = 0, folder: Path | None = None,
                 options: LogOptions = LogOptions(), window: int | None = None, fields: dict = FIELDS) -> None:
        chunk = options.chunk_rows
        window = WINDOW_CHUNKS * chunk if window is None else window
        if options.every < 1 or chunk < 1 or (folder is not None and window < chunk):
            raise LocalError(f"bad recorder settings: every={options.every}, chunk_rows={chunk}, window={window}")
        self.writer = (ColumnWriter(Path(folder) / LOG_DIR, n_dof, max_bytes=options.max_bytes, fields=fields)
                       if folder is not None else None)
        self.folder = folder
        self.log = RunLog(window if folder is not None else capacity, n_dof, fields)
        self.every = options.every
        self.chunk_rows = chunk
        self.rows = 0  # rows recorded
        self.written = 0  # rows handed to the writer
        self._calls = 0
        self._targets: dict[type, list[np.ndarray]] = {}  # per record type, its fields' arrays in order

    def row(self, t: float, t_clock: float, *records: NamedTuple, **fields: float | np.ndarray) -> None:
        """The next row at the node's time ``t`` [s] and the host's clock ``t_clock`` [s]: every field
        of ``records``, then ``fields`` (e.g. lockstep's ``E_obs``)."""
        calls = self._calls
        self._calls = calls + 1
        if calls % self.every:
            return
        log = self.log
        if self.writer is None:
            if self.rows >= log.capacity:
                raise LocalError(f"the recorder holds {log.capacity} rows in memory; stream a longer run to a folder")
            i = self.rows
        else:
            if self.rows - self.written >= log.capacity:  # never overwrite a row that is not on disk
                self.flush()
            i = self.rows % log.capacity
        arrays = log.arrays
        arrays["t"][i] = t
        arrays["t_clock"][i] = t_clock
        for rec in records:
            targets = self._targets.get(type(rec))
            if targets is None:
                targets = self._targets[type(rec)] = [arrays[name] for name in rec._fields]
            for arr, value in zip(targets, rec):
                arr[i] = value
        for name, value in fields.items():
            arrays[name][i] = value
        self.rows += 1

    def due(self) -> None:
        """Append a chunk to the disk if one waits (a node calls it in the slack of each cycle)."""
        if self.rows - self.written >= self.chunk_rows:
            self.flush()

    def flush(self) -> None:
        """Append every waiting row to the disk."""
        if self.writer is None or self.rows == self.written:
            return
        cap = self.log.capacity
        a, b = self.written % cap, self.rows % cap or cap
        spans = [(a, b)] if a < b else [(a, cap), (0, b)]  # the window wraps around
        self.writer.append({name: [arr[lo:hi] for lo, hi in spans if hi > lo] for name, arr in self.log.arrays.items()})
        self.written = self.rows

    def close(self) -> None:
        """Append the rest and close the files."""
        if self.writer is not None:
            self.flush()
            self.writer.close()

    @property
    def failed(self) -> str:
        """Why the log stopped before the run ended ("" if it did not)."""
        return self.writer.failed if self.writer is not None else ""

    @property
    def on_disk(self) -> int:
        """Rows the log's files hold."""
        return self.writer.rows if self.writer is not None else 0

    def arrays(self) -> dict[str, np.ndarray]:
        """The recorded rows: in memory, or the folder's log as memory maps (after :meth:`close`)."""
        if self.writer is None:
            return {name: arr[: self.rows] for name, arr in self.log.arrays.items()}
        return load(self.folder)
