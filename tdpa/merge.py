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

from common.runlog import load
from common.summary import tracking_summary

CLOUD_FIELDS = ("q_c", "dq_c", "q_rd", "tau_c", "beta", "E2_in", "E2_out", "E2_diss", "S2", "W2",
                "x_ref", "x_c", "drift")


def merged_rows(r: dict[str, np.ndarray], c: dict[str, np.ndarray]) -> dict[str, np.ndarray] | None:
    """The robot's log ``r`` from the cloud's first session cycle on, each row with the cloud's
    ``CLOUD_FIELDS`` of the latest cloud cycle at or before it (log ``c``) and the channel's
    ``E_obs`` [J]; None without a session."""
    started = np.isfinite(c["x_ref"][:, 0]) if len(c["t"]) else np.zeros(0, dtype=bool)
    if not started.any() or not len(r["t"]):
        return None
    c = {k: v[started] for k, v in c.items()}
    idx = np.searchsorted(c["t_clock"], r["t_clock"], side="right") - 1  # latest cloud cycle <= robot's
    ok = idx >= 0
    rows = {k: v[ok] for k, v in r.items()}
    for name in CLOUD_FIELDS:
        rows[name] = c[name][idx[ok]]
    rows["E_obs"] = (rows["E1_in"] - rows["E1_out"] + rows["E1_diss"]
                     + rows["E2_in"] - rows["E2_out"] + rows["E2_diss"])
    return rows


def merged_figures(robot_dir: Path, cloud_dir: Path, *, evaluation_start_s: float,
                   surface_z: float | None) -> dict[str, Any]:
    """The run's tracking and passivity figures (common/summary.py) from the two nodes' folders."""
    rows = merged_rows(load(robot_dir / "log.npz"), load(cloud_dir / "log.npz"))
    if rows is None:
        return {"merged": False, "reason": "no session: the cloud never received a state packet"}
    # the evaluation window counts from the robot's first cycle, as lockstep counts from t = 0
    return {"merged": True, "steps": len(rows["t"]),
            **tracking_summary(rows, evaluation_start_s=evaluation_start_s, surface_z=surface_z)}
