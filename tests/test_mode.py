"""The mode protocol (common/control/mode.py): switches with acks, loss, reordering and duplicates, the
link-loss policies, new sessions, and the transition tables."""

from __future__ import annotations

import random

import pytest
from hypothesis import given, settings, strategies as st

from common.control.mode import (
    FOLLOWER_TRANSITIONS, REQUESTER_TRANSITIONS, FollowerEvent, FollowerState, LinkAction, Mode, ModeAck,
    ModeFollower, ModeRequest, ModeRequester, OperatorSwitch, RequesterEvent, RequesterState, SlaveSwitch,
    Transition,
)
from common.errors import ConfigError, LocalError, RemoteError

T, A = Mode.TELEOP, Mode.AUTONOMOUS


def deliver(req: ModeRequester, fol: ModeFollower, now: int) -> Transition | None:
    """One operator packet reaches the slave and the slave's answer reaches the operator, at ``now``."""
    transition = fol.offer(*req.outgoing(), now)
    req.on_ack(*fol.outgoing(), now)
    return transition


def test_a_switch_to_autonomous_and_back_is_acked_with_its_times() -> None:
    req, fol = ModeRequester(), ModeFollower(on_link_loss="hold")
    assert req.outgoing() == ModeRequest(T, 0) and fol.outgoing() == ModeAck(T, 0)
    assert req.request(A, now=100)
    assert req.outgoing() == (A, 1) and req.machine.state is RequesterState.PENDING and req.active is T
    assert fol.offer(*req.outgoing(), now=150) is Transition.T_TO_A
    assert fol.outgoing() == (A, 1)
    switch = req.on_ack(*fol.outgoing(), now=200)
    assert switch == OperatorSwitch(A, 1, t_req=100, t_ack=200)
    assert req.active is A and req.machine.state is RequesterState.IDLE
    assert req.on_ack(*fol.outgoing(), now=201) is None  # every slave packet repeats the ack

    assert req.request(T, now=300)
    assert deliver(req, fol, now=350) is Transition.A_TO_T
    assert req.active is T and fol.mode_active is T
    assert req.switches == [OperatorSwitch(A, 1, 100, 200), OperatorSwitch(T, 2, 300, 350)]
    assert fol.switches == [SlaveSwitch(Transition.T_TO_A, 1, 150, False),
                            SlaveSwitch(Transition.A_TO_T, 2, 350, False)]


def test_asking_again_for_the_requested_or_active_mode_is_a_no_op() -> None:
    req = ModeRequester()
    assert not req.request(T, now=0)  # already active
    assert req.request("autonomous", now=1)  # the script's and the control socket's plain names
    assert not req.request(A, now=2)  # already requested, not yet acked
    assert req.outgoing() == (A, 1) and len(req.switches) == 1


def test_asking_for_the_active_mode_while_another_is_pending_cancels_it() -> None:
    req, fol = ModeRequester(), ModeFollower(on_link_loss="hold")
    req.request(A, now=0)
    req.request(T, now=1)
    assert req.outgoing() == (T, 2)
    assert deliver(req, fol, now=5) is None  # the slave never leaves teleop
    assert req.active is T and req.machine.state is RequesterState.IDLE
    assert req.switches == [OperatorSwitch(A, 1, 0), OperatorSwitch(T, 2, 1, 5)]  # A was superseded


def test_a_request_in_many_packets_mostly_lost_switches_once_at_the_first_delivered() -> None:
    req, fol = ModeRequester(), ModeFollower(on_link_loss="hold")
    rng = random.Random(14)
    req.request(A, now=0)
    delivered = [cycle for cycle in range(1, 400) if rng.random() < 0.05]  # 95 % lost
    assert len(delivered) > 3
    transitions = [(cycle, fol.offer(*req.outgoing(), now=cycle)) for cycle in delivered]
    assert transitions[0] == (delivered[0], Transition.T_TO_A)
    assert all(t is None for _, t in transitions[1:])
    assert fol.switches == [SlaveSwitch(Transition.T_TO_A, 1, delivered[0], False)]
    # the acks are lost too, but the first one through settles the request, once
    acks = [req.on_ack(*fol.outgoing(), now=cycle) for cycle in delivered[2:]]
    assert acks[0] == OperatorSwitch(A, 1, 0, delivered[2]) and acks[1:] == [None] * (len(acks) - 1)


def test_late_packets_of_an_older_epoch_and_duplicates_do_not_undo_or_repeat() -> None:
    req, fol = ModeRequester(), ModeFollower(on_link_loss="hold")
    req.request(A, now=0)
    epoch1 = req.outgoing()
    req.request(T, now=1)
    req.request(A, now=2)
    epoch3 = req.outgoing()
    assert fol.offer(*epoch3, now=10) is Transition.T_TO_A  # epoch 2 is lost
    for now in range(11, 20):  # a late epoch 1 and duplicates of epoch 3
        assert fol.offer(*epoch1, now) is None and fol.offer(*epoch3, now) is None
    assert fol.outgoing() == (A, 3) and len(fol.switches) == 1

    req.request(T, now=30)
    assert fol.offer(*req.outgoing(), now=31) is Transition.A_TO_T
    assert fol.offer(*epoch3, now=32) is None and fol.offer(*epoch1, now=33) is None
    assert fol.outgoing() == (T, 4) and len(fol.switches) == 2


def test_an_ack_of_an_older_epoch_changes_nothing() -> None:
    req = ModeRequester()
    req.request(A, now=0)
    req.request(T, now=1)
    req.request(A, now=2)
    assert req.on_ack(A, 1, now=3) is None and req.on_ack(T, 2, now=3) is None
    assert req.machine.state is RequesterState.PENDING and req.active is T


def test_an_ack_the_operator_cannot_explain_raises_remote_error() -> None:
    req = ModeRequester()
    with pytest.raises(RemoteError, match="epoch 1"):
        req.on_ack(T, 1, now=0)  # an epoch never sent
    with pytest.raises(RemoteError, match="autonomous at epoch 0"):
        req.on_ack(A, 0, now=0)  # the slave only ever falls back to teleop by itself


@settings(max_examples=100, deadline=None)
@given(st.data())
def test_any_delivery_of_any_requests_never_flaps_and_ends_in_agreement(data: st.DataObject) -> None:
    req, fol = ModeRequester(), ModeFollower(on_link_loss="hold")
    sent = [req.outgoing()]  # every operator packet: the channel may lose, repeat or reorder any
    highest = sent[0]  # the delivered packet of the highest epoch
    requests = 0
    for now in range(data.draw(st.integers(1, 80))):
        action = data.draw(st.sampled_from(["request", "send", "deliver", "ack"]))
        if action == "request":
            requests += req.request(data.draw(st.sampled_from(Mode)), now)
        elif action == "send":
            sent.append(req.outgoing())
        elif action == "deliver":
            packet = sent[data.draw(st.integers(0, len(sent) - 1))]
            fol.offer(*packet, now)
            highest = max(highest, packet, key=lambda p: p.epoch)
        else:  # the slave's packets arrive in order (Receiver drops stale ones), or not at all
            req.on_ack(*fol.outgoing(), now)
        assert len(fol.switches) <= requests
        assert fol.outgoing() == (highest.mode_req, highest.epoch)
        assert [s.epoch for s in fol.switches] == sorted({s.epoch for s in fol.switches})  # each epoch once
        assert all(a.transition != b.transition for a, b in zip(fol.switches, fol.switches[1:]))
        if req.machine.state is RequesterState.IDLE:  # settled only by the ack of its own epoch
            assert fol.outgoing() == req.outgoing() and req.active is req.mode_req
    fol.offer(*req.outgoing(), now=10_000)  # a packet with the final epoch gets through
    assert fol.outgoing() == req.outgoing()
    req.on_ack(*fol.outgoing(), now=10_001)
    assert req.active is fol.mode_active is req.mode_req and req.machine.state is RequesterState.IDLE


def in_autonomous(policy: str) -> tuple[ModeRequester, ModeFollower]:
    req, fol = ModeRequester(), ModeFollower(on_link_loss=policy)
    req.request(A, now=0)
    deliver(req, fol, now=1)
    assert req.active is A
    return req, fol


def test_safe_link_loss_falls_back_to_teleop_and_the_operator_adopts_it() -> None:
    req, fol = in_autonomous("safe")
    assert fol.link_lost() is LinkAction.DAMP
    assert fol.machine.state is FollowerState.AUTONOMOUS_DAMPED and fol.outgoing() == (A, 1)
    assert fol.link_back(now=50) is Transition.A_TO_T
    assert fol.outgoing() == (T, 1)  # teleop, at the operator's epoch
    switch = req.on_ack(*fol.outgoing(), now=60)
    assert switch == OperatorSwitch(T, 1, t_req=None, t_ack=60, forced=True)
    assert req.active is T and req.outgoing() == (T, 1) and req.machine.state is RequesterState.IDLE
    assert not req.request(T, now=61)  # nothing to ask again
    for now in range(62, 70):
        assert deliver(req, fol, now) is None
    assert fol.switches[-1] == SlaveSwitch(Transition.A_TO_T, 1, 50, True) and len(req.switches) == 2
    assert req.request(A, now=70) and deliver(req, fol, now=71) is Transition.T_TO_A  # autonomous again


def test_safe_fallback_before_the_operator_saw_the_ack_settles_the_pending_request() -> None:
    req, fol = ModeRequester(), ModeFollower(on_link_loss="safe")
    req.request(A, now=0)
    fol.offer(*req.outgoing(), now=1)  # the slave's acks of (A, 1) are all lost
    fol.link_lost()
    fol.link_back(now=30)
    assert req.on_ack(*fol.outgoing(), now=31) == OperatorSwitch(T, 1, None, 31, forced=True)
    assert req.switches[0] == OperatorSwitch(A, 1, 0)  # never acked
    assert req.active is T and req.machine.state is RequesterState.IDLE


def test_a_request_made_during_a_safe_loss_follows_the_fallback() -> None:
    req, fol = in_autonomous("safe")
    fol.link_lost()
    req.request(T, now=10)
    req.request(A, now=11)  # the operator asks autonomous again before the link returns
    assert fol.link_back(now=20) is Transition.A_TO_T
    assert fol.offer(*req.outgoing(), now=20) is Transition.T_TO_A
    assert req.on_ack(*fol.outgoing(), now=21) == OperatorSwitch(A, 3, 11, 21)


@pytest.mark.parametrize("policy, action", [("hold", LinkAction.HOLD), ("continue", LinkAction.CONTINUE)])
def test_hold_and_continue_stay_autonomous_through_a_link_loss(policy: str, action: LinkAction) -> None:
    req, fol = in_autonomous(policy)
    assert fol.link_lost() is action
    assert fol.machine.state is FollowerState.AUTONOMOUS_LINK_LOST and fol.mode_active is A
    assert fol.link_back(now=50) is None
    assert deliver(req, fol, now=51) is None
    assert fol.outgoing() == (A, 1) and req.active is A and len(fol.switches) == 1


@pytest.mark.parametrize("policy", ["hold", "continue", "safe"])
def test_link_loss_in_teleop_damps_and_returns_to_teleop(policy: str) -> None:
    fol = ModeFollower(on_link_loss=policy)
    assert fol.link_lost() is LinkAction.DAMP and fol.machine.state is FollowerState.TELEOP_LINK_LOST
    assert fol.link_back(now=5) is None and fol.machine.state is FollowerState.TELEOP
    assert fol.switches == []


@pytest.mark.parametrize("lost", [False, True])
def test_a_new_session_puts_both_sides_back_at_teleop_epoch_0(lost: bool) -> None:
    req, fol = in_autonomous("hold")
    req.request(T, now=5)  # pending
    if lost:
        fol.link_lost()
    req.new_session()
    fol.new_session()
    assert req.outgoing() == (T, 0) and req.active is T and req.machine.state is RequesterState.IDLE
    assert fol.outgoing() == (T, 0) and fol.machine.state is FollowerState.TELEOP
    assert req.request(A, now=10) and req.outgoing() == (A, 1)  # epoch 1 of the new session counts
    assert deliver(req, fol, now=11) is Transition.T_TO_A and req.active is A


def test_misuse_raises_local_error() -> None:
    fol = ModeFollower(on_link_loss="hold")
    with pytest.raises(LocalError, match="LINK_BACK is not allowed in state TELEOP"):
        fol.link_back(now=0)
    fol.link_lost()
    with pytest.raises(LocalError, match="LINK_LOST is not allowed in state TELEOP_LINK_LOST"):
        fol.link_lost()
    with pytest.raises(LocalError, match="NEWER_AUTONOMOUS is not allowed"):
        fol.offer(A, 1, now=1)  # a fresh packet ends the loss: link_back first
    assert fol.outgoing() == (T, 0)


def test_every_state_allows_a_new_session() -> None:
    assert all((s, RequesterEvent.NEW_SESSION) in REQUESTER_TRANSITIONS for s in RequesterState)
    assert all((s, FollowerEvent.NEW_SESSION) in FOLLOWER_TRANSITIONS for s in FollowerState)


@pytest.mark.parametrize("policy", ["stop", "Hold", ""])
def test_an_unknown_link_loss_policy_is_a_config_error_naming_the_choices(policy: str) -> None:
    with pytest.raises(ConfigError, match="is not one of hold, continue, safe"):
        ModeFollower(on_link_loss=policy)
