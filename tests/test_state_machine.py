"""The state machines as transition tables (the nodes', the mode protocol's): every allowed transition, and an
illegal event raises."""

from __future__ import annotations

import pytest

from cloud_node.core import TRANSITIONS as CLOUD, CloudEvent, CloudState
from common.control.mode import (FOLLOWER_TRANSITIONS, REQUESTER_TRANSITIONS, FollowerEvent, FollowerState,
                                 RequesterEvent, RequesterState)
from common.errors import LocalError
from common.state_machine import StateMachine
from robot_node.core import TRANSITIONS as ROBOT, RobotEvent, RobotState


def test_the_robot_waits_acts_and_falls_back_to_safe_mode() -> None:
    m = StateMachine(ROBOT, RobotState.WAITING)
    assert m.fire(RobotEvent.COMMAND) is RobotState.WAITING and m.state is RobotState.ACTIVE
    m.fire(RobotEvent.SILENCE)
    assert m.state is RobotState.SAFE
    m.fire(RobotEvent.COMMAND)
    assert m.state is RobotState.ACTIVE and m.state == "active"  # summaries keep the plain names


def test_the_cloud_waits_acts_and_idles() -> None:
    m = StateMachine(CLOUD, CloudState.WAITING)
    m.fire(CloudEvent.STATE)
    m.fire(CloudEvent.SILENCE)
    assert m.state is CloudState.IDLE
    assert m.fire(CloudEvent.STATE) is CloudState.IDLE and m.state is CloudState.ACTIVE


@pytest.mark.parametrize("table, state, event", [
    (ROBOT, RobotState.WAITING, RobotEvent.SILENCE),  # no session to lose yet
    (ROBOT, RobotState.SAFE, RobotEvent.SILENCE),  # already safe
    (CLOUD, CloudState.WAITING, CloudEvent.SILENCE),
    (CLOUD, CloudState.IDLE, CloudEvent.SILENCE),
    (REQUESTER_TRANSITIONS, RequesterState.IDLE, RequesterEvent.ACK),  # nothing pending
    (FOLLOWER_TRANSITIONS, FollowerState.TELEOP, FollowerEvent.LINK_BACK),
    (FOLLOWER_TRANSITIONS, FollowerState.AUTONOMOUS_LINK_LOST, FollowerEvent.NEWER_TELEOP),
    (FOLLOWER_TRANSITIONS, FollowerState.AUTONOMOUS_DAMPED, FollowerEvent.LINK_LOST_SAFE),
])
def test_an_event_the_table_does_not_allow_raises(table, state, event) -> None:
    m = StateMachine(table, state)
    assert not m.allows(event)
    with pytest.raises(LocalError, match=f"{event.name} is not allowed in state {state.name}"):
        m.fire(event)
    assert m.state is state
