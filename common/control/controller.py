"""Cloud controllers as plugins: a controller is one class, one config dataclass and one :func:`register`.

``controller.name`` selects a plugin; the rest of ``[controller]`` are the keys of its config dataclass
(each with :func:`common.config.fields.doc` metadata and its own ``__post_init__`` checks). A plugin declares
the optional capabilities (:data:`CAPABILITIES`) its controller provides; a channel scheme declares
the ones it reads (``Scheme.requires``), and the scenario refuses a pair that does not fit when it loads.

Discovery: installed packages name their plugin modules under the entry-point group
:data:`ENTRY_POINTS` (this project: the package ``cloud_node.controllers``, which imports each of its
modules). :func:`controllers` loads them on first use, so common/ never imports a node.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any, Callable, Protocol

import numpy as np

from common.errors import EnvironmentFailure, LocalError

ENTRY_POINTS = "tdpa_cloud.controllers"


class Controller(Protocol):
    """The cloud's control law on the virtual robot, passive w.r.t. (-dq_c, tau_c)."""

    x: np.ndarray  # the tool position at the last compute [m], shape (3,)

    def compute(self, q: np.ndarray, dq: np.ndarray, x_ref: np.ndarray, xd_ref: np.ndarray) -> np.ndarray:
        """The torque tau [N·m], shape (n,), at joints q [rad] and dq [rad/s], shape (n,), for the tool
        reference x_ref [m] and xd_ref [m/s], shape (3,)."""

    def reset(self) -> None:
        """As constructed: a new session starts."""


class DampingPower(Protocol):
    """Capability ``damping_power``: the controller's own dissipation at its last compute [W], >= 0
    (its passivity excess, which the energy scheme's shortage augmentation credits, eq. 22)."""

    damping_power: float


class DampingMatrix(Protocol):
    """Capability ``damping_matrix``: the torque's linear gain on dq at the last compute [N·m·s/rad],
    shape (n, n), symmetric PSD (the wave scheme solves its port with it)."""

    damping_matrix: np.ndarray


class Target(Protocol):
    """Capability ``target``: the tool reference of its last compute, (x_ref [m], xd_ref [m/s]), shape (3,) each
    (the setpoint scheme sends it to the robot)."""

    target: tuple[np.ndarray, np.ndarray]


CAPABILITIES: dict[str, type] = {"damping_power": DampingPower, "damping_matrix": DampingMatrix, "target": Target}


@dataclass(frozen=True)
class ControllerPlugin:
    """name: ``controller.name``; config: the frozen dataclass of its keys; build(config, model, ts_s):
    its controller for the cloud's kinematic model (common.physics.pinocchio_model.PinocchioModel) and the control
    period ts_s [s]; provides: the :data:`CAPABILITIES` that controller has."""

    name: str
    config: type
    build: Callable[[Any, Any, float], Controller]
    provides: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        unknown = [c for c in self.provides if c not in CAPABILITIES]
        if unknown:
            raise LocalError(f"controller plugin '{self.name}' provides {', '.join(unknown)}; the known "
                             f"capabilities are {', '.join(CAPABILITIES)}")


CONTROLLERS: dict[str, ControllerPlugin] = {}
_discovered = False


def register(plugin: ControllerPlugin) -> ControllerPlugin:
    CONTROLLERS[plugin.name] = plugin
    return plugin


def controllers() -> dict[str, ControllerPlugin]:
    """The registry, with the installed plugins (entry points of :data:`ENTRY_POINTS`) loaded on first use."""
    global _discovered
    if not _discovered:
        found = entry_points(group=ENTRY_POINTS)
        if not found:
            raise EnvironmentFailure(f"no controller plugins are installed (entry points '{ENTRY_POINTS}'); "
                                     "reinstall the project: pip install -e .")
        _discovered = True  # before loading: a plugin module may look the registry up
        for ep in found:
            try:
                ep.load()  # importing the module runs its register() calls
            except ImportError as exc:
                raise EnvironmentFailure(f"the controller plugins {ep.value} do not import: {exc}") from exc
    return CONTROLLERS
