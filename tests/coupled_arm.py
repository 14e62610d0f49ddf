"""A known two-joint arm for the tests of the observer and the trackers: ``M q̈ + D q̇ = τ + τ_ext`` with a constant,
strongly coupled M [kg·m²] and viscous D [N·m·s/rad], whose model (``terms``, ``feedforward``, as
common.control.dynamics.Dynamics) is exact."""

from __future__ import annotations

import numpy as np


class CoupledArm:
    M = np.array([[1.0, 0.6], [0.6, 0.5]])
    D = np.array([0.5, 0.2])

    def terms(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.M, self.D * dq, np.zeros(2)

    def feedforward(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray, dq_r: np.ndarray,
                    ddq_r: np.ndarray) -> np.ndarray:
        return self.M @ ddq_r + self.D * dq_r

    def step(self, dq: np.ndarray, tau: np.ndarray, ts: float) -> np.ndarray:
        """dq [rad/s] after one step of ts [s] under the torque tau [N·m] (the damping implicit, as MuJoCo's)."""
        return dq + ts * np.linalg.solve(self.M + ts * np.diag(self.D), tau - self.D * dq)
