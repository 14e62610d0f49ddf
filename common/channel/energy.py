"""The energy scheme: the first paper's TDPA, an impedance-type PC on the robot and an admittance-type
PC on the cloud (common/passivity_port.py; docs/ARCHITECTURE.md, "The TDPA")."""

from __future__ import annotations

import math

import numpy as np

from common.channel import Scheme, register
from common.passivity_port import PassivityPort


class EnergyRobotSide:
    """tau_r = tau_d - alpha dq_r with the shortage credit ``eta ts dq^T D dq`` (``shortage_weights``
    = eta ts D, shape (n,)). Given the actuators' bounds, the observer books ``clip(tau_d)`` and the PC
    stays within them. The state packet carries dq_r."""

    def __init__(self, port: PassivityPort, shortage_weights: np.ndarray) -> None:
        self.port = port
        self.shortage_weights = shortage_weights
        self.tau_d = np.zeros(shortage_weights.shape[0])

    def receive(self, value: np.ndarray, e_in: float) -> None:
        self.tau_d = value
        self.port.receive_peer_energy(e_in)

    def step(self, dq: np.ndarray, tau_bounds: tuple[np.ndarray, np.ndarray] | None
             ) -> tuple[np.ndarray, np.ndarray]:
        port = self.port
        port.add_shortage((self.shortage_weights * dq).dot(dq))
        if tau_bounds is None:
            return -port.step(dq, -self.tau_d), dq
        lo, hi = tau_bounds
        return -port.step(dq, -np.minimum(np.maximum(self.tau_d, lo), hi), bounds=(-hi, -lo)), dq

    def idle(self, dq: np.ndarray) -> np.ndarray:
        return dq

    def new_session(self) -> None:
        self.port.new_session()


class EnergyCloudSide:
    """dq_c = v + beta tau_c,k-1 with the drift-corrected v (eq. 20), the previous torque (no algebraic
    loop), then the controller's dissipation credited for the next step (eq. 24b). The command packet
    carries tau_c."""

    requires = ("damping_power",)

    def __init__(self, port: PassivityPort, drift, eta: float, ts_s: float) -> None:
        self.port = port
        self.drift = drift
        self.eta = eta
        self.ts = ts_s

    def flow(self, dq_rd: np.ndarray, q_rd: np.ndarray, q_c: np.ndarray, tau_c: np.ndarray) -> np.ndarray:
        v = self.drift.correct(dq_rd, q_rd, q_c)
        dq_c = self.port.step(v, tau_c)
        self.drift.update(dq_c, dq_rd)
        return dq_c

    def command(self, dq_c: np.ndarray, tau_c: np.ndarray, controller) -> np.ndarray:
        self.port.add_shortage(self.eta * self.ts * controller.damping_power)  # used from k+1 on (eq. 24b)
        return tau_c

    def new_session(self) -> None:
        self.port.new_session()


def _eta(tdpa) -> float:
    return tdpa.eta if tdpa.shortage else 0.0


register(Scheme(
    "energy",
    robot=lambda t, n, ts, damping: EnergyRobotSide(
        PassivityPort("impedance", ts, epsilon=t.epsilon, enabled=t.enabled, w_max=t.robot_w_max_J),
        _eta(t) * ts * np.asarray(damping, dtype=float).reshape(n)),
    cloud=lambda t, n, ts, drift: EnergyCloudSide(
        PassivityPort("admittance", ts, epsilon=t.epsilon, enabled=t.enabled, w_max=math.inf), drift, _eta(t), ts),
    drift_method=lambda t: t.drift,
))
