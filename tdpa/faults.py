"""Fault hooks of the lockstep simulation: a scenario's ``[[faults]]`` on its step grid.

What a fault does to a process or a link (common/config/faults.py, ``FaultSection``) happens here on virtual
time, so every session and safety rule runs deterministically, without a socket or a wall clock:

* a **node** is running, **frozen** (no steps; its socket queues what arrives) or **dead** (no
  steps; what arrives is lost, as at a closed port). A kill with a restart starts a new process,
  with a new session id, at the restart step;
* a **link** wraps a :class:`~netem.channel.VirtualChannel`: a blackout loses what is sent or due
  meanwhile, a burst holds what is due and then delivers it at once, a replay delivers again copies
  of what was delivered over the last ``duration_ms``.

A fault's time is rounded to the step grid: it acts from step ``round(at_s / ts)`` for
``round(duration_ms / ts)`` steps.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math

from common.config.faults import FaultSection
from netem.channel import VirtualChannel

RUNNING, FROZEN, DEAD = "running", "frozen", "dead"


@dataclass(frozen=True)
class _Window:
    """Steps [start, end) of one fault; ``end`` may be inf."""

    start: int
    end: float

    def holds(self, k: int) -> bool:
        return self.start <= k < self.end


def _window(f: FaultSection, ts_s: float) -> _Window:
    """The steps ``f`` acts on: a kill until its restart (none: to the end), the others for duration_ms."""
    length_ms = (f.restart_after_ms if f.restart_after_ms >= 0 else math.inf) if f.kind == "kill" else f.duration_ms
    start = int(round(f.at_s / ts_s))
    n = length_ms * 1e-3 / ts_s
    return _Window(start, start + int(round(n)) if math.isfinite(n) else math.inf)


class FaultyLink:
    """A virtual channel with the blackouts, bursts and replays of one direction (``up`` or ``down``).

    The same ``send(now_ns, data)`` / ``receive(now_ns)`` as the channel. Counters: ``blackout_lost``
    (sent or due during a blackout), ``held`` (delivered late by a burst), ``replayed`` (copies
    delivered again).
    """

    def __init__(self, channel: VirtualChannel, faults: list[FaultSection], ts_s: float) -> None:
        self.channel = channel
        self.ts_ns = int(round(ts_s * 1e9))
        self.blackouts = [_window(f, ts_s) for f in faults if f.kind == "blackout"]
        self.bursts = [_window(f, ts_s) for f in faults if f.kind == "burst"]
        self.replays = [_window(f, ts_s) for f in faults if f.kind == "replay"]
        # a replay needs what was delivered over its look-back: keep that much history, no more
        self.history_steps = max((int(w.end) - w.start for w in self.replays), default=0)
        self._delivered: deque[tuple[int, bytes]] = deque()
        self.blackout_lost = self.held = self.replayed = 0

    def _step(self, now_ns: int) -> int:
        return now_ns // self.ts_ns

    def send(self, now_ns: int, data: bytes) -> None:
        k = self._step(now_ns)
        if any(w.holds(k) for w in self.blackouts):
            self.blackout_lost += 1
            return
        self.channel.send(now_ns, data)

    def receive(self, now_ns: int) -> list[bytes]:
        k = self._step(now_ns)
        if any(w.holds(k) for w in self.bursts):
            return []  # due packets stay queued in the channel until the burst ends
        out = self.channel.receive(now_ns)
        if any(w.end == k for w in self.bursts):
            self.held += len(out)
        if out and any(w.holds(k) for w in self.blackouts):
            self.blackout_lost += len(out)
            out = []
        if self.history_steps:
            hist = self._delivered
            for w in self.replays:
                if w.start == k:  # copies of what arrived in the look-back window, in their order
                    copies = [data for t, data in hist if t >= k - (w.end - w.start)]
                    self.replayed += len(copies)
                    out = copies + out
            hist.extend((k, data) for data in out)
            while hist and hist[0][0] < k - self.history_steps:
                hist.popleft()
        return out

    def figures(self) -> dict[str, int]:
        return {"blackout_lost": self.blackout_lost, "burst_held": self.held, "replayed_copies": self.replayed}


class NodeFaults:
    """The kills and freezes of one node: its state at each step, and the steps where it restarts."""

    def __init__(self, node: str, faults: list[FaultSection], ts_s: float) -> None:
        mine = [f for f in faults if f.node == node]
        self.freezes = [_window(f, ts_s) for f in mine if f.kind == "freeze"]
        self.deaths = [_window(f, ts_s) for f in mine if f.kind == "kill"]

    def state(self, k: int) -> str:
        if any(w.holds(k) for w in self.deaths):
            return DEAD
        if any(w.holds(k) for w in self.freezes):
            return FROZEN
        return RUNNING

    def killed_at(self, k: int) -> bool:
        return any(w.start == k for w in self.deaths)

    def restarts_at(self, k: int) -> bool:
        return any(w.end == k for w in self.deaths) and self.state(k) != DEAD


class FaultPlan:
    """All of a scenario's faults: one :class:`NodeFaults` per node, one :class:`FaultyLink` per link."""

    def __init__(self, faults: tuple[FaultSection, ...], ts_s: float, up: VirtualChannel,
                 down: VirtualChannel) -> None:
        def on(link: str) -> list[FaultSection]:
            return [f for f in faults if f.link in (link, "both")]

        self.up = FaultyLink(up, on("up"), ts_s)
        self.down = FaultyLink(down, on("down"), ts_s)
        self.robot = NodeFaults("robot", list(faults), ts_s)
        self.cloud = NodeFaults("cloud", list(faults), ts_s)
        self.faults = faults
        self.ts_s = ts_s

    def applied(self) -> list[dict]:
        """Each fault with the steps it acted on, for the summary."""
        out = []
        for f in self.faults:
            w = _window(f, self.ts_s)
            out.append({"kind": f.kind, **({"node": f.node} if f.node else {"link": f.link}),
                        "start_step": w.start, "end_step": w.end if math.isfinite(w.end) else None})
        return out
