"""The mode protocol of bilateral tele-operation: tele-operated or autonomous (the slave replays a
recording and the master follows it). Sans-IO and without a clock: every time is the caller's number
(a cycle index or ns), only stored.

The operator's :class:`ModeRequester` holds ``(mode_req, epoch)`` and every operator packet carries it;
a request increments the epoch. The slave's :class:`ModeFollower` acts on the first fresh packet with an
epoch above its ``epoch_active`` and every slave packet carries ``(mode_active, ack_epoch)``. The
operator takes an ack only at its own epoch. The protocol is level-triggered: loss only delays a
switch (the next packet carries the same request), and epochs only grow, so a late, reordered or
duplicated packet cannot undo or repeat one.

The one change the slave makes by itself: link loss in autonomous mode under ``on_link_loss = "safe"``
damps the joints, and when the link returns the slave goes back to tele-operation and reports
``(teleop, ack_epoch = epoch)``; the operator takes this as "aborted by the slave" and adopts
tele-operation without asking again. Under ``hold`` and ``continue`` the slave stays autonomous.

A new session on either side puts both back at ``(teleop, epoch 0)``: :meth:`ModeRequester.new_session`
and :meth:`ModeFollower.new_session`. Both sides' states are transition tables
(:data:`REQUESTER_TRANSITIONS`, :data:`FOLLOWER_TRANSITIONS`); an event a table does not allow
raises :class:`LocalError`.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum, StrEnum
from typing import NamedTuple

from common.errors import ConfigError, RemoteError
from common.state_machine import StateMachine


class Mode(StrEnum):
    TELEOP = "teleop"  # the operator drives the slave
    AUTONOMOUS = "autonomous"  # the slave replays a recording, the master follows the slave


MODE_CODE: dict[Mode, int] = {Mode.TELEOP: 0, Mode.AUTONOMOUS: 1}  # a mode in a packet (common/wire/codec.py)
MODES_BY_CODE: dict[int, Mode] = {code: mode for mode, code in MODE_CODE.items()}


class Transition(StrEnum):
    """A change of the slave's mode: the caller runs the switch actions that belong to it."""

    T_TO_A = "T->A"
    A_TO_T = "A->T"


class LinkLossPolicy(StrEnum):
    """What the slave does when the link is lost in autonomous mode (``teleop.on_link_loss``)."""

    HOLD = "hold"  # the replay index freezes and the slave holds q_ref; it resumes on return
    CONTINUE = "continue"  # the replay runs to its end, then holds
    SAFE = "safe"  # joint damping; tele-operation on return, reported to the operator


class LinkAction(StrEnum):
    """What the slave does while the link is lost, as :meth:`ModeFollower.link_lost` returns it."""

    DAMP = "damp"  # local joint damping (today's safe mode)
    HOLD = "hold"  # freeze the replay index, hold q_ref
    CONTINUE = "continue"  # keep replaying to the end, then hold


class ModeRequest(NamedTuple):
    """What every operator packet carries."""

    mode_req: Mode
    epoch: int


class ModeAck(NamedTuple):
    """What every slave packet carries."""

    mode_active: Mode
    ack_epoch: int


# --- the operator -----------------------------------------------------------------------------------

class RequesterState(StrEnum):
    IDLE = "idle"  # no request outstanding: mode_req is the active mode
    PENDING = "pending"  # mode_req at epoch is not acked yet


class RequesterEvent(Enum):
    REQUEST = "a request for a mode other than mode_req"
    ACK = "the slave reports mode_req at the operator's epoch"
    ABORT = "the slave reports teleop at the operator's epoch, mode_req autonomous"
    NEW_SESSION = "a new session"


REQUESTER_TRANSITIONS: dict[tuple[RequesterState, RequesterEvent], RequesterState] = {
    (RequesterState.IDLE, RequesterEvent.REQUEST): RequesterState.PENDING,
    (RequesterState.PENDING, RequesterEvent.REQUEST): RequesterState.PENDING,  # supersedes the pending one
    (RequesterState.PENDING, RequesterEvent.ACK): RequesterState.IDLE,
    (RequesterState.PENDING, RequesterEvent.ABORT): RequesterState.IDLE,  # fell back before we saw the ack
    (RequesterState.IDLE, RequesterEvent.ABORT): RequesterState.IDLE,  # fell back after the ack
    (RequesterState.IDLE, RequesterEvent.NEW_SESSION): RequesterState.IDLE,
    (RequesterState.PENDING, RequesterEvent.NEW_SESSION): RequesterState.IDLE,
}


@dataclass
class OperatorSwitch:
    """One mode change at the operator: ``mode`` asked at ``epoch``; ``t_req``: when the operator
    asked (``None`` when the slave forced it); ``t_ack``: when the ack arrived (``None`` until then,
    and for ever if a newer request superseded it); ``forced``: the slave fell back to teleop."""

    mode: Mode
    epoch: int
    t_req: int | None
    t_ack: int | None = None
    forced: bool = False


class ModeRequester:
    """The operator side. ``mode_req``, ``epoch``: what every operator packet carries (:meth:`outgoing`);
    ``active``: the mode the slave last acknowledged, the one the operator's own mode-dependent
    changes follow; ``switches``: every request and forced change, in time order (kept across sessions)."""

    def __init__(self) -> None:
        self.machine: StateMachine[RequesterState, RequesterEvent] = StateMachine(
            REQUESTER_TRANSITIONS, RequesterState.IDLE)
        self.mode_req = Mode.TELEOP
        self.epoch = 0
        self.active = Mode.TELEOP
        self.switches: list[OperatorSwitch] = []

    def outgoing(self) -> ModeRequest:
        return ModeRequest(self.mode_req, self.epoch)

    def request(self, mode: Mode | str, now: int) -> bool:
        """Ask for ``mode`` at time ``now``: a new epoch. Asking for ``mode_req`` again (pending, or
        active with nothing pending) changes nothing and returns False. Asking for the active mode
        while another is pending is a new request: it cancels the pending one."""
        mode = Mode(mode)
        if mode is self.mode_req:
            return False
        self.machine.fire(RequesterEvent.REQUEST)
        self.mode_req = mode
        self.epoch += 1
        self.switches.append(OperatorSwitch(mode, self.epoch, now))
        return True

    def on_ack(self, mode_active: Mode | str, ack_epoch: int, now: int) -> OperatorSwitch | None:
        """Take ``(mode_active, ack_epoch)`` of a fresh slave packet (fresh: newer than every one taken
        before, as :class:`Receiver` delivers them) at time ``now``. Returns the switch that settled
        (``active`` is then its mode: the operator runs its changes for it), or None. An ack of an older
        epoch, or the repeat of one taken, changes nothing. Raises :class:`RemoteError` for an epoch
        the operator never sent, or for autonomous reported against a teleop request."""
        mode_active = Mode(mode_active)
        if ack_epoch > self.epoch:
            raise RemoteError(f"the slave acks epoch {ack_epoch}, the operator is at epoch {self.epoch}")
        if ack_epoch < self.epoch:
            return None  # the slave has not seen the newest request yet
        if mode_active is self.mode_req:
            if self.machine.state is RequesterState.IDLE:
                return None  # the ack of a settled request, repeated by every slave packet
            self.machine.fire(RequesterEvent.ACK)
            switch = self.switches[-1]  # the request of self.epoch
            switch.t_ack = now
        elif mode_active is Mode.TELEOP:
            self.machine.fire(RequesterEvent.ABORT)
            self.mode_req = Mode.TELEOP  # adopt it: asking again would undo the slave's decision
            switch = OperatorSwitch(Mode.TELEOP, self.epoch, None, now, forced=True)
            self.switches.append(switch)
        else:
            raise RemoteError(f"the slave reports autonomous at epoch {ack_epoch}, the operator asked teleop")
        self.active = mode_active
        return switch

    def new_session(self) -> None:
        """Back to ``(teleop, epoch 0)``, nothing pending. The caller resets its own mode-dependent
        state, as for any new session."""
        self.machine.fire(RequesterEvent.NEW_SESSION)
        self.mode_req = Mode.TELEOP
        self.epoch = 0
        self.active = Mode.TELEOP


# --- the slave --------------------------------------------------------------------------------------

class FollowerState(StrEnum):
    TELEOP = "teleop"
    TELEOP_LINK_LOST = "teleop_link_lost"  # joint damping (today's safe mode)
    AUTONOMOUS = "autonomous"
    AUTONOMOUS_LINK_LOST = "autonomous_link_lost"  # hold or continue: still autonomous on return
    AUTONOMOUS_DAMPED = "autonomous_damped"  # safe: joint damping, tele-operation on return


class FollowerEvent(Enum):
    NEWER_TELEOP = "an operator packet with a newer epoch asks teleop"
    NEWER_AUTONOMOUS = "an operator packet with a newer epoch asks autonomous"
    LINK_LOST = "the link is lost, on_link_loss hold or continue"
    LINK_LOST_SAFE = "the link is lost, on_link_loss safe"
    LINK_BACK = "a fresh operator packet after a link loss"
    NEW_SESSION = "a new session"


FOLLOWER_TRANSITIONS: dict[tuple[FollowerState, FollowerEvent], FollowerState] = {
    (FollowerState.TELEOP, FollowerEvent.NEWER_TELEOP): FollowerState.TELEOP,  # the epoch only
    (FollowerState.TELEOP, FollowerEvent.NEWER_AUTONOMOUS): FollowerState.AUTONOMOUS,  # T->A
    (FollowerState.AUTONOMOUS, FollowerEvent.NEWER_AUTONOMOUS): FollowerState.AUTONOMOUS,  # the epoch only
    (FollowerState.AUTONOMOUS, FollowerEvent.NEWER_TELEOP): FollowerState.TELEOP,  # A->T
    (FollowerState.TELEOP, FollowerEvent.LINK_LOST): FollowerState.TELEOP_LINK_LOST,
    (FollowerState.TELEOP, FollowerEvent.LINK_LOST_SAFE): FollowerState.TELEOP_LINK_LOST,  # no policy here
    (FollowerState.TELEOP_LINK_LOST, FollowerEvent.LINK_BACK): FollowerState.TELEOP,
    (FollowerState.AUTONOMOUS, FollowerEvent.LINK_LOST): FollowerState.AUTONOMOUS_LINK_LOST,
    (FollowerState.AUTONOMOUS_LINK_LOST, FollowerEvent.LINK_BACK): FollowerState.AUTONOMOUS,
    (FollowerState.AUTONOMOUS, FollowerEvent.LINK_LOST_SAFE): FollowerState.AUTONOMOUS_DAMPED,
    (FollowerState.AUTONOMOUS_DAMPED, FollowerEvent.LINK_BACK): FollowerState.TELEOP,  # A->T, forced
    **{(state, FollowerEvent.NEW_SESSION): FollowerState.TELEOP for state in FollowerState},
}

MODE_OF: dict[FollowerState, Mode] = {
    FollowerState.TELEOP: Mode.TELEOP,
    FollowerState.TELEOP_LINK_LOST: Mode.TELEOP,
    FollowerState.AUTONOMOUS: Mode.AUTONOMOUS,
    FollowerState.AUTONOMOUS_LINK_LOST: Mode.AUTONOMOUS,
    FollowerState.AUTONOMOUS_DAMPED: Mode.AUTONOMOUS,  # until the link returns
}


class SlaveSwitch(NamedTuple):
    """One change of the slave's mode: ``transition`` to the mode of the operator's ``epoch`` at time
    ``t``; ``forced``: the slave's own fall-back to teleop (``safe``), at the epoch it had."""

    transition: Transition
    epoch: int
    t: int
    forced: bool


def link_loss_policy(value: str) -> LinkLossPolicy:
    """``value`` as a :class:`LinkLossPolicy`; raises :class:`ConfigError` naming the valid ones."""
    try:
        return LinkLossPolicy(value)
    except ValueError:
        names = ", ".join(p.value for p in LinkLossPolicy)
        raise ConfigError(f"on_link_loss = {value!r} is not one of {names}") from None


class ModeFollower:
    """The slave side. ``on_link_loss``: hold | continue | safe (:class:`LinkLossPolicy`);
    ``epoch_active``: the operator's epoch the slave's mode belongs to; ``switches``: every change of
    the slave's mode, in time order (kept across sessions).

    The caller reports a link loss (no fresh operator packet for its limit of cycles) with
    :meth:`link_lost`, and the next fresh operator packet first with :meth:`link_back`, then
    :meth:`offer`."""

    def __init__(self, *, on_link_loss: str) -> None:
        self.policy = link_loss_policy(on_link_loss)
        self.machine: StateMachine[FollowerState, FollowerEvent] = StateMachine(
            FOLLOWER_TRANSITIONS, FollowerState.TELEOP)
        self.epoch_active = 0
        self.switches: list[SlaveSwitch] = []

    @property
    def mode_active(self) -> Mode:
        return MODE_OF[self.machine.state]

    def outgoing(self) -> ModeAck:
        return ModeAck(self.mode_active, self.epoch_active)

    def offer(self, mode_req: Mode | str, epoch: int, now: int) -> Transition | None:
        """Take ``(mode_req, epoch)`` of a fresh operator packet at time ``now``. Only a newer epoch
        acts: the slave adopts ``mode_req`` and the epoch, and gets the transition to run, if the mode
        changed. An equal or older epoch is ignored."""
        if epoch <= self.epoch_active:
            return None
        before = self.mode_active
        self.machine.fire(FollowerEvent.NEWER_AUTONOMOUS if Mode(mode_req) is Mode.AUTONOMOUS
                          else FollowerEvent.NEWER_TELEOP)
        self.epoch_active = epoch
        return self._switched(before, now, forced=False)

    def link_lost(self) -> LinkAction:
        """The link is lost: what the slave does until :meth:`link_back`. Tele-operation damps; in
        autonomous mode the policy decides."""
        safe = self.policy is LinkLossPolicy.SAFE
        self.machine.fire(FollowerEvent.LINK_LOST_SAFE if safe else FollowerEvent.LINK_LOST)
        if self.machine.state is FollowerState.AUTONOMOUS_LINK_LOST:
            return LinkAction.HOLD if self.policy is LinkLossPolicy.HOLD else LinkAction.CONTINUE
        return LinkAction.DAMP

    def link_back(self, now: int) -> Transition | None:
        """A fresh operator packet after a loss, at time ``now``: the slave resumes its mode, or, after
        a ``safe`` loss in autonomous mode, goes to teleop (returns ``A->T``) and reports it at the
        epoch it had."""
        before = self.mode_active
        self.machine.fire(FollowerEvent.LINK_BACK)
        return self._switched(before, now, forced=True)

    def new_session(self) -> None:
        """Back to ``(teleop, epoch 0)``, from any state. The caller resets its own mode-dependent
        state (a replay is aborted), as for any new session."""
        self.machine.fire(FollowerEvent.NEW_SESSION)
        self.epoch_active = 0

    def _switched(self, before: Mode, now: int, *, forced: bool) -> Transition | None:
        if self.mode_active is before:
            return None
        transition = Transition.T_TO_A if self.mode_active is Mode.AUTONOMOUS else Transition.A_TO_T
        self.switches.append(SlaveSwitch(transition, self.epoch_active, now, forced))
        return transition
