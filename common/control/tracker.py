"""Joint-space trackers as plugins: the slave station's local control law (tele-operation, issue 14), which
drives the real robot to a joint target, the proxy in tele-operation or the replay in autonomous mode.

A tracker is one class, one config dataclass and one :func:`register`, as a cloud controller is
(common/control/controller.py); ``teleop.tracker.name`` selects it and the rest of ``[teleop.tracker]`` are
its own keys. The bundled ones are modules of this room that register themselves (computed_torque.py,
nftsm.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, NamedTuple, Protocol

import numpy as np


class Demand(NamedTuple):
    """What the slave asks of its tracker in one step.

    q_ref [rad], dq_ref [rad/s], ddq_ref [rad/s²], shape (n,): the target (the proxy, or the replay);
    autonomous: the mode (the law may keep a gain set per mode, and restarts what it integrates at a switch);
    push_goal [N·m], shape (n,): the torque the mode asks the arm to exert on its environment (the coupling's
    pull towards the proxy in tele-operation, the recording's in autonomous mode; NaN: none);
    push_hat [N·m], shape (n,): the observer's estimate of the torque the arm exerts, ``-τ̂_ext`` (NaN without an
    observer); comp [N·m], shape (n,): the observer's capped ``τ̂_ext``, for the law to compensate (zeros without
    one)."""

    q_ref: np.ndarray
    dq_ref: np.ndarray
    ddq_ref: np.ndarray
    autonomous: bool
    push_goal: np.ndarray
    push_hat: np.ndarray
    comp: np.ndarray

    @classmethod
    def of_positions(cls, q_ref: np.ndarray, dq_ref: np.ndarray, ddq_ref: np.ndarray,
                     autonomous: bool = False) -> "Demand":
        """A demand of the target alone: no torque asked, none observed."""
        nan = np.full(np.shape(q_ref), np.nan)
        return cls(q_ref, dq_ref, ddq_ref, autonomous, nan, nan, np.zeros(np.shape(q_ref)))


class Tracker(Protocol):
    """Drives the robot's joints to a target."""

    def compute(self, q: np.ndarray, dq: np.ndarray, demand: Demand) -> np.ndarray:
        """The torque without gravity [N·m], shape (n,), at joints q [rad] and dq [rad/s], shape (n,), for
        this step's ``demand``."""

    def reset(self) -> None:
        """As constructed: a new session starts."""

    def figures(self) -> dict:
        """What a run's summary says of the tracker (JSON-able; empty when nothing)."""


class TrackerContext(NamedTuple):
    """What a tracker is built for: ``model``, the robot's dynamic model (common.physics.pinocchio_model.
    PinocchioModel); ``arm``, its MJCF and the tracker's fuzzy model file, if it names one
    (common.control.dynamics.Arm); ``ts_s``, the control period [s]; ``velocity_limits``, the joints' speed
    limits [rad/s], shape (n,) (inf where none)."""

    model: Any
    arm: Any
    ts_s: float
    velocity_limits: np.ndarray


@dataclass(frozen=True)
class TrackerPlugin:
    """name: ``teleop.tracker.name``; config: the frozen dataclass of its keys; build(config, context): its
    tracker for a :class:`TrackerContext`."""

    name: str
    config: type
    build: Callable[[Any, TrackerContext], Tracker]


TRACKERS: dict[str, TrackerPlugin] = {}


def register(plugin: TrackerPlugin) -> TrackerPlugin:
    TRACKERS[plugin.name] = plugin
    return plugin


from common.control import computed_torque, nftsm  # noqa: E402,F401  (the bundled trackers register themselves)
