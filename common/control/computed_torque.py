"""The computed-torque tracker: feedback linearisation on the robot's dynamic model, then a PD per joint."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from common.config.fields import doc
from common.control.tracker import Demand, TrackerContext, TrackerPlugin, register
from common.errors import ConfigError


@dataclass(frozen=True)
class ComputedTorqueConfig:
    """The computed-torque tracker's keys (common/control/computed_torque.py)."""

    kp: tuple[float, ...] = field(default=(400.0,), metadata=doc(
        "1/s²", "each > 0, finite; 1 value or one per joint", "The position gain K_p of the error dynamics."))
    kd: tuple[float, ...] = field(default=(40.0,), metadata=doc(
        "1/s", "each > 0, finite; 1 value or one per joint", "The velocity gain K_d of the error dynamics "
        "(critically damped: 2 sqrt(K_p))."))

    def __post_init__(self) -> None:
        for key in ("kp", "kd"):
            values = getattr(self, key)
            if not values or any(not (v > 0 and np.isfinite(v)) for v in values):
                raise ConfigError(f"{key} = {list(values)} must be one or more values > 0 and finite")


class ComputedTorque:
    """``tau = ID(q, dq, ddq_ref + K_d (dq_ref - dq) + K_p (q_ref - q))``, with ID the model's inverse
    dynamics without gravity (the plant adds g): the error obeys ``ë + K_d ė + K_p e = 0`` while the model
    is right. K_p [1/s²], K_d [1/s], shape (n,) each. It tracks positions only: the demand's torques are not
    its business."""

    def __init__(self, cfg: ComputedTorqueConfig, context: TrackerContext) -> None:
        model = context.model
        n = model.n
        for key in ("kp", "kd"):
            if len(getattr(cfg, key)) not in (1, n):
                raise ConfigError(f"teleop.tracker.{key} needs 1 or {n} values, got {len(getattr(cfg, key))}")
        self.model = model
        self.kp = np.broadcast_to(np.asarray(cfg.kp, dtype=float), (n,)).copy()
        self.kd = np.broadcast_to(np.asarray(cfg.kd, dtype=float), (n,)).copy()

    def compute(self, q: np.ndarray, dq: np.ndarray, demand: Demand) -> np.ndarray:
        d = demand
        return self.model.inverse_dynamics(q, dq, d.ddq_ref + self.kd * (d.dq_ref - dq) + self.kp * (d.q_ref - q))

    def reset(self) -> None:
        """Stateless: nothing to reset."""

    def figures(self) -> dict:
        return {}


register(TrackerPlugin("computed_torque", ComputedTorqueConfig, ComputedTorque))
