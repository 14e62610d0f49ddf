"""Run summaries computed from a run log, on one set of definitions for lockstep and real runs.

Tracking error is the distance of the *real* robot's tool from the reference at the same instant,
``|x_ref - x_r|`` [m]; drift is ``|q_c - q_rd|`` [rad], the cloud's virtual robot against the robot
position it received. The MSE figures cover the evaluation window, ``t >= evaluation_start_s``:
``mse_m2`` in the horizontal (table) plane, x and y only, since a reference commanded into a table
is no error along z; ``mse_3d_m2`` in all three axes.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

PASSIVITY_TOL_J = 1e-9  # floating-point tolerance of the passivity check [J]


def passivity_margin(e_obs: np.ndarray, s1: np.ndarray, s2: np.ndarray) -> np.ndarray:
    """``E_obs + S1 + S2`` per step [J]; the invariant says it is never below zero (docs/ARCHITECTURE.md, "The invariant")."""
    return e_obs + s1 + s2


def _any(a: np.ndarray) -> bool:
    """``a`` holds a value that is not NaN."""
    return bool(a.size) and not np.all(np.isnan(a))


ON_SURFACE_M = 0.002  # a tool within 2 mm of the surface counts as on it (contact chatters at 1 kHz)


_EXTREMES = ("max_drift_rad", "alpha_max", "beta_max", "energy_obs_max_J", "joint_speed_max_rad_s",
             "contact_force_max_N", "energy_obs_min_J", "passivity_margin_min_J")


class TrackingStats:
    """Error, drift, PC and energy figures of a log's recorded rows (see module doc), read in chunks of
    rows in constant memory: ``add`` each chunk in order, then ``result``. Over one chunk the figures
    are those the single-pass summary of earlier versions gave, to the bit. surface_z [m]: the tool
    height at which it touches a surface (a table), if the task has one."""

    def __init__(self, *, evaluation_start_s: float = 0.0, surface_z: float | None = None) -> None:
        self.evaluation_start_s = evaluation_start_s
        self.surface_z = surface_z
        self.rows = 0
        self.final_error = self.final_drift = math.nan
        self.err2_sum = 0.0
        self.err_count = 0
        self.extremes: dict[str, float] = {}  # the running max or min of each figure that had a value
        self.finite = True
        self.shortage = 0.0
        self.window = 0  # rows in the evaluation window
        self.mse_sum = self.mse_3d_sum = self.contact_sum = 0.0
        self.in_contact = self.on_surface = 0
        self.passive = True

    def add(self, arrays: dict[str, np.ndarray]) -> None:
        """The next rows of the log (every field, first axis the row)."""
        n = len(arrays["t"])
        if not n:
            return
        self.rows += n
        diff = arrays["x_ref"] - arrays["x_r"]
        err = np.linalg.norm(diff, axis=1)
        window = arrays["t"] >= self.evaluation_start_s
        in_window = diff[window]
        contact = arrays["f_contact"][window]
        drift = arrays["drift"]
        margin = passivity_margin(arrays["E_obs"], arrays["S1"], arrays["S2"])
        finite = err[np.isfinite(err)]
        if finite.size:
            self.final_error = float(finite[-1])
            self.err2_sum += float(np.sum(finite**2))
            self.err_count += finite.size
        if np.isfinite(drift).any():
            self.final_drift = float(drift[np.isfinite(drift)][-1])
        for key, values in (("max_drift_rad", drift), ("alpha_max", arrays["alpha"]), ("beta_max", arrays["beta"]),
                            ("energy_obs_max_J", arrays["E_obs"]),
                            ("joint_speed_max_rad_s", np.linalg.norm(arrays["dq_r"], axis=1)),
                            ("contact_force_max_N", contact)):
            if _any(values):
                self.extremes[key] = max(self.extremes.get(key, -math.inf), float(np.nanmax(values)))
        for key, values in (("energy_obs_min_J", arrays["E_obs"]), ("passivity_margin_min_J", margin)):
            if _any(values):
                self.extremes[key] = min(self.extremes.get(key, math.inf), float(np.nanmin(values)))
        # no NaN or inf in what the robot sensed and applied, nor in the channel's energy
        self.finite &= bool(all(np.isfinite(arrays[k]).all() for k in ("q_r", "dq_r", "tau_r", "E_obs")))
        self.shortage = float(arrays["S1"][-1] + arrays["S2"][-1])
        if len(in_window):
            self.window += len(in_window)
            self.mse_sum += float(np.sum(np.sum(in_window[:, :2] ** 2, axis=1)))
            self.mse_3d_sum += float(np.sum(np.sum(in_window**2, axis=1)))
            self.contact_sum += float(np.sum(contact))
            self.in_contact += int(np.count_nonzero(contact > 0.0))
            if self.surface_z is not None:
                self.on_surface += int(np.count_nonzero(arrays["x_r"][window, 2] - self.surface_z < ON_SURFACE_M))
        self.passive &= bool(np.all(margin >= -PASSIVITY_TOL_J))

    def result(self) -> dict[str, Any]:
        rows, w = self.rows, self.window
        ext = {k: self.extremes.get(k, 0.0) for k in _EXTREMES}  # 0 where no row had a value
        return {
            "final_error_m": self.final_error,
            "rms_error_m": math.sqrt(self.err2_sum / self.err_count) if self.err_count else math.nan,
            "final_drift_rad": self.final_drift if math.isfinite(self.final_drift) else 0.0,
            "max_drift_rad": ext["max_drift_rad"],
            "alpha_max": ext["alpha_max"],
            "beta_max": ext["beta_max"],
            "energy_obs_min_J": ext["energy_obs_min_J"],
            "energy_obs_max_J": ext["energy_obs_max_J"],  # the most energy the channel ever held
            "joint_speed_max_rad_s": ext["joint_speed_max_rad_s"],
            "finite": self.finite,
            "shortage_J": self.shortage,
            "passivity_margin_min_J": ext["passivity_margin_min_J"],
            "evaluation_start_s": self.evaluation_start_s,
            "mse_m2": self.mse_sum / w if w else math.nan,
            "mse_3d_m2": self.mse_3d_sum / w if w else math.nan,
            "contact_force_mean_N": self.contact_sum / w if w else 0.0,
            "contact_force_max_N": ext["contact_force_max_N"],
            "contact_fraction": self.in_contact / w if w else 0.0,
            "on_surface_fraction": self.on_surface / w if self.surface_z is not None and w else None,
            "passivity_ok": self.passive if rows else True,
        }


def _clean(value: Any) -> Any:
    """JSON-safe: NaN/inf become null, numpy scalars plain numbers."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def summary_json(summary: dict[str, Any]) -> bytes:
    """A summary as the JSON text of ``summary.json``."""
    return (json.dumps(_clean(summary), indent=2) + "\n").encode()


def write_summary(path: Path, summary: dict[str, Any]) -> Path:
    path.write_bytes(summary_json(summary))
    return path
