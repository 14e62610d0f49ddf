"""Task-space references x_ref(t) [m] and their velocities [m/s], both shape (3,)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # only for the annotation: common.config.scenario sits above common.control
    from common.config.scenario import ReferenceSection


class PointReference:
    """A fixed target point [m], shape (3,): regulation."""

    def __init__(self, point: np.ndarray) -> None:
        self.x = np.asarray(point, dtype=float).reshape(3)
        self.xd = np.zeros(3)

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(x_ref, xd_ref) at time ``t_s`` [s] since the session start."""
        return self.x, self.xd


class CircleReference:
    """A circle in the horizontal plane through ``center`` [m], shape (3,), of ``radius`` [m] and
    ``period`` [s], counter-clockwise from center + (radius, 0, 0), commanded ``depth`` [m] below it."""

    def __init__(self, center: np.ndarray, radius: float, period: float, depth: float = 0.0) -> None:
        self.center = np.asarray(center, dtype=float).reshape(3) - np.array([0.0, 0.0, depth])
        self._center = tuple(float(v) for v in self.center)  # plain floats: cheaper in at()
        self.radius = radius
        self.omega = 2.0 * np.pi / period

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(x_ref, xd_ref) at time ``t_s`` [s] since the session start; fresh arrays each call."""
        c, s = math.cos(self.omega * t_s), math.sin(self.omega * t_s)
        r, rw = self.radius, self.radius * self.omega
        cx, cy, cz = self._center
        return np.array((cx + r * c, cy + r * s, cz)), np.array((-rw * s, rw * c, 0.0))


def build_reference(cfg: ReferenceSection) -> PointReference | CircleReference:
    """The reference named by ``cfg.kind`` (validated by the config)."""
    if cfg.kind == "circle":
        return CircleReference(np.asarray(cfg.center), cfg.radius_m, cfg.period_s, cfg.depth_m)
    return PointReference(np.asarray(cfg.point))
