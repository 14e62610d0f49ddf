"""Torque observers as plugins: an observer estimates the external joint torque acting on an arm (the
environment's on a slave, the human's on a master) from what the arm measures and the torque it applied,
on a model of its dynamics (common/control/dynamics.py), because the arms have no torque sensors.

An observer is one class, one config dataclass and one :func:`register`, as a tracker is
(common/control/tracker.py); ``observer.name`` selects it (``teleop.master_observer.name`` on the master) and
the rest of the table are its own keys. The bundled ones register themselves: ``none`` (no estimate: NaN,
so that a log says it has none) and ``disturbance`` (common/control/disturbance_observer.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np


class Observer(Protocol):
    def estimate(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """The external joint torque [N·m], shape (n,), after a step that brought the arm to joints q [rad] and
        dq [rad/s], shape (n,), with the applied torque tau [N·m], shape (n,) (without gravity)."""

    def compensation(self) -> np.ndarray:
        """The last estimate, capped for a controller to compensate [N·m], shape (n,)."""

    def reset(self) -> None:
        """As constructed: no estimate yet (a new session)."""


@dataclass(frozen=True)
class ObserverPlugin:
    """name: ``observer.name``; config: the frozen dataclass of its keys; build(config, arm, ts_s): its observer
    for the arm (:class:`common.control.dynamics.Arm`: its MJCF and its fuzzy model, if any) at the control
    period ts_s [s]."""

    name: str
    config: type
    build: Callable[[Any, Any, float], Observer]


OBSERVERS: dict[str, ObserverPlugin] = {}


def register(plugin: ObserverPlugin) -> ObserverPlugin:
    OBSERVERS[plugin.name] = plugin
    return plugin


@dataclass(frozen=True)
class NoObserverConfig:
    """No observer: no keys."""


class NoObserver:
    """No estimate: NaN, shape (n,)."""

    def __init__(self, n: int) -> None:
        self._nan = np.full(n, np.nan)

    def estimate(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return self._nan

    def compensation(self) -> np.ndarray:
        return np.zeros_like(self._nan)

    def reset(self) -> None:
        pass


register(ObserverPlugin("none", NoObserverConfig, lambda cfg, arm, ts_s: NoObserver(arm.n)))

from common.control import disturbance_observer  # noqa: E402,F401  (the bundled observers register themselves)
