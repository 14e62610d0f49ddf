"""The robot node's excitation mode, sans-IO (docs/FUZZY.md): a local joint law on an excitation trajectory, for
the identification of the arm's dynamics or a tracker's step response. No cloud and no channel: the torque is
``kp (q* - q) + kd (q̇* - q̇)`` about the target q*(t) (common/control/excitation.py: a Fourier series, the start
held, or a step from it), or the slave's tracker of [teleop.tracker] on it (``control = "tracker"``), without
gravity, which the plant compensates as on the real arm.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from common.config.scenario import Scenario
from common.control.excitation import FourierExcitation
from common.control.tracker import Demand, Tracker
from common.physics.pinocchio_model import PinocchioModel


class ExcitationStep(NamedTuple):
    """tau: the PD's torque without gravity [N·m]; q_target [rad], dq_target [rad/s]: its target; shape (n,) each."""

    tau: np.ndarray
    q_target: np.ndarray
    dq_target: np.ndarray


class HeldTarget:
    """The target ``q0`` [rad], shape (n,), at rest, and ``q0 + step`` [rad] from ``at_s`` [s] on: ``trajectory =
    "hold"`` (no step) or ``"step"``."""

    def __init__(self, q0: np.ndarray, step: np.ndarray | None = None, at_s: float = math.inf) -> None:
        self.q0 = np.asarray(q0, dtype=float).copy()
        self.q1 = self.q0 if step is None else self.q0 + step
        self.at_s = at_s
        self._zero = np.zeros_like(self.q0)

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return (self.q1 if t_s >= self.at_s else self.q0), self._zero, self._zero


class ExcitationCore:
    """The PD of gains ``kp`` [N·m/rad] and ``kd`` [N·m·s/rad], shape (n,), or the ``tracker`` when given, on
    ``target`` (an object with ``at(t_s) -> (q, dq, ddq)``)."""

    def __init__(self, target: FourierExcitation | HeldTarget, kp: np.ndarray, kd: np.ndarray,
                 tracker: Tracker | None = None) -> None:
        self.target = target
        self.kp = np.asarray(kp, dtype=float)
        self.kd = np.asarray(kd, dtype=float)
        self.tracker = tracker
        self._none = np.full(len(self.kp), np.nan)

    @classmethod
    def from_scenario(cls, scenario: Scenario, q0: np.ndarray) -> "ExcitationCore":
        """The [excitation] of ``scenario`` about the start ``q0`` [rad], shape (n,); the series' coefficients
        are drawn from ``scenario.seed``."""
        e, n = scenario.excitation, len(q0)
        if e.trajectory == "hold":
            target: FourierExcitation | HeldTarget = HeldTarget(q0)
        elif e.trajectory == "step":
            target = HeldTarget(q0, e.per_joint("step_rad", n), e.step_at_s)
        else:
            target = FourierExcitation(q0, harmonics=e.harmonics, period_s=e.period_s,
                                       amplitude_rad=e.per_joint("amplitude_rad", n),
                                       max_speed_rad_s=e.per_joint("max_speed_rad_s", n), fade_s=e.fade_s,
                                       seed=scenario.scenario.seed)
        tracker = None
        if e.control == "tracker":
            tracker = scenario.build_tracker(PinocchioModel(scenario.model_path(), scenario.robot.site))
        return cls(target, e.per_joint("kp", n), e.per_joint("kd", n), tracker)

    def step(self, *, t_s: float, q: np.ndarray, dq: np.ndarray, tau_ext_hat: np.ndarray | None = None,
             comp: np.ndarray | None = None) -> ExcitationStep:
        """The torque at ``t_s`` [s] since the start, at joints q [rad] and dq [rad/s], shape (n,); a tracker
        also gets the observer's estimate ``tau_ext_hat`` and capped compensation ``comp`` [N·m] (none: NaN and
        zeros)."""
        q_t, dq_t, ddq_t = self.target.at(t_s)
        if self.tracker is None:
            return ExcitationStep(self.kp * (q_t - q) + self.kd * (dq_t - dq), q_t, dq_t)
        push_hat = self._none if tau_ext_hat is None else -tau_ext_hat
        demand = Demand(q_t, dq_t, ddq_t, False, self._none, push_hat, np.zeros_like(q) if comp is None else comp)
        return ExcitationStep(self.tracker.compute(q, dq, demand), q_t, dq_t)
