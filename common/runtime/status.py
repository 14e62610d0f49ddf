"""A node's ``status.json``: a few live numbers, once a second, for a launcher's progress line.

Each node writes it in the first cycle after every whole second of the host's monotonic clock
(``t_clock_s`` [s], the clock of the logs' ``t_clock``), so that the robot's and the cloud's files
of one second are sampled within a cycle or two of each other and can be compared.

Why not a temporary file and ``os.replace``: from a 1 kHz loop at one write a second (its caches
cold), on this VM's ext4, creating and renaming the file took 0.6-1.7 ms, most of the loop's slack;
and a helper thread for it would hold the GIL the loop needs at a lower scheduling priority (in a
probe loop, cycles came up to 0.1 s late). So the file is opened once and overwritten in place by
one ``pwrite`` of a space-padded record: 0.08 ms (cloud) to 0.19 ms (robot) once a second, measured
in the nodes, in the slack after the cycle's work. A reader could still catch a write half done;
the record carries its sequence number first and last (``seq``, ``seq_end``), and
:func:`read_status` takes only a record whose two agree: the previous status or the new one, whole.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

STATUS_NAME = "status.json"
PERIOD_NS = 1_000_000_000  # one status a second [ns]
RECORD_BYTES = 1024  # every record is padded to this size (or a longer one's): none leaves old bytes behind it


def read_status(path: Path, *, attempts: int = 3) -> dict[str, Any] | None:
    """The status in ``path``, without ``seq``/``seq_end``; None if there is none (yet) or it cannot
    be read whole (a write half done is read again, ``attempts`` times in all, 1 ms apart)."""
    for attempt in range(attempts):
        if attempt:
            time.sleep(0.001)
        try:
            status = json.loads(path.read_bytes())
        except (OSError, ValueError):
            continue
        if isinstance(status, dict) and "seq" in status and status.get("seq") == status.pop("seq_end", None):
            status.pop("seq")
            return status
    return None


def share(part: int, whole: int) -> float | None:
    """``part / whole``, None without a whole (no cycle in the interval)."""
    return part / whole if whole > 0 else None


class InPlaceFile:
    """A small file rewritten whole by one ``pwrite`` at offset 0, padded with spaces to the longest
    record so far, so no bytes of an older one remain (JSON allows the trailing spaces)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._size = RECORD_BYTES
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)

    def write(self, data: bytes) -> bool:
        """Replace the content by ``data`` (ending in a newline); False if the write failed (a full disk)."""
        self._size = max(self._size, len(data))  # a longer record once: pad every later one to it
        try:
            os.pwrite(self._fd, data[:-1].ljust(self._size - 1) + b"\n", 0)
        except OSError:
            return False
        return True

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


class StatusFile:
    """Writes ``path`` once a second from a real-time loop; :meth:`due` is the loop's only per-cycle
    cost. A previous run's file is replaced at once by an empty one (no status yet)."""

    def __init__(self, path: Path) -> None:
        self.file = InPlaceFile(path)
        self.path = self.file.path
        self.next_ns = 0  # the first cycle writes one
        self.seq = 0
        self._counts: dict[str, int] = {}

    def due(self, now_ns: int) -> bool:
        """True in the first cycle at or after the next whole second of the host clock ``now_ns`` [ns]."""
        return now_ns >= self.next_ns

    def since(self, name: str, count: int) -> int:
        """How much the cumulative counter ``name`` grew since the previous status (from 0 at the first)."""
        before = self._counts.get(name, 0)
        self._counts[name] = count
        return count - before

    def write(self, now_ns: int, status: dict[str, Any]) -> None:
        """Write this second's ``status`` (plain numbers, lists, strings, None), stamped with
        ``t_clock_s`` [s], the cycle's host-clock time, in place of the previous one."""
        self.seq += 1
        data = json.dumps({"seq": self.seq, **status, "t_clock_s": now_ns * 1e-9, "seq_end": self.seq}).encode()
        self.file.write(data + b"\n")  # a full disk: the launcher shows "—", the run goes on
        self.next_ns = (now_ns // PERIOD_NS + 1) * PERIOD_NS

    def close(self) -> None:
        """Close the file; it keeps the last status."""
        self.file.close()
