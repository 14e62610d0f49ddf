"""The torque observer's interface (the plugin registry follows with the first observer).

An observer estimates the external joint torque acting on the robot from what the robot measures
and the torque it applied, e.g. a momentum observer on the robot's model.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class Observer(Protocol):
    def estimate(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """The external joint torque [N·m], shape (n,), after a step at joints q [rad] and dq [rad/s],
        shape (n,), with the applied torque tau [N·m], shape (n,)."""

    def reset(self) -> None:
        """As constructed: no estimate yet (a new session)."""
