"""The run log: every step's signals in preallocated arrays, saved as ``log.npz``.

Open it with ``np.load("log.npz")`` (one array per field, first axis = step) or with pandas via
:func:`to_dataframe`. Shapes: ``n`` = joints, vectors of positions are world-frame (3,).

The real-time nodes also stream the log while they run (:class:`LogStream`): new rows are appended
to ``log.part`` every ``flush_every`` rows, so a crash or ``kill -9`` loses at most that many. A clean
end writes ``log.npz`` and removes ``log.part``; :func:`load` reads either.

``log.part`` format: one JSON header line (``format``, ``n_dof``, ``fields`` with their shapes), then
chunks of ``u64 rows`` followed by each block of that many rows, float64 little-endian: the scalars
as one (rows, len(SCALARS)) block, then every vector field in the header's order. A chunk cut short
by a kill is ignored. A corrupt or foreign file raises :class:`~common.errors.ConfigError` naming it.
"""

from __future__ import annotations

import json
import os
import zipfile
import zlib
from pathlib import Path

import numpy as np

from common.errors import ConfigError, LocalError

# field -> per-step shape ("n" = joints). Units in the comments.
FIELDS: dict[str, tuple[int | str, ...]] = {
    "t": (),  # [s] simulation / node time
    "t_clock": (),  # [s] the host's monotonic clock (real runs; = t in lockstep), to merge node logs
    "q_r": ("n",), "dq_r": ("n",),  # robot [rad], [rad/s]
    "q_c": ("n",), "dq_c": ("n",),  # cloud virtual robot [rad], [rad/s]
    "q_rd": ("n",),  # robot position as last received by the cloud [rad]
    "tau_c": ("n",),  # torque computed by the cloud at this step [N·m]
    "tau_d": ("n",),  # torque as received by the robot (hold-last) [N·m]
    "tau_r": ("n",),  # torque after the robot PC, without gravity [N·m]
    "alpha": (), "beta": (),  # PC coefficients
    "E1_in": (), "E1_out": (), "E1_diss": (), "S1": (), "W1": (),  # robot port [J]
    "E2_in": (), "E2_out": (), "E2_diss": (), "S2": (), "W2": (),  # cloud port [J]
    "E_obs": (),  # observed channel energy, eq. 9 [J]
    "x_ref": (3,), "x_r": (3,), "x_c": (3,),  # reference, real and cloud tool position [m]
    "drift": (),  # |q_c - q_rd| [rad]
    "f_contact": (),  # normal contact force on the tool [N]
}


SCALARS: tuple[str, ...] = tuple(name for name, shape in FIELDS.items() if shape == ())


class RunLog:
    """Preallocated per-step arrays; ``save`` keeps the first ``steps`` rows.

    Write a vector with ``log.arrays[name][k] = value`` and all scalars of a step at once with
    ``log.scalars[k] = (...)`` in the order of :data:`SCALARS` (one store instead of fifteen: the
    lockstep loop is hot). ``log.arrays`` holds every field, scalars as views of ``log.scalars``.
    """

    def __init__(self, capacity: int, n_dof: int) -> None:
        self.capacity = capacity
        self.n_dof = n_dof
        self.scalars = np.full((capacity, len(SCALARS)), np.nan)
        self.arrays: dict[str, np.ndarray] = {}
        for name, shape in FIELDS.items():
            if shape == ():
                self.arrays[name] = self.scalars[:, SCALARS.index(name)]
            else:
                self.arrays[name] = np.full((capacity, *(n_dof if d == "n" else d for d in shape)), np.nan)
        self.steps = 0

    def save(self, path: Path) -> Path:
        """Write ``path`` (npz) with the recorded rows."""
        np.savez_compressed(path, **{k: v[: self.steps] for k, v in self.arrays.items()})
        return path


PART_FORMAT = "tdpa-runlog-1"
FLUSH_EVERY_ROWS = 100  # rows per chunk of log.part: what a kill -9 may lose at most


class LogStream:
    """Appends ``log``'s new rows to ``path`` (``log.part``); call :meth:`due` every step.

    One ``writev`` system call per chunk, from the loop's slack after the cycle's work: the rows are
    in the kernel's page cache once it returns, which is what survives a killed process.
    """

    def __init__(self, log: RunLog, path: Path, *, flush_every: int = FLUSH_EVERY_ROWS) -> None:
        if flush_every < 1:
            raise LocalError(f"flush_every must be >= 1 rows, got {flush_every}")
        self.log = log
        self.path = Path(path)
        self.flush_every = flush_every
        self.written = 0
        self._vectors = [name for name, shape in FIELDS.items() if shape != ()]
        header = {"format": PART_FORMAT, "n_dof": log.n_dof,
                  "fields": {name: [log.n_dof if d == "n" else d for d in shape] for name, shape in FIELDS.items()}}
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.write(self._fd, (json.dumps(header) + "\n").encode())

    def due(self) -> None:
        """Flush if ``flush_every`` rows are waiting."""
        if self.log.steps - self.written >= self.flush_every:
            self.flush()

    def flush(self) -> None:
        a, b = self.written, min(self.log.steps, self.log.capacity)
        if b <= a or self._fd < 0:
            return
        blocks = [np.uint64(b - a).tobytes(), self.log.scalars[a:b]]
        blocks += [self.log.arrays[name][a:b] for name in self._vectors]
        views = [memoryview(x).cast("B") for x in blocks]
        done = os.writev(self._fd, views)
        rest = b"".join(views)[done:] if done < sum(v.nbytes for v in views) else b""
        while rest:  # a short write (a signal, a full disk): the rest in order, or an OSError
            rest = rest[os.write(self._fd, rest):]
        self.written = b

    def close(self, *, remove: bool) -> None:
        """Flush and close; ``remove`` deletes the file (the complete ``log.npz`` is written)."""
        if self._fd >= 0:
            self.flush()
            os.close(self._fd)
            self._fd = -1
        if remove:
            self.path.unlink(missing_ok=True)


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the run log: {exc.strerror}") from None


def _check_fields(path: Path, arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``arrays`` if they hold every field of :data:`FIELDS`, else a ConfigError naming ``path``."""
    missing = [name for name in FIELDS if name not in arrays]
    if missing:
        raise ConfigError(f"{path}: not a tdpa run log (no {', '.join(missing[:3])}"
                          f"{', ...' if len(missing) > 3 else ''})")
    return arrays


def load_part(path: str | Path) -> dict[str, np.ndarray]:
    """Read a ``log.part`` (a streamed log, e.g. of a killed node) into a dict of arrays."""
    path = Path(path)
    raw = _read_bytes(path)
    not_ours = ConfigError(f"{path}: not a {PART_FORMAT} file (a node's streamed log.part)")
    try:
        end = raw.index(b"\n")
        header = json.loads(raw[:end])
    except ValueError:  # no header line, or not JSON (UnicodeDecodeError is a ValueError too)
        raise not_ours from None
    if not isinstance(header, dict) or header.get("format") != PART_FORMAT:
        raise not_ours
    try:
        shapes = {str(name): tuple(int(d) for d in shape) for name, shape in header["fields"].items()}
    except (KeyError, TypeError, ValueError, AttributeError):
        raise not_ours from None
    if any(d < 1 for shape in shapes.values() for d in shape):
        raise not_ours
    scalars = [n for n, sh in shapes.items() if sh == ()]
    vectors = [n for n, sh in shapes.items() if sh != ()]
    row_floats = len(scalars) + sum(int(np.prod(shapes[n])) for n in vectors)
    chunks: dict[str, list[np.ndarray]] = {n: [] for n in shapes}
    pos = end + 1
    while pos + 8 <= len(raw):
        rows = int(np.frombuffer(raw, dtype="<u8", count=1, offset=pos)[0])
        size = rows * row_floats * 8
        if pos + 8 + size > len(raw):
            break  # the last chunk was cut short
        flat = np.frombuffer(raw, dtype="<f8", count=rows * row_floats, offset=pos + 8)
        block = flat[: rows * len(scalars)].reshape(rows, len(scalars))
        for i, n in enumerate(scalars):
            chunks[n].append(block[:, i])
        at = rows * len(scalars)
        for n in vectors:
            k = rows * int(np.prod(shapes[n]))
            chunks[n].append(flat[at:at + k].reshape(rows, *shapes[n]))
            at += k
        pos += 8 + size
    arrays = {n: np.concatenate(c) if c else np.zeros((0, *shapes[n])) for n, c in chunks.items()}
    return _check_fields(path, arrays)


def load(path: str | Path) -> dict[str, np.ndarray]:
    """Read a run's log into a dict of arrays: a ``log.npz``, a ``log.part``, or a run folder (its
    ``log.npz``, else the ``log.part`` a killed node left). A file that is missing, corrupt or not a
    tdpa run log (one without every field of :data:`FIELDS`) raises ConfigError naming it."""
    path = Path(path)
    if path.is_dir() or (path.suffix == ".npz" and not path.exists()):
        folder = path if path.is_dir() else path.parent
        path = folder / "log.npz" if (folder / "log.npz").exists() else folder / "log.part"
        if not path.exists():
            raise ConfigError(f"{folder}: no log.npz or log.part")
    if path.suffix == ".part":
        return load_part(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such file")
    if not zipfile.is_zipfile(path):  # np.load would also take a .npy or a pickle
        raise ConfigError(f"{path}: not a log.npz (not a numpy .npz archive)")
    try:
        with np.load(path) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error):  # a torn or altered archive
        raise ConfigError(f"{path}: a corrupt log.npz") from None
    return _check_fields(path, arrays)


def to_dataframe(path: str | Path):  # -> pandas.DataFrame; pandas is optional
    """One column per scalar, ``q_r_0``… for vectors. Needs pandas installed."""
    import pandas as pd

    cols: dict[str, np.ndarray] = {}
    for name, arr in load(path).items():
        if arr.ndim == 1:
            cols[name] = arr
        else:
            for i in range(arr.shape[1]):
                cols[f"{name}_{i}"] = arr[:, i]
    return pd.DataFrame(cols)
