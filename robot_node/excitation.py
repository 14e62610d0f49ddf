"""The robot node's excitation mode, sans-IO (docs/FUZZY.md): a local joint PD on an excitation trajectory, for
the identification of the arm's dynamics. No cloud and no channel: the torque is ``kp (q* - q) + kd (q̇* - q̇)``
about the target q*(t) (common/control/excitation.py: a Fourier series, or the start held), without gravity,
which the plant compensates as on the real arm.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from common.config.scenario import Scenario
from common.control.excitation import FourierExcitation


class ExcitationStep(NamedTuple):
    """tau: the PD's torque without gravity [N·m]; q_target [rad], dq_target [rad/s]: its target; shape (n,) each."""

    tau: np.ndarray
    q_target: np.ndarray
    dq_target: np.ndarray


class HoldTarget:
    """The target ``q0`` [rad], shape (n,), at rest (``trajectory = "hold"``)."""

    def __init__(self, q0: np.ndarray) -> None:
        self.q0 = np.asarray(q0, dtype=float).copy()
        self._zero = np.zeros_like(self.q0)

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.q0, self._zero, self._zero


class ExcitationCore:
    """The PD of gains ``kp`` [N·m/rad] and ``kd`` [N·m·s/rad], shape (n,), on ``target`` (an object with
    ``at(t_s) -> (q, dq, ddq)``)."""

    def __init__(self, target: FourierExcitation | HoldTarget, kp: np.ndarray, kd: np.ndarray) -> None:
        self.target = target
        self.kp = np.asarray(kp, dtype=float)
        self.kd = np.asarray(kd, dtype=float)

    @classmethod
    def from_scenario(cls, scenario: Scenario, q0: np.ndarray) -> "ExcitationCore":
        """The [excitation] of ``scenario`` about the start ``q0`` [rad], shape (n,); the series' coefficients
        are drawn from ``scenario.seed``."""
        e, n = scenario.excitation, len(q0)
        if e.trajectory == "hold":
            target: FourierExcitation | HoldTarget = HoldTarget(q0)
        else:
            target = FourierExcitation(q0, harmonics=e.harmonics, period_s=e.period_s,
                                       amplitude_rad=e.per_joint("amplitude_rad", n),
                                       max_speed_rad_s=e.per_joint("max_speed_rad_s", n), fade_s=e.fade_s,
                                       seed=scenario.scenario.seed)
        return cls(target, e.per_joint("kp", n), e.per_joint("kd", n))

    def step(self, *, t_s: float, q: np.ndarray, dq: np.ndarray) -> ExcitationStep:
        """The torque at ``t_s`` [s] since the start, at joints q [rad] and dq [rad/s], shape (n,)."""
        q_t, dq_t, _ = self.target.at(t_s)
        return ExcitationStep(self.kp * (q_t - q) + self.kd * (dq_t - dq), q_t, dq_t)
