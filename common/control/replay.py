"""The slave's recording of its tele-operation and the autonomous replay of it (docs/SHARED_CONTROL.md).

:class:`Recording` keeps q, dq and the interaction torque at every control period while the slave is
tele-operated, and saves them as ``recording.npz``; an earlier run's file is loaded to replay what an
expert did before. :class:`Replay` turns a recording into the tracker's target, one period at a time,
starting where the slave is, so the tracking error is zero at the switch:

* ``approach``: a quintic from the slave's position and velocity to the recording's first sample (its
  position, velocity and acceleration), then the recording;
* ``blend``: the recording plus the offset at the switch, blended out over ``blend_s``;
* ``nearest``: the same from the recording's sample nearest the slave.

The offset blended out is ``Δq σ(t) + Δv t σ(t)`` with σ the quintic profile from 1 to 0
(common.control.trajectory.blend_weight): it meets the slave's position and velocity at the switch and
leaves the recording's after ``blend_s``. A recording ends where the operator handed over, perhaps in
motion: the target then comes to rest along a quintic over ``STOP_S`` and holds there.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from common.control.trajectory import Quintic, blended_offset
from common.errors import ConfigError, EnvironmentFailure, LocalError

RECORDING_FILE = "recording.npz"
RECORDING_PART = "recording.part"  # a real run's current recording, streamed as the log is (robot_node/runner.py)
RECORDING_FIELDS = {"t": (), "t_clock": (), "q": ("n",), "dq": ("n",), "tau_int": ("n",)}  # its columns
STOP_S = 0.5  # [s] a recording that ends in motion comes to rest over this long (a quintic), then holds
_FIRST_ROWS = 4096  # a recording's first capacity; it doubles when full (amortised O(1) per row)


class Recording:
    """Rows of q [rad], dq [rad/s] and tau_int [N·m], each shape (rows, n), one per period ``ts_s`` [s]."""

    def __init__(self, n: int, ts_s: float) -> None:
        self.n = n
        self.ts = ts_s
        self.rows = 0
        self._data = np.empty((3, _FIRST_ROWS, n))  # q, dq, tau_int

    def add(self, q: np.ndarray, dq: np.ndarray, tau_int: np.ndarray) -> None:
        i = self.rows
        if i == self._data.shape[1]:
            grown = np.empty((3, 2 * i, self.n))
            grown[:, :i] = self._data
            self._data = grown
        d = self._data
        d[0, i], d[1, i], d[2, i] = q, dq, tau_int
        self.rows = i + 1

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, dq, tau_int), each shape (rows, n): views, not to be written to (a copy costs a switch's
        cycle milliseconds on a long recording)."""
        d = self._data[:, : self.rows]
        return d[0], d[1], d[2]

    def save(self, path: Path) -> Path:
        """Write the recording to ``path`` (as it is named: an open file, so numpy adds no suffix)."""
        q, dq, tau = self.arrays()
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with open(path, "wb") as f:
                np.savez(f, q=q, dq=dq, tau_int=tau, ts_s=np.float64(self.ts))
        except OSError as exc:
            raise EnvironmentFailure(f"cannot write the recording {path}: {exc.strerror}") from None
        return path

    @classmethod
    def load(cls, path: Path, n: int, ts_s: float) -> "Recording":
        """The recording in ``path`` for a robot of ``n`` joints at period ``ts_s`` [s]: a ``recording.npz``, or
        a real run's streamed ``recording.part`` folder (what a killed slave left; its period is the rows'
        spacing); raises ConfigError in one line when it is not one, is another robot's (n_dof), another
        period's, or empty."""
        try:
            if Path(path).is_dir():
                q, dq, tau, ts = cls._columns(Path(path), ts_s)
            else:
                data = np.load(path, allow_pickle=False)
                if not isinstance(data, np.lib.npyio.NpzFile):
                    raise ValueError("not an .npz archive")
                with data:
                    q, dq, tau, ts = data["q"], data["dq"], data["tau_int"], float(data["ts_s"])
        except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile) as exc:
            raise ConfigError(f"teleop.replay_file '{path}' is not a recording ({type(exc).__name__})") from None
        if q.ndim != 2 or q.shape[1] != n or dq.shape != q.shape or tau.shape != q.shape:
            raise ConfigError(f"teleop.replay_file '{path}' is a recording of a robot with "
                              f"{q.shape[1] if q.ndim == 2 else '?'} joints; this robot has {n}")
        if abs(ts - ts_s) > 1e-12:
            raise ConfigError(f"teleop.replay_file '{path}' was recorded at ts = {ts} s; this run's is {ts_s} s")
        if not len(q):
            raise ConfigError(f"teleop.replay_file '{path}' holds no samples")
        if any(not np.issubdtype(a.dtype, np.floating) or not np.isfinite(a).all() for a in (q, dq, tau)):
            raise ConfigError(f"teleop.replay_file '{path}' holds values that are not finite numbers")
        rec = cls(n, ts_s)
        rec._data = np.stack([q, dq, tau]).astype(float)
        rec.rows = len(q)
        return rec


    @staticmethod
    def _columns(folder: Path, ts_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """(q, dq, tau_int, ts) of a ``recording.part`` folder (its ``log/`` of .npy columns), the rows all
        fields hold; ts from the rows' median spacing of ``t``, ``ts_s`` for a single row."""
        log = folder / "log" if (folder / "log").is_dir() else folder
        cols = {name: np.load(log / f"{name}.npy", allow_pickle=False) for name in ("t", "q", "dq", "tau_int")}
        rows = min(len(a) for a in cols.values())  # a kill between two fields' appends
        t = cols["t"][:rows]
        ts = float(np.median(np.diff(t))) if rows > 1 else ts_s
        if rows > 1 and abs(ts - ts_s) < 0.01 * ts_s:  # the wall clock's jitter: the period it ran at
            ts = ts_s
        return cols["q"][:rows], cols["dq"][:rows], cols["tau_int"][:rows], ts


def _smooth(x: np.ndarray, window: int) -> np.ndarray:
    """A zero-phase moving average of ``window`` samples along axis 0, run forward and backward; the ends are
    padded by odd reflection, which keeps their slope (held edges would bend a moving end). Running sums,
    all joints at once: a few milliseconds for minutes of recording."""
    if window <= 1 or len(x) < 2:
        return x
    pad = window // 2 + 1

    def once(a: np.ndarray) -> np.ndarray:
        c = np.cumsum(np.pad(a, ((pad, pad), (0, 0)), mode="reflect", reflect_type="odd"), axis=0)
        # the centred window of np.convolve's "same": padded rows p - lo + 1 .. p + hi for row p = i + pad
        lo, hi, n = window // 2 + 1, (window - 1) // 2, len(a)
        return (c[pad + hi: pad + hi + n] - c[pad - lo: pad - lo + n]) / window

    return once(once(x)[::-1])[::-1]


class Replay:
    """The target of the autonomous mode, from ``recording``, started at the slave's q0 [rad] and dq0
    [rad/s], shape (n,) each: ``start`` one of approach, blend, nearest (module docstring). ``state`` is
    ``approach``, ``replay`` or ``done``; :meth:`next` gives the next period's target."""

    def __init__(self, recording: Recording, q0: np.ndarray, dq0: np.ndarray, *, start: str, approach_s: float,
                 blend_s: float, smooth_s: float) -> None:
        if not recording.rows:
            raise LocalError("a replay needs a recording with samples")
        ts = recording.ts
        q, _, tau = recording.arrays()
        q = _smooth(q, int(round(smooth_s / ts)))
        dq = np.gradient(q, ts, axis=0) if len(q) > 1 else np.zeros_like(q)
        self.ts = ts
        self.start = start
        self.j0 = 0
        self._approach: Quintic | None = None
        self._approach_steps = 0
        self._offset = (np.zeros_like(q0), np.zeros_like(q0))
        if start == "approach":
            ddq1 = (dq[1] - dq[0]) / ts if len(q) > 1 else np.zeros_like(q0)
            self._approach = Quintic(q0, q[0], approach_s, dq0=dq0, dq1=dq[0], ddq1=ddq1)
            self._approach_steps = int(round(approach_s / ts))
        elif start in ("blend", "nearest"):
            if start == "nearest":
                self.j0 = int(np.argmin(np.linalg.norm(q - q0, axis=1)))
            self._offset = (q0 - q[self.j0], dq0 - dq[self.j0])
        else:
            raise LocalError(f"replay start '{start}' is none of approach, blend, nearest")
        self.blend_s = blend_s
        self.q, self.dq, self.tau = q, dq, tau
        self._stop = Quintic(q[-1], q[-1] + dq[-1] * (STOP_S / 2), STOP_S, dq0=dq[-1])
        self._end = len(q) + int(round(STOP_S / ts))  # the recording's index at which the target is at rest
        self._blend_steps = int(round(blend_s / ts)) if start != "approach" else 0
        self.k = 0  # periods since the start
        self._zero = np.zeros_like(q0)

    @property
    def state(self) -> str:
        if self.k < self._approach_steps:
            return "approach"
        j = self.j0 + self.k - self._approach_steps
        return "replay" if j < self._end or j - self.j0 < self._blend_steps else "done"

    def next(self, *, advance: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(q_ref [rad], dq_ref [rad/s], ddq_ref [rad/s²], the recorded interaction torque [N·m]), each
        shape (n,), for this period; then one period on, unless ``advance`` is False (the target then
        holds where it is, at rest: the replay waits). ``ddq_ref`` is the velocity's change over the
        coming period, ``(dq_ref(k + 1) - dq_ref(k)) / ts``: the torque holds over that period, and
        the acceleration at its start would leave a tracking lag of about ``ts`` times the jerk."""
        k = self.k
        q, dq, tau = self._at(k)
        if not advance:
            return q, self._zero, self._zero, tau
        self.k += 1
        return q, dq, (self._at(k + 1)[1] - dq) / self.ts, tau

    def _at(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_ref, dq_ref, the recorded torque) at ``k`` periods from the start."""
        zero = self._zero
        if k < self._approach_steps:
            q, dq, _ = self._approach.at(k * self.ts)
            return q, dq, zero
        j = self.j0 + k - self._approach_steps
        if j < len(self.q):
            q, dq, tau = self.q[j], self.dq[j], self.tau[j]
        else:  # coming to rest after the recording
            q, dq, _ = self._stop.at((j - len(self.q) + 1) * self.ts)
            tau = zero
        if self.start != "approach":
            off_q, off_dq = blended_offset(*self._offset, (j - self.j0) * self.ts, self.blend_s)
            q, dq = q + off_q, dq + off_dq
        return q, dq, tau
