"""The operator station's core, sans-IO (tele-operation, docs/SHARED_CONTROL.md): slave packets and the master
device's state in, the master's torque and operator packets out.

The master's port is impedance-type in both modes, the robot side of the wave scheme
(common/channel/wave.py): per step the slave's wave ``v`` is drawn through the wave PC,
``tau_m = -b dq_m - sqrt(2b) v`` and ``u = sqrt(2b) dq_m + v`` goes out; power into the channel
``-tau_m·dq_m = ½|u|² - ½|v|²``. Before the PC draws ``v``, the position channel adds
``sqrt(b/2) k_m w_m (q_m - q_s)`` with the received q_s: a spring ``b k_m`` pulling the master toward
the slave, on (weight ``w_m``) in autonomous mode under ``position_channel = "role"``, so the master
follows the replaying slave and the operator can take over where it is.

Every packet carries the mode request ``(mode_req, epoch)`` of the mode protocol's requester
(common/control/mode.py); a change that concerns the operator (its position channel) follows the
slave's ack. The human's hand is the carrier's (operator_node/station.py), never the core's.

States: ``waiting`` (no slave packet yet) and ``lost`` (none for ``safe_after`` cycles) apply only the
master's local damping and send u = 0; ``active`` runs the port. A new slave session restarts the
energies and the mode protocol.

``teleop.master_law = "nftsm"``: in autonomous mode (from the slave's ack) the paper's master law (56), an NFTSM
tracker on the master's model, drives the master toward the received slave position q_s, with the velocity
the slave's stamps give it (Δq_s over Δt_s between fresh packets) and the hand's estimated torque compensated,
in place of the position channel's spring; the port's torque stays, so the channel is as passive as before.
The target is a delayed signal, not a feedback through the channel: the slave replays on its own then. In
tele-operation the master is its port: (56) there would servo the master toward a slave a round trip late.

``channel = "raw-positions"`` (the Fig. 3 ablation): no wave and no PC; the master sends dq_m and q_m
and feels ``b k_m (q_s - q_m) + b (dq_s - dq_m)`` from the received slave state in both modes (a
position-position bilateral coupling, the same spring and damping the wave system's master has).
"""

from __future__ import annotations

from enum import Enum, StrEnum
from typing import Iterable, NamedTuple

import numpy as np

from common.channel.wave_port import WavePort
from common.config.scenario import Scenario
from common.config.teleop import TeleopSection
from common.control.trajectory import Ramp
from common.control.mode import MODE_CODE, MODES_BY_CODE, Mode, ModeRequester, OperatorSwitch
from common.control.tracker import Demand, Tracker
from common.errors import ConfigError, RemoteError
from common.physics.pinocchio_model import PinocchioModel
from common.runtime.records import MasterRecord
from common.state_machine import StateMachine
from common.wire.codec import MAX_DOF, OperatorPacket, SlavePacket, encode, max_payload
from common.wire.envelope import ROLE_OPERATOR, ROLE_ROBOT, Envelope, Security
from common.wire.peer_link import PeerLink
from common.wire.receiver import Receiver
from common.wire.shared_config import SharedConfig


class OperatorState(StrEnum):
    WAITING = "waiting"  # no slave packet yet: the master's local damping only
    ACTIVE = "active"  # the port runs
    LOST = "lost"  # no fresh slave packet for safe_after cycles: local damping only


class OperatorEvent(Enum):
    PACKET = "a fresh slave packet"
    SILENCE = "safe_after cycles without a fresh slave packet"


TRANSITIONS: dict[tuple[OperatorState, OperatorEvent], OperatorState] = {
    (OperatorState.WAITING, OperatorEvent.PACKET): OperatorState.ACTIVE,
    (OperatorState.ACTIVE, OperatorEvent.PACKET): OperatorState.ACTIVE,
    (OperatorState.LOST, OperatorEvent.PACKET): OperatorState.ACTIVE,
    (OperatorState.ACTIVE, OperatorEvent.SILENCE): OperatorState.LOST,
}


class OperatorStep(NamedTuple):
    """tau: the port's torque on the master without gravity [N·m], shape (n,); outbox: datagrams to send;
    fresh: a fresh slave packet arrived; settled: the mode switch the slave acknowledged (or forced) this
    step, if any."""

    tau: np.ndarray
    outbox: list[bytes]
    fresh: bool
    settled: OperatorSwitch | None


class OperatorCore:
    """The master side of a tele-operation channel for an ``n_dof``-joint master at period ``ts_s`` [s].

    ``b`` [N·m·s/rad], shape (n,): the wave impedance; ``port``: the master's wave PO/PC; ``k_m`` [1/s]: the
    position channel's gain; ``damping`` [N·m·s/rad], shape (n,): the master's local damping outside
    ``active``; ``tracker``: the master law's (None: the impedance master). ``requester`` holds the mode
    protocol; ``events`` the link's losses and new sessions.
    """

    def __init__(self, *, n_dof: int, ts_s: float, b: np.ndarray, port: WavePort, security: Security, session: int,
                 config: bytes, teleop: TeleopSection, damping: np.ndarray, safe_after: int = 20,
                 raw: bool = False, tracker: Tracker | None = None) -> None:
        self.n = n_dof
        self.ts = ts_s
        self.b = b
        self.sqrt2b = np.sqrt(2.0 * b)
        self.port = port
        self.cfg = teleop
        self.damping = damping
        self.safe_after = safe_after
        self.raw = raw
        self.tracker = tracker
        self.envelope = Envelope(ROLE_OPERATOR, security, session, max_payload=max_payload(MAX_DOF), config=config,
                                 peer_role=ROLE_ROBOT)
        # as the cloud: it takes any slave session, and the slave only this process's packets
        self.rx = Receiver(n_dof, SlavePacket, self.envelope)
        self.machine: StateMachine[OperatorState, OperatorEvent] = StateMachine(TRANSITIONS, OperatorState.WAITING)
        self.requester = ModeRequester()
        self.channel = Ramp(ts_s, teleop.channel_ramp_s, 1.0 if teleop.position_channel == "both" else 0.0)
        self.slave_session = 0
        self.cycle = 0
        self.session_cycle = -1
        self.events: list[dict] = []
        self.seq = 0
        self.link = PeerLink()  # the newest fresh slave packet's echo, its round trip, the cycles since it
        self.v_rx = np.zeros(n_dof)  # the newest slave wave (raw: dq_s) and position
        self.q_sr = np.full(n_dof, np.nan)
        self.dq_sr = np.zeros(n_dof)  # its velocity from the slave's stamps [rad/s]
        self._t_sr: int | None = None  # the stamp of the packet q_sr came in [ns]
        self.tau = np.zeros(n_dof)
        self.bad_acks = 0  # slave acks of an epoch this operator never sent, dropped
        self._silent = np.zeros(n_dof)
        self._nan = np.full(n_dof, np.nan)

    @classmethod
    def from_scenario(cls, scenario: Scenario, n_dof: int, security: Security, session: int) -> "OperatorCore":
        """The operator station of ``scenario`` for a master of ``n_dof`` joints (the slave's count), with the
        master law's NFTSM on Pinocchio's model of the master under ``teleop.master_law = "nftsm"``."""
        t, tp = scenario.teleop, scenario.tdpa
        own = dict(tp.params)["wave"]
        ts = scenario.scenario.ts_s
        if len(t.master_damping_nms) not in (1, n_dof):
            raise ConfigError(f"teleop.master_damping_nms needs 1 or {n_dof} values, got {len(t.master_damping_nms)}")
        return cls(n_dof=n_dof, ts_s=ts, b=own.wave_impedance(n_dof),
                   port=WavePort(ts, enabled=tp.enabled and t.channel == "wave", delay_rate_bound=own.delay_rate_bound),
                   security=security, session=session, config=SharedConfig.of(scenario, n_dof).digest(), teleop=t,
                   damping=t.per_joint("master_damping_nms", n_dof), safe_after=scenario.robot.safe_after_cycles,
                   raw=t.channel == "raw-positions",
                   tracker=scenario.build_master_tracker(PinocchioModel(scenario.master_path(), scenario.robot.site))
                   if t.master_law != "impedance" else None)

    @property
    def state(self) -> OperatorState:
        return self.machine.state

    @property
    def mode(self) -> Mode:
        """The mode the slave last acknowledged."""
        return self.requester.active

    def request(self, mode: Mode | str) -> bool:
        """Ask the slave for ``mode`` from the next packet on (at this cycle); False if it is asked already."""
        return self.requester.request(mode, self.cycle)

    def step(self, *, now_ns: int, inbox: Iterable[bytes], q: np.ndarray, dq: np.ndarray,
             comp: np.ndarray | None = None) -> OperatorStep:
        """One control cycle. q [rad], dq [rad/s], shape (n,): the master now; now_ns: this node's clock [ns];
        comp [N·m], shape (n,): the master observer's capped estimate of the hand's torque (none: zeros), which
        the master law compensates."""
        settled = None
        pkt = self.rx.take(inbox)
        if pkt is not None:
            if self.rx.peer_session != self.slave_session:
                settled = self._new_session()
            left = self.machine.fire(OperatorEvent.PACKET)
            if left is OperatorState.WAITING:
                self.session_cycle = self.cycle
            elif left is OperatorState.LOST:
                self.events.append({"event": "link back", "cycle": self.cycle})
            self._slave_state(pkt)
            if self.rx.acked:  # the slave's energy and ack belong to this session
                self.port.receive_peer_energy(pkt.e_in)
                settled = self._ack(pkt) or settled
            self.link.fresh(pkt.seq, pkt.t_ns, pkt.echo_t_ns, now_ns)
        elif self.machine.state is OperatorState.ACTIVE and self.link.silent() >= self.safe_after:
            self.machine.fire(OperatorEvent.SILENCE)
            self.events.append({"event": "link lost", "cycle": self.cycle})
        w_m = self.channel.step()
        if self.machine.state is OperatorState.ACTIVE:
            tau, u = self._raw(q, dq) if self.raw else self._port_step(q, dq, w_m)
            if self.tracker is not None and self.mode is Mode.AUTONOMOUS and np.isfinite(self.q_sr[0]):
                zero, nan = self._silent, self._nan  # no push to track on the master
                tau = tau + self.tracker.compute(q, dq, Demand(self.q_sr, self.dq_sr, zero, True, nan, nan,
                                                               zero if comp is None else comp))
        else:
            tau, u = -self.damping * dq, self._silent
        self.tau = tau
        self.cycle += 1
        if not self.slave_session:  # as the cloud, nothing until a slave speaks: it takes only packets to itself
            return OperatorStep(tau, [], False, settled)
        mode_req, epoch = self.requester.outgoing()
        link = self.link
        out = self.envelope.seal(encode(OperatorPacket(
            self.seq, now_ns, link.echo_seq, link.echo_t_ns, self.port.e_in, MODE_CODE[mode_req], epoch, u, q)),
            seq=self.seq, peer=self.slave_session)
        self.seq += 1
        return OperatorStep(tau, [out], pkt is not None, settled)

    def record(self, q: np.ndarray, dq: np.ndarray, tau_h: np.ndarray, tau_h_hat: np.ndarray,
               e_h: float) -> MasterRecord:
        """This cycle's record, with the master's state, the human's torque and its estimate [N·m] and the
        human's energy [J]."""
        p = self.port
        return MasterRecord(q, dq, self.tau, tau_h, tau_h_hat, e_h, self.q_sr, MODE_CODE[self.mode], self.channel.value, p.coef,
                            p.e_in, p.e_out, p.e_diss, p.w)

    def _slave_state(self, pkt: SlavePacket) -> None:
        """The slave's wave (raw: dq_s) and position, and the position's velocity over the slave's stamps (the
        receiver passes only packets newer than the last; a new session starts the stamps again)."""
        if self._t_sr is not None and pkt.t_ns > self._t_sr:
            self.dq_sr = (pkt.q_s - self.q_sr) / ((pkt.t_ns - self._t_sr) * 1e-9)
        self.v_rx, self.q_sr, self._t_sr = pkt.v, pkt.q_s, pkt.t_ns

    def _ack(self, pkt: SlavePacket) -> OperatorSwitch | None:
        """Take the slave's mode ack; an ack the requester cannot take (an epoch never sent) is dropped and counted."""
        try:
            settled = self.requester.on_ack(MODES_BY_CODE[pkt.mode_active], pkt.ack_epoch, self.cycle)
        except RemoteError:
            self.bad_acks += 1
            return None
        if settled is not None and self.tracker is not None and settled.mode is Mode.AUTONOMOUS:
            self.tracker.reset()
        if settled is not None and self.cfg.position_channel == "role" and self.tracker is None:
            self.channel.target = 1.0 if settled.mode is Mode.AUTONOMOUS else 0.0
        return settled

    def _port_step(self, q: np.ndarray, dq: np.ndarray, w_m: float) -> tuple[np.ndarray, np.ndarray]:
        v = self.v_rx
        if w_m > 0.0 and np.isfinite(self.q_sr[0]):
            v = v + (np.sqrt(self.b / 2.0) * (self.cfg.k_m * w_m)) * (q - self.q_sr)
        v = self.port.draw(v)
        u = self.sqrt2b * dq + v
        self.port.send(u)
        return -self.b * dq - self.sqrt2b * v, u

    def _raw(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The ablation's master: a PD toward the delayed slave in both modes (position-position)."""
        tau = self._silent
        if np.isfinite(self.q_sr[0]):
            tau = self.b * (self.cfg.k_m * (self.q_sr - q) + (self.v_rx - dq))
        return tau, dq

    def _new_session(self) -> OperatorSwitch | None:
        """A slave session we were not in: the energies restart, and after an earlier session the mode
        protocol too, in tele-operation. Returns the forced switch to tele-operation when the operator was
        in or asking for autonomous mode (the carrier then gives the device back to the hand), else None."""
        first = not self.slave_session
        if not first:
            self.events.append({"event": "new session", "cycle": self.cycle,
                                "slave_session": f"{self.rx.peer_session:016x}"})
        self.slave_session = self.rx.peer_session
        self.port.new_session()
        self._t_sr, self.dq_sr = None, np.zeros(self.n)
        if first:  # a request made before any slave answered stands: the first slave acts on it
            return None
        was = self.requester.mode_req is Mode.AUTONOMOUS or self.requester.active is Mode.AUTONOMOUS
        self.requester.new_session()
        if self.cfg.position_channel == "role":
            self.channel.target = 0.0
        if not was:
            return None
        switch = OperatorSwitch(Mode.TELEOP, 0, None, self.cycle, forced=True)
        self.requester.switches.append(switch)
        return switch
