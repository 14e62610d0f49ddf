"""Joint-space trackers as plugins: the slave station's local control law (tele-operation, issue 14), which
drives the real robot to a joint target, the proxy in tele-operation or the replay in autonomous mode.

A tracker is one class, one config dataclass and one :func:`register`, as a cloud controller is
(common/control/controller.py); ``teleop.tracker.name`` selects it and the rest of ``[teleop.tracker]`` are
its own keys. The bundled ones are modules of this room that register themselves (computed_torque.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np


class Tracker(Protocol):
    """Drives the robot's joints to a target."""

    def compute(self, q: np.ndarray, dq: np.ndarray, q_ref: np.ndarray, dq_ref: np.ndarray,
                ddq_ref: np.ndarray) -> np.ndarray:
        """The torque without gravity [N·m], shape (n,), at joints q [rad] and dq [rad/s] for the target
        q_ref [rad], dq_ref [rad/s] and ddq_ref [rad/s²], all shape (n,)."""

    def reset(self) -> None:
        """As constructed: a new session starts."""


@dataclass(frozen=True)
class TrackerPlugin:
    """name: ``teleop.tracker.name``; config: the frozen dataclass of its keys; build(config, model, ts_s):
    its tracker for the robot's dynamic model (common.physics.pinocchio_model.PinocchioModel) and the
    control period ts_s [s]."""

    name: str
    config: type
    build: Callable[[Any, Any, float], Tracker]


TRACKERS: dict[str, TrackerPlugin] = {}


def register(plugin: TrackerPlugin) -> TrackerPlugin:
    TRACKERS[plugin.name] = plugin
    return plugin


from common.control import computed_torque  # noqa: E402,F401  (the bundled trackers register themselves)
