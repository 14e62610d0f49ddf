"""The cloud core, sans-IO: received state bytes in, command bytes out.

Per step (docs/ARCHITECTURE.md, "The cloud side, step by step"): hold-last state, running-max peer energy, drift correction
``v = dq_rd - K_pos Δq``, admittance PC ``dq_c = v + beta*tau_c,k-1`` (the previous torque, no
algebraic loop), ``q_c += ts*dq_c``, the controller, the shortage credit for the next step, one
command packet. The session starts at the first state packet, with ``q_c = q_r``.

A cloud that gets no fresh state for ``lost_after`` consecutive cycles (the robot's own limit, 20)
idles: it stops integrating ``q_c`` from a held velocity and stops commanding, until states return.

Sessions (docs/RELIABILITY.md, "Sessions"): a state from a new robot session (the robot restarted)
starts a new session as the first state did: ``q_c = q_r``, the reference from t = 0, the controller
and the drift fresh, the port's energies zero. The robot's ``E_in`` is credited only from states
addressed to this cloud process's session: before the robot has seen our first command, its figure
belongs to an earlier session and would let the PC release energy that nobody injected.

Wave scheme (``port`` a :class:`~common.wave_port.WavePort`): the state carries the wave ``u`` in the
place of dq, the command the wave ``v``. Per step: the position channel corrects ``u`` by the drift
``q_c - q_rd`` measured from the transmitted position (``u - sqrt(2b) K_pos (q_c - q_rd)``, before the
observer, as eq. 20 does), the wave PC draws it, and the port is solved together with the
controller's damping ``D`` (its linear gain on dq): ``(b + D) dq_c = sqrt(2b) u + tau_rest``, where
``tau_rest = tau_c,k-1 + D dq_c,k-1`` is the previous torque without its damping. Only the spring
part is a step old; shifting the damping too would diverge once ``D / b > 1``. The wave sent is
``v = -u - sqrt(2/b) (tau_rest - D dq_c)``, exactly the torque the port exchanged.
"""

from __future__ import annotations

from typing import Iterable, NamedTuple

import numpy as np

from cloud_node.controllers import build_controller
from cloud_node.drift import DriftCompensator
from cloud_node.model import PinocchioModel
from common.codec import CommandPacket, StatePacket, encode, max_payload
from common.config import Scenario
from common.envelope import ROLE_CLOUD, Envelope, Security
from common.errors import LocalError
from common.passivity_port import PassivityPort, build_port
from common.receiver import Receiver
from common.reference import build_reference
from common.wave_port import WavePort


class CloudStep(NamedTuple):
    """outbox: datagrams to send (empty before the session starts)."""

    outbox: list[bytes]


class CloudCore:
    """Cloud side of the channel around a controller with ``compute(q, dq, x_ref, xd_ref)`` and ``reset()``.

    ``security``: how packets are authenticated; ``session``: this process's session id (random u64).
    """

    def __init__(self, *, n_dof: int, ts_s: float, port: PassivityPort | WavePort, drift: DriftCompensator,
                 controller, reference, eta: float, security: Security, session: int,
                 lost_after: int = 20, wave_b: np.ndarray | None = None) -> None:
        self.n = n_dof
        self.ts = ts_s
        self.port = port
        self.wave = isinstance(port, WavePort)
        if self.wave:
            if wave_b is None or drift.method != "position":
                raise LocalError("a wave port needs wave_b [N·m·s/rad], shape (n,), and the position drift method")
            self.b = np.diag(np.asarray(wave_b, dtype=float).reshape(n_dof))
            self.sqrt2b = np.sqrt(2.0 * np.diag(self.b))
        self.tau_rest = np.zeros(n_dof)  # wave scheme: the previous torque without its damping [N·m]
        self.damping = np.zeros((n_dof, n_dof))  # wave scheme: the controller's damping matrix [N·m·s/rad]
        self.drift = drift
        self.controller = controller
        self.reference = reference
        self.eta = eta
        self.envelope = Envelope(ROLE_CLOUD, security, session, max_payload=max_payload(n_dof))
        self.rx = Receiver(n_dof, StatePacket, self.envelope)
        self.robot_session = 0  # the robot session the port's energies belong to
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
    def from_scenario(cls, scenario: Scenario, security: Security, session: int) -> "CloudCore":
        model = PinocchioModel(scenario.model_path(), scenario.robot.site)
        t, ts = scenario.tdpa, scenario.scenario.ts_s
        port = build_port(t, "admittance", ts)
        wave = t.scheme == "wave"  # its drift correction is the position channel
        drift = DriftCompensator("position" if wave else t.drift, t.k_pos_matrix(model.n), ts,
                                 enabled=t.drift_compensation)
        return cls(n_dof=model.n, ts_s=ts, port=port, drift=drift,
                   controller=build_controller(scenario.controller, model, ts),
                   reference=build_reference(scenario.reference), eta=t.eta if t.shortage else 0.0,
                   security=security, session=session, lost_after=scenario.robot.safe_after_cycles,
                   wave_b=t.wave_impedance(model.n) if wave else None)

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
            if self.rx.peer_session != self.robot_session:
                self._new_session(now_ns, pkt.q)
            if self.rx.acked:
                self.port.receive_peer_energy(pkt.e_in)
        elif self.started and not self.idle:
            self.since_fresh += 1
            if self.since_fresh >= self.lost_after:
                self.idle = True
                self.events.append({"event": "robot lost", "cycle": self.cycle, "latency_cycles": self.since_fresh})
        if not self.started or self.idle:
            return CloudStep([])
        if self.wave:
            return CloudStep([self._wave_step(now_ns)])
        v = self.drift.correct(self.dq_rd, self.q_rd, self.q_c)
        dq_c = self.port.step(v, self.tau_c)
        self.drift.update(dq_c, self.dq_rd)
        self.q_c = self.q_c + self.ts * dq_c
        self.dq_c = dq_c
        self.x_ref, xd_ref = self.reference.at((now_ns - self.t0_ns) * 1e-9)
        self.tau_c = self.controller.compute(self.q_c, dq_c, self.x_ref, xd_ref)
        self.port.add_shortage(self.eta * self.ts * self.controller.damping_power)  # used from k+1 on (eq. 24b)
        out = self.envelope.seal(encode(CommandPacket(self.seq, now_ns, self.echo_seq, self.echo_t_ns,
                                                      self.port.e_in, self.tau_c)),
                                 seq=self.seq, peer=self.robot_session)
        self.seq += 1
        return CloudStep([out])

    def _wave_step(self, now_ns: int) -> bytes:
        s2b = self.sqrt2b
        u = s2b * self.drift.correct(self.dq_rd / s2b, self.q_rd, self.q_c)  # the position channel
        u = self.port.draw(u)
        damping = self.damping  # the controller's, at its last call
        dq_c = np.linalg.solve(self.b + damping, s2b * u + self.tau_rest)
        v = -u - (2.0 / s2b) * (self.tau_rest - damping @ dq_c)  # sqrt(2/b) = 2/sqrt(2b)
        self.port.send(v)
        self.q_c = self.q_c + self.ts * dq_c
        self.dq_c = dq_c
        self.x_ref, xd_ref = self.reference.at((now_ns - self.t0_ns) * 1e-9)
        self.tau_c = self.controller.compute(self.q_c, dq_c, self.x_ref, xd_ref)
        self.damping = self.controller.damping_matrix
        self.tau_rest = self.tau_c + self.damping @ dq_c
        out = self.envelope.seal(encode(CommandPacket(self.seq, now_ns, self.echo_seq, self.echo_t_ns,
                                                      self.port.e_in, v)), seq=self.seq, peer=self.robot_session)
        self.seq += 1
        return out

    def link_summary(self) -> dict:
        """``robot_link`` figures of a summary: robot losses, new robot sessions, idle at the end, events."""
        return {"lost": sum(e["event"] == "robot lost" for e in self.events),
                "new_sessions": sum(e["event"] == "new session" for e in self.events),
                "idle_at_end": self.idle, "events": self.events}

    def _new_session(self, now_ns: int, q_r: np.ndarray) -> None:
        """A state of a robot session we were not in: start over from the robot's configuration."""
        if self.started:
            self.events.append({"event": "new session", "cycle": self.cycle,
                                "robot_session": f"{self.rx.peer_session:016x}"})
            self.port.new_session()
            self.controller.reset()
            self.drift.reset()
            self.dq_c = np.zeros(self.n)
            self.tau_c = np.zeros(self.n)
            self.tau_rest = np.zeros(self.n)
            self.damping = np.zeros((self.n, self.n))
        self.robot_session = self.rx.peer_session
        self.started, self.t0_ns, self.q_c = True, now_ns, q_r.copy()
