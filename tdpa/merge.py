"""A real run's figures from the robot's and the cloud's logs, on the lockstep definitions.

Both nodes stamp each cycle with the host's monotonic clock (``t_clock``), the same for every process
on one machine. Cloud values are taken at the robot's instants, as the latest cloud cycle at or
before it: the cumulative energies are then at least what the robot had received, so the merged
``E_obs >= -(S1 + S2)`` check is the lockstep one. Across two machines the clocks differ; there the
nodes' own summaries (each port's ``W >= 0``) still prove passivity, but tracking needs synced clocks.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from common.runtime.records import TELEOP_MARKER, CloudRecord, MasterRecord
from common.runtime.runlog import READ_CHUNK_ROWS, load, read_rows
from common.runtime.summary import TrackingStats


@dataclass(frozen=True)
class Topology:
    """What the robot's peer adds to its rows: the fields its node owns, and the prefixes of the two ports'
    energies (robot's, peer's) whose sum is ``E_obs``."""

    fields: tuple[str, ...]
    ports: tuple[str, str]


CLOUD = Topology(CloudRecord._fields, ("E1", "E2"))
TELEOP = Topology(MasterRecord._fields, ("Es", "Em"))  # the slave station and the operator (docs/SHARED_CONTROL.md)


def merged_rows(r: dict[str, np.ndarray], c: dict[str, np.ndarray], clock: np.ndarray, *, start: int = 0,
                stop: int | None = None, step: int = 1, topology: Topology = CLOUD) -> dict[str, np.ndarray]:
    """Rows ``start:stop`` of the robot's log ``r`` (of them, those whose index is a multiple of
    ``step``), each with the fields the peer owns (the cloud's
    :class:`~common.runtime.records.CloudRecord`, or the operator's MasterRecord) of the latest peer cycle at
    or before it (log ``c``, whose ``t_clock`` is ``clock``) and the channel's ``E_obs`` [J]; rows before the
    peer's first cycle are left out. Only those rows, and the peer rows they need, are read
    (common.runtime.runlog.read_rows)."""
    rows = read_rows(r, start, len(r["t"]) if stop is None else stop)
    if step > 1:
        rows = {k: v[(-start) % step::step] for k, v in rows.items()}
    idx = np.searchsorted(clock, rows["t_clock"], side="right") - 1  # latest cloud cycle <= robot's
    ok = idx >= 0
    rows = {k: v[ok] for k, v in rows.items()}
    idx = idx[ok]
    lo = int(idx[0]) if len(idx) else 0  # the robot's clock only grows: the cloud rows needed are one span
    peer = read_rows(c, lo, int(idx[-1]) + 1 if len(idx) else lo, names=topology.fields)
    for name in topology.fields:
        rows[name] = peer[name][idx - lo]
    rows["E_obs"] = sum(rows[f"{p}_in"] - rows[f"{p}_out"] + rows[f"{p}_diss"] for p in topology.ports)
    return rows


def _session(r: dict[str, np.ndarray], c: dict[str, np.ndarray], topology: Topology) -> np.ndarray | None:
    """The peer's clock [s], or None without a session (the peer logs from its session's first cycle on;
    a cloud's reference is NaN before it)."""
    if not len(c["t"]) or not len(r["t"]):
        return None
    if topology is CLOUD and not np.isfinite(read_rows(c, 0, 1, names=("x_ref",))["x_ref"][0, 0]):
        return None
    return read_rows(c, 0, len(c["t"]), names=("t_clock",))["t_clock"]


def merged_chunks(robot_dir: Path, cloud_dir: Path, *, step: int = 1):
    """The merged rows of a real run (:func:`merged_rows`; every ``step``-th robot row), a chunk of
    the robot's rows at a time; nothing without a session. ``cloud_dir``: the peer's folder (a cloud's or,
    in tele-operation, an operator's)."""
    r, c = load(robot_dir), load(cloud_dir)
    topology = TELEOP if TELEOP_MARKER in c else CLOUD
    clock = _session(r, c, topology)
    if clock is None:
        return
    for start in range(0, len(r["t"]), READ_CHUNK_ROWS):
        yield merged_rows(r, c, clock, start=start, stop=start + READ_CHUNK_ROWS, step=step, topology=topology)


def merged_sample(robot_dir: Path, cloud_dir: Path, max_rows: int) -> dict[str, np.ndarray] | None:
    """Every n-th merged row, at most ``max_rows`` of them (a figure of a long run), read a chunk at a
    time; None without a session."""
    step = max(1, -(-len(load(robot_dir)["t"]) // max_rows))
    parts = [p for p in merged_chunks(robot_dir, cloud_dir, step=step) if len(p["t"])]
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]} if parts else None


def merged_figures(robot_dir: Path, cloud_dir: Path, *, evaluation_start_s: float,
                   surface_z: float | None) -> dict[str, Any]:
    """The run's tracking and passivity figures (common/runtime/summary.py) from the two nodes'
    folders, merged a chunk of rows at a time: a run of any length in bounded memory."""
    # the evaluation window counts from the robot's first cycle, as lockstep counts from t = 0
    stats = TrackingStats(evaluation_start_s=evaluation_start_s, surface_z=surface_z)
    steps = 0
    for rows in merged_chunks(robot_dir, cloud_dir):
        stats.add(rows)
        steps += len(rows["t"])
    if not steps:
        return {"merged": False, "reason": "no session: the cloud never received a state packet"}
    return {"merged": True, "steps": steps, **stats.result()}


def merged_teleop_figures(robot_dir: Path, operator_dir: Path, ts_s: float) -> dict[str, Any]:
    """A tele-operation run's figures (tdpa/teleop_report.py) from the slave's and the operator's folders,
    merged a chunk of rows at a time, with the mode switches of both nodes' summaries on the robot's time."""
    from tdpa.teleop_report import real_run_modes, teleop_figures

    r, o = load(robot_dir), load(operator_dir)
    if _session(r, o, TELEOP) is None:
        return {"merged": False, "reason": "no session: the operator never received a slave packet"}
    modes = real_run_modes(json.loads((robot_dir / "summary.json").read_text(encoding="utf-8")),
                           json.loads((operator_dir / "summary.json").read_text(encoding="utf-8")), r, o)
    steps = [0]

    def counted():
        for rows in merged_chunks(robot_dir, operator_dir):
            steps[0] += len(rows["t"])
            yield rows

    figures = teleop_figures(counted(), modes, ts_s)
    return {"merged": True, "steps": steps[0], **figures}
