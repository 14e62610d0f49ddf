"""A real run's figures from the robot's and the cloud's logs, on the lockstep definitions.

Both nodes stamp each cycle with the host's monotonic clock (``t_clock``), the same for every process
on one machine. Cloud values are taken at the robot's instants, as the latest cloud cycle at or
before it: the cumulative energies are then at least what the robot had received, so the merged
``E_obs >= -(S1 + S2)`` check is the lockstep one. Across two machines the clocks differ; there the
nodes' own summaries (each port's ``W >= 0``) still prove passivity, but tracking needs synced clocks.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from common.runtime.records import CloudRecord
from common.runtime.runlog import READ_CHUNK_ROWS, load
from common.runtime.summary import TrackingStats


def merged_rows(r: dict[str, np.ndarray], c: dict[str, np.ndarray], *, start: int = 0, stop: int | None = None,
                step: int = 1) -> dict[str, np.ndarray] | None:
    """Rows ``start:stop:step`` of the robot's log ``r`` from the cloud's first session cycle on, each
    row with the fields the cloud owns (its :class:`~common.runtime.records.CloudRecord`) of the latest cloud
    cycle at or before it (log ``c``) and the channel's ``E_obs`` [J]; None without a session. Only
    those rows are read when the logs are memory-mapped (``c``'s clock is read whole)."""
    if not len(c["t"]) or not np.isfinite(c["x_ref"][0, 0]) or not len(r["t"]):
        return None  # a cloud logs from its session's first cycle on
    rows = {k: np.asarray(v[start:stop:step]) for k, v in r.items()}
    idx = np.searchsorted(c["t_clock"], rows["t_clock"], side="right") - 1  # latest cloud cycle <= robot's
    ok = idx >= 0
    rows = {k: v[ok] for k, v in rows.items()}
    idx = idx[ok]
    for name in CloudRecord._fields:
        rows[name] = np.asarray(c[name][idx]) if len(idx) else np.zeros((0, *c[name].shape[1:]))
    rows["E_obs"] = (rows["E1_in"] - rows["E1_out"] + rows["E1_diss"]
                     + rows["E2_in"] - rows["E2_out"] + rows["E2_diss"])
    return rows


def merged_figures(robot_dir: Path, cloud_dir: Path, *, evaluation_start_s: float,
                   surface_z: float | None) -> dict[str, Any]:
    """The run's tracking and passivity figures (common/runtime/summary.py) from the two nodes' folders, merged
    a chunk of rows at a time: a run of any length in bounded memory."""
    r, c = load(robot_dir), load(cloud_dir)
    # the evaluation window counts from the robot's first cycle, as lockstep counts from t = 0
    stats = TrackingStats(evaluation_start_s=evaluation_start_s, surface_z=surface_z)
    steps = 0
    for start in range(0, len(r["t"]), READ_CHUNK_ROWS):
        rows = merged_rows(r, c, start=start, stop=start + READ_CHUNK_ROWS)
        if rows is None:
            return {"merged": False, "reason": "no session: the cloud never received a state packet"}
        stats.add(rows)
        steps += len(rows["t"])
    if not steps:
        return {"merged": False, "reason": "no session: the cloud never received a state packet"}
    return {"merged": True, "steps": steps, **stats.result()}
