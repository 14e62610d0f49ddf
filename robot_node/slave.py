"""The slave station's core, sans-IO (tele-operation, docs/SHARED_CONTROL.md): operator packets and the arm's
state in, torque and slave packets out.

Per step:

1. Take the newest operator packet (hold-last): the master's wave ``u``, its position ``q_m`` and the mode
   request ``(mode_req, epoch)``, which the mode protocol's follower acts on (common/control/mode.py).
2. While the link is up, the wave channel drives a massless **proxy** ``p``, tied to the real arm by a
   passive virtual coupling (stiffness K_c, damping B_c). The port is admittance-type, solved with the
   coupling's damping as the cloud solves with its controller's: with ``tau_rest = K_c (q - p) + B_c dq``
   and ``D = B_c + ts K_c`` (the spring taken implicitly, stable for any K_c),
   ``(b + D) dp = sqrt(2b) u + tau_rest``, ``p += ts dp``, and the coupling's torque on the proxy
   ``tau_p = tau_rest - D dp`` leaves as the wave ``v = -u - sqrt(2/b) tau_p``: power into the channel
   ``tau_p·dp = ½|v|² - ½|u|²``. Before the wave PC draws ``u``, the position channel pulls the proxy
   toward the received q_m (weight ``w_s``, on in tele-operation under ``position_channel = "role"``).
   The port runs in both modes: in autonomous mode the proxy, tied to the replaying arm, sends its
   motion to the master. Nothing is reset at a switch.
3. The tracker (a plugin, common/control/tracker.py) drives the arm: to the proxy in tele-operation, to
   the replay (common/control/replay.py) in autonomous mode. Its Demand also holds the push the mode asks
   (the coupling's pull on the arm, or the recording's push) and the observer's estimate, for a tracker that
   tracks torques (common/control/nftsm.py). The coupling's reaction never reaches the
   arm; the channel sees it. Both hand-overs are bumpless: the replay starts at the arm (its start modes),
   and at the switch back the target starts at the replay's last one and blends into the proxy over
   ``replay_blend_s``. The proxy is not reset there: the coupling keeps it at the arm in autonomous mode,
   and a reset would release the coupling's load at once.
4. While tele-operated, the arm's q, dq and interaction torque are recorded; the recording of the last
   tele-operation is what a T->A switch replays (or ``teleop.replay_file``'s); :attr:`SlaveCore.saved` is the
   one a run saves as ``recording.npz``: the last one replayed, else the current one.

The session and safety rules are the robot core's (robot_node/core.py): ``waiting`` until the first
fresh packet, ``safe`` after ``safe_after`` cycles without one, a new operator session restarts the
energies and puts the mode back to tele-operation. Link loss in tele-operation damps the joints; in
autonomous mode ``teleop.on_link_loss`` decides (hold, continue, safe).

``channel = "raw-positions"`` is the paper's Fig. 3 ablation: no wave, no PC, no proxy; the tracker
follows the delayed master position and velocity, and the slave sends its own.
"""

from __future__ import annotations

from typing import Iterable, NamedTuple

import numpy as np

from common.channel.wave_port import WavePort
from common.config.scenario import Scenario
from common.config.teleop import TeleopSection
from common.control.trajectory import Ramp, blended_offset
from common.control.mode import MODE_CODE, MODES_BY_CODE, LinkAction, Mode, ModeFollower, SlaveSwitch, Transition
from common.control.replay import Recording, Replay
from common.control.tracker import Demand, Tracker
from common.errors import ConfigError
from common.physics.pinocchio_model import PinocchioModel
from common.runtime.records import SlaveRecord
from common.state_machine import StateMachine
from common.wire.codec import MAX_DOF, REPLAY_STATES, OperatorPacket, SlavePacket, encode, max_payload
from common.wire.envelope import ROLE_OPERATOR, ROLE_ROBOT, Envelope, Security
from common.wire.peer_link import PeerLink
from common.wire.receiver import Receiver
from common.wire.shared_config import SharedConfig
from robot_node.core import TRANSITIONS, RobotEvent, RobotState, safe_mode_exit, safe_mode_figures


class SlaveStep(NamedTuple):
    """tau: torque to apply without gravity [N·m], shape (n,); outbox: datagrams to send; fresh: a fresh
    operator packet arrived; transition: the mode change of this step, if any; record: for the run log."""

    tau: np.ndarray
    outbox: list[bytes]
    fresh: bool
    transition: Transition | None
    record: SlaveRecord


class SlaveCore:
    """The slave side of a tele-operation channel, for an ``n_dof``-joint arm at period ``ts_s`` [s].

    ``b`` [N·m·s/rad], shape (n,): the wave impedance; ``port``: the slave's wave PO/PC; ``tracker``: the
    local control law; ``coupling_k`` [N·m/rad], ``coupling_b`` [N·m·s/rad], shape (n,): the proxy's
    coupling; ``k_s`` [1/s]: the position channel's gain; ``replay_file``: an earlier recording to replay
    instead of this run's. ``events`` lists safe-mode entries and exits, new sessions and mode changes.
    """

    def __init__(self, *, n_dof: int, ts_s: float, b: np.ndarray, port: WavePort, tracker: Tracker,
                 security: Security, session: int, config: bytes, teleop: TeleopSection, coupling_k: np.ndarray,
                 coupling_b: np.ndarray, safe_damping: np.ndarray, safe_after: int = 20,
                 replay_file: Recording | None = None, raw: bool = False) -> None:
        self.n = n_dof
        self.ts = ts_s
        self.b = b
        self.sqrt2b = np.sqrt(2.0 * b)
        self.port = port
        self.tracker = tracker
        self.cfg = teleop
        self.k_c, self.b_c = coupling_k, coupling_b
        self.admittance = b + coupling_b + ts_s * coupling_k  # b + D
        self.safe_damping = safe_damping
        self.safe_after = safe_after
        self.raw = raw
        self.envelope = Envelope(ROLE_ROBOT, security, session, max_payload=max_payload(MAX_DOF), config=config,
                                 peer_role=ROLE_OPERATOR)
        self.rx = Receiver(n_dof, OperatorPacket, self.envelope, require_ack=True)
        self.machine: StateMachine[RobotState, RobotEvent] = StateMachine(TRANSITIONS, RobotState.WAITING)
        self.follower = ModeFollower(on_link_loss=teleop.on_link_loss)
        self.link_action: LinkAction | None = None  # what the slave does while the link is lost
        role = teleop.position_channel
        self.channel = Ramp(ts_s, teleop.channel_ramp_s, 1.0 if role in ("role", "both") else 0.0)
        self.replay_file = replay_file
        self.recording = Recording(n_dof, ts_s)  # of the current tele-operation
        self.replayed: Recording | None = None  # the recording the last T->A switch replayed
        self.replay: Replay | None = None
        self.recorded = False  # this step's sample went into the recording
        self._dq_ref = np.zeros(n_dof)  # the replay's last target velocity [rad/s]
        self._handover: tuple[np.ndarray, np.ndarray, int] | None = None  # (Δq, Δv, cycle) at an A->T switch
        self.operator_session = 0
        self.cycle = 0
        self.session_cycle = -1
        self.events: list[dict] = []
        self.seq = 0
        self.link = PeerLink()  # the newest fresh operator packet's echo, its round trip, the cycles since it
        zero = np.zeros(n_dof)
        self.u_rx = zero.copy()  # the newest operator wave (raw: dq_m) and position
        self.q_mr = np.full(n_dof, np.nan)
        self.p = np.full(n_dof, np.nan)  # the proxy, set to the arm's position when the link comes up
        self.dp = zero.copy()
        self.v = zero.copy()
        self.q_ref = np.full(n_dof, np.nan)
        self.tau_int = zero.copy()
        # ∫ tau_p·dp, what the slave terminal put into the channel [J]: net per mode, and the most of one phase
        self.terminal_J = {Mode.TELEOP.value: 0.0, Mode.AUTONOMOUS.value: 0.0}
        self.terminal_peak_J = 0.0
        self._phase_J = 0.0
        self._silent = zero
        self._nan = np.full(n_dof, np.nan)
        self._push_hat, self._comp = self._nan, zero
        self._push_goal = self._nan  # the push the tracker was last asked for [N·m]

    @classmethod
    def from_scenario(cls, scenario: Scenario, security: Security, session: int) -> "SlaveCore":
        """The slave station of ``scenario`` (its [teleop] section; the wave impedance of [tdpa.wave])."""
        t, tp = scenario.teleop, scenario.tdpa
        model = PinocchioModel(scenario.model_path(), scenario.robot.site)
        n, ts = model.n, scenario.scenario.ts_s
        r = scenario.robot
        if len(r.safe_damping_nms) not in (1, n):
            raise ConfigError(f"robot.safe_damping_nms needs 1 or {n} values, got {len(r.safe_damping_nms)}")
        own = dict(tp.params)["wave"]
        path = scenario.replay_path()
        return cls(n_dof=n, ts_s=ts, b=own.wave_impedance(n),
                   port=WavePort(ts, enabled=tp.enabled and t.channel == "wave",
                                 delay_rate_bound=own.delay_rate_bound),
                   tracker=scenario.build_tracker(model), security=security,
                   session=session, config=SharedConfig.of(scenario, n).digest(), teleop=t,
                   coupling_k=t.per_joint("coupling_k", n), coupling_b=t.per_joint("coupling_b", n),
                   safe_damping=np.broadcast_to(np.asarray(r.safe_damping_nms, dtype=float), (n,)).copy(),
                   safe_after=r.safe_after_cycles, replay_file=Recording.load(path, n, ts) if path else None,
                   raw=t.channel == "raw-positions")

    @property
    def saved(self) -> Recording:
        """The recording a run saves: the last one a switch replayed, else the current tele-operation's."""
        return self.replayed if self.replayed is not None else self.recording

    @property
    def state(self) -> RobotState:
        return self.machine.state

    @property
    def mode(self) -> Mode:
        return self.follower.mode_active

    def step(self, *, now_ns: int, inbox: Iterable[bytes], q: np.ndarray, dq: np.ndarray,
             tau_int: np.ndarray, tau_ext_hat: np.ndarray | None = None, comp: np.ndarray | None = None) -> SlaveStep:
        """One control cycle. q [rad], dq [rad/s], shape (n,): the arm now; tau_int [N·m], shape (n,): the
        interaction torque of the last step (what the recording keeps); tau_ext_hat, comp [N·m], shape (n,): the
        observer's estimate of the external torque and its capped compensation (none: NaN and zeros);
        now_ns: this node's clock [ns]."""
        self._push_hat = self._nan if tau_ext_hat is None else -tau_ext_hat
        self._comp = self._silent if comp is None else comp
        transition = None
        pkt = self.rx.take(inbox)
        if pkt is not None:
            new = self.rx.peer_session != self.operator_session
            if new:
                transition = self._new_session(q)
            left = self.machine.fire(RobotEvent.COMMAND)
            if left is RobotState.WAITING:
                self.session_cycle = self.cycle
            elif left is RobotState.SAFE:
                self.events.append(safe_mode_exit(self.events, self.cycle))
                self.link_action = None
                if not new:  # (a new session put the follower back in tele-operation already)
                    transition = self._switch(self.follower.link_back(self.cycle), q, dq)
            offered = self.follower.offer(MODES_BY_CODE[pkt.mode_req], pkt.epoch, self.cycle)
            transition = self._switch(offered, q, dq) or transition
            self.link.fresh(pkt.seq, pkt.t_ns, pkt.echo_t_ns, now_ns)
            self.port.receive_peer_energy(pkt.e_in)
            self.u_rx, self.q_mr = pkt.u, pkt.q_m
        elif self.machine.state is RobotState.ACTIVE and self.link.silent() >= self.safe_after:
            self.machine.fire(RobotEvent.SILENCE)
            self.link_action = self.follower.link_lost()
            self.events.append({"event": "enter", "cycle": self.cycle, "latency_cycles": self.link.since_fresh,
                                "action": self.link_action.value})
        linked = self.machine.state is RobotState.ACTIVE
        w_s = self.channel.step()
        if linked and not self.raw:
            self.v = self._port_step(q, dq, w_s)
        else:  # no channel energy flows: the proxy stands at the arm
            self.p, self.dp = q.copy(), np.zeros(self.n)
            self.v = dq if self.raw and linked else self._silent
        tau = self._control(q, dq, linked)
        self.recorded = self.mode is Mode.TELEOP and linked
        if self.recorded:
            self.recording.add(q, dq, tau_int)
        self.tau_int = tau_int
        replay = REPLAY_STATES.index(self.replay.state) if self.replay is not None else 0
        mode_active, ack_epoch = self.follower.outgoing()
        link = self.link
        out = self.envelope.seal(encode(SlavePacket(
            self.seq, now_ns, link.echo_seq, link.echo_t_ns, self.port.e_in, MODE_CODE[mode_active], ack_epoch,
            replay, self.v, q)), seq=self.seq, peer=self.operator_session)
        self.seq += 1
        self.cycle += 1
        return SlaveStep(tau, [out], pkt is not None, transition, self.record(replay, w_s))

    def record(self, replay: int | None = None, w_s: float | None = None) -> SlaveRecord:
        """This cycle's record (also without a step: a frozen process)."""
        port = self.port
        if replay is None:
            replay = REPLAY_STATES.index(self.replay.state) if self.replay is not None else 0
        return SlaveRecord(self.p, self.dp, self.q_ref, self.q_mr, self.tau_int, self._push_goal, MODE_CODE[self.mode],
                           replay, self.channel.value if w_s is None else w_s, port.coef, port.e_in, port.e_out,
                           port.e_diss, port.w)

    def _port_step(self, q: np.ndarray, dq: np.ndarray, w_s: float) -> np.ndarray:
        """The proxy and the wave to send (module docstring, step 2)."""
        s2b = self.sqrt2b
        u = self.u_rx
        if w_s > 0.0 and np.isfinite(self.q_mr[0]):
            u = u - s2b * (self.cfg.k_s * w_s) * (self.p - self.q_mr)
        u = self.port.draw(u)
        rest = self.k_c * (q - self.p) + self.b_c * dq
        dp = (s2b * u + rest) / self.admittance
        self.p = self.p + self.ts * dp
        self.dp = dp
        tau_p = rest - (self.admittance - self.b) * dp
        v = -u - (2.0 / s2b) * tau_p
        self.port.send(v)
        e = self.ts * float(tau_p @ dp)
        self.terminal_J[self.mode.value] += e
        self._phase_J += e
        if self._phase_J > self.terminal_peak_J:
            self.terminal_peak_J = self._phase_J
        return v

    def _control(self, q: np.ndarray, dq: np.ndarray, linked: bool) -> np.ndarray:
        """The arm's torque: the tracker on the proxy or the replay, or the joint damping (module docstring)."""
        zero = self._silent
        if self.mode is Mode.AUTONOMOUS and self.replay is not None and self.link_action is not LinkAction.DAMP:
            q_ref, dq_ref, ddq_ref, tau_rec = self.replay.next(advance=self.link_action is not LinkAction.HOLD)
            self.q_ref, self._dq_ref = q_ref, dq_ref
            tau = self.tracker.compute(q, dq, self._demand(q_ref, dq_ref, ddq_ref, True, tau_rec))
            return tau + tau_rec if self.cfg.replay_torque == "feedforward" else tau
        if self.mode is Mode.TELEOP and linked:
            if self.raw:
                self.q_ref = self.q_mr
                return self.tracker.compute(q, dq, self._demand(self.q_mr, self.u_rx, zero, False, self._nan))
            target, rate = self.p, self.dp
            if self._handover is not None:  # from the replay's last target into the proxy
                t = (self.cycle - self._handover[2]) * self.ts
                if t >= self.cfg.replay_blend_s:
                    self._handover = None
                else:
                    off_q, off_dq = blended_offset(self._handover[0], self._handover[1], t, self.cfg.replay_blend_s)
                    target, rate = target + off_q, rate + off_dq
            self.q_ref = target
            pull = self.k_c * (self.p - q) + self.b_c * (self.dp - dq)  # what the coupling asks the arm to push
            return self.tracker.compute(q, dq, self._demand(target, rate, zero, False, pull))
        self.q_ref, self._push_goal = np.full(self.n, np.nan), self._nan
        return -self.safe_damping * dq

    def _demand(self, q_ref: np.ndarray, dq_ref: np.ndarray, ddq_ref: np.ndarray, autonomous: bool,
                push_goal: np.ndarray) -> Demand:
        self._push_goal = push_goal
        return Demand(q_ref, dq_ref, ddq_ref, autonomous, push_goal, self._push_hat, self._comp)

    def _switch(self, transition: Transition | None, q: np.ndarray, dq: np.ndarray) -> Transition | None:
        """Run the slave's actions of a mode change (docs/SHARED_CONTROL.md, "At each switch")."""
        if transition is None:
            return None
        role = self.cfg.position_channel == "role"
        if transition is Transition.T_TO_A:
            source = self.replay_file or self.recording
            if source is self.recording and source.rows:
                self.replayed = self.recording
            if source.rows:
                self.replay = Replay(source, q, dq, start=self.cfg.replay_start, approach_s=self.cfg.replay_approach_s,
                                     blend_s=self.cfg.replay_blend_s, smooth_s=self.cfg.replay_smooth_s)
            else:  # nothing recorded yet: hold where it is
                hold = Recording(self.n, self.ts)
                hold.add(q, np.zeros(self.n), np.zeros(self.n))
                self.replay = Replay(hold, q, dq, start="blend", approach_s=1.0, blend_s=self.cfg.replay_blend_s,
                                     smooth_s=0.0)
            if role:
                self.channel.target = 0.0
        else:
            # Bumpless: the tracker's target starts where the replay's was and blends into the proxy over
            # replay_blend_s. The proxy is not reset: its coupling ties it to the arm in autonomous mode too,
            # and a reset would release the coupling's load at once (the proxy jumps, the arm follows).
            if self.replay is not None and np.isfinite(self.q_ref[0]) and not self.raw:
                self._handover = (self.q_ref - self.p, self._dq_ref - self.dp, self.cycle)
            self.replay = None
            self.recording = Recording(self.n, self.ts)  # a new tele-operation, a new recording
            if role:
                self.channel.target = 1.0
        self._phase_J = 0.0
        self.events.append({"event": transition.value, "cycle": self.cycle, "epoch": self.follower.epoch_active})
        return transition

    def _new_session(self, q: np.ndarray) -> Transition | None:
        """An operator session we were not in: the energies restart, the mode goes back to tele-operation
        (A->T, returned and recorded as a forced switch, when the slave was autonomous)."""
        if self.operator_session:
            self.events.append({"event": "new session", "cycle": self.cycle,
                                "operator_session": f"{self.rx.peer_session:016x}"})
        self.operator_session = self.rx.peer_session
        self.port.new_session()
        was = self.follower.mode_active
        self.follower.new_session()
        self.tracker.reset()
        if was is not Mode.AUTONOMOUS:
            return None
        self.follower.switches.append(SlaveSwitch(Transition.A_TO_T, 0, self.cycle, True))
        return self._switch(Transition.A_TO_T, q, np.zeros(self.n))

    def safe_mode_summary(self) -> dict:
        """``safe_mode`` figures, as the robot core's (the mode changes are the summary's ``modes``)."""
        return safe_mode_figures([e for e in self.events if e["event"] in ("enter", "exit", "new session")],
                                 self.state is RobotState.SAFE)
