"""The [[faults]] tables: the faults of a lockstep simulation (tdpa/faults.py carries them out)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from common.errors import ConfigError
from common.config.fields import choice, doc, one_of, positive

FAULT_KINDS: tuple[str, ...] = ("kill", "freeze", "blackout", "burst", "replay")
FAULT_NODES: tuple[str, ...] = ("robot", "cloud")
FAULT_LINKS: tuple[str, ...] = ("up", "down", "both")


@dataclass(frozen=True)
class FaultSection:
    """One fault of the lockstep simulation (``[[faults]]``; tdpa/faults.py), from at_s [s] of virtual time:

    * kill: ``node`` dies (its process ends, its socket closes); restart_after_ms [ms] >= 0 starts it
      again after that long as a new process, with a new session id; < 0: never. A killed robot's arm
      is held by its brakes (the plant stands still) until the new robot process takes over.
    * freeze: ``node`` takes no step for duration_ms [ms]; what arrives for it queues in its socket and
      is read at once when it resumes. A frozen robot's motors hold the last torque.
    * blackout: ``link`` ("up": robot -> cloud, "down", "both") carries nothing for duration_ms [ms]
      (inf: to the end): what it would send or deliver meanwhile is lost.
    * burst: ``link`` holds what it would deliver for duration_ms [ms], then delivers all of it at once.
    * replay: at at_s, copies of what ``link`` delivered in the last duration_ms [ms] arrive again.
    """

    kind: str = field(default="", metadata=doc("—", one_of(FAULT_KINDS), "What the fault does (above); required."))
    at_s: float = field(default=0.0, metadata=doc("s", ">= 0, finite", "The virtual time it starts at."))
    node: str = field(default="", metadata=doc(
        "—", f'{one_of(FAULT_NODES)} for kill and freeze; "" for the others', "The node it hits."))
    link: str = field(default="", metadata=doc(
        "—", f'{one_of(FAULT_LINKS)} for the others; "" for kill and freeze',
        '"up": robot -> cloud, "down": cloud -> robot, or "both".'))
    duration_ms: float = field(default=0.0, metadata=doc(
        "ms", "kill: 0; the others: > 0 and finite (blackout: inf = to the end)",
        "How long a freeze, blackout or burst lasts; for replay, how far back it copies."))
    restart_after_ms: float = field(default=-1.0, metadata=doc(
        "ms", "kill: finite (< 0: never); the others: -1", "Kill only: the node starts again this long after, "
        "as a new process with a new session id."))

    def __post_init__(self) -> None:
        choice(self.kind, FAULT_KINDS, "kind")
        positive(self.at_s, "at_s", allow_zero=True)
        if self.kind in ("kill", "freeze"):
            choice(self.node, FAULT_NODES, "node")
            if self.link:
                raise ConfigError(f"link = '{self.link}': a {self.kind} fault names a node, not a link")
        else:
            choice(self.link, FAULT_LINKS, "link")
            if self.node:
                raise ConfigError(f"node = '{self.node}': a {self.kind} fault names a link, not a node")
        if self.kind == "kill":
            if self.duration_ms:
                raise ConfigError("duration_ms: a kill fault lasts until restart_after_ms (< 0: never)")
            if not np.isfinite(self.restart_after_ms):
                raise ConfigError(f"restart_after_ms = {self.restart_after_ms} must be finite (< 0: never)")
        else:
            if self.restart_after_ms != -1.0:
                raise ConfigError(f"restart_after_ms: only a kill fault restarts a node, not a {self.kind}")
            if not self.duration_ms > 0 or (self.kind != "blackout" and not np.isfinite(self.duration_ms)):
                raise ConfigError(f"duration_ms = {self.duration_ms} must be > 0 and finite"
                                  + (" (inf: to the end)" if self.kind == "blackout" else ""))
