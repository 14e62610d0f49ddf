"""Position drift between the cloud's virtual robot and the real one, and its compensation (eqs. 18-21)."""

from __future__ import annotations

import numpy as np

from common.channel import DRIFT_METHODS
from common.errors import LocalError


class DriftCompensator:
    """Tracks the drift ``Δq`` [rad], shape (n,), and corrects the received velocity (eq. 20).

    method "velocity": ``Δq`` is the running integral of ``dq_c - dq_rd`` (eqs. 19/21).
    method "position": ``Δq = q_c - q_rd`` from the transmitted position (immune to lost samples).
    ``enabled=False`` only observes. k_pos [1/s], shape (n, n); ts_s [s].
    """

    def __init__(self, method: str, k_pos: np.ndarray, ts_s: float, *, enabled: bool = True) -> None:
        if method not in DRIFT_METHODS:
            raise LocalError(f"drift method {method!r} is not one of {DRIFT_METHODS}")
        self.method = method
        self.k_pos = np.asarray(k_pos, dtype=float)
        diagonal = np.array_equal(self.k_pos, np.diag(np.diag(self.k_pos)))
        self._k_diag = np.diag(self.k_pos).copy() if diagonal else None  # elementwise is cheaper
        self.ts = ts_s
        self.enabled = enabled
        self.reset()

    def reset(self) -> None:
        """Zero drift, as at the start of a session."""
        self.delta = np.zeros(self.k_pos.shape[0])

    def correct(self, dq_rd: np.ndarray, q_rd: np.ndarray, q_c: np.ndarray) -> np.ndarray:
        """The drift-corrected velocity ``v = dq_rd - K_pos Δq_{k-1}`` [rad/s], shape (n,)."""
        if self.method == "position":
            self.delta = q_c - q_rd
        if not self.enabled:
            return dq_rd
        if self._k_diag is not None:
            return dq_rd - self._k_diag * self.delta
        return dq_rd - self.k_pos @ self.delta

    def update(self, dq_c: np.ndarray, dq_rd: np.ndarray) -> None:
        """Advance the velocity-method integral by ``ts (dq_c - dq_rd)`` (eq. 21 when enabled)."""
        if self.method == "velocity":
            self.delta += self.ts * (dq_c - dq_rd)
