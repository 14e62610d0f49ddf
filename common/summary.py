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


def _max(a: np.ndarray) -> float:
    return float(np.nanmax(a)) if a.size and not np.all(np.isnan(a)) else 0.0


def _min(a: np.ndarray) -> float:
    return float(np.nanmin(a)) if a.size and not np.all(np.isnan(a)) else 0.0


ON_SURFACE_M = 0.002  # a tool within 2 mm of the surface counts as on it (contact chatters at 1 kHz)


def tracking_summary(arrays: dict[str, np.ndarray], *, evaluation_start_s: float = 0.0,
                     surface_z: float | None = None) -> dict[str, Any]:
    """Error, drift, PC and energy figures of the recorded rows of a log (see module doc).

    surface_z [m]: the tool height at which it touches a surface (a table), if the task has one.
    """
    diff = arrays["x_ref"] - arrays["x_r"]
    err = np.linalg.norm(diff, axis=1)
    window = arrays["t"] >= evaluation_start_s
    in_window = diff[window]
    contact = arrays["f_contact"][window]
    drift = arrays["drift"]
    margin = passivity_margin(arrays["E_obs"], arrays["S1"], arrays["S2"])
    finite = err[np.isfinite(err)]
    return {
        "final_error_m": float(finite[-1]) if finite.size else math.nan,
        "rms_error_m": float(np.sqrt(np.mean(finite**2))) if finite.size else math.nan,
        "final_drift_rad": float(drift[np.isfinite(drift)][-1]) if np.isfinite(drift).any() else 0.0,
        "max_drift_rad": _max(drift),
        "alpha_max": _max(arrays["alpha"]),
        "beta_max": _max(arrays["beta"]),
        "energy_obs_min_J": _min(arrays["E_obs"]),
        "energy_obs_max_J": _max(arrays["E_obs"]),  # the most energy the channel ever held
        "joint_speed_max_rad_s": _max(np.linalg.norm(arrays["dq_r"], axis=1)) if len(err) else 0.0,
        # no NaN or inf in what the robot sensed and applied, nor in the channel's energy
        "finite": bool(all(np.isfinite(arrays[k]).all() for k in ("q_r", "dq_r", "tau_r", "E_obs"))),
        "shortage_J": float(arrays["S1"][-1] + arrays["S2"][-1]) if len(err) else 0.0,
        "passivity_margin_min_J": _min(margin),
        "evaluation_start_s": evaluation_start_s,
        "mse_m2": float(np.mean(np.sum(in_window[:, :2] ** 2, axis=1))) if len(in_window) else math.nan,
        "mse_3d_m2": float(np.mean(np.sum(in_window**2, axis=1))) if len(in_window) else math.nan,
        "contact_force_mean_N": float(np.mean(contact)) if len(contact) else 0.0,
        "contact_force_max_N": _max(contact),
        "contact_fraction": float(np.mean(contact > 0.0)) if len(contact) else 0.0,
        "on_surface_fraction": (float(np.mean(arrays["x_r"][window, 2] - surface_z < ON_SURFACE_M))
                                if surface_z is not None and window.any() else None),
        "passivity_ok": bool(np.all(margin >= -PASSIVITY_TOL_J)) if len(err) else True,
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


def write_summary(path: Path, summary: dict[str, Any]) -> Path:
    path.write_text(json.dumps(_clean(summary), indent=2) + "\n", encoding="utf-8")
    return path
