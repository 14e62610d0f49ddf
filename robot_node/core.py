"""The robot core, sans-IO: received command bytes and the plant state in, torque and state bytes out.

Per step (docs/ARCHITECTURE.md, "The robot side, step by step"): hold-last command, running-max peer energy, shortage credit
``eta*ts*dq^T D dq``, impedance PC ``tau_r = tau_d - alpha*dq_r``, then one state packet. Given the
actuators' torque limits (``tau_bounds``), the observer books ``clip(tau_d)``, the torque the motors
can apply, and the PC's damping stays within the limits; the balance is bounded by ``w_max`` of the
port (``tdpa.robot_w_max_J``), so a burst of late packets cannot release more than that at once.

Session and safety, as a small state machine:

* ``waiting``: no command yet. The robot applies only local joint damping, no cloud torque.
* ``active``: from the first fresh command on; the TDPA port starts from zero energies then.
* ``safe``: no fresh command for ``safe_after`` consecutive cycles (libfranka's 20). Local joint
  damping only, which is passive; the port is not stepped, so no channel energy flows. A fresh
  command of the same cloud session returns the robot to ``active`` (the energies carry on).

Sessions (docs/RELIABILITY.md, "Sessions"): the robot only applies commands that are authenticated,
come from the cloud session it is in and are addressed to this robot process's own session id. A
command from a new cloud session (the cloud restarted) starts a new session: the port's energies
restart from zero on both sides, because a held ``E_in`` of the old cloud would let the PC release
energy that nobody injected. Until such a command arrives the robot stays in ``safe``.

A state packet goes out every cycle in every state, so a cloud can start at any time.

Wave scheme (``port`` a :class:`~common.wave_port.WavePort`, ``wave_b`` given): the command carries
the wave ``v`` and the state the wave ``u`` in the place of dq; per step ``v`` is drawn through the
wave PC, ``tau_r = -b dq - sqrt(2b) v`` and ``u = sqrt(2b) dq + v`` (common/wave_port.py). Outside
``active`` the robot sends ``u = 0``: a wave with energy the robot does not back would be energy
from nothing.
"""

from __future__ import annotations

from typing import Iterable, NamedTuple

import numpy as np

from common.codec import CommandPacket, StatePacket, encode, max_payload
from common.config import Scenario
from common.envelope import ROLE_ROBOT, Envelope, Security
from common.errors import ConfigError, LocalError
from common.passivity_port import PassivityPort, build_port
from common.wave_port import WavePort
from common.receiver import Receiver


class RobotStep(NamedTuple):
    """tau: torque to apply without gravity [N·m], shape (n,); outbox: datagrams to send."""

    tau: np.ndarray
    outbox: list[bytes]


class RobotCore:
    """Robot side of the channel. ``damping``: the robot's viscous D [N·m·s/rad], shape (n,).

    ``eta``: shortage share in [0, 1]; 0 disables the augmentation. ``safe_damping`` [N·m·s/rad],
    shape (n,): the local damping of the ``waiting`` and ``safe`` states; ``safe_after`` [cycles].
    ``security``: how packets are authenticated; ``session``: this process's session id (random u64).
    ``events`` lists every safe-mode entry and exit and every new session with its cycle.
    """

    def __init__(self, *, n_dof: int, ts_s: float, port: PassivityPort | WavePort, damping: np.ndarray,
                 eta: float, security: Security, session: int, safe_damping: np.ndarray | float = 5.0,
                 safe_after: int = 20, wave_b: np.ndarray | None = None) -> None:
        self.n = n_dof
        self.ts = ts_s
        self.port = port
        self.wave = isinstance(port, WavePort)
        if self.wave:
            if wave_b is None:
                raise LocalError("a wave port needs wave_b [N·m·s/rad], shape (n,)")
            self.b = np.asarray(wave_b, dtype=float).reshape(n_dof)
            self.sqrt2b = np.sqrt(2.0 * self.b)
        self.wave_v = np.zeros(n_dof)  # the last received wave (wave scheme)
        self.shortage_weights = eta * ts_s * np.asarray(damping, dtype=float).reshape(n_dof)
        self.safe_damping = np.broadcast_to(np.asarray(safe_damping, dtype=float), (n_dof,)).copy()
        self.safe_after = safe_after
        self.envelope = Envelope(ROLE_ROBOT, security, session, max_payload=max_payload(n_dof))
        self.rx = Receiver(n_dof, CommandPacket, self.envelope, require_ack=True)
        self.cloud_session = 0  # the cloud session the port's energies belong to
        self.tau_d = np.zeros(n_dof)  # the commanded torque before the PC [N·m]; zero before the first
        self.state = "waiting"
        self.cycle = 0
        self.session_cycle = -1  # the cycle of the first command
        self.since_fresh = 0  # cycles since the last fresh command
        self.fresh_cycles = 0  # cycles of the session that received a fresh command
        self.events: list[dict] = []
        self.seq = 0
        self.echo_seq = -1
        self.echo_t_ns = -1
        self.rtt_ns = -1  # round trip of the newest fresh packet, from its echo of our time [ns]; -1 if none

    @classmethod
    def from_scenario(cls, scenario: Scenario, damping: np.ndarray, security: Security,
                      session: int) -> "RobotCore":
        t = scenario.tdpa
        port = build_port(t, "impedance", scenario.scenario.ts_s)
        r = scenario.robot
        if len(r.safe_damping_nms) not in (1, len(damping)):
            raise ConfigError(f"robot.safe_damping_nms needs 1 or {len(damping)} values, got {len(r.safe_damping_nms)}")
        return cls(n_dof=len(damping), ts_s=scenario.scenario.ts_s, port=port, damping=damping,
                   eta=t.eta if t.shortage else 0.0, security=security, session=session,
                   safe_damping=np.asarray(r.safe_damping_nms), safe_after=r.safe_after_cycles,
                   wave_b=t.wave_impedance(len(damping)) if t.scheme == "wave" else None)

    def step(self, *, now_ns: int, inbox: Iterable[bytes], q: np.ndarray, dq: np.ndarray,
             tau_bounds: tuple[np.ndarray, np.ndarray] | None = None) -> RobotStep:
        """One control cycle. q [rad], dq [rad/s], shape (n,); now_ns: this node's clock [ns].

        tau_bounds: (lo, hi) [N·m], shape (n,) each: the torques the actuators can apply this cycle
        (:meth:`robot_node.plant.MujocoPlant.torque_bounds`). The energy scheme's observer then books
        the command clipped to them, and its PC stays within them."""
        pkt = self.rx.take(inbox)
        port = self.port
        if pkt is not None:
            if self.rx.peer_session != self.cloud_session:
                self._new_session()
            if self.state != "active":
                self._activate()
            self.since_fresh = 0
            self.fresh_cycles += 1
            if self.wave:
                self.wave_v = pkt.tau
            else:
                self.tau_d = pkt.tau
            self.echo_seq, self.echo_t_ns = pkt.seq, pkt.t_ns
            self.rtt_ns = now_ns - pkt.echo_t_ns if pkt.echo_t_ns >= 0 else -1
            port.receive_peer_energy(pkt.e_in)
        elif self.state == "active":
            self.since_fresh += 1
            if self.since_fresh >= self.safe_after:
                self.state = "safe"
                self.events.append({"event": "enter", "cycle": self.cycle, "latency_cycles": self.since_fresh})
        flow = dq
        if self.state == "active" and self.wave:
            v = port.draw(self.wave_v)
            self.tau_d = -self.b * dq - self.sqrt2b * self.wave_v
            tau_r = -self.b * dq - self.sqrt2b * v
            flow = self.sqrt2b * dq + v
            port.send(flow)
        elif self.state == "active":
            port.add_shortage((self.shortage_weights * dq).dot(dq))
            if tau_bounds is None:
                tau_r = -port.step(dq, -self.tau_d)
            else:
                lo, hi = tau_bounds
                tau_r = -port.step(dq, -np.minimum(np.maximum(self.tau_d, lo), hi), bounds=(-hi, -lo))
        else:
            tau_r = -self.safe_damping * dq
            if self.wave:
                flow = np.zeros(self.n)
        out = self.envelope.seal(encode(StatePacket(self.seq, now_ns, self.echo_seq, self.echo_t_ns, port.e_in,
                                                    flow, q)), seq=self.seq, peer=self.cloud_session)
        self.seq += 1
        self.cycle += 1
        return RobotStep(tau_r, [out])

    def _new_session(self) -> None:
        """A command of a cloud session we were not in: the energies restart from zero."""
        if self.cloud_session:
            self.events.append({"event": "new session", "cycle": self.cycle,
                                "cloud_session": f"{self.rx.peer_session:016x}"})
        self.cloud_session = self.rx.peer_session
        self.port.new_session()

    def _activate(self) -> None:
        if self.state == "waiting":
            self.session_cycle = self.cycle
        else:
            entered = next(e["cycle"] for e in reversed(self.events) if e["event"] == "enter")
            self.events.append({"event": "exit", "cycle": self.cycle, "duration_cycles": self.cycle - entered})
        self.state = "active"

    def safe_mode_summary(self) -> dict:
        """``safe_mode`` figures of a summary: entries, exits, the largest entry latency [cycles], events."""
        entries = [e for e in self.events if e["event"] == "enter"]
        return {"entered": len(entries), "exited": sum(e["event"] == "exit" for e in self.events),
                "max_latency_cycles": max((e["latency_cycles"] for e in entries), default=0),
                "in_safe_mode_at_end": self.state == "safe", "events": self.events}

    def command_success_rate(self) -> float:
        """Share of the session's cycles that received a fresh command (libfranka's success rate)."""
        cycles = self.cycle - self.session_cycle if self.session_cycle >= 0 else 0
        return self.fresh_cycles / cycles if cycles else 0.0
