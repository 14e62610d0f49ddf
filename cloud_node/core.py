"""The cloud core, sans-IO: received state bytes in, command bytes out.

Per step (DESIGN.md §2, cloud side): hold-last state, running-max peer energy, drift correction
``v = dq_rd - K_pos Δq``, admittance PC ``dq_c = v + beta*tau_c,k-1`` (the previous torque, no
algebraic loop), ``q_c += ts*dq_c``, the controller, the shortage credit for the next step, one
command packet. The session starts at the first state packet, with ``q_c = q_r``.

A cloud that gets no fresh state for ``lost_after`` consecutive cycles (the robot's own limit, 20)
idles: it stops integrating ``q_c`` from a held velocity and stops commanding, until states return.
"""

from __future__ import annotations

from typing import Iterable, NamedTuple

import numpy as np

from cloud_node.controllers import build_controller
from cloud_node.drift import DriftCompensator
from cloud_node.model import PinocchioModel
from common.codec import CommandPacket, StatePacket, encode
from common.config import Scenario
from common.passivity_port import SCHEMES, PassivityPort
from common.receiver import Receiver
from common.reference import build_reference


class CloudStep(NamedTuple):
    """outbox: datagrams to send (empty before the session starts)."""

    outbox: list[bytes]


class CloudCore:
    """Cloud side of the channel around a controller with ``compute(q, dq, x_ref, xd_ref)``."""

    def __init__(self, *, n_dof: int, ts_s: float, port: PassivityPort, drift: DriftCompensator,
                 controller, reference, eta: float, lost_after: int = 20) -> None:
        self.n = n_dof
        self.ts = ts_s
        self.port = port
        self.drift = drift
        self.controller = controller
        self.reference = reference
        self.eta = eta
        self.rx = Receiver(n_dof, StatePacket)
        self.lost_after = lost_after
        self.since_fresh = 0
        self.idle = False  # the robot is lost: no integration, no commands
        self.events: list[dict] = []
        self.cycle = 0
        self.started = False
        self.t0_ns = 0
        self.q_c = np.zeros(n_dof)
        self.dq_c = np.zeros(n_dof)
        self.q_rd = np.zeros(n_dof)
        self.dq_rd = np.zeros(n_dof)
        self.tau_c = np.zeros(n_dof)
        self.x_ref = np.zeros(3)
        self.seq = 0
        self.echo_seq = -1
        self.echo_t_ns = -1
        self.rtt_ns = -1  # round trip of the newest fresh packet, from its echo of our time [ns]; -1 if none

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> "CloudCore":
        model = PinocchioModel(scenario.model_path(), scenario.robot.site)
        t, ts = scenario.tdpa, scenario.scenario.ts_s
        port = SCHEMES[t.scheme]("admittance", ts, epsilon=t.epsilon, enabled=t.enabled)
        drift = DriftCompensator(t.drift, t.k_pos_matrix(model.n), ts, enabled=t.drift_compensation)
        return cls(n_dof=model.n, ts_s=ts, port=port, drift=drift,
                   controller=build_controller(scenario.controller, model, ts),
                   reference=build_reference(scenario.reference), eta=t.eta if t.shortage else 0.0,
                   lost_after=scenario.robot.safe_after_cycles)

    def step(self, *, now_ns: int, inbox: Iterable[bytes]) -> CloudStep:
        """One control cycle at this node's clock ``now_ns`` [ns]."""
        pkt = self.rx.take(inbox)
        self.cycle += 1
        if pkt is not None:
            self.since_fresh = 0
            if self.idle:
                self.idle = False
                self.events.append({"event": "robot back", "cycle": self.cycle})
            self.dq_rd, self.q_rd = pkt.dq, pkt.q
            self.echo_seq, self.echo_t_ns = pkt.seq, pkt.t_ns
            self.rtt_ns = now_ns - pkt.echo_t_ns if pkt.echo_t_ns >= 0 else -1
            self.port.receive_peer_energy(pkt.e_in)
            if not self.started:
                self.started, self.t0_ns, self.q_c = True, now_ns, pkt.q.copy()
        elif self.started and not self.idle:
            self.since_fresh += 1
            if self.since_fresh >= self.lost_after:
                self.idle = True
                self.events.append({"event": "robot lost", "cycle": self.cycle, "latency_cycles": self.since_fresh})
        if not self.started or self.idle:
            return CloudStep([])
        v = self.drift.correct(self.dq_rd, self.q_rd, self.q_c)
        dq_c = self.port.step(v, self.tau_c)
        self.drift.update(dq_c, self.dq_rd)
        self.q_c = self.q_c + self.ts * dq_c
        self.dq_c = dq_c
        self.x_ref, xd_ref = self.reference.at((now_ns - self.t0_ns) * 1e-9)
        self.tau_c = self.controller.compute(self.q_c, dq_c, self.x_ref, xd_ref)
        self.port.add_shortage(self.eta * self.ts * self.controller.damping_power)  # used from k+1 on (eq. 24b)
        out = encode(CommandPacket(self.seq, now_ns, self.echo_seq, self.echo_t_ns, self.port.e_in, self.tau_c))
        self.seq += 1
        return CloudStep([out])
