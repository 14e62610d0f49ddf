"""The robot core, sans-IO: received command bytes and the plant state in, torque and state bytes out.

Per step (DESIGN.md §2, robot side): hold-last command, running-max peer energy, shortage credit
``eta*ts*dq^T D dq``, impedance PC ``tau_r = tau_d - alpha*dq_r``, then one state packet.
"""

from __future__ import annotations

from typing import Iterable, NamedTuple

import numpy as np

from common.codec import CommandPacket, StatePacket, encode
from common.config import Scenario
from common.passivity_port import SCHEMES, PassivityPort
from common.receiver import Receiver


class RobotStep(NamedTuple):
    """tau: torque to apply without gravity [N·m], shape (n,); outbox: datagrams to send."""

    tau: np.ndarray
    outbox: list[bytes]


class RobotCore:
    """Robot side of the channel. ``damping``: the robot's viscous D [N·m·s/rad], shape (n,).

    ``eta``: shortage share in [0, 1]; 0 disables the augmentation.
    """

    def __init__(self, *, n_dof: int, ts_s: float, port: PassivityPort, damping: np.ndarray, eta: float) -> None:
        self.n = n_dof
        self.ts = ts_s
        self.port = port
        self.shortage_weights = eta * ts_s * np.asarray(damping, dtype=float).reshape(n_dof)
        self.rx = Receiver(n_dof, CommandPacket)
        self.tau_d = np.zeros(n_dof)  # last received command [N·m]; zero before the first
        self.seq = 0
        self.echo_seq = -1
        self.echo_t_ns = -1

    @classmethod
    def from_scenario(cls, scenario: Scenario, damping: np.ndarray) -> "RobotCore":
        t = scenario.tdpa
        port = SCHEMES[t.scheme]("impedance", scenario.scenario.ts_s, epsilon=t.epsilon, enabled=t.enabled)
        return cls(n_dof=len(damping), ts_s=scenario.scenario.ts_s, port=port, damping=damping,
                   eta=t.eta if t.shortage else 0.0)

    def step(self, *, now_ns: int, inbox: Iterable[bytes], q: np.ndarray, dq: np.ndarray) -> RobotStep:
        """One control cycle. q [rad], dq [rad/s], shape (n,); now_ns: this node's clock [ns]."""
        pkt = self.rx.take(inbox)
        port = self.port
        if pkt is not None:
            self.tau_d = pkt.tau
            self.echo_seq, self.echo_t_ns = pkt.seq, pkt.t_ns
            port.receive_peer_energy(pkt.e_in)
        port.add_shortage((self.shortage_weights * dq).dot(dq))
        tau_r = -port.step(dq, -self.tau_d)
        out = encode(StatePacket(self.seq, now_ns, self.echo_seq, self.echo_t_ns, port.e_in, dq, q))
        self.seq += 1
        return RobotStep(tau_r, [out])
