"""Task-space references x_ref(t) [m] and their velocities [m/s], both shape (3,)."""

from __future__ import annotations

import numpy as np

from common.config import ReferenceSection


class PointReference:
    """A fixed target point [m], shape (3,): regulation."""

    def __init__(self, point: np.ndarray) -> None:
        self.x = np.asarray(point, dtype=float).reshape(3)
        self.xd = np.zeros(3)

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(x_ref, xd_ref) at time ``t_s`` [s] since the session start."""
        return self.x, self.xd


def build_reference(cfg: ReferenceSection) -> PointReference:
    """The reference named by ``cfg.kind`` (validated by the config)."""
    return PointReference(np.asarray(cfg.point))
