"""The operator station and the slave core on hand-carried packets (no network model): who speaks first,
the mode protocol's ack, and a slave that restarts while the operator is in autonomous mode."""

from __future__ import annotations

import numpy as np

from common.config.load import load_scenario
from common.control.mode import Mode
from common.wire.envelope import lockstep_security
from operator_node.station import OperatorStation
from robot_node.slave import SlaveCore

TS_NS = 1_000_000


def _exchange(station: OperatorStation, slave: SlaveCore, steps: int, k0: int, to_slave: list[bytes]) -> tuple[int, list[bytes]]:
    """``steps`` periods from period ``k0``, each side taking what the other sent the period before."""
    q = np.array([0.6, -1.2])
    for k in range(k0, k0 + steps):
        now = k * TS_NS
        out = slave.step(now_ns=now, inbox=to_slave, q=q, dq=np.zeros(2), tau_int=np.zeros(2)).outbox
        to_slave = station.step(k * 1e-3, now, out).outbox
    return k0 + steps, to_slave


def _switched_to_autonomous():
    """A slave and an operator station in session (planar-teleop), switched to the autonomous mode: (scenario,
    security, slave, station, the next period, what the station last sent)."""
    sc = load_scenario("planar-teleop", overrides=["teleop.switch=[]"])
    security = lockstep_security(0)
    slave = SlaveCore.from_scenario(sc, security, session=1)
    station = OperatorStation(sc, security, session=2, n_dof=2)
    k, inbox = _exchange(station, slave, 50, 0, [])
    station.request(Mode.AUTONOMOUS, k * 1e-3)
    k, inbox = _exchange(station, slave, 50, k, inbox)
    return sc, security, slave, station, k, inbox


def test_the_operator_waits_for_the_slave_then_a_request_is_acked_once() -> None:
    sc = load_scenario("planar-teleop", overrides=["teleop.switch=[]"])
    security = lockstep_security(0)
    station = OperatorStation(sc, security, session=2, n_dof=2)
    assert station.step(0.0, 0, []).outbox == []  # nothing until a slave speaks: it takes only packets to itself
    slave = SlaveCore.from_scenario(sc, security, session=1)
    k, inbox = _exchange(station, slave, 50, 1, [])
    assert station.core.state == "active" and slave.state == "active"
    assert station.request(Mode.AUTONOMOUS, k * 1e-3) and not station.request(Mode.AUTONOMOUS, k * 1e-3)
    assert not station.human.holding  # the hand lets go at the request
    k, inbox = _exchange(station, slave, 50, k, inbox)
    assert slave.mode is Mode.AUTONOMOUS and station.core.mode is Mode.AUTONOMOUS
    assert [(s.mode, s.epoch, s.t_ack is not None) for s in station.core.requester.switches] == [(Mode.AUTONOMOUS, 1, True)]


def test_a_slave_that_restarts_in_autonomous_mode_gives_the_operator_back_tele_operation() -> None:
    sc, security, slave, station, k, inbox = _switched_to_autonomous()
    assert station.core.mode is Mode.AUTONOMOUS and not station.human.holding
    restarted = SlaveCore.from_scenario(sc, security, session=3)  # a new slave process
    k, inbox = _exchange(station, restarted, 30, k, inbox)
    core = station.core
    assert core.mode is Mode.TELEOP and core.requester.epoch == 0 and restarted.mode is Mode.TELEOP
    assert core.requester.switches[-1].forced and core.requester.switches[-1].mode is Mode.TELEOP
    assert station.human.holding  # the hand took the device back
    assert [e["event"] for e in core.events] == ["new session"]


def test_a_request_before_the_first_slave_packet_stands() -> None:
    sc = load_scenario("planar-teleop", overrides=["teleop.switch=[]"])
    security = lockstep_security(0)
    station = OperatorStation(sc, security, session=2, n_dof=2)
    assert station.request(Mode.AUTONOMOUS, 0.0)  # e.g. a scripted request at t = 0, or the control socket
    slave = SlaveCore.from_scenario(sc, security, session=1)
    _exchange(station, slave, 50, 0, [])
    assert slave.mode is Mode.AUTONOMOUS and station.core.mode is Mode.AUTONOMOUS
    assert [(s.mode, s.epoch, s.forced) for s in station.core.requester.switches] == [(Mode.AUTONOMOUS, 1, False)]


def test_an_operator_that_restarts_puts_an_autonomous_slave_back_in_tele_operation() -> None:
    sc, security, slave, station, k, inbox = _switched_to_autonomous()
    assert slave.mode is Mode.AUTONOMOUS
    restarted = OperatorStation(sc, security, session=4, n_dof=2)  # a new operator process
    q = np.array([0.6, -1.2])
    out = slave.step(now_ns=k * TS_NS, inbox=[], q=q, dq=np.zeros(2), tau_int=np.zeros(2)).outbox
    inbox = restarted.step(0.0, k * TS_NS, out).outbox
    step = slave.step(now_ns=(k + 1) * TS_NS, inbox=inbox, q=q, dq=np.zeros(2), tau_int=np.zeros(2))
    assert step.transition is not None and step.transition.value == "A->T" and slave.mode is Mode.TELEOP
    last = slave.follower.switches[-1]
    assert (last.transition.value, last.epoch, last.forced) == ("A->T", 0, True)
